"""What the inspection layer keeps: the results database and the recipe, model and result files.

* :mod:`~lumiform.store.sql` — the ``inspections`` table and the queries both
  backends share, the :class:`Store` interface;
* :mod:`~lumiform.store.sqlite` — an embedded SQLite file (the default);
* :mod:`~lumiform.store.postgres` — a PostgreSQL server, for several stations
  (``pip install 'lumiform[postgres]'``);
* :mod:`~lumiform.store.backends` — :func:`open_store` picks one from a path or URL;
* :mod:`~lumiform.store.export` — stored inspections as CSV;
* :mod:`~lumiform.store.files` — recipe files and their references (height
  map, CAD, golden model), golden models as ``.npz`` and results as JSON.

It sits above :mod:`lumiform.inspect` (it stores its records) and below the
pipeline, reports and the station. Every reader raises
:class:`~lumiform.errors.InputError` naming the file or store, the problem and
the fix; every file is written atomically.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
    from . import (
        backends,
        export,
        files,
        postgres,
        sql,
        sqlite,
    )
    from .backends import (
        DEFAULT_STORE,
        default_store,
        open_store,
    )
    from .export import (
        results_csv_text,
        write_results_csv,
    )
    from .files import (
        read_golden_model,
        read_recipe,
        read_reference,
        read_result,
        reference_for,
        result_json,
        write_golden_model,
        write_result,
    )
    from .sql import (
        APPLICATION_ID,
        SCHEMA_VERSION,
        Store,
        StoredInspection,
    )
    from .sqlite import (
        ResultStore,
        SQLiteStore,
    )

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_STORE",
    "SCHEMA_VERSION",
    "ResultStore",
    "SQLiteStore",
    "Store",
    "StoredInspection",
    "backends",
    "default_store",
    "export",
    "files",
    "open_store",
    "postgres",
    "read_golden_model",
    "read_recipe",
    "read_reference",
    "read_result",
    "reference_for",
    "result_json",
    "results_csv_text",
    "sql",
    "sqlite",
    "write_golden_model",
    "write_result",
    "write_results_csv",
]

__getattr__, __dir__ = attach(__name__, __file__)
