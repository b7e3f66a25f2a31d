"""The request guard: one ASGI middleware every request passes before any route.

In order, for every HTTP request (WebSocket connections are refused):

1. **Host** — listening on loopback, the ``Host`` header must name loopback
   (``127.0.0.1``, ``localhost``, ``[::1]``): a page of another site cannot
   reach the station by DNS rebinding (400 otherwise).
2. **Size** — a body larger than the limit is refused with 413, by its
   ``Content-Length`` or, without one, as soon as the streamed bytes pass it.
3. **Who** — ``Authorization: Bearer <token>``, else the session cookie. With
   authentication on, a request that has neither is refused with 401 — the
   sign-in page for a browser's page request, JSON otherwise — except the
   sign-in page itself. A wrong token is 401 too. Without authentication
   (Authorization headers are then ignored)
   every request is the local engineer, and a browser's page request gets a
   session (for its CSRF token).
4. **Cross-site** — a state-changing request (POST, PUT, PATCH, DELETE) whose
   ``Sec-Fetch-Site`` is ``cross-site`` / ``same-site`` (browsers set it and
   pages cannot), or, without that header, whose ``Origin`` is not this server,
   is refused (403, logged). One that rides on the session
   cookie must carry the session's ``X-CSRF-Token``; one with neither cookie
   nor bearer token (a local program, no authentication) must be
   ``application/json``, which no other site's page can send without asking
   first (CORS, which the station never allows).

Roles are checked by the routes (:func:`lumiform.station.web.api.require`).
Every response gets ``nosniff``, ``DENY`` framing, a ``same-origin`` referrer
policy, a strict Content-Security-Policy unless the route set its own, and
``no-store`` unless the route set its own caching.
"""

from __future__ import annotations

import hmac
import html
import json
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import quote

from lumiform.station.web.audit import AuditLog
from lumiform.station.web.auth import LOCAL, LoginThrottle, Principal, Sessions, TokenFile

__all__ = ["APP_CSP", "AuthContext", "Guard", "login_page"]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

#: The Content-Security-Policy of the application's pages: nothing from elsewhere.
#: plotly.js compiles its WebGL code with ``new Function`` ('unsafe-eval') and sets
#: inline styles ('unsafe-inline' styles; scripts are never inline).
APP_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-eval'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors 'none'"
)

_LOGIN_CSP = (
    "default-src 'none'; style-src 'unsafe-inline'; form-action 'self'; base-uri 'none'; "
    "frame-ancestors 'none'"
)

_UNSAFE = frozenset({"POST", "PUT", "PATCH", "DELETE"})
_PUBLIC = frozenset({("GET", "/login"), ("HEAD", "/login"), ("POST", "/login")})
_LOOPBACK_NAMES = frozenset({"127.0.0.1", "localhost", "[::1]", "::1"})


class _BodyTooLargeError(Exception):
    pass


@dataclass
class AuthContext:
    """What the guard and the sign-in routes share.

    Attributes
    ----------
    required : bool
        Authentication on.
    tokens : TokenFile
    sessions : Sessions
    throttle : LoginThrottle
    audit : AuditLog
    cookie_name : str
        The session cookie (its name holds the port: cookies do not).
    loopback : bool
        Listening on loopback (the Host check applies).
    max_body_bytes : int
    """

    required: bool
    tokens: TokenFile
    sessions: Sessions
    throttle: LoginThrottle
    audit: AuditLog
    cookie_name: str
    loopback: bool
    max_body_bytes: int

    def session_cookie(self, value: str, *, secure: bool) -> str:
        """The ``Set-Cookie`` value of a session."""
        flags = "; HttpOnly; SameSite=Strict; Path=/"
        return f"{self.cookie_name}={value}{flags}{'; Secure' if secure else ''}"

    def clear_cookie(self) -> str:
        """The ``Set-Cookie`` value that signs a browser out."""
        return f"{self.cookie_name}=; Max-Age=0; HttpOnly; SameSite=Strict; Path=/"


_LOGIN_STYLE = (
    "body{font-family:system-ui,sans-serif;background:#1d232b;color:#eef;display:flex;"
    "align-items:center;justify-content:center;height:100vh;margin:0}"
    "form{background:#fff;color:#1d1d1f;padding:28px 32px;border-radius:10px;width:360px}"
    "h1{font-size:1.3em;margin:0 0 12px}input{width:100%;box-sizing:border-box;padding:8px;"
    "font-size:1em;margin:8px 0 14px}button{padding:8px 18px;font-size:1em}"
    ".msg{color:#c4161c;margin:0 0 8px}.meta{color:#555;font-size:.9em}"
)


def login_page(*, next_path: str = "/", message: str = "") -> str:
    """The sign-in page (no scripts, no external files)."""
    note = f'<p class="msg" id="login-message">{html.escape(message)}</p>' if message else ""
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        "<title>lumiform station — sign in</title>"
        f"<style>{_LOGIN_STYLE}</style></head><body>"
        '<form method="post" action="/login"><h1>lumiform station</h1>'
        f"{note}"
        '<label for="token">Operator or engineer token</label>'
        '<input id="token" name="token" type="password" autocomplete="off" autofocus required>'
        f'<input type="hidden" name="next" value="{html.escape(next_path, quote=True)}">'
        '<button type="submit" id="sign-in">Sign in</button>'
        '<p class="meta">The tokens were printed once when the station first started '
        "beyond this machine.</p></form></body></html>"
    )


def _client(scope: Scope) -> str:
    client = scope.get("client")
    return str(client[0]) if client else ""


def _wants_html(scope: Scope, headers: dict[str, str]) -> bool:
    path = scope.get("path", "")
    if path.startswith("/api/") or path == "/api" or path.startswith("/static/"):
        return False
    return scope.get("method") in ("GET", "HEAD") and "text/html" in headers.get("accept", "")


def _host_name(host: str) -> str:
    host = host.strip().lower()
    if host.startswith("["):
        return host[: host.find("]") + 1] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class Guard:
    """The ASGI middleware described in the module documentation."""

    def __init__(self, app: ASGIApp, *, context: AuthContext) -> None:
        self.app = app
        self.ctx = context

    async def _respond(
        self,
        send: Send,
        status: int,
        message: str,
        *,
        as_html: bool = False,
        body_html: str | None = None,
        headers: list[tuple[bytes, bytes]] | None = None,
    ) -> None:
        if as_html:
            body = (body_html or f"<!DOCTYPE html><p>{html.escape(message)}</p>").encode()
            kind = b"text/html; charset=utf-8"
        else:
            body = json.dumps({"detail": message}).encode()
            kind = b"application/json"
        out = [
            (b"content-type", kind),
            (b"content-length", str(len(body)).encode()),
            (b"cache-control", b"no-store"),
            (b"x-content-type-options", b"nosniff"),
            (b"x-frame-options", b"DENY"),
            (b"referrer-policy", b"same-origin"),
            (b"content-security-policy", _LOGIN_CSP.encode()),
            *(headers or []),
        ]
        await send({"type": "http.response.start", "status": status, "headers": out})
        await send({"type": "http.response.body", "body": body})

    def _refused(self, action: str, scope: Scope, why: str, who: str = "anonymous") -> None:
        self.ctx.audit.record(
            action,
            who=who,
            client=_client(scope),
            target=f"{scope.get('method')} {scope.get('path')}",
            outcome="refused",
            details={"reason": why},
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check one request, then pass it on (see the module documentation)."""
        if scope["type"] == "lifespan":
            await self.app(scope, receive, send)
            return
        if scope["type"] != "http":  # no WebSockets: the event stream is server-sent events
            await send({"type": "websocket.close", "code": 1008})
            return
        ctx = self.ctx
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        method = scope["method"]
        path = scope["path"]
        as_html = _wants_html(scope, headers)

        # 1. Host
        host = headers.get("host", "")
        if ctx.loopback and _host_name(host) not in _LOOPBACK_NAMES:
            await self._respond(
                send, 400, f"host {host!r} is not this station (it listens on loopback only)."
            )
            return

        # 2. size, by the declared length
        length = headers.get("content-length")
        if length is not None:
            try:
                declared = int(length)
            except ValueError:
                await self._respond(send, 400, "malformed Content-Length.")
                return
            if declared > ctx.max_body_bytes:
                await self._respond(send, 413, self._too_large())
                return

        # 3. who
        principal: Principal | None = None
        session = None
        auth = headers.get("authorization", "") if ctx.required else ""
        if auth:
            scheme, _, token = auth.partition(" ")
            principal = ctx.tokens.verify(token.strip()) if scheme.lower() == "bearer" else None
            if principal is None:
                self._refused("auth.token", scope, "a wrong or malformed bearer token")
                await self._respond(
                    send,
                    401,
                    "the token is not valid for this station.",
                    headers=[(b"www-authenticate", b"Bearer")],
                )
                return
        else:
            cookie = SimpleCookie()
            try:
                cookie.load(headers.get("cookie", ""))
            except Exception:  # a malformed cookie header is no session
                cookie = SimpleCookie()
            morsel = cookie.get(ctx.cookie_name)
            session = ctx.sessions.get(morsel.value if morsel is not None else None)
            if session is not None:
                principal = session.principal
        public = (method, path) in _PUBLIC
        new_session = None
        if principal is None and not public:
            if ctx.required:
                if as_html:
                    target = path + (
                        "?" + scope["query_string"].decode() if scope.get("query_string") else ""
                    )
                    page = login_page(next_path=quote(target, safe="/?=&"))
                    await self._respond(send, 401, "", as_html=True, body_html=page)
                else:
                    await self._respond(
                        send,
                        401,
                        "this station needs a token: send 'Authorization: Bearer "
                        "<token>' or sign in on /login.",
                        headers=[(b"www-authenticate", b"Bearer")],
                    )
                return
            principal = LOCAL
            if as_html:  # a page: open a session so that it gets a CSRF token
                new_session = session = ctx.sessions.new(LOCAL)

        # 4. cross-site
        if method in _UNSAFE:
            why = self._cross_site(scope, headers, session, principal)
            if why is not None:
                self._refused("csrf", scope, why, who=principal.who if principal else "anonymous")
                await self._respond(send, 403, f"refused: {why}.")
                return

        state = scope.setdefault("state", {})
        state["principal"] = principal
        state["session"] = session
        secure = scope.get("scheme") == "https"

        async def guarded_send(message: Message) -> None:
            if too_large[0]:  # the app answered a body it could not read: say why instead
                if message["type"] == "http.response.start" and not started[0]:
                    started[0] = True
                    await self._respond(send, 413, self._too_large())
                return
            if message["type"] == "http.response.start":
                out = list(message.get("headers", []))
                names = {k.lower() for k, _ in out}
                if b"content-security-policy" not in names:
                    out.append((b"content-security-policy", APP_CSP.encode()))
                if b"cache-control" not in names:
                    out.append((b"cache-control", b"no-store"))
                out += [
                    (b"x-content-type-options", b"nosniff"),
                    (b"x-frame-options", b"DENY"),
                    (b"referrer-policy", b"same-origin"),
                    (b"cross-origin-opener-policy", b"same-origin"),
                    (b"cross-origin-resource-policy", b"same-origin"),
                ]
                if new_session is not None:
                    cookie = ctx.session_cookie(new_session.id, secure=secure)
                    out.append((b"set-cookie", cookie.encode()))
                message = {**message, "headers": out}
                started[0] = True
            await send(message)

        started = [False]
        too_large = [False]
        received = [0]

        async def counted_receive() -> Message:
            message = await receive()
            if message["type"] == "http.request":
                received[0] += len(message.get("body", b""))
                if received[0] > ctx.max_body_bytes:
                    too_large[0] = True
                    raise _BodyTooLargeError
            return message

        try:
            await self.app(scope, counted_receive, guarded_send)
        except _BodyTooLargeError:
            pass
        if too_large[0] and not started[0]:
            await self._respond(send, 413, self._too_large())

    def _too_large(self) -> str:
        mb = self.ctx.max_body_bytes / 1e6
        return f"the request is larger than this station accepts ({mb:.1f} MB)."

    def _cross_site(
        self, scope: Scope, headers: dict[str, str], session: Any, principal: Principal | None
    ) -> str | None:
        """Why a state-changing request is refused as cross-site, or None."""
        fetch_site = headers.get("sec-fetch-site")
        if fetch_site is not None and fetch_site not in ("same-origin", "none"):
            return f"a {fetch_site} request (Sec-Fetch-Site)"
        origin = headers.get("origin")
        # a browser that says same-origin is believed (it sends "Origin: null" for a form
        # posted from a page whose referrer policy hides it); without it, Origin decides
        if origin is not None and fetch_site is None:
            expected = f"{scope.get('scheme', 'http')}://{headers.get('host', '')}".lower()
            if origin.lower() != expected:
                return f"the request comes from {origin!r}, not from this station"
        if (scope["method"], scope["path"]) in _PUBLIC:
            return None
        if principal is not None and principal.via == "bearer":
            return None
        if session is not None:
            sent = headers.get("x-csrf-token", "")
            if not sent or not hmac.compare_digest(sent, session.csrf):
                return "the page's CSRF token is missing or wrong (reload the page)"
            return None
        kind = headers.get("content-type", "").split(";", 1)[0].strip().lower()
        if kind != "application/json":
            return "a state-changing request without a session or token must be application/json"
        return None
