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

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
