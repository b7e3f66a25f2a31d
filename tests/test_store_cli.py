"""`lumiform results list/show/export/summary` and the capability statistics behind them.

Cp and Cpk are checked against values worked out by hand (in the comments)
from the textbook definitions, Cp = (USL − LSL)/(6σ) and
Cpk = min(USL − μ, μ − LSL)/(3σ) with the sample σ (ddof = 1).
"""

from __future__ import annotations

import csv
import json
import math
from datetime import UTC, datetime, timedelta

import pytest

from lumiform import io as lio
from lumiform import store as lstore
from lumiform.cli import main
from lumiform.errors import InputError
from lumiform.inspect import InspectionResult, judge, parse_recipe
from lumiform.inspect.capability import capability, summarize
from lumiform.store import open_store

RECIPE = """\
name = "bracket"

[[measurement]]
name = "height"
tool = "height"
nominal = 10.0
tol = 0.1

[[measurement]]
name = "flatness"
tool = "flatness"
max = 0.05
"""

# six parts; the last height could not be measured, the fifth is not flat enough
HEIGHTS = [10.00, 10.02, 10.04, 10.06, 10.08, None]
FLATNESS = [0.01, 0.02, 0.03, 0.04, 0.06, 0.02]

# hand-worked: heights 10.00…10.08 → μ = 10.04, Σ(x−μ)² = 0.004, σ² = 0.004/4 = 0.001
SIGMA_H = math.sqrt(0.001)
CP_H = 0.2 / (6 * SIGMA_H)  # (10.1 − 9.9)/(6σ) = 1.05409…
CPK_H = 0.06 / (3 * SIGMA_H)  # min(10.1 − 10.04, 10.04 − 9.9)/(3σ) = 0.06/(3σ) = 0.63246…
# flatness 0.01 0.02 0.03 0.04 0.06 0.02 → μ = 0.03, Σ(x−μ)² = 0.0016, σ² = 0.0016/5
SIGMA_F = math.sqrt(0.0016 / 5)
CPK_F = (0.05 - 0.03) / (3 * SIGMA_F)  # one-sided (USL only) = 0.37268…


def _err(capsys) -> str:
    """stderr with rich's line wrapping undone."""
    return " ".join(capsys.readouterr().err.split())


def _result(recipe, height, flat) -> InspectionResult:
    values = {"height": height, "flatness": flat}
    verdict, judgements = judge(recipe, values, [])
    return InspectionResult(
        verdict=verdict,
        recipe_name=recipe.name,
        recipe_hash=recipe.content_hash,
        judgements=judgements,
        measurements=values,
        defects=(),
    )


@pytest.fixture
def store_path(tmp_path):
    recipe = parse_recipe(RECIPE)
    path = tmp_path / "results.db"
    t0 = datetime(2026, 3, 1, 6, 0, tzinfo=UTC)
    with open_store(path) as store:
        for k, (h, f) in enumerate(zip(HEIGHTS, FLATNESS, strict=True)):
            store.add(_result(recipe, h, f), part_id=f"B{k}", time=t0 + timedelta(minutes=k))
    (tmp_path / "recipe.toml").write_text(RECIPE)
    return path


def test_capability_hand_computed():
    mean, std, cp, cpk = capability([10.00, 10.02, 10.04, 10.06, 10.08], lower=9.9, upper=10.1)
    assert mean == pytest.approx(10.04, abs=1e-12)
    assert std == pytest.approx(SIGMA_H, rel=1e-9)
    assert cp == pytest.approx(1.0540925533894598, rel=1e-9) and cp == pytest.approx(CP_H)
    assert cpk == pytest.approx(0.6324555320336759, rel=1e-9)
    # one limit: no Cp, Cpk is that side's index
    _m, _s, cp, cpk = capability([1.0, 2.0, 3.0], lower=0.0)  # (2 − 0)/(3·1)
    assert cp is None and cpk == pytest.approx(2 / 3)
    _m, _s, cp, cpk = capability([0.01, 0.02, 0.03], upper=0.05)  # (0.05 − 0.02)/(3·0.01)
    assert cp is None and cpk == pytest.approx(1.0)
    # centred process: Cp = Cpk
    _m, _s, cp, cpk = capability([9.9, 10.1], lower=9.0, upper=11.0)
    assert cp == pytest.approx(cpk) and cp == pytest.approx(2.0 / (6 * math.sqrt(0.02)))
    # a process off-centre beyond a limit: Cpk negative
    assert capability([12.0, 12.2], lower=9.0, upper=11.0)[3] < 0
    # undefined: no values, one value, no spread, no limit
    assert capability([]) == (None, None, None, None)
    assert capability([5.0], lower=0, upper=9) == (5.0, None, None, None)
    assert capability([5.0, 5.0], lower=0, upper=9) == (5.0, 0.0, None, None)
    assert capability([1.0, 3.0])[2:] == (None, None)
    with pytest.raises(InputError, match="finite"):
        capability([1.0, float("nan")], lower=0.0, upper=2.0)
    with pytest.raises(InputError, match="must not exceed"):
        capability([1.0, 2.0], lower=3.0, upper=2.0)


def test_summarize_yield_and_capability(store_path):
    with open_store(store_path) as store:
        results = [r.result for r in store.query()]
    s = summarize(results)
    assert (s.n, s.n_pass) == (6, 4) and s.yield_pct == pytest.approx(400 / 6)
    height, flat = s.measurements
    assert (height.name, height.unit, height.n, height.n_missing) == ("height", "mm", 5, 1)
    assert (height.lower, height.upper) == (9.9, 10.1)
    assert height.mean == pytest.approx(10.04) and height.std == pytest.approx(SIGMA_H)
    assert height.cp == pytest.approx(CP_H) and height.cpk == pytest.approx(CPK_H)
    assert height.yield_pct == pytest.approx(500 / 6)  # "could not be measured" fails
    assert (flat.n, flat.lower, flat.upper, flat.cp) == (6, None, 0.05, None)
    assert flat.cpk == pytest.approx(CPK_F) and flat.yield_pct == pytest.approx(500 / 6)
    # judged again by a tighter recipe: its limits count
    tight = parse_recipe(RECIPE.replace("tol = 0.1", "tol = 0.05"))
    h2 = summarize(results, recipe=tight).measurements[0]
    assert (h2.lower, h2.upper) == (9.95, 10.05)
    assert h2.cp == pytest.approx(0.1 / (6 * SIGMA_H))  # 0.52705
    assert h2.cpk == pytest.approx(0.01 / (3 * SIGMA_H))  # min(0.01, 0.09)/(3σ) = 0.10541
    assert h2.yield_pct == pytest.approx(50.0)  # 10.00, 10.02, 10.04 of six
    other = _result(tight, 10.0, 0.01)
    with pytest.raises(InputError, match="different limits"):
        summarize([*results, other])
    assert summarize([]).yield_pct == 0.0 and summarize([]).measurements == ()


def test_results_summary_command(store_path, capsys):
    assert main(["results", "summary", "--store", str(store_path), "--json"]) == 0
    (group,) = json.loads(capsys.readouterr().out)
    assert group["recipe_name"] == "bracket" and group["n"] == 6 and group["n_pass"] == 4
    height = group["measurements"][0]
    assert height["cp"] == pytest.approx(CP_H) and height["cpk"] == pytest.approx(CPK_H)
    assert main(["results", "summary", "--store", str(store_path)]) == 0
    out = capsys.readouterr().out
    assert "1.05" in out and "0.632" in out and "0.373" in out
    assert "overall yield: 66.7 % (4 of 6 PASS)" in out
    # with another recipe's results in the store: one summary per recipe hash
    other = parse_recipe(RECIPE.replace('name = "bracket"', 'name = "bracket-v2"'))
    with open_store(store_path) as store:
        store.add(_result(other, 10.0, 0.01), part_id="C0")
    assert main(["results", "summary", "--store", str(store_path), "--json"]) == 0
    groups = json.loads(capsys.readouterr().out)
    assert [(g["recipe_name"], g["n"]) for g in groups] == [("bracket", 6), ("bracket-v2", 1)]
    # --recipe judges the selected rows by that recipe
    tight = store_path.parent / "tight.toml"
    tight.write_text(RECIPE.replace("tol = 0.1", "tol = 0.05"))
    args = ["results", "summary", "--store", str(store_path), "--recipe", str(tight)]
    assert main([*args, "--part-id", "B2", "--json"]) == 0
    (group,) = json.loads(capsys.readouterr().out)
    assert group["recipe_hash"] == lstore.read_recipe(tight).content_hash and group["n"] == 1
    assert main(["results", "summary", "--store", str(store_path), "--part-id", "none"]) == 0
    assert "no inspections match" in capsys.readouterr().out


def test_results_list_show_export(store_path, tmp_path, capsys):
    db = str(store_path)
    assert main(["results", "list", "--store", db]) == 0
    out = capsys.readouterr().out
    assert all(f"B{k}" in out for k in range(6)) and "6 inspection(s)" in out
    assert "2026-03-01T06:05:00.000000Z" in out and "sha256:" in out
    assert main(["results", "list", "--store", db, "--verdict", "FAIL", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["part_id"] for r in rows] == ["B4", "B5"] and rows[0]["verdict"] == "FAIL"
    since = ["--since", "2026-03-01T06:02:00Z", "--until", "2026-03-01T06:04:00Z"]
    assert main(["results", "list", "--store", db, *since, "--json"]) == 0
    assert [r["part_id"] for r in json.loads(capsys.readouterr().out)] == ["B2", "B3"]
    assert main(["results", "list", "--store", db, "--limit", "1", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 1

    assert main(["results", "show", str(rows[0]["id"]), "--store", db]) == 0
    shown = json.loads(capsys.readouterr().out)  # long lines are not wrapped
    assert shown["part_id"] == "B4" and shown["result"]["verdict"] == "FAIL"
    assert shown["result"]["measurements"] == {"height": 10.08, "flatness": 0.06}
    assert shown["result"]["recipe"]["hash"] == shown["recipe_hash"]

    target = tmp_path / "exports" / "all.csv"
    assert main(["results", "export", "--csv", str(target), "--store", db]) == 0
    assert "wrote 6 inspection(s)" in capsys.readouterr().err
    with target.open(newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [r["part_id"] for r in table] == [f"B{k}" for k in range(6)]
    assert [r["height"] for r in table] == ["10.0", "10.02", "10.04", "10.06", "10.08", ""]
    assert [float(r["flatness"]) for r in table] == FLATNESS
    assert table[4]["verdict"] == "FAIL" and "flatness" in table[4]["reasons"]
    assert table[5]["reasons"].startswith("height: could not be measured")
    assert (
        main(["results", "export", "--csv", str(target), "--store", db, "--verdict", "PASS"]) == 0
    )
    with target.open(newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    # a folder in the way: exit 2, the old export untouched, no temporary left
    (tmp_path / "exports" / "dir.csv").mkdir()
    args = ["results", "export", "--csv", str(tmp_path / "exports" / "dir.csv"), "--store", db]
    assert main(args) == 2
    assert "folder of that name exists" in _err(capsys)
    assert sorted(p.name for p in (tmp_path / "exports").iterdir()) == ["all.csv", "dir.csv"]


def test_results_errors_and_default_store(store_path, tmp_path, monkeypatch, capsys):
    db = str(store_path)
    assert main(["results", "show", "999", "--store", db]) == 2
    assert "no inspection with id 999" in _err(capsys)
    assert main(["results", "list", "--store", db, "--verdict", "maybe"]) == 2
    assert "'maybe' is not one of 'PASS', 'FAIL'" in _err(capsys)
    assert main(["results", "list", "--store", db, "--since", "yesterday"]) == 2
    assert "ISO 8601" in _err(capsys)
    assert main(["results", "list", "--store", "mysql://a@b/c"]) == 2
    assert "unknown store URL scheme" in _err(capsys)
    monkeypatch.chdir(tmp_path / "..")
    monkeypatch.delenv("LUMIFORM_STORE", raising=False)
    assert main(["results", "list"]) == 2  # the default store does not exist here
    err = _err(capsys)
    assert "lumiform-results.db" in err and "no results store" in err
    assert not (tmp_path / ".." / "lumiform-results.db").exists()  # reading creates nothing
    monkeypatch.setenv("LUMIFORM_STORE", db)
    assert main(["results", "list", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 6
    monkeypatch.setenv("LUMIFORM_STORE", f"sqlite:///{db}")
    assert main(["results", "summary", "--json"]) == 0


def test_inspect_records_into_a_store_url(tmp_path, capsys):
    from lumiform import sim
    from lumiform.types import HeightMap

    truth = sim.render_truth("pyramid-20", (120, 120), (0.25, 0.25))
    lio.write_heightmap_tiff(tmp_path / "p.tiff", HeightMap(truth.height_mm, (0.25, 0.25)))
    (tmp_path / "r.toml").write_text(RECIPE.split('[[measurement]]\nname = "flatness"')[0])
    url = f"sqlite:///{tmp_path}/line.db"
    args = ["inspect", str(tmp_path / "p.tiff"), "--recipe", str(tmp_path / "r.toml")]
    assert main([*args, "--store", url]) == 0
    capsys.readouterr()
    with open_store(url) as store:
        (row,) = store.query()
        assert row.part_id == "p.tiff" and row.verdict == "PASS"
