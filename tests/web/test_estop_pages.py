"""The emergency stop from the pages, in a real browser (Playwright driving Debian's Chromium
headless) against a real ``DemoServer``: the workbench's EMERGENCY STOP button stops every
arm of the live episode and the stop holds, across pages, until a person releases it by
name; the tablet's does the same by touch; over rosbridge a ``std_msgs/Bool`` must be exactly
``{"data": bool}``; ``cobench estop --rosbridge`` and ``SIGUSR1`` reach the demo too."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import DemoFactory, Tab, wait_until
from websockets.sync.client import connect

from cobench.apps.cli.parser import main
from cobench.apps.web.demo import DemoServer
from cobench.scene import layout

OpenTab = Callable[..., Tab]

pytestmark = pytest.mark.slow


def executing(server: DemoServer) -> str | None:
    """The skill node one of the live robot's arms runs for the task, if any."""
    assert server.realtime is not None
    for arm in layout.ARM_NAMES:
        job = server.realtime.episode.robot.job(arm)
        if job is not None and job[0].value == "task" and job[1] is not None:
            return str(job[1])
    return None


def estop_events(server: DemoServer) -> list[dict[str, Any]]:
    assert server.realtime is not None
    return [e for e in list(server.realtime.episode.events) if e["agent"] == "estop"]


def page_arms_still(tab: Tab) -> bool:
    arms = tab.page.evaluate("Object.values(window.cobench.state.arms).map((a) => a.moving)")
    return not any(arms)


def wait_state(tab: Tab, state: str) -> None:
    tab.page.wait_for_selector(f"#estop[data-state='{state}']", timeout=15_000)


def test_the_workbench_button_stops_every_arm_until_a_person_releases_it(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    server = start_demo(mode="peer", human="scripted", kinect=False)
    assert server.realtime is not None
    tab = open_tab(server.url + "workbench")
    page = tab.page
    page.wait_for_selector("#connection.ok", timeout=15_000)
    wait_state(tab, "released")
    wait_until(lambda: executing(server), "the robot to execute a skill")
    wait_until(lambda: not page_arms_still(tab), "an arm moving on the page")
    button = page.locator("#estop-button")
    box = button.bounding_box()
    assert box is not None
    assert box["height"] >= 64
    assert box["width"] >= 200
    assert page.locator("#estop-release").is_hidden()
    button.click()
    wait_state(tab, "engaged")
    assert "STOPPED by the topic" in page.locator("#estop-status").inner_text()
    (stopped,) = estop_events(server)
    assert stopped["type"] == "stopped"
    assert stopped["arms"] == list(layout.ARM_NAMES)
    page.wait_for_selector("#events li.type-emergency_stop", timeout=10_000)
    wait_until(lambda: page_arms_still(tab), "every arm still on the page", timeout=5.0)
    time.sleep(0.5)  # settled at its hold
    held = {
        name: server.realtime.episode.bench.arm(name).joint_positions().tolist()
        for name in layout.ARM_NAMES
    }
    time.sleep(2.0)  # it holds: the robot does not go on by itself
    assert server.realtime.estop.engaged
    assert page_arms_still(tab)
    for name in layout.ARM_NAMES:
        now = server.realtime.episode.bench.arm(name).joint_positions().tolist()
        assert max(abs(a - b) for a, b in zip(now, held[name], strict=True)) < 3e-3
    # Released only with a name.
    page.locator("#estop-release-button").click()
    assert "needs the name" in page.locator("#estop-status").inner_text()
    time.sleep(0.3)
    assert server.realtime.estop.engaged
    page.fill("#estop-by", "alice")
    page.locator("#estop-release-button").click()
    wait_state(tab, "released")
    assert "released by alice" in page.locator("#estop-status").inner_text()
    assert [e["type"] for e in estop_events(server)] == ["stopped", "released"]
    assert estop_events(server)[1]["by"] == "alice"
    wait_until(
        lambda: any(e["type"] == "emergency_release" for e in list(server.realtime.episode.events)),
        "the robot to be told of the release",
    )
    tab.screenshot("estop-workbench", tmp_path)
    assert tab.errors == []


def test_the_tablets_button_stops_by_touch_and_every_page_shows_it(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    server = start_demo(mode="peer", human="remote", kinect=False)
    assert server.realtime is not None
    tablet = open_tab(server.url + "tasktree", touch=True, width=1024, height=768)
    tablet.page.wait_for_selector("#connection.ok", timeout=15_000)
    wait_state(tablet, "released")
    tablet.page.mouse.wheel(0, 2000)  # scrolled down the tree, the button is still in view
    tablet.page.wait_for_timeout(200)
    button = tablet.page.locator("#estop-button")
    box = button.bounding_box()
    assert box is not None
    assert box["y"] >= 0
    assert box["y"] + box["height"] <= 768
    button.tap()
    wait_state(tablet, "engaged")
    wait_until(lambda: estop_events(server), "the arms to be stopped")
    later = open_tab(server.url + "workbench")  # a page opened later sees the stop holds
    wait_state(later, "engaged")
    assert later.page.locator("#estop-release").is_visible()
    tablet.page.fill("#estop-by", "Bob")
    tablet.page.locator("#estop-release-button").tap()
    wait_state(tablet, "released")
    wait_state(later, "released")
    assert not server.realtime.estop.engaged
    tablet.screenshot("estop-tablet", tmp_path)
    assert tablet.errors == []
    assert later.errors == []


def test_rosbridge_takes_a_strict_bool_and_the_command_and_signal_reach_the_demo(
    start_demo: DemoFactory, capsys: pytest.CaptureFixture[str]
) -> None:
    server = start_demo(mode="peer", human="remote", kinect=False)
    assert server.realtime is not None
    latch = server.realtime.estop
    with connect(server.rosbridge_url, open_timeout=10) as socket:
        advertise = {"op": "advertise", "topic": "/emergency_stop", "type": "std_msgs/Bool"}
        socket.send(json.dumps(advertise))
        for bad in ({"data": 1}, {"data": "true"}, {}, {"data": True, "by": "x"}):
            socket.send(json.dumps({"op": "publish", "topic": "/emergency_stop", "msg": bad}))
            status = json.loads(socket.recv(timeout=10))
            assert status["op"] == "status"
            assert status["level"] == "error"
            assert 'expected {"data": true} or {"data": false}' in status["msg"]
        assert not latch.engaged
        publish = {"op": "publish", "topic": "/emergency_stop", "msg": {"data": True}}
        socket.send(json.dumps(publish))
        wait_until(lambda: latch.engaged, "the stop over rosbridge")
        publish["msg"] = {"data": False}  # no release
        socket.send(json.dumps(publish))
        time.sleep(0.3)
        assert latch.engaged
    url = server.rosbridge_url
    assert main(["estop", "--release", "--by", "carol", "--rosbridge", url]) == 0
    assert not latch.engaged
    assert "released (demo): by carol" in capsys.readouterr().out
    assert main(["estop", "--rosbridge", url, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["source"] == "topic"
    main(["estop", "--release", "--by", "carol", "--rosbridge", url])
    os.kill(os.getpid(), signal.SIGUSR1)
    wait_until(lambda: latch.engaged, "SIGUSR1 to stop the demo's arms")
    assert latch.snapshot()["source"] == "signal"
