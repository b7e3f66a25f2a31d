"""CAD models as triangles: STL files through ``numpy-stl``, PLY meshes through ``meshio``.

:func:`read_stl_triangles` (binary or ASCII STL) and :func:`read_ply_triangles`
(binary or ASCII PLY with faces: triangles, quads and polygons, the latter
split into fans) return the triangles in mm as ``float64`` ``(F, 3, 3)``;
:func:`read_cad_triangles` picks the reader by the file's ending.
:func:`lumiform.inspect.cad.render_heightmap` renders them to a golden height
map. Neither format has a unit field: coordinates are taken as mm (the unit
:func:`lumiform.io.formats.write_stl` and ``write_ply`` write). ``numpy-stl``
and ``meshio`` are optional dependencies (``pip install 'lumiform[formats]'``),
imported only when a file is read.
"""

from __future__ import annotations

import io
import os

import numpy as np

from lumiform.errors import InputError
from lumiform.io._format_helpers import _check_suffix, _optional, _unreadable
from lumiform.io.images import _read_bytes

__all__ = ["CAD_SUFFIXES", "read_cad_triangles", "read_ply_triangles", "read_stl_triangles"]

#: File endings of the CAD models lumiform reads.
CAD_SUFFIXES = (".stl", ".ply")


def read_stl_triangles(path: str | os.PathLike[str], /) -> np.ndarray:
    """Read the triangles of an STL file (binary or ASCII), in mm.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.stl`` file; coordinates are taken as mm (STL states no unit).

    Returns
    -------
    numpy.ndarray, shape (F, 3, 3), float64
        ``F`` triangles of three ``(x, y, z)`` vertices (the file's normals
        are ignored).

    Raises
    ------
    InputError
        If `path` does not end in ``.stl``, is missing, is not a readable STL
        file, holds no triangle or non-finite coordinates, or ``numpy-stl``
        (the ``lumiform[formats]`` extra) is not installed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.io.formats import write_stl
    >>> from lumiform.types import HeightMap
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_stl(pathlib.Path(d) / "z.stl", HeightMap(np.ones((2, 3)), (1.0, 1.0)))
    ...     tri = read_stl_triangles(pathlib.Path(d) / "z.stl")
    >>> tri.shape, tri.dtype, float(tri[..., 2].max())
    ((4, 3, 3), dtype('float64'), 1.0)
    """
    p = _check_suffix(path, (".stl",), "STL")
    data = _read_bytes(p, "STL file")
    stl_mesh = _optional("stl.mesh", "numpy-stl", "reading .stl")
    try:
        mesh = stl_mesh.Mesh.from_file(str(p), fh=io.BytesIO(data), calculate_normals=False)
    except Exception as err:  # numpy-stl raises RuntimeError, ValueError, AssertionError…
        raise _unreadable(p, "STL file", f"{type(err).__name__}: {err}") from err
    triangles = np.asarray(mesh.vectors, dtype=np.float64).reshape(-1, 3, 3)
    return _checked(triangles, p, "STL")


def _checked(triangles: np.ndarray, p: os.PathLike[str], what: str) -> np.ndarray:
    if len(triangles) == 0:
        raise InputError(f"{what} file {p} holds no triangle; export the model again.")
    if not np.isfinite(triangles).all():
        raise InputError(
            f"{what} file {p} has NaN or infinite vertex coordinates; repair the model in "
            "its CAD tool and export it again."
        )
    return triangles


def _fan(faces: np.ndarray) -> np.ndarray:
    """Split ``(F, n)`` polygons (n >= 3) into ``(F·(n−2), 3)`` triangles ``(0, k, k+1)``."""
    n = faces.shape[1]
    parts = [faces[:, [0, k, k + 1]] for k in range(1, n - 1)]
    return np.stack(parts, axis=1).reshape(-1, 3)


def read_ply_triangles(path: str | os.PathLike[str], /) -> np.ndarray:
    """Read the faces of a PLY mesh (binary or ASCII) as triangles, in mm.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.ply`` file with a ``face`` element; coordinates are taken as mm.
        Quads and larger polygons are split into fans of triangles (exact for
        planar convex faces, which CAD exports are).

    Returns
    -------
    numpy.ndarray, shape (F, 3, 3), float64
        ``F`` triangles of three ``(x, y, z)`` vertices.

    Raises
    ------
    InputError
        If `path` does not end in ``.ply``, is missing or unreadable, holds
        only points (a point cloud, no faces), has a face index outside the
        vertex list or non-finite coordinates, or ``meshio`` (the
        ``lumiform[formats]`` extra) is not installed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.io.formats import write_ply
    >>> from lumiform.types import HeightMap
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_ply(pathlib.Path(d) / "z.ply", HeightMap(np.ones((2, 3)), (1.0, 1.0)),
    ...               kind="mesh")
    ...     tri = read_ply_triangles(pathlib.Path(d) / "z.ply")
    >>> tri.shape, tri.dtype, float(tri[..., 2].max())
    ((4, 3, 3), dtype('float64'), 1.0)
    """
    p = _check_suffix(path, (".ply",), "PLY")
    data = _read_bytes(p, "PLY file")
    meshio = _optional("meshio", "meshio", "reading .ply")
    head = data[:65536]
    if not head.startswith(b"ply") or b"end_header" not in head:
        # meshio reads a header without its end line forever: check it here
        raise _unreadable(p, "PLY file", "no 'ply' ... 'end_header' header at its start")
    try:
        mesh = meshio.read(io.BytesIO(data), file_format="ply")
    except Exception as err:  # meshio raises ReadError, ValueError, IndexError…
        raise _unreadable(p, "PLY file", f"{type(err).__name__}: {err}") from err
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"PLY file {p}: vertices must have x, y and z; got {points.shape}.")
    faces = []
    for block in mesh.cells:
        cells = np.asarray(block.data)
        if cells.ndim == 2 and cells.shape[1] >= 3 and block.type not in ("line", "vertex"):
            faces.append(_fan(cells.astype(np.int64)))
    if not faces:
        raise InputError(
            f"PLY file {p} holds {len(points)} points but no faces: a CAD reference needs a "
            "mesh (export the model with its faces, e.g. as a triangle mesh)."
        )
    index = np.concatenate(faces)
    if index.size and (index.min() < 0 or index.max() >= len(points)):
        raise InputError(
            f"PLY file {p} has a face that refers to vertex {int(index.max())}, but only "
            f"{len(points)} vertices are listed; the file is damaged: export it again."
        )
    return _checked(points[index], p, "PLY")


def read_cad_triangles(path: str | os.PathLike[str], /) -> np.ndarray:
    """Read a CAD model's triangles in mm, by the file's ending (``.stl`` or ``.ply``).

    Raises
    ------
    InputError
        Another ending, or the errors of :func:`read_stl_triangles` /
        :func:`read_ply_triangles`.
    """
    p = _check_suffix(path, CAD_SUFFIXES, "CAD model")
    if p.suffix.lower() == ".ply":
        return read_ply_triangles(p)
    return read_stl_triangles(p)
