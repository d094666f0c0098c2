"""Hypothesis properties of the social force: the maths of docs/design.md §2 and its invariances."""

import math
import threading

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from sfhelpers import (
    COORD,
    UNIT,
    around,
    ellipses_2d,
    estimator_from,
    reference_fit,
    reference_value,
    rotation_2d,
    unit_frame_points,
    unit_radius,
    windowed_samples,
)

from cobench.socialforce import SocialForceEstimator, SocialForceField, SocialForceParams, _kernels
from cobench.socialforce.ellipse import fit_ellipse

FAST = settings(deadline=None, max_examples=60)
SLOW = settings(deadline=None, max_examples=15)

params_strategy = st.builds(
    SocialForceParams,
    axes=st.sampled_from(["sigma", "eigenvalue"]),
    sigma_scale=st.sampled_from([1.0, 2.0, 3.0]),
    min_axis=st.sampled_from([0.01, 0.002, 0.05]),
    lead=st.sampled_from([0.0, 0.5, 1.0, 2.0]),
    falloff=st.sampled_from(["linear", "step"]),
)
linear_params = st.builds(
    SocialForceParams,
    axes=st.sampled_from(["sigma", "eigenvalue"]),
    min_axis=st.sampled_from([0.01, 0.002, 0.05]),
    lead=st.sampled_from([0.0, 1.0, 2.0]),
)


# --- the construction against an independent reference -------------------------------------


@FAST
@given(st.data(), st.sampled_from([2, 3]), linear_params)
def test_value_matches_the_reference_construction(data, dims, params) -> None:
    times, positions = data.draw(windowed_samples(dims=dims))
    e = estimator_from(times, positions, params, dims).ellipse()
    assert e is not None
    center, axes, q = reference_fit(positions, params)
    np.testing.assert_allclose(e.center, center, atol=1e-12)
    np.testing.assert_allclose(e.axes, axes, rtol=1e-9, atol=1e-12)
    pts = around(e, data.draw(unit_frame_points(dims)))
    np.testing.assert_allclose(e.value(pts), reference_value(center, q, pts), atol=1e-9)


@FAST
@given(st.data(), st.sampled_from([2, 3]), st.sampled_from(["sigma", "eigenvalue"]))
def test_axes_and_rotation_are_the_eigen_decomposition_of_np_cov(data, dims, mode) -> None:
    times, positions = data.draw(windowed_samples(dims=dims, min_n=2))
    k = data.draw(st.sampled_from([1.0, 2.0]))
    params = SocialForceParams(axes=mode, sigma_scale=k, min_axis=0.0, min_samples=2)
    e = estimator_from(times, positions, params, dims).ellipse()
    assert e is not None
    rot = e.rotation
    np.testing.assert_allclose(rot.T @ rot, np.eye(dims), atol=1e-12)
    assert np.linalg.det(rot) > 0
    assert np.all(np.diff(e.axes) <= 0), "axes must be largest first"
    assert np.all(e.axes > 0)
    lam = (e.axes / k) ** 2 if mode == "sigma" else e.axes
    # axes are never below 1e-9 (the singularity guard of min_axis = 0): in eigenvalue mode an
    # eigenvalue below that is lifted to 1e-9, so the reconstruction is only that exact there
    lam = np.where(e.axes <= 1e-9, 0.0, lam)
    tol = 1e-12 if mode == "sigma" else 2e-9
    cov = np.cov(positions, rowvar=False, ddof=1)
    np.testing.assert_allclose(rot @ np.diag(lam) @ rot.T, cov, atol=tol)
    for i in range(dims):  # axes[i] goes with rotation[:, i]
        np.testing.assert_allclose(cov @ rot[:, i], lam[i] * rot[:, i], atol=10 * tol)
    np.testing.assert_allclose(e.mean, positions.mean(axis=0), atol=1e-14)
    np.testing.assert_array_equal(e.latest, positions[-1])


@FAST
@given(st.data(), params_strategy, st.sampled_from([2, 3]))
def test_axes_are_floored_and_centre_follows_lead(data, params, dims) -> None:
    times, positions = data.draw(windowed_samples(dims=dims))
    e = estimator_from(times, positions, params, dims).ellipse()
    assert np.all(e.axes >= params.min_axis)
    np.testing.assert_allclose(e.center, e.mean + params.lead * (e.latest - e.mean), atol=1e-15)
    assert e.falloff == params.falloff


# --- invariances ------------------------------------------------------------------------------


@FAST
@given(
    st.data(),
    st.sampled_from([2, 3]),
    linear_params,
    hnp.arrays(np.float64, 3, elements=COORD),
    st.floats(-1e3, 1e3),
)
def test_translation_equivariance(data, dims, params, shift, time_shift) -> None:
    times, positions = data.draw(windowed_samples(dims=dims))
    v = shift[:dims]
    est = estimator_from(times, positions, params, dims)
    moved = estimator_from(times + time_shift, positions + v, params, dims)
    pts = around(est.ellipse(), data.draw(unit_frame_points(dims)))
    np.testing.assert_allclose(moved.value(pts + v), est.value(pts), atol=1e-9)


@FAST
@given(st.data(), linear_params, st.floats(-math.pi, math.pi))
def test_rotation_equivariance_2d(data, params, theta) -> None:
    times, positions = data.draw(windowed_samples(dims=2))
    rot = rotation_2d(theta)
    est = estimator_from(times, positions, params)
    turned = estimator_from(times, positions @ rot.T, params)
    pts = around(est.ellipse(), data.draw(unit_frame_points(2)))
    np.testing.assert_allclose(turned.value(pts @ rot.T), est.value(pts), atol=1e-9)
    e, f = est.ellipse(), turned.ellipse()
    np.testing.assert_allclose(f.axes, e.axes, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(f.center, rot @ e.center, atol=1e-12)


@FAST
@given(st.data(), st.sampled_from([2, 3]), params_strategy)
def test_determinism_bitwise(data, dims, params) -> None:
    times, positions = data.draw(windowed_samples(dims=dims))
    a = estimator_from(times, positions, params, dims)
    b = SocialForceEstimator(params, dims)
    for t, p in zip(times, positions, strict=True):
        b.add(t, p)
    ea, eb = a.ellipse(), b.ellipse()
    assert ea == eb
    assert ea.to_dict() == eb.to_dict()
    assert ea == fit_ellipse(times, positions, params)
    pts = around(ea, data.draw(unit_frame_points(dims)))
    np.testing.assert_array_equal(a.value(pts), b.value(pts))
    np.testing.assert_array_equal(a.value(pts), a.value(pts))


# --- values -------------------------------------------------------------------------------------


@FAST
@given(st.data(), st.sampled_from([2, 3]), params_strategy)
def test_values_in_unit_interval_one_at_centre_zero_outside(data, dims, params) -> None:
    times, positions = data.draw(windowed_samples(dims=dims))
    e = estimator_from(times, positions, params, dims).ellipse()
    pts = around(e, data.draw(unit_frame_points(dims)))
    v = e.value(pts)
    assert v.shape == (pts.shape[0],)
    assert np.all((v >= 0.0) & (v <= 1.0))
    assert e.value(e.center)[0] == 1.0
    far = np.linalg.norm(pts - e.center, axis=1) > e.axes[0] * (1 + 1e-9)
    np.testing.assert_array_equal(v[far], 0.0)
    r = unit_radius(e, pts)
    outside = r > 1 + 1e-9
    np.testing.assert_array_equal(v[outside], 0.0)
    if params.falloff == "step":
        assert set(np.unique(v)) <= {0.0, 1.0}
        np.testing.assert_array_equal(v[r < 1 - 1e-9], 1.0)
    else:
        np.testing.assert_allclose(v, np.maximum(0.0, 1.0 - r), atol=1e-9)


@FAST
@given(st.data(), st.floats(-math.pi, math.pi))
def test_random_far_points_are_zero(data, theta) -> None:
    times, positions = data.draw(windowed_samples(dims=2))
    e = estimator_from(times, positions).ellipse()
    direction = np.array([math.cos(theta), math.sin(theta)])
    scale = data.draw(st.floats(1.0 + 1e-6, 100.0))
    assert e.value(e.center + direction * e.axes[0] * scale)[0] == 0.0


@FAST
@given(windowed_samples(dims=2, min_n=2), st.floats(0.05, 2.0))
def test_speed_modulation_magnitude(samples, reference_speed) -> None:
    times, positions = samples
    assume(times[-1] > times[0])
    params = SocialForceParams(modulation="speed", reference_speed=reference_speed, min_samples=2)
    e = estimator_from(times, positions, params).ellipse()
    path = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    duration = float(times[-1] - times[0])
    expected = min(1.0, path / duration / reference_speed)  # python floats: may be inf, no warning
    assert math.isclose(e.magnitude, expected, rel_tol=1e-9, abs_tol=1e-12)
    assert e.value(e.center)[0] == e.magnitude
    assert np.all(e.value(around(e, np.full((1, 2), 0.3))) <= e.magnitude)


# --- the window ---------------------------------------------------------------------------------


@FAST
@given(
    st.lists(st.integers(0, 300), min_size=1, max_size=60),
    st.integers(-48, 80),
    st.integers(1, 5),
    st.data(),
)
def test_window_selection_and_bounded_memory(ticks, now_offset, min_samples, data) -> None:
    # Times on a 1/64 s grid so that now - window (0.75 s = 48 ticks) is exact.
    ticks = np.sort(np.array(ticks))
    times = ticks / 64.0
    positions = data.draw(hnp.arrays(np.float64, (ticks.size, 2), elements=COORD))
    params = SocialForceParams(min_samples=min_samples)
    est = estimator_from(times, positions, params)
    newest = times[-1]
    assert est.newest_time == newest
    assert len(est) <= np.count_nonzero(times >= newest - 2 * 0.75)
    assert len(est) >= np.count_nonzero(times >= newest - 0.75)
    now = (ticks[-1] + now_offset) / 64.0
    inside = (times >= now - 0.75) & (times <= now)
    expected = fit_ellipse(times[inside], positions[inside], params)
    got = est.ellipse(now)
    assert (got is None) == (expected is None)
    if got is not None:
        np.testing.assert_allclose(got.center, expected.center, atol=1e-12)
        np.testing.assert_allclose(got.axes, expected.axes, atol=1e-12)
        np.testing.assert_array_equal(got.latest, expected.latest)
    too_old = (ticks[-1] - 49) / 64.0
    try:
        est.ellipse(too_old)
    except ValueError:
        pass
    else:
        raise AssertionError("now more than a window before the newest sample must raise")


@FAST
@given(
    st.lists(st.tuples(st.sampled_from(["a", "b", "c"]), COORD, COORD), min_size=1, max_size=40),
    st.data(),
)
def test_field_combines_per_agent_values(samples, data) -> None:
    field = SocialForceField(SocialForceParams(min_axis=0.3))
    clock: dict[str, float] = {}
    for agent, x, y in samples:
        clock[agent] = clock.get(agent, 0.0) + 0.05
        field.add(agent, clock[agent], (x, y))
    pts = data.draw(hnp.arrays(np.float64, (8, 2), elements=COORD))
    parts = field.values(pts)
    assert set(parts) == set(field.ellipses())
    stack = np.array(list(parts.values())).reshape(-1, 8)
    np.testing.assert_array_equal(
        field.value(pts), stack.max(axis=0) if len(parts) else np.zeros(8)
    )
    np.testing.assert_allclose(
        field.value(pts, combine="sum"), np.clip(stack.sum(axis=0), 0.0, 1.0), atol=1e-15
    )
    skip = data.draw(st.sampled_from(["a", "b", "c"]))
    assert skip not in field.values(pts, exclude=(skip,))
    for agent, est_part in field.values(pts, exclude=(skip,)).items():
        np.testing.assert_array_equal(est_part, field.estimator(agent).value(pts))


# --- rasterize ----------------------------------------------------------------------------------


def _cell_centres(origin, resolution, shape):
    i, j = np.indices(shape)
    xs = origin[0] + (j + 0.5) * resolution
    ys = origin[1] + (i + 0.5) * resolution
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


@settings(deadline=None, max_examples=100)
@given(
    ellipses_2d(),
    st.floats(0.002, 0.3),
    st.integers(0, 40),
    st.integers(0, 40),
    st.tuples(st.floats(-1.5, 0.5), st.floats(-1.5, 0.5)),
)
def test_rasterize_equals_value_at_cell_centres(e, resolution, ny, nx, placement) -> None:
    # origin placed relative to the centre, so the ellipse is inside, partly or entirely outside
    extent = np.array([nx, ny]) * resolution
    origin = e.center + np.array(placement) * np.maximum(extent, 4 * e.axes[0])
    grid = e.rasterize(origin, resolution, (ny, nx))
    assert grid.shape == (ny, nx)
    centres = _cell_centres(origin, resolution, (ny, nx))
    expected = e.value(centres).reshape(ny, nx)
    if e.falloff == "linear":
        np.testing.assert_allclose(grid, expected, atol=1e-12)
    else:
        clear = np.abs(unit_radius(e, centres).reshape(ny, nx) - 1.0) > 1e-9
        np.testing.assert_array_equal(grid[clear], expected[clear])


@FAST
@given(st.data(), st.floats(0.005, 0.2), st.integers(1, 30), st.integers(1, 30), COORD, COORD)
def test_rasterize_fitted_ellipse_anywhere(data, resolution, ny, nx, ox, oy) -> None:
    times, positions = data.draw(windowed_samples(dims=2))
    e = estimator_from(times, positions).ellipse()
    grid = e.rasterize((ox, oy), resolution, (ny, nx))
    expected = e.value(_cell_centres((ox, oy), resolution, (ny, nx))).reshape(ny, nx)
    np.testing.assert_allclose(grid, expected, atol=1e-12)


# --- the compiled kernel against the numpy reference -------------------------------------------


def _kernel_inputs(e, unit_points):
    pts = np.ascontiguousarray(around(e, unit_points))
    return pts, e.center, e.inverse


def _assert_kernel_matches(e, pts, step: bool, magnitude: float) -> None:
    got = _kernels.value(pts, e.center, e.inverse, step, magnitude)
    ref = _kernels.value_reference(pts, e.center, e.inverse, step, magnitude)
    assert got.shape == ref.shape == (pts.shape[0],)
    if step:
        clear = np.abs(unit_radius(e, pts) - 1.0) > 1e-9
        np.testing.assert_array_equal(got[clear], ref[clear])
    else:
        np.testing.assert_allclose(got, ref, atol=1e-12)


def test_kernel_is_compiled() -> None:
    # numba is a declared dependency: the kernel under test is the compiled one
    have_jit = getattr(_kernels, "have_jit", None)
    assert have_jit() if callable(have_jit) else _kernels.HAVE_JIT


@FAST
@given(
    ellipses_2d(),
    hnp.arrays(np.float64, st.tuples(st.integers(0, 200), st.just(2)), elements=UNIT),
    st.booleans(),
    st.floats(0.0, 1.0),
)
def test_kernel_matches_reference_small(e, unit_points, step, magnitude) -> None:
    pts, _, _ = _kernel_inputs(e, unit_points)
    _assert_kernel_matches(e, pts, step, magnitude)


@FAST
@given(st.data(), st.booleans(), st.floats(0.0, 1.0))
def test_kernel_matches_reference_small_3d(data, step, magnitude) -> None:
    times, positions = data.draw(windowed_samples(dims=3))
    e = estimator_from(times, positions, dims=3).ellipse()
    pts, _, _ = _kernel_inputs(e, data.draw(unit_frame_points(3, max_n=100)))
    _assert_kernel_matches(e, pts, step, magnitude)


LARGE = max(16_384, _kernels.PARALLEL_MIN_POINTS)
"""At or above the kernel's parallel threshold (16384 in the issue; the source may raise it)."""


@SLOW
@given(
    ellipses_2d(),
    st.one_of(st.integers(16_384, 20_000), st.integers(LARGE, LARGE + 5_000)),
    st.integers(0, 2**32 - 1),
    st.booleans(),
    st.floats(0.0, 1.0),
)
def test_kernel_matches_reference_large_parallel(e, n, seed, step, magnitude) -> None:
    rng = np.random.default_rng(seed)
    pts, _, _ = _kernel_inputs(e, rng.uniform(-1.5, 1.5, (n, 2)))
    _assert_kernel_matches(e, pts, step, magnitude)
    # the parallel path agrees with the serial one, point by point
    whole = e.value(pts)
    pieces = np.concatenate([e.value(c) for c in np.array_split(pts, 4)])
    np.testing.assert_allclose(whole, pieces, rtol=0, atol=1e-15)


def test_kernel_is_safe_from_several_threads() -> None:
    rng = np.random.default_rng(5)
    est = SocialForceEstimator()
    est.extend(np.arange(10) / 30, rng.uniform(-0.1, 0.1, (10, 2)))
    e = est.ellipse()
    pts = np.ascontiguousarray(around(e, rng.uniform(-1.5, 1.5, (40_000, 2))))
    expected = e.value(pts)
    results: list[np.ndarray] = []
    errors: list[BaseException] = []

    def work() -> None:
        try:
            for _ in range(5):
                results.append(e.value(pts))
                e.rasterize((-1.0, -1.0), 0.01, (200, 200))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(results) == 20
    for r in results:
        np.testing.assert_array_equal(r, expected)
