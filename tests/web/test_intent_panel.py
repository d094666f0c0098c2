"""The live workbench's panel "Where the person is heading" in a real browser (Playwright
driving Debian's Chromium headless): a quiet placeholder until the first belief, then one bar
per hypothesis ("none" last) as wide as its probability, its value beside it, the most likely
one highlighted; malformed messages are ignored and leave the page as it was; and after the
demo has played a peer episode the bars are the last belief it published.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import DemoFactory, Tab, wait_until

from cobench.runtime.codec import encode
from cobench.runtime.recording.topics import INTENT_TOPIC

OpenTab = Callable[..., Tab]

CONSTRUCTION = Path(__file__).resolve().parents[2] / "src/cobench/data/tasks/construction.yaml"

WIDTH_TOLERANCE = 0.01
"""How far a bar's width (as a fraction of its track) may be from its probability: a pixel
of the track is about 0.005."""

BARS = """() => [...document.querySelectorAll('#intent li')].map((row) => {
    const track = row.querySelector('.track');
    const fill = row.querySelector('.fill');
    return {
        name: row.dataset.hypothesis,
        label: row.querySelector('.name').textContent,
        value: row.querySelector('.value').textContent,
        width: fill.getBoundingClientRect().width / track.clientWidth,
        likely: row.classList.contains('likely'),
    };
})"""
"""Each bar on the page, top to bottom."""


def bars(tab: Tab) -> list[dict[str, Any]]:
    result: list[dict[str, Any]] = tab.page.evaluate(BARS)
    return result


def drawn_at(tab: Tab) -> float | None:
    """The time of the belief the page drew last (None before any)."""
    t: float | None = tab.page.evaluate("window.cobench?.intent?.t ?? null")
    return t


def assert_shows(tab: Tab, belief: dict[str, Any]) -> None:
    """The page's bars are ``belief``'s: its hypotheses in order, each as wide as its
    probability with the value printed to 2 decimals, only the most likely highlighted."""
    shown = bars(tab)
    probabilities = belief["probabilities"]
    assert [bar["name"] for bar in shown] == list(probabilities)
    assert [bar["label"] for bar in shown] == list(probabilities)
    for bar in shown:
        p = probabilities[bar["name"]]
        assert bar["width"] == pytest.approx(p, abs=WIDTH_TOLERANCE), bar
        assert bar["value"] == f"{p:.2f}"
        assert bar["likely"] is (bar["name"] == belief["most_likely"])
    assert not tab.page.locator("#intent-empty").is_visible()


def belief(t: Any, probabilities: dict[str, Any], likely: str) -> dict[str, Any]:
    """An ``/intent/human`` message (well formed only if its parts are)."""
    return {"t": t, "agent": "robot", "probabilities": probabilities, "most_likely": likely}


BAD = [
    b"not json",
    b"[0.2, 0.8]",
    b"null",
    b"{}",
    encode({"t": 9.0, "agent": "robot", "most_likely": "none"}),
    encode({"probabilities": {"join_bases": 0.5, "none": 0.5}, "most_likely": "none"}),
    encode(belief("9.0", {"join_bases": 0.5, "none": 0.5}, "none")),
    encode(belief(9.0, {"join_bases": "0.5", "none": 0.5}, "none")),
    encode(belief(9.0, {"join_bases": None, "none": 0.5}, "none")),
    encode(belief(9.0, {"join_bases": 1.5, "none": -0.5}, "join_bases")),
    encode(belief(9.0, {}, "none")),
    encode(belief(9.0, {"join_bases": 0.5, "none": 0.5}, "place_top")),
    encode({"t": 9.0, "probabilities": [0.5, 0.5], "most_likely": "none"}),
]
"""Messages on ``/intent/human`` that are no belief: not JSON, not an object, fields missing,
a time or probability that is no number (or outside [0, 1]), a most likely one not among them."""


def test_the_panel_waits_for_a_belief_draws_its_bars_and_ignores_bad_messages(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    server = start_demo(task=CONSTRUCTION)  # the tablet alone: nobody else publishes beliefs
    tab = open_tab(server.url + "workbench")
    page = tab.page
    page.wait_for_selector("#connection.ok", timeout=15_000)
    assert page.locator("#intent-empty").is_visible()
    assert "No belief yet" in page.locator("#intent-empty").inner_text()
    assert bars(tab) == []
    # "none" is drawn last whatever the order it comes in
    first = belief(2.0, {"none": 0.25, "join_bases": 0.15, "place_top": 0.6}, "place_top")
    ordered = belief(2.0, {"join_bases": 0.15, "place_top": 0.6, "none": 0.25}, "place_top")

    def shown_once_sent() -> bool:  # sent again until the page's subscription is up
        server.bus.publish(INTENT_TOPIC, encode(first))
        return drawn_at(tab) == 2.0

    wait_until(shown_once_sent, "the first belief on the page")
    assert_shows(tab, ordered)
    assert "2.00 s" in page.locator("#intent-t").inner_text()
    for k, payload in enumerate(BAD, start=1):
        server.bus.publish(INTENT_TOPIC, payload)
        wait_until(
            lambda k=k: page.evaluate("window.cobench.stats.intentIgnored") >= k,
            f"bad message {k} to reach the page",
        )
        assert_shows(tab, ordered)  # still the last good one
    second = belief(2.05, {"join_bases": 0.7, "place_top": 0.1, "none": 0.2}, "join_bases")
    server.bus.publish(INTENT_TOPIC, encode(second))
    wait_until(lambda: drawn_at(tab) == 2.05, "the next belief")
    assert_shows(tab, second)
    tab.screenshot("workbench-intent-bars", tmp_path)
    assert tab.errors == []


@pytest.mark.slow
def test_after_a_peer_episode_the_bars_are_the_last_belief_published(
    start_demo: DemoFactory, open_tab: OpenTab, tmp_path: Path
) -> None:
    # a remote human who never moves: both roles stay hypotheses; 6 s at 20x real time
    server = start_demo(mode="peer", human="remote", speed=20.0, kinect=False, max_time=6.0)
    assert server.realtime is not None
    episode = server.realtime.episode
    received: list[dict[str, Any]] = []
    lock = threading.Lock()

    def on_belief(payload: bytes) -> None:
        with lock:
            received.append(json.loads(payload))

    server.bus.subscribe(INTENT_TOPIC, on_belief)
    tab = open_tab(server.url + "workbench")
    tab.page.wait_for_selector("#connection.ok", timeout=15_000)

    def last() -> dict[str, Any] | None:
        """The last belief, once it is published again (the episode has ended)."""
        with lock:
            repeated = len(received) >= 2 and received[-1] == received[-2]
            return received[-1] if repeated else None

    final = wait_until(last, "the last belief, published again", timeout=120.0)
    assert episode.finished
    wait_until(lambda: drawn_at(tab) == final["t"], "the page to draw the last belief")
    assert list(final["probabilities"]) == ["join_bases", "place_top", "none"]
    assert final["t"] == pytest.approx(6.0, abs=0.06)  # the last one formed before the end
    assert_shows(tab, final)
    tab.screenshot("workbench-intent-episode", tmp_path)
    assert tab.errors == []
