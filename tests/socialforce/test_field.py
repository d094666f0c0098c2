"""SocialForceField: several agents keyed by id, exclusion, combination, bad ids and samples."""

import doctest
import math

import numpy as np
import pytest

import cobench.socialforce
from cobench.socialforce import SocialForceEstimator, SocialForceField, SocialForceParams

HZ = 30.0


def reach(field: SocialForceField, agent: str, start, direction, n: int = 10, t0: float = 0.0):
    u = np.asarray(direction, dtype=float)
    times = t0 + np.arange(n) / HZ
    positions = np.asarray(start, dtype=float) + np.outer(np.arange(n) * 0.01, u)
    field.extend(agent, times, positions)
    return positions


def two_agents() -> SocialForceField:
    field = SocialForceField()
    reach(field, "human", (0.0, 0.0), (1.0, 0.0))
    reach(field, "robot", (0.5, 0.5), (0.0, 1.0))
    return field


def test_agents_in_order_of_first_appearance_and_remove() -> None:
    field = SocialForceField()
    assert field.agents == ()
    field.add("b", 0.0, (0.0, 0.0))
    field.add("a", 0.0, (1.0, 0.0))
    field.add("b", 0.1, (0.0, 0.1))
    assert field.agents == ("b", "a")
    assert len(field.estimator("b")) == 2
    field.remove("b")
    assert field.agents == ("a",)
    field.remove("never-seen")  # forgetting an unknown agent is harmless
    assert field.agents == ("a",)
    with pytest.raises(KeyError):
        field.estimator("b")


def test_value_is_the_max_of_other_agents() -> None:
    field = two_agents()
    human_c = field.ellipses()["human"].center
    robot_c = field.ellipses()["robot"].center
    pts = np.array([human_c, robot_c, [5.0, 5.0]])
    np.testing.assert_allclose(field.value(pts), [1.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(field.value(pts, exclude=("human",)), [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(field.value(pts, exclude="robot"), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(field.value(pts, exclude={"human", "robot"}), 0.0)
    np.testing.assert_array_equal(field.value(pts, exclude=["nobody"]), field.value(pts))


def test_values_parts_and_combine() -> None:
    field = SocialForceField()
    # two still hands 5 mm apart: their min_axis circles overlap
    field.extend("a", [0.0, 0.1, 0.2], [(0.0, 0.0)] * 3)
    field.extend("b", [0.0, 0.1, 0.2], [(0.005, 0.0)] * 3)
    field.extend("c", [0.0, 0.1], [(0.0, 0.0)] * 2)  # too few samples: no ellipse
    pts = np.array([[0.0025, 0.0], [0.0, 0.0], [1.0, 1.0]])
    parts = field.values(pts)
    assert set(parts) == {"a", "b"}
    np.testing.assert_allclose(parts["a"], [0.75, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(parts["b"], [0.75, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(field.value(pts), [0.75, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(field.value(pts, combine="sum"), [1.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        field.value([[0.0, 0.008]], combine="sum"),
        [0.2 + 1.0 - math.hypot(0.005, 0.008) / 0.01],
        atol=1e-12,
    )
    assert set(field.values(pts, exclude="a")) == {"b"}


def test_ellipses_leave_out_agents_without_one() -> None:
    field = two_agents()
    field.add("late", 0.0, (0.0, 0.0))
    ellipses = field.ellipses()
    assert set(ellipses) == {"human", "robot"}
    assert set(field.ellipses(exclude=("human",))) == {"robot"}
    assert ellipses["robot"] == field.estimator("robot").ellipse()
    assert field.ellipses(now=100.0) == {}
    np.testing.assert_array_equal(field.value([[0.0, 0.0]], now=100.0), [0.0])


def test_empty_field_gives_zeros() -> None:
    field = SocialForceField()
    np.testing.assert_array_equal(field.value(np.zeros((4, 2))), np.zeros(4))
    assert field.values(np.zeros((4, 2))) == {}
    assert field.ellipses() == {}
    assert field.value([0.0, 0.0]).shape == (1,)


def test_field_in_3d() -> None:
    field = SocialForceField(dims=3)
    reach(field, "h", (0.0, 0.0, 0.5), (0.0, 0.0, 1.0))
    e = field.ellipses()["h"]
    assert e.dims == 3
    assert field.value(e.center)[0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="shape"):
        field.value([0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        field.add("h", 10.0, (0.0, 0.0))


def test_params_are_shared_by_every_agent() -> None:
    params = SocialForceParams(min_samples=1, falloff="step")
    field = SocialForceField(params)
    field.add("a", 0.0, (0.0, 0.0))
    assert field.estimator("a").params is params
    assert field.ellipses()["a"].falloff == "step"


@pytest.mark.parametrize("agent", ["", None, 3, ("a",), b"human"])
def test_bad_agent_id_raises_and_registers_nothing(agent) -> None:
    field = SocialForceField()
    with pytest.raises(ValueError, match="agent"):
        field.add(agent, 0.0, (0.0, 0.0))
    with pytest.raises(ValueError, match="agent"):
        field.extend(agent, [0.0], [(0.0, 0.0)])
    assert field.agents == ()


@pytest.mark.parametrize(
    ("t", "position", "match"),
    [
        (0.0, (math.nan, 0.0), "finite"),
        (math.inf, (0.0, 0.0), "finite"),
        (0.0, (0.0, 0.0, 0.0), "shape"),
        ("x", (0.0, 0.0), "time"),
    ],
)
def test_bad_sample_for_a_new_agent_does_not_register_it(t, position, match) -> None:
    field = two_agents()
    with pytest.raises(ValueError, match=match):
        field.add("newcomer", t, position)
    if not isinstance(t, str) and len(position) == 2:
        with pytest.raises(ValueError, match=match):
            field.extend("newcomer", [0.0, t], [(0.0, 0.0), position])
    with pytest.raises(ValueError, match="non-decreasing"):
        field.extend("newcomer", [1.0, 0.0], [(0.0, 0.0), (0.0, 0.0)])
    assert field.agents == ("human", "robot")
    assert "newcomer" not in field.ellipses()


def test_bad_sample_for_a_known_agent_changes_nothing() -> None:
    field = two_agents()
    before = field.ellipses()
    n = len(field.estimator("human"))
    with pytest.raises(ValueError, match="older"):
        field.add("human", 0.0, (0.0, 0.0))  # older than the newest sample
    with pytest.raises(ValueError, match="finite"):
        field.extend("human", [1.0, 1.1], [(0.0, 0.0), (math.nan, 0.0)])
    assert len(field.estimator("human")) == n
    assert field.ellipses() == before


def test_bad_combine_and_points_raise() -> None:
    field = two_agents()
    with pytest.raises(ValueError, match="combine"):
        field.value([0.0, 0.0], combine="mean")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        field.value([[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        field.value([[0.0, math.nan]])
    with pytest.raises(ValueError, match="finite"):
        field.values([[0.0, math.inf]])


@pytest.mark.parametrize("dims", [0, -2, 2.5, True])
def test_bad_dims_raise(dims) -> None:
    with pytest.raises(ValueError, match="dims"):
        SocialForceField(dims=dims)


def test_field_agent_equals_a_lone_estimator() -> None:
    field = SocialForceField()
    positions = reach(field, "h", (0.1, 0.2), (0.6, 0.8))
    lone = SocialForceEstimator()
    lone.extend(np.arange(10) / HZ, positions)
    assert field.ellipses()["h"] == lone.ellipse()


def test_package_docstring_example() -> None:
    result = doctest.testmod(cobench.socialforce, verbose=False)
    assert result.attempted > 0
    assert result.failed == 0
