"""Accuracy of the photometric-stereo solvers: real DiLiGenT objects, simulated shiny scenes.

Run with ``.venv/bin/python benchmarks/accuracy_photometric.py``. Every folder under
``../shared/data/ps/`` (or ``$LUMIFORM_DATA/ps``) in the DiLiGenT layout with a
``Normal_gt.mat`` is evaluated with the benchmark's protocol (Shi et al. 2016/2019;
``../shared/data/README.md``): divide each channel by its light intensity, gray =
0.2989 R + 0.5870 G + 0.1140 B, solve over all lights, mean angular error (MAE, degrees)
over the mask. The table shows each method's MAE next to the published figures and its
solve time (best of 3, this machine). Nothing is stored.

The second table (issue 18) is the shiny scenes of :mod:`lumiform.sim.specular`:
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
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from lumiform import photometric
from lumiform.io.diligent import read_diligent
from lumiform.sim import specular as shiny

#: Published MAE (degrees) from the DiLiGenT benchmark tables: least squares, and the
#: best non-learning method as of 2018 (per object, where known here).
PUBLISHED_LS = {"ball": 4.10}
PUBLISHED_BEST_2018 = {"ball": 1.74}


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


def main() -> None:
    console = Console(width=200)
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
    console.print(specular_scenes_table())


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


if __name__ == "__main__":
    main()
