"""Tests of photometric.solve(method="specular") against rendered shiny scenes and DiLiGenT."""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import photometric
from lumiform.errors import InputError
from lumiform.photometric import solvers, specular
from lumiform.sim import specular as shiny


def sphere(size: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Normals of a sphere (y up) tilted at most 40° and its mask."""
    c = (size - 1) / 2
    rows, cols = np.indices((size, size))
    x, y = (cols - c) / (c + 0.5), (c - rows) / (c + 0.5)
    r2 = x**2 + y**2
    mask = r2 < np.sin(np.radians(40.0)) ** 2
    n = np.stack([x, y, np.sqrt(np.clip(1 - r2, 0, None))], axis=-1)
    return np.where(mask[..., None], n, np.array([0, 0, 1.0])), mask


def lambert(normals: np.ndarray, albedo: float, lights: np.ndarray) -> np.ndarray:
    return albedo * np.clip(np.einsum("hwc,kc->khw", normals, lights), 0, None)


def mean_error(normals: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> float:
    return float(shiny.angular_error_deg(normals, truth, mask).mean())


# --- smoke, shapes, dtypes --------------------------------------------------------------------


@pytest.mark.parametrize(("dtype", "out"), [(np.float32, np.float32), (np.float64, np.float64)])
def test_specular_smoke_and_dtypes(dtype, out):
    """A noise-free Lambertian sphere: exact (to float32 rounding for float32 input)."""
    n, mask = sphere()
    lights = shiny.ring_light_dirs(8)
    images = (lambert(n, 0.7, lights) + 0.05).astype(dtype)  # + 0.05: the base is lit too
    res = photometric.solve(images, lights, mask=mask, method="specular")
    assert res.method == "specular"
    assert res.normals.dtype == out and res.albedo.dtype == out and res.residual.dtype == out
    assert res.normals.shape == (48, 48, 3) and res.valid[mask].all()
    assert not res.valid[~mask].any() and np.isnan(res.normals[~mask]).all()
    # the sphere's values are 0.7 n·l + 0.05: not Lambertian by 0.05, a constant offset the
    # fit absorbs as a small error; without it (below) the fit is exact
    exact = photometric.solve(lambert(n, 0.7, lights).astype(dtype), lights, mask=mask,
                              method="specular")  # fmt: skip
    # degrees: a float32 unit vector is unit to ~6e-8, and arccos(1 - 6e-8) is 0.02°
    # (least squares in float32 gives the same 0.021°)
    tol = 0.05 if dtype == np.float32 else 1e-5
    assert np.nanmax(shiny.angular_error_deg(exact.normals, n, mask)) < tol
    np.testing.assert_allclose(exact.albedo[mask], 0.7, rtol=1e-5)
    np.testing.assert_array_less(exact.residual[mask], 1e-5)


def test_specular_input_not_modified_and_mask_respected():
    scene = shiny.render_specular_scene("sphere", 8, "blinn-phong", 80.0, 1.0, shape=(40, 40))
    before = scene.images.copy()
    mask = np.zeros((40, 40), bool)
    mask[10:30, 12:28] = True
    res = photometric.solve(scene.images, scene.light_dirs, mask=mask, method="specular")
    np.testing.assert_array_equal(scene.images, before)
    assert res.valid[mask].all() and not res.valid[~mask].any()


# --- against truth: highlights ----------------------------------------------------------------


@pytest.mark.parametrize(
    "config",
    [
        ("sphere", 8, "blinn-phong", 80.0, 1.0),
        ("waves", 8, "cook-torrance", 0.2, 1.0),
        ("sphere", 12, "cook-torrance", 0.15, 1.0),
    ],
)
def test_highlights_within_twice_the_oracle(config):
    """Two or three lights of most pixels carry a highlight; the oracle drops exactly those.

    Target of issue 18: "specular" within 2x the oracle's mean angular error (on these
    96 x 96 renders it is 1.1-1.6x: measured 0.27 / 0.24, 0.50 / 0.33, 0.21 / 0.18 deg),
    where "robust" is 2-20x. The bound 2x is the target.
    """
    scene = shiny.render_specular_scene(*config, shape=(96, 96), seed=3)
    mask = scene.mask
    assert (scene.n_contaminated[mask] >= 2).mean() > 0.3  # the case this is about
    oracle = mean_error(shiny.oracle_normals(scene), scene.normals, mask)
    res = photometric.solve(scene.images, scene.light_dirs, mask=mask, method="specular")
    robust = photometric.solve(scene.images, scene.light_dirs, mask=mask, method="robust")
    err = mean_error(res.normals, scene.normals, mask)
    assert res.valid[mask].all()
    assert err <= 2.0 * oracle, (err, oracle)
    assert err < mean_error(robust.normals, scene.normals, mask)


def test_highlight_on_three_of_eight_lights_rejected_exactly():
    """Noise-free: a tilted plane whose three most specular lights carry a large additive
    highlight (the other five are exact Lambert) is solved exactly from the five."""
    lights = shiny.ring_light_dirs(8)
    n = np.array([0.25, 0.1, 1.0])
    n /= np.linalg.norm(n)
    normals = np.broadcast_to(n, (12, 12, 3))
    images = lambert(normals, 0.6, lights)
    half = lights + np.array([0.0, 0.0, 1.0])
    order = np.argsort(-(half / np.linalg.norm(half, axis=1, keepdims=True)) @ n)
    images[order[:3]] += np.array([0.5, 0.3, 0.2])[:, None, None]
    res = photometric.solve(images, lights, method="specular")
    angle = shiny.angular_error_deg(res.normals, normals, res.valid)
    assert angle.size == 144 and angle.max() < 1e-6
    ls = photometric.solve(images, lights)
    assert shiny.angular_error_deg(ls.normals, normals, ls.valid).min() > 5.0


def test_attached_shadows_are_not_used():
    """Lights behind the surface (n·l < 0) are left out: exact from the five in front.

    Left half a plane tilted 44° toward +x (three of eight lights at 30° elevation behind
    it), right half flat (so that no image is dark everywhere).
    """
    lights = shiny.ring_light_dirs(8, elevation_deg=30.0)
    n = np.array([0.7, 0.0, 0.714])
    n /= np.linalg.norm(n)
    normals = np.empty((8, 16, 3))
    normals[:, :8] = n
    normals[:, 8:] = [0.0, 0.0, 1.0]
    assert (lights @ n <= 0).sum() == 3
    res = photometric.solve(lambert(normals, 0.5, lights), lights, method="specular")
    assert res.valid.all()
    assert shiny.angular_error_deg(res.normals, normals, np.ones((8, 16), bool)).max() < 1e-5


# --- the image-wide estimates ---------------------------------------------------------------


def test_diffuse_falloff_estimated_when_present_and_zero_for_lambert():
    """A Lambertian sphere whose diffuse light falls off as 1 - 0.3 (1 - n·l)^3 toward grazing
    light (12 lights, 40° elevation, so n·l spans 0.1..1): the estimate is 0.3 +- 0.1 (the
    noise estimate it minimises is flat near its minimum: measured 0.24) and
    the normals stay within 0.25° mean (measured 0.21°; solving with the true 0.3 gives
    0.24°, least squares 1.49°, the noise alone about 0.11°); the same sphere without
    falloff gives 0 exactly (the grid's first value wins)."""
    n, mask = sphere(64)
    lights = shiny.ring_light_dirs(12, elevation_deg=40.0)
    rng = np.random.default_rng(4)
    cos = np.clip(np.einsum("hwc,kc->khw", n, lights), 0, None)
    plain = 0.7 * cos + rng.normal(0, 0.002, cos.shape)
    darker = 0.7 * cos * (1 - 0.3 * (1 - cos) ** 3) + rng.normal(0, 0.002, cos.shape)
    K = len(lights)
    for images, expected in ((plain, 0.0), (darker, 0.3)):
        work = np.clip(images, 0, None)[:, mask]
        out = specular.solve_gray(work, lights)
        schedule = out[6]
        assert abs(schedule.falloff - expected) <= 0.1, schedule
        assert len(schedule.falloff_scales) == len(specular.FALLOFF_GRID) and K == 12
        normals = np.full((64, 64, 3), np.nan)
        normals[mask] = out[0]
        assert mean_error(normals, n, mask) < 0.25
        # noise 0.002 over albedo 0.7: 0.0029
        assert 0.002 < schedule.scale < 0.004, schedule


# --- colour ---------------------------------------------------------------------------------


def test_colour_shares_normal_and_keeps_channel_albedo():
    scene = shiny.render_specular_scene("sphere", 8, "blinn-phong", 80.0, 1.0, shape=(48, 48))
    gray = photometric.solve(scene.images, scene.light_dirs, mask=scene.mask, method="specular")
    colour = np.stack([0.5 * scene.images, 1.0 * scene.images, 2.0 * scene.images], axis=-1)
    res = photometric.solve(colour, scene.light_dirs, mask=scene.mask, method="specular")
    assert res.albedo.shape == (48, 48, 3) and res.normals.dtype == np.float32  # as the input
    m = scene.mask & res.valid
    assert angle_close(res.normals[m], gray.normals[m]) < 0.05  # float32: arccos resolves 0.02°
    np.testing.assert_allclose(res.albedo[m][:, 1] / res.albedo[m][:, 0], 2.0, rtol=1e-9)
    np.testing.assert_allclose(res.albedo[m][:, 2] / res.albedo[m][:, 1], 2.0, rtol=1e-9)


def angle_close(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1))).max())


# --- invalid input --------------------------------------------------------------------------


def test_fewer_than_six_lights_raises_naming_robust():
    lights = shiny.ring_light_dirs(4)
    images = np.ones((4, 8, 8))
    with pytest.raises(InputError, match=r'needs at least 6 lights.*got 4.*method="robust"'):
        photometric.solve(images, lights, method="specular")


def test_nan_and_dark_images_raise():
    lights = shiny.ring_light_dirs(8)
    n, _ = sphere(16)
    images = lambert(n, 0.5, lights)
    bad = images.copy()
    bad[2, 3, 4] = np.nan
    with pytest.raises(InputError, match="NaN"):
        photometric.solve(bad, lights, method="specular")
    dark = images.copy()
    dark[5] = 0.0
    with pytest.raises(InputError, match=r"`images\[5\]` is dark everywhere"):
        photometric.solve(dark, lights, method="specular")


def test_pixel_with_fewer_than_three_usable_lights_is_invalid():
    """Six of eight lights dark at one pixel: two usable, no normal (never filled)."""
    lights = shiny.ring_light_dirs(8)
    n, _ = sphere(16)
    images = lambert(n, 0.5, lights)
    images[:6, 4, 4] = 0.0
    res = photometric.solve(images, lights, method="specular")
    assert not res.valid[4, 4] and np.isnan(res.normals[4, 4]).all()
    assert res.valid.sum() == 16 * 16 - 1


def test_constants_agree_with_robust():
    """The shadow rule and trimmed start are those of "robust" (one value, two modules)."""
    assert specular.DARK_FRACTION == solvers.DARK_FRACTION
    assert (specular.TRIM_DARK, specular.TRIM_BRIGHT) == (solvers.TRIM_DARK, solvers.TRIM_BRIGHT)
    assert specular.MIN_LIGHTS_TO_TRIM == solvers.MIN_LIGHTS_TO_TRIM
    assert specular.OUTLIER_CUTOFF == solvers.OUTLIER_CUTOFF
    assert specular.MIN_CONDITION_SQ == solvers.MIN_LIGHT_CONDITION**2


# --- real data ------------------------------------------------------------------------------


@pytest.mark.realdata
@pytest.mark.slow
def test_diligent_ball_specular_mae(shared_data):
    """DiLiGenT "ball", the benchmark protocol: at most 1.74° (the issue-18 target, the best
    non-learning result published by 2018); measured 1.04°. Bound 1.2°: a regression of
    more than 0.15° fails."""
    from lumiform.io.diligent import read_diligent

    obj = read_diligent(shared_data("ps/diligent_ball"))
    res = photometric.solve(obj.gray(), obj.light_directions, mask=obj.mask, method="specular")
    assert res.valid[obj.mask].all()
    assert mean_error(res.normals, obj.normals_gt, obj.mask) <= 1.2
