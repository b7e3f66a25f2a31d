"""Opening a results store: the backend chosen from a path or a URL.

:func:`open_store` picks the backend: a path, ``sqlite:///relative.db`` or
``sqlite:////absolute.db`` open :class:`~lumiform.store.sqlite.SQLiteStore`;
``postgresql://user:password@host:5432/db`` opens
:class:`~lumiform.store.postgres.PostgresStore` (any libpq URL:
``?sslmode=require``, ``?options=-csearch_path%3Dline3`` for a schema of its own).
"""

from __future__ import annotations

import os

from lumiform.errors import InputError
from lumiform.store.sql import Store
from lumiform.store.sqlite import SQLiteStore

__all__ = ["DEFAULT_STORE", "default_store", "open_store"]


#: The store the command line uses without ``--store`` (and without ``$LUMIFORM_STORE``).
DEFAULT_STORE = "lumiform-results.db"


def default_store() -> str:
    """The store used when none is named: ``$LUMIFORM_STORE``, else :data:`DEFAULT_STORE`.

    Examples
    --------
    >>> import os
    >>> default_store() == os.environ.get("LUMIFORM_STORE", "lumiform-results.db")
    True
    """
    return os.environ.get("LUMIFORM_STORE") or DEFAULT_STORE


_POSTGRES_SCHEMES = ("postgresql://", "postgres://", "postgresql+psycopg://")


def open_store(location: str | os.PathLike[str], /, *, readonly: bool = False) -> Store:
    """Open the results store at a path or URL.

    Parameters
    ----------
    location : str or os.PathLike
        A file path or ``sqlite:///relative.db`` / ``sqlite:////absolute.db``
        (``sqlite:///:memory:`` in memory): :class:`SQLiteStore`.
        ``postgresql://user:password@host:port/database`` (also ``postgres://``):
        :class:`~lumiform.store.postgres.PostgresStore`.
    readonly : bool
        Open for queries only.

    Returns
    -------
    Store
        Use it as a context manager to close it.

    Raises
    ------
    InputError
        An unknown URL scheme, or the backend's errors (see the classes).

    Examples
    --------
    >>> with open_store("sqlite:///:memory:") as store:
    ...     type(store).__name__, store.count()
    ('SQLiteStore', 0)
    """
    text = os.fspath(location)
    if not isinstance(text, str):
        raise InputError(f"a store location must be a path or URL text; got {location!r}.")
    if text.startswith(_POSTGRES_SCHEMES):
        from lumiform.store.postgres import PostgresStore

        return PostgresStore(text, readonly=readonly)
    if text.startswith("sqlite://"):
        rest = text[len("sqlite://") :]
        if rest in ("", "/"):
            rest = "/:memory:"
        if not rest.startswith("/"):
            raise InputError(
                f"{text!r}: an SQLite URL is sqlite:///relative/path.db or "
                "sqlite:////absolute/path.db (three or four slashes)."
            )
        return SQLiteStore(rest[1:], readonly=readonly)
    if "://" in text:
        scheme = text.split("://", 1)[0]
        raise InputError(
            f"{text!r}: unknown store URL scheme {scheme!r}; use a file path, sqlite:///…, "
            "or postgresql://user:password@host:port/database."
        )
    return SQLiteStore(text, readonly=readonly)
