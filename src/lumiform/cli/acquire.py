"""Devices and capture: ``lumiform devices`` and ``lumiform capture``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import Overwrite, app, note, out_console, progress
from lumiform.cli._vocabulary import example
from lumiform.errors import InputError


@app.command(epilog=example("lumiform devices"))
def devices() -> None:
    """List the cameras, serial ports and displays found (nothing is opened)."""
    from lumiform import acquire

    out_console.print(acquire.format_devices(acquire.list_devices()), highlight=False)


@app.command(
    epilog=example(
        "lumiform capture --rig rig.toml --out scan/",
        "lumiform capture --rig rig.toml --live --frames 100   # exposure and saturation",
    )
)
def capture(
    rig: Annotated[Path, typer.Option("--rig", help="Rig description (rig.toml).")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Scan folder to write (not with --live).")
    ] = None,
    overwrite: Overwrite = False,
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
    if live and out is not None:
        raise InputError("give one of --out DIR (capture a scan) and --live (preview), not both.")
    if frames is not None and not live:
        raise InputError("--frames applies to --live only.")
    if not live and out is None:
        raise InputError("give --out DIR (the scan folder to write) or --live (a preview).")
    from lumiform import acquire

    if live:
        acquire.run_live(
            acquire.open_rig(acquire.load_rig(rig)),
            frames=frames,
            out=lambda line: out_console.print(line, highlight=False),
        )
        return

    assert out is not None  # checked above
    from lumiform import io

    io.check_new_path(out, overwrite=overwrite)
    config = acquire.load_rig(rig)  # a bad rig file fails before the devices load
    with progress("capturing") as step:

        def present(role: str) -> None:
            with step.paused():  # the prompt, not the spinner, on the terminal
                typer.prompt(
                    f"Place the {role.replace('_', ' ')} under the camera and press Enter",
                    default="",
                    show_default=False,
                )

        step("opening the rig")
        result = acquire.capture_scan(
            acquire.open_rig(config),
            out,
            overwrite=overwrite,
            present_target=present,
            progress=step,
            config=config,  # its calibrations go into scan.toml
        )
    retries = result.scan.meta.get("acquisition", {}).get("retries", 0)
    note(f"wrote scan {result.path} ({retries} retries)")
