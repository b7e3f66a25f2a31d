"""Calibration of the rig: camera, lights (chrome sphere, segmented ring), colour ring, projector.

Each calibration is a pure function on arrays; reading the calibration images
and writing the results is the job of :mod:`lumiform.io`.
"""

from __future__ import annotations

from lumiform.calibrate.boards import (
    DETECTORS,
    BoardDetection,
    CharucoBoard,
    Chessboard,
    detect_charuco,
    detect_chessboard,
)
from lumiform.calibrate.camera import (
    CalibrationView,
    CameraCalibration,
    RejectedView,
    calibrate_camera,
    calibrate_camera_from_images,
    calibration_report,
    pixel_size_from_board,
    undistort_image,
    undistort_points,
)
from lumiform.calibrate.colorring import (
    RingCalibration,
    RingGainCalibration,
    calibrate_ring,
    calibrate_ring_gains,
    calibrate_sectors,
)
from lumiform.calibrate.lights import (
    ChromeSphereCalibration,
    PointLightCalibration,
    calibrate_chrome_sphere,
    calibrate_point_lights,
    light_intensities_from_flat,
    light_positions_from_chrome_spheres,
    lights_from_chrome_sphere,
)
from lumiform.calibrate.segment_ring import (
    SegmentRingCalibration,
    SphereArcs,
    calibrate_segment_ring,
    fit_ring_geometry,
    fit_ring_radiance,
    sphere_arcs,
)
from lumiform.camera_model import CameraIntrinsics, LensDistortion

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
    "SegmentRingCalibration",
    "SphereArcs",
    "calibrate_camera",
    "calibrate_camera_from_images",
    "calibrate_chrome_sphere",
    "calibrate_point_lights",
    "calibrate_ring",
    "calibrate_ring_gains",
    "calibrate_sectors",
    "calibrate_segment_ring",
    "calibration_report",
    "detect_charuco",
    "detect_chessboard",
    "fit_ring_geometry",
    "fit_ring_radiance",
    "light_intensities_from_flat",
    "light_positions_from_chrome_spheres",
    "lights_from_chrome_sphere",
    "pixel_size_from_board",
    "sphere_arcs",
    "undistort_image",
    "undistort_points",
]
