"""8-bit PNG previews of results, for people (not for measuring).

* :func:`write_height_preview`: a height map in false colour (a perceptual
  OpenCV colour map, viridis by default).
* :func:`write_normals_preview`: normals in the usual RGB encoding
  ``(n + 1) / 2`` with x → R, y → G, z → B in lumiform's frame (x right, y up,
  z toward the camera), so a surface facing the camera is (128, 128, 255).
* :func:`write_gray_preview`: albedo, residuals or any scalar image, gray.

Invalid pixels (NaN) are black in all three. Ranges are robust by default: the
1st and 99th percentiles of the valid values map to the ends of the scale and
values beyond them saturate, so a few outliers do not wash out the picture;
``robust=False`` uses the minimum and maximum, and ``value_range=(low, high)``
fixes the scale (to compare several maps). Saturation happens only in the
preview, never in data. Files are written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lumiform._checks import as_float, check_choice, shape_str
from lumiform.errors import InputError
from lumiform.io.images import write_image
from lumiform.types import HeightMap

__all__ = [
    "COLORMAPS",
    "write_gray_preview",
    "write_height_preview",
    "write_normals_preview",
]

COLORMAPS = {
    "cividis": cv2.COLORMAP_CIVIDIS,
    "inferno": cv2.COLORMAP_INFERNO,
    "magma": cv2.COLORMAP_MAGMA,
    "plasma": cv2.COLORMAP_PLASMA,
    "turbo": cv2.COLORMAP_TURBO,
    "viridis": cv2.COLORMAP_VIRIDIS,
}
"""Colour maps :func:`write_height_preview` accepts, by name."""

_PERCENTILES = (1.0, 99.0)


def _check_png(path: str | os.PathLike[str]) -> Path:
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise InputError(f"previews are PNG files; {target} must end in .png.")
    return target


def _value_range(
    values: np.ndarray, robust: bool, value_range: tuple[float, float] | None
) -> tuple[float, float]:
    """Return the (low, high) mapped to the ends of the scale; NaN, NaN if none is valid."""
    if value_range is not None:
        try:
            low, high = (float(v) for v in value_range)
        except (TypeError, ValueError):
            raise InputError(
                f"`value_range` must be a pair (low, high); got {value_range!r}."
            ) from None
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise InputError(f"`value_range` must be finite with low < high; got {value_range!r}.")
        return low, high
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return float("nan"), float("nan")
    if robust:
        low, high = np.percentile(finite, _PERCENTILES)
    else:
        low, high = finite.min(), finite.max()
    return float(low), float(high)


def _scale(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """Map `values` to 0..255 uint8 between `low` and `high` (saturating); NaN → 0."""
    valid = np.isfinite(values)
    if not np.isfinite(low):
        unit = np.zeros(values.shape)
    elif high > low:
        unit = np.clip((values - low) / (high - low), 0.0, 1.0)
    else:  # a flat image: mid scale
        unit = np.full(values.shape, 0.5)
    return np.where(valid, np.round(unit * 255.0), 0.0).astype(np.uint8)


def _check_no_inf(values: np.ndarray, name: str) -> None:
    if np.isinf(values).any():
        raise InputError(
            f"`{name}` holds {int(np.isinf(values).sum())} infinite values; mark invalid "
            "pixels with NaN instead."
        )


def write_height_preview(
    path: str | os.PathLike[str],
    heightmap: HeightMap | np.ndarray,
    *,
    colormap: str = "viridis",
    robust: bool = True,
    value_range: tuple[float, float] | None = None,
) -> tuple[float, float]:
    """Write a false-colour PNG of a height map.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png``; replaced if it exists.
    heightmap : lumiform.types.HeightMap or numpy.ndarray, shape (H, W)
        Heights (mm for a HeightMap); NaN pixels are drawn black. Not modified.
    colormap : str, keyword-only
        One of :data:`COLORMAPS` (perceptually uniform: ``"viridis"``,
        ``"cividis"``, ``"inferno"``, ``"magma"``, ``"plasma"``; or ``"turbo"``).
    robust : bool, keyword-only
        Map the 1st–99th percentile of the valid heights to the ends of the
        colour map (True, default) or the minimum–maximum (False).
    value_range : tuple of float, keyword-only, optional
        ``(low, high)`` heights for the ends of the colour map; overrides
        `robust`.

    Returns
    -------
    tuple of float
        ``(low, high)``: the heights shown as the first and last colour (for a
        colour bar); ``(nan, nan)`` when no pixel is valid (an all-black image).

    Raises
    ------
    InputError
        If `path` is not ``.png``, the map is not 2-D, holds infinities, the
        colour map is unknown or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> z = np.linspace(0.0, 2.0, 50).reshape(5, 10)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_height_preview(pathlib.Path(d) / "z.png", HeightMap(z, (0.1, 0.1)),
    ...                          robust=False)
    (0.0, 2.0)
    """
    target = _check_png(path)
    check_choice(colormap, COLORMAPS, "colormap")
    z = heightmap.z_mm if isinstance(heightmap, HeightMap) else as_float(heightmap, "heightmap")
    if z.ndim != 2 or 0 in z.shape:
        raise InputError(f"`heightmap` must have shape (H, W); got {shape_str(z.shape)}.")
    _check_no_inf(z, "heightmap")
    low, high = _value_range(z, robust, value_range)
    gray = _scale(z, low, high)
    bgr = cv2.applyColorMap(gray, COLORMAPS[colormap])
    bgr[~np.isfinite(z)] = 0
    write_image(target, np.ascontiguousarray(bgr[:, :, ::-1]))
    return low, high


def write_normals_preview(path: str | os.PathLike[str], normals: np.ndarray) -> None:
    """Write normals as an RGB PNG: ``round(255 * (n + 1) / 2)``, x → R, y → G, z → B.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png``; replaced if it exists.
    normals : numpy.ndarray, shape (H, W, 3)
        Unit normals in lumiform's frame (x right, y up, z toward the camera).
        Pixels with any NaN component are drawn black. Not modified.

    Raises
    ------
    InputError
        If `path` is not ``.png``, `normals` is not ``(H, W, 3)``, holds
        infinities or components outside [-1, 1] (they are not unit vectors),
        or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.io import read_image
    >>> n = np.zeros((2, 2, 3)); n[..., 2] = 1.0  # facing the camera
    >>> n[0, 0] = np.nan
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_normals_preview(pathlib.Path(d) / "n.png", n)
    ...     rgb = read_image(pathlib.Path(d) / "n.png")
    >>> rgb[0, 0].tolist(), rgb[1, 1].tolist()
    ([0, 0, 0], [128, 128, 255])
    """
    target = _check_png(path)
    n = as_float(normals, "normals")
    if n.ndim != 3 or n.shape[2] != 3 or 0 in n.shape:
        raise InputError(f"`normals` must have shape (H, W, 3); got {shape_str(n.shape)}.")
    _check_no_inf(n, "normals")
    invalid = np.isnan(n).any(axis=2)
    worst = float(np.abs(np.where(invalid[..., None], 0.0, n)).max())
    if worst > 1.0 + 1e-3:
        raise InputError(
            f"`normals` must be unit vectors (components in [-1, 1]); the largest component "
            f"magnitude is {worst:.6g}. Normalise them first."
        )
    with np.errstate(invalid="ignore"):
        rgb = np.round(np.clip((n + 1.0) * 0.5, 0.0, 1.0) * 255.0)
    rgb[invalid] = 0.0
    write_image(target, rgb.astype(np.uint8))


def write_gray_preview(
    path: str | os.PathLike[str],
    image: np.ndarray,
    *,
    robust: bool = True,
    value_range: tuple[float, float] | None = None,
) -> tuple[float, float]:
    """Write a scalar image (albedo, residual, …) as a normalised 8-bit PNG.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png``; replaced if it exists.
    image : numpy.ndarray, shape (H, W) or (H, W, 3)
        Any real dtype; NaN pixels are drawn black. A colour image (RGB) is
        written in colour, with one range for all channels. Not modified.
    robust : bool, keyword-only
        Map the 1st–99th percentile of the valid values to 0 and 255 (True,
        default) or the minimum–maximum (False).
    value_range : tuple of float, keyword-only, optional
        ``(low, high)`` values for black and white; overrides `robust`.

    Returns
    -------
    tuple of float
        ``(low, high)`` values shown as 0 and 255; ``(nan, nan)`` when no pixel
        is valid.

    Raises
    ------
    InputError
        If `path` is not ``.png``, the shape is wrong, the image holds
        infinities, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> albedo = np.array([[0.2, 0.4], [0.6, np.nan]])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_gray_preview(pathlib.Path(d) / "albedo.png", albedo, robust=False)
    (0.2, 0.6)
    """
    target = _check_png(path)
    values = as_float(image, "image")
    if not (values.ndim == 2 or (values.ndim == 3 and values.shape[2] == 3)) or 0 in values.shape:
        raise InputError(
            f"`image` must have shape (H, W) or (H, W, 3); got {shape_str(values.shape)}."
        )
    _check_no_inf(values, "image")
    low, high = _value_range(values, robust, value_range)
    out = _scale(values, low, high)
    if out.ndim == 3:
        out[np.isnan(values).any(axis=2)] = 0
    write_image(target, out)
    return low, high


def write_calibration_residual_plot(
    path: str | os.PathLike[str], calibration: Any, /, *, width_px: int = 800
) -> None:
    """Bar chart of each view's RMS reprojection error, for the calibration report.

    Used views are drawn blue, rejected views with a residual red (with their
    RMS), views without a board grey; a dashed line marks the overall RMS.
    8-bit RGB PNG, written atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png``.
    calibration : lumiform.calibrate.CameraCalibration
        The calibration to plot.
    width_px : int
        Image width; the height is fixed at 320 px.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lumiform.calibrate import (CalibrationView, CameraCalibration,
    ...     CameraIntrinsics, Chessboard, LensDistortion)
    >>> cam = CameraIntrinsics(800.0, 800.0, 320.0, 240.0, 640, 480, LensDistortion())
    >>> views = (CalibrationView(0, "a.png", 0.2, (0, 0, 0), (0, 0, 500)),)
    >>> cal = CameraCalibration(cam, 0.2, views, (), Chessboard(9, 6, 25.0), "classic",
    ...                         (), 5.0, 2.0)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_calibration_residual_plot(pathlib.Path(d) / "residuals.png", cal)
    """
    target = _check_png(path)
    entries = [(v.index, v.name, v.rms_px, (40, 110, 220)) for v in calibration.views]
    entries += [
        (r.index, r.name, r.rms_px, (220, 60, 50) if r.rms_px is not None else (150, 150, 150))
        for r in calibration.rejected
    ]
    bars = [(name, rms, colour) for _, name, rms, colour in sorted(entries, key=lambda e: e[0])]
    if not bars:
        raise InputError("the calibration has no views to plot.")
    height, margin, bottom = 320, 50, 90
    plot_w = max(width_px, 2 * margin + 12 * len(bars))
    image = np.full((height, plot_w, 3), 255, dtype=np.uint8)
    values = [b[1] for b in bars if b[1] is not None] + [calibration.rms_px]
    top = 1.15 * max(values) if max(values) > 0 else 1.0
    usable = height - margin - bottom
    step = (plot_w - 2 * margin) / len(bars)

    def y_of(value: float) -> int:
        return round(height - bottom - value / top * usable)

    cv2.line(image, (margin, height - bottom), (plot_w - margin, height - bottom), (0, 0, 0), 1)
    cv2.line(image, (margin, margin), (margin, height - bottom), (0, 0, 0), 1)
    for i, (name, rms, colour) in enumerate(bars):
        x0 = int(margin + i * step + 0.15 * step)
        x1 = int(margin + (i + 1) * step - 0.15 * step)
        y = y_of(rms if rms is not None else 0.0)
        if rms is None:
            cv2.putText(
                image,
                "x",
                (x0, height - bottom - 4),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.4,
                colour,
                1,
                cv2.LINE_AA,
            )
        else:
            cv2.rectangle(image, (x0, y), (x1, height - bottom), colour, -1)
        label = name if len(name) <= 12 else name[:11] + "…"
        org = (x0, height - bottom + 14)
        cv2.putText(
            image,
            label.encode("ascii", "replace").decode(),
            org,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.33,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    y_rms = y_of(calibration.rms_px)
    for x in range(margin, plot_w - margin, 12):
        cv2.line(image, (x, y_rms), (min(x + 6, plot_w - margin), y_rms), (0, 140, 0), 1)
    title = f"RMS reprojection error per view (px); overall {calibration.rms_px:.3f} px"
    cv2.putText(
        image, title, (margin, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA
    )
    cv2.putText(
        image,
        f"{top:.2f}",
        (4, margin + 4),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.35,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    write_image(target, image)  # colours above are RGB
