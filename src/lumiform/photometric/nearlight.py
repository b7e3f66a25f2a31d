"""Near-light photometric stereo: the ring's own geometry, by alternating normals and heights.

A ring light a few centimetres above the part is not a distant light: every
pixel sees its own light direction and irradiance, which depend on the
unknown height. The model of the lights is a
:mod:`~lumiform.photometric.lightmodel` (an extended segmented ring, or point
LEDs); the solution alternates (Quéau et al. 2018, Sec. 5.1): with the heights
fixed every pixel's light vectors are known and ``m = ρ n`` follows by linear
least squares; with the normals fixed the heights follow by integration. The
loop runs coarse to fine, then the attached and cast shadows of every emitter
are modelled from the current heights, and hidden steps (a block's top, whose
walls the camera cannot see) are lifted to the height their cast shadows say.
The equations as implemented are in ``docs/methods/near_light.md``.

Frame (scene, mm): x to the right (increasing column), y up (decreasing row),
origin at the image centre, z up toward the camera from the base plane
``z = 0`` — the frame of :mod:`lumiform.sim`. The camera is orthographic:
pixel ``[i, j]`` sees the point ``(x_j, y_i, z[i, j])``.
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
from lumiform.errors import InputError
from lumiform.photometric._near_steps import (
    _COARSE,
    _SHADOW_TOL_MM,
    _alternate,
    _apply_levels,
    _border_band,
    _check_lights_above,
    _downsample,
    _Grid,
    _normals,
    _shadow_pass,
    _shadow_rounds,
    _table_pass,
    _upsample,
    coarse_grid,
)
from lumiform.photometric.lightmodel import LightField, PointLights, SegmentedRing, light_vectors
from lumiform.photometric.plateaus import PlateauOffset, find_plateaus

#: Largest number of alternations with per-emitter shadows (each time).
_SHADOW_ROUNDS = 6

#: Searches of a lifted plateau's height after the first (each after shadow rounds),
#: and the shadow rounds after each.
_PLATEAU_REFINEMENTS = 1
_PLATEAU_ROUNDS = 3

__all__ = [
    "NearLightResult",
    "PlateauOffset",
    "check_led_model",
    "check_light_positions",
    "led_factors",
    "solve_near",
]


@dataclass(frozen=True)
class NearLightResult:
    """Result of :func:`solve_near`. Arrays are read-only.

    Attributes
    ----------
    normals : numpy.ndarray, shape (H, W, 3)
        Unit normals (x right, y up, z toward the camera); NaN where not valid.
    albedo : numpy.ndarray, shape (H, W)
        ``ρ`` in image units per unit of the lights' intensities; NaN where not valid.
    height_mm : numpy.ndarray, shape (H, W), float64
        Height above the base plane in mm; NaN where not valid.
    residual : numpy.ndarray, shape (H, W)
        Root-mean-square difference between the images and the model at the
        final heights, in image units; NaN where not valid.
    valid : numpy.ndarray of bool, shape (H, W)
        Solved pixels: inside the mask, a well-conditioned light system,
        positive albedo and ``n_z > 1e-3``.
    iterations : int
        Alternations run at full resolution (normals + integration), shadow
        rounds included.
    converged : bool
        The last alternation changed no valid height by ``tol_mm`` or more.
    max_change_mm : float
        Largest height change of the last alternation.
    residual_rms : float
        RMS of `residual` over the valid pixels (image units).
    history : tuple of (float, float)
        ``(max_change_mm, residual_rms)`` of every full-resolution alternation.
    coarse_iterations : int
        Alternations of the coarse stage.
    shadow_rounds : int
        Alternations with per-emitter shadows.
    plateaus : tuple of PlateauOffset
        Regions tested for a hidden step.
    """

    normals: np.ndarray
    albedo: np.ndarray
    height_mm: np.ndarray
    residual: np.ndarray
    valid: np.ndarray
    iterations: int
    converged: bool
    max_change_mm: float
    residual_rms: float = float("nan")
    history: tuple[tuple[float, float], ...] = ()
    coarse_iterations: int = 0
    shadow_rounds: int = 0
    plateaus: tuple[PlateauOffset, ...] = ()

    def __post_init__(self) -> None:
        for name in ("normals", "albedo", "height_mm", "residual", "valid"):
            view = np.asarray(getattr(self, name)).view()
            view.flags.writeable = False
            object.__setattr__(self, name, view)


# --------------------------------------------------------------------------- validation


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
    """Light vectors of point LEDs at surface points, ``(N, K, 3)``.

    ``s_k(P) = (n_s·(−d_k))^μ d_k / r_k²`` with ``d_k`` the unit vector from P to
    light k and ``r_k`` the distance; the image is ``ρ φ_k max(n·s_k, 0)``.
    Points behind an LED (``n_s·(−d_k) <= 0``) get a zero vector.
    """
    lights = PointLights(positions_mm, led_axis=tuple(led_axis), anisotropy=anisotropy)
    return light_vectors(lights.emitter_set(), points_mm)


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


def _model(
    lights: Any, K: int, intensities: Any, led_axis: Any, anisotropy: Any
) -> LightField | SegmentedRing | PointLights:
    """The light model from `lights`: a LightField, a model, or point positions (K, 3)."""
    if isinstance(lights, LightField | SegmentedRing | PointLights) or hasattr(
        lights, "emitter_set"
    ):
        given = [
            name
            for name, value in (
                ("light_intensities", intensities),
                ("led_axis", led_axis),
                ("anisotropy", anisotropy),
            )
            if value is not None
        ]
        if given:
            raise InputError(
                f"{', '.join(f'`{g}`' for g in given)} apply to point-light positions only; "
                f"the {type(lights).__name__} given as `lights` already holds them. Drop them."
            )
        if int(lights.n_lights) != K:
            raise InputError(
                f"`lights` describes {lights.n_lights} lights but `images` holds {K} images."
            )
        return lights
    positions = check_light_positions(lights, count=K)
    axis, mu = check_led_model(
        (0.0, 0.0, -1.0) if led_axis is None else led_axis,
        1.0 if anisotropy is None else anisotropy,
    )
    phi = None
    if intensities is not None:
        phi = as_float(intensities, "light_intensities").astype(np.float64, copy=False)
        if phi.shape != (K,):
            raise InputError(
                f"`light_intensities` must have shape ({K},); got {shape_str(phi.shape)}."
            )
        check_finite(phi, "light_intensities")
    return PointLights(positions, intensities=phi, led_axis=tuple(axis), anisotropy=mu)


# --------------------------------------------------------------------------- the solver


def solve_near(
    images: Any,
    lights: Any,
    /,
    *,
    pixel_size_mm: Any,
    light_intensities: Any = None,
    mask: Any = None,
    base_mask: Any = None,
    led_axis: Any = None,
    anisotropy: float | None = None,
    base_height_mm: float = 0.0,
    iterations: int = 30,
    integration: str = "dct",
    tol_mm: float = 1e-3,
    shadows: bool = True,
    plateaus: bool = True,
    min_step_mm: float = 1.0,
    shadow_tol: float = 0.15,
) -> NearLightResult:
    """Near-light photometric stereo under a calibrated model of the lights.

    Parameters
    ----------
    images : array_like, shape (K, H, W)
        One gray image per light (K >= 3), any real dtype, linear in
        irradiance; not modified.
    lights : SegmentedRing, PointLights, LightField or array_like (K, 3)
        The lights: a calibrated ring (:func:`lumiform.calibrate.calibrate_segment_ring`),
        point LEDs, a :class:`~lumiform.photometric.lightmodel.LightField`
        tabulated from either (reused across images of one rig), or LED
        positions in mm (scene frame: x right, y up, origin at the image
        centre, z above the base plane), e.g. from
        :func:`lumiform.calibrate.lights.light_positions_from_chrome_spheres`.
    pixel_size_mm : float or tuple of float
        ``(dx, dy)`` of the orthographic camera.
    light_intensities : array_like, shape (K,), optional
        Point LEDs only: ``φ_k > 0`` (e.g. from
        :func:`lumiform.calibrate.lights.light_intensities_from_flat`); ones if None.
    mask : array_like of bool, shape (H, W), optional
        Pixels to solve; all if None.
    base_mask : array_like of bool, shape (H, W), optional
        Pixels known to lie on the base plane; they fix the integration constant
        (their median height is set to `base_height_mm`). Default: the outer 5 %
        border band (at least 2 px) inside `mask`.
    led_axis : array_like, shape (3,), optional
        Point LEDs only: principal direction ``n_s`` of every LED (unit);
        default straight down.
    anisotropy : float, optional
        Point LEDs only: lobe exponent μ >= 0 (default 1, a Lambertian emitter).
    base_height_mm : float
        Height of the base pixels.
    iterations : int
        Largest number of full-resolution alternations (>= 1).
    integration : str
        A method of :func:`lumiform.integrate.integrate_normals`.
    tol_mm : float
        Stop when no valid height changes by this much or more.
    shadows : bool
        Model each emitter's attached and cast shadows from the current heights
        (two extra alternations over the pixels a shadow reaches).
    plateaus : bool
        Look for hidden steps: a region bounded by albedo edges whose walls the
        camera cannot see (a block's top) is lifted to the height at which its
        cast shadows explain the images, when that height differs from the
        integrated one by more than `min_step_mm`.
    min_step_mm : float
        Smallest step a plateau may be lifted by.
    shadow_tol : float
        With K >= 4, an image darker than the others predict by more than this
        fraction of the pixel's mean is left out (a shadow) in the table passes.

    Returns
    -------
    NearLightResult
        Normals, albedo and residual in the images' float dtype (float32 stays
        float32; integers become float64); heights in float64 mm; iterations,
        convergence, residual history and plateaus.

    Raises
    ------
    InputError
        `images` not ``(K, H, W)`` with K >= 3 or not finite; lights, intensities,
        masks or options malformed, or options given that do not apply to the
        model; a light at or below the base or, during the iterations, at or
        below the surface's top (the message names the light); fewer than 3
        base pixels; no pixel can be solved.

    Notes
    -----
    The image model (Quéau et al. [1]_, Eq. 2.6, summed over the emitters
    of an extended light) is ``I_k(x) = ρ(x) Σ_e w_e (n_s·(−d_e))^μ
    max(n(x)·d_e, 0) / r_e²`` with ``d_e`` the unit vector from the surface
    point ``P(x) = (x_mm, y_mm, z(x))`` to emitter e. For a point that faces
    every emitter it is ``ρ n·V_k(P)`` (:mod:`~lumiform.photometric.lightmodel`).

    *Alternation* ([1]_ Sec. 5.1). With the heights fixed, ``V_k`` is read from
    the light field at every pixel and ``m = ρ n`` solves ``Σ_k (V_k·m − I_k)²``
    (with K >= 4 one shadowed image is left out, Barsky & Petrou [2]_); the
    normals are integrated into heights in mm and shifted so the base pixels sit
    at `base_height_mm`. The first passes run on images 4× smaller (block means)
    from the flat base; their heights start the full-resolution passes.

    *Shadows.* The per-emitter ``max(·, 0)`` and cast shadows: with horizon
    maps of the current heights (:mod:`lumiform._horizon`, on a 4× coarser
    grid) the emitters each pixel cannot see, or that lie behind its tangent
    plane, are removed from its light vectors, and m is solved from all K
    images; two alternations.

    *Plateaus.* Normals carry no trace of a vertical wall, so integration puts
    a block's top at the base's height. A region bounded by albedo edges
    (``|Δ ln ρ| > 0.2`` between neighbours) and off the image border whose
    surroundings are darker than the integrated surface explains (unexplained
    cast shadows) is lifted by the offset δ that minimises the residual of the
    pixels its shadows can reach, with every emitter's visibility over the
    lifted heights — the shadow cue of Kender & Smith [3]_ for an extended
    near light, in the least-squares form of the images.

    References
    ----------
    .. [1] Y. Quéau, B. Durix, T. Wu, D. Cremers, F. Lauze and J.-D. Durou,
       "LED-based photometric stereo: modeling, calibration and numerical
       solution", J. Math. Imaging Vis. 60, 313–340, 2018.
       https://doi.org/10.1007/s10851-017-0761-1
    .. [2] S. Barsky, M. Petrou, "The 4-source photometric stereo technique for
       three-dimensional surfaces in the presence of highlights and shadows",
       IEEE TPAMI 25(10), 2003. https://doi.org/10.1109/TPAMI.2003.1233898
    .. [3] J. R. Kender, E. M. Smith, "Shape from darkness: deriving surface
       information from dynamic shadows", Proc. ICCV 1987, 539–546.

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
    >>> bool(res.converged), bool(np.nanmax(np.abs(res.height_mm - 0.5)) < 0.002)
    (True, True)
    """
    stack, is_color = check_image_stack(images, "images", min_images=1)
    if is_color or stack.shape[0] < 3:
        raise InputError(
            f"`images` must have shape (K, H, W) with K >= 3 (gray; one image per light); "
            f"got {shape_str(stack.shape)}."
        )
    K, H, W = (int(v) for v in stack.shape)
    model = _model(lights, K, light_intensities, led_axis, anisotropy)
    dx, dy = _check_pixel_size(pixel_size_mm)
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
    step_min = check_positive(min_step_mm, "min_step_mm")
    drop_tol = check_positive(shadow_tol, "shadow_tol")
    emitters = model.emitter_set()
    _check_lights_above(emitters, z_base, "the base plane at z =")
    field = (
        model if isinstance(model, LightField) else LightField.from_model(model, (H, W), (dx, dy))
    )

    work = stack.astype(np.float64)
    grid = _Grid(-(W - 1) / 2 * dx, (H - 1) / 2 * dy, dx, dy)
    history: list[tuple[float, float]] = []
    levels: list[tuple[np.ndarray, float]] = []
    z = np.full((H, W), z_base)
    coarse_done: list[tuple[float, float]] = []
    change = np.inf
    rounds = 0
    found: tuple[PlateauOffset, ...] = ()
    factor = _COARSE if min(H, W) >= 64 * _COARSE else 1
    started = False
    if factor > 1:
        small = _downsample(work, factor)
        h, w = small.shape[1:]
        cgrid = coarse_grid(grid, factor)
        cregion = _downsample(region[None].astype(np.float64), factor)[0] == 1.0
        cbase = _downsample(base[None].astype(np.float64), factor)[0] > 0.5
        if int((cbase & cregion).sum()) >= 3:
            zc, _ = _alternate(
                small,
                cregion,
                cbase & cregion,
                cgrid,
                field,
                np.full((h, w), z_base),
                z_base,
                iterations=30,
                tol=10 * tol,
                method=integration,
                shadow_tol=drop_tol,
                levels=[],
                history=coarse_done,
            )
            if shadows:
                zc, _, _ = _shadow_rounds(
                    small,
                    cregion,
                    cbase & cregion,
                    cgrid,
                    field,
                    zc,
                    z_base,
                    integration,
                    drop_tol,
                    [],
                    coarse_done,
                    _SHADOW_ROUNDS,
                    10 * tol,
                )
            z = _upsample(zc, factor, (H, W))
            started = True
    if shadows:
        if not started:
            z, change = _alternate(
                work,
                region,
                base,
                grid,
                field,
                z,
                z_base,
                iterations=iterations,
                tol=tol,
                method=integration,
                shadow_tol=drop_tol,
                levels=levels,
                history=history,
            )
        # a few shadow rounds first: a hidden step leaves shadows that no round explains
        previous = change if not started else np.inf
        z, change, rounds = _shadow_rounds(
            work,
            region,
            base,
            grid,
            field,
            z,
            z_base,
            integration,
            drop_tol,
            levels,
            history,
            min(_PLATEAU_ROUNDS, iterations - len(history)),
            tol,
        )
        if rounds == 0:
            change = previous  # the budget went to the table passes
        if plateaus and rounds:
            found, new_levels = find_plateaus(
                work, z, region, grid, field, min_step_mm=step_min, shadow_tol=drop_tol
            )
            for refinement in range(_PLATEAU_REFINEMENTS + 1):
                if not new_levels:
                    break
                # lifts come as offsets from the present z: turn them into levels
                levels[:] = [
                    (weights, float(np.nanmean(z[weights == 1.0])) + offset)
                    for weights, offset in new_levels
                ]
                z = _apply_levels(z, levels)
                z, change, more = _shadow_rounds(
                    work,
                    region,
                    base,
                    grid,
                    field,
                    z,
                    z_base,
                    integration,
                    drop_tol,
                    levels,
                    history,
                    min(_PLATEAU_ROUNDS, max(iterations - len(history), 1)),
                    tol,
                )
                rounds += more
                if refinement == _PLATEAU_REFINEMENTS:
                    break
                refined, new_levels = find_plateaus(
                    work,
                    z,
                    region,
                    grid,
                    field,
                    min_step_mm=step_min,
                    shadow_tol=drop_tol,
                    known=levels,
                )
                found = tuple(
                    PlateauOffset(r.pixels, first.offset_mm + r.offset_mm, r.sigma_mm, True)
                    for r, first in zip(refined, found, strict=True)
                )
        if not levels and change >= max(tol, _SHADOW_TOL_MM) and len(history) < iterations:
            z, change, more = _shadow_rounds(
                work,
                region,
                base,
                grid,
                field,
                z,
                z_base,
                integration,
                drop_tol,
                levels,
                history,
                min(_SHADOW_ROUNDS - rounds, iterations - len(history)),
                tol,
            )
            rounds += more

    else:
        z, change = _alternate(
            work,
            region,
            base,
            grid,
            field,
            z,
            z_base,
            iterations=iterations,
            tol=tol,
            method=integration,
            shadow_tol=drop_tol,
            levels=levels,
            history=history,
        )

    # final normals, albedo and residual at the final heights
    m, res, _drop = _table_pass(work, z, region, grid, field, drop_tol)
    if shadows:
        n, _rho, good = _normals(m)
        m, res, _gains = _shadow_pass(work, z, n, good, region, grid, field, drop_tol)
    n, rho, good = _normals(m)
    valid = region & good & np.isfinite(z)
    dtype = stack.dtype
    normals = np.full((H, W, 3), np.nan, dtype=dtype)
    albedo = np.full((H, W), np.nan, dtype=dtype)
    res_map = np.full((H, W), np.nan, dtype=dtype)
    normals[valid] = n[valid]
    albedo[valid] = rho[valid]
    res_map[valid] = res[valid]
    height = np.where(valid, z, np.nan)
    return NearLightResult(
        normals=normals,
        albedo=albedo,
        height_mm=height,
        residual=res_map,
        valid=valid,
        iterations=len(history),
        converged=change < tol,
        max_change_mm=change,
        residual_rms=float(np.sqrt(np.mean(res[valid] ** 2))) if valid.any() else float("nan"),
        history=tuple(history),
        coarse_iterations=len(coarse_done),
        shadow_rounds=rounds,
        plateaus=found,
    )
