"""Devices and capture: ``lumiform devices`` and ``lumiform capture``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    _progress,
    app,
    err_console,
    out_console,
)
from lumiform.errors import InputError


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
