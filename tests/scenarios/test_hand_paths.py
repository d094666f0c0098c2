"""The scripted hand: where it is when, and that its noise is the seeded generator's only."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobench.motion import minimum_jerk
from cobench.scenarios.hand_paths import LANDMARKS, HandPath, Waypoint, construction_gestures


def test_minimum_jerk_is_a_smooth_monotone_ramp() -> None:
    s = np.linspace(0.0, 1.0, 101)
    values = np.array([minimum_jerk(v) for v in s])
    assert values[0] == 0.0
    assert values[-1] == 1.0
    assert minimum_jerk(0.5) == pytest.approx(0.5)
    assert np.all(np.diff(values) >= 0)


@given(st.floats(0.0, 20.0))
def test_position_stays_on_the_segments_between_waypoints(t: float) -> None:
    path = HandPath((0.0, 0.0), (Waypoint((1.0, 0.0), move=2.0, hold=1.0),))
    x, y = path.position(t)
    assert y == 0.0
    assert 0.0 <= x <= 1.0


def test_path_reaches_each_waypoint_and_holds_it() -> None:
    path = HandPath((0.0, 0.0), (Waypoint((1.0, 0.0), 1.0, hold=0.5), Waypoint((1.0, 1.0), 1.0)))
    assert path.duration == 2.5
    assert path.position(1.0) == (1.0, 0.0)
    assert path.position(1.4) == (1.0, 0.0)
    assert path.position(2.5) == (1.0, 1.0)
    assert path.position(99.0) == (1.0, 1.0)
    assert path.position(-1.0) == (0.0, 0.0)


def test_sampling_is_deterministic_per_seed_and_noise_is_as_asked() -> None:
    path = construction_gestures()
    t1, p1 = path.sample(30.0, np.random.default_rng(3))
    t2, p2 = path.sample(30.0, np.random.default_rng(3))
    _, p3 = path.sample(30.0, np.random.default_rng(4))
    assert np.array_equal(t1, t2)
    assert np.array_equal(p1, p2)
    assert not np.array_equal(p1, p3)
    clean = np.array([path.position(t) for t in t1.tolist()])
    assert np.std(p1 - clean) == pytest.approx(0.003, rel=0.1)
    assert t1[1] - t1[0] == pytest.approx(1 / 30)
    assert t1[-1] <= path.duration


def test_gestures_visit_the_blue_block_before_the_red_one() -> None:
    path = construction_gestures()
    times = np.arange(0, path.duration, 0.05)

    def first_visit(name: str) -> float:
        target = LANDMARKS[name]
        for t in times.tolist():
            if math.dist(path.position(t), target) < 1e-6:
                return t
        raise AssertionError(f"never reached {name}")

    assert first_visit("blue_block") < first_visit("red_block")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"position": (0.0, math.nan), "move": 1.0}, "position"),
        ({"position": (0.0, 0.0), "move": 0.0}, "move"),
        ({"position": (0.0, 0.0), "move": 1.0, "hold": -1.0}, "hold"),
    ],
)
def test_bad_waypoints_are_refused(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        Waypoint(**kwargs)  # type: ignore[arg-type]


def test_empty_path_and_bad_rate_are_refused() -> None:
    with pytest.raises(ValueError, match="waypoint"):
        HandPath((0.0, 0.0), ())
    with pytest.raises(ValueError, match="rate"):
        construction_gestures().sample(0.0, np.random.default_rng(0))
