"""Every UAV's topics off MQTT into the database; a message is acknowledged only once committed.

The session is persistent (a fixed client id, clean_session=False, QoS 1 subscriptions), so what the
broker delivered without getting our ack, and what arrived while we were away, is sent again when
we reconnect; the database keeps the first copy of each packet (unique uav, node, seq). aiomqtt 2.5
acks a QoS 1 message as soon as paho-mqtt underneath has handed it over, i.e. before we stored it,
unless paho is told otherwise: `manual_ack_set(True)` (the one private access, `client._client`),
then `ack(mid, qos)` after the commit. Hence a packet the broker holds for us is either in the
database or still held by the broker, whatever happens to this process or to the database.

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

import aiomqtt
import psycopg

from ground.broker import Backoff, BrokerAddress
from ground.db.database import Database, DatabaseError, Stored
from ground.messages import SUBSCRIPTIONS, parse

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
        backoff: Backoff | None = None,
    ) -> None:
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
                except aiomqtt.MqttError as error:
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
        client = self.broker.client(self.client_id, persistent_session=True)
        paho = client._client
        paho.manual_ack_set(True)
        # Batches of in-flight messages are the normal case here: no warning for them.
        client.pending_calls_threshold = 1_000_000
        try:
            async with client:
                # Consume before the SUBACK: a broker holding messages queued for our session may send
                # them first and wait for their acks before it answers the SUBSCRIBE.
                consuming = asyncio.create_task(self._consume(client))
                try:
                    await client.subscribe([(topic, 1) for topic in self.topics])
                    self.connections += 1
                    self.subscribed.set()
                    self.backoff.reset()
                    LOG.info("ground ingest: subscribed to %s at %s", ", ".join(self.topics), self.broker.url)
                    await consuming
                finally:
                    consuming.cancel()
                    await asyncio.gather(consuming, return_exceptions=True)
        finally:
            ended = client._disconnected
            if ended.done() and not ended.cancelled():
                ended.exception()  # retrieved: we handle a dropped link by reconnecting

    async def _consume(self, client: aiomqtt.Client) -> None:
        paho = client._client
        messages = client.messages
        database = self.database
        assert database is not None
        async for first in messages:
            batch = [first]
            # Whatever queued up meanwhile goes into the same transaction.
            while len(messages) > 0 and len(batch) < self.batch_limit:
                batch.append(await anext(messages))
            records = [parse(m.topic.value, _payload_bytes(m.payload)) for m in batch]
            started = time.perf_counter()
            stored = await asyncio.to_thread(database.store, records)
            self.last_commit_s = time.perf_counter() - started
            for message in batch:
                if message.qos > 0:
                    # If the link is gone the ack fails; the broker resends and the database ignores it.
                    paho.ack(message.mid, message.qos)
            self.batches += 1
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


def _payload_bytes(payload: object) -> bytes:
    if isinstance(payload, bytes | bytearray):
        return bytes(payload)
    if payload is None:
        return b""
    return str(payload).encode()
