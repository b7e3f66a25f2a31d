"""Compiled per-pixel kernels for :mod:`lumiform.photometric` (private).

The numpy formulations in :mod:`lumiform.photometric` stream (K, N) temporaries through
memory once per arithmetic step; these kernels read each measurement once, keep every
intermediate of a block of pixels in cache and write the results directly. They are
compiled by numba (``parallel=True``: blocks of pixels are shared among the cores;
``cache=True``: compiled once per machine and cached beside this file). No ``fastmath``:
the arithmetic is the same IEEE arithmetic as the numpy code, in the input's dtype.

Layout: measurements are ``(K, N)`` (one row per light, pixels contiguous), so the inner
loops run over the pixels of a block and are vectorised by the compiler; each loop
touches few arrays, so that the compiler's run-time alias checks stay few enough for it
to vectorise.

- :func:`least_squares_gray`: least squares ``G = L⁺ I``, ``ρ = ‖G‖``, ``n = G/ρ``
  (Woodham 1980 [1]_), residual and per-image maxima in one pass.
- :func:`robust_gray` / :func:`robust_gray_serial`: the shadow/highlight-rejecting
  iteratively reweighted least squares of ``photometric.solve(method="robust")`` (a
  robust regression after Wu et al. 2010 [2]_ and Ikehata et al. 2012 [3]_, with the
  4-source shadow rule of Barsky & Petrou 2003 [4]_), for a given schedule of robust
  scales; only pixels whose inlier set changed, or (with shading weights) that have not
  settled, are refitted in an iteration.

References
----------
.. [1] R. J. Woodham, "Photometric method for determining surface orientation from
   multiple images", Optical Engineering 19(1), 1980. DOI 10.1117/12.7972479
.. [2] L. Wu, A. Ganesh, B. Shi, Y. Matsushita, Y. Wang, Y. Ma, "Robust photometric
   stereo via low-rank matrix completion and recovery", ACCV 2010.
   DOI 10.1007/978-3-642-19318-7_55
.. [3] S. Ikehata, D. Wipf, Y. Matsushita, K. Aizawa, "Robust photometric stereo using
   sparse regression", CVPR 2012. DOI 10.1109/CVPR.2012.6247691
.. [4] S. Barsky, M. Petrou, "The 4-source photometric stereo technique for
   three-dimensional surfaces in the presence of highlights and shadows", IEEE TPAMI
   25(10), 2003. DOI 10.1109/TPAMI.2003.1233898
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

#: Pixels per block: a block's (K, B) measurements and its accumulators stay in L1/L2.
BLOCK = 1024
#: Independent lanes of a vectorised block maximum.
_LANES = 16
#: Blocks handed to a thread at a time (dynamic scheduling: a core busy with another
#: process does not hold up the other). Set around each call by :func:`run`.
CHUNK = 8


def run(kernel, *args):
    """Call a parallel `kernel` with dynamic scheduling in chunks of :data:`CHUNK` blocks.

    (``numba.parallel_chunksize`` inside a cached function cannot be cached, so the
    chunk size is set here, around the call, and restored after.)
    """
    previous = numba.set_parallel_chunksize(CHUNK)
    try:
        return kernel(*args)
    finally:
        numba.set_parallel_chunksize(previous)


@njit(cache=True, nogil=True, error_model="numpy")
def _block_max(row, lanes):
    """Largest value of the 1-D `row` (NaN ignored), with `lanes` (_LANES,) as scratch.

    Kept in _LANES independent lanes: that vectorises (a running scalar maximum does not,
    without fastmath).
    """
    n = row.shape[0]
    whole = n - n % _LANES
    lanes[:] = row[0]
    for p in range(0, whole, _LANES):
        for lane in range(_LANES):
            v = row[p + lane]
            lanes[lane] = v if v > lanes[lane] else lanes[lane]
    peak = lanes.max()
    for p in range(whole, n):
        peak = max(peak, row[p])
    return peak


@njit(cache=True, nogil=True, error_model="numpy")
def _ls_block(intensities, operator, flat, albedo, residual, valid, peaks, bad, b):
    K, N = intensities.shape
    dtype = intensities.dtype
    one = dtype.type(1.0)
    inv_k = dtype.type(1.0 / K)
    start = b * BLOCK
    stop = min(start + BLOCK, N)
    n = stop - start
    g0 = np.zeros(n, dtype)
    g1 = np.zeros(n, dtype)
    g2 = np.zeros(n, dtype)
    res = np.zeros(n, dtype)
    acc = np.empty(n, dtype)
    lanes = np.empty(_LANES, dtype)
    for k in range(K):
        row = intensities[k, start:stop]
        a0 = operator[0, k]
        a1 = operator[1, k]
        a2 = operator[2, k]
        for p in range(n):
            v = row[p]
            g0[p] += a0 * v
            g1[p] += a1 * v
            g2[p] += a2 * v
        peak = _block_max(row, lanes)
        peaks[b, k] = peak
    for j in range(3, K):
        acc[:] = 0
        for k in range(K):
            row = intensities[k, start:stop]
            a = operator[j, k]
            for p in range(n):
                acc[p] += a * row[p]
        for p in range(n):
            res[p] += acc[p] * acc[p]
    # one short loop per output: few arrays per loop, so the compiler's alias
    # checks pass and every loop vectorises
    al = albedo[start:stop]
    rs = residual[start:stop]
    va = valid[start:stop]
    for p in range(n):
        al[p] = np.sqrt(g0[p] * g0[p] + g1[p] * g1[p] + g2[p] * g2[p])  # Eq. 24
    for p in range(n):
        rs[p] = np.sqrt(res[p] * inv_k)
    for p in range(n):
        inv = one / al[p]  # rho = 0: 0 · inf = NaN normal, the invalid marker (Eq. 25)
        g0[p] *= inv
        g1[p] *= inv
        g2[p] *= inv
    count = 0
    for p in range(n):
        rho = al[p]
        rms = rs[p]
        ok = rho > 0
        va[p] = ok
        # x − x is 0 for finite x, NaN otherwise; bitwise logic, no branches
        count += ((rho - rho) != 0) | (ok & ((rms - rms) != 0))
    # interleaved (N, 3) store
    for p in range(n):
        q = 3 * (start + p)
        flat[q] = g0[p]
        flat[q + 1] = g1[p]
        flat[q + 2] = g2[p]
    bad[b] = count


@njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def least_squares_gray(intensities, operator, normals, albedo, residual, valid, peaks, bad):
    """Least squares (Woodham 1980) for gray measurements, one fused pass.

    Parameters
    ----------
    intensities : numpy.ndarray, shape (K, N), float32 or float64
        Measurements, one row per light.
    operator : numpy.ndarray, shape (K, K), same dtype
        ``[L⁺; Uᵀ]``: rows 0–2 the pseudo-inverse of the light matrix (``G = L⁺ I``),
        rows 3.. an orthonormal basis of the residual space (``‖I − L G‖ = ‖Uᵀ I‖``).
    normals : numpy.ndarray, shape (N, 3)
        Output: ``G / ‖G‖``; NaN where ``‖G‖`` is 0 (or NaN).
    albedo : numpy.ndarray, shape (N,)
        Output: ``‖G‖``.
    residual : numpy.ndarray, shape (N,)
        Output: RMS of the least-squares residual over the K measurements.
    valid : numpy.ndarray of bool, shape (N,)
        Output: ``‖G‖ > 0`` (False for a black pixel and for NaN).
    peaks : numpy.ndarray, shape (n_blocks, K)
        Output: the largest measurement of each light within each block of
        :data:`BLOCK` pixels, for the "image dark everywhere" check without another
        pass over the stack. NaN measurements are not reflected here (they make the
        albedo NaN, which the caller checks first).
    """
    n_blocks = (intensities.shape[1] + BLOCK - 1) // BLOCK
    flat = normals.reshape(-1)
    for b in prange(n_blocks):
        _ls_block(intensities, operator, flat, albedo, residual, valid, peaks, bad, b)


# --- robust: iteratively reweighted least squares with hard outlier rejection --------------------

#: Pixels per block of the robust kernel: a block's rows (2 KB in float32) stay in L1 while
#: a loop streams a few of them (measured: 256–2048 are slower on the reference machine).
ROBUST_BLOCK = 512


def robust_scratch(K, block, dtype, serial):
    """Working memory of the robust kernel: one row per thread of each of its 3 buffers.

    One row for :func:`robust_gray_serial` (`serial`), else one per thread of numba's
    pool (:func:`numba.get_thread_id` numbers them 0 .. pool size − 1).
    """
    threads = 1 if serial else numba.config.NUMBA_NUM_THREADS
    return (
        np.empty((threads, (4 * K + 21) * block + _LANES), dtype),
        np.empty((threads, (3 * K + 4) * block), np.bool_),
        np.empty((threads, (K + 4) * block + 2 * K + 2), np.int32),
    )


@njit(cache=True, nogil=True, error_model="numpy")
def _lin4(y, a, x, b, z, c, u, d, v, add):
    """``y (+)= (a · x + b · z) + (c · u + d · v)`` (1-D; accumulate when `add`)."""
    if add:
        for p in range(y.shape[0]):
            y[p] += (a * x[p] + b * z[p]) + (c * u[p] + d * v[p])
    else:
        for p in range(y.shape[0]):
            y[p] = (a * x[p] + b * z[p]) + (c * u[p] + d * v[p])


@njit(cache=True, nogil=True, error_model="numpy")
def _lin8(y, c0, c1, c2, c3, c4, c5, c6, c7, x0, x1, x2, x3, x4, x5, x6, x7, add):
    """``y (+)= ((c0 x0 + c1 x1) + (c2 x2 + c3 x3)) + ((c4 x4 + c5 x5) + (c6 x6 + c7 x7))``."""
    if add:
        for p in range(y.shape[0]):
            y[p] += ((c0 * x0[p] + c1 * x1[p]) + (c2 * x2[p] + c3 * x3[p])) + (
                (c4 * x4[p] + c5 * x5[p]) + (c6 * x6[p] + c7 * x7[p])
            )
    else:
        for p in range(y.shape[0]):
            y[p] = ((c0 * x0[p] + c1 * x1[p]) + (c2 * x2[p] + c3 * x3[p])) + (
                (c4 * x4[p] + c5 * x5[p]) + (c6 * x6[p] + c7 * x7[p])
            )


@njit(cache=True, nogil=True, error_model="numpy")
def _lin8_products(y, c, k, w, g, n, add):
    """:func:`_lin8` of ``x_i = w[k + i] · g[k + i]`` (first `n` columns), ``c_i = c[k + i]``.

    The products are formed in the loop, not stored: 16 rows read, one written.
    """
    c0, c1, c2, c3, c4, c5, c6, c7 = (
        c[k],
        c[k + 1],
        c[k + 2],
        c[k + 3],
        c[k + 4],
        c[k + 5],
        c[k + 6],
        c[k + 7],
    )
    w0, w1, w2, w3 = w[k, :n], w[k + 1, :n], w[k + 2, :n], w[k + 3, :n]
    w4, w5, w6, w7 = w[k + 4, :n], w[k + 5, :n], w[k + 6, :n], w[k + 7, :n]
    g0, g1, g2, g3 = g[k, :n], g[k + 1, :n], g[k + 2, :n], g[k + 3, :n]
    g4, g5, g6, g7 = g[k + 4, :n], g[k + 5, :n], g[k + 6, :n], g[k + 7, :n]
    if add:
        for p in range(n):
            y[p] += (
                (c0 * (w0[p] * g0[p]) + c1 * (w1[p] * g1[p]))
                + (c2 * (w2[p] * g2[p]) + c3 * (w3[p] * g3[p]))
            ) + (
                (c4 * (w4[p] * g4[p]) + c5 * (w5[p] * g5[p]))
                + (c6 * (w6[p] * g6[p]) + c7 * (w7[p] * g7[p]))
            )
    else:
        for p in range(n):
            y[p] = (
                (c0 * (w0[p] * g0[p]) + c1 * (w1[p] * g1[p]))
                + (c2 * (w2[p] * g2[p]) + c3 * (w3[p] * g3[p]))
            ) + (
                (c4 * (w4[p] * g4[p]) + c5 * (w5[p] * g5[p]))
                + (c6 * (w6[p] * g6[p]) + c7 * (w7[p] * g7[p]))
            )


@njit(cache=True, nogil=True, error_model="numpy")
def _lin2(y, a, x, b, z, add):
    """``y (+)= a · x + b · z`` (1-D; accumulate when `add`)."""
    if add:
        for p in range(y.shape[0]):
            y[p] += a * x[p] + b * z[p]
    else:
        for p in range(y.shape[0]):
            y[p] = a * x[p] + b * z[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _lin1(y, a, x, add):
    """``y (+)= a · x`` (1-D; accumulate when `add`)."""
    if add:
        for p in range(y.shape[0]):
            y[p] += a * x[p]
    else:
        for p in range(y.shape[0]):
            y[p] = a * x[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _mul(y, x, z):
    """``y = x · z`` (1-D)."""
    for p in range(y.shape[0]):
        y[p] = x[p] * z[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _normal_equations(g, w, n, dirs, outer, acc):
    """``acc[0:6] = Σ_k w_k l_k l_kᵀ`` (unique entries) and ``acc[6:9] = Σ_k w_k I_k l_k``.

    Over the first `n` columns; `acc` (13, >= n), rows 9–12 scratch.
    """
    K = g.shape[0]
    t0, t1, t2, t3 = acc[9, :n], acc[10, :n], acc[11, :n], acc[12, :n]
    k = 0
    while k + 8 <= K:  # eight lights per pass: an eighth of the accumulator traffic
        add = k > 0
        w0, w1, w2, w3 = w[k, :n], w[k + 1, :n], w[k + 2, :n], w[k + 3, :n]
        w4, w5, w6, w7 = w[k + 4, :n], w[k + 5, :n], w[k + 6, :n], w[k + 7, :n]
        for j in range(6):
            o = outer[k : k + 8, j]
            _lin8(acc[j, :n], o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7],
                  w0, w1, w2, w3, w4, w5, w6, w7, add)  # fmt: skip
        for j in range(3):
            _lin8_products(acc[6 + j, :n], dirs[:, j], k, w, g, n, add)
        k += 8
    while k + 4 <= K:  # then four lights per pass
        add = k > 0
        w0, w1, w2, w3 = w[k, :n], w[k + 1, :n], w[k + 2, :n], w[k + 3, :n]
        for j in range(6):
            _lin4(acc[j, :n], outer[k, j], w0, outer[k + 1, j], w1,
                  outer[k + 2, j], w2, outer[k + 3, j], w3, add)  # fmt: skip
        _mul(t0, w0, g[k, :n])
        _mul(t1, w1, g[k + 1, :n])
        _mul(t2, w2, g[k + 2, :n])
        _mul(t3, w3, g[k + 3, :n])
        for j in range(3):
            _lin4(acc[6 + j, :n], dirs[k, j], t0, dirs[k + 1, j], t1,
                  dirs[k + 2, j], t2, dirs[k + 3, j], t3, add)  # fmt: skip
        k += 4
    if k + 2 <= K:
        add = k > 0
        w0, w1 = w[k, :n], w[k + 1, :n]
        for j in range(6):
            _lin2(acc[j, :n], outer[k, j], w0, outer[k + 1, j], w1, add)
        _mul(t0, w0, g[k, :n])
        _mul(t1, w1, g[k + 1, :n])
        for j in range(3):
            _lin2(acc[6 + j, :n], dirs[k, j], t0, dirs[k + 1, j], t1, add)
        k += 2
    if k < K:
        add = k > 0
        w0 = w[k, :n]
        for j in range(6):
            _lin1(acc[j, :n], outer[k, j], w0, add)
        _mul(t0, w0, g[k, :n])
        for j in range(3):
            _lin1(acc[6 + j, :n], dirs[k, j], t0, add)


@njit(cache=True, nogil=True, error_model="numpy")
def _weighted_fit(g, w, n, dirs, outer, min_condition_sq, G, ok, acc):
    """Per-pixel ``G = (Lᵀ W L)⁻¹ Lᵀ W I`` for a block, 3×3 systems by the adjugate.

    `g`, `w` (K, >= n): measurements and weights of the first `n` columns; `outer` (K, 6):
    the unique entries of ``l lᵀ``; writes `G` (3, n) and `ok` (n,) (False, and G NaN,
    where the weighted light matrix is nearly singular); `acc` (13, >= n) is scratch.
    Each loop touches few arrays, so that the compiler's alias checks pass and it
    vectorises.
    """
    dtype = g.dtype
    _normal_equations(g, w, n, dirs, outer, acc)
    a00, a01, a02, a11, a12, a22 = (
        acc[0, :n],
        acc[1, :n],
        acc[2, :n],
        acc[3, :n],
        acc[4, :n],
        acc[5, :n],
    )
    b0, b1, b2, tmp = acc[6, :n], acc[7, :n], acc[8, :n], acc[9, :n]
    third = dtype.type(1.0 / 3.0)
    bound = dtype.type(min_condition_sq)
    nan = dtype.type(np.nan)
    one = dtype.type(1.0)
    for p in range(n):  # 1 / det, NaN where the system is (nearly) singular
        c00 = a11[p] * a22[p] - a12[p] * a12[p]
        c01 = a02[p] * a12[p] - a01[p] * a22[p]
        c02 = a01[p] * a12[p] - a02[p] * a11[p]
        det = a00[p] * c00 + a01[p] * c01 + a02[p] * c02
        t = (a00[p] + a11[p] + a22[p]) * third
        tmp[p] = one / det if (t > 0) & (det > bound * t * t * t) else nan
    for p in range(n):
        ok[p] = tmp[p] == tmp[p]
    G0, G1, G2 = G[0, :n], G[1, :n], G[2, :n]
    for p in range(n):
        c00 = a11[p] * a22[p] - a12[p] * a12[p]
        c01 = a02[p] * a12[p] - a01[p] * a22[p]
        c02 = a01[p] * a12[p] - a02[p] * a11[p]
        G0[p] = (c00 * b0[p] + c01 * b1[p] + c02 * b2[p]) * tmp[p]
    for p in range(n):
        c01 = a02[p] * a12[p] - a01[p] * a22[p]
        c11 = a00[p] * a22[p] - a02[p] * a02[p]
        c12 = a01[p] * a02[p] - a00[p] * a12[p]
        G1[p] = (c01 * b0[p] + c11 * b1[p] + c12 * b2[p]) * tmp[p]
    for p in range(n):
        c02 = a01[p] * a12[p] - a02[p] * a11[p]
        c12 = a01[p] * a02[p] - a00[p] * a12[p]
        c22 = a00[p] * a11[p] - a01[p] * a01[p]
        G2[p] = (c02 * b0[p] + c12 * b1[p] + c22 * b2[p]) * tmp[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _fit_columns(g, w, cols, m, d, o, min_condition_sq, G, ok):
    """:func:`_weighted_fit` of the columns ``cols[:m]`` of `g`, `w` (K, n), one at a time.

    Scalar code, in the same order of operations as :func:`_normal_equations` and
    :func:`_weighted_fit` (so the same result to the last bit), for a few scattered
    columns: writes ``G[:, p]`` and ``ok[p]`` (whether the weighted light matrix is
    well conditioned; else ``G[:, p]`` is NaN) for each ``p`` in ``cols[:m]``. One call
    for all of them: a call costs more than a column's arithmetic.
    """
    K = g.shape[0]
    dtype = g.dtype
    bound = dtype.type(min_condition_sq)
    one = dtype.type(1.0)
    nan = dtype.type(np.nan)
    # the body inline, not a function: a call would count references to every array
    for c in range(m):
        p = cols[c]
        a00 = a01 = a02 = a11 = a12 = a22 = b0 = b1 = b2 = dtype.type(0)
        k = 0
        while k + 8 <= K:  # eight lights per step, as _lin8: two groups of four, summed
            s00 = s01 = s02 = s11 = s12 = s22 = r0 = r1 = r2 = dtype.type(0)
            for half in range(2):
                i, j, u, v = k + 4 * half, k + 4 * half + 1, k + 4 * half + 2, k + 4 * half + 3
                wi, wj, wu, wv = w[i, p], w[j, p], w[u, p], w[v, p]
                ti, tj, tu, tv = wi * g[i, p], wj * g[j, p], wu * g[u, p], wv * g[v, p]
                s00 += (o[i, 0] * wi + o[j, 0] * wj) + (o[u, 0] * wu + o[v, 0] * wv)
                s01 += (o[i, 1] * wi + o[j, 1] * wj) + (o[u, 1] * wu + o[v, 1] * wv)
                s02 += (o[i, 2] * wi + o[j, 2] * wj) + (o[u, 2] * wu + o[v, 2] * wv)
                s11 += (o[i, 3] * wi + o[j, 3] * wj) + (o[u, 3] * wu + o[v, 3] * wv)
                s12 += (o[i, 4] * wi + o[j, 4] * wj) + (o[u, 4] * wu + o[v, 4] * wv)
                s22 += (o[i, 5] * wi + o[j, 5] * wj) + (o[u, 5] * wu + o[v, 5] * wv)
                r0 += (d[i, 0] * ti + d[j, 0] * tj) + (d[u, 0] * tu + d[v, 0] * tv)
                r1 += (d[i, 1] * ti + d[j, 1] * tj) + (d[u, 1] * tu + d[v, 1] * tv)
                r2 += (d[i, 2] * ti + d[j, 2] * tj) + (d[u, 2] * tu + d[v, 2] * tv)
            a00 += s00
            a01 += s01
            a02 += s02
            a11 += s11
            a12 += s12
            a22 += s22
            b0 += r0
            b1 += r1
            b2 += r2
            k += 8
        while k + 4 <= K:  # then four, as _lin4: (a·x + b·z) + (c·u + d·v)
            i, j, u, v = k, k + 1, k + 2, k + 3
            wi, wj, wu, wv = w[i, p], w[j, p], w[u, p], w[v, p]
            ti, tj, tu, tv = wi * g[i, p], wj * g[j, p], wu * g[u, p], wv * g[v, p]
            a00 += (o[i, 0] * wi + o[j, 0] * wj) + (o[u, 0] * wu + o[v, 0] * wv)
            a01 += (o[i, 1] * wi + o[j, 1] * wj) + (o[u, 1] * wu + o[v, 1] * wv)
            a02 += (o[i, 2] * wi + o[j, 2] * wj) + (o[u, 2] * wu + o[v, 2] * wv)
            a11 += (o[i, 3] * wi + o[j, 3] * wj) + (o[u, 3] * wu + o[v, 3] * wv)
            a12 += (o[i, 4] * wi + o[j, 4] * wj) + (o[u, 4] * wu + o[v, 4] * wv)
            a22 += (o[i, 5] * wi + o[j, 5] * wj) + (o[u, 5] * wu + o[v, 5] * wv)
            b0 += (d[i, 0] * ti + d[j, 0] * tj) + (d[u, 0] * tu + d[v, 0] * tv)
            b1 += (d[i, 1] * ti + d[j, 1] * tj) + (d[u, 1] * tu + d[v, 1] * tv)
            b2 += (d[i, 2] * ti + d[j, 2] * tj) + (d[u, 2] * tu + d[v, 2] * tv)
            k += 4
        if k + 2 <= K:  # then two, as _lin2
            i, j = k, k + 1
            wi, wj = w[i, p], w[j, p]
            ti, tj = wi * g[i, p], wj * g[j, p]
            a00 += o[i, 0] * wi + o[j, 0] * wj
            a01 += o[i, 1] * wi + o[j, 1] * wj
            a02 += o[i, 2] * wi + o[j, 2] * wj
            a11 += o[i, 3] * wi + o[j, 3] * wj
            a12 += o[i, 4] * wi + o[j, 4] * wj
            a22 += o[i, 5] * wi + o[j, 5] * wj
            b0 += d[i, 0] * ti + d[j, 0] * tj
            b1 += d[i, 1] * ti + d[j, 1] * tj
            b2 += d[i, 2] * ti + d[j, 2] * tj
            k += 2
        if k < K:  # then one, as _lin1
            wi = w[k, p]
            ti = wi * g[k, p]
            a00 += o[k, 0] * wi
            a01 += o[k, 1] * wi
            a02 += o[k, 2] * wi
            a11 += o[k, 3] * wi
            a12 += o[k, 4] * wi
            a22 += o[k, 5] * wi
            b0 += d[k, 0] * ti
            b1 += d[k, 1] * ti
            b2 += d[k, 2] * ti
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        det = a00 * c00 + a01 * c01 + a02 * c02
        t = (a00 + a11 + a22) * dtype.type(1.0 / 3.0)
        good = (t > 0) & (det > bound * t * t * t)
        inv = one / det if good else nan
        G[0, p] = (c00 * b0 + c01 * b1 + c02 * b2) * inv
        G[1, p] = (c01 * b0 + c11 * b1 + c12 * b2) * inv
        G[2, p] = (c02 * b0 + c12 * b1 + c22 * b2) * inv
        ok[p] = good


@njit(cache=True, nogil=True, error_model="numpy")
def _ranks(h, rank):
    """Stable rank of each of the K values of every pixel of `h` (K, n) into `rank`.

    One comparison per pair of lights ``j < k``: ``h_j <= h_k`` counts for k (the
    earlier of equal values ranks lower: stable), its complement for j. (NaN compares
    false both ways, so its ranks are not a permutation; the caller rejects NaN input.)
    """
    K, n = h.shape
    rank[:, :n] = 0
    for k in range(1, K):
        hk = h[k]
        rk = rank[k]
        for j in range(k):
            hj = h[j]
            rj = rank[j]
            for p in range(n):
                below = hj[p] <= hk[p]
                rk[p] += below
                rj[p] += not below


def outer_products(dirs):
    """The unique entries of ``l lᵀ`` of each light, shape (K, 6), in the dtype of `dirs`.

    Order ``xx, xy, xz, yy, yz, zz`` (the rows of :func:`_normal_equations`).
    """
    d = dirs
    return np.stack(
        [d[:, 0] * d[:, 0], d[:, 0] * d[:, 1], d[:, 0] * d[:, 2],
         d[:, 1] * d[:, 1], d[:, 1] * d[:, 2], d[:, 2] * d[:, 2]], axis=1
    )  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def _load_block(intensities, start, stop, g, total, peaks, b, lanes):
    """Copy columns ``start:stop`` of `intensities` (K, N) into `g` (K, n), in one pass.

    Also each pixel's sum into `total` (n,) and each light's block maximum into
    ``peaks[b]``; returns the number of pixels whose sum is not finite (a NaN or an
    infinity: the caller raises naming its position).
    """
    K = intensities.shape[0]
    n = stop - start
    for k in range(K):
        src = intensities[k, start:stop]
        gk = g[k]
        if k == 0:
            for p in range(n):
                v = src[p]
                gk[p] = v
                total[p] = v
        else:
            for p in range(n):
                v = src[p]
                gk[p] = v
                total[p] += v
        peaks[b, k] = _block_max(gk, lanes)
    bad = 0
    for p in range(n):
        bad += (total[p] - total[p]) != 0
    return bad


@njit(cache=True, nogil=True, error_model="numpy")
def _ranked_median(g, rank, med):
    """Stable ranks of `g` (K, n) into `rank` and each pixel's median into `med` (n,)."""
    K, n = g.shape
    dtype = g.dtype
    _ranks(g, rank)
    med[:n] = 0
    half = dtype.type(0.5) if K % 2 == 0 else dtype.type(1.0)
    r_lo = K // 2 - 1 if K % 2 == 0 else K // 2
    r_hi = K // 2
    for k in range(K):
        gk = g[k]
        rk = rank[k]
        for p in range(n):
            med[p] += half * gk[p] if (rk[p] == r_lo) | (rk[p] == r_hi) else dtype.type(0)


@njit(cache=True, nogil=True, error_model="numpy")
def _usable(g, med, frac, use, cnt, n):
    """``use = g > frac · med`` (NaN compares usable) and its count per pixel into `cnt`."""
    K = g.shape[0]
    cnt[:n] = 0
    for k in range(K):
        gk, uk = g[k], use[k]
        for p in range(n):
            usable = not (gk[p] <= frac * med[p])
            uk[p] = usable
            cnt[p] += usable


@njit(cache=True, nogil=True, error_model="numpy")
def _dot3(lx, ly, lz, X, out):
    """``out = (lx, ly, lz) · X`` per pixel of `X` (3, n)."""
    X0, X1, X2 = X[0], X[1], X[2]
    for p in range(out.shape[0]):
        out[p] = lx * X0[p] + ly * X1[p] + lz * X2[p]


@njit(cache=True, nogil=True, error_model="numpy")
def _fit_state(G, dirs, rho, pred):
    """``rho = ‖G‖`` (NaN where not finite and > 0: no usable fit), ``pred[k] = l_k · G``."""
    G0, G1, G2 = G[0], G[1], G[2]
    for p in range(rho.shape[0]):
        r = np.sqrt(G0[p] * G0[p] + G1[p] * G1[p] + G2[p] * G2[p])
        rho[p] = r if (r > 0) & ((r - r) == 0) else np.nan
    for k in range(dirs.shape[0]):
        _dot3(dirs[k, 0], dirs[k, 1], dirs[k, 2], G, pred[k])


@njit(cache=True, nogil=True, error_model="numpy")
def _carve(buf, offset, rows, n):
    """A C-contiguous (rows, n) view of the 1-D `buf` at `offset`, and the next offset."""
    return buf[offset : offset + rows * n].reshape((rows, n)), offset + rows * n


@njit(cache=True, nogil=True, error_model="numpy")
def _robust_block(
    intensities,
    dirs,
    outer,
    scales,
    params,
    b,
    G_out,
    ok_out,
    usable_out,
    inlier_out,
    normals,
    albedo,
    residual,
    nan_count,
    peaks,
    states,
    fbuf,
    bbuf,
    ibuf,
):
    K, N = intensities.shape
    dtype = intensities.dtype
    dark_fraction, trim_dark, trim_bright = params[0], params[1], params[2]
    min_to_trim, cutoff_sd, power, min_cond_sq = int(params[3]), params[4], params[5], params[6]
    block = int(params[8])
    start = b * block
    stop = min(start + block, N)
    n = stop - start
    # Working arrays carved from the thread's buffers (no allocation per block); each is
    # a C-contiguous (rows, n) reshape, so its rows have a known unit stride and the
    # loops over them vectorise. `g` is a contiguous copy of the block.
    o = 0
    g, o = _carve(fbuf, o, K, n)
    w, o = _carve(fbuf, o, K, n)
    w_new, o = _carve(fbuf, o, K, n)
    pred, o = _carve(fbuf, o, K, n)
    acc, o = _carve(fbuf, o, 13, n)
    G, o = _carve(fbuf, o, 3, n)
    G_new, o = _carve(fbuf, o, 3, n)
    rho, o = _carve(fbuf, o, 1, n)
    med, o = _carve(fbuf, o, 1, n)
    rho = rho[0]
    med = med[0]
    lanes = fbuf[o : o + _LANES]
    o = 0
    use, o = _carve(bbuf, o, K, n)
    inl, o = _carve(bbuf, o, K, n)
    new, o = _carve(bbuf, o, K, n)
    flags, o = _carve(bbuf, o, 4, n)
    ok, ok_new, take, settled = flags[0], flags[1], flags[2], flags[3]
    o = 0
    rank, o = _carve(ibuf, o, K, n)
    counts, o = _carve(ibuf, o, 4, n)
    cnt, diff, idx, moved = counts[0], counts[1], counts[2], counts[3]
    lo_table = ibuf[o : o + K + 1]
    hi_table = ibuf[o + K + 1 : o + 2 * K + 2]
    settled[:] = False
    zero = dtype.type(0)
    one = dtype.type(1.0)
    weighted = power != 0
    exponent = dtype.type(power)
    tol = dtype.type(params[7])
    # the block's copy and each pixel's sum (in `med`: the median of K <= 4 starts from
    # it); a pixel whose sum is not finite holds a NaN or infinity, counted (the caller
    # raises naming its position); the block maximum of each light (the "image dark
    # everywhere" check)
    nan_count[b] = _load_block(intensities, start, stop, g, med, peaks, b, lanes)
    # 1. shadows: at most dark_fraction of the pixel's median
    if K <= 4:  # (sum − min − max) / (K − 2), as the numpy code
        lo = acc[0]
        hi = acc[1]
        lo[:] = g[0]
        hi[:] = g[0]
        for k in range(1, K):
            gk = g[k]
            for p in range(n):
                lo[p] = gk[p] if gk[p] < lo[p] else lo[p]
            for p in range(n):
                hi[p] = gk[p] if gk[p] > hi[p] else hi[p]
        denom = dtype.type(K - 2)
        for p in range(n):
            med[p] = (med[p] - lo[p] - hi[p]) / denom
    else:
        _ranked_median(g, rank, med)
    _usable(g, med, dtype.type(dark_fraction), use, cnt, n)
    # 2. start: the usable set, minus the trimmed fractions where enough are usable
    if K >= min_to_trim:
        # The rank among the usable values is the rank computed for the median: every
        # dark value is below every usable one, so both orders agree on the usable ones.
        # The rank bounds depend only on the usable count m: a table over m = 0 .. K.
        lo_rank = diff  # scratch
        hi_rank = idx  # scratch
        for m in range(K + 1):
            trim = m >= min_to_trim
            n_hi = min(np.floor(trim_bright * m), max(m - 3, 0)) if trim else 0
            n_lo = min(np.floor(trim_dark * m), max(m - 3 - n_hi, 0)) if trim else 0
            lo_table[m] = K - m + int(n_lo)
            hi_table[m] = K - int(n_hi)
        for p in range(n):
            lo_rank[p] = lo_table[cnt[p]]
        for p in range(n):
            hi_rank[p] = hi_table[cnt[p]]
        for k in range(K):
            ik, uk, rk = inl[k], use[k], rank[k]
            for p in range(n):
                ik[p] = uk[p] & (rk[p] >= lo_rank[p]) & (rk[p] < hi_rank[p])
    else:
        inl[:, :] = use
    for k in range(K):
        wk, ik = w[k], inl[k]
        for p in range(n):
            wk[p] = ik[p]
    _weighted_fit(g, w, n, dirs, outer, min_cond_sq, G, ok, acc)
    # 3. reweight, one scale of the schedule per iteration; `rho` and `pred` (ρ n·l)
    # follow G: recomputed for the whole block after a dense refit, per pixel otherwise
    if scales.shape[0] > 0:
        _fit_state(G, dirs, rho, pred)
    n_moved = 0  # pixels whose fit changed in the last iteration: moved[:n_moved]
    for it in range(scales.shape[0]):
        cutoff = dtype.type(cutoff_sd * scales[it])
        # With 0/1 weights and the scale of the last iteration, a pixel's test can only
        # come out differently if its fit moved in the last iteration: test only those
        # (`moved`); the test of every other pixel would repeat its last result, which
        # was either its inlier set or an unsolvable set that it did not take.
        restricted = (not weighted) and it > 0 and scales[it] == scales[it - 1]
        m = 0
        if restricted:
            for i in range(n_moved):
                p = moved[i]
                bound_p = cutoff * rho[p]
                c = 0
                d = 0
                for k in range(K):
                    pk = pred[k, p]
                    inside = (abs(g[k, p] - pk) <= bound_p) & (pk > 0) & use[k, p]
                    new[k, p] = inside
                    c += inside
                    d += inside != inl[k, p]
                cnt[p] = c
                diff[p] = d
                idx[m] = p
                m += d > 0
        else:
            bound = acc[0]  # scratch: the inlier bound of each pixel
            for p in range(n):
                bound[p] = cutoff * rho[p]
            # the inlier test, the inlier count and the change count in one loop per light
            cnt[:] = 0
            diff[:] = 0
            for k in range(K):
                gk, pk, uk, nk, ik = g[k], pred[k], use[k], new[k], inl[k]
                for p in range(n):
                    inside = (abs(gk[p] - pk[p]) <= bound[p]) & (pk[p] > 0) & uk[p]
                    nk[p] = inside
                    cnt[p] += inside
                    diff[p] += inside != ik[p]
            # refit only the pixels whose inlier set changed and, with shading weights,
            # the ones not yet settled: gathered into the first m columns of the scratch
            # arrays (branchless: every index is written, the count advances when chosen)
            for p in range(n):
                idx[m] = p
                m += (diff[p] > 0) | (weighted & (not settled[p]))
        n_moved = 0
        if m == 0:
            continue
        if 2 * m > n and not restricted:
            # most pixels: refit the whole block (vectorised), then keep the new fit where
            # it is solvable and the pixel was to be refitted
            # the new weights: 0/1, or (n·l)**power of the current fit for the inliers
            for p in range(n):
                med[p] = one / rho[p]  # scratch: one division per pixel, not per light
            for k in range(K):
                wk, nk, pk = w_new[k], new[k], pred[k]
                if power == 0:
                    for p in range(n):
                        wk[p] = one if nk[p] else zero
                elif power == 2:  # the default: a product, not a call to pow
                    for p in range(n):
                        shade = pk[p] * med[p]
                        wk[p] = shade * shade if nk[p] else zero
                else:
                    for p in range(n):
                        wk[p] = (pk[p] * med[p]) ** exponent if nk[p] else zero
            _weighted_fit(g, w_new, n, dirs, outer, min_cond_sq, G_new, ok_new, acc)
            for p in range(n):
                unsettled = not settled[p]
                take[p] = (ok_new[p] & (cnt[p] >= 3)) & ((diff[p] > 0) | unsettled)
            change = acc[0]
            size = acc[1]
            G0, G1, G2, H0, H1, H2 = G[0], G[1], G[2], G_new[0], G_new[1], G_new[2]
            for p in range(n):
                change[p] = max(abs(H0[p] - G0[p]), abs(H1[p] - G1[p]), abs(H2[p] - G2[p]))
            for p in range(n):
                size[p] = max(abs(H0[p]), abs(H1[p]), abs(H2[p]))
            taken = 0
            for p in range(n):
                now = (diff[p] == 0) & (change[p] <= tol * size[p])
                settled[p] = now if take[p] else settled[p]
                taken += take[p]
            if not weighted:  # the moved pixels (only re-tests with 0/1 weights use them)
                j = 0
                for p in range(n):
                    moved[j] = p
                    j += take[p]
            n_moved = taken
            if taken == n:
                # every pixel takes its new fit (the usual case): swap the buffers
                G, G_new = G_new, G
                inl, new = new, inl
                w, w_new = w_new, w
                ok[:] = True
            else:
                for j in range(3):
                    Gj, Hj = G[j], G_new[j]
                    for p in range(n):
                        Gj[p] = Hj[p] if take[p] else Gj[p]
                for p in range(n):
                    ok[p] = ok[p] | take[p]
                for k in range(K):
                    ik, nk = inl[k], new[k]
                    for p in range(n):
                        ik[p] = nk[p] if take[p] else ik[p]
                for k in range(K):
                    wk, vk = w[k], w_new[k]
                    for p in range(n):
                        wk[p] = vk[p] if take[p] else wk[p]
            _fit_state(G, dirs, rho, pred)
            continue
        # a few pixels: refitted one at a time (scalar code: the set-up of the vector
        # loops would cost more than a few pixels' arithmetic), with the same arithmetic;
        # the per-light steps run along the rows (the block's rows are 2 KB apart)
        for i in range(m):
            p = idx[i]
            med[p] = one / rho[p]  # scratch, as in the dense refit
        for k in range(K):
            pk, nk, vk = pred[k], new[k], w_new[k]
            for i in range(m):
                p = idx[i]
                if not nk[p]:
                    vk[p] = zero
                elif power == 0:
                    vk[p] = one
                elif power == 2:
                    shade = pk[p] * med[p]
                    vk[p] = shade * shade
                else:
                    vk[p] = (pk[p] * med[p]) ** exponent
        _fit_columns(g, w_new, idx, m, dirs, outer, min_cond_sq, G_new, ok_new)
        # a pixel whose new inlier set cannot be solved keeps its previous fit
        taken = 0
        for i in range(m):
            p = idx[i]
            if ok_new[p] & (cnt[p] >= 3):
                moved[taken] = p
                taken += 1
                change = zero
                size = zero
                for j in range(3):
                    change = max(change, abs(G_new[j, p] - G[j, p]))
                    size = max(size, abs(G_new[j, p]))
                    G[j, p] = G_new[j, p]
                settled[p] = (diff[p] == 0) & (change <= tol * size)
                ok[p] = True
                r = np.sqrt(G[0, p] * G[0, p] + G[1, p] * G[1, p] + G[2, p] * G[2, p])
                rho[p] = r if (r > 0) & ((r - r) == 0) else np.nan
        G0, G1, G2 = G[0], G[1], G[2]
        for k in range(K):
            ik, nk, wk, vk, pk = inl[k], new[k], w[k], w_new[k], pred[k]
            lx, ly, lz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
            for i in range(taken):
                p = moved[i]
                ik[p] = nk[p]
                wk[p] = vk[p]
                pk[p] = lx * G0[p] + ly * G1[p] + lz * G2[p]
        n_moved = taken
    if states:
        G_out[:, start:stop] = G
        ok_out[start:stop] = ok
        usable_out[:, start:stop] = use
        inlier_out[:, start:stop] = inl
        return
    # 4. finish: normals, albedo and the RMS residual over the inliers (weight > 0);
    # `rho` and `pred` (ρ n·l) are those of the final fit
    if scales.shape[0] == 0:
        _fit_state(G, dirs, rho, pred)
    nan = dtype.type(np.nan)
    for p in range(n):  # albedo, NaN where not solvable (rho: NaN where not > 0)
        rho[p] = rho[p] if ok[p] else nan
    for p in range(n):
        med[p] = one / rho[p]
    for j in range(3):
        Gj = G[j]
        for p in range(n):
            Gj[p] *= med[p]  # normals
    total = acc[0]
    total[:] = 0
    cnt[:] = 0
    for k in range(K):
        gk, pk, wk = g[k], pred[k], w[k]
        for p in range(n):
            r = gk[p] - pk[p]
            total[p] += r * r if wk[p] > 0 else zero
        for p in range(n):
            cnt[p] += wk[p] > 0
    al = albedo[start:stop]
    rs = residual[start:stop]
    for p in range(n):
        al[p] = rho[p]
    for p in range(n):
        rs[p] = np.sqrt(total[p] / max(cnt[p], 1)) if ok[p] else nan
    flat = normals.reshape(-1)
    G0, G1, G2 = G[0], G[1], G[2]
    for p in range(n):
        q = 3 * (start + p)
        flat[q] = G0[p]
        flat[q + 1] = G1[p]
        flat[q + 2] = G2[p]


@njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def robust_gray(
    intensities,
    dirs,
    outer,
    scales,
    params,
    G_out,
    ok_out,
    usable_out,
    inlier_out,
    normals,
    albedo,
    residual,
    nan_count,
    peaks,
    states,
    fbuf,
    bbuf,
    ibuf,
):
    """Robust photometric stereo for gray measurements (``method="robust"``), per pixel.

    The estimator of :func:`lumiform.photometric.solve` ``method="robust"`` (after Wu et
    al. 2010 and Ikehata et al. 2012, with the 4-source shadow rule of Barsky & Petrou
    2003): shadows (at most ``params[0]`` of the pixel's median) are never used; the start
    set is the usable set minus the trimmed fractions (K >= ``params[3]``); then for each
    scale of the schedule `scales` an inlier test ``|I − ρ n·l| <= params[4] · scale · ρ``
    with ``n·l > 0`` and a weighted refit (weights ``(n·l)**params[5]``, or 1 when 0);
    a pixel whose new inlier set is unsolvable keeps its previous fit.

    Parameters
    ----------
    intensities : numpy.ndarray, shape (K, N)
        Measurements.
    dirs, outer : numpy.ndarray, shapes (K, 3) and (K, 6), dtype of `intensities`
        Light directions and the unique entries of ``l lᵀ`` (xx, xy, xz, yy, yz, zz).
    scales : numpy.ndarray, shape (n_iter,), float64
        Robust scale at each reweighting iteration (estimated by the caller on a sample
        of pixels run through this kernel with ``states=True``).
    params : numpy.ndarray, shape (9,), float64
        dark fraction, trim-dark, trim-bright, min lights to trim, outlier cutoff in
        scales, shading power, squared light-condition bound, settled change, pixels
        per block (:func:`robust_block`).
    G_out, ok_out, usable_out, inlier_out
        With `states`: outputs (3, N), (N,), (K, N), (K, N) of the fit state.
    normals, albedo, residual : numpy.ndarray, shapes (N, 3), (N,), (N,)
        Without `states`: the results (NaN where the pixel is not solvable).
    nan_count : numpy.ndarray of int64, shape (n_blocks,)
        Output: pixels holding a NaN or infinity, per block of ``params[8]`` pixels.
    peaks : numpy.ndarray, shape (n_blocks, K)
        Output: each light's largest measurement per block (NaN ignored).
    states : bool
        Write the fit state instead of the results.
    fbuf, bbuf, ibuf : numpy.ndarray
        Working memory from :func:`robust_scratch`, one row per thread.
    """
    block = int(params[8])
    for b in prange((intensities.shape[1] + block - 1) // block):
        t = numba.get_thread_id()
        _robust_block(
            intensities,
            dirs,
            outer,
            scales,
            params,
            b,
            G_out,
            ok_out,
            usable_out,
            inlier_out,
            normals,
            albedo,
            residual,
            nan_count,
            peaks,
            states,
            fbuf[t],
            bbuf[t],
            ibuf[t],
        )


@njit(cache=True, nogil=True, error_model="numpy")
def robust_gray_serial(
    intensities,
    dirs,
    outer,
    scales,
    params,
    G_out,
    ok_out,
    usable_out,
    inlier_out,
    normals,
    albedo,
    residual,
    nan_count,
    peaks,
    states,
    fbuf,
    bbuf,
    ibuf,
):
    """:func:`robust_gray` on one thread: for the small scale sample (no thread start-up)."""
    block = int(params[8])
    for b in range((intensities.shape[1] + block - 1) // block):
        _robust_block(
            intensities,
            dirs,
            outer,
            scales,
            params,
            b,
            G_out,
            ok_out,
            usable_out,
            inlier_out,
            normals,
            albedo,
            residual,
            nan_count,
            peaks,
            states,
            fbuf[0],
            bbuf[0],
            ibuf[0],
        )
