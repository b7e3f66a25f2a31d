"""The station server's HTTP API against truth: the simulated rig, analytic parts, OpenCV's photos.

* one part inspected through the API is the part under the simulated camera:
  the seed pyramid PASSes at its true size (within the small test grid's bias),
  the 12.5 mm pyramid FAILs for its height, each with its record, scan,
  pictures (the map's size and field in mm) and report;
* results of analytic pyramids of known heights come back through the filters,
  pages, CSV, trend and capability as computed here independently (numpy);
* the run loop inspects exactly `count` parts and stops after the current one;
* the event stream delivers each verdict (a real server, a real HTTP stream);
* the live view's frame is the simulated camera's frame under that segment;
* camera calibration from OpenCV's own chessboard photos gives the result of
  :func:`lumiform.calibrate.calibrate_camera_from_images` on the same files
  (itself tested against OpenCV's published calibration) and writes it;
* ``lumiform serve`` prints the tokens once beyond 127.0.0.1 and asks for them.
"""

from __future__ import annotations

import base64
import csv
import io
import json
import os
import re
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import cv2
import numpy as np
import pytest

from lumiform.inspect import inspect_heightmap, parse_recipe
from lumiform.sim import render_truth
from lumiform.station.web import create_app
from lumiform.station.web.audit import AuditLog
from lumiform.store import open_store
from lumiform.types import HeightMap
from web_support import (
    SMALL_RIG,
    TEST_RECIPE,
    browser_client,
    free_socket,
    live_server,
    station_config,
    wait_for,
)


def _png(data: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    return image


@pytest.fixture(scope="module")
def station(tmp_path_factory):
    data = tmp_path_factory.mktemp("api") / "station"
    app = create_app(station_config(data))
    client = browser_client(app)
    yield app, client, data
    client.close()
    app.state.station.close()


def test_one_part_through_the_api_is_the_part_under_the_camera(station):
    app, client, data = station
    good = client.post("/api/inspect", json={"part": "pyramid-50", "part_id": "SN-0001"})
    assert good.status_code == 200, good.text
    g = good.json()
    # truth: the seed pyramid is 50 x 50 x 25 mm; the 0.4 mm test grid biases the height by
    # up to ~0.8 mm (see web_support), the width by less than a pixel
    assert g["verdict"] == "PASS" and g["ok"] and g["reasons"] == [] and g["part_id"] == "SN-0001"
    assert abs(g["measurements"]["height"] - 25.0) < 1.0
    assert abs(g["measurements"]["width"] - 50.0) < 0.4
    assert set(g["timings"]) == {"capture", "inspect", "pictures", "store", "cycle"}
    low = client.post("/api/inspect", json={"part": "pyramid-50-low"}).json()
    assert low["verdict"] == "FAIL" and not low["ok"]
    assert abs(low["measurements"]["height"] - 12.5) < 1.0
    assert (
        low["reasons"][0].startswith("height: ")
        and "below the lower limit 23.5 mm" in low["reasons"][0]
    )
    assert re.fullmatch(r"P-\d{6}", low["part_id"])  # the station's counter
    # the record, its scan folder and pictures
    with open_store(data / "lumiform-results.db") as store:
        row = store.get(low["id"])
    assert row.verdict == "FAIL" and row.recipe_hash == parse_recipe(TEST_RECIPE).content_hash
    assert (data / row.scan_path / "scan.toml").is_file()
    assert row.result.meta["simulated_part"] == "pyramid-50-low"
    height = _png(client.get(low["pictures"]["height"]).content)
    assert height.shape == (200, 200, 3)  # the camera's grid (<= 640 px: not reduced)
    overlay = client.get(low["pictures"]["overlay"]).json()
    assert overlay["extent_mm"] == [-40.0, 40.0, -40.0, 40.0]  # 200 px of 0.4 mm
    assert {(r["name"], r["kind"]) for r in overlay["regions"]} == {
        ("apex step", "measurement"),
        ("apex step (reference)", "reference"),
    }
    assert low["pictures"]["deviation"] is None  # the recipe has no reference
    # the report is written off the critical path, then served with the shared library
    wait_for(lambda: not app.state.station.report_pending(low["id"]))
    report = client.get(f"/results/{low['id']}/report", headers={"accept": "text/html"})
    assert report.status_code == 200 and 'id="lf-plotly-gz"' not in report.text
    assert re.search(
        r'<script src="/static/plotly-gl3d\.min\.js\?v=[0-9a-f]{12}"></script>', report.text
    )
    assert "script-src 'self'" in report.headers["content-security-policy"]
    on_disk = (data / row.report_path).read_text()
    assert 'id="lf-plotly-gz"' in on_disk and len(on_disk) > len(report.text) + 700_000
    page = client.get(f"/results/{low['id']}", headers={"accept": "text/html"})
    assert page.status_code == 200 and "below the lower limit" in page.text
    actions = [e["action"] for e in AuditLog(data).tail(50)]
    assert actions.count("part.inspect") >= 2
    # bad input: an unknown part, a control character in a part id
    r = client.post("/api/inspect", json={"part": "teapot"})
    assert r.status_code == 400 and "pyramid-50" in r.json()["detail"]
    r = client.post("/api/inspect", json={"part_id": "A\x07B"})
    assert r.status_code == 400 and "printable" in r.json()["detail"]


T0 = datetime(2026, 3, 2, 8, 0, tzinfo=UTC)


@pytest.fixture(scope="module")
def history(tmp_path_factory):
    """A store of 12 analytic pyramids of known heights under two recipe versions."""
    data = tmp_path_factory.mktemp("history") / "station"
    px = (0.4, 0.4)  # the recipe's [rig]
    base = render_truth("pyramid-50", (200, 200), px).height_mm
    v1 = parse_recipe(TEST_RECIPE.replace("tol = 1.5\n", "tol = 0.5\n", 1))
    v2 = parse_recipe(TEST_RECIPE)
    heights = [24.0 + 0.2 * k for k in range(12)]  # 24.0 … 26.2 mm
    rows = []
    for k, h in enumerate(heights):
        recipe = v1 if k < 8 else v2
        result = inspect_heightmap(HeightMap(base * (h / 25.0), px), recipe)
        rows.append(
            (
                result,
                {"part_id": f"H{k:02d}", "time": T0 + timedelta(minutes=k), "scan_path": None},
            )
        )
    app = create_app(station_config(data))
    with open_store(data / "lumiform-results.db") as store:
        store.add_many(rows)
    client = browser_client(app)
    yield client, heights, v1, v2, [r for r, _ in rows]
    client.close()
    app.state.station.close()


def test_results_filters_pages_csv_trend_and_capability(history):
    client, heights, v1, v2, results = history
    measured = [r.measurements["height"] for r in results]
    # truth: the analytic map's height is the scaled pyramid's (within 0.1 % of the grid)
    np.testing.assert_allclose(measured, heights, rtol=2e-3)
    verdicts = [r.verdict for r in results]
    page = client.get("/api/results", params={"limit": 5}).json()
    assert page["total"] == 12 and [i["part_id"] for i in page["items"]] == [
        f"H{k:02d}" for k in (11, 10, 9, 8, 7)
    ]
    page2 = client.get("/api/results", params={"limit": 5, "offset": 10}).json()
    assert [i["part_id"] for i in page2["items"]] == ["H01", "H00"]
    fails = client.get("/api/results", params={"verdict": "FAIL", "limit": 500}).json()
    assert {i["part_id"] for i in fails["items"]} == {
        f"H{k:02d}" for k, v in enumerate(verdicts) if v == "FAIL"
    }
    assert all(i["reasons"] and i["reasons"][0].startswith("height: ") for i in fails["items"])
    by_recipe = client.get("/api/results", params={"recipe_hash": v2.content_hash}).json()
    assert by_recipe["total"] == 4
    window = client.get(
        "/api/results",
        params={"since": "2026-03-02T08:03:00Z", "until": "2026-03-02T08:05:00Z"},
    ).json()
    assert [i["part_id"] for i in window["items"]] == ["H04", "H03"]
    one = client.get("/api/results", params={"part_id": "H07"}).json()["items"]
    assert len(one) == 1 and one[0]["measurements"]["height"] == pytest.approx(measured[7])
    r = client.get("/api/results", params={"since": "yesterday"})
    assert r.status_code == 400 and "ISO 8601" in r.json()["detail"]
    assert client.get("/api/results", params={"limit": 0}).status_code == 422
    # CSV: one row per part, every digit of the height
    text = client.get("/api/results/export.csv", params={"verdict": "PASS"}).text
    table = list(csv.DictReader(io.StringIO(text)))
    assert [row["part_id"] for row in table] == [
        f"H{k:02d}" for k, v in enumerate(verdicts) if v == "PASS"
    ]
    assert all(float(row["height"]) == measured[int(row["part_id"][1:])] for row in table)
    # trend: oldest first, with the limits of the newest judgement
    trend = client.get("/api/results/trend", params={"measurement": "height"}).json()
    assert trend["part_ids"] == [f"H{k:02d}" for k in range(12)]
    np.testing.assert_allclose(trend["values"], measured)
    assert (trend["lower"], trend["upper"], trend["unit"]) == (23.5, 26.5, "mm")
    # capability per recipe version, against numpy
    summary = client.get("/api/results/summary").json()
    assert {s["recipe_hash"]: s["n"] for s in summary} == {v1.content_hash: 8, v2.content_hash: 4}
    for group, (lo, hi), values in (
        (summary[0], (24.5, 25.5), np.array(measured[:8])),
        (summary[1], (23.5, 26.5), np.array(measured[8:])),
    ):
        cap = next(m for m in group["measurements"] if m["name"] == "height")
        mean, std = values.mean(), values.std(ddof=1)
        assert cap["mean"] == pytest.approx(mean) and cap["std"] == pytest.approx(std)
        assert cap["cp"] == pytest.approx((hi - lo) / (6 * std))
        assert cap["cpk"] == pytest.approx(min(hi - mean, mean - lo) / (3 * std))
        assert sum(cap["histogram"]["counts"]) == len(values)
        assert group["yield_pct"] == pytest.approx(100 * np.mean((values >= lo) & (values <= hi)))
    # recipe versions in the store
    versions = client.get("/api/recipes").json()["versions"]
    assert {(v["hash"], v["parts"]) for v in versions} == {
        (v1.content_hash, 8),
        (v2.content_hash, 4),
    }
    assert [v["current"] for v in versions if v["hash"] == v2.content_hash] == [True]
    # one part's page and its JSON
    detail = client.get(f"/api/results/{fails['items'][0]['id']}").json()
    assert detail["verdict"] == "FAIL" and detail["result"]["format"] == "lumiform.inspection/1"
    assert client.get("/api/results/999999").status_code == 404


def test_run_loop_counts_and_stops_after_the_current_part(station):
    _app, client, data = station
    before = client.get("/api/results").json()["total"]
    r = client.post("/api/run/start", json={"count": 2})
    assert r.status_code == 200 and r.json()["state"] == "running" and r.json()["target"] == 2
    busy = client.post("/api/inspect", json={})
    assert busy.status_code == 409 and "busy" in busy.json()["detail"]
    assert client.post("/api/run/start", json={}).status_code == 409
    wait_for(lambda: client.get("/api/station").json()["run"]["state"] == "idle", 120)
    snap = client.get("/api/station").json()
    assert snap["run"]["done"] == 2 and snap["run"]["error"] is None
    assert client.get("/api/results").json()["total"] == before + 2
    # until stopped: stop while a part is in progress; that part is finished and recorded
    client.post("/api/run/start", json={})
    wait_for(lambda: client.get("/api/rig").json()["busy"])
    assert client.post("/api/run/stop").json()["state"] == "stopping"
    wait_for(lambda: client.get("/api/station").json()["run"]["state"] == "idle", 120)
    done = client.get("/api/station").json()["run"]["done"]
    assert done >= 1
    assert client.get("/api/results").json()["total"] == before + 2 + done
    # the next part id typed at the station goes to the next part only
    client.post("/api/run/next-part-id", json={"part_id": "LABEL-77"})
    assert client.get("/api/station").json()["next_part_id"] == "LABEL-77"
    first = client.post("/api/inspect", json={}).json()
    second = client.post("/api/inspect", json={}).json()
    assert first["part_id"] == "LABEL-77" and second["part_id"] != "LABEL-77"
    counters = client.post("/api/counters/reset").json()
    assert counters["total"] == 0 and counters["yield_pct"] is None
    actions = [e["action"] for e in AuditLog(data).tail(200)]
    assert {"run.start", "run.stop", "run.next_part_id", "counters.reset"} <= set(actions)


def _read_events(url: str, n: int, out: list, ready: threading.Event, headers=None) -> None:
    import httpx2 as httpx

    with (
        httpx.Client(timeout=120) as http,
        http.stream("GET", url, params={"max_events": n}, headers=headers or {}) as response,
    ):
        ready.set()
        kind = None
        for line in response.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: "):
                out.append((kind, json.loads(line[6:]), time.time()))
            elif line.startswith("id: "):
                out.append(("id", int(line[4:]), time.time()))


def test_event_stream_pushes_each_verdict(tmp_path):
    import httpx2 as httpx

    with live_server(station_config(tmp_path / "station")) as (base, _app):
        got: list = []
        ready = threading.Event()
        reader = threading.Thread(
            target=_read_events, args=(f"{base}/api/events", 1, got, ready), daemon=True
        )
        reader.start()
        assert ready.wait(30)
        time.sleep(0.2)  # the subscription is registered once the response has started
        part = httpx.post(f"{base}/api/inspect", json={}, timeout=120).json()
        reader.join(60)
        events = [(k, d) for k, d, _t in got if k != "id"]
        assert [k for k, _ in events] == ["verdict"]
        data = events[0][1]
        assert data["id"] == part["id"] and data["verdict"] == part["verdict"]
        assert data["published"] - data["verdict_at"] < 0.3  # pictures + record, then pushed
        arrival = next(t for k, _d, t in got if k == "verdict")
        assert arrival - data["published"] < 0.3
        # a reader that reconnects after event 0 gets the kept events it missed
        again: list = []
        ready2 = threading.Event()
        _read_events(f"{base}/api/events", 1, again, ready2, headers={"last-event-id": "0"})
        assert [d["id"] for k, d, _ in again if k == "verdict"] == [part["id"]]


def test_live_frame_is_the_simulated_cameras_frame(station):
    from lumiform.acquire import SimulatedScene

    _app, client, _data = station
    scene = SimulatedScene("pyramid-50", rig=SMALL_RIG, seed=0)
    truth = scene.stack("part")  # what the live rig's camera sees, segment by segment
    for segment in range(4):
        frame = client.get("/api/live/frame", params={"segment": str(segment)}).json()
        assert frame["segment"] == str(segment) and frame["simulated"]
        assert (frame["width_px"], frame["height_px"]) == (200, 200)
        assert frame["feedback"]["max_level"] == float(truth[segment].max())
        assert frame["feedback"]["mean_level"] == pytest.approx(float(truth[segment].mean()))
        assert sum(frame["histogram"]["counts"]) == truth[segment].size
        picture = _png(base64.b64decode(frame["image"].split(",", 1)[1]))
        expected = np.round(truth[segment].astype(float) * 255 / 4095).clip(0, 255)
        np.testing.assert_array_equal(picture[..., 1], expected.astype(np.uint8))
    tiled = client.get("/api/live/frame", params={"segment": "all"}).json()
    assert (tiled["width_px"], tiled["height_px"]) == (400, 100)  # 800 x 200, halved to <= 640
    r = client.post("/api/live/settings", json={"exposure_us": 5000, "gain_db": 3})
    assert r.status_code == 200 and r.json() == {"exposure_us": 5000.0, "gain_db": 3.0}
    assert client.get("/api/live/frame").json()["camera"]["exposure_us"] == 5000.0
    r = client.post("/api/live/settings", json={"exposure_us": 5})
    assert r.status_code == 400 and "exposure_us" in r.json()["detail"]
    assert client.get("/api/live/frame", params={"segment": "7"}).status_code == 422


@pytest.mark.slow
@pytest.mark.realdata
def test_camera_calibration_from_uploaded_photos(station, shared_data):
    from lumiform import calibrate
    from lumiform import io as lio

    _app, client, data = station
    folder = shared_data("calib/opencv_stereo_9x6_left")
    photos = sorted(folder.glob("left*.jpg"))
    files = [("files", (p.name, p.read_bytes(), "image/jpeg")) for p in photos]
    r = client.post("/api/calibrate/camera", files=files, data={"board": "9x6", "square_mm": "25"})
    assert r.status_code == 200, r.text
    report = r.json()
    truth = calibrate.calibrate_camera_from_images(
        [lio.read_image(p) for p in photos],
        board=calibrate.Chessboard.parse("9x6", square_mm=25),
        names=[p.name for p in photos],
        aspect_ratio=1.0,
    )
    assert report["rms_px"] == pytest.approx(truth.rms_px, rel=1e-9)
    assert report["intrinsics"]["fx"] == pytest.approx(truth.intrinsics.fx, rel=1e-9)
    assert [v["name"] for v in report["views"]] == [p.name for p in photos]
    assert {v["name"] for v in report["views"] if not v["used"]} == set(truth.views_rejected)
    written = lio.read_camera_calibration(data / report["file"])
    assert written.intrinsics == truth.intrinsics
    assert report["residual_plot"].startswith("data:image/png;base64,")
    entry = AuditLog(data).tail(5)[-1]
    assert entry["action"] == "calibrate.camera" and entry["target"] == report["file"]
    r = client.post("/api/calibrate/camera", files=files[:2], data={"board": "9x6"})
    assert r.status_code == 400 and "3" in r.json()["detail"]


@pytest.mark.slow
def test_cli_serve_prints_tokens_once_and_asks_for_them(tmp_path):
    import httpx2 as httpx

    data = tmp_path / "station"
    sock = free_socket()
    port = sock.getsockname()[1]
    sock.close()
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    command = [
        sys.executable,
        "-m",
        "lumiform.cli",
        "serve",
        "--host",
        "0.0.0.0",
        "--port",
        str(port),
        "--data",
        str(data),
    ]
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    try:
        lines = [proc.stdout.readline() for _ in range(3)]
        tokens = dict(re.findall(r"^  (operator|engineer) +\(.*?\): (\S+)$", "".join(lines), re.M))
        assert set(tokens) == {"operator", "engineer"}, lines
        url = f"http://127.0.0.1:{port}"
        wait_for(lambda: _answers(url), 60)
        assert httpx.get(f"{url}/api/session").status_code == 401
        me = httpx.get(
            f"{url}/api/session", headers={"authorization": f"Bearer {tokens['operator']}"}
        )
        assert me.status_code == 200 and me.json()["role"] == "operator"
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    stored = (data / ".lumiform-auth.json").read_text()
    assert tokens["operator"] not in stored and tokens["engineer"] not in stored
    # --new-tokens applies beyond 127.0.0.1 only
    local = [sys.executable, "-m", "lumiform.cli", "serve", "--new-tokens", "--data", str(data)]
    again = subprocess.run(local, capture_output=True, text=True, env=env, timeout=120)
    assert again.returncode == 2 and "--new-tokens" in again.stderr


def _answers(url: str) -> bool:
    import httpx2 as httpx

    try:
        httpx.get(f"{url}/api/session", timeout=2)
    except httpx.HTTPError:
        return False
    return True


def test_teach_draft_preview_and_new_version(station):
    _app, client, data = station
    for part in ("pyramid-50", "pyramid-50-low"):  # its own parts: xdist may run it alone
        assert client.post("/api/inspect", json={"part": part}).status_code == 200
    kept = client.get("/api/teach/parts").json()
    assert kept and all(k["pictures"] for k in kept)
    assert all((data / "maps").glob("*.tiff"))
    base = client.get("/api/teach/recipe").json()
    draft = {
        "measurements": [
            {
                "name": "apex flatness",
                "tool": "flatness",
                "max": 30.0,
                "shape": {"kind": "polygon", "points_mm": [[-5, -5], [5, -5], [0, 5]]},
            },
            {
                "name": "across",
                "tool": "profile_height",
                "nominal": 25.0,
                "tol": 2.0,
                "shape": {"kind": "line", "points_mm": [[-35, 0], [35, 0]]},
            },
        ],
        "limits": [{"name": "height", "nominal": 25.0, "tol": 0.2}],
        "remove": ["width"],
    }
    r = client.post("/api/teach/preview", json={"draft": draft, "limit": 3})
    assert r.status_code == 200, r.text
    preview = r.json()
    assert preview["recipe_hash"] != base["hash"] and "polygon_mm" in preview["recipe_text"]
    assert len(preview["parts"]) == min(3, len(kept))
    for row in preview["parts"]:
        # truth: the pyramid's apex is 25 mm above its base along the line through it (the
        # 12.5 mm pyramid: half); the tighter height limit fails the test grid's biased height
        assert row["error"] is None, row["error"]
        expected = 12.5 if row["measurements"]["height"] < 20 else 25.0
        assert abs(row["measurements"]["across"] - expected) < 1.0
        assert "width" not in row["measurements"]
    # nothing was saved by the preview
    assert client.get("/api/teach/recipe").json()["hash"] == base["hash"]
    bad = {**draft, "measurements": [{**draft["measurements"][0], "tool": "height"}]}
    r = client.post("/api/teach/preview", json={"draft": bad})
    assert r.status_code == 400 and "a polygon measures with" in r.json()["detail"]
    r = client.post("/api/recipes", json={"remove": ["no such"]})
    assert r.status_code == 400 and "no measurement or rule 'no such'" in r.json()["detail"]
    # saved: a new version, the old one archived by its hash, used by the next part
    saved = client.post("/api/recipes", json=draft).json()
    assert saved["previous_hash"] == base["hash"] and saved["hash"] == preview["recipe_hash"]
    versions = list((data / "recipes" / ".versions").rglob("*.toml"))
    assert {v.stem for v in versions} >= {base["hash"][7:23], saved["hash"][7:23]}
    old = next(v for v in versions if v.stem == base["hash"][7:23])
    assert "width" in old.read_text()  # the old version is kept as it was
    part = client.post("/api/inspect", json={}).json()
    assert part["recipe_hash"] == saved["hash"] and "across" in part["measurements"]
    entry = [e for e in AuditLog(data).tail(20) if e["action"] == "recipe.save"][-1]
    assert entry["details"] == {"hash": saved["hash"], "previous_hash": base["hash"]}
