"""The production loop: capture → reconstruct → inspect → store → report, part after part.

:class:`Station` opens a rig file, a recipe and a results store once, checks
them against each other (calibrations present, and not stale with
``strict``; the recipe's model matching its hash; the recipe made for this
rig and modality), then runs parts:

* :meth:`Station.run_part` — one part: captured with the rig (on the
  simulated rig, the next part of the simulated production line,
  :mod:`lumiform.station.simulated`), the rig's calibrations copied into the
  scan, reconstructed with them, inspected with the recipe, recorded in the
  store with its traceability (part id, serial, recipe hash, calibration
  hashes, software version, host, operator, timings, run id) and its report
  queued to a separate process (off the critical path; ``report="fail"``
  writes the failing parts' reports only).
* :meth:`Station.run` — `count` parts, calling ``on_part(record)`` after each
  and stopping cleanly between two parts when ``stop`` is set (the command
  line sets it on Ctrl-C): a part is recorded whole or not at all.
* :meth:`Station.repeat` — the same part measured again and again: the
  repeatability study (:mod:`lumiform.station.repeat`).

Web API::

    with Station(rig="rig.toml", recipe="part.toml", store="results.db") as station:
        stop = threading.Event()
        summary = station.run(20, on_part=lambda rec: print(rec.line()), stop=stop)
        # another thread may call stop.set(); summary.interrupted tells
"""

from __future__ import annotations

import concurrent.futures as cf
import copyreg
import datetime as _dt
import multiprocessing
import os
import secrets
import socket
import threading
import time
import types
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from lumiform.acquire import capture, load_rig, open_rig, with_rig_calibration
from lumiform.acquire.rig_calibration import section_hash
from lumiform.errors import InputError
from lumiform.inspect import GoldenModel, InspectionResult, Recipe, inspect_heightmap
from lumiform.io import write_scan
from lumiform.pipeline.reconstruct import reconstruct_heightmap
from lumiform.station.recipes import archive_recipe, check_model_link, check_recipe
from lumiform.station.rigfile import check_calibrations, rig_status, software_version
from lumiform.station.simulated import ProductionPart, production_plan, production_scene
from lumiform.store import default_store, open_store
from lumiform.store.files import read_recipe, reference_for
from lumiform.types import HeightMap

__all__ = ["PART_ID_SOURCES", "REPORT_MODES", "PartRecord", "RunSummary", "Station"]

PART_ID_SOURCES = ("serial", "counter", "prompt")
"""Where a part's id comes from (``--part-id-from``)."""

REPORT_MODES = ("all", "fail", "none")
"""Which parts get an HTML report (``--report``)."""


@dataclass(frozen=True)
class PartRecord:
    """One part of a run, as recorded.

    Attributes
    ----------
    index : int
        1-based position in the run.
    part_id, serial : str
    verdict : str
        ``"PASS"`` or ``"FAIL"``.
    reasons : tuple of str
        Why it failed.
    measurements : dict
        Measured values by name.
    timings : dict of str to float
        Seconds: ``capture_s``, ``reconstruct_s``, ``inspect_s``, ``store_s``,
        ``report_s`` (queueing the report only; it is written off the critical
        path) and ``cycle_s``.
    row_id : int
        The store's row.
    report : str or None
        The report's path (written by the report process).
    truth : dict or None
        On the simulated line: whether the part was good and its defects.
    """

    index: int
    part_id: str
    serial: str
    verdict: str
    reasons: tuple[str, ...]
    measurements: dict[str, float | None]
    timings: dict[str, float]
    row_id: int
    report: str | None = None
    truth: dict[str, Any] | None = None

    def line(self) -> str:
        """``part id  verdict  cycle  reason`` on one line."""
        reason = "" if self.verdict == "PASS" else "  " + "; ".join(self.reasons)
        return (
            f"{self.index:4d}  {self.part_id:<12} {self.verdict}  "
            f"{self.timings['cycle_s']:.2f} s{reason}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {**self.__dict__, "reasons": list(self.reasons)}


@dataclass(frozen=True)
class RunSummary:
    """What :meth:`Station.run` did."""

    run_id: str
    parts: tuple[PartRecord, ...]
    requested: int
    interrupted: bool
    store: str
    recipe_hash: str
    elapsed_s: float
    report_errors: tuple[str, ...] = ()

    def count(self, verdict: str) -> int:
        """Parts with this verdict."""
        return sum(p.verdict == verdict for p in self.parts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "run_id": self.run_id,
            "requested": self.requested,
            "interrupted": self.interrupted,
            "store": self.store,
            "recipe_hash": self.recipe_hash,
            "elapsed_s": self.elapsed_s,
            "pass": self.count("PASS"),
            "fail": self.count("FAIL"),
            "report_errors": list(self.report_errors),
            "parts": [p.to_dict() for p in self.parts],
        }


def _write_report_job(
    path: str,
    result: InspectionResult,
    heightmap: HeightMap,
    recipe: Recipe,
    rig: dict,
    title: str,
) -> str:
    """Write one report (runs in the report process)."""
    from lumiform.report.write import write_report

    write_report(path, result, heightmap=heightmap, recipe=recipe, rig=rig, title=title)
    return path


def _make_proxy(values: dict[str, Any]) -> types.MappingProxyType:
    return types.MappingProxyType(values)


def _pickle_proxy(proxy: types.MappingProxyType) -> tuple[Any, tuple[dict[str, Any]]]:
    return _make_proxy, (dict(proxy),)


def _new_run_id() -> str:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return f"run-{stamp}-{secrets.token_hex(3)}"


class Station:
    """An open station: rig, recipe, store; see the module documentation.

    Parameters
    ----------
    rig : path
        The rig file (with its calibrations).
    recipe : path
        The recipe (taught or written by hand).
    store : str, optional
        Results store (path or URL); default :func:`lumiform.store.default_store`.
    out : path
        Folder for reports (``reports/``) and kept scans (``scans/``).
    operator : str, optional
        Recorded with every part.
    part_id_from : {"serial", "counter", "prompt"}
        ``serial``: the part's serial (the simulated line's; a real rig needs
        ``prompt``); ``counter``: ``P000001``, … continuing the store's count;
        ``prompt``: ask ``prompt(question)`` for each part.
    report : {"all", "fail", "none"}
        Which parts get an HTML report.
    strict : bool
        A stale calibration is an error, not a warning.
    seed : int
        Seed of the simulated production line.
    prompt : callable, optional
        ``prompt(question) -> str`` for ``part_id_from="prompt"``.
    keep_scans : bool
        Also write each part's scan folder (``scans/<part id>/``).
    report_in_process : bool
        Write reports in this process (tests); default a separate process.

    Raises
    ------
    InputError
        A missing calibration, a stale one with `strict`, a recipe for
        another rig or modality, a model not matching its hash, bad options.
    """

    def __init__(
        self,
        *,
        rig: str | os.PathLike[str],
        recipe: str | os.PathLike[str],
        store: str | None = None,
        out: str | os.PathLike[str] = "lumiform-run",
        operator: str | None = None,
        part_id_from: str = "serial",
        report: str = "fail",
        strict: bool = False,
        seed: int = 0,
        prompt: Callable[[str], str] | None = None,
        keep_scans: bool = False,
        report_in_process: bool = False,
    ) -> None:
        if part_id_from not in PART_ID_SOURCES:
            raise InputError(
                f"`part_id_from` must be one of {', '.join(PART_ID_SOURCES)}; "
                f"got {part_id_from!r}."
            )
        if report not in REPORT_MODES:
            raise InputError(f"`report` must be one of {', '.join(REPORT_MODES)}; got {report!r}.")
        if part_id_from == "prompt" and prompt is None:
            raise InputError("`part_id_from='prompt'` needs a `prompt` callable.")
        self.rig_path = Path(rig)
        self.recipe_path = Path(recipe)
        self.config = load_rig(self.rig_path)
        self.recipe = read_recipe(self.recipe_path)
        check_model_link(self.recipe)
        checked = check_recipe(self.recipe_path, rig=self.config)
        if not checked.ok:
            raise InputError(
                f"{self.recipe_path} does not fit the rig {self.rig_path}: {checked.errors[0]} "
                f"(`lumiform recipe check {self.recipe_path} --rig {self.rig_path}` lists all)."
            )
        self.status = rig_status(self.config)
        self.warnings = check_calibrations(self.status, strict=strict) + list(checked.warnings)
        archive_recipe(self.recipe_path)
        self.simulated = self.config.camera.get("backend") == "simulated"
        if part_id_from == "serial" and not self.simulated:
            raise InputError(
                "a real rig cannot read the part's serial by itself: use --part-id-from prompt "
                "(type or scan it) or --part-id-from counter."
            )
        self.out = Path(out)
        self.operator = operator
        self.part_id_from = part_id_from
        self.report_mode = report
        self.seed = int(seed)
        self.prompt = prompt
        self.keep_scans = keep_scans
        self.report_in_process = report_in_process
        self.host = socket.gethostname()
        self.software = software_version()
        self.calibration_hashes = {
            k: section_hash(v) for k, v in self.config.calibration.present().items()
        }
        self._rig = open_rig(self.config)
        self._line = production_scene(self._rig) if self.simulated else None
        self._db = open_store(store or default_store())
        self.store_location = self._db.location
        self._reference: HeightMap | GoldenModel | None = None
        self._reports: cf.ProcessPoolExecutor | None = None
        self._pending: list[tuple[str, cf.Future[str]]] = []
        self._report_errors: list[str] = []
        self._counter = self._db.count()
        self._next_serial = self._counter + 1
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ lifetime

    def __enter__(self) -> Station:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> list[str]:
        """Wait for the reports still being written, close the store; return report errors."""
        self._drain(0)
        if self._reports is not None:
            self._reports.shutdown(wait=True)
            self._reports = None
        self._db.close()
        return list(self._report_errors)

    # ------------------------------------------------------------------ parts

    def _instances(self, count: int) -> list[ProductionPart]:
        start = self._next_serial
        self._next_serial += count
        return production_plan(count, seed=self.seed * 1_000_003 + start, first_serial=start)

    def _part_id(self, instance: ProductionPart | None) -> tuple[str, str]:
        if self.part_id_from == "serial":
            assert instance is not None  # the simulated line (checked in __init__)
            return instance.serial, instance.serial
        if self.part_id_from == "counter":
            self._counter += 1
            pid = f"P{self._counter:06d}"
            return pid, instance.serial if instance is not None else pid
        assert self.prompt is not None
        pid = str(self.prompt("part id (serial)")).strip()
        if not pid:
            raise InputError("an empty part id was given; type or scan the part's serial.")
        return pid, pid

    def run_part(
        self,
        *,
        index: int = 1,
        instance: ProductionPart | None = None,
        part_id: str | None = None,
        run_id: str = "",
        run_kind: str = "production",
        on_stored: Callable[[PartRecord, InspectionResult, HeightMap], None] | None = None,
    ) -> PartRecord:
        """Capture, reconstruct, inspect, store and report one part.

        Parameters
        ----------
        index : int, keyword-only
            Its position in the run (for the printed line).
        instance : ProductionPart, keyword-only, optional
            On the simulated rig, the part to put under the camera (default:
            the next part of the line).
        part_id : str, keyword-only, optional
            Overrides ``part_id_from``.
        run_id, run_kind : str, keyword-only
            Recorded with the part.
        on_stored : callable, keyword-only, optional
            ``on_stored(record, result, heightmap)`` once the part is recorded,
            before its report is queued (``record.timings`` up to the store;
            ``cycle_s`` so far): the web UI pushes the verdict from here.
        """
        t0 = time.perf_counter()
        if self._line is not None:
            instance = instance or self._instances(1)[0]
            self._line.load(instance)
        pid, serial = (part_id, part_id) if part_id else self._part_id(instance)
        if instance is not None and part_id:
            serial = instance.serial
        result_capture = capture(self._rig)
        scan = with_rig_calibration(result_capture.scan, self.config)
        t1 = time.perf_counter()
        rec = self.recipe.reconstruction
        hm = reconstruct_heightmap(
            scan, method=rec.method, integration=rec.integrator, near_light=rec.near_light
        )
        hm = hm.with_z(hm.z_mm, source=f"part {pid}", part_id=pid)
        t2 = time.perf_counter()
        if self._reference is None and self.recipe.reference is not None:
            self._reference = reference_for(self.recipe, hm)
        result = inspect_heightmap(hm, self.recipe, reference=self._reference, scan_meta=scan.meta)
        t3 = time.perf_counter()
        scan_path = None
        if self.keep_scans:
            scan_path = write_scan(scan, self.out / "scans" / pid, overwrite=True)
        report_path = None
        if self.report_mode == "all" or (self.report_mode == "fail" and not result.passed):
            report_path = str((self.out / "reports" / f"{pid}.html").resolve())
        timings = {
            "capture_s": round(t1 - t0, 4),
            "reconstruct_s": round(t2 - t1, 4),
            "inspect_s": round(t3 - t2, 4),
        }
        station = {
            "serial": serial,
            "rig_name": str(self.config.rig.get("name", "")),
            "rig_calibration": self.calibration_hashes,
            "software_version": self.software,
            "host": self.host,
            "operator": self.operator,
            "timings": timings,
            "run_id": run_id or None,
            "run_kind": run_kind,
        }
        row_id = self._db.add(
            result,
            part_id=pid,
            scan_path=None if scan_path is None else str(Path(scan_path).resolve()),
            report_path=report_path,
            station=station,
        )
        t4 = time.perf_counter()
        record = PartRecord(
            index=index,
            part_id=pid,
            serial=serial,
            verdict=result.verdict,
            reasons=tuple(result.reasons),
            measurements=dict(result.measurements),
            timings={**timings, "store_s": round(t4 - t3, 4), "cycle_s": round(t4 - t0, 4)},
            row_id=row_id,
            report=report_path,
            truth=None if instance is None else instance.describe(),
        )
        if on_stored is not None:
            on_stored(record, result, hm)
        t5 = time.perf_counter()
        if report_path is not None:
            self._queue_report(report_path, result, hm, dict(scan.meta), pid)
        t6 = time.perf_counter()
        timings = {
            **timings,
            "store_s": round(t4 - t3, 4),
            "report_s": round(t6 - t5, 4),
            "cycle_s": round(t6 - t0, 4),
        }
        return replace(record, timings=timings)

    # ------------------------------------------------------------------ reports

    def _queue_report(
        self, path: str, result: InspectionResult, hm: HeightMap, rig: dict, pid: str
    ) -> None:
        title = f"{pid}: {result.verdict} — {self.recipe.name}"
        if self.report_in_process:
            try:
                _write_report_job(path, result, hm, self.recipe, rig, title)
            except Exception as err:  # a report is not the record: the run goes on
                self._report_errors.append(f"{pid}: {err}")
            return
        if self._reports is None:
            # HeightMap.meta is a read-only mapping proxy: send it to the report process
            # as the dict it wraps (the child rebuilds the proxy)
            copyreg.pickle(types.MappingProxyType, _pickle_proxy)
            context = multiprocessing.get_context("spawn")
            self._reports = cf.ProcessPoolExecutor(max_workers=1, mp_context=context)
        self._drain(2)  # back-pressure: at most two reports waiting
        future = self._reports.submit(
            _write_report_job, path, replace(result), hm, self.recipe, rig, title
        )
        self._pending.append((pid, future))

    def _drain(self, keep: int) -> None:
        while len(self._pending) > keep:
            pid, future = self._pending.pop(0)
            try:
                future.result()
            except Exception as err:
                self._report_errors.append(f"{pid}: {err}")

    # ------------------------------------------------------------------ loops

    def run(
        self,
        count: int,
        /,
        *,
        on_part: Callable[[PartRecord], None] | None = None,
        stop: threading.Event | None = None,
        run_id: str | None = None,
    ) -> RunSummary:
        """Run `count` parts; stop cleanly between parts when `stop` is set.

        Returns
        -------
        RunSummary
            ``interrupted`` when `stop` ended the run before `count` parts.
        """
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise InputError(f"`count` must be a whole number >= 1; got {count!r}.")
        rid = run_id or _new_run_id()
        t0 = time.perf_counter()
        parts: list[PartRecord] = []
        plan = self._instances(count) if self._line is not None else [None] * count
        for k, instance in enumerate(plan, start=1):
            if stop is not None and stop.is_set():
                break
            record = self.run_part(index=k, instance=instance, run_id=rid)
            parts.append(record)
            if on_part is not None:
                on_part(record)
        self._drain(0)
        return RunSummary(
            run_id=rid,
            parts=tuple(parts),
            requested=count,
            interrupted=len(parts) < count,
            store=self.store_location,
            recipe_hash=self.recipe.content_hash,
            elapsed_s=time.perf_counter() - t0,
            report_errors=tuple(self._report_errors),
        )

    def repeat(
        self,
        count: int,
        /,
        *,
        part_id: str,
        on_part: Callable[[PartRecord], None] | None = None,
        stop: threading.Event | None = None,
    ) -> Any:
        """Measure one part `count` times: a repeatability study (gauge R&R, repeatability).

        On the simulated rig the same good part is put back each time with
        the placement scatter of a fixture (±0.2 mm, ±0.2°) and new camera
        noise. Every measurement is recorded (``run_kind = "repeatability"``).

        Returns
        -------
        lumiform.station.repeat.RepeatabilityStudy
        """
        from lumiform.station.repeat import repeatability_study

        if isinstance(count, bool) or not isinstance(count, int) or count < 2:
            raise InputError(f"a repeatability study needs --repeat >= 2; got {count!r}.")
        rid = _new_run_id()
        rng = np.random.default_rng(self.seed + 4242)
        parts = []
        for k in range(1, count + 1):
            if stop is not None and stop.is_set():
                break
            instance = None
            if self._line is not None:
                instance = ProductionPart(
                    part_id,
                    (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2))),
                    float(rng.uniform(-0.2, 0.2)),
                    (),
                    seed=int(rng.integers(0, 2**31 - 1)),
                )
            record = self.run_part(
                index=k, instance=instance, part_id=part_id, run_id=rid, run_kind="repeatability"
            )
            parts.append(record)
            if on_part is not None:
                on_part(record)
        self._drain(0)
        return repeatability_study(
            [p.measurements for p in parts],
            self.recipe,
            run_id=rid,
            part_id=part_id,
            requested=count,
        )
