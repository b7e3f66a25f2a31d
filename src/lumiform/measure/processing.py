"""Height-map processing: leveling, outlier removal, hole filling, resampling, crop, rotate.

Pure functions: each takes a :class:`lumiform.types.HeightMap` (z in mm, NaN for
invalid pixels, ``pixel_size_mm = (dx, dy)``, coordinates x right, y up, 0 at the
image centre) and returns a new one; the input is never modified. Invalid pixels
never enter a fit or an interpolated value: an interpolated sample is NaN as soon
as one of the pixels it draws weight from is invalid. A map with no valid pixel
raises :class:`lumiform.errors.InputError`.

Methods as implemented
----------------------
* **Three-point leveling**: the plane through three points ``(x, y, z)`` in mm
  (z read from the map by bilinear interpolation when only ``(x, y)`` is given) is
  subtracted.
* **Polynomial leveling**: the least-squares polynomial ``Σ c_ij ξ^i η^j``,
  ``i + j <= degree``, in the scaled coordinates ``ξ = x / s``, ``η = y / s``
  (``s`` = half the larger field size, for conditioning), fitted to the valid
  pixels of a reference region and subtracted.
* **Outlier removal**: the residual to a NaN-aware running median (square
  window, NaN outside the map) is compared with ``k · σ``, σ = 1.4826 · MAD of the
  residuals (the median absolute deviation scaled to a normal standard deviation);
  pixels beyond become NaN. The median is a local constant, so on a steep slope
  the window at the map border (truncated, hence asymmetric) is biased by about
  one pixel's rise: level first.
* **Filling**: :func:`scipy.interpolate.griddata` (``"linear"``: barycentric on
  the Delaunay triangulation, ``"cubic"``: Clough–Tocher, ``"nearest"``) from the
  valid pixels bordering the holes; hole pixels outside their convex hull (holes
  open to the map edge) take the nearest valid value. ``"harmonic"`` solves the
  discrete Laplace equation ``∂²z/∂x² + ∂²z/∂y² = 0`` on the holes with the valid
  pixels as Dirichlet values (:func:`scipy.sparse.linalg.spsolve`; zero normal
  derivative at the map edge). Linear and harmonic filling reproduce a plane
  exactly in holes enclosed by valid pixels.
* **Resampling, rotation**: NaN-aware linear (``order=1``) or nearest
  (``order=0``) interpolation: :func:`scipy.ndimage.map_coordinates` /
  :func:`scipy.ndimage.rotate` applied to ``w·z`` and to the validity ``w`` (0/1),
  divided; a sample whose valid weight is below 1 (it touches an invalid pixel or
  lies outside the map) is NaN. Higher spline orders would spread a hole's
  influence over the whole spline support and are not offered.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import interpolate, ndimage, sparse, spatial
from scipy.sparse import linalg as sparse_linalg

from lumiform._checks import as_float, check_any_valid, check_choice, check_mask, check_positive
from lumiform.errors import InputError
from lumiform.measure.leveling import Plane
from lumiform.types import HeightMap

__all__ = [
    "OutlierRemoval",
    "PolynomialSurface",
    "crop",
    "fill_invalid",
    "level_polynomial",
    "level_three_point",
    "remove_outliers",
    "resample",
    "rotate",
]

# A sample whose valid interpolation weight is below this is NaN (round-off margin).
_FULL_WEIGHT = 1.0 - 1e-9

_FILL_METHODS = ("cubic", "harmonic", "linear", "nearest")


# --------------------------------------------------------------------------- helpers


def _check_heightmap(heightmap: Any, name: str = "heightmap") -> HeightMap:
    """Validate a HeightMap with at least one valid pixel."""
    if not isinstance(heightmap, HeightMap):
        raise InputError(
            f"`{name}` must be a lumiform.types.HeightMap; got {type(heightmap).__name__}."
        )
    check_any_valid(heightmap.mask, f"`{name}`", "nothing to process")
    return heightmap


def _check_order(order: Any) -> int:
    if isinstance(order, bool) or order not in (0, 1):
        raise InputError(
            f"`order` must be 0 (nearest) or 1 (linear); got {order!r}. Higher spline orders "
            "would spread invalid pixels over the spline support."
        )
    return int(order)


def _pixel_index(
    heightmap: HeightMap, x_mm: np.ndarray, y_mm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Fractional ``(row, col)`` of points in mm (x right, y up, 0 at the centre)."""
    H, W = heightmap.shape
    dx, dy = heightmap.pixel_size_mm
    return (H - 1) / 2.0 - y_mm / dy, x_mm / dx + (W - 1) / 2.0


def _interpolate(z: np.ndarray, rows: np.ndarray, cols: np.ndarray, order: int = 1) -> np.ndarray:
    """NaN-aware interpolation of `z` at fractional ``(rows, cols)``; float64 out.

    NaN where a contributing pixel is invalid or the point is outside the pixel
    centres' span.
    """
    valid = np.isfinite(z)
    filled = np.where(valid, z, 0.0).astype(np.float64)
    coords = np.stack([np.asarray(rows, np.float64).ravel(), np.asarray(cols, np.float64).ravel()])
    opts: dict[str, Any] = {"order": order, "mode": "constant", "cval": 0.0, "prefilter": False}
    num = ndimage.map_coordinates(filled, coords, **opts)
    den = ndimage.map_coordinates(valid.astype(np.float64), coords, **opts)
    out = np.full(num.shape, np.nan)
    np.divide(num, den, out=out, where=den >= _FULL_WEIGHT)
    return out.reshape(np.shape(rows))


def _least_squares(A: np.ndarray, b: np.ndarray, *, normal: bool) -> tuple[np.ndarray, int]:
    """Least-squares solution and its rank.

    By normal equations when `normal` (fast; for the few columns of a low-degree
    polynomial in scaled coordinates, whose Gram matrix is well conditioned), else
    by SVD.
    """
    if normal:
        gram = A.T @ A
        rank = int(np.linalg.matrix_rank(gram, tol=1e-10 * float(np.abs(gram).max())))
        if rank == A.shape[1]:
            return np.linalg.solve(gram, A.T @ b), rank
    coeffs, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
    return coeffs, int(rank)


def _powers(v: np.ndarray, degree: int) -> list[np.ndarray]:
    """``[v⁰, v¹, …, v^degree]`` by repeated multiplication."""
    out = [np.ones_like(v)]
    for _ in range(degree):
        out.append(out[-1] * v)
    return out


def _poly_exponents(degree: int) -> tuple[tuple[int, int], ...]:
    return tuple((i, total - i) for total in range(degree + 1) for i in range(total, -1, -1))


# --------------------------------------------------------------------------- leveling


def level_three_point(heightmap: HeightMap, /, points_mm: Any) -> tuple[HeightMap, Plane]:
    """Subtract the plane through three points, so they lie at ``z = 0``.

    Parameters
    ----------
    heightmap : HeightMap
        The map to level.
    points_mm : array_like, shape (3, 2) or (3, 3)
        ``(x, y)`` in mm (heights read from the map by bilinear interpolation) or
        ``(x, y, z)`` in mm.

    Returns
    -------
    leveled : HeightMap
        Heights relative to the plane; ``meta["leveling"]`` records it.
    plane : Plane
        The plane (``rms_mm = 0``, ``n_pixels = 3``: it passes through the points).

    Raises
    ------
    InputError
        Wrong shape, a point outside the map or on an invalid pixel, or the three
        points on one line.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((5, 5), (1.0, 1.0))
    >>> hm = HeightMap(0.1 * x + 0.2 * y + 3.0, (1.0, 1.0))
    >>> leveled, plane = level_three_point(hm, [(-2, -2), (2, -2), (0, 2)])
    >>> round(plane.slope_x, 9), round(plane.slope_y, 9), float(np.abs(leveled.z_mm).max()) < 1e-12
    (0.1, 0.2, True)
    """
    hm = _check_heightmap(heightmap)
    pts = as_float(points_mm, "points_mm").astype(np.float64)
    if pts.ndim != 2 or pts.shape[0] != 3 or pts.shape[1] not in (2, 3):
        raise InputError(
            f"`points_mm` must have shape (3, 2) for (x, y) or (3, 3) for (x, y, z); "
            f"got {tuple(pts.shape)}."
        )
    if not np.all(np.isfinite(pts)):
        raise InputError(f"`points_mm` must be finite; got {pts.tolist()}.")
    if pts.shape[1] == 2:
        half_w, half_h = hm.extent_mm[0] / 2, hm.extent_mm[1] / 2
        outside = (np.abs(pts[:, 0]) > half_w) | (np.abs(pts[:, 1]) > half_h)
        if outside.any():
            k = int(np.argmax(outside))
            raise InputError(
                f"`points_mm[{k}]` = {pts[k].tolist()} lies outside the map "
                f"(x in ±{half_w:g} mm, y in ±{half_h:g} mm)."
            )
        rows, cols = _pixel_index(hm, pts[:, 0], pts[:, 1])
        H, W = hm.shape
        z = _interpolate(hm.z_mm, np.clip(rows, 0, H - 1), np.clip(cols, 0, W - 1))
        if not np.all(np.isfinite(z)):
            k = int(np.argmax(~np.isfinite(z)))
            raise InputError(
                f"`points_mm[{k}]` = {pts[k].tolist()} lies on an invalid (NaN) pixel; "
                "choose points on valid base pixels or pass (x, y, z)."
            )
        pts = np.column_stack([pts, z])
    A = np.column_stack([pts[:, 0], pts[:, 1], np.ones(3)])
    scale = max(1.0, float(np.abs(pts[:, :2]).max()))
    if abs(np.linalg.det(A / np.array([scale, scale, 1.0]))) < 1e-12:
        raise InputError(
            f"the three points {pts[:, :2].tolist()} lie on one line, so they do not "
            "determine a plane; choose points that span a triangle."
        )
    a, b, c = np.linalg.solve(A, pts[:, 2])
    plane = Plane(float(a), float(b), float(c), 0.0, 3)
    x, y = hm.coordinates_mm()
    record = {
        "method": "three-point plane",
        "points_mm": pts.tolist(),
        "slope_x": plane.slope_x,
        "slope_y": plane.slope_y,
        "offset_mm": plane.offset_mm,
    }
    leveled = (hm.z_mm - plane.evaluate(x, y)).astype(hm.z_mm.dtype, copy=False)
    return hm.with_z(leveled, leveling=record), plane


@dataclass(frozen=True)
class PolynomialSurface:
    """Polynomial ``z = Σ c_ij (x/s)^i (y/s)^j`` over ``i + j <= degree`` (x right, y up, mm).

    Attributes
    ----------
    degree : int
        Total degree.
    exponents : tuple of (int, int)
        ``(i, j)`` of each term, in the order of `coefficients_mm`.
    coefficients_mm : tuple of float
        ``c_ij`` in mm (the coordinates are scaled, so every coefficient is a height).
    scale_mm : float
        ``s``: half the larger field size.
    rms_mm : float
        RMS residual of the fitted pixels.
    n_pixels : int
        Number of pixels fitted.
    """

    degree: int
    exponents: tuple[tuple[int, int], ...]
    coefficients_mm: tuple[float, ...]
    scale_mm: float
    rms_mm: float
    n_pixels: int

    def coefficient(self, i: int, j: int) -> float:
        """``c_ij`` of the term ``(x/s)^i (y/s)^j`` in mm (0 if ``i + j > degree``)."""
        terms = dict(zip(self.exponents, self.coefficients_mm, strict=True))
        return float(terms.get((int(i), int(j)), 0.0))

    def evaluate(self, x_mm: np.ndarray, y_mm: np.ndarray) -> np.ndarray:
        """Surface height at the given coordinates, in mm."""
        xi = np.asarray(x_mm, dtype=np.float64) / self.scale_mm
        eta = np.asarray(y_mm, dtype=np.float64) / self.scale_mm
        xp, ep = _powers(xi, self.degree), _powers(eta, self.degree)
        out = np.zeros(np.broadcast(xi, eta).shape)
        for (i, j), c in zip(self.exponents, self.coefficients_mm, strict=True):
            out += c * (xp[i] * ep[j])
        return out


def level_polynomial(
    heightmap: HeightMap, /, *, degree: int = 2, region: Any = None
) -> tuple[HeightMap, PolynomialSurface]:
    """Subtract the least-squares polynomial of total `degree` fitted to a reference region.

    Parameters
    ----------
    heightmap : HeightMap
        The map to level.
    degree : int
        Total degree, 0 (offset) to 10; 1 is a plane, 2 removes a bowl or a saddle.
    region : array_like of bool, shape (H, W), optional
        Reference pixels (the form to remove); all valid pixels when omitted.

    Returns
    -------
    leveled : HeightMap
        Heights minus the polynomial, everywhere; ``meta["leveling"]`` records it.
    surface : PolynomialSurface
        The fitted polynomial.

    Raises
    ------
    InputError
        Bad degree, a region with fewer valid pixels than terms, or a region whose
        pixels do not determine the polynomial (all on one line, say).

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((40, 50), (0.1, 0.1))
    >>> leveled, surf = level_polynomial(HeightMap(0.3 * x**2 + 0.1 * y, (0.1, 0.1)))
    >>> float(np.abs(leveled.z_mm).max()) < 1e-12, surf.degree
    (True, 2)
    """
    hm = _check_heightmap(heightmap)
    if isinstance(degree, bool) or not isinstance(degree, int) or not 0 <= degree <= 10:
        raise InputError(f"`degree` must be an integer from 0 to 10; got {degree!r}.")
    use = check_mask(region, hm.shape, "region") & hm.mask
    exponents = _poly_exponents(degree)
    n_terms = len(exponents)
    if use.sum() < n_terms:
        raise InputError(
            f"the reference region has {int(use.sum())} valid pixels; a degree-{degree} "
            f"polynomial has {n_terms} terms and needs at least that many."
        )
    x, y = hm.coordinates_mm()
    scale = max(hm.extent_mm) / 2.0
    xi, eta = x[use] / scale, y[use] / scale
    xp, ep = _powers(xi, degree), _powers(eta, degree)
    A = np.empty((xi.size, n_terms))
    for k, (i, j) in enumerate(exponents):
        np.multiply(xp[i], ep[j], out=A[:, k])
    z_use = hm.z_mm[use].astype(np.float64)
    coeffs, rank = _least_squares(A, z_use, normal=degree <= 3)
    if rank < n_terms:
        raise InputError(
            f"the reference region's pixels do not determine a degree-{degree} polynomial "
            f"(rank {rank} < {n_terms} terms); use a region that spans both directions, "
            "or a lower degree."
        )
    residual = z_use - A @ coeffs
    surface = PolynomialSurface(
        degree=degree,
        exponents=exponents,
        coefficients_mm=tuple(float(c) for c in coeffs),
        scale_mm=float(scale),
        rms_mm=float(np.sqrt(np.mean(residual**2))),
        n_pixels=int(use.sum()),
    )
    record = {
        "method": f"least-squares polynomial, degree {degree}",
        "scale_mm": surface.scale_mm,
        "rms_mm": surface.rms_mm,
    }
    leveled = (hm.z_mm - surface.evaluate(x, y)).astype(hm.z_mm.dtype, copy=False)
    return hm.with_z(leveled, leveling=record), surface


# --------------------------------------------------------------------------- outliers


@dataclass(frozen=True)
class OutlierRemoval:
    """Result of :func:`remove_outliers`.

    Attributes
    ----------
    heightmap : HeightMap
        The map with the outliers set to NaN.
    n_removed : int
        Number of pixels set to NaN.
    removed : numpy.ndarray of bool, shape (H, W)
        Those pixels.
    threshold_mm : float
        The residual threshold ``k · σ`` used.
    sigma_mm : float
        Robust standard deviation of the residuals, 1.4826 · MAD.
    """

    heightmap: HeightMap
    n_removed: int
    removed: np.ndarray
    threshold_mm: float
    sigma_mm: float


def _nan_median_filter(z: np.ndarray, size: int) -> np.ndarray:
    """Running median over a ``size × size`` window of the finite values (NaN outside)."""
    half = size // 2
    padded = np.pad(z.astype(np.float64), half, constant_values=np.nan)
    out = np.empty(z.shape)
    rows_per_chunk = max(1, 2_000_000 // (size * size * max(1, z.shape[1])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows give NaN
        for r0 in range(0, z.shape[0], rows_per_chunk):
            r1 = min(z.shape[0], r0 + rows_per_chunk)
            windows = sliding_window_view(padded[r0 : r1 + 2 * half], (size, size))
            out[r0:r1] = np.nanmedian(windows.reshape(r1 - r0, z.shape[1], -1), axis=-1)
    return out


def remove_outliers(
    heightmap: HeightMap, /, *, k: float = 5.0, size_px: int = 5
) -> OutlierRemoval:
    """Set pixels that stand out from their neighbourhood's median to NaN.

    Parameters
    ----------
    heightmap : HeightMap
        The map (leveled, ideally: see the module notes on slopes).
    k : float
        Threshold in robust standard deviations: a pixel is an outlier when
        ``|z − median_window(z)| > k · σ``, σ = 1.4826 · MAD of those residuals.
    size_px : int
        Odd window width in pixels, at least 3.

    Returns
    -------
    OutlierRemoval
        The cleaned map, the count and mask of removed pixels, threshold and σ.

    Raises
    ------
    InputError
        No valid pixel, `k` not positive, `size_px` not an odd integer >= 3.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.random.default_rng(0).normal(0.0, 0.001, (40, 40))
    >>> z[10, 10] = 0.1
    >>> res = remove_outliers(HeightMap(z, (0.1, 0.1)))
    >>> res.n_removed, bool(np.isnan(res.heightmap.z_mm[10, 10]))
    (1, True)
    """
    hm = _check_heightmap(heightmap)
    k_val = check_positive(k, "k")
    if isinstance(size_px, bool) or not isinstance(size_px, int) or size_px < 3 or not size_px % 2:
        raise InputError(f"`size_px` must be an odd integer >= 3; got {size_px!r}.")
    z = hm.z_mm
    residual = z - _nan_median_filter(z, size_px)
    finite = np.isfinite(residual)
    r = residual[finite]
    sigma = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    floor = 1e-9 * (1.0 + float(np.nanmax(np.abs(z))))  # round-off is never an outlier
    threshold = max(k_val * sigma, floor)
    removed = np.zeros(z.shape, dtype=bool)
    removed[finite] = np.abs(r) > threshold
    cleaned = np.where(removed, np.nan, z).astype(z.dtype, copy=False)
    record = {"k": k_val, "size_px": size_px, "n_removed": int(removed.sum())}
    return OutlierRemoval(
        heightmap=hm.with_z(cleaned, outliers=record),
        n_removed=int(removed.sum()),
        removed=removed,
        threshold_mm=float(threshold),
        sigma_mm=sigma,
    )


# --------------------------------------------------------------------------- filling


def _fill_harmonic(z: np.ndarray, pixel_size_mm: tuple[float, float]) -> np.ndarray:
    """Solve the 5-point Laplace equation on the invalid pixels (valid ones fixed)."""
    H, W = z.shape
    dx, dy = pixel_size_mm
    holes = ~np.isfinite(z)
    index = np.full(z.shape, -1, dtype=np.int64)
    index[holes] = np.arange(int(holes.sum()))
    rows, cols = np.nonzero(holes)
    n = rows.size
    diag = np.zeros(n)
    rhs = np.zeros(n)
    a_rows: list[np.ndarray] = []
    a_cols: list[np.ndarray] = []
    a_vals: list[np.ndarray] = []
    for dr, dc, weight in ((0, 1, dx**-2), (0, -1, dx**-2), (1, 0, dy**-2), (-1, 0, dy**-2)):
        nr, nc = rows + dr, cols + dc
        inside = (nr >= 0) & (nr < H) & (nc >= 0) & (nc < W)
        diag[inside] += weight  # missing neighbours outside the map: zero normal derivative
        rr, cc = nr[inside], nc[inside]
        me = np.flatnonzero(inside)
        other = index[rr, cc]
        unknown = other >= 0
        a_rows.append(me[unknown])
        a_cols.append(other[unknown])
        a_vals.append(np.full(int(unknown.sum()), -weight))
        np.add.at(rhs, me[~unknown], weight * z[rr[~unknown], cc[~unknown]])
    matrix = sparse.csr_matrix(
        (
            np.concatenate([diag, *a_vals]),
            (np.concatenate([np.arange(n), *a_rows]), np.concatenate([np.arange(n), *a_cols])),
        ),
        shape=(n, n),
    )
    out = z.astype(np.float64)
    out[holes] = sparse_linalg.spsolve(matrix.tocsc(), rhs)
    return out


def fill_invalid(heightmap: HeightMap, /, *, method: str = "linear") -> HeightMap:
    """Fill the invalid (NaN) pixels from the valid ones around them.

    Parameters
    ----------
    heightmap : HeightMap
        The map with holes.
    method : {"linear", "cubic", "nearest", "harmonic"}
        ``"linear"`` / ``"cubic"`` / ``"nearest"``: :func:`scipy.interpolate.griddata`
        from the valid pixels bordering the holes (two pixels deep for ``"cubic"``);
        holes open to the map edge fall back to the nearest valid value outside the
        hull. ``"harmonic"``: the discrete Laplace equation (smooth membrane).

    Returns
    -------
    HeightMap
        Every pixel valid; ``meta["fill"]`` records the method and the number filled.

    Raises
    ------
    InputError
        No valid pixel, or an unknown method.

    Notes
    -----
    Linear (barycentric) and harmonic filling reproduce a plane exactly inside
    holes enclosed by valid pixels. See the module docstring.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.add.outer(np.arange(6.0), np.arange(6.0))
    >>> z[2:4, 2:4] = np.nan
    >>> filled = fill_invalid(HeightMap(z, (1.0, 1.0)))
    >>> filled.z_mm[2:4, 2:4].round(9).tolist(), filled.meta["fill"]["n_filled"]
    ([[4.0, 5.0], [5.0, 6.0]], 4)
    """
    hm = _check_heightmap(heightmap)
    check_choice(method, _FILL_METHODS, "method")
    z = hm.z_mm
    holes = ~hm.mask
    n_filled = int(holes.sum())
    record = {"method": method, "n_filled": n_filled}
    if n_filled == 0:
        return hm.with_z(z.copy(), fill=record)
    if method == "harmonic":
        out = _fill_harmonic(z, hm.pixel_size_mm)
    else:
        depth = 2 if method == "cubic" else 1
        ring = hm.mask & ndimage.binary_dilation(
            holes, structure=np.ones((3, 3), dtype=bool), iterations=depth
        )
        src = np.argwhere(ring).astype(np.float64)
        dst = np.argwhere(holes).astype(np.float64)
        values = z[ring].astype(np.float64)
        try:
            filled = interpolate.griddata(src, values, dst, method=method)
        except (spatial.QhullError, ValueError):  # too few or collinear border pixels
            filled = np.full(dst.shape[0], np.nan)
        outside = ~np.isfinite(filled)
        if outside.any():
            all_src = np.argwhere(hm.mask).astype(np.float64)
            filled[outside] = interpolate.griddata(
                all_src, z[hm.mask].astype(np.float64), dst[outside], method="nearest"
            )
        out = z.astype(np.float64)
        out[holes] = filled
    return hm.with_z(out.astype(z.dtype, copy=False), fill=record)


# --------------------------------------------------------------------------- resampling


def resample(heightmap: HeightMap, /, pixel_size_mm: Any, *, order: int = 1) -> HeightMap:
    """Resample a map onto a grid of pixel size `pixel_size_mm`, keeping its centre.

    Parameters
    ----------
    heightmap : HeightMap
        The map.
    pixel_size_mm : float or (float, float)
        New ``(dx, dy)`` in mm (one number for square pixels).
    order : {1, 0}
        Linear (1) or nearest-neighbour (0) interpolation, NaN-aware.

    Returns
    -------
    HeightMap
        The new grid spans the old pixel centres: ``W' = floor((W − 1)·dx/dx') + 1``
        columns (rows likewise), centred on the same point, so every new pixel
        centre lies inside the old grid. ``meta["resample"]`` records the change.

    Raises
    ------
    InputError
        No valid pixel, a non-positive size, or an unsupported order.

    Notes
    -----
    Downsampling by interpolation does not low-pass the heights: wavelengths
    shorter than two new pixels alias. Apply :func:`lumiform.measure.s_filter`
    with a cut-off of at least two new pixels first where that matters.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, _ = grid_mm((11, 11), (0.1, 0.1))
    >>> out = resample(HeightMap(x, (0.1, 0.1)), 0.25)
    >>> out.shape, out.pixel_size_mm, out.z_mm[0].round(6).tolist()
    ((5, 5), (0.25, 0.25), [-0.5, -0.25, 0.0, 0.25, 0.5])
    """
    hm = _check_heightmap(heightmap)
    order = _check_order(order)
    if np.ndim(pixel_size_mm) == 0:
        new = (check_positive(pixel_size_mm, "pixel_size_mm"),) * 2
    else:
        size = tuple(pixel_size_mm)
        if len(size) != 2:
            raise InputError(f"`pixel_size_mm` must be a number or (dx, dy); got {size!r}.")
        new = (
            check_positive(size[0], "pixel_size_mm[0]"),
            check_positive(size[1], "pixel_size_mm[1]"),
        )
    H, W = hm.shape
    dx, dy = hm.pixel_size_mm
    W2 = math.floor((W - 1) * dx / new[0] + 1e-9) + 1
    H2 = math.floor((H - 1) * dy / new[1] + 1e-9) + 1
    target = HeightMap(np.zeros((H2, W2)), new)
    x, y = target.coordinates_mm()
    rows, cols = _pixel_index(hm, x, y)
    z = _interpolate(hm.z_mm, rows, cols, order)
    record = {"from_pixel_size_mm": [dx, dy], "order": order}
    return HeightMap(z.astype(hm.z_mm.dtype, copy=False), new, {**hm.meta, "resample": record})


def crop(
    heightmap: HeightMap, /, *, x_mm: tuple[float, float], y_mm: tuple[float, float]
) -> HeightMap:
    """Keep the pixels whose centres lie in the rectangle ``x_mm × y_mm``.

    Parameters
    ----------
    heightmap : HeightMap
        The map.
    x_mm, y_mm : (float, float)
        Bounds along x (right) and y (up) in the map's coordinates (0 at the centre),
        inclusive, in either order.

    Returns
    -------
    HeightMap
        The sub-map. Its own coordinates are again centred on it; ``meta["crop"]``
        holds ``centre_mm``, the position of its centre in the input's coordinates
        (add it to map the cropped coordinates back).

    Raises
    ------
    InputError
        Bounds not finite, or a rectangle that holds no pixel centre.

    Examples
    --------
    >>> import numpy as np
    >>> hm = HeightMap(np.arange(20.0).reshape(4, 5), (1.0, 1.0))
    >>> out = crop(hm, x_mm=(0, 2), y_mm=(-1.5, 0))
    >>> out.z_mm.tolist(), out.meta["crop"]["centre_mm"]
    ([[12.0, 13.0, 14.0], [17.0, 18.0, 19.0]], [1.0, -1.0])
    """
    hm = heightmap
    if not isinstance(hm, HeightMap):
        kind = type(hm).__name__
        raise InputError(f"`heightmap` must be a lumiform.types.HeightMap; got {kind}.")
    bounds = {}
    for name, pair in (("x_mm", x_mm), ("y_mm", y_mm)):
        try:
            lo, hi = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise InputError(f"`{name}` must be a pair (min, max) in mm; got {pair!r}.") from None
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise InputError(f"`{name}` must be finite; got {pair!r}.")
        bounds[name] = (min(lo, hi), max(lo, hi))
    x, y = hm.coordinates_mm()
    tol = 1e-9 * max(hm.extent_mm)
    cols = np.flatnonzero((x[0] >= bounds["x_mm"][0] - tol) & (x[0] <= bounds["x_mm"][1] + tol))
    rows = np.flatnonzero(
        (y[:, 0] >= bounds["y_mm"][0] - tol) & (y[:, 0] <= bounds["y_mm"][1] + tol)
    )
    if cols.size == 0 or rows.size == 0:
        half_w, half_h = hm.extent_mm[0] / 2, hm.extent_mm[1] / 2
        raise InputError(
            f"the crop rectangle x {bounds['x_mm']} mm, y {bounds['y_mm']} mm holds no pixel "
            f"centre of the map (x in ±{half_w:g} mm, y in ±{half_h:g} mm)."
        )
    sub = hm.z_mm[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1].copy()
    centre = [
        float((x[0, cols[0]] + x[0, cols[-1]]) / 2),
        float((y[rows[0], 0] + y[rows[-1], 0]) / 2),
    ]
    record = {"centre_mm": centre, "x_mm": list(bounds["x_mm"]), "y_mm": list(bounds["y_mm"])}
    return HeightMap(sub, hm.pixel_size_mm, {**hm.meta, "crop": record})


def rotate(
    heightmap: HeightMap, /, angle_deg: float, *, reshape: bool = False, order: int = 1
) -> HeightMap:
    """Rotate a map by `angle_deg` counter-clockwise (x right, y up) about its centre.

    Parameters
    ----------
    heightmap : HeightMap
        The map; its pixels must be square (resample first otherwise).
    angle_deg : float
        Angle in degrees, positive counter-clockwise seen from the camera (from +x
        toward +y). +90° equals ``np.rot90(z)`` (rows are y down, so a displayed
        counter-clockwise turn is a positive turn about +z).
    reshape : bool
        Enlarge the grid to hold the whole rotated map (False: keep the shape).
    order : {1, 0}
        Linear (1) or nearest (0) interpolation, NaN-aware.

    Returns
    -------
    HeightMap
        NaN where the rotated map does not cover the grid; ``meta["rotate"]`` records
        the angle.

    Raises
    ------
    InputError
        No valid pixel, non-square pixels, a non-finite angle, an unsupported order.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.arange(6.0).reshape(2, 3)
    >>> out = rotate(HeightMap(z, (1.0, 1.0)), 90, reshape=True)
    >>> np.allclose(out.z_mm, np.rot90(z))
    True
    """
    hm = _check_heightmap(heightmap)
    order = _check_order(order)
    angle = float(angle_deg)
    if not np.isfinite(angle):
        raise InputError(f"`angle_deg` must be finite; got {angle_deg!r}.")
    dx, dy = hm.pixel_size_mm
    if abs(dx - dy) > 1e-9 * max(dx, dy):
        raise InputError(
            f"rotation needs square pixels; got pixel_size_mm = ({dx:g}, {dy:g}). Resample "
            f"first, for example `resample(hm, {min(dx, dy):g})`."
        )
    z = hm.z_mm
    valid = hm.mask
    opts: dict[str, Any] = {
        "reshape": bool(reshape),
        "order": order,
        "mode": "constant",
        "cval": 0.0,
        "prefilter": False,
    }
    num = ndimage.rotate(np.where(valid, z, 0.0).astype(np.float64), angle, **opts)
    den = ndimage.rotate(valid.astype(np.float64), angle, **opts)
    out = np.full(num.shape, np.nan)
    np.divide(num, den, out=out, where=den >= _FULL_WEIGHT)
    record = {"angle_deg": angle, "reshape": bool(reshape), "order": order}
    meta = {**hm.meta, "rotate": record}
    return HeightMap(out.astype(z.dtype, copy=False), hm.pixel_size_mm, meta)
