"""The ``lumiform`` command: a thin shell over :mod:`lumiform.pipeline`.

Every error lumiform raises on purpose is printed as one line and the program
exits with status 2; nothing else is caught, so a real bug still shows its
traceback.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape as rich_escape
from rich.table import Table

from lumiform import __version__
from lumiform.errors import InputError, LumiformError

app = typer.Typer(
    name="lumiform",
    help="Optical 3D inspection: simulate, reconstruct and measure parts.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
simulate_app = typer.Typer(help="Write a simulated scan folder.", no_args_is_help=True)
reconstruct_app = typer.Typer(help="Reconstruct a height map from a scan.", no_args_is_help=True)
calibrate_app = typer.Typer(help="Calibrate the rig.", no_args_is_help=True)
results_app = typer.Typer(
    help="The results store: list, show, export and summarise inspections.",
    no_args_is_help=True,
)
sl_app = typer.Typer(help="Structured light: projector patterns.", no_args_is_help=True)
app.add_typer(simulate_app, name="simulate")
app.add_typer(results_app, name="results")
app.add_typer(sl_app, name="sl")
app.add_typer(calibrate_app, name="calibrate")
app.add_typer(reconstruct_app, name="reconstruct")

out_console = Console()
err_console = Console(stderr=True)


def _progress(status):
    def update(message: str) -> None:
        status.update(f"[bold]{message}…")
        err_console.print(f"[dim]· {message}[/]", highlight=False)

    return update


def _print_table(table: dict, title: str) -> None:
    view = Table(title=title)
    view.add_column("Measurement")
    view.add_column("Measured (mm)", justify="right")
    view.add_column("True (mm)", justify="right")
    view.add_column("Error (%)", justify="right")
    for name, row in table.items():
        true = "—" if row["true_mm"] is None else f"{row['true_mm']:.4f}"
        error = "—" if row["error_pct"] is None else f"{row['error_pct']:.3f}"
        view.add_row(name.capitalize(), f"{row['measured_mm']:.4f}", true, error)
    out_console.print(view)


def _version(value: bool) -> None:
    if value:
        out_console.print(f"lumiform {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """Optical 3D inspection of industrial parts."""


@simulate_app.command("ps")
def simulate_ps(
    out: Annotated[Path, typer.Option("--out", help="Scan folder to write.")],
    part: Annotated[str, typer.Option(help="Part of the library (see `lumiform.sim.PARTS`).")] = (
        "pyramid-50"
    ),
    seed: Annotated[int, typer.Option(help="Noise seed.")] = 0,
    mode: Annotated[str, typer.Option(help="Ring-light model: distant or near.")] = "distant",
    working_distance_mm: Annotated[
        float, typer.Option(help="Height of the ring above the base plane, mm.")
    ] = 100.0,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing scan folder.")] = False,
) -> None:
    """Simulate a photometric-stereo scan (part + chrome sphere) on the ring-light rig.

    In near mode the scan also holds what the near-light reconstruction
    calibrates from: the chrome sphere at four more positions and a flat target.
    """
    from lumiform import io, sim

    rig = sim.PhotometricRig(
        ring=sim.RingLight(working_distance_mm=working_distance_mm, mode=mode)
    )
    with err_console.status("simulating…"):
        scan = sim.simulate_ps_scan(
            part, rig=rig, seed=seed, near_light_calibration=mode == "near"
        )
        path = io.write_scan(scan, out, overwrite=overwrite)
    out_console.print(f"wrote scan {path} ({scan.images.shape[0]} part images + chrome sphere)")


@reconstruct_app.command("ps")
def reconstruct_ps(
    scan_dir: Annotated[Path, typer.Argument(help="Scan folder (scan.toml + images).")],
    out: Annotated[Path, typer.Option("--out", help="Output folder to write.")],
    method: Annotated[str, typer.Option(help="Photometric solver: ls, robust, trimmed.")] = "ls",
    integrator: Annotated[
        str, typer.Option(help="Normal integration: dct, poisson, fft.")
    ] = "dct",
    known_height_mm: Annotated[
        float | None, typer.Option(help="Scale Z so the part's top is this high (seed §5.4.2).")
    ] = None,
    near_light: Annotated[
        bool, typer.Option(help="Point lights with inverse-square falloff (calibrated).")
    ] = False,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """Reconstruct, level and measure a photometric-stereo scan."""
    from lumiform import io, measure, pipeline

    scan = io.read_scan(scan_dir)
    with err_console.status("reconstructing…") as status:
        rec = pipeline.reconstruct_ps(
            scan,
            method=method,
            integration=integrator,
            known_height_mm=known_height_mm,
            near_light=near_light,
            progress=_progress(status),
        )
        dims = measure.part_dimensions(rec.heightmap)
        part = scan.meta.get("part")
        table = pipeline.measurement_table(dims, dict(part) if part else None)
        pipeline.write_reconstruction(out, rec, table, overwrite=overwrite)
    _print_table(table, f"Part dimensions — {scan_dir}")
    out_console.print(f"wrote {out}")


@simulate_app.command("sl")
def simulate_sl(
    out: Annotated[Path, typer.Option("--out", help="Scan folder to write.")],
    scene: Annotated[
        str, typer.Option(help="plane, sphere, face or a part of `lumiform.sim.PARTS`.")
    ] = "sphere",
    distance_mm: Annotated[
        float, typer.Option(help="Plane height / ball top / base above the reference plane, mm.")
    ] = 400.0,
    radius_mm: Annotated[float, typer.Option(help="Ball radius, mm.")] = 19.83,
    width: Annotated[int, typer.Option(help="Camera width, px (field 160 mm).")] = 640,
    height: Annotated[int, typer.Option(help="Camera height, px.")] = 360,
    seed: Annotated[int, typer.Option(help="Noise seed.")] = 0,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing scan folder.")] = False,
) -> None:
    """Simulate a structured-light scan (seed's 10 patterns) with a calibrated L, t, d."""
    from lumiform import io, pipeline_sl

    with err_console.status("simulating and calibrating…"):
        scan = pipeline_sl.simulate_sl_scan(
            scene,
            distance_mm=distance_mm,
            radius_mm=radius_mm,
            width_px=width,
            height_px=height,
            seed=seed,
        )
        path = io.write_scan(scan, out, overwrite=overwrite)
    model = scan.meta["structured"]["model"]
    out_console.print(
        f"wrote scan {path} ({scan.images.shape[0]} frames); calibrated L = "
        f"{model['L_mm']:.2f}, t = {model['t_mm']:.2f}, d = {model['d_mm']:.2f} mm"
    )


@reconstruct_app.command("sl")
def reconstruct_sl(
    scan_dir: Annotated[Path, typer.Argument(help="Structured-light scan folder.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder to write.")],
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """Decode and triangulate a structured-light scan: height map, points, quality, JSON."""
    from lumiform import io, pipeline_sl

    scan = io.read_scan(scan_dir)
    with err_console.status("decoding…"):
        rec = pipeline_sl.reconstruct_sl(scan)
        results = pipeline_sl.write_sl_reconstruction(out, rec, overwrite=overwrite)
    hmm = results["height_mm"]
    span = "no valid pixel" if hmm["min"] is None else f"{hmm['min']:.2f} … {hmm['max']:.2f} mm"
    out_console.print(
        f"decoded {results['valid_fraction']:.1%} of the pixels, heights {span}; wrote {out}"
    )


@sl_app.command("patterns")
def sl_patterns(
    out: Annotated[Path, typer.Option("--out", help="Folder for the PNGs + patterns.toml.")],
    width: Annotated[int, typer.Option(help="Projector width, px.")] = 1024,
    height: Annotated[int, typer.Option(help="Projector height, px.")] = 768,
    scheme: Annotated[str, typer.Option(help="seed, gray or phase.")] = "seed",
    axis: Annotated[str, typer.Option(help="Coding axis: x, y (xy: Gray only).")] = "x",
    bits: Annotated[int | None, typer.Option(help="Code bits (seed: 7).")] = None,
    steps: Annotated[int | None, typer.Option(help="Phase steps (phase only).")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing folder.")] = False,
) -> None:
    """Write a projector pattern set as PNG files plus its metadata (patterns.toml)."""
    from lumiform import pipeline_sl, structured

    ps = structured.make_patterns(width, height, scheme=scheme, axis=axis, bits=bits, steps=steps)
    path = pipeline_sl.write_pattern_folder(out, ps, overwrite=overwrite)
    out_console.print(f"wrote {ps.n_patterns} {scheme} patterns ({width}x{height}) to {path}")


@simulate_app.command("ring")
def simulate_ring(
    out: Annotated[Path, typer.Option("--out", help="Scan folder to write.")],
    part: Annotated[
        str, typer.Option(help="seed-convex, seed-concave, seed-angular, seed-convex-concave, ...")
    ] = "seed-convex",
    mode: Annotated[str, typer.Option(help="ring (RGB rings) or sectors (3 colour lights).")] = (
        "ring"
    ),
    size: Annotated[str, typer.Option(help="Image size WxH over the 24 x 18 mm field.")] = (
        "320x240"
    ),
    crosstalk: Annotated[str, typer.Option(help="Camera: bayer or 3ccd.")] = "bayer",
    seed: Annotated[int, typer.Option(help="Noise seed.")] = 0,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing scan folder.")] = False,
) -> None:
    """Simulate a colour ring-light scan: the part, a flat plate and a sphere (one shot each)."""
    from lumiform import io
    from lumiform.colorring_pipeline import simulate_ring_scan
    from lumiform.errors import InputError

    try:
        w, h = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise InputError(f"`--size` must be WxH in pixels, e.g. 1024x768; got {size!r}.") from None
    with err_console.status("simulating…"):
        scan = simulate_ring_scan(part, mode=mode, shape=(h, w), crosstalk=crosstalk, seed=seed)
        path = io.write_scan(scan, out, overwrite=overwrite)
    out_console.print(f"wrote scan {path} ({', '.join(sorted(scan.frames))})")


@reconstruct_app.command("ring")
def reconstruct_ring_cmd(
    scan_dir: Annotated[Path, typer.Argument(help="Ring scan folder (scan.toml + images).")],
    out: Annotated[Path, typer.Option("--out", help="Output folder to write.")],
    solver: Annotated[str, typer.Option(help="fast (lookup table), pixel or region.")] = "fast",
    integration: Annotated[
        str, typer.Option(help="polar (parts symmetric about the axis) or eikonal.")
    ] = "polar",
    sense: Annotated[str, typer.Option(help="eikonal: convex or concave part.")] = "convex",
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """Calibrate the ring light from the scan's targets and reconstruct the part's height."""
    from lumiform import io
    from lumiform.colorring_pipeline import reconstruct_ring_scan, write_ring_reconstruction

    scan = io.read_scan(scan_dir)
    with err_console.status("calibrating and reconstructing…"):
        hm, info = reconstruct_ring_scan(scan, solver=solver, integration=integration, sense=sense)
        write_ring_reconstruction(out, hm, info, overwrite=overwrite)
    line = f"{info['method']}: extreme height {info['extreme_height_mm']:.4f} mm"
    if "true_height_mm" in info:
        line += f" (true {info['true_height_mm']:.4f} mm, error {info['error_pct']:+.2f} %)"
    out_console.print(line)
    out_console.print(f"wrote {out}")


@calibrate_app.command("camera")
def calibrate_camera(
    images: Annotated[list[Path], typer.Argument(help="Chessboard photos (PNG, TIFF, JPEG, …).")],
    board: Annotated[str, typer.Option(help="Inner corners, columns x rows, e.g. 9x6.")] = "9x6",
    square_mm: Annotated[float, typer.Option(help="Side of one square in mm.")] = 25.0,
    aspect_ratio: Annotated[
        float, typer.Option(help="Fix fx/fy to this ratio (as OpenCV's sample); 0 frees it.")
    ] = 1.0,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the calibration as TOML.")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write the per-view residual plot (PNG).")
    ] = None,
) -> None:
    """Calibrate the camera from chessboard photos and print the per-view report."""
    from lumiform import calibrate, io

    frames = [io.read_image(path) for path in images]
    with err_console.status("detecting the board and calibrating…"):
        cal = calibrate.calibrate_camera_from_images(
            frames,
            board=calibrate.Chessboard.parse(board, square_mm=square_mm),
            names=[path.name for path in images],
            aspect_ratio=None if aspect_ratio == 0 else aspect_ratio,
        )
    out_console.print(calibrate.calibration_report(cal), highlight=False)
    if out is not None:
        io.write_camera_calibration(out, cal)
        out_console.print(f"wrote {out}")
    if plot is not None:
        io.write_calibration_residual_plot(plot, cal)
        out_console.print(f"wrote {plot}")


@calibrate_app.command("procam")
def calibrate_procam(
    folder: Annotated[
        Path, typer.Argument(help="Folder of poses: capture_*/graycode_00.png … (Gray code).")
    ],
    projector: Annotated[
        str, typer.Option(help="Projector resolution WIDTHxHEIGHT, e.g. 1024x768.")
    ],
    board: Annotated[str, typer.Option(help="Inner corners, columns x rows, e.g. 9x7.")],
    square_mm: Annotated[float, typer.Option(help="Side of one square in mm.")],
    white_threshold: Annotated[
        float, typer.Option(help="Least |pattern − inverse| of a decoded pixel.")
    ] = 5.0,
    black_threshold: Annotated[
        float, typer.Option(help="Least white − black of a used pixel.")
    ] = (40.0),
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the calibration as TOML.")
    ] = None,
) -> None:
    """Calibrate a camera–projector pair from chessboard poses under Gray code."""
    from lumiform.calibrate import Chessboard, procam
    from lumiform.io import procam as procam_io
    from lumiform.structured import make_patterns

    width, height = procam.parse_size(projector)
    patterns = make_patterns(width, height, scheme="gray", axis="xy", white_black=True)
    names, stacks = procam_io.read_procam_captures(folder, frames=patterns.n_patterns)
    with err_console.status("decoding the Gray code and calibrating…"):
        cal = procam.calibrate_procam(
            stacks,
            patterns,
            board=Chessboard.parse(board, square_mm=square_mm),
            names=names,
            white_threshold=white_threshold,
            black_threshold=black_threshold,
        )
    out_console.print(procam.procam_report(cal), highlight=False)
    if out is not None:
        procam_io.write_procam_calibration(out, cal)
        out_console.print(f"wrote {out}")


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
    from lumiform import io
    from lumiform.inspect.batch import inspect_source
    from lumiform.io.report import write_report
    from lumiform.io.store import default_store

    if store is not None and no_store:
        raise InputError("--store and --no-store contradict each other; give one.")
    rec = io.read_recipe(recipe)
    with err_console.status("inspecting…") as status:
        result, hm, scan = inspect_source(source, rec, progress=_progress(status))
    if report is not None:
        write_report(
            report, result, heightmap=hm, recipe=rec, rig=None if scan is None else scan.meta
        )
    if out is not None:
        io.write_result(out, result)
    if not no_store:
        with io.open_store(store or default_store()) as db:
            db.add(
                result,
                part_id=source.name,
                scan_path=str(source.resolve()),
                report_path=report and str(report.resolve()),
            )
    if as_json:
        out_console.print(io.result_json(result), highlight=False, soft_wrap=True)
    else:
        colour = "green" if result.verdict == "PASS" else "red"
        out_console.print(f"[bold {colour}]{result.verdict}[/] — recipe {rec.content_hash[:19]}")
    raise typer.Exit(result.exit_code)


StoreOption = Annotated[
    str | None,
    typer.Option(
        "--store",
        help="Results store: an SQLite file or a postgresql://user:pw@host/db URL "
        "(default: $LUMIFORM_STORE, else lumiform-results.db).",
    ),
]
VerdictOption = Annotated[str | None, typer.Option(help="Only PASS or only FAIL.")]
PartOption = Annotated[str | None, typer.Option("--part", help="Only this part id.")]
HashOption = Annotated[str | None, typer.Option(help="Only results of this recipe hash.")]
SinceOption = Annotated[str | None, typer.Option(help="From this ISO 8601 time (inclusive).")]
UntilOption = Annotated[str | None, typer.Option(help="Before this ISO 8601 time.")]


def _open_results(store: str | None, *, readonly: bool = True):
    from lumiform.io.store import default_store, open_store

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
    from lumiform.io.store import write_results_csv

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

    from lumiform import io
    from lumiform.inspect.capability import summarize

    rec = None if recipe is None else io.read_recipe(recipe)
    with _open_results(store) as db:
        rows = db.query(**_filters(verdict, part, recipe_hash, since, until))
    groups: dict[tuple[str, str], list] = {}
    for r in rows:
        key = ("", "") if rec is not None else (r.recipe_hash, r.recipe_name)
        groups.setdefault(key, []).append(r.result)
    report = []
    for (h, name), results in groups.items():
        summary = summarize(results, recipe=rec)
        label = (rec.name, rec.content_hash) if rec is not None else (name, h)
        report.append((label, summary))
    if as_json:
        payload = [
            {"recipe_name": n, "recipe_hash": h, **dataclasses.asdict(s)} for (n, h), s in report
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

    from lumiform import io
    from lumiform.inspect.batch import run_batch

    if no_store and store is not None:
        raise InputError("--store and --no-store contradict each other; give one.")
    io.read_recipe(recipe)  # a bad recipe fails before the store is opened or created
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


@app.command()
def devices() -> None:
    """List the cameras, serial ports and displays found (nothing is opened)."""
    from lumiform import acquire

    out_console.print(acquire.format_devices(acquire.list_devices()), highlight=False)


@app.command()
def capture(
    rig: Annotated[Path, typer.Option("--rig", help="Rig description (rig.toml).")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Scan folder to write (not with --live).")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing scan folder.")] = False,
    live: Annotated[
        bool, typer.Option("--live", help="Live preview with exposure/saturation feedback.")
    ] = False,
    frames: Annotated[
        int | None, typer.Option("--frames", min=1, help="With --live: stop after N frames.")
    ] = None,
) -> None:
    """Capture one scan with the rig in RIG, or preview its camera live (--live).

    The rig's modality picks the sequence: photometric stereo, structured light
    or colour ring (the simulated rig by default).
    """
    from lumiform import acquire

    if live and out is not None:
        raise InputError("give one of --out DIR (capture a scan) and --live (preview), not both.")
    if frames is not None and not live:
        raise InputError("--frames applies to --live only.")
    if live:
        acquire.run_live(
            acquire.open_rig(acquire.load_rig(rig)),
            frames=frames,
            out=lambda line: out_console.print(line, highlight=False),
        )
        return

    def present(role: str) -> None:
        typer.prompt(
            f"Place the {role.replace('_', ' ')} under the camera and press Enter",
            default="",
            show_default=False,
        )

    if out is None:
        raise InputError("give --out DIR (the scan folder to write) or --live (a preview).")
    with err_console.status("capturing…") as status:
        result = acquire.capture_from_rig_file(
            rig, out, overwrite=overwrite, present_target=present, progress=_progress(status)
        )
    retries = result.scan.meta.get("acquisition", {}).get("retries", 0)
    out_console.print(f"wrote scan {result.path} ({retries} retries)")


@app.command()
def measure(
    heightmap: Annotated[
        Path, typer.Argument(help="Height map (.tiff, .x3p, .sdf, .gwy, .csv, .xyz).")
    ],
    profile: Annotated[
        str | None, typer.Option(help="Profile end points in mm: x0,y0,x1,y1 (y up, 0 centre).")
    ] = None,
    width_mm: Annotated[float, typer.Option(help="Band width of the profile, mm.")] = 0.0,
    params: Annotated[
        str, typer.Option(help="Groups, comma-separated: iso25178, flatness, volume.")
    ] = "iso25178",
    level: Annotated[bool, typer.Option(help="Level the base plane (border band) first.")] = True,
    profile_csv: Annotated[
        Path | None, typer.Option(help="Also write the profile's samples as CSV.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the whole report as JSON.")
    ] = False,
) -> None:
    """Measure a height map: ISO 25178 parameters, flatness, volume and a profile."""
    from lumiform import io
    from lumiform import measure as lm

    hm = io.read_heightmap(heightmap)
    points = None
    if profile is not None:
        try:
            points = tuple(float(v) for v in profile.split(","))
        except ValueError:
            raise InputError(
                f"`--profile` must be four numbers x0,y0,x1,y1 in mm; got {profile!r}."
            ) from None
    report = lm.measure_report(
        hm,
        profile=points,
        band_width_mm=width_mm,
        params=tuple(p.strip() for p in params.split(",") if p.strip()),
        level=level,
    )
    if profile_csv is not None:
        if points is None:
            raise InputError("`--profile-csv` needs `--profile x0,y0,x1,y1`.")
        source = lm.level_plane(hm)[0] if level else hm
        start, end = points[:2], points[2:]
        samples = (
            lm.band_profile(source, start, end, width_mm=width_mm)
            if width_mm > 0
            else lm.line_profile(source, start, end)
        )
        io.write_profile_csv(profile_csv, samples)
    if as_json:
        out_console.print_json(json.dumps(report, allow_nan=False))
        return
    view = Table(title=f"Measurements — {heightmap}")
    view.add_column("group")
    view.add_column("quantity")
    view.add_column("value", justify="right")
    for group, values in report.items():
        if isinstance(values, dict):
            for key, value in values.items():
                if isinstance(value, int | float) and not isinstance(value, bool):
                    view.add_row(group, key, f"{value:.6g}")
    out_console.print(view)


@app.command()
def convert(
    source: Annotated[
        Path, typer.Argument(help="Height map: .tiff, .x3p, .sdf, .gwy, .csv, .xyz.")
    ],
    target: Annotated[
        Path, typer.Argument(help="Output: any of those, .stl (a mesh) or .ply (points).")
    ],
) -> None:
    """Convert a height map between file formats (chosen by the file endings)."""
    from lumiform import io

    hm = io.convert(source, target)
    dx, dy = hm.pixel_size_mm
    out_console.print(
        f"wrote {target}: {hm.shape[1]}x{hm.shape[0]} px at {dx:g} x {dy:g} mm, "
        f"{int(hm.mask.sum())} valid pixels"
    )


@app.command()
def demo(
    what: Annotated[
        str | None,
        typer.Argument(
            help="Omit for the photometric-stereo demo; 'inspection' for the inspection demo."
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Also write results, height map and previews (inspection: the output "
            "folder, default demo-inspection).",
        ),
    ] = None,
    part: Annotated[str, typer.Option(help="Part of the library.")] = "pyramid-50",
    seed: Annotated[int, typer.Option(help="Noise seed.")] = 0,
    parts: Annotated[
        int | None, typer.Option("--parts", help="inspection: parts to inspect (default 10).")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = True,
    as_json: Annotated[bool, typer.Option("--json", help="Print results as JSON.")] = False,
) -> None:
    """Simulate the seed's pyramid on the 4-segment rig, reconstruct and measure it.

    `lumiform demo inspection` instead simulates ten parts with natural variation
    and random defects, inspects them against a golden model and writes the
    reports and the results database.
    """
    from lumiform import pipeline

    if what == "inspection":
        if part != "pyramid-50":
            raise InputError("`--part` applies to the photometric demo only; drop it.")
        _demo_inspection(out or Path("demo-inspection"), parts, seed, overwrite, as_json)
        return
    if what is not None:
        raise InputError(
            f"unknown demo {what!r}; run `lumiform demo` or `lumiform demo inspection`."
        )
    if parts is not None:
        raise InputError("`--parts` applies to `lumiform demo inspection` only.")
    with err_console.status("running the demo…") as status:
        result = pipeline.run_demo(part=part, seed=seed, progress=_progress(status))
        if out is not None:
            pipeline.write_reconstruction(
                out,
                result.reconstruction,
                result.table,
                overwrite=overwrite,
                extra={"part": part, "seed": seed, "light_error_deg": result.light_error_deg},
            )
    if as_json:
        out_console.print_json(json.dumps({"measurements": result.table}))
    else:
        _print_table(result.table, f"{part} on the simulated 4-segment ring rig (seed Table 7)")
        out_console.print(
            f"lights calibrated from the chrome sphere: mean error "
            f"{result.light_error_deg:.3f}° against the simulator"
        )
    if out is not None:
        out_console.print(f"wrote {out}/results.json, height.tiff and previews")


def _demo_inspection(
    out: Path, parts: int | None, seed: int, overwrite: bool, as_json: bool
) -> None:
    from lumiform.inspect.demo import run_inspection_demo, verdict_table

    with err_console.status("running the inspection demo…") as status:
        demo = run_inspection_demo(
            out,
            n_parts=10 if parts is None else parts,
            seed=seed,
            overwrite=overwrite,
            progress=_progress(status),
        )
    if as_json:
        out_console.print_json(json.dumps(demo.to_dict(), allow_nan=False))
        return
    out_console.print(verdict_table(demo))
    out_console.print(
        f"{demo.correct} of {len(demo.parts)} verdicts as injected; wrote {out}/: "
        f"reports/<part>.html, {demo.store}, recipe.toml, golden.npz, demo.json "
        f"({demo.seconds:.1f} s)"
    )


def main(argv: list[str] | None = None) -> int:
    """Run the program; return its exit status (2 for a lumiform error)."""
    try:
        status = app(args=argv, standalone_mode=False)
    except LumiformError as err:
        # the message as text (a recipe's "[rig]" is not markup), on one line for logs
        err_console.print(
            f"[bold red]error:[/] {rich_escape(str(err))}", highlight=False, soft_wrap=True
        )
        return 2
    except typer.Exit as exit_:
        return int(exit_.exit_code or 0)
    except typer.Abort:
        err_console.print("aborted")
        return 130
    except typer.TyperException as err:  # usage errors: wrong option, missing argument
        show = getattr(err, "show", None)
        if callable(show):
            show()
        else:
            err_console.print(f"error: {err.format_message()}", highlight=False)
        return int(err.exit_code)
    # without standalone mode, click returns the code of a typer.Exit raised inside
    return status if isinstance(status, int) else 0


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    run()
