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
import hashlib
import json
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from lumiform._schema import FileModel, validate_file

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

Positive = Annotated[float, Field(gt=0)]
Pair = tuple[Positive, Positive]


class _Section(FileModel):
    """What every calibration records about itself."""

    date: _dt.datetime
    software: str = Field(min_length=1)
    method: str = ""
    source: str = ""

    @field_validator("date")
    @classmethod
    def _aware(cls, value: _dt.datetime) -> _dt.datetime:
        return value if value.tzinfo is not None else value.replace(tzinfo=_dt.UTC)


class _Intrinsics(FileModel):
    fx_px: Positive
    fy_px: Positive
    cx_px: float
    cy_px: float
    width_px: Annotated[int, Field(ge=1)]
    height_px: Annotated[int, Field(ge=1)]
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0


class CameraSection(_Section, _Intrinsics):
    """Pinhole intrinsics and Brown–Conrady distortion (``lumiform calibrate camera``)."""

    rms_px: Annotated[float, Field(ge=0)]
    views: Annotated[int, Field(ge=1)] = 1
    view_names: list[str] = Field(default_factory=list)
    view_rms_px: list[Annotated[float, Field(ge=0)]] = Field(default_factory=list)

    @model_validator(mode="after")
    def _per_view(self) -> CameraSection:
        if len(self.view_names) != len(self.view_rms_px):
            raise ValueError(
                f"view_names ({len(self.view_names)}) and view_rms_px "
                f"({len(self.view_rms_px)}) must list the same views"
            )
        return self


class ReferencePlaneSection(_Section):
    """Pixel size on the base plane (seed §5.4.1) and Z scale (seed §5.4.2)."""

    pixel_size_mm: Pair
    rms_mm: Annotated[float, Field(ge=0)] = 0.0
    z_scale: Positive = 1.0
    z_reference_mm: Positive | None = None
    z_measured_mm: Positive | None = None


class LightsSection(_Section):
    """Photometric-stereo light directions (chrome sphere, seed §5.3) and intensities."""

    directions: list[tuple[float, float, float]] = Field(min_length=3)
    intensities: list[Positive] | None = None
    circle_rms_px: Annotated[float, Field(ge=0)] = 0.0

    @field_validator("directions")
    @classmethod
    def _unit(cls, value: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
        for k, d in enumerate(value):
            norm = sum(c * c for c in d) ** 0.5
            if not 0.99 < norm < 1.01 or d[2] <= 0:
                raise ValueError(
                    f"direction {k} {list(d)} must be a unit vector toward the camera side "
                    "(z > 0); calibrate the lights again"
                )
        return value


class RingSection(_Section):
    """Colour-ring geometry, gains and crosstalk (seed 000's illumination calibration)."""

    ring_radius_mm: tuple[Positive, Positive, Positive]
    ring_height_mm: tuple[Positive, Positive, Positive]
    camera_height_mm: Positive
    beam_exponent: Positive = 1.0
    lobe_exponent: Positive = 1.0
    gains: tuple[Positive, Positive, Positive]
    crosstalk: tuple[
        tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]
    ]
    residual_rms: Annotated[float, Field(ge=0)]
    pixel_size_mm: Pair
    shape_px: tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]]


class SlReferenceSection(_Section):
    """The structured-light seed's reference-plane model (seed 001 §2.3: L, t, d)."""

    L_mm: Positive
    t_mm: float
    d_mm: Positive
    proj_origin_px: float
    proj_pitch_mm: Positive
    cam_origin_px: float
    cam_pitch_mm: Positive
    axis: Literal["x", "y"] = "x"
    line_rms_mm: Annotated[float, Field(ge=0)] = 0.0


class ProcamSection(_Section):
    """A camera–projector pair (``lumiform calibrate procam --rig``; Moreno & Taubin 2012)."""

    camera: _Intrinsics
    projector: _Intrinsics
    rotation_vector_rad: tuple[float, float, float]
    translation_mm: tuple[float, float, float]
    camera_rms_px: Annotated[float, Field(ge=0)]
    projector_rms_px: Annotated[float, Field(ge=0)]
    stereo_rms_px: Annotated[float, Field(ge=0)]
    views: Annotated[int, Field(ge=1)] = 1


class RigCalibrations(FileModel):
    """The ``[calibration]`` tables of a rig file (each None until calibrated)."""

    camera: CameraSection | None = None
    reference_plane: ReferencePlaneSection | None = None
    lights: LightsSection | None = None
    ring: RingSection | None = None
    sl_reference: SlReferenceSection | None = None
    procam: ProcamSection | None = None

    def present(self) -> dict[str, _Section]:
        """The calibrations present, by section name."""
        return {name: getattr(self, name) for name in SECTIONS if getattr(self, name) is not None}

    def hashes(self) -> dict[str, str]:
        """:func:`section_hash` of every calibration present."""
        return {name: section_hash(sec) for name, sec in self.present().items()}


class HistoryEntry(FileModel):
    """A calibration that was replaced (``[[history]]``)."""

    section: Literal["camera", "reference_plane", "lights", "ring", "sl_reference", "procam"]
    replaced: _dt.datetime
    values: dict[str, Any]


SECTIONS = ("camera", "reference_plane", "lights", "ring", "sl_reference", "procam")
"""Names of the calibration tables (``[calibration.<name>]``)."""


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


def _plain(value: Any) -> Any:
    if isinstance(value, _dt.datetime):
        return value.astimezone(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def section_hash(section: FileModel | Mapping[str, Any], /) -> str:
    """``sha256:<hex>`` of a calibration's canonical JSON (keys sorted, numbers as floats).

    Examples
    --------
    >>> a = section_hash({"z_scale": 1, "pixel_size_mm": [0.1, 0.1]})
    >>> a == section_hash({"pixel_size_mm": [0.1, 0.1], "z_scale": 1.0}), a[:7]
    (True, 'sha256:')
    """
    data = section.model_dump(exclude_none=True) if isinstance(section, FileModel) else section
    canon = json.dumps(_plain(dict(data)), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(canon.encode("utf-8")).hexdigest()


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
