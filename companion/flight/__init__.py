"""The flight: the slot loop (`Mission`), the state it reads, the policy it asks, the steering
that turns telemetry into setpoints, the stream that sends them, and the charge loop."""

from companion.flight.charging import fly_charge
from companion.flight.guidance import Guidance, Limits, SlotPlan, clamp
from companion.flight.manoeuvres import Manoeuvres
from companion.flight.mission import FlightConfig, Mission
from companion.flight.record import (
    FlightLog,
    FlightResult,
    LogReporting,
    PacketCounting,
    Reporting,
    SlotRecord,
)
from companion.flight.return_to_charge import (
    Do,
    Instruction,
    Observation,
    Phase,
    ReturnToCharge,
    RoutePoint,
    RtcEvent,
)
from companion.flight.safety import Authority, Takeover, on_stop_signals
from companion.flight.setpoint_stream import SetpointSource, SetpointStream, StreamFigures
from companion.flight.speed_policy import PolicyLoadError, SpeedPolicy
from companion.flight.state_mapping import (
    FlightState,
    JumpGuard,
    Reach,
    ReachCheck,
    StateMapper,
    StateReading,
    TelemetryFault,
    battery_at,
    carried_to,
    energy_from_battery,
    jump_reach_m,
)
from companion.flight.steering import AlongRoute, Course, Hover, Steering, ToPoint

__all__ = [
    "AlongRoute", "Authority", "Course", "Do", "FlightConfig", "FlightLog", "FlightResult",
    "FlightState", "Guidance", "Hover", "Instruction", "JumpGuard", "Limits", "LogReporting",
    "Manoeuvres", "Mission", "Observation", "PacketCounting", "Phase", "PolicyLoadError", "Reach",
    "ReachCheck", "Reporting", "ReturnToCharge", "RoutePoint", "RtcEvent", "SetpointSource",
    "SetpointStream", "SlotPlan", "SlotRecord", "SpeedPolicy", "StateMapper", "StateReading", "Steering",
    "StreamFigures", "Takeover", "TelemetryFault", "ToPoint", "battery_at", "carried_to", "clamp",
    "energy_from_battery", "fly_charge", "jump_reach_m", "on_stop_signals",
]
