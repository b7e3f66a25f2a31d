"""Simulated scans: ``lumiform simulate ps|sl|ring``."""

from __future__ import annotations

from typing import Annotated

import typer

from lumiform.cli._app import OutDir, Overwrite, note, progress
from lumiform.cli._vocabulary import (
    LightModel,
    Part,
    RingCamera,
    RingLights,
    RingPart,
    SlPart,
    check_choice,
    example,
    former,
    parse_size,
    renamed,
    sized,
)

simulate_app = typer.Typer(
    help="Write a simulated scan folder (the simulated rig: no hardware needed).",
    no_args_is_help=True,
    epilog=example(
        "lumiform simulate ps --part pyramid-50 --out scan/",
        "lumiform simulate sl --part sphere --out sl-scan/",
        "lumiform simulate ring --part seed-convex --out ring-scan/",
    ),
)

Seed = Annotated[
    int, typer.Option(help="Seed of the camera noise (the same seed, the same scan).")
]
Size = Annotated[str, typer.Option(help="Camera image size WIDTHxHEIGHT in pixels.")]


@simulate_app.command(
    "ps",
    epilog=example(
        "lumiform simulate ps --part pyramid-50 --out scan/",
        "lumiform simulate ps --size 1296x966 --out near-scan/   # the seed's camera",
        "lumiform simulate ps --distant-light --out distant-scan/   # four ideal distant lights",
    ),
)
def simulate_ps(
    out: OutDir,
    part: Annotated[Part, typer.Option(help="Part of the simulator's library.")] = "pyramid-50",
    size: Size = "800x800",
    near_light: Annotated[
        bool,
        typer.Option(
            "--near-light/--distant-light",
            help="Render the ring as the SL-120W's arcs of LEDs at the working distance, with "
            "inverse-square falloff and the captures the near-light reconstruction calibrates "
            "from (the chrome sphere at more places, a flat target), or as four ideal distant "
            "lights.",
        ),
    ] = True,
    working_distance_mm: Annotated[
        float, typer.Option(help="Height of the ring light above the base plane, mm.")
    ] = 100.0,
    seed: Seed = 0,
    overwrite: Overwrite = False,
    mode: Annotated[str | None, former("--mode", "--near-light")] = None,
) -> None:
    """Simulate a photometric-stereo scan on the 4-segment ring-light rig.

    The scan holds the part under each segment and a chrome sphere for the
    light calibration; the camera has 0.1 mm pixels and 12 bits. On the near
    ring (the default) it also holds the chrome sphere at four more positions and
    on a spacer, and a flat target on the base and raised.
    """
    if mode is not None:
        check_choice(mode, LightModel, "--mode")
        near_light = renamed(
            near_light, mode == "near", default=True, now="--near-light", name="--mode"
        )
    width, height = parse_size(size, least=16)
    from lumiform import io

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    with progress("simulating") as step:
        import dataclasses

        from lumiform import sim

        camera = dataclasses.replace(sim.PhotometricRig().camera, width_px=width, height_px=height)
        ring = sim.RingLight(
            working_distance_mm=working_distance_mm, mode="near" if near_light else "distant"
        )
        step(f"rendering {part} under the 4 segments and the chrome sphere")
        scan = sim.simulate_ps_scan(
            part,
            rig=sim.PhotometricRig(camera=camera, ring=ring),
            seed=seed,
            near_light_calibration=near_light,
        )
        step(f"writing {out}")
        path = io.write_scan(scan, out, overwrite=overwrite)
    extra = len(scan.frames) - 1
    note(f"wrote scan {path} ({scan.images.shape[0]} part images + {extra} calibration captures)")


@simulate_app.command(
    "sl",
    epilog=example(
        "lumiform simulate sl --part sphere --out sl-scan/",
        "lumiform simulate sl --part plane --distance-mm 200 --size 1296x966 --out plane/",
    ),
)
def simulate_sl(
    out: OutDir,
    part: Annotated[
        SlPart,
        typer.Option(
            help="plane (a screen), sphere (a ball), face (a face relief) or a library part."
        ),
    ] = "sphere",
    distance_mm: Annotated[
        float,
        typer.Option(
            help="Above the reference plane: the screen (plane), the ball's top (sphere) or "
            "the base the part stands on, mm."
        ),
    ] = 400.0,
    radius_mm: Annotated[float, typer.Option(help="Ball radius (sphere), mm.")] = 19.83,
    size: Annotated[
        str, typer.Option(help="Camera image size WIDTHxHEIGHT in pixels (field 160 mm wide).")
    ] = "640x360",
    seed: Seed = 0,
    overwrite: Overwrite = False,
    scene: Annotated[str | None, former("--scene", "--part")] = None,
    width: Annotated[int | None, former("--width", "--size WIDTHxHEIGHT")] = None,
    height: Annotated[int | None, former("--height", "--size WIDTHxHEIGHT")] = None,
) -> None:
    """Simulate a structured-light scan: the seed's 10 patterns and a calibrated L, t, d.

    The reference-plane geometry (seed §2.3) is calibrated from simulated
    screen captures at 0, 200, 300 and 400 mm, as on the real rig.
    """
    part = renamed(part, scene, default="sphere", now="--part", name="--scene")
    check_choice(part, SlPart, "--part")
    w, h = sized(size, width, height, default="640x360", least=16)
    from lumiform import io

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    with progress("simulating") as step:
        from lumiform.pipeline import sl as pipeline_sl

        scan = pipeline_sl.simulate_sl_scan(
            part,
            distance_mm=distance_mm,
            radius_mm=radius_mm,
            width_px=w,
            height_px=h,
            seed=seed,
            progress=step,
        )
        step(f"writing {out}")
        path = io.write_scan(scan, out, overwrite=overwrite)
    model = scan.meta["structured"]["model"]
    note(
        f"wrote scan {path} ({scan.images.shape[0]} frames); calibrated L = "
        f"{model['L_mm']:.2f}, t = {model['t_mm']:.2f}, d = {model['d_mm']:.2f} mm"
    )


@simulate_app.command(
    "ring",
    epilog=example(
        "lumiform simulate ring --part seed-convex --out ring-scan/",
        "lumiform simulate ring --part sim-slot --lights sectors --camera 3ccd --out slot/",
    ),
)
def simulate_ring(
    out: OutDir,
    part: Annotated[
        RingPart, typer.Option(help="One of the seed's samples or a part of the library.")
    ] = "seed-convex",
    lights: Annotated[
        RingLights,
        typer.Option(help="ring: concentric red, green, blue rings; sectors: 3 colour lights."),
    ] = "ring",
    size: Annotated[
        str, typer.Option(help="Camera image size WIDTHxHEIGHT in pixels (field 24 × 18 mm).")
    ] = "320x240",
    camera: Annotated[
        RingCamera,
        typer.Option(help="bayer: one sensor, channels cross-talk; 3ccd: one sensor per colour."),
    ] = "bayer",
    seed: Seed = 0,
    overwrite: Overwrite = False,
    mode: Annotated[str | None, former("--mode", "--lights")] = None,
    crosstalk: Annotated[str | None, former("--crosstalk", "--camera")] = None,
) -> None:
    """Simulate a colour ring-light scan: the part, a flat plate and a sphere, one shot each."""
    lights = renamed(lights, mode, default="ring", now="--lights", name="--mode")
    check_choice(lights, RingLights, "--lights")
    camera = renamed(camera, crosstalk, default="bayer", now="--camera", name="--crosstalk")
    check_choice(camera, RingCamera, "--camera")
    w, h = parse_size(size, least=8)
    from lumiform import io

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    with progress("simulating") as step:
        from lumiform.pipeline.ring import simulate_ring_scan

        scan = simulate_ring_scan(
            part, mode=lights, shape=(h, w), crosstalk=camera, seed=seed, progress=step
        )
        step(f"writing {out}")
        path = io.write_scan(scan, out, overwrite=overwrite)
    note(f"wrote scan {path} ({', '.join(sorted(scan.frames))})")
