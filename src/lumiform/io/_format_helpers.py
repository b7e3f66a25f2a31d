"""Shared pieces of the height-map format readers and writers: optional packages, checks."""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from lumiform.errors import InputError
from lumiform.types import HeightMap

__all__: list[str] = []


_EXTRA_HINT = "pip install 'lumiform[formats]'"


def _optional(module: str, package: str, what: str) -> Any:
    """Import an optional dependency, or explain which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(
            f"{what} needs the optional package '{package}', which is not installed. "
            f"Install it with: {_EXTRA_HINT}"
        ) from None


def _check_heightmap(heightmap: object) -> HeightMap:
    if not isinstance(heightmap, HeightMap):
        raise InputError(
            f"`heightmap` must be a lumiform.types.HeightMap; got {type(heightmap).__name__}. "
            "Wrap the array: HeightMap(z_mm, pixel_size_mm)."
        )
    return heightmap


def _check_suffix(path: str | os.PathLike[str], suffixes: tuple[str, ...], what: str) -> Path:
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise InputError(f"{what} files end in {' or '.join(suffixes)}; got {p}. Rename it.")
    return p


def _unreadable(p: Path, what: str, reason: str) -> InputError:
    return InputError(
        f"cannot read {what} {p}: {reason}. Check that the file is complete (write it again "
        "if it was truncated or changed)."
    )


def _mm_from_m(value_m: float) -> float:
    """Metres to mm, rounded to 15 significant digits (undoes the mm → m rounding)."""
    return float(f"{value_m * 1000.0:.15g}")


def _heightmap_from_file(
    p: Path, z_mm: np.ndarray, size_mm: tuple[float, float], meta: Any
) -> HeightMap:
    try:
        return HeightMap(z_mm, size_mm, meta)
    except InputError as err:
        raise InputError(f"height map {p}: {err}") from err
