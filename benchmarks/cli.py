"""The command line as a user waits for it: start-up time and peak memory of every command.

Run with ``PYTHONPATH=src .venv/bin/python benchmarks/cli.py`` (``--startup`` for
table (a) only, ``--memory`` for table (b) only, ``--repeat N`` start-up runs,
default 7). Every command runs as a user runs it: a fresh process
(``python -m lumiform.cli …``), output piped.

(a) Start-up: ``lumiform --help``, a sub-command's help and the usual input
errors (a missing scan, recipe, store, rig or map; an unknown part; a bad size;
an output that exists). Wall and CPU time (user + system) of the whole
process, the minimum and the median of the runs; the machine is shared, so the
minimum is the time without the other jobs' interference and CPU time is what
the process itself spent. Target (issue 19): under 0.3 s.

(b) Peak memory (the process's maximum resident set, from ``wait4``) and wall
time of each command on the seed camera's 1296 × 966 images: simulate and
reconstruct photometric stereo, structured light and the colour ring,
measure, convert, inspect with a report, and the demo. Target: no command
above 600 MB.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

STARTUP_TARGET_S = 0.3
MEMORY_TARGET_MB = 600.0
SIZE = "1296x966"
console = Console(width=140)


def _repeat() -> int:
    if "--repeat" in sys.argv:
        return int(sys.argv[sys.argv.index("--repeat") + 1])
    return 7


def run(args: list[str], cwd: Path) -> tuple[int, float, float, float]:
    """Exit status, wall s, CPU s (user + system) and peak RSS (MB) of one process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env()
    )
    assert proc.stderr is not None
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    proc.stderr.close()
    if proc.returncode not in (0, 1, 2):
        console.print(err.decode(errors="replace"))
    return proc.returncode, wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def _env() -> dict[str, str]:
    src = str(Path(__file__).resolve().parents[1] / "src")
    path = os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return {**os.environ, "PYTHONPATH": path, "COLUMNS": "100"}


def lumiform(*args: str) -> list[str]:
    return [sys.executable, "-m", "lumiform.cli", *args]


STARTUP = [  # (what, arguments of `lumiform`, expected exit status)
    ("lumiform --help", "--help", 0),
    ("lumiform reconstruct ps --help", "reconstruct ps --help", 0),
    ("reconstruct ps: scan folder missing", "reconstruct ps {missing} --out {work}/o", 2),
    ("reconstruct ps: output exists", "reconstruct ps {work} --out {work}/exists", 2),
    ("simulate ps: unknown part", "simulate ps --part teapot --out {work}/s", 2),
    ("simulate sl: bad --size", "simulate sl --size 1296 --out {work}/s", 2),
    ("inspect: recipe missing", "inspect {missing} --recipe {missing}.toml", 2),
    ("results list: store missing", "results list --store {missing}.db", 2),
    ("capture: rig file missing", "capture --rig {missing}.toml --out {work}/c", 2),
    ("convert: map missing", "convert {missing}.tiff {work}/x.stl", 2),
    ("measure: map missing", "measure {missing}.tiff", 2),
    ("rig show: rig file missing", "rig show {missing}.toml", 2),
    ("run: recipe missing", "run --rig {missing}.toml --recipe {missing}.toml", 2),
    ("teach: no good parts", "teach", 2),
]

MEMORY = [  # (what, arguments of `lumiform`), run in order in one folder
    ("simulate ps", f"simulate ps --size {SIZE} --out ps"),
    ("reconstruct ps", "reconstruct ps ps --out ps-rec"),
    (
        "reconstruct ps --solver robust --integration poisson",
        "reconstruct ps ps --solver robust --integration poisson --out ps-robust",
    ),
    ("simulate sl", f"simulate sl --size {SIZE} --out sl"),
    ("reconstruct sl", "reconstruct sl sl --out sl-rec"),
    ("simulate ring", f"simulate ring --size {SIZE} --out ring"),
    ("reconstruct ring", "reconstruct ring ring --out ring-rec"),
    (
        "measure (iso25178, flatness, volume)",
        "measure ps-rec/height.tiff --params iso25178,flatness,volume --json",
    ),
    ("convert tiff → x3p", "convert ps-rec/height.tiff ps-rec/height.x3p"),
    ("convert tiff → stl", "convert ps-rec/height.tiff ps-rec/height.stl"),
    ("inspect scan --report", "inspect ps --recipe pyramid.toml --report report.html --no-store"),
    ("demo (800 × 800) --json", "demo --json"),
    ("demo inspection --count 2", "demo inspection --count 2 --out demo-insp"),
]


def startup(work: Path) -> bool:
    missing = str(work / "missing")
    (work / "exists").mkdir(exist_ok=True)
    cases = [("Python itself (python -c pass)", [sys.executable, "-c", "pass"], 0)]
    for name, args, expected in STARTUP:
        cases.append((name, lumiform(*args.format(work=work, missing=missing).split()), expected))
    n = _repeat()
    table = Table(title=f"(a) Start-up of a fresh process, {n} runs (s)")
    for col in ("command", "exit", "wall min", "wall median", "CPU min", "CPU median", "target"):
        table.add_column(col, justify="left" if col == "command" else "right")
    ok = True
    for name, args, expected in cases:
        runs = [run(args, work) for _ in range(n)]
        codes = {r[0] for r in runs}
        walls, cpus = [r[1] for r in runs], [r[2] for r in runs]
        python_itself = name.startswith("Python")
        passed = codes == {expected} and (python_itself or min(walls) < STARTUP_TARGET_S)
        ok &= passed
        row = (
            name,
            ",".join(str(c) for c in sorted(codes)),
            f"{min(walls):.3f}",
            f"{statistics.median(walls):.3f}",
            f"{min(cpus):.3f}",
            f"{statistics.median(cpus):.3f}",
            "" if python_itself else ("PASS" if passed else "FAIL"),
        )
        console.print("  " + " | ".join(row), highlight=False)
        table.add_row(*row)
    console.print(table)
    console.print(f"load average during the runs: {os.getloadavg()[0]:.1f} (2 cores)")
    return ok


def memory(work: Path) -> bool:
    (work / "pyramid.toml").write_text(
        'name = "pyramid-50"\n[[measurement]]\nname = "height"\ntool = "height"\n'
        'unit = "mm"\nnominal = 25.0\ntol = 0.5\n'
    )
    table = Table(title=f"(b) Peak memory and time of each command on {SIZE} scans")
    for col in ("command", "exit", "wall (s)", "CPU (s)", "peak RSS (MB)", "target"):
        table.add_column(col, justify="left" if col == "command" else "right")
    ok = True
    for name, args in MEMORY:
        code, wall, cpu, rss = run(lumiform(*args.split()), work)
        passed = code in (0, 1) and rss <= MEMORY_TARGET_MB
        ok &= passed
        verdict = "PASS" if passed else "FAIL"
        row = (name, str(code), f"{wall:.1f}", f"{cpu:.1f}", f"{rss:.0f}", verdict)
        console.print("  " + " | ".join(row), highlight=False)
        table.add_row(*row)
    console.print(table)
    console.print(f"load average after the runs: {os.getloadavg()[0]:.1f} (2 cores)")
    return ok


if __name__ == "__main__":
    with tempfile.TemporaryDirectory(prefix="lumiform-cli-bench-") as tmp:
        work = Path(tmp)
        results = []
        if "--memory" not in sys.argv:
            results.append(startup(work))
        if "--startup" not in sys.argv:
            results.append(memory(work))
    console.print("all targets met" if all(results) else "some targets missed")
