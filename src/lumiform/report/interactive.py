"""Interactive report views with plotly, embedded offline.

* :func:`surface_figure`: the decimated height map as a 3D surface
  (:class:`lumiform.report.figures.SurfaceGrid`, at most
  :data:`~lumiform.report.figures.SURFACE_MAX_SIDE` points a side), coloured by
  the deviation (blue–white–red, the colour scale of the deviation map) or by
  the height, with the defects numbered at their centroids; true proportions
  (x, y and z in mm on the same scale).
* :func:`profile_plot`: the deviation along x and along y through a defect,
  with the threshold and the defect's extent.
* :func:`figure_block` turns a figure into a ``<div>`` and its JSON in a
  ``<script type="application/json">`` block (data, not code); the page's one
  loader script, :data:`PLOT_LOADER_JS`, draws every block once plotly.js is
  there.
* The library is plotly.js's **gl3d partial bundle** (scatter, the 3D traces:
  :data:`PLOTLY_BUNDLE`, 1.75 MB minified, 0.56 MB gzipped), shipped with
  lumiform in ``report/assets/`` as a gzip file. A standalone report embeds
  that gzip file as base64 (:func:`plotly_bundle_gz`) and the loader unpacks it
  in the browser (``DecompressionStream``), so a page opens offline at a
  fraction of the 4.8 MB of the full plotly.js; pages served by
  ``lumiform serve`` load the same file once from the application and the
  browser caches it (:func:`plotly_js`).

Arrays go to the page as plotly's base64 typed arrays (``float32``), so a
250 × 250 surface adds about 0.3 MB.
"""

from __future__ import annotations

import functools
import gzip
import hashlib
from collections.abc import Sequence
from importlib import resources
from typing import Any

import numpy as np
import plotly.graph_objects as go
from plotly.io.json import to_json_plotly
from plotly.subplots import make_subplots

from lumiform.inspect import Defect
from lumiform.report.figures import Profile, SurfaceGrid

__all__ = [
    "PLOTLY_BUNDLE",
    "PLOTLY_CONFIG",
    "PLOT_LOADER_JS",
    "figure_block",
    "figure_json",
    "plotly_bundle_gz",
    "plotly_js",
    "profile_plot",
    "surface_figure",
]

#: The plotly.js build lumiform ships (``report/assets/``): the npm package
#: ``plotly.js-gl3d-dist-min``, its version and the SHA-256 of the minified file.
PLOTLY_BUNDLE: dict[str, str] = {
    "package": "plotly.js-gl3d-dist-min",
    "version": "4.1.1",
    "file": "plotly-gl3d.min.js",
    "sha256": "aab04dcd9c103a92b18723f8c837712fe820f325d0bcd2421e415e8124a75b9f",
}

#: Options of every embedded plot: no plotly logo or link, PNG export kept.
PLOTLY_CONFIG: dict[str, Any] = {
    "displaylogo": False,
    "responsive": True,
    "toImageButtonOptions": {"format": "png", "scale": 2},
}

# plotly's RdBu runs red → blue; reversed, low (missing material) is blue
_DIVERGING = "RdBu"


@functools.cache
def plotly_bundle_gz() -> bytes:
    """The gzip file of the plotly.js bundle shipped with lumiform (:data:`PLOTLY_BUNDLE`).

    Raises
    ------
    RuntimeError
        The file is missing or is not the recorded build (a broken installation).
    """
    name = PLOTLY_BUNDLE["file"] + ".gz"
    try:
        packed = resources.files("lumiform.report").joinpath("assets", name).read_bytes()
    except OSError as err:
        raise RuntimeError(
            f"lumiform's plotly.js bundle report/assets/{name} is missing ({err}); "
            "reinstall lumiform."
        ) from None
    if hashlib.sha256(gzip.decompress(packed)).hexdigest() != PLOTLY_BUNDLE["sha256"]:
        raise RuntimeError(
            f"lumiform's plotly.js bundle report/assets/{name} is not the recorded build "
            f"{PLOTLY_BUNDLE['package']} {PLOTLY_BUNDLE['version']}; reinstall lumiform."
        )
    return packed


def plotly_js() -> str:
    """The plotly.js library of the reports (the minified gl3d partial bundle), as text."""
    return gzip.decompress(plotly_bundle_gz()).decode("utf-8")


#: The page's one script: draws every ``<script type="application/json" data-plot=ID>``
#: into the element ``ID`` once plotly.js is loaded, unpacking the embedded gzip bundle
#: (``<script id="lf-plotly-gz">``, base64) when no ``<script src>`` loaded it already.
PLOT_LOADER_JS = """(function () {
  "use strict";
  function say(text) {
    document.querySelectorAll("script[data-plot]").forEach(function (s) {
      var div = document.getElementById(s.getAttribute("data-plot"));
      if (div) { div.textContent = text; div.className += " plot-failed"; }
    });
  }
  function draw() {
    document.querySelectorAll("script[data-plot]").forEach(function (s) {
      var fig = JSON.parse(s.textContent);
      var div = document.getElementById(s.getAttribute("data-plot"));
      if (div) { window.Plotly.newPlot(div, fig.data, fig.layout, fig.config); }
    });
  }
  if (window.Plotly) { draw(); return; }
  var packed = document.getElementById("lf-plotly-gz");
  if (!packed) { say("The plotting library did not load."); return; }
  if (!("DecompressionStream" in window)) {
    say("This browser cannot unpack the interactive view (no DecompressionStream); "
      + "open the report in a current browser.");
    return;
  }
  var text = atob(packed.textContent.replace(/\\s+/g, ""));
  var bytes = new Uint8Array(text.length);
  for (var i = 0; i < text.length; i++) { bytes[i] = text.charCodeAt(i); }
  var stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
  new Response(stream).text().then(function (source) {
    (0, eval)(source);  // plotly.js sets window.Plotly
    draw();
  }).catch(function (err) { say("The interactive view failed to load: " + err); });
})();
"""


def _f32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float32))


def surface_figure(surface: SurfaceGrid, defects: Sequence[Defect] = ()) -> go.Figure:
    """The 3D view: `surface` as a plotly surface with the defects numbered.

    Parameters
    ----------
    surface : SurfaceGrid
        From :func:`lumiform.report.figures.render_figures`.
    defects : sequence of Defect
        Marked 1, 2, … at their centroids, just above the surface.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    deviation = surface.colour_kind == "deviation"
    low, high = surface.colour_range
    trace = go.Surface(
        x=_f32(surface.x_mm),
        y=_f32(surface.y_mm),
        z=_f32(surface.z_mm),
        surfacecolor=_f32(surface.colour),
        colorscale=_DIVERGING if deviation else "Viridis",
        reversescale=deviation,
        cmin=low,
        cmax=high,
        colorbar={"title": {"text": f"{surface.colour_kind} (mm)"}},
        hovertemplate=(
            "x %{x:.3f} mm<br>y %{y:.3f} mm<br>z %{z:.4f} mm<br>"
            + surface.colour_kind
            + " %{surfacecolor:.4f} mm<extra></extra>"
        ),
        name="surface",
    )
    fig = go.Figure(trace)
    if defects:
        z = surface.z_mm
        top = float(np.nanmax(z)) if np.isfinite(z).any() else 0.0
        xs, ys, zs, labels = [], [], [], []
        for i, d in enumerate(defects, start=1):
            cx, cy = d.centroid_mm
            col = int(np.clip(np.argmin(np.abs(surface.x_mm - cx)), 0, z.shape[1] - 1))
            row = int(np.clip(np.argmin(np.abs(surface.y_mm - cy)), 0, z.shape[0] - 1))
            here = z[row, col]
            xs.append(cx)
            ys.append(cy)
            zs.append((float(here) if np.isfinite(here) else top) + 0.02 * max(top, 1.0))
            labels.append(str(i))
        fig.add_trace(
            go.Scatter3d(
                x=xs,
                y=ys,
                z=zs,
                mode="markers+text",
                text=labels,
                textposition="top center",
                marker={"size": 4, "color": "magenta"},
                hovertemplate="defect %{text}<extra></extra>",
                name="defects",
                showlegend=False,
            )
        )
    fig.update_layout(
        template="none",
        height=620,
        margin={"l": 0, "r": 0, "t": 10, "b": 0},
        scene={
            "aspectmode": "data",
            "xaxis": {"title": {"text": "x (mm)"}},
            "yaxis": {"title": {"text": "y (mm)"}},
            "zaxis": {"title": {"text": "z (mm)"}},
            "camera": {"eye": {"x": -1.2, "y": -1.6, "z": 1.1}},
        },
    )
    return fig


def profile_plot(pair: Sequence[Profile], *, threshold_mm: float | None = None) -> go.Figure:
    """Deviation along x and along y through a defect, side by side.

    Parameters
    ----------
    pair : sequence of Profile
        From :func:`lumiform.report.figures.defect_profiles`.
    threshold_mm : float, keyword-only, optional
        Drawn as dashed lines at ± the threshold.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    fig = make_subplots(
        rows=1,
        cols=len(pair),
        subplot_titles=[
            f"along {p.axis} at {'y' if p.axis == 'x' else 'x'} = {p.at_mm:.3f} mm" for p in pair
        ],
        horizontal_spacing=0.1,
    )
    for k, prof in enumerate(pair, start=1):
        fig.add_vrect(
            x0=prof.span_mm[0],
            x1=prof.span_mm[1],
            fillcolor="#ffd88a",
            opacity=0.5,
            line_width=0,
            row=1,
            col=k,
        )
        fig.add_hline(y=0.0, line={"color": "#777", "width": 1}, row=1, col=k)
        if threshold_mm is not None:
            for sign in (-1.0, 1.0):
                fig.add_hline(
                    y=sign * threshold_mm,
                    line={"color": "#c41e1e", "width": 1, "dash": "dash"},
                    row=1,
                    col=k,
                )
        fig.add_trace(
            go.Scatter(
                x=_f32(prof.position_mm),
                y=_f32(prof.deviation_mm),
                mode="lines",
                line={"color": "#1f3c99", "width": 2},
                name=f"along {prof.axis}",
                hovertemplate=prof.axis + " %{x:.3f} mm<br>deviation %{y:.4f} mm<extra></extra>",
                showlegend=False,
            ),
            row=1,
            col=k,
        )
        fig.update_xaxes(title_text=f"{prof.axis} (mm)", row=1, col=k)
        fig.update_yaxes(title_text="deviation (mm)", row=1, col=k)
    fig.update_layout(template="none", height=330, margin={"l": 70, "r": 20, "t": 40, "b": 50})
    return fig


_HTML_SAFE = str.maketrans(
    {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}
)


def figure_json(fig: go.Figure) -> str:
    """The figure as ``{"data", "layout", "config"}`` JSON, safe inside a ``<script>`` block.

    Plotly's encoder writes the arrays as base64 typed arrays; ``<``, ``>``,
    ``&`` and the line separators are written as JSON's ``u`` escapes, so no text of
    the figure can close the element.

    Examples
    --------
    >>> fig = go.Figure(go.Scatter(x=[0, 1], y=[1, 2], name="</script>"))
    >>> text = figure_json(fig)
    >>> import json
    >>> "</script>" in text, json.loads(text)["data"][0]["name"]
    (False, '</script>')
    """
    plain = fig.to_plotly_json()
    payload = {"data": plain["data"], "layout": plain["layout"], "config": PLOTLY_CONFIG}
    return str(to_json_plotly(payload)).translate(_HTML_SAFE)


def figure_block(fig: go.Figure, div_id: str) -> str:
    """The ``<div>`` a figure is drawn into and its JSON block (see :data:`PLOT_LOADER_JS`).

    `div_id` is the element id (letters, digits and ``-`` only).
    """
    if not div_id or not all(c.isalnum() or c == "-" for c in div_id):
        raise ValueError(f"`div_id` must be letters, digits and '-'; got {div_id!r}.")
    height = int(fig.layout.height or 450)
    return (
        f'<div id="{div_id}" class="lf-plot" style="width:100%;height:{height}px"></div>'
        f'<script type="application/json" data-plot="{div_id}">{figure_json(fig)}</script>'
    )
