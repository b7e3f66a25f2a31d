"""lumiform.photometric.nearlight (near-light photometric stereo) and point-light calibration.

Truth: (1) images rendered here from the LED model of Quéau et al. (2018) written
out independently of the code under test, on an analytic surface; (2) the
simulated near-mode ring rig (arcs of point emitters, inverse-square falloff,
attached and cast shadows per emitter, camera noise) with the analytic pyramid
and cube of ``lumiform.sim``.

The rig scenes use a 240 x 240 camera at 1/3 mm with one sample per pixel (the
same 80 x 80 mm field as the 800 x 800 demo camera at 0.1 mm; 30x faster to
simulate); the ring is calibrated from the scan's own captures. What the
near-light model corrects is the geometry of the ring relative to the field,
which the coarser sampling keeps.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import pipeline, sim
from lumiform._grid import grid_mm
from lumiform.calibrate import calibrate_segment_ring
from lumiform.calibrate.lights import (
    PointLightCalibration,
    calibrate_point_lights,
    light_intensities_from_flat,
    light_positions_from_chrome_spheres,
)
from lumiform.errors import CalibrationError, InputError
from lumiform.measure import level_plane, part_dimensions
from lumiform.photometric.nearlight import NearLightResult, solve_near
from lumiform.pipeline.ps_near import capture_roles
from lumiform.types import HeightMap

N_RING = 240
PX_RING = 80.0 / N_RING


# --------------------------------------------------------------------------- analytic truth


LIGHTS_MM = np.array(
    [[60.0, 0.0, 80.0], [0.0, 60.0, 80.0], [-60.0, 0.0, 80.0], [0.0, -60.0, 80.0]]
)


def bump(shape: tuple[int, int], px: float) -> tuple[np.ndarray, np.ndarray]:
    """A Gaussian bump, 6 mm high, σ = 6 mm: heights (H, W) and unit normals (H, W, 3)."""
    x, y = grid_mm(shape, (px, px))
    z = 6.0 * np.exp(-(x**2 + y**2) / (2 * 6.0**2))
    p, q = -x / 36.0 * z, -y / 36.0 * z  # ∂z/∂x, ∂z/∂y
    n = np.stack([-p, -q, np.ones_like(z)], axis=-1)
    return z, n / np.linalg.norm(n, axis=-1, keepdims=True)


def render_led(z: np.ndarray, n: np.ndarray, px: float, albedo: float = 0.7) -> np.ndarray:
    """Eq. (2.6) of Quéau et al. 2018, Lambertian LEDs facing −z, written out per light."""
    x, y = grid_mm(z.shape, (px, px))
    images = []
    for s in LIGHTS_MM:
        v = np.stack([s[0] - x, s[1] - y, s[2] - z], axis=-1)
        r = np.linalg.norm(v, axis=-1)
        d = v / r[..., None]
        images.append(1e4 * albedo * d[..., 2] * np.clip(np.sum(n * d, -1), 0, None) / r**2)
    return np.stack(images)


@pytest.fixture(scope="module")
def bump_scene() -> tuple[np.ndarray, np.ndarray]:
    z, n = bump((96, 96), 0.5)
    return render_led(z, n, 0.5), z


class TestSolveNearAnalytic:
    def test_smoke_shapes_and_result_type(self, bump_scene):
        images, _z = bump_scene
        res = solve_near(images, LIGHTS_MM, pixel_size_mm=0.5)
        assert isinstance(res, NearLightResult)
        assert res.normals.shape == (96, 96, 3) and res.height_mm.shape == (96, 96)
        assert res.albedo.shape == res.residual.shape == res.valid.shape == (96, 96)
        assert res.valid.all() and not res.normals.flags.writeable

    def test_heights_match_truth(self, bump_scene):
        # Noise-free images of the model itself: the only errors are the
        # integrator's discretisation of a smooth 6 mm bump at 0.5 mm (edge
        # averaged gradients, a few µm) and the base band's constant. Measured:
        # max 0.012 mm; tolerance 0.03 mm.
        images, z = bump_scene
        res = solve_near(images, LIGHTS_MM, pixel_size_mm=0.5, tol_mm=1e-5)
        assert res.converged and res.iterations < 30
        assert np.max(np.abs(res.height_mm - z)) < 0.03
        np.testing.assert_allclose(res.albedo, 0.7e4, rtol=5e-3)

    def test_distant_first_pass_is_worse(self, bump_scene):
        # One alternation solves at the base plane (z = 0): the bump's top is
        # then lit as if 6 mm lower, so its height is off; iterating fixes it.
        images, z = bump_scene
        one = solve_near(images, LIGHTS_MM, pixel_size_mm=0.5, iterations=1)
        assert not one.converged and one.iterations == 1
        full = solve_near(images, LIGHTS_MM, pixel_size_mm=0.5)
        assert np.max(np.abs(one.height_mm - z)) > 5 * np.max(np.abs(full.height_mm - z))

    def test_dtype_float32_kept_and_integers_promoted(self, bump_scene):
        images, _z = bump_scene
        res32 = solve_near(images.astype(np.float32), LIGHTS_MM, pixel_size_mm=0.5)
        assert res32.normals.dtype == res32.albedo.dtype == np.float32
        assert res32.height_mm.dtype == np.float64
        res_u16 = solve_near(np.round(images).astype(np.uint16), LIGHTS_MM, pixel_size_mm=0.5)
        assert res_u16.normals.dtype == np.float64

    def test_input_not_modified_and_intensities_scale_albedo(self, bump_scene):
        images, _z = bump_scene
        before = images.copy()
        res = solve_near(images, LIGHTS_MM, pixel_size_mm=0.5, light_intensities=np.full(4, 2.0))
        np.testing.assert_array_equal(images, before)
        np.testing.assert_allclose(res.albedo, 0.35e4, rtol=5e-3)

    def test_poisson_integration_and_mask(self, bump_scene):
        images, z = bump_scene
        mask = np.ones(z.shape, dtype=bool)
        mask[40:44, 40:44] = False
        res = solve_near(images, LIGHTS_MM, pixel_size_mm=0.5, mask=mask, integration="poisson")
        assert not res.valid[41, 41] and np.isnan(res.height_mm[41, 41])
        assert np.nanmax(np.abs(res.height_mm - z)) < 0.05

    def test_edge_dark_pixels_are_invalid_not_filled(self, bump_scene):
        images, _z = bump_scene
        dark = images.copy()
        dark[:, 10:12, 10:12] = 0.0
        res = solve_near(dark, LIGHTS_MM, pixel_size_mm=0.5)
        assert not res.valid[10:12, 10:12].any()
        assert np.isnan(res.height_mm[10:12, 10:12]).all()

    def test_invalid_too_few_images(self, bump_scene):
        images, _z = bump_scene
        with pytest.raises(InputError, match=r"K >= 3.*got \(2, 96, 96\)"):
            solve_near(images[:2], LIGHTS_MM[:2], pixel_size_mm=0.5)

    def test_invalid_positions_shape(self, bump_scene):
        images, _z = bump_scene
        with pytest.raises(InputError, match=r"`light_positions_mm` must have shape \(4, 3\)"):
            solve_near(images, LIGHTS_MM[:3], pixel_size_mm=0.5)

    def test_invalid_light_below_base_names_it(self, bump_scene):
        images, _z = bump_scene
        low = LIGHTS_MM.copy()
        low[2, 2] = -5.0
        with pytest.raises(InputError, match=r"light 2 .* not above the surface.*base plane"):
            solve_near(images, low, pixel_size_mm=0.5)

    def test_invalid_light_inside_the_part_names_it(self, bump_scene):
        # light 1 at z = 3 mm: above the base but below the 6 mm bump's top
        images, _z = bump_scene
        low = LIGHTS_MM.copy()
        low[1] = (0.0, 20.0, 3.0)
        with pytest.raises(InputError, match=r"light 1 .* surface's top"):
            solve_near(images, low, pixel_size_mm=0.5)

    @pytest.mark.parametrize(
        ("kwargs", "message"),
        [
            ({"integration": "magic"}, r"`integration` must be one of"),
            ({"iterations": 0}, r"`iterations` must be an integer >= 1"),
            ({"tol_mm": 0.0}, r"`tol_mm` must be finite and > 0"),
            ({"light_intensities": [1, 1, -1, 1]}, r"`light_intensities` must be > 0"),
            ({"light_intensities": [1, 1, 1]}, r"`light_intensities` must have shape \(4,\)"),
            ({"led_axis": (0, 0, -2)}, r"`led_axis` must be a unit vector"),
            ({"anisotropy": -1.0}, r"`anisotropy` must be finite and >= 0"),
            ({"base_mask": np.zeros((96, 96), bool)}, r"`base_mask` selects no pixels"),
        ],
    )
    def test_invalid_options(self, bump_scene, kwargs, message):
        images, _z = bump_scene
        with pytest.raises(InputError, match=message):
            solve_near(images, LIGHTS_MM, pixel_size_mm=0.5, **kwargs)

    def test_invalid_nan_image(self, bump_scene):
        images, _z = bump_scene
        bad = images.copy()
        bad[0, 3, 4] = np.nan
        with pytest.raises(InputError, match=r"`images` holds 1 NaN"):
            solve_near(bad, LIGHTS_MM, pixel_size_mm=0.5)


# --------------------------------------------------------------------------- simulated ring


@pytest.fixture(scope="module")
def ring_scene():
    """pyramid-50 on the near ring, 240 × 240 px of 1/3 mm (one sample per pixel: fast)."""
    cam = sim.OrthographicCamera(N_RING, N_RING, (PX_RING, PX_RING), bit_depth=12)
    rig = sim.PhotometricRig(camera=cam, ring=sim.RingLight(mode="near"), supersample=1)
    scan = sim.simulate_ps_scan("pyramid-50", rig=rig, seed=0)
    truth = sim.render_truth("pyramid-50", cam.shape, cam.pixel_size_mm).height_mm
    spheres = [scan.frames[r] for r in capture_roles(scan, "chrome_sphere")]
    supports = list(scan.meta["calibration"]["chrome_sphere"]["support_mm"].values())
    cal = calibrate_segment_ring(
        spheres,
        [scan.frames["flat_target"], scan.frames["flat_target_1"]],
        pixel_size_mm=PX_RING,
        sphere_radius_mm=rig.sphere_radius_mm,
        sphere_supports_mm=supports,
        flat_heights_mm=[0.0, sim.FLAT_RAISED_MM],
        flat_exposure_scales=[1.0, 0.5],
    )
    return rig, scan, spheres, truth, cal.ring


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(a**2)))


def dimension_errors(height_mm: np.ndarray, part: str) -> tuple[float, float, float]:
    hm, _plane = level_plane(HeightMap(height_mm, (PX_RING, PX_RING)))
    d = part_dimensions(hm)
    w, l_, h = sim.PARTS[part].size_mm
    return (
        100 * abs(d.width_mm - w) / w,
        100 * abs(d.length_mm - l_) / l_,
        100 * abs(d.height_mm - h) / h,
    )


@pytest.mark.slow
class TestNearLightRing:
    def test_calibrated_ring_meets_the_targets(self, ring_scene):
        # Issue 20's targets for pyramid-50: width and length within 0.5 %, height
        # within 1 % (the seed on its real rig: 1.17 / 2.08 / 3.22 %). Measured at
        # these 1/3 mm pixels: 0.008 / 0.007 / 0.09 %.
        _rig, scan, _spheres, truth, ring = ring_scene
        res = solve_near(scan.images, ring, pixel_size_mm=PX_RING)
        width, length, height = dimension_errors(res.height_mm, "pyramid-50")
        assert width < 0.5 and length < 0.5 and height < 1.0
        assert rms(res.height_mm - truth) < 0.1
        assert res.iterations == len(res.history) >= 1 and res.shadow_rounds >= 1
        assert res.coarse_iterations == 0  # 240 px: too small for the coarse stage
        assert np.isfinite(res.residual_rms) and res.residual_rms < 30  # ~1.5 % of the signal
        assert res.plateaus == ()

    def test_distant_lights_are_far_off_on_the_near_ring(self, ring_scene):
        _rig, scan, _spheres, truth, _ring = ring_scene
        distant = pipeline.reconstruct_ps(scan, near_light=False)
        assert rms(distant.heightmap.z_mm - truth) > 2.0  # measured ~10 mm

    def test_shadows_matter_on_the_45_degree_pyramid(self, ring_scene):
        # without each LED's attached and cast shadows the 45° faces' dim
        # segment and the soft shadows at the foot bias the height (measured
        # 1.0 % against 0.09 %)
        _rig, scan, _spheres, truth, ring = ring_scene
        plain = solve_near(scan.images, ring, pixel_size_mm=PX_RING, shadows=False)
        full = solve_near(scan.images, ring, pixel_size_mm=PX_RING)
        assert plain.shadow_rounds == 0
        assert rms(full.height_mm - truth) < rms(plain.height_mm - truth)

    def test_point_lights_are_a_worse_model_of_a_segment(self, ring_scene):
        # The segment as one LED at the triangulated point of its reflections:
        # the former model; regression bound on its height RMS (measured ~1 mm).
        _rig, scan, spheres, truth, ring = ring_scene
        positions = light_positions_from_chrome_spheres(
            spheres[:5],
            pixel_size_mm=PX_RING,
            sphere_radius_mm=12.5,  # those on the base
        )
        point = solve_near(scan.images, positions, pixel_size_mm=PX_RING, shadows=False)
        arc = solve_near(scan.images, ring, pixel_size_mm=PX_RING)
        assert rms(arc.height_mm - truth) < 0.5 * rms(point.height_mm - truth)

    def test_model_given_with_point_options_is_an_error(self, ring_scene):
        _rig, scan, _spheres, _truth, ring = ring_scene
        with pytest.raises(InputError, match=r"`light_intensities` apply to point-light"):
            solve_near(scan.images, ring, pixel_size_mm=PX_RING, light_intensities=[1, 1, 1, 1])
        with pytest.raises(InputError, match=r"describes 4 lights but `images` holds 3"):
            solve_near(scan.images[:3], ring, pixel_size_mm=PX_RING)


@pytest.mark.slow
def test_cube_top_is_lifted_by_its_shadows():
    # Normals carry no trace of the cube's walls: integration leaves its top at
    # the base's height, and the plateau search lifts it by its cast shadows.
    # Issue 20's target: height within 1 % (the seed could not measure it).
    # Measured at these 1/3 mm pixels: 0.68 %.
    cam = sim.OrthographicCamera(N_RING, N_RING, (PX_RING, PX_RING), bit_depth=12)
    rig = sim.PhotometricRig(camera=cam, ring=sim.RingLight(mode="near"), supersample=1)
    scan = sim.simulate_ps_scan("cube-20", rig=rig, seed=2)
    rec = pipeline.reconstruct_ps(scan)
    plateaus = rec.heightmap.meta["near_light_plateaus"]
    assert len(plateaus) == 1 and plateaus[0]["applied"]
    height = part_dimensions(rec.heightmap).height_mm
    assert abs(height - 20.0) < 0.2


# --------------------------------------------------------------------------- point lights


@pytest.mark.slow
class TestPointLightCalibration:
    def test_triangulated_points_lie_toward_the_segments(self, ring_scene):
        # A diffused 90° segment is not a point: the triangulated point lies on the
        # line from the field centre to the segment's centroid (the direction the
        # part sees), within 1°, but farther out along it.
        rig, _scan, spheres, _truth, _ring = ring_scene
        on_base = spheres[1:5]  # the four off-centre captures on the base
        cal = calibrate_point_lights(on_base, pixel_size_mm=PX_RING, sphere_radius_mm=12.5)
        assert isinstance(cal, PointLightCalibration)
        assert cal.positions_mm.shape == (4, 3) and cal.sphere_centers_mm.shape == (4, 3)
        np.testing.assert_allclose(
            cal.sphere_centers_mm[:, :2], [(20, 20), (-20, 20), (-20, -20), (20, -20)], atol=0.05
        )
        centroids = np.stack([rig.ring.centroid(k) for k in range(4)])
        unit = cal.positions_mm / np.linalg.norm(cal.positions_mm, axis=1, keepdims=True)
        truth_unit = centroids / np.linalg.norm(centroids, axis=1, keepdims=True)
        assert np.degrees(np.arccos(np.sum(unit * truth_unit, axis=1))).max() < 1.0
        assert np.all(cal.ray_spread_deg > 15.0)

    def test_flat_target_intensities_equal_for_a_symmetric_ring(self, ring_scene):
        rig, scan, _spheres, _truth, _ring = ring_scene
        centroids = np.stack([rig.ring.centroid(k) for k in range(4)])
        phi = light_intensities_from_flat(
            scan.frames["flat_target"], centroids, pixel_size_mm=PX_RING
        )
        assert phi.shape == (4,) and phi.dtype == np.float64
        assert np.isclose(phi.mean(), 1.0) and np.all(np.abs(phi - 1) < 0.01)

    def test_calibration_invalid_input(self, ring_scene):
        _rig, scan, spheres, _truth, _ring = ring_scene
        with pytest.raises(InputError, match=r"at least 2 captures"):
            calibrate_point_lights(spheres[:1], pixel_size_mm=PX_RING, sphere_radius_mm=12.5)
        with pytest.raises(CalibrationError, match=r"captures 0 and 1 put the sphere 0.0 mm"):
            calibrate_point_lights(
                [spheres[1], spheres[1]], pixel_size_mm=PX_RING, sphere_radius_mm=12.5
            )
        with pytest.raises(CalibrationError, match=r"capture 0: the sphere is imaged"):
            calibrate_point_lights(spheres[1:5], pixel_size_mm=PX_RING, sphere_radius_mm=20.0)
        dark = np.array(scan.frames["flat_target"])
        dark[2] = 0
        centroids = np.ones((4, 3)) * 50
        with pytest.raises(InputError, match=r"image 2 of the flat target has no signal"):
            light_intensities_from_flat(dark, centroids, pixel_size_mm=PX_RING)
