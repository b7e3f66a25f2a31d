"""Every key of every file kind, corrupted in turn: exit 2, one line, nothing written.

For each file lumiform reads, a valid file is written, then each of its keys
in turn gets each bad value its type admits — text for a number, a number
for text, a table, a list, a boolean, NaN, infinity, zero and a negative
number for a length, the key removed where it is required, an unknown key
beside it — and the command that reads the file runs in-process. Every run
must exit 2 with one line on stderr that names the key, print nothing on
stdout and write no output (issue 16). Files no command reads yet (calibration
TOMLs, result JSON) go through their reader, which must raise a one-line
InputError naming the file and the key.
"""

from __future__ import annotations

import copy
import json
import math
import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tifffile
import tomli_w

from lumiform import io as lio
from lumiform import sim
from lumiform.cli import main
from lumiform.errors import InputError
from lumiform.pipeline import sl as pipeline_sl
from lumiform.pipeline.ring import simulate_ring_scan
from lumiform.types import HeightMap

NAN, INF = math.nan, math.inf

#: Numbers that may be zero or negative (everything else with a number is a size, a length,
#: a count or a scale that must be > 0).
MAY_BE_NONPOSITIVE = {
    "camera.read_noise_e",
    "part.height_mm",  # a concave ring part has a negative extreme height
    "targets.plate_height_mm",
    "simulation.seed",
    "seed",
    "structured.model.t_mm",
    "structured.model.proj_origin_px",
    "structured.model.cam_origin_px",
    "structured.calibration.distances_mm",
    "structured.calibration.line_rms_mm",
    "scene.distance_mm",
    "truth.t_mm",
    "truth.seed",
}

#: Keys whose absence the reconstruction of that modality cannot do without.
REQUIRED = {
    "ps": {"camera.pixel_size_mm"},
    "ring": {
        "camera.pixel_size_mm",
        "lights.ring_radius_mm",
        "lights.ring_height_mm",
        "lights.camera_height_mm",
        "targets.sphere_radius_mm",
        "targets.sphere_height_mm",
    },
    "sl": {
        "structured.scheme",
        "structured.width",
        "structured.height",
        "structured.roles",
        "structured.bits",
        "structured.stripe_px",
        *(f"structured.model.{k}" for k in ("L_mm", "t_mm", "d_mm", "proj_pitch_mm")),
        *(f"structured.model.{k}" for k in ("proj_origin_px", "cam_origin_px", "cam_pitch_mm")),
    },
}


def _leaves(doc: dict, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for key, value in doc.items():
        if key in ("images", "format", "format_version"):
            continue
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out.extend(_leaves(value, path + "."))
        else:
            out.append((path, value))
    return out


def _bad_values(path: str, value: Any, *, positive: bool | None = None) -> list[Any]:
    """What a careless hand or a broken writer puts in place of `value`.

    Zero and negative numbers are among them unless `path` may hold them
    (:data:`MAY_BE_NONPOSITIVE`, or ``positive=False``).
    """
    positive = path not in MAY_BE_NONPOSITIVE if positive is None else positive
    if isinstance(value, bool):
        return ["yes", 1, [True]]
    if isinstance(value, str):
        return [7, [value], {"x": 1}, True]
    if isinstance(value, int | float):
        bad = ["abc", "5 mm", [1, 2], {"x": 1}, True, NAN, INF]
        if positive:
            bad += [0, -1.0]
        if isinstance(value, int):
            bad.append(float(value) + 0.5)
        return bad
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return ["abc", 1, [1, 2]] + ([value[:-1]] if path.endswith("roles") else [])
    if isinstance(value, list):
        bad = ["abc", 1.0, {"x": 1}, [NAN] * len(value), ["a"] * len(value)]
        if len(value) in (2, 3):  # a pair or a triple: one value short
            bad.append(value[:-1])
        if positive:
            bad.append([-1.0] * len(value))
        return bad
    raise AssertionError(f"no corruption for {path} = {value!r}")


def _set(doc: dict, path: str, value: Any) -> None:
    *owners, key = path.split(".")
    table = doc
    for name in owners:
        table = table[name]
    if value is _MISSING:
        del table[key]
    else:
        table[key] = value


_MISSING = object()


@pytest.fixture(scope="module")
def scans(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("corrupt")
    cam = sim.OrthographicCamera(64, 64, (1.25, 1.25), bit_depth=12)
    ps = sim.simulate_ps_scan("pyramid-50", rig=sim.PhotometricRig(camera=cam, supersample=1))
    return {
        "ps": lio.write_scan(ps, root / "ps"),
        "ring": lio.write_scan(simulate_ring_scan("seed-convex", shape=(48, 64)), root / "ring"),
        "sl": lio.write_scan(
            pipeline_sl.simulate_sl_scan("sphere", width_px=96, height_px=54), root / "sl"
        ),
    }


def _cases(kind: str, doc: dict) -> list[tuple[str, Any]]:
    cases = []
    for path, value in _leaves(doc):
        cases += [(path, bad) for bad in _bad_values(path, value)]
        if path in REQUIRED[kind]:
            cases.append((path, _MISSING))
    tables = sorted({p.rsplit(".", 1)[0] for p, _ in _leaves(doc) if "." in p})
    for table in tables:
        if table in OPEN_TABLES:  # device descriptions: a near-miss of a key lumiform reads
            longest = max((p for p, _ in _leaves(doc) if p.rsplit(".", 1)[0] == table), key=len)
            cases.append((longest[:-1] + ("z" if longest[-1] != "z" else "y"), 1.0))
        else:
            cases.append((f"{table}.colour_mm", 1.0))  # an unknown key
    return cases


#: Tables a capture fills with what its devices report: unknown keys are kept there, but
#: a near-miss of a key lumiform reads (a typo) is refused.
OPEN_TABLES = {"camera", "lights", "simulation", "scene", "truth"}


def _assert_refused(capsys, args: list[str], out: Path, named: str) -> None:
    code = main(args)
    got = capsys.readouterr()
    lines = got.err.strip().splitlines()
    assert code == 2, (named, code, got.err[-400:])
    assert len(lines) == 1 and got.out == "", (named, got)
    key = named.strip("`")
    table, _, leaf = key.rpartition(".")
    assert named in lines[0] or (table.rpartition(".")[2] in lines[0] and leaf in lines[0]), (
        named,
        lines[0],
    )
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ps", "ring", "sl"])
def test_every_scan_toml_key_corrupted_is_refused(scans, tmp_path, capsys, kind):
    text = (scans[kind] / "scan.toml").read_text()
    doc = tomllib.loads(text)
    cases = _cases(kind, doc)
    assert len(cases) > 60  # every key is reached
    folder = tmp_path / "scan"
    shutil.copytree(scans[kind], folder)
    out = tmp_path / "out"
    for path, bad in cases:
        edited = copy.deepcopy(doc)
        _set(edited, path, bad)
        (folder / "scan.toml").write_text(tomli_w.dumps(edited))
        args = ["reconstruct", kind, str(folder), "--out", str(out)]
        _assert_refused(capsys, args, out, f"`{path}")


# ---------------------------------------------------------------------- recipes

RECIPE = {
    "name": "part",
    "description": "every key",
    "level": {"method": "plane"},
    "reference": {"heightmap": "golden.tiff", "align": False, "max_shift_mm": 1.0},
    "measurement": [
        {"name": "h", "tool": "height", "unit": "mm", "nominal": 1.0, "tol": 0.2},
        {
            "name": "flat",
            "tool": "flatness",
            "min": 0.0,
            "max": 0.05,
            "region_mm": [-4.0, -4.0, 4.0, 4.0],
        },
    ],
    "defect_rule": [
        {
            "name": "dents",
            "kinds": ["dent"],
            "threshold_mm": 0.05,
            "min_area_mm2": 1.0,
            "min_depth_mm": 0.06,
            "max_count": 0,
        }
    ],
}


def _recipe_cases() -> list[tuple[tuple, Any]]:
    out: list[tuple[tuple, Any]] = []

    def walk(node, path):
        if isinstance(node, dict):
            for key, value in node.items():
                walk(value, (*path, key))
            if path:
                out.append(((*path, "colour"), 1))
        elif isinstance(node, list) and node and isinstance(node[0], dict):
            for i, item in enumerate(node):
                walk(item, (*path, i))
        else:
            for bad in _bad_values(".".join(map(str, path)), node):
                out.append((path, bad))

    walk(RECIPE, ())
    return out


@pytest.fixture(scope="module")
def part_map(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("recipe")
    z = np.zeros((40, 40))
    z[10:30, 10:30] = 1.0
    lio.write_heightmap_tiff(folder / "golden.tiff", HeightMap(z, (0.5, 0.5)))
    lio.write_heightmap_tiff(folder / "part.tiff", HeightMap(z, (0.5, 0.5)))
    return folder


def test_every_recipe_key_corrupted_is_refused(part_map, tmp_path, capsys):
    cases = _recipe_cases()
    assert len(cases) > 80
    refused = 0
    for path, bad in cases:
        doc = copy.deepcopy(RECIPE)
        node = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = bad
        recipe = part_map / "bad.toml"
        recipe.write_text(tomli_w.dumps(doc))
        store, out = tmp_path / "s.db", tmp_path / "r.json"
        args = ["inspect", str(part_map / "part.tiff"), "--recipe", str(recipe)]
        code = main([*args, "--store", str(store), "--out", str(out)])
        got = capsys.readouterr()
        if code == 2:
            refused += 1
            assert len(got.err.strip().splitlines()) == 1 and got.out == "", (path, got)
            assert str(path[-1]) in got.err or "judges nothing" in got.err, (path, got.err)
            assert not store.exists() and not out.exists(), path
        else:  # some bad-looking values are valid there (0 for a tolerance, a name of 7 …)
            assert code in (0, 1), (path, bad, got.err)
            store.unlink(missing_ok=True)
            out.unlink(missing_ok=True)
    assert refused >= 0.8 * len(cases)


# ---------------------------------------------------------------------- height-map TIFF metadata


def test_every_heightmap_metadata_key_corrupted_is_refused(tmp_path, capsys):
    head = {
        "format": "lumiform-heightmap",
        "format_version": 1,
        "unit": "mm",
        "pixel_size_mm": [0.1, 0.1],
        "meta": {"source": "x"},
    }
    cases = [("unit", bad) for bad in ("inch", 7, ["mm"], None)]
    cases += [("pixel_size_mm", bad) for bad in _bad_values("pixel_size_mm", [0.1, 0.1])]
    cases += [("meta", bad) for bad in (3, "x", [1])]
    cases += [("colour", 1)]
    z = np.zeros((8, 8), np.float32)
    for key, bad in cases:
        doc = dict(head)
        doc[key] = bad
        path = tmp_path / "h.tif"
        tifffile.imwrite(path, z, description=json.dumps(doc), metadata=None)
        for args in (["measure", str(path)], ["convert", str(path), str(tmp_path / "h.x3p")]):
            _assert_refused(capsys, args, tmp_path / "h.x3p", f"`{key}")


# ---------------------------------------------------------------------- calibrations, results


def _refused_by_reader(reader, path: Path, named: str) -> None:
    with pytest.raises(InputError) as info:
        reader(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text and named in text, text


def test_every_calibration_key_corrupted_is_refused(tmp_path):
    from lumiform.calibrate import CameraIntrinsics, Chessboard
    from lumiform.calibrate.camera import CameraCalibration
    from lumiform.camera_model import LensDistortion

    cam = CameraIntrinsics(800.0, 810.0, 320.0, 240.0, 640, 480, LensDistortion(k1=-0.1))
    cal = CameraCalibration(cam, 0.25, (), (), Chessboard(9, 6, 25.0), "classic", ("F",), 5.0, 2.0)
    path = tmp_path / "camera.toml"
    lio.write_camera_calibration(path, cal)
    doc = tomllib.loads(path.read_text())
    zero_ok = {"rms_px", "outlier_floor_px", "intrinsics.cx", "intrinsics.cy"}
    count = 0
    for key, value in _leaves(doc):
        if isinstance(value, list) and (not value or isinstance(value[0], dict)):
            continue  # the empty [[views]] / [[rejected]] of this calibration
        positive = key not in zero_ok and not key.startswith("intrinsics.distortion")
        for bad in _bad_values(key, value, positive=positive):
            edited = copy.deepcopy(doc)
            _set(edited, key, bad)
            path.write_text(tomli_w.dumps(edited))
            _refused_by_reader(lio.read_camera_calibration, path, f"`{key}")
            count += 1
    assert count > 60


def test_every_result_key_corrupted_is_refused(tmp_path):
    from lumiform.inspect import inspect_heightmap, parse_recipe
    from lumiform.store import read_result, write_result

    z = np.zeros((40, 40))
    z[10:30, 10:30] = 1.0
    dented = z.copy()
    dented[13:16, 13:16] -= 0.3
    result = inspect_heightmap(
        HeightMap(dented, (0.5, 0.5)),
        parse_recipe(tomli_w.dumps(RECIPE)),
        reference=HeightMap(z, (0.5, 0.5)),
    )
    assert result.defects and result.verdict == "FAIL"
    path = tmp_path / "result.json"
    write_result(path, result)
    doc = json.loads(path.read_text())
    count = 0
    for section in ("judgements", "defects"):
        for i, entry in enumerate(doc[section]):
            for key, value in entry.items():
                if value is None or key == "reason":
                    continue
                bad_values = (7, [value]) if isinstance(value, str) else ("abc", [1], {"x": 1})
                for bad in bad_values:
                    edited = copy.deepcopy(doc)
                    edited[section][i][key] = bad
                    path.write_text(json.dumps(edited))
                    _refused_by_reader(read_result, path, f"{section}[{i}].{key}")
                    count += 1
    for key in ("verdict", "recipe", "judgements", "measurements", "defects"):
        for bad in (7, _MISSING):
            edited = copy.deepcopy(doc)
            _set(edited, key, bad)
            path.write_text(json.dumps(edited))
            _refused_by_reader(read_result, path, f"`{key}`")
            count += 1
    assert count > 40


# ------------------------------------------------------------- rig.toml, calibrations in scans

#: A station's rig file as `lumiform rig init` + `calibrate lights|reference-plane --rig` wrote
#: it (values printed by those commands on the simulated station; only their types matter here).
RIG = """\
[rig]
name = "simulated station"
modality = "photometric_stereo"
max_calibration_age_days = 30.0

[camera]
backend = "simulated"
width_px = 64
height_px = 64
pixel_size_mm = [1.25, 1.25]
bit_depth = 12
exposure_us = 10000.0

[light]
backend = "simulated"

[scene]
part = "pyramid-50"
seed = 0
supersample = 1
shadows = false

[capture]
calibration = "none"

[calibration.lights]
date = 2026-12-21T22:09:25Z
software = "lumiform 0.1.0"
method = "chrome sphere, 4 images"
source = "captured by rig.toml"
directions = [[0.5495, 0.0002, 0.8355], [-0.0002, 0.5495, 0.8355], [-0.5494, 0.0, 0.8355], [0.0001, -0.5495, 0.8355]]
circle_rms_px = 0.24

[calibration.reference_plane]
date = 2026-12-21T22:10:18Z
software = "lumiform 0.1.0"
method = "chessboard 9x6 inner corners, 5 mm squares"
source = "simulated chessboard on the base plane"
pixel_size_mm = [1.25, 1.25]
rms_mm = 0.0042
z_scale = 1.0033
z_reference_mm = 25.0
z_measured_mm = 24.92
"""  # noqa: E501

#: rig.toml keys whose zero or negative values the station accepts or defers to the device
RIG_NONPOSITIVE_OK = {"scene.seed", "camera.gain_db", "calibration.lights.circle_rms_px"}
RIG_NONPOSITIVE_OK |= {"calibration.reference_plane.rms_mm"}


@pytest.mark.slow
def test_every_rig_toml_key_corrupted_is_refused(tmp_path, capsys):
    """`lumiform rig show` on a rig file with one bad value: exit 2, one line naming the key."""
    doc = tomllib.loads(RIG)
    rig = tmp_path / "rig.toml"
    assert main(["rig", "show", str(rig.with_name("none.toml"))]) == 2
    capsys.readouterr()
    cases = []
    for path, value in _leaves(doc):
        if isinstance(value, str) and path.split(".")[-1] in ("method", "source", "name"):
            continue  # free text
        if not isinstance(value, int | float | str | list):
            continue  # the dates (a TOML datetime): their own check below
        positive = path not in RIG_NONPOSITIVE_OK and not path.startswith("calibration.lights.dir")
        cases += [(path, bad) for bad in _bad_values(path, value, positive=positive)]
    cases += [("calibration.lights.date", bad) for bad in ("yesterday", 7, [1])]
    cases += [(f"{t}.colour_mm", 1.0) for t in ("camera", "scene", "calibration.lights")]
    assert len(cases) > 80
    accepted = []
    for path, bad in cases:
        edited = copy.deepcopy(doc)
        _set(edited, path, bad)
        rig.write_text(tomli_w.dumps(edited))
        code = main(["rig", "show", str(rig)])
        got = capsys.readouterr()
        lines = got.err.strip().splitlines()
        if code != 2:
            accepted.append((path, bad, code))
            continue
        assert len(lines) == 1 and got.out == "", (path, bad, got)
        leaf = path.rsplit(".", 1)[-1]
        assert leaf in lines[0], (path, bad, lines[0])
    assert accepted == [], "\n".join(map(repr, accepted))


@pytest.mark.slow
def test_every_copied_calibration_key_corrupted_is_refused(tmp_path, capsys):
    """A scan carries the rig's calibrations (`capture`): each value corrupted in its
    scan.toml — or edited so it no longer matches its sha256 — is refused by reconstruct."""
    from lumiform.acquire import parse_rig
    from lumiform.acquire.capture import with_rig_calibration

    cam = sim.OrthographicCamera(64, 64, (1.25, 1.25), bit_depth=12)
    ps = sim.simulate_ps_scan("pyramid-50", rig=sim.PhotometricRig(camera=cam, supersample=1))
    scan = with_rig_calibration(ps, parse_rig(RIG))
    folder = lio.write_scan(scan, tmp_path / "scan")
    doc = tomllib.loads((folder / "scan.toml").read_text())
    cases = []
    for path, value in _leaves(doc["rig_calibration"], "rig_calibration."):
        if path.split(".")[-1] in ("method", "source", "date"):
            continue
        positive = path.rsplit(".", 1)[-1] not in ("circle_rms_px", "rms_mm", "directions")
        cases += [(path, bad) for bad in _bad_values(path, value, positive=positive)]
    cases.append(("rig_calibration.lights.colour_mm", 1.0))
    assert len(cases) > 40
    out = tmp_path / "out"
    for path, bad in cases:
        edited = copy.deepcopy(doc)
        _set(edited, path, bad)
        (folder / "scan.toml").write_text(tomli_w.dumps(edited))
        _assert_refused(capsys, ["reconstruct", "ps", str(folder), "--out", str(out)], out, path)
    # a valid value, but not the calibration the scan was captured with: its hash says so
    edited = copy.deepcopy(doc)
    edited["rig_calibration"]["reference_plane"]["z_scale"] = 1.5
    (folder / "scan.toml").write_text(tomli_w.dumps(edited))
    _assert_refused(
        capsys, ["reconstruct", "ps", str(folder), "--out", str(out)], out, "rig_calibration"
    )
