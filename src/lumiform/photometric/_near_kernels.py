"""Compiled per-pixel kernels of :mod:`lumiform.photometric.nearlight` (private).

- :func:`solve_table`: with the heights fixed, every pixel's light vectors are
  read from the :class:`~lumiform.photometric.lightmodel.LightField` table
  (trilinear) and ``m = ρ n`` is the least-squares solution of ``I_k = V_k·m``
  (3×3 normal equations, Cramer). With K >= 4 the image most below its
  prediction is left out and predicted from the others; it is dropped as
  shadowed when it is darker than that prediction by more than
  ``shadow_tol`` of the pixel's mean, or the prediction is negative (an
  attached shadow) — the 4-source rule of Barsky & Petrou (2003).
- :func:`lit_fractions`: on a (coarser) grid of the current heights and
  normals, the fraction ``c_k`` of light k's linear-model irradiance ``n·V_k``
  that a point really receives: emitters behind its tangent plane are lost
  (the per-LED ``max(n·v, 0)`` of Quéau et al. 2018, an attached shadow) and
  so are emitters the height map hides (a cast shadow, from horizon maps,
  :mod:`lumiform._horizon`). The table pass then solves ``I_k = c_k V_k·m``.

No ``fastmath``; float64 arithmetic.

References
----------
.. [1] S. Barsky, M. Petrou, "The 4-source photometric stereo technique for
   three-dimensional surfaces in the presence of highlights and shadows", IEEE
   TPAMI 25(10), 2003. https://doi.org/10.1109/TPAMI.2003.1233898
.. [2] Y. Quéau, B. Durix, T. Wu, D. Cremers, F. Lauze and J.-D. Durou,
   "LED-based photometric stereo: modeling, calibration and numerical
   solution", J. Math. Imaging Vis. 60, 313–340, 2018.
   https://doi.org/10.1007/s10851-017-0761-1
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: A light of which a pixel receives less than this fraction is left out.
MIN_GAIN = 0.05


@njit(cache=True, nogil=True)
def _solve3(A, b, m):  # pragma: no cover - compiled
    """Solve the 3×3 system ``A m = b`` (cofactors); return its determinant (0: singular)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    scale = A[0, 0] * A[1, 1] * A[2, 2]
    if not (abs(det) > 1e-9 * abs(scale)) or det == 0.0:
        return 0.0
    c10 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    c12 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    c20 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c21 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    m[0] = (c00 * b[0] + c10 * b[1] + c20 * b[2]) / det
    m[1] = (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det
    m[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det
    return det


@njit(cache=True, nogil=True)
def _normal_equations(L, obs, use, A, b):  # pragma: no cover - compiled
    for i in range(3):
        b[i] = 0.0
        for j in range(3):
            A[i, j] = 0.0
    for k in range(L.shape[0]):
        if not use[k]:
            continue
        v = obs[k]
        for i in range(3):
            b[i] += L[k, i] * v
            for j in range(i, 3):
                A[i, j] += L[k, i] * L[k, j]
    A[1, 0] = A[0, 1]
    A[2, 0] = A[0, 2]
    A[2, 1] = A[1, 2]


@njit(cache=True, nogil=True)
def _fit(L, obs, use, shadow_tol, A, b, m, m2):  # pragma: no cover - compiled
    """Least squares with the 4-source shadow rule; the dropped light (−1 none, −2 failed).

    The leave-one-out test runs only where the full fit leaves a light clearly
    below its prediction or predicts a negative value: elsewhere no light can
    pass it (a shadow's deficit shows in the full fit's residual at 1 − 3/K of
    its size or more).
    """
    K = L.shape[0]
    _normal_equations(L, obs, use, A, b)
    if _solve3(A, b, m) == 0.0:
        return -2
    n_use = 0
    mean = 0.0
    for k in range(K):
        if use[k]:
            n_use += 1
            mean += obs[k]
    if n_use < 4 or mean <= 0.0:
        return -1
    mean /= n_use
    worst = -1
    lowest = 1e300
    negative = False
    for k in range(K):
        if use[k]:
            pred = L[k, 0] * m[0] + L[k, 1] * m[1] + L[k, 2] * m[2]
            negative |= pred < 0.0
            e = obs[k] - pred
            if e < lowest:
                lowest = e
                worst = k
    if lowest > -0.25 * shadow_tol * mean and not negative:
        return -1
    use[worst] = False
    _normal_equations(L, obs, use, A, b)
    if _solve3(A, b, m2) != 0.0:
        pred = L[worst, 0] * m2[0] + L[worst, 1] * m2[1] + L[worst, 2] * m2[2]
        if obs[worst] < pred - shadow_tol * mean or pred < 0.0:
            m[0], m[1], m[2] = m2[0], m2[1], m2[2]
            return worst
    use[worst] = True
    return -1


@njit(cache=True, nogil=True)
def _residual(L, obs, use, m):  # pragma: no cover - compiled
    ss = 0.0
    cnt = 0
    for k in range(L.shape[0]):
        if use[k]:
            e = obs[k] - (L[k, 0] * m[0] + L[k, 1] * m[1] + L[k, 2] * m[2])
            ss += e * e
            cnt += 1
    return math.sqrt(ss / cnt) if cnt else 0.0


@njit(parallel=True, cache=True)
def solve_table(
    images, z, region, gains, x0, y0, dx, dy, origin, step, V, shadow_tol, out_m, out_res, out_drop
):  # pragma: no cover - compiled
    """Per-pixel ``m`` under the tabulated light field at heights `z` (see the module notes).

    ``gains[k]`` (K, H, W), or (K, 1, 1) for one per light, scales light k's
    vector at each pixel (the fraction of its light the pixel receives,
    :func:`lit_fractions`; ones without shadows); a light below
    :data:`MIN_GAIN` is left out. Pixels outside `region`, or whose system is
    singular, get ``m = NaN``. Each image row
    first interpolates the table along y (one slice per row), then every pixel
    bilinearly in (x, z).
    """
    K, H, W = images.shape
    nz, ny, nx = V.shape[0], V.shape[1], V.shape[2]
    per_pixel = gains.shape[1] > 1  # else one gain per light (ones: no shadows)
    for r in prange(H):
        L = np.empty((K, 3))
        obs = np.empty(K)
        use = np.empty(K, np.bool_)
        A = np.empty((3, 3))
        b = np.empty(3)
        m = np.empty(3)
        m2 = np.empty(3)
        fy = (y0 - r * dy - origin[1]) / step[1]
        iy = min(max(math.floor(fy), 0), ny - 2)
        ty = min(max(fy - iy, 0.0), 1.0)
        row = np.empty((nz, nx, K, 3))
        for a in range(nz):
            for c in range(nx):
                for k in range(K):
                    for j in range(3):
                        row[a, c, k, j] = (1 - ty) * V[a, iy, c, k, j] + ty * V[a, iy + 1, c, k, j]
        for c in range(W):
            if not region[r, c]:
                out_m[r, c, 0] = np.nan
                out_m[r, c, 1] = np.nan
                out_m[r, c, 2] = np.nan
                out_res[r, c] = np.nan
                out_drop[r, c] = -1
                continue
            fx = (x0 + c * dx - origin[0]) / step[0]
            fz = (z[r, c] - origin[2]) / step[2]
            ix = min(max(math.floor(fx), 0), nx - 2)
            iz = min(max(math.floor(fz), 0), nz - 2)
            tx = min(max(fx - ix, 0.0), 1.0)
            tz = min(max(fz - iz, 0.0), 1.0)
            w00 = (1 - tz) * (1 - tx)
            w01 = (1 - tz) * tx
            w10 = tz * (1 - tx)
            w11 = tz * tx
            for k in range(K):
                obs[k] = images[k, r, c]
                g = gains[k, r, c] if per_pixel else gains[k, 0, 0]
                use[k] = g >= MIN_GAIN
                for j in range(3):
                    L[k, j] = g * (
                        w00 * row[iz, ix, k, j]
                        + w01 * row[iz, ix + 1, k, j]
                        + w10 * row[iz + 1, ix, k, j]
                        + w11 * row[iz + 1, ix + 1, k, j]
                    )
            drop = _fit(L, obs, use, shadow_tol, A, b, m, m2)
            if drop == -2:
                out_m[r, c, 0] = np.nan
                out_m[r, c, 1] = np.nan
                out_m[r, c, 2] = np.nan
                out_res[r, c] = np.nan
                out_drop[r, c] = -1
                continue
            out_m[r, c, 0] = m[0]
            out_m[r, c, 1] = m[1]
            out_m[r, c, 2] = m[2]
            out_res[r, c] = _residual(L, obs, use, m)
            out_drop[r, c] = drop


@njit(cache=True, nogil=True)
def _horizon_at(hor, fr, fc, j):  # pragma: no cover - compiled
    """Bilinear horizon tangent of azimuth index j at fractional cell (fr, fc)."""
    h, w = hor.shape[0], hor.shape[1]
    r0 = min(max(math.floor(fr), 0), h - 1)
    c0 = min(max(math.floor(fc), 0), w - 1)
    r1 = min(r0 + 1, h - 1)
    c1 = min(c0 + 1, w - 1)
    tr = min(max(fr - r0, 0.0), 1.0)
    tc = min(max(fc - c0, 0.0), 1.0)
    return (1 - tr) * ((1 - tc) * hor[r0, c0, j] + tc * hor[r0, c1, j]) + tr * (
        (1 - tc) * hor[r1, c0, j] + tc * hor[r1, c1, j]
    )


@njit(parallel=True, cache=True)
def lit_fractions(
    z, normals, region, x0, y0, dx, dy, positions, weights, axis, hor, bounds, out
):  # pragma: no cover - compiled
    """Fraction of each light a pixel receives: seen emitters in front of its tangent plane.

    For pixel (r, c) of the grid (heights `z`, unit `normals`, horizon tangents
    `hor` (H, W, D) of the same grid), ``out[k, r, c] = Σ_{e seen} g_e n·v_e /
    Σ_e g_e n·v_e`` (0 where the denominator, the linear model, is <= 0) with
    ``g_e = w_e (n_s·(−d_e)) / r_e³`` over light k's
    emitters, where an emitter is *seen* when ``n·v_e > 0`` (in front of the
    tangent plane) and the horizon toward it lies below it; 1 outside
    `region`. ``bounds[k] = (x, y, radius, z_min)`` bounds light k's emitters
    (a circle in xy holding them all, and the lowest): a cell whose horizon and
    tilt stay below the lowest elevation any of them can have keeps all of them
    without the per-emitter loop.
    """
    K, M = weights.shape
    H, W, D = hor.shape
    az_step = 2.0 * math.pi / D
    for r in prange(H):
        py = y0 - r * dy
        for c in range(W):
            for k in range(K):
                out[k, r, c] = 1.0
            if not region[r, c]:
                continue
            px = x0 + c * dx
            pz = z[r, c]
            nxp, nyp, nzp = normals[r, c, 0], normals[r, c, 1], normals[r, c, 2]
            highest = -1e30
            for j in range(D):
                highest = max(highest, hor[r, c, j])
            for k in range(K):
                far = math.hypot(px - bounds[k, 0], py - bounds[k, 1]) + bounds[k, 2]
                rise_min = (bounds[k, 3] - pz) / far
                if highest < rise_min and nzp * math.sqrt(1.0 + rise_min * rise_min) >= 1.0:
                    continue  # every emitter is seen and in front of the tangent plane
                total = 0.0
                kept = 0.0
                for e in range(M):
                    w = weights[k, e]
                    if w == 0.0:
                        continue
                    vx = positions[k, e, 0] - px
                    vy = positions[k, e, 1] - py
                    vz = positions[k, e, 2] - pz
                    d2 = vx * vx + vy * vy + vz * vz
                    d = math.sqrt(d2)
                    cos_e = -(axis[0] * vx + axis[1] * vy + axis[2] * vz) / d
                    if cos_e <= 0.0:
                        continue
                    # the lobe cos^μ only weighs emitters of one light against each other
                    # here (μ ≈ 1 for a diffuser): cos itself, no power per emitter
                    g = w * cos_e / (d2 * d)
                    # irradiance of a surface facing the emitter: the linear model's share
                    lin = g * (nxp * vx + nyp * vy + nzp * vz)
                    total += lin
                    if lin <= 0.0:
                        continue  # behind the tangent plane: lost (attached shadow)
                    lh = math.sqrt(vx * vx + vy * vy)
                    if lh > 0.0 and vz / lh <= highest:
                        f = math.atan2(vy, vx) / az_step
                        if f < 0.0:
                            f += D
                        j0 = math.floor(f)
                        t = f - j0
                        j0 = j0 % D
                        h = (1 - t) * hor[r, c, j0] + t * hor[r, c, (j0 + 1) % D]
                        if vz / lh <= h:
                            continue  # hidden by the surface (cast shadow)
                    kept += lin
                # the linear model n·V_k counts emitters behind the plane negatively,
                # so c can exceed 1; where it predicts no light the image is unusable
                out[k, r, c] = kept / total if total > 0.0 else 0.0


@njit(parallel=True, cache=True)
def lift_thresholds(
    z, normals, lift, rows, cols, x0, y0, dx, dy, positions, weights, axis, hor, box, lin, dstar
):  # pragma: no cover - compiled
    """For listed cells: each emitter's share and the lift at which a plateau hides it.

    ``lin[i, k, e]`` is emitter e's linear-model share ``g_e n·v_e`` at cell
    ``(rows[i], cols[i])`` (heights `z`, unit `normals`); ``dstar[i, k, e]`` the
    smallest lift δ of the plateau (``z + δ·lift``, `lift` > 0 on it, within
    ``box = (r0, r1, c0, c1)``) at which it rises into the ray toward e:
    ``min_q (z_P + t_q·s_e − z_q) / lift_q`` over the plateau's cells q on
    the ray (t_q their distance along it, s_e its rise); +inf when the ray
    misses the plateau, −inf when the emitter is lost anyway (behind the tangent
    plane, or hidden by the rest of the surface: horizons `hor` of the heights
    with the plateau at its lowest).
    """
    K, M = weights.shape
    D = hor.shape[2]
    az_step = 2.0 * math.pi / D
    r0, r1, c0, c1 = box[0], box[1], box[2], box[3]
    step = min(dx, dy)
    top = -np.inf
    for ri in range(r0, r1):
        for ci in range(c0, c1):
            if lift[ri, ci] > 0.0:
                top = max(top, z[ri, ci])
    for i in prange(rows.shape[0]):
        r, c = rows[i], cols[i]
        px = x0 + c * dx
        py = y0 - r * dy
        pz = z[r, c]
        nxp, nyp, nzp = normals[r, c, 0], normals[r, c, 1], normals[r, c, 2]
        for k in range(K):
            for e in range(M):
                lin[i, k, e] = 0.0
                dstar[i, k, e] = -np.inf
                w = weights[k, e]
                if w == 0.0:
                    continue
                vx = positions[k, e, 0] - px
                vy = positions[k, e, 1] - py
                vz = positions[k, e, 2] - pz
                d2 = vx * vx + vy * vy + vz * vz
                d = math.sqrt(d2)
                cos_e = -(axis[0] * vx + axis[1] * vy + axis[2] * vz) / d
                if cos_e <= 0.0:
                    continue
                share = w * cos_e / (d2 * d) * (nxp * vx + nyp * vy + nzp * vz)
                lin[i, k, e] = share
                if share <= 0.0:
                    continue  # behind the tangent plane
                lh = math.sqrt(vx * vx + vy * vy)
                if lh == 0.0:
                    dstar[i, k, e] = np.inf
                    continue
                rise = vz / lh
                f = math.atan2(vy, vx) / az_step
                if f < 0.0:
                    f += D
                j0 = math.floor(f)
                t = f - j0
                j0 = j0 % D
                if rise <= (1 - t) * hor[r, c, j0] + t * hor[r, c, (j0 + 1) % D]:
                    continue  # hidden by the rest of the surface
                # march toward the emitter across the plateau's box only: from
                # where the ray enters it (slab test in pixel units) to where it
                # leaves, or to where it has risen above the plateau's top by more
                # than the best lift found
                ux, uy = vx / lh, vy / lh
                dc, dr = ux / dx, -uy / dy  # pixels per mm along the ray
                t_in, t_out = 0.0, lh
                for lo_b, hi_b, p0, dp in (
                    (r0 - 0.5, r1 - 0.5, float(r), dr),
                    (c0 - 0.5, c1 - 0.5, float(c), dc),
                ):
                    if abs(dp) < 1e-12:
                        if p0 < lo_b or p0 > hi_b:
                            t_out = -1.0
                        continue
                    ta, tb = (lo_b - p0) / dp, (hi_b - p0) / dp
                    t_in = max(t_in, min(ta, tb))
                    t_out = min(t_out, max(ta, tb))
                best = np.inf
                s = max(t_in, step)
                while s <= t_out:
                    height = pz + s * rise
                    if height - top >= best:
                        break
                    ci = math.floor(c + s * dc + 0.5)
                    ri = math.floor(r + s * dr + 0.5)
                    if r0 <= ri < r1 and c0 <= ci < c1:
                        a = lift[ri, ci]
                        if a > 0.0:
                            need = (height - z[ri, ci]) / a
                            if need < best:
                                best = need
                    s += step
                dstar[i, k, e] = best
