"""Height maps from one colour ring-light image (seed 000, issue 8).

Two solvers, one height step. ``solver="pixel"`` is the seed's per-pixel
solve of Eqs. 13–15 for ``(h, θ)`` (:func:`lumiform.colorring.solve_pixel`,
Levenberg–Marquardt on the ring-integrated model); ``solver="fast"`` inverts
the calibrated lookup table (:mod:`lumiform.colorring.table`) for ``θ`` at a
height prior, starting flat (``h = 0``) and then at the height map of the
previous pass (``passes`` in all). ``solver="region"`` is the seed's Sec. 4.1
region solver (:func:`lumiform.colorring.solve_fast`). In every case the
height map is the tilt field integrated along radial lines from the part's
base contour (Eqs. 16–22, :func:`lumiform.colorring.height_from_tilt`); the
per-pixel height of Eqs. 13–15 is too ill-conditioned to be the result (about
±1 mm per pixel at 0.5 % noise).

Invalid pixels (saturated, dark — slopes the rings do not reach —, or a
misfit above ``max_residual``, as on strongly specular surfaces) get no
height (NaN); the integration bridges them with the nearest valid tilt.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from lumiform._checks import check_choice, check_mask, check_positive
from lumiform.colorring.calibration import RingCalibration
from lumiform.colorring.height import height_from_tilt
from lumiform.colorring.model import _arrays, _check_image, _radius_map
from lumiform.colorring.solvers import _propagate_sign, solve_fast, solve_pixel
from lumiform.colorring.table import build_ring_table, invert_table
from lumiform.errors import CalibrationError, InputError

__all__ = ["SOLVERS", "RingReconstruction", "part_footprint", "reconstruct_ring"]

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
    """

    height_mm: np.ndarray
    tilt: np.ndarray
    valid: np.ndarray
    footprint: np.ndarray
    solver: str
    solve_s: float
    total_s: float


def part_footprint(
    tilt: np.ndarray, valid: np.ndarray, /, *, threshold_deg: float = 3.0, min_px: int = 50
) -> np.ndarray:
    """The part's footprint from its tilt field: where the surface is not flat base.

    ``|θ|`` (invalid pixels count as tilted), median-filtered over 5 × 5 px,
    above `threshold_deg`; opened, holes filled (a flat top or floor inside
    the contour belongs to the part), components under `min_px` pixels
    dropped.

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
    tilted = ndimage.median_filter(mag, size=5) > thr
    tilted = ndimage.binary_opening(tilted, iterations=1)
    filled = ndimage.binary_fill_holes(tilted)
    labels, n = ndimage.label(filled)
    if n == 0:
        return filled
    sizes = np.bincount(labels.ravel())
    keep = sizes >= int(min_px)
    keep[0] = False
    return keep[labels]


def _fill_invalid(tilt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Nearest valid tilt at invalid pixels (a bridge for the integration)."""
    if valid.all() or not valid.any():
        return np.where(valid, tilt, 0.0)
    _, (ri, ci) = ndimage.distance_transform_edt(~valid, return_indices=True)
    return tilt[ri, ci]


def _check_saturation(img: np.ndarray, saturation: float, where: np.ndarray) -> None:
    frac = np.mean(img[where] >= saturation, axis=0)
    worst = int(np.argmax(frac))
    if frac[worst] > 0.2:
        raise InputError(
            f"the {_CHANNELS[worst]} channel is saturated on {100 * frac[worst]:.0f} % of the "
            "pixels: reduce the exposure or that ring's power and capture again (saturated "
            "pixels carry no tilt)."
        )


def _fast_pass(
    obs: np.ndarray,
    rho: np.ndarray,
    prior: np.ndarray,
    table: Any,
    max_residual: float,
    floor: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    tilt, cost, other = invert_table(obs, rho, prior, table=table)
    # cost: SSE in unit-gain units over 3 channels, 2 degrees of freedom with h given.
    # Floor: the height prior's error is model error too. A 2 mm error costs ~2e-3,
    # more than the sign contrast of a pixel within ~2.5 mm of the axis, so the first
    # pass (prior h = 0) trusts a sign only beyond 9e-3, later passes beyond 9e-4
    sigma2 = max(float(np.median(cost)) / 1.386 if cost.size else 0.0, floor)
    # tiny tilts are ambiguous too: they must not lend their (noise) sign to others
    ambiguous = np.abs(other - cost) < 9.0 * sigma2
    rms = np.sqrt(cost / 3.0)
    ok = rms <= max_residual
    ok &= np.abs(tilt) < np.radians(85.0)
    return tilt, ok, ambiguous, cost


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
    footprint_threshold_deg: float = 3.0,
    smooth_px: float = 1.5,
    integration: str = "polar",
    sense: str = "convex",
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
        first pass's tilt (:func:`part_footprint`). When given, only pixels
        within 2 px of it are solved.
    passes : int
        ``solver="fast"``: table inversions (the first at h = 0, then at the
        previous height map). Measured at 320 × 240: a fourth pass changes the
        map by 0.004–0.05 % RMS of the height range.
    saturation, dark : float
        Per-pixel validity: any channel at or above `saturation`, or every
        channel at or below `dark`, is invalid. More than 20 % of the solved
        pixels saturated in one channel raises.
    max_residual : float
        Largest RMS misfit of a valid pixel, as a fraction of the gain.
    footprint_threshold_deg : float
        See :func:`part_footprint`.
    smooth_px : float
        ``solver="fast"``: pixels whose tilt sign the ring cannot tell (near
        the axis) are inverted from the colour averaged over a Gaussian window
        of this width (0: off). Measured on the seed-convex cap at 320 × 240:
        mean error within 0.5 mm of the apex −0.20 → −0.004 mm.

    integration : {"polar", "eikonal"}
        Height from tilt (:func:`lumiform.colorring.height_from_tilt`):
        along radial lines (parts symmetric about the axis: the tilt measured
        is the radial one) or ``|∇h| = tan|θ|`` from the contour (any
        footprint: the ring's tilt estimate is the tilt's magnitude to within
        1° for normals up to 45° off the radial plane — measured on the
        SIM-slot walls), with the sign from `sense`.
    sense : {"convex", "concave"}
        For ``integration="eikonal"``: the part rises or sinks from its
        contour (from the part description).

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
    >>> from lumiform.colorring import ColorRingRig, forward_model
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
    check_choice(integration, ("polar", "eikonal"), "integration")
    check_choice(sense, ("convex", "concave"), "sense")
    if integration == "polar" and sense != "convex":
        raise InputError(
            "`sense` applies to integration='eikonal' only (the polar integration takes the "
            f"sign of the tilt); got sense={sense!r}."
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
    fp = check_mask(footprint, shape, "footprint") if given else np.ones(shape, bool)
    region = ndimage.binary_dilation(fp, iterations=2) if given else fp
    _check_saturation(img, saturation, region)
    usable = region & np.all(img < saturation, axis=-1) & np.any(img > dark, axis=-1)
    _, _, gains = _arrays(rig)
    t_solve = 0.0
    tilt = np.full(shape, np.nan)
    valid = np.zeros(shape, bool)
    height = np.zeros(shape)
    if solver == "fast":
        t0 = time.perf_counter()
        unmixed = rig.unmix(img)
        obs = unmixed[usable] / gains
        # region mean for sign-ambiguous pixels (near the axis the ring is symmetric and
        # G is even in θ, so noise biases |θ| up): the colour averaged over a Gaussian
        # window of 1.5 px (noise / 5) is inverted there instead (seed Sec. 4.1's idea)
        smooth = ndimage.gaussian_filter(unmixed, sigma=(smooth_px, smooth_px, 0))
        obs_smooth = smooth[usable] / gains
        del unmixed, smooth  # the (H, W, 3) images: only the usable pixels are kept
        r = rho[usable]
        table = build_ring_table(rig, rho_max_mm=float(rho.max()) + 1e-6)
        prior = np.zeros(r.shape)
        t_solve += time.perf_counter() - t0
        for k in range(int(passes)):
            t0 = time.perf_counter()
            t, ok, amb, cost_all = _fast_pass(
                obs, r, prior, table, max_residual, 1e-3 if k == 0 else 1e-4
            )
            if smooth_px > 0:
                # only where the window holds one colour (not across a rim: edge-aware)
                sig2 = max(float(np.median(cost_all)) / 1.386, 1e-12)
                use = amb & (np.sum((obs_smooth - obs) ** 2, axis=1) < 9.0 * sig2)
            if smooth_px > 0 and use.any():
                o, ra, pa = obs_smooth[use], r[use], prior[use]
                t_amb, c_amb, _ = invert_table(o, ra, pa, table=table)
                # a tilt no more significant than 2 σ of the averaged colour is flat:
                # G is even in θ there, so |θ| would otherwise be biased up by the noise
                s2 = sig2 / (4 * np.pi * smooth_px**2)
                flat = _cost_flat(o, ra, pa, table) - c_amb < 4.0 * s2
                t[use] = np.where(flat, 0.0, t_amb)
            t_solve += time.perf_counter() - t0
            tilt = np.full(shape, np.nan)
            valid = np.zeros(shape, bool)
            valid[usable] = ok
            tilt[usable] = np.where(ok, t, np.nan)
            ambiguous = np.zeros(shape, bool)
            ambiguous[usable] = amb
            tilt = _propagate_sign(tilt, ambiguous, valid)
            if not given and k == 0:
                fp = part_footprint(tilt, valid, threshold_deg=footprint_threshold_deg)
            height = _integrate(tilt, valid, fp, px, integration, sense)
            prior = height[usable]
    else:
        t0 = time.perf_counter()
        fn = solve_pixel if solver == "pixel" else solve_fast
        res = fn(
            img,
            rig=rig,
            pixel_size_mm=px,
            mask=usable,
            saturation=saturation,
            dark=dark,
            max_residual=max_residual,
        )
        t_solve = time.perf_counter() - t0
        tilt, valid = res.tilt, res.valid
        if not given:
            fp = part_footprint(tilt, valid, threshold_deg=footprint_threshold_deg)
        height = _integrate(tilt, valid, fp, px, integration, sense)
    out = np.where(fp & ~valid, np.nan, height)
    return RingReconstruction(
        height_mm=out,
        tilt=tilt,
        valid=valid,
        footprint=fp,
        solver=solver,
        solve_s=t_solve,
        total_s=time.perf_counter() - t_start,
    )


def _integrate(
    tilt: np.ndarray,
    valid: np.ndarray,
    footprint: np.ndarray,
    px: tuple[float, float],
    integration: str = "polar",
    sense: str = "convex",
) -> np.ndarray:
    if not footprint.any():
        return np.zeros(tilt.shape)
    inside = valid & footprint
    bridged = _fill_invalid(np.where(inside, tilt, 0.0), inside) if inside.any() else tilt * 0
    field = np.where(footprint, bridged, 0.0)
    if integration == "polar":
        return height_from_tilt(field, mask=footprint, pixel_size_mm=px)
    return height_from_tilt(field, mask=footprint, pixel_size_mm=px, method="eikonal", sense=sense)
