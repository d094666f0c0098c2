"""The workbench as a Foxglove 3-D scene: the table, both arms, the blocks, the hand and the
human's social force ellipse, as ``foxglove.SceneUpdate`` entities in the ``world`` frame.

Built from what the pages draw (``/workbench/state`` and ``/social_force/human``, see
docs/web.md), so the scene shows what a person at the table sees, nothing of the robot's plans.
The table top is the plane z = 0 (the ellipse lies just above it, as its marker does); each
entity keeps its id from update to update, so Foxglove replaces it rather than piling copies up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cobench.runtime.codec import MessageError
from cobench.runtime.foxglove._sdk import sdk
from cobench.runtime.recording.shapes import ellipse_outline
from cobench.scene import layout
from cobench.socialforce import Ellipse

FRAME = "world"
"""The frame every entity is drawn in (the table's centre, z up)."""

_TABLE_RGBA = (0.55, 0.42, 0.3, 1.0)
_ARM_RGBA = (0.95, 0.55, 0.1, 1.0)
_ELLIPSE_RGBA = (0.9, 0.1, 0.6, 1.0)
_BLOCK_RGBA = {block.name: block.rgba for block in layout.BLOCKS}
_BLOCK_SIZE = {block.name: tuple(2 * h for h in block.half_size) for block in layout.BLOCKS}


def _vector(value: Any, size: int, what: str) -> list[float]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != size:
        raise MessageError(f"{what} must be a list of {size} numbers, got {value!r}")
    numbers = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
            raise MessageError(f"{what} must be a list of {size} finite numbers, got {value!r}")
        numbers.append(float(item))
    return numbers


def _field(state: Mapping[str, Any], key: str, what: str) -> Any:
    if not isinstance(state, Mapping) or key not in state:
        raise MessageError(f"{what} has no {key!r}")
    return state[key]


def _outline(force: Mapping[str, Any] | None) -> list[list[float]]:
    """The outline of the ellipse of a ``/social_force/<agent>`` message (none: no points)."""
    data = None if force is None else force.get("ellipse")
    if data is None:
        return []
    if not isinstance(data, dict):
        raise MessageError(f"the force's ellipse must be an object, got {data!r}")
    try:
        ellipse = Ellipse.from_dict(data)
    except (ValueError, TypeError) as error:
        raise MessageError(f"the force's ellipse does not fit: {error}") from None
    return ellipse_outline(ellipse)


def scene_update(state: Mapping[str, Any], force: Mapping[str, Any] | None, stamp_ns: int) -> Any:
    """The scene now: a ``SceneUpdate`` from a ``/workbench/state`` message and the latest
    ``/social_force/human`` message (None: no ellipse drawn). ``MessageError`` if either
    does not have the fields it draws."""
    m = sdk().messages
    stamp = m.Timestamp(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)

    def color(rgba: Sequence[float]) -> Any:
        return m.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])

    def pose(position: Sequence[float], quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> Any:
        w, x, y, z = quat  # MuJoCo's order
        return m.Pose(
            position=m.Vector3(x=position[0], y=position[1], z=position[2]),
            orientation=m.Quaternion(x=x, y=y, z=z, w=w),
        )

    def entity(name: str, **primitives: Any) -> Any:
        return m.SceneEntity(timestamp=stamp, frame_id=FRAME, id=name, **primitives)

    def strip(points: Sequence[Sequence[float]], thickness: float, rgba: Sequence[float]) -> Any:
        return m.LinePrimitive(
            type=m.LinePrimitiveLineType.LineStrip,
            thickness=thickness,
            points=[m.Point3(x=p[0], y=p[1], z=p[2]) for p in points],
            color=color(rgba),
        )

    def ball(position: Sequence[float], diameter: float, rgba: Sequence[float]) -> Any:
        size = m.Vector3(x=diameter, y=diameter, z=diameter)
        return m.SpherePrimitive(pose=pose(position), size=size, color=color(rgba))

    width, depth = layout.TABLE_SIZE
    thickness = layout.TABLE_THICKNESS
    entities = [
        entity(
            "table",
            cubes=[
                m.CubePrimitive(
                    pose=pose((0.0, 0.0, -thickness / 2)),
                    size=m.Vector3(x=width, y=depth, z=thickness),
                    color=color(_TABLE_RGBA),
                )
            ],
        )
    ]
    blocks = _field(state, "blocks", "the workbench state")
    for name in layout.BLOCK_NAMES:
        block = _field(blocks, name, "the workbench state's blocks")
        position = _vector(_field(block, "position", name), 3, f"{name}'s position")
        quat = _vector(_field(block, "quat", name), 4, f"{name}'s quat")
        sx, sy, sz = _BLOCK_SIZE[name]
        entities.append(
            entity(
                name,
                cubes=[
                    m.CubePrimitive(
                        pose=pose(position, quat),
                        size=m.Vector3(x=sx, y=sy, z=sz),
                        color=color(_BLOCK_RGBA[name]),
                    )
                ],
            )
        )
    arms = _field(state, "arms", "the workbench state")
    for name in layout.ARM_NAMES:
        arm = _field(arms, name, "the workbench state's arms")
        links = _field(arm, "links", name)
        if not isinstance(links, Sequence) or isinstance(links, str):
            raise MessageError(f"{name}'s links must be a list of points, got {links!r}")
        chain = [_vector(link, 3, f"a link of {name}") for link in links]
        chain.append(_vector(_field(arm, "tcp", name), 3, f"{name}'s tcp"))
        entities.append(
            entity(
                name,
                lines=[strip(chain, 0.03, _ARM_RGBA)],
                spheres=[ball(p, 0.04, _ARM_RGBA) for p in chain],
            )
        )
    hand = _vector(_field(state, "hand", "the workbench state"), 3, "the hand")
    entities.append(entity("hand", spheres=[ball(hand, 2 * layout.HAND_RADIUS, layout.GLOVE_RGBA)]))
    entities.append(entity("human_force", lines=[strip(_outline(force), 0.01, _ELLIPSE_RGBA)]))
    return m.SceneUpdate(entities=entities)
