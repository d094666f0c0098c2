"""Ellipse: construction and validation, value, rasterize, to_dict/from_dict (worked examples)."""

import dataclasses
import json
import math

import numpy as np
import pytest

from cobench.socialforce import Ellipse, SocialForceParams, _kernels, fit_ellipse, principal_axes

S2 = math.sqrt(0.5)
ROT45 = [[S2, -S2], [S2, S2]]


def make(**overrides) -> Ellipse:
    fields = {
        "center": [1.0, 2.0],
        "axes": [0.4, 0.1],
        "rotation": ROT45,
        "mean": [0.9, 1.9],
        "latest": [1.0, 2.0],
    }
    fields.update(overrides)
    return Ellipse(**fields)


# --- construction ---------------------------------------------------------------------------


def test_fields_are_float_arrays_of_the_right_shape() -> None:
    e = make()
    assert e.dims == 2
    for name in ("center", "axes", "mean", "latest"):
        arr = getattr(e, name)
        assert arr.dtype == np.float64
        assert arr.shape == (2,)
    assert e.rotation.shape == (2, 2)
    assert e.falloff == "linear"
    assert e.magnitude == 1.0


def test_frozen_and_read_only() -> None:
    e = make()
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.center = np.zeros(2)  # type: ignore[misc]
    for name in ("center", "axes", "rotation", "mean", "latest", "inverse"):
        arr = getattr(e, name)
        assert not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 5.0


def test_fitted_ellipse_arrays_are_read_only() -> None:
    e = fit_ellipse([0.0, 0.1, 0.2], [[0.0, 0.0], [0.1, 0.0], [0.2, 0.05]])
    assert e is not None
    for name in ("center", "axes", "rotation", "mean", "latest", "inverse"):
        assert not getattr(e, name).flags.writeable


def test_construction_copies_its_inputs() -> None:
    center = np.array([1.0, 2.0])
    e = make(center=center)
    center[0] = 99.0
    assert e.center[0] == 1.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("center", [math.nan, 0.0]),
        ("center", [[1.0, 2.0]]),
        ("center", 1.0),
        ("center", []),
        ("axes", [0.4]),
        ("axes", [0.4, 0.0]),
        ("axes", [0.4, -0.1]),
        ("axes", [math.inf, 0.1]),
        ("rotation", [[1.0, 0.0], [0.0, 2.0]]),
        ("rotation", [[1.0, 1.0], [0.0, 1.0]]),
        ("rotation", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
        ("rotation", [1.0, 0.0]),
        ("rotation", [[math.nan, 0.0], [0.0, 1.0]]),
        ("mean", [0.0, 0.0, 0.0]),
        ("mean", [0.0, math.nan]),
        ("latest", [math.inf, 0.0]),
        ("latest", [0.0]),
        ("falloff", "cubic"),
        ("magnitude", 1.5),
        ("magnitude", -0.1),
        ("magnitude", math.nan),
    ],
)
def test_bad_field_raises(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        make(**{field: value})


def test_reflection_rotation_is_rejected() -> None:
    with pytest.raises(ValueError, match="rotation"):
        make(rotation=[[1.0, 0.0], [0.0, -1.0]])


def test_axes_not_largest_first_are_rejected() -> None:
    with pytest.raises(ValueError, match="axes"):
        make(axes=[0.1, 0.4])


def test_equality_is_by_value_and_unhashable() -> None:
    assert make() == make()
    assert make() != make(center=[1.0, 2.1])
    assert make() != make(falloff="step")
    assert make() != make(magnitude=0.5)
    with pytest.raises(TypeError):
        hash(make())


def test_angle() -> None:
    assert make().angle == pytest.approx(math.pi / 4)
    e3 = Ellipse(center=np.zeros(3), axes=[1, 1, 1], rotation=np.eye(3), mean=np.zeros(3),
                 latest=np.zeros(3))  # fmt: skip
    with pytest.raises(ValueError, match="2-D"):
        _ = e3.angle


# --- value ----------------------------------------------------------------------------------


def test_value_worked_example_linear_and_step() -> None:
    e = make()
    major, minor = np.array([S2, S2]), np.array([-S2, S2])
    pts = np.array(
        [
            e.center,
            e.center + 0.2 * major,  # half-way out along the major axis
            e.center + 0.05 * minor,  # half-way out along the minor axis
            e.center + 0.4 * major,  # on the rim
            e.center + 0.15 * minor,  # outside along the minor axis (inside the major radius)
            e.center + 1.0 * major,
        ]
    )
    np.testing.assert_allclose(e.value(pts), [1.0, 0.5, 0.5, 0.0, 0.0, 0.0], atol=1e-12)
    step = make(falloff="step")
    np.testing.assert_array_equal(step.value(pts[[0, 1, 2, 4, 5]]), [1.0, 1.0, 1.0, 0.0, 0.0])
    assert step.value(e.center + 0.399999 * major)[0] == 1.0


def test_value_is_scaled_by_magnitude() -> None:
    e = make(magnitude=0.25)
    assert e.value(e.center)[0] == 0.25
    minor_half = e.center + 0.05 * e.rotation[:, 1]
    np.testing.assert_allclose(e.value(minor_half)[0], 0.25 * 0.5, atol=1e-12)
    assert make(magnitude=0.25, falloff="step").value(e.center)[0] == 0.25


def test_value_shapes() -> None:
    e = make()
    single = e.value([1.0, 2.0])
    assert single.shape == (1,)
    assert single.dtype == np.float64
    assert e.value([[1.0, 2.0], [5.0, 5.0], [1.0, 2.05]]).shape == (3,)
    assert e.value(np.empty((0, 2))).shape == (0,)
    assert e.value(np.asfortranarray(np.ones((4, 2)))).shape == (4,)
    assert e.value(np.array([[1, 2]], dtype=np.int32))[0] == 1.0


@pytest.mark.parametrize(
    "points",
    [
        [1.0, 2.0, 3.0],
        [[1.0, 2.0, 3.0]],
        np.zeros((2, 2, 2)),
        1.0,
        [[1.0], [2.0]],
        [],
    ],
)
def test_value_wrong_shape_raises(points: object) -> None:
    with pytest.raises(ValueError, match="shape"):
        make().value(points)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("n", [3, 16_384, max(16_384, _kernels.PARALLEL_MIN_POINTS) + 5])
def test_value_non_finite_points_raise(bad: float, n: int) -> None:
    pts = np.zeros((n, 2))
    pts[n // 2, 1] = bad
    for falloff in ("linear", "step"):
        with pytest.raises(ValueError, match="finite"):
            make(falloff=falloff).value(pts)


def test_value_of_a_huge_finite_point_is_zero() -> None:
    np.testing.assert_array_equal(make().value([[1e200, 0.0]]), [0.0])


def test_value_in_3d() -> None:
    rot = np.eye(3)[:, [1, 2, 0]]  # a cyclic permutation: a proper rotation
    e = Ellipse(center=[0, 0, 1], axes=[0.3, 0.2, 0.1], rotation=rot, mean=[0, 0, 1],
                latest=[0, 0, 1])  # fmt: skip
    pts = [[0.0, 0.15, 1.0], [0.0, 0.0, 1.1], [0.05, 0.0, 1.0], [0.0, 0.0, 1.0], [0.11, 0, 1]]
    np.testing.assert_allclose(e.value(pts), [0.5, 0.5, 0.5, 1.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        e.value([0.0, 0.0])


# --- rasterize ------------------------------------------------------------------------------


def circle(center, radius: float, falloff: str = "linear") -> Ellipse:
    return Ellipse(center=center, axes=[radius, radius], rotation=np.eye(2), mean=center,
                   latest=center, falloff=falloff)  # fmt: skip


def test_rasterize_cell_convention_on_a_non_square_grid() -> None:
    # Cell (i, j) is at origin + ((j + 0.5) r, (i + 0.5) r): the centre (0.55, 0.25) is cell (2, 5).
    e = circle([0.55, 0.25], 0.12)
    grid = e.rasterize((0.0, 0.0), 0.1, (4, 10))
    assert grid.shape == (4, 10)
    assert grid.dtype == np.float64
    assert np.unravel_index(np.argmax(grid), grid.shape) == (2, 5)
    assert grid[2, 5] == pytest.approx(1.0)
    assert grid[2, 6] == pytest.approx(1 - 0.1 / 0.12)
    assert grid[3, 5] == pytest.approx(1 - 0.1 / 0.12)
    assert grid[2, 7] == 0.0
    assert grid[0, 5] == 0.0
    # Same with an offset origin: cell centres move with it.
    shifted = e.rasterize((-1.0, -2.0), 0.1, (30, 20))
    assert np.unravel_index(np.argmax(shifted), shifted.shape) == (22, 15)


def test_rasterize_step_and_outside_and_empty() -> None:
    e = circle([0.5, 0.5], 0.2, falloff="step")
    grid = e.rasterize((0.0, 0.0), 0.1, (10, 10))
    assert set(np.unique(grid)) == {0.0, 1.0}
    np.testing.assert_array_equal(circle([50.0, 50.0], 0.2).rasterize((0, 0), 0.1, (10, 10)), 0.0)
    np.testing.assert_array_equal(circle([-5.0, 0.5], 0.2).rasterize((0, 0), 0.1, (10, 10)), 0.0)
    assert e.rasterize((0, 0), 0.1, (0, 7)).shape == (0, 7)
    assert e.rasterize((0, 0), 0.1, (3, 0)).shape == (3, 0)


def test_rasterize_covering_grid_sums_like_the_integral() -> None:
    # ∫ max(0, 1 - r/a) over the disc of radius a = π a² / 3.
    a, res = 0.3, 0.002
    grid = circle([0.0, 0.0], a).rasterize((-0.5, -0.5), res, (500, 500))
    assert grid.sum() * res**2 == pytest.approx(math.pi * a**2 / 3, rel=1e-3)


@pytest.mark.parametrize(
    ("origin", "resolution", "shape", "match"),
    [
        ((0.0, math.nan), 0.1, (3, 3), "origin"),
        ((0.0, math.inf), 0.1, (3, 3), "origin"),
        ((0.0, 0.0, 0.0), 0.1, (3, 3), "origin"),
        ((0.0, 0.0), 0.0, (3, 3), "resolution"),
        ((0.0, 0.0), -0.1, (3, 3), "resolution"),
        ((0.0, 0.0), math.nan, (3, 3), "resolution"),
        ((0.0, 0.0), math.inf, (3, 3), "resolution"),
        ((0.0, 0.0), 0.1, (-1, 3), "shape"),
        ((0.0, 0.0), 0.1, (3.0, 3), "shape"),
        ((0.0, 0.0), 0.1, (3, 3, 3), "shape"),
        ((0.0, 0.0), 0.1, (True, 3), "shape"),
    ],
)
def test_rasterize_bad_arguments_raise(origin, resolution, shape, match) -> None:
    with pytest.raises(ValueError, match=match):
        make().rasterize(origin, resolution, shape)


def test_rasterize_needs_2d() -> None:
    e3 = Ellipse(center=np.zeros(3), axes=[1, 1, 1], rotation=np.eye(3), mean=np.zeros(3),
                 latest=np.zeros(3))  # fmt: skip
    with pytest.raises(ValueError, match="2-D"):
        e3.rasterize((0.0, 0.0), 0.1, (3, 3))


def test_rasterize_tiny_resolution_does_not_overflow() -> None:
    grid = circle([0.0, 0.0], 0.1).rasterize((0.0, 0.0), 1e-310, (2, 2))
    np.testing.assert_allclose(grid, 1.0)


# --- to_dict / from_dict --------------------------------------------------------------------


def test_dict_round_trip_through_json() -> None:
    for e in (make(), make(falloff="step", magnitude=0.3)):
        data = json.loads(json.dumps(e.to_dict()))
        back = Ellipse.from_dict(data)
        assert back == e
        assert back.to_dict() == e.to_dict()


def test_dict_round_trip_of_a_fitted_3d_ellipse() -> None:
    rng = np.random.default_rng(3)
    e = fit_ellipse(np.arange(10) / 30, rng.normal(size=(10, 3)) * 0.1)
    assert e is not None
    assert Ellipse.from_dict(json.loads(json.dumps(e.to_dict()))) == e


def test_from_dict_defaults() -> None:
    data = make().to_dict()
    del data["falloff"], data["magnitude"]
    back = Ellipse.from_dict(data)
    assert back.falloff == "linear"
    assert back.magnitude == 1.0


@pytest.mark.parametrize("field", ["center", "axes", "rotation", "mean", "latest"])
def test_from_dict_missing_field_is_named(field: str) -> None:
    data = make().to_dict()
    del data[field]
    with pytest.raises(ValueError, match=field):
        Ellipse.from_dict(data)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("center", [[0.0, 0.0]]),
        ("axes", [0.0, 0.1]),
        ("rotation", [[2.0, 0.0], [0.0, 1.0]]),
        ("falloff", "gauss"),
        ("magnitude", 2.0),
        ("latest", [None, 0.0]),
    ],
)
def test_from_dict_bad_field_raises(field: str, value: object) -> None:
    data = make().to_dict()
    data[field] = value
    with pytest.raises(ValueError, match=field):
        Ellipse.from_dict(data)


def test_from_dict_null_magnitude_raises_value_error() -> None:
    data = make().to_dict()
    data["magnitude"] = None
    with pytest.raises(ValueError, match="magnitude"):
        Ellipse.from_dict(data)


# --- fit_ellipse / principal_axes -----------------------------------------------------------


def test_fit_ellipse_below_min_samples_and_bad_shapes() -> None:
    assert fit_ellipse([0.0, 0.1], [[0.0, 0.0], [1.0, 0.0]]) is None
    assert fit_ellipse([], np.empty((0, 2)), SocialForceParams(min_samples=1)) is None
    with pytest.raises(ValueError, match="need times"):
        fit_ellipse([0.0, 0.1], [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    with pytest.raises(ValueError, match="need times"):
        fit_ellipse([0.0, 0.1, 0.2], [0.0, 1.0, 2.0])


@pytest.mark.parametrize("d", [2, 3])
def test_principal_axes_worked_example(d: int) -> None:
    cov = np.zeros((d, d))
    cov[0, 0], cov[1, 1] = 1.0, 4.0  # the larger variance is along y
    lam, rot = principal_axes(cov)
    np.testing.assert_allclose(lam[:2], [4.0, 1.0], atol=1e-12)
    assert abs(rot[1, 0]) == pytest.approx(1.0)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_allclose(rot.T @ rot, np.eye(d), atol=1e-12)


def test_step_includes_the_rim_and_linear_is_zero_there() -> None:
    # r = 1 exactly: a circle of radius 0.5 at the origin, probed 0.5 out along x and y
    rim = [[0.5, 0.0], [0.0, -0.5]]
    np.testing.assert_array_equal(circle([0.0, 0.0], 0.5, falloff="step").value(rim), [1.0, 1.0])
    np.testing.assert_array_equal(circle([0.0, 0.0], 0.5).value(rim), [0.0, 0.0])
    # cell (i, j) is centred at (-0.5 + 0.25 j, -0.5 + 0.25 i), exactly representable
    grid = circle([0.0, 0.0], 0.5, falloff="step").rasterize((-0.625, -0.625), 0.25, (5, 5))
    assert grid[2, 4] == 1.0  # (0.5, 0.0)
    assert grid[2, 0] == 1.0  # (-0.5, 0.0)
    assert grid[0, 2] == 1.0  # (0.0, -0.5)
    assert grid[0, 0] == 0.0
