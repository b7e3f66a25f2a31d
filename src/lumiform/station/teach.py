"""Teaching a part: good parts in, a golden model and a starter recipe out.

:func:`teach` reconstructs the good parts given (scan folders, with the
calibrations they carry, or height maps), levels them, builds the golden
model (:func:`lumiform.inspect.build_golden_model`: per-pixel mean and
spread of the parts aligned to the first) and writes it beside the recipe
under a name that carries the first 16 hex digits of its SHA-256
(``part.golden-3f9a2c1b0e4d5a6f.npz``): the recipe names that file, so the
recipe's content hash covers the model's content, and ``recipe check`` and
``run`` refuse a model whose bytes no longer match its name.

The starter recipe proposes, from the good parts:

* the part's dimensions (width, length, height, volume above the base) and
  the roughness ``Sq`` of the named region ``part`` (the footprint's bounding
  box, 1 mm larger), each with the mean as nominal and ± ``sigma``·σ as the
  tolerance, floored by the rig's repeatability (σ of a ``lumiform run
  --repeat`` study, when given) and by a resolution floor (two pixels for
  lengths, 0.05 mm for the height, 0.5 % for the volume, 2 µm for Sq);
* one defect rule over the region ``part``: any deviation beyond ``sigma``
  spreads of the model and beyond ``sigma`` × the model's median spread
  there (at least 0.03 mm), at least 1 mm² and as deep as the threshold.

Web API: ``teach(...)`` returns a :class:`TeachResult`; ``.proposals`` is the
table the command prints.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from lumiform.errors import InputError
from lumiform.inspect import GoldenModel, build_golden_model, parse_recipe, take_measurements
from lumiform.io import atomic_write_bytes, read_heightmap, read_scan
from lumiform.measure import level_plane
from lumiform.pipeline.reconstruct import reconstruct_heightmap
from lumiform.station.recipes import archive_recipe, golden_model_name
from lumiform.store.files import read_recipe, write_golden_model
from lumiform.types import HeightMap

__all__ = [
    "Proposal",
    "TeachResult",
    "read_taught_recipe",
    "teach",
    "teach_from_rig",
    "teach_heightmaps",
]

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    return None


@dataclass(frozen=True)
class Proposal:
    """One proposed measurement: the good parts' statistics and the tolerance.

    Attributes
    ----------
    name, tool, unit : str
    n : int
        Good parts measured.
    mean, sigma : float
        Their mean and sample standard deviation.
    tolerance : float
        The ± tolerance proposed.
    basis : str
        What set it: ``"6σ of the good parts"``, ``"repeatability"`` or ``"resolution"``.
    region : str or None
        The named region it measures.
    """

    name: str
    tool: str
    unit: str
    n: int
    mean: float
    sigma: float
    tolerance: float
    basis: str
    region: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class TeachResult:
    """What :func:`teach` wrote and proposed.

    Attributes
    ----------
    recipe_path, model_path : pathlib.Path
    recipe_hash : str
        Content hash of the new recipe (every record of it carries it).
    model_sha256 : str
    proposals : tuple of Proposal
    rule : dict
        The proposed defect rule.
    regions : dict of str to tuple
        Named regions, ``(x0, y0, x1, y1)`` in mm.
    previous_hash : str or None
        Hash of the recipe this one replaced (kept in the version archive).
    """

    recipe_path: Path
    model_path: Path
    recipe_hash: str
    model_sha256: str
    proposals: tuple[Proposal, ...]
    rule: dict[str, Any]
    regions: dict[str, tuple[float, float, float, float]]
    previous_hash: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "recipe": str(self.recipe_path),
            "model": str(self.model_path),
            "recipe_hash": self.recipe_hash,
            "model_sha256": self.model_sha256,
            "previous_hash": self.previous_hash,
            "proposals": [p.to_dict() for p in self.proposals],
            "rule": dict(self.rule),
            "regions": {k: list(v) for k, v in self.regions.items()},
        }


def _load(source: Path, progress: Progress) -> tuple[HeightMap, dict[str, Any] | None]:
    if source.is_dir():
        progress(f"reconstructing {source.name}")
        scan = read_scan(source)
        return reconstruct_heightmap(scan), dict(scan.meta)
    return read_heightmap(source), None


def _footprint(mean: HeightMap) -> tuple[float, float, float, float]:
    z = np.asarray(mean.z_mm)
    top = float(np.nanmax(z))
    if not top > 0:
        raise InputError(
            "the good parts show no part above the base plane (their mean height is "
            f"{top:.4g} mm at most); teach from scans or maps of the part."
        )
    x, y = mean.coordinates_mm()
    on = np.isfinite(z) & (z > 0.05 * top)
    dx, dy = mean.pixel_size_mm
    x0, x1 = float(x[on].min()) - 1.0, float(x[on].max()) + 1.0
    y0, y1 = float(y[on].min()) - 1.0, float(y[on].max()) + 1.0
    w, h = mean.extent_mm
    half_w, half_h = w / 2 - 2 * dx, h / 2 - 2 * dy
    return (max(x0, -half_w), max(y0, -half_h), min(x1, half_w), min(y1, half_h))


_FLOORS: dict[str, str | float] = {
    "width": "px2",
    "length": "px2",
    "height": 0.05,
    "volume_above": "0.5%",
    "Sq": 0.002,
}


def _floor(tool: str, mean: float, pixel_mm: float) -> float:
    rule = _FLOORS[tool]
    if rule == "px2":
        return 2.0 * pixel_mm
    if rule == "0.5%":
        return 0.005 * abs(mean)
    return float(rule)


def _round_tol(value: float) -> float:
    """Round a tolerance up to two significant digits (never below the value)."""
    if value <= 0:
        return value
    digits = 1 - math.floor(math.log10(value))
    return math.ceil(value * 10**digits) / 10**digits


def teach_heightmaps(
    maps: Sequence[HeightMap],
    out: str | os.PathLike[str],
    /,
    *,
    name: str | None = None,
    sigma: float = 6.0,
    repeatability: Mapping[str, float] | None = None,
    rig_name: str | None = None,
    modality: str | None = None,
    progress: Progress = _quiet,
) -> TeachResult:
    """Build the golden model and a starter recipe from leveled-or-not good height maps.

    The maps are leveled (base plane from the border band) before anything
    is measured. See :func:`teach` for the files written.
    """
    if len(maps) < 3:
        raise InputError(
            f"teaching needs at least 3 good parts (their spread sets the tolerances); got "
            f"{len(maps)}. Capture more good parts."
        )
    if not sigma > 0:
        raise InputError(f"`sigma` must be > 0; got {sigma!r}.")
    target = Path(out)
    if target.suffix != ".toml":
        raise InputError(f"the recipe file must end in .toml; got {target}.")
    progress(f"leveling {len(maps)} good parts")
    leveled = [level_plane(hm)[0] for hm in maps]
    shape, px = leveled[0].shape, leveled[0].pixel_size_mm
    for k, hm in enumerate(leveled):
        if hm.shape != shape or not np.allclose(hm.pixel_size_mm, px, rtol=1e-6):
            raise InputError(
                f"good part {k} is {hm.shape} at {hm.pixel_size_mm} mm, the first "
                f"{shape} at {px} mm: teach from parts of one rig."
            )
    progress("building the golden model")
    model = build_golden_model(leveled)
    regions = {"part": _footprint(model.mean)}
    tools = [
        ("width", "width", "mm", None),
        ("length", "length", "mm", None),
        ("height", "height", "mm", None),
        ("volume", "volume_above", "mm3", None),
        ("Sq (part)", "Sq", "mm", "part"),
    ]
    probe_lines = ['name = "probe"']
    for label, tool, _unit, region in tools:
        probe_lines += ["[[measurement]]", f'name = "{label}"', f'tool = "{tool}"', "max = 1e12"]
        if region is not None:
            probe_lines.append(f"region_mm = {list(regions[region])}")
    probe = parse_recipe("\n".join(probe_lines) + "\n", source="<teach>")
    progress("measuring the good parts")
    values: dict[str, list[float]] = {label: [] for label, *_ in tools}
    for hm in leveled:
        measured = take_measurements(hm, probe)
        for label, *_ in tools:
            v = measured.get(label)
            if v is None:
                raise InputError(
                    f"the good parts cannot be measured with `{label}` (no part found?); "
                    "check the scans."
                )
            values[label].append(float(v))
    rep = dict(repeatability or {})
    proposals = []
    for label, tool, unit, region in tools:
        arr = np.asarray(values[label])
        mean, sd = float(arr.mean()), float(arr.std(ddof=1))
        candidates = [
            (sigma * sd, f"{sigma:g}σ of the good parts"),
            (sigma * float(rep.get(label, 0.0)), "repeatability"),
            (_floor(tool, mean, min(px)), "resolution"),
        ]
        tol, basis = max(candidates, key=lambda c: c[0])
        proposals.append(
            Proposal(label, tool, unit, len(arr), mean, sd, _round_tol(tol), basis, region)
        )
    spread = np.asarray(model.spread_mm)
    x, y = model.mean.coordinates_mm()
    r = regions["part"]
    inside = (x >= r[0]) & (x <= r[2]) & (y >= r[1]) & (y <= r[3]) & np.isfinite(spread)
    median_spread = float(np.median(spread[inside]))
    threshold = _round_tol(max(sigma * median_spread, 0.03))
    rule = {
        "name": "defects",
        "kinds": ["dent", "bump", "crack", "missing"],
        "threshold_mm": threshold,
        "threshold_sigma": float(sigma),
        "min_area_mm2": 1.0,
        "min_depth_mm": threshold,
        "max_count": 0,
        "region_mm": list(regions["part"]),
    }
    recipe_name = name or target.stem
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.parent / f".{target.stem}.golden.tmp.npz"
    write_golden_model(staging, model)
    model_sha = hashlib.sha256(staging.read_bytes()).hexdigest()
    model_path = target.parent / golden_model_name(target.stem, model_sha)
    doc: dict[str, Any] = {
        "name": recipe_name,
        "description": (
            f"taught by lumiform teach from {len(maps)} good parts; tolerances ±{sigma:g}σ "
            "(floored by repeatability and resolution)"
        ),
        "rig": {
            **({"name": rig_name} if rig_name else {}),
            **({"modality": modality} if modality else {}),
            "pixel_size_mm": [float(px[0]), float(px[1])],
            "resolution_px": [int(shape[1]), int(shape[0])],
        },
        "level": {"method": "plane"},
        "reference": {"golden_model": model_path.name, "align": True, "max_shift_mm": 5.0},
        "measurement": [
            {
                "name": p.name,
                "tool": p.tool,
                "unit": p.unit,
                "nominal": round(p.mean, 6),
                "tol": p.tolerance,
                **({"region_mm": [round(v, 3) for v in regions[p.region]]} if p.region else {}),
            }
            for p in proposals
        ],
        "defect_rule": [{**rule, "region_mm": [round(v, 3) for v in regions["part"]]}],
    }
    header = (
        "# Starter recipe written by `lumiform teach`: review the tolerances before production.\n"
        "# Named regions (mm, x right, y up, 0 at the centre): "
        + ", ".join(f"{k} = {[round(v, 3) for v in r_]}" for k, r_ in regions.items())
        + "\n"
    )
    text = header + tomli_w.dumps(doc)
    try:
        recipe = parse_recipe(text, source=str(target))
        previous = None
        if target.exists():
            previous = archive_recipe(target).recipe_hash
        progress(f"writing {model_path.name} and {target.name}")
        os.replace(staging, model_path)
    finally:
        staging.unlink(missing_ok=True)
    atomic_write_bytes(target, text.encode("utf-8"))
    archive_recipe(target)
    return TeachResult(
        recipe_path=target,
        model_path=model_path,
        recipe_hash=recipe.content_hash,
        model_sha256="sha256:" + model_sha,
        proposals=tuple(proposals),
        rule=rule,
        regions=regions,
        previous_hash=previous,
    )


def teach(
    sources: Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    /,
    *,
    name: str | None = None,
    sigma: float = 6.0,
    repeatability: Mapping[str, float] | None = None,
    progress: Progress = _quiet,
) -> TeachResult:
    """Teach a part from good scans or height maps: golden model + starter recipe.

    Parameters
    ----------
    sources : sequence of paths
        At least three good parts: scan folders (reconstructed with the
        calibrations they carry) or height-map files.
    out : path
        The recipe to write (``part.toml``); the model goes beside it. An
        existing recipe is kept in the version archive first
        (:func:`lumiform.station.recipes.archive_recipe`).
    name : str, keyword-only, optional
        The recipe's name (default: the file's stem).
    sigma : float, keyword-only
        Tolerances are ± `sigma` standard deviations of the good parts.
    repeatability : mapping, keyword-only, optional
        σ per measurement name from a repeatability study (floors the tolerances).
    progress : callable, keyword-only

    Returns
    -------
    TeachResult

    Raises
    ------
    InputError
        Fewer than 3 parts, parts from different rigs or grids, unreadable input.
    """
    paths = [Path(s) for s in sources]
    maps, metas = [], []
    for p in paths:
        hm, meta = _load(p, progress)
        maps.append(hm)
        metas.append(meta)
    rig_names = {str(m.get("acquisition", {}).get("rig", "")) for m in metas if m}
    modalities = {str(m.get("modality", "")) for m in metas if m}
    if len(rig_names) > 1 or len(modalities) > 1:
        raise InputError(
            f"the good parts come from different rigs ({sorted(rig_names)}) or modalities "
            f"({sorted(modalities)}); teach from the scans of one station."
        )
    rig_name = next(iter(rig_names), "") or None
    modality = next(iter(modalities), "") or None
    return teach_heightmaps(
        maps,
        out,
        name=name,
        sigma=sigma,
        repeatability=repeatability,
        rig_name=rig_name,
        modality=modality,
        progress=progress,
    )


def read_taught_recipe(path: str | os.PathLike[str], /) -> tuple[Any, GoldenModel]:
    """A taught recipe and its golden model (hash checked), for tests and the web UI."""
    from lumiform.station.recipes import check_model_link
    from lumiform.store.files import read_reference

    recipe = read_recipe(path)
    check_model_link(recipe)
    model = read_reference(recipe)
    if not isinstance(model, GoldenModel):
        raise InputError(f"{path}: the recipe's reference is not a golden model.")
    return recipe, model


def teach_from_rig(
    rig_file: str | os.PathLike[str],
    out: str | os.PathLike[str],
    /,
    *,
    count: int = 5,
    name: str | None = None,
    sigma: float = 6.0,
    repeatability: Mapping[str, float] | None = None,
    seed: int = 99,
    present: Callable[[int], None] | None = None,
    progress: Progress = _quiet,
) -> TeachResult:
    """Teach from `count` good parts captured with the rig itself.

    On the simulated rig these are good parts of the simulated production
    line (placed with its natural variation); on a real rig ``present(k)`` is
    called before part `k` is captured (the command line asks the operator to
    put the next good part in place).

    Raises
    ------
    InputError
        `count` < 3, a rig without the calibrations its modality needs (the
        message names the command), or no `present` on a real rig.
    """
    from lumiform.acquire import capture, load_rig, open_rig, with_rig_calibration
    from lumiform.station.rigfile import check_calibrations, rig_status
    from lumiform.station.simulated import production_plan, production_scene

    if count < 3:
        raise InputError(f"teaching needs at least 3 good parts; got --count {count}.")
    config = load_rig(rig_file)
    check_calibrations(rig_status(config))
    rig = open_rig(config)
    simulated = config.camera.get("backend") == "simulated"
    if not simulated and present is None:
        raise InputError("a real rig needs the operator to present each good part (`present`).")
    line = production_scene(rig) if simulated else None
    good = [p for p in production_plan(3 * count, seed=seed) if p.good][:count]
    maps = []
    for k in range(count):
        if line is not None:
            line.load(good[k])
        elif present is not None:
            present(k + 1)
        progress(f"capturing and reconstructing good part {k + 1} of {count}")
        scan = with_rig_calibration(capture(rig).scan, config)
        maps.append(reconstruct_heightmap(scan))
    return teach_heightmaps(
        maps,
        out,
        name=name,
        sigma=sigma,
        repeatability=repeatability,
        rig_name=str(config.rig.get("name", "")) or None,
        modality=config.modality,
        progress=progress,
    )
