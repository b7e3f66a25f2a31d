"""Near-light photometric stereo: calibrated LED point sources with inverse-square falloff.

A ring light a few centimetres from the part is not a distant light: every
pixel sees its own light direction and irradiance. This module implements the
LED model and the alternating solution of Quéau et al. (2018): given the
heights, each pixel's light vectors are known and ``ρ n`` follows by linear
least squares; given the normals, the heights follow by integration; repeat.
The equations as implemented are in ``docs/methods/near_light.md``.

Frame (scene, mm): x to the right (increasing column), y up (decreasing row),
origin at the image centre on the base plane, z up toward the camera from the
base plane ``z = 0`` — the frame of :mod:`lumiform.sim`. The camera is
orthographic: pixel ``[i, j]`` sees the point ``(x_j, y_i, z[i, j])``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform import integrate
from lumiform._checks import (
    as_float,
    check_choice,
    check_finite,
    check_image_stack,
    check_mask,
    check_positive,
    shape_str,
)
from lumiform._grid import grid_mm
from lumiform.errors import InputError

__all__ = [
    "NearLightResult",
    "check_led_model",
    "check_light_positions",
    "led_factors",
    "solve_near",
]

#: Pixels whose normal has ``n_z`` at or below this are not integrated (as in
#: :mod:`lumiform.integrate`).
_MIN_NZ = 1e-3

#: A pixel's 3×3 normal matrix must have reciprocal condition above this.
_MIN_RCOND = 1e-6


@dataclass(frozen=True)
class NearLightResult:
    """Result of :func:`solve_near`. Arrays are read-only.

    Attributes
    ----------
    normals : numpy.ndarray, shape (H, W, 3)
        Unit normals (x right, y up, z toward the camera); NaN where not valid.
    albedo : numpy.ndarray, shape (H, W)
        ``ρ`` in image units per unit of the light intensities; NaN where not valid.
    height_mm : numpy.ndarray, shape (H, W), float64
        Height above the base plane in mm; NaN where not valid.
    residual : numpy.ndarray, shape (H, W)
        Root-mean-square difference between the images and the model at the
        final heights, in image units; NaN where not valid.
    valid : numpy.ndarray of bool, shape (H, W)
        Solved pixels: inside the mask, a well-conditioned light system,
        positive albedo and ``n_z > 1e-3``.
    iterations : int
        Alternations run (normals + integration).
    converged : bool
        The last alternation changed no valid height by ``tol_mm`` or more.
    max_change_mm : float
        Largest height change of the last alternation.
    """

    normals: np.ndarray
    albedo: np.ndarray
    height_mm: np.ndarray
    residual: np.ndarray
    valid: np.ndarray
    iterations: int
    converged: bool
    max_change_mm: float

    def __post_init__(self) -> None:
        for name in ("normals", "albedo", "height_mm", "residual", "valid"):
            view = np.asarray(getattr(self, name)).view()
            view.flags.writeable = False
            object.__setattr__(self, name, view)


def check_light_positions(light_positions_mm: Any, *, count: int | None = None) -> np.ndarray:
    """Validate point-light positions ``(K, 3)`` in mm and return them as float64."""
    arr = as_float(light_positions_mm, "light_positions_mm").astype(np.float64, copy=False)
    if arr.ndim != 2 or arr.shape[1] != 3 or (count is not None and arr.shape[0] != count):
        want = f"({count}, 3)" if count is not None else "(K, 3)"
        raise InputError(
            f"`light_positions_mm` must have shape {want} (one position per image); "
            f"got {shape_str(arr.shape)}."
        )
    check_finite(arr, "light_positions_mm")
    return arr


def check_led_model(led_axis: Any, anisotropy: float) -> tuple[np.ndarray, float]:
    """Validate the LED principal direction (unit 3-vector) and the lobe exponent μ >= 0."""
    axis = as_float(led_axis, "led_axis").astype(np.float64, copy=False)
    if axis.shape != (3,):
        raise InputError(f"`led_axis` must have shape (3,); got {shape_str(axis.shape)}.")
    check_finite(axis, "led_axis")
    norm = float(np.linalg.norm(axis))
    if abs(norm - 1.0) > 1e-3:
        raise InputError(f"`led_axis` must be a unit vector; got length {norm:.6g}.")
    mu = check_positive(anisotropy, "anisotropy", allow_zero=True)
    return axis / norm, mu


def led_factors(
    points_mm: np.ndarray, positions_mm: np.ndarray, led_axis: np.ndarray, anisotropy: float
) -> np.ndarray:
    """Light vectors of the LED model at surface points, ``(N, K, 3)``.

    ``s_k(P) = (n_s·(−d_k))^μ d_k / r_k²`` with ``d_k`` the unit vector from P to
    light k and ``r_k`` the distance; the image is ``ρ φ_k max(n·s_k, 0)``.
    Points behind an LED (``n_s·(−d_k) <= 0``) get a zero vector.
    """
    v = positions_mm[None, :, :] - points_mm[:, None, :]
    dist2 = np.einsum("nki,nki->nk", v, v)
    dist = np.sqrt(dist2)
    facing = np.clip(-(v @ led_axis) / dist, 0.0, None)
    gain = facing**anisotropy if anisotropy != 1.0 else facing
    return v * (gain / (dist2 * dist))[:, :, None]


def _check_pixel_size(pixel_size_mm: Any) -> tuple[float, float]:
    values = np.atleast_1d(np.asarray(pixel_size_mm, dtype=object))
    if values.shape not in ((1,), (2,)):
        raise InputError(
            f"`pixel_size_mm` must be a number or a pair (dx, dy); got {pixel_size_mm!r}."
        )
    return (
        check_positive(values[0], "pixel_size_mm"),
        check_positive(values[-1], "pixel_size_mm"),
    )


def _border_band(shape: tuple[int, int]) -> np.ndarray:
    """The outer 5 % of the image (at least 2 px) on all four sides."""
    H, W = shape
    width = max(2, round(0.05 * min(H, W)))
    band = np.ones(shape, dtype=bool)
    band[width : H - width, width : W - width] = False
    return band


def _check_lights_above(positions: np.ndarray, top_mm: float, where: str) -> None:
    low = positions[:, 2] <= top_mm
    if low.any():
        k = int(np.argmax(low))
        raise InputError(
            f"light {k} at {np.round(positions[k], 2).tolist()} mm is not above the surface: "
            f"its z = {positions[k, 2]:g} mm <= {where} {top_mm:g} mm. Near-light photometric "
            "stereo needs every LED above the part (scene frame: z up from the base plane); "
            "check the calibration and the sign of z."
        )


def _solve_normals(
    values: np.ndarray,
    points: np.ndarray,
    positions: np.ndarray,
    phi: np.ndarray,
    led_axis: np.ndarray,
    anisotropy: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-pixel least squares for m = ρn: returns m (N, 3), residual (N,), ok (N,)."""
    lights = led_factors(points, positions, led_axis, anisotropy) * phi[None, :, None]
    normal_matrix = np.einsum("nki,nkj->nij", lights, lights)
    rhs = np.einsum("nki,nk->ni", lights, values)
    # Reciprocal condition from the eigenvalues of the symmetric 3×3 systems.
    eig = np.linalg.eigvalsh(normal_matrix)
    ok = eig[:, 0] > _MIN_RCOND * np.maximum(eig[:, 2], 1e-300)
    safe = np.where(ok[:, None, None], normal_matrix, np.eye(3)[None])
    m = np.linalg.solve(safe, rhs[:, :, None])[:, :, 0]
    model = np.einsum("nki,ni->nk", lights, m)
    residual = np.sqrt(np.mean((values - model) ** 2, axis=1))
    return m, residual, ok


def solve_near(
    images: Any,
    light_positions_mm: Any,
    /,
    *,
    pixel_size_mm: Any,
    light_intensities: Any = None,
    mask: Any = None,
    base_mask: Any = None,
    led_axis: Any = (0.0, 0.0, -1.0),
    anisotropy: float = 1.0,
    base_height_mm: float = 0.0,
    iterations: int = 30,
    integration: str = "dct",
    tol_mm: float = 1e-3,
) -> NearLightResult:
    """Near-light photometric stereo with calibrated LED positions (Quéau et al. 2018).

    Parameters
    ----------
    images : array_like, shape (K, H, W)
        One gray image per light (K >= 3), any real dtype, linear in
        irradiance; not modified.
    light_positions_mm : array_like, shape (K, 3)
        LED positions in mm, scene frame (x right, y up, origin at the image
        centre, z above the base plane), e.g. from
        :func:`lumiform.calibrate.lights.light_positions_from_chrome_spheres`.
    pixel_size_mm : float or tuple of float
        ``(dx, dy)`` of the orthographic camera.
    light_intensities : array_like, shape (K,), optional
        Relative intensities ``φ_k > 0`` (e.g. from
        :func:`lumiform.calibrate.lights.light_intensities_from_flat`); ones if None.
    mask : array_like of bool, shape (H, W), optional
        Pixels to solve; all if None.
    base_mask : array_like of bool, shape (H, W), optional
        Pixels known to lie on the base plane; they fix the integration constant
        (their median height is set to `base_height_mm`). Default: the outer 5 %
        border band (at least 2 px) inside `mask`.
    led_axis : array_like, shape (3,)
        Principal direction ``n_s`` of every LED (unit); default straight down.
    anisotropy : float
        LED lobe exponent μ >= 0 (1 = Lambertian emitter).
    base_height_mm : float
        Height of the base pixels.
    iterations : int
        Largest number of alternations (>= 1).
    integration : str
        A method of :func:`lumiform.integrate.integrate_normals`.
    tol_mm : float
        Stop when no valid height changes by this much or more.

    Returns
    -------
    NearLightResult
        Normals, albedo and residual in the images' float dtype (float32 stays
        float32; integers become float64); heights in float64 mm.

    Raises
    ------
    InputError
        `images` not ``(K, H, W)`` with K >= 3 or not finite; positions,
        intensities, masks or options malformed; a light at or below the base or,
        during the iterations, at or below the surface's top (the message names
        the light); fewer than 3 base pixels; no pixel can be solved.

    Notes
    -----
    The model is Eq. (2.6) of Quéau et al. [1]_ for an orthographic camera:

    ``I_k(x) = ρ(x) φ_k (n_s·(−d_k))^μ max(n(x)·d_k, 0) / ‖S_k − P(x)‖²``,
    ``d_k = (S_k − P(x)) / ‖S_k − P(x)‖``, ``P(x) = (x_mm, y_mm, z(x))``.

    Their first numerical solution (Sec. 5.1) alternates: with the heights
    fixed, ``s_k(x) = φ_k (n_s·(−d_k))^μ d_k / r_k²`` is known and
    ``m = ρ n`` solves the per-pixel linear least squares ``Σ_k (s_k·m − I_k)²``
    (batched 3×3 normal equations); ``n = m/‖m‖``, ``ρ = ‖m‖``. The normals are
    then integrated into heights in mm (:func:`lumiform.integrate.integrate_normals`
    with ``spacing = pixel_size_mm``) and shifted so the base pixels sit at
    `base_height_mm`. The first pass starts from the flat base, so it is the
    distant-light solution corrected for the LEDs' positions at the base; the
    alternation is observed to converge in a handful of passes, which [1]_ also
    reports (without proof). ``max(·, 0)`` is not modelled (attached and cast
    shadows bias the pixels they touch, as in least-squares distant PS).

    References
    ----------
    .. [1] Y. Quéau, B. Durix, T. Wu, D. Cremers, F. Lauze and J.-D. Durou,
       "LED-based photometric stereo: modeling, calibration and numerical
       solution", J. Math. Imaging Vis. 60, 313–340, 2018.
       https://doi.org/10.1007/s10851-017-0761-1

    Examples
    --------
    A flat plane 0.5 mm above the base (the base band given as the whole image
    with ``base_height_mm=0.5``), lit by three LEDs 50 mm up:

    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((32, 32), (1.0, 1.0))
    >>> lights = np.array([[40.0, 0, 50], [-20, 35, 50], [-20, -35, 50]])
    >>> points = np.stack([x, y, np.full_like(x, 0.5)], axis=-1).reshape(-1, 3)
    >>> s = led_factors(points, lights, np.array([0.0, 0, -1]), 1.0)
    >>> images = np.moveaxis(s[:, :, 2].reshape(32, 32, 3), -1, 0) * 1e4
    >>> res = solve_near(images, lights, pixel_size_mm=1.0, base_height_mm=0.5)
    >>> bool(res.converged), round(float(np.nanmax(np.abs(res.height_mm - 0.5))), 6)
    (True, 0.0)
    """
    stack, is_color = check_image_stack(images, "images", min_images=1)
    if is_color or stack.shape[0] < 3:
        raise InputError(
            f"`images` must have shape (K, H, W) with K >= 3 (gray; one image per light); "
            f"got {shape_str(stack.shape)}."
        )
    K, H, W = (int(v) for v in stack.shape)
    positions = check_light_positions(light_positions_mm, count=K)
    axis, mu = check_led_model(led_axis, anisotropy)
    dx, dy = _check_pixel_size(pixel_size_mm)
    if light_intensities is None:
        phi = np.ones(K)
    else:
        phi = as_float(light_intensities, "light_intensities").astype(np.float64, copy=False)
        if phi.shape != (K,):
            raise InputError(
                f"`light_intensities` must have shape ({K},); got {shape_str(phi.shape)}."
            )
        check_finite(phi, "light_intensities")
        if not np.all(phi > 0):
            raise InputError(f"`light_intensities` must be > 0; got {np.round(phi, 6).tolist()}.")
    region = check_mask(mask, (H, W), "mask")
    base = (
        _border_band((H, W)) if base_mask is None else check_mask(base_mask, (H, W), "base_mask")
    )
    base = base & region
    if int(base.sum()) < 3:
        raise InputError(
            f"the base pixels (`base_mask` inside `mask`) number {int(base.sum())}; at least 3 "
            "are needed to fix the height of the base plane."
        )
    z_base = float(base_height_mm)
    if not np.isfinite(z_base):
        raise InputError(f"`base_height_mm` must be finite; got {base_height_mm!r}.")
    if (
        isinstance(iterations, bool)
        or not isinstance(iterations, int | np.integer)
        or iterations < 1
    ):
        raise InputError(f"`iterations` must be an integer >= 1; got {iterations!r}.")
    check_choice(integration, integrate.METHODS, "integration")
    tol = check_positive(tol_mm, "tol_mm")
    _check_lights_above(positions, z_base, "the base plane at z =")

    x, y = grid_mm((H, W), (dx, dy))
    values = stack[:, region].astype(np.float64).T  # (N, K)
    xy = np.stack([x[region], y[region]], axis=1)
    z = np.full(xy.shape[0], z_base)
    height = np.full((H, W), np.nan)
    change = np.inf
    done = 0
    for _ in range(iterations):
        done += 1
        points = np.column_stack([xy, z])
        m, residual, ok = _solve_normals(values, points, positions, phi, axis, mu)
        rho = np.linalg.norm(m, axis=1)
        good = ok & (rho > 0)
        n = m / np.where(good, rho, 1.0)[:, None]
        good &= n[:, 2] > _MIN_NZ
        if not good.any():
            raise InputError(
                "no pixel could be solved: every pixel's light system is degenerate or dark "
                "(check that the images are lit and the positions belong to them)."
            )
        valid = np.zeros((H, W), dtype=bool)
        valid[region] = good
        normals_full = np.zeros((H, W, 3))
        normals_full[valid] = n[good]
        z_full = integrate.integrate_normals(
            normals_full, mask=valid, method=integration, spacing=(dx, dy)
        )
        on_base = base & valid
        if int(on_base.sum()) < 3:
            raise InputError(
                f"only {int(on_base.sum())} base pixels could be solved; at least 3 are needed "
                "to fix the height of the base plane. Pass a `base_mask` on the lit base."
            )
        z_full += z_base - float(np.median(z_full[on_base]))
        z_new = np.where(good, z_full[region], z)  # unsolved pixels keep their height
        change = float(np.max(np.abs(z_new - z)[good]))
        z = z_new
        height = z_full
        _check_lights_above(positions, float(np.nanmax(height)), "the surface's top at z =")
        if change < tol:
            break

    # Final pass at the final heights: normals, albedo, residual consistent with them.
    points = np.column_stack([xy, z])
    m, residual, ok = _solve_normals(values, points, positions, phi, axis, mu)
    rho = np.linalg.norm(m, axis=1)
    good = ok & (rho > 0)
    n = m / np.where(good, rho, 1.0)[:, None]
    good &= n[:, 2] > _MIN_NZ
    valid = np.zeros((H, W), dtype=bool)
    valid[region] = good & np.isfinite(height[region])
    dtype = stack.dtype
    normals = np.full((H, W, 3), np.nan, dtype=dtype)
    albedo = np.full((H, W), np.nan, dtype=dtype)
    res_map = np.full((H, W), np.nan, dtype=dtype)
    sel = valid[region]
    normals[valid] = n[sel]
    albedo[valid] = rho[sel]
    res_map[valid] = residual[sel]
    height = np.where(valid, height, np.nan)
    return NearLightResult(
        normals=normals,
        albedo=albedo,
        height_mm=height,
        residual=res_map,
        valid=valid,
        iterations=done,
        converged=change < tol,
        max_change_mm=change,
    )
