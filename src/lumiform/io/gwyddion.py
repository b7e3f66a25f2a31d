"""Height maps as Gwyddion native files (``.gwy``), through ``gwyfile`` (MIT).

Read: one channel (the first, or ``channel=``), lengths in m/mm/um/nm converted
to mm, other units refused; the channel's mask marks invalid pixels (NaN); the
map comes back with ``meta = {"source": <path>, "channel": N, "title": <title>}``.
Written: one channel ``"Height"`` in metres as ``float64``, invalid pixels
stored as 0 and masked (Gwyddion files hold finite numbers only). Gwyddion
stores rows from the top of the image down (its y axis points down), as
lumiform does, so rows are neither flipped on writing nor on reading.
"""

from __future__ import annotations

import io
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
    _optional,
    _unreadable,
)
from lumiform.io.images import _read_bytes
from lumiform.types import HeightMap

__all__ = ["read_heightmap_gwy", "write_heightmap_gwy"]


# Length units Gwyddion may state, as mm per unit. Gwyddion itself stores the
# base unit ("m") and folds any prefix into the numbers; prefixed forms come
# from other writers.
_GWY_LENGTH_MM = {"m": 1000.0, "mm": 1.0, "um": 1e-3, "µm": 1e-3, "\u03bcm": 1e-3, "nm": 1e-6}


_GWY_UNIT_FIX = (
    "Set the channel's units to metres in Gwyddion (Data Process → Basic Operations → "
    "Dimensions and Units) and save it again"
)


def _gwy_unit_mm(p: Path, field: Any, key: str, what: str) -> float:
    """Millimetres per unit of a data field's ``si_unit_xy``/``si_unit_z``."""
    unit = field.get(key)
    unitstr = unit.get("unitstr", "") if isinstance(unit, dict) else ""
    factor = _GWY_LENGTH_MM.get(str(unitstr).strip())
    if factor is None:
        stated = f"unit {unitstr!r}" if unitstr else "no unit"
        raise InputError(
            f"Gwyddion file {p}: the {what} have {stated}; lumiform reads lengths in "
            f"{', '.join(repr(u) for u in ('m', 'mm', 'um', 'nm'))} only. {_GWY_UNIT_FIX}."
        )
    return factor


def _gwy_channels(container: Any) -> dict[int, str]:
    """Channel id → title of every data field ``/N/data`` in a container, by id."""
    channels = {}
    for key, value in container.items():
        parts = key.split("/")
        if len(parts) == 3 and parts[0] == "" and parts[2] == "data" and parts[1].isdigit():
            if getattr(value, "name", None) == "GwyDataField":
                channels[int(parts[1])] = str(container.get(f"/{parts[1]}/data/title", ""))
    return dict(sorted(channels.items()))


def _gwy_pick(p: Path, channels: dict[int, str], channel: int | str | None) -> int:
    listing = ", ".join(f"{i} {t!r}" for i, t in channels.items())
    if not channels:
        raise InputError(f"Gwyddion file {p} holds no image channel (no /N/data data field).")
    if channel is None:
        return next(iter(channels))
    if isinstance(channel, bool) or not isinstance(channel, int | str):
        raise InputError(
            f"`channel` must be a channel number (int) or title (str); got "
            f"{type(channel).__name__}."
        )
    if isinstance(channel, int):
        if channel not in channels:
            raise InputError(f"Gwyddion file {p} has no channel {channel}; it has {listing}.")
        return channel
    matches = [i for i, t in channels.items() if t == channel]
    if len(matches) != 1:
        problem = "no channel titled" if not matches else "several channels titled"
        raise InputError(
            f"Gwyddion file {p} has {problem} {channel!r}; it has {listing}. Pass the "
            "channel number instead."
        )
    return matches[0]


def _gwy_array(p: Path, field: Any, what: str) -> np.ndarray:
    try:
        xres, yres = int(field["xres"]), int(field["yres"])
        values = np.asarray(field["data"], dtype=np.float64)
        if xres < 1 or yres < 1 or values.size != xres * yres:
            raise ValueError(f"{values.size} values for {yres}×{xres} pixels")
        return values.reshape(yres, xres)
    except (KeyError, TypeError, ValueError) as err:
        raise _unreadable(p, "Gwyddion file", f"its {what} is malformed ({err})") from err


def _gwy_size_mm(value: float, factor_mm: float) -> float:
    """A pixel size in mm, rounded to 15 significant digits (as :func:`_mm_from_m`)."""
    return float(f"{value * factor_mm:.15g}")


def write_heightmap_gwy(path: str | os.PathLike[str], heightmap: HeightMap, /) -> None:
    """Write a height map as a Gwyddion ``.gwy`` file (one channel), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.gwy`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm. Stored as channel 0 titled ``"Height"``, in metres as
        ``float64``, row 0 first (Gwyddion's rows run top to bottom, as
        lumiform's). Gwyddion files hold finite numbers only, so invalid pixels
        are stored as 0 and marked in the channel's mask (``/0/mask``, 1 =
        masked), which :func:`read_heightmap_gwy` turns back into NaN.

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap, `path` does not end in ``.gwy``,
        ``gwyfile`` is not installed, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> hm = HeightMap(np.array([[0.0, 1.5], [np.nan, 0.25]]), (0.02, 0.025))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_heightmap_gwy(pathlib.Path(d) / "z.gwy", hm)
    ...     back = read_heightmap_gwy(pathlib.Path(d) / "z.gwy")
    >>> back.z_mm.tolist(), back.pixel_size_mm
    ([[0.0, 1.5], [nan, 0.25]], (0.02, 0.025))
    """
    hm = _check_heightmap(heightmap)
    target = _check_suffix(path, (".gwy",), "Gwyddion")
    objects = _optional("gwyfile.objects", "gwyfile", "writing .gwy")
    dx, dy = hm.pixel_size_mm
    H, W = hm.shape
    valid = hm.mask
    z_m = np.where(valid, np.asarray(hm.z_mm, dtype=np.float64), 0.0) / 1000.0

    def field(data: np.ndarray, unit_z: str) -> Any:
        return objects.GwyDataField(
            np.ascontiguousarray(data, dtype=np.float64),
            xreal=W * dx / 1000.0,
            yreal=H * dy / 1000.0,
            si_unit_xy="m",
            si_unit_z=unit_z,
        )

    container = objects.GwyContainer()
    container["/0/data"] = field(z_m, "m")
    container["/0/data/title"] = "Height"
    if not valid.all():
        container["/0/mask"] = field((~valid).astype(np.float64), "")
    buffer = io.BytesIO()
    container.tofile(buffer)
    atomic_write_bytes(target, buffer.getvalue())


def read_heightmap_gwy(
    path: str | os.PathLike[str], /, *, channel: int | str | None = None
) -> HeightMap:
    """Read a height map from a Gwyddion ``.gwy`` file.

    Parameters
    ----------
    path : str or os.PathLike
        A Gwyddion native file (magic ``GWYP``).
    channel : int or str, keyword-only, optional
        The channel number ``N`` of its data field ``/N/data``, or its title.
        Default: the channel with the lowest number.

    Returns
    -------
    lumiform.types.HeightMap
        Heights in mm (``float64``); NaN where the channel's mask (``/N/mask``)
        marks a pixel (mask value > 0). Row 0 is the file's first row: Gwyddion
        stores rows from the top of the image down (its y axis points down), as
        lumiform does, so nothing is flipped. The pixel size is ``xreal/xres``
        and ``yreal/yres`` in mm, rounded to 15 significant digits. ``meta`` is
        ``{"source": <path>, "channel": N, "title": <title>}``.

    Raises
    ------
    InputError
        If the file is missing, not a Gwyddion file, truncated or malformed,
        has no such channel, a lateral or height unit is not a length (m, mm,
        um, nm; a channel without units is refused too), the mask does not fit
        the data, or ``gwyfile`` is not installed.
    """
    p = Path(path)
    what = "Gwyddion file"
    data = _read_bytes(p, what)
    gwyfile = _optional("gwyfile", "gwyfile", "reading .gwy")
    if data[:4] != b"GWYP":
        old = " (old GWYO format: save it again in Gwyddion 2)" if data[:4] == b"GWYO" else ""
        raise _unreadable(p, what, f"it does not start with the magic bytes GWYP{old}")
    # The top-level object states its size: check it, so a cut file is not read in part.
    end = data.find(b"\0", 4)
    if end < 0 or len(data) < end + 5:
        raise _unreadable(p, what, "it ends inside its header")
    stated = end + 5 + int.from_bytes(data[end + 1 : end + 5], "little")
    if len(data) != stated:
        raise _unreadable(p, what, f"it holds {len(data)} bytes, its header states {stated}")
    try:
        container = gwyfile.load(io.BytesIO(data))
    except Exception as err:  # struct, Unicode, Index and NotImplemented errors of bad files
        raise _unreadable(p, what, f"{type(err).__name__}: {err}") from err
    if getattr(container, "name", None) != "GwyContainer":
        raise _unreadable(p, what, "its top-level object is not a GwyContainer")
    channels = _gwy_channels(container)
    number = _gwy_pick(p, channels, channel)
    field = container[f"/{number}/data"]
    z = _gwy_array(p, field, f"channel {number}")
    xy_mm = _gwy_unit_mm(p, field, "si_unit_xy", f"lateral sizes of channel {number}")
    z_mm_per_unit = _gwy_unit_mm(p, field, "si_unit_z", f"heights of channel {number}")
    H, W = z.shape
    try:
        xreal, yreal = float(field.get("xreal", 1.0)), float(field.get("yreal", 1.0))
    except (TypeError, ValueError) as err:
        raise _unreadable(p, what, f"channel {number} has a malformed size ({err})") from err
    z_mm = z * z_mm_per_unit
    mask = container.get(f"/{number}/mask")
    if mask is not None:
        invalid = _gwy_array(p, mask, f"mask of channel {number}")
        if invalid.shape != z.shape:
            raise _unreadable(
                p,
                what,
                f"the mask of channel {number} is {invalid.shape[0]}×"
                f"{invalid.shape[1]} pixels, the data {H}×{W}",
            )
        z_mm[invalid > 0] = np.nan
    size = (_gwy_size_mm(xreal / W, xy_mm), _gwy_size_mm(yreal / H, xy_mm))
    meta = {"source": str(p), "channel": number, "title": channels[number]}
    return _heightmap_from_file(p, z_mm, size, meta)
