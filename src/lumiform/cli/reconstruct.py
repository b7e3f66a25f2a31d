"""Reconstruction: ``lumiform reconstruct ps|sl|ring``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    _print_table,
    _progress,
    err_console,
    out_console,
)

reconstruct_app = typer.Typer(help="Reconstruct a height map from a scan.", no_args_is_help=True)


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


@reconstruct_app.command("sl")
def reconstruct_sl(
    scan_dir: Annotated[Path, typer.Argument(help="Structured-light scan folder.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder to write.")],
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """Decode and triangulate a structured-light scan: height map, points, quality, JSON."""
    from lumiform import io
    from lumiform.pipeline import sl as pipeline_sl

    scan = io.read_scan(scan_dir)
    with err_console.status("decoding…"):
        rec = pipeline_sl.reconstruct_sl(scan)
        results = pipeline_sl.write_sl_reconstruction(out, rec, overwrite=overwrite)
    hmm = results["height_mm"]
    span = "no valid pixel" if hmm["min"] is None else f"{hmm['min']:.2f} … {hmm['max']:.2f} mm"
    out_console.print(
        f"decoded {results['valid_fraction']:.1%} of the pixels, heights {span}; wrote {out}"
    )


@reconstruct_app.command("ring")
def reconstruct_ring_cmd(
    scan_dir: Annotated[Path, typer.Argument(help="Ring scan folder (scan.toml + images).")],
    out: Annotated[Path, typer.Option("--out", help="Output folder to write.")],
    solver: Annotated[str, typer.Option(help="fast (lookup table), pixel or region.")] = "fast",
    integration: Annotated[
        str,
        typer.Option(
            help="auto (the candidate whose image fits best), poisson, eikonal or polar."
        ),
    ] = "auto",
    sense: Annotated[
        str | None, typer.Option(help="eikonal only: convex or concave part.")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """Calibrate the ring light from the scan's targets and reconstruct the part's height."""
    from lumiform import io
    from lumiform.pipeline.ring import reconstruct_ring_scan, write_ring_reconstruction

    scan = io.read_scan(scan_dir)
    with err_console.status("calibrating and reconstructing…"):
        hm, info = reconstruct_ring_scan(scan, solver=solver, integration=integration, sense=sense)
        write_ring_reconstruction(out, hm, info, overwrite=overwrite)
    line = f"{info['method']}: extreme height {info['extreme_height_mm']:.4f} mm"
    if "true_height_mm" in info:
        line += f" (true {info['true_height_mm']:.4f} mm, error {info['error_pct']:+.2f} %)"
    out_console.print(line)
    if info.get("calibration_warning"):
        err_console.print(f"warning: {info['calibration_warning']}")
    out_console.print(f"wrote {out}")
