"""Simulated rig: parts with analytic truth, cameras, lights and renderers.

The simulated rig is lumiform's default backend, so every command runs on a
machine with no hardware, and it is the ground truth of the tests.
"""

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
    from . import (
        camera,
        colorring,
        defects,
        parts,
        photometric,
        ringlight,
        structured,
    )
    from .camera import (
        OrthographicCamera,
    )
    from .colorring import (
        BAYER_CROSSTALK,
        ColorRingLight,
        render_color_ring,
    )
    from .parts import (
        PARTS,
        PartTruth,
        get_part,
        render_truth,
    )
    from .photometric import (
        FLAT_RAISED_MM,
        SPHERE_SPACER_MM,
        Material,
        PhotometricRig,
        render_chrome_sphere,
        render_flat_target,
        render_photometric,
        simulate_ps_scan,
    )
    from .ringlight import (
        RingLight,
    )
    from .structured import (
        FaceRelief,
        PlaneScene,
        ReliefScene,
        SLCapture,
        SphereScene,
        StructuredLightRig,
        make_scene,
        render_structured,
        seed_rig,
    )

__all__ = [
    "BAYER_CROSSTALK",
    "FLAT_RAISED_MM",
    "PARTS",
    "SPHERE_SPACER_MM",
    "ColorRingLight",
    "FaceRelief",
    "Material",
    "OrthographicCamera",
    "PartTruth",
    "PhotometricRig",
    "PlaneScene",
    "ReliefScene",
    "RingLight",
    "SLCapture",
    "SphereScene",
    "StructuredLightRig",
    "camera",
    "colorring",
    "defects",
    "get_part",
    "make_scene",
    "parts",
    "photometric",
    "render_chrome_sphere",
    "render_color_ring",
    "render_flat_target",
    "render_photometric",
    "render_structured",
    "render_truth",
    "ringlight",
    "seed_rig",
    "simulate_ps_scan",
    "structured",
]

__getattr__, __dir__ = attach(__name__, __file__)
