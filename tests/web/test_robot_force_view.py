"""Each arm's own social force on the live workbench, in a real browser (Playwright driving
Debian's Chromium headless): a ``/social_force/robot`` message draws each arm's ellipse as an
orange dashed outline, an arm whose ellipse is null has none, the legend names it, and a
malformed message is ignored (counted) and leaves the drawing as it was.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from conftest import DemoFactory, Tab, wait_until

from cobench.runtime.codec import encode
from cobench.runtime.recording.topics import ROBOT_FORCE_TOPIC
from cobench.socialforce import Ellipse

OpenTab = Callable[..., Tab]

CONSTRUCTION = Path(__file__).resolve().parents[2] / "src/cobench/data/tasks/construction.yaml"

DRAWN = 0.4
"""The least share of points along an outline that must show its colour: the dash covers 60%
of the line."""

GONE = 0.05
"""The most share of points along an outline that may show its colour once it is not drawn."""

OUTLINE_SHARE = """([e]) => {
    // The share of 96 points along ellipse e's outline with an orange pixel within 1 px.
    const canvas = document.getElementById('bench');
    const { data, width } = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height);
    const orange = (o) =>
        data[o] >= 170 && data[o + 1] >= 60 && data[o + 1] <= 170 && data[o + 2] <= 90;
    let hits = 0;
    for (let k = 0; k < 96; k++) {
        const t = (2 * Math.PI * k) / 96;
        const u = e.axes[0] * Math.cos(t), v = e.axes[1] * Math.sin(t);
        const R = e.rotation;
        const [px, py] = window.cobench.toCanvas(
            e.center[0] + R[0][0] * u + R[0][1] * v, e.center[1] + R[1][0] * u + R[1][1] * v);
        let found = false;
        for (let dy = -1; dy <= 1 && !found; dy++)
            for (let dx = -1; dx <= 1 && !found; dx++)
                found = orange((Math.round(py) + dy) * width * 4 + (Math.round(px) + dx) * 4);
        if (found) hits++;
    }
    return hits / 96;
}"""


def ellipse(center: list[float], axes: list[float], angle: float) -> dict[str, Any]:
    """``Ellipse.to_dict()`` of a 2-D ellipse whose major axis is at ``angle`` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    rotation = np.array([[c, -s], [s, c]])
    return Ellipse(center, axes, rotation, center, center).to_dict()


LEFT = ellipse([-0.35, 0.05], [0.16, 0.06], math.radians(30))
RIGHT = ellipse([0.4, -0.05], [0.12, 0.05], math.radians(-60))


def message(t: Any, left: Any = None, right: Any = None) -> dict[str, Any]:
    """A ``/social_force/robot`` message (well formed only if its parts are)."""
    return {"t": t, "arms": {"left_arm": left, "right_arm": right}}


BAD = [
    b"not json",
    b"[1, 2]",
    b"null",
    b"{}",
    encode({"t": 3.0}),
    encode({"arms": {"left_arm": None}}),
    encode(message("3.0", RIGHT)),
    encode({"t": 3.0, "arms": [RIGHT]}),
    encode(message(3.0, "an ellipse")),
    encode(message(3.0, {"center": [0.1, 0.1]})),
    encode(message(3.0, {**RIGHT, "axes": [0.1, -0.05]})),
    encode(message(3.0, {**RIGHT, "axes": [0.1, "0.05"]})),
    encode(message(3.0, {**RIGHT, "center": [0.1]})),
    encode(message(3.0, {**RIGHT, "rotation": [[1.0, 0.0]]})),
    encode(message(3.0, {**RIGHT, "falloff": "cubic"})),
    encode(message(3.0, {**RIGHT, "magnitude": "1"})),
]
"""Messages on ``/social_force/robot`` that are not one: not JSON, not an object, no time or
no arms, a time that is no number, an arm's value that is neither null nor an ellipse."""


def share(tab: Tab, e: dict[str, Any]) -> float:
    value: float = tab.page.evaluate(OUTLINE_SHARE, [e])
    return value


def drawn_at(tab: Tab) -> float | None:
    """The time of the robot force the page holds (None before any)."""
    t: float | None = tab.page.evaluate("window.cobench?.robotForce?.t ?? null")
    return t


def stat(tab: Tab, name: str) -> Any:
    return tab.page.evaluate(f"window.cobench.stats.{name}")


def test_the_page_draws_each_arm_s_force_and_ignores_bad_messages(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    server = start_demo(task=CONSTRUCTION)  # the tablet alone: nobody else publishes it
    tab = open_tab(server.url + "workbench")
    page = tab.page
    page.wait_for_selector("#connection.ok", timeout=15_000)
    legend = page.locator("#legend").inner_text()
    assert "each arm's own social force" in legend
    assert share(tab, LEFT) < GONE

    def drawn_once_sent() -> bool:  # sent again until the page's subscription is up
        server.bus.publish(ROBOT_FORCE_TOPIC, encode(message(2.0, LEFT)))
        return drawn_at(tab) == 2.0

    wait_until(drawn_once_sent, "the first robot force on the page")
    wait_until(lambda: share(tab, LEFT) >= DRAWN, "the left arm's outline")
    assert stat(tab, "robotEllipses") == 1
    assert share(tab, RIGHT) < GONE  # null: no ellipse
    tab.screenshot("workbench-robot-force", tmp_path)
    for k, payload in enumerate(BAD, start=1):
        server.bus.publish(ROBOT_FORCE_TOPIC, payload)
        wait_until(
            lambda k=k: stat(tab, "robotForceIgnored") >= k, f"bad message {k} to reach the page"
        )
        assert drawn_at(tab) == 2.0  # still the last good one
    assert share(tab, LEFT) >= DRAWN
    # the next one: the left arm has been still for a window, the right one moves
    server.bus.publish(ROBOT_FORCE_TOPIC, encode(message(2.04, None, RIGHT)))
    wait_until(lambda: drawn_at(tab) == 2.04, "the next robot force")
    wait_until(lambda: share(tab, RIGHT) >= DRAWN, "the right arm's outline")
    wait_until(lambda: share(tab, LEFT) < GONE, "the left arm's outline to go")
    assert stat(tab, "robotEllipses") == 1
    assert stat(tab, "robotForceMessages") >= 2
    assert tab.errors == []
