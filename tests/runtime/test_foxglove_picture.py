"""The README's picture of the Foxglove 3-D scene, drawn by this test from the scene messages
the bridge sends: every cube, sphere and line of a ``SceneUpdate`` built from a recorded fig5
episode's ``/workbench/state`` and ``/social_force/human`` at one moment, as Foxglove's 3-D
panel places them (the same poses, sizes and colours; Foxglove's own lighting aside).

``COBENCH_WRITE_DOCS=1 .venv/bin/pytest tests/runtime/test_foxglove_picture.py`` writes it to
docs/images/foxglove-scene.png; otherwise it goes to the test's temporary folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from cobench.runtime.foxglove.scene import scene_update
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scene import layout

DOCS_IMAGE = Path(__file__).resolve().parents[2] / "docs" / "images" / "foxglove-scene.png"
MOMENT = 7.0
"""Simulated seconds into fig5: the person reaching across while an arm works."""


def _state_at(path: Path, t: float) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The last ``/workbench/state`` and ``/social_force/human`` at or before ``t``."""
    state: dict[str, Any] | None = None
    force: dict[str, Any] | None = None
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        topics = ["/workbench/state", "/social_force/human"]
        for _, channel, message in reader.iter_messages(topics=topics):
            value = json.loads(message.data)
            if value.get("t", 0.0) > t:
                continue
            if channel.topic == "/workbench/state":
                state = value
            else:
                force = value
    assert state is not None
    return state, force


def decoded(update: Any) -> Any:
    """A ``foxglove.SceneUpdate`` as Foxglove receives it: its protobuf bytes decoded with the
    message's own FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    schema = update.get_schema()
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return cls.FromString(update.encode())


def _quaternion_matrix(q: Any) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _cube_faces(cube: Any) -> list[np.ndarray]:
    half = np.array([cube.size.x, cube.size.y, cube.size.z]) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    p = cube.pose.position
    world = corners * half @ _quaternion_matrix(cube.pose.orientation).T + [p.x, p.y, p.z]
    faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [world[list(face)] for face in faces]


def draw(update: Any, path: Path) -> None:
    """Every primitive of ``update`` in a perspective view over the table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    figure = plt.figure(figsize=(8, 5.2), dpi=110)
    axes = figure.add_subplot(projection="3d", computed_zorder=False)
    for entity in update.entities:
        for cube in entity.cubes:
            c = cube.color
            axes.add_collection3d(
                Poly3DCollection(
                    _cube_faces(cube), facecolor=(c.r, c.g, c.b, c.a), edgecolor=(0, 0, 0, 0.25)
                )
            )
        for line in entity.lines:
            points = np.array([[p.x, p.y, p.z] for p in line.points])
            if len(points):
                c = line.color
                axes.plot(*points.T, color=(c.r, c.g, c.b), linewidth=2.5, zorder=5)
        for sphere in entity.spheres:
            p, c = sphere.pose.position, sphere.color
            area = (sphere.size.x * 300) ** 2  # points^2 at this figure's scale
            axes.scatter([p.x], [p.y], [p.z], s=area, color=(c.r, c.g, c.b), zorder=6)
    width, depth = layout.TABLE_SIZE
    axes.set(
        xlim=(-width / 2, width / 2), ylim=(-depth / 2 - 0.2, depth / 2 + 0.2), zlim=(-0.05, 0.5)
    )
    axes.set_box_aspect((width, depth + 0.4, 0.55))
    axes.view_init(elev=38, azim=-70)
    axes.set_axis_off()
    axes.set_title("/workbench/scene (foxglove.SceneUpdate), fig5 at 7 s", fontsize=10)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)


@pytest.mark.slow
def test_the_scene_is_drawn_as_its_messages_place_it(tmp_path: Path) -> None:
    recording = tmp_path / "fig5.mcap"
    run_scenario(ScenarioConfig("fig5", seed=0, max_time=MOMENT + 0.5), record=recording)
    state, force = _state_at(recording, MOMENT)
    update = decoded(scene_update(state, force, stamp_ns=int(MOMENT * 1e9)))
    ids = [entity.id for entity in update.entities]
    assert ids == ["table", *layout.BLOCK_NAMES, *layout.ARM_NAMES, "hand", "human_force"]
    assert len(update.entities[-1].lines[0].points) > 2  # the person's ellipse is there
    target = DOCS_IMAGE if os.environ.get("COBENCH_WRITE_DOCS") == "1" else tmp_path / "scene.png"
    target.parent.mkdir(parents=True, exist_ok=True)
    draw(update, target)
    import matplotlib.image

    pixels = matplotlib.image.imread(target)[..., :3]
    for entity in ("table", "human_force"):  # the table and the person's ellipse are in it
        primitive = next(e for e in update.entities if e.id == entity)
        c = (primitive.cubes or primitive.lines)[0].color
        close = np.all(np.abs(pixels - [c.r, c.g, c.b]) < 0.08, axis=-1)
        assert close.sum() > 200, entity
