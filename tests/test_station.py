"""The station (issue 14): rig-file calibrations, teach, recipes, the run loop, repeatability.

Everything runs on the simulated photometric-stereo station at a quarter of
the seed camera's resolution (324 × 242 px of 0.3 mm over the same 97 × 72 mm
field) so the whole file takes seconds; truth comes from the simulator (its
pixel size, its ring's four directions, the defects it put on each part).
"""

from __future__ import annotations

import datetime as dt
import shutil
import sqlite3
import threading
from pathlib import Path

import numpy as np
import pytest

from lumiform.acquire import capture_from_rig_file, load_rig, parse_rig
from lumiform.cli import main
from lumiform.errors import CalibrationError, InputError
from lumiform.io import read_scan
from lumiform.pipeline import reconstruct_ps
from lumiform.sim import RingLight
from lumiform.station import (
    Station,
    check_calibrations,
    check_recipe,
    draw_recipe,
    recipe_versions,
    rig_status,
    studies_in,
    teach_from_rig,
    update_calibration,
    write_rig_template,
)
from lumiform.station.calibrations import calibrate_lights, calibrate_reference_plane
from lumiform.station.recipes import load_recipe_version
from lumiform.store import SQLiteStore

SMALL = {"width_px": 324, "height_px": 242, "pixel_size_mm": 0.3}


@pytest.fixture(scope="module")
def station(tmp_path_factory) -> dict[str, Path]:
    """A calibrated small simulated station and a recipe taught from 5 good parts."""
    d = tmp_path_factory.mktemp("station")
    rig = write_rig_template(d / "rig.toml", **SMALL)
    calibrate_lights(rig)
    calibrate_reference_plane(rig, board="9x6", square_mm=5.0, known_height_mm=25.0)
    recipe = d / "part.toml"
    taught = teach_from_rig(rig, recipe, count=5)
    return {"dir": d, "rig": rig, "recipe": recipe, "taught": taught}


def _copy(station, tmp_path) -> tuple[Path, Path]:
    for p in station["dir"].iterdir():
        if p.is_file():
            shutil.copy(p, tmp_path / p.name)
    return tmp_path / "rig.toml", tmp_path / "part.toml"


# ------------------------------------------------------------------ calibrations


def test_calibrations_measure_the_simulators_truth(station):
    cfg = load_rig(station["rig"])
    truth = RingLight().distant_directions()
    dirs = np.asarray(cfg.calibration.lights.directions)
    angles = np.degrees(np.arccos(np.clip(np.sum(dirs * truth, axis=1), -1, 1)))
    assert angles.max() < 0.5  # chrome sphere at 0.3 mm/px: highlight within a pixel
    dx, dy = cfg.calibration.reference_plane.pixel_size_mm
    assert dx == pytest.approx(0.3, rel=2e-3) and dy == pytest.approx(0.3, rel=2e-3)
    assert cfg.calibration.reference_plane.z_scale == pytest.approx(1.0, abs=0.03)
    status = rig_status(cfg)
    assert status.ready and not status.problems


def test_update_keeps_comments_and_history_and_refuses_bad_values(tmp_path):
    rig = write_rig_template(tmp_path / "rig.toml", **SMALL)
    h1 = update_calibration(rig, "reference_plane", {"pixel_size_mm": [0.3, 0.3]})
    h2 = update_calibration(rig, "reference_plane", {"pixel_size_mm": [0.31, 0.3]})
    text = rig.read_text()
    assert "# lights come from [calibration.lights]" in text  # the user's comments stay
    cfg = load_rig(rig)
    assert h1 != h2 and cfg.calibration.reference_plane.pixel_size_mm == (0.31, 0.3)
    assert len(cfg.history) == 1 and cfg.history[0].values["pixel_size_mm"] == [0.3, 0.3]
    with pytest.raises(InputError, match=r"calibration\.lights\.directions.*calibrate lights"):
        update_calibration(rig, "lights", {"directions": [[0, 0, 2]] * 4})
    assert rig.read_text() == text  # nothing written


def test_rig_show_names_the_tables(tmp_path, capsys):
    rig = write_rig_template(tmp_path / "rig.toml", **SMALL)
    update_calibration(rig, "reference_plane", {"pixel_size_mm": [0.3, 0.3]})
    update_calibration(rig, "reference_plane", {"pixel_size_mm": [0.31, 0.3]})
    assert main(["rig", "show", str(rig)]) == 2  # the lights are missing
    out = capsys.readouterr().out
    assert "1 earlier calibration(s) in [[history]]" in out  # not eaten as markup


def test_bad_calibration_table_names_line_and_key():
    text = (
        "[calibration.reference_plane]\n"
        'date = 2026-12-21T08:00:00Z\nsoftware = "x"\npixel_size_mm = [0.1, -0.1]\n'
    )
    with pytest.raises(
        InputError,
        match=r"r\.toml, line \d: `calibration\.reference_plane\.pixel_size_mm\[1\]` must",
    ):
        parse_rig(text, source="r.toml")
    with pytest.raises(InputError, match="max_calibration_age_days"):
        parse_rig("[rig]\nmax_calibration_age_days = 0\n")


def test_missing_and_stale_calibrations(tmp_path, station):
    bare = write_rig_template(tmp_path / "bare.toml", **SMALL)
    status = rig_status(bare)
    assert [c.problem for c in status.calibrations] == ["missing", "missing"]
    with pytest.raises(InputError, match=r"no reference_plane calibration.*calibrate reference-"):
        check_calibrations(status)
    later = dt.datetime.now(dt.UTC) + dt.timedelta(days=45)
    stale = rig_status(station["rig"], now=later)
    assert {c.problem for c in stale.calibrations} == {"stale"}
    assert len(check_calibrations(stale)) == 2  # a warning each
    with pytest.raises(InputError, match="stale calibration"):
        check_calibrations(stale, strict=True)
    assert main(["rig", "show", str(bare)]) == 2


def test_capture_copies_calibrations_and_reconstruct_uses_them(tmp_path, station):
    scan = read_scan(capture_from_rig_file(station["rig"], tmp_path / "scan").path)
    hashes = {c.kind: c.sha256 for c in rig_status(station["rig"]).calibrations}
    stored = scan.meta["rig_calibration"]
    assert {k: v["sha256"] for k, v in stored.items()} == hashes
    assert scan.meta["camera"]["pixel_size_mm"] == stored["reference_plane"]["pixel_size_mm"]
    rec = reconstruct_ps(scan)
    assert rec.light_source == "rig_calibration.lights"
    assert rec.heightmap.meta["calibration"]["hashes"] == hashes
    assert "overrides" not in rec.heightmap.meta
    top = float(np.nanmax(rec.heightmap.z_mm))
    assert top == pytest.approx(25.0, abs=0.3)  # the pyramid's apex, Z-scaled
    forced = reconstruct_ps(scan, pixel_size_mm=(0.3, 0.3))
    assert forced.heightmap.meta["overrides"] == {"pixel_size_mm": [0.3, 0.3]}


def test_a_scan_without_calibration_names_the_command(tmp_path):
    rig = write_rig_template(tmp_path / "rig.toml", **SMALL)
    scan = read_scan(capture_from_rig_file(rig, tmp_path / "scan").path)
    with pytest.raises(CalibrationError, match=r"lumiform calibrate lights --rig .*rig\.toml"):
        reconstruct_ps(scan)


# ------------------------------------------------------------------ teach and recipes


def test_teach_proposes_from_the_good_parts(station):
    taught = station["taught"]
    rows = {p.name: p for p in taught.proposals}
    assert set(rows) == {"width", "length", "height", "volume", "Sq (part)"}
    assert rows["height"].mean == pytest.approx(25.0, abs=0.3)
    assert rows["width"].mean == pytest.approx(50.0, abs=1.0)
    for p in taught.proposals:
        assert p.n == 5 and p.tolerance >= 6 * p.sigma
    check = check_recipe(station["recipe"], rig=station["rig"])
    assert check.ok, check.errors
    assert "model present and matching its hash" in check.checked


def test_recipe_check_catches_a_replaced_model_and_another_rig(tmp_path, station):
    rig, recipe = _copy(station, tmp_path)
    other = tmp_path / "ring.toml"
    other.write_text('[rig]\nmodality = "color_ring"\n')
    res = check_recipe(recipe, rig=other)
    assert not res.ok and "modality 'photometric_stereo'" in res.errors[0]
    with pytest.raises(InputError, match="does not fit the rig"):
        Station(rig=other, recipe=recipe, store=str(tmp_path / "r.db"))
    model = next(tmp_path.glob("part.golden-*.npz"))
    model.write_bytes(model.read_bytes() + b"\0")
    res = check_recipe(recipe)
    assert not res.ok and "does not match its hash" in res.errors[0]
    with pytest.raises(InputError, match=r"does not match its hash.*lumiform teach"):
        Station(rig=rig, recipe=recipe, store=str(tmp_path / "r.db"))
    assert main(["recipe", "check", str(recipe)]) == 2
    assert not (tmp_path / "r.db").exists()  # refused before the store was opened


def test_recipe_versions_are_kept(tmp_path, station):
    rig, recipe = _copy(station, tmp_path)
    first = teach_from_rig(rig, recipe, count=3, seed=5)
    second = teach_from_rig(rig, recipe, count=3, seed=6)
    assert second.previous_hash == first.recipe_hash != second.recipe_hash
    hashes = [v.recipe_hash for v in recipe_versions(recipe)]
    assert first.recipe_hash in hashes and second.recipe_hash in hashes
    old = load_recipe_version(recipe, first.recipe_hash[:20])
    assert old.content_hash == first.recipe_hash
    assert (tmp_path / first.model_path.name).is_file()  # the old model is not overwritten


def test_draw_recipe(tmp_path, station):
    out = draw_recipe(station["recipe"], tmp_path / "regions.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------ the run loop


@pytest.mark.slow
def test_run_finds_the_defective_parts_and_records_them(tmp_path, station):
    store = tmp_path / "results.db"
    with Station(
        rig=station["rig"],
        recipe=station["recipe"],
        store=str(store),
        out=tmp_path / "run",
        operator="ana",
        report_in_process=True,
    ) as st:
        summary = st.run(6)
    assert not summary.interrupted and len(summary.parts) == 6
    for part in summary.parts:  # the simulator's truth: every 3rd part has defects
        assert part.verdict == ("PASS" if part.truth["good"] else "FAIL"), part.line()
        if part.verdict == "FAIL":
            assert any(r.startswith("defects:") for r in part.reasons)
            assert Path(part.report).is_file()
    assert summary.count("FAIL") == 2
    hashes = {c.kind: c.sha256 for c in rig_status(station["rig"]).calibrations}
    with SQLiteStore(store, readonly=True) as db:
        rows = db.query()
    assert [r.part_id for r in rows] == [p.part_id for p in summary.parts]
    row = rows[2]
    assert row.serial == "SN000003" and row.operator == "ana" and row.run_kind == "production"
    assert row.calibration_hashes == hashes and row.recipe_hash == summary.recipe_hash
    assert row.software_version.startswith("lumiform ") and row.host and row.run_id
    assert set(row.timing) == {"capture_s", "reconstruct_s", "inspect_s"}


def test_stop_between_parts(tmp_path, station):
    stop = threading.Event()
    with Station(
        rig=station["rig"], recipe=station["recipe"], store=str(tmp_path / "r.db"), report="none"
    ) as st:
        summary = st.run(5, on_part=lambda rec: stop.set(), stop=stop)
        assert st._db.count() == 1
    assert summary.interrupted and len(summary.parts) == 1


def test_repeatability_study(tmp_path, station):
    store = tmp_path / "r.db"
    with Station(
        rig=station["rig"], recipe=station["recipe"], store=str(store), report="none"
    ) as st:
        study = st.repeat(4, part_id="P1")
    rows = {r.name: r for r in study.rows}
    assert study.repeats == 4 and rows["height"].n == 4
    h = rows["height"]
    assert h.percent_of_tolerance == pytest.approx(600 * h.sigma / h.tolerance)
    with SQLiteStore(store, readonly=True) as db:
        again = studies_in(db.query())
    assert len(again) == 1 and again[0].rows[2].sigma == pytest.approx(h.sigma)


# ------------------------------------------------------------------ store migration, CLI


def test_schema_1_store_is_migrated(tmp_path, station):
    path = tmp_path / "old.db"
    conn = sqlite3.connect(path)
    conn.executescript(
        "CREATE TABLE inspections (id INTEGER PRIMARY KEY AUTOINCREMENT, time TEXT NOT NULL, "
        "part_id TEXT NOT NULL, recipe_name TEXT NOT NULL, recipe_hash TEXT NOT NULL, verdict "
        "TEXT NOT NULL, result TEXT NOT NULL, scan_path TEXT, report_path TEXT);"
        "PRAGMA application_id = 1279677011; PRAGMA user_version = 1;"
    )
    conn.close()
    with SQLiteStore(path, readonly=True) as db:  # read-only: read as schema 1, not changed
        assert db.query() == []
    with SQLiteStore(path) as db:
        assert db.count() == 0
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 2
    columns = [r[1] for r in conn.execute("PRAGMA table_info(inspections)")]
    conn.close()
    assert "serial" in columns and "run_kind" in columns


def test_inspect_prints_the_fail_reasons(tmp_path, station, capsys):
    rig, recipe = _copy(station, tmp_path)
    text = recipe.read_text()
    recipe.write_text(text.replace("nominal = 2", "nominal = 3", 1))  # the height: 35 mm
    scan = capture_from_rig_file(rig, tmp_path / "scan").path
    code = main(["inspect", str(scan), "--recipe", str(recipe), "--no-store"])
    out = capsys.readouterr().out
    assert code == 1 and "FAIL" in out and "height:" in out


@pytest.mark.slow
def test_the_example_recipe_passes_its_own_part(tmp_path):
    from lumiform.io import write_scan
    from lumiform.pipeline import inspect_source
    from lumiform.sim import simulate_ps_scan
    from lumiform.store import read_recipe

    recipe = read_recipe(Path(__file__).parents[1] / "examples" / "pyramid-50.toml")
    scan = write_scan(simulate_ps_scan("pyramid-50", seed=0), tmp_path / "scan")
    result, _hm, _scan = inspect_source(scan, recipe)
    assert result.verdict == "PASS", result.reasons
    assert result.measurements["height"] == pytest.approx(25.0, abs=0.05)


@pytest.mark.slow
def test_structured_light_rig_calibration_feeds_reconstruction(tmp_path):
    """The seed's L, t, d model is fitted on the simulated SL rig and used by `reconstruct sl`."""
    from lumiform.pipeline.sl import reconstruct_sl

    rig = tmp_path / "sl.toml"
    rig.write_text('[rig]\nname = "sl"\nmodality = "structured_light"\n')
    scan = read_scan(capture_from_rig_file(rig, tmp_path / "raw").path)
    with pytest.raises(CalibrationError, match="calibrate reference-plane --rig"):
        reconstruct_sl(scan)
    calibrate_reference_plane(rig, board="9x6", square_mm=5.0)
    cfg = load_rig(rig)
    assert cfg.calibration.sl_reference.L_mm == pytest.approx(1218.0, rel=0.03)
    scan = read_scan(capture_from_rig_file(rig, tmp_path / "scan").path)
    rec = reconstruct_sl(scan)
    assert rec.heightmap.meta["calibration"]["model_from"] == "rig_calibration.sl_reference"
    top = float(np.nanmax(rec.height_camera_mm))
    assert top == pytest.approx(10.0, abs=0.6)  # pyramid-20 is 10 mm high


@pytest.mark.slow
def test_ctrl_c_finishes_the_part_and_stops(tmp_path, station):
    """SIGINT during `lumiform run`: the part in progress is finished and recorded, exit 2."""
    import os
    import signal
    import subprocess
    import sys
    import time

    store = tmp_path / "r.db"
    cmd = [sys.executable, "-m", "lumiform.cli", "run", "--rig", str(station["rig"])]
    cmd += ["--recipe", str(station["recipe"]), "--count", "40", "--report", "none"]
    cmd += ["--store", str(store)]
    env = {**os.environ, "COLUMNS": "200"}
    pipe = subprocess.PIPE
    proc = subprocess.Popen(cmd, stdout=pipe, stderr=pipe, text=True, env=env)
    assert proc.stdout is not None
    lines = []
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if "SN000002" in line:
            break
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    printed = [ln for ln in lines + out.splitlines() if "SN0000" in ln]
    assert proc.returncode == 2, err
    assert "stopped after" in err and "recorded whole" in err
    with SQLiteStore(store, readonly=True) as db:
        assert db.count() == len(printed) < 40


def test_procam_calibration_goes_into_the_rig_file(tmp_path):
    from lumiform.calibrate.procam import calibrate_procam_from_corners
    from lumiform.station.calibrations import calibrate_procam_into_rig
    from test_procam import BOARD, _exact_corners

    cams, prjs = _exact_corners()
    cal = calibrate_procam_from_corners(
        cams, prjs, board=BOARD, camera_size_px=(640, 480), projector_size_px=(256, 192)
    )
    rig = tmp_path / "sl.toml"
    rig.write_text('[rig]\nmodality = "structured_light"\n')
    outcome = calibrate_procam_into_rig(rig, cal, source="captures/")
    section = load_rig(rig).calibration.procam
    assert section.camera.fx_px == pytest.approx(cal.camera.fx)
    assert section.translation_mm == pytest.approx(cal.translation_mm)
    assert section.views == len(cal.views) and outcome.sha256.startswith("sha256:")
