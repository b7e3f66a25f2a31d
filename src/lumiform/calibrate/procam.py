"""Projector–camera calibration from a chessboard seen under Gray code (Moreno & Taubin).

The projector is modelled as an inverse camera: a pinhole with the same
five-coefficient Brown–Conrady lens model as the camera
(:class:`~lumiform.camera_model.CameraIntrinsics`). It cannot see the board,
so the board's corners are *transferred* into projector pixels through the
structured light the projector casts on the board. Per chessboard pose:

1. decode the Gray code (columns and rows, each pattern followed by its
   inverse) into a projector column ``u`` and row ``v`` per camera pixel
   (:func:`lumiform.structured.decode`); pixels whose white − black difference
   is at most `black_threshold`, or whose weakest bit differs from its inverse
   by less than `white_threshold`, are left out (the two thresholds of
   OpenCV's ``GrayCodePattern``);
2. find the board's inner corners in the camera image of the white frame
   (:func:`~lumiform.calibrate.boards.detect_chessboard`);
3. in a ``(2h+1) × (2h+1)`` camera window around each corner fit a *local
   homography* ``H`` from camera pixels ``(x, y)`` to the decoded projector
   pixels ``(u, v)``, robustly (RANSAC, then least squares on the inliers), and
   map the sub-pixel corner through it
   (:func:`lumiform.calibrate.projector_corners.projector_corners`): the
   corner's projector coordinates, with the sub-pixel precision the integer
   codes alone do not have;
4. calibrate the camera (all corners) and the projector (the transferred
   corners) each with Zhang's method (``cv2.calibrateCamera``), then the pair
   (``cv2.stereoCalibrateExtended``): the rotation ``R`` and translation ``T``
   with ``X_projector = R · X_camera + T`` and, by default, a joint refinement
   of all intrinsics as well (:func:`calibrate_procam`).

Pixel coordinates follow OpenCV (``(x, y)`` = ``(column, row)``, pixel centres
at integers) for both devices, as in :mod:`lumiform.calibrate.camera`; so does
the 3-D frame: camera at the origin, x right, y down, z forward, millimetres.

References
----------
D. Moreno and G. Taubin, "Simple, accurate, and robust projector-camera
calibration", 2nd Int. Conf. on 3D Imaging, Modeling, Processing,
Visualization and Transmission (3DIMPVT), 464–471, 2012.
https://doi.org/10.1109/3DIMPVT.2012.77

Z. Zhang, "A flexible new technique for camera calibration", IEEE TPAMI 22(11),
1330–1334, 2000. https://doi.org/10.1109/34.888718
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from lumiform._checks import as_float, check_positive, shape_str
from lumiform.calibrate.boards import Chessboard, detect_chessboard
from lumiform.calibrate.camera import RejectedView
from lumiform.calibrate.projector_corners import _check_xy, projector_corners
from lumiform.camera_model import CameraIntrinsics, LensDistortion
from lumiform.errors import CalibrationError, InputError
from lumiform.structured.decode import decode
from lumiform.structured.patterns import PatternSet

__all__ = [
    "ProcamCalibration",
    "ProcamView",
    "calibrate_procam",
    "calibrate_procam_from_corners",
    "parse_size",
    "procam_report",
]

#: Fewest usable poses :func:`calibrate_procam` accepts (Zhang's method needs
#: three views of a plane to fix five intrinsics per device).
MIN_VIEWS = 3

_ITER_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)


# --------------------------------------------------------------------------- records


def _triple(values: Any, name: str) -> tuple[float, float, float]:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.size != 3 or not np.all(np.isfinite(arr)):
        raise InputError(f"`{name}` must be 3 finite numbers; got {values!r}.")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class ProcamView:
    """One chessboard pose used by :func:`calibrate_procam`.

    Attributes
    ----------
    index : int
        Position of the pose in the input sequence.
    name : str
        Its name (folder name, or ``"view <index>"``).
    camera_rms_px : float
        RMS reprojection error of the board's corners in the camera image,
        with the final calibration, pixels.
    projector_rms_px : float
        RMS reprojection error of the transferred corners in the projector
        image, with the final calibration (board pose from the camera and
        ``R, T``), projector pixels.
    corners : int
        Corners of this pose used for the projector (those with enough decoded
        pixels around them).
    rotation_vector_rad, translation_mm : tuple of 3 float
        Board pose in the camera frame (OpenCV ``rvec``, ``tvec``).
    """

    index: int
    name: str
    camera_rms_px: float
    projector_rms_px: float
    corners: int
    rotation_vector_rad: tuple[float, float, float]
    translation_mm: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "index", int(self.index))
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "camera_rms_px", float(self.camera_rms_px))
        object.__setattr__(self, "projector_rms_px", float(self.projector_rms_px))
        object.__setattr__(self, "corners", int(self.corners))
        object.__setattr__(
            self, "rotation_vector_rad", _triple(self.rotation_vector_rad, "rotation_vector_rad")
        )
        object.__setattr__(self, "translation_mm", _triple(self.translation_mm, "translation_mm"))


@dataclass(frozen=True)
class ProcamCalibration:
    """A calibrated camera–projector pair (result of :func:`calibrate_procam`).

    Records compare equal field by field, so a calibration saved and loaded
    again (:func:`lumiform.io.procam.read_procam_calibration`) is ``==`` the
    original.

    Attributes
    ----------
    camera : CameraIntrinsics
        Camera intrinsics and lens model.
    projector : CameraIntrinsics
        Projector intrinsics and lens model (inverse camera; its principal
        point often lies outside the image, as projectors shift their image
        upward).
    rotation_vector_rad : tuple of 3 float
        Rodrigues vector of ``R``, which takes camera coordinates to projector
        coordinates: ``X_projector = R · X_camera + T``.
    translation_mm : tuple of 3 float
        ``T``, millimetres.
    camera_rms_px, projector_rms_px : float
        RMS reprojection error per device over all used poses, with the final
        parameters (pixels of that device).
    stereo_rms_px : float
        RMS over both devices together (``cv2.stereoCalibrateExtended``'s
        return value).
    views : tuple of ProcamView
        Poses used, in input order.
    rejected : tuple of RejectedView
        Poses left out, and why.
    board : Chessboard
        The target.
    flags : tuple of str
        Calibration settings (``cv2`` flag names, ``"refine_intrinsics"``).

    Examples
    --------
    >>> cam = CameraIntrinsics(3000.0, 3000.0, 640.0, 512.0, 1280, 1024)
    >>> prj = CameraIntrinsics(1900.0, 1900.0, 512.0, 800.0, 1024, 768)
    >>> cal = ProcamCalibration(cam, prj, (0.1, 0.0, 0.0), (90.0, -620.0, -230.0),
    ...                         0.3, 0.2, 0.25, (), (), Chessboard(9, 7, 75.0), ())
    >>> round(cal.baseline_mm, 3)
    667.383
    >>> cal.rotation_matrix().shape
    (3, 3)
    """

    camera: CameraIntrinsics
    projector: CameraIntrinsics
    rotation_vector_rad: tuple[float, float, float]
    translation_mm: tuple[float, float, float]
    camera_rms_px: float
    projector_rms_px: float
    stereo_rms_px: float
    views: tuple[ProcamView, ...]
    rejected: tuple[RejectedView, ...]
    board: Chessboard
    flags: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("camera", "projector"):
            if not isinstance(getattr(self, name), CameraIntrinsics):
                raise InputError(
                    f"`{name}` must be a CameraIntrinsics; "
                    f"got {type(getattr(self, name)).__name__}."
                )
        if not isinstance(self.board, Chessboard):
            raise InputError(f"`board` must be a Chessboard; got {type(self.board).__name__}.")
        object.__setattr__(
            self, "rotation_vector_rad", _triple(self.rotation_vector_rad, "rotation_vector_rad")
        )
        object.__setattr__(self, "translation_mm", _triple(self.translation_mm, "translation_mm"))
        for name in ("camera_rms_px", "projector_rms_px", "stereo_rms_px"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise InputError(f"`{name}` must be finite and >= 0; got {value!r}.")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "views", tuple(self.views))
        object.__setattr__(self, "rejected", tuple(self.rejected))
        object.__setattr__(self, "flags", tuple(str(f) for f in self.flags))

    def rotation_matrix(self) -> np.ndarray:
        """``R`` as a 3 × 3 matrix (camera → projector)."""
        rmat, _ = cv2.Rodrigues(np.asarray(self.rotation_vector_rad, dtype=np.float64))
        return np.asarray(rmat, dtype=np.float64)

    @property
    def baseline_mm(self) -> float:
        """Distance between the camera and projector centres, ``|T|``, mm."""
        return float(np.linalg.norm(self.translation_mm))

    @property
    def projector_center_mm(self) -> np.ndarray:
        """Projector centre in the camera frame, ``−Rᵀ T``, shape ``(3,)``, mm."""
        return -self.rotation_matrix().T @ np.asarray(self.translation_mm, dtype=np.float64)

    @property
    def per_view_rms_px(self) -> np.ndarray:
        """``(V, 2)``: camera and projector RMS of each used pose, pixels."""
        return np.array(
            [[v.camera_rms_px, v.projector_rms_px] for v in self.views], dtype=np.float64
        ).reshape(-1, 2)


# --------------------------------------------------------------------------- local homographies


# --------------------------------------------------------------------------- calibration


def _calibrate_one(
    objects: list[np.ndarray],
    points: list[np.ndarray],
    size: tuple[int, int],
    flags: int,
    what: str,
) -> tuple[float, np.ndarray, np.ndarray]:
    try:
        rms, K, dist, _, _ = cv2.calibrateCamera(
            [o.astype(np.float64) for o in objects],
            [p.astype(np.float64).reshape(-1, 1, 2) for p in points],
            size,
            None,
            None,
            flags=flags,
        )
    except cv2.error as err:
        raise CalibrationError(
            f"cv2.calibrateCamera failed for the {what} on {len(points)} poses: {err.err or err}. "
            "Check that the poses show the board at several tilts."
        ) from err
    K = np.asarray(K, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64).reshape(-1)[:5]
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(dist)) and math.isfinite(rms)):
        raise CalibrationError(
            f"the {what} calibration is degenerate (non-finite result from {len(points)} "
            "poses); tilt the board more between poses."
        )
    return float(rms), K, dist


def _flag_bits(fix_k3: bool, zero_tangent_dist: bool, aspect_ratio_fixed: bool) -> int:
    flags = cv2.CALIB_DISABLE_SCHUR_COMPLEMENT
    if fix_k3:
        flags |= cv2.CALIB_FIX_K3
    if zero_tangent_dist:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    if aspect_ratio_fixed:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    return flags


def _as3(values: Any) -> tuple[float, float, float]:
    arr = np.asarray(values, dtype=np.float64).reshape(3)
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _rms(residual: np.ndarray) -> float:
    return math.sqrt(float(np.mean(np.sum(residual.reshape(-1, 2) ** 2, axis=1))))


def calibrate_procam_from_corners(
    camera_corners_xy_px: Sequence[Any],
    projector_corners_xy_px: Sequence[Any],
    /,
    *,
    board: Chessboard,
    camera_size_px: tuple[int, int],
    projector_size_px: tuple[int, int],
    projector_ok: Sequence[Any] | None = None,
    names: Sequence[str] | None = None,
    rejected: Sequence[RejectedView] = (),
    refine_intrinsics: bool = True,
    fix_k3: bool = False,
    zero_tangent_dist: bool = False,
) -> ProcamCalibration:
    """Calibrate a camera–projector pair from board corners seen by both devices.

    Parameters
    ----------
    camera_corners_xy_px : sequence of array_like, each (N, 2)
        Per pose, all ``board.corner_count`` corners in the camera image, in
        the board's row-major order.
    projector_corners_xy_px : sequence of array_like, each (N, 2)
        Per pose, the same corners in projector pixels (NaN where unknown).
    board : Chessboard, keyword-only
    camera_size_px, projector_size_px : tuple of int, keyword-only
        ``(width, height)`` of each device.
    projector_ok : sequence of array_like of bool, keyword-only, optional
        Per pose, which projector corners to use; default the finite ones.
    names : sequence of str, keyword-only, optional
        One name per pose.
    rejected : sequence of RejectedView, keyword-only
        Poses already left out (carried into the result).
    refine_intrinsics : bool, keyword-only
        True (default): the final stereo step refines all intrinsics together
        with ``R, T`` (``CALIB_USE_INTRINSIC_GUESS``). False keeps each
        device's own calibration and estimates ``R, T`` only
        (``CALIB_FIX_INTRINSIC``, as kamino410's implementation).
    fix_k3, zero_tangent_dist : bool, keyword-only
        Fix ``k3 = 0`` / ``p1 = p2 = 0`` for both devices (advisable with few
        poses).

    Returns
    -------
    ProcamCalibration

    Raises
    ------
    InputError
        Inconsistent lengths or shapes.
    CalibrationError
        Fewer than 3 poses, fewer than 6 projector corners in a pose, or OpenCV
        failing.

    Examples
    --------
    >>> import numpy as np, cv2
    >>> board = Chessboard(6, 5, 30.0)
    >>> Kc = np.array([[1000.0, 0, 320], [0, 1000, 240], [0, 0, 1]])
    >>> Kp = np.array([[900.0, 0, 400], [0, 900, 500], [0, 0, 1]])
    >>> R, T = cv2.Rodrigues(np.array([0.0, 0.2, 0.0]))[0], np.array([-150.0, 0.0, 10.0])
    >>> cams, prjs = [], []
    >>> for r, t in [((0.3, 0, 0), (-80, -60, 700)), ((0, 0.35, 0.1), (-70, -50, 650)),
    ...              ((-0.25, 0.2, 0), (-90, -70, 750)), ((0.2, -0.3, 0), (-60, -60, 800))]:
    ...     r, t = np.array(r, float), np.array(t, float)
    ...     xy, _ = cv2.projectPoints(board.object_points_mm(), r, t, Kc, None)
    ...     Rb = cv2.Rodrigues(r)[0]
    ...     rp = cv2.Rodrigues(R @ Rb)[0]
    ...     uv, _ = cv2.projectPoints(board.object_points_mm(), rp, R @ t + T, Kp, None)
    ...     cams.append(xy.reshape(-1, 2)); prjs.append(uv.reshape(-1, 2))
    >>> cal = calibrate_procam_from_corners(cams, prjs, board=board, camera_size_px=(640, 480),
    ...     projector_size_px=(800, 600), fix_k3=True, zero_tangent_dist=True)
    >>> round(cal.camera.fx, 1), round(cal.projector.fx, 1), round(cal.baseline_mm, 2)
    (1000.0, 900.0, 150.33)
    """
    if not isinstance(board, Chessboard):
        raise InputError(f"`board` must be a Chessboard; got {type(board).__name__}.")
    cams = [_check_xy(c, f"camera_corners_xy_px[{k}]") for k, c in enumerate(camera_corners_xy_px)]
    prjs = [
        as_float(p, f"projector_corners_xy_px[{k}]").astype(np.float64).reshape(-1, 2)
        for k, p in enumerate(projector_corners_xy_px)
    ]
    if len(prjs) != len(cams):
        raise InputError(
            f"`projector_corners_xy_px` must hold one array per pose ({len(cams)}); "
            f"got {len(prjs)}."
        )
    labels = [f"view {k}" for k in range(len(cams))] if names is None else [str(n) for n in names]
    if len(labels) != len(cams):
        raise InputError(f"`names` must have one name per pose ({len(cams)}); got {len(labels)}.")
    rejected = tuple(rejected)
    if len(cams) < MIN_VIEWS:
        detail = "; ".join(f"{r.name}: {r.reason}" for r in rejected)
        raise CalibrationError(
            f"a projector–camera calibration needs at least {MIN_VIEWS} usable chessboard poses; "
            f"got {len(cams)}" + (f" (left out: {detail})" if detail else "") + ". Capture more "
            "poses of the board at different tilts, each wholly in view of the camera and lit by "
            "the projector."
        )
    obj = board.object_points_mm()
    oks: list[np.ndarray] = []
    for k, (c, p) in enumerate(zip(cams, prjs, strict=True)):
        if c.shape[0] != board.corner_count or p.shape[0] != board.corner_count:
            raise InputError(
                f"pose {labels[k]!r} has {c.shape[0]} camera and {p.shape[0]} projector corners; "
                f"the board ({board.describe()}) has {board.corner_count}."
            )
        mask = np.all(np.isfinite(p), axis=1)
        if projector_ok is not None:
            mask &= np.asarray(projector_ok[k], dtype=bool).reshape(-1)
        if mask.sum() < 6:
            raise CalibrationError(
                f"pose {labels[k]!r} has only {int(mask.sum())} corners with projector "
                "coordinates (need 6); light the whole board with the projector."
            )
        oks.append(mask)
    for name, size in (
        ("camera_size_px", camera_size_px),
        ("projector_size_px", projector_size_px),
    ):
        if len(tuple(size)) != 2 or min(int(s) for s in size) < 2:
            raise InputError(f"`{name}` must be (width, height) in pixels; got {size!r}.")
    cam_size = (int(camera_size_px[0]), int(camera_size_px[1]))
    prj_size = (int(projector_size_px[0]), int(projector_size_px[1]))
    bits = _flag_bits(bool(fix_k3), bool(zero_tangent_dist), False)

    # Each device on its own (Zhang), then the pair.
    _, Kc, dc = _calibrate_one([obj] * len(cams), cams, cam_size, bits, "camera")
    objs = [obj[m] for m in oks]
    _, Kp, dp = _calibrate_one(
        objs, [p[m] for p, m in zip(prjs, oks, strict=True)], prj_size, bits, "projector"
    )
    cam_pts = [c[m].astype(np.float64).reshape(-1, 1, 2) for c, m in zip(cams, oks, strict=True)]
    prj_pts = [p[m].astype(np.float64).reshape(-1, 1, 2) for p, m in zip(prjs, oks, strict=True)]
    stereo_flags = bits | (
        cv2.CALIB_USE_INTRINSIC_GUESS if refine_intrinsics else cv2.CALIB_FIX_INTRINSIC
    )
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-10)
    try:
        out = cv2.stereoCalibrateExtended(
            [o.astype(np.float64) for o in objs],
            cam_pts,
            prj_pts,
            Kc.copy(),
            dc.copy(),
            Kp.copy(),
            dp.copy(),
            cam_size,
            np.eye(3),
            np.zeros((3, 1)),
            flags=stereo_flags,
            criteria=criteria,
        )
    except cv2.error as err:
        raise CalibrationError(
            f"cv2.stereoCalibrateExtended failed on {len(cams)} poses: {err.err or err}."
        ) from err
    rms = float(out[0])
    Kc, dc, Kp, dp = (np.asarray(a, dtype=np.float64) for a in out[1:5])
    dc, dp = dc.reshape(-1)[:5], dp.reshape(-1)[:5]
    R = np.asarray(out[5], dtype=np.float64)
    T = np.asarray(out[6], dtype=np.float64).reshape(3)
    rvecs, tvecs = out[9], out[10]
    if not (math.isfinite(rms) and np.all(np.isfinite(R)) and np.all(np.isfinite(T))):
        raise CalibrationError("the stereo calibration diverged (non-finite result).")

    views = []
    cam_res, prj_res = [], []
    for k in range(len(cams)):
        rb = np.asarray(rvecs[k], dtype=np.float64).reshape(3)
        tb = np.asarray(tvecs[k], dtype=np.float64).reshape(3)
        xy, _ = cv2.projectPoints(obj, rb, tb, Kc, dc)
        rc = xy.reshape(-1, 2) - cams[k]
        rp_vec, _ = cv2.Rodrigues(R @ cv2.Rodrigues(rb)[0])
        uv, _ = cv2.projectPoints(objs[k], rp_vec, R @ tb + T, Kp, dp)
        rpj = uv.reshape(-1, 2) - prjs[k][oks[k]]
        cam_res.append(rc)
        prj_res.append(rpj)
        views.append(
            ProcamView(k, labels[k], _rms(rc), _rms(rpj), int(oks[k].sum()), _as3(rb), _as3(tb))
        )
    flag_names = ["CALIB_DISABLE_SCHUR_COMPLEMENT"]
    if fix_k3:
        flag_names.append("CALIB_FIX_K3")
    if zero_tangent_dist:
        flag_names.append("CALIB_ZERO_TANGENT_DIST")
    flag_names.append("refine_intrinsics" if refine_intrinsics else "CALIB_FIX_INTRINSIC")
    rvec, _ = cv2.Rodrigues(R)
    return ProcamCalibration(
        camera=CameraIntrinsics.from_opencv(Kc, dc, cam_size),
        projector=CameraIntrinsics.from_opencv(Kp, dp, prj_size),
        rotation_vector_rad=_as3(rvec),
        translation_mm=_as3(T),
        camera_rms_px=_rms(np.concatenate(cam_res)),
        projector_rms_px=_rms(np.concatenate(prj_res)),
        stereo_rms_px=rms,
        views=tuple(views),
        rejected=rejected,
        board=board,
        flags=tuple(flag_names),
    )


def _lit_mask(captures: np.ndarray, patterns: PatternSet, black_threshold: float) -> np.ndarray:
    white = captures[patterns.index("white")].astype(np.float64)
    black = captures[patterns.index("black")].astype(np.float64)
    return (white - black) > black_threshold


def calibrate_procam(
    captures: Sequence[Any],
    patterns: PatternSet,
    /,
    *,
    board: Chessboard,
    names: Sequence[str] | None = None,
    white_threshold: float = 5.0,
    black_threshold: float = 40.0,
    half_window_px: int | None = None,
    ransac_px: float = 1.5,
    min_corner_fraction: float = 0.5,
    refine_intrinsics: bool = True,
    fix_k3: bool = True,
    zero_tangent_dist: bool = False,
) -> ProcamCalibration:
    """Calibrate a camera–projector pair from chessboard poses under Gray code.

    Parameters
    ----------
    captures : sequence of numpy.ndarray, each (N, H, W)
        Per chessboard pose, the camera frames of `patterns` in order (8- or
        16-bit or float gray images). Not modified.
    patterns : PatternSet
        Gray code with ``axis="xy"`` and white and black frames:
        ``make_patterns(width, height, scheme="gray", axis="xy",
        white_black=True)`` for a ``width × height`` projector (OpenCV's
        ``GrayCodePattern`` layout followed by white and black).
    board : Chessboard, keyword-only
        The printed target (inner corners, square size).
    names : sequence of str, keyword-only, optional
        One name per pose (folder names) for the report.
    white_threshold : float, keyword-only
        A pixel decodes only if every pattern differs from its inverse by at
        least this much, capture units (OpenCV's ``whiteThreshold``; 5 as in
        kamino410's tool).
    black_threshold : float, keyword-only
        A pixel is used only if white − black exceeds this, capture units
        (OpenCV's ``blackThreshold``; 40 as in kamino410's tool).
    half_window_px : int, keyword-only, optional
        Half side of the local-homography window; default ``ceil(W / 180)``
        for a camera ``W`` pixels wide (8 at 1280).
    ransac_px : float, keyword-only
        RANSAC threshold of the local homographies, projector pixels.
    min_corner_fraction : float, keyword-only
        A pose is left out when fewer than this fraction of its corners get
        projector coordinates.
    refine_intrinsics, fix_k3, zero_tangent_dist : bool, keyword-only
        See :func:`calibrate_procam_from_corners`. `fix_k3` is True by default
        here: a few poses of a narrow-angle camera do not determine ``k3`` (on
        the three real poses of ``sl/procam`` it comes out at 1170 when free,
        with ``k2 = −44``, a lens model that explodes outside the board; the
        focal lengths and ``T`` move by less than 0.2 %).

    Returns
    -------
    ProcamCalibration

    Raises
    ------
    InputError
        For a pattern set that is not Gray code ``"xy"`` with white/black,
        captures of the wrong shape, or bad options.
    CalibrationError
        When fewer than 3 poses are usable; the message names each pose left
        out and why (board not found in the white frame, too few decoded
        pixels around its corners, nothing decoded).
    """
    if not isinstance(patterns, PatternSet):
        raise InputError(
            f"`patterns` must be a PatternSet from make_patterns; got {type(patterns).__name__}."
        )
    if patterns.scheme != "gray" or patterns.axis != "xy" or "white" not in patterns.roles:
        raise InputError(
            "`patterns` must be Gray code of projector columns and rows with white and black "
            "frames: make_patterns(width, height, scheme='gray', axis='xy', white_black=True); "
            f"got scheme {patterns.scheme!r}, axis {patterns.axis!r}, roles {patterns.roles[-2:]}."
        )
    if not isinstance(board, Chessboard):
        raise InputError(f"`board` must be a Chessboard; got {type(board).__name__}.")
    stacks = list(captures)
    if not stacks:
        raise InputError("`captures` is empty; pass at least 3 chessboard poses.")
    labels = (
        [f"view {k}" for k in range(len(stacks))] if names is None else [str(n) for n in names]
    )
    if len(labels) != len(stacks):
        raise InputError(
            f"`names` must have one name per pose ({len(stacks)}); got {len(labels)}."
        )
    white_thr = check_positive(white_threshold, "white_threshold", allow_zero=True)
    black_thr = check_positive(black_threshold, "black_threshold", allow_zero=True)
    frac = float(min_corner_fraction)
    if not 0.0 < frac <= 1.0:
        raise InputError(f"`min_corner_fraction` must be in (0, 1]; got {min_corner_fraction!r}.")
    proj_h, proj_w = patterns.shape
    shape0 = None
    cams: list[np.ndarray] = []
    prjs: list[np.ndarray] = []
    used: list[str] = []
    rejected: list[RejectedView] = []
    for k, stack in enumerate(stacks):
        arr = np.asarray(stack)
        if arr.ndim != 3 or arr.shape[0] != patterns.n_patterns:
            raise InputError(
                f"pose {labels[k]!r}: captures must have shape (N, H, W) with N = "
                f"{patterns.n_patterns} frames ({2 * patterns.bits[0]} column, "
                f"{2 * patterns.bits[1]} row Gray-code frames, white, black); got "
                f"{shape_str(arr.shape)}."
            )
        if shape0 is None:
            shape0 = arr.shape[1:]
        elif arr.shape[1:] != shape0:
            raise InputError(
                f"pose {labels[k]!r} is {arr.shape[2]}x{arr.shape[1]} px but the first pose is "
                f"{shape0[1]}x{shape0[0]} px; all poses must come from one camera."
            )
        det = detect_chessboard(arr[patterns.index("white")], board=board)
        if not det.found:
            rejected.append(RejectedView(k, labels[k], f"in the white frame: {det.reason}"))
            continue
        fs = float(np.iinfo(arr.dtype).max) if arr.dtype.kind in "iu" else 1.0
        try:
            res = decode(arr, patterns, min_modulation=0.5 * white_thr / fs, dark_threshold=0.0)
        except InputError as err:
            rejected.append(RejectedView(k, labels[k], f"Gray code not decoded: {err}"))
            continue
        maps = np.where(_lit_mask(arr, patterns, black_thr), res.projector_px, np.nan)
        h = math.ceil(arr.shape[2] / 180) if half_window_px is None else half_window_px
        pc = projector_corners(maps, det.corners_xy_px, half_window_px=h, ransac_px=ransac_px)
        n_ok = int(pc.ok.sum())
        if n_ok < max(6, math.ceil(frac * board.corner_count)):
            worst = next((r for r in pc.reason if r), "")
            rejected.append(
                RejectedView(
                    k,
                    labels[k],
                    f"only {n_ok} of {board.corner_count} corners got projector coordinates "
                    f"(e.g. {worst}); check that the projector lights the whole board and the "
                    "thresholds",
                )
            )
            continue
        cams.append(det.corners_xy_px)
        prjs.append(pc.projector_xy_px)
        used.append(labels[k])
    assert shape0 is not None
    # Rejected poses keep their input index; the used ones are renumbered below.
    cal = calibrate_procam_from_corners(
        cams,
        prjs,
        board=board,
        camera_size_px=(int(shape0[1]), int(shape0[0])),
        projector_size_px=(proj_w, proj_h),
        names=used,
        rejected=rejected,
        refine_intrinsics=refine_intrinsics,
        fix_k3=fix_k3,
        zero_tangent_dist=zero_tangent_dist,
    )
    index = [labels.index(n) for n in used]
    views = tuple(
        ProcamView(
            index[j],
            v.name,
            v.camera_rms_px,
            v.projector_rms_px,
            v.corners,
            v.rotation_vector_rad,
            v.translation_mm,
        )
        for j, v in enumerate(cal.views)
    )
    return ProcamCalibration(
        cal.camera,
        cal.projector,
        cal.rotation_vector_rad,
        cal.translation_mm,
        cal.camera_rms_px,
        cal.projector_rms_px,
        cal.stereo_rms_px,
        views,
        cal.rejected,
        cal.board,
        cal.flags,
    )


def parse_size(text: str) -> tuple[int, int]:
    """``"WIDTHxHEIGHT"`` (e.g. a projector's ``"1024x768"``) as ``(width, height)``.

    Raises
    ------
    InputError
        If `text` is not two integers >= 2 joined by ``x``.

    Examples
    --------
    >>> parse_size("1024x768")
    (1024, 768)
    """
    match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", str(text))
    if match is None or min(int(match.group(1)), int(match.group(2))) < 2:
        raise InputError(
            f"a resolution must be WIDTHxHEIGHT in pixels, for example '1024x768'; got {text!r}."
        )
    return (int(match.group(1)), int(match.group(2)))


# --------------------------------------------------------------------------- report


def _intrinsics_lines(label: str, cam: CameraIntrinsics) -> list[str]:
    d: LensDistortion = cam.distortion
    return [
        f"{label} {cam.width_px}x{cam.height_px}: fx = {cam.fx:.2f}  fy = {cam.fy:.2f}  "
        f"cx = {cam.cx:.2f}  cy = {cam.cy:.2f} px",
        f"  k1 = {d.k1:.5f}  k2 = {d.k2:.5f}  p1 = {d.p1:.5f}  p2 = {d.p2:.5f}  k3 = {d.k3:.5f}",
    ]


def procam_report(calibration: ProcamCalibration, /) -> str:
    """A plain-text report: intrinsics of both devices, ``R, T``, baseline, RMS per pose.

    Parameters
    ----------
    calibration : ProcamCalibration

    Returns
    -------
    str
        Lines of text (no trailing newline), each under 80 characters except
        the reasons of rejected poses.
    """
    cal = calibration
    total = len(cal.views) + len(cal.rejected)
    R = cal.rotation_matrix()
    angle = math.degrees(float(np.linalg.norm(cal.rotation_vector_rad)))
    T = cal.translation_mm
    lines = [
        f"projector-camera calibration: {len(cal.views)} of {total} poses used",
        f"board {cal.board.describe()}",
        f"flags {', '.join(cal.flags)}",
        *_intrinsics_lines("camera", cal.camera),
        *_intrinsics_lines("projector", cal.projector),
        f"R (camera -> projector, rotation {angle:.3f} deg):",
        *("  " + "  ".join(f"{x:+.6f}" for x in row) for row in R),
        f"T = ({T[0]:.3f}, {T[1]:.3f}, {T[2]:.3f}) mm",
        f"baseline |T| = {cal.baseline_mm:.3f} mm",
        f"RMS reprojection: camera {cal.camera_rms_px:.4f} px, projector "
        f"{cal.projector_rms_px:.4f} px,",
        f"  both {cal.stereo_rms_px:.4f} px",
        "",
    ]
    width = max(
        [len("pose")] + [len(v.name) for v in cal.views] + [len(r.name) for r in cal.rejected]
    )
    lines.append(f"{'pose':<{width}}  used  corners  camera px  projector px  note")
    rows: list[tuple[int, str]] = []
    for v in cal.views:
        rows.append(
            (
                v.index,
                f"{v.name:<{width}}  yes   {v.corners:>7}  {v.camera_rms_px:>9.3f}  "
                f"{v.projector_rms_px:>12.3f}",
            )
        )
    for r in cal.rejected:
        rows.append(
            (r.index, f"{r.name:<{width}}  no    {'-':>7}  {'-':>9}  {'-':>12}  {r.reason}")
        )
    lines.extend(text for _, text in sorted(rows))
    return "\n".join(lines)
