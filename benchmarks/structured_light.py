"""Structured light: the seed's accuracy experiments on the simulator, and decoding speed.

Run with ``PYTHONPATH=src .venv/bin/python benchmarks/structured_light.py`` (add
``--quick`` for fewer sweep distances and repeats, ``--speed`` for table (b) only).
Prints three tables.

(a) Accuracy (``seeds/001`` §3) on the simulated rig (:func:`lumiform.sim.structured.seed_rig`:
L = 1218, t = 18, d = 194.4 mm, 640 × 360 12-bit camera with shot and read noise, field
160 mm on the reference plane, 1024 × 768 projector focused on the reference plane with
a 4 mm aperture, so defocus grows with the distance from it). L, t, d and the pixel maps
are first **calibrated from simulated captures** (§2.3: projector lines and a printed
line target on a screen at 0, 200, 300, 400 mm), never taken from the simulator; every
height below uses that calibration and no reference-plane capture. Planes (screens) at
200, 300, 400 mm and a sweep from −500 to +600 mm: mean error (bias) and mean absolute
error over the valid pixels. Balls of radius 19.83 and 49.84 mm whose top is at 400 mm
over the reference plane: the per-pixel heights resampled to a metric grid
(:func:`~lumiform.structured.orthographic_heightmap`) and fitted with
:func:`lumiform.measure.fit_sphere` over the cap within 60° of the top (height above
top − R/2, chosen from the measured map); RMS radial residual and fitted radius.
Targets (issue 4): mean |error| < 0.5 mm averaged over −500…+600 mm, sphere RMS < 0.15 mm.

(b) Speed at 1920 × 1080 (10-pattern seed decode + Eq. 4 height) against OpenCV's
``structured_light.SinusoidalPattern`` (3-step PSP: ``computePhaseMap`` +
``unwrapPhaseMap``) and ``GrayCodePattern.decode`` (on the same Gray-code captures as
ours; OpenCV's decoder is for a camera pair, so it is given the one camera twice and
its time is also shown halved). Medians of repeats; the machine is shared by other
jobs, so the ratios measured in the same run are the meaningful numbers. Targets:
seed decode + height < 100 ms and >= 10× faster than OpenCV's phase pipeline; Gray-code
decode of 40 frames (10 column and 10 row bits with inverses) <= 100 ms (issue 19).
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable

import cv2
import numpy as np
from rich.console import Console
from rich.table import Table

from lumiform import measure
from lumiform.sim import structured as sls
from lumiform.structured import (
    PatternSet,
    calibrate_reference_plane,
    decode,
    height_from_reference_plane,
    make_patterns,
    orthographic_heightmap,
)

QUICK = "--quick" in sys.argv
PLANE_TARGET_MM = 0.5
SPHERE_TARGET_MM = 0.15
SPEED_TARGET_MS = 100.0
SPEED_RATIO_TARGET = 10.0
GRAY_TARGET_MS = 100.0
FS12 = 4095
console = Console(width=130)


def median_ms(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall and process CPU (all threads) times of `fn`, ms, after a warm-up call."""
    fn()  # warm-up (compilation, allocator)
    times, cpu = [], []
    for _ in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1e3 * statistics.median(times), 1e3 * statistics.median(cpu)


def accuracy() -> tuple[bool, bool]:
    rig = sls.seed_rig()
    ps = make_patterns(1024, 768)
    cc = sls.simulate_reference_calibration(rig, seed=100)
    cal = calibrate_reference_plane(
        cc.line_captures,
        cc.target_captures,
        cc.distances_mm,
        cc.line_patterns,
        target_pitch_mm=cc.target_pitch_mm,
    )
    t = Table(title="Calibration of L, t, d from simulated captures (seed §2.3)")
    for col in ("quantity", "calibrated", "simulator", "error"):
        t.add_column(col, justify="right")
    for name, got, true in (
        ("L (mm)", cal.L_mm, rig.L_mm),
        ("t (mm)", cal.t_mm, rig.t_mm),
        ("d (mm)", cal.d_mm, rig.d_mm),
    ):
        t.add_row(name, f"{got:.3f}", f"{true:.1f}", f"{got - true:+.3f}")
    console.print(t)
    model = cal.model

    def measure_plane(z: float, seed: int) -> tuple[float, float, float]:
        cap = sls.render_structured(sls.PlaneScene(z), ps, rig, seed=seed)
        res = decode(cap.captures, ps, full_scale=FS12)
        h = height_from_reference_plane(res.projector_px, model)
        err = (h - z)[res.valid]
        return float(err.mean()), float(np.abs(err).mean()), float(res.valid.mean())

    t = Table(title="(a) Planes: height error with the calibrated model (no reference plane)")
    for col in ("distance (mm)", "mean error (mm)", "mean |error| (mm)", "valid", "defocus σ"):
        t.add_column(col, justify="right")
    sweep = (
        [-500.0, -200.0, 0.0, 200.0, 400.0, 600.0]
        if QUICK
        else list(np.arange(-500.0, 601.0, 100.0))
    )
    maes = []
    for i, z in enumerate(sorted({*sweep, 200.0, 300.0, 400.0})):
        bias, mae, valid = measure_plane(z, seed=i)
        if z in sweep:
            maes.append(mae)
        sig = float(rig.defocus_sigma_px(z))
        t.add_row(f"{z:+.0f}", f"{bias:+.3f}", f"{mae:.3f}", f"{valid:.3f}", f"{sig:.2f} px")
    console.print(t)
    plane_avg = float(np.mean(maes))
    plane_ok = plane_avg < PLANE_TARGET_MM
    console.print(
        f"mean |error| averaged over the sweep −500…+600 mm: {plane_avg:.3f} mm "
        f"(target < {PLANE_TARGET_MM}) → {'PASS' if plane_ok else 'FAIL'}"
    )

    t = Table(title="(a) Balls at 400 mm (top), sphere fit over the cap within 60° of the top")
    for col in ("radius (mm)", "fitted R (mm)", "RMS residual (mm)", "max |res| (mm)", "pixels"):
        t.add_column(col, justify="right")
    sphere_ok = True
    for i, radius in enumerate((19.83, 49.84)):
        scene = sls.SphereScene(radius, 400.0)
        cap = sls.render_structured(scene, ps, rig, seed=50 + i)
        res = decode(cap.captures, ps, full_scale=FS12)
        h = height_from_reference_plane(res.projector_px, model)
        hm = orthographic_heightmap(h, model)
        top = float(np.nanmax(hm.z_mm))
        region = np.nan_to_num(hm.z_mm, nan=-1e9) > top - radius / 2
        fit = measure.fit_sphere(hm, region=region)
        sphere_ok &= fit.rms_mm < SPHERE_TARGET_MM
        t.add_row(
            f"{radius:.2f}",
            f"{fit.radius_mm:.3f}",
            f"{fit.rms_mm:.4f}",
            f"{fit.max_abs_mm:.3f}",
            f"{fit.n_pixels}",
        )
    console.print(t)
    console.print(f"sphere RMS target < {SPHERE_TARGET_MM} mm → {'PASS' if sphere_ok else 'FAIL'}")
    # the face relief: a complex surface (seed Fig. 7), error against the simulator's truth
    cap = sls.render_structured(sls.make_scene("face"), ps, rig, seed=70)
    res = decode(cap.captures, ps, full_scale=FS12)
    h = height_from_reference_plane(res.projector_px, model)
    on = res.valid & cap.mask
    err = (h - cap.height_mm)[on]
    console.print(
        f"face relief (nose 69.4 mm): mean |error| {np.abs(err).mean():.3f} mm, RMS "
        f"{np.sqrt(np.mean(err**2)):.3f} mm over {on.mean():.0%} of the image "
        f"({on.sum() / cap.mask.sum():.0%} of the face valid)"
    )
    return plane_ok, sphere_ok


def speed() -> bool:
    width, height = 1920, 1080
    repeat = 3 if QUICK else 7
    rig = sls.seed_rig(width, height, noise=True, oversample=1)
    seed_ps = make_patterns(1024, 768)
    cap = sls.render_structured(sls.PlaneScene(100.0), seed_ps, rig, seed=1)
    caps8 = (cap.captures >> 4).astype(np.uint8)  # 8-bit, like a phone camera
    model = rig.reference_model(seed_ps)

    # one scan: the in-memory uint8 stack to the height map (the pattern set, the
    # model and the compiled kernels exist already: compiled in the warm-up call)
    t_ours, c_ours = median_ms(lambda: decode(caps8, seed_ps, model=model), repeat)

    def two_calls() -> None:
        res = decode(caps8, seed_ps)
        height_from_reference_plane(res.projector_px, model)

    t_two, c_two = median_ms(two_calls, repeat)
    t_dec, c_dec = median_ms(lambda: decode(caps8, seed_ps), repeat)
    # OpenCV phase pipeline: 3-step PSP on its own patterns, at the same resolution
    params = cv2.structured_light.SinusoidalPattern.Params()
    params.width, params.height = width, height
    params.nbrOfPeriods = 20
    params.shiftValue = float(2 * np.pi / 3)
    params.methodId = cv2.structured_light.PSP
    params.horizontal = False
    params.setMarkers = False
    sp = cv2.structured_light.SinusoidalPattern.create(params)
    _, cv_pats = sp.generate()
    cv_set = PatternSet(np.stack(cv_pats).astype(np.uint8), "opencv", "x", ("p0", "p1", "p2"))
    cv_rig = sls.seed_rig(width, height, noise=True, oversample=1)
    cv_caps = sls.render_structured(sls.PlaneScene(100.0), cv_set, cv_rig, seed=2).captures
    cv_caps = [(c >> 4).astype(np.uint8) for c in cv_caps]

    def opencv_phase() -> None:
        wrapped, shadow = sp.computePhaseMap(cv_caps)
        sp.unwrapPhaseMap(wrapped, (width, height), shadowMask=shadow)

    t_cv, c_cv = median_ms(opencv_phase, max(2, repeat // 2))
    # the load of a shared machine changes within seconds: also time the two
    # alternately, so each round's ratio sees the same load
    rounds = []
    for _ in range(max(3, repeat // 2)):
        t0 = time.perf_counter()
        decode(caps8, seed_ps, model=model)
        t1 = time.perf_counter()
        opencv_phase()
        rounds.append((time.perf_counter() - t1) / (t1 - t0))
    ratio_alt = statistics.median(rounds)
    # our 3-step phase shifting (two periods + a covering one) for comparison
    ph_ps = make_patterns(1024, 768, scheme="phase", periods_px=(1024.0, 128.0, 16.0), steps=3)
    ph_caps = sls.render_structured(sls.PlaneScene(100.0), ph_ps, rig, seed=3).captures
    ph_caps8 = (ph_caps >> 4).astype(np.uint8)
    t_phase, c_phase = median_ms(lambda: decode(ph_caps8, ph_ps), repeat)
    # Gray code on the same captures for both decoders
    gc = cv2.structured_light.GrayCodePattern.create(1024, 768)
    _, gc_pats = gc.generate()
    gray_ps = make_patterns(1024, 768, scheme="gray", axis="xy")
    assert np.array_equal(np.stack(gc_pats), gray_ps.stack)
    gray_rig = sls.StructuredLightRig(
        camera=rig.camera, proj_pitch_mm=0.25, blur_px=0.7, oversample=1
    )
    g_caps = sls.render_structured(sls.PlaneScene(0.0), gray_ps, gray_rig, seed=4).captures
    g_caps8 = [(c >> 4).astype(np.uint8) for c in g_caps]
    g_stack = np.stack(g_caps8)
    white = np.full((height, width), 200, np.uint8)
    black = np.full((height, width), 5, np.uint8)
    t_gray, c_gray = median_ms(lambda: decode(g_stack, gray_ps, min_modulation=2 / 255), repeat)

    def opencv_gray() -> None:
        gc.decode([g_caps8, g_caps8], blackImages=[black, black], whiteImages=[white, white])

    t_cv_gray, c_cv_gray = median_ms(opencv_gray, 2)
    t = Table(title=f"(b) Speed at {width}×{height} (median ms; shared 2-core machine)")
    for col in ("pipeline", "frames", "time (ms)", "CPU (ms)", "vs ours (seed)"):
        t.add_column(col, justify="right")
    rows = [
        ("lumiform seed decode + height (Eq. 4), decode(model=)", 10, t_ours, c_ours),
        ("lumiform seed decode, then height_from_reference_plane", 10, t_two, c_two),
        ("lumiform seed decode only", 10, t_dec, c_dec),
        ("lumiform 3-step phase, 3 periods (temporal unwrap)", 9, t_phase, c_phase),
        ("OpenCV SinusoidalPattern PSP phase + unwrap", 3, t_cv, c_cv),
        ("lumiform Gray code decode (cols + rows)", 40, t_gray, c_gray),
        ("OpenCV GrayCodePattern.decode (2 × the camera)", 40, t_cv_gray, c_cv_gray),
        ("OpenCV GrayCodePattern.decode, halved", 40, t_cv_gray / 2, c_cv_gray / 2),
    ]
    for name, frames, ms, cpu_ms in rows:
        t.add_row(name, str(frames), f"{ms:.1f}", f"{cpu_ms:.1f}", f"{ms / t_ours:.1f}×")
    console.print(t)
    ok_time = t_ours < SPEED_TARGET_MS
    ratio = t_cv / t_ours
    ok_ratio = ratio >= SPEED_RATIO_TARGET
    console.print(
        f"seed decode + height {t_ours:.1f} ms (target < {SPEED_TARGET_MS:.0f}) → "
        f"{'PASS' if ok_time else 'FAIL'}; OpenCV phase / ours = {ratio:.1f}× (target ≥ "
        f"{SPEED_RATIO_TARGET:.0f}) → {'PASS' if ok_ratio else 'FAIL'}; "
        f"Gray: OpenCV (halved) / ours = {t_cv_gray / 2 / t_gray:.1f}×; CPU time "
        f"(all threads) OpenCV phase / ours = {c_cv / c_ours:.1f}×"
    )
    console.print(
        f"alternating rounds (ours, then OpenCV phase; {len(rounds)} rounds): median "
        f"OpenCV / ours = {ratio_alt:.1f}× (target ≥ {SPEED_RATIO_TARGET:.0f}) → "
        f"{'PASS' if ratio_alt >= SPEED_RATIO_TARGET else 'FAIL'}"
    )
    ok_gray = t_gray <= GRAY_TARGET_MS
    console.print(
        f"Gray code decode of 40 frames {t_gray:.1f} ms (target <= {GRAY_TARGET_MS:.0f}) → "
        f"{'PASS' if ok_gray else 'FAIL'}; OpenCV GrayCodePattern.decode (halved) "
        f"{t_cv_gray / 2:.1f} ms"
    )
    return ok_time and ok_ratio and ok_gray


if __name__ == "__main__":
    if "--speed" not in sys.argv:
        plane_ok, sphere_ok = accuracy()
    speed_ok = speed()
