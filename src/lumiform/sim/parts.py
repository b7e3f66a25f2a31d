"""Parts library with analytic ground truth in millimetres.

Each part stands on a flat base plane at ``z = 0`` and is centred on the optical
axis. Its height, gradient and normals are evaluated analytically at the pixel
centres of an orthographic grid, so tests can compare reconstructions with exact
truth. Coordinates follow DESIGN.md: x to the right, y up, z toward the camera.

The seed's test objects (thesis 002, §6) are here with their nominal sizes:
pyramids 50×50×25, 50×50×12.5 and 20×20×10 mm and the 20 mm cube.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiform._checks import check_choice, check_positive
from lumiform._grid import grid_mm
from lumiform.errors import InputError

__all__ = [
    "PARTS",
    "SEED_SAMPLES",
    "Box",
    "Frustum",
    "Part",
    "PartTruth",
    "Pyramid",
    "RadialRipple",
    "SimSlot",
    "SphereCap",
    "SphereDimple",
    "StepBlock",
    "TruncatedPyramid",
    "get_part",
    "render_truth",
]


@dataclass(frozen=True)
class PartTruth:
    """Ground truth of a part on a grid.

    Attributes
    ----------
    height_mm : numpy.ndarray, shape (H, W)
        Height above the base plane (0 on the base).
    normals : numpy.ndarray, shape (H, W, 3)
        Unit normals, camera frame; (0, 0, 1) on the base.
    mask : numpy.ndarray of bool, shape (H, W)
        The part's footprint (True on the part, False on the base).
    pixel_size_mm : tuple of float
        ``(dx, dy)``.
    """

    height_mm: np.ndarray
    normals: np.ndarray
    mask: np.ndarray
    pixel_size_mm: tuple[float, float]


class Part:
    """A part: analytic height and normals as functions of ``(x_mm, y_mm)``."""

    name: str = "part"

    @property
    def size_mm(self) -> tuple[float, float, float]:
        """Nominal ``(width, length, height)``: extent along x, along y, and top height."""
        raise NotImplementedError

    def evaluate(self, x_mm: np.ndarray, y_mm: np.ndarray) -> tuple[np.ndarray, ...]:
        """Return ``(height_mm, normals (…, 3), inside)`` at the given points."""
        raise NotImplementedError


def _normals_from_gradient(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Unit normals ``(−p, −q, 1)/‖·‖`` for gradients ``p = ∂z/∂x``, ``q = ∂z/∂y``."""
    n = np.stack([0.0 - p, 0.0 - q, np.ones_like(p)], axis=-1)  # 0.0 - p: no -0.0
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Pyramid(Part):
    """Square-based pyramid with its apex on the axis (seed Tables 7, 8, 10)."""

    width_mm: float
    length_mm: float
    height_mm: float
    name: str = "pyramid"

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        return (self.width_mm, self.length_mm, self.height_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        a, b, h = self.width_mm / 2, self.length_mm / 2, self.height_mm
        u, v = np.abs(x_mm) / a, np.abs(y_mm) / b
        inside = (u < 1) & (v < 1)
        z = np.where(inside, h * (1 - np.maximum(u, v)), 0.0)
        p = np.where(inside & (u >= v), -h / a * np.sign(x_mm), 0.0)
        q = np.where(inside & (v >= u), -h / b * np.sign(y_mm), 0.0)
        n_x_face = _normals_from_gradient(p, np.zeros_like(q))
        n_y_face = _normals_from_gradient(np.zeros_like(p), q)
        n = np.where((u > v)[..., None], n_x_face, n_y_face)
        # on a ridge (u == v) the normal is undefined: take the mean of the two faces
        ridge = inside & (u == v)
        mean = n_x_face + n_y_face
        n = np.where(ridge[..., None], mean / np.linalg.norm(mean, axis=-1, keepdims=True), n)
        return z, n, inside


@dataclass(frozen=True)
class Box(Part):
    """Rectangular block with vertical walls (the seed's cube, a flat plate)."""

    width_mm: float
    length_mm: float
    height_mm: float
    name: str = "box"

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        return (self.width_mm, self.length_mm, self.height_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        inside = (np.abs(x_mm) < self.width_mm / 2) & (np.abs(y_mm) < self.length_mm / 2)
        z = np.where(inside, self.height_mm, 0.0)
        zeros = np.zeros_like(z)
        return z, _normals_from_gradient(zeros, zeros), inside


@dataclass(frozen=True)
class SphereCap(Part):
    """Cap of a sphere of radius ``radius_mm`` cut at ``height_mm`` above its base.

    ``height_mm == radius_mm`` gives a hemisphere, whose rim normals are horizontal.
    """

    radius_mm: float
    height_mm: float
    name: str = "sphere-cap"

    def __post_init__(self) -> None:
        if not 0 < self.height_mm <= self.radius_mm:
            raise InputError(
                f"`height_mm` of a sphere cap must be in (0, radius_mm={self.radius_mm}]; "
                f"got {self.height_mm}."
            )

    @property
    def base_radius_mm(self) -> float:
        """Radius of the cap's footprint on the base plane."""
        h, R = self.height_mm, self.radius_mm
        return float(np.sqrt(h * (2 * R - h)))

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        d = 2 * self.base_radius_mm
        return (d, d, self.height_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        R = self.radius_mm
        r2 = x_mm**2 + y_mm**2
        inside = r2 < self.base_radius_mm**2
        zs = np.sqrt(np.clip(R**2 - r2, 0.0, None))
        z = np.where(inside, zs - (R - self.height_mm), 0.0)
        n = np.stack([x_mm / R, y_mm / R, zs / R], axis=-1)
        n = np.where(inside[..., None], n, np.array([0.0, 0.0, 1.0]))
        return z, n / np.linalg.norm(n, axis=-1, keepdims=True), inside


@dataclass(frozen=True)
class StepBlock(Part):
    """Staircase along x: equal-width steps of the given heights (left to right)."""

    width_mm: float
    length_mm: float
    step_heights_mm: tuple[float, ...]
    name: str = "step-block"

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        return (self.width_mm, self.length_mm, max(self.step_heights_mm))

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        inside = (np.abs(x_mm) < self.width_mm / 2) & (np.abs(y_mm) < self.length_mm / 2)
        n_steps = len(self.step_heights_mm)
        index = np.clip(
            ((x_mm + self.width_mm / 2) / self.width_mm * n_steps).astype(int), 0, n_steps - 1
        )
        z = np.where(inside, np.asarray(self.step_heights_mm)[index], 0.0)
        zeros = np.zeros_like(z)
        return z, _normals_from_gradient(zeros, zeros), inside


@dataclass(frozen=True)
class SphereDimple(Part):
    """Spherical dimple of radius ``radius_mm``, ``depth_mm`` deep, sunk into the base.

    The concave counterpart of :class:`SphereCap`: heights are negative inside
    the footprint (the base plane around it is at 0). ``size_mm`` gives the
    footprint and ``-depth_mm`` as the "top" height (its deepest point).
    """

    radius_mm: float
    depth_mm: float
    name: str = "sphere-dimple"

    def __post_init__(self) -> None:
        if not 0 < self.depth_mm <= self.radius_mm:
            raise InputError(
                f"`depth_mm` of a dimple must be in (0, radius_mm={self.radius_mm}]; "
                f"got {self.depth_mm}."
            )

    @property
    def base_radius_mm(self) -> float:
        """Radius of the dimple's rim on the base plane."""
        d, R = self.depth_mm, self.radius_mm
        return float(np.sqrt(d * (2 * R - d)))

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        d = 2 * self.base_radius_mm
        return (d, d, -self.depth_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        R = self.radius_mm
        r2 = x_mm**2 + y_mm**2
        inside = r2 < self.base_radius_mm**2
        zs = np.sqrt(np.clip(R**2 - r2, 0.0, None))
        z = np.where(inside, (R - self.depth_mm) - zs, 0.0)
        n = np.stack([-x_mm / R, -y_mm / R, zs / R], axis=-1)
        n = np.where(inside[..., None], n, np.array([0.0, 0.0, 1.0]))
        return z, n / np.linalg.norm(n, axis=-1, keepdims=True), inside


@dataclass(frozen=True)
class Frustum(Part):
    """Truncated cone: an angular part (sharp rim and top edge), flat top on the axis."""

    base_radius_mm: float
    top_radius_mm: float
    height_mm: float
    name: str = "frustum"

    def __post_init__(self) -> None:
        if not 0 <= self.top_radius_mm < self.base_radius_mm or self.height_mm <= 0:
            raise InputError(
                "a frustum needs 0 <= top_radius_mm < base_radius_mm and height_mm > 0; got "
                f"{self.top_radius_mm}, {self.base_radius_mm}, {self.height_mm}."
            )

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        d = 2 * self.base_radius_mm
        return (d, d, self.height_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        rb, rt, h = self.base_radius_mm, self.top_radius_mm, self.height_mm
        r = np.hypot(x_mm, y_mm)
        inside = r < rb
        flank = inside & (r > rt)
        s = h / (rb - rt)
        z = np.where(inside, np.where(flank, h - s * (r - rt), h), 0.0)
        safe = np.where(r > 0, r, 1.0)
        p = np.where(flank, -s * x_mm / safe, 0.0)
        q = np.where(flank, -s * y_mm / safe, 0.0)
        return z, _normals_from_gradient(p, q), inside


@dataclass(frozen=True)
class RadialRipple(Part):
    """Convex and concave in one part: ``z = A cos(1.5 π r / R)`` for ``r < R``.

    A dome of height ``A`` on the axis, a trough ``A`` deep at ``2R/3`` and the
    base at ``r = R`` (reached with a slope: an angular rim). ``size_mm``
    gives the dome's height.
    """

    radius_mm: float
    amplitude_mm: float
    name: str = "radial-ripple"

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        d = 2 * self.radius_mm
        return (d, d, self.amplitude_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        R, A = self.radius_mm, self.amplitude_mm
        r = np.hypot(x_mm, y_mm)
        inside = r < R
        k = 1.5 * np.pi / R
        z = np.where(inside, A * np.cos(k * r), 0.0)
        dz_dr = -A * k * np.sin(k * r)
        safe = np.where(r > 0, r, 1.0)
        p = np.where(inside, dz_dr * x_mm / safe, 0.0)
        q = np.where(inside, dz_dr * y_mm / safe, 0.0)
        return z, _normals_from_gradient(p, q), inside


@dataclass(frozen=True)
class TruncatedPyramid(Part):
    """Square truncated pyramid centred on the axis: a faceted part (issue 18).

    The base is ``2·half_base_mm`` square, the flat top ``2·half_top_mm``
    square at ``height_mm``; the four faces slope at
    ``atan(height / (half_base − half_top))``. On a face the normal leans
    along x or y, up to 45° off the radial plane through the axis (at the
    ridges), which the seed's radial integration does not allow for.

    Examples
    --------
    >>> part = TruncatedPyramid(7.0, 3.0, 3.0)
    >>> z, n, inside = part.evaluate(np.array([5.0, 0.0]), np.array([0.0, 0.0]))
    >>> z.round(3).tolist(), bool(inside.all())
    ([1.5, 3.0], True)
    """

    half_base_mm: float
    half_top_mm: float
    height_mm: float
    name: str = "truncated-pyramid"

    def __post_init__(self) -> None:
        if not 0 <= self.half_top_mm < self.half_base_mm or self.height_mm <= 0:
            raise InputError(
                "a truncated pyramid needs 0 <= half_top_mm < half_base_mm and height_mm > 0; "
                f"got {self.half_top_mm}, {self.half_base_mm}, {self.height_mm}."
            )

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        d = 2 * self.half_base_mm
        return (d, d, self.height_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        a, t, h = self.half_base_mm, self.half_top_mm, self.height_mm
        s = h / (a - t)
        ax, ay = np.abs(x_mm), np.abs(y_mm)
        m = np.maximum(ax, ay)
        inside = m < a
        z = np.where(inside, np.minimum(h, s * (a - m)), 0.0)
        face = inside & (m > t)
        p = np.where(face & (ax >= ay), -s * np.sign(x_mm), 0.0)
        q = np.where(face & (ay > ax), -s * np.sign(y_mm), 0.0)
        return z, _normals_from_gradient(p, q), inside


@dataclass(frozen=True)
class SimSlot(Part):
    """A SIM-card-slot-like pocket: rectangular, chamfered walls, one corner cut.

    The pocket is ``width_mm × length_mm`` on the base plane, ``depth_mm``
    deep, its walls sloping at ``wall_deg`` to a flat floor; the top-right
    corner is cut at 45° by ``corner_mm`` (as a SIM card's). Heights are
    negative inside; ``size_mm`` gives ``-depth_mm`` as its "top" height.
    """

    width_mm: float
    length_mm: float
    depth_mm: float
    wall_deg: float = 35.0
    corner_mm: float = 2.0
    name: str = "sim-slot"

    @property
    def size_mm(self) -> tuple[float, float, float]:  # noqa: D102
        return (self.width_mm, self.length_mm, -self.depth_mm)

    def evaluate(self, x_mm, y_mm):  # noqa: D102
        a, b = self.width_mm / 2, self.length_mm / 2
        # distance to each wall's top edge, inside the outline
        d = np.stack(
            [a - x_mm, a + x_mm, b - y_mm, b + y_mm, (a + b - self.corner_mm - x_mm - y_mm)],
            axis=-1,
        )
        d[..., 4] /= np.sqrt(2.0)
        wall_normal_xy = np.array(
            [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [np.sqrt(0.5), np.sqrt(0.5)]]
        )
        k = np.argmin(d, axis=-1)
        dist = np.take_along_axis(d, k[..., None], axis=-1)[..., 0]
        inside = dist > 0
        s = np.tan(np.radians(self.wall_deg))
        on_wall = inside & (dist * s < self.depth_mm)
        z = np.where(inside, -np.minimum(dist * s, self.depth_mm), 0.0)
        # z = -s * dist on a wall: the gradient points away from the wall's edge
        g = wall_normal_xy[k] * s
        p = np.where(on_wall, g[..., 0], 0.0)
        q = np.where(on_wall, g[..., 1], 0.0)
        return z, _normals_from_gradient(p, q), inside


#: The parts library by name.
PARTS: dict[str, Part] = {
    "pyramid-50": Pyramid(50.0, 50.0, 25.0, name="pyramid-50"),
    "pyramid-50-low": Pyramid(50.0, 50.0, 12.5, name="pyramid-50-low"),
    "pyramid-20": Pyramid(20.0, 20.0, 10.0, name="pyramid-20"),
    "cube-20": Box(20.0, 20.0, 20.0, name="cube-20"),
    "plate": Box(40.0, 30.0, 2.0, name="plate"),
    "sphere-cap": SphereCap(30.0, 10.0, name="sphere-cap"),
    "hemisphere": SphereCap(15.0, 15.0, name="hemisphere"),
    "step-block": StepBlock(45.0, 20.0, (5.0, 10.0, 15.0), name="step-block"),
}


#: The colour ring-light seed's samples (seed 000, Sec. 5, Table 1 and Fig. 13) at its
#: 24 × 18 mm field of view: convex, concave, angular, convex-and-concave and a
#: SIM-card-slot-like pocket. Kept apart from :data:`PARTS` because two of them
#: sink below the base plane.
SEED_SAMPLES: dict[str, Part] = {
    "seed-convex": SphereCap(12.0, 3.0, name="seed-convex"),
    "seed-concave": SphereDimple(12.0, 3.0, name="seed-concave"),
    "seed-angular": Frustum(8.0, 3.0, 3.0, name="seed-angular"),
    "seed-convex-concave": RadialRipple(8.0, 1.2, name="seed-convex-concave"),
    "sim-slot": SimSlot(15.0, 11.0, 1.0, name="sim-slot"),
}


def get_part(name: str) -> Part:
    """Return the library part called `name` (see :data:`PARTS`)."""
    check_choice(name, PARTS, "part")
    return PARTS[name]


def render_truth(
    part: Part | str, shape: tuple[int, int], pixel_size_mm: tuple[float, float]
) -> PartTruth:
    """Evaluate a part's true height, normals and footprint at pixel centres.

    Parameters
    ----------
    part : Part or str
        A part or the name of one in :data:`PARTS`.
    shape : tuple of int
        ``(H, W)`` of the camera image.
    pixel_size_mm : tuple of float
        ``(dx, dy)`` on the base plane.

    Returns
    -------
    PartTruth

    Examples
    --------
    >>> truth = render_truth("pyramid-20", (201, 201), (0.2, 0.2))
    >>> float(truth.height_mm.max()), truth.normals[100, 100].tolist()
    (10.0, [0.0, 0.0, 1.0])
    """
    if isinstance(part, str):
        part = get_part(part)
    dx = check_positive(pixel_size_mm[0], "pixel_size_mm[0]")
    dy = check_positive(pixel_size_mm[1], "pixel_size_mm[1]")
    x, y = grid_mm(shape, (dx, dy))
    z, normals, inside = part.evaluate(x, y)
    return PartTruth(
        height_mm=z.astype(np.float64),
        normals=normals.astype(np.float64),
        mask=inside,
        pixel_size_mm=(dx, dy),
    )
