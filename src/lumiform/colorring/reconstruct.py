"""Height maps from one colour ring-light image (seed 000, issues 8 and 18).

Two solvers, one height step. ``solver="pixel"`` is the seed's per-pixel
solve of Eqs. 13–15 for ``(h, θ)`` (:func:`lumiform.colorring.solvers.solve_pixel`,
Levenberg–Marquardt on the ring-integrated model); ``solver="fast"`` inverts
the calibrated lookup table (:mod:`lumiform.colorring.table`) for ``θ`` at a
height prior, starting flat (``h = 0``) and then at the height map of the
previous pass (``passes`` in all). ``solver="region"`` is the seed's Sec. 4.1
region solver (:func:`lumiform.colorring.solvers.solve_fast`). In every case the
height map comes from the tilt field and the part's base contour
(:func:`lumiform.colorring.height.height_from_tilt`); the per-pixel height of
Eqs. 13–15 is too ill-conditioned to be the result (about ±1 mm per pixel at
0.5 % noise).

Issue 18 made the step robust on parts the seed's polar integration does not
suit:

- **Integration chosen by the image.** ``integration="auto"`` (default)
  builds three candidate surfaces from the first pass's tilt — the signed
  radial field integrated by least squares with direction iterations
  (``"poisson"``: parts of revolution, convex and concave in one part), and
  the eikonal solution ``|∇h| = tan|θ|`` from the contour rising or sinking
  (faceted parts: pyramids, pockets), refined by one direction iteration —
  and keeps the one whose rendered image, through the 3-D ring
  model (:func:`lumiform.colorring.model.forward_model_3d`, normals of any
  azimuth), best matches the capture.
- **Sign by local evidence.** Near the axis a full ring lights ``θ`` and
  ``−θ`` alike. Each pixel's evidence for its sign is the misfit contrast of
  the two signs (a log-likelihood ratio); it is summed over a Gaussian window
  of 2 px, and pixels whose summed evidence is weak take the sign of the
  nearest confident one. A few wrong-signed pixels are out-voted instead of
  being carried inward as streaks.
- **The base plane as a running calibration.** Around the part the base
  plane (h = 0, flat) is in every capture: the channel gains are re-fitted
  there (``refit_gains``), which removes a drift of the lamps or a wrong gain
  (red +5 %: 8 % height error before) and most of an uncorrected crosstalk.
  The outline (``footprint=None``) is where the colour is not the base's
  (:func:`part_outline`), with gains from a robust fit of the whole image.
- **No base in view** (a part or plane covering the field): the height of
  the plane is taken from the colour (:func:`_base_offset`: the offset that
  minimises the table misfit), so its tilt is valid where the flat prior's
  misfit failed half the field.

Invalid pixels (saturated, dark — slopes the rings do not reach —, or a
misfit above ``max_residual``, as on strongly specular surfaces) get no
height (NaN); the integration bridges them with the nearest valid tilt.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from lumiform._checks import check_choice, check_mask, check_positive
from lumiform._grid import grid_mm
from lumiform.colorring.calibration import RingCalibration
from lumiform.colorring.height import height_from_tilt, refine_directions
from lumiform.colorring.model import (
    ColorRingRig,
    _arrays,
    _check_image,
    _radius_map,
    forward_model,
    forward_model_3d,
)
from lumiform.colorring.solvers import solve_fast, solve_pixel
from lumiform.colorring.table import build_ring_table, invert_table
from lumiform.errors import CalibrationError, InputError

__all__ = [
    "INTEGRATIONS",
    "SOLVERS",
    "PartOutline",
    "RingReconstruction",
    "part_footprint",
    "part_outline",
    "reconstruct_ring",
]

#: Solvers of :func:`reconstruct_ring`.
SOLVERS = ("pixel", "fast", "region")
_CHANNELS = ("red", "green", "blue")


@dataclass(frozen=True)
class RingReconstruction:
    """Output of :func:`reconstruct_ring`.

    Attributes
    ----------
    height_mm : numpy.ndarray, shape (H, W)
        Height above the base plane; 0 on the base outside the footprint, NaN
        on invalid pixels inside it.
    tilt : numpy.ndarray, shape (H, W)
        Signed radial tilt (radians), NaN where invalid.
    valid : numpy.ndarray of bool, shape (H, W)
        Pixels with a measured tilt (see the module notes).
    footprint : numpy.ndarray of bool, shape (H, W)
        The part's base contour used for the integration.
    solver : str
        ``"pixel"``, ``"fast"`` or ``"region"``.
    solve_s : float
        Wall time of the tilt solves (all passes), seconds.
    total_s : float
        Wall time of the whole reconstruction, seconds.
    integration : str
        The height step used: ``"poisson"``, ``"eikonal-convex-refined"``,
        ``"eikonal-concave-refined"`` (the eikonal solve and one direction
        iteration; ``integration="auto"`` chooses among these three),
        ``"eikonal-convex"``, ``"eikonal-concave"`` or ``"polar"``.
    integration_misfit : dict of str to float
        ``integration="auto"``: each candidate's mean image misfit (the 3-D
        ring model's squared residual over the footprint, in units of the
        noise variance, capped at 25 per pixel); empty otherwise.
    gains : tuple of 3 float
        Channel gains used (the calibration's, or re-fitted on the base plane).
    base_offset_mm : float
        Height of the base level taken from the colour when no base plane is
        in view (0 when the base is visible: it is the reference).
    outline_s : float
        Wall time of the automatic outline (0 when `footprint` was given).
    """

    height_mm: np.ndarray
    tilt: np.ndarray
    valid: np.ndarray
    footprint: np.ndarray
    solver: str
    solve_s: float
    total_s: float
    integration: str = "polar"
    integration_misfit: dict[str, float] = field(default_factory=dict)
    gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    base_offset_mm: float = 0.0
    outline_s: float = 0.0


def part_footprint(
    tilt: np.ndarray, valid: np.ndarray, /, *, threshold_deg: float = 3.0, min_px: int = 50
) -> np.ndarray:
    """The part's footprint from its tilt field: where the surface is not flat base.

    ``|θ|`` (invalid pixels count as tilted), median-filtered over 5 × 5 px,
    above `threshold_deg`; opened, holes filled (a flat top or floor inside
    the contour belongs to the part), components under `min_px` pixels
    dropped. The median of the 25 values exceeds the threshold exactly when
    at least 13 of them do, so the filter is a box count of the thresholded
    map (5 × faster than a median filter at 1024 × 768, same result).

    Examples
    --------
    A ring of 0.3 rad tilt around a flat top: the footprint is the whole disc.

    >>> r = np.hypot(*(np.indices((21, 21)) - 10))
    >>> t = np.where((r < 8) & (r > 3), 0.3, 0.0)
    >>> bool(part_footprint(t, np.ones((21, 21), bool))[r < 7].all())
    True
    """
    thr = np.radians(check_positive(threshold_deg, "threshold_deg"))
    mag = np.where(valid & np.isfinite(tilt), np.abs(np.nan_to_num(tilt)), np.pi / 2)
    count = ndimage.uniform_filter((mag > thr).astype(np.float32), size=5, mode="reflect")
    tilted = count * 25.0 > 12.5  # at least 13 of 25: the median is above
    return _clean_mask(tilted, min_px)


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """``scipy.ndimage.binary_fill_holes`` by one labelling.

    The background components (4-connected, as scipy's) that do not touch the
    image border are holes: 8 × faster at 1024 × 768 than the iterated dilation.
    """
    labels, n = ndimage.label(~mask)
    if n == 0:
        return mask.copy()
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    outside = np.zeros(n + 1, bool)
    outside[np.unique(edge)] = True
    outside[0] = False
    return mask | ~outside[labels] & (labels > 0)


def _clean_mask(mask: np.ndarray, min_px: int) -> np.ndarray:
    opened = ndimage.binary_opening(mask, iterations=1)
    filled = _fill_holes(opened)
    labels, n = ndimage.label(filled)
    if n == 0:
        return filled
    sizes = np.bincount(labels.ravel())
    keep = sizes >= int(min_px)
    keep[0] = False
    return keep[labels]


@dataclass(frozen=True)
class PartOutline:
    """Output of :func:`part_outline`.

    Attributes
    ----------
    mask : numpy.ndarray of bool, shape (H, W)
        The part: pixels whose colour is not the flat base's (holes filled).
    gains : tuple of 3 float
        Gains of the robust fit of the base (the outline is found with them).
    base_fraction : float
        Fraction of the field that fits the flat base.
    """

    mask: np.ndarray
    gains: tuple[float, float, float]
    base_fraction: float


def _base_signal(rho: np.ndarray, rig: Any, nodes: int = 256) -> np.ndarray:
    """Unit-gain signals of the flat base (h = 0, θ = 0), interpolated along ρ."""
    unit = rig.with_gains((1.0, 1.0, 1.0))
    r = np.linspace(0.0, float(rho.max()) + 1e-6, nodes)
    zero = np.zeros(r.shape)
    u = forward_model(zero, zero, r, rig=unit)
    return np.stack([np.interp(rho, r, u[:, c]) for c in range(3)], axis=-1)


def _robust_gains(
    G: np.ndarray, u: np.ndarray, g0: np.ndarray, iterations: int = 8
) -> tuple[np.ndarray, float]:
    """Gains of the flat base by iteratively reweighted least squares.

    Tukey's biweight on the per-pixel squared misfit, cut at 25 σ²: the part's
    pixels are the outliers (Holland & Welsch 1977).
    """
    g = g0.astype(np.float64)
    w = np.ones(G.shape[0])
    sig2 = 1e-12
    for _ in range(iterations):
        e = np.sum((G - g * u) ** 2, axis=1)
        inl = w > 0
        sig2 = max(float(np.median(e[inl])) / 2.366 if inl.any() else 1e-12, 1e-12)
        cut = 25.0 * sig2
        w = np.where(e < cut, (1.0 - e / cut) ** 2, 0.0)
        if w.sum() < 10:
            break
        g = np.sum(w[:, None] * G * u, axis=0) / np.sum(w[:, None] * u * u, axis=0)
    return g, sig2


def part_outline(
    image: Any,
    /,
    *,
    rig: ColorRingRig,
    pixel_size_mm: tuple[float, float],
    min_px: int = 50,
    sample_px: int = 20000,
) -> PartOutline:
    """The part's outline from the colour: where the image is not the flat base's.

    The base plane around a part is flat at h = 0, so its colour is the ring
    model's at tilt 0 (:func:`lumiform.colorring.model.forward_model`) times the
    gains. The gains are fitted robustly (:func:`_robust_gains`, Tukey's
    biweight) on a subsample of the whole unmixed image, so a drift of the
    lamps does not make the base look tilted; a pixel belongs to the part
    where its squared misfit exceeds 25 σ² (three channels: p ≈ 1e-5 for
    noise), after a 5 × 5 majority vote, an opening, holes filled and
    components under `min_px` dropped.

    Near the axis a small tilt barely changes the colour (the model is even in
    θ there), but a part's contour is where its flank meets the base, well
    off the axis, and the inside is filled.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        Linear colour capture (fractions of full scale).
    rig : ColorRingRig
        Calibrated rig (crosstalk, geometry; its gains start the fit).
    pixel_size_mm : tuple of float
    min_px : int
        Smallest part component kept.
    sample_px : int
        Pixels used for the gain fit (evenly subsampled).

    Returns
    -------
    PartOutline

    Examples
    --------
    >>> from lumiform._grid import grid_mm
    >>> rig = ColorRingRig()
    >>> x, y = grid_mm((60, 80), (0.25, 0.25))
    >>> r = np.hypot(x, y)
    >>> cone = r < 5.0
    >>> img = forward_model(np.where(cone, (5 - r) * 0.4, 0.0), np.where(cone, 0.38, 0.0),
    ...                     r, rig=rig)
    >>> out = part_outline(img, rig=rig, pixel_size_mm=(0.25, 0.25))
    >>> int((out.mask ^ cone).sum())
    0
    """
    img = _check_image(image)
    shape = (img.shape[0], img.shape[1])
    rho = _radius_map(shape, pixel_size_mm, rig)
    unmixed = rig.unmix(img)
    u = _base_signal(rho, rig)
    flat_g, flat_u = unmixed.reshape(-1, 3), u.reshape(-1, 3)
    n = flat_g.shape[0]
    idx = np.linspace(0, n - 1, min(int(sample_px), n)).astype(np.int64)
    _, _, g0 = _arrays(rig)
    g, sig2 = _robust_gains(flat_g[idx], flat_u[idx], g0)
    e = np.sum((unmixed - g * u) ** 2, axis=-1)
    differs = e > 25.0 * sig2
    vote = ndimage.uniform_filter(differs.astype(np.float32), size=5, mode="reflect")
    mask = _clean_mask(vote > 0.5, min_px)
    return PartOutline(mask, (float(g[0]), float(g[1]), float(g[2])), float(np.mean(~differs)))


def _fill_invalid(tilt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Nearest valid tilt at invalid pixels (a bridge for the integration)."""
    if valid.all() or not valid.any():
        return np.where(valid, tilt, 0.0)
    _, (ri, ci) = ndimage.distance_transform_edt(~valid, return_indices=True)
    return tilt[ri, ci]


def _check_saturation(img: np.ndarray, saturation: float, where: np.ndarray) -> None:
    if not where.any():
        return
    frac = np.mean(img[where] >= saturation, axis=0)
    worst = int(np.argmax(frac))
    if frac[worst] > 0.2:
        raise InputError(
            f"the {_CHANNELS[worst]} channel is saturated on {100 * frac[worst]:.0f} % of the "
            "pixels: reduce the exposure or that ring's power and capture again (saturated "
            "pixels carry no tilt)."
        )


def _cost_flat(obs: np.ndarray, rho: np.ndarray, height: np.ndarray, table: Any) -> np.ndarray:
    """Misfit of a flat surface (θ = 0, interpolated in the table)."""
    v = table.values
    k = round(-table.tilt_start / table.tilt_step)
    pr = rho / table.rho_step_mm
    ir = np.clip(pr.astype(np.int64), 0, v.shape[0] - 2)
    wr = np.clip(pr - ir, 0.0, 1.0)[:, None]
    ph = (height - table.height_start_mm) / table.height_step_mm
    ih = np.clip(np.floor(ph).astype(np.int64), 0, v.shape[1] - 2)
    wh = np.clip(ph - ih, 0.0, 1.0)[:, None]
    g = (1 - wr) * ((1 - wh) * v[ir, ih, k] + wh * v[ir, ih + 1, k]) + wr * (
        (1 - wh) * v[ir + 1, ih, k] + wh * v[ir + 1, ih + 1, k]
    )
    return np.sum((g - obs) ** 2, axis=1)


def _vote_signs(
    tilt: np.ndarray,
    valid: np.ndarray,
    evidence: np.ndarray,
    *,
    sigma_px: float = 2.0,
    cap: float = 9.0,
    confident: float = 9.0,
) -> np.ndarray:
    """Signs of the radial tilt from the evidence summed over a Gaussian window.

    `evidence` is each pixel's misfit contrast between the two signs in units of
    the noise variance (twice the log-likelihood ratio), capped at `cap` so that
    no single pixel decides. Its signed sum over a window of `sigma_px` decides a
    pixel where it exceeds `confident` (3 σ); elsewhere (near the axis, flat) the
    sign of the nearest confident pixel is taken. Isolated wrong signs are out-voted
    and never carried along a line.
    """
    ok = valid & np.isfinite(tilt)
    sgn = np.sign(np.nan_to_num(tilt))
    ev = np.where(ok, sgn * np.clip(evidence, 0.0, cap), 0.0)
    total = ndimage.gaussian_filter(ev, sigma_px) * (2.0 * np.pi * sigma_px**2)
    sure = np.abs(total) > confident
    if not sure.any():
        return tilt
    _, (ri, ci) = ndimage.distance_transform_edt(~sure, return_indices=True)
    sign = np.sign(total[ri, ci])
    return np.where(np.isfinite(tilt), np.abs(tilt) * sign, tilt)


def _base_gains(
    unmixed: np.ndarray,
    rho: np.ndarray,
    base: np.ndarray,
    rig: Any,
    max_residual: float,
    n_max: int = 20000,
) -> tuple[tuple[float, float, float], str]:
    """``g_c = Σ G u / Σ u²`` over the base plane (flat, h = 0) around the part.

    Returns the gains and "" when plausible, else the calibrated gains and why not:
    a gain more than 25 % from the calibration's, or a base that does not fit a flat
    diffuse plane (RMS misfit above `max_residual`, as on a mirror-like base).
    """
    idx = np.flatnonzero(base)
    idx = idx[np.linspace(0, idx.size - 1, min(n_max, idx.size)).astype(np.int64)]
    G = unmixed.reshape(-1, 3)[idx]
    u = _base_signal(rho.ravel()[idx], rig)
    g = np.sum(G * u, axis=0) / np.sum(u * u, axis=0)
    _, _, g_cal = _arrays(rig)
    rms = np.sqrt(np.median(np.mean((G - g * u) ** 2, axis=1))) / float(np.mean(g_cal))
    trio = (float(g[0]), float(g[1]), float(g[2]))
    if not np.all(np.abs(g / g_cal - 1.0) < 0.25):
        return rig.gains, f"the base plane gives gains {np.round(g, 4).tolist()}, more than 25 % "
    if rms > max_residual:
        return (
            rig.gains,
            f"the base plane does not fit a flat diffuse plane ({100 * rms:.2g} % RMS) ",
        )
    return trio, ""


def _base_offset(
    obs: np.ndarray, rho: np.ndarray, table: Any, n_max: int = 4000
) -> tuple[float, float]:
    """Height of a flat field from its colour: the offset minimising the table misfit.

    A 0.5 mm grid over the table's heights, then a parabola; returns the offset and
    the misfit drop (in noise variances) against h = 0.
    """
    n = obs.shape[0]
    idx = np.linspace(0, n - 1, min(n_max, n)).astype(np.int64)
    o, r = obs[idx], rho[idx]
    lo, hi = table.height_range_mm

    def cost(c: float) -> np.ndarray:
        return invert_table(o, r, np.full(r.shape, c), table=table)[1]

    grid = np.arange(lo + 0.5, hi - 0.5, 0.5)
    sums = np.array([float(np.sum(cost(c))) for c in grid])
    j = int(np.argmin(sums))
    c = float(grid[j])
    if 0 < j < grid.size - 1:
        den = sums[j - 1] - 2 * sums[j] + sums[j + 1]
        if den > 0:
            c += 0.5 * float(np.clip(0.5 * (sums[j - 1] - sums[j + 1]) / den, -1, 1))
    best = cost(c)
    sig2 = max(float(np.median(best)) / 1.386, 1e-12)
    return c, float((np.sum(cost(0.0)) - np.sum(best)) / sig2)


#: Height steps of :func:`reconstruct_ring` (``"auto"`` chooses among the first three's
#: candidates by the image misfit).
INTEGRATIONS = ("auto", "poisson", "eikonal", "polar")


def _image_misfit(
    height: np.ndarray,
    obs_img: np.ndarray,
    sample: np.ndarray,
    px: tuple[float, float],
    rig: Any,
) -> np.ndarray:
    """Squared misfit (unit gains) of the 3-D ring model at a candidate's surface.

    At the `sample` pixels (flat indices), with the candidate's height and normals.
    """
    shape = height.shape
    x, y = grid_mm(shape, px)
    d_row, d_col = np.gradient(height)
    gx = (d_col / px[0]).ravel()[sample]
    gy = (-d_row / px[1]).ravel()[sample]
    xs, ys = x.ravel()[sample], y.ravel()[sample]
    tau = np.arctan(np.hypot(gx, gy))
    psi = np.arctan2(-gy, -gx) - np.arctan2(ys, xs)
    unit = rig.with_gains((1.0, 1.0, 1.0))
    G = forward_model_3d(height.ravel()[sample], tau, psi, np.hypot(xs, ys), rig=unit)
    return np.sum((G - obs_img.reshape(-1, 3)[sample]) ** 2, axis=1)


def _candidates(
    field: np.ndarray, fp: np.ndarray, px: tuple[float, float], which: tuple[str, ...]
) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    plain: dict[str, np.ndarray] = {}
    for name in which:
        if name == "poisson":
            out[name] = height_from_tilt(field, mask=fp, pixel_size_mm=px, method="poisson")
        elif name == "polar":
            out[name] = height_from_tilt(field, mask=fp, pixel_size_mm=px)
        else:  # "eikonal-<sense>" or "eikonal-<sense>-refined"
            sense = name.split("-")[1]
            if sense not in plain:
                plain[sense] = height_from_tilt(
                    field, mask=fp, pixel_size_mm=px, method="eikonal", sense=sense
                )
            z = plain[sense]
            if name.endswith("-refined"):
                z = refine_directions(z, field, mask=fp, pixel_size_mm=px, iterations=1)
            out[name] = z
    return out


def _height_step(
    tilt: np.ndarray,
    valid: np.ndarray,
    fp: np.ndarray,
    px: tuple[float, float],
    which: tuple[str, ...],
    obs_img: np.ndarray,
    rig: Any,
    n_sample: int = 3000,
) -> tuple[np.ndarray, str, dict[str, float]]:
    if not fp.any():
        return np.zeros(tilt.shape), which[0], {}
    inside = valid & fp
    bridged = _fill_invalid(np.where(inside, tilt, 0.0), inside) if inside.any() else tilt * 0
    field_ = np.where(fp, bridged, 0.0)
    if fp.all():  # no contour: the eikonal solves have no boundary
        which = tuple(w for w in which if not w.startswith("eikonal")) or ("poisson",)
    cands = _candidates(field_, fp, px, which)
    if len(cands) == 1:
        name = next(iter(cands))
        return cands[name], name, {}
    idx = np.flatnonzero(inside)
    if idx.size < 10:  # nothing to judge by: the first candidate
        name = next(iter(cands))
        return cands[name], name, {}
    sample = idx[np.linspace(0, idx.size - 1, min(n_sample, idx.size)).astype(np.int64)]
    errs = {k: _image_misfit(z, obs_img, sample, px, rig) for k, z in cands.items()}
    floor = np.min(np.stack(list(errs.values())), axis=0)
    sig2 = max(float(np.median(floor)) / 2.366, 1e-12)  # median of χ²(3) = 2.366
    score = {k: float(np.mean(np.minimum(e, 25.0 * sig2))) / sig2 for k, e in errs.items()}
    best = min(score, key=lambda k: score[k])
    return cands[best], best, score


def _steps_for(integration: str, sense: str | None) -> tuple[str, ...]:
    if integration == "auto":
        # the refined eikonal only: the image misfit tells the family (rising, sinking,
        # both) reliably but not a direction iteration's effect on the depth (the plain
        # eikonal fits the image of the held-out slot better and is 3.7 % off where the
        # refined one is 1.4 %, 0.075 mm pixels)
        return ("poisson", "eikonal-convex-refined", "eikonal-concave-refined")
    if integration == "eikonal":
        return (f"eikonal-{sense or 'convex'}",)
    return (integration,)


def reconstruct_ring(
    image: Any,
    /,
    *,
    calibration: RingCalibration | None,
    pixel_size_mm: tuple[float, float],
    solver: str = "fast",
    footprint: Any = None,
    passes: int = 3,
    saturation: float = 0.999,
    dark: float = 0.01,
    max_residual: float = 0.02,
    smooth_px: float = 1.5,
    integration: str = "auto",
    sense: str | None = None,
    refit_gains: bool | None = None,
) -> RingReconstruction:
    """Height map of a part centred on the axis from one colour image.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        Linear colour capture (fractions of full scale), as calibrated.
    calibration : RingCalibration
        From :func:`lumiform.calibrate.colorring.calibrate_ring` at this field
        of view. None raises a CalibrationError.
    pixel_size_mm : tuple of float
        ``(dx, dy)``; must match the calibration.
    solver : {"fast", "pixel", "region"}
        See the module notes.
    footprint : array_like of bool, shape (H, W), optional
        The part's base contour (from its description). None: found from the
        colour (:func:`part_outline`). Only pixels within 2 px of it are
        solved after the first pass.
    passes : int
        ``solver="fast"``: table inversions (the first at h = 0, then at the
        previous height map).
    saturation, dark : float
        Per-pixel validity: any channel at or above `saturation`, or every
        channel at or below `dark`, is invalid. More than 20 % of the solved
        pixels saturated in one channel raises.
    max_residual : float
        Largest RMS misfit of a valid pixel, as a fraction of the gain.
    smooth_px : float
        ``solver="fast"``: pixels whose tilt sign the ring cannot tell (near
        the axis) are inverted from the colour averaged over a Gaussian window
        of this width (0: off).
    integration : {"auto", "poisson", "eikonal", "polar"}
        Height from tilt (:func:`lumiform.colorring.height.height_from_tilt`).
        ``"auto"`` (default): the candidate whose image fits best (module
        notes; decided on the first pass, kept after). ``"poisson"``: signed
        radial field, least squares, direction iterations. ``"eikonal"``:
        ``|∇h| = tan|θ|`` from the contour with `sense` (as before issue 18).
        ``"polar"``: the seed's radial line integrals (Eqs. 16–22).
    sense : {"convex", "concave"}, optional
        ``integration="eikonal"`` only (default "convex").
    refit_gains : bool, optional
        Re-fit the gains on the base plane around the part. None (default):
        when the base is in view (at least 5 % of the field and 500 px outside
        the footprint).

    Returns
    -------
    RingReconstruction

    Raises
    ------
    CalibrationError
        No calibration, or an image whose size or pixel size does not match it.
    InputError
        A gray image, a saturated channel, a bad footprint or option.

    Examples
    --------
    >>> from lumiform.colorring.calibration import RingCalibration
    >>> from lumiform.colorring.model import ColorRingRig, forward_model
    >>> from lumiform._grid import grid_mm
    >>> rig, px = ColorRingRig(), (0.25, 0.25)
    >>> cal = RingCalibration(rig, px, (60, 60), (71.6, 45.0, 16.7), 0.0, 0)
    >>> x, y = grid_mm((60, 60), px)
    >>> r = np.hypot(x, y)
    >>> cone = r < 6.0  # a 20° cone: h = (6 - r) tan 20°
    >>> h = np.where(cone, (6.0 - r) * np.tan(np.radians(20)), 0.0)
    >>> img = forward_model(h, np.where(cone, np.radians(20), 0.0), r, rig=rig)
    >>> rec = reconstruct_ring(img, calibration=cal, pixel_size_mm=px, footprint=cone)
    >>> bool(abs(np.nanmax(rec.height_mm) - 6.0 * np.tan(np.radians(20))) < 0.1)
    True
    """
    t_start = time.perf_counter()
    if calibration is None:
        raise CalibrationError(
            "no ring calibration: capture a flat plate and a sphere of known size under the "
            "rings and run lumiform.calibrate.colorring.calibrate_ring (the scan's "
            "'flat_target' and 'sphere' images)."
        )
    if not isinstance(calibration, RingCalibration):
        raise CalibrationError(
            f"`calibration` must be a RingCalibration; got {type(calibration).__name__}."
        )
    check_choice(solver, SOLVERS, "solver")
    check_choice(integration, INTEGRATIONS, "integration")
    if sense is not None:
        check_choice(sense, ("convex", "concave"), "sense")
        if integration != "eikonal":
            raise InputError(
                "`sense` applies to integration='eikonal' only (the other height steps take "
                f"the sign of the tilt); got sense={sense!r} with integration={integration!r}."
            )
    img = _check_image(image)
    shape = (img.shape[0], img.shape[1])
    calibration.check_field(shape, pixel_size_mm)
    rig = calibration.rig
    rho = _radius_map(shape, pixel_size_mm, rig)
    px = (float(pixel_size_mm[0]), float(pixel_size_mm[1]))
    if int(passes) < 1:
        raise InputError(f"`passes` must be >= 1; got {passes!r}.")
    given = footprint is not None
    t_outline = 0.0
    if given:
        fp = check_mask(footprint, shape, "footprint")
    else:
        t0 = time.perf_counter()
        fp = part_outline(img, rig=rig, pixel_size_mm=px).mask
        t_outline = time.perf_counter() - t0
    region = ndimage.binary_dilation(fp, iterations=2) if fp.any() else fp
    unmixed = rig.unmix(img)
    base = ~ndimage.binary_dilation(fp, iterations=3) if fp.any() else np.ones(shape, bool)
    base &= np.all(img < saturation, axis=-1) & np.any(img > dark, axis=-1)
    base_in_view = int(base.sum()) >= max(500, int(0.05 * base.size))
    refit = base_in_view if refit_gains is None else bool(refit_gains)
    if refit:
        if not base_in_view:
            raise InputError(
                "`refit_gains=True` needs the base plane in view around the part (at least "
                f"5 % of the field and 500 px); only {int(base.sum())} px are base."
            )
        refitted, why = _base_gains(unmixed, rho, base, rig, max_residual)
        if why and refit_gains:
            raise InputError(
                f"`refit_gains=True`: {why}from the calibration's {list(rig.gains)}; keep the "
                "calibrated gains (refit_gains=False) or recalibrate."
            )
        rig = rig.with_gains(refitted)
    # no part found in the field: the first pass covers it (a plane's tilt)
    first = region if fp.any() else np.ones(shape, bool)
    _check_saturation(img, saturation, first)
    lit = np.all(img < saturation, axis=-1) & np.any(img > dark, axis=-1)
    _, _, gains = _arrays(rig)
    steps = _steps_for(integration, sense)
    t_solve = 0.0
    tilt = np.full(shape, np.nan)
    valid = np.zeros(shape, bool)
    height = np.zeros(shape)
    offset = 0.0
    chosen, scores = steps[0], {}
    if solver == "fast":
        t0 = time.perf_counter()
        obs_img = unmixed / gains
        smooth = ndimage.gaussian_filter(unmixed, sigma=(smooth_px, smooth_px, 0)) / gains
        table = build_ring_table(rig, rho_max_mm=float(rho.max()) + 1e-6)
        t_solve += time.perf_counter() - t0
        for k in range(int(passes)):
            t0 = time.perf_counter()
            usable = (first if k == 0 else region) & lit
            obs, obs_s, r = obs_img[usable], smooth[usable], rho[usable]
            if k == 0 and not base_in_view and obs.shape[0]:
                # no base in view: the level comes from the colour (h = 0 is not known)
                c, drop = _base_offset(obs, r, table)
                if drop > 100.0:
                    offset = c
            # without a base contour the integrated height is relative: the prior stays
            # at the level found from the colour
            prior = (height[usable] if k and base_in_view else np.zeros(r.shape)) + offset
            t, cost, other = invert_table(obs, r, prior, table=table)
            noise2 = max(float(np.median(cost)) / 1.386, 1e-12) if cost.size else 1e-12
            # floor: the height prior's error is model error too (2 mm costs ~2e-3)
            sig2 = max(noise2, 1e-3 if k == 0 else 1e-4)
            amb = np.abs(other - cost) < 9.0 * sig2
            ok = (np.sqrt(cost / 3.0) <= max_residual) & (np.abs(t) < np.radians(85.0))
            if smooth_px > 0:
                # near the axis G is even in θ, so noise biases |θ| up: invert the colour
                # averaged over the window there (only where it holds one colour)
                use = amb & (np.sum((obs_s - obs) ** 2, axis=1) < 9.0 * noise2)
                if use.any():
                    o, ra, pa = obs_s[use], r[use], prior[use]
                    t_amb, c_amb, _ = invert_table(o, ra, pa, table=table)
                    s2 = noise2 / (4 * np.pi * smooth_px**2)
                    flat = _cost_flat(o, ra, pa, table) - c_amb < 4.0 * s2
                    t[use] = np.where(flat, 0.0, t_amb)
            if k == 0:
                tilt, valid = np.full(shape, np.nan), np.zeros(shape, bool)
            else:  # outside the region (the base) the first pass's tilt stays
                tilt, valid = np.where(region, np.nan, tilt), valid & ~region
            valid[usable] = ok
            tilt[usable] = np.where(ok, t, np.nan)
            evidence = np.zeros(shape)
            evidence[usable] = (other - cost) / noise2
            tilt = _vote_signs(tilt, valid, evidence)
            t_solve += time.perf_counter() - t0
            height, name, sc = _height_step(tilt, valid, fp, px, steps, obs_img, rig)
            if k == 0:
                chosen, scores, steps = name, sc, (name,)
            height = height + offset
    else:
        t0 = time.perf_counter()
        fn = solve_pixel if solver == "pixel" else solve_fast
        res = fn(
            img,
            rig=rig,
            pixel_size_mm=px,
            mask=region & lit if region.any() else None,
            saturation=saturation,
            dark=dark,
            max_residual=max_residual,
        )
        t_solve = time.perf_counter() - t0
        tilt, valid = res.tilt, res.valid
        height, chosen, scores = _height_step(tilt, valid, fp, px, steps, unmixed / gains, rig)
    out = np.where(fp & ~valid, np.nan, height)
    return RingReconstruction(
        height_mm=out,
        tilt=tilt,
        valid=valid,
        footprint=fp,
        solver=solver,
        solve_s=t_solve,
        total_s=time.perf_counter() - t_start,
        integration=chosen,
        integration_misfit=scores,
        gains=(float(gains[0]), float(gains[1]), float(gains[2])),
        base_offset_mm=float(offset),
        outline_s=t_outline,
    )
