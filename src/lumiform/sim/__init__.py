"""Simulated rig: parts with analytic truth, cameras, lights and renderers.

The simulated rig is lumiform's default backend, so every command runs on a
machine with no hardware, and it is the ground truth of the tests.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
