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

Every table and key is checked: an unknown backend, table or key, or a value
of the wrong type, raises :class:`~lumiform.errors.InputError` naming the file,
the line and the key, with the valid choices. Omitted keys take the defaults
of :class:`lumiform.sim.PhotometricRig` (simulated rig) or of the SL-120W ring
(geometry of a real one).
"""

from __future__ import annotations

import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


_T_FLOAT, _T_INT, _T_STR, _T_BOOL, _T_LIST, _T_TABLE, _T_STR_OR_LIST = (
    "a number",
    "an integer",
    "a string",
    "true or false",
    "an array",
    "a table",
    "a string or an array",
)


_CAMERA_COMMON = {
    "backend": _T_STR,
    "model": _T_STR,
    "exposure_us": _T_FLOAT,
    "gain_db": _T_FLOAT,
    "pixel_format": _T_STR,
    "trigger_mode": _T_STR,
    "pixel_size_mm": _T_LIST,
}


_CAMERA_KEYS = {
    "simulated": {
        **_CAMERA_COMMON,
        "width_px": _T_INT,
        "height_px": _T_INT,
        "bit_depth": _T_INT,
        "full_well_e": _T_FLOAT,
        "read_noise_e": _T_FLOAT,
        "noise": _T_BOOL,
    },
    "replay": {
        **_CAMERA_COMMON,
        "folder": _T_STR,
        "frame_period_s": _T_FLOAT,
        "bit_depth": _T_INT,
    },
    "opencv": {
        **_CAMERA_COMMON,
        "index": _T_INT,
        "source": _T_STR,
        "api": _T_STR,
        "width_px": _T_INT,
        "height_px": _T_INT,
        "fps": _T_FLOAT,
        "frame_period_s": _T_FLOAT,
    },
    "genicam": {
        **_CAMERA_COMMON,
        "cti": _T_STR,
        "serial_number": _T_STR,
        "device_id": _T_STR,
        "index": _T_INT,
        "trigger_source": _T_STR,
        "trigger_activation": _T_STR,
        "num_buffers": _T_INT,
    },
    "pylon": {
        **_CAMERA_COMMON,
        "serial_number": _T_STR,
        "trigger_source": _T_STR,
        "trigger_activation": _T_STR,
        "num_buffers": _T_INT,
    },
}


_LIGHT_COMMON = {
    "backend": _T_STR,
    "model": _T_STR,
    "n_segments": _T_INT,
    "intensities": _T_LIST,
    "sequence": _T_LIST,
    "delay_us": _T_FLOAT,
    "trigger_width_us": _T_FLOAT,
    "strobe_width_us": _T_FLOAT,
    "frame_period_us": _T_FLOAT,
    "inner_diameter_mm": _T_FLOAT,
    "outer_diameter_mm": _T_FLOAT,
    "working_distance_mm": _T_FLOAT,
    "directions": _T_LIST,
}


_LIGHT_KEYS = {
    "simulated": {**_LIGHT_COMMON, "mode": _T_STR},
    "serial": {
        **_LIGHT_COMMON,
        "port": _T_STR,
        "baudrate": _T_INT,
        "timeout_ms": _T_FLOAT,
        "command_retries": _T_INT,
        "exclusive": _T_BOOL,
        "commands": _T_TABLE,
    },
    "none": _LIGHT_COMMON,
}


_COMMAND_KEYS = dict.fromkeys(SerialCommands().as_dict(), _T_STR)


_SCENE_KEYS = {
    "part": _T_STR,
    "seed": _T_INT,
    "exposure": _T_FLOAT,
    "shadows": _T_BOOL,
    "supersample": _T_INT,
    "part_albedo": _T_FLOAT,
    "base_albedo": _T_FLOAT,
    "sphere_radius_mm": _T_FLOAT,
}


_CAPTURE_KEYS = {
    "timeout_ms": _T_FLOAT,
    "retries": _T_INT,
    "dark_level": _T_FLOAT,
    "min_lit_fraction": _T_FLOAT,
    "saturation_fraction": _T_FLOAT,
    "calibration": _T_STR,
    "sphere_radius_mm": _T_FLOAT,
}


_RIG_KEYS = {"name": _T_STR, "modality": _T_STR}


_TABLES = ("rig", "camera", "light", "scene", "capture", "projector", "patterns", "sl", "ring")


SIM_RING_GAINS = (0.6, 1.0, 2.0)
"""Default ``[ring] gains`` of the simulated colour ring (red, green, blue)."""


MODALITIES = ("photometric_stereo", "structured_light", "color_ring")
"""Values of ``[rig] modality``: the capture sequence a rig runs."""


PROJECTOR_BACKENDS = ("simulated", "window")
"""Projector backends a rig file can name (``window``: full screen on a display)."""


_PROJECTOR_COMMON = {
    "backend": _T_STR,
    "width_px": _T_INT,
    "height_px": _T_INT,
    "refresh_hz": _T_FLOAT,
    "settle_frames": _T_FLOAT,
    "latency_ms": _T_FLOAT,
}


_PROJECTOR_KEYS = {
    "simulated": _PROJECTOR_COMMON,
    "window": {**_PROJECTOR_COMMON, "display": _T_STR, "monitor": _T_INT},
}


_PATTERN_KEYS = {
    "scheme": _T_STR,
    "bits": _T_INT,
    "axis": _T_STR,
    "stripe_px": _T_FLOAT,
    "periods_px": _T_LIST,
    "steps": _T_INT,
    "white_black": _T_BOOL,
}


_SCENE_KEYS_BY_MODALITY = {
    "photometric_stereo": _SCENE_KEYS,
    "structured_light": {"part": _T_STR, "seed": _T_INT, "albedo": _T_FLOAT},
    "color_ring": {"part": _T_STR, "seed": _T_INT},
}


_PS_ONLY_CAPTURE = ("calibration", "sphere_radius_mm")


# the modality each optional table belongs to
_MODALITY_TABLES = {
    "projector": "structured_light",
    "patterns": "structured_light",
    "sl": "structured_light",
    "ring": "color_ring",
}


def _kind_of(tp: type) -> str:
    return {
        float: _T_FLOAT,
        int: _T_INT,
        bool: _T_BOOL,
        str: _T_STR,
        list: _T_LIST,
    }.get(tp, _T_STR_OR_LIST)


def _sl_keys() -> dict[str, str]:
    from lumiform.acquire.sim_modalities import sl_option_types

    return {k: _kind_of(t) for k, t in sl_option_types().items()}


def _ring_keys() -> dict[str, str]:
    from lumiform.acquire.sim_modalities import ring_option_types

    return {k: _kind_of(t) for k, t in ring_option_types().items()}


def _line_of(text: str, table: str, key: str | None = None) -> int | None:
    """1-based line of `key` in `[table]` (or of the table header), if found."""
    current = ""
    header = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")
    for number, line in enumerate(text.splitlines(), start=1):
        match = header.match(line)
        if match:
            current = match.group(1).replace('"', "").replace("'", "")
            if key is None and current == table:
                return number
            continue
        if key is not None and current == table and re.match(rf"^\s*{re.escape(key)}\s*=", line):
            return number
    return None


class _Checker:
    def __init__(self, text: str, source: str) -> None:
        self.text = text
        self.source = source

    def where(self, table: str, key: str | None = None) -> str:
        line = _line_of(self.text, table, key)
        return f"{self.source}, line {line}" if line else self.source

    def table(self, doc: Mapping[str, Any], name: str) -> dict[str, Any]:
        value = doc.get(name, {})
        if not isinstance(value, dict):
            raise InputError(
                f"{self.where(name)}: `{name}` must be a table ([{name}]); got "
                f"{type(value).__name__}."
            )
        return dict(value)

    def keys(self, values: Mapping[str, Any], allowed: Mapping[str, str], table: str, for_: str):
        for key, value in values.items():
            if key not in allowed:
                raise InputError(
                    f"{self.where(table, key)}: unknown key `{table}.{key}`{for_}. Valid keys: "
                    f"{', '.join(sorted(allowed))}."
                )
            kind = allowed[key]
            ok = {
                _T_FLOAT: isinstance(value, int | float) and not isinstance(value, bool),
                _T_INT: isinstance(value, int) and not isinstance(value, bool),
                _T_STR: isinstance(value, str),
                _T_BOOL: isinstance(value, bool),
                _T_LIST: isinstance(value, list),
                _T_TABLE: isinstance(value, dict),
                _T_STR_OR_LIST: isinstance(value, str | list),
            }[kind]
            if not ok:
                raise InputError(
                    f"{self.where(table, key)}: `{table}.{key}` must be {kind}; got {value!r}."
                )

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
    check.keys(rig, _RIG_KEYS, "rig", "")
    modality = rig.get("modality", "photometric_stereo")
    if modality not in MODALITIES:
        raise InputError(
            f"{check.where('rig', 'modality')}: unknown `rig.modality` {modality!r}; valid: "
            f"{', '.join(repr(m) for m in MODALITIES)}."
        )
    rig["modality"] = modality
    for name, owner in _MODALITY_TABLES.items():
        if name in doc and owner != modality:
            raise InputError(
                f"{check.where(name)}: `[{name}]` applies to modality {owner!r}, not "
                f"{modality!r}. Remove it or set `rig.modality = {owner!r}`."
            )
    camera = check.table(doc, "camera")
    cam_backend = check.backend(camera, "camera", CAMERA_BACKENDS, "simulated")
    check.keys(camera, _CAMERA_KEYS[cam_backend], "camera", f" for backend {cam_backend!r}")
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
    check.keys(light, _LIGHT_KEYS[light_backend], "light", f" for backend {light_backend!r}")
    light["backend"] = light_backend
    if "commands" in light:
        check.keys(light["commands"], _COMMAND_KEYS, "light.commands", "")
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
    check.keys(scene, _SCENE_KEYS_BY_MODALITY[modality], "scene", f" for modality {modality!r}")
    if scene and cam_backend != "simulated":
        raise InputError(
            f"{check.where('scene')}: `[scene]` describes the simulator's scene; it cannot "
            f"apply to camera backend {cam_backend!r}. Remove it."
        )
    capture = check.table(doc, "capture")
    check.keys(capture, _CAPTURE_KEYS, "capture", "")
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
        check.keys(
            projector,
            _PROJECTOR_KEYS[proj_backend],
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
        check.keys(patterns, _PATTERN_KEYS, "patterns", "")
        sl = check.table(doc, "sl")
        check.keys(sl, _sl_keys(), "sl", " (the simulated structured-light rig)")
        if sl and cam_backend != "simulated":
            raise InputError(
                f"{check.where('sl')}: `[sl]` sets up the simulated structured-light rig; it "
                f"cannot apply to camera backend {cam_backend!r}. Remove it."
            )
        extra = {"projector": projector, "patterns": patterns, "sl": sl}
    elif modality == "color_ring":
        ring = check.table(doc, "ring")
        check.keys(ring, _ring_keys(), "ring", "")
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
