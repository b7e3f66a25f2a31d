"""The results store in an embedded SQLite file: the default, nothing to install or run.

:class:`SQLiteStore` (also named :class:`ResultStore`, its first name) keeps
the table of :mod:`lumiform.store.sql` in one file; ``PRAGMA application_id``
marks it as a lumiform store. Open it through
:func:`lumiform.store.open_store` (a path or ``sqlite:///…``)::

    from lumiform.store import open_store
    with open_store("results.db") as store:       # or "postgresql://…"
        row_id = store.add(result, part_id="A-0042")
        fails = store.query(verdict="FAIL", recipe_hash=recipe.content_hash)
        again = store.rejudge(new_recipe)          # [(stored row, new result), ...]

Every problem a user can cause — a file that is not a lumiform store, a damaged
database, a location that cannot be written, a full disk — raises
:class:`~lumiform.errors.InputError` naming the store, the problem and the fix.
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from lumiform.errors import InputError
from lumiform.store.sql import (
    _INSERT,
    _SCHEMA,
    APPLICATION_ID,
    SCHEMA_VERSION,
    _SQLStore,
    migration_statements,
)

__all__ = ["ResultStore", "SQLiteStore"]


class SQLiteStore(_SQLStore):
    """An SQLite file of inspection results (see the module documentation).

    Every write is one SQLite transaction (rollback journal, ``synchronous =
    FULL``); a process killed in the middle leaves a hot journal that the next
    open rolls back. ``application_id`` marks the file as a lumiform store.

    Parameters
    ----------
    path : str or os.PathLike
        The database file; created with its table when missing (its folder
        must exist). ``":memory:"`` keeps the store in memory.
    readonly : bool
        Open for queries only (the file must exist); writes raise InputError.

    Raises
    ------
    InputError
        The file is not a SQLite database or not a lumiform store, is damaged,
        or cannot be created or opened (missing or read-only folder).

    Examples
    --------
    >>> with SQLiteStore(":memory:") as store:
    ...     store.count()
    0
    """

    def __init__(self, path: str | os.PathLike[str], /, *, readonly: bool = False) -> None:
        self.path = str(path)
        self.location = self.path
        self.readonly = bool(readonly)
        memory = self.path == ":memory:"
        p = Path(self.path)
        if not memory:
            if p.is_dir():
                raise InputError(f"{p} is a folder; give the path of the database file.")
            if readonly and not p.is_file():
                raise InputError(f"{p}: no results store there to open read-only.")
            if not readonly and not p.exists() and not p.parent.is_dir():
                raise InputError(
                    f"{p}: the folder {p.parent} does not exist; create it or choose another path."
                )
        try:
            if memory:
                conn = sqlite3.connect(":memory:", isolation_level=None)
            else:
                mode = "ro" if readonly else "rwc"
                conn = sqlite3.connect(
                    f"{p.resolve().as_uri()}?mode={mode}", uri=True, isolation_level=None
                )
        except sqlite3.Error as err:
            raise InputError(
                f"{p}: cannot open the results store ({err}); check that the location "
                "exists and is writable."
            ) from None
        self._conn: sqlite3.Connection | None = conn
        try:
            self._prepare()
        except InputError:
            conn.close()
            self._conn = None
            raise
        except sqlite3.Error as err:
            conn.close()
            self._conn = None
            raise self._error(err, "open") from None

    # ------------------------------------------------------------------ set-up

    def _prepare(self) -> None:
        conn = self._connection()
        conn.execute("PRAGMA busy_timeout = 10000")
        app = conn.execute("PRAGMA application_id").fetchone()[0]
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if app == 0 and not tables:
            if self.readonly:
                raise InputError(f"{self.path}: an empty database, not a results store.")
            conn.execute("PRAGMA journal_mode = DELETE")
            try:  # table, indexes and the header marks in one transaction
                conn.executescript(_SCHEMA)
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
            self._migrate(1)
        elif app != APPLICATION_ID or "inspections" not in tables:
            raise InputError(
                f"{self.path} is an SQLite database but not a lumiform results store "
                f"(application_id {app:#x}, tables {sorted(tables)}); choose another file."
            )
        else:
            version = conn.execute("PRAGMA user_version").fetchone()[0]
            if version > SCHEMA_VERSION:
                raise InputError(
                    f"{self.path}: results store schema {version} is newer than this "
                    f"lumiform's ({SCHEMA_VERSION}); update lumiform."
                )
            if version < SCHEMA_VERSION:
                if self.readonly:
                    self._legacy = True
                else:
                    self._migrate(version)
        if not self.readonly:
            conn.execute("PRAGMA synchronous = FULL")

    def _migrate(self, version: int) -> None:
        """Bring a store of schema `version` to :data:`SCHEMA_VERSION` in one transaction."""
        conn = self._connection()
        conn.execute("BEGIN IMMEDIATE")
        try:
            for statement in migration_statements(version):
                conn.execute(statement)
            conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise

    def _connection(self) -> sqlite3.Connection:
        if self._conn is None:
            raise InputError(f"the results store {self.path} is closed.")
        return self._conn

    def _error(self, err: sqlite3.Error, doing: str) -> InputError:
        text = str(err)
        low = text.lower()
        if "not a database" in low or "malformed" in low or "corrupt" in low:
            hint = "the file is damaged or not an SQLite database; restore it from a backup"
        elif "readonly" in low or "read-only" in low:
            hint = "the store or its folder is read-only; open it with readonly=True to query"
        elif "full" in low:
            hint = "the disk is full; free space (nothing of this write was stored)"
        elif "unable to open" in low:
            hint = "check that the location exists and is writable"
        elif "locked" in low or "busy" in low:
            hint = "another process holds a write lock; try again"
        else:
            hint = "nothing of this write was stored" if doing == "write" else "see the message"
        return InputError(f"{self.path}: cannot {doing} the results store ({text}); {hint}.")

    # ------------------------------------------------------------------ backend hooks

    def close(self) -> None:
        """Close the connection (idempotent)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __repr__(self) -> str:
        return f"SQLiteStore({self.path!r}, readonly={self.readonly})"

    def _fetch(self, sql: str, args: Sequence[Any]) -> list[tuple[Any, ...]]:
        try:
            return self._connection().execute(sql, list(args)).fetchall()
        except sqlite3.Error as err:
            raise self._error(err, "read") from None

    def _insert(self, rows: Iterator[tuple[Any, ...]]) -> list[int]:
        conn = self._connection()
        ids: list[int] = []
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as err:
            raise self._error(err, "write") from None
        try:
            for row in rows:
                cur = conn.execute(_INSERT, row)
                ids.append(int(cur.lastrowid or 0))
            conn.execute("COMMIT")
        except BaseException as err:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            if isinstance(err, sqlite3.Error):
                raise self._error(err, "write") from None
            raise
        return ids

    def check(self) -> None:
        """Run SQLite's integrity check; InputError naming the problem if it fails."""
        try:
            rows = self._connection().execute("PRAGMA integrity_check").fetchall()
        except sqlite3.Error as err:
            raise self._error(err, "check") from None
        if [r[0] for r in rows] != ["ok"]:
            raise InputError(
                f"{self.path}: the results store is damaged: {'; '.join(r[0] for r in rows)}."
            )


#: The SQLite store under its first name (kept for existing code).
ResultStore = SQLiteStore


# ---------------------------------------------------------------------- CSV export
