"""The results store: ``lumiform results list|show|export|summary``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from lumiform.cli._app import (
    HashOption,
    PartOption,
    SinceOption,
    StoreOption,
    UntilOption,
    VerdictOption,
    out_console,
)

results_app = typer.Typer(
    help="The results store: list, show, export and summarise inspections.",
    no_args_is_help=True,
)


def _open_results(store: str | None, *, readonly: bool = True):
    from lumiform.store import default_store, open_store

    return open_store(store or default_store(), readonly=readonly)


def _filters(verdict, part, recipe_hash, since, until) -> dict:
    return {
        "verdict": verdict,
        "part_id": part,
        "recipe_hash": recipe_hash,
        "since": since,
        "until": until,
    }


def _num(value: float | None, digits: int = 4) -> str:
    return "—" if value is None else f"{value:.{digits}g}"


@results_app.command("list")
def results_list(
    store: StoreOption = None,
    verdict: VerdictOption = None,
    part: PartOption = None,
    recipe_hash: HashOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    limit: Annotated[int | None, typer.Option(help="At most this many rows.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the rows as JSON.")] = False,
) -> None:
    """List stored inspections, oldest first: id, part, time, recipe hash, verdict."""
    with _open_results(store) as db:
        rows = db.query(**_filters(verdict, part, recipe_hash, since, until), limit=limit)
        where = db.location
    if as_json:
        keys = ("id", "part_id", "time", "recipe_name", "recipe_hash", "verdict", "scan_path")
        out_console.print_json(json.dumps([{k: getattr(r, k) for k in keys} for r in rows]))
        return
    view = Table(title=f"Inspections — {where}")
    view.add_column("ID", justify="right")
    view.add_column("Part")
    view.add_column("Time (UTC)")
    view.add_column("Recipe hash")
    view.add_column("Verdict")
    for r in rows:
        colour = "green" if r.verdict == "PASS" else "red"
        view.add_row(str(r.id), r.part_id, r.time, r.recipe_hash[:19], f"[{colour}]{r.verdict}[/]")
    out_console.print(view)
    out_console.print(f"{len(rows)} inspection(s)")


@results_app.command("show")
def results_show(
    row_id: Annotated[int, typer.Argument(metavar="ID", help="Inspection id (see `list`).")],
    store: StoreOption = None,
) -> None:
    """Print one stored inspection as JSON: the row and its whole result."""
    with _open_results(store) as db:
        row = db.get(row_id)
    text = json.dumps(row.to_dict(), indent=2, ensure_ascii=False)
    out_console.print(text, highlight=False, soft_wrap=True)


@results_app.command("export")
def results_export(
    csv_path: Annotated[Path, typer.Option("--csv", help="CSV file to write (atomically).")],
    store: StoreOption = None,
    verdict: VerdictOption = None,
    part: PartOption = None,
    recipe_hash: HashOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
) -> None:
    """Export stored inspections as CSV: one row each, one column per measurement."""
    from lumiform.store import write_results_csv

    with _open_results(store) as db:
        rows = db.query(**_filters(verdict, part, recipe_hash, since, until))
    n = write_results_csv(csv_path, rows)
    out_console.print(f"wrote {n} inspection(s) to {csv_path}")


@results_app.command("summary")
def results_summary(
    store: StoreOption = None,
    recipe: Annotated[
        Path | None,
        typer.Option(help="Judge every selected result by this recipe (its limits count)."),
    ] = None,
    verdict: VerdictOption = None,
    part: PartOption = None,
    recipe_hash: HashOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Yield and, per measurement, n, mean, σ, yield, Cp and Cpk against the tolerances.

    Without --recipe, one summary per recipe hash (limits as stored).
    """
    import dataclasses

    from lumiform.inspect.capability import summarize
    from lumiform.store import read_recipe

    rec = None if recipe is None else read_recipe(recipe)
    with _open_results(store) as db:
        rows = db.query(**_filters(verdict, part, recipe_hash, since, until))
    groups: dict[tuple[str, str], list] = {}
    for r in rows:
        if r.run_kind == "repeatability":
            continue  # one part measured again and again: summarised below, not capability
        key = ("", "") if rec is not None else (r.recipe_hash, r.recipe_name)
        groups.setdefault(key, []).append(r.result)
    report = []
    for (h, name), results in groups.items():
        summary = summarize(results, recipe=rec)
        label = (rec.name, rec.content_hash) if rec is not None else (name, h)
        report.append((label, summary))
    studies = _repeatability(rows)
    if as_json:
        payload = [
            {
                "recipe_name": n,
                "recipe_hash": h,
                **dataclasses.asdict(s),
                "repeatability": [
                    st.to_dict() for st in studies if rec is not None or st.recipe_hash == h
                ],
            }
            for (n, h), s in report
        ]
        out_console.print_json(json.dumps(payload, allow_nan=False))
        return
    if not report:
        out_console.print("no inspections match")
    for (name, h), s in report:
        view = Table(title=f"{name} — {h[:19]} — {s.n} inspection(s)")
        for col in ("Measurement", "Unit", "n", "Mean", "σ", "LSL", "USL", "Yield %", "Cp", "Cpk"):
            view.add_column(col, justify="left" if col in ("Measurement", "Unit") else "right")
        for m in s.measurements:
            view.add_row(
                m.name,
                m.unit,
                str(m.n),
                _num(m.mean, 6),
                _num(m.std),
                _num(m.lower, 6),
                _num(m.upper, 6),
                f"{m.yield_pct:.1f}",
                _num(m.cp, 3),
                _num(m.cpk, 3),
            )
        out_console.print(view)
        out_console.print(f"overall yield: {s.yield_pct:.1f} % ({s.n_pass} of {s.n} PASS)")
    if studies:
        from lumiform.cli.station import _repeat_table

        for study in studies:
            out_console.print(_repeat_table(study))


def _repeatability(rows):
    """The repeatability studies (``lumiform run --repeat``) among the selected rows."""
    from lumiform.station.repeat import studies_in

    return studies_in(rows)
