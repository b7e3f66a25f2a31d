"""Atomic writes: a file or folder appears complete, or not at all.

Every writer in :mod:`lumiform.io` goes through these helpers. Data is written
to a temporary sibling in the same directory (so the final rename never crosses
a file system), flushed and ``fsync``-ed, then renamed into place with
:func:`os.replace` / :func:`os.rename`, and the directory is ``fsync``-ed so the
rename itself survives a power cut. A crash at any point leaves either the old
content or the new one, plus at worst a temporary leftover.

Temporary names start with a dot and contain ``.tmp`` (``.scan_01.3f9a1c.tmp``),
so people and :func:`is_temporary_name` can tell them from real output.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from lumiform.errors import InputError

__all__ = [
    "atomic_file",
    "atomic_folder",
    "atomic_write_bytes",
    "check_new_path",
    "is_temporary_name",
    "temporary_leftovers",
]

_TMP_SUFFIX = ".tmp"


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
    """Return a fresh temporary name next to `target`: ``.<name>.<random>[.kind].tmp``."""
    tag = f".{kind}" if kind else ""
    return target.parent / f".{target.name}.{secrets.token_hex(4)}{tag}{_TMP_SUFFIX}"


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


def _restore(target: Path, aside: Path | None) -> None:
    """Put the old folder back if it was moved aside and the new one is not in place."""
    if aside is not None and aside.exists() and not target.exists():
        with contextlib.suppress(OSError):
            os.rename(aside, target)
