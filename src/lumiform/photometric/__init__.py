"""Photometric stereo: normals and albedo from images under known lights (seed 002).

* :mod:`~lumiform.photometric.solvers` — distant lights: least squares (seed
  Eq. 20–25), ``robust`` and ``trimmed``, dispatched by :func:`solve`;
* :mod:`~lumiform.photometric._kernels` — their compiled kernels;
* :mod:`~lumiform.photometric.nearlight` — LEDs at a short working distance:
  per-pixel light direction and inverse-square falloff;
* :mod:`~lumiform.photometric.shadows` — heights of steps from cast shadows.

Normal integration, shared with the colour ring, is :mod:`lumiform.integrate`.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
