"""F-operators: remove the nominal form (plane, polynomial, sphere, cylinder) from a map.

ISO 25178-2 makes the scale-limited surface by removing the form (the F-operator)
before the S- and L-filters. Each form is fitted by least squares to every valid
pixel (or to a region), over the whole area by default as other areal software
does, and the **vertical** residual ``z − form(x, y)`` is returned:

* ``"plane"``, ``"poly:N"``: :func:`lumiform.measure.level_polynomial` of degree 1 or
  N (0 ≤ N ≤ 10), least squares in z;
* ``"sphere"``: :func:`lumiform.measure.fit_sphere` (geometric least squares), then
  ``form(x, y) = c_z ± sqrt(R² − (x − c_x)² − (y − c_y)²)``, the sign of the cap the
  surface lies on (the root nearer the measured height);
* ``"cylinder"``: :func:`lumiform.measure.fit_cylinder` with a free axis, then the
  height of the cylinder surface above ``(x, y)`` (the root of
  ``|(p − P) × u| = R`` along z nearer the measured height).

Where the vertical line through a pixel misses the fitted sphere or cylinder (beyond
its silhouette) the residual is NaN. ``"none"`` returns the map unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lumiform.errors import InputError
from lumiform.measure.fits import fit_cylinder, fit_sphere
from lumiform.measure.processing import _check_heightmap, level_polynomial
from lumiform.types import HeightMap

__all__ = ["FORMS", "FormRemoval", "parse_form", "remove_form"]

#: Form names :func:`remove_form` accepts (``poly:N`` with a degree 0–10).
FORMS = ("none", "plane", "poly:N", "sphere", "cylinder")


@dataclass(frozen=True)
class FormRemoval:
    """A map with its form removed and what was removed.

    Attributes
    ----------
    heightmap : HeightMap
        The residual ``z − form``; ``meta["form"]`` records the form.
    form : str
        The form's name as given (``"plane"``, ``"poly:3"``, …).
    rms_mm : float
        RMS vertical residual of the fitted pixels (0 for ``"none"``).
    n_pixels : int
        Pixels fitted.
    detail : dict
        The fitted form's numbers (slopes, coefficients, centre and radius, axis).
    """

    heightmap: HeightMap
    form: str
    rms_mm: float
    n_pixels: int
    detail: dict[str, Any] = field(default_factory=dict)


def parse_form(form: str) -> tuple[str, int]:
    """``(kind, degree)`` of a form name: ``"poly:3"`` → ``("poly", 3)``, ``"plane"`` → 1.

    Raises
    ------
    InputError
        An unknown name or a degree that is not an integer 0–10.

    Examples
    --------
    >>> parse_form("poly:3"), parse_form("plane"), parse_form("sphere")
    (('poly', 3), ('poly', 1), ('sphere', 0))
    """
    text = str(form).strip().lower()
    if text == "plane":
        return "poly", 1
    if text in ("none", "sphere", "cylinder"):
        return text, 0
    if text.startswith("poly:"):
        try:
            degree = int(text[5:])
        except ValueError:
            degree = -1
        if 0 <= degree <= 10:
            return "poly", degree
        raise InputError(f"`form` 'poly:N' needs an integer degree N from 0 to 10; got {form!r}.")
    raise InputError(f"`form` must be one of {', '.join(repr(f) for f in FORMS)}; got {form!r}.")


def _nearer_root(a: np.ndarray, b: np.ndarray, c: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Root of ``a t² + 2 b t + c = 0`` nearer `z` (NaN without a real root)."""
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        t1, t2 = (-b + root) / a, (-b - root) / a
    # invalid pixels have no height of their own: they take the side most pixels lie on
    ref = np.where(np.isfinite(z), z, np.nan)
    above = np.abs(ref - t1) <= np.abs(ref - t2)
    majority = np.nanmean(above) >= 0.5 if np.isfinite(ref).any() else True
    above = np.where(np.isfinite(ref), above, majority)
    return np.where(above, t1, t2)


def _plane_full(hm: HeightMap, form: str) -> FormRemoval:
    """Least-squares plane of a map without invalid pixels, from separable sums.

    On the full grid the pixel coordinates are centred and x depends on the column,
    y on the row only, so the normal equations are diagonal:
    ``a = Σ x z / Σ x²``, ``b = Σ y z / Σ y²``, ``c = mean z`` — the same plane
    :func:`lumiform.measure.level_polynomial` fits, without the design matrix.
    """
    H, W = hm.shape
    dx, dy = hm.pixel_size_mm
    x_c = (np.arange(W) - (W - 1) / 2.0) * dx
    y_r = ((H - 1) / 2.0 - np.arange(H)) * dy
    z = hm.z_mm.astype(np.float64, copy=False)
    c = float(z.mean())
    a = float(x_c @ z.sum(axis=0) / (H * (x_c @ x_c))) if W > 1 else 0.0
    b = float(y_r @ z.sum(axis=1) / (W * (y_r @ y_r))) if H > 1 else 0.0
    residual = z - (a * x_c[None, :] + b * y_r[:, None] + c)
    rms = float(np.sqrt(np.mean(residual * residual)))
    scale = max(hm.extent_mm) / 2.0
    detail: dict[str, Any] = {
        "degree": 1,
        "scale_mm": scale,
        "coefficients_mm": [c, a * scale, b * scale],
        "slope_x": a,
        "slope_y": b,
        "offset_mm": c,
    }
    record = {"form": form, **detail, "rms_mm": rms}
    out = hm.with_z(residual.astype(hm.z_mm.dtype, copy=False), form=record)
    return FormRemoval(out, form, rms, H * W, detail)


def remove_form(
    heightmap: HeightMap, /, form: str = "plane", *, region: Any = None
) -> FormRemoval:
    """Remove the least-squares form from a height map (the ISO F-operator).

    Parameters
    ----------
    heightmap : HeightMap
        The map.
    form : str
        One of :data:`FORMS`: ``"plane"`` (default), ``"poly:N"``, ``"sphere"``,
        ``"cylinder"`` or ``"none"``.
    region : array_like of bool, shape (H, W), optional
        Pixels to fit; every valid pixel when omitted (the whole area). The form is
        subtracted everywhere.

    Returns
    -------
    FormRemoval

    Raises
    ------
    InputError
        An unknown form, and whatever the fit raises (too few pixels, no curvature
        for a sphere or cylinder).

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((81, 81), (0.1, 0.1))
    >>> z = np.sqrt(100.0 - x**2 - y**2) - 8.0 + 0.001 * np.cos(2 * np.pi * x)  # R 10 mm
    >>> out = remove_form(HeightMap(z, (0.1, 0.1)), "sphere")
    >>> round(out.detail["radius_mm"], 2), round(float(np.nanmax(out.heightmap.z_mm)), 4)
    (10.0, 0.001)
    """
    hm = _check_heightmap(heightmap)
    kind, degree = parse_form(form)
    if kind == "none":
        return FormRemoval(hm.with_z(hm.z_mm, form={"form": "none"}), "none", 0.0, 0, {})
    if kind == "poly" and degree == 1 and region is None and hm.mask.all():
        return _plane_full(hm, str(form))
    if kind == "poly":
        leveled, surf = level_polynomial(hm, degree=degree, region=region)
        detail: dict[str, Any] = {
            "degree": degree,
            "scale_mm": surf.scale_mm,
            "coefficients_mm": list(surf.coefficients_mm),
        }
        if degree == 1:
            s = surf.scale_mm
            detail.update(
                slope_x=surf.coefficient(1, 0) / s,
                slope_y=surf.coefficient(0, 1) / s,
                offset_mm=surf.coefficient(0, 0),
            )
        record = {"form": str(form), **detail, "rms_mm": surf.rms_mm}
        return FormRemoval(
            leveled.with_z(leveled.z_mm, form=record),
            str(form),
            surf.rms_mm,
            surf.n_pixels,
            detail,
        )
    x, y = hm.coordinates_mm()
    z = hm.z_mm.astype(np.float64)
    if kind == "sphere":
        fit = fit_sphere(hm, region=region)
        cx, cy, cz = fit.centre_mm
        r2 = (x - cx) ** 2 + (y - cy) ** 2
        ones = np.ones_like(z)
        # (t − cz)² = R² − r²  ⇔  t² − 2 cz t + cz² + r² − R² = 0
        surface = _nearer_root(ones, -cz * ones, cz * cz + r2 - fit.radius_mm**2, z)
        detail = {"centre_mm": list(fit.centre_mm), "radius_mm": fit.radius_mm}
        n_used = fit.n_pixels
    else:
        cyl = fit_cylinder(hm, region=region, axis="free")
        u = np.asarray(cyl.axis_direction)
        p0 = np.asarray(cyl.axis_point_mm)
        ez = np.array([0.0, 0.0, 1.0])
        a_vec = ez - (ez @ u) * u
        q0 = np.stack([x - p0[0], y - p0[1], -p0[2] * np.ones_like(x)], axis=-1)
        b_vec = q0 - (q0 @ u)[..., None] * u
        a = float(a_vec @ a_vec) * np.ones_like(z)
        b = b_vec @ a_vec
        c = np.einsum("...i,...i->...", b_vec, b_vec) - cyl.radius_mm**2
        surface = _nearer_root(a, b, c, z)
        detail = {
            "radius_mm": cyl.radius_mm,
            "axis_point_mm": list(cyl.axis_point_mm),
            "axis_direction": list(cyl.axis_direction),
        }
        n_used = cyl.n_pixels
    residual = z - surface
    used = np.isfinite(residual)
    rms = float(np.sqrt(np.mean(residual[used] ** 2))) if used.any() else float("nan")
    record = {"form": str(form), **detail, "rms_mm": rms}
    out = hm.with_z(residual.astype(hm.z_mm.dtype, copy=False), form=record)
    return FormRemoval(out, str(form), rms, n_used, detail)
