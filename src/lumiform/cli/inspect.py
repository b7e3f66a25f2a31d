"""Inspection: ``lumiform inspect`` and ``lumiform inspect-batch``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape as rich_escape
from rich.table import Table

from lumiform.cli._app import (
    StoreOption,
    _progress,
    app,
    err_console,
    out_console,
)
from lumiform.cli.results import _open_results
from lumiform.errors import InputError


@app.command("inspect")
def inspect_part(
    source: Annotated[Path, typer.Argument(help="A scan folder or a height map file.")],
    recipe: Annotated[Path, typer.Option("--recipe", help="Inspection recipe (TOML).")],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the whole result as JSON.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Also write the result as JSON.")
    ] = None,
    report: Annotated[
        Path | None,
        typer.Option(help="Also write a self-contained HTML report (figures in <name>_figures/)."),
    ] = None,
    store: Annotated[
        str | None,
        typer.Option(
            help="Results store the result is added to: an SQLite file or a postgresql:// URL "
            "(default: $LUMIFORM_STORE, else lumiform-results.db)."
        ),
    ] = None,
    no_store: Annotated[
        bool, typer.Option("--no-store", help="Do not record the result in a results store.")
    ] = False,
) -> None:
    """Judge a part against a recipe: exit 0 for PASS, 1 for FAIL, 2 for an error.

    Every inspection is recorded in the results store unless ``--no-store``.
    """
    from lumiform import store as lstore
    from lumiform.pipeline import inspect_source
    from lumiform.report.write import write_report

    if store is not None and no_store:
        raise InputError("--store and --no-store contradict each other; give one.")
    rec = lstore.read_recipe(recipe)
    with err_console.status("inspecting…") as status:
        result, hm, scan = inspect_source(source, rec, progress=_progress(status))
    if report is not None:
        write_report(
            report, result, heightmap=hm, recipe=rec, rig=None if scan is None else scan.meta
        )
    if out is not None:
        lstore.write_result(out, result)
    if not no_store:
        with lstore.open_store(store or lstore.default_store()) as db:
            db.add(
                result,
                part_id=source.name,
                scan_path=str(source.resolve()),
                report_path=report and str(report.resolve()),
            )
    if as_json:
        out_console.print(lstore.result_json(result), highlight=False, soft_wrap=True)
    else:
        colour = "green" if result.verdict == "PASS" else "red"
        out_console.print(f"[bold {colour}]{result.verdict}[/] — recipe {rec.content_hash[:19]}")
        for reason in result.reasons:
            out_console.print(f"  {rich_escape(reason)}", highlight=False, soft_wrap=True)
    raise typer.Exit(result.exit_code)


@app.command("inspect-batch")
def inspect_batch(
    folder: Annotated[Path, typer.Argument(help="Folder of scan folders and/or height maps.")],
    recipe: Annotated[Path, typer.Option("--recipe", help="Inspection recipe (TOML).")],
    workers: Annotated[
        int | None, typer.Option(help="Worker processes (default: one per CPU).")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="Run on this Dask distributed scheduler (tcp://host:port).")
    ] = None,
    store: StoreOption = None,
    no_store: Annotated[
        bool, typer.Option("--no-store", help="Do not record the results in a store.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write <part>.json per part and batch.json.")
    ] = None,
    report: Annotated[
        Path | None,
        typer.Option(
            "--report",
            help="Write each part's HTML report, <part>.html with its figures, into this folder.",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the batch report as JSON.")] = (
        False
    ),
) -> None:
    """Inspect every scan and height map in FOLDER in parallel.

    Exit 0 when all PASS, 1 when any FAIL, 2 when any item had an error.
    """
    import contextlib

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from lumiform.pipeline.batch import run_batch
    from lumiform.store import read_recipe

    if no_store and store is not None:
        raise InputError("--store and --no-store contradict each other; give one.")
    read_recipe(recipe)  # a bad recipe fails before the store is opened or created
    with contextlib.ExitStack() as stack:
        db = None if no_store else stack.enter_context(_open_results(store, readonly=False))
        bar = stack.enter_context(
            Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=err_console,
                transient=True,
            )
        )
        task = bar.add_task("inspecting", total=None)

        def step(item, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)
            if item.status == "ERROR":
                bar.console.print(f"[red]error[/] {item.part_id}: {item.error}", highlight=False)

        batch = run_batch(
            folder,
            recipe,
            workers=workers,
            scheduler=scheduler,
            store=db,
            out_dir=out,
            report_dir=report,
            progress=step,
        )
        where = None if db is None else db.location
    if as_json:
        out_console.print_json(json.dumps(batch.to_dict(), allow_nan=False))
        raise typer.Exit(batch.exit_code)
    view = Table(title=f"{len(batch.items)} part(s) — {recipe.name}")
    view.add_column("Part")
    view.add_column("Verdict")
    view.add_column("Reason")
    for item in batch.items:
        colour = {"PASS": "green", "FAIL": "red"}.get(item.status, "yellow")
        reason = item.error or "; ".join(item.result.reasons if item.result else [])
        view.add_row(item.part_id, f"[{colour}]{item.status}[/]", reason)
    out_console.print(view)
    counts = ", ".join(f"{batch.count(s)} {s}" for s in ("PASS", "FAIL", "ERROR"))
    stored = "" if where is None else f"; recorded in {where}"
    pages = "" if report is None else f"; reports in {report}"
    out_console.print(f"{counts} in {batch.elapsed_s:.1f} s ({batch.workers}){stored}{pages}")
    raise typer.Exit(batch.exit_code)
