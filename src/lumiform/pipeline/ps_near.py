"""Near-light photometric stereo of a scan: calibrate the ring from the scan's captures, solve.

What :func:`lumiform.pipeline.ps.reconstruct_ps` runs for a scan taken under
a near ring light. The lights are calibrated from the calibration captures in
the scan itself (never from a simulator's truth):

* a **segmented ring** (``[lights] kind = "segmented_ring"``) with the chrome
  sphere at two or more places (roles ``chrome_sphere``, ``chrome_sphere_1``,
  …) and a flat target (``flat_target``, ``flat_target_1``, …) →
  :func:`lumiform.calibrate.calibrate_segment_ring`, each segment an extended
  arc of emitters;
* otherwise, two or more sphere captures → point LEDs
  (:func:`lumiform.calibrate.calibrate_point_lights`, intensities from a
  ``flat_target`` if there is one).

``[calibration.chrome_sphere] support_mm`` gives the height of what the sphere
rests on in each capture (by role; 0 if absent), ``[calibration.flat_target]
height_mm`` and ``exposure_scale`` the flat target's height and relative
exposure in each capture.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform import calibrate
from lumiform.errors import CalibrationError
from lumiform.photometric import nearlight
from lumiform.photometric.lightmodel import PointLights, SegmentedRing
from lumiform.types import Scan

__all__ = [
    "NearLights",
    "calibrate_near_lights",
    "capture_roles",
    "has_near_calibration",
    "solve_near_scan",
]


@dataclass(frozen=True)
class NearLights:
    """The calibrated near lights of a scan.

    Attributes
    ----------
    model : SegmentedRing or PointLights
        What :func:`lumiform.photometric.nearlight.solve_near` is given.
    source : str
        ``"segmented_ring"`` or ``"point_lights"``.
    directions : numpy.ndarray, shape (K, 3)
        Unit directions from the field centre on the base to each light (to
        each segment's centroid): a summary, not what the solver uses.
    meta : dict
        The calibration as plain values (for ``results.json``).
    """

    model: SegmentedRing | PointLights
    source: str
    directions: np.ndarray
    meta: dict[str, Any]


def capture_roles(scan: Scan, stem: str) -> list[str]:
    """``stem``, ``stem_1``, ``stem_2``, … present in the scan, in that order."""
    found = [r for r in scan.frames if r == stem or r.startswith(f"{stem}_")]
    return sorted(found, key=lambda r: (r != stem, int(r.rsplit("_", 1)[1]) if r != stem else 0))


def has_near_calibration(scan: Scan) -> bool:
    """The scan holds what near-light calibration needs: the sphere at 2+ places."""
    return len(capture_roles(scan, "chrome_sphere")) >= 2


def _by_role(table: Any, roles: list[str], default: float, what: str) -> list[float]:
    if table is None:
        return [default] * len(roles)
    if not isinstance(table, Mapping):
        raise CalibrationError(
            f"scan.toml [calibration] {what} must be a table of numbers by role; got {table!r}."
        )
    return [float(table.get(r, default)) for r in roles]


def _nominal_ring(lights: Mapping[str, Any], n_lights: int) -> SegmentedRing:
    return SegmentedRing.nominal(
        inner_diameter_mm=float(lights.get("inner_diameter_mm", 120.0)),
        outer_diameter_mm=float(lights.get("outer_diameter_mm", 172.0)),
        working_distance_mm=float(lights.get("working_distance_mm", 100.0)),
        n_segments=int(lights.get("n_segments", n_lights)),
    )


def calibrate_near_lights(
    scan: Scan, pixel_size_mm: tuple[float, float], progress: Callable[[str], None]
) -> NearLights:
    """Calibrate the scan's near lights from its own captures (see the module notes).

    Raises
    ------
    CalibrationError
        Fewer than two sphere captures, no sphere radius, or a capture that
        cannot be calibrated.
    """
    spheres = capture_roles(scan, "chrome_sphere")
    if len(spheres) < 2:
        raise CalibrationError(
            "near-light reconstruction needs the chrome sphere captured at two or more "
            "positions (roles chrome_sphere, chrome_sphere_1, …); the scan has "
            f"{spheres or 'none'}. Capture the sphere at several places in the field, or "
            "reconstruct with distant lights."
        )
    calib = scan.meta.get("calibration", {})
    sphere_meta = calib.get("chrome_sphere", {})
    radius = sphere_meta.get("radius_mm")
    if radius is None:
        raise CalibrationError(
            "scan.toml has no [calibration.chrome_sphere] radius_mm: the near-light calibration "
            "needs the sphere's radius in mm."
        )
    lights = scan.meta.get("lights", {})
    flats = capture_roles(scan, "flat_target")
    K = int(scan.images.shape[0])
    if lights.get("kind") == "segmented_ring" and flats:
        flat_meta = calib.get("flat_target", {})
        supports = _by_role(
            sphere_meta.get("support_mm"), spheres, 0.0, "chrome_sphere.support_mm"
        )
        heights = _by_role(flat_meta.get("height_mm"), flats, 0.0, "flat_target.height_mm")
        scales = _by_role(
            flat_meta.get("exposure_scale"), flats, 1.0, "flat_target.exposure_scale"
        )
        progress(
            f"calibrating the ring from {len(spheres)} chrome-sphere and {len(flats)} "
            "flat-target captures"
        )
        cal = calibrate.calibrate_segment_ring(
            [scan.frames[r] for r in spheres],
            [scan.frames[r] for r in flats],
            pixel_size_mm=pixel_size_mm,
            sphere_radius_mm=float(radius),
            sphere_supports_mm=supports,
            flat_heights_mm=heights,
            flat_exposure_scales=scales,
            nominal=_nominal_ring(lights, K),
        )
        ring = cal.ring
        centroids = np.stack(
            [
                (pos * w[:, None]).sum(axis=0) / w.sum()
                for pos, w in zip(
                    ring.emitter_set().positions_mm, ring.emitter_set().weights, strict=True
                )
            ]
        )
        meta = {
            "model": ring.to_dict(),
            "edge_rms_mm": cal.edge_rms_mm,
            "edge_points": cal.edge_points,
            "flat_rms": cal.flat_rms,
            "sphere_centers_mm": cal.sphere_centers_mm.tolist(),
        }
        directions = centroids / np.linalg.norm(centroids, axis=1, keepdims=True)
        return NearLights(ring, "segmented_ring", directions, meta)
    # point lights are triangulated from spheres resting on the base
    supports = _by_role(sphere_meta.get("support_mm"), spheres, 0.0, "chrome_sphere.support_mm")
    on_base = [r for r, s in zip(spheres, supports, strict=True) if s == 0.0]
    if len(on_base) < 2:
        raise CalibrationError(
            "point-light calibration needs the chrome sphere on the base at two or more "
            f"places; the scan has {on_base or 'none'} (the others rest on spacers)."
        )
    progress(f"calibrating point lights from {len(on_base)} chrome-sphere captures")
    positions = calibrate.light_positions_from_chrome_spheres(
        [scan.frames[r] for r in on_base],
        pixel_size_mm=pixel_size_mm,
        sphere_radius_mm=float(radius),
    )
    intensities = None
    if "flat_target" in scan.frames:
        progress("light intensities from the flat target")
        intensities = calibrate.light_intensities_from_flat(
            scan.frames["flat_target"], positions, pixel_size_mm=pixel_size_mm
        )
    meta = {"light_positions_mm": positions.tolist()}
    if intensities is not None:
        meta["light_intensities"] = intensities.tolist()
    directions = positions / np.linalg.norm(positions, axis=1, keepdims=True)
    return NearLights(PointLights(positions, intensities), "point_lights", directions, meta)


def solve_near_scan(
    scan: Scan,
    pixel_size_mm: tuple[float, float],
    *,
    integration: str,
    progress: Callable[[str], None],
) -> tuple[nearlight.NearLightResult, NearLights]:
    """Calibrate the scan's near lights and solve near-light photometric stereo."""
    lights = calibrate_near_lights(scan, pixel_size_mm, progress)
    progress(f"solving near-light photometric stereo ({integration})")
    result = nearlight.solve_near(
        scan.images, lights.model, pixel_size_mm=pixel_size_mm, integration=integration
    )
    return result, lights
