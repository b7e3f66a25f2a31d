"""Kill tests: ``kill -9`` at scripted points leaves nothing that looks complete and is not.

Each test runs the writer in a child process with a hook that sends the child
SIGKILL at a chosen moment (the n-th rename of a report, the k-th row of a
store transaction, right after the first item a batch records), then checks
what is on disk from the outside, and that the next run recovers. POSIX only
(signals, /proc for the orphan search).
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from lumiform import io as lio
from lumiform.cli import main
from lumiform.io._atomic import temporary_leftovers
from lumiform.report.write import figures_folder
from lumiform.store import open_store

pytestmark = pytest.mark.skipif(
    sys.platform != "linux", reason="SIGKILL and /proc are needed for the kill tests"
)

SRC = str(Path(__file__).resolve().parents[1] / "src")

RECIPE = """\
name = "bumps"

[reference]
heightmap = "golden.tiff"
align = false

[[measurement]]
name = "top"
tool = "height"
min = 0.5
max = 2.0

[[defect_rule]]
name = "bumps"
kinds = ["bump", "dent", "crack", "missing"]
threshold_mm = 0.05
max_count = 0
"""

#: A recipe without reference (the report test: its page and height figure only).
PLAIN = 'name = "top"\n[[measurement]]\nname = "top"\ntool = "height"\nmin = 0.5\nmax = 2.0\n'

PX = (0.5, 0.5)


def _flat() -> np.ndarray:
    """A 40 x 40 map: a 1 mm plateau on a flat base."""
    y, x = np.mgrid[0:40, 0:40].astype(float)
    return np.where((abs(x - 20) < 12) & (abs(y - 20) < 12), 1.0, 0.0)


def _bump(k: int) -> np.ndarray:
    """A 0.3 mm bump whose place depends on `k`."""
    y, x = np.mgrid[0:40, 0:40].astype(float)
    return 0.3 * np.exp(-((x - 12 - k) ** 2 + (y - 14) ** 2) / 6.0)


@pytest.fixture
def line(tmp_path) -> Path:
    """Golden map, recipe and eight parts (odd ones with a bump: FAIL) in one folder."""
    from lumiform.types import HeightMap

    folder = tmp_path / "line"
    lio.write_heightmap_tiff(folder / "golden.tiff", HeightMap(_flat(), PX))
    for k in range(8):
        z = _flat() + (_bump(k) if k % 2 else 0.0) + 1e-3 * k  # every part its own scan
        lio.write_heightmap_tiff(folder / f"p{k}.tiff", HeightMap(z, PX))
    (folder / "recipe.toml").write_text(RECIPE)
    return folder


def _child(code: str, *args: str, env: dict[str, str] | None = None, timeout: float = 300):
    """Run `code` in a fresh interpreter (lumiform from this worktree)."""
    full = {**os.environ, "PYTHONPATH": SRC, **(env or {})}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        env=full,
        timeout=timeout,
        check=False,
    )


# ---------------------------------------------------------------------- report page + figures

_REPORT = """
import os, signal, sys
from pathlib import Path
import numpy as np
from lumiform.inspect import inspect_heightmap, parse_recipe
from lumiform.report.write import write_report
from lumiform.types import HeightMap

target, title, kill_at = sys.argv[1], sys.argv[2], int(sys.argv[3])
y, x = np.mgrid[0:40, 0:40].astype(float)
flat = np.where((abs(x - 20) < 12) & (abs(y - 20) < 12), 1.0, 0.0)
k = 0 if title == "old" else 9
bump = 0.3 * np.exp(-((x - 12 - k) ** 2 + (y - 14) ** 2) / 6.0)
recipe = parse_recipe(Path(sys.argv[4]).read_text())
result = inspect_heightmap(HeightMap(flat + bump, (0.5, 0.5)), recipe)
real = os.rename
calls = [0]
def rename(src, dst):
    if calls[0] == kill_at:
        os.kill(os.getpid(), signal.SIGKILL)
    calls[0] += 1
    return real(src, dst)
os.rename = rename
if kill_at == -1:  # die while the figures are being written, before any rename
    real_write = Path.write_bytes
    def write_bytes(self, data):
        if self.suffix == ".png":
            os.kill(os.getpid(), signal.SIGKILL)
        return real_write(self, data)
    Path.write_bytes = write_bytes
write_report(target, result, heightmap=HeightMap(flat + bump, (0.5, 0.5)), title=title)
"""


def _report_state(page: Path) -> tuple[str | None, dict[str, bytes]]:
    """('old' / 'new' / None for no page, the figures folder's files)."""
    title = None
    if page.exists():
        text = page.read_text()
        title = "old" if "<title>old" in text else "new" if "<title>new" in text else "?"
    folder = figures_folder(page)
    files = {p.name: p.read_bytes() for p in sorted(folder.glob("*"))} if folder.is_dir() else {}
    return title, files


@pytest.mark.slow
@pytest.mark.parametrize("kill_at", [-1, 0, 1, 2, 3])
def test_killed_report_replacement_never_leaves_a_mixed_report(tmp_path, kill_at):
    """Old page beside new figures looked complete and was mixed (issue 16); not any more.

    Renames of one replacement: 0 old page aside, 1 old figures aside, 2 new
    figures in, 3 new page in. A kill before 0 (or while the figures are
    drawn to disk) leaves the old report whole; at 1..3 no page at all; the
    next report written there is whole and leaves no temporary behind.
    """
    recipe = tmp_path / "r.toml"
    recipe.write_text(PLAIN)
    page = tmp_path / "reports" / "part.html"
    done = _child(_REPORT, str(page), "new", "99", str(recipe))
    assert done.returncode == 0, done.stderr
    new_state = _report_state(page)
    done = _child(_REPORT, str(page), "old", "99", str(recipe))
    assert done.returncode == 0, done.stderr
    old_state = _report_state(page)
    assert old_state[0] == "old" and old_state[1] and old_state[1] != new_state[1]

    killed = _child(_REPORT, str(page), "new", str(kill_at), str(recipe))
    assert killed.returncode == -signal.SIGKILL
    title, files = _report_state(page)
    if kill_at <= 0:
        assert (title, files) == old_state  # untouched
    else:
        assert title is None  # no page: nothing that looks complete
    assert temporary_leftovers(page) or temporary_leftovers(figures_folder(page))  # the kill's
    again = _child(_REPORT, str(page), "new", "99", str(recipe))
    assert again.returncode == 0, again.stderr
    assert _report_state(page) == new_state
    assert temporary_leftovers(page) == [] and temporary_leftovers(figures_folder(page)) == []


# ---------------------------------------------------------------------- store transaction

_STORE = """
import json, os, signal, sys
from lumiform.inspect import InspectionResult
from lumiform.store import open_store

db, kill_at, spill = sys.argv[1], int(sys.argv[2]), sys.argv[4] == "spill"
result = InspectionResult.from_dict(json.loads(sys.argv[3]))
with open_store(db) as store:
    store.add(result, part_id="committed")
    if spill:  # a one-page cache: the transaction writes into the file before its commit
        store._conn.execute("PRAGMA cache_size = 1")
    def rows():
        for i in range(200):
            if i == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
            yield result, {"part_id": f"in-flight-{i}"}
    store.add_many(rows())
"""


def _result_json() -> str:
    from lumiform.inspect import inspect_heightmap, parse_recipe
    from lumiform.types import HeightMap

    recipe = parse_recipe('name = "t"\n[[measurement]]\nname = "top"\ntool = "height"\nmax = 2\n')
    return json.dumps(inspect_heightmap(HeightMap(_flat(), PX), recipe).to_dict())


def _hot(db: Path) -> bool:
    """A read-only connection cannot read `db` for a journal that must be rolled back."""
    conn = sqlite3.connect(f"{db.as_uri()}?mode=ro", uri=True)
    try:
        conn.execute("SELECT COUNT(*) FROM inspections").fetchone()
    except sqlite3.OperationalError as err:
        return "readonly" in str(err)
    finally:
        conn.close()
    return False


@pytest.mark.parametrize(("kill_at", "spill"), [(1, "no"), (150, "spill")])
def test_killed_store_transaction_leaves_a_store_read_only_commands_can_read(
    tmp_path, kill_at, spill, capsys
):
    """A writer killed mid-transaction left a hot journal that made every `results` command
    fail with a wrong diagnosis (issue 16): read-only commands now roll it back."""
    db = tmp_path / "results.db"
    killed = _child(_STORE, str(db), str(kill_at), _result_json(), spill)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    journal = db.with_name(db.name + "-journal")
    assert journal.exists() and journal.stat().st_size > 0  # the killed write's journal
    assert _hot(db) == (spill == "spill")  # pages written into the file: a hot journal
    assert main(["results", "list", "--store", str(db), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["part_id"] for r in rows] == ["committed"]  # none of the killed transaction
    assert not _hot(db)
    assert main(["results", "summary", "--store", str(db), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["n"] == 1
    with open_store(db) as store:  # and it can be written again
        store.check()
        assert store.count() == 1


# ---------------------------------------------------------------------- batch


def _marked(mark: str) -> list[int]:
    """Pids of live processes whose environment carries `mark`."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            env = Path(f"/proc/{entry}/environ").read_bytes()
            state = Path(f"/proc/{entry}/stat").read_text().split()[2]
        except OSError:
            continue
        if mark.encode() in env and state != "Z":
            found.append(int(entry))
    return found


_BATCH = """
import os, signal, sys
import lumiform.pipeline.batch as batch
from lumiform.cli import main

real = batch._record
def record(*args):
    done = real(*args)
    if done.row_id is not None:  # the first part is recorded: the batch dies here
        os.kill(os.getpid(), signal.SIGKILL)
    return done
batch._record = record
sys.exit(main(sys.argv[1:]))
"""


_RESUME = """
import sys
from lumiform.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_killed_batch_leaves_no_worker_running_and_resumes(line, tmp_path):
    """`inspect-batch` workers outlived a killed parent and kept writing reports, and the
    batch run again recorded the same parts twice (issue 16): neither any more."""
    mark = f"lumiform-kill-test-{uuid.uuid4().hex}"
    db, pages = tmp_path / "b.db", tmp_path / "pages"
    args = ["inspect-batch", str(line), "--recipe", str(line / "recipe.toml")]
    args += ["--store", str(db), "--workers", "2", "--report", str(pages)]
    killed = _child(_BATCH, *args, env={"LUMIFORM_KILL_MARK": mark})
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    deadline = time.monotonic() + 15.0
    while _marked(mark) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _marked(mark) == []  # workers, forkserver and resource tracker all gone
    written = sorted(p.name for p in pages.glob("*.html"))
    time.sleep(2.0)
    assert sorted(p.name for p in pages.glob("*.html")) == written  # nobody writes on
    with open_store(db, readonly=True) as store:
        assert store.count() == 1
        (first,) = store.query()

    # run again: the batch resumes, every part recorded once (issue 16: twice before)
    resumed = _child(_RESUME, *args, "--json")
    assert resumed.returncode == 1, resumed.stderr  # odd parts FAIL
    report = json.loads(resumed.stdout)
    before = [i for i in report["items"] if i["recorded_before"]]
    assert [(i["part_id"], i["row_id"]) for i in before] == [(first.part_id, first.id)]
    with open_store(db, readonly=True) as store:
        rows = store.query()
    assert sorted(r.part_id for r in rows) == [f"p{k}.tiff" for k in range(8)]
    assert all(r.repeat_of is None for r in rows)
    assert {r.part_id: r.verdict for r in rows} == {
        f"p{k}.tiff": "FAIL" if k % 2 else "PASS" for k in range(8)
    }
    assert sorted(p.name for p in pages.glob("*.html")) == [f"p{k}.tiff.html" for k in range(8)]
    assert [p.name for p in pages.iterdir() if ".tmp" in p.name] == []  # the kill's, removed
