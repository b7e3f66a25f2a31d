"""lumiform: optical 3D inspection of industrial parts.

Capture images under controlled light, reconstruct a metric height map, measure
it and decide pass or fail. Submodules are imported on first use, so
``import lumiform as lf`` is cheap and ``lf.photometric.solve`` just works.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("lumiform")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"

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


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        return importlib.import_module(f"lumiform.{name}")
    if name in _MOVED:
        return importlib.import_module(_MOVED[name])
    raise AttributeError(f"module 'lumiform' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
