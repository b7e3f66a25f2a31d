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

Writing is atomic (:func:`lumiform.io.atomic_write_bytes`); reading raises
:class:`lumiform.errors.InputError` naming the file and the key at fault.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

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


class _Reader:
    """Typed access to a parsed TOML document with messages naming file and key.

    `kind` names the file in messages and `writer` what writes it, so the
    projector–camera calibration (:mod:`lumiform.io.procam`) reads with the
    same checks.
    """

    kind = "camera calibration"
    writer = "lumiform.io.write_camera_calibration (or `lumiform calibrate camera`)"

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, what: str) -> InputError:
        return InputError(
            f"{self.kind} file {self.path} {what}. Write it with {self.writer}, or fix it."
        )

    def get(
        self, table: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str
    ) -> Any:
        name = f"{where}.{key}" if where else key
        if key not in table:
            raise self.error(f"has no `{name}`")
        value = table[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        # TOML integers are acceptable where a float is expected; booleans never are.
        if isinstance(value, bool) and bool not in kinds:
            raise self.error(f"has `{name}` = {value!r}; expected {_kind_name(kinds)}")
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if not isinstance(value, kinds):
            raise self.error(f"has `{name}` = {value!r}; expected {_kind_name(kinds)}")
        return value

    def floats(
        self, table: dict[str, Any], key: str, length: int, where: str
    ) -> tuple[float, ...]:
        value = self.get(table, key, list, where)
        if len(value) != length or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            raise self.error(f"has `{where}.{key}` = {value!r}; expected {length} numbers")
        return tuple(float(v) for v in value)

    def tables(self, doc: dict[str, Any], key: str) -> list[dict[str, Any]]:
        value = doc.get(key, [])
        if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
            raise self.error(f"has `{key}` that is not an array of tables ([[{key}]])")
        return value

    def rejected_views(self, doc: dict[str, Any]) -> tuple[RejectedView, ...]:
        """The ``[[rejected]]`` tables: views left out of the calibration and why."""
        g = self.get
        return tuple(
            RejectedView(
                g(r, "index", int, f"rejected[{k}]"),
                g(r, "name", str, f"rejected[{k}]"),
                g(r, "reason", str, f"rejected[{k}]"),
                g(r, "rms_px", float, f"rejected[{k}]") if "rms_px" in r else None,
            )
            for k, r in enumerate(self.tables(doc, "rejected"))
        )

    def flags(self, doc: dict[str, Any]) -> list[str]:
        """The ``flags`` array of OpenCV calibration flag names."""
        flags = self.get(doc, "flags", list, "")
        if not all(isinstance(f, str) for f in flags):
            raise self.error(f"has `flags` = {flags!r}; expected an array of strings")
        return flags


def _kind_name(kinds: tuple[type, ...]) -> str:
    names = {
        float: "a number",
        int: "an integer",
        str: "a string",
        list: "an array",
        dict: "a table",
    }
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _triple(values: tuple[float, ...]) -> tuple[float, float, float]:
    """A length-3 tuple (already checked by the reader) typed as such."""
    return (values[0], values[1], values[2])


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
    reader = _Reader(p)
    data = _read_bytes(p, "camera calibration file")
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise reader.error(f"is not UTF-8 text (byte {err.start})") from err
    except tomllib.TOMLDecodeError as err:
        raise reader.error(f"is not valid TOML: {err}") from err
    if doc.get("format") != CALIBRATION_FORMAT:
        raise reader.error(
            f"is not a lumiform camera calibration: format = {doc.get('format')!r}, "
            f"expected {CALIBRATION_FORMAT!r}"
        )
    version = doc.get("format_version")
    if version != CALIBRATION_FORMAT_VERSION:
        raise reader.error(
            f"has format_version = {version!r}; this lumiform reads version "
            f"{CALIBRATION_FORMAT_VERSION}"
        )
    g = reader.get
    try:
        intr = g(doc, "intrinsics", dict, "")
        dist = g(intr, "distortion", dict, "intrinsics")
        lens = LensDistortion(
            **{
                k: g(dist, k, float, "intrinsics.distortion")
                for k in ("k1", "k2", "p1", "p2", "k3")
            }
        )
        cam = CameraIntrinsics(
            g(intr, "fx", float, "intrinsics"),
            g(intr, "fy", float, "intrinsics"),
            g(intr, "cx", float, "intrinsics"),
            g(intr, "cy", float, "intrinsics"),
            g(intr, "width_px", int, "intrinsics"),
            g(intr, "height_px", int, "intrinsics"),
            lens,
        )
        brd = g(doc, "board", dict, "")
        kind = brd.get("kind", "chessboard")
        board: Chessboard | CharucoBoard
        if kind == "charuco":
            board = CharucoBoard(
                g(brd, "columns", int, "board"),
                g(brd, "rows", int, "board"),
                g(brd, "square_mm", float, "board"),
                g(brd, "marker_mm", float, "board"),
                g(brd, "dictionary", str, "board"),
            )
        elif kind == "chessboard":
            board = Chessboard(
                g(brd, "columns", int, "board"),
                g(brd, "rows", int, "board"),
                g(brd, "square_mm", float, "board"),
            )
        else:
            raise InputError(f"{p}: [board] kind must be 'chessboard' or 'charuco'; got {kind!r}.")
        views = tuple(
            CalibrationView(
                g(v, "index", int, f"views[{k}]"),
                g(v, "name", str, f"views[{k}]"),
                g(v, "rms_px", float, f"views[{k}]"),
                _triple(reader.floats(v, "rotation_vector_rad", 3, f"views[{k}]")),
                _triple(reader.floats(v, "translation_mm", 3, f"views[{k}]")),
            )
            for k, v in enumerate(reader.tables(doc, "views"))
        )
        rejected = reader.rejected_views(doc)
        flags = reader.flags(doc)
        factor = g(doc, "outlier_factor", float, "") if "outlier_factor" in doc else None
        return CameraCalibration(
            intrinsics=cam,
            rms_px=g(doc, "rms_px", float, ""),
            views=views,
            rejected=rejected,
            board=board,
            detector=g(doc, "detector", str, ""),
            flags=tuple(flags),
            outlier_factor=factor,
            outlier_floor_px=g(doc, "outlier_floor_px", float, ""),
        )
    except InputError as err:
        if str(p) in str(err):
            raise
        raise reader.error(f"holds an invalid value: {err}") from err
