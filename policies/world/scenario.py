"""Scenario files: the one world that the solver, the learners, the mock and the companion share.

The schema is pinned in SPEC.md. Every required key must be present, unknown keys are refused, and
every error names the file, the key and what was expected (`ScenarioError`).
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import policies.world.limits as limits
from policies.io.bounded_read import InputFileError, read_bounded

# How far the closed length of `[flight].route_ned` may stray from `cells · cell_length_m`.
ROUTE_LENGTH_TOLERANCE_M = 0.5

SHIPPED_DIR = Path(__file__).resolve().parent.parent / "scenarios"


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file, the key and what is expected."""


@dataclass(frozen=True)
class Route:
    cells: int
    cell_length_m: float
    location_step_m: float

    @property
    def locations_per_cell(self) -> int:
        """L = D / δ."""
        return round(self.cell_length_m / self.location_step_m)

    @property
    def global_locations(self) -> int:
        """G = N · L."""
        return self.cells * self.locations_per_cell

    @property
    def length_m(self) -> float:
        return self.cells * self.cell_length_m


DEFAULT_RADIO_RANGE_M = 3.0


@dataclass(frozen=True)
class IoT:
    p: tuple[float, ...]
    nodes_per_cell: tuple[int, ...]
    radio_range_m: float = DEFAULT_RADIO_RANGE_M
    """How far from the route (m) the UAV hears the nodes of the cell it is over: a slot whose start
    finds it farther off (or on the ground) delivers nothing. The mock draws by it."""


@dataclass(frozen=True)
class UAV:
    slot_s: float
    speeds_mps: tuple[float, ...]
    energy_cost: tuple[int, ...]
    battery_units: int


@dataclass(frozen=True)
class Reward:
    omega: float
    w1: float
    w2: float


@dataclass(frozen=True)
class Charging:
    mean_slots: float


@dataclass(frozen=True)
class Learning:
    gamma: float


@dataclass(frozen=True)
class Flight:
    """Where the route lies in the world (local NED metres), for the mock and the companion."""

    altitude_m: float
    route_ned: tuple[tuple[float, float], ...]
    station_ned: tuple[float, float]
    battery_reserve: float


@dataclass(frozen=True)
class Vehicle:
    """The vehicle's limits and the station's procedure, as the flight world uses them (optional
    `[vehicle]` table; the defaults are the mock's PX4 parameters, named beside each field)."""

    acceleration_mps2: float = 5.0
    """Horizontal acceleration limit (PX4 MPC_ACC_HOR as the mock sets it)."""
    vertical_acceleration_mps2: float = 3.0
    """Vertical acceleration limit (PX4 MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX)."""
    climb_mps: float = 3.0
    """Climb speed limit (PX4 MPC_Z_VEL_MAX_UP)."""
    descent_mps: float = 1.5
    """Descent speed limit (PX4 MPC_Z_VEL_MAX_DN as the mock sets it)."""
    land_speed_mps: float = 0.7
    """Descent speed of PX4's LAND near the ground (MPC_LAND_SPEED)."""
    takeoff_speed_mps: float = 1.5
    """Climb speed of PX4's TAKEOFF (MPC_TKO_SPEED)."""
    transit_speed_mps: float = 0.0
    """Top horizontal speed flying to and from the station; 0: the fastest speed level."""
    handover_m: float = 2.0
    """Height at which PX4's LAND takes over on the way down, and the companion takes the climb
    over from PX4's TAKEOFF on the way up."""
    disarm_s: float = 2.0
    """Landed → disarmed (PX4 COM_DISARM_LAND): the station docks a disarmed vehicle."""
    rearm_s: float = 1.0
    """Battery swapped → takeoff under way: HOLD, arm and takeoff commands."""
    spoolup_s: float = 1.0
    """After arming, the motors idle this long before the vehicle may climb (PX4 COM_SPOOLUP_TIME,
    `src/modules/mc_pos_control/Takeoff/Takeoff.cpp`: spoolup → ready_for_takeoff). It runs from the
    arm, within `rearm_s`'s commands: the climb starts max(rearm_s, spoolup_s) after the swap."""
    slack_s: float = 1.0
    """Margin on each leg of the time away, so that a slot count the model states is one the
    vehicle keeps (the companion waits out what is left)."""


@dataclass(frozen=True)
class Scenario:
    name: str
    route: Route
    iot: IoT
    uav: UAV
    reward: Reward
    charging: Charging
    learning: Learning
    flight: Flight
    vehicle: Vehicle = field(default_factory=Vehicle)
    source: str = field(default="<memory>", compare=False)

    # The paper's symbols, so that model code reads like the paper.
    @property
    def N(self) -> int:
        return self.route.cells

    @property
    def L(self) -> int:
        return self.route.locations_per_cell

    @property
    def G(self) -> int:
        return self.route.global_locations

    @property
    def A(self) -> int:
        return len(self.uav.speeds_mps)

    @property
    def E(self) -> int:
        return self.uav.battery_units

    @property
    def z(self) -> float:
        return self.charging.mean_slots

    @property
    def gamma(self) -> float:
        return self.learning.gamma

    @property
    def transit_speed_mps(self) -> float:
        """Top horizontal speed to and from the station (the fastest level unless stated)."""
        return self.vehicle.transit_speed_mps or max(self.uav.speeds_mps)

    @property
    def advance(self) -> tuple[int, ...]:
        """k_a: locations advanced per slot at each speed level."""
        return tuple(
            round(v * self.uav.slot_s / self.route.location_step_m) for v in self.uav.speeds_mps
        )

    def cell_of(self, g: int) -> int:
        return g // self.L

    def to_dict(self) -> dict[str, Any]:
        """The scenario as TOML-shaped plain data (what artifacts record)."""
        d = asdict(self)
        d.pop("source")
        # Optional keys at their defaults are left out: a file that states a default and one that
        # omits it are the same world (and the fingerprints of older artifacts stay valid).
        vehicle = {k: v for k, v in d.pop("vehicle").items() if v != getattr(Vehicle(), k)}
        if vehicle:
            d["vehicle"] = vehicle
        if d["iot"]["radio_range_m"] == DEFAULT_RADIO_RANGE_M:
            del d["iot"]["radio_range_m"]
        d["flight"]["route_ned"] = [list(p) for p in self.flight.route_ned]
        d["flight"]["station_ned"] = list(self.flight.station_ned)
        for table in ("iot", "uav"):
            for k, v in d[table].items():
                if isinstance(v, tuple):
                    d[table][k] = list(v)
        return d

    def fingerprint(self) -> str:
        """SHA-256 of the canonical JSON of `to_dict()`: equal worlds, equal fingerprints."""
        canonical = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()

    def with_charging_time(self, mean_slots: float) -> Scenario:
        """The same world with another mean charging time z (Fig. 4, and gain-as-flown)."""
        d = self.to_dict()
        d["charging"]["mean_slots"] = float(mean_slots)
        return from_dict(d, source=f"{self.source} (z={mean_slots:g})")


# --------------------------------------------------------------------------------------------
# Loading and validation

_REQUIRED: dict[str, dict[str, type | tuple[type, ...]]] = {
    "route": {"cells": int, "cell_length_m": (int, float), "location_step_m": (int, float)},
    "iot": {"p": list, "nodes_per_cell": (int, list)},
    "uav": {"slot_s": (int, float), "speeds_mps": list, "energy_cost": list, "battery_units": int},
    "reward": {"omega": (int, float), "w1": (int, float), "w2": (int, float)},
    "charging": {"mean_slots": (int, float)},
    "learning": {"gamma": (int, float)},
}
_OPTIONAL: dict[str, dict[str, type | tuple[type, ...]]] = {
    "iot": {"radio_range_m": (int, float)},
}
_FLIGHT_KEYS = {"altitude_m", "route_ned", "station_ned", "battery_reserve"}
_VEHICLE_KEYS = tuple(Vehicle.__dataclass_fields__)
_TYPE_WORDS = {int: "an integer", float: "a number", list: "a list", str: "a string", dict: "a table"}


class _Checker:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {message}")

    def typed(self, key: str, value: Any, expected: type | tuple[type, ...]) -> Any:
        kinds = expected if isinstance(expected, tuple) else (expected,)
        # bool is an int in Python, never in a scenario file.
        if isinstance(value, bool) or not isinstance(value, kinds):
            want = " or ".join(_TYPE_WORDS[k] for k in kinds)
            raise self.fail(key, f"expected {want}, got {value!r}")
        return value

    def number_list(self, key: str, value: Any, length: int | None, integer: bool) -> list[Any]:
        self.typed(key, value, list)
        if length is not None and len(value) != length:
            raise self.fail(key, f"expected a list of {length} values, got {len(value)}")
        kind: tuple[type, ...] = (int,) if integer else (int, float)
        for i, item in enumerate(value):
            self.typed(f"{key}[{i}]", item, kind)
        return list(value)

    def positive(self, key: str, value: float, most: float | None = None) -> None:
        if not value > 0 or not math.isfinite(value):
            raise self.fail(key, f"expected a positive value, got {value!r}")
        self.at_most(key, value, most)

    def finite(self, key: str, value: float, most: float = limits.MAX_MAGNITUDE) -> None:
        if not math.isfinite(value):
            raise self.fail(key, f"expected a finite number, got {value!r}")
        if abs(value) > most:
            raise self.fail(key, f"{value!r} is beyond the limit of ±{most:g}")

    def at_most(self, key: str, value: float, most: float | None, what: str = "") -> None:
        if most is not None and value > most:
            raise self.fail(key, f"{value!r} is beyond the limit of {most:g}{what}")


def _tables(ck: _Checker, data: dict[str, Any]) -> tuple[str, dict[str, dict[str, Any]]]:
    """The name and the required tables, each key present with its type, no key unknown."""
    allowed_top = {"name", "flight", "vehicle", *_REQUIRED}
    for key in data:
        if key not in allowed_top:
            raise ck.fail(key, f"unknown key (expected one of {', '.join(sorted(allowed_top))})")
    if "name" not in data:
        raise ck.fail("name", "missing required key")
    name = ck.typed("name", data["name"], str)
    if not 0 < len(name) <= 100 or not name.isprintable():
        raise ck.fail("name", f"expected 1 to 100 printable characters, got {name[:100]!r}")
    tables: dict[str, dict[str, Any]] = {}
    for table, keys in _REQUIRED.items():
        if table not in data:
            raise ck.fail(f"[{table}]", "missing required table")
        raw = ck.typed(f"[{table}]", data[table], dict)
        optional = _OPTIONAL.get(table, {})
        for key in raw:
            if key not in keys and key not in optional:
                known = ", ".join([*keys, *optional])
                raise ck.fail(f"{table}.{key}", f"unknown key (expected one of {known})")
            if key in optional:
                ck.typed(f"{table}.{key}", raw[key], optional[key])
        for key, kind in keys.items():
            if key not in raw:
                raise ck.fail(f"{table}.{key}", "missing required key")
            ck.typed(f"{table}.{key}", raw[key], kind)
        tables[table] = raw
    return name, tables


def _route(ck: _Checker, r: dict[str, Any]) -> Route:
    """[route]: a whole number of locations per cell, within the limits."""
    if r["cells"] < 1:
        raise ck.fail("route.cells", f"expected at least 1 cell, got {r['cells']}")
    ck.at_most("route.cells", r["cells"], limits.MAX_CELLS, " cells")
    ck.positive("route.cell_length_m", r["cell_length_m"], limits.MAX_DISTANCE_M)
    ck.positive("route.location_step_m", r["location_step_m"], limits.MAX_DISTANCE_M)
    locations = r["cell_length_m"] / r["location_step_m"]
    if locations * r["cells"] > limits.MAX_STATES:
        raise ck.fail("route.location_step_m", f"{locations * r['cells']:.4g} locations on the route, beyond "
                      f"the limit of {limits.MAX_STATES:,} states")
    if abs(locations - round(locations)) > 1e-9:
        raise ck.fail(
            "route.location_step_m",
            f"cell_length_m / location_step_m = {locations:g} must be a whole number of locations",
        )
    return Route(int(r["cells"]), float(r["cell_length_m"]), float(r["location_step_m"]))


def _iot(ck: _Checker, io: dict[str, Any], N: int) -> IoT:
    """[iot]: a probability and a node count per cell."""
    p = ck.number_list("iot.p", io["p"], N, integer=False)
    for i, pi in enumerate(p):
        if not 0.0 <= pi <= 1.0:
            raise ck.fail(f"iot.p[{i}]", f"expected a probability in [0, 1], got {pi!r}")
    nodes_raw = io["nodes_per_cell"]
    nodes = [nodes_raw] * N if isinstance(nodes_raw, int) else nodes_raw
    nodes = ck.number_list("iot.nodes_per_cell", nodes, N, integer=True)
    for i, k in enumerate(nodes):
        if k < 0:
            raise ck.fail(f"iot.nodes_per_cell[{i}]", f"expected a count >= 0, got {k}")
        ck.at_most(f"iot.nodes_per_cell[{i}]", k, limits.MAX_NODES_PER_CELL, " nodes")
    ck.at_most("iot.nodes_per_cell", sum(nodes), limits.MAX_NODES, " nodes in all")
    radio_range = io.get("radio_range_m", DEFAULT_RADIO_RANGE_M)
    ck.positive("iot.radio_range_m", radio_range)
    return IoT(tuple(float(x) for x in p), tuple(int(k) for k in nodes), float(radio_range))


def _uav(ck: _Checker, u: dict[str, Any], route: Route) -> UAV:
    """[uav]: speeds that advance a whole number of locations per slot, positive energy costs."""
    ck.positive("uav.slot_s", u["slot_s"], limits.MAX_SLOT_S)
    speeds = ck.number_list("uav.speeds_mps", u["speeds_mps"], None, integer=False)
    if not speeds:
        raise ck.fail("uav.speeds_mps", "expected at least one speed")
    ck.at_most("uav.speeds_mps", len(speeds), limits.MAX_SPEED_LEVELS, " speed levels")
    costs = ck.number_list("uav.energy_cost", u["energy_cost"], len(speeds), integer=True)
    for i, v in enumerate(speeds):
        ck.positive(f"uav.speeds_mps[{i}]", v, limits.MAX_SPEED_MPS)
        k = v * u["slot_s"] / route.location_step_m
        ck.at_most(f"uav.speeds_mps[{i}]", k, limits.MAX_ADVANCE, " locations per slot")
        if abs(k - round(k)) > 1e-9 or round(k) < 1:
            raise ck.fail(
                f"uav.speeds_mps[{i}]",
                f"{v:g} m/s advances {k:g} locations per slot "
                f"(speed · slot_s / location_step_m); it must be a positive whole number",
            )
    for i, m in enumerate(costs):
        if m < 1:
            raise ck.fail(f"uav.energy_cost[{i}]", f"expected a positive integer, got {m}")
        ck.at_most(f"uav.energy_cost[{i}]", m, limits.MAX_ENERGY_COST)
    if u["battery_units"] < 1:
        raise ck.fail("uav.battery_units", f"expected a positive integer, got {u['battery_units']}")
    states = route.global_locations * (u["battery_units"] + 2)
    if states > limits.MAX_STATES:
        raise ck.fail("uav.battery_units", f"{route.global_locations} locations × {u['battery_units']} "
                      f"energy units make {states:,} states, beyond the limit of {limits.MAX_STATES:,}")
    return UAV(float(u["slot_s"]), tuple(float(v) for v in speeds), tuple(costs), u["battery_units"])


def from_dict(data: dict[str, Any], source: str = "<memory>") -> Scenario:
    """Validate TOML-shaped data and build a `Scenario`; raise `ScenarioError` naming what is wrong."""
    ck = _Checker(source)
    name, tables = _tables(ck, data)
    route = _route(ck, tables["route"])
    iot = _iot(ck, tables["iot"], route.cells)
    uav = _uav(ck, tables["uav"], route)
    rw = tables["reward"]
    for key in ("omega", "w1", "w2"):
        ck.finite(f"reward.{key}", rw[key])
    reward = Reward(float(rw["omega"]), float(rw["w1"]), float(rw["w2"]))
    z = tables["charging"]["mean_slots"]
    if not (math.isfinite(z) and z >= 1.0):
        raise ck.fail(
            "charging.mean_slots",
            f"expected a mean charging time of at least 1 slot (geometric on 1, 2, ...), got {z!r}",
        )
    ck.at_most("charging.mean_slots", z, limits.MAX_MEAN_SLOTS, " slots")
    gamma = tables["learning"]["gamma"]
    if not 0.0 <= gamma < 1.0:
        raise ck.fail("learning.gamma", f"expected a discount in [0, 1), got {gamma!r}")

    flight = _flight(ck, data.get("flight"), route)
    vehicle = _vehicle(ck, data.get("vehicle"), flight)
    return Scenario(
        name=name,
        route=route,
        iot=iot,
        uav=uav,
        reward=reward,
        charging=Charging(float(z)),
        learning=Learning(float(gamma)),
        flight=flight,
        vehicle=vehicle,
        source=source,
    )


def default_route_ned(length_m: float) -> tuple[tuple[float, float], ...]:
    """A square of the route's closed length, first corner at the origin, flown north then east."""
    side = length_m / 4.0
    return ((0.0, 0.0), (side, 0.0), (side, side), (0.0, side))


def _flight(ck: _Checker, raw: Any, route: Route) -> Flight:
    default_corners = default_route_ned(route.length_m)
    side = route.length_m / 4.0
    if raw is None:
        # Station in the middle of the default square: every route point is within side/√2 of it.
        return Flight(20.0, default_corners, (side / 2.0, side / 2.0), 0.2)
    ck.typed("[flight]", raw, dict)
    for key in raw:
        if key not in _FLIGHT_KEYS:
            raise ck.fail(f"flight.{key}", f"unknown key (expected one of {', '.join(sorted(_FLIGHT_KEYS))})")
    altitude = ck.typed("flight.altitude_m", raw.get("altitude_m", 20.0), (int, float))
    ck.positive("flight.altitude_m", altitude, limits.MAX_ALTITUDE_M)
    corners_raw = raw.get("route_ned", [list(c) for c in default_corners])
    ck.typed("flight.route_ned", corners_raw, list)
    if len(corners_raw) < 2:
        raise ck.fail("flight.route_ned", f"expected at least 2 corner points, got {len(corners_raw)}")
    ck.at_most("flight.route_ned", len(corners_raw), limits.MAX_CELLS * 10, " corner points")
    corners = []
    for i, pt in enumerate(corners_raw):
        pair = ck.number_list(f"flight.route_ned[{i}]", pt, 2, integer=False)
        for j, x in enumerate(pair):
            ck.finite(f"flight.route_ned[{i}][{j}]", x, limits.MAX_DISTANCE_M)
        corners.append((float(pair[0]), float(pair[1])))
    closed = sum(
        math.dist(corners[i], corners[(i + 1) % len(corners)]) for i in range(len(corners))
    )
    if abs(closed - route.length_m) > ROUTE_LENGTH_TOLERANCE_M:
        raise ck.fail(
            "flight.route_ned",
            f"closed route length is {closed:.2f} m but cells · cell_length_m = {route.length_m:.2f} m "
            f"(tolerance {ROUTE_LENGTH_TOLERANCE_M} m)",
        )
    station_raw = raw.get("station_ned", [side / 2.0, side / 2.0])
    station = ck.number_list("flight.station_ned", station_raw, 2, integer=False)
    for j, x in enumerate(station):
        ck.finite(f"flight.station_ned[{j}]", x, limits.MAX_DISTANCE_M)
    reserve = ck.typed("flight.battery_reserve", raw.get("battery_reserve", 0.2), (int, float))
    if not 0.0 <= reserve < 1.0:
        raise ck.fail("flight.battery_reserve", f"expected a fraction in [0, 1), got {reserve!r}")
    return Flight(float(altitude), tuple(corners), (float(station[0]), float(station[1])), float(reserve))


def _vehicle(ck: _Checker, raw: Any, flight: Flight) -> Vehicle:
    if raw is None:
        raw = {}
    ck.typed("[vehicle]", raw, dict)
    values: dict[str, float] = {}
    for key, value in raw.items():
        if key not in _VEHICLE_KEYS:
            raise ck.fail(f"vehicle.{key}", f"unknown key (expected one of {', '.join(_VEHICLE_KEYS)})")
        ck.typed(f"vehicle.{key}", value, (int, float))
        if key in ("transit_speed_mps", "slack_s", "rearm_s", "spoolup_s", "disarm_s"):
            if not (math.isfinite(value) and value >= 0):
                raise ck.fail(f"vehicle.{key}", f"expected a value >= 0, got {value!r}")
        else:
            ck.positive(f"vehicle.{key}", value)
        values[key] = float(value)
    vehicle = Vehicle(**values)
    if vehicle.handover_m >= flight.altitude_m:
        raise ck.fail("vehicle.handover_m",
                      f"{vehicle.handover_m:g} m must be below the route's altitude {flight.altitude_m:g} m")
    return vehicle


def load(path: str | Path) -> Scenario:
    """Load a scenario file. A bare name (`paper`) finds a shipped scenario."""
    p = resolve(path)
    try:
        raw = read_bounded(p, limits.MAX_SCENARIO_BYTES)
    except InputFileError as exc:
        raise ScenarioError(f"{path}: cannot read scenario file ({exc.reason})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: malformed TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{p}: malformed TOML: nested too deeply") from None
    return from_dict(data, source=str(p))


def resolve(path: str | Path) -> Path:
    """A path as given, or the shipped scenario of that name."""
    p = Path(path)
    if p.exists() or p.suffix or "/" in str(path):
        return p
    shipped = SHIPPED_DIR / f"{path}.toml"
    return shipped if shipped.exists() else p


def shipped() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return sorted(f.stem for f in SHIPPED_DIR.glob("*.toml"))
