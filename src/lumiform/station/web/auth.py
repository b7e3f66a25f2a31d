"""Who may do what: operator and engineer tokens, browser sessions, login throttling.

Authentication is on when the server listens beyond this machine
(:attr:`ServeConfig.auth_required`). The first such start makes two tokens —
**operator** (run parts, view everything) and **engineer** (also teach,
calibrate, edit recipes and rig settings) — prints them once and keeps only
their SHA-256 hashes, in ``.lumiform-auth.json`` in the data folder (mode
0600). A token is 32 random bytes (``secrets.token_urlsafe``), so a plain
SHA-256 is as hard to reverse as the token is to guess; hashes are compared in
constant time (:func:`hmac.compare_digest`).

A program sends ``Authorization: Bearer <token>``; a browser signs in once on
``/login`` and then carries an HttpOnly, SameSite=Strict session cookie whose
session holds a CSRF token the pages send back in ``X-CSRF-Token``
(:mod:`~lumiform.station.web.guard` checks all of it). Without authentication
(the default, 127.0.0.1) every request acts as the local engineer.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from lumiform.errors import InputError

__all__ = [
    "AUTH_FILE",
    "ROLES",
    "LoginThrottle",
    "Principal",
    "Session",
    "Sessions",
    "TokenFile",
    "hash_token",
]

#: The roles, weakest first: each may do everything of the ones before it.
ROLES = ("operator", "engineer")

#: The file (in the data folder) holding the token hashes.
AUTH_FILE = ".lumiform-auth.json"

_FORMAT = "lumiform-station-auth/1"
_PREFIX = {"operator": "lfo_", "engineer": "lfe_"}


def hash_token(token: str) -> str:
    """SHA-256 of a token, hex.

    Examples
    --------
    >>> hash_token("abc")[:16]
    'ba7816bf8f01cfea'
    """
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Principal:
    """The one who sends a request.

    Attributes
    ----------
    role : {"operator", "engineer"}
    token_id : str
        First 12 hex digits of the token's hash (never the token), ``"local"``
        without authentication: what the audit log records as *who*.
    via : {"bearer", "session", "local"}
        How the request was authenticated.
    """

    role: str
    token_id: str
    via: str

    def allows(self, role: str) -> bool:
        """Whether this principal may act as `role`.

        Examples
        --------
        >>> Principal("engineer", "x", "bearer").allows("operator")
        True
        >>> Principal("operator", "x", "bearer").allows("engineer")
        False
        """
        return ROLES.index(self.role) >= ROLES.index(role)

    @property
    def who(self) -> str:
        """``role:token_id`` for the audit log."""
        return f"{self.role}:{self.token_id}"


#: The principal of every request when authentication is off.
LOCAL = Principal("engineer", "local", "local")


@dataclass(frozen=True)
class _Entry:
    role: str
    token_id: str
    sha256: str


class TokenFile:
    """The token hashes of one station (``<data>/.lumiform-auth.json``).

    Parameters
    ----------
    data_dir : path
        The station's data folder.
    """

    def __init__(self, data_dir: str | os.PathLike[str]) -> None:
        self.path = Path(data_dir) / AUTH_FILE
        self._entries: tuple[_Entry, ...] = ()

    def exists(self) -> bool:
        """Whether tokens were made already."""
        return self.path.is_file()

    def create(self, *, replace: bool = False) -> dict[str, str]:
        """Make new operator and engineer tokens; store their hashes; return the tokens.

        The tokens are returned once, to be printed; nothing else keeps them.

        Raises
        ------
        InputError
            Tokens exist and `replace` is False, or the file cannot be written.
        """
        if self.exists() and not replace:
            raise InputError(
                f"{self.path} already holds the station's tokens; pass replace=True "
                "(`lumiform serve --new-tokens`) to make new ones."
            )
        tokens = {role: _PREFIX[role] + secrets.token_urlsafe(32) for role in ROLES}
        entries = [
            {"role": role, "id": hash_token(tok)[:12], "sha256": hash_token(tok)}
            for role, tok in tokens.items()
        ]
        payload = {
            "format": _FORMAT,
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "tokens": entries,
        }
        self._write((json.dumps(payload, indent=2) + "\n").encode("utf-8"))
        self.load()
        return tokens

    def _write(self, data: bytes) -> None:
        tmp = self.path.with_name(f".{self.path.name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise InputError(
                f"cannot write the station's token hashes to {self.path} "
                f"({err.strerror or err}); check that the data folder is writable."
            ) from None

    def load(self) -> None:
        """Read the hashes (InputError naming the file if it is damaged)."""
        try:
            payload = json.loads(self.path.read_text(encoding="utf-8"))
            if payload.get("format") != _FORMAT:
                raise ValueError(f"format {payload.get('format')!r}, expected {_FORMAT!r}")
            entries = tuple(
                _Entry(str(e["role"]), str(e["id"]), str(e["sha256"])) for e in payload["tokens"]
            )
            if not entries or any(e.role not in ROLES or len(e.sha256) != 64 for e in entries):
                raise ValueError("an entry has an unknown role or a malformed hash")
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise InputError(
                f"{self.path}: the station's token file cannot be read ({err}); make new "
                "tokens with `lumiform serve --new-tokens`."
            ) from None
        self._entries = entries

    def verify(self, token: str) -> Principal | None:
        """The principal of `token`, or None (every hash compared, in constant time)."""
        if not isinstance(token, str) or not token or len(token) > 200:
            return None
        digest = hash_token(token)
        found: Principal | None = None
        for entry in self._entries:
            if hmac.compare_digest(digest, entry.sha256):
                found = Principal(entry.role, entry.token_id, "bearer")
        return found


@dataclass
class Session:
    """A signed-in browser.

    Attributes
    ----------
    id : str
        The cookie's value (32 random bytes).
    principal : Principal
    csrf : str
        The token the pages send in ``X-CSRF-Token``.
    created, last_seen : float
        ``time.monotonic()`` seconds.
    """

    id: str
    principal: Principal
    csrf: str
    created: float = field(default_factory=time.monotonic)
    last_seen: float = field(default_factory=time.monotonic)


class Sessions:
    """The browser sessions of one server (in memory: a restart signs everyone out).

    Parameters
    ----------
    idle_s : float
        A session unused for this long is gone.
    max_sessions : int
        The oldest session goes when a new one would exceed this.
    """

    def __init__(self, *, idle_s: float, max_sessions: int = 500) -> None:
        self.idle_s = float(idle_s)
        self.max_sessions = int(max_sessions)
        self._by_id: OrderedDict[str, Session] = OrderedDict()
        self._lock = threading.Lock()

    def new(self, principal: Principal) -> Session:
        """Open a session for `principal`."""
        session = Session(
            secrets.token_urlsafe(32),
            Principal(principal.role, principal.token_id, "session"),
            secrets.token_urlsafe(32),
        )
        with self._lock:
            self._by_id[session.id] = session
            while len(self._by_id) > self.max_sessions:
                self._by_id.popitem(last=False)
        return session

    def get(self, session_id: str | None) -> Session | None:
        """The live session of a cookie value, or None (an idle one is dropped)."""
        if not session_id or len(session_id) > 100:
            return None
        now = time.monotonic()
        with self._lock:
            session = self._by_id.get(session_id)
            if session is None:
                return None
            if now - session.last_seen > self.idle_s:
                del self._by_id[session_id]
                return None
            session.last_seen = now
            self._by_id.move_to_end(session_id)
            return session

    def drop(self, session_id: str) -> None:
        """End a session (sign out)."""
        with self._lock:
            self._by_id.pop(session_id, None)


class LoginThrottle:
    """At most `max_failures` wrong tokens per client in `window_s` seconds.

    Examples
    --------
    >>> t = LoginThrottle(max_failures=2, window_s=60)
    >>> t.failed("10.0.0.9"); t.failed("10.0.0.9"); t.blocked("10.0.0.9"), t.blocked("10.0.0.8")
    (True, False)
    """

    def __init__(self, *, max_failures: int = 10, window_s: float = 300.0) -> None:
        self.max_failures = int(max_failures)
        self.window_s = float(window_s)
        self._fails: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, client: str, now: float) -> deque[float]:
        times = self._fails.setdefault(client, deque())
        while times and now - times[0] > self.window_s:
            times.popleft()
        return times

    def blocked(self, client: str) -> bool:
        """Whether `client` must wait before trying again."""
        with self._lock:
            return len(self._recent(client, time.monotonic())) >= self.max_failures

    def failed(self, client: str) -> None:
        """Count a wrong token from `client`."""
        with self._lock:
            self._recent(client, time.monotonic()).append(time.monotonic())
            if len(self._fails) > 10_000:  # forget the oldest clients
                for key in list(self._fails)[:5000]:
                    self._fails.pop(key, None)
