"""The scripted, reactive humans of the three scenarios.

Each is a small state machine over the same parts: it watches what the robot does (its
events and what it executes), waits a reaction time, then plays a short
:class:`cobench.sim.human.HumanScript` on the hand and, like a participant with the tablet,
claims and completes task tree nodes as the human agent. How fast it moves, how long it
takes to react and how precisely it aims come from the episode's
:class:`~cobench.scenarios.config.Variation`.

- :class:`Instructor` (fig4): gestures at the region of each skill in turn and waits for the
  student robot to take it up.
- :class:`Partner` (fig5): lingers near the red piece, then goes for the blue base the robot
  has started on; takes the join role over once the robot lets it go, or turns to the top
  piece if the robot keeps it.
- :class:`Student` (fig6): watches the robot's staged demonstrations and, once it has seen
  the whole of a skill, takes it up by moving into the skill's goal region.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.planning import read_task_view
from cobench.runtime.executive import Event, ExecutiveView, NodePlan, TaskTreePort
from cobench.scenarios.config import Variation
from cobench.scene import layout, predicates
from cobench.sim.human import GESTURE_AMPLITUDE, POINT_HEIGHT, HumanScript, SimulatedHuman
from cobench.sim.workbench import Workbench
from cobench.skills.model import stage_count
from cobench.tasks import Status, TaskTreeError, snapshot_node

FloatArray = NDArray[np.float64]

HUMAN = "human"
"""The human's agent id on the task tree."""

Regions = Callable[[str], FloatArray]
"""``node -> (K, 3)`` world positions of a skill node's keyframes, as things are now."""

GESTURE_SECONDS = 3.0
"""How long one gesture lasts before the human tries again (s, at speed 1)."""


class ScriptedHuman:
    """What every scenario's human shares: the hand, the tablet, reaction and events."""

    def __init__(
        self,
        bench: Workbench,
        tree: TaskTreePort,
        regions: Regions,
        variation: Variation,
        rng: np.random.Generator,
    ) -> None:
        self.bench = bench
        self.tree = tree
        self.regions = regions
        self.variation = variation
        self.rng = rng
        self.events: list[Event] = []
        self._hand: SimulatedHuman | None = None
        self._wake = 0.0
        self.state = "start"

    # -- the hand -----------------------------------------------------------------------

    @property
    def moving(self) -> bool:
        """Whether a script is still playing."""
        return self._hand is not None and not self._hand.finished

    def play(self, actions: Sequence[Mapping[str, Any]], name: str) -> None:
        """Play ``actions`` (script entries, durations at speed 1) from where the hand is."""
        scaled = [
            {**action, "duration": float(action.get("duration", 1.0)) / self.variation.speed}
            for action in actions
        ]
        script = HumanScript.from_dict(
            {
                "name": name,
                "actions": scaled,
                "timing_noise": 0.05,
                "target_noise": self.variation.gesture_noise,
            }
        )
        self._hand = SimulatedHuman(self.bench, script, self.rng)
        self._hand.update()

    def update_hand(self) -> None:
        """Advance the playing script to the bench's time."""
        if self._hand is not None and not self._hand.finished:
            self._hand.update()

    def after_reaction(self, t: float) -> None:
        """Do the next thing only after a reaction time from ``t``."""
        jitter = float(self.rng.uniform(0.8, 1.2))
        self._wake = t + self.variation.reaction * jitter

    def awake(self, t: float) -> bool:
        """Whether the reaction time has passed."""
        return t >= self._wake

    def gesture_at(self, node: str, t: float, seconds: float = GESTURE_SECONDS) -> None:
        """Reach towards the region of ``node`` and gesture at it."""
        centre, height = self.gesture_target(node)
        here = self.bench.hand_position()
        direction = centre - here[:2]
        unit = direction / max(float(np.linalg.norm(direction)), 1e-6)
        approach = [*(centre - unit * GESTURE_AMPLITUDE), height]
        self.event("gesture", node, t, target=[round(float(v), 4) for v in centre])
        self.play(
            [
                {"action": "reach", "target": approach, "duration": 1.0},
                {"action": "gesture", "target": [*centre, height], "duration": seconds},
            ],
            f"gesture at {node}",
        )

    def gesture_target(self, node: str, goal: bool = False) -> tuple[FloatArray, float]:
        """The xy a gesture at ``node`` aims at (its keyframes' middle, or its goal keyframe)
        and the height the hand keeps (above the keyframes, never below ``POINT_HEIGHT``)."""
        points = self.regions(node)
        aim = points[-1] if goal else points.mean(axis=0)
        height = max(POINT_HEIGHT, float(points[:, 2].max()) + 0.12)
        return np.asarray(aim[:2], dtype=np.float64), min(height, 0.6)

    def retreat(self, seconds: float = 1.0) -> None:
        """Back to the hand's rest above the near edge."""
        self.play(
            [{"action": "reach", "target": list(layout.HAND_START), "duration": seconds}], "rest"
        )

    # -- the tablet ---------------------------------------------------------------------

    def request(self, op: str, node: str, t: float) -> bool:
        """``op`` on the task tree as the human; an event if accepted."""
        try:
            getattr(self.tree, op)(node, HUMAN)
        except TaskTreeError as refused:
            self.event("refused", node, t, op=op, error=str(refused))
            return False
        if op in ("claim", "release"):
            self.event(op, node, t)
        return True

    def complete_role(self, role: str, t: float) -> None:
        """Report every unfinished skill of ``role`` done, in order (the tablet's buttons)."""
        for leaf in read_task_view(self.tree.snapshot()).role(role).leaves:
            if leaf.status is Status.DONE:
                continue
            if leaf.status is Status.CLAIMED:
                self.request("start", leaf.id, t)
            if self.request("complete", leaf.id, t):
                self.event("skill_done", leaf.id, t)

    def status(self, node: str) -> tuple[str, str | None]:
        """(status, owner) of ``node`` in the task tree now."""
        entry = snapshot_node(self.tree.snapshot(), node)
        return str(entry["status"]), entry.get("owner")

    def event(self, kind: str, node: str | None, t: float, **extra: Any) -> None:
        self.events.append({"t": round(t, 4), "agent": HUMAN, "type": kind, "node": node, **extra})

    def update(self, t: float, robot: ExecutiveView) -> None:
        """One tick: react to the robot and the world, move the hand."""
        raise NotImplementedError


def _started(robot: ExecutiveView, node: str, since: int) -> bool:
    return any(e["type"] == "skill_start" and e["node"] == node for e in robot.events[since:])


FIG4_LESSONS = ("locate_blue", "push_blue", "rest_join", "pickup_red", "place_red", "rest_place")
"""The order in which the fig4 instructor leads the student robot through the task."""


class Instructor(ScriptedHuman):
    """fig4: gestures at each skill's region until the student robot starts it, then steps
    back and waits for the robot to finish before the next."""

    def __init__(self, *args: Any, lessons: Sequence[str] = FIG4_LESSONS, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.lessons = tuple(lessons)
        self._index = 0
        self._mark = 0
        self._tries = 0

    @property
    def lesson(self) -> str | None:
        return self.lessons[self._index] if self._index < len(self.lessons) else None

    def update(self, t: float, robot: ExecutiveView) -> None:
        self.update_hand()
        lesson = self.lesson
        while lesson is not None and self.state in ("start", "waiting") and self._under_way(lesson):
            self._index += 1  # the robot got there on its own: nothing to show
            lesson = self.lesson
        if lesson is None:
            if self.state == "gesturing" and not self.moving:
                self.retreat()
                self.state = "start"
            return
        if self.state == "start":
            self.after_reaction(t)
            self.state = "waiting"
        if self.state == "waiting":
            if robot.executing is None and self.awake(t) and not self.moving:
                self._mark = len(robot.events)
                self._tries = 1
                self.gesture_at(lesson, t)
                self.state = "gesturing"
        elif self.state == "gesturing":
            if _started(robot, lesson, self._mark) or self._under_way(lesson):
                self.after_reaction(t)
                self.state = "seen"
            elif not self.moving:
                self._tries += 1
                self.gesture_at(lesson, t)
        elif self.state == "seen" and self.awake(t):
            self.retreat()
            self._index += 1
            self.state = "start"

    def _under_way(self, node: str) -> bool:
        """Whether ``node`` is being done or done already (no need to point at it)."""
        status, _ = self.status(node)
        return status in (Status.ACTIVE.value, Status.DONE.value)


class Partner(ScriptedHuman):
    """fig5: a peer who wants to join the bases.

    Gestures at the red piece first (so the robot, a peer, starts on the bases), reaches for
    the blue base once the robot has started, takes the join role on the tablet as soon as
    the robot releases it, pushes blue against green (again if it did not end up joined),
    steps back and reports the role done. If the robot keeps the role, the partner turns to
    the top piece instead."""

    PATIENCE = 1.5
    """Seconds the partner waits at the blue base for the robot to let the role go."""

    PUSHES = 4
    """How many times the partner pushes before giving up on joining the bases."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.role: str | None = None
        self._since = math.inf
        self._pushes = 0

    def update(self, t: float, robot: ExecutiveView) -> None:
        self.update_hand()
        if self.moving and self.state not in ("reaching", "lingering"):
            return
        step = getattr(self, f"_on_{self.state}", None)
        if step is not None:
            step(t, robot)

    def _on_start(self, t: float, robot: ExecutiveView) -> None:
        self.gesture_at("pickup_red", t, seconds=2.0)
        self.state = "lingering"

    def _on_lingering(self, t: float, robot: ExecutiveView) -> None:
        if robot.executing is not None:
            self.after_reaction(t)
            self.state = "noticed"

    def _on_noticed(self, t: float, robot: ExecutiveView) -> None:
        if not self.awake(t):
            return
        blue = self.bench.block_position("blue_block")
        self.play(
            [{"action": "reach", "target": [blue[0] + 0.11, blue[1], 0.11], "duration": 1.2}],
            "reach for blue",
        )
        self.state = "reaching"

    def _on_reaching(self, t: float, robot: ExecutiveView) -> None:
        status, owner = self.status("join_bases")
        if owner is None and status != Status.DONE.value:
            if self.request("claim", "join_bases", t):
                self.role = "join_bases"
                self.state = "join"
        elif not self.moving:
            self._since = min(self._since, t)
            if t - self._since > self.PATIENCE:
                self.state = "other"

    def _on_join(self, t: float, robot: ExecutiveView) -> None:
        self._pushes += 1
        self.play(_push_strokes(self.bench), "push blue")
        self.state = "pushing"

    def _on_pushing(self, t: float, robot: ExecutiveView) -> None:
        if predicates.bases_joined(self.bench.state()) or self._pushes >= self.PUSHES:
            self.retreat()
            self.state = "leaving"
        else:
            self.state = "join"

    def _on_leaving(self, t: float, robot: ExecutiveView) -> None:
        if predicates.bases_joined(self.bench.state()):
            self.complete_role("join_bases", t)
        else:  # gave up: let someone else have the role
            self.request("release", "join_bases", t)
        self.state = "done"

    def _on_other(self, t: float, robot: ExecutiveView) -> None:
        status, owner = self.status("place_top")
        if owner is None and status != Status.DONE.value and self.request("claim", "place_top", t):
            self.role = "place_top"
            self.play([{"action": "pick", "block": "red_block", "duration": 2.0}], "pick red")
            self.state = "fetched"
        elif owner not in (None, HUMAN):
            self.retreat()
            self.state = "done"

    def _on_fetched(self, t: float, robot: ExecutiveView) -> None:
        status, _ = self.status("push_blue")
        if status == Status.DONE.value:
            top = [*_red_top(self.bench), 2 * layout.BASE_HALF[2]]
            self.play([{"action": "place", "to": top, "duration": 3.0}], "place red")
            self.state = "placing"

    def _on_placing(self, t: float, robot: ExecutiveView) -> None:
        self.retreat()
        self.state = "leaving_top"

    def _on_leaving_top(self, t: float, robot: ExecutiveView) -> None:
        if predicates.red_on_top(self.bench.state()):
            self.complete_role("place_top", t)
        else:
            self.request("release", "place_top", t)
        self.state = "done"


ALIGN_TOLERANCE = 0.008
"""Blue this far (m) or more across from green is first pushed sideways into line."""


def _push_strokes(bench: Workbench) -> list[dict[str, Any]]:
    """How a person joins blue to green: a sideways push to line blue up with green when it
    is off the line (a diagonal push makes a cube slew and turn), then a push along the line
    until blue touches green."""
    blue, green = bench.block_position("blue_block"), bench.block_position("green_block")
    strokes: list[dict[str, Any]] = []
    if abs(blue[1] - green[1]) > ALIGN_TOLERANCE:
        to = [float(blue[0]), float(green[1])]
        strokes.append({"action": "push", "block": "blue_block", "to": to, "duration": 2.5})
    join = [float(green[0] + 2 * layout.BASE_HALF[0]), float(green[1])]
    strokes.append({"action": "push", "block": "blue_block", "to": join, "duration": 4.0})
    return strokes


def _red_top(bench: Workbench) -> FloatArray:
    blue, green = bench.block_position("blue_block"), bench.block_position("green_block")
    return np.asarray((blue[:2] + green[:2]) / 2)


class RemoteHuman(ScriptedHuman):
    """A person at the browser: the hand goes where the last command put it (a drag on the
    live workbench), and the task tree is theirs to use through the tablet page."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._target: FloatArray | None = None
        self._lock = threading.Lock()

    def command(self, position: Sequence[float]) -> None:
        """Move the hand to ``position`` ((x, y) at pointing height, or (x, y, z), m).
        Safe to call from any thread; ``ValueError`` if it is outside the hand's reach."""
        point = [float(v) for v in position]
        if len(point) not in (2, 3) or not all(math.isfinite(v) for v in point):
            raise ValueError(f"a hand command is (x, y) or (x, y, z) in m, got {position!r}")
        if len(point) == 2:
            point.append(POINT_HEIGHT)
        problem = layout.within_hand_bounds(tuple(point))
        if problem is not None:
            raise ValueError(f"the hand cannot go to {point}: {problem}")
        with self._lock:
            self._target = np.array(point)

    def update(self, t: float, robot: ExecutiveView) -> None:
        with self._lock:
            target, self._target = self._target, None
        if target is not None:
            self.bench.set_hand(target)


FIG6_LESSONS = ("locate_blue", "push_blue", "pickup_red", "place_red")
"""The paper's teaching order (Fig. 6)."""


class Student(ScriptedHuman):
    """fig6: watches each lesson's staged demonstrations; once a round has shown every
    keyframe the skill stages (all but its goal), it waits for the arm to be back at rest
    and takes the skill up by gesturing at the skill's goal region until the robot moves
    the lesson on."""

    def __init__(self, *args: Any, plans: Mapping[str, NodePlan], **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.plans = plans
        self._taking: str | None = None
        self._mark = 0
        self._read = 0
        self._seen: dict[str, int] = {}
        self._rested = False

    def update(self, t: float, robot: ExecutiveView) -> None:
        self.update_hand()
        if self.state == "start":
            self.state = "watching"
        if self.state == "watching":
            lesson = self._ready_lesson(robot)
            if lesson is not None:
                self._taking = lesson
                self.after_reaction(t)
                self.state = "about_to"
        elif self.state == "about_to" and self.awake(t) and not self.moving:
            assert self._taking is not None
            centre, height = self.gesture_target(self._taking, goal=True)
            here = self.bench.hand_position()
            unit = (centre - here[:2]) / max(float(np.linalg.norm(centre - here[:2])), 1e-6)
            self._mark = len(robot.events)
            self.event("take_up", self._taking, t, target=[round(float(v), 4) for v in centre])
            self.play(
                [
                    {
                        "action": "reach",
                        "target": [*(centre - unit * GESTURE_AMPLITUDE), height],
                        "duration": 1.0,
                    },
                    {"action": "gesture", "target": [*centre, height], "duration": GESTURE_SECONDS},
                ],
                f"take up {self._taking}",
            )
            self.state = "taking"
        elif self.state == "taking":
            taken = any(
                e["type"] == "complete" and e["node"] == self._taking
                for e in robot.events[self._mark :]
            )
            if taken:
                self.retreat()
                self.state = "watching"
            elif not self.moving:
                self.state = "about_to"

    def _ready_lesson(self, robot: ExecutiveView) -> str | None:
        """The lesson whose full staging the student has seen, with the arm back at rest
        (reading only the robot's events since the last call)."""
        for e in robot.events[self._read :]:
            if e["type"] == "stage":
                self._seen[e["node"]] = max(self._seen.get(e["node"], 0), e["round"])
                self._rested = False
            elif e["type"] == "rested":
                self._rested = True
            elif e["type"] == "complete":
                self._seen.pop(e["node"], None)
        self._read = len(robot.events)
        if not self._rested:
            return None
        for node, seen in self._seen.items():
            if seen >= stage_count(self.plans[node].skill):
                return node
        return None
