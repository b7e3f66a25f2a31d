"""Simulated production parts: a library part placed with natural variation, plus defects.

Ground truth for the inspection benchmark (``benchmarks/inspection.py``) and
``lumiform demo inspection``: height maps (not photometric captures) of a part
rendered analytically (:func:`lumiform.sim.render_truth`), so the injected
defects' footprint and depth are known exactly.

* :class:`PlacedPart`: a library part shifted and rotated in the image plane.
* :class:`InjectedDefect`: a dent (flat-bottomed pocket), bump (flat
  plateau), crack (a groove) or missing material (a corner of a square part
  cut down to the base), in the part's frame, with its true area and depth.
* :func:`random_defects`: 1–3 random defects at separate places.
* :func:`simulate_part_heightmap`: one measured map with the natural
  variation of :class:`Variation` (placement, height offset, tilt, smooth
  and white noise) and the given defects.

Every random number comes from the generator passed in, in a fixed order, so
a seed reproduces the same parts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from lumiform.sim.parts import Part, get_part, render_truth
from lumiform.types import HeightMap

__all__ = [
    "DEFECT_KINDS",
    "InjectedDefect",
    "PlacedPart",
    "Variation",
    "random_defects",
    "simulate_part_heightmap",
]

#: Kinds of :class:`InjectedDefect`.
DEFECT_KINDS = ("dent", "bump", "crack", "missing")


@dataclass(frozen=True)
class PlacedPart(Part):
    """A library part shifted by ``(tx, ty)`` mm and rotated by `theta` rad (counter-clockwise)."""

    base: Part
    theta: float
    tx: float
    ty: float
    name: str = "placed"

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        return self.base.size_mm

    def frame(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Part-frame coordinates of image points (mm)."""
        c, s = np.cos(self.theta), np.sin(self.theta)
        ux, uy = x - self.tx, y - self.ty
        return c * ux + s * uy, -s * ux + c * uy

    def evaluate(self, x_mm, y_mm):
        """Height, normals (rotated into the image frame) and footprint at image points."""
        z, n, inside = self.base.evaluate(*self.frame(x_mm, y_mm))
        c, s = np.cos(self.theta), np.sin(self.theta)
        nx, ny = c * n[..., 0] - s * n[..., 1], s * n[..., 0] + c * n[..., 1]
        return z, np.stack([nx, ny, n[..., 2]], axis=-1), inside


@dataclass(frozen=True)
class InjectedDefect:
    """A defect in the part's frame (mm).

    Attributes
    ----------
    kind : str
        One of :data:`DEFECT_KINDS`.
    centre : tuple of float
        ``(x, y)``; for ``"missing"`` its signs pick the corner.
    size : tuple of float
        Diameter (dent, bump), ``(length, width)`` (crack) or the side of the
        cut-off corner (missing).
    depth_mm : float
        Height change (dent, crack: down; bump: up). A missing corner is cut
        to the base plane, so its depth is the part's height there.
    angle : float
        Direction of a crack's length, rad.
    half_mm : float
        Half the side of the (square) part whose corner goes missing.
    """

    kind: str
    centre: tuple[float, float]
    size: tuple[float, ...]
    depth_mm: float
    angle: float = 0.0
    half_mm: float = 25.0

    def region(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The defect's footprint at part-frame points ``(u, v)``."""
        cx, cy = self.centre
        if self.kind in ("dent", "bump"):
            return (u - cx) ** 2 + (v - cy) ** 2 < (self.size[0] / 2) ** 2
        if self.kind == "crack":
            c, s = np.cos(self.angle), np.sin(self.angle)
            a = (u - cx) * c + (v - cy) * s
            b = -(u - cx) * s + (v - cy) * c
            return (np.abs(a) < self.size[0] / 2) & (np.abs(b) < self.size[1] / 2)
        sx, sy = np.sign(cx), np.sign(cy)
        return (sx * u > self.half_mm - self.size[0]) & (sy * v > self.half_mm - self.size[0])

    def area_mm2(self) -> float:
        """True footprint area."""
        if self.kind in ("dent", "bump"):
            return float(np.pi * self.size[0] ** 2 / 4)
        if self.kind == "crack":
            return float(self.size[0] * self.size[1])
        return float(self.size[0] ** 2)

    def depth(self) -> float:
        """True depth: the height change, or for a missing pyramid corner its side."""
        return self.size[0] if self.kind == "missing" else self.depth_mm

    def in_spec(self, min_area_mm2: float, min_depth_mm: float) -> bool:
        """True when the defect is as large as a rule with these minima must find."""
        return self.area_mm2() >= min_area_mm2 and self.depth() >= min_depth_mm

    def bbox(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` in the part frame."""
        cx, cy = self.centre
        if self.kind == "missing":
            s, h = self.size[0], self.half_mm
            x0, x1 = (h - s, h) if cx > 0 else (-h, -h + s)
            y0, y1 = (h - s, h) if cy > 0 else (-h, -h + s)
            return x0, y0, x1, y1
        r = max(self.size) / 2
        return cx - r, cy - r, cx + r, cy + r

    def label(self) -> str:
        """Short text: kind, size, area and depth."""
        if self.kind == "crack":
            dims = f"{self.size[0]:.1f}×{self.size[1]:.2f} mm"
        elif self.kind == "missing":
            dims = f"{self.size[0]:.1f} mm corner"
        else:
            dims = f"Ø{self.size[0]:.2f} mm"
        return f"{self.kind} {dims}, {self.area_mm2():.2f} mm², {self.depth():.3f} mm"


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def random_defects(
    rng: np.random.Generator,
    *,
    half_mm: float = 25.0,
    depth_mm: tuple[float, float] = (0.02, 0.3),
    diameter_mm: tuple[float, float] = (0.5, 5.0),
) -> list[InjectedDefect]:
    """1–3 random defects at separate places on a square part of half side `half_mm`.

    Kinds with probabilities dent 0.35, bump 0.25, crack 0.25, missing 0.15
    (at most one missing corner); depths log-uniform in `depth_mm`;
    diameters (dent, bump) and corner sides log-uniform in `diameter_mm`;
    cracks 1–12 mm long (log-uniform), 0.15–0.5 mm wide, any direction;
    centres at least 9 mm apart, 4 mm inside the part's edge.
    """
    out: list[InjectedDefect] = []
    inner = half_mm - 4.0
    for _ in range(int(rng.integers(1, 4))):
        kind = str(rng.choice(["dent", "bump", "crack", "missing"], p=[0.35, 0.25, 0.25, 0.15]))
        depth = _loguniform(rng, *depth_mm)
        if kind == "missing":
            if any(d.kind == "missing" for d in out):
                continue
            corner = (
                float(rng.choice([-1, 1])) * (half_mm - 1.0),
                float(rng.choice([-1, 1])) * (half_mm - 1.0),
            )
            side = _loguniform(rng, *diameter_mm)
            out.append(InjectedDefect(kind, corner, (side,), depth, half_mm=half_mm))
            continue
        for _try in range(50):
            centre = (float(rng.uniform(-inner, inner)), float(rng.uniform(-inner, inner)))
            if all(np.hypot(centre[0] - o.centre[0], centre[1] - o.centre[1]) > 9 for o in out):
                break
        if kind == "crack":
            size = (_loguniform(rng, 1.0, 12.0), float(rng.uniform(0.15, 0.5)))
            d = InjectedDefect(
                kind, centre, size, depth, float(rng.uniform(0, np.pi)), half_mm=half_mm
            )
        else:
            d = InjectedDefect(
                kind, centre, (_loguniform(rng, *diameter_mm),), depth, half_mm=half_mm
            )
        out.append(d)
    return out


@dataclass(frozen=True)
class Variation:
    """Natural part-to-part variation (uniform in ± each bound), and measurement noise.

    Attributes
    ----------
    shift_mm : float
        In-plane placement in x and y.
    rotation_deg : float
        In-plane rotation.
    offset_mm : float
        Height offset.
    tilt : float
        Slope in x and y (dimensionless).
    smooth_noise_mm : float
        RMS of a smooth random surface (correlation about 32 pixels).
    white_noise_mm : float
        RMS of white noise per pixel.
    """

    shift_mm: float = 1.0
    rotation_deg: float = 0.5
    offset_mm: float = 0.2
    tilt: float = 0.002
    smooth_noise_mm: float = 0.003
    white_noise_mm: float = 0.002


def simulate_part_heightmap(
    rng: np.random.Generator,
    defects: Sequence[InjectedDefect] = (),
    /,
    *,
    part: str | Part = "pyramid-50",
    shape: tuple[int, int] = (966, 1296),
    pixel_size_mm: tuple[float, float] = (0.075, 0.075),
    variation: Variation | None = None,
    nominal: bool = False,
) -> HeightMap:
    """One measured height map of `part` with natural variation and `defects`.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the pose (unless `nominal`), then the smooth and the white noise.
    defects : sequence of InjectedDefect
        Dents, bumps and cracks change the height by their depth; a missing
        corner is cut down to the base plane (z = 0).
    part : str or Part, keyword-only
        A library part (the seed's 50 × 50 × 25 mm pyramid by default).
    shape, pixel_size_mm : keyword-only
        The grid (default: the seed camera's 1296 × 966 at 0.075 mm).
    variation : Variation, keyword-only, optional
        Default :class:`Variation()`.
    nominal : bool, keyword-only
        Place the part exactly (no shift, rotation, offset or tilt; the noise
        stays): the master part of a golden model.

    Returns
    -------
    HeightMap
        ``meta["source"] = "simulated"``.

    Examples
    --------
    >>> hm = simulate_part_heightmap(np.random.default_rng(0), shape=(65, 65),
    ...                              pixel_size_mm=(1.0, 1.0), nominal=True)
    >>> hm.shape, round(float(np.max(hm.z_mm)), 1)
    ((65, 65), 25.0)
    """
    var = variation or Variation()
    if nominal:
        theta, tx, ty, offset, sx, sy = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    else:
        theta = np.radians(rng.uniform(-var.rotation_deg, var.rotation_deg))
        tx, ty = rng.uniform(-var.shift_mm, var.shift_mm, 2)
        offset = rng.uniform(-var.offset_mm, var.offset_mm)
        sx, sy = rng.uniform(-var.tilt, var.tilt, 2)
    base = get_part(part) if isinstance(part, str) else part
    placed = PlacedPart(base, float(theta), float(tx), float(ty))
    z = render_truth(placed, shape, pixel_size_mm).height_mm
    x, y = HeightMap(z, pixel_size_mm).coordinates_mm()
    u, v = placed.frame(x, y)
    for d in defects:
        region = d.region(u, v)
        if d.kind == "missing":
            z = np.where(region, 0.0, z)
        else:
            z = z + np.where(region, d.depth_mm if d.kind == "bump" else -d.depth_mm, 0.0)
    H, W = shape
    coarse = rng.normal(0.0, 1.0, (H // 32 + 2, W // 32 + 2))
    smooth = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_CUBIC)
    smooth *= var.smooth_noise_mm / smooth.std()
    z = z + smooth + rng.normal(0.0, var.white_noise_mm, shape) + offset + sx * x + sy * y
    return HeightMap(z, pixel_size_mm, {"source": "simulated"})
