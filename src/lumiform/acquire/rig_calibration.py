r"""The calibration sections of a rig file: typed models, hashes, what each modality needs.

A station's ``rig.toml`` holds, next to its devices, the calibrations that
``lumiform calibrate … --rig rig.toml`` measured, one table per kind under
``[calibration]``, each with the date, the software and the method that made
it and its residuals::

    [rig]
    name = "line 3"
    modality = "photometric_stereo"
    max_calibration_age_days = 30     # older calibrations are flagged (an error with --strict)

    [calibration.reference_plane]     # lumiform calibrate reference-plane --rig rig.toml
    date = 2026-12-21T08:15:02Z
    software = "lumiform 0.1.0"
    method = "chessboard 9x6, 5 mm squares, flat on the base plane"
    pixel_size_mm = [0.075, 0.075]    # mm per column and per row on the base plane
    rms_mm = 0.004                    # corner residual of the board fit
    z_scale = 1.0                     # heights are multiplied by this (seed §5.4.2)

    [calibration.lights]              # lumiform calibrate lights --rig rig.toml
    date = 2026-12-21T08:16:40Z
    software = "lumiform 0.1.0"
    method = "chrome sphere, 4 images"
    directions = [[0.5, 0.0, 0.86], …]  # unit, camera frame (x right, y up, z to the camera)
    intensities = [1.0, 1.0, 1.0, 1.0]
    circle_rms_px = 0.3

    [[history]]                       # every calibration replaced, oldest first
    section = "lights"
    replaced = 2026-12-21T08:16:40Z
    [history.values]
    …                                 # the table as it was

The kinds (:data:`SECTIONS`): ``camera`` (intrinsics and lens distortion),
``reference_plane`` (pixel size on the base plane and Z scale), ``lights``
(photometric-stereo directions and intensities), ``ring`` (colour-ring
geometry, gains and crosstalk), ``sl_reference`` (the structured-light
seed's L, t, d model) and ``procam`` (a calibrated camera–projector pair).
:data:`REQUIRED` says which a modality needs before ``reconstruct`` can run;
:func:`section_hash` is the content hash a scan and every record carry for
each calibration used.

Everything is validated by pydantic models (:class:`lumiform._schema.FileModel`):
an unknown key, a value of the wrong type or out of range raises one
:class:`~lumiform.errors.InputError` naming the file, line and key.
"""

from __future__ import annotations

import datetime as _dt
from typing import Any

from lumiform._schema import validate_file
from lumiform.io.calibration_tables import (
    SECTIONS,
    CameraSection,
    HistoryEntry,
    LightsSection,
    ProcamSection,
    ReferencePlaneSection,
    RigCalibrations,
    RingSection,
    SlReferenceSection,
    _Section,
    section_hash,
)

__all__ = [
    "CALIBRATE_COMMANDS",
    "REQUIRED",
    "SECTIONS",
    "CameraSection",
    "HistoryEntry",
    "LightsSection",
    "ProcamSection",
    "ReferencePlaneSection",
    "RigCalibrations",
    "RingSection",
    "SlReferenceSection",
    "calibration_age_days",
    "parse_calibrations",
    "parse_history",
    "section_hash",
]

REQUIRED: dict[str, tuple[str, ...]] = {
    "photometric_stereo": ("reference_plane", "lights"),
    "color_ring": ("reference_plane", "ring"),
    "structured_light": ("sl_reference",),
}
"""Calibrations each modality needs before its scans can be reconstructed."""


CALIBRATE_COMMANDS = {
    "camera": "lumiform calibrate camera PHOTOS… --board 9x6 --square-mm 25 --rig {rig}",
    "reference_plane": "lumiform calibrate reference-plane --rig {rig} --board 9x6 --square-mm 5",
    "lights": "lumiform calibrate lights --rig {rig}",
    "ring": "lumiform calibrate ring RING_SCAN --rig {rig}",
    "sl_reference": "lumiform calibrate reference-plane --rig {rig}",
    "procam": "lumiform calibrate procam CAPTURES --projector 1024x768 --board 9x7 "
    "--square-mm 75 --rig {rig}",
}
"""The command that writes each section (``{rig}`` is the rig file)."""


def calibration_age_days(section: _Section, /, *, now: _dt.datetime | None = None) -> float:
    """Days since `section` was made."""
    now = now or _dt.datetime.now(_dt.UTC)
    return (now - section.date).total_seconds() / 86400.0


_FIXES = {
    "calibration.lights.directions": "run `lumiform calibrate lights --rig RIG` again",
    "calibration.reference_plane.pixel_size_mm": (
        "run `lumiform calibrate reference-plane --rig RIG` again"
    ),
}


def parse_calibrations(
    table: Any, /, *, source: str = "rig.toml", text: str | None = None
) -> RigCalibrations:
    r"""Validate the ``[calibration]`` table of a rig file.

    Raises
    ------
    InputError
        Naming the file, line and key of the first wrong value.

    Examples
    --------
    >>> cal = parse_calibrations({"reference_plane": {"date": "2026-12-21T08:00:00Z",
    ...     "software": "lumiform 0.1.0", "pixel_size_mm": [0.075, 0.075]}})
    >>> cal.reference_plane.pixel_size_mm, cal.lights is None
    ((0.075, 0.075), True)
    """
    return validate_file(
        RigCalibrations, table or {}, source=source, text=text, prefix=("calibration",),
        fixes=_FIXES,
    )  # fmt: skip


def parse_history(
    entries: Any, /, *, source: str = "rig.toml", text: str | None = None
) -> tuple[HistoryEntry, ...]:
    """Validate the ``[[history]]`` tables of a rig file."""
    if entries is None:
        return ()
    if not isinstance(entries, list):
        return (
            validate_file(HistoryEntry, entries, source=source, text=text, prefix=("history",)),
        )
    return tuple(
        validate_file(HistoryEntry, e, source=source, text=text, prefix=("history", i))
        for i, e in enumerate(entries)
    )
