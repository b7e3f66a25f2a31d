"""ISO 25178-2 areal surface-texture parameters on a height map.

Every parameter is computed on the valid (finite) pixels of the map as given —
the caller makes it the scale-limited surface first (leveling with
:func:`lumiform.measure.level_plane`, S-/L-filtering with
:func:`lumiform.measure.s_filter` / :func:`lumiform.measure.l_filter`). Heights
are taken relative to the **mean plane**, the mean of the valid heights
(``z ← z − mean(z)``); no plane is fitted here. The filter state recorded in
``meta["filter"]`` is carried into the result.

Definitions as implemented (n valid pixels, z relative to the mean):

* Height: ``Sa = mean |z|``, ``Sq = sqrt(mean z²)``, ``Sp = max z``,
  ``Sv = −min z`` (a positive depth, as ISO 25178-2:2012), ``Sz = Sp + Sv``,
  ``Ssk = mean z³ / Sq³``, ``Sku = mean z⁴ / Sq⁴`` (NaN for a perfectly flat map,
  where Sq = 0 and they are undefined).
* Hybrid (ISO 25178-2:2021 §4.3 and Annex D, the grid forms of the integrals):
  ``Sdq = sqrt(mean(Δz_x / dx)² + mean(Δz_y / dy)²)`` from the two-point differences
  between neighbouring valid pixels, each direction averaged over its own pairs
  (``Δz_x = z[r, c+1] − z[r, c]``, ``Δz_y = z[r−1, c] − z[r, c]``, y up); ``Sdr`` is the
  area of the triangulated surface over the projected area, minus 1: each grid cell
  with four valid corners is split into two triangles along one diagonal and along
  the other, and the two areas are averaged (ISO 25178-2:2021 Eq. D.15) — the cell's
  four corner triangles, each spanned by one x edge and one y edge. A step wall one
  pixel wide enters as the ramp it is sampled as, so a step of height h adds exactly
  ``dy·(sqrt(dx² + h²) − dx)`` per row to the area. On a sinusoid of wavelength λ
  sampled at Δ the two-point difference scales the slope by ``sin(kΔ/2)/(kΔ/2)``,
  k = 2π/λ: −0.016 % at 100 pixels per period for Sdq (a quarter of the central
  difference's −0.066 %); at a one-pixel step the central difference spreads the
  jump over two pixels at half the slope and gives Sdq 1/√2 (−29 %) of this.
* Material ratio curve: the valid heights sorted from the highest; the i-th
  (0-based) sits at material ratio ``(i + ½)/n`` (mid-rank plotting position) and the
  curve is linear between those points, constant beyond the end points, so equal
  heights form a flat step as wide as their share. ``Smc(mr)`` (height at material
  ratio ``mr``) reads it. ``Smr(c)`` (material ratio at height ``c``) is the fraction
  of the surface at or above ``c`` (ISO 25178-2 §4.5.1): ``(C + m)/n`` when ``c`` is
  one of the heights (``m`` pixels at it, ``C`` above), so a flat plateau at ``c``
  counts whole; between two heights it follows the curve (0 above the highest
  point, 1 below the lowest). A profile extruded along y repeats each height, so
  its curve is a staircase of steps ``1/(number of columns)`` wide.
* Functional (ISO 13565-2:1996 §4, ISO 25178-2:2021 Annex B.1): the secant of the
  material ratio curve spanning Δmr = 40 % is slid from mr = 0 to 60 % in steps of
  0.01 %; the window where its slope is least (smallest ``|dz/dmr|``, the first one
  on a tie) is the central region, and the **equivalent straight line** is the
  least-squares line (height on material ratio) through the curve's points inside
  it. Its heights at mr = 0 and 100 % bound the core: ``Sk`` is their difference;
  ``Smr1 = Smr(upper)``, ``Smr2 = Smr(lower)``. The peak area above the core,
  ``A1 = mean(max(z − upper, 0))``, and the valley area below it,
  ``A2 = mean(max(lower − z, 0))``, are turned into triangles of equal area:
  ``Spk = 2 A1 / Smr1``, ``Svk = 2 A2 / (1 − Smr2)`` (0 when there is no peak or
  valley area).
* Volume, in mm³/mm² (= mm; × 1000 gives the customary ml/m²):
  ``Vm(mr) = mean(max(z − Smc(mr), 0))`` (material above the level of ratio mr),
  ``Vv(mr) = mean(max(Smc(mr) − z, 0))`` (void below it);
  ``Vmp = Vm(p)``, ``Vmc = Vm(q) − Vm(p)``, ``Vvc = Vv(p) − Vv(q)``, ``Vvv = Vv(q)``,
  with p = 10 % and q = 80 % by default. ``Vm(mr)`` equals
  ``∫₀^mr (Smc(x) − Smc(mr)) dx`` of the standard exactly for the empirical curve.

References
----------
ISO 25178-2:2021, Geometrical product specifications (GPS) — Surface texture:
Areal — Part 2: Terms, definitions and surface texture parameters (and its 2012
edition).
ISO 13565-2:1996, Surface texture: Profile method — Surfaces having stratified
functional properties — Part 2: Height characterization using the linear
material ratio curve.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numba import njit

from lumiform._checks import check_any_valid
from lumiform.errors import InputError
from lumiform.measure.filters import filter_state
from lumiform.types import HeightMap

__all__ = [
    "ArealParameters",
    "areal_parameters",
    "height_at_material_ratio",
    "material_ratio",
    "material_ratio_curve",
    "material_volume",
    "void_volume",
]

_SECANT_WIDTH = 0.40  # Δmr of the equivalent-line secant (ISO 13565-2, ISO 25178-2)
_SECANT_STEPS = 10000  # the secant slides over a 0.01 % grid of material ratio


@dataclass(frozen=True)
class ArealParameters:
    """ISO 25178-2 areal parameters of one scale-limited surface.

    Heights are relative to the mean of the valid heights. Lengths in mm;
    volumes in mm³/mm² (numerically mm; multiply by 1000 for ml/m²); ratios
    (``sdq``, ``sdr``, ``smr1``, ``smr2``, ``p_mr``, ``q_mr``) are fractions, not %.

    Attributes
    ----------
    sa_mm, sq_mm : float
        Arithmetic mean and root-mean-square height.
    sp_mm, sv_mm, sz_mm : float
        Maximum peak height, maximum pit depth (positive), and their sum.
    ssk, sku : float
        Skewness and kurtosis (NaN when ``sq_mm == 0``).
    sdq : float
        Root-mean-square gradient (dimensionless).
    sdr : float
        Developed interfacial area ratio (dimensionless; × 100 for %).
    sk_mm, spk_mm, svk_mm : float
        Core height, reduced peak height, reduced valley depth.
    smr1, smr2 : float
        Material ratios bounding the core (fractions).
    vmp_mm3_per_mm2, vmc_mm3_per_mm2 : float
        Peak material volume ``Vm(p)`` and core material volume ``Vm(q) − Vm(p)``.
    vvc_mm3_per_mm2, vvv_mm3_per_mm2 : float
        Core void volume ``Vv(p) − Vv(q)`` and pit void volume ``Vv(q)``.
    p_mr, q_mr : float
        The material ratios p and q used for the volumes.
    filter_state : str
        ``"unfiltered"`` or ``"S=… mm"``, ``"L=… mm"``, ``"S=… mm L=… mm"`` from
        the height map's ``meta["filter"]``.
    n_pixels : int
        Valid pixels used for the height, material-ratio and volume parameters.
    n_cells : int
        Grid cells with four valid corners, whose triangulated area gives ``sdr``
        (``sdq`` uses every pair of valid neighbours).
    """

    sa_mm: float
    sq_mm: float
    sp_mm: float
    sv_mm: float
    sz_mm: float
    ssk: float
    sku: float
    sdq: float
    sdr: float
    sk_mm: float
    spk_mm: float
    svk_mm: float
    smr1: float
    smr2: float
    vmp_mm3_per_mm2: float
    vmc_mm3_per_mm2: float
    vvc_mm3_per_mm2: float
    vvv_mm3_per_mm2: float
    p_mr: float
    q_mr: float
    filter_state: str
    n_pixels: int
    n_cells: int

    def as_rows(self) -> list[tuple[str, float, str]]:
        """``(symbol, value, unit)`` for each parameter, in ISO 25178-2 order, for tables."""
        mm, vol, one = "mm", "mm³/mm²", "1"
        return [
            ("Sa", self.sa_mm, mm),
            ("Sq", self.sq_mm, mm),
            ("Sp", self.sp_mm, mm),
            ("Sv", self.sv_mm, mm),
            ("Sz", self.sz_mm, mm),
            ("Ssk", self.ssk, one),
            ("Sku", self.sku, one),
            ("Sdq", self.sdq, one),
            ("Sdr", self.sdr, one),
            ("Sk", self.sk_mm, mm),
            ("Spk", self.spk_mm, mm),
            ("Svk", self.svk_mm, mm),
            ("Smr1", self.smr1, one),
            ("Smr2", self.smr2, one),
            ("Vmp", self.vmp_mm3_per_mm2, vol),
            ("Vmc", self.vmc_mm3_per_mm2, vol),
            ("Vvc", self.vvc_mm3_per_mm2, vol),
            ("Vvv", self.vvv_mm3_per_mm2, vol),
        ]


# --------------------------------------------------------------------------- helpers


def _centred_heights(heightmap: HeightMap) -> tuple[np.ndarray, float]:
    """Valid heights (float64, 1-D) relative to their mean, and the mean."""
    if not isinstance(heightmap, HeightMap):
        raise InputError(
            f"`heightmap` must be a lumiform.types.HeightMap; got {type(heightmap).__name__}."
        )
    check_any_valid(heightmap.mask, "the height map", "areal parameters need at least one")
    values = heightmap.z_mm[heightmap.mask].astype(np.float64)
    mean = float(values.mean())
    return values - mean, mean


@dataclass(frozen=True)
class _Curve:
    """Material ratio curve of sorted heights (module docstring).

    ``height`` holds every valid height, descending; the i-th sits at material ratio
    ``(i + ½)/n``. ``levels`` are the distinct heights (descending) with the ratio
    ``lo`` of their first and ``hi`` of their last sample, and ``at_or_above``,
    the share of the surface at or above each.
    """

    height: np.ndarray
    levels: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    at_or_above: np.ndarray

    @classmethod
    def from_heights(cls, z: np.ndarray) -> _Curve:
        height = np.sort(z)[::-1]
        n = height.size
        first = np.ones(n, dtype=bool)
        first[1:] = height[1:] != height[:-1]
        starts = np.flatnonzero(first)
        ends = np.append(starts[1:], n) - 1
        return cls(height, height[starts], (starts + 0.5) / n, (ends + 0.5) / n, (ends + 1.0) / n)

    @property
    def n(self) -> int:
        return int(self.height.size)

    @property
    def mr(self) -> np.ndarray:
        """Material ratio ``(i + ½)/n`` of each sample of `height`."""
        return (np.arange(self.n) + 0.5) / self.n

    def smc(self, mr: float | np.ndarray) -> np.ndarray:
        """Height at material ratio `mr`: linear between the samples' plotting positions."""
        pos = np.asarray(mr, dtype=np.float64) * self.n - 0.5
        if self.n == 1:
            return np.full(pos.shape, float(self.height[0]))
        i = np.clip(np.floor(pos), 0, self.n - 2).astype(np.intp)
        t = np.clip(pos - i, 0.0, 1.0)
        return np.asarray(self.height[i] + t * (self.height[i + 1] - self.height[i]))

    def smr(self, c: float | np.ndarray) -> np.ndarray:
        """Fraction of the surface at or above `c` (module docstring)."""
        c_arr = np.asarray(c, dtype=np.float64)
        levels = self.levels
        last = levels.size - 1
        # k: the lowest level at or above c (index into the descending levels)
        k = np.clip(last - np.searchsorted(levels[::-1], c_arr, side="left"), 0, last)
        k_next = np.minimum(k + 1, last)
        span = levels[k] - levels[k_next]
        frac = np.divide(levels[k] - c_arr, span, out=np.zeros_like(c_arr), where=span > 0)
        # between two levels: along the curve from the last sample of the upper level
        # to the first of the lower one; on a level: every pixel of it counts
        out = self.hi[k] + frac * (self.lo[k_next] - self.hi[k])
        out = np.where(levels[k] == c_arr, self.at_or_above[k], out)
        out = np.where(c_arr > levels[0], 0.0, out)
        return np.asarray(np.where(c_arr < levels[-1], 1.0, out))

    @cached_property
    def _prefix(self) -> np.ndarray:
        """Running sums of the descending heights, with a leading 0."""
        return np.concatenate([[0.0], np.cumsum(self.height)])

    def excess_above(self, level: float) -> float:
        """``mean(max(z − level, 0))`` from the running sums (no pass over z)."""
        k = int(self.n - np.searchsorted(self.height[::-1], level, side="right"))
        return float((self._prefix[k] - k * level) / self.n)

    def excess_below(self, level: float) -> float:
        """``mean(max(level − z, 0))`` from the running sums."""
        k = int(self.n - np.searchsorted(self.height[::-1], level, side="left"))
        below = self.n - k  # heights strictly below the level
        total = float(self._prefix[-1])
        return float((below * level - (total - self._prefix[k])) / self.n)


def _check_ratio(mr: Any, name: str) -> np.ndarray:
    arr = np.asarray(mr, dtype=np.float64)
    if not np.all(np.isfinite(arr)) or np.any((arr < 0) | (arr > 1)):
        raise InputError(
            f"`{name}` must be a material ratio in [0, 1] (a fraction, not %); got {mr!r}."
        )
    return arr


def _scalar_or_array(arr: np.ndarray) -> float | np.ndarray:
    return float(arr) if arr.ndim == 0 else arr


@dataclass(frozen=True)
class _Hybrid:
    sdq: float
    sdr: float
    n_cells: int


def _check_gradient_grid(shape: tuple[int, int]) -> None:
    if shape[0] < 2 or shape[1] < 2:
        raise InputError(
            f"Sdq and Sdr need height differences along x and y, so a map of at least "
            f"2 × 2 pixels; got {shape[0]} × {shape[1]}."
        )


@njit(cache=True, nogil=True)
def _hybrid_sums(
    z: np.ndarray, dx: float, dy: float
) -> tuple[float, int, float, int, float, int]:  # pragma: no cover - compiled
    """Σ(Δz_x/dx)², pairs; Σ(Δz_y/dy)², pairs; Σ cell area excess / (dx dy), cells.

    One pass; NaN neighbours drop their pair or cell (module docstring).
    """
    H, W = z.shape
    sx = sy = area = 0.0
    nx = ny = nc = 0
    for r in range(H):
        for c in range(W):
            z0 = z[r, c]
            if c + 1 < W:
                g = (z[r, c + 1] - z0) / dx
                if np.isfinite(g):
                    sx += g * g
                    nx += 1
            if r + 1 < H:
                g = (z0 - z[r + 1, c]) / dy
                if np.isfinite(g):
                    sy += g * g
                    ny += 1
            if r + 1 < H and c + 1 < W:
                top = (z[r, c + 1] - z0) / dx
                bottom = (z[r + 1, c + 1] - z[r + 1, c]) / dx
                left = (z0 - z[r + 1, c]) / dy
                right = (z[r, c + 1] - z[r + 1, c + 1]) / dy
                ex = (top * top, bottom * bottom)
                ey = (left * left, right * right)
                cell = 0.0
                for i in range(2):
                    for j in range(2):
                        q = ex[i] + ey[j]
                        # sqrt(1 + q) − 1 as q / (sqrt(1 + q) + 1): no cancellation
                        cell += q / (np.sqrt(1.0 + q) + 1.0)
                if np.isfinite(cell):
                    area += 0.25 * cell
                    nc += 1
    return sx, nx, sy, ny, area, nc


def _hybrid(heightmap: HeightMap) -> _Hybrid:
    """Sdq (two-point differences) and Sdr (ISO 25178-2:2021 Eq. D.15 triangulation)."""
    _check_gradient_grid(heightmap.shape)
    z = np.ascontiguousarray(heightmap.z_mm, dtype=np.float64)
    dx, dy = heightmap.pixel_size_mm
    sx, nx, sy, ny, area, n_cells = _hybrid_sums(z, float(dx), float(dy))
    if nx == 0 or ny == 0:
        raise InputError(
            "no pair of valid neighbouring pixels along "
            f"{'x' if nx == 0 else 'y'}, so Sdq and Sdr cannot be computed; the "
            "valid region is too thin or too fragmented."
        )
    if n_cells == 0:
        raise InputError(
            "no grid cell has four valid corners, so Sdr cannot be computed; the valid "
            "region is too thin or too fragmented."
        )
    return _Hybrid(sdq=float(np.sqrt(sx / nx + sy / ny)), sdr=area / n_cells, n_cells=n_cells)


# --------------------------------------------------------------------------- public


def material_ratio_curve(heightmap: HeightMap, /) -> tuple[np.ndarray, np.ndarray]:
    """The areal material ratio (Abbott–Firestone) curve of the valid pixels.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface.

    Returns
    -------
    mr : numpy.ndarray, shape (n,)
        Material ratio (fraction, ascending) ``(i + ½)/n`` of each valid pixel.
    height_mm : numpy.ndarray, shape (n,)
        The valid heights relative to the mean plane, descending.

    Raises
    ------
    InputError
        The map has no valid pixels.

    Examples
    --------
    >>> import numpy as np
    >>> mr, h = material_ratio_curve(HeightMap(np.array([[0.0, 1.0], [2.0, 3.0]]), (1.0, 1.0)))
    >>> mr.tolist(), h.tolist()
    ([0.125, 0.375, 0.625, 0.875], [1.5, 0.5, -0.5, -1.5])
    """
    z, _ = _centred_heights(heightmap)
    curve = _Curve.from_heights(z)
    return curve.mr, curve.height.copy()


def material_ratio(heightmap: HeightMap, /, c_mm: Any) -> float | np.ndarray:
    """Areal material ratio ``Smr(c)``: fraction of the surface at or above height `c_mm`.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface.
    c_mm : float or array_like
        Height(s) in mm relative to the mean plane (mean of the valid heights).

    Returns
    -------
    float or numpy.ndarray
        Material ratio as a fraction in [0, 1], the shape of `c_mm`.

    Raises
    ------
    InputError
        The map has no valid pixels, or `c_mm` is not finite.

    Notes
    -----
    The inverse of the interpolated material ratio curve (module docstring), so
    ``material_ratio(hm, height_at_material_ratio(hm, mr)) == mr`` inside the curve.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.sin(2 * np.pi * np.arange(1000) * 7 / 1000)[None, :]
    >>> round(material_ratio(HeightMap(z, (1.0, 1.0)), 0.5), 3)  # arccos(0.5)/π
    0.333
    """
    z, _ = _centred_heights(heightmap)
    c = np.asarray(c_mm, dtype=np.float64)
    if not np.all(np.isfinite(c)):
        raise InputError(f"`c_mm` must be finite; got {c_mm!r}.")
    return _scalar_or_array(_Curve.from_heights(z).smr(c))


def height_at_material_ratio(heightmap: HeightMap, /, mr: Any) -> float | np.ndarray:
    """Inverse areal material ratio ``Smc(mr)``: the height at material ratio `mr`.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface.
    mr : float or array_like
        Material ratio(s) as fractions in [0, 1].

    Returns
    -------
    float or numpy.ndarray
        Height(s) in mm relative to the mean plane; ``Smc(0) = Sp``, ``Smc(1) = −Sv``.

    Raises
    ------
    InputError
        The map has no valid pixels, or `mr` is outside [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> z = np.sin(2 * np.pi * np.arange(1000) * 7 / 1000)[None, :]
    >>> round(height_at_material_ratio(HeightMap(z, (1.0, 1.0)), 0.25), 4)  # cos(π/4)
    0.7071
    """
    ratio = _check_ratio(mr, "mr")
    z, _ = _centred_heights(heightmap)
    return _scalar_or_array(_Curve.from_heights(z).smc(ratio))


def material_volume(heightmap: HeightMap, /, mr: float) -> float:
    """Material volume ``Vm(mr)`` in mm³/mm²: material above the height ``Smc(mr)``.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface.
    mr : float
        Material ratio (fraction in [0, 1]).

    Returns
    -------
    float
        ``mean(max(z − Smc(mr), 0))`` over the valid pixels, in mm³ per mm² of area.

    Examples
    --------
    >>> import numpy as np
    >>> material_volume(HeightMap(np.array([[0.0, 2.0]]), (1.0, 1.0)), 1.0)
    1.0
    """
    ratio = float(_check_ratio(mr, "mr"))
    z, _ = _centred_heights(heightmap)
    level = float(_Curve.from_heights(z).smc(ratio))
    return float(np.mean(np.maximum(z - level, 0.0)))


def void_volume(heightmap: HeightMap, /, mr: float) -> float:
    """Void volume ``Vv(mr)`` in mm³/mm²: space below the height ``Smc(mr)``.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface.
    mr : float
        Material ratio (fraction in [0, 1]).

    Returns
    -------
    float
        ``mean(max(Smc(mr) − z, 0))`` over the valid pixels, in mm³ per mm² of area.

    Examples
    --------
    >>> import numpy as np
    >>> void_volume(HeightMap(np.array([[0.0, 2.0]]), (1.0, 1.0)), 0.0)
    1.0
    """
    ratio = float(_check_ratio(mr, "mr"))
    z, _ = _centred_heights(heightmap)
    level = float(_Curve.from_heights(z).smc(ratio))
    return float(np.mean(np.maximum(level - z, 0.0)))


@dataclass(frozen=True)
class _Functional:
    sk: float
    spk: float
    svk: float
    smr1: float
    smr2: float
    upper: float
    lower: float
    window_start: float


def _functional(z: np.ndarray, curve: _Curve) -> _Functional:
    """Sk, Spk, Svk, Smr1, Smr2: least-squares line in the 40 % window of least secant slope."""
    grid = np.linspace(0.0, 1.0, _SECANT_STEPS + 1)
    h = curve.smc(grid)
    width = round(_SECANT_WIDTH * _SECANT_STEPS)
    slopes = (h[width:] - h[:-width]) / _SECANT_WIDTH  # ≤ 0: the curve descends
    steep = np.abs(slopes)
    # the first window of least slope; slopes equal up to rounding count as a tie
    least = float(steep.min())
    start = int(np.flatnonzero(steep <= least + 1e-9 * max(float(steep.max()), 1e-300))[0])
    mr0 = float(grid[start])
    n = curve.n
    first = max(int(np.ceil(mr0 * n - 0.5)), 0)  # samples with mr in [mr0, mr0 + 0.4]
    last = min(int(np.floor((mr0 + _SECANT_WIDTH) * n - 0.5)), n - 1)
    if last - first < 1:  # fewer than two points in the window: fall back on the secant
        slope, upper = float(slopes[start]), float(h[start] - slopes[start] * mr0)
    else:
        mr = (np.arange(first, last + 1) + 0.5) / n
        ht = curve.height[first : last + 1]
        mr_c = mr - mr.mean()
        # heights relative to the window's first point: a flat window gives exact zeros,
        # so its line lies exactly on the plateau and Smr counts the plateau whole
        rel = ht - ht[0]
        slope = float(np.dot(mr_c, rel) / np.dot(mr_c, mr_c))
        upper = float(ht[0] + (rel.mean() - slope * mr.mean()))  # the line at mr = 0
    lower = upper + slope  # … and at mr = 1
    smr1 = float(curve.smr(upper))
    smr2 = float(curve.smr(lower))
    peak_area = curve.excess_above(upper)
    valley_area = curve.excess_below(lower)
    spk = 2.0 * peak_area / smr1 if smr1 > 0 and peak_area > 0 else 0.0
    svk = 2.0 * valley_area / (1.0 - smr2) if smr2 < 1 and valley_area > 0 else 0.0
    return _Functional(
        sk=upper - lower,
        spk=spk,
        svk=svk,
        smr1=smr1,
        smr2=smr2,
        upper=upper,
        lower=lower,
        window_start=mr0,
    )


def areal_parameters(
    heightmap: HeightMap, /, *, p_mr: float = 0.10, q_mr: float = 0.80
) -> ArealParameters:
    """ISO 25178-2 areal parameters of a (leveled, filtered) height map.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface; NaN pixels never enter a statistic.
    p_mr, q_mr : float
        Material ratios of the volume parameters (fractions; ISO defaults 10 %, 80 %),
        ``0 <= p_mr < q_mr <= 1``.

    Returns
    -------
    ArealParameters
        Every parameter, the filter state from ``meta["filter"]`` and the pixel counts.

    Raises
    ------
    InputError
        No valid pixel; no pair of valid neighbours along x or along y, or no cell with
        four valid corners (Sdq, Sdr); `p_mr`, `q_mr` out of order or outside [0, 1].

    Notes
    -----
    Heights relative to the mean of the valid heights; definitions, the gradient
    stencil, the triangulation and the Sk construction are in the module docstring.

    References
    ----------
    ISO 25178-2:2021 (§4 and Annexes B, D); ISO 13565-2:1996 §4.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(1000) * 0.002
    >>> z = np.tile(0.001 * np.sin(2 * np.pi * x * 7 / 2.0), (20, 1))  # A = 1 µm
    >>> par = areal_parameters(HeightMap(z, (0.002, 0.002)))
    >>> round(par.sq_mm * 2**0.5, 6), round(par.sku, 6), par.filter_state
    (0.001, 1.5, 'unfiltered')
    """
    p = float(_check_ratio(p_mr, "p_mr"))
    q = float(_check_ratio(q_mr, "q_mr"))
    if not p < q:
        raise InputError(f"`p_mr` must be smaller than `q_mr`; got p_mr={p_mr!r}, q_mr={q_mr!r}.")
    z, _ = _centred_heights(heightmap)
    hybrid = _hybrid(heightmap)

    z2 = z * z
    sq = float(np.sqrt(np.mean(z2)))
    if sq > 0:
        ssk = float(np.dot(z2, z) / z.size / sq**3)
        sku = float(np.dot(z2, z2) / z.size / sq**4)
    else:
        ssk = sku = float("nan")
    sp, sv = float(z.max()), float(-z.min())

    curve = _Curve.from_heights(z)
    fn = _functional(z, curve)
    level_p, level_q = (float(v) for v in curve.smc(np.array([p, q])))
    vm_p, vm_q = curve.excess_above(level_p), curve.excess_above(level_q)
    vv_p, vv_q = curve.excess_below(level_p), curve.excess_below(level_q)

    return ArealParameters(
        sa_mm=curve.excess_above(0.0) + curve.excess_below(0.0),
        sq_mm=sq,
        sp_mm=sp,
        sv_mm=sv,
        sz_mm=sp + sv,
        ssk=ssk,
        sku=sku,
        sdq=hybrid.sdq,
        sdr=hybrid.sdr,
        sk_mm=fn.sk,
        spk_mm=fn.spk,
        svk_mm=fn.svk,
        smr1=fn.smr1,
        smr2=fn.smr2,
        vmp_mm3_per_mm2=vm_p,
        vmc_mm3_per_mm2=vm_q - vm_p,
        vvc_mm3_per_mm2=vv_p - vv_q,
        vvv_mm3_per_mm2=vv_q,
        p_mr=p,
        q_mr=q,
        filter_state=filter_state(heightmap),
        n_pixels=int(z.size),
        n_cells=hybrid.n_cells,
    )
