"""`companion fly` and `companion demo` refuse bad input with one clear error naming what was wrong
(exit 2), before connecting or starting anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.cli import main
from policies.artifacts.artifact import write_artifact
from policies.exact.baselines import fixed_speed
from policies.world.scenario import load


@pytest.fixture
def tiny_artifact(tmp_path: Path) -> Path:
    tiny = load("tiny")
    return write_artifact(tmp_path / "tiny", tiny, fixed_speed(tiny, 0), algorithm="fixed-speed",
                          objective="average", hyperparameters={"level": 0}, steps=None, seed=None)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "nowhere"], "nowhere"),
        (["--scenario", "paper"], "route.cells: artifact 2, scenario 4"),
        (["--scenario", "tiny", "--mqtt", "http://x"], "scheme 'http'"),
        (["--scenario", "tiny", "--mqtt", "mqtt://127.0.0.1:1", "--ground-mqtt", "mqtt://h:x"],
         "mqtt://h:x"),
        (["--scenario", "tiny", "--ground-mqtt", "mqtt://127.0.0.1:1883"], "--ground-mqtt needs --mqtt"),
    ],
)
def test_bad_input_is_refused_with_a_message_naming_it(
    args: list[str], message: str, tiny_artifact: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["fly", "--policy", str(tiny_artifact), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("companion: error: ")
    assert message in err


def test_a_missing_policy_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "no-such-policy.json"
    assert main(["fly", "--scenario", "tiny", "--policy", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


@pytest.mark.parametrize("policy", ["fixed:2", "fixed:x"])
def test_a_bad_fixed_level_is_refused_before_connecting(
        policy: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # No autopilot listens on this link: refusing takes no time, connecting would wait for one.
    assert main(["fly", "--scenario", "tiny", "--policy", policy, "--connect", "udpin://0.0.0.0:1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("companion: error: ") and policy in err and len(err.splitlines()) == 1
    assert main(["demo", "--scenario", "tiny", "--policy", policy, "--out", str(tmp_path / "demo")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("companion demo: error: ") and policy in err and len(err.splitlines()) == 1
    assert not (tmp_path / "demo" / "truth.jsonl").exists()  # the mock never started


def _table_with_level(tiny_artifact: Path, tmp_path: Path, level: object) -> Path:
    import json

    from policies.artifacts.artifact import read_artifact
    from policies.artifacts.table import actions_checksum, table_document

    document = table_document(read_artifact(tiny_artifact))
    document["actions"][0][1] = level
    document["actions_sha256"] = actions_checksum(document["actions"])
    path = tmp_path / f"table-{type(level).__name__}.json"
    path.write_text(json.dumps(document))
    return path


def test_the_campaigns_cases_end_in_one_error_line_before_connecting(
        tiny_artifact: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 12: each is refused with exit 2 and one line naming it; nothing connects (the flight would
    wait for an autopilot that is not there, so any case not refused up front fails by timeout)."""
    not_a_store = tmp_path / "not-a-store.sqlite"
    not_a_store.write_text("this is not SQLite")
    zero = tmp_path / "zero"
    zero.mkdir()
    (zero / "manifest.json").symlink_to("/dev/zero")
    (zero / "policy.npz").write_bytes(b"")
    mqtt = ["--mqtt", "mqtt://127.0.0.1:1"]
    cases = [
        (["--connect", "udp:/nowhere"], "--connect 'udp:/nowhere': expected udpin://HOST:PORT"),
        (["--connect", "udpin://0.0.0.0:99999"], "the port must be in 1..65535"),
        (["--connect", "tcpout://:5760"], "expected udpin://HOST:PORT"),
        (["--uav-id", "a/#"], "uav id 'a/#': use lowercase letters"),
        (["--uav-id", "nodes"], "not nodes or ground"),
        (["--speedup", "0"], "argument --speedup"),
        (["--speedup", "nan"], "argument --speedup"),
        (["--speedup", "-3"], "argument --speedup"),
        (["--charges", "0"], "argument --charges"),
        (["--charges", "-1"], "argument --charges"),
        (["--slots", "-5"], "argument --slots"),
        (["--slot-log", "/proc/x/slots.jsonl"], "/proc/x/slots.jsonl: cannot write"),
        ([*mqtt, "--store", "/proc/x/p.sqlite"], "--store /proc/x/p.sqlite: cannot write"),
        ([*mqtt, "--store", str(not_a_store)], "not a packet store"),
        ([*mqtt, "--store", str(tmp_path)], "is a directory, expected a file"),
        (["--mqtt", "mqtt://user:hunter2@127.0.0.1:99999"], "--mqtt: MQTT URL 'mqtt://user:***@127.0.0.1:99999'"),
        (["--mqtt", "mqtts://127.0.0.1?ca=/nowhere.pem"], "ca=/nowhere.pem: no such file"),
        ([*mqtt, "--ground-mqtt", "ftp://ground"], "--ground-mqtt: MQTT URL 'ftp://ground'"),
        (["--iot-key-file", str(tmp_path / "none.key")], "cannot read the fleet key"),
    ]
    for extra, message in cases:
        code = main(["fly", "--scenario", "tiny", "--policy", str(tiny_artifact), *extra])
        err = capsys.readouterr().err
        assert code == 2, (extra, err)
        errors = [line for line in err.splitlines() if "error:" in line]
        assert len(errors) == 1 and message in errors[0], (extra, err)
        assert "Traceback" not in err and "hunter2" not in err
    tables = [_table_with_level(tiny_artifact, tmp_path, level) for level in (1.7, True, "1")]
    policies = [(zero, "not a regular file"), *((t, "is not an integer speed level") for t in tables)]
    for policy, message in policies:
        assert main(["fly", "--scenario", "tiny", "--policy", str(policy)]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, err


def test_the_demos_bad_options_end_in_one_error_line(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    cases = [(["--speedup", "nan"], "argument --speedup"), (["--charges", "0"], "argument --charges"),
             (["--seed", "-1"], "argument --seed"), (["--out", "/proc/x/demo"], "cannot write"),
             (["--mqtt", "mqtt://h:0"], "the port is not a number"),
             (["--scenario", "/dev/zero"], "not a regular file")]
    for extra, message in cases:
        argv = ["demo", "--scenario", "tiny", "--out", str(tmp_path / "demo"), *extra]
        assert main(argv) == 2, extra
        err = capsys.readouterr().err
        errors = [line for line in err.splitlines() if "error:" in line]
        assert len(errors) == 1 and message in errors[0], (extra, err)


def test_a_flight_over_mavsdk_does_not_import_pymavlink() -> None:
    """pymavlink is for the signed link only (`--mavlink-key-file`): bench/companion_startup.py."""
    import subprocess
    import sys

    code = ("import sys, companion.cli, companion.run, companion.vehicle; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pymavlink'))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"
