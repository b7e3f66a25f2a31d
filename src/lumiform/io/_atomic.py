"""Atomic writes: a file or folder appears complete, or not at all.

Every writer in :mod:`lumiform.io` goes through these helpers. Data is written
to a temporary sibling in the same directory (so the final rename never crosses
a file system), flushed and ``fsync``-ed, then renamed into place with
:func:`os.replace` / :func:`os.rename`, and the directory is ``fsync``-ed so the
rename itself survives a power cut. A crash at any point leaves either the old
content or the new one, plus at worst a temporary leftover.

Temporary names start with a dot and contain ``.tmp``
(``.scan_01.a1b2c3d4-4711-3f9a1c2e.tmp``: the name, the host, the writing
process, a random tag), so people and :func:`is_temporary_name` can tell them
from real output. A process killed while writing leaves its temporary behind;
the next successful write into the same folder removes every temporary whose
process (on this host) no longer runs (:func:`remove_stale_temporaries`), and
never one a live process is still writing.

:func:`replace_together` puts several files and folders in place as one unit
(a report page and its figures folder): the *anchor* — the file whose presence
means "complete" — is moved aside first and renamed in last, so a kill in
between leaves no page at all rather than an old page beside new figures.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import secrets
import shutil
import socket
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import BinaryIO

from lumiform.errors import InputError

__all__ = [
    "atomic_file",
    "atomic_folder",
    "atomic_write_bytes",
    "check_new_path",
    "check_output_file",
    "check_output_folder",
    "is_temporary_name",
    "new_temporary",
    "remove_stale_temporaries",
    "replace_together",
    "temporary_leftovers",
]

_TMP_SUFFIX = ".tmp"
_HOST = hashlib.sha1(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:8]
# .<name>.<host>-<pid>-<random>[.<kind>].tmp, as _temp_sibling writes them
_OWNED = re.compile(r"^\..+\.([0-9a-f]{8})-([0-9]+)-[0-9a-f]{8}(?:\.[a-z]+)?\.tmp$")


def is_temporary_name(name: str) -> bool:
    """Tell whether a file or folder name is one of our temporary names.

    Parameters
    ----------
    name : str
        A bare file or folder name (no directory).

    Returns
    -------
    bool
        True for names that start with a dot and contain ``.tmp``.

    Examples
    --------
    >>> is_temporary_name(".scan_01.3f9a1c.tmp"), is_temporary_name("scan_01")
    (True, False)
    """
    return name.startswith(".") and _TMP_SUFFIX in name


def temporary_leftovers(path: str | os.PathLike[str]) -> list[Path]:
    """List temporary siblings left for `path` by interrupted writes.

    Parameters
    ----------
    path : str or os.PathLike
        The final file or folder that was being written.

    Returns
    -------
    list of pathlib.Path
        Sorted temporary names in the same directory that belong to `path`
        (``.<name>.<random>.tmp`` and ``.<name>.<random>.old.tmp``).
    """
    target = Path(path)
    parent = target.parent
    prefix = f".{target.name}."
    try:
        names = os.listdir(parent)
    except OSError:
        return []
    return sorted(parent / n for n in names if n.startswith(prefix) and is_temporary_name(n))


def _temp_sibling(target: Path, kind: str = "") -> Path:
    """A fresh temporary name next to `target`: ``.<name>.<host>-<pid>-<random>[.kind].tmp``."""
    tag = f".{kind}" if kind else ""
    owner = f"{_HOST}-{os.getpid()}-{secrets.token_hex(4)}"
    return target.parent / f".{target.name}.{owner}{tag}{_TMP_SUFFIX}"


def _process_runs(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # another user's process, or the question cannot be asked: keep
    return True


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporaries in `folder` left by killed lumiform writers on this host.

    A temporary is stale when the process named in it (see the module
    documentation) no longer runs on this host. Temporaries of live processes,
    of other hosts (a shared folder) and of this process are kept, as are names
    not written by :mod:`lumiform.io._atomic`.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder to clean (not searched recursively).

    Returns
    -------
    list of pathlib.Path
        What was removed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     dead = pathlib.Path(d) / f".r.html.{_HOST}-999999999-0123abcd.tmp"
    ...     _ = dead.write_text("half a page")
    ...     [p.name == dead.name for p in remove_stale_temporaries(d)]
    [True]
    """
    root = Path(folder)
    removed: list[Path] = []
    try:
        names = os.listdir(root)
    except OSError:
        return removed
    for name in names:
        owned = _OWNED.match(name)
        if owned is None or owned.group(1) != _HOST:
            continue
        pid = int(owned.group(2))
        if pid == os.getpid() or _process_runs(pid):
            continue
        path = root / name
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
        except OSError:
            continue  # gone already, or not ours to remove: leave it
        removed.append(path)
    return sorted(removed)


_CLEANED: set[str] = set()


def _clean_once(folder: Path) -> None:
    """Remove stale temporaries of `folder` the first time this process writes there."""
    key = os.path.abspath(folder)
    if key not in _CLEANED:
        _CLEANED.add(key)
        remove_stale_temporaries(folder)


def _fsync_dir(folder: Path) -> None:
    """Flush a directory entry to disk (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # Windows, or a file system without directory handles
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on directories; the rename still happened
    finally:
        os.close(fd)


def _write_error(target: Path, err: OSError) -> InputError:
    reason = err.strerror or str(err)
    return InputError(
        f"cannot write {target}: {reason}. Check that the folder exists and is writable "
        "and that the disk has free space, or choose another path."
    )


def _prepare_parent(target: Path) -> None:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _write_error(target, err) from err
    if target.is_dir():
        raise InputError(
            f"cannot write {target}: a folder of that name exists. "
            "Choose a file name, or remove the folder."
        )


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open a binary file that replaces `path` only when the block succeeds.

    The file is written under a temporary name in the same directory; on a
    clean exit it is flushed, ``fsync``-ed and renamed onto `path` (replacing
    an existing file). If the block raises, the temporary file is removed, the
    old `path` is untouched and the exception propagates.

    Parameters
    ----------
    path : str or os.PathLike
        Final file. Missing parent folders are created.

    Yields
    ------
    BinaryIO
        The open temporary file.

    Raises
    ------
    InputError
        If the file cannot be created, written or renamed (permissions, full
        disk, a folder in the way).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     target = pathlib.Path(d) / "notes.txt"
    ...     with atomic_file(target) as f:
    ...         _ = f.write(b"hello")
    ...     target.read_bytes()
    b'hello'
    """
    target = Path(path)
    _prepare_parent(target)
    tmp = _temp_sibling(target)
    try:
        fh = open(tmp, "xb")  # closed below, before the rename
    except OSError as err:
        raise _write_error(target, err) from err
    try:
        try:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        finally:
            fh.close()
        os.replace(tmp, target)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise _write_error(target, err) from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)
    _clean_once(target.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write `data` to `path` atomically (see :func:`atomic_file`).

    Parameters
    ----------
    path : str or os.PathLike
        Final file; replaced if it exists.
    data : bytes
        The complete content.

    Raises
    ------
    InputError
        If the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     atomic_write_bytes(pathlib.Path(d) / "a.bin", b"abc")
    ...     (pathlib.Path(d) / "a.bin").read_bytes()
    b'abc'
    """
    with atomic_file(path) as fh:
        fh.write(bytes(data))


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(folder: Path) -> None:
    """``fsync`` every file and directory below `folder` (deepest first)."""
    for root, _dirs, files in os.walk(folder, topdown=False):
        for name in files:
            fd = os.open(os.path.join(root, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        _fsync_dir(Path(root))


def _exists_error(target: Path) -> InputError:
    return InputError(
        f"{target} already exists: replace it with --overwrite, or choose another path."
    )


def _writable_parent(target: Path, option: str) -> None:
    """The nearest existing ancestor of `target` must be a folder this process can write."""
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(
            f"cannot write {target}{option}: {parent} is a file, not a folder. Choose another "
            "path."
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(
            f"cannot write {target}{option}: the folder {parent} is not writable. Choose another "
            "path or fix its permissions."
        )


def check_output_folder(
    path: str | os.PathLike[str], /, *, overwrite: bool = False, option: str = ""
) -> Path:
    """Check, before any long work, that :func:`atomic_folder` will be able to write `path`.

    Parameters
    ----------
    path : str or os.PathLike
        The output folder.
    overwrite : bool, keyword-only
        Whether an existing folder may be replaced.
    option : str, keyword-only
        The command-line option that named it (``"--out"``), for the message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        `path` exists (and `overwrite` is False) or is a file, or its folder
        cannot be written.
    """
    target = Path(path)
    named = f" (given by {option})" if option else ""
    if is_temporary_name(target.name):
        raise InputError(
            f"cannot write {target}{named}: names that start with '.' and contain '.tmp' are "
            "reserved for temporary folders. Choose another name."
        )
    if target.exists() and not target.is_dir():
        raise InputError(
            f"{target}{named} exists and is a file, not a folder; remove it or choose another "
            "path."
        )
    if target.exists() and not overwrite:
        raise _exists_error(target)
    _writable_parent(target, named)
    return target


def check_output_file(path: str | os.PathLike[str], /, *, option: str = "") -> Path:
    """Check, before any long work, that :func:`atomic_file` will be able to write `path`.

    Raises
    ------
    InputError
        `path` is a folder, or its folder cannot be written.
    """
    target = Path(path)
    named = f" (given by {option})" if option else ""
    if target.is_dir():
        raise InputError(
            f"cannot write {target}{named}: a folder of that name exists. Choose a file name, "
            "or remove the folder."
        )
    _writable_parent(target, named)
    return target


def check_new_path(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Refuse an output path that exists unless `overwrite` (before any work is done).

    The writers refuse it too (:func:`atomic_folder`, :func:`atomic_file`);
    this check lets a long job (a simulation, a capture) fail at once instead
    of at its end.

    Raises
    ------
    InputError
        `path` exists and `overwrite` is False.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     check_new_path(Path(d) / "new").name
    'new'
    """
    target = Path(path)
    if not overwrite and (target.exists() or target.is_symlink()):
        raise _exists_error(target)
    return target


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Build a folder under a temporary name and rename it onto `path` at the end.

    On a clean exit every file inside is ``fsync``-ed and the folder is renamed
    into place. With ``overwrite=True`` an existing `path` is first renamed
    aside (``.<name>.<random>.old.tmp``), the new folder renamed in, and only
    then the old one deleted, so at every moment one complete version exists
    under `path` or its aside name. If the block raises, the temporary folder is
    deleted, `path` is untouched and the exception propagates.

    Parameters
    ----------
    path : str or os.PathLike
        Final folder. Missing parent folders are created.
    overwrite : bool, keyword-only
        Replace an existing `path`. Without it an existing `path` is an error,
        checked before anything is written and again before the rename.

    Yields
    ------
    pathlib.Path
        The temporary folder to fill.

    Raises
    ------
    InputError
        If `path` exists and `overwrite` is False, if it exists and is not a
        folder, or if the folder cannot be created or renamed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     target = pathlib.Path(d) / "scan"
    ...     with atomic_folder(target) as tmp:
    ...         _ = (tmp / "a.txt").write_text("x")
    ...     sorted(p.name for p in target.iterdir())
    ['a.txt']
    """
    target = Path(path)
    if target.exists() and not overwrite:
        raise _exists_error(target)
    if target.exists() and not target.is_dir():
        raise InputError(
            f"{target} exists and is not a folder; it cannot be replaced by a scan folder. "
            "Remove it or choose another path."
        )
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = _temp_sibling(target)
        tmp.mkdir()
    except OSError as err:
        raise _write_error(target, err) from err
    aside: Path | None = None
    try:
        yield tmp
        _fsync_tree(tmp)
        if target.exists():
            if not overwrite:  # appeared while we were writing
                raise _exists_error(target)
            aside = _temp_sibling(target, "old")
            os.rename(target, aside)
        os.rename(tmp, target)
    except OSError as err:
        _restore(target, aside)
        shutil.rmtree(tmp, ignore_errors=True)
        raise _write_error(target, err) from err
    except BaseException:
        _restore(target, aside)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_dir(target.parent)
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    _clean_once(target.parent)


def _restore(target: Path, aside: Path | None) -> None:
    """Put the old folder back if it was moved aside and the new one is not in place."""
    if aside is not None and aside.exists() and not target.exists():
        with contextlib.suppress(OSError):
            os.rename(aside, target)


def new_temporary(path: str | os.PathLike[str], /, *, folder: bool = False) -> Path:
    """Create an empty temporary file (or folder) next to `path`, for :func:`replace_together`.

    Raises
    ------
    InputError
        The parent folder cannot be created or written.
    """
    target = Path(path)
    if folder:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise _write_error(target, err) from err
    else:
        _prepare_parent(target)
    tmp = _temp_sibling(target)
    try:
        if folder:
            tmp.mkdir()
        else:
            tmp.touch(exist_ok=False)
    except OSError as err:
        raise _write_error(target, err) from err
    return tmp


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def replace_together(pairs: Sequence[tuple[Path, Path]], /) -> None:
    """Rename complete temporaries onto their targets as one unit; the first is the anchor.

    Parameters
    ----------
    pairs : sequence of (temporary, target)
        Complete temporaries made next to their targets by :func:`new_temporary`
        (same folder, so renames do not cross file systems); they are
        ``fsync``-ed here before anything is renamed. The first
        target is the *anchor*: the one whose presence says the unit is
        complete (a report page).

    Notes
    -----
    The old anchor is moved aside first, then each other target is replaced
    (old one aside, new one in), then the new anchor is renamed in, then the
    old versions are deleted. A kill at any point leaves either the old unit
    complete, or no anchor at all (so nothing that looks complete and is
    not), or the new unit complete; the asides left by a kill are stale
    temporaries that the next successful write removes. An error (not a kill)
    puts the old versions back.

    Raises
    ------
    InputError
        A rename failed (the old unit is restored as far as it can be).
    """
    asides: list[tuple[Path, Path]] = []
    placed: list[Path] = []

    def move_aside(target: Path) -> None:
        if target.exists() or target.is_symlink():
            aside = _temp_sibling(target, "old")
            os.rename(target, aside)
            asides.append((aside, target))

    anchor_tmp, anchor = pairs[0]
    try:
        for tmp, _target in pairs:
            if tmp.is_dir():
                _fsync_tree(tmp)
            else:
                _fsync_file(tmp)
        move_aside(anchor)  # first: from here until the end there is no page that misleads
        for tmp, target in pairs[1:]:
            move_aside(target)
            os.rename(tmp, target)
            placed.append(target)
        os.rename(anchor_tmp, anchor)
    except OSError as err:
        for target in placed:
            _remove(target)
        for aside, target in reversed(asides):
            with contextlib.suppress(OSError):
                os.rename(aside, target)
        for tmp, _target in pairs:
            _remove(tmp)
        raise _write_error(anchor, err) from err
    for folder in {target.parent for _tmp, target in pairs}:
        _fsync_dir(folder)
    for aside, _target in asides:
        _remove(aside)
    for folder in {target.parent for _tmp, target in pairs}:
        _clean_once(folder)
