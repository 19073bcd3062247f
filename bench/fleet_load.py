"""A load generator publishing as a fleet of companions does, for bench/ground.py (run as a child process).

    python bench/fleet_load.py --port P --uavs N [--slots-per-s 10] [--packets-per-slot 4.4] [--duration 10]
    python bench/fleet_load.py --port P --uavs N --flood COUNT

Fleet mode: each UAV, every slot, publishes its slot report (QoS 0, `ts` = now, as the reporter does)
and its packets of that slot (QoS 1, wrapped as the forwarder wraps them); `--packets-per-slot` is
the mean over the route (`paper`: 16 nodes × mean p 0.275 = 4.4), spread evenly. One MQTT client
carries the whole fleet: the ground's load is the same as from N clients. Flood mode publishes COUNT
packets as fast as the broker acks them. Prints one JSON line: what was published, and how fast.
"""

from __future__ import annotations

import argparse
import json
import time

import paho.mqtt.client as mqtt


def data(uav: str, cell: int, node: int, seq: int, slot: int) -> bytes:
    packet = {"schema": "fast-or-slow/iot-packet/1", "node": f"c{cell}n{node}", "cell": cell,
              "node_index": node, "seq": seq, "ts": float(slot), "slot": slot}
    now = time.time()
    return json.dumps({"schema": "fast-or-slow/uav-data/1", "uav_id": uav, "ts": now, "received_at": now,
                       "packet": packet}, separators=(",", ":")).encode()


def slot_report(uav: str, slot: int, level: int, along_m: float) -> bytes:
    report = {"schema": "fast-or-slow/uav-slot/1", "uav_id": uav, "ts": time.time(), "slot": slot,
              "autopilot_time_s": float(slot), "kind": "route", "cell": int(along_m // 60) % 4,
              "energy": 100, "speed_level": level, "along_m": along_m}
    return json.dumps(report, separators=(",", ":")).encode()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--uavs", type=int, default=1)
    p.add_argument("--slots-per-s", type=float, default=10.0)
    p.add_argument("--packets-per-slot", type=float, default=4.4)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--flood", type=int, metavar="COUNT")
    p.add_argument("--prefix", default="sim")
    args = p.parse_args()
    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"bench-fleet-{args.prefix}",
                         protocol=mqtt.MQTTv311)
    client.max_inflight_messages_set(1000)
    client.max_queued_messages_set(0)
    client.connect("127.0.0.1", args.port)
    client.loop_start()
    uavs = [f"{args.prefix}{i:03d}" for i in range(args.uavs)]
    infos = []
    started = time.monotonic()
    packets = slots = 0
    if args.flood is not None:
        for i in range(args.flood):
            uav = uavs[i % len(uavs)]
            k = i // len(uavs)
            payload = data(uav, k % 4, (k // 4) % 16, k // 64, k)
            infos.append(client.publish(f"fastorslow/uav/{uav}/data", payload, qos=1))
        packets = args.flood
    else:
        seq: dict[tuple[str, int], int] = {}
        owed = dict.fromkeys(uavs, 0.0)
        slot = 0
        while time.monotonic() - started < args.duration:
            for u, uav in enumerate(uavs):
                along = (slot * 10.0 + u * 7.0) % 240.0
                client.publish(f"fastorslow/uav/{uav}/slot", slot_report(uav, slot, slot % 3, along), qos=0)
                slots += 1
                owed[uav] += args.packets_per_slot
                while owed[uav] >= 1.0:
                    owed[uav] -= 1.0
                    node = seq.get((uav, -1), 0)
                    seq[(uav, -1)] = node + 1
                    cell, index = int(along // 60) % 4, node % 16
                    n = seq.get((uav, index), 0)
                    seq[(uav, index)] = n + 1
                    payload = data(uav, cell, index, n, slot)
                    infos.append(client.publish(f"fastorslow/uav/{uav}/data", payload, qos=1))
                    packets += 1
            slot += 1
            delay = started + slot / args.slots_per_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    offered_s = time.monotonic() - started
    for info in infos:
        info.wait_for_publish(120)
    acked_s = time.monotonic() - started
    client.disconnect()
    client.loop_stop()
    print(json.dumps({"packets": packets, "slots": slots, "uavs": len(uavs), "offered_s": round(offered_s, 3),
                      "acked_s": round(acked_s, 3)}), flush=True)


if __name__ == "__main__":
    main()
