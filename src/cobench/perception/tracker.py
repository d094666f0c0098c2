"""The hand tracker (paper §III-A): the gloved hand's position from RGB-D point clouds.

Per frame: keep the points inside the workspace box, above the table plane and of the glove's
colour (one compiled pass, ``_kernels.select_glove``); cluster them on a voxel grid; pick the
cluster that continues the track (else, with no track, the largest); merge the pieces an
occluding arm split off it; take the centroid, pushed back along the line of sight to the
glove's centre; smooth it with a constant-velocity Kalman filter whose time step is the
clouds' own time (``cloud.t``). Pure numpy and numba: no simulator, no clock, no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cobench.perception import _kernels
from cobench.perception.cloud import CloudLike, check_cloud
from cobench.perception.kalman import ConstantVelocityFilter
from cobench.perception.params import DEFAULT_PARAMS, TrackerParams
from cobench.perception.table import FLAT, fit_table_plane

FloatArray = NDArray[np.float64]

AMBIGUOUS_CONFIDENCE = 0.5
"""Confidence is scaled by this when other glove-coloured blobs are in view."""


@dataclass(frozen=True, slots=True)
class Cluster:
    """One glove-coloured blob: its point count and centroid (world, m)."""

    points: int
    centroid: FloatArray


@dataclass(frozen=True, slots=True)
class Detection:
    """The hand in one frame.

    Attributes:
        position: the glove's centre, filtered (world, m), shape (3,).
        confidence: in [0, 1]: how much of the glove was seen (``points / full_points``,
            capped at 1), halved when the choice was ambiguous.
        t: the cloud's time (s).
        ambiguous: other glove-coloured blobs were in view; the one continuing the track (or,
            with no track, the largest) was taken.
        clusters: glove-coloured blobs in view (the pieces of an occluded glove count once).
        measured: the unfiltered centre estimate of this frame (world, m).
        velocity: the filter's velocity estimate (m/s).
        points: glove points in the chosen blob.
    """

    position: FloatArray
    confidence: float
    t: float
    ambiguous: bool
    clusters: int
    measured: FloatArray
    velocity: FloatArray
    points: int


@dataclass(frozen=True, slots=True)
class FrameResult:
    """What one frame gave, for diagnostics: every cluster kept, and the chosen one's index."""

    detection: Detection | None
    clusters: tuple[Cluster, ...]
    chosen: int | None
    glove_points: int


class HandTracker:
    """Tracks the gloved hand through a stream of world-frame point clouds.

    Clouds must arrive in time order (equal times allowed); ``update`` raises ``ValueError``
    on a malformed or older cloud and then leaves the track as it was.
    """

    def __init__(self, params: TrackerParams = DEFAULT_PARAMS) -> None:
        if not isinstance(params, TrackerParams):
            raise TypeError(f"params must be a TrackerParams, got {type(params).__name__}")
        self.params = params
        self._filter = ConstantVelocityFilter(params.measurement_std, params.acceleration_std)
        self._plane = FLAT.copy()
        self._frames = 0
        self._last_t: float | None = None
        self._last_detection_t: float | None = None
        self._width: FloatArray | None = None
        self._indices = np.empty(0, dtype=np.int64)
        c = params.colour
        self._hsv = np.array([*c.hue, *c.saturation, *c.value], dtype=np.float64)
        self._bounds = np.array(params.crop.bounds(), dtype=np.float64)
        self.last: FrameResult | None = None
        """The last frame's result with its clusters (for views and debugging)."""

    @property
    def table_plane(self) -> FloatArray:
        """The table plane (a, b, c) of z = a·x + b·y + c in use."""
        return self._plane.copy()

    @property
    def tracking(self) -> bool:
        """Whether a track is held (a detection within ``lost_after`` s of the last cloud)."""
        return self._track_alive(self._last_t)

    def reset(self) -> None:
        """Forget the track, the table fit and the time."""
        self._filter.reset()
        self._plane = FLAT.copy()
        self._frames = 0
        self._last_t = None
        self._last_detection_t = None
        self._width = None
        self.last = None

    def update(self, cloud: CloudLike) -> Detection | None:
        """The hand in ``cloud``, or None when no glove is seen (or only one far from a live
        track)."""
        return self.process(cloud).detection

    def process(self, cloud: CloudLike) -> FrameResult:
        """As ``update``, with the clusters of the frame."""
        xyz, rgb, t = check_cloud(cloud)
        if self._last_t is not None and t < self._last_t:
            raise ValueError(
                f"cloud at t={t!r} is older than the previous one (t={self._last_t!r}); "
                "clouds must arrive in time order"
            )
        params = self.params
        if params.table == "fit" and self._frames % params.table_refit_every == 0:
            plane = fit_table_plane(xyz, params.crop, self._plane)
            if plane is not None:
                self._plane = plane
        self._frames += 1
        points = self._glove_points(xyz, rgb)
        clusters = self._clusters(points)
        self._last_t = t
        result = self._choose(points, clusters, t)
        self.last = result
        return result

    # -- steps ----------------------------------------------------------------------------

    def _glove_points(
        self, xyz: NDArray[np.float32], rgb: NDArray[np.uint8]
    ) -> NDArray[np.float32]:
        if self._indices.shape[0] < xyz.shape[0]:
            self._indices = np.empty(xyz.shape[0], dtype=np.int64)
        count = _kernels.select_glove(
            xyz,
            rgb,
            self._bounds,
            self._plane,
            self.params.table_tolerance,
            self._hsv,
            self._indices,
        )
        return xyz[self._indices[:count]]

    def _clusters(
        self, points: NDArray[np.float32]
    ) -> tuple[NDArray[np.int64], list[tuple[int, int, FloatArray]]]:
        """Per-point cluster labels and, for each cluster of ``min_points`` or more, its label,
        size and centroid."""
        labels = np.empty(points.shape[0], dtype=np.int64)
        if points.shape[0] < self.params.min_points:
            return labels, []
        count = _kernels.voxel_clusters(points, self.params.voxel, self.params.link, labels)
        sizes = np.bincount(labels, minlength=count)
        sums = np.stack(
            [np.bincount(labels, weights=points[:, k], minlength=count) for k in range(3)],
            axis=1,
        )
        kept = [
            (int(label), int(sizes[label]), sums[label] / sizes[label])
            for label in np.flatnonzero(sizes >= self.params.min_points)
        ]
        return labels, kept

    def _choose(
        self,
        points: NDArray[np.float32],
        clustered: tuple[NDArray[np.int64], list[tuple[int, int, FloatArray]]],
        t: float,
    ) -> FrameResult:
        labels, kept = clustered
        clusters = tuple(Cluster(n, c) for _, n, c in kept)
        if not kept:
            return self._miss(t, clusters, points.shape[0])
        sizes = [n for _, n, _ in kept]
        centroids = np.array([c for _, _, c in kept])
        params = self.params
        chosen: int | None
        expected: FloatArray | None = None
        if self._track_alive(t):
            assert self._last_detection_t is not None
            expected = self._surface(self._filter.predict(t))
            distance = np.linalg.norm(centroids - expected, axis=1)
            reach = params.gate + params.max_speed * (t - self._last_detection_t)
            chosen = int(np.argmin(distance))
            if distance[chosen] > reach:
                return self._miss(t, clusters, points.shape[0])
        else:
            self._filter.reset()
            self._width = None
            chosen = int(np.argmax(sizes))
        near = np.linalg.norm(centroids - centroids[chosen], axis=1) <= params.fragment_radius
        parts = [kept[k][0] for k in np.flatnonzero(near)]
        mask = np.isin(labels, parts)
        count = int(np.count_nonzero(mask))
        blobs = 1 + int(np.count_nonzero(~near))
        measured = self._centre(self._surface_centre(points[mask], expected, len(parts) > 1))
        position = self._filter.update(t, measured)
        self._last_detection_t = t
        ambiguous = blobs > 1
        confidence = min(1.0, count / params.full_points)
        if ambiguous:
            confidence *= AMBIGUOUS_CONFIDENCE
        detection = Detection(
            position=position,
            confidence=confidence,
            t=t,
            ambiguous=ambiguous,
            clusters=blobs,
            measured=measured,
            velocity=self._filter.velocity,
            points=count,
        )
        return FrameResult(detection, clusters, chosen, points.shape[0])

    def _surface_centre(
        self, points: NDArray[np.float32], expected: FloatArray | None, split: bool
    ) -> FloatArray:
        """Where the seen surface's centroid would be were the glove not cut by an occluder.

        The glove's width along x and y is learned from the frames where it is whole. A
        cluster narrower than that by more than ``truncation`` along an axis is cut there;
        the hidden part is on one side or the other, and the side that agrees with the
        track's prediction (``expected``) gives the centre along that axis: the seen edge
        plus half the width. A glove of full width split in pieces by an arm across it is
        centred between its edges. Otherwise (whole, or no track yet) the centroid stands.
        """
        centroid: FloatArray = points.mean(axis=0, dtype=np.float64)
        low = points[:, :2].min(axis=0).astype(np.float64)
        high = points[:, :2].max(axis=0).astype(np.float64)
        extent = high - low
        width = self._width
        if width is None:
            self._width = extent
            return centroid
        rate = self.params.width_rate
        for k in range(2):
            if extent[k] >= width[k] - self.params.truncation:
                width[k] += rate * (extent[k] - width[k])
                if split:
                    centroid[k] = (low[k] + high[k]) / 2
                continue
            width[k] += 0.1 * rate * (extent[k] - width[k])  # forget slowly while cut
            if expected is None:
                continue
            candidates = (low[k] + width[k] / 2, high[k] - width[k] / 2)
            centroid[k] = min(candidates, key=lambda c: abs(c - expected[k]))
        return centroid

    def _miss(self, t: float, clusters: tuple[Cluster, ...], glove_points: int) -> FrameResult:
        if not self._track_alive(t):
            self._filter.reset()
        return FrameResult(None, clusters, None, glove_points)

    def _track_alive(self, t: float | None) -> bool:
        return (
            t is not None
            and self._filter.initialized
            and self._last_detection_t is not None
            and t - self._last_detection_t <= self.params.lost_after
        )

    def _sight(self, point: FloatArray) -> FloatArray:
        """Unit vector along the line of sight through ``point`` (away from the camera)."""
        viewpoint = self.params.viewpoint
        if viewpoint is None:
            return np.array([0.0, 0.0, -1.0])
        ray = point - np.asarray(viewpoint, dtype=np.float64)
        norm = float(np.linalg.norm(ray))
        return ray / norm if norm > 1e-9 else np.array([0.0, 0.0, -1.0])

    def _centre(self, centroid: FloatArray) -> FloatArray:
        """The glove's centre behind the seen surface's centroid."""
        result: FloatArray = centroid + self.params.surface_offset * self._sight(centroid)
        return result

    def _surface(self, centre: FloatArray) -> FloatArray:
        """Where the seen surface's centroid of a glove centred at ``centre`` would be."""
        result: FloatArray = centre - self.params.surface_offset * self._sight(centre)
        return result


def planar_error(detection: Detection, truth: FloatArray) -> float:
    """Distance in the table plane (x, y) between a detection and the true centre (m)."""
    return math.hypot(*(detection.position[:2] - np.asarray(truth, dtype=np.float64)[:2]))
