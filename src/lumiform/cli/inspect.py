"""Inspection: ``lumiform inspect`` and ``lumiform inspect-batch``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape as rich_escape
from rich.table import Table

from lumiform.cli._app import (
    JsonFlag,
    StoreOption,
    app,
    err_console,
    out_console,
    print_json,
    progress,
)
from lumiform.cli._vocabulary import example
from lumiform.cli.results import _open_results
from lumiform.errors import InputError


@app.command(
    "inspect",
    epilog=example(
        "lumiform inspect scan/ --recipe part.toml   # exit 0 PASS, 1 FAIL, 2 error",
        "lumiform inspect height.tiff --recipe part.toml --report report.html --json",
    ),
)
def inspect_part(
    source: Annotated[Path, typer.Argument(help="A scan folder or a height map file.")],
    recipe: Annotated[Path, typer.Option("--recipe", help="Inspection recipe (TOML).")],
    as_json: JsonFlag = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Also write the result to this JSON file.")
    ] = None,
    report: Annotated[
        Path | None,
        typer.Option(help="Also write a self-contained HTML report (figures in <name>_figures/)."),
    ] = None,
    store: StoreOption = None,
    no_store: Annotated[
        bool, typer.Option("--no-store", help="Do not record the result in a results store.")
    ] = False,
) -> None:
    """Judge a part against a recipe: exit 0 for PASS, 1 for FAIL, 2 for an error, 3 for a bug.

    Every inspection is recorded in the results store unless ``--no-store``.
    The outputs and the store are checked before the inspection starts; if the
    store then refuses the record, the message says which files were written.
    Inspecting a scan the store already holds under the same recipe version is
    recorded as a re-inspection, which ``results summary`` counts once.
    """
    import contextlib

    from lumiform import store as lstore
    from lumiform.io import check_output_file, source_digest

    if store is not None and no_store:
        raise InputError("--store and --no-store contradict each other; give one.")
    if out is not None:
        check_output_file(out, option="--out")
    if report is not None:
        if report.suffix.lower() not in (".html", ".htm"):
            raise InputError(f"a report is an HTML file; --report {report} must end in .html.")
        check_output_file(report, option="--report")
    rec = lstore.read_recipe(recipe)
    with contextlib.ExitStack() as stack:
        db = None if no_store else stack.enter_context(_open_results(store, readonly=False))
        with progress("inspecting") as step:
            from lumiform.pipeline import inspect_source

            result, hm, scan = inspect_source(source, rec, progress=step)
        written = []
        if report is not None:
            from lumiform.report.write import write_report

            write_report(
                report, result, heightmap=hm, recipe=rec, rig=None if scan is None else scan.meta
            )
            written.append(f"the report {report}")
        if out is not None:
            lstore.write_result(out, result)
            written.append(f"the result {out}")
        repeat_of = None
        if db is not None:
            try:
                row_id = db.add(
                    result,
                    part_id=source.name,
                    scan_path=str(source.resolve()),
                    report_path=report and str(report.resolve()),
                    source_digest=source_digest(source),
                )
                repeat_of = db.get(row_id).repeat_of
            except InputError as err:
                files = " and ".join(written) if written else "nothing else"
                raise InputError(
                    f"inspected ({result.verdict}) and wrote {files}, but the result is NOT "
                    f"recorded in the store: {err}"
                ) from None
    if as_json:
        import json

        print_json(json.loads(lstore.result_json(result)))
    else:
        colour = "green" if result.verdict == "PASS" else "red"
        out_console.print(f"[bold {colour}]{result.verdict}[/] — recipe {rec.content_hash[:19]}")
        for reason in result.reasons:
            out_console.print(f"  {rich_escape(reason)}", highlight=False, soft_wrap=True)
    if repeat_of is not None:
        err_console.print(
            f"re-inspection: the store holds this scan under this recipe version as inspection "
            f"{repeat_of}; `lumiform results summary` counts it once "
            "(--all-inspections counts every one)",
            highlight=False,
        )
    raise typer.Exit(result.exit_code)


@app.command(
    "inspect-batch",
    epilog=example(
        "lumiform inspect-batch scans/ --recipe part.toml --workers 2 --report reports/",
        "lumiform inspect-batch scans/ --recipe part.toml --scheduler tcp://host:8786 --json",
    ),
)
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
    as_json: JsonFlag = False,
    again: Annotated[
        bool,
        typer.Option(
            "--again",
            help="Also inspect the inputs the store already holds under this recipe version "
            "(recorded as re-inspections, counted once by `results summary`).",
        ),
    ] = False,
) -> None:
    """Inspect every scan and height map in FOLDER in parallel.

    Exit 0 when all PASS, 1 when any FAIL, 2 when any item had an error, 3 for
    a bug. Inputs the store already holds under this recipe version are not
    inspected again (a killed batch run again resumes) unless ``--again``.
    """
    import contextlib

    from lumiform.store import read_recipe

    if no_store and store is not None:
        raise InputError("--store and --no-store contradict each other; give one.")
    read_recipe(recipe)  # a bad recipe fails before the store is opened or created
    with contextlib.ExitStack() as stack:
        db = None if no_store else stack.enter_context(_open_results(store, readonly=False))
        bar = stack.enter_context(progress("inspecting"))

        def step(item, done: int, total: int) -> None:
            bar("parts", done, total)
            if item.status == "ERROR":  # each failed item as it happens (stderr)
                err_console.print(f"[red]error[/] {item.part_id}: {item.error}", highlight=False)

        from lumiform.pipeline.batch import run_batch

        batch = run_batch(
            folder,
            recipe,
            workers=workers,
            scheduler=scheduler,
            store=db,
            out_dir=out,
            report_dir=report,
            progress=step,
            again=again,
        )
        where = None if db is None else db.location
    if as_json:
        print_json(batch.to_dict())
        raise typer.Exit(batch.exit_code)

    view = Table(title=f"{len(batch.items)} part(s) — {recipe.name}")
    view.add_column("Part")
    view.add_column("Verdict")
    view.add_column("Reason")
    for item in batch.items:
        colour = {"PASS": "green", "FAIL": "red"}.get(item.status, "yellow")
        reason = item.error or "; ".join(item.result.reasons if item.result else [])
        if item.recorded_before:
            reason = f"recorded before (inspection {item.row_id}) {reason}".strip()
        view.add_row(item.part_id, f"[{colour}]{item.status}[/]", reason)
    out_console.print(view)
    counts = ", ".join(f"{batch.count(s)} {s}" for s in ("PASS", "FAIL", "ERROR"))
    before = sum(item.recorded_before for item in batch.items)
    stored = "" if where is None else f"; recorded in {where}"
    if before:
        stored += f" ({before} recorded before, not inspected again: --again inspects them)"
    pages = "" if report is None else f"; reports in {report}"
    out_console.print(f"{counts} in {batch.elapsed_s:.1f} s ({batch.workers}){stored}{pages}")
    raise typer.Exit(batch.exit_code)
