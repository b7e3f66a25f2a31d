"""The compiled photometric-stereo kernels against the numpy formulations and analytic truth.

``lumiform.photometric._kernels`` replaces the numpy code of gray ``"ls"`` and ``"robust"`` for
speed (issue 3); these tests hold the kernels to the previous numpy formulation (kept
here for ``"ls"``; still in ``photometric.solvers._robust`` for ``"robust"``, the colour path) and
to analytic scenes: tilted planes, spheres, a shadowed light, a specular highlight.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import photometric
from lumiform.errors import InputError
from lumiform.photometric import _kernels as _ps_kernels


def ring(n: int, elevation_deg: float = 50.0) -> np.ndarray:
    az = np.arange(n) * 2 * np.pi / n + 0.3
    el = np.deg2rad(elevation_deg)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full(n, np.sin(el))], 1)


def sphere(size: int, max_tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    c = (size - 1) / 2
    rows, cols = np.indices((size, size))
    x, y = (cols - c) / (c + 0.5), (c - rows) / (c + 0.5)
    r2 = x**2 + y**2
    mask = r2 < np.sin(np.deg2rad(max_tilt_deg)) ** 2
    n = np.stack([x, y, np.sqrt(np.clip(1 - r2, 0, None))], axis=-1)
    return np.where(mask[..., None], n, np.array([0, 0, 1.0])), mask


def render(normals: np.ndarray, albedo: float | np.ndarray, lights: np.ndarray) -> np.ndarray:
    return albedo * np.clip(np.einsum("hwc,kc->khw", normals, lights), 0, None)


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))


def numpy_ls(images: np.ndarray, lights: np.ndarray) -> tuple[np.ndarray, ...]:
    """The numpy least squares that the kernel replaced (seed Eq. 23–25), in float64."""
    K = images.shape[0]
    intensities = images.reshape(K, -1).astype(np.float64)
    G = np.linalg.pinv(lights) @ intensities
    null = np.linalg.svd(lights)[0][:, 3:]
    rho = np.linalg.norm(G, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        normals = (G / rho).T
    residual = np.sqrt(np.sum((null.T @ intensities) ** 2, axis=0) / K)
    return normals, rho, residual, rho > 0


# --- "ls" -------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [3, 4, 8, 25])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_ls_kernel_matches_numpy_formulation(k, dtype):
    """Noisy sphere (some attached shadows at 60° tilt): same normals, albedo and residual
    as the numpy formulation. Tolerance: float64 1e-12 (summation order only); float32
    2e-6 absolute on unit normals and relative on albedo/residual (float32 rounding,
    ~1e-7 per operation, over K <= 25 terms)."""
    rng = np.random.default_rng(k)
    n, _ = sphere(37, 60.0)
    lights = ring(k, 55.0) if k > 3 else ring(3, 60.0)
    images = render(n, 0.7, lights) + rng.normal(0, 0.01, (k, 37, 37))
    images = images.astype(dtype)
    res = photometric.solve(images, lights)
    ref = numpy_ls(images, lights)
    tol = 1e-12 if dtype == np.float64 else 2e-6
    assert res.normals.dtype == dtype and res.albedo.dtype == dtype
    np.testing.assert_allclose(res.normals.reshape(-1, 3), ref[0], atol=tol)
    np.testing.assert_allclose(res.albedo.ravel(), ref[1], rtol=tol)
    np.testing.assert_allclose(res.residual.ravel(), ref[2], rtol=tol, atol=tol * 1e-2)
    assert res.valid.all()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_ls_kernel_tilted_planes_exact(dtype):
    """Four planes tilted 0–40° toward different azimuths, all lights lit, no noise: the
    analytic normals and albedo, to rounding (float64 1e-12, float32 1e-6)."""
    lights = ring(6, 60.0)
    truth = np.empty((4, 5, 3))
    for i, (tilt, az) in enumerate([(0, 0), (15, 30), (30, 200), (40, 300)]):
        t, a = np.deg2rad(tilt), np.deg2rad(az)
        truth[i] = [np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)]
    albedo = np.linspace(0.2, 0.9, 20).reshape(4, 5)
    res = photometric.solve(render(truth, albedo, lights).astype(dtype), lights)
    tol = 1e-12 if dtype == np.float64 else 1e-6
    np.testing.assert_allclose(res.normals, truth, atol=tol)
    np.testing.assert_allclose(res.albedo, albedo, rtol=tol)
    np.testing.assert_allclose(res.residual, 0, atol=tol)


def test_ls_kernel_blocks_and_masks():
    """More pixels than one kernel block, in a masked and a full solve: identical values
    where both solve (the masked path packs the pixels, the full one does not)."""
    rng = np.random.default_rng(3)
    lights = ring(5, 50.0)
    images = rng.uniform(0.1, 1.0, (5, 61, 83)).astype(np.float32)
    mask = rng.uniform(size=(61, 83)) > 0.3
    full = photometric.solve(images, lights)
    part = photometric.solve(images, lights, mask=mask)
    np.testing.assert_array_equal(part.normals[mask], full.normals[mask])
    np.testing.assert_array_equal(part.residual[mask], full.residual[mask])
    assert np.isnan(part.normals[~mask]).all() and not part.valid[~mask].any()


def test_ls_kernel_black_pixel_invalid_and_errors():
    """A black pixel is invalid (NaN everywhere), never filled; NaN and a dark image
    still raise the messages of the numpy path."""
    lights = ring(4)
    images = render(np.tile([0.0, 0.0, 1.0], (4, 4, 1)), 0.5, lights).astype(np.float32)
    images[:, 2, 3] = 0.0
    res = photometric.solve(images, lights)
    assert not res.valid[2, 3] and res.valid.sum() == 15
    assert np.isnan(res.normals[2, 3]).all() and np.isnan(res.albedo[2, 3])
    bad = images.copy()
    bad[1, 0, 2] = np.nan
    with pytest.raises(InputError, match="NaN"):
        photometric.solve(bad, lights)
    dark = images.copy()
    dark[2] = 0.0
    with pytest.raises(InputError, match=r"`images\[2\]` is dark everywhere"):
        photometric.solve(dark, lights)


# --- "robust" ---------------------------------------------------------------------------------


def specular_sphere(k: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sphere to 65° tilt (attached shadows), a Blinn–Phong highlight, 0.3 % noise."""
    rng = np.random.default_rng(seed)
    n, mask = sphere(45, 65.0)
    lights = ring(k, 45.0)
    half = lights + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    lobe = np.clip(np.einsum("hwc,kc->khw", n, half), 0, None) ** 150
    images = render(n, 0.6, lights) + 2.0 * lobe + rng.normal(0, 0.002, (k, 45, 45))
    return np.clip(images, 0, None), lights, n, mask


@pytest.mark.parametrize("k", [4, 8])
def test_robust_kernel_matches_numpy_formulation(k):
    """Gray float64 "robust" by the kernel against the numpy IRLS (``photometric.solvers._robust``)
    on the specular sphere. K = 4 (0/1 weights): the same estimator to rounding, so
    every pixel agrees to 1e-9 except where a residual is within rounding of the cutoff.
    K = 8 ((n·l)² weights): settled pixels are not refitted (SETTLED_CHANGE = 1e-4), so
    normals agree to 1e-4 (0.006°); same validity everywhere."""
    images, lights, _, mask = specular_sphere(k, seed=k)
    res = photometric.solve(images, lights, mask=mask, method="robust")
    ref = photometric.solvers._robust(images[:, mask], photometric.check_light_geometry(lights))
    assert res.normals.dtype == np.float64
    np.testing.assert_array_equal(res.valid[mask], ref[3])
    ok = ref[3]
    diff = np.abs(res.normals[mask][ok] - ref[0][ok]).max(axis=1)
    tol = 1e-9 if k == 4 else 1e-4
    assert (diff <= tol).mean() >= 0.995, np.sort(diff)[-10:]
    assert np.median(diff) <= tol
    np.testing.assert_allclose(res.albedo[mask][ok], ref[1][ok], rtol=tol * 10, atol=0)


def test_robust_kernel_rejects_highlight_k8():
    """8 lights, highlight on every light, attached shadows toward the rim: against the
    analytic normals LS has a mean error above 5° (measured 5.6°); "robust" (float32) must
    cut it below a quarter and below 1.5° (measured 1.25°, the same as "trimmed": at
    the rim only 3–4 lights are lit and a highlight there cannot be rejected)."""
    images, lights, n, mask = specular_sphere(8, seed=1)
    ls = photometric.solve(images, lights, mask=mask)
    rob = photometric.solve(images.astype(np.float32), lights, mask=mask, method="robust")
    assert rob.normals.dtype == np.float32 and rob.valid[mask].all()
    e_ls = angle_deg(ls.normals[mask], n[mask]).mean()
    e_rob = angle_deg(rob.normals[mask], n[mask]).mean()
    assert e_ls > 5.0 and e_rob < min(0.25 * e_ls, 1.5), (e_ls, e_rob)


def test_robust_kernel_shadowed_light_k4_exact():
    """4-segment ring, sphere with light 2 shadowed (cast shadow) over a band: the other
    three lights give the exact normals there (1e-9), all four elsewhere."""
    n, _ = sphere(33, 35.0)
    lights = ring(4, 55.0)
    images = render(n, 0.8, lights)
    images[2, 10:20, :] = 0.0
    res = photometric.solve(images, lights, method="robust")
    assert res.valid.all()
    np.testing.assert_allclose(res.normals, n, atol=1e-9)
    np.testing.assert_allclose(res.albedo, 0.8, atol=1e-9)


@pytest.mark.parametrize("k", [4, 8])
def test_robust_kernel_fewer_than_three_usable_is_invalid(k):
    """Pixels with only two lit lights stay invalid (NaN), never filled."""
    lights = ring(k, 50.0)
    images = render(np.tile([0.0, 0.0, 1.0], (3, 4, 1)), 0.6, lights).astype(np.float32)
    images[2:, 1, 2] = 0.0  # only lights 0 and 1 see this pixel
    res = photometric.solve(images, lights, method="robust")
    assert not res.valid[1, 2] and res.valid.sum() == 11
    assert np.isnan(res.normals[1, 2]).all() and np.isnan(res.albedo[1, 2])
    np.testing.assert_allclose(
        res.normals[res.valid], np.broadcast_to([0, 0, 1.0], (11, 3)), atol=1e-6
    )


def test_robust_kernel_ranks_stable_with_ties():
    """The pairwise rank of the robust kernel (median and trimming) is numpy's stable
    rank, also with ties (integer-valued images: 0–3 here, so most pixels have ties)."""
    rng = np.random.default_rng(7)
    for k in (5, 8, 13):
        h = rng.integers(0, 4, (k, 300)).astype(np.float32)
        rank = np.empty((k, 300), np.int32)
        _ps_kernels._ranks(h, rank)
        order = np.argsort(h, axis=0, kind="stable")
        ref = np.empty_like(order)
        np.put_along_axis(ref, order, np.arange(k)[:, None], axis=0)
        np.testing.assert_array_equal(rank, ref)


@pytest.mark.parametrize("k", [3, 4, 5, 6, 7, 8, 11, 13, 16])
def test_robust_kernel_normal_equations(k):
    """``Σ w l lᵀ`` and ``Σ w I l`` of the robust kernel (eight, four, two and one light per
    pass) against numpy, float64, to 1e-13 of each row's scale (summation order only; a
    sum that cancels to ~0, e.g. Σ w l_x l_y for a symmetric ring, has no relative
    accuracy)."""
    rng = np.random.default_rng(k)
    n = 50
    g, w = rng.uniform(0, 1, (k, n)), rng.uniform(0, 1, (k, n))
    d = ring(k, 40.0)
    outer = np.stack(
        [d[:, i] * d[:, j] for i, j in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]], 1
    )
    acc = np.empty((13, n + 5))
    _ps_kernels._normal_equations(g, w, n, d, outer, acc)
    ref = np.concatenate([outer.T @ w, d.T @ (w * g)])
    scale = np.abs(ref).max(axis=1, keepdims=True)
    assert (np.abs(acc[:9, :n] - ref) <= 1e-13 * scale).all()


@pytest.mark.parametrize("k", [3, 4, 5, 6, 7, 8, 11, 13, 16])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_robust_kernel_column_fit_is_the_block_fit(k, dtype):
    """The scalar one-pixel fit of the robust kernel's sparse refits gives the block fit's
    result to the last bit (same operations in the same order), and the same verdict
    on a singular system (two lights only: NaN, not solvable)."""
    rng = np.random.default_rng(k)
    n = 40
    d = ring(k, 40.0).astype(dtype)
    outer = np.stack(
        [d[:, i] * d[:, j] for i, j in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]], 1
    )
    g = rng.uniform(0, 1, (k, n)).astype(dtype)
    w = rng.uniform(0, 1, (k, n)).astype(dtype)
    w[2:, 0] = 0  # column 0: two lights, singular
    G_block, ok_block = np.empty((3, n), dtype), np.empty(n, bool)
    _ps_kernels._weighted_fit(g, w, n, d, outer, 1e-6, G_block, ok_block, np.empty((13, n), dtype))
    G_col, ok_col = np.full((3, n), 7.0, dtype), np.zeros(n, bool)
    cols = np.arange(n - 1, -1, -1, dtype=np.int32)  # any order
    _ps_kernels._fit_columns(g, w, cols, n, d, outer, 1e-6, G_col, ok_col)
    np.testing.assert_array_equal(ok_col, ok_block)
    assert not ok_col[0] and ok_col[1:].all()
    np.testing.assert_array_equal(G_col, G_block)  # NaN where not solvable, on both


@pytest.mark.parametrize("k", [4, 8])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_robust_kernel_non_finite_input_raises(k, value):
    """A NaN or an infinity anywhere in the stack (here the last pixel of a
    2000-pixel image: the kernel's fourth block) is an InputError naming it, not a
    quietly invalid pixel."""
    lights = ring(k, 40.0)
    images = render(np.tile([0.0, 0.0, 1.0], (40, 50, 1)), 0.5, lights).astype(np.float32)
    images[k - 1, 39, 49] = value
    with pytest.raises(InputError, match="NaN" if np.isnan(value) else "inf"):
        photometric.solve(images, lights, method="robust")
