"""The measures a study compares, per mode: what each is called, its unit, which way is
better, and how its per-episode value is read from an episode's row.

Every mode shares the team measures (completion, time, Hoffman's fluency metrics, safety);
each mode adds its own (``docs/evaluation.md`` defines every one).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cobench.planning import Mode


@dataclass(frozen=True, slots=True)
class Measure:
    """One compared number.

    Attributes:
        name: the episode row's field.
        label: how tables and plots name it.
        unit: its unit (``""`` for a count or a fraction).
        better: ``"lower"``, ``"higher"`` or ``None`` (neither is better, e.g. aborts).
    """

    name: str
    label: str
    unit: str
    better: str | None

    def to_dict(self) -> dict[str, Any]:
        """The report's form."""
        return {"name": self.name, "label": self.label, "unit": self.unit, "better": self.better}


TEAM: tuple[Measure, ...] = (
    Measure("completed", "completed", "", "higher"),
    Measure("completion_time", "completion time", "s", "lower"),
    Measure("human_idle", "human idle", "%", "lower"),
    Measure("robot_idle", "robot idle", "%", "lower"),
    Measure("concurrent", "concurrent activity", "%", "higher"),
    Measure("functional_delay", "functional delay", "s", "lower"),
    Measure("conflicts", "conflicts", "", "lower"),
    Measure("protective_stops", "protective stops", "", "lower"),
    Measure("aborts", "aborts", "", None),
    Measure("min_separation", "min separation", "m", "higher"),
)
"""The measures every mode has."""

OWN: Mapping[Mode, tuple[Measure, ...]] = {
    Mode.STUDENT: (Measure("followed_intent", "followed intent", "", "higher"),),
    Mode.PEER: (Measure("wasted_reaches", "wasted reaches", "", "lower"),),
    Mode.INSTRUCTOR: (
        Measure("take_up_rounds", "rounds to take-up", "", "lower"),
        Measure("take_up_time", "time to take-up", "s", "lower"),
    ),
}
"""What each mode measures of its own."""


def measures_of(mode: Mode) -> tuple[Measure, ...]:
    """Every measure of ``mode``: the team's, then its own."""
    return TEAM + OWN[mode]


def values_of(rows: Sequence[Mapping[str, Any]], measure: str) -> list[float | None]:
    """``measure`` of every row, in order, as numbers (a yes/no as 1/0): ``None`` where an
    episode has no value (the completion time of an episode that did not complete, no arm
    ever moving)."""
    values = (row.get(measure) for row in rows)
    return [None if value is None else float(value) for value in values]
