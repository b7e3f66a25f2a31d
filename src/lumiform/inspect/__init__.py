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

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
