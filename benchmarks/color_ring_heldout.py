"""Colour ring light, issue 18: held-out rig and parts, side by side with today's numbers.

Run through ``benchmarks/color_ring.py`` (``--held-out`` for these tables only,
``--quick`` for 320 x 240). Everything here is built apart from the simulator's
defaults (:data:`lumiform.pipeline.ring.SIM_RIG`, the seed's samples):

- the rig as built: ring radii (18.5, 37, 47.5) mm and heights (63, 32.5, 17) mm
  (nominal design (20, 35, 50) / (60, 35, 15) mm, which the calibration starts
  from), gains (0.78, 0.66, 0.72), 60 LEDs per ring and a 3-CCD prism's
  crosstalk :data:`CCD3`;
- the parts: a cap, a cone, a bowl, a truncated pyramid (base 14, top 6, h 3 mm),
  a 13 x 9 x 1.2 mm slot with 45° walls, a dome-and-trough ripple, a frustum and
  a truncated pyramid turned by 20°;
- the camera: Gaussian noise of 0.5 % (or 1 %) of full scale, 16-bit.

"today" columns are main at commit 25724de (before issue 18) on the very same
renders (same seeds): ``reconstruct_ring`` with its default polar integration,
and with the eikonal solve (sense from the part) where a part needs it. They were
measured once by running that commit's ``reconstruct_ring`` on these renders and
are recorded in :data:`TODAY` (values: RMS over the footprint, % of the height
range; the mean error over the part's top (within 2 % of its extreme height),
% of its height; the largest error along the centre row, % of the range).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from lumiform.calibrate.colorring import calibrate_ring
from lumiform.colorring import ColorRingRig
from lumiform.colorring.reconstruct import reconstruct_ring
from lumiform.sim.colorring import ColorRingLight, render_color_ring
from lumiform.sim.parts import (
    PARTS,
    Box,
    Frustum,
    Part,
    RadialRipple,
    SimSlot,
    SphereCap,
    SphereDimple,
    TruncatedPyramid,
)

console = Console(width=160)
FIELD_MM = (24.0, 18.0)
HELD_RIG = ColorRingRig(
    ring_radius_mm=(18.5, 37.0, 47.5), ring_height_mm=(63.0, 32.5, 17.0), gains=(0.78, 0.66, 0.72)
)
#: A 3-CCD prism's channel leakage (rows: output R, G, B).
CCD3 = ((0.95, 0.04, 0.01), (0.035, 0.93, 0.035), (0.01, 0.05, 0.94))
BALL = SphereCap(8.0, 6.0)


class Rotated(Part):
    """A part turned about the axis by `deg` degrees."""

    def __init__(self, part: Part, deg: float, name: str) -> None:
        self.part, self.deg, self.name = part, deg, name

    @property
    def size_mm(self) -> tuple[float, float, float]:
        return self.part.size_mm

    def evaluate(self, x_mm: Any, y_mm: Any) -> tuple[np.ndarray, ...]:
        c, s = np.cos(np.radians(self.deg)), np.sin(np.radians(self.deg))
        z, n, inside = self.part.evaluate(c * x_mm + s * y_mm, -s * x_mm + c * y_mm)
        nx, ny = c * n[..., 0] - s * n[..., 1], s * n[..., 0] + c * n[..., 1]
        return z, np.stack([nx, ny, n[..., 2]], -1), inside


PARTS_HELD: dict[str, Part] = {
    "cap": SphereCap(10.0, 2.5, name="cap"),
    "cone": Frustum(7.0, 0.0, 3.0, name="cone"),
    "bowl": SphereDimple(14.0, 2.0, name="bowl"),
    "trunc-pyramid": TruncatedPyramid(7.0, 3.0, 3.0, name="trunc-pyramid"),
    "slot45": SimSlot(13.0, 9.0, 1.2, wall_deg=45.0, corner_mm=2.0, name="slot45"),
    "ripple": RadialRipple(7.0, 1.0, name="ripple"),
    "frustum": Frustum(6.5, 2.5, 2.0, name="frustum"),
    "pyramid-rot": Rotated(TruncatedPyramid(6.0, 2.0, 2.5), 20.0, "pyramid-rot"),
}
PLANE = Box(60.0, 60.0, 1.5, name="plane")  # covers the field

#: Today's numbers (main at 25724de, same renders): (size, noise) -> part ->
#: {"polar": (part RMS, top, row max), "eikonal": (...)}; "plane": valid fraction.
TODAY: dict[tuple[tuple[int, int], float], dict[str, Any]] = {
    ((768, 1024), 0.005): {
        "cap": {"polar": (0.26, 0.23, 0.69), "eikonal": (0.27, -0.55, 1.04)},
        "cone": {"polar": (0.14, 0.26, 0.48), "eikonal": (0.04, -0.15, 0.27)},
        "bowl": {"polar": (0.22, -0.23, 0.77), "eikonal": (0.23, 0.47, 0.97)},
        "trunc-pyramid": {"polar": (12.18, 15.38, 53.10), "eikonal": (0.47, -0.91, 0.95)},
        "slot45": {"polar": (23.45, -17.53, 49.44), "eikonal": (1.15, 1.37, 1.40)},
        "ripple": {"polar": (0.23, -0.18, 0.60), "eikonal": (85.29, 201.63, 107.23)},
        "frustum": {"polar": (0.27, 0.44, 1.79), "eikonal": (0.22, -0.51, 0.60)},
        "pyramid-rot": {"polar": (10.88, 15.22, 33.53), "eikonal": (0.48, -0.97, 1.03)},
        "plane": 0.262,
    },
    ((240, 320), 0.005): {
        "cap": {"polar": (0.61, 0.11, 1.82), "eikonal": (1.10, -1.94, 2.39)},
        "cone": {"polar": (0.27, 0.13, 0.73), "eikonal": (0.37, -1.09, 1.29)},
        "bowl": {"polar": (0.55, -0.07, 1.14), "eikonal": (0.91, 1.52, 1.95)},
        "trunc-pyramid": {"polar": (11.55, 14.43, 9.12), "eikonal": (1.35, -2.39, 2.50)},
        "slot45": {"polar": (23.85, -18.31, 51.12), "eikonal": (3.73, 4.65, 4.75)},
        "ripple": {"polar": (0.64, -0.02, 1.76), "eikonal": (84.46, 199.03, 105.67)},
        "frustum": {"polar": (0.65, 0.73, 2.72), "eikonal": (0.88, -1.91, 2.04)},
        "pyramid-rot": {"polar": (10.88, 15.25, 33.55), "eikonal": (0.89, -2.01, 2.17)},
        "plane": 0.256,
    },
    ((240, 320), 0.01): {
        "cap": {"polar": (0.94, -0.05, 6.61), "eikonal": (1.05, -2.00, 2.81)},
        "cone": {"polar": (0.44, -0.06, 1.16), "eikonal": (0.30, -0.92, 1.12)},
        "bowl": {"polar": (0.69, 0.27, 6.97), "eikonal": (0.96, 2.53, 3.85)},
        "trunc-pyramid": {"polar": (11.15, 13.75, 8.84), "eikonal": (1.93, -3.89, 4.08)},
        "slot45": {"polar": (21.19, -15.34, 24.85), "eikonal": (6.63, 8.49, 8.61)},
        "ripple": {"polar": (0.93, 0.02, 3.98), "eikonal": (84.50, 199.43, 106.33)},
        "frustum": {"polar": (0.87, 0.93, 3.51), "eikonal": (1.06, -2.49, 2.70)},
        "pyramid-rot": {"polar": (10.66, 14.55, 21.95), "eikonal": (0.96, -2.38, 2.63)},
        "plane": 0.210,
    },
}


def px_of(shape: tuple[int, int]) -> tuple[float, float]:
    return (FIELD_MM[0] / shape[1], FIELD_MM[1] / shape[0])


def render(part: Part, shape: tuple[int, int], noise: float, seed: int) -> tuple[Any, Any]:
    """Linear image (full-scale units): Gaussian noise `noise` of full scale, 16-bit."""
    light = ColorRingLight(rig=HELD_RIG, emitters_per_ring=60)
    img, truth = render_color_ring(
        part, light=light, shape=shape, pixel_size_mm=px_of(shape), crosstalk=CCD3
    )
    img = img + np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(np.round(img * 65535) / 65535, 0.0, 1.0), truth


def errors(z: np.ndarray, truth: Any) -> tuple[float, float, float]:
    """(part RMS % of range, mean top error % of height, centre-row max % of range)."""
    th = truth.height_mm
    span = float(th.max() - th.min())
    m = truth.mask & np.isfinite(z)
    e = z - th
    part = 100 * float(np.sqrt(np.mean(e[m] ** 2))) / span
    row = z.shape[0] // 2
    worst = 100 * float(np.max(np.abs(e[row][m[row]]))) / span
    ext = th.max() if abs(th.max()) >= abs(th.min()) else th.min()
    top = m & (np.abs(th - ext) < 0.02 * abs(ext))
    peak = 100 * float(np.mean(z[top]) - np.mean(th[top])) / abs(ext)
    return part, peak, worst


def _f(e: tuple[float, float, float]) -> str:
    return f"{e[0]:.2f} / {e[1]:+.2f} / {e[2]:.2f}"


def verdict(ok: bool) -> str:
    return "[green]PASS[/]" if ok else "[red]FAIL[/]"


def calibrate(shape: tuple[int, int], noise: float) -> Any:
    plate, _ = render(PARTS["plate"], shape, noise, 101)
    ball, _ = render(BALL, shape, noise, 102)
    return calibrate_ring(
        plate, ball, nominal=ColorRingRig(), pixel_size_mm=px_of(shape), plate_height_mm=2.0,
        sphere=BALL,
    )  # fmt: skip


def parts_table(shape: tuple[int, int], noise: float, cal: Any) -> None:
    px = px_of(shape)
    today = TODAY.get((shape, noise), {})
    table = Table(
        title=f"held-out parts at {shape[1]}x{shape[0]}, {100 * noise:g} % noise: part RMS / "
        "top / centre-row max, % (target: < 1 % part and top, no streak: row max < 2 %)"
    )
    for col in ("part", "today polar", "today eikonal", "new (auto)", "chosen", "outline IoU",
                "new s", "target"):  # fmt: skip
        table.add_column(col, justify="right")
    for i, (name, part) in enumerate(PARTS_HELD.items()):
        img, truth = render(part, shape, noise, 10 + i)
        t0 = time.perf_counter()
        rec = reconstruct_ring(img, calibration=cal, pixel_size_mm=px, footprint=truth.mask)
        dt = time.perf_counter() - t0
        auto = reconstruct_ring(img, calibration=cal, pixel_size_mm=px)
        iou = (auto.footprint & truth.mask).sum() / max((auto.footprint | truth.mask).sum(), 1)
        e = errors(rec.height_mm, truth)
        t = today.get(name, {})
        ok = e[0] < 1.0 and abs(e[1]) < 1.0 and e[2] < 2.0
        table.add_row(
            name, _f(t["polar"]) if t else "—", _f(t["eikonal"]) if t else "—", _f(e),
            rec.integration, f"{iou:.3f}", f"{dt:.1f}", verdict(ok),
        )  # fmt: skip
    console.print(table)


def plane_and_outline_table(shape: tuple[int, int], noise: float, cal: Any) -> None:
    px = px_of(shape)
    img, _ = render(PLANE, shape, noise, 99)
    full = np.ones(shape, bool)
    given = reconstruct_ring(img, calibration=cal, pixel_size_mm=px, footprint=full)
    auto = reconstruct_ring(img, calibration=cal, pixel_size_mm=px)
    today = TODAY.get((shape, noise), {}).get("plane")
    table = Table(title=f"a plane at 1.5 mm covering the field, {shape[1]}x{shape[0]}")
    for col in ("footprint", "valid tilt, today", "valid tilt, new", "median |tilt|°",
                "height (true 1.5 mm)", "target"):  # fmt: skip
        table.add_column(col, justify="right")
    for label, rec in (("the field", given), ("auto", auto)):
        tilt = np.abs(rec.tilt[np.isfinite(rec.tilt)])
        table.add_row(
            label, f"{today:.1%}" if today is not None and label == "the field" else "—",
            f"{rec.valid.mean():.1%}", f"{np.degrees(np.median(tilt)):.2f}",
            f"{np.nanmedian(rec.height_mm):.3f}", verdict(rec.valid.mean() > 0.95),
        )  # fmt: skip
    console.print(table)
    console.print(
        "  (footprint 'the field': no base in view, the level comes from the colour; 'auto': "
        "the plane reads as the base, its gains re-fitted, height 0 by definition)"
    )
    rows = []
    for i, (name, part) in enumerate(PARTS_HELD.items()):
        pimg, _ = render(part, shape, noise, 10 + i)
        rec = reconstruct_ring(pimg, calibration=cal, pixel_size_mm=px)
        rows.append((name, rec.outline_s))
    worst = max(t for _, t in rows)
    console.print(
        f"automatic outline (part_outline) at {shape[1]}x{shape[0]}: "
        + ", ".join(f"{n} {t:.2f} s" for n, t in rows)
        + f"; worst {worst:.2f} s (target < 1 s at 1024x768; today 3.4–4.2 s) "
        + verdict(worst < 1.0)
    )


def miscalibration_table(shape: tuple[int, int], noise: float, cal: Any) -> None:
    px = px_of(shape)
    g = np.asarray(cal.rig.gains)
    scenarios = {
        "calibrated": cal,
        "gains 3 % off (+3, −3, +3)": replace(
            cal, rig=cal.rig.with_gains(tuple(g * np.array([1.03, 0.97, 1.03])))
        ),
        "red +5 %": replace(cal, rig=cal.rig.with_gains(tuple(g * np.array([1.05, 1.0, 1.0])))),
        "crosstalk not corrected": replace(
            cal, rig=replace(cal.rig, crosstalk=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)))
        ),
    }
    table = Table(
        title=f"mis-calibration at {shape[1]}x{shape[0]}: part RMS / top %, before (the wrong "
        "calibration as is) and after (gains re-fitted on the base plane in the capture)"
    )
    for col in ("scenario", "part", "today", "new, gains as calibrated", "new (default)"):
        table.add_column(col, justify="right")
    for name in ("cap", "trunc-pyramid", "slot45"):
        i = list(PARTS_HELD).index(name)
        img, truth = render(PARTS_HELD[name], shape, noise, 10 + i)
        for label, c in scenarios.items():
            kw = dict(calibration=c, pixel_size_mm=px, footprint=truth.mask)
            old_kw = dict(integration="eikonal", sense="concave") if name == "slot45" else {}
            if name == "trunc-pyramid":
                old_kw = dict(integration="polar")
            old = reconstruct_ring(img, refit_gains=False, **old_kw, **kw)
            fixed = reconstruct_ring(img, refit_gains=False, **kw)
            new = reconstruct_ring(img, **kw)
            eo, ef, en = (errors(r.height_mm, truth) for r in (old, fixed, new))
            table.add_row(
                label, name, f"{eo[0]:.2f} / {eo[1]:+.2f}", f"{ef[0]:.2f} / {ef[1]:+.2f}",
                f"{en[0]:.2f} / {en[1]:+.2f}",
            )  # fmt: skip
    console.print(table)
    console.print(
        "  ('today' = the old height step and no re-fit: polar for the pyramid, eikonal for the "
        "slot; its sign handling is the new one, so it is today's method on the new code)"
    )


def calibration_table(shape: tuple[int, int], noise: float) -> None:
    px = px_of(shape)
    plate, _ = render(PARTS["plate"], shape, noise, 101)
    ball, _ = render(BALL, shape, noise, 102)
    table = Table(title=f"calibration's own residual at {shape[1]}x{shape[0]}, {noise:.1%} noise")
    for col in ("targets as stated", "residual %", "noise %", "unexplained %", "ok"):
        table.add_column(col, justify="right")
    cases = {
        "correct": dict(sphere=BALL, plate_height_mm=2.0),
        "sphere 1 mm lower than stated": dict(sphere=SphereCap(8.0, 5.0), plate_height_mm=2.0),
        "plate 1 mm higher than stated": dict(sphere=BALL, plate_height_mm=1.0),
    }
    for label, kw in cases.items():
        c = calibrate_ring(plate, ball, nominal=ColorRingRig(), pixel_size_mm=px, **kw)
        table.add_row(
            label, f"{100 * c.residual_rms:.3f}", f"{100 * c.noise_rms:.3f}",
            f"{100 * c.excess_rms:.3f}", "yes" if c.ok else "[yellow]warning[/]",
        )  # fmt: skip
    console.print(table)


def run(quick: bool) -> None:
    shape = (240, 320) if quick else (768, 1024)
    t0 = time.perf_counter()
    cal = calibrate(shape, 0.005)
    console.print(
        f"held-out rig (true R 18.5/37/47.5, z 63/32.5/17 mm, gains 0.78/0.66/0.72, 3-CCD "
        f"crosstalk): calibrated R {np.round(cal.rig.ring_radius_mm, 2).tolist()}, z "
        f"{np.round(cal.rig.ring_height_mm, 2).tolist()}, gains "
        f"{np.round(cal.rig.gains, 4).tolist()}, crosstalk max |error| "
        f"{np.abs(np.subtract(cal.rig.crosstalk, CCD3)).max():.4f}, residual "
        f"{100 * cal.residual_rms:.3f} % (noise {100 * cal.noise_rms:.3f} %)"
    )
    parts_table(shape, 0.005, cal)
    if quick:
        parts_table(shape, 0.01, calibrate(shape, 0.01))
    plane_and_outline_table(shape, 0.005, cal)
    miscalibration_table(shape, 0.005, cal)
    calibration_table((90, 120), 0.005)
    console.print(f"held-out total {time.perf_counter() - t0:.0f} s")
