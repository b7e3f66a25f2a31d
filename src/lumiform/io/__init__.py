"""Files of the lower layers: scans, images, height maps, calibrations, profiles, previews.

* :mod:`~lumiform.io.images`: camera images (PNG, TIFF, TGA, BMP, JPEG; 8/16 bit).
* :mod:`~lumiform.io.profiles`: profiles as CSV.
* :mod:`~lumiform.io.scan`: scan folders (images + ``scan.toml``).
* :mod:`~lumiform.io.calibration`: camera calibrations as TOML.
* :mod:`~lumiform.io.diligent`: DiLiGenT benchmark object folders.
* :mod:`~lumiform.io.formats`: height maps as x3p, SDF, Gwyddion, CSV, XYZ; meshes as STL and PLY.
* :mod:`~lumiform.io.heightmap`: height maps as 32-bit float TIFF.
* :mod:`~lumiform.io.previews`: 8-bit PNG previews for people.

Every reader raises :class:`lumiform.errors.InputError` naming the file, what is
wrong and the fix; every writer is atomic (temporary sibling, ``fsync``,
rename), so a crash never leaves a half-written file that looks complete.
Temporary names start with ``.`` and contain ``.tmp``.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
