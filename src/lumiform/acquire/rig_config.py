r"""Rig descriptions (``rig.toml``): which backends, with which settings.

A rig file names a camera backend, a light backend and their settings, the
scene for the simulator, and the capture checks::

    [rig]
    name = "seed 002: acA1300-30gm + SL-120W"
    modality = "photometric_stereo"

    [camera]
    backend = "simulated"          # or "replay", "opencv", "genicam", "pylon"
    exposure_us = 10000.0
    pixel_size_mm = [0.1, 0.1]

    [light]
    backend = "serial"             # or "simulated", "none"
    port = "/dev/ttyUSB0"
    delay_us = 100.0
    trigger_width_us = 100.0
    strobe_width_us = 20000.0
    frame_period_us = 50000.0

    [light.commands]
    start = "T\r\n"

    [scene]                        # simulated camera only
    part = "pyramid-50"
    seed = 0

    [capture]
    timeout_ms = 1000.0
    retries = 2

``[rig] modality`` picks the capture sequence: ``"photometric_stereo"``
(above), ``"structured_light"`` with ``[projector]`` (``backend =
"simulated"`` or ``"window"``, resolution, ``refresh_hz``, ``settle_frames``,
``latency_ms``), ``[patterns]`` (options of
:func:`lumiform.structured.make_patterns`) and ``[sl]`` (the simulated rig's
geometry), or ``"color_ring"`` with ``[ring]`` (ring geometry and gains).
A table of another modality is refused.

``[calibration.<kind>]`` tables hold the station's calibrations and
``[[history]]`` the ones they replaced (:mod:`lumiform.acquire.rig_calibration`,
written by ``lumiform calibrate … --rig rig.toml``); ``[rig]
max_calibration_age_days`` says when a calibration is stale.

Every table and key is checked: an unknown backend, table or key, or a value
of the wrong type, raises :class:`~lumiform.errors.InputError` naming the file,
the line and the key, with the valid choices. Omitted keys take the defaults
of :class:`lumiform.sim.PhotometricRig` (simulated rig) or of the SL-120W ring
(geometry of a real one).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ConfigDict, create_model

from lumiform._schema import FileModel, toml_line, validate_file
from lumiform.acquire.rig_calibration import (
    HistoryEntry,
    RigCalibrations,
    parse_calibrations,
    parse_history,
)
from lumiform.acquire.serial_light import SerialCommands
from lumiform.errors import InputError

__all__ = [
    "CAMERA_BACKENDS",
    "LIGHT_BACKENDS",
    "MODALITIES",
    "PROJECTOR_BACKENDS",
    "RigConfig",
    "load_rig",
    "parse_rig",
]


CAMERA_BACKENDS = ("genicam", "opencv", "pylon", "replay", "simulated")
"""Camera backends a rig file can name (``genicam``: harvesters, ``pylon``: Basler pypylon)."""


LIGHT_BACKENDS = ("none", "serial", "simulated")
"""Light backends a rig file can name."""


_CAMERA_HINT = (
    "'opencv' for USB/IP cameras and video files, 'genicam' for GenICam cameras through "
    "harvesters, 'pylon' for Basler cameras"
)


_CALIBRATIONS = ("chrome_sphere", "none")


@dataclass(frozen=True)
class RigConfig:
    """A parsed, checked rig file (plain tables; :func:`open_rig` builds the devices)."""

    rig: dict[str, Any]
    camera: dict[str, Any]
    light: dict[str, Any]
    scene: dict[str, Any]
    capture: dict[str, Any]
    source: str = "rig.toml"
    base_dir: str = "."
    projector: dict[str, Any] = field(default_factory=dict)
    patterns: dict[str, Any] = field(default_factory=dict)
    sl: dict[str, Any] = field(default_factory=dict)
    ring: dict[str, Any] = field(default_factory=dict)
    calibration: RigCalibrations = field(default_factory=RigCalibrations)
    history: tuple[HistoryEntry, ...] = ()

    @property
    def modality(self) -> str:
        """``[rig] modality``."""
        return str(self.rig.get("modality", "photometric_stereo"))

    @property
    def max_calibration_age_days(self) -> float | None:
        """``[rig] max_calibration_age_days`` (None: calibrations never go stale)."""
        value = self.rig.get("max_calibration_age_days")
        return None if value is None else float(value)


# ---------------------------------------------------------------------- the file's schema
#
# One pydantic model per table (and per backend for [camera], [light] and
# [projector]); the keys a user set are kept as a plain dict (what open_rig
# reads, with its defaults for the rest). Values are strict: a number written
# as text is refused, as is a table where a value belongs.


class _Table(FileModel):
    """A rig-file table: unknown keys and NaN refused, values strictly typed."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class _CameraCommon(_Table):
    backend: str = "simulated"
    model: str | None = None
    exposure_us: float | None = None
    gain_db: float | None = None
    pixel_format: str | None = None
    trigger_mode: str | None = None
    pixel_size_mm: list[Any] | None = None


class _SimulatedCamera(_CameraCommon):
    width_px: int | None = None
    height_px: int | None = None
    bit_depth: int | None = None
    full_well_e: float | None = None
    read_noise_e: float | None = None
    noise: bool | None = None


class _ReplayCamera(_CameraCommon):
    folder: str | None = None
    frame_period_s: float | None = None
    bit_depth: int | None = None


class _OpenCVCamera(_CameraCommon):
    index: int | None = None
    source: str | None = None
    api: str | None = None
    width_px: int | None = None
    height_px: int | None = None
    fps: float | None = None
    frame_period_s: float | None = None


class _GenICamCamera(_CameraCommon):
    cti: str | None = None
    serial_number: str | None = None
    device_id: str | None = None
    index: int | None = None
    trigger_source: str | None = None
    trigger_activation: str | None = None
    num_buffers: int | None = None


class _PylonCamera(_CameraCommon):
    serial_number: str | None = None
    trigger_source: str | None = None
    trigger_activation: str | None = None
    num_buffers: int | None = None


_CAMERA_MODELS: dict[str, type[_Table]] = {
    "simulated": _SimulatedCamera,
    "replay": _ReplayCamera,
    "opencv": _OpenCVCamera,
    "genicam": _GenICamCamera,
    "pylon": _PylonCamera,
}


class _LightCommon(_Table):
    backend: str = "none"
    model: str | None = None
    n_segments: int | None = None
    intensities: list[Any] | None = None
    sequence: list[Any] | None = None
    delay_us: float | None = None
    trigger_width_us: float | None = None
    strobe_width_us: float | None = None
    frame_period_us: float | None = None
    inner_diameter_mm: float | None = None
    outer_diameter_mm: float | None = None
    working_distance_mm: float | None = None
    directions: list[Any] | None = None


class _SimulatedLight(_LightCommon):
    mode: str | None = None


_Commands = create_model(  # the serial controller's command strings, by name
    "_Commands",
    __base__=_Table,
    **{name: (str | None, None) for name in SerialCommands().as_dict()},  # type: ignore[call-overload]
)


class _SerialLight(_LightCommon):
    port: str | None = None
    baudrate: int | None = None
    timeout_ms: float | None = None
    command_retries: int | None = None
    exclusive: bool | None = None
    commands: dict[str, Any] | None = None


_LIGHT_MODELS: dict[str, type[_Table]] = {
    "simulated": _SimulatedLight,
    "serial": _SerialLight,
    "none": _LightCommon,
}


class _PsScene(_Table):
    part: str | None = None
    seed: int | None = None
    exposure: float | None = None
    shadows: bool | None = None
    supersample: int | None = None
    part_albedo: float | None = None
    base_albedo: float | None = None
    sphere_radius_mm: float | None = None


class _SlScene(_Table):
    part: str | None = None
    seed: int | None = None
    albedo: float | None = None


class _RingScene(_Table):
    part: str | None = None
    seed: int | None = None


_SCENE_MODELS: dict[str, type[_Table]] = {
    "photometric_stereo": _PsScene,
    "structured_light": _SlScene,
    "color_ring": _RingScene,
}


class _Capture(_Table):
    timeout_ms: float | None = None
    retries: int | None = None
    dark_level: float | None = None
    min_lit_fraction: float | None = None
    saturation_fraction: float | None = None
    calibration: str | None = None
    sphere_radius_mm: float | None = None


class _RigTable(_Table):
    name: str | None = None
    modality: str | None = None
    max_calibration_age_days: float | None = None


class _ProjectorCommon(_Table):
    backend: str = "simulated"
    width_px: int | None = None
    height_px: int | None = None
    refresh_hz: float | None = None
    settle_frames: float | None = None
    latency_ms: float | None = None


class _WindowProjector(_ProjectorCommon):
    display: str | None = None
    monitor: int | None = None


_PROJECTOR_MODELS: dict[str, type[_Table]] = {
    "simulated": _ProjectorCommon,
    "window": _WindowProjector,
}


class _Patterns(_Table):
    scheme: str | None = None
    bits: int | None = None
    axis: str | None = None
    stripe_px: float | None = None
    periods_px: list[Any] | None = None
    steps: int | None = None
    white_black: bool | None = None


_TABLES = (
    "rig",
    "camera",
    "light",
    "scene",
    "capture",
    "projector",
    "patterns",
    "sl",
    "ring",
    "calibration",
    "history",
)


SIM_RING_GAINS = (0.6, 1.0, 2.0)
"""Default ``[ring] gains`` of the simulated colour ring (red, green, blue)."""


MODALITIES = ("photometric_stereo", "structured_light", "color_ring")
"""Values of ``[rig] modality``: the capture sequence a rig runs."""


PROJECTOR_BACKENDS = ("simulated", "window")
"""Projector backends a rig file can name (``window``: full screen on a display)."""


_PS_ONLY_CAPTURE = ("calibration", "sphere_radius_mm")


# the modality each optional table belongs to
_MODALITY_TABLES = {
    "projector": "structured_light",
    "patterns": "structured_light",
    "sl": "structured_light",
    "ring": "color_ring",
}


def _annotation(tp: type) -> Any:
    """The pydantic type of one simulator option (``object``: a string or an array)."""
    if tp is object:
        return str | list[Any] | None
    return tp | None


def _options_model(name: str, types: Mapping[str, type]) -> type[_Table]:
    fields: dict[str, Any] = {key: (_annotation(tp), None) for key, tp in types.items()}
    return create_model(name, __base__=_Table, **fields)


def _sl_model() -> type[_Table]:
    from lumiform.acquire.sim_modalities import sl_option_types

    return _options_model("_SlOptions", sl_option_types())


def _ring_model() -> type[_Table]:
    from lumiform.acquire.sim_modalities import ring_option_types

    return _options_model("_RingOptions", ring_option_types())


class _Checker:
    def __init__(self, text: str, source: str) -> None:
        self.text = text
        self.source = source

    def where(self, table: str, key: str | None = None) -> str:
        path = tuple(table.split(".")) + ((key,) if key is not None else ())
        line = toml_line(self.text, path) if key is not None else _header_line(self.text, table)
        return f"{self.source}, line {line}" if line else self.source

    def table(self, doc: Mapping[str, Any], name: str) -> dict[str, Any]:
        value = doc.get(name, {})
        if not isinstance(value, dict):
            raise InputError(
                f"{self.where(name)}: `{name}` must be a table ([{name}]); got "
                f"{type(value).__name__}."
            )
        return dict(value)

    def validate(
        self, values: Mapping[str, Any], model: type[_Table], table: str, for_: str
    ) -> dict[str, Any]:
        """Check `values` against `model`; return the keys set, as given."""
        allowed = sorted(model.model_fields)
        for key in values:
            if key not in model.model_fields:
                raise InputError(
                    f"{self.where(table, key)}: unknown key `{table}.{key}`{for_}. Valid keys: "
                    f"{', '.join(allowed)}."
                )
        validate_file(model, dict(values), source=self.source, text=self.text, prefix=(table,))
        return dict(values)

    def backend(
        self, values: Mapping[str, Any], table: str, valid: tuple[str, ...], default: str
    ) -> str:
        name = values.get("backend", default)
        if name not in valid:
            hint = f" ({_CAMERA_HINT})" if table == "camera" else ""
            raise InputError(
                f"{self.where(table, 'backend')}: unknown {table} backend {name!r}; valid: "
                f"{', '.join(repr(v) for v in valid)}{hint}."
            )
        return str(name)


def _header_line(text: str, table: str) -> int | None:
    """1-based line of the header ``[table]`` (or of its first subtable), if any."""
    for number, line in enumerate(text.splitlines(), start=1):
        head = line.split("#", 1)[0].strip().replace(" ", "")
        if head == f"[{table}]" or head.startswith((f"[{table}.", f"[[{table}]]")):
            return number
    return None


def parse_rig(
    text: str, *, source: str = "rig.toml", base_dir: str | os.PathLike[str] = "."
) -> RigConfig:
    r"""Parse and check the text of a rig file.

    Parameters
    ----------
    text : str
        TOML text.
    source : str
        Name used in messages.
    base_dir : str or os.PathLike
        Folder relative paths (``[camera] folder``) are resolved against.

    Returns
    -------
    RigConfig

    Raises
    ------
    InputError
        Invalid TOML (with line and column), an unknown table, backend or key,
        or a value of the wrong type (with the line and the key).

    Examples
    --------
    >>> cfg = parse_rig('[camera]\nbackend = "simulated"\n[scene]\npart = "cube-20"\n')
    >>> cfg.camera["backend"], cfg.light["backend"], cfg.scene["part"]
    ('simulated', 'simulated', 'cube-20')
    >>> parse_rig('[camera]\nexposure = 3\n', source="r.toml")
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: r.toml, line 2: unknown key `camera.exposure` for backend 'simulated'. Valid keys: backend, bit_depth, exposure_us, full_well_e, gain_db, height_px, model, noise, pixel_format, pixel_size_mm, read_noise_e, trigger_mode, width_px.
    """  # noqa: E501 - the doctest shows one whole message
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source} is not valid TOML: {err}. Fix the syntax there.") from None
    check = _Checker(text, source)
    for name in doc:
        if name not in _TABLES:
            raise InputError(
                f"{check.where(name)}: unknown table `[{name}]`; valid tables: "
                f"{', '.join(f'[{t}]' for t in _TABLES)}."
            )
    rig = check.table(doc, "rig")
    check.validate(rig, _RigTable, "rig", "")
    modality = rig.get("modality", "photometric_stereo")
    if modality not in MODALITIES:
        raise InputError(
            f"{check.where('rig', 'modality')}: unknown `rig.modality` {modality!r}; valid: "
            f"{', '.join(repr(m) for m in MODALITIES)}."
        )
    rig["modality"] = modality
    age = rig.get("max_calibration_age_days")
    if age is not None and not age > 0:
        raise InputError(
            f"{check.where('rig', 'max_calibration_age_days')}: `rig.max_calibration_age_days` "
            f"must be > 0 days; got {age!r}. Leave it out to never flag a calibration as stale."
        )
    calibration = parse_calibrations(doc.get("calibration"), source=source, text=text)
    history = parse_history(doc.get("history"), source=source, text=text)
    for name, owner in _MODALITY_TABLES.items():
        if name in doc and owner != modality:
            raise InputError(
                f"{check.where(name)}: `[{name}]` applies to modality {owner!r}, not "
                f"{modality!r}. Remove it or set `rig.modality = {owner!r}`."
            )
    camera = check.table(doc, "camera")
    cam_backend = check.backend(camera, "camera", CAMERA_BACKENDS, "simulated")
    check.validate(camera, _CAMERA_MODELS[cam_backend], "camera", f" for backend {cam_backend!r}")
    camera["backend"] = cam_backend
    light = check.table(doc, "light")
    ps = modality == "photometric_stereo"
    light_backend = check.backend(
        light,
        "light",
        LIGHT_BACKENDS,
        "simulated" if cam_backend == "simulated" and ps else "none",
    )
    if not ps and light_backend != "none":
        raise InputError(
            f"{check.where('light', 'backend')}: light backend {light_backend!r} runs the "
            f"photometric-stereo light sequence; modality {modality!r} captures without one "
            "(use 'none' or leave `[light]` out)."
        )
    check.validate(light, _LIGHT_MODELS[light_backend], "light", f" for backend {light_backend!r}")
    light["backend"] = light_backend
    if "commands" in light:
        if not isinstance(light["commands"], dict):
            raise InputError(
                f"{check.where('light', 'commands')}: `light.commands` must be a table "
                "([light.commands])."
            )
        check.validate(light["commands"], _Commands, "light.commands", "")
    if light_backend == "serial" and "port" not in light:
        raise InputError(
            f"{check.where('light')}: the serial light needs `light.port` (for example "
            "'/dev/ttyUSB0' or 'COM3'; `lumiform devices` lists the serial ports)."
        )
    if light_backend == "simulated" and cam_backend != "simulated":
        raise InputError(
            f"{check.where('light', 'backend')}: light backend 'simulated' strobes the "
            f"simulated camera only; with camera backend {cam_backend!r} use 'none' or 'serial'."
        )
    if cam_backend == "replay" and "folder" not in camera:
        raise InputError(f"{check.where('camera')}: the replay camera needs `camera.folder`.")
    if cam_backend == "opencv" and ("index" in camera) == ("source" in camera):
        raise InputError(
            f"{check.where('camera')}: the opencv camera needs exactly one of `camera.index` "
            "(0 = the first local camera, /dev/video0) and `camera.source` (a device node, a "
            "stream URL, a video file or an image pattern like 'frames/part_%02d.png')."
        )
    scene = check.table(doc, "scene")
    check.validate(scene, _SCENE_MODELS[modality], "scene", f" for modality {modality!r}")
    if scene and cam_backend != "simulated":
        raise InputError(
            f"{check.where('scene')}: `[scene]` describes the simulator's scene; it cannot "
            f"apply to camera backend {cam_backend!r}. Remove it."
        )
    capture = check.table(doc, "capture")
    check.validate(capture, _Capture, "capture", "")
    for key in _PS_ONLY_CAPTURE:
        if key in capture and not ps:
            raise InputError(
                f"{check.where('capture', key)}: `capture.{key}` is for photometric stereo "
                f"(the chrome-sphere calibration); modality {modality!r} has none. Remove it."
            )
    extra: dict[str, dict[str, Any]] = {}
    if modality == "structured_light":
        projector = check.table(doc, "projector")
        proj_backend = check.backend(
            projector,
            "projector",
            PROJECTOR_BACKENDS,
            "simulated" if cam_backend in ("simulated", "replay") else "window",
        )
        check.validate(
            projector,
            _PROJECTOR_MODELS[proj_backend],
            "projector",
            f" for backend {proj_backend!r}",
        )
        projector["backend"] = proj_backend
        if cam_backend == "simulated" and proj_backend != "simulated":
            raise InputError(
                f"{check.where('projector', 'backend')}: the simulated camera sees only the "
                "simulated projector; use projector backend 'simulated', or a real camera "
                "with the 'window' projector."
            )
        patterns = check.table(doc, "patterns")
        check.validate(patterns, _Patterns, "patterns", "")
        sl = check.table(doc, "sl")
        check.validate(sl, _sl_model(), "sl", " (the simulated structured-light rig)")
        if sl and cam_backend != "simulated":
            raise InputError(
                f"{check.where('sl')}: `[sl]` sets up the simulated structured-light rig; it "
                f"cannot apply to camera backend {cam_backend!r}. Remove it."
            )
        extra = {"projector": projector, "patterns": patterns, "sl": sl}
    elif modality == "color_ring":
        ring = check.table(doc, "ring")
        check.validate(ring, _ring_model(), "ring", "")
        extra = {"ring": ring}
    return RigConfig(
        rig,
        camera,
        light,
        scene,
        capture,
        source,
        str(base_dir),
        extra.get("projector", {}),
        extra.get("patterns", {}),
        extra.get("sl", {}),
        extra.get("ring", {}),
        calibration,
        history,
    )


def load_rig(path: str | os.PathLike[str]) -> RigConfig:
    """Read and check a rig file (see :func:`parse_rig`).

    Raises
    ------
    InputError
        The file is missing or unreadable, or :func:`parse_rig` rejects it.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as err:
        raise InputError(
            f"cannot read rig file {file}: {err.strerror or err}. Check the path."
        ) from None
    return parse_rig(text, source=str(file), base_dir=file.parent)
