"""lumiform.store: the results store, on SQLite and on a real PostgreSQL server.

Results come from real inspections of a small pyramid (one good, one with a
pocket). The store tests run on both backends (``store_url`` is parametrised);
the crash tests kill a writer process in the middle of a transaction.

PostgreSQL: ``$LUMIFORM_TEST_POSTGRES_URL`` if set (a database in which the
tests may create schemas), else a throw-away cluster started here with
``initdb`` and ``pg_ctl`` (from PATH or /usr/lib/postgresql/*/bin; as an
unprivileged user when run as root, since the server refuses to run as root),
else the PostgreSQL cases skip with the reason. Each test gets a schema of its
own, dropped afterwards.
"""

from __future__ import annotations

import glob
import json
import os
import pwd
import secrets
import shutil
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

import lumiform.store
import lumiform.store.sql as store_mod
from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.inspect import inspect_heightmap, parse_recipe
from lumiform.sim import render_truth
from lumiform.store import ResultStore, SQLiteStore, Store, open_store
from lumiform.types import HeightMap

RECIPE = """\
name = "pyramid-20"

[reference]
heightmap = "golden.tiff"
align = false

[[measurement]]
name = "height"
tool = "height"
nominal = 10.0
tol = 0.1

[[defect_rule]]
name = "dents"
kinds = ["dent", "crack", "missing"]
threshold_mm = 0.05
min_area_mm2 = 1.0
"""

T0 = datetime(2026, 1, 31, 8, 0, tzinfo=UTC)


# ---------------------------------------------------------------------- PostgreSQL server


def _pg_binary(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    candidates = glob.glob(f"/usr/lib/postgresql/*/bin/{name}")
    candidates.sort(key=lambda p: int(Path(p).parts[-3]) if Path(p).parts[-3].isdigit() else 0)
    return candidates[-1] if candidates else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start_cluster(initdb: str, pg_ctl: str) -> tuple[str, object]:
    """initdb + pg_ctl start in a temporary folder; returns (URL, stop function)."""
    run_as: list[str] = []
    owner = None
    if os.geteuid() == 0:  # postgres refuses to run as root: use an unprivileged user
        for name in ("postgres", "nobody"):
            try:
                owner = pwd.getpwnam(name)
            except KeyError:
                continue
            break
        if owner is None:
            _unavailable("running as root and no unprivileged user (postgres, nobody) to run it")
            return "", None
        runuser = shutil.which("runuser") or shutil.which("setpriv")
        if runuser is None:
            _unavailable("running as root and neither runuser nor setpriv to drop privileges")
            return "", None
        if runuser.endswith("runuser"):
            run_as = [runuser, "-u", owner.pw_name, "--"]
        else:
            run_as = [
                runuser,
                f"--reuid={owner.pw_uid}",
                f"--regid={owner.pw_gid}",
                "--clear-groups",
            ]
    # not under pytest's tmp_path: that is private to root (0700) and the server user must enter
    base = Path(tempfile.mkdtemp(prefix="lumiform-pg-"))
    password = secrets.token_hex(8)
    (base / "pw").write_text(password + "\n")
    if owner is not None:
        for p in (base, base / "pw"):
            os.chown(p, owner.pw_uid, owner.pw_gid)
    data, log = base / "data", base / "server.log"

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        # cwd: the server user may not enter the caller's folder (/root, a 0700 checkout)
        return subprocess.run(
            [*run_as, *args], capture_output=True, text=True, timeout=120, cwd=base
        )

    got = run(
        initdb, "-D", str(data), "-U", "lumiform", f"--pwfile={base / 'pw'}",
        "--auth=scram-sha-256", "-E", "UTF8", "--no-sync",
    )  # fmt: skip
    if got.returncode != 0:
        shutil.rmtree(base, ignore_errors=True)
        pytest.fail(f"initdb failed: {got.stderr or got.stdout}")
    # fsync off: the crash tests kill the client, not the server; this only saves time
    for _attempt in range(3):
        port = _free_port()
        opts = f"-c listen_addresses=127.0.0.1 -p {port} -c unix_socket_directories= -c fsync=off"
        got = run(pg_ctl, "-D", str(data), "-l", str(log), "-o", opts, "-w", "-t", "60", "start")
        if got.returncode == 0:
            break
    else:
        text = log.read_text() if log.exists() else got.stderr
        shutil.rmtree(base, ignore_errors=True)
        pytest.fail(f"pg_ctl start failed: {text}")

    def stop() -> None:
        run(pg_ctl, "-D", str(data), "-m", "immediate", "-w", "stop")
        shutil.rmtree(base, ignore_errors=True)

    return f"postgresql://lumiform:{password}@127.0.0.1:{port}/postgres", stop


def _unavailable(reason: str) -> None:
    """Skip — or fail where CI installed the server (``LUMIFORM_REQUIRE_POSTGRES=1``)."""
    if os.environ.get("LUMIFORM_REQUIRE_POSTGRES", "") not in ("", "0"):
        pytest.fail(f"LUMIFORM_REQUIRE_POSTGRES is set but {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def postgres_server():
    """URL of a PostgreSQL database for the tests (or skip, saying why)."""
    try:
        import psycopg  # noqa: F401
    except ImportError:
        _unavailable("psycopg is not installed: pip install 'lumiform[postgres]'")
    url = os.environ.get("LUMIFORM_TEST_POSTGRES_URL")
    if url:
        yield url
        return
    initdb, pg_ctl = _pg_binary("initdb"), _pg_binary("pg_ctl")
    if initdb is None or pg_ctl is None:
        _unavailable(
            "no PostgreSQL server: initdb/pg_ctl not on PATH nor in /usr/lib/postgresql/*/bin "
            "(apt-get install postgresql), and LUMIFORM_TEST_POSTGRES_URL is not set"
        )
        return
    url, stop = _start_cluster(initdb, pg_ctl)
    try:
        yield url
    finally:
        stop()  # type: ignore[operator]


def _with_schema(url: str, schema: str) -> str:
    return f"{url}{'&' if '?' in url else '?'}options=-csearch_path%3D{schema}"


@pytest.fixture
def pg_url(postgres_server):
    """A store URL on the server, in a fresh schema of its own (dropped afterwards)."""
    import psycopg

    schema = f"lf_test_{secrets.token_hex(4)}"
    with psycopg.connect(postgres_server, autocommit=True) as conn:
        conn.execute(f"CREATE SCHEMA {schema}")
    try:
        yield _with_schema(postgres_server, schema)
    finally:
        with psycopg.connect(postgres_server, autocommit=True) as conn:
            conn.execute(f"DROP SCHEMA {schema} CASCADE")


def _sql(url: str, statement: str) -> list[tuple]:
    """Run one statement on the test server in the store's schema (outside the store)."""
    import psycopg

    with psycopg.connect(url, autocommit=True) as conn:
        cur = conn.execute(statement)
        return cur.fetchall() if cur.description else []


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request, tmp_path):
    """Where to open a fresh store: an SQLite file, or a schema on the PostgreSQL server."""
    if request.param == "sqlite":
        return str(tmp_path / "results.db")
    return request.getfixturevalue("pg_url")


# ---------------------------------------------------------------------- results


@pytest.fixture(scope="module")
def results():
    px = (0.25, 0.25)
    ref = HeightMap(render_truth("pyramid-20", (100, 100), px).height_mm, px)
    x, y = grid_mm(ref.shape, px)
    dented = ref.with_z(np.where((x - 3) ** 2 + (y + 2) ** 2 < 1.5**2, ref.z_mm - 0.1, ref.z_mm))
    recipe = parse_recipe(RECIPE)
    good = inspect_heightmap(ref, recipe, reference=ref)
    bad = inspect_heightmap(dented, recipe, reference=ref)
    assert good.verdict == "PASS" and bad.verdict == "FAIL"
    return recipe, good, bad


def _fill(store, good, bad, n=6):
    """n rows, alternating PASS/FAIL, one minute apart."""
    return [
        store.add(
            good if k % 2 == 0 else bad,
            part_id=f"P{k:03d}",
            time=T0 + timedelta(minutes=k),
            scan_path=f"scans/P{k:03d}",
        )
        for k in range(n)
    ]


# ---------------------------------------------------------------------- both backends


def test_store_roundtrip_and_queries(store_url, results):
    recipe, good, bad = results
    with open_store(store_url) as store:
        assert isinstance(store, Store)
        ids = _fill(store, good, bad)
        assert ids == sorted(ids) and len(set(ids)) == 6
    with open_store(store_url) as store:  # reopened: everything committed
        assert store.count() == 6
        row = store.get(ids[1])
        assert (row.part_id, row.verdict, row.recipe_name) == ("P001", "FAIL", "pyramid-20")
        assert row.recipe_hash == recipe.content_hash and row.scan_path == "scans/P001"
        assert row.report_path is None
        assert row.time == "2026-01-31T08:01:00.000000Z" and row.timestamp == T0 + timedelta(
            1 / 1440
        )
        assert row.result.defects == bad.defects and row.result.verdict == "FAIL"
        assert row.result.measurements == bad.measurements
        assert row.to_dict()["result"]["verdict"] == "FAIL"
        assert [r.part_id for r in store.query(verdict="FAIL")] == ["P001", "P003", "P005"]
        assert store.count(verdict="pass") == 3
        assert store.count(recipe_hash=recipe.content_hash) == 6
        assert store.count(recipe_hash="sha256:other") == 0
        window = store.query(since=T0 + timedelta(minutes=2), until="2026-01-31T08:04:00Z")
        assert [r.part_id for r in window] == ["P002", "P003"]
        # naive datetimes are UTC; queries combine with AND
        assert store.count(verdict="FAIL", since=datetime(2026, 1, 31, 8, 2)) == 2
        assert [r.part_id for r in store.query(limit=2)] == ["P000", "P001"]
        # pages of the history, newest first (the station's Results page)
        newest = [r.part_id for r in store.query(newest_first=True)]
        assert newest == [f"P{k:03d}" for k in range(5, -1, -1)]
        assert [r.part_id for r in store.query(newest_first=True, limit=2, offset=2)] == [
            "P003",
            "P002",
        ]
        assert [r.part_id for r in store.query(offset=4)] == ["P004", "P005"]
        assert [r.part_id for r in store.query(verdict="FAIL", limit=5, offset=1)] == [
            "P003",
            "P005",
        ]
        assert store.query(part_id="P004")[0].verdict == "PASS"
        # time orders rows, not insertion: an older time inserted last comes first
        early = store.add(good, part_id="early", time=T0 - timedelta(hours=1))
        assert store.query(limit=1)[0].id == early and early > max(ids)
        store.check()
        with pytest.raises(InputError, match="no inspection with id"):
            store.get(999_999)
        with pytest.raises(InputError, match="whole number"):
            store.get("x")
        with pytest.raises(InputError, match="'PASS' or 'FAIL'"):
            store.query(verdict="maybe")
        with pytest.raises(InputError, match="ISO 8601"):
            store.query(since="yesterday")
        with pytest.raises(InputError, match="limit"):
            store.query(limit=-1)
        with pytest.raises(InputError, match="offset"):
            store.query(offset=-3)
    with pytest.raises(InputError, match="closed"):
        store.count()


def test_reinspections_are_marked(store_url, results):
    """The same input under the same recipe version is a re-inspection of its first row
    (issue 16); another recipe version or another input is a first inspection."""
    _recipe, good, bad = results
    a, b = "sha256:" + "a" * 64, "sha256:" + "b" * 64
    with open_store(store_url) as store:
        first = store.add(good, part_id="A", source_digest=a)
        other = store.add(bad, part_id="B", source_digest=b)
        plain = store.add(good, part_id="A")  # no digest: never a re-inspection
        # two re-inspections in one transaction see the first row and each other's input
        again = store.add_many([(good, {"source_digest": a}), (bad, {"source_digest": b})])
        renamed = store.add(good, part_id="A-copy", source_digest=a)
        rejudged = store.rejudge(parse_recipe(RECIPE.replace("pyramid-20", "v2")), record=True)
        with pytest.raises(InputError, match="source_digest"):
            store.add(good, source_digest="abc")
    with open_store(store_url, readonly=True) as store:
        repeat_of = {r.id: r.repeat_of for r in store.query()}
        assert [repeat_of[i] for i in (first, other, plain, *again, renamed)] == [
            None, None, None, first, other, first,
        ]  # fmt: skip
        new_rows = [r for r in store.query() if r.recipe_name == "v2"]
        assert len(new_rows) == len(rejudged) == 6
        # under the new recipe version: the first rejudged row of each input is a first one
        assert [r.repeat_of is None for r in new_rows] == [True, True, True, False, False, False]
        assert [r.id for r in store.query(source_digest=a)] == [first, again[0], renamed] + [
            r.id for r in new_rows if r.source_digest == a
        ]
        assert store.count(source_digest=b, recipe_hash=bad.recipe_hash) == 2
        assert store.get(renamed).to_dict()["repeat_of"] == first


@pytest.mark.parametrize("version", [1, 2])
def test_older_store_is_migrated(tmp_path, results, version):
    """A store written before re-inspections were recorded (schema 1: lumiform 0.1;
    schema 2: with the station's fields): read as it is, migrated on the first write."""
    _recipe, good, _bad = results
    db = tmp_path / "old.db"
    conn = sqlite3.connect(db, isolation_level=None)
    conn.executescript(store_mod._SCHEMA)  # schema 1: the table as lumiform 0.1 made it
    if version == 2:  # what the station's schema 2 added
        later = store_mod.migration_statements(2)
        for statement in store_mod.migration_statements(1):
            if statement not in later:
                conn.execute(statement)
        conn.execute("PRAGMA user_version = 2")
    row = store_mod._row(good, {"part_id": "old"})[:8]
    conn.execute(
        "INSERT INTO inspections (time, part_id, recipe_name, recipe_hash, verdict, result, "
        "scan_path, report_path) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        row,
    )
    conn.close()
    with open_store(db, readonly=True) as store:  # read-only: not migrated, read as it is
        (old,) = store.query()
        assert (old.part_id, old.source_digest, old.repeat_of, old.serial) == ("old", *[None] * 3)
        assert store.query(source_digest="sha256:" + "a" * 64) == []
        assert store.get(old.id).to_dict()["repeat_of"] is None
    assert sqlite3.connect(db).execute("PRAGMA user_version").fetchone()[0] == version
    with open_store(db) as store:  # opened for writing: migrated in one transaction
        new = store.add(good, part_id="new", source_digest="sha256:" + "a" * 64)
        assert [r.part_id for r in store.query()] == ["old", "new"]
        assert store.get(new).source_digest == "sha256:" + "a" * 64
    version = sqlite3.connect(db).execute("PRAGMA user_version").fetchone()[0]
    assert version == store_mod.SCHEMA_VERSION


def test_exception_during_insert_leaves_no_row(store_url, results, monkeypatch):
    _recipe, good, bad = results
    store = open_store(store_url)
    _fill(store, good, bad, n=2)

    def producer():
        yield good
        yield bad
        raise RuntimeError("camera fell off")

    with pytest.raises(RuntimeError, match="camera fell off"):
        store.add_many(producer())
    assert store.count() == 2

    # an exception inside the insert of the second row: serialising its JSON fails
    calls = {"n": 0}
    real = store_mod.result_json

    def flaky(result):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError("disk went away")
        return real(result)

    monkeypatch.setattr(store_mod, "result_json", flaky)
    with pytest.raises(OSError, match="disk went away"):
        store.add_many([good, bad, good])
    monkeypatch.undo()
    assert calls["n"] == 2 and store.count() == 2
    # a constraint violation in the database itself: rolled back and reported as InputError
    broken = type(good)(**{**good.__dict__, "verdict": "MAYBE"})
    with pytest.raises(InputError, match=r"cannot write.*nothing of this write was stored"):
        store.add_many([good, broken])
    assert store.count() == 2
    with pytest.raises(InputError, match="only InspectionResult"):
        store.add_many([good, "not a result"])
    with pytest.raises(InputError, match="unknown field"):
        store.add_many([(good, {"shift_lead": "me"})])
    assert store.count() == 2
    store.add(good, part_id="after")  # the store keeps working
    store.close()
    with open_store(store_url) as again:
        again.check()
        assert again.count() == 3 and again.query()[-1].part_id == "after"


_WRITER = """
import os, sys
from lumiform.store.files import read_result
from lumiform.store import open_store
result = read_result(sys.argv[1])
store = open_store(sys.argv[2])
first = store.add(result, part_id="committed")
print(first, flush=True)

def rows():
    for k in range(50):
        yield result, {"part_id": f"lost-{k}"}
    os._exit(17)  # the process dies inside the transaction: 50 rows written, no commit

store.add_many(rows())
"""


def test_crash_mid_transaction_loses_only_the_uncommitted(store_url, tmp_path, results):
    _recipe, good, _bad = results
    from lumiform.store.files import write_result

    result_file = tmp_path / "good.json"
    write_result(result_file, good)
    proc = subprocess.run(
        [sys.executable, "-c", _WRITER, str(result_file), store_url],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 17, proc.stderr
    first = int(proc.stdout.split()[0])
    sqlite = not store_url.startswith("postgresql")
    if sqlite:  # the 50 rows reached the file: a hot journal was left behind
        assert Path(store_url + "-journal").exists()
    else:  # the server saw the 50 inserts (their ids were taken), then the client vanished
        deadline = time.monotonic() + 10
        while _sql(store_url, _OPEN_TRANSACTIONS)[0][0] and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _sql(store_url, _OPEN_TRANSACTIONS)[0][0] == 0  # rolled back, lock released
    with open_store(store_url) as store:
        store.check()
        assert [r.part_id for r in store.query()] == ["committed"]
        assert store.count(part_id="lost-0") == 0
        nxt = store.add(good, part_id="next")
        assert store.count() == 2
    if sqlite:
        assert not Path(store_url + "-journal").exists()
    else:
        assert nxt > first + 50  # the ids of the lost rows are not reused


_OPEN_TRANSACTIONS = (
    "SELECT count(*) FROM pg_stat_activity WHERE application_name = 'lumiform' "
    "AND state LIKE 'idle in transaction%'"
)


def test_rejudge_stored_results(store_url, results):
    recipe, good, bad = results
    with open_store(store_url) as store:
        _fill(store, good, bad)
        lenient = parse_recipe(RECIPE.replace("min_area_mm2 = 1.0", "min_area_mm2 = 50.0"))
        pairs = store.rejudge(lenient, verdict="FAIL")
        assert len(pairs) == 3 and all(new.verdict == "PASS" for _row, new in pairs)
        assert store.count() == 6  # not recorded unless asked
        pairs = store.rejudge(lenient, record=True)
        assert store.count() == 12 and store.count(recipe_hash=lenient.content_hash) == 6
        new_rows = store.query(recipe_hash=lenient.content_hash)
        assert {r.verdict for r in new_rows} == {"PASS"}
        assert new_rows[0].result.meta["rejudged_from"] == recipe.content_hash
        assert sorted(r.part_id for r in new_rows) == [f"P{k:03d}" for k in range(6)]
        finer = parse_recipe(RECIPE.replace("threshold_mm = 0.05", "threshold_mm = 0.02"))
        with pytest.raises(InputError, match="did not search"):
            store.rejudge(finer, record=True, recipe_hash=recipe.content_hash)
        assert store.count() == 12


def test_readonly_store(store_url, results):
    _recipe, good, _bad = results
    with pytest.raises(InputError, match=r"read-only|no results store"):
        open_store(store_url, readonly=True)  # nothing there yet: not created read-only
    with open_store(store_url) as store:
        store.add(good)
    with open_store(store_url, readonly=True) as ro:
        assert ro.readonly and ro.count() == 1
        with pytest.raises(InputError, match="read-only"):
            ro.add(good)
        ro.check()
    with open_store(store_url) as store:
        assert store.count() == 1


def test_newer_schema_is_refused(store_url, results):
    with open_store(store_url) as store:
        store.add(results[1])
    if store_url.startswith("postgresql"):
        _sql(store_url, "UPDATE lumiform_store SET schema_version = 99")
    else:
        with sqlite3.connect(store_url) as conn:
            conn.execute("PRAGMA user_version = 99")
        conn.close()
    with pytest.raises(InputError, match=r"schema 99 is newer.*update lumiform"):
        open_store(store_url)


# ---------------------------------------------------------------------- SQLite only


def test_result_store_name_and_open_store_urls(tmp_path, results, monkeypatch):
    _recipe, good, _bad = results
    assert ResultStore is SQLiteStore  # the first name still works
    monkeypatch.chdir(tmp_path)
    with open_store("sqlite:///rel.db") as store:
        store.add(good)
        assert type(store) is SQLiteStore and store.location == "rel.db"
    with open_store(f"sqlite:///{tmp_path}/abs.db") as store:  # four slashes: absolute
        assert store.location == f"{tmp_path}/abs.db"
    assert (tmp_path / "rel.db").is_file() and (tmp_path / "abs.db").is_file()
    with open_store(Path("rel.db"), readonly=True) as store:
        assert store.count() == 1
    with open_store("sqlite://") as store:
        assert store.location == ":memory:"
    with pytest.raises(InputError, match="unknown store URL scheme 'mysql'"):
        open_store("mysql://x@y/z")
    with pytest.raises(InputError, match="three or four slashes"):
        open_store("sqlite://host/x.db")
    monkeypatch.setitem(sys.modules, "psycopg", None)  # psycopg not installed
    with pytest.raises(InputError, match=r"lumiform\[postgres\]"):
        open_store("postgresql://u@localhost/db")
    monkeypatch.setenv("LUMIFORM_STORE", "station3.db")
    assert lumiform.store.default_store() == "station3.db"
    monkeypatch.delenv("LUMIFORM_STORE")
    assert lumiform.store.default_store() == "lumiform-results.db"


def test_sqlite_full_disk_leaves_nothing(tmp_path, results):
    _recipe, good, bad = results
    path = tmp_path / "results.db"
    store = ResultStore(path)
    _fill(store, good, bad, n=2)
    # a full disk, simulated by capping the database's pages: nothing of the call is stored
    conn = store._conn
    assert conn is not None
    pages = conn.execute("PRAGMA page_count").fetchone()[0]
    conn.execute(f"PRAGMA max_page_count = {pages + 2}")
    with pytest.raises(InputError, match="disk is full"):
        store.add_many([good] * 40)
    assert store.count() == 2
    conn.execute("PRAGMA max_page_count = 1073741823")
    store.add(good, part_id="after")
    store.close()
    with ResultStore(path) as again:
        again.check()
        assert again.count() == 3


def test_corrupt_foreign_and_unwritable_files(tmp_path, results):
    _recipe, good, bad = results
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not a database at all " * 200)
    with pytest.raises(InputError, match="damaged or not an SQLite database"):
        ResultStore(junk)
    other = tmp_path / "other.db"
    with sqlite3.connect(other) as conn:
        conn.execute("CREATE TABLE t (x)")
    conn.close()
    with pytest.raises(InputError, match="not a lumiform results store"):
        ResultStore(other)

    # a real store with its data pages overwritten: open works, reading reports damage
    hurt = tmp_path / "hurt.db"
    with ResultStore(hurt) as store:
        for _ in range(20):
            store.add(bad)
    data = bytearray(hurt.read_bytes())
    page = 4096
    assert len(data) > 4 * page
    data[page : len(data)] = os.urandom(len(data) - page)
    hurt.write_bytes(bytes(data))
    with pytest.raises(InputError, match="damaged"):
        with ResultStore(hurt) as store:
            store.check()
            store.query()

    with pytest.raises(InputError, match="does not exist"):
        ResultStore(tmp_path / "no" / "such" / "folder.db")
    a_file = tmp_path / "plain.txt"
    a_file.write_text("x")
    with pytest.raises(InputError):
        ResultStore(a_file / "results.db")  # a "folder" that is a file
    with pytest.raises(InputError, match="is a folder"):
        ResultStore(tmp_path)
    with pytest.raises(InputError, match="read-only"):
        ResultStore(tmp_path / "missing.db", readonly=True)

    path = tmp_path / "results.db"
    with ResultStore(path) as store:
        store.add(good)
    if os.geteuid() != 0:  # root writes anyway; the permission bits only bind others
        os.chmod(path, 0o444)
        try:
            with ResultStore(path) as store, pytest.raises(InputError, match="read-only"):
                store.add(good)
        finally:
            os.chmod(path, 0o644)


# ---------------------------------------------------------------------- PostgreSQL only


def test_postgres_connection_errors_name_the_fix(postgres_server, pg_url):
    import psycopg

    params = psycopg.conninfo.conninfo_to_dict(postgres_server)
    host, port, password = params["host"], params["port"], params["password"]
    wrong = pg_url.replace(f":{password}@", ":not-the-password@")
    with pytest.raises(InputError, match="authentication failed for user 'lumiform'") as err:
        open_store(wrong)
    assert "not-the-password" not in str(err.value) and password not in str(err.value)
    with pytest.raises(InputError, match="cannot reach the PostgreSQL server"):
        open_store(f"postgresql://lumiform:{password}@{host}:{_free_port()}/postgres")
    with pytest.raises(InputError, match=r"database 'nosuch' does not exist; create it"):
        open_store(f"postgresql://lumiform:{password}@{host}:{port}/nosuch")
    with pytest.raises(InputError, match="not a valid PostgreSQL URL"):
        open_store("postgresql://lumiform@host:notaport:x/db?=bad")
    with open_store(pg_url) as store:
        assert password not in store.location and repr(store).startswith("PostgresStore(")


def test_postgres_foreign_table_read_only_server_and_full_disk(pg_url, results):
    _recipe, good, bad = results
    _sql(pg_url, "CREATE TABLE inspections (x int)")
    with pytest.raises(InputError, match="not a lumiform results store"):
        open_store(pg_url)
    _sql(pg_url, "DROP TABLE inspections")
    with open_store(pg_url) as store:
        _fill(store, good, bad, n=2)
    # a server (or session) that is read-only, e.g. a standby: the write fails, nothing stored
    ro_url = pg_url.replace("options=-c", "options=-cdefault_transaction_read_only%3Don%20-c")
    with open_store(ro_url) as store, pytest.raises(InputError, match="read-only"):
        store.add(good)
    # the server's disk fills during the third insert: the server raises disk_full (53100)
    _sql(
        pg_url,
        "CREATE FUNCTION fill_up() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
        "IF (SELECT count(*) FROM inspections) >= 4 THEN RAISE EXCEPTION "
        "'could not extend file: No space left on device' USING ERRCODE = 'disk_full'; "
        "END IF; RETURN NEW; END $$",
    )
    _sql(
        pg_url,
        "CREATE TRIGGER full_disk BEFORE INSERT ON inspections "
        "FOR EACH ROW EXECUTE FUNCTION fill_up()",
    )
    with open_store(pg_url) as store:
        with pytest.raises(InputError, match=r"out of disk.*nothing of this write was stored"):
            store.add_many([good, bad, good])
        assert store.count() == 2
        _sql(pg_url, "DROP TRIGGER full_disk ON inspections")
        store.add(good)
        assert store.count() == 3
    _sql(pg_url, "DROP TABLE inspections")
    with pytest.raises(InputError, match="table `inspections` is missing"):
        open_store(pg_url)


def test_postgres_stations_create_once_and_write_together(pg_url, results):
    _recipe, good, bad = results
    errors: list[BaseException] = []
    ids: list[int] = []
    lock = threading.Lock()

    def station(k: int) -> None:
        try:
            with open_store(pg_url) as store:
                got = store.add_many(
                    [(good if k % 2 else bad, {"part_id": f"S{k}-{j}"}) for j in range(5)]
                )
            with lock:
                ids.extend(got)
        except BaseException as err:  # reported below
            errors.append(err)

    threads = [threading.Thread(target=station, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors
    assert len(set(ids)) == 20
    assert _sql(pg_url, "SELECT count(*) FROM lumiform_store")[0][0] == 1
    with open_store(pg_url) as store:
        assert store.count() == 20 and store.count(verdict="FAIL") == 10


def test_postgres_lost_connection_and_results_commands(pg_url, results, tmp_path, capsys):
    import psycopg

    from lumiform.cli import main

    _recipe, good, bad = results
    store = open_store(pg_url)
    _fill(store, good, bad, n=4)
    pid = store._conn.info.backend_pid
    with psycopg.connect(pg_url, autocommit=True) as admin:  # the DBA ends the session
        admin.execute("SELECT pg_terminate_backend(%s)", [pid])
    with pytest.raises(InputError, match=r"connection to the server was lost.*reopen"):
        store.count()
    with pytest.raises(InputError, match=r"connection to the server was lost.*results list"):
        store.add(good)
    store.close()
    # the command line on the server store
    assert main(["results", "list", "--store", pg_url, "--json"]) == 0
    parts = [r["part_id"] for r in json.loads(capsys.readouterr().out)]
    assert parts == [f"P{k:03d}" for k in range(4)]
    assert main(["results", "summary", "--store", pg_url, "--json"]) == 0
    (group,) = json.loads(capsys.readouterr().out)
    assert (group["n"], group["n_pass"]) == (4, 2)
    target = tmp_path / "pg.csv"
    assert main(["results", "export", "--csv", str(target), "--store", pg_url]) == 0
    assert len(target.read_text().splitlines()) == 5
