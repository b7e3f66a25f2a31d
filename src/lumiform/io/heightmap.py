"""Height maps as 32-bit float TIFF.

The file holds one page: ``z`` in millimetres as ``float32``, NaN for invalid
pixels. The ImageDescription tag holds JSON::

    {"format": "lumiform-heightmap", "format_version": 1, "unit": "mm",
     "pixel_size_mm": [dx, dy], "meta": {...}}

which keeps the pixel size exactly (a float's shortest repr) and the map's
provenance. Reading validates that JSON with a pydantic model
(:mod:`lumiform._schema`: unknown keys, wrong types, non-finite or
non-positive pixel sizes are refused with a message naming the key); a
``unit`` other than ``"mm"`` (``"um"``, ``"µm"``, ``"nm"``, ``"m"``) is
converted to millimetres, never read as mm (the map's ``meta`` records
``converted_from_unit``). The standard XResolution/YResolution tags are
written too (pixels per centimetre, ResolutionUnit = centimetre), so image viewers and GIS or
metrology tools show the scale; they are rationals and so only approximate the
pixel size, which is why the JSON copy is the one read back.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import tifffile
from pydantic import Field

from lumiform._checks import check_memory, check_positive, shape_str
from lumiform._schema import FileModel, PositivePair, Whole, validate_file
from lumiform.errors import InputError
from lumiform.io._atomic import atomic_file
from lumiform.io.images import _read_bytes
from lumiform.types import HeightMap

__all__ = ["HEIGHTMAP_FORMAT", "read_heightmap_tiff", "write_heightmap_tiff"]

HEIGHTMAP_FORMAT = "lumiform-heightmap"
"""Value of ``format`` in the ImageDescription JSON."""

_VERSION = 1
_MM_PER_UNIT = {2: 25.4, 3: 10.0}  # TIFF ResolutionUnit: 2 = inch, 3 = centimetre
#: Millimetres per height unit a lumiform description may state.
Z_UNITS_MM = {"mm": 1.0, "um": 1e-3, "µm": 1e-3, "nm": 1e-6, "m": 1e3}


class _Description(FileModel):
    """The ImageDescription JSON of a lumiform height-map TIFF."""

    format: str
    format_version: Whole
    unit: Literal["mm", "um", "µm", "nm", "m"] = "mm"
    pixel_size_mm: PositivePair | None = None
    meta: dict[str, Any] = Field(default_factory=dict)


def _json_plain(value: Any, where: str) -> Any:
    """Convert `value` to JSON-ready plain Python (numpy scalars/arrays included)."""
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise InputError(
                    f"`{where}` has the key {key!r}; height-map metadata keys must be strings."
                )
            out[key] = _json_plain(item, f"{where}[{key!r}]")
        return out
    if isinstance(value, np.ndarray):
        return _json_plain(value.tolist(), where)
    if isinstance(value, np.generic):
        return _json_plain(value.item(), where)
    if isinstance(value, list | tuple):
        return [_json_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise InputError(
        f"`{where}` is a {type(value).__name__}, which cannot be stored in the TIFF "
        "metadata. Use str, int, float, bool, None, or lists and dicts of them."
    )


def write_heightmap_tiff(path: str | os.PathLike[str], heightmap: HeightMap) -> None:
    """Write a height map as a 32-bit float TIFF, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.tif``/``.tiff`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm (NaN = invalid), pixel size and meta. Heights are stored
        as ``float32`` (about 7 significant digits: 10 nm at 100 mm); the pixel
        size and meta are kept exactly.

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap, its meta cannot be stored as JSON,
        `path` does not end in ``.tif``/``.tiff``, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> z = np.array([[0.0, 0.5], [np.nan, 1.25]])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_heightmap_tiff(pathlib.Path(d) / "z.tif", HeightMap(z, (0.02, 0.025)))
    ...     back = read_heightmap_tiff(pathlib.Path(d) / "z.tif")
    >>> back.z_mm.tolist(), back.pixel_size_mm
    ([[0.0, 0.5], [nan, 1.25]], (0.02, 0.025))
    """
    if not isinstance(heightmap, HeightMap):
        raise InputError(
            f"`heightmap` must be a lumiform.types.HeightMap; got {type(heightmap).__name__}. "
            "Wrap the array: HeightMap(z_mm, pixel_size_mm)."
        )
    target = Path(path)
    if target.suffix.lower() not in (".tif", ".tiff"):
        raise InputError(f"height-map files are TIFF; {target} must end in .tif or .tiff.")
    dx, dy = heightmap.pixel_size_mm
    description = json.dumps(
        {
            "format": HEIGHTMAP_FORMAT,
            "format_version": _VERSION,
            "unit": "mm",
            "pixel_size_mm": [dx, dy],
            "meta": _json_plain(heightmap.meta, "heightmap.meta"),
        }
    )
    z32 = np.ascontiguousarray(heightmap.z_mm, dtype=np.float32)
    with atomic_file(target) as fh:
        tifffile.imwrite(
            fh,
            z32,
            description=description,
            metadata=None,
            resolution=(10.0 / dx, 10.0 / dy),
            resolutionunit=tifffile.RESUNIT.CENTIMETER,
            software="lumiform",
        )


def _unreadable(p: Path, reason: str) -> InputError:
    return InputError(
        f"cannot read height map {p}: {reason}. Check that it is a complete single-page "
        "TIFF (write it again if it was truncated)."
    )


def read_heightmap_tiff(
    path: str | os.PathLike[str], *, pixel_size_mm: tuple[float, float] | None = None
) -> HeightMap:
    """Read a height-map TIFF.

    Parameters
    ----------
    path : str or os.PathLike
        A TIFF written by :func:`write_heightmap_tiff`, or any single-channel
        TIFF (its first page) of heights in millimetres.
    pixel_size_mm : tuple of float, keyword-only, optional
        ``(dx, dy)`` in mm. Overrides the file's pixel size when given. Without
        it the pixel size comes from lumiform's metadata, else from the
        XResolution/YResolution tags (inch or centimetre units).

    Returns
    -------
    lumiform.types.HeightMap
        Heights as stored (``float32`` for lumiform files; other real dtypes
        are promoted as HeightMap does), NaN where invalid, and lumiform's meta
        (empty for foreign files).

    Raises
    ------
    InputError
        If the file is missing, truncated or not a TIFF, holds more than one
        channel or infinite values, or states no pixel size and `pixel_size_mm`
        is not given.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> import tifffile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = pathlib.Path(d) / "foreign.tif"
    ...     tifffile.imwrite(p, np.zeros((2, 2), np.float32), resolution=(200, 200),
    ...                      resolutionunit="CENTIMETER")
    ...     read_heightmap_tiff(p).pixel_size_mm
    (0.05, 0.05)
    """
    p = Path(path)
    data = _read_bytes(p, "height-map file")
    if len(data) == 0:
        raise _unreadable(p, "the file is empty")
    try:
        with tifffile.TiffFile(io.BytesIO(data)) as tif:
            if not tif.pages:
                raise _unreadable(p, "it holds no image")
            page = tif.pages.first
            itemsize = 8 if page.dtype is None else max(page.dtype.itemsize, 8)
            check_memory(
                2.0 * float(np.prod(page.shape)) * itemsize,
                f"reading height map {p} ({'x'.join(str(n) for n in page.shape)} values)",
                "check the file (its header states that size)",
            )
            z = page.asarray()
            description = page.description or ""
            x_tag = page.tags.get("XResolution")
            y_tag = page.tags.get("YResolution")
            unit = int(page.resolutionunit)
            x_res = _rational(x_tag.value) if x_tag is not None else None
            y_res = _rational(y_tag.value) if y_tag is not None else None
    except InputError:
        raise
    except Exception as err:  # tifffile raises many exception types for damaged files
        raise _unreadable(p, f"{type(err).__name__}: {err}") from err
    if z.ndim != 2:
        raise InputError(
            f"height map {p} has shape {shape_str(z.shape)}; a height map is one channel "
            "(H, W). Save a single-channel TIFF."
        )
    if z.dtype.kind not in "fiu":
        raise InputError(f"height map {p} holds {z.dtype} values; expected real numbers.")
    info = _lumiform_description(description)
    meta: dict[str, Any] = {}
    size: tuple[float, float] | None = None
    if info is not None:
        version = info.get("format_version")
        if version != _VERSION:
            raise InputError(
                f"height map {p} has lumiform format_version {version!r}; this lumiform reads "
                f"version {_VERSION}. Upgrade lumiform (or write the file again)."
            )
        head = validate_file(
            _Description,
            info,
            source=f"height map {p} (its ImageDescription metadata)",
        )
        meta, size = dict(head.meta), head.pixel_size_mm
        if head.unit != "mm":
            z = z * Z_UNITS_MM[head.unit]
            meta["converted_from_unit"] = head.unit
    if size is None and unit in _MM_PER_UNIT and x_res and y_res:
        size = (_MM_PER_UNIT[unit] / x_res, _MM_PER_UNIT[unit] / y_res)
    if pixel_size_mm is not None:
        try:
            dx, dy = pixel_size_mm
        except (TypeError, ValueError):
            raise InputError(
                f"`pixel_size_mm` must be a pair (dx, dy) in mm; got {pixel_size_mm!r}."
            ) from None
        size = (check_positive(dx, "pixel_size_mm[0]"), check_positive(dy, "pixel_size_mm[1]"))
    if size is None:
        raise InputError(
            f"height map {p} does not state its pixel size (no lumiform metadata and no "
            "resolution tags in inch or centimetre). Save it with its resolution tags (or as "
            "x3p, SDF or .gwy, which carry the spacing); from Python, pass "
            "pixel_size_mm=(dx, dy) in mm."
        )
    if np.isinf(z).any():
        raise InputError(
            f"height map {p} holds {int(np.isinf(z).sum())} infinite values; mark invalid "
            "pixels with NaN instead."
        )
    try:
        return HeightMap(z, size, meta)
    except InputError as err:
        raise InputError(f"height map {p}: {err}") from err


def _rational(value: Any) -> float | None:
    """Convert a TIFF RATIONAL ``(num, den)`` (or a number) as float; None if undefined."""
    try:
        if isinstance(value, tuple):
            num, den = value
            return float(num) / float(den) if den else None
        return float(value)
    except (TypeError, ValueError):
        return None


def _lumiform_description(description: str) -> dict[str, Any] | None:
    """Parse our JSON ImageDescription; None for foreign descriptions."""
    try:
        info = json.loads(description)
    except ValueError:
        return None
    if isinstance(info, dict) and info.get("format") == HEIGHTMAP_FORMAT:
        return info
    return None
