"""Capture a scan with a rig, whatever its modality, and write it atomically.

:func:`capture` runs the sequence of the rig's modality — photometric stereo
(:func:`lumiform.acquire.sequencer.capture_ps`), structured light or the colour
ring (:mod:`lumiform.acquire.sequences`) — in memory; :func:`capture_scan`
writes the scan folder only when every frame passed, and
:func:`capture_from_rig_file` is ``lumiform capture --rig RIG --out DIR``.
"""

from __future__ import annotations

import os

from lumiform.acquire.rig import CaptureSettings, Rig, open_rig
from lumiform.acquire.rig_config import load_rig
from lumiform.acquire.sequencer import CaptureResult, Present, Progress, _quiet, capture_ps
from lumiform.acquire.sequences import capture_ring, capture_sl
from lumiform.errors import InputError
from lumiform.io._atomic import check_new_path
from lumiform.io.scan import write_scan

__all__ = ["capture", "capture_from_rig_file", "capture_scan"]


def capture(
    rig: Rig,
    /,
    *,
    settings: CaptureSettings | None = None,
    present_target: Present | None = None,
    progress: Progress = _quiet,
) -> CaptureResult:
    """Run the capture sequence of the rig's modality, in memory.

    ``rig.modality`` picks :func:`capture_ps` (``"photometric_stereo"``),
    :func:`~lumiform.acquire.sequences.capture_sl` (``"structured_light"``) or
    :func:`~lumiform.acquire.sequences.capture_ring` (``"color_ring"``).
    """
    if rig.modality == "photometric_stereo":
        return capture_ps(rig, settings=settings, present_target=present_target, progress=progress)
    if rig.modality == "structured_light":
        return capture_sl(rig, settings=settings, progress=progress)
    if rig.modality == "color_ring":
        return capture_ring(rig, settings=settings, progress=progress)
    raise InputError(
        f"rig modality {rig.modality!r} has no capture sequence; valid: 'photometric_stereo', "
        "'structured_light', 'color_ring'."
    )


def capture_scan(
    rig: Rig,
    out: str | os.PathLike[str],
    /,
    *,
    overwrite: bool = False,
    settings: CaptureSettings | None = None,
    present_target: Present | None = None,
    progress: Progress = _quiet,
) -> CaptureResult:
    """Capture with :func:`capture` and write the scan folder `out` atomically.

    Nothing is written unless every frame passed (see :func:`capture_ps`,
    :func:`~lumiform.acquire.sequences.capture_sl`,
    :func:`~lumiform.acquire.sequences.capture_ring`);
    `out` is checked before the capture, so an existing folder fails fast.

    Raises
    ------
    DeviceError
        The capture failed (nothing is written).
    InputError
        `out` exists and `overwrite` is False, or it cannot be written.
    """
    target = check_new_path(out, overwrite=overwrite)
    result = capture(rig, settings=settings, present_target=present_target, progress=progress)
    progress(f"writing {target}")
    path = write_scan(result.scan, target, overwrite=overwrite)
    return CaptureResult(result.scan, result.roles, path, result.overhead_s, result.frames)


def capture_from_rig_file(
    rig_file: str | os.PathLike[str],
    out: str | os.PathLike[str],
    /,
    *,
    overwrite: bool = False,
    present_target: Present | None = None,
    progress: Progress = _quiet,
) -> CaptureResult:
    """``lumiform capture --rig RIG --out DIR``: load the rig file, capture, write.

    Raises
    ------
    InputError
        The rig file is invalid (line and key named), or `out` exists.
    DeviceError
        A device is missing or busy, or the capture failed (nothing written).
    """
    rig = open_rig(load_rig(rig_file))
    return capture_scan(
        rig, out, overwrite=overwrite, present_target=present_target, progress=progress
    )
