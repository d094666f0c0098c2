"""PlannerParams: defaults, validation naming the field, modes and actions."""

from __future__ import annotations

import ast
import dataclasses
import inspect

import numpy as np
import pytest

import cobench.planning.modes
from cobench.planning import Action, Mode, PlannerParams, RolePlanner


def test_defaults_are_valid_and_documented() -> None:
    params = PlannerParams()
    assert 0 < params.min_force <= 1
    assert params.abort_threshold >= 0
    assert -1 <= params.halt_threshold <= 0
    assert 0 < params.trigger_threshold <= 1
    assert params.aggregation == "max"
    assert params.lookahead == 1
    assert PlannerParams.__doc__ is not None
    for name in (f.name for f in dataclasses.fields(PlannerParams)):
        assert name in PlannerParams.__doc__


def test_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        PlannerParams().min_force = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("min_force", 0.0),
        ("min_force", -0.1),
        ("min_force", 1.5),
        ("min_force", float("nan")),
        ("min_force", True),
        ("min_force", "0.2"),
        ("abort_threshold", -0.01),
        ("abort_threshold", float("inf")),
        ("abort_threshold", 1.01),
        ("halt_threshold", 0.1),
        ("halt_threshold", -1.5),
        ("halt_threshold", None),
        ("trigger_threshold", 0.0),
        ("trigger_threshold", 2.0),
        ("aggregation", "sum"),
        ("aggregation", None),
        ("lookahead", 0),
        ("lookahead", 1.0),
        ("lookahead", True),
        ("lookahead", -3),
    ],
)
def test_bad_values_raise_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"PlannerParams\.{field} .*got"):
        PlannerParams(**{field: value})  # type: ignore[arg-type]


def test_numpy_scalars_are_accepted_and_stored_as_python_numbers() -> None:
    params = PlannerParams(min_force=np.float32(0.25), lookahead=np.int64(3))  # type: ignore[arg-type]
    assert type(params.min_force) is float
    assert type(params.lookahead) is int
    assert params.lookahead == 3


def test_edges_of_the_ranges_are_allowed() -> None:
    PlannerParams(min_force=1.0, abort_threshold=0.0, halt_threshold=-1.0, trigger_threshold=1.0)
    PlannerParams(abort_threshold=1.0, halt_threshold=0.0, aggregation="mean", lookahead=50)


def test_modes_and_actions_are_documented_str_enums() -> None:
    assert [m.value for m in Mode] == ["student", "peer", "instructor"]
    assert {a.name for a in Action} == {
        "WAIT", "CLAIM", "CONTINUE", "ABORT", "HALT", "RESUME", "TEACH", "COMPLETE"
    }  # fmt: skip
    assert all(isinstance(member, str) for member in [*Mode, *Action])


def test_every_enum_member_has_a_docstring() -> None:
    tree = ast.parse(inspect.getsource(cobench.planning.modes))
    for cls in (node for node in tree.body if isinstance(node, ast.ClassDef)):
        body = cls.body
        members = [i for i, stmt in enumerate(body) if isinstance(stmt, ast.Assign)]
        assert members, cls.name
        for i in members:
            after = body[i + 1] if i + 1 < len(body) else None
            what = f"{cls.name}, member {i}"
            assert isinstance(after, ast.Expr), f"{what} has no docstring"
            assert isinstance(after.value, ast.Constant), f"{what} has no docstring"


def test_planner_takes_mode_names_and_refuses_bad_ones() -> None:
    assert RolePlanner("student").mode is Mode.STUDENT
    assert RolePlanner(Mode.PEER).params == PlannerParams()
    with pytest.raises(
        ValueError, match=r"mode must be one of \['student', 'peer', 'instructor'\]"
    ):
        RolePlanner("teacher")
    with pytest.raises(TypeError, match="PlannerParams"):
        RolePlanner("peer", {"min_force": 0.3})  # type: ignore[arg-type]
    assert "peer" in repr(RolePlanner("peer"))
