"""Names of :mod:`lumiform.colorring`, loaded on first use (lazy_loader reads this stub)."""

from . import (
    calibration,
    height,
    model,
    reconstruct,
    sectors,
    solvers,
    table,
    thinlens,
)
from .calibration import (
    RingCalibration,
)
from .height import (
    height_from_tilt,
)
from .model import (
    MODELS,
    RING_NODES,
    ColorRingRig,
    Conditioning,
    conditioning,
    forward_model,
    model_jacobian,
)
from .reconstruct import (
    SOLVERS,
    RingReconstruction,
    part_footprint,
    reconstruct_ring,
)
from .sectors import (
    SectorCalibration,
    SectorResult,
    reconstruct_sectors,
    solve_sectors,
)
from .solvers import (
    ColorRingResult,
    segment_regions,
    solve_fast,
    solve_pixel,
)
from .table import (
    RingTable,
    build_ring_table,
    invert_table,
)
from .thinlens import (
    focal_length_mm,
    focus_height_mm,
    magnification,
)

__all__ = [
    "MODELS",
    "RING_NODES",
    "SOLVERS",
    "ColorRingResult",
    "ColorRingRig",
    "Conditioning",
    "RingCalibration",
    "RingReconstruction",
    "RingTable",
    "SectorCalibration",
    "SectorResult",
    "build_ring_table",
    "calibration",
    "conditioning",
    "focal_length_mm",
    "focus_height_mm",
    "forward_model",
    "height",
    "height_from_tilt",
    "invert_table",
    "magnification",
    "model",
    "model_jacobian",
    "part_footprint",
    "reconstruct",
    "reconstruct_ring",
    "reconstruct_sectors",
    "sectors",
    "segment_regions",
    "solve_fast",
    "solve_pixel",
    "solve_sectors",
    "solvers",
    "table",
    "thinlens",
]
