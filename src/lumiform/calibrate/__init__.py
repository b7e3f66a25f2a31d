"""Calibration of the rig: camera (boards), lights (chrome sphere), colour ring, projector.

Each calibration is a pure function on arrays; reading the calibration images
and writing the results is the job of :mod:`lumiform.io`.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
