"""The pages in a real browser (Playwright driving Debian's Chromium headless) against a real
``DemoServer``: they load without console errors, a tap on the tablet claims a role, dragging
the virtual hand into the robot's work makes it abort, HTML in task names stays text, and the
live workbench keeps up with the 25 Hz state.
"""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import roslibpy
from conftest import DemoFactory, Tab, wait_until

from cobench.apps.web.demo import DemoServer
from cobench.runtime.codec import decode
from cobench.scenarios.realtime import HAND_COMMAND_TOPIC, layout_message
from cobench.scene import layout
from cobench.socialforce.ellipse import Ellipse

OpenTab = Callable[..., Tab]

CONSTRUCTION = Path(__file__).resolve().parents[2] / "src/cobench/data/tasks/construction.yaml"


def get(url: str) -> tuple[int, dict[str, str], bytes]:
    """Status, headers and body of a GET (errors included)."""
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status, dict(response.headers), response.read()
    except urllib.error.HTTPError as error:
        return error.code, dict(error.headers), error.read()


def wait_connected(tab: Tab) -> None:
    tab.page.wait_for_selector("#connection.ok", timeout=15_000)


def collected(events: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    return [event for event in list(events) if event.get("type") == kind]


# -- the app over HTTP (no browser) ---------------------------------------------------------


def test_the_app_serves_pages_config_layout_and_strict_headers(start_demo: DemoFactory) -> None:
    server = start_demo(task=CONSTRUCTION)
    port = server.rosbridge.port
    status, headers, body = get(server.url + "api/config")
    assert status == 200
    assert json.loads(body) == {
        "rosbridge_port": port,
        "mode": None,
        "scenario": None,
        "human": None,
        "title": "cobench",
        "participant": None,
    }
    status, _, body = get(server.url + "api/layout")
    assert status == 200
    assert json.loads(body) == json.loads(json.dumps(layout_message()))
    for path in ("", "tasktree", "workbench", "kinect", "static/style.css", "static/rosbridge.js"):
        status, headers, _ = get(server.url + path)
        assert status == 200, path
        csp = headers["content-security-policy"]
        assert "script-src 'self'" in csp
        assert "style-src 'self'" in csp
        assert "default-src 'none'" in csp
        assert f"connect-src 'self' ws://127.0.0.1:{port} ws://localhost:{port}" in csp
        assert "'unsafe-inline'" not in csp
        assert headers["x-content-type-options"] == "nosniff"
    status, headers, _ = get(server.url + "training")
    assert status == 200
    assert get(server.url + "static/nothing.js")[0] == 404


# -- every page loads -----------------------------------------------------------------------

PAGES = {
    "index": ("", "#mode:not(:empty)"),
    "tasktree": ("tasktree", ".node[data-node='place_red']"),
    "workbench": ("workbench", "#d-action"),
    "kinect": ("kinect", "#cloud"),
    "training": ("training", "body"),
}


@pytest.mark.parametrize("name", list(PAGES))
def test_every_page_loads_without_console_errors(
    name: str, module_demo: DemoServer, open_tab: OpenTab, tmp_path: Path
) -> None:
    path, ready = PAGES[name]
    tab = open_tab(module_demo.url + path)
    page = tab.page
    page.wait_for_selector(ready, state="attached", timeout=15_000)
    if page.locator("#connection").count():
        wait_connected(tab)
    if name == "workbench":
        page.wait_for_function("() => window.cobench?.stats?.stateFrames > 5", timeout=15_000)
    if name == "kinect":
        page.wait_for_function("() => window.cobench?.kinect?.clouds > 0", timeout=15_000)
    if name == "tasktree":  # the live robot's intended or finished skill is marked
        page.wait_for_selector(".node.intended, .node.done", timeout=15_000)
    page.wait_for_timeout(500)
    tab.screenshot(f"page-{name}", tmp_path)
    assert tab.errors == []


def test_the_workbench_field_is_the_social_force_of_the_ellipse(
    module_demo: DemoServer, open_tab: OpenTab
) -> None:
    tab = open_tab(module_demo.url + "workbench")
    page = tab.page
    page.wait_for_function("() => window.cobench?.forceAt !== undefined", timeout=15_000)
    rng = np.random.default_rng(7)
    for falloff in ("linear", "step"):
        for _ in range(5):
            angle = float(rng.uniform(-np.pi, np.pi))
            rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
            axes = np.sort(rng.uniform(0.02, 0.4, 2))[::-1]
            center = rng.uniform(-0.5, 0.5, 2)
            ellipse = Ellipse(
                center=center,
                axes=axes,
                rotation=rotation,
                mean=center,
                latest=center,
                falloff=falloff,
                magnitude=float(rng.uniform(0.2, 1.0)),
            )
            points = center + rng.normal(0.0, 0.3, (40, 2))
            expected = ellipse.value(points)
            got = page.evaluate(
                "([e, points]) => points.map(([x, y]) => window.cobench.forceAt(e, x, y))",
                [ellipse.to_dict(), points.tolist()],
            )
            np.testing.assert_allclose(got, expected, atol=1e-9)
    assert tab.errors == []


# -- the task tree tablet -------------------------------------------------------------------


@pytest.mark.slow
def test_a_tap_on_claim_makes_the_role_the_humans_also_over_rosbridge(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    server = start_demo(task=CONSTRUCTION)
    states: list[dict[str, Any]] = []
    ros = roslibpy.Ros(host="127.0.0.1", port=server.rosbridge.port)
    ros.run(timeout=10)
    try:
        topic = roslibpy.Topic(ros, "/task_tree/state", "std_msgs/String")
        topic.subscribe(lambda msg: states.append(json.loads(msg["data"])))
        tab = open_tab(server.url + "tasktree", touch=True, width=1024, height=768)
        page = tab.page
        wait_connected(tab)
        card = page.locator(".node[data-node='place_top']")
        card.wait_for(timeout=15_000)
        assert card.get_attribute("data-status") == "available"
        claim = card.locator("button.claim")
        box = claim.bounding_box()
        assert box is not None
        assert box["width"] >= 44
        assert box["height"] >= 44  # big enough for a finger
        claim.tap()
        page.wait_for_selector(
            ".node[data-node='place_top'][data-owner='human'][data-status='claimed']",
            timeout=10_000,
        )
        # The whole role is the human's, the button turned to release, and the tablet says so.
        for node in ("place_top", "pickup_red", "place_red", "rest_place"):
            assert page.locator(f".node[data-node='{node}']").get_attribute("data-owner") == "human"
        assert card.locator("button.release").is_visible()
        assert not claim.is_visible()
        assert "Claimed" in page.locator("#message").inner_text()

        def owner_over_rosbridge() -> str | None:
            for state in reversed(states):
                for role in state["root"]["children"]:
                    if role["id"] == "place_top":
                        return str(role["owner"]) if role["owner"] else None
            return None

        wait_until(lambda: owner_over_rosbridge() == "human", "the claim over rosbridge")
        assert server.manager is not None
        assert server.manager.snapshot()["root"]["children"][1]["owner"] == "human"

        # Someone else's role cannot be taken: the refusal is shown.
        page.fill("#agent", "visitor")
        page.press("#agent", "Enter")
        assert not page.locator(".node[data-node='place_red'] button.claim").is_visible()
        page.locator(".node[data-node='build'] button.claim").tap()
        page.wait_for_selector("#message.error", timeout=10_000)
        assert "Could not claim" in page.locator("#message").inner_text()
        tab.screenshot("tasktree-claimed", tmp_path)
        assert tab.errors == []
    finally:
        ros.close()


@pytest.mark.slow
def test_html_and_script_in_task_names_render_as_text(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    evil = {
        "root": "<script>window.__injected = 'root'</script>",
        "role": '<img src="/static/x.png" onerror="window.__injected = \'img\'">',
        "skill": "<b>bold</b> & \"quoted\" 'text'",
    }
    definition = {
        "name": "evil",
        "root": {
            "id": "root",
            "name": evil["root"],
            "kind": "sequence",
            "children": [
                {
                    "id": "role",
                    "name": evil["role"],
                    "kind": "sequence",
                    "children": [
                        {"id": "leaf", "name": evil["skill"], "kind": "skill", "skill": "<i>s</i>"}
                    ],
                }
            ],
        },
    }
    task = tmp_path / "evil.json"
    task.write_text(json.dumps(definition))
    server = start_demo(task=task)
    tab = open_tab(server.url + "tasktree")
    page = tab.page
    wait_connected(tab)
    page.wait_for_selector(".node[data-node='leaf']", timeout=15_000)
    for node, name in (("root", evil["root"]), ("role", evil["role"]), ("leaf", evil["skill"])):
        label = page.locator(f".node[data-node='{node}'] .name")
        assert label.inner_text() == name
        assert label.is_visible()
    assert "skill <i>s</i>" in page.locator(".node[data-node='leaf']").inner_text()
    injected = page.evaluate(
        "document.querySelectorAll('#tree script, #tree img, #tree b, #tree i').length"
    )
    assert injected == 0
    page.wait_for_timeout(300)
    assert page.evaluate("window.__injected === undefined")
    tab.screenshot("tasktree-html-names", tmp_path)
    assert tab.errors == []


# -- the live workbench ---------------------------------------------------------------------


def _drag_path(tab: Tab, points: list[tuple[float, float]]) -> None:
    """Move the (held) mouse through table points, a little at a time."""
    page = tab.page
    for x, y in points:
        target = page.evaluate(f"window.cobench.worldToClient({x}, {y})")
        page.mouse.move(target["x"], target["y"], steps=3)
        page.wait_for_timeout(25)


@pytest.mark.slow
def test_dragging_the_hand_into_the_robots_skill_makes_it_abort(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    server = start_demo(mode="peer", human="remote")
    assert server.realtime is not None
    episode = server.realtime.episode
    tab = open_tab(server.url + "workbench")
    page = tab.page
    wait_connected(tab)
    page.wait_for_function("() => window.cobench?.state?.hand !== undefined", timeout=15_000)

    def executing() -> str | None:
        for arm in layout.ARM_NAMES:
            job = episode.robot.job(arm)
            if job is not None and job[0].value == "task" and job[1] is not None:
                return str(job[1])
        return None

    wait_until(executing, "the robot to execute a skill")
    hand = page.evaluate("window.cobench.state.hand")
    start = page.evaluate(f"window.cobench.worldToClient({hand[0]}, {hand[1]})")
    page.mouse.move(start["x"], start["y"])
    page.mouse.down()
    deadline = time.monotonic() + 30
    aborts: list[dict[str, Any]] = []
    phase = 0.0
    node = None
    while not aborts and time.monotonic() < deadline:
        node = executing() or node
        assert node is not None
        region = np.asarray(episode.regions(node))[:, :2]
        path = []
        for point in region:  # through each keyframe's region, wiggling as a hand does
            for _ in range(4):
                phase += 0.9
                path.append(
                    (
                        float(point[0] + 0.03 * np.sin(phase)),
                        float(point[1] + 0.03 * np.cos(phase)),
                    )
                )
        _drag_path(tab, path)
        aborts = collected(episode.events, "abort")
    page.mouse.up()
    assert aborts, f"no abort; events: {episode.events}"
    assert any(e["type"] == "intrusion" for e in episode.events)
    page.wait_for_selector("#events li.type-abort", timeout=10_000)
    assert page.evaluate("window.cobench.stats.handCommands") > 0
    tab.screenshot("workbench-abort", tmp_path)
    assert tab.errors == []


@pytest.mark.slow
def test_a_touch_drag_publishes_the_hand_at_most_30_hz(
    start_demo: DemoFactory, open_tab: OpenTab
) -> None:
    server = start_demo(mode="peer", human="remote")
    received: list[tuple[float, dict[str, Any]]] = []
    lock = threading.Lock()

    def on_hand(payload: bytes) -> None:
        with lock:
            received.append((time.monotonic(), decode(payload)))

    subscription = server.bus.subscribe(HAND_COMMAND_TOPIC, on_hand)
    try:
        tab = open_tab(server.url + "workbench", touch=True)
        page = tab.page
        wait_connected(tab)
        page.wait_for_function("() => window.cobench?.state !== undefined", timeout=15_000)
        cdp = tab.context.new_cdp_session(page)

        def touch(kind: str, x: float, y: float) -> None:
            point = page.evaluate(f"window.cobench.worldToClient({x}, {y})")
            points = [] if kind == "touchEnd" else [{"x": point["x"], "y": point["y"]}]
            cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": points})

        touch("touchStart", -0.3, -0.3)
        began = time.monotonic()
        for k in range(120):  # 120 moves in about a second: faster than 30 Hz
            touch("touchMove", -0.3 + 0.005 * k, -0.3 + 0.002 * k)
        touch("touchEnd", 0.3, -0.06)
        span = time.monotonic() - began
        wait_until(lambda: received, "a hand command")
        page.wait_for_timeout(200)
        with lock:
            messages = list(received)
        assert messages[-1][1]["header"]["frame_id"] == "world"
        assert messages[-1][1]["point"]["z"] == pytest.approx(0.14)
        last = messages[-1][1]["point"]
        assert last["x"] == pytest.approx(-0.3 + 0.005 * 119, abs=1e-6)
        assert last["y"] == pytest.approx(-0.3 + 0.002 * 119, abs=1e-6)
        assert len(messages) <= 30 * (span + 0.3) + 2
        wait_until(
            lambda: abs(page.evaluate("window.cobench.state.hand[0]") - last["x"]) < 0.01,
            "the simulated hand to follow the drag",
        )
        assert tab.errors == []
    finally:
        subscription.close()


@pytest.mark.slow
def test_the_workbench_draws_every_new_state_it_is_sent(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    # measured without the Kinect's renders (about 50 ms each, once a second, on the loop's
    # thread), which a 2-core CI machine running the browser too cannot always absorb
    server = start_demo(mode="peer", human="scripted", kinect=False)
    sent: list[float] = []
    server.bus.subscribe("/workbench/state", lambda payload: sent.append(time.monotonic()))
    tab = open_tab(server.url + "workbench")
    page = tab.page
    wait_connected(tab)
    page.wait_for_function("() => window.cobench?.stats?.stateFrames > 10", timeout=15_000)
    before, started = len(sent), time.monotonic()
    rates = page.evaluate(
        """async () => {
            const s = window.cobench.stats;
            const [frames, states, t0] = [s.frames, s.stateFrames, performance.now()];
            await new Promise((resolve) => setTimeout(resolve, 2000));
            const seconds = (performance.now() - t0) / 1000;
            return {fps: (s.frames - frames) / seconds, state: (s.stateFrames - states) / seconds};
        }"""
    )
    published = (len(sent) - before) / (time.monotonic() - started)
    tab.screenshot("workbench-live", tmp_path)
    # 25 Hz nominal, fewer on a loaded machine: the page keeps up with what is sent, whatever
    # the rate (the page's window lies inside the publisher's, so it may see a little more)
    assert published > 5, published
    assert rates["state"] >= 0.8 * published, (rates, published)
    assert rates["fps"] >= 20, rates
    assert tab.errors == []
