"""Plain data passed between the stages of DESIGN.md's data flow.

``Scan`` (images + rig metadata) → reconstruct → ``HeightMap`` (z in mm, pixel
size, NaN for invalid pixels) → measure → inspect. The records are frozen and
their arrays are made read-only, so no stage can change what an earlier one
produced.

Frames and units (the contract of DESIGN.md): x to the right (increasing column),
y up (decreasing row), z toward the camera; lengths in millimetres, angles in
radians unless a name ends in ``_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from lumiform._checks import as_float, check_positive, shape_str
from lumiform._grid import grid_mm
from lumiform.errors import InputError

__all__ = ["HeightMap", "PhotometricResult", "Scan"]


def _frozen(array: np.ndarray) -> np.ndarray:
    """Return a read-only view of `array` (the caller's array stays writeable)."""
    view = array.view()
    view.flags.writeable = False
    return view


@dataclass(frozen=True)
class HeightMap:
    """A metric height map on a regular grid.

    Parameters
    ----------
    z_mm : numpy.ndarray, shape (H, W)
        Height in millimetres, positive toward the camera. Invalid pixels are NaN.
    pixel_size_mm : tuple of float
        ``(dx, dy)``: width of a column and height of a row, in millimetres.
    meta : mapping, optional
        Provenance: method, options, source scan, units of anything extra.

    Examples
    --------
    >>> import numpy as np
    >>> hm = HeightMap(np.zeros((4, 5)), (0.1, 0.1))
    >>> hm.shape, hm.mask.all(), hm.extent_mm
    ((4, 5), np.True_, (0.5, 0.4))
    """

    z_mm: np.ndarray
    pixel_size_mm: tuple[float, float]
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        z = as_float(self.z_mm, "z_mm")
        if z.ndim != 2:
            raise InputError(f"`z_mm` must have shape (H, W); got {shape_str(z.shape)}.")
        if np.isinf(z).any():
            raise InputError("`z_mm` holds infinite values; mark invalid pixels with NaN instead.")
        try:
            dx, dy = (float(v) for v in self.pixel_size_mm)
        except (TypeError, ValueError):
            raise InputError(
                f"`pixel_size_mm` must be a pair (dx, dy) in mm; got {self.pixel_size_mm!r}."
            ) from None
        check_positive(dx, "pixel_size_mm[0]")
        check_positive(dy, "pixel_size_mm[1]")
        object.__setattr__(self, "z_mm", _frozen(z))
        object.__setattr__(self, "pixel_size_mm", (dx, dy))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` in pixels."""
        return (int(self.z_mm.shape[0]), int(self.z_mm.shape[1]))

    @property
    def mask(self) -> np.ndarray:
        """Valid pixels (finite height), shape (H, W)."""
        return np.isfinite(self.z_mm)

    @property
    def extent_mm(self) -> tuple[float, float]:
        """Field of view ``(width, height)`` in millimetres."""
        return (self.shape[1] * self.pixel_size_mm[0], self.shape[0] * self.pixel_size_mm[1])

    def coordinates_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """Pixel-centre ``(x_mm, y_mm)``, each (H, W): x right, y up, 0 at the centre."""
        return grid_mm(self.shape, self.pixel_size_mm)

    def with_z(self, z_mm: np.ndarray, **meta: Any) -> HeightMap:
        """Return a new map with heights `z_mm`, the same grid and `meta` updated."""
        return HeightMap(z_mm, self.pixel_size_mm, {**self.meta, **meta})


@dataclass(frozen=True)
class PhotometricResult:
    """Output of :func:`lumiform.photometric.solve`.

    Attributes
    ----------
    normals : numpy.ndarray, shape (H, W, 3)
        Unit surface normals in the camera frame (x right, y up, z toward the
        camera); NaN where `valid` is False.
    albedo : numpy.ndarray, shape (H, W) or (H, W, 3)
        Lambertian albedo times light intensity, in image units per unit
        irradiance (one value per channel for colour input); NaN where invalid.
    residual : numpy.ndarray, shape (H, W)
        Root-mean-square difference between the images and the Lambertian
        re-rendering, in image units; NaN where invalid.
    valid : numpy.ndarray, shape (H, W), bool
        Pixels inside the mask for which a normal could be estimated.
    method : str
        Name of the solver that produced the result.
    """

    normals: np.ndarray
    albedo: np.ndarray
    residual: np.ndarray
    valid: np.ndarray
    method: str

    def __post_init__(self) -> None:
        for name in ("normals", "albedo", "residual", "valid"):
            object.__setattr__(self, name, _frozen(np.asarray(getattr(self, name))))


@dataclass(frozen=True)
class Scan:
    """Captured images and the rig that took them (a scan folder in memory).

    Attributes
    ----------
    frames : mapping of str to numpy.ndarray
        Image stacks by role, each ``(K, H, W)`` or ``(K, H, W, 3)`` in capture
        order: ``"part"`` (the object) and, where captured, calibration targets
        such as ``"chrome_sphere"``.
    meta : mapping
        The rig description of ``scan.toml``: ``modality``, ``camera``
        (``pixel_size_mm``, ``bit_depth``, ``exposure_us``), ``lights`` (ring
        geometry, calibrated ``directions`` if known), ``part`` (for simulated
        scans: the nominal part and its true dimensions).
    path : pathlib.Path or None
        Folder the scan was read from, if any.
    """

    frames: Mapping[str, np.ndarray]
    meta: Mapping[str, Any]
    path: Path | None = None

    def __post_init__(self) -> None:
        if "part" not in self.frames:
            raise InputError(
                f"a scan needs a 'part' image stack; got roles {sorted(self.frames)}."
            )
        frames = {role: _frozen(np.asarray(stack)) for role, stack in self.frames.items()}
        object.__setattr__(self, "frames", MappingProxyType(frames))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def images(self) -> np.ndarray:
        """The part's image stack."""
        return self.frames["part"]

    @property
    def modality(self) -> str:
        """``"photometric_stereo"``, ``"color_ring"`` or ``"structured_light"``."""
        return str(self.meta.get("modality", ""))

    @property
    def pixel_size_mm(self) -> tuple[float, float] | None:
        """Camera pixel size on the base plane, if the rig states it.

        Raises
        ------
        InputError
            The meta states it, but not as two finite numbers > 0 (a scan read
            from a folder is validated on reading; this guards scans built in
            memory).
        """
        camera = self.meta.get("camera", {})
        size = camera.get("pixel_size_mm") if isinstance(camera, Mapping) else None
        if size is None:
            return None
        ok = (
            isinstance(size, list | tuple)
            and len(size) == 2
            and all(
                isinstance(v, int | float) and not isinstance(v, bool) and 0 < v < math.inf
                for v in size
            )
        )
        if not ok:
            raise InputError(
                "scan.toml: `camera.pixel_size_mm` must be two numbers > 0 [dx, dy] in mm; "
                f"got {size!r}."
            )
        return (float(size[0]), float(size[1]))
