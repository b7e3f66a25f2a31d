"""The demos on the simulated rig: ``lumiform demo`` and ``lumiform demo inspection``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    _print_table,
    _progress,
    app,
    err_console,
    out_console,
)
from lumiform.errors import InputError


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
    mode: Annotated[
        str,
        typer.Option(
            help="Ring-light model of the photometric demo: near (the SL-120W's arcs of LEDs "
            "at the working distance, near-light reconstruction) or distant (four ideal "
            "distant lights, classic photometric stereo)."
        ),
    ] = "near",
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
        if part != "pyramid-50" or mode != "near":
            raise InputError(
                "`--part` and `--mode` apply to the photometric demo only; drop them."
            )
        _demo_inspection(out or Path("demo-inspection"), parts, seed, overwrite, as_json)
        return
    if what is not None:
        raise InputError(
            f"unknown demo {what!r}; run `lumiform demo` or `lumiform demo inspection`."
        )
    if parts is not None:
        raise InputError("`--parts` applies to `lumiform demo inspection` only.")
    if out is not None:
        from lumiform.io import check_output_folder

        check_output_folder(out, overwrite=overwrite, option="--out")
    with err_console.status("running the demo…") as status:
        result = pipeline.run_demo(part=part, seed=seed, mode=mode, progress=_progress(status))
        if out is not None:
            pipeline.write_reconstruction(
                out,
                result.reconstruction,
                result.table,
                overwrite=overwrite,
                extra={
                    "part": part,
                    "seed": seed,
                    "ring_mode": mode,
                    "light_error_deg": result.light_error_deg,
                },
            )
    if as_json:
        out_console.print_json(json.dumps({"measurements": result.table}))
    else:
        _print_table(result.table, f"{part} on the simulated 4-segment ring rig (seed Table 7)")
        rec = result.reconstruction
        what = (
            "ring calibrated from chrome spheres and a flat target: segment centroids"
            if rec.light_source == "segmented_ring"
            else "lights calibrated from the chrome sphere"
        )
        out_console.print(
            f"{what}: mean direction error {result.light_error_deg:.3f}° against the simulator"
        )
        meta = rec.heightmap.meta
        if "near_light_iterations" in meta:
            out_console.print(
                f"near-light solve: {meta['near_light_coarse_iterations']} coarse + "
                f"{meta['near_light_iterations']} full-resolution iterations "
                f"({meta['near_light_shadow_rounds']} with shadows), final residual "
                f"{meta['near_light_residual_rms']:.2f} DN RMS"
            )
    if out is not None:
        out_console.print(f"wrote {out}/results.json, height.tiff and previews")


def _demo_inspection(
    out: Path, parts: int | None, seed: int, overwrite: bool, as_json: bool
) -> None:
    from lumiform.pipeline.inspection_demo import run_inspection_demo, verdict_table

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
