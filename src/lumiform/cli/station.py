"""The station: ``lumiform rig``, ``teach``, ``recipe`` and ``run`` (over lumiform.station)."""

from __future__ import annotations

import json
import signal
import threading
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from lumiform.cli._app import _progress, app, err_console, out_console
from lumiform.errors import InputError

rig_app = typer.Typer(help="The rig file: its devices and calibrations.", no_args_is_help=True)
recipe_app = typer.Typer(help="Recipes: check, draw, list versions.", no_args_is_help=True)

RigArg = Annotated[Path, typer.Argument(help="The rig file. Example: rig.toml")]
JsonOption = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]
StoreOpt = Annotated[
    str | None,
    typer.Option(
        "--store",
        help="Results store: an SQLite file or a postgresql:// URL (default: $LUMIFORM_STORE, "
        "else lumiform-results.db). Example: --store results.db",
    ),
]


def _dump(payload: object) -> None:
    out_console.print(json.dumps(payload, indent=2, ensure_ascii=False), highlight=False)


# ---------------------------------------------------------------------- rig


@rig_app.command("init")
def rig_init(
    rig: RigArg,
    name: Annotated[
        str, typer.Option("--name", help="The rig's name (\\[rig] name). Example: --name 'line 3'")
    ] = "simulated station",
) -> None:
    """Write a starter rig file: the simulated photometric-stereo station.

    Example: lumiform rig init rig.toml
    """
    from lumiform.station import write_rig_template

    write_rig_template(rig, rig_name=name)
    out_console.print(f"wrote {rig}; next: lumiform calibrate lights --rig {rig}")


@rig_app.command("show")
def rig_show(
    rig: RigArg,
    strict: Annotated[
        bool, typer.Option("--strict", help="A stale calibration is an error (exit 2).")
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Print the rig's calibrations; flag missing (exit 2) and stale ones.

    Example: lumiform rig show rig.toml
    """
    from lumiform.station import rig_status

    status = rig_status(rig)
    if as_json:
        _dump(status.to_dict())
    else:
        age = status.max_calibration_age_days
        out_console.print(
            f"[bold]{status.name or '(unnamed rig)'}[/] — {status.modality}, {status.path} "
            f"(camera {status.devices.get('camera')}, light {status.devices.get('light')}; "
            f"stale after {'—' if age is None else f'{age:g} days'})",
            highlight=False,
        )
        view = Table()
        for col in (
            "Calibration",
            "Needed",
            "Date (UTC)",
            "Age (days)",
            "Values",
            "Hash",
            "State",
        ):
            view.add_column(col)
        for c in status.calibrations:
            state = {"missing": "[red]missing[/]", "stale": "[yellow]stale[/]"}.get(
                c.problem or "", "[green]ok[/]"
            )
            view.add_row(
                c.kind,
                "yes" if c.required else "no",
                c.date or "—",
                "—" if c.age_days is None else f"{c.age_days:.1f}",
                c.summary,
                "—" if c.sha256 is None else c.sha256[:19],
                state,
            )
        out_console.print(view)
        if status.history:
            out_console.print(
                f"{len(status.history)} earlier calibration(s) in [[history]]", markup=False
            )
        for line in status.problems:
            err_console.print(f"[yellow]warning:[/] {line}", highlight=False)
    missing = [c for c in status.calibrations if c.problem == "missing"]
    stale = [c for c in status.calibrations if c.problem == "stale"]
    if missing or (strict and stale):
        raise typer.Exit(2)


# ---------------------------------------------------------------------- teach


def _proposal_table(result) -> Table:
    view = Table(title=f"Taught {result.recipe_path} ({result.recipe_hash[:19]})")
    for col in ("Measurement", "Tool", "Region", "n", "Mean", "σ", "Tolerance ±", "Set by"):
        view.add_column(
            col, justify="right" if col in ("n", "Mean", "σ", "Tolerance ±") else "left"
        )
    for p in result.proposals:
        view.add_row(
            p.name,
            p.tool,
            p.region or "—",
            str(p.n),
            f"{p.mean:.4f} {p.unit}",
            f"{p.sigma:.4f}",
            f"{p.tolerance:g}",
            p.basis,
        )
    return view


@app.command("teach")
def teach_cmd(
    sources: Annotated[
        list[Path] | None,
        typer.Argument(help="Good parts: scan folders or height maps (at least 3)."),
    ] = None,
    out: Annotated[
        Path, typer.Option("--out", help="The recipe to write. Example: --out part.toml")
    ] = Path("part.toml"),
    rig: Annotated[
        Path | None,
        typer.Option(
            "--rig", help="Capture the good parts with this rig instead. Example: --rig rig.toml"
        ),
    ] = None,
    count: Annotated[
        int, typer.Option("--count", min=3, help="With --rig: good parts to capture.")
    ] = 5,
    name: Annotated[str | None, typer.Option("--name", help="The recipe's name.")] = None,
    sigma: Annotated[
        float, typer.Option("--sigma", help="Tolerances: ± this many σ of the good parts.")
    ] = 6.0,
    store: StoreOpt = None,
    as_json: JsonOption = False,
) -> None:
    """Teach a part from good parts: golden model + starter recipe, and what it proposes.

    Tolerances are floored by the repeatability of the latest `run --repeat`
    study in --store (when given). Example: lumiform teach --rig rig.toml --count 5
    --out part.toml
    """
    from lumiform.station.teach import teach, teach_from_rig

    if bool(sources) == (rig is not None):
        raise InputError("give good parts (scan folders or height maps) or --rig, not both.")
    rep = None
    if store is not None:
        from lumiform.station.repeat import repeatability_sigmas
        from lumiform.store import open_store

        with open_store(store, readonly=True) as db:
            rep = repeatability_sigmas(db)
    with err_console.status("teaching…") as status:
        if rig is not None:

            def present(k: int) -> None:
                typer.prompt(f"Put good part {k} in place and press Enter", default="")

            result = teach_from_rig(
                rig,
                out,
                count=count,
                name=name,
                sigma=sigma,
                repeatability=rep,
                present=present,
                progress=_progress(status),
            )
        else:
            result = teach(
                sources or [],
                out,
                name=name,
                sigma=sigma,
                repeatability=rep,
                progress=_progress(status),
            )
    if as_json:
        _dump(result.to_dict())
        return
    out_console.print(_proposal_table(result))
    rule = result.rule
    out_console.print(
        f"defect rule {rule['name']!r}: deviation beyond {rule['threshold_mm']:g} mm and "
        f"{rule['threshold_sigma']:g} spreads of the model, ≥ {rule['min_area_mm2']:g} mm², in "
        f"region part {[round(v, 2) for v in rule['region_mm']]} mm",
        highlight=False,
    )
    out_console.print(f"wrote {result.recipe_path} and {result.model_path.name}")


# ---------------------------------------------------------------------- recipe


@recipe_app.command("check")
def recipe_check(
    recipe: Annotated[Path, typer.Argument(help="The recipe. Example: part.toml")],
    rig: Annotated[
        Path | None, typer.Option("--rig", help="Check it against this rig file.")
    ] = None,
    scan: Annotated[
        Path | None, typer.Option("--scan", help="Check that this scan is from its rig.")
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Validate a recipe against its model and rig: exit 0 when fine, 2 with errors.

    Example: lumiform recipe check part.toml --rig rig.toml
    """
    from lumiform.station.recipes import check_recipe

    result = check_recipe(recipe, rig=rig, scan=scan)
    if as_json:
        _dump(result.to_dict())
    else:
        out_console.print(f"{recipe} ({result.recipe_hash[:19]})", highlight=False)
        for item in result.checked:
            out_console.print(f"  [green]ok[/] {item}", highlight=False)
        for item in result.warnings:
            out_console.print(f"  [yellow]warning[/] {item}", highlight=False)
        for item in result.errors:
            err_console.print(f"  [red]error[/] {item}", highlight=False)
    if not result.ok:
        raise typer.Exit(2)


@recipe_app.command("show")
def recipe_show(
    recipe: Annotated[Path, typer.Argument(help="The recipe. Example: part.toml")],
    out: Annotated[
        Path, typer.Option("--out", help="The PNG to write. Example: --out regions.png")
    ],
) -> None:
    """Draw the measurement and defect regions on the reference height map (mm axes).

    Example: lumiform recipe show part.toml --out regions.png
    """
    from lumiform.station.recipes import draw_recipe

    draw_recipe(recipe, out)
    out_console.print(f"wrote {out}")


@recipe_app.command("versions")
def recipe_versions_cmd(
    recipe: Annotated[Path, typer.Argument(help="The recipe. Example: part.toml")],
    as_json: JsonOption = False,
) -> None:
    """List the archived versions of a recipe (records refer to them by hash).

    Example: lumiform recipe versions part.toml
    """
    from lumiform.station.recipes import recipe_versions

    versions = recipe_versions(recipe)
    if as_json:
        _dump([v.to_dict() for v in versions])
        return
    view = Table(title=f"Versions of {recipe}")
    for col in ("Hash", "Archived (UTC)", "Current", "File"):
        view.add_column(col)
    for v in versions:
        view.add_row(v.recipe_hash[:19], v.saved_utc, "yes" if v.current else "", str(v.path))
    out_console.print(view)


# ---------------------------------------------------------------------- run


def _repeat_table(study) -> Table:
    view = Table(
        title=f"Repeatability of {study.part_id}: {study.repeats} measurements "
        f"(run {study.run_id})"
    )
    for col in ("Measurement", "n", "Mean", "σ (EV)", "Tolerance", "6σ / tol", "Verdict"):
        view.add_column(col, justify="left" if col in ("Measurement", "Verdict") else "right")
    for r in study.rows:
        pct = "—" if r.percent_of_tolerance is None else f"{r.percent_of_tolerance:.1f} %"
        view.add_row(
            r.name,
            str(r.n),
            "—" if r.mean is None else f"{r.mean:.4f} {r.unit}",
            "—" if r.sigma is None else f"{r.sigma:.5f}",
            "—" if r.tolerance is None else f"{r.tolerance:g}",
            pct,
            r.verdict,
        )
    return view


@app.command("run")
def run_cmd(
    rig: Annotated[
        Path | None,
        typer.Option("--rig", help="The rig file (default: the built-in simulated station)."),
    ] = None,
    recipe: Annotated[
        Path | None,
        typer.Option("--recipe", help="The recipe (default: the built-in station's)."),
    ] = None,
    count: Annotated[int, typer.Option("--count", min=1, help="Parts to run.")] = 10,
    part_id_from: Annotated[
        str, typer.Option("--part-id-from", help="serial, counter or prompt.")
    ] = "serial",
    repeat: Annotated[
        int | None,
        typer.Option("--repeat", min=2, help="Measure one part N times (repeatability study)."),
    ] = None,
    part_id: Annotated[
        str | None, typer.Option("--part-id", help="With --repeat: the part's id.")
    ] = None,
    store: StoreOpt = None,
    out: Annotated[Path, typer.Option("--out", help="Folder for reports and kept scans.")] = Path(
        "lumiform-run"
    ),
    report: Annotated[
        str, typer.Option("--report", help="Reports for: fail (default), all or none parts.")
    ] = "fail",
    operator: Annotated[
        str | None, typer.Option("--operator", help="Recorded with every part.")
    ] = None,
    strict: Annotated[
        bool, typer.Option("--strict", help="A stale calibration is an error.")
    ] = False,
    keep_scans: Annotated[
        bool, typer.Option("--keep-scans", help="Also keep every part's scan folder.")
    ] = False,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulated line.")] = 0,
    as_json: JsonOption = False,
) -> None:
    """The production loop: capture, reconstruct, inspect, store and report part after part.

    One line per part: id, verdict, cycle time and the reason of a FAIL. Ctrl-C
    finishes the current part and stops (exit 2: the run is incomplete).
    Exit 0 when every part passed, 1 when any failed. Example: lumiform run
    --rig rig.toml --recipe part.toml --count 20
    """
    from lumiform.station.run import Station

    if (rig is None) != (recipe is None):
        raise InputError("give both --rig and --recipe, or neither (the built-in station).")
    if part_id is not None and repeat is None:
        raise InputError("--part-id names the part of a repeatability study: give --repeat N.")
    if repeat is not None and part_id is None:
        raise InputError("--repeat measures one part: give its --part-id (e.g. --part-id P1).")
    if rig is None or recipe is None:
        from lumiform.station.builtin import builtin_station

        with err_console.status("setting up the built-in simulated station…") as status:
            rig, recipe = builtin_station(progress=_progress(status))

    stop = threading.Event()

    def on_sigint(_signum, _frame) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()
        err_console.print("[yellow]Ctrl-C: finishing this part, then stopping[/]")

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        with Station(
            rig=rig,
            recipe=recipe,
            store=store,
            out=out,
            operator=operator,
            part_id_from=part_id_from,
            report=report,
            strict=strict,
            seed=seed,
            prompt=lambda q: typer.prompt(q),
        ) as station:
            for line in station.warnings:
                err_console.print(f"[yellow]warning:[/] {line}", highlight=False)
            if not as_json:
                out_console.print(
                    f"station {station.config.rig.get('name', '')!r}, recipe "
                    f"{station.recipe.name!r} ({station.recipe.content_hash[:19]}), store "
                    f"{station.store_location}",
                    highlight=False,
                )

            def show(rec) -> None:
                if not as_json:
                    colour = "green" if rec.verdict == "PASS" else "red"
                    text = rec.line().replace(rec.verdict, f"[bold {colour}]{rec.verdict}[/]", 1)
                    out_console.print(text, highlight=False, soft_wrap=True)

            if repeat is not None:
                assert part_id is not None
                study = station.repeat(repeat, part_id=part_id, on_part=show, stop=stop)
                if as_json:
                    _dump(study.to_dict())
                else:
                    out_console.print(_repeat_table(study))
                if study.interrupted:
                    raise InputError(
                        f"the repeatability study was stopped after {study.repeats} of {repeat} "
                        "measurements (Ctrl-C); the measurements made are recorded, the study is "
                        "incomplete: run it again."
                    )
                return
            summary = station.run(count, on_part=show, stop=stop)
    finally:
        signal.signal(signal.SIGINT, previous)
    if as_json:
        _dump(summary.to_dict())
    else:
        out_console.print(
            f"{summary.count('PASS')} PASS, {summary.count('FAIL')} FAIL in "
            f"{summary.elapsed_s:.1f} s (run {summary.run_id}); recorded in {summary.store}"
            + (f"; reports in {out / 'reports'}" if report != "none" else ""),
            highlight=False,
        )
        for err in summary.report_errors:
            err_console.print(f"[red]report not written[/] {err}", highlight=False)
    if summary.interrupted:
        raise InputError(
            f"run {summary.run_id} stopped after {len(summary.parts)} of {summary.requested} "
            "parts (Ctrl-C): every part shown is recorded whole; run again for the rest."
        )
    raise typer.Exit(0 if summary.count("FAIL") == 0 else 1)
