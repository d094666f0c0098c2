"""Parameters of the hand tracker: the workspace box, the glove's colour, clustering, filtering.

Frozen dataclasses, checked when made. The defaults fit the simulated workbench (docs/design.md §6):
the crop is the table's footprint, and the colour range is that of the yellow glove as the
simulator renders it under its ceiling light (measured: hue 53°, saturation 0.89, value 0.5
to 0.8 on the lit top, down to hue 40° and saturation 0.45 on anti-aliased rims). A real
glove under real light needs its own range: see docs/perception.md for how to measure it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

from cobench.validation import is_finite_number, positive

TablePlane = Literal["fixed", "fit"]
"""How the table top is found: ``"fixed"`` takes it as the world plane z = 0 (a calibrated
camera); ``"fit"`` fits z = a·x + b·y + c to the lowest surface in the crop every few frames,
robustly (trimmed least squares), for a camera whose extrinsics are a little off."""

TABLE_SIZE = (1.83, 0.762)
"""The workbench table's top (x, y) in metres (``cobench.scene.layout.TABLE_SIZE``; perception
does not import the simulator, a test keeps the two equal)."""


def _interval(owner: str, name: str, value: object) -> None:
    if not (
        isinstance(value, tuple)
        and len(value) == 2
        and all(is_finite_number(v) for v in value)
        and value[0] < value[1]
    ):
        raise ValueError(
            f"{owner}.{name} must be a (low, high) pair of numbers with low < high, got {value!r}"
        )


@dataclass(frozen=True, slots=True)
class CropBox:
    """The workspace, an axis-aligned box in the world frame (m); points outside are ignored.

    The default is the table's footprint, from just above its top to 0.6 m over it.
    """

    x: tuple[float, float] = (-TABLE_SIZE[0] / 2, TABLE_SIZE[0] / 2)
    y: tuple[float, float] = (-TABLE_SIZE[1] / 2, TABLE_SIZE[1] / 2)
    z: tuple[float, float] = (0.005, 0.6)

    def __post_init__(self) -> None:
        for name in ("x", "y", "z"):
            _interval("CropBox", name, getattr(self, name))

    def bounds(self) -> tuple[float, float, float, float, float, float]:
        """(x_lo, x_hi, y_lo, y_hi, z_lo, z_hi)."""
        return (*self.x, *self.y, *self.z)


@dataclass(frozen=True, slots=True)
class HsvRange:
    """The glove's colour in HSV: hue in degrees [0, 360), saturation and value in [0, 1].

    A hue range with ``low > high`` wraps through 0° (for a red glove, e.g. (340, 20)).
    """

    hue: tuple[float, float] = (40.0, 70.0)
    saturation: tuple[float, float] = (0.45, 1.0)
    value: tuple[float, float] = (0.15, 1.0)

    def __post_init__(self) -> None:
        hue = self.hue
        if not (
            isinstance(hue, tuple)
            and len(hue) == 2
            and all(is_finite_number(h) and 0 <= h <= 360 for h in hue)
            and hue[0] != hue[1]
        ):
            raise ValueError(
                f"HsvRange.hue must be two different angles in [0, 360] degrees, got {hue!r}"
            )
        for name in ("saturation", "value"):
            value = getattr(self, name)
            if not (
                isinstance(value, tuple)
                and len(value) == 2
                and all(is_finite_number(v) and 0 <= v <= 1 for v in value)
                and value[0] <= value[1]
            ):
                raise ValueError(
                    f"HsvRange.{name} must be a (low, high) pair in [0, 1] with low <= high, "
                    f"got {value!r}"
                )


@dataclass(frozen=True, slots=True)
class TrackerParams:
    """How the hand tracker finds, picks and smooths the glove.

    Attributes:
        crop: the workspace box; points outside it are ignored.
        colour: the glove's HSV range.
        table: ``"fixed"`` (the plane z = 0) or ``"fit"`` (fitted robustly, see ``TablePlane``).
        table_tolerance: points closer than this above the table plane are the table (m);
            about twice the Kinect's depth noise at 1.7 m.
        table_refit_every: with ``table="fit"``, refit the plane every this many frames.
        voxel: edge of the clustering grid (m).
        link: glove voxels up to this many voxels apart (per axis) join one cluster, so a
            cluster bridges gaps of about ``link·voxel`` (an arm's edge across the glove).
        min_points: smaller glove-coloured clusters are noise (anti-aliased edges, specks).
        full_points: a cluster of this many points or more gives full confidence.
        fragment_radius: clusters whose centres are this close to the chosen one are pieces of
            the same glove (split by an occluding arm) and are merged into it (m).
        gate: a cluster continues the track when it is within ``gate + max_speed·Δt`` of the
            predicted position (m), ``Δt`` the time since the last detection.
        max_speed: the fastest hand the gate allows for (m/s).
        lost_after: seconds without a detection after which the track is dropped; until then
            a cluster far from the track is not taken for the hand.
        truncation: a cluster narrower (along x or y) than the glove's width, learned from the
            frames that see it whole, by more than this is cut by an occluder (m); its centre
            is then put half a width from the seen edge, on the side the track predicts.
        width_rate: how fast the learned width follows the seen one (per frame, in (0, 1]).
        surface_offset: the camera sees the glove's top; its centre lies this far behind the
            seen points' centroid, along the line of sight (m). 2/3 of the glove's half
            thickness: the centroid of a half-ellipsoid's visible face.
        viewpoint: the camera's position in the world (m), for the line of sight; ``None``
            takes it straight down (an overhead camera).
        measurement_std: the position measurement's noise (m, 1 σ) in the Kalman filter.
        acceleration_std: the hand's random acceleration (m/s², 1 σ) in the constant-velocity
            model; larger follows quick moves with less lag, smaller smooths more.
    """

    crop: CropBox = field(default_factory=CropBox)
    colour: HsvRange = field(default_factory=HsvRange)
    table: TablePlane = "fixed"
    table_tolerance: float = 0.008
    table_refit_every: int = 30
    voxel: float = 0.01
    link: int = 2
    min_points: int = 25
    full_points: int = 250
    fragment_radius: float = 0.09
    gate: float = 0.1
    max_speed: float = 2.5
    lost_after: float = 0.5
    truncation: float = 0.01
    width_rate: float = 0.2
    surface_offset: float = 0.012
    viewpoint: tuple[float, float, float] | None = None
    measurement_std: float = 0.003
    acceleration_std: float = 30.0

    def __post_init__(self) -> None:
        owner = "TrackerParams"
        if not isinstance(self.crop, CropBox):
            raise ValueError(f"{owner}.crop must be a CropBox, got {self.crop!r}")
        if not isinstance(self.colour, HsvRange):
            raise ValueError(f"{owner}.colour must be an HsvRange, got {self.colour!r}")
        if self.table not in get_args(TablePlane):
            raise ValueError(
                f"{owner}.table must be one of {get_args(TablePlane)}, got {self.table!r}"
            )
        for name in (
            "table_tolerance",
            "voxel",
            "fragment_radius",
            "gate",
            "max_speed",
            "lost_after",
            "measurement_std",
            "acceleration_std",
            "truncation",
        ):
            positive(owner, name, getattr(self, name))
        for name in ("table_refit_every", "link", "min_points", "full_points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{owner}.{name} must be an int >= 1, got {value!r}")
        if not (is_finite_number(self.width_rate) and 0 < self.width_rate <= 1):
            raise ValueError(f"{owner}.width_rate must be in (0, 1], got {self.width_rate!r}")
        if not (is_finite_number(self.surface_offset) and self.surface_offset >= 0):
            raise ValueError(
                f"{owner}.surface_offset must be a finite number >= 0, got {self.surface_offset!r}"
            )
        if self.viewpoint is not None and not (
            isinstance(self.viewpoint, tuple)
            and len(self.viewpoint) == 3
            and all(is_finite_number(v) for v in self.viewpoint)
        ):
            raise ValueError(
                f"{owner}.viewpoint must be None or a finite (x, y, z), got {self.viewpoint!r}"
            )


DEFAULT_PARAMS = TrackerParams()
"""The default parameters (shared: they are frozen)."""
