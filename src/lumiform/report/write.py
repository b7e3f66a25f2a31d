"""Write an inspection report: the HTML page and its PNG figures folder, atomically.

:func:`write_report` writes ``out.html`` (self-contained: the height and
deviation maps embedded as PNG, the 3D view and the defect profiles as plotly
plots with plotly.js inlined) and, beside it, ``out_figures/`` with the figures
as PNG files for documents (matplotlib): ``height.png``, ``deviation.png`` and
``profile_01.png``, … (one per defect, numbered as in the report).

Everything is drawn in memory first, so a drawing error writes nothing. The
page and the figures folder are written under temporary names, then put in
place as one unit (:func:`lumiform.io._atomic.replace_together`): the old page
is moved aside first, the figures folder replaced, the new page renamed in
last. A process killed in between leaves no page at all — never an old page
beside new figures, which would look complete and be mixed — and the next
report written there removes what the killed one left. A failure (full or
read-only disk) restores the old page and figures and leaves no temporary.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from lumiform.errors import InputError
from lumiform.inspect import InspectionResult, Recipe
from lumiform.io._atomic import atomic_write_bytes, new_temporary, replace_together
from lumiform.types import HeightMap

__all__ = ["ReportFiles", "figures_folder", "write_report"]


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote.

    Attributes
    ----------
    html : pathlib.Path
        The report page.
    figures_dir : pathlib.Path or None
        The PNG folder (None with ``figures=False`` or when there is nothing to draw).
    figures : tuple of pathlib.Path
        The PNG files, in report order.
    """

    html: Path
    figures_dir: Path | None
    figures: tuple[Path, ...]


def figures_folder(path: str | os.PathLike[str]) -> Path:
    """The figures folder that belongs to a report page: ``out.html`` → ``out_figures``.

    Examples
    --------
    >>> figures_folder("reports/part-17.html").as_posix()
    'reports/part-17_figures'
    """
    p = Path(path)
    return p.with_name(f"{p.stem}_figures")


def write_report(
    path: str | os.PathLike[str],
    result: InspectionResult,
    /,
    *,
    heightmap: HeightMap | None = None,
    recipe: Recipe | None = None,
    rig: Mapping[str, Any] | None = None,
    figures: bool = True,
    title: str | None = None,
    generated: datetime | None = None,
) -> ReportFiles:
    """Write the HTML report of one inspection and its PNG figures folder.

    Parameters
    ----------
    path : str or os.PathLike
        The page, ending in ``.html`` or ``.htm``; replaced if it exists.
        Missing parent folders are created.
    result : InspectionResult
        From :func:`lumiform.inspect.inspect_heightmap`; its in-memory
        comparison gives the deviation map and the profiles.
    heightmap : HeightMap, keyword-only, optional
        The measured map, shown when `result` has no comparison (a recipe
        without reference, or a result read back from JSON).
    recipe : Recipe, keyword-only, optional
        Adds nominal values, tools, description and rules.
    rig : mapping, keyword-only, optional
        Rig metadata to list (``scan.meta`` of a scan folder).
    figures : bool, keyword-only
        Also write the figures folder ``<stem>_figures/`` (default True). An
        existing folder of that name is replaced.
    title : str, keyword-only, optional
        Page title.
    generated : datetime, keyword-only, optional
        Time stamp printed on the page (default now, UTC).

    Returns
    -------
    ReportFiles

    Raises
    ------
    InputError
        If `path` does not end in ``.html``/``.htm``, or the page or the folder
        cannot be written (nothing new is left behind).
    """
    from lumiform.report.figures import render_figures
    from lumiform.report.html import build_report_html

    target = Path(path)
    if target.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"a report is an HTML file; {target} must end in .html.")
    if not isinstance(result, InspectionResult):
        raise InputError(f"`result` must be an InspectionResult; got {type(result).__name__}.")
    drawn = render_figures(result, heightmap)
    page = build_report_html(
        result,
        heightmap=heightmap,
        recipe=recipe,
        rig=rig,
        figures=drawn,
        title=title,
        generated=generated,
    ).encode("utf-8")
    folder = figures_folder(target) if figures and drawn.images else None
    if folder is None:
        atomic_write_bytes(target, page)
        return ReportFiles(html=target, figures_dir=None, figures=())
    page_tmp = new_temporary(target)
    folder_tmp: Path | None = None
    try:
        page_tmp.write_bytes(page)
        folder_tmp = new_temporary(folder, folder=True)
        for name, png in drawn.images.items():
            (folder_tmp / name).write_bytes(png)
    except OSError as err:
        _discard(page_tmp, folder_tmp)
        raise InputError(
            f"cannot write the report {target} and its figures: {err.strerror or err}. Check "
            "that the folder is writable and that the disk has free space, or choose another "
            "path."
        ) from err
    except BaseException:
        _discard(page_tmp, folder_tmp)
        raise
    replace_together([(page_tmp, target), (folder_tmp, folder)])
    return ReportFiles(
        html=target, figures_dir=folder, figures=tuple(folder / name for name in drawn.images)
    )


def _discard(page_tmp: Path, folder_tmp: Path | None) -> None:
    """Remove this call's temporaries after a failed write."""
    import shutil

    page_tmp.unlink(missing_ok=True)
    if folder_tmp is not None:
        shutil.rmtree(folder_tmp, ignore_errors=True)
