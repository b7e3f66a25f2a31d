"""Structured light tools: ``lumiform sl patterns``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    out_console,
)

sl_app = typer.Typer(help="Structured light: projector patterns.", no_args_is_help=True)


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
    from lumiform import io, structured
    from lumiform.pipeline import sl as pipeline_sl

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    ps = structured.make_patterns(width, height, scheme=scheme, axis=axis, bits=bits, steps=steps)
    path = pipeline_sl.write_pattern_folder(out, ps, overwrite=overwrite)
    out_console.print(f"wrote {ps.n_patterns} {scheme} patterns ({width}x{height}) to {path}")
