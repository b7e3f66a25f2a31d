"""Reconstruction: ``lumiform reconstruct ps|sl|ring``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape as rich_escape

from lumiform.cli._app import OutDir, Overwrite, _print_table, note, out_console, progress
from lumiform.cli._vocabulary import (
    PsIntegration,
    PsSolver,
    RingIntegration,
    RingSense,
    RingSolver,
    check_choice,
    example,
    former,
    renamed,
)

reconstruct_app = typer.Typer(
    help="Reconstruct a height map from a scan folder (height TIFF, previews, results.json).",
    no_args_is_help=True,
    epilog=example(
        "lumiform reconstruct ps scan/ --out result/",
        "lumiform reconstruct sl sl-scan/ --out sl-result/",
        "lumiform reconstruct ring ring-scan/ --out ring-result/",
    ),
)


@reconstruct_app.command(
    "ps",
    epilog=example(
        "lumiform reconstruct ps scan/ --out result/",
        "lumiform reconstruct ps scan/ --solver robust --integration poisson --out robust/",
    ),
)
def reconstruct_ps(
    scan_dir: Annotated[Path, typer.Argument(help="Scan folder (scan.toml + images).")],
    out: OutDir,
    solver: Annotated[
        PsSolver,
        typer.Option(
            help="ls: least squares (seed Eq. 20–25); robust and trimmed leave out shadows "
            "and highlights; specular (6 or more lights) leaves out the lights a highlight "
            "reaches."
        ),
    ] = "ls",
    integration: Annotated[
        PsIntegration,
        typer.Option(
            help="Normals to height: dct (default), poisson (masked, exact on the part), "
            "fft (Frankot–Chellappa), bilateral (keeps depth edges; by far the slowest)."
        ),
    ] = "dct",
    known_height_mm: Annotated[
        float | None, typer.Option(help="Scale Z so the part's top is this high (seed §5.4.2).")
    ] = None,
    near_light: Annotated[
        bool | None,
        typer.Option(
            "--near-light/--distant-light",
            help="Lights at their real, short working distance (calibrated from the scan's "
            "chrome-sphere and flat-target captures), or ideal distant lights. Default: "
            "near-light when the scan holds the sphere at two or more places.",
        ),
    ] = None,
    overwrite: Overwrite = False,
    method: Annotated[str | None, former("--method", "--solver")] = None,
    integrator: Annotated[str | None, former("--integrator", "--integration")] = None,
) -> None:
    """Reconstruct, level and measure a photometric-stereo scan."""
    solver = check_choice(
        renamed(solver, method, default="ls", now="--solver", name="--method"),
        PsSolver,
        "--solver",
    )
    integration = check_choice(
        renamed(integration, integrator, default="dct", now="--integration", name="--integrator"),
        PsIntegration,
        "--integration",
    )
    from lumiform import io

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    scan = io.read_scan(scan_dir)
    with progress("reconstructing") as step:
        from lumiform import measure, pipeline

        rec = pipeline.reconstruct_ps(
            scan,
            method=solver,
            integration=integration,
            known_height_mm=known_height_mm,
            near_light=near_light,
            progress=step,
        )
        step("measuring width, length and height")
        dims = measure.part_dimensions(rec.heightmap)
        part = scan.meta.get("part")
        table = pipeline.measurement_table(dims, dict(part) if part else None)
        step(f"writing {out}")
        pipeline.write_reconstruction(out, rec, table, overwrite=overwrite)
    _print_table(table, f"Part dimensions — {scan_dir}")
    note(f"wrote {out}")


@reconstruct_app.command(
    "sl",
    epilog=example("lumiform reconstruct sl sl-scan/ --out sl-result/"),
)
def reconstruct_sl(
    scan_dir: Annotated[Path, typer.Argument(help="Structured-light scan folder.")],
    out: OutDir,
    overwrite: Overwrite = False,
) -> None:
    """Decode and triangulate a structured-light scan: height map, points, quality, JSON."""
    from lumiform import io

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    scan = io.read_scan(scan_dir)
    with progress("reconstructing") as step:
        from lumiform.pipeline import sl as pipeline_sl

        step("decoding and triangulating")
        rec = pipeline_sl.reconstruct_sl(scan)
        step(f"writing {out}")
        results = pipeline_sl.write_sl_reconstruction(out, rec, overwrite=overwrite)
    hmm = results["height_mm"]
    span = "no valid pixel" if hmm["min"] is None else f"{hmm['min']:.2f} … {hmm['max']:.2f} mm"
    out_console.print(f"decoded {results['valid_fraction']:.1%} of the pixels, heights {span}")
    note(f"wrote {out}")


@reconstruct_app.command(
    "ring",
    epilog=example(
        "lumiform reconstruct ring ring-scan/ --out ring-result/",
        "lumiform reconstruct ring slot-scan/ --integration eikonal --sense concave --out slot/",
    ),
)
def reconstruct_ring_cmd(
    scan_dir: Annotated[Path, typer.Argument(help="Ring scan folder (scan.toml + images).")],
    out: OutDir,
    solver: Annotated[
        RingSolver,
        typer.Option(help="fast (calibrated lookup table), pixel (per pixel) or region."),
    ] = "fast",
    integration: Annotated[
        RingIntegration,
        typer.Option(
            help="auto (the candidate whose image fits best), poisson, eikonal (any "
            "footprint) or polar (parts symmetric about the axis)."
        ),
    ] = "auto",
    sense: Annotated[
        RingSense | None,
        typer.Option(help="With --integration eikonal only: the part is convex or concave."),
    ] = None,
    overwrite: Overwrite = False,
) -> None:
    """Calibrate the ring light from the scan's targets and reconstruct the part's height."""
    from lumiform import io

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    scan = io.read_scan(scan_dir)
    with progress("reconstructing") as step:
        from lumiform.pipeline.ring import reconstruct_ring_scan, write_ring_reconstruction

        hm, info = reconstruct_ring_scan(
            scan, solver=solver, integration=integration, sense=sense, progress=step
        )
        step(f"writing {out}")
        write_ring_reconstruction(out, hm, info, overwrite=overwrite)
    line = f"{info['method']}: extreme height {info['extreme_height_mm']:.4f} mm"
    if "true_height_mm" in info:
        line += f" (true {info['true_height_mm']:.4f} mm, error {info['error_pct']:+.2f} %)"
    out_console.print(line)
    if info.get("calibration_warning"):
        note(f"[yellow]warning:[/] {rich_escape(info['calibration_warning'])}")
    note(f"wrote {out}")
