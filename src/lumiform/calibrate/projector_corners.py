"""Chessboard corners seen by a projector: local homographies (Moreno & Taubin 2012).

A projector cannot see the board, so each sub-pixel board corner found in the
camera image is carried into projector pixels through the decoded structured
light around it: in a ``(2h+1) × (2h+1)`` camera window about the corner, a
homography from camera pixels ``(x, y)`` to the decoded projector pixels
``(u, v)`` is fitted robustly (RANSAC, then least squares on the inliers) and
the corner mapped through it (:func:`projector_corners`) — sub-pixel precision
that the integer codes alone do not have. Coordinates follow OpenCV
(``(x, y)`` = ``(column, row)``). :mod:`lumiform.calibrate.procam` calibrates
the pair from these corners.

References
----------
D. Moreno and G. Taubin, "Simple, accurate, and robust projector-camera
calibration", 2nd Int. Conf. on 3D Imaging, Modeling, Processing,
Visualization and Transmission (3DIMPVT), 464–471, 2012.
https://doi.org/10.1109/3DIMPVT.2012.77
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from lumiform._checks import as_float, check_positive, shape_str
from lumiform.errors import InputError

__all__ = ["ProjectorCorners", "projector_corners"]


@dataclass(frozen=True, eq=False)
class ProjectorCorners:
    """Chessboard corners transferred into projector pixels (:func:`projector_corners`).

    Attributes
    ----------
    projector_xy_px : numpy.ndarray, shape (N, 2), float64
        ``(u, v)`` projector pixels of each corner; NaN where not `ok`.
    ok : numpy.ndarray of bool, shape (N,)
        Corners with enough decoded pixels and a well-conditioned homography.
    pixels : numpy.ndarray of int64, shape (N,)
        Decoded pixels in each corner's window.
    inliers : numpy.ndarray of int64, shape (N,)
        Of those, the homography's inliers.
    residual_px : numpy.ndarray, shape (N,)
        RMS of the inliers about the local homography, projector pixels (about
        ``1/sqrt(12) ≈ 0.29`` for integer codes); NaN where not `ok`.
    reason : tuple of str
        Per corner, why it is not `ok` (empty string when it is).
    """

    projector_xy_px: np.ndarray
    ok: np.ndarray
    pixels: np.ndarray
    inliers: np.ndarray
    residual_px: np.ndarray
    reason: tuple[str, ...]


def _check_xy(points: Any, name: str) -> np.ndarray:
    arr = as_float(points, name).astype(np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(f"`{name}` must have shape (N, 2) as (x, y) pixels; got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"`{name}` holds NaN or infinite values.")
    return arr


def projector_corners(
    projector_px: Any,
    corners_xy_px: Any,
    /,
    *,
    half_window_px: int = 8,
    min_pixels: int | None = None,
    ransac_px: float = 1.5,
) -> ProjectorCorners:
    """Projector coordinates of camera points by local homographies (Moreno & Taubin §3.2).

    Parameters
    ----------
    projector_px : numpy.ndarray, shape (2, H, W)
        Decoded projector column ``u`` (``[0]``) and row ``v`` (``[1]``) per
        camera pixel, projector pixels; NaN where not decoded (as
        :attr:`lumiform.structured.DecodeResult.projector_px` for Gray code
        with ``axis="xy"``).
    corners_xy_px : array_like, shape (N, 2)
        Sub-pixel camera positions ``(x, y)`` of the chessboard corners.
    half_window_px : int, keyword-only
        Half side ``h`` of the square camera window around each corner (the
        window is ``(2h+1)²`` pixels). kamino410's implementation takes
        ``ceil(width / 180)``, 8 px at 1280 px.
    min_pixels : int, keyword-only, optional
        Fewest decoded pixels a window needs; default ``h²`` (a quarter of the
        window: the two black squares at a corner often do not decode).
    ransac_px : float, keyword-only
        RANSAC inlier threshold in projector pixels (a wrong Gray bit moves a
        code by a power of two, far beyond it; quantisation stays within 0.5).

    Returns
    -------
    ProjectorCorners

    Raises
    ------
    InputError
        For a `projector_px` that is not ``(2, H, W)`` or bad options.

    Notes
    -----
    For each corner ``c`` the decoded pixels ``p_i`` in its window and their
    codes ``q_i`` give the homography ``H`` minimising ``Σ |q_i − π(H p̃_i)|²``
    over the RANSAC inliers (``cv2.findHomography``, method ``RANSAC``, with
    its Levenberg–Marquardt refinement on the inliers); the corner's projector
    position is ``π(H c̃)`` (``π`` the perspective division). The homography
    is exact for a plane seen by two pinholes; lens distortion makes it hold
    locally, hence the small window.

    Examples
    --------
    >>> import numpy as np
    >>> rows, cols = np.mgrid[0:60, 0:80].astype(float)
    >>> proj = np.stack([0.5 * cols + 10.0, 0.5 * rows + 20.0])  # an affine map
    >>> res = projector_corners(proj, [[40.3, 30.6]])
    >>> np.round(res.projector_xy_px, 2).tolist(), bool(res.ok[0])
    ([[30.15, 35.3]], True)
    """
    maps = as_float(projector_px, "projector_px")
    if maps.ndim != 3 or maps.shape[0] != 2:
        raise InputError(
            "`projector_px` must have shape (2, H, W) (projector columns and rows per camera "
            f"pixel; decode Gray code with axis='xy'); got {shape_str(maps.shape)}."
        )
    corners = _check_xy(corners_xy_px, "corners_xy_px")
    if isinstance(half_window_px, bool) or int(half_window_px) != half_window_px:
        raise InputError(f"`half_window_px` must be an integer >= 2; got {half_window_px!r}.")
    h = int(half_window_px)
    if h < 2:
        raise InputError(f"`half_window_px` must be an integer >= 2; got {half_window_px!r}.")
    need = h * h if min_pixels is None else int(min_pixels)
    if need < 4:
        raise InputError(
            f"`min_pixels` must be >= 4 (a homography needs 4 points); got {min_pixels!r}."
        )
    thr = check_positive(ransac_px, "ransac_px")
    _, height, width = maps.shape
    n = corners.shape[0]
    out = np.full((n, 2), np.nan)
    ok = np.zeros(n, dtype=bool)
    pixels = np.zeros(n, dtype=np.int64)
    inliers = np.zeros(n, dtype=np.int64)
    resid = np.full(n, np.nan)
    reasons: list[str] = []
    offsets = np.arange(-h, h + 1)
    for k, (cx, cy) in enumerate(corners):
        ix, iy = int(np.rint(cx)), int(np.rint(cy))
        if ix - h < 0 or iy - h < 0 or ix + h >= width or iy + h >= height:
            reasons.append(f"window of ±{h} px around ({cx:.1f}, {cy:.1f}) leaves the image")
            continue
        ys, xs = np.meshgrid(iy + offsets, ix + offsets, indexing="ij")
        u = maps[0, ys, xs]
        v = maps[1, ys, xs]
        good = np.isfinite(u) & np.isfinite(v)
        pixels[k] = int(good.sum())
        if pixels[k] < need:
            reasons.append(
                f"only {pixels[k]} decoded pixels in the {2 * h + 1}x{2 * h + 1} window "
                f"(need {need})"
            )
            continue
        src = np.stack([xs[good], ys[good]], axis=1).astype(np.float64)
        dst = np.stack([u[good], v[good]], axis=1).astype(np.float64)
        H, mask = cv2.findHomography(src, dst, cv2.RANSAC, thr, maxIters=2000, confidence=0.999)
        if H is None or mask is None or not np.all(np.isfinite(H)):
            reasons.append("no homography fits the decoded pixels (degenerate window)")
            continue
        inl = mask.reshape(-1).astype(bool)
        inliers[k] = int(inl.sum())
        if inliers[k] < need:
            reasons.append(
                f"only {inliers[k]} of {pixels[k]} decoded pixels agree with a homography "
                f"within {thr:g} px (need {need})"
            )
            continue
        q = H @ np.array([cx, cy, 1.0])
        mapped = H @ np.vstack([src[inl].T, np.ones(inliers[k])])
        err = mapped[:2] / mapped[2] - dst[inl].T
        resid[k] = math.sqrt(float(np.mean(np.sum(err**2, axis=0))))
        out[k] = q[:2] / q[2]
        ok[k] = True
        reasons.append("")
    return ProjectorCorners(out, ok, pixels, inliers, resid, tuple(reasons))
