"""Structured light: pattern generation, decoding, unwrapping, triangulation.

The seed system (``seeds/001``): a camera and a projector, the 7-bit binary code
with the anti-phase ``2^0`` pattern and two extra phase-shifted ``2^0``
patterns, code-guided unwrapping and the reference-plane height model
``h = S(L − t)/(d − t·tanθ + S)``. Gray code with inverse patterns and
multi-frequency phase shifting are the usual alternatives.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
