"""Setting the station up: the live view (``/api/live``) and camera calibration.

* ``GET /api/live/frame`` — one frame per light segment (or all four, tiled) from
  the rig's camera, through its protocol: the light controller strobes the
  segment and the camera grabs it. The picture marks saturated pixels red
  (:func:`lumiform.acquire.live.preview_image`); the histogram and the
  exposure feedback (:func:`lumiform.acquire.exposure_feedback`) are of the raw
  frame. Operator.
* ``POST /api/live/settings`` — exposure and gain of the camera (engineer,
  audited). The simulated camera records them but its brightness comes from
  the simulated scene, so the picture does not change with them.
* ``POST /api/calibrate/camera`` — chessboard photos uploaded (multipart,
  ``files``), calibrated with :func:`lumiform.calibrate.calibrate_camera_from_images`:
  the per-view residuals, the intrinsics and the residual plot; the result is
  written into the rig file's ``[calibration.camera]`` with the per-view
  residuals (:func:`lumiform.station.calibrate_camera_into_rig`: atomically,
  the previous calibration kept in ``[[history]]``) and the station is opened
  again with it. Engineer, audited.
* ``POST /api/calibrate/lights`` — the light directions from the chrome
  sphere captured by the rig (:func:`lumiform.station.calibrate_lights`), into
  ``[calibration.lights]`` the same way. Engineer, audited.

Each uploaded file is checked by its first bytes (PNG, JPEG, TIFF, BMP), its
size and its pixel count before it is decoded; the upload's own file names
are shown, never used as paths.
"""

from __future__ import annotations

import base64
import secrets
import shutil
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, File, Form, Query, Request, UploadFile

from lumiform.errors import InputError
from lumiform.station.web import models
from lumiform.station.web.api import Engineer, Operator, StationDep, client_of

__all__ = ["MAX_IMAGE_BYTES", "MAX_IMAGE_PIXELS", "router"]

#: Largest uploaded image file, bytes.
MAX_IMAGE_BYTES = 40 * 1024 * 1024
#: Most pixels of an uploaded image (a decompression bomb is refused before decoding).
MAX_IMAGE_PIXELS = 60_000_000

router = APIRouter(prefix="/api", responses=models.ERRORS)


# ---------------------------------------------------------------------- live


def _grab(rig: Any, segment: int) -> np.ndarray:
    camera = rig.camera
    camera.arm()
    try:
        rig.light.set_sequence([segment])
        rig.light.start()
        frame = camera.grab(rig.settings.timeout_ms)
    finally:
        camera.disarm()
    return np.asarray(frame.image)


@router.get("/live/frame", response_model=models.LiveFrame, tags=["setup"])
def live_frame(
    station: StationDep,
    _: Operator,
    segment: Annotated[Literal["0", "1", "2", "3", "all"], Query()] = "all",
    max_side_px: Annotated[int, Query(ge=64, le=2048)] = 640,
) -> dict[str, Any]:
    """One live frame under a light segment (``all``: one per segment, side by side)."""
    from lumiform.acquire.live import exposure_feedback, preview_image

    with station.rig_in_use():
        rig = station.live_rig()
        if rig.modality != "photometric_stereo":
            raise InputError(
                f"the live view shows photometric-stereo rigs; this rig is {rig.modality!r} "
                "(use `lumiform capture --live`)."
            )
        n = int(rig.lights_meta.get("n_segments", 4))
        chosen = list(range(n)) if segment == "all" else [int(segment)]
        if any(s >= n for s in chosen):
            raise InputError(f"`segment` must be 0..{n - 1} or 'all'; got {segment!r}.")
        with rig:
            frames = [_grab(rig, s) for s in chosen]
            described = {**rig.camera.describe(), **rig.camera_meta}
            exposure = float(rig.camera.exposure_us)
            settings = {"exposure_us": exposure, "gain_db": float(rig.camera.gain_db)}
    bits = described.get("bit_depth")
    full = (
        2 ** int(bits) - 1
        if isinstance(bits, int) and bits > 0
        else int(np.iinfo(frames[0].dtype).max)
    )
    tiled = frames[0] if len(frames) == 1 else np.concatenate(frames, axis=1)
    feedback = exposure_feedback(
        tiled,
        full_scale=full,
        exposure_us=exposure,
        saturation_limit=rig.settings.saturation_fraction,
    )
    rgb = preview_image(tiled, full_scale=full, max_size_px=max_side_px)
    import cv2

    ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover
        raise RuntimeError("OpenCV could not encode the live picture")
    counts, edges = np.histogram(tiled, bins=64, range=(0, full + 1))
    fb = {k: getattr(feedback, k) for k in models.Feedback.model_fields if k != "text"}
    return {
        "image": "data:image/png;base64," + base64.b64encode(png.tobytes()).decode("ascii"),
        "segment": segment,
        "width_px": int(rgb.shape[1]),
        "height_px": int(rgb.shape[0]),
        "histogram": {"counts": counts.astype(float).tolist(), "edges": edges.tolist()},
        "feedback": {**fb, "text": feedback.text},
        "camera": {**settings, "bit_depth": bits, "model": described.get("model")},
        "simulated": station.simulated,
    }


@router.post("/live/settings", response_model=models.CameraSettings, tags=["setup"])
def live_settings(
    body: models.CameraSettings, request: Request, station: StationDep, principal: Engineer
) -> dict[str, Any]:
    """Set the camera's exposure (µs) and gain (dB); the camera checks their ranges."""
    with station.rig_in_use():
        camera = station.live_rig().camera
        before = {"exposure_us": float(camera.exposure_us), "gain_db": float(camera.gain_db)}
        if body.exposure_us is not None:
            camera.exposure_us = body.exposure_us
        if body.gain_db is not None:
            camera.gain_db = body.gain_db
        after = {"exposure_us": float(camera.exposure_us), "gain_db": float(camera.gain_db)}
    station.audit.record(
        "camera.settings",
        who=principal.who,
        client=client_of(request),
        target="camera",
        details={"before": before, "after": after},
    )
    return after


# ---------------------------------------------------------------------- calibration

_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", ".png"),
    (b"\xff\xd8\xff", ".jpg"),
    (b"II*\x00", ".tif"),
    (b"MM\x00*", ".tif"),
    (b"BM", ".bmp"),
)


def _kind(head: bytes) -> str | None:
    for magic, ext in _MAGIC:
        if head.startswith(magic):
            return ext
    return None


def _pixels(path: Any, label: str) -> int:
    """Width × height from the file's header (Pillow reads no pixels here)."""
    import warnings

    from PIL import Image

    try:
        with warnings.catch_warnings():  # the size is judged here, against our own limit
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                width, height = img.size
    except Image.DecompressionBombError:
        return MAX_IMAGE_PIXELS + 1
    except (OSError, SyntaxError, ValueError) as err:
        raise InputError(f"{label} cannot be read as an image ({err}).") from None
    return int(width) * int(height)


async def _save_upload(upload: UploadFile, target: Any, label: str) -> Any:
    head = await upload.read(16)
    ext = _kind(head)
    if ext is None:
        raise InputError(f"{label} is not a PNG, JPEG, TIFF or BMP image.")
    path = target.with_suffix(ext)
    size = len(head)
    with open(path, "wb") as fh:
        fh.write(head)
        while chunk := await upload.read(1 << 20):
            size += len(chunk)
            if size > MAX_IMAGE_BYTES:
                raise InputError(f"{label} is larger than {MAX_IMAGE_BYTES // 2**20} MB.")
            fh.write(chunk)
    if _pixels(path, label) > MAX_IMAGE_PIXELS:
        raise InputError(f"{label} has more than {MAX_IMAGE_PIXELS // 10**6} million pixels.")
    return path


@router.post("/calibrate/camera", response_model=models.CameraCalibrationReport, tags=["setup"])
async def calibrate_camera(
    request: Request,
    station: StationDep,
    principal: Engineer,
    files: Annotated[list[UploadFile], File(description="Photos of the chessboard (3 or more)")],
    board: Annotated[str, Form(max_length=20, description="Inner corners, e.g. 9x6")] = "9x6",
    square_mm: Annotated[float, Form(gt=0, le=1000)] = 25.0,
    aspect_ratio: Annotated[float, Form(ge=0, le=10, description="fx/fy; 0 frees it")] = 1.0,
) -> dict[str, Any]:
    """Calibrate the camera from uploaded chessboard photos; write the calibration."""
    import anyio

    from lumiform import calibrate
    from lumiform import io as lio

    limit = station.config.max_upload_files
    if not files:
        raise InputError("upload at least 3 photos of the board in `files`.")
    if len(files) > limit:
        raise InputError(f"at most {limit} photos per calibration; got {len(files)}.")
    names = [str(f.filename or f"photo {k + 1}")[:100] for k, f in enumerate(files)]
    work = station.folder.root / "uploads" / secrets.token_hex(8)
    work.mkdir(parents=True)
    try:
        paths = [
            await _save_upload(f, work / f"{k:03d}", repr(names[k])) for k, f in enumerate(files)
        ]

        def run() -> Any:
            frames = [lio.read_image(p) for p in paths]
            return calibrate.calibrate_camera_from_images(
                frames,
                board=calibrate.Chessboard.parse(board, square_mm=square_mm),
                names=names,
                aspect_ratio=None if aspect_ratio == 0 else aspect_ratio,
            )

        cal = await anyio.to_thread.run_sync(run)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    from lumiform.station import calibrate_camera_into_rig

    with station.calibrating() as rig_file:
        outcome = calibrate_camera_into_rig(rig_file, cal, source=", ".join(names))
    written = station.calibrated(outcome)
    plot_dir = station.folder.root / "uploads" / secrets.token_hex(8)
    plot_dir.mkdir(parents=True)
    try:
        plot = plot_dir / "residuals.png"
        lio.write_calibration_residual_plot(plot, cal)
        plot_uri = "data:image/png;base64," + base64.b64encode(plot.read_bytes()).decode()
    finally:
        shutil.rmtree(plot_dir, ignore_errors=True)
    views = [
        {"name": v.name, "used": True, "rms_px": v.rms_px, "reason": ""} for v in cal.views
    ] + [
        {"name": r.name, "used": False, "rms_px": r.rms_px, "reason": r.reason}
        for r in cal.rejected
    ]
    order = {name: k for k, name in enumerate(names)}
    views.sort(key=lambda v: order.get(v["name"], len(order)))
    cam = cal.intrinsics
    lens = cam.distortion
    station.audit.record(
        "calibrate.camera",
        who=principal.who,
        client=client_of(request),
        target=written["rig_file"],
        details={
            "rms_px": cal.rms_px,
            "views_used": len(cal.views),
            "views": len(names),
            "sha256": outcome.sha256,
        },
    )
    return {
        "rms_px": cal.rms_px,
        "views": views,
        "intrinsics": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy},
        "distortion": {"k1": lens.k1, "k2": lens.k2, "p1": lens.p1, "p2": lens.p2, "k3": lens.k3},
        "image_size_px": [cam.width_px, cam.height_px],
        "board": cal.board.describe(),
        "file": written["rig_file"],
        "sha256": outcome.sha256,
        "replaced": outcome.replaced,
        "residual_plot": plot_uri,
        "report": calibrate.calibration_report(cal),
    }


@router.post("/calibrate/lights", response_model=models.LightCalibrationReport, tags=["setup"])
def calibrate_lights(request: Request, station: StationDep, principal: Engineer) -> dict[str, Any]:
    """Calibrate the light directions from the chrome sphere, captured by the rig.

    The sphere is put under the camera (the simulated rig presents it; a real
    rig needs the command line, which asks for it); the directions go into
    the rig file's ``[calibration.lights]``, the previous ones to its history.
    """
    from lumiform.station import calibrate_lights as into_rig

    with station.calibrating() as rig_file:
        outcome = into_rig(rig_file)
    written = station.calibrated(outcome)
    dirs = np.asarray(outcome.values["directions"], dtype=float)
    station.audit.record(
        "calibrate.lights",
        who=principal.who,
        client=client_of(request),
        target=written["rig_file"],
        details={"sha256": outcome.sha256, "circle_rms_px": outcome.values["circle_rms_px"]},
    )
    return {
        **written,
        "directions": dirs.tolist(),
        "circle_rms_px": float(outcome.values["circle_rms_px"]),
        "elevation_deg": np.degrees(np.arcsin(np.clip(dirs[:, 2], -1, 1))).tolist(),
        "azimuth_deg": np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0])).tolist(),
    }
