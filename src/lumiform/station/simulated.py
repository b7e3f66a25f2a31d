"""The simulated station: a production line of good and defective parts under the ring light.

A station on a fresh machine has no hardware, so ``lumiform run`` on a rig
file whose camera is ``backend = "simulated"`` puts a stream of simulated
production parts under the simulated camera:

* :func:`production_plan` — part after part, a serial number, a placement
  (±0.5 mm, ±0.5°) and, for about one part in three, defects: dents and bumps
  (raised-cosine, Ø 3–6 mm, 0.15–0.4 mm) and scratches (4–10 mm long,
  0.6–1 mm wide, 0.15–0.3 mm deep). Seeded: a seed gives the same line.
* :class:`ProductionScene` — the scene the simulated camera images
  (:class:`lumiform.acquire.simulated.SimulatedScene` with a faster renderer):
  the library part's analytic normals are rendered once on the camera grid;
  each part moves them by its placement (``cv2.warpAffine``), adds its defects'
  analytic slopes and shades them as a Lambertian surface under the ring's four
  distant segments, with the camera's shot and read noise
  (:meth:`lumiform.sim.OrthographicCamera.expose`). It renders the seed
  camera's 1296 × 966 frames in a small fraction of the full renderer's time
  (:func:`lumiform.sim.render_photometric`, which supersamples and marches
  cast shadows), at the price of no cast shadows: on the SL-120W ring (segments
  about 54° above the field) the seed's 45° pyramid casts none on itself, and
  parts with vertical walls should use ``lumiform capture`` (full renderer).
  The chrome sphere is rendered by the full renderer, so ``lumiform calibrate
  lights`` measures the same four directions the scene shades with.
* :func:`simulated_board_image` — a chessboard lying on the base plane, as
  the camera sees it: what ``lumiform calibrate reference-plane`` measures the
  pixel size from on the simulated rig (seed §5.4.1).

Only the simulated station uses this module; algorithms never see it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from lumiform.acquire.rig import Rig
from lumiform.acquire.simulated import SimulatedScene
from lumiform.errors import InputError
from lumiform.sim import OrthographicCamera, PhotometricRig
from lumiform.sim.parts import render_truth

__all__ = [
    "DEFECT_KINDS",
    "ProductionPart",
    "ProductionScene",
    "SimDefect",
    "production_plan",
    "production_scene",
    "simulated_board_image",
]

DEFECT_KINDS = ("dent", "bump", "scratch")
"""Kinds of :class:`SimDefect`."""


@dataclass(frozen=True)
class SimDefect:
    """A smooth defect in the part's frame (mm): what photometric stereo can see.

    Attributes
    ----------
    kind : {"dent", "bump", "scratch"}
    centre_mm : tuple of float
        ``(x, y)`` in the part's frame (x right, y up, 0 at the part's centre).
    size_mm : tuple of float
        Diameter (dent, bump) or ``(length, width)`` (scratch).
    depth_mm : float
        Peak height change (down for dent and scratch, up for a bump).
    angle_rad : float
        Direction of a scratch's length.
    """

    kind: str
    centre_mm: tuple[float, float]
    size_mm: tuple[float, ...]
    depth_mm: float
    angle_rad: float = 0.0

    def label(self) -> str:
        """Short text: kind, size and depth."""
        if self.kind == "scratch":
            return (
                f"scratch {self.size_mm[0]:.1f}×{self.size_mm[1]:.2f} mm, {self.depth_mm:.2f} mm"
            )
        return f"{self.kind} Ø{self.size_mm[0]:.1f} mm, {self.depth_mm:.2f} mm"

    def reach_mm(self) -> float:
        """Radius around the centre outside which the defect changes nothing."""
        return max(self.size_mm) / 2.0

    def slopes(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """Height change and its gradient ``(h, ∂h/∂u, ∂h/∂v)`` at part-frame points."""
        du, dv = u - self.centre_mm[0], v - self.centre_mm[1]
        sign = 1.0 if self.kind == "bump" else -1.0
        if self.kind in ("dent", "bump"):
            radius = self.size_mm[0] / 2.0
            rho = np.hypot(du, dv)
            inside = rho < radius
            h = np.where(
                inside, sign * self.depth_mm * 0.5 * (1 + np.cos(np.pi * rho / radius)), 0
            )
            dh = np.where(
                inside,
                -sign * self.depth_mm * 0.5 * np.pi / radius * np.sin(np.pi * rho / radius),
                0,
            )
            with np.errstate(invalid="ignore", divide="ignore"):
                gu = np.where(rho > 0, dh * du / rho, 0.0)
                gv = np.where(rho > 0, dh * dv / rho, 0.0)
            return h, gu, gv
        length, width = self.size_mm[0], self.size_mm[1]
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        a = du * c + dv * s
        b = -du * s + dv * c
        inside = (np.abs(a) < length / 2) & (np.abs(b) < width / 2)
        f = 0.5 * (1 + np.cos(2 * np.pi * b / width))
        g = 0.5 * (1 + np.cos(2 * np.pi * a / length))
        df = -0.5 * 2 * np.pi / width * np.sin(2 * np.pi * b / width)
        dg = -0.5 * 2 * np.pi / length * np.sin(2 * np.pi * a / length)
        h = np.where(inside, sign * self.depth_mm * f * g, 0.0)
        ga = np.where(inside, sign * self.depth_mm * f * dg, 0.0)
        gb = np.where(inside, sign * self.depth_mm * df * g, 0.0)
        return h, ga * c - gb * s, ga * s + gb * c


@dataclass(frozen=True)
class ProductionPart:
    """One simulated production part: serial, placement and defects (the truth).

    Attributes
    ----------
    serial : str
    shift_mm : tuple of float
        Placement of the part's centre, ``(x, y)``.
    rotation_deg : float
        In-plane rotation, counter-clockwise.
    defects : tuple of SimDefect
    seed : int
        Seed of the camera noise of its capture.
    """

    serial: str
    shift_mm: tuple[float, float] = (0.0, 0.0)
    rotation_deg: float = 0.0
    defects: tuple[SimDefect, ...] = ()
    seed: int = 0

    @property
    def good(self) -> bool:
        """No defect was put on it."""
        return not self.defects

    def describe(self) -> dict[str, Any]:
        """The truth, for the scan's ``[simulation]`` table and the tests."""
        return {
            "serial": self.serial,
            "shift_mm": list(self.shift_mm),
            "rotation_deg": self.rotation_deg,
            "defects": [d.label() for d in self.defects],
            "good": self.good,
        }


def _defect(rng: np.random.Generator, kind: str, half_mm: float) -> SimDefect:
    inner = 0.55 * half_mm
    centre = (float(rng.uniform(-inner, inner)), float(rng.uniform(-inner, inner)))
    if kind == "scratch":
        size = (float(rng.uniform(4.0, 10.0)), float(rng.uniform(0.6, 1.0)))
        return SimDefect(kind, centre, size, float(rng.uniform(0.15, 0.3)), rng.uniform(0, np.pi))
    return SimDefect(kind, centre, (float(rng.uniform(3.0, 6.0)),), float(rng.uniform(0.15, 0.4)))


def production_plan(
    count: int,
    /,
    *,
    seed: int = 0,
    defective_every: int = 3,
    half_mm: float = 25.0,
    first_serial: int = 1,
    prefix: str = "SN",
) -> list[ProductionPart]:
    """The next `count` parts of the simulated line.

    Every `defective_every`-th part (the 3rd, 6th, …) gets one or two defects
    of random kinds, sizes and places inside the part; the others are good.
    All parts are placed with ±0.5 mm and ±0.5° of natural variation.

    Examples
    --------
    >>> plan = production_plan(6, seed=1)
    >>> [p.good for p in plan], plan[0].serial
    ([True, True, False, True, True, False], 'SN000001')
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise InputError(f"`count` must be a whole number >= 0; got {count!r}.")
    if defective_every < 1:
        raise InputError(f"`defective_every` must be >= 1; got {defective_every!r}.")
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(count):
        number = first_serial + k
        shift = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)))
        rotation = float(rng.uniform(-0.5, 0.5))
        defects: tuple[SimDefect, ...] = ()
        if number % defective_every == 0:
            n = int(rng.integers(1, 3))
            defects = tuple(_defect(rng, str(rng.choice(DEFECT_KINDS)), half_mm) for _ in range(n))
        noise_seed = int(rng.integers(0, 2**31 - 1))
        parts.append(
            ProductionPart(f"{prefix}{number:06d}", shift, rotation, defects, seed=noise_seed)
        )
    return parts


class ProductionScene(SimulatedScene):
    """A :class:`SimulatedScene` that images one production part after another, quickly.

    :meth:`load` puts a :class:`ProductionPart` under the camera; ``stack("part")``
    renders it (see the module notes); the chrome sphere is the full renderer's.

    Parameters
    ----------
    part : str
        The library part being produced (``[scene] part``).
    rig : PhotometricRig
        Camera, ring and materials (distant ring mode).
    seed : int
        Seed of the chrome sphere's noise.
    """

    def __init__(self, part: str, *, rig: PhotometricRig, seed: int = 0) -> None:
        super().__init__(part, rig=rig, seed=seed)
        cam = self.rig.camera
        truth = render_truth(self.part, cam.shape, cam.pixel_size_mm)
        self._normals = truth.normals.astype(np.float32)
        self._mask = truth.mask.astype(np.uint8)
        directions = self.rig.ring.distant_directions()
        self._vectors = directions / directions[:, 2:3]  # irradiance of a distant segment
        self.instance = ProductionPart("SN000000")
        self._instance_rng = np.random.default_rng(0)

    def load(self, instance: ProductionPart, /) -> None:
        """Put `instance` under the camera (the next capture images it)."""
        with self._lock:
            self.instance = instance
            self._stacks.pop("part", None)
            self._instance_rng = np.random.default_rng(instance.seed)
            self.attempts = {}

    def describe(self) -> dict[str, Any]:
        """The scan's ``part`` and ``simulation`` tables, with the part's truth."""
        out = super().describe()
        out["simulation"] = {**out["simulation"], "production": self.instance.describe()}
        return out

    def stack(self, role: str) -> np.ndarray:
        """The ``(K, H, W)`` stack of `role`: the production part, or the chrome sphere."""
        if role != "part":
            return super().stack(role)
        with self._lock:
            if "part" not in self._stacks:
                images = self._render(self.instance)
                images.flags.writeable = False
                self._stacks["part"] = images
            return self._stacks["part"]

    def _render(self, inst: ProductionPart) -> np.ndarray:
        cam = self.rig.camera
        H, W = cam.shape
        dx, dy = cam.pixel_size_mm
        theta = np.radians(inst.rotation_deg)
        c, s = np.cos(theta), np.sin(theta)
        tx, ty = inst.shift_mm
        m = _placement_matrix(H, W, dx, dy, theta, tx, ty)
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        warped = cv2.warpAffine(
            self._normals, m, (W, H), flags=flags, borderMode=cv2.BORDER_REPLICATE
        )
        mask = cv2.warpAffine(
            self._mask, m, (W, H), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
        ).astype(bool)
        nx = c * warped[..., 0] - s * warped[..., 1]
        ny = s * warped[..., 0] + c * warped[..., 1]
        nz = np.maximum(warped[..., 2], 1e-3)
        p, q = -nx / nz, -ny / nz
        for d in inst.defects:
            self._add_defect(p, q, d, (H, W), (dx, dy), theta, (tx, ty))
        norm = np.sqrt(p * p + q * q + 1.0)
        normals = np.stack([-p / norm, -q / norm, 1.0 / norm], axis=-1)
        part, base = self.rig.part_material, self.rig.base_material
        albedo = np.where(mask, part.albedo, base.albedo).astype(np.float32)
        images = []
        for vector in self._vectors:
            shade = albedo * np.clip(normals @ vector.astype(np.float32), 0.0, None)
            images.append(_expose(cam, self.rig.exposure * shade, self._instance_rng))
        return np.stack(images)

    @staticmethod
    def _add_defect(
        p: np.ndarray,
        q: np.ndarray,
        d: SimDefect,
        shape: tuple[int, int],
        px: tuple[float, float],
        theta: float,
        shift: tuple[float, float],
    ) -> None:
        """Add a defect's slopes to the gradient maps `p`, `q` (in place, on a window)."""
        H, W = shape
        dx, dy = px
        c, s = np.cos(theta), np.sin(theta)
        x_c = c * d.centre_mm[0] - s * d.centre_mm[1] + shift[0]
        y_c = s * d.centre_mm[0] + c * d.centre_mm[1] + shift[1]
        col = x_c / dx + (W - 1) / 2.0
        row = (H - 1) / 2.0 - y_c / dy
        reach = d.reach_mm() / min(dx, dy) + 2
        r0, r1 = max(int(row - reach), 0), min(int(row + reach) + 2, H)
        c0, c1 = max(int(col - reach), 0), min(int(col + reach) + 2, W)
        if r0 >= r1 or c0 >= c1:
            return
        x = (np.arange(c0, c1) - (W - 1) / 2.0) * dx
        y = ((H - 1) / 2.0 - np.arange(r0, r1)) * dy
        x, y = np.meshgrid(x, y)
        u = c * (x - shift[0]) + s * (y - shift[1])
        v = -s * (x - shift[0]) + c * (y - shift[1])
        _h, gu, gv = d.slopes(u, v)
        p[r0:r1, c0:c1] += c * gu - s * gv
        q[r0:r1, c0:c1] += s * gu + c * gv


def _expose(
    camera: OrthographicCamera, signal: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """:meth:`OrthographicCamera.expose` with shot noise as its Gaussian limit, in float32.

    Shot noise (Poisson, variance = electrons) and read noise are drawn as one
    normal variable of variance ``electrons + read_noise_e²``: at the
    thousands of electrons of a lit pixel the Poisson law is that normal law to
    well under a grey level, and one float32 draw is several times faster than
    a Poisson draw per pixel.
    """
    electrons = np.clip(signal, 0.0, None).astype(np.float32) * np.float32(camera.full_well_e)
    if camera.noise:
        sigma = np.sqrt(electrons + np.float32(camera.read_noise_e**2))
        electrons += sigma * rng.standard_normal(electrons.shape, dtype=np.float32)
    value = electrons * np.float32(camera.max_value / camera.full_well_e)
    return np.clip(np.rint(value), 0, camera.max_value).astype(camera.dtype)


def _placement_matrix(
    H: int, W: int, dx: float, dy: float, theta: float, tx: float, ty: float
) -> np.ndarray:
    """2 × 3 map from a destination pixel ``(col, row)`` to the nominal part's pixel."""
    c, s = np.cos(theta), np.sin(theta)
    cx0, cy0 = (W - 1) / 2.0, (H - 1) / 2.0
    # pixel -> mm: x = (col - cx0) dx, y = (cy0 - row) dy; part frame: R(-θ)(x - t)
    to_mm = np.array([[dx, 0.0, -cx0 * dx], [0.0, -dy, cy0 * dy], [0.0, 0.0, 1.0]])
    shift = np.array([[1.0, 0.0, -tx], [0.0, 1.0, -ty], [0.0, 0.0, 1.0]])
    rotate = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    to_px = np.linalg.inv(to_mm)
    return (to_px @ rotate @ shift @ to_mm)[:2]


def production_scene(rig: Rig, /) -> ProductionScene:
    """Swap the scene of a simulated photometric-stereo :class:`Rig` for a production line.

    The rig's camera, light controller and stage (built by
    :func:`lumiform.acquire.open_rig` from a rig file with ``backend =
    "simulated"``) are pointed at a :class:`ProductionScene` of the same part,
    rig geometry and seed; the scene is returned so :meth:`ProductionScene.load`
    can put each part under the camera.

    Raises
    ------
    InputError
        The rig is not the simulated photometric-stereo rig.
    """
    scene = rig.stage
    if not isinstance(scene, SimulatedScene) or rig.modality != "photometric_stereo":
        raise InputError(
            "the simulated production line needs the simulated photometric-stereo rig "
            '(`[camera] backend = "simulated"`, `[rig] modality = "photometric_stereo"`).'
        )
    if scene.rig.ring.mode != "distant":
        raise InputError(
            "the simulated production line renders the ring's distant mode; remove "
            '`light.mode = "near"` from the rig file for `lumiform run`.'
        )
    line = ProductionScene(scene.part_name, rig=scene.rig, seed=scene.seed)
    for device in (rig.camera, rig.light):
        if getattr(device, "scene", None) is scene:
            device.scene = line  # type: ignore[union-attr]
    rig.stage = line
    rig.extra_meta = line.describe()
    return line


def simulated_board_image(
    camera: OrthographicCamera,
    /,
    *,
    columns: int,
    rows: int,
    square_mm: float,
    rng: np.random.Generator,
    angle_deg: float = 3.0,
    exposure: float = 0.8,
    supersample: int = 4,
) -> np.ndarray:
    """A chessboard flat on the base plane, seen by the simulated camera, lit evenly.

    The board has ``(columns + 1) × (rows + 1)`` squares of `square_mm` (so
    `columns` × `rows` inner corners, OpenCV's convention), a white margin of
    one square, is centred on the field and turned by `angle_deg`. Each pixel
    averages ``supersample²`` samples (edges are anti-aliased as a real sensor
    sees them); the camera adds its noise.

    Returns
    -------
    numpy.ndarray, shape (H, W)
        The camera's digital image (uint8 or uint16).

    Raises
    ------
    InputError
        The board (with its margin) does not fit in the field of view.
    """
    H, W = camera.shape
    dx, dy = camera.pixel_size_mm
    width_mm = (columns + 3) * square_mm
    height_mm = (rows + 3) * square_mm
    if width_mm > 0.95 * W * dx or height_mm > 0.95 * H * dy:
        raise InputError(
            f"a {columns}x{rows} board of {square_mm:g} mm squares ({width_mm:g} × {height_mm:g} "
            f"mm with its margin) does not fit the {W * dx:g} × {H * dy:g} mm field; use smaller "
            "squares (--square-mm) or fewer corners (--board)."
        )
    k = int(supersample)
    cols = (np.arange(W * k) + 0.5) / k - 0.5
    rows_px = (np.arange(H * k) + 0.5) / k - 0.5
    x = (cols - (W - 1) / 2.0) * dx
    y = ((H - 1) / 2.0 - rows_px) * dy
    xx, yy = np.meshgrid(x, y)
    a = np.radians(angle_deg)
    u = np.cos(a) * xx + np.sin(a) * yy
    v = -np.sin(a) * xx + np.cos(a) * yy
    half_w, half_h = (columns + 1) * square_mm / 2, (rows + 1) * square_mm / 2
    on_board = (np.abs(u) < half_w) & (np.abs(v) < half_h)
    margin = (np.abs(u) < half_w + square_mm) & (np.abs(v) < half_h + square_mm)
    dark = (np.floor((u + half_w) / square_mm) + np.floor((v + half_h) / square_mm)) % 2 == 0
    albedo = np.where(margin, 0.9, 0.3)
    albedo = np.where(on_board & dark, 0.08, albedo)
    signal = albedo.reshape(H, k, W, k).mean(axis=(1, 3))
    return camera.expose(exposure * signal, rng)
