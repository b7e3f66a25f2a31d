"""Defect detection: connected regions of deviation beyond a threshold.

Pixels whose signed deviation exceeds ``threshold_mm`` in magnitude (and, with
a golden model, whose score exceeds ``threshold_sigma`` spreads) are grouped
into 8-connected regions (``cv2.connectedComponentsWithStats``), negative and
positive deviations separately. Pixels within ``edge_margin_px`` of the image
border or of an invalid pixel are never part of a region: interpolation and
reconstruction ringing there are edge effects, not defects.

Each region is classified:

* **missing** — negative, and the material lost is at least
  ``missing_fraction`` of the reference height above the base (needs the
  reference);
* **crack** — negative and long and thin: ``sqrt(λ₁/λ₂) ≥ crack_elongation``
  for the eigenvalues of the second moments of the region's pixel centres
  (each pixel counted as a uniform square, so a one-pixel line has a width);
* **dent** — other negative regions; **bump** — positive regions.

Sizes are measured against a **local fit**, not the thresholded pixels alone
(the threshold only finds the region): a quadratic (a plane where the ring has
fewer than 24 pixels) is fitted (twice, the second time without residuals
beyond 3 robust spreads) to a ring of pixels around the region
(``LOCAL_GUARD_PX`` to ``LOCAL_GUARD_PX + LOCAL_RING_PX`` pixels from it,
without other regions), and ``d`` is the deviation from it, signed toward the
defect; half the change from the plane's fit to the quadratic's over the
region is the uncertainty of that form. Then

* **depth** = the mean of ``d`` over the region's core (the region eroded by
  two pixels, or one where two leave less than a third of it): the level of
  the defect's bottom, unbiased for a flat-bottomed
  defect, where the largest |deviation| is biased up by the noise; for a thin
  region (even the one-pixel core under a third of it: a scratch two or three
  pixels wide)
  the mean of each pixel's deepest neighbour in the region (its bottom line,
  which the resampling of the alignment blurs into the walls); for a
  pointed defect the largest ``d`` less ``(sqrt(2 ln n) + 1) σ`` (more than
  the noise lifts the largest of the region's ``n`` values) where that is deeper;
* **volume** = Σ ``d``·dx·dy over the region grown by ``LOCAL_GUARD_PX``
  (the wall pixels interpolated to part depth included);
* **area** = volume / the core's mean, the area of the flat-bottomed defect of
  the same level and volume: a pixel the defect covers in part counts in part
  (sub-pixel area), where the pixel count moves with the threshold and the noise;
* **max depth** = the largest ``d`` in the region; peak deviation its signed value;
* the standard uncertainties of depth and area (``depth_sigma_mm``,
  ``area_sigma_mm2``) from the ring's robust spread ``σ`` (1.4826 × the median
  absolute residual, times ``sqrt((1 + 2ρ_x)(1 + 2ρ_y))`` for the lag-one
  correlations ``ρ`` of the ring's residuals, which the alignment's resampling
  brings), the fit's covariance and the form's: ``σ²/n_core + var(fit over the
  core) + u_form²`` for the depth, and for the area the noise of the volume, of
  the level and of the fit (which moves both together), propagated through
  ``volume / level``.

A rule decides with these uncertainties (:func:`lumiform.inspect.judge`, the
recipe's ``guard_band``, after ISO 14253-1): a defect whose measured size is
within ``guard_band`` uncertainties below the rule's limit is not shown to be
smaller than the limit and counts.

Length and width ``sqrt(12 λ)`` (exact for a uniform rectangle); bounding box
over pixel edges; centroid of the pixel centres; all in mm, x right, y up, 0 at
the image centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform._checks import check_positive, shape_str
from lumiform.errors import InputError
from lumiform.types import HeightMap

__all__ = ["DEFECT_KINDS", "LOCAL_GUARD_PX", "LOCAL_RING_PX", "Defect", "find_defects"]

#: Defect classes, in the order they are tested.
DEFECT_KINDS = ("missing", "crack", "dent", "bump")
#: Pixels around a region that belong to it for its volume (its walls, interpolated
#: between the part and the defect's bottom) and are left out of the local fit.
LOCAL_GUARD_PX = 2
#: Width in pixels of the ring around the guard band that the local plane is fitted to.
LOCAL_RING_PX = 4

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)  # cv2.MORPH_CROSS, 3 x 3
_SQUARE = np.ones((3, 3), np.uint8)  # cv2.MORPH_RECT, 3 x 3
#: Ring pixels from which the local fit is a quadratic, not a plane.
_MIN_RING_QUADRATIC = 24


@dataclass(frozen=True)
class Defect:
    """One connected region of out-of-tolerance deviation.

    Attributes
    ----------
    kind : str
        One of :data:`DEFECT_KINDS`.
    area_mm2 : float
        Sub-pixel area: volume / depth (module notes).
    max_depth_mm : float
        Largest deviation from the local fit, toward the defect.
    volume_mm3 : float
        Σ deviation from the local fit × pixel area over the region and its walls.
    peak_deviation_mm : float
        Signed deviation of largest magnitude (negative for dents).
    centroid_mm : (float, float)
        ``(x, y)`` of the pixel centres.
    bbox_mm : (float, float, float, float)
        ``(x_min, y_min, x_max, y_max)`` over pixel edges.
    length_mm, width_mm : float
        Extent along the major and minor axes of the second moments.
    n_pixels : int
        Pixels in the region.
    max_score : float or None
        Largest |deviation| / spread (golden model only).
    threshold_mm, threshold_sigma : float or None
        The detection thresholds that found it.
    depth_mm : float or None
        Depth of the bottom against the local fit (module notes); None for a defect
        stored before it was measured (rules then use `max_depth_mm`).
    depth_sigma_mm, area_sigma_mm2 : float or None
        Standard uncertainties of `depth_mm` and `area_mm2` (None: not known).
    """

    kind: str
    area_mm2: float
    max_depth_mm: float
    volume_mm3: float
    peak_deviation_mm: float
    centroid_mm: tuple[float, float]
    bbox_mm: tuple[float, float, float, float]
    length_mm: float
    width_mm: float
    n_pixels: int
    max_score: float | None = None
    threshold_mm: float | None = None
    threshold_sigma: float | None = None
    depth_mm: float | None = None
    depth_sigma_mm: float | None = None
    area_sigma_mm2: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dictionary (tuples as lists)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["centroid_mm"] = list(self.centroid_mm)
        out["bbox_mm"] = list(self.bbox_mm)
        return out


def find_defects(
    deviation: HeightMap,
    /,
    *,
    threshold_mm: float | None = None,
    score: Any = None,
    threshold_sigma: float | None = None,
    reference: HeightMap | None = None,
    min_area_mm2: float = 0.0,
    edge_margin_px: int = 2,
    crack_elongation: float = 5.0,
    missing_fraction: float = 0.75,
) -> tuple[Defect, ...]:
    """Find and classify connected out-of-tolerance regions of a deviation map.

    Parameters
    ----------
    deviation : HeightMap
        Signed deviation in mm (measured − reference), NaN where invalid.
    threshold_mm : float, optional
        |deviation| above which a pixel is out of tolerance.
    score : array_like, shape (H, W), optional
        Deviation in units of the golden model's spread.
    threshold_sigma : float, optional
        |score| above which a pixel is out of tolerance (needs `score`). With
        both thresholds a pixel must exceed both.
    reference : HeightMap, optional
        Reference heights above the base (leveled), for the ``missing`` class.
    min_area_mm2 : float
        Regions smaller than this are dropped (noise).
    edge_margin_px : int
        Pixels this close to the image border or to an invalid pixel are ignored.
    crack_elongation : float
        Length/width ratio from which a negative region is a crack.
    missing_fraction : float
        Fraction of the reference height lost from which a region is missing material.

    Returns
    -------
    tuple of Defect
        Sorted by decreasing volume.

    Raises
    ------
    InputError
        No threshold, `threshold_sigma` without `score`, or mismatched shapes.

    Examples
    --------
    >>> dev = np.zeros((40, 40)); dev[10:20, 10:20] = -0.2
    >>> (d,) = find_defects(HeightMap(dev, (0.1, 0.1)), threshold_mm=0.05)
    >>> d.kind, round(d.area_mm2, 3), round(d.volume_mm3, 4)
    ('dent', 1.0, 0.2)
    """
    import cv2  # on first use: OpenCV costs a quarter of a second to import

    if threshold_mm is None and threshold_sigma is None:
        raise InputError("pass `threshold_mm`, `threshold_sigma` (with `score`) or both.")
    z = np.asarray(deviation.z_mm, dtype=np.float64)
    valid = np.isfinite(z)
    with np.errstate(invalid="ignore"):
        if threshold_mm is not None:
            # NaN compares False: invalid pixels never exceed
            exceed = np.abs(z) > check_positive(threshold_mm, "threshold_mm")
        else:
            exceed = valid.copy()
        sc = None
        if threshold_sigma is not None:
            if score is None:
                raise InputError(
                    "`threshold_sigma` needs `score` (from a golden-model comparison)."
                )
            sc = np.asarray(score, dtype=np.float64)
            if sc.shape != z.shape:
                raise InputError(
                    f"`score` must have shape {shape_str(z.shape)}; got {shape_str(sc.shape)}."
                )
            ts = check_positive(threshold_sigma, "threshold_sigma")
            valid &= np.isfinite(sc)
            exceed &= np.abs(sc) > ts
    margin = int(edge_margin_px)
    if margin < 0:
        raise InputError(f"`edge_margin_px` must be >= 0; got {edge_margin_px!r}.")
    if margin:
        # 4-connected erosion `margin` times with the outside invalid: the pixels
        # farther than `margin` steps from the border and from every invalid pixel
        core = cv2.erode(
            valid.view(np.uint8),
            _CROSS,
            iterations=margin,
            borderType=cv2.BORDER_CONSTANT,
            borderValue=0,
        ).view(bool)
        exceed &= core
    else:
        exceed &= valid
    ref_z = None
    if reference is not None:
        ref_z = np.asarray(reference.z_mm, dtype=np.float64)
        if ref_z.shape != z.shape:
            raise InputError(
                f"`reference` must have shape {shape_str(z.shape)}; got {shape_str(ref_z.shape)}."
            )
    H, W = z.shape
    dx, dy = deviation.pixel_size_mm
    pixel_area = dx * dy
    min_pixels = max(
        1,
        int(
            np.ceil(
                check_positive(min_area_mm2, "min_area_mm2", allow_zero=True) / pixel_area - 1e-9
            )
        ),
    )
    found: list[Defect] = []
    local = _Local(z, valid, exceed)
    for sign in (-1.0, 1.0):
        part = exceed & (z < 0) if sign < 0 else exceed & (z > 0)
        rows, cols = np.flatnonzero(part.any(axis=1)), np.flatnonzero(part.any(axis=0))
        if rows.size == 0:
            continue
        # label only inside the box of all candidate pixels (most maps have few)
        r0, c0 = int(rows[0]), int(cols[0])
        n, labels, stats, _centroids = cv2.connectedComponentsWithStats(
            np.ascontiguousarray(part[r0 : rows[-1] + 1, c0 : cols[-1] + 1]).view(np.uint8),
            connectivity=8,
            ltype=cv2.CV_32S,
        )
        for lab in range(1, n):
            left, top, width, height, count = (int(v) for v in stats[lab])
            if count < min_pixels:
                continue
            inside = labels[top : top + height, left : left + width] == lab
            top, left = top + r0, left + c0
            sl = (slice(top, top + height), slice(left, left + width))
            dz = z[sl][inside]
            size = local.measure(inside, top, left, sign, pixel_area)
            rr, cc = np.nonzero(inside)
            xs = (cc + left - (W - 1) / 2.0) * dx
            ys = ((H - 1) / 2.0 - (rr + top)) * dy
            kind = _classify(
                sign,
                dz,
                xs,
                ys,
                ref_z[sl][inside] if ref_z is not None else None,
                (dx, dy),
                crack_elongation,
                missing_fraction,
            )
            length, width_mm = _extent(xs, ys, (dx, dy))
            found.append(
                Defect(
                    kind=kind,
                    area_mm2=size.area_mm2,
                    max_depth_mm=size.max_depth_mm,
                    volume_mm3=size.volume_mm3,
                    peak_deviation_mm=sign * size.max_depth_mm,
                    centroid_mm=(float(xs.mean()), float(ys.mean())),
                    bbox_mm=(
                        float(xs.min() - dx / 2),
                        float(ys.min() - dy / 2),
                        float(xs.max() + dx / 2),
                        float(ys.max() + dy / 2),
                    ),
                    length_mm=length,
                    width_mm=width_mm,
                    n_pixels=int(dz.size),
                    max_score=None if sc is None else float(np.abs(sc[sl][inside]).max()),
                    threshold_mm=None if threshold_mm is None else float(threshold_mm),
                    threshold_sigma=None if threshold_sigma is None else float(threshold_sigma),
                    depth_mm=size.depth_mm,
                    depth_sigma_mm=size.depth_sigma_mm,
                    area_sigma_mm2=size.area_sigma_mm2,
                )
            )
    return tuple(sorted(found, key=lambda d: -d.volume_mm3))


@dataclass(frozen=True)
class _Size:
    area_mm2: float
    area_sigma_mm2: float
    depth_mm: float
    depth_sigma_mm: float
    max_depth_mm: float
    volume_mm3: float


class _Local:
    """The measurement of a region against a plane fitted around it (module notes)."""

    def __init__(self, z: np.ndarray, valid: np.ndarray, exceed: np.ndarray) -> None:
        self.z, self.valid, self.exceed = z, valid, exceed
        self.reach = LOCAL_GUARD_PX + LOCAL_RING_PX

    def measure(
        self, inside: np.ndarray, top: int, left: int, sign: float, pixel_area: float
    ) -> _Size:
        import cv2  # on first use (see find_defects)

        H, W = self.z.shape
        h, w = inside.shape
        m = self.reach
        r0, c0 = max(top - m, 0), max(left - m, 0)
        r1, c1 = min(top + h + m, H), min(left + w + m, W)
        region = np.zeros((r1 - r0, c1 - c0), np.uint8)
        region[top - r0 : top - r0 + h, left - c0 : left - c0 + w] = inside
        z = self.z[r0:r1, c0:c1]
        valid = self.valid[r0:r1, c0:c1]
        others = self.exceed[r0:r1, c0:c1] & ~region.view(bool)
        # the other regions and their guard bands belong to neither the walls nor the ring
        others = cv2.dilate(others.view(np.uint8), _SQUARE, iterations=LOCAL_GUARD_PX).view(bool)
        grown = cv2.dilate(region, _SQUARE, iterations=LOCAL_GUARD_PX).view(bool)
        outer = cv2.dilate(region, _SQUARE, iterations=m).view(bool)
        ring = outer & ~grown & valid & ~others
        walls = grown & valid & ~(others & ~region.view(bool))
        rows, cols = np.nonzero(ring)
        base = np.zeros_like(z)
        sigma, u_form, n_ring = 0.0, 0.0, rows.size
        fit: tuple[np.ndarray, np.ndarray] | None = None  # the fit's covariance and terms
        if n_ring >= 3:
            grid = np.indices(z.shape)
            rr, cc = grid[0], grid[1]
            centre = rows.mean(), cols.mean()
            plane, sigma, n_ring, fit = _ring_fit(z[rows, cols], rows, cols, centre, rr, cc, False)
            base = plane
            if n_ring >= _MIN_RING_QUADRATIC:
                # the surroundings' curvature (form the reference does not hold, smooth
                # noise) from a quadratic over the ring, which surrounds the region; the
                # change from the plane is the uncertainty of the form
                quad, sigma_q, n_q, fit_q = _ring_fit(
                    z[rows, cols], rows, cols, centre, rr, cc, True
                )
                inner = region.view(bool) & valid
                u_form = 0.5 * abs(float((quad - plane)[inner].mean())) if inner.any() else 0.0
                base, sigma, n_ring, fit = quad, sigma_q, n_q, fit_q
        d = sign * (z - base)
        # the noise of neighbouring pixels is correlated (the alignment's resampling
        # averages neighbours): a mean over n pixels varies by σ² F / n, not σ² / n
        sigma *= np.sqrt(_correlation_factor(np.where(ring, z - base, np.nan)))
        inside_full = region.view(bool) & valid
        n_region = int(inside_full.sum())
        # the core: two pixels in from the region's edge where that leaves a third of it
        # (a wall pixel partly covered and then resampled reaches two pixels in), else one
        values, level_mask = d[:0], inside_full
        for depth_px in (2, 1):
            core = cv2.erode(
                region, _SQUARE, iterations=depth_px, borderType=cv2.BORDER_CONSTANT, borderValue=0
            )
            level_mask = core.view(bool) & valid
            values = d[level_mask]
            if values.size >= n_region / 3:
                break
        if values.size < n_region / 3:
            level_mask = inside_full
            # thin (a scratch two or three pixels wide): each pixel's deepest neighbour
            # within the region, its bottom line, which resampling the map blurs into
            # the walls' pixels
            deepest = cv2.dilate(np.where(inside_full, d, -np.inf).astype(np.float64), _SQUARE)
            values = deepest[inside_full]
            # a pixel's deepest neighbour is also its neighbours': about a third of the
            # values are independent (a line three pixels wide)
            n_depth = max(values.size // 3, 1)
        else:
            n_depth = values.size
        max_depth = float(d[inside_full].max())
        # a pointed defect (no flat bottom): its largest deviation less what the noise
        # can lift the largest of the region's n values by (sqrt(2 ln n) + 1 spreads,
        # the expected maximum of n normal values and one more), where that is deeper
        # than the core's mean
        level = float(values.mean())
        lift = np.sqrt(2.0 * np.log(max(int(inside_full.sum()), 2))) + 1.0
        depth = max(level, max_depth - lift * sigma)
        n_walls = int(walls.sum())
        # the noise of the walls' pixels is summed as it is (clipped, it would bias up)
        volume = max(float(d[walls].sum() * pixel_area), 0.0)
        # the fit's error e(x) = t(x)ᵀ δc, δc of covariance σ² C: its mean over the level's
        # pixels (m) and its sum over the walls (w) move the level and the volume together
        if fit is not None:
            cov, terms = fit
            at_level = terms[:, level_mask].mean(axis=1)
            w = terms[:, walls].sum(axis=1)
        else:
            cov, at_level, w = np.zeros((1, 1)), np.zeros(1), np.zeros(1)
        var_level_fit = sigma**2 * float(at_level @ cov @ at_level)
        depth_sigma = float(np.sqrt(sigma**2 / n_depth + var_level_fit + u_form**2))
        if level > 0:
            area = volume / level
            g = pixel_area * w - area * at_level
            var_area = (
                sigma**2 * (n_walls * pixel_area**2 + area**2 / n_depth)
                + sigma**2 * float(g @ cov @ g)
                + ((n_walls * pixel_area - area) * u_form) ** 2
            )
            area_sigma = float(np.sqrt(var_area) / level)
        else:  # a region that does not stand out of its surroundings
            area, area_sigma = float(inside_full.sum() * pixel_area), 0.0
        return _Size(area, area_sigma, depth, depth_sigma, max_depth, volume)


def _correlation_factor(res: np.ndarray) -> float:
    """``F = (1 + 2ρ_x)(1 + 2ρ_y)`` from the lag-one correlations of `res` (NaN: unused).

    The variance of a mean over a patch of pixels whose noise is correlated with its
    neighbours' only (as after bilinear resampling), relative to independent pixels;
    at least 1.
    """

    def rho(a: np.ndarray, b: np.ndarray) -> float:
        both = np.isfinite(a) & np.isfinite(b)
        if both.sum() < 8:
            return 0.0
        a, b = a[both], b[both]
        den = np.sqrt(float((a * a).sum() * (b * b).sum()))
        return float((a * b).sum()) / den if den > 0 else 0.0

    rx = rho(res[:, 1:], res[:, :-1])
    ry = rho(res[1:, :], res[:-1, :])
    return max((1.0 + 2.0 * max(rx, 0.0)) * (1.0 + 2.0 * max(ry, 0.0)), 1.0)


def _ring_fit(
    values: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    centre: tuple[float, float],
    rr: np.ndarray,
    cc: np.ndarray,
    quadratic: bool,
) -> tuple[np.ndarray, float, int, tuple[np.ndarray, np.ndarray]]:
    """A plane (or quadratic) fitted to the ring, then again without its outliers.

    Outliers: residuals beyond 3 robust spreads. Returns the fit's values on the window
    (`rr`, `cc`), the spread, the pixels kept, and ``(C, terms)``: ``(DᵀD)⁻¹`` of the
    kept rows (the coefficients' covariance is ``σ² C``) and the fit's terms on the
    window, shape (P, h, w).
    """

    def terms(r: np.ndarray, c: np.ndarray) -> list[np.ndarray]:
        r, c = r - centre[0], c - centre[1]
        out = [np.ones_like(r, dtype=np.float64), r, c]
        return [*out, r * r, r * c, c * c] if quadratic else out

    design = np.stack(terms(rows.astype(np.float64), cols.astype(np.float64)), axis=1)
    keep = np.ones(values.size, bool)
    sigma = 0.0
    for _ in range(2):
        coef, *_ = np.linalg.lstsq(design[keep], values[keep], rcond=None)
        res = values - design @ coef
        sigma = 1.4826 * float(np.median(np.abs(res[keep])))
        if sigma > 0 and (np.abs(res) <= 3.0 * sigma).sum() >= design.shape[1]:
            keep = np.abs(res) <= 3.0 * sigma
    window = np.stack(terms(rr.astype(np.float64), cc.astype(np.float64)))
    kept = design[keep]
    cov = np.linalg.pinv(kept.T @ kept)
    return np.tensordot(coef, window, axes=1), sigma, int(keep.sum()), (cov, window)


def _moments(xs: np.ndarray, ys: np.ndarray, pixel_size_mm: tuple[float, float]) -> np.ndarray:
    """Eigenvalues (descending) of the second moments, each pixel a uniform square."""
    dx, dy = pixel_size_mm
    cov = np.cov(np.stack([xs, ys]), bias=True) if xs.size > 1 else np.zeros((2, 2))
    cov = cov + np.diag([dx**2 / 12.0, dy**2 / 12.0])
    return np.sort(np.linalg.eigvalsh(cov))[::-1]


def _extent(
    xs: np.ndarray, ys: np.ndarray, pixel_size_mm: tuple[float, float]
) -> tuple[float, float]:
    lam = _moments(xs, ys, pixel_size_mm)
    return float(np.sqrt(12.0 * lam[0])), float(np.sqrt(12.0 * max(lam[1], 0.0)))


def _classify(
    sign: float,
    dz: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    ref: np.ndarray | None,
    pixel_size_mm: tuple[float, float],
    crack_elongation: float,
    missing_fraction: float,
) -> str:
    if sign > 0:
        return "bump"
    if ref is not None:
        material = np.clip(np.where(np.isfinite(ref), ref, 0.0), 0.0, None).sum()
        if material > 0 and (-dz).sum() >= missing_fraction * material:
            return "missing"
    lam = _moments(xs, ys, pixel_size_mm)
    if np.sqrt(lam[0] / lam[1]) >= crack_elongation:
        return "crack"
    return "dent"
