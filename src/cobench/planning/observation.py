"""What one agent's planner sees in one control cycle (docs/design.md §1, data flow).

An :class:`Observation` is checked when it is built, so :meth:`RolePlanner.decide` never
meets a malformed one: the snapshot is read into a :class:`TaskView`, keyframe positions
become read-only float arrays, and every inconsistency raises :class:`ObservationError` (a
``ValueError``) saying what is wrong.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import InitVar, dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.planning.errors import ObservationError
from cobench.planning.taskview import TaskView, read_task_view

if TYPE_CHECKING:
    from cobench.socialforce import Combine, SocialForceField

FloatArray = NDArray[np.float64]

ForceFn = Callable[[FloatArray], ArrayLike]
"""The other agents' combined social force: ``points (N, d) -> values (N,)`` in [0, 1]."""


def other_agents_force(
    field: SocialForceField,
    agent: str,
    now: float | None = None,
    combine: Combine = "max",
) -> ForceFn:
    """The force of every agent of ``field`` except ``agent``, as an :data:`ForceFn`.

    The usual way to build :attr:`Observation.force`; ``now`` is the decision time (``None``:
    each agent's window ends at its newest sample, see
    :class:`cobench.socialforce.SocialForceField`).
    """
    exclude = (agent,)

    def force(points: FloatArray) -> FloatArray:
        return field.value(points, now=now, exclude=exclude, combine=combine)

    return force


def _is_real(value: object) -> bool:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    return math.isfinite(value)


def _positions(name: str, raw: ArrayLike) -> FloatArray:
    """A read-only (K, d) float array; empty input means "no positions" (shape (0, 0))."""
    try:
        array = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ObservationError(
            f"keyframes[{name!r}]: expected a (K, d) array of positions, got {raw!r} ({err})"
        ) from None
    if array.size == 0:
        array = np.empty((0, 0))
    elif array.ndim != 2:
        raise ObservationError(
            f"keyframes[{name!r}]: expected a (K, d) array of positions, got shape {array.shape}"
        )
    elif not np.isfinite(array).all():
        raise ObservationError(f"keyframes[{name!r}]: positions must be finite, got {array}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, slots=True, eq=False)
class Observation:
    """The inputs of one decision; checked on construction.

    Attributes:
        t: decision time (s), passed in explicitly; recorded in the decision and part of
            the tie-breaking seed.
        agent: this agent's id.
        snapshot: the task tree snapshot (:meth:`cobench.tasks.TaskTree.snapshot`); read
            once, here, so later changes to the dict do not reach the planner.
        force: the other agents' combined social force (see :func:`other_agents_force`).
        keyframes: skill name or skill node id -> end-effector positions of its keyframes,
            (K, d), in path order (the last one is the goal). Every key must be a skill or a
            skill node of the task; a node's own entry takes precedence over its skill's (two
            nodes may run one skill on different arms, as the construction task's rests do).
            A node with neither, or with no positions, is scored 0. All positions share one
            ``d``.
        role: the role (root child) this agent holds, or ``None``. It must be a role of the
            task, not done, and not owned by another agent.
        executing: whether this agent is executing a skill of ``role``.
        halted: whether this agent halted ``role`` (peer mode; other modes ignore it).
        preferred_order: instructor: skill node ids in the order to teach them; ``None``
            means tree order of every skill node. Ids must be skill nodes, each once.
        seed: an int >= 0; ties are broken by a generator seeded from it and this
            observation (:func:`cobench.planning.scoring.tie_rng`).
        told: skill node id -> the other agents' force on it, in [0, 1], given instead of
            read from ``force`` (an oracle that is told the person's intent, a baseline that
            makes its own cue): every position of a listed node scores that value, every
            position of an unlisted one 0. ``None`` (default): read ``force``.
        view: ``snapshot`` as :func:`~cobench.planning.taskview.read_task_view` read it, for
            a caller that has read it already (the executive, once per decision), so it is
            not read twice; it must be the view of this very snapshot (its task and version
            are checked). ``None`` (default): the snapshot is read here. Not kept: the
            observation's ``tree`` is the view either way.
    """

    t: float
    agent: str
    snapshot: Mapping[str, Any]
    force: ForceFn
    keyframes: Mapping[str, ArrayLike] = field(default_factory=dict)
    role: str | None = None
    executing: bool = False
    halted: bool = False
    preferred_order: Sequence[str] | None = None
    seed: int = 0
    told: Mapping[str, float] | None = None
    view: InitVar[TaskView | None] = None
    tree: TaskView = field(init=False, repr=False)
    """The snapshot, checked and indexed."""
    positions: Mapping[str, FloatArray] = field(init=False, repr=False)
    """``keyframes`` as read-only float arrays."""
    lessons: tuple[str, ...] = field(init=False, repr=False)
    """``preferred_order`` resolved: skill node ids in teaching order."""

    def __post_init__(self, view: TaskView | None) -> None:
        if not _is_real(self.t):
            raise ObservationError(f"t must be a finite number of seconds, got {self.t!r}")
        object.__setattr__(self, "t", float(self.t))
        if not isinstance(self.agent, str) or not self.agent.strip():
            raise ObservationError(f"agent must be a non-empty string, got {self.agent!r}")
        if not callable(self.force):
            raise ObservationError(
                f"force must be a callable points (N, d) -> (N,), got {type(self.force).__name__}"
            )
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ObservationError(f"seed must be an int >= 0, got {seed!r}")
        object.__setattr__(self, "seed", int(seed))
        tree = read_task_view(self.snapshot) if view is None else self._given_view(view)
        object.__setattr__(self, "tree", tree)
        object.__setattr__(self, "positions", self._read_keyframes(tree))
        self._check_role(tree)
        object.__setattr__(self, "lessons", self._read_order(tree))
        if self.told is not None:
            object.__setattr__(self, "told", self._read_told(tree))

    def _given_view(self, view: object) -> TaskView:
        """``view``, checked to be a task view of ``snapshot`` (same task, same version)."""
        if not isinstance(view, TaskView):
            raise ObservationError(
                f"view must be a TaskView (read_task_view(snapshot)), got {type(view).__name__}"
            )
        snapshot = self.snapshot
        if not isinstance(snapshot, Mapping) or "version" not in snapshot or "task" not in snapshot:
            return read_task_view(snapshot)  # raises saying what is wrong with the snapshot
        if view.task != snapshot["task"] or view.version != snapshot["version"]:
            raise ObservationError(
                f"view is of task {view.task!r} at version {view.version}, but the snapshot is "
                f"of task {snapshot['task']!r} at version {snapshot['version']!r}: pass the "
                "view of this very snapshot"
            )
        return view

    def _read_told(self, tree: TaskView) -> Mapping[str, float]:
        told = self.told
        if not isinstance(told, Mapping):
            raise ObservationError(
                f"told must be a mapping skill node id -> force, got {type(told).__name__}"
            )
        unknown = sorted(str(node) for node in told if node not in tree.leaves)
        if unknown:
            raise ObservationError(
                f"told names unknown skill node(s) {unknown}: the skill nodes are "
                f"{list(tree.leaves)}"
            )
        bad = {
            node: value for node, value in told.items() if not (_is_real(value) and 0 <= value <= 1)
        }
        if bad:
            raise ObservationError(f"told forces must be numbers in [0, 1], got {bad}")
        return MappingProxyType({node: float(value) for node, value in told.items()})

    def _read_keyframes(self, tree: TaskView) -> Mapping[str, FloatArray]:
        if not isinstance(self.keyframes, Mapping):
            raise ObservationError(
                "keyframes must be a mapping skill name -> (K, d) positions, "
                f"got {type(self.keyframes).__name__}"
            )
        known = tree.skill_names
        unknown = sorted(
            str(name) for name in self.keyframes if name not in known and name not in tree.leaves
        )
        if unknown:
            raise ObservationError(
                f"keyframes name unknown skill(s) {unknown}: task {tree.task!r} runs the skills "
                f"{sorted(known)} at the nodes {sorted(tree.leaves)}"
            )
        positions = {name: _positions(name, raw) for name, raw in self.keyframes.items()}
        dims = {array.shape[1] for array in positions.values() if array.shape[0]}
        if len(dims) > 1:
            raise ObservationError(
                f"keyframes mix dimensions {sorted(dims)}: every position needs the same d"
            )
        return MappingProxyType(positions)

    def _check_role(self, tree: TaskView) -> None:
        for flag in ("executing", "halted"):
            if not isinstance(getattr(self, flag), bool):
                raise ObservationError(f"{flag} must be a bool, got {getattr(self, flag)!r}")
        mine = [r.id for r in tree.roles if not r.done and self.agent in r.owners]
        if len(mine) > 1:
            raise ObservationError(
                f"agent {self.agent!r} holds several roles in the snapshot ({mine}); an agent "
                "holds one role at a time"
            )
        if mine and self.role != mine[0]:
            raise ObservationError(
                f"agent {self.agent!r} holds {mine[0]!r} in the snapshot; pass role={mine[0]!r}"
            )
        if self.role is None:
            if self.executing or self.halted:
                raise ObservationError(
                    "executing/halted need a held role: got role=None with "
                    f"executing={self.executing}, halted={self.halted}"
                )
            return
        roles = [r.id for r in tree.roles]
        if self.role not in roles:
            raise ObservationError(
                f"role {self.role!r} is not a role of the task: roles are {roles}"
            )
        view = tree.role(self.role)
        if view.done:
            raise ObservationError(
                f"role {self.role!r} is done: pass role=None once the held role is finished"
            )
        others = sorted(view.owners - {self.agent})
        if others:
            raise ObservationError(
                f"role {self.role!r} is held by {others}, not by agent {self.agent!r}"
            )

    def _read_order(self, tree: TaskView) -> tuple[str, ...]:
        if self.preferred_order is None:
            return tuple(tree.leaves)
        order = self.preferred_order
        if isinstance(order, str) or not isinstance(order, Iterable):
            raise ObservationError(
                f"preferred_order must be a sequence of skill node ids, got {order!r}"
            )
        ids = tuple(order)
        unknown = [node for node in ids if node not in tree.leaves]
        if unknown:
            raise ObservationError(
                f"preferred_order names unknown skill node(s) {unknown}: the skill nodes are "
                f"{list(tree.leaves)}"
            )
        seen: set[str] = set()
        repeated: set[str] = set()
        for node in ids:
            (repeated if node in seen else seen).add(node)
        if repeated:
            raise ObservationError(f"preferred_order lists {sorted(repeated)} more than once")
        return ids
