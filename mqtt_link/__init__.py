"""What the companion, the mock's IoT nodes and the ground share over MQTT: how a broker is addressed
and secured (credentials, TLS), how a client waits before reconnecting (`Backoff`), and how a node's
packet proves which node sent it (a per-node HMAC).

Kept out of `companion` and `sitl_mock` because both ends must agree on it byte for byte.
"""

from mqtt_link.address import PASSWORD_ENV, BrokerAddress, BrokerUrlError
from mqtt_link.backoff import Backoff
from mqtt_link.packet_mac import FleetKey, FleetKeyError, packet_fields_text

__all__ = [
    "PASSWORD_ENV",
    "Backoff",
    "BrokerAddress",
    "BrokerUrlError",
    "FleetKey",
    "FleetKeyError",
    "packet_fields_text",
]
