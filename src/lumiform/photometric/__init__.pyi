"""Names of :mod:`lumiform.photometric`, loaded on first use (lazy_loader reads this stub)."""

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
