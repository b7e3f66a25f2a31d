"""Shiny surfaces under a ring of distant lights, with the truth of which lights a highlight hit.

The test scenes of ``photometric.solve(method="specular")`` (issue 18): a surface
(a spherical cap, a field of Gaussian bumps, a wave pattern; slopes below 42°) with a
textured albedo, under K distant lights evenly spaced in azimuth at one elevation,
imaged by an orthographic camera looking down (+z). Each image is

    I_k = ρ max(n·l_k, 0) + w · lobe_k + noise,

with the specular lobe of Blinn–Phong, ``(n·h_k)^s`` (Blinn 1977), or of Cook–Torrance,
``D F G / (4 (n·l)(n·v)) · (n·l)`` with Beckmann ``D`` of roughness ``m``, Schlick's
Fresnel ``F`` and the Cook–Torrance masking ``G`` (Cook & Torrance 1982); ``h_k`` is the
half vector between the light and the camera. A measurement is *contaminated* when its
lobe exceeds ``contamination`` (1 %) of the albedo; :func:`oracle_normals` solves each
pixel by least squares over its lit, uncontaminated lights only — what a solver that
knew the highlights could do. The evaluation mask keeps the pixels with at least four
such clean lights.

References
----------
.. [1] J. F. Blinn, "Models of light reflection for computer synthesized pictures",
   SIGGRAPH 1977. DOI 10.1145/563858.563893
.. [2] R. L. Cook, K. E. Torrance, "A reflectance model for computer graphics", ACM TOG
   1(1), 1982. DOI 10.1145/357290.357293
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiform._checks import check_choice, check_positive
from lumiform.errors import InputError

__all__ = [
    "LOBES",
    "SPECULAR_SCENES",
    "SURFACES",
    "SpecularScene",
    "angular_error_deg",
    "blinn_phong_lobe",
    "cook_torrance_lobe",
    "oracle_normals",
    "render_specular_scene",
    "ring_light_dirs",
]

SURFACES = ("sphere", "bumps", "waves")
LOBES = ("blinn-phong", "cook-torrance")
#: The benchmark's scenes: (surface, K, lobe, shininess or roughness, lobe weight). On each,
#: 30–70 % of the pixels have two or three contaminated lights and every pixel of the
#: evaluation mask at least four clean ones.
SPECULAR_SCENES: tuple[tuple[str, int, str, float, float], ...] = (
    ("sphere", 8, "blinn-phong", 80.0, 1.0),
    ("sphere", 8, "cook-torrance", 0.2, 1.0),
    ("bumps", 8, "blinn-phong", 80.0, 1.0),
    ("waves", 8, "cook-torrance", 0.2, 1.0),
    ("sphere", 10, "blinn-phong", 120.0, 1.0),
    ("sphere", 10, "cook-torrance", 0.2, 0.6),
    ("bumps", 10, "blinn-phong", 80.0, 0.6),
    ("waves", 10, "blinn-phong", 120.0, 1.0),
    ("sphere", 12, "blinn-phong", 120.0, 1.0),
    ("sphere", 12, "cook-torrance", 0.15, 1.0),
    ("bumps", 12, "cook-torrance", 0.2, 0.6),
    ("waves", 12, "cook-torrance", 0.15, 1.0),
)
_VIEW = np.array([0.0, 0.0, 1.0])
#: Steepest slope of the bump and wave surfaces, degrees.
_MAX_SLOPE_DEG = 40.0


@dataclass(frozen=True)
class SpecularScene:
    """A rendered scene and its truth.

    Attributes
    ----------
    name : str
    images : numpy.ndarray, shape (K, H, W), float32
    light_dirs : numpy.ndarray, shape (K, 3)
    normals : numpy.ndarray, shape (H, W, 3)
        True unit normals (camera frame).
    albedo : numpy.ndarray, shape (H, W)
    clean : numpy.ndarray of bool, shape (K, H, W)
        Lit and not contaminated.
    n_contaminated : numpy.ndarray of int, shape (H, W)
        Lit lights whose lobe exceeds the contamination level.
    mask : numpy.ndarray of bool, shape (H, W)
        The surface's pixels with at least four clean lights.
    """

    name: str
    images: np.ndarray
    light_dirs: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    clean: np.ndarray
    n_contaminated: np.ndarray
    mask: np.ndarray


def ring_light_dirs(
    count: int, *, elevation_deg: float = 45.0, offset_deg: float = 0.0
) -> np.ndarray:
    """`count` unit directions evenly spaced in azimuth at one elevation, shape (K, 3).

    Examples
    --------
    >>> d = ring_light_dirs(8)
    >>> d.shape, round(float(d[0, 2]), 4)
    ((8, 3), 0.7071)
    """
    if count < 3:
        raise InputError(f"`count` must be >= 3; got {count!r}.")
    az = np.radians(offset_deg) + 2.0 * np.pi * np.arange(count) / count
    e = np.radians(elevation_deg)
    return np.stack([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.full(count, np.sin(e))], 1)


def _half_vectors(light_dirs: np.ndarray) -> np.ndarray:
    h = light_dirs + _VIEW
    return h / np.linalg.norm(h, axis=1, keepdims=True)


def blinn_phong_lobe(normals: np.ndarray, light_dirs: np.ndarray, shininess: float) -> np.ndarray:
    """``max(n·h_k, 0)^s`` for normals (H, W, 3) and lights (K, 3): shape (K, H, W)."""
    h = _half_vectors(light_dirs)
    return np.clip(np.einsum("hwj,kj->khw", normals, h), 0.0, None) ** shininess


def cook_torrance_lobe(
    normals: np.ndarray, light_dirs: np.ndarray, roughness: float, f0: float = 0.04
) -> np.ndarray:
    """Cook–Torrance ``D F G / (4 (n·l)(n·v))`` times ``n·l``: shape (K, H, W).

    Beckmann ``D = exp(−tan²θ_h / m²) / (π m² cos⁴θ_h)``, Schlick ``F = f0 + (1 − f0)(1 −
    v·h)⁵``, ``G = min(1, 2 (n·h)(n·v)/(v·h), 2 (n·h)(n·l)/(v·h))``; viewer at +z.
    """
    h = _half_vectors(light_dirs)
    nh = np.clip(np.einsum("hwj,kj->khw", normals, h), 1e-6, 1.0)
    nl = np.clip(np.einsum("hwj,kj->khw", normals, light_dirs), 0.0, 1.0)
    nv = np.clip(normals[..., 2], 1e-6, 1.0)[None]
    vh = np.clip(h @ _VIEW, 1e-6, 1.0)[:, None, None]
    m2 = roughness**2
    D = np.exp(-(1.0 - nh**2) / (nh**2 * m2)) / (np.pi * m2 * nh**4)
    F = f0 + (1.0 - f0) * (1.0 - vh) ** 5
    G = np.minimum(1.0, np.minimum(2.0 * nh * nv / vh, 2.0 * nh * nl / vh))
    return D * F * G / (4.0 * nv)  # (D F G / (4 nl nv)) · nl


def _surface(kind: str, shape: tuple[int, int], rng: np.random.Generator):
    H, W = shape
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    u = (x - (W - 1) / 2) / (W / 2)
    v = ((H - 1) / 2 - y) / (H / 2)
    if kind == "sphere":
        r2 = u**2 + v**2
        mask = r2 < np.sin(np.radians(42.0)) ** 2
        n = np.stack([u, v, np.sqrt(np.clip(1.0 - r2, 0.0, None))], -1)
    else:
        if kind == "bumps":
            z = np.zeros_like(u)
            for _ in range(14):
                cx, cy = rng.uniform(-0.9, 0.9, 2)
                s = rng.uniform(0.12, 0.3)
                z += (
                    rng.uniform(-0.25, 0.25)
                    * s
                    * np.exp(-((u - cx) ** 2 + (v - cy) ** 2) / (2 * s * s))
                )
        else:  # waves
            z = 0.09 * np.sin(3.1 * u + 0.4) * np.cos(2.3 * v) + 0.05 * np.sin(5.0 * v - u)
        gu = np.gradient(z, axis=1) / (2.0 / W)
        gv = -np.gradient(z, axis=0) / (2.0 / H)  # y up
        slope = np.hypot(gu, gv)
        cap = np.tan(np.radians(_MAX_SLOPE_DEG))
        f = np.where(slope > cap, cap / np.maximum(slope, 1e-12), 1.0)
        n = np.stack([-gu * f, -gv * f, np.ones_like(z)], -1)
        mask = np.zeros((H, W), bool)
        mask[3:-3, 3:-3] = True
    return n / np.linalg.norm(n, axis=-1, keepdims=True), mask


def render_specular_scene(
    surface: str,
    count: int,
    lobe: str,
    parameter: float,
    weight: float,
    *,
    shape: tuple[int, int] = (256, 256),
    noise: float = 0.002,
    contamination: float = 0.01,
    elevation_deg: float = 45.0,
    seed: int = 0,
) -> SpecularScene:
    """Render one shiny scene (see the module docstring).

    Parameters
    ----------
    surface : {"sphere", "bumps", "waves"}
    count : int
        Number of lights K.
    lobe : {"blinn-phong", "cook-torrance"}
    parameter : float
        Blinn–Phong shininess ``s`` or Cook–Torrance roughness ``m``.
    weight : float
        Lobe weight ``w`` (the albedo is 0.45–0.9).
    shape : (int, int), keyword-only
        ``(H, W)``.
    noise : float, keyword-only
        Standard deviation of the additive Gaussian noise.
    contamination : float, keyword-only
        Lobe, relative to the albedo, above which a measurement is contaminated.
    elevation_deg : float, keyword-only
        Elevation of the lights.
    seed : int, keyword-only
        Seeds the surface, the azimuth offset of the ring and the noise.

    Returns
    -------
    SpecularScene

    Examples
    --------
    >>> scene = render_specular_scene("sphere", 8, "blinn-phong", 80.0, 1.0, shape=(64, 64))
    >>> scene.images.shape, scene.images.dtype.name, bool(scene.n_contaminated.max() >= 2)
    ((8, 64, 64), 'float32', True)
    """
    check_choice(surface, SURFACES, "surface")
    check_choice(lobe, LOBES, "lobe")
    check_positive(parameter, "parameter")
    check_positive(weight, "weight", allow_zero=True)
    check_positive(noise, "noise", allow_zero=True)
    rng = np.random.default_rng(seed)
    normals, inside = _surface(surface, shape, rng)
    H, W = shape
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    albedo = 0.6 + 0.15 * np.sin(x / 17.0 + rng.uniform(0, 6)) * np.cos(y / 23.0)
    albedo += 0.1 * (((x // 40) + (y // 40)) % 2)
    dirs = ring_light_dirs(
        count, elevation_deg=elevation_deg, offset_deg=float(rng.uniform(0, 360 / count))
    )
    shading = np.einsum("hwj,kj->khw", normals, dirs)
    lit = shading > 0
    if lobe == "blinn-phong":
        spec = weight * blinn_phong_lobe(normals, dirs, parameter)
    else:
        spec = weight * cook_torrance_lobe(normals, dirs, parameter)
    spec = np.where(lit, spec, 0.0)
    images = albedo * np.clip(shading, 0.0, None) + spec + rng.normal(0.0, noise, shading.shape)
    contaminated = lit & (spec > contamination * albedo)
    clean = lit & ~contaminated
    return SpecularScene(
        name=f"{surface} K={count} {lobe} {parameter:g} w={weight:g}",
        images=np.clip(images, 0.0, None).astype(np.float32),
        light_dirs=dirs,
        normals=normals,
        albedo=albedo,
        clean=clean,
        n_contaminated=contaminated.sum(axis=0),
        mask=inside & (clean.sum(axis=0) >= 4),
    )


def oracle_normals(scene: SpecularScene) -> np.ndarray:
    """Least squares per pixel over its clean lights only: normals (H, W, 3), NaN if < 3."""
    K, H, W = scene.images.shape
    intensities = scene.images.reshape(K, -1).astype(np.float64)
    w = scene.clean.reshape(K, -1).astype(np.float64)
    L = scene.light_dirs
    A = np.einsum("kn,ki,kj->nij", w, L, L)
    b = np.einsum("kn,kn,ki->ni", w, intensities, L)
    ok = w.sum(axis=0) >= 3
    G = np.full((H * W, 3), np.nan)
    G[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
    return (G / np.linalg.norm(G, axis=1, keepdims=True)).reshape(H, W, 3)


def angular_error_deg(normals: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Angle between estimated and true normals at the mask's pixels (90° where NaN)."""
    cos = np.clip(np.sum(normals[mask] * truth[mask], axis=1), -1.0, 1.0)
    with np.errstate(invalid="ignore"):
        err = np.degrees(np.arccos(cos))
    return np.where(np.isfinite(err), err, 90.0)
