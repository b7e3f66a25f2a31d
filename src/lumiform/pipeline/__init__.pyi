"""Names of :mod:`lumiform.pipeline`, loaded on first use (lazy_loader reads this stub)."""

from . import (
    batch,
    demo,
    inspection,
    inspection_demo,
    ps,
    reconstruct,
    ring,
    sl,
)
from .demo import (
    DemoResult,
    run_demo,
)
from .inspection import (
    inspect_source,
)
from .ps import (
    PsReconstruction,
    light_directions,
    measurement_table,
    reconstruct_ps,
    write_reconstruction,
)
from .reconstruct import (
    reconstruct_heightmap,
)

__all__ = [
    "DemoResult",
    "PsReconstruction",
    "batch",
    "demo",
    "inspect_source",
    "inspection",
    "inspection_demo",
    "light_directions",
    "measurement_table",
    "ps",
    "reconstruct",
    "reconstruct_heightmap",
    "reconstruct_ps",
    "ring",
    "run_demo",
    "sl",
    "write_reconstruction",
]
