"""Inspection files: recipes (TOML), golden models (NPZ) and results (JSON).

* :func:`read_recipe` reads and validates a recipe
  (:func:`lumiform.inspect.parse_recipe`); paths in its ``[reference]`` are
  relative to the recipe's folder.
* :func:`read_reference` loads the golden height map or golden model a recipe names;
  :func:`reference_for` also renders a ``cad`` model onto the measured map's grid.
* :func:`write_golden_model` / :func:`read_golden_model`: mean, spread, pixel size.
* :func:`write_result` / :func:`read_result`: an
  :class:`~lumiform.inspect.InspectionResult` as JSON (NaN as null), atomic.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lumiform._schema import FileModel, NonNegative, PositivePair, PositiveWhole, validate_file
from lumiform.errors import InputError
from lumiform.inspect.cad import render_heightmap
from lumiform.inspect.recipe import Recipe
from lumiform.inspect.recipe_parse import parse_recipe
from lumiform.inspect.verdict import InspectionResult
from lumiform.io._atomic import atomic_write_bytes
from lumiform.io.cad import read_cad_triangles
from lumiform.io.images import _read_bytes
from lumiform.types import HeightMap

if TYPE_CHECKING:  # the comparison (OpenCV, SciPy) and the map readers load on first use
    from lumiform.inspect.compare import GoldenModel

__all__ = [
    "read_golden_model",
    "read_recipe",
    "read_reference",
    "read_result",
    "reference_for",
    "write_golden_model",
    "write_result",
]


def read_recipe(path: str | os.PathLike[str], /) -> Recipe:
    r"""Read and validate a recipe file; errors name the file, line and key.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = pathlib.Path(d) / "r.toml"
    ...     text = 'name = "p"\n[[measurement]]\nname = "h"\ntool = "height"\nmax = 1\n'
    ...     _ = p.write_text(text)
    ...     read_recipe(p).measurements[0].upper
    1.0
    """
    p = Path(path)
    data = _read_bytes(p, "recipe file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{p}: a recipe must be UTF-8 text.") from None
    recipe = parse_recipe(text, source=str(p))
    return replace(recipe, base_dir=str(p.parent))


def read_reference(recipe: Recipe, /) -> HeightMap | GoldenModel | None:
    """Load the golden height map or golden model named in `recipe` (None if none).

    Relative paths are taken from the recipe's folder (``recipe.base_dir``). A
    ``cad`` reference is rendered on the measured map's grid, so it needs
    :func:`reference_for` (this function raises InputError for one).
    """
    ref = recipe.reference
    if ref is None:
        return None
    base = Path(recipe.base_dir)
    if ref.cad is not None:
        raise InputError(
            f"{recipe.source}: [reference] cad = {ref.cad!r} is rendered on the measured "
            "map's grid; load it with lumiform.store.files.reference_for(recipe, heightmap)."
        )
    if ref.heightmap is not None:
        from lumiform.io.formats import read_heightmap

        return read_heightmap(base / ref.heightmap)
    if ref.golden_model is None:  # parse_recipe guarantees one of the two
        raise InputError(f"{recipe.source}: [reference] names no heightmap or golden_model.")
    return read_golden_model(base / ref.golden_model)


def reference_for(recipe: Recipe, heightmap: HeightMap, /) -> HeightMap | GoldenModel | None:
    """The reference `recipe` names, for inspecting `heightmap` (None if none).

    A golden height map or golden model is read as by :func:`read_reference`. A
    ``cad`` STL or PLY model (:func:`lumiform.io.cad.read_cad_triangles`, mm) is rendered
    top-down by :func:`lumiform.inspect.cad.render_heightmap` on `heightmap`'s
    grid (its shape and pixel size, the model's x = y = 0 at the map's centre);
    pixels the model does not cover get ``cad_base_mm``, or NaN without it. The
    model's z should be measured from the base plane the leveled map sits on.

    Raises
    ------
    InputError
        The file is missing or unreadable, or the CAD model covers no pixel of
        the map (wrong unit, or a model placed away from x = y = 0).
    """
    if not isinstance(heightmap, HeightMap):
        raise InputError(f"`heightmap` must be a HeightMap; got {type(heightmap).__name__}.")
    ref = recipe.reference
    if ref is None or ref.cad is None:
        return read_reference(recipe)
    path = Path(recipe.base_dir) / ref.cad
    rendered = render_heightmap(
        read_cad_triangles(path),
        shape=heightmap.shape,
        pixel_size_mm=heightmap.pixel_size_mm,
        base_mm=ref.cad_base_mm,
    )
    if rendered.meta["covered_px"] == 0:
        w, h = heightmap.extent_mm
        raise InputError(
            f"{recipe.source}: the CAD model {path} covers no pixel of the {w:g} × {h:g} mm "
            "map (centred on x = y = 0). Check that it is in mm and placed at the origin."
        )
    return rendered.with_z(rendered.z_mm, source=str(path))


def write_golden_model(path: str | os.PathLike[str], model: GoldenModel, /) -> None:
    """Write a golden model as NPZ (mean, spread, pixel size, counts), atomically."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        mean_mm=np.asarray(model.mean.z_mm, dtype=np.float64),
        spread_mm=np.asarray(model.spread_mm, dtype=np.float64),
        pixel_size_mm=np.asarray(model.mean.pixel_size_mm, dtype=np.float64),
        n_parts=np.asarray(model.n_parts),
        min_spread_mm=np.asarray(model.min_spread_mm),
    )
    atomic_write_bytes(path, buf.getvalue())


class _GoldenHeader(FileModel):
    """The scalars of a golden-model NPZ (its arrays are checked beside it)."""

    pixel_size_mm: PositivePair
    n_parts: PositiveWhole
    min_spread_mm: NonNegative


_GOLDEN_KEYS = ("mean_mm", "spread_mm", "pixel_size_mm", "n_parts", "min_spread_mm")


def read_golden_model(path: str | os.PathLike[str], /) -> GoldenModel:
    """Read a golden model written by :func:`write_golden_model`.

    Raises
    ------
    InputError
        Not an NPZ of the five arrays, a scalar of the wrong type or range (pixel
        size > 0, ``n_parts`` >= 1, ``min_spread_mm`` >= 0), mean and spread of
        other shapes than one (H, W) map, infinite heights, or a negative or
        non-finite spread where the mean is valid; the message names the array.
    """
    p = Path(path)
    data = _read_bytes(p, "golden model")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            missing = [k for k in _GOLDEN_KEYS if k not in npz.files]
            if missing:
                raise InputError(
                    f"{p} is not a lumiform golden model: it lacks {', '.join(missing)}. "
                    "Build it again from good parts."
                )
            arrays = {k: npz[k] for k in _GOLDEN_KEYS}
    except (ValueError, OSError, zipfile.BadZipFile) as err:
        raise InputError(f"{p} is not a lumiform golden model ({err}).") from None
    head = validate_file(
        _GoldenHeader,
        {k: arrays[k].tolist() for k in ("pixel_size_mm", "n_parts", "min_spread_mm")},
        source=f"golden model {p}",
        fix="build the model again from good parts",
    )
    mean, spread = arrays["mean_mm"], arrays["spread_mm"]
    if mean.ndim != 2 or mean.shape != spread.shape or mean.dtype.kind != "f":
        raise InputError(
            f"golden model {p}: `mean_mm` {mean.shape} and `spread_mm` {spread.shape} must be "
            "one (H, W) map of heights each; the file is damaged: build it again."
        )
    valid = np.isfinite(mean)
    if np.isinf(mean).any() or not valid.any():
        raise InputError(
            f"golden model {p}: `mean_mm` holds infinite values or no valid height; the file "
            "is damaged: build it again."
        )
    if not (np.isfinite(spread[valid]).all() and (spread[valid] >= 0).all()):
        raise InputError(
            f"golden model {p}: `spread_mm` holds negative or non-finite values where the mean "
            "is valid; the file is damaged: build it again."
        )
    from lumiform.inspect.compare import GoldenModel

    return GoldenModel(
        mean=HeightMap(mean, head.pixel_size_mm, {"source": str(p)}),
        spread_mm=spread,
        n_parts=head.n_parts,
        min_spread_mm=head.min_spread_mm,
    )


def _plain(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return _plain(value.item())
    return value


def result_json(result: InspectionResult, /) -> str:
    """The result as indented JSON text (NaN and infinity as null)."""
    return json.dumps(_plain(result.to_dict()), indent=2, allow_nan=False, ensure_ascii=False)


def write_result(path: str | os.PathLike[str], result: InspectionResult, /) -> None:
    """Write `result` as JSON, atomically (the old file stays until the new is complete)."""
    atomic_write_bytes(path, (result_json(result) + "\n").encode("utf-8"))


def read_result(path: str | os.PathLike[str], /) -> InspectionResult:
    """Read a result written by :func:`write_result` (for :func:`lumiform.inspect.rejudge`)."""
    p = Path(path)
    data = _read_bytes(p, "inspection result")
    try:
        payload = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{p} is not a JSON inspection result ({err}).") from None
    if not isinstance(payload, dict):
        raise InputError(f"{p} is not a JSON inspection result (top level is not an object).")
    return InspectionResult.from_dict(payload, source=str(p))
