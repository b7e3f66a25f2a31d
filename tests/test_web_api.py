"""The station server's HTTP API against truth: the simulated line, analytic parts, OpenCV photos.

* parts inspected through the API are the simulated line's parts under the
  camera: the good ones PASS at the pyramid's true size, the defective one
  (every third) FAILs for its defects, each recorded with its traceability
  (serial, operator, calibration hashes), its pictures (the camera's grid and
  field in mm, the defects outlined) and, for the NG part, its report;
* results of analytic pyramids of known heights come back through the filters,
  pages, CSV, trend and capability as computed here independently (numpy);
* the run loop inspects exactly `count` parts and stops after the current one;
* the event stream delivers each verdict (a real server, a real HTTP stream);
* the live view's frame is the simulated camera's frame under that segment;
* camera calibration from OpenCV's own chessboard photos gives the result of
  :func:`lumiform.calibrate.calibrate_camera_from_images` on the same files
  (itself tested against OpenCV's published calibration), written with its
  per-view residuals into the rig file; the light calibration from the
  chrome sphere finds the simulated ring's directions and replaces the
  previous one (kept in the history), and the next part carries its hash;
* teaching from stored good parts makes a golden model and a new recipe
  version the next part uses; drafts with drawn regions are previewed and
  saved as new versions (the old ones kept by hash);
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

from lumiform.acquire import load_rig, open_rig
from lumiform.inspect import inspect_heightmap, parse_recipe
from lumiform.sim import RingLight, render_truth
from lumiform.station.web import create_app
from lumiform.station.web.audit import AuditLog
from lumiform.store import open_store
from lumiform.types import HeightMap
from web_support import (
    SMALL,
    TEST_RECIPE,
    browser_client,
    copy_station,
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
    config = station_config(data)
    app = create_app(config)
    client = browser_client(app)
    yield app, client, data, config
    client.close()
    app.state.station.close()


def _three_parts(client) -> list[dict]:
    """The next three parts of the line: the third of every three is defective."""
    parts = [client.post("/api/inspect", json={}) for _ in range(3)]
    assert all(p.status_code == 200 for p in parts), [p.text for p in parts]
    return [p.json() for p in parts]


def test_parts_through_the_api_are_the_lines_parts(tmp_path):
    config = station_config(tmp_path / "station")
    app = create_app(config)
    data = config.data_dir
    with browser_client(app) as client:
        first = client.post("/api/inspect", json={"part_id": "LABEL-1"}).json()
        good, bad = client.post("/api/inspect", json={}).json(), None
        bad = client.post("/api/inspect", json={}).json()
        # truth: the simulator's parts SN000001, SN000002 are good, SN000003 carries defects
        assert first["part_id"] == "LABEL-1" and first["serial"] == "SN000001"
        assert good["part_id"] == good["serial"] == "SN000002"
        for part in (first, good):
            assert part["truth"]["good"] and part["verdict"] == "PASS" and part["ok"]
            assert part["reasons"] == []
            # the seed pyramid is 50 x 50 x 25 mm; 0.3 mm pixels: within a pixel, 0.5 mm
            assert abs(part["measurements"]["height"] - 25.0) < 0.5
            assert abs(part["measurements"]["width"] - 50.0) < 0.6
        assert not bad["truth"]["good"] and bad["truth"]["defects"]
        assert bad["verdict"] == "FAIL" and not bad["ok"]
        assert bad["reasons"][0].startswith("defects: ") and "beyond the rule" in bad["reasons"][0]
        assert set(bad["timings"]) >= {
            "capture_s",
            "reconstruct_s",
            "inspect_s",
            "store_s",
            "cycle_s",
        }
        assert bad["published"] >= bad["verdict_at"]
        # the record: the station's traceability
        with open_store(data / "lumiform-results.db") as store:
            row = store.get(bad["id"])
        recipe = app.state.station.recipe
        assert row.verdict == "FAIL" and row.recipe_hash == recipe.content_hash
        assert row.serial == "SN000003" and row.operator == "engineer:local"
        assert set(row.calibration_hashes) == {"lights", "reference_plane"}
        assert row.run_kind == "production" and row.software_version
        # pictures: the camera's grid, its field in mm, the defects outlined
        height = _png(client.get(bad["pictures"]["height"]).content)
        assert height.shape == (SMALL["height_px"], SMALL["width_px"], 3)
        overlay = client.get(bad["pictures"]["overlay"]).json()
        # the calibrated pixel size (chessboard on the base plane: 0.3 mm within 0.2 %)
        dx, dy = load_rig(config.rig_file).calibration.reference_plane.pixel_size_mm
        assert dx == pytest.approx(0.3, rel=2e-3) and dy == pytest.approx(0.3, rel=2e-3)
        w_mm, h_mm = 324 * dx, 242 * dy
        assert overlay["extent_mm"] == pytest.approx([-w_mm / 2, w_mm / 2, -h_mm / 2, h_mm / 2])
        counted = [d for d in overlay["defects"] if d["counted"]]
        assert counted, overlay["defects"]
        x, y = (
            float(v)
            for v in re.search(r"at \((-?[\d.]+), (-?[\d.]+)\) mm", bad["reasons"][0]).groups()
        )
        assert any(
            d["bbox_mm"][0] - 0.5 <= x <= d["bbox_mm"][2] + 0.5
            and d["bbox_mm"][1] - 0.5 <= y <= d["bbox_mm"][3] + 0.5
            for d in counted
        )
        assert {r["kind"] for r in overlay["regions"]} >= {"measurement", "defect_rule"}
        assert _png(client.get(bad["pictures"]["deviation"]).content).shape == height.shape
        # the NG part's report is written off the critical path (report="fail": only NG parts)
        assert first["report"] is None and bad["report"] == f"/results/{bad['id']}/report"
        wait_for(lambda: not app.state.station.report_pending(bad["id"]), 120)
        report = client.get(f"/results/{bad['id']}/report", headers={"accept": "text/html"})
        assert report.status_code == 200 and 'id="lf-plotly-gz"' not in report.text
        assert re.search(
            r'<script src="/static/plotly-gl3d\.min\.js\?v=[0-9a-f]{12}"></script>', report.text
        )
        assert "script-src 'self'" in report.headers["content-security-policy"]
        on_disk = Path(row.report_path).read_text()
        assert 'id="lf-plotly-gz"' in on_disk and len(on_disk) > len(report.text) + 700_000
        page = client.get(f"/results/{bad['id']}", headers={"accept": "text/html"})
        assert page.status_code == 200 and "beyond the rule" in page.text
        actions = [e["action"] for e in AuditLog(data).tail(50)]
        assert actions.count("part.inspect") == 3
        # bad input: a control character in a part id; a field the API does not have
        r = client.post("/api/inspect", json={"part_id": "A\x07B"})
        assert r.status_code == 400 and "printable" in r.json()["detail"]
        assert client.post("/api/inspect", json={"part": "teapot"}).status_code == 422
    app.state.station.close()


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
    assert not any(v["current"] for v in versions)  # the station's own recipe judged none
    # one part's page and its JSON
    detail = client.get(f"/api/results/{fails['items'][0]['id']}").json()
    assert detail["verdict"] == "FAIL" and detail["result"]["format"] == "lumiform.inspection/1"
    assert client.get("/api/results/999999").status_code == 404


def test_run_loop_counts_and_stops_after_the_current_part(station):
    _app, client, data, _config = station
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
    assert first["part_id"] == "LABEL-77" and second["part_id"] == second["serial"]
    # every part of one run carries its run id
    with open_store(data / "lumiform-results.db") as store:
        rows = store.query(newest_first=False)
    run_ids = [r.run_id for r in rows if r.run_id]
    assert len(set(run_ids)) == 2 and len(run_ids) == 2 + done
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
        # record + pictures, then pushed (benchmarks/station_web.py measures it: a bound here)
        assert 0 < data["published"] - data["verdict_at"] < 1.0
        arrival = next(t for k, _d, t in got if k == "verdict")
        assert arrival - data["published"] < 1.0
        # a reader that reconnects after event 0 gets the kept events it missed
        again: list = []
        ready2 = threading.Event()
        _read_events(f"{base}/api/events", 1, again, ready2, headers={"last-event-id": "0"})
        assert [d["id"] for k, d, _ in again if k == "verdict"] == [part["id"]]


def test_live_frame_is_the_simulated_cameras_frame(station):
    _app, client, _data, config = station
    # truth: the frames the rig file's simulated camera renders, opened independently
    truth = open_rig(load_rig(config.rig_file)).camera.scene.stack("part")
    for segment in range(4):
        frame = client.get("/api/live/frame", params={"segment": str(segment)}).json()
        assert frame["segment"] == str(segment) and frame["simulated"]
        assert (frame["width_px"], frame["height_px"]) == (324, 242)
        assert frame["feedback"]["max_level"] == float(truth[segment].max())
        assert frame["feedback"]["mean_level"] == pytest.approx(float(truth[segment].mean()))
        assert sum(frame["histogram"]["counts"]) == truth[segment].size
        picture = _png(base64.b64decode(frame["image"].split(",", 1)[1]))
        expected = np.round(truth[segment].astype(float) * 255 / 4095).clip(0, 255)
        saturated = truth[segment] >= 4095  # drawn red
        np.testing.assert_array_equal(picture[..., 1][~saturated], expected[~saturated])
    tiled = client.get("/api/live/frame", params={"segment": "all"}).json()
    assert (tiled["width_px"], tiled["height_px"]) == (432, 81)  # 1296 x 242 over 3: <= 640
    r = client.post("/api/live/settings", json={"exposure_us": 5000, "gain_db": 3})
    assert r.status_code == 200 and r.json() == {"exposure_us": 5000.0, "gain_db": 3.0}
    assert client.get("/api/live/frame").json()["camera"]["exposure_us"] == 5000.0
    r = client.post("/api/live/settings", json={"exposure_us": 5})
    assert r.status_code == 400 and "exposure_us" in r.json()["detail"]
    assert client.get("/api/live/frame", params={"segment": "7"}).status_code == 422


def test_light_calibration_into_the_rig_file(tmp_path):
    config = station_config(tmp_path / "station")
    app = create_app(config)
    with browser_client(app) as client:
        before = load_rig(config.rig_file).calibration.lights
        r = client.post("/api/calibrate/lights", json={})
        assert r.status_code == 200, r.text
        out = r.json()
        # truth: the simulated ring's four directions; the chrome sphere at 0.3 mm/px finds
        # each highlight within a pixel (test_station: < 0.5 degrees)
        truth = RingLight().distant_directions()
        dirs = np.asarray(out["directions"])
        angles = np.degrees(np.arccos(np.clip(np.sum(dirs * truth, axis=1), -1, 1)))
        assert angles.max() < 0.5
        cfg = load_rig(config.rig_file)
        assert out["replaced"] and out["kind"] == "lights"
        np.testing.assert_allclose(cfg.calibration.lights.directions, dirs)
        kept = [h for h in cfg.history if h.section == "lights"]  # the one replaced, kept
        assert len(kept) == 1
        np.testing.assert_allclose(kept[0].values["directions"], before.directions)
        part = client.post("/api/inspect", json={}).json()  # the station reopened with it
        with open_store(config.store_location) as store:
            row = store.get(part["id"])
        assert row.calibration_hashes["lights"] == out["sha256"]
        entry = AuditLog(config.data_dir).tail(5)[-2]
        assert (
            entry["action"] == "calibrate.lights" and entry["details"]["sha256"] == out["sha256"]
        )
        shown = client.get("/api/rig").json()["calibrations"]["calibrations"]
        assert next(c for c in shown if c["kind"] == "lights")["sha256"] == out["sha256"]
    app.state.station.close()


@pytest.mark.slow
@pytest.mark.realdata
def test_camera_calibration_from_uploaded_photos(tmp_path, shared_data):
    from lumiform import calibrate
    from lumiform import io as lio

    config = station_config(tmp_path / "station")
    app = create_app(config)
    client = browser_client(app)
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
    # written into the rig file with each view's residual; nothing before it: no history
    written = load_rig(config.rig_file).calibration.camera
    assert written.fx_px == pytest.approx(truth.intrinsics.fx, rel=1e-12)
    assert written.k1 == pytest.approx(truth.intrinsics.distortion.k1, rel=1e-12)
    assert written.view_names == [v.name for v in truth.views]
    np.testing.assert_allclose(written.view_rms_px, [v.rms_px for v in truth.views], rtol=1e-12)
    assert report["file"] == str(config.rig_file) and not report["replaced"]
    assert report["residual_plot"].startswith("data:image/png;base64,")
    entry = AuditLog(config.data_dir).tail(5)[-1]
    assert entry["action"] == "calibrate.camera" and entry["details"]["sha256"] == report["sha256"]
    r = client.post("/api/calibrate/camera", files=files[:2], data={"board": "9x6"})
    assert r.status_code == 400 and "3" in r.json()["detail"]
    client.close()
    app.state.station.close()


@pytest.mark.slow
def test_cli_serve_prints_tokens_once_and_asks_for_them(tmp_path):
    import httpx2 as httpx

    data = tmp_path / "station"
    rig, recipe = copy_station(tmp_path / "files")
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
        "--rig",
        str(rig),
        "--recipe",
        str(recipe),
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


def test_teach_draft_preview_new_versions_and_a_taught_model(tmp_path):
    config = station_config(tmp_path / "station")
    data = config.data_dir
    app = create_app(config)
    client = browser_client(app)
    parts = _three_parts(client)
    wait_for(lambda: len(list((data / "maps").glob("*.tiff"))) == 3)
    kept = client.get("/api/teach/parts").json()
    assert [k["id"] for k in kept] == [p["id"] for p in reversed(parts)]
    assert all(k["pictures"] for k in kept)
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
        "limits": [{"name": "height", "nominal": 25.2, "tol": 0.3}],
        "remove": ["width"],
    }
    r = client.post("/api/teach/preview", json={"draft": draft, "limit": 3})
    assert r.status_code == 200, r.text
    preview = r.json()
    assert preview["recipe_hash"] != base["hash"] and "polygon_mm" in preview["recipe_text"]
    assert len(preview["parts"]) == 3
    for row in preview["parts"]:
        # truth: the pyramid's apex is 25 mm above its base along the line through it (placed
        # within 0.5 mm of the centre; the defects are at most 0.4 mm deep)
        assert row["error"] is None, row["error"]
        assert abs(row["measurements"]["across"] - 25.0) < 1.0
        assert "width" not in row["measurements"]
    # nothing was saved by the preview
    assert client.get("/api/teach/recipe").json()["hash"] == base["hash"]
    bad = {**draft, "measurements": [{**draft["measurements"][0], "tool": "height"}]}
    r = client.post("/api/teach/preview", json={"draft": bad})
    assert r.status_code == 400 and "a polygon measures with" in r.json()["detail"]
    r = client.post("/api/recipes", json={"remove": ["no such"]})
    assert r.status_code == 400 and "no measurement or rule 'no such'" in r.json()["detail"]
    outside = {
        "measurements": [
            {
                **draft["measurements"][1],
                "name": "far",
                "shape": {"kind": "line", "points_mm": [[60, 0], [80, 0]]},
            }
        ]
    }
    r = client.post("/api/recipes", json=outside)  # the station's recipe check refuses it
    assert r.status_code == 400 and "far" in r.json()["detail"]
    assert client.get("/api/teach/recipe").json()["hash"] == base["hash"]
    # saved: a new version in the data folder, the old one archived by its hash, used next
    saved = client.post("/api/recipes", json=draft).json()
    assert saved["previous_hash"] == base["hash"] and saved["hash"] == preview["recipe_hash"]
    assert saved["file"] == "recipes/part.toml"
    archive = data / "recipes" / ".lumiform-versions" / "part"
    stems = {v.stem for v in archive.glob("*.toml")}
    assert stems == {base["hash"][7:23], saved["hash"][7:23]}
    assert "width" in (archive / f"{base['hash'][7:23]}.toml").read_text()  # kept as it was
    part = client.post("/api/inspect", json={}).json()
    assert part["recipe_hash"] == saved["hash"] and "across" in part["measurements"]
    entry = [e for e in AuditLog(data).tail(20) if e["action"] == "recipe.save"][-1]
    assert entry["details"] == {"hash": saved["hash"], "previous_hash": base["hash"]}
    # teach from stored good parts: a golden model and a starter recipe, the next version
    good = [p["id"] for p in parts if p["ok"]] + [part["id"]]
    assert client.post("/api/teach/model", json={"ids": good[:2]}).status_code == 422
    r = client.post("/api/teach/model", json={"ids": [*good, 999]})
    assert r.status_code == 400 and "999" in r.json()["detail"]
    r = client.post("/api/teach/model", json={"ids": good, "name": "taught in the browser"})
    assert r.status_code == 200, r.text
    taught = r.json()
    assert taught["previous_hash"] == saved["hash"] and taught["parts"] == good
    assert (data / taught["model"]).is_file() and taught["model"].startswith(
        "recipes/part.golden-"
    )
    proposals = {p["name"]: p for p in taught["proposals"]}
    # truth: the good parts are the 50 x 50 x 25 mm pyramid
    assert abs(proposals["height"]["mean"] - 25.0) < 0.5 and proposals["height"]["n"] == 3
    assert abs(proposals["width"]["mean"] - 50.0) < 0.6
    nxt = client.post("/api/inspect", json={}).json()
    assert (
        nxt["recipe_hash"] == taught["recipe_hash"]
        and nxt["recipe_name"] == "taught in the browser"
    )
    versions = client.get("/api/recipes").json()["archived"]
    assert {v["hash"] for v in versions} == {base["hash"], saved["hash"], taught["recipe_hash"]}
    assert [v["hash"] for v in versions if v["current"]] == [taught["recipe_hash"]]
    client.close()
    app.state.station.close()
