"""The results store: ``lumiform results list|show|export|summary``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    HashOption,
    JsonFlag,
    PartIdOption,
    SinceOption,
    StoreOption,
    UntilOption,
    VerdictOption,
    note,
    out_console,
    print_json,
)
from lumiform.cli._vocabulary import example, former, renamed

results_app = typer.Typer(
    help="The results store: list, show, export and summarise inspections.",
    no_args_is_help=True,
    epilog=example(
        "lumiform results list --verdict FAIL --since 2025-01-01",
        "lumiform results summary --recipe part.toml   # yield, Cp and Cpk per measurement",
        "lumiform results export --csv results.csv",
    ),
)

FormerPart = Annotated[str | None, former("--part", "--part-id")]


def _open_results(store: str | None, *, readonly: bool = True):
    from lumiform.store import default_store, open_store

    return open_store(store or default_store(), readonly=readonly)


def _filters(verdict, part_id, recipe_hash, since, until, former_part=None) -> dict:
    part_id = renamed(part_id, former_part, default=None, now="--part-id", name="--part")
    return {
        "verdict": verdict,
        "part_id": part_id,
        "recipe_hash": recipe_hash,
        "since": since,
        "until": until,
    }


def _first_inspections(rows: list) -> list:
    """`rows` with each scan counted once per recipe version: its first selected inspection.

    Rows without a :func:`~lumiform.io.source_digest` (stored before lumiform
    recorded one) all count.
    """
    seen: set[tuple[str, str]] = set()
    out = []
    for r in rows:
        if r.source_digest is not None:
            key = (r.source_digest, r.recipe_hash)
            if key in seen:
                continue
            seen.add(key)
        out.append(r)
    return out


def _num(value: float | None, digits: int = 4) -> str:
    return "—" if value is None else f"{value:.{digits}g}"


@results_app.command(
    "list", epilog=example("lumiform results list --store results.db --verdict FAIL --json")
)
def results_list(
    store: StoreOption = None,
    verdict: VerdictOption = None,
    part_id: PartIdOption = None,
    recipe_hash: HashOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    limit: Annotated[int | None, typer.Option(min=1, help="At most this many rows.")] = None,
    as_json: JsonFlag = False,
    part: FormerPart = None,
) -> None:
    """List stored inspections, oldest first: id, part id, time, recipe hash, verdict.

    A re-inspection (the same scan under the same recipe version) names the
    inspection it repeats.
    """
    filters = _filters(verdict, part_id, recipe_hash, since, until, part)
    with _open_results(store) as db:
        rows = db.query(**filters, limit=limit)
        where = db.location
    if as_json:
        keys: tuple[str, ...] = ("id", "part_id", "time", "recipe_name", "recipe_hash")
        keys += ("verdict", "scan_path", "repeat_of")
        print_json([{k: getattr(r, k) for k in keys} for r in rows])
        return
    from rich.table import Table

    view = Table(title=f"Inspections — {where}")
    view.add_column("ID", justify="right")
    view.add_column("Part id")
    view.add_column("Time (UTC)")
    view.add_column("Recipe hash")
    view.add_column("Verdict")
    repeats = sum(r.repeat_of is not None for r in rows)
    if repeats:
        view.add_column("Repeat of", justify="right")
    for r in rows:
        colour = "green" if r.verdict == "PASS" else "red"
        cells = [str(r.id), r.part_id, r.time, r.recipe_hash[:19], f"[{colour}]{r.verdict}[/]"]
        if repeats:
            cells.append("" if r.repeat_of is None else str(r.repeat_of))
        view.add_row(*cells)
    out_console.print(view)
    note = f" ({repeats} re-inspection(s) of a scan already inspected)" if repeats else ""
    out_console.print(f"{len(rows)} inspection(s){note}")


@results_app.command("show", epilog=example("lumiform results show 12 --store results.db"))
def results_show(
    row_id: Annotated[int, typer.Argument(metavar="ID", help="Inspection id (see `list`).")],
    store: StoreOption = None,
) -> None:
    """Print one stored inspection as one JSON document: the row and its whole result."""
    with _open_results(store) as db:
        row = db.get(row_id)
    print_json(row.to_dict())


@results_app.command(
    "export", epilog=example("lumiform results export --csv fails.csv --verdict FAIL")
)
def results_export(
    csv_path: Annotated[Path, typer.Option("--csv", help="CSV file to write (atomically).")],
    store: StoreOption = None,
    verdict: VerdictOption = None,
    part_id: PartIdOption = None,
    recipe_hash: HashOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    part: FormerPart = None,
) -> None:
    """Export stored inspections as CSV: one row each, one column per measurement."""
    filters = _filters(verdict, part_id, recipe_hash, since, until, part)
    from lumiform.io import check_output_file
    from lumiform.store import write_results_csv

    check_output_file(csv_path, option="--csv")
    with _open_results(store) as db:
        rows = db.query(**filters)
    n = write_results_csv(csv_path, rows)
    note(f"wrote {n} inspection(s) to {csv_path}")


@results_app.command(
    "summary", epilog=example("lumiform results summary --store results.db --recipe part.toml")
)
def results_summary(
    store: StoreOption = None,
    recipe: Annotated[
        Path | None,
        typer.Option(help="Judge every selected result by this recipe (its limits count)."),
    ] = None,
    verdict: VerdictOption = None,
    part_id: PartIdOption = None,
    recipe_hash: HashOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    as_json: JsonFlag = False,
    part: FormerPart = None,
    all_inspections: Annotated[
        bool,
        typer.Option(
            "--all-inspections",
            help="Count every re-inspection of a scan too (by default a scan inspected "
            "again under the same recipe version counts once, by its first inspection).",
        ),
    ] = False,
) -> None:
    """Yield and, per measurement, n, mean, σ, yield, Cp and Cpk against the tolerances.

    Without --recipe, one summary per recipe hash (limits as stored). A scan
    inspected more than once under the same recipe version counts once (its
    first inspection) unless --all-inspections.
    """
    import dataclasses

    from lumiform.inspect.capability import summarize
    from lumiform.store import read_recipe

    filters = _filters(verdict, part_id, recipe_hash, since, until, part)
    rec = None if recipe is None else read_recipe(recipe)
    with _open_results(store) as db:
        rows = db.query(**filters)
    repeats = sum(r.repeat_of is not None for r in rows)
    left_out: dict[str, int] = {}
    if not all_inspections:
        counted = _first_inspections(rows)
        for r in rows:
            if r not in counted:
                key = "" if rec is not None else r.recipe_hash
                left_out[key] = left_out.get(key, 0) + 1
        rows = counted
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
                "reinspections_not_counted": left_out.get("" if rec is not None else h, 0),
                "repeatability": [
                    st.to_dict() for st in studies if rec is not None or st.recipe_hash == h
                ],
            }
            for (n, h), s in report
        ]
        print_json(payload)
        return
    from rich.table import Table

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
    if all_inspections and repeats:
        out_console.print(f"{repeats} re-inspection(s) of a scan already inspected: counted")
    elif left_out:
        out_console.print(
            f"{sum(left_out.values())} re-inspection(s) of a scan already inspected: not "
            "counted (--all-inspections counts them)"
        )
    if studies:
        from lumiform.cli.station import _repeat_table

        for study in studies:
            out_console.print(_repeat_table(study))


def _repeatability(rows):
    """The repeatability studies (``lumiform run --repeat``) among the selected rows."""
    from lumiform.station.repeat import studies_in

    return studies_in(rows)
