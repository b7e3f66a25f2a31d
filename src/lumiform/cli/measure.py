"""Measurement and files: ``lumiform measure`` and ``lumiform convert``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from lumiform.cli._app import (
    app,
    out_console,
)
from lumiform.errors import InputError


@app.command()
def measure(
    heightmap: Annotated[
        Path, typer.Argument(help="Height map (.tiff, .x3p, .sdf, .gwy, .csv, .xyz).")
    ],
    profile: Annotated[
        str | None, typer.Option(help="Profile end points in mm: x0,y0,x1,y1 (y up, 0 centre).")
    ] = None,
    width_mm: Annotated[float, typer.Option(help="Band width of the profile, mm.")] = 0.0,
    params: Annotated[
        str, typer.Option(help="Groups, comma-separated: iso25178, flatness, volume.")
    ] = "iso25178",
    level: Annotated[bool, typer.Option(help="Level the base plane (border band) first.")] = True,
    profile_csv: Annotated[
        Path | None, typer.Option(help="Also write the profile's samples as CSV.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the whole report as JSON.")
    ] = False,
) -> None:
    """Measure a height map: ISO 25178 parameters, flatness, volume and a profile."""
    from lumiform import io
    from lumiform import measure as lm

    if profile_csv is not None:
        io.check_output_file(profile_csv, option="--profile-csv")
    hm = io.read_heightmap(heightmap)
    points = None
    if profile is not None:
        try:
            points = tuple(float(v) for v in profile.split(","))
        except ValueError:
            raise InputError(
                f"`--profile` must be four numbers x0,y0,x1,y1 in mm; got {profile!r}."
            ) from None
    report = lm.measure_report(
        hm,
        profile=points,
        band_width_mm=width_mm,
        params=tuple(p.strip() for p in params.split(",") if p.strip()),
        level=level,
    )
    if profile_csv is not None:
        if points is None:
            raise InputError("`--profile-csv` needs `--profile x0,y0,x1,y1`.")
        source = lm.level_plane(hm)[0] if level else hm
        start, end = points[:2], points[2:]
        samples = (
            lm.band_profile(source, start, end, width_mm=width_mm)
            if width_mm > 0
            else lm.line_profile(source, start, end)
        )
        io.write_profile_csv(profile_csv, samples)
    if as_json:
        out_console.print_json(json.dumps(report, allow_nan=False))
        return
    view = Table(title=f"Measurements — {heightmap}")
    view.add_column("group")
    view.add_column("quantity")
    view.add_column("value", justify="right")
    for group, values in report.items():
        if isinstance(values, dict):
            for key, value in values.items():
                if isinstance(value, int | float) and not isinstance(value, bool):
                    view.add_row(group, key, f"{value:.6g}")
    out_console.print(view)


@app.command()
def convert(
    source: Annotated[
        Path, typer.Argument(help="Height map: .tiff, .x3p, .sdf, .gwy, .csv, .xyz.")
    ],
    target: Annotated[
        Path, typer.Argument(help="Output: any of those, .stl (a mesh) or .ply (points).")
    ],
) -> None:
    """Convert a height map between file formats (chosen by the file endings)."""
    from lumiform import io

    io.check_output_file(target, option="TARGET")
    hm = io.convert(source, target)
    dx, dy = hm.pixel_size_mm
    out_console.print(
        f"wrote {target}: {hm.shape[1]}x{hm.shape[0]} px at {dx:g} x {dy:g} mm, "
        f"{int(hm.mask.sum())} valid pixels"
    )
