"""Metric 3-D points and height maps from a calibrated camera–projector pair.

With a calibrated pair — anything of the :class:`ProcamModel` shape, such as
:class:`lumiform.calibrate.procam.ProcamCalibration` (the projector as an
inverse camera, Moreno & Taubin 2012) — every camera pixel with a decoded
projector coordinate is triangulated in the camera frame (OpenCV's: origin at
the camera centre, x right, y down, z forward, millimetres):

* **column (or row) only** — ray–plane: the camera ray
  ``X(s) = s · d``, ``d = (x_n, y_n, 1)`` (the undistorted, normalised camera
  pixel), meets the projector's light plane of the decoded column ``u``. With
  an undistorted projector that plane is ``n_pᵀ (R X + T) = 0`` with
  ``n_p = (1, 0, −(u − c_x)/f_x)`` in projector coordinates, so

      s = −n_pᵀ T / (n_pᵀ R d)

  (rows: ``n_p = (0, 1, −(v − c_y)/f_y)``). Projector lens distortion bends the
  "plane" of a column; the depth is then refined by Newton's method on
  ``u(s) − u = 0``, ``u(s)`` the column at which the projector (with its lens
  model) sees ``X(s)``, until the column error is below 1e-9 px.
* **column and row** — ray–ray: the projector pixel ``(u, v)`` is undistorted
  to its ray ``C_p + t · Rᵀ d_p`` (``C_p = −Rᵀ T``, the projector centre); the
  point is the midpoint of the shortest segment between the two rays (the
  least-squares point for two rays of equal weight), and the segment's length
  is returned as ``gap_mm``, a per-pixel consistency check.

:func:`height_map_from_points` resamples points onto a regular grid on a chosen
reference plane (height = signed distance toward the camera).

References
----------
D. Moreno and G. Taubin, "Simple, accurate, and robust projector-camera
calibration", 3DIMPVT 2012, 464–471. https://doi.org/10.1109/3DIMPVT.2012.77

R. Hartley and P. Sturm, "Triangulation", Computer Vision and Image
Understanding 68(2), 146–157, 1997 (midpoint method).
https://doi.org/10.1006/cviu.1997.0547
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np

from lumiform._checks import as_float, check_choice, check_positive, shape_str
from lumiform.camera_model import CameraIntrinsics
from lumiform.errors import InputError
from lumiform.structured.decode import DecodeResult
from lumiform.types import HeightMap

__all__ = [
    "ProcamModel",
    "ProcamPoints",
    "ReferencePlane",
    "camera_grid",
    "height_map_from_points",
    "points_from_decode",
    "triangulate_procam",
]


@runtime_checkable
class ProcamModel(Protocol):
    """What triangulation needs of a calibrated camera–projector pair.

    :class:`lumiform.calibrate.procam.ProcamCalibration` is one; the method
    asks only for the geometry, so it does not depend on how it was calibrated.

    Attributes
    ----------
    camera, projector : CameraIntrinsics
        Intrinsics and lens model of each device.
    translation_mm : tuple of 3 float
        ``T`` of ``X_projector = R · X_camera + T``, millimetres.
    """

    camera: CameraIntrinsics
    projector: CameraIntrinsics
    translation_mm: tuple[float, float, float]

    def rotation_matrix(self) -> np.ndarray:
        """``R``, shape (3, 3): camera coordinates to projector coordinates."""
        ...


_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass(frozen=True, eq=False)
class ProcamPoints:
    """Triangulated points (:func:`triangulate_procam`).

    Attributes
    ----------
    points_mm : numpy.ndarray, shape (..., 3), float64
        Points in the camera frame (x right, y down, z forward), mm; NaN where
        not `valid`. Leading shape: that of the camera pixels.
    valid : numpy.ndarray of bool, shape (...)
        Finite input, in front of both devices, not (nearly) parallel rays.
    gap_mm : numpy.ndarray or None, shape (...)
        Ray–ray: length of the shortest segment between the camera and the
        projector ray, mm (0 for exact correspondences); None for ray–plane.
    method : {"plane", "rays"}
        Ray–plane (one projector coordinate) or ray–ray (both).
    """

    points_mm: np.ndarray
    valid: np.ndarray
    gap_mm: np.ndarray | None
    method: str

    @property
    def depth_mm(self) -> np.ndarray:
        """``z`` of each point (distance along the camera axis), mm, NaN where invalid."""
        return self.points_mm[..., 2]


def _normalised(xy_px: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    """Undistorted normalised image coordinates ``(x_n, y_n)`` of pixels ``(N, 2)``."""
    if xy_px.shape[0] == 0:
        return np.zeros((0, 2))
    out = cv2.undistortPoints(
        np.ascontiguousarray(xy_px, dtype=np.float64).reshape(-1, 1, 2),
        cam.camera_matrix(),
        cam.distortion.as_opencv(),
        R=None,
        P=np.eye(3),
        criteria=_CRITERIA,
    )
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def _project(points: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    """Pixels ``(N, 2)`` of points ``(N, 3)`` given in that device's frame (OpenCV's model)."""
    z = points[:, 2]
    x = points[:, 0] / z
    y = points[:, 1] / z
    d = cam.distortion
    r2 = x * x + y * y
    radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3))
    xd = x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x)
    yd = y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y
    return np.stack([cam.fx * xd + cam.cx, cam.fy * yd + cam.cy], axis=1)


def triangulate_procam(
    camera_xy_px: Any,
    projector_px: Any,
    calibration: ProcamModel,
    /,
    *,
    axis: str = "x",
    max_gap_mm: float | None = None,
) -> ProcamPoints:
    """Triangulate camera pixels with their decoded projector coordinates.

    Parameters
    ----------
    camera_xy_px : array_like, shape (..., 2)
        Camera pixels ``(x, y)`` = ``(column, row)`` (OpenCV convention; for a
        full decoded map use ``np.stack(np.meshgrid(cols, rows), -1)`` or
        :func:`camera_grid`), distorted (as captured).
    projector_px : array_like, shape (...) or (..., 2)
        The projector coordinate of each camera pixel, projector pixels, NaN
        where not decoded: for ``axis="x"`` the column ``u``, for ``"y"`` the
        row ``v``, for ``"xy"`` the pair ``(u, v)`` in the last axis.
    calibration : ProcamModel
    axis : {"x", "y", "xy"}, keyword-only
        Which projector coordinates are given; ``"x"``/``"y"`` triangulate
        ray–plane, ``"xy"`` ray–ray.
    max_gap_mm : float, keyword-only, optional
        Ray–ray only: mark points whose rays pass farther apart than this as
        invalid (a decoding error).

    Returns
    -------
    ProcamPoints

    Raises
    ------
    InputError
        For mismatched shapes, an unknown `axis`, or `max_gap_mm` with a
        single coordinate.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform.calibrate import CameraIntrinsics, Chessboard
    >>> from lumiform.calibrate.procam import ProcamCalibration
    >>> cam = CameraIntrinsics(1000.0, 1000.0, 320.0, 240.0, 640, 480)
    >>> prj = CameraIntrinsics(800.0, 800.0, 400.0, 300.0, 800, 600)
    >>> cal = ProcamCalibration(cam, prj, (0.0, 0.0, 0.0), (-100.0, 0.0, 0.0),
    ...                         0.0, 0.0, 0.0, (), (), Chessboard(9, 7, 75.0), ())
    >>> # a point 500 mm in front of the camera on its axis: projector column 400 - 160
    >>> res = triangulate_procam([[320.0, 240.0]], [240.0], cal)
    >>> np.round(res.points_mm, 6).tolist()
    [[0.0, 0.0, 500.0]]
    """
    if not isinstance(calibration, ProcamModel):
        raise InputError(
            "`calibration` must be a projector–camera calibration (a ProcamCalibration from "
            f"lumiform.calibrate.calibrate_procam); got {type(calibration).__name__}."
        )
    check_choice(axis, ("x", "y", "xy"), "axis")
    cam_xy = as_float(camera_xy_px, "camera_xy_px").astype(np.float64)
    if cam_xy.ndim < 1 or cam_xy.shape[-1] != 2:
        raise InputError(
            "`camera_xy_px` must have shape (..., 2) as (x, y) pixels; got "
            f"{shape_str(cam_xy.shape)}."
        )
    lead = cam_xy.shape[:-1]
    proj = as_float(projector_px, "projector_px").astype(np.float64)
    want = (*lead, 2) if axis == "xy" else lead
    if proj.shape != want:
        raise InputError(
            f"`projector_px` must have shape {shape_str(want)} for axis={axis!r} and camera "
            f"pixels of shape {shape_str(cam_xy.shape)}; got {shape_str(proj.shape)}."
        )
    if max_gap_mm is not None:
        if axis != "xy":
            raise InputError("`max_gap_mm` applies to axis='xy' (ray–ray) only.")
        max_gap_mm = check_positive(max_gap_mm, "max_gap_mm")
    flat_cam = cam_xy.reshape(-1, 2)
    flat_prj = proj.reshape(-1, 2) if axis == "xy" else proj.reshape(-1)
    ok = np.all(np.isfinite(flat_cam), axis=1)
    ok &= np.all(np.isfinite(flat_prj), axis=1) if axis == "xy" else np.isfinite(flat_prj)
    n = flat_cam.shape[0]
    points = np.full((n, 3), np.nan)
    gap = np.full(n, np.nan) if axis == "xy" else None
    idx = np.flatnonzero(ok)
    R = np.ascontiguousarray(calibration.rotation_matrix())
    T = np.asarray(calibration.translation_mm, dtype=np.float64)
    d_cam = np.ones((idx.size, 3))
    d_cam[:, :2] = _normalised(flat_cam[idx], calibration.camera)
    with np.errstate(divide="ignore", invalid="ignore"):
        if axis == "xy":
            pts, g, good = _ray_ray(d_cam, flat_prj[idx], calibration, R, T)
            if max_gap_mm is not None:
                good &= g <= max_gap_mm
            assert gap is not None
            gap[idx[good]] = g[good]
        else:
            pts, good = _ray_plane(d_cam, flat_prj[idx], calibration, R, T, axis)
    points[idx[good]] = pts[good]
    valid = np.zeros(n, dtype=bool)
    valid[idx[good]] = True
    return ProcamPoints(
        points.reshape(*lead, 3),
        valid.reshape(lead),
        None if gap is None else gap.reshape(lead),
        "rays" if axis == "xy" else "plane",
    )


def _ray_ray(
    d_cam: np.ndarray, uv: np.ndarray, cal: ProcamModel, R: np.ndarray, T: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoints of camera rays ``s·d_cam`` and projector rays through pixels `uv`."""
    d_prj = np.ones((uv.shape[0], 3))
    d_prj[:, :2] = _normalised(uv, cal.projector)
    e = d_prj @ R  # rows: Rᵀ d_p, the projector ray direction in the camera frame
    c = -R.T @ T  # projector centre
    # minimise |s d - (c + t e)|²:  [d·d  -d·e; d·e  -e·e] [s t]ᵀ = [d·c  e·c]ᵀ
    a = np.einsum("ij,ij->i", d_cam, d_cam)
    b = np.einsum("ij,ij->i", d_cam, e)
    cc = np.einsum("ij,ij->i", e, e)
    dc = d_cam @ c
    ec = e @ c
    den = a * cc - b * b
    s = (cc * dc - b * ec) / den
    t = (b * dc - a * ec) / den
    p_cam = s[:, None] * d_cam
    p_prj = c + t[:, None] * e
    mid = 0.5 * (p_cam + p_prj)
    gap = np.linalg.norm(p_cam - p_prj, axis=1)
    # near-parallel rays (den ~ 0) or points behind a device are invalid
    sin2 = den / (a * cc)
    good = np.isfinite(mid).all(axis=1) & (sin2 > 1e-12) & (s > 0) & (t > 0)
    return mid, gap, good


def _ray_plane(
    d_cam: np.ndarray,
    coord: np.ndarray,
    cal: ProcamModel,
    R: np.ndarray,
    T: np.ndarray,
    axis: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth along camera rays where the projector sees coordinate `coord` (Newton)."""
    prj = cal.projector
    k = 0 if axis == "x" else 1
    f, c0 = (prj.fx, prj.cx) if axis == "x" else (prj.fy, prj.cy)
    Rt = np.ascontiguousarray(R.T)  # (N, 3) @ a transposed view is ~100x slower in numpy
    normal = np.zeros((coord.size, 3))
    normal[:, k] = 1.0
    normal[:, 2] = -(coord - c0) / f
    # n_pᵀ (R s d + T) = 0  →  s = −n_pᵀT / (n_pᵀ R d)
    s = -(normal @ T) / np.einsum("ij,ij->i", normal, d_cam @ Rt)
    lens = prj.distortion
    distorted = any(v != 0.0 for v in lens.as_opencv())
    if distorted:
        for _ in range(30):
            x_cam = s[:, None] * d_cam
            x_prj = x_cam @ Rt + T
            ds = 1e-6 * np.abs(s) + 1e-9
            x_prj2 = (s + ds)[:, None] * d_cam @ Rt + T
            u1 = _project(x_prj, prj)[:, k]
            u2 = _project(x_prj2, prj)[:, k]
            slope = (u2 - u1) / ds
            step = (u1 - coord) / slope
            s = s - step
            if np.all(~np.isfinite(step) | (np.abs(step * slope) < 1e-9)):
                break
    pts = s[:, None] * d_cam
    z_prj = (pts @ Rt + T)[:, 2]
    good = np.isfinite(pts).all(axis=1) & (s > 0) & (z_prj > 0)
    if distorted:
        err = np.abs(_project(pts @ Rt + T, prj)[:, k] - coord)
        good &= err < 1e-6
    return pts, good


def points_from_decode(
    decoded: DecodeResult,
    calibration: ProcamModel,
    /,
    *,
    max_gap_mm: float | None = None,
) -> ProcamPoints:
    """Triangulate every valid pixel of a decoded capture: a dense ``(H, W, 3)`` point map.

    Parameters
    ----------
    decoded : DecodeResult
        From :func:`lumiform.structured.decode` (any scheme). Its axis decides
        the method: ``"xy"`` (Gray code of columns and rows) ray–ray, ``"x"``
        or ``"y"`` ray–plane. Pixels not ``decoded.valid`` are invalid.
    calibration : ProcamModel
        Of the same camera resolution as the captures.
    max_gap_mm : float, keyword-only, optional
        Ray–ray only: see :func:`triangulate_procam`.

    Returns
    -------
    ProcamPoints
        ``points_mm`` of shape ``(H, W, 3)``; ``depth_mm`` is then a depth map
        on the camera's own pixel grid.

    Raises
    ------
    InputError
        If the capture size differs from the calibrated camera's.
    """
    if not isinstance(decoded, DecodeResult):
        raise InputError(
            f"`decoded` must be a DecodeResult from decode; got {type(decoded).__name__}."
        )
    shape = decoded.valid.shape
    cam = calibration.camera if isinstance(calibration, ProcamModel) else None
    if cam is not None and shape != (cam.height_px, cam.width_px):
        raise InputError(
            f"the captures are {shape[1]}x{shape[0]} px but the camera was calibrated at "
            f"{cam.width_px}x{cam.height_px} px; a calibration holds at its own resolution."
        )
    coord = np.where(decoded.valid, decoded.projector_px, np.nan)
    if decoded.axis == "xy":
        coord = np.moveaxis(coord, 0, -1)
    return triangulate_procam(
        camera_grid(shape), coord, calibration, axis=decoded.axis, max_gap_mm=max_gap_mm
    )


def camera_grid(shape: tuple[int, int]) -> np.ndarray:
    """Pixel centres ``(x, y)`` of an ``(H, W)`` camera image, shape ``(H, W, 2)``.

    Examples
    --------
    >>> camera_grid((2, 3))[1, 2].tolist()
    [2.0, 1.0]
    """
    height, width = (int(v) for v in shape)
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack([xs, ys], axis=-1)


@dataclass(frozen=True)
class ReferencePlane:
    """A plane in the camera frame: heights are signed distances from it toward the camera.

    Attributes
    ----------
    normal : tuple of 3 float
        Unit normal, pointing toward the camera (``normal · point < 0``; it is
        flipped to do so).
    point_mm : tuple of 3 float
        A point of the plane, mm; also the origin of the height map's grid.

    Examples
    --------
    >>> plane = ReferencePlane.at_depth(500.0)
    >>> plane.normal, plane.point_mm
    ((0.0, 0.0, -1.0), (0.0, 0.0, 500.0))
    """

    normal: tuple[float, float, float]
    point_mm: tuple[float, float, float]

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=np.float64).reshape(-1)
        p = np.asarray(self.point_mm, dtype=np.float64).reshape(-1)
        if n.size != 3 or p.size != 3 or not (np.isfinite(n).all() and np.isfinite(p).all()):
            raise InputError(
                f"`normal` and `point_mm` must be 3 finite numbers each; got {self.normal!r}, "
                f"{self.point_mm!r}."
            )
        norm = float(np.linalg.norm(n))
        if norm == 0:
            raise InputError("`normal` must not be the zero vector.")
        n = n / norm
        if float(n @ p) > 0:  # the camera (origin) must lie on the positive side
            n = -n
        object.__setattr__(self, "normal", tuple(float(v) for v in n))
        object.__setattr__(self, "point_mm", tuple(float(v) for v in p))

    @classmethod
    def at_depth(cls, z_mm: float) -> ReferencePlane:
        """The plane ``z = z_mm`` perpendicular to the camera axis."""
        z = check_positive(z_mm, "z_mm")
        return cls((0.0, 0.0, -1.0), (0.0, 0.0, z))

    @classmethod
    def fit(cls, points_mm: Any) -> ReferencePlane:
        """Least-squares plane through points ``(..., 3)`` (NaN rows ignored).

        The normal is the singular vector of least variance of the centred
        points; the point is their centroid.

        Raises
        ------
        InputError
            With fewer than 3 finite points.
        """
        pts = as_float(points_mm, "points_mm").astype(np.float64).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.shape[0] < 3:
            raise InputError(
                "`points_mm` must hold at least 3 finite points to fit a plane; got "
                f"{pts.shape[0]}."
            )
        centroid = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centroid, full_matrices=False)
        return cls(tuple(vt[2]), tuple(centroid))

    def distance_mm(self, points_mm: Any) -> np.ndarray:
        """Signed distance of points ``(..., 3)`` from the plane, positive toward the camera."""
        pts = as_float(points_mm, "points_mm").astype(np.float64)
        return (pts - np.asarray(self.point_mm)) @ np.asarray(self.normal)

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """In-plane ``e_x`` (camera x projected), ``e_y`` (= n × e_x: "up"), and ``n``."""
        n = np.asarray(self.normal)
        ex = np.array([1.0, 0.0, 0.0]) - n[0] * n
        if np.linalg.norm(ex) < 1e-9:  # plane perpendicular to camera x: use camera y
            ex = np.array([0.0, -1.0, 0.0]) - (-n[1]) * n
        ex /= np.linalg.norm(ex)
        ey = np.cross(n, ex)
        return ex, ey, n


def height_map_from_points(
    points_mm: Any,
    /,
    *,
    plane: ReferencePlane,
    pixel_size_mm: float,
    extent_mm: tuple[float, float, float, float] | None = None,
) -> HeightMap:
    """Resample 3-D points onto a regular grid on a reference plane.

    Parameters
    ----------
    points_mm : array_like, shape (..., 3)
        Points in the camera frame (from :func:`triangulate_procam`); NaN rows
        are ignored.
    plane : ReferencePlane, keyword-only
        The reference: heights are signed distances from it toward the camera;
        the grid's x axis is the camera's x projected onto it, y = n × x
        (lumiform's "up", toward the image top).
    pixel_size_mm : float, keyword-only
        Grid step (square cells), mm.
    extent_mm : tuple of 4 float, keyword-only, optional
        ``(x_min, x_max, y_min, y_max)`` of the grid in plane coordinates
        (origin at ``plane.point_mm``); default the points' bounding box.

    Returns
    -------
    HeightMap
        Each cell holds the mean height of the points falling in it, NaN for
        empty cells; ``meta`` records the plane, the grid's origin and axes in
        the camera frame (``origin_mm`` is the centre of cell ``[0, 0]``) and
        the points per cell.

    Raises
    ------
    InputError
        For points not of shape ``(..., 3)``, no finite point, or a grid of more
        than 10⁸ cells.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[0.0, 0.0, 100.0], [1.0, 0.0, 99.0], [0.0, -1.0, 98.0]])
    >>> hm = height_map_from_points(pts, plane=ReferencePlane.at_depth(100.0), pixel_size_mm=1.0)
    >>> hm.shape, hm.z_mm.tolist()
    ((2, 2), [[2.0, nan], [0.0, 1.0]])
    """
    if not isinstance(plane, ReferencePlane):
        raise InputError(f"`plane` must be a ReferencePlane; got {type(plane).__name__}.")
    step = check_positive(pixel_size_mm, "pixel_size_mm")
    pts = as_float(points_mm, "points_mm").astype(np.float64)
    if pts.ndim < 1 or pts.shape[-1] != 3:
        raise InputError(f"`points_mm` must have shape (..., 3); got {shape_str(pts.shape)}.")
    pts = pts.reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] == 0:
        raise InputError("`points_mm` holds no finite point; nothing to resample.")
    ex, ey, n = plane.axes()
    rel = pts - np.asarray(plane.point_mm)
    x, y, h = rel @ ex, rel @ ey, rel @ n
    if extent_mm is None:
        x0, x1, y0, y1 = float(x.min()), float(x.max()), float(y.min()), float(y.max())
    else:
        x0, x1, y0, y1 = (float(v) for v in extent_mm)
        if not (x1 > x0 and y1 > y0):
            raise InputError(
                f"`extent_mm` must be (x_min, x_max, y_min, y_max); got {extent_mm!r}."
            )
    width = int(np.floor((x1 - x0) / step + 0.5)) + 1
    height = int(np.floor((y1 - y0) / step + 0.5)) + 1
    if width * height > 100_000_000:
        raise InputError(
            f"a {width} x {height} grid at {step:g} mm is too large; pass a larger "
            "`pixel_size_mm`."
        )
    col = np.floor((x - x0) / step + 0.5).astype(np.int64)
    row = np.floor((y1 - y) / step + 0.5).astype(np.int64)  # row 0 at the top (largest y)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    cell = row[inside] * width + col[inside]
    count = np.bincount(cell, minlength=width * height)
    total = np.bincount(cell, weights=h[inside], minlength=width * height)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(count > 0, total / count, np.nan).reshape(height, width)
    origin = np.asarray(plane.point_mm) + x0 * ex + y1 * ey
    meta = {
        "method": "procam point cloud resampled on a reference plane",
        "plane_normal": list(plane.normal),
        "plane_point_mm": list(plane.point_mm),
        "origin_mm": origin.tolist(),
        "x_axis": ex.tolist(),
        "y_axis": ey.tolist(),
        "points_per_cell_max": int(count.max()),
    }
    return HeightMap(z, (step, step), meta)
