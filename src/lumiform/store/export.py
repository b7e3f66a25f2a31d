"""Stored inspections as CSV: one row per part, one column per measurement."""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable
from typing import Any

from lumiform.io._atomic import atomic_write_bytes
from lumiform.store.sql import StoredInspection

__all__ = ["results_csv_text", "write_results_csv"]


_CSV_FIXED = (
    "id",
    "time",
    "part_id",
    "recipe_name",
    "recipe_hash",
    "verdict",
    "n_defects",
    "reasons",
    "scan_path",
    "report_path",
    "repeat_of",
)


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return value


def results_csv_text(rows: Iterable[StoredInspection], /) -> tuple[str, int]:
    """Stored inspections as CSV text (see :func:`write_results_csv`) and the row count.

    Examples
    --------
    >>> text, n = results_csv_text([])
    >>> n, text.split(",")[:3]
    (0, ['id', 'time', 'part_id'])
    """
    records = []
    names: dict[str, None] = {}
    for row in rows:
        result = row.result
        records.append((row, result))
        for name in result.measurements:
            names.setdefault(name, None)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([*_CSV_FIXED, *names])
    for row, result in records:
        writer.writerow(
            [
                row.id,
                row.time,
                row.part_id,
                row.recipe_name,
                row.recipe_hash,
                row.verdict,
                len(result.defects),
                "; ".join(result.reasons),
                _csv_value(row.scan_path),
                _csv_value(row.report_path),
                _csv_value(row.repeat_of),
                *(_csv_value(result.measurements.get(name)) for name in names),
            ]
        )
    return buf.getvalue(), len(records)


def write_results_csv(path: str | os.PathLike[str], rows: Iterable[StoredInspection], /) -> int:
    """Write stored inspections as CSV, atomically; returns the number of rows.

    Columns: ``id, time, part_id, recipe_name, recipe_hash, verdict, n_defects,
    reasons, scan_path, report_path, repeat_of`` (the id of the first
    inspection of the same scan under the same recipe version, empty for a
    first one) and one column per measurement name (in the order they first
    appear; empty where a row has none or it could not be measured). Floats
    keep every digit (``repr``); ``reasons`` joins the failed judgements with
    ``"; "``.

    Raises
    ------
    InputError
        The file cannot be written (nothing is left half-written), or a stored
        result is damaged.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     n = write_results_csv(pathlib.Path(d) / "r.csv", [])
    ...     header = (pathlib.Path(d) / "r.csv").read_text().strip().split(",")
    >>> header[:3], header[-3:]
    (['id', 'time', 'part_id'], ['scan_path', 'report_path', 'repeat_of'])
    """
    text, n = results_csv_text(rows)
    atomic_write_bytes(path, text.encode("utf-8"))
    return n
