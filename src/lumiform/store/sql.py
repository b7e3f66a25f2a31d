"""The SQL both results-store backends share: the table, the rows, the queries.

One table, ``inspections``, the same in SQLite and PostgreSQL::

    id           integer primary key   -- assigned on insert, never reused
    time         TEXT    ISO 8601 UTC  -- "2026-01-31T08:15:02.123456Z", sorts by time
    part_id      TEXT                  -- part or scan id ("" if none)
    recipe_name  TEXT
    recipe_hash  TEXT                  -- Recipe.content_hash ("sha256:…")
    verdict      TEXT                  -- "PASS" / "FAIL"
    result       TEXT                  -- the whole result as JSON (lumiform.store.files)
    scan_path    TEXT                  -- optional: raw scan, report (NULL if not given)
    report_path  TEXT

and, from schema 2 on (the station's traceability, :data:`STATION_COLUMNS`;
a store of schema 1 is migrated when it is first opened for writing, in one
transaction, its rows keeping NULL there)::

    serial            TEXT   -- the part's serial number
    rig_name          TEXT   -- [rig] name of the station
    rig_calibration   TEXT   -- JSON {kind: "sha256:…"} of the calibrations used
    software_version  TEXT   -- "lumiform 0.1.0"
    host              TEXT
    operator          TEXT
    timings           TEXT   -- JSON {"capture_s": …, "reconstruct_s": …, …}
    run_id            TEXT   -- the `lumiform run` that made the row
    run_kind          TEXT   -- "production" or "repeatability"

and, from schema 3 on (re-inspections, :data:`REPEAT_COLUMNS`; migrated the
same way)::

    source_digest  TEXT     -- lumiform.io.source_digest of the inspected input
    repeat_of      INTEGER  -- a re-inspection: id of the first row with the same
                            -- source_digest and recipe_hash (NULL for a first one)

with indexes on ``recipe_hash``, ``verdict`` and ``time``. Every write is one
transaction: an exception, a crash or a lost connection in the middle of
:meth:`Store.add_many` leaves none of its rows, and the rows committed before
stay readable. :class:`Store` is the interface callers use; ``_SQLStore``
holds the queries, and each backend supplies its connection and its errors.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from types import TracebackType
from typing import Any, Protocol, Self, runtime_checkable

from lumiform.errors import InputError
from lumiform.inspect import InspectionResult, Recipe, rejudge
from lumiform.store.files import result_json

__all__ = ["APPLICATION_ID", "SCHEMA_VERSION", "Store", "StoredInspection"]


#: ``PRAGMA application_id`` of a lumiform SQLite store ("LFRS").
APPLICATION_ID = 0x4C465253


#: Version of the schema written by this module (``PRAGMA user_version`` in SQLite).
SCHEMA_VERSION = 3


_SCHEMA = f"""
BEGIN IMMEDIATE;
CREATE TABLE IF NOT EXISTS inspections (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    time TEXT NOT NULL,
    part_id TEXT NOT NULL,
    recipe_name TEXT NOT NULL,
    recipe_hash TEXT NOT NULL,
    verdict TEXT NOT NULL CHECK (verdict IN ('PASS', 'FAIL')),
    result TEXT NOT NULL,
    scan_path TEXT,
    report_path TEXT
);
CREATE INDEX IF NOT EXISTS inspections_recipe_hash ON inspections (recipe_hash);
CREATE INDEX IF NOT EXISTS inspections_verdict ON inspections (verdict);
CREATE INDEX IF NOT EXISTS inspections_time ON inspections (time);
PRAGMA application_id = {APPLICATION_ID};
PRAGMA user_version = 1;
COMMIT;
"""


#: The station's record fields added by schema 2, with their SQL types (see the module notes).
STATION_COLUMNS = (
    "serial",
    "rig_name",
    "rig_calibration",
    "software_version",
    "host",
    "operator",
    "timings",
    "run_id",
    "run_kind",
)

#: Station fields stored as JSON text.
_JSON_FIELDS = ("rig_calibration", "timings")

_BASE_COLUMNS = (
    "id, time, part_id, recipe_name, recipe_hash, verdict, result, scan_path, report_path"
)

#: The columns added by schema 3 (re-inspections).
REPEAT_COLUMNS = ("source_digest", "repeat_of")

_COLUMNS = ", ".join((_BASE_COLUMNS, *STATION_COLUMNS, *REPEAT_COLUMNS))


def _columns_of(version: int) -> str:
    """The columns of a store of schema `version` open read-only (later ones read as NULL)."""
    station = STATION_COLUMNS if version >= 2 else tuple(f"NULL AS {c}" for c in STATION_COLUMNS)
    repeat = REPEAT_COLUMNS if version >= 3 else tuple(f"NULL AS {c}" for c in REPEAT_COLUMNS)
    return ", ".join((_BASE_COLUMNS, *station, *repeat))


# repeat_of is looked up in the same statement, so inside the write's transaction: two
# rows of one add_many with the same input see each other
_INSERT = (
    "INSERT INTO inspections (time, part_id, recipe_name, recipe_hash, "
    "verdict, result, scan_path, report_path, "
    + ", ".join((*STATION_COLUMNS, *REPEAT_COLUMNS))
    + ") VALUES ("
    + ", ".join("?" * (9 + len(STATION_COLUMNS)))
    + ", (SELECT MIN(id) FROM inspections WHERE source_digest = ? AND recipe_hash = ?))"
)


def migration_statements(from_version: int, /) -> list[str]:
    """SQL that brings the ``inspections`` table from `from_version` to :data:`SCHEMA_VERSION`.

    Examples
    --------
    >>> migration_statements(1)[0]
    'ALTER TABLE inspections ADD COLUMN serial TEXT'
    >>> migration_statements(2)[0]
    'ALTER TABLE inspections ADD COLUMN source_digest TEXT'
    >>> migration_statements(3)
    []
    """
    out: list[str] = []
    if from_version < 2:
        out += [f"ALTER TABLE inspections ADD COLUMN {c} TEXT" for c in STATION_COLUMNS]
        out.append("CREATE INDEX IF NOT EXISTS inspections_run_id ON inspections (run_id)")
        out.append("CREATE INDEX IF NOT EXISTS inspections_serial ON inspections (serial)")
    if from_version < 3:
        out += [
            "ALTER TABLE inspections ADD COLUMN source_digest TEXT",
            "ALTER TABLE inspections ADD COLUMN repeat_of INTEGER",
            "CREATE INDEX IF NOT EXISTS inspections_source "
            "ON inspections (source_digest, recipe_hash)",
        ]
    return out


_FIELDS = frozenset(
    {"part_id", "time", "scan_path", "report_path", "source_digest", *STATION_COLUMNS}
)

_DIGEST = re.compile(r"^sha256:[0-9a-f]{64}$")


@dataclass(frozen=True)
class StoredInspection:
    """One row of the store.

    Attributes
    ----------
    id : int
    time : str
        ISO 8601 UTC (``...Z``).
    part_id, recipe_name, recipe_hash, verdict : str
    result_json : str
        The stored JSON; :attr:`result` parses it.
    scan_path, report_path : str or None
    serial, rig_name, software_version, host, operator, run_id, run_kind : str or None
        The station's record (schema 2; None in rows stored before).
    rig_calibration, timings : str or None
        JSON text; :attr:`calibration_hashes` and :attr:`timing` parse them.
    source_digest : str or None
        :func:`lumiform.io.source_digest` of the inspected input (schema 3; None
        in rows stored before, or when none was given).
    repeat_of : int or None
        A re-inspection of the same input under the same recipe version: the
        id of its first inspection (None for a first inspection).
    """

    id: int
    time: str
    part_id: str
    recipe_name: str
    recipe_hash: str
    verdict: str
    result_json: str
    scan_path: str | None = None
    report_path: str | None = None
    serial: str | None = None
    rig_name: str | None = None
    rig_calibration: str | None = None
    software_version: str | None = None
    host: str | None = None
    operator: str | None = None
    timings: str | None = None
    run_id: str | None = None
    run_kind: str | None = None
    source_digest: str | None = None
    repeat_of: int | None = None

    @property
    def calibration_hashes(self) -> dict[str, str]:
        """``{kind: sha256}`` of the rig calibrations the part was measured with."""
        return _json_object(self.rig_calibration)

    @property
    def timing(self) -> dict[str, float]:
        """Seconds per stage of the part's cycle (capture, reconstruct, inspect, …)."""
        return _json_object(self.timings)

    @property
    def result(self) -> InspectionResult:
        """The stored :class:`~lumiform.inspect.InspectionResult` (without the maps)."""
        return InspectionResult.from_dict(self.payload, source=f"stored inspection {self.id}")

    @property
    def payload(self) -> dict[str, Any]:
        """The stored JSON as a dictionary (InputError if it is damaged)."""
        try:
            payload = json.loads(self.result_json)
        except json.JSONDecodeError as err:
            raise InputError(
                f"stored inspection {self.id}: its JSON is damaged ({err})."
            ) from None
        if not isinstance(payload, dict):
            raise InputError(f"stored inspection {self.id}: its JSON is not an object.")
        return payload

    @property
    def timestamp(self) -> datetime:
        """:attr:`time` as an aware UTC datetime."""
        return datetime.fromisoformat(self.time.replace("Z", "+00:00"))

    def to_dict(self) -> dict[str, Any]:
        """The row with its result parsed (what ``lumiform results show`` prints)."""
        return {
            "id": self.id,
            "time": self.time,
            "part_id": self.part_id,
            "recipe_name": self.recipe_name,
            "recipe_hash": self.recipe_hash,
            "verdict": self.verdict,
            "scan_path": self.scan_path,
            "report_path": self.report_path,
            **{c: getattr(self, c) for c in STATION_COLUMNS if c not in _JSON_FIELDS},
            "rig_calibration": self.calibration_hashes,
            "timings": self.timing,
            "source_digest": self.source_digest,
            "repeat_of": self.repeat_of,
            "result": self.payload,
        }


@runtime_checkable
class Store(Protocol):
    """What every results store offers (:class:`SQLiteStore`, ``PostgresStore``).

    Attributes
    ----------
    location : str
        The file or the URL, for messages (a password in a URL is masked).
    readonly : bool
        Opened for queries only; writes raise InputError.
    """

    location: str
    readonly: bool

    def add(
        self,
        result: InspectionResult,
        /,
        *,
        part_id: str = "",
        time: datetime | str | None = None,
        scan_path: str | os.PathLike[str] | None = None,
        report_path: str | os.PathLike[str] | None = None,
        station: Mapping[str, Any] | None = None,
        source_digest: str | None = None,
    ) -> int:
        """Record one result in its own transaction; returns the new row id."""
        ...

    def add_many(
        self, items: Iterable[InspectionResult | tuple[InspectionResult, Mapping[str, Any]]], /
    ) -> list[int]:
        """Record several results in one transaction: all of them, or none."""
        ...

    def query(
        self,
        *,
        recipe_hash: str | None = None,
        verdict: str | None = None,
        part_id: str | None = None,
        since: datetime | str | None = None,
        until: datetime | str | None = None,
        limit: int | None = None,
        source_digest: str | None = None,
        offset: int = 0,
        newest_first: bool = False,
    ) -> list[StoredInspection]:
        """Rows matching every given filter, oldest first (or newest first)."""
        ...

    def count(
        self,
        *,
        recipe_hash: str | None = None,
        verdict: str | None = None,
        part_id: str | None = None,
        since: datetime | str | None = None,
        until: datetime | str | None = None,
        source_digest: str | None = None,
    ) -> int:
        """Number of rows matching the filters."""
        ...

    def get(self, row_id: int, /) -> StoredInspection:
        """The row with id `row_id` (InputError if there is none)."""
        ...

    def check(self) -> None:
        """Check the store's integrity; InputError naming the problem."""
        ...

    def rejudge(
        self,
        recipe: Recipe,
        /,
        *,
        record: bool = False,
        recipe_hash: str | None = None,
        verdict: str | None = None,
        part_id: str | None = None,
        since: datetime | str | None = None,
        until: datetime | str | None = None,
    ) -> list[tuple[StoredInspection, InspectionResult]]:
        """Judge stored results again with `recipe`."""
        ...

    def close(self) -> None:
        """Close the connection (idempotent)."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


def _utc_text(when: datetime | str | None, what: str) -> str:
    """A time as sortable ISO 8601 UTC text; naive datetimes are taken as UTC."""
    if when is None:
        when = datetime.now(UTC)
    elif isinstance(when, str):
        try:
            when = datetime.fromisoformat(when.replace("Z", "+00:00"))
        except ValueError:
            raise InputError(
                f"`{what}` must be an ISO 8601 time such as '2026-01-31T08:15:00Z'; got {when!r}."
            ) from None
    if not isinstance(when, datetime):
        raise InputError(f"`{what}` must be a datetime or ISO 8601 text; got {when!r}.")
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return when.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _row(result: InspectionResult, fields: Mapping[str, Any]) -> tuple[Any, ...]:
    """The column values (after ``id``) of one result, validated."""
    if not isinstance(result, InspectionResult):
        raise InputError(
            f"only InspectionResult records can be stored; got {type(result).__name__}."
        )
    unknown = set(fields) - _FIELDS
    if unknown:
        raise InputError(f"unknown field(s) for a stored inspection: {sorted(unknown)}.")
    part_id = fields.get("part_id", "")
    if not isinstance(part_id, str):
        raise InputError(f"`part_id` must be text; got {part_id!r}.")
    paths = [fields.get(k) for k in ("scan_path", "report_path")]
    digest = fields.get("source_digest")
    if digest is not None and not (isinstance(digest, str) and _DIGEST.match(digest)):
        raise InputError(
            f"`source_digest` must be 'sha256:' and 64 hex digits "
            f"(lumiform.io.source_digest); got {digest!r}."
        )
    return (
        _utc_text(fields.get("time"), "time"),
        part_id,
        result.recipe_name,
        result.recipe_hash,
        result.verdict,
        result_json(result),
        *(None if v is None else os.fspath(v) for v in paths),
        *_station_values(fields),
        digest,
        digest,
        result.recipe_hash,
    )


class _SQLStore:
    """The backend-independent part of a store: rows, filters, queries, re-judging.

    A backend sets :attr:`location`, :attr:`readonly`, the placeholder style and
    implements :meth:`_fetch` (a read), :meth:`_insert` (one transaction),
    :meth:`check` and :meth:`close`.
    """

    location: str
    readonly: bool
    _placeholder = "?"
    #: The schema of an older store open read-only (not migrated; later columns read as
    #: NULL), or None.
    _legacy: int | None = None

    @property
    def _columns(self) -> str:
        return _COLUMNS if self._legacy is None else _columns_of(self._legacy)

    # ------------------------------------------------------------------ backend hooks

    def _fetch(self, sql: str, args: Sequence[Any]) -> list[tuple[Any, ...]]:
        raise NotImplementedError

    def _insert(self, rows: Iterator[tuple[Any, ...]]) -> list[int]:
        raise NotImplementedError

    def close(self) -> None:
        """Close the connection (idempotent)."""
        raise NotImplementedError

    def check(self) -> None:
        """Check the store's integrity; InputError naming the problem."""
        raise NotImplementedError

    # ------------------------------------------------------------------ lifetime

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _sql(self, sql: str) -> str:
        return sql if self._placeholder == "?" else sql.replace("?", self._placeholder)

    # ------------------------------------------------------------------ writing

    def add(
        self,
        result: InspectionResult,
        /,
        *,
        part_id: str = "",
        time: datetime | str | None = None,
        scan_path: str | os.PathLike[str] | None = None,
        report_path: str | os.PathLike[str] | None = None,
        station: Mapping[str, Any] | None = None,
        source_digest: str | None = None,
    ) -> int:
        """Record one result in its own transaction; returns the new row id.

        `station` holds the station's record fields (:data:`STATION_COLUMNS`:
        serial, rig_name, rig_calibration, software_version, host, operator,
        timings, run_id, run_kind). `source_digest`
        (:func:`lumiform.io.source_digest` of the inspected input) marks a
        re-inspection: a row whose input and recipe hash the store already
        holds gets ``repeat_of`` = the first such row's id.
        """
        (row_id,) = self.add_many(
            [
                (
                    result,
                    {
                        "part_id": part_id,
                        "time": time,
                        "scan_path": scan_path,
                        "report_path": report_path,
                        "source_digest": source_digest,
                        **dict(station or {}),
                    },
                )
            ]
        )
        return row_id

    def add_many(
        self, items: Iterable[InspectionResult | tuple[InspectionResult, Mapping[str, Any]]], /
    ) -> list[int]:
        """Record several results in one transaction: all of them, or none.

        Parameters
        ----------
        items : iterable
            Results, or ``(result, fields)`` pairs where `fields` may hold
            ``part_id``, ``time``, ``scan_path`` and ``report_path`` (as for
            :meth:`add`). The iterable is consumed inside the transaction: an
            exception while producing an item rolls every row of this call back.

        Returns
        -------
        list of int
            The new row ids, in order.
        """
        if self.readonly:
            raise InputError(f"{self.location}: the results store is open read-only.")

        def rows() -> Iterator[tuple[Any, ...]]:
            for item in items:
                result, fields = item if isinstance(item, tuple) else (item, {})
                yield _row(result, fields)

        return self._insert(rows())

    # ------------------------------------------------------------------ reading

    def _select(
        self,
        what: str,
        *,
        recipe_hash: str | None,
        verdict: str | None,
        part_id: str | None,
        since: datetime | str | None,
        until: datetime | str | None,
        source_digest: str | None = None,
    ) -> tuple[str, list[Any]]:
        where, args = [], []
        if source_digest is not None:
            if self._legacy is not None and self._legacy < 3:  # no input digests recorded
                where.append("1 = 0")
            else:
                where.append("source_digest = ?")
                args.append(source_digest)
        if recipe_hash is not None:
            where.append("recipe_hash = ?")
            args.append(recipe_hash)
        if verdict is not None:
            v = str(verdict).upper()
            if v not in ("PASS", "FAIL"):
                raise InputError(f"`verdict` must be 'PASS' or 'FAIL'; got {verdict!r}.")
            where.append("verdict = ?")
            args.append(v)
        if part_id is not None:
            where.append("part_id = ?")
            args.append(part_id)
        if since is not None:
            where.append("time >= ?")
            args.append(_utc_text(since, "since"))
        if until is not None:
            where.append("time < ?")
            args.append(_utc_text(until, "until"))
        sql = f"SELECT {what} FROM inspections"
        if where:
            sql += " WHERE " + " AND ".join(where)
        return sql, args

    def query(
        self,
        *,
        recipe_hash: str | None = None,
        verdict: str | None = None,
        part_id: str | None = None,
        since: datetime | str | None = None,
        until: datetime | str | None = None,
        limit: int | None = None,
        source_digest: str | None = None,
        offset: int = 0,
        newest_first: bool = False,
    ) -> list[StoredInspection]:
        """Rows matching every given filter, oldest first.

        `since` is inclusive and `until` exclusive; naive datetimes are UTC;
        `source_digest` selects the inspections of one input
        (:func:`lumiform.io.source_digest`). `newest_first` reverses the order;
        `offset` skips that many rows (with `limit`, one page of a long history).
        """
        sql, args = self._select(
            self._columns,
            recipe_hash=recipe_hash,
            verdict=verdict,
            part_id=part_id,
            since=since,
            until=until,
            source_digest=source_digest,
        )
        sql += " ORDER BY time DESC, id DESC" if newest_first else " ORDER BY time, id"
        if int(offset) < 0:
            raise InputError(f"`offset` must be >= 0; got {offset!r}.")
        if limit is not None and int(limit) < 0:
            raise InputError(f"`limit` must be >= 0; got {limit!r}.")
        if limit is not None or int(offset) > 0:  # SQLite needs a LIMIT before OFFSET
            sql += f" LIMIT {int(limit) if limit is not None else 2**63 - 1}"
        if int(offset) > 0:
            sql += f" OFFSET {int(offset)}"
        return [StoredInspection(*r) for r in self._fetch(sql, args)]

    def count(
        self,
        *,
        recipe_hash: str | None = None,
        verdict: str | None = None,
        part_id: str | None = None,
        since: datetime | str | None = None,
        until: datetime | str | None = None,
        source_digest: str | None = None,
    ) -> int:
        """Number of rows matching the filters (see :meth:`query`)."""
        sql, args = self._select(
            "COUNT(*)",
            recipe_hash=recipe_hash,
            verdict=verdict,
            part_id=part_id,
            since=since,
            until=until,
            source_digest=source_digest,
        )
        return int(self._fetch(sql, args)[0][0])

    def get(self, row_id: int, /) -> StoredInspection:
        """The row with id `row_id` (InputError if there is none)."""
        try:
            key = int(row_id)
        except (TypeError, ValueError):
            raise InputError(f"an inspection id is a whole number; got {row_id!r}.") from None
        rows = self._fetch(f"SELECT {self._columns} FROM inspections WHERE id = ?", [key])
        if not rows:
            raise InputError(
                f"{self.location}: no inspection with id {row_id} "
                "(`lumiform results list` shows the ids)."
            )
        return StoredInspection(*rows[0])

    # ------------------------------------------------------------------ re-judging

    def rejudge(
        self,
        recipe: Recipe,
        /,
        *,
        record: bool = False,
        recipe_hash: str | None = None,
        verdict: str | None = None,
        part_id: str | None = None,
        since: datetime | str | None = None,
        until: datetime | str | None = None,
    ) -> list[tuple[StoredInspection, InspectionResult]]:
        """Judge stored results again with `recipe` (:func:`lumiform.inspect.rejudge`).

        Parameters
        ----------
        recipe : Recipe
            The new recipe.
        record : bool
            Also store the new results (same part id and paths, time now), in
            one transaction.
        recipe_hash, verdict, part_id, since, until
            Which stored rows (see :meth:`query`); all by default.

        Returns
        -------
        list of (StoredInspection, InspectionResult)
            Each stored row with its new result.

        Raises
        ------
        InputError
            A stored result lacks a measurement or detection threshold of
            `recipe` (nothing is recorded then).
        """
        rows = self.query(
            recipe_hash=recipe_hash, verdict=verdict, part_id=part_id, since=since, until=until
        )
        out = []
        for row in rows:
            try:
                out.append((row, rejudge(row.result, recipe)))
            except InputError as err:
                raise InputError(f"stored inspection {row.id}: {err}") from None
        if record and out:
            self.add_many(
                (
                    new,
                    {
                        "part_id": row.part_id,
                        "scan_path": row.scan_path,
                        "report_path": row.report_path,
                        "source_digest": row.source_digest,
                    },
                )
                for row, new in out
            )
        return out


# ---------------------------------------------------------------------- station fields (schema 2)


def _json_object(text: str | None) -> dict[str, Any]:
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return {}
    return value if isinstance(value, dict) else {}


def _station_values(fields: Mapping[str, Any]) -> list[Any]:
    """The :data:`STATION_COLUMNS` of one row, checked (JSON fields as compact text)."""
    out: list[Any] = []
    for column in STATION_COLUMNS:
        value = fields.get(column)
        if value is None:
            out.append(None)
        elif column in _JSON_FIELDS:
            if not isinstance(value, Mapping):
                raise InputError(f"`{column}` must be a mapping; got {value!r}.")
            out.append(json.dumps(dict(value), sort_keys=True, allow_nan=False))
        elif isinstance(value, str):
            out.append(value)
        else:
            raise InputError(f"`{column}` must be text; got {value!r}.")
    return out
