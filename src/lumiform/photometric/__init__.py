"""Photometric stereo: normals and albedo from images under known lights (seed 002).

* :mod:`~lumiform.photometric.solvers` — distant lights: least squares (seed
  Eq. 20–25), ``robust`` and ``trimmed``, dispatched by :func:`solve`;
* :mod:`~lumiform.photometric._kernels` — their compiled kernels;
* :mod:`~lumiform.photometric.nearlight` — LEDs at a short working distance:
  per-pixel light direction and inverse-square falloff;
* :mod:`~lumiform.photometric.shadows` — heights of steps from cast shadows.

Normal integration, shared with the colour ring, is :mod:`lumiform.integrate`.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
    from . import (
        nearlight,
        shadows,
        solvers,
    )
    from .nearlight import (
        NearLightResult,
        check_led_model,
        check_light_positions,
        led_factors,
        solve_near,
    )
    from .shadows import (
        ShadowHeights,
        heights_from_shadows,
    )
    from .solvers import (
        METHODS,
        PhotometricResult,
        check_light_geometry,
        solve,
    )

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
    "nearlight",
    "shadows",
    "solve",
    "solve_near",
    "solvers",
]

__getattr__, __dir__ = attach(__name__, __file__)
