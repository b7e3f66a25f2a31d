"""One inspection from a file: a scan folder or a height map, judged by a recipe.

:func:`inspect_source` reads the input, reconstructs a scan of any modality
(:func:`lumiform.pipeline.reconstruct_heightmap`), loads the recipe's
reference (cached per process) and calls the pure judgement
:func:`lumiform.inspect.inspect_heightmap`. ``lumiform inspect`` and every item
of a batch (:mod:`lumiform.pipeline.batch`) run it.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lumiform.inspect import GoldenModel, InspectionResult, Recipe, check_rig, inspect_heightmap
from lumiform.io.formats import read_heightmap
from lumiform.io.scan import read_scan
from lumiform.pipeline.reconstruct import reconstruct_heightmap
from lumiform.store.files import reference_for
from lumiform.types import HeightMap, Scan

__all__ = ["inspect_source"]


_references: dict[tuple[Any, ...], HeightMap | GoldenModel | None] = {}


_references_lock = threading.Lock()


def _reference_key(recipe: Recipe, hm: HeightMap) -> tuple[Any, ...] | None:
    """Cache key of the recipe's reference in this process (None: do not cache)."""
    spec = recipe.reference
    if spec is None:
        return None
    name = spec.cad or spec.heightmap or spec.golden_model
    if name is None:
        return None
    path = Path(recipe.base_dir) / name
    try:
        st = path.stat()
    except OSError:
        return None  # reference_for reports the missing file
    key: tuple[Any, ...] = (recipe.content_hash, str(path.resolve()), st.st_mtime_ns, st.st_size)
    if spec.cad is not None:  # rendered on the measured grid
        key += (hm.shape, hm.pixel_size_mm)
    return key


def _reference(recipe: Recipe, hm: HeightMap) -> HeightMap | GoldenModel | None:
    key = _reference_key(recipe, hm)
    if key is None:
        return reference_for(recipe, hm)
    with _references_lock:
        if key not in _references:
            if len(_references) >= 8:  # a long-lived worker sees several recipes
                _references.pop(next(iter(_references)))
            _references[key] = reference_for(recipe, hm)
        return _references[key]


def inspect_source(
    source: str | os.PathLike[str],
    recipe: Recipe,
    /,
    *,
    progress: Callable[[str], None] | None = None,
) -> tuple[InspectionResult, HeightMap, Scan | None]:
    """Inspect one scan folder (reconstructed as the recipe says) or height map file.

    Scans of any modality are reconstructed by
    :func:`lumiform.pipeline.reconstruct_heightmap`.

    What ``lumiform inspect SOURCE`` and every item of ``inspect-batch`` do
    before writing anything: a scan from another rig than the recipe's
    ``[rig]`` is refused (:func:`lumiform.inspect.check_rig`) before the slow
    reconstruction.

    Parameters
    ----------
    source : path
        A scan folder or a height map file.
    recipe : Recipe
    progress : callable, keyword-only, optional
        ``progress(message)`` at each stage of the reconstruction of a scan.

    Returns
    -------
    result : InspectionResult
    heightmap : HeightMap
        The measured map (reconstructed from a scan).
    scan : Scan or None
        The scan, when `source` is a scan folder.

    Raises
    ------
    InputError
        Unreadable source, a scan from another rig, or a reference that does
        not fit the measured grid.
    """
    path = Path(source)
    scan = read_scan(path) if path.is_dir() else None
    if scan is not None:
        height, width = scan.images.shape[1:3]
        check_rig(recipe, scan.meta, resolution_px=(width, height), what=f"scan {path}")
        options: dict[str, Any] = {} if progress is None else {"progress": progress}
        hm = reconstruct_heightmap(
            scan,
            method=recipe.reconstruction.method,
            integration=recipe.reconstruction.integrator,
            near_light=recipe.reconstruction.near_light,
            **options,
        )
    else:
        hm = read_heightmap(path)
    result = inspect_heightmap(
        hm,
        recipe,
        reference=_reference(recipe, hm),
        scan_meta=None if scan is None else scan.meta,
    )
    return result, hm, scan
