"""The return-to-charge state machine, phase by phase, against hand-made observations."""

from __future__ import annotations

from companion.flight.return_to_charge import Do, Observation, Phase, ReturnToCharge, RoutePoint
from policies.world.scenario import from_dict, load


def _handover_2m():
    d = load("tiny").to_dict()
    d["vehicle"]["handover_m"] = 2.0  # PX4-like default (tiny's own vehicle hands over at 1 m)
    return from_dict(d, source="tiny, handover 2 m")


TINY = _handover_2m()  # station at (5, 5), altitude 10 m, LAND and TAKEOFF handed over at 2 m
LEFT = RoutePoint(global_location=3, along_m=17.5, north_m=10.0, east_m=7.5)


def obs(north: float, east: float, *, down: float = -10.0, speed: float = 0.0, in_air: bool = True,
        full: bool = False) -> Observation:
    return Observation(north, east, down, speed, in_air, full)


def test_a_full_cycle_returns_to_the_point_left() -> None:
    rtc = ReturnToCharge(TINY, LEFT)
    assert [e.phase for e in rtc.take_events()] == [Phase.TO_STATION]

    step = rtc.step(obs(10.0, 7.5))
    assert step.do is Do.FLY_TO and (step.target_north_m, step.target_east_m) == (5.0, 5.0)
    assert step.target_altitude_m == 2.0  # descending on the way
    # Over the station but still moving, or still high: not yet.
    assert rtc.step(obs(5.0, 5.0, speed=3.0, down=-2.0)).do is Do.FLY_TO
    assert rtc.step(obs(5.0, 5.0, down=-6.0)).do is Do.FLY_TO
    assert rtc.step(obs(5.2, 5.1, down=-2.2)).do is Do.LAND
    assert rtc.phase is Phase.LANDING
    assert rtc.step(obs(5.2, 5.1, down=-4.0)).do is Do.WAIT
    assert rtc.step(obs(5.2, 5.1, down=0.0, in_air=False)).do is Do.WAIT
    assert rtc.phase is Phase.CHARGING
    assert rtc.step(obs(5.2, 5.1, down=0.0, in_air=False)).do is Do.WAIT
    assert rtc.step(obs(5.2, 5.1, down=0.0, in_air=False, full=True)).do is Do.TAKE_OFF
    assert rtc.phase is Phase.TAKING_OFF
    assert rtc.step(obs(5.2, 5.1, down=-1.0, full=True)).do is Do.WAIT
    # Two metres up the companion takes the climb over, flying back to the point left.
    step = rtc.step(obs(5.2, 5.1, down=-2.5, full=True))
    assert step.do is Do.FLY_TO and (step.target_north_m, step.target_east_m) == (10.0, 7.5)
    assert rtc.step(obs(8.0, 6.5, full=True)).do is Do.FLY_TO
    # Over the point but still climbing: not yet back.
    assert rtc.step(obs(10.0, 7.4, down=-6.0, full=True)).do is Do.FLY_TO
    assert rtc.step(obs(10.0, 7.4, full=True)).do is Do.RESUME
    assert rtc.phase is Phase.RESUMED

    events = rtc.take_events()
    assert [e.phase for e in events] == [Phase.LANDING, Phase.CHARGING, Phase.TAKING_OFF, Phase.TO_ROUTE,
                                         Phase.RESUMED]
    assert events[-1].details["g"] == 3
    assert rtc.take_events() == []


def test_charging_waits_for_the_swap_however_long() -> None:
    rtc = ReturnToCharge(TINY, LEFT)
    rtc.step(obs(5.0, 5.0, down=-2.0))
    rtc.step(obs(5.0, 5.0, down=0.0, in_air=False))
    for _ in range(100):
        assert rtc.step(obs(5.0, 5.0, down=0.0, in_air=False)).do is Do.WAIT
    assert rtc.phase is Phase.CHARGING


def test_landing_is_commanded_once() -> None:
    rtc = ReturnToCharge(TINY, LEFT)
    dos = [rtc.step(obs(5.0, 5.0, down=d)).do for d in (-2.0, -1.5, -1.0, -0.5)]
    assert dos == [Do.LAND, Do.WAIT, Do.WAIT, Do.WAIT]
