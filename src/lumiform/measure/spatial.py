"""ISO 25178-2 spatial parameters: Sal, Str (autocorrelation) and Std (angular spectrum).

Heights are taken relative to the mean of the valid pixels; invalid (NaN) pixels
carry no weight. Directions are angles counter-clockwise from +x with y up (the
map's frame), folded into [0°, 180°).

Autocorrelation (ISO 25178-2:2021 §4.4.1)
-----------------------------------------
``f_ACF(t) = Σ z(p) z(p + t) / N(t)  /  (Σ z² / N(0))``, summed over the pairs of
valid pixels a lag ``t`` apart, ``N(t)`` their number: the unbiased estimator,
each lag divided by its own overlap. Both sums are one zero-padded FFT
correlation each (of ``w·z`` and of the validity ``w``), so NaN holes and the map
edge are handled alike and nothing wraps around. Lags are evaluated up to half
the map in each direction (overlap ≥ 25 %); beyond that the estimator rests on too
few pairs to be trusted.

* **Sal**, the autocorrelation length: along rays from the origin every 0.5°
  (ACF values bilinear between lags, radial step half the smaller pixel),
  the distance at which the ACF first falls to ``s`` (default 0.2, ISO 25178-3),
  linearly interpolated between the samples; ``Sal`` is the smallest.
* **Str**, the texture aspect ratio: ``Sal`` over the largest such distance; NaN
  (with ``str_defined = False``) when the ACF does not fall to ``s`` within the
  evaluated lags in some direction, so the slowest decay is not measured (a
  surface with a lay longer than half the map).

Angular spectrum (ISO 25178-2:2021 §4.4.3)
------------------------------------------
The angular amplitude density ``f_AAD(θ)`` sums ``|F(u, v)|`` of the map's DFT
(mean removed, invalid pixels at the mean) over the frequencies whose direction
falls in a 0.5° bin around θ; its maximum is refined to the power-weighted mean
direction of the frequencies in the best bin and its two neighbours (a spectral
line between the DFT's frequencies is read at the nearest ones: off by up to
``atan(Δf / 2f)``, Δf = 1/(map length), exact for whole periods). A texture with
a lay concentrates its spectrum perpendicular to the lay, so **Std is reported as
the direction of the lay**: the spectral direction plus 90° (mod 180°). A sinusoid
``sin(k (x cos φ + y sin φ))`` has its crests along φ + 90°, which is its Std.

References
----------
ISO 25178-2:2021, Geometrical product specifications (GPS) — Surface texture:
Areal — Part 2: Terms, definitions and surface texture parameters, §4.4.
ISO 25178-3:2012, Part 3: Specification operators (s = 0.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft, ndimage

from lumiform._checks import check_any_valid
from lumiform.errors import InputError
from lumiform.types import HeightMap

__all__ = ["SpatialParameters", "autocorrelation", "spatial_parameters"]

_RAY_STEP_DEG = 0.5
_BIN_DEG = 0.5


@dataclass(frozen=True)
class SpatialParameters:
    """ISO 25178-2 spatial parameters of one scale-limited surface.

    Attributes
    ----------
    sal_mm : float
        Autocorrelation length (NaN when the ACF does not fall to `s` in any direction).
    str_ : float
        Texture aspect ratio in (0, 1] (NaN when ``str_defined`` is False).
    std_deg : float
        Texture direction: the direction of the lay, degrees counter-clockwise from
        +x (y up) in [0, 180).
    fastest_decay_deg, slowest_decay_deg : float
        Directions of the fastest and the slowest decay of the ACF.
    str_defined : bool
        False when the ACF stays above `s` out to the evaluated lags in some direction.
    s : float
        Threshold of the ACF used for Sal and Str.
    """

    sal_mm: float
    str_: float
    std_deg: float
    fastest_decay_deg: float
    slowest_decay_deg: float
    str_defined: bool
    s: float

    def as_rows(self) -> list[tuple[str, float, str]]:
        """``(symbol, value, unit)`` rows for tables."""
        return [("Sal", self.sal_mm, "mm"), ("Str", self.str_, "1"), ("Std", self.std_deg, "°")]


def _centred(heightmap: HeightMap) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(heightmap, HeightMap):
        raise InputError(
            f"`heightmap` must be a lumiform.types.HeightMap; got {type(heightmap).__name__}."
        )
    valid = heightmap.mask
    check_any_valid(valid, "the height map", "spatial parameters need at least one")
    z = heightmap.z_mm.astype(np.float64)
    mean = float(z[valid].mean())
    return np.where(valid, z - mean, 0.0), valid


def autocorrelation(heightmap: HeightMap, /) -> np.ndarray:
    """Normalised areal autocorrelation function (unbiased estimator), lags ±half the map.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface.

    Returns
    -------
    numpy.ndarray, shape (2·(H//2) + 1, 2·(W//2) + 1)
        ``f_ACF`` at lag ``(row − H//2, col − W//2)`` pixels; 1 at the centre. A lag
        with no valid pair is NaN.

    Raises
    ------
    InputError
        No valid pixel, or a surface without height variation (the ACF is undefined).

    Examples
    --------
    >>> import numpy as np
    >>> z = np.sin(2 * np.pi * np.arange(64) / 16)[None, :].repeat(8, axis=0)
    >>> acf = autocorrelation(HeightMap(z, (1.0, 1.0)))
    >>> acf.shape, round(float(acf[4, 32 + 8]), 6)  # half a period: cos(π)
    ((9, 65), -1.0)
    """
    zc, valid = _centred(heightmap)
    H, W = zc.shape
    hr, hc = H // 2, W // 2
    # zero padding by the largest lag evaluated (half the map) keeps every evaluated
    # lag free of wrap-around: a linear, not a circular, correlation
    shape = (fft.next_fast_len(H + hr, real=True), fft.next_fast_len(W + hc, real=True))
    spectrum = fft.rfft2(zc, shape, workers=-1)
    power = spectrum.real**2 + spectrum.imag**2
    del spectrum
    sums = fft.irfft2(power, shape, workers=-1)
    del power
    rows = np.r_[shape[0] - hr : shape[0], 0 : hr + 1]
    cols = np.r_[shape[1] - hc : shape[1], 0 : hc + 1]
    window = sums[np.ix_(rows, cols)]
    del sums
    if valid.all():
        lag_r = np.abs(np.arange(-hr, hr + 1))
        lag_c = np.abs(np.arange(-hc, hc + 1))
        counts = np.outer(H - lag_r, W - lag_c).astype(np.float64)
    else:
        wspec = fft.rfft2(valid.astype(np.float64), shape, workers=-1)
        wpow = wspec.real**2 + wspec.imag**2
        del wspec
        counts = np.rint(fft.irfft2(wpow, shape, workers=-1)[np.ix_(rows, cols)])
    acf = np.full(window.shape, np.nan)
    np.divide(window, counts, out=acf, where=counts >= 1)
    zero = acf[hr, hc]
    if not zero > 0:
        raise InputError(
            "the surface has no height variation (all valid heights are equal), so its "
            "autocorrelation is undefined."
        )
    return acf / zero


def _decay_lengths(
    acf: np.ndarray, pixel_size_mm: tuple[float, float], s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (mm) at which the ACF first reaches `s` along each ray; NaN if never."""
    dx, dy = pixel_size_mm
    hr, hc = acf.shape[0] // 2, acf.shape[1] // 2
    theta = np.deg2rad(np.arange(0.0, 180.0, _RAY_STEP_DEG))
    step_mm = 0.5 * min(dx, dy)
    # the longest ray inside the lag window, for the steepest direction
    reach_mm = math.hypot(hc * dx, hr * dy)
    radius = np.arange(0.0, reach_mm + step_mm, step_mm)
    cos_t, sin_t = np.cos(theta)[:, None], np.sin(theta)[:, None]
    cols = hc + radius[None, :] * cos_t / dx
    rows = hr - radius[None, :] * sin_t / dy  # y up
    inside = (cols >= 0) & (cols <= 2 * hc) & (rows >= 0) & (rows <= 2 * hr)
    filled = np.where(np.isfinite(acf), acf, 1.0)  # a lag without pairs never counts as decayed
    values = ndimage.map_coordinates(filled, [rows.ravel(), cols.ravel()], order=1, mode="nearest")
    values = values.reshape(rows.shape)
    below = (values <= s) & inside
    hit = below.any(axis=1)
    first = np.argmax(below, axis=1)
    prev = np.maximum(first - 1, 0)
    idx = np.arange(theta.size)
    v0, v1 = values[idx, prev], values[idx, first]
    frac = np.divide(v0 - s, v0 - v1, out=np.zeros_like(v0), where=v0 != v1)
    dist = radius[prev] + np.clip(frac, 0.0, 1.0) * (radius[first] - radius[prev])
    return np.rad2deg(theta), np.where(hit, dist, np.nan)


def _texture_direction(zc: np.ndarray, pixel_size_mm: tuple[float, float]) -> float:
    """Direction of the lay (degrees, y up) from the angular amplitude density."""
    dx, dy = pixel_size_mm
    H, W = zc.shape
    amplitude = np.abs(fft.rfft2(zc, workers=-1))
    fx = fft.rfftfreq(W, d=dx)[None, :]
    fy = -fft.fftfreq(H, d=dy)[:, None]  # y up: the row frequency points down
    angle = np.mod(np.rad2deg(np.arctan2(fy, fx)), 180.0)
    angle = np.broadcast_to(angle, amplitude.shape)
    amplitude[0, 0] = 0.0  # the mean
    n_bins = round(180.0 / _BIN_DEG)
    bins = np.minimum((angle / _BIN_DEG).astype(np.intp), n_bins - 1)
    density = np.bincount(bins.ravel(), weights=amplitude.ravel(), minlength=n_bins)
    best = int(np.argmax(density))
    near = np.isin(bins, [(best - 1) % n_bins, best, (best + 1) % n_bins])
    # mean direction on doubled angles: 179.9° and 0.1° average to 0°, not 90°
    doubled = np.deg2rad(2.0 * angle[near])
    weight = amplitude[near] ** 2  # power: the peak, not its leakage, sets the direction
    mean = 0.5 * math.degrees(
        math.atan2(float(weight @ np.sin(doubled)), float(weight @ np.cos(doubled)))
    )
    return float((mean + 90.0) % 180.0)


def spatial_parameters(heightmap: HeightMap, /, *, s: float = 0.2) -> SpatialParameters:
    """Sal, Str and Std of a (leveled, filtered) height map.

    Parameters
    ----------
    heightmap : HeightMap
        The scale-limited surface; NaN pixels carry no weight.
    s : float
        ACF threshold for Sal and Str, in (0, 1); 0.2 by ISO 25178-3.

    Returns
    -------
    SpatialParameters

    Raises
    ------
    InputError
        No valid pixel, a flat surface, a map smaller than 3 × 3, or `s` outside (0, 1).

    Notes
    -----
    Estimators, the lag range and the angle convention are in the module docstring.

    References
    ----------
    ISO 25178-2:2021 §4.4; ISO 25178-3:2012.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(2000) * 0.01
    >>> z = np.tile(0.001 * np.sin(2 * np.pi * x / 0.4), (40, 1))  # crests along y
    >>> par = spatial_parameters(HeightMap(z, (0.01, 0.01)))
    >>> round(par.sal_mm, 3), round(par.std_deg, 3), par.str_defined  # λ·arccos(0.2)/2π
    (0.087, 90.0, False)
    """
    if not (isinstance(s, int | float) and 0 < float(s) < 1):
        raise InputError(f"`s` must be an ACF threshold in (0, 1); got {s!r}.")
    if min(heightmap.shape) < 3:
        raise InputError(
            f"spatial parameters need a map of at least 3 × 3 pixels; got "
            f"{heightmap.shape[0]} × {heightmap.shape[1]}."
        )
    acf = autocorrelation(heightmap)
    angles, lengths = _decay_lengths(acf, heightmap.pixel_size_mm, float(s))
    defined = np.isfinite(lengths)
    if defined.any():
        fast = int(np.nanargmin(lengths))
        sal = float(lengths[fast])
        fastest = float(angles[fast])
    else:
        sal, fastest = float("nan"), float("nan")
    str_defined = bool(defined.all())
    if str_defined:
        slow = int(np.argmax(lengths))
        str_value, slowest = sal / float(lengths[slow]), float(angles[slow])
    else:
        str_value = float("nan")
        slowest = float(angles[~defined][0]) if defined.any() else float("nan")
    zc, _ = _centred(heightmap)
    return SpatialParameters(
        sal_mm=sal,
        str_=str_value,
        std_deg=_texture_direction(zc, heightmap.pixel_size_mm),
        fastest_decay_deg=fastest,
        slowest_decay_deg=slowest,
        str_defined=str_defined,
        s=float(s),
    )
