"""Camera calibration from chessboard views, undistortion and pixel → mm.

The camera is OpenCV's pinhole model with the five-coefficient Brown–Conrady
lens model (radial ``k1, k2, k3``, tangential ``p1, p2``). The steps are

1. find the board's inner corners in every view (:func:`detect_chessboard`:
   ``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``, as in OpenCV's
   ``calibration.cpp`` sample, or ``cv2.findChessboardCornersSB``);
2. estimate intrinsics, lens distortion and one board pose per view with
   ``cv2.calibrateCamera`` (Zhang's method refined by Levenberg–Marquardt);
3. compute each view's RMS reprojection error with ``cv2.projectPoints``, drop
   the worst view while it is an outlier, and calibrate again
   (:func:`calibrate_camera`);
4. for measurement: undistort images (:func:`undistort_image`) and convert
   pixels to millimetres on the base plane from one view of the board lying on
   it (:func:`pixel_size_from_board`, seed §5.4.1).

Pixel coordinates here follow OpenCV, not lumiform's ``(row, col)``: points are
``(x, y)`` = ``(column, row)`` in pixels, with the centre of pixel ``[i, j]`` at
``x = j, y = i``; names say so (``corners_xy_px``). ``cx`` is a column, ``cy`` a
row. Everything here is pure: arrays in, frozen records out; reading the
photos and saving the result is the job of :mod:`lumiform.io`.

References
----------
Z. Zhang, "A flexible new technique for camera calibration", IEEE TPAMI 22(11),
1330–1334, 2000. https://doi.org/10.1109/34.888718

D. C. Brown, "Decentering distortion of lenses", Photogrammetric Engineering
32(3), 444–462, 1966.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from lumiform._checks import (
    as_float,
    check_choice,
    check_finite,
    check_positive,
    coerce_float_field,
    coerce_float_tuple,
    coerce_int_field,
    shape_str,
)
from lumiform.calibrate.boards import (
    DETECTORS,
    MIN_CHARUCO_CORNERS,
    BoardDetection,
    CharucoBoard,
    Chessboard,
    detect_charuco,
    detect_chessboard,
)
from lumiform.camera_model import CameraIntrinsics
from lumiform.errors import CalibrationError, InputError

__all__ = [
    "MIN_VIEWS",
    "CalibrationView",
    "CameraCalibration",
    "RejectedView",
    "calibrate_camera",
    "calibrate_camera_from_images",
    "calibration_report",
    "pixel_size_from_board",
    "undistort_image",
    "undistort_points",
]

#: Fewest usable views :func:`calibrate_camera` accepts (Zhang's method needs
#: three views of a plane for five intrinsics; more is better).
MIN_VIEWS = 3


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class CalibrationView:
    """One view used by a calibration: its residual and the board's pose.

    Attributes
    ----------
    index : int
        Position of the view in the input sequence.
    name : str
        Its name (file name, or ``"view <index>"``).
    rms_px : float
        Root-mean-square reprojection error of its corners, pixels.
    rotation_vector_rad : tuple of 3 float
        Rodrigues vector (axis × angle, radians) rotating board coordinates
        into camera coordinates (OpenCV's ``rvec``).
    translation_mm : tuple of 3 float
        Board origin in camera coordinates, mm (OpenCV's ``tvec``; OpenCV's
        camera frame: x right, y down, z forward).
    """

    index: int
    name: str
    rms_px: float
    rotation_vector_rad: tuple[float, float, float]
    translation_mm: tuple[float, float, float]

    def __post_init__(self) -> None:
        coerce_int_field(self, "index", minimum=0)
        object.__setattr__(self, "name", str(self.name))
        coerce_float_field(self, "rms_px")
        coerce_float_tuple(self, "rotation_vector_rad", 3)
        coerce_float_tuple(self, "translation_mm", 3)


@dataclass(frozen=True)
class RejectedView:
    """A view left out of a calibration, and why.

    Attributes
    ----------
    index : int
        Position of the view in the input sequence.
    name : str
        Its name.
    reason : str
        Why it was left out (board not found, residual outlier, ...).
    rms_px : float or None
        Its RMS reprojection error in the calibration that flagged it, pixels;
        None when the board was not found.
    """

    index: int
    name: str
    reason: str
    rms_px: float | None = None

    def __post_init__(self) -> None:
        coerce_int_field(self, "index", minimum=0)
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "reason", str(self.reason))
        if self.rms_px is not None:
            coerce_float_field(self, "rms_px")


@dataclass(frozen=True)
class CameraCalibration:
    """Result of :func:`calibrate_camera`.

    Records compare equal field by field, so a calibration saved and loaded
    again (:func:`lumiform.io.read_camera_calibration`) is ``==`` the original.

    Attributes
    ----------
    intrinsics : CameraIntrinsics
        The camera and its lens model.
    rms_px : float
        Root-mean-square reprojection error over all corners of all used
        views, pixels (``cv2.calibrateCamera``'s return value; equal to
        ``sqrt(mean(per_view_rms_px**2))`` for boards of one size).
    views : tuple of CalibrationView
        The views used, in input order, with residual and pose.
    rejected : tuple of RejectedView
        The views left out, in input order, with the reason.
    board : Chessboard or CharucoBoard
        The target.
    detector : str
        Corner detector of the views (a key of :data:`DETECTORS`, ``"charuco"``,
        or ``"given"``).
    flags : tuple of str
        Names of the ``cv2.calibrateCamera`` flags used.
    outlier_factor : float or None
        A view was rejected when its RMS exceeded ``outlier_factor`` × the
        median and `outlier_floor_px`; None when no view was rejected for its
        residual.
    outlier_floor_px : float
        See `outlier_factor`.
    """

    intrinsics: CameraIntrinsics
    rms_px: float
    views: tuple[CalibrationView, ...]
    rejected: tuple[RejectedView, ...]
    board: Chessboard | CharucoBoard
    detector: str
    flags: tuple[str, ...]
    outlier_factor: float | None
    outlier_floor_px: float

    def __post_init__(self) -> None:
        coerce_float_field(self, "rms_px")
        coerce_float_field(self, "outlier_floor_px")
        if self.outlier_factor is not None:
            coerce_float_field(self, "outlier_factor", positive=True)
        object.__setattr__(self, "views", tuple(self.views))
        object.__setattr__(self, "rejected", tuple(self.rejected))
        object.__setattr__(self, "flags", tuple(str(f) for f in self.flags))

    @property
    def per_view_rms_px(self) -> np.ndarray:
        """RMS reprojection error of each used view, shape ``(V,)``, pixels."""
        return np.array([v.rms_px for v in self.views], dtype=np.float64)

    @property
    def views_used(self) -> tuple[str, ...]:
        """Names of the views used."""
        return tuple(v.name for v in self.views)

    @property
    def views_rejected(self) -> dict[str, str]:
        """Names of the views left out, mapped to the reason."""
        return {v.name: v.reason for v in self.rejected}


# --------------------------------------------------------------------------- detection


# --------------------------------------------------------------------------- calibration


def _flag_names(flags: int) -> tuple[str, ...]:
    names = {
        cv2.CALIB_FIX_ASPECT_RATIO: "CALIB_FIX_ASPECT_RATIO",
        cv2.CALIB_ZERO_TANGENT_DIST: "CALIB_ZERO_TANGENT_DIST",
        cv2.CALIB_FIX_K3: "CALIB_FIX_K3",
        cv2.CALIB_FIX_PRINCIPAL_POINT: "CALIB_FIX_PRINCIPAL_POINT",
        cv2.CALIB_DISABLE_SCHUR_COMPLEMENT: "CALIB_DISABLE_SCHUR_COMPLEMENT",
    }
    return tuple(name for bit, name in names.items() if flags & bit)


def _run_calibrate(
    objects_mm: list[np.ndarray],
    corners: list[np.ndarray],
    size: tuple[int, int],
    flags: int,
    aspect_ratio: float | None,
) -> tuple[float, np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray], np.ndarray]:
    """One ``cv2.calibrateCamera`` call plus per-view RMS by ``cv2.projectPoints``."""
    K0 = np.eye(3)
    if aspect_ratio is not None:
        K0[0, 0] = aspect_ratio  # FIX_ASPECT_RATIO keeps fx / fy of the input matrix
    try:
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
            [o.astype(np.float32) for o in objects_mm],
            [c.astype(np.float32) for c in corners],
            size,
            K0,
            None,
            flags=flags,
        )
    except cv2.error as err:
        raise CalibrationError(
            f"cv2.calibrateCamera failed on {len(corners)} views: {err.err or err}. "
            "Check that the views show the board at several tilts."
        ) from err
    K = np.asarray(K, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64).reshape(-1)
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(dist)) and math.isfinite(rms)):
        raise CalibrationError(
            f"cv2.calibrateCamera returned non-finite values on {len(corners)} views; "
            "the views are degenerate (for example all fronto-parallel)."
        )
    rvecs = [np.asarray(r, dtype=np.float64).reshape(3) for r in rvecs]
    tvecs = [np.asarray(t, dtype=np.float64).reshape(3) for t in tvecs]
    per_view = np.empty(len(corners))
    for k, (o, c, r, t) in enumerate(zip(objects_mm, corners, rvecs, tvecs, strict=True)):
        projected, _ = cv2.projectPoints(o, r, t, K, dist)
        residual = projected.reshape(-1, 2) - c
        per_view[k] = math.sqrt(float(np.mean(np.sum(residual**2, axis=1))))
    return float(rms), K, dist, rvecs, tvecs, per_view


def calibrate_camera(
    detections: Sequence[BoardDetection],
    /,
    *,
    board: Chessboard | CharucoBoard,
    names: Sequence[str] | None = None,
    aspect_ratio: float | None = 1.0,
    zero_tangent_dist: bool = False,
    fix_k3: bool = False,
    outlier_factor: float | None = 5.0,
    outlier_floor_px: float = 2.0,
) -> CameraCalibration:
    """Calibrate a camera from chessboard or ChArUco detections in several views.

    Parameters
    ----------
    detections : sequence of BoardDetection
        One per view, from :func:`detect_chessboard` or :func:`detect_charuco`
        (or built by hand: ``BoardDetection(True, corners_xy_px, (width,
        height))``, plus ``corner_ids=`` for ChArUco). Views whose board was
        not found are reported as rejected.
    board : Chessboard or CharucoBoard, keyword-only
        The target. For a Chessboard every found view must hold
        ``board.corner_count`` corners and no `corner_ids`; for a CharucoBoard
        every found view must carry `corner_ids` (its object points are the
        board's corners of those ids), and views with fewer than
        :data:`MIN_CHARUCO_CORNERS` corners, or with all corners on one line
        of the board, are reported as rejected.
    names : sequence of str, keyword-only, optional
        One name per view for the report (file names); default ``"view <k>"``.
    aspect_ratio : float or None, keyword-only
        Fix ``fx / fy`` to this value (``CALIB_FIX_ASPECT_RATIO``; 1.0, the
        default, for square pixels, as in OpenCV's published result for its
        sample). None estimates ``fx`` and ``fy`` independently.
    zero_tangent_dist : bool, keyword-only
        Fix ``p1 = p2 = 0`` (``CALIB_ZERO_TANGENT_DIST``).
    fix_k3 : bool, keyword-only
        Fix ``k3 = 0`` (``CALIB_FIX_K3``), advisable for few or central views.
    outlier_factor : float or None, keyword-only
        Reject a view when its RMS reprojection error exceeds both
        ``outlier_factor`` × the median over the used views and
        `outlier_floor_px`; the worst such view is dropped and the camera
        calibrated again, until none is left. None keeps every found view.
    outlier_floor_px : float, keyword-only
        See `outlier_factor`. The floor (2 px by default) keeps good views with
        strong edge distortion: in OpenCV's sample ``left02`` sits at 1.18 px,
        six times the median 0.19 px, and is part of the published result; a
        mislabelled view (corners in the wrong order) is far above it.

    Returns
    -------
    CameraCalibration
        With the intrinsics, total and per-view RMS, the poses, the rejected
        views and the settings.

    Raises
    ------
    InputError
        For an empty sequence, a non-detection entry, `names` of the wrong
        length, views of different image sizes, a corner count that does not
        match `board`, detections of the other kind of board (corner ids
        missing for ChArUco, or given for a chessboard), or invalid options.
    CalibrationError
        If fewer than 3 views are usable (the message lists the rejected views
        and why), or OpenCV fails.

    Notes
    -----
    ``cv2.calibrateCamera`` implements Zhang's method (homography-based
    initialisation, Levenberg–Marquardt refinement of all parameters over all
    views). It is called with ``CALIB_DISABLE_SCHUR_COMPLEMENT``, whose
    solver sums the views in a fixed order: the default Schur engine sums them
    in parallel in an order that depends on thread scheduling, so the same
    views could give results that differ in the last bits, and "the
    calibration without the bad view equals the clean one" could not hold
    exactly. The two solvers agree to about 1e-7 relative.

    Examples
    --------
    >>> import numpy as np, cv2
    >>> board = Chessboard(6, 4, 20.0)
    >>> K = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    >>> poses = [((0.3, 0, 0), (-50, -30, 400)), ((0, 0.3, 0), (-50, -30, 420)),
    ...          ((-0.2, 0.2, 0.1), (-60, -20, 380)), ((0.2, -0.3, 0), (-40, -40, 450))]
    >>> poses = [(np.array(r, float), np.array(t, float)) for r, t in poses]
    >>> dets = []
    >>> for r, t in poses:
    ...     xy, _ = cv2.projectPoints(board.object_points_mm(), r, t, K, np.zeros(5))
    ...     dets.append(BoardDetection(True, xy.reshape(-1, 2), (640, 480)))
    >>> cal = calibrate_camera(dets, board=board, zero_tangent_dist=True, fix_k3=True)
    >>> round(cal.intrinsics.fx, 2), round(cal.intrinsics.cx, 2), cal.rms_px < 1e-3
    (600.0, 320.0, True)
    """
    if not isinstance(board, Chessboard | CharucoBoard):
        raise InputError(
            f"`board` must be a Chessboard or a CharucoBoard; got {type(board).__name__}."
        )
    charuco = isinstance(board, CharucoBoard)
    dets = list(detections) if not isinstance(detections, BoardDetection) else None
    if dets is None:
        raise InputError("`detections` must be a sequence of BoardDetection; got a single one.")
    if not dets:
        raise InputError("`detections` is empty; pass one BoardDetection per view.")
    for k, det in enumerate(dets):
        if not isinstance(det, BoardDetection):
            raise InputError(
                f"`detections[{k}]` must be a BoardDetection (from detect_chessboard); "
                f"got {type(det).__name__}."
            )
    if names is None:
        view_names = [f"view {k}" for k in range(len(dets))]
    else:
        view_names = [str(n) for n in names]
        if len(view_names) != len(dets):
            raise InputError(
                f"`names` must have one name per view ({len(dets)}); got {len(view_names)}."
            )
    if aspect_ratio is not None:
        aspect_ratio = check_positive(aspect_ratio, "aspect_ratio")
    if outlier_factor is not None:
        outlier_factor = check_positive(outlier_factor, "outlier_factor")
        if outlier_factor <= 1.0:
            raise InputError(
                f"`outlier_factor` must be > 1 (a multiple of the median RMS); got "
                f"{outlier_factor!r}. Use None to keep every view."
            )
    outlier_floor_px = check_positive(outlier_floor_px, "outlier_floor_px", allow_zero=True)

    size = dets[0].image_size_px
    for k, det in enumerate(dets):
        if det.image_size_px != size:
            raise InputError(
                f"view {view_names[k]!r} is {det.image_size_px[0]}x{det.image_size_px[1]} px "
                f"but view {view_names[0]!r} is {size[0]}x{size[1]} px; all views of one "
                "calibration must come from one camera at one resolution."
            )
        if not det.found:
            continue
        if charuco:
            if det.corner_ids is None:
                raise InputError(
                    f"view {view_names[k]!r} has no `corner_ids`; a ChArUco calibration needs "
                    "detections from detect_charuco (or BoardDetection(..., corner_ids=ids))."
                )
            if det.corner_ids.size and det.corner_ids.max() >= board.corner_count:
                raise InputError(
                    f"view {view_names[k]!r} has corner id {int(det.corner_ids.max())} but the "
                    f"board ({board.describe()}) has corners 0..{board.corner_count - 1}; "
                    "detect with the same board."
                )
        elif det.corner_ids is not None:
            raise InputError(
                f"view {view_names[k]!r} carries ChArUco `corner_ids` but `board` is a "
                f"Chessboard ({board.describe()}); pass the CharucoBoard it was detected with."
            )
        elif det.corners_xy_px.shape[0] != board.corner_count:
            raise InputError(
                f"view {view_names[k]!r} has {det.corners_xy_px.shape[0]} corners but the "
                f"board ({board.describe()}) has {board.corner_count}; detect with the same "
                "board."
            )

    rejected: list[RejectedView] = []
    used: list[int] = []
    objects: dict[int, np.ndarray] = {}
    for k, det in enumerate(dets):
        if not det.found:
            rejected.append(RejectedView(k, view_names[k], det.reason or "board not found"))
            continue
        if isinstance(board, CharucoBoard):
            obj = board.object_points(det.corner_ids)
            n = obj.shape[0]
            if n < MIN_CHARUCO_CORNERS:
                rejected.append(
                    RejectedView(
                        k,
                        view_names[k],
                        f"only {n} ChArUco corner(s) found; a view needs at least "
                        f"{MIN_CHARUCO_CORNERS}",
                    )
                )
                continue
            centred = obj[:, :2] - obj[:, :2].mean(axis=0)
            if np.linalg.matrix_rank(centred, tol=1e-6 * board.square_mm) < 2:
                rejected.append(
                    RejectedView(
                        k,
                        view_names[k],
                        f"its {n} ChArUco corners lie on one line of the board (no homography)",
                    )
                )
                continue
            objects[k] = obj
        else:
            objects[k] = board.object_points_mm()
        used.append(k)

    flags = cv2.CALIB_DISABLE_SCHUR_COMPLEMENT
    if aspect_ratio is not None:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    if zero_tangent_dist:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    if fix_k3:
        flags |= cv2.CALIB_FIX_K3

    while True:
        if len(used) < MIN_VIEWS:
            listing = "; ".join(f"{r.name}: {r.reason}" for r in rejected) or "none"
            raise CalibrationError(
                f"only {len(used)} usable view(s) of {len(dets)}; calibration needs at least "
                f"{MIN_VIEWS}. Rejected: {listing}. Add views of the board at several tilts."
            )
        corners = [dets[k].corners_xy_px for k in used]
        rms, K, dist, rvecs, tvecs, per_view = _run_calibrate(
            [objects[k] for k in used], corners, size, flags, aspect_ratio
        )
        if outlier_factor is None:
            break
        median = float(np.median(per_view))
        threshold = max(outlier_factor * median, outlier_floor_px)
        worst = int(np.argmax(per_view))
        if per_view[worst] <= threshold:
            break
        k = used.pop(worst)
        rejected.append(
            RejectedView(
                k,
                view_names[k],
                f"residual outlier: RMS {per_view[worst]:.3g} px > {outlier_factor:g} × median "
                f"{median:.3g} px and > {outlier_floor_px:g} px (corners mislabelled, "
                "board moved or bent, or a different board)",
                float(per_view[worst]),
            )
        )

    intrinsics = CameraIntrinsics.from_opencv(K, dist, size)
    views = tuple(
        CalibrationView(k, view_names[k], float(e), tuple(r), tuple(t))
        for k, e, r, t in zip(used, per_view, rvecs, tvecs, strict=True)
    )
    found_detectors = sorted({dets[k].detector for k in used})
    return CameraCalibration(
        intrinsics=intrinsics,
        rms_px=rms,
        views=views,
        rejected=tuple(sorted(rejected, key=lambda r: r.index)),
        board=board,
        detector="+".join(found_detectors),
        flags=_flag_names(flags),
        outlier_factor=outlier_factor,
        outlier_floor_px=outlier_floor_px,
    )


def _as_board(
    board: Chessboard | CharucoBoard | tuple[int, int] | str, square_mm: float | None
) -> Chessboard | CharucoBoard:
    if isinstance(board, Chessboard | CharucoBoard):
        if square_mm is not None and float(square_mm) != board.square_mm:
            raise InputError(
                f"`square_mm`={square_mm!r} contradicts the board's square_mm="
                f"{board.square_mm!r}; pass one of them."
            )
        return board
    if square_mm is None:
        raise InputError(
            "`square_mm` is required with a board given as size: pass the side of one "
            "square in millimetres (for example square_mm=25)."
        )
    if isinstance(board, str):
        return Chessboard.parse(board, square_mm=square_mm)
    try:
        columns, rows = board
    except (TypeError, ValueError):
        raise InputError(
            f"`board` must be a Chessboard, a CharucoBoard, (columns, rows) inner corners "
            "or 'COLSxROWS'; "
            f"got {board!r}."
        ) from None
    return Chessboard(columns, rows, square_mm)


def calibrate_camera_from_images(
    images: Sequence[Any] | np.ndarray,
    /,
    *,
    board: Chessboard | CharucoBoard | tuple[int, int] | str = (9, 6),
    square_mm: float | None = None,
    names: Sequence[str] | None = None,
    detector: str | None = None,
    **options: Any,
) -> CameraCalibration:
    """Detect the board in each image and calibrate (for the command line).

    Parameters
    ----------
    images : sequence of array_like or numpy.ndarray
        Views as ``(H, W)`` / ``(H, W, 3)`` arrays, or a stack ``(K, H, W)`` /
        ``(K, H, W, 3)`` (for example from :func:`lumiform.io.read_images`).
    board : Chessboard, CharucoBoard, (columns, rows) or str, keyword-only
        Inner corners, e.g. ``(9, 6)`` or ``"9x6"``, or a whole Chessboard or
        CharucoBoard (detected with :func:`detect_charuco`).
    square_mm : float, keyword-only
        Side of a square in mm; required unless `board` is a board record.
    names : sequence of str, keyword-only, optional
        One name per image (file names) for the report.
    detector : str or None, keyword-only
        For a chessboard, a key of :data:`DETECTORS` (None means
        ``"classic"``, which matches OpenCV's published result for its
        sample). For a CharucoBoard, None or ``"charuco"``.
    **options
        Passed to :func:`calibrate_camera` (``aspect_ratio``, ``fix_k3``,
        ``zero_tangent_dist``, ``outlier_factor``, ``outlier_floor_px``).

    Returns
    -------
    CameraCalibration

    Raises
    ------
    InputError
        For a bad board description, images of different sizes, a chessboard
        `detector` with a CharucoBoard, or bad options.
    CalibrationError
        If fewer than 3 views are usable; the message names the images where
        the board was not found.
    """
    target = _as_board(board, square_mm)
    if isinstance(target, CharucoBoard):
        if detector not in (None, "charuco"):
            raise InputError(
                f"`detector`={detector!r} is a chessboard detector; a CharucoBoard is "
                "detected with detect_charuco (pass detector=None or 'charuco')."
            )
    else:
        detector = "classic" if detector is None else detector
        check_choice(detector, DETECTORS, "detector")
    if isinstance(images, np.ndarray):
        gray_stack = images.ndim == 3 and images.shape[-1] != 3
        colour_stack = images.ndim == 4 and images.shape[-1] == 3
        if not (gray_stack or colour_stack):  # one image, or a shape that is no stack
            raise InputError(
                "`images` must be a sequence of (H, W) or (H, W, 3) images, or a stack "
                f"(K, H, W[, 3]); got an array of shape {shape_str(images.shape)}."
            )
    views = list(images)
    if not views:
        raise InputError("`images` is empty; pass at least 3 views of the board.")
    labels = [f"#{k}" for k in range(len(views))] if names is None else list(names)
    if len(labels) != len(views):
        raise InputError(
            f"`names` must have one name per image ({len(views)}); got {len(labels)}."
        )
    shapes = [np.shape(v)[:2] for v in views]
    for k, shp in enumerate(shapes):
        if shp != shapes[0]:
            raise InputError(
                f"image {labels[k]!r} is {shp[1]}x{shp[0]} px but image {labels[0]!r} is "
                f"{shapes[0][1]}x{shapes[0][0]} px; all views of one calibration must come "
                "from one camera at one resolution."
            )
    if isinstance(target, CharucoBoard):
        detections = [detect_charuco(v, board=target) for v in views]
    else:
        assert detector is not None
        detections = [detect_chessboard(v, board=target, detector=detector) for v in views]
    return calibrate_camera(
        detections, board=target, names=None if names is None else labels, **options
    )


# --------------------------------------------------------------------------- report


def calibration_report(calibration: CameraCalibration, /) -> str:
    """A plain-text report: settings, intrinsics, and each view's residual.

    Parameters
    ----------
    calibration : CameraCalibration
        From :func:`calibrate_camera`.

    Returns
    -------
    str
        Lines of text (no trailing newline): a header, the intrinsics, and a
        table with one row per input view: used or rejected, RMS in pixels, and
        the reason for a rejection.
    """
    cal = calibration
    cam = cal.intrinsics
    lens = cam.distortion
    total = len(cal.views) + len(cal.rejected)
    lines = [
        f"camera calibration: {len(cal.views)} of {total} views used; board "
        f"{cal.board.describe()}; detector {cal.detector}",
        f"image {cam.width_px} x {cam.height_px} px; flags {', '.join(cal.flags) or 'none'}",
        f"fx = {cam.fx:.3f} px  fy = {cam.fy:.3f} px  cx = {cam.cx:.3f} px  cy = {cam.cy:.3f} px",
        f"k1 = {lens.k1:.5f}  k2 = {lens.k2:.5f}  p1 = {lens.p1:.5f}  p2 = {lens.p2:.5f}  "
        f"k3 = {lens.k3:.5f}",
        f"RMS reprojection error: {cal.rms_px:.4f} px",
        "",
    ]
    rows: list[tuple[int, str, str, str, str]] = []
    for v in cal.views:
        rows.append((v.index, v.name, "yes", f"{v.rms_px:.3f}", ""))
    for r in cal.rejected:
        rms = f"{r.rms_px:.3f}" if r.rms_px is not None else "-"
        rows.append((r.index, r.name, "no", rms, r.reason))
    rows.sort()
    width = max([len("view")] + [len(r[1]) for r in rows])
    lines.append(f"{'view':<{width}}  used  RMS px  note")
    for _, name, used, rms, note in rows:
        lines.append(f"{name:<{width}}  {used:<4}  {rms:>6}  {note}".rstrip())
    return "\n".join(lines)


# --------------------------------------------------------------------------- measurement


def _check_points(points: Any, name: str) -> np.ndarray:
    arr = as_float(points, name).astype(np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise InputError(f"`{name}` must have shape (N, 2) as (x, y) pixels; got {arr.shape}.")
    check_finite(arr, name)
    return arr


def undistort_points(points_xy_px: Any, intrinsics: CameraIntrinsics, /) -> np.ndarray:
    """Remove lens distortion from pixel positions.

    Parameters
    ----------
    points_xy_px : array_like, shape (N, 2)
        ``(x, y)`` = ``(column, row)`` pixels in the distorted image.
    intrinsics : CameraIntrinsics
        The camera.

    Returns
    -------
    numpy.ndarray, shape (N, 2), float64
        Where the points land in the undistorted image of the same camera
        matrix (the image :func:`undistort_image` gives).

    Notes
    -----
    ``cv2.undistortPoints`` with ``P = K``, iterated to 1e-12 (its default of
    five iterations leaves up to ~0.1 px at the corners of a strongly
    distorted image).

    Examples
    --------
    >>> from lumiform.camera_model import LensDistortion
    >>> cam = CameraIntrinsics(500.0, 500.0, 320.0, 240.0, 640, 480, LensDistortion(k1=-0.2))
    >>> undistort_points([[320.0, 240.0]], cam).tolist()
    [[320.0, 240.0]]
    """
    pts = _check_points(points_xy_px, "points_xy_px")
    K = intrinsics.camera_matrix()
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    out = cv2.undistortPoints(
        pts.reshape(-1, 1, 2), K, intrinsics.distortion.as_opencv(), None, None, K, criteria
    )
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def undistort_image(image: Any, intrinsics: CameraIntrinsics, /) -> np.ndarray:
    """Remove lens distortion from an image (``cv2.undistort``, same camera matrix).

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, 3)
        The image, of the calibrated size ``(height_px, width_px)``. Not
        modified.
    intrinsics : CameraIntrinsics
        The camera.

    Returns
    -------
    numpy.ndarray
        Same shape, float32 or float64 (integers promoted to float64);
        bilinear interpolation, pixels whose source falls outside are 0.

    Raises
    ------
    InputError
        If the image size differs from the calibrated one (a calibration is
        only valid at its resolution), or the image is not 2-D gray / RGB.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform.camera_model import LensDistortion
    >>> cam = CameraIntrinsics(500.0, 500.0, 319.5, 239.5, 640, 480, LensDistortion())
    >>> out = undistort_image(np.full((480, 640), 7, dtype=np.uint8), cam)
    >>> out.dtype, float(out[240, 320])
    (dtype('float64'), 7.0)
    """
    arr = as_float(image, "image")
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)):
        raise InputError(
            f"`image` must have shape (H, W) or (H, W, 3); got {shape_str(arr.shape)}."
        )
    if arr.shape[:2] != (intrinsics.height_px, intrinsics.width_px):
        raise InputError(
            f"`image` is {arr.shape[1]}x{arr.shape[0]} px but the calibration is for "
            f"{intrinsics.width_px}x{intrinsics.height_px} px; undistort images of the "
            "calibrated size (a calibration does not scale to another resolution)."
        )
    check_finite(arr, "image")
    return cv2.undistort(
        np.ascontiguousarray(arr), intrinsics.camera_matrix(), intrinsics.distortion.as_opencv()
    )


def pixel_size_from_board(
    corners_xy_px: Any,
    /,
    *,
    board: Chessboard,
    intrinsics: CameraIntrinsics | None = None,
) -> tuple[float, float]:
    """Pixel size on the base plane from one view of the board lying on it.

    Parameters
    ----------
    corners_xy_px : array_like, shape (columns * rows, 2)
        The board's corners in the view (``BoardDetection.corners_xy_px``),
        ``(x, y)`` pixels, in the board's row-major order.
    board : Chessboard, keyword-only
        The board (its square size sets the scale).
    intrinsics : CameraIntrinsics, keyword-only, optional
        When given, the corners are undistorted first and the result applies
        to undistorted images (:func:`undistort_image`); otherwise to the raw
        image, with lens distortion ignored.

    Returns
    -------
    tuple of float
        ``(dx_mm, dy_mm)``: millimetres on the plane per pixel step along x
        (one column) and along y (one row), at the board's centre — the
        convention of ``HeightMap.pixel_size_mm``.

    Raises
    ------
    InputError
        If the corners do not match the board, or are degenerate.

    Notes
    -----
    Seed §5.4.1 converts pixels to millimetres with one scale factor per axis
    found from the known square size. Here the factor comes from the
    least-squares homography ``H`` from image pixels to board millimetres over
    all corners (``cv2.findHomography``, method 0). Its Jacobian ``J`` at the
    centroid of the corners maps a pixel step to a step on the plane, so
    ``dx_mm = |J[:, 0]|`` and ``dy_mm = |J[:, 1]|`` (independent of the
    board's rotation in the image). For a board seen square-on this is exactly
    ``Z / fx`` and ``Z / fy``; under perspective tilt the scale varies across
    the image and the value holds at the board's centre only.

    Examples
    --------
    >>> import numpy as np
    >>> board = Chessboard(4, 3, 10.0)
    >>> corners = board.object_points_mm()[:, :2] / 0.5 + [100.0, 50.0]  # 0.5 mm/px
    >>> dx_mm, dy_mm = pixel_size_from_board(corners, board=board)
    >>> round(dx_mm, 9), round(dy_mm, 9)
    (0.5, 0.5)
    """
    if not isinstance(board, Chessboard):
        raise InputError(f"`board` must be a Chessboard; got {type(board).__name__}.")
    pts = _check_points(corners_xy_px, "corners_xy_px")
    if pts.shape[0] != board.corner_count:
        raise InputError(
            f"`corners_xy_px` holds {pts.shape[0]} corners but the board ({board.describe()}) "
            f"has {board.corner_count}; pass the corners of one full detection."
        )
    if intrinsics is not None:
        pts = undistort_points(pts, intrinsics)
    plane = board.object_points_mm()[:, :2]
    H, _ = cv2.findHomography(pts, plane, 0)
    if H is None or not np.all(np.isfinite(H)):
        raise InputError(
            "`corners_xy_px` are degenerate (collinear or repeated): no homography to the "
            "board plane. Pass the corners of a detected board."
        )
    u, v = pts.mean(axis=0)
    a = H @ np.array([u, v, 1.0])
    w = a[2]
    X, Y = a[0] / w, a[1] / w
    jac = np.array(
        [
            [(H[0, 0] - X * H[2, 0]) / w, (H[0, 1] - X * H[2, 1]) / w],
            [(H[1, 0] - Y * H[2, 0]) / w, (H[1, 1] - Y * H[2, 1]) / w],
        ]
    )
    dx_mm = float(np.hypot(jac[0, 0], jac[1, 0]))
    dy_mm = float(np.hypot(jac[0, 1], jac[1, 1]))
    return (dx_mm, dy_mm)
