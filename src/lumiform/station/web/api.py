"""The HTTP API under ``/api``: what the pages use and what a line controller or MES calls.

Reading needs the operator role, running parts too; changing the station's
set-up (camera settings, calibrations, recipes) needs the engineer role.
Every change is written to the audit log before it is answered. The schema is
at ``/api/openapi.json`` (browsable at ``/api/docs``).

* ``GET /api/session`` — who the request acts as, and the CSRF token of a page;
* ``GET /api/station`` — the Run page's state: run loop, counters, last parts;
* ``POST /api/inspect`` — inspect one part now; ``POST /api/run/start|stop``;
* ``GET /api/results`` (filters, pages), ``/api/results/{id}``, its pictures,
  ``/api/results/export.csv``, ``/api/results/summary`` (Cp, Cpk),
  ``/api/results/trend``;
* ``GET /api/recipes`` — the recipe in use and the versions in the store;
* ``GET /api/rig`` — the rig; ``GET /api/events`` — server-sent events
  (``verdict``, ``run``, ``report``, ``change``);
* ``GET /api/audit`` — the audit log (engineer).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request
from fastapi.responses import Response, StreamingResponse

from lumiform.errors import InputError
from lumiform.station.web import models
from lumiform.station.web.auth import Principal
from lumiform.station.web.station import WebStation, part_summary

__all__ = ["Engineer", "Operator", "client_of", "get_station", "require", "router"]


# ---------------------------------------------------------------------- dependencies


def _principal(request: Request) -> Principal:
    principal = request.scope.get("state", {}).get("principal")
    if principal is None:  # the guard lets only the sign-in page through without one
        raise HTTPException(401, "this station needs a token.")
    return principal


def require(role: str) -> Callable[[Principal], Principal]:
    """A dependency that refuses (403) a principal weaker than `role`."""

    def check(principal: Annotated[Principal, Depends(_principal)]) -> Principal:
        if not principal.allows(role):
            raise HTTPException(
                403, f"this needs the {role} token; this request is signed in as {principal.role}."
            )
        return principal

    return check


Operator = Annotated[Principal, Depends(require("operator"))]
Engineer = Annotated[Principal, Depends(require("engineer"))]


def get_station(request: Request) -> WebStation:
    """The station of the application."""
    return request.app.state.station


StationDep = Annotated[WebStation, Depends(get_station)]


def client_of(request: Request) -> str:
    """The client's address, for the audit log."""
    return request.client.host if request.client else ""


def _audit(
    request: Request, principal: Principal, action: str, target: str = "", **details: Any
) -> None:
    get_station(request).audit.record(
        action, who=principal.who, client=client_of(request), target=target, details=details
    )


router = APIRouter(prefix="/api", responses=models.ERRORS)


# ---------------------------------------------------------------------- session, station


@router.get("/session", response_model=models.SessionInfo, tags=["station"])
def session_info(request: Request, principal: Operator) -> dict[str, Any]:
    """Who this request acts as, and the CSRF token of a browser session."""
    session = request.scope.get("state", {}).get("session")
    return {
        "role": principal.role,
        "who": principal.who,
        "auth_required": request.app.state.auth.required,
        "csrf_token": session.csrf if session is not None else None,
    }


@router.get("/station", response_model=models.StationSnapshot, tags=["station"])
def station_snapshot(station: StationDep, _: Operator) -> dict[str, Any]:
    """The run loop, the yield counters, the last 20 parts and the recipe in use."""
    return station.snapshot()


@router.get("/rig", tags=["station"])
def rig_status(station: StationDep, _: Operator) -> dict[str, Any]:
    """The rig: name, modality, camera, lights, whether it is busy."""
    return station.rig_status()


@router.get("/recipes", response_model=models.RecipeInfo, tags=["recipes"])
def recipes(station: StationDep, _: Operator) -> dict[str, Any]:
    """The recipe in use, its archived versions, and every version (hash) the store holds."""
    info = station.recipe_info()
    info["archived"] = station.recipe_versions()
    with station.store() as store:
        rows = _recipe_versions(store)
    info["versions"] = [
        {"name": name, "hash": h, "parts": n, "current": h == info["hash"]} for h, name, n in rows
    ]
    return info


def _recipe_versions(store: Any) -> list[tuple[str, str, int]]:
    """(hash, name, parts) of every recipe version in the store, most used first."""
    fetch = getattr(store, "_fetch", None)
    if fetch is None:  # pragma: no cover - every lumiform store has it
        return []
    rows = fetch(
        "SELECT recipe_hash, MAX(recipe_name), COUNT(*) FROM inspections "
        "GROUP BY recipe_hash ORDER BY COUNT(*) DESC",
        [],
    )
    return [(str(h), str(n), int(c)) for h, n, c in rows]


@router.post("/inspect", response_model=models.PartSummary, tags=["run"])
def inspect_now(
    body: models.InspectRequest, request: Request, station: StationDep, principal: Operator
) -> dict[str, Any]:
    """Capture, inspect and record one part now; its verdict is also pushed as an event."""
    summary = station.inspect_part(part_id=body.part_id, who=principal.who)
    _audit(request, principal, "part.inspect", summary["part_id"], id=summary["id"])
    return summary


@router.post("/run/start", response_model=models.RunState, tags=["run"])
def run_start(
    body: models.RunStart, request: Request, station: StationDep, principal: Operator
) -> dict[str, Any]:
    """Inspect parts one after another: `count` of them, or until stopped."""
    state = station.start_run(count=body.count, who=principal.who)
    _audit(request, principal, "run.start", count=body.count)
    return state


@router.post("/run/stop", response_model=models.RunState, tags=["run"])
def run_stop(request: Request, station: StationDep, principal: Operator) -> dict[str, Any]:
    """Stop after the current part (nothing is left half-written)."""
    state = station.stop_run()
    _audit(request, principal, "run.stop")
    return state


@router.post("/run/next-part-id", response_model=models.NextPartId, tags=["run"])
def next_part_id(
    body: models.NextPartId, request: Request, station: StationDep, principal: Operator
) -> dict[str, Any]:
    """Set the id of the next part (from its label); empty for the station's counter."""
    from lumiform.station.web.station import check_part_id

    value = None if not body.part_id else check_part_id(body.part_id)
    station.next_part_id = value
    _audit(request, principal, "run.next_part_id", value or "")
    return {"part_id": value}


@router.post("/counters/reset", response_model=models.Counters, tags=["run"])
def counters_reset(request: Request, station: StationDep, principal: Operator) -> dict[str, Any]:
    """Count parts, OK, NG and yield from now on (a new shift)."""
    counters = station.reset_counters()
    _audit(request, principal, "counters.reset")
    return counters


# ---------------------------------------------------------------------- results

VerdictQ = Annotated[Literal["PASS", "FAIL"] | None, Query(description="Only PASS or FAIL")]
HashQ = Annotated[str | None, Query(max_length=100, description="Recipe version (content hash)")]
PartQ = Annotated[str | None, Query(max_length=64, description="Only this part id")]
SinceQ = Annotated[str | None, Query(max_length=40, description="From (ISO 8601, inclusive)")]
UntilQ = Annotated[str | None, Query(max_length=40, description="Before (ISO 8601)")]


def _filters(
    verdict: VerdictQ = None,
    recipe_hash: HashQ = None,
    part_id: PartQ = None,
    since: SinceQ = None,
    until: UntilQ = None,
) -> dict[str, Any]:
    """The results filters of a query string, as keyword arguments of ``Store.query``."""
    return {
        "verdict": verdict,
        "recipe_hash": recipe_hash or None,
        "part_id": part_id or None,
        "since": since or None,
        "until": until or None,
    }


Filters = Annotated[dict[str, Any], Depends(_filters)]


@router.get("/results", response_model=models.ResultPage, tags=["results"])
def results(
    station: StationDep,
    _: Operator,
    where: Filters,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> dict[str, Any]:
    """Stored parts matching every filter, newest first, one page at a time."""
    with station.store(readonly=True) as store:
        total = store.count(**where)
        rows = store.query(**where, newest_first=True, limit=limit, offset=offset)
    return {
        "total": total,
        "offset": offset,
        "limit": limit,
        "items": [part_summary(r, folder=station.folder) for r in rows],
    }


@router.get("/results/export.csv", tags=["results"], response_class=Response)
def results_csv(
    request: Request,
    station: StationDep,
    principal: Operator,
    where: Filters,
) -> Response:
    """The selected parts as CSV: one row per part, one column per measurement."""
    from lumiform.store import results_csv_text

    with station.store(readonly=True) as store:
        text, n = results_csv_text(store.query(**where))
    _audit(request, principal, "results.export", n_rows=n, filters=where)
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={"content-disposition": 'attachment; filename="lumiform-results.csv"'},
    )


def _histogram(values: list[float], bins: int = 20) -> dict[str, list[float]] | None:
    import numpy as np

    finite = np.asarray([v for v in values if v is not None], dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    if finite.size < 2:
        return None
    counts, edges = np.histogram(finite, bins=bins)
    return {"counts": counts.astype(float).tolist(), "edges": edges.tolist()}


@router.get("/results/summary", response_model=list[models.SummaryReport], tags=["results"])
def results_summary(
    station: StationDep,
    _: Operator,
    where: Filters,
    limit: Annotated[int, Query(ge=2, le=20_000)] = 5000,
) -> list[dict[str, Any]]:
    """Yield, and per measurement n, mean, σ, Cp, Cpk and a histogram, per recipe version.

    Over the newest `limit` matching parts (``truncated`` says when more matched).
    """
    import dataclasses

    from lumiform.inspect.capability import summarize

    with station.store(readonly=True) as store:
        total = store.count(**where)
        rows = store.query(**where, newest_first=True, limit=limit)
    groups: dict[tuple[str, str], list[Any]] = {}
    for row in reversed(rows):
        groups.setdefault((row.recipe_hash, row.recipe_name), []).append(row.result)
    out = []
    for (h, name), items in groups.items():
        summary = summarize(items)
        measurements = []
        for cap in summary.measurements:
            values = [r.measurements.get(cap.name) for r in items]
            measurements.append(
                {
                    **dataclasses.asdict(cap),
                    "histogram": _histogram([v for v in values if v is not None]),
                }
            )
        out.append(
            {
                "recipe_name": name,
                "recipe_hash": h,
                "n": summary.n,
                "n_pass": summary.n_pass,
                "yield_pct": summary.yield_pct,
                "measurements": measurements,
                "truncated": total > len(rows),
            }
        )
    return out


@router.get("/results/trend", response_model=models.Trend, tags=["results"])
def results_trend(
    station: StationDep,
    _: Operator,
    measurement: Annotated[str, Query(min_length=1, max_length=100)],
    where: Filters,
    limit: Annotated[int, Query(ge=1, le=20_000)] = 1000,
) -> dict[str, Any]:
    """One measurement over the newest `limit` matching parts, oldest first, with its limits."""
    with station.store(readonly=True) as store:
        rows = list(reversed(store.query(**where, newest_first=True, limit=limit)))
    out: dict[str, Any] = {
        "measurement": measurement,
        "unit": None,
        "ids": [],
        "times": [],
        "part_ids": [],
        "values": [],
        "verdicts": [],
        "lower": None,
        "upper": None,
    }
    for row in rows:
        payload = row.payload
        values = payload.get("measurements", {})
        if measurement not in values:
            continue
        value = values[measurement]
        out["ids"].append(row.id)
        out["times"].append(row.time)
        out["part_ids"].append(row.part_id)
        out["values"].append(None if value is None else float(value))
        out["verdicts"].append(row.verdict)
        for j in payload.get("judgements", []):
            if j.get("kind") == "measurement" and j.get("name") == measurement:
                out["unit"] = j.get("unit")
                out["lower"], out["upper"] = j.get("lower"), j.get("upper")
    return out


@router.get("/results/{row_id}", tags=["results"])
def result_detail(
    row_id: Annotated[int, Path(ge=1, le=2**62)], station: StationDep, _: Operator
) -> dict[str, Any]:
    """One stored part: the row and its whole result (measurements, judgements, defects)."""
    with station.store(readonly=True) as store:
        row = _row(store, row_id)
    return {**row.to_dict(), "summary": part_summary(row, folder=station.folder)}


def _row(store: Any, row_id: int) -> Any:
    if not 1 <= row_id <= 2**62:
        raise HTTPException(404, f"no inspection with id {row_id}.")
    try:
        return store.get(row_id)
    except InputError as err:
        raise HTTPException(404, str(err)) from None


_PICTURE_TYPES = {
    "height.png": "image/png",
    "deviation.png": "image/png",
    "overlay.json": "application/json",
}


@router.get(
    "/results/{row_id}/pictures/{name}",
    tags=["results"],
    response_class=Response,
    responses={200: {"content": {"image/png": {}, "application/json": {}}}},
)
def result_picture(
    row_id: Annotated[int, Path(ge=1, le=2**62)],
    name: Literal["height.png", "deviation.png", "overlay.json"],
    station: StationDep,
    _: Operator,
) -> Response:
    """A part's height or deviation picture, or the outlines drawn over them (JSON, mm)."""
    from lumiform.station.web.station import preview_dir

    with station.store(readonly=True) as store:
        row = _row(store, row_id)
    station.wait_pictures(row.id)  # a part just pushed: its pictures are being written
    try:
        data = station.folder.read_bytes(f"{preview_dir(row.id)}/{name}", max_bytes=64 << 20)
    except InputError:
        raise HTTPException(404, f"inspection {row_id} has no {name}.") from None
    return Response(
        data, media_type=_PICTURE_TYPES[name], headers={"cache-control": "private, max-age=3600"}
    )


# ---------------------------------------------------------------------- events, audit


async def _stream(
    request: Request, station: WebStation, *, after: int | None, max_events: int | None
) -> AsyncIterator[bytes]:
    yield b"retry: 2000\n\n"
    sent = 0
    events = station.hub.subscribe(after=after)
    # one pending read, kept across keep-alives: cancelling a read (asyncio.wait_for)
    # would close the subscription, and the next read would end the stream
    pending: asyncio.Future[Any] | None = None
    try:
        while max_events is None or sent < max_events:
            if pending is None:
                pending = asyncio.ensure_future(anext(events))
            done, _ = await asyncio.wait({pending}, timeout=15.0)
            if not done:
                if await request.is_disconnected():
                    break
                yield b": keep-alive\n\n"
                continue
            read, pending = pending, None
            try:
                event = read.result()
            except StopAsyncIteration:  # the hub closed (the server stops)
                break
            yield event.sse()
            sent += 1
    finally:
        if pending is not None:
            pending.cancel()
            with contextlib.suppress(asyncio.CancelledError, StopAsyncIteration):
                await pending
        await events.aclose()


@router.get(
    "/events",
    tags=["station"],
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}, "description": "Server-sent events"}},
)
async def events(
    request: Request,
    station: StationDep,
    _: Operator,
    max_events: Annotated[int | None, Query(ge=1, le=10_000)] = None,
    after: Annotated[int | None, Query(ge=0, le=2**62)] = None,
) -> StreamingResponse:
    """Server-sent events: ``verdict``, ``run``, ``report`` and ``change``.

    A ``verdict`` event is each part as the items of ``/api/results``. The
    stream stays open; `max_events` closes it after that many events.
    ``Last-Event-ID`` (or `after`) replays the kept events after that id.
    """
    last = request.headers.get("last-event-id")
    if after is None and last and last.isdigit():
        after = int(last)
    return StreamingResponse(
        _stream(request, station, after=after, max_events=max_events),
        media_type="text/event-stream",
        headers={"cache-control": "no-store", "x-accel-buffering": "no"},
    )


@router.get("/audit", response_model=list[models.AuditEntry], tags=["station"])
def audit(
    station: StationDep, _: Engineer, limit: Annotated[int, Query(ge=1, le=10_000)] = 200
) -> list[dict[str, Any]]:
    """The newest audit-log entries (who, when, what), oldest first."""
    return station.audit.tail(limit)
