"""The tracker's per-frame kernels (numba, cached on disk): glove segmentation and clustering.

``select_glove`` makes one pass over the whole frame (640x480 = 307,200 points) and keeps the
indices of the points that are glove-coloured, inside the crop and above the table; the colour
test comes first because it rejects nearly every point (the table, the blocks, the arms).
``voxel_clusters`` then groups the few hundred glove points by connected components on a voxel
grid. Both are serial: the frame pass is memory-bound at about a millisecond, and numba's
thread pool would cost more than it saves on the small second step.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

_FLAGS: dict[str, Any] = {
    "cache": True,
    "nogil": True,
    "error_model": "numpy",
    "boundscheck": False,
}

_AXIS_BITS = 20
"""Bits per axis in a voxel key: 2^20 voxels of 1 cm span 10 km, far more than any crop."""


@numba.njit(**_FLAGS)  # type: ignore[untyped-decorator]
def select_glove(
    xyz: Any,
    rgb: Any,
    bounds: Any,
    plane: Any,
    tolerance: float,
    hsv: Any,
    out: Any,
) -> int:
    """Write into ``out`` the indices of the points that pass; return how many there are.

    ``bounds`` is (x_lo, x_hi, y_lo, y_hi, z_lo, z_hi); ``plane`` (a, b, c) of the table
    z = a·x + b·y + c, points less than ``tolerance`` above it are dropped; ``hsv`` is
    (hue_lo, hue_hi, sat_lo, sat_hi, val_lo, val_hi), hue in degrees, wrapping when lo > hi.
    NaN coordinates fail every comparison and are dropped.
    """
    x_lo, x_hi, y_lo, y_hi, z_lo, z_hi = (
        bounds[0],
        bounds[1],
        bounds[2],
        bounds[3],
        bounds[4],
        bounds[5],
    )
    a, b, c = plane[0], plane[1], plane[2]
    hue_lo, hue_hi = hsv[0], hsv[1]
    wrap = hue_lo > hue_hi
    sat_lo, sat_hi = hsv[2], hsv[3]
    val_lo, val_hi = hsv[4] * 255.0, hsv[5] * 255.0
    count = 0
    for i in range(xyz.shape[0]):
        r = float(rgb[i, 0])
        g = float(rgb[i, 1])
        bl = float(rgb[i, 2])
        top = max(r, g, bl)
        if top < val_lo or top > val_hi:
            continue
        delta = top - min(r, g, bl)
        saturation = delta / top if top > 0 else 0.0
        if saturation < sat_lo or saturation > sat_hi:
            continue
        if delta == 0:
            hue = 0.0
        elif top == r:
            hue = 60.0 * ((g - bl) / delta)
            if hue < 0:
                hue += 360.0
        elif top == g:
            hue = 60.0 * ((bl - r) / delta + 2.0)
        else:
            hue = 60.0 * ((r - g) / delta + 4.0)
        if wrap:
            if hue < hue_lo and hue > hue_hi:
                continue
        elif hue < hue_lo or hue > hue_hi:
            continue
        x = xyz[i, 0]
        y = xyz[i, 1]
        z = xyz[i, 2]
        if not (x_lo <= x <= x_hi and y_lo <= y <= y_hi and z_lo <= z <= z_hi):
            continue
        if not z - (a * x + b * y + c) >= tolerance:
            continue
        out[count] = i
        count += 1
    return count


@numba.njit(**_FLAGS)  # type: ignore[untyped-decorator]
def _find(parent: Any, i: int) -> int:
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        parent[i], i = root, parent[i]
    return root


@numba.njit(**_FLAGS)  # type: ignore[untyped-decorator]
def voxel_clusters(points: Any, voxel: float, link: int, labels: Any) -> int:
    """Label ``points`` (M, 3) by connected components of their voxels; return the count.

    Two occupied voxels are connected when they are at most ``link`` voxels apart along
    every axis. ``labels`` (M,) receives 0 .. count-1, numbered in order of the first voxel
    of each component in key order (deterministic).
    """
    m = points.shape[0]
    if m == 0:
        return 0
    low = np.empty(3)
    for axis in range(3):
        low[axis] = points[0, axis]
        for i in range(1, m):
            low[axis] = min(low[axis], points[i, axis])
    mask = (1 << _AXIS_BITS) - 1
    keys = np.empty(m, dtype=np.int64)
    offset = link + 1  # keep neighbour coordinates non-negative
    for i in range(m):
        ix = np.int64((points[i, 0] - low[0]) / voxel) + offset
        iy = np.int64((points[i, 1] - low[1]) / voxel) + offset
        iz = np.int64((points[i, 2] - low[2]) / voxel) + offset
        keys[i] = (ix << (2 * _AXIS_BITS)) | (iy << _AXIS_BITS) | iz
    order = np.argsort(keys, kind="mergesort")
    voxel_of = np.empty(m, dtype=np.int64)
    unique = np.empty(m, dtype=np.int64)
    n = 0
    for j in range(m):
        key = keys[order[j]]
        if n == 0 or unique[n - 1] != key:
            unique[n] = key
            n += 1
        voxel_of[order[j]] = n - 1
    unique = unique[:n]
    parent = np.arange(n)
    for v in range(n):
        key = unique[v]
        ix = key >> (2 * _AXIS_BITS)
        iy = (key >> _AXIS_BITS) & mask
        iz = key & mask
        for dx in range(link + 1):
            for dy in range(-link, link + 1):
                for dz in range(-link, link + 1):
                    # Each unordered pair once: offsets after (0, 0, 0) in lexicographic order.
                    if dx == 0 and (dy < 0 or (dy == 0 and dz <= 0)):
                        continue
                    other = ((ix + dx) << (2 * _AXIS_BITS)) | ((iy + dy) << _AXIS_BITS) | (iz + dz)
                    w = np.searchsorted(unique, other)
                    if w < n and unique[w] == other:
                        ra = _find(parent, v)
                        rb = _find(parent, w)
                        if ra != rb:
                            if ra < rb:
                                parent[rb] = ra
                            else:
                                parent[ra] = rb
    component = np.full(n, -1, dtype=np.int64)
    count = 0
    for v in range(n):
        root = _find(parent, v)
        if component[root] < 0:
            component[root] = count
            count += 1
        component[v] = component[root]
    for i in range(m):
        labels[i] = component[voxel_of[i]]
    return count
