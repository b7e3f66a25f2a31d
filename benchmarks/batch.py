"""Batch inspection throughput: in process, 2 local processes, a 2-worker Dask cluster.

``python benchmarks/batch.py [N_PARTS] [REPEATS]`` (defaults 16 and 3) writes
N 1296 × 966 height maps at 0.075 mm of ``pyramid-50`` (2 µm noise, every
other part with a 0.1 mm deep dent) and a golden map into a temporary folder,
then runs ``run_batch`` with an SQLite store and prints the median wall time of
REPEATS runs per mode. The local-process times include starting the worker
processes (each batch starts its pool); the Dask cluster is started once,
outside the timing, as a long-lived cluster would be.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lumiform import io as lio
from lumiform import sim
from lumiform._grid import grid_mm
from lumiform.pipeline.batch import run_batch
from lumiform.store import open_store
from lumiform.types import HeightMap

RECIPE = """\
name = "pyramid-50 batch"

[reference]
heightmap = "golden.tiff"
align = true
max_shift_mm = 2.0

[[measurement]]
name = "height"
tool = "height"
nominal = 25.0
tol = 0.2

[[defect_rule]]
name = "dents"
threshold_mm = 0.03
min_area_mm2 = 1.0
"""


def make_parts(folder: Path, n: int) -> None:
    px = (0.075, 0.075)
    truth = sim.render_truth("pyramid-50", (966, 1296), px).height_mm
    lio.write_heightmap_tiff(folder / "golden.tiff", HeightMap(truth, px))
    x, y = grid_mm(truth.shape, px)
    rng = np.random.default_rng(2026)
    for k in range(n):
        z = truth + rng.normal(0.0, 0.002, truth.shape)
        if k % 2:
            z = np.where((x - 10) ** 2 + (y + 5) ** 2 < 2.0**2, z - 0.1, z)
        lio.write_heightmap_tiff(folder / f"part{k:03d}.tiff", HeightMap(z, px))
    (folder / "recipe.toml").write_text(RECIPE)


def timed(folder: Path, repeats: int, **kwargs) -> tuple[float, str]:
    times, verdicts = [], ""
    for r in range(repeats):
        with open_store(folder.parent / f"store-{time.monotonic_ns()}-{r}.db") as store:
            start = time.perf_counter()
            report = run_batch(folder, folder / "recipe.toml", store=store, **kwargs)
            times.append(time.perf_counter() - start)
        verdicts = f"{report.count('PASS')} PASS / {report.count('FAIL')} FAIL / " + (
            f"{report.count('ERROR')} ERROR"
        )
    return statistics.median(times), verdicts


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 16
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "parts"
        folder.mkdir()
        make_parts(folder, n)
        rows = [
            ("in process (--workers 1)", *timed(folder, repeats, workers=1)),
            ("2 processes (--workers 2)", *timed(folder, repeats, workers=2)),
        ]
        try:
            from distributed import LocalCluster
        except ImportError:
            LocalCluster = None
        if LocalCluster is not None:
            with LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                address = cluster.scheduler_address
                rows.append(("dask, 2 workers", *timed(folder, repeats, scheduler=address)))
    print(f"{n} parts of 1296 x 966 px, median of {repeats} runs (machine shared: noisy)")
    print(f"{'mode':28s} {'wall s':>8s} {'ms/part':>8s}  verdicts")
    for mode, wall, verdicts in rows:
        print(f"{mode:28s} {wall:8.2f} {1000 * wall / n:8.0f}  {verdicts}")


if __name__ == "__main__":
    main()
