"""Names of :mod:`lumiform.report`, loaded on first use (lazy_loader reads this stub)."""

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
