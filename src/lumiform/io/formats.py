"""Height maps, point clouds and meshes in the open formats of other tools, by file ending.

:func:`read_heightmap`, :func:`write_heightmap` and :func:`convert` choose the
format by the file ending; each family has its module:

* ``.tif``/``.tiff`` — 32-bit float TIFF with metadata (:mod:`lumiform.io.heightmap`);
* ``.x3p`` (ISO 25178-72) and ``.sdf`` (ISO 25178-71), in metres
  (:mod:`lumiform.io.iso_formats`);
* ``.gwy`` — Gwyddion native files (:mod:`lumiform.io.gwyddion`);
* ``.csv`` and ``.xyz`` — text, in mm, exact round trip
  (:mod:`lumiform.io.text_formats`);
* ``.stl`` and ``.ply`` — meshes and point clouds, written only
  (:mod:`lumiform.io.meshes`).

Every reader raises :class:`~lumiform.errors.InputError` naming the file, the
problem and the fix; every writer is atomic. The optional packages a format
needs (``x3pio``, ``sdfio``, ``gwyfile``, ``numpy-stl``, ``meshio``) come with
``pip install 'lumiform[formats]'``.
"""

from __future__ import annotations

import os
from pathlib import Path

from lumiform.errors import InputError
from lumiform.io.gwyddion import read_heightmap_gwy, write_heightmap_gwy
from lumiform.io.heightmap import read_heightmap_tiff, write_heightmap_tiff
from lumiform.io.iso_formats import (
    read_heightmap_sdf,
    read_heightmap_x3p,
    write_heightmap_sdf,
    write_heightmap_x3p,
)
from lumiform.io.meshes import PLY_KINDS, triangulate, write_ply, write_stl
from lumiform.io.text_formats import (
    read_heightmap_csv,
    read_heightmap_xyz,
    write_heightmap_csv,
    write_heightmap_xyz,
)
from lumiform.types import HeightMap

__all__ = [
    "HEIGHTMAP_SUFFIXES",
    "MESH_SUFFIXES",
    "PLY_KINDS",
    "convert",
    "read_heightmap",
    "read_heightmap_csv",
    "read_heightmap_gwy",
    "read_heightmap_sdf",
    "read_heightmap_x3p",
    "read_heightmap_xyz",
    "triangulate",
    "write_heightmap",
    "write_heightmap_csv",
    "write_heightmap_gwy",
    "write_heightmap_sdf",
    "write_heightmap_x3p",
    "write_heightmap_xyz",
    "write_ply",
    "write_stl",
]

HEIGHTMAP_SUFFIXES = (".tif", ".tiff", ".x3p", ".sdf", ".gwy", ".csv", ".xyz")
"""File endings :func:`read_heightmap` and :func:`write_heightmap` understand."""

MESH_SUFFIXES = (".stl", ".ply")
"""File endings :func:`convert` can write but not read."""


# --------------------------------------------------------------------------- x3p


# --------------------------------------------------------------------------- SDF


# --------------------------------------------------------------------------- Gwyddion


# --------------------------------------------------------------------------- CSV / XYZ


# --------------------------------------------------------------------------- meshes


# --------------------------------------------------------------------------- dispatch

_READERS = {
    ".tif": read_heightmap_tiff,
    ".tiff": read_heightmap_tiff,
    ".x3p": read_heightmap_x3p,
    ".sdf": read_heightmap_sdf,
    ".gwy": read_heightmap_gwy,
    ".csv": read_heightmap_csv,
    ".xyz": read_heightmap_xyz,
}
_WRITERS = {
    ".tif": write_heightmap_tiff,
    ".tiff": write_heightmap_tiff,
    ".x3p": write_heightmap_x3p,
    ".sdf": write_heightmap_sdf,
    ".gwy": write_heightmap_gwy,
    ".csv": write_heightmap_csv,
    ".xyz": write_heightmap_xyz,
}


def read_heightmap(
    path: str | os.PathLike[str], /, *, pixel_size_mm: tuple[float, float] | None = None
) -> HeightMap:
    """Read a height map, choosing the format by the file ending.

    Parameters
    ----------
    path : str or os.PathLike
        ``.tif``/``.tiff``, ``.x3p``, ``.sdf``, ``.gwy`` (its first channel),
        ``.csv`` or ``.xyz``.
    pixel_size_mm : (float, float), keyword-only, optional
        ``(dx, dy)`` for a TIFF written by another tool, which states no pixel
        size lumiform reads; it overrides the TIFF's own. The other formats
        always state theirs, so giving it for them raises.

    Returns
    -------
    lumiform.types.HeightMap
        The map, as the format's reader returns it.

    Raises
    ------
    InputError
        If the ending is not one of these, or the reader fails.
    """
    p = Path(path)
    reader = _READERS.get(p.suffix.lower())
    if reader is None:
        raise InputError(
            f"cannot read a height map from {p}: unknown ending {p.suffix!r}. Readable "
            f"endings: {', '.join(HEIGHTMAP_SUFFIXES)}."
        )
    if pixel_size_mm is not None:
        if p.suffix.lower() not in (".tif", ".tiff"):
            raise InputError(
                f"a pixel size applies to a TIFF; {p} is a {p.suffix} file, which states its "
                "own pixel size. Leave the pixel size out."
            )
        return read_heightmap_tiff(p, pixel_size_mm=pixel_size_mm)
    return reader(p)


def write_heightmap(path: str | os.PathLike[str], heightmap: HeightMap, /) -> None:
    """Write a height map, choosing the format by the file ending.

    Parameters
    ----------
    path : str or os.PathLike
        ``.tif``/``.tiff``, ``.x3p``, ``.sdf``, ``.gwy``, ``.csv``, ``.xyz``, ``.stl``
        (the triangulated surface) or ``.ply`` (the valid pixels as points;
        call :func:`write_ply` for an organised cloud or a mesh).
    heightmap : lumiform.types.HeightMap
        The map to write.

    Raises
    ------
    InputError
        If the ending is not one of these, or the writer fails.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".stl":
        write_stl(p, heightmap)
    elif suffix == ".ply":
        write_ply(p, heightmap)
    elif suffix in _WRITERS:
        _WRITERS[suffix](p, heightmap)
    else:
        raise InputError(
            f"cannot write a height map to {p}: unknown ending {p.suffix!r}. Writable "
            f"endings: {', '.join(HEIGHTMAP_SUFFIXES + MESH_SUFFIXES)}."
        )


def convert(
    in_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    /,
    *,
    pixel_size_mm: tuple[float, float] | None = None,
) -> HeightMap:
    """Convert a height-map file to another format, both chosen by the file ending.

    Parameters
    ----------
    in_path : str or os.PathLike
        A height map: ``.tif``/``.tiff``, ``.x3p``, ``.sdf``, ``.gwy`` (its first
        channel), ``.csv`` or ``.xyz``.
    out_path : str or os.PathLike
        Any of those, ``.stl`` or ``.ply`` (points); replaced atomically if it
        exists.
    pixel_size_mm : (float, float), keyword-only, optional
        Pixel size of a TIFF input that states none (:func:`read_heightmap`).

    Returns
    -------
    lumiform.types.HeightMap
        The map that was read (for a summary on the command line).

    Raises
    ------
    InputError
        If an ending is unknown, `in_path` and `out_path` are the same file, or
        reading or writing fails.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> with tempfile.TemporaryDirectory() as d:
    ...     src = pathlib.Path(d) / "z.csv"
    ...     write_heightmap_csv(src, HeightMap(np.ones((2, 2)), (0.1, 0.1)))
    ...     _ = convert(src, pathlib.Path(d) / "z.xyz")
    ...     read_heightmap_xyz(pathlib.Path(d) / "z.xyz").z_mm.tolist()
    [[1.0, 1.0], [1.0, 1.0]]
    """
    src, dst = Path(in_path), Path(out_path)
    if src.resolve() == dst.resolve():
        raise InputError(f"convert: input and output are the same file ({src}); choose another.")
    if dst.suffix.lower() not in HEIGHTMAP_SUFFIXES + MESH_SUFFIXES:
        raise InputError(
            f"cannot write a height map to {dst}: unknown ending {dst.suffix!r}. Writable "
            f"endings: {', '.join(HEIGHTMAP_SUFFIXES + MESH_SUFFIXES)}."
        )
    heightmap = read_heightmap(src, pixel_size_mm=pixel_size_mm)
    write_heightmap(dst, heightmap)
    return heightmap
