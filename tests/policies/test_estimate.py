"""The flight estimator on hand-made slot logs, its Beta quantiles, and `policies calibrate`."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path
from typing import Any

import pytest

from policies.cli import main
from policies.estimate import EstimateError, FlightEstimator, Prior, away_overhead, calibrated, to_toml
from policies.estimate.beta import beta_quantile, regularized_beta
from policies.exact.evaluation import model_of
from policies.world.scenario import from_dict, load


def route(slot: int, cell: int, energy: int, level: int, *, cell_length_m: float = 20.0,
          **extra: Any) -> dict[str, Any]:
    """A route slot measured 2.5 m into `cell` (tiny's cells are 20 m long; pass paper's 60)."""
    return {"slot": slot, "autopilot_time_s": float(slot), "kind": "route", "global_location": cell * 4,
            "cell": cell, "location": 0, "energy": energy, "speed_level": level,
            "along_m": cell * cell_length_m + 2.5, "cross_m": 0.2, "faults": [], **extra}


def packets(slot: int, d: int, *, other: int = 0, complete: bool = True) -> dict[str, Any]:
    return {"kind": "packets", "slot": slot, "packets": d, "other_cells": other, "complete": complete}


# -- Beta quantiles ----------------------------------------------------------------------------------

@pytest.mark.parametrize("q", [0.025, 0.3, 0.5, 0.975])
def test_beta_quantiles_of_closed_forms(q: float) -> None:
    assert beta_quantile(q, 1.0, 1.0) == pytest.approx(q, abs=1e-12)
    assert beta_quantile(q, 3.0, 1.0) == pytest.approx(q ** (1 / 3), abs=1e-12)
    assert beta_quantile(q, 1.0, 4.0) == pytest.approx(1 - (1 - q) ** (1 / 4), abs=1e-12)


def test_beta_cdf_against_a_binomial_sum() -> None:
    # I_x(k, n − k + 1) = P(Binomial(n, x) ≥ k).
    n, k, x = 30, 7, 0.2
    tail = sum(math.comb(n, j) * x**j * (1 - x) ** (n - j) for j in range(k, n + 1))
    assert regularized_beta(x, k, n - k + 1) == pytest.approx(tail, rel=1e-10)
    assert beta_quantile(0.5, 500.0, 500.0) == pytest.approx(0.5, abs=1e-12)


# -- p per cell -------------------------------------------------------------------------------------

def test_posterior_counts_the_packets_of_each_slot_over_its_cell() -> None:
    tiny = load("tiny")  # K = 8 per cell, p = (0.05, 0.6)
    est = FlightEstimator(tiny, Prior.uniform(tiny))
    est.observe_all([route(1, 0, 12, 0), route(2, 1, 11, 0), packets(1, 1), route(3, 1, 10, 1),
                     packets(2, 5), packets(3, 6)])
    e = est.estimates()
    assert (e.cells[0].slots, e.cells[0].packets) == (1, 1)
    assert (e.cells[1].slots, e.cells[1].packets) == (2, 11)
    assert e.p[0] == pytest.approx((1 + 1) / (2 + 8))
    assert e.p[1] == pytest.approx((1 + 11) / (2 + 16))
    lo, hi = e.p_interval[1]
    assert lo == pytest.approx(beta_quantile(0.025, 12, 6))
    assert hi == pytest.approx(beta_quantile(0.975, 12, 6))


def test_a_cell_never_flown_keeps_its_prior() -> None:
    tiny = load("tiny")
    est = FlightEstimator(tiny, Prior.from_scenario(tiny, weight=20.0))
    est.observe_all([route(1, 1, 12, 0), packets(1, 4)])
    cell0 = est.estimates().cells[0]
    assert cell0.slots == 0 and cell0.mean == pytest.approx(0.05)
    assert (cell0.low, cell0.high) == pytest.approx((beta_quantile(0.025, 1.0, 19.0),
                                                      beta_quantile(0.975, 1.0, 19.0)))


def test_bad_slots_are_excluded_and_counted_not_taken_for_zero_packets() -> None:
    tiny = load("tiny")
    est = FlightEstimator(tiny, Prior.uniform(tiny))
    est.observe_all([
        route(1, 1, 12, 0), packets(1, 0, complete=False),      # a broker outage hid its packets
        route(2, 1, 11, 0), packets(2, 3, other=2),             # packets of cell 0 too: cell misread
        route(3, 1, 10, 0, cross_m=7.5), packets(3, 0),         # outside the band where nodes are heard
        route(4, 1, 9, 0, faults=["off_route"]), packets(4, 0),
        route(5, 1, 8, 0), packets(5, 9),                       # more than K = 8 nodes can send
        packets(40, 2),                                          # no route slot 40
        route(6, 1, 7, 0), packets(6, 5),                       # the one good slot
    ])
    e = est.estimates()
    assert (e.cells[1].slots, e.cells[1].packets) == (1, 5)
    assert e.excluded == {"cell_mismatch": 1, "energy_off_route": 2, "off_band": 2, "packets_incomplete": 1,
                          "packets_out_of_range": 1, "packets_without_route_slot": 1}



def test_a_slot_starting_at_a_cell_boundary_is_not_attributed() -> None:
    """A slot whose measured start lies in the neighbouring cell, or within `boundary_m` of a boundary,
    is excluded whatever its packets: over the neighbour's nodes a slot that heard none of them looks
    like a clean zero of its own cell (flown so: corridor6, docs/adaptive.md)."""
    tiny = load("tiny")  # cells of 20 m: cell 1 is along 20..40 m, then the route wraps to cell 0
    est = FlightEstimator(tiny, Prior.uniform(tiny))
    est.observe_all([
        route(1, 1, 12, 0, along_m=40.3), packets(1, 0),    # measured in cell 0 (past the wrap)
        route(2, 1, 11, 0, along_m=19.8), packets(2, 0),    # measured in cell 0, before the boundary
        route(3, 1, 10, 0, along_m=20.4), packets(3, 0),    # in cell 1, but within 0.5 m of its start
        route(4, 0, 9, 0, along_m=39.9), packets(4, 0),     # cell 0's nodes at 39.9 m: cell 1's end
        route(5, 1, 8, 0, along_m=20.6), packets(5, 3),     # 0.6 m into cell 1: counted
        route(6, 1, 7, 0, along_m=None), packets(6, 2),     # no position recorded: counted
        route(7, 0, 6, 0, along_m=0.5), packets(7, 1),      # exactly boundary_m into cell 0: counted
    ])
    e = est.estimates()
    assert e.excluded == {"at_cell_boundary": 4}
    assert (e.cells[0].slots, e.cells[0].packets) == (1, 1)
    assert (e.cells[1].slots, e.cells[1].packets) == (2, 5)
    loose = FlightEstimator(tiny, Prior.uniform(tiny), boundary_m=0.0)
    loose.observe_all([route(3, 1, 10, 0, along_m=20.4), packets(3, 0), route(4, 1, 9, 0, along_m=19.9),
                       packets(4, 0)])
    assert loose.estimates().excluded == {"at_cell_boundary": 1}  # only the one measured in cell 0
    with pytest.raises(EstimateError, match="boundary_m"):
        FlightEstimator(tiny, boundary_m=-1.0)
    assert est.snapshot().boundary_m == est.boundary_m

def test_converges_on_binomial_draws_and_its_interval_covers() -> None:
    paper = load("paper")
    true_p = (0.6, 0.15, 0.1, 0.25)  # paper's p rotated: the prior is wrong
    rng = random.Random(7)
    est = FlightEstimator(paper)
    covered = 0
    for run in range(20):
        est = FlightEstimator(paper)
        for k in range(800):
            c = k % 4
            est.observe(route(k + run * 10_000, c, 100, 0, cell_length_m=60.0))
            est.observe(packets(k + run * 10_000, sum(rng.random() < true_p[c] for _ in range(16))))
        e = est.estimates()
        covered += sum(lo <= p <= hi for p, (lo, hi) in zip(true_p, e.p_interval, strict=True))
        assert max(abs(a - b) for a, b in zip(e.p, true_p, strict=True)) < 0.05
    assert covered >= 0.85 * 80  # 95% intervals: 76 of 80 expected


# -- time away and energy ---------------------------------------------------------------------------

def test_time_away_and_energy_per_level() -> None:
    tiny = load("tiny")
    est = FlightEstimator(tiny, world="paper")
    log = [route(1, 0, 6, 1), route(2, 0, 4, 0), route(3, 0, 3, 1), route(4, 0, 1, 0),
           {"slot": 5, "kind": "depleted", "global_location": 4, "energy": 0}]
    log += [{"slot": k, "kind": "away"} for k in range(6, 12)]
    log += [route(12, 0, 12, 1), route(13, 1, 10, 0), route(14, 1, 9, 1), route(15, 1, 7, 0),
            {"slot": 16, "kind": "no_state"}, route(17, 1, 6, 0),
            route(18, 1, 5, 1, faults=["battery_unknown"]), route(19, 1, 3, 0), route(20, 1, 4, 0)]
    est.observe_all(log)
    e = est.estimates()
    assert (e.away_slots.samples, e.away_slots.mean) == (1, 7.0) and e.away_slots.low is None
    assert (e.swap_slots.samples, e.swap_slots.mean) == (1, 6.0)  # less the depleted slot
    # level 1: 6→4, 3→1, 12→10, 9→7; level 0: 4→3, 10→9 (1→depleted clipped; 17, 18 battery
    # unknown; 3→4 rose)
    assert (e.energy[1].samples, e.energy[1].mean) == (4, 2.0)
    assert (e.energy[0].samples, e.energy[0].mean) == (2, 1.0)
    assert e.energy[1].low == pytest.approx(2.0) and e.energy[1].high == pytest.approx(2.0)
    assert e.excluded["energy_unknown"] == 2 and e.excluded["energy_rose"] == 1


def test_saved_state_goes_on_learning_exactly() -> None:
    paper = load("paper")
    rng = random.Random(3)
    log: list[dict[str, Any]] = []
    for k in range(300):
        log += [route(k, k % 4, 120 - k % 50, k % 3, cell_length_m=60.0), packets(k, rng.randrange(17))]
    whole = FlightEstimator(paper)
    whole.observe_all(log[:300])
    whole.new_flight()  # a restart is a new flight: what was in progress is not carried over
    whole.observe_all(log[300:])
    first = FlightEstimator(paper)
    first.observe_all(log[:300])
    again = FlightEstimator(paper)
    again.restore(json.loads(json.dumps(first.state())))
    again.observe_all(log[300:])
    assert again.estimates() == whole.estimates()
    with pytest.raises(EstimateError, match="do not fit"):
        FlightEstimator(load("tiny")).restore(first.state())


def test_a_record_of_the_wrong_shape_is_named() -> None:
    est = FlightEstimator(load("tiny"))
    with pytest.raises(EstimateError, match="'slot' must be an integer"):
        est.observe({"kind": "route", "slot": "7", "cell": 0})
    with pytest.raises(EstimateError, match="kind 'bogus'"):
        est.observe({"kind": "bogus"})


# -- calibrated scenarios and the command ------------------------------------------------------------

@pytest.mark.parametrize("name", ["paper", "tiny"])
def test_a_scenario_written_as_toml_reads_back_equal(name: str, tmp_path: Path) -> None:
    scenario = load(name)
    path = tmp_path / "s.toml"
    path.write_text(to_toml(scenario, "header\nline two"))
    assert load(path) == scenario


def test_calibrated_scenario_carries_the_estimates() -> None:
    tiny = load("tiny")
    est = FlightEstimator(tiny, Prior.uniform(tiny), world="paper")
    est.observe_all([route(1, 0, 12, 1), packets(1, 2), route(2, 0, 9, 0), packets(2, 0),
                     {"slot": 3, "kind": "depleted", "global_location": 0, "energy": 0}, route(13, 0, 12, 0)])
    world = calibrated(tiny, est.estimates())
    assert world.iot.p == est.estimates().p
    assert world.charging.mean_slots == 9.0  # 10 slots away − the depleted slot (the paper's world)
    assert world.uav.energy_cost == (1, 2)   # the model's m_a unless asked
    learned = calibrated(tiny, est.estimates(), learn_energy=True)
    assert learned.uav.energy_cost == (1, 3)  # level 1 measured 3 units; level 0 never measured: prior's
    assert world.route == tiny.route and world.flight == tiny.flight
    assert from_dict(world.to_dict()) == world


def test_calibrate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "slots.jsonl"
    records = [route(1, 0, 12, 1), packets(1, 2), route(2, 1, 10, 0), packets(2, 6)]
    log.write_text("".join(json.dumps(r) + "\n" for r in records))
    out = tmp_path / "cal.toml"
    assert main([ "calibrate", str(log), "--scenario", "tiny", "--out", str(out), "--prior", "uniform"]) == 0
    text = capsys.readouterr().out
    assert "cell 1: p = 0.7000" in text and "[" in text  # (1 + 6) / (2 + 8)
    world = load(out)
    assert world.iot.p == pytest.approx((0.3, 0.7)) and world.uav.energy_cost == (1, 2)
    assert main(["calibrate", str(log), "--scenario", "tiny", "--json"]) == 0
    document = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert document["estimates"]["cells"][1]["packets"] == 6


def test_calibrate_names_the_bad_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "slots.jsonl"
    log.write_text(json.dumps(route(1, 0, 12, 1)) + "\n" + '{"kind": "packets", "slot": 1}\n')
    assert main(["calibrate", str(log), "--scenario", "tiny"]) == 2
    err = capsys.readouterr().err
    assert f"{log}:2" in err and "'packets' must be an integer" in err
    assert main(["calibrate", str(tmp_path / "none.jsonl"), "--scenario", "tiny"]) == 2
    assert "no such slot log" in capsys.readouterr().err


def test_the_flight_world_reads_the_swap_past_its_flight_out_and_back_from_where_the_uav_left() -> None:
    tiny = load("tiny")
    model = model_of(tiny, "flight")
    out_back = model.out_slots + model.back_slots  # 6 + 6 on tiny, at every g
    assert away_overhead(tiny, "flight") == tuple(int(x) for x in out_back)
    assert away_overhead(tiny, "paper") == (1,) * tiny.G
    assert FlightEstimator(tiny).overhead == away_overhead(tiny, "flight")  # the default, as flown
    est = FlightEstimator(tiny)
    est.observe_all([route(1, 0, 6, 1), {"slot": 2, "kind": "depleted", "global_location": 5, "energy": 5},
                     route(2 + int(out_back[5]) + 4, 1, 7, 0)])
    e = est.estimates()
    assert (e.swap_slots.samples, e.swap_slots.mean) == (1, 4.0)
    assert calibrated(tiny, e).charging.mean_slots == 4.0
    with pytest.raises(ValueError, match="world 'moon'"):
        FlightEstimator(tiny, world="moon")  # type: ignore[arg-type]


def test_calibrate_reads_the_time_away_in_the_world_asked(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "slots.jsonl"
    records = [route(1, 0, 6, 0), {"slot": 2, "kind": "depleted", "global_location": 0, "energy": 5},
               route(2 + 12 + 3, 0, 6, 0)]  # tiny's out 6 + back 6, and a swap of 3
    log.write_text("".join(json.dumps(r) + "\n" for r in records))
    assert main(["calibrate", str(log), "--scenario", "tiny", "--json"]) == 0
    flight = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (flight["world"], flight["away_slots"], flight["swap_slots"]) == ("flight", 15.0, 3.0)
    assert main(["calibrate", str(log), "--scenario", "tiny", "--world", "paper", "--json"]) == 0
    paper = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (paper["world"], paper["swap_slots"]) == ("paper", 14.0)


def test_swap_time_is_the_time_away_less_the_worlds_flight_out_and_back() -> None:
    tiny = load("tiny")
    est = FlightEstimator(tiny, overhead=[10 + g for g in range(tiny.G)])
    est.observe_all([route(1, 0, 1, 0), {"slot": 2, "kind": "depleted", "global_location": 3, "energy": 0},
                     route(30, 0, 12, 0), {"slot": 31, "kind": "depleted", "energy": 0}, route(40, 0, 12, 0)])
    e = est.estimates()
    assert (e.away_slots.samples, e.swap_slots.samples, e.swap_slots.mean) == (2, 1, 28 - 13)
    assert e.excluded["swap_location_unknown"] == 1
    assert calibrated(tiny, e).charging.mean_slots == 15.0
