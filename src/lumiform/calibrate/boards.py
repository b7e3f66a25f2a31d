"""Calibration boards and their detection: chessboards and ChArUco boards.

:func:`detect_chessboard` finds a chessboard's inner corners
(``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``, as in OpenCV's
``calibration.cpp`` sample, or ``cv2.findChessboardCornersSB``);
:func:`detect_charuco` finds a ChArUco board's corners with their ids, so a
partly hidden board still counts. The records give each board's corner
coordinates on the board plane, in mm. Pixel coordinates follow OpenCV
(``(x, y)`` = ``(column, row)``); names say so (``corners_xy_px``).

References
----------
G. Bradski, "The OpenCV Library", Dr. Dobb's Journal of Software Tools, 2000.

S. Garrido-Jurado, R. Muñoz-Salinas, F. J. Madrid-Cuevas, M. J. Marín-Jiménez,
"Automatic generation and detection of highly reliable fiducial markers under
occlusion", Pattern Recognition 47(6), 2280–2292, 2014.
https://doi.org/10.1016/j.patcog.2014.01.005
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from lumiform._checks import (
    as_float,
    check_choice,
    check_finite,
    coerce_float_field,
    coerce_int_field,
    shape_str,
)
from lumiform.errors import InputError

__all__ = [
    "DETECTORS",
    "MIN_CHARUCO_CORNERS",
    "BoardDetection",
    "CharucoBoard",
    "Chessboard",
    "detect_charuco",
    "detect_chessboard",
]


#: Fewest ChArUco corners a view needs to be used by :func:`calibrate_camera`
#: (a homography needs 4; 6 leaves some redundancy against a bad corner).
MIN_CHARUCO_CORNERS = 6


#: ``cornerSubPix`` stopping rule of OpenCV's calibration sample: 30 iterations
#: or a move below 0.1 px. A tighter epsilon (1e-4) moves the result on the
#: OpenCV stereo sample from RMS 0.393 to 0.409 px, away from the published one.
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.1)


#: ``findChessboardCorners`` flags of OpenCV's calibration sample.
_CLASSIC_FLAGS = (
    cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
)


#: ``findChessboardCornersSB`` flags: exhaustive search, sub-pixel accuracy.
_SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY


@dataclass(frozen=True)
class Chessboard:
    """A planar chessboard target.

    Attributes
    ----------
    columns : int
        Inner corners along the board's x axis (one row of corners), >= 2.
        A board of 10 × 7 squares has 9 × 6 inner corners.
    rows : int
        Inner corners along the board's y axis, >= 2.
    square_mm : float
        Side of one square, in millimetres.

    Examples
    --------
    >>> board = Chessboard.parse("9x6", square_mm=25)
    >>> board.columns, board.rows, board.corner_count
    (9, 6, 54)
    >>> board.object_points_mm()[[0, 1, 9]].tolist()
    [[0.0, 0.0, 0.0], [25.0, 0.0, 0.0], [0.0, 25.0, 0.0]]
    """

    columns: int
    rows: int
    square_mm: float

    def __post_init__(self) -> None:
        coerce_int_field(self, "columns", minimum=2)
        coerce_int_field(self, "rows", minimum=2)
        coerce_float_field(self, "square_mm", positive=True)

    @classmethod
    def parse(cls, text: str, *, square_mm: float) -> Chessboard:
        """Build a board from ``"COLUMNSxROWS"`` inner corners, e.g. ``"9x6"``.

        Raises
        ------
        InputError
            If `text` is not two integers joined by ``x``.
        """
        match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", str(text))
        if match is None:
            raise InputError(
                f"`board` must be inner corners as COLUMNSxROWS, for example '9x6' for a "
                f"board of 10 × 7 squares; got {text!r}."
            )
        return cls(int(match.group(1)), int(match.group(2)), square_mm)

    @property
    def pattern_size(self) -> tuple[int, int]:
        """``(columns, rows)``: OpenCV's ``patternSize``."""
        return (self.columns, self.rows)

    @property
    def corner_count(self) -> int:
        """Number of inner corners, ``columns * rows``."""
        return self.columns * self.rows

    def object_points_mm(self) -> np.ndarray:
        """Corner positions on the board, shape ``(columns * rows, 3)``, mm, z = 0.

        Row-major, x fastest: the order OpenCV's detectors return corners in.
        """
        grid = np.mgrid[0 : self.columns, 0 : self.rows].T.reshape(-1, 2)
        points = np.zeros((self.corner_count, 3), dtype=np.float64)
        points[:, :2] = grid * self.square_mm
        return points

    def describe(self) -> str:
        """``"9x6 inner corners, 25 mm squares"``."""
        return f"{self.columns}x{self.rows} inner corners, {self.square_mm:g} mm squares"


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco target: a chessboard with ArUco markers in its white squares.

    Corners can be identified one by one from the markers around them, so a
    view needs not show the whole board (a partial view gives the corners it
    sees, with their ids).

    Attributes
    ----------
    columns : int
        Squares along the board's x axis, >= 2 (not inner corners: a board of
        7 × 5 squares has 6 × 4 inner corners).
    rows : int
        Squares along the board's y axis, >= 2.
    square_mm : float
        Side of one square, in millimetres.
    marker_mm : float
        Side of one ArUco marker, mm, ``0 < marker_mm < square_mm``.
    dictionary : str
        Name of an OpenCV predefined ArUco dictionary (``cv2.aruco.DICT_*``),
        for example ``"DICT_5X5_100"``; it must hold at least
        :attr:`marker_count` markers.

    Examples
    --------
    >>> board = CharucoBoard(7, 5, 30.0, 22.0)
    >>> board.corner_count, board.marker_count
    (24, 17)
    >>> board.object_points([0, 1, 6]).tolist()
    [[30.0, 30.0, 0.0], [60.0, 30.0, 0.0], [30.0, 60.0, 0.0]]
    """

    columns: int
    rows: int
    square_mm: float
    marker_mm: float
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        coerce_int_field(self, "columns", minimum=2)
        coerce_int_field(self, "rows", minimum=2)
        coerce_float_field(self, "square_mm", positive=True)
        coerce_float_field(self, "marker_mm", positive=True)
        if self.marker_mm >= self.square_mm:
            raise InputError(
                f"`marker_mm` must be smaller than `square_mm` (the marker sits inside a "
                f"white square); got marker_mm={self.marker_mm!r}, square_mm={self.square_mm!r}."
            )
        name = self.dictionary
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        if not isinstance(name, str) or name not in known:
            raise InputError(
                f"`dictionary` must be the name of an OpenCV ArUco dictionary, for example "
                f"'DICT_5X5_100' (one of {', '.join(known)}); got {name!r}."
            )
        size = int(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)).bytesList.shape[0])
        if self.marker_count > size:
            raise InputError(
                f"a {self.columns}x{self.rows} ChArUco board needs {self.marker_count} markers "
                f"but dictionary {name!r} holds {size}; use a larger dictionary (for example "
                "'DICT_5X5_1000') or a smaller board."
            )

    @property
    def corner_count(self) -> int:
        """Number of inner (ChArUco) corners, ``(columns - 1) * (rows - 1)``."""
        return (self.columns - 1) * (self.rows - 1)

    @property
    def marker_count(self) -> int:
        """Number of ArUco markers, one per white square: ``columns * rows // 2``."""
        return self.columns * self.rows // 2

    def object_points(self, ids: Any = None) -> np.ndarray:
        """Positions of corners on the board, shape ``(N, 3)``, mm, z = 0.

        Parameters
        ----------
        ids : array_like of int, optional
            Corner ids (as :func:`detect_charuco` returns them); all corners in
            id order when omitted. Corner ``k`` is inner corner
            ``(k % (columns - 1), k // (columns - 1))``, at
            ``((i + 1) * square_mm, (j + 1) * square_mm)`` from the board's
            outer top-left corner (OpenCV's ``getChessboardCorners``).

        Raises
        ------
        InputError
            For ids that are not integers in ``0 .. corner_count - 1``.
        """
        if ids is None:
            idx = np.arange(self.corner_count)
        else:
            idx = _check_ids(ids, self.corner_count, "ids")
        per_row = self.columns - 1
        points = np.zeros((idx.size, 3), dtype=np.float64)
        points[:, 0] = (idx % per_row + 1) * self.square_mm
        points[:, 1] = (idx // per_row + 1) * self.square_mm
        return points

    def object_points_mm(self) -> np.ndarray:
        """All corners, in id order: ``object_points()``."""
        return self.object_points()

    def to_opencv(self) -> Any:
        """The board as a ``cv2.aruco.CharucoBoard`` (for detection or ``generateImage``)."""
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(
            (self.columns, self.rows), self.square_mm, self.marker_mm, dictionary
        )

    def describe(self) -> str:
        """``"7x5 squares ChArUco, 30 mm squares, 22 mm markers DICT_5X5_100"``."""
        return (
            f"{self.columns}x{self.rows} squares ChArUco, {self.square_mm:g} mm squares, "
            f"{self.marker_mm:g} mm markers {self.dictionary}"
        )


def _check_ids(ids: Any, corner_count: int, name: str) -> np.ndarray:
    """Corner ids as a 1-D int64 array of unique values in ``0 .. corner_count - 1``."""
    arr = np.asarray(ids)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"`{name}` must be integer corner ids; got dtype {arr.dtype}.")
    idx = arr.astype(np.int64).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= corner_count):
        raise InputError(
            f"`{name}` must lie in 0..{corner_count - 1} (the board's corners); got "
            f"{idx.min()}..{idx.max()}."
        )
    if np.unique(idx).size != idx.size:
        raise InputError(f"`{name}` holds repeated corner ids.")
    return idx


@dataclass(frozen=True, eq=False)
class BoardDetection:
    """Result of :func:`detect_chessboard` or :func:`detect_charuco` for one image.

    Attributes
    ----------
    found : bool
        Whether the whole board (chessboard) or any corner (ChArUco) was found.
    corners_xy_px : numpy.ndarray, shape (N, 2), float64
        Inner corners as ``(x, y)`` = ``(column, row)`` pixels (read-only):
        row-major in the board's order for a chessboard, in the order of
        `corner_ids` for ChArUco; shape ``(0, 2)`` when not found.
    image_size_px : tuple of int
        ``(width, height)`` of the image.
    reason : str
        Why the board was not found (empty when found).
    detector : str
        Name of the detector used (a key of :data:`DETECTORS`, ``"charuco"``),
        or ``"given"``.
    corner_ids : numpy.ndarray of int64, shape (N,), or None
        ChArUco corner ids, one per corner (read-only, unique, >= 0; see
        :meth:`CharucoBoard.object_points`); None for a full chessboard.
    """

    found: bool
    corners_xy_px: np.ndarray
    image_size_px: tuple[int, int]
    reason: str = ""
    detector: str = "given"
    corner_ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        corners = np.array(self.corners_xy_px, dtype=np.float64).reshape(-1, 2)
        check_finite(corners, "corners_xy_px")
        corners.flags.writeable = False
        object.__setattr__(self, "corners_xy_px", corners)
        width, height = self.image_size_px
        object.__setattr__(self, "image_size_px", (int(width), int(height)))
        object.__setattr__(self, "found", bool(self.found))
        if self.found and corners.shape[0] == 0:
            raise InputError("a BoardDetection with found=True needs its `corners_xy_px`.")
        if self.corner_ids is not None:
            ids = _check_ids(self.corner_ids, np.iinfo(np.int64).max, "corner_ids")
            if ids.size != corners.shape[0]:
                raise InputError(
                    f"`corner_ids` must hold one id per corner ({corners.shape[0]}); "
                    f"got {ids.size}."
                )
            ids.flags.writeable = False
            object.__setattr__(self, "corner_ids", ids)


def _to_gray_u8(image: Any, name: str) -> np.ndarray:
    """An 8-bit gray copy for the detectors (uint8 gray is used as it is)."""
    arr = np.asarray(image)
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)):
        raise InputError(
            f"`{name}` must be one image of shape (H, W) or (H, W, 3); got {shape_str(arr.shape)}."
        )
    if arr.shape[0] < 8 or arr.shape[1] < 8:
        raise InputError(f"`{name}` is too small to hold a board; got {shape_str(arr.shape)}.")
    if arr.dtype == np.uint8:
        gray = arr
    else:
        values = as_float(arr, name)
        check_finite(values, name)
        lo, hi = float(values.min()), float(values.max())
        # Linear stretch to 0..255 for the detectors only; they normalise contrast anyway.
        scale = 255.0 / (hi - lo) if hi > lo else 0.0
        gray = np.round((values - lo) * scale).astype(np.uint8)
    if gray.ndim == 3:
        gray = cv2.cvtColor(np.ascontiguousarray(gray), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(gray)


def _detect_classic(
    gray: np.ndarray, board: Chessboard, subpix_window_px: int
) -> np.ndarray | None:
    """``findChessboardCorners`` + ``cornerSubPix`` (OpenCV's calibration sample)."""
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=_CLASSIC_FLAGS)
    if not found or corners is None:
        return None
    win = (subpix_window_px, subpix_window_px)
    corners = cv2.cornerSubPix(gray, corners, win, (-1, -1), _SUBPIX_CRITERIA)
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2)


def _detect_sb(gray: np.ndarray, board: Chessboard, subpix_window_px: int) -> np.ndarray | None:
    """``findChessboardCornersSB`` (sector-based, sub-pixel by itself)."""
    del subpix_window_px  # SB refines its own corners; the option is refused below
    found, corners = cv2.findChessboardCornersSB(gray, board.pattern_size, flags=_SB_FLAGS)
    if not found or corners is None:
        return None
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2)


#: Corner detectors by name: ``"classic"`` is ``findChessboardCorners`` +
#: ``cornerSubPix`` (11 × 11 half-window, 30 iterations / 0.1 px), the setting
#: of OpenCV's published result for its stereo sample; ``"sb"`` is
#: ``findChessboardCornersSB`` (exhaustive, accuracy flags).
DETECTORS: dict[str, Callable[[np.ndarray, Chessboard, int], np.ndarray | None]] = {
    "classic": _detect_classic,
    "sb": _detect_sb,
}


def detect_chessboard(
    image: Any,
    /,
    *,
    board: Chessboard,
    detector: str = "classic",
    subpix_window_px: int = 11,
) -> BoardDetection:
    """Find a chessboard's inner corners in one image.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, 3)
        Gray or RGB image, any real dtype. ``uint8`` is used as it is; other
        dtypes are stretched linearly (min → 0, max → 255) to an 8-bit copy
        for the detector. Not modified.
    board : Chessboard, keyword-only
        The target.
    detector : str, keyword-only
        A key of :data:`DETECTORS`: ``"classic"`` (default) or ``"sb"``.
    subpix_window_px : int, keyword-only
        Half side of ``cornerSubPix``'s search window for ``"classic"``
        (OpenCV's sample: 11, i.e. a 23 × 23 window). Keep it below half the
        corner spacing in pixels.

    Returns
    -------
    BoardDetection
        ``found=False`` with a reason when the whole board is not visible.

    Raises
    ------
    InputError
        For an image that is not ``(H, W)`` or ``(H, W, 3)``, holds NaN, an
        unknown `detector`, or `subpix_window_px` given with ``"sb"``.

    Examples
    --------
    >>> import numpy as np
    >>> board = Chessboard(4, 3, 10.0)
    >>> squares = (np.indices((4, 5)).sum(axis=0) % 2).astype(np.uint8) * 255
    >>> image = np.full((160, 200), 255, dtype=np.uint8)
    >>> image[30:130, 25:150] = np.kron(squares, np.ones((25, 25), dtype=np.uint8))
    >>> det = detect_chessboard(image, board=board)
    >>> det.found, det.corners_xy_px.shape
    (True, (12, 2))
    """
    check_choice(detector, DETECTORS, "detector")
    if not isinstance(board, Chessboard):
        raise InputError(f"`board` must be a Chessboard; got {type(board).__name__}.")
    if detector == "sb" and subpix_window_px != 11:
        raise InputError(
            "`subpix_window_px` applies to detector 'classic' only ('sb' refines its "
            f"corners itself); got subpix_window_px={subpix_window_px!r} with detector='sb'."
        )
    if isinstance(subpix_window_px, bool) or not isinstance(subpix_window_px, int | np.integer):
        raise InputError(f"`subpix_window_px` must be an integer >= 2; got {subpix_window_px!r}.")
    if subpix_window_px < 2:
        raise InputError(f"`subpix_window_px` must be an integer >= 2; got {subpix_window_px!r}.")
    gray = _to_gray_u8(image, "image")
    size = (int(gray.shape[1]), int(gray.shape[0]))
    corners = DETECTORS[detector](gray, board, int(subpix_window_px))
    if corners is None:
        reason = (
            f"no {board.columns}x{board.rows} chessboard found (detector {detector!r}): the "
            "board is not wholly in view, blurred, or the board size is wrong (inner corners, "
            "e.g. 9x6 for 10 × 7 squares)"
        )
        return BoardDetection(False, np.zeros((0, 2)), size, reason, detector)
    return BoardDetection(True, corners, size, "", detector)


def detect_charuco(image: Any, /, *, board: CharucoBoard) -> BoardDetection:
    """Find the ChArUco corners visible in one image, with their ids.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, 3)
        Gray or RGB image, any real dtype (converted as in
        :func:`detect_chessboard`). Not modified.
    board : CharucoBoard, keyword-only
        The target.

    Returns
    -------
    BoardDetection
        ``detector="charuco"``; `corners_xy_px` and `corner_ids` in ascending
        id order. ``found=True`` as soon as one corner is identified (the
        board may be partly out of view); :func:`calibrate_camera` uses views
        with at least :data:`MIN_CHARUCO_CORNERS` corners. ``found=False``
        with a reason when no marker or no corner is identified.

    Raises
    ------
    InputError
        For an image that is not ``(H, W)`` or ``(H, W, 3)``, holds NaN, or a
        `board` that is not a CharucoBoard.

    Notes
    -----
    ``cv2.aruco.CharucoDetector(board).detectBoard``: ArUco markers are found
    and decoded, the board pose in the image is interpolated from them, and
    each chessboard corner between two markers is refined to sub-pixel
    accuracy (``cornerSubPix``).
    """
    if not isinstance(board, CharucoBoard):
        raise InputError(f"`board` must be a CharucoBoard; got {type(board).__name__}.")
    gray = _to_gray_u8(image, "image")
    size = (int(gray.shape[1]), int(gray.shape[0]))
    detector = cv2.aruco.CharucoDetector(board.to_opencv())
    corners, ids, _, marker_ids = detector.detectBoard(gray)
    n_markers = 0 if marker_ids is None else int(np.asarray(marker_ids).size)
    if corners is None or ids is None or np.asarray(ids).size == 0:
        reason = (
            f"no ChArUco corner found ({board.describe()}; {n_markers} marker(s) of the "
            "board decoded): the board is not in view, blurred, or its size, marker size or "
            "dictionary is wrong"
        )
        return BoardDetection(False, np.zeros((0, 2)), size, reason, "charuco")
    ids_arr = np.asarray(ids, dtype=np.int64).reshape(-1)
    xy = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    order = np.argsort(ids_arr, kind="stable")
    return BoardDetection(True, xy[order], size, "", "charuco", ids_arr[order])
