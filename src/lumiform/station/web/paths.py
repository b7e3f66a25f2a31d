"""Every file a request reaches is inside the station's data folder.

:class:`DataFolder` turns a path that comes from a request or from a stored
record (a report's ``report_path``) into a file inside the folder, or refuses
it with :class:`PathRefusedError`: absolute paths outside the folder, ``..``
components, NUL bytes, backslashes and drive letters, and any path whose
**resolved** form (every symbolic link followed) lies outside the folder — so a
link inside the folder that points to ``/etc`` is refused too. Files are then
opened with ``O_NOFOLLOW`` on the last component, so a link swapped in after
the check is not followed either.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path, PurePosixPath

from lumiform.errors import InputError

__all__ = ["DataFolder", "PathRefusedError"]


class PathRefusedError(InputError):
    """A path that would leave the data folder (the server answers 403 or 404)."""


class DataFolder:
    """The station's data folder and the only way requests reach files.

    Parameters
    ----------
    root : path
        An existing folder.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     folder = DataFolder(d)
    ...     _ = (folder.root / "reports").mkdir()
    ...     _ = (folder.root / "reports" / "a.html").write_text("ok")
    ...     print(folder.read_bytes("reports/a.html"))
    ...     try:
    ...         folder.path("../etc/passwd")
    ...     except PathRefusedError as err:
    ...         print("refused:", str(err).split(":")[0])
    b'ok'
    refused: '../etc/passwd' is outside the station's data folder
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        path = Path(root)
        if not path.is_dir():
            raise InputError(f"the data folder {path} does not exist or is not a folder.")
        self.root = path.resolve(strict=True)

    def __repr__(self) -> str:
        return f"DataFolder({str(self.root)!r})"

    def _refuse(self, text: str, why: str) -> PathRefusedError:
        return PathRefusedError(f"{text!r} is outside the station's data folder: {why}.")

    def path(self, relative: str | os.PathLike[str], /, *, must_exist: bool = True) -> Path:
        """The file or folder `relative` names, resolved, inside the data folder.

        Parameters
        ----------
        relative : str or path
            Relative to the folder; an absolute path is accepted only when it
            lies inside the folder (stored records may hold such paths).
        must_exist : bool
            Refuse a path that does not exist (default). Otherwise its deepest
            existing ancestor must lie inside the folder.

        Raises
        ------
        PathRefusedError
            The path leaves the folder (or does not exist, with `must_exist`).
        """
        text = os.fspath(relative)
        if not isinstance(text, str) or not text:
            raise self._refuse(str(text), "an empty path")
        if "\x00" in text or "\\" in text:
            raise self._refuse(text, "NUL bytes and backslashes are not allowed")
        pure = PurePosixPath(text)
        if ".." in pure.parts:
            raise self._refuse(text, "'..' is not allowed")
        if len(text) > 1 and text[1] == ":":
            raise self._refuse(text, "a drive letter")
        candidate = Path(text) if pure.is_absolute() else self.root / pure
        try:
            resolved = candidate.resolve(strict=must_exist)
        except FileNotFoundError:
            raise PathRefusedError(
                f"{text!r} does not exist in the station's data folder."
            ) from None
        except (OSError, RuntimeError) as err:  # a link loop
            raise self._refuse(text, f"it cannot be resolved ({err})") from None
        if resolved != self.root and not resolved.is_relative_to(self.root):
            raise self._refuse(text, "it resolves outside (a link or an absolute path)")
        return resolved

    def relative(self, path: str | os.PathLike[str], /) -> str:
        """`path` (inside the folder) as a POSIX path relative to it."""
        return self.path(path, must_exist=False).relative_to(self.root).as_posix()

    def read_bytes(
        self, relative: str | os.PathLike[str], /, *, max_bytes: int = 1 << 30
    ) -> bytes:
        """The content of a file inside the folder (not following a link at the end).

        Raises
        ------
        PathRefusedError
            See :meth:`path`; also a folder, or a file larger than `max_bytes`.
        """
        target = self.path(relative)
        flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(target, flags)
        except OSError as err:
            raise PathRefusedError(
                f"{os.fspath(relative)!r} cannot be opened ({err.strerror})."
            ) from None
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                raise PathRefusedError(f"{os.fspath(relative)!r} is not a regular file.")
            if st.st_size > max_bytes:
                raise PathRefusedError(f"{os.fspath(relative)!r} is over {max_bytes} bytes.")
        except BaseException:
            os.close(fd)
            raise
        with os.fdopen(fd, "rb") as fh:
            return fh.read()
