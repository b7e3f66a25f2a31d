"""Tests of lumiform.measure.areal (ISO 25178-2 areal parameters).

Truth is closed form or independent quadrature, written here, never our own output:

* sinusoid z = A sin(2πx/λ), 7 whole periods over 1000 columns (so the samples take
  1000 distinct phases): Sa = 2A/π, Sq = A/√2, Sp = Sv = A, Sz = 2A, Ssk = 0,
  Sku = 3/2, Sdq = 2πA/(λ√2), Sdr = mean(sqrt(1 + (dz/dx)²)) − 1 by scipy.integrate.quad,
  Smr(c) = arccos(c/A)/π, Smc(mr) = A cos(π mr), Vm(p) = A (sin πp / π − p cos πp),
  Vv(q) = A ((1 − q) cos πq + sin πq / π), Sk = A (1 − cos 0.4π) / 0.4 (the 40 % secant of
  least slope sits at either end of the curve);
* egg-box z = A sin(kx x) sin(ky y) with dx ≠ dy: Sa = 4A/π², Sq = A/2, Sku = 9/4,
  Sdq = (A/2) sqrt(kx² + ky²), Sdr by scipy.integrate.dblquad;
* "plateau" surface whose material-ratio curve is a prescribed piecewise-linear line
  (steep peaks, straight core, steep valleys): the columns are its heights at the
  mid-rank ratios, so Sk, Spk, Svk, Smr1, Smr2 follow from the breakpoints by
  elementary geometry;
* a seeded Gaussian random surface (white noise correlated by a Gaussian filter):
  Ssk ≈ 0, Sku ≈ 3 within 4 standard deviations derived from its correlation;
* a tilted plane after lumiform's leveling: every amplitude parameter ≈ 0.

The 0.5 % target of issue 5 applies to the deterministic surfaces; the tolerances in
each test are tighter where the discretisation error is known to be smaller.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate, ndimage

from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.measure.areal import (
    ArealParameters,
    areal_parameters,
    height_at_material_ratio,
    material_ratio,
    material_ratio_curve,
    material_volume,
    void_volume,
)
from lumiform.measure.filters import l_filter, s_filter
from lumiform.measure.leveling import level_plane
from lumiform.types import HeightMap

TARGET = 0.005  # issue 5: within 0.5 % of the closed form

# ---------------------------------------------------------------- sinusoid (x only)
A = 0.005  # mm
W, H, DX = 1000, 200, 0.002  # 2 mm × 0.4 mm at 2 µm
PERIODS = 7
LAM = W * DX / PERIODS  # 0.2857 mm = 142.9 px: 1000 distinct phases
K = 2 * np.pi / LAM


def sinusoid_map(dtype=np.float64, offset=1.0, rows=H):
    x = np.arange(W) * DX
    z = offset + A * np.sin(K * x)
    return HeightMap(np.tile(z, (rows, 1)).astype(dtype), (DX, DX))


def vm_sin(p):
    return A * (math.sin(math.pi * p) / math.pi - p * math.cos(math.pi * p))


def vv_sin(q):
    return A * ((1 - q) * math.cos(math.pi * q) + math.sin(math.pi * q) / math.pi)


def sinusoid_sk():
    # ISO 13565-2: least-squares line through the curve A cos(π mr) in the 40 % window
    # of least secant slope. By symmetry [0, 0.4] and [0.6, 1] tie; the first is taken.
    # Sk is minus the line's slope: 12/w³ ∫ (m − w/2) h(m) dm over the window of width w.
    w = 0.4
    cov, _ = integrate.quad(lambda m: (m - w / 2) * A * math.cos(math.pi * m), 0, w)
    return -12 * cov / w**3


def sinusoid_truth():
    sdr, _ = integrate.quad(
        lambda t: math.sqrt(1 + (A * K * math.cos(t)) ** 2) - 1, 0, 2 * math.pi, epsabs=1e-14
    )
    return {
        "sa_mm": 2 * A / math.pi,
        "sq_mm": A / math.sqrt(2),
        "sp_mm": A,
        "sv_mm": A,
        "sz_mm": 2 * A,
        "sku": 1.5,
        "sdq": A * K / math.sqrt(2),
        "sdr": sdr / (2 * math.pi),
        "sk_mm": sinusoid_sk(),
        "vmp_mm3_per_mm2": vm_sin(0.1),
        "vmc_mm3_per_mm2": vm_sin(0.8) - vm_sin(0.1),
        "vvc_mm3_per_mm2": vv_sin(0.1) - vv_sin(0.8),
        "vvv_mm3_per_mm2": vv_sin(0.8),
    }


# ---------------------------------------------------------------- egg-box (x and y)
EA, EDX, EDY = 0.002, 0.004, 0.006
EW, EH, EPX, EPY = 600, 400, 6, 5  # whole periods: λx = 0.4 mm (100 px), λy = 0.48 mm
EKX, EKY = 2 * np.pi * EPX / (EW * EDX), 2 * np.pi * EPY / (EH * EDY)


def eggbox_map():
    x = np.arange(EW) * EDX
    y = np.arange(EH) * EDY
    return HeightMap(EA * np.sin(EKY * y)[:, None] * np.sin(EKX * x)[None, :], (EDX, EDY))


def eggbox_sdr():
    def integrand(v, u):
        gx = EA * EKX * math.cos(u) * math.sin(v)
        gy = EA * EKY * math.sin(u) * math.cos(v)
        return math.sqrt(1 + gx * gx + gy * gy) - 1

    val, _ = integrate.dblquad(integrand, 0, 2 * math.pi, 0, 2 * math.pi, epsabs=1e-13)
    return val / (4 * math.pi**2)


# ---------------------------------------------------------------- plateau curve
# material-ratio curve through (mr, height in mm): peaks, a straight core, valleys
# (p = 10 % and q = 80 % fall inside the straight core, away from the kinks)
PLATEAU = [(0.0, 0.003), (0.08, 0.001), (0.85, -0.001), (1.0, -0.005)]


def plateau_curve(mr):
    pts_mr, pts_h = zip(*PLATEAU, strict=True)
    return np.interp(mr, pts_mr, pts_h)


def plateau_map(width=1000, rows=20):
    # every pixel samples the curve at its own mid-rank (i + ½)/n: no repeated heights
    n = width * rows
    mr = (np.arange(n) + 0.5) / n
    return HeightMap(plateau_curve(mr).reshape(rows, width), (0.001, 0.001))


def plateau_volumes():
    # ISO 25178-2: Vm(mr) = ∫_0^mr (h(x) − h(mr)) dx, Vv(mr) = ∫_mr^1 (h(mr) − h(x)) dx
    kinks = [m for m, _ in PLATEAU]

    def vm(mr):
        f = lambda x: float(plateau_curve(x)) - float(plateau_curve(mr))  # noqa: E731
        return integrate.quad(f, 0, mr, points=[k for k in kinks if k < mr])[0]

    def vv(mr):
        f = lambda x: float(plateau_curve(mr)) - float(plateau_curve(x))  # noqa: E731
        return integrate.quad(f, mr, 1, points=[k for k in kinks if k > mr])[0]

    return {
        "vmp_mm3_per_mm2": vm(0.1),
        "vmc_mm3_per_mm2": vm(0.8) - vm(0.1),
        "vvc_mm3_per_mm2": vv(0.1) - vv(0.8),
        "vvv_mm3_per_mm2": vv(0.8),
    }


def plateau_truth():
    (m0, h0), (m1, h1), (m2, h2), (m3, h3) = PLATEAU
    core = (h2 - h1) / (m2 - m1)  # slope of the core (the 40 % secant of least slope)
    upper, lower = h1 - core * m1, h1 + core * (1 - m1)
    smr1 = m0 + (upper - h0) / ((h1 - h0) / (m1 - m0))
    smr2 = m2 + (lower - h2) / ((h3 - h2) / (m3 - m2))
    return {
        "sk_mm": upper - lower,
        "spk_mm": h0 - upper,  # the peak region is already a triangle
        "svk_mm": lower - h3,
        "smr1": smr1,
        "smr2": smr2,
    }


def rel_err(got, want):
    return abs(got - want) / abs(want)


# =========================================================================== smoke


class TestSmoke:
    def test_types_and_fields(self):
        par = areal_parameters(sinusoid_map())
        assert isinstance(par, ArealParameters)
        for f in dataclasses.fields(par):
            value = getattr(par, f.name)
            if f.name == "filter_state":
                assert value == "unfiltered"
            elif f.name.startswith("n_"):
                assert isinstance(value, int)
            else:
                assert isinstance(value, float) and math.isfinite(value), f.name
        assert par.n_pixels == W * H
        assert par.n_cells == (W - 1) * (H - 1)  # the grid cells of the triangulation
        assert par.p_mr == 0.1 and par.q_mr == 0.8

    def test_as_rows(self):
        rows = areal_parameters(sinusoid_map()).as_rows()
        symbols = [r[0] for r in rows]
        assert symbols[:9] == ["Sa", "Sq", "Sp", "Sv", "Sz", "Ssk", "Sku", "Sdq", "Sdr"]
        assert {"Sk", "Spk", "Svk", "Vmp", "Vmc", "Vvc", "Vvv"} <= set(symbols)
        assert dict((r[0], r[2]) for r in rows)["Vmp"] == "mm³/mm²"

    def test_frozen(self):
        par = areal_parameters(sinusoid_map())
        with pytest.raises(dataclasses.FrozenInstanceError):
            par.sa_mm = 0.0  # type: ignore[misc]


# =========================================================================== values


class TestSinusoid:
    @pytest.mark.parametrize("name", list(sinusoid_truth()))
    def test_vs_closed_form(self, name):
        # discretisation at 143 px per period: Sa 3e-6 (mid-point rule of |sin|), the
        # moments exact, Sdq/Sdr −0.008 %/−0.016 % (two-point difference:
        # sin(kΔ/2)/(kΔ/2)), volumes < 1e-4. The 0.5 % target holds for all.
        par = areal_parameters(sinusoid_map())
        assert rel_err(getattr(par, name), sinusoid_truth()[name]) < TARGET

    def test_skewness_zero(self):
        # odd moment of a whole number of periods: zero to rounding
        assert abs(areal_parameters(sinusoid_map()).ssk) < 1e-10

    def test_heights_relative_to_mean_plane(self):
        # the 1 mm offset of the map is removed: the mean plane is the reference
        for offset in (0.0, 7.5):
            assert areal_parameters(sinusoid_map(offset=offset)).sp_mm == pytest.approx(A)

    @pytest.mark.parametrize("c", [-0.9, -0.3, 0.0, 0.5, 0.9])
    def test_material_ratio(self, c):
        got = material_ratio(sinusoid_map(), c * A)
        assert got == pytest.approx(math.acos(c) / math.pi, abs=1.01e-3)
        # 1e-3 absolute is one column in 1000: Smr counts a height that the map holds
        # (c = 0 is sin(0)) with all its pixels, which adds up to one column (pair) to
        # the continuous value
        if c != 0.0:
            assert rel_err(got, math.acos(c) / math.pi) < TARGET

    def test_material_ratio_bounds_and_vector(self):
        hm = sinusoid_map()
        assert material_ratio(hm, 2 * A) == 0.0 and material_ratio(hm, -2 * A) == 1.0
        got = material_ratio(hm, np.array([0.5, -0.5]) * A)
        assert isinstance(got, np.ndarray) and got.shape == (2,)

    @pytest.mark.parametrize("mr", [0.0, 0.1, 0.25, 0.5, 0.8, 1.0])
    def test_height_at_material_ratio(self, mr):
        got = height_at_material_ratio(sinusoid_map(), mr)
        assert got == pytest.approx(A * math.cos(math.pi * mr), abs=TARGET * A)

    def test_smr_smc_inverse(self):
        hm = sinusoid_map()
        mr = np.linspace(0.05, 0.95, 19)
        # the map repeats each height in all 200 rows (and the sine's symmetric phases
        # pairwise), so its curve is a staircase of steps 1/1000 (2/1000 for a pair)
        # wide; Smr at a step's height counts the step whole: up to one step above mr
        got = material_ratio(hm, height_at_material_ratio(hm, mr))
        assert np.all(got >= mr - 1e-12) and np.all(got <= mr + 2.0001e-3)

    def test_volume_functions(self):
        hm = sinusoid_map()
        assert rel_err(material_volume(hm, 0.3), vm_sin(0.3)) < TARGET
        assert rel_err(void_volume(hm, 0.6), vv_sin(0.6)) < TARGET
        assert material_volume(hm, 1.0) == pytest.approx(vm_sin(1.0), rel=1e-9)  # = A


class TestEggBox:
    def test_vs_closed_form(self):
        # two-dimensional slopes with dx ≠ dy: a swapped pixel size changes Sdq by 30 %
        par = areal_parameters(eggbox_map())
        truth = {
            "sa_mm": 4 * EA / math.pi**2,
            "sq_mm": EA / 2,
            "sp_mm": EA,
            "sv_mm": EA,
            "sz_mm": 2 * EA,
            "sku": 2.25,
            "sdq": EA / 2 * math.hypot(EKX, EKY),
            "sdr": eggbox_sdr(),
        }
        for name, want in truth.items():
            assert rel_err(getattr(par, name), want) < TARGET, name
        assert abs(par.ssk) < 1e-10


class TestPlateau:
    def test_functional_parameters(self):
        # the core is straight, so the 40 % secant of least slope is the core line; the
        # curve is sampled at its own mid-ranks, so only the kinks cost accuracy (1e-6)
        par = areal_parameters(plateau_map())
        for name, want in plateau_truth().items():
            assert rel_err(getattr(par, name), want) < 1e-4, name

    @pytest.mark.parametrize("name", list(plateau_volumes()))
    def test_volumes(self, name):
        # the standard's integrals of the prescribed curve by quadrature; the map samples
        # the curve at its mid-ranks, so only the mid-point rule at the kinks costs (1e-5)
        par = areal_parameters(plateau_map())
        assert rel_err(getattr(par, name), plateau_volumes()[name]) < 1e-3


class TestGaussianRandom:
    SIGMA_PX = 4.0
    N = 1024

    def surface(self):
        rng = np.random.default_rng(20250)
        noise = rng.standard_normal((self.N, self.N))
        z = ndimage.gaussian_filter(noise, self.SIGMA_PX, mode="wrap")
        return HeightMap(1e-3 * z / z.std(), (0.001, 0.001))

    def test_skewness_kurtosis_statistical(self):
        # A field smoothed by a Gaussian of σ px has correlation ρ(r) = exp(−r²/4σ²).
        # For a Gaussian field, var(Ssk) ≈ 6 Σρ³ / N and var(Sku) ≈ 24 Σρ⁴ / N (sums over
        # all lags, the Hermite terms H3, H4). σ = 4 px, N = 1024²: sd 0.020 and 0.034;
        # tolerance 4 sd (a false failure once in ~16 000 seeds).
        lags = np.arange(-40, 41)
        rho1 = np.exp(-(lags**2) / (4 * self.SIGMA_PX**2))
        sum3, sum4 = (rho1**3).sum() ** 2, (rho1**4).sum() ** 2
        n = self.N**2
        sd_ssk, sd_sku = math.sqrt(6 * sum3 / n), math.sqrt(24 * sum4 / n)
        par = areal_parameters(self.surface())
        assert abs(par.ssk) < 4 * sd_ssk
        assert abs(par.sku - 3.0) < 4 * sd_sku
        # Gaussian heights: Sa/Sq = sqrt(2/π) (same statistical footing, ~1 % tolerance)
        assert par.sa_mm / par.sq_mm == pytest.approx(math.sqrt(2 / math.pi), rel=0.01)

    def test_sdq_vs_correlation(self):
        # two-point differences on the lattice: E[(z[i+1] − z[i])²] = 2 Sq² (1 − ρ(1))
        # per axis, so Sdq = 2 Sq sqrt(1 − exp(−1/4σ²)) / Δ; 3 % covers the sampling error
        par = areal_parameters(self.surface())
        want = par.sq_mm * 2 * math.sqrt(1 - math.exp(-1 / (4 * self.SIGMA_PX**2))) / 0.001
        assert par.sdq == pytest.approx(want, rel=0.03)


class TestLeveledPlane:
    def test_amplitude_parameters_vanish(self):
        x, y = grid_mm((200, 240), (0.01, 0.02))
        leveled, _ = level_plane(HeightMap(0.01 * x - 0.02 * y + 1.0, (0.01, 0.02)))
        par = areal_parameters(leveled)
        # residual heights are rounding of ~1 mm values (1e-16); 1e-12 mm = 1 fm
        for name in (
            "sa_mm", "sq_mm", "sp_mm", "sv_mm", "sz_mm", "sdq", "sdr", "sk_mm", "spk_mm",
            "svk_mm", "vmp_mm3_per_mm2", "vmc_mm3_per_mm2", "vvc_mm3_per_mm2",
            "vvv_mm3_per_mm2",
        ):  # fmt: skip
            assert abs(getattr(par, name)) < 1e-12, name

    def test_unleveled_plane_is_not_zero(self):
        # the mean plane is not a fitted plane: tilt stays in the parameters
        x, _ = grid_mm((200, 240), (0.01, 0.02))
        par = areal_parameters(HeightMap(0.01 * x + 1.0, (0.01, 0.02)))
        assert par.sdq == pytest.approx(0.01, rel=1e-9)
        assert par.sp_mm == pytest.approx(0.01 * 239 * 0.01 / 2, rel=1e-9)


# =========================================================================== NaN


def with_holes(hm, fraction=0.10, seed=3):
    rng = np.random.default_rng(seed)
    z = hm.z_mm.copy()
    z[rng.random(z.shape) < fraction] = np.nan
    return HeightMap(z, hm.pixel_size_mm, hm.meta)


@pytest.fixture(scope="module")
def holed_sinusoid_params():
    # 1000 rows: 900 000 valid pixels after 10 % random holes
    return areal_parameters(with_holes(sinusoid_map(rows=1000)))


class TestNaN:
    @pytest.mark.parametrize("name", list(sinusoid_truth()))
    def test_sinusoid_with_random_nan(self, name, holed_sinusoid_params):
        # 10 % random invalid pixels are dropped, not zeroed. Random (phase-blind)
        # removal leaves every statistic unbiased but adds sampling noise. Over 20 seeds
        # at 900 000 pixels its sd is ≤ 0.05 % for all parameters but Vmp, whose value
        # is a small cap (0.3 % of A·area) carried by the top 10 % of the pixels: sd
        # 0.24 %. The 0.5 % target is kept for all; Vmp gets 1 % (about 4 sd).
        tol = 0.01 if name == "vmp_mm3_per_mm2" else TARGET
        got = getattr(holed_sinusoid_params, name)
        assert rel_err(got, sinusoid_truth()[name]) < tol

    def test_counts(self):
        hm = with_holes(sinusoid_map())
        par = areal_parameters(hm)
        assert par.n_pixels == int(hm.mask.sum())
        # Sdr's cells need four valid corners: (1 − 0.1)⁴ = 66 % of them
        m = hm.mask
        cells = m[:-1, :-1] & m[:-1, 1:] & m[1:, :-1] & m[1:, 1:]
        assert par.n_cells == int(cells.sum())
        assert par.n_cells == pytest.approx(0.9**4 * (W - 1) * (H - 1), rel=0.01)

    def test_nan_pixel_never_enters(self):
        # a NaN hole and the same map with the hole cropped away agree exactly on the
        # height parameters
        hm = sinusoid_map()
        z = hm.z_mm.copy()
        z[:50] = np.nan
        a = areal_parameters(HeightMap(z, hm.pixel_size_mm))
        b = areal_parameters(HeightMap(hm.z_mm[50:], hm.pixel_size_mm))
        names = ("sa_mm", "sq_mm", "sp_mm", "sv_mm", "ssk", "sku", "sk_mm", "vmp_mm3_per_mm2")
        for name in names:
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-12, abs=1e-15)

    def test_all_nan_raises(self):
        hm = HeightMap(np.full((10, 10), np.nan), (0.01, 0.01))
        for fn in (areal_parameters, material_ratio_curve):
            with pytest.raises(InputError, match="no valid pixels"):
                fn(hm)
        with pytest.raises(InputError, match="no valid pixels"):
            material_ratio(hm, 0.0)
        with pytest.raises(InputError, match="no valid pixels"):
            height_at_material_ratio(hm, 0.5)


# =========================================================================== dtype


class TestDtype:
    @pytest.mark.parametrize("name", list(sinusoid_truth()))
    def test_float32_input(self, name):
        # float32 heights of ~1 mm carry 6e-8 mm rounding: 1e-5 of A, far inside 0.5 %
        hm = sinusoid_map(np.float32)
        assert hm.z_mm.dtype == np.float32
        par = areal_parameters(hm)
        assert isinstance(par.sa_mm, float)
        assert rel_err(getattr(par, name), sinusoid_truth()[name]) < TARGET

    def test_input_not_mutated(self):
        hm = sinusoid_map()
        before = hm.z_mm.copy()
        areal_parameters(hm)
        np.testing.assert_array_equal(hm.z_mm, before)


# =========================================================================== invalid


class TestInvalid:
    def test_not_a_heightmap(self):
        with pytest.raises(InputError, match="HeightMap"):
            areal_parameters(np.zeros((5, 5)))  # type: ignore[arg-type]

    @pytest.mark.parametrize("mr", [-0.1, 1.5, float("nan")])
    def test_material_ratio_out_of_range(self, mr):
        with pytest.raises(InputError, match=r"in \[0, 1\]"):
            height_at_material_ratio(sinusoid_map(), mr)

    def test_p_not_below_q(self):
        with pytest.raises(InputError, match="p_mr` must be smaller than `q_mr"):
            areal_parameters(sinusoid_map(), p_mr=0.8, q_mr=0.1)

    def test_percent_instead_of_fraction(self):
        with pytest.raises(InputError, match="not %"):
            areal_parameters(sinusoid_map(), q_mr=80)

    def test_non_finite_height(self):
        with pytest.raises(InputError, match="c_mm"):
            material_ratio(sinusoid_map(), float("nan"))

    def test_too_small_for_gradients(self):
        with pytest.raises(InputError, match="at least 2 × 2"):
            areal_parameters(HeightMap(np.zeros((1, 10)), (0.01, 0.01)))
        z = np.full((5, 5), np.nan)
        z[::2, ::2] = 0.0  # isolated pixels: no valid neighbour
        with pytest.raises(InputError, match="no pair of valid neighbouring pixels along x"):
            areal_parameters(HeightMap(z, (0.01, 0.01)))
        z = np.full((5, 5), np.nan)
        z[2, :] = 0.0
        z[:, 2] = 0.0  # a cross: pairs along x and y, but no cell with four valid corners
        with pytest.raises(InputError, match="no grid cell has four valid corners"):
            areal_parameters(HeightMap(z, (0.01, 0.01)))


# =========================================================================== edge values


class TestEdgeValues:
    def test_flat_map(self):
        # Sq = 0: Ssk and Sku are undefined and say so with NaN; the rest is 0
        par = areal_parameters(HeightMap(np.full((10, 10), 4.2), (0.01, 0.01)))
        assert par.sa_mm == par.sq_mm == par.sz_mm == par.sk_mm == par.sdq == 0.0
        assert math.isnan(par.ssk) and math.isnan(par.sku)
        assert par.spk_mm == par.svk_mm == 0.0

    def test_single_spike(self):
        z = np.zeros((21, 21))
        z[10, 10] = 1.0
        par = areal_parameters(HeightMap(z, (0.01, 0.01)))
        n = z.size
        assert par.sp_mm == pytest.approx(1 - 1 / n)
        assert par.sv_mm == pytest.approx(1 / n)
        assert par.sz_mm == pytest.approx(1.0)


# =========================================================================== filter state


class TestFilterState:
    def test_state_from_meta(self):
        hm = sinusoid_map()
        sl = l_filter(s_filter(hm, 0.01), 0.8)
        assert areal_parameters(sl).filter_state == "S=0.01 mm L=0.8 mm"
        assert areal_parameters(s_filter(hm, 0.01)).filter_state == "S=0.01 mm"

    def test_l_filtered_sinusoid(self):
        # an L-filter at λc = λ/2 passes 1 − exp(−π (α λc / λ)²) = 1 − 2^(−1/4) of the
        # sinusoid: Sz scales by it on the pixels at least λc from the edge
        hm = sinusoid_map()
        out = l_filter(hm, LAM / 2)
        gain = 1 - 2 ** (-1 / 4)
        margin = math.ceil(LAM / 2 / DX)
        interior = HeightMap(out.z_mm[:, margin : W - margin], (DX, DX), out.meta)
        par = areal_parameters(interior)
        assert par.filter_state == f"L={LAM / 2:g} mm"
        assert par.sz_mm == pytest.approx(gain * 2 * A, rel=1e-3)
