"""Guard of the public API (DESIGN.md "Public API"): names may grow, these must exist."""

from __future__ import annotations

import inspect

import lumiform as lf


def test_version_from_metadata():
    assert isinstance(lf.__version__, str) and lf.__version__ != "0+unknown"


def test_submodules_load_lazily():
    for name in (
        "photometric",
        "integrate",
        "calibrate",
        "sim",
        "measure",
        "io",
        "pipeline",
        "colorring",
        "structured",
        "store",
    ):
        assert getattr(lf, name).__name__ == f"lumiform.{name}"


def test_moved_modules_keep_their_old_names():
    # issue 13 moved these into the photometric package; the old names stay for one release
    assert lf.shadows is lf.photometric.shadows
    assert lf.nearlight is lf.photometric.nearlight


def test_design_contract_signatures():
    solve = inspect.signature(lf.photometric.solve)
    assert list(solve.parameters)[:2] == ["images", "light_dirs"]
    assert solve.parameters["images"].kind is inspect.Parameter.POSITIONAL_ONLY
    for kw in ("mask", "light_intensities", "method"):
        assert solve.parameters[kw].kind is inspect.Parameter.KEYWORD_ONLY
    assert solve.parameters["method"].default == "ls"

    integ = inspect.signature(lf.integrate.integrate_normals)
    assert integ.parameters["normals"].kind is inspect.Parameter.POSITIONAL_ONLY
    assert integ.parameters["mask"].default is None
    assert {"fft", "dct", "poisson"} <= set(lf.integrate.METHODS)
    assert {"ls", "robust", "trimmed"} <= set(lf.photometric.METHODS)

    lights = inspect.signature(lf.calibrate.lights_from_chrome_sphere)
    assert lights.parameters["mask"].kind is inspect.Parameter.KEYWORD_ONLY


def test_public_names():
    expected = {
        "photometric": {"solve", "METHODS", "check_light_geometry"},
        "integrate": {"integrate_normals", "integrate_gradients", "METHODS"},
        "calibrate": {
            "lights_from_chrome_sphere",
            "calibrate_chrome_sphere",
            "calibrate_camera",
            "calibrate_camera_from_images",
            "CameraCalibration",
            "LensDistortion",
            "pixel_size_from_board",
        },
        "measure": {
            "level_plane",
            "fit_plane",
            "part_dimensions",
            "error_pct",
            "areal_parameters",
            "gaussian_filter",
            "s_filter",
            "l_filter",
        },
        "io": {
            "read_scan",
            "write_scan",
            "read_heightmap_tiff",
            "write_heightmap_tiff",
            "read_diligent",
            "read_camera_calibration",
            "write_camera_calibration",
        },
        "sim": {"simulate_ps_scan", "render_truth", "PARTS", "RingLight", "OrthographicCamera"},
        "types": {"HeightMap", "Scan", "PhotometricResult"},
        "structured": {"make_patterns", "decode"},
        "colorring": {"ColorRingRig", "forward_model", "solve_fast", "reconstruct_ring"},
        "pipeline": {"reconstruct_ps", "reconstruct_heightmap", "inspect_source", "run_demo"},
        "store": {"open_store", "read_recipe", "Store", "write_results_csv"},
        "errors": {"LumiformError", "InputError", "CalibrationError", "DeviceError"},
    }
    for module, names in expected.items():
        public = set(getattr(lf, module).__all__)
        assert names <= public, (module, names - public)


def test_seed_parts_in_library():
    for name in (
        "pyramid-50",
        "pyramid-50-low",
        "pyramid-20",
        "cube-20",
        "sphere-cap",
        "hemisphere",
        "plate",
        "step-block",
    ):
        assert name in lf.sim.PARTS
    assert lf.sim.PARTS["pyramid-50"].size_mm == (50.0, 50.0, 25.0)
    assert lf.sim.PARTS["pyramid-50-low"].size_mm == (50.0, 50.0, 12.5)
    assert lf.sim.PARTS["pyramid-20"].size_mm == (20.0, 20.0, 10.0)
    assert lf.sim.PARTS["cube-20"].size_mm == (20.0, 20.0, 20.0)


def test_errors_hierarchy():
    assert issubclass(lf.errors.InputError, lf.errors.LumiformError)
    assert issubclass(lf.errors.InputError, ValueError)
    assert issubclass(lf.errors.CalibrationError, lf.errors.LumiformError)
