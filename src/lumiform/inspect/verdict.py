"""Verdicts: measurements and defect rules judged PASS/FAIL with a reason.

:func:`take_measurements` evaluates a recipe's measurement tools on a leveled
height map, :func:`judge` compares values and defects with the recipe, and
:func:`rejudge` applies a *new* recipe to a stored result without the height map:
measurement values and detected defects are reused, so tolerances, size limits,
counts, kinds and regions may change. A rule whose detection threshold differs
from every stored one cannot be re-judged from the result (the regions depend on
the threshold): :func:`rejudge` then raises, and the height map must be
inspected again (no re-capture needed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import Field, Strict, model_validator

from lumiform._grid import inside_polygon
from lumiform._schema import (
    FileModel,
    NonNegative,
    NonNegativeWhole,
    Number,
    Positive,
    Text,
    validate_file,
)
from lumiform.errors import InputError
from lumiform.inspect.defects import DEFECT_KINDS, Defect
from lumiform.inspect.recipe import AREAL_TOOLS, TOOLS, DefectRule, MeasurementSpec, Recipe
from lumiform.types import HeightMap

if TYPE_CHECKING:  # the comparison and the measurement tools load with their first use
    from lumiform.inspect.compare import Comparison

__all__ = [
    "RESULT_FORMAT",
    "InspectionResult",
    "Judgement",
    "counts_defect",
    "judge",
    "rejudge",
    "take_measurements",
]

RESULT_FORMAT = "lumiform.inspection/1"


@dataclass(frozen=True)
class Judgement:
    """PASS/FAIL of one measurement or defect rule.

    Attributes
    ----------
    name : str
    kind : str
        ``"measurement"`` or ``"defect_rule"``.
    passed : bool
    reason : str
    value : float or None
        The measured value (a count of defects for a rule).
    lower, upper : float or None
        Acceptance limits (``upper`` is the allowed count for a rule).
    unit : str
    """

    name: str
    kind: str
    passed: bool
    reason: str
    value: float | None
    lower: float | None
    upper: float | None
    unit: str

    @property
    def verdict(self) -> str:
        """``"PASS"`` or ``"FAIL"``."""
        return "PASS" if self.passed else "FAIL"

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary with ``verdict``."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["verdict"] = self.verdict
        return out


@dataclass(frozen=True)
class InspectionResult:
    """Outcome of one inspection (JSON via :meth:`to_dict`).

    Attributes
    ----------
    verdict : str
        ``"PASS"`` when every judgement passed, else ``"FAIL"``.
    recipe_name, recipe_hash : str
    judgements : tuple of Judgement
    measurements : mapping of str to float or None
        Raw values by measurement name (None: could not be measured).
    defects : tuple of Defect
        Every region found by any rule's thresholds (each carries them).
    detections : tuple of (float or None, float or None)
        The ``(threshold_mm, threshold_sigma)`` pairs that were searched.
    alignment : mapping or None
    meta : mapping
        Provenance (source height map, shape, pixel size).
    comparison : Comparison or None
        The deviation map etc. in memory (not serialised).
    """

    verdict: str
    recipe_name: str
    recipe_hash: str
    judgements: tuple[Judgement, ...]
    measurements: Mapping[str, float | None]
    defects: tuple[Defect, ...]
    detections: tuple[tuple[float | None, float | None], ...] = ()
    alignment: Mapping[str, Any] | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    comparison: Comparison | None = field(default=None, compare=False, repr=False)

    @property
    def passed(self) -> bool:
        """True for PASS."""
        return self.verdict == "PASS"

    @property
    def exit_code(self) -> int:
        """0 for PASS, 1 for FAIL (the command line's exit status)."""
        return 0 if self.passed else 1

    @property
    def reasons(self) -> list[str]:
        """The reasons of every failed judgement."""
        return [f"{j.name}: {j.reason}" for j in self.judgements if not j.passed]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (``format`` = :data:`RESULT_FORMAT`)."""
        return {
            "format": RESULT_FORMAT,
            "verdict": self.verdict,
            "recipe": {"name": self.recipe_name, "hash": self.recipe_hash},
            "judgements": [j.to_dict() for j in self.judgements],
            "measurements": dict(self.measurements),
            "defects": [d.to_dict() for d in self.defects],
            "detections": [list(d) for d in self.detections],
            "alignment": None if self.alignment is None else dict(self.alignment),
            "meta": dict(self.meta),
        }

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], /, *, source: str = "the inspection result"
    ) -> InspectionResult:
        """Inverse of :meth:`to_dict`, validated (:class:`_ResultFile`).

        Raises
        ------
        InputError
            Not a lumiform result (``format``), or a key missing, unknown or of
            the wrong type or range (a verdict other than PASS/FAIL, or one that
            contradicts the judgements); the message names `source` and the key.
        """
        if not isinstance(data, Mapping) or data.get("format") != RESULT_FORMAT:
            got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise InputError(
                f"{source} is not a lumiform inspection result: format {got!r}, "
                f"expected {RESULT_FORMAT!r}."
            )
        f = validate_file(_ResultFile, data, source=source)
        return cls(
            verdict=f.verdict,
            recipe_name=f.recipe.name,
            recipe_hash=f.recipe.hash,
            judgements=tuple(Judgement(**j.model_dump(exclude={"verdict"})) for j in f.judgements),
            measurements=dict(f.measurements),
            defects=tuple(Defect(**d.model_dump()) for d in f.defects),
            detections=tuple(f.detections),
            alignment=f.alignment,
            meta=dict(f.meta),
        )


class _JudgementEntry(FileModel):
    name: Text
    kind: Literal["measurement", "defect_rule"]
    passed: Annotated[bool, Strict()]
    reason: str
    value: Number | None
    lower: Number | None
    upper: Number | None
    unit: str
    verdict: Literal["PASS", "FAIL"] | None = None

    @model_validator(mode="after")
    def _verdict_matches(self) -> _JudgementEntry:
        if self.verdict is not None and (self.verdict == "PASS") != self.passed:
            raise ValueError(
                f"judgement {self.name!r} says verdict = {self.verdict!r} but passed = "
                f"{str(self.passed).lower()}"
            )
        return self


class _DefectEntry(FileModel):
    kind: Literal[DEFECT_KINDS]  # type: ignore[valid-type]
    area_mm2: NonNegative
    max_depth_mm: NonNegative
    volume_mm3: NonNegative
    peak_deviation_mm: Number
    centroid_mm: tuple[Number, Number]
    bbox_mm: tuple[Number, Number, Number, Number]
    length_mm: NonNegative
    width_mm: NonNegative
    n_pixels: NonNegativeWhole
    max_score: NonNegative | None = None
    threshold_mm: Positive | None = None
    threshold_sigma: Positive | None = None
    depth_mm: NonNegative | None = None
    depth_sigma_mm: NonNegative | None = None
    area_sigma_mm2: NonNegative | None = None


class _RecipeEntry(FileModel):
    name: str
    hash: Text


class _ResultFile(FileModel):
    """A result as :meth:`InspectionResult.to_dict` writes it (JSON; NaN written as null)."""

    format: Literal["lumiform.inspection/1"]
    verdict: Literal["PASS", "FAIL"]
    recipe: _RecipeEntry
    judgements: list[_JudgementEntry]
    measurements: dict[str, Number | None]
    defects: list[_DefectEntry]
    detections: list[tuple[Positive | None, Positive | None]] = Field(default_factory=list)
    alignment: dict[str, Any] | None = None
    meta: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _verdict_of_the_judgements(self) -> _ResultFile:
        unmeasured = [
            j.name
            for j in self.judgements
            if j.kind == "measurement" and j.name not in self.measurements
        ]
        if unmeasured:
            raise ValueError(
                f"judgement {unmeasured[0]!r} has no value in `measurements` "
                "(a measurement judged but not recorded)"
            )
        failed = [j.name for j in self.judgements if not j.passed]
        if (self.verdict == "PASS") != (not failed):
            raise ValueError(
                f"verdict = {self.verdict!r} contradicts the judgements "
                f"({'failed: ' + ', '.join(failed) if failed else 'all passed'})"
            )
        return self


def _polygon_crop(hm: HeightMap, polygon: Sequence[tuple[float, float]]) -> HeightMap:
    """The map cropped to the polygon's bounding box, NaN outside the polygon."""
    from lumiform.measure import crop

    xs = [p[0] for p in polygon]
    ys = [p[1] for p in polygon]
    box = crop(hm, x_mm=(min(xs), max(xs)), y_mm=(min(ys), max(ys)))
    x, y = box.coordinates_mm()  # centred on the box: back to the map's coordinates
    cx, cy = box.meta["crop"]["centre_mm"]
    inside = inside_polygon(x + cx, y + cy, polygon)
    return box.with_z(np.where(inside, box.z_mm, np.nan))


def _region_mask(hm: HeightMap, region: tuple[float, float, float, float]) -> np.ndarray:
    x, y = hm.coordinates_mm()
    x0, y0, x1, y1 = region
    return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)


def _finite(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _measure_one(
    spec: MeasurementSpec,
    hm: HeightMap,
    comparison: Comparison | None,
    cache: dict[str, Any] | None = None,
) -> float:
    from lumiform.measure import (
        areal_parameters,
        areal_step_height,
        crop,
        flatness,
        line_profile,
        part_dimensions,
        scale_limited,
        volume,
    )

    tool = spec.tool
    if tool in ("width", "length", "height"):
        # one part_dimensions per map for all three tools (it costs about 1.5 s at 1296 × 966)
        cache = {} if cache is None else cache
        if "dims" not in cache:
            cache["dims"] = part_dimensions(hm)
        return float(getattr(cache["dims"], f"{tool}_mm"))
    region_hm = hm
    if spec.region_mm is not None and spec.tool != "step_height":
        x0, y0, x1, y1 = spec.region_mm
        region_hm = crop(hm, x_mm=(x0, x1), y_mm=(y0, y1))
    if spec.polygon_mm is not None:
        region_hm = _polygon_crop(hm, spec.polygon_mm)
    if tool == "profile_height":
        assert spec.line_mm is not None  # the recipe requires it
        x0, y0, x1, y1 = spec.line_mm
        z = line_profile(hm, (x0, y0), (x1, y1)).z_mm
        z = z[np.isfinite(z)]
        if z.size < 2:
            raise InputError(f"measurement {spec.name!r}: no valid height along its line.")
        return float(z.max() - z.min())
    if tool == "flatness":
        return float(flatness(region_hm).flatness_mm)
    if tool in AREAL_TOOLS:
        if spec.has_operators:
            # the measurement's own ISO 25178 operators on its region; without a form the
            # map is taken as the recipe's [level] left it
            region_hm, _ = scale_limited(
                region_hm,
                form=spec.form or "none",
                ls_mm=None if spec.s_filter_um is None else spec.s_filter_um / 1000.0,
                lc_mm=spec.l_filter_mm,
                robust=spec.robust,
                edge_mm=spec.edge_mm,
            )
        par = areal_parameters(region_hm)
        for symbol, value, _unit in par.as_rows():
            if symbol == tool:
                return float(value)
        raise InputError(f"areal parameter {tool!r} is not computed by areal_parameters.")
    if tool in ("volume_above", "volume_below"):
        vol = volume(hm)
        return float(vol.volume_above_mm3 if tool == "volume_above" else vol.volume_below_mm3)
    if tool == "step_height":
        assert spec.region_mm is not None and spec.reference_region_mm is not None  # recipe
        step = areal_step_height(
            hm,
            reference=_region_mask(hm, spec.reference_region_mm),
            target=_region_mask(hm, spec.region_mm),
        )
        return float(step.height_mm)
    if comparison is None:
        raise InputError(f"measurement {spec.name!r} (tool '{tool}') needs a reference.")
    dev = np.asarray(comparison.deviation.z_mm)
    dev = dev[np.isfinite(dev)]
    if dev.size == 0:
        return math.nan
    if tool == "max_deviation":
        return float(dev.max())
    if tool == "min_deviation":
        return float(dev.min())
    return float(np.sqrt(np.mean(dev**2)))  # rms_deviation


def take_measurements(
    heightmap: HeightMap, recipe: Recipe, /, *, comparison: Comparison | None = None
) -> dict[str, float | None]:
    """Evaluate every measurement of `recipe` on a (leveled) height map.

    A tool that cannot measure this map (no part found, too few pixels) gives
    None, judged FAIL with the tool's message as the reason.
    """
    values: dict[str, float | None] = {}
    cache: dict[str, Any] = {}
    for spec in recipe.measurements:
        try:
            values[spec.name] = _finite(_measure_one(spec, heightmap, comparison, cache))
        except InputError:
            values[spec.name] = None
    return values


def _judge_measurement(spec: MeasurementSpec, value: float | None) -> Judgement:
    unit = TOOLS[spec.tool][0]
    lo, hi = spec.lower, spec.upper
    limits = f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
    if value is None:
        passed, reason = False, f"could not be measured (tool '{spec.tool}')"
    elif lo is not None and value < lo:
        passed, reason = False, f"{value:.6g} {unit} below the lower limit {lo:g} {unit}"
    elif hi is not None and value > hi:
        passed, reason = False, f"{value:.6g} {unit} above the upper limit {hi:g} {unit}"
    else:
        passed, reason = True, f"{value:.6g} {unit} within {limits} {unit}"
    return Judgement(spec.name, "measurement", passed, reason, value, lo, hi, unit)


def counts_defect(rule: DefectRule, defect: Defect, /) -> bool:
    """Whether `rule` counts `defect`.

    It does when the defect was found with the rule's thresholds, is of its
    kinds, lies in its region (by the centroid) and has at least its minimum
    area, depth and volume.
    """
    return _matches(rule, defect)


def _matches(rule: DefectRule, d: Defect) -> bool:
    if d.threshold_mm != rule.threshold_mm or d.threshold_sigma != rule.threshold_sigma:
        return False
    if d.kind not in rule.kinds:
        return False
    if rule.region_mm is not None:
        x0, y0, x1, y1 = rule.region_mm
        cx, cy = d.centroid_mm
        if not (x0 <= cx <= x1 and y0 <= cy <= y1):
            return False
    if rule.polygon_mm is not None:
        cx, cy = d.centroid_mm
        if not inside_polygon(np.array(cx), np.array(cy), rule.polygon_mm):
            return False
    # the guard band (ISO 14253-1): a defect counts unless its measurement shows it
    # smaller than the limits by more than `guard_band` standard uncertainties
    k = rule.guard_band
    depth = d.max_depth_mm if d.depth_mm is None else d.depth_mm
    return (
        d.area_mm2 + k * (d.area_sigma_mm2 or 0.0) >= rule.min_area_mm2
        and depth + k * (d.depth_sigma_mm or 0.0) >= rule.min_depth_mm
        and d.volume_mm3 >= rule.min_volume_mm3
    )


def _judge_rule(rule: DefectRule, defects: Sequence[Defect]) -> Judgement:
    hits = [d for d in defects if _matches(rule, d)]
    if len(hits) > rule.max_count:
        worst = max(hits, key=lambda d: d.volume_mm3)
        cx, cy = worst.centroid_mm
        reason = (
            f"{len(hits)} defect(s) beyond the rule (allowed {rule.max_count}); largest: "
            f"{worst.kind} at ({cx:.2f}, {cy:.2f}) mm, area {worst.area_mm2:.3g} mm², "
            f"depth {worst.max_depth_mm:.3g} mm, volume {worst.volume_mm3:.3g} mm³"
        )
        passed = False
    else:
        reason = f"{len(hits)} defect(s) (allowed {rule.max_count})"
        passed = True
    return Judgement(
        rule.name,
        "defect_rule",
        passed,
        reason,
        float(len(hits)),
        None,
        float(rule.max_count),
        "count",
    )


def judge(
    recipe: Recipe,
    measurements: Mapping[str, float | None],
    defects: Sequence[Defect],
    /,
) -> tuple[str, tuple[Judgement, ...]]:
    """Judge measurement values and defects against `recipe`.

    Returns
    -------
    verdict : str
        ``"PASS"`` if every judgement passed.
    judgements : tuple of Judgement
        Measurements first, then defect rules, in recipe order.

    Raises
    ------
    InputError
        A measurement of the recipe has no value in `measurements`.
    """
    out: list[Judgement] = []
    for spec in recipe.measurements:
        if spec.name not in measurements:
            raise InputError(
                f"measurement {spec.name!r} of recipe {recipe.name!r} is not in the result; "
                "inspect the stored height map again with this recipe."
            )
        out.append(_judge_measurement(spec, measurements[spec.name]))
    out.extend(_judge_rule(rule, defects) for rule in recipe.defect_rules)
    verdict = "PASS" if all(j.passed for j in out) else "FAIL"
    return verdict, tuple(out)


def rejudge(result: InspectionResult | Mapping[str, Any], recipe: Recipe, /) -> InspectionResult:
    """Judge a stored result again with a new recipe, without re-capturing.

    Parameters
    ----------
    result : InspectionResult or mapping
        A result or its :meth:`InspectionResult.to_dict` form (as read from JSON).
    recipe : Recipe
        The new recipe; its measurements must have been taken and its rules'
        detection thresholds must have been searched.

    Returns
    -------
    InspectionResult
        With the new recipe's name, hash and judgements; ``meta["rejudged_from"]``
        holds the old recipe hash.

    Raises
    ------
    InputError
        A measurement or a detection threshold of `recipe` is not in `result`.
    """
    old = result if isinstance(result, InspectionResult) else InspectionResult.from_dict(result)
    searched = set(old.detections)
    for rule in recipe.defect_rules:
        if (rule.threshold_mm, rule.threshold_sigma) not in searched:
            raise InputError(
                f"defect rule {rule.name!r} uses threshold_mm={rule.threshold_mm}, "
                f"threshold_sigma={rule.threshold_sigma}, which the stored result did not "
                "search; inspect the stored height map again with this recipe."
            )
    verdict, judgements = judge(recipe, old.measurements, old.defects)
    return InspectionResult(
        verdict=verdict,
        recipe_name=recipe.name,
        recipe_hash=recipe.content_hash,
        judgements=judgements,
        measurements=old.measurements,
        defects=old.defects,
        detections=old.detections,
        alignment=old.alignment,
        meta={**old.meta, "rejudged_from": old.recipe_hash},
    )
