"""The station server's security: tokens, sessions, CSRF, hosts, sizes, paths, the audit log.

What was tried and what must be refused:

* beyond 127.0.0.1, every route (pages, API, static files, reports) without a
  token → 401; a wrong token → 401 (logged); the operator token on an engineer
  route → 403; the token file holds only SHA-256 hashes (mode 0600);
* sign-in: a wrong token → 401 and logged, ten wrong tokens → 429, an open
  redirect in ``next`` → ``/``; the session cookie is HttpOnly and SameSite=Strict;
* cross-site requests: another ``Origin``, ``Sec-Fetch-Site: cross-site``, a
  session request without its CSRF token, a form post without a session (the
  CSRF of a local, token-less station) → 403, logged;
* DNS rebinding: a ``Host`` that is not loopback on a loopback station → 400;
* sizes: a body over the limit → 413, by its length and when streamed;
  uploads that are no image, too large or too many → 400/413;
* paths: ``..``, absolute paths, NUL, backslashes and symbolic links out of the
  data folder are refused by :class:`DataFolder`; a stored report path that
  leaves the folder (``../``, absolute, a link to ``/etc``) is never served;
  static files are a fixed list (``/static/../x`` → 404);
* WebSocket connections are refused; every response carries a strict CSP,
  ``nosniff``, ``DENY`` framing and no referrer.
"""

from __future__ import annotations

import json
import os
import re
import stat

import pytest

from lumiform.errors import InputError
from lumiform.station.web import create_app
from lumiform.station.web.audit import AuditLog
from lumiform.station.web.auth import LoginThrottle, Principal, Sessions, TokenFile, hash_token
from lumiform.station.web.config import ServeConfig, is_loopback
from lumiform.station.web.paths import DataFolder, PathRefusedError
from web_support import LOCAL, TestClient, browser_client, station_config

# ---------------------------------------------------------------------- data folder


def test_data_folder_refuses_every_way_out(tmp_path):
    root = tmp_path / "station"
    (root / "reports").mkdir(parents=True)
    (root / "reports" / "a.html").write_text("ok")
    outside = tmp_path / "secret.txt"
    outside.write_text("secret")
    (root / "reports" / "link-out").symlink_to(outside)
    (root / "dir-out").symlink_to(tmp_path)
    (root / "reports" / "link-in").symlink_to(root / "reports" / "a.html")
    folder = DataFolder(root)
    assert folder.read_bytes("reports/a.html") == b"ok"
    assert folder.path(root / "reports" / "a.html") == (root / "reports" / "a.html").resolve()
    assert folder.relative(root / "reports" / "a.html") == "reports/a.html"
    refused = {
        "../secret.txt": "'..' is not allowed",
        "reports/../../secret.txt": "'..' is not allowed",
        str(outside): "resolves outside",
        "/etc/passwd": "resolves outside",
        "reports/link-out": "resolves outside",
        "dir-out/secret.txt": "resolves outside",
        "reports/a.html\x00.png": "NUL",
        "reports\\..\\..\\secret.txt": "backslash",
        "C:/Windows/win.ini": "drive letter",
        "": "empty",
        "reports/missing.html": "does not exist",
    }
    for path, why in refused.items():
        with pytest.raises(PathRefusedError, match=re.escape(why)):
            folder.read_bytes(path)
    # a link inside the folder to a file inside it is fine: it resolves inside
    assert folder.path("reports/link-in") == (root / "reports" / "a.html").resolve()
    with pytest.raises(PathRefusedError, match="not a regular file"):
        folder.read_bytes("reports")
    with pytest.raises(PathRefusedError, match="is over 1 bytes"):
        folder.read_bytes("reports/a.html", max_bytes=1)
    assert folder.path("new/file.txt", must_exist=False) == root.resolve() / "new" / "file.txt"
    with pytest.raises(PathRefusedError):
        folder.path("dir-out/new.txt", must_exist=False)


# ---------------------------------------------------------------------- tokens, sessions


def test_tokens_are_random_printed_once_and_stored_as_hashes(tmp_path):
    tokens = TokenFile(tmp_path)
    assert not tokens.exists()
    made = tokens.create()
    assert set(made) == {"operator", "engineer"}
    assert made["operator"].startswith("lfo_") and made["engineer"].startswith("lfe_")
    assert len(made["operator"]) > 40 and made["operator"] != made["engineer"]
    text = tokens.path.read_text()
    for token in made.values():
        assert token not in text and hash_token(token) in text
    assert stat.S_IMODE(os.stat(tokens.path).st_mode) == 0o600
    again = TokenFile(tmp_path)
    again.load()
    op = again.verify(made["operator"])
    assert op == Principal("operator", hash_token(made["operator"])[:12], "bearer")
    assert again.verify(made["engineer"]).role == "engineer"
    for wrong in ("", "lfo_x", made["operator"] + "x", made["operator"][:-1], "a" * 500):
        assert again.verify(wrong) is None
    with pytest.raises(InputError, match="already holds"):
        tokens.create()
    newer = tokens.create(replace=True)
    again.load()
    assert again.verify(made["operator"]) is None and again.verify(newer["operator"])
    tokens.path.write_text('{"format": "other"}')
    with pytest.raises(InputError, match="cannot be read"):
        again.load()
    assert Principal("engineer", "x", "bearer").allows("operator")
    assert not Principal("operator", "x", "bearer").allows("engineer")


def test_sessions_expire_when_idle_and_the_throttle_blocks(monkeypatch):
    import lumiform.station.web.auth as auth

    now = [1000.0]
    monkeypatch.setattr(auth.time, "monotonic", lambda: now[0])
    sessions = Sessions(idle_s=60, max_sessions=2)
    a = sessions.new(Principal("operator", "id1", "bearer"))
    assert a.principal.via == "session" and len(a.csrf) > 30 and a.csrf != a.id
    now[0] += 59
    assert sessions.get(a.id) is a
    now[0] += 61
    assert sessions.get(a.id) is None
    b, _c, d = (sessions.new(Principal("operator", "x", "bearer")) for _ in range(3))
    assert sessions.get(b.id) is None and sessions.get(d.id) is d  # the oldest went
    sessions.drop(d.id)
    assert sessions.get(d.id) is None and sessions.get(None) is None
    throttle = LoginThrottle(max_failures=3, window_s=300)
    for _ in range(3):
        assert not throttle.blocked("10.0.0.9")
        throttle.failed("10.0.0.9")
    assert throttle.blocked("10.0.0.9") and not throttle.blocked("10.0.0.8")
    now[0] += 301
    assert not throttle.blocked("10.0.0.9")


def test_loopback_and_config_checks(tmp_path):
    assert is_loopback("127.0.0.1") and is_loopback("127.3.4.5") and is_loopback("[::1]")
    assert not is_loopback("0.0.0.0") and not is_loopback("10.1.2.3")
    assert not ServeConfig(data_dir=tmp_path).auth_required
    assert ServeConfig(data_dir=tmp_path, host="0.0.0.0").auth_required
    assert ServeConfig(data_dir=tmp_path, auth=True).auth_required
    with pytest.raises(InputError, match="cannot be switched off"):
        ServeConfig(data_dir=tmp_path, host="10.0.0.1", auth=False)
    with pytest.raises(InputError, match="port"):
        ServeConfig(data_dir=tmp_path, port=70000)
    with pytest.raises(InputError, match="is not a file"):
        ServeConfig(data_dir=tmp_path, recipe_file=tmp_path / "none.toml")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        ServeConfig(data_dir=tmp_path / "file").prepare()
    with pytest.raises(InputError, match="holds no tokens"):
        create_app(ServeConfig(data_dir=tmp_path / "new", host="0.0.0.0"))


def test_audit_log_appends_json_lines(tmp_path):
    log = AuditLog(tmp_path)
    log.record(
        "recipe.save", who="engineer:abc", client="10.0.0.7", target="r.toml", details={"v": 2}
    )
    log.record("auth.login", who="anonymous", outcome="refused", details={"x": float("nan")})
    with open(log.path, "a") as fh:
        fh.write("not json\n")
    entries = log.tail(10)
    assert [e["action"] for e in entries] == ["recipe.save", "auth.login"]
    assert entries[0]["who"] == "engineer:abc" and entries[0]["details"] == {"v": 2}
    assert entries[1]["outcome"] == "refused" and entries[1]["details"] == {"x": None}
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z", entries[0]["time"])
    assert [e["action"] for e in log.tail(2)] == ["auth.login"]  # the damaged line skipped


# ---------------------------------------------------------------------- the server


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    """A station beyond loopback (authentication on) and its two tokens."""
    data = tmp_path_factory.mktemp("secured") / "station"
    config = station_config(data, host="0.0.0.0", port=8443)
    tokens = TokenFile(data).create()
    app = create_app(config)
    return app, tokens, data


def _routes(app):
    """Every route of the app as (method, path) with its parameters filled: the API's from
    its OpenAPI schema, the pages' from the app's own routes."""
    found = {
        (method.upper(), path)
        for path, operations in app.openapi()["paths"].items()
        for method in operations
    }
    for route in app.routes:
        path = getattr(route, "path", None)
        for method in getattr(route, "methods", None) or ():
            if path is not None and method != "HEAD":
                found.add((method, path))
    return sorted(
        (method, path.replace("{row_id}", "1").replace("{name}", "height.png"))
        for method, path in found
    )


def test_every_route_refuses_a_request_without_a_valid_token(secured):
    app, tokens, data = secured
    client = TestClient(app, base_url="http://station-3:8443")
    routes = _routes(app)
    assert len(routes) > 25
    assert ("GET", "/static/{name}") not in routes and ("GET", "/static/height.png") in routes
    checked = 0
    for method, path in [*routes, ("GET", "/static/app.css"), ("GET", "/api/openapi.json")]:
        if (method, path) in (("GET", "/login"), ("POST", "/login")):
            continue
        for headers in (
            {},
            {"authorization": "Bearer lfo_wrong"},
            {"authorization": "Basic eA=="},
        ):
            r = client.request(method, path, headers={**headers, "accept": "text/html"})
            assert r.status_code == 401, (method, path, headers, r.status_code)
            checked += 1
    assert checked >= 3 * 25
    page = client.get("/run", headers={"accept": "text/html"})
    assert (
        page.status_code == 401 and 'name="token"' in page.text and 'action="/login"' in page.text
    )
    api = client.get("/api/results")
    assert api.status_code == 401 and api.headers["www-authenticate"] == "Bearer"
    assert "needs a token" in api.json()["detail"]
    # a wrong token is logged, a missing one is just refused
    log = AuditLog(data).tail(10_000)
    assert any(e["action"] == "auth.token" and e["outcome"] == "refused" for e in log)
    assert not any(tokens["operator"] in json.dumps(e) for e in log)


def test_roles_operator_views_and_runs_engineer_sets_up(secured):
    app, tokens, _data = secured
    client = TestClient(app, base_url="http://station-3:8443")
    op = {"authorization": f"Bearer {tokens['operator']}"}
    eng = {"authorization": f"Bearer {tokens['engineer']}"}
    me = client.get("/api/session", headers=op).json()
    assert me["role"] == "operator" and me["auth_required"] and me["csrf_token"] is None
    assert me["who"] == "operator:" + hash_token(tokens["operator"])[:12]
    for path in ("/api/results", "/api/station", "/api/rig", "/api/recipes", "/static/app.js"):
        assert client.get(path, headers=op).status_code == 200, path
    assert client.get("/run", headers={**op, "accept": "text/html"}).status_code == 200
    # engineer-only: camera settings, calibration, the audit log
    r = client.post("/api/live/settings", headers=op, json={"exposure_us": 5000})
    assert r.status_code == 403 and "engineer token" in r.json()["detail"]
    assert client.get("/api/audit", headers=op).status_code == 403
    r = client.post("/api/calibrate/camera", headers=op, files={"files": ("a.png", b"x")})
    assert r.status_code == 403
    assert client.get("/api/audit", headers=eng).status_code == 200
    # a bearer request needs no CSRF token (no cookie rides on it), but cross-site is refused
    r = client.post("/api/run/next-part-id", headers=op, json={"part_id": "A-1"})
    assert r.status_code == 200 and r.json() == {"part_id": "A-1"}
    r = client.post(
        "/api/run/next-part-id", headers={**op, "origin": "https://evil.example"}, json={}
    )
    assert r.status_code == 403 and "evil.example" in r.json()["detail"]


def test_sign_in_session_cookie_csrf_and_throttle(secured):
    app, tokens, data = secured
    client = TestClient(app, base_url="http://station-3:8443")
    origin = {"origin": "http://station-3:8443"}
    r = client.post("/login", data={"token": "lfe_nope", "next": "/results"}, headers=origin)
    assert r.status_code == 401 and "not valid" in r.text
    r = client.post(
        "/login",
        data={"token": tokens["engineer"], "next": "//evil.example/x"},
        headers=origin,
        follow_redirects=False,
    )
    assert r.status_code == 303 and r.headers["location"] == "/"  # no open redirect
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
    assert cookie.startswith("lumiform_session_8443=")
    assert tokens["engineer"] not in cookie
    page = client.get("/results", headers={"accept": "text/html"})
    assert page.status_code == 200
    csrf = re.search(r'<meta name="csrf-token" content="([^"]+)">', page.text).group(1)
    assert client.get("/api/session").json()["csrf_token"] == csrf
    # the session's state-changing requests need its CSRF token
    r = client.post("/api/run/next-part-id", json={"part_id": "B-2"})
    assert r.status_code == 403 and "CSRF" in r.json()["detail"]
    r = client.post("/api/run/next-part-id", json={}, headers={"x-csrf-token": "x" * 43})
    assert r.status_code == 403
    r = client.post(
        "/api/run/next-part-id", json={"part_id": "B-2"}, headers={"x-csrf-token": csrf}
    )
    assert r.status_code == 200
    r = client.post(
        "/api/run/next-part-id",
        json={},
        headers={"x-csrf-token": csrf, "sec-fetch-site": "cross-site"},
    )
    assert r.status_code == 403 and "cross-site" in r.json()["detail"]
    # sign out ends the session
    r = client.post("/logout", headers={"x-csrf-token": csrf}, follow_redirects=False)
    assert r.status_code == 303 and "Max-Age=0" in r.headers["set-cookie"]
    assert client.get("/api/session").status_code == 401
    # ten wrong tokens from one client, then even the right one waits
    for _ in range(10):
        client.post("/login", data={"token": "lfo_guess"}, headers=origin)
    r = client.post("/login", data={"token": tokens["operator"]}, headers=origin)
    assert r.status_code == 429
    log = AuditLog(data).tail(10_000)
    refused = [e for e in log if e["action"] == "auth.login" and e["outcome"] == "refused"]
    assert len(refused) >= 11
    assert any(e["action"] == "auth.login" and e["outcome"] == "ok" for e in log)
    assert any(e["action"] == "csrf" for e in log)


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """A station on 127.0.0.1 (no tokens)."""
    data = tmp_path_factory.mktemp("local") / "station"
    app = create_app(station_config(data, max_upload_bytes=200_000, max_upload_files=3))
    return app, data


def test_local_station_refuses_cross_site_requests_and_foreign_hosts(local):
    app, data = local
    plain = TestClient(app, base_url=LOCAL)
    # a local program: JSON without a session is fine
    r = plain.post("/api/run/next-part-id", json={"part_id": "C-3"})
    assert r.status_code == 200
    # a page of another site cannot post a form, nor JSON with its Origin
    r = plain.post("/api/run/next-part-id", data={"part_id": "evil"})
    assert r.status_code == 403 and "application/json" in r.json()["detail"]
    r = plain.post("/api/run/stop", headers={"origin": "http://evil.example"}, json={})
    assert r.status_code == 403
    r = plain.post("/api/run/stop", headers={"origin": "null"}, json={})
    assert r.status_code == 403
    # DNS rebinding: a page at evil.example resolving to 127.0.0.1
    for host in ("evil.example", "evil.example:8080", "127.0.0.1.evil.example", "10.0.0.1"):
        r = plain.get("/api/results", headers={"host": host})
        assert r.status_code == 400 and "not this station" in r.json()["detail"], host
    for host in ("127.0.0.1:8080", "localhost:8080", "[::1]:8080", "localhost"):
        assert plain.get("/api/results", headers={"host": host}).status_code == 200, host
    # without authentication a bearer header is ignored: the request is the local engineer
    r = plain.get("/api/session", headers={"authorization": "Bearer whatever"})
    assert r.status_code == 200 and r.json()["who"] == "engineer:local"
    # a page gets a session and must send its CSRF token
    page = browser_client(app)
    assert page.post("/api/run/next-part-id", json={}).status_code == 200
    r = page.post("/api/run/next-part-id", json={}, headers={"x-csrf-token": "wrong"})
    assert r.status_code == 403
    entries = AuditLog(data).tail(100)
    assert any(e["action"] == "csrf" and "evil.example" in e["details"]["reason"] for e in entries)


def test_security_headers_static_files_and_websockets(local):
    app, _data = local
    client = browser_client(app)
    for path in ("/run", "/api/results", "/static/app.css"):
        r = client.get(path, headers={"accept": "text/html"})
        assert r.status_code == 200, path
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["x-frame-options"] == "DENY"
        assert r.headers["referrer-policy"] == "same-origin"
        csp = r.headers["content-security-policy"]
        assert "default-src 'self'" in csp and "frame-ancestors 'none'" in csp
        assert "http:" not in csp and "https:" not in csp
    page = client.get("/run", headers={"accept": "text/html"}).text
    assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>\s*\S", page)  # no inline script code
    assert not re.search(r"(src|href)=\"(https?:)?//", page)  # nothing from another site
    for bad in (
        "/static/../pyproject.toml",
        "/static/%2e%2e%2fapp.py",
        "/static/app.py",
        "/static/..%2f..%2fpyproject.toml",
        "/static/nothing.js",
    ):
        assert client.get(bad).status_code == 404, bad
    versioned = client.get("/static/app.css?v=" + app.state.assets["app.css"].version)
    assert "immutable" in versioned.headers["cache-control"]
    etag = versioned.headers["etag"]
    assert client.get("/static/app.css", headers={"if-none-match": etag}).status_code == 304
    js = client.get("/static/plotly-gl3d.min.js", headers={"accept-encoding": "gzip"})
    assert js.status_code == 200 and js.headers["content-encoding"] == "gzip"
    assert js.content.startswith(b"/**\n* plotly.js (gl3d")  # decoded by the client
    with pytest.raises(Exception):  # noqa: B017  (the guard closes the handshake)
        with client.websocket_connect("/api/events"):
            pass


def test_body_and_upload_limits(local):
    app, _data = local
    client = browser_client(app)
    big = b"x" * 300_000
    r = client.post(
        "/api/run/next-part-id", content=big, headers={"content-type": "application/json"}
    )
    assert r.status_code == 413 and "larger than" in r.json()["detail"]

    def chunks():
        for _ in range(30):
            yield b"y" * 10_000

    r = client.post(
        "/api/run/next-part-id", content=chunks(), headers={"content-type": "application/json"}
    )
    assert r.status_code == 413  # no Content-Length: counted while streaming
    r = client.post("/api/calibrate/camera", files={"files": ("a.png", b"not an image")})
    assert r.status_code == 400 and "not a PNG, JPEG, TIFF or BMP" in r.json()["detail"]
    many = [("files", (f"{k}.png", b"\x89PNG\r\n\x1a\n")) for k in range(4)]
    r = client.post("/api/calibrate/camera", files=many)
    assert r.status_code == 400 and "at most 3 photos" in r.json()["detail"]
    # a decompression bomb: a tiny PNG that claims 100 000 x 100 000 pixels
    import struct
    import zlib

    def chunk(kind: bytes, payload: bytes) -> bytes:
        body = kind + payload
        return struct.pack(">I", len(payload)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", 100_000, 100_000, 8, 0, 0, 0, 0)
    bomb = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IEND", b"")
    r = client.post("/api/calibrate/camera", files={"files": ("bomb.png", bomb)})
    assert r.status_code == 400 and "million pixels" in r.json()["detail"]
    assert not list((_data / "uploads").iterdir())  # nothing left behind


def test_stored_paths_outside_the_data_folder_are_never_served(local, tmp_path):
    app, data = local
    from lumiform.inspect import InspectionResult, parse_recipe
    from lumiform.store import open_store
    from web_support import TEST_RECIPE

    recipe = parse_recipe(TEST_RECIPE)
    result = InspectionResult("PASS", recipe.name, recipe.content_hash, (), {}, ())
    secret = tmp_path / "secret.html"
    secret.write_text("<p>secret</p>")
    (data / "reports").mkdir(exist_ok=True)
    (data / "reports" / "link.html").symlink_to(secret)
    (data / "scans").mkdir(exist_ok=True)
    with open_store(data / "lumiform-results.db") as store:
        ids = [
            store.add(result, part_id=f"X{k}", report_path=path, scan_path=scan)
            for k, (path, scan) in enumerate(
                [
                    ("../secret.html", "scans/../../x"),
                    (str(secret), "/etc"),
                    ("reports/link.html", "scans/..%2f"),
                    ("reports/../../secret.html", "scans/x/../../y"),
                ]
            )
        ]
    # a part's pictures folder that is a link out of the data folder
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "height.png").write_bytes(b"\x89PNG secret")
    (data / "previews").mkdir(exist_ok=True)
    (data / "previews" / str(ids[0])).symlink_to(outside, target_is_directory=True)
    client = browser_client(app)
    for row_id in ids:
        r = client.get(f"/results/{row_id}/report", headers={"accept": "text/html"})
        assert r.status_code == 404 and "secret" not in r.text, row_id
        for name in ("height.png", "overlay.json"):
            assert client.get(f"/api/results/{row_id}/pictures/{name}").status_code == 404
    assert client.get("/api/results/99999999/pictures/height.png").status_code == 404
    assert client.get("/api/results/1/pictures/passwd").status_code == 422
