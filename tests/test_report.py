"""lumiform.report and lumiform.report.write: the self-contained HTML inspection report.

A pyramid with a flat pocket (dent) and a paraboloid bump of known positions is
inspected against its golden map; the report must hold the verdict, every
measurement and defect, decodable embedded PNGs equal to the files beside it,
no network reference (the plotly.js bundle embedded once, no http(s) script or src), escaped
recipe and rig text, and be written atomically.
"""

from __future__ import annotations

import base64
import errno
import gzip
import hashlib
import json
import os
import re
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest

from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.inspect import InspectionResult, inspect_heightmap, parse_recipe
from lumiform.io._atomic import temporary_leftovers
from lumiform.report import build_report_html, render_figures
from lumiform.report.figures import defect_profiles
from lumiform.report.html import relink_plotly
from lumiform.report.interactive import PLOT_LOADER_JS, PLOTLY_BUNDLE
from lumiform.report.write import figures_folder, write_report
from lumiform.sim import render_truth
from lumiform.types import HeightMap

SHAPE, PX = (120, 120), (0.5, 0.5)
EVIL = "<script>alert('x')</script>"

RECIPE = f"""\
name = "pyramid {EVIL} & co"
description = "desc </script><img src=x onerror=alert(1)>"

[reference]
heightmap = "golden.tiff"
align = false

[[measurement]]
name = "height"
tool = "height"
unit = "mm"
nominal = 25.0
tol = 0.1

[[measurement]]
name = "width <b>"
tool = "width"
min = 49.5
max = 50.5

[[measurement]]
name = "rms deviation"
tool = "rms_deviation"
max = 0.001

[[defect_rule]]
name = "dents"
kinds = ["dent", "crack", "missing"]
threshold_mm = 0.05
min_area_mm2 = 1.0
max_count = 0

[[defect_rule]]
name = "bumps"
kinds = ["bump"]
threshold_mm = 0.05
max_count = 5
"""

RIG = {
    "modality": "ps",
    "camera": {"pixel_size_mm": [0.5, 0.5], "model": "<img src=x onerror=alert(2)>"},
    "lights": {"directions": np.eye(3), "ring": "SL-120W"},
}


def _maps() -> tuple[HeightMap, HeightMap]:
    ref = HeightMap(render_truth("pyramid-50", SHAPE, PX).height_mm, PX)
    x, y = grid_mm(SHAPE, PX)
    z = np.array(ref.z_mm)
    z[(x + 12.25) ** 2 + (y - 5.25) ** 2 < 3.0**2] -= 0.1  # dent
    rho2 = (x - 12.25) ** 2 + (y + 5.25) ** 2
    z += np.where(rho2 < 9.0, 0.2 * (1 - rho2 / 9.0), 0.0)  # bump
    return ref, ref.with_z(z)


@pytest.fixture(scope="module")
def inspected() -> tuple[InspectionResult, HeightMap]:
    ref, meas = _maps()
    result = inspect_heightmap(meas, parse_recipe(RECIPE), reference=ref)
    assert result.verdict == "FAIL" and {d.kind for d in result.defects} == {"dent", "bump"}
    return result, meas


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.refs += [v or "" for k, v in attrs if k in ("src", "href", "action", "srcset")]


def _references(page: str) -> list[str]:
    """Every src/href attribute value of the page's elements."""
    parser = _Refs()
    parser.feed(page)
    return parser.refs


_BUNDLE = '<script id="lf-plotly-gz" type="application/gzip;base64">'


def _without_plotly_js(page: str) -> str:
    """The page with the embedded plotly.js bundle cut out."""
    start = page.index(_BUNDLE)
    end = page.index("</script>", start)
    return page[:start] + page[end:]


def _write(tmp_path: Path, inspected: tuple[InspectionResult, HeightMap], name: str = "out.html"):
    result, meas = inspected
    files = write_report(
        tmp_path / name, result, heightmap=meas, recipe=parse_recipe(RECIPE), rig=RIG
    )
    return files, files.html.read_text(encoding="utf-8")


def test_report_is_self_contained_and_complete(tmp_path, inspected):
    result, _meas = inspected
    files, page = _write(tmp_path, inspected)
    assert page.startswith("<!DOCTYPE html>")
    # no element loads anything: every src/href is a data: URI or an in-page anchor
    refs = _references(page)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), refs
    assert not re.search(r"<(link|iframe|object|embed)\b", page, re.I)
    assert not re.search(r"<script[^>]*\bsrc\s*=", page, re.I)
    # outside the inlined library (whose strings hold map-tile and logo URLs never used by
    # our traces), no URL at all: not in the page, the figures' JSON or the styles
    rest = _without_plotly_js(page)
    assert "http://" not in rest and "https://" not in rest and "//cdn" not in rest
    assert "Content-Security-Policy" in page and "default-src 'none'" in page
    # the plotly.js bundle embedded exactly once (gzip, base64: the recorded build), one
    # loader, and a data block per figure: the 3D view and a profile per defect
    assert page.count(_BUNDLE) == 1
    packed = re.search(re.escape(_BUNDLE) + r"([A-Za-z0-9+/=]+)</script>", page).group(1)
    bundle = gzip.decompress(base64.b64decode(packed))
    assert hashlib.sha256(bundle).hexdigest() == PLOTLY_BUNDLE["sha256"]
    assert bundle.startswith(
        b"/**\n* plotly.js (gl3d - minified) v" + PLOTLY_BUNDLE["version"].encode()
    )
    assert page.count("Plotly.newPlot(") == 1
    assert page.count('type="application/json" data-plot=') == 1 + len(result.defects)
    assert 'id="lf-3d"' in page and "displaylogo" in page
    assert re.search(r'id="verdict">FAIL<', page)
    assert '<div class="lamp red on">' in page and '<div class="lamp green">' in page
    # every measurement row, with nominal, value, tolerance and verdict
    for j in result.judgements:
        if j.kind == "measurement":
            row = re.search(
                rf'<tr class="{"pass" if j.passed else "fail"}" data-measurement="'
                rf'{re.escape(j.name.replace("<", "&lt;").replace(">", "&gt;"))}">(.*?)</tr>',
                page,
            )
            assert row, j.name
            assert f">{j.verdict}<" in row.group(1)
    height_row = re.search(r'data-measurement="height">(.*?)</tr>', page).group(1)
    assert ">25<" in height_row and "±0.1" in height_row and ">PASS<" in height_row
    rms_row = re.search(r'data-measurement="rms deviation">(.*?)</tr>', page).group(1)
    assert ">FAIL<" in rms_row and "above the upper limit" in rms_row
    for name in ("dents", "bumps"):
        assert f'data-rule="{name}"' in page
    # every defect, with its kind and centroid; a profile per defect
    for i, d in enumerate(result.defects, start=1):
        row = re.search(rf'<tr data-defect="{i}">(.*?)</tr>', page).group(1)
        assert f">{d.kind}<" in row and f"{d.centroid_mm[0]:.5g}" in row
        assert f'id="profile-{i}"' in page
    assert f"<code>{result.recipe_hash}</code>" in page
    assert "SL-120W" in page  # rig metadata
    # the figures folder beside the page
    assert files.figures_dir == figures_folder(files.html) == tmp_path / "out_figures"
    names = sorted(p.name for p in files.figures_dir.iterdir())
    expected = ["deviation.png", "height.png"]
    expected += [f"profile_{i:02d}.png" for i in range(1, len(result.defects) + 1)]
    assert names == sorted(expected) and len(files.figures) == len(expected)
    assert temporary_leftovers(files.html) == [] and temporary_leftovers(files.figures_dir) == []


def test_embedded_images_decode_and_match_the_files(tmp_path, inspected):
    files, page = _write(tmp_path, inspected)
    embedded = re.findall(
        r'src="data:image/png;base64,([A-Za-z0-9+/=]+)" [^>]*data-file="([^"]+)"', page
    )
    # the maps are embedded; the profiles are interactive plots on the page, PNG beside it
    assert {name for _b64, name in embedded} == {"height.png", "deviation.png"}
    for b64, name in embedded:
        png = base64.b64decode(b64)
        assert png == (files.figures_dir / name).read_bytes()
    for path in files.figures:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        assert img is not None and img.ndim == 3 and min(img.shape[:2]) > 300, path.name
    # the deviation map shows the dent blue and the bump red somewhere
    dev = cv2.imread(str(files.figures_dir / "deviation.png"))[:, :, ::-1].astype(int)
    assert ((dev[..., 2] - dev[..., 0]) > 80).any() and ((dev[..., 0] - dev[..., 2]) > 80).any()


def test_recipe_and_rig_text_is_escaped(tmp_path, inspected):
    files, page = _write(tmp_path, inspected)
    assert EVIL not in page and "<script>alert" not in page
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in page
    assert "<img src=x" not in page and "&lt;img src=x onerror=alert(2)&gt;" in page
    assert "width &lt;b&gt;" in page and "<b>" not in page
    # only the bundle, the plots' JSON and the loader; nothing from the recipe breaks out
    scripts = re.findall(r"<script\b([^>]*)>(.*?)</script>", page, re.S)
    n_profiles = sum(p.name.startswith("profile_") for p in files.figures)
    assert len(scripts) == len(re.findall(r"<script\b", page)) == 3 + n_profiles
    kinds = [attrs.strip() for attrs, _ in scripts]
    assert kinds[0] == 'type="application/json" data-plot="lf-3d"'
    assert kinds[-2:] == ['id="lf-plotly-gz" type="application/gzip;base64"', ""]
    assert scripts[-1][1] == PLOT_LOADER_JS
    for _attrs, text in scripts[:-2]:
        json.loads(text)  # data, and the recipe's text inside it stays data
        assert "</" not in text and "<script" not in text
    title = re.search(r"<title>(.*?)</title>", page).group(1)
    assert "&lt;script&gt;" in title and "&amp; co" in title


def test_failure_while_writing_leaves_nothing(tmp_path, inspected, monkeypatch):
    result, meas = inspected
    import lumiform.report

    drawn = render_figures(result, meas)  # draw once: this test is about the writing
    monkeypatch.setattr(lumiform.report, "render_figures", lambda *_args: drawn)
    target = tmp_path / "sub" / "bad.html"

    def full_disk(self, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(Path, "write_bytes", full_disk)
        with pytest.raises(InputError, match="No space left"):
            write_report(target, result, heightmap=meas)
    assert not target.exists() and not figures_folder(target).exists()
    assert list((tmp_path / "sub").iterdir()) == []

    real_rename = os.rename

    def failing_rename(src, dst):  # the page is renamed in last, after its figures
        if str(dst).endswith(".html"):
            raise OSError(errno.EIO, "Input/output error")
        return real_rename(src, dst)

    with monkeypatch.context() as m:
        m.setattr(os, "rename", failing_rename)
        with pytest.raises(InputError, match="Input/output error"):
            write_report(target, result, heightmap=meas)
    assert list((tmp_path / "sub").iterdir()) == []  # the new figures folder went too

    # a failure leaves an existing report as it was
    files = write_report(target, result, heightmap=meas)
    before = files.html.read_bytes()
    with monkeypatch.context() as m:
        m.setattr(Path, "write_bytes", full_disk)
        with pytest.raises(InputError):
            write_report(target, result, heightmap=meas, title="new")
    assert files.html.read_bytes() == before
    assert sorted(p.name for p in files.figures_dir.iterdir()) == sorted(
        p.name for p in files.figures
    )
    assert temporary_leftovers(target) == [] and temporary_leftovers(files.figures_dir) == []

    with pytest.raises(InputError, match=r"must end in \.html"):
        write_report(tmp_path / "report.txt", result)


def test_pass_report_without_reference_and_without_figures(tmp_path):
    _ref, meas = _maps()
    recipe = parse_recipe(
        'name = "plain"\n[[measurement]]\nname = "height"\ntool = "height"\nmax = 30.0\n'
    )
    result = inspect_heightmap(meas, recipe)
    assert result.verdict == "PASS"
    files = write_report(tmp_path / "ok.html", result, heightmap=meas, recipe=recipe)
    page = files.html.read_text(encoding="utf-8")
    assert re.search(r'id="verdict">PASS<', page) and '<div class="lamp green on">' in page
    assert [p.name for p in files.figures] == ["height.png"]
    assert "No defects found." in page and "profile-1" not in page
    # a result read back from JSON, no height map: a page with tables only
    bare = InspectionResult.from_dict(result.to_dict())
    files = write_report(tmp_path / "bare.html", bare)
    assert files.figures_dir is None and files.figures == ()
    assert not figures_folder(tmp_path / "bare.html").exists()
    assert "No height map was given" in files.html.read_text(encoding="utf-8")


def test_profiles_cross_the_defects(inspected):
    result, _meas = inspected
    figs = render_figures(result)
    assert result.comparison is not None
    assert figs.deviation_range == (-0.1, 0.1)  # ± twice the detection threshold
    assert len(figs.profiles) == len(result.defects) and all(figs.profiles)
    for d in result.defects:
        along_x, along_y = defect_profiles(d, result.comparison.deviation)
        for prof in (along_x, along_y):
            peak = prof.deviation_mm[np.argmax(np.abs(np.nan_to_num(prof.deviation_mm)))]
            assert peak == pytest.approx(d.peak_deviation_mm, abs=0.02)
            assert prof.position_mm[0] < prof.span_mm[0] < prof.span_mm[1] < prof.position_mm[-1]
    html_text = _without_plotly_js(build_report_html(result, figures=figs))
    assert html_text.count("data:image/png;base64,") == 2  # the two maps
    assert all(pair is not None for pair in figs.profile_data)


def test_3d_view_is_decimated_block_means(tmp_path):
    """A 1296 x 966 tilted plane: the 3D view holds <= 250 points a side, at block centres.

    The mean of a plane over a block is the plane at the block's centre, so the
    decimated heights must equal the plane there (to float rounding).
    """
    shape, px = (966, 1296), (0.075, 0.075)
    x, y = grid_mm(shape, px)
    z = 0.01 * x - 0.02 * y + 3.0
    z[:10, :10] = np.nan  # an invalid corner stays invalid in its blocks
    hm = HeightMap(z, px)
    recipe = parse_recipe(
        'name = "p"\n[level]\nmethod = "none"\n[[measurement]]\n'
        'name = "h"\ntool = "height"\nmax = 100\n'
    )
    result = inspect_heightmap(hm, recipe)
    surface = render_figures(result, hm).surface
    assert surface is not None and surface.step_px == 6
    assert surface.z_mm.shape == (161, 216) and max(surface.z_mm.shape) <= 250
    X, Y = np.meshgrid(surface.x_mm, surface.y_mm)
    ok = np.isfinite(surface.z_mm)
    assert not ok[0, 0] and ok[2:, 2:].all()
    np.testing.assert_allclose(
        surface.z_mm[2:, 2:], (0.01 * X - 0.02 * Y + 3.0)[2:, 2:], atol=1e-9
    )
    page = write_report(tmp_path / "big.html", result, heightmap=hm).html.read_text("utf-8")
    # the arrays travel as base64 float32; with the bundle (0.74 MB) well under 2 MB
    assert '"dtype":"f4"' in page
    assert len(_without_plotly_js(page).encode()) < 600_000
    assert len(page.encode()) < 1_400_000


_STUB = """
const fs = require("fs");
const page = fs.readFileSync(process.argv[2], "utf8");
const re = /<script type="application\\/json" data-plot="([^"]+)">(.*?)<\\/script>/gs;
const blocks = [...page.matchAll(re)].map((m) => ({ id: m[1], text: m[2] }));
global.document = {
  querySelectorAll: () => blocks.map((b) => ({ textContent: b.text, getAttribute: () => b.id })),
  getElementById: (id) => ({ id }),
};
global.window = { Plotly: { newPlot: (div, data, layout, config) => {
  console.log(JSON.stringify({ id: div.id, types: data.map((d) => d.type),
    shape: data[0].z ? data[0].z.shape : null, logo: config.displaylogo }));
} } };
eval(fs.readFileSync(process.argv[3], "utf8"));
"""


def test_plot_loader_draws_every_figure_and_the_bundle_parses(tmp_path, inspected):
    """The loader calls Plotly.newPlot once per figure with its traces (node.js, stub Plotly);
    the embedded bundle is valid JavaScript. (A real browser draws them: test_web_browser.)"""
    import shutil
    import subprocess

    node = shutil.which("node")
    if node is None:
        pytest.skip("node.js is not installed")
    files, page = _write(tmp_path, inspected)
    packed = re.search(re.escape(_BUNDLE) + r"([A-Za-z0-9+/=]+)</script>", page).group(1)
    (tmp_path / "plotly.js").write_bytes(gzip.decompress(base64.b64decode(packed)))
    check = subprocess.run(
        [node, "--check", str(tmp_path / "plotly.js")], capture_output=True, check=False
    )
    assert check.returncode == 0, check.stderr
    (tmp_path / "stub.js").write_text(_STUB, encoding="utf-8")
    (tmp_path / "loader.js").write_text(PLOT_LOADER_JS, encoding="utf-8")
    run = subprocess.run(
        [node, str(tmp_path / "stub.js"), str(files.html), str(tmp_path / "loader.js")],
        capture_output=True,
        text=True,
        check=True,
    )
    calls = [json.loads(line) for line in run.stdout.splitlines()]
    result, _meas = inspected
    assert [c["id"] for c in calls] == ["lf-3d"] + [
        f"lf-profile-{i}" for i in range(1, len(result.defects) + 1)
    ]
    assert calls[0]["types"] == ["surface", "scatter3d"] and calls[0]["shape"] == "120, 120"
    assert all(c["logo"] is False for c in calls)
    assert all(c["types"] == ["scatter", "scatter"] for c in calls[1:])


def test_maps_show_the_true_range_and_invalid_pixels_as_the_previews_do():
    """The report's height map spans the data (a pyramid's apex is not clipped flat) and
    draws NaN in the previews' magenta; a deviation scale tied to the tolerance says what
    it clips."""
    from lumiform.io.previews import INVALID_RGB
    from lumiform.report.figures import map_figure

    z = render_truth("pyramid-20", SHAPE, PX).height_mm.copy()
    z[:10, :10] = np.nan
    png, (low, high) = map_figure(z, PX, title="Height")
    assert (low, high) == (0.0, float(np.nanmax(z)))
    rgb = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert (rgb == np.array(INVALID_RGB, np.uint8)).all(axis=2).sum() > 500
    dev = np.linspace(-1.0, 1.0, z.size).reshape(z.shape)
    _, rng = map_figure(dev, PX, kind="deviation", value_range=(-0.5, 0.5))
    assert rng == (-0.5, 0.5)


def test_relink_plotly_swaps_the_embedded_bundle_for_the_served_copy(tmp_path, inspected):
    _files, page = _write(tmp_path, inspected)
    linked = relink_plotly(page, "/static/plotly-gl3d.min.js")
    assert _BUNDLE not in linked and len(linked) < len(page) - 700_000
    assert linked.count('<script src="/static/plotly-gl3d.min.js"></script>') == 1
    assert "script-src 'self' 'unsafe-inline' 'unsafe-eval'" in linked
    assert linked.count("default-src 'none'") == 1
    # the rest of the page is untouched
    start = page.index(_BUNDLE)
    rest_before = page[:start] + page[page.index("</script>", start) + len("</script>") :]
    rest_after = linked.replace('<script src="/static/plotly-gl3d.min.js"></script>', "")
    assert rest_after == rest_before.replace("script-src 'unsafe", "script-src 'self' 'unsafe", 1)
    assert relink_plotly(linked, "/static/x.js") == linked  # nothing embedded any more
    for bad in (
        "https://cdn.example/plotly.js",
        "//evil/p.js",
        '/x" onload="alert(1)',
        "javascript:1",
    ):
        with pytest.raises(InputError, match="serving origin"):
            relink_plotly(page, bad)
    result, meas = inspected
    served = build_report_html(result, heightmap=meas, plotly_src="/static/p.js")
    assert '<script src="/static/p.js"></script>' in served and _BUNDLE not in served
    with pytest.raises(InputError, match="serving origin"):
        build_report_html(result, heightmap=meas, plotly_src="http://cdn/p.js")
