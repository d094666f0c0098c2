"""The simulator's journal (JournalBus) on an in-process bus: answers kept as they come,
replayed without asking anyone when it is opened again, then live; a replay that asks for
something else, a journal of another episode and a damaged journal are refused."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.runtime.bus import InProcessBus, Reply
from cobench.runtime.distributed import JournalBus, JournalDivergenceError, JournalError

EPISODE = {"scenario": "fig5", "seed": 0}


class Counter:
    """A service answering ``<n>:<request>``: each answer unique, so a replayed one shows."""

    def __init__(self, bus: InProcessBus) -> None:
        self.calls: list[bytes] = []
        bus.serve("/count", self.handle)

    def handle(self, payload: bytes, reply: Reply) -> None:
        self.calls.append(payload)
        reply(f"{len(self.calls)}:".encode() + payload)


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    yield bus
    bus.close()


def _session(bus: InProcessBus, path: Path, requests: list[bytes]) -> list[bytes]:
    journal = JournalBus(bus, path, EPISODE)
    try:
        return [journal.call("/count", request) for request in requests]
    finally:
        journal.close()


def test_a_reopened_journal_answers_from_itself_then_goes_live(
    bus: InProcessBus, tmp_path: Path
) -> None:
    counter = Counter(bus)
    published: list[bytes] = []
    bus.subscribe("/clock", published.append)
    path = tmp_path / "sim.journal"
    first = JournalBus(bus, path, EPISODE)
    assert not first.resumed
    ids = first.request_ids()
    first_ids = [ids(), ids()]
    first.publish("/clock", b"1")
    answers = [first.call("/count", b"a"), first.call("/count", b"b")]
    first.close()
    assert answers == [b"1:a", b"2:b"]
    assert published == [b"1"]

    again = JournalBus(bus, path, EPISODE)
    assert again.resumed
    assert again.replaying
    assert again.replayed == 2
    ids = again.request_ids()
    assert [ids(), ids()] == first_ids  # a replayed request has its first id
    again.publish("/clock", b"1")  # replayed: the others saw it the first time
    assert [again.call("/count", b"a"), again.call("/count", b"b")] == answers
    assert len(counter.calls) == 2  # nobody was asked again
    assert not again.replaying
    again.publish("/clock", b"2")
    assert again.call("/count", b"c") == b"3:c"  # live
    again.close()
    assert published == [b"1", b"2"]
    assert again.suppressed == 1
    assert _session(bus, path, [b"a", b"b", b"c"]) == [b"1:a", b"2:b", b"3:c"]


def test_a_replay_that_asks_for_something_else_is_refused(
    bus: InProcessBus, tmp_path: Path
) -> None:
    Counter(bus)
    path = tmp_path / "sim.journal"
    _session(bus, path, [b"a", b"b"])
    again = JournalBus(bus, path, EPISODE)
    assert again.call("/count", b"a") == b"1:a"
    with pytest.raises(JournalDivergenceError, match=r"call 2 of 2 is /count.*did not replay"):
        again.call("/count", b"x")
    again.close()


def test_a_journal_of_another_episode_is_refused_and_left_as_it_was(
    bus: InProcessBus, tmp_path: Path
) -> None:
    Counter(bus)
    path = tmp_path / "sim.journal"
    _session(bus, path, [b"a"])
    before = path.read_bytes()
    with pytest.raises(JournalError, match=r"journal of episode .* not of this one"):
        JournalBus(bus, path, {**EPISODE, "seed": 1})
    assert path.read_bytes() == before


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"hello\n", "line 1 is not a journal header"),
        (b'{"format": "something-else"}\n', "not a cobench-journal/1 file"),
        (b'{"format": "cobench-journal/1", "episode": {}}\n', "the header has no nonce"),
    ],
)
def test_a_file_that_is_not_a_journal_is_refused(
    bus: InProcessBus, tmp_path: Path, content: bytes, message: str
) -> None:
    path = tmp_path / "sim.journal"
    path.write_bytes(content)
    with pytest.raises(JournalError, match=message):
        JournalBus(bus, path, EPISODE)
    assert path.read_bytes() == content


@pytest.mark.parametrize(
    "line",
    [
        b'{"service": "/count"}',
        b'{"service": "/count", "request": "00", "reply": 5}',
        b'{"service": "/count", "request": "00", "reply": "not base64!"}',
        b'{"published": 0}',  # fewer than the count before it
        b'{"published": true}',
        b"[1, 2]",
    ],
)
def test_a_damaged_entry_is_refused_with_its_line(
    bus: InProcessBus, tmp_path: Path, line: bytes
) -> None:
    Counter(bus)
    path = tmp_path / "sim.journal"
    journal = JournalBus(bus, path, EPISODE)
    journal.call("/count", b"a")
    journal.publish("/clock", b"1")
    journal.close()
    path.write_bytes(path.read_bytes() + line + b"\n")
    with pytest.raises(JournalError, match="line 4 is not a journal entry"):
        JournalBus(bus, path, EPISODE)


def test_what_the_dead_simulator_published_after_its_last_answer_is_not_sent_again(
    bus: InProcessBus, tmp_path: Path
) -> None:
    Counter(bus)
    published: list[bytes] = []
    bus.subscribe("/clock", published.append)
    path = tmp_path / "sim.journal"
    first = JournalBus(bus, path, EPISODE)
    first.publish("/clock", b"1")
    first.call("/count", b"a")
    first.publish("/clock", b"2")  # ... and the kill came before the next call
    first.close()
    again = JournalBus(bus, path, EPISODE)
    again.publish("/clock", b"1")
    assert again.call("/count", b"a") == b"1:a"
    assert again.replaying  # a message still to hold back
    again.publish("/clock", b"2")
    assert not again.replaying
    again.publish("/clock", b"3")
    again.close()
    assert published == [b"1", b"2", b"3"]
    assert again.suppressed == 2


def test_the_journal_of_an_ended_episode_is_refused(bus: InProcessBus, tmp_path: Path) -> None:
    Counter(bus)
    path = tmp_path / "sim.journal"
    journal = JournalBus(bus, path, EPISODE)
    journal.call("/count", b"a")
    journal.end()
    journal.close()
    with pytest.raises(JournalError, match="an episode that has ended"):
        JournalBus(bus, path, EPISODE)


def test_a_line_cut_short_by_the_kill_is_dropped(bus: InProcessBus, tmp_path: Path) -> None:
    counter = Counter(bus)
    path = tmp_path / "sim.journal"
    _session(bus, path, [b"a", b"b"])
    whole = path.read_bytes()
    path.write_bytes(whole[:-7])  # the kill came while the second answer was being written
    # The second call is asked again (its answer was lost); the answers so far are kept.
    assert _session(bus, path, [b"a", b"b", b"c"]) == [b"1:a", b"3:b", b"4:c"]
    assert counter.calls == [b"a", b"b", b"b", b"c"]
    assert _session(bus, path, [b"a", b"b", b"c"]) == [b"1:a", b"3:b", b"4:c"]


@settings(max_examples=40, deadline=None)
@given(
    requests=st.lists(st.binary(max_size=40), min_size=1, max_size=12),
    dies_after=st.integers(min_value=0, max_value=12),
    cut=st.integers(min_value=0, max_value=30),
)
def test_a_simulator_started_again_any_time_sees_the_answers_it_would_have(
    tmp_path_factory: pytest.TempPathFactory, requests: list[bytes], dies_after: int, cut: int
) -> None:
    """However far the first run got, and wherever in its last line the kill came, a second
    run over the same requests sees each answered once, in the order first asked."""
    bus = InProcessBus()
    try:
        counter = Counter(bus)
        path = tmp_path_factory.mktemp("journal") / "sim.journal"
        done = min(dies_after, len(requests))
        _session(bus, path, requests[:done])
        data = path.read_bytes()
        header_end = data.index(b"\n") + 1
        cut_short = data[: max(header_end, len(data) - cut)]
        path.write_bytes(cut_short)
        kept = cut_short.count(b"\n") - 1  # whole entries the kill left
        answers = _session(bus, path, requests)
        assert [a.split(b":", 1)[1] for a in answers] == requests
        numbers = [int(a.split(b":", 1)[0]) for a in answers]
        # the kept answers replayed as they were, every other request asked live, in order
        assert numbers == [*range(1, kept + 1), *range(done + 1, done + len(requests) - kept + 1)]
        assert len(counter.calls) == done + len(requests) - kept
    finally:
        bus.close()


def test_requests_taken_are_journaled_and_handed_back_in_order_when_reopened(
    bus: InProcessBus, tmp_path: Path
) -> None:
    path = tmp_path / "executive.journal"
    first = JournalBus(bus, path, EPISODE)
    first.receive("/tick", b"one")
    first.receive("/other", b"\x00binary")
    first.receive("/tick", b"two")
    first.close()
    again = JournalBus(bus, path, EPISODE)
    assert again.resumed
    assert (again.replayed, again.taken) == (0, 3)
    assert again.received("/tick") == [b"one", b"two"]
    assert again.received("/other") == [b"\x00binary"]
    assert not again.replaying  # requests are the node's to make again, not the bus's
    again.close()


def test_a_damaged_request_line_is_refused_with_its_line(bus: InProcessBus, tmp_path: Path) -> None:
    path = tmp_path / "executive.journal"
    journal = JournalBus(bus, path, EPISODE)
    journal.receive("/tick", b"one")
    journal.close()
    path.write_bytes(path.read_bytes() + b'{"received": "/tick", "payload": "not base64!"}\n')
    with pytest.raises(JournalError, match=r"line 3 is not a journal entry: payload is not base64"):
        JournalBus(bus, path, EPISODE)


def test_an_answer_got_another_way_is_journaled_and_replayed(
    bus: InProcessBus, tmp_path: Path
) -> None:
    path = tmp_path / "executive.journal"
    fetched: list[bytes] = []

    def fetch() -> bytes:
        fetched.append(b"x")
        return f"estimate {len(fetched)}".encode()

    first = JournalBus(bus, path, EPISODE)
    assert first.recall("/estimate", b"(1, 0.9)", fetch) == b"estimate 1"
    first.close()
    again = JournalBus(bus, path, EPISODE)
    assert again.recall("/estimate", b"(1, 0.9)", fetch) == b"estimate 1"  # not fetched again
    assert again.recall("/estimate", b"(2, 1.9)", fetch) == b"estimate 2"
    assert len(fetched) == 2
    again.close()
