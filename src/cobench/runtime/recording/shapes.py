"""ROS 2 messages as bus payloads: cobench's values in the JSON form of a ROS message.

Each function returns a JSON-able dict with exactly the fields of its ROS 2 type (Humble's
definitions, and ``cobench_msgs`` in ``cobench/data/msg``), the way ``/hand/position`` is a
``PointStamped``-shaped JSON: the pages and rosbridge clients read them as they are, and the
recorder writes them as their type (:mod:`.rostypes`). Nothing here needs ``rosbags``.

Frames (``/tf``): ``world`` is the table top's centre (docs/design.md §6); its children are
``table``, each arm's ``{arm}_link_0`` (the base; ``{arm}_link_k`` hangs from ``link_{k-1}``,
the fingers ``{arm}_finger_l`` and ``_r`` from ``link_5``), the blocks by name, ``hand`` and
``kinect`` (the camera, MuJoCo's convention: it looks along its ``-z``, ``+y`` up the image).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cobench.planning import Decision
from cobench.runtime.nodes.messages import Time
from cobench.socialforce import Ellipse

WORLD_FRAME = "world"
ELLIPSE_SEGMENTS = 48
"""Straight pieces of the ellipse's outline marker (its first point is repeated to close it)."""
ELLIPSE_MARKER_ID = 0
SAMPLES_MARKER_ID = 1
LINE_STRIP, POINTS = 4, 8
"""``visualization_msgs/msg/Marker`` types."""
ADD, DELETE = 0, 2
"""``visualization_msgs/msg/Marker`` actions."""
LINE_WIDTH = 0.005
"""m: the ellipse's outline."""
POINT_SIZE = 0.012
"""m: the side of a hand sample's square."""
ELLIPSE_COLOR = (1.0, 0.55, 0.1, 0.9)
SAMPLES_COLOR = (0.2, 0.5, 1.0, 0.9)
MARKER_HEIGHT = 0.002
"""m above the table top: the markers lie on it, visible over it."""


def ros_time(t: float) -> dict[str, int]:
    """``builtin_interfaces/msg/Time`` of ``t`` seconds (clipped to >= 0)."""
    stamp = Time.from_seconds(max(0.0, t))
    return {"sec": stamp.sec, "nanosec": stamp.nanosec}


def header(t: float, frame_id: str = "") -> dict[str, Any]:
    """``std_msgs/msg/Header``."""
    return {"stamp": ros_time(t), "frame_id": frame_id}


def _point(values: ArrayLike) -> dict[str, float]:
    x, y, z = (float(v) for v in np.asarray(values, dtype=np.float64).reshape(3))
    return {"x": x, "y": y, "z": z}


def joint_state(
    t: float,
    names: Sequence[str],
    positions: ArrayLike,
    velocities: ArrayLike,
    efforts: ArrayLike,
) -> dict[str, Any]:
    """``sensor_msgs/msg/JointState``: rad, rad/s and N·m (m, m/s and N for sliding joints)."""
    return {
        "header": header(t),
        "name": list(names),
        "position": np.asarray(positions, dtype=np.float64).tolist(),
        "velocity": np.asarray(velocities, dtype=np.float64).tolist(),
        "effort": np.asarray(efforts, dtype=np.float64).tolist(),
    }


def transform(
    t: float, parent: str, child: str, position: ArrayLike, quat_wxyz: ArrayLike
) -> dict[str, Any]:
    """``geometry_msgs/msg/TransformStamped``: ``child``'s frame in ``parent``'s; ``quat_wxyz``
    is MuJoCo's order (w, x, y, z), written in ROS's (x, y, z, w)."""
    w, x, y, z = (float(v) for v in np.asarray(quat_wxyz, dtype=np.float64))
    return {
        "header": header(t, parent),
        "child_frame_id": child,
        "transform": {
            "translation": _point(position),
            "rotation": {"x": x, "y": y, "z": z, "w": w},
        },
    }


def tf_message(transforms: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """``tf2_msgs/msg/TFMessage``."""
    return {"transforms": [dict(item) for item in transforms]}


def marker(
    t: float,
    namespace: str,
    marker_id: int,
    kind: int,
    points: Sequence[Sequence[float]],
    scale: Sequence[float],
    color: Sequence[float],
    action: int = ADD,
) -> dict[str, Any]:
    """``visualization_msgs/msg/Marker`` in the world frame, identity pose, ``points`` (m)."""
    r, g, b, a = (float(v) for v in color)
    return {
        "header": header(t, WORLD_FRAME),
        "ns": namespace,
        "id": marker_id,
        "type": kind,
        "action": action,
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "scale": _point(scale),
        "color": {"r": r, "g": g, "b": b, "a": a},
        "lifetime": {"sec": 0, "nanosec": 0},
        "frame_locked": False,
        "points": [_point(p) for p in points],
        "colors": [],
        "texture_resource": "",
        "texture": {"header": header(0.0), "format": "", "data": []},
        "uv_coordinates": [],
        "text": "",
        "mesh_resource": "",
        "mesh_file": {"filename": "", "data": []},
        "mesh_use_embedded_materials": False,
    }


def ellipse_outline(ellipse: Ellipse, segments: int = ELLIPSE_SEGMENTS) -> list[list[float]]:
    """``segments + 1`` points (x, y, z) around the ellipse's boundary in the plane of its two
    largest axes, the first repeated last; a 2-D ellipse lies ``MARKER_HEIGHT`` over the table."""
    angles = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    angles[-1] = 0.0  # closed exactly
    columns = ellipse.rotation[:, :2] * ellipse.axes[:2]
    outline = ellipse.center + np.stack([np.cos(angles), np.sin(angles)], axis=1) @ columns.T
    if ellipse.dims == 2:
        outline = np.column_stack([outline, np.full(len(outline), MARKER_HEIGHT)])
    return [[float(v) for v in row[:3]] for row in outline]


def force_markers(
    t: float, agent: str, ellipse: Ellipse | None, samples: Sequence[Sequence[float]]
) -> dict[str, Any]:
    """``visualization_msgs/msg/MarkerArray`` of one agent's social force: the ellipse's
    outline (a ``LINE_STRIP``, deleted while there is no ellipse) and the hand samples of the
    window (``POINTS``; ``samples`` are ``[t, x, y]`` or ``[t, x, y, z]``)."""
    namespace = f"social_force/{agent}"
    outline = [] if ellipse is None else ellipse_outline(ellipse)
    points = [
        [float(s[1]), float(s[2]), float(s[3]) if len(s) > 3 else MARKER_HEIGHT] for s in samples
    ]
    width = (LINE_WIDTH, 0.0, 0.0)
    size = (POINT_SIZE, POINT_SIZE, 0.0)
    action = DELETE if ellipse is None else ADD
    return {
        "markers": [
            marker(t, namespace, ELLIPSE_MARKER_ID, LINE_STRIP, outline, width, ELLIPSE_COLOR,
                   action),
            marker(t, namespace, SAMPLES_MARKER_ID, POINTS, points, size, SAMPLES_COLOR),
        ]
    }  # fmt: skip


def ellipse_message(t: float, agent: str, ellipse: Ellipse | None) -> dict[str, Any]:
    """``cobench_msgs/msg/Ellipse`` of ``agent`` at ``t`` (``valid`` false without one)."""
    if ellipse is None:
        empty: list[float] = []
        vectors = {"center": empty, "axes": empty, "rotation": empty, "mean": empty}
        return {
            "header": header(t, WORLD_FRAME), "agent": agent, "valid": False, "dims": 0,
            **vectors, "latest": empty, "falloff": "", "magnitude": 0.0,
        }  # fmt: skip
    return {
        "header": header(t, WORLD_FRAME),
        "agent": agent,
        "valid": True,
        "dims": ellipse.dims,
        "center": ellipse.center.tolist(),
        "axes": ellipse.axes.tolist(),
        "rotation": ellipse.rotation.reshape(-1).tolist(),
        "mean": ellipse.mean.tolist(),
        "latest": ellipse.latest.tolist(),
        "falloff": ellipse.falloff,
        "magnitude": ellipse.magnitude,
    }


def decision_message(decision: Decision) -> dict[str, Any]:
    """``cobench_msgs/msg/Decision`` of ``decision`` (stamped with its observation's time)."""
    thresholds = decision.thresholds
    return {
        "header": header(decision.t),
        "agent": decision.agent,
        "mode": decision.mode.value,
        "action": decision.action.value,
        "role": decision.role or "",
        "skill": decision.skill or "",
        "reason": decision.reason,
        "scores": [
            {
                "role": score.role,
                "skills": [
                    {"skill": skill, "keyframe_forces": [float(f) for f in forces]}
                    for skill, forces in zip(score.skills, score.keyframe_forces, strict=True)
                ],
                "score": float(score.score),
                "desirability": float(score.desirability),
            }
            for score in decision.scores.values()
        ],
        "threshold_names": list(thresholds),
        "threshold_values": [float(v) for v in thresholds.values()],
        "aggregation": decision.params.aggregation,
        "lookahead": int(decision.params.lookahead),
    }


def task_tree_message(t: float, snapshot: Mapping[str, Any]) -> dict[str, Any]:
    """``cobench_msgs/msg/TaskTree`` of a task tree snapshot (``{"version", "task", "root"}``):
    its nodes root first, depth-first in tree order."""
    nodes: list[dict[str, Any]] = []

    def visit(node: Mapping[str, Any], parent: str) -> None:
        children = list(node.get("children", ()))
        nodes.append(
            {
                "id": node["id"],
                "name": node.get("name", ""),
                "kind": node.get("kind", ""),
                "skill": node.get("skill") or "",
                "status": node.get("status", ""),
                "owner": node.get("owner") or "",
                "preconditions": list(node.get("preconditions", ())),
                "parent": parent,
                "children": [child["id"] for child in children],
            }
        )
        for child in children:
            visit(child, node["id"])

    visit(snapshot["root"], "")
    return {
        "header": header(t),
        "version": snapshot["version"],
        "task": snapshot["task"],
        "nodes": nodes,
    }
