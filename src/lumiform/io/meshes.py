"""Meshes and point clouds of a height map (written only; read them with any STL/PLY tool).

* ``.stl`` — binary STL through ``numpy-stl``: the triangulated height map in
  mm as ``float32`` (STL stores nothing else).
* ``.ply`` — binary little-endian PLY through ``meshio`` (MIT), coordinates in
  mm as ``float64`` (``double``), so heights round-trip exactly. Three kinds
  (:func:`write_ply`): ``"points"`` (the valid pixels, as ``.xyz``; the default
  for ``.ply`` in :func:`lumiform.io.write_heightmap`), ``"organised"``
  (all ``H·W`` pixels, NaN ``z`` where invalid) and ``"mesh"`` (the faces of
  :func:`triangulate`).

Triangulation: every 2×2 block of valid pixels gives two triangles, ordered
counter-clockwise seen from +z, so every normal has a positive z component
(outward, toward the camera). Blocks with an invalid corner give none.
"""

from __future__ import annotations

import io
import os

import numpy as np

from lumiform._checks import check_choice
from lumiform.errors import InputError
from lumiform.io._atomic import atomic_write_bytes
from lumiform.io._format_helpers import (
    _check_heightmap,
    _check_suffix,
    _optional,
)
from lumiform.types import HeightMap

__all__ = ["PLY_KINDS", "triangulate", "write_ply", "write_stl"]


def triangulate(heightmap: HeightMap, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate a height map: two triangles per 2×2 block of valid pixels.

    Parameters
    ----------
    heightmap : lumiform.types.HeightMap
        Heights in mm, NaN = invalid.

    Returns
    -------
    vertices_mm : numpy.ndarray, shape (N, 3), float64
        ``x, y, z`` of every valid pixel, in row order (x right, y up).
    faces : numpy.ndarray, shape (F, 3), int64
        Vertex indices, counter-clockwise seen from +z (normals toward +z).
    pixel_index : numpy.ndarray, shape (H, W), int64
        Vertex index of each pixel, -1 where invalid.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform.types import HeightMap
    >>> v, f, _ = triangulate(HeightMap(np.zeros((2, 3)), (1.0, 1.0)))
    >>> v.shape, f.shape
    ((6, 3), (4, 3))
    """
    hm = _check_heightmap(heightmap)
    valid = hm.mask
    x, y = hm.coordinates_mm()
    index = np.full(hm.shape, -1, dtype=np.int64)
    index[valid] = np.arange(int(valid.sum()))
    z = np.asarray(hm.z_mm, dtype=np.float64)
    vertices = np.column_stack([x[valid], y[valid], z[valid]]).astype(np.float64)
    tl, tr = index[:-1, :-1], index[:-1, 1:]
    bl, br = index[1:, :-1], index[1:, 1:]
    full = (tl >= 0) & (tr >= 0) & (bl >= 0) & (br >= 0)
    # y is up, so the lower row (bl, br) is below: bl → br → tr and bl → tr → tl are CCW.
    first = np.column_stack([bl[full], br[full], tr[full]])
    second = np.column_stack([bl[full], tr[full], tl[full]])
    faces = np.stack([first, second], axis=1).reshape(-1, 3)
    return vertices, faces, index


def write_stl(path: str | os.PathLike[str], heightmap: HeightMap, /) -> None:
    """Write the triangulated height map as a binary STL, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.stl`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm; the faces of :func:`triangulate`, coordinates in mm
        stored as ``float32`` (STL has no other type and no unit field; the
        80-byte header says "unit mm").

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap or has no 2×2 block of valid pixels,
        `path` does not end in ``.stl``, ``numpy-stl`` is not installed, or the
        file cannot be written.
    """
    hm = _check_heightmap(heightmap)
    target = _check_suffix(path, (".stl",), "STL")
    stl_mesh = _optional("stl.mesh", "numpy-stl", "writing .stl")
    stl = _optional("stl", "numpy-stl", "writing .stl")
    vertices, faces, _ = triangulate(hm)
    if len(faces) == 0:
        raise InputError(
            f"cannot write {target}: the height map has no 2×2 block of valid pixels, so "
            "there is no triangle to store. Fill invalid pixels first."
        )
    data = np.zeros(len(faces), dtype=stl_mesh.Mesh.dtype)
    data["vectors"] = vertices[faces].astype(np.float32)
    mesh = stl_mesh.Mesh(data, remove_empty_areas=False)
    buffer = io.BytesIO()
    mesh.save("lumiform height map, unit mm", fh=buffer, mode=stl.Mode.BINARY)
    atomic_write_bytes(target, buffer.getvalue())


PLY_KINDS = ("points", "organised", "mesh")
"""What :func:`write_ply` can store."""


def write_ply(
    path: str | os.PathLike[str], heightmap: HeightMap, /, *, kind: str = "points"
) -> None:
    """Write the height map as a binary PLY point cloud or mesh, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.ply`` file; replaced if it exists.
    heightmap : lumiform.types.HeightMap
        Heights in mm, NaN = invalid.
    kind : {"points", "organised", "mesh"}
        ``"points"``: one vertex per valid pixel, in row order (as ``.xyz``).
        ``"organised"``: one vertex per pixel, ``H·W`` of them, row-major from
        the top-left pixel (vertex ``row·W + col``), ``z`` NaN where the pixel is
        invalid; the header carries ``obj_info num_cols W`` and ``obj_info
        num_rows H`` (the convention of the Point Cloud Library for organised
        clouds), so readers that know it rebuild the grid and others still get
        the points. ``"mesh"``: the vertices and counter-clockwise faces of
        :func:`triangulate`.

    Raises
    ------
    InputError
        If `heightmap` is not a HeightMap, `kind` is unknown, `path` does not
        end in ``.ply``, there is nothing to store (no valid pixel; for
        ``"mesh"`` no 2×2 block of valid pixels), ``meshio`` is not installed,
        or the file cannot be written.

    Notes
    -----
    Coordinates are ``x`` right, ``y`` up, 0 at the image centre, in mm
    (:meth:`lumiform.types.HeightMap.coordinates_mm`), stored as ``double``;
    faces as ``int32`` vertex indices. The header states the unit
    (``comment unit mm``) and the pixel size (``comment pixel_size_mm dx dy``);
    ``meshio`` adds a ``comment Created by meshio`` line with the time of writing.
    """
    hm = _check_heightmap(heightmap)
    check_choice(kind, PLY_KINDS, "kind")
    target = _check_suffix(path, (".ply",), "PLY")
    meshio = _optional("meshio", "meshio", "writing .ply")
    cells: list[tuple[str, np.ndarray]] = []
    if kind == "mesh":
        vertices, faces, _ = triangulate(hm)
        if len(faces) == 0:
            raise InputError(
                f"cannot write {target} as a mesh: the height map has no 2×2 block of valid "
                "pixels, so there is no triangle to store. Fill invalid pixels first, or "
                "write kind='points'."
            )
        cells = [("triangle", faces.astype(np.int32))]  # PLY indices are 32-bit
    else:
        x, y = hm.coordinates_mm()
        z = np.asarray(hm.z_mm, dtype=np.float64)
        if not hm.mask.any():
            raise InputError(
                f"cannot write {target}: the height map has no valid pixel, so there is no "
                "point to store."
            )
        keep = hm.mask if kind == "points" else np.ones(hm.shape, dtype=bool)
        vertices = np.column_stack([x[keep], y[keep], z[keep]]).astype(np.float64)
    buffer = io.BytesIO()
    meshio.write(buffer, meshio.Mesh(vertices, cells), file_format="ply", binary=True)
    data = buffer.getvalue()
    # meshio has no way to add header lines: put them before the first element line
    # (comment and obj_info lines are header lines any PLY reader skips). The unit
    # line follows the convention of MeshLab and CloudCompare exports.
    dx, dy = hm.pixel_size_mm
    extra = f"\ncomment unit mm\ncomment pixel_size_mm {dx!r} {dy!r}"
    if kind == "organised":
        rows, cols = hm.shape
        extra += f"\nobj_info num_cols {cols}\nobj_info num_rows {rows}"
    data = data.replace(b"\nelement vertex ", f"{extra}\nelement vertex ".encode(), 1)
    atomic_write_bytes(target, data)
