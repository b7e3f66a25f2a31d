"""Photometric stereo, chained: scan → light directions → normals → height map.

Light directions come from the scan's chrome-sphere frame (or the directions
recorded in ``scan.toml``), the normals from :func:`lumiform.photometric.solve`
(or the near-light solver), the heights from
:func:`lumiform.integrate.integrate_normals`; the base plane is levelled and a
Z scale applied from a known height when asked. Options that change a result
are recorded in the height map's ``meta`` so the result says how it was made.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lumiform import calibrate, integrate, measure, photometric
from lumiform import io as lio
from lumiform._checks import check_choice
from lumiform.errors import CalibrationError, InputError
from lumiform.measure import PartDimensions, Plane
from lumiform.photometric import nearlight
from lumiform.pipeline.calibration import calibration_hashes, missing_calibration, rig_calibration
from lumiform.types import HeightMap, PhotometricResult, Scan

__all__ = [
    "PsReconstruction",
    "light_directions",
    "measurement_table",
    "reconstruct_ps",
    "write_reconstruction",
]

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    return None


@dataclass(frozen=True)
class PsReconstruction:
    """A photometric-stereo reconstruction of one scan.

    Attributes
    ----------
    heightmap : HeightMap
        Leveled height map in mm (base plane at 0); ``meta`` records how.
    photometric : PhotometricResult
        Normals, albedo and residual.
    light_dirs : numpy.ndarray, shape (K, 3)
        The light directions used.
    light_source : str
        Where they came from: ``"chrome_sphere"`` or ``"scan.toml"``.
    plane : Plane or None
        The base plane removed by leveling (None when leveling was off).
    light_positions_mm : numpy.ndarray or None, shape (K, 3)
        Calibrated point-light positions (near-light reconstruction only).
    """

    heightmap: HeightMap
    photometric: PhotometricResult
    light_dirs: np.ndarray
    light_source: str
    plane: Plane | None
    light_positions_mm: np.ndarray | None = None


def light_directions(scan: Scan) -> tuple[np.ndarray, str]:
    """Light directions for a photometric-stereo scan, and where they came from.

    In this order: the rig calibration the scan was captured with
    (``[rig_calibration.lights]``, from ``lumiform calibrate lights --rig``),
    a chrome-sphere capture in the scan (role ``"chrome_sphere"``, calibrated
    as in seed §5.3), or directions stored in ``scan.toml`` (``[lights]
    directions``).

    Raises
    ------
    CalibrationError
        None is present (the message names the command that calibrates them).
    """
    cal = rig_calibration(scan, "lights")
    if cal is not None and "directions" in cal:
        return photometric.check_light_geometry(cal["directions"]), "rig_calibration.lights"
    if "chrome_sphere" in scan.frames:
        return calibrate.lights_from_chrome_sphere(scan.frames["chrome_sphere"]), "chrome_sphere"
    stored = scan.meta.get("lights", {}).get("directions")
    if stored is not None:
        return photometric.check_light_geometry(stored), "scan.toml"
    raise missing_calibration(
        scan,
        "lights",
        also=", it holds no chrome sphere images (role 'chrome_sphere') and scan.toml has no "
        "[lights] directions",
    )


def reconstruct_ps(
    scan: Scan,
    /,
    *,
    method: str = "ls",
    integration: str = "dct",
    pixel_size_mm: tuple[float, float] | None = None,
    known_height_mm: float | None = None,
    level: bool = True,
    near_light: bool = False,
    light_dirs: Any = None,
    progress: Progress = _quiet,
) -> PsReconstruction:
    """Reconstruct a photometric-stereo scan into a leveled metric height map.

    The pixel size, the light directions and the Z scale come from the rig
    calibration the scan carries (``[rig_calibration]``, copied by ``lumiform
    capture --rig``); an explicit `pixel_size_mm`, `light_dirs` or
    `known_height_mm` overrides it and is recorded in ``meta["overrides"]``.

    Parameters
    ----------
    scan : Scan
        Part images (K >= 3) and, for calibration, chrome-sphere images or stored
        light directions.
    method : str
        Photometric-stereo solver of :func:`lumiform.photometric.solve`
        (``"ls"``, ``"robust"``, ``"trimmed"``).
    integration : str
        Normal-integration method of :func:`lumiform.integrate.integrate_normals`.
    pixel_size_mm : tuple of float, optional
        Overrides the scan's ``camera.pixel_size_mm`` (and its calibration).
    known_height_mm : float, optional
        Height of the part, if known: heights are then scaled so the part's top
        is at this height (seed §5.4.2, for a rig whose Z scale is not known);
        overrides the calibrated ``z_scale``.
    level : bool
        Subtract the base plane fitted on the image border.
    near_light : bool
        Model the lights as calibrated point sources with inverse-square
        falloff (:func:`lumiform.photometric.nearlight.solve_near`, Quéau et al. 2018)
        instead of distant lights. Needs chrome-sphere captures at two or more
        positions (roles ``chrome_sphere``, ``chrome_sphere_1``, …) and uses a
        ``flat_target`` capture for the light intensities when there is one.
    light_dirs : array_like, shape (K, 3), optional
        Light directions to use instead of the scan's calibration.
    progress : callable, optional
        Called with a short message before each stage.

    Returns
    -------
    PsReconstruction

    Raises
    ------
    CalibrationError
        No light calibration, or no pixel size (naming the ``lumiform calibrate``
        command that makes it).
    InputError
        Bad images (see :func:`lumiform.photometric.solve`).
    """
    if scan.modality not in ("", "photometric_stereo"):
        raise InputError(
            f"`scan` is a {scan.modality!r} scan; this reconstruction needs a "
            "'photometric_stereo' scan."
        )
    overrides: dict[str, Any] = {}
    given = scan.pixel_size_mm
    if pixel_size_mm is not None:
        given = (float(pixel_size_mm[0]), float(pixel_size_mm[1]))
        overrides["pixel_size_mm"] = list(given)
    if given is None:
        raise missing_calibration(
            scan, "reference_plane", also=" and scan.toml [camera] has no pixel_size_mm"
        )
    size: tuple[float, float] = given
    check_choice(method, photometric.METHODS, "method")
    check_choice(integration, integrate.METHODS, "integration")
    ref = rig_calibration(scan, "reference_plane")
    z_scale = 1.0 if ref is None else float(ref.get("z_scale", 1.0))
    if known_height_mm is not None:
        overrides["known_height_mm"] = float(known_height_mm)
    if near_light:
        return _reconstruct_near(scan, size, integration, level, known_height_mm, progress)
    if light_dirs is not None:
        dirs, source = photometric.check_light_geometry(light_dirs), "option"
        overrides["light_dirs"] = dirs.tolist()
    else:
        progress("reading the light calibration")
        dirs, source = light_directions(scan)
    progress(f"solving photometric stereo ({method})")
    result = photometric.solve(scan.images, dirs, method=method)
    progress(f"integrating normals ({integration})")
    z = integrate.integrate_normals(
        result.normals, mask=result.valid, method=integration, spacing=size
    )
    meta: dict[str, Any] = {
        "modality": "photometric_stereo",
        "photometric_method": result.method,
        "integration": integration,
        "lights_from": source,
        "light_dirs": dirs.tolist(),
        "calibration": {
            "pixel_size_from": "option"
            if "pixel_size_mm" in overrides
            else str(scan.meta.get("camera", {}).get("pixel_size_from", "scan.toml")),
            "lights_from": source,
            "z_scale": z_scale,
            "hashes": calibration_hashes(scan),
        },
    }
    if overrides:
        meta["overrides"] = overrides
    heightmap, plane = _finish(HeightMap(z, size, meta), level, known_height_mm, progress)
    if known_height_mm is None and z_scale != 1.0:
        heightmap = heightmap.with_z(heightmap.z_mm * z_scale, z_scale=z_scale)
    return PsReconstruction(heightmap, result, dirs, source, plane)


def _finish(
    heightmap: HeightMap, level: bool, known_height_mm: float | None, progress: Progress
) -> tuple[HeightMap, Plane | None]:
    """Level the base plane and apply a Z scale from a known height, as asked."""
    plane = None
    if level:
        progress("leveling the base plane")
        heightmap, plane = measure.level_plane(heightmap)
    if known_height_mm is not None:
        top = float(np.nanmax(heightmap.z_mm))
        scale = measure.z_scale_from_reference(top, known_height_mm)
        heightmap = heightmap.with_z(heightmap.z_mm * scale, z_scale=scale)
    return heightmap, plane


def _reconstruct_near(
    scan: Scan,
    size: tuple[float, float],
    integration: str,
    level: bool,
    known_height_mm: float | None,
    progress: Progress,
) -> PsReconstruction:
    """Near-light branch of :func:`reconstruct_ps`."""
    roles = sorted(
        r for r in scan.frames if r == "chrome_sphere" or r.startswith("chrome_sphere_")
    )
    if len(roles) < 2:
        raise CalibrationError(
            "near-light reconstruction needs the chrome sphere captured at two or more "
            "positions (roles chrome_sphere, chrome_sphere_1, …); the scan has "
            f"{roles or 'none'}. "
            "Capture the sphere at several places in the field, or reconstruct without "
            "--near-light."
        )
    radius = scan.meta.get("calibration", {}).get("chrome_sphere", {}).get("radius_mm")
    if radius is None:
        raise CalibrationError(
            "scan.toml has no [calibration.chrome_sphere] radius_mm: the near-light calibration "
            "needs the sphere's radius in mm."
        )
    progress(f"calibrating point lights from {len(roles)} chrome-sphere captures")
    positions = calibrate.light_positions_from_chrome_spheres(
        [scan.frames[r] for r in roles], pixel_size_mm=size, sphere_radius_mm=float(radius)
    )
    intensities = None
    if "flat_target" in scan.frames:
        progress("light intensities from the flat target")
        intensities = calibrate.light_intensities_from_flat(
            scan.frames["flat_target"], positions, pixel_size_mm=size
        )
    progress(f"solving near-light photometric stereo ({integration})")
    res = nearlight.solve_near(
        scan.images,
        positions,
        pixel_size_mm=size,
        light_intensities=intensities,
        integration=integration,
    )
    result = PhotometricResult(
        normals=res.normals,
        albedo=res.albedo,
        residual=res.residual,
        valid=res.valid,
        method="near-light",
    )
    meta: dict[str, Any] = {
        "modality": "photometric_stereo",
        "photometric_method": "near-light",
        "integration": integration,
        "lights_from": "chrome_spheres",
        "light_positions_mm": positions.tolist(),
        "near_light_iterations": res.iterations,
        "near_light_converged": res.converged,
    }
    if intensities is not None:
        meta["light_intensities"] = intensities.tolist()
    heightmap, plane = _finish(
        HeightMap(res.height_mm, size, meta), level, known_height_mm, progress
    )
    dirs = positions / np.linalg.norm(positions, axis=1, keepdims=True)
    return PsReconstruction(heightmap, result, dirs, "chrome_spheres", plane, positions)


def measurement_table(
    dimensions: PartDimensions, part: dict[str, Any] | None
) -> dict[str, dict[str, float | None]]:
    """Width, length and height with the true values and error % (seed Eq. 34) when known."""
    table: dict[str, dict[str, float | None]] = {}
    for name in ("width", "length", "height"):
        measured = float(getattr(dimensions, f"{name}_mm"))
        true = None if part is None else part.get(f"{name}_mm")
        table[name] = {
            "measured_mm": measured,
            "true_mm": None if true is None else float(true),
            "error_pct": None if true is None else measure.error_pct(measured, float(true)),
        }
    return table


def write_reconstruction(
    out: str | Path,
    reconstruction: PsReconstruction,
    table: dict[str, dict[str, float | None]],
    *,
    overwrite: bool = False,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a reconstruction folder atomically.

    Contents: ``height.tiff`` (32-bit float, mm, NaN invalid, pixel size kept),
    ``results.json`` (``{"measurements": {...}}`` plus provenance), and PNG
    previews ``height.png``, ``normals.png``, ``albedo.png``.
    """
    target = Path(out)
    hm = reconstruction.heightmap
    results = {
        "measurements": table,
        "pixel_size_mm": list(hm.pixel_size_mm),
        "reconstruction": dict(hm.meta),
        **(extra or {}),
    }
    with lio.atomic_folder(target, overwrite=overwrite) as tmp:
        lio.write_heightmap_tiff(tmp / "height.tiff", hm)
        lio.write_height_preview(tmp / "height.png", hm, robust=False)
        lio.write_normals_preview(tmp / "normals.png", reconstruction.photometric.normals)
        lio.write_gray_preview(tmp / "albedo.png", reconstruction.photometric.albedo)
        lio.atomic_write_bytes(
            tmp / "results.json", (json.dumps(results, indent=2) + "\n").encode()
        )
    return target
