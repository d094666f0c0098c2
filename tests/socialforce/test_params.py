"""SocialForceParams: the paper's defaults, frozen, and validation that names the bad field."""

import dataclasses
import math

import numpy as np
import pytest

from cobench.socialforce import SocialForceParams


def test_defaults_are_the_papers() -> None:
    p = SocialForceParams()
    assert p.window == 0.75
    assert p.axes == "sigma"
    assert p.sigma_scale == 2.0
    assert p.min_axis == 0.01
    assert p.lead == 1.0
    assert p.falloff == "linear"
    assert p.min_samples == 3
    assert p.modulation == "none"
    assert p.reference_speed == 0.5


def test_frozen() -> None:
    p = SocialForceParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.window = 1.0  # type: ignore[misc]


def test_equal_params_compare_equal() -> None:
    assert SocialForceParams(window=0.5) == SocialForceParams(window=0.5)
    assert SocialForceParams(window=0.5) != SocialForceParams()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"axes": "eigenvalue"},
        {"falloff": "step"},
        {"modulation": "speed", "reference_speed": 0.2},
        {"min_axis": 0.0},
        {"min_samples": 1},
        {"lead": 0.0},
        {"lead": 2.0},
        {"window": 2, "sigma_scale": 1},
    ],
)
def test_valid_alternatives(kwargs: dict) -> None:
    p = SocialForceParams(**kwargs)
    for name, value in kwargs.items():
        assert getattr(p, name) == value


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("window", 0.0),
        ("window", -0.75),
        ("window", math.nan),
        ("window", math.inf),
        ("window", "0.75"),
        ("sigma_scale", 0.0),
        ("sigma_scale", -2.0),
        ("sigma_scale", math.nan),
        ("sigma_scale", math.inf),
        ("reference_speed", 0.0),
        ("reference_speed", math.nan),
        ("axes", "sqrt"),
        ("axes", "Sigma"),
        ("falloff", "gaussian"),
        ("falloff", None),
        ("modulation", "acceleration"),
        ("min_samples", 0),
        ("min_samples", -1),
        ("min_samples", 2.5),
        ("min_samples", True),
        ("min_axis", -0.01),
        ("min_axis", math.nan),
        ("min_axis", math.inf),
        ("lead", math.nan),
        ("lead", math.inf),
    ],
)
def test_invalid_value_raises_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        SocialForceParams(**{field: value})


@pytest.mark.parametrize("field", ["window", "sigma_scale", "min_axis", "lead", "reference_speed"])
def test_a_bool_is_not_a_number_of_seconds_or_metres(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SocialForceParams(**{field: True})


def test_numpy_scalars_from_config_arrays_are_accepted() -> None:
    params = SocialForceParams(window=np.float32(0.5), min_samples=np.int64(4))
    assert params.window == 0.5
    assert params.min_samples == 4
