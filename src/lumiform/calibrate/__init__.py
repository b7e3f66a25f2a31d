"""Calibration of the rig: camera (boards), lights (chrome sphere), colour ring, projector.

Each calibration is a pure function on arrays; reading the calibration images
and writing the results is the job of :mod:`lumiform.io`.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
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
    from .segment_ring import (
        SegmentRingCalibration,
        SphereArcs,
        calibrate_segment_ring,
        fit_ring_geometry,
        fit_ring_radiance,
        sphere_arcs,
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
    "SegmentRingCalibration",
    "SphereArcs",
    "boards",
    "calibrate_camera",
    "calibrate_camera_from_images",
    "calibrate_chrome_sphere",
    "calibrate_point_lights",
    "calibrate_ring",
    "calibrate_ring_gains",
    "calibrate_sectors",
    "calibrate_segment_ring",
    "calibration_report",
    "camera",
    "colorring",
    "detect_charuco",
    "detect_chessboard",
    "fit_ring_geometry",
    "fit_ring_radiance",
    "light_intensities_from_flat",
    "light_positions_from_chrome_spheres",
    "lights",
    "lights_from_chrome_sphere",
    "pixel_size_from_board",
    "procam",
    "projector_corners",
    "sphere_arcs",
    "undistort_image",
    "undistort_points",
]

__getattr__, __dir__ = attach(__name__, __file__)
