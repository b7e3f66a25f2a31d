"""Simulated colour ring light: three rings of point emitters and a colour camera.

The rig of seed 000: red, green and blue LED rings centred on the optical axis
at radii ``R_c`` and heights ``z_c`` (:class:`lumiform.colorring.ColorRingRig`),
each ring ``emitters_per_ring`` point LEDs tilted toward the axis at their
mounted (incident) angle ``atan(z_c / R_c)``, with a ``cos^m`` beam about that
axis and inverse-square falloff. The surface reflects each LED's light into
the camera through the seed's specular lobe: an LED whose direction makes the
angle ``γ_e`` with the mirror direction of the view ray (toward the lens centre
at height ``H`` on the axis) contributes ``cos θ · max(cos γ_e, 0)^n`` times
its irradiance weight (``n = lobe_exponent``; 1 is the seed's lobe). Unlike the
seed's planar model, every LED of the ring contributes, in 3D: the forward
model ``lumiform.colorring.forward_model(..., model="ring")`` is the same
emission model for a continuous ring (it matches this renderer to < 0.1 % of
the gain at 72 LEDs per ring; the seed's ``model="seed"`` is off by 30 % on a
plate and more than 100 % on a cap's flanks).

The camera is a colour sensor: linear signal per channel, then a 3×3 channel
crosstalk matrix (identity for a 3-CCD camera; a Bayer sensor leaks about
10 % into its neighbours), shot and read noise and saturation, through
:class:`lumiform.sim.camera.OrthographicCamera`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lumiform._checks import check_positive
from lumiform.colorring.model import ColorRingRig
from lumiform.errors import InputError
from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.parts import PARTS, SEED_SAMPLES, Part, PartTruth, render_truth

__all__ = [
    "BAYER_CROSSTALK",
    "ColorRingLight",
    "render_color_ring",
    "render_color_sectors",
    "ring_part",
]

#: A typical Bayer sensor's channel mixing (rows: output R, G, B; columns:
#: light of the red, green and blue rings); rows sum to 1.
BAYER_CROSSTALK = ((0.86, 0.12, 0.02), (0.08, 0.84, 0.08), (0.02, 0.12, 0.86))


@dataclass(frozen=True)
class ColorRingLight:
    """Three rings of point LEDs.

    Parameters
    ----------
    rig : ColorRingRig
        Ring radii and heights and the camera height; its gains are the
        rings' powers (signal on a flat target at the field centre).
    emitters_per_ring : int
        Point LEDs per ring, evenly spaced in azimuth.
    beam_exponent : float, optional
        LED beam ``cos^m`` about the LED's axis, aimed at the field centre;
        None (default) takes ``rig.beam_exponent``.
    lobe_exponent : float, optional
        Exponent of the specular lobe ``cos^n γ`` (1: the seed's model); None
        (default) takes ``rig.lobe_exponent``. Set them on the rig to keep the
        ring forward model consistent with the renderer.

    Examples
    --------
    >>> light = ColorRingLight(emitters_per_ring=8)
    >>> light.emitters(0).shape
    (8, 3)
    """

    rig: ColorRingRig = field(default_factory=ColorRingRig)
    emitters_per_ring: int = 72
    beam_exponent: float | None = None
    lobe_exponent: float | None = None

    def __post_init__(self) -> None:
        if int(self.emitters_per_ring) < 1:
            raise InputError(f"`emitters_per_ring` must be >= 1; got {self.emitters_per_ring!r}.")
        beam = self.rig.beam_exponent if self.beam_exponent is None else self.beam_exponent
        lobe = self.rig.lobe_exponent if self.lobe_exponent is None else self.lobe_exponent
        object.__setattr__(
            self, "beam_exponent", check_positive(beam, "beam_exponent", allow_zero=True)
        )
        object.__setattr__(self, "lobe_exponent", check_positive(lobe, "lobe_exponent"))

    def emitters(self, ring: int) -> np.ndarray:
        """LED positions of one ring (0 red, 1 green, 2 blue), ``(M, 3)`` in mm."""
        if ring not in (0, 1, 2):
            raise InputError(f"`ring` must be 0, 1 or 2 (red, green, blue); got {ring!r}.")
        az = 2 * np.pi * (np.arange(self.emitters_per_ring) + 0.5) / self.emitters_per_ring
        R, z = self.rig.ring_radius_mm[ring], self.rig.ring_height_mm[ring]
        return np.stack([R * np.cos(az), R * np.sin(az), np.full(az.shape, z)], axis=1)

    def _kernel(self, ring: int, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        leds = self.emitters(ring)
        m_exp, n_exp = float(self.beam_exponent or 0.0), float(self.lobe_exponent or 1.0)
        cam = np.array([0.0, 0.0, self.rig.camera_height_mm])
        view = cam - points
        view /= np.linalg.norm(view, axis=1, keepdims=True)
        mirror = 2 * np.einsum("ij,ij->i", normals, view)[:, None] * normals - view
        total = np.zeros(points.shape[0])
        for led in leds:
            axis = -led / np.linalg.norm(led)  # aimed at the field centre
            to_led = led - points
            dist = np.linalg.norm(to_led, axis=1)
            l_dir = to_led / dist[:, None]
            beam = np.clip(-(l_dir @ axis), 0.0, None) ** m_exp
            cos_g = np.clip(np.einsum("ij,ij->i", l_dir, mirror), 0.0, None)
            total += beam * cos_g**n_exp / dist**2
        cos_t = np.clip(normals[:, 2], 0.0, None)
        return total * cos_t

    def signal(self, points_mm: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Linear signal of the three rings at surface points, ``(N, 3)``.

        Each ring is scaled so that a flat surface at the field centre gives
        the seed's value ``g_c cos^n γ_c`` there (``g_c`` = ``rig.gains``).
        """
        out = np.empty((points_mm.shape[0], 3))
        for c in range(3):
            # flat at the field centre every LED sees the same γ = 90° − β_c, so
            # dividing by M·beam/d² there gives the seed's g_c·cos^n γ exactly
            R, z = self.rig.ring_radius_mm[c], self.rig.ring_height_mm[c]
            ref = self.emitters_per_ring / (R * R + z * z)
            out[:, c] = self.rig.gains[c] * self._kernel(c, points_mm, normals) / ref
        return out


def render_color_ring(
    part: Part | str,
    /,
    *,
    light: ColorRingLight | None = None,
    shape: tuple[int, int] = (90, 120),
    pixel_size_mm: tuple[float, float] = (0.2, 0.2),
    crosstalk: Any = None,
    camera: OrthographicCamera | None = None,
    seed: int = 0,
) -> tuple[np.ndarray, PartTruth]:
    """Render one colour image of a part under the three rings.

    Parameters
    ----------
    part : Part or str
        A part of :mod:`lumiform.sim.parts` (centred on the axis).
    light : ColorRingLight, optional
        Default: :class:`ColorRingLight` with the default rig.
    shape, pixel_size_mm
        Image size ``(H, W)`` and pixel footprint; the default is the seed's
        24 × 18 mm field of view at 0.2 mm.
    crosstalk : array_like (3, 3), optional
        Channel mixing; None is the identity (3-CCD), :data:`BAYER_CROSSTALK`
        a Bayer sensor.
    camera : OrthographicCamera, optional
        Sensor (noise, bit depth, saturation). None returns the noise-free
        linear signal as float64 (no saturation).
    seed : int
        Seed of the noise generator.

    Returns
    -------
    image : numpy.ndarray, shape (H, W, 3)
        Float64 signal (fractions of full scale) or the camera's integers.
    truth : PartTruth
        Heights, normals and footprint.

    Examples
    --------
    >>> img, truth = render_color_ring("plate", shape=(4, 6), pixel_size_mm=(1.0, 1.0))
    >>> img.shape, img.dtype
    ((4, 6, 3), dtype('float64'))
    """
    light = light if light is not None else ColorRingLight()
    truth = render_truth(_resolve(part), shape, pixel_size_mm)
    H, W = shape
    from lumiform._grid import grid_mm

    x, y = grid_mm(shape, truth.pixel_size_mm)
    points = np.stack([x.ravel(), y.ravel(), truth.height_mm.ravel()], axis=1)
    sig = light.signal(points, truth.normals.reshape(-1, 3))
    if crosstalk is not None:
        sig = sig @ _mixing(crosstalk).T
    image = sig.reshape(H, W, 3)
    if camera is None:
        return image, truth
    if camera.shape != (H, W):
        raise InputError(
            f"`camera` resolution {camera.shape} does not match `shape` {tuple(shape)}."
        )
    return camera.expose(image, np.random.default_rng(seed)), truth


def _sector_dirs(elevation_deg: float, azimuths_deg: tuple[float, float, float]) -> np.ndarray:
    el = np.radians(elevation_deg)
    az = np.radians(np.asarray(azimuths_deg, dtype=np.float64))
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full(3, np.sin(el))], 1)


def render_color_sectors(
    part: Part | str,
    /,
    *,
    elevation_deg: float = 60.0,
    azimuths_deg: tuple[float, float, float] = (90.0, 210.0, 330.0),
    powers: tuple[float, float, float] = (0.8, 0.8, 0.8),
    shape: tuple[int, int] = (90, 120),
    pixel_size_mm: tuple[float, float] = (0.2, 0.2),
    crosstalk: Any = None,
    camera: OrthographicCamera | None = None,
    seed: int = 0,
) -> tuple[np.ndarray, PartTruth]:
    """One colour image under three distant coloured lights from three azimuths.

    The single-shot colour photometric-stereo rig (Hernández et al., ICCV
    2007): a red, a green and a blue light (or three colour sectors of a ring
    far from the part) at `elevation_deg` and `azimuths_deg` (counter-clockwise
    from +x), a Lambertian surface of albedo 1: light ``j`` gives
    ``powers[j] · max(n · l_j, 0)``, then the channel crosstalk (rows: output
    channels) and the camera.

    Returns
    -------
    image : numpy.ndarray, shape (H, W, 3)
        As :func:`render_color_ring`.
    truth : PartTruth

    Examples
    --------
    >>> img, _ = render_color_sectors("plate", shape=(4, 6), pixel_size_mm=(1.0, 1.0))
    >>> round(float(img[0, 0, 0]), 4)  # 0.8 · sin 60°
    0.6928
    """
    truth = render_truth(_resolve(part), shape, pixel_size_mm)
    dirs = _sector_dirs(float(elevation_deg), azimuths_deg)
    p = np.asarray(powers, dtype=np.float64)
    if p.shape != (3,) or np.any(p < 0):
        raise InputError(f"`powers` must be 3 non-negative numbers; got {powers!r}.")
    sig = np.clip(truth.normals @ dirs.T, 0.0, None) * p
    if crosstalk is not None:
        sig = sig @ _mixing(crosstalk).T
    if camera is None:
        return sig, truth
    if camera.shape != tuple(shape):
        raise InputError(
            f"`camera` resolution {camera.shape} does not match `shape` {tuple(shape)}."
        )
    return camera.expose(sig, np.random.default_rng(seed)), truth


def _mixing(crosstalk: Any) -> np.ndarray:
    mix = np.asarray(crosstalk, dtype=np.float64)
    if mix.shape != (3, 3) or not np.all(np.isfinite(mix)) or np.any(mix < 0):
        raise InputError(f"`crosstalk` must be a finite non-negative (3, 3) matrix; got {mix!r}.")
    return mix


def _resolve(part: Part | str) -> Part | str:
    """Names of :data:`lumiform.sim.parts.SEED_SAMPLES` as well as :data:`PARTS`."""
    if isinstance(part, str) and part in SEED_SAMPLES:
        return SEED_SAMPLES[part]
    return part


def ring_part(name: str) -> Part:
    """A part by name: the seed's samples (:data:`SEED_SAMPLES`) or the library's.

    Examples
    --------
    >>> ring_part("seed-concave").size_mm[2]
    -3.0
    """
    if name in SEED_SAMPLES:
        return SEED_SAMPLES[name]
    if name in PARTS:
        return PARTS[name]
    raise InputError(
        f"unknown part {name!r}; choose one of {sorted(SEED_SAMPLES)} (the seed's samples) "
        f"or {sorted(PARTS)}."
    )
