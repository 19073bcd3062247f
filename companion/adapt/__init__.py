"""Adaptive flight: the companion learns the world while it flies and re-plans exactly."""

from companion.adapt.estimate_store import EstimateStore
from companion.adapt.learning import AdaptConfig, Learning, PacketSource

__all__ = ["AdaptConfig", "EstimateStore", "Learning", "PacketSource"]
