"""Names of :mod:`lumiform.structured`, loaded on first use (lazy_loader reads this stub)."""

from . import (
    gamma,
    patterns,
    procam,
    seed_calibration,
    triangulate,
    unwrap,
)
from .decode import (
    DecodeResult,
    decode,
)
from .gamma import (
    ResponseCurve,
    calibrate_response,
    make_response_patterns,
)
from .patterns import (
    SCHEMES,
    PatternSet,
    make_patterns,
)
from .seed_calibration import (
    ReferenceCalibration,
    calibrate_reference_plane,
    find_lines,
    make_line_patterns,
)
from .triangulate import (
    ReferencePlaneModel,
    height_from_reference_plane,
    orthographic_heightmap,
    points_from_height,
)
from .unwrap import (
    unwrap_code_guided,
    unwrap_temporal,
)

__all__ = [
    "SCHEMES",
    "DecodeResult",
    "PatternSet",
    "ReferenceCalibration",
    "ReferencePlaneModel",
    "ResponseCurve",
    "calibrate_reference_plane",
    "calibrate_response",
    "decode",
    "find_lines",
    "gamma",
    "height_from_reference_plane",
    "make_line_patterns",
    "make_patterns",
    "make_response_patterns",
    "orthographic_heightmap",
    "patterns",
    "points_from_height",
    "procam",
    "seed_calibration",
    "triangulate",
    "unwrap",
    "unwrap_code_guided",
    "unwrap_temporal",
]
