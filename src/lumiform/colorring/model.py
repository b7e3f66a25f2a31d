"""Single-shot colour ring-light reconstruction (seed 000, Eqs. 3–22).

A colour camera looks down the optical axis at a part lit by three concentric
LED rings, red, green and blue, at increasing radius and decreasing height.
Each channel's gray value depends on the local tilt ``θ`` and height ``h`` of
the surface through the seed's specular-lobe model (Eqs. 3–15), evaluated in
the radial plane through the optical axis and the pixel:

``G_c = g_c · cos θ · cos γ_c``, ``γ_c = |θ − φ + β_c|``, ``φ + θ = α_o``,

with ``tan β_c = |z_c − h| / |R_c − ρ|`` (Eqs. 3–5, ring c at radius ``R_c``
and height ``z_c``), ``tan α_o = |H − h| / ρ`` (Eq. 6, lens centre at height
``H`` on the axis), ``ρ`` the pixel's distance from the axis on the base plane
and ``g_c = I_c σ_G f_c`` the calibrated channel gain. ``θ`` is the signed tilt
in the radial plane: positive where the normal leans away from the axis (every
point of a convex cap centred on the axis), so ``∂h/∂ρ = −tan θ``.
``docs/methods/color_ring.md`` gives the derivation and the readings chosen
where the seed is ambiguous.

That is ``model="seed"``. The default, ``model="ring"``, integrates every LED
of each ring over its circumference with the renderer's emission model (LED
beam, inverse-square falloff, 3-D mirror geometry); it matches the renderer to
< 0.1 % where the seed's reading is off by 30 % on a plate and more than
100 % on a cap's flanks (see
:func:`forward_model`). This module holds the model:

- :func:`forward_model` and :func:`model_jacobian` (Eqs. 3–15, vectorised);
- :func:`conditioning`, how well one pixel's three gray values fix ``h`` and
  ``θ`` (in the seed's geometry: tilt to about ±0.5°, height only to about
  ±1 mm at 0.5 % noise, condition number about 500).

Its inversion is :mod:`lumiform.colorring.solvers` (per pixel and the seed's
region-segmented solver), the height map from the tilt field
:mod:`lumiform.colorring.height`.

References
----------
.. [1] Wu, F.; Li, S.; Zhang, X.; Zeng, W. A single image 3D reconstruction
   method based on a novel monocular vision system. Sensors 2020, 20, 7045.
   https://doi.org/10.3390/s20247045
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lumiform._checks import as_float, check_choice, check_finite, check_positive
from lumiform._grid import grid_mm
from lumiform.errors import InputError

__all__ = [
    "MODELS",
    "RING_NODES",
    "ColorRingRig",
    "Conditioning",
    "conditioning",
    "forward_model",
    "forward_model_3d",
    "model_jacobian",
]

_CHANNELS = ("red", "green", "blue")


@dataclass(frozen=True)
class ColorRingRig:
    """Geometry and gains of a three-ring colour light and its camera.

    Parameters
    ----------
    ring_radius_mm : tuple of 3 float
        Radii ``R_c`` of the red, green and blue rings about the optical axis.
    ring_height_mm : tuple of 3 float
        Heights ``z_c`` of the rings above the base plane.
    camera_height_mm : float
        Height ``H`` of the lens centre above the base plane (the seed's
        object distance, 285.4 mm).
    gains : tuple of 3 float
        ``g_c = I_c σ_G f_c`` per channel, in image units (fractions of full
        scale for a simulated camera); from a flat-target calibration
        (:func:`lumiform.calibrate.colorring.calibrate_ring_gains`). In both
        models ``g_c`` is the signal of a flat surface at ``h = 0`` on the axis
        divided by ``cos^n γ_c`` there (identical in both models at that point).
    beam_exponent : float
        LED beam ``cos^m`` about the LED's axis (aimed at the field centre);
        used by ``model="ring"`` only (the seed's point lights have no beam).
    lobe_exponent : float
        Exponent ``n`` of the specular lobe ``cos^n γ``; used by
        ``model="ring"`` only (the seed's lobe is ``cos γ``, ``n = 1``).
    crosstalk : 3 × 3 nested tuple of float
        Channel mixing of the camera, rows: output red, green, blue; columns:
        light of the red, green and blue rings (the image is
        ``crosstalk @ (g ⊙ u)``). Identity for a 3-CCD camera; calibrated by
        :func:`lumiform.calibrate.colorring.calibrate_ring`. The solvers unmix
        the image with its inverse before the model is fitted.

    Notes
    -----
    The seed gives no ring dimensions. The defaults are a consistent choice:
    the red ring high and close (elevation 71.6°) lights flat areas, green
    (45°) slow slopes and blue (16.7°) steep ones, as the seed's Sec. 2
    describes; they are "tens of mm out" as in the seed's Fig. 1.

    Examples
    --------
    >>> rig = ColorRingRig()
    >>> rig.ring_radius_mm, rig.camera_height_mm
    ((20.0, 35.0, 50.0), 285.4)
    """

    ring_radius_mm: tuple[float, float, float] = (20.0, 35.0, 50.0)
    ring_height_mm: tuple[float, float, float] = (60.0, 35.0, 15.0)
    camera_height_mm: float = 285.4
    gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    beam_exponent: float = 1.0
    lobe_exponent: float = 1.0
    crosstalk: tuple[tuple[float, float, float], ...] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )

    def __post_init__(self) -> None:
        for name in ("ring_radius_mm", "ring_height_mm", "gains"):
            values = getattr(self, name)
            try:
                vals = tuple(float(v) for v in values)
            except (TypeError, ValueError):
                raise InputError(
                    f"`{name}` must be 3 numbers (red, green, blue); got {values!r}."
                ) from None
            if len(vals) != 3:
                raise InputError(f"`{name}` must be 3 numbers (red, green, blue); got {values!r}.")
            for c, v in zip(_CHANNELS, vals, strict=True):
                check_positive(v, f"{name} ({c})")
            object.__setattr__(self, name, vals)
        H = check_positive(self.camera_height_mm, "camera_height_mm")
        if H <= max(self.ring_height_mm):
            raise InputError(
                f"`camera_height_mm` ({H}) must exceed every ring height {self.ring_height_mm}."
            )
        object.__setattr__(self, "camera_height_mm", H)
        beam = check_positive(self.beam_exponent, "beam_exponent", allow_zero=True)
        object.__setattr__(self, "beam_exponent", beam)
        lobe = check_positive(self.lobe_exponent, "lobe_exponent")
        object.__setattr__(self, "lobe_exponent", lobe)
        try:
            mix = np.asarray(self.crosstalk, dtype=np.float64)
        except (TypeError, ValueError):
            mix = np.zeros(0)
        if mix.shape != (3, 3) or not np.all(np.isfinite(mix)):
            raise InputError(f"`crosstalk` must be a finite 3 × 3 matrix; got {self.crosstalk!r}.")
        if np.linalg.cond(mix) > 1e6:
            raise InputError(
                f"`crosstalk` {mix.tolist()} is singular: the three channels cannot be unmixed."
            )
        object.__setattr__(self, "crosstalk", tuple(tuple(float(v) for v in row) for row in mix))

    def with_gains(self, gains: tuple[float, float, float]) -> ColorRingRig:
        """Return the same geometry with new channel gains."""
        return replace(self, gains=gains)

    def unmix(self, image: np.ndarray) -> np.ndarray:
        """Undo the channel crosstalk: ``crosstalk⁻¹`` applied to each pixel (..., 3)."""
        mix = np.asarray(self.crosstalk)
        if np.array_equal(mix, np.eye(3)):
            return image
        return image @ np.linalg.inv(mix).T


@dataclass(frozen=True)
class Conditioning:
    """How well one pixel's three gray values determine height and tilt.

    Attributes
    ----------
    condition_number : numpy.ndarray
        2-norm condition number of the Jacobian ``∂G/∂(h [mm], θ [rad])``.
    height_std_mm : numpy.ndarray
        Standard deviation of the least-squares height for the given noise.
    tilt_std_deg : numpy.ndarray
        Standard deviation of the least-squares tilt, in degrees.
    """

    condition_number: np.ndarray
    height_std_mm: np.ndarray
    tilt_std_deg: np.ndarray


def _arrays(rig: ColorRingRig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.asarray(rig.ring_radius_mm, dtype=np.float64),
        np.asarray(rig.ring_height_mm, dtype=np.float64),
        np.asarray(rig.gains, dtype=np.float64),
    )


def _angles(
    h: np.ndarray, theta: np.ndarray, rho: np.ndarray, rig: ColorRingRig
) -> tuple[np.ndarray, ...]:
    """Signed ``γ_c`` (…, 3) and the partial derivatives of ``β_c − α_o``."""
    R, Zc, _ = _arrays(rig)
    H = rig.camera_height_mm
    h3, rho3 = h[..., None], rho[..., None]
    u, v = Zc - h3, R - rho3  # Eqs. 3–5 before the absolute value
    d2 = u * u + v * v
    beta = np.arctan2(np.abs(u), np.abs(v))
    dbeta_dh = -np.sign(u) * np.abs(v) / d2
    dbeta_drho = np.sign(v) * np.abs(u) / d2
    uo = H - h3
    do2 = uo * uo + rho3 * rho3
    alpha = np.arctan2(np.abs(uo), np.abs(rho3))  # Eq. 6: φ + θ
    dalpha_dh = -np.abs(rho3) / do2
    dalpha_drho = -np.abs(uo) / do2
    gamma = 2.0 * theta[..., None] - alpha + beta  # θ − φ + β with φ = α_o − θ
    return gamma, dbeta_dh - dalpha_dh, dbeta_drho - dalpha_drho


#: Models of :func:`forward_model`: the seed's planar one-point reading and the
#: ring integrated over its circumference.
MODELS = ("seed", "ring")

#: Gauss–Legendre nodes per ring on the lit arc (half circle) of ``model="ring"``;
#: 16 reproduce a 20 000-LED sum to 1e-8 of the gain (test).
RING_NODES = 16
_GL_X, _GL_W = np.polynomial.legendre.leggauss(RING_NODES)
_FD_STEP = 1e-5  # central differences of the ring model, in mm and rad


def _seed_model(h: np.ndarray, t: np.ndarray, rho: np.ndarray, rig: ColorRingRig) -> np.ndarray:
    gamma, _, _ = _angles(h, t, rho, rig)
    _, _, gains = _arrays(rig)
    lobe = np.where(np.abs(gamma) < np.pi / 2, np.cos(gamma), 0.0)
    return gains * np.cos(t)[..., None] * lobe


def _ring_model(h: np.ndarray, t: np.ndarray, rho: np.ndarray, rig: ColorRingRig) -> np.ndarray:
    """Every LED of each ring, integrated over its circumference (see forward_model)."""
    R, Zc, gains = _arrays(rig)
    R, Zc = R[:, None], Zc[:, None]  # (3, 1): ring, quadrature node
    H = rig.camera_height_mm
    h4, t4, r4 = h[..., None, None], t[..., None, None], rho[..., None, None]
    st, ct = np.sin(t4), np.cos(t4)
    # pixel at (ρ, 0, h), normal (sin θ, 0, cos θ), view toward the lens centre (0, 0, H)
    vx, vz = -r4, H - h4
    vn = np.sqrt(vx * vx + vz * vz)
    vx, vz = vx / vn, vz / vn
    nv = st * vx + ct * vz
    mx, mz = 2.0 * nv * st - vx, 2.0 * nv * ct - vz  # mirror direction of the view ray
    # (L − p)·m = a cos φ + c0 for the LED L = (R cos φ, R sin φ, z_c): lit where > 0
    a = mx * R
    c0 = mz * (Zc - h4) - mx * r4
    safe = np.where(np.abs(a) < 1e-300, 1e-300, a)
    phi0 = np.arccos(np.clip(-c0 / safe, -1.0, 1.0))
    lo = np.where(a >= 0, 0.0, phi0)
    hi = np.where(a >= 0, phi0, np.pi)
    phi = lo + (hi - lo) * (_GL_X + 1.0) / 2.0
    cp = np.cos(phi)
    d2 = R * R + r4 * r4 - 2.0 * R * r4 * cp + (Zc - h4) ** 2
    d = np.sqrt(d2)
    L2 = R * R + Zc * Zc
    beam = np.clip((L2 - r4 * R * cp - h4 * Zc) / (d * np.sqrt(L2)), 0.0, None)
    lobe = np.clip((a * cp + c0) / d, 0.0, None)
    f = beam**rig.beam_exponent * lobe**rig.lobe_exponent / d2
    mean = np.sum(_GL_W * f, axis=-1) * (hi - lo)[..., 0] / (2.0 * np.pi)  # (1/π)∫_0^π
    return gains * np.cos(t)[..., None] * L2[:, 0] * mean


def _model(
    h: np.ndarray, t: np.ndarray, rho: np.ndarray, rig: ColorRingRig, model: str
) -> np.ndarray:
    return _ring_model(h, t, rho, rig) if model == "ring" else _seed_model(h, t, rho, rig)


def _seed_jacobian(h: np.ndarray, t: np.ndarray, r: np.ndarray, rig: ColorRingRig) -> np.ndarray:
    gamma, dg_dh, dg_drho = _angles(h, t, r, rig)
    _, _, gains = _arrays(rig)
    lit = np.abs(gamma) < np.pi / 2
    cos_t, sin_t = np.cos(t)[..., None], np.sin(t)[..., None]
    cos_g, sin_g = np.cos(gamma), np.sin(gamma)
    d_theta = gains * (-sin_t * cos_g - 2.0 * cos_t * sin_g)
    common = -gains * cos_t * sin_g
    J = np.stack([common * dg_dh, d_theta, common * dg_drho], axis=-1)
    return np.where(lit[..., None], J, 0.0)


def _jacobian(
    h: np.ndarray,
    t: np.ndarray,
    r: np.ndarray,
    rig: ColorRingRig,
    model: str,
    with_rho: bool = True,
) -> np.ndarray:
    """``∂G/∂(h, θ[, ρ])``, shape (..., 3, 2 or 3)."""
    if model == "seed":
        J = _seed_jacobian(h, t, r, rig)
        return J if with_rho else J[..., :2]
    e = _FD_STEP
    cols = [
        (_ring_model(h + e, t, r, rig) - _ring_model(h - e, t, r, rig)) / (2 * e),
        (_ring_model(h, t + e, r, rig) - _ring_model(h, t - e, r, rig)) / (2 * e),
    ]
    if with_rho:  # the ring model continues smoothly through ρ = 0
        cols.append((_ring_model(h, t, r + e, rig) - _ring_model(h, t, r - e, rig)) / (2 * e))
    return np.stack(cols, axis=-1)


def _broadcast(height_mm: Any, tilt: Any, radius_mm: Any) -> tuple[np.ndarray, ...]:
    h = as_float(height_mm, "height_mm").astype(np.float64)
    t = as_float(tilt, "tilt").astype(np.float64)
    r = as_float(radius_mm, "radius_mm").astype(np.float64)
    try:
        h, t, r = np.broadcast_arrays(h, t, r)
    except ValueError:
        raise InputError(
            f"`height_mm`, `tilt` and `radius_mm` must broadcast together; got shapes "
            f"{h.shape}, {t.shape}, {r.shape}."
        ) from None
    if np.any(r < 0):
        raise InputError("`radius_mm` is a distance from the axis and must be >= 0.")
    if np.any(np.abs(t) >= np.pi / 2):
        raise InputError("`tilt` must lie in (-π/2, π/2) radians.")
    return h, t, r


def forward_model(
    height_mm: Any, tilt: Any, radius_mm: Any, /, *, rig: ColorRingRig, model: str = "ring"
) -> np.ndarray:
    """Gray values of the three channels: the ring-integrated or the seed's model.

    Parameters
    ----------
    height_mm : array_like
        Surface height ``h = z_G`` above the base plane, in mm.
    tilt : array_like
        Signed radial tilt ``θ`` in radians, in (−π/2, π/2); positive where the
        normal leans away from the axis.
    radius_mm : array_like
        Distance ``ρ`` of the pixel's base-plane position from the optical axis.
    rig : ColorRingRig
        Ring geometry, camera height and channel gains.
    model : {"ring", "seed"}
        ``"ring"`` (default, physically consistent): every LED of ring c at
        ``L(φ) = (R_c cos φ, R_c sin φ, z_c)`` (pixel at azimuth 0) lights the
        surface point ``p = (ρ, 0, h)`` with normal ``(sin θ, 0, cos θ)``,
        ``G_c = g_c cos θ (R_c² + z_c²) (1/2π) ∮ b(φ)^m max(l·r, 0)^n / d² dφ``,
        with ``d = |L − p|``, ``l = (L − p)/d``, ``r`` the mirror direction of
        the view ray toward the lens centre, and the LED beam
        ``b = l·L/|L|`` (aimed at the field centre): the renderer's emission
        model (:mod:`lumiform.sim.colorring`) for a continuous ring. The
        integral runs over the lit arc (closed-form limits) by 16-point
        Gauss–Legendre. ``"seed"``: Eqs. 13–15 exactly as the seed writes
        them, one ring point in the radial plane, no falloff:
        ``G_c = g_c cos θ cos γ_c``, 0 where ``γ_c >= π/2``.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        ``G_c`` (red, green, blue) for the broadcast shape of the inputs. Both
        models agree for a flat surface at ``h = 0`` on the axis.

    Raises
    ------
    InputError
        Shapes that do not broadcast, a negative radius or ``|θ| >= π/2``.

    Examples
    --------
    On the axis, flat: ``γ_red = 90° − arctan(60/20)``, so ``G_red = 3/√10``
    in both models.

    >>> for model in ("seed", "ring"):
    ...     g = forward_model(0.0, 0.0, 0.0, rig=ColorRingRig(), model=model)
    ...     print(model, round(float(g[0]), 6), round(3 / 10**0.5, 6))
    seed 0.948683 0.948683
    ring 0.948683 0.948683
    """
    check_choice(model, MODELS, "model")
    h, t, r = _broadcast(height_mm, tilt, radius_mm)
    return _model(h, t, r, rig, model)


def _ring_model_3d(
    h: np.ndarray, t: np.ndarray, psi: np.ndarray, rho: np.ndarray, rig: ColorRingRig
) -> np.ndarray:
    """The ring model for a normal of any azimuth (see forward_model_3d)."""
    R, Zc, gains = _arrays(rig)
    R, Zc = R[:, None], Zc[:, None]  # (3, 1): ring, quadrature node
    H = rig.camera_height_mm
    h4, r4 = h[..., None, None], rho[..., None, None]
    st, ct = np.sin(t)[..., None, None], np.cos(t)[..., None, None]
    nx, ny = st * np.cos(psi)[..., None, None], st * np.sin(psi)[..., None, None]
    vx, vz = -r4, H - h4
    vn = np.sqrt(vx * vx + vz * vz)
    vx, vz = vx / vn, vz / vn
    nv = nx * vx + ct * vz
    mx, my, mz = 2.0 * nv * nx - vx, 2.0 * nv * ny, 2.0 * nv * ct - vz
    # (L − p)·m = A cos(φ − φ_m) + c0 for the LED L = (R cos φ, R sin φ, z_c): lit where > 0
    a = R * np.sqrt(mx * mx + my * my)
    phi_m = np.arctan2(my, mx)
    c0 = mz * (Zc - h4) - mx * r4
    safe = np.where(a < 1e-300, 1e-300, a)
    half = np.arccos(np.clip(-c0 / safe, -1.0, 1.0))  # half-width of the lit arc
    L2 = R * R + Zc * Zc
    total = np.zeros(np.broadcast_shapes(half.shape[:-1], (3,)))
    for side in (-1.0, 1.0):  # the lit arc is not symmetric about φ = 0 off the radial plane
        u = side * half * (_GL_X + 1.0) / 2.0
        cp = np.cos(phi_m + u)
        d2 = R * R + r4 * r4 - 2.0 * R * r4 * cp + (Zc - h4) ** 2
        d = np.sqrt(d2)
        beam = np.clip((L2 - r4 * R * cp - h4 * Zc) / (d * np.sqrt(L2)), 0.0, None)
        lobe = np.clip((a * np.cos(u) + c0) / d, 0.0, None)
        f = beam**rig.beam_exponent * lobe**rig.lobe_exponent / d2
        total = total + np.sum(_GL_W * f, axis=-1) * half[..., 0] / 2.0
    return gains * np.cos(t)[..., None] * L2[:, 0] * total / (2.0 * np.pi)


def forward_model_3d(
    height_mm: Any, tilt: Any, azimuth: Any, radius_mm: Any, /, *, rig: ColorRingRig
) -> np.ndarray:
    """Gray values of the three channels for a normal of any direction (ring model).

    :func:`forward_model` (``model="ring"``) for a surface normal that need not
    lie in the radial plane: ``n = (sin θ cos ψ, sin θ sin ψ, cos θ)`` in the
    frame where the pixel lies on the +x axis at ``(ρ, 0, h)``; ``ψ`` is the
    normal's azimuth measured from the radial direction (0: leaning away from
    the axis, π: toward it). The mirror direction of the view ray is then
    out of the radial plane, so the lit arc of each ring, ``A cos(φ − φ_m) +
    c₀ > 0``, is centred on ``φ_m`` and integrated on both of its halves
    (16-point Gauss–Legendre each). A symmetric ring gives the same image for
    ``ψ`` and ``−ψ``; far from the axis the three channels do depend on
    ``|ψ|`` (up to 4 % of the gain at 12 mm for a 37° tilt), which is how
    :func:`lumiform.colorring.reconstruct.reconstruct_ring` tells a faceted
    part from a part of revolution.

    Parameters
    ----------
    height_mm, tilt, radius_mm : array_like
        As for :func:`forward_model` (``tilt`` is the tilt's magnitude here,
        or signed with ``ψ`` in the radial plane).
    azimuth : array_like
        ``ψ`` in radians.
    rig : ColorRingRig

    Returns
    -------
    numpy.ndarray, shape (..., 3)

    Examples
    --------
    In the radial plane it is :func:`forward_model`:

    >>> rig = ColorRingRig()
    >>> a = forward_model_3d(1.0, 0.3, 0.0, 8.0, rig=rig)
    >>> b = forward_model(1.0, 0.3, 8.0, rig=rig)
    >>> bool(np.allclose(a, b, atol=1e-12))
    True
    """
    h, t, r = _broadcast(height_mm, tilt, radius_mm)
    psi = as_float(azimuth, "azimuth").astype(np.float64)
    try:
        h, t, psi, r = np.broadcast_arrays(h, t, psi, r)
    except ValueError:
        raise InputError(
            f"`azimuth` must broadcast with the other inputs; got shape {psi.shape} and {h.shape}."
        ) from None
    check_finite(psi, "azimuth")
    return _ring_model_3d(h, t, psi, r, rig)


def model_jacobian(
    height_mm: Any, tilt: Any, radius_mm: Any, /, *, rig: ColorRingRig, model: str = "ring"
) -> np.ndarray:
    """Derivatives of :func:`forward_model`.

    Analytic for ``model="seed"``; central differences (step 1e-5 mm / rad,
    error ~1e-9 of the gain) of the smooth ring integral for ``model="ring"``.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        ``[..., c, k]`` = ``∂G_c / ∂(h [mm], θ [rad], ρ [mm])[k]``; 0 where the
        ring's light does not reach the camera.

    Examples
    --------
    >>> J = model_jacobian(0.0, 0.0, 5.0, rig=ColorRingRig())
    >>> J.shape
    (3, 3)
    """
    check_choice(model, MODELS, "model")
    h, t, r = _broadcast(height_mm, tilt, radius_mm)
    return _jacobian(h, t, r, rig, model)


def conditioning(
    height_mm: Any,
    tilt: Any,
    radius_mm: Any,
    /,
    *,
    rig: ColorRingRig,
    noise_rel: float = 0.005,
    model: str = "ring",
) -> Conditioning:
    """First-order uncertainty of a per-pixel ``(h, θ)`` solve.

    With Gaussian noise of standard deviation ``noise_rel · g_c`` on channel c,
    the least-squares covariance is ``σ² (JᵀJ)⁻¹`` for the Jacobian J of
    Eqs. 13–15 in ``(h [mm], θ [rad])`` (noise weighted per channel).

    Parameters
    ----------
    height_mm, tilt, radius_mm : array_like
        Where to evaluate (see :func:`forward_model`).
    rig : ColorRingRig
        The rig.
    noise_rel : float
        Image noise as a fraction of each channel's gain (0.005 = 0.5 %).
    model : {"ring", "seed"}
        Forward model (see :func:`forward_model`).

    Returns
    -------
    Conditioning

    Examples
    --------
    In the default rig, flat and 10 mm off the axis, the tilt is fixed to
    about half a degree and the height only to about a millimetre:

    >>> c = conditioning(0.0, 0.0, 10.0, rig=ColorRingRig(), model="seed")
    >>> round(float(c.tilt_std_deg), 2), round(float(c.height_std_mm), 2)
    (0.62, 1.1)
    """
    noise = check_positive(noise_rel, "noise_rel")
    _, _, gains = _arrays(rig)
    J = model_jacobian(height_mm, tilt, radius_mm, rig=rig, model=model)[..., :2] / gains[:, None]
    JtJ = np.swapaxes(J, -1, -2) @ J
    det = JtJ[..., 0, 0] * JtJ[..., 1, 1] - JtJ[..., 0, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        var_h = noise**2 * JtJ[..., 1, 1] / det
        var_t = noise**2 * JtJ[..., 0, 0] / det
        sv = np.linalg.svd(J, compute_uv=False)
        cond = sv[..., 0] / sv[..., -1]
    return Conditioning(
        condition_number=np.where(det > 0, cond, np.inf),
        height_std_mm=np.where(det > 0, np.sqrt(np.abs(var_h)), np.inf),
        tilt_std_deg=np.where(det > 0, np.degrees(np.sqrt(np.abs(var_t))), np.inf),
    )


# --------------------------------------------------------------------------- solvers


def _check_image(image: Any) -> np.ndarray:
    arr = as_float(image, "image")
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise InputError(
            f"`image` must be one colour image of shape (H, W, 3) (red, green, blue); "
            f"got {tuple(arr.shape)}. A gray image cannot be used: the method needs "
            "the three ring colours."
        )
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InputError(f"`image` must be at least 2x2 pixels; got {tuple(arr.shape)}.")
    check_finite(arr, "image")
    return arr.astype(np.float64, copy=False)


def _pixel_pair(pixel_size_mm: Any) -> tuple[float, float]:
    """``(dx, dy)`` as two positive floats, or InputError."""
    try:
        dx, dy = (float(v) for v in pixel_size_mm)
    except (TypeError, ValueError):
        raise InputError(
            f"`pixel_size_mm` must be a pair (dx, dy) in mm; got {pixel_size_mm!r}."
        ) from None
    return check_positive(dx, "pixel_size_mm[0]"), check_positive(dy, "pixel_size_mm[1]")


def _radius_map(shape: tuple[int, int], pixel_size_mm: Any, rig: ColorRingRig) -> np.ndarray:
    dx, dy = _pixel_pair(pixel_size_mm)
    x, y = grid_mm(shape, (dx, dy))
    rho = np.hypot(x, y)
    inner = min(rig.ring_radius_mm)
    if rho.max() >= inner:
        raise InputError(
            f"the field of view reaches {rho.max():.3g} mm from the axis, beyond the "
            f"innermost ring (radius {inner} mm), where Eqs. 3–9 no longer hold; "
            "check `pixel_size_mm` against the calibration or crop the image."
        )
    return rho


# --------------------------------------------------------------------------- height from tilt
