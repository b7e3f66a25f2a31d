"""Pictures of a part for the station's pages: height and deviation maps, outlines in mm.

Height and deviation maps as PNG, and their geometry in mm for the outlines
the pages draw over them.

Fast (OpenCV colour lookup, no matplotlib figure): the Run page shows a part's
pictures as soon as its verdict is in. The maps are subsampled by a whole step
so that neither side exceeds :data:`MAX_SIDE_PX`; the colour range is the 1st to
99th percentile of the heights (viridis) and ± twice the recipe's detection
threshold for the deviation (blue below, white, red above), as in the report.
Invalid pixels are grey. Defects, measurement regions and defect-rule regions
go to the page as rectangles in mm (x right, y up, 0 at the centre, the
recipe's frame); :func:`extent_mm` says where the picture's edges lie.
"""

from __future__ import annotations

import functools
from typing import Any

import cv2
import numpy as np

from lumiform.inspect import InspectionResult, Recipe
from lumiform.inspect.verdict import counts_defect
from lumiform.types import HeightMap

__all__ = ["MAX_SIDE_PX", "extent_mm", "map_png", "overlay"]

#: Largest side of a picture, pixels.
MAX_SIDE_PX = 640

_INVALID = np.array([150, 150, 150], dtype=np.uint8)  # RGB


@functools.cache
def _lut(name: str) -> np.ndarray:
    """A matplotlib colour map as a (256, 3) uint8 RGB table."""
    from matplotlib import colormaps

    return np.round(colormaps[name](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def extent_mm(shape: tuple[int, int], pixel_size_mm: tuple[float, float]) -> list[float]:
    """``[x_left, x_right, y_bottom, y_top]`` of a map's outer pixel edges, mm.

    Examples
    --------
    >>> extent_mm((2, 4), (0.5, 0.25))
    [-1.0, 1.0, -0.25, 0.25]
    """
    h, w = shape
    dx, dy = pixel_size_mm
    return [-w * dx / 2.0, w * dx / 2.0, -h * dy / 2.0, h * dy / 2.0]


def map_png(values: np.ndarray, /, *, kind: str, threshold_mm: float | None = None) -> bytes:
    """A height (``kind="height"``) or deviation (``"deviation"``) map as an RGB PNG.

    Parameters
    ----------
    values : numpy.ndarray, shape (H, W)
        Millimetres; NaN where invalid.
    kind : {"height", "deviation"}
    threshold_mm : float, optional
        The detection threshold: the deviation's colour range is ± twice it
        (default ± the 99th percentile of |deviation|).

    Returns
    -------
    bytes
    """
    z = np.asarray(values, dtype=np.float64)
    step = max(1, -(-max(z.shape) // MAX_SIDE_PX))
    z = z[::step, ::step]
    valid = np.isfinite(z)
    if kind == "height":
        finite = z[valid]
        low, high = np.percentile(finite, [1.0, 99.0]) if finite.size else (0.0, 1.0)
        lut = _lut("viridis")
    elif kind == "deviation":
        finite = np.abs(z[valid])
        half = (
            2.0 * threshold_mm
            if threshold_mm
            else (np.percentile(finite, 99.0) if finite.size else 1.0)
        )
        low, high = -float(half or 1.0), float(half or 1.0)
        lut = _lut("RdBu_r")
    else:
        raise ValueError(f"`kind` must be 'height' or 'deviation'; got {kind!r}.")
    span = float(high - low) or 1.0
    index = np.clip(np.rint((np.where(valid, z, low) - low) / span * 255.0), 0, 255).astype(
        np.uint8
    )
    rgb = lut[index]
    rgb[~valid] = _INVALID
    ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError("OpenCV could not encode the picture")
    return png.tobytes()


def _box(region: Any) -> list[float] | None:
    return None if region is None else [float(v) for v in region]


def _shapes(name: str, kind: str, item: Any) -> list[dict[str, Any]]:
    """The rectangle, polygon or line of a measurement or rule, as the pages draw them."""
    out: list[dict[str, Any]] = []
    if item.region_mm is not None:
        out.append({"name": name, "kind": kind, "region_mm": _box(item.region_mm)})
    if getattr(item, "polygon_mm", None) is not None:
        polygon = [[float(x), float(y)] for x, y in item.polygon_mm]
        out.append({"name": name, "kind": kind, "polygon_mm": polygon})
    if getattr(item, "line_mm", None) is not None:
        out.append({"name": name, "kind": kind, "line_mm": _box(item.line_mm)})
    return out


def overlay(
    result: InspectionResult, heightmap: HeightMap, recipe: Recipe | None = None
) -> dict[str, Any]:
    """The geometry the pages draw over the pictures (all mm, the recipe's frame).

    Returns
    -------
    dict
        ``extent_mm`` (see :func:`extent_mm`), ``defects`` (number, kind,
        ``bbox_mm`` as x0, y0, x1, y1, whether a rule counted it), ``regions``
        (name, kind ``"measurement"`` or ``"defect_rule"``, ``region_mm``).
    """
    counted = {
        i
        for rule in (recipe.defect_rules if recipe is not None else ())
        for i, d in enumerate(result.defects)
        if counts_defect(rule, d)
    }
    defects = [
        {
            "number": i + 1,
            "kind": d.kind,
            "bbox_mm": [float(v) for v in d.bbox_mm],
            "counted": i in counted,
        }
        for i, d in enumerate(result.defects)
    ]
    regions: list[dict[str, Any]] = []
    if recipe is not None:
        for m in recipe.measurements:
            regions.extend(_shapes(m.name, "measurement", m))
            if m.reference_region_mm is not None:
                regions.append(
                    {
                        "name": f"{m.name} (reference)",
                        "kind": "reference",
                        "region_mm": _box(m.reference_region_mm),
                    }
                )
        for r in recipe.defect_rules:
            regions.extend(_shapes(r.name, "defect_rule", r))
    return {
        "extent_mm": extent_mm(heightmap.shape, heightmap.pixel_size_mm),
        "defects": defects,
        "regions": regions,
    }
