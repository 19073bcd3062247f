"""Three UAVs fly while their ground station is killed and restarted and the ground broker restarts.

Each UAV has a broker of its own for its IoT nodes (as a UAV's radio hears only its own nodes) and
forwards what it stored to one ground broker; `ground serve` stores everything in a real PostgreSQL.
Counted from the ground database at the end: every packet the mocks published, each exactly once.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from companion_process import CompanionProcess, wait_until
from ground_process import GROUND_BROKER, GroundProcess
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker

from companion.ports import free_port
from ground.db.database import open_database

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

SPEEDUP = 5.0
UAVS = ("uav1", "uav2", "uav3")


def ground_packets(url: str) -> dict[str, int]:
    with open_database(url) as db:
        return {uav: int(n) for uav, n in db.query("SELECT uav, COUNT(*) FROM packet GROUP BY uav")}


def test_three_uavs_lose_no_packet_across_a_ground_kill_and_a_broker_restart(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto_factory: Callable[..., MosquittoBroker], ground_factory: Callable[..., GroundProcess],
    postgres_url: str, tiny_policy: Path,
) -> None:
    # Persistence: the ground's session and the messages queued for it survive the broker's restart.
    ground_broker = mosquitto_factory(persistence=True, extra=GROUND_BROKER)
    ground = ground_factory(ground_broker.url, postgres_url, extra=["--scenario", "tiny"])
    companions: dict[str, CompanionProcess] = {}
    mocks: dict[str, MockAutopilot] = {}
    for i, uav in enumerate(UAVS):
        onboard = mosquitto_factory()
        port = free_port("udp")
        companions[uav] = companion_factory(port, tiny_policy, mqtt=onboard.url, extra=[
            "--keep-collecting", "--ground-mqtt", ground_broker.url, "--uav-id", uav])
        mocks[uav] = mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny",
                                            speedup=SPEEDUP, seed=20 + i, mqtt=onboard.url)
    wait_until(lambda: all(ground_packets(postgres_url).get(uav, 0) >= 3 for uav in UAVS), 60,
               "packets of every UAV in the ground database")

    # The ground dies mid-flight (SIGKILL: batches being committed or acked are cut short) ...
    ground.kill()
    before = ground_packets(postgres_url)
    # (Totals, not each UAV: one whose flight a loaded machine cut short collects nothing more, and
    # the ground must still hold all it collected.)
    def collected() -> int:
        return sum(companion.stored_packets() for companion in companions.values())

    wait_until(lambda: collected() >= sum(before.values()) + 15, 60,
               "more packets collected while the ground is down")
    ground.start()
    wait_until(lambda: sum(ground_packets(postgres_url).values()) >= sum(before.values()) + 15, 60,
               "the ground to catch up after its restart")

    # ... and the ground broker restarts (SIGTERM: it saves sessions and queues, and reads them back).
    ground_broker.restart()
    after = ground_packets(postgres_url)
    wait_until(lambda: sum(ground_packets(postgres_url).values()) >= sum(after.values()) + 10, 60,
               "packets in the ground database after the broker's restart")

    # The nodes fall silent, their last packets leave the mocks, and the mocks stop: the companions,
    # their autopilots gone, pass every packet on to the ground.
    published: dict[str, int] = {}
    for uav, mock in mocks.items():
        assert mock.control({"fault": "iot_stop"})["ok"]
        wait_until(lambda mock=mock: mock.status()["packets_pending"] == 0, 30, "the mock's last packets out")
        summary = mock.stop()
        assert summary is not None
        published[uav] = int(summary["packets_published"])
    wait_until(lambda: ground_packets(postgres_url) == published, 60,
               f"the ground database to hold every published packet ({published})")
    with open_database(postgres_url) as db:
        total, distinct = db.query("SELECT COUNT(*), COUNT(DISTINCT (uav, node, seq)) FROM packet")[0]
    assert total == distinct == sum(published.values())
    assert ground.starts == 2
    # Each companion stops on SIGTERM, whatever it was doing when its autopilot went (a command to a
    # dead link waits at most COMMAND_ANSWER_S): the collector, the forwarder and the reporter drain in
    # turn, each within its own bound (about 20 s together when the brokers are slow to answer, as on
    # a loaded machine just after the ground broker's restart).
    for companion in companions.values():
        companion.terminate()
    for companion in companions.values():
        companion.wait(timeout=60)
