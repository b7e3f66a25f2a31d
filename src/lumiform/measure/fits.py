"""Least-squares form fits on height maps: sphere, cylinder, and flatness.

Each fit uses the valid pixels of a region as points ``(x, y, z)`` in mm (x right,
y up, 0 at the image centre, z toward the camera) and reports the fitted shape,
the residuals (geometric, i.e. orthogonal distance to the shape, signed positive
outside) as a map, and their RMS and maximum absolute value. The least-squares
plane is :func:`lumiform.measure.fit_plane` (``iterations=0`` for the plain fit
without outlier rejection), which :func:`flatness` uses.

Methods as implemented
----------------------
* **Sphere**: the algebraic fit ``x² + y² + z² = 2a·x + 2b·y + 2c·z + d``
  (linear least squares; centre ``(a, b, c)``, ``R² = d + a² + b² + c²``), then the
  geometric fit minimising ``Σ (‖p − centre‖ − R)²`` with
  :func:`scipy.optimize.least_squares` (trust-region reflective) from it.
  References: Pratt (1987), doi:10.1145/37402.37420; Forbes (1989), NPL DITC 140/89.
* **Cylinder**: the axis has direction ``u = (cos θ cos φ, sin θ cos φ, sin φ)``
  (θ the azimuth from +x toward +y, φ the elevation; ``axis="horizontal"`` fixes
  φ = 0, an axis parallel to the image plane) and passes through ``d·v + e·w``,
  ``v = (−sin θ, cos θ, 0)``, ``w = u × v``. The geometric residual
  ``‖(p − a) − ((p − a)·u) u‖ − R`` is minimised by
  :func:`scipy.optimize.least_squares`, started from a quadratic fit of z: its
  Hessian's eigenvector of least curvature gives θ, the other eigenvalue κ gives
  ``R = 1/|κ|``, the ridge position gives d and the apex height plus ``1/κ`` gives
  the axis height e.
* **Flatness**: peak-to-valley of the residuals to the least-squares plane (LSPL,
  ISO 12781-1 / ISO 12781-2), or of the minimum-zone pair of parallel planes
  (MZPL: the smallest t with ``0 <= z − (a·x + b·y + c) <= t`` for all points),
  solved as a linear programme with :func:`scipy.optimize.linprog` (HiGHS). The
  minimum zone is never larger than the least-squares value; ISO 12781 takes the
  minimum zone as the default specification operator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from lumiform._checks import check_choice, check_mask
from lumiform.errors import InputError
from lumiform.measure.leveling import Plane, fit_plane
from lumiform.measure.processing import _check_heightmap
from lumiform.types import HeightMap

__all__ = ["CylinderFit", "Flatness", "SphereFit", "fit_cylinder", "fit_sphere", "flatness"]


def _points(hm: HeightMap, region: Any, minimum: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    use = check_mask(region, hm.shape, "region") & hm.mask
    if use.sum() < minimum:
        raise InputError(
            f"the region has {int(use.sum())} valid pixels; a {what} fit needs at least {minimum}."
        )
    x, y = hm.coordinates_mm()
    pts = np.column_stack([x[use], y[use], hm.z_mm[use].astype(np.float64)])
    return pts, use


def _residual_map(shape: tuple[int, int], use: np.ndarray, residual: np.ndarray) -> np.ndarray:
    out = np.full(shape, np.nan)
    out[use] = residual
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class SphereFit:
    """Least-squares (geometric) sphere.

    Attributes
    ----------
    centre_mm : tuple of float
        ``(x, y, z)`` of the centre.
    radius_mm : float
        Radius.
    rms_mm, max_abs_mm : float
        RMS and largest absolute radial residual.
    n_pixels : int
        Points used.
    residual_mm : numpy.ndarray, shape (H, W)
        Radial residual ``‖p − centre‖ − R`` (positive outside); NaN off the region.
    """

    centre_mm: tuple[float, float, float]
    radius_mm: float
    rms_mm: float
    max_abs_mm: float
    n_pixels: int
    residual_mm: np.ndarray


def fit_sphere(heightmap: HeightMap, /, *, region: Any = None) -> SphereFit:
    """Fit a sphere to the valid pixels of `region` (algebraic start, geometric refinement).

    Parameters
    ----------
    heightmap : HeightMap
        The map.
    region : array_like of bool, shape (H, W), optional
        Pixels on the sphere; all valid pixels when omitted.

    Returns
    -------
    SphereFit

    Raises
    ------
    InputError
        Fewer than 4 valid pixels, or points that do not determine a sphere
        (coplanar: a plane has no finite radius).

    References
    ----------
    V. Pratt, "Direct least-squares fitting of algebraic surfaces", SIGGRAPH 1987,
    doi:10.1145/37402.37420. A. B. Forbes, "Least-squares best-fit geometric
    elements", NPL Report DITC 140/89, 1989.

    Examples
    --------
    >>> from lumiform.sim import render_truth
    >>> truth = render_truth("sphere-cap", (120, 120), (0.4, 0.4))  # R 30, cap 10 mm
    >>> fit = fit_sphere(HeightMap(truth.height_mm, (0.4, 0.4)), region=truth.mask)
    >>> round(fit.radius_mm, 6), tuple(round(c, 6) + 0.0 for c in fit.centre_mm)
    (30.0, (0.0, 0.0, -20.0))
    """
    hm = _check_heightmap(heightmap)
    pts, use = _points(hm, region, 4, "sphere")
    mean = pts.mean(axis=0)
    q = pts - mean
    A = np.column_stack([2 * q, np.ones(q.shape[0])])
    coeffs, _, rank, sv = np.linalg.lstsq(A, (q**2).sum(axis=1), rcond=None)
    r2 = coeffs[3] + float(coeffs[:3] @ coeffs[:3])
    if rank < 4 or not np.isfinite(r2) or r2 <= 0 or sv[-1] < 1e-12 * sv[0]:
        raise InputError(
            "the points do not determine a sphere (they are coplanar or nearly so); "
            "fit a plane instead, or use a region on a curved surface."
        )

    def residual(params: np.ndarray) -> np.ndarray:
        return np.linalg.norm(q - params[:3], axis=1) - params[3]

    start = np.array([*coeffs[:3], math.sqrt(r2)])
    sol = optimize.least_squares(residual, start, method="trf", x_scale="jac")
    centre = sol.x[:3] + mean
    radius = abs(float(sol.x[3]))
    res = np.linalg.norm(pts - centre, axis=1) - radius
    return SphereFit(
        centre_mm=(float(centre[0]), float(centre[1]), float(centre[2])),
        radius_mm=radius,
        rms_mm=float(np.sqrt(np.mean(res**2))),
        max_abs_mm=float(np.max(np.abs(res))),
        n_pixels=int(use.sum()),
        residual_mm=_residual_map(hm.shape, use, res),
    )


@dataclass(frozen=True)
class CylinderFit:
    """Least-squares (geometric) cylinder.

    Attributes
    ----------
    radius_mm : float
        Radius.
    axis_point_mm : tuple of float
        ``(x, y, z)`` of the axis point closest to the origin (the image centre at
        z = 0).
    axis_direction : tuple of float
        Unit direction of the axis, with a non-negative x component (y when x = 0).
    axis_angle_deg : float
        Azimuth of the axis in the xy plane, from +x toward +y, in [0, 180).
    axis_elevation_deg : float
        Angle of the axis above the xy plane (0 for ``axis="horizontal"``).
    rms_mm, max_abs_mm : float
        RMS and largest absolute radial residual.
    n_pixels : int
        Points used.
    residual_mm : numpy.ndarray, shape (H, W)
        Radial residual (distance to the axis minus R); NaN off the region.
    """

    radius_mm: float
    axis_point_mm: tuple[float, float, float]
    axis_direction: tuple[float, float, float]
    axis_angle_deg: float
    axis_elevation_deg: float
    rms_mm: float
    max_abs_mm: float
    n_pixels: int
    residual_mm: np.ndarray


def _cylinder_frame(theta: float, phi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.array([math.cos(theta) * math.cos(phi), math.sin(theta) * math.cos(phi), math.sin(phi)])
    v = np.array([-math.sin(theta), math.cos(theta), 0.0])
    return u, v, np.cross(u, v)


def _cylinder_distance(q: np.ndarray, theta: float, phi: float, d: float, e: float) -> np.ndarray:
    u, v, w = _cylinder_frame(theta, phi)
    rel = q - (d * v + e * w)
    return np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)


def fit_cylinder(
    heightmap: HeightMap, /, *, region: Any = None, axis: str = "horizontal"
) -> CylinderFit:
    """Fit a cylinder to the valid pixels of `region` (geometric least squares).

    Parameters
    ----------
    heightmap : HeightMap
        The map.
    region : array_like of bool, shape (H, W), optional
        Pixels on the cylinder; all valid pixels when omitted.
    axis : {"horizontal", "free"}
        ``"horizontal"``: the axis lies parallel to the image (xy) plane;
        ``"free"``: it may also tilt toward the camera.

    Returns
    -------
    CylinderFit

    Raises
    ------
    InputError
        Too few valid pixels (6, 7 for a free axis), an unknown `axis`, or a region
        without curvature (a plane has no finite radius).

    Notes
    -----
    Parameterisation and start values in the module docstring. The fit is local:
    it converges to the cylinder the quadratic start points at, which holds for
    any region that shows a clear curvature across the axis.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((60, 80), (0.1, 0.1))
    >>> z = np.sqrt(25.0 - y**2) - 4.0  # R = 5 mm, axis along x at z = −4
    >>> fit = fit_cylinder(HeightMap(z, (0.1, 0.1)))
    >>> round(fit.radius_mm, 6), round(fit.axis_angle_deg % 180, 6), round(fit.axis_point_mm[2], 6)
    (5.0, 0.0, -4.0)
    """
    hm = _check_heightmap(heightmap)
    check_choice(axis, ("free", "horizontal"), "axis")
    free = axis == "free"
    pts, use = _points(hm, region, 7 if free else 6, "cylinder")
    mean = pts.mean(axis=0)
    q = pts - mean
    # start: quadratic z ≈ c + g·p + ½ pᵀ H p in the centred coordinates
    X, Y = q[:, 0], q[:, 1]
    A = np.column_stack([np.ones_like(X), X, Y, 0.5 * X**2, X * Y, 0.5 * Y**2])
    coeffs, _, rank, _ = np.linalg.lstsq(A, q[:, 2], rcond=None)
    if rank < 6:
        raise InputError(
            "the region's pixels do not determine a quadratic start for the cylinder fit; "
            "use a region that spans both directions."
        )
    c0, gx, gy, hxx, hxy, hyy = coeffs
    evals, evecs = np.linalg.eigh(np.array([[hxx, hxy], [hxy, hyy]]))
    order = np.argsort(np.abs(evals))
    kappa = float(evals[order[1]])
    scale = float(np.ptp(q[:, :2], axis=0).max())
    if abs(kappa) * scale < 1e-9:
        raise InputError(
            "the region shows no curvature across any direction, so a cylinder radius is not "
            "determined; fit a plane instead."
        )
    direction = evecs[:, order[0]]
    theta0 = math.atan2(direction[1], direction[0])
    v = np.array([-math.sin(theta0), math.cos(theta0)])
    g_v = gx * v[0] + gy * v[1]
    s_star = -g_v / kappa
    apex = c0 - g_v**2 / (2 * kappa)
    start = [theta0, s_star, apex + 1.0 / kappa, 1.0 / abs(kappa)]

    def residual(params: np.ndarray) -> np.ndarray:
        theta, d, e, radius = params[:4]
        phi = params[4] if free else 0.0
        return _cylinder_distance(q, theta, phi, d, e) - radius

    x0 = np.array([*start, 0.0] if free else start)
    sol = optimize.least_squares(residual, x0, method="trf", x_scale="jac")
    theta, d, e, radius = (float(p) for p in sol.x[:4])
    phi = float(sol.x[4]) if free else 0.0
    u, v3, w = _cylinder_frame(theta, phi)
    point = d * v3 + e * w + mean
    point = point - (point @ u) * u
    if u[0] < 0 or (u[0] == 0 and u[1] < 0):
        u = -u
    res = _cylinder_distance(pts - point, theta, phi, 0.0, 0.0) - abs(radius)
    return CylinderFit(
        radius_mm=abs(radius),
        axis_point_mm=(float(point[0]), float(point[1]), float(point[2])),
        axis_direction=(float(u[0]), float(u[1]), float(u[2])),
        axis_angle_deg=float(np.degrees(math.atan2(u[1], u[0])) % 180.0),
        axis_elevation_deg=float(np.degrees(math.asin(max(-1.0, min(1.0, u[2]))))),
        rms_mm=float(np.sqrt(np.mean(res**2))),
        max_abs_mm=float(np.max(np.abs(res))),
        n_pixels=int(use.sum()),
        residual_mm=_residual_map(hm.shape, use, res),
    )


@dataclass(frozen=True)
class Flatness:
    """Flatness of a region.

    Attributes
    ----------
    flatness_mm : float
        Peak-to-valley of the residuals to the reference plane of `method`.
    method : str
        ``"least-squares"`` (LSPL) or ``"minimum-zone"`` (MZPL).
    plane : Plane
        The reference plane: the least-squares plane, or the lower plane of the
        minimum zone (``rms_mm`` is then the RMS distance to it).
    rms_mm : float
        RMS residual to the least-squares plane.
    n_pixels : int
        Points used.
    """

    flatness_mm: float
    method: str
    plane: Plane
    rms_mm: float
    n_pixels: int


def _minimum_zone(x: np.ndarray, y: np.ndarray, r: np.ndarray) -> tuple[float, ...] | None:
    """``(a, b, c, t)`` minimising t subject to 0 <= r_i − (a x_i + b y_i + c) <= t.

    Solved on a working set of points (cutting planes): the most extreme points
    first, then those the last solution violates, until it violates none, so the
    optimum is that of the programme over every point without its 2n
    constraints in the solver at once (1.3 MP took 3.8 GB). None if a programme
    does not solve.
    """
    n = r.size
    tol = 1e-12 + 1e-10 * float(np.ptp(r))
    batch = 2000
    order = np.argsort(r)
    work = np.unique(np.concatenate([order[:batch], order[-batch:]]))
    bounds = [(None, None), (None, None), (None, None), (0, None)]
    for _ in range(100):
        wx, wy, wr = x[work], y[work], r[work]
        m = work.size
        ones = np.ones(m)
        A_ub = np.block(
            [
                [-wx[:, None], -wy[:, None], -ones[:, None], -ones[:, None]],
                [wx[:, None], wy[:, None], ones[:, None], np.zeros((m, 1))],
            ]
        )
        b_ub = np.concatenate([-wr, wr])
        sol = optimize.linprog([0, 0, 0, 1], A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if sol.status != 0:
            return None
        a, b, c, t = (float(v) for v in sol.x)
        d = r - (a * x + b * y + c)
        excess = np.maximum(-d, d - t)
        bad = np.flatnonzero(excess > tol)
        if bad.size == 0 or work.size >= n:
            return a, b, c, t
        worst = bad[np.argsort(excess[bad])[-batch:]]
        work = np.union1d(work, worst)
    return a, b, c, t


def flatness(
    heightmap: HeightMap, /, *, region: Any = None, method: str = "least-squares"
) -> Flatness:
    """Flatness (peak-to-valley about a reference plane) of the valid pixels of `region`.

    Parameters
    ----------
    heightmap : HeightMap
        The map.
    region : array_like of bool, shape (H, W), optional
        Pixels of the surface; all valid pixels when omitted.
    method : {"least-squares", "minimum-zone"}
        Reference plane: least squares (LSPL) or the minimum zone (MZPL, the
        ISO 12781 default; never larger).

    Returns
    -------
    Flatness

    Raises
    ------
    InputError
        Fewer than 3 valid pixels, pixels on one line, an unknown method, or a
        minimum-zone programme that does not solve.

    References
    ----------
    ISO 12781-1:2011 and ISO 12781-2:2011, Geometrical product specifications —
    Flatness.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.zeros((20, 20)); z[8:12, 8:12] = 0.005  # a 5 µm boss, centred
    >>> round(flatness(HeightMap(z, (0.1, 0.1))).flatness_mm, 9)
    0.005
    >>> round(flatness(HeightMap(z, (0.1, 0.1)), method="minimum-zone").flatness_mm, 9)
    0.005
    """
    hm = _check_heightmap(heightmap)
    check_choice(method, ("least-squares", "minimum-zone"), "method")
    ls = fit_plane(hm, region=region, iterations=0)
    use = check_mask(region, hm.shape, "region") & hm.mask
    x, y = hm.coordinates_mm()
    z = hm.z_mm[use].astype(np.float64)
    xs, ys = x[use], y[use]
    residual = z - ls.evaluate(xs, ys)
    if method == "least-squares":
        return Flatness(float(np.ptp(residual)), method, ls, ls.rms_mm, int(use.sum()))
    # minimise t subject to 0 <= z_i − (a x_i + b y_i + c) <= t, in the LS plane's frame
    n = z.size
    found = _minimum_zone(xs, ys, residual)
    if found is None:
        raise InputError("the minimum-zone flatness programme did not solve.")
    a, b, c, t = found
    lower = Plane(ls.slope_x + a, ls.slope_y + b, ls.offset_mm + c, 0.0, int(use.sum()))
    dist = z - lower.evaluate(xs, ys)
    rms = float(np.sqrt(np.mean(dist**2)))
    lower = Plane(lower.slope_x, lower.slope_y, lower.offset_mm, rms, n)
    return Flatness(min(t, float(np.ptp(residual))), method, lower, ls.rms_mm, n)
