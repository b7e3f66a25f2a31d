"""Reading a recipe's TOML: validated records, every error naming the line and the key.

:func:`parse_recipe` turns the text of a recipe (the format is in
:mod:`lumiform.inspect.recipe`) into a :class:`~lumiform.inspect.recipe.Recipe`.
The TOML parser reports line numbers only for syntax errors, so for a semantic
error the key's line is found in the text (table headers ``[name]`` and
``[[name]]`` are followed, so the second ``[[measurement]]``'s ``tol_plus`` is
found, not the first's).
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from typing import Any

from lumiform._schema import toml_line as _line_of
from lumiform.errors import InputError
from lumiform.inspect.defects import DEFECT_KINDS
from lumiform.inspect.recipe import (
    _CAD_SUFFIXES,
    _LEVEL_KEYS,
    _LEVEL_METHODS,
    _MEASUREMENT_KEYS,
    _RECONSTRUCTION_KEYS,
    _REFERENCE_KEYS,
    _RIG_KEYS,
    _RULE_KEYS,
    _TOP_KEYS,
    AREAL_TOOLS,
    DEFAULT_GUARD_BAND,
    MODALITIES,
    TOOLS,
    DefectRule,
    MeasurementSpec,
    Polygon,
    Recipe,
    ReconstructionSpec,
    ReferenceSpec,
    Region,
    RigSpec,
)

__all__ = ["parse_recipe"]


class _Context:
    """Builds located error messages for one recipe text."""

    def __init__(self, text: str, source: str) -> None:
        self.text, self.source = text, source

    def error(self, path: tuple[str | int, ...], message: str) -> InputError:
        line = _line_of(self.text, path)
        where = f"{self.source}, line {line}" if line is not None else self.source
        key = str(path[-1]) if path else ""
        owner = ""
        if len(path) >= 3 and isinstance(path[1], int):
            owner = f" in [[{path[0]}]] #{path[1] + 1}"
        elif len(path) == 2:
            owner = f" in [{path[0]}]"
        return InputError(f"{where}: key '{key}'{owner}: {message}")

    def check_keys(self, table: dict[str, Any], allowed: set[str], path: tuple) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f" Did you mean '{close[0]}'?" if close else ""
                raise self.error(
                    (*path, key),
                    f"unknown key. Allowed: {', '.join(sorted(allowed))}.{hint}",
                )

    def number(
        self, table: dict, key: str, path: tuple, *, minimum: float | None = None
    ) -> float | None:
        if key not in table:
            return None
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            unit_hint = ""
            if isinstance(value, str) and re.match(r"^\s*[-+0-9.]", value):
                unit_hint = " Write a bare number; the unit is in the key's name or the tool's."
            raise self.error((*path, key), f"must be a number; got {value!r}.{unit_hint}")
        val = float(value)
        if not math.isfinite(val):
            raise self.error((*path, key), f"must be finite; got {value!r}.")
        if minimum is not None and val < minimum:
            raise self.error((*path, key), f"must be >= {minimum:g}; got {value!r}.")
        return val

    def string(self, table: dict, key: str, path: tuple, *, required: bool = False) -> str | None:
        if key not in table:
            if required:
                raise self.error((*path, key), "is required and missing.")
            return None
        value = table[key]
        if not isinstance(value, str) or not value.strip():
            raise self.error((*path, key), f"must be a non-empty string; got {value!r}.")
        return value

    def region(self, table: dict, key: str, path: tuple) -> Region | None:
        if key not in table:
            return None
        value = table[key]
        if (
            not isinstance(value, list)
            or len(value) != 4
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
        ):
            raise self.error(
                (*path, key), f"must be four numbers [x0, y0, x1, y1] in mm; got {value!r}."
            )
        x0, y0, x1, y1 = (float(v) for v in value)
        if x0 == x1 or y0 == y1:
            raise self.error((*path, key), f"is an empty rectangle; got {value!r}.")
        return (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))

    def line(self, table: dict, key: str, path: tuple) -> Region | None:
        if key not in table:
            return None
        value = table[key]
        if (
            not isinstance(value, list)
            or len(value) != 4
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
            or not all(math.isfinite(float(v)) for v in value)
        ):
            raise self.error(
                (*path, key), f"must be four numbers [x0, y0, x1, y1] in mm; got {value!r}."
            )
        x0, y0, x1, y1 = (float(v) for v in value)
        if x0 == x1 and y0 == y1:
            raise self.error((*path, key), f"is a line of zero length; got {value!r}.")
        return (x0, y0, x1, y1)

    def polygon(self, table: dict, key: str, path: tuple) -> Polygon | None:
        if key not in table:
            return None
        value = table[key]
        ok = isinstance(value, list) and len(value) >= 3
        points: list[tuple[float, float]] = []
        for p in value if ok else ():
            if (
                not isinstance(p, list)
                or len(p) != 2
                or any(isinstance(v, bool) or not isinstance(v, int | float) for v in p)
                or not all(math.isfinite(float(v)) for v in p)
            ):
                ok = False
                break
            points.append((float(p[0]), float(p[1])))
        if not ok:
            raise self.error(
                (*path, key),
                f"must be three or more corners [[x, y], [x, y], [x, y], ...] in mm; "
                f"got {value!r}.",
            )
        area = 0.5 * sum(
            x0 * y1 - x1 * y0
            for (x0, y0), (x1, y1) in zip(points, points[1:] + points[:1], strict=True)
        )
        if area == 0.0:
            raise self.error((*path, key), f"encloses no area; got {value!r}.")
        return tuple(points)

    def table(self, data: dict, key: str) -> dict[str, Any] | None:
        if key not in data:
            return None
        value = data[key]
        if not isinstance(value, dict):
            raise self.error((key,), f"must be a table [{key}]; got {type(value).__name__}.")
        return value

    def array(self, data: dict, key: str) -> list[dict[str, Any]]:
        value = data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error((key,), f"must be an array of tables [[{key}]].")
        return value


def _measurement(ctx: _Context, m: dict[str, Any], index: int) -> MeasurementSpec:
    path: tuple[str | int, ...] = ("measurement", index)
    ctx.check_keys(m, _MEASUREMENT_KEYS, path)
    name = ctx.string(m, "name", path, required=True)
    tool = ctx.string(m, "tool", path, required=True)
    assert name is not None and tool is not None  # required=True raised otherwise
    if tool not in TOOLS:
        close = difflib.get_close_matches(tool, sorted(TOOLS), n=1)
        hint = f" Did you mean '{close[0]}'?" if close else ""
        raise ctx.error(
            (*path, "tool"), f"unknown tool {tool!r}. Tools: {', '.join(sorted(TOOLS))}.{hint}"
        )
    unit, needs = TOOLS[tool]
    given_unit = ctx.string(m, "unit", path)
    if given_unit is not None and given_unit != unit:
        raise ctx.error(
            (*path, "unit"),
            f"tool '{tool}' measures in {unit}; got unit {given_unit!r}. "
            f"Write nominal and tolerances in {unit}.",
        )
    nominal = ctx.number(m, "nominal", path)
    tol = ctx.number(m, "tol", path, minimum=0.0)
    tol_plus = ctx.number(m, "tol_plus", path, minimum=0.0)
    tol_minus = ctx.number(m, "tol_minus", path, minimum=0.0)
    low = ctx.number(m, "min", path)
    high = ctx.number(m, "max", path)
    if tol is not None and (tol_plus is not None or tol_minus is not None):
        raise ctx.error((*path, "tol"), "give either 'tol' (±) or 'tol_plus'/'tol_minus'.")
    if tol is not None:
        tol_plus = tol_minus = tol
    has_tol = tol_plus is not None or tol_minus is not None
    if has_tol and nominal is None:
        raise ctx.error(
            (
                *path,
                "tol" if tol is not None else "tol_plus" if tol_plus is not None else "tol_minus",
            ),
            "a tolerance needs 'nominal'.",
        )
    if has_tol and (low is not None or high is not None):
        raise ctx.error(
            (*path, "min" if low is not None else "max"),
            "contradicts the tolerance: give 'nominal' ± tolerance or min/max.",
        )
    if nominal is not None and not has_tol and low is None and high is None:
        raise ctx.error(
            (*path, "nominal"),
            "needs a tolerance: 'tol', 'tol_plus'/'tol_minus' (or min/max instead of nominal).",
        )
    if nominal is not None and has_tol:
        low = nominal - (tol_minus if tol_minus is not None else 0.0)
        high = nominal + (tol_plus if tol_plus is not None else 0.0)
    if low is None and high is None:
        raise ctx.error(
            (*path, "name"),
            f"measurement {name!r} has no acceptance limits: "
            "give 'nominal' with 'tol', or 'min' and/or 'max'.",
        )
    if low is not None and high is not None and low > high:
        raise ctx.error(
            (*path, "max" if "max" in m else "tol_minus"),
            f"contradictory limits: lower {low:g} > upper {high:g}.",
        )
    if nominal is not None and (
        (low is not None and nominal < low) or (high is not None and nominal > high)
    ):
        raise ctx.error((*path, "nominal"), f"nominal {nominal:g} lies outside [{low}, {high}].")
    region = ctx.region(m, "region_mm", path)
    ref_region = ctx.region(m, "reference_region_mm", path)
    polygon = ctx.polygon(m, "polygon_mm", path)
    line = ctx.line(m, "line_mm", path)
    if polygon is not None and needs != "region":
        raise ctx.error((*path, "polygon_mm"), f"tool '{tool}' takes no polygon.")
    if polygon is not None and region is not None:
        raise ctx.error((*path, "polygon_mm"), "give either 'region_mm' or 'polygon_mm'.")
    if needs == "line" and line is None:
        raise ctx.error((*path, "line_mm"), f"tool '{tool}' needs 'line_mm' [x0, y0, x1, y1].")
    if needs != "line" and line is not None:
        raise ctx.error(
            (*path, "line_mm"), f"tool '{tool}' takes no line (only 'profile_height' does)."
        )
    if needs == "regions" and (region is None or ref_region is None):
        raise ctx.error(
            (*path, "region_mm" if region is None else "reference_region_mm"),
            f"tool '{tool}' needs both 'region_mm' and 'reference_region_mm'.",
        )
    if needs not in ("region", "regions") and region is not None:
        raise ctx.error((*path, "region_mm"), f"tool '{tool}' takes no region.")
    if needs != "regions" and ref_region is not None:
        raise ctx.error(
            (*path, "reference_region_mm"),
            f"tool '{tool}' takes no reference region (only 'step_height' does).",
        )
    operators = _operators(ctx, m, path, tool)
    return MeasurementSpec(
        name,
        tool,
        unit,
        low,
        high,
        nominal,
        region,
        ref_region,
        polygon_mm=polygon,
        line_mm=line,
        **operators,
    )


def _operators(ctx: _Context, m: dict[str, Any], path: tuple, tool: str) -> dict[str, Any]:
    """The ISO 25178 operator keys of an areal measurement (form, filters, edge zone)."""
    named = [k for k in ("form", "s_filter_um", "l_filter_mm", "robust", "edge_mm") if k in m]
    if not named:
        return {}
    if tool not in AREAL_TOOLS:
        raise ctx.error(
            (*path, named[0]),
            f"tool '{tool}' takes no ISO 25178 operators; '{named[0]}' applies to the areal "
            f"tools ({', '.join(sorted(AREAL_TOOLS))}).",
        )
    form = ctx.string(m, "form", path)
    if form is not None:
        from lumiform.measure.form import parse_form  # SciPy: loaded with the first form

        try:
            parse_form(form)
        except InputError as err:
            raise ctx.error((*path, "form"), str(err)) from None
    ls_um = ctx.number(m, "s_filter_um", path, minimum=0.0)
    lc_mm = ctx.number(m, "l_filter_mm", path, minimum=0.0)
    for key, value in (("s_filter_um", ls_um), ("l_filter_mm", lc_mm)):
        if value is not None and value <= 0:
            raise ctx.error((*path, key), f"must be a cut-off > 0; got {value:g}.")
    if ls_um is not None and lc_mm is not None and ls_um / 1000.0 >= lc_mm:
        raise ctx.error(
            (*path, "s_filter_um"),
            f"λs = {ls_um:g} µm is not below λc = {lc_mm:g} mm; the S-filter must be the "
            "shorter cut-off.",
        )
    robust = m.get("robust", False)
    if not isinstance(robust, bool):
        raise ctx.error((*path, "robust"), f"must be true or false; got {robust!r}.")
    if robust and lc_mm is None:
        raise ctx.error((*path, "robust"), "a robust filter is an L-filter: give 'l_filter_mm'.")
    edge = ctx.number(m, "edge_mm", path, minimum=0.0)
    return {
        "form": form,
        "s_filter_um": ls_um,
        "l_filter_mm": lc_mm,
        "robust": robust,
        "edge_mm": 0.0 if edge is None else edge,
    }


def _rule(ctx: _Context, r: dict[str, Any], index: int) -> DefectRule:
    path: tuple[str | int, ...] = ("defect_rule", index)
    ctx.check_keys(r, _RULE_KEYS, path)
    name = ctx.string(r, "name", path, required=True)
    assert name is not None
    kinds = r.get("kinds", list(DEFECT_KINDS))
    if isinstance(kinds, str):
        kinds = [kinds]
    if not isinstance(kinds, list) or not kinds or any(k not in DEFECT_KINDS for k in kinds):
        raise ctx.error(
            (*path, "kinds"),
            f"must list defect kinds from {', '.join(DEFECT_KINDS)}; got {kinds!r}.",
        )
    t_mm = ctx.number(r, "threshold_mm", path, minimum=0.0)
    t_sigma = ctx.number(r, "threshold_sigma", path, minimum=0.0)
    if t_mm is None and t_sigma is None:
        raise ctx.error(
            (*path, "threshold_mm"),
            "a defect rule needs 'threshold_mm' and/or 'threshold_sigma' (golden model).",
        )
    if (t_mm is not None and t_mm == 0) or (t_sigma is not None and t_sigma == 0):
        raise ctx.error(
            (*path, "threshold_mm" if t_mm == 0 else "threshold_sigma"),
            "must be > 0 (0 would flag every pixel).",
        )
    count = r.get("max_count", 0)
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ctx.error((*path, "max_count"), f"must be an integer >= 0; got {count!r}.")
    min_depth = ctx.number(r, "min_depth_mm", path, minimum=0.0) or 0.0
    if t_mm is not None and 0 < min_depth < t_mm:
        raise ctx.error(
            (*path, "min_depth_mm"),
            f"{min_depth:g} is below threshold_mm "
            f"{t_mm:g}: no region shallower than the threshold is ever found.",
        )
    return DefectRule(
        name=name,
        kinds=tuple(dict.fromkeys(str(k) for k in kinds)),
        threshold_mm=t_mm,
        threshold_sigma=t_sigma,
        min_area_mm2=ctx.number(r, "min_area_mm2", path, minimum=0.0) or 0.0,
        min_depth_mm=min_depth,
        min_volume_mm3=ctx.number(r, "min_volume_mm3", path, minimum=0.0) or 0.0,
        max_count=int(count),
        region_mm=_rule_region(ctx, r, path),
        polygon_mm=ctx.polygon(r, "polygon_mm", path),
        guard_band=_number_or(ctx.number(r, "guard_band", path, minimum=0.0), DEFAULT_GUARD_BAND),
    )


def _number_or(value: float | None, default: float) -> float:
    return default if value is None else value


def _rule_region(ctx: _Context, r: dict[str, Any], path: tuple) -> Any:
    if "region_mm" in r and "polygon_mm" in r:
        raise ctx.error((*path, "polygon_mm"), "give either 'region_mm' or 'polygon_mm'.")
    return ctx.region(r, "region_mm", path)


def _rig(ctx: _Context, data: dict[str, Any]) -> RigSpec | None:
    table = ctx.table(data, "rig")
    if table is None:
        return None
    path: tuple[str | int, ...] = ("rig",)
    ctx.check_keys(table, _RIG_KEYS, path)
    if not table:
        raise ctx.error(
            ("rig", "name"),
            "[rig] is empty: give at least one of modality, name, pixel_size_mm, "
            "resolution_px, or leave the table out.",
        )
    name = ctx.string(table, "name", path)
    modality = ctx.string(table, "modality", path)
    if modality is not None and modality not in MODALITIES:
        raise ctx.error(
            ("rig", "modality"), f"must be one of {', '.join(MODALITIES)}; got {modality!r}."
        )
    size = None
    if "pixel_size_mm" in table:
        value = table["pixel_size_mm"]
        if (
            not isinstance(value, list)
            or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
            or not all(math.isfinite(float(v)) and float(v) > 0 for v in value)
        ):
            raise ctx.error(
                ("rig", "pixel_size_mm"),
                f"must be two numbers > 0 [dx, dy] in mm; got {value!r}.",
            )
        size = (float(value[0]), float(value[1]))
    rtol = ctx.number(table, "pixel_size_rtol", path, minimum=0.0)
    if rtol is not None and size is None:
        raise ctx.error(("rig", "pixel_size_rtol"), "applies only with 'pixel_size_mm'.")
    if rtol is not None and rtol >= 0.5:
        raise ctx.error(
            ("rig", "pixel_size_rtol"),
            f"is a relative tolerance (0.001 = 0.1 %); got {rtol:g}, which accepts any rig.",
        )
    resolution = None
    if "resolution_px" in table:
        value = table["resolution_px"]
        if (
            not isinstance(value, list)
            or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in value)
        ):
            raise ctx.error(
                ("rig", "resolution_px"),
                f"must be two integers >= 1 [width, height] in pixels; got {value!r}.",
            )
        resolution = (int(value[0]), int(value[1]))
    return RigSpec(name, modality, size, 0.001 if rtol is None else rtol, resolution)


def parse_recipe(text: str, /, *, source: str = "<recipe>") -> Recipe:
    r"""Parse and validate a recipe from TOML text.

    Parameters
    ----------
    text : str
        The TOML document (format in the module docstring).
    source : str
        Name used in messages (the file's path).

    Returns
    -------
    Recipe

    Raises
    ------
    InputError
        A TOML syntax error (with the parser's line and column), an unknown
        key, a value of the wrong type or unit, contradictory or missing
        limits, duplicate names, or nothing to judge (no measurement and no
        defect rule); the message names the line and the key.

    Examples
    --------
    >>> text = 'name = "p"\n[[measurement]]\nname = "h"\ntool = "height"\nnominal = 25\n'
    >>> r = parse_recipe(text + "tol = 0.1\n")
    >>> r.measurements[0].lower, r.measurements[0].upper
    (24.9, 25.1)
    >>> parse_recipe(text + "tol = 0.1\ncolour = 3\n")
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: <recipe>, line 7: key 'colour' in [[measurement]] #1: unknown...
    """
    ctx = _Context(text, source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: not valid TOML: {err}. Fix the syntax there.") from None
    ctx.check_keys(data, _TOP_KEYS, ())
    name = ctx.string(data, "name", (), required=True)
    assert name is not None
    description = ctx.string(data, "description", ()) or ""
    reconstruction = ReconstructionSpec()
    rec_table = ctx.table(data, "reconstruction")
    if rec_table is not None:
        from lumiform import integrate, photometric  # registries of the solver names

        ctx.check_keys(rec_table, _RECONSTRUCTION_KEYS, ("reconstruction",))
        method = ctx.string(rec_table, "method", ("reconstruction",)) or "ls"
        integrator = ctx.string(rec_table, "integrator", ("reconstruction",)) or "dct"
        near = rec_table.get("near_light", False)
        for key, value, registry in (
            ("method", method, sorted(photometric.METHODS)),
            ("integrator", integrator, sorted(integrate.METHODS)),
        ):
            if value not in registry:
                raise ctx.error(
                    ("reconstruction", key),
                    f"must be one of {', '.join(registry)}; got {value!r}.",
                )
        if not isinstance(near, bool):
            raise ctx.error(
                ("reconstruction", "near_light"), f"must be true or false; got {near!r}."
            )
        reconstruction = ReconstructionSpec(method, integrator, near)
    level = "plane"
    level_table = ctx.table(data, "level")
    if level_table is not None:
        ctx.check_keys(level_table, _LEVEL_KEYS, ("level",))
        level = ctx.string(level_table, "method", ("level",)) or "plane"
        if level not in _LEVEL_METHODS:
            raise ctx.error(
                ("level", "method"), f"must be one of {', '.join(_LEVEL_METHODS)}; got {level!r}."
            )
    rig = _rig(ctx, data)
    reference = None
    ref_table = ctx.table(data, "reference")
    if ref_table is not None:
        ctx.check_keys(ref_table, _REFERENCE_KEYS, ("reference",))
        heightmap = ctx.string(ref_table, "heightmap", ("reference",))
        model = ctx.string(ref_table, "golden_model", ("reference",))
        cad = ctx.string(ref_table, "cad", ("reference",))
        named = (("heightmap", heightmap), ("golden_model", model), ("cad", cad))
        given = [k for k, v in named if v is not None]
        if len(given) != 1:
            raise ctx.error(
                ("reference", given[1] if len(given) > 1 else "heightmap"),
                "give exactly one of 'heightmap' (a golden height map), 'golden_model' or "
                f"'cad' (an STL or PLY model){'; got ' + ' and '.join(given) if given else ''}.",
            )
        if cad is not None and not cad.lower().endswith(_CAD_SUFFIXES):
            raise ctx.error(
                ("reference", "cad"),
                f"must name an {' or '.join(_CAD_SUFFIXES)} file; got {cad!r}.",
            )
        cad_base = ctx.number(ref_table, "cad_base_mm", ("reference",))
        if cad_base is not None and cad is None:
            raise ctx.error(
                ("reference", "cad_base_mm"), "applies only to a CAD reference (set 'cad')."
            )
        do_align = ref_table.get("align", True)
        if not isinstance(do_align, bool):
            raise ctx.error(("reference", "align"), f"must be true or false; got {do_align!r}.")
        shift = ctx.number(ref_table, "max_shift_mm", ("reference",), minimum=0.0)
        reference = ReferenceSpec(heightmap, model, do_align, shift, cad, cad_base)
    measurements = tuple(
        _measurement(ctx, m, i) for i, m in enumerate(ctx.array(data, "measurement"))
    )
    rules = tuple(_rule(ctx, r, i) for i, r in enumerate(ctx.array(data, "defect_rule")))
    if not measurements and not rules:
        raise ctx.error(
            ("name",),
            "the recipe judges nothing: it has no [[measurement]] and no [[defect_rule]], so "
            "every part — a cracked one too — would PASS. Add at least one of them.",
        )
    names_by_kind = {
        "measurement": [m.name for m in measurements],
        "defect_rule": [r.name for r in rules],
    }
    for kind, names in names_by_kind.items():
        for i, item_name in enumerate(names):
            if item_name in names[:i]:
                raise ctx.error((kind, i, "name"), f"duplicate name {item_name!r}.")
    for i, m in enumerate(measurements):
        if TOOLS[m.tool][1] == "reference" and reference is None:
            raise ctx.error(("measurement", i, "tool"), f"tool '{m.tool}' needs a [reference].")
    if rules and reference is None:
        raise ctx.error(
            ("defect_rule", 0, "name"), "defect rules need a [reference] to compare against."
        )
    for i, r in enumerate(rules):
        if r.threshold_sigma is not None and (reference is None or reference.golden_model is None):
            raise ctx.error(
                ("defect_rule", i, "threshold_sigma"),
                "needs a golden model: set golden_model in [reference] (or use threshold_mm).",
            )
    return Recipe(
        name,
        description,
        level,
        reference,
        reconstruction=reconstruction,
        measurements=measurements,
        defect_rules=rules,
        source=source,
        rig=rig,
    )
