"""Inspection: recipes, golden-sample comparison, defect detection and verdicts.

One call inspects a height map against a recipe::

    from lumiform.store import read_recipe, reference_for
    recipe = read_recipe("part.toml")
    reference = reference_for(recipe, hm)         # golden map / model / CAD render, or None
    result = lf.inspect.inspect_heightmap(hm, recipe, reference=reference)
    result.verdict, result.exit_code, result.to_dict()

Pure judgement on arrays and records: recipe, compare, defects, verdict,
capability, CAD reference. Nothing here reads or writes a file:
:mod:`lumiform.store` reads recipes and references and keeps results,
:mod:`lumiform.report` writes reports.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
    from . import (
        cad,
        capability,
        defects,
        inspection,
        recipe,
        recipe_parse,
        rig_check,
        verdict,
    )
    from .compare import (
        Alignment,
        Comparison,
        GoldenModel,
        align,
        apply_alignment,
        build_golden_model,
        compare,
    )
    from .defects import (
        DEFECT_KINDS,
        Defect,
        find_defects,
    )
    from .inspection import (
        inspect_heightmap,
    )
    from .recipe import (
        MODALITIES,
        TOOLS,
        DefectRule,
        MeasurementSpec,
        Recipe,
        ReferenceSpec,
        RigSpec,
    )
    from .recipe_parse import (
        parse_recipe,
    )
    from .rig_check import (
        check_rig,
    )
    from .verdict import (
        RESULT_FORMAT,
        InspectionResult,
        Judgement,
        judge,
        rejudge,
        take_measurements,
    )

__all__ = [
    "DEFECT_KINDS",
    "MODALITIES",
    "RESULT_FORMAT",
    "TOOLS",
    "Alignment",
    "Comparison",
    "Defect",
    "DefectRule",
    "GoldenModel",
    "InspectionResult",
    "Judgement",
    "MeasurementSpec",
    "Recipe",
    "ReferenceSpec",
    "RigSpec",
    "align",
    "apply_alignment",
    "build_golden_model",
    "cad",
    "capability",
    "check_rig",
    "compare",
    "defects",
    "find_defects",
    "inspect_heightmap",
    "inspection",
    "judge",
    "parse_recipe",
    "recipe",
    "recipe_parse",
    "rejudge",
    "rig_check",
    "take_measurements",
    "verdict",
]

__getattr__, __dir__ = attach(__name__, __file__)
