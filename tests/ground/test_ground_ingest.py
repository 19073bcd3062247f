"""`ground serve` against a real mosquitto: nothing lost, nothing doubled, acked only once committed."""

from __future__ import annotations

import re
import threading
from collections.abc import Callable

import pytest
from ground_process import GROUND_BROKER, GroundProcess, data_message, publish, wait_until
from mqtt_broker import MosquittoBroker

from ground.db.database import open_database


def count(url: str, sql: str = "SELECT COUNT(*) FROM packet") -> int:
    with open_database(url) as db:
        return int(db.query(sql)[0][0])


def distinct(url: str) -> int:
    return count(url, "SELECT COUNT(*) FROM (SELECT DISTINCT uav, node, seq FROM packet) AS d")


def test_a_ground_killed_while_packets_flow_loses_none_and_doubles_none(
    database_url: str, mosquitto_factory: Callable[..., MosquittoBroker],
    ground_factory: Callable[..., GroundProcess],
) -> None:
    broker = mosquitto_factory(extra=GROUND_BROKER)
    ground = ground_factory(broker.url, database_url)
    messages = [data_message(uav, cell, node, seq, slot=seq) for uav in ("u1", "u2") for cell in range(2)
                for node in range(10) for seq in range(60)]  # 2400 packets
    half = len(messages) // 2
    publish(broker.port, messages[:half])
    # SIGKILL while the first half may still be committing or awaiting its acks.
    ground.kill()
    sender = threading.Thread(target=publish, args=(broker.port, messages[half:]))
    sender.start()  # queued by the broker for the ground's persistent session
    ground.start()
    sender.join()
    # A forwarder whose link dropped before its PUBACKs sends some again: still once each.
    publish(broker.port, messages[:300])
    wait_until(lambda: count(database_url) >= len(messages), 60, "every packet in the database")
    assert count(database_url) == distinct(database_url) == len(messages)


def test_nothing_is_acked_until_the_database_commits(
    postgres_url: str, mosquitto_factory: Callable[..., MosquittoBroker],
    ground_factory: Callable[..., GroundProcess],
) -> None:
    broker = mosquitto_factory(extra=GROUND_BROKER)
    ground = ground_factory(broker.url, postgres_url)
    with open_database(postgres_url) as db:  # every insert into packet fails, as a full disk would
        db.query("CREATE FUNCTION refuse() RETURNS trigger AS $$ BEGIN RAISE EXCEPTION 'disk full'; END $$"
                 " LANGUAGE plpgsql")
        db.query("CREATE TRIGGER refuse BEFORE INSERT ON packet FOR EACH ROW EXECUTE FUNCTION refuse()")
    messages = [data_message("u1", 0, node, seq, slot=seq) for node in range(10) for seq in range(20)]
    publish(broker.port, messages)
    wait_until(lambda: ground.stderr().count("the database failed") >= 2, 30, "the commit to fail twice")
    assert count(postgres_url) == 0
    with open_database(postgres_url) as db:
        db.query("DROP TRIGGER refuse ON packet")
    # The broker still held every message: sent again once the ground reconnected.
    wait_until(lambda: count(postgres_url) >= len(messages), 60, "every packet once the fault cleared")
    assert count(postgres_url) == distinct(postgres_url) == len(messages)


@pytest.mark.parametrize("persistence", [True])
def test_a_broker_restart_loses_nothing_queued_for_the_ground(
    postgres_url: str, mosquitto_factory: Callable[..., MosquittoBroker],
    ground_factory: Callable[..., GroundProcess], persistence: bool,
) -> None:
    broker = mosquitto_factory(persistence=persistence, extra=GROUND_BROKER)
    ground = ground_factory(broker.url, postgres_url)
    ground.kill()
    messages = [data_message("u1", 1, node, seq, slot=seq) for node in range(10) for seq in range(50)]
    publish(broker.port, messages)  # queued for the ground's session, which is away
    broker.restart()  # SIGTERM: mosquitto saves its sessions and queues, and reads them back
    ground.start()
    wait_until(lambda: count(postgres_url) >= len(messages), 60, "the queued packets after the restart")
    assert count(postgres_url) == distinct(postgres_url) == len(messages)


def test_two_grounds_sharing_a_subscription_store_every_packet_once(
    postgres_url: str, mosquitto_factory: Callable[..., MosquittoBroker],
    ground_factory: Callable[..., GroundProcess],
) -> None:
    broker = mosquitto_factory(extra=GROUND_BROKER)
    # Each its own session, both in the share group "fleet".
    grounds = [ground_factory(broker.url, postgres_url,
                              extra=["--share", "fleet", "--client-id", f"ground-{name}", "--verbose"])
               for name in ("a", "b")]
    messages = [data_message(f"u{u}", 0, node, seq, slot=seq) for u in range(4) for node in range(10)
                for seq in range(50)]
    publish(broker.port, messages)
    wait_until(lambda: count(postgres_url) >= len(messages), 60, "every packet in the shared database")
    assert count(postgres_url) == distinct(postgres_url) == len(messages)
    for ground in grounds:  # the broker split the messages: each process committed a share
        assert re.search(r"[1-9][0-9]* new packet", ground.stderr())
