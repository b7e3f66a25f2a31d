"""The station: calibrate once, then capture → reconstruct → inspect → store → report.

Public API (what the command line and the web UI call):

* :mod:`~lumiform.station.rigfile` — the rig file as the single source of
  set-up and calibration: :func:`update_calibration`, :func:`rig_status`.
"""

from __future__ import annotations

from lumiform.station.rigfile import (
    CalibrationStatus,
    RigStatus,
    check_calibrations,
    rig_status,
    rig_template,
    software_version,
    update_calibration,
    write_rig_template,
)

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
