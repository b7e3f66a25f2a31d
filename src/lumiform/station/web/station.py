"""The station behind the web pages: :class:`lumiform.station.Station`, a run loop, live view.

:class:`WebStation` is what the routes call. It holds one
:class:`lumiform.station.Station` — the rig file with its calibrations, the
recipe (its versions kept by :mod:`lumiform.station.recipes`), the results
store — and drives it exactly as ``lumiform run`` does: each part is
:meth:`Station.run_part <lumiform.station.Station.run_part>` (capture with
the rig's calibrations, reconstruct, inspect, record with its traceability,
report off the critical path). The web adds what a page needs around it:

* once a part is recorded (:meth:`~lumiform.station.Station.run_part`'s
  ``on_stored``), its verdict is pushed to the event stream; then, off the
  critical path, its height and deviation pictures and their outlines
  (:mod:`.pictures`) are written (a request for them waits until they are)
  and its height map is kept (``maps/<id>.tiff``) for teaching and previews;
* a run loop (Start/Stop, a count or until stopped, the next part's id typed
  at the station) in which every part is one ``run_part``;
* teaching (:mod:`lumiform.station.teach`: golden model and starter recipe
  from stored good parts), recipe drafts saved as new versions
  (:func:`lumiform.station.archive_recipe`), calibrations written into the
  rig file (:mod:`lumiform.station.calibrations`), after which the station
  is opened again.

The :class:`~lumiform.station.Station` lives on one worker thread (its
results store is an SQLite connection of that thread); every capture goes
through it, one at a time. With no rig file and no recipe the station is
the built-in simulated one (:func:`lumiform.station.builtin_station`, made,
calibrated and taught in ``<data>/station`` on first start).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import re
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from lumiform.errors import InputError, LumiformError
from lumiform.inspect import InspectionResult, Recipe
from lumiform.station.web.audit import AuditLog
from lumiform.station.web.config import ServeConfig
from lumiform.station.web.events import EventHub
from lumiform.station.web.paths import DataFolder
from lumiform.store import StoredInspection, open_store
from lumiform.store.sql import Store
from lumiform.types import HeightMap

__all__ = [
    "BUILTIN_DIR",
    "RECENT",
    "RunState",
    "StationBusyError",
    "WebStation",
    "check_part_id",
    "part_summary",
]

#: Where the built-in simulated station is made in the data folder.
BUILTIN_DIR = "station"

#: Parts kept for the Run page's strip.
RECENT = 20

_T = TypeVar("_T")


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


def preview_dir(row_id: int) -> str:
    """The pictures folder of a stored part, relative to the data folder."""
    return f"previews/{int(row_id)}"


def _exists(folder: DataFolder, relative: str) -> bool:
    try:
        folder.path(relative)
    except InputError:
        return False
    return True


def part_summary(row: StoredInspection, *, folder: DataFolder | None = None) -> dict[str, Any]:
    """What the pages and the event stream show of a stored part.

    ``id``, ``time``, ``part_id``, ``serial``, ``verdict``, ``ok`` (PASS),
    ``reasons``, ``recipe_name``, ``recipe_hash``, ``measurements``,
    ``n_defects``, the ``pictures`` URLs (None when the part has none), its
    ``report`` URL and the station's ``timings`` (seconds).
    """
    payload = row.payload
    judgements = payload.get("judgements", [])
    reasons = [f"{j['name']}: {j['reason']}" for j in judgements if not j.get("passed", True)]
    pictures = None
    if folder is not None and _exists(folder, f"{preview_dir(row.id)}/height.png"):
        base = f"/api/results/{row.id}/pictures"
        has_dev = _exists(folder, f"{preview_dir(row.id)}/deviation.png")
        pictures = {
            "height": f"{base}/height.png",
            "deviation": f"{base}/deviation.png" if has_dev else None,
            "overlay": f"{base}/overlay.json",
        }
    timings = row.timing
    return {
        "id": row.id,
        "time": row.time,
        "part_id": row.part_id,
        "serial": row.serial,
        "operator": row.operator,
        "run_id": row.run_id,
        "verdict": row.verdict,
        "ok": row.verdict == "PASS",
        "reasons": reasons,
        "recipe_name": row.recipe_name,
        "recipe_hash": row.recipe_hash,
        "measurements": payload.get("measurements", {}),
        "n_defects": len(payload.get("defects", [])),
        "pictures": pictures,
        "report": f"/results/{row.id}/report" if row.report_path else None,
        "timings": dict(timings) if timings else None,
    }


@dataclass
class RunState:
    """The run loop's state (the Run page's Start/Stop)."""

    state: str = "idle"  # idle, running, stopping
    target: int | None = None
    done: int = 0
    started: str | None = None
    started_by: str = ""
    error: str | None = None
    run_id: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dict(self.__dict__)


def _quiet(_: str) -> None:
    return None


def _station_files(config: ServeConfig, folder: DataFolder) -> tuple[Path, Path]:
    """The rig file and recipe of the station (the built-in one made on first use)."""
    if config.rig_file is not None and config.recipe_file is not None:
        return config.rig_file, config.recipe_file
    if config.rig_file is not None:
        raise InputError(
            "a station with a rig file needs a recipe: pass --recipe part.toml "
            f"(`lumiform teach --rig {config.rig_file} --out part.toml` makes one)."
        )
    if config.recipe_file is not None:
        raise InputError(
            "a recipe needs the rig it was made for: pass --rig rig.toml too "
            "(or neither, for the built-in simulated station)."
        )
    from lumiform.station import builtin_station

    return builtin_station(folder.root / BUILTIN_DIR, progress=config.progress or _quiet)


class WebStation:
    """One station: rig, recipe, store, run loop, live view (see the module documentation).

    Parameters
    ----------
    config : ServeConfig
        Prepared (:meth:`ServeConfig.prepare`).
    hub : EventHub
    audit : AuditLog

    Raises
    ------
    InputError
        A rig without a recipe (or the reverse); whatever
        :class:`lumiform.station.Station` refuses (a missing calibration, a
        recipe for another rig, a model not matching its hash).
    """

    def __init__(self, config: ServeConfig, *, hub: EventHub, audit: AuditLog) -> None:
        from lumiform.acquire import load_rig

        self.config = config
        self.folder = DataFolder(config.data_dir)
        self.hub = hub
        self.audit = audit
        self.rig_file, self.recipe_path = _station_files(config, self.folder)
        self.simulated = load_rig(self.rig_file).camera.get("backend") == "simulated"
        self._worker: ThreadPoolExecutor | None = None  # made on first use, again after close
        self._worker_lock = threading.Lock()
        self._aux: ThreadPoolExecutor | None = None  # pictures and kept maps, on first use
        self._pictures_pending: dict[int, threading.Event] = {}
        self._busy = threading.Lock()  # the rig: one part, run or live frame at a time
        self._state_lock = threading.Lock()
        self.run = RunState()
        self._stop = threading.Event()
        self._loop_future: Any = None
        self.counters_since = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
        self.next_part_id: str | None = None
        self._live_rig: Any = None
        self._station: Any = None
        self.warnings: list[str] = []
        try:
            self._call(self._open)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ the Station

    def _submit(self, fn: Callable[..., _T], /, *args: Any, **kwargs: Any) -> Future[_T]:
        """Run `fn` on the station's worker thread (the station opened again after a close)."""
        with self._worker_lock:
            if self._worker is None:
                self._worker = ThreadPoolExecutor(1, thread_name_prefix="lumiform-station")
            worker = self._worker
        if self._station is None and fn != self._open:
            worker.submit(self._open).result()
        return worker.submit(fn, *args, **kwargs)

    def _call(self, fn: Callable[..., _T], /, *args: Any, **kwargs: Any) -> _T:
        """Run `fn` on the station's worker thread and wait for it."""
        return self._submit(fn, *args, **kwargs).result()

    def _open(self) -> None:
        """(worker) Open the :class:`lumiform.station.Station` on the current files."""
        from lumiform.station import Station

        if self._station is not None:
            self._station.close()
            self._station = None
        self._station = Station(
            rig=self.rig_file,
            recipe=self.recipe_path,
            store=self.config.store_location,
            out=self.folder.root,
            part_id_from="serial" if self.simulated else "counter",
            report=self.config.report,
            seed=self.config.seed,
            report_in_process=self.config.report_in_process,
        )
        self.recipe: Recipe = self._station.recipe
        self.warnings = list(self._station.warnings)

    def _reopen(self) -> None:
        """Open the station again (a new recipe version, a new calibration); rig held."""
        self._call(self._open)
        self._live_rig = None

    @contextlib.contextmanager
    def store(self, *, readonly: bool = False) -> Iterator[Store]:
        """The results store, opened for one use (any thread)."""
        with open_store(self.config.store_location, readonly=readonly) as store:
            yield store

    def close(self) -> None:
        """Stop the run loop, finish the reports being written, close the station."""
        self._stop.set()
        future = self._loop_future
        if future is not None:
            with contextlib.suppress(Exception):
                future.result(timeout=300)
        with self._state_lock:
            aux, self._aux = self._aux, None
        if aux is not None:
            aux.shutdown(wait=True)
        with self._worker_lock:
            worker, self._worker = self._worker, None
        if worker is not None:
            station, self._station = self._station, None
            if station is not None:
                with contextlib.suppress(Exception):
                    worker.submit(station.close).result()
            worker.shutdown(wait=True)
        self._loop_future = None

    # ------------------------------------------------------------------ status

    def rig_status(self) -> dict[str, Any]:
        """The rig and its calibrations (``/api/rig``): name, modality, camera, lights, busy."""
        from lumiform.acquire import load_rig
        from lumiform.station import rig_status

        config = load_rig(self.rig_file)
        status = rig_status(config)
        return {
            "name": str(config.rig.get("name", "") or self.rig_file.stem),
            "simulated": self.simulated,
            "source": self._shown(self.rig_file),
            "modality": config.modality,
            "camera": dict(config.camera),
            "lights": dict(config.light),
            "calibrations": status.to_dict(),
            "ready": status.ready,
            "problems": status.problems,
            "warnings": list(self.warnings),
            "busy": self._busy.locked(),
        }

    def _shown(self, path: Path) -> str:
        """A file as the pages show it: relative to the data folder when inside it."""
        return self.folder.relative(path) if path.is_relative_to(self.folder.root) else str(path)

    def recipe_info(self) -> dict[str, Any]:
        """The recipe in use: name, hash, file, measurements and rules."""
        r = self.recipe

        def shapes(item: Any) -> dict[str, Any]:
            return {
                "region_mm": None if item.region_mm is None else list(item.region_mm),
                "polygon_mm": None
                if getattr(item, "polygon_mm", None) is None
                else [list(p) for p in item.polygon_mm],
                "line_mm": None if getattr(item, "line_mm", None) is None else list(item.line_mm),
            }

        return {
            "name": r.name,
            "hash": r.content_hash,
            "file": self._shown(self.recipe_path),
            "description": r.description,
            "measurements": [
                {
                    "name": m.name,
                    "tool": m.tool,
                    "unit": m.unit,
                    "nominal": m.nominal,
                    "lower": m.lower,
                    "upper": m.upper,
                    **shapes(m),
                }
                for m in r.measurements
            ],
            "defect_rules": [
                {"name": d.name, "kinds": list(d.kinds), "max_count": d.max_count, **shapes(d)}
                for d in r.defect_rules
            ],
        }

    def recipe_versions(self) -> list[dict[str, Any]]:
        """The archived versions of the recipe in use (oldest first), by content hash."""
        from lumiform.station import recipe_versions

        return [
            {
                "hash": v.recipe_hash,
                "saved_utc": v.saved_utc,
                "current": v.recipe_hash == self.recipe.content_hash,
                "file": self._shown(v.path),
            }
            for v in recipe_versions(self.recipe_path)
        ]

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

    def _take_part_id(self, part_id: str | None) -> str | None:
        if part_id is not None:
            return check_part_id(part_id)
        with self._state_lock:
            chosen, self.next_part_id = self.next_part_id, None
        return chosen

    def inspect_part(self, *, part_id: str | None = None, who: str = "local") -> dict[str, Any]:
        """Capture, inspect, record and picture one part now; push its verdict.

        Parameters
        ----------
        part_id : str, optional
            The part's id (else the id typed on the Run page, else the
            station's: the simulated part's serial, or its counter).
        who : str
            Recorded as the part's operator.

        Returns
        -------
        dict
            :func:`part_summary` of the stored part, with ``verdict_at`` and
            ``published`` (Unix times).

        Raises
        ------
        StationBusyError
            A run or another capture holds the rig.
        InputError, DeviceError
            A bad part id, a capture or inspection that failed (nothing is recorded).
        """
        checked = None if part_id is None else check_part_id(part_id)
        if self.run.state != "idle" or not self._busy.acquire(blocking=False):
            raise StationBusyError("the rig is busy with another part; wait, or stop the run.")
        try:
            return self._call(self._one, checked, who, run_id="", index=1)
        finally:
            self._busy.release()

    def _one(self, part_id: str | None, who: str, *, run_id: str, index: int) -> dict[str, Any]:
        """(worker) One part through the station; the summary pushed as a ``verdict``."""
        station = self._station
        station.operator = who
        pid = self._take_part_id(part_id)
        started = time.time()
        pushed: dict[str, Any] = {}

        def stored(record: Any, result: InspectionResult, hm: HeightMap) -> None:
            t = record.timings
            verdict_at = started + t["capture_s"] + t["reconstruct_s"] + t["inspect_s"]
            with self.store(readonly=True) as store:
                row = store.get(record.row_id)
            summary = part_summary(row, folder=self.folder)
            base = f"/api/results/{row.id}/pictures"
            summary.update(
                timings=dict(t),
                verdict_at=verdict_at,
                truth=record.truth,
                pictures={
                    "height": f"{base}/height.png",
                    "deviation": None if result.comparison is None else f"{base}/deviation.png",
                    "overlay": f"{base}/overlay.json",
                },
            )
            # pictures and the kept map off the critical path; a request for a picture
            # waits for them (wait_pictures)
            done = threading.Event()
            with self._state_lock:
                self._pictures_pending[row.id] = done
            pushed.update(self.hub.publish("verdict", summary).data)
            self._background(self._pictures_and_map, row.id, result, hm, station.recipe, done)

        record = station.run_part(index=index, part_id=pid, run_id=run_id, on_stored=stored)
        return {**pushed, "timings": {**pushed["timings"], **record.timings}}

    def _background(self, fn: Callable[..., Any], /, *args: Any) -> None:
        with self._state_lock:
            if self._aux is None:
                self._aux = ThreadPoolExecutor(1, thread_name_prefix="lumiform-pictures")
            aux = self._aux
        aux.submit(fn, *args)

    def _pictures_and_map(
        self,
        row_id: int,
        result: InspectionResult,
        hm: HeightMap,
        recipe: Recipe,
        done: threading.Event,
    ) -> None:
        try:
            self._write_pictures(row_id, result, hm, recipe)
            self._write_map(row_id, hm)
        except (InputError, OSError, ValueError):  # pictures are a convenience: none then
            pass
        finally:
            done.set()
            with self._state_lock:
                self._pictures_pending.pop(row_id, None)

    def wait_pictures(self, row_id: int | None = None, timeout_s: float = 30.0) -> None:
        """Wait until the pictures and map of a part just recorded are written.

        At once if they are; `row_id` None: of every part in progress.
        """
        with self._state_lock:
            if row_id is None:
                pending = list(self._pictures_pending.values())
            else:
                one = self._pictures_pending.get(int(row_id))
                pending = [] if one is None else [one]
        deadline = time.monotonic() + timeout_s
        for done in pending:
            done.wait(max(0.0, deadline - time.monotonic()))

    def _write_pictures(
        self, row_id: int, result: InspectionResult, hm: HeightMap, recipe: Recipe
    ) -> None:
        from lumiform.io import atomic_folder
        from lumiform.station.web.pictures import map_png, overlay

        threshold = next((r.threshold_mm for r in recipe.defect_rules if r.threshold_mm), None)
        target = self.folder.root / preview_dir(row_id)
        with atomic_folder(target, overwrite=True) as tmp:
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
            geometry = overlay(result, hm, recipe)
            (tmp / "overlay.json").write_text(json.dumps(geometry), encoding="utf-8")

    def _write_map(self, row_id: int, hm: HeightMap) -> None:
        """Keep the part's height map (``maps/<id>.tiff``, the newest `keep_maps`)."""
        from lumiform.io import write_heightmap_tiff

        folder = self.folder.root / "maps"
        try:
            write_heightmap_tiff(folder / f"{int(row_id)}.tiff", hm)
            kept = sorted(folder.glob("*.tiff"), key=lambda p: int(p.stem))
            for old in kept[: max(0, len(kept) - self.config.keep_maps)]:
                old.unlink(missing_ok=True)
        except (InputError, OSError, ValueError):  # a map is a convenience, the record stands
            pass

    def kept_map(self, row_id: int) -> Path | None:
        """The kept height map of a stored part, or None (contained in the data folder)."""
        try:
            return self.folder.path(f"maps/{int(row_id)}.tiff")
        except InputError:
            return None

    def report_pending(self, row_id: int) -> bool:
        """Whether the report of `row_id` is promised but not written yet."""
        with self.store(readonly=True) as store:
            row = store.get(row_id)
        if not row.report_path:
            return False
        try:
            self.folder.path(row.report_path, must_exist=False)
        except InputError:  # outside the data folder: never served, never pending
            return False
        return not _exists(self.folder, row.report_path)

    # ------------------------------------------------------------------ teaching

    def teach_parts(self, limit: int = 50) -> list[tuple[dict[str, Any], Path]]:
        """The newest stored parts whose height maps are kept, newest first."""
        self.wait_pictures()  # the parts just recorded too
        with self.store(readonly=True) as store:
            rows = store.query(newest_first=True, limit=max(limit * 4, 50))
        out = []
        for row in rows:
            path = self.kept_map(row.id)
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

    def _editable(self) -> Path:
        """The recipe file edits go to: the one in use, or its copy in the data folder.

        A recipe given from outside the data folder is copied (with its model)
        to ``<data>/recipes/`` and its version archived there first; from then
        on the station uses the copy.
        """
        from lumiform.station import archive_recipe

        if self.recipe_path.is_relative_to(self.folder.root):
            return self.recipe_path
        target = self.folder.root / "recipes" / self.recipe_path.name
        target.parent.mkdir(parents=True, exist_ok=True)
        spec = self.recipe.reference
        name = None if spec is None else (spec.golden_model or spec.heightmap or spec.cad)
        if name is not None and not Path(name).is_absolute():
            source = Path(self.recipe.base_dir) / name
            copy = target.parent / name
            if source.is_file() and not copy.exists():
                copy.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, copy)
        if not target.exists() or target.read_bytes() != self.recipe_path.read_bytes():
            from lumiform.io import atomic_write_bytes

            atomic_write_bytes(target, self.recipe_path.read_bytes())
        archive_recipe(target)
        return target

    @contextlib.contextmanager
    def _idle(self, what: str) -> Iterator[None]:
        """Hold the rig while nothing runs (StationBusyError otherwise)."""
        if self.run.state != "idle" or not self._busy.acquire(blocking=False):
            raise StationBusyError(f"the station is inspecting parts; stop the run to {what}.")
        try:
            yield
        finally:
            self._busy.release()

    def _switch(self, write: Callable[[Path], _T]) -> _T:
        """Write a new version of the editable recipe with `write` and open the station on it.

        If the station refuses the new version (its checks), the old text is
        put back and the station goes on with it; the error is raised.
        """
        from lumiform.io import atomic_write_bytes

        previous_path = self.recipe_path
        target = self._editable()
        old_text = target.read_bytes()
        out = write(target)
        self.recipe_path = target
        try:
            self._reopen()
        except Exception:
            atomic_write_bytes(target, old_text)
            self.recipe_path = previous_path
            self._reopen()
            raise
        return out

    def save_recipe(self, draft: Any, *, who: str) -> dict[str, Any]:
        """Write the draft as a new version of the station's recipe; use it from now on.

        The version in use stays in the recipe's version archive
        (:func:`lumiform.station.archive_recipe`, one file per content hash,
        never overwritten); the new text replaces the recipe file, is archived
        too, and the station is opened again with it (its checks apply: a
        region outside the field is refused and the old version stays in use).
        """
        from lumiform.io import atomic_write_bytes
        from lumiform.station import archive_recipe
        from lumiform.station.web.teach import compose_recipe

        text, _checked = compose_recipe(self.recipe_text(), draft, source=str(self.recipe_path))
        with self._idle("save a recipe"):
            previous = self.recipe
            self._switch(lambda t: atomic_write_bytes(t, text.encode("utf-8")))
            target = self.recipe_path
            version = archive_recipe(target)
        self.hub.publish("change", {"what": "recipe", "hash": self.recipe.content_hash})
        return {
            "name": self.recipe.name,
            "hash": version.recipe_hash,
            "previous_hash": previous.content_hash,
            "file": self._shown(target),
            "versions": len(self.recipe_versions()),
        }

    def teach_model(
        self, ids: list[int], *, name: str | None, sigma: float, who: str
    ) -> dict[str, Any]:
        """Teach the part from stored good parts: golden model + starter recipe, used from now on.

        :func:`lumiform.station.teach` on the kept height maps of the parts
        `ids` (at least three), written over the editable recipe (its present
        version archived first), the model beside it named by its hash.
        """
        from lumiform.station import teach

        unique = list(dict.fromkeys(int(i) for i in ids))
        for i in unique:
            self.wait_pictures(i)
        maps = [self.kept_map(i) for i in unique]
        missing = [i for i, m in zip(unique, maps, strict=True) if m is None]
        if missing:
            raise InputError(
                f"the parts {missing} have no kept height map (see /api/teach/parts); pick "
                "parts the station inspected recently."
            )
        with self._idle("teach"):
            previous = self.recipe
            found = [m for m in maps if m is not None]
            taught = self._switch(
                lambda t: teach(found, t, name=name or previous.name, sigma=sigma)
            )
        self.hub.publish("change", {"what": "recipe", "hash": self.recipe.content_hash})
        return {
            **taught.to_dict(),
            "recipe": self._shown(taught.recipe_path),
            "model": self._shown(taught.model_path),
            "previous_hash": previous.content_hash,
            "parts": unique,
        }

    # ------------------------------------------------------------------ calibration

    def calibrated(self, outcome: Any) -> dict[str, Any]:
        """After a calibration was written into the rig file: open the station again."""
        self.hub.publish("change", {"what": "calibration", "kind": outcome.kind})
        return {
            "kind": outcome.kind,
            "sha256": outcome.sha256,
            "method": outcome.method,
            "replaced": outcome.replaced,
            "rig_file": self._shown(self.rig_file),
        }

    @contextlib.contextmanager
    def calibrating(self) -> Iterator[Path]:
        """Hold the rig for a calibration of the rig file; the station is opened again after."""
        with self._idle("calibrate"):
            try:
                yield self.rig_file
            finally:
                self._reopen()

    # ------------------------------------------------------------------ run loop

    def start_run(self, *, count: int | None, who: str) -> dict[str, Any]:
        """Start inspecting parts one after another (`count` parts, or until stopped)."""
        from lumiform.station.run import _new_run_id

        if count is not None and (isinstance(count, bool) or int(count) != count or count < 1):
            raise InputError(f"`count` must be a whole number >= 1 or empty; got {count!r}.")
        with self._state_lock:
            if self.run.state != "idle":
                raise StationBusyError(f"the station is {self.run.state}; stop it first.")
            if not self._busy.acquire(blocking=False):
                raise StationBusyError("the rig is busy with a part; wait for it.")
            self._stop.clear()
            self.run = RunState(
                state="running",
                target=None if count is None else int(count),
                started=datetime.now(UTC).isoformat(timespec="seconds"),
                started_by=who,
                run_id=_new_run_id(),
            )
            self._loop_future = self._submit(self._loop, who)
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
        """(worker) The run: ``run_part`` after ``run_part`` until the count or Stop."""
        state = self.run
        try:
            while not self._stop.is_set():
                if state.target is not None and state.done >= state.target:
                    break
                self._one(None, who, run_id=state.run_id or "", index=state.done + 1)
                state.done += 1
                self.hub.publish("run", state.as_dict())
        except Exception as err:  # a failed part stops the run with its reason
            state.error = str(err)
        finally:
            with self._state_lock:
                state.state = "idle"
                self._busy.release()
            self.hub.publish("run", state.as_dict())

    # ------------------------------------------------------------------ live

    def live_rig(self) -> Any:
        """The rig the live view uses (kept, so the simulated scene renders once)."""
        from lumiform.acquire import load_rig, open_rig

        if self._live_rig is None:
            self._live_rig = open_rig(load_rig(self.rig_file))
        return self._live_rig

    @contextlib.contextmanager
    def rig_in_use(self) -> Iterator[None]:
        """Hold the rig (StationBusyError if a part or a run has it)."""
        with self._idle("use the live view"):
            yield
