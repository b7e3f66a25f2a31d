"""Calibration: ``lumiform calibrate camera|procam``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import (
    err_console,
    out_console,
)

calibrate_app = typer.Typer(help="Calibrate the rig.", no_args_is_help=True)


@calibrate_app.command("camera")
def calibrate_camera(
    images: Annotated[list[Path], typer.Argument(help="Chessboard photos (PNG, TIFF, JPEG, …).")],
    board: Annotated[str, typer.Option(help="Inner corners, columns x rows, e.g. 9x6.")] = "9x6",
    square_mm: Annotated[float, typer.Option(help="Side of one square in mm.")] = 25.0,
    aspect_ratio: Annotated[
        float, typer.Option(help="Fix fx/fy to this ratio (as OpenCV's sample); 0 frees it.")
    ] = 1.0,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the calibration as TOML.")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write the per-view residual plot (PNG).")
    ] = None,
) -> None:
    """Calibrate the camera from chessboard photos and print the per-view report."""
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
    if plot is not None:
        io.write_calibration_residual_plot(plot, cal)
        out_console.print(f"wrote {plot}")


@calibrate_app.command("procam")
def calibrate_procam(
    folder: Annotated[
        Path, typer.Argument(help="Folder of poses: capture_*/graycode_00.png … (Gray code).")
    ],
    projector: Annotated[
        str, typer.Option(help="Projector resolution WIDTHxHEIGHT, e.g. 1024x768.")
    ],
    board: Annotated[str, typer.Option(help="Inner corners, columns x rows, e.g. 9x7.")],
    square_mm: Annotated[float, typer.Option(help="Side of one square in mm.")],
    white_threshold: Annotated[
        float, typer.Option(help="Least |pattern − inverse| of a decoded pixel.")
    ] = 5.0,
    black_threshold: Annotated[
        float, typer.Option(help="Least white − black of a used pixel.")
    ] = (40.0),
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the calibration as TOML.")
    ] = None,
) -> None:
    """Calibrate a camera–projector pair from chessboard poses under Gray code."""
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
