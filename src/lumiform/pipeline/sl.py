"""Structured-light stages: pattern files, simulated scans, reconstruction, outputs.

The command-line program's ``sl patterns``, ``simulate sl`` and ``reconstruct sl``
call these functions (the photometric-stereo chain is :mod:`lumiform.pipeline`).

Scan folder (``lumiform.io.scan``): the captures are role ``part``, one frame per
pattern in the pattern set's order; ``scan.toml`` holds ``modality =
"structured_light"``, ``[camera]`` and ``[structured]`` with the pattern set's
parameters (from which the decoder rebuilds it, and checks the recorded
``roles``) and ``[structured.model]``, the calibrated seed model (``L_mm``,
``t_mm``, ``d_mm`` and the pixel maps of
:class:`~lumiform.structured.ReferencePlaneModel`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lumiform import io as lio
from lumiform import structured
from lumiform.errors import CalibrationError, InputError
from lumiform.pipeline.calibration import calibration_hashes, missing_calibration, rig_calibration
from lumiform.structured import DecodeResult, PatternSet, ReferencePlaneModel
from lumiform.types import HeightMap, Scan

__all__ = [
    "PATTERNS_TOML",
    "SlReconstruction",
    "pattern_meta",
    "patterns_from_meta",
    "reconstruct_sl",
    "simulate_sl_scan",
    "write_pattern_folder",
    "write_sl_reconstruction",
]

PATTERNS_TOML = "patterns.toml"
_MODEL_KEYS = (
    "L_mm",
    "t_mm",
    "d_mm",
    "proj_origin_px",
    "proj_pitch_mm",
    "cam_origin_px",
    "cam_pitch_mm",
)


def pattern_meta(ps: PatternSet) -> dict[str, Any]:
    """Everything :func:`patterns_from_meta` needs to rebuild `ps` (TOML-ready)."""
    height, width = ps.shape
    meta: dict[str, Any] = {
        "scheme": ps.scheme,
        "axis": ps.axis,
        "width": width,
        "height": height,
        "roles": list(ps.roles),
    }
    if ps.scheme == "seed":
        meta.update(bits=ps.bits[0], stripe_px=ps.stripe_px)
    elif ps.scheme == "gray":
        meta.update(bits=list(ps.bits), white_black="white" in ps.roles)
    elif ps.scheme == "phase":
        meta.update(periods_px=list(ps.period_px), steps=ps.steps)
    return meta


def patterns_from_meta(meta: Mapping[str, Any]) -> PatternSet:
    """Rebuild a pattern set from :func:`pattern_meta` output; check its roles.

    Raises
    ------
    InputError
        Missing keys, or a rebuilt set whose frame roles differ from the recorded ones.
    """
    try:
        scheme = str(meta["scheme"])
        width, height = int(meta["width"]), int(meta["height"])
        axis = str(meta.get("axis", "x"))
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(
            f"the pattern metadata lacks {err}: it needs scheme, width, height (and the "
            "scheme's parameters). Write it with `lumiform sl patterns` or pattern_meta()."
        ) from None
    kwargs: dict[str, Any] = {"scheme": scheme, "axis": axis}
    if scheme == "seed":
        kwargs.update(bits=int(meta["bits"]), stripe_px=float(meta["stripe_px"]))
    elif scheme == "gray":
        bits = meta.get("bits")
        kwargs.update(bits=int(bits[0]) if bits else None)
        kwargs.update(white_black=bool(meta.get("white_black", False)))
    elif scheme == "phase":
        kwargs.update(
            periods_px=tuple(float(p) for p in meta["periods_px"]), steps=int(meta["steps"])
        )
    ps = structured.make_patterns(width, height, **kwargs)
    roles = meta.get("roles")
    if roles is not None and list(roles) != list(ps.roles):
        raise InputError(
            f"the recorded pattern roles ({len(roles)} frames: {list(roles)[:3]} …) do not match "
            f"the {scheme!r} set rebuilt from its parameters ({ps.n_patterns} frames: "
            f"{list(ps.roles)[:3]} …): the metadata was edited or comes from another version."
        )
    return ps


def write_pattern_folder(folder: str | Path, ps: PatternSet, *, overwrite: bool = False) -> Path:
    """Write one 8-bit PNG per pattern (``pattern_00.png`` …) and ``patterns.toml``, atomically.

    The PNGs are at the projector's resolution, ready to show full screen in
    order; ``patterns.toml`` is :func:`pattern_meta` plus the file names.
    """
    import tomli_w

    target = Path(folder)
    digits = max(2, len(str(ps.n_patterns - 1)))
    files = [f"pattern_{i:0{digits}d}.png" for i in range(ps.n_patterns)]
    meta = pattern_meta(ps)
    meta["files"] = files
    with lio.atomic_folder(target, overwrite=overwrite) as tmp:
        for name, frame in zip(files, ps.stack, strict=True):
            lio.write_image(tmp / name, np.ascontiguousarray(frame))
        text = tomli_w.dumps({"format": "lumiform-patterns", "format_version": 1, **meta})
        lio.atomic_write_bytes(tmp / PATTERNS_TOML, text.encode())
    return target


def _model_meta(model: ReferencePlaneModel) -> dict[str, Any]:
    out: dict[str, Any] = {key: float(getattr(model, key)) for key in _MODEL_KEYS}
    out["axis"] = model.axis
    return out


def _model_from_meta(meta: Mapping[str, Any]) -> ReferencePlaneModel:
    missing = [key for key in _MODEL_KEYS if key not in meta]
    if missing:
        raise CalibrationError(
            f"scan.toml [structured.model] lacks {missing}: calibrate L, t, d (seed §2.3, "
            "lumiform.structured.calibrate_reference_plane) and store the model."
        )
    return ReferencePlaneModel(
        **{key: float(meta[key]) for key in _MODEL_KEYS}, axis=str(meta.get("axis", "x"))
    )


def _captured_pattern_meta(table: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[patterns]`` table of a captured scan in the form of :func:`pattern_meta`."""
    out: dict[str, Any] = {k: table[k] for k in ("scheme", "axis", "roles") if k in table}
    res = table.get("resolution_px")
    if isinstance(res, list) and len(res) == 2:
        out["width"], out["height"] = int(res[0]), int(res[1])
    bits = table.get("bits")
    if out.get("scheme") == "seed" and isinstance(bits, list) and bits:
        out["bits"] = int(bits[0])
    elif bits is not None:
        out["bits"] = bits
    for key in ("stripe_px", "steps"):
        if key in table:
            out[key] = table[key]
    if "period_px" in table:
        out["periods_px"] = table["period_px"]
    out["white_black"] = "white" in table.get("roles", [])
    return out


def simulate_sl_scan(
    scene: str = "sphere",
    *,
    distance_mm: float = 400.0,
    radius_mm: float = 19.83,
    width_px: int = 640,
    height_px: int = 360,
    seed: int = 0,
) -> Scan:
    """Simulate a seed-scheme scan on :func:`lumiform.sim.structured.seed_rig`, calibrated.

    The rig's L, t, d and pixel maps are calibrated from simulated screen
    captures (seed §2.3) and stored as ``[structured.model]``; the simulator's
    own geometry goes to ``[truth]`` for comparison only.
    """
    from lumiform.sim import structured as sls

    rig = sls.seed_rig(width_px, height_px)
    ps = structured.make_patterns(1024, 768)
    world = sls.make_scene(scene, distance_mm=distance_mm, radius_mm=radius_mm)
    cap = sls.render_structured(world, ps, rig, seed=seed)
    cc = sls.simulate_reference_calibration(rig, seed=seed + 1000)
    cal = structured.calibrate_reference_plane(
        cc.line_captures,
        cc.target_captures,
        cc.distances_mm,
        cc.line_patterns,
        target_pitch_mm=cc.target_pitch_mm,
    )
    pitch = float(rig.camera.pixel_size_mm[0])
    meta: dict[str, Any] = {
        "modality": "structured_light",
        "camera": {"pixel_size_mm": [pitch, pitch], "bit_depth": rig.camera.bit_depth},
        "structured": {
            **pattern_meta(ps),
            "model": _model_meta(cal.model),
            "calibration": {
                "method": "seed §2.3 line fits (simulated screen captures)",
                "distances_mm": list(cc.distances_mm),
                "line_rms_mm": cal.line_rms_mm,
            },
        },
        "scene": {"name": scene, "distance_mm": distance_mm, "radius_mm": radius_mm},
        "truth": {"L_mm": rig.L_mm, "t_mm": rig.t_mm, "d_mm": rig.d_mm, "seed": seed},
    }
    return Scan({"part": cap.captures}, meta)


@dataclass(frozen=True)
class SlReconstruction:
    """A structured-light reconstruction of one scan.

    Attributes
    ----------
    heightmap : HeightMap
        Heights resampled onto a metric grid (orthographic), mm, NaN invalid.
    height_camera_mm : numpy.ndarray, shape (H, W)
        Height per camera pixel (seed Eq. 4), NaN invalid.
    points_mm : numpy.ndarray, shape (H, W, 3)
        Metric point per camera pixel, NaN invalid.
    decoded : DecodeResult
    model : ReferencePlaneModel
    timing_ms : dict
        ``decode`` and ``height`` wall times.
    """

    heightmap: HeightMap
    height_camera_mm: np.ndarray
    points_mm: np.ndarray
    decoded: DecodeResult
    model: ReferencePlaneModel
    timing_ms: dict[str, float]


def reconstruct_sl(scan: Scan, /) -> SlReconstruction:
    """Decode a structured-light scan and triangulate it with its stored seed model.

    Raises
    ------
    InputError
        Not a structured-light scan, pattern metadata missing or not matching
        the captures, or captures that cannot be decoded (see
        :func:`lumiform.structured.decode`).
    CalibrationError
        No stored model.
    """
    if scan.modality != "structured_light":
        raise InputError(
            f"`scan` is a {scan.modality or 'unlabelled'!r} scan; `reconstruct sl` needs "
            "modality = 'structured_light' in scan.toml (write it with `lumiform simulate sl` "
            "or a structured-light capture)."
        )
    meta = scan.meta.get("structured")
    if not isinstance(meta, Mapping) and isinstance(scan.meta.get("patterns"), Mapping):
        meta = _captured_pattern_meta(scan.meta["patterns"])
    if not isinstance(meta, Mapping):
        raise InputError(
            "scan.toml has no [structured] table describing the projected patterns; add the "
            "pattern metadata (the patterns.toml written by `lumiform sl patterns`)."
        )
    ps = patterns_from_meta(meta)
    stored = rig_calibration(scan, "sl_reference")
    if stored is not None:
        model = _model_from_meta(stored)
        model_from = "rig_calibration.sl_reference"
    elif isinstance(meta.get("model"), Mapping):
        model = _model_from_meta(meta["model"])
        model_from = "scan.toml [structured.model]"
    else:
        raise missing_calibration(scan, "sl_reference", also=" and scan.toml has none")
    images = scan.images
    if images.ndim != 3:
        raise InputError(
            f"structured-light captures must be gray (K, H, W); got {images.shape} "
            "(convert colour frames to gray first)."
        )
    bit_depth = scan.meta.get("camera", {}).get("bit_depth")
    full_scale = None if bit_depth is None else float(2 ** int(bit_depth) - 1)
    t0 = time.perf_counter()
    # the seed scheme computes Eq. 4 in the decoder's last pass
    fused = model if ps.scheme == "seed" else None
    res = structured.decode(images, ps, full_scale=full_scale, model=fused)
    t1 = time.perf_counter()
    h = res.height_mm
    if h is None:
        h = structured.height_from_reference_plane(res.projector_px, model)
    t2 = time.perf_counter()
    x, y, z = structured.points_from_height(h, model)
    hm = structured.orthographic_heightmap(
        h,
        model,
        meta={
            "modality": "structured_light",
            "scheme": ps.scheme,
            "model": _model_meta(model),
            "valid_fraction": float(res.valid.mean()),
            "calibration": {"model_from": model_from, "hashes": calibration_hashes(scan)},
        },
    )
    return SlReconstruction(
        heightmap=hm,
        height_camera_mm=h,
        points_mm=np.stack([x, y, z], axis=-1),
        decoded=res,
        model=model,
        timing_ms={"decode": 1e3 * (t1 - t0), "height": 1e3 * (t2 - t1)},
    )


def _stats(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {"min": None, "max": None, "mean": None, "median": None}
    return {
        "min": float(v.min()),
        "max": float(v.max()),
        "mean": float(v.mean()),
        "median": float(np.median(v)),
    }


def write_sl_reconstruction(
    out: str | Path,
    rec: SlReconstruction,
    *,
    overwrite: bool = False,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write ``height.tiff`` (metric grid), ``points.ply``, ``quality.tiff``, ``results.json``.

    ``quality.tiff``: float32 modulation ``B`` (seed Eq. 5) per camera pixel in
    capture units, NaN where invalid; ``height.png`` is a preview.
    Returns the results dictionary written to ``results.json``.
    """
    import tifffile

    res = rec.decoded
    hm = rec.heightmap
    quality = np.where(res.valid, res.modulation, np.nan).astype(np.float32)
    results: dict[str, Any] = {
        "modality": "structured_light",
        "scheme": res.scheme,
        "valid_fraction": float(res.valid.mean()),
        "dark_fraction": float(res.dark.mean()),
        "saturated_fraction": float(res.saturated.mean()),
        "height_mm": _stats(rec.height_camera_mm),
        "pixel_size_mm": list(hm.pixel_size_mm),
        "model": _model_meta(rec.model),
        "timing_ms": rec.timing_ms,
        **(extra or {}),
    }
    target = Path(out)
    with lio.atomic_folder(target, overwrite=overwrite) as tmp:
        lio.write_heightmap_tiff(tmp / "height.tiff", hm)
        if hm.mask.any():
            lio.write_ply(tmp / "points.ply", hm, kind="points")
            lio.write_height_preview(tmp / "height.png", hm, robust=True)
        with lio.atomic_file(tmp / "quality.tiff") as fh:
            tifffile.imwrite(fh, quality, software="lumiform")
        lio.atomic_write_bytes(
            tmp / "results.json", (json.dumps(results, indent=2) + "\n").encode()
        )
    return results
