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
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from lumiform.calibrate.boards import Chessboard
from lumiform.calibrate.procam import ProcamCalibration, ProcamView
from lumiform.camera_model import CameraIntrinsics, LensDistortion
from lumiform.errors import InputError
from lumiform.io._atomic import atomic_write_bytes
from lumiform.io.calibration import _check_finite_doc
from lumiform.io.calibration import _Reader as _CalibrationReader
from lumiform.io.images import _read_bytes, read_images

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


class _Reader(_CalibrationReader):
    """The camera-calibration reader's checks, with this file's name and writer."""

    kind = "projector-camera calibration"
    writer = "lumiform.io.procam.write_procam_calibration (or `lumiform calibrate procam`)"

    def triple(self, table: dict[str, Any], key: str, where: str) -> tuple[float, float, float]:
        value = self.get(table, key, list, where)
        if len(value) != 3 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            name = f"{where}.{key}" if where else key
            raise self.error(f"has `{name}` = {value!r}; expected 3 numbers")
        return (float(value[0]), float(value[1]), float(value[2]))

    def intrinsics(self, doc: dict[str, Any], key: str) -> CameraIntrinsics:
        table = self.get(doc, key, dict, "")
        dist = self.get(table, "distortion", dict, key)
        lens = LensDistortion(
            **{k: self.get(dist, k, float, f"{key}.distortion") for k in _LENS_KEYS}
        )
        return CameraIntrinsics(
            self.get(table, "fx", float, key),
            self.get(table, "fy", float, key),
            self.get(table, "cx", float, key),
            self.get(table, "cy", float, key),
            self.get(table, "width_px", int, key),
            self.get(table, "height_px", int, key),
            lens,
        )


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
    reader = _Reader(p)
    data = _read_bytes(p, "projector-camera calibration file")
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise reader.error(f"is not UTF-8 text (byte {err.start})") from err
    except tomllib.TOMLDecodeError as err:
        raise reader.error(f"is not valid TOML: {err}") from err
    if doc.get("format") != PROCAM_FORMAT:
        raise reader.error(
            f"is not a lumiform projector-camera calibration: format = {doc.get('format')!r}, "
            f"expected {PROCAM_FORMAT!r}"
        )
    if doc.get("format_version") != PROCAM_FORMAT_VERSION:
        raise reader.error(
            f"has format_version = {doc.get('format_version')!r}; this lumiform reads version "
            f"{PROCAM_FORMAT_VERSION}"
        )
    g = reader.get
    try:
        brd = g(doc, "board", dict, "")
        board = Chessboard(
            g(brd, "columns", int, "board"),
            g(brd, "rows", int, "board"),
            g(brd, "square_mm", float, "board"),
        )
        views = tuple(
            ProcamView(
                g(v, "index", int, f"views[{k}]"),
                g(v, "name", str, f"views[{k}]"),
                g(v, "camera_rms_px", float, f"views[{k}]"),
                g(v, "projector_rms_px", float, f"views[{k}]"),
                g(v, "corners", int, f"views[{k}]"),
                reader.triple(v, "rotation_vector_rad", f"views[{k}]"),
                reader.triple(v, "translation_mm", f"views[{k}]"),
            )
            for k, v in enumerate(reader.tables(doc, "views"))
        )
        rejected = reader.rejected_views(doc)
        flags = reader.flags(doc)
        return ProcamCalibration(
            camera=reader.intrinsics(doc, "camera"),
            projector=reader.intrinsics(doc, "projector"),
            rotation_vector_rad=reader.triple(doc, "rotation_vector_rad", ""),
            translation_mm=reader.triple(doc, "translation_mm", ""),
            camera_rms_px=g(doc, "camera_rms_px", float, ""),
            projector_rms_px=g(doc, "projector_rms_px", float, ""),
            stereo_rms_px=g(doc, "stereo_rms_px", float, ""),
            views=views,
            rejected=rejected,
            board=board,
            flags=tuple(flags),
        )
    except InputError as err:
        if str(p) in str(err):
            raise
        raise reader.error(f"holds an invalid value: {err}") from err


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
