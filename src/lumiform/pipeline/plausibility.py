"""Plausibility checks: images and results that would reconstruct into something wrong.

A pipeline that is handed black frames, a saturated sensor, one frame copied K
times, or pure noise still computes *a* height map — a flat plane, a height of
0.0000 mm, a sub-pixel "part" — and nothing in it says it is meaningless. The
checks here stop such input before it reaches a measurement or a verdict, with
a message about the images (which file, what was seen, what to do), not about
an algorithm's parameter.

The thresholds are deliberately far from what real captures give, so that
they refuse only what cannot be a usable capture (numbers measured on the
simulated rig and on DiLiGenT "ball", Shi et al., "A Benchmark Dataset and
Evaluation for Non-Lambertian and Uncalibrated Photometric Stereo", CVPR
2016):

* **dark** — the brightest 1 % of an image's pixels below 2 % of full scale
  (the simulated pyramid: 68 %; a capture with the light off: 0 %);
* **saturated** — more than 10 % of an image's pixels at full scale (the
  simulated pyramid: 0 %);
* **identical** — two images of a stack equal pixel for pixel (sensor noise
  makes two real captures differ; only a repeated buffer or a copied file is
  identical);
* **not Lambertian under these lights** (photometric stereo) — the median,
  over the valid pixels, of the fit residual relative to the pixel's mean
  intensity above 0.15 (simulated pyramid 0.007; DiLiGenT ball 0.011 with 4
  lights and 0.029 with 96; uniform noise 0.21).
"""

from __future__ import annotations

import hashlib

import numpy as np

from lumiform.errors import InputError
from lumiform.types import PhotometricResult, Scan

__all__ = [
    "DARK_FRACTION",
    "MAX_RELATIVE_RESIDUAL",
    "SATURATED_FRACTION",
    "check_distinct",
    "check_exposure",
    "check_lambertian_fit",
    "full_scale",
    "image_name",
]

DARK_FRACTION = 0.02
"""An image whose 99th percentile is below this fraction of full scale is dark."""
SATURATED_FRACTION = 0.10
"""An image with more than this fraction of its pixels at full scale is saturated."""
MAX_RELATIVE_RESIDUAL = 0.15
"""Largest plausible median photometric residual relative to the pixel's mean intensity."""


def full_scale(scan: Scan, stack: np.ndarray) -> float:
    """The largest value the camera can give: ``2**bit_depth − 1``, else the dtype's maximum.

    Examples
    --------
    >>> import numpy as np
    >>> s = Scan({"part": np.zeros((1, 2, 2), np.uint16)}, {"camera": {"bit_depth": 12}})
    >>> full_scale(s, s.images)
    4095.0
    """
    camera = scan.meta.get("camera")
    bits = camera.get("bit_depth") if isinstance(camera, dict) else None
    if isinstance(bits, int) and not isinstance(bits, bool) and 1 <= bits <= 16:
        return float(2**bits - 1)
    if np.issubdtype(stack.dtype, np.integer):
        return float(np.iinfo(stack.dtype).max)
    return 1.0


def image_name(scan: Scan, role: str, index: int) -> str:
    """The file an image of a scan folder is stored in (``part_02.png``), for messages."""
    count = int(np.asarray(scan.frames[role]).shape[0])
    digits = max(2, len(str(count - 1)))
    name = f"{role}_{index:0{digits}d}.png"
    return name if scan.path is None else str(scan.path / name)


def check_exposure(
    scan: Scan, role: str, /, *, what: str = "image", bright_percentile: float = 99.0
) -> None:
    """Refuse dark, saturated or repeated images of `role` (see the module documentation).

    Repeated images are found by :func:`check_distinct`.

    Parameters
    ----------
    scan : Scan
        The scan; its ``camera.bit_depth`` gives the full scale.
    role : str
        Which stack (``"part"``, ``"chrome_sphere"``, ``"sphere"``, …).
    what : str, keyword-only
        How the message calls one image of the stack.
    bright_percentile : float, keyword-only
        Which percentile must reach :data:`DARK_FRACTION` of full scale: 99
        for a part lit all over, 100 (the brightest pixel) for a chrome sphere,
        whose image is dark but for its highlight.

    Raises
    ------
    InputError
        Naming the file, what was measured and what to do.

    Examples
    --------
    >>> import numpy as np
    >>> dark = Scan({"part": np.full((3, 8, 8), 20, np.uint16)}, {"camera": {"bit_depth": 12}})
    >>> check_exposure(dark, "part")
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: image part_00.png is dark: its brightest pixels reach 20 of ...
    """
    stack = np.asarray(scan.frames[role])
    full = full_scale(scan, stack)
    flat = stack.reshape(stack.shape[0], -1)
    for k in range(flat.shape[0]):
        values = flat[k]
        bright = float(np.percentile(values, bright_percentile))
        name = image_name(scan, role, k)
        if bright < DARK_FRACTION * full:
            raise InputError(
                f"{what} {name} is dark: its brightest pixels reach {bright:g} of {full:g} "
                f"({100 * bright / full:.1f} % of full scale). Check that its light fired and "
                "the exposure, then capture the scan again."
            )
        saturated = float(np.mean(values >= full))
        if saturated > SATURATED_FRACTION:
            raise InputError(
                f"{what} {name} is saturated: {100 * saturated:.0f} % of its pixels are at full "
                f"scale ({full:g}), where the surface cannot be measured. Shorten the exposure "
                "or dim the light, then capture the scan again."
            )
    check_distinct(scan, role, what=what)


def check_distinct(scan: Scan, role: str, /, *, what: str = "image") -> None:
    """Refuse a stack of `role` in which two images are equal pixel for pixel.

    Raises
    ------
    InputError
        Naming the two files.
    """
    stack = np.asarray(scan.frames[role])
    flat = stack.reshape(stack.shape[0], -1)
    seen: dict[bytes, int] = {}
    for k in range(flat.shape[0]):
        digest = hashlib.blake2b(np.ascontiguousarray(flat[k]).tobytes()).digest()
        j = seen.setdefault(digest, k)
        if j != k and flat[k].min() == flat[k].max():
            raise InputError(
                f"{what}s {image_name(scan, role, j)} and {image_name(scan, role, k)} are "
                f"blank (every pixel {flat[k].flat[0]}): the camera saw nothing. Check the lens, "
                "the light or projector and the exposure, then capture the scan again."
            )
        if j != k:
            raise InputError(
                f"{what}s {image_name(scan, role, j)} and {image_name(scan, role, k)} are "
                "identical pixel for pixel, which two captures never are (sensor noise): "
                "the camera returned the same frame twice or a file was copied. Check the "
                "trigger and the light switching, then capture the scan again."
            )


def check_lambertian_fit(result: PhotometricResult, images: np.ndarray, /) -> None:
    """Refuse a photometric-stereo solution the images do not support (noise, wrong lights).

    Parameters
    ----------
    result : PhotometricResult
        From :func:`lumiform.photometric.solve`.
    images : numpy.ndarray, shape (K, H, W) or (K, H, W, 3)
        The part images it was solved from.

    Raises
    ------
    InputError
        No valid pixel, or a median relative residual above
        :data:`MAX_RELATIVE_RESIDUAL`.
    """
    valid = np.asarray(result.valid, dtype=bool)
    if not valid.any():
        raise InputError(
            "photometric stereo found no pixel it could solve (every pixel dark or in "
            "shadow under too many lights). Check the lights and the exposure."
        )
    stack = np.asarray(images, dtype=np.float64)
    mean = stack.mean(axis=0)
    if mean.ndim == 3:
        mean = mean.mean(axis=-1)
    residual = np.asarray(result.residual, dtype=np.float64)
    ok = valid & np.isfinite(residual) & (mean > 0)
    if not ok.any():
        return
    relative = float(np.median(residual[ok] / mean[ok]))
    if relative > MAX_RELATIVE_RESIDUAL:
        raise InputError(
            f"the part images do not fit a surface lit by the calibrated lights: the median "
            f"fit residual is {100 * relative:.0f} % of the pixel intensity (real captures: "
            f"a few %; at most {100 * MAX_RELATIVE_RESIDUAL:.0f} % is accepted). The images "
            "are noise, are in another order than the lights, or the light calibration "
            "belongs to another rig: check the capture and its light calibration."
        )
