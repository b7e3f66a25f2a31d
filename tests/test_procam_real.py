"""Projector–camera calibration and triangulation on real captures (``sl/procam``).

kamino410/procam-calibration ``sample_data``: three poses of a printed
chessboard (9 × 7 inner corners, 75 mm squares), 1280 × 1024 camera, 1024 × 768
projector, Gray code with inverses (10 + 10 bits), white, black; and the
upstream Moreno–Taubin calibration from five poses (two of which are not in
the data), ``calibration_result.xml``.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from lumiform.calibrate import Chessboard, detect_chessboard
from lumiform.calibrate.procam import calibrate_procam
from lumiform.calibrate.projector_corners import projector_corners
from lumiform.io.procam import read_procam_captures
from lumiform.structured import decode, make_patterns
from lumiform.structured.procam import ReferencePlane, camera_grid, triangulate_procam

pytestmark = pytest.mark.realdata

BOARD = Chessboard(9, 7, 75.0)


@pytest.fixture(scope="module")
def procam_root() -> Path:
    from conftest import shared_data_root

    root = shared_data_root() / "sl/procam/sample_data"
    if not root.exists():
        pytest.skip(f"real data not found: {root} (set LUMIFORM_DATA to the shared data folder)")
    return root


@pytest.fixture(scope="module")
def patterns():
    return make_patterns(1024, 768, scheme="gray", axis="xy", white_black=True)


@pytest.fixture(scope="module")
def captures(procam_root, patterns):
    names, stacks = read_procam_captures(procam_root, frames=patterns.n_patterns)
    assert names == ["capture_0", "capture_1", "capture_2"]
    return stacks


@pytest.fixture(scope="module")
def calibration(captures, patterns):
    return calibrate_procam(captures, patterns, board=BOARD, names=["c0", "c1", "c2"])


def upstream(root: Path) -> dict[str, np.ndarray]:
    fs = cv2.FileStorage(str(root / "calibration_result.xml"), cv2.FILE_STORAGE_READ)
    keys = ("cam_int", "cam_dist", "proj_int", "proj_dist", "roration", "translation")
    out = {k: np.asarray(fs.getNode(k).mat(), dtype=np.float64) for k in keys}
    out["rms"] = np.array(fs.getNode("rms").real())
    fs.release()
    return out


@pytest.mark.slow
def test_gray_decoder_agrees_with_opencv_get_proj_pixel(captures, patterns):
    """Our Gray decoder vs ``cv2.structured_light.GrayCodePattern.getProjPixel``.

    Same thresholds (OpenCV's ``whiteThreshold`` = 5: a pixel is an error when
    any pattern differs from its inverse by less; ours: ``min_modulation`` =
    2.5/255 of full scale, half the smallest difference). Checked on every
    pixel of every 8th camera row of capture_0 (163 840 pixels; the per-pixel
    Python call costs ~13 µs, the whole image would take ~20 s, and
    ``benchmarks/procam_calibration.py --full-opencv-check`` does all three): the two
    decoders agree exactly on every pixel both decode, and ours decodes every
    pixel OpenCV decodes. Ours also decodes pixels OpenCV refuses: it accepts
    one weak bit per axis, the bit whose stripe edge the pixel sits on (either
    value is off by at most one projector pixel, see ``decode``); those are
    checked to be within one projector pixel of their neighbours' codes.
    """
    caps = captures[0]
    ours = decode(caps, patterns, min_modulation=2.5 / 255, dark_threshold=0.0)
    gcp = cv2.structured_light.GrayCodePattern.create(1024, 768)
    gcp.setWhiteThreshold(5)
    frames = [np.ascontiguousarray(f) for f in caps[:40]]
    rows = range(0, caps.shape[1], 8)
    both = mismatch = only_ours = only_cv = 0
    extra: list[tuple[int, int]] = []
    for y in rows:
        for x in range(caps.shape[2]):
            err, (u, v) = gcp.getProjPixel(frames, x, y)
            mine = bool(ours.valid[y, x])
            if err:
                if mine:
                    only_ours += 1
                    extra.append((y, x))
                continue
            if not mine:
                only_cv += 1
                continue
            both += 1
            mismatch += (int(ours.code[0, y, x]), int(ours.code[1, y, x])) != (u, v)
    assert both > 50_000  # about half the image sees the board or the wall lit
    assert mismatch == 0
    assert only_cv == 0
    # the extra pixels carry codes continuous with their row: a pixel's column
    # code is within one projector pixel of the median of its 7 neighbours (95 %)
    code_x = ours.code[0].astype(np.float64)
    code_x[~ours.valid] = np.nan
    off = [abs(code_x[y, x] - np.nanmedian(code_x[y, max(x - 3, 0) : x + 4])) for y, x in extra]
    assert np.nanpercentile(off, 95) <= 1.0  # measured 0.5: the edge bit moves a code by one


def test_calibration_against_upstream(calibration, procam_root):
    """Camera focal lengths within 2 % of the upstream five-pose result (issue target)."""
    up = upstream(procam_root)
    cal = calibration
    assert len(cal.views) == 3 and not cal.rejected
    assert cal.camera.fx == pytest.approx(up["cam_int"][0, 0], rel=0.02)
    assert cal.camera.fy == pytest.approx(up["cam_int"][1, 1], rel=0.02)
    # RMS reprojection, reported per device and per pose; upstream stereo RMS 0.857 px
    assert cal.camera_rms_px < 0.5 and cal.projector_rms_px < 0.5
    assert cal.stereo_rms_px < float(up["rms"])
    assert np.all(cal.per_view_rms_px < 0.6)
    # the vertical baseline component is well determined and agrees within 1 %
    assert cal.translation_mm[1] == pytest.approx(up["translation"][1, 0], rel=0.01)


@pytest.mark.xfail(
    strict=True,
    reason="upstream projector fx = 3954 px (five poses) does not fit these three poses: "
    "with it the transferred corners reproject at 2.28 px RMS against 0.23 px at our "
    "fx ~1894 px (test_upstream_projector_inconsistent_with_these_poses)",
)
def test_projector_focal_within_2pct_of_upstream(calibration, procam_root):
    up = upstream(procam_root)
    assert calibration.projector.fx == pytest.approx(up["proj_int"][0, 0], rel=0.02)


@pytest.mark.xfail(
    strict=True,
    reason="|T| = 675 mm here vs 644 mm upstream (+4.8 %): T_z differs (-239 vs -101 mm) with "
    "the projector focal length; T_y agrees within 1 %",
)
def test_baseline_within_2pct_of_upstream(calibration, procam_root):
    up = upstream(procam_root)
    assert calibration.baseline_mm == pytest.approx(np.linalg.norm(up["translation"]), rel=0.02)


def _transferred_corners(caps, patterns):
    det = detect_chessboard(caps[patterns.index("white")], board=BOARD)
    res = decode(caps, patterns, min_modulation=2.5 / 255, dark_threshold=0.0)
    lit = caps[patterns.index("white")].astype(int) - caps[patterns.index("black")] > 40
    maps = np.where(lit, res.projector_px, np.nan)
    return det, maps, projector_corners(maps, det.corners_xy_px)


def test_upstream_projector_inconsistent_with_these_poses(captures, patterns, procam_root):
    """Why the projector target is missed: the upstream projector model misfits these data.

    For each pose the board pose is fitted (``solvePnP``) to the transferred
    projector corners with the projector intrinsics held fixed. Upstream's
    give 2.28 px RMS (holding only its focal length, 3954 px, and refitting the
    other intrinsics still leaves 1.31 px: ``benchmarks/procam_calibration.py``);
    a free calibration of the same corners: 0.23 px. The corners are the
    method's, not our decoder's: OpenCV's gives the same codes (test above).
    """
    up = upstream(procam_root)
    obj = BOARD.object_points_mm()
    objs, pts = [], []
    for caps in captures:
        _, _, pc = _transferred_corners(caps, patterns)
        objs.append(obj[pc.ok].astype(np.float32))
        pts.append(pc.projector_xy_px[pc.ok].astype(np.float32))
    err = []
    for o, p in zip(objs, pts, strict=True):
        _, r, t = cv2.solvePnP(o, p, up["proj_int"], up["proj_dist"])
        q, _ = cv2.projectPoints(o, r, t, up["proj_int"], up["proj_dist"])
        err.append(np.sum((q.reshape(-1, 2) - p) ** 2, axis=1))
    rms_upstream = math.sqrt(float(np.mean(np.concatenate(err))))
    rms_free, *_ = cv2.calibrateCamera(objs, pts, (1024, 768), None, None)
    assert rms_free < 0.3
    assert rms_upstream > 1.5 > 5 * rms_free  # observed 2.28 and 0.23 px


def test_triangulated_board_is_flat_with_75mm_squares(calibration, captures, patterns):
    """Triangulate every pose with the calibration (in-sample: the same three poses).

    Corners (camera corner + its transferred projector corner, ray–ray): the
    squares measure 75 mm within 0.2 % on average (spread < 0.5 mm), the
    corners lie on a plane within 1.2 mm RMS and within 1.5 mm RMS of where
    the calibrated board pose puts them (observed 0.6–0.9 mm). Dense board
    pixels (integer
    Gray codes, column + row): plane-fit RMS < 4 mm; at 3–3.7 m with a
    675 mm baseline one projector row is ~8 mm of depth, so the integer codes
    alone explain ~2.3 mm. Column-only is much worse on this rig (the
    baseline is vertical: columns carry little depth), which is checked too.
    """
    for caps, view in zip(captures, calibration.views, strict=True):
        det, maps, pc = _transferred_corners(caps, patterns)
        corners = triangulate_procam(det.corners_xy_px, pc.projector_xy_px, calibration, axis="xy")
        grid = corners.points_mm.reshape(BOARD.rows, BOARD.columns, 3)
        sides = np.concatenate(
            [
                np.linalg.norm(np.diff(grid, axis=1), axis=-1).ravel(),
                np.linalg.norm(np.diff(grid, axis=0), axis=-1).ravel(),
            ]
        )
        sides = sides[np.isfinite(sides)]
        assert sides.size >= 100
        assert np.mean(sides) == pytest.approx(75.0, rel=2e-3)
        assert np.std(sides) < 0.5
        fit = ReferencePlane.fit(corners.points_mm)
        assert math.sqrt(np.mean(fit.distance_mm(corners.points_mm[corners.valid]) ** 2)) < 1.2
        # the corners agree with the board pose of the calibration
        rb = cv2.Rodrigues(np.asarray(view.rotation_vector_rad))[0]
        posed = BOARD.object_points_mm() @ rb.T + np.asarray(view.translation_mm)
        gap = np.linalg.norm(corners.points_mm - posed, axis=1)[corners.valid]
        assert math.sqrt(np.mean(gap**2)) < 1.5  # observed 0.6-0.9 mm
        hull = cv2.convexHull(det.corners_xy_px.astype(np.float32)).astype(np.int32)
        inside = np.zeros(caps.shape[1:], np.uint8)
        cv2.fillConvexPoly(inside, hull, 1)
        sel = inside.astype(bool)
        dense = triangulate_procam(
            camera_grid(caps.shape[1:])[sel],
            np.moveaxis(maps, 0, -1)[sel],
            calibration,
            axis="xy",
            max_gap_mm=5.0,
        )
        pts = dense.points_mm[dense.valid]
        assert pts.shape[0] > 50_000
        rms_xy = math.sqrt(np.mean(ReferencePlane.fit(pts).distance_mm(pts) ** 2))
        assert rms_xy < 4.0
        cols = triangulate_procam(camera_grid(caps.shape[1:])[sel], maps[0][sel], calibration)
        pc_ = cols.points_mm[cols.valid]
        rms_x = math.sqrt(np.mean(ReferencePlane.fit(pc_).distance_mm(pc_) ** 2))
        assert rms_x > 2 * rms_xy
