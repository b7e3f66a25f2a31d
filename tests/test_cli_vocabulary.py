"""The command line as a user meets it: one vocabulary, examples, panels, pure JSON, quick errors.

Issue 19: every help page ends with an example and names no Python objects; the
listed choices are the packages' own; former option names still work (with a
warning) for one release; every ``--json`` prints exactly one JSON document on
stdout; ``--help`` and input errors import none of the heavy libraries; progress
is drawn on a terminal only.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import typer
from rich.console import Console

from lumiform import io as lio
from lumiform.cli import _app, _vocabulary, app, main
from lumiform.errors import InputError

HEAVY = ("numba", "cv2", "matplotlib", "plotly", "dask", "scipy")


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """The program under test in a subprocess, its output piped (as `| jq` would read it)."""
    import lumiform

    here = str(Path(lumiform.__file__).resolve().parents[1])  # this source tree, from any cwd
    path = os.pathsep.join([here, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env = {**os.environ, "COLUMNS": "120", "PYTHONPATH": path}
    return subprocess.run(
        [sys.executable, "-m", "lumiform.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=600,
        check=False,
    )


def _commands(group: typer.core.TyperGroup, prefix: tuple[str, ...] = ()):
    """Every command path of the program and its click command, groups included."""
    ctx = typer.Context(group)
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        yield (*prefix, name), cmd
        if hasattr(cmd, "list_commands"):  # a group of commands
            yield from _commands(cmd, (*prefix, name))


COMMANDS = dict(_commands(typer.main.get_command(app)))


def test_choices_are_the_packages_registries():
    import lumiform as lf
    from lumiform.pipeline import ring
    from lumiform.sim.parts import SEED_SAMPLES
    from lumiform.sim.structured import SCENES
    from lumiform.station import run

    choices = _vocabulary.choices
    assert choices(_vocabulary.Part) == tuple(lf.sim.PARTS)
    assert choices(_vocabulary.RingPart) == (*SEED_SAMPLES, *lf.sim.PARTS)
    assert choices(_vocabulary.SlPart) == (*SCENES, *lf.sim.PARTS)
    assert set(choices(_vocabulary.PsSolver)) == set(lf.photometric.METHODS)
    assert set(choices(_vocabulary.PsIntegration)) == set(lf.integrate.METHODS)
    assert set(choices(_vocabulary.RingSolver)) == set(ring.SOLVERS)
    assert set(choices(_vocabulary.RingLights)) == set(ring.MODES)
    assert set(choices(_vocabulary.Scheme)) == set(lf.structured.SCHEMES)
    assert set(choices(_vocabulary.RingIntegration)) == set(lf.colorring.INTEGRATIONS)
    assert set(choices(_vocabulary.PartIdFrom)) == set(run.PART_ID_SOURCES)
    assert set(choices(_vocabulary.ReportFor)) == set(run.REPORT_MODES)


@pytest.mark.parametrize("path", sorted(COMMANDS), ids=" ".join)
def test_every_help_page_has_an_example_and_no_python_terms(path, capsys):
    assert main([*path, "--help"]) == 0
    page = capsys.readouterr().out
    assert "Example" in page, f"`lumiform {' '.join(path)} --help` has no example"
    for term in (r"\blumiform\.[a-z_]+\.", r"\b\w+=(True|False|None)\b", r"\bnp\.", r"\bPass "):
        assert not re.search(term, page), (term, page)


def test_commands_are_grouped_in_panels():
    top = [path for path in COMMANDS if len(path) == 1]
    for (name,) in top:
        assert COMMANDS[(name,)].rich_help_panel in _app.PANELS, name
    order = [n for names in _app.PANELS.values() for n in names]
    listed = [name for (name,) in top]
    assert listed == sorted(listed, key=order.index)


def test_sizes_and_former_names():
    assert _vocabulary.parse_size("1296x966") == (1296, 966)
    assert _vocabulary.sized("640x360", 320, None, default="640x360") == (320, 360)
    with pytest.raises(InputError, match="--size must be WIDTHxHEIGHT"):
        _vocabulary.parse_size("1296")
    with pytest.raises(InputError, match="at least 2x2"):
        _vocabulary.parse_size("1x5")
    with pytest.raises(InputError, match="give --size only"):
        _vocabulary.sized("100x100", 320, None, default="640x360")
    assert _vocabulary.renamed("ls", "robust", default="ls", now="--solver", name="--method")
    with pytest.raises(InputError, match="give --solver only; --method is its former name"):
        _vocabulary.renamed("trimmed", "robust", default="ls", now="--solver", name="--method")


def test_former_option_names_work_for_one_release_and_warn(tmp_path, capsys):
    out = tmp_path / "pats"
    assert main(["sl", "patterns", "--out", str(out), "--width", "64", "--height", "32"]) == 0
    err = capsys.readouterr().err
    assert "--width is a former name" in err and "use --size WIDTHxHEIGHT" in err
    assert lio.read_image(out / "pattern_00.png").shape == (32, 64)
    args = ["sl", "patterns", "--out", str(tmp_path / "b"), "--size", "80x40", "--width", "64"]
    assert main(args) == 2 and "give --size only" in capsys.readouterr().err
    args = ["reconstruct", "ps", str(tmp_path / "none"), "--out", str(tmp_path / "o")]
    assert main([*args, "--method", "magic"]) == 2
    err = capsys.readouterr().err
    assert "--solver must be one of ls, robust, trimmed, specular; got 'magic'" in err


@pytest.mark.slow
def test_help_and_input_errors_import_no_heavy_library(tmp_path):
    """What a user waits for when mistyping: none of numba, OpenCV, matplotlib, plotly,
    Dask or SciPy is imported (benchmarks/cli.py measures the time)."""
    missing = str(tmp_path / "missing")
    cases = [
        ["--help"],
        ["reconstruct", "ps", "--help"],
        ["reconstruct", "ps", missing, "--out", str(tmp_path / "o")],
        ["reconstruct", "ps", str(tmp_path), "--out", str(tmp_path)],  # output exists
        ["reconstruct", "sl", missing, "--out", str(tmp_path / "o")],
        ["simulate", "ps", "--part", "teapot", "--out", str(tmp_path / "s")],
        ["simulate", "ring", "--size", "12", "--out", str(tmp_path / "s")],
        ["inspect", missing, "--recipe", missing + ".toml"],
        ["inspect-batch", missing, "--recipe", missing + ".toml"],
        ["results", "list", "--store", missing + ".db"],
        ["capture", "--rig", missing + ".toml", "--out", str(tmp_path / "c")],
        ["convert", missing + ".tiff", str(tmp_path / "x.stl")],
        ["measure", missing + ".tiff"],
        ["sl", "patterns", "--scheme", "moire", "--out", str(tmp_path / "p")],
        ["demo", "inspektion"],
        ["rig", "show", missing + ".toml"],
        ["recipe", "check", missing + ".toml"],
        ["teach"],
        ["run", "--rig", missing + ".toml", "--recipe", missing + ".toml"],
        ["run", "--reports", "some"],
        ["calibrate", "lights", "--rig", missing + ".toml"],
    ]
    code = (
        "import sys, json\n"
        "from lumiform.cli import main\n"
        "codes = [main(a) for a in json.loads(sys.argv[1])]\n"
        f"print(json.dumps([codes, [m for m in {HEAVY!r} if m in sys.modules]]))\n"
    )
    for case in cases:  # one process each: what one would have imported stays visible
        got = subprocess.run(
            [sys.executable, "-c", code, json.dumps([case])],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        codes, heavy = json.loads(got.stdout.strip().splitlines()[-1])
        assert codes == [0 if case[-1] == "--help" else 2], (case, got.stderr)
        assert heavy == [], (case, heavy)


def test_progress_on_a_terminal_only(monkeypatch):
    terminal = io.StringIO()
    monkeypatch.setattr(_app, "err_console", Console(file=terminal, force_terminal=True))
    with _app.progress("simulating") as step:
        step("rendering")
        step("writing")
    shown = terminal.getvalue()
    assert "· rendering (" in shown and "· writing (" in shown
    piped = io.StringIO()
    monkeypatch.setattr(_app, "err_console", Console(file=piped, force_terminal=False))
    with _app.progress("simulating") as step:
        step("rendering")
        with step.paused():
            pass
    assert piped.getvalue() == ""


def test_piped_simulation_prints_only_what_it_wrote(tmp_path):
    result = run_cli("simulate", "ring", "--size", "64x48", "--out", str(tmp_path / "r"))
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    assert result.stderr.strip().splitlines() == [
        f"wrote scan {tmp_path / 'r'} (flat_target, part, sphere)"
    ]


# --------------------------------------------------------------------------- --json

RECIPE = (
    'name = "plate"\n[[measurement]]\nname = "height"\ntool = "height"\nunit = "mm"\n'
    "nominal = 2.0\ntol = 0.1\n"
)


@pytest.fixture(scope="module")
def json_cases(tmp_path_factory):
    """Arguments of every command that has --json, on small inputs (one store for all)."""
    from lumiform import sim
    from lumiform.station import teach_from_rig, write_rig_template
    from lumiform.station.calibrations import calibrate_lights, calibrate_reference_plane
    from lumiform.types import HeightMap

    root = tmp_path_factory.mktemp("json")
    parts = root / "parts"
    parts.mkdir()
    truth = sim.render_truth("plate", (120, 120), (0.5, 0.5))
    for name in ("a", "b", "c"):
        lio.write_heightmap_tiff(parts / f"{name}.tiff", HeightMap(truth.height_mm, (0.5, 0.5)))
    (root / "plate.toml").write_text(RECIPE)
    store = str(root / "results.db")
    recipe = str(root / "plate.toml")
    # a small calibrated station (a quarter of the seed camera) and its taught part
    rig = write_rig_template(root / "rig.toml", width_px=324, height_px=242, pixel_size_mm=0.3)
    calibrate_lights(rig)
    calibrate_reference_plane(rig, board="9x6", square_mm=5.0, known_height_mm=25.0)
    part = root / "part.toml"
    teach_from_rig(rig, part, count=3)
    good = [str(parts / f"{name}.tiff") for name in ("a", "b", "c")]
    return root, {
        ("inspect",): ["inspect", str(parts / "a.tiff"), "--recipe", recipe, "--store", store],
        ("inspect-batch",): ["inspect-batch", str(parts), "--recipe", recipe, "--store", store],
        ("results", "list"): ["results", "list", "--store", store],
        ("results", "summary"): ["results", "summary", "--store", store],
        ("measure",): ["measure", str(parts / "a.tiff"), "--params", "volume"],
        ("demo",): ["demo", "--part", "pyramid-20"],
        ("demo", "inspection"): ["demo", "inspection", "--count", "1", "--out", "demo-insp"],
        ("rig", "show"): ["rig", "show", str(rig)],
        ("teach",): ["teach", *good, "--out", str(root / "plate-taught.toml")],
        ("recipe", "check"): ["recipe", "check", str(part), "--rig", str(rig)],
        ("recipe", "versions"): ["recipe", "versions", str(part)],
        ("run",): [
            *("run", "--rig", str(rig), "--recipe", str(part), "--count", "1"),
            *("--store", store, "--out", str(root / "run")),
        ],
    }


@pytest.mark.slow
def test_every_json_output_is_one_document(json_cases):
    """`lumiform … --json | jq` works: stdout is exactly one JSON document, every time."""
    root, cases = json_cases
    with_json = {path for path, cmd in COMMANDS.items() if "--json" in _options(cmd)}
    runs = {path for path in cases if path != ("demo", "inspection")}
    assert with_json == runs, "a command with --json needs a case here"
    for path, args in cases.items():
        result = run_cli(*args, "--json", cwd=root)
        assert result.returncode in (0, 1), (path, result.stderr)
        doc = json.loads(result.stdout)  # raises on anything after the document
        assert isinstance(doc, dict | list), path
    shown = run_cli("results", "show", "1", "--store", str(root / "results.db"))
    assert json.loads(shown.stdout)["id"] == 1  # show prints JSON always


def _options(cmd) -> set[str]:
    return {opt for p in cmd.params for opt in getattr(p, "opts", [])}


def test_json_is_refused_nan_free():
    with pytest.raises(ValueError, match="Out of range float values"):
        _app.print_json({"x": float(np.nan)})
