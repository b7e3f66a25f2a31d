"""Tests of the height-map processing and measurement tools of lumiform.measure.

processing (three-point and polynomial leveling, outliers, filling, resampling, crop,
rotate), profiles (line, band, ISO 5436-1 step height, areal step height), fits
(sphere, cylinder, flatness), volume, the profile CSV writer and measure_report.

Truth is closed-form and written here: planes, bowls, sinusoids, spheres and
cylinders evaluated analytically; the parts' true height maps from
lumiform.sim.render_truth (tested against formulas in test_sim.py) with the
textbook volumes V = base·h/3 (pyramid) and V = πh²(3R − h)/3 (sphere cap). Each
tolerance says where it comes from.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.io.profiles import read_profile_csv, write_profile_csv
from lumiform.measure.fits import (
    CylinderFit,
    Flatness,
    SphereFit,
    fit_cylinder,
    fit_sphere,
    flatness,
)
from lumiform.measure.leveling import Plane, fit_plane
from lumiform.measure.processing import (
    OutlierRemoval,
    PolynomialSurface,
    crop,
    fill_invalid,
    level_polynomial,
    level_three_point,
    remove_outliers,
    resample,
    rotate,
)
from lumiform.measure.profiles import (
    ArealStepHeight,
    Profile,
    StepHeight,
    areal_step_height,
    band_profile,
    line_profile,
    step_height,
)
from lumiform.measure.summary import PARAMETER_GROUPS, measure_report
from lumiform.measure.volume import VolumeResult, volume
from lumiform.sim import render_truth
from lumiform.types import HeightMap

A, B, C = 0.01, -0.02, 1.0  # tilted plane z = 0.01 x − 0.02 y + 1 (mm)


def tilted(shape=(80, 100), px=(0.1, 0.2)):
    x, y = grid_mm(shape, px)
    return HeightMap(A * x + B * y + C, px)


def all_nan(shape=(4, 4)):
    return HeightMap(np.full(shape, np.nan), (1.0, 1.0))


# =========================================================================== leveling


class TestThreePoint:
    def test_tilted_plane_levels_to_zero(self):
        hm = tilted()
        leveled, plane = level_three_point(hm, [(-4.0, -7.0), (4.5, -6.0), (0.3, 7.5)])
        assert isinstance(plane, Plane) and plane.n_pixels == 3
        # bilinear interpolation of a plane is exact, so is the 3x3 solve: round-off only
        assert np.abs(leveled.z_mm).max() < 1e-12
        assert (plane.slope_x, plane.slope_y, plane.offset_mm) == pytest.approx(
            (A, B, C), abs=1e-12
        )
        assert leveled.meta["leveling"]["method"] == "three-point plane"

    def test_points_with_heights(self):
        leveled, plane = level_three_point(
            HeightMap(np.zeros((10, 10)), (1.0, 1.0)), [(0, 0, 1.0), (1, 0, 1.5), (0, 1, 0.0)]
        )
        assert (plane.slope_x, plane.slope_y, plane.offset_mm) == pytest.approx((0.5, -1.0, 1.0))
        x, y = grid_mm((10, 10), (1.0, 1.0))
        np.testing.assert_allclose(leveled.z_mm, -(0.5 * x - y + 1.0), atol=1e-12)

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_dtype_kept_and_input_untouched(self, dtype):
        z = tilted().z_mm.astype(dtype)
        before = z.copy()
        leveled, _ = level_three_point(HeightMap(z, (0.1, 0.2)), [(-3, -3), (3, -3), (0, 3)])
        assert leveled.z_mm.dtype == dtype
        np.testing.assert_array_equal(z, before)

    def test_collinear_points(self):
        with pytest.raises(InputError, match="lie on one line"):
            level_three_point(tilted(), [(0, 0), (1, 1), (2, 2)])

    def test_point_outside_and_on_nan(self):
        with pytest.raises(InputError, match=r"`points_mm\[1\]` = \[50.0, 0.0\] lies outside"):
            level_three_point(tilted(), [(0, 0), (50, 0), (0, 1)])
        z = tilted().z_mm.copy()
        z[40, 50] = np.nan  # pixel centre (0.05, −0.1)
        with pytest.raises(InputError, match="invalid \\(NaN\\) pixel"):
            level_three_point(HeightMap(z, (0.1, 0.2)), [(0.05, -0.1), (2, 0), (0, 3)])

    def test_bad_shape_and_empty_map(self):
        with pytest.raises(InputError, match=r"shape \(3, 2\) .* got \(2, 2\)"):
            level_three_point(tilted(), [(0, 0), (1, 0)])
        with pytest.raises(InputError, match="no valid pixels"):
            level_three_point(all_nan(), [(0, 0), (1, 0), (0, 1)])


class TestPolynomial:
    def bowl(self):
        x, y = grid_mm((60, 80), (0.1, 0.1))
        return x, y, 0.02 * (x**2 + y**2) + 0.01 * x - 0.003 * x * y + 1.0

    def test_degree_two_removes_a_bowl(self):
        x, y, z = self.bowl()
        leveled, surf = level_polynomial(HeightMap(z, (0.1, 0.1)), degree=2)
        assert isinstance(surf, PolynomialSurface) and len(surf.exponents) == 6
        # exact data in the model: least squares recovers it to round-off
        assert np.abs(leveled.z_mm).max() < 1e-10
        s = surf.scale_mm
        assert surf.scale_mm == pytest.approx(4.0)  # half of the 8 mm width
        assert surf.coefficient(2, 0) == pytest.approx(0.02 * s**2, abs=1e-10)
        assert surf.coefficient(1, 1) == pytest.approx(-0.003 * s**2, abs=1e-10)
        assert surf.coefficient(0, 0) == pytest.approx(1.0, abs=1e-10)
        assert surf.coefficient(3, 0) == 0.0
        np.testing.assert_allclose(surf.evaluate(x, y), z, atol=1e-10)

    def test_degree_one_leaves_the_bowl(self):
        _, _, z = self.bowl()
        _, surf = level_polynomial(HeightMap(z, (0.1, 0.1)), degree=1)
        assert surf.rms_mm > 0.01  # a plane cannot take out 0.02·r² over ±4 mm

    def test_region_and_nan(self):
        x, _, z = self.bowl()
        z = np.where(x > 2.0, z + 5.0, z)  # a part on the right: outside the region
        z[3, 3] = np.nan
        leveled, surf = level_polynomial(HeightMap(z, (0.1, 0.1)), degree=2, region=x < 1.0)
        assert surf.n_pixels == int((x < 1.0).sum()) - 1
        ref = (x < 1.0) & np.isfinite(z)
        np.testing.assert_allclose(leveled.z_mm[ref], 0.0, atol=1e-9)
        np.testing.assert_allclose(leveled.z_mm[x > 2.0], 5.0, atol=1e-9)
        assert np.isnan(leveled.z_mm[3, 3])

    def test_errors(self):
        _, _, z = self.bowl()
        hm = HeightMap(z, (0.1, 0.1))
        with pytest.raises(InputError, match="`degree` must be an integer from 0 to 10; got 11"):
            level_polynomial(hm, degree=11)
        region = np.zeros(z.shape, bool)
        region[0, :4] = True
        with pytest.raises(InputError, match="has 4 valid pixels; a degree-2 polynomial has 6"):
            level_polynomial(hm, degree=2, region=region)
        region[0, :] = True  # one row: x varies, y does not
        with pytest.raises(InputError, match="do not determine a degree-2 polynomial"):
            level_polynomial(hm, degree=2, region=region)


# =========================================================================== outliers


class TestOutliers:
    def noisy(self):
        rng = np.random.default_rng(7)
        z = rng.normal(0.0, 0.001, (120, 150))  # 1 µm noise on a leveled base
        spikes = [(r, c) for r in range(10, 110, 20) for c in range(10, 150, 30)]
        for k, (r, c) in enumerate(spikes):
            z[r, c] += 0.05 if k % 2 else -0.05  # ±50 µm, 50 σ
        return z, spikes

    def test_injected_spikes_are_removed_exactly(self):
        z, spikes = self.noisy()
        res = remove_outliers(HeightMap(z, (0.1, 0.1)), k=6.0)
        assert isinstance(res, OutlierRemoval)
        # 6 σ: P(|N| > 6σ) = 2e-9 per pixel, so none of the 18 000 noise pixels goes
        assert res.n_removed == len(spikes) == 25
        assert sorted(map(tuple, np.argwhere(res.removed).tolist())) == sorted(spikes)
        assert np.isnan(res.heightmap.z_mm[res.removed]).all()
        # the window holds the pixel itself, so the residual's spread is a little below σ
        assert 0.85 * 0.001 < res.sigma_mm < 1.05 * 0.001
        assert res.heightmap.meta["outliers"]["n_removed"] == 25

    def test_nan_stays_and_is_not_counted(self):
        z, spikes = self.noisy()
        z[50:60, 50:60] = np.nan
        res = remove_outliers(HeightMap(z.astype(np.float32), (0.1, 0.1)), k=6.0)
        assert res.n_removed == len(spikes)
        assert res.heightmap.z_mm.dtype == np.float32
        assert np.isnan(res.heightmap.z_mm[50:60, 50:60]).all()

    def test_clean_plane_loses_nothing(self):
        res = remove_outliers(HeightMap(np.full((30, 30), 2.0), (0.1, 0.1)))
        assert res.n_removed == 0

    def test_errors(self):
        hm = HeightMap(np.zeros((10, 10)), (0.1, 0.1))
        with pytest.raises(InputError, match="`size_px` must be an odd integer >= 3; got 4"):
            remove_outliers(hm, size_px=4)
        with pytest.raises(InputError, match="`k` must be finite and > 0"):
            remove_outliers(hm, k=0)
        with pytest.raises(InputError, match="no valid pixels"):
            remove_outliers(all_nan())


# =========================================================================== filling


class TestFill:
    @pytest.mark.parametrize("method", ["linear", "harmonic"])
    def test_hole_in_a_plane_is_exact(self, method):
        hm = tilted()
        z = hm.z_mm.copy()
        z[20:35, 40:70] = np.nan
        z[60, 10] = np.nan
        filled = fill_invalid(HeightMap(z, hm.pixel_size_mm), method=method)
        # barycentric interpolation and the discrete Laplacian are exact on a plane
        np.testing.assert_allclose(filled.z_mm, hm.z_mm, atol=1e-9)
        assert filled.meta["fill"] == {"method": method, "n_filled": 15 * 30 + 1}

    def test_cubic_and_nearest_fill_everything(self):
        x, y = grid_mm((40, 40), (0.1, 0.1))
        z = np.sin(x) + np.cos(y)
        z[10:15, 10:15] = np.nan
        for method in ("cubic", "nearest"):
            out = fill_invalid(HeightMap(z, (0.1, 0.1)), method=method).z_mm
            assert np.isfinite(out).all()
        cubic = fill_invalid(HeightMap(z, (0.1, 0.1)), method="cubic").z_mm
        truth = np.sin(x) + np.cos(y)
        # |z''| <= 1 /mm² over a 0.5 mm hole: linear filling errs up to h²/8 = 0.03 mm;
        # Clough–Tocher must do at least ten times better
        assert np.abs(cubic - truth)[10:15, 10:15].max() < 3e-3

    def test_hole_at_the_edge_takes_nearest(self):
        z = np.ones((20, 20))
        z[:, :3] = np.nan
        out = fill_invalid(HeightMap(z, (1.0, 1.0))).z_mm
        np.testing.assert_allclose(out, 1.0)

    def test_no_hole_and_errors(self):
        z = np.arange(12.0).reshape(3, 4)
        out = fill_invalid(HeightMap(z, (1.0, 1.0)))
        np.testing.assert_array_equal(out.z_mm, z)
        assert out.meta["fill"]["n_filled"] == 0
        with pytest.raises(InputError, match="no valid pixels"):
            fill_invalid(all_nan())
        with pytest.raises(InputError, match="`method` must be one of 'cubic', 'harmonic'"):
            fill_invalid(HeightMap(z, (1.0, 1.0)), method="kriging")


# =========================================================================== resample


class TestResample:
    def test_plane_at_a_new_pitch(self):
        hm = tilted((81, 101), (0.1, 0.2))
        out = resample(hm, (0.25, 0.3))
        # the new grid spans the old centres: floor(100·0.1/0.25) + 1, floor(80·0.2/0.3) + 1
        assert out.shape == (54, 41) and out.pixel_size_mm == (0.25, 0.3)
        x, y = out.coordinates_mm()
        np.testing.assert_allclose(out.z_mm, A * x + B * y + C, atol=1e-12)  # bilinear exact
        assert out.meta["resample"]["from_pixel_size_mm"] == [0.1, 0.2]

    def test_sinusoid_within_the_interpolation_bound(self):
        lam, amp, dx = 2.0, 0.001, 0.05
        x, _ = grid_mm((10, 401), (dx, dx))
        hm = HeightMap(amp * np.sin(2 * np.pi * x / lam), (dx, dx))
        out = resample(hm, 0.07)
        xo, _ = out.coordinates_mm()
        truth = amp * np.sin(2 * np.pi * xo / lam)
        # linear interpolation error ≤ Δ²/8 · max|z''| = Δ²/8 · A (2π/λ)²
        bound = dx**2 / 8 * amp * (2 * np.pi / lam) ** 2
        assert np.abs(out.z_mm - truth).max() <= bound * 1.0001

    def test_nan_only_touches_its_neighbours(self):
        z = np.zeros((11, 11))
        z[5, 5] = np.nan
        out = resample(HeightMap(z, (1.0, 1.0)), 0.5).z_mm
        assert out.shape == (21, 21)
        # new samples within one old pixel of (5, 5) draw weight from it
        assert np.isnan(out[9:12, 9:12]).all() and np.isnan(out).sum() == 9
        assert np.isfinite(out[8]).all()

    def test_nearest(self):
        z = np.arange(9.0).reshape(3, 3)
        out = resample(HeightMap(z, (1.0, 1.0)), 2.0, order=0)
        assert out.z_mm.tolist() == [[0.0, 2.0], [6.0, 8.0]]

    def test_errors(self):
        hm = tilted()
        with pytest.raises(InputError, match="`pixel_size_mm` must be finite and > 0"):
            resample(hm, 0.0)
        with pytest.raises(InputError, match="`order` must be 0 \\(nearest\\) or 1"):
            resample(hm, 0.1, order=3)
        with pytest.raises(InputError, match="no valid pixels"):
            resample(all_nan(), 0.5)


# =========================================================================== crop/rotate


class TestCropRotate:
    def test_crop_geometry(self):
        hm = tilted((80, 100), (0.1, 0.2))
        out = crop(hm, x_mm=(1.0, -2.0), y_mm=(0.0, 3.0))
        x, y = hm.coordinates_mm()
        inside = (x >= -2 - 1e-9) & (x <= 1 + 1e-9) & (y >= -1e-9) & (y <= 3 + 1e-9)
        assert out.shape == (int(inside.any(1).sum()), int(inside.any(0).sum()))
        np.testing.assert_array_equal(out.z_mm.ravel(), hm.z_mm[inside])
        cx, cy = out.meta["crop"]["centre_mm"]
        xo, yo = out.coordinates_mm()
        # the cropped map's coordinates plus its centre are the original coordinates
        np.testing.assert_allclose(out.z_mm, A * (xo + cx) + B * (yo + cy) + C, atol=1e-12)

    def test_crop_empty(self):
        with pytest.raises(InputError, match="holds no pixel centre"):
            crop(tilted(), x_mm=(100, 200), y_mm=(0, 1))

    def test_rotate_90_is_rot90(self):
        rng = np.random.default_rng(3)
        z = rng.normal(size=(30, 30))
        out = rotate(HeightMap(z, (0.1, 0.1)), 90.0)
        np.testing.assert_allclose(out.z_mm, np.rot90(z), atol=1e-12)
        z2 = rng.normal(size=(20, 31))
        out2 = rotate(HeightMap(z2, (0.1, 0.1)), -90.0, reshape=True)
        np.testing.assert_allclose(out2.z_mm, np.rot90(z2, -1), atol=1e-12)

    def test_rotate_sign_with_y_up(self):
        # z = x rotated +90° counter-clockwise (x toward y): the slope now points along +y
        x, y = grid_mm((41, 41), (0.1, 0.1))
        out = rotate(HeightMap(x, (0.1, 0.1)), 90.0)
        np.testing.assert_allclose(out.z_mm, y, atol=1e-12)
        # +30°: the value at p is the input's at R(−30°)p, x·cos30 + y·sin30; NaN off-map
        out30 = rotate(HeightMap(x, (0.1, 0.1)), 30.0)
        t = np.radians(30.0)
        expected = x * np.cos(t) + y * np.sin(t)
        ok = np.isfinite(out30.z_mm)
        np.testing.assert_allclose(out30.z_mm[ok], expected[ok], atol=1e-12)  # linear: exact
        assert np.isnan(out30.z_mm[0, 0]) and ok[20, 20]

    def test_rotate_errors_and_nan(self):
        z = np.ones((10, 10))
        z[5, 5] = np.nan
        out = rotate(HeightMap(z, (0.1, 0.1)), 90.0)
        assert np.isnan(out.z_mm[4, 5]) and np.isfinite(out.z_mm).sum() == 99
        with pytest.raises(InputError, match="rotation needs square pixels"):
            rotate(tilted(), 10.0)
        with pytest.raises(InputError, match="`angle_deg` must be finite"):
            rotate(HeightMap(z, (0.1, 0.1)), float("nan"))


# =========================================================================== profiles


class TestProfiles:
    def test_line_profile_through_a_sphere_cap(self):
        px = 0.25
        truth = render_truth("sphere-cap", (200, 200), (px, px))  # R = 30, h = 10 mm
        prof = line_profile(HeightMap(truth.height_mm, (px, px)), (-20.0, 0.0), (20.0, 0.0))
        assert isinstance(prof, Profile) and prof.band_width_mm == 0.0
        assert prof.distance_mm.size == 161 and prof.length_mm == pytest.approx(40.0)
        np.testing.assert_allclose(prof.x_mm, -20.0 + prof.distance_mm)
        circle = np.sqrt(30.0**2 - prof.x_mm**2) - 20.0
        near = np.abs(prof.x_mm) <= 15.0
        # samples fall midway between pixel rows and columns; bilinear error ≤
        # (dx²/8)|z_xx| + (dy²/8)|z_yy| over the cell; for |x| ≤ 15 the cells reach
        # |x| = 15.125: z_xx ≤ R²/(R² − x²)^1.5 and |z_yy| ≤ 1/sqrt(R² − x²) there
        r2 = 900 - 15.125**2
        bound = px**2 / 8 * (900 / r2**1.5 + 1 / r2**0.5)
        assert np.abs(prof.z_mm[near] - circle[near]).max() <= bound

    def test_plane_profile_is_exact_on_a_diagonal(self):
        hm = tilted((80, 100), (0.1, 0.1))
        prof = line_profile(hm, (-4.0, -3.0), (3.0, 2.5), step_mm=0.05)
        np.testing.assert_allclose(prof.z_mm, A * prof.x_mm + B * prof.y_mm + C, atol=1e-12)
        assert prof.distance_mm[1] == pytest.approx(0.05)

    def test_band_profile_averages(self):
        x, y = grid_mm((41, 61), (0.1, 0.1))
        prof = band_profile(HeightMap(y**2 + x, (0.1, 0.1)), (-2, 0), (2, 0), width_mm=1.0)
        offsets = np.linspace(-0.5, 0.5, 11)
        # the band samples 11 lines at y = −0.5 … 0.5 on pixel rows: mean of y² exactly
        np.testing.assert_allclose(prof.z_mm, prof.x_mm + np.mean(offsets**2), atol=1e-12)
        assert prof.band_width_mm == 1.0

    def test_nan_aware(self):
        z = np.zeros((21, 21))
        z[10, 10] = np.nan
        hm = HeightMap(z, (0.1, 0.1))
        line = line_profile(hm, (-1, 0), (1, 0))
        assert np.isnan(line.z_mm[10]) and np.isfinite(line.z_mm).sum() == 20
        band = band_profile(hm, (-1, 0), (1, 0), width_mm=0.2)
        assert np.isfinite(band.z_mm).all() and (band.z_mm == 0).all()

    def test_errors(self):
        hm = tilted()
        with pytest.raises(InputError, match=r"`end_mm` = \(9, 0\) mm lies outside the map"):
            line_profile(hm, (0, 0), (9, 0))
        with pytest.raises(InputError, match="are the same point"):
            line_profile(hm, (1, 1), (1, 1))
        with pytest.raises(InputError, match="`width_mm` must be finite and >= 0"):
            band_profile(hm, (0, 0), (1, 0), width_mm=-1)
        with pytest.raises(InputError, match="no valid pixels"):
            line_profile(all_nan(), (0, 0), (1, 0))
        with pytest.raises(InputError, match="one length"):
            Profile(np.zeros(3), np.zeros(2), np.zeros(3), np.zeros(3))


# =========================================================================== step height


def groove_map(depth_mm, width_mm, noise_mm, *, tilt=0.0, seed=0):
    """A groove `width_mm` wide along y, centred at x = 0.3 mm, on a 6 mm × 0.2 mm map."""
    px = 0.005
    x, _ = grid_mm((40, 1200), (px, px))
    rng = np.random.default_rng(seed)
    z = np.where(np.abs(x - 0.3) < width_mm / 2, -depth_mm, 0.0) + tilt * x
    return HeightMap(z + rng.normal(0.0, noise_mm, z.shape), (px, px))


class TestStepHeight:
    @pytest.mark.parametrize("depth", [0.010, 1.5])
    def test_iso_5436_groove(self, depth):
        hm = groove_map(depth, 1.5, 0.0005, tilt=0.0005)
        prof = band_profile(hm, (-2.95, 0.0), (2.95, 0.0), width_mm=0.1)
        res = step_height(prof)
        assert isinstance(res, StepHeight) and res.kind == "groove"
        # 21 lines averaged: σ = 0.5 µm/sqrt(21) = 0.11 µm per sample; A ∪ B hold 400 and
        # C 100 samples, so σ_h ≈ 0.11·sqrt(1/400 + 1/100) = 0.012 µm; 0.1 µm is 8 σ
        assert res.height_mm == pytest.approx(depth, abs=1e-4)
        assert res.slope == pytest.approx(0.0005, abs=1e-4)
        # the edges at x = 0.3 ∓ 0.75 mm, within a pixel (distance = x + 2.95)
        np.testing.assert_allclose(res.edges_mm, [2.5, 4.0], atol=0.005)
        (a0, a1), _, (c0, c1) = res.regions_mm
        assert a1 - a0 == pytest.approx(1.0, abs=0.01)  # W − W/3 = 2W/3 each side
        assert c1 - c0 == pytest.approx(0.5, abs=0.01)  # central third
        # band averaging (21 lines, each itself between two pixel rows) cuts the noise
        # at least sqrt(21)-fold
        assert res.rms_mm < 0.0005 / np.sqrt(21)

    def test_single_step(self):
        x, _ = grid_mm((20, 800), (0.01, 0.01))
        rng = np.random.default_rng(1)
        z = np.where(x > 0.5, 1.5, 0.0) + rng.normal(0.0, 0.001, x.shape)
        prof = line_profile(HeightMap(z, (0.01, 0.01)), (-3.99, 0.0), (3.99, 0.0))
        res = step_height(prof, kind="step")
        # ~530 samples per side of 1 µm noise: σ_h ≈ 1 µm·sqrt(2/266) = 0.09 µm (times
        # the slope's share); 1 µm is > 5 σ
        assert res.height_mm == pytest.approx(1.5, abs=1e-3)
        assert res.edges_mm[0] == pytest.approx(4.49, abs=0.01)
        down = step_height(
            Profile(prof.distance_mm, -prof.z_mm, prof.x_mm, prof.y_mm), kind="step"
        )
        assert down.height_mm == pytest.approx(-1.5, abs=1e-3)

    def test_ridge_is_negative_and_edges_can_be_given(self):
        d = np.arange(901) * 0.01
        z = np.where(np.abs(d - 4.5) < 1.5, 0.02, 0.0)
        res = step_height(Profile(d, z, d, 0 * d), edges_mm=(3.0, 6.0))
        assert res.height_mm == pytest.approx(-0.02, abs=1e-12)
        assert res.edges_mm == (3.0, 6.0)

    def test_errors(self):
        d = np.arange(301) * 0.01
        z = np.where(np.abs(d - 1.5) < 0.75, -0.01, 0.0)
        prof = Profile(d, z, d, 0 * d)
        with pytest.raises(InputError, match=r"ISO 5436-1 evaluates 3W = 4\.47 mm"):
            step_height(prof)
        with pytest.raises(InputError, match=r"found 2 crossing\(s\) .* a step needs exactly 1"):
            step_height(prof, kind="step")
        with pytest.raises(InputError, match="`edges_mm` must hold 2 finite"):
            step_height(prof, edges_mm=1.0)
        with pytest.raises(InputError, match="`kind` must be one of 'groove', 'step'"):
            step_height(prof, kind="pit")


class TestArealStepHeight:
    def test_step_block_on_a_tilted_base(self):
        px = 0.1
        truth = render_truth("step-block", (300, 600), (px, px))  # steps 5, 10, 15 mm
        x, y = grid_mm((300, 600), (px, px))
        z = truth.height_mm + 0.003 * x - 0.002 * y
        low = (x > -20) & (x < -10) & (np.abs(y) < 8)  # on the 5 mm step
        high = (x > 10) & (x < 20) & (np.abs(y) < 8)  # on the 15 mm step
        res = areal_step_height(HeightMap(z, (px, px)), low, high)
        assert isinstance(res, ArealStepHeight)
        assert res.height_mm == pytest.approx(10.0, abs=1e-9)
        assert (res.slope_x, res.slope_y) == pytest.approx((0.003, -0.002), abs=1e-12)

    def test_errors(self):
        hm = tilted()
        m = np.zeros(hm.shape, bool)
        m[:5] = True
        with pytest.raises(InputError, match="overlap in 500 pixels"):
            areal_step_height(hm, m, m)
        tiny = np.zeros(hm.shape, bool)
        tiny[50, :2] = True
        with pytest.raises(InputError, match="`target` region has 2 valid pixels"):
            areal_step_height(hm, m, tiny)


# =========================================================================== fits


class TestFits:
    def test_sphere_on_a_noisy_cap(self):
        px = 0.25
        truth = render_truth("sphere-cap", (200, 200), (px, px))  # R 30, centre (0, 0, −20)
        rng = np.random.default_rng(5)
        z = truth.height_mm + rng.normal(0.0, 0.002, truth.height_mm.shape)
        fit = fit_sphere(HeightMap(z, (px, px)), region=truth.mask)
        assert isinstance(fit, SphereFit) and fit.n_pixels == int(truth.mask.sum())
        # 2 µm noise on ~25 000 points of a 10 mm high cap: R and z_c are correlated
        # (σ ≈ 0.3 µm·R/h-ish); 5 µm is a wide margin, x and y are far tighter
        assert fit.radius_mm == pytest.approx(30.0, abs=5e-3)
        assert fit.centre_mm == pytest.approx((0.0, 0.0, -20.0), abs=5e-3)
        # vertical noise σ has the radial component σ·n_z, n_z = (z − z_c)/R
        n_z = (truth.height_mm[truth.mask] + 20.0) / 30.0
        assert fit.rms_mm == pytest.approx(0.002 * np.sqrt(np.mean(n_z**2)), rel=0.03)
        assert fit.max_abs_mm < 6 * 0.002
        assert fit.residual_mm.shape == z.shape and np.isnan(fit.residual_mm[0, 0])

    def test_sphere_exact_and_concave(self):
        x, y = grid_mm((50, 50), (0.1, 0.1))
        z = 12.0 - np.sqrt(100.0 - (x - 0.3) ** 2 - (y + 0.2) ** 2)  # a bowl, centre above
        fit = fit_sphere(HeightMap(z, (0.1, 0.1)))
        assert fit.radius_mm == pytest.approx(10.0, abs=1e-8)
        assert fit.centre_mm == pytest.approx((0.3, -0.2, 12.0), abs=1e-8)

    @pytest.mark.parametrize("theta_deg", [0.0, 30.0, 120.0])
    def test_cylinder_horizontal_axis(self, theta_deg):
        x, y = grid_mm((80, 100), (0.1, 0.1))
        t = np.radians(theta_deg)
        s = -np.sin(t) * x + np.cos(t) * y - 0.4  # distance across the axis, axis off-centre
        z = np.sqrt(8.0**2 - s**2) - 6.0
        z = z + np.random.default_rng(2).normal(0.0, 0.001, z.shape)
        fit = fit_cylinder(HeightMap(z, (0.1, 0.1)))
        assert isinstance(fit, CylinderFit)
        # 1 µm noise on 8000 points across ±4 mm of an 8 mm radius: σ_R ≈ a few µm
        assert fit.radius_mm == pytest.approx(8.0, abs=0.02)
        turn = (fit.axis_angle_deg - theta_deg + 90.0) % 180.0 - 90.0  # axis has no sign
        assert turn == pytest.approx(0.0, abs=0.05)
        assert fit.axis_elevation_deg == 0.0
        assert fit.axis_point_mm[2] == pytest.approx(-6.0, abs=0.02)
        # the axis passes 0.4 mm from the origin, across it: v·p = 0.4
        px_, py_ = fit.axis_point_mm[:2]
        assert -np.sin(t) * px_ + np.cos(t) * py_ == pytest.approx(0.4, abs=1e-3)
        # vertical noise σ has the radial component σ·cos(slope) = σ·sqrt(R² − s²)/R
        assert fit.rms_mm == pytest.approx(0.001 * np.sqrt(np.mean(1 - s**2 / 64)), rel=0.03)

    def test_cylinder_free_axis(self):
        x, y = grid_mm((80, 80), (0.1, 0.1))
        phi = np.radians(2.0)  # axis along x, rising 2°
        u = np.array([np.cos(phi), 0.0, np.sin(phi)])
        # exact surface: solve |p − (p·u)u| = R for z on the upper side, axis through origin
        R = 6.0
        # |p|² − (p·u)² = R²: with p = (x, y, z): quadratic in z
        a = 1 - u[2] ** 2
        b = -2 * x * u[0] * u[2]
        c = x**2 + y**2 - (x * u[0]) ** 2 - R**2
        z = (-b + np.sqrt(b**2 - 4 * a * c)) / (2 * a) - 3.0
        fit = fit_cylinder(HeightMap(z, (0.1, 0.1)), axis="free")
        assert fit.radius_mm == pytest.approx(R, abs=1e-6)
        assert fit.axis_elevation_deg == pytest.approx(2.0, abs=1e-5)
        assert (fit.axis_angle_deg + 90.0) % 180.0 - 90.0 == pytest.approx(0.0, abs=1e-5)

    def test_plane_is_not_a_sphere_or_cylinder(self):
        with pytest.raises(InputError, match="do not determine a sphere"):
            fit_sphere(tilted())
        with pytest.raises(InputError, match="no curvature"):
            fit_cylinder(tilted())
        with pytest.raises(InputError, match="`axis` must be one of 'free', 'horizontal'"):
            fit_cylinder(tilted(), axis="vertical")
        with pytest.raises(InputError, match="a sphere fit needs at least 4"):
            fit_sphere(HeightMap(np.zeros((1, 3)), (1.0, 1.0)))

    def test_flatness_of_a_plane_with_a_bump(self):
        hm = tilted((60, 60), (0.1, 0.1))
        x, y = hm.coordinates_mm()
        bump = 0.005 * np.clip(1 - np.hypot(x - 1.0, y + 0.5) / 0.8, 0, None)  # 5 µm cone
        z = hm.z_mm + bump
        mz = flatness(HeightMap(z, (0.1, 0.1)), method="minimum-zone")
        ls = flatness(HeightMap(z, (0.1, 0.1)))
        assert isinstance(mz, Flatness) and mz.method == "minimum-zone"
        # the zone between the base plane and that plane + the cone's apex height
        apex = float(bump.max())
        assert mz.flatness_mm == pytest.approx(apex, abs=1e-9)
        assert (mz.plane.slope_x, mz.plane.slope_y) == pytest.approx((A, B), abs=1e-9)
        assert ls.flatness_mm >= mz.flatness_mm - 1e-12
        assert ls.plane == fit_plane(HeightMap(z, (0.1, 0.1)), iterations=0)

    def test_flatness_of_a_centred_boss_is_its_height(self):
        # symmetric boss: the LS plane only shifts, residuals −f·h and (1 − f)·h: PV = h
        z = tilted((40, 40), (0.1, 0.1)).z_mm.copy()
        z[15:25, 15:25] += 0.002
        assert flatness(HeightMap(z, (0.1, 0.1))).flatness_mm == pytest.approx(0.002, abs=1e-12)

    def test_flatness_errors(self):
        with pytest.raises(InputError, match="`method` must be one of"):
            flatness(tilted(), method="chebyshev")
        with pytest.raises(InputError, match="no valid pixels"):
            flatness(all_nan())


# =========================================================================== volume


class TestVolume:
    def test_pyramid(self):
        px = 0.1
        truth = render_truth("pyramid-20", (300, 300), (px, px))  # 20 × 20 × 10 mm
        res = volume(HeightMap(truth.height_mm, (px, px)))
        assert isinstance(res, VolumeResult)
        # (1/3)·base·height = 1333.33 mm³. Midpoint rule: exact on the planar faces,
        # the apex and the four ridges (kinks) cost O(dx²): 5e-5 relative here, 1e-4 allowed
        assert res.volume_above_mm3 == pytest.approx(400 * 10 / 3, rel=1e-4)
        # pixel centres never fall on the base edge here: 200 × 200 pixels exactly
        assert res.area_above_mm2 == pytest.approx(400.0, rel=1e-12)
        assert res.volume_below_mm3 == 0.0 and res.area_below_mm2 == 0.0
        np.testing.assert_array_equal(res.above, truth.mask)

    def test_sphere_cap(self):
        px = 0.1
        truth = render_truth("sphere-cap", (500, 500), (px, px))  # R 30, h 10
        res = volume(HeightMap(truth.height_mm, (px, px)))
        R, h = 30.0, 10.0
        # πh²(3R − h)/3 = 8377.58 mm³; the rim pixels (counted whole) nearly cancel:
        # 5e-7 relative here, 1e-5 allowed; area π·h(2R − h) to the rim's pixel noise, 1e-3
        assert res.volume_above_mm3 == pytest.approx(np.pi * h**2 * (3 * R - h) / 3, rel=1e-5)
        assert res.area_above_mm2 == pytest.approx(np.pi * h * (2 * R - h), rel=1e-3)

    def test_below_reference_plane_and_threshold(self):
        px = 0.1
        truth = render_truth("pyramid-20", (300, 300), (px, px))
        x, y = grid_mm((300, 300), (px, px))
        plane = Plane(0.01, 0.02, 1.0, 0.0, 0)
        z = plane.evaluate(x, y) - truth.height_mm  # a pyramidal pit in a tilted plane
        z[0, 0] = np.nan
        res = volume(HeightMap(z, (px, px)), reference=plane, threshold_mm=0.5)
        # threshold 0.5 mm drops the rim band where the pit is shallower: the pit's
        # volume below 0.5 mm depth is the full volume minus the 19 × 19 × 9.5 frustum…
        full = volume(HeightMap(z, (px, px)), reference=plane)
        assert full.volume_below_mm3 == pytest.approx(400 * 10 / 3, rel=1e-4)
        assert full.volume_above_mm3 == pytest.approx(0.0, abs=1e-9)
        assert full.n_pixels == 300 * 300 - 1
        assert res.area_below_mm2 == pytest.approx(19.0**2, rel=2e-3)  # depth > 0.5: |x| < 9.5
        assert res.volume_below_mm3 < full.volume_below_mm3

    def test_errors(self):
        with pytest.raises(InputError, match="no valid pixels"):
            volume(all_nan())
        with pytest.raises(InputError, match="`threshold_mm` must be finite and >= 0"):
            volume(tilted(), threshold_mm=-1)
        with pytest.raises(InputError, match=r"`reference` must be a lumiform\.measure\.Plane"):
            volume(tilted(), reference=(0, 0, 1))


# =========================================================================== CSV, report


class TestProfileCsv:
    def test_round_trip(self, tmp_path):
        x, y = grid_mm((21, 31), (0.1, 0.1))
        z = np.sin(x) * np.cos(y)
        z[10, 15] = np.nan
        prof = band_profile(HeightMap(z, (0.1, 0.1)), (-1.3, -0.7), (1.1, 0.9), width_mm=0.3)
        path = tmp_path / "p.csv"
        write_profile_csv(path, prof)
        back = read_profile_csv(path)
        for name in ("distance_mm", "z_mm", "x_mm", "y_mm"):
            np.testing.assert_array_equal(getattr(back, name), getattr(prof, name))
        assert back.band_width_mm == 0.3
        assert path.read_text().splitlines()[4] == "distance_mm,x_mm,y_mm,z_mm"

    def test_errors(self, tmp_path):
        prof = Profile(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1))
        with pytest.raises(InputError, match=r"written as \.csv; got 'p\.txt'"):
            write_profile_csv(tmp_path / "p.txt", prof)
        with pytest.raises(InputError, match=r"must be a lumiform\.measure\.Profile"):
            write_profile_csv(tmp_path / "p.csv", np.zeros(3))
        bad = tmp_path / "bad.csv"
        bad.write_text("a,b\n1,2\n")
        with pytest.raises(InputError, match="line 1 must be the column header"):
            read_profile_csv(bad)
        bad.write_text("# format: lumiform-profile-csv\ndistance_mm,x_mm,y_mm,z_mm\n1,2,x,4\n")
        with pytest.raises(InputError, match="line 3 must hold 4 numbers"):
            read_profile_csv(bad)
        with pytest.raises(InputError, match="cannot read profile"):
            read_profile_csv(tmp_path / "missing.csv")

    def test_failed_write_leaves_no_file(self, tmp_path):
        blocker = tmp_path / "file"
        blocker.write_text("x")
        prof = Profile(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1))
        with pytest.raises(InputError, match="cannot write"):
            write_profile_csv(blocker / "p.csv", prof)  # the parent is a file
        assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


class TestMeasureReport:
    def test_report_is_plain_json(self):
        px = 0.3  # 60 mm field: the 44.7 mm cap on a base already at z = 0
        truth = render_truth("sphere-cap", (200, 200), (px, px))
        rep = measure_report(
            HeightMap(truth.height_mm, (px, px)),
            profile=(-15, 0, 15, 0),
            band_width_mm=0.4,
            params=PARAMETER_GROUPS,
            level=False,  # the base is the reference of the volume: no form removed
        )
        text = json.dumps(rep, allow_nan=False)  # no NaN or numpy types slip through
        assert json.loads(text) == rep
        assert "leveling" not in rep and rep["conditions"]["form"] == "none"
        assert rep["profile"]["n_samples"] == 101 and rep["profile"]["band_width_mm"] == 0.4
        assert rep["profile"]["z_max_mm"] == pytest.approx(10.0, abs=0.01)
        assert rep["iso25178"]["filter_state"] == "unfiltered"
        assert set(rep["iso25178"]) >= {"Sa_mm", "Sq_mm", "Ssk", "Vmp_mm3_per_mm2"}
        assert rep["volume"]["volume_above_mm3"] == pytest.approx(np.pi * 100 * 80 / 3, rel=1e-4)
        assert rep["flatness"]["minimum_zone_mm"] <= rep["flatness"]["least_squares_mm"]
        symbols = {r["symbol"]: r for r in rep["parameters"]}
        assert {"Sa", "Sal", "Spd", "Pa", "Psm"} <= set(symbols)
        assert symbols["Sa"]["unit"] == "µm" and symbols["Sdr"]["unit"] == "%"
        assert symbols["Sa"]["value"] == pytest.approx(1000 * rep["iso25178"]["Sa_mm"])
        assert rep["conditions"]["pixel_size_mm"] == [px, px]
        assert rep["conditions"]["evaluation_area_mm"] == pytest.approx([60.0, 60.0])

    def test_plane_over_the_whole_area_by_default(self):
        # a centred 10 µm plateau on a fraction f = 1/4 of a tilted map: it is
        # orthogonal to x and y, so the least-squares plane over the whole area takes
        # the tilt and the mean only; Sa = 2 h f (1 − f) exactly (closed form)
        x, y = grid_mm((60, 80), (0.01, 0.01))
        h = 0.010
        plateau = (np.abs(x) < 0.2) & (np.abs(y) < 0.15)  # 40 × 30 of 80 × 60 pixels
        z = 0.02 * x - 0.01 * y + np.where(plateau, h, 0.0)
        rep = measure_report(HeightMap(z, (0.01, 0.01)), unit="mm")
        assert rep["conditions"]["form"] == "plane"
        assert rep["leveling"]["method"] == "least-squares plane, whole area"
        assert rep["iso25178"]["Sa_mm"] == pytest.approx(2 * h * 0.25 * 0.75, rel=1e-9)
        sa = next(r for r in rep["parameters"] if r["symbol"] == "Sa")
        assert sa["unit"] == "mm" and sa["value"] == rep["iso25178"]["Sa_mm"]

    def test_errors(self):
        hm = tilted()
        with pytest.raises(InputError, match="`params` must be one of 'features', 'flatness'"):
            measure_report(hm, params=("iso4287",))
        with pytest.raises(InputError, match="`profile` must be four numbers"):
            measure_report(hm, profile=(0, 0, 1))
        with pytest.raises(InputError, match="`band_width_mm` applies to a profile"):
            measure_report(hm, band_width_mm=1.0)
        with pytest.raises(InputError, match="no valid pixels"):
            measure_report(all_nan())
        with pytest.raises(InputError, match="`unit` must be one of 'mm', 'um'"):
            measure_report(hm, unit="nm")
        with pytest.raises(InputError, match="the `iso21920` group measures a profile"):
            measure_report(hm, params=("iso21920",))
        with pytest.raises(InputError, match="`robust` applies to the L-filter"):
            measure_report(hm, robust=True)
        with pytest.raises(InputError, match="`edge_mm` = 100 leaves no pixel"):
            measure_report(hm, edge_mm=100)
