"""Running an episode's parts as separate processes in lockstep with the simulator.

The simulator node is the clock: it publishes ``/clock`` and steps the executive node over a
lockstep call (:mod:`~cobench.runtime.distributed.lockstep`); the executive drives the
simulator's arms through :class:`RemoteArm` and decides on the social force node's estimate
for the very tick (:class:`ForceFeed`); the simulator journals what it hears
(:class:`JournalBus`), so that, killed, it is started again and goes on; so does the
executive (its ticks and their answers), and the simulator keeps the hand's recent samples
for a social force node that starts again.
``cobench run --distributed`` puts the pieces together
(``cobench.scenarios.distributed``).
"""

from cobench.runtime.distributed.arms import ArmState, RemoteArm
from cobench.runtime.distributed.force import ForceFeed
from cobench.runtime.distributed.journal import (
    JournalBus,
    JournalDivergenceError,
    JournalError,
    has_ended,
)
from cobench.runtime.distributed.lockstep import (
    ExecutiveHost,
    RemoteExecutive,
    TickReply,
    TickRequest,
    arm_state,
    status_service,
    tick_service,
)
from cobench.runtime.distributed.resume import check_same_manager, manager_version
from cobench.runtime.tasktree.patient import PatientTaskTree

__all__ = [
    "ArmState",
    "ExecutiveHost",
    "ForceFeed",
    "JournalBus",
    "JournalDivergenceError",
    "JournalError",
    "PatientTaskTree",
    "RemoteArm",
    "RemoteExecutive",
    "TickReply",
    "TickRequest",
    "arm_state",
    "check_same_manager",
    "has_ended",
    "manager_version",
    "status_service",
    "tick_service",
]
