"""Issue 18: the colour ring on faceted parts, sign ambiguity and mis-calibration.

Truth: analytic parts (lumiform.sim.parts) rendered by the point-LED renderer on
a rig built apart from the simulator's default (radii and heights a few mm off
the nominal design, a 3-CCD crosstalk), with seeded Gaussian noise. The tests
give the rig's true geometry as the calibration (its fit is tested in
test_colorring_fast.py) unless they test the calibration itself. Images are
small (90 x 120 px at 0.2 mm), so the tolerances are those of 0.2 mm pixels;
the seed's 1024 x 768 is in benchmarks/color_ring.py.
"""

from dataclasses import replace

import numpy as np
import pytest

from lumiform._grid import grid_mm
from lumiform.calibrate.colorring import calibrate_ring
from lumiform.colorring import (
    ColorRingRig,
    RingCalibration,
    forward_model,
    forward_model_3d,
    height_from_tilt,
    part_outline,
    reconstruct_ring,
    refine_directions,
)
from lumiform.colorring.reconstruct import _vote_signs
from lumiform.errors import InputError
from lumiform.sim.colorring import ColorRingLight, render_color_ring
from lumiform.sim.parts import (
    Box,
    Frustum,
    RadialRipple,
    SimSlot,
    SphereCap,
    TruncatedPyramid,
    render_truth,
)

RIG = ColorRingRig(
    ring_radius_mm=(18.5, 37.0, 47.5), ring_height_mm=(63.0, 32.5, 17.0), gains=(0.78, 0.66, 0.72)
)
CCD3 = ((0.95, 0.04, 0.01), (0.035, 0.93, 0.035), (0.01, 0.05, 0.94))
SHAPE, PIX = (90, 120), (0.2, 0.2)
PYRAMID = TruncatedPyramid(7.0, 3.0, 3.0)
SLOT = SimSlot(13.0, 9.0, 1.2, wall_deg=45.0)


def _render(part, seed, noise=0.005, shape=SHAPE, px=PIX):
    light = ColorRingLight(rig=RIG, emitters_per_ring=60)
    img, truth = render_color_ring(
        part, light=light, shape=shape, pixel_size_mm=px, crosstalk=CCD3
    )
    img = img + np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(np.round(img * 65535) / 65535, 0.0, 1.0), truth


def _cal(rig=RIG, shape=SHAPE, px=PIX):
    rig = replace(rig, crosstalk=CCD3)
    return RingCalibration(rig, px, shape, (73.6, 41.3, 19.7), 0.0, 0)


def _rms_pct(z, truth):
    span = float(np.ptp(truth.height_mm))
    m = truth.mask & np.isfinite(z)
    return 100 * float(np.sqrt(np.mean((z - truth.height_mm)[m] ** 2))) / span


def test_forward_model_3d_matches_the_renderer_off_the_radial_plane():
    rng = np.random.default_rng(0)
    n = 300
    h, rho = rng.uniform(-3, 4, n), rng.uniform(0, 14, n)
    tau, psi = np.radians(rng.uniform(0, 60, n)), rng.uniform(-np.pi, np.pi, n)
    g = forward_model_3d(h, tau, psi, rho, rig=RIG)
    light = ColorRingLight(rig=RIG, emitters_per_ring=3000)
    normal = np.stack([np.sin(tau) * np.cos(psi), np.sin(tau) * np.sin(psi), np.cos(tau)], 1)
    rendered = light.signal(np.stack([rho, np.zeros(n), h], 1), normal)
    # 3000 LEDs against the continuous ring, 16-node Gauss–Legendre per half arc
    assert np.abs(g - rendered).max() < 1e-6
    # in the radial plane it is the radial model, and it is even in ψ
    assert np.allclose(
        forward_model_3d(h, tau, 0.0, rho, rig=RIG), forward_model(h, tau, rho, rig=RIG)
    )
    assert np.allclose(
        forward_model_3d(h, tau, np.pi, rho, rig=RIG), forward_model(h, -tau, rho, rig=RIG)
    )
    assert np.allclose(
        forward_model_3d(h, tau, psi, rho, rig=RIG), forward_model_3d(h, tau, -psi, rho, rig=RIG)
    )
    with pytest.raises(InputError, match="azimuth"):
        forward_model_3d(h, tau, np.zeros(3), rho, rig=RIG)


def test_poisson_height_on_true_tilt_of_a_faceted_part():
    # the magnitude of the true tilt with the sign of its radial component: what the
    # ring measures. Polar integration reads it along radial lines (measured 11.6 %
    # RMS here); the eikonal solve + one direction iteration: 1.36 % at 0.2 mm pixels
    # (0.34 % at 0.075 mm, the contour is known to half a pixel)
    truth = render_truth(PYRAMID, SHAPE, PIX)
    x, y = grid_mm(SHAPE, PIX)
    n = truth.normals
    radial = (n[..., 0] * x + n[..., 1] * y) / np.maximum(np.hypot(x, y), 1e-9)
    tilt = np.where(radial < 0, -1, 1) * np.arccos(n[..., 2])
    polar = height_from_tilt(tilt, mask=truth.mask, pixel_size_mm=PIX)
    eik = height_from_tilt(tilt, mask=truth.mask, pixel_size_mm=PIX, method="eikonal")
    refined = refine_directions(eik, tilt, mask=truth.mask, pixel_size_mm=PIX)
    assert _rms_pct(polar, truth) > 8.0
    assert _rms_pct(refined, truth) < 2.0
    with pytest.raises(InputError, match="sense"):
        height_from_tilt(
            tilt, mask=truth.mask, pixel_size_mm=PIX, method="poisson", sense="concave"
        )
    with pytest.raises(InputError, match="iterations"):
        refine_directions(eik, tilt, mask=truth.mask, pixel_size_mm=PIX, iterations=-1)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("part", "chosen", "tol"),
    [
        (PYRAMID, "eikonal-convex", 1.5),
        (SLOT, "eikonal-concave", 6.0),  # 45° walls 6 px wide: measured 4.6 %
        (RadialRipple(7.0, 1.0), "poisson", 1.0),
        (SphereCap(10.0, 2.5), None, 0.6),
    ],
)
def test_auto_integration_suits_the_part(part, chosen, tol):
    img, truth = _render(part, seed=3)
    rec = reconstruct_ring(img, calibration=_cal(), pixel_size_mm=PIX, footprint=truth.mask)
    if chosen is not None:  # as it is or refined by a direction iteration
        assert rec.integration.startswith(chosen), rec.integration_misfit
    assert set(rec.integration_misfit) == {
        "poisson",
        "eikonal-convex-refined",
        "eikonal-concave-refined",
    }
    assert _rms_pct(rec.height_mm, truth) < tol


def test_sign_vote_outvotes_a_cluster_of_wrong_signs():
    # a cone (tilt +0.4 rad) with strong evidence everywhere but a 2 x 3 px cluster of
    # confidently wrong signs, and a weak-evidence disc on the axis: all take the sign +
    r = np.hypot(*(np.indices((41, 41)) - 20.0))
    tilt = np.where(r < 18, 0.4, np.nan)
    valid = np.isfinite(tilt)
    evidence = np.where(r < 4, 0.05, 20.0)
    tilt[10:12, 20:23] = -0.4
    out = _vote_signs(tilt, valid, evidence)
    assert np.all(out[valid] > 0)
    # a real sign change (a trough) is kept: the outer ring leans toward the axis
    tilt2 = np.where(r < 10, 0.4, np.where(r < 18, -0.4, np.nan))
    out2 = _vote_signs(tilt2, np.isfinite(tilt2), np.where(r < 3, 0.05, 20.0))
    assert np.all(out2[(r > 1) & (r < 9)] > 0) and np.all(out2[(r > 11) & (r < 17)] < 0)


@pytest.mark.slow
def test_no_streak_on_a_cone_at_one_percent_noise():
    cone = Frustum(7.0, 0.0, 3.0)
    img, truth = _render(cone, seed=7, noise=0.01)
    rec = reconstruct_ring(img, calibration=_cal(), pixel_size_mm=PIX, footprint=truth.mask)
    row = SHAPE[0] // 2
    m = truth.mask[row] & np.isfinite(rec.height_mm[row])
    worst = np.max(np.abs(rec.height_mm[row] - truth.height_mm[row])[m]) / 3.0
    # measured 1.0 % (the old nearest-sign propagation with polar lines: 1.2-6.6 % on
    # the held-out cap and bowl at 0.075 mm, benchmark)
    assert worst < 0.03


@pytest.mark.slow
def test_gain_drift_is_removed_by_the_base_plane():
    img, truth = _render(PYRAMID, seed=5)
    g = np.asarray(RIG.gains)
    drifted = _cal(RIG.with_gains(tuple(g * np.array([1.05, 1.0, 1.0]))))
    kw = dict(calibration=drifted, pixel_size_mm=PIX, footprint=truth.mask)
    fixed = reconstruct_ring(img, refit_gains=False, **kw)
    refit = reconstruct_ring(img, **kw)
    # measured 2.8 % with the drifted gains as they are, at 0.2 mm pixels
    assert _rms_pct(fixed.height_mm, truth) > 2.0
    assert _rms_pct(refit.height_mm, truth) < 1.5
    assert np.allclose(refit.gains, RIG.gains, rtol=0.01)


def test_refit_gains_needs_the_base_in_view():
    img, _ = _render(Box(60.0, 60.0, 1.5), seed=8)
    with pytest.raises(InputError, match="base plane in view"):
        reconstruct_ring(
            img, calibration=_cal(), pixel_size_mm=PIX, footprint=np.ones(SHAPE, bool),
            refit_gains=True,
        )  # fmt: skip
    with pytest.raises(InputError, match="sense"):
        reconstruct_ring(img, calibration=_cal(), pixel_size_mm=PIX, sense="concave")


@pytest.mark.slow
def test_plane_covering_the_field_gets_a_valid_tilt():
    img, _ = _render(Box(60.0, 60.0, 1.5), seed=9)
    rec = reconstruct_ring(
        img, calibration=_cal(), pixel_size_mm=PIX, footprint=np.ones(SHAPE, bool)
    )
    # measured: 99.99 % valid (main before issue 18: 21-26 %, its prior h = 0), the level
    # from the colour 1.50-1.61 mm
    assert rec.valid.mean() > 0.95
    assert np.degrees(np.nanmedian(np.abs(rec.tilt))) < 1.0
    assert abs(rec.base_offset_mm - 1.5) < 0.25


def test_part_outline_with_drifted_gains():
    img, truth = _render(PYRAMID, seed=10)
    g = np.asarray(RIG.gains)
    rig = replace(RIG.with_gains(tuple(g * np.array([1.05, 0.97, 1.0]))), crosstalk=CCD3)
    out = part_outline(img, rig=rig, pixel_size_mm=PIX)
    iou = (out.mask & truth.mask).sum() / (out.mask | truth.mask).sum()
    assert iou > 0.98
    assert np.allclose(out.gains, RIG.gains, rtol=0.01)
    assert 0.4 < out.base_fraction < 0.8


@pytest.mark.slow
def test_calibration_reports_an_unexplained_misfit():
    shape, px = (60, 80), (0.3, 0.3)
    plate, _ = _render(Box(40.0, 30.0, 2.0), seed=11, shape=shape, px=px)
    ball_part = SphereCap(8.0, 6.0)
    ball, _ = _render(ball_part, seed=12, shape=shape, px=px)
    kw = dict(nominal=ColorRingRig(), pixel_size_mm=px, plate_height_mm=2.0)
    good = calibrate_ring(plate, ball, sphere=ball_part, **kw)
    # stated 2 mm lower than it is: unexplained 0.46 % (1 mm: 0.19 %, below the 0.25 %
    # flag at this size; correct: 0.0 %)
    wrong = calibrate_ring(plate, ball, sphere=SphereCap(8.0, 4.0), **kw)
    # noise 0.5 % of full scale = 0.7 % of the mean gain
    assert 0.5 < 100 * good.noise_rms < 0.9
    assert good.ok and good.warning == ""
    assert not wrong.ok and "sizes" in wrong.warning
    assert wrong.excess_rms > good.excess_rms
