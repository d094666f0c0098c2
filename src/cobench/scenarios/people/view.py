"""What a person at the table perceives: :class:`PersonView`, rebuilt for them every perception
tick.

A simulated person is a stand-in for a real one, so it gets only what a real participant
has: the blocks where they lie, the arms as they are seen moving (link positions and
velocities, how far each gripper is open), their own hand, the public tablet (the task tree's
nodes with their owners and statuses) and the time. Nothing here comes from the robot's
executive, planner or skill models: no events, decisions, intended motions or keyframes. A
person's memory is their own (the :class:`~cobench.scenarios.people.actions.Human` object's
state), built from the views they were given.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _frozen_array(values: Any, shape: tuple[int, ...] | None = None) -> FloatArray:
    array = np.array(values, dtype=np.float64)
    if shape is not None and array.shape != shape:
        raise ValueError(f"expected an array of shape {shape}, got {array.shape}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, slots=True)
class BlockSight:
    """One block as seen: its centre (m, world frame) and orientation (w, x, y, z)."""

    position: FloatArray
    quat: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _frozen_array(self.position, (3,)))
        object.__setattr__(self, "quat", _frozen_array(self.quat, (4,)))


@dataclass(frozen=True, slots=True)
class ArmSight:
    """One robot arm as seen: where its links are and how they move, and its gripper.

    Attributes:
        links: (L, 3) world positions of the arm's moving links, base outwards (the last one
            carries the gripper).
        velocities: (L, 3) their linear velocities (m/s).
        gripper: how far the gripper's fingers are open (m).
    """

    links: FloatArray
    velocities: FloatArray
    gripper: float

    def __post_init__(self) -> None:
        links = _frozen_array(self.links)
        if links.ndim != 2 or links.shape[1] != 3 or links.shape[0] < 1:
            raise ValueError(f"ArmSight.links must be (L, 3) with L >= 1, got {links.shape}")
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "velocities", _frozen_array(self.velocities, links.shape))
        object.__setattr__(self, "gripper", float(self.gripper))

    @property
    def end(self) -> FloatArray:
        """Where the gripper end is (the outermost link)."""
        end: FloatArray = self.links[-1]
        return end

    @property
    def speed(self) -> float:
        """The fastest link's speed (m/s): how much the arm is seen to move."""
        return float(np.linalg.norm(self.velocities, axis=1).max())


@dataclass(frozen=True, slots=True)
class TabletNode:
    """One node of the task as the tablet shows it.

    Attributes:
        id, name, kind: the node's id, label and kind (``skill``, ``sequence``, ``parallel``).
        status: ``available``, ``claimed``, ``active``, ``done`` or ``failed``.
        owner: the agent that holds it, or ``None``.
        role: the role (child of the root) it belongs to; ``None`` for the root.
        preconditions: the nodes that must be done first (the task's published order).
    """

    id: str
    name: str
    kind: str
    status: str
    owner: str | None
    role: str | None
    preconditions: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Tablet:
    """The public tablet: every node of the task with its status and owner, in tree order."""

    nodes: Mapping[str, TabletNode]
    root: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", MappingProxyType(dict(self.nodes)))

    @classmethod
    def from_snapshot(cls, snapshot: Mapping[str, Any]) -> Tablet:
        """The tablet of a task tree snapshot (``{"version", "task", "root"}``)."""
        nodes: dict[str, TabletNode] = {}

        def visit(entry: Mapping[str, Any], role: str | None) -> None:
            nodes[str(entry["id"])] = TabletNode(
                id=str(entry["id"]),
                name=str(entry.get("name", entry["id"])),
                kind=str(entry["kind"]),
                status=str(entry["status"]),
                owner=entry.get("owner"),
                role=role,
                preconditions=tuple(str(p) for p in entry.get("preconditions", ())),
            )
            for child in entry.get("children", ()):
                visit(child, str(child["id"]) if role is None else role)

        root = snapshot["root"]
        visit(root, None)
        return cls(nodes, str(root["id"]))

    def status(self, node: str) -> str:
        """The status of ``node`` (``KeyError`` naming the nodes if unknown)."""
        return self._node(node).status

    def owner(self, node: str) -> str | None:
        """Who holds ``node`` (``None``: nobody)."""
        return self._node(node).owner

    def done(self, node: str) -> bool:
        return self.status(node) == "done"

    @property
    def roles(self) -> tuple[str, ...]:
        """The task's roles (the root's children), in tree order."""
        return tuple(n.id for n in self.nodes.values() if n.role == n.id)

    def steps(self, role: str | None = None) -> tuple[str, ...]:
        """The skill nodes (of ``role``, or of the whole task), in tree order."""
        return tuple(
            n.id
            for n in self.nodes.values()
            if n.kind == "skill" and (role is None or n.role == role)
        )

    def role_of(self, node: str) -> str:
        """The role ``node`` belongs to."""
        role = self._node(node).role
        if role is None:
            raise KeyError(f"{node!r} is the task's root, not part of a role")
        return role

    def _node(self, node: str) -> TabletNode:
        try:
            return self.nodes[node]
        except KeyError:
            raise KeyError(
                f"the tablet has no node {node!r}; it shows {list(self.nodes)}"
            ) from None


@dataclass(frozen=True, slots=True)
class PersonView:
    """Everything a person at the table perceives at one instant.

    Attributes:
        t: the time (s).
        blocks: block name -> where it is.
        arms: arm name -> how it is seen.
        hand: where the person's own hand is (m, world frame).
        holding: the block in the person's hand, or ``None``.
        hand_busy: whether the person's hand is still carrying out their last motion.
        tablet: the public tablet.
    """

    t: float
    blocks: Mapping[str, BlockSight]
    arms: Mapping[str, ArmSight]
    hand: FloatArray
    holding: str | None
    hand_busy: bool
    tablet: Tablet

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "blocks", MappingProxyType(dict(self.blocks)))
        object.__setattr__(self, "arms", MappingProxyType(dict(self.arms)))
        object.__setattr__(self, "hand", _frozen_array(self.hand, (3,)))

    def block(self, name: str) -> FloatArray:
        """Where block ``name`` is (``KeyError`` naming the blocks if unknown)."""
        try:
            return self.blocks[name].position
        except KeyError:
            raise KeyError(f"no block {name!r}; the person sees {list(self.blocks)}") from None
