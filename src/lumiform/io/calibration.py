"""Save and load a camera calibration as TOML.

The file holds every field of :class:`lumiform.calibrate.camera.CameraCalibration`,
so a calibration written and read back compares ``==`` to the original (floats
are written with Python's shortest round-trip ``repr``)::

    format = "lumiform-camera-calibration"
    format_version = 1
    rms_px = 0.3928697948
    detector = "classic"
    flags = ["CALIB_FIX_ASPECT_RATIO", "CALIB_DISABLE_SCHUR_COMPLEMENT"]
    outlier_factor = 5.0          # absent when outlier rejection was off
    outlier_floor_px = 2.0

    [intrinsics]                  # fx, fy, cx, cy in pixels (OpenCV convention)
    fx = 535.9179…
    fy = 535.9179…
    cx = 342.299…
    cy = 235.565…
    width_px = 640
    height_px = 480

    [intrinsics.distortion]
    k1 = -0.2663…
    k2 = -0.0387…
    p1 = 0.00178…
    p2 = -0.00027…
    k3 = 0.2388…

    [board]
    columns = 9
    rows = 6
    square_mm = 25.0

    [[views]]                     # one per view used
    index = 0
    name = "left01.jpg"
    rms_px = 0.193
    rotation_vector_rad = [0.168, 0.275, 0.013]
    translation_mm = [-75.2, -108.9, 399.7]

    [[rejected]]                  # one per view left out; rms_px absent if not found
    index = 13
    name = "blurred.jpg"
    reason = "no 9x6 chessboard found …"

Writing is atomic (:func:`lumiform.io.atomic_write_bytes`). Reading validates
the document with pydantic models (:mod:`lumiform._schema`: unknown keys, wrong
types, NaN, non-positive focal lengths, sizes or square sides are refused) and
raises :class:`lumiform.errors.InputError` naming the file, the line and the
key at fault.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any, Literal

import tomli_w
from pydantic import Field, model_validator

from lumiform._schema import (
    FileModel,
    NonNegative,
    NonNegativeWhole,
    Number,
    Positive,
    PositiveWhole,
    Text,
    Triple,
    Whole,
    validate_file,
)
from lumiform.calibrate.boards import CharucoBoard, Chessboard
from lumiform.calibrate.camera import CalibrationView, CameraCalibration, RejectedView
from lumiform.camera_model import CameraIntrinsics, LensDistortion
from lumiform.errors import InputError
from lumiform.io._atomic import atomic_write_bytes
from lumiform.io.images import _read_bytes

__all__ = ["read_camera_calibration", "write_camera_calibration"]

CALIBRATION_FORMAT = "lumiform-camera-calibration"
"""Value of the ``format`` key."""

CALIBRATION_FORMAT_VERSION = 1
"""Value of the ``format_version`` key this module writes and reads."""


def _to_document(cal: CameraCalibration) -> dict[str, Any]:
    cam = cal.intrinsics
    lens = cam.distortion
    doc: dict[str, Any] = {
        "format": CALIBRATION_FORMAT,
        "format_version": CALIBRATION_FORMAT_VERSION,
        "rms_px": cal.rms_px,
        "detector": cal.detector,
        "flags": list(cal.flags),
    }
    if cal.outlier_factor is not None:
        doc["outlier_factor"] = cal.outlier_factor
    doc["outlier_floor_px"] = cal.outlier_floor_px
    doc["intrinsics"] = {
        "fx": cam.fx,
        "fy": cam.fy,
        "cx": cam.cx,
        "cy": cam.cy,
        "width_px": cam.width_px,
        "height_px": cam.height_px,
        "distortion": {"k1": lens.k1, "k2": lens.k2, "p1": lens.p1, "p2": lens.p2, "k3": lens.k3},
    }
    doc["board"] = {
        "kind": "charuco" if isinstance(cal.board, CharucoBoard) else "chessboard",
        "columns": cal.board.columns,
        "rows": cal.board.rows,
        "square_mm": cal.board.square_mm,
    }
    if isinstance(cal.board, CharucoBoard):
        doc["board"]["marker_mm"] = cal.board.marker_mm
        doc["board"]["dictionary"] = cal.board.dictionary
    doc["views"] = [
        {
            "index": v.index,
            "name": v.name,
            "rms_px": v.rms_px,
            "rotation_vector_rad": list(v.rotation_vector_rad),
            "translation_mm": list(v.translation_mm),
        }
        for v in cal.views
    ]
    rejected = []
    for r in cal.rejected:
        entry: dict[str, Any] = {"index": r.index, "name": r.name, "reason": r.reason}
        if r.rms_px is not None:
            entry["rms_px"] = r.rms_px
        rejected.append(entry)
    doc["rejected"] = rejected
    return doc


def write_camera_calibration(path: str | os.PathLike[str], calibration: CameraCalibration) -> None:
    """Write a camera calibration as TOML, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file (``.toml`` by convention); replaced if it exists. Missing
        parent folders are created.
    calibration : CameraCalibration
        From :func:`lumiform.calibrate.camera.calibrate_camera`.

    Raises
    ------
    InputError
        If `calibration` is not a CameraCalibration, holds a non-finite value,
        or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lumiform.calibrate import (CameraCalibration, CameraIntrinsics,
    ...     Chessboard, LensDistortion)
    >>> cam = CameraIntrinsics(800.0, 800.0, 320.0, 240.0, 640, 480, LensDistortion(k1=-0.1))
    >>> cal = CameraCalibration(cam, 0.25, (), (), Chessboard(9, 6, 25.0), "classic",
    ...                         ("CALIB_FIX_ASPECT_RATIO",), 5.0, 2.0)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_camera_calibration(pathlib.Path(d) / "camera.toml", cal)
    ...     back = read_camera_calibration(pathlib.Path(d) / "camera.toml")
    >>> back == cal
    True
    """
    if not isinstance(calibration, CameraCalibration):
        raise InputError(
            f"`calibration` must be a CameraCalibration; got {type(calibration).__name__}."
        )
    doc = _to_document(calibration)
    _check_finite_doc(doc, "")
    atomic_write_bytes(Path(path), tomli_w.dumps(doc).encode("utf-8"))


def _check_finite_doc(value: Any, where: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"`calibration` holds a non-finite value at `{where}`: {value!r}.")
    if isinstance(value, dict):
        for key, item in value.items():
            _check_finite_doc(item, f"{where}.{key}" if where else key)
    if isinstance(value, list):
        for k, item in enumerate(value):
            _check_finite_doc(item, f"{where}[{k}]")


class _Lens(FileModel):
    """``[intrinsics.distortion]``: OpenCV's five-coefficient model (dimensionless)."""

    k1: Number
    k2: Number
    p1: Number
    p2: Number
    k3: Number

    def record(self) -> LensDistortion:
        return LensDistortion(k1=self.k1, k2=self.k2, p1=self.p1, p2=self.p2, k3=self.k3)


class _Intrinsics(FileModel):
    """``[intrinsics]`` (and ``[camera]``, ``[projector]`` of a procam file), in pixels."""

    fx: Positive
    fy: Positive
    cx: Number
    cy: Number
    width_px: PositiveWhole
    height_px: PositiveWhole
    distortion: _Lens

    def record(self) -> CameraIntrinsics:
        return CameraIntrinsics(
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.width_px,
            self.height_px,
            self.distortion.record(),
        )


class _Board(FileModel):
    """``[board]``: inner corners and square size (mm); ChArUco adds its markers."""

    kind: Literal["chessboard", "charuco"] = "chessboard"
    columns: PositiveWhole
    rows: PositiveWhole
    square_mm: Positive
    marker_mm: Positive | None = None
    dictionary: Text | None = None

    @model_validator(mode="after")
    def _markers_with_charuco(self) -> _Board:
        charuco = self.kind == "charuco"
        for key in ("marker_mm", "dictionary"):
            if charuco and getattr(self, key) is None:
                raise ValueError(f"a charuco board needs `board.{key}`")
            if not charuco and getattr(self, key) is not None:
                raise ValueError(f"`board.{key}` applies to kind = 'charuco' only")
        return self

    def record(self) -> Chessboard | CharucoBoard:
        if self.kind == "charuco":
            assert self.marker_mm is not None and self.dictionary is not None  # validated
            return CharucoBoard(
                self.columns, self.rows, self.square_mm, self.marker_mm, self.dictionary
            )
        return Chessboard(self.columns, self.rows, self.square_mm)


class _Rejected(FileModel):
    """``[[rejected]]``: a view left out, and why."""

    index: NonNegativeWhole
    name: str
    reason: str
    rms_px: NonNegative | None = None

    def record(self) -> RejectedView:
        return RejectedView(self.index, self.name, self.reason, self.rms_px)


class _View(FileModel):
    """``[[views]]``: one view used, its residual and pose."""

    index: NonNegativeWhole
    name: str
    rms_px: NonNegative
    rotation_vector_rad: Triple
    translation_mm: Triple


class _CameraFile(FileModel):
    """A camera calibration file (the module documentation shows one)."""

    format: str
    format_version: Whole
    rms_px: NonNegative
    detector: Text
    flags: list[Text]
    outlier_factor: Positive | None = None
    outlier_floor_px: NonNegative
    intrinsics: _Intrinsics
    board: _Board
    views: list[_View] = Field(default_factory=list)
    rejected: list[_Rejected] = Field(default_factory=list)


def _load_calibration(
    path: Path, *, kind: str, writer: str, file_format: str, version: int
) -> tuple[dict[str, Any], str]:
    """Read a calibration TOML; check its format and version; return it and its text."""
    data = _read_bytes(path, f"{kind} file")

    def error(what: str) -> InputError:
        return InputError(f"{kind} file {path} {what}. Write it with {writer}, or fix it.")

    try:
        text = data.decode("utf-8")
        doc = tomllib.loads(text)
    except UnicodeDecodeError as err:
        raise error(f"is not UTF-8 text (byte {err.start})") from err
    except tomllib.TOMLDecodeError as err:
        raise error(f"is not valid TOML: {err}") from err
    if doc.get("format") != file_format:
        raise error(
            f"is not a lumiform {kind}: format = {doc.get('format')!r}, expected {file_format!r}"
        )
    if doc.get("format_version") != version:
        raise error(
            f"has format_version = {doc.get('format_version')!r}; this lumiform reads version "
            f"{version}"
        )
    return doc, text


_WRITER = "lumiform.io.write_camera_calibration (or `lumiform calibrate camera`)"


def read_camera_calibration(path: str | os.PathLike[str]) -> CameraCalibration:
    """Read a camera calibration written by :func:`write_camera_calibration`.

    Parameters
    ----------
    path : str or os.PathLike
        The TOML file.

    Returns
    -------
    CameraCalibration
        Equal (``==``) to the calibration that was written.

    Raises
    ------
    InputError
        If the file is missing or unreadable, is not UTF-8 TOML, is not a
        lumiform camera calibration (``format``), has another
        ``format_version``, or misses a key or holds a value of the wrong type
        or range (the message names the key).
    """
    p = Path(path)
    doc, text = _load_calibration(
        p,
        kind="camera calibration",
        writer=_WRITER,
        file_format=CALIBRATION_FORMAT,
        version=CALIBRATION_FORMAT_VERSION,
    )
    f = validate_file(
        _CameraFile, doc, source=str(p), text=text, fix=f"write the file again with {_WRITER}"
    )
    views = tuple(
        CalibrationView(v.index, v.name, v.rms_px, v.rotation_vector_rad, v.translation_mm)
        for v in f.views
    )
    return CameraCalibration(
        intrinsics=f.intrinsics.record(),
        rms_px=f.rms_px,
        views=views,
        rejected=tuple(r.record() for r in f.rejected),
        board=f.board.record(),
        detector=f.detector,
        flags=tuple(f.flags),
        outlier_factor=f.outlier_factor,
        outlier_floor_px=f.outlier_floor_px,
    )
