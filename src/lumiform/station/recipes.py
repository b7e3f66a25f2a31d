"""Recipes at a station: versions that records refer to, checks, and a picture of the regions.

**Versions.** Every record carries the recipe's content hash
(:attr:`lumiform.inspect.Recipe.content_hash`). :func:`archive_recipe` keeps
a copy of each version a station used or replaced in
``<recipe folder>/.lumiform-versions/<stem>/<16 hex>.toml``; a version is
never overwritten (its name is its hash), so editing ``part.toml`` cannot
change what an earlier record refers to: :func:`recipe_versions` lists them
and :func:`load_recipe_version` reads one back. A taught golden model is
named after its content (``part.golden-<16 hex>.npz``,
:func:`golden_model_name`) and is never overwritten either.

**Checks.** :func:`check_recipe` validates a recipe against its model and its
rig: the model file is there and its bytes match its name, the model's grid is
the recipe's ``[rig]`` grid, the regions lie inside the field, and, given a rig
file or a scan, that they are the recipe's rig (modality, name, calibrated
pixel size, resolution).

**Picture.** :func:`draw_recipe` draws the measurement and defect regions on
the reference height map with axes in mm.

Web API: ``recipe_versions(path)``, ``check_recipe(path, rig=…)`` (``.to_dict()``).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lumiform.acquire.rig_config import RigConfig, load_rig
from lumiform.errors import InputError
from lumiform.inspect import GoldenModel, Recipe, check_rig
from lumiform.io import atomic_write_bytes, read_scan
from lumiform.store.files import read_recipe, read_reference
from lumiform.types import HeightMap

__all__ = [
    "VERSIONS_DIR",
    "RecipeCheck",
    "RecipeVersion",
    "archive_recipe",
    "check_model_link",
    "check_recipe",
    "draw_recipe",
    "golden_model_name",
    "load_recipe_version",
    "recipe_versions",
]

VERSIONS_DIR = ".lumiform-versions"
"""Folder beside a recipe that keeps its versions (one file per content hash)."""

_TAG = re.compile(r"\.golden-([0-9a-f]{16})\.npz$")


def golden_model_name(stem: str, sha256_hex: str, /) -> str:
    """File name of a taught model: ``<stem>.golden-<first 16 hex of its SHA-256>.npz``.

    Examples
    --------
    >>> golden_model_name("part", "3f9a2c1b0e4d5a6f" + "0" * 48)
    'part.golden-3f9a2c1b0e4d5a6f.npz'
    """
    return f"{stem}.golden-{sha256_hex[:16]}.npz"


@dataclass(frozen=True)
class RecipeVersion:
    """One archived version of a recipe.

    Attributes
    ----------
    recipe_hash : str
    path : pathlib.Path
        The archived copy.
    saved_utc : str
        When it was archived.
    current : bool
        It is the recipe file's present content.
    """

    recipe_hash: str
    path: Path
    saved_utc: str
    current: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "recipe_hash": self.recipe_hash,
            "path": str(self.path),
            "saved_utc": self.saved_utc,
            "current": self.current,
        }


def _archive_dir(path: Path) -> Path:
    return path.parent / VERSIONS_DIR / path.stem


def archive_recipe(path: str | os.PathLike[str], /) -> RecipeVersion:
    """Keep the recipe file's present version in its archive (once per content hash).

    Returns
    -------
    RecipeVersion
        The archived version (already there, or just written).

    Raises
    ------
    InputError
        The recipe does not parse (it is not archived then).
    """
    file = Path(path)
    recipe = read_recipe(file)
    digest = recipe.content_hash
    folder = _archive_dir(file)
    copy = folder / f"{digest.split(':', 1)[1][:16]}.toml"
    if not copy.exists():
        folder.mkdir(parents=True, exist_ok=True)
        saved = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        text = file.read_text(encoding="utf-8")
        stamp = f"# lumiform recipe version {digest}, archived {saved} from {file.name}\n"
        atomic_write_bytes(copy, (stamp + text).encode("utf-8"))
    return _version_of(copy, current=True)


def _version_of(copy: Path, *, current: bool) -> RecipeVersion:
    first = copy.read_text(encoding="utf-8").splitlines()[0]
    match = re.match(r"# lumiform recipe version (sha256:[0-9a-f]{64}), archived (\S+)", first)
    if not match:
        raise InputError(f"{copy} is not an archived recipe version (its first line is changed).")
    return RecipeVersion(match.group(1), copy, match.group(2), current)


def recipe_versions(path: str | os.PathLike[str], /) -> list[RecipeVersion]:
    """Every archived version of a recipe, oldest first (the present one marked current)."""
    file = Path(path)
    current = read_recipe(file).content_hash if file.exists() else None
    folder = _archive_dir(file)
    if not folder.is_dir():
        return []
    out = []
    for copy in folder.glob("*.toml"):
        v = _version_of(copy, current=False)
        out.append(RecipeVersion(v.recipe_hash, v.path, v.saved_utc, v.recipe_hash == current))
    return sorted(out, key=lambda v: v.saved_utc)


def load_recipe_version(path: str | os.PathLike[str], recipe_hash: str, /) -> Recipe:
    """The archived version of a recipe with this hash (or a unique prefix of it).

    Its relative paths (the golden model) are taken from the recipe's folder.
    """
    file = Path(path)
    wanted = recipe_hash if recipe_hash.startswith("sha256:") else f"sha256:{recipe_hash}"
    hits = [v for v in recipe_versions(file) if v.recipe_hash.startswith(wanted)]
    if len(hits) != 1:
        raise InputError(
            f"{file}: {'no' if not hits else 'more than one'} archived version matches "
            f"{recipe_hash!r}; `lumiform recipe versions {file}` lists them."
        )
    from dataclasses import replace

    recipe = read_recipe(hits[0].path)
    return replace(recipe, base_dir=str(file.parent))


def check_model_link(recipe: Recipe, /) -> str | None:
    """Check a taught golden model against the hash in its name; return its SHA-256.

    None when the recipe names no golden model, or one not named by
    :func:`golden_model_name` (a hand-made model: nothing to check).

    Raises
    ------
    InputError
        The model file is missing, or its content does not match its name.
    """
    ref = recipe.reference
    if ref is None or ref.golden_model is None:
        return None
    path = Path(recipe.base_dir) / ref.golden_model
    if not path.is_file():
        raise InputError(
            f"{recipe.source}: the golden model {path} is missing; restore it or teach the part "
            f"again (`lumiform teach GOOD_SCANS… --out {Path(recipe.source).name}`)."
        )
    match = _TAG.search(path.name)
    if match is None:
        return None
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if not digest.startswith(match.group(1)):
        raise InputError(
            f"{recipe.source}: the golden model {path.name} does not match its hash (its "
            f"SHA-256 begins {digest[:16]}, its name says {match.group(1)}): it was replaced or "
            f"damaged. Restore it, or teach the part again (`lumiform teach GOOD_SCANS… --out "
            f"{Path(recipe.source).name}`)."
        )
    return "sha256:" + digest


@dataclass(frozen=True)
class RecipeCheck:
    """The outcome of :func:`check_recipe`.

    Attributes
    ----------
    recipe_hash : str
    errors, warnings : tuple of str
    checked : tuple of str
        What was checked and passed.
    """

    recipe_hash: str
    errors: tuple[str, ...]
    warnings: tuple[str, ...]
    checked: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """No error."""
        return not self.errors

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "recipe_hash": self.recipe_hash,
            "ok": self.ok,
            "errors": list(self.errors),
            "warnings": list(self.warnings),
            "checked": list(self.checked),
        }


def _field_mm(recipe: Recipe, reference: Any) -> tuple[float, float] | None:
    if isinstance(reference, GoldenModel):
        return reference.mean.extent_mm
    if isinstance(reference, HeightMap):
        return reference.extent_mm
    rig = recipe.rig
    if rig is not None and rig.pixel_size_mm is not None and rig.resolution_px is not None:
        return (
            rig.resolution_px[0] * rig.pixel_size_mm[0],
            rig.resolution_px[1] * rig.pixel_size_mm[1],
        )
    return None


Shape = tuple[str, str, tuple[float, float, float, float], tuple[tuple[float, float], ...], bool]


def _shape(kind: str, name: str, item: Any) -> list[Shape]:
    """The rectangle, polygon and line of a measurement or rule: bbox, outline, closed."""
    out: list[Shape] = []
    if item.region_mm is not None:
        x0, y0, x1, y1 = (float(v) for v in item.region_mm)
        corners = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
        out.append((kind, name, (x0, y0, x1, y1), corners, True))
    polygon = getattr(item, "polygon_mm", None)
    if polygon is not None:
        points = tuple((float(x), float(y)) for x, y in polygon)
        xs, ys = [p[0] for p in points], [p[1] for p in points]
        out.append((kind, name, (min(xs), min(ys), max(xs), max(ys)), points, True))
    line = getattr(item, "line_mm", None)
    if line is not None:
        x0, y0, x1, y1 = (float(v) for v in line)
        box = (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
        out.append((kind, name, box, ((x0, y0), (x1, y1)), False))
    return out


def _regions(recipe: Recipe) -> list[Shape]:
    """Every region of a recipe (rectangles, polygons, profile lines) with its bounding box."""
    out: list[Shape] = []
    for m in recipe.measurements:
        out.extend(_shape("measurement", m.name, m))
        if m.reference_region_mm is not None:
            x0, y0, x1, y1 = (float(v) for v in m.reference_region_mm)
            corners = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
            out.append(("measurement", m.name, (x0, y0, x1, y1), corners, True))
    for r in recipe.defect_rules:
        out.extend(_shape("defect rule", r.name, r))
    return out


def _check_rig_file(
    recipe: Recipe, config: RigConfig, errors: list[str], checked: list[str]
) -> None:
    spec = recipe.rig
    if spec is None:
        return
    if spec.modality is not None and spec.modality != config.modality:
        errors.append(
            f"the recipe is for modality {spec.modality!r}, the rig {config.source} is "
            f"{config.modality!r}: use a recipe taught on this rig (`lumiform teach`)"
        )
    else:
        checked.append("modality")
    name = str(config.rig.get("name", ""))
    if spec.name is not None and spec.name != name:
        errors.append(
            f"the recipe is for rig {spec.name!r}, {config.source} is rig {name!r}: use a recipe "
            "taught on this rig, or correct [rig] name"
        )
    elif spec.name is not None:
        checked.append("rig name")
    ref = config.calibration.reference_plane
    if spec.pixel_size_mm is not None and ref is not None:
        if not all(
            math.isclose(a, b, rel_tol=max(spec.pixel_size_rtol, 1e-3))
            for a, b in zip(ref.pixel_size_mm, spec.pixel_size_mm, strict=True)
        ):
            errors.append(
                f"the recipe's pixel size {list(spec.pixel_size_mm)} mm is not the rig's "
                f"calibrated {list(ref.pixel_size_mm)} mm (± {spec.pixel_size_rtol:.1%}): teach "
                "the part again after a recalibration"
            )
        else:
            checked.append("pixel size")
    width, height = config.camera.get("width_px"), config.camera.get("height_px")
    if spec.resolution_px is not None and width is not None and height is not None:
        if (int(width), int(height)) != spec.resolution_px:
            errors.append(
                f"the recipe is for {spec.resolution_px[0]} × {spec.resolution_px[1]} px images, "
                f"the rig's camera gives {width} × {height} px"
            )
        else:
            checked.append("resolution")


def check_recipe(
    path: str | os.PathLike[str],
    /,
    *,
    rig: str | os.PathLike[str] | RigConfig | None = None,
    scan: str | os.PathLike[str] | None = None,
) -> RecipeCheck:
    """Validate a recipe against its model, and its rig or a scan when given.

    Returns
    -------
    RecipeCheck
        ``.errors`` each name the problem and the fix.

    Raises
    ------
    InputError
        The recipe itself does not parse (line and key named), or the rig file
        or scan cannot be read.
    """
    recipe = read_recipe(path)
    errors: list[str] = []
    warnings: list[str] = []
    checked: list[str] = ["syntax, keys, units and limits"]
    reference: Any = None
    try:
        sha = check_model_link(recipe)
        if recipe.reference is not None and recipe.reference.cad is None:
            reference = read_reference(recipe)
            checked.append("model present" + (" and matching its hash" if sha else ""))
            if sha is None and recipe.reference.golden_model is not None:
                warnings.append(
                    "the golden model is not hash-linked (not written by `lumiform teach`); "
                    "its content is not checked"
                )
    except InputError as err:
        errors.append(str(err))
    if reference is not None and recipe.rig is not None:
        grid = reference.mean if isinstance(reference, GoldenModel) else reference
        H, W = grid.shape
        spec = recipe.rig
        if spec.resolution_px is not None and (W, H) != spec.resolution_px:
            errors.append(
                f"the model is {W} × {H} px, the recipe's [rig] says {spec.resolution_px[0]} × "
                f"{spec.resolution_px[1]} px: teach the part again"
            )
        if spec.pixel_size_mm is not None and not np.allclose(
            grid.pixel_size_mm, spec.pixel_size_mm, rtol=spec.pixel_size_rtol
        ):
            errors.append(
                f"the model's pixel size {list(grid.pixel_size_mm)} mm is not the recipe's "
                f"[rig] {list(spec.pixel_size_mm)} mm: teach the part again"
            )
        else:
            checked.append("model grid")
    field = _field_mm(recipe, reference)
    if field is not None:
        half_w, half_h = field[0] / 2, field[1] / 2
        for kind, name, (x0, y0, x1, y1), _outline, _closed in _regions(recipe):
            if x1 <= -half_w or x0 >= half_w or y1 <= -half_h or y0 >= half_h:
                errors.append(
                    f"the region of {kind} {name!r} {[x0, y0, x1, y1]} mm lies outside the "
                    f"{field[0]:g} × {field[1]:g} mm field (centred on 0): correct region_mm"
                )
            elif x0 < -half_w or x1 > half_w or y0 < -half_h or y1 > half_h:
                warnings.append(
                    f"the region of {kind} {name!r} {[x0, y0, x1, y1]} mm reaches past the "
                    f"{field[0]:g} × {field[1]:g} mm field; only its inside is used"
                )
        checked.append("regions inside the field")
    if rig is not None:
        config = rig if isinstance(rig, RigConfig) else load_rig(rig)
        _check_rig_file(recipe, config, errors, checked)
    if scan is not None:
        s = read_scan(scan)
        height, width = s.images.shape[1:3]
        try:
            check_rig(recipe, s.meta, resolution_px=(width, height), what=f"scan {scan}")
            checked.append(f"scan {Path(scan).name} from the recipe's rig")
        except InputError as err:
            errors.append(str(err))
    return RecipeCheck(recipe.content_hash, tuple(errors), tuple(warnings), tuple(checked))


def draw_recipe(
    path: str | os.PathLike[str], out: str | os.PathLike[str], /, *, dpi: int = 110
) -> Path:
    """Draw the recipe's measurement and defect regions on its reference height map (PNG).

    Axes in mm (x right, y up, 0 at the centre, as ``region_mm``); measurement
    regions solid, defect-rule regions dashed, each labelled. Without a
    reference the regions are drawn on an empty field of the recipe's
    ``[rig]`` grid.

    Raises
    ------
    InputError
        Neither a reference nor a ``[rig]`` grid tells the field.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon as MplPolygon

    recipe = read_recipe(path)
    reference: Any = None
    if recipe.reference is not None and recipe.reference.cad is None:
        check_model_link(recipe)
        reference = read_reference(recipe)
    field = _field_mm(recipe, reference)
    if field is None:
        raise InputError(
            f"{recipe.source}: no reference and no [rig] pixel_size_mm / resolution_px: nothing "
            "tells the field to draw the regions on."
        )
    fig = Figure(figsize=(8.0, 6.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    extent = (-field[0] / 2, field[0] / 2, -field[1] / 2, field[1] / 2)
    if reference is not None:
        grid = reference.mean if isinstance(reference, GoldenModel) else reference
        image = ax.imshow(np.asarray(grid.z_mm), extent=extent, origin="upper", cmap="viridis")
        fig.colorbar(image, ax=ax, label="reference height (mm)")
    else:
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    for k, (kind, name, (x0, _y0, _x1, y1), outline, closed) in enumerate(_regions(recipe)):
        colour = "white" if kind == "measurement" else "magenta"
        style = "-" if kind == "measurement" else "--"
        if closed:
            ax.add_patch(
                MplPolygon(outline, closed=True, fill=False, edgecolor=colour, linestyle=style)
            )
        else:
            ax.plot([p[0] for p in outline], [p[1] for p in outline], color=colour, ls=style)
        ax.text(x0, y1, f" {k + 1}. {name}", color=colour, va="bottom", fontsize=8)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal")
    ax.set_title(f"{recipe.name} — {recipe.content_hash[:19]}")
    target = Path(out)
    import io as _io

    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(target, buf.getvalue())
    return target
