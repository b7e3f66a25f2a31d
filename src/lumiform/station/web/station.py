"""The station behind the web pages: its rig, recipe, results store, run loop and live view.

:class:`WebStation` is what the routes call. It inspects a part the way
``lumiform inspect`` does — capture a scan on the rig, write it to the data
folder, :func:`lumiform.pipeline.inspect_source` — then records the result in
the results store, writes the part's pictures (:mod:`.pictures`) and pushes the
verdict to the event stream before the report (HTML) is written off the
critical path.

With no rig file the station is the **simulated station**: the simulated
photometric-stereo rig at :data:`SIM_RIG` (an 80 × 80 mm field at 0.2 mm per
pixel, a third of the seed camera's pixels, so a part takes seconds on two
cores), the built-in recipe :data:`SIM_RECIPE` for the seed's 50 × 50 × 25 mm
pyramid, and a mix of parts: every fourth is the 12.5 mm pyramid, which the
recipe rejects for its height (``height: 12.5 mm below the lower limit``).

The run loop here is a thin adapter — start, stop after the current part,
count — so the pages work before the station package's production loop
(``lumiform run``) is wired in; it calls the same :meth:`WebStation.inspect_part`
a single inspection does.
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from lumiform.errors import InputError, LumiformError
from lumiform.inspect import InspectionResult, Recipe
from lumiform.sim import OrthographicCamera, PhotometricRig
from lumiform.station.web.audit import AuditLog
from lumiform.station.web.config import ServeConfig
from lumiform.station.web.events import EventHub
from lumiform.station.web.paths import DataFolder
from lumiform.store import StoredInspection, open_store
from lumiform.store.sql import Store

__all__ = [
    "SIM_PARTS",
    "SIM_RECIPE",
    "SIM_RIG",
    "StationBusyError",
    "WebStation",
    "part_summary",
    "sim_recipe",
]

#: The simulated station's rig: 400 × 400 pixels of 0.2 mm (an 80 × 80 mm field).
SIM_RIG = PhotometricRig(camera=OrthographicCamera(400, 400, (0.2, 0.2)), supersample=2)

#: Library parts the simulated station puts under the camera, in turn.
SIM_PARTS = ("pyramid-50", "pyramid-50", "pyramid-50", "pyramid-50-low")

_SIM_RECIPE = """\
name = "pyramid-50 (simulated station)"
description = "lumiform serve's built-in station: the seed's 50 x 50 x 25 mm pyramid"

[rig]
modality = "photometric_stereo"
pixel_size_mm = [{dx}, {dy}]
resolution_px = [{width}, {height}]

[level]
method = "plane"

[[measurement]]
name = "height"
tool = "height"
unit = "mm"
nominal = 25.0
tol = 0.25

[[measurement]]
name = "width"
tool = "width"
unit = "mm"
nominal = 50.0
tol = 0.5

[[measurement]]
name = "length"
tool = "length"
unit = "mm"
nominal = 50.0
tol = 0.5

[[measurement]]
name = "apex step"
tool = "step_height"
unit = "mm"
nominal = 23.0
tol = 0.3
region_mm = [-3, -3, 3, 3]
reference_region_mm = [-38, -38, -30, -30]
"""


def sim_recipe(rig: PhotometricRig = SIM_RIG) -> str:
    """The simulated station's built-in recipe (TOML) for the simulated rig `rig`."""
    cam = rig.camera
    dx, dy = cam.pixel_size_mm
    return _SIM_RECIPE.format(dx=dx, dy=dy, width=cam.width_px, height=cam.height_px)


#: The built-in recipe of :data:`SIM_RIG`.
SIM_RECIPE = sim_recipe()

#: Where the built-in recipe is written in the data folder.
SIM_RECIPE_FILE = "recipes/simulated-pyramid-50.toml"

#: Parts kept for the Run page's strip.
RECENT = 20


class StationBusyError(LumiformError):
    """The rig is in use (a run, another capture): the server answers 409."""


_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_name(text: str) -> str:
    """`text` as a file-name part: letters, digits, ``.``, ``_``, ``-`` (at most 48).

    Examples
    --------
    >>> safe_name("../P 42/ä")
    'P_42_'
    """
    return _SAFE.sub("_", str(text)).lstrip("._")[:48] or "part"


def check_part_id(part_id: str) -> str:
    """A part id as typed by an operator: 1–64 printable characters, no control codes."""
    text = str(part_id).strip()
    if not text or len(text) > 64 or any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise InputError(
            f"a part id is 1 to 64 printable characters; got {part_id!r}. Type the id "
            "from the part's label or leave it empty for the station's counter."
        )
    return text


def part_summary(row: StoredInspection, *, folder: DataFolder | None = None) -> dict[str, Any]:
    """What the pages and the event stream show of a stored part.

    ``id``, ``time``, ``part_id``, ``verdict``, ``ok`` (PASS), ``reasons``,
    ``recipe_name``, ``recipe_hash``, ``measurements``, ``n_defects``, the
    ``pictures`` URLs (None when the part has none) and its ``report`` URL.
    """
    payload = row.payload
    judgements = payload.get("judgements", [])
    reasons = [f"{j['name']}: {j['reason']}" for j in judgements if not j.get("passed", True)]
    pictures = None
    name = _preview_name(row)
    if folder is not None and name is not None:
        try:
            folder.path(f"previews/{name}/height.png")
        except InputError:
            pictures = None
        else:
            base = f"/api/results/{row.id}/pictures"
            has_dev = _exists(folder, f"previews/{name}/deviation.png")
            pictures = {
                "height": f"{base}/height.png",
                "deviation": f"{base}/deviation.png" if has_dev else None,
                "overlay": f"{base}/overlay.json",
            }
    return {
        "id": row.id,
        "time": row.time,
        "part_id": row.part_id,
        "verdict": row.verdict,
        "ok": row.verdict == "PASS",
        "reasons": reasons,
        "recipe_name": row.recipe_name,
        "recipe_hash": row.recipe_hash,
        "measurements": payload.get("measurements", {}),
        "n_defects": len(payload.get("defects", [])),
        "pictures": pictures,
        "report": f"/results/{row.id}/report" if row.report_path else None,
        "timings": payload.get("meta", {}).get("station_timings_s"),
    }


def _exists(folder: DataFolder, relative: str) -> bool:
    try:
        folder.path(relative)
    except InputError:
        return False
    return True


def _preview_name(row: StoredInspection) -> str | None:
    """The pictures folder of a row: its scan folder's name (``scans/<name>``)."""
    if not row.scan_path:
        return None
    name = Path(row.scan_path).name
    return name if name and safe_name(name) == name else None


@dataclass
class RunState:
    """The run loop's state (the Run page's Start/Stop)."""

    state: str = "idle"  # idle, running, stopping
    target: int | None = None
    done: int = 0
    started: str | None = None
    started_by: str = ""
    error: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dict(self.__dict__)


class WebStation:
    """One station: rig, recipe, store, run loop, live view (see the module documentation).

    Parameters
    ----------
    config : ServeConfig
        Prepared (:meth:`ServeConfig.prepare`).
    hub : EventHub
    audit : AuditLog
    """

    def __init__(self, config: ServeConfig, *, hub: EventHub, audit: AuditLog) -> None:
        self.config = config
        self.folder = DataFolder(config.data_dir)
        self.hub = hub
        self.audit = audit
        self.simulated = config.rig_file is None
        self.sim_rig: PhotometricRig = config.sim_rig if config.sim_rig is not None else SIM_RIG
        self._rig_lock = threading.Lock()  # one capture at a time: there is one rig
        self._state_lock = threading.Lock()
        self.recipe_path, self.recipe = self._load_recipe()
        self.run = RunState()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reports: ThreadPoolExecutor | None = None  # made on first use, again after close
        self._pending_reports: set[int] = set()
        self.counters_since = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
        self._sequence = 0
        self._live_rig: Any = None
        with self.store() as store:  # create it, and check it is a results store
            self._sequence = store.count()
        self.next_part_id: str | None = None

    # ------------------------------------------------------------------ set-up

    def _load_recipe(self) -> tuple[Path, Recipe]:
        from lumiform.store import read_recipe

        if self.config.recipe_file is not None:
            return self.config.recipe_file, read_recipe(self.config.recipe_file)
        if not self.simulated:
            raise InputError(
                "a station with a rig file needs a recipe: pass --recipe part.toml "
                "(`lumiform teach` makes one from good parts)."
            )
        path = self.folder.root / SIM_RECIPE_FILE
        text = sim_recipe(self.sim_rig)
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            from lumiform.io import atomic_write_bytes

            atomic_write_bytes(path, text.encode("utf-8"))
        return path, read_recipe(path)

    @contextlib.contextmanager
    def store(self, *, readonly: bool = False) -> Iterator[Store]:
        """The results store, opened for one use."""
        with open_store(self.config.store_location, readonly=readonly) as store:
            yield store

    def close(self) -> None:
        """Stop the run loop and finish the reports being written."""
        self._stop.set()
        thread = self._thread
        if thread is not None:
            thread.join(timeout=120)
        with self._state_lock:
            reports, self._reports = self._reports, None
        if reports is not None:
            reports.shutdown(wait=True)

    # ------------------------------------------------------------------ status

    def rig_status(self) -> dict[str, Any]:
        """What the rig is: name, modality, camera, lights, calibrations (for ``/api/rig``)."""
        if self.simulated:
            cam = self.sim_rig.camera
            return {
                "name": "simulated station",
                "simulated": True,
                "source": None,
                "modality": "photometric_stereo",
                "camera": {
                    "model": "simulated orthographic",
                    "resolution_px": [cam.width_px, cam.height_px],
                    "pixel_size_mm": list(cam.pixel_size_mm),
                    "bit_depth": cam.bit_depth,
                },
                "lights": {"kind": "segmented_ring", "n_segments": self.sim_rig.ring.n_segments},
                "parts": list(SIM_PARTS),
                "busy": self._rig_lock.locked(),
            }
        from lumiform.acquire import load_rig

        assert self.config.rig_file is not None
        config = load_rig(self.config.rig_file)
        return {
            "name": str(config.rig.get("name", "") or self.config.rig_file.stem),
            "simulated": False,
            "source": str(self.config.rig_file),
            "modality": str(config.rig.get("modality", "photometric_stereo")),
            "camera": dict(config.camera),
            "lights": dict(config.light),
            "busy": self._rig_lock.locked(),
        }

    def recipe_info(self) -> dict[str, Any]:
        """The recipe in use: name, hash, file, measurements and rules."""
        r = self.recipe
        return {
            "name": r.name,
            "hash": r.content_hash,
            "file": self.folder.relative(self.recipe_path)
            if self.recipe_path.is_relative_to(self.folder.root)
            else str(self.recipe_path),
            "description": r.description,
            "measurements": [
                {
                    "name": m.name,
                    "tool": m.tool,
                    "unit": m.unit,
                    "nominal": m.nominal,
                    "lower": m.lower,
                    "upper": m.upper,
                    "region_mm": None if m.region_mm is None else list(m.region_mm),
                }
                for m in r.measurements
            ],
            "defect_rules": [
                {
                    "name": d.name,
                    "kinds": list(d.kinds),
                    "max_count": d.max_count,
                    "region_mm": None if d.region_mm is None else list(d.region_mm),
                }
                for d in r.defect_rules
            ],
        }

    def counters(self) -> dict[str, Any]:
        """Parts, OK, NG and yield since the counters were last reset."""
        with self.store() as store:
            total = store.count(since=self.counters_since)
            ok = store.count(since=self.counters_since, verdict="PASS")
        return {
            "since": self.counters_since,
            "total": total,
            "ok": ok,
            "ng": total - ok,
            "yield_pct": None if total == 0 else round(100.0 * ok / total, 2),
        }

    def reset_counters(self) -> dict[str, Any]:
        """Start counting again from now (a new shift)."""
        self.counters_since = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
        return self.counters()

    def recent(self, n: int = RECENT) -> list[dict[str, Any]]:
        """The newest `n` parts, newest first."""
        with self.store() as store:
            rows = store.query(newest_first=True, limit=n)
        return [part_summary(r, folder=self.folder) for r in rows]

    def snapshot(self) -> dict[str, Any]:
        """Everything the Run page shows when it opens."""
        recent = self.recent()
        return {
            "run": self.run.as_dict(),
            "counters": self.counters(),
            "recent": recent,
            "last": recent[0] if recent else None,
            "recipe": {"name": self.recipe.name, "hash": self.recipe.content_hash},
            "next_part_id": self.next_part_id,
        }

    # ------------------------------------------------------------------ one part

    def _new_part_id(self, part_id: str | None) -> str:
        if part_id is not None:
            return check_part_id(part_id)
        with self._state_lock:
            if self.next_part_id is not None:
                chosen, self.next_part_id = self.next_part_id, None
                return chosen
        return f"P-{self._sequence + 1:06d}"

    def _open_rig(self, sequence: int, part: str | None) -> tuple[Any, str | None]:
        from lumiform.acquire import load_rig, open_rig, simulated_rig

        if self.simulated:
            name = part or SIM_PARTS[(sequence - 1) % len(SIM_PARTS)]
            if name not in set(SIM_PARTS):
                raise InputError(
                    f"the simulated station has the parts {sorted(set(SIM_PARTS))}; got {name!r}."
                )
            return simulated_rig(name, rig=self.sim_rig, seed=sequence), name
        if part is not None:
            raise InputError("`part` chooses a simulated part; this station has a real rig.")
        assert self.config.rig_file is not None
        return open_rig(load_rig(self.config.rig_file)), None

    def inspect_part(
        self, *, part_id: str | None = None, part: str | None = None, who: str = "local"
    ) -> dict[str, Any]:
        """Capture, inspect, record and picture one part; push its verdict.

        Parameters
        ----------
        part_id : str, optional
            The part's id (the next id typed on the Run page, else ``P-000123``).
        part : str, optional
            Simulated station only: which library part (one of :data:`SIM_PARTS`).
        who : str
            For the record's provenance.

        Returns
        -------
        dict
            :func:`part_summary` of the stored part.

        Raises
        ------
        StationBusyError
            Another capture holds the rig.
        InputError, DeviceError
            A bad part, a capture or inspection that failed (nothing is recorded).
        """
        if not self._rig_lock.acquire(blocking=False):
            raise StationBusyError("the rig is busy with another part; wait, or stop the run.")
        try:
            return self._inspect_locked(part_id=part_id, part=part, who=who)
        finally:
            self._rig_lock.release()

    def _inspect_locked(
        self, *, part_id: str | None, part: str | None, who: str
    ) -> dict[str, Any]:
        from lumiform.acquire import capture_scan
        from lumiform.pipeline import inspect_source

        t0 = time.perf_counter()
        sequence = self._sequence + 1
        pid = self._new_part_id(part_id)
        rig, part_name = self._open_rig(sequence, part)
        stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S-%f")
        name = f"{stamp}-{safe_name(pid)}"
        scan_rel = f"scans/{name}"
        with rig:
            capture_scan(rig, self.folder.root / scan_rel)
        t1 = time.perf_counter()
        result, hm, scan = inspect_source(self.folder.root / scan_rel, self.recipe)
        verdict_at = time.time()
        t2 = time.perf_counter()
        timings = {"capture": round(t1 - t0, 4), "inspect": round(t2 - t1, 4)}
        meta = {
            **dict(result.meta),
            "part_id": pid,
            "station": "simulated" if self.simulated else str(self.config.rig_file),
            "simulated_part": part_name,
            "operator": who,
        }
        result = dataclasses.replace(result, meta=meta)
        self._write_pictures(name, result, hm)
        t3 = time.perf_counter()
        timings["pictures"] = round(t3 - t2, 4)
        report_rel = f"reports/{name}.html"
        stored = dataclasses.replace(result, meta={**meta, "station_timings_s": timings})
        with self.store() as store:
            row_id = store.add(stored, part_id=pid, scan_path=scan_rel, report_path=report_rel)
            row = store.get(row_id)
        self._sequence = sequence
        t4 = time.perf_counter()
        timings["store"] = round(t4 - t3, 4)
        timings["cycle"] = round(t4 - t0, 4)
        summary = part_summary(row, folder=self.folder)
        summary["timings"] = timings
        summary["report_pending"] = True
        summary["verdict_at"] = verdict_at
        self.hub.publish("verdict", summary)
        self._pending_reports.add(row_id)
        with self._state_lock:
            if self._reports is None:
                self._reports = ThreadPoolExecutor(1, thread_name_prefix="lumiform-report")
            reports = self._reports
        reports.submit(self._keep_map, name, hm)
        reports.submit(
            self._write_report, row_id, report_rel, result, hm, scan.meta if scan else None
        )
        return summary

    def _write_pictures(self, name: str, result: InspectionResult, hm: Any) -> None:
        import json

        from lumiform.io import atomic_folder
        from lumiform.station.web.pictures import map_png, overlay

        threshold = next(
            (r.threshold_mm for r in self.recipe.defect_rules if r.threshold_mm), None
        )
        with atomic_folder(self.folder.root / "previews" / name, overwrite=True) as tmp:
            (tmp / "height.png").write_bytes(map_png(np.asarray(hm.z_mm), kind="height"))
            comparison = result.comparison
            if comparison is not None:
                (tmp / "deviation.png").write_bytes(
                    map_png(
                        np.asarray(comparison.deviation.z_mm),
                        kind="deviation",
                        threshold_mm=threshold,
                    )
                )
            geometry = overlay(result, hm, self.recipe)
            (tmp / "overlay.json").write_text(json.dumps(geometry), encoding="utf-8")

    def _write_report(
        self, row_id: int, report_rel: str, result: InspectionResult, hm: Any, rig: Any
    ) -> None:
        from lumiform.report.write import write_report

        try:
            write_report(
                self.folder.root / report_rel,
                result,
                heightmap=hm,
                recipe=self.recipe,
                rig=rig,
                title=f"{result.meta.get('part_id', '')}: {result.verdict} — {result.recipe_name}",
            )
            self.hub.publish("report", {"id": row_id, "report": f"/results/{row_id}/report"})
        except Exception as err:  # the record stands; the page says the report is missing
            self.hub.publish("report", {"id": row_id, "error": str(err)})
        finally:
            self._pending_reports.discard(row_id)

    def _keep_map(self, name: str, hm: Any) -> None:
        """Keep the part's height map (``maps/<name>.tiff``) for teaching and previews."""
        from lumiform.io import write_heightmap_tiff

        folder = self.folder.root / "maps"
        try:
            write_heightmap_tiff(folder / f"{name}.tiff", hm)
            kept = sorted(folder.glob("*.tiff"))
            for old in kept[: max(0, len(kept) - self.config.keep_maps)]:
                old.unlink(missing_ok=True)
        except (InputError, OSError):  # a map is a convenience, the record stands
            pass

    def kept_map(self, row: StoredInspection) -> Path | None:
        """The kept height map of a stored part, or None (contained in the data folder)."""
        name = _preview_name(row)
        if name is None:
            return None
        try:
            return self.folder.path(f"maps/{name}.tiff")
        except InputError:
            return None

    def teach_parts(self, limit: int = 50) -> list[tuple[dict[str, Any], Path]]:
        """The newest stored parts whose height maps are kept, newest first."""
        with self.store(readonly=True) as store:
            rows = store.query(newest_first=True, limit=max(limit * 4, 50))
        out = []
        for row in rows:
            path = self.kept_map(row)
            if path is not None:
                out.append((part_summary(row, folder=self.folder), path))
            if len(out) >= limit:
                break
        return out

    def recipe_text(self) -> str:
        """The TOML of the recipe in use."""
        return self.recipe_path.read_text(encoding="utf-8")

    def draft(self, draft: Any) -> Recipe:
        """The recipe `draft` makes of the one in use (validated, not saved)."""
        from lumiform.station.web.teach import compose_recipe

        _text, recipe = compose_recipe(self.recipe_text(), draft, source=str(self.recipe_path))
        return dataclasses.replace(recipe, base_dir=str(self.recipe_path.parent))

    def save_recipe(self, draft: Any, *, who: str) -> dict[str, Any]:
        """Write the draft as a new version of the station's recipe; use it from now on.

        The version in use is archived first under its content hash
        (``recipes/.versions/<stem>/<hash>.toml``, never overwritten); the new
        text replaces the station's recipe file in the data folder.
        """
        from lumiform.io import atomic_write_bytes
        from lumiform.station.web.teach import compose_recipe

        text, _checked = compose_recipe(self.recipe_text(), draft, source=str(self.recipe_path))
        with self._rig_lock:  # not while a part is judged by the old version
            previous = self.recipe
            archive = self._archive(previous)
            target = self.recipe_path
            if not target.is_relative_to(self.folder.root):  # edits stay in the data folder
                target = self.folder.root / "recipes" / target.name
                self._copy_reference(previous, target.parent)
            atomic_write_bytes(target, text.encode("utf-8"))
            self.recipe_path, self.recipe = self._read(target)
            self._archive(self.recipe)
        self.hub.publish("change", {"what": "recipe", "hash": self.recipe.content_hash})
        return {
            "name": self.recipe.name,
            "hash": self.recipe.content_hash,
            "previous_hash": previous.content_hash,
            "file": self.folder.relative(target),
            "versions": len(list(archive.parent.glob("*.toml"))),
        }

    def _read(self, path: Path) -> tuple[Path, Recipe]:
        from lumiform.store import read_recipe

        return path, read_recipe(path)

    def _archive(self, recipe: Recipe) -> Path:
        from lumiform.io import atomic_write_bytes

        stem = Path(self.recipe_path).stem
        path = (
            self.folder.root
            / "recipes"
            / ".versions"
            / stem
            / (recipe.content_hash.split(":", 1)[1][:16] + ".toml")
        )
        if not path.exists():
            atomic_write_bytes(path, Path(recipe.source).read_bytes())
        return path

    def _copy_reference(self, recipe: Recipe, folder: Path) -> None:
        import shutil

        spec = recipe.reference
        name = None if spec is None else (spec.golden_model or spec.heightmap or spec.cad)
        if name is None or Path(name).is_absolute():
            return
        source = Path(recipe.base_dir) / name
        target = folder / name
        if source.is_file() and not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)

    def report_pending(self, row_id: int) -> bool:
        """Whether the report of `row_id` is still being written."""
        return row_id in self._pending_reports

    # ------------------------------------------------------------------ run loop

    def start_run(self, *, count: int | None, who: str) -> dict[str, Any]:
        """Start inspecting parts one after another (`count` parts, or until stopped)."""
        if count is not None and (isinstance(count, bool) or int(count) != count or count < 1):
            raise InputError(f"`count` must be a whole number >= 1 or empty; got {count!r}.")
        with self._state_lock:
            if self.run.state != "idle":
                raise StationBusyError(f"the station is {self.run.state}; stop it first.")
            if self._rig_lock.locked():
                raise StationBusyError("the rig is busy with a part; wait for it.")
            self._stop.clear()
            self.run = RunState(
                state="running",
                target=None if count is None else int(count),
                started=datetime.now(UTC).isoformat(timespec="seconds"),
                started_by=who,
            )
            self._thread = threading.Thread(
                target=self._loop, args=(who,), name="lumiform-run", daemon=True
            )
            self._thread.start()
        self.hub.publish("run", self.run.as_dict())
        return self.run.as_dict()

    def stop_run(self) -> dict[str, Any]:
        """Stop after the current part (nothing half-written)."""
        with self._state_lock:
            if self.run.state == "running":
                self.run.state = "stopping"
                self._stop.set()
        self.hub.publish("run", self.run.as_dict())
        return self.run.as_dict()

    def _loop(self, who: str) -> None:
        try:
            while not self._stop.is_set():
                if self.run.target is not None and self.run.done >= self.run.target:
                    break
                self.inspect_part(who=who)
                self.run.done += 1
                self.hub.publish("run", self.run.as_dict())
        except Exception as err:  # a failed part stops the run with its reason
            self.run.error = str(err)
        finally:
            with self._state_lock:
                self.run.state = "idle"
            self.hub.publish("run", self.run.as_dict())

    # ------------------------------------------------------------------ live

    def live_rig(self) -> Any:
        """The rig the live view uses (kept, so the simulated scene renders once)."""
        from lumiform.acquire import load_rig, open_rig, simulated_rig

        if self._live_rig is None:
            if self.simulated:
                self._live_rig = simulated_rig(SIM_PARTS[0], rig=self.sim_rig, seed=0)
            else:
                assert self.config.rig_file is not None
                self._live_rig = open_rig(load_rig(self.config.rig_file))
        return self._live_rig

    @contextlib.contextmanager
    def rig_in_use(self) -> Iterator[None]:
        """Hold the rig (StationBusyError if a part or a run has it)."""
        if self.run.state != "idle" or not self._rig_lock.acquire(blocking=False):
            raise StationBusyError(
                "the station is inspecting parts; stop the run to use the live view."
            )
        try:
            yield
        finally:
            self._rig_lock.release()
