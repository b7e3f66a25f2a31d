"""lumiform: optical 3D inspection of industrial parts.

Capture images under controlled light, reconstruct a metric height map, measure
it and decide pass or fail. Submodules are imported on first use, so
``import lumiform as lf`` is cheap and ``lf.photometric.solve`` just works.
"""

from __future__ import annotations

import importlib
from typing import Any

_SUBMODULES = (
    "acquire",
    "calibrate",
    "colorring",
    "errors",
    "inspect",
    "integrate",
    "io",
    "measure",
    "photometric",
    "pipeline",
    "report",
    "sim",
    "store",
    "structured",
    "types",
)

#: Former top-level modules, now inside their method's package (deprecated names,
#: kept for one release): ``lf.nearlight`` is ``lf.photometric.nearlight``.
_MOVED = {
    "nearlight": "lumiform.photometric.nearlight",
    "shadows": "lumiform.photometric.shadows",
}

__all__ = ["__version__", *_SUBMODULES]


def _version() -> str:
    # importlib.metadata costs a tenth of a second: read on first use, not at import
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lumiform")
    except PackageNotFoundError:  # running from a source tree that was not installed
        return "0+unknown"


def __getattr__(name: str) -> Any:
    if name == "__version__":
        value = _version()
        globals()["__version__"] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"lumiform.{name}")
    if name in _MOVED:
        return importlib.import_module(_MOVED[name])
    raise AttributeError(f"module 'lumiform' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
