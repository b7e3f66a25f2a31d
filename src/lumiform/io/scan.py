"""Scan folders: the captured images plus ``scan.toml`` (DESIGN.md, "Scan folder").

A scan folder holds one PNG per frame (16-bit when the frames are ``uint16``,
8-bit for ``uint8``), named ``<role>_<index>.png`` (``part_00.png``,
``chrome_sphere_03.png``), and ``scan.toml``::

    format = "lumiform-scan"
    format_version = 1
    modality = "photometric_stereo"

    [camera]
    pixel_size_mm = [0.05, 0.05]
    bit_depth = 16

    [[images]]
    file = "part_00.png"
    role = "part"
    index = 0
    sha256 = "9f2c…"
    shape = [480, 640]
    dtype = "uint16"

Every table and key of :attr:`lumiform.types.Scan.meta` is stored at the top
level next to ``format``/``format_version``; ``[[images]]`` lists each file with
its role, its position ``index`` in that role's stack, and the SHA-256, shape and
dtype it was written with, so :func:`read_scan` can tell a complete scan from an
edited or truncated one.

:func:`write_scan` builds the folder under a temporary name and renames it into
place, so a crash never leaves a half scan that looks complete.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

import numpy as np
import tomli_w

from lumiform._checks import check_memory, shape_str
from lumiform.errors import InputError
from lumiform.io._atomic import (
    atomic_folder,
    atomic_write_bytes,
    is_temporary_name,
    temporary_leftovers,
)
from lumiform.io.images import _decode, _read_bytes, write_image
from lumiform.io.scan_model import validate_scan_document
from lumiform.types import Scan

__all__ = ["SCAN_FORMAT", "SCAN_FORMAT_VERSION", "SCAN_TOML", "read_scan", "write_scan"]

SCAN_FORMAT = "lumiform-scan"
"""Value of ``format`` in ``scan.toml``."""

SCAN_FORMAT_VERSION = 1
"""The ``format_version`` this lumiform writes and reads."""

SCAN_TOML = "scan.toml"
"""Name of the description file inside a scan folder."""

_RESERVED = ("format", "format_version", "images")
_ROLE = re.compile(r"^[a-z][a-z0-9_]*$")

# An array that tomli-w wrote one item per line, holding only numbers or booleans.
# tomli-w never writes a raw newline inside a string, so "[" + newline opens an array.
_SCALAR_ITEM = r"[ \t]*(?:[+-]?(?:inf|nan|[0-9][0-9_.eE+-]*)|true|false),\n"
_SCALAR_ARRAY = re.compile(r"\[\n((?:" + _SCALAR_ITEM + r")+)[ \t]*\]")


def _compact_arrays(text: str) -> str:
    """Put arrays of numbers on one line (``shape = [480, 640]``) for people reading."""

    def one_line(match: re.Match[str]) -> str:
        items = [line.strip().rstrip(",") for line in match.group(1).splitlines()]
        return "[" + ", ".join(items) + "]"

    return _SCALAR_ARRAY.sub(one_line, text)


def _plain(value: Any, where: str) -> Any:
    """Convert `value` to TOML-ready plain Python (numpy scalars/arrays included)."""
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise InputError(
                    f"`{where}` has the key {key!r} ({type(key).__name__}); TOML keys must be "
                    "strings. Rename the key."
                )
            out[key] = _plain(item, f"{where}[{key!r}]")
        return out
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), where)
    if isinstance(value, np.generic):
        return _plain(value.item(), where)
    if isinstance(value, list | tuple):
        return [_plain(item, f"{where}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, bool | int | float | str | _dt.date | _dt.time):
        return value  # datetime.datetime is a datetime.date
    if isinstance(value, PurePath):
        return str(value)
    if value is None:
        raise InputError(f"`{where}` is None, which TOML cannot store. Leave the key out instead.")
    raise InputError(
        f"`{where}` is a {type(value).__name__}, which scan.toml cannot store. Use str, int, "
        "float, bool, lists or dicts of them (numpy scalars and arrays are converted)."
    )


def _check_frames(frames: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Validate roles and image stacks before anything is written."""
    checked: dict[str, np.ndarray] = {}
    for role, stack in frames.items():
        if not isinstance(role, str) or not _ROLE.match(role):
            raise InputError(
                f"scan role {role!r} cannot name image files; use lowercase letters, digits "
                "and underscores, starting with a letter (for example 'part', "
                "'chrome_sphere')."
            )
        arr = np.asarray(stack)
        name = f"scan.frames[{role!r}]"
        if arr.dtype not in (np.uint8, np.uint16):
            kind = "float" if arr.dtype.kind == "f" else str(arr.dtype)
            raise InputError(
                f"`{name}` has dtype {arr.dtype}; scan folders store 8- or 16-bit images. "
                f"Quantise the {kind} frames first, for example "
                "`np.round(np.clip(frames, 0, 1) * 65535).astype(np.uint16)` for values in 0..1."
            )
        if not (arr.ndim == 3 or (arr.ndim == 4 and arr.shape[3] == 3)) or 0 in arr.shape:
            raise InputError(
                f"`{name}` must have shape (K, H, W) or (K, H, W, 3) with K >= 1; "
                f"got {shape_str(arr.shape)}."
            )
        checked[role] = arr
    return checked


def write_scan(scan: Scan, folder: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write a scan folder (images + ``scan.toml``) atomically.

    Parameters
    ----------
    scan : lumiform.types.Scan
        Frames must be ``uint8`` or ``uint16`` stacks ``(K, H, W)`` or
        ``(K, H, W, 3)``; meta values str, int, float, bool, dates, or lists and
        dicts of them (numpy scalars and arrays are converted to plain values,
        tuples to lists, paths to strings). Not modified.
    folder : str or os.PathLike
        The scan folder to create. Missing parent folders are created.
    overwrite : bool, keyword-only
        Replace an existing `folder`. The old scan is moved aside, the new one
        renamed in, then the old one deleted, so a complete scan is on disk at
        every moment.

    Returns
    -------
    pathlib.Path
        `folder`.

    Raises
    ------
    InputError
        If a frame is not an integer image (quantise first), a role cannot name
        a file, meta holds something TOML cannot store or uses a reserved key
        (``format``, ``format_version``, ``images``), `folder` exists and
        `overwrite` is False, or writing fails.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import Scan
    >>> frames = {"part": np.zeros((4, 8, 8), dtype=np.uint16)}
    >>> scan = Scan(frames, {"modality": "photometric_stereo"})
    >>> with tempfile.TemporaryDirectory() as d:
    ...     folder = write_scan(scan, pathlib.Path(d) / "scan_01")
    ...     sorted(p.name for p in folder.iterdir())[:3]
    ...     read_scan(folder).images.shape
    ['part_00.png', 'part_01.png', 'part_02.png']
    (4, 8, 8)
    """
    if not isinstance(scan, Scan):
        raise InputError(
            f"`scan` must be a lumiform.types.Scan; got {type(scan).__name__}. "
            "Build one with Scan(frames, meta)."
        )
    target = Path(folder)
    if is_temporary_name(target.name):
        raise InputError(
            f"cannot write a scan to {target}: names that start with '.' and contain '.tmp' "
            "are reserved for temporary folders. Choose another name."
        )
    frames = _check_frames(scan.frames)
    meta = _plain(scan.meta, "scan.meta")
    clash = [key for key in _RESERVED if key in meta]
    if clash:
        raise InputError(
            f"`scan.meta` uses the reserved key(s) {clash}; scan.toml keeps them for the file "
            "format and image list. Rename them."
        )
    with atomic_folder(target, overwrite=overwrite) as tmp:
        entries = []
        for role, stack in frames.items():
            digits = max(2, len(str(stack.shape[0] - 1)))
            for index in range(stack.shape[0]):
                file = f"{role}_{index:0{digits}d}.png"
                write_image(tmp / file, stack[index])
                digest = hashlib.sha256((tmp / file).read_bytes()).hexdigest()
                entries.append(
                    {
                        "file": file,
                        "role": role,
                        "index": index,
                        "sha256": digest,
                        "shape": list(stack.shape[1:]),
                        "dtype": str(stack.dtype),
                    }
                )
        doc = {
            "format": SCAN_FORMAT,
            "format_version": SCAN_FORMAT_VERSION,
            **meta,
            "images": entries,
        }
        text = _compact_arrays(tomli_w.dumps(doc))
        atomic_write_bytes(tmp / SCAN_TOML, text.encode("utf-8"))
    return target


def _bad_toml(toml_path: Path, what: str) -> InputError:
    return InputError(
        f"{toml_path} {what}. Repair the file, or write the scan again (write_scan / "
        "`lumiform` capture commands)."
    )


def _load_toml(folder: Path) -> dict[str, Any]:
    toml_path = folder / SCAN_TOML
    if not toml_path.is_file():
        raise InputError(
            f"{folder} is not a lumiform scan folder: {SCAN_TOML} is missing. Pass the folder "
            "that write_scan (or a lumiform capture command) created."
        )
    data = _read_bytes(toml_path, SCAN_TOML)
    try:
        text = data.decode("utf-8")
        doc = tomllib.loads(text)
    except UnicodeDecodeError as err:
        raise _bad_toml(toml_path, f"is not UTF-8 text (byte {err.start})") from err
    except tomllib.TOMLDecodeError as err:
        raise _bad_toml(toml_path, f"is not valid TOML: {err}") from err
    if doc.get("format") != SCAN_FORMAT:
        raise _bad_toml(
            toml_path,
            f"does not describe a lumiform scan: format = {doc.get('format')!r}, "
            f"expected {SCAN_FORMAT!r}",
        )
    version = doc.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version != 1:
        newer = isinstance(version, int) and not isinstance(version, bool) and version > 1
        raise InputError(
            f"{toml_path} has format_version = {version!r}; this lumiform reads version "
            f"{SCAN_FORMAT_VERSION}. "
            + (
                "The scan was written by a newer lumiform: upgrade lumiform to read it."
                if newer
                else "Repair the file or write the scan again."
            )
        )
    validate_scan_document(doc, source=str(toml_path), text=text)  # every key, typed
    return doc


def _check_entries(doc: Mapping[str, Any], folder: Path) -> dict[str, list[dict[str, Any]]]:
    """Validate ``[[images]]`` and group it by role, sorted by index."""
    toml_path = folder / SCAN_TOML
    entries = doc.get("images")
    if not isinstance(entries, list) or not entries:
        raise _bad_toml(toml_path, "lists no images (the [[images]] tables are missing)")
    by_role: dict[str, list[dict[str, Any]]] = {}
    files: set[str] = set()
    for entry in entries:  # each entry's keys and types were validated (io.scan_model)
        file = entry["file"]
        if file in files:
            raise _bad_toml(toml_path, f"is invalid: image file {file!r} is listed twice")
        files.add(file)
        by_role.setdefault(entry["role"], []).append(entry)
    for role, group in by_role.items():
        group.sort(key=lambda e: e["index"])
        indexes = [e["index"] for e in group]
        if indexes != list(range(len(group))):
            raise _bad_toml(
                toml_path,
                f"is invalid: role {role!r} has image indexes {indexes}, expected "
                f"0..{len(group) - 1} with no gaps or repeats (an image entry is missing or "
                "duplicated)",
            )
        first = group[0]
        for e in group[1:]:
            if e["shape"] != first["shape"] or e["dtype"] != first["dtype"]:
                raise _bad_toml(
                    toml_path,
                    f"is invalid: in role {role!r}, {e['file']!r} is {e['shape']} "
                    f"{e['dtype']} but {first['file']!r} is {first['shape']} {first['dtype']}",
                )
    if "part" not in by_role:
        raise _bad_toml(toml_path, f"lists no 'part' images (roles found: {sorted(by_role)})")
    return by_role


def _check_scan_memory(by_role: Mapping[str, list[dict[str, Any]]], folder: Path) -> None:
    """Refuse, before decoding, a scan whose images would not fit in memory."""
    total = 0.0
    for group in by_role.values():
        for entry in group:
            total += float(np.prod(entry["shape"])) * np.dtype(entry["dtype"]).itemsize
    # the stacks, plus one decoded image and the file bytes at a time
    check_memory(
        1.1 * total,
        f"reading the scan {folder} ({sum(len(g) for g in by_role.values())} images)",
        "check the shapes recorded in scan.toml, or read it on a machine with more memory",
    )


def _load_frame(folder: Path, entry: Mapping[str, Any]) -> np.ndarray:
    path = folder / entry["file"]
    if not path.is_file():
        raise InputError(
            f"image file {path} listed in {folder / SCAN_TOML} is missing. Restore it, or "
            "capture the scan again."
        )
    data = _read_bytes(path)
    digest = hashlib.sha256(data).hexdigest()
    if digest != entry["sha256"]:
        raise InputError(
            f"image file {path} does not match {SCAN_TOML}: SHA-256 {digest[:12]}… instead of "
            f"{entry['sha256'][:12]}… ({len(data)} bytes). It was truncated or edited after "
            "the scan was written: restore the original file or capture the scan again."
        )
    image = _decode(data, path)
    if list(image.shape) != entry["shape"] or str(image.dtype) != entry["dtype"]:
        raise InputError(
            f"image file {path} is {shape_str(image.shape)} {image.dtype} but {SCAN_TOML} "
            f"records {shape_str(tuple(entry['shape']))} {entry['dtype']}. Restore the "
            "original file or capture the scan again."
        )
    return image


def read_scan(folder: str | os.PathLike[str]) -> Scan:
    """Read and verify a scan folder written by :func:`write_scan`.

    Parameters
    ----------
    folder : str or os.PathLike
        The scan folder (the one holding ``scan.toml``).

    Returns
    -------
    lumiform.types.Scan
        ``frames`` maps each role to its stack ``(K, H, W)`` or ``(K, H, W, 3)``
        (``uint8`` or ``uint16``, in index order), ``meta`` holds the tables of
        ``scan.toml`` without ``format``, ``format_version`` and ``images``, and
        ``path`` is `folder`.

    Raises
    ------
    InputError
        If the folder or ``scan.toml`` is missing, the TOML does not parse
        (with its line and column), the format or version is unknown, the image
        list is malformed (indexes of a role not 0..K-1, no ``part`` role), an
        image is missing, truncated or edited (SHA-256, shape or dtype differ),
        or `folder` is a temporary folder left by an interrupted write.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lumiform.types import Scan
    >>> scan = Scan({"part": np.ones((3, 4, 4), dtype=np.uint8)}, {"camera": {"bit_depth": 8}})
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = read_scan(write_scan(scan, pathlib.Path(d) / "s"))
    >>> back.images.shape, dict(back.meta)
    ((3, 4, 4), {'camera': {'bit_depth': 8}})
    """
    path = Path(folder)
    if is_temporary_name(path.name):
        raise InputError(
            f"{path} is a temporary folder left by an interrupted write, not a complete scan. "
            "Delete it and write or capture the scan again."
        )
    if not path.exists():
        leftovers = temporary_leftovers(path)
        hint = (
            f" Found {len(leftovers)} temporary folder(s) from an interrupted write "
            f"({', '.join(p.name for p in leftovers)}); they are not complete scans: delete "
            "them and write the scan again."
            if leftovers
            else ""
        )
        raise InputError(f"scan folder not found: {path}. Check the path.{hint}")
    if not path.is_dir():
        raise InputError(
            f"{path} is a file, not a scan folder. Pass the folder that holds {SCAN_TOML}."
        )
    doc = _load_toml(path)
    by_role = _check_entries(doc, path)
    _check_scan_memory(by_role, path)
    frames = {
        role: np.stack([_load_frame(path, entry) for entry in group])
        for role, group in by_role.items()
    }
    meta = {key: value for key, value in doc.items() if key not in _RESERVED}
    return Scan(frames, meta, path=path)


def source_digest(source: str | os.PathLike[str], /) -> str:
    """The identity of an inspected input: ``"sha256:…"`` of what it holds, not of its path.

    For a scan folder, the digest of its ``scan.toml`` (which records every
    image's SHA-256, checked when the scan is read); for a height-map file, the
    digest of its bytes. The same scan inspected twice — under another name,
    from a copied folder, by a rerun of a killed batch — has the same digest;
    a new capture of the same part has another (its images differ).

    Raises
    ------
    InputError
        The input cannot be read.

    Examples
    --------
    >>> import tempfile, pathlib, shutil
    >>> import numpy as np
    >>> from lumiform.types import Scan
    >>> scan = Scan({"part": np.ones((3, 4, 4), dtype=np.uint8)}, {"camera": {"bit_depth": 8}})
    >>> with tempfile.TemporaryDirectory() as d:
    ...     a = write_scan(scan, pathlib.Path(d) / "a")
    ...     b = shutil.copytree(a, pathlib.Path(d) / "b")
    ...     source_digest(a) == source_digest(b)
    True
    """
    path = Path(source)
    target = path / SCAN_TOML if path.is_dir() else path
    digest = hashlib.sha256()
    try:
        with target.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    except OSError as err:
        raise InputError(f"cannot read {target}: {err.strerror}.") from None
    return f"sha256:{digest.hexdigest()}"
