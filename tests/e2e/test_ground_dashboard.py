"""The dashboard in a real headless Chromium while two UAVs fly: each UAV shown, its counts moving.

The page is driven through Playwright with the system's Chromium (/usr/bin/chromium, Debian's package,
installed by scripts/setup); the screenshot goes to the test's tmp dir, and to $GROUND_SCREENSHOT if
set (docs/ground.md shows one taken so).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from companion_process import CompanionProcess, wait_until
from ground_process import GROUND_BROKER, GroundProcess
from mock_autopilot import MockAutopilot
from mqtt_broker import MosquittoBroker

from companion.ports import free_port

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]
UAVS = ("uav1", "uav2")


def test_the_dashboard_shows_each_uav_and_its_counts_move_while_they_fly(
    mock_autopilot_factory: Callable[..., MockAutopilot], companion_factory: Callable[..., CompanionProcess],
    mosquitto_factory: Callable[..., MosquittoBroker], ground_factory: Callable[..., GroundProcess],
    tmp_path: Path, tiny_policy: Path,
) -> None:
    from playwright.sync_api import sync_playwright

    ground_broker = mosquitto_factory(extra=GROUND_BROKER)
    ground = ground_factory(ground_broker.url, f"sqlite:///{tmp_path / 'ground.sqlite'}",
                            extra=["--scenario", "tiny"])
    for i, uav in enumerate(UAVS):
        onboard = mosquitto_factory()
        port = free_port("udp")
        # --keep-collecting: a flight that a loaded machine's failsafe ends (the setpoints starved)
        # leaves the vehicle hovering over its nodes, whose packets still come in and move its count.
        companion_factory(port, tiny_policy, mqtt=onboard.url,
                          extra=["--keep-collecting", "--ground-mqtt", ground_broker.url, "--uav-id", uav])
        # Speedup 3, not more: on a loaded machine a faster world starves the flights (a failsafe or a
        # position jump ends them), and a UAV that no longer flies has no counts to move.
        mock_autopilot_factory(connect=f"udpout://127.0.0.1:{port}", scenario="tiny", speedup=3.0,
                               seed=30 + i, mqtt=onboard.url)
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(ground.url + "/")

        def shown(uav: str, field: str) -> int:
            text = page.locator(f"#uav-{uav} [data-field={field}]").text_content(timeout=1000) or ""
            return int(text) if text.isdigit() else 0

        # Every UAV gets its card, and its counts move: read off the page, twice.
        for uav in UAVS:
            page.wait_for_selector(f"#uav-{uav}", timeout=60_000)
        wait_until(lambda: all(shown(uav, "packets") > 0 and shown(uav, "slot") > 0 for uav in UAVS), 60,
                   "packets and a slot shown for every UAV")
        first = {uav: (shown(uav, "packets"), shown(uav, "slot")) for uav in UAVS}
        wait_until(lambda: all(shown(uav, "packets") > first[uav][0] for uav in UAVS)
                   and any(shown(uav, "slot") > first[uav][1] for uav in UAVS), 60,
                   "every UAV's packets and the fleet's slots to move")
        # The companions report to the ground broker too: status, slots (and their map), events.
        for uav in UAVS:
            card = page.locator(f"#uav-{uav}")
            assert card.locator("[data-field=status]").text_content() == "online"
            assert (card.locator("[data-field=slot]").text_content() or "").isdigit()
            assert card.locator("[data-field=state]").text_content() in ("route", "away", "charging")
            assert card.locator("[data-field=expected_gain]").text_content() != "–"  # from its plan event
        fleet = int(page.locator("#fleet-packets").text_content() or "0")
        assert fleet >= sum(packets for packets, _ in first.values())
        assert page.locator("#fleet-uavs").text_content() == str(len(UAVS))
        assert page.locator("#link").text_content() == "live"
        shot = tmp_path / "ground-dashboard.png"
        page.screenshot(path=str(shot), full_page=True)
        browser.close()
    assert shot.stat().st_size > 10_000
    if os.environ.get("GROUND_SCREENSHOT"):
        shutil.copyfile(shot, os.environ["GROUND_SCREENSHOT"])
