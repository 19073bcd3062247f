"""The flight plot: records read into tracks with the right charges and time away, and a PNG written."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from companion.report.plot import (
    FlightLogError,
    main,
    read_slot_log,
    read_truth_log,
    write_flight_plot,
)
from policies.world.scenario import load

TINY = load("tiny")  # square route 10 m × 10 m, station at (5, 5), E = 12


def write_lines(path: Path, records: list[dict[str, Any]]) -> Path:
    path.write_text("".join(json.dumps(record) + "\n" for record in records))
    return path


def truth_records() -> list[dict[str, Any]]:
    """Six slots on the route, three away around a battery swap at t = 7.5, two back on the route."""
    records: list[dict[str, Any]] = [{"kind": "start", "schema": "fast-or-slow/mock-truth/1", "t": 0.0}]
    for t in range(11):
        on_route = not 6 <= t <= 8
        records.append({"kind": "slot", "t": float(t), "slot": t, "north": float(t % 10), "east": 0.0,
                        "speed_mps": 5.0 if on_route else 2.0, "energy_units": 12 - t if t < 6 else 12,
                        "over_route": on_route})
    records.insert(9, {"kind": "event", "t": 7.5, "event": "battery_swapped", "slots": 2})
    return records


def slot_records() -> list[dict[str, Any]]:
    kinds = ["route"] * 5 + ["depleted", "away", "away", "away"] + ["route"] * 2
    return [{"slot": k, "autopilot_time_s": float(k), "kind": kind, "energy": (12 - k if k < 6 else 12),
             "speed_level": 0 if kind == "route" else None, "along_m": 5.0 * k if kind == "route" else None}
            for k, kind in enumerate(kinds)]


def test_truth_log_gives_positions_swaps_and_the_time_away(tmp_path: Path) -> None:
    track = read_truth_log(write_lines(tmp_path / "truth.jsonl", truth_records()))
    assert len(track.points) == 11
    assert track.charges == (7.5,)
    assert track.away == ((6.0, 9.0),)
    assert track.energy[3] == (3.0, 9.0)


def test_slot_log_places_the_companion_on_the_route(tmp_path: Path) -> None:
    track = read_slot_log(write_lines(tmp_path / "slots.jsonl", slot_records()), TINY)
    assert [p.t for p in track.points] == [0.0, 1.0, 2.0, 3.0, 4.0, 9.0, 10.0]
    assert all(p.speed_mps == TINY.uav.speeds_mps[0] for p in track.points)
    assert (track.points[0].north, track.points[0].east) == pytest.approx(TINY.flight.route_ned[0])
    assert track.away == ((5.0, 9.0),)
    assert track.energy[6] == (6.0, None)  # away: no energy claimed, so the line breaks


def test_writes_a_png_from_either_record_or_both(tmp_path: Path) -> None:
    truth = write_lines(tmp_path / "truth.jsonl", truth_records())
    slots = write_lines(tmp_path / "slots.jsonl", slot_records())
    for name, (t, s) in {"both": (truth, slots), "truth": (truth, None), "slots": (None, slots)}.items():
        out = write_flight_plot(TINY, t, s, tmp_path / f"{name}.png")
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_a_bad_record_is_named_by_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "truth.jsonl"
    path.write_text(json.dumps(truth_records()[1]) + "\n{not json\n")
    with pytest.raises(FlightLogError, match=r"truth.jsonl:2: not JSON"):
        read_truth_log(path)
    path.write_text(json.dumps({"kind": "slot", "t": "soon", "north": 0, "east": 0}) + "\n")
    with pytest.raises(FlightLogError, match=r"truth.jsonl:1: field 't' must be a number, got 'soon'"):
        read_truth_log(path)
    with pytest.raises(FlightLogError, match=r"no slot records"):
        read_truth_log(write_lines(path, [{"kind": "start", "t": 0.0}]))


def test_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truth = write_lines(tmp_path / "truth.jsonl", truth_records())
    assert main(["--scenario", "tiny", "--truth", str(truth), "--out", str(tmp_path / "f.png")]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "f.png")
    with pytest.raises(SystemExit) as stop:
        main(["--scenario", "tiny", "--truth", str(tmp_path / "missing.jsonl"), "--out", str(tmp_path / "g")])
    assert stop.value.code == 2
    assert "missing.jsonl: cannot read" in capsys.readouterr().err
