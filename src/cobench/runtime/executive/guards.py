"""The guards below the planner, which override it arm by arm.

- A speed-and-separation monitor per arm stops the arm when the hand is closer than the
  protective distance for the current speeds (:mod:`cobench.planning.separation`); an arm
  going back to rest also waits while the hand is within the retreat clearance.
- A stale hand stream (no sample for ``stale_after``) pauses a peer robot, whose decisions
  are only as good as the hand's force.
- The emergency stop (``Senses.emergency_stop``) holds every arm, and the robot decides
  nothing, until a person releases it; the arms then go on as after a protective stop.

Each guard puts a hold on an arm while it objects and lifts it when it no longer does; the
executive pauses an arm's execution while any hold is on it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from cobench.planning.separation import SeparationMonitor
from cobench.runtime.executive.jobs import Job, Work
from cobench.runtime.executive.params import ExecutiveParams
from cobench.runtime.executive.ports import Report
from cobench.runtime.executive.senses import Senses


class Guards:
    """The holds on each of ``arms``, kept by the separation, stale-stream and emergency stop
    guards, which ``report`` what they see (a protective stop and resume, a stale and a fresh
    stream, an emergency stop and its release)."""

    def __init__(self, arms: Iterable[str], params: ExecutiveParams, report: Report) -> None:
        self.params = params
        self._report = report
        self._monitors = {arm: SeparationMonitor(params.separation) for arm in arms}
        self._holds: dict[str, set[str]] = {arm: set() for arm in self._monitors}
        self._stopped: set[str] = set()
        self.stale = False
        """Whether the hand stream is stale (the robot makes no decisions meanwhile)."""
        self.emergency = False
        """Whether the emergency stop holds (the robot makes no decisions meanwhile)."""

    def holding(self, arm: str) -> bool:
        """Whether a guard holds ``arm`` still."""
        return bool(self._holds[arm])

    def watch_separation(self, senses: Senses, jobs: Mapping[str, Job]) -> None:
        """The speed-and-separation monitor of every arm, and the retreat clearance: an arm
        going back to rest after yielding waits, still, until the hand is at least
        ``retreat_clearance`` away (it has no task there, so it need not move near anyone).
        An arm without a reading this tick keeps its last verdict; an arm never read is not
        monitored (a setup without a separation sensor)."""
        for arm, monitor in self._monitors.items():
            reading = senses.arms.get(arm)
            if reading is None:
                continue
            holds = self._holds[arm]
            job = jobs.get(arm)
            # an idle or slow arm is judged at the speed it may set off at, so it never
            # starts moving with a hand just beyond the bare margin
            speed = max(reading.speed, self.params.resume_speed)
            verdict = monitor.update(senses.t, reading.separation, senses.hand_speed, speed)
            if verdict.stop:
                holds.add("separation")
                if arm not in self._stopped and job is not None and job.executor.active:
                    self._stopped.add(arm)
                    self._report(
                        "protective_stop",
                        job.node,
                        arm=arm,
                        separation=round(verdict.separation, 4),
                        required=round(verdict.required, 4),
                    )
            else:
                holds.discard("separation")
                if arm in self._stopped:
                    self._stopped.discard(arm)
                    self._report("protective_resume", None if job is None else job.node, arm=arm)
            retreating = job is not None and job.work is Work.RETREAT
            if retreating and reading.separation < self.params.retreat_clearance:
                holds.add("clearance")
            else:
                holds.discard("clearance")

    def watch_stream(self, senses: Senses, executing: str | None) -> None:
        """The stale-stream guard: every arm held while the newest hand sample is older than
        ``stale_after`` (or there is none), reported with the skill node ``executing``."""
        stale = not senses.hand_age <= self.params.stale_after  # NaN: stale
        if stale and not self.stale:
            age = senses.hand_age if math.isfinite(senses.hand_age) else None
            self._report("stale", executing, hand_age=None if age is None else round(age, 3))
        elif self.stale and not stale:
            self._report("fresh", executing)
        self.stale = stale
        for holds in self._holds.values():
            (holds.add if stale else holds.discard)("stale")

    def stop_watching_stream(self, executing: str | None) -> None:
        """The stale-stream guard let go (the robot leaves the mode that watches the stream):
        a stale stream no longer holds the arms, reported as fresh if it held them."""
        if self.stale:
            self._report("fresh", executing)
        self.stale = False
        for holds in self._holds.values():
            holds.discard("stale")

    def watch_emergency(self, senses: Senses, executing: str | None) -> None:
        """The emergency stop: every arm held (hold ``emergency_stop``) while
        ``senses.emergency_stop``, reported when it engages and when it is released, with
        the skill node ``executing``."""
        engaged = bool(senses.emergency_stop)
        if engaged and not self.emergency:
            self._report("emergency_stop", executing)
        elif self.emergency and not engaged:
            self._report("emergency_release", executing)
        self.emergency = engaged
        for holds in self._holds.values():
            (holds.add if engaged else holds.discard)("emergency_stop")
