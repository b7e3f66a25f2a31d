"""The cases of issue 16, one test each: tracebacks, silently wrong results, misleading messages.

Each case was reproduced on the code before the fix (a traceback and exit 1,
an exit 0 with a wrong result, or a message naming an API argument); the test
states the outcome the fix gives. The generic sweeps are in
``test_file_corruption.py`` (every key of every file kind) and
``test_readers_property.py`` (hypothesis); kills are in ``test_kills.py``.
"""

from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tifffile
import tomli_w

from lumiform import io as lio
from lumiform import sim
from lumiform.cli import main
from lumiform.pipeline import sl as pipeline_sl
from lumiform.pipeline.ring import simulate_ring_scan
from lumiform.types import HeightMap, Scan


def _refused(capsys, args: list[str], *, code: int = 2) -> str:
    """Run the command; assert `code`, one error line on stderr, nothing on stdout; the line.

    Progress lines (``· solving photometric stereo``) may precede the error.
    """
    assert main(args) == code
    out = capsys.readouterr()
    lines = [line for line in out.err.strip().splitlines() if not line.startswith("·")]
    assert out.out == "" and len(lines) == 1, out
    return lines[0]


@pytest.fixture(scope="module")
def scans(tmp_path_factory) -> dict[str, Path]:
    """Small scans of the three modalities (the fuzzing that found the tracebacks used these)."""
    root = tmp_path_factory.mktemp("scans")
    cam = sim.OrthographicCamera(96, 96, (0.8, 0.8), bit_depth=12)
    ps = sim.simulate_ps_scan("pyramid-50", rig=sim.PhotometricRig(camera=cam, supersample=1))
    return {
        "ps": lio.write_scan(ps, root / "ps"),
        "ring": lio.write_scan(simulate_ring_scan("seed-convex", shape=(60, 80)), root / "ring"),
        "sl": lio.write_scan(
            pipeline_sl.simulate_sl_scan("sphere", width_px=96, height_px=54), root / "sl"
        ),
    }


def _edited(scans, kind: str, tmp_path: Path, edit) -> Path:
    folder = tmp_path / f"{kind}-edited"
    shutil.copytree(scans[kind], folder)
    doc = tomllib.loads((folder / "scan.toml").read_text())
    edit(doc)
    (folder / "scan.toml").write_text(tomli_w.dumps(doc))
    return folder


def _set(path: str, value):
    def edit(doc):
        *owners, key = path.split(".")
        table = doc
        for name in owners:
            table = table[name]
        table[key] = value

    return edit


# ---------------------------------------------------------------------- scan.toml tracebacks

#: (modality, key, bad value, what the message must name): each was a traceback, exit 1.
SCAN_TRACEBACKS = [
    ("ps", "camera.pixel_size_mm", "0.1", "camera.pixel_size_mm"),  # float('0') of a str
    ("ps", "camera.pixel_size_mm", 0.1, "camera.pixel_size_mm"),  # 'float' not subscriptable
    ("ps", "part.width_mm", "abc", "part.width_mm"),  # measurement_table float()
    ("ring", "lights.ring_radius_mm", 20.0, "lights.ring_radius_mm"),  # tuple(float)
    ("ring", "lights.ring_height_mm", True, "lights.ring_height_mm"),
    ("ring", "lights.camera_height_mm", "abc", "lights.camera_height_mm"),
    ("ring", "lights.beam_exponent", [1, 2], "lights.beam_exponent"),
    ("ring", "lights.lobe_exponent", {"x": 1}, "lights.lobe_exponent"),
    ("ring", "targets.plate_height_mm", float("nan"), "targets.plate_height_mm"),  # LinAlgError
    ("ring", "targets.sphere_radius_mm", float("inf"), "targets.sphere_radius_mm"),
    ("ring", "targets.sphere_height_mm", "abc", "targets.sphere_height_mm"),
    ("ring", "part.height_mm", "abc", "part.height_mm"),  # '<' between str and int
    ("ring", "part.height_mm", 0, "part.height_mm"),  # ZeroDivisionError
    ("sl", "camera.bit_depth", "abc", "camera.bit_depth"),  # int('abc')
    ("sl", "structured.width", float("inf"), "structured.width"),  # int(inf)
    ("sl", "structured.bits", "x", "structured.bits"),
    ("sl", "structured.stripe_px", [8], "structured.stripe_px"),
    ("sl", "structured.roles", 3, "structured.roles"),
    ("sl", "structured.model.L_mm", "abc", "structured.model.L_mm"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "key", "value", "named"), SCAN_TRACEBACKS)
def test_scan_toml_values_that_crashed_are_one_line_errors(
    scans, tmp_path, capsys, kind, key, value, named
):
    folder = _edited(scans, kind, tmp_path, _set(key, value))
    out = tmp_path / "out"
    line = _refused(capsys, ["reconstruct", kind, str(folder), "--out", str(out)])
    assert f"`{named}`" in line and "scan.toml" in line, line
    assert not out.exists()


# ---------------------------------------------------------------------- CLI numbers


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "ps", "--seed", "-1"],
        ["simulate", "ring", "--seed", "-1", "--size", "40x30"],
        ["simulate", "sl", "--seed", "-1", "--size", "64x36"],
        ["demo", "--seed", "-1"],
        ["demo", "inspection", "--seed", "-1", "--count", "2"],
    ],
)
def test_negative_seed_is_an_input_error(tmp_path, capsys, args):
    out = tmp_path / "o"
    line = _refused(capsys, [*args, "--out", str(out)])
    assert "`seed` must be a whole number >= 0; got -1" in line
    assert not out.exists()


def test_zero_camera_width_is_an_input_error(tmp_path, capsys):
    line = _refused(capsys, ["simulate", "sl", "--size", "0x360", "--out", str(tmp_path / "o")])
    assert "--size must be at least 16x16 pixels; got 0x360" in line  # was a ZeroDivisionError


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "sl", "--size", "100000000x36"],
        ["simulate", "ring", "--size", "200000x200000"],
        ["sl", "patterns", "--size", "100000000x768"],
    ],
)
def test_work_larger_than_memory_is_refused_before_allocating(tmp_path, capsys, args):
    line = _refused(capsys, [*args, "--out", str(tmp_path / "o")])
    assert "GB of memory" in line and "available" in line  # was a MemoryError after minutes


def test_nan_distance_is_refused_not_a_flat_plane(tmp_path, capsys):
    for value in ("nan", "inf"):
        out = tmp_path / value
        line = _refused(capsys, ["simulate", "sl", "--distance-mm", value, "--out", str(out)])
        assert "`distance_mm`" in line and "finite" in line and not out.exists()
    line = _refused(capsys, ["simulate", "sl", "--distance-mm", "-1", "--out", str(out)])
    assert "`distance_mm`" in line and "background_mm" not in line


def test_existing_output_is_refused_before_the_simulation(tmp_path, capsys, monkeypatch):
    def never(*_args, **_kw):
        raise AssertionError("the simulation ran before the output was checked")

    monkeypatch.setattr(sim, "simulate_ps_scan", never)
    monkeypatch.setattr(pipeline_sl, "simulate_sl_scan", never)
    (tmp_path / "exists").mkdir()
    for kind in ("ps", "sl"):
        line = _refused(capsys, ["simulate", kind, "--out", str(tmp_path / "exists")])
        assert "already exists" in line and "--overwrite" in line


# ---------------------------------------------------------------------- height-map metadata


def _tiff(path: Path, description: dict, value: float = 500.0) -> Path:
    z = np.full((8, 8), value, np.float32)
    tifffile.imwrite(path, z, description=json.dumps(description), metadata=None)
    return path


def test_micrometre_height_map_is_converted_not_read_as_mm(tmp_path):
    head = {"format": "lumiform-heightmap", "format_version": 1, "pixel_size_mm": [0.1, 0.1]}
    hm = lio.read_heightmap_tiff(_tiff(tmp_path / "um.tif", {**head, "unit": "um"}))
    assert float(hm.z_mm[0, 0]) == pytest.approx(0.5) and hm.meta["converted_from_unit"] == "um"
    hm = lio.read_heightmap_tiff(_tiff(tmp_path / "nm.tif", {**head, "unit": "nm"}))
    assert float(hm.z_mm[0, 0]) == pytest.approx(5e-4)


def test_height_map_metadata_that_crashed_is_one_line_error(tmp_path, capsys):
    head = {"format": "lumiform-heightmap", "format_version": 1}
    for bad, named in (
        ({"pixel_size_mm": ["a", 0.1]}, "`pixel_size_mm[0]`"),  # float('a'): a traceback
        ({"pixel_size_mm": [0.1, 0.1], "unit": "inch"}, "`unit`"),  # silently read as mm
        ({"pixel_size_mm": [0.1, 0.1], "meta": 3}, "`meta`"),  # silently dropped
    ):
        path = _tiff(tmp_path / "bad.tif", {**head, **bad})
        line = _refused(capsys, ["measure", str(path)])
        assert named in line and "ImageDescription" in line, line


# ---------------------------------------------------------------------- silently wrong


def test_recipe_that_judges_nothing_is_refused(tmp_path, capsys):
    recipe = tmp_path / "empty.toml"
    recipe.write_text('name = "anything goes"\n')
    hm = tmp_path / "h.tiff"
    lio.write_heightmap_tiff(hm, HeightMap(np.zeros((20, 20)), (0.5, 0.5)))
    line = _refused(capsys, ["inspect", str(hm), "--recipe", str(recipe), "--no-store"])
    assert "judges nothing" in line  # it PASSed every part, cracked ones too


@pytest.mark.slow
@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda a: a // 300, "is dark"),
        (lambda a: np.minimum(a.astype(np.int64) * 40, 4095).astype(np.uint16), "is saturated"),
        (lambda a: np.repeat(a[:1], len(a), axis=0), "identical pixel for pixel"),
        (
            lambda a: np.random.default_rng(0).integers(0, 4096, a.shape).astype(np.uint16),
            "do not fit a surface lit by the calibrated lights",
        ),
    ],
)
def test_implausible_photometric_images_are_refused(scans, tmp_path, capsys, edit, message):
    """Saturated and identical images read as "no part above the base … lower threshold_mm";
    pure noise gave a sub-pixel part with no warning (issue 16)."""
    scan = lio.read_scan(scans["ps"])
    frames = dict(scan.frames)
    frames["part"] = edit(np.asarray(frames["part"]))
    folder = lio.write_scan(Scan(frames, dict(scan.meta)), tmp_path / "bad")
    line = _refused(capsys, ["reconstruct", "ps", str(folder), "--out", str(tmp_path / "o")])
    assert message in line and "threshold_mm" not in line, line


@pytest.mark.slow
def test_black_ring_image_is_refused_not_zero_height(scans, tmp_path, capsys):
    scan = lio.read_scan(scans["ring"])
    frames = {**scan.frames, "part": np.zeros_like(scan.frames["part"])}
    folder = lio.write_scan(Scan(frames, dict(scan.meta)), tmp_path / "black")
    line = _refused(capsys, ["reconstruct", "ring", str(folder), "--out", str(tmp_path / "o")])
    assert "is dark" in line  # was "extreme height 0.0000 mm", exit 0


# ---------------------------------------------------------------------- misleading messages


def test_store_messages_name_no_api_argument(tmp_path, capsys):
    line = _refused(capsys, ["results", "list", "--store", str(tmp_path / "none.db")])
    assert "readonly=True" not in line
    tifffile.imwrite(tmp_path / "h.tif", np.zeros((4, 4), np.float32))  # no pixel size
    line = _refused(capsys, ["measure", str(tmp_path / "h.tif")])
    assert "resolution tags" in line and "from Python" in line  # the CLI user's fix first


def test_store_refusing_the_record_says_what_was_written(tmp_path, capsys, monkeypatch):
    """When the store write failed, the report and JSON were already written, unsaid."""
    from lumiform.store.sql import _SQLStore

    recipe = tmp_path / "r.toml"
    recipe.write_text('name = "h"\n[[measurement]]\nname = "h"\ntool = "height"\nmax = 1\n')
    hm = tmp_path / "h.tiff"
    z = np.zeros((40, 40))
    z[10:30, 10:30] = 0.5
    lio.write_heightmap_tiff(hm, HeightMap(z, (0.5, 0.5)))

    def refuse(self, rows):
        from lumiform.errors import InputError

        raise InputError(f"{self.location}: cannot write the results store (disk full).")

    monkeypatch.setattr(_SQLStore, "add_many", refuse)
    out = tmp_path / "r.json"
    args = ["inspect", str(hm), "--recipe", str(recipe), "--out", str(out)]
    line = _refused(capsys, [*args, "--store", str(tmp_path / "s.db")])
    assert "inspected (PASS) and wrote the result" in line and "NOT recorded" in line
    assert out.exists()


def test_an_internal_error_is_exit_3_with_a_log_not_a_fail(tmp_path, capsys, monkeypatch):
    """A crash exited 1, which `inspect` uses for FAIL: a line controller saw a rejected part."""
    import lumiform.pipeline

    recipe = tmp_path / "r.toml"
    recipe.write_text('name = "h"\n[[measurement]]\nname = "h"\ntool = "height"\nmax = 1\n')

    def bug(*_args, **_kw):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(lumiform.pipeline, "inspect_source", bug)
    monkeypatch.setenv("LUMIFORM_LOG_DIR", str(tmp_path / "logs"))
    args = ["inspect", str(tmp_path), "--recipe", str(recipe), "--no-store"]
    line = _refused(capsys, args, code=3)
    assert line.startswith("internal error: ZeroDivisionError: float division by zero")
    (log,) = (tmp_path / "logs").iterdir()
    assert str(log) in line and "Traceback" in log.read_text() and "inspect" in log.read_text()


# ---------------------------------------------------------------------- re-inspections

REINSPECT_RECIPE = 'name = "top"\n[[measurement]]\nname = "top"\ntool = "height"\nmax = 1.5\n'


def _parts(folder: Path) -> Path:
    """Three height maps (tops 1.0, 1.2, 2.0 mm: two PASS, one FAIL) and a recipe."""
    folder.mkdir()
    for k, top in enumerate((1.0, 1.2, 2.0)):
        z = np.zeros((24, 24))
        z[6:18, 6:18] = top
        lio.write_heightmap_tiff(folder / f"p{k}.tiff", HeightMap(z, (0.5, 0.5)))
    (folder / "recipe.toml").write_text(REINSPECT_RECIPE)
    return folder


def _summary(capsys, db: Path, *extra: str) -> dict:
    assert main(["results", "summary", "--store", str(db), "--json", *extra]) == 0
    (group,) = json.loads(capsys.readouterr().out)
    return group


@pytest.mark.slow
def test_reinspection_is_marked_and_counted_once(tmp_path, capsys):
    """Rerunning the same scans recorded them again and yield counted them twice (issue 16).

    Truth: three parts, two PASS (top <= 1.5 mm) — yield 66.7 % however often
    they are inspected; a copy of a part under another name is the same scan.
    """
    line = _parts(tmp_path / "line")
    db = tmp_path / "r.db"
    batch = ["inspect-batch", str(line), "--recipe", str(line / "recipe.toml")]
    batch += ["--store", str(db), "--workers", "1", "--json"]
    assert main(batch) == 1
    first = json.loads(capsys.readouterr().out)
    assert [i["recorded_before"] for i in first["items"]] == [False] * 3

    assert main(batch) == 1  # run again: nothing inspected again, the stored verdicts
    again = json.loads(capsys.readouterr().out)
    assert [i["recorded_before"] for i in again["items"]] == [True] * 3
    assert [i["status"] for i in again["items"]] == ["PASS", "PASS", "FAIL"]
    assert [i["row_id"] for i in again["items"]] == [i["row_id"] for i in first["items"]]

    assert main([*batch, "--again"]) == 1  # asked for: inspected and marked
    forced = json.loads(capsys.readouterr().out)
    assert [i["repeat_of"] for i in forced["items"]] == [i["row_id"] for i in first["items"]]

    shutil.copy(line / "p1.tiff", tmp_path / "renamed.tiff")
    args = ["inspect", str(tmp_path / "renamed.tiff"), "--recipe", str(line / "recipe.toml")]
    assert main([*args, "--store", str(db)]) == 0
    note = " ".join(capsys.readouterr().err.split())
    assert f"inspection {first['items'][1]['row_id']}" in note and "counts it once" in note

    once = _summary(capsys, db)
    assert (once["n"], once["n_pass"], once["reinspections_not_counted"]) == (3, 2, 4)
    assert once["yield_pct"] == pytest.approx(200 / 3)
    every = _summary(capsys, db, "--all-inspections")
    assert (every["n"], every["n_pass"], every["reinspections_not_counted"]) == (7, 5, 0)

    assert main(["results", "list", "--store", str(db), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["repeat_of"] is None for r in rows] == [True] * 3 + [False] * 4
