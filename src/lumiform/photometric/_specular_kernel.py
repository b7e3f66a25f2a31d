"""Compiled per-pixel kernel of ``photometric.solve(method="specular")`` (private).

The estimator is described in :mod:`lumiform.photometric.specular`. Per pixel, in one
pass over the stack:

1. *shadows*: the measurements at most ``dark_fraction`` of the pixel's median are dark;
2. *order normal*: least squares over the usable measurements minus the darkest 30 % and
   brightest 20 % of them (the trimmed start of ``"robust"``);
3. *diffuse falloff*: each measurement divided by ``1 − a (1 − n·l)³`` at the order
   normal's ``n·l`` (``a = 0``: Lambert);
4. *order*: the lit usable lights sorted by ``n·h`` (``h`` the half vector between the
   light and the camera at +z), least specular first;
5. *forward search*: least squares over the first ``start`` lights of that order, then
   each further light in order is added when its residual from the current fit is within
   ``cutoff`` standard deviations of a prediction, ``σ ρ sqrt(1 + lᵀ A⁻¹ l)``, and the fit
   is updated (Sherman–Morrison; ``A = Σ l lᵀ`` over the accepted lights);
6. *final check*: every lit light is tested against that fit (accepted lights with
   ``sqrt(1 − h)``, the others with ``sqrt(1 + h)``, ``h = lᵀ A⁻¹ l``), and the pixel is
   refitted to the lights that pass (kept as it was if they cannot be solved).

Layout as :mod:`lumiform.photometric._kernels`: measurements ``(K, N)``, blocks of pixels
in the inner loops, working rows carved from one buffer per thread. The order of step 4
is kept as each light's rank; the forward search runs over ranks, and the light of rank
``q`` of every pixel of a block is gathered by one select per light (K is small, and
selects vectorise where gathers by index do not). No ``fastmath``.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from lumiform.photometric._kernels import (
    _LANES,
    _carve,
    _load_block,
    _normal_equations,
    _ranked_median,
    _ranks,
    _usable,
    _weighted_fit,
)

#: Pixels per block.
BLOCK = 512
#: Rows of the float, bool and int scratch per block (times the block), see :func:`scratch`.
_FLOAT_ROWS, _BOOL_ROWS, _INT_ROWS = 4, 3, 1
_FLOAT_EXTRA, _BOOL_EXTRA, _INT_EXTRA = 41, 2, 5

#: Entries of `params`.
P_DARK, P_TRIM_DARK, P_TRIM_BRIGHT, P_MIN_TRIM, P_CUTOFF, P_SCALE, P_FALLOFF = 0, 1, 2, 3, 4, 5, 6
P_START, P_MIN_COND, N_PARAMS = 7, 8, 9


def scratch(K, dtype, serial):
    """Working memory: one row per thread (one for the serial kernel) of each buffer."""
    threads = 1 if serial else numba.config.NUMBA_NUM_THREADS
    return (
        np.empty((threads, (_FLOAT_ROWS * K + _FLOAT_EXTRA) * BLOCK + _LANES), dtype),
        np.empty((threads, (_BOOL_ROWS * K + _BOOL_EXTRA) * BLOCK), np.bool_),
        np.empty((threads, (_INT_ROWS * K + _INT_EXTRA) * BLOCK), np.int32),
    )


@njit(cache=True, nogil=True, error_model="numpy")
def _invert(a00, a01, a02, a11, a12, a22, n, min_cond_sq, ok):
    """In place: the symmetric 3×3 ``A`` (unique entries, rows of n) → ``A⁻¹``.

    ``ok[p]`` False (and ``A⁻¹`` NaN) where ``A`` is nearly singular: the bound of
    ``MIN_LIGHT_CONDITION`` on ``det / (trace/3)³``.
    """
    dtype = a00.dtype
    third = dtype.type(1.0 / 3.0)
    bound = dtype.type(min_cond_sq)
    one = dtype.type(1.0)
    nan = dtype.type(np.nan)
    for p in range(n):
        c00 = a11[p] * a22[p] - a12[p] * a12[p]
        c01 = a02[p] * a12[p] - a01[p] * a22[p]
        c02 = a01[p] * a12[p] - a02[p] * a11[p]
        c11 = a00[p] * a22[p] - a02[p] * a02[p]
        c12 = a01[p] * a02[p] - a00[p] * a12[p]
        c22 = a00[p] * a11[p] - a01[p] * a01[p]
        det = a00[p] * c00 + a01[p] * c01 + a02[p] * c02
        t = (a00[p] + a11[p] + a22[p]) * third
        good = (t > 0) & (det > bound * t * t * t)
        inv = one / det if good else nan
        ok[p] = good
        a00[p] = c00 * inv
        a01[p] = c01 * inv
        a02[p] = c02 * inv
        a11[p] = c11 * inv
        a12[p] = c12 * inv
        a22[p] = c22 * inv


@njit(cache=True, nogil=True, error_model="numpy")
def _solve_from_inverse(S, n):
    """``G = A⁻¹ b`` per pixel; `S` rows 0–5 ``A⁻¹``, 6–8 ``b``, writes rows 9–11 (G)."""
    i00, i01, i02, i11, i12, i22 = S[0], S[1], S[2], S[3], S[4], S[5]
    b0, b1, b2 = S[6], S[7], S[8]
    G0, G1, G2 = S[9], S[10], S[11]
    for p in range(n):
        G0[p] = i00[p] * b0[p] + i01[p] * b1[p] + i02[p] * b2[p]
    for p in range(n):
        G1[p] = i01[p] * b0[p] + i11[p] * b1[p] + i12[p] * b2[p]
    for p in range(n):
        G2[p] = i02[p] * b0[p] + i12[p] * b1[p] + i22[p] * b2[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _leverage(S, lx, ly, lz, n, u0, u1, u2, h):
    """``u = A⁻¹ l`` and ``h = lᵀ A⁻¹ l`` per pixel (``A⁻¹`` in rows 0–5 of `S`)."""
    i00, i01, i02, i11, i12, i22 = S[0], S[1], S[2], S[3], S[4], S[5]
    for p in range(n):
        u0[p] = i00[p] * lx[p] + i01[p] * ly[p] + i02[p] * lz[p]
    for p in range(n):
        u1[p] = i01[p] * lx[p] + i11[p] * ly[p] + i12[p] * lz[p]
    for p in range(n):
        u2[p] = i02[p] * lx[p] + i12[p] * ly[p] + i22[p] * lz[p]
    for p in range(n):
        h[p] = lx[p] * u0[p] + ly[p] * u1[p] + lz[p] * u2[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _dot_fixed(out, lx, ly, lz, X0, X1, X2, n):
    """``out = lx X0 + ly X1 + lz X2`` per pixel (scalar coefficients)."""
    for p in range(n):
        out[p] = lx * X0[p] + ly * X1[p] + lz * X2[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _dot_rows(out, x, y, z, X0, X1, X2, n):
    """``out = x X0 + y X1 + z X2`` per pixel."""
    for p in range(n):
        out[p] = x[p] * X0[p] + y[p] * X1[p] + z[p] * X2[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _norm_sq(out, X0, X1, X2, n):
    """``out = X0² + X1² + X2²`` per pixel."""
    for p in range(n):
        out[p] = X0[p] * X0[p] + X1[p] * X1[p] + X2[p] * X2[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _axpy(y, a, x, n):
    """``y += a x`` per pixel."""
    for p in range(n):
        y[p] += a[p] * x[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _scale_into(y, x, a, n):
    """``y = a x`` per pixel."""
    for p in range(n):
        y[p] = a[p] * x[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _downdate(y, f, u, v, n):
    """``y −= f u v`` per pixel (one entry of a Sherman–Morrison update)."""
    for p in range(n):
        y[p] -= f[p] * u[p] * v[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _pick(dst, rk, q, src, n, first):
    """``dst = src`` where ``rk == q`` (everywhere when `first`)."""
    if first:
        for p in range(n):
            dst[p] = src[p]
    else:
        for p in range(n):
            dst[p] = src[p] if rk[p] == q else dst[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _pick_const(dst, rk, q, value, n, first):
    """``dst = value`` where ``rk == q`` (everywhere when `first`)."""
    if first:
        for p in range(n):
            dst[p] = value
    else:
        for p in range(n):
            dst[p] = value if rk[p] == q else dst[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _leverage_fixed(S, lx, ly, lz, n, h):
    """``h = lᵀ A⁻¹ l`` per pixel for one light direction (``A⁻¹`` in rows 0–5 of `S`)."""
    i00, i01, i02, i11, i12, i22 = S[0], S[1], S[2], S[3], S[4], S[5]
    xx, yy, zz = lx * lx, ly * ly, lz * lz
    xy, xz, yz = 2 * lx * ly, 2 * lx * lz, 2 * ly * lz
    for p in range(n):
        h[p] = (xx * i00[p] + yy * i11[p] + zz * i22[p]) + (
            xy * i01[p] + xz * i02[p] + yz * i12[p]
        )


@njit(cache=True, nogil=True, error_model="numpy")
def _specular_block(
    intensities, dirs, halves, outer, params, b, normals, albedo, residual, valid,
    inlier_out, zscore, nan_count, peaks, states, fbuf, bbuf, ibuf,
):  # fmt: skip
    K, N = intensities.shape
    dtype = intensities.dtype
    start = b * BLOCK
    stop = min(start + BLOCK, N)
    n = stop - start
    zero = dtype.type(0)
    one = dtype.type(1.0)
    nan = dtype.type(np.nan)
    inf = dtype.type(np.inf)
    min_to_trim = int(params[P_MIN_TRIM])
    n_start = int(params[P_START])
    min_cond_sq = params[P_MIN_COND]
    falloff = dtype.type(params[P_FALLOFF])
    bound_sd = dtype.type(params[P_CUTOFF] * params[P_SCALE])
    bound_sq = bound_sd * bound_sd
    # working rows (C-contiguous (rows, n) views of the thread's buffers)
    o = 0
    g, o = _carve(fbuf, o, K, n)  # the block's measurements (a contiguous copy)
    J, o = _carve(fbuf, o, K, n)  # falloff-corrected measurements
    F, o = _carve(fbuf, o, K, n)  # the falloff factors
    key, o = _carve(fbuf, o, K, n)  # the order key n·h
    S, o = _carve(fbuf, o, 25, n)  # fit state: A⁻¹ (0–5), b (6–8), G (9–11), refit (12–24)
    T, o = _carve(fbuf, o, 16, n)  # per-pixel scratch
    lanes = fbuf[o : o + _LANES]
    med, nx, ny, nz = T[0], T[1], T[2], T[3]
    u0, u1, u2, h = T[4], T[5], T[6], T[7]
    rho_sq, r, wt, tmp = T[8], T[9], T[10], T[11]
    key_row = T[12]
    o = 0
    use, o = _carve(bbuf, o, K, n)
    inl, o = _carve(bbuf, o, K, n)  # accepted, in rank order
    new, o = _carve(bbuf, o, K, n)  # passed the final check, in rank order
    flags, o = _carve(bbuf, o, 2, n)
    ok, ok2 = flags[0], flags[1]
    o = 0
    rank, o = _carve(ibuf, o, K, n)
    counts, o = _carve(ibuf, o, 5, n)
    cnt, lit_count, lo_rank, hi_rank = counts[0], counts[1], counts[2], counts[3]
    accepted = counts[4]  # bit q: the light ranked q joined the fit
    # the block's copy, the NaN/inf count and each light's block maximum; 1. shadows:
    # the median from the stable ranks (which also order the usable values, step 2)
    nan_count[b] = _load_block(intensities, start, stop, g, med, peaks, b, lanes)
    _ranked_median(g, rank, med)
    _usable(g, med, dtype.type(params[P_DARK]), use, cnt, n)
    # 2. the order normal: the trimmed start of "robust" (every dark value ranks below
    # every usable one, so the ranks above order the usable values too)
    trim_dark, trim_bright = params[P_TRIM_DARK], params[P_TRIM_BRIGHT]
    for p in range(n):
        m = cnt[p]
        trim = m >= min_to_trim
        n_hi = min(int(np.floor(trim_bright * m)), max(m - 3, 0)) if trim else 0
        n_lo = min(int(np.floor(trim_dark * m)), max(m - 3 - n_hi, 0)) if trim else 0
        lo_rank[p] = K - m + n_lo
        hi_rank[p] = K - n_hi
    w = J  # scratch until step 3: 0/1 weights of the start set
    for k in range(K):
        wk, uk, rk = w[k], use[k], rank[k]
        for p in range(n):
            wk[p] = one if uk[p] & (rk[p] >= lo_rank[p]) & (rk[p] < hi_rank[p]) else zero
    _weighted_fit(g, w, n, dirs, outer, min_cond_sq, T[13:16], ok, S[:13])
    n0, n1, n2 = T[13], T[14], T[15]
    for p in range(n):
        rr = np.sqrt(n0[p] * n0[p] + n1[p] * n1[p] + n2[p] * n2[p])
        inv = one / rr
        nx[p] = n0[p] * inv
        ny[p] = n1[p] * inv
        nz[p] = n2[p] * inv
    # 3–4. the lit lights, their falloff-corrected measurements and the order key n·h
    # (+inf for lights that are dark or behind the surface: ranked last). Every loop
    # writes one row and reads few: the compiler's alias checks between the rows of the
    # scratch stay few enough for it to vectorise.
    lit_count[:] = 0
    c = tmp  # scratch: n·l of one light
    for k in range(K):
        gk, Jk, Fk, kk, uk, lk = g[k], J[k], F[k], key[k], use[k], inl[k]
        _dot_fixed(c, dirs[k, 0], dirs[k, 1], dirs[k, 2], nx, ny, nz, n)
        for p in range(n):
            lk[p] = uk[p] & (c[p] > 0)  # `inl` holds the lit flags until step 5
        for p in range(n):
            lit_count[p] += lk[p]
        if falloff != 0:
            for p in range(n):
                d = one - c[p]
                Fk[p] = one - falloff * d * d * d if lk[p] else one
            for p in range(n):
                Jk[p] = gk[p] / Fk[p]
        else:
            Fk[:n] = one
            Jk[:n] = gk[:n]
        _dot_fixed(c, halves[k, 0], halves[k, 1], halves[k, 2], nx, ny, nz, n)
        for p in range(n):
            kk[p] = c[p] if lk[p] else inf
    _ranks(key, rank)
    # 5. forward search: fit the first n_start lit lights of the order (in light order:
    # the ones ranked below n_start), then test and add the lights ranked n_start, ...
    w = key  # the key is spent: 0/1 weights from here
    for k in range(K):
        rk, ik, nk, wk = rank[k], inl[k], new[k], w[k]
        for p in range(n):
            nk[p] = ik[p]  # `new` holds the lit flags from here
        for p in range(n):
            ik[p] = ik[p] & (rk[p] < n_start)
        for p in range(n):
            wk[p] = one if ik[p] else zero
    _normal_equations(J, w, n, dirs, outer, S[:13])
    _invert(S[0], S[1], S[2], S[3], S[4], S[5], n, min_cond_sq, ok)
    _solve_from_inverse(S, n)
    G0, G1, G2 = S[9], S[10], S[11]
    i00, i01, i02, i11, i12, i22 = S[0], S[1], S[2], S[3], S[4], S[5]
    qx, qy, qz, qJ = T[13], T[14], T[15], key_row  # the light at rank q, per pixel
    for p in range(n):
        ok[p] = ok[p] & (lit_count[p] >= 3)
    _norm_sq(rho_sq, G0, G1, G2, n)
    accepted[:] = 0
    for q in range(n_start, K):
        # gather the light ranked q: a select per light (K is small, and a select
        # vectorises where a gather by index does not)
        for k in range(K):
            rk = rank[k]
            _pick(qJ, rk, q, J[k], n, k == 0)
            _pick_const(qx, rk, q, dirs[k, 0], n, k == 0)
            _pick_const(qy, rk, q, dirs[k, 1], n, k == 0)
            _pick_const(qz, rk, q, dirs[k, 2], n, k == 0)
        _leverage(S, qx, qy, qz, n, u0, u1, u2, h)
        _dot_rows(r, qx, qy, qz, G0, G1, G2, n)
        for p in range(n):
            r[p] = qJ[p] - r[p]
        for p in range(n):
            rr = r[p]
            accept = (q < lit_count[p]) & ok[p] & (rr * rr <= bound_sq * rho_sq[p] * (one + h[p]))
            wt[p] = one / (one + h[p]) if accept else zero
        for p in range(n):
            r[p] *= wt[p]
        bit = np.int32(1 << q)
        for p in range(n):  # the acceptance, one bit per rank
            accepted[p] |= bit if wt[p] > 0 else 0
        _axpy(G0, r, u0, n)
        _axpy(G1, r, u1, n)
        _axpy(G2, r, u2, n)
        _norm_sq(rho_sq, G0, G1, G2, n)
        _downdate(i00, wt, u0, u0, n)
        _downdate(i01, wt, u0, u1, n)
        _downdate(i02, wt, u0, u2, n)
        _downdate(i11, wt, u1, u1, n)
        _downdate(i12, wt, u1, u2, n)
        _downdate(i22, wt, u2, u2, n)
    for k in range(K):  # the accepted lights in light order
        rk, ik = rank[k], inl[k]
        for p in range(n):
            ik[p] = ik[p] | (((accepted[p] >> rk[p]) & 1) != 0)
    # 6. final check against the forward fit, and the refit (rows 12–23 of S)
    cnt[:] = 0
    pred, var = u0, u1  # scratch
    for k in range(K):
        lx, ly, lz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
        Jk, ik, nk = J[k], inl[k], new[k]
        _leverage_fixed(S, lx, ly, lz, n, h)
        _dot_fixed(pred, lx, ly, lz, G0, G1, G2, n)
        for p in range(n):
            v = one - h[p] if ik[p] else one + h[p]
            var[p] = v if v > 0 else zero
        for p in range(n):
            rr = Jk[p] - pred[p]
            nk[p] = nk[p] & ok[p] & (pred[p] > 0) & (rr * rr <= bound_sq * rho_sq[p] * var[p])
        wk = w[k]
        for p in range(n):
            wk[p] = one if nk[p] else zero
        for p in range(n):
            cnt[p] += nk[p]
    _normal_equations(J, w, n, dirs, outer, S[12:25])
    R = S[12:24]  # refit: A⁻¹ (12–17), b (18–20), G (21–23)
    _invert(R[0], R[1], R[2], R[3], R[4], R[5], n, min_cond_sq, ok2)
    _solve_from_inverse(R, n)
    for p in range(n):
        ok2[p] = ok2[p] & (cnt[p] >= 3)
    # take the refit where it is solvable (else the forward fit and its inlier set)
    for j in range(9, 12):
        Sj, Rj = S[j], R[j]
        for p in range(n):
            Sj[p] = Rj[p] if ok2[p] else Sj[p]
    if states:  # A⁻¹ too, for the leverages of the standardised residuals
        for j in range(6):
            Sj, Rj = S[j], R[j]
            for p in range(n):
                Sj[p] = Rj[p] if ok2[p] else Sj[p]
    for k in range(K):
        ik, nk = inl[k], new[k]
        for p in range(n):
            ik[p] = nk[p] if ok2[p] else ik[p]
    _norm_sq(rho_sq, G0, G1, G2, n)
    # outputs: albedo ρ = ‖G‖ (at normal incidence), normal, residual in image units
    # (RMS of I − f ρ n·l over the final inliers), validity
    cnt[:] = 0
    tmp[:] = zero
    for k in range(K):
        gk, Fk, ik = g[k], F[k], inl[k]
        _dot_fixed(pred, dirs[k, 0], dirs[k, 1], dirs[k, 2], G0, G1, G2, n)
        for p in range(n):
            rr = gk[p] - Fk[p] * pred[p]
            tmp[p] += rr * rr if ik[p] else zero
        for p in range(n):
            cnt[p] += ik[p]
    al = albedo[start:stop]
    rs = residual[start:stop]
    va = valid[start:stop]
    for p in range(n):
        rr = np.sqrt(rho_sq[p])
        va[p] = ok[p] & (rr > 0) & ((rr - rr) == 0)
    for p in range(n):
        al[p] = np.sqrt(rho_sq[p]) if va[p] else nan
    for p in range(n):
        rs[p] = np.sqrt(tmp[p] / max(cnt[p], 1)) if va[p] else nan
    for p in range(n):
        h[p] = one / al[p]  # NaN where invalid
    _scale_into(nx, G0, h, n)
    _scale_into(ny, G1, h, n)
    _scale_into(nz, G2, h, n)
    for p in range(n):
        q = 3 * (start + p)
        normals[q] = nx[p]
        normals[q + 1] = ny[p]
        normals[q + 2] = nz[p]
    if inlier_out.shape[1] > 0:  # the inlier sets (colour, the sample)
        for k in range(K):
            ik, xk = inl[k], inlier_out[k, start:stop]
            for p in range(n):
                xk[p] = ik[p] & va[p]
    if states:  # standardised residuals |r| / (ρ sqrt(1 − h)) of the inliers, for the scale
        for k in range(K):
            lx, ly, lz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
            Jk, ik, zk = J[k], inl[k], zscore[k, start:stop]
            _leverage_fixed(S, lx, ly, lz, n, h)
            _dot_fixed(pred, lx, ly, lz, G0, G1, G2, n)
            for p in range(n):
                spread = (one - h[p]) * rho_sq[p]
                use_it = ik[p] & va[p] & (cnt[p] > 3) & (spread > 0)
                zk[p] = abs(Jk[p] - pred[p]) / np.sqrt(spread) if use_it else nan


@njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def specular_gray(
    intensities, dirs, halves, outer, params, normals, albedo, residual, valid,
    inlier_out, zscore, nan_count, peaks, fbuf, bbuf, ibuf,
):  # fmt: skip
    """The ``"specular"`` estimator for gray measurements (K, N), blocks over the cores.

    Parameters
    ----------
    intensities : numpy.ndarray, shape (K, N), float32 or float64
    dirs, halves : numpy.ndarray, shape (K, 3), same dtype
        Light directions and half vectors ``(l + v)/‖l + v‖`` (``v = (0, 0, 1)``).
    outer : numpy.ndarray, shape (K, 6)
        Unique entries of ``l lᵀ`` (for the trimmed start fit).
    params : numpy.ndarray, float64, shape (N_PARAMS,)
        See the ``P_*`` indices.
    normals : numpy.ndarray, shape (N, 3)
    albedo, residual : numpy.ndarray, shape (N,)
    valid : numpy.ndarray of bool, shape (N,)
    inlier_out : numpy.ndarray of bool, shape (K, N) or (K, 0)
        The final inlier sets, when it has N columns.
    zscore : numpy.ndarray, shape (K, N) or (K, 0)
        Not used here (the serial kernel writes it).
    nan_count : numpy.ndarray of int64, shape (n_blocks,)
    peaks : numpy.ndarray, shape (n_blocks, K)
    fbuf, bbuf, ibuf : scratch from :func:`scratch`.
    """
    n_blocks = (intensities.shape[1] + BLOCK - 1) // BLOCK
    flat = normals.reshape(-1)
    for b in prange(n_blocks):
        t = numba.get_thread_id()
        _specular_block(
            intensities, dirs, halves, outer, params, b, flat, albedo, residual, valid,
            inlier_out, zscore, nan_count, peaks, False, fbuf[t], bbuf[t], ibuf[t],
        )  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def specular_gray_serial(
    intensities, dirs, halves, outer, params, normals, albedo, residual, valid,
    inlier_out, zscore, nan_count, peaks, fbuf, bbuf, ibuf,
):  # fmt: skip
    """:func:`specular_gray` on one thread, also writing `zscore` (K, N): for the sample."""
    n_blocks = (intensities.shape[1] + BLOCK - 1) // BLOCK
    flat = normals.reshape(-1)
    for b in range(n_blocks):
        _specular_block(
            intensities, dirs, halves, outer, params, b, flat, albedo, residual, valid,
            inlier_out, zscore, nan_count, peaks, True, fbuf[0], bbuf[0], ibuf[0],
        )  # fmt: skip
