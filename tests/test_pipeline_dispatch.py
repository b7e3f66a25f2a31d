"""`pipeline.reconstruct_heightmap` dispatches by the scan's modality, so an
inspection recipe runs on photometric-stereo, colour-ring and structured-light
scans alike.

Truth: each modality's own reconstruction of the same scan (bit-identical), and
the simulated part's nominal height for the inspected colour-ring scan.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import io as lio
from lumiform import pipeline
from lumiform import store as lstore
from lumiform.errors import InputError
from lumiform.pipeline import ring as colorring_pipeline
from lumiform.pipeline.batch import inspect_source
from lumiform.sim import OrthographicCamera, PhotometricRig, simulate_ps_scan
from lumiform.types import Scan


@pytest.fixture(scope="module")
def ring_scan() -> Scan:
    return colorring_pipeline.simulate_ring_scan("seed-angular", shape=(120, 160), seed=1)


def test_ring_scan_dispatches_to_the_ring_solver(ring_scan):
    hm = pipeline.reconstruct_heightmap(ring_scan, method="robust")  # PS options ignored
    ref, _info = colorring_pipeline.reconstruct_ring_scan(ring_scan)
    assert np.array_equal(hm.z_mm, ref.z_mm, equal_nan=True)


def test_ps_scan_dispatches_to_photometric_stereo():
    rig = PhotometricRig(camera=OrthographicCamera(96, 96, (0.3, 0.3)), supersample=1)
    scan = simulate_ps_scan("pyramid-20", rig=rig, seed=0)
    hm = pipeline.reconstruct_heightmap(scan, integration="poisson")
    ref = pipeline.reconstruct_ps(scan, integration="poisson").heightmap
    assert np.array_equal(hm.z_mm, ref.z_mm, equal_nan=True)


def test_unknown_modality_is_refused(ring_scan):
    odd = Scan(ring_scan.frames, {**ring_scan.meta, "modality": "moire"})
    with pytest.raises(InputError, match=r"'moire' is not one lumiform reconstructs"):
        pipeline.reconstruct_heightmap(odd)


def test_a_ring_scan_folder_is_inspected_against_a_recipe(ring_scan, tmp_path):
    """The frustum is 3 mm high: a recipe with the height at 3 ± 0.5 mm passes,
    one at 4 ± 0.5 mm fails, both from the scan folder on disk."""
    folder = lio.write_scan(ring_scan, tmp_path / "scan")
    for nominal, verdict in ((3.0, "PASS"), (4.0, "FAIL")):
        recipe_path = tmp_path / f"r{nominal}.toml"
        recipe_path.write_text(
            'name = "frustum"\n[[measurement]]\nname = "height"\ntool = "height"\n'
            f'unit = "mm"\nnominal = {nominal}\ntol = 0.5\n'
        )
        result, _hm, scan = inspect_source(folder, lstore.read_recipe(recipe_path))
        assert scan is not None and scan.modality == "color_ring"
        assert result.verdict == verdict, result.measurements
