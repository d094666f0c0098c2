"""A social force node that starts mid-episode takes the hand's history from its publisher,
answers estimates by their ``(t, newest)``, and a lockstep executive's force feed asks for
the estimates it missed (in-process bus)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cobench.runtime import InProcessBus
from cobench.runtime.bus import Reply
from cobench.runtime.clock import CLOCK_TOPIC, clock_message
from cobench.runtime.codec import decode, encode
from cobench.runtime.distributed import ForceFeed, JournalBus
from cobench.runtime.nodes import (
    HAND_TOPIC,
    HandPosition,
    Header,
    Point,
    SocialForceNode,
    Time,
    decode_social_force,
    ellipse_message,
)
from cobench.runtime.nodes.hand_history import (
    HandHistory,
    fetch_hand_history,
    hand_history_service,
    serve_hand_history,
)
from cobench.runtime.nodes.messages import (
    EstimateReply,
    EstimateRequest,
    social_force_estimate_service,
)
from cobench.socialforce import SocialForceParams

TICK = 0.01


def hand(t: float, x: float) -> HandPosition:
    return HandPosition(Header(Time.from_seconds(t)), Point(x, 0.1 * x, 0.1), 1.0, False)


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    yield bus
    bus.close()


def play(bus: InProcessBus, history: HandHistory, start: int, stop: int) -> float:
    """Ticks ``start..stop-1`` as the simulator sends them: ``/clock``, then a hand sample
    every third tick (kept in ``history``); the last tick's time."""
    t = 0.0
    for k in range(start, stop):
        t = round(k * TICK, 6)
        bus.publish(CLOCK_TOPIC, clock_message(t))
        if k % 3 == 0:
            sample = hand(t, 0.02 * k)
            history.add(sample)
            bus.publish(HAND_TOPIC, encode(sample))
    return t


def test_a_history_keeps_the_newest_samples() -> None:
    history = HandHistory(keep=3)
    for k in range(5):
        history.add(hand(k * 0.1, k))
    assert [s.t for s in history.samples()] == pytest.approx([0.2, 0.3, 0.4])
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="keep must be"):
            HandHistory(keep=bad)  # type: ignore[arg-type]


def test_a_history_is_served_and_fetched_and_a_missing_or_bad_one_is_none(
    bus: InProcessBus,
) -> None:
    assert fetch_hand_history(bus, timeout=0.2) is None  # nobody serves it
    history = HandHistory()
    history.add(hand(1.0, 0.5))
    serving = serve_hand_history(bus, history)
    assert fetch_hand_history(bus) == history.samples()
    serving.close()

    def garbage(payload: bytes, reply: Reply) -> None:
        reply(b'{"samples": [{"header": 1}]}')

    bus.serve(hand_history_service(), garbage)
    assert fetch_hand_history(bus) is None


def test_a_node_started_late_gives_the_estimates_of_one_that_saw_every_sample(
    bus: InProcessBus,
) -> None:
    history = HandHistory()
    serving = serve_hand_history(bus, history)
    first = SocialForceNode(bus, sim_time=True, history=None)
    t = play(bus, history, 0, 120)
    first.close()
    late = SocialForceNode(bus, sim_time=True)  # missed all of it
    assert late.restored == 40
    published: list[bytes] = []
    bus.subscribe("/social_force/human", published.append)
    reference = SocialForceNode(bus, "reference", sim_time=True, history=None)
    for sample in history.samples():
        reference.on_hand(sample)
    bus.publish(CLOCK_TOPIC, clock_message(t + TICK))
    ours = decode_social_force(published[-1])
    newest = history.samples()[-1].t
    assert ours.ellipse is not None
    assert (ours.t, ours.newest) == (t + TICK, newest)
    assert ours.ellipse == ellipse_message(reference.estimator.ellipse(t + TICK))
    late.close()
    reference.close()
    serving.close()


def test_samples_that_come_while_the_history_is_taken_are_kept_once_in_order(
    bus: InProcessBus,
) -> None:
    history = HandHistory()
    for k in range(5):
        history.add(hand(k * 0.03, 0.01 * k))

    def answer_late(payload: bytes, reply: Reply) -> None:
        # Two samples go out while the history is on its way: one it has, one it has not.
        bus.publish(HAND_TOPIC, encode(history.samples()[-1]))
        bus.publish(HAND_TOPIC, encode(hand(0.15, 0.05)))
        reply(encode({"samples": history.samples()}))

    bus.serve(hand_history_service(), answer_late)
    node = SocialForceNode(bus)
    assert node.restored == 6
    assert len(node.estimator) == 6
    assert node.estimator.newest_time == pytest.approx(0.15)
    assert (node.dropped, node.repeats, node.published) == (0, 0, 0)
    node.close()


def _ask(bus: InProcessBus, t: float, newest: float | None) -> EstimateReply:
    payload = bus.call(social_force_estimate_service("human"), encode(EstimateRequest(t, newest)))
    return decode(payload, EstimateReply)


def test_the_node_answers_an_estimate_by_its_time_and_newest_sample(bus: InProcessBus) -> None:
    node = SocialForceNode(bus, params=SocialForceParams(window=0.1), history=None)
    for k in range(10):
        node.on_hand(hand(k * 0.03, 0.01 * k))
    published = node.last
    assert published is not None
    assert published.ellipse is not None
    assert _ask(bus, published.t, published.newest).estimate == published
    # Never published, made from the samples held: the window ending later, with fewer.
    later = _ask(bus, 0.3, published.newest)
    assert later.ok
    assert later.estimate is not None
    assert later.estimate.ellipse is not None
    assert later.estimate.ellipse == ellipse_message(node.estimator.ellipse(0.3))
    assert later.estimate.ellipse != published.ellipse
    # Before any sample there is no force; past the samples held, not yet.
    none = _ask(bus, 0.05, None)
    assert none.ok
    assert none.estimate is not None
    assert none.estimate.ellipse is None
    ahead = _ask(bus, 0.4, 0.4)
    assert (ahead.ok, ahead.retry) == (False, True)
    assert "newest sample here is at 0.27" in ahead.error
    # Malformed, or too far back for the samples kept: refused, not to be asked again.
    bad = decode(bus.call(social_force_estimate_service("human"), b'{"t": "x"}'), EstimateReply)
    assert (bad.ok, bad.retry) == (False, False)
    assert "invalid estimate request" in bad.error
    for k in range(10, 80):
        node.on_hand(hand(k * 0.03, 0.01 * k))
    old = _ask(bus, 0.3, 0.27)
    assert (old.ok, old.retry) == (False, False)
    assert "cannot estimate" in old.error
    node.close()


def test_a_feed_asks_for_an_estimate_it_missed_and_gets_the_published_one(
    bus: InProcessBus,
) -> None:
    node = SocialForceNode(bus, history=None)
    for k in range(6):
        node.on_hand(hand(k * 0.03, 0.01 * k))
    published = node.last
    assert published is not None
    assert published.ellipse is not None
    feed = ForceFeed(bus)  # started after the estimate went out
    ellipse = feed.estimate(published.t, published.newest)
    assert ellipse is not None
    assert ellipse_message(ellipse) == published.ellipse
    assert (feed.asked, feed.missed) == (1, 0)
    feed.close()
    node.close()


def test_a_feed_without_a_node_gives_up_after_its_patience_then_waits_less(
    bus: InProcessBus,
) -> None:
    feed = ForceFeed(bus, patience=0.6, timeout=0.2)
    began = time.monotonic()
    assert feed.estimate(1.0, 0.9) is None
    first = time.monotonic() - began
    began = time.monotonic()
    assert feed.estimate(1.01, 0.9) is None
    second = time.monotonic() - began
    assert feed.missed == 2
    assert first >= 0.6
    assert second < first
    feed.close()


def test_a_journaled_feed_decides_on_the_journal_s_estimates_when_replaying(
    bus: InProcessBus, tmp_path: Path
) -> None:
    path = tmp_path / "executive.journal"
    node = SocialForceNode(bus, history=None)
    for k in range(6):
        node.on_hand(hand(k * 0.03, 0.01 * k))
    published = node.last
    assert published is not None
    journal = JournalBus(bus, path, {"node": "executive"})
    feed = ForceFeed(bus, journal=journal)
    first = feed.estimate(published.t, published.newest)
    feed.close()
    journal.close()
    node.close()  # no social force node any more: the journal answers
    again = JournalBus(bus, path, {"node": "executive"})
    replayed = ForceFeed(bus, journal=again, patience=0.2)
    assert again.resumed
    second = replayed.estimate(published.t, published.newest)
    assert first is not None
    assert second is not None
    assert second.to_dict() == first.to_dict()
    assert (replayed.asked, replayed.missed) == (0, 0)
    replayed.close()
    again.close()
