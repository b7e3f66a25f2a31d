"""The calibrations a scan carries, as every reconstruction reads them.

``lumiform capture --rig rig.toml`` copies the rig file's calibrations into
``scan.toml`` as ``[rig_calibration.<kind>]``, each with its ``sha256``
(:func:`lumiform.acquire.capture.with_rig_calibration`). This module reads
them back for the reconstructions (:mod:`lumiform.pipeline.ps`,
:mod:`~lumiform.pipeline.ring`, :mod:`~lumiform.pipeline.sl`): what they
used and where it came from goes into the height map's ``meta``
(``calibration``), and an explicit option that overrides a calibration is
recorded there too (``overrides``). A scan that lacks a calibration its
modality needs gets a :class:`~lumiform.errors.CalibrationError` naming the
``lumiform calibrate`` command that makes it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from lumiform.errors import CalibrationError
from lumiform.types import Scan

__all__ = ["calibration_hashes", "missing_calibration", "rig_calibration", "rig_file_of"]

_COMMANDS = {
    "reference_plane": "lumiform calibrate reference-plane --rig {rig} --board 9x6 --square-mm 5",
    "lights": "lumiform calibrate lights --rig {rig}",
    "ring": "lumiform calibrate ring RING_SCAN --rig {rig}",
    "sl_reference": "lumiform calibrate reference-plane --rig {rig}",
    "camera": "lumiform calibrate camera PHOTOS… --board 9x6 --square-mm 25 --rig {rig}",
    "procam": "lumiform calibrate procam CAPTURES --projector WxH --board 9x7 --square-mm 75 "
    "--rig {rig}",
}

_WHAT = {
    "reference_plane": "no camera pixel size on the base plane",
    "lights": "no light calibration",
    "ring": "no colour-ring calibration",
    "sl_reference": "no structured-light reference-plane model (L, t, d)",
    "camera": "no camera calibration",
    "procam": "no projector–camera calibration",
}


def rig_file_of(scan: Scan, /) -> str:
    """The rig file a scan was captured with (``"rig.toml"`` when it does not say)."""
    acq = scan.meta.get("acquisition")
    name = acq.get("rig_file") if isinstance(acq, Mapping) else None
    return str(name) if name else "rig.toml"


def rig_calibration(scan: Scan, kind: str, /) -> Mapping[str, Any] | None:
    """The ``[rig_calibration.<kind>]`` table of a scan, or None."""
    tables = scan.meta.get("rig_calibration")
    if not isinstance(tables, Mapping):
        return None
    table = tables.get(kind)
    return table if isinstance(table, Mapping) else None


def calibration_hashes(scan: Scan, /) -> dict[str, str]:
    """``{kind: sha256}`` of every rig calibration the scan carries."""
    tables = scan.meta.get("rig_calibration")
    if not isinstance(tables, Mapping):
        return {}
    return {
        str(k): str(v["sha256"])
        for k, v in tables.items()
        if isinstance(v, Mapping) and "sha256" in v
    }


def missing_calibration(scan: Scan, kind: str, /, *, also: str = "") -> CalibrationError:
    """The error for a scan that lacks calibration `kind`: what is missing and the command.

    Examples
    --------
    >>> from lumiform.types import Scan
    >>> import numpy as np
    >>> err = missing_calibration(Scan({"part": np.zeros((3, 2, 2))}, {}), "lights")
    >>> str(err).split(":")[0]
    'the scan has no light calibration'
    """
    rig = rig_file_of(scan)
    command = _COMMANDS[kind].format(rig=rig)
    return CalibrationError(
        f"the scan has {_WHAT[kind]}: its rig file {rig} holds no [calibration.{kind}]"
        f"{also}. Run `{command}`, then capture the scan again (or pass the value as an "
        "option, which is recorded in the result)."
    )
