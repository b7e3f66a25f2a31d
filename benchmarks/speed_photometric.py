"""Speed of photometric stereo at the seed camera's resolution, against the memory floor.

Run with ``.venv/bin/python benchmarks/speed_photometric.py``. The gray ``ls`` and
``robust`` solvers are compiled on their first call (numba, cached on disk); the warm-up
call of each stage keeps that out of the timing. Data: a smooth simulated
Lambertian surface (a shallow bump field, every pixel lit by every light) imaged at
1296 × 966 pixels (the Basler acA1300-30gm of seed 002) under K = 4 and K = 8 distant
lights 35° off the optical axis, float32 images with a little noise. Data generation is
outside the timing. Each stage is timed as the median over repeats; the *memory floor*
is one ``np.einsum("khw,k->hw", stack, w)`` pass over the same stack, timed in the same
run, and every stage is also printed as a multiple of it. The two ratio targets must
hold both on the table's medians and on alternating rounds (floor, ls, robust, back to
back, 15 rounds; the median of the per-round ratios), as the shared machine's speed
drifts between the table's stages. Nothing is stored.

Targets (issue 3, item 5) on the 2-core reference machine: ``ls`` solve within 3× the
floor; the whole 4-image reconstruction (``ls`` + ``dct``) under 66 ms (twice as fast as
a 30 fps camera delivers the four frames); ``robust`` within 10× of ``ls``. Issue 18:
``specular`` (K = 8 only: it needs at least six lights) within 10× of ``ls``, on the
table's medians and on alternating rounds of ``ls`` and ``specular``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
from rich.console import Console
from rich.table import Table

import lumiform as lf
from lumiform.photometric import specular

WIDTH, HEIGHT = 1296, 966
REPEATS = 21
ROBUST_REPEATS = 11
SLOW_REPEATS = 5  # the sparse Poisson solve: about a second each
ROUNDS = 15  # alternating rounds of floor, ls and robust for the ratio targets
WHOLE_TARGET_MS = 66.0
LS_FLOOR_TARGET = 3.0
ROBUST_LS_TARGET = 10.0
SPECULAR_LS_TARGET = 10.0  # issue 18, K = 8


def median_ms(fn: Callable[[], object], repeat: int = REPEATS) -> float:
    fn()  # warm-up (FFT plans, allocator)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def alternating_ms(fns: list[Callable[[], object]], rounds: int = ROUNDS) -> np.ndarray:
    """Times (ms) of `fns` called in turn, round after round: shape (rounds, len(fns)).

    The ratios of the targets are taken within each round (one call of each, back to
    back), so a slow spell of the shared machine slows both sides of a ratio alike.
    """
    for fn in fns:
        fn()  # warm-up
    times = np.empty((rounds, len(fns)))
    for r in range(rounds):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[r, i] = 1e3 * (time.perf_counter() - t0)
    return times


def lights(k: int, tilt_deg: float = 35.0) -> np.ndarray:
    az = 2.0 * np.pi * np.arange(k) / k + np.pi / 4
    t = np.radians(tilt_deg)
    return np.stack([np.sin(t) * np.cos(az), np.sin(t) * np.sin(az), np.full(k, np.cos(t))], 1)


def scene(k: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Float32 images (K, H, W) of a smooth bump field and the light directions."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    z = 20.0 * np.sin(x / 90.0) * np.cos(y / 70.0) + 1e-4 * (x - WIDTH / 2) ** 2  # px units
    gy, gx = np.gradient(z)
    n = np.stack([-gx, gy, np.ones_like(z)], -1)  # y up: ∂z/∂y = −∂z/∂row
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    dirs = lights(k)
    albedo = 0.6 + 0.2 * np.cos(x / 50.0)
    images = albedo * np.clip(np.einsum("hwj,kj->khw", n, dirs), 0.0, None)
    images += rng.normal(0.0, 0.003, images.shape)
    return np.clip(images, 0.0, None).astype(np.float32), dirs


def main() -> None:
    table = Table(title=f"lumiform photometric stereo speed, {WIDTH}×{HEIGHT} px, float32")
    table.add_column("K", justify="right")
    table.add_column("stage")
    table.add_column("median (ms)", justify="right")
    table.add_column("× floor", justify="right")
    verdicts: list[tuple[str, bool, str]] = []
    for k in (4, 8):
        stack, dirs = scene(k)
        w = np.ones(k, dtype=np.float32) / k
        floor = median_ms(lambda s=stack, w=w: np.einsum("khw,k->hw", s, w))
        normals = lf.photometric.solve(stack, dirs).normals
        rows: list[tuple[str, Callable[[], object], int]] = [
            ("memory floor (einsum pass)", lambda s=stack, w=w: np.einsum("khw,k->hw", s, w), 0),
            ("solve ls", lambda s=stack, d=dirs: lf.photometric.solve(s, d), REPEATS),
            (
                "solve robust",
                lambda s=stack, d=dirs: lf.photometric.solve(s, d, method="robust"),
                ROBUST_REPEATS,
            ),
        ]
        if k >= specular.MIN_LIGHTS:  # issue 18: "specular" within 10x of ls at K = 8
            rows.append(
                (
                    "solve specular",
                    lambda s=stack, d=dirs: lf.photometric.solve(s, d, method="specular"),
                    ROBUST_REPEATS,
                )
            )
        for m in ("fft", "dct", "poisson"):
            rows.append(
                (
                    f"integrate {m}",
                    lambda n=normals, m=m: lf.integrate.integrate_normals(n, method=m),
                    REPEATS if m != "poisson" else SLOW_REPEATS,
                )
            )
        rows.append(
            (
                "whole: solve ls + integrate dct",
                lambda s=stack, d=dirs: lf.integrate.integrate_normals(
                    lf.photometric.solve(s, d).normals, method="dct"
                ),
                REPEATS,
            )
        )
        ms: dict[str, float] = {}
        for name, fn, rep in rows:
            ms[name] = floor if rep == 0 else median_ms(fn, rep)
            table.add_row(str(k), name, f"{ms[name]:.1f}", f"{ms[name] / floor:.1f}")
        table.add_section()
        # the ratio targets: met on the table's medians and on alternating rounds
        # (the median of the per-round ratios) both
        t = alternating_ms([fn for name, fn, _ in rows[:3]])
        ratio = ms["solve ls"] / floor
        alt = float(np.median(t[:, 1] / t[:, 0]))
        verdicts.append(
            (
                f"K={k}: ls solve ≤ {LS_FLOOR_TARGET:g}× floor",
                max(ratio, alt) <= LS_FLOOR_TARGET,
                f"{ratio:.2f}× (alternating rounds: {alt:.2f}×)",
            )
        )
        rob = ms["solve robust"] / ms["solve ls"]
        alt = float(np.median(t[:, 2] / t[:, 1]))
        verdicts.append(
            (
                f"K={k}: robust ≤ {ROBUST_LS_TARGET:g}× ls",
                max(rob, alt) <= ROBUST_LS_TARGET,
                f"{rob:.1f}× (alternating rounds: {alt:.1f}×)",
            )
        )
        if "solve specular" in ms:
            t = alternating_ms(
                [fn for name, fn, _ in rows if name in ("solve ls", "solve specular")]
            )
            spec = ms["solve specular"] / ms["solve ls"]
            alt = float(np.median(t[:, 1] / t[:, 0]))
            verdicts.append(
                (
                    f"K={k}: specular ≤ {SPECULAR_LS_TARGET:g}× ls",
                    max(spec, alt) <= SPECULAR_LS_TARGET,
                    f"{spec:.1f}× (alternating rounds: {alt:.1f}×)",
                )
            )
        if k == 4:
            whole = ms["whole: solve ls + integrate dct"]
            verdicts.append(
                (
                    f"K=4: whole (ls + dct) < {WHOLE_TARGET_MS:g} ms",
                    whole < WHOLE_TARGET_MS,
                    f"{whole:.1f} ms",
                )
            )
    console = Console()
    console.print(table)
    for name, ok, value in verdicts:
        console.print(f"{'PASS' if ok else 'FAIL'}  {name}: {value}")


if __name__ == "__main__":
    main()
