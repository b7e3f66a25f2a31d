"""A single self-contained HTML page per inspection.

:func:`build_report_html` returns the page as a string. It needs nothing from
the network to open: no external scripts, fonts or style sheets. The map
figures (matplotlib, :mod:`lumiform.report.figures`) are PNGs embedded as
``data:`` URIs; the interactive 3D view and the profile plots are plotly
figures (:mod:`lumiform.report.interactive`) drawn by plotly.js's gl3d
partial bundle, embedded once as gzip + base64 (0.74 MB instead of the 4.8 MB
of the full library) and unpacked by the page's one loader script; a
Content-Security-Policy ``<meta>`` tells the browser to load nothing else
(``default-src 'none'``). Pages served by ``lumiform serve`` load the same
bundle from the application instead (``plotly_src=``, :func:`relink_plotly`),
so the browser fetches it once and caches it. Every text that comes from a recipe, a result or rig
metadata is HTML-escaped (:func:`html.escape`) and none of it goes into the
plots, so a recipe named ``</script><script>…`` is shown as text and never run.

Sections: the verdict as a traffic light with the reasons of every FAIL; the
measurement table against tolerances (nominal, measured, tolerance, limits,
PASS/FAIL and reason); the defect rules; the defects (kind, centroid and
bounding box in mm, area, depth, volume, size); the height and deviation maps
with numbered defect outlines; an interactive 3D view (turn, zoom, hover for
values); an interactive profile plot through each defect; the recipe (name,
content hash, description); the alignment, the provenance and the rig
metadata.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np

from lumiform.errors import InputError
from lumiform.inspect import InspectionResult, Judgement, MeasurementSpec, Recipe
from lumiform.report.figures import ReportFigures, render_figures
from lumiform.report.interactive import (
    PLOT_LOADER_JS,
    figure_block,
    plotly_bundle_gz,
    profile_plot,
    surface_figure,
)
from lumiform.types import HeightMap

__all__ = ["SERVED_CSP", "build_report_html", "relink_plotly", "tolerance_text"]

_UNITS = {"mm3": "mm³", "mm2": "mm²", "1": ""}

# plotly.js builds its WebGL (3D) code with `new Function`, hence 'unsafe-eval'; its
# "download as PNG" button makes a blob: image. Nothing can be fetched: default-src 'none'.
_CSP = (
    "default-src 'none'; img-src data: blob:; style-src 'unsafe-inline'; "
    "script-src 'unsafe-inline' 'unsafe-eval'; base-uri 'none'; form-action 'none'"
)
#: The policy of a page served with the bundle from its own origin (`plotly_src`,
#: :func:`relink_plotly`): as the standalone page's, plus that origin's scripts.
SERVED_CSP = _CSP.replace("script-src ", "script-src 'self' ")

_CSP_META = '<meta http-equiv="Content-Security-Policy" content="{}">'

# the embedded bundle: gzip file as base64 in a data block the loader unpacks
_BUNDLE_OPEN = '<script id="lf-plotly-gz" type="application/gzip;base64">'

_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Arial,sans-serif;margin:0;
color:#1d1d1f;background:#f4f5f7}
main{max-width:1200px;margin:0 auto;padding:18px 24px 40px}
h1{font-size:1.5em;margin:0 0 4px}h2{font-size:1.15em;margin:28px 0 8px;
border-bottom:1px solid #d0d4da;padding-bottom:4px}
header{display:flex;gap:24px;align-items:center;background:#fff;padding:16px 20px;
border-radius:10px;box-shadow:0 1px 3px rgba(0,0,0,.12)}
.light{background:#222;border-radius:14px;padding:8px;display:flex;flex-direction:column;gap:7px}
.lamp{width:34px;height:34px;border-radius:50%;opacity:.18}
.lamp.red{background:#e0252b}.lamp.amber{background:#f2a900}.lamp.green{background:#1fbf4a}
.lamp.on{opacity:1;box-shadow:0 0 14px 3px currentColor}
.lamp.red.on{color:#e0252b}.lamp.green.on{color:#1fbf4a}.lamp.amber.on{color:#f2a900}
.verdict{font-size:2.4em;font-weight:700;letter-spacing:.04em}
.PASS{color:#13812f}.FAIL{color:#c4161c}
.meta{color:#555;font-size:.92em}
code{font-family:ui-monospace,SFMono-Regular,Menlo,Consolas,monospace;font-size:.92em;
word-break:break-all}
table{border-collapse:collapse;background:#fff;font-size:.92em;margin:4px 0}
th,td{border:1px solid #d6d9de;padding:4px 8px;text-align:left;vertical-align:top}
th{background:#eceff3}td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.fail td{background:#fdecec}tr.pass td.v{color:#13812f;font-weight:600}
tr.fail td.v{color:#c4161c;font-weight:700}
.figs{display:flex;flex-wrap:wrap;gap:16px}
figure{margin:0;background:#fff;padding:8px;border-radius:8px;
box-shadow:0 1px 3px rgba(0,0,0,.12)}
figure img{max-width:100%;height:auto;display:block}
figcaption{font-size:.85em;color:#555;margin-top:4px}
ul.reasons{margin:6px 0 0;padding-left:20px;color:#c4161c}
.plot{background:#fff;border-radius:8px;box-shadow:0 1px 3px rgba(0,0,0,.12);margin:6px 0;
padding:4px}
.controls{font-size:.9em;margin:6px 0}
.empty{color:#777;font-style:italic}
"""


def _e(value: Any) -> str:
    """HTML-escape any value's text (quotes too, so it is safe in attributes)."""
    return html.escape(str(value), quote=True)


def _num(value: float | None, digits: int = 6) -> str:
    if value is None:
        return "—"
    v = float(value)
    if not math.isfinite(v):
        return "—"
    return f"{v:.{digits}g}"


def _unit(unit: str) -> str:
    return _UNITS.get(unit, unit)


def tolerance_text(nominal: float | None, lower: float | None, upper: float | None) -> str:
    """A tolerance as people write it: ``±0.1``, ``+0.2 / −0.1``, ``≤ 0.05``, ``[1, 2]``.

    Examples
    --------
    >>> tolerance_text(25.0, 24.9, 25.1), tolerance_text(25.0, 24.9, 25.2)
    ('±0.1', '+0.2 / −0.1')
    >>> tolerance_text(None, None, 0.05), tolerance_text(None, 49.5, 50.5)
    ('≤ 0.05', '[49.5, 50.5]')
    """
    if nominal is not None and lower is not None and upper is not None:
        plus, minus = upper - nominal, nominal - lower
        if math.isclose(plus, minus, rel_tol=1e-9, abs_tol=1e-12):
            return f"±{plus:.6g}"
        return f"+{plus:.6g} / −{minus:.6g}"
    if nominal is not None and upper is not None:
        return f"+{upper - nominal:.6g} (≤ {upper:.6g})"
    if nominal is not None and lower is not None:
        return f"−{nominal - lower:.6g} (≥ {lower:.6g})"
    if lower is not None and upper is not None:
        return f"[{lower:.6g}, {upper:.6g}]"
    if upper is not None:
        return f"≤ {upper:.6g}"
    if lower is not None:
        return f"≥ {lower:.6g}"
    return "—"


def _limits(lower: float | None, upper: float | None) -> str:
    lo = "−∞" if lower is None else f"{lower:.6g}"
    hi = "+∞" if upper is None else f"{upper:.6g}"
    return f"[{lo}, {hi}]"


def _traffic_light(verdict: str) -> str:
    lamps = []
    for colour, on in (("red", verdict != "PASS"), ("amber", False), ("green", verdict == "PASS")):
        state = " on" if on else ""
        lamps.append(f'<div class="lamp {colour}{state}"></div>')
    return (
        f'<div class="light" role="img" aria-label="verdict {_e(verdict)}">{"".join(lamps)}</div>'
    )


def _measurement_rows(
    judgements: Sequence[Judgement], specs: Mapping[str, MeasurementSpec]
) -> list[str]:
    rows = []
    for j in judgements:
        if j.kind != "measurement":
            continue
        spec = specs.get(j.name)
        nominal = spec.nominal if spec is not None else None
        tool = spec.tool if spec is not None else ""
        cls = "pass" if j.passed else "fail"
        rows.append(
            f'<tr class="{cls}" data-measurement="{_e(j.name)}">'
            f"<td>{_e(j.name)}</td><td>{_e(tool)}</td>"
            f'<td class="num">{_e(_num(nominal))}</td>'
            f'<td class="num">{_e(_num(j.value))}</td>'
            f"<td>{_e(tolerance_text(nominal, j.lower, j.upper))}</td>"
            f"<td>{_e(_limits(j.lower, j.upper))}</td>"
            f"<td>{_e(_unit(j.unit))}</td>"
            f'<td class="v">{_e(j.verdict)}</td><td>{_e(j.reason)}</td></tr>'
        )
    return rows


def _rule_rows(judgements: Sequence[Judgement]) -> list[str]:
    rows = []
    for j in judgements:
        if j.kind != "defect_rule":
            continue
        cls = "pass" if j.passed else "fail"
        count = "—" if j.value is None else str(int(j.value))
        allowed = "—" if j.upper is None else str(int(j.upper))
        rows.append(
            f'<tr class="{cls}" data-rule="{_e(j.name)}"><td>{_e(j.name)}</td>'
            f'<td class="num">{_e(count)}</td><td class="num">{_e(allowed)}</td>'
            f'<td class="v">{_e(j.verdict)}</td><td>{_e(j.reason)}</td></tr>'
        )
    return rows


def _defect_rows(result: InspectionResult, figures: ReportFigures) -> list[str]:
    rows = []
    for i, d in enumerate(result.defects, start=1):
        cx, cy = d.centroid_mm
        x0, y0, x1, y1 = d.bbox_mm
        has_profile = i - 1 < len(figures.profile_data) and figures.profile_data[i - 1] is not None
        link = f'<a href="#profile-{i}">profile</a>' if has_profile else "—"
        rows.append(
            f'<tr data-defect="{i}"><td class="num">{i}</td><td>{_e(d.kind)}</td>'
            f'<td class="num">({_e(_num(cx, 5))}, {_e(_num(cy, 5))})</td>'
            f'<td class="num">[{_e(_num(x0, 5))}, {_e(_num(y0, 5))}] – '
            f"[{_e(_num(x1, 5))}, {_e(_num(y1, 5))}]</td>"
            f'<td class="num">{_e(_num(d.area_mm2, 4))}</td>'
            f'<td class="num">{_e(_num(d.max_depth_mm, 4))}</td>'
            f'<td class="num">{_e(_num(d.peak_deviation_mm, 4))}</td>'
            f'<td class="num">{_e(_num(d.volume_mm3, 4))}</td>'
            f'<td class="num">{_e(_num(d.length_mm, 4))} × {_e(_num(d.width_mm, 4))}</td>'
            f'<td class="num">{_e(_num(d.max_score, 4))}</td>'
            f'<td class="num">{_e(_num(d.threshold_mm, 4))}</td><td>{link}</td></tr>'
        )
    return rows


def _table(head: Sequence[str], rows: Sequence[str], empty: str) -> str:
    if not rows:
        return f'<p class="empty">{_e(empty)}</p>'
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _plain(value: Any) -> Any:
    """Numpy scalars and arrays to Python; other objects to text."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist() if value.size <= 64 else f"array of shape {value.shape}"
    return value


def _value_html(value: Any, depth: int = 0) -> str:
    value = _plain(value)
    if isinstance(value, Mapping):
        return _mapping_html(value, depth + 1)
    if isinstance(value, list | tuple):
        items = [_plain(v) for v in value]
        if all(not isinstance(v, Mapping | list | tuple) for v in items):
            shown = ", ".join(_e(_scalar(v)) for v in items[:32])
            more = f", … ({len(items)} items)" if len(items) > 32 else ""
            return f"[{shown}{_e(more)}]"
        if depth >= 4:
            return _e(f"({len(items)} items)")
        return "<ol>" + "".join(f"<li>{_value_html(v, depth + 1)}</li>" for v in items) + "</ol>"
    return _e(_scalar(value))


def _scalar(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return str(value).lower() if isinstance(value, bool) else "—"
    if isinstance(value, float):
        return _num(value, 8)
    return str(value)


def _mapping_html(data: Mapping[str, Any], depth: int = 0) -> str:
    if depth > 4:
        return _e(f"({len(data)} keys)")
    if not data:
        return '<span class="empty">none</span>'
    rows = "".join(
        f"<tr><th>{_e(k)}</th><td>{_value_html(v, depth)}</td></tr>" for k, v in data.items()
    )
    return f"<table>{rows}</table>"


def _img(name: str, png: bytes, alt: str, caption: str) -> str:
    b64 = base64.b64encode(png).decode("ascii")
    return (
        f'<figure><img src="data:image/png;base64,{b64}" alt="{_e(alt)}" '
        f'data-file="{_e(name)}"><figcaption>{_e(caption)}</figcaption></figure>'
    )


def _range_text(rng: tuple[float, float] | None) -> str:
    text = "" if rng is None else f"colour scale {rng[0]:.4g} to {rng[1]:.4g} mm, "
    return text + "magenta: no data"


def _recipe_section(result: InspectionResult, recipe: Recipe | None) -> str:
    info: dict[str, Any] = {"name": result.recipe_name, "content hash": result.recipe_hash}
    if recipe is not None:
        if recipe.content_hash != result.recipe_hash:
            info["note"] = (
                f"the recipe passed has hash {recipe.content_hash}; the result was judged "
                "with the one above"
            )
        info["description"] = recipe.description
        info["source"] = recipe.source
        info["leveling"] = recipe.level
        if recipe.reference is not None:
            ref = recipe.reference
            info["reference"] = {
                "heightmap": ref.heightmap,
                "golden model": ref.golden_model,
                "align": ref.align,
                "max shift (mm)": ref.max_shift_mm,
            }
        info["defect rules"] = [
            {
                "name": r.name,
                "kinds": list(r.kinds),
                "threshold (mm)": r.threshold_mm,
                "threshold (sigma)": r.threshold_sigma,
                "min area (mm²)": r.min_area_mm2,
                "min depth (mm)": r.min_depth_mm,
                "min volume (mm³)": r.min_volume_mm3,
                "max count": r.max_count,
                "region (mm)": None if r.region_mm is None else list(r.region_mm),
                **(
                    {}
                    if r.polygon_mm is None
                    else {"polygon (mm)": [list(p) for p in r.polygon_mm]}
                ),
            }
            for r in recipe.defect_rules
        ]
        shaped = [
            {
                "name": m.name,
                "region (mm)": None if m.region_mm is None else list(m.region_mm),
                "polygon (mm)": None if m.polygon_mm is None else [list(p) for p in m.polygon_mm],
                "line (mm)": None if m.line_mm is None else list(m.line_mm),
            }
            for m in recipe.measurements
            if m.region_mm is not None or m.polygon_mm is not None or m.line_mm is not None
        ]
        if shaped:
            info["measurement regions"] = shaped
    return _mapping_html(info)


def build_report_html(
    result: InspectionResult,
    /,
    *,
    heightmap: HeightMap | None = None,
    recipe: Recipe | None = None,
    rig: Mapping[str, Any] | None = None,
    figures: ReportFigures | None = None,
    title: str | None = None,
    generated: datetime | None = None,
    plotly_src: str | None = None,
) -> str:
    """The inspection report as one self-contained HTML page.

    Parameters
    ----------
    result : InspectionResult
        From :func:`lumiform.inspect.inspect_heightmap` (figures need its
        in-memory comparison or `heightmap`).
    heightmap : HeightMap, keyword-only, optional
        The measured map, shown when `result` has no comparison.
    recipe : Recipe, keyword-only, optional
        Adds the nominal values and tool names to the measurement table and the
        recipe's description, reference and rules.
    rig : mapping, keyword-only, optional
        Rig metadata to list (a scan's ``meta``: camera, lights, part, …).
    figures : ReportFigures, keyword-only, optional
        Already drawn figures (:func:`lumiform.report.figures.render_figures`);
        drawn here when omitted.
    title : str, keyword-only, optional
        Page title; default ``"<verdict> — <recipe name>"``.
    generated : datetime, keyword-only, optional
        Time stamp printed on the page (default now, UTC).
    plotly_src : str, keyword-only, optional
        A same-origin URL of the plotly.js bundle (``lumiform serve``'s
        ``/static/…``) to load instead of embedding it; the page then needs
        that server.

    Returns
    -------
    str
        The page (UTF-8 text; without `plotly_src`, no external references).
    """
    if plotly_src is not None and not _is_local_path(plotly_src):
        raise InputError(
            f"`plotly_src` must be a path on the serving origin such as "
            f"'/static/plotly-gl3d.min.js'; got {plotly_src!r}."
        )
    if figures is None:
        figures = render_figures(result, heightmap)
    when = (generated or datetime.now(UTC)).isoformat(timespec="seconds")
    verdict = result.verdict
    page_title = title if title is not None else f"{verdict} — {result.recipe_name}"
    specs = {m.name: m for m in recipe.measurements} if recipe is not None else {}

    parts: list[str] = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        _CSP_META.format(_CSP if plotly_src is None else SERVED_CSP),
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        '<meta name="generator" content="lumiform">',
        f"<title>{_e(page_title)}</title><style>{_STYLE}</style></head><body><main>",
        "<header>",
        _traffic_light(verdict),
        f'<div><div class="verdict {_e(verdict)}" id="verdict">{_e(verdict)}</div>',
        f"<h1>{_e(result.recipe_name)}</h1>",
        f'<div class="meta">recipe hash <code>{_e(result.recipe_hash)}</code></div>',
        f'<div class="meta">source {_e(result.meta.get("source", "") or "—")} · '
        f"report generated {_e(when)}</div>",
    ]
    if result.reasons:
        items = "".join(f"<li>{_e(r)}</li>" for r in result.reasons)
        parts.append(f'<ul class="reasons">{items}</ul>')
    parts.append("</div></header>")

    parts.append('<h2 id="measurements">Measurements</h2>')
    parts.append(
        _table(
            [
                "Measurement",
                "Tool",
                "Nominal",
                "Measured",
                "Tolerance",
                "Limits",
                "Unit",
                "Verdict",
                "Reason",
            ],
            _measurement_rows(result.judgements, specs),
            "The recipe takes no measurements.",
        )
    )
    parts.append('<h2 id="rules">Defect rules</h2>')
    parts.append(
        _table(
            ["Rule", "Counted", "Allowed", "Verdict", "Reason"],
            _rule_rows(result.judgements),
            "The recipe has no defect rules.",
        )
    )
    parts.append('<h2 id="defects">Defects</h2>')
    parts.append(
        _table(
            [
                "#",
                "Kind",
                "Centroid x, y (mm)",
                "Bounding box (mm)",
                "Area (mm²)",
                "Max depth (mm)",
                "Peak deviation (mm)",
                "Volume (mm³)",
                "Length × width (mm)",
                "Max score (σ)",
                "Threshold (mm)",
                "Plot",
            ],
            _defect_rows(result, figures),
            "No defects found.",
        )
    )

    parts.append('<h2 id="maps">Height and deviation</h2>')
    if not figures.images:
        parts.append('<p class="empty">No height map was given; no figures.</p>')
    else:
        parts.append('<div class="figs">')
        if "height.png" in figures.images:
            parts.append(
                _img(
                    "height.png",
                    figures.images["height.png"],
                    "height map in false colour with defect outlines",
                    f"Height (height.png), {_range_text(figures.height_range)}; "
                    "defects numbered as in the table.",
                )
            )
        if "deviation.png" in figures.images:
            parts.append(
                _img(
                    "deviation.png",
                    figures.images["deviation.png"],
                    "deviation map in false colour with defect outlines",
                    "Deviation from the reference (deviation.png): blue below, red above, "
                    f"{_range_text(figures.deviation_range)}.",
                )
            )
        parts.append("</div>")
    interactive: list[str] = []
    if figures.surface is not None:
        interactive.append('<h2 id="view3d">3D view</h2>')
        interactive.append(
            '<div class="controls">Drag to turn, scroll to zoom; coloured by '
            f"{_e(figures.surface.colour_kind)} (mm); "
            f"{figures.surface.z_mm.shape[1]} × {figures.surface.z_mm.shape[0]} points, "
            f"every {figures.surface.step_px} px; defects numbered as in the table.</div>"
        )
        interactive.append(
            '<div class="plot">'
            + figure_block(surface_figure(figures.surface, result.defects), "lf-3d")
            + "</div>"
        )
    profile_items = [
        (i, figures.profiles[i - 1] if i - 1 < len(figures.profiles) else None, pair)
        for i, pair in enumerate(figures.profile_data, start=1)
        if pair is not None
    ]
    if profile_items:
        interactive.append('<h2 id="profiles">Profiles through the defects</h2>')
        for i, name, pair in profile_items:
            d = result.defects[i - 1]
            file_note = f" (figure file {name})" if name else ""
            interactive.append(
                f'<div id="profile-{i}" class="plot"><div class="meta">Defect {i} '
                f"({_e(d.kind)}) at ({d.centroid_mm[0]:.3f}, {d.centroid_mm[1]:.3f}) mm: "
                "deviation along x and y through the centroid, ± threshold dashed, extent "
                f"shaded{_e(file_note)}.</div>"
                + figure_block(profile_plot(pair, threshold_mm=d.threshold_mm), f"lf-profile-{i}")
                + "</div>"
            )
    parts.extend(interactive)

    parts.append('<h2 id="recipe">Recipe</h2>')
    parts.append(_recipe_section(result, recipe))
    parts.append('<h2 id="alignment">Alignment</h2>')
    parts.append(
        _mapping_html(dict(result.alignment))
        if result.alignment is not None
        else '<p class="empty">No alignment (no reference, or alignment switched off).</p>'
    )
    parts.append('<h2 id="provenance">Provenance</h2>')
    parts.append(_mapping_html(dict(result.meta)))
    parts.append('<h2 id="rig">Rig</h2>')
    parts.append(
        _mapping_html(dict(rig))
        if rig is not None
        else '<p class="empty">No rig metadata given.</p>'
    )
    parts.append("</main>")
    if interactive:  # the library once, after the plots' data blocks, then the loader
        if plotly_src is None:
            packed = base64.b64encode(plotly_bundle_gz()).decode("ascii")
            parts.append(f"{_BUNDLE_OPEN}{packed}</script>")
        else:
            parts.append(f'<script src="{_e(plotly_src)}"></script>')
        parts.append(f"<script>{PLOT_LOADER_JS}</script>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _is_local_path(url: str) -> bool:
    """A path on the serving origin: starts with one ``/``, no scheme, no quotes."""
    return (
        isinstance(url, str)
        and url.startswith("/")
        and not url.startswith("//")
        and not any(c in url for c in "\"'<>\\ ")
        and ":" not in url.split("?", 1)[0]
    )


def relink_plotly(page: str, src: str, /) -> str:
    """A standalone report page made to load plotly.js from `src` instead of its own copy.

    What ``lumiform serve`` does to a stored report before sending it: the
    embedded bundle (0.74 MB) becomes ``<script src=…>`` of the application's
    cached copy and the page's Content-Security-Policy allows that one origin's
    scripts. Pages without the embedded bundle are returned unchanged.

    Parameters
    ----------
    page : str
        A page written by :func:`build_report_html`.
    src : str
        A same-origin path, e.g. ``"/static/plotly-gl3d.min.js"``.

    Returns
    -------
    str
    """
    if not _is_local_path(src):
        raise InputError(f"`src` must be a path on the serving origin; got {src!r}.")
    start = page.find(_BUNDLE_OPEN)
    if start < 0:
        return page
    end = page.index("</script>", start) + len("</script>")
    page = page[:start] + f'<script src="{_e(src)}"></script>' + page[end:]
    return page.replace(_CSP_META.format(_CSP), _CSP_META.format(SERVED_CSP), 1)
