"""Calibration: ``lumiform calibrate camera|lights|reference-plane|ring|procam``.

With ``--rig rig.toml`` a calibration is written into the rig file's
``[calibration.<kind>]`` table (atomically, the previous one kept in
``[[history]]``); ``capture --rig`` then copies it into every scan and
``reconstruct`` uses it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    _progress,
    err_console,
    out_console,
)
from lumiform.errors import InputError

calibrate_app = typer.Typer(help="Calibrate the rig.", no_args_is_help=True)

RigOption = Annotated[
    Path | None,
    typer.Option(
        "--rig",
        help="Write the calibration into this rig file (\\[calibration.*], the old one kept in "
        "\\[\\[history]]). Example: --rig rig.toml",
    ),
]
RigRequired = Annotated[
    Path,
    typer.Option("--rig", help="The rig file to calibrate (rig.toml). Example: --rig rig.toml"),
]
BoardOption = Annotated[
    str, typer.Option("--board", help="Inner corners, columns x rows. Example: --board 9x6")
]
SquareOption = Annotated[
    float,
    typer.Option(
        "--square-mm",
        help="Side of one square in mm (measure it: every length scales with it). "
        "Example: --square-mm 25",
    ),
]


def _report(outcome) -> None:
    verb = "replaced" if outcome.replaced else "wrote"
    out_console.print(
        f"{verb} [calibration.{outcome.kind}] ({outcome.sha256[:19]}…): {outcome.method}",
        highlight=False,
        markup=False,
    )


@calibrate_app.command("camera")
def calibrate_camera(
    images: Annotated[list[Path], typer.Argument(help="Chessboard photos (PNG, TIFF, JPEG, …).")],
    square_mm: SquareOption,
    board: BoardOption = "9x6",
    aspect_ratio: Annotated[
        float, typer.Option(help="Fix fx/fy to this ratio (as OpenCV's sample); 0 frees it.")
    ] = 1.0,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the calibration as TOML.")
    ] = None,
    rig: RigOption = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write the per-view residual plot (PNG).")
    ] = None,
) -> None:
    """Calibrate the camera from chessboard photos and print the per-view report.

    Example: lumiform calibrate camera photos/*.jpg --board 9x6 --square-mm 25 --rig rig.toml
    """
    from lumiform import calibrate, io

    frames = [io.read_image(path) for path in images]
    with err_console.status("detecting the board and calibrating…"):
        cal = calibrate.calibrate_camera_from_images(
            frames,
            board=calibrate.Chessboard.parse(board, square_mm=square_mm),
            names=[path.name for path in images],
            aspect_ratio=None if aspect_ratio == 0 else aspect_ratio,
        )
    out_console.print(calibrate.calibration_report(cal), highlight=False)
    if out is not None:
        io.write_camera_calibration(out, cal)
        out_console.print(f"wrote {out}")
    if rig is not None:
        from lumiform.station.calibrations import calibrate_camera_into_rig

        names = ", ".join(p.name for p in images[:3]) + (" …" if len(images) > 3 else "")
        _report(calibrate_camera_into_rig(rig, cal, source=names))
    if out is None and rig is None:
        err_console.print("[yellow]nothing saved: give --rig rig.toml or --out camera.toml[/]")
    if plot is not None:
        io.write_calibration_residual_plot(plot, cal)
        out_console.print(f"wrote {plot}")


@calibrate_app.command("lights")
def calibrate_lights(
    rig: RigRequired,
    images: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Chrome-sphere images (one per light) or a scan folder with chrome_sphere "
            "images; none: the rig captures the sphere itself."
        ),
    ] = None,
) -> None:
    """Light directions from a chrome sphere (seed §5.3) into the rig file.

    Example: lumiform calibrate lights --rig rig.toml
    """
    from lumiform.station.calibrations import calibrate_lights as run

    with err_console.status("calibrating the lights…") as status:
        outcome = run(rig, images or (), progress=_progress(status))
    _report(outcome)
    for k, d in enumerate(outcome.values["directions"]):
        out_console.print(f"  light {k}: ({d[0]:+.4f}, {d[1]:+.4f}, {d[2]:+.4f})", highlight=False)


@calibrate_app.command("reference-plane")
def calibrate_reference_plane(
    rig: RigRequired,
    square_mm: SquareOption,
    images: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Photos of the chessboard lying flat on the base plane; none on the "
            "simulated rig (it renders one)."
        ),
    ] = None,
    board: BoardOption = "9x6",
    known_height_mm: Annotated[
        float | None,
        typer.Option(
            "--known-height-mm",
            help="Height of a reference part: sets the Z scale (seed §5.4.2). "
            "Example: --known-height-mm 25",
        ),
    ] = None,
    scan: Annotated[
        Path | None,
        typer.Option(
            "--scan",
            help="A scan of the reference part (default on the simulated rig: it captures "
            "its scene part). Example: --scan ref-scan/",
        ),
    ] = None,
) -> None:
    """Pixel size on the base plane (seed §5.4.1) and Z scale into the rig file.

    Example: lumiform calibrate reference-plane --rig rig.toml --board 9x6 --square-mm 5
    --known-height-mm 25
    """
    from lumiform.station.calibrations import calibrate_reference_plane as run

    if scan is not None and known_height_mm is None:
        raise InputError("--scan is the reference part for the Z scale: give --known-height-mm.")
    with err_console.status("calibrating the reference plane…") as status:
        outcome = run(
            rig,
            images or (),
            board=board,
            square_mm=square_mm,
            known_height_mm=known_height_mm,
            scan=scan,
            progress=_progress(status),
        )
    _report(outcome)
    if outcome.kind == "sl_reference":
        v = outcome.values
        out_console.print(
            f"  L {v['L_mm']:.2f} mm, t {v['t_mm']:.2f} mm, d {v['d_mm']:.2f} mm (line fit RMS "
            f"{v['line_rms_mm']:.3f} mm)",
            highlight=False,
        )
        return
    dx, dy = outcome.values["pixel_size_mm"]
    out_console.print(
        f"  pixel size {dx:.6f} × {dy:.6f} mm (corner residual {outcome.values['rms_mm']:.4f} "
        f"mm), Z scale {outcome.values['z_scale']:.5f}",
        highlight=False,
    )


@calibrate_app.command("ring")
def calibrate_ring(
    scan: Annotated[
        Path, typer.Argument(help="A colour-ring scan with flat_target and sphere images.")
    ],
    rig: RigRequired,
) -> None:
    """Colour-ring geometry, gains and crosstalk (seed 000) into the rig file.

    Example: lumiform calibrate ring ring-scan/ --rig ring-rig.toml
    """
    from lumiform.station.calibrations import calibrate_ring_into_rig

    with err_console.status("calibrating the ring…") as status:
        outcome = calibrate_ring_into_rig(rig, scan, progress=_progress(status))
    _report(outcome)
    gains = ", ".join(f"{g:.4f}" for g in outcome.values["gains"])
    out_console.print(
        f"  gains {gains}, residual {outcome.values['residual_rms']:.4f}", highlight=False
    )


@calibrate_app.command("procam")
def calibrate_procam(
    folder: Annotated[
        Path, typer.Argument(help="Folder of poses: capture_*/graycode_00.png … (Gray code).")
    ],
    projector: Annotated[
        str, typer.Option(help="Projector resolution WIDTHxHEIGHT, e.g. 1024x768.")
    ],
    board: BoardOption,
    square_mm: SquareOption,
    white_threshold: Annotated[
        float, typer.Option(help="Least |pattern − inverse| of a decoded pixel.")
    ] = 5.0,
    black_threshold: Annotated[
        float, typer.Option(help="Least white − black of a used pixel.")
    ] = (40.0),
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the calibration as TOML.")
    ] = None,
    rig: RigOption = None,
) -> None:
    """Calibrate a camera–projector pair from chessboard poses under Gray code.

    Example: lumiform calibrate procam captures/ --projector 1024x768 --board 9x7
    --square-mm 75 --out procam.toml
    """
    from lumiform.calibrate import Chessboard, procam
    from lumiform.io import procam as procam_io
    from lumiform.structured import make_patterns

    width, height = procam.parse_size(projector)
    patterns = make_patterns(width, height, scheme="gray", axis="xy", white_black=True)
    names, stacks = procam_io.read_procam_captures(folder, frames=patterns.n_patterns)
    with err_console.status("decoding the Gray code and calibrating…"):
        cal = procam.calibrate_procam(
            stacks,
            patterns,
            board=Chessboard.parse(board, square_mm=square_mm),
            names=names,
            white_threshold=white_threshold,
            black_threshold=black_threshold,
        )
    out_console.print(procam.procam_report(cal), highlight=False)
    if out is not None:
        procam_io.write_procam_calibration(out, cal)
        out_console.print(f"wrote {out}")
    if rig is not None:
        from lumiform.station.calibrations import calibrate_procam_into_rig

        _report(calibrate_procam_into_rig(rig, cal, source=str(folder)))
    if out is None and rig is None:
        err_console.print("[yellow]nothing saved: give --rig rig.toml or --out procam.toml[/]")
