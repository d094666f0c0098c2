"""Parameters of the social force estimator (docs/design.md §2), with the paper's defaults."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from cobench.validation import is_finite_real, positive

AxisScaling = Literal["sigma", "eigenvalue"]
"""How eigenvalues become semi-axis lengths: ``k·sqrt(λ)`` (sigma) or ``λ`` (the paper's words)."""

Falloff = Literal["linear", "step"]
"""How the force decays inside the ellipse: ``1 - r`` (linear) or 1 inside, 0 outside (step)."""

Modulation = Literal["none", "speed"]
"""Optional scaling of the force by the sharpness of the motion (off by default)."""


def _choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"SocialForceParams.{name} must be one of {allowed}, got {value!r}")


@dataclass(frozen=True, slots=True)
class SocialForceParams:
    """How a hand's recent motion becomes a social force ellipse.

    Attributes:
        window: seconds of motion the ellipse is fitted to (the paper's ``t_duration``).
        axes: ``"sigma"`` gives semi-axes ``sigma_scale·sqrt(λ)``; ``"eigenvalue"`` uses ``λ``
            itself, the paper's literal wording (in m², so tiny for hand motion).
        sigma_scale: ``k`` in ``k·sqrt(λ)``.
        min_axis: lower bound of every semi-axis (m), so a still or straight-line hand still
            exerts a usable force.
        lead: the centre is ``mean + lead·(latest - mean)``: 0 centres the moments ellipse on
            the mean, 1 (the paper) on the latest position, 2 one inertia step ahead.
        falloff: ``"linear"`` (``max(0, 1 - r)``) or ``"step"`` (1 inside, 0 outside).
        min_samples: fewer samples in the window give no ellipse and zero force.
        modulation: ``"none"`` or ``"speed"``; with ``"speed"`` the force is scaled by
            ``min(1, mean speed / reference_speed)`` (the paper's "insistence/sharpness").
        reference_speed: the hand speed (m/s) at which speed modulation saturates.
    """

    window: float = 0.75
    axes: AxisScaling = "sigma"
    sigma_scale: float = 2.0
    min_axis: float = 0.01
    lead: float = 1.0
    falloff: Falloff = "linear"
    min_samples: int = 3
    modulation: Modulation = "none"
    reference_speed: float = 0.5

    def __post_init__(self) -> None:
        for name in ("window", "sigma_scale", "reference_speed"):
            positive("SocialForceParams", name, getattr(self, name), numpy_scalars=True)
        _choice("axes", self.axes, get_args(AxisScaling))
        _choice("falloff", self.falloff, get_args(Falloff))
        _choice("modulation", self.modulation, get_args(Modulation))
        if not is_finite_real(self.min_axis):
            raise ValueError(f"SocialForceParams.min_axis must be finite, got {self.min_axis!r}")
        if self.min_axis < 0:
            raise ValueError(f"SocialForceParams.min_axis must be >= 0, got {self.min_axis!r}")
        if not (is_finite_real(self.lead) and self.lead >= 0):
            raise ValueError(
                f"SocialForceParams.lead must be a finite number >= 0, got {self.lead!r}"
            )
        min_samples: object = self.min_samples
        integral = isinstance(min_samples, int | np.integer) and not isinstance(min_samples, bool)
        if not integral or int(min_samples) < 1:  # type: ignore[call-overload]
            raise ValueError(
                f"SocialForceParams.min_samples must be an int >= 1, got {self.min_samples!r}"
            )
