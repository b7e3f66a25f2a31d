"""End-to-end photometric stereo on the simulated rig: scan → height map → dimensions.

Truth is the parts library's nominal geometry (analytic); the lights are always
calibrated from the simulated chrome sphere, never taken from the simulator.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import pipeline, sim
from lumiform.errors import CalibrationError, InputError
from lumiform.measure import part_dimensions
from lumiform.types import Scan


@pytest.fixture(scope="module")
def demo():
    # the near ring, calibrated from the scan's spheres and flats (~30 s of CPU)
    return pipeline.run_demo(seed=0)


def small_rig(**ring) -> sim.PhotometricRig:
    """A 60 × 60 mm field at 0.15 mm: fast, still ~130 px across a 20 mm part."""
    camera = sim.OrthographicCamera(400, 400, (0.15, 0.15))
    return sim.PhotometricRig(camera=camera, ring=sim.RingLight(**ring), sphere_radius_mm=10.0)


@pytest.mark.slow
def test_demo_meets_the_issue_tolerances(demo):
    """Issues 2 and 20: width and length within 0.5 %, height within 1 %, on the near ring.

    The seed on its real rig: 1.17 / 2.08 / 3.22 %; measured here 0.034 / 0.035 / 0.156 %.
    """
    table = demo.table
    assert table["width"]["true_mm"] == 50.0 and table["height"]["true_mm"] == 25.0
    assert table["width"]["error_pct"] <= 0.5
    assert table["length"]["error_pct"] <= 0.5
    assert table["height"]["error_pct"] <= 1.0


@pytest.mark.slow
def test_demo_ring_comes_from_the_calibration_captures(demo):
    assert demo.scan.meta["lights"]["model_mode"] == "near"
    assert demo.reconstruction.light_source == "segmented_ring"
    assert "directions" not in demo.scan.meta["lights"]
    # field centre to each calibrated segment's centroid: measured 0.10°
    assert demo.light_error_deg < 0.3


@pytest.mark.slow
def test_demo_heightmap_matches_truth(demo):
    """Point-wise height error on the part: RMS below 0.1 mm (noise, light model, integration)."""
    hm = demo.reconstruction.heightmap
    truth = sim.render_truth("pyramid-50", hm.shape, hm.pixel_size_mm)
    err = hm.z_mm - truth.height_mm
    assert np.sqrt(np.mean(err[truth.mask] ** 2)) < 0.1
    assert abs(np.mean(err[~truth.mask])) < 0.02  # leveled base at 0
    assert hm.meta["integration"] == "dct"
    assert hm.meta["lights_from"] == "chrome_spheres_and_flat"
    assert hm.meta["near_light_iterations"] >= 1


@pytest.mark.parametrize(
    ("part", "tol_xy_pct", "tol_z_pct"),
    [("pyramid-20", 1.0, 2.0), ("pyramid-50-low", 0.5, 1.0), ("sphere-cap", 2.0, 2.0)],
)
def test_other_parts(part, tol_xy_pct, tol_z_pct):
    """Smaller parts lose relative precision at 0.15 mm/px: one pixel is 0.75 % of 20 mm."""
    scan = sim.simulate_ps_scan(part, rig=small_rig(), seed=1)
    rec = pipeline.reconstruct_ps(scan, integration="poisson")
    dims = part_dimensions(rec.heightmap)
    table = pipeline.measurement_table(dims, dict(scan.meta["part"]))
    assert table["width"]["error_pct"] < tol_xy_pct, table
    assert table["length"]["error_pct"] < tol_xy_pct, table
    assert table["height"]["error_pct"] < tol_z_pct, table


def test_convex_part_comes_out_convex():
    """Sign convention end to end: a sphere cap stands up out of the base (z toward camera)."""
    scan = sim.simulate_ps_scan("sphere-cap", rig=small_rig(), seed=2)
    hm = pipeline.reconstruct_ps(scan).heightmap
    H, W = hm.shape
    assert hm.z_mm[H // 2, W // 2] > 9.0
    assert abs(hm.z_mm[5, 5]) < 0.2


def test_stored_directions_are_used_without_sphere():
    scan = sim.simulate_ps_scan("pyramid-20", rig=small_rig(), seed=3)
    dirs = sim.RingLight().distant_directions()
    meta = dict(scan.meta)
    meta["lights"] = {**meta["lights"], "directions": dirs.tolist()}
    rec = pipeline.reconstruct_ps(Scan({"part": scan.images}, meta))
    assert rec.light_source == "scan.toml"
    np.testing.assert_allclose(rec.light_dirs, dirs)


def test_no_light_calibration_is_an_error():
    scan = sim.simulate_ps_scan("pyramid-20", rig=small_rig(), seed=3)
    bare = Scan({"part": scan.images}, scan.meta)
    with pytest.raises(CalibrationError, match=r"no light calibration.*chrome sphere"):
        pipeline.reconstruct_ps(bare)


def test_missing_pixel_size_is_an_error_and_override_works():
    scan = sim.simulate_ps_scan("pyramid-20", rig=small_rig(), seed=4)
    meta = dict(scan.meta)
    meta["camera"] = {k: v for k, v in meta["camera"].items() if k != "pixel_size_mm"}
    bare = Scan(scan.frames, meta)
    with pytest.raises(CalibrationError, match="no camera pixel size"):
        pipeline.reconstruct_ps(bare)
    rec = pipeline.reconstruct_ps(bare, pixel_size_mm=(0.15, 0.15))
    assert rec.heightmap.pixel_size_mm == (0.15, 0.15)


def test_known_height_scales_z():
    """Seed §5.4.2: with a wrong pixel size, one known height restores the Z scale."""
    scan = sim.simulate_ps_scan("pyramid-20", rig=small_rig(), seed=5)
    wrong = pipeline.reconstruct_ps(scan, pixel_size_mm=(0.3, 0.3))
    assert np.nanmax(wrong.heightmap.z_mm) > 15  # twice too high
    fixed = pipeline.reconstruct_ps(scan, pixel_size_mm=(0.3, 0.3), known_height_mm=10.0)
    assert np.nanmax(fixed.heightmap.z_mm) == pytest.approx(10.0)
    assert fixed.heightmap.meta["z_scale"] == pytest.approx(0.5, rel=0.02)


def test_wrong_modality():
    scan = sim.simulate_ps_scan("pyramid-20", rig=small_rig(), seed=6)
    other = Scan(scan.frames, {**scan.meta, "modality": "structured_light"})
    with pytest.raises(InputError, match="'structured_light' scan"):
        pipeline.reconstruct_ps(other)


@pytest.mark.slow
def test_near_light_reconstruction_beats_the_distant_one():
    """Issues 3 and 20: on the near ring a near scan reconstructs by near light by default.

    240 × 240 px at 1/3 mm (the 80 mm demo field, one sample per pixel: fast), the
    ring 100 mm above the base, calibrated from the scan's spheres and flats (never
    the truth). Bounds on the part's height RMS: near below 0.2 mm, distant above
    2 mm (the distant solver's error on this ring is tens of percent).
    """
    px = 80.0 / 240
    camera = sim.OrthographicCamera(240, 240, (px, px), bit_depth=12)
    rig = sim.PhotometricRig(camera=camera, ring=sim.RingLight(mode="near"), supersample=1)
    scan = sim.simulate_ps_scan("pyramid-50", rig=rig, seed=4)
    truth = sim.render_truth("pyramid-50", camera.shape, camera.pixel_size_mm)

    def rms(rec):
        err = rec.heightmap.z_mm - truth.height_mm
        return float(np.sqrt(np.nanmean(err[truth.mask] ** 2)))

    distant = pipeline.reconstruct_ps(scan, near_light=False)
    near = pipeline.reconstruct_ps(scan)
    assert distant.light_source == "chrome_sphere"
    assert near.light_source == "segmented_ring" and near.light_positions_mm is None
    assert near.heightmap.meta["photometric_method"] == "near-light"
    assert near.heightmap.meta["near_light_iterations"] >= 1
    assert rms(near) < 0.2 and rms(distant) > 2.0, (rms(near), rms(distant))


def test_near_light_needs_spheres_at_several_positions():
    scan = sim.simulate_ps_scan("pyramid-20", rig=small_rig(), seed=7)
    with pytest.raises(CalibrationError, match="two or more positions"):
        pipeline.reconstruct_ps(scan, near_light=True)


def test_demo_mode_is_checked():
    with pytest.raises(InputError, match=r"`mode`"):
        pipeline.run_demo(mode="far")


def test_near_light_refuses_distant_directions():
    scan = sim.simulate_ps_scan("pyramid-20", rig=small_rig(), seed=7)
    dirs = sim.RingLight().distant_directions()
    with pytest.raises(InputError, match=r"`light_dirs` are distant-light directions"):
        pipeline.reconstruct_ps(scan, near_light=True, light_dirs=dirs)
