"""Measurement and files: ``lumiform measure`` and ``lumiform convert``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from lumiform.cli._app import (
    app,
    out_console,
)
from lumiform.errors import InputError


def _pixel_size(text: str | None) -> tuple[float, float] | None:
    """``--pixel-size-um DX[,DY]`` in mm, or None."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (1, 2) or not all(v > 0 for v in values):
        raise InputError(
            f"`--pixel-size-um` must be one or two positive numbers DX[,DY] in µm; got {text!r}."
        )
    dx = values[0] / 1000.0
    return (dx, values[-1] / 1000.0)


def _number(value: float | None) -> str:
    """A value in fixed notation with about five significant digits."""
    if value is None:
        return "—"
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    digits = min(max(4 - math.floor(math.log10(abs(value))), 0), 9)
    return f"{value:.{digits}f}"


def _header(report: dict) -> str:
    c = report["conditions"]
    unit = "µm" if c["unit"] == "um" else "mm"
    scale = 1000.0 if c["unit"] == "um" else 1.0
    s_txt = "none" if c["S_filter_mm"] is None else f"λs = {c['S_filter_mm'] * 1000:g} µm"
    l_txt = "none" if c["L_filter_mm"] is None else f"λc = {c['L_filter_mm']:g} mm"
    dx, dy = c["pixel_size_mm"]
    w, h = c["evaluation_area_mm"]
    lines = [
        f"F-operator: {c['form']} (least squares, whole area) · S-filter: {s_txt} · "
        f"L-filter: {l_txt}" + (f" ({c['filter_standard']})" if c["filter_standard"] else ""),
        f"filter state: {c['filter_state']} · edge zone: {c['edge_mm']:g} mm · pixel "
        f"{dx * scale:g} × {dy * scale:g} {unit} · evaluation area {w:g} × {h:g} mm · "
        f"{c['n_valid_pixels']} valid pixels",
        "conventions: Sdq two-point differences, Sdr ISO 25178-2:2021 D.15 triangulation, "
        "Sk ISO 13565-2 least-squares line, Std = lay direction (docs/methods/"
        "areal_parameters.md)",
    ]
    return "\n".join(lines)


@app.command()
def measure(
    heightmap: Annotated[
        Path, typer.Argument(help="Height map (.tiff, .x3p, .sdf, .gwy, .csv, .xyz).")
    ],
    profile: Annotated[
        str | None,
        typer.Option(
            help="Profile end points in mm: x0,y0,x1,y1 (y up, 0 centre); adds its "
            "ISO 21920-2 parameters."
        ),
    ] = None,
    width_mm: Annotated[float, typer.Option(help="Band width of the profile, mm.")] = 0.0,
    params: Annotated[
        str,
        typer.Option(
            help="Groups, comma-separated: iso25178, spatial, features, iso21920, flatness, "
            "volume."
        ),
    ] = "iso25178",
    form: Annotated[
        str,
        typer.Option(
            help="F-operator over the whole area: plane, poly:N, sphere, cylinder, none."
        ),
    ] = "plane",
    s_filter_um: Annotated[
        float | None, typer.Option(help="S-filter cut-off λs in µm (ISO 16610-61 Gaussian).")
    ] = None,
    l_filter_mm: Annotated[
        float | None, typer.Option(help="L-filter cut-off λc in mm (ISO 16610-61 Gaussian).")
    ] = None,
    robust: Annotated[
        bool, typer.Option(help="Robust L-filter (ISO 16610-71 Gaussian regression).")
    ] = False,
    edge_mm: Annotated[
        float, typer.Option(help="Edge zone left out on every side after filtering, mm.")
    ] = 0.0,
    unit: Annotated[str, typer.Option(help="Length unit of the table: um or mm.")] = "um",
    pixel_size_um: Annotated[
        str | None,
        typer.Option(help="Pixel size DX[,DY] in µm for a TIFF that does not state its own."),
    ] = None,
    level: Annotated[
        bool, typer.Option(help="Apply the F-operator (--no-level: measure the map as it is).")
    ] = True,
    profile_csv: Annotated[
        Path | None, typer.Option(help="Also write the profile's samples as CSV.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the whole report as JSON.")
    ] = False,
) -> None:
    """Measure a height map: ISO 25178-2 areal and ISO 21920-2 profile parameters.

    The operators run in ISO order — F (form removal over the whole area), S, L, edge
    zone — and the table states them with the pixel size and evaluation area.
    """
    from lumiform import io
    from lumiform import measure as lm

    hm = io.read_heightmap(heightmap, pixel_size_mm=_pixel_size(pixel_size_um))
    points = None
    if profile is not None:
        try:
            points = tuple(float(v) for v in profile.split(","))
        except ValueError:
            raise InputError(
                f"`--profile` must be four numbers x0,y0,x1,y1 in mm; got {profile!r}."
            ) from None
    groups = [p.strip() for p in params.split(",") if p.strip()]
    if points is not None and "iso21920" not in groups:
        groups.append("iso21920")
    report = lm.measure_report(
        hm,
        profile=points,
        band_width_mm=width_mm,
        params=tuple(groups),
        level=level,
        form=form,
        ls_mm=None if s_filter_um is None else s_filter_um / 1000.0,
        lc_mm=l_filter_mm,
        robust=robust,
        edge_mm=edge_mm,
        unit=unit,
    )
    if profile_csv is not None:
        if points is None:
            raise InputError("`--profile-csv` needs `--profile x0,y0,x1,y1`.")
        source = lm.remove_form(hm, form if level else "none").heightmap
        start, end = points[:2], points[2:]
        samples = lm.band_profile(source, start, end, width_mm=width_mm)
        io.write_profile_csv(profile_csv, samples)
    if as_json:
        out_console.print_json(json.dumps(report, allow_nan=False))
        return
    out_console.print(_header(report), highlight=False)
    view = Table(title=f"Measurements — {heightmap}")
    view.add_column("group")
    view.add_column("ISO symbol")
    view.add_column("value", justify="right")
    view.add_column("unit")
    for row in report["parameters"]:
        view.add_row(row["group"], row["symbol"], _number(row["value"]), row["unit"])
    out_console.print(view)


@app.command()
def convert(
    source: Annotated[
        Path, typer.Argument(help="Height map: .tiff, .x3p, .sdf, .gwy, .csv, .xyz.")
    ],
    target: Annotated[
        Path, typer.Argument(help="Output: any of those, .stl (a mesh) or .ply (points).")
    ],
    pixel_size_um: Annotated[
        str | None,
        typer.Option(help="Pixel size DX[,DY] in µm for a TIFF that does not state its own."),
    ] = None,
) -> None:
    """Convert a height map between file formats (chosen by the file endings)."""
    from lumiform import io

    hm = io.convert(source, target, pixel_size_mm=_pixel_size(pixel_size_um))
    dx, dy = hm.pixel_size_mm
    out_console.print(
        f"wrote {target}: {hm.shape[1]}x{hm.shape[0]} px at {dx:g} x {dy:g} mm, "
        f"{int(hm.mask.sum())} valid pixels"
    )
