"""Height maps as text: ``x y z`` point lists that Gwyddion imports, in metres.

Both ``.csv`` and ``.xyz`` are written as one point per valid pixel, ``x`` =
column · dx, ``y`` = row · dy (row 0 = the top of the image, as the map in
memory, ``.tiff``, ``.gwy`` and Gwyddion's display), ``z`` the height, all in
metres — the layout of Gwyddion's "XYZ data" import, which reads both files
without a dialog: a map without holes comes in as a data field on the same grid
as the ``.gwy`` of the map, one with holes as XYZ points (Gwyddion keeps
incomplete grids as point sets; checked in ``tests/test_io_gwyddion.py``).
Invalid pixels are left out. One ``#`` header line (Gwyddion's import skips one
line) carries lumiform's pixel size, shape and ``meta`` (as JSON). Values are
the shortest decimals of the metre values, so a map reads back to within one unit
in the last place of its mm heights (the mm ↔ m conversion). The header line
(shortened here) ends with ``shape: H,W; meta: {…}``::

    # format: lumiform-xyz; format_version: 2; unit: m; pixel_size_mm: 0.02,0.025; …
    0.0 0.0 1.25e-07
    2e-05 0.0 1.5e-07
    ...

The CSV is the same with commas.

Version 1 files (mm; the CSV a grid of ``H`` rows of ``W`` heights, the XYZ
centred with y up) are still read. A file without lumiform's header (from another
tool) is read as before: a grid CSV, or ``x y z`` in mm with y up, the grid taken
from the spacing of the distinct ``x`` and ``y`` (unless ``# unit: m`` says metres).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from lumiform.errors import InputError
from lumiform.io._atomic import atomic_write_bytes
from lumiform.io._format_helpers import (
    _check_heightmap,
    _check_suffix,
    _heightmap_from_file,
    _unreadable,
)
from lumiform.io.heightmap import _json_plain
from lumiform.io.images import _read_bytes
from lumiform.types import HeightMap

__all__ = [
    "read_heightmap_csv",
    "read_heightmap_xyz",
    "write_heightmap_csv",
    "write_heightmap_xyz",
]


_CSV_FORMAT = "lumiform-heightmap-csv"


_XYZ_FORMAT = "lumiform-xyz"


_VERSION = 2  # version 1: mm, CSV as a grid and XYZ centred with y up (still read)


def _header_lines(fmt: str, hm: HeightMap) -> list[str]:
    """The header: one ``#`` line (Gwyddion's XYZ import skips one line only)."""
    dx, dy = hm.pixel_size_mm
    H, W = hm.shape
    try:
        meta = json.dumps(_json_plain(hm.meta, "heightmap.meta"))
    except InputError as err:  # the shared checker names the TIFF metadata
        raise InputError(str(err).replace("the TIFF metadata", f"the {fmt} header")) from err
    fields = [
        f"format: {fmt}",
        f"format_version: {_VERSION}",
        "unit: m",
        f"pixel_size_mm: {dx!r},{dy!r}",
        f"shape: {H},{W}",
        f"meta: {meta}",  # last: JSON may hold "; "
    ]
    return ["# " + "; ".join(fields)]


def _header_fields(content: str) -> list[tuple[str, str]]:
    """``key: value`` pairs of one header line (a version-2 line holds several)."""
    if not (content.startswith("format:") and "; " in content):
        key, sep, value = content.partition(":")
        return [(key.strip(), value.strip())] if sep else []
    head, sep, meta = content.partition("; meta: ")
    pairs = []
    for part in head.split("; "):
        key, colon, value = part.partition(":")
        if colon:
            pairs.append((key.strip(), value.strip()))
    if sep:
        pairs.append(("meta", meta.strip()))
    return pairs


def _parse_header(p: Path, text: str, what: str) -> tuple[dict[str, str], list[str]]:
    """Split ``# key: value`` header lines from the data lines."""
    header: dict[str, str] = {}
    body: list[str] = []
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            header.update(_header_fields(stripped[1:].strip()))
        else:
            body.append(stripped)
    version = header.get("format_version", "1")
    if version not in ("1", str(_VERSION)):
        raise InputError(
            f"{what} {p} has format_version {version!r}; this lumiform reads versions 1 and "
            f"{_VERSION}. Upgrade lumiform (or write the file again)."
        )
    unit = header.get("unit", "mm")
    if unit not in ("mm", "m"):
        raise InputError(
            f"{what} {p} states unit {unit!r}; lumiform reads heights in mm or m. Convert the "
            "file (or fix its '# unit:' line)."
        )
    header["format_version"] = version
    header["unit"] = unit
    return header, body


def _pair(p: Path, header: dict[str, str], key: str, kind: type, what: str) -> tuple[Any, Any]:
    try:
        a, b = (kind(v) for v in header[key].split(","))
    except (ValueError, TypeError):
        raise InputError(
            f"{what} {p} has a malformed '# {key}:' line ({header[key]!r}); expected two "
            "comma-separated numbers."
        ) from None
    return a, b


def _meta(p: Path, header: dict[str, str], what: str) -> dict[str, Any]:
    if "meta" not in header:
        return {}
    try:
        meta = json.loads(header["meta"])
    except json.JSONDecodeError as err:
        raise InputError(f"{what} {p} has a '# meta:' line that is not JSON: {err}.") from err
    return dict(meta) if isinstance(meta, dict) else {}


def _decode_text(p: Path, data: bytes, what: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise _unreadable(p, what, f"it is not UTF-8 text ({err})") from err


def write_heightmap_csv(path: str | os.PathLike[str], heightmap: HeightMap, /) -> None:
    """Write the valid pixels as ``x,y,z`` rows in metres (module docstring), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.csv`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm; one row per valid pixel (row order) in metres, shortest
        decimals; pixel size, shape and meta in the header.

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap, its meta is not JSON-ready, `path`
        does not end in ``.csv``, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> hm = HeightMap(np.array([[0.0, 1.5], [np.nan, 0.25]]), (0.02, 0.025))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_heightmap_csv(pathlib.Path(d) / "z.csv", hm)
    ...     print((pathlib.Path(d) / "z.csv").read_text().splitlines()[-3:])
    ['0.0,0.0,0.0', '2e-05,0.0,0.0015', '2e-05,2.5e-05,0.00025']
    """
    hm = _check_heightmap(heightmap)
    target = _check_suffix(path, (".csv",), "CSV")
    lines = [*_header_lines(_CSV_FORMAT, hm), *_point_lines(hm, ",")]
    atomic_write_bytes(target, ("\n".join(lines) + "\n").encode("utf-8"))


def _point_lines(hm: HeightMap, sep: str) -> list[str]:
    """One ``x y z`` line in metres per valid pixel, row 0 first (module docstring)."""
    rows, cols = np.nonzero(hm.mask)
    dx, dy = hm.pixel_size_mm
    x = (cols * (dx / 1000.0)).tolist()
    y = (rows * (dy / 1000.0)).tolist()
    z = (np.asarray(hm.z_mm, dtype=np.float64)[rows, cols] / 1000.0).tolist()
    return [f"{a!r}{sep}{b!r}{sep}{c!r}" for a, b, c in zip(x, y, z, strict=True)]


def _read_points(p: Path, header: dict[str, str], body: list[str], what: str) -> HeightMap:
    """A version-2 point list back on its grid (module docstring)."""
    dx, dy = _pair(p, header, "pixel_size_mm", float, what)
    H, W = _pair(p, header, "shape", int, what)
    xyz = _parse_points(p, body, what, "m")
    col_f = xyz[:, 0] / (dx / 1000.0)
    row_f = xyz[:, 1] / (dy / 1000.0)
    z = _place(p, xyz[:, 2] * 1000.0, row_f, col_f, (H, W), (dx, dy), what)
    return _heightmap_from_file(p, z, (float(dx), float(dy)), _meta(p, header, what))


def _parse_points(p: Path, lines: list[str], what: str, unit: str) -> np.ndarray:
    points = []
    for number, line in enumerate(lines, start=1):
        fields = line.replace(",", " ").split()
        try:
            if len(fields) != 3:
                raise ValueError
            points.append([float(v) for v in fields])
        except ValueError:
            raise InputError(
                f"{what} {p}: data line {number} is not three numbers x y z "
                f"({line[:60]!r}). Write one 'x y z' point in {unit} per line."
            ) from None
    xyz = np.array(points, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(xyz).all():
        raise _unreadable(p, what, "it holds NaN or infinite coordinates; list valid points only")
    return xyz


def _place(
    p: Path,
    z_mm: np.ndarray,
    row_f: np.ndarray,
    col_f: np.ndarray,
    shape: tuple[int, int],
    size_mm: tuple[float, float],
    what: str,
) -> np.ndarray:
    """Heights onto the pixels their fractional (row, col) name; NaN elsewhere."""
    H, W = shape
    col, row = np.rint(col_f).astype(np.int64), np.rint(row_f).astype(np.int64)
    off_grid = (np.abs(col_f - col) > 1e-6) | (np.abs(row_f - row) > 1e-6)
    off_grid |= (col < 0) | (col >= W) | (row < 0) | (row >= H)
    if off_grid.any():
        i = int(np.flatnonzero(off_grid)[0])
        raise InputError(
            f"{what} {p}: point {i + 1} is not on the {H}×{W} grid of pixel size "
            f"({size_mm[0]!r}, {size_mm[1]!r}) mm. Pass the right pixel_size_mm."
        )
    flat = row * W + col
    if np.unique(flat).size != flat.size:
        raise InputError(
            f"{what} {p} has two points on one pixel; the points are not a height map on a "
            "grid of that pixel size. Pass a smaller pixel_size_mm or resample the points."
        )
    z = np.full(H * W, np.nan)
    z[flat] = z_mm
    return z.reshape(H, W)


def read_heightmap_csv(
    path: str | os.PathLike[str], /, *, pixel_size_mm: tuple[float, float] | None = None
) -> HeightMap:
    """Read a grid CSV of heights in mm (lumiform's layout, or a bare grid).

    Parameters
    ----------
    path : str or os.PathLike
        Comma-separated heights in mm, one image row per line (row 0 = top),
        ``nan`` or an empty cell for invalid pixels, after optional ``#`` lines.
    pixel_size_mm : tuple of float, keyword-only, optional
        ``(dx, dy)`` in mm; required when the file has no ``# pixel_size_mm:``
        line, and overrides it otherwise.

    Returns
    -------
    lumiform.types.HeightMap
        Heights as ``float64``, NaN where invalid, meta from the header.

    Raises
    ------
    InputError
        If the file is missing, not text, has rows of different lengths or a
        non-number, states a unit other than mm, its shape line disagrees with
        the grid, or no pixel size is known.
    """
    p = Path(path)
    what = "height-map CSV"
    header, body = _parse_header(p, _decode_text(p, _read_bytes(p, what), what), what)
    if header["format_version"] == str(_VERSION):
        hm = _read_points(p, header, body, what)
        return hm if pixel_size_mm is None else HeightMap(hm.z_mm, pixel_size_mm, hm.meta)
    if not body:
        raise _unreadable(p, what, "it holds no rows of heights")
    rows = []
    for number, line in enumerate(body, start=1):
        try:
            rows.append([float(v) if v.strip() else np.nan for v in line.split(",")])
        except ValueError:
            raise InputError(
                f"{what} {p}: data row {number} holds a value that is not a number "
                f"({line[:60]!r}). Use numbers in mm and 'nan' for invalid pixels."
            ) from None
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise _unreadable(p, what, f"its rows have different lengths {sorted(widths)}")
    z = np.array(rows, dtype=np.float64)
    if "shape" in header:
        shape = _pair(p, header, "shape", int, what)
        if shape != z.shape:
            raise _unreadable(
                p, what, f"the header states shape {shape} but the grid is {z.shape}"
            )
    size = _resolve_size(p, header, pixel_size_mm, what)
    return _heightmap_from_file(p, z, size, _meta(p, header, what))


def _resolve_size(
    p: Path, header: dict[str, str], given: tuple[float, float] | None, what: str
) -> tuple[float, float]:
    if given is not None:
        try:
            dx, dy = (float(v) for v in given)
        except (TypeError, ValueError):
            raise InputError(
                f"`pixel_size_mm` must be a pair (dx, dy) in mm; got {given!r}."
            ) from None
        return dx, dy
    if "pixel_size_mm" in header:
        dx, dy = _pair(p, header, "pixel_size_mm", float, what)
        return float(dx), float(dy)
    raise InputError(
        f"{what} {p} does not state its pixel size (no '# pixel_size_mm:' line). "
        "Pass pixel_size_mm=(dx, dy) in mm."
    )


def write_heightmap_xyz(path: str | os.PathLike[str], heightmap: HeightMap, /) -> None:
    """Write the valid pixels as ``x y z`` lines in metres (module docstring), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.xyz`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm; one line per valid pixel in row order, ``x = column · dx``,
        ``y = row · dy`` and ``z`` in metres, shortest decimals.

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap, its meta is not JSON-ready, `path`
        does not end in ``.xyz``, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> hm = HeightMap(np.array([[0.0, 1.5], [np.nan, 0.25]]), (0.02, 0.025))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_heightmap_xyz(pathlib.Path(d) / "z.xyz", hm)
    ...     print((pathlib.Path(d) / "z.xyz").read_text().splitlines()[-1])
    2e-05 2.5e-05 0.00025
    """
    hm = _check_heightmap(heightmap)
    target = _check_suffix(path, (".xyz",), "XYZ")
    lines = [*_header_lines(_XYZ_FORMAT, hm), *_point_lines(hm, " ")]
    atomic_write_bytes(target, ("\n".join(lines) + "\n").encode("utf-8"))


def _grid_spacing(values: np.ndarray) -> float | None:
    distinct = np.unique(values)
    if distinct.size < 2:
        return None
    return float(np.diff(distinct).min())


def read_heightmap_xyz(
    path: str | os.PathLike[str], /, *, pixel_size_mm: tuple[float, float] | None = None
) -> HeightMap:
    """Read ``x y z`` lines in mm back onto a grid.

    Parameters
    ----------
    path : str or os.PathLike
        Whitespace- or comma-separated ``x y z`` in mm, x right and y up; ``#``
        lines are the header.
    pixel_size_mm : tuple of float, keyword-only, optional
        ``(dx, dy)`` in mm, overriding the header or the spacing of the points.

    Returns
    -------
    lumiform.types.HeightMap
        Heights as ``float64``; grid pixels without a point are NaN.

    Raises
    ------
    InputError
        If the file is missing, not text, a line is not three numbers, two
        points fall on one pixel, a point is off the grid, or the grid cannot be
        found (fewer than two distinct x or y without a pixel size).
    """
    p = Path(path)
    what = "XYZ file"
    header, body = _parse_header(p, _decode_text(p, _read_bytes(p, what), what), what)
    if header["format_version"] == str(_VERSION) and "shape" in header:
        hm = _read_points(p, header, body, what)
        return hm if pixel_size_mm is None else HeightMap(hm.z_mm, pixel_size_mm, hm.meta)
    xyz = _parse_points(p, body, what, header["unit"])
    if header["unit"] == "m":
        xyz = xyz * 1000.0
    if pixel_size_mm is None and "pixel_size_mm" not in header:
        dx_found = _grid_spacing(xyz[:, 0]) if len(xyz) else None
        dy_found = _grid_spacing(xyz[:, 1]) if len(xyz) else None
        if dx_found is None or dy_found is None:
            raise InputError(
                f"{what} {p} has no '# pixel_size_mm:' line and too few distinct x or y "
                "values to find the grid. Pass pixel_size_mm=(dx, dy) in mm."
            )
        pixel_size_mm = (dx_found, dy_found)
    dx, dy = _resolve_size(p, header, pixel_size_mm, what)
    if "shape" in header:
        H, W = _pair(p, header, "shape", int, what)
        col_f = xyz[:, 0] / dx + (W - 1) / 2.0
        row_f = (H - 1) / 2.0 - xyz[:, 1] / dy
    else:
        if len(xyz) == 0:
            raise _unreadable(p, what, "it holds no points and no '# shape:' line")
        col_f = (xyz[:, 0] - xyz[:, 0].min()) / dx
        row_f = (xyz[:, 1].max() - xyz[:, 1]) / dy
        H, W = int(np.rint(row_f.max())) + 1, int(np.rint(col_f.max())) + 1
    z = _place(p, xyz[:, 2], row_f, col_f, (H, W), (dx, dy), what)
    return _heightmap_from_file(p, z, (dx, dy), _meta(p, header, what))
