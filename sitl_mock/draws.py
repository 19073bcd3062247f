"""Common random numbers: every draw of the mock's world is a function of (seed, what, key).

A uniform is read from a hash of the seed and a key that names the draw (the n-th battery's
swap, the k-th slot over the route on battery n, node j), never from a stream whose position
depends on how many draws came before. So two flights with one seed see the same swap times and
the same packets wherever they reach the same key, whatever their policies did in between, and a
comparison of two policies on one seed is paired. One flight uses each key once, so its own draws
are independent with the model's laws.
"""

from __future__ import annotations

import hashlib

_SCALE = 2.0 ** -53


class CommonDraws:
    def __init__(self, seed: int) -> None:
        self.seed = seed

    def uniform(self, what: str, *key: int) -> float:
        """A uniform on [0, 1) that only (seed, what, key) determine."""
        text = "/".join([str(self.seed), what, *map(str, key)])
        digest = hashlib.blake2b(text.encode(), digest_size=8).digest()
        return (int.from_bytes(digest, "big") >> 11) * _SCALE
