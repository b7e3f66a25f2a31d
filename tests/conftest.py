"""Shared fixtures: the real-data folder (../shared/data) and small simulated rigs."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.fixture(autouse=True)
def _results_store_in_tmp(tmp_path_factory: pytest.TempPathFactory, monkeypatch) -> None:
    """Point the default results store (``lumiform inspect`` records by default) at a
    temporary file, so no test writes ``lumiform-results.db`` into the working folder."""
    folder = tmp_path_factory.mktemp("store")
    monkeypatch.setenv("LUMIFORM_STORE", str(folder / "lumiform-results.db"))
    # crash logs of internal errors (exit 3) go to a temporary folder, not ~/.local/state
    monkeypatch.setenv("LUMIFORM_LOG_DIR", str(tmp_path_factory.mktemp("crash-logs")))


def shared_data_root() -> Path:
    """``$LUMIFORM_DATA`` if set, else ``../shared/data`` beside the repository."""
    env = os.environ.get("LUMIFORM_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture
def shared_data() -> Callable[[str], Path]:
    """Return a function mapping a relative data path to a Path, skipping when absent."""

    def get(relative: str) -> Path:
        path = shared_data_root() / relative
        if not path.exists():
            pytest.skip(
                f"real data not found: {path} (the shared data folder is absent here; "
                "set LUMIFORM_DATA to it)"
            )
        return path

    return get
