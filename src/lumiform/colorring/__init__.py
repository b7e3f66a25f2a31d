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

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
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
        refine_directions,
    )
    from .model import (
        MODELS,
        RING_NODES,
        ColorRingRig,
        Conditioning,
        conditioning,
        forward_model,
        forward_model_3d,
        model_jacobian,
    )
    from .reconstruct import (
        INTEGRATIONS,
        SOLVERS,
        PartOutline,
        RingReconstruction,
        part_footprint,
        part_outline,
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
        AzimuthTable,
        RingTable,
        build_azimuth_table,
        build_ring_table,
        invert_table,
        invert_table_azimuth,
    )
    from .thinlens import (
        focal_length_mm,
        focus_height_mm,
        magnification,
    )

__all__ = [
    "INTEGRATIONS",
    "MODELS",
    "RING_NODES",
    "SOLVERS",
    "AzimuthTable",
    "ColorRingResult",
    "ColorRingRig",
    "Conditioning",
    "PartOutline",
    "RingCalibration",
    "RingReconstruction",
    "RingTable",
    "SectorCalibration",
    "SectorResult",
    "build_azimuth_table",
    "build_ring_table",
    "calibration",
    "conditioning",
    "focal_length_mm",
    "focus_height_mm",
    "forward_model",
    "forward_model_3d",
    "height",
    "height_from_tilt",
    "invert_table",
    "invert_table_azimuth",
    "magnification",
    "model",
    "model_jacobian",
    "part_footprint",
    "part_outline",
    "reconstruct",
    "reconstruct_ring",
    "reconstruct_sectors",
    "refine_directions",
    "sectors",
    "segment_regions",
    "solve_fast",
    "solve_pixel",
    "solve_sectors",
    "solvers",
    "table",
    "thinlens",
]

__getattr__, __dir__ = attach(__name__, __file__)
