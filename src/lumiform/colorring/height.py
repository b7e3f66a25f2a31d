"""Height from the tilt field of the colour ring (seed 000, Eqs. 16–22).

:func:`height_from_tilt` integrates the radial tilt ``θ`` (``∂h/∂ρ = −tan θ``)
along radial lines in polar order (parts centred on the axis, the seed's
method) or solves the eikonal equation ``|∇h| = tan|θ|`` from the part's base
contour (fast sweeping, :mod:`lumiform.colorring._eikonal`, or fast marching
with the optional ``scikit-fmm``).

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
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import ndimage

from lumiform._checks import as_float, check_choice, check_mask, check_positive
from lumiform._grid import grid_mm
from lumiform.errors import InputError

__all__ = ["height_from_tilt"]


_SENSES = ("convex", "concave", "auto")


_HEIGHT_METHODS = ("polar", "eikonal")
_POLAR_BLOCK = 1 << 20  # polar samples integrated at once (lines of a block of angles)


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
    slope = np.where(mask, np.tan(np.nan_to_num(tilt)), 0.0)
    # outside pixels take the nearest inside slope, so the bilinear samples up to
    # the contour (half-way between inside and outside pixels) are not diluted
    _, (ri, ci) = ndimage.distance_transform_edt(~mask, return_indices=True)
    slope = slope[ri, ci]
    inside_map = mask.astype(float)
    # h(ρ) = ∫_ρ^∞ tan θ dρ' (zero on the base beyond the contour), trapezoid inward,
    # line by line in blocks of angles (the lines are independent), so memory holds
    # the table of heights and one block of samples; row n_omega repeats row 0 (ω periodic)
    h_line = np.zeros((n_omega + 1, radii.size))
    block = max(1, _POLAR_BLOCK // radii.size)
    for w0 in range(0, n_omega, block):
        omega = np.arange(w0, min(n_omega, w0 + block)) * 2 * np.pi / n_omega
        cols = radii[None, :] * np.cos(omega[:, None]) / dx + (shape[1] - 1) / 2
        rows = (shape[0] - 1) / 2 - radii[None, :] * np.sin(omega[:, None]) / dy
        s = ndimage.map_coordinates(slope, [rows, cols], order=1, mode="constant", cval=0.0)
        inside = ndimage.map_coordinates(inside_map, [rows, cols], order=1, cval=0.0) >= 0.5 - 1e-9
        s = np.where(inside, s, 0.0)
        seg = 0.5 * (s[:, 1:] + s[:, :-1]) * step
        h_line[w0 : w0 + omega.size, :-1] = np.cumsum(seg[:, ::-1], axis=1)[:, ::-1]
    h_line[n_omega] = h_line[0]
    # back to the image: bilinear in (ω, ρ)
    w_idx = np.mod(np.arctan2(y, x), 2 * np.pi) / (2 * np.pi) * n_omega
    r_idx = rho / step
    return ndimage.map_coordinates(h_line, [w_idx, r_idx], order=1, mode="nearest")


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


def height_from_tilt(
    tilt: Any,
    /,
    *,
    mask: Any,
    pixel_size_mm: tuple[float, float],
    method: str = "polar",
    sense: str = "convex",
    height_cue_mm: Any = None,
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
        for any footprint; the sign comes from `sense`.
    sense : {"convex", "concave", "auto"}
        For ``"eikonal"``: the part rises (convex) or sinks (concave) from its
        contour; ``"auto"`` takes the sign of the correlation between the
        solution and `height_cue_mm` over the mask. Must be ``"convex"``
        (the default) for ``"polar"``, which needs no sense.
    height_cue_mm : array_like, shape (H, W), optional
        Per-pixel height of :func:`solve_pixel`/:func:`solve_fast`, needed for
        ``sense="auto"``.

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
    try:
        dx, dy = (float(v) for v in pixel_size_mm)
    except (TypeError, ValueError):
        raise InputError(
            f"`pixel_size_mm` must be a pair (dx, dy) in mm; got {pixel_size_mm!r}."
        ) from None
    check_positive(dx, "pixel_size_mm[0]")
    check_positive(dy, "pixel_size_mm[1]")
    if np.any(np.abs(t[m & np.isfinite(t)]) >= np.pi / 2):
        raise InputError("`tilt` must lie in (-π/2, π/2) radians inside the mask.")
    if method == "polar":
        if sense != "convex":
            raise InputError(
                "method='polar' takes the sense from the sign of the tilt; "
                f"leave `sense` at its default (got {sense!r})."
            )
        return np.where(m, _polar(t, m, (dx, dy)), 0.0)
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
