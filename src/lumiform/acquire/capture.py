"""Capture a scan with a rig, whatever its modality, and write it atomically.

:func:`capture` runs the sequence of the rig's modality — photometric stereo
(:func:`lumiform.acquire.sequencer.capture_ps`), structured light or the colour
ring (:mod:`lumiform.acquire.sequences`) — in memory; :func:`capture_scan`
writes the scan folder only when every frame passed, and
:func:`capture_from_rig_file` is ``lumiform capture --rig RIG --out DIR``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from lumiform.acquire.rig import CaptureSettings, Rig, open_rig
from lumiform.acquire.rig_calibration import section_hash
from lumiform.acquire.rig_config import RigConfig, load_rig
from lumiform.acquire.sequencer import CaptureResult, Present, Progress, _quiet, capture_ps
from lumiform.acquire.sequences import capture_ring, capture_sl
from lumiform.errors import InputError
from lumiform.io.scan import write_scan
from lumiform.types import Scan

__all__ = [
    "calibration_meta",
    "capture",
    "capture_from_rig_file",
    "capture_scan",
    "with_rig_calibration",
]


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
    config: RigConfig | None = None,
) -> CaptureResult:
    """Capture with :func:`capture` and write the scan folder `out` atomically.

    With `config` (the rig file the rig was opened from), the calibrations it
    holds are copied into ``scan.toml`` (:func:`with_rig_calibration`).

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
    target = Path(out)
    if target.exists() and not overwrite:
        raise InputError(
            f"{target} already exists. Pass overwrite=True (on the command line: --overwrite) "
            "to replace it, or choose another path."
        )
    result = capture(rig, settings=settings, present_target=present_target, progress=progress)
    scan = result.scan if config is None else with_rig_calibration(result.scan, config)
    progress(f"writing {target}")
    path = write_scan(scan, target, overwrite=overwrite)
    return CaptureResult(scan, result.roles, path, result.overhead_s, result.frames)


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
    config = load_rig(rig_file)
    rig = open_rig(config)
    return capture_scan(
        rig,
        out,
        overwrite=overwrite,
        present_target=present_target,
        progress=progress,
        config=config,
    )


def calibration_meta(config: RigConfig, /) -> dict[str, Any]:
    """The ``[rig_calibration]`` table a scan records: each calibration with its hash.

    Every calibration of the rig file (:mod:`lumiform.acquire.rig_calibration`)
    is copied whole, with ``sha256`` (:func:`section_hash`), ``rig_file`` and
    the rig's name, so a scan states exactly which calibration it was taken
    with and ``reconstruct`` needs no pixel size or light direction typed in.
    """
    out: dict[str, Any] = {}
    for name, section in config.calibration.present().items():
        values = section.model_dump(exclude_none=True, mode="json")
        out[name] = {**values, "sha256": section_hash(section)}
    return out


def with_rig_calibration(scan: Scan, config: RigConfig, /) -> Scan:
    """`scan` with the rig file's calibrations copied into its meta (a new Scan).

    ``[rig_calibration.<kind>]`` gets every calibration (:func:`calibration_meta`);
    the calibrated pixel size replaces ``[camera] pixel_size_mm`` (the old
    value, if any, is kept as ``pixel_size_mm_nominal``) and calibrated light
    directions become ``[lights] directions``, so every reader of the scan
    sees the calibrated values.
    """
    cal = calibration_meta(config)
    if not cal:
        return scan
    meta = dict(scan.meta)
    meta["rig_calibration"] = cal
    ref = config.calibration.reference_plane
    if ref is not None:
        camera = dict(meta.get("camera", {}))
        if "pixel_size_mm" in camera:
            camera["pixel_size_mm_nominal"] = camera["pixel_size_mm"]
        camera["pixel_size_mm"] = list(ref.pixel_size_mm)
        camera["pixel_size_from"] = "rig_calibration.reference_plane"
        meta["camera"] = camera
    lights_cal = config.calibration.lights
    if lights_cal is not None and meta.get("modality") == "photometric_stereo":
        lights = dict(meta.get("lights", {}))
        lights["directions"] = [list(d) for d in lights_cal.directions]
        if lights_cal.intensities is not None:
            lights["intensities"] = list(lights_cal.intensities)
        lights["directions_from"] = "rig_calibration.lights"
        meta["lights"] = lights
    return Scan(scan.frames, meta, path=scan.path)
