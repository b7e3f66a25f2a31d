"""Batch inspection: every scan folder and height map of a folder, in parallel.

:func:`run_batch` finds the inputs (:func:`find_inputs`), inspects them in
worker processes on this machine — or, with ``scheduler="tcp://host:8786"``, on
a Dask distributed cluster — and collects the results in the calling process,
which alone writes the results store (one transaction per part, in the order
they finish) and the output folder. An item that fails (an unreadable file, a
scan that does not reconstruct, a bug) is reported with its error and does not
stop the others.

A batch is resumable: an input already recorded in the store under the same
recipe version (the same :func:`lumiform.io.source_digest` and recipe hash,
whatever its file name) is not inspected again — its stored verdict is
reported — so a batch killed half-way and run again records each part once.
``again=True`` inspects those too; the store marks the new rows as
re-inspections (``repeat_of``), which ``lumiform results summary`` counts once.

Each item runs :func:`lumiform.pipeline.inspect_source`, as ``lumiform
inspect`` does; :mod:`lumiform.inspect` itself stays pure judgement and reads
no files.

::

    from lumiform.pipeline.batch import run_batch
    from lumiform.store import open_store
    with open_store("results.db") as store:
        report = run_batch("scans/", "part.toml", workers=2, store=store)
    report.exit_code          # 0 all PASS, 1 any FAIL, 2 any input error, 3 any bug
    [(i.part_id, i.status, i.error) for i in report.items]

On a cluster the workers open the same paths as the caller (a shared file
system), and the recipe's reference is loaded once per worker process. Local
workers exit as soon as the calling process dies (a ``kill -9`` of the batch
leaves no worker writing reports). Local
workers are started by ``forkserver`` (``spawn`` where there is none), never by
``fork``, so — as always with those start methods — a script that calls
:func:`run_batch` with more than one worker must do so under
``if __name__ == "__main__":``.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from lumiform._crash import EXIT_FAIL, EXIT_INPUT, EXIT_INTERNAL, EXIT_OK, crash_report
from lumiform.errors import InputError, LumiformError
from lumiform.inspect import (
    InspectionResult,
)
from lumiform.io._atomic import atomic_write_bytes, is_temporary_name
from lumiform.io.formats import HEIGHTMAP_SUFFIXES
from lumiform.io.scan import SCAN_TOML, source_digest
from lumiform.pipeline.inspection import inspect_source
from lumiform.store.files import read_recipe, result_json
from lumiform.store.sql import Store

__all__ = [
    "STATUSES",
    "BatchItem",
    "BatchReport",
    "find_inputs",
    "run_batch",
]

#: What an item can end as.
STATUSES = ("PASS", "FAIL", "ERROR")
#: Seconds to wait for a Dask scheduler to answer.
SCHEDULER_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class BatchItem:
    """The outcome of one input of a batch.

    Attributes
    ----------
    source : str
        The scan folder or height map file.
    part_id : str
        Its name (as ``lumiform inspect`` stores it).
    status : str
        ``"PASS"``, ``"FAIL"`` or ``"ERROR"``.
    result : InspectionResult or None
        None for an error (without the in-memory maps).
    error : str or None
        What went wrong, one line (for a bug, the line that names its crash log,
        as the command line prints it: :func:`lumiform._crash.crash_report`).
    detail : str or None
        The traceback, for an error that is not a lumiform error (a bug).
    elapsed_s : float
        Time the worker spent on it.
    row_id : int or None
        Its row in the results store.
    json_path : str or None
        Its result file in the output folder.
    report_path : str or None
        Its HTML report (``run_batch(..., report_dir=)``).
    internal : bool
        The error is lumiform's, not the input's: a bug, a worker that died or
        a result that could not come back (the batch then exits 3).
    recorded_before : bool
        Not inspected: the store already held this input under this recipe
        version (row :attr:`row_id`; its verdict and reasons are the stored ones).
    repeat_of : int or None
        Inspected again (``again=True``): the row of its first inspection.
    """

    source: str
    part_id: str
    status: str
    result: InspectionResult | None = None
    error: str | None = None
    detail: str | None = None
    elapsed_s: float = 0.0
    row_id: int | None = None
    json_path: str | None = None
    report_path: str | None = None
    internal: bool = False
    recorded_before: bool = False
    repeat_of: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """Everything but the result itself (``verdict`` and reasons instead)."""
        return {
            "source": self.source,
            "part_id": self.part_id,
            "status": self.status,
            "reasons": [] if self.result is None else self.result.reasons,
            "error": self.error,
            "elapsed_s": self.elapsed_s,
            "row_id": self.row_id,
            "json_path": self.json_path,
            "report_path": self.report_path,
            "internal": self.internal,
            "recorded_before": self.recorded_before,
            "repeat_of": self.repeat_of,
        }


@dataclass(frozen=True)
class BatchReport:
    """All items of a batch, in the order of the inputs.

    Attributes
    ----------
    items : tuple of BatchItem
    elapsed_s : float
        Wall time of the whole batch.
    workers : str
        Where it ran (``"2 processes"``, ``"in process"``, ``"dask tcp://…"``).
    """

    items: tuple[BatchItem, ...]
    elapsed_s: float
    workers: str

    def count(self, status: str) -> int:
        """Number of items with `status` (``"PASS"``, ``"FAIL"``, ``"ERROR"``)."""
        return sum(item.status == status for item in self.items)

    @property
    def exit_code(self) -> int:
        """3 if any item hit a bug, else 2 if any errored, else 1 if any FAILed, else 0."""
        if any(item.status == "ERROR" and item.internal for item in self.items):
            return EXIT_INTERNAL
        if self.count("ERROR"):
            return EXIT_INPUT
        return EXIT_FAIL if self.count("FAIL") else EXIT_OK

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: counts, exit code and every item."""
        return {
            "n": len(self.items),
            **{status.lower(): self.count(status) for status in STATUSES},
            "exit_code": self.exit_code,
            "elapsed_s": self.elapsed_s,
            "workers": self.workers,
            "items": [item.to_dict() for item in self.items],
        }


def find_inputs(
    folder: str | os.PathLike[str], /, *, exclude: Sequence[str | os.PathLike[str]] = ()
) -> list[Path]:
    """The scan folders and height map files directly inside `folder`, by name.

    A scan folder is a sub-folder holding ``scan.toml``; a height map is a file
    that :func:`lumiform.io.read_heightmap` reads (``.tif``, ``.tiff``, ``.x3p``,
    ``.sdf``, ``.gwy``, ``.csv``, ``.xyz``). Hidden names, temporary leftovers of
    interrupted writes and the paths in `exclude` (the recipe's reference) are
    skipped; sub-folders without ``scan.toml`` are not searched.

    Raises
    ------
    InputError
        `folder` is not a folder.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     for name in ("b.tiff", "a.x3p", "notes.txt", ".hidden.tiff"):
    ...         _ = (pathlib.Path(d) / name).write_bytes(b"")
    ...     [p.name for p in find_inputs(d)]
    ['a.x3p', 'b.tiff']
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root} is not a folder; give the folder holding the scans.")
    skip = {Path(p).resolve() for p in exclude}
    found = []
    for path in sorted(root.iterdir(), key=lambda p: p.name):
        if path.name.startswith(".") or is_temporary_name(path.name):
            continue
        if path.resolve() in skip:
            continue
        if path.is_dir():
            if (path / SCAN_TOML).is_file():
                found.append(path)
        elif path.suffix.lower() in HEIGHTMAP_SUFFIXES:
            found.append(path)
    return found


# ---------------------------------------------------------------------- one item


def _inspect_task(source: str, recipe_path: str, report_dir: str | None = None) -> BatchItem:
    """Inspect one input in a worker; never raises (an error becomes an ERROR item).

    With `report_dir`, the worker also writes the item's HTML report there
    (``<part>.html``, from the maps it holds); a report that cannot be written
    makes the item an ERROR that names the verdict.
    """
    start = time.perf_counter()
    part_id = Path(source).name
    try:
        recipe = read_recipe(recipe_path)
        result, hm, scan = inspect_source(source, recipe)
    except LumiformError as err:
        return BatchItem(
            source, part_id, "ERROR", error=str(err), elapsed_s=time.perf_counter() - start
        )
    except Exception as err:  # a bug: log the traceback, go on with the other items
        return BatchItem(
            source,
            part_id,
            "ERROR",
            error=crash_report(err, argv=["inspect-batch item", source, recipe_path]),
            detail=traceback.format_exc(),
            elapsed_s=time.perf_counter() - start,
            internal=True,
        )
    item = BatchItem(
        source,
        part_id,
        result.verdict,
        result=replace(result, comparison=None),  # the maps stay in the worker
        elapsed_s=time.perf_counter() - start,
    )
    if report_dir is None:
        return item
    from lumiform.report.write import write_report

    page = Path(report_dir) / f"{part_id}.html"
    try:
        write_report(
            page, result, heightmap=hm, recipe=recipe, rig=None if scan is None else scan.meta
        )
    except LumiformError as err:
        return replace(
            item, status="ERROR", error=f"inspected ({result.verdict}) but {err}", result=None
        )
    return replace(item, report_path=str(page), elapsed_s=time.perf_counter() - start)


# ---------------------------------------------------------------------- executors


Task = Callable[[str, str], BatchItem]

#: What an item that kills its worker process (a crash in native code, out of memory) ends as.
_DIED = (
    "its worker process died while inspecting it (a crash in native code or out of "
    "memory); the other items were inspected"
)


def _exit_with_parent() -> None:
    """In a worker: exit at once when the batch's process dies (killed, crashed).

    A worker otherwise goes on with its item after its parent is gone — writing
    a report nobody records — until it next asks for work. A daemon thread waits
    on the parent's sentinel (ready when the parent ends, for ``forkserver`` and
    ``spawn`` workers alike) and ends the worker; what it was writing stays a
    temporary that the next run removes (:mod:`lumiform.io._atomic`).
    """
    import threading
    from multiprocessing.connection import wait

    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch() -> None:
        wait([parent.sentinel])
        os._exit(EXIT_INTERNAL)

    threading.Thread(target=watch, name="lumiform-parent-watch", daemon=True).start()


def _round(
    sources: list[str], recipe_path: str, n: int, ctx: Any, task: Task, broken: list[str]
) -> Iterator[BatchItem]:
    """One pool of `n` processes over `sources`; the sources a dead worker took go to `broken`."""
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_exit_with_parent)
    try:
        futures: dict[Future[BatchItem], str] = {
            pool.submit(task, source, recipe_path): source for source in sources
        }
        for future in as_completed(futures):
            source = futures[future]
            try:
                yield future.result()
            except BrokenProcessPool:  # every unfinished item of the pool fails with it
                broken.append(source)
            except Exception as err:  # e.g. a result that cannot be sent back
                yield BatchItem(
                    source,
                    Path(source).name,
                    "ERROR",
                    error=f"the worker could not return the result ({type(err).__name__}: {err})",
                    internal=True,
                )
    finally:  # stopped early (Ctrl-C, the caller gave up): do not start the remaining items
        pool.shutdown(wait=True, cancel_futures=True)


def _local(
    sources: list[str], recipe_path: str, workers: int, *, task: Task | None = None
) -> Iterator[BatchItem]:
    """Items as they finish, from `workers` processes (in this process for one).

    A worker that dies takes the whole pool down; the items it left unfinished
    are run once more in a new pool, and those caught in a second death one by
    one, so that only the item that kills its worker ends as an error.
    """
    run = _inspect_task if task is None else task
    if workers == 1:
        for source in sources:
            yield run(source, recipe_path)
        return
    methods = multiprocessing.get_all_start_methods()
    # never fork: the caller may run threads (a progress bar, a Dask client)
    ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    if ctx.get_start_method() == "forkserver":
        ctx.set_forkserver_preload(["lumiform.pipeline.batch"])
    pending = list(sources)
    for _attempt in range(2):
        broken: list[str] = []
        yield from _round(pending, recipe_path, min(workers, len(pending)), ctx, run, broken)
        if not broken:
            return
        pending = broken
    for source in pending:
        broken = []
        yield from _round([source], recipe_path, 1, ctx, run, broken)
        if broken:
            yield BatchItem(source, Path(source).name, "ERROR", error=_DIED, internal=True)


def _dask(
    sources: list[str], recipe_path: str, scheduler: str, report_dir: str | None = None
) -> Iterator[BatchItem]:
    """Items as they finish, from the workers of the Dask cluster at `scheduler`."""
    try:
        import distributed
    except ImportError:
        raise InputError(
            "--scheduler needs Dask distributed; install it with pip install 'lumiform[dask]'."
        ) from None
    try:  # checked first: a Client that fails on a malformed address complains when collected
        distributed.comm.get_address_host_port(scheduler)
    except ValueError as err:
        raise InputError(
            f"--scheduler {scheduler!r} is not a Dask scheduler address ({err}); "
            "write tcp://host:8786."
        ) from None
    try:
        client = distributed.Client(
            scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s", set_as_default=False
        )
    except (OSError, TimeoutError, ValueError) as err:
        raise InputError(
            f"cannot reach the Dask scheduler at {scheduler} ({err}); start one "
            "(`dask scheduler`, then `dask worker <address>` on each machine) or fix the address."
        ) from None
    with client:
        futures = client.map(
            _inspect_task, sources, recipe_path=recipe_path, report_dir=report_dir, pure=False
        )
        by_key = {f.key: s for f, s in zip(futures, sources, strict=True)}
        for future in distributed.as_completed(futures, loop=client.loop):
            try:
                yield future.result()
            except Exception as err:  # the worker died (KilledWorker) or lost the task
                source = by_key[future.key]
                yield BatchItem(
                    source,
                    Path(source).name,
                    "ERROR",
                    error=f"the cluster could not run the item ({type(err).__name__}: {err})",
                    internal=True,
                )


# ---------------------------------------------------------------------- the batch


def _record(
    item: BatchItem, store: Store | None, out_dir: Path | None, digest: str | None = None
) -> BatchItem:
    """Store the item's result and write its JSON; a failure here makes it an ERROR.

    An item recorded before (:attr:`BatchItem.recorded_before`) only gets its
    JSON written; `digest` is the input's :func:`~lumiform.io.source_digest`.
    """
    result = item.result
    if result is None:
        return item
    try:
        if out_dir is not None:
            target = out_dir / f"{item.part_id}.json"
            atomic_write_bytes(target, (result_json(result) + "\n").encode("utf-8"))
            item = replace(item, json_path=str(target))
        if store is not None and not item.recorded_before:
            row = store.add(
                result,
                part_id=item.part_id,
                scan_path=item.source,
                report_path=item.report_path,
                source_digest=digest,
            )
            item = replace(item, row_id=row, repeat_of=store.get(row).repeat_of)
    except LumiformError as err:
        return replace(item, status="ERROR", error=f"inspected ({item.status}) but {err}")
    return item


def _digests(sources: list[str]) -> dict[str, str]:
    """:func:`~lumiform.io.source_digest` of each readable input (the others error later)."""
    out = {}
    for source in sources:
        try:
            out[source] = source_digest(source)
        except InputError:
            continue
    return out


def _recorded(
    sources: list[str], digests: dict[str, str], store: Store, recipe_hash: str
) -> dict[str, BatchItem]:
    """The inputs the store already holds under `recipe_hash`, as items (not inspected again)."""
    out: dict[str, BatchItem] = {}
    for source in sources:
        if source not in digests:
            continue
        rows = store.query(source_digest=digests[source], recipe_hash=recipe_hash, limit=1)
        if not rows:
            continue
        row = rows[0]
        try:
            result = row.result
        except InputError:  # a damaged stored result: inspect the input again
            continue
        out[source] = BatchItem(
            source,
            Path(source).name,
            row.verdict,
            result=result,
            row_id=row.id,
            report_path=row.report_path,
            recorded_before=True,
        )
    return out


def _output_folder(folder: str | os.PathLike[str], option: str) -> Path:
    """`folder`, created if missing; an InputError naming `option` if it cannot be."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder; choose another {option}.")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create the output folder {out}: {err.strerror}.") from None
    return out


def run_batch(
    folder: str | os.PathLike[str],
    recipe: str | os.PathLike[str],
    /,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    store: Store | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    report_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[BatchItem, int, int], None] | None = None,
    again: bool = False,
) -> BatchReport:
    """Inspect every scan folder and height map in `folder` against `recipe`.

    Parameters
    ----------
    folder : str or os.PathLike
        Inputs as :func:`find_inputs` finds them (the recipe's reference is skipped).
    recipe : str or os.PathLike
        The recipe file (read here first, so a bad recipe fails before any work).
    workers : int, optional
        Local worker processes (default: the number of CPUs, at most one per
        input); ``1`` inspects in this process. Not with `scheduler`.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``): the
        items run on its workers instead.
    store : Store, optional
        Records every inspected item (:func:`lumiform.store.open_store`),
        from this process only, one transaction per item as it finishes.
    out_dir : str or os.PathLike, optional
        Writes ``<part>.json`` per inspected item and ``batch.json`` (the report).
    report_dir : str or os.PathLike, optional
        Writes each inspected item's HTML report, ``<part>.html`` with its
        figures folder (:func:`lumiform.report.write.write_report`), from the worker
        that holds its maps (with `scheduler`: a folder every worker can write).
    progress : callable, optional
        ``progress(item, done, total)`` after each item (in this process).
    again : bool
        Inspect inputs the store already holds under this recipe version too
        (recorded as re-inspections, ``repeat_of`` their first row); by default
        they are reported from the store and not inspected (a killed batch run
        again resumes where it stopped).

    Returns
    -------
    BatchReport
        ``.exit_code``: 0 all PASS, 1 any FAIL, 2 any input error, 3 any internal
        error (a bug, or a worker that died).

    Raises
    ------
    InputError
        The folder holds no input, the recipe is invalid, `workers` is not a
        positive whole number or is given with `scheduler`, or the scheduler
        cannot be reached (before any item is inspected).
    """
    recipe_path = Path(recipe).resolve()
    rec = read_recipe(recipe_path)
    exclude: list[Path] = [recipe_path]
    ref = rec.reference
    if ref is not None:
        for name in (ref.heightmap, ref.golden_model, ref.cad):
            if name is not None:
                exclude.append(Path(rec.base_dir) / name)
    sources = [str(p.resolve()) for p in find_inputs(folder, exclude=exclude)]
    if not sources:
        raise InputError(
            f"{folder}: no scan folders (with {SCAN_TOML}) or height maps "
            f"({', '.join(HEIGHTMAP_SUFFIXES)}) to inspect."
        )
    if scheduler is not None and workers is not None:
        raise InputError(
            "`workers` does not apply with `scheduler`: the cluster's workers run the items "
            "(drop --workers, or drop --scheduler to run locally)."
        )
    if workers is not None and (
        not isinstance(workers, int | float)
        or isinstance(workers, bool)
        or int(workers) != workers
        or workers < 1
    ):
        raise InputError(f"`workers` must be a whole number >= 1; got {workers!r}.")
    out = None if out_dir is None else _output_folder(out_dir, "--out")
    pages = None if report_dir is None else str(_output_folder(report_dir, "--report").resolve())
    start = time.perf_counter()
    digests = _digests(sources) if store is not None else {}
    done: dict[str, BatchItem] = {}
    if store is not None and not again:
        for source, item in _recorded(sources, digests, store, rec.content_hash).items():
            done[source] = _record(item, store, out)
            if progress is not None:
                progress(done[source], len(done), len(sources))
    todo = [s for s in sources if s not in done]
    if scheduler is not None:
        where = f"dask {scheduler}"
        stream = _dask(todo, str(recipe_path), scheduler, pages) if todo else iter(())
    else:
        n = max(1, min(int(workers or os.cpu_count() or 1), len(todo)))
        where = "in process" if n == 1 else f"{n} processes"
        task = None if pages is None else functools.partial(_inspect_task, report_dir=pages)
        stream = _local(todo, str(recipe_path), n, task=task)
    for item in stream:
        item = _record(item, store, out, digests.get(item.source))
        done[item.source] = item
        if progress is not None:
            progress(item, len(done), len(sources))
    items = tuple(
        done.get(s)
        or BatchItem(s, Path(s).name, "ERROR", error="no result came back", internal=True)
        for s in sources
    )
    report = BatchReport(items=items, elapsed_s=time.perf_counter() - start, workers=where)
    if out is not None:
        atomic_write_bytes(
            out / "batch.json",
            (json.dumps(report.to_dict(), indent=2, ensure_ascii=False) + "\n").encode("utf-8"),
        )
    return report
