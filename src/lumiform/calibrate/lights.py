"""Light directions from images of a mirror (chrome) sphere.

A distant light seen in a mirror sphere makes one small highlight. Where the
highlight sits on the sphere's image gives the sphere's normal there, and
reflecting the viewing direction about that normal gives the direction of the
light (seed thesis, §5.3, Eqs. 30–33). The steps are

1. the sphere's outline: a least-squares circle fitted to the boundary of a
   given mask, or of the sphere segmented from the images themselves;
2. in each image, the sub-pixel highlight: the intensity-weighted centroid of
   the brightest connected blob inside the sphere;
3. the normal at the highlight, ``N = ((x_h - x_c)/r, (y_h - y_c)/r, N_z)``,
   and the light ``L = 2 (N·R) N - R`` with ``R = (0, 0, 1)``.

Everything is in lumiform's camera frame: x to the right (increasing column),
y up (decreasing row), z toward the camera. Pixel coordinates are
``(row, col)`` with the centre of pixel ``[i, j]`` at ``(i, j)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy import ndimage, optimize

from lumiform._checks import check_image_stack, check_mask, check_positive
from lumiform.errors import CalibrationError, InputError

__all__ = [
    "ChromeSphereCalibration",
    "PointLightCalibration",
    "calibrate_chrome_sphere",
    "calibrate_point_lights",
    "light_intensities_from_flat",
    "light_positions_from_chrome_spheres",
    "lights_from_chrome_sphere",
]

#: Rays of one light seen from the different sphere positions must spread by at
#: least this angle, or their intersection is ill-posed along the rays.
_MIN_RAY_SPREAD_DEG = 1.0

#: Smallest sphere radius, in pixels, from which a direction is worth estimating:
#: at 4 px a 0.1 px highlight error is already ~3° of light direction.
_MIN_RADIUS_PX = 4.0

#: 8-connectivity for labelling blobs.
_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class ChromeSphereCalibration:
    """Result of :func:`calibrate_chrome_sphere`.

    Arrays are read-only. Pixel coordinates are ``(row, col)``, with the centre
    of pixel ``[i, j]`` at ``(i, j)``; directions are in the camera frame
    (x right, y up, z toward the camera).

    Attributes
    ----------
    directions : numpy.ndarray, shape (K, 3), float64
        Unit light directions, pointing from the surface toward each light.
    center_rc_px : tuple of float
        Centre of the sphere's image circle, ``(row, col)`` in pixels.
    radius_px : float
        Radius of the sphere's image circle, in pixels.
    circle_rms_px : float
        Root-mean-square geometric distance of the outline points from the
        fitted circle, in pixels (about 0.3 px for a clean binary outline).
    circle_from : str
        ``"mask"`` when the circle was fitted to the given mask, ``"images"``
        when the sphere was segmented from the images.
    sphere_mask : numpy.ndarray, shape (H, W), bool
        Pixels searched for highlights: the mask (given or segmented) inside
        the fitted circle.
    highlights_rc_px : numpy.ndarray, shape (K, 2), float64
        Sub-pixel highlight position in each image, ``(row, col)`` in pixels.
    highlight_normals : numpy.ndarray, shape (K, 3), float64
        Unit sphere normal at each highlight (Eqs. 31–33 of the seed).
    highlight_peak : numpy.ndarray, shape (K,), float64
        Brightest value inside the sphere in each image, in input units (gray).
    highlight_contrast : numpy.ndarray, shape (K,), float64
        ``(peak - median) / |peak|`` inside the sphere: 1 for a highlight on a
        black sphere, 0 for a flat image.
    highlight_area_px : numpy.ndarray, shape (K,), int64
        Number of pixels in each highlight blob.
    highlight_spread_px : numpy.ndarray, shape (K,), float64
        Weighted root-mean-square distance of the blob's pixels from its
        centroid, in pixels: a few pixels for a compact highlight; a large value
        flags a smeared or double reflection.
    """

    directions: np.ndarray
    center_rc_px: tuple[float, float]
    radius_px: float
    circle_rms_px: float
    circle_from: str
    sphere_mask: np.ndarray
    highlights_rc_px: np.ndarray
    highlight_normals: np.ndarray
    highlight_peak: np.ndarray
    highlight_contrast: np.ndarray
    highlight_area_px: np.ndarray
    highlight_spread_px: np.ndarray

    def __post_init__(self) -> None:
        for name in (
            "directions",
            "sphere_mask",
            "highlights_rc_px",
            "highlight_normals",
            "highlight_peak",
            "highlight_contrast",
            "highlight_area_px",
            "highlight_spread_px",
        ):
            view = np.asarray(getattr(self, name)).view()
            view.flags.writeable = False
            object.__setattr__(self, name, view)


def lights_from_chrome_sphere(images: Any, /, *, mask: Any = None) -> np.ndarray:
    """Estimate distant light directions from images of a chrome sphere.

    Shorthand for ``calibrate_chrome_sphere(images, mask=mask).directions``;
    see :func:`calibrate_chrome_sphere` for the method, the diagnostics and the
    options.

    Parameters
    ----------
    images : array_like, shape (K, H, W) or (K, H, W, 3)
        One image of the sphere per light, gray or colour, any real dtype.
    mask : array_like, shape (H, W), bool, optional
        Pixels of the sphere. If None, the sphere is segmented from the images.

    Returns
    -------
    numpy.ndarray, shape (K, 3), float64
        Unit light directions in the camera frame (x right, y up, z toward the
        camera), pointing from the surface toward each light.

    Raises
    ------
    InputError
        If `images` or `mask` are malformed (shape, NaN, empty mask).
    CalibrationError
        If no sphere outline can be fitted, or an image has no usable highlight.

    Examples
    --------
    A sphere of radius 24 px, lit from the upper right (x > 0, y > 0):

    >>> import numpy as np
    >>> rows, cols = np.mgrid[0:64, 0:64]
    >>> nx, ny = (cols - 31.5) / 24, -(rows - 32.0) / 24
    >>> on_sphere = nx**2 + ny**2 < 1
    >>> nz = np.sqrt(np.clip(1 - nx**2 - ny**2, 0, None))
    >>> light = np.array([0.5, 0.5, np.sqrt(0.5)])
    >>> mirror = np.stack([2 * nz * nx, 2 * nz * ny, 2 * nz**2 - 1], axis=-1)
    >>> highlight = np.exp(-(1 - mirror @ light) / 0.1**2)
    >>> image = np.where(on_sphere, 0.1 + highlight, 0.0)
    >>> print(np.round(lights_from_chrome_sphere(image[None]), 2))
    [[0.5  0.5  0.71]]
    """
    return calibrate_chrome_sphere(images, mask=mask).directions


def calibrate_chrome_sphere(
    images: Any,
    /,
    *,
    mask: Any = None,
    highlight_threshold: float = 0.5,
    min_contrast: float = 0.5,
    max_circle_rms_px: float = 1.0,
    rim_margin_px: float = 1.0,
) -> ChromeSphereCalibration:
    """Estimate light directions and diagnostics from images of a chrome sphere.

    Parameters
    ----------
    images : array_like, shape (K, H, W) or (K, H, W, 3)
        One image of the mirror sphere per light (K >= 1), gray or colour, any
        real dtype; not modified. Colour is turned into gray by the plain mean
        of the three channels, so RGB and BGR order give the same result.
    mask : array_like, shape (H, W), bool, optional
        Pixels of the sphere (0/1 numbers are accepted). Holes are filled
        before its outline is taken. If None, the sphere is segmented from the
        mean image, or the per-pixel median image when K >= 3 (it must be
        brighter than the background and lie wholly inside the image).
    highlight_threshold : float, optional
        A pixel belongs to a highlight if it exceeds
        ``median + highlight_threshold * (peak - median)``, with median and peak
        taken inside the sphere of that image; in (0, 1). Default 0.5.
    min_contrast : float, optional
        An image has a highlight only if ``(peak - median) >= min_contrast *
        |peak|`` (and ``peak > median``); in [0, 1). Default 0.5, which needs
        the peak to be at least twice the sphere's median for non-negative
        images.
    max_circle_rms_px : float, optional
        Largest accepted RMS distance of the outline from the fitted circle, in
        pixels; a larger residual means the outline is not a circle. Default 1.
    rim_margin_px : float, optional
        Every highlight pixel must lie at least this far inside the fitted rim,
        in pixels; a highlight cut by the rim has a biased centroid (and comes
        from a light behind the sphere). Default 1.

    Returns
    -------
    ChromeSphereCalibration
        Directions ``(K, 3)``, circle, highlight positions and per-image
        diagnostics.

    Raises
    ------
    InputError
        If `images` is not ``(K, H, W)`` or ``(K, H, W, 3)`` with K >= 1, holds
        NaN or infinity, if `mask` has the wrong shape, is not boolean or
        selects no pixel, or if an option is out of range.
    CalibrationError
        If no circular sphere outline is found (segmentation fails, the blob
        touches the image border, the circle is too small or fits badly), or an
        image has no highlight or its highlight touches the sphere's rim; the
        message names the image index.

    Notes
    -----
    The method is the seed thesis's §5.3 (Eqs. 30–33), the classic chrome-sphere
    "light probe" calibration used for photometric stereo, e.g. in Hertzmann &
    Seitz [1]_ and, for mirror-ball light probes in general, Debevec [2]_.

    *Circle.* The outline points are the midpoints between 4-neighbouring
    pixels of which exactly one is in the (hole-filled) mask, which places
    them half a pixel from the pixel centres, without the inward bias of
    boundary-pixel centres. An algebraic Kåsa fit [3]_ starts an orthogonal
    (geometric) least-squares fit by :func:`scipy.optimize.least_squares`.
    Without a mask, the sphere is the largest 8-connected blob of the mean
    image (the per-pixel median for K >= 3, free of the moving highlights)
    above an Otsu threshold [4]_ (:func:`cv2.threshold` on the image
    scaled to 8 bits), with holes filled.

    *Highlight.* In each image, pixels above the threshold inside the sphere are
    grouped into 8-connected blobs; among the blobs that hold the peak value,
    the one with the largest weight wins, and its centroid with weights
    ``I - threshold`` is the highlight. A saturated plateau has equal weights,
    so its centroid is its geometric centre.

    *Direction.* With ``(row_c, col_c)`` and ``r`` the circle and
    ``(row_h, col_h)`` the highlight, ``N_x = (col_h - col_c)/r``,
    ``N_y = -(row_h - row_c)/r`` (y up), ``N_z = sqrt(1 - N_x² - N_y²)`` and
    ``L = 2 (N·R) N - R`` with ``R = (0, 0, 1)``: the viewer is orthographic
    (a sphere far from a long-focus lens). A highlight error of ``δ`` px moves
    the normal by about ``δ / (r cos θ)`` rad (θ the normal's angle from the
    view axis) and the light by twice that.

    References
    ----------
    .. [1] A. Hertzmann and S. M. Seitz, "Example-based photometric stereo:
       shape reconstruction with general, varying BRDFs", IEEE TPAMI 27(8),
       1254–1264, 2005. https://doi.org/10.1109/TPAMI.2005.158
    .. [2] P. Debevec, "Rendering synthetic objects into real scenes", Proc.
       SIGGRAPH 98, 189–198, 1998. https://doi.org/10.1145/280814.280864
    .. [3] I. Kåsa, "A circle fitting procedure and its error analysis", IEEE
       Trans. Instrum. Meas. IM-25(1), 8–14, 1976.
       https://doi.org/10.1109/TIM.1976.6312298
    .. [4] N. Otsu, "A threshold selection method from gray-level histograms",
       IEEE Trans. Syst. Man Cybern. 9(1), 62–66, 1979.
       https://doi.org/10.1109/TSMC.1979.4310076

    Examples
    --------
    A sphere of radius 24 px centred at (row 32, col 31.5), lit from the camera:

    >>> import numpy as np
    >>> rows, cols = np.mgrid[0:64, 0:64]
    >>> rho2 = ((rows - 32.0) ** 2 + (cols - 31.5) ** 2) / 24**2
    >>> image = np.where(rho2 < 1, 0.1 + np.exp(-rho2 / 0.002), 0.0)
    >>> cal = calibrate_chrome_sphere(image[None])
    >>> [round(v, 1) for v in cal.center_rc_px], round(cal.radius_px, 1)
    ([32.0, 31.5], 24.0)
    >>> print(np.round(cal.directions, 3) + 0.0)
    [[0. 0. 1.]]
    """
    stack, is_color = check_image_stack(images, "images", min_images=1)
    gray = stack.mean(axis=-1, dtype=np.float64) if is_color else stack.astype(np.float64)
    shape = (int(gray.shape[1]), int(gray.shape[2]))
    _check_fraction(highlight_threshold, "highlight_threshold", low_open=True)
    _check_fraction(min_contrast, "min_contrast", low_open=False)
    max_rms = check_positive(max_circle_rms_px, "max_circle_rms_px")
    margin = check_positive(rim_margin_px, "rim_margin_px", allow_zero=True)

    K = gray.shape[0]
    if mask is not None:
        region = ndimage.binary_fill_holes(check_mask(mask, shape, "mask"))
        circle_from = "mask"
    else:
        # With K >= 3 the per-pixel median is the environment reflection alone
        # (each highlight lies in few images): an extended, diffused segment makes
        # a large bright arc that would otherwise take over the Otsu threshold.
        region = _segment_sphere(np.median(gray, axis=0) if K >= 3 else gray.mean(axis=0))
        circle_from = "images"
    center_rc, radius, rms = _fit_circle(region, circle_from)
    if rms > max_rms:
        raise CalibrationError(
            f"the sphere outline (from the {circle_from}) is not a circle: the fitted circle "
            f"(centre row {center_rc[0]:.1f}, col {center_rc[1]:.1f}, radius {radius:.1f} px) "
            f"leaves an RMS residual of {rms:.2f} px > `max_circle_rms_px`={max_rms:g}. "
            "Pass a cleaner `mask` of the sphere, or raise `max_circle_rms_px`."
        )

    rows, cols = np.indices(shape, dtype=np.float64)
    dist = np.hypot(rows - center_rc[0], cols - center_rc[1])
    sphere = region & (dist <= radius)
    if not sphere.any():
        raise CalibrationError(
            f"the fitted circle (radius {radius:.1f} px) holds no pixel of the {circle_from}; "
            "pass a mask of the sphere."
        )

    highlights = np.empty((K, 2))
    peaks = np.empty(K)
    contrasts = np.empty(K)
    areas = np.empty(K, dtype=np.int64)
    spreads = np.empty(K)
    for k in range(K):
        h = _find_highlight(
            gray[k], sphere, rows, cols, dist, k, radius, highlight_threshold, min_contrast, margin
        )
        highlights[k], peaks[k], contrasts[k], areas[k], spreads[k] = h

    normals = np.empty((K, 3))
    normals[:, 0] = (highlights[:, 1] - center_rc[1]) / radius
    normals[:, 1] = -(highlights[:, 0] - center_rc[0]) / radius
    # The rim check keeps N_x² + N_y² < 1; the clip only absorbs rounding.
    normals[:, 2] = np.sqrt(np.clip(1.0 - normals[:, 0] ** 2 - normals[:, 1] ** 2, 0.0, None))
    view_dir = np.array([0.0, 0.0, 1.0])
    directions = 2.0 * (normals @ view_dir)[:, None] * normals - view_dir
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)

    return ChromeSphereCalibration(
        directions=directions,
        center_rc_px=(float(center_rc[0]), float(center_rc[1])),
        radius_px=float(radius),
        circle_rms_px=float(rms),
        circle_from=circle_from,
        sphere_mask=sphere,
        highlights_rc_px=highlights,
        highlight_normals=normals,
        highlight_peak=peaks,
        highlight_contrast=contrasts,
        highlight_area_px=areas,
        highlight_spread_px=spreads,
    )


def _check_fraction(value: Any, name: str, *, low_open: bool) -> float:
    """Validate a number in (0, 1) (``low_open``) or [0, 1)."""
    try:
        val = float(value)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a number; got {value!r}.") from None
    ok = np.isfinite(val) and (val > 0 if low_open else val >= 0) and val < 1
    if not ok:
        interval = "(0, 1)" if low_open else "[0, 1)"
        raise InputError(f"`{name}` must be in {interval}; got {value!r}.")
    return val


def _segment_sphere(mean_image: np.ndarray) -> np.ndarray:
    """Segment the sphere as the largest bright blob of the mean image (Otsu)."""
    low, high = float(mean_image.min()), float(mean_image.max())
    if not high > low:
        raise CalibrationError(
            f"cannot find the sphere: the mean image is flat (every pixel {low:g}), so the "
            "chrome-sphere images show nothing: check the exposure and that the sphere is in "
            "the field (from Python, `mask` can give the sphere's pixels)."
        )
    scaled = np.round((mean_image - low) * (255.0 / (high - low))).astype(np.uint8)
    _, fg = cv2.threshold(scaled, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    labels, count = ndimage.label(fg.astype(bool), structure=_EIGHT)
    if count == 0:  # pragma: no cover - Otsu on a non-flat image keeps the top level
        raise CalibrationError("cannot find the sphere in the mean image; pass `mask`.")
    sizes = np.bincount(labels.ravel())[1:]
    blob = ndimage.binary_fill_holes(labels == 1 + int(np.argmax(sizes)))
    if blob[0].any() or blob[-1].any() or blob[:, 0].any() or blob[:, -1].any():
        raise CalibrationError(
            f"cannot find the sphere: the largest bright blob of the mean image "
            f"({int(blob.sum())} px) touches the image border, so it is not a sphere wholly "
            "in view. Frame the sphere inside the image on a darker background, or pass `mask`."
        )
    return blob


def _fit_circle(region: np.ndarray, source: str) -> tuple[np.ndarray, float, float]:
    """Least-squares circle through the outline of `region`: centre (row, col), radius, RMS."""
    # Midpoints between 4-neighbours of which one is inside: the outline at half a pixel.
    r_h, c_h = np.nonzero(region[:, :-1] != region[:, 1:])
    r_v, c_v = np.nonzero(region[:-1, :] != region[1:, :])
    pts_r = np.concatenate([r_h.astype(np.float64), r_v + 0.5])
    pts_c = np.concatenate([c_h + 0.5, c_v.astype(np.float64)])
    if pts_r.size < 8:
        raise CalibrationError(
            f"the sphere region (from the {source}) has {pts_r.size} outline points inside the "
            "image; at least 8 are needed to fit its circle. Pass a mask of the whole sphere "
            "with background around it."
        )
    # Kåsa: r² + c² = a r + b c + d, linear in (a, b, d).
    design = np.column_stack([pts_r, pts_c, np.ones_like(pts_r)])
    (a, b, d), *_ = np.linalg.lstsq(design, pts_r**2 + pts_c**2, rcond=None)
    start = np.array([a / 2, b / 2, np.sqrt(max(d + a * a / 4 + b * b / 4, 1.0))])

    def residual(p: np.ndarray) -> np.ndarray:
        return np.hypot(pts_r - p[0], pts_c - p[1]) - p[2]

    fit = optimize.least_squares(residual, start, method="lm")
    center = fit.x[:2]
    radius = abs(float(fit.x[2]))
    rms = float(np.sqrt(np.mean(residual(np.array([*center, radius])) ** 2)))
    if not np.isfinite(radius) or radius < _MIN_RADIUS_PX:
        raise CalibrationError(
            f"the sphere circle (from the {source}) has radius {radius:.2f} px < "
            f"{_MIN_RADIUS_PX:g} px, too small to calibrate lights. Image the sphere larger."
        )
    return center, radius, rms


def _find_highlight(
    image: np.ndarray,
    sphere: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    dist: np.ndarray,
    index: int,
    radius: float,
    threshold: float,
    min_contrast: float,
    margin: float,
) -> tuple[np.ndarray, float, float, int, float]:
    """Sub-pixel highlight of one image: (row, col), peak, contrast, area, spread."""
    values = image[sphere]
    peak = float(values.max())
    median = float(np.median(values))
    contrast = (peak - median) / abs(peak) if peak != 0 else 0.0
    if not (peak > median and contrast >= min_contrast):
        raise CalibrationError(
            f"image {index} has no highlight on the sphere: its peak {peak:g} is not clearly "
            f"above the sphere's median {median:g} (contrast {contrast:.2f} < `min_contrast`="
            f"{min_contrast:g}). Check that the light of image {index} was on and reflects "
            "in the sphere."
        )
    level = median + threshold * (peak - median)
    above = sphere & (image > level)
    labels, _ = ndimage.label(above, structure=_EIGHT)
    weights = np.where(above, image - level, 0.0)
    with_peak = np.unique(labels[sphere & (image == peak)])
    totals = ndimage.sum_labels(weights, labels, with_peak)
    blob = labels == with_peak[int(np.argmax(totals))]
    w = weights[blob]
    r_b, c_b = rows[blob], cols[blob]
    total = float(w.sum())
    row_h, col_h = float(w @ r_b) / total, float(w @ c_b) / total
    spread = float(np.sqrt((w @ ((r_b - row_h) ** 2 + (c_b - col_h) ** 2)) / total))
    outer = float(dist[blob].max())
    if outer > radius - margin:
        raise CalibrationError(
            f"the highlight of image {index} (centroid row {row_h:.1f}, col {col_h:.1f}) "
            f"touches the sphere's rim: a blob pixel lies {outer:.1f} px from the centre, "
            f"within `rim_margin_px`={margin:g} of the radius {radius:.1f} px. The light is "
            "(nearly) behind the sphere; move it toward the camera."
        )
    return np.array([row_h, col_h]), peak, contrast, int(blob.sum()), spread


# --------------------------------------------------------------------------- point lights


@dataclass(frozen=True)
class PointLightCalibration:
    """Result of :func:`calibrate_point_lights`.

    Arrays are read-only. Positions are in mm in lumiform's scene frame: x right,
    y up, origin at the image centre, z up toward the camera from the base
    plane ``z = 0``.

    Attributes
    ----------
    positions_mm : numpy.ndarray, shape (K, 3), float64
        Least-squares intersection of each light's reflected rays.
    miss_mm : numpy.ndarray, shape (K,), float64
        Root-mean-square distance of the light's position from its M rays: 0 for
        rays that meet in one point; a few tenths of a mm is normal for an
        extended (diffused) light, whose highlight is not one point.
    ray_spread_deg : numpy.ndarray, shape (K,), float64
        Largest angle between two rays of the light: the triangulation angle.
    sphere_centers_mm : numpy.ndarray, shape (M, 3), float64
        Centre of the sphere in each capture (z = its radius: it rests on the
        base plane).
    spheres : tuple of ChromeSphereCalibration
        The per-capture calibrations (circle, highlights, directions).
    """

    positions_mm: np.ndarray
    miss_mm: np.ndarray
    ray_spread_deg: np.ndarray
    sphere_centers_mm: np.ndarray
    spheres: tuple[ChromeSphereCalibration, ...]

    def __post_init__(self) -> None:
        for name in ("positions_mm", "miss_mm", "ray_spread_deg", "sphere_centers_mm"):
            view = np.asarray(getattr(self, name)).view()
            view.flags.writeable = False
            object.__setattr__(self, name, view)


def _pixel_size(pixel_size_mm: Any) -> tuple[float, float]:
    """Validate ``(dx, dy)`` in mm (a single number means square pixels)."""
    values = np.atleast_1d(np.asarray(pixel_size_mm, dtype=object))
    if values.shape not in ((1,), (2,)):
        raise InputError(
            f"`pixel_size_mm` must be a number or a pair (dx, dy); got {pixel_size_mm!r}."
        )
    dx = check_positive(values[0], "pixel_size_mm")
    dy = check_positive(values[-1], "pixel_size_mm")
    return dx, dy


def light_positions_from_chrome_spheres(
    stacks: Any,
    /,
    *,
    pixel_size_mm: Any,
    sphere_radius_mm: float,
    masks: Any = None,
) -> np.ndarray:
    """Point-light positions in mm from chrome-sphere captures at two or more places.

    Shorthand for ``calibrate_point_lights(...).positions_mm``; see
    :func:`calibrate_point_lights`.

    Returns
    -------
    numpy.ndarray, shape (K, 3), float64
        Light positions in mm (x right, y up, origin at the image centre, z above
        the base plane).
    """
    return calibrate_point_lights(
        stacks, pixel_size_mm=pixel_size_mm, sphere_radius_mm=sphere_radius_mm, masks=masks
    ).positions_mm


def calibrate_point_lights(
    stacks: Any,
    /,
    *,
    pixel_size_mm: Any,
    sphere_radius_mm: float,
    masks: Any = None,
    max_radius_error: float = 0.1,
) -> PointLightCalibration:
    """Triangulate point-light positions from a chrome sphere at M >= 2 positions.

    Parameters
    ----------
    stacks : sequence of array_like, each (K, H, W) or (K, H, W, 3)
        For each of the M captures, one image of the sphere per light, the
        lights in the same order; the sphere rests on the base plane at a
        different place in each capture.
    pixel_size_mm : float or tuple of float
        ``(dx, dy)`` of the camera on the base plane (orthographic).
    sphere_radius_mm : float
        Measured radius of the sphere.
    masks : sequence of (array_like or None), optional
        A sphere mask per capture (see :func:`calibrate_chrome_sphere`).
    max_radius_error : float, optional
        Largest accepted relative difference between the imaged radius
        (``radius_px · dx``) and `sphere_radius_mm`. Default 0.1.

    Returns
    -------
    PointLightCalibration

    Raises
    ------
    InputError
        Fewer than two captures, stacks of different light counts or image
        sizes, a malformed option.
    CalibrationError
        A capture fails :func:`calibrate_chrome_sphere`; the imaged sphere is not
        `sphere_radius_mm` big; two captures put the sphere less than one
        radius apart; or the rays of a light are nearly parallel (spread below
        1°), so they do not fix its distance.

    Notes
    -----
    Each capture m is calibrated with :func:`calibrate_chrome_sphere`. Its
    circle gives the sphere's centre ``C_m = (x_c, y_c, R)`` in mm (it rests on
    the base plane, so the centre is R above it) and each highlight the sphere
    normal ``N_mk`` and the mirror direction ``L_mk``. The light lies on the ray
    ``P_mk + t L_mk`` from the highlight point ``P_mk = C_m + R N_mk``. The
    position minimising the summed squared distance to the M rays,

    ``S_k = (Σ_m (I − L_mk L_mkᵀ))⁻¹ Σ_m (I − L_mk L_mkᵀ) P_mk``,

    is the point-light calibration of Quéau et al. [1]_ (Sec. 4, from
    reflections on spheres at known places) reduced to its linear core. For
    an extended, diffused source it converges on the source's bright centroid.

    References
    ----------
    .. [1] Y. Quéau, B. Durix, T. Wu, D. Cremers, F. Lauze and J.-D. Durou,
       "LED-based photometric stereo: modeling, calibration and numerical
       solution", J. Math. Imaging Vis. 60, 313–340, 2018.
       https://doi.org/10.1007/s10851-017-0761-1
    """
    try:
        captures = list(stacks)
    except TypeError:
        raise InputError("`stacks` must be a sequence of image stacks.") from None
    if len(captures) < 2:
        raise InputError(
            f"`stacks` must hold at least 2 captures of the sphere at different places; "
            f"got {len(captures)}."
        )
    if masks is None:
        mask_list: list[Any] = [None] * len(captures)
    else:
        mask_list = list(masks)
        if len(mask_list) != len(captures):
            raise InputError(
                f"`masks` must hold one entry per capture ({len(captures)}); got {len(mask_list)}."
            )
    dx, dy = _pixel_size(pixel_size_mm)
    radius = check_positive(sphere_radius_mm, "sphere_radius_mm")
    tol = check_positive(max_radius_error, "max_radius_error")
    first = np.shape(captures[0])
    spheres = []
    centers = np.empty((len(captures), 3))
    for m, (stack, mask) in enumerate(zip(captures, mask_list, strict=True)):
        if np.shape(stack)[:3] != first[:3]:
            raise InputError(
                f"`stacks[{m}]` has shape {np.shape(stack)}; every capture must match "
                f"`stacks[0]` {first} (same lights, same camera)."
            )
        try:
            cal = calibrate_chrome_sphere(stack, mask=mask)
        except CalibrationError as exc:
            raise CalibrationError(f"capture {m}: {exc}") from exc
        H, W = first[1], first[2]
        row, col = cal.center_rc_px
        centers[m] = ((col - (W - 1) / 2) * dx, ((H - 1) / 2 - row) * dy, radius)
        imaged = cal.radius_px * np.sqrt(dx * dy)
        if abs(imaged - radius) > tol * radius:
            raise CalibrationError(
                f"capture {m}: the sphere is imaged with radius {imaged:.2f} mm "
                f"({cal.radius_px:.1f} px at {dx:g} x {dy:g} mm), not `sphere_radius_mm`="
                f"{radius:g} mm (tolerance {tol:.0%}). Check the pixel size and the sphere."
            )
        spheres.append(cal)
    for a in range(len(captures)):
        for b in range(a):
            gap = float(np.linalg.norm(centers[a, :2] - centers[b, :2]))
            if gap < radius:
                raise CalibrationError(
                    f"captures {b} and {a} put the sphere {gap:.1f} mm apart, less than its "
                    f"radius {radius:g} mm: the rays of a light would be nearly parallel. "
                    "Move the sphere across the field between captures."
                )
    K = first[0]
    positions = np.empty((K, 3))
    miss = np.empty(K)
    spread = np.empty(K)
    eye = np.eye(3)
    for k in range(K):
        points = np.stack(
            [c + radius * s.highlight_normals[k] for c, s in zip(centers, spheres, strict=True)]
        )
        rays = np.stack([s.directions[k] for s in spheres])
        cos = np.clip(rays @ rays.T, -1.0, 1.0)
        spread[k] = float(np.degrees(np.arccos(cos.min())))
        if spread[k] < _MIN_RAY_SPREAD_DEG:
            raise CalibrationError(
                f"light {k}: its rays from the {len(captures)} sphere positions spread by "
                f"{spread[k]:.2f}° < {_MIN_RAY_SPREAD_DEG:g}°, so they do not fix its distance "
                "(a distant light, or sphere positions too close together). Move the sphere "
                "farther across the field, or calibrate it as a distant light."
            )
        projectors = eye[None] - rays[:, :, None] * rays[:, None, :]
        positions[k] = np.linalg.solve(
            projectors.sum(axis=0), np.einsum("mij,mj->i", projectors, points)
        )
        off = np.einsum("mij,mj->mi", projectors, positions[k] - points)
        miss[k] = float(np.sqrt(np.mean(np.sum(off**2, axis=1))))
    return PointLightCalibration(positions, miss, spread, centers, tuple(spheres))


def light_intensities_from_flat(
    images: Any,
    light_positions_mm: Any,
    /,
    *,
    pixel_size_mm: Any,
    mask: Any = None,
    led_axis: Any = (0.0, 0.0, -1.0),
    anisotropy: float = 1.0,
    target_height_mm: float = 0.0,
) -> np.ndarray:
    """Relative point-light intensities from images of a flat uniform white target.

    Parameters
    ----------
    images : array_like, shape (K, H, W)
        One image of the target per light, any real dtype; not modified.
    light_positions_mm : array_like, shape (K, 3)
        Calibrated light positions (scene frame, mm), e.g. from
        :func:`light_positions_from_chrome_spheres`.
    pixel_size_mm : float or tuple of float
        ``(dx, dy)`` on the target.
    mask : array_like of bool, shape (H, W), optional
        Pixels of the target to use (default: all).
    led_axis : array_like, shape (3,)
        Principal direction of the LEDs (unit; default straight down).
    anisotropy : float
        Exponent μ of the LED's emission lobe ``cos^μ`` (1 = Lambertian).
    target_height_mm : float
        Height of the target above the base plane.

    Returns
    -------
    numpy.ndarray, shape (K,), float64
        ``φ_k`` normalised to mean 1, to pass as ``light_intensities`` to
        :func:`lumiform.photometric.nearlight.solve_near`.

    Raises
    ------
    InputError
        Malformed inputs, a light at or below the target, or an image without
        signal inside the mask.

    Notes
    -----
    On a plane of uniform albedo with normal ``n = (0, 0, 1)``, the LED model of
    Quéau et al. [1]_ predicts ``I_k(x) = ρ φ_k (n_s·(−d_k))^μ (n·d_k) / r_k²``
    with ``d_k`` the unit vector from the target point to the light and ``r_k``
    its distance. ``φ_k`` (times the unknown ρ) is the median over the mask of
    ``I_k / g_k`` with ``g_k`` the geometric factor; dividing by the mean over
    the lights removes ρ.

    References
    ----------
    .. [1] Y. Quéau et al., "LED-based photometric stereo: modeling, calibration
       and numerical solution", J. Math. Imaging Vis. 60, 313–340, 2018.
       https://doi.org/10.1007/s10851-017-0761-1
    """
    from lumiform._grid import grid_mm
    from lumiform.photometric.nearlight import check_led_model, check_light_positions, led_factors

    stack, is_color = check_image_stack(images, "images", min_images=1)
    if is_color:
        raise InputError(
            f"`images` must be gray, shape (K, H, W); got {tuple(stack.shape)}. Average the "
            "colour channels first."
        )
    K, H, W = (int(v) for v in stack.shape)
    positions = check_light_positions(light_positions_mm, count=K)
    axis, mu = check_led_model(led_axis, anisotropy)
    dx, dy = _pixel_size(pixel_size_mm)
    z0 = float(target_height_mm)
    if not np.isfinite(z0):
        raise InputError(f"`target_height_mm` must be finite; got {target_height_mm!r}.")
    low = positions[:, 2] <= z0
    if low.any():
        k = int(np.argmax(low))
        raise InputError(
            f"light {k} at z = {positions[k, 2]:g} mm is not above the target at "
            f"z = {z0:g} mm; a flat target must be lit from above."
        )
    region = check_mask(mask, (H, W), "mask")
    x, y = grid_mm((H, W), (dx, dy))
    points = np.stack([x[region], y[region], np.full(int(region.sum()), z0)], axis=1)
    up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), points.shape)
    gains = led_factors(points, positions, axis, mu)  # (N, K, 3)
    geometry = np.einsum("nkj,nj->nk", gains, up)
    values = stack[:, region].astype(np.float64).T  # (N, K)
    phi = np.median(values / geometry, axis=0)
    if not np.all(phi > 0):
        k = int(np.argmin(phi))
        raise InputError(
            f"image {k} of the flat target has no signal inside the mask (median ratio "
            f"{phi[k]:g}); check that light {k} was on."
        )
    return phi / phi.mean()
