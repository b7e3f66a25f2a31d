"""Tests of the colour ring light's fast path, calibration, sector mode and samples.

Truth: the seed's own thin-lens numbers, analytic samples (lumiform.sim.parts),
the point-emitter renderer with its known settings (the calibration starts from
a different nominal design and must find them), and the forward model.
"""

import numpy as np
import pytest

from lumiform._grid import grid_mm
from lumiform.calibrate.colorring import calibrate_ring, calibrate_sectors
from lumiform.colorring import ColorRingRig, forward_model, thinlens
from lumiform.colorring.reconstruct import part_footprint, reconstruct_ring
from lumiform.colorring.sectors import reconstruct_sectors, solve_sectors
from lumiform.colorring.table import build_ring_table, invert_table
from lumiform.errors import CalibrationError, InputError
from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.colorring import (
    BAYER_CROSSTALK,
    ColorRingLight,
    render_color_ring,
    render_color_sectors,
    ring_part,
)
from lumiform.sim.parts import SEED_SAMPLES, Frustum, SphereCap, render_truth

# the simulator's rig: not the nominal design the calibration starts from
TRUE_RIG = ColorRingRig(
    ring_radius_mm=(21.0, 34.0, 51.5), ring_height_mm=(58.0, 36.5, 14.0), gains=(0.7, 0.6, 0.75)
)
SHAPE = (60, 80)
PIX = (0.3, 0.3)  # the seed's 24 x 18 mm field of view
BALL = SphereCap(8.0, 6.0)  # calibration sphere: tilts up to 75°


def _cam(shape, px):
    return OrthographicCamera(shape[1], shape[0], px, bit_depth=12)


def _capture(part, shape=SHAPE, px=PIX, seed=0, light=None):
    img, truth = render_color_ring(
        part,
        light=light or ColorRingLight(rig=TRUE_RIG),
        shape=shape,
        pixel_size_mm=px,
        crosstalk=BAYER_CROSSTALK,
        camera=_cam(shape, px),
        seed=seed,
    )
    return img / 4095.0, truth


@pytest.fixture(scope="module")
def calibration():
    plate, _ = _capture("plate", seed=1)
    ball, _ = _capture(BALL, seed=2)
    return calibrate_ring(
        plate, ball, nominal=ColorRingRig(), pixel_size_mm=PIX, plate_height_mm=2.0, sphere=BALL
    )


def _rel_rms(z, truth):
    m = truth.mask & np.isfinite(z)
    span = truth.height_mm.max() - truth.height_mm.min()
    return 100 * np.sqrt(np.mean((z - truth.height_mm)[m] ** 2)) / span


# ------------------------------------------------------------------ thin lens (Eqs. 1-2)


def test_thin_lens_on_the_seeds_numbers():
    # h = H - f d / (d - f) = 285.4 - 28.4 * 31.6 / 3.2 = 4.95 mm (by hand)
    h = thinlens.focus_height_mm(285.4, 31.6, 28.4)
    assert h == pytest.approx(285.4 - 28.4 * 31.6 / 3.2, abs=1e-12)
    assert h == pytest.approx(4.95, abs=1e-9)
    # Eq. 1 holds at that height
    assert thinlens.focal_length_mm(285.4 - h, 31.6) == pytest.approx(28.4, rel=1e-12)
    assert thinlens.magnification(285.4 - h, 31.6) == pytest.approx(31.6 / 280.45, rel=1e-12)
    with pytest.raises(InputError, match="exceed"):
        thinlens.focus_height_mm(285.4, 20.0, 28.4)


# ------------------------------------------------------------------ the seed's samples


@pytest.mark.parametrize("name", sorted(SEED_SAMPLES))
def test_seed_samples_normals_match_heights(name):
    part = ring_part(name)
    truth = render_truth(part, (180, 240), (0.1, 0.1))
    dz_dr, dz_dc = np.gradient(truth.height_mm)
    nz = truth.normals[..., 2]
    p, q = -truth.normals[..., 0] / nz, -truth.normals[..., 1] / nz
    err = np.hypot(dz_dc / 0.1 - p, -dz_dr / 0.1 - q)[truth.mask]
    # central differences on the smooth parts; kinks (rims, edges) are the few outliers
    assert np.median(err) < 1e-3
    w, ln, top = part.size_mm
    assert w <= 24 and ln <= 18  # the seed's field of view
    extreme = truth.height_mm.min() if top < 0 else truth.height_mm.max()
    assert extreme == pytest.approx(top, abs=0.01)
    with pytest.raises(InputError, match="unknown part"):
        ring_part("teapot")


# ------------------------------------------------------------------ lookup table


def test_table_inversion_matches_forward_model():
    rig = ColorRingRig()
    table = build_ring_table(rig, rho_max_mm=15.0)
    rng = np.random.default_rng(0)
    h, t, r = rng.uniform(-4, 8, 500), rng.uniform(-0.6, 1.2, 500), rng.uniform(3, 15, 500)
    obs = forward_model(h, t, r, rig=rig)
    tilt, cost, _ = invert_table(obs, r, h, table=table)
    # interpolation of the 0.25 mm x 1 mm x 0.5° table, measured: max 0.06°, median
    # 0.003°; stated: max 0.1°, median 0.01°
    err = np.degrees(np.abs(tilt - t))
    assert np.max(err) < 0.1 and np.median(err) < 0.01
    assert np.max(cost) < 1e-5  # measured 5e-6 (unit-gain units)
    with pytest.raises(InputError, match="beyond the table"):
        invert_table(obs, r + 10, h, table=table)


# ------------------------------------------------------------------ calibration


def test_calibrate_ring_recovers_the_simulators_rig(calibration):
    cal = calibration
    # from 12-bit captures with shot noise (full well 10 000 e): stated tolerances
    np.testing.assert_allclose(cal.rig.ring_radius_mm, TRUE_RIG.ring_radius_mm, atol=0.8)
    np.testing.assert_allclose(cal.rig.ring_height_mm, TRUE_RIG.ring_height_mm, atol=0.8)
    true_inc = np.degrees(np.arctan2(TRUE_RIG.ring_height_mm, TRUE_RIG.ring_radius_mm))
    np.testing.assert_allclose(cal.incident_deg, true_inc, atol=0.5)
    np.testing.assert_allclose(cal.rig.gains, TRUE_RIG.gains, rtol=0.01)
    np.testing.assert_allclose(cal.rig.crosstalk, BAYER_CROSSTALK, atol=0.03)
    assert cal.residual_rms < 0.02
    # the nominal design is > 1 mm off: the fit moved
    assert np.max(np.abs(np.subtract(cal.rig.ring_radius_mm, (20, 35, 50)))) > 0.5


def test_calibrate_ring_bad_input():
    plate, _ = _capture("plate", seed=1)
    with pytest.raises(InputError, match="colour image"):
        calibrate_ring(
            plate[..., 0], plate, nominal=ColorRingRig(), pixel_size_mm=PIX,
            plate_height_mm=2.0, sphere=BALL,
        )  # fmt: skip
    with pytest.raises(CalibrationError, match="usable pixels"):
        calibrate_ring(
            plate * 0, plate * 0, nominal=ColorRingRig(), pixel_size_mm=PIX,
            plate_height_mm=2.0, sphere=BALL,
        )  # fmt: skip


# ------------------------------------------------------------------ reconstruction


def test_fast_and_pixel_solvers_on_rendered_cap(calibration):
    img, truth = _capture("seed-convex", seed=3)
    fast = reconstruct_ring(img, calibration=calibration, pixel_size_mm=PIX, footprint=truth.mask)
    pixel = reconstruct_ring(
        img, calibration=calibration, pixel_size_mm=PIX, footprint=truth.mask, solver="pixel"
    )
    e_fast, e_pixel = _rel_rms(fast.height_mm, truth), _rel_rms(pixel.height_mm, truth)
    # at 0.3 mm pixels the contour (known to half a pixel on a 41° rim) limits the
    # fast path: measured 2.2 %. The per-pixel joint (h, θ) solve couples its noisy
    # height into the tilt: measured 5.7 %. Stated: fast < 3.5 %, never worse than
    # the per-pixel path by more than 0.5 points
    assert e_fast < 3.5 and e_pixel < 8.0
    assert e_fast < e_pixel + 0.5
    # the footprint found from the tilt is the part's
    auto = reconstruct_ring(img, calibration=calibration, pixel_size_mm=PIX)
    iou = (auto.footprint & truth.mask).sum() / (auto.footprint | truth.mask).sum()
    assert iou > 0.95
    assert _rel_rms(auto.height_mm, truth) < 3.5


def test_invalid_pixels_get_no_height(calibration):
    # a strongly specular surface (lobe cos^60) and a 78° cone flank the rings cannot
    # reach: flagged invalid (misfit, dark), given NaN, never a height
    shiny = ColorRingLight(rig=TRUE_RIG, lobe_exponent=60.0)
    img, truth = _capture("seed-convex", seed=4, light=shiny)
    rec = reconstruct_ring(img, calibration=calibration, pixel_size_mm=PIX, footprint=truth.mask)
    bad = truth.mask & ~rec.valid
    assert bad.sum() > 0.5 * truth.mask.sum()
    assert np.all(np.isnan(rec.height_mm[bad]))
    steep = Frustum(6.0, 5.0, 4.7)  # flank at 78°
    img, truth = _capture(steep, seed=5)
    rec = reconstruct_ring(img, calibration=calibration, pixel_size_mm=PIX, footprint=truth.mask)
    x, y = grid_mm(SHAPE, PIX)
    flank = truth.mask & (np.hypot(x, y) > 5.0)
    assert flank.sum() > 20
    assert np.mean(rec.valid[flank]) < 0.05
    assert np.all(np.isnan(rec.height_mm[flank & ~rec.valid]))


def test_reconstruct_ring_bad_input(calibration):
    img, _ = _capture("seed-convex", seed=3)
    with pytest.raises(InputError, match="gray image"):
        reconstruct_ring(img[..., 1], calibration=calibration, pixel_size_mm=PIX)
    with pytest.raises(CalibrationError, match="no ring calibration"):
        reconstruct_ring(img, calibration=None, pixel_size_mm=PIX)
    with pytest.raises(CalibrationError, match="does not match the ring calibration"):
        reconstruct_ring(img, calibration=calibration, pixel_size_mm=(0.25, 0.25))
    with pytest.raises(CalibrationError, match="does not match"):
        reconstruct_ring(img[:50], calibration=calibration, pixel_size_mm=PIX)
    sat = img.copy()
    sat[..., 0] = 1.0
    with pytest.raises(InputError, match="red channel is saturated"):
        reconstruct_ring(sat, calibration=calibration, pixel_size_mm=PIX)
    with pytest.raises(InputError, match="solver"):
        reconstruct_ring(img, calibration=calibration, pixel_size_mm=PIX, solver="lut")
    with pytest.raises(InputError, match="crosstalk"):
        ColorRingRig(crosstalk=((1, 1, 0), (1, 1, 0), (0, 0, 1)))


def test_part_footprint_fills_flat_top():
    r = np.hypot(*np.indices((40, 40)) - 19.5)
    t = np.where(r < 12, 0.4, 0.0)
    t[r < 6] = 0.0  # a flat top inside the contour
    fp = part_footprint(t, np.ones((40, 40), bool))
    assert fp[r < 11].all() and not fp[r > 13].any()


# ------------------------------------------------------------------ sector / colour-light mode


def test_sectors_full_normals_and_sim_slot():
    shape, px = (180, 240), (0.1, 0.1)
    kw = dict(
        shape=shape, pixel_size_mm=px, crosstalk=BAYER_CROSSTALK, camera=_cam(shape, px),
        powers=(0.85, 0.7, 0.9),
    )  # fmt: skip
    ball, _ = render_color_sectors(BALL, seed=2, **kw)
    cal = calibrate_sectors(ball / 4095.0, sphere=BALL, pixel_size_mm=px)
    assert cal.residual_rms < 0.03
    img, truth = render_color_sectors("sim-slot", seed=3, **kw)
    res = solve_sectors(img / 4095.0, calibration=cal)
    ang = np.degrees(np.arccos(np.clip(np.sum(res.normals * truth.normals, -1), -1, 1)))
    # the walls face five directions: full normals; per-pixel noise, measured median 1.4°
    assert np.median(ang[res.valid]) < 2.5
    z = reconstruct_sectors(img / 4095.0, calibration=cal, pixel_size_mm=px)
    assert _rel_rms(z, truth) < 2.0  # measured 0.8 % at 0.075 mm, 4.7 % at 0.2 mm
    with pytest.raises(CalibrationError, match="no colour-light calibration"):
        solve_sectors(img, calibration=None)
    with pytest.raises(CalibrationError, match="field"):
        solve_sectors(img[:60], calibration=cal)


def test_sim_slot_by_eikonal_not_polar():
    # a pocket whose walls face x, y and a diagonal: the ring's tilt estimate is the
    # tilt's magnitude (to 1° at 45° off the radial plane), so the eikonal solve
    # |∇h| = tan|θ| from the contour recovers it where the radial integration cannot
    shape, px = (90, 120), (0.2, 0.2)
    plate, _ = _capture("plate", shape=shape, px=px, seed=1)
    ball, _ = _capture(BALL, shape=shape, px=px, seed=2)
    cal = calibrate_ring(
        plate, ball, nominal=ColorRingRig(), pixel_size_mm=px, plate_height_mm=2.0, sphere=BALL
    )
    img, truth = _capture("sim-slot", shape=shape, px=px, seed=6)
    kw = dict(calibration=cal, pixel_size_mm=px, footprint=truth.mask)
    polar = reconstruct_ring(img, integration="polar", **kw)
    eik = reconstruct_ring(img, integration="eikonal", sense="concave", **kw)
    auto = reconstruct_ring(img, **kw)
    # measured: polar 27 %, eikonal 3.0 % at 0.15 mm pixels (walls 10 px wide), 6.6 %
    # here at 0.2 mm (7 px); at the seed's 0.0234 mm see the benchmark. The default
    # (issue 18) chooses the concave eikonal candidate by the image misfit
    assert _rel_rms(polar.height_mm, truth) > 15.0
    assert _rel_rms(eik.height_mm, truth) < 9.0
    assert np.nanmin(eik.height_mm) < -0.8
    assert auto.integration.startswith("eikonal-concave")
    assert _rel_rms(auto.height_mm, truth) < 9.0
    with pytest.raises(InputError, match="sense"):
        reconstruct_ring(img, sense="concave", **kw)


def test_eikonal_fallback_on_true_cap_tilt():
    # without scikit-fmm the fast-sweeping solve: same tolerances as the skfmm test
    # (tests/test_colorring.py): peak within 0.25 mm, RMS < 0.15 mm (measured 0.18, 0.11)
    from lumiform.colorring import height_from_tilt

    truth = render_truth(SphereCap(12.0, 3.0), SHAPE, PIX)
    tilt = np.arcsin(np.clip(np.hypot(truth.normals[..., 0], truth.normals[..., 1]), 0, 1))
    z = height_from_tilt(tilt, mask=truth.mask, pixel_size_mm=PIX, method="eikonal")
    assert abs(z.max() - 3.0) < 0.25
    assert np.sqrt(np.mean((z - truth.height_mm)[truth.mask] ** 2)) < 0.15
    dip = height_from_tilt(
        tilt, mask=truth.mask, pixel_size_mm=PIX, method="eikonal", sense="concave"
    )
    np.testing.assert_allclose(dip, -z)
