"""The depth-to-point-cloud kernel of the virtual Kinect (numba, cached on disk).

One pass over the frame: linearise the OpenGL depth buffer, add the Kinect's axial noise,
drop readings outside its range, back-project through the pinhole model and move the point
into the world frame. OpenGL's rows run bottom-up; the kernel flips them. Serial on purpose:
at 640x480 the loop takes about 2 ms, and numba's thread pool costs more than it saves.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def depth_to_cloud(
    zbuffer: Any,
    rgb: Any,
    noise: Any,
    near_plane: float,
    far_plane: float,
    range_min: float,
    range_max: float,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    rotation: Any,
    origin: Any,
    xyz_out: Any,
    rgb_out: Any,
    depth_out: Any,
) -> int:
    """Fill ``xyz_out``/``rgb_out`` with the valid points; return how many there are.

    ``depth_out`` (H, W) receives the noisy metric depth along the optical axis (0 where
    invalid), in image order (row 0 at the top).
    """
    height, width = zbuffer.shape
    ratio = 1.0 - near_plane / far_plane
    counts = np.zeros(height, dtype=np.int64)
    for row in range(height):
        src = height - 1 - row
        n = 0
        for col in range(width):
            d = near_plane / (1.0 - zbuffer[src, col] * ratio)
            d += noise[row, col] * (0.0012 + 0.0019 * (d - 0.4) * (d - 0.4))
            if range_min < d < range_max:
                depth_out[row, col] = d
                n += 1
            else:
                depth_out[row, col] = 0.0
        counts[row] = n
    starts = np.zeros(height, dtype=np.int64)
    total = 0
    for row in range(height):
        starts[row] = total
        total += counts[row]
    for row in range(height):
        src = height - 1 - row
        k = starts[row]
        for col in range(width):
            d = depth_out[row, col]
            if d == 0.0:
                continue
            x = (col - cx) / fx * d
            y = -(row - cy) / fy * d
            z = -d
            for a in range(3):
                xyz_out[k, a] = (
                    rotation[a, 0] * x + rotation[a, 1] * y + rotation[a, 2] * z + origin[a]
                )
                rgb_out[k, a] = rgb[src, col, a]
            k += 1
    return total
