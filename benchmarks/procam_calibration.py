"""Projector–camera calibration on the real ``sl/procam`` captures, against upstream.

Run from the repository root::

    PYTHONPATH=src .venv/bin/python benchmarks/procam_calibration.py [--full-opencv-check]

Data: ``../shared/data/sl/procam/sample_data`` (or ``$LUMIFORM_DATA/sl/...``):
three chessboard poses (9 × 7 inner corners, 75 mm squares) under Gray code,
1280 × 1024 camera, 1024 × 768 projector, and kamino410/procam-calibration's
Moreno–Taubin result from five poses (``calibration_result.xml``, two of the
poses are not in the data).

Prints

1. the calibration, ours (default settings, and kamino410's settings: fixed
   per-device intrinsics in the stereo step, k3 free, least-squares local
   homographies) next to upstream, with the differences in %;
2. the same kamino410 procedure on these three poses with OpenCV's own
   decoder (``GrayCodePattern.getProjPixel``) in place of ours: it lands where
   ours does, so the gap to upstream is in the data (three poses vs five);
3. how well upstream's projector model fits the transferred corners of these
   poses (board pose refitted per pose), and the best RMS at a fixed projector
   focal length with all else refitted;
4. the triangulated boards: square size, corner and dense plane-fit RMS;
5. with ``--full-opencv-check``: our Gray decoder against ``getProjPixel`` on
   every pixel of the three captures (about a minute).

Timings on the shared 2-core machine are noisy (other jobs run there).
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from lumiform.calibrate import Chessboard, detect_chessboard
from lumiform.calibrate.procam import (
    calibrate_procam,
    calibrate_procam_from_corners,
    procam_report,
)
from lumiform.calibrate.projector_corners import projector_corners
from lumiform.io.procam import read_procam_captures
from lumiform.structured import decode, make_patterns
from lumiform.structured.procam import ReferencePlane, camera_grid, triangulate_procam

BOARD = Chessboard(9, 7, 75.0)


def data_root() -> Path:
    env = os.environ.get("LUMIFORM_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return base / "sl" / "procam" / "sample_data"


def read_upstream(root: Path) -> dict[str, np.ndarray]:
    fs = cv2.FileStorage(str(root / "calibration_result.xml"), cv2.FILE_STORAGE_READ)
    keys = ("cam_int", "cam_dist", "proj_int", "proj_dist", "roration", "translation")
    out = {k: np.asarray(fs.getNode(k).mat(), dtype=np.float64) for k in keys}
    out["rms"] = np.array(fs.getNode("rms").real())
    fs.release()
    return out


def rows_of(cal) -> dict[str, float]:
    T = cal.translation_mm
    return {
        "camera fx (px)": cal.camera.fx,
        "camera fy (px)": cal.camera.fy,
        "camera cx (px)": cal.camera.cx,
        "camera cy (px)": cal.camera.cy,
        "projector fx (px)": cal.projector.fx,
        "projector fy (px)": cal.projector.fy,
        "projector cx (px)": cal.projector.cx,
        "projector cy (px)": cal.projector.cy,
        "T x (mm)": T[0],
        "T y (mm)": T[1],
        "T z (mm)": T[2],
        "baseline ‖T‖ (mm)": cal.baseline_mm,
        "rotation angle (deg)": math.degrees(float(np.linalg.norm(cal.rotation_vector_rad))),
        "RMS camera (px)": cal.camera_rms_px,
        "RMS projector (px)": cal.projector_rms_px,
        "RMS stereo (px)": cal.stereo_rms_px,
    }


def upstream_rows(up: dict[str, np.ndarray]) -> dict[str, float]:
    Kc, Kp, T = up["cam_int"], up["proj_int"], up["translation"].ravel()
    angle = math.degrees(float(np.linalg.norm(cv2.Rodrigues(up["roration"])[0])))
    return {
        "camera fx (px)": Kc[0, 0],
        "camera fy (px)": Kc[1, 1],
        "camera cx (px)": Kc[0, 2],
        "camera cy (px)": Kc[1, 2],
        "projector fx (px)": Kp[0, 0],
        "projector fy (px)": Kp[1, 1],
        "projector cx (px)": Kp[0, 2],
        "projector cy (px)": Kp[1, 2],
        "T x (mm)": T[0],
        "T y (mm)": T[1],
        "T z (mm)": T[2],
        "baseline ‖T‖ (mm)": float(np.linalg.norm(T)),
        "rotation angle (deg)": angle,
        "RMS camera (px)": float("nan"),
        "RMS projector (px)": float("nan"),
        "RMS stereo (px)": float(up["rms"]),
    }


def pct(a: float, b: float) -> str:
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return "—"
    return f"{100.0 * (a / b - 1.0):+.2f}"


def print_table(columns: dict[str, dict[str, float]], reference: str) -> None:
    """Markdown table: one column per calibration, then the % difference of each to `reference`."""
    names = list(columns)
    others = [n for n in names if n != reference]
    head = ["parameter", *names, *(f"Δ {n} %" for n in others)]
    print("| " + " | ".join(head) + " |")
    print("|---|" + "---:|" * (len(head) - 1))
    ref = columns[reference]
    for key in ref:
        cells = [key]
        cells += ["—" if math.isnan(columns[n][key]) else f"{columns[n][key]:.3f}" for n in names]
        cells += [pct(columns[n][key], ref[key]) for n in others]
        print("| " + " | ".join(cells) + " |")


def opencv_projector_corners(caps: np.ndarray, corners: np.ndarray, half: int) -> np.ndarray:
    """Projector corners from OpenCV's decoder (getProjPixel) in each corner's window."""
    gcp = cv2.structured_light.GrayCodePattern.create(1024, 768)
    gcp.setWhiteThreshold(5)
    frames = [np.ascontiguousarray(f) for f in caps[:40]]
    lit = caps[40].astype(int) - caps[41] > 40
    maps = np.full((2, *caps.shape[1:]), np.nan)
    for cx, cy in corners:
        ix, iy = int(np.rint(cx)), int(np.rint(cy))
        for y in range(iy - half, iy + half + 1):
            for x in range(ix - half, ix + half + 1):
                if not lit[y, x]:
                    continue
                err, (u, v) = gcp.getProjPixel(frames, x, y)
                if not err:
                    maps[:, y, x] = (u, v)
    pc = projector_corners(maps, corners, half_window_px=half, ransac_px=1e9)  # least squares
    return pc.projector_xy_px


def main(argv: list[str]) -> int:
    root = data_root()
    if not root.exists():
        print(f"data not found: {root} (set LUMIFORM_DATA)")
        return 1
    ps = make_patterns(1024, 768, scheme="gray", axis="xy", white_black=True)
    names, stacks = read_procam_captures(root, frames=ps.n_patterns)
    up = read_upstream(root)

    t0 = time.perf_counter()
    ours = calibrate_procam(stacks, ps, board=BOARD, names=names)
    t_ours = time.perf_counter() - t0
    kamino = calibrate_procam(
        stacks,
        ps,
        board=BOARD,
        names=names,
        refine_intrinsics=False,
        fix_k3=False,
        ransac_px=1e9,
    )
    print("## 1. Calibration from the three poses vs upstream (five poses)\n")
    print(procam_report(ours))
    print(f"\n(calibration of 3 poses incl. decoding and corner detection: {t_ours:.1f} s)\n")

    # 2. kamino410's procedure with OpenCV's decoder, on the same three poses
    cams, prjs = [], []
    for caps in stacks:
        det = detect_chessboard(caps[40], board=BOARD)
        cams.append(det.corners_xy_px)
        prjs.append(opencv_projector_corners(caps, det.corners_xy_px, 8))
    ocv = calibrate_procam_from_corners(
        cams,
        prjs,
        board=BOARD,
        camera_size_px=(1280, 1024),
        projector_size_px=(1024, 768),
        names=names,
        refine_intrinsics=False,
    )
    columns = {
        "upstream": upstream_rows(up),
        "ours": rows_of(ours),
        "ours (kamino410)": rows_of(kamino),
        "OpenCV codes": rows_of(ocv),
    }
    print("upstream: calibration_result.xml (five poses). ours: defaults (joint stereo")
    print("refinement, k3 = 0, RANSAC local homographies). ours (kamino410): intrinsics")
    print("fixed in the stereo step, k3 free, least-squares homographies. OpenCV codes: the")
    print("kamino410 settings with getProjPixel codes instead of our decoder's.\n")
    print_table(columns, "upstream")

    # 3. consistency of upstream's projector model with these poses
    obj = BOARD.object_points_mm()
    objs, pts = [], []
    for caps, det_c in zip(stacks, cams, strict=True):
        res = decode(caps, ps, min_modulation=2.5 / 255, dark_threshold=0.0)
        lit = caps[40].astype(int) - caps[41] > 40
        pc = projector_corners(np.where(lit, res.projector_px, np.nan), det_c)
        objs.append(obj[pc.ok].astype(np.float32))
        pts.append(pc.projector_xy_px[pc.ok].astype(np.float32))
    err = []
    for o, p in zip(objs, pts, strict=True):
        _, r, t = cv2.solvePnP(o, p, up["proj_int"], up["proj_dist"])
        q, _ = cv2.projectPoints(o, r, t, up["proj_int"], up["proj_dist"])
        err.append(np.sum((q.reshape(-1, 2) - p) ** 2, axis=1))
    rms_up = math.sqrt(float(np.mean(np.concatenate(err))))
    rms_free, K_free, *_ = cv2.calibrateCamera(objs, pts, (1024, 768), None, None)
    print("\n## 2. Does upstream's projector model fit these poses?\n")
    print("transferred corners, board pose refitted per pose, projector intrinsics held:")
    print(f"  upstream's projector (fx = {up['proj_int'][0, 0]:.1f} px): RMS {rms_up:.3f} px")
    print(f"  a free calibration (fx = {K_free[0, 0]:.1f} px):          RMS {rms_free:.3f} px")
    print("  fixed projector focal length, every other intrinsic refitted:")
    print("  | f (px) | RMS (px) |")
    print("  |-------:|---------:|")
    for f in (1500, 1700, 1900, 2200, 2600, 3000, 3500, 3954):
        K0 = np.array([[f, 0, 512.0], [0, f, 700.0], [0, 0, 1]])
        # imageSize only bounds the principal-point guess here (it may lie below the image)
        r, *_ = cv2.calibrateCamera(
            objs,
            pts,
            (2048, 2048),
            K0,
            None,
            flags=cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_FOCAL_LENGTH,
        )
        print(f"  | {f:6d} | {r:8.3f} |")

    # 4. triangulated boards
    print("\n## 3. Triangulated boards (calibration above; in-sample)\n")
    print(
        "| pose | squares mean (mm) | std (mm) | corner plane RMS (mm) | dense col+row RMS (mm)"
        " | dense col-only RMS (mm) | dense row-only RMS (mm) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, caps in zip(names, stacks, strict=True):
        det = detect_chessboard(caps[40], board=BOARD)
        res = decode(caps, ps, min_modulation=2.5 / 255, dark_threshold=0.0)
        lit = caps[40].astype(int) - caps[41] > 40
        maps = np.where(lit, res.projector_px, np.nan)
        pc = projector_corners(maps, det.corners_xy_px)
        tri = triangulate_procam(det.corners_xy_px, pc.projector_xy_px, ours, axis="xy")
        grid = tri.points_mm.reshape(BOARD.rows, BOARD.columns, 3)
        sides = np.concatenate(
            [
                np.linalg.norm(np.diff(grid, axis=1), axis=-1).ravel(),
                np.linalg.norm(np.diff(grid, axis=0), axis=-1).ravel(),
            ]
        )
        sides = sides[np.isfinite(sides)]
        fit = ReferencePlane.fit(tri.points_mm)
        corner_rms = math.sqrt(np.mean(fit.distance_mm(tri.points_mm[tri.valid]) ** 2))
        hull = cv2.convexHull(det.corners_xy_px.astype(np.float32)).astype(np.int32)
        inside = np.zeros(caps.shape[1:], np.uint8)
        cv2.fillConvexPoly(inside, hull, 1)
        sel = inside.astype(bool)
        xy = camera_grid(caps.shape[1:])[sel]
        dense = []
        for axis, coord in (
            ("xy", np.moveaxis(maps, 0, -1)[sel]),
            ("x", maps[0][sel]),
            ("y", maps[1][sel]),
        ):
            d = triangulate_procam(xy, coord, ours, axis=axis)
            p = d.points_mm[d.valid]
            dense.append(math.sqrt(np.mean(ReferencePlane.fit(p).distance_mm(p) ** 2)))
        print(
            f"| {name} | {sides.mean():.3f} | {sides.std():.3f} | {corner_rms:.3f} | "
            f"{dense[0]:.2f} | {dense[1]:.2f} | {dense[2]:.2f} |"
        )

    if "--full-opencv-check" in argv:
        print("\n## 4. Gray decoder vs OpenCV getProjPixel, every pixel\n")
        gcp = cv2.structured_light.GrayCodePattern.create(1024, 768)
        gcp.setWhiteThreshold(5)
        for name, caps in zip(names, stacks, strict=True):
            ours_d = decode(caps, ps, min_modulation=2.5 / 255, dark_threshold=0.0)
            frames = [np.ascontiguousarray(f) for f in caps[:40]]
            both = mism = only_o = only_c = 0
            for y in range(caps.shape[1]):
                for x in range(caps.shape[2]):
                    e, (u, v) = gcp.getProjPixel(frames, x, y)
                    mine = bool(ours_d.valid[y, x])
                    if e:
                        only_o += mine
                    elif not mine:
                        only_c += 1
                    else:
                        both += 1
                        mism += (int(ours_d.code[0, y, x]), int(ours_d.code[1, y, x])) != (u, v)
            print(
                f"{name}: {both} pixels decoded by both, {mism} differ; valid only in ours "
                f"{only_o}, only in OpenCV {only_c}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
