"""`lumiform demo inspection`: simulated parts, golden model, reports and the results store."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lumiform import io as lio
from lumiform import store as lstore
from lumiform.cli import main
from lumiform.errors import InputError
from lumiform.io._atomic import temporary_leftovers
from lumiform.pipeline.inspection_demo import DEMO_SHAPE, demo_plan, run_inspection_demo


@pytest.mark.slow
def test_demo_inspection_writes_reports_and_store_and_prints_the_table(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "inspection", "--out", str(out), "--count", "3", "--seed", "4"]) == 0
    printed = capsys.readouterr().out
    assert "lumiform demo inspection" in printed and "3 of 3 verdicts as injected" in printed
    summary = json.loads((out / "demo.json").read_text(encoding="utf-8"))
    parts = summary["parts"]
    assert [p["part_id"] for p in parts] == ["part-01", "part-02", "part-03"]
    # one good part, two with defects (n // 2 good); every verdict is the injected truth
    assert sorted(bool(p["injected"]) for p in parts) == [False, True, True]
    assert all(p["verdict"] == p["expected"] for p in parts) and summary["correct"] == 3
    for p in parts:
        assert (out / p["heightmap"]).is_file() and (out / p["result"]).is_file()
        page = (out / p["report"]).read_text(encoding="utf-8")
        assert f'id="verdict">{p["verdict"]}<' in page and 'id="lf-plotly-gz"' in page
        figs = out / p["report"].replace(".html", "_figures")
        names = sorted(f.name for f in figs.iterdir())
        assert names[:2] == ["deviation.png", "height.png"]
        assert len(names) == 2 + len(p["found"])  # one profile per defect found
        for d in p["injected"]:
            assert d["label"].startswith(d["kind"])
    with lstore.ResultStore(out / "results.sqlite", readonly=True) as store:
        rows = store.query()
        assert sorted(r.part_id for r in rows) == ["part-01", "part-02", "part-03"]
        assert {r.recipe_hash for r in rows} == {summary["recipe_hash"]}
        for r in rows:
            assert (out / r.report_path).is_file() and (out / r.scan_path).is_file()
            assert r.verdict == next(p["verdict"] for p in parts if p["part_id"] == r.part_id)
    hm = lio.read_heightmap(out / "parts" / "part-01.tiff")
    assert hm.shape == DEMO_SHAPE
    assert lstore.read_recipe(out / "recipe.toml").content_hash == summary["recipe_hash"]
    assert temporary_leftovers(out) == []
    # an existing folder is kept (exit 2) unless --overwrite, as by every command
    args = ["demo", "inspection", "--out", str(out), "--count", "1"]
    assert main(args) == 2 and "already exists" in capsys.readouterr().err
    assert len(json.loads((out / "demo.json").read_text())["parts"]) == 3


def test_demo_plan_is_seeded_and_has_the_kinds():
    a = demo_plan(np.random.default_rng(7), 10)
    b = demo_plan(np.random.default_rng(7), 10)
    assert [[d.label() for d in p] for p in a] == [[d.label() for d in p] for p in b]
    kinds = sorted(d.kind for p in a for d in p)
    assert kinds == ["crack", "crack", "dent", "dent", "dent", "dent", "missing"]
    # every injected defect is in the rule's spec (>= 1 mm², >= 0.05 mm): all must be found
    assert all(d.in_spec(1.0, 0.05) for p in a for d in p)
    assert [len(p) for p in demo_plan(np.random.default_rng(0), 1)] == [1]


def test_demo_inspection_bad_arguments(tmp_path, capsys):
    with pytest.raises(InputError, match="at least 1 part"):
        run_inspection_demo(tmp_path / "x", n_parts=0)
    assert not (tmp_path / "x").exists()
    assert main(["demo", "inspection", "--out", str(tmp_path / "y"), "--count", "0"]) == 2
    assert "--count" in capsys.readouterr().err
    assert main(["demo", "inspektion"]) == 2
    assert "unknown demo 'inspektion'" in capsys.readouterr().err
    assert main(["demo", "--count", "3"]) == 2
    assert "applies to `lumiform demo inspection` only" in capsys.readouterr().err
    assert main(["demo", "inspection", "--part", "cube-20"]) == 2
    assert not (tmp_path / "y").exists() and list(tmp_path.iterdir()) == []
    # a folder that is not an earlier demo's output is never replaced
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("keep me")
    mine = ["demo", "inspection", "--out", str(tmp_path / "mine"), "--count", "1"]
    assert main(mine) == 2 and "already exists" in capsys.readouterr().err
    assert main([*mine, "--overwrite"]) == 2
    assert "is not the output of an earlier" in capsys.readouterr().err
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "keep me"
