"""The role planner: one pure decision per observation (docs/design.md §5)."""

from __future__ import annotations

from collections.abc import Callable

from cobench.planning.decision import Decision
from cobench.planning.modes import Mode
from cobench.planning.observation import Observation
from cobench.planning.params import PlannerParams
from cobench.planning.policies import instructor, peer, student

_POLICIES: dict[Mode, Callable[[Observation, PlannerParams], Decision]] = {
    Mode.STUDENT: student,
    Mode.PEER: peer,
    Mode.INSTRUCTOR: instructor,
}


def decide(mode: Mode | str, params: PlannerParams, observation: Observation) -> Decision:
    """The decision of a ``mode`` planner with ``params`` on ``observation``.

    Pure: the same arguments give the same decision, to the bit; ties are broken by a
    generator seeded from the observation (:func:`cobench.planning.scoring.tie_rng`).
    """
    if not isinstance(observation, Observation):
        raise TypeError(f"expected an Observation, got {type(observation).__name__}")
    return _POLICIES[_mode(mode)](observation, params)


def _mode(mode: Mode | str) -> Mode:
    try:
        return Mode(mode)
    except ValueError:
        raise ValueError(f"mode must be one of {[m.value for m in Mode]}, got {mode!r}") from None


class RolePlanner:
    """A planner in one mode with fixed parameters; a thin wrapper around :func:`decide`.

    It holds no state between decisions: what the agent holds, executes or halted comes in
    with each observation, so replaying a log of observations replays the decisions.

    >>> from cobench.tasks import load_task
    >>> planner = RolePlanner("peer")
    >>> obs = Observation(t=0.0, agent="robot", snapshot=load_task("construction").snapshot(),
    ...                   force=lambda points: [0.0] * len(points))
    >>> planner.decide(obs).action
    <Action.CLAIM: 'claim'>
    """

    def __init__(self, mode: Mode | str, params: PlannerParams | None = None) -> None:
        self._mode = _mode(mode)
        if params is None:
            params = PlannerParams()
        if not isinstance(params, PlannerParams):
            raise TypeError(f"params must be a PlannerParams, got {type(params).__name__}")
        self._params = params

    @property
    def mode(self) -> Mode:
        """The behaviour: student, peer or instructor."""
        return self._mode

    @property
    def params(self) -> PlannerParams:
        """The thresholds and scoring options."""
        return self._params

    def decide(self, observation: Observation) -> Decision:
        """The decision for ``observation`` (pure; see :func:`decide`)."""
        return decide(self._mode, self._params, observation)

    def __repr__(self) -> str:
        return f"RolePlanner(mode={self._mode.value!r}, params={self._params!r})"
