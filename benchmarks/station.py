"""Station benchmark: the cycle time of ``lumiform run`` on the simulated 1296 × 966 rig.

Run with ``nice -n 10 .venv/bin/python benchmarks/station.py [--parts 500] [--report fail]``.

What it does, in a temporary folder (deleted at the end):

1. writes the simulated photometric-stereo station (``lumiform rig init``: the
   seed camera's 1296 × 966 pixels of 0.075 mm behind the 4-segment SL-120W
   ring), calibrates its lights (chrome sphere) and reference plane
   (chessboard, Z scale from the 25 mm pyramid) and teaches the pyramid from
   five good parts, as the README does;
2. runs ``--parts`` parts of the simulated line (every third has defects)
   through :class:`lumiform.station.Station` — capture, reconstruct,
   inspect, store in SQLite — with the HTML reports (``--report``: of the
   failing parts by default) written by a separate process, off the critical
   path;
3. prints, per stage, the median and 95th percentile in seconds, the resident
   memory (RSS) of the station's process at part 10 and at the last part, and
   the machine's load average before and after (the machine is shared: a
   loaded machine slows every stage).

Capture on the simulated rig is the simulator rendering four frames
(:class:`lumiform.station.simulated.ProductionScene`); on a real rig it is the
camera's four exposures and frame transfers (about 4 × 50 ms at the seed
rig's frame period).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from lumiform.station import (
    Station,
    calibrate_lights,
    calibrate_reference_plane,
    teach_from_rig,
    write_rig_template,
)


def rss_mb() -> float:
    """Resident set size of this process, MB (Linux /proc)."""
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", type=int, default=500)
    parser.add_argument("--report", default="fail", choices=("all", "fail", "none"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t0 = time.perf_counter()
        rig = write_rig_template(d / "rig.toml")
        calibrate_lights(rig)
        calibrate_reference_plane(rig, board="9x6", square_mm=5.0, known_height_mm=25.0)
        teach_from_rig(rig, d / "part.toml", count=5)
        setup_s = time.perf_counter() - t0
        rss: dict[int, float] = {}
        records = []

        def on_part(rec) -> None:
            records.append(rec)
            if rec.index in (10, args.parts):
                rss[rec.index] = rss_mb()
            if rec.index % 50 == 0:
                print(f"  part {rec.index}: {rec.timings['cycle_s']:.2f} s", flush=True)

        with Station(
            rig=rig,
            recipe=d / "part.toml",
            store=str(d / "results.db"),
            out=d / "run",
            report=args.report,
            seed=args.seed,
        ) as station:
            t1 = time.perf_counter()
            summary = station.run(args.parts, on_part=on_part)
            loop_s = time.perf_counter() - t1
        drained_s = time.perf_counter() - t1
        reports = d / "run" / "reports"
        n_reports = len(list(reports.glob("*.html"))) if reports.is_dir() else 0
    load_after = os.getloadavg()
    stages = ("capture_s", "reconstruct_s", "inspect_s", "store_s", "report_s", "cycle_s")
    print()
    print(
        f"Station benchmark: {len(records)} parts on the simulated 1296 x 966 PS rig "
        f"({summary.count('PASS')} PASS, {summary.count('FAIL')} FAIL; reports: {args.report}, "
        f"{n_reports} written off the critical path)"
    )
    print(f"set-up (calibrate lights + reference plane, teach 5 parts): {setup_s:.1f} s")
    print()
    print("| stage | median (s) | p95 (s) |")
    print("|---|---|---|")
    for stage in stages:
        values = np.array([r.timings[stage] for r in records])
        label = {"report_s": "report (queue only)", "cycle_s": "**cycle**"}.get(stage, stage[:-2])
        print(f"| {label} | {statistics.median(values):.3f} | {np.percentile(values, 95):.3f} |")
    print()
    print(
        f"throughput: {len(records) / loop_s:.2f} parts/s over the loop ({loop_s:.1f} s; "
        f"{drained_s:.1f} s until the last report was written)"
    )
    first, last = rss.get(10), rss.get(args.parts)
    if first is not None and last is not None:
        print(f"RSS at part 10: {first:.0f} MB; at part {args.parts}: {last:.0f} MB")
    print(
        "load average (1, 5, 15 min) before: "
        + ", ".join(f"{v:.1f}" for v in load_before)
        + "; after: "
        + ", ".join(f"{v:.1f}" for v in load_after)
        + f" ({os.cpu_count()} CPUs)"
    )


if __name__ == "__main__":
    main()
