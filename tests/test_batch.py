"""lumiform.pipeline.batch and `lumiform inspect-batch`: many parts in parallel.

The parts are height maps of the simulator's pyramid (two good, two with a
0.1 mm deep pocket) and one simulated scan folder; the truth is the verdict and
the values that inspecting each part on its own gives. Parallel runs must give
exactly those, record every part once in the store, and report broken inputs
without stopping the others.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

import lumiform.pipeline.batch as batch_mod
from lumiform import io as lio
from lumiform import sim
from lumiform import store as lstore
from lumiform._grid import grid_mm
from lumiform.cli import main
from lumiform.errors import InputError
from lumiform.inspect import inspect_heightmap
from lumiform.pipeline.batch import find_inputs, run_batch
from lumiform.store import open_store
from lumiform.types import HeightMap

RECIPE = """\
name = "pyramid-20"

[reference]
heightmap = "golden.tiff"
align = false

[[measurement]]
name = "height"
tool = "height"
nominal = 10.0
tol = 0.1

[[defect_rule]]
name = "dents"
kinds = ["dent", "crack", "missing"]
threshold_mm = 0.05
min_area_mm2 = 1.0
"""

PX = (0.25, 0.25)
NAMES = ["p00.tiff", "p01.tiff", "p02.tiff", "p03.tiff"]
VERDICTS = {"p00.tiff": "PASS", "p01.tiff": "FAIL", "p02.tiff": "PASS", "p03.tiff": "FAIL"}


def _part(ref: HeightMap, k: int) -> HeightMap:
    x, y = grid_mm(ref.shape, PX)
    rng = np.random.default_rng(k)
    z = ref.z_mm + rng.normal(0, 0.002, ref.shape)  # each part its own noise
    if k % 2:
        z = np.where((x - 3) ** 2 + (y + 2) ** 2 < 1.5**2, z - 0.1, z)
    return HeightMap(z, PX)


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    """A folder of four parts, the golden map and the recipe (both skipped as inputs)."""
    folder = tmp_path_factory.mktemp("batch") / "line3"
    folder.mkdir()
    ref = HeightMap(sim.render_truth("pyramid-20", (100, 100), PX).height_mm, PX)
    lio.write_heightmap_tiff(folder / "golden.tiff", ref)
    for k, name in enumerate(NAMES):
        lio.write_heightmap_tiff(folder / name, _part(ref, k))
    (folder / "recipe.toml").write_text(RECIPE)
    (folder / "notes.txt").write_text("not a part")
    (folder / "empty-subfolder").mkdir()
    recipe = lstore.read_recipe(folder / "recipe.toml")
    truth = {
        name: inspect_heightmap(lio.read_heightmap(folder / name), recipe, reference=ref)
        for name in NAMES
    }
    assert {n: r.verdict for n, r in truth.items()} == VERDICTS
    return folder, truth


@pytest.fixture
def broken(parts, tmp_path):
    """The parts plus one truncated TIFF, in a folder of their own."""
    folder, _truth = parts
    out = tmp_path / "with-junk"
    out.mkdir()
    for p in folder.iterdir():
        if p.is_file():
            (out / p.name).write_bytes(p.read_bytes())
    (out / "p04.tiff").write_bytes((folder / "p00.tiff").read_bytes()[:300])
    return out


def _same(item, truth):
    assert item.status == truth.verdict
    assert item.result.measurements == truth.measurements  # bit-identical, any worker
    assert item.result.defects == truth.defects
    assert item.result.recipe_hash == truth.recipe_hash


def test_find_inputs_skips_reference_recipe_and_others(parts):
    folder, _truth = parts
    assert [p.name for p in find_inputs(folder)] == ["golden.tiff", *NAMES]
    assert [p.name for p in find_inputs(folder, exclude=[folder / "golden.tiff"])] == NAMES
    with pytest.raises(InputError, match="not a folder"):
        find_inputs(folder / "p00.tiff")


def test_processes_match_single_inspections_and_store_each_once(broken, parts, tmp_path):
    _folder, truth = parts
    seen = []
    db = tmp_path / "results.db"
    with open_store(db) as store:
        report = run_batch(
            broken,
            broken / "recipe.toml",
            workers=2,
            store=store,
            out_dir=tmp_path / "out",
            progress=lambda item, done, total: seen.append((item.part_id, done, total)),
        )
    assert report.workers == "2 processes"
    assert [i.part_id for i in report.items] == [*NAMES, "p04.tiff"]  # input order
    for item in report.items[:4]:
        _same(item, truth[item.part_id])
        assert item.row_id is not None and item.error is None
    junk = report.items[4]
    assert junk.status == "ERROR" and "p04.tiff" in junk.error and junk.result is None
    assert (report.count("PASS"), report.count("FAIL"), report.count("ERROR")) == (2, 2, 1)
    assert report.exit_code == 2
    assert sorted(d for _n, d, _t in seen) == [1, 2, 3, 4, 5] and {t for *_x, t in seen} == {5}
    with open_store(db, readonly=True) as store:  # the parent recorded each part once
        rows = store.query()
        assert sorted(r.part_id for r in rows) == NAMES
        for r in rows:
            assert r.verdict == VERDICTS[r.part_id] and r.scan_path == str(broken / r.part_id)
            assert r.result.measurements == truth[r.part_id].measurements
    written = json.loads((tmp_path / "out" / "batch.json").read_text())
    assert (written["n"], written["error"], written["exit_code"]) == (5, 1, 2)
    for name in NAMES:
        got = lstore.read_result(tmp_path / "out" / f"{name}.json")
        assert got.verdict == VERDICTS[name]
    assert not (tmp_path / "out" / "p04.tiff.json").exists()


def test_per_item_failures_do_not_stop_the_batch(parts, tmp_path, monkeypatch):
    folder, truth = parts
    real = batch_mod.inspect_source

    def buggy(source, recipe):
        if Path(source).name == "p02.tiff":
            raise ZeroDivisionError("a bug in a tool")
        return real(source, recipe)

    monkeypatch.setattr(batch_mod, "inspect_source", buggy)  # workers=1: in this process
    report = run_batch(folder, folder / "recipe.toml", workers=1)
    assert report.workers == "in process"
    assert [i.status for i in report.items] == ["PASS", "FAIL", "ERROR", "FAIL"]
    bug = report.items[2]
    assert bug.error.startswith("internal error: ZeroDivisionError: a bug in a tool (a bug in ")
    assert "Traceback" in bug.detail and bug.internal and report.exit_code == 3
    log = Path(re.search(r"the traceback is in (\S+);", bug.error).group(1))
    assert "ZeroDivisionError: a bug in a tool" in log.read_text()  # the same line as the CLI
    monkeypatch.undo()
    # the store refuses the writes (read-only): each inspected part becomes an ERROR saying so
    db = tmp_path / "ro.db"
    open_store(db).close()
    with open_store(db, readonly=True) as ro:
        report = run_batch(folder, folder / "recipe.toml", workers=1, store=ro)
    assert {i.status for i in report.items} == {"ERROR"}
    assert report.items[0].error.startswith("inspected (PASS) but ")
    assert "read-only" in report.items[0].error and report.items[0].result is not None
    for item in report.items:
        assert item.result.measurements == truth[item.part_id].measurements


def _crashing_task(source: str, recipe_path: str):
    """Kills its worker process on p01 (as a segfault in native code would)."""
    if source.endswith("p01.tiff"):
        os._exit(3)
    return batch_mod._inspect_task(source, recipe_path)


def test_a_worker_that_dies_fails_only_its_item(parts):
    folder, truth = parts
    sources = [str(folder / name) for name in NAMES]
    items = list(batch_mod._local(sources, str(folder / "recipe.toml"), 2, task=_crashing_task))
    assert sorted(i.part_id for i in items) == NAMES  # each once
    by_name = {i.part_id: i for i in items}
    dead = by_name.pop("p01.tiff")
    assert dead.status == "ERROR" and "worker process died" in dead.error
    for name, item in by_name.items():
        _same(item, truth[name])


def test_bad_batch_input_fails_before_any_work(parts, tmp_path):
    folder, _truth = parts
    recipe = folder / "recipe.toml"
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no scan folders"):
        run_batch(tmp_path / "empty", recipe)
    with pytest.raises(InputError, match="not a folder"):
        run_batch(tmp_path / "missing", recipe)
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(InputError, match="whole number >= 1"):
            run_batch(folder, recipe, workers=bad)
    with pytest.raises(InputError, match="does not apply with `scheduler`"):
        run_batch(folder, recipe, workers=2, scheduler="tcp://127.0.0.1:8786")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError, match="not a folder; choose another --out"):
        run_batch(folder, recipe, out_dir=tmp_path / "afile")
    (tmp_path / "bad.toml").write_text(RECIPE.replace("tol = 0.1", "tolerance = 0.1"))
    with pytest.raises(InputError, match="tolerance"):
        run_batch(folder, tmp_path / "bad.toml")


def test_cli_exit_codes_and_store(parts, broken, tmp_path, capsys):
    folder, _truth = parts
    db = tmp_path / "r.db"
    args = ["--recipe", str(folder / "recipe.toml"), "--store", str(db), "--workers", "1"]
    good = tmp_path / "good"
    good.mkdir()
    for name in ("p00.tiff", "p02.tiff", "golden.tiff"):
        (good / name).write_bytes((folder / name).read_bytes())
    recipe_in_good = ["--recipe", str(folder / "recipe.toml")]
    # golden.tiff in another folder than the recipe's is a part like any other: it passes
    assert main(["inspect-batch", str(good), *recipe_in_good, "--no-store", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "3 PASS, 0 FAIL, 0 ERROR" in out and "recorded" not in out
    assert main(["inspect-batch", str(folder), *args]) == 1
    out = capsys.readouterr().out
    assert "2 PASS, 2 FAIL, 0 ERROR" in out and "dents: 1 defect(s)" in out
    own = ["--recipe", str(broken / "recipe.toml"), "--store", str(db), "--workers", "1"]
    assert main(["inspect-batch", str(broken), *own, "--json"]) == 2
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert (report["pass"], report["fail"], report["error"]) == (2, 2, 1)
    assert "p04.tiff" in captured.err  # the error shows as it happens
    # the same four parts (copies) under the same recipe: reported from the store, not
    # recorded twice (issue 16)
    assert [i["recorded_before"] for i in report["items"]] == [True] * 4 + [False]
    with open_store(db) as store:
        assert store.count() == 4
    # bad input: exit 2, and nothing recorded or created
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\nunknown_key = 1\n")
    fresh = tmp_path / "fresh.db"
    assert main(["inspect-batch", str(folder), "--recipe", str(bad), "--store", str(fresh)]) == 2
    assert "unknown_key" in " ".join(capsys.readouterr().err.split()) and not fresh.exists()
    assert main(["inspect-batch", str(folder), *args, "--no-store"]) == 2
    assert "contradict" in " ".join(capsys.readouterr().err.split())
    assert main(["inspect-batch", str(tmp_path / "nope"), *args]) == 2
    with open_store(db) as store:
        assert store.count() == 4


@pytest.mark.slow
def test_scan_folders_are_reconstructed(tmp_path):
    folder = tmp_path / "scans"
    scan = sim.simulate_ps_scan("pyramid-20", seed=3)
    lio.write_scan(scan, folder / "scan01")
    (tmp_path / "h.toml").write_text(
        'name = "height only"\n[[measurement]]\nname = "height"\ntool = "height"\n'
        "nominal = 10.0\ntol = 0.3\n"
    )
    report = run_batch(folder, tmp_path / "h.toml", workers=1)
    (item,) = report.items
    assert item.part_id == "scan01" and item.status == "PASS", item.error
    assert abs(item.result.measurements["height"] - 10.0) < 0.3


def test_dask_cluster_runs_the_same_work(parts, broken, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    _folder, truth = parts
    db = tmp_path / "dask.db"
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        protocol="tcp",
        dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://")
        with open_store(db) as store:
            report = run_batch(broken, broken / "recipe.toml", scheduler=address, store=store)
        assert report.workers == f"dask {address}"
        for item in report.items[:4]:
            _same(item, truth[item.part_id])
        assert report.items[4].status == "ERROR" and report.exit_code == 2
        args = ["inspect-batch", str(broken), "--recipe", str(broken / "recipe.toml")]
        assert main([*args, "--scheduler", address, "--store", str(db), "--again"]) == 2
    with open_store(db) as store:
        assert store.count() == 8 and store.count(verdict="FAIL") == 4
        assert sum(r.repeat_of is not None for r in store.query()) == 4  # marked
    monkeypatch.setattr(batch_mod, "SCHEDULER_TIMEOUT_S", 0.5)
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        run_batch(broken, broken / "recipe.toml", scheduler="tcp://127.0.0.1:9")
    with pytest.raises(InputError, match="not a Dask scheduler address"):
        run_batch(broken, broken / "recipe.toml", scheduler="localhost")


def test_reports_written_by_the_workers(broken, parts, tmp_path, capsys):
    """`inspect-batch --report DIR`: every inspected part gets its own HTML report
    (written by the worker process that holds its maps; its verdict on the page), the
    broken input none; the JSON lists each page."""
    _folder, truth = parts
    pages = tmp_path / "reports"
    code = main(
        ["inspect-batch", str(broken), "--recipe", str(broken / "recipe.toml"), "--workers", "2",
         "--no-store", "--report", str(pages), "--json"]
    )  # fmt: skip
    assert code == 2  # the broken TIFF
    items = {i["part_id"]: i for i in json.loads(capsys.readouterr().out)["items"]}
    for name in NAMES:
        page = pages / f"{name}.html"
        assert items[name]["report_path"] == str(page)
        html = page.read_text(encoding="utf-8")
        # the page's own verdict (its title); the part's name is not on the page (a
        # search for 'p02' in it only ever matched base64 image data)
        assert f"<title>{truth[name].verdict} — " in html
        assert (pages / f"{name}_figures").is_dir()
    assert items["p04.tiff"]["report_path"] is None
    assert sorted(p.name for p in pages.glob("*.html")) == [f"{n}.html" for n in NAMES]


def test_a_report_that_cannot_be_written_is_an_error_naming_the_verdict(
    parts, tmp_path, monkeypatch
):
    """The part was inspected, its report was not: the item is an ERROR that says the
    verdict and why, never a PASS whose report is missing; a --report path that is a
    file fails before any work."""
    folder, _truth = parts
    import lumiform.report.write as report_mod

    def full_disk(path, *args, **kwargs):
        raise InputError(f"cannot write {path}: No space left on device.")

    monkeypatch.setattr(report_mod, "write_report", full_disk)
    batch = run_batch(folder, folder / "recipe.toml", workers=1, report_dir=tmp_path / "r")
    assert [i.status for i in batch.items] == ["ERROR"] * 4
    assert batch.items[0].error.startswith("inspected (PASS) but cannot write")
    assert batch.items[1].error.startswith("inspected (FAIL) but cannot write")
    assert all(i.report_path is None and i.result is None for i in batch.items)
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(InputError, match="not a folder; choose another --report"):
        run_batch(folder, folder / "recipe.toml", workers=1, report_dir=tmp_path / "a-file")
