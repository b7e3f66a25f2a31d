"""Property tests of every file reader: hostile values give InputError, never a traceback.

Each test starts from a valid file, lets hypothesis replace one value anywhere
in it by a type-swapped, missing, extra, NaN, infinite or out-of-range value,
and asserts that the reader either returns a valid record or raises
:class:`~lumiform.errors.InputError` with a one-line message naming the file
— never another exception (issue 16: 21 tracebacks came from unchecked
``float()``, ``int()`` and ``.get()`` on values read from files). Mutations
that can never be valid (NaN, an unknown key) must be refused.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from typing import Any

import numpy as np
import pytest
import tifffile
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lumiform.calibrate import CameraIntrinsics, Chessboard
from lumiform.calibrate.camera import CalibrationView, CameraCalibration, RejectedView
from lumiform.calibrate.procam import ProcamCalibration, ProcamView
from lumiform.camera_model import LensDistortion
from lumiform.errors import InputError
from lumiform.inspect import GoldenModel, inspect_heightmap, parse_recipe
from lumiform.io import read_camera_calibration, read_heightmap_tiff, write_camera_calibration
from lumiform.io.procam import read_procam_calibration, write_procam_calibration
from lumiform.store import read_golden_model, read_result, write_golden_model, write_result
from lumiform.types import HeightMap

SETTINGS = settings(
    max_examples=60,
    deadline=None,  # a shared, loaded machine: time is not the property
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

#: Values a hostile (or careless) user puts where another was expected.
HOSTILE = st.one_of(
    st.text(max_size=8),
    st.sampled_from(["", "0.1", "5 mm", "nan", "true"]),
    st.integers(min_value=-(2**64), max_value=2**64),
    st.sampled_from([0, -1, 1, 2**31, -(2**31)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1e-300, 1e300]),
    st.booleans(),
    st.lists(st.integers(-3, 3), max_size=4),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.dictionaries(st.sampled_from(["a", "x", "fx"]), st.integers(-2, 2), max_size=2),
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path and list index path of a parsed document."""
    out = []
    if isinstance(doc, dict):
        for key, value in doc.items():
            out.append((*prefix, key))
            out.extend(_paths(value, (*prefix, key)))
    elif isinstance(doc, list):
        for i, value in enumerate(doc):
            out.append((*prefix, i))
            out.extend(_paths(value, (*prefix, i)))
    return out


def _mutate(doc: dict, data: st.DataObject, *, protected: tuple[str, ...] = ()) -> tuple:
    """Replace, delete or add one value of `doc` in place; return (what, path)."""
    paths = [p for p in _paths(doc) if p[0] not in protected]
    path = data.draw(st.sampled_from(paths), label="path")
    owner = doc
    for key in path[:-1]:
        owner = owner[key]
    action = data.draw(st.sampled_from(["replace", "replace", "delete", "extra"]), label="do")
    if action == "delete" and isinstance(owner, dict):
        del owner[path[-1]]
    elif action == "extra" and isinstance(owner, dict):
        owner[data.draw(st.sampled_from(["colour", "fx_mm", "unit2"]), label="key")] = 1
    else:
        action = "replace"
        owner[path[-1]] = data.draw(HOSTILE, label="value")
    return action, path


def _one_line(err: InputError, name: str) -> None:
    text = str(err)
    assert "\n" not in text and name in text, text


# ---------------------------------------------------------------------- camera calibration


def _camera_calibration() -> CameraCalibration:
    cam = CameraIntrinsics(800.0, 810.0, 320.0, 240.0, 640, 480, LensDistortion(k1=-0.1))
    views = (CalibrationView(0, "a.png", 0.2, (0.1, 0.2, 0.3), (1.0, 2.0, 400.0)),)
    rejected = (RejectedView(1, "b.png", "no board found", None),)
    return CameraCalibration(
        cam, 0.25, views, rejected, Chessboard(9, 6, 25.0), "classic", ("F",), 5.0, 2.0
    )


@pytest.fixture(scope="module")
def camera_doc(tmp_path_factory) -> dict:
    path = tmp_path_factory.mktemp("cal") / "camera.toml"
    write_camera_calibration(path, _camera_calibration())
    return tomllib.loads(path.read_text())


@SETTINGS
@given(data=st.data())
def test_camera_calibration_reader(camera_doc, tmp_path, data):
    doc = copy.deepcopy(camera_doc)
    action, path = _mutate(doc, data, protected=("format", "format_version"))
    target = tmp_path / "camera.toml"
    target.write_text(tomli_w.dumps(doc))
    try:
        back = read_camera_calibration(target)
    except InputError as err:
        _one_line(err, str(target))
        return
    assert action != "extra", f"unknown key accepted at {path}"
    assert isinstance(back, CameraCalibration)
    assert all(math.isfinite(v) for v in (back.intrinsics.fx, back.intrinsics.fy, back.rms_px))
    assert back.intrinsics.fx > 0 and back.board.square_mm > 0


# ---------------------------------------------------------------------- procam calibration


@pytest.fixture(scope="module")
def procam_doc(tmp_path_factory) -> dict:
    cam = CameraIntrinsics(3000.0, 3000.0, 640.0, 512.0, 1280, 1024)
    prj = CameraIntrinsics(1900.0, 1900.0, 512.0, 800.0, 1024, 768)
    views = (ProcamView(0, "capture_0", 0.2, 0.1, 63, (0.1, 0.0, 0.0), (1.0, 2.0, 900.0)),)
    cal = ProcamCalibration(
        cam, prj, (0.1, 0.0, 0.0), (90.0, -620.0, -230.0), 0.3, 0.2, 0.25, views, (),
        Chessboard(9, 7, 75.0), ("CALIB_FIX_K3",),
    )  # fmt: skip
    path = tmp_path_factory.mktemp("procam") / "procam.toml"
    write_procam_calibration(path, cal)
    return tomllib.loads(path.read_text())


@SETTINGS
@given(data=st.data())
def test_procam_calibration_reader(procam_doc, tmp_path, data):
    doc = copy.deepcopy(procam_doc)
    action, path = _mutate(doc, data, protected=("format", "format_version"))
    target = tmp_path / "procam.toml"
    target.write_text(tomli_w.dumps(doc))
    try:
        back = read_procam_calibration(target)
    except InputError as err:
        _one_line(err, str(target))
        return
    assert action != "extra", f"unknown key accepted at {path}"
    assert back.camera.fx > 0 and back.projector.width_px > 0


# ---------------------------------------------------------------------- recipes

RECIPE = {
    "name": "part",
    "reference": {"heightmap": "golden.tiff", "align": True, "max_shift_mm": 2.0},
    "rig": {"modality": "photometric_stereo", "pixel_size_mm": [0.1, 0.1]},
    "measurement": [
        {"name": "h", "tool": "height", "nominal": 25.0, "tol": 0.1},
        {"name": "flat", "tool": "flatness", "max": 0.05, "region_mm": [-5, -5, 5, 5]},
    ],
    "defect_rule": [{"name": "dents", "kinds": ["dent"], "threshold_mm": 0.05, "max_count": 0}],
}


@SETTINGS
@given(data=st.data())
def test_recipe_reader(data):
    doc = copy.deepcopy(RECIPE)
    action, path = _mutate(doc, data)
    text = tomli_w.dumps(doc)
    try:
        recipe = parse_recipe(text, source="part.toml")
    except InputError as err:
        _one_line(err, "part.toml")
        return
    assert action != "extra", f"unknown key accepted at {path}"
    assert recipe.measurements or recipe.defect_rules  # a recipe judges something
    for m in recipe.measurements:
        for limit in (m.lower, m.upper):
            assert limit is None or math.isfinite(limit)


# ---------------------------------------------------------------------- height-map TIFF metadata

DESCRIPTION = {
    "format": "lumiform-heightmap",
    "format_version": 1,
    "unit": "mm",
    "pixel_size_mm": [0.1, 0.2],
    "meta": {"source": "x"},
}


@SETTINGS
@given(data=st.data())
def test_heightmap_tiff_metadata_reader(tmp_path, data):
    doc = copy.deepcopy(DESCRIPTION)
    action, path = _mutate(doc, data, protected=("format", "format_version", "meta"))
    target = tmp_path / "h.tif"
    z = np.full((3, 4), 2.0, np.float32)
    tifffile.imwrite(target, z, description=json.dumps(doc), metadata=None)
    try:
        hm = read_heightmap_tiff(target)
    except InputError as err:
        _one_line(err, str(target))
        return
    assert action != "extra", f"unknown key accepted at {path}"
    dx, dy = hm.pixel_size_mm
    assert math.isfinite(dx) and math.isfinite(dy) and dx > 0 and dy > 0
    unit = doc.get("unit", "mm")
    expected = {"mm": 2.0, "um": 2e-3, "µm": 2e-3, "nm": 2e-6, "m": 2e3}[unit]
    assert float(hm.z_mm[0, 0]) == pytest.approx(expected, rel=1e-6)  # converted, never as mm


# ---------------------------------------------------------------------- result JSON


@pytest.fixture(scope="module")
def result_doc() -> dict:
    y, x = np.mgrid[0:30, 0:30].astype(float)
    flat = np.where((abs(x - 15) < 8) & (abs(y - 15) < 8), 1.0, 0.0)
    bump = 0.3 * np.exp(-((x - 10) ** 2 + (y - 12) ** 2) / 4.0)
    recipe = parse_recipe(
        'name = "t"\n[reference]\nheightmap = "g.tiff"\nalign = false\n'
        '[[measurement]]\nname = "top"\ntool = "height"\nmax = 2\n'
        '[[defect_rule]]\nname = "d"\nthreshold_mm = 0.05\n'
    )
    result = inspect_heightmap(
        HeightMap(flat + bump, (0.5, 0.5)), recipe, reference=HeightMap(flat, (0.5, 0.5))
    )
    assert result.defects  # the mutations reach a defect too
    return json.loads(json.dumps(result.to_dict(), allow_nan=False))


@SETTINGS
@given(data=st.data())
def test_result_json_reader(result_doc, tmp_path, data):
    doc = copy.deepcopy(result_doc)
    action, path = _mutate(doc, data, protected=("format", "meta", "alignment"))
    target = tmp_path / "result.json"
    target.write_text(json.dumps(doc))
    try:
        back = read_result(target)
    except InputError as err:
        _one_line(err, str(target))
        return
    # `measurements` maps names to values: a new name is a measurement kept from before a
    # rejudge, not an unknown key
    assert action != "extra" or path[:1] == ("measurements",), f"unknown key accepted at {path}"
    assert back.verdict in ("PASS", "FAIL")
    assert back.passed == all(j.passed for j in back.judgements)
    write_result(tmp_path / "again.json", back)  # what was accepted can be written back


# ---------------------------------------------------------------------- golden model


@SETTINGS
@given(
    key=st.sampled_from(["pixel_size_mm", "n_parts", "min_spread_mm", "mean_mm", "spread_mm"]),
    value=st.one_of(
        st.sampled_from([np.nan, np.inf, -1.0, 0.0, 0, -3, 2.5]),
        st.just([0.1]),
        st.just([[1.0, np.inf]]),
        st.just([[1.0, 2.0], [3.0, 4.0]]),
        st.just("text"),
        st.just([[-1.0, -1.0], [-1.0, -1.0]]),
    ),
)
def test_golden_model_reader(tmp_path, key, value):
    good = GoldenModel(
        mean=HeightMap(np.ones((2, 2)), (0.1, 0.1)),
        spread_mm=np.full((2, 2), 0.01),
        n_parts=5,
        min_spread_mm=0.005,
    )
    target = tmp_path / "golden.npz"
    write_golden_model(target, good)
    with np.load(target) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays[key] = np.asarray(value)
    np.savez(target, **arrays)
    try:
        model = read_golden_model(target)
    except InputError as err:
        _one_line(err, str(target))
        return
    assert model.n_parts >= 1 and model.min_spread_mm >= 0
    assert all(math.isfinite(v) and v > 0 for v in model.mean.pixel_size_mm)
    valid = np.isfinite(model.mean.z_mm)
    assert np.all(model.spread_mm[valid] >= 0)


def test_hostile_values_include_the_issues_cases():
    """The strategy reaches the values that crashed lumiform (a check on the test itself)."""
    seen = set()

    @settings(max_examples=300, deadline=None)
    @given(HOSTILE)
    def collect(value):
        kind = type(value).__name__
        if isinstance(value, float) and math.isnan(value):
            kind = "nan"
        seen.add(kind)

    collect()
    assert {"str", "int", "float", "nan", "bool", "list", "dict"} <= seen
