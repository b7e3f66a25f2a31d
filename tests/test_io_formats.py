"""Height maps and meshes in x3p, SDF, Gwyddion, CSV, XYZ, STL and PLY.

Independent truth: files are opened again with the format libraries
themselves (x3pio, sdfio, gwyfile, numpy-stl, meshio) and compared with the analytic
map we wrote (a 1.5 mm step, a tilted plane, known holes); vertex and face
counts are counted by hand in the comments.
"""

from __future__ import annotations

import io
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from lumiform.errors import InputError
from lumiform.io.formats import (
    convert,
    read_heightmap,
    read_heightmap_csv,
    read_heightmap_gwy,
    read_heightmap_sdf,
    read_heightmap_x3p,
    read_heightmap_xyz,
    triangulate,
    write_heightmap,
    write_heightmap_csv,
    write_heightmap_gwy,
    write_heightmap_sdf,
    write_heightmap_x3p,
    write_heightmap_xyz,
    write_ply,
    write_stl,
)
from lumiform.types import HeightMap

x3pio = pytest.importorskip("x3pio")
sdfio = pytest.importorskip("sdfio")
stl_mesh = pytest.importorskip("stl.mesh")
meshio = pytest.importorskip("meshio")
gwy_objects = pytest.importorskip("gwyfile.objects")

PIXEL = (0.02, 0.025)
# mm -> m -> mm (z / 1000 then * 1000, float64) can move a value by one ulp:
# relative 2.2e-16; 4.5e-16 leaves room for both roundings.
M_ROUND_TRIP_RTOL = 4.5e-16


def _step_map() -> HeightMap:
    """6×7 map: a 1.5 mm step on the right half, random texture, three holes."""
    rng = np.random.default_rng(5)
    z = rng.normal(0.0, 0.01, (6, 7))
    z[:, 4:] += 1.5
    z[0, 0] = z[3, 2] = z[5, 6] = np.nan
    return HeightMap(z, PIXEL, {"method": "test"})


def _no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if ".tmp" in p.name]


# --------------------------------------------------------------- round trips

WRITE_READ = {
    "x3p": (write_heightmap_x3p, read_heightmap_x3p, M_ROUND_TRIP_RTOL),
    "sdf": (write_heightmap_sdf, read_heightmap_sdf, M_ROUND_TRIP_RTOL),
    "gwy": (write_heightmap_gwy, read_heightmap_gwy, M_ROUND_TRIP_RTOL),
    "csv": (write_heightmap_csv, read_heightmap_csv, 0.0),  # shortest exact repr
    "xyz": (write_heightmap_xyz, read_heightmap_xyz, 0.0),
}


@pytest.mark.parametrize("suffix", sorted(WRITE_READ))
def test_round_trip_values_mask_pixel_size(tmp_path: Path, suffix: str) -> None:
    write, read, rtol = WRITE_READ[suffix]
    hm = _step_map()
    path = tmp_path / f"z.{suffix}"
    write(path, hm)
    back = read(path)
    assert back.shape == hm.shape
    assert back.z_mm.dtype == np.float64
    np.testing.assert_array_equal(back.mask, hm.mask)
    np.testing.assert_allclose(back.z_mm[hm.mask], hm.z_mm[hm.mask], rtol=rtol, atol=0.0)
    assert back.pixel_size_mm == PIXEL
    assert _no_temp_files(tmp_path)


@pytest.mark.parametrize("suffix", ["csv", "xyz"])
def test_text_formats_keep_meta(tmp_path: Path, suffix: str) -> None:
    write, read, _ = WRITE_READ[suffix]
    write(tmp_path / f"z.{suffix}", _step_map())
    assert dict(read(tmp_path / f"z.{suffix}").meta) == {"method": "test"}


@pytest.mark.parametrize("suffix", ["x3p", "sdf"])
def test_float32_map_is_recovered_exactly(tmp_path: Path, suffix: str) -> None:
    write, read, _ = WRITE_READ[suffix]
    z32 = _step_map().z_mm.astype(np.float32)
    write(tmp_path / f"z.{suffix}", HeightMap(z32, PIXEL))
    back = read(tmp_path / f"z.{suffix}").z_mm.astype(np.float32)
    np.testing.assert_array_equal(back, z32)


@pytest.mark.parametrize("suffix", ["tif", "x3p", "sdf", "gwy", "csv", "xyz"])
def test_dispatch_by_suffix(tmp_path: Path, suffix: str) -> None:
    hm = _step_map()
    write_heightmap(tmp_path / f"z.{suffix}", hm)
    back = read_heightmap(tmp_path / f"z.{suffix}")
    np.testing.assert_array_equal(back.mask, hm.mask)
    # TIFF stores float32 (see io.heightmap); the others are float64.
    np.testing.assert_allclose(back.z_mm[hm.mask], hm.z_mm[hm.mask], rtol=1e-7)


# --------------------------------------------------------------- units and frames


def test_x3p_stores_metres_row_0_first(tmp_path: Path) -> None:
    hm = _step_map()
    write_heightmap_x3p(tmp_path / "z.x3p", hm)
    layer = x3pio.read(tmp_path / "z.x3p").layers[0]
    assert layer.spacing == pytest.approx((2e-5, 2.5e-5), rel=1e-15)
    # The library's own reading, in metres: the 1.5 mm step is 1.5e-3 m.
    step_m = np.nanmedian(layer.z[:, 4:]) - np.nanmedian(layer.z[:, :4])
    assert step_m == pytest.approx(1.5e-3, abs=1e-4)
    # row 0 first, as .tiff and .gwy and as Gwyddion and surfalize show the top row
    # (issue 17: a flipped x3p appeared upside down there)
    np.testing.assert_allclose(layer.z[0], hm.z_mm[0] / 1000.0, rtol=1e-15)
    np.testing.assert_array_equal(layer.valid, hm.mask)
    meta = x3pio.read(tmp_path / "z.x3p").metadata
    assert meta.calibration_date is not None and meta.instrument.manufacturer == "lumiform"


def test_x3p_calibration_date_from_meta(tmp_path: Path) -> None:
    hm = _step_map()
    dated = HeightMap(hm.z_mm, hm.pixel_size_mm, {"calibration_date": "2026-03-01T12:00:00+00:00"})
    write_heightmap_x3p(tmp_path / "d.x3p", dated)
    back = read_heightmap_x3p(tmp_path / "d.x3p")
    assert back.meta["calibration_date"] == "2026-03-01T12:00:00+00:00"
    bad = HeightMap(hm.z_mm, hm.pixel_size_mm, {"calibration_date": "March"})
    with pytest.raises(InputError, match="not an ISO 8601 date"):
        write_heightmap_x3p(tmp_path / "e.x3p", bad)


def test_sdf_stores_metres_row_0_first_in_biso_1_0(tmp_path: Path) -> None:
    hm = _step_map()
    write_heightmap_sdf(tmp_path / "z.sdf", hm)
    assert (tmp_path / "z.sdf").read_bytes()[:8] == b"bISO-1.0"  # Gwyddion 2.62 opens 1.0
    sdf = sdfio.read(tmp_path / "z.sdf")
    assert (sdf.header.x_scale, sdf.header.y_scale) == pytest.approx((2e-5, 2.5e-5), rel=1e-15)
    np.testing.assert_allclose(sdf.data[0], hm.z_mm[0] / 1000.0, rtol=1e-15)


@pytest.mark.parametrize("suffix", ["x3p", "sdf", "csv", "xyz"])
def test_step_of_1_5_mm_reads_back_as_1_5_mm(tmp_path: Path, suffix: str) -> None:
    write, read, _ = WRITE_READ[suffix]
    z = np.zeros((4, 6))
    z[:, 3:] = 1.5
    write(tmp_path / f"s.{suffix}", HeightMap(z, (0.1, 0.1)))
    back = read(tmp_path / f"s.{suffix}").z_mm
    assert back[:, 3:].tolist() == [[1.5] * 3] * 4
    assert back[:, :3].tolist() == [[0.0] * 3] * 4


def test_xyz_lines_are_gwyddion_points_in_metres(tmp_path: Path) -> None:
    hm = HeightMap(np.array([[1.0, 2.0], [np.nan, 4.0]]), (0.5, 0.25))
    write_heightmap_xyz(tmp_path / "z.xyz", hm)
    rows = [ln for ln in (tmp_path / "z.xyz").read_text().splitlines() if not ln.startswith("#")]
    # x = column · dx, y = row · dy (row 0 = top), z, all in metres; the hole is left out
    assert rows == ["0.0 0.0 0.001", "0.0005 0.0 0.002", "0.0005 0.00025 0.004"]


def test_foreign_xyz_without_header_finds_the_grid(tmp_path: Path) -> None:
    # A 2×3 grid of pitch 0.5 mm with the middle of the top row missing.
    text = "0 0.5 1\n1.0 0.5 3\n0 0 4\n0.5 0 5\n1.0 0 6\n"
    (tmp_path / "f.xyz").write_text(text)
    back = read_heightmap_xyz(tmp_path / "f.xyz")
    assert back.pixel_size_mm == (0.5, 0.5)
    np.testing.assert_array_equal(back.z_mm, [[1.0, np.nan, 3.0], [4.0, 5.0, 6.0]])


def test_csv_layout_is_documented_header_then_points(tmp_path: Path) -> None:
    write_heightmap_csv(tmp_path / "z.csv", HeightMap(np.array([[0.5, np.nan]]), (0.1, 0.2)))
    lines = (tmp_path / "z.csv").read_text().splitlines()
    assert lines == [
        "# format: lumiform-heightmap-csv; format_version: 2; unit: m; "
        "pixel_size_mm: 0.1,0.2; shape: 1,2; meta: {}",
        "0.0,0.0,0.0005",
    ]


def test_version_1_files_still_read(tmp_path: Path) -> None:
    grid = "# format: lumiform-heightmap-csv\n# format_version: 1\n# unit: mm\n"
    grid += "# pixel_size_mm: 0.1,0.2\n# shape: 1,2\n0.5,nan\n"
    (tmp_path / "v1.csv").write_text(grid)
    back = read_heightmap_csv(tmp_path / "v1.csv")
    np.testing.assert_array_equal(back.z_mm, [[0.5, np.nan]])
    xyz = "# format: lumiform-xyz\n# format_version: 1\n# unit: mm\n"
    xyz += "# pixel_size_mm: 0.5,0.25\n# shape: 2,2\n-0.25 0.125 1.0\n0.25 -0.125 4.0\n"
    (tmp_path / "v1.xyz").write_text(xyz)
    back = read_heightmap_xyz(tmp_path / "v1.xyz")
    np.testing.assert_array_equal(back.z_mm, [[1.0, np.nan], [np.nan, 4.0]])


def test_bare_csv_needs_pixel_size(tmp_path: Path) -> None:
    (tmp_path / "bare.csv").write_text("1,2\n3,\n")
    with pytest.raises(InputError, match=r"bare\.csv does not state its pixel size"):
        read_heightmap_csv(tmp_path / "bare.csv")
    back = read_heightmap_csv(tmp_path / "bare.csv", pixel_size_mm=(0.1, 0.1))
    np.testing.assert_array_equal(back.z_mm, [[1.0, 2.0], [3.0, np.nan]])


# --------------------------------------------------------------- damaged files


def test_x3p_broken_checksum_raises(tmp_path: Path) -> None:
    write_heightmap_x3p(tmp_path / "z.x3p", _step_map())
    source = zipfile.ZipFile(io.BytesIO((tmp_path / "z.x3p").read_bytes()))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as damaged:
        for name in source.namelist():
            data = source.read(name)
            if name.endswith(".bin"):
                data = bytes([data[0] ^ 1]) + data[1:]  # flip one bit of the heights
            damaged.writestr(name, data)
    (tmp_path / "bad.x3p").write_bytes(out.getvalue())
    with pytest.raises(InputError, match=r"bad\.x3p is damaged: .*checksum"):
        read_heightmap_x3p(tmp_path / "bad.x3p")


@pytest.mark.parametrize(
    ("suffix", "message"),
    [
        ("x3p", r"cannot read x3p file .*cut\.x3p"),
        ("sdf", r"cannot read SDF file .*cut\.sdf"),
        ("gwy", r"cannot read Gwyddion file .*cut\.gwy: it holds \d+ bytes"),
        ("csv", r"cut\.csv"),
        ("xyz", r"cut\.xyz"),
    ],
)
def test_truncated_file_raises(tmp_path: Path, suffix: str, message: str) -> None:
    write, read, _ = WRITE_READ[suffix]
    write(tmp_path / f"z.{suffix}", _step_map())
    data = (tmp_path / f"z.{suffix}").read_bytes()
    (tmp_path / f"cut.{suffix}").write_bytes(data[: len(data) * 2 // 3 + 3])
    with pytest.raises(InputError, match=message):
        read(tmp_path / f"cut.{suffix}")


@pytest.mark.parametrize("suffix", ["x3p", "sdf", "gwy", "csv", "xyz"])
def test_missing_file_raises(tmp_path: Path, suffix: str) -> None:
    _, read, _ = WRITE_READ[suffix]
    with pytest.raises(InputError, match=r"not found: .*nope\."):
        read(tmp_path / f"nope.{suffix}")


def test_csv_with_text_cell_names_the_row(tmp_path: Path) -> None:
    (tmp_path / "t.csv").write_text("# pixel_size_mm: 0.1,0.1\n1,2\n3,abc\n")
    with pytest.raises(InputError, match=r"data row 2 holds a value that is not a number"):
        read_heightmap_csv(tmp_path / "t.csv")


def test_unit_mismatch_raises(tmp_path: Path) -> None:
    (tmp_path / "um.xyz").write_text("# unit: um\n0 0 1\n1 0 2\n0 1 3\n")
    with pytest.raises(InputError, match=r"states unit 'um'; lumiform reads heights in mm"):
        read_heightmap_xyz(tmp_path / "um.xyz")


def test_xyz_duplicate_points_raise(tmp_path: Path) -> None:
    (tmp_path / "d.xyz").write_text("# pixel_size_mm: 1,1\n0 0 1\n0 0 2\n1 0 3\n")
    with pytest.raises(InputError, match=r"two points on one pixel"):
        read_heightmap_xyz(tmp_path / "d.xyz")


# --------------------------------------------------------------- optional packages


@pytest.mark.parametrize(
    ("modules", "package", "call"),
    [
        (["x3pio"], "x3pio", lambda p, hm: write_heightmap_x3p(p / "z.x3p", hm)),
        (["sdfio"], "sdfio", lambda p, hm: write_heightmap_sdf(p / "z.sdf", hm)),
        (
            ["gwyfile", "gwyfile.objects"],
            "gwyfile",
            lambda p, hm: write_heightmap_gwy(p / "z.gwy", hm),
        ),
        (["stl", "stl.mesh"], "numpy-stl", lambda p, hm: write_stl(p / "z.stl", hm)),
        (["meshio"], "meshio", lambda p, hm: write_ply(p / "z.ply", hm)),
    ],
)
def test_missing_optional_package_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, modules, package, call
) -> None:
    for name in modules:
        monkeypatch.setitem(sys.modules, name, None)  # makes `import name` raise ImportError
    with pytest.raises(InputError, match=rf"'{package}'.*pip install 'lumiform\[formats\]'"):
        call(tmp_path, _step_map())
    assert list(tmp_path.iterdir()) == []


def test_missing_x3pio_on_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_heightmap_x3p(tmp_path / "z.x3p", _step_map())
    monkeypatch.setitem(sys.modules, "x3pio", None)
    with pytest.raises(InputError, match=r"reading \.x3p needs .*lumiform\[formats\]"):
        read_heightmap_x3p(tmp_path / "z.x3p")


def test_missing_gwyfile_on_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _gwy_file(tmp_path / "z.gwy", np.zeros((2, 3)))
    monkeypatch.setitem(sys.modules, "gwyfile", None)
    with pytest.raises(InputError, match=r"reading \.gwy needs .*'gwyfile'.*lumiform\[formats\]"):
        read_heightmap_gwy(tmp_path / "z.gwy")


# --------------------------------------------------------------- Gwyddion (written by gwyfile)


def _gwy_file(
    path: Path,
    z: np.ndarray,
    *,
    xreal: float = 3e-3,
    yreal: float = 1e-3,
    unit_xy: str | None = "m",
    unit_z: str | None = "m",
    mask: np.ndarray | None = None,
    more: dict | None = None,
) -> None:
    """A .gwy written by gwyfile's own objects (independent of our writer)."""
    container = gwy_objects.GwyContainer()
    field = gwy_objects.GwyDataField(
        np.asarray(z, dtype=np.float64),
        xreal=xreal,
        yreal=yreal,
        si_unit_xy=unit_xy,
        si_unit_z=unit_z,
    )
    container["/0/data"] = field
    container["/0/data/title"] = "Topography"
    if mask is not None:
        container["/0/mask"] = gwy_objects.GwyDataField(
            mask.astype(np.float64), xreal=xreal, yreal=yreal
        )
    for key, value in (more or {}).items():
        container[key] = value
    container.tofile(str(path))


# 2 rows × 3 columns in metres; row 0 is Gwyddion's top row.
GWY_Z_M = np.array([[1e-6, 2e-6, 3e-6], [4e-6, 5e-6, 6e-6]])


def test_gwy_values_in_mm_pixel_size_and_rows(tmp_path: Path) -> None:
    _gwy_file(tmp_path / "s.gwy", GWY_Z_M, xreal=3e-3, yreal=1e-3)
    hm = read_heightmap_gwy(tmp_path / "s.gwy")
    # 1 µm = 0.001 mm; no flip: row 0 stays the top row [1, 2, 3] µm.
    np.testing.assert_allclose(hm.z_mm, [[0.001, 0.002, 0.003], [0.004, 0.005, 0.006]])
    assert hm.z_mm.dtype == np.float64
    assert hm.pixel_size_mm == (1.0, 0.5)  # 3 mm / 3 columns, 1 mm / 2 rows
    assert dict(hm.meta) == {
        "source": str(tmp_path / "s.gwy"),
        "channel": 0,
        "title": "Topography",
    }


def test_gwy_prefixed_length_units(tmp_path: Path) -> None:
    _gwy_file(tmp_path / "u.gwy", GWY_Z_M * 1e6, xreal=3e3, yreal=1e3, unit_xy="um", unit_z="nm")
    hm = read_heightmap_gwy(tmp_path / "u.gwy")
    np.testing.assert_allclose(hm.z_mm, GWY_Z_M * 1e6 * 1e-6)
    assert hm.pixel_size_mm == (1.0, 0.5)


def test_gwy_mask_becomes_nan(tmp_path: Path) -> None:
    mask = np.array([[0, 1, 0], [0, 0, 1]])
    _gwy_file(tmp_path / "m.gwy", GWY_Z_M, mask=mask)
    hm = read_heightmap_gwy(tmp_path / "m.gwy")
    np.testing.assert_array_equal(hm.mask, mask == 0)
    np.testing.assert_allclose(hm.z_mm[hm.mask], GWY_Z_M[mask == 0] * 1000.0)


def test_gwy_mask_of_wrong_shape_raises(tmp_path: Path) -> None:
    _gwy_file(tmp_path / "m.gwy", GWY_Z_M, mask=np.zeros((3, 2)))
    with pytest.raises(InputError, match=r"mask of channel 0 is 3×2 pixels, the data 2×3"):
        read_heightmap_gwy(tmp_path / "m.gwy")


@pytest.mark.parametrize(
    ("unit_xy", "unit_z", "message"),
    [
        ("m", "V", r"heights of channel 0 have unit 'V'"),
        ("m", None, r"heights of channel 0 have no unit"),
        ("deg", "m", r"lateral sizes of channel 0 have unit 'deg'"),
    ],
)
def test_gwy_unit_mismatch_raises(
    tmp_path: Path, unit_xy: str | None, unit_z: str | None, message: str
) -> None:
    _gwy_file(tmp_path / "v.gwy", GWY_Z_M, unit_xy=unit_xy, unit_z=unit_z)
    with pytest.raises(InputError, match=message + r".*Dimensions and Units"):
        read_heightmap_gwy(tmp_path / "v.gwy")


def test_gwy_channel_by_number_and_title(tmp_path: Path) -> None:
    phase = gwy_objects.GwyDataField(
        np.full((2, 3), 7e-3), xreal=3e-3, yreal=1e-3, si_unit_xy="m", si_unit_z="m"
    )
    _gwy_file(tmp_path / "c.gwy", GWY_Z_M, more={"/4/data": phase, "/4/data/title": "Second"})
    assert read_heightmap_gwy(tmp_path / "c.gwy").meta["channel"] == 0  # lowest number first
    by_number = read_heightmap_gwy(tmp_path / "c.gwy", channel=4)
    by_title = read_heightmap_gwy(tmp_path / "c.gwy", channel="Second")
    np.testing.assert_allclose(by_number.z_mm, 7.0)
    np.testing.assert_array_equal(by_title.z_mm, by_number.z_mm)
    with pytest.raises(InputError, match=r"no channel 2; it has 0 'Topography', 4 'Second'"):
        read_heightmap_gwy(tmp_path / "c.gwy", channel=2)
    with pytest.raises(InputError, match=r"no channel titled 'Phase'"):
        read_heightmap_gwy(tmp_path / "c.gwy", channel="Phase")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"GWYO\0\0", r"magic bytes GWYP \(old GWYO"),
        (b"PK\x03\x04 not gwyddion", r"magic bytes GWYP"),
        (b"GWYPGwyContainer", r"ends inside its header"),
    ],
)
def test_gwy_corrupt_file_raises(tmp_path: Path, data: bytes, message: str) -> None:
    (tmp_path / "bad.gwy").write_bytes(data)
    with pytest.raises(InputError, match=r"cannot read Gwyddion file .*bad\.gwy: .*" + message):
        read_heightmap_gwy(tmp_path / "bad.gwy")


def test_gwy_garbled_components_raise(tmp_path: Path) -> None:
    _gwy_file(tmp_path / "z.gwy", GWY_Z_M)
    data = bytearray((tmp_path / "z.gwy").read_bytes())
    data[20:40] = b"\xff" * 20  # overwrite component names/types, keep the length
    (tmp_path / "bad.gwy").write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"cannot read Gwyddion file .*bad\.gwy"):
        read_heightmap_gwy(tmp_path / "bad.gwy")


def test_gwy_without_image_channel_raises(tmp_path: Path) -> None:
    container = gwy_objects.GwyContainer()
    container["/filename"] = "empty"
    container.tofile(str(tmp_path / "e.gwy"))
    with pytest.raises(InputError, match=r"holds no image channel"):
        read_heightmap_gwy(tmp_path / "e.gwy")


def test_gwy_written_file_is_read_by_gwyfile(tmp_path: Path) -> None:
    import gwyfile

    hm = _step_map()
    write_heightmap_gwy(tmp_path / "z.gwy", hm)
    container = gwyfile.load(str(tmp_path / "z.gwy"))
    field, mask = container["/0/data"], container["/0/mask"]
    assert container["/0/data/title"] == "Height"
    assert (field.si_unit_xy.unitstr, field.si_unit_z.unitstr) == ("m", "m")
    np.testing.assert_array_equal(mask.data > 0, ~hm.mask)  # same rows, not flipped
    np.testing.assert_allclose(field.data[hm.mask], hm.z_mm[hm.mask] / 1000.0, rtol=1e-15)
    assert np.isfinite(field.data).all()  # Gwyddion files hold finite doubles only
    np.testing.assert_allclose(field["xreal"], 7 * PIXEL[0] / 1000.0)


# --------------------------------------------------------------- meshes


def _holey_map() -> HeightMap:
    """4×5 plane z = 0.1·x with one interior hole at (1, 2)."""
    x, _ = HeightMap(np.zeros((4, 5)), (0.5, 0.5)).coordinates_mm()
    z = 0.1 * x
    z[1, 2] = np.nan
    return HeightMap(z, (0.5, 0.5))


# 19 valid pixels; 3×4 = 12 blocks of 2×2, of which 4 touch the hole -> 8 blocks, 16 faces.
N_VERTICES, N_FACES = 19, 16


def test_triangulate_counts_and_orientation() -> None:
    vertices, faces, index = triangulate(_holey_map())
    assert vertices.shape == (N_VERTICES, 3)
    assert faces.shape == (N_FACES, 3)
    assert index[1, 2] == -1
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    normals = np.cross(b - a, c - a)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    # Plane z = 0.1 x: the upward unit normal is (-0.1, 0, 1) / sqrt(1.01).
    np.testing.assert_allclose(normals, np.tile([-0.1, 0.0, 1.0], (N_FACES, 1)) / 1.01**0.5)


def test_stl_triangles_and_normals(tmp_path: Path) -> None:
    hm = _holey_map()
    write_stl(tmp_path / "m.stl", hm)
    mesh = stl_mesh.Mesh.from_file(str(tmp_path / "m.stl"))
    assert len(mesh.vectors) == N_FACES
    assert (mesh.normals[:, 2] > 0).all()  # outward, toward +z
    vertices, faces, _ = triangulate(hm)
    # STL stores float32.
    np.testing.assert_array_equal(mesh.vectors, vertices[faces].astype(np.float32))


def test_stl_without_triangles_raises_and_writes_nothing(tmp_path: Path) -> None:
    z = np.full((3, 3), np.nan)
    z[0, 0] = z[2, 2] = 1.0
    with pytest.raises(InputError, match=r"no 2×2 block of valid pixels"):
        write_stl(tmp_path / "m.stl", HeightMap(z, (1.0, 1.0)))
    assert list(tmp_path.iterdir()) == []


def _ply_header(path: Path) -> list[str]:
    data = path.read_bytes()
    return data[: data.index(b"end_header\n")].decode("ascii").splitlines()


def test_ply_points_are_the_valid_pixels(tmp_path: Path) -> None:
    hm = _holey_map()
    write_ply(tmp_path / "p.ply", hm)  # kind="points" by default
    assert "format binary_little_endian 1.0" in _ply_header(tmp_path / "p.ply")
    back = meshio.read(tmp_path / "p.ply")
    assert back.points.shape == (N_VERTICES, 3)
    assert sum(len(block.data) for block in back.cells) == 0
    x, y = hm.coordinates_mm()
    # double precision: the coordinates come back exactly, in row order.
    expected = np.column_stack([x[hm.mask], y[hm.mask], hm.z_mm[hm.mask]])
    np.testing.assert_array_equal(back.points, expected)
    assert _no_temp_files(tmp_path)


def test_ply_organised_keeps_every_pixel(tmp_path: Path) -> None:
    hm = _holey_map()
    write_ply(tmp_path / "o.ply", hm, kind="organised")
    back = meshio.read(tmp_path / "o.ply")
    H, W = hm.shape
    assert back.points.shape == (H * W, 3)  # 20, not 19: the hole stays
    grid = back.points.reshape(H, W, 3)  # vertex row·W + col
    np.testing.assert_array_equal(np.isnan(grid[..., 2]), ~hm.mask)
    np.testing.assert_array_equal(grid[..., 2][hm.mask], hm.z_mm[hm.mask])
    x, y = hm.coordinates_mm()
    np.testing.assert_array_equal(grid[..., 0], x)
    np.testing.assert_array_equal(grid[..., 1], y)
    header = _ply_header(tmp_path / "o.ply")
    assert f"obj_info num_cols {W}" in header and f"obj_info num_rows {H}" in header


def test_ply_mesh_faces_and_orientation(tmp_path: Path) -> None:
    hm = _holey_map()
    write_ply(tmp_path / "m.ply", hm, kind="mesh")
    back = meshio.read(tmp_path / "m.ply")
    vertices, faces, _ = triangulate(hm)
    assert back.points.shape == (N_VERTICES, 3)
    (block,) = back.cells
    assert block.type == "triangle" and block.data.shape == (N_FACES, 3)
    np.testing.assert_array_equal(back.points, vertices)
    np.testing.assert_array_equal(block.data, faces)
    a, b, c = (back.points[block.data[:, k]] for k in range(3))
    assert (np.cross(b - a, c - a)[:, 2] > 0).all()  # counter-clockwise seen from +z


def test_ply_refuses_what_it_cannot_store(tmp_path: Path) -> None:
    z = np.full((3, 3), np.nan)
    z[0, 0] = z[2, 2] = 1.0
    with pytest.raises(InputError, match=r"no 2×2 block of valid pixels"):
        write_ply(tmp_path / "m.ply", HeightMap(z, (1.0, 1.0)), kind="mesh")
    with pytest.raises(InputError, match=r"no valid pixel"):
        write_ply(tmp_path / "p.ply", HeightMap(np.full((2, 2), np.nan), (1.0, 1.0)))
    with pytest.raises(InputError, match=r"`kind` must be one of 'mesh', 'organised', 'points'"):
        write_ply(tmp_path / "p.ply", _holey_map(), kind="grid")
    with pytest.raises(InputError, match=r"PLY files end in \.ply"):
        write_ply(tmp_path / "p.obj", _holey_map())
    assert list(tmp_path.iterdir()) == []


def test_convert_to_ply_writes_points(tmp_path: Path) -> None:
    hm = _step_map()
    write_heightmap_csv(tmp_path / "a.csv", hm)
    convert(tmp_path / "a.csv", tmp_path / "b.ply")
    back = meshio.read(tmp_path / "b.ply")
    assert back.points.shape == (int(hm.mask.sum()), 3)  # 42 pixels, 3 holes
    np.testing.assert_array_equal(back.points[:, 2], hm.z_mm[hm.mask])
    write_heightmap(tmp_path / "c.ply", hm)
    assert (tmp_path / "c.ply").stat().st_size == (tmp_path / "b.ply").stat().st_size


# --------------------------------------------------------------- convert and writers


def test_convert_chain_keeps_the_map(tmp_path: Path) -> None:
    hm = _step_map()
    write_heightmap_csv(tmp_path / "a.csv", hm)
    convert(tmp_path / "a.csv", tmp_path / "b.x3p")
    convert(tmp_path / "b.x3p", tmp_path / "c.sdf")
    back = convert(tmp_path / "c.sdf", tmp_path / "d.xyz")
    np.testing.assert_array_equal(back.mask, hm.mask)
    np.testing.assert_allclose(back.z_mm[hm.mask], hm.z_mm[hm.mask], rtol=4 * M_ROUND_TRIP_RTOL)
    assert read_heightmap_xyz(tmp_path / "d.xyz").pixel_size_mm == PIXEL


def test_convert_refuses_bad_requests(tmp_path: Path) -> None:
    write_heightmap_csv(tmp_path / "a.csv", _step_map())
    with pytest.raises(InputError, match=r"unknown ending '\.obj'"):
        convert(tmp_path / "a.csv", tmp_path / "b.obj")
    with pytest.raises(InputError, match=r"unknown ending '\.ply'. Readable"):
        convert(tmp_path / "m.ply", tmp_path / "b.csv")
    with pytest.raises(InputError, match=r"same file"):
        convert(tmp_path / "a.csv", tmp_path / "a.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


def test_writer_rejects_wrong_suffix_and_non_heightmap(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"x3p files end in \.x3p; got .*z\.txt"):
        write_heightmap_x3p(tmp_path / "z.txt", _step_map())
    with pytest.raises(InputError, match=r"`heightmap` must be a lumiform.types.HeightMap"):
        write_heightmap_sdf(tmp_path / "z.sdf", np.zeros((2, 2)))  # type: ignore[arg-type]


def test_failed_write_leaves_old_file_untouched(tmp_path: Path) -> None:
    target = tmp_path / "z.csv"
    target.write_text("old")
    bad = HeightMap(np.zeros((2, 2)), (1.0, 1.0), {"thing": object()})
    with pytest.raises(InputError, match=r"cannot be stored in the lumiform-heightmap-csv header"):
        write_heightmap_csv(target, bad)
    assert target.read_text() == "old"
    assert _no_temp_files(tmp_path)
