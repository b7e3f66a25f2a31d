"""Photometric stereo: normals and albedo from images under known lights (seed 002).

* :mod:`~lumiform.photometric.solvers` — distant lights: least squares (seed
  Eq. 20–25), ``robust`` and ``trimmed``, dispatched by :func:`solve`;
* :mod:`~lumiform.photometric._kernels` — their compiled kernels;
* :mod:`~lumiform.photometric.nearlight` — LEDs at a short working distance:
  per-pixel light direction and inverse-square falloff;
* :mod:`~lumiform.photometric.shadows` — heights of steps from cast shadows.

Normal integration, shared with the colour ring, is :mod:`lumiform.integrate`.
"""

from __future__ import annotations

from lumiform.photometric.nearlight import (
    NearLightResult,
    check_led_model,
    check_light_positions,
    led_factors,
    solve_near,
)
from lumiform.photometric.shadows import ShadowHeights, heights_from_shadows
from lumiform.photometric.solvers import METHODS, check_light_geometry, solve
from lumiform.types import PhotometricResult

__all__ = [
    "METHODS",
    "NearLightResult",
    "PhotometricResult",
    "ShadowHeights",
    "check_led_model",
    "check_light_geometry",
    "check_light_positions",
    "heights_from_shadows",
    "led_factors",
    "solve",
    "solve_near",
]
