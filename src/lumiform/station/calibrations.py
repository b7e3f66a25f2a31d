"""Calibrating a station into its rig file: ``lumiform calibrate … --rig rig.toml``.

Each function measures one calibration with the algorithms of
:mod:`lumiform.calibrate`, from images given or, when none are given and the
rig is simulated, from what the rig itself captures, and writes it into the
rig file (:func:`lumiform.station.rigfile.update_calibration`: atomic, the
previous calibration kept in ``[[history]]``). Each returns a
:class:`CalibrationOutcome` with the values written and the new hash.

* :func:`calibrate_lights` — light directions from a chrome sphere (seed §5.3).
* :func:`calibrate_reference_plane` — the pixel size on the base plane from a
  chessboard lying on it (seed §5.4.1) and, given a part of known height, the
  Z scale (seed §5.4.2).
* :func:`calibrate_camera_into_rig` — intrinsics and lens distortion.
* :func:`calibrate_ring_into_rig` — the colour ring's geometry, gains and
  crosstalk from a scan of its flat target and sphere (seed 000).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lumiform import calibrate, measure
from lumiform.acquire import CaptureSettings, capture, load_rig, open_rig, with_rig_calibration
from lumiform.acquire.rig_config import RigConfig
from lumiform.calibrate import CameraCalibration, Chessboard
from lumiform.errors import CalibrationError, InputError
from lumiform.io import read_image, read_scan
from lumiform.pipeline.ps import reconstruct_ps
from lumiform.station.rigfile import update_calibration
from lumiform.station.simulated import (
    ProductionPart,
    production_scene,
    simulated_board_image,
)
from lumiform.types import Scan

__all__ = [
    "CalibrationOutcome",
    "calibrate_camera_into_rig",
    "calibrate_lights",
    "calibrate_procam_into_rig",
    "calibrate_reference_plane",
    "calibrate_ring_into_rig",
]

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    return None


@dataclass(frozen=True)
class CalibrationOutcome:
    """A calibration written into a rig file.

    Attributes
    ----------
    kind : str
        The ``[calibration.<kind>]`` table.
    values : dict
        What was written (besides date, software, method, source).
    sha256 : str
        Its hash, as scans and records will carry it.
    method, source : str
    replaced : bool
        An earlier calibration of this kind went to ``[[history]]``.
    """

    kind: str
    values: dict[str, Any]
    sha256: str
    method: str
    source: str
    replaced: bool


def _write(
    rig_file: str | os.PathLike[str],
    config: RigConfig,
    kind: str,
    values: dict[str, Any],
    method: str,
    source: str,
) -> CalibrationOutcome:
    replaced = getattr(config.calibration, kind) is not None
    digest = update_calibration(rig_file, kind, values, method=method, source=source)
    return CalibrationOutcome(kind, values, digest, method, source, replaced)


def _simulated(config: RigConfig) -> bool:
    return config.camera.get("backend") == "simulated"


def _images_of(inputs: Sequence[str | os.PathLike[str]], role: str) -> tuple[np.ndarray, str]:
    """A stack from image files, or from the `role` frames of one scan folder."""
    paths = [Path(p) for p in inputs]
    if len(paths) == 1 and paths[0].is_dir():
        scan = read_scan(paths[0])
        if role not in scan.frames:
            raise InputError(
                f"scan {paths[0]} holds no '{role}' images (roles: {sorted(scan.frames)}); "
                "capture them, or pass the image files."
            )
        return np.asarray(scan.frames[role]), f"scan {paths[0]}"
    images = [read_image(p) for p in paths]
    shapes = {im.shape for im in images}
    if len(shapes) != 1:
        raise InputError(f"the images differ in size ({sorted(shapes)}); pass one capture set.")
    return np.stack(images), ", ".join(p.name for p in paths)


def calibrate_lights(
    rig_file: str | os.PathLike[str],
    inputs: Sequence[str | os.PathLike[str]] = (),
    /,
    *,
    progress: Progress = _quiet,
) -> CalibrationOutcome:
    """Calibrate the light directions from a chrome sphere and write ``[calibration.lights]``.

    Parameters
    ----------
    rig_file : path
        The rig file (photometric stereo).
    inputs : sequence of paths
        One image per light of the chrome sphere, or a scan folder holding
        ``chrome_sphere`` images. Empty: the rig captures the sphere itself
        (the simulated rig presents it; a real rig asks for it).
    progress : callable, keyword-only
        Called with a short message before each stage.

    Raises
    ------
    InputError
        Not a photometric-stereo rig, or unreadable images.
    CalibrationError
        No sphere or highlight found (:func:`lumiform.calibrate.calibrate_chrome_sphere`).
    """
    config = load_rig(rig_file)
    if config.modality != "photometric_stereo":
        raise InputError(
            f"{config.source}: `calibrate lights` calibrates photometric-stereo lights; this rig "
            f"is {config.modality!r} (use `lumiform calibrate ring` for a colour ring)."
        )
    if inputs:
        images, source = _images_of(inputs, "chrome_sphere")
    else:
        progress("capturing the chrome sphere under each light")
        rig = open_rig(config)
        if _simulated(config):
            production_scene(rig)
        settings = CaptureSettings(**{**rig.settings.as_dict(), "calibration": "chrome_sphere"})
        result = capture(
            rig, settings=settings, present_target=_ask if rig.stage is None else None
        )
        images, source = result.scan.frames["chrome_sphere"], f"captured by {config.source}"
    progress("finding the sphere and its highlights")
    cal = calibrate.calibrate_chrome_sphere(images)
    values = {
        "directions": [[float(v) for v in d] for d in cal.directions],
        "circle_rms_px": float(cal.circle_rms_px),
    }
    method = f"chrome sphere, {len(cal.directions)} images (seed §5.3, Eq. 30–33)"
    return _write(rig_file, config, "lights", values, method, source)


def _ask(role: str) -> None:
    raise InputError(
        f"the rig cannot put the {role.replace('_', ' ')} under the camera by itself; capture "
        "it and pass the images (or the scan folder) to this command."
    )


def _board_fit(images: np.ndarray, board: Chessboard) -> tuple[tuple[float, float], float, int]:
    """Pixel size and the corner residual (mm) over the views where the board was found."""
    sizes, residuals, used = [], [], 0
    reasons = []
    for k, image in enumerate(images):
        det = calibrate.detect_chessboard(image, board=board)
        if not det.found:
            reasons.append(f"view {k}: {det.reason}")
            continue
        corners = np.asarray(det.corners_xy_px, dtype=np.float64)
        sizes.append(calibrate.pixel_size_from_board(corners, board=board))
        plane = board.object_points_mm()[:, :2]
        H, _ = cv2.findHomography(corners, plane, 0)
        mapped = cv2.perspectiveTransform(corners[None].astype(np.float64), H)[0]
        residuals.append(float(np.sqrt(np.mean(np.sum((mapped - plane) ** 2, axis=1)))))
        used += 1
    if not used:
        raise CalibrationError(
            f"the {board.describe()} board was found in none of the {len(images)} image(s) ("
            + "; ".join(reasons)
            + "). Check --board (inner corners, columns x rows) and that the whole board is "
            "in view, flat on the base plane."
        )
    size = np.mean(np.asarray(sizes), axis=0)
    return (float(size[0]), float(size[1])), float(np.sqrt(np.mean(np.square(residuals)))), used


def calibrate_reference_plane(
    rig_file: str | os.PathLike[str],
    inputs: Sequence[str | os.PathLike[str]] = (),
    /,
    *,
    board: str,
    square_mm: float,
    known_height_mm: float | None = None,
    scan: str | os.PathLike[str] | None = None,
    progress: Progress = _quiet,
) -> CalibrationOutcome:
    """Pixel size on the base plane (and Z scale) into ``[calibration.reference_plane]``.

    Parameters
    ----------
    rig_file : path
        The rig file.
    inputs : sequence of paths
        Photos of the chessboard lying flat on the base plane. Empty on the
        simulated rig: the simulator renders it.
    board : str, keyword-only
        Inner corners, ``"9x6"``.
    square_mm : float, keyword-only
        Side of one square, mm (no default: a wrong assumed size scales every
        measurement).
    known_height_mm : float, keyword-only, optional
        Height of a reference part: the Z scale is ``known / measured`` on its
        reconstruction (seed §5.4.2). Without it the Z scale is 1.
    scan : path, keyword-only, optional
        A scan of that part; default (simulated rig): the rig captures its scene part.
        Its reconstruction uses the new pixel size and the rig's light calibration.
    progress : callable, keyword-only

    Raises
    ------
    InputError
        Bad options, or a Z scale asked of a real rig without `scan`.
    CalibrationError
        The board was not found; no light calibration for the Z scale.
    """
    config = load_rig(rig_file)
    if config.modality == "structured_light":
        return _sl_reference(rig_file, config, progress)
    chess = Chessboard.parse(board, square_mm=square_mm)
    if inputs:
        images, source = _images_of(inputs, "board")
        images = np.stack([im if im.ndim == 2 else im.mean(axis=-1) for im in images])
    elif _simulated(config):
        progress("rendering the chessboard on the simulated base plane")
        rig = open_rig(config)
        line = production_scene(rig)
        images = simulated_board_image(
            line.rig.camera,
            columns=chess.columns,
            rows=chess.rows,
            square_mm=float(square_mm),
            rng=np.random.default_rng(int(config.scene.get("seed", 0)) + 7),
        )[None]
        source = "simulated chessboard on the base plane"
    else:
        raise InputError(
            "give photos of the chessboard lying flat on the base plane (a real rig cannot make "
            "them itself), e.g. `lumiform calibrate reference-plane board_*.png --rig "
            f"{config.source} --board 9x6 --square-mm 5`."
        )
    progress(f"detecting the {chess.describe()} board")
    size, rms_mm, used = _board_fit(images, chess)
    values: dict[str, Any] = {"pixel_size_mm": list(size), "rms_mm": rms_mm, "z_scale": 1.0}
    method = f"chessboard {chess.describe()} flat on the base plane, {used} view(s) (seed §5.4.1)"
    if known_height_mm is not None:
        progress("reconstructing the reference part for the Z scale")
        measured = _measured_height(config, size, scan)
        values.update(
            z_scale=measure.z_scale_from_reference(measured, float(known_height_mm)),
            z_reference_mm=float(known_height_mm),
            z_measured_mm=measured,
        )
        method += f"; Z scale from a {float(known_height_mm):g} mm part (seed §5.4.2)"
    return _write(rig_file, config, "reference_plane", values, method, source)


def _sl_reference(
    rig_file: str | os.PathLike[str], config: RigConfig, progress: Progress
) -> CalibrationOutcome:
    """The seed's L, t, d model of a simulated structured-light rig (seed 001 §2.3)."""
    if not _simulated(config):
        raise InputError(
            "the reference-plane (L, t, d) calibration of a real structured-light rig needs its "
            "screen captures at several distances (seed 001 §2.3), which this command does not "
            "read yet: calibrate with lumiform.structured.calibrate_reference_plane and write "
            "[calibration.sl_reference] with lumiform.station.update_calibration."
        )
    from lumiform import structured
    from lumiform.acquire.rig import _sim_camera
    from lumiform.sim import OrthographicCamera
    from lumiform.sim.structured import StructuredLightRig, simulate_reference_calibration

    cam = _sim_camera(config.camera, OrthographicCamera(256, 192, (0.2, 0.2), bit_depth=12))
    rig = StructuredLightRig(camera=cam, **config.sl)
    shape = (
        int(config.projector.get("height_px", 768)),
        int(config.projector.get("width_px", 1024)),
    )
    distances = (0.0, 20.0, 40.0, 60.0)
    progress(
        f"rendering projector lines on a screen at {', '.join(f'{d:g}' for d in distances)} mm"
    )
    cc = simulate_reference_calibration(rig, shape, distances_mm=distances, seed=0)
    progress("fitting L, t, d to the line captures")
    cal = structured.calibrate_reference_plane(
        cc.line_captures,
        cc.target_captures,
        cc.distances_mm,
        cc.line_patterns,
        target_pitch_mm=cc.target_pitch_mm,
    )
    m = cal.model
    values = {
        "L_mm": m.L_mm,
        "t_mm": m.t_mm,
        "d_mm": m.d_mm,
        "proj_origin_px": m.proj_origin_px,
        "proj_pitch_mm": m.proj_pitch_mm,
        "cam_origin_px": m.cam_origin_px,
        "cam_pitch_mm": m.cam_pitch_mm,
        "axis": m.axis,
        "line_rms_mm": float(cal.line_rms_mm),
    }
    method = "seed 001 §2.3: line fits on a screen at " + ", ".join(f"{d:g}" for d in distances)
    return _write(rig_file, config, "sl_reference", values, method + " mm", "simulated screen")


def _measured_height(
    config: RigConfig, size: tuple[float, float], scan_path: str | os.PathLike[str] | None
) -> float:
    if scan_path is not None:
        scan = read_scan(scan_path)
    elif _simulated(config):
        rig = open_rig(config)
        line = production_scene(rig)
        line.load(ProductionPart("reference", seed=int(config.scene.get("seed", 0)) + 11))
        scan = with_rig_calibration(capture(rig).scan, config)
    else:
        raise InputError(
            "the Z scale needs a scan of the reference part: pass --scan SCAN (captured with "
            "`lumiform capture --rig`), with --known-height-mm its true height."
        )
    meta = dict(scan.meta)
    meta["camera"] = {**dict(meta.get("camera", {})), "pixel_size_mm": list(size)}
    rec = reconstruct_ps(Scan(scan.frames, meta, path=scan.path))
    return float(np.nanmax(rec.heightmap.z_mm))


def calibrate_camera_into_rig(
    rig_file: str | os.PathLike[str], calibration: CameraCalibration, /, *, source: str = ""
) -> CalibrationOutcome:
    """Write a chessboard camera calibration into ``[calibration.camera]``."""
    config = load_rig(rig_file)
    values = {
        **_intrinsics(calibration.intrinsics),
        "rms_px": calibration.rms_px,
        "views": len(calibration.views),
        "view_names": [str(v.name) for v in calibration.views],
        "view_rms_px": [float(v.rms_px) for v in calibration.views],
    }
    board = calibration.board
    method = f"{type(board).__name__} {board.describe()}, {len(calibration.views)} views"
    return _write(rig_file, config, "camera", values, method, source)


def calibrate_ring_into_rig(
    rig_file: str | os.PathLike[str],
    scan_path: str | os.PathLike[str],
    /,
    *,
    progress: Progress = _quiet,
) -> CalibrationOutcome:
    """Calibrate the colour ring from a scan's flat target and sphere into ``[calibration.ring]``.

    The scan (for example ``lumiform simulate ring``) holds ``flat_target``
    and ``sphere`` images and the nominal ring design the fit starts from.
    Its pixel size is the rig's ``[calibration.reference_plane]`` when the rig
    has one, else the scan's own.
    """
    from lumiform.pipeline.ring import calibrate_from_targets

    config = load_rig(rig_file)
    if config.modality != "color_ring":
        raise InputError(
            f"{config.source}: `calibrate ring` calibrates a colour-ring rig; this rig is "
            f"{config.modality!r}."
        )
    scan = read_scan(scan_path)
    ref = config.calibration.reference_plane
    px = tuple(ref.pixel_size_mm) if ref is not None else scan.pixel_size_mm
    if px is None:
        raise CalibrationError(
            f"neither the rig nor scan {scan_path} states the pixel size: run `lumiform "
            f"calibrate reference-plane --rig {config.source} --board 9x6 --square-mm 5` first."
        )
    progress("fitting ring geometry, gains and crosstalk to the flat target and the sphere")
    cal = calibrate_from_targets(scan, (float(px[0]), float(px[1])))
    values = {
        "ring_radius_mm": list(cal.rig.ring_radius_mm),
        "ring_height_mm": list(cal.rig.ring_height_mm),
        "camera_height_mm": cal.rig.camera_height_mm,
        "beam_exponent": cal.rig.beam_exponent,
        "lobe_exponent": cal.rig.lobe_exponent,
        "gains": list(cal.rig.gains),
        "crosstalk": [list(r) for r in cal.rig.crosstalk],
        "residual_rms": cal.residual_rms,
        "pixel_size_mm": list(cal.pixel_size_mm),
        "shape_px": list(cal.shape),
    }
    method = "flat target + sphere cap, variable projection (seed 000 illumination calibration)"
    return _write(rig_file, config, "ring", values, method, f"scan {scan_path}")


def _intrinsics(cam: Any) -> dict[str, Any]:
    lens = cam.distortion
    return {
        "fx_px": cam.fx,
        "fy_px": cam.fy,
        "cx_px": cam.cx,
        "cy_px": cam.cy,
        "width_px": cam.width_px,
        "height_px": cam.height_px,
        "k1": lens.k1,
        "k2": lens.k2,
        "p1": lens.p1,
        "p2": lens.p2,
        "k3": lens.k3,
    }


def calibrate_procam_into_rig(
    rig_file: str | os.PathLike[str], calibration: Any, /, *, source: str = ""
) -> CalibrationOutcome:
    """Write a camera–projector calibration (:func:`lumiform.calibrate.procam.calibrate_procam`).

    Stored in ``[calibration.procam]`` with both devices' intrinsics, the
    rotation and translation from camera to projector and the residuals.
    """
    config = load_rig(rig_file)
    values = {
        "camera": _intrinsics(calibration.camera),
        "projector": _intrinsics(calibration.projector),
        "rotation_vector_rad": list(calibration.rotation_vector_rad),
        "translation_mm": list(calibration.translation_mm),
        "camera_rms_px": calibration.camera_rms_px,
        "projector_rms_px": calibration.projector_rms_px,
        "stereo_rms_px": calibration.stereo_rms_px,
        "views": len(calibration.views),
    }
    poses = len(calibration.views)
    method = f"Gray code + chessboard {calibration.board.describe()}, {poses} poses"
    return _write(rig_file, config, "procam", values, method, source)
