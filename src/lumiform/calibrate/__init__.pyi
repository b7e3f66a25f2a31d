"""Names of :mod:`lumiform.calibrate`, loaded on first use (lazy_loader reads this stub)."""

from . import (
    boards,
    camera,
    colorring,
    lights,
    procam,
    projector_corners,
)
from .boards import (
    DETECTORS,
    BoardDetection,
    CharucoBoard,
    Chessboard,
    detect_charuco,
    detect_chessboard,
)
from .camera import (
    CalibrationView,
    CameraCalibration,
    CameraIntrinsics,
    RejectedView,
    calibrate_camera,
    calibrate_camera_from_images,
    calibration_report,
    pixel_size_from_board,
    undistort_image,
    undistort_points,
)
from .colorring import (
    RingCalibration,
    RingGainCalibration,
    calibrate_ring,
    calibrate_ring_gains,
    calibrate_sectors,
)
from .lights import (
    ChromeSphereCalibration,
    PointLightCalibration,
    calibrate_chrome_sphere,
    calibrate_point_lights,
    light_intensities_from_flat,
    light_positions_from_chrome_spheres,
    lights_from_chrome_sphere,
)
from .procam import (
    LensDistortion,
)

__all__ = [
    "DETECTORS",
    "BoardDetection",
    "CalibrationView",
    "CameraCalibration",
    "CameraIntrinsics",
    "CharucoBoard",
    "Chessboard",
    "ChromeSphereCalibration",
    "LensDistortion",
    "PointLightCalibration",
    "RejectedView",
    "RingCalibration",
    "RingGainCalibration",
    "boards",
    "calibrate_camera",
    "calibrate_camera_from_images",
    "calibrate_chrome_sphere",
    "calibrate_point_lights",
    "calibrate_ring",
    "calibrate_ring_gains",
    "calibrate_sectors",
    "calibration_report",
    "camera",
    "colorring",
    "detect_charuco",
    "detect_chessboard",
    "light_intensities_from_flat",
    "light_positions_from_chrome_spheres",
    "lights",
    "lights_from_chrome_sphere",
    "pixel_size_from_board",
    "procam",
    "projector_corners",
    "undistort_image",
    "undistort_points",
]
