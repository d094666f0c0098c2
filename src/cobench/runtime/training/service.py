"""Skill training over the bus: the web page's kinesthetic teaching on a simulated arm.

``TrainingService(bus, library)`` keeps its own simulated ``Workbench``, separate from the live
episode, so teaching and trying skills never disturb the robot at work. It serves JSON
requests on the bus (every reply is ``{"ok": bool, "error": str, ...}``; a bad request gets
``ok: false`` with a message saying what was wrong and what is expected, and changes nothing):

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

Threading: the bus may call handlers on a shared thread (Zenoh's callback thread; the
in-process bus calls them on the caller's), so work on the bench goes to one worker thread
through a queue and the worker replies. A play therefore never blocks the bus: requests that
need no bench (features, list, show, get, stop) are answered at once, and bench requests that
arrive while a play is queued or running are refused as busy rather than left waiting.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cobench.robot.youbot import YOUBOT_ARM
from cobench.runtime.bus import Bus, Reply, ServiceHandler, Subscription
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.training.session import CommandError, TrainingSession
from cobench.scene import layout
from cobench.sim import reach
from cobench.sim.skill_world import BenchWorld, world_solver
from cobench.sim.workbench import Workbench
from cobench.skills.executor import SkillExecutor, staged_demonstration
from cobench.skills.features import arm_features, feature_arm, relative_features, retarget
from cobench.skills.library import (
    SkillLibrary,
    SkillNotFoundError,
    check_skill_name,
    shipped_library,
    skill_to_dict,
)
from cobench.skills.model import Skill, SkillError
from cobench.skills.trainer import TrainerError

log = logging.getLogger(__name__)

__all__ = [
    "SERVICES",
    "STATE_TOPIC",
    "RequestError",
    "TrainingService",
]

STATE_TOPIC = "/training/state"

FEATURES = "/training/features"
START = "/training/start"
JOG = "/training/jog"
KEYFRAME = "/training/keyframe"
UNDO = "/training/undo"
SAVE = "/training/save"
CANCEL = "/training/cancel"
RESET = "/training/reset"
GET = "/training/get"
LIST = "/skills/list"
SHOW = "/skills/show"
PLAY = "/skills/play"
STAGE = "/skills/stage"
STOP = "/skills/stop"

SERVICES = (
    FEATURES,
    START,
    JOG,
    KEYFRAME,
    UNDO,
    SAVE,
    CANCEL,
    RESET,
    GET,
    LIST,
    SHOW,
    PLAY,
    STAGE,
    STOP,
)
"""Every service the training service answers."""

USAGE = {
    FEATURES: "{}",
    START: (
        '{"name": skill name, "arm": one of ' + ", ".join(layout.ARM_NAMES) + ', "features"?: '
        '[feature names from /training/features], "reference"?: block name or null}'
    ),
    JOG: (
        '{"joint": 1..5, "delta": rad} or {"joint": 1..5, "value": rad} or '
        '{"joints": [5 angles, rad]} or {"cartesian": [dx, dy, dz] (m), "across"?: "x" or "y"} '
        'or {"gripper": opening per finger (m)}'
    ),
    KEYFRAME: '{"reference"?: block name or null}',
    UNDO: "{}",
    SAVE: '{"name"?: the name the demonstration was started with}',
    CANCEL: "{}",
    RESET: "{}",
    GET: "{}",
    LIST: "{}",
    SHOW: '{"name": skill name}',
    PLAY: '{"name": skill name, "arm"?: ' + " or ".join(layout.ARM_NAMES) + "}",
    STAGE: (
        '{"name": skill name, "repetitions": integer >= 0, "arm"?: '
        + " or ".join(layout.ARM_NAMES)
        + "}"
    ),
    STOP: "{}",
}
"""The request each service expects, for error messages."""

MAX_STEP_TURN = 0.5
"""Most a Cartesian jog may turn any joint (rad); more means a singular pose, and is refused."""

PUBLISH_PERIOD = 0.05
"""Wall seconds between ``/training/state`` messages while a skill plays."""


class RequestError(ValueError):
    """A request was malformed or cannot be carried out now; nothing changed."""


@dataclass(frozen=True, slots=True)
class _Job:
    service: str
    work: Callable[[dict[str, Any]], dict[str, Any]]
    request: dict[str, Any]
    reply: Reply
    play: bool


_STOP = object()


# --- request parsing --------------------------------------------------------------------------


def _check_fields(
    service: str, request: Mapping[str, Any], required: Iterable[str], optional: Iterable[str] = ()
) -> None:
    required = tuple(required)
    allowed = set(required) | set(optional)
    unknown = sorted(set(request) - allowed)
    if unknown:
        raise RequestError(f"unknown field(s) {unknown}; expected {USAGE[service]}")
    missing = [key for key in required if key not in request]
    if missing:
        raise RequestError(f"missing field(s) {missing}; expected {USAGE[service]}")


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RequestError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def _numbers(value: Any, count: int, what: str) -> list[float]:
    if not isinstance(value, list) or len(value) != count:
        raise RequestError(f"{what} must be a list of {count} numbers, got {value!r}")
    return [_number(v, f"{what}[{k}]") for k, v in enumerate(value)]


def _string(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value:
        raise RequestError(f"{what} must be a non-empty string, got {value!r}")
    return value


def _arm(value: Any) -> str:
    if value not in layout.ARM_NAMES:
        raise RequestError(f"arm must be one of {list(layout.ARM_NAMES)}, got {value!r}")
    return str(value)


def _vector(values: Iterable[Any]) -> list[float]:
    return [float(v) for v in values]


def _tracked_objects(features: Sequence[str]) -> list[str]:
    """Blocks whose three ``tcp_from_<block>_*`` features are all among ``features``;
    ``RequestError`` if a block has only some of them."""
    tracked = []
    for obj in layout.BLOCK_NAMES:
        names = relative_features(obj)
        present = [n for n in names if n in features]
        if present and len(present) < 3:
            missing = [n for n in names if n not in features]
            raise RequestError(
                f"the offsets from {obj} come in threes (x, y, z): add {missing} or remove "
                f"{present}"
            )
        if present:
            tracked.append(obj)
    return tracked


def available_features(arm: str) -> dict[str, Any]:
    """What a skill on ``arm`` can track: its joints, its fingers, the TCP from each block."""
    joints = arm_features(arm, fingers=False)
    fingers = tuple(f for f in arm_features(arm) if f not in joints)
    return {
        "joint": list(joints),
        "finger": list(fingers),
        "relative": {obj: list(relative_features(obj)) for obj in layout.BLOCK_NAMES},
        "default": [*joints, *fingers],
    }


def _all_features(arm: str) -> list[str]:
    found = available_features(arm)
    relative = [n for names in found["relative"].values() for n in names]
    return [*found["joint"], *found["finger"], *relative]


# --- the service ------------------------------------------------------------------------------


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
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be > 0 simulated s per wall s, or None; got {speed!r}")
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout must be > 0 simulated seconds, got {timeout!r}")
        self.bus = bus
        self.library = library
        self.shipped = shipped_library() if include_shipped else None
        self.seed = seed
        self.speed = speed
        self.timeout = timeout
        self.bench = Workbench(seed=seed)
        self._arm = layout.ARM_NAMES[0]
        self._session: _Session | None = None
        self._playing: str | None = None
        self._lock = threading.Lock()
        self._plays = 0  # plays queued or running (guarded by _lock)
        self._closed = False
        self._abort = threading.Event()
        self._state = self._read_state()
        self._queue: queue.SimpleQueue[_Job | object] = queue.SimpleQueue()
        self._worker = threading.Thread(target=self._work, name="training", daemon=True)
        self._worker.start()
        self._services: list[Subscription] = []
        handlers: dict[str, ServiceHandler] = {
            FEATURES: self._inline(FEATURES, self._features),
            GET: self._inline(GET, self._get),
            LIST: self._inline(LIST, self._list),
            SHOW: self._inline(SHOW, self._show),
            STOP: self._inline(STOP, self._stop),
            START: self._queued(START, self._start),
            JOG: self._queued(JOG, self._jog),
            KEYFRAME: self._queued(KEYFRAME, self._keyframe),
            UNDO: self._queued(UNDO, self._undo),
            SAVE: self._queued(SAVE, self._save),
            CANCEL: self._queued(CANCEL, self._cancel),
            RESET: self._queued(RESET, self._reset),
            PLAY: self._queued(PLAY, self._play, play=True),
            STAGE: self._queued(STAGE, self._stage, play=True),
        }
        try:
            for service, handler in handlers.items():
                self._services.append(bus.serve(service, handler))
        except Exception:
            self.close()
            raise
        self._publish(self._state)

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Stop serving, abort a play under way, answer what is queued, and stop the worker."""
        for service in self._services:
            service.close()
        self._services = []
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._queue.put(_STOP)
        self._abort.set()
        if self._worker.is_alive():
            self._worker.join()
        self.bench.close()

    def __enter__(self) -> TrainingService:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def state(self) -> dict[str, Any]:
        """The last published ``/training/state``."""
        with self._lock:
            return dict(self._state)

    # -- dispatch --------------------------------------------------------------------------

    @staticmethod
    def _parse(payload: bytes) -> dict[str, Any]:
        try:
            request = decode(payload) if payload.strip() else {}
        except MessageError as error:
            raise RequestError(f"the request is not JSON: {error}") from None
        if request is None:
            return {}
        if not isinstance(request, dict):
            raise RequestError(f"the request must be a JSON object, got {request!r}")
        return request

    def _inline(
        self, service: str, work: Callable[[dict[str, Any]], dict[str, Any]]
    ) -> ServiceHandler:
        """A handler answering at once (no bench work) on the caller's thread."""

        def handle(payload: bytes, reply: Reply) -> None:
            try:
                request = self._parse(payload)
            except RequestError as error:
                reply(self._refusal(service, error))
                return
            reply(self._answer(service, work, request))

        return handle

    def _queued(
        self, service: str, work: Callable[[dict[str, Any]], dict[str, Any]], play: bool = False
    ) -> ServiceHandler:
        """A handler passing the request to the bench's worker, which replies."""

        def handle(payload: bytes, reply: Reply) -> None:
            try:
                request = self._parse(payload)
            except RequestError as error:
                reply(self._refusal(service, error))
                return
            with self._lock:
                refusal = self._busy_refusal()
                if refusal is None:
                    if play:
                        if self._plays == 0:
                            self._abort.clear()
                        self._plays += 1
                    self._queue.put(_Job(service, work, request, reply, play))
            if refusal is not None:
                reply(self._refusal(service, RequestError(refusal)))

        return handle

    def _busy_refusal(self) -> str | None:
        if self._closed:
            return "the training service is closed"
        if self._plays:
            return (
                f"the training bench is busy playing {self._playing or 'a skill'!r}; wait for "
                f"it to finish or call {STOP}"
            )
        return None

    def _work(self) -> None:
        while True:
            job = self._queue.get()
            if not isinstance(job, _Job):
                return
            try:
                job.reply(self._answer(job.service, job.work, job.request))
            except Exception:
                log.exception("could not reply to %s", job.service)
            finally:
                if job.play:
                    with self._lock:
                        self._plays -= 1

    def _answer(
        self, service: str, work: Callable[[dict[str, Any]], dict[str, Any]], request: Any
    ) -> bytes:
        try:
            result = work(request)
        except (RequestError, CommandError, SkillError, TrainerError, KeyError) as error:
            return self._refusal(service, error)
        except Exception as error:
            log.exception("%s failed", service)
            return self._refusal(service, RuntimeError(f"internal error: {error}"))
        ok = bool(result.pop("ok", True))
        return encode({"ok": ok, "error": str(result.pop("error", "")), **result})

    @staticmethod
    def _refusal(service: str, error: BaseException) -> bytes:
        message = str(error.args[0]) if isinstance(error, KeyError) and error.args else str(error)
        return encode({"ok": False, "error": f"{service}: {message}"})

    # -- state -----------------------------------------------------------------------------

    def _read_state(self) -> dict[str, Any]:
        """The bench and the demonstration now (call on the worker, or before it starts)."""
        controller = self.bench.arm(self._arm)
        session = self._session
        trainer = None if session is None else session.trainer
        recording = trainer is not None and trainer.training
        return {
            "arm": self._arm,
            "joints": _vector(controller.joint_positions()),
            "gripper": float(controller.gripper()),
            "tcp": _vector(controller.end_effector_position()),
            "recording": session.trainer_name if recording and session else None,
            "keyframes": len(trainer.keyframes) if trainer is not None else 0,
            "features": list(session.features) if recording and session else [],
            "reference": session.reference if recording and session else None,
            "merging": bool(session.merging) if recording and session else False,
            "playing": self._playing,
            "blocks": {
                name: _vector(self.bench.block_position(name)) for name in layout.BLOCK_NAMES
            },
            "time": self.bench.time,
        }

    def _changed(self) -> dict[str, Any]:
        state = self._read_state()
        with self._lock:
            self._state = state
        self._publish(state)
        return state

    def _publish(self, state: Mapping[str, Any]) -> None:
        try:
            self.bus.publish(STATE_TOPIC, encode(state), lossy=True)
        except Exception:
            log.exception("could not publish %s", STATE_TOPIC)

    # -- inline services -------------------------------------------------------------------

    def _features(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(FEATURES, request, ())
        return {
            "arms": {arm: available_features(arm) for arm in layout.ARM_NAMES},
            "objects": list(layout.BLOCK_NAMES),
            "limits": [
                {"name": j.name, "lower": j.lower, "upper": j.upper, "velocity": j.velocity}
                for j in YOUBOT_ARM.joints
            ],
            "finger_max": YOUBOT_ARM.finger_max,
        }

    def _get(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(GET, request, ())
        return {"state": self.state}

    def _libraries(self) -> list[tuple[str, SkillLibrary]]:
        places = [("library", self.library)]
        if self.shipped is not None:
            places.append(("shipped", self.shipped))
        return places

    def _find(self, name: Any) -> tuple[Skill, str, SkillLibrary]:
        """The skill ``name`` (the library's, else the shipped one), where it came from."""
        name = _string(name, "name")
        check_skill_name(name)
        for source, library in self._libraries():
            if name in library:
                return library.load(name), source, library
        raise SkillNotFoundError(f"no skill {name!r}; the skills are {self._names()}")

    def _names(self) -> list[str]:
        return sorted({n for _, library in self._libraries() for n in library.names()})

    def _list(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(LIST, request, ())
        skills: list[dict[str, Any]] = []
        seen: set[str] = set()
        for source, library in self._libraries():
            for name in library.names():
                if name in seen:
                    continue
                seen.add(name)
                entry: dict[str, Any] = {"name": name, "source": source}
                try:
                    skill = library.load(name)
                except (SkillError, OSError) as error:
                    entry["error"] = str(error)
                else:
                    entry.update(
                        arm=feature_arm(skill.features),
                        features=len(skill.features),
                        states=len(skill.states),
                        goals=len(skill.goal_states),
                        path=len(skill.path()),
                    )
                skills.append(entry)
        return {"skills": skills}

    def _show(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(SHOW, request, ("name",))
        skill, source, library = self._find(request["name"])
        return {
            "skill": skill_to_dict(skill),
            "source": source,
            "file": str(library.path(skill.name)),
            "path": list(skill.path()),
            "arm": feature_arm(skill.features),
        }

    def _stop(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(STOP, request, ())
        with self._lock:
            running = self._plays > 0
        if running:
            self._abort.set()
        return {"stopping": running}

    # -- teaching (on the worker) ----------------------------------------------------------

    def _recording(self, action: str) -> _Session:
        session = self._session
        if session is None or not session.trainer.training:
            raise RequestError(f"cannot {action}: no demonstration is being recorded; call {START}")
        return session

    def _idle(self, action: str) -> None:
        session = self._session
        if session is not None and session.trainer.training:
            raise RequestError(
                f"cannot {action} while {session.trainer_name!r} is being recorded on "
                f"{session.arm}; call {SAVE} or {CANCEL} first"
            )

    def _start(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(START, request, ("name", "arm"), ("features", "reference"))
        self._idle("start a demonstration")
        name = check_skill_name(request["name"])
        arm = _arm(request["arm"])
        existing = self.library.load(name) if name in self.library else None
        if existing is not None:
            taught_on = feature_arm(existing.features)
            if taught_on is not None and taught_on != arm:
                raise RequestError(
                    f"skill {name!r} is already in the library and drives {taught_on}: teach it "
                    "on that arm to add a demonstration, or choose another name"
                )
        features = self._chosen_features(request, arm, existing)
        reference = self._chosen_reference(request, features, existing)
        session = _Session(self.bench, arm, name, self.library, features, reference, existing)
        self._session, self._arm = session, arm
        return {
            "name": name,
            "arm": arm,
            "features": list(features),
            "reference": reference,
            "merging": session.merging,
            "state": self._changed(),
        }

    @staticmethod
    def _chosen_features(
        request: Mapping[str, Any], arm: str, existing: Skill | None
    ) -> tuple[str, ...]:
        if "features" not in request:
            if existing is not None:
                return existing.features
            return tuple(available_features(arm)["default"])
        raw = request["features"]
        if not isinstance(raw, list) or not all(isinstance(f, str) for f in raw):
            raise RequestError(f"features must be a list of feature names, got {raw!r}")
        if not raw:
            raise RequestError(f"choose at least one feature to track (see {FEATURES})")
        allowed = _all_features(arm)
        unknown = [f for f in raw if f not in allowed]
        if unknown:
            raise RequestError(
                f"unknown feature(s) {unknown} for {arm}; the features it can track are {allowed}"
            )
        repeated = sorted({f for f in raw if raw.count(f) > 1})
        if repeated:
            raise RequestError(f"features listed more than once: {repeated}")
        if existing is not None and set(raw) != set(existing.features):
            raise RequestError(
                f"skill {existing.name!r} is already in the library and tracks "
                f"{list(existing.features)}; a new demonstration must track the same features "
                "(or choose another name)"
            )
        return tuple(raw)

    @staticmethod
    def _chosen_reference(
        request: Mapping[str, Any], features: Sequence[str], existing: Skill | None
    ) -> str | None:
        tracked = _tracked_objects(features)
        if "reference" not in request:
            if existing is not None:
                return existing.reference
            if len(tracked) > 1:
                raise RequestError(
                    f"the features track offsets from {tracked}: give reference, one of them "
                    "(the default object of each keyframe) or null (joints only)"
                )
            return tracked[0] if tracked else None
        reference = request["reference"]
        if reference is None or reference in tracked:
            return reference if reference is None else str(reference)
        raise RequestError(
            f"reference must be null or an object whose offsets are tracked ({tracked}), got "
            f"{reference!r}"
        )

    def _jog(self, request: dict[str, Any]) -> dict[str, Any]:
        session = self._recording("jog the arm")
        modes = [key for key in ("joint", "joints", "cartesian", "gripper") if key in request]
        if len(modes) != 1:
            raise RequestError(f"give exactly one way to move; expected {USAGE[JOG]}")
        mode = modes[0]
        if mode == "joint":
            self._jog_joint(session, request)
        elif mode == "joints":
            _check_fields(JOG, request, ("joints",))
            angles = _numbers(request["joints"], YOUBOT_ARM.dof, "joints")
            session.execute("joints " + " ".join(repr(v) for v in angles))
        elif mode == "cartesian":
            _check_fields(JOG, request, ("cartesian",), ("across",))
            self._nudge(session, request)
        else:
            _check_fields(JOG, request, ("gripper",))
            width = _number(request["gripper"], "gripper")
            session.execute(f"grip {width!r}")
        state = self._changed()
        return {
            "joints": state["joints"],
            "gripper": state["gripper"],
            "tcp": state["tcp"],
            "state": state,
        }

    @staticmethod
    def _jog_joint(session: _Session, request: Mapping[str, Any]) -> None:
        _check_fields(JOG, request, ("joint",), ("delta", "value"))
        k = request["joint"]
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= YOUBOT_ARM.dof:
            raise RequestError(f"joint must be an integer from 1 to {YOUBOT_ARM.dof}, got {k!r}")
        if ("delta" in request) == ("value" in request):
            raise RequestError(f"give either delta or value for joint {k}; expected {USAGE[JOG]}")
        if "delta" in request:
            delta = _number(request["delta"], "delta")
            session.execute(f"joint {k} {delta!r}")
            return
        # From the clipped reading, as the session's joint jog: a joint on its stop can read a
        # hair past it.
        q = np.clip(session.controller.joint_positions(), YOUBOT_ARM.lower, YOUBOT_ARM.upper)
        q[k - 1] = _number(request["value"], "value")
        session.execute("joints " + " ".join(repr(float(v)) for v in q))

    def _nudge(self, session: _Session, request: Mapping[str, Any]) -> None:
        """Move the TCP by ``cartesian`` (world, m).

        Without ``across`` the gripper keeps its axis and the direction its fingers close
        along (IK seeded at the current pose), else it approaches from above as the session's
        ``nudge`` does; whichever turns no joint by more than ``MAX_STEP_TURN``. Near a
        singular pose (the arm straight up) a small step can need a joint to flip round: that
        is refused rather than swinging the arm. With ``across``, the session's ``nudge``.
        """
        delta = _numbers(request["cartesian"], 3, "cartesian")
        across = request.get("across")
        words = " ".join(repr(v) for v in delta)
        if across is not None:
            if across not in ("x", "y"):
                raise RequestError(f'across must be "x" or "y" (or left out), got {across!r}')
            session.execute(f"nudge {words} {across}")
            return
        controller = session.controller
        q0 = np.clip(controller.joint_positions(), YOUBOT_ARM.lower, YOUBOT_ARM.upper)
        target = controller.end_effector_position() + np.array(delta)
        kept = world_solver(self.bench, session.arm)(target, q0)
        down = reach.solve_world(self.bench, session.arm, target)
        solutions = [q for q in (kept, down.q if down.converged else None) if q is not None]
        if not solutions:
            session.execute(f"nudge {words}")  # refused with the session's "cannot reach"
            return
        turns = [float(np.max(np.abs(q - q0))) for q in solutions]
        best = int(np.argmin(turns))
        if turns[best] > MAX_STEP_TURN:
            joint = int(np.argmax(np.abs(solutions[best] - q0))) + 1
            raise RequestError(
                f"a step of {np.round(delta, 4).tolist()} m from this pose needs joint {joint} "
                f"to turn {turns[best]:.2f} rad (more than {MAX_STEP_TURN} rad: the arm is near "
                "a singular pose); nothing moved. Jog the joints away from it first"
            )
        session.execute("joints " + " ".join(repr(float(v)) for v in solutions[best]))

    def _keyframe(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(KEYFRAME, request, (), ("reference",))
        session = self._recording("set a keyframe")
        if "reference" not in request:
            session.execute("key")
        else:
            reference = request["reference"]
            if reference is not None and reference not in layout.BLOCK_NAMES:
                raise RequestError(
                    f"reference must be null or one of {list(layout.BLOCK_NAMES)}, got "
                    f"{reference!r}"
                )
            session.execute(f"key {reference or 'none'}")
        keyframe = session.trainer.keyframes[-1]
        state = self._changed()
        return {
            "keyframes": state["keyframes"],
            "keyframe": {
                "id": keyframe.id,
                "values": dict(keyframe.values),
                "end_effector": (
                    None if keyframe.end_effector is None else list(keyframe.end_effector)
                ),
                "reference": keyframe.extras.get("reference"),
            },
            "state": state,
        }

    def _undo(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(UNDO, request, ())
        self._recording("undo a keyframe").execute("undo")
        state = self._changed()
        return {"keyframes": state["keyframes"], "state": state}

    def _save(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(SAVE, request, (), ("name",))
        session = self._recording("save")
        if "name" in request and request["name"] != session.trainer_name:
            raise RequestError(
                f"the demonstration was started as {session.trainer_name!r}, not "
                f"{request['name']!r}; cancel and start again to use another name"
            )
        outcome = session.execute("finish")
        skill = outcome.skill
        assert skill is not None
        self._session = None
        state = self._changed()
        return {
            "name": skill.name,
            "file": str(self.library.path(skill.name)),
            "merged": session.merging,
            "message": outcome.message,
            "path": list(skill.path()),
            "skill": skill_to_dict(skill),
            "state": state,
        }

    def _cancel(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(CANCEL, request, ())
        session = self._recording("cancel")
        session.execute("cancel")
        self._session = None
        return {"cancelled": session.trainer_name, "state": self._changed()}

    def _reset(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(RESET, request, ())
        self._idle("reset the bench")
        self.bench.reset(self.seed)
        return {"state": self._changed()}

    # -- playing (on the worker) -----------------------------------------------------------

    def _play(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(PLAY, request, ("name",), ("arm",))
        skill, arm = self._playable(request)
        return self._run(skill, arm, None)

    def _stage(self, request: dict[str, Any]) -> dict[str, Any]:
        _check_fields(STAGE, request, ("name", "repetitions"), ("arm",))
        m = request["repetitions"]
        if isinstance(m, bool) or not isinstance(m, int) or m < 0:
            raise RequestError(f"repetitions must be an integer >= 0, got {m!r}")
        skill, arm = self._playable(request)
        return {"repetitions": m, **self._run(skill, arm, staged_demonstration(skill, m))}

    def _playable(self, request: Mapping[str, Any]) -> tuple[Skill, str]:
        self._idle("play a skill")
        skill, _, _ = self._find(request["name"])
        if "arm" in request:
            arm = _arm(request["arm"])
        else:
            taught = feature_arm(skill.features)
            if taught is None:
                raise RequestError(
                    f"skill {skill.name!r} names no arm in its features: give arm, one of "
                    f"{list(layout.ARM_NAMES)}"
                )
            arm = taught
        return skill, arm

    def _run(self, skill: Skill, arm: str, keyframes: Sequence[str] | None) -> dict[str, Any]:
        """Play ``keyframes`` of ``skill`` (its path by default) on ``arm`` until it ends, as
        ``tools/teach_construction_skills.py`` does, publishing the state as it goes
        and aborting on ``/skills/stop``; paced to ``speed`` if set."""
        bench = self.bench
        played = retarget(skill, arm)
        executor = SkillExecutor(
            bench.arm(arm), arm=arm, world=BenchWorld(bench), solve=world_solver(bench, arm)
        )
        executor.start(played, bench.time, keyframes)  # SkillError: nothing moved
        self._arm, self._playing = arm, skill.name
        try:
            self._changed()
            deadline = bench.time + self.timeout
            wall0, sim0, published = time.monotonic(), bench.time, time.monotonic()
            while executor.active and bench.time < deadline:
                if self._abort.is_set():
                    executor.abort(bench.time)
                    break
                bench.step(0.01)
                executor.update(bench.time)
                if self.speed is not None:
                    ahead = wall0 + (bench.time - sim0) / self.speed - time.monotonic()
                    if ahead > 0:
                        time.sleep(ahead)
                if time.monotonic() - published >= PUBLISH_PERIOD:
                    published = time.monotonic()
                    self._changed()
            if executor.active:
                executor.abort(bench.time)
        finally:
            self._playing = None
        state = self._changed()
        result = executor.state.value
        return {
            "ok": result == "done",
            "error": "" if result == "done" else f"{skill.name} {result}: {executor.reason}",
            "name": skill.name,
            "arm": arm,
            "execution": result,
            "reason": executor.reason,
            "events": [asdict(event) for event in executor.events],
            "keyframes": list(executor.sequence),
            "visited": list(executor.visited),
            "state": state,
        }


class _Session(TrainingSession):
    """A ``TrainingSession`` tracking the features the page chose (the text session tracks
    every joint, finger and block offset), merging into ``existing`` when there is one."""

    def __init__(
        self,
        bench: Workbench,
        arm: str,
        name: str,
        library: SkillLibrary,
        features: Sequence[str],
        reference: str | None,
        existing: Skill | None,
    ) -> None:
        super().__init__(bench, arm, name, library, reference=reference)
        self.trainer.cancel()
        self.trainer.start(name, tuple(features), reference=reference, existing=existing)
        self.merging = existing is not None
        self.trainer_name = name
        self.features = tuple(features)
        self.reference = reference
