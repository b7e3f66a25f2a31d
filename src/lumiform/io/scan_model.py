"""The typed model of ``scan.toml``: every key lumiform reads, with its type, unit and range.

:func:`lumiform.io.read_scan` validates the whole file against :class:`ScanFile`
before any image is decoded (:func:`scan_sections` validates a scan built in
memory the same way), so
a value of the wrong type, NaN or infinity, a zero or negative length, a role
list that is not a list, … is one :class:`~lumiform.errors.InputError` naming
``scan.toml``, the line and the key — never a traceback from a ``float()`` deep
in a pipeline, nor an internal name (``spacing[0]``, ``light_dirs``) in place
of the file's key.

Unknown keys are refused in every table lumiform defines (``[part]``,
``[targets]``, ``[structured]``, …). The tables a capture fills with what its
devices or its simulated scene report (``[camera]``, ``[lights]``,
``[acquisition]``, ``[simulation]``, ``[scene]``, ``[truth]``, a projector's
description, and new top-level tables) may hold keys lumiform does not read:
those are kept, unless one is a near-miss of a key lumiform reads
(``pixel_size_mn`` beside ``pixel_size_mm``, a typo that would otherwise be
silently ignored), which is refused with the key it resembles. The
calibrations a capture copies from the rig file (``[rig_calibration.*]``) are
validated by the rig file's own models
(:mod:`lumiform.io.calibration_tables`), their ``sha256`` included.

Why pydantic (see :mod:`lumiform._schema`): its errors carry the location, the
value and the kind of error, ``Field`` constraints state units and ranges in
the schema, and the same models serve a file and an HTTP request.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import ConfigDict, Field, Strict, field_validator, model_validator

from lumiform._schema import (
    FileModel,
    NonNegative,
    NonNegativeWhole,
    Number,
    Positive,
    PositivePair,
    PositiveWhole,
    Text,
    Triple,
    validate_file,
)
from lumiform.io.calibration_tables import ScanCalibrations, SlReferenceModel
from lumiform.types import Scan

__all__ = ["ScanFile", "scan_sections", "validate_scan_document"]

Flag = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
BitDepth = Annotated[int, Strict(), Field(ge=1, le=16)]
Positive3 = tuple[Positive, Positive, Positive]


class _Open(FileModel):
    """A table that may carry keys lumiform does not read (kept), but not near-misses."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_near_misses(cls, data: Any) -> Any:
        if isinstance(data, Mapping):
            known = set(cls.model_fields)
            for key in data:
                if key in known or not isinstance(key, str):
                    continue
                close = _near_miss(key, known)
                if close:
                    raise ValueError(
                        f"`{key}` is not a key lumiform reads; did you mean `{close}`?"
                    )
        return data


def _one_edit(a: str, b: str) -> bool:
    """Whether `a` becomes `b` by one inserted, deleted, replaced or swapped character."""
    if abs(len(a) - len(b)) > 1 or a == b:
        return False
    if len(a) == len(b):
        diff = [i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y]
        return len(diff) == 1 or (
            len(diff) == 2 and diff[1] == diff[0] + 1 and a[diff[0]] == b[diff[1]]
        )
    short, long = sorted((a, b), key=len)
    return any(long[:i] + long[i + 1 :] == short for i in range(len(long)))


def _near_miss(key: str, known: set[str]) -> str | None:
    """The key lumiform reads that `key` looks like a typo of (one edit, or 85 % alike).

    One edit counts for keys with a unit or a qualifier (``L_mz`` for ``L_mm``)
    and for long ones, not for short words (``path`` beside ``part`` is a key of
    its own).
    """
    for name in sorted(known):
        if ("_" in name or len(name) >= 6) and _one_edit(key.lower(), name.lower()):
            return name
    close = difflib.get_close_matches(key, sorted(known), n=1, cutoff=0.85)
    return close[0] if close else None


class CameraTable(_Open):
    """``[camera]``: the pixel size on the base plane (mm), the bit depth, the sensor."""

    pixel_size_mm: PositivePair | None = None
    pixel_size_mm_nominal: PositivePair | None = None
    pixel_size_from: Str | None = None  # "rig_calibration.reference_plane" after capture
    bit_depth: BitDepth | None = None
    resolution_px: tuple[PositiveWhole, PositiveWhole] | None = None
    full_well_e: Positive | None = None
    read_noise_e: NonNegative | None = None
    exposure_us: Positive | None = None
    gain_db: Number | None = None
    model: Str | None = None
    crosstalk: Str | None = None


class LightsTable(_Open):
    """``[lights]``: the ring light's geometry, or calibrated directions."""

    directions: list[Triple] | None = Field(default=None, min_length=3)
    intensities: list[Positive] | None = None
    directions_from: Str | None = None  # "rig_calibration.lights" after capture
    # the photometric-stereo ring (seed 002)
    kind: Str | None = None
    model: Str | None = None
    inner_diameter_mm: Positive | None = None
    outer_diameter_mm: Positive | None = None
    working_distance_mm: Positive | None = None
    n_segments: PositiveWhole | None = None
    segment_order: Str | None = None
    model_mode: Str | None = None
    # the colour ring (seed 000)
    ring_radius_mm: Positive3 | None = None
    ring_height_mm: Positive3 | None = None
    camera_height_mm: Positive | None = None
    beam_exponent: Positive | None = None
    lobe_exponent: Positive | None = None

    @field_validator("intensities")
    @classmethod
    def _one_per_light(cls, value: list[float] | None, info: Any) -> list[float] | None:
        directions = info.data.get("directions")
        if value is not None and directions is not None and len(value) != len(directions):
            raise ValueError(
                f"`lights.intensities` has {len(value)} values for {len(directions)} directions"
            )
        return value


class PartTable(FileModel):
    """``[part]``: the nominal part of a simulated scan (its true size, mm)."""

    name: Str | None = None
    width_mm: Positive | None = None
    length_mm: Positive | None = None
    height_mm: Number | None = None  # negative for a concave part (colour ring)

    @field_validator("height_mm")
    @classmethod
    def _not_zero(cls, value: float | None) -> float | None:
        if value == 0:
            raise ValueError("`part.height_mm` must not be 0 (the part's extreme height, mm)")
        return value


class TargetsTable(FileModel):
    """``[targets]``: the calibration targets of a colour-ring scan (mm)."""

    plate_height_mm: NonNegative | None = None
    sphere_radius_mm: Positive | None = None
    sphere_height_mm: Positive | None = None


class ChromeSphereTable(FileModel):
    """``[calibration.chrome_sphere]``: the calibration sphere's radius (mm)."""

    radius_mm: Positive | None = None
    #: the height of each sphere capture's support above the base, by frame role
    #: (``chrome_sphere_5 = 20.0``: on a 20 mm spacer), for the near-light calibration
    support_mm: dict[str, NonNegative] | None = None


class FlatTargetTable(FileModel):
    """``[calibration.flat_target]``: each flat-target capture's height and exposure."""

    height_mm: dict[str, NonNegative] | None = None
    exposure_scale: dict[str, Positive] | None = None


class CalibrationTable(FileModel):
    """``[calibration]``: calibration targets captured with the scan."""

    chrome_sphere: ChromeSphereTable | None = None
    flat_target: FlatTargetTable | None = None


#: ``[structured.model]``: the seed's reference-plane model (L, t, d, pixel maps).
ReferenceModelTable = SlReferenceModel


class SlCalibrationTable(FileModel):
    """``[structured.calibration]``: how the reference-plane model was calibrated."""

    method: Str
    distances_mm: list[Number] = Field(min_length=2)
    line_rms_mm: NonNegative


class StructuredTable(FileModel):
    """``[structured]``: the projected pattern set (projector pixels) and its model."""

    scheme: Literal["seed", "gray", "phase"]
    axis: Literal["x", "y", "xy"] = "x"
    width: Annotated[int, Strict(), Field(ge=2)]
    height: Annotated[int, Strict(), Field(ge=2)]
    roles: list[Text] = Field(min_length=1)
    bits: PositiveWhole | list[PositiveWhole] | None = None
    stripe_px: Positive | None = None
    white_black: Flag | None = None
    periods_px: list[Positive] | None = Field(default=None, min_length=1)
    steps: PositiveWhole | None = None
    model: ReferenceModelTable | None = None
    calibration: SlCalibrationTable | None = None

    @model_validator(mode="after")
    def _scheme_parameters(self) -> StructuredTable:
        needs = {"seed": ("bits", "stripe_px"), "phase": ("periods_px", "steps")}
        for key in needs.get(self.scheme, ()):
            if getattr(self, key) is None:
                raise ValueError(f"scheme {self.scheme!r} needs `structured.{key}`")
        if self.scheme == "seed" and isinstance(self.bits, list):
            raise ValueError("`structured.bits` of the seed scheme is one whole number")
        return self


class SimulationTable(_Open):
    """``[simulation]``: how a simulated scan was made."""

    seed: NonNegativeWhole | None = None
    exposure: Positive | None = None
    shadows: Flag | None = None


class SceneTable(_Open):
    """``[scene]``: a simulated structured-light scene (mm)."""

    name: Str | None = None
    distance_mm: Number | None = None
    radius_mm: Positive | None = None


class TruthTable(_Open):
    """``[truth]``: the simulator's own geometry (for comparison only)."""

    L_mm: Positive | None = None
    t_mm: Number | None = None
    d_mm: Positive | None = None
    seed: NonNegativeWhole | None = None


_ROLE = re.compile(r"^[a-z][a-z0-9_]*$")
_SHA = re.compile(r"^[0-9a-f]{64}$")


class ImageEntry(FileModel):
    """One ``[[images]]`` table: a file, its role and place, how it was written."""

    file: Text
    role: Text
    index: NonNegativeWhole
    sha256: Text
    shape: list[PositiveWhole] = Field(min_length=2, max_length=3)
    dtype: Literal["uint8", "uint16"]

    @model_validator(mode="after")
    def _plain(self) -> ImageEntry:
        if self.file in (".", "..") or "/" in self.file or "\\" in self.file:
            raise ValueError(f"image file {self.file!r} must be a plain name in the folder")
        if not _ROLE.match(self.role):
            raise ValueError(f"image role {self.role!r} must be lowercase letters, digits and _")
        if not _SHA.match(self.sha256):
            raise ValueError(f"image {self.file!r} has a malformed sha256 {self.sha256!r}")
        if len(self.shape) == 3 and self.shape[2] != 3:
            raise ValueError(f"image {self.file!r} has shape {self.shape}; expected [H, W, 3]")
        return self


class ScanFile(_Open):
    """``scan.toml`` (see :mod:`lumiform.io.scan` for the layout)."""

    format: Literal["lumiform-scan"]
    format_version: Literal[1]
    modality: Literal["photometric_stereo", "structured_light", "color_ring", "color_sectors"] = (
        "photometric_stereo"
    )
    camera: CameraTable = Field(default_factory=CameraTable)
    lights: LightsTable | None = None
    part: PartTable | None = None
    targets: TargetsTable | None = None
    calibration: CalibrationTable | None = None
    structured: StructuredTable | None = None
    simulation: SimulationTable | None = None
    scene: SceneTable | None = None
    truth: TruthTable | None = None
    simulated: Flag | None = None
    seed: NonNegativeWhole | None = None
    rig_calibration: ScanCalibrations | None = None
    acquisition: dict[str, Any] | None = None
    images: list[ImageEntry] | None = None


_FIXES = {
    "camera.pixel_size_mm": "measure it: calibrate the camera on the base plane",
    "modality": "write one of photometric_stereo, structured_light, color_ring, color_sectors",
}
_FIX = "repair the file, or write the scan again (a lumiform capture or simulate command)"


def validate_scan_document(
    doc: Mapping[str, Any], /, *, source: str, text: str | None = None
) -> ScanFile:
    """Validate a parsed ``scan.toml`` (or a scan's meta with ``format`` added).

    Raises
    ------
    InputError
        Naming `source`, the line (with `text`), the key, what was expected and
        the fix.
    """
    return validate_file(ScanFile, doc, source=source, text=text, fixes=_FIXES, fix=_FIX)


def scan_sections(scan: Scan, /) -> ScanFile:
    """The typed tables of a scan's meta (validated: a scan built in memory as one read).

    Examples
    --------
    >>> import numpy as np
    >>> meta = {"modality": "color_ring", "camera": {"pixel_size_mm": [0.2, 0.2]}}
    >>> scan_sections(Scan({"part": np.zeros((1, 4, 4, 3), np.uint16)}, meta)).camera.bit_depth
    >>> scan_sections(Scan({"part": np.zeros((1, 4, 4))}, {"camera": {"bit_depth": "12"}}))
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: scan.toml: `camera.bit_depth` must be a whole number ...
    """
    doc = {"format": "lumiform-scan", "format_version": 1, **dict(scan.meta)}
    source = "scan.toml" if scan.path is None else str(Path(scan.path) / "scan.toml")
    return validate_scan_document(doc, source=source)
