"""The robot's mode, inferred from the person through an episode (the ``roles`` policy):
:mod:`cobench.planning.roles` fed with what the robot perceives, and the executive switched
when the person's role changes (``docs/roles.md``).

:class:`RoleMonitor` reads only what the robot perceives: the hand samples its sensor
delivered, the task tree (whether the person holds a role, which steps are unfinished and
where they work) and whether its own arms are busy. It never reads the simulated person.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from cobench.planning import Mode, other_agents_force, read_task_view
from cobench.planning.roles import (
    Cue,
    CueParams,
    ModeDecision,
    ModeSource,
    ModeSwitcher,
    RoleParams,
    read_cue,
)
from cobench.runtime.executive import CooperativeExecutive
from cobench.scenarios.robot import CUE_PERIOD, ROBOT, places_of
from cobench.tasks import Status, snapshot_node

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode


class RoleMonitor:
    """Infers the person's role every ``CUE_PERIOD`` and switches the robot's mode; call
    :meth:`sample` with every hand sample the robot receives and the monitor itself after
    every robot tick. ``switches`` are the mode decisions that changed the mode."""

    def __init__(
        self,
        episode: Episode,
        mode: Mode,
        params: RoleParams | None = None,
        cue_params: CueParams | None = None,
    ) -> None:
        robot = episode.robot
        if not isinstance(robot, CooperativeExecutive):
            raise ValueError(
                "the roles policy switches the executive's mode, so it needs the robot's "
                "executive in the episode's process (not a node of its own)"
            )
        self._episode = episode
        self._robot = robot
        self.cue_params = CueParams() if cue_params is None else cue_params
        self.switcher = ModeSwitcher(episode.spec.robot_start, mode, params)
        self.switches: list[ModeDecision] = []
        self.cues: dict[str, int] = dict.fromkeys((c.value for c in Cue), 0)
        self._samples: deque[tuple[float, float, float]] = deque()
        self._at: float | None = None

    @property
    def mode(self) -> Mode:
        return self.switcher.mode

    def sample(self, stamp: float, position: np.ndarray) -> None:
        """A hand sample the robot received (table plane)."""
        self._samples.append((float(stamp), float(position[0]), float(position[1])))
        horizon = float(stamp) - self.cue_params.window - CUE_PERIOD
        while self._samples and self._samples[0][0] < horizon:
            self._samples.popleft()

    def __call__(self, t: float) -> None:
        if self._at is not None and t - self._at < CUE_PERIOD - 1e-9:
            return
        self._at = t
        episode = self._episode
        snapshot = episode.snapshot()
        undone = [node for node in episode.plans if not _done(snapshot, node)]
        free = pointable_steps(snapshot, self.mode)
        samples = np.array(self._samples, dtype=np.float64).reshape(-1, 3)
        reading = read_cue(
            t,
            samples[:, 0],
            samples[:, 1:],
            holds_role=_person_has_role(snapshot, finished=False),
            finished_role=_person_has_role(snapshot, finished=True),
            places=places_of(episode.regions, undone),
            offered=places_of(episode.regions, free),
            offered_force=self._force_on(free, t),
            arms_moving=bool(self._robot.busy_arms),
            params=self.cue_params,
        )
        self.cues[reading.cue.value] += 1
        self._carry_out(self.switcher.observe(t, reading.cue))

    def _force_on(self, nodes: list[str], t: float) -> float:
        """The person's strongest social force on where ``nodes`` work (0: nowhere)."""
        points = places_of(self._episode.regions, nodes)
        if points is None:
            return 0.0
        force = other_agents_force(self._episode.field, ROBOT, now=t)
        return float(np.clip(np.max(np.asarray(force(points), dtype=np.float64)), 0.0, 1.0))

    def tell(self, t: float, mode: Mode | str | None) -> ModeDecision:
        """The tablet's choice (see :meth:`ModeSwitcher.tell`), carried out at once."""
        decision = self.switcher.tell(t, mode)
        self._carry_out(decision)
        return decision

    def _carry_out(self, decision: ModeDecision) -> None:
        if not decision.switched:
            return
        self.switches.append(decision)
        episode = self._episode
        episode.events.extend(
            self._robot.set_mode(decision.mode, decision.t, reason=decision.reason)
        )
        episode.events[-1]["source"] = decision.source.value
        episode.events[-1]["belief"] = decision.belief.to_dict()

    def summary(self) -> dict[str, Any]:
        """The switches and the cues seen, for the episode's result."""
        return {
            "switches": [
                {
                    "t": round(d.t, 4),
                    "mode": d.mode.value,
                    "previous": d.previous.value,
                    "source": d.source.value,
                }
                for d in self.switches
            ],
            "inferred_switches": sum(d.source is ModeSource.INFERRED for d in self.switches),
            "final_mode": self.mode.value,
            "cues": dict(self.cues),
        }


def _status(snapshot: Mapping[str, Any], node: str) -> Status:
    return Status(snapshot_node(snapshot, node)["status"])


def pointable_steps(snapshot: Mapping[str, Any], mode: Mode) -> list[str]:
    """The steps a pointing hand may point at: those that could start now (every step they
    require done) that nobody has taken, and, for a robot in student mode, the ones it took
    (it takes the step pointed at while the hand still points)."""
    view = read_task_view(snapshot)
    return [
        node
        for node, leaf in view.leaves.items()
        if leaf.status is not Status.DONE
        and view.ready(leaf)
        and (
            leaf.status is Status.AVAILABLE
            or (mode is Mode.STUDENT and _owner(snapshot, node) == ROBOT)
        )
    ]


def _owner(snapshot: Mapping[str, Any], node: str) -> str | None:
    owner = snapshot_node(snapshot, node).get("owner")
    return None if owner is None else str(owner)


def _done(snapshot: Mapping[str, Any], node: str) -> bool:
    return _status(snapshot, node) is Status.DONE


def _person_has_role(snapshot: Mapping[str, Any], *, finished: bool) -> bool:
    """Whether the tablet shows another agent than the robot (the person) owning a role they
    have finished (``finished``) or one they have not."""
    return any(
        role.get("owner") not in (None, ROBOT)
        and (role.get("status") == Status.DONE.value) is finished
        for role in snapshot["root"].get("children") or []
    )


__all__ = ["RoleMonitor", "pointable_steps"]
