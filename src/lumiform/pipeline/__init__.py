"""How the stages chain: scan → reconstruction → height map → measurement → verdict.

The one package that knows the order of the stages (DESIGN.md); the command
line, the station and the web application call it, never the algorithms
directly. A module per modality and one per inspection task:

* :mod:`~lumiform.pipeline.ps` — photometric stereo: light directions from the
  scan's chrome sphere, normals, integration, leveling;
* :mod:`~lumiform.pipeline.sl` — structured light: decoding and the seed's
  reference-plane triangulation;
* :mod:`~lumiform.pipeline.ring` — the colour ring light (and coloured sectors);
* :mod:`~lumiform.pipeline.reconstruct` — any scan, by its modality;
* :mod:`~lumiform.pipeline.inspection` — one scan or height map judged by a recipe;
* :mod:`~lumiform.pipeline.batch` — many, in worker processes or on Dask;
* :mod:`~lumiform.pipeline.demo` and :mod:`~lumiform.pipeline.inspection_demo`
  — the demos on the simulated rig.

Every function takes plain data and returns frozen records; options that change
a result are recorded in the height map's ``meta``.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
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

__getattr__, __dir__ = attach(__name__, __file__)
