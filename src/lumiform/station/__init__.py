"""The station: calibrate once, then capture → reconstruct → inspect → store → report.

A thin layer over :mod:`lumiform.pipeline`, :mod:`lumiform.acquire`,
:mod:`lumiform.inspect` and :mod:`lumiform.store`; only the command line (and
the web UI, ``lumiform.station.web``) import it. Everything a user interface
needs is a function or class here; each returns frozen records with a
``to_dict()`` for JSON.

Rig file and calibrations (:mod:`~lumiform.station.rigfile`,
:mod:`~lumiform.station.calibrations`)
    ``rig_status(rig) -> RigStatus`` (calibrations needed, present, age,
    stale, the command that fixes each), ``update_calibration(rig, kind,
    values)``, ``calibrate_lights(rig)``, ``calibrate_reference_plane(rig,
    board=, square_mm=, known_height_mm=)``, ``calibrate_ring_into_rig``,
    ``calibrate_camera_into_rig``, ``write_rig_template(path)``.

Teaching and recipes (:mod:`~lumiform.station.teach`, :mod:`~lumiform.station.recipes`)
    ``teach(sources, out) -> TeachResult`` (``.proposals``: the table),
    ``teach_from_rig(rig, out, count=)``, ``check_recipe(recipe, rig=,
    scan=) -> RecipeCheck``, ``recipe_versions(recipe)``,
    ``load_recipe_version(recipe, hash)``, ``draw_recipe(recipe, png)``.

Production (:mod:`~lumiform.station.run`, :mod:`~lumiform.station.repeat`)
    ``Station(rig=, recipe=, store=, …)`` with ``run_part()``,
    ``run(count, on_part=callback, stop=threading.Event()) -> RunSummary``
    (one ``PartRecord`` per verdict through the callback; ``stop.set()`` from
    any thread ends the run between two parts) and ``repeat(n, part_id=) ->
    RepeatabilityStudy``; ``studies_in(rows)`` rebuilds studies from the
    store; ``builtin_station()`` is the simulated station with its taught
    demo recipe.
"""

from __future__ import annotations

from lumiform.station.builtin import BUILTIN_FOLDER, builtin_station
from lumiform.station.calibrations import (
    CalibrationOutcome,
    calibrate_camera_into_rig,
    calibrate_lights,
    calibrate_reference_plane,
    calibrate_ring_into_rig,
)
from lumiform.station.recipes import (
    RecipeCheck,
    RecipeVersion,
    archive_recipe,
    check_recipe,
    draw_recipe,
    load_recipe_version,
    recipe_versions,
)
from lumiform.station.repeat import (
    RepeatabilityRow,
    RepeatabilityStudy,
    repeatability_study,
    studies_in,
)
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
from lumiform.station.run import PartRecord, RunSummary, Station
from lumiform.station.teach import Proposal, TeachResult, teach, teach_from_rig, teach_heightmaps

__all__ = [
    "BUILTIN_FOLDER",
    "CalibrationOutcome",
    "CalibrationStatus",
    "PartRecord",
    "Proposal",
    "RecipeCheck",
    "RecipeVersion",
    "RepeatabilityRow",
    "RepeatabilityStudy",
    "RigStatus",
    "RunSummary",
    "Station",
    "TeachResult",
    "archive_recipe",
    "builtin_station",
    "calibrate_camera_into_rig",
    "calibrate_lights",
    "calibrate_reference_plane",
    "calibrate_ring_into_rig",
    "check_calibrations",
    "check_recipe",
    "draw_recipe",
    "load_recipe_version",
    "recipe_versions",
    "repeatability_study",
    "rig_status",
    "rig_template",
    "software_version",
    "studies_in",
    "teach",
    "teach_from_rig",
    "teach_heightmaps",
    "update_calibration",
    "write_rig_template",
]
