"""One height map judged by a recipe: level, compare, find defects, measure, judge."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from lumiform.errors import InputError
from lumiform.inspect.compare import GoldenModel, compare
from lumiform.inspect.defects import Defect, find_defects
from lumiform.inspect.recipe import Recipe
from lumiform.inspect.rig_check import check_rig
from lumiform.inspect.verdict import InspectionResult, judge, take_measurements
from lumiform.measure import level_plane
from lumiform.measure.leveling import border_region, fit_plane
from lumiform.types import HeightMap

__all__ = ["LEVEL_MAX_PIXELS", "inspect_heightmap"]


#: Largest number of pixels of the map the recipe's plane leveling fits (a regular subsample).
LEVEL_MAX_PIXELS = 100_000


def _level(hm: HeightMap) -> HeightMap:
    """:func:`lumiform.measure.level_plane` (default border band) on every k-th pixel.

    k is the smallest stride that keeps the map at most :data:`LEVEL_MAX_PIXELS`
    pixels (k = 4 on a 1296 × 966 map): the plane's three parameters from tens of
    thousands of base pixels are as good as from the whole band (µm noise averages
    to nm), and the robust fit is about ten times faster. The plane is then
    subtracted from every pixel.
    """
    H, W = hm.shape
    k = max(1, int(np.ceil(np.sqrt(H * W / LEVEL_MAX_PIXELS))))
    if k == 1:
        return level_plane(hm)[0]
    dx, dy = hm.pixel_size_mm
    sub = HeightMap(np.asarray(hm.z_mm)[::k, ::k], (k * dx, k * dy))
    h, w = sub.shape
    plane = fit_plane(sub, region=border_region(sub.shape))
    # the subsample's grid is centred on its own middle pixel: move the offset to ours
    ex = ((W - 1) / 2.0 - k * (w - 1) / 2.0) * dx
    ey = (k * (h - 1) / 2.0 - (H - 1) / 2.0) * dy
    offset = plane.offset_mm + plane.slope_x * ex + plane.slope_y * ey
    x = ((np.arange(W) - (W - 1) / 2.0) * dx)[None, :]
    y = (((H - 1) / 2.0 - np.arange(H)) * dy)[:, None]
    record = {
        "method": "least-squares plane",
        "slope_x": plane.slope_x,
        "slope_y": plane.slope_y,
        "offset_mm": offset,
        "rms_mm": plane.rms_mm,
        "stride_px": k,
    }
    return hm.with_z(hm.z_mm - (plane.slope_x * x + plane.slope_y * y + offset), leveling=record)


def inspect_heightmap(
    heightmap: HeightMap,
    recipe: Recipe,
    /,
    *,
    reference: HeightMap | GoldenModel | None = None,
    scan_meta: Mapping[str, Any] | None = None,
) -> InspectionResult:
    """Level, compare, find defects, measure and judge one height map.

    Parameters
    ----------
    heightmap : HeightMap
        The reconstructed part (z in mm).
    recipe : Recipe
        From :func:`parse_recipe` or ``lumiform.store.files.read_recipe``.
    reference : HeightMap or GoldenModel, optional
        Required when the recipe has a ``[reference]`` (defect rules or
        deviation tools); ``lumiform.store.files.reference_for(recipe, heightmap)``
        loads it (and renders a ``cad`` model on the map's grid). A reference
        map should be leveled like the measured one.
    scan_meta : mapping, keyword-only, optional
        The metadata of the scan `heightmap` was reconstructed from
        (``scan.meta``). With a recipe ``[rig]``, it is checked strictly
        (:func:`check_rig`: every value the rig names must be stated and
        match); without it, the map's own grid (pixel size, resolution) and
        what its ``meta`` states are checked. The outcome is
        ``result.meta["rig_check"]``.

    Returns
    -------
    InspectionResult
        ``.verdict`` (``"PASS"``/``"FAIL"``), ``.exit_code`` (0/1), ``.to_dict()``.

    Raises
    ------
    InputError
        A reference is needed but missing (or given but not asked for), the
        reference's grid differs from the map's, a threshold in sigma
        without a golden model, or the map (or its scan) is not from the
        recipe's ``[rig]``.
    """
    if not isinstance(heightmap, HeightMap):
        raise InputError(f"`heightmap` must be a HeightMap; got {type(heightmap).__name__}.")
    if not isinstance(recipe, Recipe):
        raise InputError(f"`recipe` must be a Recipe; got {type(recipe).__name__}.")
    if recipe.reference is not None and reference is None:
        raise InputError(
            f"recipe {recipe.name!r} compares against a reference; pass `reference` "
            "(lumiform.store.files.reference_for(recipe, heightmap) loads the one it names)."
        )
    if recipe.reference is None and reference is not None:
        raise InputError(
            f"recipe {recipe.name!r} has no [reference]; a reference passed would be ignored."
        )
    H, W = heightmap.shape
    source = str(heightmap.meta.get("source", "") or "")
    rig_check = {}
    if recipe.rig is not None:
        if scan_meta is not None:
            rig_check = check_rig(
                recipe,
                scan_meta,
                resolution_px=(W, H),
                pixel_size_mm=heightmap.pixel_size_mm,
                what="the scan",
            )
        rig_check = {
            **check_rig(
                recipe,
                heightmap.meta,
                resolution_px=(W, H),
                pixel_size_mm=heightmap.pixel_size_mm,
                what=f"the height map {source}".rstrip(),
                require_stated=False,
            ),
            **rig_check,
        }
    hm = heightmap
    if recipe.level == "plane":
        hm = _level(hm)
    comparison = None
    defects: list[Defect] = []
    detections: list[tuple[float | None, float | None]] = []
    if reference is not None and recipe.reference is not None:
        spec = recipe.reference
        if any(r.threshold_sigma is not None for r in recipe.defect_rules) and not isinstance(
            reference, GoldenModel
        ):
            raise InputError("a rule with threshold_sigma needs a GoldenModel as `reference`.")
        comparison = compare(hm, reference, align_parts=spec.align, max_shift_mm=spec.max_shift_mm)
        for rule in recipe.defect_rules:
            key = (rule.threshold_mm, rule.threshold_sigma)
            if key in detections:
                continue
            detections.append(key)
            defects.extend(
                find_defects(
                    comparison.deviation,
                    threshold_mm=rule.threshold_mm,
                    score=comparison.score,
                    threshold_sigma=rule.threshold_sigma,
                    reference=comparison.reference,
                )
            )
    measurements = take_measurements(hm, recipe, comparison=comparison)
    verdict, judgements = judge(recipe, measurements, defects)
    return InspectionResult(
        verdict=verdict,
        recipe_name=recipe.name,
        recipe_hash=recipe.content_hash,
        judgements=judgements,
        measurements=measurements,
        defects=tuple(defects),
        detections=tuple(detections),
        alignment=None
        if comparison is None or comparison.alignment is None
        else comparison.alignment.to_dict(),
        meta={
            "shape_px": list(heightmap.shape),
            "pixel_size_mm": list(heightmap.pixel_size_mm),
            "source": str(heightmap.meta.get("source", "")),
            "leveled": recipe.level == "plane",
            **({"rig_check": rig_check} if recipe.rig is not None else {}),
        },
        comparison=comparison,
    )
