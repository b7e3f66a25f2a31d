"""Helpers of the station web tests: a small simulated station, a test client, a live server.

The station of the tests is :class:`lumiform.station.Station` on the simulated
photometric-stereo rig file at a quarter of the seed camera's resolution
(324 × 242 px of 0.3 mm over the same 97 × 72 mm field, about half a second
per part here), calibrated as a user would (chrome sphere; chessboard on the
base plane and the 25 mm pyramid for the Z scale) and taught from five good
parts of the simulated production line. It is made once per test process
(:func:`small_station`, about ten seconds) and copied for each server. The
line makes every third part defective (SN000003, SN000006, …), which the
taught defect rule rejects.
"""

from __future__ import annotations

import asyncio
import atexit
import shutil
import socket
import tempfile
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

from lumiform.station.web import ServeConfig, create_app

#: The tests' camera: a quarter of the seed's pixels over the same field.
SMALL = {"width_px": 324, "height_px": 242, "pixel_size_mm": 0.3}

LOCAL = "http://127.0.0.1:8080"

#: A recipe for analytic pyramids on a 200 × 200 grid of 0.4 mm (stores filled by the tests:
#: results, benchmarks). The coarse pixels bias the measured height by up to ~0.8 mm.
TEST_RECIPE = """\
name = "pyramid-50 (web tests)"
description = "the seed pyramid on a 200 x 200, 0.4 mm grid"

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
"""

#: The grid of :data:`TEST_RECIPE`.
TEST_GRID = {"shape": (200, 200), "pixel_size_mm": (0.4, 0.4)}

_MADE: dict[str, Path] = {}


def small_station() -> Path:
    """A folder holding the calibrated small station (``rig.toml``) and its taught recipe.

    Made once per process (a temporary folder removed at exit); copy it
    before use (:func:`station_config` does).
    """
    if "dir" not in _MADE:
        from lumiform.station import teach_from_rig, write_rig_template
        from lumiform.station.calibrations import calibrate_lights, calibrate_reference_plane

        folder = Path(tempfile.mkdtemp(prefix="lumiform-web-station-"))
        atexit.register(shutil.rmtree, folder, True)
        rig = write_rig_template(folder / "rig.toml", rig_name="web test station", **SMALL)
        calibrate_lights(rig)
        calibrate_reference_plane(rig, board="9x6", square_mm=5.0, known_height_mm=25.0)
        teach_from_rig(rig, folder / "part.toml", count=5, name="pyramid-50 (web tests)")
        _MADE["dir"] = folder
    return _MADE["dir"]


def copy_station(target: Path) -> tuple[Path, Path]:
    """Copy the small station's files into `target`; its rig file and recipe."""
    target.mkdir(parents=True, exist_ok=True)
    for p in small_station().iterdir():
        if p.is_file():
            shutil.copy2(p, target / p.name)
    return target / "rig.toml", target / "part.toml"


def station_config(data: Path, **kwargs: Any) -> ServeConfig:
    """A server of a copy of the small station (beside `data`), its data folder `data`."""
    data.mkdir(parents=True, exist_ok=True)
    rig, recipe = copy_station(data.parent / f"{data.name}-station")
    options: dict[str, Any] = {
        "rig_file": rig,
        "recipe_file": recipe,
        "report": "fail",
        "report_in_process": True,  # no report process to start per server
    }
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
