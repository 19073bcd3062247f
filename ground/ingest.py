"""Every UAV's topics off MQTT into the database; a message is acknowledged only once committed.

The session is persistent (a fixed client id, clean_session=False, QoS 1 subscriptions), so what the
broker delivered without getting our ack, and what arrived while we were away, is sent again when
we reconnect; the database keeps the first copy of each packet (unique uav, node, seq). The PUBACKs
go out only after the commit (`mqtt_session.py` says why the ground speaks MQTT itself rather than
through aiomqtt). Hence a packet the broker holds for us is either in the database or still held by
the broker, whatever happens to this process or to the database.

If the database cannot commit, nothing of the batch is acked: the ingest drops the MQTT connection,
reopens the database, and reconnects after a backoff; the broker sends the batch again.
Acking after the commit is also back-pressure: the broker sends at most its in-flight window ahead
of what is committed (mosquitto's `max_inflight_messages`; docs/ground.md says what to set).
"""

from __future__ import annotations

import asyncio
import logging
import sqlite3
import time
from collections.abc import Callable

import psycopg

from ground.broker import Backoff, BrokerAddress
from ground.db.database import Database, DatabaseError, Stored
from ground.messages import SUBSCRIPTIONS, Record, parse
from ground.mqtt_session import MqttSession, MqttSessionError

LOG = logging.getLogger(__name__)
DEFAULT_CLIENT_ID = "fastorslow-ground"


class Ingest:
    def __init__(
        self,
        open_database: Callable[[], Database],
        broker: BrokerAddress,
        *,
        client_id: str = DEFAULT_CLIENT_ID,
        share: str | None = None,
        on_stored: Callable[[Stored], None] | None = None,
        batch_limit: int = 5000,
        keepalive: int = 10,
        backoff: Backoff | None = None,
    ) -> None:
        self.keepalive = keepalive
        self.open_database = open_database
        self.broker = broker
        self.client_id = client_id
        # With a share group, several ground processes split the messages between them (MQTT shared
        # subscriptions, `$share/GROUP/…`, which mosquitto ≥ 2 offers to 3.1.1 clients too).
        self.topics = [f"$share/{share}/{t}" if share else t for t in SUBSCRIPTIONS]
        self.on_stored = on_stored
        self.batch_limit = batch_limit
        self.backoff = backoff or Backoff()
        self.database: Database | None = None
        self.subscribed = asyncio.Event()
        self.connections = 0
        self.packets_stored = 0
        self.duplicates = 0
        self.quarantined = 0
        self.batches = 0
        self.last_commit_s = 0.0

    async def run(self) -> None:
        """Ingest until cancelled, reconnecting whenever the broker or the database fails."""
        try:
            while True:
                try:
                    if self.database is None:
                        self.database = await asyncio.to_thread(self.open_database)
                    await self._session()
                except MqttSessionError as error:
                    LOG.warning("ground ingest: broker %s: %s", self.broker.url, error)
                except (DatabaseError, psycopg.Error, sqlite3.Error) as error:
                    LOG.error("ground ingest: the database failed (%s); nothing of the batch was acked, "
                              "the broker sends it again after the reconnection", str(error).strip())
                    await self._drop_database()
                except Exception:
                    LOG.exception("ground ingest: connection dropped after an unexpected error")
                self.subscribed.clear()
                await asyncio.sleep(self.backoff.delay())
        finally:
            await self._drop_database()

    async def _drop_database(self) -> None:
        if self.database is not None:
            database, self.database = self.database, None
            try:
                await asyncio.to_thread(database.close)
            except Exception as error:  # a connection already broken may fail to close; it is gone anyway
                LOG.debug("ground ingest: closing the database: %s", error)

    async def _session(self) -> None:
        session = await MqttSession.connect(self.broker, self.client_id, parse, keepalive=self.keepalive)
        try:
            # Store before the SUBACK: a broker holding messages queued for our session may send them
            # first and wait for their acks before it answers the SUBSCRIBE.
            storing = asyncio.create_task(self._store(session))
            try:
                await session.subscribe([(topic, 1) for topic in self.topics])
                self.connections += 1
                self.subscribed.set()
                self.backoff.reset()
                LOG.info("ground ingest: subscribed to %s at %s", ", ".join(self.topics), self.broker.url)
                await storing
            finally:
                storing.cancel()
                await asyncio.gather(storing, return_exceptions=True)
        finally:
            await session.close()

    async def _store(self, session: MqttSession[Record]) -> None:
        database = self.database
        assert database is not None
        while True:
            # Whatever arrived meanwhile, already decoded, goes into one transaction.
            batch = await session.take(self.batch_limit)
            started = time.perf_counter()
            stored = await asyncio.to_thread(database.store, [delivery.item for delivery in batch])
            self.last_commit_s = time.perf_counter() - started
            # Committed: now, and only now, the broker may forget these messages.
            await session.ack(batch)
            self.batches += 1
            LOG.debug("ground ingest: batch of %d committed, %d new packet(s)", len(batch),
                      stored.new_packets)
            self.packets_stored += stored.new_packets
            self.duplicates += stored.duplicates
            self.quarantined += stored.quarantined
            if stored.quarantined:
                LOG.warning("ground ingest: %d malformed message(s) quarantined", stored.quarantined)
            if self.on_stored is not None:
                try:
                    self.on_stored(stored)
                except Exception:  # the live view is a by-product: ingest goes on whatever it does
                    LOG.exception("ground ingest: updating the live view failed")
