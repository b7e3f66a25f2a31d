"""Compiled (numba) kernels of the seed decoder and of the reference-plane height.

One pass over the camera rows (in blocks sharing their scratch buffers) does
everything the seed's decoding needs along a row (see
:mod:`lumiform.structured.decode` for the method): the four ``2^0`` frames are
low-pass filtered by two boxes of width P/3 and P/5 (P the ``2^0`` period in
camera pixels; a box of width P/n has a zero at the n-th harmonic, so the two
remove the 3rd and 5th harmonics of the square wave, the ones that alias onto
the fundamental in 4-step phase shifting; the 7th is left at 0.4 % of its
amplitude), then average, modulation, wrapped phase, sub-pixel boundaries,
segment votes for the code, code-guided unwrapping with the hazard-region fix,
and the projector coordinate. Pixels whose filter support reaches an invalid
pixel, and pixels near a jump of the projector coordinate (a depth
discontinuity or a wrong stripe order: the filter and the camera mix the two
sides there), are invalid.

The same pass marks the jumps down the columns within its block of rows and
optionally computes the Eq. 4 height; :func:`seam_jump_flags` adds the jumps
across the block seams (together the marks of :func:`row_jump_flags`), and
:func:`finish_rows` invalidates near them and erodes by the filter reach.
The row loops are written so that the compiler vectorises them (selects
instead of branches; ``error_model="numpy"``: no Python zero-division check,
which would keep a division out of vector code). No ``fastmath``: the
results are reproducible to the last bit (Eq. 6 uses :func:`_atan2`, within
2 ulp of libm).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "finish_rows",
    "gray_rows",
    "height_reference_plane",
    "row_jump_flags",
    "seam_jump_flags",
    "seed_rows",
]

_TWO_PI = 2.0 * math.pi


# Cephes' atan (S. L. Moshier, public domain): rational approximation on |t| <= 0.66,
# t -> (t - 1)/(t + 1) above; within 2 ulp of libm's atan2 and ~3x faster
_P0 = -8.750608600031904122785e-1
_P1 = -1.615753718733365076637e1
_P2 = -7.500855792314704667340e1
_P3 = -1.228866684490136173410e2
_P4 = -6.485021904942025371773e1
_Q0 = 2.485846490142306297962e1
_Q1 = 1.650270098316988542046e2
_Q2 = 4.328810604912902668951e2
_Q3 = 4.853903996359136964868e2
_Q4 = 1.945506571482613964425e2
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float(pi/2)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _atan2(y, x):  # pragma: no cover - compiled
    """``atan2(y, x)`` to within 2 ulp (4.5e-16 rad) of ``math.atan2`` for finite `y`, `x`.

    Selects instead of branches (and no call), so a loop of it vectorises.
    Signed zeros as ``math.atan2``; NaN in, NaN out; both infinite: NaN.
    """
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    mx = ay if swap else ax
    mn = ax if swap else ay
    zero = mx == 0.0
    t = mn / (1.0 if zero else mx)
    big = t > 0.66
    t = (t - 1.0) / (t + 1.0) if big else t
    base = 0.25 * math.pi if big else 0.0
    extra = 0.5 * _MOREBITS if big else 0.0
    z = t * t
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    a = base + ((t * (z * p / q) + t) + extra)
    a = (0.5 * math.pi + _MOREBITS) - a if swap else a
    # x < 0, or x = -0 with y = ±0 (atan2(±0, -0) = ±pi)
    neg = x < 0.0 or (zero and math.copysign(1.0, x) < 0.0)
    a = (math.pi + 2.0 * _MOREBITS) - a if neg else a
    return math.copysign(a, y)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _box_px(cum0, cum1, dst0, dst1, i, width, n):  # pragma: no cover - compiled
    """One output of :func:`_box2`: the clamped fractional box at sample `i`."""
    half = 0.5 * width
    lo = i + 0.5 - half
    hi = i + 0.5 + half
    if lo < 0.0:
        lo = 0.0
    if hi > n:
        hi = float(n)
    il = int(lo)
    ih = int(hi)
    il1 = min(il + 1, n)
    ih1 = min(ih + 1, n)
    fl_w = lo - il
    fh_w = hi - ih
    span = hi - lo
    fl = cum0[il] + (cum0[il1] - cum0[il]) * fl_w
    fh = cum0[ih] + (cum0[ih1] - cum0[ih]) * fh_w
    dst0[i] = (fh - fl) / span
    fl = cum1[il] + (cum1[il1] - cum1[il]) * fl_w
    fh = cum1[ih] + (cum1[ih1] - cum1[ih]) * fh_w
    dst1[i] = (fh - fl) / span


@numba.njit(cache=True, error_model="numpy")
def _box2(src0, src1, dst0, dst1, width, n, cum0, cum1):  # pragma: no cover - compiled
    """Fractional box average of ``width[i]`` samples centred on each sample (ends clamped).

    Two signals filtered with the same widths; `cum0`, `cum1` are scratch of n + 1.
    Along a run of equal widths the box ends sit at a fixed offset from the
    sample, so the interior of the run reads the prefix sums contiguously (a
    loop that vectorises); the result is checked to be exactly
    :func:`_box_px`'s (the run is redone with it otherwise).
    """
    a0 = 0.0
    a1 = 0.0
    cum0[0] = 0.0
    cum1[0] = 0.0
    for i in range(n):
        a0 += src0[i]
        a1 += src1[i]
        cum0[i + 1] = a0
        cum1[i + 1] = a1
    fn = float(n)
    i = 0
    while i < n:
        wd = width[i]
        j = i + 1
        while j < n and width[j] == wd:
            j += 1
        # run [i, j): the box of sample c spans [c + kl + fl_w, c + kh + fh_w]
        half = 0.5 * wd
        kl = math.floor(0.5 - half)
        kh = math.floor(0.5 + half)
        a = min(max(i, -kl), j)
        b = max(min(j, n - 1 - kh), a)
        for c in range(i, a):
            _box_px(cum0, cum1, dst0, dst1, c, wd, n)
        m = b - a
        if m > 0:
            l0 = cum0[a + kl : a + kl + m + 1]
            h0 = cum0[a + kh : a + kh + m + 1]
            l1 = cum1[a + kl : a + kl + m + 1]
            h1 = cum1[a + kh : a + kh + m + 1]
            o0 = dst0[a:b]
            o1 = dst1[a:b]
            miss = 0
            for q in range(m):
                c = a + q
                lo = c + 0.5 - half
                hi = c + 0.5 + half
                il = c + kl
                ih = c + kh
                miss |= (int(lo) != il) | (int(hi) != ih) | (lo < 0.0) | (hi > fn)
                fl_w = lo - il
                fh_w = hi - ih
                span = hi - lo
                fl = l0[q] + (l0[q + 1] - l0[q]) * fl_w
                fh = h0[q] + (h0[q + 1] - h0[q]) * fh_w
                o0[q] = (fh - fl) / span
                fl = l1[q] + (l1[q + 1] - l1[q]) * fl_w
                fh = h1[q] + (h1[q + 1] - h1[q]) * fh_w
                o1[q] = (fh - fl) / span
            if miss:  # a box end rounded across an integer: the general formula
                for c in range(a, b):
                    _box_px(cum0, cum1, dst0, dst1, c, wd, n)
        for c in range(b, j):
            _box_px(cum0, cum1, dst0, dst1, c, wd, n)
        i = j


@numba.njit(cache=True, error_model="numpy")
def _local_period(diff, bad, period, n, out, xs):  # pragma: no cover - compiled
    """Local 2^0 period: twice the spacing of the zero crossings of `diff` around each pixel.

    The mean of the three half-period spacings around the pixel; `period`
    where no crossing brackets the pixel. `xs`: scratch of n.
    """
    m = 0
    for c in range(n - 1):
        d0 = diff[c]
        d1 = diff[c + 1]
        if (not bad[c]) and (not bad[c + 1]) and ((d0 > 0.0) != (d1 > 0.0)):
            xs[m] = c + d0 / (d0 - d1)
            m += 1
    # interval j: the pixels c with xs[j-1] <= c < xs[j] (one value each)
    c = 0
    for j in range(m + 1):
        stop = n if j == m else min(max(math.ceil(xs[j]), c), n)
        if j >= 1 and j < m:
            lo = max(j - 2, 0)
            hi = min(j + 1, m - 1)
            val = 2.0 * (xs[hi] - xs[lo]) / (hi - lo)
        else:
            val = period
        for cc in range(c, stop):
            out[cc] = val
        c = stop


@numba.njit(cache=True, parallel=True, error_model="numpy")
def seed_rows(
    arr,
    frame_idx,
    bits,
    full_scale,
    min_mod,
    dark_level,
    period,
    period_mode,
    hazard_px,
    window_px,
    stripe_px,
    n_proj,
    jump_px,
    coord,
    code,
    wrapped,
    modulation,
    average,
    valid,
    saturated,
    dark,
    boundaries,
    hazard,
    n_blocks,
    flags,
    with_height,
    model,
    cam_index_is_col,
    height,
):  # pragma: no cover - compiled
    """Decode every row of the seed's captures; results written into the output arrays.

    `frame_idx` holds the capture index of bit ``bits−1`` … bit 1, then I1
    (bit 0), I2 (+π/2), I3 (anti-phase), I4 (+3π/2). Rows are processed in
    `n_blocks` blocks (one per parallel task) that share their scratch buffers,
    so a call allocates nothing per row. With ``jump_px > 0`` the jumps of the
    coordinate down the columns are marked in `flags` as
    :func:`row_jump_flags` does, within each block (:func:`seam_jump_flags`
    then adds those across the block seams). With `with_height` the Eq. 4
    height (`model`: the parameters of :func:`height_reference_plane`) is
    written to `height`, NaN where invalid.
    """
    n_rows = arr.shape[1]
    n = arr.shape[2]
    n_hi = bits - 1
    filt = period > 0.0
    adaptive = period_mode == 1
    jump_rad = (math.ceil(0.5 * (period / 3.0 + period / 5.0)) if filt else 0) + (
        math.ceil(hazard_px) + 2
    )
    col_jumps = jump_px > 0.0
    L, t, d, p0, pp, c0, cp = model
    i1 = frame_idx[n_hi]
    i2 = frame_idx[n_hi + 1]
    i3 = frame_idx[n_hi + 2]
    i4 = frame_idx[n_hi + 3]
    for blk in numba.prange(n_blocks):
        r_start = blk * n_rows // n_blocks
        r_stop = (blk + 1) * n_rows // n_blocks
        d13 = np.empty(n, np.float64)
        d42 = np.empty(n, np.float64)
        f13 = np.empty(n, np.float64)
        f42 = np.empty(n, np.float64)
        t13 = np.empty(n, np.float64)
        t42 = np.empty(n, np.float64)
        cum0 = np.empty(n + 1, np.float64)
        cum1 = np.empty(n + 1, np.float64)
        xs = np.empty(n, np.float64)
        avg = np.empty(n, np.float64)
        mod = np.empty(n, np.float64)
        local = np.empty(n, np.float64)
        b3 = np.empty(n, np.float64)
        b5 = np.empty(n, np.float64)
        sup = np.empty(n, np.int64)
        bad = np.empty(n, np.bool_)
        off_period = np.empty(n, np.bool_)
        ok = np.empty(n, np.bool_)
        bpos = np.empty(n, np.float64)
        dist = np.empty(n, np.float64)
        k = np.empty(n, np.int64)
        ph = np.empty(n, np.float64)
        theta = np.empty(n, np.float64)
        haz = np.empty(n, np.bool_)
        u = np.empty(n, np.float64)
        jump = np.empty(n, np.bool_)
        votes = np.zeros(16, np.float64)
        pk = np.empty(n, arr.dtype)
        hbits = np.empty(n, np.int64)
        col_row = np.full(n, -1, np.int64)  # last valid row of each column in the block
        col_u = np.zeros(n, np.float64)
        col_prev = np.empty(n, np.int64)
        bidx = np.empty(n, np.int64)
        for r in range(r_start, r_stop):
            # saturation and darkness from the brightest of the frames (simple loops
            # over contiguous rows, which the compiler vectorises)
            f0 = frame_idx[0]
            for c in range(n):
                pk[c] = arr[f0, r, c]
            for j in range(1, n_hi + 4):
                fj = frame_idx[j]
                for c in range(n):
                    x = arr[fj, r, c]
                    if x > pk[c]:
                        pk[c] = x
            for c in range(n):
                v1 = float(arr[i1, r, c])
                v2 = float(arr[i2, r, c])
                v3 = float(arr[i3, r, c])
                v4 = float(arr[i4, r, c])
                peak = max(float(pk[c]), 0.0)
                sat = peak >= full_scale
                dk = peak < dark_level
                saturated[r, c] = sat
                dark[r, c] = dk
                bad[c] = sat or dk
                # Eq. 5 on the raw frames; the AC parts are normalised by the raw
                # modulation before filtering, as the seed normalises (its Fig. 4(c)),
                # so shading and albedo gradients inside the filter window do not
                # bias the phase.
                a = 0.25 * (v1 + v2 + v3 + v4)
                q42 = v4 - v2
                q13 = v1 - v3
                b = 0.5 * math.sqrt(q42 * q42 + q13 * q13)
                avg[c] = a
                mod[c] = b
                average[r, c] = a
                modulation[r, c] = b
                # the two quadrature signals I1 − I3 and I4 − I2 (the filter is linear)
                inv = 1.0 / max(b, 1e-9) if filt else 1.0
                d13[c] = (v1 - v3) * inv
                d42[c] = (v4 - v2) * inv
            # the higher bits against the average, one bit per frame
            for c in range(n):
                hbits[c] = 0
            for j in range(n_hi):
                fj = frame_idx[j]
                bit = 1 << j
                for c in range(n):
                    if float(arr[fj, r, c]) > avg[c]:
                        hbits[c] |= bit
            if filt:
                if adaptive:
                    _local_period(d13, bad, period, n, local, xs)
                else:
                    local[:] = period
                for c in range(n):
                    lc = local[c]
                    if lc < 0.4 * period or lc > 2.5 * period:
                        off_period[c] = True  # fringes too dense or too sparse to filter
                        lc = min(max(lc, 0.4 * period), 2.5 * period)
                    else:
                        off_period[c] = False
                    b3[c] = lc / 3.0
                    b5[c] = lc / 5.0
                    sup[c] = math.ceil(0.5 * (b3[c] + b5[c]))
                _box2(d13, d42, t13, t42, b3, n, cum0, cum1)
                _box2(t13, t42, f13, f42, b5, n, cum0, cum1)
                # pixels not decodable themselves (saturated, dark, no modulation, off
                # period) may belong to another surface: their filter neighbours are
                # out too; the row ends count as bad (the box is truncated there)
                last = -1
                for c in range(n):
                    bc = bad[c] or off_period[c] or mod[c] < min_mod
                    bad[c] = bc
                    if bc:
                        last = c
                    ok[c] = (not bc) and c - last > sup[c]
                last = n
                for c in range(n - 1, -1, -1):
                    if bad[c]:
                        last = c
                    if last - c <= sup[c]:
                        ok[c] = False
            else:
                for c in range(n):
                    f13[c] = d13[c]
                    f42[c] = d42[c]
                    ok[c] = not (bad[c] or mod[c] < min_mod)
            # Eq. 6; boundaries: zero crossings of I1 − I3 between valid neighbours
            for c in range(n):
                th = _atan2(f42[c], f13[c])  # Eq. 6
                theta[c] = th
                wrapped[r, c] = th
            for c in range(n - 1):
                d0 = f13[c]
                d1 = f13[c + 1]
                if ok[c] and ok[c + 1] and ((d0 > 0.0) != (d1 > 0.0)):
                    bp = c + d0 / (d0 - d1)
                else:
                    bp = np.nan
                bpos[c] = bp
                boundaries[r, c] = bp
            bpos[n - 1] = np.nan
            boundaries[r, n - 1] = np.nan
            # distance to the nearest boundary: the boundary before (at a lower
            # index) and the one at or after each pixel, interval by interval
            m = 0
            for c in range(n):
                if not math.isnan(bpos[c]):
                    bidx[m] = c
                    m += 1
            c_lo = 0
            for j in range(m + 1):
                c_hi = bidx[j] + 1 if j < m else n
                has_prev = j > 0
                has_next = j < m
                pv = bpos[bidx[j - 1]] if has_prev else 0.0
                nx = bpos[bidx[j]] if has_next else 0.0
                for c in range(c_lo, c_hi):
                    dc = c - pv if has_prev else np.inf
                    dn = nx - c
                    dc = dn if has_next and dn < dc else dc
                    dist[c] = hazard_px + 1.0 if dc == np.inf else dc
                c_lo = c_hi
            # segments between boundaries / validity changes: vote the higher bits
            start = 0
            for c in range(1, n + 1):
                if c < n and math.isnan(bpos[c - 1]) and ok[c] == ok[c - 1]:
                    continue
                # the weights summed over runs of pixels with the same higher bits
                # (one addition per pixel, then one per run and set bit)
                wsum = 0.0
                for j in range(n_hi):
                    votes[j] = 0.0
                cc = start
                while cc < c:
                    while cc < c and not ok[cc]:
                        cc += 1
                    if cc == c:
                        break
                    hrun = hbits[cc]  # a run: valid pixels of these bits (others between)
                    wrun = 0.0
                    while cc < c and (hbits[cc] == hrun or not ok[cc]):
                        wrun += max(dist[cc], 0.05) if ok[cc] else 0.0
                        cc += 1
                    wsum += wrun
                    for j in range(n_hi):
                        if (hrun >> j) & 1:
                            votes[j] += wrun
                hi = 0
                if wsum > 0.0:
                    for j in range(n_hi):
                        if votes[j] > 0.5 * wsum:
                            hi |= 1 << (bits - 1 - j)
                for cc in range(start, c):
                    k[cc] = hi | (1 if f13[cc] > 0.0 else 0)
                start = c
            # code-guided unwrapping: stripe k centred on phase π(k − 1); the
            # hazard region: phase from the straight line between good neighbours
            for c in range(n):
                th = theta[c]
                target = math.pi * (k[c] - 1.0)
                ph[c] = th + _TWO_PI * np.rint((target - th) / _TWO_PI)
            for c in range(n):
                hz = ok[c] and dist[c] < hazard_px
                haz[c] = hz
                hazard[r, c] = hz
            # good: valid, not hazard; lo = the last good pixel before c, hi2 the
            # first after it (found once per hazard run, then kept)
            lo = -1
            hi2 = -1
            for c in range(n):
                if haz[c]:
                    if hi2 < c:
                        hi2 = c + 1
                        while hi2 < n and not (ok[hi2] and not haz[hi2]):
                            hi2 += 1
                    if lo >= 0 and hi2 < n and hi2 - lo <= window_px:
                        pred = ph[lo] + (ph[hi2] - ph[lo]) * (c - lo) / max(hi2 - lo, 1)
                        th = theta[c]
                        ph[c] = th + _TWO_PI * np.rint((pred - th) / _TWO_PI)
                elif ok[c]:
                    lo = c
            # projector coordinate, range check
            for c in range(n):
                val = (ph[c] + 1.5 * math.pi) * stripe_px / math.pi - 0.5
                u[c] = val
                ok[c] = ok[c] and val > -1.0 and val < n_proj
            # jumps of the coordinate: a depth edge or a wrong stripe order
            if jump_px > 0.0:
                any_jump = False
                for c in range(n - 1):
                    jc = ok[c] and ok[c + 1] and abs(u[c + 1] - u[c]) > jump_px
                    jump[c] = jc
                    any_jump = any_jump or jc
                jump[n - 1] = False
                # across an invalid gap: the two sides must fit a slope below jump_px
                lastv = -1
                for c in range(n):
                    if ok[c]:
                        if lastv >= 0 and c - lastv > 1:
                            if abs(u[c] - u[lastv]) > jump_px * (c - lastv):
                                jump[lastv] = True
                                jump[c] = True
                                any_jump = True
                        lastv = c
                if any_jump:
                    last = -(10**9)
                    for c in range(n):
                        if jump[c]:
                            last = c
                        if c - last <= jump_rad:
                            ok[c] = False
                    last = 10**9
                    for c in range(n - 1, -1, -1):
                        if jump[c]:
                            last = c
                        if last - c < jump_rad:
                            ok[c] = False
            for c in range(n):
                okc = ok[c]
                valid[r, c] = okc
                coord[r, c] = u[c] if okc else np.nan
                code[r, c] = k[c] if okc else -1
            if with_height:  # Eq. 4, as height_reference_plane
                for c in range(n):
                    y_b = (u[c] - p0) * pp
                    y_c = ((c if cam_index_is_col else r) - c0) * cp
                    s = y_b - y_c
                    den = d - t * y_b / L + s
                    hgt = s * (L - t) / den
                    height[r, c] = hgt if ok[c] and abs(den) > 1e-12 * d else np.nan
            if col_jumps:  # down the columns, as row_jump_flags (within the block)
                any_jump = False
                for c in range(n):  # (selects: the loop vectorises)
                    okc = ok[c]
                    lv = col_row[c]
                    jc = okc and lv >= 0 and abs(u[c] - col_u[c]) > jump_px * (r - lv)
                    jump[c] = jc
                    col_prev[c] = lv
                    any_jump |= jc
                    flags[r, c] = 1 if jc else 0
                    col_row[c] = r if okc else lv
                    col_u[c] = u[c] if okc else col_u[c]
                if any_jump:  # the upper end of each jump
                    for c in range(n):
                        if jump[c]:
                            flags[col_prev[c], c] = 1


@numba.njit(cache=True, parallel=True, error_model="numpy")
def row_jump_flags(coord, valid, jump_px, flags):  # pragma: no cover - compiled
    """Mark the ends of jumps of `coord` down the columns in `flags` (uint8, 1 = jump end).

    A jump: two valid pixels of a column, ``k`` rows apart with only invalid
    pixels between them, whose coordinates differ by more than ``k·jump_px``.
    The columns are swept in blocks, row by row, so memory is read in order.
    """
    n_rows, n = coord.shape
    width = 64
    n_blocks = (n + width - 1) // width
    for blk in numba.prange(n_blocks):
        c0 = blk * width
        c1 = min(n, c0 + width)
        lastv = np.full(width, -1, np.int64)
        lastu = np.zeros(width, np.float64)
        for r in range(n_rows):
            for c in range(c0, c1):
                flags[r, c] = 0
            for c in range(c0, c1):
                if valid[r, c]:
                    i = c - c0
                    lv = lastv[i]
                    if lv >= 0 and abs(coord[r, c] - lastu[i]) > jump_px * (r - lv):
                        flags[lv, c] = 1
                        flags[r, c] = 1
                    lastv[i] = r
                    lastu[i] = coord[r, c]


@numba.njit(cache=True, error_model="numpy")
def seam_jump_flags(coord, valid, jump_px, flags, n_blocks):  # pragma: no cover - compiled
    """Add the jumps :func:`seed_rows` cannot see: between rows of different blocks.

    For each column, the first valid row of a block and the last valid row
    before it (in any earlier block): marked as :func:`row_jump_flags` marks
    them. Each pair of consecutive valid rows straddling a seam is tested
    once; the scans cover each column at most twice.
    """
    n_rows, n = coord.shape
    for b in range(1, n_blocks):
        s = b * n_rows // n_blocks
        s_next = (b + 1) * n_rows // n_blocks
        for c in range(n):
            r1 = s
            while r1 < s_next and not valid[r1, c]:
                r1 += 1
            if r1 == s_next:
                continue  # none in this block: a later seam sees the pair
            lv = s - 1
            while lv >= 0 and not valid[lv, c]:
                lv -= 1
            if lv >= 0 and abs(coord[r1, c] - coord[lv, c]) > jump_px * (r1 - lv):
                flags[lv, c] = 1
                flags[r1, c] = 1


@numba.njit(cache=True, parallel=True, error_model="numpy")
def finish_rows(
    coord,
    valid,
    code,
    flags,
    use_flags,
    radius_rows,
    reach,
    with_height,
    height,
):  # pragma: no cover - compiled
    """Invalidate near row jumps and erode by the filter reach.

    A pixel within `radius_rows` rows of a jump end in `flags` (when
    `use_flags`) is invalid; then a pixel within `reach` columns of an invalid
    pixel of its row is invalid (the filter mixed that pixel in). Where
    `valid` is False on entry, `coord`, `code` (and `height`, with
    `with_height`) must hold NaN, −1 (NaN) already, as :func:`seed_rows`
    leaves them; the pixels invalidated here get the same.
    """
    n_rows, n = coord.shape
    n_blocks = min(n_rows, 64)
    for blk in numba.prange(n_blocks):
        r_start = blk * n_rows // n_blocks
        r_stop = (blk + 1) * n_rows // n_blocks
        ok = np.empty(n, np.bool_)
        fin = np.empty(n, np.bool_)
        near = np.empty(n, np.uint8)
        for r in range(r_start, r_stop):
            lo = max(r - radius_rows, 0)
            hi = min(r + radius_rows, n_rows - 1)
            # (simple loops over whole rows, which the compiler vectorises)
            if use_flags:
                for c in range(n):
                    near[c] = flags[lo, c]
                for rr in range(lo + 1, hi + 1):
                    for c in range(n):
                        near[c] |= flags[rr, c]
                for c in range(n):
                    ok[c] = valid[r, c] and near[c] == 0
            else:
                for c in range(n):
                    ok[c] = valid[r, c]
            if reach > 0:
                # invalid within `reach` of each run of invalid pixels [a, c)
                for c in range(n):
                    fin[c] = ok[c]
                c = 0
                while c < n:
                    if ok[c]:
                        c += 1
                        continue
                    a = c
                    while c < n and not ok[c]:
                        c += 1
                    for cc in range(max(a - reach, 0), min(c + reach, n)):
                        fin[cc] = False
                for c in range(n):
                    ok[c] = fin[c]
            for c in range(n):
                okc = ok[c]
                if valid[r, c] and not okc:  # (the others hold NaN / -1 already)
                    coord[r, c] = np.nan
                    code[r, c] = -1
                    if with_height:
                        height[r, c] = np.nan
                valid[r, c] = okc


@numba.njit(cache=True, parallel=True, error_model="numpy")
def height_reference_plane(
    u, ref, use_ref, L, t, d, p0, pp, c0, cp, along_cols, out
):  # pragma: no cover - compiled
    """Seed Eq. 4 per pixel (see :func:`lumiform.structured.height_from_reference_plane`)."""
    n_rows, n = u.shape
    for r in numba.prange(n_rows):
        for c in range(n):
            y_b = (u[r, c] - p0) * pp
            if use_ref:
                y_c = (ref[r, c] - p0) * pp
            else:
                y_c = ((c if along_cols else r) - c0) * cp
            s = y_b - y_c
            den = d - t * y_b / L + s
            if abs(den) > 1e-12 * d:
                out[r, c] = s * (L - t) / den
            else:
                out[r, c] = np.nan


@numba.njit(cache=True, parallel=True, error_model="numpy")
def gray_rows(
    arr,
    pairs,
    axis_bits,
    extents,
    full_scale,
    dark_level,
    min_modulation,
    coord,
    code,
    modulation,
    average,
    valid,
    saturated,
    dark,
):  # pragma: no cover - compiled
    """Decode Gray-code captures row by row; results written into the output arrays.

    `pairs` ``(n_pairs, 2)`` holds the capture indices of each pattern and its
    inverse, axis after axis (`axis_bits` pairs each), most significant bit
    first. Per pixel and axis: the bits ``pattern > inverse`` (Gray to binary
    by a running XOR), the smallest and second-smallest ``|pattern − inverse|``
    (the second-smallest, or the smallest for a 1-bit axis, is the axis'
    contrast; the contrast of the pixel is the least over the axes, its
    modulation half that). A pixel is saturated when a pattern and its inverse
    both reach `full_scale`, dark when no frame reaches `dark_level`, valid
    when neither, its modulation is at least `min_modulation` and every
    coordinate is below its axis' extent. Values are
    compared in float32, as the frames' float32 copies would be; the average
    sums in float64. Rows run in blocks (one per parallel task) sharing
    scratch rows, so the loops over a row vectorise.
    """
    n_rows = arr.shape[1]
    n = arr.shape[2]
    n_axes = axis_bits.shape[0]
    n_frames = 2.0 * pairs.shape[0]
    fs = np.float32(full_scale)
    n_blocks = min(n_rows, 64)
    for blk in numba.prange(n_blocks):
        low1 = np.empty(n, np.float32)
        low2 = np.empty(n, np.float32)
        peak = np.empty(n, np.float32)
        lowmax = np.empty(n, np.float32)
        contrast = np.empty(n, np.float32)
        total = np.empty(n, np.float64)
        binary = np.empty(n, np.int32)
        value = np.empty(n, np.int32)
        ok = np.empty(n, np.bool_)
        for r in range(blk * n_rows // n_blocks, (blk + 1) * n_rows // n_blocks):
            for c in range(n):
                peak[c] = 0.0
                lowmax[c] = -np.inf
                contrast[c] = np.inf
                total[c] = 0.0
                ok[c] = True
            k = 0
            for a in range(n_axes):
                nb = axis_bits[a]
                for c in range(n):
                    low1[c] = np.inf
                    low2[c] = np.inf
                    binary[c] = 0
                    value[c] = 0
                for j in range(nb):
                    shift = nb - 1 - j
                    pos = arr[pairs[k, 0], r]
                    neg = arr[pairs[k, 1], r]
                    k += 1
                    for c in range(n):
                        p = np.float32(pos[c])
                        q = np.float32(neg[c])
                        hi = max(p, q)
                        lo = min(p, q)
                        d = hi - lo
                        peak[c] = max(peak[c], hi)
                        lowmax[c] = max(lowmax[c], lo)
                        total[c] += p
                        total[c] += q
                        l1 = low1[c]
                        low2[c] = min(low2[c], max(l1, d))
                        low1[c] = min(l1, d)
                        b = binary[c] ^ (1 if p > q else 0)
                        binary[c] = b
                        value[c] |= b << shift
                ext = extents[a]
                for c in range(n):
                    weak = low2[c] if nb > 1 else low1[c]
                    contrast[c] = min(contrast[c], weak)
                    code[a, r, c] = value[c]
                    ok[c] = ok[c] and value[c] < ext
            for c in range(n):
                sat = lowmax[c] >= fs
                dk = peak[c] < dark_level
                mod = np.float32(0.5) * contrast[c]
                saturated[r, c] = sat
                dark[r, c] = dk
                valid[r, c] = ok[c] and not sat and not dk and mod >= min_modulation
                modulation[r, c] = mod
                average[r, c] = total[c] / n_frames
            for a in range(n_axes):
                for c in range(n):
                    if valid[r, c]:
                        coord[a, r, c] = code[a, r, c]
                    else:
                        coord[a, r, c] = np.nan
                        code[a, r, c] = -1
