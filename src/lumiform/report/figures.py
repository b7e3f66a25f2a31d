"""Report figures drawn with matplotlib: false-colour maps with defect outlines, profiles.

Every function here is pure: arrays in, PNG bytes (or plain records) out.
Nothing is written to disk (:func:`lumiform.report.write.write_report` does that)
and no global plotting state is touched: each figure is a
:class:`matplotlib.figure.Figure` on its own Agg canvas (no ``pyplot``, no
display), so figures can be drawn from several threads at once.

* :func:`map_figure`: a height or deviation map in false colour with axes in
  mm, a colour bar with its unit, and each defect's outline (its
  out-of-tolerance pixels as a contour, its bounding box and its number),
  drawn as the previews are (:mod:`lumiform.io.previews`). Heights use
  viridis over their true range, shaded by the relief; deviations the
  blue–white–red ``RdBu_r`` scale symmetric about zero (blue: material
  missing, red: material added), tied to the tolerance: the colour bar ends in
  arrows and the caption gives the share of pixels beyond. Invalid pixels are
  magenta (:data:`lumiform.io.previews.INVALID_COLOUR`), as in the previews.
* :func:`profile_figure`: the deviation along x and along y through a
  defect's centroid, with the detection threshold, the zero line and the
  defect's extent shaded.
* :func:`render_figures`: every figure of one inspection as PNG bytes, plus
  the data of the report's interactive views (:mod:`lumiform.report.interactive`):
  the decimated surface and the profiles.

Coordinates follow :func:`lumiform._grid.grid_mm`: x right, y up, 0 at the
image centre; a pixel edge at ``x`` mm is at column ``x / dx + W / 2``.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from matplotlib import patheffects as pe
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from lumiform.errors import InputError
from lumiform.inspect import Defect, InspectionResult
from lumiform.io import previews
from lumiform.types import HeightMap

__all__ = [
    "SURFACE_MAX_SIDE",
    "Profile",
    "ReportFigures",
    "SurfaceGrid",
    "decimate",
    "defect_mask",
    "defect_profiles",
    "map_figure",
    "profile_figure",
    "render_figures",
]

#: Largest number of grid points along either side of the report's 3D view.
SURFACE_MAX_SIDE = 250

_OUTLINE = "black"  # with a white halo; magenta is invalid (io.previews.INVALID_COLOUR)
_HALO = [pe.withStroke(linewidth=3, foreground="white")]
_PNG_META = {"Software": "lumiform (matplotlib)"}


def _png(fig: Figure) -> bytes:
    """The figure as PNG bytes (Agg canvas, no display)."""
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi, metadata=_PNG_META)
    return buf.getvalue()


def _bbox_px(defect: Defect, shape: tuple[int, int], px: tuple[float, float]) -> tuple[float, ...]:
    """``(u0, v0, u1, v1)``: the bounding box in pixel-edge coordinates (u right, v down)."""
    H, W = shape
    dx, dy = px
    x0, y0, x1, y1 = defect.bbox_mm
    return (x0 / dx + W / 2.0, H / 2.0 - y1 / dy, x1 / dx + W / 2.0, H / 2.0 - y0 / dy)


def defect_mask(
    defect: Defect, deviation: np.ndarray, pixel_size_mm: tuple[float, float]
) -> tuple[np.ndarray, tuple[int, int]]:
    """The pixels of `defect`'s bounding box beyond its threshold with its sign.

    Parameters
    ----------
    defect : Defect
    deviation : numpy.ndarray, shape (H, W)
        Signed deviation in mm (NaN invalid).
    pixel_size_mm : tuple of float

    Returns
    -------
    mask : numpy.ndarray of bool, shape (h, w)
        The crop of the bounding box (empty when it lies outside the map).
    origin : tuple of int
        ``(row, col)`` of the crop's first pixel in the map.

    Examples
    --------
    >>> from lumiform.inspect import find_defects
    >>> dev = np.zeros((40, 40)); dev[10:20, 10:20] = -0.2
    >>> (d,) = find_defects(HeightMap(dev, (0.1, 0.1)), threshold_mm=0.05)
    >>> m, origin = defect_mask(d, dev, (0.1, 0.1))
    >>> int(m.sum()), origin
    (100, (10, 10))
    """
    shape = (int(deviation.shape[0]), int(deviation.shape[1]))
    u0, v0, u1, v1 = _bbox_px(defect, shape, pixel_size_mm)
    c0, r0 = max(round(u0), 0), max(round(v0), 0)
    c1, r1 = min(round(u1), shape[1]), min(round(v1), shape[0])
    if c1 <= c0 or r1 <= r0:
        return np.zeros((0, 0), bool), (r0, c0)
    box = np.asarray(deviation[r0:r1, c0:c1], dtype=np.float64)
    thr = defect.threshold_mm if defect.threshold_mm is not None else 0.0
    sign = 1.0 if defect.peak_deviation_mm >= 0 else -1.0
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(box) & (sign * box > thr)
    return hit, (r0, c0)


def map_figure(
    z: np.ndarray,
    pixel_size_mm: tuple[float, float],
    defects: Sequence[Defect] = (),
    *,
    title: str = "",
    kind: str = "height",
    value_range: tuple[float, float] | None = None,
    deviation: np.ndarray | None = None,
    label: str | None = None,
) -> tuple[bytes, tuple[float, float]]:
    r"""A false-colour map as PNG: axes in mm, colour bar with unit, numbered defect outlines.

    Drawn as the previews are (:mod:`lumiform.io.previews`): the same layout,
    the true range unless `value_range` narrows it (then the colour bar ends in
    arrows and the caption gives the share of pixels beyond), invalid pixels in
    :data:`~lumiform.io.previews.INVALID_COLOUR`.

    Parameters
    ----------
    z : numpy.ndarray, shape (H, W)
        The map in mm (NaN invalid).
    pixel_size_mm : tuple of float
        ``(dx, dy)``, to place the map and the defects in mm.
    defects : sequence of Defect
        Outlined and numbered 1, 2, … in this order.
    title : str, keyword-only
        Drawn above the map.
    kind : str, keyword-only
        ``"height"`` (viridis over the true range, shaded by the relief) or
        ``"deviation"`` (blue–white–red, symmetric about zero).
    value_range : tuple of float, keyword-only, optional
        ``(low, high)`` of the colour scale; values beyond saturate (and are
        counted in the caption).
    deviation : numpy.ndarray, shape (H, W), keyword-only, optional
        The signed deviation: each defect's out-of-tolerance pixels are drawn
        as a contour (else only the bounding boxes).
    label : str, keyword-only, optional
        Colour bar label; default ``"height"`` or ``"deviation"`` (unit mm).

    Returns
    -------
    png : bytes
    value_range : tuple of float
        The colour bar's ``(low, high)`` in mm.

    Examples
    --------
    >>> png, rng = map_figure(np.zeros((20, 30)), (0.1, 0.1), title="flat")
    >>> png[:8], rng
    (b'\x89PNG\r\n\x1a\n', (-0.5, 0.5))
    """
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 2 or 0 in z.shape:
        raise InputError(f"a map to draw must have shape (H, W); got {z.shape}.")
    if kind not in ("height", "deviation"):
        raise InputError(f"`kind` must be 'height' or 'deviation'; got {kind!r}.")
    diverging = kind == "deviation"
    scale = previews.preview_scale(z, value_range=value_range, unit="mm", symmetric=diverging)
    if not math.isfinite(scale.low):  # nothing valid: a scale to draw the bar with
        low, high = (-1.0, 1.0) if diverging else (0.0, 1.0)
        scale = previews.PreviewScale(low, high, *(float("nan"),) * 2, 0.0, 0.0, 0.0, "mm")
    dev = None if deviation is None else np.asarray(deviation, dtype=np.float64)
    if dev is not None and dev.shape != z.shape:
        raise InputError(f"`deviation` must have shape {z.shape}; got {dev.shape}.")
    H, W = z.shape
    dx, dy = pixel_size_mm
    cmap = "RdBu_r" if diverging else "viridis"
    rgb = previews.false_colour(
        z, scale, cmap, shade_by=None if diverging else z, pixel_size_mm=(dx, dy)
    )
    notes = () if diverging else ("shaded by the relief (light from the upper left)",)
    invalid = scale.valid < 1.0
    lines = len(scale.caption()) + len(notes) + int(invalid)
    fig, ax, cax = previews.map_figure_layout((H, W), (dx, dy), caption_lines=lines)
    previews.finish_map(
        fig,
        ax,
        cax,
        rgb,
        pixel_size_mm=(dx, dy),
        scale=scale,
        colormap=cmap,
        label=label or kind,
        title=title,
        notes=notes,
        invalid=invalid,
    )
    for number, defect in enumerate(defects, start=1):
        x0, y0, x1, y1 = defect.bbox_mm
        if dev is not None:
            mask, (r0, c0) = defect_mask(defect, dev, (dx, dy))
            if mask.any():
                h, w = mask.shape
                pad = np.pad(mask.astype(np.float64), 1)
                # pixel centres of the padded crop, in mm
                xs = (np.arange(c0 - 1, c0 + w + 1) - (W - 1) / 2.0) * dx
                ys = ((H - 1) / 2.0 - np.arange(r0 - 1, r0 + h + 1)) * dy
                ax.contour(
                    xs, ys, pad, levels=[0.5], colors=_OUTLINE, linewidths=1.3
                ).set_path_effects(_HALO)
        pad_mm = 2.0 * max(dx, dy)
        ax.add_patch(
            Rectangle(
                (x0 - pad_mm, y0 - pad_mm),
                x1 - x0 + 2 * pad_mm,
                y1 - y0 + 2 * pad_mm,
                fill=False,
                edgecolor="black",
                linewidth=1.0,
                linestyle="--",
                path_effects=_HALO,
            )
        )
        ax.annotate(
            str(number),
            (x0 - pad_mm, y1 + pad_mm),
            xytext=(0, 2),
            textcoords="offset points",
            fontsize=10,
            fontweight="bold",
            color="black",
            va="bottom",
            path_effects=_HALO,
        )
    return _png(fig), (scale.low, scale.high)


@dataclass(frozen=True)
class Profile:
    """Deviation along one line through a defect.

    Attributes
    ----------
    axis : str
        ``"x"`` (a row, varying x) or ``"y"`` (a column, varying y).
    position_mm : numpy.ndarray
        The coordinate along the line.
    deviation_mm : numpy.ndarray
        Deviation (NaN invalid).
    at_mm : float
        The fixed coordinate (y for an x profile).
    span_mm : tuple of float
        The defect's bounding box along the line.
    """

    axis: str
    position_mm: np.ndarray
    deviation_mm: np.ndarray
    at_mm: float
    span_mm: tuple[float, float]


def defect_profiles(defect: Defect, deviation: HeightMap) -> tuple[Profile, Profile]:
    """Deviation along x and along y through `defect`'s centroid.

    Each line covers the bounding box plus its own size (at least 10 pixels)
    on both sides, clipped to the map.

    Examples
    --------
    >>> from lumiform.inspect import find_defects
    >>> dev = np.zeros((40, 40)); dev[10:20, 10:20] = -0.2
    >>> hm = HeightMap(dev, (0.1, 0.1))
    >>> (d,) = find_defects(hm, threshold_mm=0.05)
    >>> px, py = defect_profiles(d, hm)
    >>> float(px.deviation_mm.min()), px.span_mm
    (-0.2, (-1.0, 0.0))
    """
    z = np.asarray(deviation.z_mm, dtype=np.float64)
    H, W = z.shape
    dx, dy = deviation.pixel_size_mm
    cx, cy = defect.centroid_mm
    x0, y0, x1, y1 = defect.bbox_mm
    row = int(np.clip(round((H - 1) / 2.0 - cy / dy), 0, H - 1))
    col = int(np.clip(round(cx / dx + (W - 1) / 2.0), 0, W - 1))
    xs = (np.arange(W) - (W - 1) / 2.0) * dx
    ys = ((H - 1) / 2.0 - np.arange(H)) * dy
    mx = max(x1 - x0, 10 * dx)
    my = max(y1 - y0, 10 * dy)
    sel_x = (xs >= x0 - mx) & (xs <= x1 + mx)
    sel_y = (ys >= y0 - my) & (ys <= y1 + my)
    along_x = Profile("x", xs[sel_x], z[row, sel_x], float(ys[row]), (x0, x1))
    # y grows upward: list the column from low y to high y
    yv, zv = ys[sel_y][::-1], z[sel_y, col][::-1]
    along_y = Profile("y", yv, zv, float(xs[col]), (y0, y1))
    return along_x, along_y


def profile_figure(
    profiles: Sequence[Profile], *, threshold_mm: float | None = None, title: str = ""
) -> bytes:
    r"""Stacked deviation plots (mm against mm) of `profiles` as PNG.

    The detection threshold ±`threshold_mm` is dashed, zero is a thin line and
    the defect's extent along the line is shaded.

    Examples
    --------
    >>> p = Profile("x", np.linspace(-1, 1, 21), np.zeros(21), 0.0, (-0.2, 0.2))
    >>> profile_figure([p], threshold_mm=0.05, title="defect 1")[:4]
    b'\x89PNG'
    """
    if not profiles:
        raise InputError("`profiles` is empty; there is nothing to plot.")
    height_in = 1.0 + 2.4 * len(profiles)
    fig = Figure(figsize=(7.0, height_in))
    fig.subplots_adjust(
        left=0.12,
        right=0.97,
        bottom=0.6 / height_in,
        top=1 - (0.75 if title else 0.4) / height_in,
        hspace=0.6,
    )
    axes = fig.subplots(len(profiles), 1, squeeze=False)[:, 0]
    for ax, prof in zip(axes, profiles, strict=True):
        other = "y" if prof.axis == "x" else "x"
        ax.axvspan(*prof.span_mm, color="#ffe2b0", label="defect extent")
        ax.axhline(0.0, color="0.4", linewidth=0.8)
        if threshold_mm is not None:
            for sign in (-1.0, 1.0):
                ax.axhline(
                    sign * threshold_mm,
                    color="#c41e1e",
                    linestyle="--",
                    linewidth=1.0,
                    label="± threshold" if sign > 0 else None,
                )
        ax.plot(prof.position_mm, prof.deviation_mm, color="#1f3c99", linewidth=1.6)
        ax.set_xlabel(f"{prof.axis} (mm)")
        ax.set_ylabel("deviation (mm)")
        ax.set_title(f"along {prof.axis} at {other} = {prof.at_mm:.3f} mm", fontsize=10)
        ax.grid(True, color="0.9")
        ax.legend(loc="lower right", fontsize=8)
    if title:
        fig.suptitle(title)
    return _png(fig)


@dataclass(frozen=True)
class SurfaceGrid:
    """A height map decimated for the report's 3D view.

    Attributes
    ----------
    x_mm : numpy.ndarray, shape (w,)
    y_mm : numpy.ndarray, shape (h,)
        Block centres (x right, y up).
    z_mm : numpy.ndarray, shape (h, w)
        Block means of the valid pixels (NaN where a block has none).
    colour : numpy.ndarray, shape (h, w)
        The value the surface is coloured by (the deviation, or the height).
    colour_kind : str
        ``"deviation"`` or ``"height"``.
    colour_range : tuple of float
        ``(low, high)`` of the colour scale in mm.
    step_px : int
        Block size in pixels of the full map.
    """

    x_mm: np.ndarray
    y_mm: np.ndarray
    z_mm: np.ndarray
    colour: np.ndarray
    colour_kind: str
    colour_range: tuple[float, float]
    step_px: int


def decimate(z: np.ndarray, max_side: int = SURFACE_MAX_SIDE) -> tuple[np.ndarray, int]:
    """Block means of the finite values of `z` so neither side exceeds `max_side`.

    Blocks are ``step × step`` pixels with the smallest ``step`` that fits;
    a block without a finite value is NaN; rows and columns beyond the last
    whole block are dropped.

    Returns
    -------
    small : numpy.ndarray, shape (H // step, W // step)
    step : int

    Examples
    --------
    >>> small, step = decimate(np.arange(16.0).reshape(4, 4), max_side=2)
    >>> small.tolist(), step
    ([[2.5, 4.5], [10.5, 12.5]], 2)
    """
    z = np.asarray(z, dtype=np.float64)
    H, W = z.shape
    if max_side < 2:
        raise InputError(f"`max_side` must be >= 2; got {max_side}.")
    step = max(1, math.ceil(max(H, W) / max_side))
    if step == 1:
        return z.copy(), 1
    h, w = H // step, W // step
    block = z[: h * step, : w * step].reshape(h, step, w, step)
    valid = np.isfinite(block)
    total = np.where(valid, block, 0.0).sum(axis=(1, 3))
    count = valid.sum(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        small = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return small, step


@dataclass(frozen=True)
class ReportFigures:
    """The figures of one inspection report.

    Attributes
    ----------
    images : dict of str to bytes
        PNG files by name, in report order: ``height.png``, ``deviation.png``
        (when there is a deviation map), ``profile_01.png``, … (one per defect).
    height_range, deviation_range : tuple of float or None
        The colour bars' ``(low, high)`` in mm.
    profiles : tuple of str or None
        For each defect of the result, its profile's file name (None when no
        deviation map is available).
    profile_data : tuple of (Profile, Profile) or None
        For each defect, its profiles along x and y (for the interactive plots).
    surface : SurfaceGrid or None
        The 3D view's data.
    """

    images: dict[str, bytes] = field(default_factory=dict)
    height_range: tuple[float, float] | None = None
    deviation_range: tuple[float, float] | None = None
    profiles: tuple[str | None, ...] = ()
    profile_data: tuple[tuple[Profile, Profile] | None, ...] = ()
    surface: SurfaceGrid | None = None


def _surface(
    shown: HeightMap, colour: np.ndarray, kind: str, rng: tuple[float, float]
) -> SurfaceGrid:
    z, step = decimate(np.asarray(shown.z_mm, dtype=np.float64))
    c, _ = decimate(colour)
    H, W = shown.shape
    dx, dy = shown.pixel_size_mm
    h, w = z.shape
    # block (i, j) covers pixels [i*step, (i+1)*step): its centre row is i*step + (step-1)/2
    cols = np.arange(w) * step + (step - 1) / 2.0
    rows = np.arange(h) * step + (step - 1) / 2.0
    return SurfaceGrid(
        x_mm=(cols - (W - 1) / 2.0) * dx,
        y_mm=((H - 1) / 2.0 - rows) * dy,
        z_mm=z,
        colour=c,
        colour_kind=kind,
        colour_range=rng,
        step_px=step,
    )


def render_figures(
    result: InspectionResult, heightmap: HeightMap | None = None, /
) -> ReportFigures:
    """Draw every figure of `result` (no files written).

    Parameters
    ----------
    result : InspectionResult
        From :func:`lumiform.inspect.inspect_heightmap` (with its in-memory
        comparison: the aligned map and the deviation) or read back from JSON.
    heightmap : HeightMap, optional
        The measured map; used when `result` carries no comparison (no
        reference in the recipe, or a result read from a file). With a
        comparison, the aligned, leveled map on the reference grid is shown
        instead, so the defects (in reference coordinates) sit where found.

    Returns
    -------
    ReportFigures
        Empty when there is neither a comparison nor a height map.
    """
    comparison = result.comparison
    defects = list(result.defects)
    shown: HeightMap | None = comparison.aligned if comparison is not None else heightmap
    if shown is None:
        none = tuple(None for _ in defects)
        return ReportFigures(profiles=none, profile_data=none)
    images: dict[str, bytes] = {}
    dev_z = None if comparison is None else np.asarray(comparison.deviation.z_mm)
    height_png, height_range = map_figure(
        shown.z_mm,
        shown.pixel_size_mm,
        defects,
        title="Height" + (" (aligned to the reference)" if comparison is not None else ""),
        kind="height",
        deviation=dev_z,
    )
    images["height.png"] = height_png
    deviation_range = None
    profiles: list[str | None] = [None] * len(defects)
    data: list[tuple[Profile, Profile] | None] = [None] * len(defects)
    surface_colour, surface_kind, surface_range = (
        np.asarray(shown.z_mm, dtype=np.float64),
        "height",
        height_range,
    )
    if comparison is not None and dev_z is not None:
        thresholds = [t for t, _sigma in result.detections if t is not None]
        thresholds += [d.threshold_mm for d in defects if d.threshold_mm is not None]
        # the scale is tied to the tolerance (saturating beyond), so a large missing
        # region does not wash out the small dents
        dev_range = (-2.0 * max(thresholds), 2.0 * max(thresholds)) if thresholds else None
        dev_png, deviation_range = map_figure(
            dev_z,
            comparison.deviation.pixel_size_mm,
            defects,
            title="Deviation from the reference (blue: missing, red: added)",
            kind="deviation",
            value_range=dev_range,
            deviation=dev_z,
        )
        images["deviation.png"] = dev_png
        surface_colour, surface_kind, surface_range = dev_z, "deviation", deviation_range
        width = max(2, len(str(len(defects))))
        for i, defect in enumerate(defects):
            name = f"profile_{i + 1:0{width}d}.png"
            pair = defect_profiles(defect, comparison.deviation)
            images[name] = profile_figure(
                pair,
                threshold_mm=defect.threshold_mm,
                title=f"Defect {i + 1}: {defect.kind}, max depth {defect.max_depth_mm:.4g} mm",
            )
            profiles[i] = name
            data[i] = pair
    return ReportFigures(
        images=images,
        height_range=height_range,
        deviation_range=deviation_range,
        profiles=tuple(profiles),
        profile_data=tuple(data),
        surface=_surface(shown, surface_colour, surface_kind, surface_range),
    )
