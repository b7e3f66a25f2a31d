r"""The rig file as a station's single source of set-up and calibration.

* :func:`update_calibration` writes one ``[calibration.<kind>]`` table
  (:mod:`lumiform.acquire.rig_calibration`) into ``rig.toml`` atomically,
  moving the calibration it replaces to ``[[history]]``; the rest of the file,
  comments included, is kept as written (tomlkit edits the document in place).
  The new file is checked with :func:`lumiform.acquire.load_rig`'s parser
  before it replaces the old, so a bad calibration never lands.
* :func:`rig_status` says, per calibration the rig's modality needs, whether it
  is there, how old it is and whether it is stale (``[rig]
  max_calibration_age_days``), with the command that makes or renews it.
* :func:`rig_template` is the text of a starter rig file (the simulated
  station by default).

Web API: ``rig_status(path).to_dict()`` is what a status page shows.
"""

from __future__ import annotations

import datetime as _dt
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomlkit

from lumiform import __version__
from lumiform.acquire.rig_calibration import (
    CALIBRATE_COMMANDS,
    REQUIRED,
    SECTIONS,
    calibration_age_days,
    section_hash,
)
from lumiform.acquire.rig_config import RigConfig, load_rig, parse_rig
from lumiform.errors import InputError
from lumiform.io import atomic_write_bytes

__all__ = [
    "CalibrationStatus",
    "RigStatus",
    "check_calibrations",
    "rig_status",
    "rig_template",
    "software_version",
    "update_calibration",
    "write_rig_template",
]


def software_version() -> str:
    """``"lumiform <version>"``, as every calibration and record states it."""
    return f"lumiform {__version__}"


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except OSError as err:
        raise InputError(
            f"cannot read rig file {path}: {err.strerror or err}. Check the path, or write a "
            f"starter rig file with `lumiform rig init {path}`."
        ) from None


def _toml_value(value: Any) -> Any:
    """Plain values tomlkit can write (tuples to lists, numpy scalars to Python)."""
    if isinstance(value, Mapping):
        return {str(k): _toml_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_toml_value(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        return value.item()
    return value


def update_calibration(
    path: str | os.PathLike[str],
    kind: str,
    values: Mapping[str, Any],
    /,
    *,
    method: str = "",
    source: str = "",
    now: _dt.datetime | None = None,
) -> str:
    r"""Write calibration `kind` into the rig file, keeping the previous one in the history.

    Parameters
    ----------
    path : path
        The rig file (``rig.toml``); it must exist and be valid.
    kind : str
        One of :data:`lumiform.acquire.rig_calibration.SECTIONS`.
    values : mapping
        The calibration's values (``pixel_size_mm``, ``directions``, …) without
        ``date``/``software``/``method``/``source``, which are added here.
    method, source : str, keyword-only
        How and from what it was measured (recorded).
    now : datetime, keyword-only, optional
        The calibration's date (default: now, UTC, to the second).

    Returns
    -------
    str
        The new calibration's hash (:func:`~lumiform.acquire.rig_calibration.section_hash`).

    Raises
    ------
    InputError
        The rig file is missing or invalid, `kind` is unknown, or the values do
        not validate (nothing is written then).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     rig = write_rig_template(pathlib.Path(d) / "rig.toml")
    ...     h = update_calibration(rig, "reference_plane", {"pixel_size_mm": [0.075, 0.075]})
    ...     h2 = update_calibration(rig, "reference_plane", {"pixel_size_mm": [0.076, 0.075]})
    ...     cfg = load_rig(rig)
    >>> cfg.calibration.reference_plane.pixel_size_mm, len(cfg.history), h != h2
    ((0.076, 0.075), 1, True)
    """
    if kind not in SECTIONS:
        raise InputError(f"unknown calibration {kind!r}; valid: {', '.join(SECTIONS)}.")
    file = Path(path)
    text = _read_text(file)
    load_rig(file)  # the file as it is must be valid before it is changed
    doc = tomlkit.parse(text)
    when = (now or _dt.datetime.now(_dt.UTC)).astimezone(_dt.UTC).replace(microsecond=0)
    table = tomlkit.table()
    table.add("date", when)
    table.add("software", software_version())
    if method:
        table.add("method", method)
    if source:
        table.add("source", source)
    for key, value in values.items():
        if value is not None:
            table.add(key, _toml_value(value))
    calibration = doc.get("calibration")
    if calibration is None:
        calibration = tomlkit.table(is_super_table=True)
        doc.add("calibration", calibration)
    old = calibration.get(kind)
    if old is not None:
        history = doc.get("history")
        if history is None:
            history = tomlkit.aot()
            doc.append("history", history)
        entry = tomlkit.table()
        entry.add("section", kind)
        entry.add("replaced", when)
        entry.add("values", old.unwrap() if hasattr(old, "unwrap") else dict(old))
        history.append(entry)
        calibration[kind] = table
    else:
        calibration.add(kind, table)
    new_text = tomlkit.dumps(doc)
    config = parse_rig(new_text, source=str(file), base_dir=file.parent)
    section = getattr(config.calibration, kind)
    atomic_write_bytes(file, new_text.encode("utf-8"))
    return section_hash(section)


@dataclass(frozen=True)
class CalibrationStatus:
    """One calibration of a rig: needed, present, how old, stale.

    Attributes
    ----------
    kind : str
    required : bool
        The rig's modality needs it to reconstruct.
    present : bool
    date : str or None
        ISO 8601 UTC.
    age_days : float or None
    stale : bool
        Older than ``max_calibration_age_days``.
    sha256 : str or None
    summary : str
        The key values, for a person.
    command : str
        What makes or renews it.
    """

    kind: str
    required: bool
    present: bool
    date: str | None
    age_days: float | None
    stale: bool
    sha256: str | None
    summary: str
    command: str

    @property
    def problem(self) -> str | None:
        """``"missing"``, ``"stale"`` or None."""
        if self.required and not self.present:
            return "missing"
        return "stale" if self.stale else None


@dataclass(frozen=True)
class RigStatus:
    """What ``lumiform rig show`` prints (and a web status page shows)."""

    path: str
    name: str
    modality: str
    max_calibration_age_days: float | None
    calibrations: tuple[CalibrationStatus, ...]
    history: tuple[dict[str, str], ...] = field(default_factory=tuple)
    devices: dict[str, str] = field(default_factory=dict)

    @property
    def problems(self) -> list[str]:
        """One line per missing or stale calibration, naming the fix."""
        out = []
        for c in self.calibrations:
            if c.problem == "missing":
                out.append(
                    f"{c.kind}: missing (the rig cannot be reconstructed): run `{c.command}`"
                )
            elif c.problem == "stale":
                out.append(
                    f"{c.kind}: {c.age_days:.1f} days old, more than max_calibration_age_days = "
                    f"{self.max_calibration_age_days:g}: run `{c.command}`"
                )
        return out

    @property
    def ready(self) -> bool:
        """Every needed calibration is present (stale ones still count)."""
        return not any(c.problem == "missing" for c in self.calibrations)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "path": self.path,
            "name": self.name,
            "modality": self.modality,
            "max_calibration_age_days": self.max_calibration_age_days,
            "devices": dict(self.devices),
            "ready": self.ready,
            "problems": self.problems,
            "calibrations": [{**c.__dict__, "problem": c.problem} for c in self.calibrations],
            "history": [dict(h) for h in self.history],
        }


def _summary(kind: str, sec: Any) -> str:
    if kind == "camera":
        return f"fx {sec.fx_px:.1f} px, fy {sec.fy_px:.1f} px, RMS {sec.rms_px:.3f} px"
    if kind == "reference_plane":
        dx, dy = sec.pixel_size_mm
        return f"{dx:.5f} × {dy:.5f} mm/px, Z scale {sec.z_scale:.4f}"
    if kind == "lights":
        return f"{len(sec.directions)} directions, circle RMS {sec.circle_rms_px:.2f} px"
    if kind == "ring":
        return f"gains {', '.join(f'{g:.3f}' for g in sec.gains)}, residual {sec.residual_rms:.4f}"
    if kind == "procam":
        return f"stereo RMS {sec.stereo_rms_px:.3f} px, {sec.views} poses"
    return f"L {sec.L_mm:.1f} mm, t {sec.t_mm:.1f} mm, d {sec.d_mm:.1f} mm"


def rig_status(
    config: RigConfig | str | os.PathLike[str], /, *, now: _dt.datetime | None = None
) -> RigStatus:
    """The calibrations of a rig file: needed, present, age, stale, and the fix.

    Parameters
    ----------
    config : RigConfig or path
        A loaded rig file, or its path.
    now : datetime, keyword-only, optional
        Reference time for the ages (default: now).
    """
    cfg = config if isinstance(config, RigConfig) else load_rig(config)
    required = REQUIRED.get(cfg.modality, ())
    max_age = cfg.max_calibration_age_days
    rows = []
    for kind in SECTIONS:
        sec = getattr(cfg.calibration, kind)
        is_required = kind in required
        if sec is None and not is_required:
            continue
        command = CALIBRATE_COMMANDS[kind].format(rig=cfg.source)
        if sec is None:
            rows.append(
                CalibrationStatus(kind, is_required, False, None, None, False, None, "—", command)
            )
            continue
        age = calibration_age_days(sec, now=now)
        rows.append(
            CalibrationStatus(
                kind=kind,
                required=is_required,
                present=True,
                date=sec.date.astimezone(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
                age_days=age,
                stale=max_age is not None and age > max_age,
                sha256=section_hash(sec),
                summary=_summary(kind, sec),
                command=command,
            )
        )
    history = tuple(
        {
            "section": h.section,
            "replaced": h.replaced.isoformat(),
            "sha256": section_hash(h.values),
        }
        for h in cfg.history
    )
    devices = {
        "camera": str(cfg.camera.get("backend", "")),
        "light": str(cfg.light.get("backend")),
    }
    return RigStatus(
        path=cfg.source,
        name=str(cfg.rig.get("name", "")),
        modality=cfg.modality,
        max_calibration_age_days=max_age,
        calibrations=tuple(rows),
        history=history,
        devices=devices,
    )


def check_calibrations(status: RigStatus, /, *, strict: bool = False) -> list[str]:
    """Raise for a missing calibration (or a stale one with `strict`); return the warnings.

    Raises
    ------
    InputError
        One line naming the calibration and the command that makes it.
    """
    missing = [c for c in status.calibrations if c.problem == "missing"]
    stale = [c for c in status.calibrations if c.problem == "stale"]
    if missing:
        c = missing[0]
        raise InputError(
            f"{status.path}: the rig has no {c.kind} calibration, which a {status.modality} "
            f"station needs; run `{c.command}`."
        )
    lines = [p for p in status.problems]
    if stale and strict:
        raise InputError(f"{status.path}: stale calibration (--strict): {lines[0]}.")
    return lines


_TEMPLATE = """\
# A lumiform station: its devices and, below them, their calibrations.
# `lumiform calibrate … --rig {name}` writes [calibration.*]; `lumiform rig show {name}`
# shows them.

[rig]
name = "{rig_name}"
modality = "photometric_stereo"
max_calibration_age_days = 30.0

[camera]
backend = "simulated"            # a camera behind a 4-segment ring light (seed 002's station)
width_px = {width_px}
height_px = {height_px}
pixel_size_mm = [{px}, {px}]   # the simulator's truth; the calibration measures it
bit_depth = 12
exposure_us = 10000.0

[light]
backend = "simulated"

[scene]
part = "pyramid-50"
seed = 0
supersample = 1
shadows = false                  # on this ring the seed pyramid casts no shadow on itself

[capture]
calibration = "none"             # lights come from [calibration.lights], not a sphere per part
"""


def rig_template(
    *,
    name: str = "rig.toml",
    rig_name: str = "simulated station",
    width_px: int = 1296,
    height_px: int = 966,
    pixel_size_mm: float = 0.075,
) -> str:
    """The text of a starter rig file: the simulated photometric-stereo station.

    The default camera is the seed's (Basler acA1300-30gm, 1296 × 966) seeing
    a 97 × 72 mm field; a smaller grid over the same field is quicker (tests).
    """
    return _TEMPLATE.format(
        name=name, rig_name=rig_name, width_px=width_px, height_px=height_px, px=pixel_size_mm
    )


def write_rig_template(
    path: str | os.PathLike[str],
    /,
    *,
    rig_name: str = "simulated station",
    overwrite: bool = False,
    **camera: Any,
) -> Path:
    """Write :func:`rig_template` to `path` (atomically); refuse to replace a file.

    `camera` takes ``width_px``, ``height_px`` and ``pixel_size_mm`` of
    :func:`rig_template`.
    """
    file = Path(path)
    if file.exists() and not overwrite:
        raise InputError(
            f"{file} already exists; choose another name, or remove it to start afresh."
        )
    text = rig_template(name=file.name, rig_name=rig_name, **camera)
    parse_rig(text, source=str(file))
    atomic_write_bytes(file, text.encode("utf-8"))
    return file
