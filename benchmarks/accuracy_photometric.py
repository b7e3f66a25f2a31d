"""Accuracy of photometric stereo: the seed's parts on the near ring, DiLiGenT, shiny scenes.

Run with ``.venv/bin/python benchmarks/accuracy_photometric.py [near] [robust] [speed]
[diligent] [shiny] [--size N] [--parts a,b]`` (all five sections when none is named; the near
table over the named parts only with ``--parts``). Nothing is stored.

``near`` — issue 20's table. Each of the seed's parts is simulated on the demo rig
(the SL-120W ring 100 mm above an 80 × 80 mm field, each segment an arc of 16 × 2
Lambertian LEDs with inverse-square falloff, attached and cast shadows per LED, a
12-bit camera with shot and read noise; ``--size N`` pixels a side, 800 by default:
0.1 mm pixels) with the calibration captures a plant makes (the chrome sphere at five
places on the base and on a 20 mm spacer, a flat target on the base and 30 mm up). The
scan is reconstructed by the distant-light solver (``reconstruct_ps(near_light=False)``,
lights from the centred chrome sphere) and by the near-light solver (the ring
calibrated from the scan's captures, never from the simulator), levelled and measured
(``measure.part_dimensions``; the sphere cap's radius by ``measure.fit_sphere`` over the
cap above 10 % of its height), with the seed's errors on the real rig beside them
(thesis Tables 7–10; it could not measure the cube's height). Targets: pyramids width
and length within 0.5 %, height within 1 %; cube height within 1 %; sphere-cap radius
within 0.5 %.

``robust`` — the same near solve of the pyramid-50 scan after calibrating the ring with
the chrome sphere's supports wrong by 0.5 mm: all 0.5 mm higher than recorded, and
0.5 mm higher on the base but 0.5 mm lower on the spacer.

``speed`` — a 4-image 1296 × 966 near-light reconstruction of the pyramid (the ring
calibrated beforehand, as a station does once per rig): its light field built once,
then ``solve_near`` timed (best of 3, wall clock and the process's CPU time over all
its threads, with the load average: the machine is shared), with and without the
per-emitter shadow rounds. Target: under 2 s.

``diligent`` — every folder under ``../shared/data/ps/`` (or ``$LUMIFORM_DATA/ps``) in
the DiLiGenT layout with a ``Normal_gt.mat``, with the benchmark's protocol (Shi et al.
2016/2019): divide each channel by its light intensity, gray = 0.2989 R + 0.5870 G +
0.1140 B, solve over all lights, mean angular error (MAE, degrees) over the mask, next
to the published figures, with the solve time (best of 3).

``shiny`` — issue 18's table, the shiny scenes of :mod:`lumiform.sim.specular`:
spheres, bump fields and waves (256 × 256, slopes below 42°) under K = 8, 10, 12 lights
at 45° elevation with Blinn–Phong or Cook–Torrance highlights, where two or three lights
of a pixel are contaminated (lobe above 1 % of the albedo) at 30–70 % of the pixels and
every evaluated pixel keeps at least four clean lights. *Oracle*: least squares over each
pixel's clean lights only. Columns: mean angular error over the evaluation mask, its 95th
percentile, and the mean over the pixels with 2–3 contaminated lights; the last column is
``specular`` over the oracle (target: at most 2).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from lumiform import measure, photometric, pipeline, sim
from lumiform.calibrate import calibrate_segment_ring
from lumiform.errors import LumiformError
from lumiform.io.diligent import read_diligent
from lumiform.photometric.lightmodel import LightField
from lumiform.photometric.nearlight import solve_near
from lumiform.pipeline.ps_near import calibrate_near_lights, capture_roles
from lumiform.sim import specular as shiny
from lumiform.types import HeightMap

#: Published MAE (degrees) from the DiLiGenT benchmark tables: least squares, and the
#: best non-learning method as of 2018 (per object, where known here).
PUBLISHED_LS = {"ball": 4.10}
PUBLISHED_BEST_2018 = {"ball": 1.74}

#: The seed's errors on the real rig (thesis 002, Tables 7–10), percent: width,
#: length, height (None: not measured).
SEED = {
    "pyramid-50": (1.174, 2.079, 3.217),
    "pyramid-50-low": (2.260, 2.260, 0.972),
    "pyramid-20": (0.0025, 0.9025, 1.475),
    "cube-20": (6.790, 10.863, None),
    "sphere-cap": (None, None, None),
}
PARTS = tuple(SEED)


def _rig(size: int) -> sim.PhotometricRig:
    px = 80.0 / size
    camera = sim.OrthographicCamera(size, size, (px, px), bit_depth=12)
    return sim.PhotometricRig(camera=camera, ring=sim.RingLight(mode="near"))


def _errors(part: str, heightmap) -> dict[str, float]:
    dims = measure.part_dimensions(heightmap)
    width, length, height = sim.PARTS[part].size_mm
    out = {
        "width": measure.error_pct(dims.width_mm, width),
        "length": measure.error_pct(dims.length_mm, length),
        "height": measure.error_pct(dims.height_mm, height),
    }
    if part == "sphere-cap":
        cap = dims.footprint & (heightmap.z_mm > 0.1 * height)
        fit = measure.fit_sphere(heightmap, region=cap)
        out["radius"] = measure.error_pct(fit.radius_mm, sim.PARTS[part].radius_mm)
    return out


def _cell(value: float | None) -> str:
    return "–" if value is None or not np.isfinite(value) else f"{value:.3f}"


def near_table(console: Console, size: int, parts: tuple[str, ...] = PARTS) -> None:
    rig = _rig(size)
    table = Table(
        title=f"Seed parts on the near ring ({size}×{size}, {80 / size:.2f} mm/px): error %"
    )
    for col in ("part", "solver", "width", "length", "height", "radius", "iterations", "s"):
        table.add_column(col, justify="left" if col in ("part", "solver") else "right")
    for part in parts:
        scan = sim.simulate_ps_scan(part, rig=rig, seed=0)
        for name, near in (("distant", False), ("near", True)):
            t0 = time.perf_counter()
            try:
                rec = pipeline.reconstruct_ps(scan, near_light=near)
            except LumiformError as exc:  # reported in the table, not hidden
                console.print(f"[red]{part} {name}: the solve failed: {exc}[/red]")
                table.add_row(part, name, "failed", "failed", "failed", "–", "–", "–")
                continue
            seconds = time.perf_counter() - t0
            try:
                err = _errors(part, rec.heightmap)
            except Exception as exc:  # a measurement the distant solver's map does not allow
                console.print(f"[yellow]{part} {name}: {exc}[/yellow]")
                err = {}
            meta = rec.heightmap.meta
            its = (
                f"{meta['near_light_coarse_iterations']}+{meta['near_light_iterations']}"
                if near
                else "–"
            )
            table.add_row(
                part,
                name,
                _cell(err.get("width")),
                _cell(err.get("length")),
                _cell(err.get("height")),
                _cell(err.get("radius")),
                its,
                f"{seconds:.1f}",
            )
        seed_w, seed_l, seed_h = SEED[part]
        table.add_row(
            part, "seed (real rig)", _cell(seed_w), _cell(seed_l), _cell(seed_h), "–", "–", "–"
        )
    console.print(table)


def robust_table(console: Console, size: int) -> None:
    rig = _rig(size)
    scan = sim.simulate_ps_scan("pyramid-50", rig=rig, seed=0)
    px = scan.pixel_size_mm
    spheres = capture_roles(scan, "chrome_sphere")
    flats = capture_roles(scan, "flat_target")
    supports = scan.meta["calibration"]["chrome_sphere"]["support_mm"]
    flat_meta = scan.meta["calibration"]["flat_target"]
    table = Table(title="pyramid-50, near solver, ring calibrated with sphere supports off")
    for col in ("sphere supports", "ring height (mm)", "width", "length", "height"):
        table.add_column(col, justify="left" if col == "sphere supports" else "right")
    cases = {
        "as recorded": [0.0] * len(spheres),
        "all +0.5 mm": [0.5] * len(spheres),
        "+0.5 mm on the base, −0.5 mm on the spacer": [
            0.5 if supports[r] == 0.0 else -0.5 for r in spheres
        ],
    }
    for label, errors in cases.items():
        cal = calibrate_segment_ring(
            [scan.frames[r] for r in spheres],
            [scan.frames[r] for r in flats],
            pixel_size_mm=px,
            sphere_radius_mm=rig.sphere_radius_mm,
            sphere_supports_mm=[supports[r] + e for r, e in zip(spheres, errors, strict=True)],
            flat_heights_mm=[flat_meta["height_mm"][r] for r in flats],
            flat_exposure_scales=[flat_meta["exposure_scale"][r] for r in flats],
        )
        res = solve_near(scan.images, cal.ring, pixel_size_mm=px)
        hm, _ = measure.level_plane(HeightMap(res.height_mm, px))
        err = _errors("pyramid-50", hm)
        table.add_row(
            label,
            f"{cal.ring.height_mm:.2f}",
            _cell(err["width"]),
            _cell(err["length"]),
            _cell(err["height"]),
        )
    console.print(table)


def speed_table(console: Console) -> None:
    W, H = 1296, 966
    px = 80.0 / W
    camera = sim.OrthographicCamera(W, H, (px, px), bit_depth=12)
    rig = sim.PhotometricRig(camera=camera, ring=sim.RingLight(mode="near"), supersample=1)
    scan = sim.simulate_ps_scan("pyramid-50", rig=rig, seed=0)
    cal = calibrate_near_lights(scan, (px, px), lambda _message: None)
    t0 = time.perf_counter()
    field = LightField.from_model(cal.model, (H, W), (px, px))
    build = time.perf_counter() - t0
    table = Table(
        title=f"Near-light solve of 4 images {W}×{H} (best of 3; CPU: all threads, "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )
    for col in ("stage", "wall s", "CPU s", "iterations"):
        table.add_column(col, justify="left" if col == "stage" else "right")
    table.add_row("light field (once per rig and camera)", f"{build:.2f}", "–", "–")
    solve_near(scan.images[:, :200, :200], field, pixel_size_mm=px)  # compile, warm up
    for label, kwargs in (
        ("solve_near, shadows", {}),
        ("solve_near, no shadow rounds", {"shadows": False}),
    ):
        best, best_cpu = np.inf, np.inf
        for _ in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            res = solve_near(scan.images, field, pixel_size_mm=px, **kwargs)
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        table.add_row(
            label, f"{best:.2f}", f"{best_cpu:.2f}", f"{res.coarse_iterations}+{res.iterations}"
        )
    console.print(table)


def data_root() -> Path:
    env = os.environ.get("LUMIFORM_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return base / "ps"


def diligent_folders(root: Path) -> list[Path]:
    return sorted(
        p
        for p in root.iterdir()
        if p.is_dir() and (p / "filenames.txt").is_file() and (p / "Normal_gt.mat").is_file()
    )


def object_name(folder: Path) -> str:
    name = folder.name.removeprefix("diligent_")
    return name.removesuffix("PNG")


def best_of(fn, repeat: int = 3) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def diligent_table(console: Console) -> None:
    root = data_root()
    if not root.is_dir():
        console.print(f"[red]no data folder {root}[/red] (set LUMIFORM_DATA)")
        console.print(specular_scenes_table())
        return
    table = Table(title="lumiform photometric stereo on DiLiGenT (MAE over the mask, degrees)")
    for col in ("object", "method", "K", "pixels", "MAE (°)", "published LS (°)"):
        table.add_column(col, justify="right" if col not in ("object", "method") else "left")
    table.add_column("best non-learning 2018 (°)", justify="right")
    table.add_column("solve (ms)", justify="right")
    for folder in diligent_folders(root):
        obj = read_diligent(folder)
        name = object_name(folder)
        gray = obj.gray()
        truth = obj.normals_gt[obj.mask]
        for method in sorted(photometric.METHODS, key=lambda m: (m != "ls", m)):

            def run(m=method, g=gray, o=obj):
                return photometric.solve(g, o.light_directions, mask=o.mask, method=m)

            seconds, res = best_of(run)
            normals = res.normals[obj.mask]
            cos = np.clip(np.sum(normals * truth, axis=1), -1, 1)
            mae = float(np.nanmean(np.degrees(np.arccos(cos))))
            invalid = int((~res.valid[obj.mask]).sum())
            table.add_row(
                name,
                method,
                str(len(obj.names)),
                f"{int(obj.mask.sum())}" + (f" ({invalid} invalid)" if invalid else ""),
                f"{mae:.2f}",
                f"{PUBLISHED_LS[name]:.2f}" if name in PUBLISHED_LS else "–",
                f"{PUBLISHED_BEST_2018[name]:.2f}" if name in PUBLISHED_BEST_2018 else "–",
                f"{seconds * 1e3:.0f}",
            )
    console.print(table)


#: Solvers of the shiny-scene table, in column order.
SHINY_METHODS = ("ls", "trimmed", "robust", "specular")


def specular_scenes_table() -> Table:
    """The shiny scenes of :mod:`lumiform.sim.specular`, every solver beside the oracle."""
    table = Table(
        title="shiny scenes (lumiform.sim.specular): angular error, degrees — "
        "mean / 95th percentile / mean where 2–3 lights are contaminated"
    )
    table.add_column("scene")
    table.add_column("2–3 contaminated", justify="right")
    for name in ("oracle", *SHINY_METHODS):
        table.add_column(name, justify="right")
    table.add_column("specular / oracle", justify="right")
    worst = 0.0
    for seed, config in enumerate(shiny.SPECULAR_SCENES):
        scene = shiny.render_specular_scene(*config, seed=seed)
        mask = scene.mask
        several = scene.n_contaminated[mask] >= 2
        row = [scene.name, f"{several.mean():.0%}"]
        means = {}
        estimates = {"oracle": shiny.oracle_normals(scene)}
        for method in SHINY_METHODS:
            result = photometric.solve(scene.images, scene.light_dirs, mask=mask, method=method)
            estimates[method] = result.normals
        for name, normals in estimates.items():
            err = shiny.angular_error_deg(normals, scene.normals, mask)
            means[name] = float(err.mean())
            row.append(
                f"{err.mean():.2f} / {np.percentile(err, 95):.1f} / {err[several].mean():.2f}"
            )
        ratio = means["specular"] / means["oracle"]
        worst = max(worst, ratio)
        row.append(f"{ratio:.2f}")
        table.add_row(*row)
    table.caption = f"largest specular / oracle: {worst:.2f} (target <= 2)"
    return table


def main(argv: list[str]) -> None:
    console = Console(width=120)
    size = 800
    if "--size" in argv:
        i = argv.index("--size")
        size = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2 :]
    parts = PARTS
    if "--parts" in argv:
        i = argv.index("--parts")
        parts = tuple(argv[i + 1].split(","))
        argv = argv[:i] + argv[i + 2 :]
    known = {"near", "robust", "speed", "diligent", "shiny"}
    sections = set(argv) or known
    unknown = sections - known
    if unknown:
        raise SystemExit(f"unknown sections {sorted(unknown)}; use {', '.join(sorted(known))}")
    if "near" in sections:
        near_table(console, size, parts)
    if "robust" in sections:
        robust_table(console, size)
    if "speed" in sections:
        speed_table(console)
    if "diligent" in sections:
        diligent_table(console)
    if "shiny" in sections:
        console.print(specular_scenes_table())


if __name__ == "__main__":
    main(sys.argv[1:])
