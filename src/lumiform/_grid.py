"""Pixel-centre coordinates in millimetres, shared by the simulator and measurement."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["grid_mm", "inside_polygon"]


def grid_mm(
    shape: tuple[int, int], pixel_size_mm: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates of a grid centred on the optical axis.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)`` in pixels.
    pixel_size_mm : tuple of float
        ``(dx, dy)`` in millimetres.

    Returns
    -------
    x_mm, y_mm : numpy.ndarray, shape (H, W)
        x grows with the column, y grows toward row 0 (y up); (0, 0) is the
        image centre.

    Examples
    --------
    >>> x, y = grid_mm((3, 3), (1.0, 1.0))
    >>> x[0].tolist(), y[:, 0].tolist()
    ([-1.0, 0.0, 1.0], [1.0, 0.0, -1.0])
    """
    H, W = shape
    dx, dy = pixel_size_mm
    x = (np.arange(W) - (W - 1) / 2.0) * dx
    y = ((H - 1) / 2.0 - np.arange(H)) * dy
    return np.meshgrid(x, y)


def inside_polygon(
    x_mm: np.ndarray, y_mm: np.ndarray, polygon_mm: Sequence[Sequence[float]]
) -> np.ndarray:
    """Which points ``(x_mm, y_mm)`` lie inside a polygon (even–odd rule, edges half-open).

    Parameters
    ----------
    x_mm, y_mm : numpy.ndarray
        Point coordinates, any one shape.
    polygon_mm : sequence of (x, y)
        Corners in order (either sense), at least three; the last joins the first.

    Returns
    -------
    numpy.ndarray of bool
        The shape of `x_mm`.

    Examples
    --------
    >>> x, y = grid_mm((3, 3), (1.0, 1.0))
    >>> square = [(-0.5, -1.5), (1.5, -1.5), (1.5, 0.5), (-0.5, 0.5)]
    >>> inside_polygon(x, y, square).astype(int).tolist()
    [[0, 0, 0], [0, 1, 1], [0, 1, 1]]
    >>> inside_polygon(x, y, [(-1.5, -1.5), (2.0, -1.5), (-1.5, 2.0)]).astype(int).tolist()
    [[1, 0, 0], [1, 1, 0], [1, 1, 1]]
    """
    x = np.asarray(x_mm, dtype=np.float64)
    y = np.asarray(y_mm, dtype=np.float64)
    corners = np.asarray(polygon_mm, dtype=np.float64)
    inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
    for (x0, y0), (x1, y1) in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        if y0 == y1:
            continue  # a horizontal edge crosses no horizontal ray
        crosses = (y0 <= y) != (y1 <= y)
        at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < at)
    return inside
