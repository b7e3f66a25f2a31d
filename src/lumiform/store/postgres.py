"""The results store on a PostgreSQL server (several stations, one database).

Same table, same queries and the same errors as the SQLite store
(:mod:`lumiform.store.sql`); open it with
``open_store("postgresql://user:password@host:5432/database")``. Needs psycopg 3
(``pip install 'lumiform[postgres]'``), imported only when such a store is opened.

Differences that do not change what callers see:

* ``id`` is a ``bigint`` identity: ids grow and are never reused, but a
  rolled-back write leaves a gap.
* ``time`` is ``text COLLATE "C"``, the same sortable ISO 8601 text as in
  SQLite (byte order, whatever the database's locale).
* A table ``lumiform_store`` (one row: application id and schema version)
  marks the schema as a lumiform store, as ``PRAGMA application_id`` does in
  SQLite. The tables are created in the connection's current schema on the
  first writable open (under an advisory lock, so stations starting at once
  create them once); ``?options=-csearch_path%3Dline3`` in the URL puts a
  store in a schema of its own.
* Each write is one server transaction. If the client dies or the connection
  drops before the commit, the server rolls the transaction back.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

from lumiform.errors import InputError
from lumiform.store.sql import (
    _INSERT,
    APPLICATION_ID,
    SCHEMA_VERSION,
    _SQLStore,
    migration_statements,
)

if TYPE_CHECKING:
    import psycopg

__all__ = ["PostgresStore", "masked_url"]

_MARKER = "lumiform_store"

_CREATE = [
    f"CREATE TABLE {_MARKER} (application_id bigint NOT NULL, schema_version integer NOT NULL)",
    f"INSERT INTO {_MARKER} VALUES ({APPLICATION_ID}, 1)",
    """CREATE TABLE inspections (
        id bigint GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
        time text COLLATE "C" NOT NULL,
        part_id text NOT NULL,
        recipe_name text NOT NULL,
        recipe_hash text NOT NULL,
        verdict text NOT NULL CHECK (verdict IN ('PASS', 'FAIL')),
        result text NOT NULL,
        scan_path text,
        report_path text
    )""",
    "CREATE INDEX inspections_recipe_hash ON inspections (recipe_hash)",
    "CREATE INDEX inspections_verdict ON inspections (verdict)",
    "CREATE INDEX inspections_time ON inspections (time)",
]

#: Seconds to wait for the server when the URL sets no ``connect_timeout``.
CONNECT_TIMEOUT_S = 10


def _psycopg() -> Any:
    try:
        import psycopg
    except ImportError:
        raise InputError(
            "a PostgreSQL results store needs psycopg 3; install it with "
            "pip install 'lumiform[postgres]' (or psycopg[binary])."
        ) from None
    return psycopg


def masked_url(params: dict[str, Any]) -> str:
    """``postgresql://user@host:port/database`` from libpq parameters (no password).

    Examples
    --------
    >>> masked_url({"user": "qa", "password": "x", "host": "db1", "port": "5433", "dbname": "l"})
    'postgresql://qa@db1:5433/l'
    """
    user = params.get("user") or ""
    host = params.get("host") or params.get("hostaddr") or "localhost"
    port = params.get("port") or "5432"
    db = params.get("dbname") or user
    return f"postgresql://{user + '@' if user else ''}{host}:{port}/{db}"


class PostgresStore(_SQLStore):
    """Inspection results in a PostgreSQL database (see the module documentation).

    Parameters
    ----------
    url : str
        A libpq connection URL, ``postgresql://user:password@host:port/database``
        (query parameters such as ``sslmode``, ``connect_timeout`` or
        ``options`` pass through). A missing password is taken from
        ``PGPASSWORD`` or ``~/.pgpass`` as by every libpq client.
    readonly : bool
        Queries only: the session is read-only and :meth:`add` raises.

    Raises
    ------
    InputError
        The URL is malformed, psycopg is missing, the server cannot be reached,
        authentication fails, the database does not exist, the schema holds an
        ``inspections`` table that is not a lumiform store (or a newer one),
        or the user may not create the tables.
    """

    _placeholder = "%s"

    def __init__(self, url: str, /, *, readonly: bool = False) -> None:
        pg = _psycopg()
        self.readonly = bool(readonly)
        url = str(url)
        if url.startswith("postgresql+psycopg://"):
            url = "postgresql://" + url[len("postgresql+psycopg://") :]
        try:
            params = pg.conninfo.conninfo_to_dict(url)
        except pg.Error as err:
            raise InputError(
                f"not a valid PostgreSQL URL ({err}); write "
                "postgresql://user:password@host:port/database."
            ) from None
        self.location = masked_url(params)
        extra: dict[str, Any] = {"autocommit": True}
        if "connect_timeout" not in params:
            extra["connect_timeout"] = CONNECT_TIMEOUT_S
        if "application_name" not in params:
            extra["application_name"] = "lumiform"
        try:
            self._conn: psycopg.Connection[Any] | None = pg.connect(url, **extra)
        except pg.Error as err:
            raise self._connect_error(err, params) from None
        try:
            self._prepare()
        except BaseException as err:
            self.close()
            if isinstance(err, pg.Error):
                raise self._error(err, "open") from None
            raise

    # ------------------------------------------------------------------ set-up

    def _prepare(self) -> None:
        conn = self._connection()
        if self.readonly:
            conn.execute("SET SESSION CHARACTERISTICS AS TRANSACTION READ ONLY")
        with conn.transaction():
            if not self.readonly:
                # first, before any catalog lookup of this transaction: a station that
                # waited here sees the tables another one created meanwhile
                conn.execute("SELECT pg_advisory_xact_lock(%s)", [APPLICATION_ID])
            marker, table = self._tables()
            if not marker and not table:
                if self.readonly:
                    raise InputError(
                        f"{self.location}: no results store in this database (schema "
                        f"{self._schema()}); open it once without read-only to create it."
                    )
                for statement in _CREATE:
                    conn.execute(statement)
                self._migrate(1)
                return
            if table and not marker:
                raise InputError(
                    f"{self.location}: schema {self._schema()} holds a table `inspections` "
                    "that is not a lumiform results store; use another database or schema "
                    "(?options=-csearch_path%3Dname in the URL)."
                )
            if marker and not table:
                raise InputError(
                    f"{self.location}: the lumiform store's table `inspections` is missing "
                    "(dropped?); restore it from a backup or drop the table lumiform_store."
                )
            version = self._version()
            if version > SCHEMA_VERSION:
                raise InputError(
                    f"{self.location}: results store schema {version} is newer than this "
                    f"lumiform's ({SCHEMA_VERSION}); update lumiform."
                )
            if version < SCHEMA_VERSION:
                if self.readonly:
                    self._legacy = True
                else:
                    self._migrate(version)

    def _migrate(self, version: int) -> None:
        """Schema `version` to :data:`SCHEMA_VERSION`, inside the caller's transaction."""
        conn = self._connection()
        for statement in migration_statements(version):
            conn.execute(statement)
        conn.execute(f"UPDATE {_MARKER} SET schema_version = %s", [SCHEMA_VERSION])

    def _tables(self) -> tuple[bool, bool]:
        row = (
            self._connection()
            .execute(
                "SELECT to_regclass(%s) IS NOT NULL, to_regclass('inspections') IS NOT NULL",
                [_MARKER],
            )
            .fetchone()
        )
        assert row is not None  # a SELECT without FROM returns one row
        return bool(row[0]), bool(row[1])

    def _schema(self) -> str:
        row = self._connection().execute("SELECT current_schema()").fetchone()
        return "(none)" if row is None or row[0] is None else str(row[0])

    def _version(self) -> int:
        rows = (
            self._connection()
            .execute(f"SELECT application_id, schema_version FROM {_MARKER}")
            .fetchall()
        )
        if len(rows) != 1 or int(rows[0][0]) != APPLICATION_ID:
            raise InputError(
                f"{self.location}: the table {_MARKER} is damaged ({len(rows)} rows, "
                "expected one); restore the store from a backup."
            )
        return int(rows[0][1])

    def _connection(self) -> psycopg.Connection[Any]:
        if self._conn is None:
            raise InputError(f"the results store {self.location} is closed.")
        return self._conn

    # ------------------------------------------------------------------ errors

    def _connect_error(self, err: Exception, params: dict[str, Any]) -> InputError:
        text = " ".join(str(err).split())
        low = text.lower()
        user = params.get("user") or os.environ.get("PGUSER") or "(default user)"
        db = params.get("dbname") or "(default database)"
        if "password authentication failed" in low or "no password supplied" in low:
            hint = (
                f"authentication failed for user {user!r}: check the user name and password "
                "in the URL (postgresql://user:password@host/db), PGPASSWORD or ~/.pgpass"
            )
        elif "authentication failed" in low:
            hint = f"authentication failed for user {user!r}: check the credentials"
        elif "no pg_hba.conf entry" in low:
            hint = "the server refuses this client; allow it in the server's pg_hba.conf"
        elif "role" in low and "does not exist" in low:
            hint = f"the user {user!r} does not exist on the server; create it or fix the URL"
        elif "database" in low and "does not exist" in low:
            hint = f"the database {db!r} does not exist; create it (createdb {db}) or fix the URL"
        elif any(
            s in low
            for s in (
                "connection refused",
                "could not connect",
                "timeout expired",
                "failed to resolve host",
                "could not translate host",
                "name or service not known",
                "no route to host",
                "network is unreachable",
            )
        ):
            hint = (
                "cannot reach the PostgreSQL server: check that it is running and accepts "
                "TCP connections (listen_addresses), and that host and port in the URL are right"
            )
        else:
            hint = "check the URL and the server"
        return InputError(f"{self.location}: cannot connect ({text}); {hint}.")

    def _error(self, err: Exception, doing: str) -> InputError:
        pg = _psycopg()
        text = " ".join(str(err).split())
        state = getattr(err, "sqlstate", None) or ""
        nothing = "nothing of this write was stored" if doing == "write" else ""
        lost = (
            state.startswith(("08", "57P"))  # connection exception; server shut down, restarted
            or (isinstance(err, pg.OperationalError) and not state)
            or (self._conn is not None and self._conn.broken)
        )
        if lost:
            hint = (
                "the connection to the server was lost (a restart, a network failure or a "
                "terminated session); reopen the store"
            )
            if doing == "write":
                hint += (
                    " (the server rolls an uncommitted write back; only a drop during the "
                    "commit itself leaves it unknown, so check with `lumiform results list`)"
                )
            nothing = ""
        elif isinstance(err, pg.errors.DiskFull) or state.startswith("53"):
            hint = "the server is out of disk or memory; free space on it"
        elif isinstance(err, pg.errors.ReadOnlySqlTransaction):
            hint = (
                "the session or the server is read-only (a standby, or "
                "default_transaction_read_only); write to the primary, or open read-only to query"
            )
        elif isinstance(err, pg.errors.InsufficientPrivilege):
            hint = (
                "the user lacks a privilege; ask the database owner to GRANT it (creating the "
                "store needs CREATE on the schema, recording needs INSERT on inspections)"
            )
        elif isinstance(err, pg.errors.UndefinedTable | pg.errors.UndefinedColumn):
            hint = "the store's tables are missing or altered; restore them from a backup"
        elif state.startswith("23"):
            hint = "a record broke the table's rules"
        else:
            hint = "see the message"
        tail = f"; {hint}" + (f" ({nothing})" if nothing else "")
        return InputError(f"{self.location}: cannot {doing} the results store ({text}){tail}.")

    # ------------------------------------------------------------------ backend hooks

    def close(self) -> None:
        """Close the connection (idempotent)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __repr__(self) -> str:
        return f"PostgresStore({self.location!r}, readonly={self.readonly})"

    def _fetch(self, sql: str, args: Sequence[Any]) -> list[tuple[Any, ...]]:
        pg = _psycopg()
        conn = self._connection()
        try:
            return list(conn.execute(self._sql(sql), list(args)).fetchall())
        except pg.Error as err:
            raise self._error(err, "read") from None

    def _insert(self, rows: Iterator[tuple[Any, ...]]) -> list[int]:
        pg = _psycopg()
        conn = self._connection()
        sql = self._sql(_INSERT) + " RETURNING id"
        ids: list[int] = []
        try:
            with conn.transaction(), conn.cursor() as cur:
                for row in rows:
                    cur.execute(sql, row)
                    got = cur.fetchone()
                    ids.append(int(got[0]) if got else 0)
        except pg.Error as err:
            raise self._error(err, "write") from None
        return ids

    def check(self) -> None:
        """Check the store's marks and columns; InputError naming the problem.

        The server guards its own pages (checksums, WAL); this checks what
        lumiform relies on: the marker row and the columns of ``inspections``.
        """
        pg = _psycopg()
        conn = self._connection()
        try:
            marker, table = self._tables()
            if not (marker and table):
                raise InputError(
                    f"{self.location}: the results store's tables are missing "
                    f"(lumiform_store: {marker}, inspections: {table})."
                )
            self._version()
            conn.execute(f"SELECT {self._columns} FROM inspections LIMIT 0")
        except pg.Error as err:
            raise self._error(err, "check") from None
