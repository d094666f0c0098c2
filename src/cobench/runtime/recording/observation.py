"""``/planner/observation``: one decision with everything needed to make it again, exactly.

The planner is pure (``cobench.planning.decide``): the same observation gives the same
decision, to the bit. An :class:`~cobench.planning.Observation` holds a force *function*,
which cannot be recorded, so the message carries what the force is made from instead: the
other agents' hand samples inside the social force window, as ``[t, x, y]`` the way the
estimator received them, and the :class:`~cobench.socialforce.SocialForceParams`;
:func:`rebuild_observation` fits the same ellipses to them again. Everything else is the
observation's own fields, the planner's mode and parameters, and the decision made
(``Decision.to_dict()``).

JSON keeps every float exactly (shortest round-trip form), so the rebuilt observation is
the recorded one.

Message (JSON)::

    {"t", "agent", "mode", "params": PlannerParams, "snapshot", "keyframes": {node: [[x, y]]},
     "role", "executing", "halted", "preferred_order", "seed",
     "force": {"kind": "social", "params": SocialForceParams, "dims", "combine", "now",
               "samples": {agent: [[t, x, y], ...]}} | {"kind": "zero"},
     "decision": Decision.to_dict()}
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cobench.planning import Decision, ForceFn, Mode, Observation, PlannerParams
from cobench.runtime.bus import Bus
from cobench.runtime.codec import encode
from cobench.runtime.recording.shapes import decision_message
from cobench.runtime.recording.topics import (
    DECISION_MSG_TOPIC,
    DECISION_TOPIC,
    OBSERVATION_TOPIC,
)
from cobench.socialforce import ProximityForce, SocialForceField, SocialForceParams
from cobench.socialforce.estimator import TIME_TOLERANCE

FORCE_KINDS = ("social", "zero", "proximity")


class ObservationRecordError(ValueError):
    """A ``/planner/observation`` message that cannot be made into an observation."""


class HandWindows:
    """The recent hand samples of each agent, as a social force field receives them, so a
    decision's force can be recorded as the samples it was fitted to.

    Feed it every sample the field gets (:meth:`add`); :meth:`force_record` gives the
    ``force`` part of an observation message at a decision time.
    """

    def __init__(self, params: SocialForceParams, dims: int = 2, combine: str = "max") -> None:
        self.params = params
        self.dims = dims
        self.combine = combine
        self._samples: dict[str, deque[list[float]]] = {}

    def add(self, agent: str, t: float, position: ArrayLike) -> None:
        """One sample of ``agent`` at ``t`` (s), the position the field got."""
        point = np.asarray(position, dtype=np.float64).reshape(-1)
        samples = self._samples.setdefault(agent, deque())
        samples.append([float(t), *(float(v) for v in point)])
        horizon = float(t) - 2.0 * self.params.window - TIME_TOLERANCE
        while samples and samples[0][0] < horizon:
            samples.popleft()

    def newest(self, agent: str) -> float | None:
        """The stamp of ``agent``'s newest sample, or None before its first."""
        samples = self._samples.get(agent)
        return samples[-1][0] if samples else None

    def window(self, agent: str, now: float) -> list[list[float]]:
        """``agent``'s samples the estimator fits at ``now``: ``now - window <= t <= now``,
        with the estimator's tolerance on both bounds."""
        low = now - self.params.window - TIME_TOLERANCE
        high = now + TIME_TOLERANCE
        return [list(s) for s in self._samples.get(agent, ()) if low <= s[0] <= high]

    def force_record(self, now: float, exclude: Sequence[str] = ()) -> dict[str, Any]:
        """The ``force`` of an observation message: every agent but ``exclude`` at ``now``."""
        samples = {
            agent: self.window(agent, now) for agent in self._samples if agent not in exclude
        }
        return social_force_record(self.params, samples, now, self.dims, self.combine)


def social_force_record(
    params: SocialForceParams,
    samples: Mapping[str, Sequence[Sequence[float]]],
    now: float,
    dims: int = 2,
    combine: str = "max",
) -> dict[str, Any]:
    """The ``force`` of an observation message: the samples (``[t, x, y]`` per agent, in
    time order) a :class:`SocialForceField` with ``params`` evaluates at ``now``."""
    return {
        "kind": "social",
        "params": dataclasses.asdict(params),
        "dims": dims,
        "combine": combine,
        "now": now,
        "samples": {agent: [list(s) for s in rows] for agent, rows in samples.items()},
    }


ZERO_FORCE_RECORD: Mapping[str, Any] = {"kind": "zero"}
"""The ``force`` of an observation message for a planner that sees no force (the random
baseline)."""


def observation_message(
    observation: Observation, decision: Decision, force: Mapping[str, Any]
) -> dict[str, Any]:
    """The ``/planner/observation`` message of one decision (see the module doc)."""
    return {
        "t": observation.t,
        "agent": observation.agent,
        "mode": decision.mode.value,
        "params": dataclasses.asdict(decision.params),
        "snapshot": observation.snapshot,
        "keyframes": {
            name: np.asarray(points, dtype=np.float64).tolist()
            for name, points in observation.positions.items()
        },
        "role": observation.role,
        "executing": observation.executing,
        "halted": observation.halted,
        "preferred_order": None
        if observation.preferred_order is None
        else list(observation.preferred_order),
        "seed": observation.seed,
        "told": None if observation.told is None else dict(observation.told),
        "force": dict(force),
        "decision": decision.to_dict(),
    }


def publish_decision(
    bus: Bus, observation: Observation, decision: Decision, force: Mapping[str, Any] | None
) -> None:
    """Publish one decision: with ``force`` (its ``force`` record), first its observation on
    ``/planner/observation`` (reliably: a replay needs every one), then the decision on
    ``/planner/decision`` (lossy: it is for the screens) and, shaped as a
    ``cobench_msgs/msg/Decision``, on ``/planner/decision/typed`` (lossy too)."""
    if force is not None:
        message = observation_message(observation, decision, force)
        bus.publish(OBSERVATION_TOPIC, encode(message))
    bus.publish(DECISION_TOPIC, encode(decision.to_dict()), lossy=True)
    bus.publish(DECISION_MSG_TOPIC, encode(decision_message(decision)), lossy=True)


def _zero(points: np.ndarray) -> np.ndarray:
    return np.zeros(len(points))


def rebuild_force(record: Mapping[str, Any]) -> ForceFn:
    """The force function a ``force`` record stands for."""
    kind = record.get("kind")
    if kind == "zero":
        return _zero
    if kind == "proximity":
        try:
            return ProximityForce(record["hand"], record["radius"])
        except (KeyError, TypeError, ValueError) as error:
            raise ObservationRecordError(f"bad proximity force record: {error!r}") from None
    if kind != "social":
        raise ObservationRecordError(f"force kind must be one of {FORCE_KINDS}, got {kind!r}")
    try:
        params = SocialForceParams(**record["params"])
        field = SocialForceField(params, dims=int(record.get("dims", 2)))
        now = float(record["now"])
        combine = record.get("combine", "max")
        for agent, rows in record["samples"].items():
            array = np.asarray(rows, dtype=np.float64).reshape(-1, field.dims + 1)
            field.extend(agent, array[:, 0], array[:, 1:])
    except (KeyError, TypeError, ValueError) as error:
        raise ObservationRecordError(f"bad force record: {error!r}") from None
    if not math.isfinite(now):
        raise ObservationRecordError(f"force record: now must be finite, got {now!r}")

    def force(points: np.ndarray) -> np.ndarray:
        return field.value(points, now=now, combine=combine)

    return force


def rebuild_observation(message: Mapping[str, Any]) -> tuple[Mode, PlannerParams, Observation]:
    """The planner's mode, parameters and observation of a ``/planner/observation`` message;
    ``ObservationRecordError`` (a ``ValueError``) saying what is missing or wrong."""
    try:
        mode = Mode(message["mode"])
        params = PlannerParams(**message["params"])
        order = message.get("preferred_order")
        observation = Observation(
            t=message["t"],
            agent=message["agent"],
            snapshot=message["snapshot"],
            force=rebuild_force(message["force"]),
            keyframes=message.get("keyframes", {}),
            role=message.get("role"),
            executing=message.get("executing", False),
            halted=message.get("halted", False),
            preferred_order=None if order is None else tuple(order),
            seed=message.get("seed", 0),
            told=message.get("told"),
        )
    except ObservationRecordError:
        raise
    except KeyError as error:
        raise ObservationRecordError(f"the message has no {error.args[0]!r}") from None
    except (TypeError, ValueError) as error:
        raise ObservationRecordError(str(error)) from None
    return mode, params, observation
