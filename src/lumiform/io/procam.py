"""Projector–camera calibrations as TOML, and folders of Gray-code chessboard poses.

Calibration file
----------------
Every field of :class:`lumiform.calibrate.procam.ProcamCalibration`, so a
calibration written and read back compares ``==`` to the original (floats are
written with Python's shortest round-trip ``repr``)::

    format = "lumiform-procam-calibration"
    format_version = 1
    camera_rms_px = 0.3677
    projector_rms_px = 0.2437
    stereo_rms_px = 0.3128
    flags = ["CALIB_DISABLE_SCHUR_COMPLEMENT", "CALIB_FIX_K3", "refine_intrinsics"]
    rotation_vector_rad = [0.0000, -0.0820, -0.0162]   # R: camera -> projector
    translation_mm = [92.8, -625.1, -238.7]            # T: X_proj = R X_cam + T

    [camera]                      # as [intrinsics] of a camera calibration file
    fx = 3446.57…
    …
    [camera.distortion]
    k1 = …
    [projector]
    …
    [projector.distortion]
    …
    [board]
    columns = 9
    rows = 7
    square_mm = 75.0

    [[views]]                     # one per pose used
    index = 0
    name = "capture_0"
    camera_rms_px = 0.197
    projector_rms_px = 0.139
    corners = 63
    rotation_vector_rad = […]
    translation_mm = […]

    [[rejected]]                  # one per pose left out
    index = 3
    name = "capture_3"
    reason = "…"

Capture folder
--------------
:func:`read_procam_captures` reads the layout of kamino410/procam-calibration
(and of ``../shared/data/sl/procam/sample_data``)::

    DIR/capture_0/graycode_00.png … graycode_41.png
    DIR/capture_1/…

one sub-folder ``capture_*`` per chessboard pose (sorted by name), in each the
frames of ``make_patterns(W, H, scheme="gray", axis="xy", white_black=True)``
in order, numbered from 00: the column bits (most significant first, each
pattern followed by its inverse), then the row bits, then white, then black.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from pydantic import Field

from lumiform._schema import (
    FileModel,
    NonNegative,
    NonNegativeWhole,
    Positive,
    PositiveWhole,
    Text,
    Triple,
    Whole,
    validate_file,
)
from lumiform.calibrate.boards import Chessboard
from lumiform.calibrate.procam import ProcamCalibration, ProcamView
from lumiform.camera_model import CameraIntrinsics
from lumiform.errors import InputError
from lumiform.io._atomic import atomic_write_bytes
from lumiform.io.calibration import _check_finite_doc, _Intrinsics, _load_calibration, _Rejected
from lumiform.io.images import read_images

__all__ = ["read_procam_calibration", "read_procam_captures", "write_procam_calibration"]

PROCAM_FORMAT = "lumiform-procam-calibration"
"""Value of the ``format`` key."""

PROCAM_FORMAT_VERSION = 1
"""Value of the ``format_version`` key this module writes and reads."""

_LENS_KEYS = ("k1", "k2", "p1", "p2", "k3")


def _intrinsics_doc(cam: CameraIntrinsics) -> dict[str, Any]:
    lens = cam.distortion
    return {
        "fx": cam.fx,
        "fy": cam.fy,
        "cx": cam.cx,
        "cy": cam.cy,
        "width_px": cam.width_px,
        "height_px": cam.height_px,
        "distortion": {k: getattr(lens, k) for k in _LENS_KEYS},
    }


def _to_document(cal: ProcamCalibration) -> dict[str, Any]:
    return {
        "format": PROCAM_FORMAT,
        "format_version": PROCAM_FORMAT_VERSION,
        "camera_rms_px": cal.camera_rms_px,
        "projector_rms_px": cal.projector_rms_px,
        "stereo_rms_px": cal.stereo_rms_px,
        "flags": list(cal.flags),
        "rotation_vector_rad": list(cal.rotation_vector_rad),
        "translation_mm": list(cal.translation_mm),
        "camera": _intrinsics_doc(cal.camera),
        "projector": _intrinsics_doc(cal.projector),
        "board": {
            "columns": cal.board.columns,
            "rows": cal.board.rows,
            "square_mm": cal.board.square_mm,
        },
        "views": [
            {
                "index": v.index,
                "name": v.name,
                "camera_rms_px": v.camera_rms_px,
                "projector_rms_px": v.projector_rms_px,
                "corners": v.corners,
                "rotation_vector_rad": list(v.rotation_vector_rad),
                "translation_mm": list(v.translation_mm),
            }
            for v in cal.views
        ],
        "rejected": [
            {"index": r.index, "name": r.name, "reason": r.reason}
            | ({} if r.rms_px is None else {"rms_px": r.rms_px})
            for r in cal.rejected
        ],
    }


def write_procam_calibration(path: str | os.PathLike[str], calibration: ProcamCalibration) -> None:
    """Write a projector–camera calibration as TOML, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file (``.toml``); replaced if it exists; parent folders created.
    calibration : ProcamCalibration
        From :func:`lumiform.calibrate.procam.calibrate_procam`.

    Raises
    ------
    InputError
        If `calibration` is not a ProcamCalibration, holds a non-finite value,
        or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lumiform.calibrate import CameraIntrinsics, Chessboard
    >>> cam = CameraIntrinsics(3000.0, 3000.0, 640.0, 512.0, 1280, 1024)
    >>> prj = CameraIntrinsics(1900.0, 1900.0, 512.0, 800.0, 1024, 768)
    >>> cal = ProcamCalibration(cam, prj, (0.1, 0.0, 0.0), (90.0, -620.0, -230.0),
    ...                         0.3, 0.2, 0.25, (), (), Chessboard(9, 7, 75.0), ())
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_procam_calibration(pathlib.Path(d) / "procam.toml", cal)
    ...     back = read_procam_calibration(pathlib.Path(d) / "procam.toml")
    >>> back == cal
    True
    """
    if not isinstance(calibration, ProcamCalibration):
        raise InputError(
            f"`calibration` must be a ProcamCalibration; got {type(calibration).__name__}."
        )
    doc = _to_document(calibration)
    _check_finite_doc(doc, "")
    atomic_write_bytes(Path(path), tomli_w.dumps(doc).encode("utf-8"))


class _ProcamBoard(FileModel):
    """``[board]``: a chessboard (inner corners, square side in mm)."""

    columns: PositiveWhole
    rows: PositiveWhole
    square_mm: Positive


class _ProcamView(FileModel):
    """``[[views]]``: one pose used, its residuals, corners and pose."""

    index: NonNegativeWhole
    name: str
    camera_rms_px: NonNegative
    projector_rms_px: NonNegative
    corners: NonNegativeWhole
    rotation_vector_rad: Triple
    translation_mm: Triple


class _ProcamFile(FileModel):
    """A projector–camera calibration file (the module documentation shows one)."""

    format: str
    format_version: Whole
    camera_rms_px: NonNegative
    projector_rms_px: NonNegative
    stereo_rms_px: NonNegative
    flags: list[Text]
    rotation_vector_rad: Triple
    translation_mm: Triple
    camera: _Intrinsics
    projector: _Intrinsics
    board: _ProcamBoard
    views: list[_ProcamView] = Field(default_factory=list)
    rejected: list[_Rejected] = Field(default_factory=list)


_WRITER = "lumiform.io.procam.write_procam_calibration (or `lumiform calibrate procam`)"


def read_procam_calibration(path: str | os.PathLike[str]) -> ProcamCalibration:
    """Read a calibration written by :func:`write_procam_calibration`.

    Parameters
    ----------
    path : str or os.PathLike
        The TOML file.

    Returns
    -------
    ProcamCalibration
        Equal (``==``) to the calibration that was written.

    Raises
    ------
    InputError
        If the file is missing, not UTF-8 TOML, not a lumiform projector-camera
        calibration (``format``), of another ``format_version``, or misses a
        key or holds a wrong value (the message names the key).
    """
    p = Path(path)
    doc, text = _load_calibration(
        p,
        kind="projector-camera calibration",
        writer=_WRITER,
        file_format=PROCAM_FORMAT,
        version=PROCAM_FORMAT_VERSION,
    )
    f = validate_file(
        _ProcamFile, doc, source=str(p), text=text, fix=f"write the file again with {_WRITER}"
    )
    views = tuple(
        ProcamView(
            v.index,
            v.name,
            v.camera_rms_px,
            v.projector_rms_px,
            v.corners,
            v.rotation_vector_rad,
            v.translation_mm,
        )
        for v in f.views
    )
    return ProcamCalibration(
        camera=f.camera.record(),
        projector=f.projector.record(),
        rotation_vector_rad=f.rotation_vector_rad,
        translation_mm=f.translation_mm,
        camera_rms_px=f.camera_rms_px,
        projector_rms_px=f.projector_rms_px,
        stereo_rms_px=f.stereo_rms_px,
        views=views,
        rejected=tuple(r.record() for r in f.rejected),
        board=Chessboard(f.board.columns, f.board.rows, f.board.square_mm),
        flags=tuple(f.flags),
    )


_FRAME = re.compile(r"graycode_(\d+)\.(png|tif|tiff|bmp|jpg|jpeg)", re.IGNORECASE)


def read_procam_captures(
    folder: str | os.PathLike[str], /, *, frames: int | None = None
) -> tuple[list[str], list[np.ndarray]]:
    """Read chessboard poses under Gray code from ``DIR/capture_*/graycode_NN.png``.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder holding one ``capture_*`` sub-folder per pose (see the
        module notes for the layout).
    frames : int, keyword-only, optional
        Frames expected per pose (``PatternSet.n_patterns``, 42 for a
        1024 × 768 projector); checked when given.

    Returns
    -------
    names : list of str
        The sub-folder names, sorted.
    stacks : list of numpy.ndarray, each (N, H, W)
        The frames of each pose in number order, gray, the files' dtype (RGB
        files are converted to gray with OpenCV's weights).

    Raises
    ------
    InputError
        If the folder is missing or holds no ``capture_*`` folder with
        ``graycode_NN`` images, numbers are missing or repeated, a pose holds
        another number of frames than `frames` or than the first pose, or an
        image cannot be read.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError(
            f"capture folder {root} does not exist or is not a folder; pass the folder that "
            "holds capture_0/, capture_1/, … with graycode_00.png … in each."
        )
    subdirs = sorted(d for d in root.iterdir() if d.is_dir() and d.name.startswith("capture_"))
    if not subdirs:
        raise InputError(
            f"capture folder {root} holds no capture_* sub-folder; lay the poses out as "
            "capture_0/graycode_00.png …, one sub-folder per chessboard pose."
        )
    names: list[str] = []
    stacks: list[np.ndarray] = []
    for sub in subdirs:
        numbered: dict[int, Path] = {}
        for f in sub.iterdir():
            m = _FRAME.fullmatch(f.name)
            if m is None:
                continue
            n = int(m.group(1))
            if n in numbered:
                raise InputError(
                    f"{sub} holds two frames numbered {n} ({numbered[n].name}, {f.name}); "
                    "keep one image per number."
                )
            numbered[n] = f
        if not numbered:
            raise InputError(f"{sub} holds no graycode_NN image; see the capture-folder layout.")
        count = max(numbered) + 1
        missing = [n for n in range(count) if n not in numbered]
        if missing:
            raise InputError(
                f"{sub} misses frames {missing[:5]}{'…' if len(missing) > 5 else ''} of "
                f"graycode_00 … graycode_{count - 1:02d}; capture the whole sequence."
            )
        expected = frames if frames is not None else (stacks[0].shape[0] if stacks else None)
        if expected is not None and count != expected:
            raise InputError(
                f"{sub} holds {count} frames but {expected} are expected (Gray-code column and "
                "row patterns with their inverses, then white and black); check the projector "
                "resolution and the capture."
            )
        stack = read_images([numbered[n] for n in range(count)])
        if stack.ndim == 4:
            weights = np.array([0.299, 0.587, 0.114])
            stack = np.rint(stack @ weights).astype(stack.dtype)
        if stacks and stack.shape[1:] != stacks[0].shape[1:]:
            raise InputError(
                f"{sub} frames are {stack.shape[2]}x{stack.shape[1]} px but those of "
                f"{subdirs[0]} are {stacks[0].shape[2]}x{stacks[0].shape[1]} px; all poses must "
                "come from one camera."
            )
        names.append(sub.name)
        stacks.append(stack)
    return names, stacks
