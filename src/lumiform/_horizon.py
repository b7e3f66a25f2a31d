"""Cast-shadow visibility of point emitters over a height map, from horizon maps (private).

A near light is a set of point emitters (the LEDs of a ring segment); a surface
point sees an emitter unless the height map rises above the straight line
between them. Marching every ray costs (pixels × emitters × steps). Instead the
*horizon* of every pixel is computed once per azimuth: the tangent of the
highest elevation at which the surface ahead is seen,

    h(P, φ) = max_{t > 0} (z(P + t u_φ) − z_P) / t,   u_φ = (cos φ, sin φ),

and an emitter at azimuth φ_e and elevation tangent s_e (from P) is visible
when ``s_e > h(P, φ_e)``, with h interpolated linearly between the two nearest
of the D azimuths. Along one line of pixels in direction u the horizons of all
its pixels are the tangents to the upper convex hull of the points ahead,
found in one backward sweep (monotone chain, O(n) per line) — the sweep of
Stewart (1998) without his angular sectors. Each image line of a direction is
a sheared row (or column) of pixels, so every pixel belongs to exactly one
line per direction; positions along the line are the pixels' exact
coordinates. Heights beyond the image are taken as below every rising ray.

Shared by the simulator (truth) and the near-light solver; the tests check it
against exact ray–box intersections.

Frame: x right (increasing column), y up (decreasing row), origin at the image
centre, z up from the base plane — the frame of :mod:`lumiform.sim` and
:mod:`lumiform.photometric.nearlight`.

References
----------
A. J. Stewart, "Fast horizon computation at all points of a terrain with
visibility and shading applications", IEEE Trans. Vis. Comput. Graph. 4(1),
82–93, 1998. https://doi.org/10.1109/2945.675650
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = ["DEFAULT_DIRECTIONS", "emitter_visibility", "horizon_slopes"]

#: Azimuths of the horizon maps. Against exact ray–box intersections (a 20 mm
#: cube, 0.2 mm pixels) 128 directions misjudge 0.24 % of (pixel, emitter)
#: pairs, no more than ray marching with 1-pixel steps (the pixel grid's own
#: limit); 64 misjudge 0.37 %, 32 0.75 %.
DEFAULT_DIRECTIONS = 128

#: Horizon of a pixel with nothing ahead of it (the image border).
_NOTHING = -1e30


@njit(cache=True, nogil=True)
def _sweep_line(zs, ss, out, hull_s, hull_z):  # pragma: no cover - compiled
    """Points in order of decreasing s: out[i] = max_{j < i} (z_j − z_i) / (s_j − s_i)."""
    top = -1
    for i in range(zs.shape[0]):
        s, z = ss[i], zs[i]
        # pop the nearest hull point while it lies on or below the line from
        # (s, z) to the next one (slopes compared without dividing: s_j > s)
        while top >= 1 and (hull_z[top] - z) * (hull_s[top - 1] - s) <= (hull_z[top - 1] - z) * (
            hull_s[top] - s
        ):
            top -= 1
        out[i] = (hull_z[top] - z) / (hull_s[top] - s) if top >= 0 else _NOTHING
        top += 1
        hull_s[top] = s
        hull_z[top] = z


@njit(parallel=True, cache=True)
def _horizons(height, x0, y0, dx, dy, azimuths):  # pragma: no cover - compiled
    H, W = height.shape
    D = azimuths.shape[0]
    out = np.empty((H, W, D), np.float32)
    for j in prange(D):
        ux, uy = np.cos(azimuths[j]), np.sin(azimuths[j])
        uc, ur = ux / dx, -uy / dy  # columns and rows per mm along u
        n_max = max(H, W)
        zs = np.empty(n_max)
        ss = np.empty(n_max)
        rr = np.empty(n_max, np.int64)
        cc = np.empty(n_max, np.int64)
        slope = np.empty(n_max)
        hs = np.empty(n_max)
        hz = np.empty(n_max)
        col_major = abs(uc) >= abs(ur)
        m = ur / uc if col_major else uc / ur  # minor steps per major step, |m| <= 1
        n_major = W if col_major else H
        n_minor = H if col_major else W
        forward = (uc if col_major else ur) > 0
        reach = int(np.ceil(abs(m) * n_major)) + 1
        for k in range(-reach, n_minor + reach):
            cnt = 0
            for t in range(n_major):
                a = n_major - 1 - t if forward else t  # start at the +u end
                b = k + int(np.floor(a * m + 0.5))
                if b < 0 or b >= n_minor:
                    continue
                r, c = (b, a) if col_major else (a, b)
                zs[cnt] = height[r, c]
                ss[cnt] = ux * (x0 + c * dx) + uy * (y0 - r * dy)
                rr[cnt] = r
                cc[cnt] = c
                cnt += 1
            if cnt:
                _sweep_line(zs[:cnt], ss[:cnt], slope, hs, hz)
                for i in range(cnt):
                    out[rr[i], cc[i], j] = slope[i]
    return out


@njit(parallel=True, cache=True)
def _visibility(height, x0, y0, dx, dy, horizons, emitters):  # pragma: no cover - compiled
    H, W, D = horizons.shape
    M = emitters.shape[0]
    out = np.ones((M, H, W), np.bool_)
    step = 2.0 * np.pi / D
    for r in prange(H):
        y = y0 - r * dy
        for c in range(W):
            highest = _NOTHING
            for j in range(D):
                highest = max(highest, horizons[r, c, j])
            if highest <= 0.0:
                continue  # nothing ahead rises above the point: every emitter is seen
            x = x0 + c * dx
            z = height[r, c]
            for e in range(M):
                vx, vy, vz = emitters[e, 0] - x, emitters[e, 1] - y, emitters[e, 2] - z
                lh = np.sqrt(vx * vx + vy * vy)
                if lh == 0.0:
                    continue  # straight above: no height map can block it
                rise = vz / lh
                if rise > highest:
                    continue
                f = np.arctan2(vy, vx) / step
                if f < 0.0:
                    f += D
                j0 = int(np.floor(f))
                w = f - j0
                j0 = j0 % D
                h = (1.0 - w) * horizons[r, c, j0] + w * horizons[r, c, (j0 + 1) % D]
                if rise <= h:
                    out[e, r, c] = False
    return out


def _origin(shape: tuple[int, int], pixel_size_mm: tuple[float, float]) -> tuple[float, float]:
    H, W = shape
    return -(W - 1) / 2.0 * pixel_size_mm[0], (H - 1) / 2.0 * pixel_size_mm[1]


def horizon_slopes(
    height_mm: np.ndarray,
    pixel_size_mm: tuple[float, float],
    *,
    n_directions: int = DEFAULT_DIRECTIONS,
    origin_mm: tuple[float, float] | None = None,
) -> np.ndarray:
    """Horizon tangents ``h(P, φ_j)`` at every pixel for ``φ_j = 2πj / D``.

    Parameters
    ----------
    height_mm : numpy.ndarray, shape (H, W)
        Finite heights in mm.
    pixel_size_mm : tuple of float
        ``(dx, dy)``.
    n_directions : int
        D, the number of azimuths (counted from +x toward +y).
    origin_mm : tuple of float, optional
        ``(x, y)`` of pixel ``[0, 0]``'s centre; default: the image centred on the axis.

    Returns
    -------
    numpy.ndarray, shape (H, W, D), float32
        Tangent of the horizon elevation toward ``φ_j`` at each pixel (the
        azimuths last, as the visibility test reads them); ``-1e30`` where
        nothing lies ahead.
    """
    z = np.ascontiguousarray(height_mm, dtype=np.float64)
    x0, y0 = _origin(z.shape, pixel_size_mm) if origin_mm is None else origin_mm
    azimuths = 2.0 * np.pi * np.arange(int(n_directions)) / int(n_directions)
    return _horizons(z, x0, y0, float(pixel_size_mm[0]), float(pixel_size_mm[1]), azimuths)


def emitter_visibility(
    height_mm: np.ndarray,
    pixel_size_mm: tuple[float, float],
    emitters_mm: np.ndarray,
    *,
    horizons: np.ndarray | None = None,
    n_directions: int = DEFAULT_DIRECTIONS,
) -> np.ndarray:
    """Which emitters each pixel's surface point sees over the height map.

    Parameters
    ----------
    height_mm : numpy.ndarray, shape (H, W)
        Finite heights in mm.
    pixel_size_mm : tuple of float
        ``(dx, dy)``.
    emitters_mm : numpy.ndarray, shape (M, 3)
        Emitter positions in mm, above the surface.
    horizons : numpy.ndarray, shape (H, W, D), optional
        Precomputed :func:`horizon_slopes` of the same map (reused across emitters).
    n_directions : int
        D when `horizons` is not given.

    Returns
    -------
    numpy.ndarray of bool, shape (M, H, W)
        True where the emitter is seen. Emitters behind the point's own
        tangent plane are mostly reported unseen too (the surface ahead hides
        them); shading clips them anyway (``max(n·v, 0)``).
    """
    z = np.ascontiguousarray(height_mm, dtype=np.float64)
    if horizons is None:
        horizons = horizon_slopes(z, pixel_size_mm, n_directions=n_directions)
    x0, y0 = _origin(z.shape, pixel_size_mm)
    return _visibility(
        z,
        x0,
        y0,
        float(pixel_size_mm[0]),
        float(pixel_size_mm[1]),
        np.ascontiguousarray(horizons, dtype=np.float32),
        np.ascontiguousarray(emitters_mm, dtype=np.float64),
    )
