"""Thin-lens relations of the colour ring-light rig (seed 000, Eqs. 1–2).

A thin lens of focal length ``f`` images a plane at object distance ``H − h``
sharply at image distance ``d``: ``1/f = 1/(H − h) + 1/d`` (Eq. 1), so the
height of the plane in focus above the base is ``h = H − f d / (d − f)``
(Eq. 2). ``H`` is the lens centre's height above the base plane. The seed's
rig (``H = 285.4 mm``, ``d = 31.6 mm``, ``f = 28.4 mm``) focuses 4.95 mm above
the base; the lateral magnification there is ``d / (H − h) = 0.113``.

References
----------
.. [1] Wu, F.; Li, S.; Zhang, X.; Zeng, W. A single image 3D reconstruction
   method based on a novel monocular vision system. Sensors 2020, 20, 7045.
   https://doi.org/10.3390/s20247045
"""

from __future__ import annotations

from lumiform._checks import check_positive
from lumiform.errors import InputError

__all__ = ["focal_length_mm", "focus_height_mm", "magnification"]


def focus_height_mm(camera_height_mm: float, image_distance_mm: float, focal_mm: float) -> float:
    """Height of the plane in focus above the base, ``h = H − f d / (d − f)`` (Eq. 2).

    Parameters
    ----------
    camera_height_mm : float
        ``H``, lens centre above the base plane.
    image_distance_mm : float
        ``d``, lens to sensor.
    focal_mm : float
        ``f``; must be shorter than ``d`` (a real image).

    Returns
    -------
    float
        ``h`` in mm (negative: the plane in focus lies below the base).

    Raises
    ------
    InputError
        ``d <= f`` (no real image) or a non-positive length.

    Examples
    --------
    The seed's rig:

    >>> round(focus_height_mm(285.4, 31.6, 28.4), 3)
    4.95
    """
    H = check_positive(camera_height_mm, "camera_height_mm")
    d = check_positive(image_distance_mm, "image_distance_mm")
    f = check_positive(focal_mm, "focal_mm")
    if d <= f:
        raise InputError(
            f"`image_distance_mm` ({d}) must exceed `focal_mm` ({f}) for a real image."
        )
    return H - f * d / (d - f)


def focal_length_mm(object_distance_mm: float, image_distance_mm: float) -> float:
    """``f`` from Eq. 1, ``1/f = 1/(H − h) + 1/d``.

    Examples
    --------
    >>> round(focal_length_mm(285.4 - 4.95, 31.6), 3)
    28.4
    """
    u = check_positive(object_distance_mm, "object_distance_mm")
    d = check_positive(image_distance_mm, "image_distance_mm")
    return 1.0 / (1.0 / u + 1.0 / d)


def magnification(object_distance_mm: float, image_distance_mm: float) -> float:
    """Lateral magnification ``d / (H − h)`` of the plane in focus.

    Examples
    --------
    >>> round(magnification(285.4 - 4.95, 31.6), 4)
    0.1127
    """
    u = check_positive(object_distance_mm, "object_distance_mm")
    d = check_positive(image_distance_mm, "image_distance_mm")
    return d / u
