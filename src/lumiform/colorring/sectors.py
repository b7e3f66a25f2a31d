"""Full normals from one colour image: three coloured lights (Hernández et al. 2007).

A symmetric colour ring cannot tell in which direction a surface tilts
(:mod:`lumiform.colorring` measures the radial tilt only). Three coloured
lights from three azimuths can: for a Lambertian surface lit by all three,
the colour of a pixel is linear in its normal,

``I = ρ_a M n``,   ``M = X diag(e) Lᵀ``,

with ``L`` the light directions (rows), ``e`` their powers, ``X`` the
camera's channel crosstalk and ``ρ_a`` the albedo (Hernández, Vogiatzis,
Brostow, Stenger and Cipolla, ICCV 2007, Eq. 2: the "colour-channel linear
model"). ``M`` is calibrated once, by linear least squares, from a sphere of
known size (known normals; :func:`lumiform.calibrate.calibrate_sectors`) — the
crosstalk is inside it, never assumed.
Then ``n = M⁻¹ I / |M⁻¹ I|`` per pixel, and the normals go to
:func:`lumiform.integrate.integrate_normals` like photometric stereo's.
Pixels where a light does not reach (attached shadow), saturated or dark are
invalid.

References
----------
.. [1] Hernández, C.; Vogiatzis, G.; Brostow, G. J.; Stenger, B.; Cipolla, R.
   Non-rigid photometric stereo with colored lights. ICCV 2007.
   https://doi.org/10.1109/ICCV.2007.4408939
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform import integrate
from lumiform._checks import check_mask
from lumiform.colorring.model import _check_image
from lumiform.errors import CalibrationError

__all__ = [
    "SectorCalibration",
    "SectorResult",
    "reconstruct_sectors",
    "solve_sectors",
]


@dataclass(frozen=True)
class SectorCalibration:
    """The colour-channel linear model ``I = M n`` of one rig and field of view.

    Attributes
    ----------
    matrix : numpy.ndarray, shape (3, 3)
        ``M`` (rows: camera channels; columns: normal x, y, z).
    pixel_size_mm : tuple of float
    shape : tuple of int
        Field of view of the calibration captures.
    residual_rms : float
        RMS misfit on the sphere, as a fraction of the mean signal.
    n_pixels : int
    """

    matrix: np.ndarray
    pixel_size_mm: tuple[float, float]
    shape: tuple[int, int]
    residual_rms: float
    n_pixels: int


@dataclass(frozen=True)
class SectorResult:
    """Output of :func:`solve_sectors`: unit normals (NaN where invalid), albedo, validity."""

    normals: np.ndarray
    albedo: np.ndarray
    valid: np.ndarray


def solve_sectors(
    image: Any,
    /,
    *,
    calibration: SectorCalibration | None,
    mask: Any = None,
    dark: float = 0.01,
    saturation: float = 0.999,
    min_nz: float = 0.1,
) -> SectorResult:
    """Per-pixel normals ``n = M⁻¹ I / |M⁻¹ I|`` of one colour image.

    A pixel is invalid where a channel is saturated or dark (an attached
    shadow breaks the linear model), or the normal's z-component is below
    `min_nz`.

    Raises
    ------
    CalibrationError
        No calibration, or an image of another size than the calibration's.
    InputError
        Not a colour image.
    """
    if not isinstance(calibration, SectorCalibration):
        raise CalibrationError(
            "no colour-light calibration: capture a sphere of known size under the three "
            "lights and run lumiform.calibrate.calibrate_sectors."
        )
    img = _check_image(image)
    shape = (img.shape[0], img.shape[1])
    if shape != tuple(calibration.shape):
        raise CalibrationError(
            f"the image is {shape[1]}x{shape[0]} px but the colour-light calibration was made "
            f"at {calibration.shape[1]}x{calibration.shape[0]} px: calibrate at this field "
            "of view."
        )
    m = check_mask(mask, shape)
    b = img @ np.linalg.inv(calibration.matrix).T
    albedo = np.linalg.norm(b, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = b / albedo[..., None]
    ok = m & np.all(img > dark, axis=-1) & np.all(img < saturation, axis=-1)
    ok &= np.isfinite(n[..., 2]) & (n[..., 2] > min_nz)
    return SectorResult(
        normals=np.where(ok[..., None], n, np.nan),
        albedo=np.where(ok, albedo, np.nan),
        valid=ok,
    )


def reconstruct_sectors(
    image: Any,
    /,
    *,
    calibration: SectorCalibration | None,
    pixel_size_mm: tuple[float, float],
    method: str = "dct",
    base_border_px: int = 3,
) -> np.ndarray:
    """Height map (mm) from one colour image: normals, integration, base at 0.

    The normals of :func:`solve_sectors` are integrated by
    :func:`lumiform.integrate.integrate_normals` over the valid pixels
    (invalid ones take the base normal), and the median of a
    `base_border_px` wide border (the base plane around the part) is set to 0.

    Examples
    --------
    >>> from lumiform.calibrate import calibrate_sectors
    >>> from lumiform.sim.colorring import render_color_sectors
    >>> from lumiform.sim.parts import SphereCap
    >>> cap = SphereCap(8.0, 6.0)
    >>> ball, _ = render_color_sectors(cap, shape=(60, 80), pixel_size_mm=(0.3, 0.3))
    >>> cal = calibrate_sectors(ball, sphere=cap, pixel_size_mm=(0.3, 0.3))
    >>> img, truth = render_color_sectors("seed-convex", shape=(60, 80), pixel_size_mm=(0.3, 0.3))
    >>> z = reconstruct_sectors(img, calibration=cal, pixel_size_mm=(0.3, 0.3))
    >>> bool(abs(z.max() - 3.0) < 0.1)
    True
    """
    res = solve_sectors(image, calibration=calibration)
    if not isinstance(calibration, SectorCalibration):  # solve_sectors raised already
        raise CalibrationError("no colour-light calibration.")
    px = (float(pixel_size_mm[0]), float(pixel_size_mm[1]))
    if not np.allclose(px, calibration.pixel_size_mm, rtol=1e-6):
        raise CalibrationError(
            f"`pixel_size_mm` {px} does not match the colour-light calibration "
            f"{calibration.pixel_size_mm}: calibrate at this field of view."
        )
    n = np.where(res.valid[..., None], res.normals, np.array([0.0, 0.0, 1.0]))
    z = integrate.integrate_normals(n, method=method, spacing=px)
    b = int(base_border_px)
    border = np.ones(z.shape, bool)
    border[b:-b, b:-b] = False
    z = z - float(np.median(z[border]))
    return np.where(res.valid, z, np.nan)
