"""Stages of :func:`lumiform.photometric.nearlight.solve_near` (private).

Shared by :mod:`~lumiform.photometric.nearlight` and
:mod:`~lumiform.photometric.plateaus`: the table and shadow passes, the
alternation, the coarse stage's resampling and the horizon maps of the
shadow passes. The method is described in ``solve_near``'s notes and in
``docs/methods/near_light.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lumiform import _horizon, integrate
from lumiform.errors import InputError
from lumiform.photometric import _near_kernels
from lumiform.photometric.lightmodel import EmitterSet, LightField

#: Pixels whose normal has ``n_z`` at or below this are not integrated.
_MIN_NZ = 1e-3

#: The coarse stage runs on images this many times smaller when the image's
#: shorter side is at least 64 times that (1296×966 → 324×241).
_COARSE = 4

#: The shadow stage works on cells of about this size (soft shadows of a ring
#: vary over millimetres; a light's lost fraction is smooth on a face), with
#: horizon maps of this many azimuths.
_SHADOW_CELL_MM = 0.4
_SHADOW_DIRECTIONS = 64

#: Shadow rounds stop once no height moves by this much (or `tol_mm`, if larger):
#: the shadows are recomputed from heights this close to their last values.
_SHADOW_TOL_MM = 5e-3


def _border_band(shape: tuple[int, int]) -> np.ndarray:
    """The outer 5 % of the image (at least 2 px) on all four sides."""
    H, W = shape
    width = max(2, round(0.05 * min(H, W)))
    band = np.ones(shape, dtype=bool)
    band[width : H - width, width : W - width] = False
    return band


def _check_lights_above(emitters: EmitterSet, top_mm: float, where: str) -> None:
    z = np.where(emitters.weights > 0, emitters.positions_mm[..., 2], np.inf).min(axis=1)
    low = z <= top_mm
    if low.any():
        k = int(np.argmax(low))
        pos = emitters.positions_mm[k, int(np.argmin(emitters.positions_mm[k, :, 2]))]
        raise InputError(
            f"light {k} at {np.round(pos, 2).tolist()} mm is not above the surface: "
            f"its z = {z[k]:g} mm <= {where} {top_mm:g} mm. Near-light photometric "
            "stereo needs every LED above the part (scene frame: z up from the base plane); "
            "check the calibration and the sign of z."
        )


@dataclass
class _Grid:
    """Pixel-centre coordinates of an image (or its coarse copy) in the scene frame."""

    x0: float
    y0: float
    dx: float
    dy: float


def _normals(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(n, ρ, good)`` from ``m = ρ n``; good: finite, ρ > 0 and ``n_z > 1e-3``."""
    mx, my, mz = m[..., 0], m[..., 1], m[..., 2]
    rho = np.sqrt(mx * mx + my * my + mz * mz)
    good = np.isfinite(rho) & (rho > 0)
    n = m / np.where(good, rho, 1.0)[..., None]
    good &= n[..., 2] > _MIN_NZ
    return n, rho, good


def _table_pass(
    stack: np.ndarray,
    z: np.ndarray,
    region: np.ndarray,
    grid: _Grid,
    field: LightField,
    tol: float,
    gains: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    H, W = z.shape
    if gains is None:
        gains = np.ones((stack.shape[0], 1, 1))
    m = np.empty((H, W, 3))
    res = np.empty((H, W))
    drop = np.empty((H, W), np.int8)
    _near_kernels.solve_table(
        stack,
        np.ascontiguousarray(z, dtype=np.float64),
        region,
        np.ascontiguousarray(gains, dtype=np.float64),
        grid.x0,
        grid.y0,
        grid.dx,
        grid.dy,
        np.asarray(field.origin_mm),
        np.asarray(field.step_mm),
        field.vectors,
        tol,
        m,
        res,
        drop,
    )
    return m, res, drop


def _integrate(
    normals: np.ndarray,
    good: np.ndarray,
    base: np.ndarray,
    z_base: float,
    spacing: tuple[float, float],
    method: str,
) -> np.ndarray:
    on_base = base & good
    if int(on_base.sum()) < 3:
        raise InputError(
            f"only {int(on_base.sum())} base pixels could be solved; at least 3 are needed "
            "to fix the height of the base plane. Pass a `base_mask` on the lit base."
        )
    nz = np.where(good, normals[..., 2], 1.0)
    p = np.where(good, -normals[..., 0] / nz, 0.0)
    q = np.where(good, -normals[..., 1] / nz, 0.0)
    z = integrate.integrate_gradients(p, q, mask=good, method=method, spacing=spacing)
    return z + (z_base - float(np.median(z[on_base])))


def _alternate(
    stack: np.ndarray,
    region: np.ndarray,
    base: np.ndarray,
    grid: _Grid,
    field: LightField,
    z: np.ndarray,
    z_base: float,
    *,
    iterations: int,
    tol: float,
    method: str,
    shadow_tol: float,
    levels: list[tuple[np.ndarray, float]],
    history: list[tuple[float, float]],
) -> tuple[np.ndarray, float]:
    """Alternate normals and heights until no height moves by `tol`; returns (z, last change)."""
    change = np.inf
    for _ in range(iterations):
        m, res, _drop = _table_pass(stack, z, region, grid, field, shadow_tol)
        n, _rho, good = _normals(m)
        if not good.any():
            raise InputError(
                "no pixel could be solved: every pixel's light system is degenerate or dark "
                "(check that the images are lit and the lights belong to them)."
            )
        z_new = _integrate(n, good, base, z_base, (grid.dx, grid.dy), method)
        z_new = _apply_levels(z_new, levels)
        z_new = np.where(good, z_new, z)
        change = float(np.max(np.abs(z_new - z)[good]))
        z = z_new
        history.append((change, float(np.sqrt(np.nanmean(res[good] ** 2)))))
        _check_lights_above(field.emitters, float(np.max(z[good])), "the surface's top at z =")
        if change < tol:
            break
    return z, change


def _apply_levels(z: np.ndarray, levels: list[tuple[np.ndarray, float]]) -> np.ndarray:
    """Lift each plateau so its core's mean height is its level.

    ``levels`` holds ``(weights, level_mm)``: weights 1 on the plateau's core
    and ½ on its rim (:func:`lumiform.photometric.plateaus.lift_weights`). A
    freshly integrated `z` puts a block's top near the base around it; the
    lift ``(level − mean(z[core])) · weights`` puts it back (the mean over the
    core's finite heights: an unsolved pixel must not spread NaN over the map).
    """
    for weights, level in levels:
        core = z[weights == 1.0]
        core = core[np.isfinite(core)]  # pixels not solved this round hold no height
        if core.size:
            z = z + (level - float(np.mean(core))) * weights
    return z


def _downsample(stack: np.ndarray, factor: int) -> np.ndarray:
    K, H, W = stack.shape
    h, w = H // factor, W // factor
    blocks = stack[:, : h * factor, : w * factor].reshape(K, h, factor, w, factor)
    return np.ascontiguousarray(blocks.mean(axis=(2, 4)))


def _upsample(z: np.ndarray, factor: int, shape: tuple[int, int]) -> np.ndarray:
    """Bilinear, pixel centres aligned with the block means of :func:`_downsample`."""
    h, w = z.shape
    up = cv2.resize(z.astype(np.float64), (w * factor, h * factor), interpolation=cv2.INTER_LINEAR)
    H, W = shape
    return np.pad(up, ((0, H - up.shape[0]), (0, W - up.shape[1])), mode="edge")


def coarse_grid(grid: _Grid, factor: int) -> _Grid:
    """Grid of the block means of :func:`_downsample` (cell centres in the scene frame)."""
    offset = (factor - 1) / 2.0
    return _Grid(
        grid.x0 + offset * grid.dx, grid.y0 - offset * grid.dy, factor * grid.dx, factor * grid.dy
    )


def shadow_factor(grid: _Grid, shape: tuple[int, int], cell_mm: float = _SHADOW_CELL_MM) -> int:
    """Pixels per side of cells of about `cell_mm`, and at least 16 cells across."""
    f = max(1, round(cell_mm / min(grid.dx, grid.dy)))
    return max(1, min(f, min(shape) // 16))


def _lit_cells(
    zc: np.ndarray,
    nc: np.ndarray,
    rc: np.ndarray,
    cgrid: _Grid,
    emitters: EmitterSet,
) -> np.ndarray:
    """``c_k`` of every cell of a grid (heights `zc`, unit normals `nc`), shape (K, h, w)."""
    hor = _horizon.horizon_slopes(
        zc, (cgrid.dx, cgrid.dy), n_directions=_SHADOW_DIRECTIONS, origin_mm=(cgrid.x0, cgrid.y0)
    )
    out = np.empty((emitters.weights.shape[0], *zc.shape))
    _near_kernels.lit_fractions(
        np.ascontiguousarray(zc, dtype=np.float64),
        np.ascontiguousarray(nc, dtype=np.float64),
        np.ascontiguousarray(rc),
        cgrid.x0,
        cgrid.y0,
        cgrid.dx,
        cgrid.dy,
        np.ascontiguousarray(emitters.positions_mm, dtype=np.float64),
        np.ascontiguousarray(emitters.weights, dtype=np.float64),
        np.asarray(emitters.axis, dtype=np.float64),
        hor,
        _bounds(emitters),
        out,
    )
    return out


def _bounds(emitters: EmitterSet) -> np.ndarray:
    """Per light: a circle (x, y, radius) in xy around its emitters, and their lowest z."""
    out = np.empty((emitters.weights.shape[0], 4))
    for k, (pos, w) in enumerate(zip(emitters.positions_mm, emitters.weights, strict=True)):
        used = pos[w > 0]
        centre = used[:, :2].mean(axis=0)
        out[k] = (*centre, np.max(np.hypot(*(used[:, :2] - centre).T)), used[:, 2].min())
    return out


def coarse_normals(normals: np.ndarray, factor: int) -> np.ndarray:
    """Block means of unit normals, renormalised, (h, w, 3)."""
    nc = _downsample(np.moveaxis(normals, -1, 0), factor)
    return np.moveaxis(nc / np.maximum(np.linalg.norm(nc, axis=0), 1e-12), 0, -1)


def _gains(
    z: np.ndarray,
    normals: np.ndarray,
    good: np.ndarray,
    grid: _Grid,
    emitters: EmitterSet,
) -> np.ndarray:
    """``c_k`` at every pixel (K, H, W): the coarse fractions, bilinear."""
    H, W = z.shape
    factor = shadow_factor(grid, (H, W))
    n = np.where(good[..., None], normals, (0.0, 0.0, 1.0))
    zc = _downsample(z[None], factor)[0]
    everywhere = np.ones(zc.shape, dtype=bool)
    coarse = _lit_cells(
        zc, coarse_normals(n, factor), everywhere, coarse_grid(grid, factor), emitters
    )
    return np.stack([_upsample(c, factor, (H, W)) for c in coarse])


def _shadow_pass(
    stack: np.ndarray,
    z: np.ndarray,
    normals: np.ndarray,
    good: np.ndarray,
    region: np.ndarray,
    grid: _Grid,
    field: LightField,
    shadow_tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A table pass with every emitter's attached and cast shadows from the current surface."""
    gains = _gains(z, normals, good, grid, field.emitters)
    m, res, _drop = _table_pass(stack, z, region, grid, field, shadow_tol, gains)
    return m, res, gains


def _shadow_rounds(
    work: np.ndarray,
    region: np.ndarray,
    base: np.ndarray,
    grid: _Grid,
    field: LightField,
    z: np.ndarray,
    z_base: float,
    method: str,
    drop_tol: float,
    levels: list[tuple[np.ndarray, float]],
    history: list[tuple[float, float]],
    rounds: int,
    tol: float,
) -> tuple[np.ndarray, float, int]:
    """Alternations with every emitter's shadows modelled from the current surface."""
    change = np.inf
    done = 0
    if rounds <= 0:
        return z, change, 0
    m, _res, _drop = _table_pass(work, z, region, grid, field, drop_tol)
    for _ in range(rounds):
        done += 1
        n, _rho, good = _normals(m)
        m, res, _gains_used = _shadow_pass(work, z, n, good, region, grid, field, drop_tol)
        n, _rho, good = _normals(m)
        z_new = _integrate(n, good, base, z_base, (grid.dx, grid.dy), method)
        z_new = np.where(good, _apply_levels(z_new, levels), z)
        change = float(np.max(np.abs(z_new - z)[good]))
        z = z_new
        history.append((change, float(np.sqrt(np.nanmean(res[good] ** 2)))))
        if change < max(tol, _SHADOW_TOL_MM):
            break
    return z, change, done
