"""A fake camera for tests: synthetic overhead clouds of the table, the blocks and a glove.

No rendering: the scene is sampled on a grid as an overhead camera would see it (top faces
only, a glove's upper half-ellipsoid), with seeded depth noise. Enough to exercise every
branch of the tracker without the simulator; the simulator's clouds test it for real.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.perception.cloud import PointCloud
from cobench.perception.params import TABLE_SIZE

FloatArray = NDArray[np.float64]

GLOVE_RGB = (242, 217, 26)
"""The glove's colour (``cobench.scene.layout.GLOVE_RGBA`` as bytes), shaded per point."""

TABLE_RGB = (184, 153, 115)

GLOVE_HALF = (0.04, 0.032, 0.018)
"""The glove's semi-axes (m), as in the simulator."""


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned box on the table: centre (x, y), half sizes and colour."""

    center: tuple[float, float]
    half: tuple[float, float, float]
    rgb: tuple[int, int, int]


BLOCKS = (
    Box((-0.38, 0.04), (0.075, 0.02, 0.0125), (217, 26, 26)),
    Box((-0.10, 0.02), (0.025, 0.025, 0.025), (26, 179, 51)),
    Box((0.15, 0.0), (0.025, 0.025, 0.025), (26, 77, 230)),
)
"""The red top piece and the green and blue bases, where the simulator puts them."""


@dataclass(frozen=True, slots=True)
class Scene:
    """What the fake camera sees.

    Attributes:
        gloves: centres (x, y, z) of glove-shaped yellow blobs (usually one: the hand).
        blocks: boxes on the table.
        occluders: orange slabs seen from above, (x, y, z_top, half_x, half_y) each: an arm
            link over the glove hides what is under it.
        spacing: grid step of the samples (m); the Kinect at 1.7 m gives about 2.7 mm.
        noise: depth noise (m, 1 σ).
        table_tilt: the table top as z = a·x + b·y + c (a miscalibrated camera).
        extra: more points, as (points (K, 3), colour (r, g, b)) pairs.
    """

    gloves: tuple[tuple[float, float, float], ...] = ((0.0, -0.2, 0.12),)
    blocks: tuple[Box, ...] = BLOCKS
    occluders: tuple[tuple[float, float, float, float, float], ...] = ()
    spacing: float = 0.004
    noise: float = 0.002
    table_tilt: tuple[float, float, float] = (0.0, 0.0, 0.0)
    extra: tuple[tuple[ArrayLike, tuple[int, int, int]], ...] = ()


def synthetic_cloud(scene: Scene, t: float, rng: np.random.Generator) -> PointCloud:
    """One overhead view of ``scene`` at time ``t``; the noise comes from ``rng``."""
    step = scene.spacing
    xs = np.arange(-TABLE_SIZE[0] / 2, TABLE_SIZE[0] / 2, step)
    ys = np.arange(-TABLE_SIZE[1] / 2, TABLE_SIZE[1] / 2, step)
    gx, gy = np.meshgrid(xs, ys)
    x, y = gx.ravel(), gy.ravel()
    a, b, c = scene.table_tilt
    z = a * x + b * y + c
    rgb = np.tile(np.array(TABLE_RGB, dtype=np.float64), (x.shape[0], 1))
    for block in scene.blocks:
        inside = (np.abs(x - block.center[0]) <= block.half[0]) & (
            np.abs(y - block.center[1]) <= block.half[1]
        )
        top = 2 * block.half[2]
        z = np.where(inside & (top > z), top, z)
        rgb[inside] = block.rgb
    for gx0, gy0, gz0 in scene.gloves:
        u = ((x - gx0) / GLOVE_HALF[0]) ** 2 + ((y - gy0) / GLOVE_HALF[1]) ** 2
        inside = u < 1.0
        height = gz0 + GLOVE_HALF[2] * np.sqrt(np.clip(1.0 - u, 0.0, 1.0))
        over = inside & (height > z)
        z = np.where(over, height, z)
        shade = 0.6 + 0.4 * np.sqrt(np.clip(1.0 - u, 0.0, 1.0))
        rgb[over] = np.outer(shade[over], GLOVE_RGB)
    for ox, oy, oz, hx, hy in scene.occluders:
        inside = (np.abs(x - ox) <= hx) & (np.abs(y - oy) <= hy) & (oz > z)
        z = np.where(inside, oz, z)
        rgb[inside] = (255, 115, 13)  # the youBot's orange
    xyz = np.column_stack([x, y, z + rng.normal(0.0, scene.noise, x.shape[0])])
    colours = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
    for points, colour in scene.extra:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        xyz = np.vstack([xyz, p])
        colours = np.vstack([colours, np.tile(np.asarray(colour, dtype=np.uint8), (p.shape[0], 1))])
    return PointCloud(xyz.astype(np.float32), colours, float(t), frame="fake")


class FakeCloudSource:
    """A seeded stream of synthetic clouds: the glove follows ``path`` (one centre per frame,
    or None for a frame without the hand), at ``rate`` frames a second from ``t0``.

    Iterating yields ``(cloud, truth)`` with the glove's true centre (None when absent).
    """

    def __init__(
        self,
        path: Sequence[ArrayLike | None],
        rng: np.random.Generator,
        rate: float = 30.0,
        t0: float = 0.0,
        scene: Scene | None = None,
        distractors: Sequence[tuple[float, float, float]] = (),
    ) -> None:
        if not rate > 0:
            raise ValueError(f"rate must be > 0 frames a second, got {rate!r}")
        self.path = list(path)
        self.rng = rng
        self.rate = rate
        self.t0 = t0
        self.scene = Scene() if scene is None else scene
        self.distractors = tuple(distractors)

    def __len__(self) -> int:
        return len(self.path)

    def __iter__(self) -> Iterator[tuple[PointCloud, FloatArray | None]]:
        for k, centre in enumerate(self.path):
            truth = None if centre is None else np.asarray(centre, dtype=np.float64)
            gloves = () if truth is None else ((float(truth[0]), float(truth[1]), float(truth[2])),)
            scene = replace(self.scene, gloves=(*gloves, *self.distractors))
            yield synthetic_cloud(scene, self.t0 + k / self.rate, self.rng), truth
