"""Reports the flight over MQTT: a retained online/offline status, per-slot telemetry and events.

Topics under `fastorslow/uav/<uav_id>/`:
- `status`: retained, QoS 1, `{"schema": "fast-or-slow/uav-status/1", "uav_id", "state": "online" |
  "offline", "ts"}`; the Last Will (retained, QoS 1) says offline when the companion dies or its link
  does (within 1.5 × keepalive), and `offline()` says it explicitly on a clean stop.
- `slot`: QoS 0, `{"schema": "fast-or-slow/uav-slot/1", "uav_id", "ts", **fields}`, one per slot.
- `event`: QoS 1, `{"schema": "fast-or-slow/uav-event/1", "uav_id", "ts", "kind", **fields}`.
`ts` is the companion's wall clock (UNIX seconds) when the report was made, unless the caller's
fields carry a `ts` of their own; `schema` and `uav_id` are always the reporter's.

The flight never waits for the broker: `slot()` and `event()` only put the report in a queue and
return. Slot telemetry is a bounded queue that drops its oldest reports while the broker is away (the
latest state is what a ground station wants); events are kept (up to `event_queue`, a bound only so
that a very long outage cannot exhaust memory) and each leaves its queue only once the broker has
acknowledged it, so an event is delivered at least once across reconnections.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

import aiomqtt

from companion.iot.broker import Backoff, BrokerAddress, make_client, reconnecting, until_disconnected
from companion.iot.topics import check_uav_id, uav_topic

STATUS_SCHEMA = "fast-or-slow/uav-status/1"
SLOT_SCHEMA = "fast-or-slow/uav-slot/1"
EVENT_SCHEMA = "fast-or-slow/uav-event/1"
LOG = logging.getLogger(__name__)


def encode(document: Mapping[str, Any]) -> bytes:
    """JSON that any parser reads: NaN and infinities become null, unknown objects their str()."""
    return json.dumps(_plain(document), separators=(",", ":"), allow_nan=False, default=_fallback).encode()


def _plain(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _plain(value.item())
    return value


def _fallback(value: object) -> object:
    return str(value)


class Reporter:
    """The companion's voice on MQTT. With `broker=None` it reports nowhere (and still never fails)."""

    def __init__(
        self,
        broker: BrokerAddress | str | None,
        *,
        uav_id: str,
        client_id: str | None = None,
        slot_queue: int = 64,
        event_queue: int = 10_000,
        keepalive: int = 10,
        backoff: Backoff | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.broker = BrokerAddress.parse(broker) if isinstance(broker, str) else broker
        self.uav_id = check_uav_id(uav_id)
        self.client_id = client_id or f"fastorslow-{uav_id}-reporter"
        self.keepalive = keepalive
        self.backoff = backoff or Backoff()
        self.clock = clock
        self.status_topic = uav_topic(uav_id, "status")
        self.slot_topic = uav_topic(uav_id, "slot")
        self.event_topic = uav_topic(uav_id, "event")
        self._slots: deque[bytes] = deque(maxlen=slot_queue)
        self._events: deque[bytes] = deque(maxlen=event_queue)
        self._wakeup = asyncio.Event()
        self._closing = False
        self._connected = False
        self._task: asyncio.Task[None] | None = None
        self.slots_published = 0
        self.slots_dropped = 0
        self.events_published = 0
        self.events_dropped = 0
        self.connections = 0

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def events_waiting(self) -> int:
        return len(self._events)

    # --- what the flight calls (none of these wait for anything) -----------------------------------

    def online(self) -> None:
        """Start reporting: connect in the background and say online (again after each reconnection)."""
        if self.broker is not None and (self._task is None or self._task.done()):
            self._closing = False
            self._task = asyncio.create_task(self._run(), name=f"reporter-{self.uav_id}")

    def slot(self, fields: Mapping[str, Any]) -> None:
        """Queue one slot's state and decision (QoS 0); the oldest is dropped while the broker is away."""
        if len(self._slots) == self._slots.maxlen:
            self.slots_dropped += 1
        self._slots.append(self._report(SLOT_SCHEMA, fields))
        self._wakeup.set()

    def event(self, kind: str, fields: Mapping[str, Any] | None = None) -> None:
        """Queue an event (QoS 1): a charge phase, a mode change, a fault. Kept until acknowledged."""
        if len(self._events) == self._events.maxlen:
            self.events_dropped += 1
            LOG.error("reporter: event queue full (%d); the oldest event is dropped", self._events.maxlen)
        self._events.append(self._report(EVENT_SCHEMA, {"kind": kind, **(fields or {})}))
        self._wakeup.set()

    async def offline(self, within_s: float = 3.0) -> None:
        """Deliver the events still queued, say offline (retained), disconnect; waits `within_s` at most."""
        if self._task is None:
            return
        self._closing = True
        self._wakeup.set()
        try:
            await asyncio.wait_for(asyncio.shield(self._task), within_s)
        except TimeoutError:
            LOG.warning("reporter: could not say offline within %.1f s; the Last Will will", within_s)
        finally:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    # --- behind the scenes -------------------------------------------------------------------------

    def _report(self, schema: str, fields: Mapping[str, Any]) -> bytes:
        # The caller may give its own `ts`; `schema` and `uav_id` are the reporter's, whatever it gives.
        report: dict[str, Any] = {"schema": schema, "uav_id": self.uav_id, "ts": self.clock()}
        report.update(fields)
        report.update(schema=schema, uav_id=self.uav_id)
        return encode(report)

    def _status(self, state: str) -> bytes:
        return encode({"schema": STATUS_SCHEMA, "uav_id": self.uav_id, "state": state, "ts": self.clock()})

    async def _run(self) -> None:
        assert self.broker is not None
        # Once closing, a dropped link is not retried: nobody to say offline to; the Last Will has
        # said it, if we were ever online.
        await reconnecting("reporter", self.broker, self.backoff, self._new_client, self._session,
                           log=LOG, on_drop=self._dropped, give_up=lambda: self._closing)

    def _new_client(self) -> aiomqtt.Client:
        assert self.broker is not None
        will = aiomqtt.Will(self.status_topic, self._status("offline"), qos=1, retain=True)
        return make_client(self.broker, identifier=self.client_id, persistent_session=False,
                           will=will, keepalive=self.keepalive)

    async def _session(self, client: aiomqtt.Client) -> bool:
        await client.publish(self.status_topic, self._status("online"), qos=1, retain=True)
        self._connected = True
        self.connections += 1
        self.backoff.reset()
        return await self._send(client)

    def _dropped(self) -> None:
        self._connected = False

    async def _send(self, client: aiomqtt.Client) -> bool:
        """Publish whatever is queued, forever; True once offline has been said after `offline()`."""
        while True:
            self._wakeup.clear()
            while self._events:
                report = self._events.popleft()
                try:
                    await client.publish(self.event_topic, report, qos=1)
                except BaseException:
                    # Not acknowledged: back to the head of the queue, sent again after reconnecting.
                    self._events.appendleft(report)
                    raise
                self.events_published += 1
            while self._slots:
                await client.publish(self.slot_topic, self._slots.popleft(), qos=0)
                self.slots_published += 1
            if self._closing:
                await client.publish(self.status_topic, self._status("offline"), qos=1, retain=True)
                return True
            await self._next_report_or_drop(client)

    async def _next_report_or_drop(self, client: aiomqtt.Client) -> None:
        wakeup = asyncio.create_task(self._wakeup.wait())
        dropped = asyncio.create_task(until_disconnected(client))
        try:
            done, _ = await asyncio.wait({wakeup, dropped}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            wakeup.cancel()
            dropped.cancel()
        if dropped in done:
            dropped.result()  # raises the reason of the drop
            raise aiomqtt.MqttError("Disconnected from the broker")
