"""Projector–camera calibration (Moreno & Taubin) and calibrated triangulation.

Ground truth: a known camera + projector model. Exact correspondences come
from projecting analytic 3-D points (board corners, planes, a sphere) through it
with OpenCV's lens model; full captures come from rendering a chessboard under
the Gray-code patterns with that model (``_render_pose``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from lumiform.calibrate import CameraIntrinsics, Chessboard, LensDistortion
from lumiform.calibrate.procam import (
    ProcamCalibration,
    calibrate_procam,
    calibrate_procam_from_corners,
    parse_size,
    procam_report,
)
from lumiform.calibrate.projector_corners import projector_corners
from lumiform.cli import main
from lumiform.errors import CalibrationError, InputError
from lumiform.io.images import write_image
from lumiform.io.procam import (
    read_procam_calibration,
    read_procam_captures,
    write_procam_calibration,
)
from lumiform.structured import make_patterns
from lumiform.structured.procam import (
    ReferencePlane,
    camera_grid,
    height_map_from_points,
    points_from_decode,
    triangulate_procam,
)

# --- a known rig ------------------------------------------------------------------------

CAM = CameraIntrinsics(1000.0, 998.0, 321.0, 238.0, 640, 480, LensDistortion(-0.12, 0.2))
PRJ = CameraIntrinsics(
    400.0, 402.0, 131.0, 110.0, 256, 192, LensDistortion(-0.05, 0.08, 0.002, -0.001)
)


def _look_at(centre, target):
    """R, T (camera -> projector) of a projector at `centre` aimed at `target` (camera frame)."""
    z = np.subtract(target, centre) / np.linalg.norm(np.subtract(target, centre))
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: projector axes in the camera frame
    return R, -R @ np.asarray(centre, float)


_R, _T = _look_at((150.0, -20.0, 10.0), (0.0, 0.0, 440.0))
RVEC = tuple(float(v) for v in cv2.Rodrigues(_R)[0].ravel())  # camera -> projector
TVEC = tuple(float(v) for v in _T)
BOARD = Chessboard(7, 5, 20.0)
POSES = [  # board pose in the camera frame: rvec, tvec (mm)
    ((0.25, 0.15, 0.02), (-65.0, -45.0, 430.0)),
    ((-0.2, 0.3, 0.05), (-70.0, -40.0, 420.0)),
    ((0.1, -0.3, -0.03), (-55.0, -50.0, 450.0)),
    ((-0.3, -0.1, 0.1), (-60.0, -35.0, 410.0)),
    ((0.3, 0.3, -0.05), (-75.0, -55.0, 470.0)),
]


def _truth(cam: CameraIntrinsics = CAM, prj: CameraIntrinsics = PRJ) -> ProcamCalibration:
    return ProcamCalibration(cam, prj, RVEC, TVEC, 0.0, 0.0, 0.0, (), (), BOARD, ())


def _board_pose_in_projector(rvec, tvec):
    R = cv2.Rodrigues(np.array(RVEC))[0]
    Rb = cv2.Rodrigues(np.array(rvec, float))[0]
    return cv2.Rodrigues(R @ Rb)[0], R @ np.array(tvec, float) + np.array(TVEC)


def _exact_corners():
    obj = BOARD.object_points_mm()
    cams, prjs = [], []
    for rvec, tvec in POSES:
        xy, _ = cv2.projectPoints(
            obj, np.array(rvec), np.array(tvec), CAM.camera_matrix(), CAM.distortion.as_opencv()
        )
        rp, tp = _board_pose_in_projector(rvec, tvec)
        uv, _ = cv2.projectPoints(obj, rp, tp, PRJ.camera_matrix(), PRJ.distortion.as_opencv())
        cams.append(xy.reshape(-1, 2))
        prjs.append(uv.reshape(-1, 2))
    return cams, prjs


def _project(X, cam):
    """OpenCV's pinhole + Brown–Conrady projection of points (N, 3) in the device frame.

    Written out here (the same formula as ``cv2.projectPoints``, checked in
    ``test_projection_formula``) because projectPoints is slow on millions of points.
    """
    x, y = X[:, 0] / X[:, 2], X[:, 1] / X[:, 2]
    k1, k2, p1, p2, k3 = cam.distortion.as_opencv()
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([cam.fx * xd + cam.cx, cam.fy * yd + cam.cy], axis=1)


def test_projection_formula():
    X = np.random.default_rng(1).uniform([-100, -80, 300], [100, 80, 600], (50, 3))
    want, _ = cv2.projectPoints(
        X, np.zeros(3), np.zeros(3), PRJ.camera_matrix(), PRJ.distortion.as_opencv()
    )
    np.testing.assert_allclose(_project(X, PRJ), want.reshape(-1, 2), atol=1e-9)


def _render_pose(rvec, tvec, patterns, *, black=0.12, white=0.9, ambient=0.04, ss=2):
    """Camera frames of a chessboard under every pattern (ss × ss supersampled, 8 bit).

    Camera ray → board plane → albedo (chessboard of (7+1) × (5+1) squares in a
    white surround) × (ambient + projector light at the projector pixel the
    point falls in). Lens distortion of both devices included.
    """
    H, W = CAM.height_px, CAM.width_px
    xs = (np.arange(W * ss) + 0.5) / ss - 0.5
    ys = (np.arange(H * ss) + 0.5) / ss - 0.5
    gx, gy = np.meshgrid(xs, ys)
    pix = np.stack([gx.ravel(), gy.ravel()], axis=1)
    n = cv2.undistortPoints(
        pix.reshape(-1, 1, 2),
        CAM.camera_matrix(),
        CAM.distortion.as_opencv(),
        R=None,
        P=np.eye(3),
        criteria=(3, 50, 1e-12),
    ).reshape(-1, 2)
    d = np.c_[n, np.ones(len(n))]
    Rb = cv2.Rodrigues(np.array(rvec, float))[0]
    t = np.array(tvec, float)
    normal = np.ascontiguousarray(Rb[:, 2])
    X = ((normal @ t) / (d @ normal))[:, None] * d
    local = (X - t) @ Rb  # board coordinates
    sq = BOARD.square_mm
    i = np.floor(local[:, 0] / sq + 1)
    j = np.floor(local[:, 1] / sq + 1)
    inside = (i >= 0) & (i <= BOARD.columns) & (j >= 0) & (j <= BOARD.rows)
    albedo = np.where(inside & ((i + j) % 2 == 0), black, white)
    R = cv2.Rodrigues(np.array(RVEC))[0]
    Xp = X @ np.ascontiguousarray(R.T) + np.array(TVEC)
    uv = _project(Xp, PRJ)
    u = np.rint(uv[:, 0]).astype(np.int64)
    v = np.rint(uv[:, 1]).astype(np.int64)
    lit = (u >= 0) & (u < PRJ.width_px) & (v >= 0) & (v < PRJ.height_px) & (Xp[:, 2] > 0)
    idx = np.where(lit, v * PRJ.width_px + u, PRJ.width_px * PRJ.height_px)  # last: dark
    gain = (255.0 * albedo).astype(np.float32)
    frames = np.empty((patterns.n_patterns, H, W), np.uint8)
    for k, pattern in enumerate(patterns.stack):
        lut = np.append(pattern.ravel(), 0).astype(np.float32) / 255.0
        img = (gain * (ambient + (1 - ambient) * lut[idx])).reshape(H * ss, W * ss)
        area = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)  # the ss × ss mean
        frames[k] = np.clip(np.rint(area), 0, 255)
    return frames


@pytest.fixture(scope="module")
def gray_patterns():
    return make_patterns(PRJ.width_px, PRJ.height_px, scheme="gray", axis="xy", white_black=True)


@pytest.fixture(scope="module")
def rendered(gray_patterns):
    """Four poses rendered (the fifth is left out to keep the test time down)."""
    return [_render_pose(r, t, gray_patterns) for r, t in POSES[:4]]


# --- local homographies -----------------------------------------------------------------


def _homography_maps(H, shape):
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    p = H @ np.stack([cols.ravel(), rows.ravel(), np.ones(cols.size)])
    uv = (p[:2] / p[2]).reshape(2, *shape)
    return uv


def test_projector_corners_integer_codes_and_outliers():
    """Integer codes (what Gray code gives) of a known homography, plus wrong-bit outliers.

    Truth: ``π(H c)``. Tolerance 0.05 projector px: the fit averages ~250
    quantised codes (each ±0.5 px) in a 17 × 17 window; a least-squares fit
    without RANSAC is pulled off by the outliers (checked: > 0.2 px).
    """
    H = np.array([[0.52, 0.03, 11.0], [-0.02, 0.49, 7.0], [1e-5, -2e-5, 1.0]])
    uv = _homography_maps(H, (80, 100))
    codes = np.floor(uv + 0.5)  # the projector pixel whose centre is nearest
    rng = np.random.default_rng(4)
    bad = rng.random(codes.shape[1:]) < 0.12
    codes_bad = codes.copy()
    codes_bad[0][bad] += 2.0 ** rng.integers(3, 7, bad.sum())  # a wrong Gray bit
    corners = np.array([[40.3, 30.6], [61.7, 52.2]])
    p = H @ np.c_[corners, np.ones(2)].T
    truth = (p[:2] / p[2]).T
    res = projector_corners(codes_bad, corners)
    assert res.ok.all()
    assert np.abs(res.projector_xy_px - truth).max() < 0.05
    assert np.all(res.inliers < res.pixels) and np.all(res.inliers > 0.8 * res.pixels)
    assert 0.2 < np.nanmax(res.residual_px) < 0.6  # quantisation: 1/sqrt(12) per axis
    naive = projector_corners(codes_bad, corners, ransac_px=1e6)
    assert np.abs(naive.projector_xy_px - truth).max() > 0.2
    # dtype and shapes
    assert res.projector_xy_px.dtype == np.float64 and res.projector_xy_px.shape == (2, 2)


def test_projector_corners_sparse_and_edge():
    uv = _homography_maps(np.eye(3), (40, 40))
    uv[:, :20, :] = np.nan  # top half not decoded
    res = projector_corners(uv, [[20.0, 10.0], [20.0, 30.0], [1.0, 30.0]])
    assert res.ok.tolist() == [False, True, False]
    assert "only 0 decoded pixels" in res.reason[0] and "need 64" in res.reason[0]
    assert "leaves the image" in res.reason[2]
    assert np.isnan(res.projector_xy_px[0]).all()
    np.testing.assert_allclose(res.projector_xy_px[1], [20.0, 30.0], atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"projector_px": np.zeros((40, 40))}, r"shape \(2, H, W\)"),
        ({"half_window_px": 1}, "half_window_px"),
        ({"min_pixels": 3}, "min_pixels"),
        ({"ransac_px": 0.0}, "ransac_px"),
        ({"corners_xy_px": [[1.0, np.nan]]}, "NaN"),
    ],
)
def test_projector_corners_invalid(kwargs, match):
    args = {"projector_px": np.zeros((2, 40, 40)), "corners_xy_px": [[20.0, 20.0]]}
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        projector_corners(args.pop("projector_px"), args.pop("corners_xy_px"), **args)


# --- calibration ------------------------------------------------------------------------


def test_calibrate_from_exact_corners_recovers_rig():
    """Exact corners of 5 poses → the known intrinsics, R and T (1e-6 relative: LM to 1e-10)."""
    cams, prjs = _exact_corners()
    cal = calibrate_procam_from_corners(
        cams,
        prjs,
        board=BOARD,
        camera_size_px=(640, 480),
        projector_size_px=(256, 192),
        fix_k3=True,
    )
    for got, want in ((cal.camera, CAM), (cal.projector, PRJ)):
        for name in ("fx", "fy", "cx", "cy"):
            assert getattr(got, name) == pytest.approx(getattr(want, name), rel=1e-6)
        np.testing.assert_allclose(
            got.distortion.as_opencv(), want.distortion.as_opencv(), atol=1e-6
        )
    np.testing.assert_allclose(cal.rotation_vector_rad, RVEC, atol=1e-8)
    np.testing.assert_allclose(cal.translation_mm, TVEC, atol=1e-5)
    assert cal.baseline_mm == pytest.approx(math.hypot(*TVEC), rel=1e-8)
    assert cal.camera_rms_px < 1e-5 and cal.projector_rms_px < 1e-5
    assert cal.per_view_rms_px.shape == (5, 2)
    for view, (rvec, tvec) in zip(cal.views, POSES, strict=True):
        np.testing.assert_allclose(view.rotation_vector_rad, rvec, atol=1e-8)
        np.testing.assert_allclose(view.translation_mm, tvec, atol=1e-5)
        assert view.corners == BOARD.corner_count
    # without refinement of the intrinsics (kamino410's setting) the result is the same here
    fixed = calibrate_procam_from_corners(
        cams,
        prjs,
        board=BOARD,
        camera_size_px=(640, 480),
        projector_size_px=(256, 192),
        fix_k3=True,
        refine_intrinsics=False,
    )
    assert fixed.projector.fx == pytest.approx(PRJ.fx, rel=1e-6)
    assert "CALIB_FIX_INTRINSIC" in fixed.flags and "refine_intrinsics" in cal.flags


def test_calibrate_from_corners_with_missing_projector_corners():
    cams, prjs = _exact_corners()
    prjs[1][:10] = np.nan  # ten corners without projector coordinates
    cal = calibrate_procam_from_corners(
        cams,
        prjs,
        board=BOARD,
        camera_size_px=(640, 480),
        projector_size_px=(256, 192),
        fix_k3=True,
    )
    assert cal.views[1].corners == BOARD.corner_count - 10
    assert cal.projector.fx == pytest.approx(PRJ.fx, rel=1e-6)


def test_calibrate_from_corners_too_few():
    cams, prjs = _exact_corners()
    kw = {"board": BOARD, "camera_size_px": (800, 600), "projector_size_px": (256, 192)}
    with pytest.raises(CalibrationError, match="at least 3 usable chessboard poses; got 2"):
        calibrate_procam_from_corners(cams[:2], prjs[:2], **kw)
    prjs[0][5:] = np.nan
    with pytest.raises(CalibrationError, match="only 5 corners with projector coordinates"):
        calibrate_procam_from_corners(cams, prjs, **kw)
    with pytest.raises(InputError, match="one array per pose"):
        calibrate_procam_from_corners(cams, prjs[:4], **kw)


@pytest.mark.slow
def test_calibrate_procam_on_rendered_captures(rendered, gray_patterns):
    """The whole path on captures rendered with a known rig (decode → corners → calibration).

    Observed (regression numbers, this renderer): focal lengths 0.3 % off,
    principal points up to 4 px, baseline 0.06 %, RMS 0.14 / 0.10 px. The
    error comes from the render, not the method: 2 × 2 supersampling leaves
    the square edges aliased, so ``cornerSubPix`` is only good to ~0.1 px. The
    tolerances (1 %, 8 px, 0.5 %, 0.3 px) are about twice to three times those.
    """
    cal = calibrate_procam(rendered, gray_patterns, board=BOARD)
    assert len(cal.views) == 4 and not cal.rejected
    for got, want in ((cal.camera, CAM), (cal.projector, PRJ)):
        assert got.fx == pytest.approx(want.fx, rel=1e-2)
        assert got.fy == pytest.approx(want.fy, rel=1e-2)
        assert abs(got.cx - want.cx) < 8 and abs(got.cy - want.cy) < 8
    assert cal.baseline_mm == pytest.approx(math.hypot(*TVEC), rel=5e-3)
    assert cal.camera_rms_px < 0.3 and cal.projector_rms_px < 0.3
    report = procam_report(cal)
    assert "baseline |T|" in report and "view 3" in report


@pytest.mark.slow
def test_projector_corners_on_rendered_pose(rendered, gray_patterns):
    """Transferred corners against the projector pixels of the true corners (< 0.1 px RMS)."""
    from lumiform.calibrate import detect_chessboard
    from lumiform.structured import decode

    caps = rendered[0]
    det = detect_chessboard(caps[gray_patterns.index("white")], board=BOARD)
    assert det.found
    res = decode(caps, gray_patterns, min_modulation=2.5 / 255, dark_threshold=0.0)
    lit = caps[-2].astype(int) - caps[-1] > 40
    pc = projector_corners(np.where(lit, res.projector_px, np.nan), det.corners_xy_px)
    rp, tp = _board_pose_in_projector(*POSES[0])
    uv, _ = cv2.projectPoints(
        BOARD.object_points_mm(), rp, tp, PRJ.camera_matrix(), PRJ.distortion.as_opencv()
    )
    err = pc.projector_xy_px - uv.reshape(-1, 2)
    assert pc.ok.all()
    assert math.sqrt(np.mean(np.sum(err**2, axis=1))) < 0.1
    # the whole decoded capture, ray–ray: the lit board pixels lie on the board's plane
    cloud = points_from_decode(res, _truth(), max_gap_mm=5.0)
    assert cloud.points_mm.shape == (480, 640, 3)
    rb = cv2.Rodrigues(np.array(POSES[0][0]))[0]
    on_board = cloud.valid & lit
    dist = (cloud.points_mm[on_board] - POSES[0][1]) @ rb[:, 2]
    # integer Gray codes: one projector column is Z²/(b f) = 450²/(152 · 400) ≈ 3.3 mm of
    # depth here, so quantisation alone gives ~1 mm RMS (3.3/√12); observed 0.80 mm
    assert on_board.sum() > 50_000 and math.sqrt(np.mean(dist**2)) < 1.2
    assert abs(np.mean(dist)) < 0.2  # no bias
    with pytest.raises(
        InputError, match="captures are 640x480 px but the camera was calibrated at 64x48"
    ):
        points_from_decode(res, _truth(CameraIntrinsics(1000.0, 1000.0, 1.0, 1.0, 64, 48)))


@pytest.mark.slow
def test_calibrate_procam_bad_input(rendered, gray_patterns):
    blank = np.zeros_like(rendered[0])
    with pytest.raises(CalibrationError) as info:
        calibrate_procam(
            [rendered[0], rendered[1], blank], gray_patterns, board=BOARD, names=["a", "b", "c"]
        )
    msg = str(info.value)
    assert "got 2" in msg and "c: in the white frame: no 7x5 chessboard found" in msg
    # nothing lit enough: every corner lacks decoded pixels
    with pytest.raises(CalibrationError, match="only 0 of 35 corners got projector coordinates"):
        calibrate_procam(rendered[:3], gray_patterns, board=BOARD, black_threshold=255)
    with pytest.raises(InputError, match="N = 34 frames"):
        calibrate_procam([rendered[0][:-1]] * 3, gray_patterns, board=BOARD)
    col_only = make_patterns(256, 192, scheme="gray", axis="x", white_black=True)
    with pytest.raises(InputError, match="axis='xy'"):
        calibrate_procam(rendered[:3], col_only, board=BOARD)
    with pytest.raises(InputError, match="empty"):
        calibrate_procam([], gray_patterns, board=BOARD)
    with pytest.raises(InputError, match="one name per pose"):
        calibrate_procam(rendered[:3], gray_patterns, board=BOARD, names=["a"])


# --- triangulation ----------------------------------------------------------------------


def _rays(xy):
    n = cv2.undistortPoints(
        xy.reshape(-1, 1, 2),
        CAM.camera_matrix(),
        CAM.distortion.as_opencv(),
        R=None,
        P=np.eye(3),
        criteria=(3, 100, 1e-14),
    ).reshape(-1, 2)
    return np.c_[n, np.ones(len(n))]


def _to_projector(X):
    R = cv2.Rodrigues(np.array(RVEC))[0]
    uv, _ = cv2.projectPoints(
        X @ R.T + np.array(TVEC),
        np.zeros(3),
        np.zeros(3),
        PRJ.camera_matrix(),
        PRJ.distortion.as_opencv(),
    )
    return uv.reshape(-1, 2)


def _plane_scene():
    xy = camera_grid((480, 640))[::7, ::9].reshape(-1, 2)
    d = _rays(xy)
    normal = np.array([0.15, -0.1, -1.0]) / np.linalg.norm([0.15, -0.1, -1.0])
    point = np.array([0.0, 0.0, 450.0])
    X = ((point @ normal) / (d @ normal))[:, None] * d
    return xy, X


def _sphere_scene(radius=40.0, centre=(10.0, -5.0, 420.0)):
    xy = camera_grid((480, 640))[::5, ::5].reshape(-1, 2)
    d = _rays(xy)
    c = np.array(centre)
    # |s d - c|² = r²: nearest root
    a = np.einsum("ij,ij->i", d, d)
    b = -2 * d @ c
    disc = b * b - 4 * a * (c @ c - radius**2)
    hit = disc > 0
    s = (-b[hit] - np.sqrt(disc[hit])) / (2 * a[hit])
    return xy[hit], s[:, None] * d[hit], c, radius


@pytest.mark.parametrize("scene", ["plane", "sphere"])
@pytest.mark.parametrize("axis", ["xy", "x", "y"])
def test_triangulate_exact_correspondences(scene, axis):
    """Known surfaces through the known rig (both lenses distorted): exact to 1e-6 mm.

    1e-6 mm: the iterative undistortion is run to 1e-12 px and Newton to
    1e-9 px; a projector pixel is ~1 mm here, so anything looser is a bug.
    """
    xy, X = _plane_scene() if scene == "plane" else _sphere_scene()[:2]
    uv = _to_projector(X)
    coord = uv if axis == "xy" else uv[:, 0 if axis == "x" else 1]
    res = triangulate_procam(xy, coord, _truth(), axis=axis)
    assert res.valid.all()
    assert res.points_mm.dtype == np.float64 and res.points_mm.shape == X.shape
    assert np.abs(res.points_mm - X).max() < 1e-6
    if axis == "xy":
        assert res.gap_mm is not None and np.nanmax(res.gap_mm) < 1e-6
        assert res.method == "rays"
    else:
        assert res.gap_mm is None and res.method == "plane"
    if scene == "sphere":
        _, _, c, r = _sphere_scene()
        assert np.abs(np.linalg.norm(res.points_mm - c, axis=1) - r).max() < 1e-6


def test_triangulate_distortion_matters():
    """Ignoring the projector's lens (a plane per column) errs by far more than 1e-6 mm."""
    xy, X = _plane_scene()
    uv = _to_projector(X)
    no_lens = _truth(prj=CameraIntrinsics(PRJ.fx, PRJ.fy, PRJ.cx, PRJ.cy, 256, 192))
    res = triangulate_procam(xy, uv[:, 0], no_lens, axis="x")
    assert np.nanmax(np.abs(res.points_mm - X)) > 0.1


def test_triangulate_invalid_and_noise():
    xy, X = _plane_scene()
    uv = _to_projector(X)
    uv[:5] = np.nan
    uv[5:10, 1] += 15.0  # a wrong row code: the rays no longer meet
    res = triangulate_procam(xy, uv, _truth(), axis="xy", max_gap_mm=1.0)
    assert not res.valid[:10].any() and res.valid[10:].all()
    assert np.isnan(res.points_mm[:10]).all() and np.isnan(res.gap_mm[:10]).all()
    # keeps the leading shape of a dense map
    grid = camera_grid((6, 8))
    res = triangulate_procam(grid, np.full((6, 8), np.nan), _truth())
    assert res.points_mm.shape == (6, 8, 3) and not res.valid.any()
    assert res.depth_mm.shape == (6, 8)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((np.zeros((4, 3)), np.zeros(4)), {}, r"shape \(\.\.\., 2\)"),
        ((np.zeros((4, 2)), np.zeros(4)), {"axis": "xy"}, r"shape \(4, 2\) for axis='xy'"),
        ((np.zeros((4, 2)), np.zeros(4)), {"axis": "z"}, "axis"),
        ((np.zeros((4, 2)), np.zeros(4)), {"max_gap_mm": 1.0}, "max_gap_mm"),
    ],
)
def test_triangulate_bad_input(args, kwargs, match):
    with pytest.raises(InputError, match=match):
        triangulate_procam(*args, _truth(), **kwargs)
    with pytest.raises(InputError, match="ProcamCalibration"):
        triangulate_procam(np.zeros((4, 2)), np.zeros(4), CAM)


def test_height_map_sphere_on_plane():
    """A sphere cap triangulated from exact correspondences, heights on a fitted plane.

    The cap's top is ``r − (distance of the centre below the plane)`` high;
    with 1 mm cells the cell mean near the top is within 0.05 mm of it.
    """
    xy, X, c, r = _sphere_scene()
    res = triangulate_procam(xy, _to_projector(X), _truth(), axis="xy")
    plane = ReferencePlane((0.0, 0.0, -1.0), (0.0, 0.0, c[2]))  # through the centre
    hm = height_map_from_points(res.points_mm, plane=plane, pixel_size_mm=1.0)
    assert np.nanmax(hm.z_mm) == pytest.approx(r, abs=0.05)
    assert hm.pixel_size_mm == (1.0, 1.0)
    assert hm.meta["plane_point_mm"] == [0.0, 0.0, c[2]]
    # a plane fitted to points on a plane gives zero heights
    xy, Xp = _plane_scene()
    fit = ReferencePlane.fit(Xp)
    assert np.abs(fit.distance_mm(Xp)).max() < 1e-9
    flat = height_map_from_points(Xp, plane=fit, pixel_size_mm=5.0)
    assert np.nanmax(np.abs(flat.z_mm)) < 1e-9
    assert fit.normal[2] < 0  # toward the camera


def test_reference_plane_and_height_map_invalid():
    with pytest.raises(InputError, match="zero vector"):
        ReferencePlane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    with pytest.raises(InputError, match="at least 3 finite points"):
        ReferencePlane.fit(np.full((5, 3), np.nan))
    with pytest.raises(InputError, match="no finite point"):
        height_map_from_points(
            np.full((5, 3), np.nan), plane=ReferencePlane.at_depth(10.0), pixel_size_mm=1.0
        )
    with pytest.raises(InputError, match="too large"):
        height_map_from_points(
            [[0.0, 0.0, 10.0], [1e6, 1e6, 10.0]],
            plane=ReferencePlane.at_depth(10.0),
            pixel_size_mm=0.01,
        )
    with pytest.raises(InputError, match="pixel_size_mm"):
        height_map_from_points(
            [[0.0, 0.0, 10.0]], plane=ReferencePlane.at_depth(10.0), pixel_size_mm=0
        )


# --- files and the command line ---------------------------------------------------------


def test_calibration_toml_round_trip(tmp_path):
    cams, prjs = _exact_corners()
    cal = calibrate_procam_from_corners(
        cams,
        prjs,
        board=BOARD,
        camera_size_px=(640, 480),
        projector_size_px=(256, 192),
        fix_k3=True,
    )
    path = tmp_path / "sub" / "procam.toml"
    write_procam_calibration(path, cal)
    back = read_procam_calibration(path)
    assert back == cal
    text = path.read_text()
    path.write_text(text.replace("lumiform-procam-calibration", "something-else"))
    with pytest.raises(InputError, match="not a lumiform projector-camera calibration"):
        read_procam_calibration(path)
    path.write_text(text.replace("fx = ", "fx_ = ", 1))
    with pytest.raises(InputError, match=r"`camera\.fx` is required but missing"):
        read_procam_calibration(path)
    with pytest.raises(InputError, match="ProcamCalibration"):
        write_procam_calibration(path, CAM)  # type: ignore[arg-type]


def _write_captures(root, stacks):
    for k, stack in enumerate(stacks):
        folder = root / f"capture_{k}"
        folder.mkdir(parents=True)
        for i, frame in enumerate(stack):
            write_image(folder / f"graycode_{i:02d}.png", frame)


@pytest.mark.slow
def test_read_captures_and_cli(tmp_path, rendered, gray_patterns):
    _write_captures(tmp_path / "poses", rendered[:3])
    names, stacks = read_procam_captures(tmp_path / "poses", frames=gray_patterns.n_patterns)
    assert names == ["capture_0", "capture_1", "capture_2"]
    assert all(np.array_equal(a, b) for a, b in zip(stacks, rendered[:3], strict=True))
    out = tmp_path / "procam.toml"
    argv = [
        "calibrate",
        "procam",
        str(tmp_path / "poses"),
        "--projector",
        "256x192",
        "--board",
        "7x5",
        "--square-mm",
        "20",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    cal = read_procam_calibration(out)
    assert cal.projector.fx == pytest.approx(PRJ.fx, rel=1e-2)
    # wrong projector resolution: another frame count, exit 2 with the reason
    argv[4] = "1024x768"
    assert main(argv) == 2
    (tmp_path / "poses" / "capture_1" / "graycode_07.png").unlink()
    with pytest.raises(InputError, match=r"misses frames \[7\]"):
        read_procam_captures(tmp_path / "poses")
    with pytest.raises(InputError, match="no capture_"):
        read_procam_captures(tmp_path)
    with pytest.raises(InputError, match="does not exist"):
        read_procam_captures(tmp_path / "nothing")


def test_parse_size():
    assert parse_size(" 1920 x 1080 ") == (1920, 1080)
    with pytest.raises(InputError, match="WIDTHxHEIGHT"):
        parse_size("1024")
