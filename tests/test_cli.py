"""The `lumiform` command: exit codes, outputs and one-line errors (no tracebacks)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lumiform import io as lio
from lumiform import store as lstore
from lumiform.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the installed program as a user would, in a subprocess."""
    env = {**os.environ, "COLUMNS": "120"}
    return subprocess.run(
        [sys.executable, "-m", "lumiform.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )


@pytest.fixture(scope="module")
def scan_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "scan"
    assert main(["simulate", "ps", "--part", "pyramid-20", "--out", str(out)]) == 0
    return out


def test_version():
    result = run_cli("--version")
    assert result.returncode == 0 and result.stdout.startswith("lumiform ")


def test_demo_writes_results(tmp_path):
    """The README's demo: results.json holds width/length/height with the seed's error %."""
    out = tmp_path / "demo"
    result = run_cli("demo", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "Width" in result.stdout and "Height" in result.stdout
    results = json.loads((out / "results.json").read_text())
    for name in ("width", "length", "height"):
        row = results["measurements"][name]
        assert set(row) == {"measured_mm", "true_mm", "error_pct"}
    assert results["measurements"]["width"]["true_mm"] == 50.0
    assert results["measurements"]["height"]["error_pct"] <= 1.0
    hm = lio.read_heightmap_tiff(out / "height.tiff")
    assert hm.pixel_size_mm == (0.1, 0.1) and np.nanmax(hm.z_mm) > 24.0
    for png in ("height.png", "normals.png", "albedo.png"):
        assert (out / png).stat().st_size > 0


def test_simulate_then_reconstruct(scan_dir, tmp_path, capsys):
    assert (scan_dir / "scan.toml").is_file()
    out = tmp_path / "rec"
    assert main(["reconstruct", "ps", str(scan_dir), "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["reconstruction"]["lights_from"] == "chrome_sphere"
    assert results["measurements"]["width"]["error_pct"] < 1.0
    assert "Width" in capsys.readouterr().out


def test_existing_output_is_refused_not_overwritten(scan_dir, tmp_path, capsys):
    out = tmp_path / "rec"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    assert main(["reconstruct", "ps", str(scan_dir), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "old"


def test_missing_scan_is_one_line_exit_2(tmp_path):
    result = run_cli("reconstruct", "ps", str(tmp_path / "nope"), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "error:" in result.stderr and "nope" in result.stderr


def test_half_written_scan_is_refused(scan_dir, tmp_path):
    """A scan with an image missing (a crash or a partial copy) is an error, not a result."""
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(scan_dir, broken)
    (broken / "part_02.png").unlink()
    result = run_cli("reconstruct", "ps", str(broken), "--out", str(tmp_path / "o"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "part_02.png" in result.stderr
    assert not (tmp_path / "o").exists()


def test_unknown_part_lists_choices(tmp_path, capsys):
    assert main(["simulate", "ps", "--part", "teapot", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "teapot" in err and "pyramid-50" in err


def test_usage_error_exit_code(capsys):
    assert main(["reconstruct", "ps"]) == 2


@pytest.mark.realdata
def test_calibrate_camera_on_opencv_sample(shared_data, tmp_path, capsys):
    """OpenCV's 13 left views: fx = 535.9157 px published (left_intrinsics.yml), ±0.1 %."""
    folder = shared_data("calib/opencv_stereo_9x6_left")
    photos = sorted(str(p) for p in folder.glob("left*.jpg"))
    out = tmp_path / "camera.toml"
    args = ["calibrate", "camera", *photos, "--board", "9x6", "--square-mm", "25"]
    plot = tmp_path / "residuals.png"
    assert main([*args, "--out", str(out), "--plot", str(plot)]) == 0
    assert "13 of 13 views used" in capsys.readouterr().out
    assert lio.read_image(plot).shape == (320, 800, 3)
    cal = lio.read_camera_calibration(out)
    assert cal.intrinsics.fx == pytest.approx(535.9157, rel=1e-3)


def test_calibrate_camera_without_board_is_exit_2(tmp_path, capsys):
    blank = tmp_path / "blank.png"
    lio.write_image(blank, np.full((120, 160), 128, np.uint8))
    assert main(["calibrate", "camera", str(blank), "--board", "9x6", "--square-mm", "25"]) == 2
    assert "error:" in capsys.readouterr().err


def test_convert_tiff_to_x3p_and_back(tmp_path, capsys):
    pytest.importorskip("x3pio")
    from lumiform.types import HeightMap

    z = np.full((6, 8), 1.5)
    z[2, 3] = np.nan
    lio.write_heightmap_tiff(tmp_path / "a.tiff", HeightMap(z, (0.1, 0.2)))
    assert main(["convert", str(tmp_path / "a.tiff"), str(tmp_path / "b.x3p")]) == 0
    assert "47 valid pixels" in capsys.readouterr().out
    back = lio.read_heightmap(tmp_path / "b.x3p")
    assert back.pixel_size_mm == (0.1, 0.2)
    np.testing.assert_allclose(back.z_mm, z.astype(np.float32), equal_nan=True)
    assert main(["convert", str(tmp_path / "a.tiff"), str(tmp_path / "c.obj")]) == 2


def test_reconstruct_options_are_recorded(scan_dir, tmp_path):
    out = tmp_path / "rec-robust"
    args = ["reconstruct", "ps", str(scan_dir), "--out", str(out)]
    assert main([*args, "--method", "robust", "--integrator", "poisson"]) == 0
    meta = json.loads((out / "results.json").read_text())["reconstruction"]
    assert meta["photometric_method"] == "robust" and meta["integration"] == "poisson"
    assert main([*args, "--method", "magic"]) == 2


def test_measure_json_and_profile_csv(tmp_path, capsys):
    """A 2 mm plate on a flat base: volume 40·30·2 mm³ and a profile across it."""
    from lumiform import sim
    from lumiform.types import HeightMap

    truth = sim.render_truth("plate", (300, 300), (0.2, 0.2))
    lio.write_heightmap_tiff(tmp_path / "plate.tiff", HeightMap(truth.height_mm, (0.2, 0.2)))
    args = ["measure", str(tmp_path / "plate.tiff"), "--params", "volume", "--json"]
    csv = tmp_path / "profile.csv"
    assert main([*args, "--profile=-25,0,25,0", "--profile-csv", str(csv)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["volume"]["volume_above_mm3"] == pytest.approx(40 * 30 * 2, rel=1e-3)
    # the profile is taken on the form-removed map: the plane over the whole area of
    # a centred 40 × 30 mm plate 2 mm high in a 60 × 60 mm field is its mean,
    # 2 · 1200/3600 mm, so the plate's top sits at 2 − 2/3 mm
    profile = lio.read_profile_csv(csv)
    assert np.nanmax(profile.z_mm) == pytest.approx(2.0 - 2.0 / 3.0, rel=1e-6)
    assert report["iso21920"]["Pt_mm"] == pytest.approx(2.0, rel=1e-6)  # P: no λc
    assert main([*args, "--profile=-25,0,25,0", "--profile-csv", str(csv), "--form", "none"]) == 0
    capsys.readouterr()
    assert np.nanmax(lio.read_profile_csv(csv).z_mm) == pytest.approx(2.0)
    assert main(["measure", str(tmp_path / "plate.tiff"), "--profile", "1,2,3"]) == 2
    assert "four numbers x0, y0, x1, y1" in capsys.readouterr().err


def test_measure_operators_units_and_header(tmp_path, capsys):
    """The operator options reach the report, the table states them, units switch."""
    from lumiform.types import HeightMap

    x = np.arange(400) * 0.002
    z = np.tile(0.001 * np.sin(2 * np.pi * x / 0.05), (100, 1))  # A = 1 µm, λ = 50 µm
    lio.write_heightmap_tiff(tmp_path / "s.tiff", HeightMap(z, (0.002, 0.002)))
    base = ["measure", str(tmp_path / "s.tiff")]
    ops = ["--s-filter-um", "4", "--l-filter-mm", "0.25", "--edge-mm", "0.05"]
    assert main([*base, *ops, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    cond = report["conditions"]
    assert cond["S_filter_mm"] == 0.004 and cond["L_filter_mm"] == 0.25
    assert cond["filter_state"] == "S=0.004 mm L=0.25 mm" and cond["edge_mm"] == 0.05
    assert cond["evaluation_area_mm"] == pytest.approx([0.7, 0.1])
    sq = next(r for r in report["parameters"] if r["symbol"] == "Sq")
    # λ = 50 µm passes λc = 250 µm (1 − exp(−π(α·5)²) ≈ 1) and λs = 4 µm
    # (exp(−π(α·0.08)²) = 0.9955): Sq = 0.9955 · A/√2 in µm
    assert sq["unit"] == "µm" and sq["value"] == pytest.approx(0.9955 / 2**0.5, rel=2e-3)
    assert main([*base, *ops, "--unit", "mm"]) == 0
    out = capsys.readouterr().out
    assert "λs = 4 µm" in out and "λc = 0.25 mm" in out and "evaluation area 0.7 × 0.1 mm" in out
    assert "Sdr" in out and "%" in out and "e-0" not in out  # no scientific notation
    assert main([*base, "--unit", "nm"]) == 2
    assert "`unit` must be one of 'mm', 'um'" in capsys.readouterr().err


def test_measure_tiff_from_another_tool_takes_its_pixel_size(tmp_path, capsys):
    import tifffile

    tifffile.imwrite(tmp_path / "foreign.tif", np.zeros((20, 30), dtype=np.float32))
    assert main(["measure", str(tmp_path / "foreign.tif")]) == 2
    assert "pixel size" in capsys.readouterr().err
    args = ["measure", str(tmp_path / "foreign.tif"), "--pixel-size-um", "2,3", "--json"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["conditions"]["pixel_size_mm"] == [0.002, 0.003]
    assert main(["measure", str(tmp_path / "foreign.tif"), "--pixel-size-um", "-1"]) == 2
    assert "`--pixel-size-um` must be one or two positive numbers" in capsys.readouterr().err
    lio.write_heightmap(
        tmp_path / "m.x3p",
        lio.read_heightmap(tmp_path / "foreign.tif", pixel_size_mm=(0.002, 0.002)),
    )
    assert main(["measure", str(tmp_path / "m.x3p"), "--pixel-size-um", "2"]) == 2
    assert "a pixel size applies to a TIFF" in capsys.readouterr().err
    out = tmp_path / "c.x3p"
    assert main(["convert", str(tmp_path / "foreign.tif"), str(out), "--pixel-size-um", "5"]) == 0
    assert lio.read_heightmap(out).pixel_size_mm == (0.005, 0.005)


def test_capture_then_reconstruct_equals_simulate(tmp_path):
    """Issue #7 target: capture on the simulated rig = simulate, for the same settings."""
    rig = tmp_path / "rig.toml"
    rig.write_text(
        '[camera]\nbackend = "simulated"\nwidth_px = 200\nheight_px = 200\n'
        'pixel_size_mm = [0.3, 0.3]\n[light]\nbackend = "simulated"\n'
        '[scene]\npart = "pyramid-20"\nseed = 3\n'
    )
    assert main(["capture", "--rig", str(rig), "--out", str(tmp_path / "captured")]) == 0
    from lumiform import sim

    camera = sim.OrthographicCamera(200, 200, (0.3, 0.3))
    simulated = sim.simulate_ps_scan("pyramid-20", rig=sim.PhotometricRig(camera=camera), seed=3)
    captured = lio.read_scan(tmp_path / "captured")
    np.testing.assert_array_equal(captured.images, simulated.images)
    np.testing.assert_array_equal(
        captured.frames["chrome_sphere"], simulated.frames["chrome_sphere"]
    )
    assert (
        main(["capture", "--rig", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "x")])
        == 2
    )


def test_devices_lists_the_simulated_camera(capsys):
    assert main(["devices"]) == 0
    assert "simulated" in capsys.readouterr().out


def test_inspect_exit_codes(tmp_path, capsys, monkeypatch):
    """PASS → 0, FAIL → 1, an error (bad recipe) → 2, as a PLC or a script needs."""
    from lumiform import sim
    from lumiform.types import HeightMap

    truth = sim.render_truth("pyramid-20", (200, 200), (0.2, 0.2))
    lio.write_heightmap_tiff(tmp_path / "p.tiff", HeightMap(truth.height_mm, (0.2, 0.2)))
    recipe = (
        'name = "pyramid-20"\n[[measurement]]\nname = "height"\ntool = "height"\nunit = "mm"\n'
        "nominal = {n}\ntol = 0.1\n"
    )
    (tmp_path / "ok.toml").write_text(recipe.format(n=10.0))
    (tmp_path / "bad.toml").write_text(recipe.format(n=12.0))
    (tmp_path / "broken.toml").write_text(recipe.format(n=10.0).replace("tol =", "tolerance ="))
    tiff = str(tmp_path / "p.tiff")
    db = tmp_path / "results.sqlite"
    assert main(["inspect", tiff, "--recipe", str(tmp_path / "ok.toml"), "--store", str(db)]) == 0
    assert "PASS" in capsys.readouterr().out
    with lstore.ResultStore(db) as store:
        assert [row.verdict for row in store.query()] == ["PASS"]
    report = tmp_path / "report.html"
    args = ["inspect", tiff, "--recipe", str(tmp_path / "bad.toml"), "--json"]
    assert main([*args, "--report", str(report)]) == 1
    assert json.loads(capsys.readouterr().out)["verdict"] == "FAIL"
    page = report.read_text()
    # no URL outside the scripts (the inlined plotly.js holds URLs it never loads here)
    outside = re.sub(r"<script\b.*?</script>", "", page, flags=re.S)
    assert "FAIL" in page and "https://" not in outside and "http://" not in outside
    assert main(["inspect", tiff, "--recipe", str(tmp_path / "broken.toml")]) == 2
    assert "tolerance" in capsys.readouterr().err
    # recorded in the default store ($LUMIFORM_STORE) unless --no-store
    default = tmp_path / "default.db"
    monkeypatch.setenv("LUMIFORM_STORE", str(default))
    assert main(["inspect", tiff, "--recipe", str(tmp_path / "ok.toml"), "--no-store"]) == 0
    assert not default.exists()
    assert main(["inspect", tiff, "--recipe", str(tmp_path / "ok.toml")]) == 0
    with lstore.ResultStore(default) as store:
        assert [(row.part_id, row.verdict) for row in store.query()] == [("p.tiff", "PASS")]
    args = ["inspect", tiff, "--recipe", str(tmp_path / "ok.toml"), "--no-store"]
    assert main([*args, "--store", str(db)]) == 2
    assert "--no-store" in capsys.readouterr().err
