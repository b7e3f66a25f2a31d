"""The segmented ring light as it really is: geometry from chrome spheres, radiance from a flat.

Near-light photometric stereo needs each segment of the ring as the part
sees it: where its lit annular sector lies in space, and how bright it is in
each direction. Both are calibrated from captures a plant can make, never from
a data sheet's idealisation (:class:`~lumiform.photometric.lightmodel.SegmentedRing`
holds the result):

* **Geometry** — a chrome sphere at M >= 2 places (on the base, and on a
  spacer for a second height). A diffused segment seen in a mirror is a
  uniformly bright sector, so each capture shows one bright arc per segment.
  The arc's outline (the half-level contour between the sphere's environment
  reflection and the arc's plateau, at sub-pixel precision) gives points on
  the sphere whose mirror rays end on the sector's edges. The ring's centre,
  height and tilt, its inner and outer radius and each segment's start and end
  azimuth are the least-squares fit (soft-L1) of the rays' hits on the LED
  plane to the sectors' edges — the point-light calibration of Quéau et al.
  (2018, Sec. 4, reflections on spheres at known places) extended from a
  point to a sector.
* **Radiance** — a flat matte target on the base and raised on a spacer (the
  same target at both heights, the exposure ratio known). With the geometry
  fixed, the segments' intensities φ_k, the emitters' angular profile
  ``cos^μ`` and the radial profile ``(r/r_mid)^β`` across the annulus are the
  least-squares fit of the model's flat irradiance ``ρ φ_k n·V_k`` to block
  means of the two captures (one albedo for both). Two heights separate the
  falloff with distance from the profile over the field.

Frame (scene, mm): x right (increasing column), y up (decreasing row), origin
at the image centre on the base plane, z up from the base plane.

References
----------
.. [1] Y. Quéau, B. Durix, T. Wu, D. Cremers, F. Lauze and J.-D. Durou,
   "LED-based photometric stereo: modeling, calibration and numerical
   solution", J. Math. Imaging Vis. 60, 313–340, 2018.
   https://doi.org/10.1007/s10851-017-0761-1
.. [2] P. Debevec, "Rendering synthetic objects into real scenes", Proc.
   SIGGRAPH 98, 189–198, 1998. https://doi.org/10.1145/280814.280864
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import optimize

from lumiform._checks import check_image_stack, check_positive
from lumiform.calibrate.lights import _fit_circle, _pixel_size, _segment_sphere
from lumiform.errors import CalibrationError, InputError
from lumiform.photometric.lightmodel import SegmentedRing, light_vectors

__all__ = [
    "SegmentRingCalibration",
    "SphereArcs",
    "calibrate_segment_ring",
    "fit_ring_geometry",
    "fit_ring_radiance",
    "sphere_arcs",
]

#: Highlight pixels closer than this to the sphere's rim are not used.
_RIM_MARGIN_PX = 3.0

#: Each flat capture is reduced to block means of about this many blocks across.
_FLAT_BLOCKS = 48


@dataclass(frozen=True)
class SphereArcs:
    """The outlines of the segments' reflections in one chrome-sphere capture.

    Attributes
    ----------
    center_mm : tuple of float
        ``(x, y, z)`` of the sphere's centre (z from the support it rests on).
    radius_px : float
        Imaged radius of the sphere.
    circle_rms_px : float
        RMS distance of the sphere's outline from its fitted circle.
    points_mm : tuple of numpy.ndarray
        Per light, ``(N_k, 3)`` points on the sphere at the arc's outline.
    rays : tuple of numpy.ndarray
        Per light, ``(N_k, 3)`` unit mirror directions from those points.
    """

    center_mm: tuple[float, float, float]
    radius_px: float
    circle_rms_px: float
    points_mm: tuple[np.ndarray, ...]
    rays: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class SegmentRingCalibration:
    """Result of :func:`calibrate_segment_ring`.

    Attributes
    ----------
    ring : SegmentedRing
        The calibrated ring.
    edge_rms_mm : float
        RMS distance (in the LED plane) of the arcs' mirror rays from the fitted
        sectors' edges: a few tenths of a mm for highlights measured to ~0.1 px.
    edge_points : int
        Outline points used.
    flat_rms : float
        RMS relative difference between the flat captures' block means and the
        fitted irradiance (camera noise over a block, plus any model error).
    sphere_centers_mm : numpy.ndarray, shape (M, 3)
        Where the calibration found the sphere in each capture.
    """

    ring: SegmentedRing
    edge_rms_mm: float
    edge_points: int
    flat_rms: float
    sphere_centers_mm: np.ndarray

    def __post_init__(self) -> None:
        view = np.asarray(self.sphere_centers_mm, dtype=np.float64).view()
        view.flags.writeable = False
        object.__setattr__(self, "sphere_centers_mm", view)


def _rc_to_mm(
    rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int], px: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    H, W = shape
    return (cols - (W - 1) / 2) * px[0], ((H - 1) / 2 - rows) * px[1]


def sphere_arcs(
    images: Any,
    /,
    *,
    pixel_size_mm: Any,
    sphere_radius_mm: float,
    support_mm: float = 0.0,
) -> SphereArcs:
    """Outline points of each segment's reflection in a chrome sphere, with their mirror rays.

    Parameters
    ----------
    images : array_like, shape (K, H, W)
        One image of the sphere per light; not modified.
    pixel_size_mm : float or tuple of float
        ``(dx, dy)`` of the orthographic camera.
    sphere_radius_mm : float
        The sphere's radius.
    support_mm : float
        Height of what the sphere rests on above the base (0: the base).

    Returns
    -------
    SphereArcs

    Raises
    ------
    InputError
        Malformed images or options.
    CalibrationError
        No sphere is found, its imaged radius disagrees with `sphere_radius_mm`
        by more than 10 %, or an image shows no arc (the message names it).
    """
    stack, is_color = check_image_stack(images, "images", min_images=1)
    gray = stack.mean(axis=-1) if is_color else stack.astype(np.float64)
    K, H, W = gray.shape
    px = _pixel_size(pixel_size_mm)
    radius = check_positive(sphere_radius_mm, "sphere_radius_mm")
    support = check_positive(support_mm, "support_mm", allow_zero=True)
    region = _segment_sphere(np.median(gray, axis=0) if K >= 3 else gray.mean(axis=0))
    (row_c, col_c), radius_px, rms = _fit_circle(region, "images")
    imaged = radius_px * float(np.sqrt(px[0] * px[1]))
    if abs(imaged - radius) > 0.1 * radius:
        raise CalibrationError(
            f"the sphere is imaged with radius {imaged:.2f} mm ({radius_px:.1f} px), not "
            f"`sphere_radius_mm`={radius:g} mm; check the pixel size and the sphere."
        )
    xc, yc = _rc_to_mm(np.array(row_c), np.array(col_c), (H, W), px)
    center = np.array([float(xc), float(yc), support + radius])
    rows, cols = np.indices((H, W), dtype=np.float64)
    inside = np.hypot(rows - row_c, cols - col_c) < radius_px - _RIM_MARGIN_PX
    points, rays = [], []
    for k in range(K):
        image = gray[k]
        values = image[inside]
        environment = float(np.median(values))
        top = float(np.percentile(values, 99.5))
        if not top > environment:
            raise CalibrationError(
                f"image {k} shows no bright arc on the sphere (its brightest pixels are no "
                f"brighter than the rest); check that light {k} was on."
            )
        plateau = float(np.median(values[values > environment + 0.5 * (top - environment)]))
        level = environment + 0.5 * (plateau - environment)
        found = []
        for axis in (0, 1):  # sub-pixel crossings between 4-neighbours
            a = image[:-1, :] if axis == 0 else image[:, :-1]
            b = image[1:, :] if axis == 0 else image[:, 1:]
            both = (
                (inside[:-1, :] & inside[1:, :]) if axis == 0 else (inside[:, :-1] & inside[:, 1:])
            )
            cross = both & ((a - level) * (b - level) < 0)
            r, c = np.nonzero(cross)
            t = (level - a[r, c]) / (b[r, c] - a[r, c])
            found.append(
                np.stack([r + t, c.astype(float)] if axis == 0 else [r.astype(float), c + t], 1)
            )
        rc = np.concatenate(found)
        if rc.shape[0] < 8:
            raise CalibrationError(
                f"image {k}: the arc on the sphere has {rc.shape[0]} outline points; at least "
                "8 are needed. Is the segment's reflection on the sphere, inside its rim?"
            )
        x, y = _rc_to_mm(rc[:, 0], rc[:, 1], (H, W), px)
        nx, ny = (x - center[0]) / radius, (y - center[1]) / radius
        nz = np.sqrt(np.clip(1.0 - nx**2 - ny**2, 0.0, None))
        normal = np.stack([nx, ny, nz], axis=1)
        points.append(center + radius * normal)
        rays.append(2.0 * nz[:, None] * normal - np.array([0.0, 0.0, 1.0]))
    return SphereArcs(
        (float(center[0]), float(center[1]), float(center[2])),
        float(radius_px),
        float(rms),
        tuple(points),
        tuple(rays),
    )


# --------------------------------------------------------------------------- geometry

_GEOMETRY = ("center_mm", "height_mm", "inner_radius_mm", "outer_radius_mm", "tilt_deg")


def _pack(ring: SegmentedRing) -> np.ndarray:
    return np.array(
        [
            *ring.center_mm,
            ring.height_mm,
            ring.inner_radius_mm,
            ring.outer_radius_mm,
            *ring.tilt_deg,
            *np.ravel(ring.segment_edges_deg),
        ]
    )


def _unpack(p: np.ndarray, start: SegmentedRing) -> SegmentedRing:
    K = start.n_lights
    return replace(
        start,
        center_mm=(p[0], p[1]),
        height_mm=p[2],
        inner_radius_mm=p[3],
        outer_radius_mm=p[4],
        tilt_deg=(p[5], p[6]),
        segment_edges_deg=tuple((p[7 + 2 * k], p[8 + 2 * k]) for k in range(K)),
    )


def _plane_hits(
    ring: SegmentedRing, points: np.ndarray, rays: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where the rays meet the LED plane, as (radius, azimuth in degrees) in the ring's frame."""
    rotation = ring.rotation()
    centre = np.array([*ring.center_mm, ring.height_mm])
    normal = rotation @ np.array([0.0, 0.0, 1.0])
    t = ((centre - points) @ normal) / (rays @ normal)
    local = (points + t[:, None] * rays - centre) @ rotation
    return np.hypot(local[:, 0], local[:, 1]), np.degrees(np.arctan2(local[:, 1], local[:, 0]))


def _edge_distances(ring: SegmentedRing, k: int, radius: np.ndarray, azimuth_deg: np.ndarray):
    """Signed distances (mm, positive inside) of plane hits from the four edges of sector k."""
    a0, a1 = ring.segment_edges_deg[k]
    half = np.radians(0.5 * (a1 - a0))
    off = np.radians((azimuth_deg - 0.5 * (a0 + a1) + 180.0) % 360.0 - 180.0)
    return np.stack(
        [
            radius - ring.inner_radius_mm,
            ring.outer_radius_mm - radius,
            radius * np.sin(off + half),
            radius * np.sin(half - off),
        ],
        axis=1,
    )


def fit_ring_geometry(
    arcs: Sequence[SphereArcs], start: SegmentedRing, *, fit_tilt: bool = True
) -> tuple[SegmentedRing, float, int]:
    """Fit the ring's geometry to the arcs' outlines; returns (ring, RMS mm, points).

    Each outline point is assigned to the nearest edge of its segment's sector
    under the current estimate, and the geometry minimises the soft-L1 sum of
    the signed distances of the mirror rays' hits from their edges; three
    rounds of assignment and fit.
    """
    captures = list(arcs)
    if len(captures) < 2:
        raise InputError(
            f"the ring's geometry needs the sphere at 2 or more places; got {len(captures)}."
        )
    K = start.n_lights
    for i, a in enumerate(captures):
        if len(a.points_mm) != K:
            raise InputError(
                f"sphere capture {i} has {len(a.points_mm)} lights; the ring has {K}."
            )
    points = [np.concatenate([a.points_mm[k] for a in captures]) for k in range(K)]
    rays = [np.concatenate([a.rays[k] for a in captures]) for k in range(K)]
    ring = start
    free = np.ones(7 + 2 * K, dtype=bool)
    free[5:7] = fit_tilt

    def residual(p_free: np.ndarray, assign: list[np.ndarray]) -> np.ndarray:
        p = _pack(start)
        p[free] = p_free
        model = _unpack(p, start)
        out = []
        for k in range(K):
            radius, azimuth = _plane_hits(model, points[k], rays[k])
            d = _edge_distances(model, k, radius, azimuth)
            out.append(d[np.arange(d.shape[0]), assign[k]])
        return np.concatenate(out)

    for _ in range(3):
        assign = []
        for k in range(K):
            radius, azimuth = _plane_hits(ring, points[k], rays[k])
            assign.append(np.argmin(np.abs(_edge_distances(ring, k, radius, azimuth)), axis=1))
        fit = optimize.least_squares(
            residual,
            _pack(ring)[free],
            args=(assign,),
            loss="soft_l1",
            f_scale=0.5,
            x_scale="jac",
        )
        p = _pack(start)
        p[free] = fit.x
        ring = _unpack(p, start)
    r = residual(fit.x, assign)
    return ring, float(np.sqrt(np.mean(r**2))), int(r.size)


# --------------------------------------------------------------------------- radiance


def _blocks(image: np.ndarray, size: int) -> np.ndarray:
    H, W = image.shape[-2:]
    h, w = H // size, W // size
    return (
        image[..., : h * size, : w * size]
        .reshape(*image.shape[:-2], h, size, w, size)
        .mean(axis=(-3, -1))
    )


def fit_ring_radiance(
    ring: SegmentedRing,
    flats: Sequence[Any],
    /,
    *,
    heights_mm: Sequence[float],
    pixel_size_mm: Any,
    exposure_scales: Sequence[float] | None = None,
) -> tuple[SegmentedRing, float]:
    """Fit intensities φ_k, μ and β to flat-target captures; returns (ring, RMS relative).

    Parameters
    ----------
    ring : SegmentedRing
        The ring with its geometry calibrated.
    flats : sequence of array_like, each (K, H, W)
        The same flat matte target at each height.
    heights_mm : sequence of float
        The target's height above the base in each capture.
    pixel_size_mm : float or tuple of float
        ``(dx, dy)`` of the camera.
    exposure_scales : sequence of float, optional
        Each capture's exposure relative to the first (ones if None).
    """
    stacks = [check_image_stack(f, f"flats[{i}]", min_images=1)[0] for i, f in enumerate(flats)]
    if len(stacks) != len(heights_mm):
        raise InputError(
            f"`heights_mm` must give one height per flat capture ({len(stacks)}); "
            f"got {len(heights_mm)}."
        )
    scales = [1.0] * len(stacks) if exposure_scales is None else list(exposure_scales)
    if len(scales) != len(stacks):
        raise InputError(
            f"`exposure_scales` must give one scale per flat capture ({len(stacks)}); "
            f"got {len(scales)}."
        )
    px = _pixel_size(pixel_size_mm)
    K = ring.n_lights
    data, points = [], []
    for stack, z, scale in zip(stacks, heights_mm, scales, strict=True):
        if stack.shape[0] != K:
            raise InputError(f"a flat capture has {stack.shape[0]} images; the ring has {K}.")
        H, W = stack.shape[1:]
        size = max(1, min(H, W) // _FLAT_BLOCKS)
        means = _blocks(stack.astype(np.float64), size) / check_positive(scale, "exposure_scales")
        h, w = means.shape[1:]
        rows = (np.arange(h) + 0.5) * size - 0.5
        cols = (np.arange(w) + 0.5) * size - 0.5
        x, y = _rc_to_mm(rows[:, None], cols[None, :], (H, W), px)
        x, y = np.broadcast_to(x, (h, w)), np.broadcast_to(y, (h, w))
        points.append(np.stack([x.ravel(), y.ravel(), np.full(x.size, float(z))], axis=1))
        data.append(means.reshape(K, -1))
    if any(np.any(d <= 0) for d in data):
        raise CalibrationError("a flat capture is dark in places; light the whole target.")

    def model(p: np.ndarray) -> SegmentedRing:
        return replace(
            ring, intensities=(1.0, *p[: K - 1]), anisotropy=p[K - 1], radial_power=p[K]
        )

    def residual(p: np.ndarray) -> np.ndarray:
        emitters = model(p).emitter_set()
        return np.concatenate(
            [
                (p[K + 1] * light_vectors(emitters, P)[:, :, 2].T / d - 1.0).ravel()
                for d, P in zip(data, points, strict=True)
            ]
        )

    first = light_vectors(ring.emitter_set(), points[0])[:, :, 2].T
    albedo = float(np.median(data[0] / first))
    start = np.array([1.0] * (K - 1) + [ring.anisotropy, ring.radial_power, albedo])
    lower = np.array([1e-3] * (K - 1) + [0.0, -20.0, 0.0])
    upper = np.array([1e3] * (K - 1) + [20.0, 20.0, np.inf])
    fit = optimize.least_squares(residual, start, bounds=(lower, upper), x_scale="jac")
    return model(fit.x), float(np.sqrt(np.mean(fit.fun**2)))


def calibrate_segment_ring(
    spheres: Sequence[Any],
    flats: Sequence[Any],
    /,
    *,
    pixel_size_mm: Any,
    sphere_radius_mm: float,
    sphere_supports_mm: Sequence[float] | None = None,
    flat_heights_mm: Sequence[float],
    flat_exposure_scales: Sequence[float] | None = None,
    nominal: SegmentedRing | None = None,
    fit_tilt: bool = True,
) -> SegmentRingCalibration:
    """Calibrate a segmented ring light from chrome-sphere and flat-target captures.

    Parameters
    ----------
    spheres : sequence of array_like, each (K, H, W)
        The chrome sphere at M >= 2 places, one image per light each.
    flats : sequence of array_like, each (K, H, W)
        A flat matte target at one or more heights (two to separate falloff from
        angular profile).
    pixel_size_mm : float or tuple of float
        ``(dx, dy)`` of the camera on the base plane.
    sphere_radius_mm : float
        The sphere's radius.
    sphere_supports_mm : sequence of float, optional
        Height of the support under the sphere in each capture (zeros: on the base).
    flat_heights_mm : sequence of float
        The target's height in each flat capture.
    flat_exposure_scales : sequence of float, optional
        Each flat capture's exposure relative to the first.
    nominal : SegmentedRing, optional
        Where the fit starts (the data sheet's ring); the SL-120W at 100 mm if None.
    fit_tilt : bool
        Fit the LED plane's tilt (else keep the nominal one).

    Returns
    -------
    SegmentRingCalibration

    Raises
    ------
    InputError
        Malformed captures or options.
    CalibrationError
        A sphere capture without sphere or arcs (see :func:`sphere_arcs`), or a dark flat.

    Notes
    -----
    See the module notes: geometry by :func:`fit_ring_geometry`, radiance by
    :func:`fit_ring_radiance`.

    References
    ----------
    .. [1] Y. Quéau et al., "LED-based photometric stereo: modeling,
       calibration and numerical solution", J. Math. Imaging Vis. 60, 2018.
       https://doi.org/10.1007/s10851-017-0761-1
    """
    captures = list(spheres)
    supports = [0.0] * len(captures) if sphere_supports_mm is None else list(sphere_supports_mm)
    if len(supports) != len(captures):
        raise InputError(
            f"`sphere_supports_mm` must give one height per sphere capture ({len(captures)}); "
            f"got {len(supports)}."
        )
    arcs = []
    for i, (stack, support) in enumerate(zip(captures, supports, strict=True)):
        try:
            arcs.append(
                sphere_arcs(
                    stack,
                    pixel_size_mm=pixel_size_mm,
                    sphere_radius_mm=sphere_radius_mm,
                    support_mm=support,
                )
            )
        except CalibrationError as exc:
            raise CalibrationError(f"sphere capture {i}: {exc}") from exc
    K = len(arcs[0].points_mm) if arcs else 0
    start = nominal or SegmentedRing.nominal(n_segments=max(K, 3))
    ring, rms, count = fit_ring_geometry(arcs, start, fit_tilt=fit_tilt)
    ring, flat_rms = fit_ring_radiance(
        ring,
        flats,
        heights_mm=flat_heights_mm,
        pixel_size_mm=pixel_size_mm,
        exposure_scales=flat_exposure_scales,
    )
    centers = np.array([a.center_mm for a in arcs])
    return SegmentRingCalibration(ring, rms, count, flat_rms, centers)
