"""The single-shot colour ring light (seed 000): height and tilt from one colour image.

A colour camera looks down at a part lit by concentric red, green and blue LED
rings; each channel's gray value depends on the local tilt and height.

* :mod:`~lumiform.colorring.model` — the seed's per-pixel model (Eqs. 3–15)
  and the ring-integrated model, their Jacobian and conditioning;
* :mod:`~lumiform.colorring.solvers` — per-pixel and region-segmented solvers;
* :mod:`~lumiform.colorring.height` — height from the tilt field (polar or eikonal);
* :mod:`~lumiform.colorring.table` — the calibrated lookup table and its inversion;
* :mod:`~lumiform.colorring.reconstruct` — the fast reconstruction of a part;
* :mod:`~lumiform.colorring.calibration` — the calibrated ring (a record);
* :mod:`~lumiform.colorring.sectors` — full normals from three coloured lights;
* :mod:`~lumiform.colorring.thinlens` — the seed's thin-lens relations.

Calibrating the ring from captures is :mod:`lumiform.calibrate.colorring`.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
