"""Inspection reports: one self-contained HTML page and PNG figures per inspection.

* :func:`build_report_html` (:mod:`~lumiform.report.html`): the page as text,
  with the verdict, the measurement table against tolerances, the defects,
  the height and deviation maps, a 3D view and a profile through each defect;
  nothing in it is loaded from the network.
* :func:`render_figures` (:mod:`~lumiform.report.figures`): the figures as PNG
  bytes, drawn with matplotlib (Agg, no display), and the data of the
  interactive views, drawn with plotly (:mod:`~lumiform.report.interactive`)
  and embedded with plotly.js inlined, so the page opens offline.

Pure functions: :func:`lumiform.report.write.write_report` writes the page and
its figures folder atomically.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
    from . import (
        figures,
        html,
        interactive,
        write,
    )
    from .figures import (
        ReportFigures,
        render_figures,
    )
    from .html import (
        build_report_html,
    )

__all__ = [
    "ReportFigures",
    "build_report_html",
    "figures",
    "html",
    "interactive",
    "render_figures",
    "write",
]

__getattr__, __dir__ = attach(__name__, __file__)
