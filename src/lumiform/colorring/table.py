"""Calibrated lookup table of the colour ring light and its per-pixel inversion.

The fast path of :mod:`lumiform.colorring` (issue 8). The ring-integrated
forward model ``G_c(ρ, h, θ)`` of :func:`lumiform.colorring.forward_model` is
tabulated once per calibrated rig on a uniform grid of radius ``ρ``, height
``h`` and signed radial tilt ``θ``. A pixel is then inverted for its tilt at a
*given* height (a prior, from the height map of a previous pass): the table is
interpolated bilinearly in ``(ρ, h)``, searched over ``θ`` (a 2° coarse pass
on every fourth node, then the 0.5° nodes around the best ones, per sign)
and refined by a parabola through the three best nodes. With the height
given, the per-pixel problem is one unknown from three channels, well
conditioned where the joint ``(h, θ)`` solve is not (see
:func:`lumiform.colorring.conditioning`); the height itself comes from the
tilt field (:func:`lumiform.colorring.height_from_tilt`), and two passes make
the prior consistent with it (:mod:`lumiform.colorring.reconstruct`).

The inversion is a compiled loop (numba, no fastmath), about 90 table
curves of 3 channels per pixel: median 1.6 s for 786 432 pixels (1024 × 768)
on one core of the shared machine (load ~3).

References
----------
.. [1] Wu, F.; Li, S.; Zhang, X.; Zeng, W. A single image 3D reconstruction
   method based on a novel monocular vision system. Sensors 2020, 20, 7045.
   https://doi.org/10.3390/s20247045
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numba
import numpy as np

from lumiform._checks import check_positive
from lumiform.colorring.model import ColorRingRig, _arrays, _ring_model
from lumiform.errors import InputError

__all__ = ["RingTable", "build_ring_table", "invert_table"]

_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True, eq=False)
class RingTable:
    """The ring model tabulated on a uniform ``(ρ, h, θ)`` grid, at unit gains.

    Attributes
    ----------
    rig : ColorRingRig
        The rig tabulated (its gains divide the image before the lookup).
    rho_step_mm, height_start_mm, height_step_mm, tilt_start, tilt_step : float
        Grid: ``ρ_i = i · rho_step_mm`` (from the axis), ``h_j = height_start_mm
        + j · height_step_mm``, ``θ_k = tilt_start + k · tilt_step`` (radians).
    values : numpy.ndarray, shape (NR, NH, NT, 3)
        ``G_c / g_c`` at the nodes.
    """

    rig: ColorRingRig
    rho_step_mm: float
    height_start_mm: float
    height_step_mm: float
    tilt_start: float
    tilt_step: float
    values: np.ndarray

    @property
    def rho_max_mm(self) -> float:
        """Largest tabulated radius."""
        return (self.values.shape[0] - 1) * self.rho_step_mm

    @property
    def height_range_mm(self) -> tuple[float, float]:
        """Smallest and largest tabulated height."""
        top = self.height_start_mm + (self.values.shape[1] - 1) * self.height_step_mm
        return (self.height_start_mm, top)

    @property
    def tilt_range(self) -> tuple[float, float]:
        """Smallest and largest tabulated tilt (radians)."""
        return (self.tilt_start, self.tilt_start + (self.values.shape[2] - 1) * self.tilt_step)


@lru_cache(maxsize=8)
def _cached(
    rig: ColorRingRig,
    n_rho: int,
    rho_step: float,
    h_lo: float,
    n_h: int,
    h_step: float,
    t_lo: float,
    n_t: int,
    t_step: float,
) -> np.ndarray:
    rho = np.arange(n_rho) * rho_step
    h = h_lo + np.arange(n_h) * h_step
    t = t_lo + np.arange(n_t) * t_step
    _, _, gains = _arrays(rig)
    out = np.empty((n_rho, n_h, n_t, 3))
    tt = np.broadcast_to(t, (n_h, n_t))
    hh = np.broadcast_to(h[:, None], (n_h, n_t))
    for i, r in enumerate(rho):  # one radius at a time keeps the temporaries small
        out[i] = _ring_model(hh, tt, np.full((n_h, n_t), r), rig) / gains
    out.setflags(write=False)
    return out


def build_ring_table(
    rig: ColorRingRig,
    /,
    *,
    rho_max_mm: float,
    height_range_mm: tuple[float, float] = (-10.0, 15.0),
    rho_step_mm: float = 0.25,
    height_step_mm: float = 1.0,
    tilt_range_deg: tuple[float, float] = (-60.0, 86.0),
    tilt_step_deg: float = 0.5,
) -> RingTable:
    """Tabulate the ring model of a calibrated rig (cached per rig and grid).

    Parameters
    ----------
    rig : ColorRingRig
        Calibrated geometry and gains.
    rho_max_mm : float
        Largest pixel radius to cover (the field's corner); must stay inside
        the innermost ring.
    height_range_mm : tuple of float
        Heights covered; a prior outside is clamped to the range.
    rho_step_mm, height_step_mm, tilt_step_deg : float
        Node spacing. The defaults interpolate the model to < 2e-4 of the gain
        (0.25 mm, 1 mm, 0.5°; measured against :func:`forward_model`).
    tilt_range_deg : tuple of float
        Tilts searched (degrees, signed: positive leans away from the axis).

    Returns
    -------
    RingTable

    Examples
    --------
    >>> table = build_ring_table(ColorRingRig(), rho_max_mm=2.0, height_range_mm=(0.0, 2.0))
    >>> table.values.shape
    (10, 3, 293, 3)
    """
    if not isinstance(rig, ColorRingRig):
        raise InputError(f"`rig` must be a ColorRingRig; got {rig!r}.")
    r_max = check_positive(rho_max_mm, "rho_max_mm")
    if r_max >= min(rig.ring_radius_mm):
        raise InputError(
            f"`rho_max_mm` ({r_max:.3g}) reaches the innermost ring "
            f"({min(rig.ring_radius_mm)} mm); crop the field of view."
        )
    dr = check_positive(rho_step_mm, "rho_step_mm")
    dh = check_positive(height_step_mm, "height_step_mm")
    dt = np.radians(check_positive(tilt_step_deg, "tilt_step_deg"))
    h_lo, h_hi = (float(v) for v in height_range_mm)
    t_lo, t_hi = (np.radians(float(v)) for v in tilt_range_deg)
    if not (h_lo < h_hi and -np.pi / 2 < t_lo < t_hi < np.pi / 2):
        raise InputError(
            f"`height_range_mm` {height_range_mm} and `tilt_range_deg` {tilt_range_deg} "
            "must be increasing pairs, tilts inside (-90°, 90°)."
        )
    n_rho = int(np.ceil(r_max / dr)) + 2
    n_h = int(np.ceil((h_hi - h_lo) / dh)) + 1
    n_t = int(np.floor((t_hi - t_lo) / dt + 1e-9)) + 1
    # the table is at unit gains and before the crosstalk: one per geometry (a gain
    # re-fitted on the base plane, issue 18, must not rebuild it)
    geometry = replace(rig, gains=(1.0, 1.0, 1.0), crosstalk=_IDENTITY)
    values = _cached(geometry, n_rho, dr, h_lo, n_h, dh, float(t_lo), n_t, float(dt))
    return RingTable(rig, dr, h_lo, dh, float(t_lo), float(dt), values)


@numba.njit(cache=True, nogil=True)
def _curve_cost(values, ir, wr, ih, wh, k, o0, o1, o2):  # pragma: no cover - compiled
    e = 0.0
    for c in range(3):
        v = (1.0 - wr) * (
            (1.0 - wh) * values[ir, ih, k, c] + wh * values[ir, ih + 1, k, c]
        ) + wr * ((1.0 - wh) * values[ir + 1, ih, k, c] + wh * values[ir + 1, ih + 1, k, c])
        o = o0 if c == 0 else (o1 if c == 1 else o2)
        e += (v - o) * (v - o)
    return e


@numba.njit(cache=True, nogil=True)
def _invert_kernel(
    obs, rho, height, values, dr, h0, dh, t0, dt, k_split
):  # pragma: no cover - compiled
    n = obs.shape[0]
    n_r, n_h, n_t = values.shape[0], values.shape[1], values.shape[2]
    tilt = np.empty(n)
    cost = np.empty(n)
    other = np.empty(n)
    for p in range(n):
        pr = rho[p] / dr
        ir = min(max(int(pr), 0), n_r - 2)
        wr = min(max(pr - ir, 0.0), 1.0)
        ph = (height[p] - h0) / dh
        ih = min(max(int(np.floor(ph)), 0), n_h - 2)
        wh = min(max(ph - ih, 0.0), 1.0)
        o0, o1, o2 = obs[p, 0], obs[p, 1], obs[p, 2]
        # coarse pass on every 4th node, best per sign (k < k_split: θ <= 0)
        best = np.empty(2)
        kbest = np.empty(2, dtype=np.int64)
        best[0] = np.inf
        best[1] = np.inf
        kbest[0] = 0
        kbest[1] = n_t - 1
        for k in range(0, n_t, 4):
            e = _curve_cost(values, ir, wr, ih, wh, k, o0, o1, o2)
            s = 0 if k < k_split else 1
            if e < best[s]:
                best[s] = e
                kbest[s] = k
        # fine pass around each sign's coarse best, within that sign's half
        for s in range(2):
            lo = k_split if s == 1 else 0
            hi = n_t - 1 if s == 1 else k_split - 1
            kc = kbest[s]
            for k in range(max(kc - 4, lo), min(kc + 4, hi) + 1):
                e = _curve_cost(values, ir, wr, ih, wh, k, o0, o1, o2)
                if e < best[s]:
                    best[s] = e
                    kbest[s] = k
        s = 0 if best[0] <= best[1] else 1
        k = kbest[s]
        other[p] = best[1 - s]
        # parabola through the best node and its neighbours
        if 0 < k < n_t - 1:
            em = _curve_cost(values, ir, wr, ih, wh, k - 1, o0, o1, o2)
            ep = _curve_cost(values, ir, wr, ih, wh, k + 1, o0, o1, o2)
            den = em - 2.0 * best[s] + ep
            off = 0.0
            if den > 0:
                off = 0.5 * (em - ep) / den
                off = min(max(off, -1.0), 1.0)
            tilt[p] = t0 + (k + off) * dt
            cost[p] = max(best[s] - 0.25 * (em - ep) * off, 0.0)
        else:
            tilt[p] = t0 + k * dt
            cost[p] = best[s]
    return tilt, cost, other


def invert_table(
    obs: np.ndarray, rho_mm: np.ndarray, height_mm: np.ndarray, /, *, table: RingTable
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best tilt per pixel at the given heights.

    Parameters
    ----------
    obs : numpy.ndarray, shape (N, 3)
        Unmixed channel values divided by the rig's gains.
    rho_mm, height_mm : numpy.ndarray, shape (N,)
        Pixel radius and height prior (clamped to the table's range).
    table : RingTable
        The tabulated rig.

    Returns
    -------
    tilt : numpy.ndarray, shape (N,)
        Signed radial tilt (radians).
    cost : numpy.ndarray, shape (N,)
        Sum of squared misfits at the tilt (unit-gain units).
    cost_other_sign : numpy.ndarray, shape (N,)
        Best cost among tilts of the other sign (near the axis a full ring
        lights ``θ`` and ``−θ`` almost alike).

    Examples
    --------
    >>> from lumiform.colorring import forward_model
    >>> rig = ColorRingRig()
    >>> table = build_ring_table(rig, rho_max_mm=6.0, height_range_mm=(0.0, 4.0))
    >>> g = forward_model(2.0, 0.3, 5.0, rig=rig)[None, :]
    >>> t, c, _ = invert_table(g, np.array([5.0]), np.array([2.0]), table=table)
    >>> round(float(t[0]), 4)
    0.3
    """
    obs = np.ascontiguousarray(obs, dtype=np.float64)
    rho = np.ascontiguousarray(rho_mm, dtype=np.float64)
    h = np.ascontiguousarray(height_mm, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != 3 or rho.shape != (obs.shape[0],) or h.shape != rho.shape:
        raise InputError(
            f"`obs` must be (N, 3) with `rho_mm` and `height_mm` (N,); got {obs.shape}, "
            f"{rho.shape}, {h.shape}."
        )
    if rho.size and float(rho.max()) > table.rho_max_mm:
        raise InputError(
            f"a pixel lies {float(rho.max()):.3g} mm from the axis, beyond the table "
            f"({table.rho_max_mm:.3g} mm); build the table for this field of view."
        )
    k_split = int(np.ceil(-table.tilt_start / table.tilt_step - 1e-9))
    k_split = min(max(k_split, 1), table.values.shape[2] - 1)
    return _invert_kernel(
        obs,
        rho,
        h,
        table.values,
        table.rho_step_mm,
        table.height_start_mm,
        table.height_step_mm,
        table.tilt_start,
        table.tilt_step,
        k_split,
    )
