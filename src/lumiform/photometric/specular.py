"""Photometric stereo with highlights: the ``"specular"`` solver of ``photometric.solve``.

A highlight adds to the diffuse value of the lights near the mirror direction of the
surface: at a point with normal ``n`` the specular lobe of light ``k`` grows with
``n·h_k``, ``h_k`` the half vector between the light and the camera. So the lights of a
pixel can be ranked from the least to the most specular *before* knowing which of them
carry a highlight, and the contaminated ones are the end of that order. ``"specular"``
fits each pixel to the least specular half of its lights and adds the others in order
while they agree with the fit; a pixel keeps at least four lights however many carry a
highlight. The per-pixel test needs the noise level, and the diffuse reflection of real
surfaces falls below Lambert's cosine toward grazing light; both are estimated from all
pixels together (an even sample of them), so each pixel's fit uses the other pixels'
information.

Per pixel (the compiled kernel :mod:`lumiform.photometric._specular_kernel`):

1. *shadows*: a measurement at most ``DARK_FRACTION`` (2 %) of the pixel's median is dark
   and not used (as ``"robust"``);
2. *order normal*: least squares over the non-dark measurements minus the darkest 30 % and
   brightest 20 % (the start of ``"robust"``);
3. *diffuse falloff*: each measurement divided by ``f(n·l) = 1 − a (1 − n·l)³`` at the
   order normal (``a = 0``: Lambert; ``a`` estimated, below);
4. *order*: the lit non-dark lights sorted by ``n·h``, least specular first;
5. *forward search*: least squares over the first ``max(4, ⌊K/2⌋)``; then each further
   light, in order, is added when ``|I − ρ n·l| <= c σ ρ sqrt(1 + lᵀA⁻¹l)`` (the spread
   of a prediction from the fit, ``A = Σ l lᵀ`` over the lights in it; ``c =
   OUTLIER_CUTOFF``), and the fit is updated;
6. *final check*: every lit light is tested against that fit (lights in it with
   ``sqrt(1 − lᵀA⁻¹l)``, the others with ``sqrt(1 + lᵀA⁻¹l)``) and the pixel is refitted
   to the ones that pass, unless they cannot be solved.

Over all pixels (an even sample of at most ``SCALE_SAMPLE`` of them, solved first):

* *noise* ``σ``: 1.4826 × the median of the standardised residuals ``|r| / (ρ sqrt(1 −
  h))`` of the inliers of over-determined pixels, first of the start sets alone (the least
  specular lights, so that a highlight at every pixel does not inflate it), then
  re-estimated over ``SCALE_ROUNDS`` solves of the sample;
* *falloff* ``a``: the value of ``FALLOFF_GRID`` whose solve of the sample gives the
  smallest noise estimate, refined by a parabola through its neighbours. A falloff of
  this form is what Fresnel transmission does to the diffuse light of a dielectric (Wolff
  1994); it is one number for the whole image, estimated only toward darkening, and ``a
  = 0`` (Lambert) where the data do not ask for more.

References
----------
.. [1] S. Ikehata, D. Wipf, Y. Matsushita, K. Aizawa, "Robust photometric stereo using
   sparse regression", CVPR 2012. DOI 10.1109/CVPR.2012.6247691
.. [2] S. Ikehata, D. Wipf, Y. Matsushita, K. Aizawa, "Photometric stereo using sparse
   Bayesian regression for general diffuse surfaces", IEEE TPAMI 36(9), 2014.
   DOI 10.1109/TPAMI.2014.2299798
.. [3] L. Wu, A. Ganesh, B. Shi, Y. Matsushita, Y. Wang, Y. Ma, "Robust photometric stereo
   via low-rank matrix completion and recovery", ACCV 2010.
   DOI 10.1007/978-3-642-19318-7_55
.. [4] A. C. Atkinson, M. Riani, "Robust Diagnostic Regression Analysis", Springer 2000
   (the forward search). DOI 10.1007/978-1-4612-1160-0
.. [5] L. B. Wolff, "Diffuse-reflectance model for smooth dielectric surfaces", JOSA A
   11(11), 1994. DOI 10.1364/JOSAA.11.002956
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiform.errors import InputError
from lumiform.photometric import _kernels as _ps_kernels
from lumiform.photometric import _specular_kernel as _kernel

__all__ = [
    "FALLOFF_GRID",
    "MIN_LIGHTS",
    "SpecularSchedule",
    "specular_schedule",
]

#: Fewest lights: the fit starts from four and needs lights beyond them to test.
MIN_LIGHTS = 6
#: The first fit takes this fraction of the lit lights (least specular first), at least
#: :data:`MIN_START`.
START_FRACTION = 0.5
MIN_START = 4
#: The shadow rule and the trimmed start of ``"robust"`` (the same values as there).
DARK_FRACTION = 0.02
TRIM_DARK, TRIM_BRIGHT = 0.3, 0.2
MIN_LIGHTS_TO_TRIM = 6
#: A light joins the fit when its residual is within this many standard deviations.
OUTLIER_CUTOFF = 2.5
#: Bound on ``det / (trace/3)³`` of ``Σ l lᵀ`` (``MIN_LIGHT_CONDITION²`` of ``"robust"``).
MIN_CONDITION_SQ = 1e-6
#: Floor of the noise estimate, relative to the albedo (noise-free data give 0).
MIN_RELATIVE_SCALE = 1e-6
#: Pixels sampled (evenly) for the noise and the falloff.
SCALE_SAMPLE = 1 << 12
#: Solves of the sample that re-estimate the noise (before and after the falloff).
SCALE_ROUNDS = 2
#: Candidate falloffs ``a`` of ``f(n·l) = 1 − a (1 − n·l)³``.
FALLOFF_GRID = tuple(round(0.1 * i, 1) for i in range(8))
#: The first solve of the sample accepts no light beyond each pixel's start set: its
#: residuals (of the least specular lights) give the first noise estimate, which a
#: highlight at every pixel cannot inflate.
_START_SETS_ONLY = 0.0


@dataclass(frozen=True)
class SpecularSchedule:
    """The image-wide estimates of ``"specular"``.

    Attributes
    ----------
    scale : float
        Noise ``σ``, relative to the albedo.
    falloff : float
        ``a`` of the diffuse falloff ``1 − a (1 − n·l)³``.
    falloff_scales : tuple of float
        The noise estimate for each value of :data:`FALLOFF_GRID`.
    """

    scale: float
    falloff: float
    falloff_scales: tuple[float, ...]


def check_light_count(count: int) -> None:
    """Raise unless `count` lights are enough for ``"specular"``."""
    if count < MIN_LIGHTS:
        raise InputError(
            f'`method="specular"` needs at least {MIN_LIGHTS} lights (it fits the least '
            f"specular four and tests the others against them); got {count}. With the "
            '4-segment ring use method="robust".'
        )


def _start_count(K: int) -> int:
    return max(MIN_START, int(START_FRACTION * K))


def _halves(dirs: np.ndarray) -> np.ndarray:
    h = dirs + np.array([0.0, 0.0, 1.0], dtype=dirs.dtype)
    return (h / np.linalg.norm(h, axis=1, keepdims=True)).astype(dirs.dtype)


def _run(
    gray: np.ndarray,
    dirs: np.ndarray,
    scale: float,
    falloff: float,
    *,
    serial: bool,
    inliers: bool = False,
) -> tuple[np.ndarray, ...]:
    """One pass of the kernel over gray (K, N); see :func:`_kernel.specular_gray`."""
    K, N = gray.shape
    dtype = gray.dtype
    gray = np.ascontiguousarray(gray)
    d = dirs.astype(dtype)
    outer = _ps_kernels.outer_products(d)
    params = np.zeros(_kernel.N_PARAMS, dtype=np.float64)
    params[_kernel.P_DARK] = DARK_FRACTION
    params[_kernel.P_TRIM_DARK] = TRIM_DARK
    params[_kernel.P_TRIM_BRIGHT] = TRIM_BRIGHT
    params[_kernel.P_MIN_TRIM] = MIN_LIGHTS_TO_TRIM
    params[_kernel.P_CUTOFF] = OUTLIER_CUTOFF
    params[_kernel.P_SCALE] = scale
    params[_kernel.P_FALLOFF] = falloff
    params[_kernel.P_START] = _start_count(K)
    params[_kernel.P_MIN_COND] = MIN_CONDITION_SQ
    n_blocks = -(-N // _kernel.BLOCK)
    normals = np.empty((N, 3), dtype=dtype)
    albedo = np.empty(N, dtype=dtype)
    residual = np.empty(N, dtype=dtype)
    valid = np.empty(N, dtype=bool)
    inlier = np.zeros((K, N if (inliers or serial) else 0), dtype=bool)
    zscore = np.full((K, N if serial else 0), np.nan, dtype=dtype)
    nans = np.empty(n_blocks, dtype=np.int64)
    peaks = np.empty((n_blocks, K), dtype=dtype)
    kernel = _kernel.specular_gray_serial if serial else _kernel.specular_gray
    _ps_kernels.run(
        kernel,
        *(gray, d, _halves(d), outer, params, normals, albedo, residual, valid, inlier),
        *(zscore, nans, peaks),
        *_kernel.scratch(K, dtype, serial),
    )
    return normals, albedo, residual, valid, inlier, zscore, nans, peaks


def _scale_of(zscore: np.ndarray) -> float | None:
    z = zscore[np.isfinite(zscore)]
    if z.size == 0:
        return None
    return max(1.4826 * float(np.median(z)), MIN_RELATIVE_SCALE)


def specular_schedule(sample: np.ndarray, light_dirs: np.ndarray) -> SpecularSchedule:
    """The noise and the diffuse falloff of ``"specular"`` from a sample of pixels.

    Parameters
    ----------
    sample : numpy.ndarray, shape (K, n)
        Gray measurements of an even sample of the pixels (float32 or float64).
    light_dirs : numpy.ndarray, shape (K, 3)
        Unit light directions (camera frame).

    Returns
    -------
    SpecularSchedule
    """
    with np.errstate(invalid="ignore", over="ignore"):
        scale = _scale_of(_run(sample, light_dirs, _START_SETS_ONLY, 0.0, serial=True)[5])
        scale = scale or MIN_RELATIVE_SCALE
        for _ in range(SCALE_ROUNDS):
            scale = _scale_of(_run(sample, light_dirs, scale, 0.0, serial=True)[5]) or scale
        curve = [
            _scale_of(_run(sample, light_dirs, scale, a, serial=True)[5]) or np.inf
            for a in FALLOFF_GRID
        ]
    values = np.array(curve)
    grid = np.array(FALLOFF_GRID)
    i = int(np.argmin(values))
    falloff = float(grid[i])
    if i == 0:  # Lambert: the grid's first solve is one more round at a = 0
        lambert = float(values[0]) if np.isfinite(values[0]) else scale
        return SpecularSchedule(lambert, 0.0, tuple(float(v) for v in values))
    if i < len(grid) - 1 and np.all(np.isfinite(values[i - 1 : i + 2])):
        y0, y1, y2 = values[i - 1 : i + 2]
        curvature = y0 - 2 * y1 + y2
        if curvature > 0:
            falloff += 0.5 * (y0 - y2) / curvature * (grid[1] - grid[0])
    with np.errstate(invalid="ignore", over="ignore"):
        for _ in range(SCALE_ROUNDS):
            scale = _scale_of(_run(sample, light_dirs, scale, falloff, serial=True)[5]) or scale
    return SpecularSchedule(scale, falloff, tuple(float(v) for v in values))


def solve_gray(
    gray: np.ndarray, light_dirs: np.ndarray, *, inliers: bool = False
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool, SpecularSchedule, np.ndarray
]:
    """``"specular"`` for gray (K, N), computed in its dtype (float32 stays float32).

    Returns normals (N, 3), albedo (N,), residual (N,), valid (N,), each light's largest
    measurement ``peaks`` (K,), ``finite`` (False when the stack may hold a NaN or
    infinity), the schedule, and the inlier sets (K, N) (empty unless `inliers`).
    """
    K, N = gray.shape
    check_light_count(K)
    sample = np.ascontiguousarray(gray[:, :: max(1, N // SCALE_SAMPLE)])
    schedule = specular_schedule(sample, light_dirs)
    with np.errstate(invalid="ignore", over="ignore"):
        normals, albedo, residual, valid, inlier, _, nans, peaks = _run(
            gray, light_dirs, schedule.scale, schedule.falloff, serial=False, inliers=inliers
        )
    finite = not bool(nans.any())
    return normals, albedo, residual, valid, peaks.max(axis=0), finite, schedule, inlier


def solve_specular(
    intensities: np.ndarray, light_dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``"specular"`` for gray (K, N) or colour (K, N, C) measurements.

    Colour: the inlier sets and the normal come from the channel sum; each channel's
    albedo is the least-squares scale of ``f(n·l) n·l`` over the inliers, and the
    residual is the RMS of ``I − ρ_c f(n·l) n·l`` over inliers and channels.

    Returns normals (N, 3), albedo (N,) or (N, C), residual (N,), valid (N,).
    """
    if intensities.ndim == 2:
        return solve_gray(intensities, light_dirs)[:4]
    normals, _, _, valid, _, _, schedule, inlier = solve_gray(
        intensities.sum(axis=2), light_dirs, inliers=True
    )
    with np.errstate(invalid="ignore"):
        cos = light_dirs @ np.where(valid[:, None], normals, 0.0).T  # (K, N)
        shading = cos * (1.0 - schedule.falloff * (1.0 - np.clip(cos, 0.0, 1.0)) ** 3)
        shading = np.where(inlier, shading, 0.0)
        energy = np.sum(shading**2, axis=0)
        ok = valid & (energy > 0)
        albedo = np.einsum("kn,knc->nc", shading, intensities) / np.where(ok, energy, 1.0)[:, None]
        misfit = (intensities - shading[:, :, None] * albedo[None]) ** 2
        count = inlier.sum(axis=0)
        residual = np.sqrt(np.sum(misfit.sum(axis=2) * inlier, axis=0) / np.maximum(3 * count, 1))
    albedo[~ok] = np.nan
    residual[~ok] = np.nan
    normals = np.where(ok[:, None], normals, np.nan)
    return normals, albedo, residual, ok
