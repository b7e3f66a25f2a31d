"""The calibration tables of rig files and scans: typed models and content hashes.

``lumiform calibrate … --rig rig.toml`` writes one table per kind under
``[calibration]`` of a rig file; ``lumiform capture`` copies each into the
scan's ``scan.toml`` as ``[rig_calibration.<kind>]`` with its
:func:`section_hash` (``sha256``). Both are validated by these models, so they
sit with the file readers (``lumiform.io``), below the rig file
(:mod:`lumiform.acquire.rig_calibration`, which re-exports them) and the scan
model (:mod:`lumiform.io.scan_model`). Values are strictly typed
(:mod:`lumiform._schema`): a number written as text, a boolean for a number, NaN,
a zero or negative length are refused.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import Field, Strict, field_validator, model_validator

from lumiform._schema import (
    FileModel,
    NonNegative,
    Number,
    Positive,
    PositiveWhole,
    Text,
    Triple,
)

__all__ = [
    "SECTIONS",
    "CameraSection",
    "HistoryEntry",
    "LightsSection",
    "ProcamSection",
    "ReferencePlaneSection",
    "RigCalibrations",
    "RingSection",
    "ScanCalibrations",
    "SlReferenceModel",
    "SlReferenceSection",
    "section_hash",
]

Pair = tuple[Positive, Positive]


class _Section(FileModel):
    """What every calibration records about itself."""

    date: _dt.datetime
    software: Text
    method: str = ""
    source: str = ""

    @field_validator("date", mode="before")
    @classmethod
    def _date_or_text(cls, value: Any) -> Any:
        if not isinstance(value, _dt.datetime | str):  # not a number of seconds, not a bool
            raise ValueError(
                f"must be a date and time such as 2026-12-21T08:15:02Z; got {value!r}"
            )
        return value

    @field_validator("date")
    @classmethod
    def _aware(cls, value: _dt.datetime) -> _dt.datetime:
        return value if value.tzinfo is not None else value.replace(tzinfo=_dt.UTC)


class _Intrinsics(FileModel):
    fx_px: Positive
    fy_px: Positive
    cx_px: Number
    cy_px: Number
    width_px: PositiveWhole
    height_px: PositiveWhole
    k1: Number = 0.0
    k2: Number = 0.0
    p1: Number = 0.0
    p2: Number = 0.0
    k3: Number = 0.0


class CameraSection(_Section, _Intrinsics):
    """Pinhole intrinsics and Brown–Conrady distortion (``lumiform calibrate camera``)."""

    rms_px: NonNegative
    views: PositiveWhole = 1
    view_names: list[Text] = Field(default_factory=list)
    view_rms_px: list[NonNegative] = Field(default_factory=list)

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
    rms_mm: NonNegative = 0.0
    z_scale: Positive = 1.0
    z_reference_mm: Positive | None = None
    z_measured_mm: Positive | None = None


class LightsSection(_Section):
    """Photometric-stereo light directions (chrome sphere, seed §5.3) and intensities."""

    directions: list[Triple] = Field(min_length=3)
    intensities: list[Positive] | None = None
    circle_rms_px: NonNegative = 0.0

    @field_validator("directions")
    @classmethod
    def _unit(cls, value: list[Triple]) -> list[Triple]:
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
    crosstalk: tuple[Triple, Triple, Triple]
    residual_rms: NonNegative
    pixel_size_mm: Pair
    shape_px: tuple[PositiveWhole, PositiveWhole]


class SlReferenceModel(FileModel):
    """The structured-light seed's reference-plane model (seed 001 §2.3: L, t, d, pixel maps).

    Also ``[structured.model]`` of a scan (:mod:`lumiform.io.scan_model`).
    """

    L_mm: Positive
    t_mm: Number
    d_mm: Positive
    proj_origin_px: Number
    proj_pitch_mm: Positive
    cam_origin_px: Number
    cam_pitch_mm: Positive
    axis: Literal["x", "y"] = "x"


class SlReferenceSection(_Section, SlReferenceModel):
    """``[calibration.sl_reference]``: the model and its line-fit residual."""

    line_rms_mm: NonNegative = 0.0


class ProcamSection(_Section):
    """A camera–projector pair (``lumiform calibrate procam --rig``; Moreno & Taubin 2012)."""

    camera: _Intrinsics
    projector: _Intrinsics
    rotation_vector_rad: Triple
    translation_mm: Triple
    camera_rms_px: NonNegative
    projector_rms_px: NonNegative
    stereo_rms_px: NonNegative
    views: PositiveWhole = 1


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


# ---------------------------------------------------------------------- copies in scan.toml

Digest = Annotated[str, Strict(), Field(pattern=r"^sha256:[0-9a-f]{64}$")]
"""``"sha256:"`` and 64 hexadecimal digits."""


class _Copied(FileModel):
    """A calibration as a scan carries it: its values and their :func:`section_hash`.

    The hash is checked: a calibration edited in ``scan.toml`` after the
    capture is refused (the scan no longer says which calibration it was
    measured with).
    """

    sha256: Digest

    @model_validator(mode="after")
    def _hash_matches(self) -> _Copied:
        values = self.model_dump(exclude_none=True, exclude={"sha256"})
        if section_hash(values) != self.sha256:
            raise ValueError(
                f"its values do not match its sha256 {self.sha256[:19]}…: the calibration "
                "was edited after the capture; capture the scan again with the rig file"
            )
        return self


class ScanCameraSection(CameraSection, _Copied):
    """``[rig_calibration.camera]`` of a scan."""


class ScanReferencePlaneSection(ReferencePlaneSection, _Copied):
    """``[rig_calibration.reference_plane]`` of a scan."""


class ScanLightsSection(LightsSection, _Copied):
    """``[rig_calibration.lights]`` of a scan."""


class ScanRingSection(RingSection, _Copied):
    """``[rig_calibration.ring]`` of a scan."""


class ScanSlReferenceSection(SlReferenceSection, _Copied):
    """``[rig_calibration.sl_reference]`` of a scan."""


class ScanProcamSection(ProcamSection, _Copied):
    """``[rig_calibration.procam]`` of a scan."""


class ScanCalibrations(FileModel):
    """``[rig_calibration]`` of a scan: the rig file's calibrations, copied by ``capture``."""

    camera: ScanCameraSection | None = None
    reference_plane: ScanReferencePlaneSection | None = None
    lights: ScanLightsSection | None = None
    ring: ScanRingSection | None = None
    sl_reference: ScanSlReferenceSection | None = None
    procam: ScanProcamSection | None = None
