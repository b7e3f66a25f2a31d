"""Simulated scans: ``lumiform simulate ps|sl|ring``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    err_console,
    out_console,
)
from lumiform.errors import InputError

simulate_app = typer.Typer(help="Write a simulated scan folder.", no_args_is_help=True)


@simulate_app.command("ps")
def simulate_ps(
    out: Annotated[Path, typer.Option("--out", help="Scan folder to write.")],
    part: Annotated[str, typer.Option(help="Part of the library (see `lumiform.sim.PARTS`).")] = (
        "pyramid-50"
    ),
    seed: Annotated[int, typer.Option(help="Noise seed.")] = 0,
    mode: Annotated[
        str,
        typer.Option(
            help="Ring-light model: near (the SL-120W's arcs of LEDs at the working distance, "
            "with the near-light calibration captures) or distant (four ideal distant lights)."
        ),
    ] = "near",
    working_distance_mm: Annotated[
        float, typer.Option(help="Height of the ring above the base plane, mm.")
    ] = 100.0,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing scan folder.")] = False,
) -> None:
    """Simulate a photometric-stereo scan (part + chrome sphere) on the ring-light rig.

    In near mode (the default) the scan also holds what the near-light
    reconstruction calibrates from: the chrome sphere at four more positions and
    on a spacer, and a flat target on the base and raised.
    """
    from lumiform import io, sim

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    rig = sim.PhotometricRig(
        ring=sim.RingLight(working_distance_mm=working_distance_mm, mode=mode)
    )
    with err_console.status("simulating…"):
        scan = sim.simulate_ps_scan(
            part, rig=rig, seed=seed, near_light_calibration=mode == "near"
        )
        path = io.write_scan(scan, out, overwrite=overwrite)
    extra = len(scan.frames) - 1
    out_console.print(
        f"wrote scan {path} ({scan.images.shape[0]} part images + {extra} calibration captures)"
    )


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
    from lumiform import io
    from lumiform.pipeline import sl as pipeline_sl

    io.check_output_folder(out, overwrite=overwrite, option="--out")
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
    from lumiform.pipeline.ring import simulate_ring_scan

    try:
        w, h = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise InputError(f"`--size` must be WxH in pixels, e.g. 1024x768; got {size!r}.") from None
    io.check_output_folder(out, overwrite=overwrite, option="--out")
    with err_console.status("simulating…"):
        scan = simulate_ring_scan(part, mode=mode, shape=(h, w), crosstalk=crosstalk, seed=seed)
        path = io.write_scan(scan, out, overwrite=overwrite)
    out_console.print(f"wrote scan {path} ({', '.join(sorted(scan.frames))})")
