"""SocialForceEstimator: hand-worked examples of the paper's construction, streaming, bad input."""

import math

import numpy as np
import pytest

from cobench.socialforce import Ellipse, SocialForceEstimator, SocialForceParams, fit_ellipse

HZ = 30.0


def feed(est: SocialForceEstimator, positions, t0: float = 0.0, dt: float = 1 / HZ) -> None:
    for i, p in enumerate(positions):
        est.add(t0 + i * dt, p)


def straight_reach(direction, start, n: int = 11, step: float = 0.02):
    u = np.asarray(direction, dtype=float)
    u = u / np.linalg.norm(u)
    return np.asarray(start, dtype=float) + np.outer(np.arange(n) * step, u), u


# --- hand-worked examples -------------------------------------------------------------------


def test_straight_line_reach_2d() -> None:
    # s_i = 0.02 i, i = 0..10: mean 0.1, var (ddof 1) = 0.02² · Σ(i-5)²/10 = 0.02² · 11.
    positions, u = straight_reach((math.cos(math.pi / 6), math.sin(math.pi / 6)), (0.1, -0.3))
    est = SocialForceEstimator()
    feed(est, positions)
    e = est.ellipse()
    assert isinstance(e, Ellipse)
    assert e.axes[0] == pytest.approx(2 * 0.02 * math.sqrt(11.0), rel=1e-12)
    assert e.axes[1] == 0.01  # the min_axis floor: a line has no width
    assert abs(e.rotation[:, 0] @ u) == pytest.approx(1.0, abs=1e-12)
    assert math.remainder(e.angle - math.pi / 6, math.pi) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(e.mean, positions.mean(axis=0), atol=1e-15)
    np.testing.assert_array_equal(e.latest, positions[-1])
    np.testing.assert_allclose(e.center, positions[-1], atol=1e-15)  # lead = 1
    perp = np.array([-u[1], u[0]])
    a = e.axes[0]
    pts = [e.center, e.center + 0.5 * a * u, e.center - 0.5 * a * u, e.center + 0.005 * perp,
           e.center + 1.01 * a * u, e.center + 0.0101 * perp]  # fmt: skip
    np.testing.assert_allclose(est.value(pts), [1.0, 0.5, 0.5, 0.5, 0.0, 0.0], atol=1e-9)


def test_straight_line_reach_3d() -> None:
    positions, u = straight_reach((1.0, 2.0, 2.0), (0.0, 0.2, 0.9))
    est = SocialForceEstimator(dims=3)
    feed(est, positions)
    e = est.ellipse()
    assert e is not None
    assert e.dims == 3
    np.testing.assert_allclose(e.axes, [2 * 0.02 * math.sqrt(11.0), 0.01, 0.01], rtol=1e-12)
    assert abs(e.rotation[:, 0] @ u) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(e.rotation.T @ e.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(e.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(e.center, positions[-1], atol=1e-15)
    assert est.value(e.center + 0.5 * e.axes[0] * u)[0] == pytest.approx(0.5)


@pytest.mark.parametrize("dims", [2, 3])
def test_still_hand_gives_a_min_axis_circle_on_the_hand(dims: int) -> None:
    hand = np.array([0.3, -0.2, 0.8][:dims])
    est = SocialForceEstimator(dims=dims)
    feed(est, [hand] * 10)
    e = est.ellipse()
    assert e is not None
    np.testing.assert_array_equal(e.axes, np.full(dims, 0.01))
    np.testing.assert_allclose(e.center, hand, atol=1e-15)
    np.testing.assert_allclose(e.mean, hand, atol=1e-15)
    offset = np.zeros(dims)
    values = []
    for distance in (0.0, 0.005, 0.01, 0.02):
        offset[-1] = distance
        values.append(est.value(hand + offset)[0])
    np.testing.assert_allclose(values, [1.0, 0.5, 0.0, 0.0], atol=1e-12)


def test_still_hand_with_larger_min_axis() -> None:
    est = SocialForceEstimator(SocialForceParams(min_axis=0.05))
    feed(est, [(1.0, 1.0)] * 5)
    np.testing.assert_array_equal(est.ellipse().axes, [0.05, 0.05])


def test_min_axis_zero_still_gives_a_usable_ellipse() -> None:
    est = SocialForceEstimator(SocialForceParams(min_axis=0.0))
    feed(est, [(1.0, 1.0)] * 5)
    e = est.ellipse()
    assert np.all(e.axes > 0)
    assert est.value((1.0, 1.0))[0] == 1.0
    assert est.value((1.0, 1.001))[0] == 0.0


POSITIONS_4 = [(0.0, 0.0), (0.1, 0.0), (0.1, 0.1), (0.3, 0.2)]


def test_window_lower_bound_is_inclusive() -> None:
    # now - window = 1.75 - 0.75 = 1.0 exactly: the sample at t = 1.0 is in the window.
    est = SocialForceEstimator(SocialForceParams(min_samples=4))
    est.extend([1.0, 1.25, 1.5, 1.75], POSITIONS_4)
    e = est.ellipse()
    assert e is not None
    np.testing.assert_allclose(e.mean, np.mean(POSITIONS_4, axis=0), atol=1e-15)


def test_sample_just_before_the_window_is_left_out() -> None:
    est = SocialForceEstimator(SocialForceParams(min_samples=4))
    est.extend([1.0 - 1e-6, 1.25, 1.5, 1.75], POSITIONS_4)
    assert est.ellipse() is None
    np.testing.assert_array_equal(est.value([[0.3, 0.2]]), [0.0])
    est3 = SocialForceEstimator(SocialForceParams(min_samples=3))
    est3.extend([1.0 - 1e-6, 1.25, 1.5, 1.75], POSITIONS_4)
    np.testing.assert_allclose(est3.ellipse().mean, np.mean(POSITIONS_4[1:], axis=0), atol=1e-15)


def test_window_upper_bound_is_inclusive_and_later_samples_are_left_out() -> None:
    est = SocialForceEstimator(SocialForceParams(min_samples=3))
    est.extend([1.0, 1.25, 1.5, 1.75], POSITIONS_4)
    e = est.ellipse(now=1.5)
    assert e is not None
    np.testing.assert_array_equal(e.latest, POSITIONS_4[2])
    np.testing.assert_allclose(e.mean, np.mean(POSITIONS_4[:3], axis=0), atol=1e-15)
    assert est.ellipse(now=1.4) is None  # only two samples in [0.65, 1.4]


def test_now_in_the_future_slides_the_window() -> None:
    est = SocialForceEstimator()
    est.extend([0.0, 0.1, 0.2, 0.5], POSITIONS_4)
    assert est.ellipse(now=0.85) is not None  # [0.1, 0.85] holds three
    assert est.ellipse(now=0.95) is None  # [0.2, 0.95] holds two
    assert est.ellipse(now=100.0) is None
    np.testing.assert_array_equal(est.value([[0.3, 0.2]], now=100.0), [0.0])


def test_now_more_than_one_window_before_the_newest_raises() -> None:
    est = SocialForceEstimator()
    est.extend([0.0, 0.5, 1.0, 1.1, 1.5, 2.0], [(0.0, 0.0)] * 6)
    assert est.ellipse(now=1.25) is not None  # exactly one window before: allowed
    for now in (1.2, 0.0, -5.0, math.nan, -math.inf):
        with pytest.raises(ValueError, match="now"):
            est.ellipse(now=now)
        with pytest.raises(ValueError, match="now"):
            est.value([0.0, 0.0], now=now)


@pytest.mark.parametrize("lead", [0.0, 0.5, 1.0, 2.0])
def test_lead_moves_the_centre_along_the_inertia(lead: float) -> None:
    positions = np.array([(0.0, 0.0), (0.1, 0.05), (0.15, 0.2), (0.4, 0.3)])
    est = SocialForceEstimator(SocialForceParams(lead=lead))
    feed(est, positions)
    e = est.ellipse()
    mean, latest = positions.mean(axis=0), positions[-1]
    np.testing.assert_allclose(e.mean, mean, atol=1e-15)
    np.testing.assert_allclose(e.center, mean + lead * (latest - mean), atol=1e-15)
    expected = {0.0: mean, 1.0: latest, 2.0: 2 * latest - mean}.get(lead)
    if expected is not None:
        np.testing.assert_allclose(e.center, expected, atol=1e-15)
    # the ellipse shape does not depend on lead
    ref = SocialForceEstimator(SocialForceParams(lead=1.0))
    feed(ref, positions)
    np.testing.assert_array_equal(e.axes, ref.ellipse().axes)
    np.testing.assert_array_equal(e.rotation, ref.ellipse().rotation)


def test_min_samples_default_three() -> None:
    est = SocialForceEstimator()
    assert est.ellipse() is None
    np.testing.assert_array_equal(est.value([[0.0, 0.0], [1.0, 1.0]]), [0.0, 0.0])
    est.add(0.0, (0.0, 0.0))
    est.add(0.1, (0.1, 0.0))
    assert est.ellipse() is None
    np.testing.assert_array_equal(est.value((0.1, 0.0)), [0.0])
    est.add(0.2, (0.2, 0.0))
    assert est.ellipse() is not None
    assert est.value((0.2, 0.0))[0] == pytest.approx(1.0)


def test_min_samples_counts_only_the_window() -> None:
    est = SocialForceEstimator()
    est.extend([0.0, 0.01, 0.02], [(0.0, 0.0), (0.1, 0.0), (0.2, 0.0)])
    assert est.ellipse() is not None
    est.add(5.0, (1.0, 1.0))
    assert est.ellipse() is None
    est.extend([5.1, 5.2], [(1.0, 1.1), (1.0, 1.2)])
    assert est.ellipse() is not None


def test_min_samples_one_and_five() -> None:
    one = SocialForceEstimator(SocialForceParams(min_samples=1))
    one.add(0.0, (0.4, 0.5))
    e = one.ellipse()
    assert e is not None
    np.testing.assert_array_equal(e.center, [0.4, 0.5])
    np.testing.assert_array_equal(e.axes, [0.01, 0.01])
    five = SocialForceEstimator(SocialForceParams(min_samples=5))
    feed(five, [(0.01 * i, 0.0) for i in range(4)])
    assert five.ellipse() is None
    five.add(0.2, (0.05, 0.0))
    assert five.ellipse() is not None


def test_eigenvalue_mode_uses_the_eigenvalue_itself() -> None:
    # x in {-0.5, 0, 0.5}: variance (ddof 1) = 0.25; sigma mode: 2·0.5 = 1.0, eigenvalue: 0.25.
    positions = [(-0.5, 1.0), (0.0, 1.0), (0.5, 1.0)]
    eig = SocialForceEstimator(SocialForceParams(axes="eigenvalue"))
    sig = SocialForceEstimator(SocialForceParams(axes="sigma"))
    sig3 = SocialForceEstimator(SocialForceParams(sigma_scale=3.0))
    for est in (eig, sig, sig3):
        feed(est, positions)
    np.testing.assert_allclose(eig.ellipse().axes, [0.25, 0.01], rtol=1e-12)
    np.testing.assert_allclose(sig.ellipse().axes, [1.0, 0.01], rtol=1e-12)
    np.testing.assert_allclose(sig3.ellipse().axes, [1.5, 0.01], rtol=1e-12)
    assert abs(eig.ellipse().rotation[0, 0]) == pytest.approx(1.0)


def test_eigenvalue_mode_on_hand_motion_is_floored() -> None:
    # A 10 cm reach has λ ≈ 1e-3 m², below min_axis: the paper's literal wording is tiny.
    est = SocialForceEstimator(SocialForceParams(axes="eigenvalue"))
    feed(est, straight_reach((1.0, 0.0), (0.0, 0.0), n=6)[0])
    np.testing.assert_array_equal(est.ellipse().axes, [0.01, 0.01])


def test_general_covariance_matches_np_cov() -> None:
    rng = np.random.default_rng(7)
    positions = rng.normal(size=(12, 2)) * [0.2, 0.05] + [0.5, 0.5]
    est = SocialForceEstimator(SocialForceParams(min_axis=0.0))
    feed(est, positions, dt=0.05)
    e = est.ellipse()
    lam = (e.axes / 2.0) ** 2
    np.testing.assert_allclose(
        e.rotation @ np.diag(lam) @ e.rotation.T, np.cov(positions, rowvar=False), atol=1e-14
    )


# --- speed modulation -----------------------------------------------------------------------


def test_speed_modulation() -> None:
    params = SocialForceParams(modulation="speed", reference_speed=0.5)
    slow = SocialForceEstimator(params)
    feed(slow, [(0.01 * i, 0.0) for i in range(10)])  # 0.3 m/s
    e = slow.ellipse()
    assert e.magnitude == pytest.approx(0.6)
    assert slow.value(e.center)[0] == pytest.approx(0.6)
    fast = SocialForceEstimator(params)
    feed(fast, [(0.05 * i, 0.0) for i in range(10)])  # 1.5 m/s: saturates
    assert fast.ellipse().magnitude == 1.0
    still = SocialForceEstimator(params)
    feed(still, [(0.2, 0.2)] * 5)
    assert still.ellipse().magnitude == 0.0
    np.testing.assert_array_equal(still.value([(0.2, 0.2)]), [0.0])


def test_speed_modulation_uses_path_length_not_displacement() -> None:
    # back and forth 2 cm per sample at 30 Hz: 0.6 m/s of path, ~0 displacement
    params = SocialForceParams(modulation="speed", reference_speed=1.2)
    est = SocialForceEstimator(params)
    feed(est, [(0.02 * (i % 2), 0.0) for i in range(9)])
    assert est.ellipse().magnitude == pytest.approx(0.5)


def test_speed_modulation_off_by_default_and_zero_duration() -> None:
    est = SocialForceEstimator()
    feed(est, [(0.2, 0.2)] * 5)
    assert est.ellipse().magnitude == 1.0
    same_time = SocialForceEstimator(SocialForceParams(modulation="speed"))
    same_time.extend([1.0, 1.0, 1.0], [(0.0, 0.0), (0.1, 0.0), (0.0, 0.1)])
    assert 0.0 <= same_time.ellipse().magnitude <= 1.0


# --- streaming ------------------------------------------------------------------------------


def test_equal_times_are_allowed() -> None:
    est = SocialForceEstimator()
    est.add(1.0, (0.0, 0.0))
    est.add(1.0, (0.1, 0.0))
    est.extend([1.0, 1.0], [(0.2, 0.0), (0.3, 0.0)])
    assert len(est) == 4
    assert est.newest_time == 1.0
    assert est.ellipse() is not None


def test_newest_time_and_len() -> None:
    est = SocialForceEstimator()
    assert len(est) == 0
    assert est.newest_time is None
    est.add(2, (0.0, 0.0))
    est.add(np.float64(2.5), np.array([0.0, 1.0]))
    assert len(est) == 2
    assert est.newest_time == 2.5
    est.clear()
    assert len(est) == 0
    assert est.newest_time is None
    assert est.ellipse() is None
    est.add(0.0, (0.0, 0.0))  # after clear, older times are accepted again
    assert len(est) == 1


def test_extend_equals_repeated_add_bitwise() -> None:
    rng = np.random.default_rng(11)
    times = np.cumsum(rng.uniform(0.0, 0.05, 200))
    positions = rng.uniform(-1, 1, (200, 2))
    one = SocialForceEstimator()
    for t, p in zip(times, positions, strict=True):
        one.add(t, p)
    batch = SocialForceEstimator()
    for chunk in np.array_split(np.arange(200), 7):
        batch.extend(times[chunk], positions[chunk])
    assert len(one) == len(batch)
    assert one.ellipse() == batch.ellipse()
    assert one.ellipse() is not None


def test_memory_stays_bounded_over_ten_minutes_at_30_hz() -> None:
    est = SocialForceEstimator()
    n = int(600 * HZ)
    bound = int(2 * 0.75 * HZ) + 2
    rng = np.random.default_rng(0)
    positions = rng.uniform(-0.5, 0.5, (n, 2))
    longest = 0
    for i in range(n):
        est.add(i / HZ, positions[i])
        longest = max(longest, len(est))
    assert longest <= bound
    assert len(est) >= int(0.75 * HZ)  # at least a window's worth is kept
    # after all that, the ellipse is still exactly that of the last window
    times = np.arange(n) / HZ
    last = times >= times[-1] - 0.75 - 1e-9
    assert est.ellipse() == fit_ellipse(times[last], positions[last])


def test_memory_stays_bounded_with_batches() -> None:
    est = SocialForceEstimator()
    for second in range(600):
        times = second + np.arange(30) / HZ
        est.extend(times, np.zeros((30, 2)))
        assert len(est) <= int(2 * 0.75 * HZ) + 2
    big = SocialForceEstimator()
    big.extend(np.arange(10_000) / HZ, np.zeros((10_000, 2)))  # one batch over many windows
    assert len(big) <= int(2 * 0.75 * HZ) + 2
    assert big.ellipse() is not None


# --- bad input leaves the estimator unchanged ------------------------------------------------


def _snapshot(est: SocialForceEstimator):
    e = est.ellipse()
    return len(est), est.newest_time, None if e is None else e.to_dict(), e


def _assert_unchanged(est: SocialForceEstimator, before) -> None:
    after = _snapshot(est)
    assert after[:3] == before[:3]
    assert after[3] == before[3]


def _primed() -> SocialForceEstimator:
    est = SocialForceEstimator()
    feed(est, [(0.0, 0.0), (0.05, 0.01), (0.1, 0.03), (0.14, 0.06)], t0=1.0)
    return est


NEWEST = 1.0 + 3 / HZ


@pytest.mark.parametrize(
    ("t", "position", "match"),
    [
        (2.0, (math.nan, 0.0), "position must be finite"),
        (2.0, (0.0, math.inf), "position must be finite"),
        (2.0, (-math.inf, 0.0), "position must be finite"),
        (math.nan, (0.0, 0.0), "time must be finite"),
        (math.inf, (0.0, 0.0), "time must be finite"),
        (-math.inf, (0.0, 0.0), "time must be finite"),
        (NEWEST - 1e-6, (0.0, 0.0), "older"),
        (0.0, (0.0, 0.0), "older"),
        (2.0, (0.0, 0.0, 0.0), "position must have shape"),
        (2.0, (0.0,), "position must have shape"),
        (2.0, [[0.0, 0.0]], "position must have shape"),
        (2.0, 0.0, "position must have shape"),
        ("2.0", (0.0, 0.0), "time must be a number"),
        (None, (0.0, 0.0), "time must be a number"),
    ],
)
def test_bad_add_raises_and_changes_nothing(t, position, match) -> None:
    est = _primed()
    before = _snapshot(est)
    assert before[1] == NEWEST
    with pytest.raises(ValueError, match=match):
        est.add(t, position)
    _assert_unchanged(est, before)


@pytest.mark.parametrize(
    ("times", "positions", "match"),
    [
        ([2.0, 2.1, 2.2], [(0.0, 0.0), (math.nan, 0.0), (0.0, 0.0)], "positions must be finite"),
        ([2.0, 2.1, 2.2], [(0.0, 0.0), (0.0, 0.0), (0.0, math.inf)], "positions must be finite"),
        ([2.0, math.nan, 2.2], [(0.0, 0.0)] * 3, "times must be finite"),
        ([2.0, 2.1, math.inf], [(0.0, 0.0)] * 3, "times must be finite"),
        ([2.0, 2.2, 2.1], [(0.0, 0.0)] * 3, "non-decreasing"),
        ([NEWEST - 1e-6, 2.1, 2.2], [(0.0, 0.0)] * 3, "older"),
        ([2.0, 2.1], [(0.0, 0.0)] * 3, "positions must have shape"),
        ([2.0, 2.1, 2.2], [(0.0, 0.0, 0.0)] * 3, "positions must have shape"),
        ([[2.0, 2.1, 2.2]], [(0.0, 0.0)] * 3, "times must have shape"),
        (2.0, [(0.0, 0.0)], "times must have shape"),
    ],
)
def test_bad_extend_raises_and_adds_nothing(times, positions, match) -> None:
    est = _primed()
    before = _snapshot(est)
    with pytest.raises(ValueError, match=match):
        est.extend(times, positions)
    _assert_unchanged(est, before)


def test_empty_extend_is_a_no_op() -> None:
    est = _primed()
    before = _snapshot(est)
    est.extend([], np.empty((0, 2)))
    _assert_unchanged(est, before)


def test_bad_sample_into_empty_estimator_keeps_it_empty() -> None:
    est = SocialForceEstimator()
    with pytest.raises(ValueError, match="finite"):
        est.add(0.0, (math.nan, 0.0))
    assert len(est) == 0
    assert est.newest_time is None


@pytest.mark.parametrize("dims", [0, -1, 2.0, True, "2"])
def test_bad_dims_raise(dims) -> None:
    with pytest.raises(ValueError, match="dims"):
        SocialForceEstimator(dims=dims)


def test_value_wrong_point_shape_raises_with_or_without_an_ellipse() -> None:
    for est in (SocialForceEstimator(), _primed()):
        with pytest.raises(ValueError, match="shape"):
            est.value([0.0, 0.0, 0.0])
        with pytest.raises(ValueError, match="shape"):
            est.value(np.zeros((3, 3)))
        assert est.value([0.0, 0.0]).shape == (1,)
        assert est.value(np.zeros((5, 2))).shape == (5,)


def test_value_nan_point_with_an_ellipse_raises() -> None:
    with pytest.raises(ValueError, match="finite"):
        _primed().value([[0.0, math.nan]])


def test_ellipse_follows_new_samples_at_the_same_time_and_explicit_now() -> None:
    est = SocialForceEstimator()
    est.extend([1.0, 1.0, 1.0], [(0.0, 0.0), (0.1, 0.0), (0.2, 0.0)])
    first = est.ellipse()
    est.add(1.0, (0.2, 0.3))  # same time as the newest: a different window content
    second = est.ellipse()
    assert second != first
    np.testing.assert_allclose(second.mean, [0.125, 0.075], atol=1e-15)
    at_two = est.ellipse(now=1.5)
    est.add(1.4, (1.0, 1.0))
    assert est.ellipse(now=1.5) != at_two
    np.testing.assert_array_equal(est.ellipse(now=1.5).latest, [1.0, 1.0])
    est.clear()
    est.extend([1.0, 1.0, 1.0], [(0.0, 0.0), (0.1, 0.0), (0.2, 0.0)])
    assert est.ellipse() == first
