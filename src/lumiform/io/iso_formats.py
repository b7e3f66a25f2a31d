"""Height maps in the ISO exchange formats: x3p (ISO 25178-72) and SDF (ISO 25178-71).

* ``.x3p`` — XML 3D surface profile, through ``x3pio``. Heights and increments
  are stored in **metres** as ``float64`` (the standard's unit); invalid pixels
  are the x3p validity mask (NaN). Reading checks the MD5 checksums, so a
  damaged file is an :class:`~lumiform.errors.InputError`.
* ``.sdf`` — surface data file (binary), through ``sdfio``, metres as
  ``float64``, NaN for invalid pixels.

Both are written **row 0 first**, the order of the map in memory, of lumiform's
``.tiff`` and ``.gwy`` and of what Gwyddion 2.62, surfalize and MountainsMap show
as the top of the image, so a map looks the same in every format (checked with
Gwyddion's own reader in ``tests/test_io_gwyddion.py``). SDF is written in the
``bISO-1.0`` revision, the one Gwyddion 2.62 opens (``bISO-2.0`` it does not
recognise); its invalid points carry the ISO sentinel (the most negative
``float64``), which Gwyddion 2.62 shows as a value, not as a hole — prefer x3p or
``.gwy`` for maps with holes. The x3p record 2 names lumiform as the software and
carries a creation date and a calibration date: ``meta["calibration_date"]`` (ISO
8601) when the map has one, else the creation date.
Converting mm ↔ m can change a ``float64`` height by one unit in the last place;
the pixel size is rounded to 15 significant digits on reading, which undoes
that rounding for any pixel size given with up to 15 digits. Files come back
with ``meta = {"source": <path>}``.
"""

from __future__ import annotations

import io
import os
from datetime import UTC, datetime
from importlib import metadata as _metadata
from pathlib import Path

import numpy as np

from lumiform.errors import InputError
from lumiform.io._atomic import atomic_write_bytes
from lumiform.io._format_helpers import (
    _check_heightmap,
    _check_suffix,
    _heightmap_from_file,
    _mm_from_m,
    _optional,
    _unreadable,
)
from lumiform.io.images import _read_bytes
from lumiform.types import HeightMap

__all__ = [
    "read_heightmap_sdf",
    "read_heightmap_x3p",
    "write_heightmap_sdf",
    "write_heightmap_x3p",
]


def _version() -> str:
    try:
        return _metadata.version("lumiform")
    except _metadata.PackageNotFoundError:  # a source tree without installation
        return "0+unknown"


def _calibration_date(hm: HeightMap, default: datetime) -> datetime:
    """``meta["calibration_date"]`` as a datetime (UTC if it has no zone), else `default`."""
    text = hm.meta.get("calibration_date")
    if text is None:
        return default
    try:
        when = datetime.fromisoformat(str(text))
    except ValueError:
        raise InputError(
            f"the height map's meta['calibration_date'] = {text!r} is not an ISO 8601 date "
            "(such as '2026-03-01T12:00:00+00:00'); fix or remove it."
        ) from None
    return when if when.tzinfo else when.replace(tzinfo=UTC)


def write_heightmap_x3p(path: str | os.PathLike[str], heightmap: HeightMap, /) -> None:
    """Write a height map as an ISO 25178-72 ``.x3p`` file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.x3p`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm, NaN = invalid. Stored in metres as ``float64``, row 0
        first; ``meta["calibration_date"]`` (ISO 8601 text) becomes the
        calibration date, else the creation date does.

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap, `path` does not end in ``.x3p``,
        ``x3pio`` is not installed, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> hm = HeightMap(np.array([[0.0, 1.5], [np.nan, 0.25]]), (0.02, 0.025))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_heightmap_x3p(pathlib.Path(d) / "z.x3p", hm)
    ...     back = read_heightmap_x3p(pathlib.Path(d) / "z.x3p")
    >>> back.z_mm.tolist(), back.pixel_size_mm
    ([[0.0, 1.5], [nan, 0.25]], (0.02, 0.025))
    """
    hm = _check_heightmap(heightmap)
    target = _check_suffix(path, (".x3p",), "x3p")
    x3pio = _optional("x3pio", "x3pio", "writing .x3p")
    dx, dy = hm.pixel_size_mm
    z_m = np.asarray(hm.z_mm, dtype=np.float64) / 1000.0
    now = datetime.now(UTC)
    metadata = x3pio.Metadata.for_software("lumiform", _version(), date=now)
    metadata.calibration_date = _calibration_date(hm, now)
    buffer = io.BytesIO()
    try:
        x3pio.write(buffer, z_m, x_scale=dx / 1000.0, y_scale=dy / 1000.0, metadata=metadata)
    except x3pio.X3pError as err:
        raise InputError(f"cannot encode {target} as x3p: {err}.") from err
    atomic_write_bytes(target, buffer.getvalue())


def read_heightmap_x3p(path: str | os.PathLike[str], /) -> HeightMap:
    """Read a surface from an ISO 25178-72 ``.x3p`` file.

    Parameters
    ----------
    path : str or os.PathLike
        An x3p surface on a regular grid (its first layer is read).

    Returns
    -------
    lumiform.types.HeightMap
        Heights in mm (``float64``), NaN where the file marks points invalid,
        row 0 = the file's first row; ``meta["calibration_date"]`` if the file has one.

    Raises
    ------
    InputError
        If the file is missing, not an x3p file, damaged (an MD5 checksum does
        not match), not a regular-grid surface, or ``x3pio`` is not installed.
    """
    p = Path(path)
    data = _read_bytes(p, "x3p file")
    x3pio = _optional("x3pio", "x3pio", "reading .x3p")
    try:
        x3p = x3pio.read(io.BytesIO(data))
    except x3pio.X3pChecksumError as err:
        raise InputError(
            f"x3p file {p} is damaged: {err}. It was changed or truncated after it was "
            "written; export it again from the source."
        ) from err
    except Exception as err:  # x3pio raises X3pFormatError, zip and XML errors
        raise _unreadable(p, "x3p file", f"{type(err).__name__}: {err}") from err
    if not isinstance(x3p, x3pio.Surface) or not x3p.is_regular_grid:
        raise InputError(
            f"x3p file {p} holds a {type(x3p).__name__.lower()}, not a surface on a regular "
            "grid; only regular-grid surfaces are height maps."
        )
    layer = x3p.layers[0]
    dx_m, dy_m = layer.spacing
    z_mm = np.asarray(layer.z, dtype=np.float64) * 1000.0
    meta: dict[str, object] = {"source": str(p)}
    calibrated = getattr(x3p.metadata, "calibration_date", None) if x3p.metadata else None
    if calibrated is not None:
        meta["calibration_date"] = calibrated.isoformat()
    return _heightmap_from_file(p, z_mm, (_mm_from_m(dx_m), _mm_from_m(dy_m)), meta)


def write_heightmap_sdf(path: str | os.PathLike[str], heightmap: HeightMap, /) -> None:
    """Write a height map as a binary ISO 25178-71 ``.sdf`` file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.sdf`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm, NaN = invalid. Stored in metres as ``float64`` in the
        ``bISO-1.0`` revision, row 0 first (at most 65 535 points per row).

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap, `path` does not end in ``.sdf``,
        ``sdfio`` is not installed, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> hm = HeightMap(np.array([[0.0, 1.5], [np.nan, 0.25]]), (0.02, 0.025))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_heightmap_sdf(pathlib.Path(d) / "z.sdf", hm)
    ...     back = read_heightmap_sdf(pathlib.Path(d) / "z.sdf")
    >>> back.z_mm.tolist(), back.pixel_size_mm
    ([[0.0, 1.5], [nan, 0.25]], (0.02, 0.025))
    """
    hm = _check_heightmap(heightmap)
    target = _check_suffix(path, (".sdf",), "SDF")
    sdfio = _optional("sdfio", "sdfio", "writing .sdf")
    dx, dy = hm.pixel_size_mm
    z_m = np.asarray(hm.z_mm, dtype=np.float64) / 1000.0
    metadata = sdfio.Metadata(revision=sdfio.Revision.ISO_1_0, manufacturer_id="lumiform")
    buffer = io.BytesIO()
    try:
        sdfio.write(
            buffer,
            z_m,
            x_scale=dx / 1000.0,
            y_scale=dy / 1000.0,
            format=sdfio.FileFormat.BINARY,
            metadata=metadata,
        )
    except sdfio.SdfError as err:
        raise InputError(f"cannot encode {target} as SDF: {err}.") from err
    atomic_write_bytes(target, buffer.getvalue())


def read_heightmap_sdf(path: str | os.PathLike[str], /) -> HeightMap:
    """Read a height map from an ISO 25178-71 ``.sdf`` file (ASCII or binary).

    Parameters
    ----------
    path : str or os.PathLike
        An SDF file of heights in metres.

    Returns
    -------
    lumiform.types.HeightMap
        Heights in mm (``float64``), NaN where invalid, row 0 = the file's first profile.

    Raises
    ------
    InputError
        If the file is missing, truncated or not SDF, or ``sdfio`` is not installed.
    """
    p = Path(path)
    data = _read_bytes(p, "SDF file")
    sdfio = _optional("sdfio", "sdfio", "reading .sdf")
    try:
        sdf = sdfio.read(io.BytesIO(data))
    except Exception as err:  # SdfFormatError, and decoding errors of damaged files
        raise _unreadable(p, "SDF file", f"{type(err).__name__}: {err}") from err
    z_mm = np.asarray(sdf.data, dtype=np.float64) * 1000.0
    size = (_mm_from_m(sdf.header.x_scale), _mm_from_m(sdf.header.y_scale))
    return _heightmap_from_file(p, z_mm, size, {"source": str(p)})
