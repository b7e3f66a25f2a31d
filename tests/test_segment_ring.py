"""Calibration of the segmented ring (lumiform.calibrate.segment_ring) on simulated captures.

Truth: the simulated SL-120W's geometry (annulus 60–86 mm at 100 mm, centred,
level, four 90° segments, Lambertian LEDs of equal intensity), which the
calibration never sees: it reads only the chrome-sphere and flat-target images
a plant would capture (``simulate_ps_scan(..., near_light_calibration=True)``).
240 × 240 pixels of 1/3 mm: a 37 px sphere, coarse but fast.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import sim
from lumiform.calibrate import (
    SegmentRingCalibration,
    calibrate_segment_ring,
    fit_ring_geometry,
    sphere_arcs,
)
from lumiform.errors import CalibrationError, InputError
from lumiform.photometric.lightmodel import SegmentedRing

N = 240
PX = 80.0 / N


@pytest.fixture(scope="module")
def captures():
    camera = sim.OrthographicCamera(N, N, (PX, PX), bit_depth=12)
    rig = sim.PhotometricRig(camera=camera, ring=sim.RingLight(mode="near"), supersample=1)
    scan = sim.simulate_ps_scan("pyramid-20", rig=rig, seed=1)
    roles = ["chrome_sphere"] + [f"chrome_sphere_{i}" for i in range(1, 6)]
    spheres = [scan.frames[r] for r in roles]
    supports = [scan.meta["calibration"]["chrome_sphere"]["support_mm"][r] for r in roles]
    flats = [scan.frames["flat_target"], scan.frames["flat_target_1"]]
    return spheres, supports, flats


def calibrate(captures, supports=None):
    spheres, recorded, flats = captures
    return calibrate_segment_ring(
        spheres,
        flats,
        pixel_size_mm=PX,
        sphere_radius_mm=12.5,
        sphere_supports_mm=recorded if supports is None else supports,
        flat_heights_mm=[0.0, sim.FLAT_RAISED_MM],
        flat_exposure_scales=[1.0, 0.5],
    )


@pytest.mark.slow
class TestCalibrateSegmentRing:
    def test_geometry_matches_the_simulated_ring(self, captures):
        # Tolerances from the sphere's size: a 0.1 px outline error on a 37 px
        # sphere moves a mirror ray by ~0.3 mm at the ring. Measured: height
        # 99.79 mm, radii 59.73 / 85.78 mm, centre within 0.011 mm, tilt 0.013°,
        # edges within 0.09° of the quarters, edge RMS 0.66 mm.
        cal = calibrate(captures)
        assert isinstance(cal, SegmentRingCalibration)
        ring = cal.ring
        assert ring.height_mm == pytest.approx(100.0, abs=0.5)
        assert ring.inner_radius_mm == pytest.approx(60.0, abs=0.5)
        assert ring.outer_radius_mm == pytest.approx(86.0, abs=0.5)
        np.testing.assert_allclose(ring.center_mm, 0.0, atol=0.1)
        np.testing.assert_allclose(ring.tilt_deg, 0.0, atol=0.05)
        quarters = np.array([(k * 90 - 45, k * 90 + 45) for k in range(4)])
        np.testing.assert_allclose(ring.segment_edges_deg, quarters, atol=0.2)
        assert 0 < cal.edge_rms_mm < 1.0 and cal.edge_points > 500
        np.testing.assert_allclose(
            cal.sphere_centers_mm[:, :2][1:5],
            [(20, 20), (-20, 20), (-20, -20), (20, -20)],
            atol=0.05,
        )
        assert cal.sphere_centers_mm[5, 2] == pytest.approx(12.5 + sim.SPHERE_SPACER_MM)

    def test_radiance_matches_the_simulated_leds(self, captures):
        # equal Lambertian LEDs: φ equal, μ ≈ 1 (measured 0.995); the flats' block
        # means fit to 0.4 % RMS (camera noise over a block)
        ring = calibrate(captures).ring
        np.testing.assert_allclose(ring.intensities, 1.0, atol=0.01)
        assert ring.anisotropy == pytest.approx(1.0, abs=0.1)

    def test_supports_off_move_the_ring_with_them(self, captures):
        # every support recorded 0.5 mm too high: the rays start 0.5 mm too high,
        # so the ring comes out about 0.5 mm high
        right = calibrate(captures).ring
        wrong = calibrate(captures, supports=[s + 0.5 for s in captures[1]]).ring
        assert wrong.height_mm - right.height_mm == pytest.approx(0.5, abs=0.2)


def test_sphere_arcs_outline_each_segment(captures):
    spheres, _supports, _ = captures
    arcs = sphere_arcs(spheres[1], pixel_size_mm=PX, sphere_radius_mm=12.5)
    assert arcs.center_mm[:2] == pytest.approx((20.0, 20.0), abs=0.05)
    assert len(arcs.points_mm) == len(arcs.rays) == 4
    for points, rays in zip(arcs.points_mm, arcs.rays, strict=True):
        assert points.shape == rays.shape and points.shape[0] > 30
        np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0)
        np.testing.assert_allclose(np.linalg.norm(points - arcs.center_mm, axis=1), 12.5)


def test_invalid_inputs(captures):
    spheres, _supports, flats = captures
    with pytest.raises(CalibrationError, match=r"sphere capture 0: the sphere is imaged"):
        calibrate_segment_ring(
            spheres, flats, pixel_size_mm=PX, sphere_radius_mm=20.0, flat_heights_mm=[0, 30]
        )
    with pytest.raises(InputError, match=r"`sphere_supports_mm` must give one height per"):
        calibrate_segment_ring(
            spheres,
            flats,
            pixel_size_mm=PX,
            sphere_radius_mm=12.5,
            sphere_supports_mm=[0.0],
            flat_heights_mm=[0, 30],
        )
    arcs = sphere_arcs(spheres[0], pixel_size_mm=PX, sphere_radius_mm=12.5)
    with pytest.raises(InputError, match=r"the sphere at 2 or more places; got 1"):
        fit_ring_geometry([arcs], SegmentedRing())
    dark = np.zeros_like(spheres[0])
    with pytest.raises(CalibrationError, match="cannot find the sphere"):
        sphere_arcs(dark, pixel_size_mm=PX, sphere_radius_mm=12.5)
