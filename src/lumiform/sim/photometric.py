"""Render photometric-stereo captures of library parts on the simulated ring rig.

One image per ring segment: Lambertian reflectance (optionally plus a
Blinn–Phong specular lobe) under the segment's light, with attached shadows
(``max(n·l, 0)``) and cast shadows found by marching from each pixel toward the
light over the true height map. A chrome sphere rendered under the same
segments gives the light-calibration capture of seed §5.3.

Truth is never written into the captures: :func:`simulate_ps_scan` stores the
ring's nominal geometry (what a user knows from the data sheet) and the part's
nominal size, not the light directions, so the pipeline must calibrate them
from the chrome sphere.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lumiform._checks import check_positive
from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.parts import Part, PartTruth, get_part, render_truth
from lumiform.sim.ringlight import RingLight
from lumiform.types import Scan

#: Super-sampled points shaded at once by :func:`render_photometric` (a band of rows).
_BAND_SAMPLES = 1 << 20

__all__ = [
    "Material",
    "PhotometricRig",
    "cast_shadow_distant",
    "cast_shadow_point",
    "render_chrome_sphere",
    "render_flat_target",
    "render_photometric",
    "simulate_ps_scan",
]


@dataclass(frozen=True)
class Material:
    """Surface reflectance: Lambertian albedo plus an optional Blinn–Phong lobe.

    Parameters
    ----------
    albedo : float
        Diffuse reflectance in [0, 1].
    specular : float
        Weight of the specular lobe (0 = purely Lambertian).
    shininess : float
        Blinn–Phong exponent (larger = tighter highlight).
    """

    albedo: float = 0.8
    specular: float = 0.0
    shininess: float = 50.0


@dataclass(frozen=True)
class PhotometricRig:
    """The simulated photometric-stereo rig: camera, ring light and scene materials.

    The defaults are the demo rig: an 80 × 80 mm field at 0.1 mm per pixel,
    12-bit camera with shot and read noise, SL-120W ring 100 mm above the base,
    a matte part on a darker matte base, a Ø25 mm chrome sphere for calibration.
    Each pixel is shaded as the mean of ``supersample²`` sub-pixel samples.
    """

    camera: OrthographicCamera = field(
        default_factory=lambda: OrthographicCamera(800, 800, (0.1, 0.1), bit_depth=12)
    )
    ring: RingLight = field(default_factory=RingLight)
    part_material: Material = field(default_factory=lambda: Material(albedo=0.8))
    base_material: Material = field(default_factory=lambda: Material(albedo=0.3))
    exposure: float = 0.6
    sphere_radius_mm: float = 12.5
    shadows: bool = True
    supersample: int = 3


def cast_shadow_distant(
    height_mm: np.ndarray, pixel_size_mm: tuple[float, float], light_dir: np.ndarray
) -> np.ndarray:
    """Cast-shadow mask for a distant light, by marching over the height map.

    Parameters
    ----------
    height_mm : numpy.ndarray, shape (H, W)
        Surface height.
    pixel_size_mm : tuple of float
        ``(dx, dy)``.
    light_dir : numpy.ndarray, shape (3,)
        Unit direction toward the light (camera frame, y up).

    Returns
    -------
    numpy.ndarray of bool, shape (H, W)
        True where the surface toward the light blocks it. Heights outside the
        image are taken as 0 (the base plane), so nothing there casts shadows.
    """
    dx, dy = pixel_size_mm
    horizontal = float(np.hypot(light_dir[0], light_dir[1]))
    shadow = np.zeros(height_mm.shape, dtype=bool)
    if horizontal < 1e-9 or light_dir[2] <= 0:
        return shadow if light_dir[2] > 0 else np.ones_like(shadow)
    step_mm = min(dx, dy)
    rise_mm = step_mm * light_dir[2] / horizontal
    ux, uy = light_dir[0] / horizontal, light_dir[1] / horizontal
    span = float(height_mm.max() - height_mm.min())
    H, W = height_mm.shape
    for s in range(1, int(np.ceil(span / rise_mm)) + 1):
        dc = round(s * step_mm * ux / dx)
        dr = round(-s * step_mm * uy / dy)  # y up: +y is toward row 0
        if abs(dr) >= H or abs(dc) >= W:
            break
        src = height_mm[max(dr, 0) : H + min(dr, 0), max(dc, 0) : W + min(dc, 0)]
        dst = (slice(max(-dr, 0), H + min(-dr, 0)), slice(max(-dc, 0), W + min(-dc, 0)))
        shadow[dst] |= src > height_mm[dst] + s * rise_mm + 1e-9
    return shadow


def cast_shadow_point(
    height_mm: np.ndarray, pixel_size_mm: tuple[float, float], light_pos_mm: np.ndarray
) -> np.ndarray:
    """Cast-shadow mask for a point light at ``light_pos_mm`` (camera frame, mm).

    Marches from every pixel toward the light's foot point in steps of one pixel
    until the ray rises above the highest point of the surface.
    """
    dx, dy = pixel_size_mm
    H, W = height_mm.shape
    x, y = grid_mm((H, W), (dx, dy))
    rows, cols = np.indices((H, W))
    todo = np.ones(H * W, dtype=bool)
    z0 = height_mm.ravel()
    vx, vy = light_pos_mm[0] - x.ravel(), light_pos_mm[1] - y.ravel()
    dist = np.hypot(vx, vy)
    slope = (light_pos_mm[2] - z0) / np.maximum(dist, 1e-9)
    ux, uy = vx / np.maximum(dist, 1e-9), vy / np.maximum(dist, 1e-9)
    shadow = np.zeros(H * W, dtype=bool)
    top = float(height_mm.max())
    todo &= (dist > 0) & (slope > 0) & (z0 < top)
    step_mm = min(dx, dy)
    idx = np.flatnonzero(todo)
    s = 0
    while idx.size:
        s += 1
        t = s * step_mm
        ray = z0[idx] + t * slope[idx]
        r = np.rint(rows.ravel()[idx] - t * uy[idx] / dy).astype(np.int64)
        c = np.rint(cols.ravel()[idx] + t * ux[idx] / dx).astype(np.int64)
        inside = (r >= 0) & (r < H) & (c >= 0) & (c < W) & (t < dist[idx])
        blocked = np.zeros(idx.size, dtype=bool)
        blocked[inside] = height_mm[r[inside], c[inside]] > ray[inside] + 1e-9
        shadow[idx[blocked]] = True
        idx = idx[~blocked & inside & (ray < top)]
    return shadow.reshape(H, W)


def _blinn_phong(normals: np.ndarray, light_dirs: np.ndarray, shininess: float) -> np.ndarray:
    """Blinn–Phong lobe ``max(n·h, 0)^s`` for the viewer at +z; light_dirs (N, 3) or (3,)."""
    half = light_dirs + np.array([0.0, 0.0, 1.0])
    half = half / np.linalg.norm(half, axis=-1, keepdims=True)
    return np.clip(np.sum(normals * half, axis=-1), 0.0, None) ** shininess


def _shade(
    fine: PartTruth,
    xy_mm: tuple[np.ndarray, np.ndarray],
    light_vectors: np.ndarray,
    rig: PhotometricRig,
    segment: int,
) -> np.ndarray:
    """Unshadowed signal of one segment on (a band of) the super-sampled grid, flattened.

    `xy_mm` are the samples' coordinates; `light_vectors` (one per fine
    sample, see :meth:`RingLight.light_vector`) carry the irradiance; the
    specular lobe of the near mode averages the emitters' half-vectors.
    """
    H, W = fine.height_mm.shape
    normals = fine.normals.reshape(-1, 3)
    on_part = fine.mask.ravel()
    part, base = rig.part_material, rig.base_material
    albedo = np.where(on_part, part.albedo, base.albedo)
    spec_w = np.where(on_part, part.specular, base.specular)
    ring = rig.ring
    shade = albedo * np.clip(np.einsum("ij,ij->i", normals, light_vectors), 0.0, None)
    if np.any(spec_w > 0):
        shininess = np.where(on_part, part.shininess, base.shininess)
        if ring.mode == "distant":
            lobe = _blinn_phong(normals, ring.distant_directions()[segment], 1.0)
        else:
            x, y = xy_mm
            points = np.stack([x.ravel(), y.ravel(), fine.height_mm.ravel()], axis=1)
            emitters = ring.emitters(segment)
            lobe = np.zeros(H * W)
            for e in emitters:
                v = e - points
                lobe += _blinn_phong(normals, v / np.linalg.norm(v, axis=1, keepdims=True), 1.0)
            lobe /= len(emitters)
        shade = shade + spec_w * lobe**shininess
    return shade


def render_photometric(
    part: Part | str, rig: PhotometricRig, rng: np.random.Generator
) -> np.ndarray:
    """Render one image per ring segment of a part.

    Each pixel integrates its whole footprint: the scene is shaded on a grid
    ``rig.supersample`` times finer in x and y and averaged per pixel, as a real
    sensor does. This matters at creases (a pyramid's ridges, a part's outline),
    where sampling one normal per pixel would give a gradient field whose curl
    bends the integrated surface. The segment's light vector (near mode: the
    sum over its emitters, :meth:`RingLight.light_vector`) is evaluated at pixel
    centres; the per-emitter attached shadow is applied to the sum, which is
    exact for surfaces that face every emitter of the segment. Cast shadows
    are found on the pixel grid (near mode: toward the segment's centroid).

    Parameters
    ----------
    part : Part or str
        A part or the name of one in :data:`lumiform.sim.parts.PARTS`.
    rig : PhotometricRig
        Camera, ring and materials.
    rng : numpy.random.Generator
        Noise source.

    Returns
    -------
    numpy.ndarray, shape (K, H, W)
        Digital images (uint8 or uint16 by the camera's bit depth).
    """
    s = int(rig.supersample)
    if s < 1:
        raise InputError(f"`supersample` must be an integer >= 1; got {rig.supersample!r}.")
    part_obj = get_part(part) if isinstance(part, str) else part
    H, W = rig.camera.shape
    dx, dy = rig.camera.pixel_size_mm
    truth = render_truth(part_obj, (H, W), (dx, dy))
    x, y = grid_mm((H, W), (dx, dy))
    points = np.stack([x.ravel(), y.ravel(), truth.height_mm.ravel()], axis=1).reshape(H, W, 3)
    ring = rig.ring
    shade = np.empty((ring.n_segments, H, W))
    # the super-sampled grid (that of render_truth at (H·s, W·s)) in bands of
    # rows, so memory holds one band of fine samples, not the whole fine image
    fine_x = (np.arange(W * s) - (W * s - 1) / 2.0) * (dx / s)
    rows = max(1, _BAND_SAMPLES // (W * s * s))
    for r0 in range(0, H, rows):
        r1 = min(H, r0 + rows)
        fine_y = ((H * s - 1) / 2.0 - np.arange(r0 * s, r1 * s)) * (dy / s)
        fx, fy = np.meshgrid(fine_x, fine_y)
        z, normals, inside = part_obj.evaluate(fx, fy)
        fine = PartTruth(
            z.astype(np.float64), normals.astype(np.float64), inside, (dx / s, dy / s)
        )
        band = points[r0:r1].reshape(-1, 3)
        h = r1 - r0
        for k in range(ring.n_segments):
            # the light vector varies slowly across a pixel: evaluate it at pixel
            # centres, repeat it over the sub-samples
            vectors = ring.light_vector(k, band).reshape(h, 1, W, 1, 3)
            vectors = np.broadcast_to(vectors, (h, s, W, s, 3)).reshape(-1, 3)
            signal = _shade(fine, (fx, fy), vectors, rig, k)
            shade[k, r0:r1] = signal.reshape(h, s, W, s).mean(axis=(1, 3))
    distant = ring.distant_directions()
    images = []
    for k in range(ring.n_segments):
        if rig.shadows:
            if ring.mode == "distant":
                blocked = cast_shadow_distant(truth.height_mm, truth.pixel_size_mm, distant[k])
            else:
                blocked = cast_shadow_point(truth.height_mm, truth.pixel_size_mm, ring.centroid(k))
            shade[k][blocked] = 0.0
        images.append(rig.camera.expose(rig.exposure * shade[k], rng))
    return np.stack(images)


def render_chrome_sphere(
    rig: PhotometricRig,
    rng: np.random.Generator,
    *,
    center_mm: tuple[float, float] = (0.0, 0.0),
    highlight_sigma_deg: float = 1.5,
    environment_level: float = 0.05,
    background_level: float = 0.01,
) -> np.ndarray:
    """Render a mirror sphere resting on the base under each ring segment.

    The sphere (radius ``rig.sphere_radius_mm``, centre ``radius`` above the base)
    reflects each light into a highlight. In distant mode its brightness follows
    the angle between the mirror direction ``m = 2(n·v)n − v`` and the light as a
    Gaussian of width `highlight_sigma_deg`. In near mode the segment is what a
    real ring's diffuser makes of it, a uniformly bright annular sector
    (:meth:`RingLight.segment_coverage`), and the highlight is its mirror image:
    one continuous arc, with edges blurred by `highlight_sigma_deg`. (Rendering
    the 32 LEDs as separate Gaussians broke the arc into blobs, and a calibration
    that keeps the peak's blob then saw one LED, not the segment.) A weak
    uniform environment reflection makes the sphere's outline visible against a
    darker (black-velvet) background, as in a real calibration shot.

    Returns
    -------
    numpy.ndarray, shape (K, H, W)
        Digital images, one per segment.
    """
    radius = check_positive(rig.sphere_radius_mm, "sphere_radius_mm")
    sigma = np.deg2rad(check_positive(highlight_sigma_deg, "highlight_sigma_deg"))
    H, W = rig.camera.shape
    x, y = grid_mm((H, W), rig.camera.pixel_size_mm)
    u, v = (x - center_mm[0]) / radius, (y - center_mm[1]) / radius
    on_sphere = u**2 + v**2 < 1.0
    nz = np.sqrt(np.clip(1.0 - u**2 - v**2, 0.0, None))
    n = np.stack([u, v, nz], axis=-1)[on_sphere]
    mirror = 2.0 * n[:, 2:3] * n - np.array([0.0, 0.0, 1.0])
    points = np.stack(
        [x[on_sphere], y[on_sphere], radius + radius * n[:, 2]], axis=1
    )  # sphere rests on the base plane
    ring = rig.ring
    images = []
    for k in range(ring.n_segments):
        if ring.mode == "distant":
            cos = np.clip(mirror @ ring.distant_directions()[k], -1.0, 1.0)
            lobe = np.exp(-(np.arccos(cos) ** 2) / (2 * sigma**2))
        else:
            # the segment's diffuser: a uniformly bright sector seen in the mirror
            lobe = ring.segment_coverage(k, points, mirror, sigma)
        signal = np.full((H, W), background_level)
        signal[on_sphere] = environment_level + 0.9 * lobe
        images.append(rig.camera.expose(signal, rng))
    return np.stack(images)


def render_flat_target(
    rig: PhotometricRig, rng: np.random.Generator, *, albedo: float = 0.8
) -> np.ndarray:
    """Render a flat, uniform, matte white target on the base plane under each segment.

    The target fills the field at ``z = 0`` with Lambertian `albedo`; each
    pixel is ``albedo · n · V_k`` with ``n = (0, 0, 1)`` and ``V_k`` the
    segment's light vector at the pixel centre (:meth:`RingLight.light_vector`),
    times ``rig.exposure``. A flat surface faces every emitter, so this is the
    exact irradiance of the point-emitter ring (no shadows on a plane). It is
    the capture from which :func:`lumiform.calibrate.light_intensities_from_flat`
    estimates the relative segment intensities.

    Returns
    -------
    numpy.ndarray, shape (K, H, W)
        Digital images (uint8 or uint16 by the camera's bit depth).
    """
    level = check_positive(albedo, "albedo", allow_zero=True)
    if level > 1:
        raise InputError(f"`albedo` must be in [0, 1]; got {albedo!r}.")
    H, W = rig.camera.shape
    x, y = grid_mm((H, W), rig.camera.pixel_size_mm)
    points = np.stack([x.ravel(), y.ravel(), np.zeros(H * W)], axis=1)
    images = []
    for k in range(rig.ring.n_segments):
        irradiance = np.clip(rig.ring.light_vector(k, points)[:, 2], 0.0, None)
        images.append(rig.camera.expose(rig.exposure * level * irradiance.reshape(H, W), rng))
    return np.stack(images)


def simulate_ps_scan(
    part: str = "pyramid-50",
    *,
    rig: PhotometricRig | None = None,
    seed: int = 0,
    near_light_calibration: bool = False,
) -> Scan:
    """Simulate a complete photometric-stereo scan: part images and chrome sphere.

    Parameters
    ----------
    part : str
        Name in :data:`lumiform.sim.parts.PARTS`.
    rig : PhotometricRig, optional
        The rig; the demo rig by default.
    seed : int
        Seed of the noise generator.
    near_light_calibration : bool
        Also capture what near-light photometric stereo calibrates from: the
        chrome sphere at four more positions, (±¼, ±¼) of the field from the
        centre (roles ``chrome_sphere_1`` … ``chrome_sphere_4``), and a flat
        matte target (role ``flat_target``). Rendered after the part and the
        centred sphere, so those stay identical to a scan without them.

    Returns
    -------
    Scan
        ``frames["part"]`` and ``frames["chrome_sphere"]``, each (4, H, W), and
        ``meta`` with the camera, the ring's nominal geometry and the part's
        nominal size (no light directions or positions).
    """
    rig = rig or PhotometricRig()
    rng = np.random.default_rng(seed)
    part_obj = get_part(part)
    images = render_photometric(part_obj, rig, rng)
    sphere = render_chrome_sphere(rig, rng)
    cam, ring = rig.camera, rig.ring
    width, length, height = part_obj.size_mm
    meta = {
        "modality": "photometric_stereo",
        "camera": {
            "model": "simulated orthographic",
            "resolution_px": [cam.width_px, cam.height_px],
            "pixel_size_mm": list(cam.pixel_size_mm),
            "bit_depth": cam.bit_depth,
            "full_well_e": cam.full_well_e,
            "read_noise_e": cam.read_noise_e,
        },
        "lights": {
            "kind": "segmented_ring",
            "model": "SL-120W (simulated)",
            "inner_diameter_mm": ring.inner_diameter_mm,
            "outer_diameter_mm": ring.outer_diameter_mm,
            "working_distance_mm": ring.working_distance_mm,
            "n_segments": ring.n_segments,
            "segment_order": "counter-clockwise from +x (right, up, left, down)",
            "model_mode": ring.mode,
        },
        "calibration": {"chrome_sphere": {"radius_mm": rig.sphere_radius_mm}},
        "part": {
            "name": part,
            "width_mm": width,
            "length_mm": length,
            "height_mm": height,
        },
        "simulation": {"seed": seed, "exposure": rig.exposure, "shadows": rig.shadows},
    }
    frames = {"part": images, "chrome_sphere": sphere}
    if near_light_calibration:
        quarter_x = 0.25 * cam.width_px * cam.pixel_size_mm[0]
        quarter_y = 0.25 * cam.height_px * cam.pixel_size_mm[1]
        offsets = [(quarter_x, quarter_y), (-quarter_x, quarter_y)]
        offsets += [(-quarter_x, -quarter_y), (quarter_x, -quarter_y)]
        for i, centre in enumerate(offsets, start=1):
            frames[f"chrome_sphere_{i}"] = render_chrome_sphere(rig, rng, center_mm=centre)
        frames["flat_target"] = render_flat_target(rig, rng)
    return Scan(frames=frames, meta=meta)
