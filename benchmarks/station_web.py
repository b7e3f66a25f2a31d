"""The station's web application: how fast a verdict reaches the page, how fast the API answers.

    .venv/bin/python benchmarks/station_web.py [--parts 8] [--records 10000] [--requests 200]

Three measurements, printed as tables:

1. **Verdict → page.** A real server (uvicorn, in a thread) and a real browser
   (Debian's Chromium driven by Playwright) on the Run page; parts run on the
   simulated station. For each part: from the moment its verdict was reached
   (``verdict_at``, after the inspection) and from the moment it was pushed
   (``published``, once it is recorded) to the moment the page's
   DOM shows it (the page's clock; the same machine). Target: within 300 ms.
2. **API latency over stored records.** A results store filled with
   `records` results (real inspection results, varied part ids, times and
   verdicts), then `requests` HTTP requests per query through the server:
   a page of the history, a verdict filter, a part id, a time window, a
   recipe version, a page deep in the history. Target: p95 < 100 ms.
3. **Cycle time, run from the UI vs ``lumiform run``.** See :func:`cycle_times`.

Run on the 2-core development machine with other work going on; the numbers
are medians and 95th percentiles of what was measured, nothing is simulated.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from web_support import (
    TEST_GRID,
    TEST_RECIPE,
    copy_station,
    live_server,
    station_config,
)

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _p(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


def _row(name: str, values: list[float], unit: str = "ms") -> str:
    return (
        f"| {name} | {len(values)} | {statistics.median(values):.1f} | {_p(values, 95):.1f} | "
        f"{max(values):.1f} | {unit} |"
    )


def verdict_to_page(parts: int, folder: Path) -> list[str]:
    """Parts run on the server; the page's DOM time of each verdict."""
    from playwright.sync_api import sync_playwright

    with (
        live_server(station_config(folder / "page")) as (url, _app),
        sync_playwright() as pw,
    ):
        context = pw.chromium.launch_persistent_context(
            tempfile.mkdtemp(prefix="lumiform-bench-"),
            executable_path=CHROMIUM,
            args=FLAGS,
            headless=True,
        )
        page = context.new_page()
        page.goto(f"{url}/run")
        page.wait_for_function("document.getElementById('connection').className.includes('live')")
        page.fill("#count", str(parts))
        page.click("#start")
        page.wait_for_function(f"window.lumiformShown.length >= {parts}", timeout=parts * 120_000)
        shown = page.evaluate("window.lumiformShown")
        context.close()
    since_verdict = [s["since_verdict_ms"] for s in shown]
    since_push = [s["latency_ms"] for s in shown]
    return [
        _row("verdict reached → shown on the Run page", since_verdict),
        _row("pushed (once recorded) → shown", since_push),
    ]


def _fill_store(path: Path, n: int) -> tuple[str, str]:
    """`n` stored results (two real ones, varied), in one transaction."""
    from lumiform.inspect import inspect_heightmap, parse_recipe
    from lumiform.sim import render_truth
    from lumiform.store import open_store
    from lumiform.types import HeightMap

    recipe = parse_recipe(TEST_RECIPE)
    px = TEST_GRID["pixel_size_mm"]
    base = render_truth("pyramid-50", TEST_GRID["shape"], px).height_mm
    good = inspect_heightmap(HeightMap(base, px), recipe)
    bad = inspect_heightmap(HeightMap(base * 0.5, px), recipe)
    t0 = datetime(2026, 1, 5, 6, 0, tzinfo=UTC)
    rng = np.random.default_rng(0)
    rows = (
        (
            bad if rng.random() < 0.1 else good,
            {"part_id": f"SN-{k:06d}", "time": t0 + timedelta(seconds=2 * k)},
        )
        for k in range(n)
    )
    with open_store(path) as store:
        store.add_many(rows)
    return recipe.content_hash, f"SN-{n // 2:06d}"


def api_latency(records: int, requests: int, folder: Path) -> list[str]:
    """Latency of the results queries through the server, over `records` stored parts."""
    import httpx2 as httpx

    data = folder / "api"
    data.mkdir(parents=True)
    t0 = time.perf_counter()
    recipe_hash, part = _fill_store(data / "lumiform-results.db", records)
    fill_s = time.perf_counter() - t0
    queries = {
        "newest 50": {},
        "NG only, newest 50": {"verdict": "FAIL"},
        "one part id": {"part_id": part},
        "one hour window": {"since": "2026-01-05T08:00:00Z", "until": "2026-01-05T09:00:00Z"},
        "recipe version": {"recipe_hash": recipe_hash},
        "page at offset 5000": {"offset": 5000},
        "count only (limit 1)": {"limit": 1},
    }
    lines = []
    with live_server(station_config(data)) as (url, _app), httpx.Client(base_url=url) as http:
        assert http.get("/api/results").json()["total"] == records
        for name, params in queries.items():
            times = []
            for _ in range(requests):
                t = time.perf_counter()
                r = http.get("/api/results", params=params)
                times.append((time.perf_counter() - t) * 1000)
                assert r.status_code == 200, r.text
            lines.append(_row(f"GET /api/results — {name}", times))
        for name, path, params, n in (
            ("trend of 1000", "/api/results/trend", {"measurement": "height"}, 20),
            ("Cp/Cpk of 5000", "/api/results/summary", {}, 5),
        ):
            times = []
            for _ in range(n):
                t = time.perf_counter()
                assert http.get(path, params=params).status_code == 200
                times.append((time.perf_counter() - t) * 1000)
            lines.append(_row(f"GET {path} — {name}", times))
    lines.append(f"(store of {records} records filled in {fill_s:.1f} s)")
    return lines


def cycle_times(parts: int, folder: Path) -> list[str]:
    """Per-part cycle time of a run started from the UI against ``lumiform run``'s loop.

    The same small simulated station (the tests' station, 324 x 242 px) runs
    `parts` parts twice: by :meth:`lumiform.station.Station.run` called
    directly (what ``lumiform run`` does) and through the server
    (``POST /api/run/start``, each verdict read from the event stream). Both
    write the NG parts' reports in a separate process, as ``lumiform run``
    does by default. The overhead is the difference of the median per-part
    time.
    """
    import httpx2 as httpx

    from lumiform.station import Station

    rig, recipe = copy_station(folder / "direct")
    direct: list[float] = []
    with Station(rig=rig, recipe=recipe, store=str(folder / "direct.db"), out=folder) as st:
        st.run_part()  # warm-up: imports, compiled kernels
        t_prev = time.perf_counter()

        def lap(_record: object) -> None:
            nonlocal t_prev
            now = time.perf_counter()
            direct.append(now - t_prev)
            t_prev = now

        st.run(parts, on_part=lap)
    ui: list[float] = []
    config = station_config(folder / "ui", report_in_process=False)
    with live_server(config) as (url, _app):
        http = httpx.Client(base_url=url, timeout=600)
        http.post("/api/inspect", json={})  # warm-up
        stamps: list[float] = []
        done = threading.Event()

        def listen() -> None:
            with http.stream("GET", "/api/events", params={"max_events": 10 * parts}) as r:
                for line in r.iter_lines():
                    if line.startswith("event: verdict"):
                        stamps.append(time.perf_counter())
                        if len(stamps) >= parts:
                            done.set()
                            return

        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        time.sleep(0.5)
        t_start = time.perf_counter()
        http.post("/api/run/start", json={"count": parts})
        done.wait(parts * 600)
        ui = list(np.diff([t_start, *stamps]))
        http.close()
    overhead = 100 * (statistics.median(ui) / statistics.median(direct) - 1)
    return [
        _row("per part, `lumiform run`'s loop (Station.run)", [1000 * v for v in direct]),
        _row("per part, run started from the UI", [1000 * v for v in ui]),
        f"overhead of the UI (medians): {overhead:+.1f} % (target <= 10 %)",
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--parts", type=int, default=8)
    parser.add_argument("--records", type=int, default=10_000)
    parser.add_argument("--requests", type=int, default=200)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print("| measurement | n | median | p95 | max | unit |")
        print("|---|---|---|---|---|---|")
        for line in (
            verdict_to_page(args.parts, folder)
            + api_latency(args.records, args.requests, folder)
            + cycle_times(args.parts, folder)
        ):
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
