"""The demos on the simulated rig: ``lumiform demo`` and ``lumiform demo inspection``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    JsonFlag,
    Overwrite,
    _print_table,
    app,
    note,
    out_console,
    print_json,
    progress,
)
from lumiform.cli._vocabulary import Part, example, former, renamed
from lumiform.errors import InputError


@app.command(
    epilog=example(
        "lumiform demo   # the seed's pyramid: width, length, height against the truth",
        "lumiform demo --out demo-output --json | jq .measurements.height",
        "lumiform demo inspection --count 10 --out demo-inspection",
    )
)
def demo(
    what: Annotated[
        str | None,
        typer.Argument(
            metavar="[inspection]",
            help="Omit for the photometric-stereo demo; inspection for the inspection demo.",
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Also write results, height map and previews to this folder (inspection: "
            "the output folder, default demo-inspection).",
        ),
    ] = None,
    part: Annotated[Part, typer.Option(help="Part of the simulator's library.")] = "pyramid-50",
    seed: Annotated[int, typer.Option(help="Seed of the noise and the parts' variation.")] = 0,
    near_light: Annotated[
        bool,
        typer.Option(
            "--near-light/--distant-light",
            help="Ring of the photometric demo: the SL-120W's arcs of LEDs at the working "
            "distance with the near-light reconstruction, or four ideal distant lights "
            "(classic photometric stereo).",
        ),
    ] = True,
    count: Annotated[
        int | None, typer.Option("--count", min=1, help="inspection: parts to inspect (10).")
    ] = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
    parts: Annotated[int | None, former("--parts", "--count")] = None,
) -> None:
    """Simulate the seed's pyramid on the 4-segment rig, reconstruct and measure it.

    `lumiform demo inspection` instead simulates ten parts with natural variation
    and random defects, inspects them against a golden model and writes the
    reports and the results database.
    """
    count = renamed(count, parts, default=None, now="--count", name="--parts")
    mode = "near" if near_light else "distant"
    if what == "inspection":
        if part != "pyramid-50" or mode != "near":
            raise InputError(
                "--part and --distant-light apply to the photometric demo only; drop them."
            )
        _demo_inspection(out or Path("demo-inspection"), count, seed, overwrite, as_json)
        return
    if what is not None:
        raise InputError(
            f"unknown demo {what!r}; run `lumiform demo` or `lumiform demo inspection`."
        )
    if count is not None:
        raise InputError("--count applies to `lumiform demo inspection` only.")
    if out is not None:
        from lumiform import io

        io.check_output_folder(out, overwrite=overwrite, option="--out")
    with progress("running the demo") as step:
        from lumiform import pipeline

        result = pipeline.run_demo(part=part, seed=seed, mode=mode, progress=step)
        if out is not None:
            step(f"writing {out}")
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
        print_json({"measurements": result.table, "light_error_deg": result.light_error_deg})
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
        note(f"wrote {out}/results.json, height.tiff and previews")


def _demo_inspection(
    out: Path, count: int | None, seed: int, overwrite: bool, as_json: bool
) -> None:
    from lumiform import io

    io.check_new_path(out, overwrite=overwrite)
    with progress("running the inspection demo") as step:
        from lumiform.pipeline.inspection_demo import run_inspection_demo

        demo = run_inspection_demo(
            out,
            n_parts=10 if count is None else count,
            seed=seed,
            overwrite=overwrite,
            progress=step,
        )
    if as_json:
        print_json(demo.to_dict())
        return
    from lumiform.pipeline.inspection_demo import verdict_table

    out_console.print(verdict_table(demo))
    out_console.print(f"{demo.correct} of {len(demo.parts)} verdicts as injected")
    note(
        f"wrote {out}/: reports/<part>.html, {demo.store}, recipe.toml, golden.npz, demo.json "
        f"({demo.seconds:.1f} s)"
    )
