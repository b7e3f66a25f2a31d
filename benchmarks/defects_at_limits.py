"""Defects at exactly the rule's limits, and near the part's base edge (issue 18).

Run with ``.venv/bin/python benchmarks/defects_at_limits.py [--good N] [--ps-good N]
[--heightmaps-only | --ps-only]`` (nothing is stored; seeded; 14 + 8 min on the loaded
2-core machine). Two tracks, one table each, the issue's "today" numbers
beside this run's:

* **Height maps**: the seed's 50 × 50 × 25 mm pyramid (``pyramid-50``), 800 × 800 maps
  at 0.075 mm, natural variation of :class:`lumiform.sim.defects.Variation` with the
  placement widened to ±5 px and ±3°, a golden model from 10 good parts (the first at
  the nominal pose), then 100 good parts and 48 defective ones, each with one defect of
  exactly 1 mm² and 0.05 mm: 12 pits (Ø 1.128 mm, down), 12 bumps (Ø 1.128 mm, up),
  12 scratches (5 × 0.2 mm, any direction, down) and 12 edge chips (pits whose edge is
  0.14 mm from the base edge, on the flank).
* **Through photometric stereo**: the 20 × 20 × 10 mm pyramid (``pyramid-20``) on the
  simulated ring rig (:class:`lumiform.sim.photometric.PhotometricRig`, 300 × 300 px at
  0.1 mm, 12-bit camera noise, cast shadows), the same placement variation, solved with
  the ring's directions (``"ls"``) and integrated (``"dct"``); a golden model from 8
  good parts; then 24 good parts and 24 defective ones: 12 at the limits inside (pits,
  bumps, scratches) and 12 edge chips.

Every defect has walls at 45° (0.05 mm wide: a real pit's wall, which photometric
stereo can see; a vertical wall is invisible to it). Its area is at half depth, its
depth the height change. On the height maps each pixel is the mean height over 4 × 4
points of its footprint (a pixel partly covered by the defect is partly deep), as a
sensor integrates; the photometric renderer integrates the shading the same way.

Recipe: one rule, every kind, ``threshold_mm = 0.025``, ``threshold_sigma = 5``,
``min_area_mm2 = 1``, ``min_depth_mm = 0.05``, ``max_count = 0`` (the rule of
``benchmarks/inspection.py``), default guard band. A defect is *found* when a defect the
rule counts has its centroid within 1 mm of the defect's centre (the golden model's
frame is the part's). Columns: found / total, the measured area and depth of the
nearest region (median and range), verdicts (false FAIL on good parts, PASS of a
defective part = escape).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import inspection  # benchmarks/inspection.py: its recipe
import numpy as np

from lumiform import integrate, photometric
from lumiform.inspect import build_golden_model, inspect_heightmap, judge, parse_recipe
from lumiform.sim.defects import PlacedPart, Variation, simulate_part_heightmap
from lumiform.sim.parts import Part, get_part
from lumiform.sim.photometric import PhotometricRig, render_photometric
from lumiform.types import HeightMap

AREA_MM2, DEPTH_MM = inspection.SPEC_AREA_MM2, inspection.SPEC_DEPTH_MM
WALL_MM = 0.05  # 45° walls
PIT_DIAMETER_MM = 2.0 * np.sqrt(AREA_MM2 / np.pi)  # 1.128 mm at half depth
SCRATCH_MM = (5.0, 0.2)
EDGE_GAP_MM = 0.14  # from the pit's rim (half depth) to the base edge
FOUND_WITHIN_MM = 1.0

#: The rule of ``benchmarks/inspection.py`` (1 mm², 0.05 mm).
RECIPE = inspection.RECIPE

#: The issue's numbers for the code before this change ("today"), per track.
TODAY = {
    "height maps": "42/48 found; area 0.87–0.99 mm², depth 0.049 mm; 0/140 false FAIL",
    "photometric stereo": "14/24 found, 7/12 at the base edge; 6 of 52 defective parts PASS",
}


@dataclass(frozen=True)
class LimitDefect:
    """A defect in the part's frame: a pit, bump, scratch or edge chip at the limits."""

    kind: str  # "pit", "bump", "scratch", "edge chip"
    centre: tuple[float, float]
    angle: float = 0.0

    @property
    def sign(self) -> float:
        return 1.0 if self.kind == "bump" else -1.0

    def weight(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """Profile in [0, 1] (1 at full depth) and its gradient (∂/∂u, ∂/∂v)."""
        du, dv = u - self.centre[0], v - self.centre[1]
        if self.kind == "scratch":
            c, s = np.cos(self.angle), np.sin(self.angle)
            a, b = du * c + dv * s, -du * s + dv * c
            wa, ga = _ramp(np.abs(a), SCRATCH_MM[0] / 2)
            wb, gb = _ramp(np.abs(b), SCRATCH_MM[1] / 2)
            ga, gb = ga * np.sign(a), gb * np.sign(b)
            # d/du = d/da · c − d/db · s, d/dv = d/da · s + d/db · c
            return wa * wb, ga * wb * c - wa * gb * s, ga * wb * s + wa * gb * c
        r = np.hypot(du, dv)
        w, g = _ramp(r, PIT_DIAMETER_MM / 2)
        safe = np.where(r > 0, r, 1.0)
        return w, g * du / safe, g * dv / safe


def _ramp(dist: np.ndarray, half_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """1 inside ``half − wall/2``, 0 beyond ``half + wall/2``, linear between; d/d(dist)."""
    t = (half_mm + WALL_MM / 2 - dist) / WALL_MM
    w = np.clip(t, 0.0, 1.0)
    return w, np.where((t > 0) & (t < 1), -1.0 / WALL_MM, 0.0)


@dataclass(frozen=True)
class DefectivePart(Part):
    """A library part with :class:`LimitDefect` s; heights averaged over `supersample`² points
    of a pixel of `pixel_mm` (1: at the point)."""

    base: Part
    defects: tuple[LimitDefect, ...] = ()
    pixel_mm: float = 0.1
    supersample: int = 1
    name: str = "defective"
    offsets: tuple[float, ...] = field(init=False, default=())

    def __post_init__(self) -> None:
        s = self.supersample
        object.__setattr__(
            self, "offsets", tuple(((i + 0.5) / s - 0.5) * self.pixel_mm for i in range(s))
        )

    @property
    def size_mm(self) -> tuple[float, float, float]:
        return self.base.size_mm

    def evaluate(self, x_mm, y_mm):
        z, n, inside = self.base.evaluate(x_mm, y_mm)
        p, q = -n[..., 0] / n[..., 2], -n[..., 1] / n[..., 2]
        for d in self.defects:
            mean = np.zeros_like(z)
            for ox in self.offsets:
                for oy in self.offsets:
                    mean += d.weight(x_mm + ox, y_mm + oy)[0]
            mean /= len(self.offsets) ** 2
            _, gu, gv = d.weight(x_mm, y_mm)
            z = z + d.sign * DEPTH_MM * mean
            p, q = p + d.sign * DEPTH_MM * gu, q + d.sign * DEPTH_MM * gv
        normal = np.stack([-p, -q, np.ones_like(p)], axis=-1)
        return z, normal / np.linalg.norm(normal, axis=-1, keepdims=True), inside


def limit_defects(rng: np.random.Generator, kind: str, half_mm: float) -> LimitDefect:
    """One defect of `kind` at a random place of the pyramid of half side `half_mm`."""
    if kind == "edge chip":
        # on one of the four flanks, the rim EDGE_GAP_MM inside the base edge
        inset = half_mm - EDGE_GAP_MM - PIT_DIAMETER_MM / 2
        along = float(rng.uniform(-0.6, 0.6) * half_mm)
        side = int(rng.integers(4))
        centre = [(inset, along), (-inset, along), (along, inset), (along, -inset)][side]
        return LimitDefect(kind, (float(centre[0]), float(centre[1])))
    inner = 0.7 * half_mm
    centre = (float(rng.uniform(-inner, inner)), float(rng.uniform(-inner, inner)))
    return LimitDefect(kind, centre, float(rng.uniform(0.0, np.pi)))


@dataclass
class Track:
    name: str
    part: str
    variation: Variation
    make_map: object  # (rng, DefectivePart, nominal) -> HeightMap
    plan: list[str]
    n_good: int
    n_golden: int
    rows: list = field(default_factory=list)
    good_fail: int = 0
    seconds: float = 0.0


def run_track(track: Track, rng: np.random.Generator) -> None:
    recipe = parse_recipe(RECIPE)
    base = get_part(track.part)
    half = base.size_mm[0] / 2
    t0 = time.perf_counter()
    golden = [track.make_map(rng, (), k == 0) for k in range(track.n_golden)]
    model = build_golden_model(golden)
    for _ in range(track.n_good):
        result = inspect_heightmap(track.make_map(rng, (), False), recipe, reference=model)
        track.good_fail += result.verdict == "FAIL"
    for kind in track.plan:
        defect = limit_defects(rng, kind, half)
        result = inspect_heightmap(track.make_map(rng, (defect,), False), recipe, reference=model)
        counted = {id(j) for j in _counted(result, recipe)}
        near = sorted(
            result.defects,
            key=lambda d: np.hypot(
                d.centroid_mm[0] - defect.centre[0], d.centroid_mm[1] - defect.centre[1]
            ),
        )
        nearest = near[0] if near else None
        dist = (
            np.inf
            if nearest is None
            else float(
                np.hypot(
                    nearest.centroid_mm[0] - defect.centre[0],
                    nearest.centroid_mm[1] - defect.centre[1],
                )
            )
        )
        found = any(
            id(d) in counted
            and np.hypot(d.centroid_mm[0] - defect.centre[0], d.centroid_mm[1] - defect.centre[1])
            <= FOUND_WITHIN_MM
            for d in result.defects
        )
        track.rows.append(
            (defect, found, nearest if dist <= FOUND_WITHIN_MM else None, result.verdict)
        )
    track.seconds = time.perf_counter() - t0


def _counted(result, recipe):
    """The defects the recipe's rule counts: each alone makes the verdict FAIL."""
    return [d for d in result.defects if judge(recipe, {}, [d])[0] == "FAIL"]


def height_map_track(n_good: int) -> Track:
    pixel = 0.075
    variation = Variation(shift_mm=5 * pixel, rotation_deg=3.0)

    def make(rng, defects, nominal):
        part = DefectivePart(get_part("pyramid-50"), tuple(defects), pixel, 4)
        return simulate_part_heightmap(
            rng, part=part, shape=(800, 800), pixel_size_mm=(pixel, pixel),
            variation=variation, nominal=nominal,
        )  # fmt: skip

    plan = [k for k in ("pit", "bump", "scratch", "edge chip") for _ in range(12)]
    return Track("height maps", "pyramid-50", variation, make, plan, n_good, 10)


def ps_track(n_good: int) -> Track:
    from lumiform.sim.camera import OrthographicCamera

    pixel = 0.1
    variation = Variation(shift_mm=5 * pixel, rotation_deg=3.0)
    rig = PhotometricRig(camera=OrthographicCamera(300, 300, (pixel, pixel), bit_depth=12))
    dirs = rig.ring.distant_directions()

    def make(rng, defects, nominal):
        if nominal:
            theta = tx = ty = 0.0
        else:
            theta = float(np.radians(rng.uniform(-3.0, 3.0)))
            tx, ty = (float(v) for v in rng.uniform(-variation.shift_mm, variation.shift_mm, 2))
        part = DefectivePart(get_part("pyramid-20"), tuple(defects), pixel, 1)
        images = render_photometric(PlacedPart(part, theta, tx, ty), rig, rng)
        res = photometric.solve(images, dirs, method="ls")
        z = integrate.integrate_normals(
            res.normals, mask=res.valid, method="dct", spacing=(pixel, pixel)
        )
        return HeightMap(z, (pixel, pixel), {"source": "simulated photometric stereo"})

    plan = [k for k in ("pit", "bump", "scratch") for _ in range(4)] + ["edge chip"] * 12
    return Track("photometric stereo", "pyramid-20", variation, make, plan, n_good, 8)


def report(track: Track) -> None:
    rows = track.rows
    print(f"\n== {track.name} ({track.part}; {track.n_golden} golden, {track.n_good} good, "
          f"{len(rows)} defective parts; {track.seconds:.0f} s) ==")  # fmt: skip
    print(f"   today (issue 18): {TODAY[track.name]}")
    print(f"   {'kind':10s} {'found':>7s}   {'area mm² median [min, max]':28s} "
          f"{'depth mm median [min, max]':28s}")  # fmt: skip
    kinds = list(dict.fromkeys(d.kind for d, *_ in rows))
    for kind in [*kinds, "all"]:
        sel = [r for r in rows if kind in ("all", r[0].kind)]
        found = sum(r[1] for r in sel)
        measured = [r[2] for r in sel if r[2] is not None]
        area = np.array([m.area_mm2 for m in measured])
        depth = np.array(
            [
                m.max_depth_mm if getattr(m, "depth_mm", None) is None else m.depth_mm
                for m in measured
            ]
        )

        def fmt(a):
            return f"{np.median(a):.3f} [{a.min():.3f}, {a.max():.3f}]" if a.size else "-"

        print(f"   {kind:10s} {found:3d}/{len(sel):<3d}   {fmt(area):28s} {fmt(depth):28s}")
    escapes = sum(r[3] == "PASS" for r in rows)
    print(f"   good parts FAIL (false FAIL): {track.good_fail}/{track.n_good}; "
          f"defective parts PASS (escape): {escapes}/{len(rows)}")  # fmt: skip


def main(argv: list[str]) -> None:
    n_good = int(argv[argv.index("--good") + 1]) if "--good" in argv else 100
    n_ps_good = int(argv[argv.index("--ps-good") + 1]) if "--ps-good" in argv else 24
    tracks = []
    if "--ps-only" not in argv:
        tracks.append(height_map_track(n_good))
    if "--heightmaps-only" not in argv:
        tracks.append(ps_track(n_ps_good))
    for track in tracks:
        run_track(track, np.random.default_rng(18))
        report(track)


if __name__ == "__main__":
    main(sys.argv[1:])
