"""Any scan to a metric height map, by the scan's modality.

What an inspection recipe runs on a scan folder: photometric stereo
(:mod:`lumiform.pipeline.ps`), structured light (:mod:`lumiform.pipeline.sl`)
or the colour ring (:mod:`lumiform.pipeline.ring`), chosen by the modality
that ``scan.toml`` records.
"""

from __future__ import annotations

from lumiform.errors import InputError
from lumiform.pipeline._progress import Progress
from lumiform.pipeline._progress import quiet as _quiet
from lumiform.pipeline.ps import reconstruct_ps
from lumiform.types import HeightMap, Scan

__all__ = ["reconstruct_heightmap"]


def reconstruct_heightmap(
    scan: Scan,
    /,
    *,
    method: str = "ls",
    integration: str = "dct",
    near_light: bool | None = None,
    progress: Progress = _quiet,
) -> HeightMap:
    """Reconstruct any scan into a metric height map, by the scan's modality.

    ``photometric_stereo`` → :func:`reconstruct_ps` (with `method`,
    `integration`, `near_light`); ``structured_light`` →
    :func:`lumiform.pipeline.sl.reconstruct_sl` (the seed's model stored in
    the scan); ``color_ring`` / ``color_sectors`` →
    :func:`lumiform.pipeline.ring.reconstruct_ring_scan` (calibrated from
    the scan's own targets, fast solver). This is what an inspection recipe
    runs on a scan folder.

    Parameters
    ----------
    scan : Scan
    method, integration, near_light : keyword-only
        Photometric-stereo options; other modalities ignore them.
    progress : callable, keyword-only, optional
        Called with a short message before each stage.

    Returns
    -------
    HeightMap

    Raises
    ------
    InputError
        A modality lumiform cannot reconstruct, or bad images.
    CalibrationError
        The scan lacks what its modality needs to be calibrated.
    """
    modality = scan.modality or "photometric_stereo"
    if modality == "photometric_stereo":
        return reconstruct_ps(
            scan,
            method=method,
            integration=integration,
            near_light=near_light,
            progress=progress,
        ).heightmap
    if modality == "structured_light":
        from lumiform.pipeline.sl import reconstruct_sl

        progress("decoding structured light")
        return reconstruct_sl(scan).heightmap
    if modality in ("color_ring", "color_sectors"):
        from lumiform.pipeline.ring import reconstruct_ring_scan

        progress("calibrating the ring and solving")
        return reconstruct_ring_scan(scan)[0]
    raise InputError(
        f"the scan's modality {modality!r} is not one lumiform reconstructs; expected "
        "'photometric_stereo', 'structured_light', 'color_ring' or 'color_sectors' "
        "(scan.toml [rig] modality)."
    )
