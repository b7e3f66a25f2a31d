"""Closed-form tests of issue 17's conformance fixes and new ISO parameters.

Each test states its closed form and tolerance (0.5 % of the closed form unless a
discretisation bound is stated beside it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.measure import (
    GAUSSIAN_ALPHA,
    Profile,
    areal_parameters,
    feature_parameters,
    gaussian_filter,
    profile_parameters,
    remove_form,
    robust_gaussian_filter,
    segment_motifs,
    spatial_parameters,
)
from lumiform.types import HeightMap

TARGET = 0.005


def rel(got, want):
    return abs(got - want) / abs(want)


# =========================================================================== Sk, Smr


class TestFunctionalConformance:
    def test_plateau_with_pits_counts_the_plateau_whole(self):
        # a flat plateau (z = 0) with 11 % random pits: the 40 % window of least slope
        # is flat, the core line lies on the plateau, Sk = 0, Smr1 = Smr2 = the
        # plateau's share exactly (issue 17: 0.446 instead of 0.891 before)
        rng = np.random.default_rng(1)
        z = np.zeros((120, 160))
        pits = rng.random(z.shape) < 0.109
        z[pits] = -0.005 * rng.random(int(pits.sum()))
        par = areal_parameters(HeightMap(z, (0.001, 0.001)))
        share = 1 - pits.mean()
        assert par.smr1 == par.smr2 == pytest.approx(share, abs=1e-15)
        assert par.sk_mm == 0.0 and par.spk_mm == 0.0
        # Svk: the valley area A2 = mean depth of the pits below the plateau, as a
        # triangle over 1 − Smr2
        a2 = float(np.mean(np.maximum(-z, 0.0)))
        assert par.svk_mm == pytest.approx(2 * a2 / (1 - share), rel=1e-12)

    def test_least_squares_line_not_secant(self):
        # sinusoid: the LS line through A cos(π m) on [0, 0.4] (closed form by the
        # moments of cos) differs from the secant A(1 − cos 0.4π)/0.4 by 2.7 %
        a = 0.005
        x = np.arange(1000) * 0.002
        z = np.tile(a * np.sin(2 * np.pi * x * 7 / 2.0), (50, 1))
        par = areal_parameters(HeightMap(z, (0.002, 0.002)))
        w = 0.4
        # ∫₀^w (m − w/2) cos(πm) dm in closed form
        cov = (math.sin(math.pi * w) * w / 2) / math.pi + (math.cos(math.pi * w) - 1) / math.pi**2
        ls = -12 * a * cov / w**3
        secant = a * (1 - math.cos(0.4 * math.pi)) / 0.4
        assert rel(par.sk_mm, ls) < 1e-3
        assert rel(secant, ls) > 0.02


# =========================================================================== Sdq, Sdr


class TestHybridConformance:
    def test_step_closed_form(self):
        # a 5 µm step between two columns on a 1 µm grid: one x pair per row carries
        # slope h/dx, so Sdq = (h/dx)/sqrt(W − 1); the cells straddling it are ramps
        # of area dy·sqrt(dx² + h²): Sdr = (sqrt(1 + (h/dx)²) − 1)/(W − 1). Exact.
        h, d, rows, cols = 0.005, 0.001, 40, 60
        z = np.zeros((rows, cols))
        z[:, cols // 2 :] = h
        par = areal_parameters(HeightMap(z, (d, d)))
        assert par.sdq == pytest.approx((h / d) / math.sqrt(cols - 1), rel=1e-12)
        assert par.sdr == pytest.approx((math.sqrt(1 + (h / d) ** 2) - 1) / (cols - 1), rel=1e-12)

    def test_sinusoid_two_point_difference(self):
        # Sdq of A sin(kx) sampled at Δ with two-point differences: A k/√2 ·
        # sin(kΔ/2)/(kΔ/2), which at 25 px per period is −0.26 % from A k/√2
        a, n_per, periods = 0.002, 25, 12
        d = 0.001
        x = np.arange(n_per * periods) * d
        k = 2 * np.pi / (n_per * d)
        z = np.tile(a * np.sin(k * x), (20, 1))
        par = areal_parameters(HeightMap(z, (d, d)))
        factor = math.sin(k * d / 2) / (k * d / 2)
        # the y direction adds nothing; x pairs span W − 1 = whole periods minus one
        want = a * k / math.sqrt(2) * factor
        assert par.sdq == pytest.approx(want, rel=2e-3)


# =========================================================================== spatial


class TestSpatial:
    def test_sinusoid_sal_and_std(self):
        # z = A sin(2πx/λ): ACF cos(2π t/λ), first at s = 0.2 at t = λ arccos(0.2)/2π
        # along x; no decay along y (Str undefined); crests along y: Std = 90°
        lam, d = 0.2, 0.005
        x = np.arange(1600) * d  # 40 periods
        hm = HeightMap(np.tile(0.001 * np.sin(2 * np.pi * x / lam), (30, 1)), (d, d))
        sp = spatial_parameters(hm)
        assert rel(sp.sal_mm, lam * math.acos(0.2) / (2 * math.pi)) < TARGET
        assert not sp.str_defined and math.isnan(sp.str_)
        assert sp.std_deg == pytest.approx(90.0, abs=1e-9)
        assert sp.fastest_decay_deg == pytest.approx(0.0)

    def test_oblique_lay(self):
        # whole periods on the grid (8 along x, 4 along y over the square map): the
        # spectral line sits on one DFT frequency, so Std is exact
        x, y = grid_mm((128, 128), (0.01, 0.01))
        z = np.sin(2 * np.pi * (8 * x + 4 * y) / 1.28)
        want = (math.degrees(math.atan2(4, 8)) + 90.0) % 180.0
        assert spatial_parameters(HeightMap(z, (0.01, 0.01))).std_deg == pytest.approx(want)

    def test_gaussian_random_statistical(self):
        # white noise smoothed by a Gaussian (σx, σy) px: ACF exp(−tx²/4σx² − ty²/4σy²),
        # Sal = 2 σmin sqrt(ln 5) Δ, Str = σmin/σmax. Sampling scatter of the ACF on
        # 256² px at these lengths is ~1 % (20 seeds): tolerance 3 %
        rng = np.random.default_rng(5)
        z = ndimage.gaussian_filter(rng.standard_normal((256, 256)), (5.0, 2.5), mode="wrap")
        sp = spatial_parameters(HeightMap(z, (0.001, 0.001)))
        assert rel(sp.sal_mm, 2 * 2.5 * math.sqrt(math.log(5)) * 0.001) < 0.03
        assert rel(sp.str_, 0.5) < 0.03
        # along x (0° ≡ 180°); the decay length is flat in angle near its minimum
        # (it grows as 1 + 1.5 θ² here), so the direction is loosely determined
        off = sp.fastest_decay_deg % 180.0
        assert min(off, 180.0 - off) < 10.0

    def test_nan_holes_unbiased(self):
        # holes carry no weight: the unbiased estimator on a holed sinusoid keeps Sal
        lam, d = 0.2, 0.005
        x = np.arange(1600) * d
        z = np.tile(0.001 * np.sin(2 * np.pi * x / lam), (30, 1))
        z[np.random.default_rng(2).random(z.shape) < 0.2] = np.nan
        sp = spatial_parameters(HeightMap(z, (d, d)))
        assert rel(sp.sal_mm, lam * math.acos(0.2) / (2 * math.pi)) < TARGET

    def test_invalid(self):
        with pytest.raises(InputError, match="no height variation"):
            spatial_parameters(HeightMap(np.ones((20, 20)), (0.01, 0.01)))
        with pytest.raises(InputError, match=r"`s` must be an ACF threshold in \(0, 1\)"):
            spatial_parameters(HeightMap(np.eye(20), (0.01, 0.01)), s=1.5)
        with pytest.raises(InputError, match="at least 3 × 3"):
            spatial_parameters(HeightMap(np.eye(2), (0.01, 0.01)))


# =========================================================================== features


def eggbox(periods=(4, 3), period_px=48, a=0.002, d=0.001):
    # peaks of A sin(kx) sin(ky) at quarter periods, which fall on pixels
    # one pixel more than whole periods: both borders lie on the zero lines
    rows, cols = periods[1] * period_px + 1, periods[0] * period_px + 1
    k = 2 * np.pi / (period_px * d)
    x, y = np.arange(cols) * d, np.arange(rows) * d
    return HeightMap(a * np.sin(k * y)[:, None] * np.sin(k * x)[None, :], (d, d)), k


class TestFeatures:
    def test_eggbox_closed_form(self):
        # 2 hills and 2 dales per period cell, all of depth A ≫ 5 % Sz: 24 of each;
        # peak height A, curvature A k² (central second difference: × (1 − (kΔ)²/12),
        # −0.14 % at 48 px per period)
        hm, k = eggbox()
        a = 0.002
        ft = feature_parameters(hm)
        area = hm.extent_mm[0] * hm.extent_mm[1]
        assert ft.n_hills == ft.n_dales == 24
        assert ft.spd_per_mm2 == pytest.approx(24 / area, rel=1e-12)
        assert rel(ft.spc_per_mm, a * k**2) < TARGET
        assert rel(ft.svc_per_mm, -a * k**2) < TARGET
        assert ft.s5p_mm == pytest.approx(a, rel=1e-12)
        assert ft.s5v_mm == pytest.approx(a, rel=1e-12)
        assert ft.s10z_mm == pytest.approx(2 * a, rel=1e-12)
        # closed hills tile the plane two per cell: area P²/2; pixels on the symmetric
        # watershed lines go to one side or the other (±1 line in 24 px): 5 %
        cell = (48 * 0.001) ** 2
        assert rel(ft.sha_mm2, cell / 2) < 0.05
        assert rel(ft.sda_mm2, cell / 2) < 0.05

    def test_wolf_pruning_removes_small_bumps(self):
        # two hills 1 mm high and a 30 µm bump between them: the bump's depth (its
        # height above the saddle) is below 5 % of Sz, so it merges; at 1 % it stays
        x, y = grid_mm((41, 121), (0.05, 0.05))
        z = np.exp(-((x + 2) ** 2 + y**2)) + np.exp(-((x - 2) ** 2 + y**2))
        z = z + 0.03 * np.exp(-(x**2 + y**2) / 0.05)
        hm = HeightMap(z, (0.05, 0.05))
        assert segment_motifs(hm, kind="hills", pruning_pct=5).count == 2
        assert segment_motifs(hm, kind="hills", pruning_pct=0.5).count == 3

    def test_nan_pixels_belong_to_no_motif(self):
        hm, _ = eggbox()
        z = hm.z_mm.copy()
        z[:, :24] = np.nan  # the first half period
        seg = segment_motifs(HeightMap(z, hm.pixel_size_mm), kind="dales")
        assert np.all(seg.labels[:, :24] == -1)
        assert seg.count > 0 and not seg.closed.all()

    def test_invalid(self):
        hm, _ = eggbox()
        with pytest.raises(InputError, match="`pruning_pct`"):
            feature_parameters(hm, pruning_pct=150)
        with pytest.raises(InputError, match="`kind` must be 'hills' or 'dales'"):
            segment_motifs(hm, kind="peaks")
        with pytest.raises(InputError, match="`exclude_edge`"):
            feature_parameters(hm, exclude_edge="yes")  # type: ignore[arg-type]


# =========================================================================== profiles


def cos_profile(a=0.001, lam=0.1, length=4.0, d=0.001, extra=None):
    dist = np.arange(round(length / d) + 1) * d
    z = a * np.cos(2 * np.pi * dist / lam)
    if extra is not None:
        z = z + extra(dist)
    return Profile(dist, z, dist, 0 * dist)


class TestProfileParameters:
    def test_cosine_closed_form(self):
        # A cos(2πx/λ), λ ≪ λc: the L-filter passes it (1 − exp(−π(αλc/λ)²) = 1);
        # over 32 whole periods of the evaluation length: Ra = 2A/π, Rq = A/√2,
        # Rz = Rt = 2A, Rku = 3/2, Rsm = λ, Rdq = Ak/√2, Rmr(0) = 1/2, Rmr(A/2) = 1/3
        a, lam = 0.001, 0.1
        prof = cos_profile(a, lam)
        par = profile_parameters(prof, lc_mm=0.8)
        k = 2 * np.pi / lam
        truth = {
            "ra_mm": 2 * a / math.pi,
            "rq_mm": a / math.sqrt(2),
            "rp_mm": a,
            "rv_mm": a,
            "rz_mm": 2 * a,
            "rt_mm": 2 * a,
            "rku": 1.5,
            "rsm_mm": lam,
            "rdq": a * k / math.sqrt(2),
            "rmr": 0.5,
        }
        for name, want in truth.items():
            assert rel(getattr(par, name), want) < TARGET, name
        assert abs(par.rsk) < 1e-2
        assert par.prefix == "R" and par.n_sections == 4
        assert par.evaluation_length_mm == pytest.approx(3.2)
        half = profile_parameters(prof, lc_mm=0.8, rmr_c_mm=a / 2)
        assert rel(half.rmr, 1 / 3) < TARGET  # arccos(1/2)/π

    def test_l_filter_transmission(self):
        # a wave at λ = λc is passed at 50 % by the ISO 16610-21 Gaussian high-pass:
        # Rq = 0.5·A/√2 (1 − exp(−π α²) = 1/2)
        lc = 0.8
        prof = cos_profile(0.001, lc, length=12.0, d=0.002)
        par = profile_parameters(prof, lc_mm=lc)
        assert rel(par.rq_mm, 0.5 * 0.001 / math.sqrt(2)) < 0.01  # end effects λc/2 out
        assert GAUSSIAN_ALPHA == pytest.approx(math.sqrt(math.log(2) / math.pi))

    def test_s_filter_transmission(self):
        # a short wave at λ = λs is halved by the S-filter; the long cosine is kept
        ls = 0.008
        short = lambda d: 0.0002 * np.cos(2 * np.pi * d / ls)  # noqa: E731
        prof = cos_profile(0.0, 0.1, length=2.0, d=0.0005, extra=short)
        par = profile_parameters(prof, ls_mm=ls)
        assert par.prefix == "P"
        assert rel(par.rq_mm, 0.5 * 0.0002 / math.sqrt(2)) < 0.01

    def test_primary_profile_removes_the_line(self):
        # no λc: the least-squares line is the reference; a tilted cosine over whole
        # periods symmetric about the middle gives the cosine's Pq
        prof = cos_profile(0.001, 0.1, extra=lambda d: 0.01 * d + 1.0)
        par = profile_parameters(prof)
        assert par.prefix == "P" and par.n_sections == 1
        assert rel(par.rq_mm, 0.001 / math.sqrt(2)) < 1e-3

    def test_nan_samples_left_out(self):
        prof = cos_profile()
        z = prof.z_mm.copy()
        z[1000:1010] = np.nan
        par = profile_parameters(Profile(prof.distance_mm, z, prof.x_mm, prof.y_mm), lc_mm=0.8)
        assert par.n_samples == 3201 - 10
        assert rel(par.rq_mm, 0.001 / math.sqrt(2)) < TARGET

    def test_invalid(self):
        prof = cos_profile()
        with pytest.raises(InputError, match="`ls_mm` must be below `lc_mm`"):
            profile_parameters(prof, ls_mm=0.8, lc_mm=0.08)
        with pytest.raises(InputError, match="below 2 samples"):
            profile_parameters(prof, lc_mm=0.0015)
        d = np.array([0.0, 1.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
        with pytest.raises(InputError, match="evenly spaced"):
            profile_parameters(Profile(d, d, d, d))
        with pytest.raises(InputError, match="evaluation length holds"):
            profile_parameters(cos_profile(length=0.805), lc_mm=0.8)


# =========================================================================== robust filter


class TestRobustFilter:
    def test_scratch_leaves_no_ghost(self):
        # noise + a 50 µm deep scratch: the linear L-filter's mean surface dips under
        # the scratch, so the roughness surface rises beside it (ghost); the robust
        # filter's mean surface ignores it: beside the scratch, its roughness equals
        # the noise's own linear roughness to 2 % of the noise
        rng = np.random.default_rng(3)
        noise = 0.0005 * rng.standard_normal((60, 300))
        z = noise.copy()
        z[:, 150:152] -= 0.05
        px = (0.005, 0.005)
        lc = 0.25
        lin = gaussian_filter(HeightMap(z, px), lc, kind="highpass").z_mm
        rob = robust_gaussian_filter(HeightMap(z, px), lc)
        clean = gaussian_filter(HeightMap(noise, px), lc, kind="highpass").z_mm
        beside = np.s_[:, 120:145]
        ghost = np.abs(lin[beside] - clean[beside]).max()
        assert ghost > 0.002  # the linear filter's ghost: 4 noise sd
        assert np.abs(rob.z_mm[beside] - clean[beside]).max() < 0.1 * 0.0005
        assert rob.meta["filter"]["L_mm"] == lc
        assert "ISO 16610-71" in rob.meta["filter"]["standard"]
        assert rob.z_mm[30, 150] == pytest.approx(-0.05, abs=0.002)

    def test_invalid(self):
        hm = HeightMap(np.eye(20), (0.01, 0.01))
        with pytest.raises(InputError, match="`max_iterations`"):
            robust_gaussian_filter(hm, 0.05, max_iterations=0)
        with pytest.raises(InputError, match="already S-filtered"):
            robust_gaussian_filter(gaussian_filter(hm, 0.05), 0.05, kind="lowpass")


# =========================================================================== form


class TestForm:
    def texture(self, x):
        return 0.0005 * np.cos(2 * np.pi * x / 0.5)

    def test_sphere(self):
        x, y = grid_mm((101, 101), (0.05, 0.05))
        z = np.sqrt(400.0 - x**2 - y**2) - 15.0 + self.texture(x)
        out = remove_form(HeightMap(z, (0.05, 0.05)), "sphere")
        assert rel(out.detail["radius_mm"], 20.0) < 5e-4  # the texture biases the fit
        resid = out.heightmap.z_mm - self.texture(x)
        # the texture pulls the least-squares sphere by 0.015 %: 8 % of its amplitude
        assert np.abs(resid - np.nanmean(resid)).max() < 4e-5

    def test_cylinder_oblique_axis(self):
        x, y = grid_mm((80, 100), (0.05, 0.05))
        u = (x * 0.6 + y * 0.8) * 0.0  # axis along (0.8, −0.6): distance across it
        across = x * 0.6 + y * 0.8 + u
        z = np.sqrt(36.0 - across**2) - 5.0 + self.texture(x)
        out = remove_form(HeightMap(z, (0.05, 0.05)), "cylinder")
        assert rel(out.detail["radius_mm"], 6.0) < 1e-3
        resid = out.heightmap.z_mm - self.texture(x)
        assert np.abs(resid - np.nanmean(resid)).max() < 5e-5

    def test_polynomial_and_plane(self):
        x, y = grid_mm((60, 70), (0.1, 0.1))
        z = 0.01 * x**3 - 0.02 * x * y + 0.3 * y + 2.0
        assert np.abs(remove_form(HeightMap(z, (0.1, 0.1)), "poly:3").heightmap.z_mm).max() < 1e-10
        plane = remove_form(HeightMap(0.3 * x - 0.1 * y, (0.1, 0.1)), "plane")
        assert plane.detail["slope_x"] == pytest.approx(0.3)
        assert plane.detail["slope_y"] == pytest.approx(-0.1)

    def test_invalid_form(self):
        hm = HeightMap(np.eye(5), (0.1, 0.1))
        with pytest.raises(InputError, match="`form` must be one of 'none', 'plane'"):
            remove_form(hm, "cone")
        with pytest.raises(InputError, match="degree N from 0 to 10"):
            remove_form(hm, "poly:x")


class TestProfileOnMaps:
    def test_band_profile_of_a_map(self):
        # a map z = A cos(2πx/λ) + noise that varies along y only in the noise: a band
        # 0.1 mm wide averages the noise away and the band's Ra is 2A/π (0.5 %)
        from lumiform.measure import band_profile

        rng = np.random.default_rng(8)
        x, _ = grid_mm((101, 2001), (0.002, 0.002))
        a, lam = 0.001, 0.1
        z = a * np.cos(2 * np.pi * x / lam) + 0.0002 * rng.standard_normal(x.shape)
        hm = HeightMap(z, (0.002, 0.002))
        line = band_profile(hm, (-1.9, 0.0), (1.9, 0.0), width_mm=0.0)
        band = band_profile(hm, (-1.9, 0.0), (1.9, 0.0), width_mm=0.1)
        p_line = profile_parameters(line, lc_mm=0.8)
        p_band = profile_parameters(band, lc_mm=0.8)
        assert rel(p_band.ra_mm, 2 * a / math.pi) < TARGET
        assert rel(p_band.rsm_mm, lam) < TARGET
        # the line keeps the noise: its Rq is sqrt(A²/2 + σ²) (0.5 %, 2000 samples)
        assert rel(p_line.rq_mm, math.sqrt(a**2 / 2 + 0.0002**2)) < 0.02
        assert p_band.rq_mm < p_line.rq_mm
