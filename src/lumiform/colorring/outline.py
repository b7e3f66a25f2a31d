"""The part's outline and the base plane around it (colour ring, issue 18).

The base plane around a part is flat at ``h = 0`` in every capture, so its
colour is the ring model's at tilt 0 times the channel gains. That makes it a
running calibration (:func:`base_gains`, the gains re-fitted there) and tells
the part from the base (:func:`part_outline`: where the colour is not the
base's). :func:`part_footprint` is the older outline from a tilt field.

References
----------
.. [1] Wu, F.; Li, S.; Zhang, X.; Zeng, W. A single image 3D reconstruction
   method based on a novel monocular vision system. Sensors 2020, 20, 7045.
   https://doi.org/10.3390/s20247045
.. [2] Holland, P. W.; Welsch, R. E. Robust regression using iteratively
   reweighted least-squares. Communications in Statistics — Theory and Methods
   1977, 6, 813–827. https://doi.org/10.1080/03610927708827533
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from lumiform._checks import check_positive
from lumiform.colorring.model import (
    ColorRingRig,
    _arrays,
    _check_image,
    _radius_map,
    forward_model,
)

__all__ = ["PartOutline", "base_gains", "part_footprint", "part_outline"]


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


def base_gains(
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
