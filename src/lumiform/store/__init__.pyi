"""Names of :mod:`lumiform.store`, loaded on first use (lazy_loader reads this stub)."""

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
    "sql",
    "sqlite",
    "write_golden_model",
    "write_result",
    "write_results_csv",
]
