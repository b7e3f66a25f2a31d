"""Camera calibration: synthetic truth, OpenCV's published result, bad views, TOML.

Ladder (STYLE rule 11): records → detection on rendered views (vs the
projection that drew them) → calibration of rendered views (vs the camera that
drew them) → the 13 real OpenCV sample photos (vs ``left_intrinsics.yml``) →
bad views → errors with messages → TOML round trip → undistortion and pixel
size on rendered views with known geometry.

The synthetic views are drawn by ray casting: every pixel centre of the
distorted image is undistorted with ``cv2.undistortPoints`` (iterated to
1e-12), cast onto the board plane through the known pose, and shaded by the
square it hits, with analytically anti-aliased edges (see :func:`render`). The true corner
positions are ``cv2.projectPoints`` of the board with the same camera, so the
truth is OpenCV's own camera model, independent of the code under test.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from lumiform.calibrate import (
    DETECTORS,
    BoardDetection,
    CameraCalibration,
    CameraIntrinsics,
    CharucoBoard,
    Chessboard,
    LensDistortion,
    calibrate_camera,
    calibrate_camera_from_images,
    calibration_report,
    detect_charuco,
    detect_chessboard,
    pixel_size_from_board,
    undistort_image,
    undistort_points,
)
from lumiform.errors import CalibrationError, InputError
from lumiform.io import read_image, read_images
from lumiform.io._atomic import temporary_leftovers
from lumiform.io.calibration import read_camera_calibration, write_camera_calibration

SIZE_PX = (640, 480)
BOARD = Chessboard(9, 6, 20.0)

# The synthetic camera: off-centre principal point, barrel distortion.
TRUE_K = np.array([[800.0, 0.0, 330.0], [0.0, 800.0, 235.0], [0.0, 0.0, 1.0]])
TRUE_DIST = np.array([-0.25, 0.10, 0.0, 0.0, 0.0])

# Board poses: rotation vector (rad) and where the board's centre sits in the
# camera frame (mm). Tilts of 15–25° in different directions, some off-centre.
POSES = [
    ((0.35, 0.0, 0.0), (0.0, 0.0, 450.0)),
    ((-0.35, 0.0, 0.05), (0.0, 0.0, 450.0)),
    ((0.0, 0.4, -0.05), (0.0, 0.0, 470.0)),
    ((0.0, -0.4, 0.1), (0.0, 0.0, 470.0)),
    ((0.25, 0.3, 0.0), (-55.0, -35.0, 540.0)),
    ((-0.25, 0.3, 0.2), (55.0, -35.0, 540.0)),
    ((0.25, -0.3, -0.2), (-55.0, 35.0, 540.0)),
    ((-0.2, -0.25, 0.0), (55.0, 35.0, 540.0)),
    ((0.1, 0.1, 0.5), (0.0, 0.0, 420.0)),
]

REAL_DIR = "calib/opencv_stereo_9x6_left"
REAL_NAMES = [f"left{k:02d}.jpg" for k in (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)]


# --------------------------------------------------------------------------- rendering


def normalized_grid(K: np.ndarray, dist: np.ndarray):
    """Undistorted normalised coordinates ``(x, y)`` of every pixel centre, (H, W, 2)."""
    width, height = SIZE_PX
    uu, vv = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pts = np.stack([uu, vv], axis=-1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    xy = cv2.undistortPoints(pts, K, dist, None, None, None, crit)
    return xy.reshape(height, width, 2)


def pose(rvec, centre_mm, board: Chessboard = BOARD):
    """(rvec, tvec) putting the board's centre at `centre_mm` in the camera frame."""
    rvec = np.asarray(rvec, dtype=np.float64)
    R, _ = cv2.Rodrigues(rvec)
    centre_board = np.array(
        [(board.columns - 1) * board.square_mm / 2, (board.rows - 1) * board.square_mm / 2, 0.0]
    )
    return rvec, np.asarray(centre_mm, dtype=np.float64) - R @ centre_board


def render(grid, rvec, tvec, board: Chessboard = BOARD):
    """uint8 view of the board (dark squares 0.1, white 0.9, paper 0.9, background 0.4).

    Each pixel centre is cast onto the board plane (board coordinates X, Y in
    mm). Inside the squares the chessboard is the product of two square waves,
    h(X) h(Y); each is anti-aliased as a 1-pixel box filter would do it across
    its nearest edge: ``h * min(1, 2 d)``, with ``d`` the distance to that
    edge in pixels (mm over the local mm-per-pixel gradient). Edges are thus
    encoded in continuous gray levels, not in a few sub-sample steps.
    """
    R, _ = cv2.Rodrigues(rvec)
    Hinv = np.linalg.inv(np.column_stack([R[:, 0], R[:, 1], tvec]))
    x, y = grid[..., 0], grid[..., 1]
    w = Hinv[2, 0] * x + Hinv[2, 1] * y + Hinv[2, 2]
    X = (Hinv[0, 0] * x + Hinv[0, 1] * y + Hinv[0, 2]) / w
    Y = (Hinv[1, 0] * x + Hinv[1, 1] * y + Hinv[1, 2]) / w
    s = board.square_mm
    dist_x_px = np.abs(X - s * np.round(X / s)) / np.hypot(*np.gradient(X))
    dist_y_px = np.abs(Y - s * np.round(Y / s)) / np.hypot(*np.gradient(Y))
    qx, qy = np.floor(X / s), np.floor(Y / s)
    hx = np.where(qx % 2 == 0, 1.0, -1.0) * np.minimum(1.0, 2 * dist_x_px)
    hy = np.where(qy % 2 == 0, 1.0, -1.0) * np.minimum(1.0, 2 * dist_y_px)
    front = w > 0
    squares = front & (qx >= -1) & (qx < board.columns) & (qy >= -1) & (qy < board.rows)
    paper = front & (qx >= -2) & (qx <= board.columns) & (qy >= -2) & (qy <= board.rows)
    val = np.where(paper, 0.9, 0.4)
    val = np.where(squares, 0.5 - 0.4 * hx * hy, val)
    return np.round(val * 255).astype(np.uint8)


def true_corners(rvec, tvec, K=TRUE_K, dist=TRUE_DIST, board: Chessboard = BOARD):
    xy, _ = cv2.projectPoints(board.object_points_mm(), rvec, tvec, K, dist)
    return xy.reshape(-1, 2)


@pytest.fixture(scope="module")
def synthetic_views():
    """The rendered views and their poses (rendered once per module, < 1 s)."""
    grid = normalized_grid(TRUE_K, TRUE_DIST)
    poses = [pose(r, c) for r, c in POSES]
    images = [render(grid, r, t) for r, t in poses]
    return images, poses


@pytest.fixture(scope="module")
def synthetic_calibration(synthetic_views):
    images, _ = synthetic_views
    return calibrate_camera_from_images(images, board=BOARD)


# --------------------------------------------------------------------------- records


def test_lens_distortion_opencv_round_trip():
    lens = LensDistortion(k1=-0.2, k2=0.05, p1=1e-3, p2=-2e-4, k3=0.01)
    coeffs = lens.as_opencv()
    assert coeffs.dtype == np.float64
    assert coeffs.tolist() == [-0.2, 0.05, 1e-3, -2e-4, 0.01]
    assert LensDistortion.from_opencv(coeffs) == lens
    assert LensDistortion.from_opencv(coeffs.reshape(1, 5)) == lens  # OpenCV's (1, 5)
    assert LensDistortion.from_opencv([-0.2, 0.05, 0, 0]) == LensDistortion(-0.2, 0.05)
    assert LensDistortion.from_opencv([*coeffs, 0, 0, 0]) == lens  # 8 values, rational = 0


def test_lens_distortion_refuses_what_it_cannot_hold():
    with pytest.raises(InputError, match=r"nonzero terms beyond k3"):
        LensDistortion.from_opencv([-0.2, 0.05, 0, 0, 0.01, 0.3, 0, 0])
    with pytest.raises(InputError, match=r"4, 5, 8, 12 or 14 .* got 3"):
        LensDistortion.from_opencv([0.1, 0.2, 0.3])
    with pytest.raises(InputError, match=r"NaN"):
        LensDistortion.from_opencv([np.nan, 0, 0, 0, 0])
    with pytest.raises(InputError, match=r"`k1` must be finite"):
        LensDistortion(k1=math.inf)


def test_intrinsics_camera_matrix_and_checks():
    cam = CameraIntrinsics(800, 810, 330.5, 235.25, 640, 480, LensDistortion(k1=-0.1))
    assert isinstance(cam.fx, float) and isinstance(cam.width_px, int)
    np.testing.assert_array_equal(
        cam.camera_matrix(), [[800.0, 0, 330.5], [0, 810.0, 235.25], [0, 0, 1]]
    )
    assert cam.image_size_px == (640, 480)
    back = CameraIntrinsics.from_opencv(
        cam.camera_matrix(), cam.distortion.as_opencv(), (640, 480)
    )
    assert back == cam
    skewed = cam.camera_matrix()
    skewed[0, 1] = 0.5
    with pytest.raises(InputError, match=r"no skew"):
        CameraIntrinsics.from_opencv(skewed, np.zeros(5), (640, 480))
    with pytest.raises(InputError, match=r"`fx` must be finite and > 0; got -1"):
        CameraIntrinsics(-1.0, 800.0, 320.0, 240.0, 640, 480)
    with pytest.raises(InputError, match=r"`width_px` must be an integer >= 1"):
        CameraIntrinsics(800.0, 800.0, 320.0, 240.0, 640.5, 480)
    with pytest.raises(InputError, match=r"`distortion` must be a LensDistortion"):
        CameraIntrinsics(800.0, 800.0, 320.0, 240.0, 640, 480, np.zeros(5))


def test_chessboard_parse_and_points():
    board = Chessboard.parse("9x6", square_mm=25)
    assert board == Chessboard(9, 6, 25.0)
    assert board.pattern_size == (9, 6) and board.corner_count == 54
    pts = board.object_points_mm()
    assert pts.shape == (54, 3) and pts.dtype == np.float64
    assert pts[8].tolist() == [200.0, 0.0, 0.0]  # x runs fastest (OpenCV's order)
    assert pts[53].tolist() == [200.0, 125.0, 0.0]
    assert Chessboard.parse(" 7 X 5 ", square_mm=1).pattern_size == (7, 5)
    with pytest.raises(InputError, match=r"COLUMNSxROWS.*got '9-6'"):
        Chessboard.parse("9-6", square_mm=25)
    with pytest.raises(InputError, match=r"`rows` must be an integer >= 2; got 1"):
        Chessboard(9, 1, 25.0)
    with pytest.raises(InputError, match=r"`square_mm` must be finite and > 0; got 0"):
        Chessboard(9, 6, 0)


# --------------------------------------------------------------------------- detection


def test_detect_rendered_corners_match_projection(synthetic_views):
    # Truth: cv2.projectPoints with the camera that rendered the view.
    # Measured: 0.04 px RMS, 0.08 px at worst over these views (a tighter
    # cornerSubPix stopping rule does not change that); bounds 0.1 / 0.2 px.
    images, poses = synthetic_views
    for image, (rvec, tvec) in zip(images, poses, strict=True):
        det = detect_chessboard(image, board=BOARD)
        assert det.found and det.reason == "" and det.detector == "classic"
        assert det.corners_xy_px.shape == (54, 2) and det.corners_xy_px.dtype == np.float64
        assert det.image_size_px == SIZE_PX
        err = det.corners_xy_px - true_corners(rvec, tvec)
        assert np.sqrt(np.mean(np.sum(err**2, axis=1))) < 0.1
        assert np.abs(err).max() < 0.2


def test_detect_sb_on_rendered_view(synthetic_views):
    images, poses = synthetic_views
    det = detect_chessboard(images[0], board=BOARD, detector="sb")
    assert det.found and det.detector == "sb"
    # SB may start from the opposite corner (the 180° symmetry of the board's
    # inner grid); either order is a valid labelling for calibration.
    # Measured 0.20 px at worst on this view; bound 0.3 px.
    truth = true_corners(*poses[0])
    err = min(np.abs(det.corners_xy_px - t).max() for t in (truth, truth[::-1]))
    assert err < 0.3


def test_detect_dtype_and_colour_do_not_change_corners(synthetic_views):
    image = synthetic_views[0][0].copy()
    image[0, :2] = (0, 255)  # full range: the 8-bit stretch of other dtypes is then exact
    ref = detect_chessboard(image, board=BOARD).corners_xy_px
    for other in (image / 255.0, image.astype(np.float32), image.astype(np.uint16) * 257):
        np.testing.assert_array_equal(detect_chessboard(other, board=BOARD).corners_xy_px, ref)
    rgb = np.repeat(image[:, :, None], 3, axis=2)
    np.testing.assert_array_equal(detect_chessboard(rgb, board=BOARD).corners_xy_px, ref)
    before = image.copy()
    detect_chessboard(image, board=BOARD)
    np.testing.assert_array_equal(image, before)  # input not modified
    assert not ref.flags.writeable


@pytest.mark.parametrize("value", [0, 255])
def test_detect_flat_image_not_found_with_reason(value):
    det = detect_chessboard(np.full((480, 640), value, dtype=np.uint8), board=BOARD)
    assert not det.found
    assert det.corners_xy_px.shape == (0, 2)
    assert "no 9x6 chessboard found" in det.reason


def test_detect_wrong_board_size_not_found(synthetic_views):
    det = detect_chessboard(synthetic_views[0][0], board=Chessboard(8, 6, 20.0))
    assert not det.found and "8x6" in det.reason


def test_detect_invalid_input():
    image = np.zeros((480, 640), dtype=np.uint8)
    with pytest.raises(InputError, match=r"`detector` must be one of 'classic', 'sb'; got 'x'"):
        detect_chessboard(image, board=BOARD, detector="x")
    assert sorted(DETECTORS) == ["classic", "sb"]
    with pytest.raises(InputError, match=r"shape \(H, W\) or \(H, W, 3\); got \(2, 480, 640\)"):
        detect_chessboard(np.zeros((2, 480, 640)), board=BOARD)
    bad = np.zeros((480, 640))
    bad[3, 4] = np.nan
    with pytest.raises(InputError, match=r"NaN"):
        detect_chessboard(bad, board=BOARD)
    with pytest.raises(InputError, match=r"applies to detector 'classic' only"):
        detect_chessboard(image, board=BOARD, detector="sb", subpix_window_px=5)
    with pytest.raises(InputError, match=r"`board` must be a Chessboard; got tuple"):
        detect_chessboard(image, board=(9, 6))


# --------------------------------------------------------------------------- calibration


def test_calibrate_rendered_views_recovers_camera(synthetic_calibration, synthetic_views):
    # Truth: the camera that rendered the views. Tolerances: 0.1 % on focal
    # length, 0.5 px on the principal point (the issue's targets for real
    # data), 0.01 on k1. Measured: fx 0.03 %, cx/cy 0.1 px, k1 0.006, from
    # 0.04 px corner noise. k2 alone is poorly determined (it trades off
    # against k3); the lens model as a whole is checked as a pixel mapping.
    cal = synthetic_calibration
    cam = cal.intrinsics
    poses = synthetic_views[1]
    assert isinstance(cal, CameraCalibration)
    assert len(cal.views) == len(POSES) and cal.rejected == ()
    assert cam.image_size_px == SIZE_PX
    assert cam.fx == cam.fy  # aspect ratio fixed to 1 by default
    assert abs(cam.fx / 800.0 - 1) < 1e-3
    assert abs(cam.cx - 330.0) < 0.5 and abs(cam.cy - 235.0) < 0.5
    assert abs(cam.distortion.k1 - TRUE_DIST[0]) < 0.01
    # pixel → ray, estimated vs true camera, where the views saw the board
    # (beyond, the polynomial is extrapolated): within 0.3 px at f = 800 px
    pixels = np.concatenate([true_corners(r, t) for r, t in poses]).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rays_true = cv2.undistortPoints(pixels, TRUE_K, TRUE_DIST, None, None, None, crit)
    est_k, est_d = cam.camera_matrix(), cam.distortion.as_opencv()
    rays_est = cv2.undistortPoints(pixels, est_k, est_d, None, None, None, crit)
    assert np.abs(rays_est - rays_true).max() * 800.0 < 0.3
    assert abs(cam.distortion.p1) < 1e-3 and abs(cam.distortion.p2) < 1e-3
    assert cal.rms_px < 0.1
    assert "CALIB_FIX_ASPECT_RATIO" in cal.flags
    # total RMS is the pooled per-view RMS (equal corner counts)
    assert math.isclose(cal.rms_px, float(np.sqrt(np.mean(cal.per_view_rms_px**2))), rel_tol=1e-6)
    assert cal.per_view_rms_px.dtype == np.float64


def test_calibrate_rendered_views_poses(synthetic_calibration, synthetic_views):
    _, poses = synthetic_views
    for view, (rvec, tvec) in zip(synthetic_calibration.views, poses, strict=True):
        np.testing.assert_allclose(view.rotation_vector_rad, rvec, atol=5e-3)
        np.testing.assert_allclose(view.translation_mm, tvec, atol=2.0)  # at 420–540 mm


def test_calibrate_free_aspect_ratio_recovers_fx_fy():
    # Non-square pixels: fy 2 % larger than fx. With aspect_ratio=None both are free.
    K = TRUE_K.copy()
    K[1, 1] = 816.0
    grid = normalized_grid(K, TRUE_DIST)
    poses = [pose(r, c) for r, c in POSES[:6]]
    dets = [
        BoardDetection(True, true_corners(r, t, K=K), SIZE_PX) for r, t in poses
    ]  # exact corners: isolates the estimation from detection noise
    cal = calibrate_camera(dets, board=BOARD, aspect_ratio=None)
    assert "CALIB_FIX_ASPECT_RATIO" not in cal.flags
    assert abs(cal.intrinsics.fx / 800.0 - 1) < 1e-5
    assert abs(cal.intrinsics.fy / 816.0 - 1) < 1e-5
    assert cal.rms_px < 1e-3  # float32 corners inside calibrateCamera
    # and from rendered images
    images = [render(grid, r, t) for r, t in poses]
    cal_img = calibrate_camera_from_images(images, board=BOARD, aspect_ratio=None)
    assert abs(cal_img.intrinsics.fy / cal_img.intrinsics.fx - 1.02) < 2e-3


def test_calibrate_options_fix_terms(synthetic_views):
    poses = synthetic_views[1]
    dets = [BoardDetection(True, true_corners(r, t), SIZE_PX) for r, t in poses]
    cal = calibrate_camera(dets, board=BOARD, zero_tangent_dist=True, fix_k3=True)
    assert cal.intrinsics.distortion.p1 == 0 and cal.intrinsics.distortion.p2 == 0
    assert cal.intrinsics.distortion.k3 == 0
    assert {"CALIB_ZERO_TANGENT_DIST", "CALIB_FIX_K3"} <= set(cal.flags)
    assert abs(cal.intrinsics.distortion.k1 - TRUE_DIST[0]) < 1e-4


def test_calibrate_is_repeatable(synthetic_views):
    images = synthetic_views[0]
    a = calibrate_camera_from_images(images[:5], board=BOARD)
    b = calibrate_camera_from_images(images[:5], board=BOARD)
    assert a == b  # bit-identical (fixed-order solver)


def test_mislabelled_rendered_view_is_rejected(synthetic_views, synthetic_calibration):
    images, _ = synthetic_views
    dets = [detect_chessboard(im, board=BOARD) for im in images]
    corners = dets[2].corners_xy_px.reshape(6, 9, 2).copy()
    corners[[0, 1]] = corners[[1, 0]]  # two rows of corners swapped
    bad = BoardDetection(True, corners.reshape(-1, 2), SIZE_PX)
    names = [f"view {k}" for k in range(len(dets))]
    cal = calibrate_camera(
        [*dets[:4], bad, *dets[4:]], board=BOARD, names=[*names[:4], "bad", *names[4:]]
    )
    assert [r.name for r in cal.rejected] == ["bad"]
    assert cal.rejected[0].index == 4 and "residual outlier" in cal.rejected[0].reason
    assert cal.rejected[0].rms_px > 5
    assert cal.intrinsics == synthetic_calibration.intrinsics
    assert cal.views_used == synthetic_calibration.views_used


def test_calibrate_outlier_rejection_off_keeps_every_view(synthetic_views):
    poses = synthetic_views[1]
    dets = [BoardDetection(True, true_corners(r, t), SIZE_PX) for r, t in poses[:5]]
    corners = dets[0].corners_xy_px.copy()
    corners[[0, 1]] = corners[[1, 0]]
    dets[0] = BoardDetection(True, corners, SIZE_PX)
    cal = calibrate_camera(dets, board=BOARD, outlier_factor=None)
    assert len(cal.views) == 5 and cal.rejected == () and cal.outlier_factor is None


def test_calibrate_too_few_views_names_the_rejected():
    grid = normalized_grid(TRUE_K, TRUE_DIST)
    images = [render(grid, *pose(r, c)) for r, c in POSES[:2]]
    images.append(np.full((480, 640), 128, dtype=np.uint8))
    with pytest.raises(
        CalibrationError, match=r"only 2 usable view\(s\) of 3.*blank\.png: no 9x6"
    ):
        calibrate_camera_from_images(images, board=BOARD, names=["a.png", "b.png", "blank.png"])


def test_calibrate_board_not_found_anywhere(synthetic_views):
    images = synthetic_views[0][:3]
    with pytest.raises(CalibrationError, match=r"only 0 usable.*no 7x5 chessboard found"):
        calibrate_camera_from_images(images, board="7x5", square_mm=20)


def test_calibrate_invalid_input(synthetic_views):
    images, poses = synthetic_views
    dets = [BoardDetection(True, true_corners(r, t), SIZE_PX) for r, t in poses[:3]]
    small = np.zeros((240, 320), dtype=np.uint8)
    with pytest.raises(InputError, match=r"image 'c' is 320x240 px but image 'a' is 640x480"):
        calibrate_camera_from_images([images[0], images[1], small], board=BOARD, names="abc")
    odd = BoardDetection(True, dets[0].corners_xy_px, (320, 240))
    with pytest.raises(InputError, match=r"view 'view 2' is 320x240 px"):
        calibrate_camera([dets[0], dets[1], odd], board=BOARD)
    short = BoardDetection(True, dets[0].corners_xy_px[:40], SIZE_PX)
    with pytest.raises(InputError, match=r"has 40 corners but the board .* has 54"):
        calibrate_camera([short, *dets], board=BOARD)
    with pytest.raises(InputError, match=r"one name per view \(3\); got 2"):
        calibrate_camera(dets, board=BOARD, names=["a", "b"])
    with pytest.raises(InputError, match=r"`detections` is empty"):
        calibrate_camera([], board=BOARD)
    with pytest.raises(InputError, match=r"`detections\[1\]` must be a BoardDetection"):
        calibrate_camera([dets[0], dets[1].corners_xy_px], board=BOARD)
    with pytest.raises(InputError, match=r"`outlier_factor` must be > 1"):
        calibrate_camera(dets, board=BOARD, outlier_factor=0.5)
    with pytest.raises(InputError, match=r"`aspect_ratio` must be finite and > 0"):
        calibrate_camera(dets, board=BOARD, aspect_ratio=0)
    with pytest.raises(InputError, match=r"`square_mm` is required"):
        calibrate_camera_from_images(images[:3], board=(9, 6))
    with pytest.raises(InputError, match=r"contradicts the board's square_mm=20"):
        calibrate_camera_from_images(images[:3], board=BOARD, square_mm=25)
    with pytest.raises(InputError, match=r"`images` is empty"):
        calibrate_camera_from_images([], board=BOARD)
    with pytest.raises(InputError, match=r"got an array of shape \(480, 640\)"):
        calibrate_camera_from_images(images[0], board=BOARD)


def test_report_lists_every_view(synthetic_views):
    images = [*synthetic_views[0][:4], np.zeros((480, 640), dtype=np.uint8)]
    names = ["v0.png", "v1.png", "v2.png", "v3.png", "dark.png"]
    cal = calibrate_camera_from_images(images, board=BOARD, names=names)
    text = calibration_report(cal)
    assert "4 of 5 views used" in text
    assert "9x6 inner corners, 20 mm squares" in text
    for name in names[:4]:
        assert any(line.startswith(name) and " yes " in line for line in text.splitlines())
    dark = next(line for line in text.splitlines() if line.startswith("dark.png"))
    assert " no " in dark and "no 9x6 chessboard found" in dark
    assert cal.views_rejected == {"dark.png": cal.rejected[0].reason}
    assert f"fx = {cal.intrinsics.fx:.3f} px" in text


# --------------------------------------------------------------------------- real data


@pytest.fixture
def real_photos(shared_data):
    """The 13 photos (RGB uint8, as lumiform.io reads them) and their folder; skips if absent."""
    folder = shared_data(REAL_DIR)
    return read_images([folder / n for n in REAL_NAMES]), folder


def reference_result(folder: Path) -> dict:
    """OpenCV's published result for its sample (left_intrinsics.yml), via FileStorage."""
    fs = cv2.FileStorage(str(folder / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    try:
        ref = {
            "K": fs.getNode("camera_matrix").mat(),
            "dist": fs.getNode("distortion_coefficients").mat().reshape(-1),
            "rms": fs.getNode("avg_reprojection_error").real(),
            "per_view": fs.getNode("per_view_reprojection_errors").mat().reshape(-1),
            "flags": int(fs.getNode("flags").real()),
        }
    finally:
        fs.release()
    return ref


def comparison_table(cal: CameraCalibration, ref: dict) -> str:
    cam, lens = cal.intrinsics, cal.intrinsics.distortion
    ours = [cam.fx, cam.fy, cam.cx, cam.cy, *lens.as_opencv(), cal.rms_px]
    theirs = [ref["K"][0, 0], ref["K"][1, 1], ref["K"][0, 2], ref["K"][1, 2], *ref["dist"]]
    theirs.append(ref["rms"])
    names = ["fx px", "fy px", "cx px", "cy px", "k1", "k2", "p1", "p2", "k3", "RMS px"]
    lines = [f"{'':8} {'lumiform':>12} {'OpenCV ref':>12} {'difference':>12}"]
    for n, a, b in zip(names, ours, theirs, strict=True):
        lines.append(f"{n:8} {a:12.5f} {b:12.5f} {a - b:+12.5f}")
    return "\n".join(lines)


@pytest.mark.realdata
def test_real_opencv_sample_matches_published_result(real_photos):
    images, folder = real_photos
    ref = reference_result(folder)
    assert ref["flags"] == cv2.CALIB_FIX_ASPECT_RATIO  # the reference's setting, reproduced
    cal = calibrate_camera_from_images(
        images, board=(9, 6), square_mm=25.0, names=REAL_NAMES, detector="classic"
    )
    print("\n" + calibration_report(cal))
    print("\n" + comparison_table(cal, ref))
    cam = cal.intrinsics
    assert cal.views_used == tuple(REAL_NAMES) and cal.rejected == ()
    # issue 5 targets: focal length 0.1 %, principal point 0.5 px, RMS 0.02 px
    assert abs(cam.fx / ref["K"][0, 0] - 1) < 1e-3
    assert abs(cam.fy / ref["K"][1, 1] - 1) < 1e-3
    assert abs(cam.cx - ref["K"][0, 2]) < 0.5 and abs(cam.cy - ref["K"][1, 2]) < 0.5
    assert abs(cal.rms_px - ref["rms"]) < 0.02
    np.testing.assert_allclose(cal.per_view_rms_px, ref["per_view"], atol=0.02)
    np.testing.assert_allclose(cam.distortion.as_opencv(), ref["dist"], atol=5e-3)


@pytest.mark.realdata
def test_real_bad_views_flagged_and_result_unchanged(real_photos):
    images, _ = real_photos
    clean = calibrate_camera_from_images(images, board=(9, 6), square_mm=25.0, names=REAL_NAMES)
    board = clean.board
    # 1. a heavily blurred copy of left05 (Gaussian, sigma 8 px): board not found
    blurred = cv2.GaussianBlur(images[4], (0, 0), 8)
    photos = [*images[:7], blurred, *images[7:]]
    names = [*REAL_NAMES[:7], "left05_blurred.jpg", *REAL_NAMES[7:]]
    with_blur = calibrate_camera_from_images(photos, board=(9, 6), square_mm=25.0, names=names)
    assert with_blur.views_rejected.keys() == {"left05_blurred.jpg"}
    assert "no 9x6 chessboard found" in with_blur.rejected[0].reason
    assert with_blur.intrinsics == clean.intrinsics and with_blur.rms_px == clean.rms_px
    # 2. a mislabelled view: left05's corners with two rows swapped
    dets = [detect_chessboard(im, board=board) for im in images]
    corners = dets[4].corners_xy_px.reshape(6, 9, 2).copy()
    corners[[1, 2]] = corners[[2, 1]]
    bad = BoardDetection(True, corners.reshape(-1, 2), (640, 480), detector="classic")
    names = [*REAL_NAMES[:3], "mislabelled", *REAL_NAMES[3:]]
    with_bad = calibrate_camera([*dets[:3], bad, *dets[3:]], board=board, names=names)
    print("\n" + calibration_report(with_bad))
    assert with_bad.views_rejected.keys() == {"mislabelled"}
    assert with_bad.rejected[0].rms_px > 10  # vs 0.16–1.18 px for the real views
    # the calibration without it is the clean one, bit for bit
    assert with_bad.intrinsics == clean.intrinsics
    assert with_bad.rms_px == clean.rms_px
    assert with_bad.views_used == clean.views_used
    np.testing.assert_array_equal(with_bad.per_view_rms_px, clean.per_view_rms_px)
    report = calibration_report(with_bad)
    line = next(x for x in report.splitlines() if x.startswith("mislabelled"))
    assert " no " in line and "residual outlier" in line
    # left02 (1.18 px, six medians) stays: it is part of the published result
    assert "left02.jpg" in with_bad.views_used


@pytest.mark.realdata
def test_real_pixel_size_and_toml(real_photos, tmp_path):
    images, folder = real_photos
    cal = calibrate_camera_from_images(images, board="9x6", square_mm=25.0, names=REAL_NAMES)
    path = tmp_path / "camera.toml"
    write_camera_calibration(path, cal)
    assert read_camera_calibration(path) == cal
    # pixel size at the board's centre is the depth over the focal length there
    # (to a few %: the boards are tilted); left01 sits ~400 mm away, fx ~536 px.
    det = detect_chessboard(read_image(folder / "left01.jpg"), board=cal.board)
    dx_mm, dy_mm = pixel_size_from_board(
        det.corners_xy_px, board=cal.board, intrinsics=cal.intrinsics
    )
    depth_mm = cal.views[0].translation_mm[2]
    assert 0.8 < dx_mm / (depth_mm / cal.intrinsics.fx) < 1.25
    assert 0.8 < dy_mm / (depth_mm / cal.intrinsics.fy) < 1.25


# --------------------------------------------------------------------------- TOML


def test_toml_round_trip_identical(synthetic_views, tmp_path):
    images = [*synthetic_views[0][:5], np.zeros((480, 640), dtype=np.uint8)]
    cal = calibrate_camera_from_images(images, board=BOARD, names=[f"{k}.png" for k in range(6)])
    assert len(cal.rejected) == 1 and cal.rejected[0].rms_px is None
    path = tmp_path / "sub" / "camera.toml"
    write_camera_calibration(path, cal)
    back = read_camera_calibration(path)
    assert back == cal
    assert (
        back.intrinsics.distortion.as_opencv().tolist()
        == cal.intrinsics.distortion.as_opencv().tolist()
    )
    assert temporary_leftovers(path) == []
    text = path.read_text()
    assert 'format = "lumiform-camera-calibration"' in text and "[intrinsics.distortion]" in text
    # an outlier rejection (with rms) and outlier_factor=None also survive
    dets = [BoardDetection(True, true_corners(r, t), SIZE_PX) for r, t in synthetic_views[1][:4]]
    c = dets[0].corners_xy_px.copy()
    c[[0, 1]] = c[[1, 0]]
    cal2 = calibrate_camera([BoardDetection(True, c, SIZE_PX), *dets], board=BOARD)
    assert cal2.rejected[0].rms_px is not None
    write_camera_calibration(path, cal2)
    assert read_camera_calibration(path) == cal2
    cal3 = calibrate_camera(dets, board=BOARD, outlier_factor=None)
    write_camera_calibration(path, cal3)
    assert read_camera_calibration(path) == cal3


def _write_valid(tmp_path) -> tuple[Path, str]:
    cam = CameraIntrinsics(800.0, 800.0, 320.0, 240.0, 640, 480, LensDistortion(k1=-0.1))
    cal = CameraCalibration(cam, 0.25, (), (), Chessboard(9, 6, 25.0), "classic", (), 5.0, 2.0)
    path = tmp_path / "camera.toml"
    write_camera_calibration(path, cal)
    return path, path.read_text()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("[board]", "[board"), r"is not valid TOML"),
        (lambda t: t.replace("lumiform-camera-calibration", "x"), r"format = 'x'"),
        (lambda t: t.replace("format_version = 1", "format_version = 9"), r"format_version = 9"),
        (lambda t: t.replace("fx = 800.0\n", ""), r"`intrinsics.fx` is required but missing"),
        (
            lambda t: t.replace("fx = 800.0", 'fx = "800"'),
            r"line 12: `intrinsics.fx` must be a number \(no quotes, no unit\); got '800'",
        ),
        (
            lambda t: t.replace("width_px = 640", "width_px = 640.5"),
            r"`intrinsics.width_px` must be a whole number .*; got 640.5",
        ),
        (
            lambda t: t.replace("fx = 800.0", "fx = -800.0"),
            r"`intrinsics.fx` must be greater than 0; got -800.0",
        ),
        (
            lambda t: t.replace("k1 = -0.1", "k1 = nan"),
            r"`intrinsics.distortion.k1` must be a finite number",
        ),
        (
            lambda t: t.replace("columns = 9", "columns = true"),
            r"`board.columns` must be a whole number .*; got True",
        ),
        (lambda t: t.replace("columns = 9", "columns = 9\ncolour = 1"), r"`board.colour` is not"),
        (
            lambda t: t.replace('kind = "chessboard"', 'kind = "charuco"'),
            r"a charuco board needs `board.marker_mm`",
        ),
    ],
)
def test_toml_malformed_files_raise(tmp_path, edit, message):
    path, text = _write_valid(tmp_path)
    path.write_text(edit(text))
    with pytest.raises(InputError, match=message) as info:
        read_camera_calibration(path)
    assert str(path) in str(info.value)


def test_toml_missing_and_binary_files(tmp_path):
    with pytest.raises(InputError, match=r"camera calibration file not found"):
        read_camera_calibration(tmp_path / "nope.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match=r"not UTF-8"):
        read_camera_calibration(tmp_path / "bin.toml")
    with pytest.raises(InputError, match=r"must be a CameraCalibration; got dict"):
        write_camera_calibration(tmp_path / "x.toml", {})
    assert not (tmp_path / "x.toml").exists()


# --------------------------------------------------------------------------- measurement


def test_undistort_points_inverts_projection():
    rvec, tvec = pose(*POSES[4])
    distorted = true_corners(rvec, tvec)
    pinhole = true_corners(rvec, tvec, dist=np.zeros(5))
    cam = CameraIntrinsics.from_opencv(TRUE_K, TRUE_DIST, SIZE_PX)
    out = undistort_points(distorted, cam)
    assert out.shape == (54, 2) and out.dtype == np.float64
    np.testing.assert_allclose(out, pinhole, atol=1e-6)
    with pytest.raises(InputError, match=r"shape \(N, 2\)"):
        undistort_points(np.zeros((3, 3)), cam)


def test_undistort_image_straightens_the_board(synthetic_views):
    # Truth: after undistortion, the corners sit on the pinhole projection.
    images, poses = synthetic_views
    cam = CameraIntrinsics.from_opencv(TRUE_K, TRUE_DIST, SIZE_PX)
    out = undistort_image(images[4], cam)
    assert out.shape == (480, 640) and out.dtype == np.float64
    det = detect_chessboard(out, board=BOARD)
    assert det.found
    err = det.corners_xy_px - true_corners(*poses[4], dist=np.zeros(5))
    assert np.abs(err).max() < 0.25
    raw = detect_chessboard(images[4], board=BOARD).corners_xy_px
    assert np.abs(raw - true_corners(*poses[4], dist=np.zeros(5))).max() > 2  # distortion was real
    f32 = undistort_image(images[4].astype(np.float32), cam)
    assert f32.dtype == np.float32
    rgb = undistort_image(np.repeat(images[4][:, :, None], 3, axis=2), cam)
    np.testing.assert_allclose(rgb[..., 1], out, atol=1e-9)


def test_undistort_image_size_mismatch():
    cam = CameraIntrinsics.from_opencv(TRUE_K, TRUE_DIST, SIZE_PX)
    with pytest.raises(InputError, match=r"is 320x240 px but the calibration is for 640x480 px"):
        undistort_image(np.zeros((240, 320)), cam)


@pytest.mark.parametrize(("fy", "roll_rad"), [(800.0, 0.0), (840.0, 0.0), (800.0, 0.5)])
def test_pixel_size_fronto_parallel_view(fy, roll_rad):
    # Truth: a board square-on at Z = 400 mm seen with focal lengths fx, fy
    # has a pixel size of Z/fx by Z/fy mm, whatever its roll in the image.
    # Tolerance 0.3 %: corner noise ~0.05 px over a ~300 px wide board.
    K = TRUE_K.copy()
    K[1, 1] = fy
    dist = np.zeros(5)
    grid = normalized_grid(K, dist)
    rvec, tvec = pose((0.0, 0.0, roll_rad), (0.0, 0.0, 400.0))
    det = detect_chessboard(render(grid, rvec, tvec), board=BOARD)
    dx_mm, dy_mm = pixel_size_from_board(det.corners_xy_px, board=BOARD)
    expect_dx, expect_dy = 400.0 / 800.0, 400.0 / fy
    if roll_rad:  # rolled board with square pixels: both axes 0.5 mm/px
        expect_dy = expect_dx
    assert abs(dx_mm / expect_dx - 1) < 3e-3
    assert abs(dy_mm / expect_dy - 1) < 3e-3
    # exact corners: exact values
    exact = pixel_size_from_board(true_corners(rvec, tvec, K=K, dist=dist), board=BOARD)
    np.testing.assert_allclose(exact, (expect_dx, expect_dy), rtol=1e-7)


def test_pixel_size_with_distortion_uses_intrinsics():
    rvec, tvec = pose((0.0, 0.0, 0.0), (0.0, 0.0, 400.0))
    corners = true_corners(rvec, tvec)  # barrel-distorted
    cam = CameraIntrinsics.from_opencv(TRUE_K, TRUE_DIST, SIZE_PX)
    corrected = pixel_size_from_board(corners, board=BOARD, intrinsics=cam)
    np.testing.assert_allclose(corrected, (0.5, 0.5), rtol=1e-6)
    raw = pixel_size_from_board(corners, board=BOARD)
    assert abs(raw[0] / 0.5 - 1) > 1e-3  # distortion ignored: a different (wrong) scale


def test_pixel_size_invalid_input():
    with pytest.raises(InputError, match=r"holds 10 corners but the board .* has 54"):
        pixel_size_from_board(np.zeros((10, 2)), board=BOARD)
    with pytest.raises(InputError, match=r"degenerate"):
        pixel_size_from_board(np.zeros((54, 2)), board=BOARD)
    with pytest.raises(InputError, match=r"NaN"):
        pixel_size_from_board(np.full((54, 2), np.nan), board=BOARD)


# --------------------------------------------------------------------------- ChArUco
#
# Views of a ChArUco board are drawn by warping OpenCV's own board image
# (``generateImage``, 10 px/mm) with the homography K [r1 r2 t] of a known
# pinhole camera (no lens distortion), rendered 4x supersampled and averaged
# down (INTER_AREA) so that edges are anti-aliased. The truth is
# ``cv2.projectPoints`` of the board's corners with that camera.

CHARUCO = CharucoBoard(7, 5, 30.0, 22.0)  # 6 x 4 = 24 corners, 210 x 150 mm
CHARUCO_K = np.array([[800.0, 0.0, 330.0], [0.0, 800.0, 235.0], [0.0, 0.0, 1.0]])
CHARUCO_POSES = [
    ((0.35, 0.0, 0.0), (0.0, 0.0, 450.0)),
    ((-0.35, 0.0, 0.05), (0.0, 0.0, 450.0)),
    ((0.0, 0.4, -0.05), (0.0, 0.0, 470.0)),
    ((0.0, -0.4, 0.1), (0.0, 0.0, 470.0)),
    ((0.25, 0.3, 0.0), (-40.0, -30.0, 520.0)),
    ((-0.25, 0.3, 0.2), (40.0, -30.0, 520.0)),
    ((0.1, 0.1, 0.5), (0.0, 0.0, 420.0)),
    ((0.2, -0.2, 0.0), (180.0, 0.0, 450.0)),  # partial: most of the board out of frame
]
PARTIAL = 7


def charuco_pose(rvec, centre_mm):
    rvec = np.asarray(rvec, dtype=np.float64)
    R, _ = cv2.Rodrigues(rvec)
    centre = np.array([CHARUCO.columns * 15.0, CHARUCO.rows * 15.0, 0.0])
    return rvec, np.asarray(centre_mm, dtype=np.float64) - R @ centre


def render_charuco(rvec, tvec, px_per_mm=10, margin_px=100, supersample=4):
    width_mm, height_mm = CHARUCO.columns * 30, CHARUCO.rows * 30
    out = (width_mm * px_per_mm + 2 * margin_px, height_mm * px_per_mm + 2 * margin_px)
    art = CHARUCO.to_opencv().generateImage(out, marginSize=margin_px)
    # art pixel (u, v) has its centre at board mm ((u + 0.5 - margin) / px_per_mm, ...)
    s, m = 1.0 / px_per_mm, (0.5 - margin_px) / px_per_mm
    art_to_mm = np.array([[s, 0.0, m], [0.0, s, m], [0.0, 0.0, 1.0]])
    q = supersample
    low_to_high = np.array([[q, 0.0, (q - 1) / 2], [0.0, q, (q - 1) / 2], [0.0, 0.0, 1.0]])
    R, _ = cv2.Rodrigues(rvec)
    H = low_to_high @ CHARUCO_K @ np.column_stack([R[:, 0], R[:, 1], tvec]) @ art_to_mm
    width, height = SIZE_PX
    high = cv2.warpPerspective(art, H, (width * q, height * q), borderValue=100)
    return cv2.resize(high, SIZE_PX, interpolation=cv2.INTER_AREA)


def charuco_truth(det, rvec, tvec):
    xy, _ = cv2.projectPoints(
        CHARUCO.object_points(det.corner_ids), rvec, tvec, CHARUCO_K, np.zeros(5)
    )
    return xy.reshape(-1, 2)


@pytest.fixture(scope="module")
def charuco_views():
    poses = [charuco_pose(r, c) for r, c in CHARUCO_POSES]
    return [render_charuco(r, t) for r, t in poses], poses


def test_charuco_board_record():
    board = CharucoBoard(7, 5, 30, 22)
    assert board.dictionary == "DICT_5X5_100" and isinstance(board.square_mm, float)
    assert board.corner_count == 24 and board.marker_count == 17
    cv_board = board.to_opencv()
    assert cv_board.getChessboardSize() == (7, 5)
    np.testing.assert_array_equal(board.object_points(), cv_board.getChessboardCorners())
    np.testing.assert_array_equal(board.object_points_mm(), board.object_points())
    pts = board.object_points(np.array([23, 0, 6]))
    assert pts.dtype == np.float64 and pts.tolist() == [
        [180.0, 120.0, 0.0],
        [30.0, 30.0, 0.0],
        [30.0, 60.0, 0.0],
    ]
    assert board.object_points([]).shape == (0, 3)
    assert "7x5 squares ChArUco" in board.describe()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((7, 5, 30.0, 30.0), r"`marker_mm` must be smaller than `square_mm`.*30\.0"),
        ((7, 5, 30.0, 0.0), r"`marker_mm` must be finite and > 0; got 0"),
        ((1, 5, 30.0, 22.0), r"`columns` must be an integer >= 2; got 1"),
        ((7, 5.5, 30.0, 22.0), r"`rows` must be an integer >= 2; got 5.5"),
        ((7, 5, 30.0, 22.0, "DICT_9X9"), r"`dictionary` must be the name .* got 'DICT_9X9'"),
        ((12, 12, 30.0, 22.0, "DICT_4X4_50"), r"needs 72 markers but dictionary .* holds 50"),
    ],
)
def test_charuco_board_invalid_spec(args, message):
    with pytest.raises(InputError, match=message):
        CharucoBoard(*args)


def test_charuco_object_points_invalid_ids():
    with pytest.raises(InputError, match=r"must lie in 0\.\.23 .* got 0\.\.24"):
        CHARUCO.object_points([0, 24])
    with pytest.raises(InputError, match=r"repeated"):
        CHARUCO.object_points([3, 3])
    with pytest.raises(InputError, match=r"integer corner ids; got dtype float64"):
        CHARUCO.object_points([1.5])


def test_detect_charuco_matches_projection(charuco_views):
    # Measured: 0.04–0.12 px RMS, 0.22 px at worst; bounds 0.2 / 0.35 px.
    images, poses = charuco_views
    for k, (image, (rvec, tvec)) in enumerate(zip(images, poses, strict=True)):
        det = detect_charuco(image, board=CHARUCO)
        assert det.found and det.reason == "" and det.detector == "charuco"
        assert det.image_size_px == SIZE_PX
        ids = det.corner_ids
        assert ids is not None and ids.dtype == np.int64 and not ids.flags.writeable
        assert np.all(np.diff(ids) > 0)  # ascending
        if k == PARTIAL:
            assert 6 <= ids.size < CHARUCO.corner_count
        else:
            assert ids.tolist() == list(range(CHARUCO.corner_count))
        err = det.corners_xy_px - charuco_truth(det, rvec, tvec)
        assert np.sqrt(np.mean(np.sum(err**2, axis=1))) < 0.2
        assert np.abs(err).max() < 0.35


@pytest.mark.parametrize("value", [0, 255])
def test_detect_charuco_without_board_not_found(value):
    det = detect_charuco(np.full((480, 640), value, dtype=np.uint8), board=CHARUCO)
    assert not det.found and det.detector == "charuco"
    assert det.corners_xy_px.shape == (0, 2) and det.corner_ids is None
    assert "no ChArUco corner found" in det.reason and "0 marker(s)" in det.reason


def test_detect_charuco_chessboard_view_not_found(synthetic_views):
    det = detect_charuco(synthetic_views[0][0], board=CHARUCO)
    assert not det.found and "no ChArUco corner found" in det.reason


def test_detect_charuco_invalid_input():
    with pytest.raises(InputError, match=r"`board` must be a CharucoBoard; got Chessboard"):
        detect_charuco(np.zeros((480, 640), dtype=np.uint8), board=BOARD)
    with pytest.raises(InputError, match=r"shape \(H, W\) or \(H, W, 3\)"):
        detect_charuco(np.zeros((2, 480, 640)), board=CHARUCO)


def test_calibrate_charuco_recovers_camera(charuco_views):
    # Truth: the pinhole camera that drew the views (fx = fy = 800, cx 330,
    # cy 235, no distortion). Tolerances: 0.5 % on focal length, 2.5 px on
    # the principal point, from ~0.1 px corner noise over 8 views of 24 or
    # fewer corners (5x looser than the chessboard test above, which has
    # 9 views of 54 corners at 0.04 px). Measured: fx 0.29 %, cx 0.004 px,
    # cy 1.6 px.
    images, poses = charuco_views
    cal = calibrate_camera_from_images(
        images,
        board=CHARUCO,
        names=[f"c{k}.png" for k in range(len(images))],
        zero_tangent_dist=True,
        fix_k3=True,
    )
    cam = cal.intrinsics
    assert cal.rejected == () and len(cal.views) == len(images)
    assert cal.detector == "charuco" and cal.board == CHARUCO
    assert abs(cam.fx / 800.0 - 1) < 5e-3 and abs(cam.fy / 800.0 - 1) < 5e-3
    assert abs(cam.cx - 330.0) < 2.5 and abs(cam.cy - 235.0) < 2.5
    assert abs(cam.distortion.k1) < 0.02
    assert cal.rms_px < 0.15
    # the partial view's pose too (object points came from its ids)
    np.testing.assert_allclose(
        cal.views[PARTIAL].rotation_vector_rad, poses[PARTIAL][0], atol=0.02
    )
    np.testing.assert_allclose(cal.views[PARTIAL].translation_mm, poses[PARTIAL][1], atol=5.0)
    assert "7x5 squares ChArUco" in calibration_report(cal)


def test_calibrate_charuco_rejects_small_views_and_no_board(charuco_views):
    images = charuco_views[0]
    dets = [detect_charuco(im, board=CHARUCO) for im in images[:4]]
    few = BoardDetection(True, dets[0].corners_xy_px[:5], SIZE_PX, corner_ids=np.arange(5))
    line = BoardDetection(True, dets[0].corners_xy_px[:6], SIZE_PX, corner_ids=np.arange(6))
    empty = detect_charuco(np.zeros((480, 640), dtype=np.uint8), board=CHARUCO)
    cal = calibrate_camera([*dets, few, line, empty], board=CHARUCO)
    reasons = cal.views_rejected
    assert cal.views_used == ("view 0", "view 1", "view 2", "view 3")
    assert "only 5 ChArUco corner(s) found; a view needs at least 6" in reasons["view 4"]
    assert "lie on one line" in reasons["view 5"]
    assert "no ChArUco corner found" in reasons["view 6"]


def test_calibrate_charuco_mixed_boards_refused(charuco_views, synthetic_views):
    cdet = detect_charuco(charuco_views[0][0], board=CHARUCO)
    with pytest.raises(InputError, match=r"carries ChArUco `corner_ids` but `board` is a Chess"):
        calibrate_camera([cdet] * 3, board=BOARD)
    chess = detect_chessboard(synthetic_views[0][0], board=BOARD)
    with pytest.raises(InputError, match=r"has no `corner_ids`"):
        calibrate_camera([chess] * 3, board=CHARUCO)
    small = CharucoBoard(5, 5, 30.0, 22.0)  # 16 corners: id 23 is not on it
    with pytest.raises(InputError, match=r"has corner id 23 but the board"):
        calibrate_camera([cdet] * 3, board=small)
    with pytest.raises(InputError, match=r"`detector`='sb' is a chessboard detector"):
        calibrate_camera_from_images(charuco_views[0][:3], board=CHARUCO, detector="sb")
    with pytest.raises(InputError, match=r"one id per corner \(24\); got 3"):
        BoardDetection(True, cdet.corners_xy_px, SIZE_PX, corner_ids=[0, 1, 2])
    with pytest.raises(InputError, match=r"`square_mm`=25 contradicts"):
        calibrate_camera_from_images(charuco_views[0][:3], board=CHARUCO, square_mm=25)


def test_chessboard_detection_has_no_corner_ids(synthetic_views):
    assert detect_chessboard(synthetic_views[0][0], board=BOARD).corner_ids is None
    assert BoardDetection(True, np.zeros((4, 2)), SIZE_PX).corner_ids is None


def test_charuco_calibration_survives_toml(tmp_path):
    """The board kind, marker size and dictionary are stored, so a ChArUco
    calibration reads back equal (not as a chessboard)."""
    from lumiform.calibrate import CameraCalibration, CameraIntrinsics, CharucoBoard
    from lumiform.calibrate import LensDistortion as Lens
    from lumiform.io import read_camera_calibration, write_camera_calibration

    cam = CameraIntrinsics(800.0, 800.0, 320.0, 240.0, 640, 480, Lens(k1=-0.1))
    board = CharucoBoard(5, 7, 20.0, 14.0, "DICT_5X5_100")
    cal = CameraCalibration(cam, 0.2, (), (), board, "charuco", (), 5.0, 2.0)
    write_camera_calibration(tmp_path / "c.toml", cal)
    back = read_camera_calibration(tmp_path / "c.toml")
    assert back == cal and isinstance(back.board, CharucoBoard)
