"""The audit log: every change made through the station server, who made it and when.

One JSON object per line in ``<data>/audit.jsonl``, appended and ``fsync``-ed
before the request that made the change is answered::

    {"time": "2026-01-31T08:15:02.123Z", "who": "engineer:3f9a1c0b2d4e",
     "client": "10.0.0.7", "action": "recipe.save", "target": "recipes/part-a.toml",
     "outcome": "ok", "details": {"version": 3, "hash": "sha256:…"}}

*who* is the role and the first digits of the token's hash (``engineer:local``
without authentication), never a token. Refused sign-ins and refused
cross-site requests are logged too (``outcome`` ``"refused"``). Lines are never
rewritten; :meth:`AuditLog.tail` reads the newest.
"""

from __future__ import annotations

import json
import os
import threading
from collections import deque
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from lumiform.errors import InputError

__all__ = ["AUDIT_FILE", "AuditLog"]

#: The audit log's file name in the data folder.
AUDIT_FILE = "audit.jsonl"


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else None
    return str(value)


class AuditLog:
    """Append-only JSON-lines log of changes (see the module documentation).

    Parameters
    ----------
    data_dir : path
        The station's data folder.
    """

    def __init__(self, data_dir: str | os.PathLike[str]) -> None:
        self.path = Path(data_dir) / AUDIT_FILE
        self._lock = threading.Lock()

    def record(
        self,
        action: str,
        *,
        who: str,
        client: str = "",
        target: str = "",
        outcome: str = "ok",
        details: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """Append one entry; return it.

        Raises
        ------
        InputError
            The log cannot be written (the change must then not be made).
        """
        entry = {
            "time": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z",
            "who": str(who),
            "client": str(client),
            "action": str(action),
            "target": str(target),
            "outcome": str(outcome),
            "details": _plain(dict(details or {})),
        }
        line = json.dumps(entry, ensure_ascii=False, allow_nan=False) + "\n"
        with self._lock:
            try:
                with open(self.path, "a", encoding="utf-8") as fh:
                    fh.write(line)
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as err:
                raise InputError(
                    f"cannot append to the audit log {self.path} ({err.strerror or err}); "
                    "nothing was changed."
                ) from None
        return entry

    def tail(self, n: int = 100, /) -> list[dict[str, Any]]:
        """The newest `n` entries, oldest first (a damaged line is skipped)."""
        if not self.path.is_file():
            return []
        keep: deque[str] = deque(maxlen=max(0, int(n)))
        with self._lock, open(self.path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                keep.append(line)
        out = []
        for line in keep:
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(entry, dict):
                out.append(entry)
        return out
