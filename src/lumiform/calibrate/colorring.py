"""Calibration of the colour ring light (seed 000, issue 8 item 5).

:func:`calibrate_ring` fits ring radii and heights (so the mounted and
incident angles), channel gains and channel crosstalk to a flat plate and a
sphere of known size by least squares. :func:`calibrate_ring_gains` fits the
gains alone to a flat plate:

A flat white target of known height is imaged under the three rings. With the
ring geometry known, each channel's image is ``G_c(ρ) = g_c · u_c(ρ)``, where
``u_c`` is the forward model of :func:`lumiform.colorring.forward_model` at
unit gain, tilt 0 and the target's height; the gain is the least-squares fit
``g_c = Σ G_c u_c / Σ u_c²`` over the usable pixels (not saturated, not dark).
The ring model's falloff and beam make ``u_c`` vary over the field, so the fit
uses every pixel, not just the centre. Nothing is copied from a simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import ndimage

from lumiform._checks import check_choice, check_mask, check_positive
from lumiform._grid import grid_mm
from lumiform.colorring.calibration import RingCalibration
from lumiform.colorring.model import MODELS, ColorRingRig, _check_image, _model, _radius_map
from lumiform.colorring.sectors import SectorCalibration
from lumiform.errors import CalibrationError, InputError
from lumiform.sim.parts import SphereCap, render_truth

__all__ = [
    "RingCalibration",
    "RingGainCalibration",
    "calibrate_ring",
    "calibrate_ring_gains",
    "calibrate_sectors",
]


@dataclass(frozen=True)
class RingGainCalibration:
    """Result of :func:`calibrate_ring_gains`.

    Attributes
    ----------
    gains : tuple of 3 float
        ``g_c`` (red, green, blue), in image units.
    rig : ColorRingRig
        The input rig with these gains.
    residual_rms : tuple of 3 float
        RMS misfit per channel, as a fraction of the channel's gain.
    n_pixels : int
        Pixels used.
    model : str
        Forward model used (``"ring"`` or ``"seed"``).
    """

    gains: tuple[float, float, float]
    rig: ColorRingRig
    residual_rms: tuple[float, float, float]
    n_pixels: int
    model: str


def calibrate_ring_gains(
    image: Any,
    /,
    *,
    rig: ColorRingRig,
    pixel_size_mm: tuple[float, float],
    target_height_mm: float = 0.0,
    mask: Any = None,
    model: str = "ring",
    saturation: float = 0.999,
    dark: float = 0.01,
) -> RingGainCalibration:
    """Ring gains from one image of a flat white target.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        Linear colour image of the flat target (fractions of full scale).
    rig : ColorRingRig
        Ring geometry (its gains are ignored and replaced).
    pixel_size_mm : tuple of float
        ``(dx, dy)``; the optical axis is the image centre.
    target_height_mm : float
        Height of the target's surface above the base plane.
    mask : array_like of bool, optional
        Pixels on the target (default all).
    model : {"ring", "seed"}
        Forward model (use the one the solvers will use).
    saturation, dark : float
        Pixels with any channel at or above `saturation`, or a channel at or
        below `dark`, are not used.

    Returns
    -------
    RingGainCalibration

    Raises
    ------
    InputError
        Not a colour image, a bad mask, a field of view beyond the inner ring.
    CalibrationError
        Fewer than 10 usable pixels, or a channel with no light.

    Examples
    --------
    >>> from lumiform.colorring import forward_model
    >>> from lumiform._grid import grid_mm
    >>> rig = ColorRingRig(gains=(0.7, 0.5, 0.9))
    >>> x, y = grid_mm((20, 20), (0.5, 0.5))
    >>> img = forward_model(1.0, 0.0, np.hypot(x, y), rig=rig)
    >>> cal = calibrate_ring_gains(img, rig=ColorRingRig(), pixel_size_mm=(0.5, 0.5),
    ...                            target_height_mm=1.0)
    >>> [round(g, 6) for g in cal.gains]
    [0.7, 0.5, 0.9]
    """
    check_choice(model, MODELS, "model")
    if not isinstance(rig, ColorRingRig):
        raise InputError(f"`rig` must be a ColorRingRig (the ring geometry); got {rig!r}.")
    img = _check_image(image)
    shape = (img.shape[0], img.shape[1])
    m = check_mask(mask, shape)
    rho = _radius_map(shape, pixel_size_mm, rig)
    check_positive(saturation, "saturation")
    check_positive(dark, "dark", allow_zero=True)
    h = float(target_height_mm)
    if not np.isfinite(h):
        raise InputError(f"`target_height_mm` must be finite; got {target_height_mm!r}.")
    use = m & np.all(img < saturation, axis=-1) & np.all(img > dark, axis=-1)
    n = int(use.sum())
    if n < 10:
        raise CalibrationError(
            f"only {n} usable pixels on the flat target (need >= 10): check exposure "
            "(saturated or dark) and the mask."
        )
    unit = rig.with_gains((1.0, 1.0, 1.0))
    r = rho[use]
    u = _model(np.full(r.shape, h), np.zeros(r.shape), r, unit, model)
    G = img[use]
    den = np.sum(u * u, axis=0)
    if np.any(den <= 0):
        raise CalibrationError("a ring's model gives no light on the flat target.")
    g = np.sum(G * u, axis=0) / den
    res = np.sqrt(np.mean((G - g * u) ** 2, axis=0)) / g
    gains = (float(g[0]), float(g[1]), float(g[2]))
    return RingGainCalibration(
        gains=gains,
        rig=rig.with_gains(gains),
        residual_rms=(float(res[0]), float(res[1]), float(res[2])),
        n_pixels=n,
        model=model,
    )


# --------------------------------------------------------------------------- full calibration


def _usable(img: np.ndarray, saturation: float, dark: float) -> np.ndarray:
    return np.all(img < saturation, axis=-1) & np.all(img > dark, axis=-1)


def _subsample(sel: np.ndarray, n_max: int) -> np.ndarray:
    idx = np.flatnonzero(sel)
    if idx.size > n_max:
        idx = idx[np.linspace(0, idx.size - 1, n_max).astype(np.int64)]
    return idx


def _split_mixing(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A = M diag(g)`` with the rows of ``M`` summing to 1 (a sensor's convention)."""
    try:
        w = np.linalg.solve(A, np.ones(3))
    except np.linalg.LinAlgError:
        raise CalibrationError(
            "the fitted channel mixing is singular: check that the three rings are lit."
        ) from None
    if np.any(w <= 0):
        raise CalibrationError(
            f"the fitted channel mixing {A.round(4).tolist()} has no positive gains: check "
            "the captures (a ring off, or channels swapped)."
        )
    return A * w[None, :], 1.0 / w


def calibrate_ring(
    plate_image: Any,
    sphere_image: Any,
    /,
    *,
    nominal: ColorRingRig,
    pixel_size_mm: tuple[float, float],
    plate_height_mm: float,
    sphere: SphereCap,
    fit_geometry: bool = True,
    max_pixels: int = 3000,
    saturation: float = 0.999,
    dark: float = 0.01,
) -> RingCalibration:
    """Ring geometry, gains and channel crosstalk from a flat plate and a sphere.

    Both targets are of known size and centred on the optical axis: the flat
    plate's surface at `plate_height_mm`, and a sphere cap (`sphere`) whose
    heights and normals follow from its radius and height. For ring radii
    ``R_c`` and heights ``z_c`` the ring model at unit gain gives each pixel's
    three ring signals ``u`` (:func:`lumiform.colorring.forward_model`); the
    image is ``A u`` with ``A = M diag(g)`` (crosstalk times gains). ``A``
    is the linear least-squares fit for given geometry (variable projection)
    and the six geometric parameters are fitted by nonlinear least squares
    (:func:`scipy.optimize.least_squares`) from the `nominal` design. ``A``
    is split into ``M`` with rows summing to 1 and ``g``.

    Parameters
    ----------
    plate_image, sphere_image : array_like, shape (H, W, 3)
        Linear colour captures of the two targets (fractions of full scale).
    nominal : ColorRingRig
        The design values: starting geometry, camera height (from the thin-lens
        relations, :mod:`lumiform.colorring.thinlens`), beam and lobe exponents.
    pixel_size_mm : tuple of float
        ``(dx, dy)`` on the base plane.
    plate_height_mm : float
        Height of the plate's surface.
    sphere : lumiform.sim.parts.SphereCap
        The sphere target's radius and height (its footprint, heights and
        normals are computed from them).
    fit_geometry : bool
        False keeps the nominal radii and heights and fits ``A`` only.
    max_pixels : int
        Pixels used per target (evenly subsampled).
    saturation, dark : float
        Pixels with a channel at or above `saturation` or at or below `dark`
        are left out.

    Returns
    -------
    RingCalibration

    Raises
    ------
    InputError
        Not colour images, images of different sizes, a field beyond the rings.
    CalibrationError
        Too few usable pixels, or a fit that does not converge.

    Examples
    --------
    >>> from lumiform.sim.colorring import render_color_ring, ColorRingLight
    >>> true = ColorRingRig(gains=(0.8, 0.6, 0.7))
    >>> light = ColorRingLight(rig=true, emitters_per_ring=36)
    >>> cap = SphereCap(8.0, 6.0)
    >>> kw = dict(shape=(30, 40), pixel_size_mm=(0.6, 0.6))
    >>> plate, _ = render_color_ring("plate", light=light, **kw)
    >>> ball, _ = render_color_ring(cap, light=light, **kw)
    >>> cal = calibrate_ring(plate, ball, nominal=ColorRingRig(), pixel_size_mm=(0.6, 0.6),
    ...                      plate_height_mm=2.0, sphere=cap, fit_geometry=False)
    >>> [round(g, 3) for g in cal.rig.gains]
    [0.8, 0.6, 0.7]
    """
    from scipy.optimize import least_squares

    if not isinstance(nominal, ColorRingRig):
        raise InputError(f"`nominal` must be a ColorRingRig (the design); got {nominal!r}.")
    if not isinstance(sphere, SphereCap):
        raise InputError(f"`sphere` must be a SphereCap of known size; got {sphere!r}.")
    plate = _check_image(plate_image)
    ball = _check_image(sphere_image)
    if plate.shape != ball.shape:
        raise InputError(
            f"the plate and sphere captures must have the same size; got {plate.shape} and "
            f"{ball.shape}."
        )
    shape = (plate.shape[0], plate.shape[1])
    rho = _radius_map(shape, pixel_size_mm, nominal)
    px = (float(pixel_size_mm[0]), float(pixel_size_mm[1]))
    truth = render_truth(sphere, shape, px)
    inner = ndimage.binary_erosion(truth.mask, iterations=1)
    sel_p = _subsample(_usable(plate, saturation, dark), max_pixels)
    sel_s = _subsample(inner & _usable(ball, saturation, dark), max_pixels)
    if sel_p.size < 20 or sel_s.size < 20:
        raise CalibrationError(
            f"too few usable pixels ({sel_p.size} on the plate, {sel_s.size} on the sphere; "
            "need >= 20 each): check exposure (saturated or dark), that the sphere is "
            "centred on the axis and its size."
        )
    x, y = grid_mm(shape, px)
    r_all = rho.ravel()
    ur = np.stack([x.ravel(), y.ravel()], -1) / np.maximum(r_all, 1e-12)[:, None]
    n = truth.normals.reshape(-1, 3)
    tilt_s = np.arctan2(np.sum(n[sel_s, :2] * ur[sel_s], axis=1), n[sel_s, 2])
    h = np.concatenate(
        [np.full(sel_p.size, float(plate_height_mm)), truth.height_mm.ravel()[sel_s]]
    )
    t = np.concatenate([np.zeros(sel_p.size), tilt_s])
    r = np.concatenate([r_all[sel_p], r_all[sel_s]])
    obs = np.concatenate([plate.reshape(-1, 3)[sel_p], ball.reshape(-1, 3)[sel_s]])
    scale = float(np.mean(obs))
    identity = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    unit = replace(nominal, gains=(1.0, 1.0, 1.0), crosstalk=identity)

    def trio(v: Any) -> tuple[float, float, float]:
        return (float(v[0]), float(v[1]), float(v[2]))

    def design(p: np.ndarray) -> np.ndarray:
        rig = replace(unit, ring_radius_mm=trio(p[:3]), ring_height_mm=trio(p[3:]))
        return _model(h, t, r, rig, "ring")

    def residual(p: np.ndarray) -> np.ndarray:
        U = design(p)
        X, *_ = np.linalg.lstsq(U, obs, rcond=None)
        return ((U @ X - obs) / scale).ravel()

    p0 = np.array([*nominal.ring_radius_mm, *nominal.ring_height_mm])
    if fit_geometry:
        lo = np.concatenate([np.maximum(0.7 * p0[:3], float(rho.max()) + 0.5), 0.5 * p0[3:]])
        hi = np.concatenate([1.3 * p0[:3], np.minimum(1.5 * p0[3:], nominal.camera_height_mm - 1)])
        fit = least_squares(residual, p0, bounds=(lo, hi), x_scale=0.05 * p0, xtol=1e-10)
        if not fit.success:
            raise CalibrationError(f"the ring geometry fit did not converge: {fit.message}")
        p = fit.x
    else:
        p = p0
    U = design(p)
    X, *_ = np.linalg.lstsq(U, obs, rcond=None)
    mix, gains = _split_mixing(X.T)
    err = (U @ X - obs) / float(np.mean(gains))
    rms = float(np.sqrt(np.mean(err**2)))
    per_target = (
        float(np.sqrt(np.mean(err[: sel_p.size] ** 2))),
        float(np.sqrt(np.mean(err[sel_p.size :] ** 2))),
    )
    noise = _noise_rms(plate, _usable(plate, saturation, dark)) / float(np.mean(gains))
    excess = float(np.sqrt(max(rms**2 - noise**2, 0.0)))
    ok = excess <= _MAX_EXCESS
    warning = (
        ""
        if ok
        else (
            f"the ring calibration fits its captures to {100 * rms:.2g} % RMS (plate "
            f"{100 * per_target[0]:.2g} %, sphere {100 * per_target[1]:.2g} %) where their "
            f"noise is {100 * noise:.2g} % ({100 * excess:.2g} % unexplained): check the "
            "targets' sizes and centring on the axis, the plate height, saturation, and "
            "the rig's camera height and beam and lobe exponents; heights measured with "
            "it may be off by several per cent."
        )
    )
    rig = replace(
        nominal,
        ring_radius_mm=trio(p[:3]),
        ring_height_mm=trio(p[3:]),
        gains=trio(gains),
        crosstalk=(trio(mix[0]), trio(mix[1]), trio(mix[2])),
    )
    incident = tuple(
        float(np.degrees(np.arctan2(z, R))) for R, z in zip(p[:3], p[3:], strict=True)
    )
    return RingCalibration(
        rig=rig,
        pixel_size_mm=px,
        shape=shape,
        incident_deg=(incident[0], incident[1], incident[2]),
        residual_rms=rms,
        n_pixels=int(sel_p.size + sel_s.size),
        noise_rms=float(noise),
        residual_targets=per_target,
        excess_rms=excess,
        ok=bool(ok),
        warning=warning,
    )


#: Misfit beyond the noise above which a ring calibration is called poor (fraction of
#: the mean gain).
_MAX_EXCESS = 0.0025


def _noise_rms(image: np.ndarray, usable: np.ndarray) -> float:
    """Robust per-pixel noise of a smooth capture, averaged over the channels.

    1.4826 × the MAD of horizontal neighbour differences, over √2.
    """
    both = usable[:, 1:] & usable[:, :-1]
    if both.sum() < 20:
        return 0.0
    d = (image[:, 1:] - image[:, :-1])[both]
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    return float(np.mean(1.4826 * mad / np.sqrt(2.0)))


def calibrate_sectors(
    sphere_image: Any,
    /,
    *,
    sphere: SphereCap,
    pixel_size_mm: tuple[float, float],
    dark: float = 0.02,
    saturation: float = 0.999,
) -> SectorCalibration:
    """Fit ``M`` of ``I = M n`` to a sphere of known size centred on the axis.

    Linear least squares over the sphere's pixels lit by all three lights;
    pixels the first fit predicts in (or near) an attached shadow of any light
    are dropped and the fit repeated.

    Examples
    --------
    >>> from lumiform.sim.colorring import render_color_sectors
    >>> cap = SphereCap(8.0, 6.0)
    >>> img, _ = render_color_sectors(cap, shape=(60, 80), pixel_size_mm=(0.3, 0.3))
    >>> cal = calibrate_sectors(img, sphere=cap, pixel_size_mm=(0.3, 0.3))
    >>> round(float(cal.matrix[0, 2]), 4)  # power 0.8 · sin 60°
    0.6928
    """
    if not isinstance(sphere, SphereCap):
        raise InputError(f"`sphere` must be a SphereCap of known size; got {sphere!r}.")
    img = _check_image(sphere_image)
    shape = (img.shape[0], img.shape[1])
    px = (float(pixel_size_mm[0]), float(pixel_size_mm[1]))
    truth = render_truth(sphere, shape, px)
    use = ndimage.binary_erosion(truth.mask, iterations=1)
    use &= np.all(img > dark, axis=-1) & np.all(img < saturation, axis=-1)
    n = truth.normals[use]
    obs = img[use]
    if n.shape[0] < 20:
        raise CalibrationError(
            f"only {n.shape[0]} usable sphere pixels (need >= 20): check exposure and that the "
            "sphere is centred on the axis."
        )
    keep = np.ones(n.shape[0], bool)
    for _ in range(3):
        X, *_ = np.linalg.lstsq(n[keep], obs[keep], rcond=None)
        pred = n @ X
        keep = np.all(pred > 2 * dark, axis=-1)
        if keep.sum() < 20:
            raise CalibrationError("the sphere is in shadow of a light almost everywhere.")
    M = X.T
    if np.linalg.cond(M) > 1e4:
        raise CalibrationError(
            f"the fitted colour-channel model is singular (condition {np.linalg.cond(M):.3g}): "
            "the three lights must come from three different directions."
        )
    res = float(np.sqrt(np.mean((n[keep] @ X - obs[keep]) ** 2)) / np.mean(obs[keep]))
    return SectorCalibration(M, px, shape, res, int(keep.sum()))
