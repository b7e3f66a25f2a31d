"""CAD references: STL triangles rendered to a golden height map (issue 6 item 2)."""

from __future__ import annotations

import numpy as np
import pytest

from lumiform.errors import InputError
from lumiform.inspect import inspect_heightmap, parse_recipe
from lumiform.inspect.cad import render_heightmap
from lumiform.io.cad import read_stl_triangles
from lumiform.io.formats import write_stl
from lumiform.sim import render_truth
from lumiform.sim.parts import Box
from lumiform.store.files import read_recipe, read_reference, reference_for
from lumiform.types import HeightMap

pytest.importorskip("stl")

SHAPE = (81, 101)
PIXEL = (0.25, 0.2)
BOX = Box(10.0, 8.0, 10.0, name="box-10")  # 10 × 8 mm, 10 mm high


def _truth_map(part, shape=SHAPE, pixel=PIXEL) -> HeightMap:
    truth = render_truth(part, shape, pixel)
    return HeightMap(truth.height_mm, truth.pixel_size_mm)


def _cube(x0, x1, y0, y1, z0, z1) -> np.ndarray:
    """A closed box of 12 triangles, outward (counter-clockwise seen from outside)."""
    v = np.array(
        [[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)], dtype=np.float64
    )
    # vertex i: x = i & 1, y = (i >> 1) & 1, z = (i >> 2) & 1
    quads = [
        (0, 2, 3, 1),  # bottom (-z)
        (4, 5, 7, 6),  # top (+z)
        (0, 1, 5, 4),  # front (-y)
        (2, 6, 7, 3),  # back (+y)
        (0, 4, 6, 2),  # left (-x)
        (1, 3, 7, 5),  # right (+x)
    ]
    faces = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return v[np.array(faces)]


# ------------------------------------------------------------------ STL round trip


@pytest.mark.parametrize("part", ["pyramid-20", BOX])
def test_stl_of_render_truth_renders_back_on_the_same_grid(tmp_path, part):
    hm = _truth_map(part)
    write_stl(tmp_path / "part.stl", hm)
    tri = read_stl_triangles(tmp_path / "part.stl")
    assert tri.dtype == np.float64 and tri.shape == (2 * 80 * 100, 3, 3)
    back = render_heightmap(tri, shape=hm.shape, pixel_size_mm=hm.pixel_size_mm)
    # vertices sit on the pixel centres: every pixel is covered and its height
    # comes back up to the STL's float32 rounding (|z| <= 10 mm: < 1e-5 mm)
    assert back.mask.all()
    np.testing.assert_allclose(back.z_mm, hm.z_mm, rtol=0, atol=1e-5)
    assert back.meta["covered_px"] == hm.z_mm.size


def test_pyramid_on_a_shifted_grid_is_within_the_pixel_discretisation(tmp_path):
    hm = _truth_map("pyramid-20")
    write_stl(tmp_path / "p.stl", hm)
    tri = read_stl_triangles(tmp_path / "p.stl")
    # half a pixel off in x and y: the render interpolates the facets between the
    # original samples; a pyramid-20 has slope 1 (10 mm over 10 mm), so the
    # linear interpolation is off by at most slope × pixel (only near the ridges)
    centre = (PIXEL[0] / 2, PIXEL[1] / 2)
    back = render_heightmap(tri, shape=SHAPE, pixel_size_mm=PIXEL, center_mm=centre)
    truth = render_truth("pyramid-20", SHAPE, PIXEL)
    x, y = back.coordinates_mm()
    x, y = x + centre[0], y + centre[1]
    u = np.maximum(np.abs(x) / 10.0, np.abs(y) / 10.0)
    expected = np.where(u < 1, 10.0 * (1 - u), 0.0)
    ok = back.mask
    assert ok.sum() == (SHAPE[0] - 1) * (SHAPE[1] - 1)  # the last row/column leave the mesh
    err = np.abs(back.z_mm[ok] - expected[ok])
    assert err.max() <= 1.0 * max(PIXEL) + 1e-6
    assert np.median(err) < 1e-5  # exact on the planar facets
    assert truth.height_mm.max() == 10.0 and back.z_mm[ok].max() <= 10.0 + 1e-5


def test_resolution_change_recovers_the_apex_height(tmp_path):
    hm = _truth_map("pyramid-20", (201, 201), (0.2, 0.2))
    write_stl(tmp_path / "p.stl", hm)
    tri = read_stl_triangles(tmp_path / "p.stl")
    coarse = render_heightmap(tri, shape=(41, 41), pixel_size_mm=(1.0, 1.0))
    assert coarse.z_mm[20, 20] == pytest.approx(10.0, abs=1e-5)
    assert coarse.z_mm[20, 25] == pytest.approx(5.0, abs=1e-5)  # x = 5 mm: half height


# ------------------------------------------------------------------ a hand-made cube


def test_cube_top_at_its_height_and_nan_or_base_outside():
    tri = _cube(-5.0, 5.0, -3.1, 3.1, 2.0, 12.0)
    assert tri.shape == (12, 3, 3)
    # x centres: (c - 30) * 0.3, |x| < 5 for 33 columns; y: (20 - r) * 0.25, |y| < 3.1 for 25
    # rows (no pixel centre on a side wall)
    shape, pixel = (41, 61), (0.3, 0.25)
    hm = render_heightmap(tri, shape=shape, pixel_size_mm=pixel)
    x, y = hm.coordinates_mm()
    inside = (np.abs(x) < 5) & (np.abs(y) < 3.1)
    assert inside.sum() == 33 * 25
    assert np.all(hm.z_mm[inside] == 12.0)  # the top wins over the bottom (z = 2)
    assert np.isnan(hm.z_mm[~inside]).all()
    assert hm.meta["covered_px"] == 33 * 25 and hm.meta["n_triangles"] == 12
    based = render_heightmap(tri, shape=shape, pixel_size_mm=pixel, base_mm=0.0)
    assert np.all(based.z_mm[~inside] == 0.0) and np.all(based.z_mm[inside] == 12.0)
    # winding and triangle order do not matter
    flipped = render_heightmap(tri[::-1, ::-1], shape=shape, pixel_size_mm=pixel)
    np.testing.assert_array_equal(flipped.z_mm, hm.z_mm)


def test_center_mm_moves_the_model_and_large_triangles_are_chunked(monkeypatch):
    import lumiform.inspect.cad as cad

    tri = _cube(10.0, 14.0, -2.0, 2.0, 0.0, 1.0)
    hm = render_heightmap(tri, shape=(9, 9), pixel_size_mm=(1.0, 1.0), center_mm=(12.0, 0.0))
    assert hm.z_mm[4, 4] == 1.0 and np.isfinite(hm.z_mm).sum() == 25  # x, y in [-2, 2] on edges
    monkeypatch.setattr(cad, "_CHUNK_PAIRS", 7)
    small = render_heightmap(tri, shape=(9, 9), pixel_size_mm=(1.0, 1.0), center_mm=(12.0, 0.0))
    np.testing.assert_array_equal(small.z_mm, hm.z_mm)


def test_model_outside_the_grid_covers_nothing():
    tri = _cube(100.0, 110.0, 0.0, 10.0, 0.0, 5.0)
    hm = render_heightmap(tri, shape=(5, 5), pixel_size_mm=(1.0, 1.0))
    assert np.isnan(hm.z_mm).all() and hm.meta["covered_px"] == 0


# ------------------------------------------------------------------ invalid input


@pytest.mark.parametrize(
    ("triangles", "kwargs", "match"),
    [
        (np.zeros((4, 3)), {}, r"shape \(F, 3, 3\)"),
        (np.zeros((0, 3, 3)), {}, "no triangle"),
        (np.full((1, 3, 3), np.nan), {}, "NaN or infinite"),
        (None, {"shape": (0, 4)}, "two integers >= 1"),
        (None, {"shape": (2.5, 4)}, "two integers >= 1"),
        (None, {"pixel_size_mm": (0.0, 1.0)}, "finite numbers > 0"),
        (None, {"pixel_size_mm": 1.0}, "pair of numbers"),
        (None, {"center_mm": (np.inf, 0.0)}, "finite numbers in mm"),
        (None, {"base_mm": float("nan")}, "base_mm"),
        (None, {"base_mm": True}, "base_mm"),
    ],
)
def test_render_rejects_invalid_input(triangles, kwargs, match):
    tri = _cube(-1, 1, -1, 1, 0, 1) if triangles is None else triangles
    args = {"shape": (4, 4), "pixel_size_mm": (1.0, 1.0), **kwargs}
    with pytest.raises(InputError, match=match):
        render_heightmap(tri, **args)


def test_read_stl_rejects_bad_files(tmp_path):
    with pytest.raises(InputError, match=r"end in \.stl"):
        read_stl_triangles(tmp_path / "part.obj")
    with pytest.raises(InputError):
        read_stl_triangles(tmp_path / "missing.stl")
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"solid x\nfacet nonsense\n")
    with pytest.raises(InputError, match="holds no triangle"):
        read_stl_triangles(junk)
    # a binary header that promises 1000 triangles, then stops
    junk.write_bytes(b"\x01" * 80 + (1000).to_bytes(4, "little") + b"\x00" * 20)
    with pytest.raises(InputError, match="cannot read STL file"):
        read_stl_triangles(junk)


def test_read_stl_names_the_extra_when_numpy_stl_is_missing(tmp_path, monkeypatch):
    import importlib

    real = importlib.import_module

    def fake(name, *args):
        if name.startswith("stl"):
            raise ImportError(name)
        return real(name, *args)

    write_stl(tmp_path / "z.stl", HeightMap(np.zeros((2, 2)), (1.0, 1.0)))
    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(InputError, match=r"numpy-stl.*lumiform\[formats\]"):
        read_stl_triangles(tmp_path / "z.stl")


# ------------------------------------------------------------------ recipes


_HEIGHT = '[[measurement]]\nname = "h"\ntool = "height"\nnominal = 1\ntol = 0.1\n'

RECIPE = """name = "cad-part"
[reference]
{ref}
[[defect_rule]]
name = "dents"
threshold_mm = 0.5
min_area_mm2 = 1.0
"""


def test_recipe_with_cad_validates_and_hashes():
    r = parse_recipe(RECIPE.format(ref='cad = "part.stl"\ncad_base_mm = 0.0'))
    assert r.reference is not None
    assert (r.reference.cad, r.reference.cad_base_mm) == ("part.stl", 0.0)
    assert r.reference.heightmap is None and r.reference.golden_model is None
    assert r.to_dict()["reference"]["cad"] == "part.stl"
    other = parse_recipe(RECIPE.format(ref='cad = "part.stl"'))
    assert other.reference is not None and other.reference.cad_base_mm is None
    assert other.content_hash != r.content_hash
    # a recipe without cad keeps its canonical form (and hash) of before
    plain = parse_recipe(RECIPE.format(ref='heightmap = "g.tiff"'))
    assert "cad" not in plain.to_dict()["reference"]


@pytest.mark.parametrize(
    ("ref", "match"),
    [
        ('cad = "part.stl"\nheightmap = "g.tiff"', "exactly one of.*got heightmap and cad"),
        ('cad = "part.stl"\ngolden_model = "g.npz"', "exactly one of"),
        ('cad = "part.step"', r"must name an \.stl or \.ply file"),
        ('heightmap = "g.tiff"\ncad_base_mm = 0.0', "only to a CAD reference"),
        ('cad = "part.stl"\ncad_base_mm = "0 mm"', "must be a number"),
        ("align = true", "exactly one of"),
    ],
)
def test_recipe_cad_errors(ref, match):
    with pytest.raises(InputError, match=match):
        parse_recipe(RECIPE.format(ref=ref))


def test_reference_for_renders_the_cad_model_on_the_measured_grid(tmp_path):
    hm = _truth_map(BOX)
    write_stl(tmp_path / "part.stl", hm)
    (tmp_path / "r.toml").write_text(RECIPE.format(ref='cad = "part.stl"\ncad_base_mm = 0.0'))
    recipe = read_recipe(tmp_path / "r.toml")
    with pytest.raises(InputError, match="reference_for"):
        read_reference(recipe)
    ref = reference_for(recipe, hm)
    assert isinstance(ref, HeightMap)
    assert ref.shape == hm.shape and ref.pixel_size_mm == hm.pixel_size_mm
    assert ref.meta["source"] == str(tmp_path / "part.stl")
    np.testing.assert_allclose(ref.z_mm, hm.z_mm, atol=1e-5)
    good = inspect_heightmap(hm, recipe, reference=ref)
    assert good.verdict == "PASS"
    dented = np.array(hm.z_mm)
    dented[38:44, 48:54] -= 2.0
    assert inspect_heightmap(hm.with_z(dented), recipe, reference=ref).verdict == "FAIL"
    with pytest.raises(InputError, match="HeightMap"):
        reference_for(recipe, hm.z_mm)  # type: ignore[arg-type]


def _write_triangles(path, tri):
    from stl import mesh

    data = np.zeros(len(tri), dtype=mesh.Mesh.dtype)
    data["vectors"] = tri.astype(np.float32)
    mesh.Mesh(data).save(str(path))


def test_reference_for_other_references_and_a_model_off_the_map(tmp_path):
    hm = _truth_map(BOX)
    assert reference_for(parse_recipe('name = "p"\n' + _HEIGHT), hm) is None
    (tmp_path / "g.tiff").write_bytes(b"")  # read_reference's own checks still apply
    (tmp_path / "r.toml").write_text(RECIPE.format(ref='heightmap = "g.tiff"'))
    with pytest.raises(InputError):
        reference_for(read_recipe(tmp_path / "r.toml"), hm)
    # a hand-made cube 100 mm off the origin misses a 25 × 16 mm map
    _write_triangles(tmp_path / "far.stl", _cube(100.0, 110.0, 0.0, 10.0, 0.0, 5.0))
    (tmp_path / "r.toml").write_text(RECIPE.format(ref='cad = "far.stl"'))
    with pytest.raises(InputError, match="covers no pixel"):
        reference_for(read_recipe(tmp_path / "r.toml"), hm)
    # the same cube at the origin, read back from a numpy-stl file
    _write_triangles(tmp_path / "far.stl", _cube(-5.0, 5.0, -3.0, 3.0, 0.0, 4.0))
    ref = reference_for(read_recipe(tmp_path / "r.toml"), hm)
    assert isinstance(ref, HeightMap)
    assert np.nanmax(ref.z_mm) == 4.0 and np.isnan(ref.z_mm).any()


# ------------------------------------------------------------------------- PLY meshes


def _write_ply(path, points, cells, *, binary=True):
    """A PLY file written by meshio directly (independent of lumiform's writers)."""
    import meshio

    mesh = meshio.Mesh(np.asarray(points, dtype=np.float64), cells)
    meshio.write(str(path), mesh, file_format="ply", binary=binary)


def _pyramid_mesh(a=10.0, b=8.0, h=6.0):
    """Apex (0, 0, h) over the base rectangle |x| <= a, |y| <= b: 4 faces + a 2-triangle base."""
    points = [[-a, -b, 0.0], [a, -b, 0.0], [a, b, 0.0], [-a, b, 0.0], [0.0, 0.0, h]]
    sides = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]
    base = [[0, 2, 1], [0, 3, 2]]
    return points, [("triangle", np.array(sides + base, dtype=np.int32))]


@pytest.mark.parametrize("binary", [True, False])
def test_ply_pyramid_renders_to_the_analytic_height_map(tmp_path, binary):
    pytest.importorskip("meshio")
    from lumiform.io.cad import read_cad_triangles, read_ply_triangles

    points, cells = _pyramid_mesh()
    _write_ply(tmp_path / "pyr.ply", points, cells, binary=binary)
    tri = read_ply_triangles(tmp_path / "pyr.ply")
    assert tri.shape == (6, 3, 3) and tri.dtype == np.float64
    np.testing.assert_array_equal(read_cad_triangles(tmp_path / "pyr.ply"), tri)
    hm = render_heightmap(tri, shape=SHAPE, pixel_size_mm=PIXEL, base_mm=0.0)
    # analytic: z = h (1 - max(|x|/a, |y|/b)) on the base, 0 outside; planar facets are
    # rendered exactly at the pixel centres (float64 PLY: to rounding)
    x, y = hm.coordinates_mm()
    u = np.maximum(np.abs(x) / 10.0, np.abs(y) / 8.0)
    expected = np.where(u < 1, 6.0 * (1 - u), 0.0)
    np.testing.assert_allclose(hm.z_mm, expected, rtol=0, atol=1e-12)
    assert hm.z_mm.max() == 6.0  # the apex sits on the centre pixel


def test_ply_box_of_quads_is_split_into_triangles(tmp_path):
    pytest.importorskip("meshio")
    from lumiform.io.cad import read_ply_triangles

    # a closed box 10.2 x 6.2 x 4 mm of six quads, walls between pixel centres
    x0, x1, y0, y1, z0, z1 = -5.1, 5.1, -3.1, 3.1, 1.0, 5.0
    v = [[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)]
    quads = np.array(
        [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)],
        dtype=np.int32,
    )
    _write_ply(tmp_path / "box.ply", v, [("quad", quads)], binary=False)
    tri = read_ply_triangles(tmp_path / "box.ply")
    assert tri.shape == (12, 3, 3)
    hm = render_heightmap(tri, shape=SHAPE, pixel_size_mm=PIXEL)
    x, y = hm.coordinates_mm()
    inside = (np.abs(x) < 5.1) & (np.abs(y) < 3.1)
    assert np.all(hm.z_mm[inside] == 5.0) and np.isnan(hm.z_mm[~inside]).all()
    # the same box as 12 triangles renders identically
    np.testing.assert_array_equal(
        render_heightmap(_cube(x0, x1, y0, y1, z0, z1), shape=SHAPE, pixel_size_mm=PIXEL).z_mm,
        hm.z_mm,
    )


def test_ply_reference_in_a_recipe_passes_the_truth_and_fails_a_dent(tmp_path):
    pytest.importorskip("meshio")
    points, cells = _pyramid_mesh()
    _write_ply(tmp_path / "part.ply", points, cells)
    (tmp_path / "r.toml").write_text(RECIPE.format(ref='cad = "part.ply"\ncad_base_mm = 0.0'))
    recipe = read_recipe(tmp_path / "r.toml")
    x, y = HeightMap(np.zeros(SHAPE), PIXEL).coordinates_mm()
    u = np.maximum(np.abs(x) / 10.0, np.abs(y) / 8.0)
    truth = HeightMap(np.where(u < 1, 6.0 * (1 - u), 0.0), PIXEL)
    ref = reference_for(recipe, truth)
    assert isinstance(ref, HeightMap) and ref.meta["source"] == str(tmp_path / "part.ply")
    assert inspect_heightmap(truth, recipe, reference=ref).verdict == "PASS"
    dented = np.array(truth.z_mm)
    dented[35:42, 45:52] -= 1.0  # 7 x 7 px = 1.75 x 1.4 mm, 1 mm deep
    result = inspect_heightmap(truth.with_z(dented), recipe, reference=ref)
    assert result.verdict == "FAIL" and [d.kind for d in result.defects] == ["dent"]
    assert result.defects[0].area_mm2 == pytest.approx(49 * 0.25 * 0.2)


def test_ply_without_faces_or_with_bad_indices_is_rejected(tmp_path):
    pytest.importorskip("meshio")
    from lumiform.io.cad import read_cad_triangles, read_ply_triangles
    from lumiform.io.formats import write_ply

    write_ply(tmp_path / "cloud.ply", _truth_map("pyramid-20"), kind="points")
    with pytest.raises(InputError, match="no faces: a CAD reference needs a mesh"):
        read_ply_triangles(tmp_path / "cloud.ply")
    # lumiform's own mesh export reads back as its triangles
    write_ply(tmp_path / "mesh.ply", _truth_map("pyramid-20"), kind="mesh")
    assert read_cad_triangles(tmp_path / "mesh.ply").shape == (2 * 80 * 100, 3, 3)
    points, _cells = _pyramid_mesh()
    _write_ply(tmp_path / "bad.ply", points, [("triangle", np.array([[0, 1, 9]], np.int32))])
    with pytest.raises(InputError, match="refers to vertex 9, but only 5 vertices"):
        read_ply_triangles(tmp_path / "bad.ply")
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\n")
    with pytest.raises(InputError, match="cannot read PLY file"):
        read_ply_triangles(tmp_path / "junk.ply")
    with pytest.raises(InputError, match=r"end in \.stl or \.ply"):
        read_cad_triangles(tmp_path / "part.obj")
    with pytest.raises(InputError, match=r"end in \.ply"):
        read_ply_triangles(tmp_path / "part.stl")
