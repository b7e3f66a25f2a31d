"""Structured-light commands: `sl patterns`, `simulate sl`, `reconstruct sl` and their errors.

Truth: the pattern set itself (PNG files read back), and the simulated ball
(radius 19.83 mm, top at 400 mm over the reference plane) fitted on the output
height map.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from lumiform import io as lio
from lumiform import measure
from lumiform.cli import main
from lumiform.errors import InputError
from lumiform.pipeline import sl as pipeline_sl
from lumiform.structured import make_patterns
from lumiform.types import Scan


@pytest.fixture(scope="module")
def sl_scan(tmp_path_factory):
    out = tmp_path_factory.mktemp("sl") / "scan"
    args = ["simulate", "sl", "--part", "sphere", "--size", "320x180"]
    assert main([*args, "--out", str(out)]) == 0
    return out


def test_sl_patterns_files_match_the_set(tmp_path):
    out = tmp_path / "pats"
    assert main(["sl", "patterns", "--out", str(out), "--size", "256x64"]) == 0
    meta = tomllib.loads((out / "patterns.toml").read_text())
    ps = pipeline_sl.patterns_from_meta(meta)
    assert ps.n_patterns == 10 and len(meta["files"]) == 10
    back = np.stack([lio.read_image(out / f) for f in meta["files"]])
    assert back.dtype == np.uint8 and np.array_equal(back, ps.stack)
    assert main(["sl", "patterns", "--out", str(out)]) == 2  # exists, no --overwrite
    assert main(["sl", "patterns", "--out", str(tmp_path / "x"), "--scheme", "moire"]) == 2


@pytest.mark.slow
def test_simulate_and_reconstruct_sl(sl_scan, tmp_path, capsys):
    scan = lio.read_scan(sl_scan)
    assert scan.modality == "structured_light" and scan.images.shape == (10, 180, 320)
    model = scan.meta["structured"]["model"]
    assert abs(model["L_mm"] - 1218.0) < 3.0  # calibrated from simulated captures
    out = tmp_path / "rec"
    assert main(["reconstruct", "sl", str(sl_scan), "--out", str(out)]) == 0
    assert "decoded" in capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    assert results["valid_fraction"] > 0.5 and results["scheme"] == "seed"
    assert {p.name for p in out.iterdir()} >= {
        "height.tiff", "points.ply", "quality.tiff", "results.json"
    }  # fmt: skip
    hm = lio.read_heightmap(out / "height.tiff")
    top = float(np.nanmax(hm.z_mm))
    region = np.nan_to_num(hm.z_mm, nan=-1e9) > top - 19.83 / 2
    fit = measure.fit_sphere(hm, region=region)
    # 0.5 mm pixels and a calibration with L, t off by ~2 mm (see test_structured_sim)
    assert fit.radius_mm == pytest.approx(19.83, abs=0.3) and fit.rms_mm < 0.15


@pytest.mark.slow
def test_reconstruct_sl_bad_input(sl_scan, tmp_path, capsys):
    scan = lio.read_scan(sl_scan)
    wrong = Scan({"part": scan.images[:9]}, dict(scan.meta))
    lio.write_scan(wrong, tmp_path / "nine")
    assert main(["reconstruct", "sl", str(tmp_path / "nine"), "--out", str(tmp_path / "o")]) == 2
    assert "N = 10 frames" in capsys.readouterr().err
    shuffled = Scan({"part": scan.images[::-1].copy()}, dict(scan.meta))
    lio.write_scan(shuffled, tmp_path / "rev")
    assert main(["reconstruct", "sl", str(tmp_path / "rev"), "--out", str(tmp_path / "o")]) == 2
    assert "in its order" in capsys.readouterr().err
    meta = dict(scan.meta)
    meta["modality"] = "photometric_stereo"
    lio.write_scan(Scan({"part": scan.images}, meta), tmp_path / "ps")
    assert main(["reconstruct", "sl", str(tmp_path / "ps"), "--out", str(tmp_path / "o")]) == 2
    dark = Scan({"part": np.zeros_like(scan.images)}, dict(scan.meta))
    lio.write_scan(dark, tmp_path / "dark")
    assert main(["reconstruct", "sl", str(tmp_path / "dark"), "--out", str(tmp_path / "o")]) == 2
    assert "blank (every pixel 0)" in capsys.readouterr().err  # pipeline.plausibility
    with pytest.raises(InputError, match="do not match"):
        bad = dict(pipeline_sl.pattern_meta(make_patterns(64, 8)))
        bad["roles"] = bad["roles"][:-1]
        pipeline_sl.patterns_from_meta(bad)
    assert not (tmp_path / "o").exists()
