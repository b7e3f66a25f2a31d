"""``lumiform serve``: the station's web application and HTTP API (FastAPI).

* :mod:`~lumiform.station.web.config` — :class:`ServeConfig`, what a server is
  started with (data folder, host, rig, recipe, limits);
* :mod:`~lumiform.station.web.paths` — every file a request reaches, contained
  in the station's data folder (no traversal, no symlink escape);
* :mod:`~lumiform.station.web.auth` — operator and engineer tokens (stored as
  hashes), browser sessions, the request guard (hosts, cross-site requests,
  CSRF tokens, 401/403);
* :mod:`~lumiform.station.web.audit` — the audit log (who, when, what);
* :mod:`~lumiform.station.web.events` — the event stream (server-sent events);
* :mod:`~lumiform.station.web.station` — the station behind the pages;
* :mod:`~lumiform.station.web.app` — :func:`create_app`, the routes.

Needs the ``web`` extra: ``pip install 'lumiform[web]'`` (fastapi, uvicorn,
python-multipart, jinja2). Nothing else in lumiform imports this package.
"""

from __future__ import annotations

__all__ = ["ServeConfig", "create_app"]


def __getattr__(name: str):  # lazy: importing the package does not import FastAPI
    if name == "create_app":
        from lumiform.station.web.app import create_app

        return create_app
    if name == "ServeConfig":
        from lumiform.station.web.config import ServeConfig

        return ServeConfig
    raise AttributeError(f"module 'lumiform.station.web' has no attribute {name!r}")
