"""What the companion and the mock share over MAVLink without importing each other: the signing key
file both read (docs/mavlink-signing.md).

Kept out of `companion` and `sitl_mock` because both ends must read a key file alike, as `mqtt_link`
is for MQTT; and kept free of pymavlink, so that reading a key costs no import of the link itself.
"""

from mavlink_link.signing_key import KEY_BYTES, SigningKeyError, load_signing_key

__all__ = ["KEY_BYTES", "SigningKeyError", "load_signing_key"]
