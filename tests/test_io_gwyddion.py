"""Interoperability with real readers: Gwyddion 2.62 opens what lumiform writes.

Each format lumiform writes is opened by Gwyddion's own import module through its
non-GUI command ``gwyddion --convert-to-gwy`` (Debian's ``gwyddion`` package,
installed by ``.ci/run``); the ``.gwy`` Gwyddion writes is read with ``gwyfile``
and compared with the map: the same orientation (row 0 at the top, where Gwyddion
shows it), spacing and units, and the heights. lumiform's own ``.gwy`` reader then
reads that Gwyddion-written file. Files written by surfalize (x3p, SDF) are read
by lumiform with the same orientation.

Without ``gwyddion`` on PATH these tests skip, unless ``LUMIFORM_REQUIRE_GWYDDION``
is set (CI), where they fail.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lumiform import io as lio
from lumiform.types import HeightMap

gwyfile = pytest.importorskip("gwyfile", reason="gwyfile (formats extra) is not installed")

DX, DY = 0.002, 0.003  # mm: dx ≠ dy catches swapped axes
H, W = 30, 40


def _gwyddion() -> str:
    exe = shutil.which("gwyddion")
    if exe is None:
        reason = "gwyddion is not on PATH (apt-get install gwyddion)"
        if os.environ.get("LUMIFORM_REQUIRE_GWYDDION", "") not in ("", "0"):
            pytest.fail(f"LUMIFORM_REQUIRE_GWYDDION is set but {reason}")
        pytest.skip(reason)
    return exe


def _map(holes: bool = True) -> HeightMap:
    """An asymmetric map: a bump near the top left, a pit lower left, a hole."""
    z = np.zeros((H, W))
    z[2:6, 3:8] = 0.005  # 5 µm
    z[25, 5] = -0.002
    if holes:
        z[20, 30] = np.nan
    return HeightMap(z, (DX, DY))


def _convert(tmp_path: Path, source: Path) -> dict:
    """Gwyddion opens `source` and writes it as .gwy; returns the loaded container."""
    exe = _gwyddion()
    out = tmp_path / (source.stem + "-by-gwyddion.gwy")
    env = {**os.environ, "HOME": str(tmp_path)}  # Gwyddion keeps its settings there
    run = subprocess.run(
        [exe, f"--convert-to-gwy={out}", str(source)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=False,
    )
    assert out.exists(), f"Gwyddion could not open {source.name}: {run.stdout}{run.stderr}"
    return gwyfile.load(str(out)), out


def _field(container) -> tuple[np.ndarray, object]:
    field = container["/0/data"]
    return np.asarray(field.data, dtype=np.float64), field


@pytest.mark.parametrize("suffix", ["x3p", "sdf", "gwy"])
def test_gwyddion_opens_si_formats_with_orientation_spacing_units(tmp_path, suffix):
    hm = _map()
    path = tmp_path / f"map.{suffix}"
    lio.write_heightmap(path, hm)
    container, out = _convert(tmp_path, path)
    data, field = _field(container)
    assert data.shape == (H, W)
    assert field.xreal == pytest.approx(W * DX / 1000, rel=1e-12)  # metres
    assert field.yreal == pytest.approx(H * DY / 1000, rel=1e-12)
    assert field.si_unit_xy.unitstr == "m" and field.si_unit_z.unitstr == "m"
    valid = hm.mask
    np.testing.assert_allclose(data[valid] * 1000, hm.z_mm[valid], rtol=1e-12, atol=1e-15)
    assert np.unravel_index(np.argmax(data), data.shape) == (2, 3)  # top left, as written
    if suffix == "sdf":
        # SDF has no mask: Gwyddion 2.62 shows the ISO sentinel of the hole as a value
        assert data[20, 30] == pytest.approx(-np.finfo(np.float64).max)
        return
    mask = np.asarray(container["/0/mask"].data) > 0
    assert np.argwhere(mask).tolist() == [[20, 30]]
    # lumiform reads the file Gwyddion wrote back to the map, hole included
    back = lio.read_heightmap_gwy(out)
    assert back.pixel_size_mm == pytest.approx((DX, DY), rel=1e-12)
    np.testing.assert_allclose(back.z_mm[valid], hm.z_mm[valid], rtol=1e-12, atol=1e-15)
    assert np.isnan(back.z_mm[20, 30])


def test_gwyddion_opens_tiff_in_the_same_orientation(tmp_path):
    # Gwyddion reads lumiform's float TIFF as an image: same orientation and values
    # (in the file's mm, without unit); a TIFF states no pixel size Gwyddion reads,
    # which is why `--pixel-size-um` exists for TIFFs in the other direction
    hm = _map()
    lio.write_heightmap(tmp_path / "map.tiff", hm)
    container, _ = _convert(tmp_path, tmp_path / "map.tiff")
    data, _ = _field(container)
    valid = hm.mask
    np.testing.assert_allclose(data[valid], hm.z_mm[valid], rtol=1e-6, atol=1e-9)  # float32
    assert np.unravel_index(np.argmax(data), data.shape) == (2, 3)


@pytest.mark.parametrize("suffix", ["csv", "xyz"])
def test_gwyddion_imports_csv_xyz_on_the_same_grid(tmp_path, suffix):
    hm = _map(holes=False)
    lio.write_heightmap(tmp_path / f"full.{suffix}", hm)
    container, _ = _convert(tmp_path, tmp_path / f"full.{suffix}")
    data, field = _field(container)
    # a complete grid becomes a data field of the map's shape and extent (metres)
    assert data.shape == (H, W)
    assert field.xreal == pytest.approx(W * DX / 1000, rel=1e-9)
    assert field.yreal == pytest.approx(H * DY / 1000, rel=1e-9)
    np.testing.assert_allclose(data * 1000, hm.z_mm, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("suffix", ["csv", "xyz"])
def test_gwyddion_imports_csv_xyz_with_holes_as_points(tmp_path, suffix):
    hm = _map(holes=True)
    lio.write_heightmap(tmp_path / f"holed.{suffix}", hm)
    container, _ = _convert(tmp_path, tmp_path / f"holed.{suffix}")
    # an incomplete grid stays a point set in Gwyddion: the valid pixels at
    # x = column · dx, y = row · dy (metres), z in metres
    points = np.asarray(container["/surface/0"]["data"], dtype=np.float64).reshape(-1, 3)
    rows, cols = np.nonzero(hm.mask)
    want = np.column_stack([cols * DX, rows * DY, hm.z_mm[rows, cols]]) / 1000
    assert points.shape == want.shape
    np.testing.assert_allclose(points, want, rtol=1e-12, atol=1e-18)


def test_ply_header_states_its_unit(tmp_path):
    lio.write_ply(tmp_path / "p.ply", _map())
    header = (tmp_path / "p.ply").read_bytes().split(b"end_header")[0].decode()
    assert "comment unit mm" in header
    assert f"comment pixel_size_mm {DX!r} {DY!r}" in header


@pytest.mark.filterwarnings("ignore:The surface has different pixel size:UserWarning")
@pytest.mark.parametrize("suffix", ["x3p", "sdf"])
def test_reads_surfalize_files_in_the_same_orientation(tmp_path, suffix):
    surfalize = pytest.importorskip("surfalize", reason="surfalize (test extra) is missing")
    hm = _map(holes=False)
    surfalize.Surface(hm.z_mm * 1000, DX * 1000, DY * 1000).save(tmp_path / f"s.{suffix}")
    back = lio.read_heightmap(tmp_path / f"s.{suffix}")
    assert back.pixel_size_mm == pytest.approx((DX, DY), rel=1e-12)
    np.testing.assert_allclose(back.z_mm, hm.z_mm, rtol=1e-9, atol=1e-12)
