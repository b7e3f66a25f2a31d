"""Simulated segmented ring light (Smart View SL-120W, seed thesis 002 §4.3.2).

The ring is an annulus of LEDs (inner Ø120 mm, outer Ø172 mm) mounted parallel
to the base plane at ``working_distance_mm`` above it, split into four
switchable segments. Each segment is modelled as a grid of point emitters
(Lambertian LEDs facing the part), so the light direction and irradiance vary
across the field with inverse-square falloff like the real ring. The
``distant`` mode replaces each segment by one distant light along the
direction from the field centre to the segment's centroid — the model classic
photometric stereo assumes.

Segment ``k`` is centred at azimuth ``k · 360°/n_segments`` counted from +x
toward +y: with four segments the order is right, up, left, down.

In near mode every emitter is shaded on its own (:meth:`RingLight.shade`): its
inverse-square, Lambertian irradiance ``cos θ_e max(n·v_e, 0) / r_e³`` is
clipped at the surface's tangent plane per emitter (an attached shadow that
hides part of a segment) and dropped where the height map hides the emitter
(a cast shadow; a segment's shadow is soft, with a penumbra where some of its
LEDs are hidden).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from scipy import special

from lumiform._checks import check_choice, check_positive
from lumiform.errors import InputError

__all__ = ["RingLight"]

_MODES = ("near", "distant")


@dataclass(frozen=True)
class RingLight:
    """Geometry of a segmented LED ring light.

    Parameters
    ----------
    inner_diameter_mm, outer_diameter_mm : float
        Diameters of the LED annulus (SL-120W: 120 and 172 mm).
    working_distance_mm : float
        Height of the LED plane above the base plane.
    n_segments : int
        Number of switchable segments (4 on the SL-120W).
    emitters_per_segment : int
        Point emitters along each segment's arc (per radial row).
    radial_rows : int
        Rows of emitters across the annulus width.
    mode : {"near", "distant"}
        Rendering model; see the module docstring. Distant (the idealisation
        of classic photometric stereo) by default; near is the physical ring,
        what ``lumiform simulate ps`` and the demo use.

    Examples
    --------
    >>> ring = RingLight(working_distance_mm=100.0)
    >>> d = ring.distant_directions()
    >>> d.shape, bool(d[0, 0] > 0), bool(d[1, 1] > 0)
    ((4, 3), True, True)
    """

    inner_diameter_mm: float = 120.0
    outer_diameter_mm: float = 172.0
    working_distance_mm: float = 100.0
    n_segments: int = 4
    emitters_per_segment: int = 16
    radial_rows: int = 2
    mode: str = "distant"

    def __post_init__(self) -> None:
        check_positive(self.inner_diameter_mm, "inner_diameter_mm", allow_zero=True)
        check_positive(self.outer_diameter_mm, "outer_diameter_mm")
        check_positive(self.working_distance_mm, "working_distance_mm")
        if self.outer_diameter_mm <= self.inner_diameter_mm:
            raise InputError(
                f"`outer_diameter_mm` ({self.outer_diameter_mm}) must exceed "
                f"`inner_diameter_mm` ({self.inner_diameter_mm})."
            )
        if self.n_segments < 3:
            raise InputError(
                f"`n_segments` must be >= 3 for photometric stereo; got {self.n_segments}."
            )
        if self.emitters_per_segment < 1 or self.radial_rows < 1:
            raise InputError("`emitters_per_segment` and `radial_rows` must be >= 1.")
        check_choice(self.mode, _MODES, "mode")

    def emitters(self, segment: int) -> np.ndarray:
        """Positions of one segment's point emitters, ``(M, 3)`` in mm (camera frame)."""
        if not 0 <= segment < self.n_segments:
            raise InputError(f"`segment` must be in 0..{self.n_segments - 1}; got {segment}.")
        span = 2 * np.pi / self.n_segments
        centre = segment * span
        n_arc = self.emitters_per_segment
        azimuth = centre - span / 2 + (np.arange(n_arc) + 0.5) * span / n_arc
        r_in, r_out = self.inner_diameter_mm / 2, self.outer_diameter_mm / 2
        radius = r_in + (np.arange(self.radial_rows) + 0.5) * (r_out - r_in) / self.radial_rows
        az, rad = np.meshgrid(azimuth, radius)
        z = np.full(az.size, self.working_distance_mm)
        return np.stack([(rad * np.cos(az)).ravel(), (rad * np.sin(az)).ravel(), z], axis=1)

    def centroid(self, segment: int) -> np.ndarray:
        """Centroid of a segment's emitters, ``(3,)`` in mm."""
        return self.emitters(segment).mean(axis=0)

    def distant_directions(self) -> np.ndarray:
        """Unit directions from the field centre to each segment's centroid, ``(K, 3)``."""
        c = np.stack([self.centroid(k) for k in range(self.n_segments)])
        return c / np.linalg.norm(c, axis=1, keepdims=True)

    def light_vector(self, segment: int, points_mm: np.ndarray) -> np.ndarray:
        """Summed light vector of one segment at surface points, ``(N, 3)``.

        ``V = Σ_e w_e d_e`` with ``d_e`` the unit vector to emitter e and
        ``w_e = cos θ_e / r_e²`` its irradiance weight, normalised like
        :meth:`irradiance`. For a surface that faces every emitter of the
        segment, ``irradiance = n · V`` exactly; where some emitters are behind
        the surface, ``max(n · V, 0)`` is only an approximation. In distant mode
        V is the segment's direction over its z component.
        """
        if self.mode == "distant":
            d = self.distant_directions()[segment]
            return np.broadcast_to(d / d[2], points_mm.shape).copy()
        total = np.zeros_like(points_mm, dtype=np.float64)
        reference = 0.0
        for e in self.emitters(segment):
            v = e - points_mm
            dist2 = np.einsum("ij,ij->i", v, v)
            dist = np.sqrt(dist2)
            cos_emitter = np.clip(v[:, 2] / dist, 0.0, None)
            total += v * (cos_emitter / (dist2 * dist))[:, None]
            reference += e[2] ** 2 / float(e @ e) ** 2
        return total / reference

    def segment_coverage(
        self, segment: int, points_mm: np.ndarray, rays: np.ndarray, blur_rad: float
    ) -> np.ndarray:
        """How much of a ray's view the segment's diffuser fills, ``(N,)`` in [0, 1].

        A real segment sits behind a diffuser plate, so a mirror sees it as a
        uniformly bright annular sector (radii ``inner/outer_diameter_mm / 2``,
        the segment's azimuth span, in the plane ``z = working_distance_mm``),
        not as separate LEDs. Each ray ``points_mm + t·rays`` (``rays`` unit,
        ``(N, 3)``) is intersected with that plane; the result is the product of
        soft steps ``Φ(d / w)`` over the signed distances ``d`` (mm) of the hit
        point inside the sector's four edges, with ``w = t · blur_rad`` the
        footprint of an angular blur (lens, defocus). Rays that do not rise
        toward the ring give 0.
        """
        if not 0 <= segment < self.n_segments:
            raise InputError(f"`segment` must be in 0..{self.n_segments - 1}; got {segment}.")
        rises = rays[:, 2] > 1e-9
        t = np.where(
            rises,
            (self.working_distance_mm - points_mm[:, 2]) / np.where(rises, rays[:, 2], 1.0),
            0.0,
        )
        hit = points_mm + t[:, None] * rays
        radius = np.hypot(hit[:, 0], hit[:, 1])
        span = 2 * np.pi / self.n_segments
        off = np.angle(np.exp(1j * (np.arctan2(hit[:, 1], hit[:, 0]) - segment * span)))
        width = np.maximum(t * blur_rad, 1e-9)
        inside = (
            special.ndtr((radius - self.inner_diameter_mm / 2) / width)
            * special.ndtr((self.outer_diameter_mm / 2 - radius) / width)
            * special.ndtr(radius * (span / 2 - np.abs(off)) / width)
        )
        return np.where(rises & (t > 0), inside, 0.0)

    def _reference(self, segment: int) -> float:
        """Irradiance of a segment on a flat surface at the field centre (normaliser)."""
        e = self.emitters(segment)
        return float(np.sum(e[:, 2] ** 2 / np.sum(e**2, axis=1) ** 2))

    def shade(
        self,
        segment: int,
        points_mm: np.ndarray,
        normals: np.ndarray,
        visible: np.ndarray | None = None,
        *,
        albedo: np.ndarray | None = None,
    ) -> np.ndarray:
        """Near-mode irradiance per emitter, averaged over each pixel's normal samples.

        Parameters
        ----------
        segment : int
            Segment index.
        points_mm : numpy.ndarray, shape (N, 3)
            Surface point of each pixel (its centre).
        normals : numpy.ndarray, shape (N, S, 3)
            S unit-normal samples across each pixel's footprint.
        visible : numpy.ndarray of bool, shape (M, N), optional
            Which of the segment's M emitters each point sees (cast shadows);
            all if None.
        albedo : numpy.ndarray, shape (N, S), optional
            Reflectance of each sample (1 if None): the result is then radiance.

        Returns
        -------
        numpy.ndarray, shape (N,)
            ``mean_s ρ_s Σ_e vis_e cos θ_e max(n_s·v_e, 0) / r_e³`` (``v_e`` from the
            point to emitter e, ``θ_e`` its angle from the LED's axis −z),
            relative to a flat surface at the field centre, like :meth:`irradiance`.
        """
        emitters = self.emitters(segment)
        if visible is None:
            visible = np.ones((emitters.shape[0], points_mm.shape[0]), dtype=bool)
        if albedo is None:
            albedo = np.ones(normals.shape[:2])
        out = _shade_emitters(
            np.ascontiguousarray(points_mm, dtype=np.float64),
            np.ascontiguousarray(normals, dtype=np.float64),
            np.ascontiguousarray(albedo, dtype=np.float64),
            emitters,
            np.ascontiguousarray(visible),
        )
        return out / self._reference(segment)

    def irradiance(self, segment: int, points_mm: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Irradiance from one segment on surface points, without shadows.

        Parameters
        ----------
        segment : int
            Segment index.
        points_mm : numpy.ndarray, shape (N, 3)
            Surface points in mm.
        normals : numpy.ndarray, shape (N, 3)
            Unit normals at the points.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Irradiance relative to that on a flat surface at the field centre:
            1.0 there, in both modes (``max(n·l, 0)/l_z`` in distant mode).
        """
        if self.mode == "distant":
            d = self.distant_directions()[segment]
            return np.clip(normals @ d, 0.0, None) / d[2]
        emitters = self.emitters(segment)
        total = np.zeros(points_mm.shape[0])
        reference = 0.0
        for e in emitters:
            v = e - points_mm
            dist2 = np.einsum("ij,ij->i", v, v)
            dist = np.sqrt(dist2)
            cos_surface = np.clip(np.einsum("ij,ij->i", normals, v) / dist, 0.0, None)
            cos_emitter = np.clip(v[:, 2] / dist, 0.0, None)  # LED faces −z, toward the part
            total += cos_surface * cos_emitter / dist2
            reference += e[2] ** 2 / float(e @ e) ** 2  # flat surface at the origin
        return total / reference


@njit(parallel=True, cache=True)
def _shade_emitters(points, normals, albedo, emitters, visible):  # pragma: no cover - compiled
    """Σ over seen emitters of cos θ_e max(n·v, 0)/r³, averaged over each pixel's normals."""
    N, S, _ = normals.shape
    M = emitters.shape[0]
    out = np.zeros(N)
    for i in prange(N):
        total = 0.0
        for e in range(M):
            if not visible[e, i]:
                continue
            vx = emitters[e, 0] - points[i, 0]
            vy = emitters[e, 1] - points[i, 1]
            vz = emitters[e, 2] - points[i, 2]
            d2 = vx * vx + vy * vy + vz * vz
            d = np.sqrt(d2)
            if vz <= 0.0:
                continue
            g = (vz / d) / (d2 * d)
            acc = 0.0
            for s in range(S):
                dot = normals[i, s, 0] * vx + normals[i, s, 1] * vy + normals[i, s, 2] * vz
                if dot > 0.0:
                    acc += albedo[i, s] * dot
            total += g * acc / S
        out[i] = total
    return out
