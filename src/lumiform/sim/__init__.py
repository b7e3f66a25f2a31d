"""Simulated rig: parts with analytic truth, cameras, lights and renderers.

The simulated rig is lumiform's default backend, so every command runs on a
machine with no hardware, and it is the ground truth of the tests.
"""

from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.colorring import BAYER_CROSSTALK, ColorRingLight, render_color_ring
from lumiform.sim.parts import PARTS, PartTruth, get_part, render_truth
from lumiform.sim.photometric import (
    FLAT_RAISED_MM,
    SPHERE_SPACER_MM,
    Material,
    PhotometricRig,
    render_chrome_sphere,
    render_flat_target,
    render_photometric,
    simulate_ps_scan,
)
from lumiform.sim.ringlight import RingLight
from lumiform.sim.structured import (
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
    "get_part",
    "make_scene",
    "render_chrome_sphere",
    "render_color_ring",
    "render_flat_target",
    "render_photometric",
    "render_structured",
    "render_truth",
    "seed_rig",
    "simulate_ps_scan",
]
