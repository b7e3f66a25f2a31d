"""Height from the tilt field of the colour ring (seed 000, Eqs. 16–22).

:func:`height_from_tilt` integrates the radial tilt ``θ`` (``∂h/∂ρ = −tan θ``)
along radial lines in polar order (parts centred on the axis, the seed's
method) or solves the eikonal equation ``|∇h| = tan|θ|`` from the part's base
contour (fast sweeping, :mod:`lumiform.colorring._eikonal`, or fast marching
with the optional ``scikit-fmm``), or (``method="poisson"``, issue 18)
integrates the signed radial slope field by least squares and re-integrates
the slope magnitude along the surface's own gradient direction
(:func:`refine_directions`), which suits faceted parts as well as parts of
revolution and spreads a wrong-signed pixel over its neighbourhood instead of
carrying it along a radial line.

References
----------
.. [1] Wu, F.; Li, S.; Zhang, X.; Zeng, W. A single image 3D reconstruction
   method based on a novel monocular vision system. Sensors 2020, 20, 7045.
   https://doi.org/10.3390/s20247045
.. [2] Sethian, J. A. A fast marching level set method for monotonically
   advancing fronts. PNAS 1996, 93, 1591–1595.
   https://doi.org/10.1073/pnas.93.4.1591
.. [3] Zhao, H. A fast sweeping method for Eikonal equations. Mathematics of
   Computation 2005, 74, 603–627. https://doi.org/10.1090/S0025-5718-04-01678-3
.. [4] Simchony, T.; Chellappa, R.; Shao, M. Direct analytical methods for
   solving Poisson equations in computer vision problems. IEEE TPAMI 1990, 12,
   435–446. https://doi.org/10.1109/34.55103
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import ndimage

from lumiform._checks import as_float, check_choice, check_finite, check_mask
from lumiform._grid import grid_mm
from lumiform.colorring.model import _pixel_pair
from lumiform.errors import InputError

__all__ = ["height_from_tilt", "refine_directions"]


_SENSES = ("convex", "concave", "auto")


_HEIGHT_METHODS = ("polar", "eikonal", "poisson")


def _polar(tilt: np.ndarray, mask: np.ndarray, pixel_size_mm: tuple[float, float]) -> np.ndarray:
    """Integrate ``∂h/∂ρ = −tan θ`` inward along radial lines (Eqs. 16–22)."""
    shape = tilt.shape
    dx, dy = pixel_size_mm
    step = min(dx, dy) / 2
    x, y = grid_mm(shape, (dx, dy))
    rho = np.hypot(x, y)
    r_max = float(rho[mask].max()) + 2 * step
    radii = np.arange(0.0, r_max + step, step)
    n_omega = max(64, int(np.ceil(2 * np.pi * r_max / step)))
    omega = np.arange(n_omega) * 2 * np.pi / n_omega
    xs = radii[None, :] * np.cos(omega[:, None])
    ys = radii[None, :] * np.sin(omega[:, None])
    cols = xs / dx + (shape[1] - 1) / 2
    rows = (shape[0] - 1) / 2 - ys / dy
    slope = np.where(mask, np.tan(np.nan_to_num(tilt)), 0.0)
    # outside pixels take the nearest inside slope, so the bilinear samples up to
    # the contour (half-way between inside and outside pixels) are not diluted
    _, (ri, ci) = ndimage.distance_transform_edt(~mask, return_indices=True)
    slope = slope[ri, ci]
    s = ndimage.map_coordinates(slope, [rows, cols], order=1, mode="constant", cval=0.0)
    inside = (
        ndimage.map_coordinates(mask.astype(float), [rows, cols], order=1, cval=0.0) >= 0.5 - 1e-9
    )
    s = np.where(inside, s, 0.0)
    # h(ρ) = ∫_ρ^∞ tan θ dρ' (zero on the base beyond the contour), trapezoid inward
    seg = 0.5 * (s[:, 1:] + s[:, :-1]) * step
    h_line = np.concatenate([np.cumsum(seg[:, ::-1], axis=1)[:, ::-1], np.zeros((n_omega, 1))], 1)
    # back to the image: bilinear in (ω, ρ), ω periodic
    w_idx = np.mod(np.arctan2(y, x), 2 * np.pi) / (2 * np.pi) * n_omega
    r_idx = rho / step
    h_pad = np.concatenate([h_line, h_line[:1]], axis=0)
    return ndimage.map_coordinates(h_pad, [w_idx, r_idx], order=1, mode="nearest")


def _eikonal(
    slope: np.ndarray, mask: np.ndarray, pixel_size_mm: tuple[float, float]
) -> np.ndarray:
    try:
        import skfmm  # optional extra "colorring" (BSD-3-Clause)
    except ImportError:
        return _eikonal_sweep(slope, mask, pixel_size_mm)
    dx, dy = pixel_size_mm
    phi = np.where(mask, -1.0, 1.0)
    speed = 1.0 / np.maximum(slope, 1e-3)  # flat tops: |∇h| ≈ 0, speed capped
    t = skfmm.travel_time(
        np.ma.MaskedArray(phi, mask=~ndimage.binary_dilation(mask)), speed, dx=(dy, dx), order=2
    )
    out = np.where(mask, np.ma.filled(t, 0.0), 0.0)
    return np.asarray(out, dtype=np.float64)


def _eikonal_sweep(
    slope: np.ndarray, mask: np.ndarray, pixel_size_mm: tuple[float, float]
) -> np.ndarray:
    """Fast sweeping (numba) when scikit-fmm is absent.

    The base pixels next to the footprint are fixed at ``−s·d/2`` (``s`` the
    steepest adjacent inside slope, ``d`` the smaller pixel side): the contour
    lies on average half a pixel outside the last inside pixel centre, as the
    polar method's trapezoid assumes.
    """
    from lumiform.colorring._eikonal import fast_sweep

    dx, dy = pixel_size_mm
    ring = ndimage.binary_dilation(mask) & ~mask
    steepest = ndimage.maximum_filter(np.where(mask, slope, 0.0), size=3)
    seed = np.where(ring, -0.5 * min(dx, dy) * steepest, np.nan)
    t = fast_sweep(np.where(mask, slope, 0.0), mask, seed, (dx, dy))
    return np.where(mask & np.isfinite(t), t, 0.0)


def _radial_units(
    shape: tuple[int, int], px: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    x, y = grid_mm(shape, px)
    rho = np.maximum(np.hypot(x, y), 1e-12)
    return x / rho, y / rho


def _poisson(
    gx: np.ndarray, gy: np.ndarray, mask: np.ndarray, px: tuple[float, float]
) -> np.ndarray:
    """Least-squares height of ``(∂h/∂x, ∂h/∂y)``, the base (outside `mask`) at 0.

    The field is zero outside the mask; Neumann on the rectangle (DCT, Simchony
    et al. 1990).
    """
    from lumiform.integrate import integrate_gradients

    z = integrate_gradients(np.where(mask, gx, 0.0), np.where(mask, gy, 0.0), spacing=px)
    outside = ~mask
    return z - float(np.median(z[outside])) if outside.any() else z


def _surface_gradient(
    height: np.ndarray, px: tuple[float, float], sigma_px: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """``(∂h/∂x, ∂h/∂y)`` (y up) of the height map smoothed over `sigma_px`."""
    hs = ndimage.gaussian_filter(height, sigma_px) if sigma_px > 0 else height
    d_row, d_col = np.gradient(hs)
    return d_col / px[0], -d_row / px[1]


def refine_directions(
    height: Any,
    tilt: Any,
    /,
    *,
    mask: Any,
    pixel_size_mm: tuple[float, float],
    iterations: int = 1,
) -> np.ndarray:
    """Re-integrate the slope magnitude along the height map's own gradient direction.

    The ring measures the tilt's magnitude ``tan|θ| = |∇h|`` (to within a
    fraction of a degree for any azimuth); the direction of ``∇h`` comes from
    the current height map (smoothed over one pixel). Each iteration solves
    the Poisson equation for the field ``tan|θ| · ∇h/|∇h|`` (least squares,
    DCT, base 0 outside the mask) — a fixed-point iteration on
    ``|∇h| = tan|θ|`` that keeps the current surface's shape of level lines.
    From the eikonal solution of a faceted part one iteration removes the
    first-order scheme's and the contour's bias (truncated pyramid at
    1024 × 768, true tilt: −0.11 → +0.42 % peak, RMS 0.18 → 0.34 %… see the
    docs); on a part of revolution the radial direction is a fixed point.

    Parameters
    ----------
    height : array_like, shape (H, W)
        Current height map (mm), finite.
    tilt : array_like, shape (H, W)
        Tilt (radians; its magnitude is used; NaN reads as flat).
    mask : array_like of bool
        The part's footprint (the base outside is at 0).
    pixel_size_mm : tuple of float
    iterations : int

    Returns
    -------
    numpy.ndarray, shape (H, W)

    Examples
    --------
    A 30° cone is a fixed point:

    >>> x, y = np.meshgrid(np.arange(-40, 41) * 0.1, np.arange(-40, 41) * 0.1)
    >>> inside = np.hypot(x, y) < 3.0
    >>> h = np.where(inside, (3.0 - np.hypot(x, y)) * np.tan(np.pi / 6), 0.0)
    >>> z = refine_directions(h, np.where(inside, np.pi / 6, 0.0), mask=inside,
    ...                       pixel_size_mm=(0.1, 0.1))
    >>> bool(abs(z.max() - h.max()) < 0.05)  # the contour is known to half a pixel
    True
    """
    z = as_float(height, "height").astype(np.float64)
    t = as_float(tilt, "tilt").astype(np.float64)
    if z.ndim != 2 or t.shape != z.shape:
        raise InputError(
            f"`height` and `tilt` must be (H, W) of one shape; got {z.shape} and {t.shape}."
        )
    check_finite(z, "height")
    m = check_mask(mask, z.shape)
    px = _pixel_pair(pixel_size_mm)
    if int(iterations) < 0:
        raise InputError(f"`iterations` must be >= 0; got {iterations!r}.")
    ux, uy = _radial_units(z.shape, px)
    slope = np.where(m, np.tan(np.where(np.isfinite(t), t, 0.0)), 0.0)
    return _direction_steps(z, slope, m, px, ux, uy, int(iterations))


def _direction_steps(
    z: np.ndarray,
    slope: np.ndarray,
    m: np.ndarray,
    px: tuple[float, float],
    ux: np.ndarray,
    uy: np.ndarray,
    iterations: int,
) -> np.ndarray:
    s = np.abs(slope)
    for _ in range(iterations):
        gx, gy = _surface_gradient(z, px)
        mag = np.hypot(gx, gy)
        flat = mag < 1e-9
        safe = np.where(flat, 1.0, mag)
        # where the surface has no direction yet, the radial one with the tilt's sign
        dxn = np.where(flat, -np.sign(slope) * ux, gx / safe)
        dyn = np.where(flat, -np.sign(slope) * uy, gy / safe)
        z = _poisson(s * dxn, s * dyn, m, px)
    return z


def _poisson_from_tilt(
    t: np.ndarray, m: np.ndarray, px: tuple[float, float], iterations: int
) -> np.ndarray:
    """Signed radial slope field integrated by least squares, then direction steps."""
    ux, uy = _radial_units(t.shape, px)
    slope = np.where(m, np.tan(np.where(np.isfinite(t), t, 0.0)), 0.0)  # ∂h/∂ρ = −tan θ
    z = _poisson(-slope * ux, -slope * uy, m, px)
    return _direction_steps(z, slope, m, px, ux, uy, iterations)


def height_from_tilt(
    tilt: Any,
    /,
    *,
    mask: Any,
    pixel_size_mm: tuple[float, float],
    method: str = "polar",
    sense: str = "convex",
    height_cue_mm: Any = None,
    iterations: int = 4,
) -> np.ndarray:
    """Height map from the tilt field, zero on the base outside `mask`.

    Parameters
    ----------
    tilt : array_like, shape (H, W)
        Signed radial tilt in radians (:attr:`ColorRingResult.tilt`); NaN
        inside the mask is read as 0 (flat).
    mask : array_like of bool, shape (H, W)
        The part's footprint; its contour is the base (h = 0).
    pixel_size_mm : tuple of float
        ``(dx, dy)``; the optical axis is the image centre.
    method : {"polar", "eikonal"}
        ``"polar"``: ``∂h/∂ρ = −tan θ`` integrated inward along radial lines
        from the contour (seed Eqs. 16–22; for parts centred on the axis; uses
        the sign of θ, so `sense` is not needed). ``"eikonal"``:
        ``|∇h| = tan|θ|`` solved by fast marching from the contour
        (scikit-fmm; without it a compiled fast-sweeping solve, Zhao 2005),
        for any footprint; the sign comes from `sense`. ``"poisson"``: the
        signed radial slope field ``−tan θ ρ̂`` integrated by least squares
        (DCT Poisson, Simchony et al. 1990; a wrong-signed pixel disturbs its
        neighbourhood only, where a radial line integral carries it to the
        centre), then `iterations` of :func:`refine_directions` (the slope
        magnitude along the surface's own gradient direction), so faceted
        parts are not integrated along radial lines.
    sense : {"convex", "concave", "auto"}
        For ``"eikonal"``: the part rises (convex) or sinks (concave) from its
        contour; ``"auto"`` takes the sign of the correlation between the
        solution and `height_cue_mm` over the mask. Must be ``"convex"``
        (the default) for ``"polar"``, which needs no sense.
    height_cue_mm : array_like, shape (H, W), optional
        Per-pixel height of :func:`solve_pixel`/:func:`solve_fast`, needed for
        ``sense="auto"``.
    iterations : int
        ``method="poisson"``: direction iterations (4; each is one Poisson
        solve).

    Returns
    -------
    numpy.ndarray, shape (H, W)
        Height in mm; 0 outside the mask.

    Raises
    ------
    InputError
        Bad shapes, unknown method/sense, ``sense="auto"`` without a cue or a
        sense with the polar method.

    Examples
    --------
    A 45° cone of base radius 5 mm rises 5 mm:

    >>> x, y = np.meshgrid(np.arange(-60, 61) * 0.1, np.arange(-60, 61) * 0.1)
    >>> inside = np.hypot(x, y) < 5.0
    >>> z = height_from_tilt(np.where(inside, np.pi / 4, 0), mask=inside,
    ...                      pixel_size_mm=(0.1, 0.1))
    >>> abs(float(z.max()) - 5.0) < 0.05  # within half a pixel of the true contour
    True
    """
    t = as_float(tilt, "tilt").astype(np.float64)
    if t.ndim != 2:
        raise InputError(f"`tilt` must have shape (H, W); got {tuple(t.shape)}.")
    m = check_mask(mask, (t.shape[0], t.shape[1]))
    check_choice(method, _HEIGHT_METHODS, "method")
    check_choice(sense, _SENSES, "sense")
    dx, dy = _pixel_pair(pixel_size_mm)
    if np.any(np.abs(t[m & np.isfinite(t)]) >= np.pi / 2):
        raise InputError("`tilt` must lie in (-π/2, π/2) radians inside the mask.")
    if method == "polar":
        if sense != "convex":
            raise InputError(
                "method='polar' takes the sense from the sign of the tilt; "
                f"leave `sense` at its default (got {sense!r})."
            )
        return np.where(m, _polar(t, m, (dx, dy)), 0.0)
    if method == "poisson":
        if sense != "convex":
            raise InputError(
                "method='poisson' takes the sense from the sign of the tilt; "
                f"leave `sense` at its default (got {sense!r})."
            )
        if int(iterations) < 0:
            raise InputError(f"`iterations` must be >= 0; got {iterations!r}.")
        return np.where(m, _poisson_from_tilt(t, m, (dx, dy), int(iterations)), 0.0)
    slope = np.abs(np.tan(np.where(np.isfinite(t), t, 0.0)))
    z = _eikonal(slope, m, (dx, dy))
    if sense == "auto":
        if height_cue_mm is None:
            raise InputError("`sense='auto'` needs `height_cue_mm` (the solver's height_mm).")
        cue = as_float(height_cue_mm, "height_cue_mm")
        if cue.shape != t.shape:
            raise InputError(
                f"`height_cue_mm` must have shape {tuple(t.shape)}; got {tuple(cue.shape)}."
            )
        ok = m & np.isfinite(cue)
        if ok.sum() < 2:
            raise InputError("`height_cue_mm` has fewer than 2 finite values inside the mask.")
        a, b = z[ok] - z[ok].mean(), cue[ok] - cue[ok].mean()
        sign = 1.0 if float(a @ b) >= 0 else -1.0
    else:
        sign = 1.0 if sense == "convex" else -1.0
    return np.where(m, sign * z, 0.0)
