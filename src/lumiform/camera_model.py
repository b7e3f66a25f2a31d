"""The pinhole camera and its lens: intrinsics and Brown–Conrady distortion records.

OpenCV's pinhole model with the five-coefficient Brown–Conrady lens model
(radial ``k1, k2, k3``, tangential ``p1, p2``), as plain frozen records. They sit
on the ground floor of the package because both a method (structured light's
metric triangulation) and the calibration that estimates them
(:mod:`lumiform.calibrate.camera`) use them.

Pixel coordinates follow OpenCV: ``(x, y)`` = ``(column, row)``, the centre of
pixel ``[i, j]`` at ``x = j, y = i``; ``cx`` is a column, ``cy`` a row.

References
----------
Z. Zhang, "A flexible new technique for camera calibration", IEEE TPAMI 22(11),
1330–1334, 2000. https://doi.org/10.1109/34.888718

D. C. Brown, "Decentering distortion of lenses", Photogrammetric Engineering
32(3), 444–462, 1966.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lumiform._checks import check_finite, coerce_float_field, coerce_int_field, shape_str
from lumiform.errors import InputError

__all__ = ["CameraIntrinsics", "LensDistortion"]


@dataclass(frozen=True)
class LensDistortion:
    """Brown–Conrady lens distortion, OpenCV's five-coefficient model.

    Attributes
    ----------
    k1, k2, k3 : float
        Radial coefficients (dimensionless, on normalised image coordinates).
    p1, p2 : float
        Tangential (decentering) coefficients.

    Examples
    --------
    >>> lens = LensDistortion(k1=-0.27, k2=-0.04, p1=0.0018, p2=-0.0003, k3=0.24)
    >>> lens.as_opencv().tolist()
    [-0.27, -0.04, 0.0018, -0.0003, 0.24]
    >>> LensDistortion.from_opencv(lens.as_opencv()) == lens
    True
    """

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "p1", "p2", "k3"):
            coerce_float_field(self, name)

    def as_opencv(self) -> np.ndarray:
        """The coefficients in OpenCV's order ``(k1, k2, p1, p2, k3)``, shape ``(5,)``."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3], dtype=np.float64)

    @classmethod
    def from_opencv(cls, coeffs: Any) -> LensDistortion:
        """Build from OpenCV's ``distCoeffs`` (4, 5, 8, 12 or 14 values).

        Raises
        ------
        InputError
            For another length, non-finite values, or a nonzero coefficient
            beyond ``k3`` (rational, thin-prism or tilt terms), which this
            model cannot hold and will not drop silently.
        """
        arr = np.asarray(coeffs, dtype=np.float64).reshape(-1)
        if arr.size not in (4, 5, 8, 12, 14):
            raise InputError(
                "`coeffs` must hold 4, 5, 8, 12 or 14 OpenCV distortion coefficients; "
                f"got {arr.size}."
            )
        check_finite(arr, "coeffs")
        if arr.size > 5 and np.any(arr[5:] != 0):
            raise InputError(
                "`coeffs` has nonzero terms beyond k3 (k4.. rational, thin-prism or tilt "
                f"model: {arr[5:].tolist()}); LensDistortion holds k1, k2, p1, p2, k3 only. "
                "Calibrate without CALIB_RATIONAL_MODEL / THIN_PRISM / TILTED."
            )
        k3 = float(arr[4]) if arr.size > 4 else 0.0
        return cls(float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]), k3)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole camera intrinsics with lens distortion.

    All of ``fx, fy, cx, cy`` are in pixels (OpenCV convention: ``cx`` is a
    column, ``cy`` a row, pixel centres at integer coordinates).

    Attributes
    ----------
    fx, fy : float
        Focal length in pixel units along x (columns) and y (rows), > 0.
    cx, cy : float
        Principal point, pixels.
    width_px, height_px : int
        Size of the images the calibration is valid for.
    distortion : LensDistortion
        Lens model.

    Examples
    --------
    >>> cam = CameraIntrinsics(800.0, 800.0, 319.5, 239.5, 640, 480, LensDistortion())
    >>> cam.camera_matrix().tolist()
    [[800.0, 0.0, 319.5], [0.0, 800.0, 239.5], [0.0, 0.0, 1.0]]
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width_px: int
    height_px: int
    distortion: LensDistortion = field(default_factory=LensDistortion)

    def __post_init__(self) -> None:
        coerce_float_field(self, "fx", positive=True)
        coerce_float_field(self, "fy", positive=True)
        coerce_float_field(self, "cx")
        coerce_float_field(self, "cy")
        coerce_int_field(self, "width_px", minimum=1)
        coerce_int_field(self, "height_px", minimum=1)
        if not isinstance(self.distortion, LensDistortion):
            raise InputError(
                f"`distortion` must be a LensDistortion; got {type(self.distortion).__name__}. "
                "Use LensDistortion.from_opencv(coeffs) for an OpenCV array."
            )

    @property
    def image_size_px(self) -> tuple[int, int]:
        """``(width_px, height_px)``: OpenCV's ``imageSize``."""
        return (self.width_px, self.height_px)

    def camera_matrix(self) -> np.ndarray:
        """OpenCV's 3 × 3 camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @classmethod
    def from_opencv(
        cls, camera_matrix: Any, dist_coeffs: Any, image_size_px: tuple[int, int]
    ) -> CameraIntrinsics:
        """Build from an OpenCV camera matrix, ``distCoeffs`` and ``(width, height)``.

        Raises
        ------
        InputError
            If the matrix is not 3 × 3 of the pinhole form (a skew term or a
            last row other than ``(0, 0, 1)`` is refused, not dropped).
        """
        K = np.asarray(camera_matrix, dtype=np.float64)
        if K.shape != (3, 3):
            raise InputError(f"`camera_matrix` must be 3x3; got {shape_str(K.shape)}.")
        check_finite(K, "camera_matrix")
        if K[0, 1] != 0 or K[1, 0] != 0 or not np.array_equal(K[2], [0.0, 0.0, 1.0]):
            raise InputError(
                "`camera_matrix` must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew); "
                f"got {K.tolist()}."
            )
        width, height = image_size_px
        return cls(
            float(K[0, 0]),
            float(K[1, 1]),
            float(K[0, 2]),
            float(K[1, 2]),
            int(width),
            int(height),
            LensDistortion.from_opencv(dist_coeffs),
        )
