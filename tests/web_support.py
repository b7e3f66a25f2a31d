"""Helpers of the station web tests: a small simulated station, a test client, a live server.

The simulated station of the tests is the built-in one on a 200 × 200 camera of
0.4 mm pixels (an 80 × 80 mm field, about a second per part here) with a recipe
whose tolerances suit that grid: the coarse pixels bias the pyramid's measured
height by up to ~0.8 mm (25.26–25.55 mm measured for 25 mm), so the height is
25 ± 1.5 mm; the 12.5 mm pyramid fails it by 11 mm.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("fastapi", reason="the web extra (fastapi) is not installed")
pytest.importorskip("jinja2", reason="the web extra (jinja2) is not installed")

from fastapi.testclient import TestClient

from lumiform.sim import OrthographicCamera, PhotometricRig
from lumiform.station.web import ServeConfig, create_app

SMALL_RIG = PhotometricRig(camera=OrthographicCamera(200, 200, (0.4, 0.4)), supersample=1)

TEST_RECIPE = """\
name = "pyramid-50 (web tests)"
description = "the seed pyramid on the tests' 200 x 200, 0.4 mm simulated camera"

[rig]
modality = "photometric_stereo"
pixel_size_mm = [0.4, 0.4]
resolution_px = [200, 200]

[level]
method = "plane"

[[measurement]]
name = "height"
tool = "height"
unit = "mm"
nominal = 25.0
tol = 1.5

[[measurement]]
name = "width"
tool = "width"
unit = "mm"
nominal = 50.0
tol = 1.0

[[measurement]]
name = "apex step"
tool = "step_height"
unit = "mm"
nominal = 23.0
tol = 1.5
region_mm = [-3, -3, 3, 3]
reference_region_mm = [-38, -38, -30, -30]
"""

LOCAL = "http://127.0.0.1:8080"


def station_config(data: Path, **kwargs: Any) -> ServeConfig:
    """A station on the small simulated rig with the tests' recipe, data in `data`."""
    data.mkdir(parents=True, exist_ok=True)
    recipe = data.parent / f"{data.name}-recipe.toml"
    recipe.write_text(TEST_RECIPE, encoding="utf-8")
    options: dict[str, Any] = {"recipe_file": recipe, "sim_rig": SMALL_RIG}
    options.update(kwargs)
    return ServeConfig(data_dir=data, **options)


def browser_client(app: Any, base_url: str = LOCAL) -> TestClient:
    """A test client that behaves as a page: it has a session and sends its CSRF token."""
    client = TestClient(app, base_url=base_url)
    page = client.get("/run", headers={"accept": "text/html"})
    assert page.status_code == 200, page.text
    client.headers["x-csrf-token"] = client.get("/api/session").json()["csrf_token"]
    return client


def free_socket() -> socket.socket:
    """A listening TCP socket on 127.0.0.1 with a free port."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    return sock


@contextmanager
def live_server(config: ServeConfig) -> Iterator[tuple[str, Any]]:
    """The station served by uvicorn in a thread: yields (base URL, app)."""
    import uvicorn

    sock = free_socket()
    port = sock.getsockname()[1]
    config = ServeConfig(**{**config.__dict__, "port": port})
    app = create_app(config)
    server = uvicorn.Server(
        uvicorn.Config(app, log_level="warning", lifespan="on", ws="none", server_header=False)
    )
    thread = threading.Thread(
        target=lambda: asyncio.run(server.serve(sockets=[sock])), name="uvicorn", daemon=True
    )
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the test server did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}", app
    finally:
        server.should_exit = True
        thread.join(timeout=60)
        sock.close()


def wait_for(predicate: Any, timeout_s: float = 60.0, step_s: float = 0.05) -> Any:
    """Poll `predicate` until it returns something true (AssertionError after the timeout)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {predicate}")
        time.sleep(step_s)
