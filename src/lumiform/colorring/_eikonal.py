"""Fast-sweeping eikonal solver ``|∇T| = f`` on a grid (Zhao 2005), compiled.

The fallback of :func:`lumiform.colorring.height_from_tilt` ``method="eikonal"``
when scikit-fmm is not installed: first-order Godunov upwind updates in the
four sweep orders, repeated until nothing changes (or `max_iter`).

References
----------
.. [1] Zhao, H. A fast sweeping method for Eikonal equations. Mathematics of
   Computation 2005, 74, 603–627. https://doi.org/10.1090/S0025-5718-04-01678-3
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["fast_sweep"]

_INF = 1e30


@numba.njit(cache=True, nogil=True)
def _sweep(T, f, domain, dx, dy, max_iter):  # pragma: no cover - compiled
    H, W = T.shape
    ax, ay = 1.0 / (dx * dx), 1.0 / (dy * dy)
    for _ in range(max_iter):
        change = 0.0
        for order in range(4):
            for ii in range(H):
                i = ii if (order & 1) == 0 else H - 1 - ii
                for jj in range(W):
                    j = jj if (order & 2) == 0 else W - 1 - jj
                    if not domain[i, j]:
                        continue
                    a = _INF
                    if i > 0:
                        a = min(a, T[i - 1, j])
                    if i < H - 1:
                        a = min(a, T[i + 1, j])
                    b = _INF
                    if j > 0:
                        b = min(b, T[i, j - 1])
                    if j < W - 1:
                        b = min(b, T[i, j + 1])
                    fij = f[i, j]
                    t = min(a + fij * dy, b + fij * dx)
                    if t > max(a, b):
                        qa = ax + ay
                        qb = -2.0 * (a * ay + b * ax)
                        qc = a * a * ay + b * b * ax - fij * fij
                        disc = qb * qb - 4.0 * qa * qc
                        if disc >= 0.0:
                            t2 = (-qb + np.sqrt(disc)) / (2.0 * qa)
                            if t2 >= max(a, b):
                                t = t2
                    if t < T[i, j]:
                        change = max(change, T[i, j] - t)
                        T[i, j] = t
        if change < 1e-12:
            break
    return T


def fast_sweep(
    slope: np.ndarray,
    domain: np.ndarray,
    seed_values: np.ndarray,
    pixel_size_mm: tuple[float, float],
    *,
    max_iter: int = 20,
) -> np.ndarray:
    """Solve ``|∇T| = slope`` inside `domain` with ``T = seed_values`` where finite.

    Parameters
    ----------
    slope : numpy.ndarray, shape (H, W)
        ``f >= 0``.
    domain : numpy.ndarray of bool
        Cells to solve.
    seed_values : numpy.ndarray
        Fixed values (the boundary), NaN elsewhere.
    pixel_size_mm : tuple of float
        ``(dx, dy)``.

    Returns
    -------
    numpy.ndarray
        ``T``; ``inf`` where unreachable.

    Examples
    --------
    >>> dom = np.ones((1, 5), bool); seed = np.full((1, 5), np.nan); seed[0, 0] = 0.0
    >>> dom[0, 0] = False
    >>> fast_sweep(np.ones((1, 5)), dom, seed, (1.0, 1.0)).tolist()
    [[0.0, 1.0, 2.0, 3.0, 4.0]]
    """
    fixed = np.isfinite(seed_values)
    T = np.where(fixed, seed_values, _INF).astype(np.float64)
    dom = np.ascontiguousarray(domain & ~fixed)
    out = _sweep(
        T, np.ascontiguousarray(slope, dtype=np.float64), dom, float(pixel_size_mm[0]),
        float(pixel_size_mm[1]), int(max_iter),
    )  # fmt: skip
    return np.where(out >= _INF / 2, np.inf, out)
