"""The calibrated colour ring light: the record a ring calibration produces.

:func:`lumiform.calibrate.calibrate_ring` fits it from captures of known
targets; the solvers of :mod:`lumiform.colorring.reconstruct` take it. The
record lives with the method so that the method needs nothing from the
calibration layer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform.colorring.model import ColorRingRig
from lumiform.errors import CalibrationError, InputError

__all__ = ["RingCalibration"]


@dataclass(frozen=True)
class RingCalibration:
    """Result of :func:`calibrate_ring`: the rig as measured, for one field of view.

    Attributes
    ----------
    rig : ColorRingRig
        Ring radii and heights, channel gains and crosstalk as fitted (the
        camera height, beam and lobe exponents as given).
    pixel_size_mm : tuple of float
        ``(dx, dy)`` of the calibration captures.
    shape : tuple of int
        ``(H, W)`` of the calibration captures.
    incident_deg : tuple of 3 float
        Elevation of each ring seen from the field centre, ``atan(z_c / R_c)``:
        the incident angle on a flat target there and the LEDs' mounted angle
        (they are aimed at the field centre).
    residual_rms : float
        RMS misfit over the pixels used, as a fraction of the mean gain.
    n_pixels : int
        Pixels used (flat target + sphere).
    noise_rms : float
        The captures' own noise (robust, from neighbouring pixels of the plate),
        as a fraction of the mean gain: what `residual_rms` is to be compared with.
    residual_targets : tuple of 2 float
        RMS misfit on the plate and on the sphere separately.
    excess_rms : float
        The misfit beyond the noise, ``sqrt(residual_rms² − noise_rms²)``.
    ok : bool
        False when `excess_rms` is above 0.25 % of the gain (measured at 0.5 %
        noise: 0.12 % for correct targets, 0.29–0.30 % with the sphere 1 mm
        lower or the plate 1 mm higher than stated).
    warning : str
        Why not ok (and what to check), "" when ok.
    """

    rig: ColorRingRig
    pixel_size_mm: tuple[float, float]
    shape: tuple[int, int]
    incident_deg: tuple[float, float, float]
    residual_rms: float
    n_pixels: int
    noise_rms: float = 0.0
    residual_targets: tuple[float, float] = (0.0, 0.0)
    excess_rms: float = 0.0
    ok: bool = True
    warning: str = ""

    def check_field(self, shape: tuple[int, int], pixel_size_mm: Any) -> None:
        """Raise CalibrationError unless an image matches the calibrated field of view."""
        try:
            px = tuple(float(v) for v in pixel_size_mm)
        except (TypeError, ValueError):
            raise InputError(
                f"`pixel_size_mm` must be a pair (dx, dy) in mm; got {pixel_size_mm!r}."
            ) from None
        if tuple(shape) != tuple(self.shape) or not np.allclose(px, self.pixel_size_mm, rtol=1e-6):
            fov = (shape[1] * px[0], shape[0] * px[1])
            cal = (self.shape[1] * self.pixel_size_mm[0], self.shape[0] * self.pixel_size_mm[1])
            raise CalibrationError(
                f"the image ({shape[1]}x{shape[0]} px at {px[0]:g} x {px[1]:g} mm, field "
                f"{fov[0]:.3g} x {fov[1]:.3g} mm) does not match the ring calibration "
                f"({self.shape[1]}x{self.shape[0]} px at {self.pixel_size_mm[0]:g} x "
                f"{self.pixel_size_mm[1]:g} mm, field {cal[0]:.3g} x {cal[1]:.3g} mm): "
                "calibrate the ring light at this field of view."
            )
