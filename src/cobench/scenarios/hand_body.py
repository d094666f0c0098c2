"""The simulated person's hand: carries out the hand commands a person returns, on the
workbench (minimum-jerk motions through :class:`cobench.sim.human.SimulatedHuman`, blocks
pushed, picked and placed by the glove).

The person decides; the body moves. Every command is checked first
(:func:`checked_script`, :func:`checked_point`), so a malformed one raises
:class:`~cobench.scenarios.people.actions.HumanError` and moves nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cobench.scenarios.people.actions import HandCommand, HandMotion, HandTo, HumanError
from cobench.scene import layout
from cobench.sim.human import HumanScript, ScriptError, SimulatedHuman
from cobench.sim.workbench import Workbench


class HandBody:
    """Plays one person's hand commands on ``bench`` with the episode's generator."""

    def __init__(self, bench: Workbench, person: str, rng: np.random.Generator) -> None:
        self.bench = bench
        self.person = person
        self.rng = rng
        self._motion: SimulatedHuman | None = None

    @property
    def busy(self) -> bool:
        """Whether a motion is still playing."""
        return self._motion is not None and not self._motion.finished

    def command(self, command: HandCommand) -> None:
        """Start ``command`` (checked; ``HumanError`` if malformed, and nothing moves)."""
        if isinstance(command, HandMotion):
            script = checked_script(self.person, command)
            self._motion = SimulatedHuman(self.bench, script, self.rng)
            self._motion.update()
        elif isinstance(command, HandTo):
            point = checked_point(self.person, command)
            self._motion = None
            self.bench.set_hand(np.array(point))
        else:
            raise HumanError(
                f"human {self.person!r}: a hand command is a HandMotion or a HandTo, "
                f"got {type(command).__name__}"
            )

    def update(self) -> None:
        """Advance the playing motion to the bench's time."""
        if self.busy:
            assert self._motion is not None
            self._motion.update()


def checked_script(human: str, motion: HandMotion) -> HumanScript:
    """The script a :class:`HandMotion` plays, or :class:`HumanError` naming ``human`` and the
    field (a non-finite or out-of-reach target, an unknown action, a bad duration)."""
    noise = _noise(human, motion.aim_noise)
    try:
        return HumanScript.from_dict(
            {
                "name": motion.label,
                "actions": [dict(step) for step in motion.steps],
                "timing_noise": 0.05,
                "target_noise": noise,
            },
            source=f"hand motion {motion.label!r}",
        )
    except (ScriptError, TypeError, ValueError) as error:
        raise HumanError(f"human {human!r}: {error}") from None


def checked_point(human: str, command: HandTo) -> tuple[float, float, float]:
    """The point a :class:`HandTo` puts the hand at, or :class:`HumanError` naming ``human``
    and the field."""
    point = command.position
    ok = (
        isinstance(point, Sequence)
        and len(point) == 3
        and all(isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in point)
    )
    values = [float(v) for v in point] if ok else []
    if not ok or not all(math.isfinite(v) for v in values):
        raise HumanError(
            f"human {human!r}: hand position must be 3 finite numbers (x, y, z) in m, got {point!r}"
        )
    problem = layout.within_hand_bounds(tuple(values))
    if problem is not None:
        raise HumanError(f"human {human!r}: hand position is out of the hand's reach: {problem}")
    return values[0], values[1], values[2]


def _noise(human: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value < 0.1:
        raise HumanError(f"human {human!r}: aim_noise must be in [0, 0.1) m, got {value!r}")
    return float(value)
