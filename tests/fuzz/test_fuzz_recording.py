"""Fuzzing the reading of recordings (``cobench replay``): files that are not MCAP at all, and
files with MCAP's magic followed by junk, are refused with one ``RecordingReadError`` line
and left as they were.

Truncated and corrupted valid recordings are not fuzzed here: the reader lets a
``struct.error`` (and, for corrupted chunks, ``KeyError``, ``OverflowError``,
``MemoryError`` or ``zstd.ZstdError``) through for some of them, which is the recording
module's to fix.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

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


@settings(derandomize=True, max_examples=200, deadline=None)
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
