"""Near-light models of the ring: extended segments, point LEDs, and their light field.

A ring light a few centimetres above the part lights every point from its own
direction with its own irradiance. Each light ``k`` is modelled as a set of
emitters ``e`` (positions ``S_e``, weights ``w_e``) on a common LED axis ``n_s``
with an angular radiance profile ``cos^μ``; the irradiance of a Lambertian
point P with normal n is

    E_k(P, n) = Σ_e w_e (n_s·(−d_e))^μ max(n·d_e, 0) / r_e²,   d_e = (S_e − P)/r_e,

which for a point that faces every emitter is ``n · V_k(P)`` with the *light
vector* ``V_k(P) = Σ_e w_e (n_s·(−d_e))^μ d_e / r_e²``.

* :class:`SegmentedRing` — each segment a uniformly bright annular sector (a
  diffused arc of LEDs), integrated by quadrature: ``n_arc`` points along the
  arc times ``n_radial`` Gauss–Legendre points across the annulus, weighted by
  area and by a radial radiance profile ``(r / r_mid)^β``. Its parameters are
  what a plant calibrates (:mod:`lumiform.calibrate.segment_ring`): the ring's centre,
  height and tilt and the segments' edges from chrome-sphere reflections, the
  intensities, ``μ`` and ``β`` from a flat target at two heights.
* :class:`PointLights` — one LED per light (the model of Quéau et al. 2018).
* :class:`LightField` — any model's light vectors tabulated on a regular grid
  over the field and a height range, read back by trilinear interpolation: the
  solver's fast path (measured: 1e-4 of ‖V‖ RMS, 2.3e-4 at worst, on a 2 mm
  grid for the SL-120W at 100 mm).

Frame (scene, mm): x right (increasing column), y up (decreasing row), origin
at the image centre on the base plane, z up toward the camera from the base
plane ``z = 0`` — the frame of :mod:`lumiform.sim`.

References
----------
.. [1] Y. Quéau, B. Durix, T. Wu, D. Cremers, F. Lauze and J.-D. Durou,
   "LED-based photometric stereo: modeling, calibration and numerical
   solution", J. Math. Imaging Vis. 60, 313–340, 2018.
   https://doi.org/10.1007/s10851-017-0761-1
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numba import njit, prange

from lumiform._checks import (
    check_positive,
    coerce_float_field,
    coerce_float_tuple,
    coerce_int_field,
    shape_str,
)
from lumiform.errors import InputError

__all__ = [
    "EmitterSet",
    "LightField",
    "NearLightModel",
    "PointLights",
    "SegmentedRing",
    "light_vectors",
]


@dataclass(frozen=True)
class EmitterSet:
    """Every light's emitters, as arrays (what the kernels read).

    Attributes
    ----------
    positions_mm : numpy.ndarray, shape (K, M, 3)
        Emitter positions (scene frame, mm).
    weights : numpy.ndarray, shape (K, M)
        Radiant intensity of each emitter along the LED axis (0 pads a light
        with fewer emitters).
    axis : numpy.ndarray, shape (3,)
        Unit principal direction ``n_s`` of the LEDs (toward the part).
    anisotropy : float
        Exponent μ of the angular profile ``cos^μ`` (1: Lambertian emitter).
    """

    positions_mm: np.ndarray
    weights: np.ndarray
    axis: np.ndarray
    anisotropy: float


class NearLightModel(Protocol):
    """What the near-light solver needs of a model of the lights."""

    @property
    def n_lights(self) -> int:
        """Number of lights (images)."""
        ...

    def emitter_set(self) -> EmitterSet:
        """The lights' emitters."""
        ...


@njit(parallel=True, cache=True)
def _light_vectors(points, positions, weights, axis, mu):  # pragma: no cover - compiled
    N = points.shape[0]
    K, M, _ = positions.shape
    out = np.zeros((N, K, 3))
    for i in prange(N):
        for k in range(K):
            ax = 0.0
            ay = 0.0
            az = 0.0
            for e in range(M):
                w = weights[k, e]
                if w == 0.0:
                    continue
                vx = positions[k, e, 0] - points[i, 0]
                vy = positions[k, e, 1] - points[i, 1]
                vz = positions[k, e, 2] - points[i, 2]
                d2 = vx * vx + vy * vy + vz * vz
                d = math.sqrt(d2)
                cos_e = -(axis[0] * vx + axis[1] * vy + axis[2] * vz) / d
                if cos_e <= 0.0:
                    continue
                g = w * (cos_e if mu == 1.0 else cos_e**mu) / (d2 * d)
                ax += g * vx
                ay += g * vy
                az += g * vz
            out[i, k, 0] = ax
            out[i, k, 1] = ay
            out[i, k, 2] = az
    return out


def light_vectors(emitters: EmitterSet, points_mm: np.ndarray) -> np.ndarray:
    """Light vectors ``V_k(P)`` at surface points, shape ``(N, K, 3)``.

    ``V_k(P) = Σ_e w_e (n_s·(−d_e))^μ (S_e − P) / r_e³``; emitters that do not
    face P (``n_s·(−d_e) <= 0``) contribute nothing. The irradiance of a point
    facing every emitter is ``n · V_k``.
    """
    pts = np.ascontiguousarray(np.asarray(points_mm, dtype=np.float64).reshape(-1, 3))
    return _light_vectors(
        pts,
        np.ascontiguousarray(emitters.positions_mm, dtype=np.float64),
        np.ascontiguousarray(emitters.weights, dtype=np.float64),
        np.ascontiguousarray(emitters.axis, dtype=np.float64),
        float(emitters.anisotropy),
    )


def _rotation(tilt_deg: tuple[float, float]) -> np.ndarray:
    """Rotation of the LED plane: about x by ``tilt_deg[0]``, then about y by ``tilt_deg[1]``."""
    ax, ay = np.radians(tilt_deg)
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    return ry @ rx


def _quarters(n: int) -> tuple[tuple[float, float], ...]:
    """Equal segments centred at ``k · 360°/n`` from +x toward +y."""
    span = 360.0 / n
    return tuple((k * span - span / 2, k * span + span / 2) for k in range(n))


@dataclass(frozen=True)
class SegmentedRing:
    """A segmented ring light: each segment a uniformly bright annular sector.

    Parameters
    ----------
    center_mm : tuple of float
        ``(x, y)`` of the ring's centre (scene frame, mm).
    height_mm : float
        Height of the LED plane's centre above the base plane.
    inner_radius_mm, outer_radius_mm : float
        Radii of the lit annulus (SL-120W: 60 and 86 mm).
    segment_edges_deg : tuple of (float, float)
        Start and end azimuth of each segment in the LED plane, degrees from +x
        toward +y; one pair per light, in image order.
    tilt_deg : tuple of float
        Rotation of the LED plane about x, then about y (0, 0: parallel to the base).
    intensities : tuple of float
        ``φ_k``: the irradiance each segment gives a flat surface at the field
        centre on the base, in the images' units per unit albedo (the
        segment's emitters are scaled so that its own integral gives φ_k there).
    anisotropy : float
        μ >= 0 of the emitters' angular profile ``cos^μ`` (1: Lambertian, a diffuser).
    radial_power : float
        β of the radial radiance profile ``(r / r_mid)^β`` across the annulus.
    n_arc, n_radial : int
        Quadrature points along each segment's arc and across the annulus.

    Examples
    --------
    >>> ring = SegmentedRing()
    >>> V = light_vectors(ring.emitter_set(), np.zeros((1, 3)))
    >>> [round(float(v), 6) for v in V[0, :, 2]]  # flat at the centre: φ_k
    [1.0, 1.0, 1.0, 1.0]
    """

    center_mm: tuple[float, float] = (0.0, 0.0)
    height_mm: float = 100.0
    inner_radius_mm: float = 60.0
    outer_radius_mm: float = 86.0
    segment_edges_deg: tuple[tuple[float, float], ...] = field(
        default_factory=lambda: _quarters(4)
    )
    tilt_deg: tuple[float, float] = (0.0, 0.0)
    intensities: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    anisotropy: float = 1.0
    radial_power: float = 0.0
    n_arc: int = 24
    n_radial: int = 3

    def __post_init__(self) -> None:
        coerce_float_tuple(self, "center_mm", 2)
        coerce_float_field(self, "height_mm", positive=True)
        coerce_float_field(self, "inner_radius_mm")
        coerce_float_field(self, "outer_radius_mm", positive=True)
        if not 0 <= self.inner_radius_mm < self.outer_radius_mm:
            raise InputError(
                f"`inner_radius_mm` ({self.inner_radius_mm:g}) must be >= 0 and below "
                f"`outer_radius_mm` ({self.outer_radius_mm:g})."
            )
        edges = np.asarray(self.segment_edges_deg, dtype=np.float64)
        if edges.ndim != 2 or edges.shape[1] != 2 or edges.shape[0] < 3:
            raise InputError(
                "`segment_edges_deg` must hold one (start, end) pair per light, at least 3; "
                f"got shape {shape_str(edges.shape)}."
            )
        if not np.all(np.isfinite(edges)) or np.any(edges[:, 1] <= edges[:, 0]):
            raise InputError(
                f"`segment_edges_deg` must be finite with end > start; got {edges.tolist()}."
            )
        object.__setattr__(self, "segment_edges_deg", tuple(map(tuple, edges.tolist())))
        coerce_float_tuple(self, "tilt_deg", 2)
        coerce_float_tuple(self, "intensities", edges.shape[0])
        if not all(v > 0 for v in self.intensities):
            raise InputError(f"`intensities` must be > 0; got {list(self.intensities)}.")
        object.__setattr__(
            self, "anisotropy", check_positive(self.anisotropy, "anisotropy", allow_zero=True)
        )
        coerce_float_field(self, "radial_power")
        coerce_int_field(self, "n_arc", minimum=1)
        coerce_int_field(self, "n_radial", minimum=1)

    @classmethod
    def nominal(
        cls,
        *,
        inner_diameter_mm: float = 120.0,
        outer_diameter_mm: float = 172.0,
        working_distance_mm: float = 100.0,
        n_segments: int = 4,
    ) -> SegmentedRing:
        """The ring as its data sheet gives it: centred, level, equal segments."""
        return cls(
            height_mm=working_distance_mm,
            inner_radius_mm=inner_diameter_mm / 2,
            outer_radius_mm=outer_diameter_mm / 2,
            segment_edges_deg=_quarters(int(n_segments)),
            intensities=(1.0,) * int(n_segments),
        )

    @property
    def n_lights(self) -> int:
        """Number of segments."""
        return len(self.segment_edges_deg)

    def rotation(self) -> np.ndarray:
        """Rotation from the ring's own frame (LED plane z = 0) to the scene frame, (3, 3)."""
        return _rotation(self.tilt_deg)

    @property
    def axis(self) -> np.ndarray:
        """Unit principal direction of the LEDs (the LED plane's normal, toward the part)."""
        return self.rotation() @ np.array([0.0, 0.0, -1.0])

    def _quadrature(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        a0, a1 = np.radians(self.segment_edges_deg[k])
        az = a0 + (np.arange(self.n_arc) + 0.5) * (a1 - a0) / self.n_arc
        g, gw = np.polynomial.legendre.leggauss(self.n_radial)
        r0, r1 = self.inner_radius_mm, self.outer_radius_mm
        mid = 0.5 * (r0 + r1)
        radius = 0.5 * (r1 - r0) * g + mid
        radial = 0.5 * (r1 - r0) * gw * radius * (radius / mid) ** self.radial_power
        A, R = np.meshgrid(az, radius)
        W = radial[:, None] * np.full(A.shape, (a1 - a0) / self.n_arc)
        local = np.stack([R * np.cos(A), R * np.sin(A), np.zeros_like(A)], axis=-1)
        centre = np.array([*self.center_mm, self.height_mm])
        return local.reshape(-1, 3) @ _rotation(self.tilt_deg).T + centre, W.ravel()

    def emitter_set(self) -> EmitterSet:
        """The segments' quadrature emitters, scaled so each gives φ_k at the field centre."""
        K = self.n_lights
        M = self.n_arc * self.n_radial
        positions = np.empty((K, M, 3))
        weights = np.empty((K, M))
        axis = self.axis
        origin = np.zeros((1, 3))
        for k in range(K):
            positions[k], weights[k] = self._quadrature(k)
        raw = EmitterSet(positions, weights, axis, self.anisotropy)
        flat = light_vectors(raw, origin)[0, :, 2]
        if not np.all(flat > 0):
            k = int(np.argmin(flat))
            raise InputError(
                f"segment {k} does not light the field centre (irradiance {flat[k]:g}); check "
                "the ring's height, tilt and segment edges."
            )
        scale = np.asarray(self.intensities) / flat
        return EmitterSet(positions, weights * scale[:, None], axis, self.anisotropy)

    def light_vectors(self, points_mm: np.ndarray) -> np.ndarray:
        """``(N, K, 3)`` light vectors at the points (see :func:`light_vectors`)."""
        return light_vectors(self.emitter_set(), points_mm)

    def to_dict(self) -> dict[str, Any]:
        """Plain values for TOML/JSON (see :meth:`from_dict`)."""
        return {
            "kind": "segmented_ring",
            "center_mm": list(self.center_mm),
            "height_mm": self.height_mm,
            "inner_radius_mm": self.inner_radius_mm,
            "outer_radius_mm": self.outer_radius_mm,
            "segment_edges_deg": [list(e) for e in self.segment_edges_deg],
            "tilt_deg": list(self.tilt_deg),
            "intensities": list(self.intensities),
            "anisotropy": self.anisotropy,
            "radial_power": self.radial_power,
            "n_arc": self.n_arc,
            "n_radial": self.n_radial,
        }

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SegmentedRing:
        """Rebuild a ring from :meth:`to_dict`'s values."""
        kind = values.get("kind", "segmented_ring")
        if kind != "segmented_ring":
            raise InputError(f"a ring model needs kind 'segmented_ring'; got {kind!r}.")
        fields = {k: v for k, v in values.items() if k != "kind"}
        unknown = sorted(set(fields) - set(cls.__dataclass_fields__))
        if unknown:
            raise InputError(f"unknown ring-model fields {unknown}.")
        if "segment_edges_deg" in fields:
            fields["segment_edges_deg"] = tuple(tuple(e) for e in fields["segment_edges_deg"])
        return cls(**fields)


@dataclass(frozen=True)
class PointLights:
    """One LED point source per light (Quéau et al. 2018, Eq. 2.6).

    ``V_k(P) = φ_k (n_s·(−d_k))^μ d_k / r_k²``; no normalisation (the images
    are ``ρ n·V_k``).

    Parameters
    ----------
    positions_mm : array_like, shape (K, 3)
    intensities : array_like, shape (K,), optional
        ``φ_k > 0``; ones if None.
    led_axis : array_like, shape (3,)
        Unit principal direction of every LED; default straight down.
    anisotropy : float
        μ >= 0 (1: Lambertian LED).
    """

    positions_mm: np.ndarray
    intensities: np.ndarray | None = None
    led_axis: tuple[float, float, float] = (0.0, 0.0, -1.0)
    anisotropy: float = 1.0

    def __post_init__(self) -> None:
        pos = np.array(self.positions_mm, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 3 or not np.all(np.isfinite(pos)):
            raise InputError(
                "`light_positions_mm` must be finite with shape (K, 3); "
                f"got {shape_str(pos.shape)}."
            )
        pos.flags.writeable = False
        object.__setattr__(self, "positions_mm", pos)
        K = pos.shape[0]
        phi = np.ones(K) if self.intensities is None else np.array(self.intensities, float)
        if phi.shape != (K,) or not np.all(np.isfinite(phi)):
            raise InputError(
                f"`light_intensities` must have shape ({K},); got {shape_str(phi.shape)}."
            )
        if not np.all(phi > 0):
            raise InputError(f"`light_intensities` must be > 0; got {np.round(phi, 6).tolist()}.")
        phi.flags.writeable = False
        object.__setattr__(self, "intensities", phi)
        axis = np.asarray(self.led_axis, dtype=np.float64)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)):
            raise InputError(f"`led_axis` must have shape (3,); got {shape_str(axis.shape)}.")
        norm = float(np.linalg.norm(axis))
        if abs(norm - 1.0) > 1e-3:
            raise InputError(f"`led_axis` must be a unit vector; got length {norm:.6g}.")
        object.__setattr__(self, "led_axis", tuple(float(v) for v in axis / norm))
        object.__setattr__(
            self, "anisotropy", check_positive(self.anisotropy, "anisotropy", allow_zero=True)
        )

    @property
    def n_lights(self) -> int:
        """Number of LEDs."""
        return int(self.positions_mm.shape[0])

    def emitter_set(self) -> EmitterSet:
        """One emitter per light, weight φ_k."""
        return EmitterSet(
            self.positions_mm[:, None, :],
            np.asarray(self.intensities, dtype=np.float64)[:, None],
            np.asarray(self.led_axis),
            self.anisotropy,
        )


@dataclass(frozen=True)
class LightField:
    """Light vectors of a model on a regular (x, y, z) grid, read by trilinear interpolation.

    Attributes
    ----------
    origin_mm : tuple of float
        ``(x, y, z)`` of grid node ``[0, 0, 0]``.
    step_mm : tuple of float
        Grid spacing along x, y, z.
    vectors : numpy.ndarray, shape (nz, ny, nx, K, 3), float64
        ``V_k`` at the nodes (read-only).
    emitters : EmitterSet
        The model's emitters (for the per-emitter shadow terms of the solver).
    """

    origin_mm: tuple[float, float, float]
    step_mm: tuple[float, float, float]
    vectors: np.ndarray
    emitters: EmitterSet

    def __post_init__(self) -> None:
        view = np.ascontiguousarray(self.vectors, dtype=np.float64).view()
        view.flags.writeable = False
        object.__setattr__(self, "vectors", view)

    @property
    def n_lights(self) -> int:
        """Number of lights."""
        return int(self.vectors.shape[3])

    @property
    def z_range_mm(self) -> tuple[float, float]:
        """Heights the grid covers."""
        z0 = self.origin_mm[2]
        return z0, z0 + self.step_mm[2] * (self.vectors.shape[0] - 1)

    def emitter_set(self) -> EmitterSet:
        """The model's emitters."""
        return self.emitters

    @classmethod
    def from_model(
        cls,
        model: NearLightModel,
        shape: tuple[int, int],
        pixel_size_mm: tuple[float, float],
        *,
        z_range_mm: tuple[float, float] | None = None,
        step_mm: float = 2.0,
        margin_mm: float = 4.0,
    ) -> LightField:
        """Tabulate `model` over an image's field (plus `margin_mm`) and a height range.

        `z_range_mm` defaults to −10 mm up to 60 % of the lowest emitter's height.
        """
        emitters = model.emitter_set()
        H, W = shape
        dx, dy = pixel_size_mm
        step = check_positive(step_mm, "step_mm")
        if z_range_mm is None:
            top = float(np.min(emitters.positions_mm[..., 2][emitters.weights > 0]))
            z_range_mm = (-10.0, 0.6 * top)
        z_lo, z_hi = (float(v) for v in z_range_mm)
        if not z_hi > z_lo:
            raise InputError(f"`z_range_mm` must rise; got {z_range_mm!r}.")
        hx = (W - 1) / 2 * dx + margin_mm
        hy = (H - 1) / 2 * dy + margin_mm
        nx = int(np.ceil(2 * hx / step)) + 1
        ny = int(np.ceil(2 * hy / step)) + 1
        nz = int(np.ceil((z_hi - z_lo) / step)) + 1
        xs, ys, zs = (
            -hx + step * np.arange(nx),
            -hy + step * np.arange(ny),
            z_lo + step * np.arange(nz),
        )
        Z, Y, X = np.meshgrid(zs, ys, xs, indexing="ij")
        points = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
        V = light_vectors(emitters, points).reshape(nz, ny, nx, -1, 3)
        return cls((float(xs[0]), float(ys[0]), float(zs[0])), (step, step, step), V, emitters)

    def at(self, points_mm: np.ndarray) -> np.ndarray:
        """Interpolated light vectors ``(N, K, 3)`` at points (clamped to the grid)."""
        pts = np.ascontiguousarray(np.asarray(points_mm, dtype=np.float64).reshape(-1, 3))
        return _trilinear(pts, np.array(self.origin_mm), np.array(self.step_mm), self.vectors)


@njit(cache=True)
def _trilinear(points, origin, step, V):  # pragma: no cover - compiled
    nz, ny, nx, K, _ = V.shape
    out = np.empty((points.shape[0], K, 3))
    for i in range(points.shape[0]):
        fx = (points[i, 0] - origin[0]) / step[0]
        fy = (points[i, 1] - origin[1]) / step[1]
        fz = (points[i, 2] - origin[2]) / step[2]
        ix = min(max(int(np.floor(fx)), 0), nx - 2)
        iy = min(max(int(np.floor(fy)), 0), ny - 2)
        iz = min(max(int(np.floor(fz)), 0), nz - 2)
        tx = min(max(fx - ix, 0.0), 1.0)
        ty = min(max(fy - iy, 0.0), 1.0)
        tz = min(max(fz - iz, 0.0), 1.0)
        for k in range(K):
            for c in range(3):
                lo = (1 - ty) * (
                    (1 - tx) * V[iz, iy, ix, k, c] + tx * V[iz, iy, ix + 1, k, c]
                ) + ty * ((1 - tx) * V[iz, iy + 1, ix, k, c] + tx * V[iz, iy + 1, ix + 1, k, c])
                hi = (1 - ty) * (
                    (1 - tx) * V[iz + 1, iy, ix, k, c] + tx * V[iz + 1, iy, ix + 1, k, c]
                ) + ty * (
                    (1 - tx) * V[iz + 1, iy + 1, ix, k, c] + tx * V[iz + 1, iy + 1, ix + 1, k, c]
                )
                out[i, k, c] = (1 - tz) * lo + tz * hi
    return out
