"""Tests of lumiform.photometric against analytic Lambertian scenes and DiLiGenT."""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import photometric
from lumiform.errors import InputError


def ring_lights(elevation_deg: float = 50.0, n: int = 4) -> np.ndarray:
    """Unit directions of `n` lights on a cone, counter-clockwise from +x."""
    az = np.arange(n) * 2 * np.pi / n
    el = np.deg2rad(elevation_deg)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full(n, np.sin(el))], 1)


def lambert(normals: np.ndarray, albedo: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Images (K, H, W) of a Lambertian surface: albedo · max(n·l, 0)."""
    return albedo[None] * np.clip(np.einsum("hwc,kc->khw", normals, lights), 0, None)


def sphere_normals(size: int = 65) -> tuple[np.ndarray, np.ndarray]:
    """Normals of a sphere filling the image (y up) and its mask."""
    c = (size - 1) / 2
    rows, cols = np.indices((size, size))
    x, y = (cols - c) / (c + 0.5), (c - rows) / (c + 0.5)
    r2 = x**2 + y**2
    mask = r2 < 0.5  # tilt <= 45°: every light above 45° elevation is in front
    n = np.stack([x, y, np.sqrt(np.clip(1 - r2, 0, None))], axis=-1)
    return np.where(mask[..., None], n, np.array([0, 0, 1.0])), mask


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))


# --- smoke and shapes -----------------------------------------------------------------


def test_smoke_flat_surface_faces_camera():
    lights = ring_lights()
    images = lambert(np.tile([0.0, 0.0, 1.0], (8, 9, 1)), np.full((8, 9), 0.5), lights)
    res = photometric.solve(images, lights)
    assert res.normals.shape == (8, 9, 3)
    assert res.albedo.shape == (8, 9) and res.residual.shape == (8, 9)
    np.testing.assert_allclose(res.normals, np.broadcast_to([0, 0, 1.0], (8, 9, 3)), atol=1e-12)
    np.testing.assert_allclose(res.albedo, 0.5, atol=1e-12)
    assert res.valid.all() and res.method == "ls"


def test_result_is_frozen_and_read_only():
    lights = ring_lights()
    res = photometric.solve(lambert(*sphere_normals(9), lights) + 0.1, lights)
    with pytest.raises(ValueError, match="read-only"):
        res.normals[0, 0, 0] = 1.0
    with pytest.raises(AttributeError):
        res.method = "other"  # type: ignore[misc]


# --- values against truth ---------------------------------------------------------------


def test_sphere_normals_exact_when_all_lights_lit():
    """Noise-free Lambertian sphere: LS is exact (Eq. 23) up to float rounding."""
    n, mask = sphere_normals()
    albedo = np.where(mask, 0.8, 0.0) + 0.2
    lights = ring_lights(60.0, 6)
    res = photometric.solve(lambert(n, albedo, lights), lights, mask=mask)
    # every light is in front of these normals (rim excluded by the mask): exact
    assert np.all(np.einsum("hwc,kc->khw", n, lights)[:, mask] > 0)
    np.testing.assert_allclose(res.normals[mask], n[mask], atol=1e-10)
    np.testing.assert_allclose(res.albedo[mask], 1.0, atol=1e-9)
    assert np.nanmax(res.residual) < 1e-9
    assert np.isnan(res.normals[~mask]).all() and not res.valid[~mask].any()


def test_sign_conventions_tilted_plane():
    """A plane facing right and up (x right, y up): n_x > 0 and n_y > 0 come back as given."""
    n_true = np.array([0.3, 0.2, np.sqrt(1 - 0.13)])
    lights = ring_lights(55.0)
    images = lambert(np.tile(n_true, (5, 5, 1)), np.ones((5, 5)), lights)
    # the light on the right (+x) makes a right-facing plane brighter than the left light
    assert images[0, 0, 0] > images[2, 0, 0]
    assert images[1, 0, 0] > images[3, 0, 0]  # light above (+y) beats the one below
    res = photometric.solve(images, lights)
    np.testing.assert_allclose(res.normals[2, 2], n_true, atol=1e-12)


def test_light_intensities_divide_out():
    n, mask = sphere_normals(33)
    lights = ring_lights(60.0, 5)
    gains = np.array([1.0, 2.0, 0.5, 1.5, 3.0])
    images = lambert(n, np.ones(mask.shape), lights) * gains[:, None, None]
    res = photometric.solve(images, lights, mask=mask, light_intensities=gains)
    np.testing.assert_allclose(res.normals[mask], n[mask], atol=1e-10)
    np.testing.assert_allclose(res.albedo[mask], 1.0, atol=1e-9)


def test_colour_shares_normal_and_keeps_channel_albedo():
    n, mask = sphere_normals(33)
    lights = ring_lights(60.0, 4)
    rgb = np.array([0.9, 0.5, 0.2])
    images = np.stack([lambert(n, np.full(mask.shape, a), lights) for a in rgb], axis=-1)
    res = photometric.solve(images, lights, mask=mask)
    assert res.albedo.shape == (33, 33, 3)
    np.testing.assert_allclose(res.normals[mask], n[mask], atol=1e-10)
    np.testing.assert_allclose(res.albedo[mask], np.broadcast_to(rgb, (mask.sum(), 3)), atol=1e-9)


def test_noise_gives_small_angular_error():
    """Gaussian noise σ = 0.5 % of full scale: the normal error stays below ~1°.

    First-order LS error: σ_n ≈ σ / (ρ · s_min(L)), about 0.005/(0.8·0.9) rad = 0.4°
    for this ring, so a mean below 1° leaves margin for the tails.
    """
    rng = np.random.default_rng(3)
    n, mask = sphere_normals()
    lights = ring_lights(50.0, 4)
    images = lambert(n, np.full(mask.shape, 0.8), lights)
    images = images + rng.normal(0, 0.005, images.shape)
    res = photometric.solve(images, lights, mask=mask)
    assert angle_deg(res.normals[mask], n[mask]).mean() < 1.0
    # residual of 4 equations, 3 unknowns: RMS ≈ σ·sqrt(1/4) on average
    assert 0.001 < np.nanmean(res.residual) < 0.005


# --- dtypes -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("dtype", "out"),
    [
        (np.uint8, np.float64),
        (np.uint16, np.float64),
        (np.float32, np.float32),
        (np.float64, np.float64),
    ],
)
def test_dtypes(dtype, out):
    n, mask = sphere_normals(17)
    lights = ring_lights(60.0)
    images = (lambert(n, np.full(mask.shape, 200.0), lights)).astype(dtype)
    res = photometric.solve(images, lights, mask=mask)
    assert res.normals.dtype == out and res.albedo.dtype == out
    # integer quantisation of ~200 levels: error of a few tenths of a degree at most
    assert angle_deg(res.normals[mask], n[mask]).max() < 1.0


def test_input_not_modified():
    lights = ring_lights()
    images = lambert(*sphere_normals(9), lights) + 0.1
    before = images.copy()
    photometric.solve(images, lights, light_intensities=np.ones(4))
    np.testing.assert_array_equal(images, before)


# --- invalid input ---------------------------------------------------------------------------


def test_fewer_than_three_images():
    with pytest.raises(InputError, match=r"K >= 3; got \(2, 4, 4\)"):
        photometric.solve(np.ones((2, 4, 4)), ring_lights(n=2))


def test_light_count_mismatch():
    with pytest.raises(InputError, match=r"`light_dirs` must have shape \(4, 3\); got \(3, 3\)"):
        photometric.solve(np.ones((4, 4, 4)), ring_lights(n=3))


def test_light_not_unit():
    lights = ring_lights() * 2
    with pytest.raises(InputError, match="unit vectors; row 0 has length 2"):
        photometric.solve(np.ones((4, 4, 4)), lights)


def test_coplanar_lights():
    """Lights on the horizon (all z = 0) are coplanar: n_z is not determined."""
    lights = ring_lights(0.0)
    with pytest.raises(InputError, match="coplanar"):
        photometric.solve(np.ones((4, 4, 4)), lights)


def test_nan_in_images():
    images = np.ones((4, 4, 4))
    images[2, 1, 3] = np.nan
    with pytest.raises(InputError, match=r"`images` holds 1 NaN.*\(2, 1, 3\)"):
        photometric.solve(images, ring_lights())


def test_dark_image_named():
    images = np.ones((4, 4, 4))
    images[3] = 0
    with pytest.raises(InputError, match=r"`images\[3\]` is dark everywhere"):
        photometric.solve(images, ring_lights())


def test_empty_mask():
    with pytest.raises(InputError, match="selects no pixels"):
        photometric.solve(np.ones((4, 4, 4)), ring_lights(), mask=np.zeros((4, 4), bool))


def test_mask_shape():
    with pytest.raises(InputError, match=r"must have shape \(4, 4\).*got \(3, 4\)"):
        photometric.solve(np.ones((4, 4, 4)), ring_lights(), mask=np.ones((3, 4), bool))


def test_unknown_method_lists_valid():
    with pytest.raises(
        InputError, match="one of 'ls', 'robust', 'specular', 'trimmed'; got 'magic'"
    ):
        photometric.solve(np.ones((4, 4, 4)), ring_lights(), method="magic")


def test_bad_light_intensities():
    with pytest.raises(InputError, match="finite and > 0"):
        photometric.solve(np.ones((4, 4, 4)), ring_lights(), light_intensities=[1, 1, 0, 1])
    with pytest.raises(InputError, match=r"shape \(4,\)"):
        photometric.solve(np.ones((4, 4, 4)), ring_lights(), light_intensities=np.ones((4, 3)))


# --- edge values -------------------------------------------------------------------------------


def test_black_pixel_is_invalid_not_filled():
    """A pixel dark under every light has no normal: it is marked invalid, NaN, not (0,0,1)."""
    lights = ring_lights()
    images = lambert(np.tile([0.0, 0.0, 1.0], (4, 4, 1)), np.ones((4, 4)), lights)
    images[:, 1, 2] = 0.0
    res = photometric.solve(images, lights)
    assert not res.valid[1, 2] and np.isnan(res.normals[1, 2]).all()
    assert np.isnan(res.albedo[1, 2]) and res.valid.sum() == 15


def test_shadowed_light_biases_least_squares():
    """Attached shadow (one light clipped at 0) makes plain LS wrong: documented limit of "ls"."""
    n_true = np.array([0.7, 0.0, np.sqrt(1 - 0.49)])  # steep face: the left light is behind it
    lights = ring_lights(40.0)
    assert lights[2] @ n_true < 0
    normals = np.tile([0.0, 0.0, 1.0], (3, 3, 1))
    normals[1, 1] = n_true  # one steep pixel on a flat, fully lit surface
    res = photometric.solve(lambert(normals, np.ones((3, 3)), lights), lights)
    assert angle_deg(res.normals[1, 1], n_true) > 2.0  # 3.3° here
    assert res.residual[1, 1] > 0.01  # and the residual says so
    assert res.residual[0, 0] < 1e-12


# --- real data ------------------------------------------------------------------------------


@pytest.mark.realdata
@pytest.mark.slow
def test_diligent_ball_least_squares_mae(shared_data):
    """DiLiGenT "ball": the benchmark's least-squares MAE is 4.10° (Shi et al. 2016/2019).

    Protocol of ../shared/data/README.md: divide each channel by the light intensity,
    gray = 0.2989 R + 0.5870 G + 0.1140 B, LS over all 96 lights, MAE over the mask;
    it reproduces 4.10° within 0.1°.
    """
    import cv2
    from scipy.io import loadmat

    folder = shared_data("ps/diligent_ball")
    names = (folder / "filenames.txt").read_text().split()
    dirs = np.loadtxt(folder / "light_directions.txt")
    gains = np.loadtxt(folder / "light_intensities.txt")
    mask = cv2.imread(str(folder / "mask.png"), cv2.IMREAD_GRAYSCALE) > 0
    gray = np.empty((len(names), *mask.shape))
    for k, name in enumerate(names):
        bgr = cv2.imread(str(folder / name), cv2.IMREAD_UNCHANGED).astype(np.float64)
        rgb = bgr[..., ::-1] / gains[k]
        gray[k] = rgb @ np.array([0.2989, 0.5870, 0.1140])
    truth = loadmat(folder / "Normal_gt.mat")["Normal_gt"]
    res = photometric.solve(gray, dirs / np.linalg.norm(dirs, axis=1, keepdims=True), mask=mask)
    mae = angle_deg(res.normals[mask], truth[mask]).mean()
    assert abs(mae - 4.10) < 0.1, mae


# --- robust methods: smoke and shapes ------------------------------------------------------------

ROBUST = ("robust", "trimmed")


def fibonacci_lights(n: int, min_elevation_deg: float = 20.0) -> np.ndarray:
    """`n` unit directions spread evenly over the cap above `min_elevation_deg`."""
    zmin = np.sin(np.deg2rad(min_elevation_deg))
    z = zmin + (1 - zmin) * (np.arange(n) + 0.5) / n
    az = np.arange(n) * np.pi * (3 - np.sqrt(5))
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(az), r * np.sin(az), z], axis=1)


def steep_sphere(size: int = 41, max_tilt_deg: float = 70.0) -> tuple[np.ndarray, np.ndarray]:
    """Sphere normals up to `max_tilt_deg` from the view axis (low lights fall behind them)."""
    c = (size - 1) / 2
    rows, cols = np.indices((size, size))
    x, y = (cols - c) / (c + 0.5), (c - rows) / (c + 0.5)
    r2 = x**2 + y**2
    mask = r2 < np.sin(np.deg2rad(max_tilt_deg)) ** 2
    n = np.stack([x, y, np.sqrt(np.clip(1 - r2, 0, None))], axis=-1)
    return np.where(mask[..., None], n, np.array([0, 0, 1.0])), mask


@pytest.mark.parametrize("method", ROBUST)
def test_robust_smoke_flat_surface(method):
    lights = ring_lights()
    images = lambert(np.tile([0.0, 0.0, 1.0], (8, 9, 1)), np.full((8, 9), 0.5), lights)
    res = photometric.solve(images, lights, method=method)
    assert res.normals.shape == (8, 9, 3) and res.albedo.shape == (8, 9)
    assert res.residual.shape == (8, 9) and res.valid.all() and res.method == method
    np.testing.assert_allclose(res.normals, np.broadcast_to([0, 0, 1.0], (8, 9, 3)), atol=1e-12)
    np.testing.assert_allclose(res.albedo, 0.5, atol=1e-12)


@pytest.mark.parametrize("method", ROBUST)
def test_robust_colour_shapes_and_channel_albedo(method):
    n, mask = sphere_normals(21)
    lights = fibonacci_lights(12, 40.0)
    rgb = np.array([0.9, 0.5, 0.2])
    images = np.stack([lambert(n, np.full(mask.shape, a), lights) for a in rgb], axis=-1)
    res = photometric.solve(images, lights, mask=mask, method=method)
    assert res.albedo.shape == (21, 21, 3)
    np.testing.assert_allclose(res.normals[mask], n[mask], atol=1e-9)
    np.testing.assert_allclose(res.albedo[mask], np.broadcast_to(rgb, (mask.sum(), 3)), atol=1e-9)


# --- robust methods: values against truth ------------------------------------------------------


def test_robust_exact_with_attached_shadows_where_ls_is_biased():
    """Sphere up to 70° tilt under 40 lights down to 15° elevation: many lights are behind
    the steep normals (I = 0, attached shadow). Dropping them leaves an exact Lambertian
    system, so "robust" recovers the analytic normals to rounding; LS is biased."""
    n, mask = steep_sphere()
    lights = fibonacci_lights(40, 15.0)
    shade = np.einsum("hwc,kc->khw", n, lights)[:, mask]
    assert (shade <= 0).any(axis=0).mean() > 0.3  # a third of the pixels have shadows
    images = lambert(n, np.full(mask.shape, 0.8), lights)
    ls = photometric.solve(images, lights, mask=mask)
    rob = photometric.solve(images, lights, mask=mask, method="robust")
    assert angle_deg(ls.normals[mask], n[mask]).max() > 5.0
    np.testing.assert_allclose(rob.normals[mask], n[mask], atol=1e-9)
    np.testing.assert_allclose(rob.albedo[mask], 0.8, atol=1e-9)
    assert rob.valid[mask].all() and np.nanmax(rob.residual) < 1e-9


def test_robust_rejects_specular_spikes_where_ls_fails():
    """Sphere under 48 lights plus a Blinn–Phong highlight (exponent 200, peak 5× the
    albedo) and 0.2 % noise: each pixel has a few measurements far above the Lambertian
    value. Tolerance: the noise alone gives a mean error ~0.1° (σ/ρ·1/√(K/3) rad), so
    "robust" must stay under 0.5° mean; near the centre several highlight tails overlap
    and a few pixels keep a moderate tail below the rejection cutoff (measured: 99th
    percentile 1.0°, max 2.05°), so the tail bound is 1.5° (99 %) and 3° (max).
    LS exceeds 3° mean."""
    rng = np.random.default_rng(7)
    n, mask = sphere_normals(41)
    lights = fibonacci_lights(48, 30.0)
    half = lights + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    lobe = np.clip(np.einsum("hwc,kc->khw", n, half), 0, None) ** 200
    images = lambert(n, np.full(mask.shape, 0.6), lights) + 3.0 * lobe
    images += rng.normal(0, 0.0012, images.shape)
    assert (3.0 * lobe[:, mask] > 0.1).any(axis=0).mean() > 0.5  # most pixels see a spike
    ls = photometric.solve(images, lights, mask=mask)
    rob = photometric.solve(images, lights, mask=mask, method="robust")
    trim = photometric.solve(images, lights, mask=mask, method="trimmed")
    assert angle_deg(ls.normals[mask], n[mask]).mean() > 3.0
    err = angle_deg(rob.normals[mask], n[mask])
    assert err.mean() < 0.5 and np.percentile(err, 99) < 1.5 and err.max() < 3.0
    assert angle_deg(trim.normals[mask], n[mask]).mean() < 1.0
    # the residual is over inliers: close to the noise level, far below LS's
    assert np.nanmedian(rob.residual[mask]) < 0.003 < np.nanmedian(ls.residual[mask])


def test_ring_k4_cast_shadow_exact_from_other_three():
    """4-segment ring, flat part with a cast shadow of light 1 over a band: there the
    other three lights give the exact normal; elsewhere all four are used."""
    lights = ring_lights(50.0)
    n_true = np.array([0.2, -0.1, np.sqrt(1 - 0.05)])
    normals = np.tile(n_true, (6, 8, 1))
    images = lambert(normals, np.full((6, 8), 0.7), lights)
    images[1, :, 2:5] = 0.0  # cast shadow of light 1 on columns 2..4
    ls = photometric.solve(images, lights)
    res = photometric.solve(images, lights, method="robust")
    assert angle_deg(ls.normals[0, 3], n_true) > 5.0
    assert res.valid.all()
    np.testing.assert_allclose(res.normals, np.broadcast_to(n_true, (6, 8, 3)), atol=1e-12)
    np.testing.assert_allclose(res.albedo, 0.7, atol=1e-12)
    assert np.nanmax(res.residual) < 1e-12


def test_ring_k4_noise_uses_all_four_lights_when_consistent():
    """Noisy sphere, every light lit: no light is dropped and, with K < 6, the weights
    are uniform, so the error matches LS (within 10 %; a 3-light fit or (n·l)² weights
    would amplify the noise, by ~12 % for the weights)."""
    rng = np.random.default_rng(11)
    lights = ring_lights(50.0)
    n, mask = sphere_normals(41)
    images = lambert(n, np.full(mask.shape, 0.8), lights) + rng.normal(0, 0.004, (4, 41, 41))
    ls = photometric.solve(images, lights, mask=mask)
    rob = photometric.solve(images, lights, mask=mask, method="robust")
    e_ls = angle_deg(ls.normals[mask], n[mask]).mean()
    e_rob = angle_deg(rob.normals[mask], n[mask]).mean()
    assert e_rob < 1.1 * e_ls, (e_rob, e_ls)


def test_ring_k4_attached_shadow_steep_facet():
    """The LS limit of `test_shadowed_light_biases_least_squares`: "robust" is exact."""
    n_true = np.array([0.7, 0.0, np.sqrt(1 - 0.49)])
    lights = ring_lights(40.0)
    normals = np.tile([0.0, 0.0, 1.0], (3, 3, 1))
    normals[1, 1] = n_true
    res = photometric.solve(lambert(normals, np.ones((3, 3)), lights), lights, method="robust")
    np.testing.assert_allclose(res.normals[1, 1], n_true, atol=1e-12)
    assert res.valid.all() and np.nanmax(res.residual) < 1e-12


# --- robust methods: dtypes and inputs ---------------------------------------------------------


@pytest.mark.parametrize("method", ROBUST)
@pytest.mark.parametrize(
    ("dtype", "out"),
    [
        (np.uint8, np.float64),
        (np.uint16, np.float64),
        (np.float32, np.float32),
        (np.float64, np.float64),
    ],
)
def test_robust_dtypes(method, dtype, out):
    n, mask = sphere_normals(17)
    lights = fibonacci_lights(8, 45.0)
    images = lambert(n, np.full(mask.shape, 200.0), lights).astype(dtype)
    res = photometric.solve(images, lights, mask=mask, method=method)
    assert res.normals.dtype == out and res.albedo.dtype == out and res.residual.dtype == out
    assert angle_deg(res.normals[mask], n[mask]).max() < 1.0  # quantisation of ~200 levels


@pytest.mark.parametrize("method", ROBUST)
def test_robust_input_not_modified(method):
    lights = fibonacci_lights(8, 45.0)
    images = lambert(*sphere_normals(9), lights) + 0.1
    images[2, 3, 3] = 0.0
    before = images.copy()
    gains = np.linspace(1, 2, 8)
    gains_before = gains.copy()
    photometric.solve(images, lights, light_intensities=gains, method=method)
    np.testing.assert_array_equal(images, before)
    np.testing.assert_array_equal(gains, gains_before)


# --- robust methods: edge values ---------------------------------------------------------------


@pytest.mark.parametrize("method", ROBUST)
def test_fewer_than_three_usable_lights_is_invalid(method):
    """K = 4 with two lights dark at a pixel: 2 usable lights → invalid, NaN, not filled."""
    lights = ring_lights(50.0)
    images = lambert(np.tile([0.0, 0.0, 1.0], (4, 5, 1)), np.ones((4, 5)), lights)
    images[0:2, 1, 2] = 0.0  # two lights shadowed at one pixel
    images[:, 3, 4] = 0.0  # dark under every light
    res = photometric.solve(images, lights, method=method)
    for r, c in ((1, 2), (3, 4)):
        assert not res.valid[r, c]
        assert np.isnan(res.normals[r, c]).all() and np.isnan(res.albedo[r, c])
        assert np.isnan(res.residual[r, c])
    assert res.valid.sum() == 18
    np.testing.assert_allclose(res.normals[res.valid], np.tile([0, 0, 1.0], (18, 1)), atol=1e-12)


def test_robust_three_usable_lights_suffice():
    """K = 5, two dark at a pixel: the remaining three (non-coplanar) give the exact normal."""
    lights = fibonacci_lights(5, 40.0)
    n_true = np.array([0.1, 0.2, np.sqrt(0.95)])
    images = lambert(np.tile(n_true, (3, 3, 1)), np.ones((3, 3)), lights)
    images[[0, 3], 1, 1] = 0.0
    res = photometric.solve(images, lights, method="robust")
    assert res.valid.all()
    np.testing.assert_allclose(res.normals[1, 1], n_true, atol=1e-12)


def test_robust_usable_lights_coplanar_is_invalid():
    """Only three lights usable and they lie in one plane through the point: invalid."""
    lights = np.array([[1.0, 0, 1], [-1.0, 0, 1], [0, 0, 1.0], [0, 1.0, 1], [0, -1.0, 1]])
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)
    images = lambert(np.tile([0.0, 0.0, 1.0], (3, 3, 1)), np.ones((3, 3)), lights)
    images[3:, 1, 1] = 0.0  # only the three lights in the x-z plane remain at (1, 1)
    res = photometric.solve(images, lights, method="robust")
    assert not res.valid[1, 1] and np.isnan(res.normals[1, 1]).all()
    assert res.valid.sum() == 8


def test_robust_large_k_memory_blocks():
    """More pixels than one processing block: blocks give the same result as one block."""
    lights = fibonacci_lights(6, 40.0)
    n, mask = steep_sphere(260, 60.0)
    images = lambert(n, np.full(mask.shape, 0.5), lights)
    assert mask.sum() > photometric.solvers._BLOCK
    res = photometric.solve(images, lights, mask=mask, method="robust")
    np.testing.assert_allclose(res.normals[res.valid], n[res.valid], atol=1e-9)
    assert res.valid.sum() > 0.95 * mask.sum()


# --- robust methods: real data -----------------------------------------------------------------


@pytest.mark.realdata
@pytest.mark.slow
def test_diligent_ball_robust_mae(shared_data):
    """DiLiGenT "ball", the benchmark protocol (see the LS test): "robust" reaches 2.0° or
    better (measured 1.81°; best non-learning method published by 2018: 1.74°), and
    "trimmed" stays below LS. Regression bound for "trimmed" (2.07° measured): 2.3°."""
    from lumiform.io.diligent import read_diligent

    obj = read_diligent(shared_data("ps/diligent_ball"))
    gray = obj.gray()
    truth = obj.normals_gt[obj.mask]
    maes = {}
    for method in ("ls", "robust", "trimmed"):
        res = photometric.solve(gray, obj.light_directions, mask=obj.mask, method=method)
        assert res.valid[obj.mask].all()
        maes[method] = angle_deg(res.normals[obj.mask], truth).mean()
    assert abs(maes["ls"] - 4.10) < 0.2, maes
    assert maes["robust"] <= 2.0, maes
    assert maes["trimmed"] < 2.3, maes
