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

from typing import TYPE_CHECKING

from lumiform._lazy import attach

if TYPE_CHECKING:  # loaded on first use (lumiform._lazy), seen by the import graph
    from . import (
        cad,
        calibration,
        diligent,
        formats,
        gwyddion,
        heightmap,
        images,
        iso_formats,
        meshes,
        previews,
        procam,
        profiles,
        scan,
        text_formats,
    )
    from ._atomic import (
        atomic_file,
        atomic_folder,
        atomic_write_bytes,
        check_new_path,
        check_output_file,
        check_output_folder,
    )
    from .calibration import (
        read_camera_calibration,
        write_camera_calibration,
    )
    from .diligent import (
        DiligentObject,
        read_diligent,
    )
    from .formats import (
        PLY_KINDS,
        convert,
        read_heightmap,
        read_heightmap_csv,
        read_heightmap_gwy,
        read_heightmap_sdf,
        read_heightmap_x3p,
        read_heightmap_xyz,
        write_heightmap,
        write_heightmap_csv,
        write_heightmap_gwy,
        write_heightmap_sdf,
        write_heightmap_x3p,
        write_heightmap_xyz,
        write_ply,
        write_stl,
    )
    from .heightmap import (
        read_heightmap_tiff,
        write_heightmap_tiff,
    )
    from .images import (
        read_image,
        read_images,
        write_image,
    )
    from .previews import (
        write_calibration_residual_plot,
        write_gray_preview,
        write_height_preview,
        write_normals_preview,
    )
    from .profiles import (
        read_profile_csv,
        write_profile_csv,
    )
    from .scan import (
        read_scan,
        source_digest,
        write_scan,
    )

__all__ = [
    "PLY_KINDS",
    "DiligentObject",
    "atomic_file",
    "atomic_folder",
    "atomic_write_bytes",
    "cad",
    "calibration",
    "check_new_path",
    "check_output_file",
    "check_output_folder",
    "convert",
    "diligent",
    "formats",
    "gwyddion",
    "heightmap",
    "images",
    "iso_formats",
    "meshes",
    "previews",
    "procam",
    "profiles",
    "read_camera_calibration",
    "read_diligent",
    "read_heightmap",
    "read_heightmap_csv",
    "read_heightmap_gwy",
    "read_heightmap_sdf",
    "read_heightmap_tiff",
    "read_heightmap_x3p",
    "read_heightmap_xyz",
    "read_image",
    "read_images",
    "read_profile_csv",
    "read_scan",
    "scan",
    "source_digest",
    "text_formats",
    "write_calibration_residual_plot",
    "write_camera_calibration",
    "write_gray_preview",
    "write_height_preview",
    "write_heightmap",
    "write_heightmap_csv",
    "write_heightmap_gwy",
    "write_heightmap_sdf",
    "write_heightmap_tiff",
    "write_heightmap_x3p",
    "write_heightmap_xyz",
    "write_image",
    "write_normals_preview",
    "write_ply",
    "write_profile_csv",
    "write_scan",
    "write_stl",
]

__getattr__, __dir__ = attach(__name__, __file__)
