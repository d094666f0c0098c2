"""Fuzzing the reading of recordings (``cobench replay``): files that are not MCAP at all,
files with MCAP's magic followed by junk, and real recordings cut short or with bytes changed
are refused with one ``RecordingReadError`` line (or read in part, when what is left is whole)
and left as they were.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.runtime.bus import InProcessBus
from cobench.runtime.codec import encode
from cobench.runtime.recording import McapRecorder
from cobench.runtime.recording.replay import RecordingReadError, iter_topic, replay
from cobench.runtime.recording.topics import OBSERVATION_TOPIC

MAGIC = b"\x89MCAP0\r\n"


def refusal(path: Path) -> str:
    try:
        list(iter_topic(path, OBSERVATION_TOPIC))
        replay(path)
    except RecordingReadError as error:
        return str(error)
    raise AssertionError(f"{path} was read as a recording")


@settings(derandomize=True, database=None, max_examples=200, deadline=None)
@given(
    content=st.binary(max_size=500).filter(lambda b: not b.startswith(MAGIC))
    | st.text(max_size=200).map(str.encode)
    | st.binary(max_size=300).map(lambda junk: MAGIC + junk)
)
def test_a_file_that_is_not_a_recording_is_refused_with_one_line(
    tmp_path_factory: Any, content: bytes
) -> None:
    folder: Path = tmp_path_factory.mktemp("mcap")
    path = folder / "run.mcap"
    path.write_bytes(content)
    message = refusal(path)
    assert str(path) in message
    assert "\n" not in message
    assert path.read_bytes() == content
    assert [p.name for p in folder.iterdir()] == ["run.mcap"]


def test_a_missing_file_or_a_folder_is_refused(tmp_path: Path) -> None:
    assert "no recording" in refusal(tmp_path / "missing.mcap")
    assert "not a file" in refusal(tmp_path)


def _recording(folder: Path) -> bytes:
    """A small real recording: 40 JSON messages and 40 typed ones, zstd chunks."""
    path = folder / "whole.mcap"
    bus = InProcessBus()
    with McapRecorder(path, bus, [OBSERVATION_TOPIC, "/hand/position"], clock=lambda: 1.0):
        for k in range(40):
            bus.publish(OBSERVATION_TOPIC, encode({"k": k, "pad": "x" * 40}))
            hand = {"header": {"stamp": {"sec": k, "nanosec": 0}, "frame_id": "world"}}
            bus.publish("/hand/position", encode({**hand, "point": {"x": k, "y": 0, "z": 0}}))
    bus.close()
    return path.read_bytes()


@settings(derandomize=True, database=None, max_examples=150, deadline=None)
@given(cut=st.floats(0.0, 1.0, exclude_max=True), flips=st.lists(st.integers(0, 10**6), max_size=4))
def test_a_recording_cut_short_or_changed_is_refused_or_read_in_part(
    tmp_path_factory: Any, cut: float, flips: list[int]
) -> None:
    folder: Path = tmp_path_factory.mktemp("mcap")
    whole = _recording(folder)
    content = bytearray(whole[: max(8, int(len(whole) * cut))] if not flips else whole)
    for flip in flips:
        if len(content) > 8:
            content[8 + flip % (len(content) - 8)] ^= 0xFF  # the magic stays: an MCAP file
    path = folder / "run.mcap"
    path.write_bytes(bytes(content))
    refused: str | None = None
    payloads: list[bytes] = []
    try:
        payloads = list(iter_topic(path, OBSERVATION_TOPIC))
    except RecordingReadError as error:
        refused = str(error)
    if refused is not None:
        assert str(path) in refused
        assert "\n" not in refused
    assert len(payloads) <= 40
    assert path.read_bytes() == bytes(content)
