"""The authors' lab skill format: ``.skill`` JSON files of the Social Hierarchical Learning
system (hayesbh/SHLLeapMotion, docs/design.md §4).

A lab file names its features in ``SensorList`` (``GLaDOS_joint_1`` … ``GLaDOS_joint_5``,
``GLaDOS_gripper_finger_joint_l``/``_r``: youBot joints in the zero-at-mechanical-stop
convention, finger openings in metres) and holds a ``StateGraph`` whose ``InternalStates``
are the keyframes: ``Hash`` (the state id), ``RobotVector`` (sensor → value) and
``Transitions`` (``Action`` with ``Targets``, each a ``Target`` id and a ``Frequency``).

Import maps each lab prefix to one of our arms (``GLaDOS`` → ``left_arm`` by default, so
``GLaDOS_joint_3`` becomes ``left_arm_joint_3`` and ``GLaDOS_gripper_finger_joint_l``
becomes ``left_arm_finger_l``). Goal states are ``TrainedGoalStates`` then ``GoalStates``.
Everything the model has no field for (``TrainingData``, ``Metadata``, per-state
``RewardLayers``, the key order, …) is kept under ``extras["shl"]`` of the skill and of
each state, so that export gives back the file's JSON document: ``json.load`` of the export
equals ``json.load`` of the original (for the lab's 26 files, byte for byte).

End-effector positions are computed by forward kinematics of our youBot model where a state
has all five joints of an arm, in the world frame of our workbench (that arm's base pose from
``cobench.scene.layout``); pass ``bases`` for other placements (an identity pose gives
base-frame positions). The lab's own arm stood elsewhere, so these are where the TCP would be
if the skill played on our arm, not where it was in the lab.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from cobench.robot.kinematics import tcp_position
from cobench.skills._io import Reader, read_json, write_text_atomic
from cobench.skills.model import (
    Skill,
    SkillError,
    SkillState,
    Transition,
    finger_feature,
    joint_feature,
)

__all__ = [
    "DEFAULT_PREFIX_MAP",
    "EXTRAS_KEY",
    "SUFFIX",
    "check_prefix_map",
    "dumps_shl",
    "export_shl",
    "feature_to_sensor",
    "import_shl",
    "parse_shl",
    "sensor_to_feature",
    "shl_document",
    "workbench_bases",
]

DEFAULT_PREFIX_MAP: Mapping[str, str] = MappingProxyType({"GLaDOS": "left_arm"})
"""Lab sensor prefix → our arm: the lab's arm "GLaDOS" plays as our left arm."""

EXTRAS_KEY = "shl"
"""The key under which skills and states keep the lab fields the model has no place for."""

SUFFIX = ".skill"

_JOINTS = range(1, 6)
_FINGERS = ("l", "r")
_LAB_FINGER = "gripper_finger_joint_"

_TOP_KEYS = (
    "name",
    "TrainingData",
    "SensorList",
    "RequiredToolsList",
    "SkillTags",
    "RequiredObjectList",
    "ProhibitedObjectList",
    "Preconditions",
    "Postconditions",
    "Metadata",
    "StateGraph",
)
_TOP_MODEL = ("name", "SensorList", "Preconditions", "Postconditions", "StateGraph")
_TOP_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {
        "TrainingData": {
            "Trials": 0,
            "DurationApproximation": [],
            "AnticipatedDuration": 0,
            "AnticipatedDurationStddev": 0,
        },
        "RequiredToolsList": [],
        "SkillTags": [],
        "RequiredObjectList": [],
        "ProhibitedObjectList": [],
        "Metadata": {},
    }
)
_GRAPH_KEYS = (
    "InitiateStates",
    "GoalStates",
    "TrainedGoalStates",
    "NearbyThresholds",
    "InternalStates",
)
_GOAL_LISTS = ("TrainedGoalStates", "GoalStates")
_GRAPH_MODEL = ("InitiateStates", *_GOAL_LISTS, "InternalStates")
_GRAPH_DEFAULTS: Mapping[str, Any] = MappingProxyType({"NearbyThresholds": {}})
_STATE_KEYS = (
    "Hash",
    "RobotVector",
    "ObjectVector",
    "RewardLayers",
    "IncomingStates",
    "Transitions",
)
_STATE_MODEL = ("Hash", "RobotVector", "Transitions")
_STATE_DEFAULTS: Mapping[str, Any] = MappingProxyType({"ObjectVector": [], "RewardLayers": []})


# --- sensor names ---------------------------------------------------------------------------


def check_prefix_map(prefix_map: Mapping[str, str] | None) -> dict[str, str]:
    """``prefix_map`` (lab prefix → arm) checked; the default for ``None``.

    ``SkillError`` if it is empty, has a non-string or empty entry, or maps two prefixes to
    one arm (export could not tell them apart).
    """
    if prefix_map is None:
        return dict(DEFAULT_PREFIX_MAP)
    example = dict(DEFAULT_PREFIX_MAP)
    if not isinstance(prefix_map, Mapping) or not prefix_map:
        raise SkillError(
            f"a prefix map must be a non-empty mapping lab prefix → arm such as {example}, "
            f"got {prefix_map!r}"
        )
    checked: dict[str, str] = {}
    prefix_of: dict[str, str] = {}
    for prefix, arm in prefix_map.items():
        if not (isinstance(prefix, str) and prefix and isinstance(arm, str) and arm):
            raise SkillError(
                f"prefix map entry {prefix!r}: {arm!r}: expected non-empty strings, like {example}"
            )
        if arm in prefix_of:
            raise SkillError(
                f"prefix map {dict(prefix_map)}: {prefix_of[arm]!r} and {prefix!r} both map to "
                f"arm {arm!r}; each arm needs its own lab prefix"
            )
        prefix_of[arm] = prefix
        checked[prefix] = arm
    return checked


def _lab_suffix_feature(suffix: str, arm: str) -> str | None:
    for k in _JOINTS:
        if suffix == f"joint_{k}":
            return joint_feature(arm, k)
    for side in _FINGERS:
        if suffix == _LAB_FINGER + side:
            return finger_feature(arm, side)
    return None


def _map_sensor(sensor: str, prefix_map: Mapping[str, str]) -> tuple[str, str] | None:
    """``(arm, feature)`` of a lab sensor name, or None if no prefix and suffix fit."""
    for prefix, arm in prefix_map.items():
        if sensor.startswith(prefix + "_"):
            feature = _lab_suffix_feature(sensor[len(prefix) + 1 :], arm)
            if feature is not None:
                return arm, feature
    return None


def _unknown_sensor(sensor: str, prefix_map: Mapping[str, str]) -> str:
    return (
        f"unknown sensor {sensor!r}: expected P_joint_1 … P_joint_5 or "
        f"P_gripper_finger_joint_l/r with P one of {list(prefix_map)} (prefix map {prefix_map})"
    )


def sensor_to_feature(sensor: str, prefix_map: Mapping[str, str] | None = None) -> str:
    """Our feature name of a lab sensor: ``GLaDOS_joint_2`` → ``left_arm_joint_2``."""
    checked = check_prefix_map(prefix_map)
    mapped = _map_sensor(sensor, checked)
    if mapped is None:
        raise SkillError(_unknown_sensor(sensor, checked))
    return mapped[1]


def _map_feature(feature: str, prefix_map: Mapping[str, str]) -> str | None:
    for prefix, arm in prefix_map.items():
        for k in _JOINTS:
            if feature == joint_feature(arm, k):
                return f"{prefix}_joint_{k}"
        for side in _FINGERS:
            if feature == finger_feature(arm, side):
                return f"{prefix}_{_LAB_FINGER}{side}"
    return None


def feature_to_sensor(feature: str, prefix_map: Mapping[str, str] | None = None) -> str:
    """The lab sensor name of one of our features: ``left_arm_finger_r`` →
    ``GLaDOS_gripper_finger_joint_r``. ``SkillError`` for features the lab had no sensor for
    (e.g. object-relative ones)."""
    checked = check_prefix_map(prefix_map)
    sensor = _map_feature(feature, checked)
    if sensor is None:
        arms = list(checked.values())
        raise SkillError(
            f"feature {feature!r} has no lab sensor name: the lab format holds only "
            f"A_joint_1 … A_joint_5 and A_finger_l/r with A one of {arms} (prefix map {checked})"
        )
    return sensor


# --- forward kinematics ---------------------------------------------------------------------


def workbench_bases() -> dict[str, npt.NDArray[np.float64]]:
    """World poses (4x4) of our arms' ``link_0`` on the workbench (docs/design.md §6)."""
    from cobench.scene import layout  # pure numbers; no simulator is loaded

    return {arm: np.asarray(layout.arm_base_pose(arm)) for arm in layout.ARM_NAMES}


def _end_effector_function(
    features: list[tuple[str, str]], bases: Mapping[str, npt.ArrayLike] | None
) -> Callable[[Mapping[str, float]], tuple[float, float, float] | None]:
    """TCP position from a state's values, for the first arm (in feature order) whose five
    joints are all features; None for states without them, or if no arm has them all."""
    names = {feature for _, feature in features}
    arms = [
        arm
        for arm in dict.fromkeys(arm for arm, _ in features)
        if all(joint_feature(arm, k) in names for k in _JOINTS)
    ]
    poses = workbench_bases() if bases is None else bases
    if not arms or arms[0] not in poses:
        return lambda values: None
    arm, base = arms[0], poses[arms[0]]
    joints = [joint_feature(arm, k) for k in _JOINTS]

    def position(values: Mapping[str, float]) -> tuple[float, float, float] | None:
        if not all(j in values for j in joints):
            return None
        x, y, z = tcp_position([values[j] for j in joints], base=base)
        return (float(x), float(y), float(z))

    return position


# --- import ---------------------------------------------------------------------------------


def _parse_state(
    reader: Reader,
    raw: dict[str, Any],
    where: str,
    sensor_features: Mapping[str, str],
    known: Callable[[str], bool],
) -> tuple[str, dict[str, float], list[Transition], dict[str, Any]]:
    """One ``InternalStates`` entry: its id, values, outgoing edges and lab extras."""
    sid: str = raw["Hash"]
    robot = reader.object(reader.field(raw, "RobotVector", where), f"{where}.RobotVector")
    values: dict[str, float] = {}
    for sensor, value in robot.items():
        at = f"{where}.RobotVector.{sensor}"
        if sensor not in sensor_features:
            reader.fail(at, f"sensor {sensor!r} is not in SensorList {list(sensor_features)}")
        values[sensor_features[sensor]] = reader.number(value, at)
    edges: list[Transition] = []
    groups: list[list[Any]] = []
    raw_groups = reader.array(reader.field(raw, "Transitions", where), f"{where}.Transitions")
    for g, raw_group in enumerate(raw_groups):
        at = f"{where}.Transitions[{g}]"
        group = reader.object(raw_group, at)
        reader.only(group, ("Action", "Targets"), at)
        action = reader.string(reader.field(group, "Action", at), f"{at}.Action")
        targets = reader.array(reader.field(group, "Targets", at), f"{at}.Targets")
        for t, raw_target in enumerate(targets):
            tat = f"{at}.Targets[{t}]"
            target = reader.object(raw_target, tat)
            reader.only(target, ("Target", "Frequency"), tat)
            tid = reader.string(reader.field(target, "Target", tat), f"{tat}.Target")
            if not known(tid):
                reader.fail(f"{tat}.Target", f"unknown state {tid!r}")
            count = reader.number(
                reader.field(target, "Frequency", tat), f"{tat}.Frequency", minimum=0.0
            )
            edges.append(Transition(sid, tid, count, action))
        groups.append([action, len(targets)])
    if "IncomingStates" in raw:
        reader.ids(raw["IncomingStates"], f"{where}.IncomingStates", known)
    extras = {
        "keys": list(raw),
        "fields": copy.deepcopy({k: v for k, v in raw.items() if k not in _STATE_MODEL}),
        "transition_groups": groups,
    }
    return sid, values, edges, extras


def parse_shl(
    document: Any,
    source: str = "<skill>",
    prefix_map: Mapping[str, str] | None = None,
    *,
    bases: Mapping[str, npt.ArrayLike] | None = None,
) -> Skill:
    """The skill in a parsed lab document (pure; ``document`` is not changed or kept).

    Args:
        document: the ``json.load`` of a ``.skill`` file.
        source: the file's name, for error messages.
        prefix_map: lab prefix → our arm (default ``{"GLaDOS": "left_arm"}``).
        bases: world poses (4x4) of the arms' bases for the end-effector positions (default
            our workbench's; an arm missing here gets no positions).

    Raises:
        SkillError: naming ``source`` and the field, e.g. ``LeftPickup.skill:
            StateGraph.InternalStates[2].Transitions[0].Targets[0].Target: unknown state 'x'``.
    """
    checked = check_prefix_map(prefix_map)
    reader = Reader(source)
    top = reader.object(document, "the document")
    name = reader.string(reader.field(top, "name", ""), "name")

    mapped: list[tuple[str, str]] = []
    sensor_features: dict[str, str] = {}
    sensors = reader.array(reader.field(top, "SensorList", ""), "SensorList")
    for k, raw_sensor in enumerate(sensors):
        at = f"SensorList[{k}]"
        sensor = reader.string(raw_sensor, at)
        if sensor in sensor_features:
            reader.fail(at, f"sensor {sensor!r} is listed twice")
        found = _map_sensor(sensor, checked)
        if found is None:
            reader.fail(at, _unknown_sensor(sensor, checked))
        mapped.append(found)
        sensor_features[sensor] = found[1]

    preconditions = reader.array(top.get("Preconditions", []), "Preconditions")
    postconditions = reader.array(top.get("Postconditions", []), "Postconditions")

    graph = reader.object(reader.field(top, "StateGraph", ""), "StateGraph")
    raw_states = reader.array(
        reader.field(graph, "InternalStates", "StateGraph"), "StateGraph.InternalStates"
    )
    index: dict[str, int] = {}
    for k, raw_state in enumerate(raw_states):
        at = f"StateGraph.InternalStates[{k}]"
        state_obj = reader.object(raw_state, at)
        sid = reader.string(reader.field(state_obj, "Hash", at), f"{at}.Hash")
        if sid in index:
            reader.fail(
                f"{at}.Hash",
                f"duplicate state {sid!r} (also StateGraph.InternalStates[{index[sid]}].Hash)",
            )
        index[sid] = k
    known = index.__contains__

    position = _end_effector_function(mapped, bases)
    states: list[SkillState] = []
    transitions: list[Transition] = []
    for k, raw_state in enumerate(raw_states):
        sid, values, edges, state_extras = _parse_state(
            reader, raw_state, f"StateGraph.InternalStates[{k}]", sensor_features, known
        )
        states.append(SkillState(sid, values, position(values), {EXTRAS_KEY: state_extras}))
        transitions.extend(edges)

    initiate = reader.ids(
        reader.field(graph, "InitiateStates", "StateGraph"), "StateGraph.InitiateStates", known
    )
    goal_lists = {
        key: reader.ids(graph[key], f"StateGraph.{key}", known)
        for key in _GOAL_LISTS
        if key in graph
    }
    goals = dict.fromkeys(itertools.chain.from_iterable(goal_lists[k] for k in goal_lists))

    extras = {
        "prefix_map": checked,
        "keys": list(top),
        "fields": copy.deepcopy({k: v for k, v in top.items() if k not in _TOP_MODEL}),
        "state_graph_keys": list(graph),
        "state_graph_fields": copy.deepcopy(
            {k: v for k, v in graph.items() if k not in _GRAPH_MODEL}
        ),
        "goal_lists": copy.deepcopy(goal_lists),
    }
    try:
        return Skill(
            name=name,
            features=tuple(feature for _, feature in mapped),
            states={state.id: state for state in states},
            transitions=tuple(transitions),
            initiate_states=tuple(initiate),
            goal_states=tuple(goals),
            preconditions=tuple(copy.deepcopy(preconditions)),
            postconditions=tuple(copy.deepcopy(postconditions)),
            extras={EXTRAS_KEY: extras},
        )
    except SkillError as error:
        raise SkillError(f"{source}: {error}") from None


def import_shl(
    path: str | os.PathLike[str],
    prefix_map: Mapping[str, str] | None = None,
    *,
    bases: Mapping[str, npt.ArrayLike] | None = None,
) -> Skill:
    """The skill in the lab file ``path`` (see :func:`parse_shl`).

    Raises:
        OSError: the file cannot be read (``FileNotFoundError`` if it does not exist).
        SkillError: the file is not a valid lab skill; the message names it and the field.
    """
    document, source = read_json(path)
    return parse_shl(document, source, prefix_map, bases=bases)


# --- export ---------------------------------------------------------------------------------


def _lab_number(value: float) -> int | float:
    """The lab writes integral numbers without a fraction (``"Frequency": 1``, ``0``)."""
    if isinstance(value, float) and value.is_integer() and abs(value) <= 2.0**53:
        return int(value)
    return value


def _ordered(recorded: Any, standard: tuple[str, ...], values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` with keys in the recorded order, then the standard order, then the rest."""
    order = [k for k in recorded if isinstance(k, str)] if isinstance(recorded, list) else []
    out: dict[str, Any] = {}
    for key in itertools.chain(order, standard, values):
        if key in values and key not in out:
            out[key] = values[key]
    return out


def _lab_extras(extras: Mapping[str, Any]) -> dict[str, Any]:
    found = extras.get(EXTRAS_KEY)
    return dict(found) if isinstance(found, Mapping) else {}


def _fields(lab: Mapping[str, Any], key: str, defaults: Mapping[str, Any]) -> dict[str, Any]:
    found = lab.get(key)
    chosen = found if isinstance(found, Mapping) else defaults
    return copy.deepcopy(dict(chosen))


def _emits(lab: Mapping[str, Any], key: str, keys_field: str = "keys") -> bool:
    """Whether an optional lab field goes into the export: it was in the imported file, or
    the skill was not imported from one (then every standard field is written)."""
    recorded = lab.get(keys_field)
    return not isinstance(recorded, list) or key in recorded


def _transition_groups(edges: list[Transition], hint: Any) -> list[dict[str, Any]]:
    """The lab's ``Transitions`` of one state: edges grouped by action.

    The imported grouping is reused while it still fits the edges (same count, each group
    one action); otherwise consecutive edges with the same action form a group.
    """
    chunks: list[tuple[str, list[Transition]]] | None = None
    if isinstance(hint, list) and all(
        isinstance(h, list) and len(h) == 2 and isinstance(h[0], str) and isinstance(h[1], int)
        for h in hint
    ):
        sizes = [h[1] for h in hint]
        if sum(sizes) == len(edges) and all(s >= 0 for s in sizes):
            starts = [0, *itertools.accumulate(sizes)]
            chunks = [(h[0], edges[a:b]) for h, a, b in zip(hint, starts, starts[1:], strict=False)]
            if any(e.action != action for action, chunk in chunks for e in chunk):
                chunks = None
    if chunks is None:
        chunks = [(a, list(run)) for a, run in itertools.groupby(edges, key=lambda e: e.action)]
    return [
        {
            "Action": action,
            "Targets": [{"Target": e.target, "Frequency": _lab_number(e.count)} for e in chunk],
        }
        for action, chunk in chunks
    ]


def _state_document(
    state: SkillState,
    edges: list[Transition],
    incoming: list[str],
    sensors: Mapping[str, str],
) -> dict[str, Any]:
    lab = _lab_extras(state.extras)
    fields = _fields(lab, "fields", _STATE_DEFAULTS)
    values: dict[str, Any] = {
        "Hash": state.id,
        "RobotVector": {sensors[f]: _lab_number(v) for f, v in state.values.items()},
        "Transitions": _transition_groups(edges, lab.get("transition_groups")),
    }
    if _emits(lab, "IncomingStates"):
        recorded = fields.get("IncomingStates")
        keep = isinstance(recorded, list) and set(recorded) == set(incoming)
        values["IncomingStates"] = recorded if keep else incoming
    return _ordered(lab.get("keys"), _STATE_KEYS, {**fields, **values})


def _goal_lists(skill: Skill, lab: Mapping[str, Any]) -> dict[str, list[str]]:
    """``TrainedGoalStates`` and ``GoalStates``: as imported while the goals are the same;
    goals added since go to ``TrainedGoalStates``, removed ones leave."""
    goals = list(dict.fromkeys(skill.goal_states))
    recorded = lab.get("goal_lists")
    if not isinstance(recorded, Mapping) or not all(
        k in _GOAL_LISTS and isinstance(v, list) for k, v in recorded.items()
    ):
        return {"GoalStates": [], "TrainedGoalStates": goals}
    lists = {k: [g for g in v if g in goals] for k, v in recorded.items()}
    placed = set(itertools.chain.from_iterable(lists.values()))
    missing = [g for g in goals if g not in placed]
    if missing:
        lists.setdefault("TrainedGoalStates", []).extend(missing)
    return lists


def shl_document(skill: Skill, prefix_map: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The lab JSON document of ``skill`` (pure).

    ``prefix_map`` defaults to the one the skill was imported with, else ``{"GLaDOS":
    "left_arm"}``. ``SkillError`` if a feature has no lab sensor name or the skill measures
    features from a reference object (the lab format has neither).
    """
    lab = _lab_extras(skill.extras)
    if prefix_map is None and isinstance(lab.get("prefix_map"), Mapping):
        prefix_map = lab["prefix_map"]
    checked = check_prefix_map(prefix_map)
    if skill.reference is not None:
        raise SkillError(
            f"skill {skill.name!r}: the lab format cannot hold a reference object "
            f"({skill.reference!r})"
        )
    sensors: dict[str, str] = {}
    for feature in skill.features:
        try:
            sensors[feature] = feature_to_sensor(feature, checked)
        except SkillError as error:
            raise SkillError(f"skill {skill.name!r}: {error}") from None

    leaving: dict[str, list[Transition]] = {sid: [] for sid in skill.states}
    arriving: dict[str, dict[str, None]] = {sid: {} for sid in skill.states}
    for edge in skill.transitions:
        leaving[edge.source].append(edge)
        arriving[edge.target][edge.source] = None
    internal = [
        _state_document(state, leaving[sid], list(arriving[sid]), sensors)
        for sid, state in skill.states.items()
    ]
    graph_values: dict[str, Any] = {
        "InitiateStates": list(skill.initiate_states),
        **_goal_lists(skill, lab),
        "InternalStates": internal,
    }
    graph_fields = _fields(lab, "state_graph_fields", _GRAPH_DEFAULTS)
    graph = _ordered(lab.get("state_graph_keys"), _GRAPH_KEYS, {**graph_fields, **graph_values})

    top_values: dict[str, Any] = {
        "name": skill.name,
        "SensorList": [sensors[f] for f in skill.features],
        "StateGraph": graph,
    }
    for key, conditions in (
        ("Preconditions", skill.preconditions),
        ("Postconditions", skill.postconditions),
    ):
        if conditions or _emits(lab, key):
            top_values[key] = copy.deepcopy(list(conditions))
    top_fields = _fields(lab, "fields", _TOP_DEFAULTS)
    return _ordered(lab.get("keys"), _TOP_KEYS, {**top_fields, **top_values})


def dumps_shl(skill: Skill, prefix_map: Mapping[str, str] | None = None) -> str:
    """The lab file's text: the document indented by 4, no final newline, as the lab wrote."""
    return json.dumps(shl_document(skill, prefix_map), indent=4)


def export_shl(
    skill: Skill, path: str | os.PathLike[str], prefix_map: Mapping[str, str] | None = None
) -> Path:
    """Write ``skill`` as a lab ``.skill`` file at ``path`` (atomically); the path written.

    See :func:`shl_document` for ``prefix_map`` and the errors.
    """
    return write_text_atomic(path, dumps_shl(skill, prefix_map))
