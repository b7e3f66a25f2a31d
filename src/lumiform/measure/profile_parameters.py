"""ISO 21920-2 profile parameters on an extracted line or band profile.

The profile (a :class:`lumiform.measure.Profile`, evenly spaced samples, NaN where
invalid) is made a scale-limited profile in three steps:

1. **F-operator**: the least-squares line through the valid samples is removed.
2. **S-filter** (optional, ``ls_mm`` = λs): the ISO 16610-21 Gaussian low-pass,
   ``s(x) = exp(−π (x/(α λs))²) / (α λs)``, α = sqrt(ln 2/π), computed as a
   normalised convolution (NaN samples carry no weight; the weights are renormalised
   at the ends).
3. **L-filter** (optional, ``lc_mm`` = λc): the same Gaussian at λc gives the mean
   line; the roughness profile R is the primary profile minus it. Without λc the
   parameters are those of the primary profile P (prefix ``P``).

With λc the **evaluation length** leaves out λc/2 at each end (ISO 21920-3 / ISO
16610-28 end effects: there the Gaussian's support is cut) unless
``trim_ends=False``, and is divided into ``n_sections`` sections of length λc (the
ISO 21920-3 default; one section without λc).

Parameters on the evaluation length, heights z relative to the mean line (the
least-squares line for P, the Gaussian mean line for R):

* ``Ra = mean |z|``, ``Rq = sqrt(mean z²)``, ``Rsk = mean z³/Rq³``, ``Rku = mean z⁴/Rq⁴``;
* ``Rp = max z``, ``Rv = −min z``, ``Rt = Rp + Rv``; ``Rz`` the mean over the
  sections of each section's ``max − min`` (ISO 21920-2 §4.3.6);
* ``Rdq``: root-mean-square local slope, the slope from the seven-point formula
  ``(z₊₃ − 9z₊₂ + 45z₊₁ − 45z₋₁ + 9z₋₂ − z₋₃)/(60Δ)`` (ISO 21920-2 / ISO 4287),
  accurate to O((kΔ)⁶) on a sinusoid; samples without six valid neighbours are left
  out;
* ``Rsm``: mean width of the profile elements (a peak and the valley after it). With
  height discrimination h = 10 % of Rz (ISO 21920-2 default), a peak is a stretch
  above the mean line that reaches above +h and a valley one below it that reaches
  below −h; lesser excursions belong to the element they sit in. An element's width
  runs from the mean-line up-crossing that starts its peak to the one that starts
  the next peak (crossings linearly interpolated); Rsm is their mean (NaN with fewer
  than two such crossings);
* ``Rmr(c)``: the fraction of the evaluation length at or above the height ``c``
  relative to the mean line (``rmr_c_mm``, default 0: the mean line), with the
  crossings linearly interpolated between samples.

References
----------
ISO 21920-2:2021, Geometrical product specifications (GPS) — Surface texture:
Profile — Part 2: Terms, definitions and surface texture parameters.
ISO 21920-3:2021, Part 3: Specification operators.
ISO 16610-21:2011, Filtration — Part 21: Linear profile filters: Gaussian filters.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from lumiform._checks import check_positive
from lumiform.errors import InputError
from lumiform.measure.filters import _lowpass
from lumiform.measure.profiles import Profile

__all__ = ["ProfileParameters", "profile_parameters", "scale_limited_profile"]

_SEVEN_POINT = np.array([-1.0, 9.0, -45.0, 0.0, 45.0, -9.0, 1.0]) / 60.0  # z₋₃ … z₊₃
_HEIGHT_DISCRIMINATION = 0.10  # of Rz, ISO 21920-2 default for Rsm


@dataclass(frozen=True)
class ProfileParameters:
    """ISO 21920-2 parameters of one scale-limited profile (lengths in mm).

    Attributes
    ----------
    prefix : str
        ``"R"`` (λc given: roughness) or ``"P"`` (primary profile).
    ra_mm, rq_mm, rp_mm, rv_mm, rt_mm, rz_mm : float
        Height parameters.
    rsk, rku : float
        Skewness and kurtosis (NaN when Rq = 0).
    rsm_mm : float
        Mean element width (NaN when fewer than two elements start in the length).
    rdq : float
        Root-mean-square slope (dimensionless).
    rmr : float
        Material ratio at ``rmr_c_mm`` (fraction).
    rmr_c_mm : float
        Height of Rmr relative to the mean line.
    ls_mm, lc_mm : float or None
        λs and λc applied.
    evaluation_length_mm : float
        Length the parameters are computed on.
    n_sections : int
        Sections of Rz.
    n_samples : int
        Valid samples in the evaluation length.
    """

    prefix: str
    ra_mm: float
    rq_mm: float
    rp_mm: float
    rv_mm: float
    rt_mm: float
    rz_mm: float
    rsk: float
    rku: float
    rsm_mm: float
    rdq: float
    rmr: float
    rmr_c_mm: float
    ls_mm: float | None
    lc_mm: float | None
    evaluation_length_mm: float
    n_sections: int
    n_samples: int

    def as_rows(self) -> list[tuple[str, float, str]]:
        """``(symbol, value, unit)`` rows, symbols with the profile's prefix (R or P)."""
        p, mm, one = self.prefix, "mm", "1"
        return [
            (f"{p}a", self.ra_mm, mm),
            (f"{p}q", self.rq_mm, mm),
            (f"{p}p", self.rp_mm, mm),
            (f"{p}v", self.rv_mm, mm),
            (f"{p}z", self.rz_mm, mm),
            (f"{p}t", self.rt_mm, mm),
            (f"{p}sk", self.rsk, one),
            (f"{p}ku", self.rku, one),
            (f"{p}sm", self.rsm_mm, mm),
            (f"{p}dq", self.rdq, one),
            (f"{p}mr", self.rmr, one),
        ]


def _spacing(profile: Profile) -> float:
    d = profile.distance_mm
    if d.size < 8:
        raise InputError(
            f"profile parameters need at least 8 samples; the profile has {int(d.size)}."
        )
    steps = np.diff(d)
    step = float(np.median(steps))
    if not step > 0 or np.any(np.abs(steps - step) > 1e-6 * step):
        raise InputError(
            "profile parameters need evenly spaced samples (a line or band profile "
            "sampled at a fixed step); this profile's spacing varies."
        )
    return step


def _check_cutoff(value: float | None, name: str, step: float) -> float | None:
    if value is None:
        return None
    cutoff = check_positive(value, name)
    if cutoff < 2 * step:
        raise InputError(
            f"`{name}` = {value!r} mm is below 2 samples ({2 * step:g} mm at the profile's "
            f"step {step:g} mm); such a filter cannot act. Use a larger cut-off."
        )
    return cutoff


def _filter_1d(z: np.ndarray, cutoff_mm: float, step: float) -> np.ndarray:
    # one row of a normalised-convolution areal filter is the profile filter: the
    # row kernel's single weight cancels between numerator and denominator
    return _lowpass(z[None, :], cutoff_mm, (step, step))[0]


def scale_limited_profile(
    profile: Profile, /, *, ls_mm: float | None = None, lc_mm: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """F-operator (least-squares line), S-filter λs and L-filter λc on a profile.

    Parameters
    ----------
    profile : Profile
        Evenly spaced samples.
    ls_mm, lc_mm : float, optional
        λs and λc in mm (each at least 2 samples); ``ls_mm < lc_mm``.

    Returns
    -------
    distance_mm, z_mm : numpy.ndarray, shape (N,)
        The samples' distances and the scale-limited heights (R with λc, else P),
        NaN where invalid.

    Raises
    ------
    InputError
        Uneven spacing, fewer than 8 samples or 2 valid ones, a cut-off below two
        samples, λs not below λc.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.arange(2001) * 0.001
    >>> prof = Profile(d, 0.1 * d + 0.002 * np.sin(2 * np.pi * d / 0.08), d, 0 * d)
    >>> _, r = scale_limited_profile(prof, lc_mm=0.8)
    >>> round(float(np.abs(r[400:1600]).max()), 5)  # the line removed, T(λc/10) = 1
    0.002
    """
    if not isinstance(profile, Profile):
        raise InputError(f"`profile` must be a Profile; got {type(profile).__name__}.")
    step = _spacing(profile)
    ls = _check_cutoff(ls_mm, "ls_mm", step)
    lc = _check_cutoff(lc_mm, "lc_mm", step)
    if ls is not None and lc is not None and not ls < lc:
        raise InputError(f"`ls_mm` must be below `lc_mm`; got λs = {ls:g} mm, λc = {lc:g} mm.")
    d, z = profile.distance_mm, profile.z_mm.astype(np.float64)
    ok = np.isfinite(z)
    if ok.sum() < 2:
        raise InputError(
            f"the profile has {int(ok.sum())} valid samples; profile parameters need at least 2."
        )
    slope, offset = np.polyfit(d[ok], z[ok], 1)
    primary = z - (slope * d + offset)
    if ls is not None:
        primary = _filter_1d(primary, ls, step)
    if lc is None:
        return d, primary
    return d, primary - _filter_1d(primary, lc, step)


def _crossings(d: np.ndarray, z: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Interpolated positions where z crosses `level`, and +1 (up) / −1 (down)."""
    above = z > level
    idx = np.flatnonzero(above[1:] != above[:-1])
    z0, z1 = z[idx] - level, z[idx + 1] - level
    pos = d[idx] + (d[idx + 1] - d[idx]) * z0 / (z0 - z1)
    return pos, np.where(above[idx + 1], 1, -1)


def _rsm(d: np.ndarray, z: np.ndarray, h: float) -> float:
    """Mean element width with height discrimination `h` (module docstring)."""
    if not h > 0:
        return float("nan")
    pos, sign = _crossings(d, z, 0.0)
    # state machine over samples: an element starts at the up-crossing before a peak
    # that reaches +h, after a valley that reached −h
    starts: list[float] = []
    state = 0  # +1 after a qualifying peak, −1 after a qualifying valley
    last_up = float("nan")
    k = 0
    for i in range(z.size):
        while k < pos.size and pos[k] <= d[i]:
            if sign[k] > 0:
                last_up = float(pos[k])
            k += 1
        if z[i] >= h and state != 1:
            if state == -1 and math.isfinite(last_up):
                starts.append(last_up)
            state = 1
        elif z[i] <= -h and state != -1:
            state = -1
    if len(starts) < 2:
        return float("nan")
    return float(np.mean(np.diff(starts)))


def _material_ratio(z: np.ndarray, c: float) -> float:
    """Fraction of the length at or above `c` (linear between samples)."""
    z0, z1 = z[:-1], z[1:]
    lo, hi = np.minimum(z0, z1), np.maximum(z0, z1)
    span = hi - lo
    part = np.divide(hi - c, span, out=np.zeros_like(span), where=span > 0)
    frac = np.where(lo >= c, 1.0, np.where(hi < c, 0.0, np.clip(part, 0.0, 1.0)))
    return float(frac.mean())


def profile_parameters(
    profile: Profile,
    /,
    *,
    ls_mm: float | None = None,
    lc_mm: float | None = None,
    trim_ends: bool = True,
    rmr_c_mm: float = 0.0,
) -> ProfileParameters:
    """ISO 21920-2 parameters (Ra, Rq, Rp, Rv, Rz, Rt, Rsk, Rku, Rsm, Rdq, Rmr) of a profile.

    Parameters
    ----------
    profile : Profile
        A line or band profile (evenly spaced samples).
    ls_mm, lc_mm : float, optional
        λs (S-filter) and λc (L-filter) in mm, ISO 16610-21 Gaussian; without λc the
        primary-profile parameters (P…) are returned.
    trim_ends : bool
        With λc, leave λc/2 out at each end of the evaluation length.
    rmr_c_mm : float
        Height of Rmr(c) relative to the mean line.

    Returns
    -------
    ProfileParameters

    Raises
    ------
    InputError
        As :func:`scale_limited_profile`; an evaluation length with fewer than 8
        valid samples (too short for the trimmed ends), a non-finite `rmr_c_mm`.

    Notes
    -----
    The operator chain and every definition are in the module docstring.

    References
    ----------
    ISO 21920-2:2021; ISO 21920-3:2021; ISO 16610-21:2011.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.arange(4001) * 0.001  # 4 mm at 1 µm
    >>> prof = Profile(d, 0.001 * np.cos(2 * np.pi * d / 0.1), d, 0 * d)  # A = 1 µm
    >>> par = profile_parameters(prof, lc_mm=0.8)
    >>> round(par.ra_mm * np.pi / 2, 6), round(par.rsm_mm, 6), par.n_sections
    (0.001, 0.1, 4)
    """
    d, z = scale_limited_profile(profile, ls_mm=ls_mm, lc_mm=lc_mm)
    if not math.isfinite(float(rmr_c_mm)):
        raise InputError(f"`rmr_c_mm` must be finite; got {rmr_c_mm!r}.")
    step = float(d[1] - d[0])
    lc = None if lc_mm is None else float(lc_mm)
    lo, hi = float(d[0]), float(d[-1])
    if lc is not None and trim_ends:
        lo, hi = lo + lc / 2, hi - lc / 2
    keep = (d >= lo - 1e-9 * step) & (d <= hi + 1e-9 * step)
    d, z = d[keep], z[keep]
    ok = np.isfinite(z)
    if ok.sum() < 8:
        raise InputError(
            f"the evaluation length holds {int(ok.sum())} valid samples; at least 8 are "
            "needed. Take a longer profile"
            + (" or a shorter λc (λc/2 is left out at each end)." if lc is not None else ".")
        )
    length = float(d[-1] - d[0])
    n_sections = max(1, math.floor(length / lc + 1e-9)) if lc is not None else 1
    zv = z[ok]
    rq = float(np.sqrt(np.mean(zv**2)))
    rsk = float(np.mean(zv**3) / rq**3) if rq > 0 else float("nan")
    rku = float(np.mean(zv**4) / rq**4) if rq > 0 else float("nan")
    rp, rv = float(zv.max()), float(-zv.min())
    # Rz: mean of the section heights (sections of equal length from the start)
    edges = d[0] + np.arange(n_sections + 1) * (length / n_sections)
    heights = []
    for a, b in itertools.pairwise(edges):
        sec = z[(d >= a - 1e-9 * step) & (d <= b + 1e-9 * step)]
        sec = sec[np.isfinite(sec)]
        if sec.size:
            heights.append(float(sec.max() - sec.min()))
    rz = float(np.mean(heights))
    slope = np.convolve(z, _SEVEN_POINT[::-1], mode="valid") / step
    slope = slope[np.isfinite(slope)]
    rdq = float(np.sqrt(np.mean(slope**2))) if slope.size else float("nan")
    # Rsm and Rmr run over the valid samples in order: a hole joins its two sides
    return ProfileParameters(
        prefix="R" if lc is not None else "P",
        ra_mm=float(np.mean(np.abs(zv))),
        rq_mm=rq,
        rp_mm=rp,
        rv_mm=rv,
        rt_mm=rp + rv,
        rz_mm=rz,
        rsk=rsk,
        rku=rku,
        rsm_mm=_rsm(d[ok], zv, _HEIGHT_DISCRIMINATION * rz),
        rdq=rdq,
        rmr=_material_ratio(zv, float(rmr_c_mm)),
        rmr_c_mm=float(rmr_c_mm),
        ls_mm=None if ls_mm is None else float(ls_mm),
        lc_mm=lc,
        evaluation_length_mm=length,
        n_sections=int(n_sections),
        n_samples=int(zv.size),
    )
