"""Heights from cast shadows: the step an orthographic photometric-stereo rig cannot see.

A vertical wall is invisible to a camera looking straight down, so its normals
never reach the images and normal integration cannot recover the height of a
box (the seed thesis could not measure its 20 mm cube's height, §6, Table 9).
The wall's cast shadow can: under a distant light of elevation ``e`` a rim at
height ``h`` above the surface that receives its shadow throws a shadow of
length ``L = h / tan e`` along the light's azimuth (Kender & Smith 1987), so

    h = L · tan e,   tan e = l_z / ‖(l_x, l_y)‖.

Per light, a pixel is in cast shadow where it is much darker than under the
brightest light (``I_k < ratio · max_j I_j``). From each shadowed pixel the
image is walked toward the light until the first lit pixel — the occluding rim.
For every rim pixel the farthest shadowed pixel (the shadow's tip) gives ``L``
as the distance between the two pixel centres: the rim's true edge lies on
average half a pixel beyond the rim pixel's centre and the true tip half a
pixel beyond the tip's centre, so the two half pixels cancel on average.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform._checks import check_image_stack, check_mask, check_positive, check_unit_vectors
from lumiform.errors import InputError

__all__ = ["ShadowHeights", "heights_from_shadows"]


@dataclass(frozen=True)
class ShadowHeights:
    """Result of :func:`heights_from_shadows`.

    Attributes
    ----------
    height_mm : float
        Median rim height over all lights that cast a usable shadow; NaN when
        none did.
    per_light_mm : numpy.ndarray, shape (K,)
        Median rim height from each light's shadows (NaN where it cast none).
    tips_per_light : numpy.ndarray, shape (K,), int
        Number of rim pixels whose shadow tip was used, per light.
    shadow : numpy.ndarray, shape (K, H, W), bool
        Cast-shadow mask per light.
    rim : numpy.ndarray, shape (K, H, W), bool
        Lit pixels that bound a usable shadow on the light's side (the occluder's
        edge), per light.
    """

    height_mm: float
    per_light_mm: np.ndarray
    tips_per_light: np.ndarray
    shadow: np.ndarray
    rim: np.ndarray


def _walk_to_light(
    shadow: np.ndarray, step_rc: tuple[float, float], max_steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every shadowed pixel, the steps to the first lit pixel toward the light.

    Returns the shadowed pixels' flat indices, their step counts and the flat index
    of the lit pixel reached (−1 when the walk left the image first).
    """
    H, W = shadow.shape
    start = np.flatnonzero(shadow)
    rows0, cols0 = np.divmod(start, W)
    steps = np.zeros(start.size, dtype=np.int64)
    exit_index = np.full(start.size, -1, dtype=np.int64)
    todo = np.arange(start.size)
    for s in range(1, max_steps + 1):
        if todo.size == 0:
            break
        r = np.rint(rows0[todo] + s * step_rc[0]).astype(np.int64)
        c = np.rint(cols0[todo] + s * step_rc[1]).astype(np.int64)
        inside = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        lit = np.zeros(todo.size, dtype=bool)
        lit[inside] = ~shadow[r[inside], c[inside]]
        done = lit
        steps[todo[done]] = s
        exit_index[todo[done]] = r[done] * W + c[done]
        todo = todo[inside & ~done]
    return start, steps, exit_index


def heights_from_shadows(
    images: Any,
    light_dirs: Any,
    /,
    *,
    pixel_size_mm: tuple[float, float],
    mask: Any = None,
    shadow_ratio: float = 0.25,
    min_length_px: int = 3,
) -> ShadowHeights:
    """Height of occluding rims above the surface that receives their cast shadows.

    Parameters
    ----------
    images : array_like, shape (K, H, W)
        One image per distant light, linear in irradiance.
    light_dirs : array_like, shape (K, 3)
        Unit directions toward the lights (x right, y up, z toward the camera),
        e.g. from :func:`lumiform.calibrate.lights_from_chrome_sphere`.
    pixel_size_mm : tuple of float
        ``(dx, dy)`` on the surface receiving the shadows.
    mask : array_like of bool, shape (H, W), optional
        Pixels that may be shadow or rim (default: all).
    shadow_ratio : float
        A pixel is in light k's cast shadow when ``I_k < shadow_ratio ·
        max_j I_j``.
    min_length_px : int
        Shadows shorter than this (in steps) are ignored: they are too short to
        measure, or noise.

    Returns
    -------
    ShadowHeights

    Raises
    ------
    InputError
        Shapes that disagree, NaN, lights that point straight down the axis (no
        shadow length to measure) or below the horizon.

    Notes
    -----
    The shadow's tip must fall on a surface at the height of the shadow's
    root (a flat base), and the light must be distant (the heights would need
    the per-pixel direction of a near light). Each light's result is the median
    over its rim pixels, so a few jagged tips do not move it.

    References
    ----------
    .. [1] J. R. Kender, E. M. Smith, "Shape from darkness: deriving surface
       information from dynamic shadows", Proc. ICCV 1987, pp. 539–546.

    Examples
    --------
    A 2 mm step on the left third of a flat base. Lit from the left at 45° it
    throws a 2 mm (10 px) shadow onto the base to its right; the lights from
    the right and from above cast none that can be measured:

    >>> import numpy as np
    >>> z = np.zeros((20, 60)); z[:, :20] = 2.0
    >>> lights = np.array([[0.7071, 0, 0.7071], [-0.7071, 0, 0.7071], [0, 0.7071, 0.7071]])
    >>> images = np.ones((3, 20, 60))
    >>> images[1][:, 20:30] = 0.0   # the step's shadow, 10 px = 2 mm at 0.2 mm/px
    >>> res = heights_from_shadows(images, lights, pixel_size_mm=(0.2, 0.2))
    >>> round(res.height_mm, 3), int(res.tips_per_light[1])
    (2.0, 20)
    """
    stack, is_color = check_image_stack(images, "images", min_images=1)
    if is_color:
        raise InputError("`images` must be gray (K, H, W) for shadow heights; convert first.")
    K, H, W = stack.shape
    dirs = check_unit_vectors(light_dirs, "light_dirs", count=K)
    dx = check_positive(pixel_size_mm[0], "pixel_size_mm[0]")
    dy = check_positive(pixel_size_mm[1], "pixel_size_mm[1]")
    region = check_mask(mask, (H, W))
    ratio = check_positive(shadow_ratio, "shadow_ratio")
    if ratio >= 1:
        raise InputError(f"`shadow_ratio` must be in (0, 1); got {shadow_ratio}.")
    brightest = stack.max(axis=0)
    lit_somewhere = brightest > 0
    per_light = np.full(K, np.nan)
    tips = np.zeros(K, dtype=np.int64)
    shadows = np.zeros((K, H, W), dtype=bool)
    rims = np.zeros((K, H, W), dtype=bool)
    for k in range(K):
        lx, ly, lz = dirs[k]
        horizontal = float(np.hypot(lx, ly))
        if lz <= 0:
            raise InputError(f"`light_dirs[{k}]` is at or below the horizon (z = {lz:.3g}).")
        if horizontal < 1e-6:
            continue  # straight above: no cast shadow to measure
        shadow = region & lit_somewhere & (stack[k] < ratio * brightest)
        shadows[k] = shadow
        # one step = the larger of the row/col moves is one pixel
        ux, uy = lx / horizontal, ly / horizontal
        scale = 1.0 / max(abs(ux), abs(uy))
        step_rc = (-uy * scale, ux * scale)  # y up: +y is toward row 0
        step_mm = float(np.hypot(ux * scale * dx, uy * scale * dy))
        start, steps, exit_index = _walk_to_light(shadow, step_rc, max(H, W))
        ok = (exit_index >= 0) & region.ravel()[np.clip(exit_index, 0, None)]
        if not ok.any():
            continue
        start, steps, exit_index = start[ok], steps[ok], exit_index[ok]
        # the tip of each rim pixel's shadow, and the tip must be followed by lit surface
        order = np.lexsort((-steps, exit_index))
        first = np.ones(order.size, dtype=bool)
        first[1:] = exit_index[order][1:] != exit_index[order][:-1]
        tip_pixel, tip_steps, rim_pixel = (
            start[order][first],
            steps[order][first],
            exit_index[order][first],
        )
        r_tip, c_tip = np.divmod(tip_pixel, W)
        r_next = np.rint(r_tip - step_rc[0]).astype(np.int64)
        c_next = np.rint(c_tip - step_rc[1]).astype(np.int64)
        inside = (r_next >= 0) & (r_next < H) & (c_next >= 0) & (c_next < W)
        ends_lit = np.zeros(tip_pixel.size, dtype=bool)
        ends_lit[inside] = (
            ~shadow[r_next[inside], c_next[inside]] & region[r_next[inside], c_next[inside]]
        )
        usable = ends_lit & (tip_steps >= min_length_px)
        if not usable.any():
            continue
        tan_e = lz / horizontal
        per_light[k] = float(np.median(tip_steps[usable] * step_mm * tan_e))
        tips[k] = int(usable.sum())
        rims[k].ravel()[rim_pixel[usable]] = True
    found = np.isfinite(per_light)
    height = float(np.median(per_light[found])) if found.any() else float("nan")
    return ShadowHeights(height, per_light, tips, shadows, rims)
