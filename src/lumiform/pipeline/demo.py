"""The demo: the seed's experiment on the simulated rig, end to end.

Simulate the seed's pyramid on the 4-segment near ring rig with camera
noise, calibrate the ring from the scan's chrome-sphere and flat-target
captures, reconstruct by near-light photometric stereo, level, measure and
compare with the nominal size (seed Table 7, Eq. 34): what ``lumiform demo``
(``make demo``) prints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiform import measure
from lumiform._checks import check_choice
from lumiform.measure import PartDimensions
from lumiform.pipeline._progress import Progress
from lumiform.pipeline._progress import quiet as _quiet
from lumiform.pipeline.ps import (
    PsReconstruction,
    measurement_table,
    reconstruct_ps,
)
from lumiform.types import Scan

__all__ = ["DemoResult", "run_demo"]


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` produced."""

    scan: Scan
    reconstruction: PsReconstruction
    dimensions: PartDimensions
    table: dict[str, dict[str, float | None]]
    light_error_deg: float


def run_demo(
    *, part: str = "pyramid-50", seed: int = 0, mode: str = "near", progress: Progress = _quiet
) -> DemoResult:
    """The seed's experiment on the simulated rig, end to end.

    Simulates `part` (the 50 × 50 × 25 mm pyramid by default) on the 4-segment
    SL-120W ring 100 mm above the base — each segment an arc of LEDs with
    inverse-square falloff, attached and cast shadows per LED — with camera
    noise, calibrates the ring from the scan's own chrome-sphere and
    flat-target captures (never from the simulator's truth), reconstructs by
    near-light photometric stereo, levels, measures and compares with the
    nominal size (seed Table 7, Eq. 34).

    Parameters
    ----------
    part : str
        Part of :data:`lumiform.sim.PARTS`.
    seed : int
        Seed of the camera noise.
    mode : {"near", "distant"}
        The ring's model: ``"near"`` (default) as above; ``"distant"`` four ideal
        distant lights calibrated from the centred chrome sphere and classic
        photometric stereo (the idealisation).
    progress : callable
        Called with a message at each stage.

    Returns
    -------
    DemoResult
        Also carries the mean angle between the calibrated directions (field
        centre to each segment's centroid) and the simulator's, as a check of
        the calibration (not used by it).
    """
    from lumiform import sim

    progress(f"simulating {part} on the 4-segment ring rig")
    check_choice(mode, ("near", "distant"), "mode")
    rig = sim.PhotometricRig(ring=sim.RingLight(mode=mode))
    scan = sim.simulate_ps_scan(part, rig=rig, seed=seed)
    reconstruction = reconstruct_ps(scan, progress=progress)
    progress("measuring width, length and height")
    dims = measure.part_dimensions(reconstruction.heightmap)
    table = measurement_table(dims, dict(scan.meta["part"]))
    truth_dirs = rig.ring.distant_directions()
    cos = np.clip(np.sum(truth_dirs * reconstruction.light_dirs, axis=1), -1.0, 1.0)
    light_error = float(np.degrees(np.arccos(cos)).mean())
    return DemoResult(scan, reconstruction, dims, table, light_error)
