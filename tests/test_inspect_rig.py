"""The recipe's [rig]: a scan or height map from another rig is refused (issue 6, bad input).

Also the other grid mismatch of that list: a reference of another size or pixel
size. Every refusal is an InputError naming both values, and exit status 2 on
the command line.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from lumiform import io as lio
from lumiform.cli import main
from lumiform.errors import InputError
from lumiform.inspect import check_rig, inspect_heightmap, parse_recipe
from lumiform.report.write import figures_folder
from lumiform.sim import render_truth
from lumiform.types import HeightMap, Scan

SHAPE, PX = (60, 80), (0.5, 0.5)
NAME = "line 3: acA1300-30gm + SL-120W"

RIG = f"""name = "rigged"

[rig]
name = "{NAME}"
modality = "photometric_stereo"
pixel_size_mm = [0.5, 0.5]
resolution_px = [80, 60]

[[measurement]]
name = "height"
tool = "height"
max = 100.0
"""


def _scan_meta(**camera) -> dict:
    cam = {"pixel_size_mm": [0.5, 0.5], "resolution_px": [80, 60], **camera}
    return {"modality": "photometric_stereo", "camera": cam, "acquisition": {"rig": NAME}}


def _map(shape=SHAPE, px=PX) -> HeightMap:
    return HeightMap(render_truth("pyramid-20", shape, px).height_mm, px)


def test_rig_section_parses_and_changes_the_hash_only_when_given():
    r = parse_recipe(RIG)
    assert r.rig is not None
    assert (r.rig.name, r.rig.modality) == (NAME, "photometric_stereo")
    assert r.rig.pixel_size_mm == (0.5, 0.5) and r.rig.resolution_px == (80, 60)
    assert r.rig.pixel_size_rtol == 0.001
    assert r.to_dict()["rig"]["resolution_px"] == [80, 60]
    plain = parse_recipe(RIG.replace(RIG[RIG.index("[rig]") : RIG.index("[[measurement]]")], ""))
    assert plain.rig is None and "rig" not in plain.to_dict()
    assert plain.content_hash != r.content_hash
    other = parse_recipe(RIG.replace("[0.5, 0.5]", "[0.5, 0.50000001]"))
    assert other.content_hash != r.content_hash


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("modality =", "modalty ="), r"line 5: key 'modalty' in \[rig\]: unknown.*'modality'"),
        (('"photometric_stereo"', '"ps"'), r"line 5: key 'modality'.*photometric_stereo, color"),
        (("[0.5, 0.5]", "[0.5]"), r"line 6: key 'pixel_size_mm'.*two numbers > 0"),
        (("[0.5, 0.5]", '["0.5 mm", 0.5]'), r"key 'pixel_size_mm'.*two numbers > 0"),
        (("[0.5, 0.5]", "[0.5, -0.5]"), r"key 'pixel_size_mm'.*two numbers > 0"),
        (("[80, 60]", "[80.0, 60]"), r"line 7: key 'resolution_px'.*two integers >= 1"),
        (("resolution_px", "pixel_size_rtol = 0.6\nresolution_px"), r"accepts any rig"),
    ],
)
def test_rig_section_errors_name_line_and_key(edit, match):
    with pytest.raises(InputError, match=match):
        parse_recipe(RIG.replace(*edit))


def test_rig_section_contradictions():
    with pytest.raises(InputError, match="applies only with 'pixel_size_mm'"):
        parse_recipe('name = "p"\n[rig]\nname = "a"\npixel_size_rtol = 0.01\n')
    with pytest.raises(InputError, match=r"line 2: .*\[rig\] is empty"):
        parse_recipe('name = "p"\n[rig]\n')


def test_check_rig_accepts_the_rig_and_names_both_values_otherwise():
    r = parse_recipe(RIG)
    ok = {"name": "ok", "modality": "ok", "pixel_size_mm": "ok", "resolution_px": "ok"}
    assert check_rig(r, _scan_meta()) == ok
    # within the relative tolerance (0.1 %): a recalibration that moved the scale by 0.05 %
    assert check_rig(r, _scan_meta(pixel_size_mm=[0.50025, 0.5]))["pixel_size_mm"] == "ok"
    with pytest.raises(InputError) as err:
        check_rig(r, _scan_meta(pixel_size_mm=[0.1, 0.1]), what="scan scans/A-17")
    text = str(err.value)
    assert text.startswith("scan scans/A-17 does not match the rig of recipe 'rigged'")
    assert "pixel size 0.1 × 0.1 mm, but the recipe expects 0.5 × 0.5 mm (± 0.1 %)" in text
    assert "Inspect it with the recipe for the rig" in text
    # every difference is listed at once
    meta = _scan_meta(resolution_px=[1296, 966])
    meta["acquisition"] = {"rig": "line 4"}
    meta["modality"] = "structured_light"
    with pytest.raises(InputError) as err:
        check_rig(r, meta)
    text = str(err.value)
    assert f"rig name 'line 4', but the recipe expects '{NAME}'" in text
    assert "modality 'structured_light', but the recipe expects 'photometric_stereo'" in text
    assert "resolution 1296 × 966 px, but the recipe expects 80 × 60 px" in text
    # a scan that does not say which rig took it cannot be checked
    unnamed = _scan_meta()
    del unnamed["acquisition"]
    with pytest.raises(InputError, match=r"cannot check 'name' \(the scan states no rig name"):
        check_rig(r, unnamed)
    # a height map file states only its grid: the rest is reported, not checked
    lenient = check_rig(r, {}, resolution_px=(80, 60), pixel_size_mm=PX, require_stated=False)
    assert lenient == {
        "name": "not stated",
        "modality": "not stated",
        "pixel_size_mm": "ok",
        "resolution_px": "ok",
    }
    no_rig = 'name = "no rig"\n[[measurement]]\nname = "h"\ntool = "height"\nmax = 1\n'
    assert check_rig(parse_recipe(no_rig), {}) == {}


def test_inspect_heightmap_checks_the_map_and_the_scan():
    r = parse_recipe(RIG)
    result = inspect_heightmap(_map(), r)
    assert result.meta["rig_check"]["pixel_size_mm"] == "ok"
    assert result.meta["rig_check"]["name"] == "not stated"
    result = inspect_heightmap(_map(), r, scan_meta=_scan_meta())
    assert set(result.meta["rig_check"].values()) == {"ok"}
    assert result.to_dict()["meta"]["rig_check"]["name"] == "ok"
    with pytest.raises(InputError, match=r"pixel size 0.25 × 0.25 mm, but the recipe expects"):
        inspect_heightmap(_map(px=(0.25, 0.25)), r)
    with pytest.raises(InputError, match=r"resolution 80 × 61 px, but the recipe expects 80 × 60"):
        inspect_heightmap(_map(shape=(61, 80)), r)
    with pytest.raises(InputError, match="rig name 'other'"):
        inspect_heightmap(_map(), r, scan_meta={**_scan_meta(), "acquisition": {"rig": "other"}})


def test_cli_refuses_a_scan_of_another_rig_before_reconstructing(tmp_path, capsys):
    (tmp_path / "r.toml").write_text(RIG)
    frames = {"part": np.full((4, 60, 80), 1000, np.uint16)}
    meta = _scan_meta(pixel_size_mm=[0.1, 0.1])
    lio.write_scan(Scan(frames=frames, meta=meta), tmp_path / "scan")
    code = main(["inspect", str(tmp_path / "scan"), "--recipe", str(tmp_path / "r.toml")])
    err = capsys.readouterr().err
    assert code == 2
    assert "does not match the rig of recipe 'rigged'" in err and "0.1 × 0.1 mm" in err
    assert "reconstructing" not in err  # refused before the reconstruction started
    # a height map file of another pixel size: the same refusal
    lio.write_heightmap_tiff(tmp_path / "m.tiff", _map(px=(0.25, 0.25)))
    code = main(["inspect", str(tmp_path / "m.tiff"), "--recipe", str(tmp_path / "r.toml")])
    assert code == 2 and "pixel size 0.25 × 0.25 mm" in capsys.readouterr().err
    lio.write_heightmap_tiff(tmp_path / "ok.tiff", _map())
    assert main(["inspect", str(tmp_path / "ok.tiff"), "--recipe", str(tmp_path / "r.toml")]) == 0


REF = """name = "golden"
[reference]
{ref}
align = false
[[defect_rule]]
name = "dents"
threshold_mm = 0.05
"""


@pytest.mark.parametrize(
    ("shape", "px", "match"),
    [
        ((60, 81), PX, r"reference has shape \(60, 81\) but the measured map \(60, 80\); crop"),
        (SHAPE, (0.25, 0.25), r"the reference has pixel size \(0.25, 0.25\) mm but the measured"),
    ],
)
def test_cli_reference_of_another_size_or_pixel_size_exits_2(tmp_path, capsys, shape, px, match):
    lio.write_heightmap_tiff(tmp_path / "m.tiff", _map())
    lio.write_heightmap_tiff(tmp_path / "golden.tiff", _map(shape, px))
    (tmp_path / "r.toml").write_text(REF.format(ref='heightmap = "golden.tiff"'))
    report = tmp_path / "rep.html"
    args = ["inspect", str(tmp_path / "m.tiff"), "--recipe", str(tmp_path / "r.toml")]
    assert main([*args, "--report", str(report)]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert not report.exists() and not figures_folder(report).exists()
    assert {p.name for p in tmp_path.iterdir()} == {"m.tiff", "golden.tiff", "r.toml"}
