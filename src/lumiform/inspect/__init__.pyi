"""Names of :mod:`lumiform.inspect`, loaded on first use (lazy_loader reads this stub)."""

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
