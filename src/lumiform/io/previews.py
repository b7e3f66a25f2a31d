"""PNG previews of results, for people (not for measuring): scales, units, mm axes.

* :func:`write_height_preview`: a height map in false colour over its true
  range, lightly shaded by its own relief (so a ball 400 mm above its
  background still shows as a ball), with a colour bar in mm.
* :func:`write_normals_preview`: normals in the usual RGB encoding
  ``(n + 1) / 2`` with x → R, y → G, z → B in lumiform's frame (x right, y up,
  z toward the camera), so a surface facing the camera is (128, 128, 255),
  with a key (a hemisphere in the same encoding).
* :func:`write_gray_preview`: albedo, residuals or any scalar image, gray,
  with a colour bar.

Every preview has axes in mm (in pixels for an array without a pixel size),
a colour bar with its unit, and a caption with the data's true range and the
share of valid pixels. Invalid pixels (NaN) are :data:`INVALID_COLOUR`
(magenta, a colour none of the scales uses) here and in the inspection report.
The colour scale spans the valid values' minimum to maximum unless
``value_range=(low, high)`` fixes it (to compare several maps) or
``robust=True`` takes the 1st–99th percentiles; values beyond a scale that is
narrower than the data saturate, and the preview says so: the colour bar ends
in arrows and the caption gives the share of pixels beyond each end. Nothing
is clipped in the data. Files are 8-bit RGB PNGs, written atomically.

The drawing helpers (:func:`preview_scale`, :func:`false_colour`,
:func:`map_figure_layout`, :func:`finish_map`, :func:`figure_rgb`) are shared
with :mod:`lumiform.report.figures`, so a map looks the same in both.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lumiform._checks import as_float, check_choice, shape_str
from lumiform.errors import InputError
from lumiform.io.images import write_image
from lumiform.types import HeightMap

__all__ = [
    "COLORMAPS",
    "INVALID_COLOUR",
    "INVALID_RGB",
    "PreviewScale",
    "false_colour",
    "figure_rgb",
    "finish_map",
    "map_figure_layout",
    "preview_scale",
    "write_calibration_residual_plot",
    "write_gray_preview",
    "write_height_preview",
    "write_normals_preview",
]

#: Colour maps the previews accept, by matplotlib name (perceptually uniform, and turbo).
COLORMAPS = ("cividis", "inferno", "magma", "plasma", "turbo", "viridis")

#: The colour of invalid pixels (NaN) in every preview and report figure: magenta.
INVALID_RGB = (255, 0, 255)
INVALID_COLOUR = "#ff00ff"

_PERCENTILES = (1.0, 99.0)
_DPI = 100
# light from the upper left, 45° up: the usual relief shading of maps
_LIGHT_AZIMUTH_DEG = 135.0  # counter-clockwise from +x (x right, y up)
_LIGHT_ALTITUDE_DEG = 45.0
_SHADE_GAIN = 0.35


@dataclass(frozen=True)
class PreviewScale:
    """The colour scale of a preview and what it shows of the data.

    Attributes
    ----------
    low, high : float
        Values at the ends of the colour bar (NaN when no pixel is valid).
    data_min, data_max : float
        The valid values' true range (NaN when none is valid).
    below, above : float
        Fractions of the valid pixels beyond `low` and beyond `high` (drawn in
        the end colours; the colour bar then ends in an arrow).
    valid : float
        Fraction of the pixels that are valid.
    unit : str
        Unit of the values ("" for none).
    """

    low: float
    high: float
    data_min: float
    data_max: float
    below: float
    above: float
    valid: float
    unit: str

    @property
    def clipped(self) -> bool:
        """Whether some valid pixels lie beyond the colour bar's ends."""
        return self.below > 0 or self.above > 0

    @property
    def extend(self) -> str:
        """Matplotlib's colour-bar ``extend``: where the arrows of a clipped scale go."""
        return {(True, True): "both", (True, False): "min", (False, True): "max"}.get(
            (self.below > 0, self.above > 0), "neither"
        )

    def caption(self) -> tuple[str, ...]:
        """The caption's lines: the true range and valid share; what lies beyond the scale."""
        unit = f" {self.unit}" if self.unit else ""
        if not math.isfinite(self.data_min):
            return ("no valid pixel",)
        lines = [
            f"data {_num(self.data_min)} … {_num(self.data_max)}{unit}; "
            f"{_pct(self.valid)} of the pixels valid"
        ]
        if self.clipped:
            parts = []
            if self.below > 0:
                parts.append(f"{_pct(self.below)} below {_num(self.low)}")
            if self.above > 0:
                parts.append(f"{_pct(self.above)} above {_num(self.high)}")
            lines.append(f"beyond the colour scale (in its end colours): {', '.join(parts)}")
        return tuple(lines)


def _num(value: float) -> str:
    return f"{value:.4g}"


def _pct(fraction: float) -> str:
    pct = 100.0 * fraction
    return f"{pct:.2g} %" if pct < 10 else f"{pct:.3g} %"


def _check_png(path: str | os.PathLike[str]) -> Path:
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise InputError(f"previews are PNG files; {target} must end in .png.")
    return target


def _check_no_inf(values: np.ndarray, name: str) -> None:
    if np.isinf(values).any():
        raise InputError(
            f"`{name}` holds {int(np.isinf(values).sum())} infinite values; mark invalid "
            "pixels with NaN instead."
        )


def preview_scale(
    values: np.ndarray,
    *,
    robust: bool = False,
    value_range: tuple[float, float] | None = None,
    unit: str = "",
    symmetric: bool = False,
) -> PreviewScale:
    """The colour scale of `values`: their true range unless told otherwise.

    Parameters
    ----------
    values : numpy.ndarray
        NaN invalid (per pixel: a pixel of an ``(H, W, 3)`` image is valid when
        all its channels are).
    robust : bool
        The 1st–99th percentiles instead of the minimum and maximum.
    value_range : tuple of float, optional
        ``(low, high)``; overrides `robust`.
    unit : str
    symmetric : bool
        A scale symmetric about zero (``±max |value|``; deviations).

    Examples
    --------
    >>> s = preview_scale(np.array([0.0, 1.0, 2.0, np.nan]), value_range=(0.0, 1.5), unit="mm")
    >>> s.low, s.high, s.data_max, round(s.above, 3), s.extend
    (0.0, 1.5, 2.0, 0.333, 'max')
    """
    pixel_valid = np.isfinite(values).all(axis=2) if values.ndim == 3 else np.isfinite(values)
    finite = values[np.isfinite(values)]
    valid = float(pixel_valid.mean()) if pixel_valid.size else 0.0
    if value_range is not None:
        try:
            low, high = (float(v) for v in value_range)
        except (TypeError, ValueError):
            raise InputError(
                f"`value_range` must be a pair (low, high); got {value_range!r}."
            ) from None
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise InputError(f"`value_range` must be finite with low < high; got {value_range!r}.")
    if finite.size == 0:
        nan = float("nan")
        low, high = (nan, nan) if value_range is None else (low, high)
        return PreviewScale(low, high, nan, nan, 0.0, 0.0, valid, unit)
    data_min, data_max = float(finite.min()), float(finite.max())
    if value_range is None:
        if symmetric:
            m = float(np.abs(finite).max())
            low, high = -m, m
        elif robust:
            low, high = (float(v) for v in np.percentile(finite, _PERCENTILES))
        else:
            low, high = data_min, data_max
        if not high > low:  # a flat map: a unit-wide (or tiny) scale around its value
            pad = 0.5 if low == 0 else 0.5 * max(abs(low) * 1e-3, 1e-9)
            low, high = low - pad, high + pad
    below = float((finite < low).mean())
    above = float((finite > high).mean())
    return PreviewScale(low, high, data_min, data_max, below, above, valid, unit)


def _shade(z: np.ndarray, pixel_size_mm: tuple[float, float] | None) -> np.ndarray:
    """Hard-light factor of a relief shading (float32), 0.5 (neutral) on flat or invalid ground."""
    dx, dy = pixel_size_mm if pixel_size_mm is not None else (1.0, 1.0)
    az, alt = np.deg2rad(_LIGHT_AZIMUTH_DEG), np.deg2rad(_LIGHT_ALTITUDE_DEG)
    lx, ly, lz = np.cos(alt) * np.cos(az), np.cos(alt) * np.sin(az), np.sin(alt)
    with np.errstate(invalid="ignore"):
        dz_row, p = (np.asarray(g) for g in np.gradient(np.asarray(z, dtype=np.float32), dy, dx))
        q = np.negative(dz_row, out=dz_row)  # ∂z/∂y with y up; p = ∂z/∂x
        # n·l with n = (−p, −q, 1)/|…|, then 0.5 + gain (n·l − n_flat·l)
        norm = np.sqrt(p * p + q * q + 1.0)
        p *= -lx
        q *= -ly
        p += q
        p += lz
        p /= norm
        p -= lz
        p *= _SHADE_GAIN
        p += 0.5
    np.nan_to_num(p, copy=False, nan=0.5)
    return np.clip(p, 0.0, 1.0, out=p)


def false_colour(
    values: np.ndarray,
    scale: PreviewScale,
    colormap: str,
    *,
    shade_by: np.ndarray | None = None,
    pixel_size_mm: tuple[float, float] | None = None,
) -> np.ndarray:
    """RGB (H, W, 3) uint8: `values` through `colormap`, NaN in :data:`INVALID_RGB`.

    The colour of a value is matplotlib's (its 256-entry table, as
    ``colormap(unit, bytes=True)``). With `shade_by` (a height map, mm) the
    colours are hard-light blended with its relief shading (neutral where it
    is flat), as a map's hill shading.
    """
    from matplotlib import colormaps

    table = colormaps[colormap](np.linspace(0.0, 1.0, 256), bytes=True)[:, :3]
    invalid = ~np.isfinite(values)
    index = np.zeros(values.shape, np.uint8)
    if math.isfinite(scale.low):
        unit = np.asarray(values, dtype=np.float32) - np.float32(scale.low)
        unit *= np.float32(256.0 / (scale.high - scale.low))  # as matplotlib: ⌊x · N⌋
        np.nan_to_num(unit, copy=False, nan=0.0)
        np.clip(unit, 0.0, 255.0, out=unit)
        index = unit.astype(np.uint8)
        del unit
    rgb = table[index]
    if shade_by is not None:
        s = _shade(shade_by, pixel_size_mm)
        dark = s < 0.5
        for ch in range(3):  # hard light: darker below s = 0.5, lighter above, as is at 0.5
            c = rgb[..., ch].astype(np.float32)
            c /= 255.0
            out = np.where(dark, 2.0 * s * c, 1.0 - 2.0 * (1.0 - s) * (1.0 - c))
            rgb[..., ch] = np.rint(np.clip(out, 0.0, 1.0, out=out) * 255.0)
    rgb[invalid] = INVALID_RGB
    return rgb


def map_figure_layout(
    shape: tuple[int, int],
    pixel_size_mm: tuple[float, float] | None,
    *,
    caption_lines: int = 1,
    title: bool = True,
) -> tuple[Any, Any, Any]:
    """A figure for one map: ``(figure, map axes, colour-bar axes)``, sized to the map.

    The map is drawn at about its own resolution (at least 480 and at most
    1200 pixels wide, at most 1000 high), in true proportions (mm), with fixed
    margins for the axis labels, the colour bar and `caption_lines` lines of
    caption. A plain :class:`matplotlib.figure.Figure` (no pyplot, no display).
    """
    from matplotlib.figure import Figure

    H, W = shape
    dx, dy = pixel_size_mm if pixel_size_mm is not None else (1.0, 1.0)
    aspect = (H * dy) / (W * dx)
    width_px = float(min(max(W, 480), 1200))
    height_px = width_px * aspect
    if height_px > 1000:
        width_px, height_px = width_px * 1000 / height_px, 1000.0
    height_px = max(height_px, 60.0)
    left, right, top = 0.9, 1.5, 0.45 if title else 0.2
    bottom = 0.6 + 0.24 * caption_lines
    w_in = width_px / _DPI
    h_in = height_px / _DPI
    fig_w, fig_h = left + w_in + right, bottom + h_in + top
    fig = Figure(figsize=(fig_w, fig_h), dpi=_DPI, facecolor="white")
    ax = fig.add_axes((left / fig_w, bottom / fig_h, w_in / fig_w, h_in / fig_h))
    cax = fig.add_axes(((left + w_in + 0.15) / fig_w, bottom / fig_h, 0.2 / fig_w, h_in / fig_h))
    return fig, ax, cax


def _extent(
    shape: tuple[int, int], pixel_size_mm: tuple[float, float] | None
) -> tuple[float, float, float, float]:
    H, W = shape
    if pixel_size_mm is None:
        return (0.0, float(W), float(H), 0.0)
    dx, dy = pixel_size_mm
    return (-W / 2.0 * dx, W / 2.0 * dx, -H / 2.0 * dy, H / 2.0 * dy)


@functools.cache
def _pixels_artist() -> type:
    from matplotlib.artist import Artist

    class Pixels(Artist):
        """An RGB uint8 array drawn 1:1 on the canvas, its lower left corner at (x, y) px."""

        def __init__(self, rgb: np.ndarray, x: int, y: int) -> None:
            super().__init__()
            h, w = rgb.shape[:2]
            rgba = np.empty((h, w, 4), np.uint8)
            rgba[..., :3] = rgb[::-1]  # the renderer's rows run upward
            rgba[..., 3] = 255
            self.rgba, self.x, self.y = rgba, x, y
            self.set_zorder(0)

        def draw(self, renderer: Any) -> None:
            gc = renderer.new_gc()
            renderer.draw_image(gc, self.x, self.y, self.rgba)
            gc.restore()

    return Pixels


def _Pixels(rgb: np.ndarray, x: int, y: int) -> Any:  # noqa: N802 - a class made on first use
    return _pixels_artist()(rgb, x, y)


def finish_map(
    fig: Any,
    ax: Any,
    cax: Any | None,
    rgb: np.ndarray,
    *,
    pixel_size_mm: tuple[float, float] | None,
    scale: PreviewScale | None,
    colormap: str,
    label: str,
    title: str = "",
    notes: tuple[str, ...] = (),
    invalid: bool = False,
) -> Any:
    """Draw `rgb` on `ax` in mm, its colour bar on `cax` and the caption; return the image.

    The caption holds the scale's true range and clipping (:meth:`PreviewScale.caption`),
    `notes`, and (with `invalid`: some pixel is invalid) a magenta swatch for "no data".
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Rectangle

    H, W = rgb.shape[:2]
    # the map drawn pixel for pixel at the axes' place on the canvas (matplotlib's
    # images go through full-size float buffers: 120 MB for a 1200 px map); the
    # axes, snapped to those pixels and transparent, carry the mm scale over it
    fw, fh = fig.get_figwidth() * fig.dpi, fig.get_figheight() * fig.dpi
    box = ax.get_position()
    x0, y0 = round(box.x0 * fw), round(box.y0 * fh)
    w, h = max(1, round(box.width * fw)), max(1, round(box.height * fh))
    ax.set_position((x0 / fw, y0 / fh, w / fw, h / fh))
    from PIL import Image

    down = w < W or h < H  # by area (box filter); up by repeating pixels
    drawn = np.asarray(
        Image.fromarray(rgb).resize(
            (w, h), Image.Resampling.BOX if down else Image.Resampling.NEAREST
        )
    )
    image = _Pixels(drawn, x0, y0)
    fig.add_artist(image)
    left, right, bottom, top = _extent((H, W), pixel_size_mm)
    ax.set_xlim(left, right)
    ax.set_ylim(bottom, top)
    ax.set_autoscale_on(False)
    ax.patch.set_visible(False)
    ax.set_zorder(1)
    ax.set_xlabel("x (mm)" if pixel_size_mm is not None else "column (px)")
    ax.set_ylabel("y (mm)" if pixel_size_mm is not None else "row (px)")
    if title:
        ax.set_title(title)
    if cax is not None and scale is not None:
        low, high = (scale.low, scale.high) if math.isfinite(scale.low) else (0.0, 1.0)
        bar = fig.colorbar(
            ScalarMappable(Normalize(low, high), colormaps[colormap]),
            cax=cax,
            extend=scale.extend,
        )
        bar.set_label(f"{label} ({scale.unit})" if scale.unit else label)
    lines = ([] if scale is None else list(scale.caption())) + list(notes)
    y = 0.08 / fig.get_figheight()
    x0 = ax.get_position().x0
    step = 0.24 / fig.get_figheight()
    for i, line in enumerate(reversed(lines)):
        fig.text(x0, y + i * step, line, fontsize=8.5, color="0.2", ha="left", va="bottom")
    if invalid:
        y_top = y + len(lines) * step
        swatch = 0.13
        fig.patches.append(
            Rectangle(
                (x0, y_top),
                swatch / fig.get_figwidth(),
                swatch / fig.get_figheight(),
                transform=fig.transFigure,
                facecolor=INVALID_COLOUR,
                edgecolor="0.3",
                linewidth=0.5,
            )
        )
        fig.text(
            x0 + (swatch + 0.06) / fig.get_figwidth(),
            y_top,
            "no data (invalid pixels)",
            fontsize=8.5,
            color="0.2",
            ha="left",
            va="bottom",
        )
    return image


def figure_rgb(fig: Any) -> np.ndarray:
    """The figure rendered by Agg as an ``(H, W, 3)`` uint8 RGB array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.ascontiguousarray(np.asarray(canvas.buffer_rgba())[..., :3])


def _caption_lines(scale: PreviewScale | None, notes: tuple[str, ...], invalid: bool) -> int:
    return (0 if scale is None else len(scale.caption())) + len(notes) + int(invalid)


def _map_preview(
    target: Path,
    rgb: np.ndarray,
    *,
    pixel_size_mm: tuple[float, float] | None,
    scale: PreviewScale | None,
    colormap: str,
    label: str,
    title: str,
    notes: tuple[str, ...] = (),
    key: Any = None,
    invalid: bool = False,
) -> None:
    fig, ax, cax = map_figure_layout(
        rgb.shape[:2],
        pixel_size_mm,
        caption_lines=_caption_lines(scale, notes, invalid),
        title=bool(title),
    )
    if key is not None:
        key(fig, cax)
        cax = None
    finish_map(
        fig,
        ax,
        cax,
        rgb,
        pixel_size_mm=pixel_size_mm,
        scale=scale,
        colormap=colormap,
        label=label,
        title=title,
        notes=notes,
        invalid=invalid,
    )
    write_image(target, figure_rgb(fig))


def _pixel_size(
    pixel_size_mm: tuple[float, float] | None, name: str = "pixel_size_mm"
) -> tuple[float, float] | None:
    if pixel_size_mm is None:
        return None
    try:
        dx, dy = (float(v) for v in pixel_size_mm)
    except (TypeError, ValueError):
        raise InputError(
            f"`{name}` must be a pair (dx, dy) in mm; got {pixel_size_mm!r}."
        ) from None
    if not (math.isfinite(dx) and math.isfinite(dy) and dx > 0 and dy > 0):
        raise InputError(f"`{name}` must be positive; got {pixel_size_mm!r}.")
    return dx, dy


def write_height_preview(
    path: str | os.PathLike[str],
    heightmap: HeightMap | np.ndarray,
    *,
    colormap: str = "viridis",
    robust: bool = False,
    value_range: tuple[float, float] | None = None,
    pixel_size_mm: tuple[float, float] | None = None,
    shade: bool = True,
    title: str = "Height",
) -> PreviewScale:
    """Write a false-colour PNG of a height map with axes in mm and a colour bar.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png``; replaced if it exists.
    heightmap : lumiform.types.HeightMap or numpy.ndarray, shape (H, W)
        Heights (mm for a HeightMap); NaN pixels are drawn in
        :data:`INVALID_COLOUR`. Not modified.
    colormap : str, keyword-only
        One of :data:`COLORMAPS` (perceptually uniform: ``"viridis"``,
        ``"cividis"``, ``"inferno"``, ``"magma"``, ``"plasma"``; or ``"turbo"``).
    robust : bool, keyword-only
        Span the 1st–99th percentile of the valid heights (values beyond are
        drawn in the end colours and the preview says how many) instead of
        their true range (False, default).
    value_range : tuple of float, keyword-only, optional
        ``(low, high)`` heights for the ends of the colour bar; overrides `robust`.
    pixel_size_mm : tuple of float, keyword-only, optional
        For an array: ``(dx, dy)``, for axes in mm (else in pixels). A
        HeightMap brings its own.
    shade : bool, keyword-only
        Blend the colours with the map's relief shading (light from the upper
        left; flat ground keeps its colour), so the shape reads at any range.
        Only with a pixel size (the relief needs x, y in mm like z).
    title : str, keyword-only

    Returns
    -------
    PreviewScale
        The colour bar's ends, the data's true range and how much lies beyond.

    Raises
    ------
    InputError
        If `path` is not ``.png``, the map is not 2-D, holds infinities, the
        colour map is unknown or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lumiform.types import HeightMap
    >>> z = np.linspace(0.0, 2.0, 50).reshape(5, 10)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     s = write_height_preview(pathlib.Path(d) / "z.png", HeightMap(z, (0.1, 0.1)))
    >>> s.low, s.high, s.clipped
    (0.0, 2.0, False)
    """
    target = _check_png(path)
    check_choice(colormap, COLORMAPS, "colormap")
    px: tuple[float, float] | None
    if isinstance(heightmap, HeightMap):
        z, px = np.asarray(heightmap.z_mm, dtype=np.float64), heightmap.pixel_size_mm
    else:
        z, px = as_float(heightmap, "heightmap"), _pixel_size(pixel_size_mm)
    unit = "mm"
    if z.ndim != 2 or 0 in z.shape:
        raise InputError(f"`heightmap` must have shape (H, W); got {shape_str(z.shape)}.")
    _check_no_inf(z, "heightmap")
    scale = preview_scale(z, robust=robust, value_range=value_range, unit=unit)
    shade = shade and px is not None  # relief needs x, y in the unit of z
    rgb = false_colour(z, scale, colormap, shade_by=z if shade else None, pixel_size_mm=px)
    notes = ("shaded by the relief (light from the upper left)",) if shade else ()
    _map_preview(
        target,
        rgb,
        pixel_size_mm=px,
        scale=scale,
        colormap=colormap,
        label="height",
        title=title,
        notes=notes,
        invalid=scale.valid < 1.0,
    )
    return scale


def _normals_key(fig: Any, cax: Any) -> None:
    """A hemisphere in the normals' encoding where the colour bar would be."""
    box = cax.get_position()
    cax.remove()
    side = min(1.1 / fig.get_figwidth(), box.height)
    key = fig.add_axes(
        (
            box.x0,
            box.y1 - side * fig.get_figwidth() / fig.get_figheight(),
            side,
            side * fig.get_figwidth() / fig.get_figheight(),
        )
    )
    u = np.linspace(-1.0, 1.0, 101)
    x, y = np.meshgrid(u, -u)
    inside = x**2 + y**2 <= 1.0
    n = np.stack([x, y, np.sqrt(np.clip(1.0 - x**2 - y**2, 0.0, None))], axis=-1)
    rgb = np.where(inside[..., None], (n + 1.0) / 2.0, 1.0)
    key.imshow(rgb, extent=(-1, 1, -1, 1), interpolation="nearest")
    key.set_xticks([])
    key.set_yticks([])
    key.set_title("normal key", fontsize=8)
    key.set_xlabel("x→R  y→G  z→B\n(x right, y up)", fontsize=7)


def write_normals_preview(
    path: str | os.PathLike[str],
    normals: np.ndarray,
    *,
    pixel_size_mm: tuple[float, float] | None = None,
    title: str = "Normals",
) -> None:
    """Write normals as an RGB PNG: ``(n + 1) / 2``, x → R, y → G, z → B, with a key.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png``; replaced if it exists.
    normals : numpy.ndarray, shape (H, W, 3)
        Unit normals in lumiform's frame (x right, y up, z toward the camera).
        Pixels with any NaN component are drawn in :data:`INVALID_COLOUR`
        (no unit normal has that colour). Not modified.
    pixel_size_mm : tuple of float, keyword-only, optional
        ``(dx, dy)``, for axes in mm (else in pixels).
    title : str, keyword-only

    Raises
    ------
    InputError
        If `path` is not ``.png``, `normals` is not ``(H, W, 3)``, holds
        infinities or components outside [-1, 1] (they are not unit vectors),
        or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> n = np.zeros((2, 2, 3)); n[..., 2] = 1.0  # facing the camera
    >>> n[0, 0] = np.nan
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_normals_preview(pathlib.Path(d) / "n.png", n)
    """
    target = _check_png(path)
    n = as_float(normals, "normals")
    if n.ndim != 3 or n.shape[2] != 3 or 0 in n.shape:
        raise InputError(f"`normals` must have shape (H, W, 3); got {shape_str(n.shape)}.")
    _check_no_inf(n, "normals")
    invalid = np.isnan(n).any(axis=2)
    worst = max(float(np.nanmax(np.abs(n[..., k]), initial=0.0)) for k in range(3))
    if worst > 1.0 + 1e-3:
        raise InputError(
            f"`normals` must be unit vectors (components in [-1, 1]); the largest component "
            f"magnitude is {worst:.6g}. Normalise them first."
        )
    rgb = np.empty(n.shape, np.uint8)
    for k in range(3):  # the 8-bit encoding round(255 (n + 1) / 2), channel by channel
        channel = np.nan_to_num(n[..., k] + 1.0)
        channel *= 127.5
        rgb[..., k] = np.round(np.clip(channel, 0.0, 255.0, out=channel))
    rgb[invalid] = INVALID_RGB
    valid = float((~invalid).mean())
    _map_preview(
        target,
        rgb,
        pixel_size_mm=_pixel_size(pixel_size_mm),
        scale=None,
        colormap="viridis",
        label="",
        title=title,
        notes=(f"{_pct(valid)} of the pixels valid; facing the camera: (128, 128, 255)",),
        key=_normals_key,
        invalid=bool(invalid.any()),
    )


def write_gray_preview(
    path: str | os.PathLike[str],
    image: np.ndarray,
    *,
    robust: bool = False,
    value_range: tuple[float, float] | None = None,
    pixel_size_mm: tuple[float, float] | None = None,
    label: str = "value",
    unit: str = "",
    title: str = "",
) -> PreviewScale:
    """Write a scalar image (albedo, residual, …) as a gray PNG with a colour bar.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png``; replaced if it exists.
    image : numpy.ndarray, shape (H, W) or (H, W, 3)
        Any real dtype; NaN pixels are drawn in :data:`INVALID_COLOUR`. A
        colour image (RGB) is drawn in colour, with one scale for all
        channels. Not modified.
    robust : bool, keyword-only
        Span the 1st–99th percentile of the valid values (the preview says
        how many lie beyond) instead of their true range (False, default).
    value_range : tuple of float, keyword-only, optional
        ``(low, high)`` values for black and white; overrides `robust`.
    pixel_size_mm : tuple of float, keyword-only, optional
        ``(dx, dy)``, for axes in mm (else in pixels).
    label, unit, title : str, keyword-only
        The colour bar's label and unit, and the title.

    Returns
    -------
    PreviewScale

    Raises
    ------
    InputError
        If `path` is not ``.png``, the shape is wrong, the image holds
        infinities, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> albedo = np.array([[0.2, 0.4], [0.6, np.nan]])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     s = write_gray_preview(pathlib.Path(d) / "albedo.png", albedo, label="albedo")
    >>> s.low, s.high, s.valid
    (0.2, 0.6, 0.75)
    """
    target = _check_png(path)
    values = as_float(image, "image")
    if not (values.ndim == 2 or (values.ndim == 3 and values.shape[2] == 3)) or 0 in values.shape:
        raise InputError(
            f"`image` must have shape (H, W) or (H, W, 3); got {shape_str(values.shape)}."
        )
    _check_no_inf(values, "image")
    scale = preview_scale(values, robust=robust, value_range=value_range, unit=unit)
    if values.ndim == 2:
        rgb = false_colour(values, scale, "gray")
    else:
        low, high = (scale.low, scale.high) if math.isfinite(scale.low) else (0.0, 1.0)
        unit01 = np.clip((np.nan_to_num(values, nan=low) - low) / (high - low), 0.0, 1.0)
        rgb = np.round(unit01 * 255.0).astype(np.uint8)
        rgb[np.isnan(values).any(axis=2)] = INVALID_RGB
    _map_preview(
        target,
        rgb,
        pixel_size_mm=_pixel_size(pixel_size_mm),
        scale=scale,
        colormap="gray",
        label=label,
        title=title,
        invalid=scale.valid < 1.0,
    )
    return scale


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
    import cv2  # on first use: OpenCV costs a quarter of a second to import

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
