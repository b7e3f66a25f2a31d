"""Property tests of the station's HTTP API from its own OpenAPI schema (schemathesis).

Every operation of ``/api/openapi.json`` is called with requests generated
from the schema — valid and edge-case parameters and bodies — as a browser
session of the local engineer (its cookie and CSRF token), and every answer
must hold: no server error (5xx), a status code the schema lists, the content
type it lists, and a body that validates against its schema. The event stream
(``/api/events``) never ends by design and is tested with a real server in
``test_web_api.py``; its ``max_events`` form is called here.
"""

from __future__ import annotations

import pytest

from web_support import browser_client, station_config

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is not installed")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402
from schemathesis.specs.openapi.checks import (  # noqa: E402
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from lumiform.station.web import create_app  # noqa: E402

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


@pytest.fixture(scope="module")
def station(tmp_path_factory):
    app = create_app(station_config(tmp_path_factory.mktemp("schema") / "station"))
    client = browser_client(app)
    # a few stored parts, so the results operations have something to return
    for _ in range(3):  # the third part of the simulated line is defective
        assert client.post("/api/inspect", json={}).status_code == 200
    cookie = "; ".join(f"{k}={v}" for k, v in client.cookies.items())
    headers = {
        "host": "127.0.0.1:8080",  # the station listens on loopback (the Host check)
        "cookie": cookie,
        "x-csrf-token": client.headers["x-csrf-token"],
    }
    yield app, headers
    client.post("/api/run/stop")
    client.close()
    app.state.station.close()


@pytest.fixture(scope="module")
def schema(station):
    app, headers = station
    return schemathesis.openapi.from_asgi("/api/openapi.json", app, headers=headers)


def test_the_schema_lists_every_api_route(schema, station):
    app, _headers = station
    paths = set(app.openapi()["paths"])
    assert {
        "/api/results",
        "/api/inspect",
        "/api/events",
        "/api/run/start",
        "/api/recipes",
        "/api/rig",
        "/api/live/frame",
        "/api/calibrate/camera",
        "/api/calibrate/lights",
        "/api/teach/model",
        "/api/audit",
    } <= paths
    assert all(p.startswith("/api/") for p in paths)
    for path, operations in app.openapi()["paths"].items():
        for method, op in operations.items():
            assert op.get("summary") and op.get("description"), (method, path)
            for code in ("400", "401", "403", "404", "409", "413"):
                assert code in op["responses"], (method, path, code)


@pytest.mark.slow
def test_no_server_errors_and_no_schema_violations(schema, station):
    _app, headers = station
    tested = []
    for found in schema.get_all_operations():
        operation = found.ok()
        if operation.path == "/api/events":
            continue  # endless by design (see the module documentation)

        @settings(
            max_examples=12,
            deadline=None,
            database=None,
            derandomize=True,
            suppress_health_check=list(HealthCheck),
        )
        @given(case=operation.as_strategy())
        def check(case):
            case.call_and_validate(headers=headers, checks=CHECKS)

        check()
        tested.append(f"{operation.method.upper()} {operation.path}")
    assert len(tested) >= 21, tested


def test_the_event_stream_with_an_end_conforms(schema, station):
    app, headers = station
    from fastapi.testclient import TestClient

    client = TestClient(app, base_url="http://127.0.0.1:8080")
    client.post("/api/run/next-part-id", json={"part_id": "E-1"})  # an event to replay
    r = client.get("/api/events", params={"max_events": 1, "after": 0}, headers=headers)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
    assert "event: verdict" in r.text and "data: {" in r.text
