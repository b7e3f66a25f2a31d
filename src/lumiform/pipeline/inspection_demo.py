"""``lumiform demo inspection``: ten simulated parts inspected against a golden model.

What :func:`run_inspection_demo` does, all seeded:

1. **Parts** from the seed's 50 × 50 × 25 mm pyramid, simulated as height
   maps by :mod:`lumiform.sim.defects` (the generator of
   ``benchmarks/inspection.py``): the seed camera's 97 × 72 mm field at half
   its resolution (648 × 483 pixels of 0.15 mm) so the demo runs in seconds;
   height maps are rendered directly, not reconstructed from simulated
   photometric captures (``lumiform demo`` shows that path). Natural
   variation: placement ±1 mm and ±0.5°, height offset ±0.2 mm, tilt
   ±0.002, 3 µm smooth and 2 µm white noise.
2. **Golden model** (:func:`lumiform.inspect.build_golden_model`) from
   :data:`N_GOLDEN` further good parts, the first at the nominal pose.
3. **Inspected parts**: half good, half with random defects (:func:`demo_plan`):
   dents (Ø 1.5–5 mm, 0.08–0.3 mm deep), a crack (4–12 mm long, 0.3–0.5 mm
   wide), a missing corner (2–5 mm), in the order dent, crack, missing
   corner, two dents, dent and crack, repeated.
4. **Inspection** with :data:`DEMO_RECIPE` (one defect rule for every kind,
   ≥ 1 mm² and ≥ 0.05 mm; the height 25 ± 0.1 mm; the recipe's ``[rig]``
   names the grid), a report per part (HTML + PNG figures,
   :func:`lumiform.report.write.write_report`), the result as JSON, and every
   result in the SQLite results store :class:`lumiform.store.ResultStore`.

The output folder is built under a temporary name and renamed into place at
the end (:func:`lumiform.io.atomic_folder`), so an interrupted demo leaves no
half folder; paths in the store and in ``demo.json`` are relative to it.

Unlike the rest of :mod:`lumiform.inspect` this module writes files (through
:mod:`lumiform.io`): it is the demo's driver, as :mod:`lumiform.pipeline` is
the reconstruction's.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table

from lumiform._checks import check_seed
from lumiform.errors import InputError
from lumiform.inspect import build_golden_model, inspect_heightmap, parse_recipe
from lumiform.pipeline._progress import Progress
from lumiform.pipeline._progress import quiet as _quiet
from lumiform.sim.defects import InjectedDefect, Variation, simulate_part_heightmap

__all__ = [
    "DEMO_PIXEL_MM",
    "DEMO_RECIPE",
    "DEMO_SHAPE",
    "N_GOLDEN",
    "DemoPart",
    "InspectionDemo",
    "demo_plan",
    "run_inspection_demo",
    "verdict_table",
]

#: Grid of the simulated parts: the seed camera's field at half its resolution.
DEMO_SHAPE = (483, 648)
DEMO_PIXEL_MM = (0.15, 0.15)
#: Good parts the golden model is built from (not among the inspected ones).
N_GOLDEN = 6
_PART = "pyramid-50"
_PLAN = (("dent",), ("crack",), ("missing",), ("dent", "dent"), ("dent", "crack"))

DEMO_RECIPE = f"""\
name = "pyramid-50 demo"
description = "lumiform demo inspection: the seed's 50 x 50 x 25 mm pyramid, simulated"

[rig]
pixel_size_mm = [{DEMO_PIXEL_MM[0]}, {DEMO_PIXEL_MM[1]}]
resolution_px = [{DEMO_SHAPE[1]}, {DEMO_SHAPE[0]}]

[level]
method = "plane"

[reference]
golden_model = "golden.npz"
max_shift_mm = 5.0

[[measurement]]
name = "height"
tool = "height"
unit = "mm"
nominal = 25.0
tol = 0.1

[[defect_rule]]
name = "defects"
kinds = ["dent", "bump", "crack", "missing"]
threshold_mm = 0.025
threshold_sigma = 5.0
min_area_mm2 = 1.0
min_depth_mm = 0.05
max_count = 0
"""


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _defect(
    rng: np.random.Generator, kind: str, placed: Sequence[InjectedDefect]
) -> InjectedDefect:
    depth = _loguniform(rng, 0.08, 0.3)
    if kind == "missing":
        corner = (float(rng.choice([-1, 1])) * 24.0, float(rng.choice([-1, 1])) * 24.0)
        return InjectedDefect(kind, corner, (_loguniform(rng, 2.0, 5.0),), depth)
    centre = (0.0, 0.0)
    for _try in range(50):
        centre = (float(rng.uniform(-19, 19)), float(rng.uniform(-19, 19)))
        if all(np.hypot(centre[0] - o.centre[0], centre[1] - o.centre[1]) > 12 for o in placed):
            break
    if kind == "crack":
        size = (_loguniform(rng, 4.0, 12.0), float(rng.uniform(0.3, 0.5)))
        return InjectedDefect(kind, centre, size, depth, float(rng.uniform(0, np.pi)))
    return InjectedDefect(kind, centre, (_loguniform(rng, 1.5, 5.0),), depth)


def demo_plan(rng: np.random.Generator, n_parts: int) -> list[list[InjectedDefect]]:
    """The injected defects of each inspected part, in inspection order.

    ``n_parts // 2`` parts are good; the others get the kinds of
    ``(dent), (crack), (missing corner), (dent, dent), (dent, crack)`` in turn,
    with random sizes and places; the order of the parts is shuffled.

    Examples
    --------
    >>> plan = demo_plan(np.random.default_rng(0), 10)
    >>> len(plan), sum(not p for p in plan)
    (10, 5)
    >>> sorted(d.kind for p in plan for d in p)
    ['crack', 'crack', 'dent', 'dent', 'dent', 'dent', 'missing']
    """
    if isinstance(n_parts, bool) or not isinstance(n_parts, int) or n_parts < 1:
        raise InputError(f"the demo needs at least 1 part; got {n_parts!r}.")
    n_bad = n_parts - n_parts // 2
    plan: list[list[InjectedDefect]] = [[] for _ in range(n_parts // 2)]
    for k in range(n_bad):
        defects: list[InjectedDefect] = []
        for kind in _PLAN[k % len(_PLAN)]:
            defects.append(_defect(rng, kind, defects))
        plan.append(defects)
    order = rng.permutation(n_parts)
    return [plan[int(i)] for i in order]


@dataclass(frozen=True)
class DemoPart:
    """One inspected part of the demo.

    Attributes
    ----------
    part_id : str
    injected : tuple of InjectedDefect
        The truth (empty for a good part).
    verdict : str
        ``"PASS"`` / ``"FAIL"``.
    found : tuple of str
        Kinds of the defects the rule counted.
    reasons : tuple of str
        Why it failed.
    height_mm : float or None
        The measured height.
    heightmap, report, result : str
        Paths relative to the output folder.
    """

    part_id: str
    injected: tuple[InjectedDefect, ...]
    verdict: str
    found: tuple[str, ...]
    reasons: tuple[str, ...]
    height_mm: float | None
    heightmap: str
    report: str
    result: str

    @property
    def expected(self) -> str:
        """The verdict the truth calls for: FAIL when a defect was injected."""
        return "FAIL" if self.injected else "PASS"

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready form (the injected defects with their label)."""
        out = asdict(self)
        out["injected"] = [{**asdict(d), "label": d.label()} for d in self.injected]
        out["expected"] = self.expected
        return out


@dataclass(frozen=True)
class InspectionDemo:
    """What :func:`run_inspection_demo` produced.

    Attributes
    ----------
    out : pathlib.Path
        The output folder.
    parts : tuple of DemoPart
    recipe_hash : str
    store : str
        The results database, relative to `out`.
    n_golden : int
    seed : int
    seconds : float
        Wall time of the whole demo.
    """

    out: Path
    parts: tuple[DemoPart, ...]
    recipe_hash: str
    store: str
    n_golden: int
    seed: int
    seconds: float

    @property
    def correct(self) -> int:
        """Parts whose verdict is the one the truth calls for."""
        return sum(p.verdict == p.expected for p in self.parts)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready form."""
        return {
            "out": str(self.out),
            "recipe_hash": self.recipe_hash,
            "store": self.store,
            "n_golden": self.n_golden,
            "seed": self.seed,
            "seconds": round(self.seconds, 3),
            "correct": self.correct,
            "parts": [p.to_dict() for p in self.parts],
        }


def run_inspection_demo(
    out: str | Path,
    *,
    n_parts: int = 10,
    seed: int = 0,
    overwrite: bool = True,
    progress: Progress = _quiet,
) -> InspectionDemo:
    """Simulate, inspect and report `n_parts` parts; write everything to `out`.

    Parameters
    ----------
    out : str or pathlib.Path
        Output folder: ``recipe.toml``, ``golden.npz``, ``results.sqlite``,
        ``demo.json``, ``parts/part-NN.tiff``, ``results/part-NN.json`` and
        ``reports/part-NN.html`` (with ``part-NN_figures/``).
    n_parts : int, keyword-only
        Inspected parts (>= 1), half of them good.
    seed : int, keyword-only
        Seed of every random choice (defects, variation, noise).
    overwrite : bool, keyword-only
        Replace an existing `out` (default True, as ``lumiform demo``) — only
        the output of an earlier demo (with ``demo.json``) or an empty folder.
    progress : callable, keyword-only, optional
        Called with a short message before each stage.

    Returns
    -------
    InspectionDemo

    Raises
    ------
    InputError
        `n_parts` < 1, `out` exists and `overwrite` is False or it is not an
        earlier demo's folder, or it cannot be written (nothing is left behind).
    """
    from lumiform import io as lio
    from lumiform import store as lstore
    from lumiform.report.write import write_report

    target = Path(out)
    if overwrite and target.exists() and not (target / "demo.json").is_file():
        if not target.is_dir() or any(target.iterdir()):
            raise InputError(
                f"{target} exists and is not the output of an earlier `lumiform demo "
                "inspection` (it has no demo.json); it is not replaced. Choose another --out "
                "or remove it."
            )
    t0 = time.perf_counter()
    rng = np.random.default_rng(check_seed(seed))
    plan = demo_plan(rng, n_parts)
    recipe = parse_recipe(DEMO_RECIPE, source="recipe.toml")
    variation = Variation()

    def simulate(defects: Sequence[InjectedDefect], nominal: bool = False):
        return simulate_part_heightmap(
            rng,
            defects,
            part=_PART,
            shape=DEMO_SHAPE,
            pixel_size_mm=DEMO_PIXEL_MM,
            variation=variation,
            nominal=nominal,
        )

    rig = {
        "modality": "simulated height map",
        "camera": {
            "model": "simulated (the seed camera's field at half resolution)",
            "resolution_px": [DEMO_SHAPE[1], DEMO_SHAPE[0]],
            "pixel_size_mm": list(DEMO_PIXEL_MM),
        },
        "simulation": {
            "part": _PART,
            "generator": "lumiform.sim.defects.simulate_part_heightmap",
            "variation": asdict(variation),
            "seed": seed,
        },
    }
    progress(f"building the golden model from {N_GOLDEN} good parts")
    model = build_golden_model([simulate([], nominal=(k == 0)) for k in range(N_GOLDEN)])
    width = max(2, len(str(n_parts)))
    parts: list[DemoPart] = []
    rows: list[tuple[Any, dict[str, Any]]] = []
    with lio.atomic_folder(target, overwrite=overwrite) as tmp:
        lio.atomic_write_bytes(tmp / "recipe.toml", DEMO_RECIPE.encode("utf-8"))
        lstore.write_golden_model(tmp / "golden.npz", model)
        for number, defects in enumerate(plan, start=1):
            part_id = f"part-{number:0{width}d}"
            progress(f"inspecting {part_id} of {n_parts}")
            hm = simulate(defects)
            hm = hm.with_z(hm.z_mm, source=f"parts/{part_id}.tiff", part_id=part_id)
            result = inspect_heightmap(hm, recipe, reference=model)
            paths = {
                "heightmap": f"parts/{part_id}.tiff",
                "report": f"reports/{part_id}.html",
                "result": f"results/{part_id}.json",
            }
            lio.write_heightmap_tiff(tmp / paths["heightmap"], hm)
            lstore.write_result(tmp / paths["result"], result)
            write_report(
                tmp / paths["report"],
                result,
                heightmap=hm,
                recipe=recipe,
                rig=rig,
                title=f"{part_id}: {result.verdict} — {recipe.name}",
            )
            height = result.measurements.get("height")
            rule = recipe.defect_rules[0]
            found = tuple(
                d.kind
                for d in result.defects
                if d.kind in rule.kinds
                and d.area_mm2 >= rule.min_area_mm2
                and d.max_depth_mm >= rule.min_depth_mm
            )
            parts.append(
                DemoPart(
                    part_id=part_id,
                    injected=tuple(defects),
                    verdict=result.verdict,
                    found=found,
                    reasons=tuple(result.reasons),
                    height_mm=None if height is None else float(height),
                    **paths,
                )
            )
            rows.append(
                (
                    result,
                    {
                        "part_id": part_id,
                        "scan_path": paths["heightmap"],
                        "report_path": paths["report"],
                    },
                )
            )
        progress("recording the results in results.sqlite")
        with lstore.ResultStore(tmp / "results.sqlite") as store:
            store.add_many(rows)
        demo = InspectionDemo(
            out=target,
            parts=tuple(parts),
            recipe_hash=recipe.content_hash,
            store="results.sqlite",
            n_golden=N_GOLDEN,
            seed=seed,
            seconds=time.perf_counter() - t0,
        )
        text = json.dumps(demo.to_dict(), indent=2, ensure_ascii=False, allow_nan=False)
        lio.atomic_write_bytes(tmp / "demo.json", (text + "\n").encode("utf-8"))
    return demo


def verdict_table(demo: InspectionDemo) -> Table:
    """The verdict of every part beside the injected truth, as a rich table.

    Each part's report is ``reports/<part>.html`` in the output folder.
    """
    view = Table(
        title=f"lumiform demo inspection — {len(demo.parts)} parts against a golden model of "
        f"{demo.n_golden} (seed {demo.seed})"
    )
    view.add_column("Part")
    view.add_column("Verdict")
    view.add_column("Injected defects")
    view.add_column("Found (counted by the rule)")
    view.add_column("Height (mm)", justify="right")
    for p in demo.parts:
        colour = "green" if p.verdict == "PASS" else "red"
        mark = "" if p.verdict == p.expected else " [bold yellow](unexpected)[/]"
        injected = "; ".join(d.label() for d in p.injected) or "good"
        found = ", ".join(p.found) or "—"
        height = "—" if p.height_mm is None else f"{p.height_mm:.4f}"
        view.add_row(p.part_id, f"[bold {colour}]{p.verdict}[/]{mark}", injected, found, height)
    return view
