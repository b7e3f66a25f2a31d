"""Areal Gaussian filters of ISO 16610-21 / ISO 16610-61 (S- and L-filters).

The Gaussian weighting function of ISO 16610-21 (profiles) is

    s(x) = 1 / (α λc) · exp(−π (x / (α λc))²),   α = sqrt(ln 2 / π) ≈ 0.4697,

and the areal filter of ISO 16610-61 is its separable product s(x) s(y). Its
amplitude transmission for a sinusoid of wavelength λ is the Fourier transform

    T(λ) = exp(−π (α λc / λ)²),

so ``T(λc) = exp(−ln 2) = 1/2``: the cut-off wavelength is passed at 50 %. The
low-pass keeps long wavelengths (it is the S-filter when used to remove the short
ones below λs, and the mean surface of an L-filter); the high-pass is the input
minus the low-pass, with transmission ``1 − T(λ)`` (the L-filter, whose output is
the S-L "roughness" surface).

Implementation
--------------
``s(x)`` is a normal density with standard deviation σ where
``2σ² = (α λc)² / π``, that is

    σ = α λc / sqrt(2π) ≈ 0.1874 λc,

so the filter is :func:`scipy.ndimage.gaussian_filter` with
``sigma = (σ / dy, σ / dx)`` pixels along (row, column) — rows and columns may
have different pixel sizes. The kernel is truncated at ``|x| = λc`` (``truncate =
sqrt(2π)/α ≈ 5.34`` standard deviations), where the weight has fallen to
``exp(−π/α²) ≈ 7e-7`` of its peak, and it is renormalised to sum 1. The
sampled kernel's transmission at λc is 0.5000 for ``λc ≥ 8`` pixels (error
< 1e-6), 0.502 at 4 pixels and 0.56 at 3 pixels (aliasing of a Gaussian only
~0.6 pixel wide); 2 pixels, the Nyquist limit, is the smallest cut-off accepted,
but keep λc at 8 pixels or more where the ISO transmission matters.

NaN and edges: normalised convolution. With ``w`` the validity mask (1 where
the height is finite, 0 elsewhere) and ``G`` the Gaussian, the low-pass is

    z_lp = G * (w · z) / G * w,

computed with zero padding outside the map, i.e. the weighting function is
renormalised over the valid pixels it covers. Pixels at least λc away from the
map edge and from every invalid pixel get exactly the ISO filter; nearer, the
renormalised (asymmetric) kernel removes the end effect's bias on the mean but
not its phase distortion — evaluate parameters away from the edges when that
matters (ISO 16610-28 discusses end effects). Invalid pixels stay NaN in the
output; the filter never fills them.

References
----------
ISO 16610-21:2011, Geometrical product specifications (GPS) — Filtration —
Part 21: Linear profile filters: Gaussian filters.
ISO 16610-61:2015, Part 61: Linear areal filters: Gaussian filters.
ISO 16610-71:2014, Part 71: Robust areal filters: Gaussian regression filters
(:func:`robust_gaussian_filter`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage

from lumiform._checks import check_any_valid, check_choice, check_positive
from lumiform.errors import InputError
from lumiform.types import HeightMap

__all__ = [
    "GAUSSIAN_ALPHA",
    "filter_state",
    "gaussian_filter",
    "gaussian_sigma_mm",
    "gaussian_transmission",
    "l_filter",
    "robust_gaussian_filter",
    "s_filter",
]

#: α = sqrt(ln 2 / π) of ISO 16610-21: 50 % transmission at the cut-off.
GAUSSIAN_ALPHA: float = math.sqrt(math.log(2.0) / math.pi)

# Kernel half-width λc expressed in standard deviations: λc / σ = sqrt(2π) / α.
_TRUNCATE_SIGMAS = math.sqrt(2.0 * math.pi) / GAUSSIAN_ALPHA

_KINDS = ("lowpass", "highpass")


def gaussian_sigma_mm(cutoff_mm: float) -> float:
    """Standard deviation of the ISO Gaussian weighting function, ``α λc / sqrt(2π)``.

    Parameters
    ----------
    cutoff_mm : float
        Cut-off wavelength λc in mm.

    Returns
    -------
    float
        σ in mm.

    Examples
    --------
    >>> round(gaussian_sigma_mm(0.8), 6)
    0.149913
    """
    cutoff = check_positive(cutoff_mm, "cutoff_mm")
    return GAUSSIAN_ALPHA * cutoff / math.sqrt(2.0 * math.pi)


def gaussian_transmission(wavelength_mm: Any, cutoff_mm: float) -> np.ndarray | float:
    """Amplitude transmission of the ISO Gaussian low-pass, ``exp(−π (α λc / λ)²)``.

    The high-pass transmits ``1 −`` this value.

    Parameters
    ----------
    wavelength_mm : float or array_like
        Wavelength λ of a sinusoid in mm (> 0).
    cutoff_mm : float
        Cut-off λc in mm.

    Returns
    -------
    float or numpy.ndarray
        Transmission in [0, 1], the shape of `wavelength_mm`.

    Examples
    --------
    >>> float(gaussian_transmission(0.8, 0.8))
    0.5
    """
    cutoff = check_positive(cutoff_mm, "cutoff_mm")
    lam = np.asarray(wavelength_mm, dtype=np.float64)
    if not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise InputError(f"`wavelength_mm` must be finite and > 0; got {wavelength_mm!r}.")
    out = np.exp(-np.pi * (GAUSSIAN_ALPHA * cutoff / lam) ** 2)
    return float(out) if out.ndim == 0 else out


def _check_cutoff(cutoff_mm: float, pixel_size_mm: tuple[float, float]) -> float:
    cutoff = check_positive(cutoff_mm, "cutoff_mm")
    dx, dy = pixel_size_mm
    coarsest = max(dx, dy)
    if cutoff < 2.0 * coarsest:
        raise InputError(
            f"`cutoff_mm` = {cutoff_mm!r} is smaller than 2 pixels (pixel size "
            f"dx = {dx:g} mm, dy = {dy:g} mm, so at least {2.0 * coarsest:g} mm); wavelengths "
            "shorter than 2 pixels are not sampled, so such a filter cannot act. Use a "
            "larger cut-off or a finer grid."
        )
    return cutoff


def _lowpass(
    z: np.ndarray,
    cutoff_mm: float,
    pixel_size_mm: tuple[float, float],
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Normalised-convolution Gaussian low-pass of `z` (float64, NaN invalid).

    `weights` (≥ 0, same shape) multiply the validity: the robust filter's
    regression weights.
    """
    dx, dy = pixel_size_mm
    sigma_mm = GAUSSIAN_ALPHA * cutoff_mm / math.sqrt(2.0 * math.pi)
    sigma_px = (sigma_mm / dy, sigma_mm / dx)  # (rows, columns)
    valid = np.isfinite(z)
    w = valid.astype(np.float64) if weights is None else np.where(valid, weights, 0.0)
    filled = np.where(valid, z, 0.0) * w
    options = {"mode": "constant", "cval": 0.0, "truncate": _TRUNCATE_SIGMAS}
    numerator = ndimage.gaussian_filter(filled, sigma_px, **options)
    denominator = ndimage.gaussian_filter(w, sigma_px, **options)
    out = np.full(z.shape, np.nan)
    # A valid pixel carries its own (positive) kernel weight, so the denominator is > 0
    # unless robust weights vanish over a whole kernel (then the pixel stays NaN).
    np.divide(numerator, denominator, out=out, where=valid & (denominator > 0))
    return out


#: Tukey biweight constant of ISO 16610-31/-71: c = 4.4478 · median |r| (≈ 3σ for normal r).
ROBUST_C = 4.4478


def _robust_lowpass(
    z: np.ndarray,
    cutoff_mm: float,
    pixel_size_mm: tuple[float, float],
    max_iterations: int,
    tolerance: float,
) -> tuple[np.ndarray, int]:
    """Zero-order robust Gaussian regression (ISO 16610-71): biweight reweighting."""
    low = _lowpass(z, cutoff_mm, pixel_size_mm)
    valid = np.isfinite(z)
    spread = float(np.nanstd(z[valid])) if valid.any() else 0.0
    for iteration in range(1, max_iterations + 1):
        residual = z - low
        size = np.abs(residual[valid])
        scale = ROBUST_C * float(np.median(size))
        if not scale > 0:
            # more than half the pixels lie exactly on the mean surface (a synthetic
            # flat): scale by the mean residual instead, which is 0 only for an exact fit
            scale = ROBUST_C * float(size.mean())
            if not scale > 0:
                return low, iteration - 1
        u = residual / scale
        weights = np.where(np.abs(u) < 1.0, (1.0 - u**2) ** 2, 0.0)
        new = _lowpass(z, cutoff_mm, pixel_size_mm, weights)
        new = np.where(valid & ~np.isfinite(new), low, new)  # no weight left: keep the last
        change = float(np.nanmax(np.abs(new - low))) if valid.any() else 0.0
        low = new
        if change <= tolerance * max(spread, np.finfo(np.float64).tiny):
            return low, iteration
    return low, max_iterations


def _record(meta: Any, kind: str, cutoff_mm: float, standard: str = "gaussian") -> dict[str, Any]:
    """The ``meta["filter"]`` record after applying a filter of `kind` at `cutoff_mm`."""
    old = meta.get("filter") or {}
    s_mm, l_mm = old.get("S_mm"), old.get("L_mm")
    if kind == "lowpass":
        # Two Gaussian low-passes compose exactly into one: σ² add, so λ² add.
        s_mm = cutoff_mm if s_mm is None else math.hypot(float(s_mm), cutoff_mm)
    else:
        if l_mm is not None:
            raise InputError(
                f"the height map was already L-filtered (L = {float(l_mm):g} mm); a second "
                "high-pass does not give a Gaussian L-filter. Filter the unfiltered map once "
                "with the cut-off you want."
            )
        l_mm = cutoff_mm
    names = {
        "gaussian": "ISO 16610-61 Gaussian (normalised convolution at NaN and edges)",
        "robust": "ISO 16610-71 robust Gaussian regression, zero order (Tukey biweight)",
    }
    previous = old.get("standard")
    text = names[standard]
    if previous and previous != text:
        text = f"{previous}; {text}"
    return {"S_mm": s_mm, "L_mm": l_mm, "standard": text}


def gaussian_filter(
    heightmap: HeightMap, /, cutoff_mm: float, *, kind: str = "lowpass"
) -> HeightMap:
    """ISO 16610-61 areal Gaussian filter with cut-off `cutoff_mm`.

    Parameters
    ----------
    heightmap : HeightMap
        The surface; NaN pixels are ignored (normalised convolution) and stay NaN.
    cutoff_mm : float
        Cut-off wavelength λc in mm, at least 2 pixels along both axes.
    kind : {"lowpass", "highpass"}
        ``"lowpass"`` keeps wavelengths longer than λc (transmission
        ``exp(−π (α λc / λ)²)``); ``"highpass"`` returns the input minus the
        low-pass (transmission ``1 −`` that).

    Returns
    -------
    HeightMap
        Same grid and dtype; ``meta["filter"]`` holds ``{"S_mm": …, "L_mm": …,
        "standard": …}``: a low-pass is recorded as an S-filter at `cutoff_mm`, a
        high-pass as an L-filter. A second low-pass combines with the first into
        the exactly equivalent ``S = sqrt(S1² + S2²)``.

    Raises
    ------
    InputError
        Cut-off not positive or below 2 pixels, unknown `kind`, a second
        high-pass on an already L-filtered map, or a map with no valid pixel.

    Notes
    -----
    σ = α λc / sqrt(2π) in mm, divided by dx for columns and dy for rows; kernel
    truncated at ±λc. See the module docstring for the derivation and the edge
    handling.

    References
    ----------
    ISO 16610-21:2011 and ISO 16610-61:2015 (Gaussian profile and areal filters).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(400) * 0.01
    >>> z = np.tile(np.sin(2 * np.pi * x / 0.8), (8, 1))
    >>> low = gaussian_filter(HeightMap(z, (0.01, 0.01)), 0.8)
    >>> round(float(np.abs(low.z_mm[4, 100:300]).max()), 2)
    0.5
    >>> low.meta["filter"]["S_mm"]
    0.8
    """
    check_choice(kind, _KINDS, "kind")
    cutoff = _check_cutoff(cutoff_mm, heightmap.pixel_size_mm)
    z = heightmap.z_mm
    check_any_valid(heightmap.mask, "the height map", "nothing to filter")
    low = _lowpass(z.astype(np.float64), cutoff, heightmap.pixel_size_mm)
    out = low if kind == "lowpass" else z.astype(np.float64) - low
    record = _record(heightmap.meta, kind, cutoff)
    return heightmap.with_z(out.astype(z.dtype, copy=False), filter=record)


def robust_gaussian_filter(
    heightmap: HeightMap,
    /,
    cutoff_mm: float,
    *,
    kind: str = "highpass",
    max_iterations: int = 30,
    tolerance: float = 1e-6,
) -> HeightMap:
    """ISO 16610-71 robust Gaussian regression filter (zero order), cut-off `cutoff_mm`.

    The mean surface is the Gaussian-weighted local mean of ISO 16610-61 in which
    each pixel's weight is multiplied by Tukey's biweight of its residual,
    ``δ = (1 − (r/c)²)²`` for ``|r| < c`` and 0 beyond, ``c = 4.4478 · median |r|``;
    the weights and the mean surface are iterated from the linear filter until the
    mean surface changes by less than ``tolerance · std(z)``. Deep scratches, pores
    and spikes then neither pull the mean surface nor show up as ghost waviness
    around them, which the linear filter does.

    Parameters
    ----------
    heightmap : HeightMap
        The surface; NaN pixels carry no weight and stay NaN.
    cutoff_mm : float
        Cut-off wavelength in mm, at least 2 pixels.
    kind : {"highpass", "lowpass"}
        ``"highpass"`` (default): the surface minus the robust mean surface (an
        L-filter, recorded as ``L``); ``"lowpass"``: the robust mean surface (``S``).
    max_iterations : int
        Reweighting passes at most (≥ 1).
    tolerance : float
        Convergence, relative to the standard deviation of the heights.

    Returns
    -------
    HeightMap
        Same grid and dtype; ``meta["filter"]`` as :func:`gaussian_filter`, its
        ``standard`` naming ISO 16610-71, and ``meta["robust_iterations"]``.

    Raises
    ------
    InputError
        As :func:`gaussian_filter`; `max_iterations` < 1; a robust low-pass on a map
        that is already S-filtered (robust filters do not compose into one).

    Notes
    -----
    Zero-order regression (a weighted local mean): on a tilted or curved form it
    has the same end effects as the linear filter, so remove the form first. The
    constant 4.4478 makes c ≈ 3 standard deviations for normally distributed
    residuals (ISO 16610-31 §4).

    References
    ----------
    ISO 16610-71:2014, Filtration — Part 71: Robust areal filters: Gaussian regression
    filters. ISO 16610-31:2016 (the profile form). S. Brinkmann, H. Bodschwinna,
    H.-W. Lemke, "Accessing roughness in three-dimensions using Gaussian regression
    filtering", Int. J. Mach. Tools Manuf. 41 (2001) 2153–2161,
    doi:10.1016/S0890-6955(01)00082-6.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.zeros((40, 200)); z[:, 100] = -1.0  # a deep scratch on a flat surface
    >>> lin = gaussian_filter(HeightMap(z, (0.01, 0.01)), 0.25, kind="highpass")
    >>> rob = robust_gaussian_filter(HeightMap(z, (0.01, 0.01)), 0.25)
    >>> round(float(lin.z_mm[20, 90]), 3), float(rob.z_mm[20, 90]), float(rob.z_mm[20, 100])
    (0.009, 0.0, -1.0)
    """
    check_choice(kind, _KINDS, "kind")
    cutoff = _check_cutoff(cutoff_mm, heightmap.pixel_size_mm)
    if (
        isinstance(max_iterations, bool)
        or not isinstance(max_iterations, int)
        or max_iterations < 1
    ):
        raise InputError(f"`max_iterations` must be an integer >= 1; got {max_iterations!r}.")
    tol = check_positive(tolerance, "tolerance")
    check_any_valid(heightmap.mask, "the height map", "nothing to filter")
    if kind == "lowpass" and (heightmap.meta.get("filter") or {}).get("S_mm") is not None:
        raise InputError(
            "the height map is already S-filtered; a robust low-pass does not compose with "
            "another filter into one. Apply it to the unfiltered map."
        )
    z = heightmap.z_mm.astype(np.float64)
    low, iterations = _robust_lowpass(z, cutoff, heightmap.pixel_size_mm, max_iterations, tol)
    out = low if kind == "lowpass" else z - low
    record = _record(heightmap.meta, kind, cutoff, standard="robust")
    return heightmap.with_z(
        out.astype(heightmap.z_mm.dtype, copy=False), filter=record, robust_iterations=iterations
    )


def s_filter(heightmap: HeightMap, /, cutoff_mm: float) -> HeightMap:
    """S-filter: remove wavelengths shorter than λs = `cutoff_mm` (the Gaussian low-pass).

    Equivalent to ``gaussian_filter(heightmap, cutoff_mm, kind="lowpass")``; the
    result's ``meta["filter"]["S_mm"]`` records λs.

    Examples
    --------
    >>> import numpy as np
    >>> s_filter(HeightMap(np.zeros((8, 8)), (0.001, 0.001)), 0.0025).meta["filter"]["S_mm"]
    0.0025
    """
    return gaussian_filter(heightmap, cutoff_mm, kind="lowpass")


def l_filter(heightmap: HeightMap, /, cutoff_mm: float) -> HeightMap:
    """L-filter: remove wavelengths longer than λc = `cutoff_mm` (the Gaussian high-pass).

    Applied after :func:`s_filter` it gives the S-L (roughness) surface. The
    result's ``meta["filter"]["L_mm"]`` records λc.

    Examples
    --------
    >>> import numpy as np
    >>> hm = s_filter(HeightMap(np.zeros((40, 40)), (0.001, 0.001)), 0.0025)
    >>> filter_state(l_filter(hm, 0.025))
    'S=0.0025 mm L=0.025 mm'
    """
    return gaussian_filter(heightmap, cutoff_mm, kind="highpass")


def filter_state(heightmap: HeightMap, /) -> str:
    """Human-readable filter state from ``meta["filter"]``.

    Returns
    -------
    str
        ``"unfiltered"``, ``"S=… mm"``, ``"L=… mm"`` or ``"S=… mm L=… mm"``.

    Examples
    --------
    >>> import numpy as np
    >>> filter_state(HeightMap(np.zeros((2, 2)), (1.0, 1.0)))
    'unfiltered'
    """
    record = heightmap.meta.get("filter") or {}
    parts = [
        f"{key}={float(record[f'{key}_mm']):g} mm"
        for key in ("S", "L")
        if record.get(f"{key}_mm") is not None
    ]
    return " ".join(parts) if parts else "unfiltered"
