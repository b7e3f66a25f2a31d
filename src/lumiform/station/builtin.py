"""The built-in simulated station: what ``lumiform run`` uses with no rig file or recipe.

:func:`builtin_station` makes, on first use, a folder (``lumiform-station/``
in the working folder) holding a rig file of the simulated
photometric-stereo station (:func:`lumiform.station.rigfile.rig_template`:
the seed's camera, 1296 × 966, behind the 4-segment ring), calibrates it as a
user would (``calibrate lights`` from the chrome sphere,
``calibrate reference-plane`` from a chessboard on the base plane with the Z
scale from the 25 mm pyramid) and teaches the demo recipe from five good parts
of the simulated line (:func:`lumiform.station.teach.teach_from_rig`). Later
runs reuse the folder.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from lumiform.station.calibrations import calibrate_lights, calibrate_reference_plane
from lumiform.station.rigfile import write_rig_template
from lumiform.station.teach import teach_from_rig

__all__ = ["BUILTIN_FOLDER", "builtin_station"]

BUILTIN_FOLDER = "lumiform-station"
"""The built-in station's folder (relative to the working folder)."""


def _quiet(_: str) -> None:
    return None


def builtin_station(
    folder: str | os.PathLike[str] = BUILTIN_FOLDER,
    /,
    *,
    progress: Callable[[str], None] = _quiet,
) -> tuple[Path, Path]:
    """The built-in station's rig file and recipe, made (calibrated, taught) on first use.

    Returns
    -------
    rig, recipe : pathlib.Path
        ``<folder>/rig.toml`` and ``<folder>/pyramid-50.toml``.
    """
    base = Path(folder)
    rig = base / "rig.toml"
    recipe = base / "pyramid-50.toml"
    base.mkdir(parents=True, exist_ok=True)
    if not rig.exists():
        progress(f"writing the simulated station {rig}")
        write_rig_template(rig, rig_name="built-in simulated station")
    from lumiform.acquire import load_rig

    config = load_rig(rig)
    if config.calibration.lights is None:
        progress("calibrating the lights (chrome sphere)")
        calibrate_lights(rig, progress=progress)
    if load_rig(rig).calibration.reference_plane is None:
        progress("calibrating the reference plane (chessboard, Z scale from the 25 mm pyramid)")
        calibrate_reference_plane(
            rig, board="9x6", square_mm=5.0, known_height_mm=25.0, progress=progress
        )
    if not recipe.exists():
        progress("teaching the demo recipe from 5 good parts")
        teach_from_rig(
            rig, recipe, count=5, name="pyramid-50 (built-in station)", progress=progress
        )
    return rig, recipe
