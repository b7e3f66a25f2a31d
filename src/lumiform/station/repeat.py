"""Repeatability of a station: one part measured again and again (gauge R&R, repeatability).

What a metrology engineer asks before trusting a station: how much does a
measurement scatter when nothing but the measurement changes? ``lumiform run
--repeat 25 --part-id P`` measures one part 25 times (put back in its fixture
each time); :func:`repeatability_study` gives per measurement the mean, the
standard deviation σ (the equipment variation, EV) and the repeatability as a
percentage of the tolerance, ``%EV = 6σ / (USL − LSL) · 100`` (the 6σ spread
of the AIAG MSA manual, 4th edition, 2010). The manual's guideline is applied
to the verdict: below 10 % acceptable, 10–30 % marginal, above 30 % not
acceptable. With one part and one operator this is the repeatability part of a
gauge R&R study; reproducibility (operators, fixtures) needs more studies.

Every measurement is stored (``run_kind = "repeatability"``, one ``run_id``):
:func:`study_from_rows` rebuilds the study from the store, which is what
``lumiform results summary`` prints.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform.inspect import Recipe

__all__ = [
    "RepeatabilityRow",
    "RepeatabilityStudy",
    "repeatability_sigmas",
    "repeatability_study",
    "studies_in",
    "study_from_rows",
]


@dataclass(frozen=True)
class RepeatabilityRow:
    """One measurement of a repeatability study.

    Attributes
    ----------
    name, unit : str
    n : int
        Repeats that measured it.
    mean, sigma : float or None
        Mean and sample standard deviation (σ, the equipment variation).
    tolerance : float or None
        ``upper − lower`` of the recipe (None: one-sided or no limits).
    percent_of_tolerance : float or None
        ``6σ / tolerance · 100``.
    verdict : str
        ``"acceptable"`` (< 10 %), ``"marginal"`` (10–30 %), ``"not acceptable"``
        (> 30 %) or ``"no tolerance"``.
    """

    name: str
    unit: str
    n: int
    mean: float | None
    sigma: float | None
    tolerance: float | None
    percent_of_tolerance: float | None
    verdict: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class RepeatabilityStudy:
    """The outcome of ``lumiform run --repeat N --part-id P``."""

    run_id: str
    part_id: str
    repeats: int
    requested: int
    recipe_hash: str
    rows: tuple[RepeatabilityRow, ...]

    @property
    def interrupted(self) -> bool:
        """Fewer repeats than asked."""
        return self.repeats < self.requested

    def sigmas(self) -> dict[str, float]:
        """σ per measurement (what ``lumiform teach --repeatability`` floors tolerances by)."""
        return {r.name: r.sigma for r in self.rows if r.sigma is not None}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "run_id": self.run_id,
            "part_id": self.part_id,
            "repeats": self.repeats,
            "requested": self.requested,
            "recipe_hash": self.recipe_hash,
            "rows": [r.to_dict() for r in self.rows],
        }


def _verdict(pct: float | None) -> str:
    if pct is None:
        return "no tolerance"
    if pct < 10.0:
        return "acceptable"
    return "marginal" if pct <= 30.0 else "not acceptable"


def repeatability_study(
    measurements: Sequence[Mapping[str, float | None]],
    recipe: Recipe,
    /,
    *,
    run_id: str = "",
    part_id: str = "",
    requested: int | None = None,
) -> RepeatabilityStudy:
    r"""Mean, σ and %EV of tolerance per measurement of `recipe` over repeated measurements.

    Examples
    --------
    >>> from lumiform.inspect import parse_recipe
    >>> r = parse_recipe('name = "p"\n[[measurement]]\nname = "h"\ntool = "height"\n'
    ...                  'nominal = 25\ntol = 0.1\n')
    >>> s = repeatability_study([{"h": 25.0}, {"h": 25.002}, {"h": 24.998}], r)
    >>> row = s.rows[0]
    >>> round(row.sigma, 4), round(row.percent_of_tolerance, 1), row.verdict
    (0.002, 6.0, 'acceptable')
    """
    limits = {m.name: (m.lower, m.upper, m.unit) for m in recipe.measurements}
    return _study(measurements, limits, recipe.content_hash, run_id, part_id, requested)


def _study(
    measurements: Sequence[Mapping[str, float | None]],
    limits: Mapping[str, tuple[float | None, float | None, str]],
    recipe_hash: str,
    run_id: str,
    part_id: str,
    requested: int | None,
) -> RepeatabilityStudy:
    rows = []
    for name, (lower, upper, unit) in limits.items():
        values = np.array([float(v) for m in measurements if (v := m.get(name)) is not None])
        n = int(values.size)
        mean = float(values.mean()) if n else None
        sigma = float(values.std(ddof=1)) if n >= 2 else None
        tol = None if lower is None or upper is None else float(upper - lower)
        pct = None if (sigma is None or not tol) else 600.0 * sigma / tol
        if pct is not None and not math.isfinite(pct):
            pct = None
        rows.append(RepeatabilityRow(name, unit, n, mean, sigma, tol, pct, _verdict(pct)))
    return RepeatabilityStudy(
        run_id=run_id,
        part_id=part_id,
        repeats=len(measurements),
        requested=len(measurements) if requested is None else int(requested),
        recipe_hash=recipe_hash,
        rows=tuple(rows),
    )


def study_from_rows(rows: Sequence[Any], /) -> RepeatabilityStudy:
    """Rebuild a study from the stored rows of one repeatability run (one run id).

    The limits are the ones each stored result was judged with.
    """
    if not rows:
        raise ValueError("a repeatability study needs at least one stored row")
    results = [r.result for r in rows]
    limits: dict[str, tuple[float | None, float | None, str]] = {}
    for j in results[0].judgements:
        if j.kind == "measurement":
            limits[j.name] = (j.lower, j.upper, j.unit)
    return _study(
        [dict(r.measurements) for r in results],
        limits,
        rows[0].recipe_hash,
        str(rows[0].run_id or ""),
        str(rows[0].part_id),
        None,
    )


def studies_in(rows: Sequence[Any], /) -> list[RepeatabilityStudy]:
    """Every repeatability run among stored rows, in the order they were made."""
    runs: dict[str, list[Any]] = {}
    for r in rows:
        if r.run_kind == "repeatability" and r.run_id:
            runs.setdefault(r.run_id, []).append(r)
    return [study_from_rows(group) for group in runs.values()]


def repeatability_sigmas(store: Any, /, *, rig_name: str | None = None) -> dict[str, float]:
    """σ per measurement name of the latest repeatability run in a store (for ``teach``).

    Uses the stored measurements only (no recipe needed): σ of each value.
    """
    rows = [r for r in store.query() if r.run_kind == "repeatability"]
    if rig_name is not None:
        rows = [r for r in rows if r.rig_name == rig_name]
    if not rows:
        return {}
    last = rows[-1].run_id
    values: dict[str, list[float]] = {}
    for r in rows:
        if r.run_id != last:
            continue
        for name, v in r.result.measurements.items():
            if v is not None:
                values.setdefault(name, []).append(float(v))
    return {k: float(np.std(v, ddof=1)) for k, v in values.items() if len(v) >= 2}
