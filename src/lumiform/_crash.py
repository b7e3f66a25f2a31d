"""What an unexpected exception becomes: one line for the user, the traceback in a log file.

The command line's exit codes are a contract (README, "Exit codes"): 0 success
or PASS, 1 FAIL (an inspection verdict, nothing else), 2 an input or usage
error, 3 an internal error. An exception lumiform did not raise on purpose (a
bug, or an error of a library lumiform did not foresee) must never look like a
FAIL to a line controller, nor fill an operator's screen with a traceback:
:func:`crash_report` writes the traceback, the command and the versions to a
log file and returns the one line to print, which names that file. The batch
workers use the same function, so an item's error reads the same as a
command's.

The log folder is ``$LUMIFORM_LOG_DIR`` if set, else
``$XDG_STATE_HOME/lumiform/crashes`` (``~/.local/state/lumiform/crashes``),
else the system's temporary folder when that one cannot be written.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import sys
import tempfile
import traceback
from pathlib import Path

__all__ = ["EXIT_FAIL", "EXIT_INPUT", "EXIT_INTERNAL", "EXIT_OK", "crash_dir", "crash_report"]

EXIT_OK = 0
"""Success, or an inspection that PASSed."""
EXIT_FAIL = 1
"""An inspection verdict of FAIL: the only way lumiform exits with 1."""
EXIT_INPUT = 2
"""An input or usage error: a file, option or value that cannot be used as given."""
EXIT_INTERNAL = 3
"""An internal error (a bug): one line printed, the traceback in a log file."""


def crash_dir() -> Path:
    """The folder crash logs go to (see the module documentation); not created here.

    Examples
    --------
    >>> import os
    >>> os.environ["LUMIFORM_LOG_DIR"] = "/tmp/lumiform-logs"
    >>> crash_dir().as_posix()
    '/tmp/lumiform-logs'
    >>> del os.environ["LUMIFORM_LOG_DIR"]
    """
    env = os.environ.get("LUMIFORM_LOG_DIR")
    if env:
        return Path(env)
    state = os.environ.get("XDG_STATE_HOME") or os.path.join(
        os.path.expanduser("~"), ".local", "state"
    )
    return Path(state) / "lumiform" / "crashes"


def _one_line(text: str, limit: int = 300) -> str:
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def _write_log(body: str) -> Path | None:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S.%fZ")
    name = f"crash-{stamp}-{os.getpid()}.log"
    for folder in (crash_dir(), Path(tempfile.gettempdir()) / "lumiform-crashes"):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / name
            with open(path, "x", encoding="utf-8") as fh:
                fh.write(body)
            return path
        except OSError:
            continue
    return None


def crash_report(error: BaseException, /, *, argv: list[str] | None = None) -> str:
    """Log `error`'s traceback to a file; return the one line that tells the user.

    Parameters
    ----------
    error : BaseException
        The unexpected exception (called inside its ``except`` block or not:
        the traceback is taken from the exception itself).
    argv : list of str, keyword-only, optional
        The command's arguments, recorded in the log.

    Returns
    -------
    str
        ``internal error: <type>: <message> (a bug in lumiform; the traceback is
        in <log>; please report it with that file)``, on one line.

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     os.environ["LUMIFORM_LOG_DIR"] = d
    ...     line = crash_report(ZeroDivisionError("division by zero"))
    ...     logs = os.listdir(d)
    >>> del os.environ["LUMIFORM_LOG_DIR"]
    >>> line.startswith("internal error: ZeroDivisionError: division by zero"), len(logs)
    (True, 1)
    """
    from lumiform import __version__

    what = "out of memory" if isinstance(error, MemoryError) else _one_line(str(error))
    kind = type(error).__name__
    summary = f"{kind}: {what}" if what else kind
    body = "".join(
        [
            f"lumiform {__version__} internal error\n",
            f"time: {_dt.datetime.now(_dt.UTC).isoformat()}\n",
            f"command: {' '.join(argv if argv is not None else sys.argv)}\n",
            f"python: {sys.version.split()[0]} on {platform.platform()}\n",
            f"pid: {os.getpid()}\n\n",
            *traceback.format_exception(type(error), error, error.__traceback__),
        ]
    )
    log = _write_log(body)
    where = (
        f"the traceback is in {log}; please report it with that file"
        if log is not None
        else "no log file could be written (the log folder and the temporary folder are "
        "not writable); run with LUMIFORM_LOG_DIR=<a writable folder> to keep it"
    )
    return f"internal error: {summary} (a bug in lumiform; {where})"
