"""Tilt and height of each pixel from one colour image (seed 000, Sec. 4).

:func:`solve_pixel` inverts the ring model of :mod:`lumiform.colorring.model`
per pixel by Levenberg–Marquardt (Eqs. 13–15) for ``(h, θ)``;
:func:`solve_fast` is the seed's region-segmented solver (Sec. 4.1): one full
solve per gray-level region (:func:`segment_regions`), then a first-order
update per pixel. A symmetric ring sees the size of the tilt, not its sign
near the axis; the sign is carried from neighbours.

References
----------
.. [1] Wu, F.; Li, S.; Zhang, X.; Zeng, W. A single image 3D reconstruction
   method based on a novel monocular vision system. Sensors 2020, 20, 7045.
   https://doi.org/10.3390/s20247045
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from lumiform._checks import check_choice, check_mask, check_positive
from lumiform._grid import grid_mm
from lumiform.colorring.model import (
    MODELS,
    ColorRingRig,
    _arrays,
    _check_image,
    _jacobian,
    _model,
    _radius_map,
    _ring_model,
    conditioning,
    forward_model,
)
from lumiform.errors import InputError, LumiformError

__all__ = ["ColorRingResult", "segment_regions", "solve_fast", "solve_pixel"]


@dataclass(frozen=True)
class ColorRingResult:
    """Output of :func:`solve_pixel` and :func:`solve_fast`.

    Attributes
    ----------
    height_mm : numpy.ndarray, shape (H, W)
        Per-pixel height from Eqs. 13–15 (poorly conditioned: a cue, see
        :func:`conditioning`); NaN where invalid.
    tilt : numpy.ndarray, shape (H, W)
        Signed radial tilt ``θ`` in radians (positive: the normal leans away
        from the axis); NaN where invalid.
    normals : numpy.ndarray, shape (H, W, 3)
        Unit normals assuming the tilt lies in the radial plane (the only
        azimuth a symmetric ring can see); NaN where invalid.
    residual : numpy.ndarray, shape (H, W)
        RMS of the three channels' misfit, in image units; NaN where invalid.
    condition_number : numpy.ndarray, shape (H, W)
        Condition number of the Jacobian at the solution (see :class:`Conditioning`).
    valid : numpy.ndarray of bool, shape (H, W)
        Inside the mask, not saturated or dark, converged and with a residual
        below the threshold.
    labels : numpy.ndarray of int, shape (H, W)
        Region labels of :func:`segment_regions` (0 outside; all 0 for
        :func:`solve_pixel`).
    method : str
        ``"pixel"`` or ``"fast"``.
    model : str
        Forward model inverted, ``"ring"`` or ``"seed"`` (:func:`forward_model`).
    sign_ambiguous : numpy.ndarray of bool or None
        ``model="ring"``: valid pixels whose image fits ``θ`` and ``−θ`` within
        3 σ (near the axis a full ring cannot tell the two); their tilt takes
        the sign of the nearest unambiguous pixel. None for ``model="seed"``.
    """

    height_mm: np.ndarray
    tilt: np.ndarray
    normals: np.ndarray
    residual: np.ndarray
    condition_number: np.ndarray
    valid: np.ndarray
    labels: np.ndarray
    method: str
    model: str = "ring"
    sign_ambiguous: np.ndarray | None = None


def _lm(
    obs: np.ndarray,
    rho: np.ndarray,
    h0: np.ndarray,
    t0: np.ndarray,
    rig: ColorRingRig,
    height_range_mm: tuple[float, float],
    iterations: int,
    model: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg–Marquardt on (h, θ) for N pixels; obs (N, 3) in gain units."""
    _, _, gains = _arrays(rig)
    h, t = h0.copy(), t0.copy()
    lam = np.full(h.shape, 1e-3)
    lo, hi = height_range_mm
    t_max = np.radians(89.0)

    def cost(hh: np.ndarray, tt: np.ndarray) -> np.ndarray:
        r = _model(hh, tt, rho, rig, model) / gains - obs
        return np.einsum("nc,nc->n", r, r)

    c = cost(h, t)
    for _ in range(iterations):
        J = _jacobian(h, t, rho, rig, model, with_rho=False) / gains[:, None]
        r = _model(h, t, rho, rig, model) / gains - obs
        A = np.swapaxes(J, 1, 2) @ J
        b = -np.einsum("nck,nc->nk", J, r)
        a00 = A[:, 0, 0] * (1 + lam) + 1e-12
        a11 = A[:, 1, 1] * (1 + lam) + 1e-12
        a01 = A[:, 0, 1]
        det = a00 * a11 - a01 * a01
        dh = (a11 * b[:, 0] - a01 * b[:, 1]) / det
        dt = (a00 * b[:, 1] - a01 * b[:, 0]) / det
        hn = np.clip(h + dh, lo, hi)
        tn = np.clip(t + dt, -t_max, t_max)
        cn = cost(hn, tn)
        better = cn < c
        h, t, c = np.where(better, hn, h), np.where(better, tn, t), np.where(better, cn, c)
        lam = np.where(better, lam * 0.3, lam * 10.0)
    return h, t


def _normals(tilt: np.ndarray, shape: tuple[int, int], pixel_size_mm: Any) -> np.ndarray:
    dx, dy = (float(v) for v in pixel_size_mm)
    x, y = grid_mm(shape, (dx, dy))
    omega = np.arctan2(y, x)
    s = np.sin(tilt)
    return np.stack([s * np.cos(omega), s * np.sin(omega), np.cos(tilt)], axis=-1)


def _prepare(
    image: Any,
    rig: Any,
    pixel_size_mm: Any,
    mask: Any,
    saturation: float,
    dark: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(rig, ColorRingRig):
        raise LumiformError(
            f"`rig` must be a calibrated ColorRingRig (ring geometry and gains); got {rig!r}. "
            "Calibrate the ring gains on a flat target first."
        )
    img = _check_image(image)
    shape = (img.shape[0], img.shape[1])
    m = check_mask(mask, shape)
    rho = _radius_map(shape, pixel_size_mm, rig)
    check_positive(saturation, "saturation")
    check_positive(dark, "dark", allow_zero=True)
    usable = m & np.all(img < saturation, axis=-1) & np.any(img > dark, axis=-1)
    return rig.unmix(img), m, rho, usable


def _result(
    shape: tuple[int, int],
    pixel_size_mm: Any,
    sel: np.ndarray,
    h: np.ndarray,
    t: np.ndarray,
    obs: np.ndarray,
    rho: np.ndarray,
    rig: ColorRingRig,
    max_residual: float,
    labels: np.ndarray,
    method: str,
    model: str,
) -> ColorRingResult:
    _, _, gains = _arrays(rig)
    pred = _model(h, t, rho, rig, model)
    res = np.sqrt(np.mean((pred - obs * gains) ** 2, axis=-1))
    cond = conditioning(h, t, rho, rig=rig, model=model).condition_number
    ok = np.isfinite(h) & np.isfinite(t) & (res <= max_residual * gains.mean())
    ok &= np.abs(t) < np.radians(88.0)
    full_valid = np.zeros(shape, dtype=bool)
    full_valid[sel] = ok

    def scatter(values: np.ndarray) -> np.ndarray:
        out = np.full(shape, np.nan)
        out[sel] = np.where(ok, values, np.nan)
        return out

    tilt = scatter(t)
    normals = _normals(tilt, shape, pixel_size_mm)
    return ColorRingResult(
        height_mm=scatter(h),
        tilt=tilt,
        normals=normals,
        residual=scatter(res),
        condition_number=scatter(cond),
        valid=full_valid,
        labels=labels,
        method=method,
        model=model,
    )


def _with_sign(res: ColorRingResult, ambiguous: np.ndarray, pixel_size_mm: Any) -> ColorRingResult:
    tilt = _propagate_sign(res.tilt, ambiguous, res.valid)
    shape = (tilt.shape[0], tilt.shape[1])
    return replace(
        res,
        tilt=tilt,
        normals=_normals(tilt, shape, pixel_size_mm),
        sign_ambiguous=ambiguous & res.valid,
    )


def _tilt_grid_start(
    obs: np.ndarray,
    rho: np.ndarray,
    h0: float,
    rig: ColorRingRig,
    model: str,
    chunk: int = 65536,
) -> np.ndarray:
    """Best tilt on a 0.5° grid at height `h0`, per pixel (the LM start).

    The seed model is evaluated per pixel; the ring model on a table over ρ
    (0.25 mm steps, linear in ρ: only the start needs it).
    """
    _, _, gains = _arrays(rig)
    grid = np.radians(np.arange(-60.0, 80.01, 0.5))
    best = np.empty(obs.shape[0])
    if model == "ring":
        if obs.shape[0] == 0:
            return best
        r_max = float(rho.max())
        n_r = max(2, int(np.ceil(r_max / 0.25)) + 1)
        r_tab = np.linspace(0.0, max(r_max, 1e-9), n_r)
        zero = np.zeros((n_r, grid.size))
        table = _ring_model(zero + h0, zero + grid, zero + r_tab[:, None], rig) / gains
        chunk = 8192
    for s in range(0, obs.shape[0], chunk):
        o, r = obs[s : s + chunk], rho[s : s + chunk]
        if model == "ring":
            pos = r / r_tab[-1] * (n_r - 1)
            i = np.clip(np.floor(pos).astype(np.int64), 0, n_r - 2)
            w = (pos - i)[:, None, None]
            pred = table[i] * (1 - w) + table[i + 1] * w
        else:
            pred = forward_model(h0, grid[None, :], r[:, None], rig=rig, model="seed") / gains
        err = np.sum((pred - o[:, None, :]) ** 2, axis=-1)
        best[s : s + chunk] = grid[np.argmin(err, axis=1)]
    return best


def _ring_start(
    obs: np.ndarray, rho: np.ndarray, height_range_mm: tuple[float, float], rig: ColorRingRig
) -> tuple[np.ndarray, np.ndarray]:
    """Best (h, θ) on a ~2 mm × 1° grid per pixel (the LM start of the ring model).

    The ring model is tabulated over (ρ, h, θ) (ρ in 0.5 mm steps, linear in ρ);
    a joint start avoids the shallow local minima along the ill-conditioned
    (h, θ) valley that a start at one height falls into.
    """
    _, _, gains = _arrays(rig)
    lo, hi = height_range_mm
    h_grid = np.linspace(lo, hi, int(min(26, max(2, np.ceil((hi - lo) / 2) + 1))))
    t_grid = np.radians(np.arange(-60.0, 80.01, 1.0))
    hs, ts = np.empty(obs.shape[0]), np.empty(obs.shape[0])
    if obs.shape[0] == 0:
        return hs, ts
    r_max = max(float(rho.max()), 1e-9)
    n_r = max(2, int(np.ceil(r_max / 0.5)) + 1)
    r_tab = np.linspace(0.0, r_max, n_r)
    hh, tt = np.meshgrid(h_grid, t_grid, indexing="ij")
    zero = np.zeros((n_r, *hh.shape))
    table = _ring_model(zero + hh, zero + tt, zero + r_tab[:, None, None], rig) / gains
    table = table.reshape(n_r, -1, 3)
    chunk = max(1, 2_000_000 // table.shape[1])
    for s in range(0, obs.shape[0], chunk):
        o, r = obs[s : s + chunk], rho[s : s + chunk]
        pos = r / r_max * (n_r - 1)
        i = np.clip(np.floor(pos).astype(np.int64), 0, n_r - 2)
        w = (pos - i)[:, None, None]
        pred = table[i] * (1 - w) + table[i + 1] * w
        k = np.argmin(np.sum((pred - o[:, None, :]) ** 2, axis=-1), axis=1)
        hs[s : s + chunk], ts[s : s + chunk] = hh.ravel()[k], tt.ravel()[k]
    return hs, ts


def _solve_ring(
    obs: np.ndarray,
    rho: np.ndarray,
    rig: ColorRingRig,
    height_range_mm: tuple[float, float],
    iterations: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LM on the ring model from the joint start and from the mirrored tilt.

    Near the axis a full ring lights ``θ`` and ``−θ`` almost alike (the
    image of a symmetric ring does not tell toward or away from the axis).
    Both branches are solved; a pixel is *sign-ambiguous* where their costs
    differ by less than 9 σ² (3 σ, σ² estimated from the median cost, one
    degree of freedom); its sign is then decided by its neighbours
    (:func:`_propagate_sign`).
    """
    _, _, gains = _arrays(rig)
    h0, t0 = _ring_start(obs, rho, height_range_mm, rig)
    h1, t1 = _lm(obs, rho, h0, t0, rig, height_range_mm, iterations, "ring")
    h2, t2 = _lm(obs, rho, h1, -t1, rig, height_range_mm, iterations, "ring")

    def cost(h: np.ndarray, t: np.ndarray) -> np.ndarray:
        r = _model(h, t, rho, rig, "ring") / gains - obs
        return np.einsum("nc,nc->n", r, r)

    c1, c2 = cost(h1, t1), cost(h2, t2)
    second = c2 < c1
    h = np.where(second, h2, h1)
    t = np.where(second, t2, t1)
    c = np.minimum(c1, c2)
    sigma2 = max(float(np.median(c)) / 0.455, 1e-14) if c.size else 1e-14
    ambiguous = (np.abs(c1 - c2) < 9.0 * sigma2) & (np.abs(t) > np.radians(0.5))
    return h, t, ambiguous


def _propagate_sign(tilt: np.ndarray, ambiguous: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Give sign-ambiguous pixels the sign of the nearest valid unambiguous pixel."""
    known = valid & ~ambiguous & np.isfinite(tilt)
    fix = ambiguous & valid
    if not fix.any() or not known.any():
        return tilt
    _, (ri, ci) = ndimage.distance_transform_edt(~known, return_indices=True)
    out = tilt.copy()
    ref = np.sign(tilt[ri, ci])
    out[fix] = np.abs(tilt[fix]) * np.where(ref[fix] == 0, 1.0, ref[fix])
    return out


def solve_pixel(
    image: Any,
    /,
    *,
    rig: ColorRingRig,
    pixel_size_mm: tuple[float, float],
    mask: Any = None,
    height_range_mm: tuple[float, float] = (-20.0, 30.0),
    start_height_mm: float = 0.0,
    iterations: int = 30,
    saturation: float = 0.999,
    dark: float = 0.01,
    max_residual: float = 0.02,
    model: str = "ring",
) -> ColorRingResult:
    """Solve Eqs. 13–15 for height and tilt at every pixel.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        One colour image (red, green, blue), linear, in the units of the rig's
        gains (fractions of full scale for the simulator).
    rig : ColorRingRig
        Calibrated ring geometry and gains.
    pixel_size_mm : tuple of float
        ``(dx, dy)`` on the base plane; the optical axis is the image centre.
    mask : array_like of bool, shape (H, W), optional
        Pixels to solve (default all).
    height_range_mm : tuple of float
        Bounds of the height search (the solve is clamped there; a pixel that
        ends on a bound keeps a valid tilt, its height is just a cue).
    start_height_mm : float
        Height at which the tilt start is searched (0.5° grid).
    iterations : int
        Levenberg–Marquardt iterations.
    saturation, dark : float
        A pixel with any channel at or above `saturation`, or every channel at
        or below `dark`, is invalid.
    max_residual : float
        Largest RMS misfit, as a fraction of the mean gain, of a valid pixel.
    model : {"ring", "seed"}
        Forward model inverted (:func:`forward_model`). ``"ring"`` (default)
        matches the physics of a real ring; ``"seed"`` is the seed's planar
        reading, biased by ~10° in tilt on rendered images (see
        ``docs/methods/color_ring.md``).

    Returns
    -------
    ColorRingResult

    Raises
    ------
    InputError
        Not a colour image, a bad mask, a field of view reaching the inner
        ring.
    LumiformError
        `rig` is not a ColorRingRig (no ring calibration).

    Notes
    -----
    Levenberg–Marquardt from a tilt grid search is chosen over a lookup table:
    the model is smooth and cheap, 30 iterations cost about 1 µs per pixel-
    iteration, and a table over ``(ρ, h, θ)`` at the precision the tilt allows
    (0.1°) would need ~10⁷ entries per rig. The height is ill-conditioned (see
    :func:`conditioning`); use :func:`height_from_tilt` for the height map.

    Examples
    --------
    >>> rig = ColorRingRig()
    >>> img = np.broadcast_to(forward_model(0.0, 0.2, 0.0, rig=rig), (3, 3, 3))
    >>> res = solve_pixel(img, rig=rig, pixel_size_mm=(1.0, 1.0))
    >>> bool(res.valid[1, 1]), round(float(res.tilt[1, 1]), 3)
    (True, 0.2)
    """
    check_choice(model, MODELS, "model")
    img, _, rho, usable = _prepare(image, rig, pixel_size_mm, mask, saturation, dark)
    shape = (img.shape[0], img.shape[1])
    if int(iterations) < 1:
        raise InputError(f"`iterations` must be >= 1; got {iterations!r}.")
    lo, hi = (float(v) for v in height_range_mm)
    if not lo < start_height_mm < hi:
        raise InputError(
            f"`start_height_mm` ({start_height_mm}) must lie inside `height_range_mm` "
            f"{height_range_mm}."
        )
    _, _, gains = _arrays(rig)
    obs = img[usable] / gains
    r = rho[usable]
    h0 = float(start_height_mm)
    labels = np.zeros(shape, dtype=np.int32)
    if model == "seed":
        t0 = _tilt_grid_start(obs, r, h0, rig, model)
        h, t = _lm(obs, r, np.full(r.shape, h0), t0, rig, (lo, hi), iterations, model)
        return _result(
            shape, pixel_size_mm, usable, h, t, obs, r, rig, max_residual, labels, "pixel", model
        )
    h, t, amb = _solve_ring(obs, r, rig, (lo, hi), iterations)
    res = _result(
        shape, pixel_size_mm, usable, h, t, obs, r, rig, max_residual, labels, "pixel", model
    )
    ambiguous = np.zeros(shape, dtype=bool)
    ambiguous[usable] = amb
    return _with_sign(res, ambiguous, pixel_size_mm)


def segment_regions(
    image: Any, /, *, levels: int = 32, mask: Any = None, ring_width_px: int = 8
) -> np.ndarray:
    """Regions of similar gray level in all three channels (seed Sec. 4.1).

    Each channel is quantised into `levels` equal steps of its range inside the
    mask; pixels sharing all three levels and a radial band `ring_width_px`
    wide (so a region spans a small range of ``ρ``), and connected
    (4-neighbourhood), form one region.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        The colour image.
    levels : int
        Gray levels per channel (>= 2).
    mask : array_like of bool, optional
        Pixels to segment.
    ring_width_px : int
        Width of the radial bands, in pixels.

    Returns
    -------
    numpy.ndarray of int32, shape (H, W)
        Labels 1..N, 0 outside the mask.

    Examples
    --------
    >>> img = np.zeros((4, 4, 3)); img[:, 2:] = 1.0
    >>> int(segment_regions(img, levels=2, ring_width_px=100).max())
    2
    """
    img = _check_image(image)
    shape = (img.shape[0], img.shape[1])
    m = check_mask(mask, shape)
    if int(levels) < 2 or int(ring_width_px) < 1:
        raise InputError(
            f"`levels` must be >= 2 and `ring_width_px` >= 1; got {levels!r}, {ring_width_px!r}."
        )
    lo = img[m].min(axis=0)
    span = np.maximum(img[m].max(axis=0) - lo, 1e-12)
    q = np.clip(((img - lo) / span * levels).astype(np.int64), 0, int(levels) - 1)
    rows, cols = np.indices(shape)
    band = np.hypot(rows - (shape[0] - 1) / 2, cols - (shape[1] - 1) / 2) // ring_width_px
    key = ((q[..., 0] * levels + q[..., 1]) * levels + q[..., 2]) * 100000 + band.astype(np.int64)
    key = np.where(m, key, -1)
    _, inverse = np.unique(key, return_inverse=True)
    inverse = inverse.reshape(shape)
    # connected components of all classes at once: 4-neighbour edges join equal classes
    index = np.arange(inverse.size).reshape(shape)
    right = (inverse[:, 1:] == inverse[:, :-1]) & m[:, 1:] & m[:, :-1]
    down = (inverse[1:, :] == inverse[:-1, :]) & m[1:, :] & m[:-1, :]
    src = np.concatenate([index[:, :-1][right], index[:-1, :][down]])
    dst = np.concatenate([index[:, 1:][right], index[1:, :][down]])
    graph = sparse.coo_matrix(
        (np.ones(src.size, dtype=np.int8), (src, dst)), shape=(inverse.size, inverse.size)
    )
    _, comp = csgraph.connected_components(graph, directed=False)
    comp = comp.reshape(shape)
    labels = np.zeros(shape, dtype=np.int32)
    _, relabel = np.unique(comp[m], return_inverse=True)
    labels[m] = relabel.ravel() + 1
    return labels


def solve_fast(
    image: Any,
    /,
    *,
    rig: ColorRingRig,
    pixel_size_mm: tuple[float, float],
    mask: Any = None,
    levels: int = 32,
    ring_width_px: int = 8,
    height_range_mm: tuple[float, float] = (-20.0, 30.0),
    start_height_mm: float = 0.0,
    iterations: int = 30,
    saturation: float = 0.999,
    dark: float = 0.01,
    max_residual: float = 0.02,
    model: str = "ring",
) -> ColorRingResult:
    """Region-segmented solver (seed Sec. 4.1) with a first-order pixel update.

    The image is segmented by :func:`segment_regions`; Eqs. 13–15 are solved
    once per region, at the region's mean colour and mean radius, by the same
    Levenberg–Marquardt as :func:`solve_pixel`. Each pixel then takes the
    region's height and a tilt corrected to first order,
    ``θ = θ_R + (∂G/∂θ)⁺ (G − G_R − ∂G/∂ρ (ρ − ρ_R))``, so the tilt field is
    not quantised to the gray levels.

    Parameters
    ----------
    image, rig, pixel_size_mm, mask, height_range_mm, start_height_mm, iterations,
    saturation, dark, max_residual, model
        As for :func:`solve_pixel`.
    levels, ring_width_px : int
        Segmentation (see :func:`segment_regions`).

    Returns
    -------
    ColorRingResult
        ``method="fast"``; ``labels`` holds the regions. The per-pixel height
        is the region's (its mean over thousands of pixels is far better
        determined than one pixel's).

    Examples
    --------
    >>> rig = ColorRingRig()
    >>> x, y = grid_mm((5, 5), (1.0, 1.0))
    >>> img = forward_model(0.0, 0.2, np.hypot(x, y), rig=rig)  # a cone's tilt
    >>> res = solve_fast(img, rig=rig, pixel_size_mm=(1.0, 1.0))
    >>> bool(np.all(np.abs(res.tilt[res.valid] - 0.2) < 0.002))
    True
    """
    check_choice(model, MODELS, "model")
    img, _, rho, usable = _prepare(image, rig, pixel_size_mm, mask, saturation, dark)
    shape = (img.shape[0], img.shape[1])
    lo, hi = (float(v) for v in height_range_mm)
    if not lo < start_height_mm < hi:
        raise InputError(
            f"`start_height_mm` ({start_height_mm}) must lie inside `height_range_mm` "
            f"{height_range_mm}."
        )
    labels = segment_regions(img, levels=levels, mask=usable, ring_width_px=ring_width_px)
    _, _, gains = _arrays(rig)
    obs_all = img / gains
    n = int(labels.max())
    index = np.arange(1, n + 1)
    mean_obs = np.stack([ndimage.mean(obs_all[..., c], labels, index) for c in range(3)], axis=-1)
    mean_rho = np.asarray(ndimage.mean(rho, labels, index))
    h0 = float(start_height_mm)
    if model == "seed":
        t0 = _tilt_grid_start(mean_obs, mean_rho, h0, rig, model)
        hR, tR = _lm(mean_obs, mean_rho, np.full(n, h0), t0, rig, (lo, hi), iterations, model)
        amb_R = np.zeros(n, dtype=bool)
    else:
        hR, tR, amb_R = _solve_ring(mean_obs, mean_rho, rig, (lo, hi), iterations)
    lab = labels[usable] - 1
    obs = obs_all[usable]
    r = rho[usable]
    J = _jacobian(hR, tR, mean_rho, rig, model) / gains[:, None]  # (n, 3, 3)
    GR = _model(hR, tR, mean_rho, rig, model) / gains
    Jt, Jr = J[lab, :, 1], J[lab, :, 2]
    delta = obs - GR[lab] - Jr * (r - mean_rho[lab])[:, None]
    jj = np.einsum("nc,nc->n", Jt, Jt)
    dt = np.einsum("nc,nc->n", Jt, delta) / np.where(jj > 0, jj, np.inf)
    t = np.clip(tR[lab] + dt, -np.radians(89.0), np.radians(89.0))
    h = hR[lab]
    res = _result(
        shape, pixel_size_mm, usable, h, t, obs, r, rig, max_residual, labels, "fast", model
    )
    if model == "seed":
        return res
    ambiguous = np.zeros(shape, dtype=bool)
    ambiguous[usable] = amb_R[lab]
    return _with_sign(res, ambiguous, pixel_size_mm)
