"""Colour ring light (seed 000): accuracy per sample and speed vs number of parts.

Run from the worktree root with ``PYTHONPATH=src``::

    python benchmarks/color_ring.py            # ~10 min on the shared 2-core machine
    python benchmarks/color_ring.py --quick    # smaller images, ~2 min

Everything is simulated with the physically based renderers
(:mod:`lumiform.sim.colorring`): 72 point LEDs per ring at radii (21, 34, 51.5) mm
and heights (58, 36.5, 14) mm, gains (0.7, 0.6, 0.75), Bayer crosstalk, a 16-bit
camera with shot and read noise (full well 10 000 e, SNR ~70 at mid scale). The
solvers never see those numbers: each resolution is calibrated from a rendered
flat plate (2 mm) and sphere cap (R 8, h 6 mm) starting from the nominal design
(20, 35, 50) / (60, 35, 15) mm (:func:`lumiform.calibrate.colorring.calibrate_ring`).
The sector mode (three coloured lights, :mod:`lumiform.colorring.sectors`) is
calibrated from the same sphere.

Errors, relative to the sample's height range (max − min of the true height):
``part`` = RMS over the part's footprint, ``section`` = RMS along the centre row
(the seed's section lines, Figs. 9–12). The ring's footprint (base contour) is
the part description's; the fast solver is also run with the footprint found
from the tilt (``auto``). The axisymmetric samples are integrated along radial
lines (polar); the SIM slot, a pocket not symmetric about the axis, by the
eikonal solve with the sense (concave) from its description.

Tables:

1. ``compare``: per-pixel vs fast solver (and sectors) on the same images at a
   size where the per-pixel solver runs in seconds; PASS if the fast error is
   at most 0.5 points above the per-pixel error and the fast solve is >= 10x
   faster (ratios measured in the same run).
2. ``seed``: the fast solver and the sector mode at the seed's 1024 x 768;
   PASS if the error is < 1 % on the part and its section.
3. ``speed``: time for N = 1, 2, 5, 10 images of the SIM-slot part at
   1024 x 768 (the seed's Fig. 16). Fast and sector runs are measured; the
   per-pixel solver's time is its measured per-pixel cost (on 20 000 pixels of
   the same image) times the pixels solved, times N (it is linear in pixels).

The machine is shared: absolute times are noisy; ratios are from the same run.
"""

from __future__ import annotations

import argparse
import time

import color_ring_heldout  # the issue-18 tables (this folder; run as a script)
import numpy as np
from rich.console import Console
from rich.table import Table

from lumiform.calibrate.colorring import calibrate_ring, calibrate_sectors
from lumiform.colorring import ColorRingRig, solve_pixel
from lumiform.colorring.reconstruct import reconstruct_ring
from lumiform.colorring.sectors import reconstruct_sectors
from lumiform.pipeline.ring import SIM_RIG
from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.colorring import (
    BAYER_CROSSTALK,
    ColorRingLight,
    render_color_ring,
    render_color_sectors,
)
from lumiform.sim.parts import SEED_SAMPLES, SphereCap

ALL_SAMPLES = tuple(SEED_SAMPLES)
SAMPLES = ALL_SAMPLES  # the selection (--samples)
#: From the part description: the SIM slot is a pocket (concave) and not symmetric
#: about the axis, so its height comes from the eikonal solve (|∇h| = tan|θ|).
#: Issue 18: none — the default (integration="auto") chooses the height step by the
#: image misfit (the rows print the choice); before it the slot needed
#: {"integration": "eikonal", "sense": "concave"}.
OPTIONS: dict[str, dict] = {}
BALL = SphereCap(8.0, 6.0)
POWERS = (0.85, 0.7, 0.9)
console = Console(width=150)


class Rig:
    """Rendered calibration targets and calibrations at one image size."""

    def __init__(self, shape: tuple[int, int]) -> None:
        self.shape = shape
        self.px = (24.0 / shape[1], 18.0 / shape[0])
        self.cam = OrthographicCamera(shape[1], shape[0], self.px, bit_depth=16)
        self.light = ColorRingLight(rig=SIM_RIG)
        plate = self.ring("plate", 101)[0]
        ball = self.ring(BALL, 102)[0]
        self.cal = calibrate_ring(
            plate, ball, nominal=ColorRingRig(), pixel_size_mm=self.px, plate_height_mm=2.0,
            sphere=BALL,
        )  # fmt: skip
        self.scal = calibrate_sectors(
            self.sectors(BALL, 103)[0], sphere=BALL, pixel_size_mm=self.px
        )

    def _kw(self, seed: int) -> dict:
        return dict(
            shape=self.shape, pixel_size_mm=self.px, crosstalk=BAYER_CROSSTALK, camera=self.cam,
            seed=seed,
        )  # fmt: skip

    def ring(self, part, seed: int):
        img, truth = render_color_ring(part, light=self.light, **self._kw(seed))
        return img / 65535.0, truth

    def sectors(self, part, seed: int):
        img, truth = render_color_sectors(part, powers=POWERS, **self._kw(seed))
        return img / 65535.0, truth


def errors(z: np.ndarray, truth) -> tuple[float, float]:
    """(part, section) relative RMS errors in %."""
    span = float(truth.height_mm.max() - truth.height_mm.min())
    m = truth.mask & np.isfinite(z)
    part = 100 * float(np.sqrt(np.mean((z - truth.height_mm)[m] ** 2))) / span
    row = z.shape[0] // 2
    mr = m[row]
    sec = 100 * float(np.sqrt(np.mean((z[row] - truth.height_mm[row])[mr] ** 2))) / span
    return part, sec


def verdict(ok: bool) -> str:
    return "[green]PASS[/]" if ok else "[red]FAIL[/]"


def compare_table(rig: Rig) -> None:
    table = Table(
        title=f"compare — per-pixel vs fast at {rig.shape[1]}x{rig.shape[0]} "
        f"({rig.px[0]:.3f} mm pixels): relative height error %, part / section"
    )
    for col in ("sample", "pixel", "fast", "sectors", "pixel s", "fast s", "speed-up", "target"):
        table.add_column(col, justify="right")
    warm, wt = rig.ring(ALL_SAMPLES[0], 9)  # compile the table kernel, build the table
    reconstruct_ring(warm, calibration=rig.cal, pixel_size_mm=rig.px, footprint=wt.mask)
    for name in SAMPLES:
        i = ALL_SAMPLES.index(name)  # the same noise seeds whatever the selection
        img, truth = rig.ring(name, 10 + i)
        opt = OPTIONS.get(name, {})
        pix = reconstruct_ring(
            img, calibration=rig.cal, pixel_size_mm=rig.px, solver="pixel", footprint=truth.mask,
            **opt,
        )  # fmt: skip
        fast = reconstruct_ring(
            img, calibration=rig.cal, pixel_size_mm=rig.px, footprint=truth.mask, **opt
        )
        simg, struth = rig.sectors(name, 20 + i)
        zs = reconstruct_sectors(simg, calibration=rig.scal, pixel_size_mm=rig.px)
        ep, ef, es = (
            errors(pix.height_mm, truth),
            errors(fast.height_mm, truth),
            errors(zs, struth),
        )
        ratio = pix.solve_s / fast.solve_s
        ok = ef[0] <= ep[0] + 0.5 and ef[1] <= ep[1] + 0.5 and ratio >= 10
        table.add_row(
            name, f"{ep[0]:.2f} / {ep[1]:.2f}", f"{ef[0]:.2f} / {ef[1]:.2f}",
            f"{es[0]:.2f} / {es[1]:.2f}", f"{pix.solve_s:.2f}", f"{fast.solve_s:.3f}",
            f"{ratio:.0f}x", verdict(ok),
        )  # fmt: skip
    console.print(table)


def seed_table(rig: Rig) -> None:
    table = Table(
        title=f"seed — {rig.shape[1]}x{rig.shape[0]} ({rig.px[0]:.4f} mm pixels): relative "
        "height error %, part / section (target < 1 %)"
    )
    for col in (
        "sample",
        "fast",
        "fast, auto footprint",
        "ring target",
        "sectors",
        "sectors target",
    ):
        table.add_column(col, justify="right")
    for name in SAMPLES:
        i = ALL_SAMPLES.index(name)  # the same noise seeds whatever the selection
        img, truth = rig.ring(name, 30 + i)
        opt = OPTIONS.get(name, {})
        fast = reconstruct_ring(
            img, calibration=rig.cal, pixel_size_mm=rig.px, footprint=truth.mask, **opt
        )
        auto = reconstruct_ring(img, calibration=rig.cal, pixel_size_mm=rig.px, **opt)
        simg, struth = rig.sectors(name, 40 + i)
        zs = reconstruct_sectors(simg, calibration=rig.scal, pixel_size_mm=rig.px)
        ef, ea, es = (
            errors(fast.height_mm, truth),
            errors(auto.height_mm, truth),
            errors(zs, struth),
        )
        table.add_row(
            name, f"{ef[0]:.2f} / {ef[1]:.2f}", f"{ea[0]:.2f} / {ea[1]:.2f}",
            verdict(max(ef) < 1.0), f"{es[0]:.2f} / {es[1]:.2f}", verdict(max(es) < 1.0),
        )  # fmt: skip
    console.print(table)
    cal = rig.cal
    console.print(
        "calibration (true: R 21/34/51.5, z 58/36.5/14 mm, gains 0.7/0.6/0.75): "
        f"R {np.round(cal.rig.ring_radius_mm, 2).tolist()}, z "
        f"{np.round(cal.rig.ring_height_mm, 2).tolist()}, gains "
        f"{np.round(cal.rig.gains, 4).tolist()}, incident "
        f"{np.round(cal.incident_deg, 2).tolist()}°, crosstalk max |error| "
        f"{np.abs(np.subtract(cal.rig.crosstalk, BAYER_CROSSTALK)).max():.4f}"
    )


def speed_table(rig: Rig, counts: tuple[int, ...]) -> None:
    img, truth = rig.ring("sim-slot", 50)
    simg, _ = rig.sectors("sim-slot", 51)
    fp = truth.mask
    kw = dict(
        calibration=rig.cal, pixel_size_mm=rig.px, footprint=fp, **OPTIONS.get("sim-slot", {})
    )
    reconstruct_ring(img, **kw)  # warm-up: compile, build the table
    solved = int(_dilated(fp).sum())
    sub = np.zeros(fp.shape, bool)
    idx = np.flatnonzero(_dilated(fp))
    sub.flat[idx[np.linspace(0, idx.size - 1, min(20000, idx.size)).astype(int)]] = True
    t0 = time.perf_counter()
    solve_pixel(img, rig=rig.cal.rig, pixel_size_mm=rig.px, mask=sub)
    per_px = (time.perf_counter() - t0) / int(sub.sum())
    table = Table(
        title=f"speed — N SIM-slot images at {rig.shape[1]}x{rig.shape[0]} ({solved} pixels "
        "solved per image), seconds"
    )
    for col in ("N", "pixel (extrapolated)", "fast", "sectors", "pixel / fast", "target"):
        table.add_column(col, justify="right")
    for n in counts:
        t0 = time.perf_counter()
        for _ in range(n):
            reconstruct_ring(img, **kw)
        t_fast = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(n):
            reconstruct_sectors(simg, calibration=rig.scal, pixel_size_mm=rig.px)
        t_sec = time.perf_counter() - t0
        t_pix = per_px * solved * n
        table.add_row(
            str(n), f"{t_pix:.0f}", f"{t_fast:.1f}", f"{t_sec:.1f}", f"{t_pix / t_fast:.0f}x",
            verdict(t_pix / t_fast >= 10),
        )  # fmt: skip
    console.print(table)
    console.print(
        f"per-pixel solver: {1e3 * per_px:.2f} ms per pixel (measured on {int(sub.sum())} "
        "pixels of this image); fast and sector times include the height step."
    )


def _dilated(mask: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    return ndimage.binary_dilation(mask, iterations=2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller images, N up to 2")
    parser.add_argument("--samples", nargs="*", choices=ALL_SAMPLES, help="default: all five")
    parser.add_argument("--no-speed", action="store_true", help="skip the speed table")
    parser.add_argument(
        "--held-out", action="store_true", help="only the issue-18 held-out rig and parts"
    )
    parser.add_argument("--no-held-out", action="store_true", help="skip the held-out tables")
    args = parser.parse_args()
    if args.held_out:
        color_ring_heldout.run(args.quick)
        return
    global SAMPLES
    SAMPLES = tuple(args.samples or ALL_SAMPLES)
    t0 = time.perf_counter()
    small = Rig((60, 80) if args.quick else (120, 160))
    compare_table(small)
    big = Rig((240, 320) if args.quick else (768, 1024))
    seed_table(big)
    if not args.no_speed:
        speed_table(big, (1, 2) if args.quick else (1, 2, 5, 10))
    if not args.no_held_out:
        color_ring_heldout.run(args.quick)
    console.print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
