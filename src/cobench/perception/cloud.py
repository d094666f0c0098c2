"""The point cloud the tracker reads: world-frame points with colours and a time.

``CloudLike`` is what ``HandTracker.update`` accepts: anything with ``xyz``, ``rgb`` and ``t``,
so the simulator's ``cobench.sim.PointCloud`` (perception does not import the simulator) and
this package's ``PointCloud`` (made by the fake source and the camera adapters) both fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray


class CloudLike(Protocol):
    """A registered colour point cloud: ``xyz`` (N, 3) world frame (m), ``rgb`` (N, 3) uint8,
    ``t`` the capture time (s)."""

    @property
    def xyz(self) -> NDArray[np.float32]: ...

    @property
    def rgb(self) -> NDArray[np.uint8]: ...

    @property
    def t(self) -> float: ...


@dataclass(frozen=True, slots=True)
class PointCloud:
    """A registered point cloud: ``xyz`` (N, 3) float32 in the world frame (m), ``rgb`` (N, 3)
    uint8, captured at time ``t`` (s) by camera ``frame``. The same shape as the simulator's."""

    xyz: NDArray[np.float32]
    rgb: NDArray[np.uint8]
    t: float
    frame: str = "camera"

    def __post_init__(self) -> None:
        check_cloud(self)

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


def check_cloud(cloud: CloudLike) -> tuple[NDArray[np.float32], NDArray[np.uint8], float]:
    """The cloud's arrays as C-contiguous float32 and uint8, and its time; ``ValueError`` if
    the shapes disagree, the time is not a finite number, or it is not a cloud at all."""
    missing = [name for name in ("xyz", "rgb", "t") if not hasattr(cloud, name)]
    if missing:
        raise ValueError(
            f"expected a point cloud with .xyz, .rgb and .t, got {type(cloud).__name__} "
            f"without {missing}"
        )
    try:
        xyz = np.asarray(cloud.xyz)
        rgb = np.asarray(cloud.rgb)
    except (TypeError, ValueError) as error:
        raise ValueError(f"cloud.xyz and cloud.rgb must be arrays: {error}") from None
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"cloud.xyz must have shape (N, 3), got {xyz.shape}")
    if rgb.shape != xyz.shape:
        raise ValueError(f"cloud.rgb must have the shape of xyz {xyz.shape}, got {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"cloud.rgb must be uint8 (0-255), got {rgb.dtype}")
    t = cloud.t
    if isinstance(t, bool) or not isinstance(t, int | float | np.floating | np.integer):
        raise ValueError(f"cloud.t must be a number of seconds, got {t!r}")
    if not math.isfinite(t):
        raise ValueError(f"cloud.t must be finite, got {t!r}")
    return (
        np.ascontiguousarray(xyz, dtype=np.float32),
        np.ascontiguousarray(rgb),
        float(t),
    )


def check_transform(
    transform: ArrayLike | None, name: str = "camera_to_world"
) -> NDArray[np.float64]:
    """A rigid 4x4 transform as float64 (None: the identity); ``ValueError`` naming ``name``
    if it is not finite, not 4x4, or not a rotation and a translation."""
    if transform is None:
        return np.eye(4)
    matrix = np.asarray(transform, dtype=np.float64)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} must be a finite 4x4 matrix, got shape {matrix.shape}")
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name} must be a rigid transform (last row 0, 0, 0, 1)")
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6):
        raise ValueError(f"{name}'s rotation part must be orthonormal")
    return matrix
