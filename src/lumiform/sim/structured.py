"""Simulated projector–camera rig for structured light (the seed's geometry).

Geometry
--------
The reference plane is ``z = 0``. The projector's centre ``Qp`` is at
``(x, y, z) = (−d, 0, L)`` and the camera's centre ``Qc`` at ``(0, 0, L − t)``;
both look straight down (the seed's Fig. 1(c) with the baseline along x,
defaults L = 1218 mm, t = 18 mm, d = 194.4 mm from its §2.3).

* The **projector** is a pinhole with a shifted lens: its pixel ``(u, v)``
  lights the reference-plane point ``x = −d + (u − u0)·p``, ``y = −(v − v0)·p``
  with ``u0 = (W_p − 1)/2 − d/p`` (so the projector's image centre lands under
  the camera) and ``p = proj_pitch_mm``. It is focused on the plane
  ``z = proj_focus_mm``; a point at distance ``D`` from ``Qp`` (focus distance
  ``D_f``) is blurred by the thin-lens defocus circle of diameter
  ``A·|D − D_f|/D_f`` (``A = proj_aperture_mm``), modelled as a Gaussian of
  sigma a quarter of that diameter. The blur grows with the distance from the
  focal plane, as on the seed's rig ("the projector was focused on the
  reference plane").
* The **camera** is a pinhole at ``Qc``; the given
  :class:`~lumiform.sim.camera.OrthographicCamera` supplies the sensor
  (resolution, bit depth, shot and read noise, quantisation, saturation) and
  ``pixel_size_mm``, the footprint of one pixel on the reference plane (focal
  length ``(L − t)/pixel_size_mm`` pixels). ``pinhole=False`` makes it
  orthographic (the old behaviour, for tests of the seed's equations in
  isolation).

Rendering
---------
Each camera pixel is integrated over ``oversample²`` rays. A ray from ``Qc``
meets the scene (:class:`PlaneScene`, :class:`SphereScene`,
:class:`ReliefScene` for the parts library and the :class:`FaceRelief`) at its
nearest surface point; the projector ray to that point gives the projector
coordinate, the pattern value there (after the projector gamma, with the
depth-dependent defocus for patterns that vary along one axis only, i.e. every
structured-light pattern), and the irradiance ``gain × albedo × cos(incidence)``
unless the point is in the projector's shadow (spheres cast shadows on the
background). Ambient light adds ``ambient × albedo``. The albedo is a number, a
per-pixel map or a function of the surface point (a printed texture, varying
reflectivity). A Gaussian blur of ``blur_px`` camera pixels stands for the
camera lens; the camera then exposes, quantises and saturates.

The entry point for capture sequences is :func:`render_structured`
(``render_structured(scene, patterns, rig, *, albedo, seed) -> SLCapture``),
which acquisition code calls to simulate a structured-light capture.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.ndimage

from lumiform._checks import check_positive
from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.parts import PARTS, Part, _normals_from_gradient, get_part
from lumiform.structured.patterns import PatternSet
from lumiform.structured.triangulate import ReferencePlaneModel

__all__ = [
    "SCENES",
    "CalibrationCaptures",
    "FaceRelief",
    "PlaneScene",
    "ReliefScene",
    "SLCapture",
    "Scene",
    "SphereScene",
    "StructuredLightRig",
    "line_target_albedo",
    "make_scene",
    "render_structured",
    "seed_rig",
    "simulate_reference_calibration",
]


def _default_camera() -> OrthographicCamera:
    return OrthographicCamera(256, 192, (0.2, 0.2), bit_depth=12)


@dataclass(frozen=True)
class StructuredLightRig:
    """Projector–camera geometry and optics of the simulated structured-light rig.

    Parameters
    ----------
    camera : OrthographicCamera
        Sensor, resolution and pixel footprint on the reference plane.
    L_mm, t_mm, d_mm : float
        The seed's geometry (see the module notes).
    proj_pitch_mm : float
        Footprint of one projector pixel on the reference plane.
    pinhole : bool
        Camera is a pinhole at ``Qc`` (True) or orthographic.
    blur_px : float
        Gaussian blur sigma of the camera lens, camera pixels; 0 for none.
    oversample : int
        Rays per pixel along each axis.
    gain : float
        Signal (fraction of full scale) of a white projector pixel on albedo 1
        at normal incidence.
    ambient : float
        Ambient light, fraction of full scale (times the albedo).
    gamma : float
        Projector response: intensity = (pattern / 255) ** gamma.
    proj_aperture_mm : float
        Projector lens aperture diameter; 0 gives a pinhole projector (no
        defocus). Default 4 mm: about 2 projector pixels of blur sigma at
        600 mm above the reference plane with the default pitch.
    proj_focus_mm : float
        Height of the projector's focal plane above the reference plane.
    """

    camera: OrthographicCamera = field(default_factory=_default_camera)
    L_mm: float = 1218.0
    t_mm: float = 18.0
    d_mm: float = 194.4
    proj_pitch_mm: float = 0.1
    pinhole: bool = True
    blur_px: float = 1.0
    oversample: int = 3
    gain: float = 0.8
    ambient: float = 0.02
    gamma: float = 1.0
    proj_aperture_mm: float = 0.0
    proj_focus_mm: float = 0.0

    def __post_init__(self) -> None:
        check_positive(self.L_mm, "L_mm")
        check_positive(self.d_mm, "d_mm")
        check_positive(self.proj_pitch_mm, "proj_pitch_mm")
        check_positive(self.blur_px, "blur_px", allow_zero=True)
        check_positive(self.gain, "gain")
        check_positive(self.ambient, "ambient", allow_zero=True)
        check_positive(self.gamma, "gamma")
        check_positive(self.proj_aperture_mm, "proj_aperture_mm", allow_zero=True)
        if not 0 <= self.t_mm < self.L_mm:
            raise InputError(f"`t_mm` must be in [0, L_mm); got {self.t_mm!r}.")
        if not self.proj_focus_mm < self.L_mm - self.t_mm:
            raise InputError(
                f"`proj_focus_mm` must lie below the camera (< L − t = "
                f"{self.L_mm - self.t_mm:g} mm); got {self.proj_focus_mm!r}."
            )
        if int(self.oversample) != self.oversample or self.oversample < 1:
            raise InputError(f"`oversample` must be an integer >= 1; got {self.oversample!r}.")

    @property
    def camera_height_mm(self) -> float:
        """Height of the camera centre ``Qc`` above the reference plane, ``L − t``."""
        return self.L_mm - self.t_mm

    def proj_origin(self, shape: tuple[int, int]) -> tuple[float, float]:
        """``(u0, v0)``: projector pixel whose ray meets the plane at x = −d, y = 0."""
        height, width = shape
        return ((width - 1) / 2.0 - self.d_mm / self.proj_pitch_mm, (height - 1) / 2.0)

    def defocus_sigma_px(self, height_mm: Any) -> np.ndarray:
        """Projector defocus (Gaussian sigma, projector pixels) on a point at `height_mm`."""
        h = np.asarray(height_mm, dtype=np.float64)
        if self.proj_aperture_mm == 0:
            return np.zeros_like(h)
        dist = self.L_mm - h
        focus = self.L_mm - self.proj_focus_mm
        blur_mm = self.proj_aperture_mm * np.abs(dist - focus) / focus / 4.0
        return blur_mm / (self.proj_pitch_mm * dist / self.L_mm)

    def reference_model(self, patterns: PatternSet) -> ReferencePlaneModel:
        """The seed's reference-plane model of this rig from its true geometry.

        Exact for the pinhole camera; for measurement use the model calibrated
        from captures (:func:`lumiform.structured.calibrate_reference_plane`).
        """
        if patterns.axis != "x":
            raise InputError(
                f"the simulated rig's baseline is along x; the reference-plane model needs "
                f"patterns coded along 'x', got {patterns.axis!r}."
            )
        width = self.camera.shape[1]
        dx = float(self.camera.pixel_size_mm[0])
        return ReferencePlaneModel(
            L_mm=self.L_mm,
            t_mm=self.t_mm,
            d_mm=self.d_mm,
            proj_origin_px=self.proj_origin(patterns.shape)[0],
            proj_pitch_mm=self.proj_pitch_mm,
            cam_origin_px=(width - 1) / 2.0 - self.d_mm / dx,
            cam_pitch_mm=dx,
            axis="x",
        )


# --------------------------------------------------------------------------- scenes


class Scene:
    """What the camera looks at: surfaces met by rays from the camera centre.

    A camera ray is given by the reference-plane point ``(x_ref, y_ref, 0)`` it
    passes through; a point on it at height ``h`` is
    ``(x_ref·s, y_ref·s, h)`` with ``s = 1 − h/z_c`` (``z_c`` the camera
    height; ``s = 1`` for an orthographic camera, ``z_c = inf``).
    """

    name: str = "scene"

    def intersect(
        self, x_ref: np.ndarray, y_ref: np.ndarray, zc: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Nearest surface point on each ray.

        Returns
        -------
        height_mm, normals (…, 3), hit, on_object
            ``hit`` False where the ray meets nothing (the height is then NaN);
            ``on_object`` marks the object (not the background plane).
        """
        raise NotImplementedError

    def shadowed(self, points: np.ndarray, source: np.ndarray) -> np.ndarray:
        """True where the segment from `points` (…, 3) to `source` (3,) is blocked."""
        return np.zeros(points.shape[:-1], dtype=bool)


def _scale(h: np.ndarray, zc: float) -> np.ndarray:
    return 1.0 - h / zc if np.isfinite(zc) else np.ones_like(h)


@dataclass(frozen=True)
class PlaneScene(Scene):
    """A plane (a screen) parallel to the reference plane at `height_mm` (may be < 0)."""

    height_mm: float = 0.0
    name: str = "plane"

    def intersect(self, x_ref, y_ref, zc):  # noqa: D102
        h = np.full(np.shape(x_ref), float(self.height_mm))
        normals = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (*h.shape, 3))
        return h, normals, np.ones(h.shape, bool), np.ones(h.shape, bool)


@dataclass(frozen=True)
class SphereScene(Scene):
    """A ball whose point farthest from the reference plane is at `top_mm` (seed §3).

    Parameters
    ----------
    radius_mm : float
    top_mm : float
        Height of the ball's top (the seed's "distance" of a ball).
    centre_xy_mm : tuple of float
        ``(x, y)`` of the ball's centre.
    background_mm : float or None
        Height of the background plane behind the ball (None: no background).
    """

    radius_mm: float = 19.83
    top_mm: float = 400.0
    centre_xy_mm: tuple[float, float] = (0.0, 0.0)
    background_mm: float | None = 0.0
    name: str = "sphere"

    def __post_init__(self) -> None:
        check_positive(self.radius_mm, "radius_mm")
        if self.background_mm is not None and self.background_mm >= self.top_mm:
            raise InputError(
                f"`background_mm` ({self.background_mm}) must lie below the ball's top "
                f"`top_mm` ({self.top_mm})."
            )

    @property
    def centre_mm(self) -> np.ndarray:
        """Centre of the ball ``(x, y, z)``."""
        cx, cy = self.centre_xy_mm
        return np.array([cx, cy, self.top_mm - self.radius_mm])

    def intersect(self, x_ref, y_ref, zc):  # noqa: D102
        cx, cy, cz = self.centre_mm
        r = self.radius_mm
        alpha = -x_ref / zc if np.isfinite(zc) else np.zeros_like(x_ref)
        beta = -y_ref / zc if np.isfinite(zc) else np.zeros_like(y_ref)
        px, py = x_ref - cx, y_ref - cy
        qa = alpha**2 + beta**2 + 1.0
        qb = 2.0 * (alpha * px + beta * py - cz)
        qc = px**2 + py**2 + cz**2 - r**2
        disc = qb**2 - 4.0 * qa * qc
        on = disc >= 0
        h_ball = (-qb + np.sqrt(np.where(on, disc, 0.0))) / (2.0 * qa)  # nearer the camera
        s = _scale(h_ball, zc)
        n_ball = np.stack([x_ref * s - cx, y_ref * s - cy, h_ball - cz], axis=-1) / r
        up = np.array([0.0, 0.0, 1.0])
        if self.background_mm is None:
            h = np.where(on, h_ball, np.nan)
            hit = on
        else:
            h = np.where(on, h_ball, float(self.background_mm))
            hit = np.ones(on.shape, bool)
        normals = np.where(on[..., None], n_ball, up)
        return h, normals, hit, on

    def shadowed(self, points, source):  # noqa: D102
        c = self.centre_mm
        seg = np.asarray(source, dtype=np.float64) - points
        rel = points - c
        a = (seg**2).sum(axis=-1)
        b = 2.0 * (seg * rel).sum(axis=-1)
        cc = (rel**2).sum(axis=-1) - self.radius_mm**2
        disc = b**2 - 4 * a * cc
        root = np.sqrt(np.clip(disc, 0.0, None))
        t1 = (-b - root) / (2 * a)
        t2 = (-b + root) / (2 * a)
        eps = 1e-6
        return (disc > 0) & (((t1 > eps) & (t1 < 1)) | ((t2 > eps) & (t2 < 1))) & (cc > 1e-6)


@dataclass(frozen=True)
class FaceRelief(Part):
    """A face-like relief (a face mask, the seed's Fig. 7) with analytic height and normals.

    A paraboloid dome over an ellipse of half-axes ``a`` (x) and ``b`` (y) plus
    Gaussian features: nose (tip at ``nose_mm``, the seed's mask: 69.4 mm),
    eye sockets, brows, cheeks, lips and chin. Normalised coordinates
    ``X = x/a``, ``Y = y/b`` (y up: forehead at ``Y > 0``).
    """

    half_width_mm: float = 45.0
    half_length_mm: float = 60.0
    nose_mm: float = 69.4
    name: str = "face"

    # (amplitude as a fraction of the dome height, x0, y0, sx, sy) in normalised units
    _FEATURES = (
        (-0.20, -0.38, 0.22, 0.16, 0.10),  # eye sockets
        (-0.20, 0.38, 0.22, 0.16, 0.10),
        (0.08, -0.38, 0.40, 0.22, 0.07),  # brows
        (0.08, 0.38, 0.40, 0.22, 0.07),
        (0.12, -0.48, -0.15, 0.20, 0.18),  # cheeks
        (0.12, 0.48, -0.15, 0.20, 0.18),
        (0.06, 0.0, -0.52, 0.22, 0.06),  # lips
        (0.10, 0.0, -0.78, 0.25, 0.10),  # chin
    )
    _DOME = 40.0
    _NOSE = (0.0, -0.08, 0.10, 0.26)  # x0, y0, sx, sy

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        return (2 * self.half_width_mm, 2 * self.half_length_mm, self.nose_mm)

    def _gauss(self, X, Y, amp, x0, y0, sx, sy):
        g = amp * np.exp(-(((X - x0) / sx) ** 2) - ((Y - y0) / sy) ** 2)
        return g, -2 * (X - x0) / sx**2 * g, -2 * (Y - y0) / sy**2 * g

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        a, b = self.half_width_mm, self.half_length_mm
        X, Y = np.asarray(x_mm) / a, np.asarray(y_mm) / b
        rho = X**2 + Y**2
        inside = rho < 1.0
        z = self._DOME * (1.0 - rho)
        gx, gy = -2 * self._DOME * X, -2 * self._DOME * Y
        for amp, x0, y0, sx, sy in self._FEATURES:
            g, dx, dy = self._gauss(X, Y, amp * self._DOME, x0, y0, sx, sy)
            z, gx, gy = z + g, gx + dx, gy + dy
        # the nose: its tip reaches nose_mm
        nx0, ny0, nsx, nsy = self._NOSE
        base_tip = self._DOME * (1 - nx0**2 - ny0**2) + sum(
            f[0] * self._DOME * np.exp(-(((nx0 - f[1]) / f[3]) ** 2) - ((ny0 - f[2]) / f[4]) ** 2)
            for f in self._FEATURES
        )
        g, dx, dy = self._gauss(X, Y, self.nose_mm - base_tip, nx0, ny0, nsx, nsy)
        z, gx, gy = z + g, gx + dx, gy + dy
        # blend to the base smoothly near the rim: multiply by a rim taper
        taper = np.clip((1.0 - rho) / 0.15, 0.0, 1.0)
        dtaper = np.where((rho < 1.0) & (rho > 0.85), -1.0 / 0.15, 0.0)
        zt = z * taper
        gxt = gx * taper + z * dtaper * 2 * X
        gyt = gy * taper + z * dtaper * 2 * Y
        z = np.where(inside, np.clip(zt, 0.0, None), 0.0)
        p = np.where(inside, gxt / a, 0.0)
        q = np.where(inside, gyt / b, 0.0)
        return z, _normals_from_gradient(p, q), inside & (z > 0)


@dataclass(frozen=True)
class ReliefScene(Scene):
    """A part of the library (or the face) standing on a base plane at `base_mm`."""

    part: Part = field(default_factory=FaceRelief)
    base_mm: float = 0.0
    name: str = "relief"

    def intersect(self, x_ref, y_ref, zc):  # noqa: D102
        h = np.full(np.shape(x_ref), float(self.base_mm))
        normals = inside = None
        for _ in range(8 if np.isfinite(zc) else 1):
            s = _scale(h, zc)
            z, normals, inside = self.part.evaluate(x_ref * s, y_ref * s)
            h = self.base_mm + z
        s = _scale(h, zc)
        z, normals, inside = self.part.evaluate(x_ref * s, y_ref * s)
        h = self.base_mm + z
        return h, np.asarray(normals), np.ones(h.shape, bool), np.asarray(inside, dtype=bool)


#: Scene kinds of :func:`make_scene` (besides the names of :data:`lumiform.sim.PARTS`).
SCENES = ("plane", "sphere", "face")


def make_scene(
    name: str,
    *,
    distance_mm: float = 0.0,
    radius_mm: float = 19.83,
    background: bool = True,
) -> Scene:
    """Build a scene by name (for the CLI and the benchmarks).

    Parameters
    ----------
    name : str
        ``"plane"`` (a screen at `distance_mm` from the reference plane, the
        reference plane itself at 0), ``"sphere"`` (a ball of `radius_mm` whose
        top is at `distance_mm`, over the reference plane), ``"face"`` (the
        face relief on a base at `distance_mm`) or a part of
        :data:`lumiform.sim.PARTS` (standing on a base at `distance_mm`).
    distance_mm, radius_mm : float
    background : bool
        Sphere only: keep the reference plane behind the ball.

    Examples
    --------
    >>> make_scene("sphere", distance_mm=400.0).centre_mm.tolist()
    [0.0, 0.0, 380.17]
    """
    try:
        distance_mm = float(distance_mm)
    except (TypeError, ValueError):
        raise InputError(f"`distance_mm` must be a number; got {distance_mm!r}.") from None
    if not np.isfinite(distance_mm):
        raise InputError(
            f"`distance_mm` (the scene's height above the reference plane) must be a finite "
            f"number of mm; got {distance_mm!r}."
        )
    if name == "sphere" and distance_mm <= 0:
        raise InputError(
            f"`distance_mm` is the ball's top above the reference plane and must be > 0; got "
            f"{distance_mm!r}."
        )
    if name == "plane":
        return PlaneScene(distance_mm)
    if name == "sphere":
        return SphereScene(radius_mm, distance_mm, background_mm=0.0 if background else None)
    if name == "face":
        return ReliefScene(FaceRelief(), base_mm=distance_mm)
    if name in PARTS:
        return ReliefScene(get_part(name), base_mm=distance_mm)
    raise InputError(
        f"unknown scene {name!r}; choose one of {[*SCENES, *PARTS]} (plane, sphere, face "
        "or a part of the library)."
    )


def _as_scene(scene: Scene | Part | str | None) -> Scene:
    if scene is None:
        return PlaneScene(0.0)
    if isinstance(scene, str):
        return make_scene(scene)
    if isinstance(scene, Part):
        return ReliefScene(scene)
    if isinstance(scene, Scene):
        return scene
    raise InputError(
        f"`scene` must be a Scene, a Part, a scene or part name, or None; got "
        f"{type(scene).__name__}."
    )


# --------------------------------------------------------------------------- rendering


@dataclass(frozen=True)
class SLCapture:
    """A rendered structured-light capture with its truth.

    Attributes
    ----------
    captures : numpy.ndarray, shape (N, H, W)
        One camera frame per pattern (the camera's dtype).
    projector_px : numpy.ndarray, shape (H, W) or (2, H, W)
        True projector coordinate seen at each camera pixel centre, along the
        pattern axis (``"xy"``: columns then rows), in the decoder's convention.
    height_mm : numpy.ndarray, shape (H, W)
        True height of the surface point each pixel centre sees (NaN: none).
    mask : numpy.ndarray of bool, shape (H, W)
        Pixel centres that see the object (not the background plane).
    model : ReferencePlaneModel or None
        The rig's true reference-plane model (axis "x" patterns).
    points_mm : numpy.ndarray, shape (H, W, 3)
        True surface point ``(x, y, z)`` each pixel centre sees.
    shadow : numpy.ndarray of bool, shape (H, W)
        Pixel centres in the projector's shadow.
    """

    captures: np.ndarray
    projector_px: np.ndarray
    height_mm: np.ndarray
    mask: np.ndarray
    model: ReferencePlaneModel | None
    points_mm: np.ndarray | None = None
    shadow: np.ndarray | None = None


def _project(
    rig: StructuredLightRig, shape: tuple[int, int], xa: np.ndarray, ya: np.ndarray, h: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    scale = rig.L_mm / (rig.L_mm - h)
    u0, v0 = rig.proj_origin(shape)
    u = u0 + (xa + rig.d_mm) * scale / rig.proj_pitch_mm
    v = v0 - ya * scale / rig.proj_pitch_mm
    return u, v


_FINE = 4  # samples per projector pixel of the blurred 1-D profiles
_BAND_RAYS = 1 << 17  # camera rays traced at once by render_structured (a band of rows)
_SIGMA_STEP = 0.25  # projector px between tabulated defocus levels


def _profile_axis(stack: np.ndarray) -> str | None:
    """Axis along which every frame varies ("x": columns only, "y": rows only), or None."""
    if (stack == stack[:, :1, :]).all():
        return "x"
    if (stack == stack[:, :, :1]).all():
        return "y"
    return None


def _blurred_tables(profiles: np.ndarray, n_levels: int) -> np.ndarray:
    """(N, levels, n·FINE) profiles on a fine grid, Gaussian-blurred at sigma = level·step."""
    fine = np.repeat(profiles, _FINE, axis=-1)  # sharp pixels: box of width 1 px
    out = np.empty((profiles.shape[0], n_levels, fine.shape[-1]))
    out[:, 0] = fine
    for lev in range(1, n_levels):
        out[:, lev] = scipy.ndimage.gaussian_filter1d(
            fine, lev * _SIGMA_STEP * _FINE, axis=-1, mode="nearest"
        )
    return out


def _sample_tables(
    tables: np.ndarray, coord: np.ndarray, sigma: np.ndarray, inside: np.ndarray
) -> list[np.ndarray]:
    """Bilinear look-up of every frame's table at (coord, sigma), one array per frame."""
    n_fine = tables.shape[-1]
    pos = np.clip((coord + 0.5) * _FINE - 0.5, 0.0, n_fine - 1.0)
    i0 = np.floor(pos).astype(np.int64)
    i1 = np.minimum(i0 + 1, n_fine - 1)
    fu = pos - i0
    lev = np.clip(sigma / _SIGMA_STEP, 0.0, tables.shape[1] - 1.0)
    l0 = np.floor(lev).astype(np.int64)
    l1 = np.minimum(l0 + 1, tables.shape[1] - 1)
    fl = lev - l0
    out = []
    for tab in tables:
        a = tab[l0, i0] * (1 - fu) + tab[l0, i1] * fu
        b = tab[l1, i0] * (1 - fu) + tab[l1, i1] * fu
        out.append(np.where(inside, a * (1 - fl) + b * fl, 0.0))
    return out


def _albedo_at(
    albedo: Any, shape: tuple[int, int], points: np.ndarray, n_sub: int
) -> np.ndarray | float:
    if callable(albedo):
        value = np.asarray(albedo(points[..., 0], points[..., 1]), dtype=np.float64)
        if value.shape != points.shape[:-1]:
            raise InputError(
                "`albedo` called with surface x, y arrays must return an array of their shape; "
                f"got {value.shape} for {points.shape[:-1]}."
            )
    else:
        value = np.asarray(albedo, dtype=np.float64)
        if value.ndim not in (0, 2) or (value.ndim == 2 and value.shape != shape):
            raise InputError(
                f"`albedo` must be a number, an array of shape {shape} or a function of the "
                f"surface point (x_mm, y_mm); got shape {value.shape}."
            )
        if value.ndim == 2 and n_sub:
            value = value[..., None]
    if not np.isfinite(value).all() or (value < 0).any():
        raise InputError("`albedo` must be finite and >= 0.")
    return value if value.ndim else float(value)


def render_structured(
    scene: Scene | Part | str | None,
    patterns: PatternSet,
    rig: StructuredLightRig | None = None,
    *,
    albedo: float | np.ndarray | Callable[[np.ndarray, np.ndarray], np.ndarray] = 1.0,
    seed: int = 0,
) -> SLCapture:
    """Render a pattern set projected onto a scene (the documented simulation entry point).

    Parameters
    ----------
    scene : Scene, Part, str or None
        A :class:`Scene`, a part (on the reference plane), a name for
        :func:`make_scene` (``"plane"``, ``"sphere"``, ``"face"`` or a part of
        :data:`lumiform.sim.PARTS`), or None for the bare reference plane.
    patterns : PatternSet
        What the projector shows, in order (one camera frame per pattern).
    rig : StructuredLightRig, optional
        Default: the seed's geometry, 256×192 12-bit camera, 0.2 mm pixels.
    albedo : float, numpy.ndarray of shape (H, W) or callable
        Lambertian albedo: a number, one value per camera pixel, or a function
        ``albedo(x_mm, y_mm)`` of the surface point (a printed texture).
    seed : int
        Seed of the camera-noise generator.

    Returns
    -------
    SLCapture

    Examples
    --------
    >>> from lumiform.structured import make_patterns
    >>> ps = make_patterns(1024, 768)
    >>> cap = render_structured("pyramid-20", ps)
    >>> cap.captures.shape, bool(cap.mask.any()), float(cap.height_mm.max()) > 9.8
    ((10, 192, 256), True, True)
    """
    rig = StructuredLightRig() if rig is None else rig
    if not isinstance(patterns, PatternSet):
        raise InputError(f"`patterns` must be a PatternSet; got {type(patterns).__name__}.")
    world = _as_scene(scene)
    cam = rig.camera
    height, width = cam.shape
    zc = rig.camera_height_mm if rig.pinhole else np.inf
    dx, dy = (float(v) for v in cam.pixel_size_mm)
    k = int(rig.oversample)
    offsets = (np.arange(k) + 0.5) / k - 0.5
    xc, yc = grid_mm((height, width), (dx, dy))
    ox, oy = np.meshgrid(offsets * dx, -offsets * dy)
    qp = np.array([-rig.d_mm, 0.0, rig.L_mm])
    ph, pw = patterns.shape
    lut = (np.arange(256) / 255.0) ** rig.gamma
    stack = patterns.stack
    axis = _profile_axis(stack)
    profiles = None
    if axis is not None:
        profiles = lut[stack[:, 0, :] if axis == "x" else stack[:, :, 0]]
    tables: np.ndarray | None = None
    fixed_albedo = None if callable(albedo) else _albedo_at(albedo, (height, width), xc, k * k)
    signals = np.empty((stack.shape[0], height, width))
    # the rays in bands of camera rows: memory holds one band of k² rays per
    # pixel, not the whole image's (every step below is per ray)
    rows = max(1, _BAND_RAYS // (width * k * k))
    for r0 in range(0, height, rows):
        r1 = min(height, r0 + rows)
        x_ref = xc[r0:r1, :, None] + ox.ravel()
        y_ref = yc[r0:r1, :, None] + oy.ravel()
        h, normals, hit, _ = world.intersect(x_ref, y_ref, zc)
        h = np.where(hit, h, 0.0)
        scale = _scale(h, zc)
        points = np.stack([x_ref * scale, y_ref * scale, h], axis=-1)
        u, v = _project(rig, patterns.shape, points[..., 0], points[..., 1], h)
        to_proj = qp - points
        to_proj /= np.linalg.norm(to_proj, axis=-1, keepdims=True)
        cos_in = np.clip((np.asarray(normals) * to_proj).sum(axis=-1), 0.0, None)
        lit_ok = hit & ~world.shadowed(points, qp)
        inside = (u > -0.5) & (u < pw - 0.5) & (v > -0.5) & (v < ph - 0.5) & lit_ok
        if fixed_albedo is None:
            alb = _albedo_at(albedo, (height, width), points, k * k)
        elif isinstance(fixed_albedo, np.ndarray):
            alb = fixed_albedo[r0:r1]
        else:
            alb = fixed_albedo
        weight = rig.gain * alb * cos_in * inside
        if profiles is not None:
            sigma = rig.defocus_sigma_px(h)
            n_levels = max(1, int(np.ceil(float(sigma[hit].max(initial=0.0)) / _SIGMA_STEP)) + 2)
            if tables is None or tables.shape[1] < n_levels:
                # more levels than a band needs change nothing: a level's profile
                # depends on its own sigma only, and no look-up reaches the last
                tables = _blurred_tables(profiles, n_levels)
            lit = _sample_tables(tables, u if axis == "x" else v, sigma, inside)
        else:  # 2-D patterns: sharp projector pixels, no defocus
            iu = np.clip(np.floor(u + 0.5).astype(np.int64), 0, pw - 1)
            iv = np.clip(np.floor(v + 0.5).astype(np.int64), 0, ph - 1)
            flat = iv * pw + iu
            lit = [np.where(inside, lut[p.ravel()[flat]], 0.0) for p in stack]
        amb = rig.ambient * alb * hit
        for i, value in enumerate(lit):
            signals[i, r0:r1] = (value * weight + amb).mean(axis=-1)
    rng = np.random.default_rng(seed)
    frames = np.empty(signals.shape, cam.dtype)
    for i, signal in enumerate(signals):
        if rig.blur_px > 0:
            signal = scipy.ndimage.gaussian_filter(signal, rig.blur_px, mode="nearest")
        frames[i] = cam.expose(signal, rng)
    del signals  # the float images: the truth below is computed without them
    # Truth at pixel centres, in bands of rows too (each step is per pixel)
    h0 = np.empty((height, width))
    pts0 = np.empty((height, width, 3))
    u_t, v_t = np.empty((height, width)), np.empty((height, width))
    hit0, obj0, shadow0 = (np.empty((height, width), bool) for _ in range(3))
    rows = max(1, _BAND_RAYS // width)
    for r0 in range(0, height, rows):
        b = slice(r0, min(height, r0 + rows))
        hb, _, hit_b, obj_b = world.intersect(xc[b], yc[b], zc)
        hb = np.where(hit_b, hb, np.nan)
        s0 = _scale(np.nan_to_num(hb), zc)
        pts = np.stack([xc[b] * s0, yc[b] * s0, hb], axis=-1)
        u_t[b], v_t[b] = _project(rig, patterns.shape, pts[..., 0], pts[..., 1], hb)
        shadow0[b] = world.shadowed(np.nan_to_num(pts), qp) & hit_b
        h0[b], pts0[b], hit0[b], obj0[b] = hb, pts, hit_b, obj_b
    if patterns.axis == "x":
        truth = u_t
    elif patterns.axis == "y":
        truth = v_t
    else:
        truth = np.stack([u_t, v_t])
    model = rig.reference_model(patterns) if patterns.axis == "x" else None
    return SLCapture(
        captures=frames,
        projector_px=truth,
        height_mm=h0,
        mask=np.asarray(obj0 & hit0, dtype=bool),
        model=model,
        points_mm=pts0,
        shadow=shadow0,
    )


# --------------------------------------------------------------------------- set-ups


def seed_rig(
    width_px: int = 640,
    height_px: int = 360,
    *,
    field_mm: float = 160.0,
    noise: bool = True,
    oversample: int = 2,
) -> StructuredLightRig:
    """The rig of the benchmarks and the CLI: the seed's geometry over a ±600 mm depth range.

    A 12-bit camera whose field on the reference plane is `field_mm` wide,
    a projector of 1024 × 768 pixels 0.6 mm wide on the plane (614 mm: it
    still covers the camera's view 600 mm above the plane), lens aperture 4 mm
    focused on the reference plane, camera lens blur 0.7 px.
    """
    for name, value in (("width_px", width_px), ("height_px", height_px)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 2:
            raise InputError(f"`{name}` must be a whole number of pixels >= 2; got {value!r}.")
    pitch = field_mm / width_px
    cam = OrthographicCamera(width_px, height_px, (pitch, pitch), bit_depth=12, noise=noise)
    return StructuredLightRig(
        camera=cam,
        proj_pitch_mm=0.6,
        proj_aperture_mm=4.0,
        blur_px=0.7,
        oversample=oversample,
    )


def line_target_albedo(
    pitch_mm: float = 5.0, line_mm: float = 1.5, *, dark: float = 0.15, offset_mm: float = 0.0
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Albedo of the seed's printed line target: lines across x every `pitch_mm`.

    Line ``k`` is centred at ``x = offset_mm + k·pitch_mm``; line 0 is twice as
    wide, so a calibration can tell it from the rest.
    """

    def albedo(x_mm: np.ndarray, y_mm: np.ndarray) -> np.ndarray:
        rel = x_mm - offset_mm
        k = np.rint(rel / pitch_mm)
        width = np.where(k == 0, 2.0 * line_mm, line_mm)
        return np.where(np.abs(rel - k * pitch_mm) < width / 2, dark, 1.0)

    return albedo


@dataclass(frozen=True)
class CalibrationCaptures:
    """Simulated captures for the seed's §2.3 calibration (see ``seed_calibration``)."""

    line_captures: np.ndarray
    target_captures: np.ndarray
    distances_mm: tuple[float, ...]
    line_patterns: PatternSet
    target_pitch_mm: float


def simulate_reference_calibration(
    rig: StructuredLightRig,
    projector_shape: tuple[int, int] = (768, 1024),
    *,
    distances_mm: tuple[float, ...] = (0.0, 200.0, 300.0, 400.0),
    n_lines: int = 12,
    target_pitch_mm: float = 5.0,
    seed: int = 0,
) -> CalibrationCaptures:
    """Render the seed's calibration: a screen at each distance, projector lines, the target.

    `n_lines` projector lines (3 px wide) are shown one per frame, spread over the
    projector columns that stay in the camera's view at every distance (an
    operator picks them by eye; the calibration only gets the images). The
    target is placed with its zero line 0.37 mm off the camera axis.
    """
    import dataclasses

    from lumiform.structured.seed_calibration import make_line_patterns

    ph, pw = projector_shape
    # The operator's choice of lines: those that stay in the camera's view at
    # every distance (here from the rig's layout; the calibration itself never
    # sees it). 4×4 rays per pixel: edges of a sharp print are not quantised to
    # the default 2×2 sub-samples.
    rig = dataclasses.replace(rig, oversample=max(int(rig.oversample), 4))
    half = 0.45 * rig.camera.shape[1] * float(rig.camera.pixel_size_mm[0])
    u0 = rig.proj_origin((ph, pw))[0]
    cols = np.arange(pw - 3)
    keep = np.ones(pw - 3, bool)
    for z in distances_mm:
        x = -rig.d_mm + (cols + 1 - u0) * rig.proj_pitch_mm * (rig.L_mm - z) / rig.L_mm
        keep &= np.abs(x) < half * (1.0 - z / rig.camera_height_mm)
    if keep.sum() < 2:
        raise InputError("no projector line stays in the camera's view at every distance.")
    chosen = cols[keep]
    cols = np.unique(np.linspace(chosen[0], chosen[-1], min(n_lines, len(chosen))).astype(int))
    lines = make_line_patterns(pw, ph, cols, line_px=3)
    white = PatternSet(np.full((1, ph, pw), 255, np.uint8), "white", "x", ("white",))
    albedo = line_target_albedo(target_pitch_mm, offset_mm=0.37)
    # filled in place: a list of captures and its np.stack would hold them twice
    shape, dtype = rig.camera.shape, rig.camera.dtype
    line_caps = np.empty((len(distances_mm), lines.n_patterns, *shape), dtype)
    target_caps = np.empty((len(distances_mm), *shape), dtype)
    for i, z in enumerate(distances_mm):
        line_caps[i] = render_structured(PlaneScene(z), lines, rig, seed=seed + 2 * i).captures
        target_caps[i] = render_structured(
            PlaneScene(z), white, rig, albedo=albedo, seed=seed + 2 * i + 1
        ).captures[0]
    return CalibrationCaptures(line_caps, target_caps, tuple(distances_mm), lines, target_pitch_mm)
