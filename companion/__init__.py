"""The companion: an asyncio process beside the autopilot that flies the learned speed policy.

- `vehicle/`: the autopilot behind one narrow interface (MAVSDK), and its clock;
- `flight/`: the slot loop, steering, the setpoint stream, return-to-charge;
- `iot/`: the MQTT clients (IoT collector and packet store, forwarder);
- `report/`: the MQTT reporter, the flight's summary and plot;
- `run`: one flight from connecting to handing back; `services`: the MQTT services around it;
- `cli`, `demo`: `companion fly`, `companion demo`; `ports`: a free loopback port.
"""

__all__ = ["cli", "demo", "flight", "iot", "ports", "report", "run", "services", "vehicle"]
