"""Hidden steps of near-light photometric stereo: plateaus lifted by their cast shadows.

An orthographic camera never sees a vertical wall, so the normals of a block
say nothing of its height and integration leaves its top at the height of the
base around it. Its cast shadows do say it: a near ring's segments throw soft
shadows (a penumbra where some of a segment's LEDs are hidden) whose reach
grows with the step. This module finds the candidate regions — connected,
bounded by albedo edges, off the image border — and, where their
surroundings hold shadows the integrated surface does not explain, the offset
δ of each region that makes the per-emitter visibility over the lifted
heights explain the images best (least squares over the pixels the shadows
can reach). Used by :func:`lumiform.photometric.nearlight.solve_near`.

References
----------
.. [1] J. R. Kender, E. M. Smith, "Shape from darkness: deriving surface
   information from dynamic shadows", Proc. ICCV 1987, 539–546.
.. [2] Y. Quéau, B. Durix, T. Wu, D. Cremers, F. Lauze and J.-D. Durou,
   "LED-based photometric stereo: modeling, calibration and numerical
   solution", J. Math. Imaging Vis. 60, 313–340, 2018.
   https://doi.org/10.1007/s10851-017-0761-1
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage, optimize

from lumiform import _horizon
from lumiform.photometric import _near_kernels
from lumiform.photometric._near_steps import (
    _SHADOW_DIRECTIONS,
    _downsample,
    _Grid,
    _lit_cells,
    _normals,
    _shadow_pass,
    _table_pass,
    coarse_grid,
    coarse_normals,
    shadow_factor,
)
from lumiform.photometric.lightmodel import EmitterSet, LightField

__all__ = ["PlateauOffset", "albedo_regions", "find_plateaus"]


@dataclass(frozen=True)
class PlateauOffset:
    """A region lifted (or tested) by its cast shadows; see :func:`solve_near`.

    Attributes
    ----------
    pixels : int
        Size of the region (connected, bounded by albedo edges).
    offset_mm : float
        Height added to the region's integrated surface.
    sigma_mm : float
        Standard deviation of the offset from the residual's curvature.
    applied : bool
        The offset exceeded ``min_step_mm`` and its shadows explained the
        images better than the integrated surface; otherwise the region was
        left as integrated (``offset_mm`` is then what the test found).
    """

    pixels: int
    offset_mm: float
    sigma_mm: float
    applied: bool


#: Neighbours whose log-albedo differs by more than this are on an albedo edge.
ALBEDO_EDGE = 0.2

#: A lifted plateau is searched again within this many mm of its height.
REFINE_MM = 2.0

#: Step of the first scan over a region's possible lifts, in mm.
SCAN_MM = 3.0

#: The plateau search follows every this-many-th emitter of each light (its
#: fractions are ratios within one light, so any spread subset will do).
PLATEAU_EMITTER_STRIDE = 3

#: Cells of the plateau search: a wall's position is quantised to a cell, and its
#: shadow's length with it (0.4 mm cells put the 20 mm cube ~1 % high).
PLATEAU_CELL_MM = 0.2

#: A region's surroundings hold unexplained shadows when their mean squared
#: residual exceeds this many times the image's median.
UNEXPLAINED = 4.0


def albedo_regions(
    albedo: np.ndarray, valid: np.ndarray, *, min_pixels: int
) -> tuple[np.ndarray, list[int]]:
    """Regions between albedo edges; returns (labels, candidate labels off the border).

    Pixels on an edge (either side of a pair of 4-neighbours whose ``ln ρ``
    differ by more than :data:`ALBEDO_EDGE` after a 3×3 median) and invalid
    pixels belong to no region.
    """
    log_rho = np.where(valid & (albedo > 0), np.log(np.where(albedo > 0, albedo, 1.0)), -50.0)
    log_rho = ndimage.median_filter(log_rho, size=3)
    edge = ~valid.copy()
    horizontal = np.abs(np.diff(log_rho, axis=1)) > ALBEDO_EDGE
    vertical = np.abs(np.diff(log_rho, axis=0)) > ALBEDO_EDGE
    edge[:, :-1] |= horizontal
    edge[:, 1:] |= horizontal
    edge[:-1, :] |= vertical
    edge[1:, :] |= vertical
    labels, count = ndimage.label(~edge)
    if count == 0:
        return labels, []
    sizes = ndimage.sum_labels(np.ones_like(labels), labels, np.arange(1, count + 1))
    border = set(np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])))
    return labels, [
        i for i in range(1, count + 1) if sizes[i - 1] >= min_pixels and i not in border
    ]


def _dimmest(images: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Per cell, the light most below what the others predict under the linear model, (N,).

    For every light k, ``m`` is solved from the other lights (least squares)
    and ``f_k = I_k / (V_k·m)``; the light with the smallest ``f_k`` is the one
    a shadow may dim.
    """
    N, K = images.shape
    fractions = np.full((N, K), np.inf)
    for k in range(K):
        predicted = _predict(images, V, np.ones((N, K)), k)
        good = predicted > 0
        fractions[good, k] = images[good, k] / predicted[good]
    return np.argmin(fractions, axis=1)


def _predict(images: np.ndarray, V: np.ndarray, gains: np.ndarray, k: Any) -> np.ndarray:
    """Light k (a scalar or one index per cell) predicted from the others: ``V_k·m``, (N,).

    ``m`` is the least-squares solution of ``I_j = g_j V_j·m`` over the other
    lights j; NaN where that system is singular.
    """
    N, K = images.shape
    k = np.broadcast_to(np.asarray(k), (N,))
    weight = np.where(np.arange(K)[None, :] == k[:, None], 0.0, 1.0)
    A = V * gains[..., None]
    lhs = np.einsum("nk,nki,nkj->nij", weight, A, A)
    rhs = np.einsum("nk,nki,nk->ni", weight, A, images)
    det = np.linalg.det(lhs)
    ok = np.abs(det) > 1e-12 * np.abs(np.einsum("nii->n", lhs)) ** 3
    lhs[~ok] = np.eye(3)
    m = np.linalg.solve(lhs, rhs[..., None])[..., 0]
    own = np.take_along_axis(V, k[:, None, None].repeat(3, axis=2), axis=1)[:, 0, :]
    return np.where(ok, np.einsum("ni,ni->n", own, m), np.nan)


def lift_weights(core: np.ndarray, region: np.ndarray) -> np.ndarray:
    """How much of a plateau's lift each pixel takes: 1 on its core, ½ on the ring around it.

    The core is a region between albedo edges grown by one pixel; the next
    ring holds the pixels the wall cuts (half top, half base on average).
    """
    grown = ndimage.binary_dilation(core)
    return np.where(core, 1.0, np.where(grown & region, 0.5, 0.0))


def find_plateaus(
    work: np.ndarray,
    z: np.ndarray,
    region: np.ndarray,
    grid: _Grid,
    field: LightField,
    *,
    min_step_mm: float,
    shadow_tol: float,
    known: list[tuple[np.ndarray, float]] | None = None,
) -> tuple[tuple[PlateauOffset, ...], list[tuple[np.ndarray, float]]]:
    """Test every candidate region for a hidden step; return the records and the lifts.

    A lift is ``(weights, offset_mm)``: ``z + offset_mm · weights`` (see
    :func:`lift_weights`). On cells of
    :func:`~lumiform.photometric._near_steps.shadow_factor` pixels, the light
    each cell's images say is dimmed most (:func:`_dimmest`) is predicted from
    the others with every emitter's visibility over the heights with the region
    lifted by δ (block means, so a cell the wall cuts is lifted in part); δ
    minimises the squared misfit over the cells the region's shadows can reach
    (a scan in steps of :data:`SCAN_MM`, then Brent's bounded search).

    With `known` (lifts already applied to `z`), only those regions are
    searched again, within ±:data:`REFINE_MM`: once a step is lifted the shadow
    passes stop bending the surface around it, so this search sees the
    surroundings as they are.
    """
    K, H, W = work.shape
    m, _res, _drop = _table_pass(work, z, region, grid, field, shadow_tol)
    n, _rho, good = _normals(m)
    m, _res, _gains = _shadow_pass(work, z, n, good, region, grid, field, shadow_tol)
    n, rho, good = _normals(m)
    if known:
        weights_list = [weights for weights, _offset in known]
    else:
        labels, candidates = albedo_regions(rho, good & region, min_pixels=max(64, H * W // 500))
        weights_list = [
            lift_weights(ndimage.binary_dilation(labels == label) & region, region)
            for label in candidates
        ]
    if not weights_list:
        return (), []
    factor = shadow_factor(grid, (H, W), PLATEAU_CELL_MM)
    cgrid = coarse_grid(grid, factor)
    zc = _downsample(z[None], factor)[0]
    h, w = zc.shape
    nc = coarse_normals(np.where(good[..., None], n, (0.0, 0.0, 1.0)), factor)
    usable = _downsample((good & region)[None].astype(np.float64), factor)[0] == 1.0
    xs = cgrid.x0 + cgrid.dx * np.arange(w)
    ys = cgrid.y0 - cgrid.dy * np.arange(h)
    X, Y = np.meshgrid(xs, ys)
    V = field.at(np.stack([X.ravel(), Y.ravel(), zc.ravel()], axis=1)).reshape(h, w, K, 3)
    images_c = np.moveaxis(_downsample(work, factor), 0, -1)  # (h, w, K)
    light = _dimmest(images_c.reshape(-1, K), V.reshape(-1, K, 3)).reshape(h, w)
    emitters = _every(field.emitters, PLATEAU_EMITTER_STRIDE)
    top = float(np.min(np.where(emitters.weights > 0, emitters.positions_mm[..., 2], np.inf)))

    sample = usable.copy()  # every fourth cell each way is enough for the noise level
    sample[np.arange(h) % 4 != 0, :] = False
    sample[:, np.arange(w) % 4 != 0] = False
    noise = float(np.median(_misfit_at(zc, nc, sample, cgrid, emitters, images_c, V, light)))
    records: list[PlateauOffset] = []
    lifts: list[tuple[np.ndarray, float]] = []
    for weights in weights_list:
        core = weights == 1.0
        lift_c = _downsample(weights[None], factor)[0]
        inside = lift_c > 0.5
        highest = float(np.max(z[core]))
        reach_mm = 1.5 * max(0.6 * top - highest, 1.0)
        distance_mm = ndimage.distance_transform_edt(~inside) * min(cgrid.dx, cgrid.dy)
        outside = usable & (lift_c == 0.0)
        near = outside & (distance_mm <= 0.25 * reach_mm)
        if not known and (
            not near.any()
            or float(np.mean(_misfit_at(zc, nc, near, cgrid, emitters, images_c, V, light)))
            < UNEXPLAINED * max(noise, 1e-6)
        ):
            continue  # no shadow around it that the integrated surface leaves unexplained
        scored = outside & (distance_mm <= reach_mm)
        energy = _lift_energy(zc, nc, lift_c, scored, cgrid, emitters, images_c, V, light)

        if known:
            bracket = (-REFINE_MM, REFINE_MM)
        else:
            lo = float(np.min(zc[outside])) - float(np.min(zc[inside]))
            deltas = np.arange(lo, 0.6 * top - highest, SCAN_MM)
            if deltas.size < 2:
                continue
            scan = [energy(float(d)) for d in deltas]
            best = int(np.argmin(scan))
            bracket = (
                float(deltas[max(best - 1, 0)]),
                float(deltas[min(best + 1, deltas.size - 1)]),
            )
        found = optimize.minimize_scalar(
            energy, bounds=bracket, method="bounded", options={"xatol": 0.01}
        )
        delta, e_best = float(found.x), float(found.fun)
        step = 0.25
        curvature = (energy(delta - step) - 2 * e_best + energy(delta + step)) / step**2
        per_cell = e_best / max(int(scored.sum()) - 1, 1)
        sigma = float(np.sqrt(2 * per_cell / curvature)) if curvature > 0 else float("inf")
        applied = bool(known) or (
            abs(delta) > min_step_mm and energy(0.0) - e_best > 25 * per_cell
        )
        records.append(PlateauOffset(int(core.sum()), delta, sigma, bool(applied)))
        if applied:
            lifts.append((weights, delta))
    return tuple(records), lifts


def _misfit_at(
    zc: np.ndarray,
    nc: np.ndarray,
    cells: np.ndarray,
    cgrid: _Grid,
    emitters: Any,
    images_c: np.ndarray,
    V: np.ndarray,
    light: np.ndarray,
) -> np.ndarray:
    """Squared relative misfit of each cell's dimmest light under the surface `zc`."""
    lit = np.moveaxis(_lit_cells(zc, nc, cells, cgrid, emitters), 0, -1)[cells]
    return _misfit(lit, images_c[cells], V[cells], light[cells])


def _misfit(lit: np.ndarray, images: np.ndarray, V: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``((I_k − c_k V_k·m) / mean I)²`` for each cell's light k, m from the others."""
    predicted = lit[np.arange(k.size), k] * _predict(images, V, lit, k)
    observed = images[np.arange(k.size), k]
    scale = np.maximum(images.mean(axis=1), 1e-300)
    return np.nan_to_num(((observed - predicted) / scale) ** 2, nan=0.0)


def _lift_energy(
    zc: np.ndarray,
    nc: np.ndarray,
    lift_c: np.ndarray,
    scored: np.ndarray,
    cgrid: _Grid,
    emitters: Any,
    images_c: np.ndarray,
    V: np.ndarray,
    light: np.ndarray,
) -> Any:
    """The misfit of the scored cells as a function of the plateau's lift δ (a closure).

    Every emitter's share and the lift at which the plateau hides it are
    computed once (:func:`~lumiform.photometric._near_kernels.lift_thresholds`,
    the rest of the surface's shadows from its horizons without the plateau);
    each δ then only counts the emitters still seen.
    """
    thin = scored.copy()  # shadows are smooth: every second cell each way is scored
    thin[1::2, :] = False
    thin[:, 1::2] = False
    scored = thin
    rows, cols = np.nonzero(scored)
    on = np.nonzero(lift_c > 0)
    box = np.array([on[0].min(), on[0].max() + 1, on[1].min(), on[1].max() + 1])
    # the rest of the surface, without the plateau (which `dstar` accounts for)
    hor = _horizon.horizon_slopes(
        np.where(lift_c > 0, -1e6, zc),
        (cgrid.dx, cgrid.dy),
        n_directions=_SHADOW_DIRECTIONS,
        origin_mm=(cgrid.x0, cgrid.y0),
    )
    K, M = emitters.weights.shape
    lin = np.empty((rows.size, K, M), dtype=np.float64)
    dstar = np.empty((rows.size, K, M), dtype=np.float64)
    _near_kernels.lift_thresholds(
        np.ascontiguousarray(zc),
        np.ascontiguousarray(nc),
        np.ascontiguousarray(lift_c),
        rows.astype(np.int64),
        cols.astype(np.int64),
        cgrid.x0,
        cgrid.y0,
        cgrid.dx,
        cgrid.dy,
        np.ascontiguousarray(emitters.positions_mm, dtype=np.float64),
        np.ascontiguousarray(emitters.weights, dtype=np.float64),
        np.asarray(emitters.axis, dtype=np.float64),
        hor,
        box,
        lin,
        dstar,
    )
    total = lin.sum(axis=2)
    images, Vs, k = images_c[scored], V[scored], light[scored]

    def energy(delta: float) -> float:
        kept = np.where(dstar > delta, lin, 0.0).sum(axis=2)
        lit = np.where(total > 0, kept / np.where(total > 0, total, 1.0), 0.0)
        return float(np.sum(_misfit(lit, images, Vs, k)))

    return energy


def _every(emitters: EmitterSet, stride: int) -> EmitterSet:
    """Every `stride`-th emitter of each light (weights as they are)."""
    return EmitterSet(
        np.ascontiguousarray(emitters.positions_mm[:, ::stride]),
        np.ascontiguousarray(emitters.weights[:, ::stride]),
        emitters.axis,
        emitters.anisotropy,
    )
