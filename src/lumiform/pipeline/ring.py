"""Colour ring-light scans: simulate, calibrate, reconstruct, write (issue 8 CLI).

The stages of ``lumiform simulate ring`` and ``lumiform reconstruct ring``
(the CLI only parses options). A ring scan folder (:mod:`lumiform.io.scan`)
holds three colour frames — ``part``, ``flat_target`` (a plate of known
height) and ``sphere`` (a sphere cap of known size), all centred on the
optical axis — and, in ``scan.toml``, the nominal ring design the
calibration starts from and the two targets' sizes. The reconstruction
always calibrates from the scan's own targets
(:func:`lumiform.calibrate.colorring.calibrate_ring`); nothing is read from
the simulator. ``modality = "color_sectors"`` scans (three coloured lights,
:mod:`lumiform.colorring.sectors`) hold ``part`` and ``sphere``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from lumiform import io as lio
from lumiform._checks import check_choice
from lumiform.calibrate.colorring import calibrate_ring, calibrate_sectors
from lumiform.colorring.calibration import RingCalibration
from lumiform.colorring.model import ColorRingRig
from lumiform.colorring.reconstruct import SOLVERS, reconstruct_ring
from lumiform.colorring.sectors import reconstruct_sectors
from lumiform.errors import CalibrationError, InputError
from lumiform.pipeline.calibration import calibration_hashes, missing_calibration, rig_calibration
from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.colorring import (
    BAYER_CROSSTALK,
    ColorRingLight,
    render_color_ring,
    render_color_sectors,
    ring_part,
)
from lumiform.sim.parts import SphereCap
from lumiform.types import HeightMap, Scan

__all__ = [
    "MODES",
    "SIM_RIG",
    "calibrate_from_targets",
    "reconstruct_ring_scan",
    "ring_calibration_from_meta",
    "simulate_ring_scan",
    "write_ring_reconstruction",
]

#: Scan kinds: the seed's concentric rings, or three coloured lights.
MODES = ("ring", "sectors")
#: The simulated rig as built: close to, not equal to, the nominal design
#: (:class:`ColorRingRig` defaults) the calibration starts from.
SIM_RIG = ColorRingRig(
    ring_radius_mm=(21.0, 34.0, 51.5), ring_height_mm=(58.0, 36.5, 14.0), gains=(0.7, 0.6, 0.75)
)
_FIELD_MM = (24.0, 18.0)  # the seed's field of view
_PLATE_MM = 2.0
_SPHERE = SphereCap(8.0, 6.0)


def simulate_ring_scan(
    part: str,
    /,
    *,
    mode: str = "ring",
    shape: tuple[int, int] = (240, 320),
    crosstalk: str = "bayer",
    seed: int = 0,
) -> Scan:
    """Simulate a ring (or sector) scan of a part at the seed's 24 × 18 mm field.

    Parameters
    ----------
    part : str
        A seed sample (``seed-convex``, ``seed-concave``, ``seed-angular``,
        ``seed-convex-concave``, ``sim-slot``) or a library part.
    mode : {"ring", "sectors"}
        Concentric RGB rings (seed 000) or three coloured lights.
    shape : tuple of int
        ``(H, W)``; the pixel size is the field divided by it.
    crosstalk : {"bayer", "3ccd"}
        Channel mixing of the simulated camera.
    seed : int
        Noise seed.

    Returns
    -------
    Scan
        16-bit frames; ``meta`` records the nominal design, targets, camera
        and the part's true size.

    Examples
    --------
    >>> scan = simulate_ring_scan("seed-convex", shape=(24, 32))
    >>> sorted(scan.frames), scan.frames["part"].shape
    (['flat_target', 'part', 'sphere'], (1, 24, 32, 3))
    """
    check_choice(mode, MODES, "mode")
    check_choice(crosstalk, ("bayer", "3ccd"), "crosstalk")
    obj = ring_part(part)
    H, W = (int(v) for v in shape)
    if H < 8 or W < 8:
        raise InputError(f"`shape` must be at least 8 x 8 pixels; got {shape!r}.")
    px = (_FIELD_MM[0] / W, _FIELD_MM[1] / H)
    cam = OrthographicCamera(W, H, px, bit_depth=16)
    mix = BAYER_CROSSTALK if crosstalk == "bayer" else None
    kw: dict[str, Any] = dict(shape=(H, W), pixel_size_mm=px, crosstalk=mix, camera=cam)
    frames: dict[str, np.ndarray] = {}
    if mode == "ring":
        light = ColorRingLight(rig=SIM_RIG)
        frames["part"] = render_color_ring(obj, light=light, seed=seed, **kw)[0][None]
        frames["flat_target"] = render_color_ring("plate", light=light, seed=seed + 1, **kw)[0][
            None
        ]
        frames["sphere"] = render_color_ring(_SPHERE, light=light, seed=seed + 2, **kw)[0][None]
    else:
        powers = (0.85, 0.7, 0.9)
        frames["part"] = render_color_sectors(obj, powers=powers, seed=seed, **kw)[0][None]
        frames["sphere"] = render_color_sectors(_SPHERE, powers=powers, seed=seed + 2, **kw)[0][
            None
        ]
    nominal = ColorRingRig()
    w, ln, h = obj.size_mm
    meta: dict[str, Any] = {
        "modality": "color_ring" if mode == "ring" else "color_sectors",
        "camera": {"pixel_size_mm": list(px), "bit_depth": 16, "crosstalk": crosstalk},
        "lights": {
            "ring_radius_mm": list(nominal.ring_radius_mm),
            "ring_height_mm": list(nominal.ring_height_mm),
            "camera_height_mm": nominal.camera_height_mm,
            "beam_exponent": nominal.beam_exponent,
            "lobe_exponent": nominal.lobe_exponent,
        },
        "targets": {
            "plate_height_mm": _PLATE_MM,
            "sphere_radius_mm": _SPHERE.radius_mm,
            "sphere_height_mm": _SPHERE.height_mm,
        },
        "part": {"name": part, "width_mm": w, "length_mm": ln, "height_mm": h},
        "simulated": True,
        "seed": seed,
    }
    return Scan(frames, meta)


def _frame(scan: Scan, role: str, what: str) -> np.ndarray:
    if role not in scan.frames:
        raise CalibrationError(
            f"the scan has no '{role}' image ({what}), so the lights cannot be calibrated: "
            f"capture it under the same lights and add it to the scan (roles found: "
            f"{sorted(scan.frames)})."
        )
    stack = np.asarray(scan.frames[role])
    if stack.ndim != 4 or stack.shape[-1] != 3:
        raise InputError(
            f"the scan's '{role}' images must be colour (K, H, W, 3); got {stack.shape}. "
            "A gray image cannot be used: the method needs the three colours."
        )
    full = 255.0 if stack.dtype == np.uint8 else 65535.0
    bits = scan.meta.get("camera", {}).get("bit_depth")
    if isinstance(bits, int) and stack.dtype == np.uint16 and 8 < bits <= 16:
        full = float(2**bits - 1)
    return stack[0].astype(np.float64) / full


def ring_calibration_from_meta(table: Any, /) -> RingCalibration:
    """A :class:`RingCalibration` from a ``[rig_calibration.ring]`` (or rig file) table.

    Raises
    ------
    CalibrationError
        A key is missing (calibrate the ring again).
    """
    try:

        def three(values: Any) -> tuple[float, float, float]:
            a, b, c = (float(v) for v in values)
            return (a, b, c)

        rig = ColorRingRig(
            ring_radius_mm=three(table["ring_radius_mm"]),
            ring_height_mm=three(table["ring_height_mm"]),
            camera_height_mm=float(table["camera_height_mm"]),
            beam_exponent=float(table.get("beam_exponent", 1.0)),
            lobe_exponent=float(table.get("lobe_exponent", 1.0)),
            gains=three(table["gains"]),
            crosstalk=(
                three(table["crosstalk"][0]),
                three(table["crosstalk"][1]),
                three(table["crosstalk"][2]),
            ),
        )
        incident = three(
            np.degrees(np.arctan2(h, r))
            for r, h in zip(rig.ring_radius_mm, rig.ring_height_mm, strict=True)
        )
        return RingCalibration(
            rig=rig,
            pixel_size_mm=(float(table["pixel_size_mm"][0]), float(table["pixel_size_mm"][1])),
            shape=(int(table["shape_px"][0]), int(table["shape_px"][1])),
            incident_deg=(incident[0], incident[1], incident[2]),
            residual_rms=float(table["residual_rms"]),
            n_pixels=int(table.get("n_pixels", 0)),
        )
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise CalibrationError(
            f"the ring calibration lacks or misstates {err}: run `lumiform calibrate ring "
            "RING_SCAN --rig rig.toml` again."
        ) from None


def reconstruct_ring_scan(
    scan: Scan,
    /,
    *,
    solver: str = "fast",
    passes: int = 3,
    integration: str = "auto",
    sense: str | None = None,
) -> tuple[HeightMap, dict[str, Any]]:
    """Calibrate from the scan's targets and reconstruct its part.

    Parameters
    ----------
    scan : Scan
        A ``color_ring`` or ``color_sectors`` scan (see the module notes).
    solver : {"fast", "pixel", "region"}
        For ``color_ring`` scans (:func:`lumiform.colorring.reconstruct.reconstruct_ring`).
    passes : int
        Table passes of the fast solver.
    integration : {"auto", "poisson", "eikonal", "polar"}
        Height from tilt for ``color_ring`` scans
        (:func:`lumiform.colorring.reconstruct.reconstruct_ring`): ``"auto"``
        chooses the candidate whose rendered image fits best.
    sense : {"convex", "concave"}, optional
        For ``integration="eikonal"`` only.

    Returns
    -------
    heightmap : HeightMap
        Height in mm above the base, NaN where invalid.
    info : dict
        Calibration results, timings, the measured and true extreme height.

    Raises
    ------
    CalibrationError
        A calibration target is missing, or no pixel size.
    InputError
        Another modality, gray frames, a saturated channel.
    """
    check_choice(solver, SOLVERS, "solver")
    if scan.modality not in ("color_ring", "color_sectors"):
        raise InputError(
            f"`scan` is a {scan.modality!r} scan; `reconstruct ring` needs a 'color_ring' or "
            "'color_sectors' scan (lumiform simulate ring)."
        )
    px = scan.pixel_size_mm
    if px is None:
        raise missing_calibration(
            scan, "reference_plane", also=" and scan.toml [camera] has no pixel_size_mm"
        )
    image = _frame(scan, "part", "the part")
    info: dict[str, Any] = {"modality": scan.modality}
    if scan.modality == "color_sectors":
        sphere = _target_sphere(scan)
        ball = _frame(scan, "sphere", "a sphere of known size")
        scal = calibrate_sectors(ball, sphere=sphere, pixel_size_mm=px)
        z = reconstruct_sectors(image, calibration=scal, pixel_size_mm=px)
        info.update(
            {"method": "sectors", "matrix": scal.matrix.tolist(), "residual": scal.residual_rms}
        )
    else:
        stored = rig_calibration(scan, "ring")
        if stored is not None:
            cal = ring_calibration_from_meta(stored)
            info["calibration_from"] = "rig_calibration.ring"
        elif "flat_target" not in scan.frames and "sphere" not in scan.frames:
            raise missing_calibration(
                scan, "ring", also=" and the scan holds no flat_target and sphere images"
            )
        else:
            cal = calibrate_from_targets(scan, px)
            info["calibration_from"] = "scan targets"
        info["calibration_hashes"] = calibration_hashes(scan)
        rec = reconstruct_ring(
            image,
            calibration=cal,
            pixel_size_mm=px,
            solver=solver,
            passes=passes,
            integration=integration,
            sense=sense,
        )
        z = rec.height_mm
        info.update(
            {
                "method": f"ring/{solver}/{rec.integration}",
                "integration_misfit": dict(rec.integration_misfit),
                "gains_used": list(rec.gains),
                "base_offset_mm": rec.base_offset_mm,
                "calibration_noise": cal.noise_rms,
                "calibration_excess": cal.excess_rms,
                "calibration_ok": cal.ok,
                "calibration_warning": cal.warning,
                "ring_radius_mm": list(cal.rig.ring_radius_mm),
                "ring_height_mm": list(cal.rig.ring_height_mm),
                "incident_deg": list(cal.incident_deg),
                "gains": list(cal.rig.gains),
                "crosstalk": [list(r) for r in cal.rig.crosstalk],
                "calibration_residual": cal.residual_rms,
                "solve_s": rec.solve_s,
                "total_s": rec.total_s,
                "valid_fraction": float(rec.valid[rec.footprint].mean())
                if rec.footprint.any()
                else 0.0,
            }
        )
    part = dict(scan.meta.get("part", {}))
    true_h = part.get("height_mm")
    finite = z[np.isfinite(z)]
    measured = float(finite.min() if (true_h is not None and true_h < 0) else finite.max())
    info["extreme_height_mm"] = measured
    if true_h is not None:
        info["true_height_mm"] = float(true_h)
        info["error_pct"] = 100.0 * (measured - float(true_h)) / abs(float(true_h))
    return HeightMap(z, px, {k: v for k, v in info.items() if isinstance(v, str)}), info


def _target_sphere(scan: Scan) -> SphereCap:
    targets = dict(scan.meta.get("targets", {}))
    try:
        return SphereCap(float(targets["sphere_radius_mm"]), float(targets["sphere_height_mm"]))
    except KeyError:
        raise CalibrationError(
            "scan.toml has no [targets] sphere_radius_mm / sphere_height_mm: the size of the "
            "calibration sphere must be known."
        ) from None


def calibrate_from_targets(scan: Scan, px: tuple[float, float], /) -> RingCalibration:
    """Calibrate the ring from a scan's own flat target and sphere (seed 000's calibration).

    What ``lumiform calibrate ring RING_SCAN --rig rig.toml`` stores and what a
    ring scan without a rig calibration is reconstructed with.
    """
    targets = dict(scan.meta.get("targets", {}))
    sphere = _target_sphere(scan)
    plate = _frame(scan, "flat_target", "a flat plate of known height")
    ball = _frame(scan, "sphere", "a sphere of known size")
    lights = dict(scan.meta.get("lights", {}))
    try:
        nominal = ColorRingRig(
            ring_radius_mm=tuple(lights["ring_radius_mm"]),
            ring_height_mm=tuple(lights["ring_height_mm"]),
            camera_height_mm=float(lights["camera_height_mm"]),
            beam_exponent=float(lights.get("beam_exponent", 1.0)),
            lobe_exponent=float(lights.get("lobe_exponent", 1.0)),
        )
    except KeyError as err:
        raise CalibrationError(
            f"scan.toml [lights] lacks {err.args[0]!r}: the nominal ring design "
            "(ring_radius_mm, ring_height_mm, camera_height_mm) is needed to start the "
            "calibration."
        ) from None
    return calibrate_ring(
        plate,
        ball,
        nominal=nominal,
        pixel_size_mm=px,
        plate_height_mm=float(targets.get("plate_height_mm", 0.0)),
        sphere=sphere,
    )


def write_ring_reconstruction(
    out: str | Path, heightmap: HeightMap, info: dict[str, Any], *, overwrite: bool = False
) -> Path:
    """Write ``height.tiff``, ``height.png`` and ``results.json`` atomically."""
    target = Path(out)
    with lio.atomic_folder(target, overwrite=overwrite) as tmp:
        lio.write_heightmap_tiff(tmp / "height.tiff", heightmap)
        lio.write_height_preview(tmp / "height.png", heightmap, robust=False)
        lio.atomic_write_bytes(tmp / "results.json", (json.dumps(info, indent=2) + "\n").encode())
    return target
