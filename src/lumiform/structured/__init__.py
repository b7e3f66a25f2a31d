"""Structured light: pattern generation, decoding, unwrapping, triangulation.

The seed system (``seeds/001``): a camera and a projector, the 7-bit binary code
with the anti-phase ``2^0`` pattern and two extra phase-shifted ``2^0``
patterns, code-guided unwrapping and the reference-plane height model
``h = S(L − t)/(d − t·tanθ + S)``. Gray code with inverse patterns and
multi-frequency phase shifting are the usual alternatives.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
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

__getattr__, __dir__ = attach(__name__, __file__)
