"""Structured light tools: ``lumiform sl patterns``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import Overwrite, note
from lumiform.cli._vocabulary import Axis, Scheme, example, former, sized

sl_app = typer.Typer(
    help="Structured light: the patterns for the projector.",
    no_args_is_help=True,
    epilog=example("lumiform sl patterns --size 1920x1080 --scheme gray --axis xy --out gray/"),
)


@sl_app.command(
    "patterns",
    epilog=example(
        "lumiform sl patterns --out patterns/   # the seed's 10 patterns at 1024x768",
        "lumiform sl patterns --size 1920x1080 --scheme phase --steps 4 --out phase/",
    ),
)
def sl_patterns(
    out: Annotated[Path, typer.Option("--out", help="Folder for the PNGs + patterns.toml.")],
    size: Annotated[
        str, typer.Option(help="Projector image size WIDTHxHEIGHT in pixels.")
    ] = "1024x768",
    scheme: Annotated[
        Scheme,
        typer.Option(
            help="seed (binary code + phase, seed 001), gray (Gray code + inverses) or phase "
            "(N-step sinusoids)."
        ),
    ] = "seed",
    axis: Annotated[
        Axis, typer.Option(help="Coding axis: x (columns), y (rows); xy with gray only.")
    ] = "x",
    bits: Annotated[int | None, typer.Option(min=1, help="Code bits (seed: 7).")] = None,
    steps: Annotated[int | None, typer.Option(min=3, help="Phase steps (phase only).")] = None,
    overwrite: Overwrite = False,
    width: Annotated[int | None, former("--width", "--size WIDTHxHEIGHT")] = None,
    height: Annotated[int | None, former("--height", "--size WIDTHxHEIGHT")] = None,
) -> None:
    """Write a projector pattern set as PNG files plus its metadata (patterns.toml)."""
    w, h = sized(size, width, height, default="1024x768")
    from lumiform import io, structured
    from lumiform.pipeline import sl as pipeline_sl

    io.check_output_folder(out, overwrite=overwrite, option="--out")
    ps = structured.make_patterns(w, h, scheme=scheme, axis=axis, bits=bits, steps=steps)
    path = pipeline_sl.write_pattern_folder(out, ps, overwrite=overwrite)
    note(f"wrote {ps.n_patterns} {scheme} patterns ({w}x{h}) to {path}")
