"""Teaching in the browser: regions drawn on the reference, a recipe draft, its preview.

The Teach page sends a :class:`~lumiform.station.web.models.TeachDraft`: new
measurements and defect rules, each with the shape drawn on the reference
height map (a rectangle, a polygon or a line, in mm in the recipe's frame:
x right, y up, 0 at the centre), new limits for existing measurements, and
names to remove. :func:`compose_recipe` applies it to the recipe's TOML and
validates the result with :func:`lumiform.inspect.parse_recipe` (every error
names the key), so a draft is a recipe or a 400 naming what is wrong.

:func:`preview` judges stored parts by a draft without saving it: each part's
height map (kept by the station in ``maps/``) is inspected again with the
draft, and its new verdict is shown beside the stored one. Saving writes a
*new* recipe version (the station's recipe file is archived first, by its
content hash, and never overwritten in the archive); records keep the hash
of the version that judged them.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import tomli_w

from lumiform.errors import InputError
from lumiform.inspect import Recipe, inspect_heightmap, parse_recipe
from lumiform.inspect.recipe import TOOLS

__all__ = ["SHAPE_TOOLS", "compose_recipe", "preview", "shape_keys"]

#: Which tools a drawn shape can measure: a rectangle or polygon the region
#: tools, a line the profile.
SHAPE_TOOLS: dict[str, tuple[str, ...]] = {
    "rectangle": tuple(t for t, (_u, needs) in TOOLS.items() if needs == "region"),
    "polygon": tuple(t for t, (_u, needs) in TOOLS.items() if needs == "region"),
    "line": tuple(t for t, (_u, needs) in TOOLS.items() if needs == "line"),
}


def _num(value: float, what: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{what} must be a finite number of mm; got {value!r}.")
    return round(v, 4)  # 0.1 µm: what a mouse can place, and a stable hash


def shape_keys(kind: str, points_mm: Sequence[Sequence[float]], *, what: str) -> dict[str, Any]:
    """The recipe keys of a drawn shape.

    Parameters
    ----------
    kind : {"rectangle", "polygon", "line"}
    points_mm : sequence of (x, y)
        Two opposite corners, three or more corners, or the two ends.
    what : str
        For messages (``"measurement 'top'"``).

    Examples
    --------
    >>> shape_keys("rectangle", [(5, -2), (-5, 3)], what="m")
    {'region_mm': [-5.0, -2.0, 5.0, 3.0]}
    >>> shape_keys("line", [(-10, 0), (10, 0.5)], what="m")
    {'line_mm': [-10.0, 0.0, 10.0, 0.5]}
    """
    points = [(_num(p[0], what), _num(p[1], what)) for p in points_mm]
    if kind == "rectangle":
        if len(points) != 2:
            raise InputError(f"{what}: a rectangle is two opposite corners; got {len(points)}.")
        (x0, y0), (x1, y1) = points
        return {"region_mm": [min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)]}
    if kind == "polygon":
        return {"polygon_mm": [[x, y] for x, y in points]}
    if kind == "line":
        if len(points) != 2:
            raise InputError(f"{what}: a line is its two ends; got {len(points)} points.")
        (x0, y0), (x1, y1) = points
        return {"line_mm": [x0, y0, x1, y1]}
    raise InputError(f"{what}: a shape is 'rectangle', 'polygon' or 'line'; got {kind!r}.")


def _limits(item: Any) -> dict[str, float]:
    out: dict[str, float] = {}
    for key in ("nominal", "tol", "min", "max"):
        value = getattr(item, key, None)
        if value is not None:
            out[key] = float(value)
    return out


def compose_recipe(
    base_text: str, draft: Any, /, *, source: str = "<draft>"
) -> tuple[str, Recipe]:
    """The recipe text of `base_text` changed by `draft`, and the parsed recipe.

    Parameters
    ----------
    base_text : str
        The recipe's TOML.
    draft : TeachDraft
        See :class:`lumiform.station.web.models.TeachDraft`.
    source : str
        The name messages give the draft (its base folder is the recipe's).

    Raises
    ------
    InputError
        A draft that does not make a valid recipe (the message names the key),
        a name to remove or edit that the recipe does not have.
    """
    data = tomllib.loads(base_text)
    measurements: list[dict[str, Any]] = list(data.get("measurement", []))
    rules: list[dict[str, Any]] = list(data.get("defect_rule", []))
    names = {m.get("name") for m in measurements} | {r.get("name") for r in rules}
    for name in draft.remove:
        if name not in names:
            raise InputError(f"the recipe has no measurement or rule {name!r} to remove.")
    measurements = [m for m in measurements if m.get("name") not in set(draft.remove)]
    rules = [r for r in rules if r.get("name") not in set(draft.remove)]
    by_name = {m.get("name"): m for m in measurements}
    for edit in draft.limits:
        target = by_name.get(edit.name)
        if target is None:
            raise InputError(f"the recipe has no measurement {edit.name!r} to change.")
        for key in ("nominal", "tol", "tol_plus", "tol_minus", "min", "max"):
            target.pop(key, None)
        target.update(_limits(edit))
    for m in draft.measurements:
        what = f"measurement {m.name!r}"
        allowed = SHAPE_TOOLS.get(m.shape.kind, ())
        if m.tool not in allowed:
            raise InputError(
                f"{what}: a {m.shape.kind} measures with {', '.join(allowed) or 'no tool'}; "
                f"got tool {m.tool!r}."
            )
        measurements.append(
            {
                "name": m.name,
                "tool": m.tool,
                **_limits(m),
                **shape_keys(m.shape.kind, m.shape.points_mm, what=what),
            }
        )
    for r in draft.defect_rules:
        what = f"defect rule {r.name!r}"
        if r.shape.kind == "line":
            raise InputError(f"{what}: a defect rule covers a rectangle or a polygon, not a line.")
        rule: dict[str, Any] = {"name": r.name}
        if r.kinds:
            rule["kinds"] = list(r.kinds)
        for key in ("threshold_mm", "threshold_sigma", "min_area_mm2", "min_depth_mm"):
            value = getattr(r, key)
            if value is not None:
                rule[key] = float(value)
        rule["max_count"] = int(r.max_count)
        rule.update(shape_keys(r.shape.kind, r.shape.points_mm, what=what))
        rules.append(rule)
    if draft.name:
        data["name"] = draft.name
    if draft.description is not None:
        data["description"] = draft.description
    data["measurement"] = measurements
    data["defect_rule"] = rules
    if not rules:
        data.pop("defect_rule")
    if not measurements:
        data.pop("measurement")
    text = tomli_w.dumps(data)
    return text, parse_recipe(text, source=source)


def preview(
    recipe: Recipe, parts: Sequence[tuple[dict[str, Any], Path]], /, *, reference: Any = None
) -> list[dict[str, Any]]:
    """Judge stored parts by `recipe` again from their kept height maps.

    Parameters
    ----------
    recipe : Recipe
        The draft (parsed).
    parts : sequence of (summary, map file)
        The stored part (:func:`lumiform.station.web.station.part_summary`) and
        its height map file.
    reference : HeightMap or GoldenModel, optional
        The draft's reference (loaded once by the caller).

    Returns
    -------
    list of dict
        Per part: ``id``, ``part_id``, ``stored`` (verdict), ``verdict``,
        ``reasons``, ``measurements``, or ``error`` when the map cannot be
        judged by the draft (another grid, say).
    """
    from lumiform.io import read_heightmap

    out: list[dict[str, Any]] = []
    for summary, path in parts:
        row = {"id": summary["id"], "part_id": summary["part_id"], "stored": summary["verdict"]}
        try:
            result = inspect_heightmap(read_heightmap(path), recipe, reference=reference)
        except InputError as err:
            out.append(
                {**row, "verdict": None, "reasons": [], "measurements": {}, "error": str(err)}
            )
            continue
        out.append(
            {
                **row,
                "verdict": result.verdict,
                "reasons": result.reasons,
                "measurements": dict(result.measurements),
                "error": None,
            }
        )
    return out
