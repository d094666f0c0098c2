"""Skill training over the bus: the web page's kinesthetic teaching on a simulated arm.

``TrainingService(bus, library)`` keeps its own simulated ``Workbench`` (``bench``), separate
from the live episode, so teaching and trying skills never disturb the robot at work. It
serves JSON requests on the bus (every reply is ``{"ok": bool, "error": str, ...}``; a bad
request gets ``ok: false`` with a message saying what was wrong and what is expected, and
changes nothing; see ``messages``):

=====================  ==========================================================================
service                request → reply (besides ``ok`` and ``error``)
=====================  ==========================================================================
``/training/features`` ``{}`` → ``arms`` (per arm: ``joint``, ``finger`` feature names,
                       ``relative`` ``{block: [tcp_from_<block>_x, _y, _z]}``, ``default``),
                       ``objects``, ``limits`` (per joint ``name``, ``lower``, ``upper``),
                       ``finger_max``
``/training/start``    ``{"name", "arm", "features"?, "reference"?}`` → ``name``, ``arm``,
                       ``features``, ``reference``, ``merging``, ``state``
``/training/jog``      ``{"joint": k, "delta": rad}`` | ``{"joint": k, "value": rad}`` |
                       ``{"joints": [q1..q5]}`` | ``{"cartesian": [dx, dy, dz], "across"?}`` |
                       ``{"gripper": m}`` → ``joints``, ``gripper``, ``tcp``, ``state``
``/training/keyframe`` ``{"reference"?: block or null}`` → ``keyframes`` (count), ``keyframe``
``/training/undo``     ``{}`` → ``keyframes`` (count left)
``/training/save``     ``{"name"?}`` → ``name``, ``file``, ``merged``, ``path``, ``skill``
``/training/cancel``   ``{}`` → ``cancelled`` (the name)
``/training/reset``    ``{}`` → ``state`` (the training bench back to its start layout)
``/training/get``      ``{}`` → ``state`` (the last ``/training/state``)
``/skills/list``       ``{}`` → ``skills``: ``[{"name", "source", "arm", "features", "states",
                       "goals", "path"}]`` (the library's, then shipped ones it lacks)
``/skills/show``       ``{"name"}`` → ``skill`` (the library's JSON), ``source``, ``file``,
                       ``path``, ``arm``
``/skills/play``       ``{"name", "arm"?}`` → ``name``, ``arm``, ``execution`` (``done``,
                       ``failed``, ``aborted``), ``reason``, ``events``, ``keyframes`` (played),
                       ``visited``, ``state``
``/skills/stage``      ``{"name", "repetitions", "arm"?}`` → as ``/skills/play``, playing
                       ``staged_demonstration(skill, repetitions)``, plus ``repetitions``
``/skills/stop``       ``{}`` → ``stopping`` (whether a play was running and is aborted)
=====================  ==========================================================================

It publishes ``/training/state`` (lossy) after each change and while a skill plays:
``{"arm", "joints", "gripper", "tcp", "recording": name or null, "keyframes": n, "features",
"reference", "merging", "playing": name or null, "blocks", "time"}``.

Requests that need no bench (features, list, show, get, stop) are answered at once on the
bus's thread; the others go to the bench's worker thread (``worker``), so a play never blocks
the bus and bench requests that arrive while a play is queued or running are refused as busy.
"""

from __future__ import annotations

from typing import Any

from cobench.runtime.bus import Bus, ServiceHandler, Subscription
from cobench.runtime.training.bench import TrainingBench
from cobench.runtime.training.catalog import SkillCatalog
from cobench.runtime.training.feature_choice import feature_menu
from cobench.runtime.training.messages import Work, check_fields, inline_handler
from cobench.runtime.training.names import (
    CANCEL,
    FEATURES,
    GET,
    JOG,
    KEYFRAME,
    LIST,
    PLAY,
    RESET,
    SAVE,
    SHOW,
    STAGE,
    START,
    STOP,
    UNDO,
)
from cobench.runtime.training.playback import Pacing, SkillPlayer
from cobench.runtime.training.teaching import Teaching
from cobench.runtime.training.worker import BenchWorker
from cobench.sim.workbench import Workbench
from cobench.skills.library import SkillLibrary, shipped_library

__all__ = ["TrainingService"]


class TrainingService:
    """Kinesthetic teaching, skill listing and skill playing on a bench of its own.

    Args:
        bus: where to serve and publish.
        library: where taught skills are saved (and the first place skills are looked up).
        seed: the training bench's seed (``/training/reset`` returns to it).
        include_shipped: list, show and play the skills shipped with the package too (those
            the library does not shadow).
        speed: simulated seconds per wall second while a skill plays (``None``: as fast as
            the simulator goes); jogging is never paced.
        timeout: simulated seconds a play may last before it is aborted.
    """

    def __init__(
        self,
        bus: Bus,
        library: SkillLibrary,
        *,
        seed: int = 0,
        include_shipped: bool = True,
        speed: float | None = None,
        timeout: float = 60.0,
    ) -> None:
        pacing = Pacing(speed, timeout)
        self.bus = bus
        self.library = library
        catalog = SkillCatalog(library, shipped_library() if include_shipped else None)
        self._bench = TrainingBench(bus, seed)
        self._worker = BenchWorker(playing=lambda: self._bench.playing)
        teaching = Teaching(self._bench, library)
        player = SkillPlayer(self._bench, catalog, pacing, self._worker.abort)
        inline: dict[str, Work] = {
            FEATURES: self._features,
            GET: self._get,
            LIST: catalog.list_skills,
            SHOW: catalog.show_skill,
            STOP: self._stop,
        }
        queued: dict[str, Work] = {
            START: teaching.start,
            JOG: teaching.jog,
            KEYFRAME: teaching.keyframe,
            UNDO: teaching.undo,
            SAVE: teaching.save,
            CANCEL: teaching.cancel,
            RESET: teaching.reset,
        }
        handlers: dict[str, ServiceHandler] = {
            **{service: inline_handler(service, work) for service, work in inline.items()},
            **{service: self._worker.handler(service, work) for service, work in queued.items()},
            PLAY: self._worker.handler(PLAY, player.play, play=True),
            STAGE: self._worker.handler(STAGE, player.stage, play=True),
        }
        self._services: list[Subscription] = []
        try:
            for service, handler in handlers.items():
                self._services.append(bus.serve(service, handler))
        except Exception:
            self.close()
            raise
        self._bench.publish(self._bench.state)

    @property
    def bench(self) -> Workbench:
        """The training bench's simulation (changed on the worker thread only)."""
        return self._bench.workbench

    @property
    def state(self) -> dict[str, Any]:
        """The last published ``/training/state``."""
        return self._bench.state

    def close(self) -> None:
        """Stop serving, abort a play under way, answer what is queued, and stop the worker."""
        for service in self._services:
            service.close()
        self._services = []
        if self._worker.close():
            self._bench.close()

    def __enter__(self) -> TrainingService:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _features(self, request: dict[str, Any]) -> dict[str, Any]:
        check_fields(FEATURES, request, ())
        return feature_menu()

    def _get(self, request: dict[str, Any]) -> dict[str, Any]:
        check_fields(GET, request, ())
        return {"state": self.state}

    def _stop(self, request: dict[str, Any]) -> dict[str, Any]:
        check_fields(STOP, request, ())
        return {"stopping": self._worker.stop_play()}
