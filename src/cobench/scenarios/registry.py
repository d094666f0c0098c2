"""The scenario suite's registry: every scenario by name, the robot's mode in it and where its
hooks live.

The registry is cheap to import (no simulator): the CLI's choices, the node kinds' arguments
and :class:`~cobench.scenarios.config.ScenarioConfig`'s check read it. An entry names its hooks
(a :class:`~cobench.scenarios.hooks.ScenarioHooks` subclass) as ``"module:Class"``, loaded only
when an episode is built, so a lab adds a scenario of its own with :func:`register` and a module
of its own without touching this one.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

from cobench.planning import Mode

if TYPE_CHECKING:
    from cobench.scenarios.hooks import ScenarioHooks


@dataclass(frozen=True, slots=True)
class ScenarioSpec:
    """One scenario of the suite.

    Attributes:
        name: what ``cobench run NAME`` takes.
        mode: the robot's mode (the planner's behaviour) in it.
        robot_start: simulated seconds before the robot's executive starts (in fig5 the
            partner is already at the table when the robot joins).
        hooks: ``"module:Class"`` of the scenario's :class:`ScenarioHooks`.
        summary: one line for people.
    """

    name: str
    mode: Mode
    robot_start: float
    hooks: str
    summary: str

    def load_hooks(self) -> ScenarioHooks:
        """A fresh instance of the scenario's hooks (imports their module: the simulator)."""
        module, _, attribute = self.hooks.partition(":")
        hooks: ScenarioHooks = getattr(importlib.import_module(module), attribute)(self)
        return hooks


_REGISTRY: dict[str, ScenarioSpec] = {}

REGISTRY: Mapping[str, ScenarioSpec] = MappingProxyType(_REGISTRY)
"""Every registered scenario by name, in registration order (read-only)."""


class _ModeOfScenario(Mapping[str, Mode]):
    """Scenario name -> the robot's mode in it, read from the registry each time."""

    def __getitem__(self, name: str) -> Mode:
        return _REGISTRY[name].mode

    def __iter__(self) -> Iterator[str]:
        return iter(_REGISTRY)

    def __len__(self) -> int:
        return len(_REGISTRY)


class _ScenarioOfMode(Mapping[Mode, str]):
    """Mode -> the first registered scenario that exercises it, read from the registry."""

    def __getitem__(self, mode: Mode) -> str:
        for spec in _REGISTRY.values():
            if spec.mode is mode:
                return spec.name
        raise KeyError(mode)

    def __iter__(self) -> Iterator[Mode]:
        return iter(dict.fromkeys(spec.mode for spec in _REGISTRY.values()))

    def __len__(self) -> int:
        return len({spec.mode for spec in _REGISTRY.values()})


SCENARIOS: Mapping[str, Mode] = _ModeOfScenario()
"""Scenario name -> the robot's mode in it (paper Figs. 4, 5 and 6), always the registry's."""

MODE_SCENARIOS: Mapping[Mode, str] = _ScenarioOfMode()
"""Mode -> the (first registered) scenario that exercises it, always the registry's."""


def register(spec: ScenarioSpec) -> ScenarioSpec:
    """Add ``spec`` to the suite; ``ValueError`` if its name is taken or malformed."""
    if not spec.name or not spec.name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"a scenario's name must be letters, digits, - or _, got {spec.name!r}")
    if spec.name in _REGISTRY:
        raise ValueError(f"scenario {spec.name!r} is registered already")
    if ":" not in spec.hooks:
        raise ValueError(f"hooks must be 'module:Class', got {spec.hooks!r}")
    _REGISTRY[spec.name] = spec
    return spec


def scenario(name: str) -> ScenarioSpec:
    """The scenario called ``name``; ``ValueError`` listing the suite if there is none."""
    spec = _REGISTRY.get(name)
    if spec is None:
        raise ValueError(f"unknown scenario {name!r}: expected one of {list(_REGISTRY)}")
    return spec


def for_mode(mode: Mode) -> ScenarioSpec:
    """The first scenario that exercises ``mode``; ``ValueError`` if none does."""
    name = MODE_SCENARIOS.get(mode)
    if name is None:
        raise ValueError(f"no scenario exercises the {mode.value} mode")
    return _REGISTRY[name]


register(
    ScenarioSpec(
        "fig4",
        Mode.STUDENT,
        0.0,
        "cobench.scenarios.figures:StudentScenario",
        "the robot as a student led by gestures (paper Fig. 4)",
    )
)
register(
    ScenarioSpec(
        "fig5",
        Mode.PEER,
        1.0,
        "cobench.scenarios.figures:PeerScenario",
        "the robot and the human as peers (paper Fig. 5)",
    )
)
register(
    ScenarioSpec(
        "fig6",
        Mode.INSTRUCTOR,
        0.0,
        "cobench.scenarios.figures:InstructorScenario",
        "the robot teaching in staged demonstrations (paper Fig. 6)",
    )
)
register(
    ScenarioSpec(
        "roles",
        Mode.STUDENT,
        0.0,
        "cobench.scenarios.changing_roles:RolesScenario",
        "one person who changes role mid-task: learns a step, teaches one, works alongside",
    )
)
