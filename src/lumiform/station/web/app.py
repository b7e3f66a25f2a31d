"""The station's web application: :func:`create_app` builds it from a :class:`ServeConfig`.

Pages are rendered on the server (Jinja2, escaped) with a little JavaScript
of the application's own; every file a page loads is served by the
application from the package (``/static/…``, a fixed list, no path from the
request reaches the disk), so the station works on a plant network without
internet. The plotting library is the plotly.js bundle the reports use
(:data:`lumiform.report.interactive.PLOTLY_BUNDLE`), sent gzip-compressed and
cached by the browser for a year under a name that holds its hash.

Pages: **Run** (``/run``), **Live** (``/live``), **Teach** (``/teach``),
**Calibrate** (``/calibrate``), **Results** (``/results``, each part at
``/results/{id}`` and its report at ``/results/{id}/report``), the sign-in
page (``/login``). The JSON API is :mod:`~lumiform.station.web.api` and
:mod:`~lumiform.station.web.api_setup`; the request guard
:mod:`~lumiform.station.web.guard` stands in front of all of it.
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
from collections.abc import AsyncIterator
from dataclasses import dataclass
from importlib import resources
from typing import Annotated, Any
from urllib.parse import unquote

import jinja2
from fastapi import FastAPI, Form, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from lumiform import __version__
from lumiform.errors import CalibrationError, DeviceError, InputError
from lumiform.station.web import api, api_setup, api_teach
from lumiform.station.web.api import Operator, StationDep, client_of
from lumiform.station.web.audit import AuditLog
from lumiform.station.web.auth import LoginThrottle, Sessions, TokenFile
from lumiform.station.web.config import ServeConfig, is_loopback
from lumiform.station.web.events import EventHub
from lumiform.station.web.guard import AuthContext, Guard, login_page
from lumiform.station.web.station import StationBusyError, WebStation

__all__ = ["PLOTLY_ASSET", "StaticAsset", "create_app"]

_TYPES = {
    ".css": "text/css; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".svg": "image/svg+xml",
    ".png": "image/png",
}

#: The name the plotting library is served under (``/static/<name>``).
PLOTLY_ASSET = "plotly-gl3d.min.js"

PAGES = (
    ("run", "Run"),
    ("live", "Live"),
    ("teach", "Teach"),
    ("calibrate", "Calibrate"),
    ("results", "Results"),
)


@dataclass(frozen=True)
class StaticAsset:
    """One file the application serves: its bytes, type and version."""

    body: bytes
    media_type: str
    etag: str
    gzipped: bool = False

    @property
    def version(self) -> str:
        """Short hash used in the URL (``?v=…``), so a new version is fetched anew."""
        return self.etag.strip('"')[:12]


def _load_assets() -> dict[str, StaticAsset]:
    from lumiform.report.interactive import plotly_bundle_gz

    assets: dict[str, StaticAsset] = {}
    folder = resources.files("lumiform.station.web").joinpath("static")
    for entry in folder.iterdir():
        suffix = "." + entry.name.rsplit(".", 1)[-1] if "." in entry.name else ""
        if entry.is_file() and suffix in _TYPES:
            body = entry.read_bytes()
            assets[entry.name] = StaticAsset(
                body, _TYPES[suffix], '"' + hashlib.sha256(body).hexdigest()[:32] + '"'
            )
    packed = plotly_bundle_gz()
    digest = hashlib.sha256(gzip.decompress(packed)).hexdigest()
    assets[PLOTLY_ASSET] = StaticAsset(packed, _TYPES[".js"], f'"{digest[:32]}"', gzipped=True)
    return assets


def _templates() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.PackageLoader("lumiform.station.web", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
    )


def _wants_html(request: Request) -> bool:
    path = request.url.path
    return not path.startswith(("/api/", "/static/")) and request.method in ("GET", "HEAD")


def create_app(config: ServeConfig, *, auth: AuthContext | None = None) -> FastAPI:
    """The station's application (see the module documentation).

    Parameters
    ----------
    config : ServeConfig
        The data folder is created if missing. With authentication on, the
        tokens must exist already (``lumiform serve`` makes them on the first
        start and prints them; :meth:`TokenFile.create`).
    auth : AuthContext, optional
        Shared sign-in state (tests); made from `config` by default.

    Returns
    -------
    fastapi.FastAPI
        An ASGI application; ``uvicorn.run(app, host=…, port=…)`` serves it.

    Raises
    ------
    InputError
        A bad data folder, recipe or store, or authentication on without tokens.
    """
    config = config.prepare()
    audit = AuditLog(config.data_dir)
    if auth is None:
        tokens = TokenFile(config.data_dir)
        if config.auth_required:
            if not tokens.exists():
                raise InputError(
                    f"authentication is on ({config.host} is not loopback) but "
                    f"{tokens.path} holds no tokens; `lumiform serve` makes them on its first "
                    "start beyond 127.0.0.1."
                )
            tokens.load()
        auth = AuthContext(
            required=config.auth_required,
            tokens=tokens,
            sessions=Sessions(idle_s=config.session_idle_s),
            throttle=LoginThrottle(),
            audit=audit,
            cookie_name=f"lumiform_session_{config.port}",
            loopback=is_loopback(config.host),
            max_body_bytes=config.max_upload_bytes,
        )
    hub = EventHub()
    station = WebStation(config, hub=hub, audit=audit)
    assets = _load_assets()
    templates = _templates()

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        yield
        station.close()

    app = FastAPI(
        title="lumiform station",
        version=__version__,
        description=(
            "The HTTP API of a lumiform inspection station: run parts, read results, "
            "recipes and the rig, follow the event stream. Beyond 127.0.0.1 every request "
            "needs `Authorization: Bearer <token>` (operator or engineer)."
        ),
        openapi_url="/api/openapi.json",
        docs_url=None,  # Swagger UI would load its scripts from a CDN
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.station = station
    app.state.auth = auth
    app.state.assets = assets
    app.include_router(api.router)
    app.include_router(api_setup.router)
    app.include_router(api_teach.router)
    _install_errors(app, templates)
    _install_pages(app, templates, assets)
    app.add_middleware(Guard, context=auth)
    return app


# ---------------------------------------------------------------------- errors


def _error_page(templates: jinja2.Environment, status: int, message: str) -> HTMLResponse:
    page = templates.get_template("error.html").render(status=status, message=message)
    return HTMLResponse(page, status_code=status)


def _install_errors(app: FastAPI, templates: jinja2.Environment) -> None:
    def answer(request: Request, status: int, message: str) -> Response:
        if _wants_html(request):
            return _error_page(templates, status, message)
        return JSONResponse({"detail": message}, status_code=status)

    @app.exception_handler(StationBusyError)
    async def busy(request: Request, err: StationBusyError) -> Response:
        return answer(request, 409, str(err))

    @app.exception_handler(InputError)
    async def bad_input(request: Request, err: InputError) -> Response:
        return answer(request, 400, str(err))

    @app.exception_handler(CalibrationError)
    async def bad_calibration(request: Request, err: CalibrationError) -> Response:
        return answer(request, 400, str(err))

    @app.exception_handler(DeviceError)
    async def device(request: Request, err: DeviceError) -> Response:
        return answer(request, 409, f"the rig failed: {err}")

    @app.exception_handler(HTTPException)
    async def http_error(request: Request, err: HTTPException) -> Response:
        if _wants_html(request):
            return _error_page(templates, err.status_code, str(err.detail))
        return JSONResponse(
            {"detail": str(err.detail)}, status_code=err.status_code, headers=err.headers
        )

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, err: RequestValidationError) -> Response:
        if _wants_html(request):
            return _error_page(templates, 422, "the request's parameters are not valid.")
        from fastapi.encoders import jsonable_encoder

        return JSONResponse({"detail": jsonable_encoder(err.errors())}, status_code=422)


# ---------------------------------------------------------------------- pages


def _install_pages(
    app: FastAPI, templates: jinja2.Environment, assets: dict[str, StaticAsset]
) -> None:
    def static_url(name: str) -> str:
        return f"/static/{name}?v={assets[name].version}"

    def render(request: Request, name: str, principal: Any, **context: Any) -> HTMLResponse:
        session = request.scope.get("state", {}).get("session")
        station: WebStation = request.app.state.station
        page = templates.get_template(f"{name}.html").render(
            page=name,
            pages=PAGES,
            principal=principal,
            auth_required=request.app.state.auth.required,
            csrf_token=session.csrf if session is not None else "",
            static_url=static_url,
            plotly_url=static_url(PLOTLY_ASSET),
            station_name=station.rig_status()["name"],
            recipe=station.recipe_info(),
            version=__version__,
            **context,
        )
        return HTMLResponse(page)

    @app.get("/", include_in_schema=False)
    def home() -> RedirectResponse:
        return RedirectResponse("/run", status_code=303)

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon(_: Operator) -> Response:  # what browsers ask for on pages without a link
        icon = assets["favicon.svg"]
        return Response(icon.body, media_type=icon.media_type, headers={"etag": icon.etag})

    @app.get("/run", include_in_schema=False)
    def run_page(request: Request, principal: Operator) -> HTMLResponse:
        return render(request, "run", principal)

    @app.get("/live", include_in_schema=False)
    def live_page(request: Request, principal: Operator) -> HTMLResponse:
        return render(request, "live", principal)

    @app.get("/teach", include_in_schema=False)
    def teach_page(request: Request, principal: Operator) -> HTMLResponse:
        return render(request, "teach", principal)

    @app.get("/calibrate", include_in_schema=False)
    def calibrate_page(request: Request, principal: Operator) -> HTMLResponse:
        return render(request, "calibrate", principal)

    @app.get("/results", include_in_schema=False)
    def results_page(request: Request, principal: Operator) -> HTMLResponse:
        return render(request, "results", principal)

    @app.get("/results/{row_id}", include_in_schema=False)
    def result_page(
        request: Request, row_id: int, station: StationDep, principal: Operator
    ) -> HTMLResponse:
        from lumiform.station.web.station import part_summary

        with station.store(readonly=True) as store:
            row = api._row(store, row_id)
        summary = part_summary(row, folder=station.folder)
        return render(
            request,
            "result",
            principal,
            row=row.to_dict(),
            summary=summary,
            pending=station.report_pending(row_id),
        )

    @app.get("/results/{row_id}/report", include_in_schema=False)
    def report_page(row_id: int, station: StationDep, _: Operator) -> HTMLResponse:
        from lumiform.report.html import SERVED_CSP, relink_plotly

        with station.store(readonly=True) as store:
            row = api._row(store, row_id)
        if not row.report_path:
            raise HTTPException(404, f"inspection {row_id} has no report.")
        if station.report_pending(row_id):
            raise HTTPException(404, f"the report of inspection {row_id} is being written.")
        try:
            data = station.folder.read_bytes(row.report_path, max_bytes=256 << 20)
        except InputError:
            raise HTTPException(404, f"the report of inspection {row_id} is not there.") from None
        page = relink_plotly(data.decode("utf-8", errors="replace"), static_url(PLOTLY_ASSET))
        return HTMLResponse(page, headers={"content-security-policy": SERVED_CSP})

    @app.get("/static/{name}", include_in_schema=False)
    def static(request: Request, name: str, _: Operator) -> Response:
        asset = assets.get(name)
        if asset is None:
            raise HTTPException(404, "no such file.")
        versioned = request.query_params.get("v") == asset.version
        headers = {
            "etag": asset.etag,
            "cache-control": "public, max-age=31536000, immutable" if versioned else "no-cache",
            "vary": "accept-encoding",
        }
        if request.headers.get("if-none-match") == asset.etag:
            return Response(status_code=304, headers=headers)
        body = asset.body
        if asset.gzipped:
            if "gzip" in request.headers.get("accept-encoding", ""):
                headers["content-encoding"] = "gzip"
            else:
                body = gzip.decompress(body)
        return Response(body, media_type=asset.media_type, headers=headers)

    # ------------------------------------------------------------------ sign-in

    @app.get("/login", include_in_schema=False)
    def login_form(request: Request) -> HTMLResponse:
        if not request.app.state.auth.required:
            return HTMLResponse(login_page(message="This station asks for no token (127.0.0.1)."))
        return HTMLResponse(login_page(next_path=_safe_next(request.query_params.get("next"))))

    @app.post("/login", include_in_schema=False)
    def login(
        request: Request,
        token: Annotated[str, Form(max_length=200)] = "",
        next: Annotated[str, Form(max_length=500)] = "/",
    ) -> Response:
        ctx: AuthContext = request.app.state.auth
        client = client_of(request)
        if not ctx.required:
            return RedirectResponse(_safe_next(next), status_code=303)

        def refused(reason: str) -> None:
            ctx.audit.record(
                "auth.login",
                who="anonymous",
                client=client,
                outcome="refused",
                details={"reason": reason},
            )

        if ctx.throttle.blocked(client):
            refused("too many wrong tokens")
            return HTMLResponse(
                login_page(message="Too many wrong tokens; wait a few minutes."), status_code=429
            )
        principal = ctx.tokens.verify(token.strip())
        if principal is None:
            ctx.throttle.failed(client)
            refused("wrong token")
            return HTMLResponse(
                login_page(next_path=_safe_next(next), message="That token is not valid here."),
                status_code=401,
            )
        session = ctx.sessions.new(principal)
        ctx.audit.record("auth.login", who=principal.who, client=client)
        response = RedirectResponse(_safe_next(next), status_code=303)
        response.headers.append(
            "set-cookie", ctx.session_cookie(session.id, secure=request.url.scheme == "https")
        )
        return response

    @app.post("/logout", include_in_schema=False)
    def logout(request: Request, principal: Operator) -> Response:
        ctx: AuthContext = request.app.state.auth
        session = request.scope.get("state", {}).get("session")
        if session is not None:
            ctx.sessions.drop(session.id)
        ctx.audit.record("auth.logout", who=principal.who, client=client_of(request))
        response = RedirectResponse("/login" if ctx.required else "/run", status_code=303)
        response.headers.append("set-cookie", ctx.clear_cookie())
        return response


def _safe_next(target: str | None) -> str:
    """A local path to go to after signing in (never another site)."""
    text = unquote(target or "/")
    if not text.startswith("/") or text.startswith("//") or "\\" in text or "\n" in text:
        return "/"
    return text if len(text) < 500 else "/"
