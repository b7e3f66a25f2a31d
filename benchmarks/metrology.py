"""Metrology benchmark: accuracy vs closed form and surfalize, speed and memory.

Run with ``.venv/bin/python benchmarks/metrology.py`` (``--speed`` for the speed and
memory table only). Three tables:

1. speed and peak memory of the full ISO 25178-2 set (F-operator plane, height,
   hybrid, functional, volume, Sal/Str/Std, feature parameters) on a 1296 × 966 map,
   lumiform next to surfalize on the same map, each in its own process (median of 3
   runs; peak memory = the process's peak RSS above its level after imports and a
   warm-up on a small map, so compiled kernels are not timed);
2. lumiform vs surfalize vs closed form on sinusoidal, stepped, pitted and random
   surfaces;
3. the validation table below.

Each areal parameter is computed
by lumiform on analytic surfaces and printed next to its closed-form value (or an
independent numerical quadrature, noted in the row); the Gaussian filter's measured
transmission is printed next to exp(−π (α λc / λ)²). Nothing is stored.

Surfaces (all heights in mm):

* sinusoid — z = A sin(2πx/λ), A = 5 µm, 7 whole periods over 1000 × 200 px at 2 µm
  (λ = 0.2857 mm = 142.9 px, 1000 distinct phases);
* sinusoid + 10 % NaN — the same with 1000 rows and 10 % random invalid pixels (seed 3);
* egg-box — z = A sin(kx x) sin(ky y), A = 2 µm, 600 × 400 px at 4 × 6 µm;
* plateau — the pixels sample a prescribed piecewise-linear material-ratio curve
  (peaks 3 → 1 µm over 0–8 %, straight core 1 → −1 µm over 8–85 %, valleys to −5 µm);
* Gaussian random — seeded white noise smoothed by a Gaussian of σ = 4 px, 1024² px;
  closed forms hold in expectation, the "target" column gives 4 standard deviations
  derived from the correlation (var Ssk ≈ 6Σρ³/N, var Sku ≈ 24Σρ⁴/N);
* tilted plane, leveled — z = 0.01x − 0.02y + 1 through lumiform.measure.level_plane.
"""

from __future__ import annotations

import math
import os

import numpy as np
from rich.console import Console
from rich.table import Table
from scipy import integrate, ndimage

from lumiform._grid import grid_mm
from lumiform.measure.areal import (
    areal_parameters,
    height_at_material_ratio,
    material_ratio,
)
from lumiform.measure.filters import gaussian_filter
from lumiform.measure.leveling import level_plane
from lumiform.types import HeightMap

ALPHA = math.sqrt(math.log(2.0) / math.pi)
TARGET_PCT = 0.5

# (parameter, surface, ours, closed form, target) — target: "0.5 %" or an absolute bound
Row = tuple[str, str, float, float, str]


def _pct(target: float = TARGET_PCT) -> str:
    return f"{target:g} %"


# ------------------------------------------------------------------ sinusoid
A, W, DX, PERIODS = 0.005, 1000, 0.002, 7
LAM = W * DX / PERIODS
K = 2 * math.pi / LAM


def sinusoid(rows: int = 200) -> HeightMap:
    z = A * np.sin(K * np.arange(W) * DX)
    return HeightMap(np.tile(z, (rows, 1)), (DX, DX))


def _vm(p: float) -> float:
    return A * (math.sin(math.pi * p) / math.pi - p * math.cos(math.pi * p))


def _vv(q: float) -> float:
    return A * ((1 - q) * math.cos(math.pi * q) + math.sin(math.pi * q) / math.pi)


def sinusoid_truth() -> dict[str, tuple[str, float]]:
    sdr = integrate.quad(
        lambda t: math.sqrt(1 + (A * K * math.cos(t)) ** 2) - 1, 0, 2 * math.pi, epsabs=1e-14
    )[0] / (2 * math.pi)
    return {
        "sa_mm": ("Sa = 2A/π", 2 * A / math.pi),
        "sq_mm": ("Sq = A/√2", A / math.sqrt(2)),
        "sp_mm": ("Sp = A", A),
        "sv_mm": ("Sv = A", A),
        "sz_mm": ("Sz = 2A", 2 * A),
        "ssk": ("Ssk = 0", 0.0),
        "sku": ("Sku = 3/2", 1.5),
        "sdq": ("Sdq = 2πA/(λ√2)", A * K / math.sqrt(2)),
        "sdr": ("Sdr (quadrature)", sdr),
        "sk_mm": ("Sk = −LS slope of A cos(πm), m ∈ [0, 0.4]", -12 * A * _ls_cov(0.4) / 0.4**3),
        "vmp_mm3_per_mm2": ("Vmp = Vm(0.1)", _vm(0.1)),
        "vmc_mm3_per_mm2": ("Vmc = Vm(0.8)−Vm(0.1)", _vm(0.8) - _vm(0.1)),
        "vvc_mm3_per_mm2": ("Vvc = Vv(0.1)−Vv(0.8)", _vv(0.1) - _vv(0.8)),
        "vvv_mm3_per_mm2": ("Vvv = Vv(0.8)", _vv(0.8)),
    }


def sinusoid_rows() -> list[Row]:
    rows: list[Row] = []
    hm = sinusoid()
    par = areal_parameters(hm)
    for name, (label, want) in sinusoid_truth().items():
        target = "|x| < 1e-12" if want == 0 else _pct()
        rows.append((label, "sinusoid", getattr(par, name), want, target))
    for c in (0.5, -0.3):
        rows.append(
            (
                f"Smr({c:g}A) = arccos({c:g})/π",
                "sinusoid",
                float(material_ratio(hm, c * A)),
                math.acos(c) / math.pi,
                _pct(),
            )
        )
    for mr in (0.25, 0.9):
        rows.append(
            (
                f"Smc({mr:g}) = A cos({mr:g}π)",
                "sinusoid",
                float(height_at_material_ratio(hm, mr)),
                A * math.cos(math.pi * mr),
                _pct(),
            )
        )
    rng = np.random.default_rng(3)
    big = sinusoid(rows=1000)
    z = big.z_mm.copy()
    z[rng.random(z.shape) < 0.10] = np.nan
    holed = areal_parameters(HeightMap(z, big.pixel_size_mm))
    truth = sinusoid_truth()
    for name in ("sa_mm", "sq_mm", "sp_mm", "sku", "sdq", "sdr", "sk_mm", "vmp_mm3_per_mm2"):
        label, want = truth[name]
        # Vmp: sampling sd of the random hole pattern 0.24 % (20 seeds) → 1 % ≈ 4 sd
        target = _pct(1.0) if name == "vmp_mm3_per_mm2" else _pct()
        rows.append((label, "sinusoid + 10 % NaN", getattr(holed, name), want, target))
    return rows


# ------------------------------------------------------------------ egg-box
EA, EDX, EDY, EW, EH, EPX, EPY = 0.002, 0.004, 0.006, 600, 400, 6, 5
EKX, EKY = 2 * math.pi * EPX / (EW * EDX), 2 * math.pi * EPY / (EH * EDY)


def eggbox_rows() -> list[Row]:
    x, y = np.arange(EW) * EDX, np.arange(EH) * EDY
    hm = HeightMap(EA * np.sin(EKY * y)[:, None] * np.sin(EKX * x)[None, :], (EDX, EDY))
    par = areal_parameters(hm)

    def integrand(v: float, u: float) -> float:
        gx = EA * EKX * math.cos(u) * math.sin(v)
        gy = EA * EKY * math.sin(u) * math.cos(v)
        return math.sqrt(1 + gx * gx + gy * gy) - 1

    sdr = integrate.dblquad(integrand, 0, 2 * math.pi, 0, 2 * math.pi, epsabs=1e-13)[0]
    truth = [
        ("Sa = 4A/π²", par.sa_mm, 4 * EA / math.pi**2),
        ("Sq = A/2", par.sq_mm, EA / 2),
        ("Sz = 2A", par.sz_mm, 2 * EA),
        ("Sku = 9/4", par.sku, 2.25),
        ("Sdq = A·|k|/2", par.sdq, EA / 2 * math.hypot(EKX, EKY)),
        ("Sdr (2-D quadrature)", par.sdr, sdr / (4 * math.pi**2)),
    ]
    return [(label, "egg-box, dx≠dy", ours, want, _pct()) for label, ours, want in truth]


# ------------------------------------------------------------------ plateau
PLATEAU = [(0.0, 0.003), (0.08, 0.001), (0.85, -0.001), (1.0, -0.005)]


def _plateau_curve(mr: float) -> float:
    pts_mr, pts_h = zip(*PLATEAU, strict=True)
    return float(np.interp(mr, pts_mr, pts_h))


def plateau_rows() -> list[Row]:
    n = 20 * 1000  # every pixel at its own mid-rank: no repeated heights
    mr = (np.arange(n) + 0.5) / n
    z = np.interp(mr, *zip(*PLATEAU, strict=True)).reshape(20, 1000)
    par = areal_parameters(HeightMap(z, (0.001, 0.001)))
    (m0, h0), (m1, h1), (m2, h2), (m3, h3) = PLATEAU
    core = (h2 - h1) / (m2 - m1)
    upper, lower = h1 - core * m1, h1 + core * (1 - m1)
    kinks = [m for m, _ in PLATEAU]

    def vm(p: float) -> float:
        pts = [k for k in kinks if k < p]
        return integrate.quad(lambda x: _plateau_curve(x) - _plateau_curve(p), 0, p, points=pts)[0]

    def vv(q: float) -> float:
        pts = [k for k in kinks if k > q]
        return integrate.quad(lambda x: _plateau_curve(q) - _plateau_curve(x), q, 1, points=pts)[0]

    truth = [
        ("Sk (core line)", par.sk_mm, upper - lower),
        ("Spk (peak triangle)", par.spk_mm, h0 - upper),
        ("Svk (valley triangle)", par.svk_mm, lower - h3),
        ("Smr1", par.smr1, m0 + (upper - h0) * (m1 - m0) / (h1 - h0)),
        ("Smr2", par.smr2, m2 + (lower - h2) * (m3 - m2) / (h3 - h2)),
        ("Vmp = ∫₀^p (h − h(p))", par.vmp_mm3_per_mm2, vm(0.1)),
        ("Vmc", par.vmc_mm3_per_mm2, vm(0.8) - vm(0.1)),
        ("Vvc", par.vvc_mm3_per_mm2, vv(0.1) - vv(0.8)),
        ("Vvv = ∫_q^1 (h(q) − h)", par.vvv_mm3_per_mm2, vv(0.8)),
    ]
    return [(label, "plateau curve", ours, want, _pct()) for label, ours, want in truth]


# ------------------------------------------------------------------ Gaussian random
def gaussian_random_rows() -> list[Row]:
    sigma_px, n_side = 4.0, 1024
    rng = np.random.default_rng(20250)
    z = ndimage.gaussian_filter(rng.standard_normal((n_side, n_side)), sigma_px, mode="wrap")
    par = areal_parameters(HeightMap(1e-3 * z / z.std(), (0.001, 0.001)))
    lags = np.arange(-40, 41)
    rho = np.exp(-(lags**2) / (4 * sigma_px**2))
    n = n_side**2
    sd_ssk = math.sqrt(6 * (rho**3).sum() ** 2 / n)
    sd_sku = math.sqrt(24 * (rho**4).sum() ** 2 / n)
    sdq_ratio = 2 * math.sqrt(1 - math.exp(-1 / (4 * sigma_px**2))) / 0.001
    surface = "Gaussian random (stat.)"
    return [
        ("Ssk = 0", surface, par.ssk, 0.0, f"±{4 * sd_ssk:.3f} (4 sd)"),
        ("Sku = 3", surface, par.sku, 3.0, f"±{4 * sd_sku:.3f} (4 sd)"),
        ("Sa/Sq = √(2/π)", surface, par.sa_mm / par.sq_mm, math.sqrt(2 / math.pi), "1 %"),
        ("Sdq/Sq = 2√(1−e^(−1/4σ²))/Δ", surface, par.sdq / par.sq_mm, sdq_ratio, "3 %"),
    ]


# ------------------------------------------------------------------ leveled plane
def leveled_plane_rows() -> list[Row]:
    x, y = grid_mm((200, 240), (0.01, 0.02))
    leveled, _ = level_plane(HeightMap(0.01 * x - 0.02 * y + 1.0, (0.01, 0.02)))
    par = areal_parameters(leveled)
    names = [
        ("Sa", par.sa_mm),
        ("Sq", par.sq_mm),
        ("Sz", par.sz_mm),
        ("Sdq", par.sdq),
        ("Sdr", par.sdr),
        ("Sk", par.sk_mm),
        ("Vmc", par.vmc_mm3_per_mm2),
        ("Vvc", par.vvc_mm3_per_mm2),
    ]
    return [(f"{n} = 0", "tilted plane, leveled", v, 0.0, "|x| < 1e-12") for n, v in names]


# ------------------------------------------------------------------ filters
def filter_rows() -> list[Row]:
    rows: list[Row] = []
    dx, dy, cutoff = 0.01, 0.02, 0.4  # λc = 40 px along x, 20 px along y
    width_mm = 6.4
    shape = (round(width_mm / dy), round(width_mm / dx))
    for axis in ("x", "y"):
        for ratio in (0.5, 1.0, 2.0):
            lam = ratio * cutoff
            col, row = np.arange(shape[1]) * dx, np.arange(shape[0]) * dy
            s = np.broadcast_to(col[None, :] if axis == "x" else row[:, None], shape)
            hm = HeightMap(1.0 + np.sin(2 * np.pi * s / lam), (dx, dy))
            want = math.exp(-math.pi * (ALPHA * cutoff / lam) ** 2)
            for kind, truth in (("lowpass", want), ("highpass", 1 - want)):
                out = gaussian_filter(hm, cutoff, kind=kind).z_mm
                mr, mc = math.ceil(cutoff / dy), math.ceil(cutoff / dx)
                zin = out[mr:-mr, mc:-mc]
                ph = 2 * np.pi * s[mr:-mr, mc:-mc].ravel() / lam
                design = np.stack([np.sin(ph), np.cos(ph), np.ones(ph.size)], axis=1)
                coef = np.linalg.lstsq(design, zin.ravel(), rcond=None)[0]
                label = f"{kind} T({ratio:g}λc) along {axis}"
                target = "1 %" if ratio == 1.0 else "±0.001"
                rows.append((label, "Gaussian filter", float(np.hypot(*coef[:2])), truth, target))
    return rows


def error_text(ours: float, want: float) -> str:
    if want == 0:
        return f"abs {abs(ours):.2e}"
    return f"{100 * (ours - want) / abs(want):+.4f}"


def all_rows() -> list[Row]:
    return (
        sinusoid_rows()
        + eggbox_rows()
        + plateau_rows()
        + gaussian_random_rows()
        + leveled_plane_rows()
        + filter_rows()
    )


def seed_table() -> Table:
    """The seed's measurement table (002, Tables 7–10) from the simulated PS pipeline.

    Pyramids: `lumiform.pipeline.reconstruct_ps` (lights from the simulated chrome
    sphere, LS, DCT) + `lumiform.measure.part_dimensions`. The cube's walls are
    invisible to the orthographic camera, so its height comes from the cast shadows
    (`lumiform.photometric.shadows.heights_from_shadows`) and its width and length from the
    shadow rims (the outermost lit columns/rows of the top: extent + one pixel).
    """
    from lumiform import calibrate, pipeline, sim
    from lumiform.measure import error_pct, part_dimensions
    from lumiform.photometric.shadows import heights_from_shadows

    table = Table(title="seed measurement table from the simulated ring-light rig (0.1 mm/px)")
    for column in ("part", "dimension", "measured (mm)", "true (mm)", "error %", "seed (%)"):
        table.add_column(column, justify="left" if column in ("part", "dimension") else "right")
    seed = {
        "pyramid-50": (1.1740, 2.0790, 3.2168),
        "pyramid-50-low": (2.2600, 2.2600, 0.9720),
        "pyramid-20": (0.0025, 0.9025, 1.4750),
        "cube-20": (6.7900, 10.8625, float("nan")),
    }
    for part, seed_errors in seed.items():
        scan = sim.simulate_ps_scan(part, seed=0)
        truth = sim.get_part(part).size_mm
        if part.startswith("cube"):
            dirs = calibrate.lights_from_chrome_sphere(scan.frames["chrome_sphere"])
            px = scan.pixel_size_mm or (1.0, 1.0)
            shadows = heights_from_shadows(scan.images, dirs, pixel_size_mm=px)
            rim = shadows.rim.any(axis=0)
            cols, rows = np.flatnonzero(rim.any(axis=0)), np.flatnonzero(rim.any(axis=1))
            measured = (
                (cols[-1] - cols[0] + 1) * px[0],
                (rows[-1] - rows[0] + 1) * px[1],
                shadows.height_mm,
            )
        else:
            rec = pipeline.reconstruct_ps(scan)
            dims = part_dimensions(rec.heightmap)
            measured = (dims.width_mm, dims.length_mm, dims.height_mm)
        for name, got, want, theirs in zip(
            ("width", "length", "height"), measured, truth, seed_errors, strict=True
        ):
            table.add_row(
                part,
                name,
                f"{got:.4f}",
                f"{want:.4f}",
                f"{error_pct(got, want):.3f}",
                "—" if math.isnan(theirs) else f"{theirs:.4f}",
            )
    return table


# ------------------------------------------------------------------ speed and memory
SPEED_SHAPE = (966, 1296)  # rows, columns
SPEED_PX_MM = 0.002
SPEED_TARGET_S, SPEED_TARGET_MB = 1.0, 300.0


def speed_map() -> np.ndarray:
    """Seeded random texture (Gaussian-correlated, σ = 3 px, Sq 0.5 µm) on a tilt, in mm."""
    rng = np.random.default_rng(2025)
    z = ndimage.gaussian_filter(rng.standard_normal(SPEED_SHAPE), 3.0)
    rows, cols = np.mgrid[: SPEED_SHAPE[0], : SPEED_SHAPE[1]] * SPEED_PX_MM
    return 0.0005 * z / z.std() + 0.002 * cols - 0.001 * rows


def _ours_once(z: np.ndarray) -> dict[str, float]:
    import time

    from lumiform.measure import (
        areal_parameters,
        feature_parameters,
        scale_limited,
        spatial_parameters,
    )

    hm = HeightMap(z, (SPEED_PX_MM, SPEED_PX_MM))
    t0 = time.perf_counter()
    sl, _ = scale_limited(hm, form="plane")
    t1 = time.perf_counter()
    areal_parameters(sl)
    t2 = time.perf_counter()
    spatial_parameters(sl)
    t3 = time.perf_counter()
    feature_parameters(sl)
    t4 = time.perf_counter()
    return {"form": t1 - t0, "areal": t2 - t1, "spatial": t3 - t2, "features": t4 - t3}


def _surfalize_once(z: np.ndarray) -> dict[str, float]:
    import time
    import warnings

    from surfalize import Surface

    t0 = time.perf_counter()
    surf = Surface(z * 1000.0, SPEED_PX_MM * 1000.0, SPEED_PX_MM * 1000.0).level()
    t1 = time.perf_counter()
    for name in ("Sa", "Sq", "Sp", "Sv", "Sz", "Ssk", "Sku", "Sdq", "Sdr", "Sk", "Spk", "Svk"):
        getattr(surf, name)()
    for name in ("Smr1", "Smr2", "Vmp", "Vmc", "Vvc", "Vvv"):
        getattr(surf, name)()
    t2 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        surf.Sal()
        surf.Str()
        surf.Std()
    t3 = time.perf_counter()
    for name in ("Spd", "Spc", "S5p", "S5v", "S10z"):
        getattr(surf, name)()
    t4 = time.perf_counter()
    return {"form": t1 - t0, "areal": t2 - t1, "spatial": t3 - t2, "features": t4 - t3}


def speed_worker(which: str) -> dict[str, float]:
    """Run in a fresh process: warm up, then time 3 runs and read the peak RSS."""
    import resource
    import time

    run = _ours_once if which == "lumiform" else _surfalize_once
    z = speed_map()
    run(z[:64, :64])  # imports, compiled kernels, caches
    base_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    runs, cpu = [], []
    for _ in range(3):
        c0 = time.process_time()
        runs.append(run(z))
        cpu.append(time.process_time() - c0)
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    med = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
    med["total"] = float(np.median([sum(r.values()) for r in runs]))
    med["cpu"] = float(np.median(cpu))
    med["peak_mb"] = (peak_kb - base_kb) / 1024.0
    return med


def speed_table() -> Table:
    import json
    import subprocess
    import sys

    results = {}
    for which in ("lumiform", "surfalize"):
        out = subprocess.run(
            [sys.executable, __file__, "--worker", which],
            check=True,
            capture_output=True,
            text=True,
        )
        results[which] = json.loads(out.stdout.strip().splitlines()[-1])
    shape = f"{SPEED_SHAPE[1]} × {SPEED_SHAPE[0]}"
    table = Table(title=f"full ISO 25178-2 set on a {shape} map (median of 3, seconds)")
    for column in ("stage", "lumiform", "surfalize", "target"):
        table.add_column(column, justify="left" if column == "stage" else "right")
    labels = {
        "form": "F-operator (LS plane)",
        "areal": "height, hybrid, functional, volume",
        "spatial": "Sal, Str, Std",
        "features": "Spd, Spc, S5p, S5v, S10z (+ Sha, Sda)",
        "total": "total",
    }
    for key, label in labels.items():
        target = f"< {SPEED_TARGET_S:g} s" if key == "total" else ""
        table.add_row(
            label, f"{results['lumiform'][key]:.3f}", f"{results['surfalize'][key]:.3f}", target
        )
    table.add_row(
        "total CPU time (all threads)",
        f"{results['lumiform']['cpu']:.3f}",
        f"{results['surfalize']['cpu']:.3f}",
        "",
    )
    table.add_row(
        "peak memory above baseline (MB)",
        f"{results['lumiform']['peak_mb']:.0f}",
        f"{results['surfalize']['peak_mb']:.0f}",
        f"< {SPEED_TARGET_MB:g} MB",
    )
    return table


# ------------------------------------------------------------------ vs surfalize
def comparison_table() -> Table:
    """lumiform vs surfalize vs closed form on four surfaces (µm, %)."""
    from surfalize import Surface

    from lumiform.measure import feature_parameters, spatial_parameters

    d = 0.5  # µm
    table = Table(title="lumiform vs surfalize vs closed form (µm, %, 1/µm)")
    for column in ("surface", "parameter", "lumiform", "surfalize", "Δ %", "closed form"):
        table.add_column(column, justify="left" if column in ("surface", "parameter") else "right")
    rng = np.random.default_rng(7)
    h, w = 240, 320
    x = np.arange(w) * d
    a_um, lam_um = 1.5, w * d / 7  # 7 whole periods: 320 distinct phases
    surfaces = {
        "sinusoid": np.tile(a_um * np.sin(2 * np.pi * x / lam_um), (h, 1)),
        "step 5 µm": np.where(np.arange(w)[None, :] >= w // 2, 5.0, 0.0) * np.ones((h, 1)),
        "random": 2.0 * ndimage.gaussian_filter(rng.standard_normal((h, w)), 3, mode="wrap"),
    }
    pitted = np.zeros((h, w))
    holes = rng.random((h, w)) < 0.109
    pitted[holes] = -3.0 * rng.random(int(holes.sum()))
    surfaces["plateau + pits"] = pitted
    k = 2 * math.pi / lam_um
    closed = {
        "sinusoid": {
            "Sa": 2 * a_um / math.pi,
            "Sq": a_um / math.sqrt(2),
            "Sdq": a_um * k / math.sqrt(2),
            "Sk": -12 * a_um * _ls_cov(0.4) / 0.4**3,
            "Sal": lam_um * math.acos(0.2) / (2 * math.pi),
        },
        "step 5 µm": {
            "Sa": 2.5,
            "Sdq": (5.0 / d) / math.sqrt(w - 1),
            "Sdr": 100 * (math.sqrt(1 + (5.0 / d) ** 2) - 1) / (w - 1),
        },
        "plateau + pits": {"Smr1": 100 * (1 - holes.mean()), "Smr2": 100 * (1 - holes.mean())},
    }
    for name, z in surfaces.items():
        surf = Surface(z, d, d)
        hm = HeightMap(z * 1e-3, (d * 1e-3, d * 1e-3))
        par = areal_parameters(hm)
        ours = {
            "Sa": par.sa_mm * 1e3,
            "Sq": par.sq_mm * 1e3,
            "Sdq": par.sdq,
            "Sdr": 100 * par.sdr,
            "Sk": par.sk_mm * 1e3,
            "Spk": par.spk_mm * 1e3,
            "Svk": par.svk_mm * 1e3,
            "Smr1": 100 * par.smr1,
            "Smr2": 100 * par.smr2,
            "Vvc": par.vvc_mm3_per_mm2 * 1e3,
        }
        theirs = {key: getattr(surf, key)() for key in ours}
        if name in ("sinusoid", "random"):
            import warnings

            sp = spatial_parameters(hm)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ours["Sal"], theirs["Sal"] = sp.sal_mm * 1e3, surf.Sal()
        if name == "random":
            sp = spatial_parameters(hm)
            ours["Str"], theirs["Str"] = sp.str_, surf.Str()
            ft = feature_parameters(hm, exclude_edge=True)
            ours["Spc"], theirs["Spc"] = ft.spc_per_mm * 1e-3, surf.Spc()
            ours["S10z"], theirs["S10z"] = ft.s10z_mm * 1e3, surf.S10z()
        for key, value in ours.items():
            other = float(theirs[key])
            delta = "—" if other == 0 else f"{100 * (value - other) / abs(other):+.3f}"
            truth = closed.get(name, {}).get(key)
            table.add_row(
                name,
                key,
                f"{value:.6g}",
                f"{other:.6g}",
                delta,
                "—" if truth is None else f"{truth:.6g}",
            )
    return table


def _ls_cov(w: float) -> float:
    """∫₀^w (m − w/2) cos(π m) dm: the least-squares slope's moment (Sk closed form)."""
    return (math.sin(math.pi * w) * w / 2) / math.pi + (math.cos(math.pi * w) - 1) / math.pi**2


def main() -> None:
    import sys

    console = Console(width=140)
    console.print(speed_table())
    print(
        "Wall times: lumiform and surfalize each in a fresh process; on a machine shared\n"
        "with other work they stretch, while the CPU time (process time, summed over\n"
        "threads) stays close to the wall time of an idle machine. Load now: "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores."
    )
    if "--speed" in sys.argv:
        return
    console.print(comparison_table())
    table = Table(title="lumiform metrology validation: ISO 25178-2 parameters, ISO 16610 filters")
    table.add_column("parameter")
    table.add_column("surface")
    table.add_column("ours", justify="right")
    table.add_column("closed form", justify="right")
    table.add_column("error %", justify="right")
    table.add_column("target", justify="right")
    for label, surface, ours, want, target in all_rows():
        table.add_row(label, surface, f"{ours:.6g}", f"{want:.6g}", error_text(ours, want), target)
    Console(width=140).print(table)
    print("Heights relative to the mean plane; lengths in mm, volumes in mm³/mm².")
    Console(width=140).print(seed_table())


if __name__ == "__main__":
    import json
    import sys

    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        print(json.dumps(speed_worker(sys.argv[2])))
    else:
        main()
