"""The single-shot colour ring light (seed 000): height and tilt from one colour image.

A colour camera looks down at a part lit by concentric red, green and blue LED
rings; each channel's gray value depends on the local tilt and height.

* :mod:`~lumiform.colorring.model` — the seed's per-pixel model (Eqs. 3–15)
  and the ring-integrated model, their Jacobian and conditioning;
* :mod:`~lumiform.colorring.solvers` — per-pixel and region-segmented solvers;
* :mod:`~lumiform.colorring.height` — height from the tilt field (polar, eikonal or
  least squares with direction iterations);
* :mod:`~lumiform.colorring.table` — the calibrated lookup table and its inversion;
* :mod:`~lumiform.colorring.reconstruct` — the fast reconstruction of a part;
* :mod:`~lumiform.colorring.calibration` — the calibrated ring (a record);
* :mod:`~lumiform.colorring.sectors` — full normals from three coloured lights;
* :mod:`~lumiform.colorring.thinlens` — the seed's thin-lens relations.

Calibrating the ring from captures is :mod:`lumiform.calibrate.colorring`.
"""

from __future__ import annotations

from lumiform.colorring.calibration import RingCalibration
from lumiform.colorring.height import height_from_tilt, refine_directions
from lumiform.colorring.model import (
    MODELS,
    RING_NODES,
    ColorRingRig,
    Conditioning,
    conditioning,
    forward_model,
    forward_model_3d,
    model_jacobian,
)
from lumiform.colorring.reconstruct import (
    INTEGRATIONS,
    SOLVERS,
    PartOutline,
    RingReconstruction,
    part_footprint,
    part_outline,
    reconstruct_ring,
)
from lumiform.colorring.sectors import (
    SectorCalibration,
    SectorResult,
    reconstruct_sectors,
    solve_sectors,
)
from lumiform.colorring.solvers import ColorRingResult, segment_regions, solve_fast, solve_pixel
from lumiform.colorring.table import RingTable, build_ring_table, invert_table
from lumiform.colorring.thinlens import focal_length_mm, focus_height_mm, magnification

__all__ = [
    "INTEGRATIONS",
    "MODELS",
    "RING_NODES",
    "SOLVERS",
    "ColorRingResult",
    "ColorRingRig",
    "Conditioning",
    "PartOutline",
    "RingCalibration",
    "RingReconstruction",
    "RingTable",
    "SectorCalibration",
    "SectorResult",
    "build_ring_table",
    "conditioning",
    "focal_length_mm",
    "focus_height_mm",
    "forward_model",
    "forward_model_3d",
    "height_from_tilt",
    "invert_table",
    "magnification",
    "model_jacobian",
    "part_footprint",
    "part_outline",
    "reconstruct_ring",
    "reconstruct_sectors",
    "refine_directions",
    "segment_regions",
    "solve_fast",
    "solve_pixel",
    "solve_sectors",
]
