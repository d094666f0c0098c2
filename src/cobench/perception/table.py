"""The table top as a plane z = a·x + b·y + c, fitted robustly to a point cloud.

With a calibrated camera the table is the world plane z = 0 and no fit is needed
(``TrackerParams.table = "fixed"``). When the camera's extrinsics are a little off, the table
shows up tilted or a few millimetres high; ``fit_table_plane`` finds it among the points near
the expected plane by trimmed least squares (the blocks, the arms' bases and the hand are the
outliers that the trimming drops).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cobench.perception.params import CropBox

FloatArray = NDArray[np.float64]

FLAT = np.zeros(3)
"""The world plane z = 0 as (a, b, c)."""


def fit_table_plane(
    xyz: NDArray[np.float32],
    crop: CropBox,
    around: FloatArray = FLAT,
    band: float = 0.03,
    stride: int = 7,
    min_points: int = 200,
    iterations: int = 4,
) -> FloatArray | None:
    """The plane (a, b, c) of the table under ``crop``'s footprint, or None if too few points.

    Candidates are every ``stride``-th point over the crop's footprint within ``band`` m of the
    plane ``around``; each iteration refits by least squares to the points whose residual is
    within 3 robust σ (1.4826·MAD, at least 2 mm).
    """
    points = np.asarray(xyz[::stride], dtype=np.float64)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    with np.errstate(invalid="ignore"):
        near = (
            (crop.x[0] <= x)
            & (x <= crop.x[1])
            & (crop.y[0] <= y)
            & (y <= crop.y[1])
            & (np.abs(z - (around[0] * x + around[1] * y + around[2])) < band)
        )
    x, y, z = x[near], y[near], z[near]
    if x.shape[0] < min_points:
        return None
    design = np.column_stack([x, y, np.ones_like(x)])
    keep = np.ones(x.shape[0], dtype=bool)
    plane = np.asarray(around, dtype=np.float64)
    for _ in range(iterations):
        if int(keep.sum()) < min_points:
            return None
        plane = np.linalg.lstsq(design[keep], z[keep], rcond=None)[0]
        residual = z - design @ plane
        spread = 1.4826 * float(np.median(np.abs(residual[keep])))
        keep = np.abs(residual) <= max(3.0 * spread, 0.002)
    return np.asarray(plane, dtype=np.float64)
