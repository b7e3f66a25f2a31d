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

Sizes: area = pixels × dx·dy; max depth = largest |deviation|; volume =
Σ |deviation|·dx·dy over the region; length and width ``sqrt(12 λ)`` (exact
for a uniform rectangle); bounding box over pixel edges; centroid of the
pixel centres; all in mm, x right, y up, 0 at the image centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lumiform._checks import check_positive, shape_str
from lumiform.errors import InputError
from lumiform.types import HeightMap

__all__ = ["DEFECT_KINDS", "Defect", "find_defects"]

#: Defect classes, in the order they are tested.
DEFECT_KINDS = ("missing", "crack", "dent", "bump")

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)  # cv2.MORPH_CROSS, 3 x 3


@dataclass(frozen=True)
class Defect:
    """One connected region of out-of-tolerance deviation.

    Attributes
    ----------
    kind : str
        One of :data:`DEFECT_KINDS`.
    area_mm2, max_depth_mm, volume_mm3 : float
        Area, largest |deviation| and Σ |deviation|·pixel area.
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

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dictionary (tuples as lists)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["centroid_mm"] = list(self.centroid_mm)
        out["bbox_mm"] = list(self.bbox_mm)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Defect:
        """Inverse of :meth:`to_dict`."""
        try:
            fields = {k: data[k] for k in cls.__dataclass_fields__ if k in data}
            fields["centroid_mm"] = tuple(float(v) for v in data["centroid_mm"])
            fields["bbox_mm"] = tuple(float(v) for v in data["bbox_mm"])
            return cls(**fields)
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(f"a stored defect is malformed ({err}); got {data!r}.") from None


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
            peak = float(dz[np.argmax(np.abs(dz))])
            found.append(
                Defect(
                    kind=kind,
                    area_mm2=float(dz.size * pixel_area),
                    max_depth_mm=abs(peak),
                    volume_mm3=float(np.abs(dz).sum() * pixel_area),
                    peak_deviation_mm=peak,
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
                )
            )
    return tuple(sorted(found, key=lambda d: -d.volume_mm3))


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
