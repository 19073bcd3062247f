"""MQTT URLs a user types, and the reconnect backoff."""

from __future__ import annotations

import pytest

from companion.iot.broker import Backoff, BrokerAddress, BrokerUrlError
from companion.iot.topics import check_uav_id


@pytest.mark.parametrize(("url", "address"), [
    ("mqtt://127.0.0.1:1884", BrokerAddress("127.0.0.1", 1884)),
    ("mqtt://broker.local", BrokerAddress("broker.local", 1883)),
    ("localhost:2000", BrokerAddress("localhost", 2000)),
    ("mqtts://ground", BrokerAddress("ground", 8883, tls=True)),
])
def test_parses_the_urls_a_user_types(url: str, address: BrokerAddress) -> None:
    assert BrokerAddress.parse(url) == address


@pytest.mark.parametrize(("url", "says"), [
    ("http://host:80", "scheme 'http' is not one of"),
    ("mqtt://:1883", "no host"),
    ("mqtt://host:port", "the port is not a number in 1..65535"),
    ("mqtt://host:1883/topic", "a path or fragment is not supported"),
    ("mqtt://host?topic=x", "unknown option 'topic'"),
])
def test_a_bad_url_is_named_with_what_is_wrong(url: str, says: str) -> None:
    with pytest.raises(BrokerUrlError) as error:
        BrokerAddress.parse(url)
    assert str(error.value).startswith(f"MQTT URL {url!r}: ") and says in str(error.value)


def test_backoff_doubles_up_to_its_longest_and_starts_again_after_a_reset() -> None:
    backoff = Backoff(first=0.2, longest=1.0)
    delays = [backoff.delay() for _ in range(6)]
    for delay, nominal in zip(delays, [0.2, 0.4, 0.8, 1.0, 1.0, 1.0], strict=True):
        assert 0.8 * nominal <= delay <= 1.2 * nominal
    backoff.reset()
    assert backoff.delay() <= 0.2 * 1.2


def test_uav_id_must_be_one_topic_level() -> None:
    assert check_uav_id("uav-7") == "uav-7"
    for bad in ("UAV", "a/b", "#", "", "+x"):
        with pytest.raises(ValueError, match="uav id"):
            check_uav_id(bad)
