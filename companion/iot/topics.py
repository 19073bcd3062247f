"""The companion's MQTT topic names: `fastorslow/uav/<uav_id>/<leaf>` for what it says, and the IoT
nodes' `fastorslow/iot/#` for what it collects."""

from __future__ import annotations

import re

IOT_TOPIC = "fastorslow/iot/#"
UAV_ID_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*")


def check_uav_id(uav_id: str) -> str:
    """The id as given, or ValueError: it is one MQTT topic level, lowercase, no wildcards."""
    if not UAV_ID_PATTERN.fullmatch(uav_id):
        raise ValueError(f"uav id {uav_id!r}: use lowercase letters, digits, '-' and '_' "
                         "(it becomes the topic level fastorslow/uav/<uav_id>/)")
    return uav_id


def uav_topic(uav_id: str, leaf: str) -> str:
    return f"fastorslow/uav/{check_uav_id(uav_id)}/{leaf}"
