"""What a station server is started with: :class:`ServeConfig`.

Pure records, no FastAPI: ``lumiform serve`` builds one from its options and
:func:`lumiform.station.web.create_app` reads it.
"""

from __future__ import annotations

import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lumiform.errors import InputError

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "ServeConfig", "is_loopback"]

#: Where ``lumiform serve`` listens by default: this machine only.
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


def is_loopback(host: str) -> bool:
    """Whether `host` is this machine only (``127.0.0.0/8``, ``::1`` or ``localhost``).

    Any other address — a network interface, ``0.0.0.0``, a name — reaches
    other machines, and the server then asks every request for a token.

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("localhost"), is_loopback("::1")
    (True, True, True)
    >>> is_loopback("0.0.0.0"), is_loopback("192.168.1.20"), is_loopback("station-3")
    (False, False, False)
    """
    text = str(host).strip().strip("[]")
    if text.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(text).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class ServeConfig:
    """Settings of one station server.

    Parameters
    ----------
    data_dir : path
        The station's data folder: results store, reports, scans, recipes,
        calibrations, the token hashes and the audit log. Created if missing
        (its parent must exist). No request reaches a file outside it.
    host : str
        Address to listen on; :data:`DEFAULT_HOST` (this machine only) by
        default. Any address that is not loopback turns authentication on.
    port : int
        TCP port (1–65535).
    rig_file, recipe_file : path, optional
        The station's rig file and recipe (the simulated rig and its built-in
        recipe when omitted).
    store : str, optional
        Results store (file or ``postgresql://`` URL); default
        ``<data_dir>/lumiform-results.db``.
    max_upload_bytes : int
        Largest request body accepted (413 beyond it).
    max_upload_files : int
        Most files in one upload.
    auth : bool, optional
        Force authentication on or off; by default on exactly when `host` is
        not loopback. Off is refused for a non-loopback host.
    session_idle_s : float
        A browser session ends after this long without a request.
    keep_maps : int
        Height maps of the newest parts kept for teaching and previews.
    report : {"all", "fail", "none"}
        Which parts get an HTML report (:class:`lumiform.station.Station`).
    report_in_process : bool
        Write reports in the server's process (tests), not a separate one.
    seed : int
        Seed of the simulated production line.
    progress : callable, optional
        Called with a line per step while the built-in station is made.
    """

    data_dir: Path
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    rig_file: Path | None = None
    recipe_file: Path | None = None
    store: str | None = None
    max_upload_bytes: int = 64 * 1024 * 1024
    max_upload_files: int = 60
    auth: bool | None = None
    session_idle_s: float = 8 * 3600.0
    keep_maps: int = 60
    report: str = "fail"
    report_in_process: bool = False
    seed: int = 0
    progress: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "data_dir", Path(self.data_dir))
        if isinstance(self.port, bool) or not isinstance(self.port, int):
            raise InputError(f"`port` must be a whole number in 1..65535; got {self.port!r}.")
        if not 0 <= self.port <= 65535:  # 0: any free port (tests)
            raise InputError(f"`port` must be in 0..65535 (0: any free port); got {self.port}.")
        if not str(self.host).strip():
            raise InputError("`host` must be an address such as 127.0.0.1; got an empty one.")
        if self.auth is False and not is_loopback(self.host):
            raise InputError(
                f"authentication cannot be switched off on {self.host!r}: a server that other "
                "machines reach asks every request for a token. Listen on 127.0.0.1 instead."
            )
        for name in ("max_upload_bytes", "max_upload_files", "keep_maps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"`{name}` must be a whole number >= 1; got {value!r}.")
        if not self.session_idle_s > 0:
            raise InputError(f"`session_idle_s` must be > 0; got {self.session_idle_s!r}.")
        if self.report not in ("all", "fail", "none"):
            raise InputError(f"`report` must be one of all, fail, none; got {self.report!r}.")
        for name in ("rig_file", "recipe_file"):
            value = getattr(self, name)
            if value is not None:
                path = Path(value)
                if not path.is_file():
                    raise InputError(f"`{name}` {path} is not a file; give an existing file.")
                object.__setattr__(self, name, path.resolve())

    @property
    def auth_required(self) -> bool:
        """Whether every request needs a token (see `auth`)."""
        return (not is_loopback(self.host)) if self.auth is None else bool(self.auth)

    @property
    def store_location(self) -> str:
        """The results store (`store`, or the data folder's ``lumiform-results.db``)."""
        return self.store or os.fspath(self.data_dir / "lumiform-results.db")

    def prepare(self) -> ServeConfig:
        """Create the data folder if needed; a copy with its path resolved.

        Raises
        ------
        InputError
            The folder cannot be created, or the path is a file.
        """
        folder = self.data_dir
        if folder.exists() and not folder.is_dir():
            raise InputError(f"the data folder {folder} is a file; give a folder.")
        if not folder.exists():
            if not folder.parent.is_dir():
                raise InputError(
                    f"the data folder {folder} cannot be created: {folder.parent} does not exist."
                )
            try:
                folder.mkdir()
            except OSError as err:
                raise InputError(
                    f"the data folder {folder} cannot be created ({err.strerror or err})."
                ) from None
        return ServeConfig(**{**self.__dict__, "data_dir": folder.resolve()})
