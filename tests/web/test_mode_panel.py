"""The live workbench's panel "The robot's mode" in a real browser (Playwright driving
Debian's Chromium headless): under the roles policy the mode shows as inferred from the
person, a button pins a mode the episode's robot then runs, Auto hands it back; under the
paper's planner the buttons are disabled and a request sent anyway is refused, the robot's
mode unchanged."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from conftest import DemoFactory, Tab, wait_until

from cobench.runtime.codec import encode
from cobench.runtime.recording.topics import MODE_REQUEST_TOPIC, ROBOT_MODE_TOPIC

OpenTab = Callable[..., Tab]


def shown(tab: Tab) -> dict[str, Any]:
    result: dict[str, Any] = tab.page.evaluate(
        """() => ({
            mode: document.getElementById('mode-now').textContent,
            source: document.getElementById('mode-source').textContent,
            note: document.getElementById('mode-note').textContent,
            disabled: [...document.querySelectorAll('#mode-buttons button')].map((b) => b.disabled),
            chosen: [...document.querySelectorAll('#mode-buttons button.chosen')]
                .map((b) => b.dataset.mode),
        })"""
    )
    return result


def test_the_tablet_pins_the_robots_mode_and_hands_it_back(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    server = start_demo(
        mode="student", scenario="roles", policy="roles", human="scripted", speed=4.0,
        kinect=False, max_time=120.0,
    )  # fmt: skip
    assert server.realtime is not None
    episode = server.realtime.episode
    tab = open_tab(server.url + "workbench")
    page = tab.page
    page.wait_for_selector("#connection.ok", timeout=15_000)
    wait_until(lambda: shown(tab)["mode"] == "student", "the starting mode on the page")
    assert shown(tab)["disabled"] == [False] * 4
    assert "as started" in shown(tab)["source"] or "inferred" in shown(tab)["source"]
    page.click("#mode-buttons button[data-mode='peer']")
    wait_until(lambda: shown(tab)["mode"] == "peer", "the pinned mode on the page")
    assert shown(tab)["chosen"] == ["peer"]
    assert "set on the tablet" in shown(tab)["source"]
    robot = episode.robot
    assert robot.planner.mode.value == "peer"  # type: ignore[attr-defined]
    told = [e for e in episode.events if e["type"] == "mode"]
    assert told[-1]["source"] == "tablet"
    assert told[-1]["mode"] == "peer"
    page.click("#mode-buttons button[data-mode='auto']")
    wait_until(lambda: shown(tab)["chosen"] == ["auto"], "the mode handed back")
    assert episode.role_monitor is not None
    assert not episode.role_monitor.switcher.pinned
    # a malformed request is refused, said on the page, and changes nothing
    before = len([e for e in episode.events if e["type"] == "mode"])
    server.bus.publish(MODE_REQUEST_TOPIC, encode({"mode": "teacher"}))
    wait_until(lambda: "Refused" in shown(tab)["note"], "the refusal on the page")
    assert "teacher" in shown(tab)["note"]
    assert len([e for e in episode.events if e["type"] == "mode"]) == before
    tab.screenshot("workbench-mode-panel", tmp_path)
    assert tab.errors == []


def test_under_the_papers_planner_the_mode_is_fixed_and_requests_are_refused(
    start_demo: DemoFactory, open_tab: OpenTab
) -> None:
    server = start_demo(mode="peer", human="remote", speed=2.0, kinect=False, max_time=60.0)
    assert server.realtime is not None
    episode = server.realtime.episode
    received: list[dict[str, Any]] = []
    server.bus.subscribe(ROBOT_MODE_TOPIC, lambda payload: received.append(json.loads(payload)))
    tab = open_tab(server.url + "workbench")
    page = tab.page
    page.wait_for_selector("#connection.ok", timeout=15_000)
    wait_until(lambda: shown(tab)["mode"] == "peer", "the mode on the page")
    assert shown(tab)["disabled"] == [True] * 4
    assert "fixed" in shown(tab)["note"]
    server.bus.publish(MODE_REQUEST_TOPIC, encode({"mode": "student"}))
    wait_until(lambda: "Refused" in shown(tab)["note"], "the refusal on the page")
    assert "fixed under the social policy" in shown(tab)["note"]
    assert episode.robot.planner.mode.value == "peer"  # type: ignore[attr-defined]
    assert not [e for e in episode.events if e["type"] == "mode"]
    assert received
    assert received[-1]["adjustable"] is False
    assert tab.errors == []
