"""SnapshotMemo: what was made from a snapshot is made again exactly when the snapshot's
content (or its version's type) differs, also after the caller changed a dict it passed."""

from __future__ import annotations

from typing import Any

from cobench.tasks import SnapshotMemo, load_task


def counting() -> tuple[SnapshotMemo[int], list[Any]]:
    made: list[Any] = []

    def make(snapshot: Any) -> int:
        made.append(snapshot)
        return len(made)

    return SnapshotMemo(make), made


def test_an_equal_snapshot_is_served_the_last_result() -> None:
    memo, made = counting()
    tree = load_task("construction")
    assert memo(tree.snapshot()) == 1
    assert memo(tree.snapshot()) == 1
    tree.claim("place_top", "robot")
    assert memo(tree.snapshot()) == 2
    assert len(made) == 2


def test_a_snapshot_changed_in_place_is_made_again() -> None:
    memo, _ = counting()
    snapshot = load_task("construction").snapshot()
    assert memo(snapshot) == 1
    snapshot["root"]["children"][0]["owner"] = "human"
    assert memo(snapshot) == 2


def test_a_version_of_another_type_is_made_again() -> None:
    memo, _ = counting()
    snapshot = load_task("construction").snapshot()
    snapshot["version"] = 1
    assert memo(snapshot) == 1
    assert memo({**snapshot, "version": True}) == 2
