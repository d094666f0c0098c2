"""The tracker's parts: the constant-velocity filter and the voxel clustering kernel."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.perception import ConstantVelocityFilter
from cobench.perception._kernels import voxel_clusters


def test_filter_starts_at_the_first_measurement_and_learns_the_velocity() -> None:
    f = ConstantVelocityFilter(measurement_std=0.003, acceleration_std=5.0)
    assert not f.initialized
    with pytest.raises(RuntimeError):
        f.predict(0.0)
    assert np.array_equal(f.update(0.0, [0.1, 0.2, 0.3]), [0.1, 0.2, 0.3])
    for k in range(1, 40):
        f.update(k / 30, [0.1 + 0.3 * k / 30, 0.2, 0.3])
    assert f.velocity == pytest.approx([0.3, 0.0, 0.0], abs=0.02)
    assert f.predict(40 / 30) == pytest.approx([0.1 + 0.3 * 40 / 30, 0.2, 0.3], abs=0.002)


def test_filter_smooths_noise() -> None:
    rng = np.random.default_rng(0)
    f = ConstantVelocityFilter(measurement_std=0.005, acceleration_std=0.5)
    raw, smooth = [], []
    for k in range(200):
        z = np.array([0.0, 0.0, 0.1]) + rng.normal(0.0, 0.005, 3)
        smooth.append(f.update(k / 30, z))
        raw.append(z)
    assert np.std(np.array(smooth)[50:, 0]) < 0.5 * np.std(np.array(raw)[50:, 0])


def test_filter_refuses_time_going_back_or_bad_measurements_without_change() -> None:
    f = ConstantVelocityFilter(0.003, 5.0)
    f.update(1.0, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="precedes"):
        f.update(0.5, [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="finite"):
        f.update(1.1, [np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        f.update(1.1, [0.0, 0.0])
    assert f.time == 1.0
    assert np.array_equal(f.position, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="measurement_std"):
        ConstantVelocityFilter(0.0, 1.0)


def _reference_components(points: np.ndarray, voxel: float, link: int) -> list[set[int]]:
    """Connected components by brute force over the occupied voxels."""
    wide = points.astype(np.float64)
    cells = np.floor((wide - wide.min(axis=0)) / voxel).astype(np.int64)
    keys = sorted({tuple(c) for c in cells})
    index = {k: i for i, k in enumerate(keys)}
    parent = list(range(len(keys)))

    def find(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for a in keys:
        for b in keys:
            if max(abs(a[k] - b[k]) for k in range(3)) <= link:
                parent[find(index[a])] = find(index[b])
    groups: dict[int, set[int]] = {}
    for i, c in enumerate(cells):
        groups.setdefault(find(index[tuple(c)]), set()).add(i)
    return sorted(groups.values(), key=min)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(1, 120),
    link=st.integers(1, 2),
)
def test_voxel_clusters_match_brute_force(seed: int, count: int, link: int) -> None:
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.1, 0.1, (count, 3)).astype(np.float32)
    labels = np.empty(count, dtype=np.int64)
    n = voxel_clusters(points, 0.02, link, labels)
    got = {}
    for i, label in enumerate(labels):
        got.setdefault(int(label), set()).add(i)
    assert n == len(got)
    assert sorted(got.values(), key=min) == _reference_components(points, 0.02, link)


def test_voxel_clusters_of_nothing() -> None:
    assert voxel_clusters(np.empty((0, 3), dtype=np.float32), 0.01, 2, np.empty(0, np.int64)) == 0
