"""The IoT packet authenticator: an HMAC-SHA256 tag under a key of the sending node's own.

Why an authenticator and not one broker account per node: the broker's access list can keep nodes
off the companion's topics, but a packet's `node` field is only a claim. With a tag under the
node's key, a packet that claims to be `c2n7` and was not made with c2n7's key is refused (and
quarantined) by the collector before the store deduplicates by (node, seq), so a forger who
publishes ahead of a real node cannot make its real packets look like copies. It holds whatever
the broker admits (a stolen account, a misconfigured ACL, a broker we do not run), costs one HMAC
per packet instead of one connection per node, and keeps the mock's thousands of nodes on one
MQTT connection.

Keys: one fleet secret (a file of at least 32 hex digits) from which each node's key is derived,
`HMAC-SHA256(fleet, "fast-or-slow/node-key/1:" + node)`. The collector and the mock hold the fleet
secret; a real node is provisioned with its derived key only (`FleetKey.node_key(name).hex()`), so
a node taken apart yields its own key, not the others'.

The tag covers the contract's fields, not the payload bytes: `mac = HMAC-SHA256(node key,
packet_fields_text(...))`, hex, carried in the payload's `mac` field.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
from pathlib import Path

KEY_CONTEXT = b"fast-or-slow/node-key/1:"
MIN_KEY_BYTES = 16
MAX_KEY_FILE_BYTES = 4096


class FleetKeyError(ValueError):
    """A fleet key file that cannot be used; the message names it and says why."""


def packet_fields_text(schema: str, node: str, cell: int, node_index: int, seq: int, ts: float,
                       slot: int) -> bytes:
    """The exact bytes a packet's tag is computed over (JSON of the fields in contract order)."""
    return json.dumps([schema, node, cell, node_index, seq, ts, slot], separators=(",", ":"),
                      allow_nan=False).encode()


class FleetKey:
    """The fleet secret, and the per-node keys and tags derived from it."""

    def __init__(self, secret: bytes, source: str = "<memory>") -> None:
        if len(secret) < MIN_KEY_BYTES:
            raise FleetKeyError(f"{source}: a fleet key needs at least {MIN_KEY_BYTES} bytes "
                                f"({2 * MIN_KEY_BYTES} hex digits), got {len(secret)}")
        self._secret = secret
        self.source = source
        self._node_keys: dict[str, bytes] = {}

    def __repr__(self) -> str:
        return f"FleetKey(source={self.source!r})"

    @classmethod
    def load(cls, path: str | Path) -> FleetKey:
        """The key in `path`: one line of hex digits (what `generate` writes)."""
        where = Path(path)
        try:
            with where.open("rb") as f:
                data = f.read(MAX_KEY_FILE_BYTES + 1)
        except OSError as exc:
            raise FleetKeyError(f"{where}: cannot read the fleet key ({exc.strerror})") from None
        if len(data) > MAX_KEY_FILE_BYTES:
            raise FleetKeyError(f"{where}: larger than a fleet key file")
        try:
            secret = bytes.fromhex(data.decode("ascii").strip())
        except (UnicodeDecodeError, ValueError):
            raise FleetKeyError(f"{where}: expected one line of hex digits") from None
        return cls(secret, str(where))

    @classmethod
    def generate(cls, path: str | Path) -> FleetKey:
        """A new random fleet key, written to `path` (mode 0600)."""
        where = Path(path)
        secret = secrets.token_bytes(32)
        where.touch(mode=0o600, exist_ok=True)
        where.chmod(0o600)
        where.write_text(secret.hex() + "\n")
        return cls(secret, str(where))

    def node_key(self, node: str) -> bytes:
        key = self._node_keys.get(node)
        if key is None:
            key = hmac.new(self._secret, KEY_CONTEXT + node.encode(), hashlib.sha256).digest()
            self._node_keys[node] = key
        return key

    def tag(self, node: str, fields_text: bytes) -> str:
        return hmac.new(self.node_key(node), fields_text, hashlib.sha256).hexdigest()

    def verify(self, node: str, fields_text: bytes, mac: str) -> bool:
        return hmac.compare_digest(self.tag(node, fields_text), mac)
