"""The simulated human: a script of timed actions that drives the gloved hand.

A script is data, a list of actions (reach, pause, point, gesture, push, pick, place), readable from
a YAML or JSON scenario file. ``SimulatedHuman`` plays it on a ``Workbench``: minimum-jerk
reaches between targets it resolves when each action starts (so a push goes to where the
block is now), with seeded noise on timing and targets. Picking welds the block to the hand;
placing releases it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cobench.motion import minimum_jerk_point
from cobench.scene import layout

if TYPE_CHECKING:
    from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]

ACTIONS = ("reach", "pause", "point", "gesture", "push", "pick", "place")

POINT_HEIGHT = 0.14
"""A pointing hand hovers this high above its target (m)."""

CARRY_HEIGHT = 0.12
"""A carried block travels this high above the table (m)."""

GESTURE_AMPLITUDE = 0.05
"""A gesture sweeps the hand this far (m) either side of its target."""

GESTURE_STROKE = 0.35
"""Seconds per sweep of a gesture (one way)."""


class ScriptError(ValueError):
    """A human script is malformed; the message names the action and the field."""


@dataclass(frozen=True, slots=True)
class Action:
    """One step of a script.

    Attributes:
        kind: reach (go to ``target``), pause (stay), point (hover over ``target``),
            gesture (sweep back and forth through ``target`` along the line from where the
            hand is: "there!"), push (``block`` to ``to``), pick (``block``), place (the
            carried block at ``to``).
        duration: seconds the action takes.
        target: (x, y, z) for reach, (x, y) for point, (x, y) or (x, y, z) for gesture (z:
            the hand's height, ``POINT_HEIGHT`` by default).
        block: for push and pick.
        to: (x, y) destination of a push or a place; a place may add the height (m) of the
            surface it puts the block on, (x, y, z): 0, the table, by default.
        label: free text, shown in logs and events.
    """

    kind: str
    duration: float
    target: tuple[float, ...] | None = None
    block: str | None = None
    to: tuple[float, ...] | None = None
    label: str = ""

    def __post_init__(self) -> None:
        where = f"action {self.kind!r}"
        if self.kind not in ACTIONS:
            raise ScriptError(f"unknown action {self.kind!r}: expected one of {ACTIONS}")
        if not (isinstance(self.duration, int | float) and math.isfinite(self.duration)):
            raise ScriptError(f"{where}: duration must be a number of seconds")
        if self.duration <= 0:
            raise ScriptError(f"{where}: duration must be > 0 s, got {self.duration}")
        needs = {
            "reach": ("target", 3),
            "point": ("target", 2),
            "push": ("to", 2),
        }
        if self.kind in needs:
            name, size = needs[self.kind]
            value = getattr(self, name)
            if value is None or len(value) != size or not all(math.isfinite(v) for v in value):
                raise ScriptError(f"{where}: {name} must be {size} finite numbers, got {value!r}")
        if self.kind == "place":
            value = self.to
            if (
                value is None
                or len(value) not in (2, 3)
                or not all(math.isfinite(v) for v in value)
            ):
                raise ScriptError(f"{where}: to must be 2 or 3 finite numbers, got {value!r}")
        if self.kind == "gesture":
            value = self.target
            if (
                value is None
                or len(value) not in (2, 3)
                or not all(math.isfinite(v) for v in value)
            ):
                raise ScriptError(f"{where}: target must be 2 or 3 finite numbers, got {value!r}")
        for name in ("target", "to"):
            value = getattr(self, name)
            problem = None if value is None else layout.within_hand_bounds(value)
            if problem is not None:
                raise ScriptError(f"{where}: {name} is out of the hand's reach: {problem}")
        if self.kind in ("push", "pick") and self.block not in layout.BLOCK_NAMES:
            raise ScriptError(
                f"{where}: block must be one of {layout.BLOCK_NAMES}, got {self.block!r}"
            )


@dataclass(frozen=True, slots=True)
class HumanScript:
    """A sequence of actions with the noise to play them with."""

    actions: tuple[Action, ...]
    timing_noise: float = 0.05
    target_noise: float = 0.004
    name: str = "script"

    def __post_init__(self) -> None:
        if not self.actions:
            raise ScriptError("a human script needs at least one action")
        if self.timing_noise < 0 or self.target_noise < 0:
            raise ScriptError("timing_noise and target_noise must be >= 0")

    @property
    def nominal_duration(self) -> float:
        """Seconds the script takes without timing noise."""
        return sum(a.duration for a in self.actions)

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "script") -> HumanScript:
        """Parse ``{"actions": [{"action": "reach", ...}, ...], "timing_noise"?, ...}``."""
        if not isinstance(data, dict) or not isinstance(data.get("actions"), list):
            raise ScriptError(f"{source}: expected a mapping with a list under 'actions'")
        actions = []
        for k, entry in enumerate(data["actions"]):
            if not isinstance(entry, dict) or "action" not in entry:
                raise ScriptError(f"{source}: actions[{k}] must be a mapping with 'action'")
            unknown = set(entry) - {"action", "duration", "target", "block", "to", "label"}
            if unknown:
                raise ScriptError(f"{source}: actions[{k}] has unknown field(s) {sorted(unknown)}")
            try:
                actions.append(
                    Action(
                        kind=entry["action"],
                        duration=entry.get("duration", 1.0),
                        target=_floats(entry.get("target"), "target"),
                        block=entry.get("block"),
                        to=_floats(entry.get("to"), "to"),
                        label=str(entry.get("label", "")),
                    )
                )
            except (TypeError, ValueError) as error:  # ScriptError, or a non-number
                raise ScriptError(f"{source}: actions[{k}]: {error}") from None
        return cls(
            actions=tuple(actions),
            timing_noise=float(data.get("timing_noise", 0.05)),
            target_noise=float(data.get("target_noise", 0.004)),
            name=str(data.get("name", source)),
        )

    @classmethod
    def from_file(cls, path: str | Path) -> HumanScript:
        """Read a YAML or JSON script file."""
        import yaml

        text = Path(path).read_text()
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ScriptError(f"{path}: not valid YAML/JSON: {error}") from None
        return cls.from_dict(data, source=str(path))


def _floats(value: Any, name: str) -> tuple[float, ...] | None:
    if value is None:
        return None
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ScriptError(f"{name}: expected a list of numbers, got {value!r}")
    try:
        return tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ScriptError(f"{name}: expected a list of numbers, got {value!r}") from None


@dataclass(slots=True)
class _Running:
    index: int
    start_time: float
    duration: float
    waypoints: list[FloatArray]
    label: str
    done_events: list[str] = field(default_factory=list)


class SimulatedHuman:
    """Plays a ``HumanScript`` on a workbench; call ``update()`` after every step."""

    def __init__(self, bench: Workbench, script: HumanScript, rng: np.random.Generator):
        self.bench = bench
        self.script = script
        self.rng = rng
        self._running: _Running | None = None
        self._next = 0
        self.finished = False
        self.log: list[tuple[float, str, str]] = []
        """(time, action kind, label) of each action as it starts."""

    @property
    def current(self) -> Action | None:
        """The action being played, or None when the script has ended."""
        if self._running is None:
            return None
        return self.script.actions[self._running.index]

    def update(self) -> None:
        """Move the hand for the current time, starting and finishing actions as due."""
        t = self.bench.time
        while not self.finished:
            if self._running is None:
                if self._next >= len(self.script.actions):
                    self.finished = True
                    return
                self._running = self._begin(self._next, t)
                self._next += 1
            running = self._running
            s = (t - running.start_time) / running.duration
            self.bench.set_hand(_along(running.waypoints, min(s, 1.0)))
            if s < 1.0:
                return
            self._finish(self.script.actions[running.index])
            self._running = None
            t = running.start_time + running.duration

    def _begin(self, index: int, t: float) -> _Running:
        action = self.script.actions[index]
        duration = action.duration * max(0.2, 1.0 + self.rng.normal(0.0, self.script.timing_noise))
        here = self.bench.hand_position()
        path = [here, *self._targets(action, here)]
        self.log.append((t, action.kind, action.label))
        return _Running(index, t, duration, path, action.label)

    def _jitter(self, point: FloatArray) -> FloatArray:
        noise = self.rng.normal(0.0, self.script.target_noise, 3)
        noise[2] = 0.0
        low, high = np.array(layout.HAND_BOUNDS).T
        return np.asarray(np.clip(point + noise, low, high))

    def _targets(self, action: Action, here: FloatArray) -> list[FloatArray]:
        """Waypoints after the start, resolved against the world as it is now."""
        bench = self.bench
        glove_half = layout.HAND_RADIUS * 0.45
        if action.kind == "pause":
            return [here]
        if action.kind == "reach":
            assert action.target is not None
            return [self._jitter(np.array(action.target, dtype=float))]
        if action.kind == "point":
            assert action.target is not None
            x, y = action.target
            return [self._jitter(np.array([x, y, POINT_HEIGHT]))]
        if action.kind == "gesture":
            assert action.target is not None
            return self._gesture_path(action, here)
        if action.kind == "pick":
            assert action.block is not None
            block = bench.block_position(action.block)
            top = layout.block(action.block).half_size[2] * 2
            above = np.array([block[0], block[1], top + glove_half + 0.06])
            grip = np.array(
                [
                    block[0],
                    block[1],
                    block[2] + layout.block(action.block).half_size[2] + glove_half,
                ]
            )
            return [above, grip]
        if action.kind == "place":
            assert action.to is not None
            held = bench.held().get("hand")
            height = layout.block(held).half_size[2] if held else 0.0
            x, y = action.to[:2]
            surface = action.to[2] if len(action.to) == 3 else 0.0
            lift = np.array([here[0], here[1], max(here[2], CARRY_HEIGHT + surface)])
            above = np.array([x, y, CARRY_HEIGHT + surface])
            down = np.array([x, y, surface + 2 * height + glove_half + 0.002])
            return [lift, above, down]
        assert action.block is not None
        assert action.to is not None
        return self._push_path(action.block, np.array(action.to, dtype=float))

    def _gesture_path(self, action: Action, here: FloatArray) -> list[FloatArray]:
        """Sweeps through the (jittered) target along the line from the hand to it."""
        assert action.target is not None
        height = action.target[2] if len(action.target) == 3 else POINT_HEIGHT
        centre = self._jitter(np.array([action.target[0], action.target[1], height]))
        direction = centre[:2] - here[:2]
        length = float(np.linalg.norm(direction))
        unit = direction / length if length > 1e-3 else np.array([0.0, 1.0])
        sweep = np.array([*(unit * GESTURE_AMPLITUDE), 0.0])
        strokes = max(2, round(action.duration / GESTURE_STROKE))
        low, high = np.array(layout.HAND_BOUNDS).T
        ends = [centre + sweep if k % 2 == 0 else centre - sweep for k in range(strokes)]
        return [np.asarray(np.clip(end, low, high)) for end in ends]

    def _push_path(self, block_name: str, goal_xy: FloatArray) -> list[FloatArray]:
        """Behind the block, down, then through to where the block should end up."""
        block = self.bench.block_position(block_name)
        spec = layout.block(block_name)
        direction = goal_xy - block[:2]
        distance = float(np.linalg.norm(direction))
        if distance < 1e-6:
            return [self.bench.hand_position()]
        unit = direction / distance
        back = max(spec.half_size[:2]) + layout.HAND_RADIUS + 0.012
        z = spec.half_size[2] + 0.004
        behind = block[:2] - unit * (back + 0.03)
        contact = block[:2] - unit * back
        through = goal_xy - unit * (back - 0.006)
        return [
            np.array([*behind, z + 0.08]),
            np.array([*behind, z]),
            np.array([*contact, z]),
            np.array([*through, z]),
            np.array([*(through - unit * 0.05), z + 0.08]),
        ]

    def _finish(self, action: Action) -> None:
        if action.kind == "pick" and action.block is not None:
            try:
                self.bench.grasp("hand", action.block)
            except ValueError as refused:  # an arm holds it: the human's hand comes away empty
                self.log.append((self.bench.time, "pick refused", str(refused)))
        elif action.kind == "place":
            self.bench.release("hand")


def _along(waypoints: list[FloatArray], s: float) -> FloatArray:
    """Position at fraction ``s`` of the action: equal time per segment, minimum jerk each."""
    segments = len(waypoints) - 1
    if segments <= 0:
        return waypoints[0]
    k = min(segments - 1, int(s * segments))
    local = s * segments - k
    return minimum_jerk_point(waypoints[k], waypoints[k + 1], local)
