"""lumiform.inspect: recipes, alignment, golden model, defects, verdicts, results files.

Truth is analytic: pyramids from ``sim.render_truth`` and defects of known shape
(flat-bottomed pocket, paraboloid bump, straight groove, cut-off corner) whose
area, depth and volume follow from their formulas.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lumiform._grid import grid_mm
from lumiform.errors import InputError
from lumiform.inspect import (
    build_golden_model,
    compare,
    find_defects,
    inspect_heightmap,
    parse_recipe,
    rejudge,
)
from lumiform.inspect.compare import align
from lumiform.sim import render_truth
from lumiform.sim.parts import Pyramid
from lumiform.store.files import (
    read_golden_model,
    read_recipe,
    read_reference,
    read_result,
    write_golden_model,
    write_result,
)
from lumiform.types import HeightMap

RECIPE = """\
name = "pyramid-50"   # the seed's pyramid

[reference]
heightmap = "golden.tiff"
align = false

[[measurement]]
name = "height"
tool = "height"
unit = "mm"
nominal = 25.0
tol = 0.1

[[measurement]]
name = "width"
tool = "width"
min = 49.5
max = 50.5

[[defect_rule]]
name = "dents"
kinds = ["dent", "crack", "missing"]
threshold_mm = 0.05
min_area_mm2 = 1.0
max_count = 0
"""


def _line(text: str, start: str) -> str:
    """``"line N"`` of the first line of `text` starting with `start`."""
    lines = text.splitlines()
    return f"line {next(i for i, ln in enumerate(lines, 1) if ln.startswith(start))}"


def _error(text: str) -> str:
    with pytest.raises(InputError) as info:
        parse_recipe(text, source="r.toml")
    return str(info.value)


# ------------------------------------------------------------------ recipes


def test_recipe_parses_limits():
    r = parse_recipe(RECIPE)
    assert [m.name for m in r.measurements] == ["height", "width"]
    assert (r.measurements[0].lower, r.measurements[0].upper) == pytest.approx((24.9, 25.1))
    assert r.defect_rules[0].kinds == ("dent", "crack", "missing")
    assert r.reference is not None and r.reference.align is False


def test_recipe_unknown_key_names_line_and_key():
    text = RECIPE.replace("min = 49.5", "minn = 49.5")
    line = text.splitlines().index("minn = 49.5") + 1
    msg = _error(text)
    assert f"r.toml, line {line}" in msg and "'minn'" in msg and "#2" in msg
    assert "Did you mean 'min'" in msg


def test_recipe_wrong_unit_and_number_with_unit():
    msg = _error(RECIPE.replace('unit = "mm"', 'unit = "um"'))
    assert _line(RECIPE, "unit") in msg and "'unit'" in msg and "measures in mm" in msg
    msg = _error(RECIPE.replace("tol = 0.1", 'tol = "0.1 mm"'))
    assert _line(RECIPE, "tol") in msg and "'tol'" in msg and "bare number" in msg


def test_recipe_contradictory_tolerances():
    msg = _error(RECIPE.replace("max = 50.5", "max = 49.0"))
    assert _line(RECIPE, "max") in msg and "contradictory" in msg
    msg = _error(RECIPE.replace("tol = 0.1", "tol = 0.1\ntol_plus = 0.2"))
    assert _line(RECIPE, "tol") in msg and "either 'tol'" in msg
    msg = _error(RECIPE.replace("min = 49.5", "min = 49.5\nnominal = 50\ntol = 1"))
    assert "contradicts" in msg or "either" in msg


def test_recipe_syntax_error_and_missing_keys():
    msg = _error(RECIPE.replace("tol = 0.1", "tol = = 0.1"))
    assert "not valid TOML" in msg and _line(RECIPE, "tol") in msg
    msg = _error(RECIPE.replace('tool = "width"\n', ""))
    # a missing key is located at its table's header: the second [[measurement]]
    second = RECIPE.splitlines().index("[[measurement]]", 10) + 1
    assert "'tool'" in msg and "required" in msg and f"line {second}" in msg
    msg = _error(RECIPE.replace('tool = "width"', 'tool = "widht"'))
    assert "Did you mean 'width'" in msg
    msg = _error(RECIPE.replace("threshold_mm = 0.05", "threshold_sigma = 3"))
    assert "golden model" in msg


def test_recipe_hash_stable_across_order_whitespace_and_int_float():
    a = parse_recipe(RECIPE)
    shuffled = """
# same recipe, keys reordered, comments, ints for floats
[[measurement]]
tol   =   0.1
nominal = 25
unit = "mm"
tool = "height"
name = "height"
[[measurement]]
max = 50.5
min = 49.5
name = "width"
tool = "width"

[reference]
align = false
heightmap = "golden.tiff"

[[defect_rule]]
max_count = 0
min_area_mm2 = 1
threshold_mm = 0.05
kinds = ["dent", "crack", "missing"]
name = "dents"
"""
    b = parse_recipe('name = "pyramid-50"\n' + shuffled)
    assert a.content_hash == b.content_hash and a.content_hash.startswith("sha256:")
    assert len(a.content_hash) == len("sha256:") + 64
    c = parse_recipe(RECIPE.replace("tol = 0.1", "tol = 0.2"))
    assert c.content_hash != a.content_hash


# ------------------------------------------------------------------ alignment

SHAPE, PX = (120, 120), (0.5, 0.5)


def _pyramid_ref(shape=SHAPE, px=PX) -> HeightMap:
    return HeightMap(render_truth("pyramid-50", shape, px).height_mm, px)


def _moved(shape, px, theta_rad, t_mm, offset_mm=0.0, slope=(0.0, 0.0), noise_mm=0.0, seed=0):
    """Measured map: the pyramid rotated by theta, shifted by t, plus a plane and noise."""
    x, y = grid_mm(shape, px)
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    ux, uy = x - t_mm[0], y - t_mm[1]
    z, _n, _inside = Pyramid(50.0, 50.0, 25.0).evaluate(c * ux + s * uy, -s * ux + c * uy)
    z = z + offset_mm + slope[0] * x + slope[1] * y
    if noise_mm:
        z = z + np.random.default_rng(seed).normal(0.0, noise_mm, shape)
    return HeightMap(z, px)


def test_alignment_recovers_shift_rotation_offset_tilt():
    ref = _pyramid_ref()
    meas = _moved(SHAPE, PX, np.radians(1.5), (1.23, -0.71), 0.3, (0.002, -0.001), 0.005)
    a = align(meas, ref)
    # tolerances: 1/50 pixel in-plane, 0.02° and 5 µm in height (noise 5 µm, 14 400 pixels)
    assert a.ok
    assert a.shift_x_mm == pytest.approx(1.23, abs=0.01)
    assert a.shift_y_mm == pytest.approx(-0.71, abs=0.01)
    assert a.rotation_deg == pytest.approx(1.5, abs=0.02)
    assert a.offset_mm == pytest.approx(0.3, abs=0.005)
    assert (a.slope_x, a.slope_y) == pytest.approx((0.002, -0.001), abs=2e-4)
    dev = compare(meas, ref).deviation.z_mm
    inner = np.isfinite(dev)
    assert np.sqrt(np.nanmean(dev[inner] ** 2)) < 0.03  # noise plus flank interpolation


LSHAPE, LPX = (480, 640), (0.15, 0.15)  # large enough for the coarse-to-fine path (4×)


def test_alignment_coarse_to_fine_rotation_and_missing_corner():
    ref = _pyramid_ref(LSHAPE, LPX)
    meas = _moved(LSHAPE, LPX, np.radians(0.8), (0.53, -0.31), 0.2, (0.001, -0.0005), 0.003)
    x, y = grid_mm(LSHAPE, LPX)
    # a 4 mm corner of the part cut off (in the part's frame, shifted with it): with full
    # whitening the phase correlation peak went to the corner's edges, 5 mm away
    u, v = x - 0.53, y + 0.31
    cut = meas.with_z(np.where((u > 21) & (v > 21), 0.2 + 0.001 * x - 0.0005 * y, meas.z_mm))
    for hm in (meas, cut):
        a = align(hm, ref, max_shift_mm=2.0)
        assert a.ok and a.n_samples > 10000
        assert (a.shift_x_mm, a.shift_y_mm) == pytest.approx((0.53, -0.31), abs=0.005)
        assert a.rotation_deg == pytest.approx(0.8, abs=0.01)
        assert a.offset_mm == pytest.approx(0.2, abs=0.003)
        assert (a.slope_x, a.slope_y) == pytest.approx((0.001, -0.0005), abs=1e-4)


def test_alignment_identity_unbiased_and_resampling_exact():
    ref = _pyramid_ref(LSHAPE, LPX)
    still = _moved(LSHAPE, LPX, 0.0, (0.0, 0.0), noise_mm=0.005, seed=3)
    a = align(still, ref)
    # without smoothing, interpolated noise pulls the rotation off (~0.015° at 1296 px)
    assert abs(a.rotation_deg) < 0.003 and np.hypot(a.shift_x_mm, a.shift_y_mm) < 0.003
    moved = _moved(LSHAPE, LPX, np.radians(1.1), (0.71, 0.37), 0.1, (0.001, 0.0))
    b = align(moved, ref)
    fast = compare(moved, ref).deviation.z_mm
    exact = compare(moved, ref, exact=True).deviation.z_mm
    both = np.isfinite(fast) & np.isfinite(exact)
    assert both.sum() > 0.95 * np.isfinite(exact).sum()
    # warpAffine's 1/32-pixel weights: at most |grad z| * pixel / 45; |grad z| is 1 on the
    # flanks and sqrt(2) in the cells across a ridge
    err = np.abs(fast[both] - exact[both])
    assert np.max(err) <= np.sqrt(2) * LPX[0] / 45 and np.median(err) < 1e-3
    assert b.rotation_deg == pytest.approx(1.1, abs=0.01)


def test_plane_leveling_on_a_subsample_matches_the_full_fit():
    from lumiform.inspect.inspection import _level
    from lumiform.measure import level_plane

    hm = _moved(LSHAPE, LPX, 0.0, (0.3, 0.2), 0.4, (0.003, -0.002), 0.005, seed=5)
    fast, full = _level(hm), level_plane(hm)[0]
    assert fast.meta["leveling"]["stride_px"] == 2
    assert np.nanmax(np.abs(fast.z_mm - full.z_mm)) < 2e-4
    small = _moved(SHAPE, PX, 0.0, (0.0, 0.0), 0.4, (0.003, -0.002))
    assert np.array_equal(_level(small).z_mm, level_plane(small)[0].z_mm)  # small: the same


def test_alignment_rejects_other_grid():
    ref = _pyramid_ref()
    with pytest.raises(InputError, match="pixel size"):
        align(HeightMap(ref.z_mm, (0.4, 0.4)), ref)
    with pytest.raises(InputError, match="shape"):
        align(HeightMap(ref.z_mm[:-1], PX), ref)
    with pytest.raises(InputError, match="max_shift_mm"):
        align(_moved(SHAPE, PX, 0.0, (4.0, 0.0)), ref, max_shift_mm=1.0)


def test_golden_model_flags_dent_not_noise():
    shape, px = (90, 90), (0.7, 0.7)
    rng = np.random.default_rng(1)
    good = [
        _moved(
            shape,
            px,
            0.0,
            tuple(rng.uniform(-0.3, 0.3, 2)),
            rng.uniform(-0.05, 0.05),
            noise_mm=0.01,
            seed=k,
        )
        for k in range(6)
    ]
    model = build_golden_model(good)
    # bilinear resampling in the alignment averages neighbouring noise, so the spread of
    # 10 µm noise comes out lower (about 0.7×); it must stay of that order, not vanish
    assert model.n_parts == 6 and 0.005 < np.nanmedian(model.spread_mm) < 0.012
    x, y = grid_mm(shape, px)
    fresh = _moved(shape, px, 0.0, (0.2, -0.1), noise_mm=0.01, seed=99)
    cmp_good = compare(fresh, model)
    assert not find_defects(
        cmp_good.deviation,
        threshold_mm=0.05,
        score=cmp_good.score,
        threshold_sigma=5.0,
        min_area_mm2=1.0,
    )
    pocket = (x - 8.0) ** 2 + (y - 4.0) ** 2 < 3.0**2  # in the measured frame
    dented = fresh.with_z(np.where(pocket, fresh.z_mm - 0.1, fresh.z_mm))
    cmp_bad = compare(dented, model)
    found = find_defects(
        cmp_bad.deviation,
        threshold_mm=0.05,
        score=cmp_bad.score,
        threshold_sigma=5.0,
        min_area_mm2=1.0,
    )
    assert len(found) == 1 and found[0].kind == "dent"
    assert found[0].max_depth_mm == pytest.approx(0.1, abs=0.04)
    # the pocket, 28.3 mm², minus its rim on the flank's interpolation: within 25 %
    assert found[0].area_mm2 == pytest.approx(np.pi * 9.0, rel=0.25)
    assert found[0].centroid_mm == pytest.approx((8.0 - 0.2, 4.0 + 0.1), abs=0.5)


# ------------------------------------------------------------------ defects

DSHAPE, DPX = (240, 240), (0.25, 0.25)


def _defective():
    """Pyramid-50 with a pocket, a bump, a groove and a cut-off corner; the truths."""
    ref = _pyramid_ref(DSHAPE, DPX)
    x, y = grid_mm(DSHAPE, DPX)
    z = np.array(ref.z_mm)
    pocket = (x + 12.125) ** 2 + (y - 5.125) ** 2 < 3.0**2
    z[pocket] -= 0.1
    rho2 = (x - 12.125) ** 2 + (y - 5.125) ** 2
    z += np.where(rho2 < 9.0, 0.2 * (1 - rho2 / 9.0), 0.0)
    u = (x - 0.0) * np.cos(np.radians(30)) + (y + 12.0) * np.sin(np.radians(30))
    v = -(x - 0.0) * np.sin(np.radians(30)) + (y + 12.0) * np.cos(np.radians(30))
    groove = (np.abs(u) < 7.5) & (np.abs(v) < 0.3)
    z[groove] -= 0.08
    corner = (x > 15) & (y > 15)
    z[corner] = 0.0
    return ref, ref.with_z(z), {"pocket": pocket, "groove": groove, "corner": corner}


def test_defects_classified_with_analytic_sizes():
    ref, meas, truth = _defective()
    dev = meas.with_z(meas.z_mm - ref.z_mm)
    found = find_defects(dev, threshold_mm=0.05, reference=ref)
    by_kind = {d.kind: d for d in found}
    assert sorted(by_kind) == ["bump", "crack", "dent", "missing"] and len(found) == 4
    dent = by_kind["dent"]  # flat pocket r = 3 mm (12 px), 0.1 mm deep
    # exactly the pixels of the pocket; π r² within 4 % (a disk of 12 px centred on a pixel
    # leaves out its boundary lattice points: 437 px against 452.4)
    assert dent.area_mm2 == pytest.approx(truth["pocket"].sum() * 0.0625, rel=1e-12)
    assert dent.area_mm2 == pytest.approx(np.pi * 9.0, rel=0.04)
    assert dent.max_depth_mm == pytest.approx(0.1, abs=1e-9)
    assert dent.volume_mm3 == pytest.approx(dent.area_mm2 * 0.1, rel=1e-9)
    assert dent.centroid_mm == pytest.approx((-12.125, 5.125), abs=0.01)
    assert dent.peak_deviation_mm < 0
    bump = by_kind["bump"]  # paraboloid a = 3, h = 0.2, found above t = 0.05
    a2, h, t = 9.0, 0.2, 0.05
    r2 = a2 * (1 - t / h)
    # volume against the local fit over the region and its walls (2 px = 0.5 mm beyond
    # r = 2.6 mm): the whole paraboloid, π a² h / 2
    assert bump.volume_mm3 == pytest.approx(np.pi * a2 * h / 2, rel=0.01)
    # area = volume / the mean level of the core (the region r² < r2 eroded by two
    # pixels, r_c ≈ sqrt(r2) − 0.5): h (1 − r_c² / (2 a²)) over it; within 6 % (the
    # erosion is by a 5 × 5 square, deeper than 0.5 mm along the diagonals)
    rc2 = (np.sqrt(r2) - 0.5) ** 2
    level = h * (1 - rc2 / (2 * a2))
    assert bump.area_mm2 == pytest.approx(np.pi * a2 * h / 2 / level, rel=0.06)
    assert bump.max_depth_mm == pytest.approx(h, rel=0.01)
    assert bump.depth_mm == pytest.approx(h, rel=0.01)  # pointed: the peak (no noise)
    crack = by_kind["crack"]  # 15 × 0.6 mm groove at 30°
    assert crack.length_mm == pytest.approx(15.0, rel=0.05)
    assert crack.width_mm == pytest.approx(0.6, rel=0.35)
    assert crack.area_mm2 == pytest.approx(truth["groove"].sum() * 0.0625)
    missing = by_kind["missing"]  # corner square [15, 25]²: volume ∫∫ (25 − max(x, y)) = 333.3
    # area = volume / the mean of the core (eroded by two pixels, so a little deeper
    # than the mean over the corner, 10/3): within 6 %
    assert missing.area_mm2 == pytest.approx(100.0, rel=0.06)
    assert missing.volume_mm3 == pytest.approx(1000.0 / 3.0, rel=0.01)
    assert missing.bbox_mm == pytest.approx((15.0, 15.0, 25.0, 25.0), abs=0.26)


def test_invalid_border_and_edge_ringing_not_reported():
    z = np.zeros((80, 80))
    z[:5], z[-5:], z[:, :5], z[:, -5:] = np.nan, np.nan, np.nan, np.nan
    z[5, 10:40] = 0.5  # ringing next to the invalid border
    z[20:30, 6] = -0.4
    z[40, 40] = np.nan  # an invalid pixel inside, with a spike beside it
    z[40, 41] = 0.7
    hm = HeightMap(z, (0.1, 0.1))
    assert find_defects(hm, threshold_mm=0.05) == ()
    assert len(find_defects(hm, threshold_mm=0.05, edge_margin_px=0)) == 3
    with pytest.raises(InputError, match="threshold"):
        find_defects(hm)


# ------------------------------------------------------------------ verdicts and files


def test_verdict_rejudge_and_result_roundtrip(tmp_path):
    ref, meas, _truth = _defective()
    only_dent = np.where(np.isfinite(meas.z_mm), ref.z_mm, np.nan)
    x, y = grid_mm(DSHAPE, DPX)
    only_dent[(x + 12.125) ** 2 + (y - 5.125) ** 2 < 3.0**2] -= 0.1
    recipe = parse_recipe(RECIPE)
    good = inspect_heightmap(ref, recipe, reference=ref)
    assert good.verdict == "PASS" and good.exit_code == 0 and not good.defects
    bad = inspect_heightmap(meas.with_z(only_dent), recipe, reference=ref)
    assert bad.verdict == "FAIL" and bad.exit_code == 1
    verdicts = {j.name: j.verdict for j in bad.judgements}
    assert verdicts == {"height": "PASS", "width": "PASS", "dents": "FAIL"}
    assert "dent at (-12.12, 5.12) mm" in bad.reasons[0]
    assert bad.recipe_hash == recipe.content_hash

    path = tmp_path / "result.json"
    write_result(path, bad)
    json.loads(path.read_text())  # plain JSON, no NaN
    stored = read_result(path)
    assert stored.verdict == "FAIL" and stored.defects == bad.defects

    lenient = parse_recipe(RECIPE.replace("min_area_mm2 = 1.0", "min_area_mm2 = 50.0"))
    again = rejudge(stored, lenient)
    assert again.verdict == "PASS" and again.recipe_hash == lenient.content_hash
    assert again.meta["rejudged_from"] == recipe.content_hash
    tight = parse_recipe(
        RECIPE.replace("min_area_mm2 = 1.0", "min_area_mm2 = 50.0").replace(
            "nominal = 25.0", "nominal = 24.0"
        )
    )
    flipped = rejudge(again.to_dict(), tight)
    assert flipped.verdict == "FAIL" and "above the upper limit 24.1" in flipped.reasons[0]
    with pytest.raises(InputError, match="did not search"):
        rejudge(stored, parse_recipe(RECIPE.replace("threshold_mm = 0.05", "threshold_mm = 0.02")))


def test_inspect_needs_reference_and_files(tmp_path):
    recipe = parse_recipe(RECIPE)
    ref = _pyramid_ref((60, 60), (1.0, 1.0))
    with pytest.raises(InputError, match="pass `reference`"):
        inspect_heightmap(ref, recipe)
    (tmp_path / "r.toml").write_text(
        RECIPE.replace("golden.tiff", "golden.npz").replace("heightmap =", "golden_model =")
    )
    model = build_golden_model([ref, ref, ref], align_parts=False)
    write_golden_model(tmp_path / "golden.npz", model)
    loaded = read_reference(read_recipe(tmp_path / "r.toml"))
    assert np.array_equal(loaded.mean.z_mm, model.mean.z_mm)  # type: ignore[union-attr]
    assert read_golden_model(tmp_path / "golden.npz").n_parts == 3
    with pytest.raises(InputError, match="not a lumiform inspection result"):
        (tmp_path / "x.json").write_text('{"format": "other"}')
        read_result(tmp_path / "x.json")


def test_recipe_reconstruction_table():
    """[reconstruction] chooses how a scan is reconstructed; it is part of the hash."""
    import pytest

    from lumiform.errors import InputError
    from lumiform.inspect import parse_recipe

    base = 'name = "p"\n'
    judged = '[[measurement]]\nname = "h"\ntool = "height"\nmax = 1\n'  # after the tables
    plain = parse_recipe(base + judged)
    chosen = parse_recipe(
        base + '[reconstruction]\nmethod = "robust"\nintegrator = "poisson"\n' + judged
    )
    assert (plain.reconstruction.method, plain.reconstruction.integrator) == ("ls", "dct")
    assert (chosen.reconstruction.method, chosen.reconstruction.integrator) == (
        "robust",
        "poisson",
    )
    assert not chosen.reconstruction.near_light
    assert chosen.content_hash != plain.content_hash
    with pytest.raises(
        InputError, match=r"line 3: key 'method' in \[reconstruction\]: must be one of"
    ):
        parse_recipe(base + '[reconstruction]\nmethod = "magic"\n' + judged)
    with pytest.raises(InputError, match="near_light"):
        parse_recipe(base + "[reconstruction]\nnear_light = 1\n" + judged)


# ------------------------------------------------------------------ polygons and lines


_SHAPES = """\
name = "shapes"

[reference]
heightmap = "golden.tiff"
align = false

[[measurement]]
name = "top flatness"
tool = "flatness"
max = 0.01
polygon_mm = [[-4, -4], [4, -4], [0, 4]]

[[measurement]]
name = "across"
tool = "profile_height"
unit = "mm"
nominal = 25.0
tol = 0.2
line_mm = [-35, 0, 35, 0]

[[defect_rule]]
name = "dents in the triangle"
threshold_mm = 0.05
max_count = 0
polygon_mm = [[-30, -30], [30, -30], [-30, 30]]
"""


def test_polygon_regions_and_profile_lines_against_analytic_maps():
    # truth: a 10 mm plateau (flat to 1e-12) on a zero base; the pyramid's apex is 25 mm
    px = (0.25, 0.25)
    x, y = grid_mm((320, 320), px)
    plateau = HeightMap(np.where((np.abs(x) < 5) & (np.abs(y) < 5), 10.0, 0.0), px)
    recipe = parse_recipe(_SHAPES)
    spec = recipe.measurements[0]
    assert spec.polygon_mm == ((-4.0, -4.0), (4.0, -4.0), (0.0, 4.0)) and spec.region_mm is None
    assert recipe.measurements[1].line_mm == (-35.0, 0.0, 35.0, 0.0)
    flat = inspect_heightmap(plateau, recipe, reference=plateau)
    assert flat.measurements["top flatness"] == pytest.approx(0.0, abs=1e-9)  # inside the top only
    wide = _SHAPES.replace("[[-4, -4], [4, -4], [0, 4]]", "[[-6, -6], [6, -6], [0, 6]]")
    edge = inspect_heightmap(plateau, parse_recipe(wide), reference=plateau)
    # now it reaches the base: flatness is the peak-to-valley about the least-squares plane,
    # computed here over the pixels matplotlib's Path finds inside the triangle
    from matplotlib.path import Path as MplPath

    tri = MplPath([(-6, -6), (6, -6), (0, 6)])
    pts = np.column_stack([x.ravel(), y.ravel()])
    sel = tri.contains_points(pts)
    A = np.column_stack([pts[sel], np.ones(sel.sum())])
    z = plateau.z_mm.ravel()[sel]
    residual = z - A @ np.linalg.lstsq(A, z, rcond=None)[0]
    assert edge.measurements["top flatness"] == pytest.approx(np.ptp(residual), rel=1e-6)
    pyramid = HeightMap(render_truth("pyramid-50", (320, 320), px).height_mm, px)
    result = inspect_heightmap(pyramid, recipe, reference=pyramid)
    assert result.measurements["across"] == pytest.approx(25.0, abs=0.25)  # apex minus base
    # a defect counts for a polygon rule only with its centroid inside the polygon
    dent_in = np.where((x + 10) ** 2 + (y + 10) ** 2 < 4, pyramid.z_mm - 0.2, pyramid.z_mm)
    dent_out = np.where((x - 12) ** 2 + (y - 12) ** 2 < 4, pyramid.z_mm - 0.2, pyramid.z_mm)
    inside = inspect_heightmap(pyramid.with_z(dent_in), recipe, reference=pyramid)
    outside = inspect_heightmap(pyramid.with_z(dent_out), recipe, reference=pyramid)
    rule = "dents in the triangle"
    assert len(inside.defects) == 1 and len(outside.defects) == 1
    assert [j.passed for j in inside.judgements if j.name == rule] == [False]
    assert [j.passed for j in outside.judgements if j.name == rule] == [True]
    # the shapes are in the canonical form and the hash; recipes without them keep theirs
    data = recipe.to_dict()
    assert data["measurement"][0]["polygon_mm"] == [[-4.0, -4.0], [4.0, -4.0], [0.0, 4.0]]
    assert "polygon_mm" not in parse_recipe(RECIPE).to_dict()["measurement"][0]
    moved = _SHAPES.replace("[0, 4]]", "[0, 5]]")
    assert parse_recipe(moved).content_hash != recipe.content_hash


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            ("polygon_mm = [[-4, -4], [4, -4], [0, 4]]", "polygon_mm = [[0, 0], [1, 1]]"),
            "three or more",
        ),
        (
            ("polygon_mm = [[-4, -4], [4, -4], [0, 4]]", "polygon_mm = [[0, 0], [1, 1], [2, 2]]"),
            "no area",
        ),
        (
            (
                "polygon_mm = [[-4, -4], [4, -4], [0, 4]]",
                'polygon_mm = [[0, 0], [1, "x"], [2, 0]]',
            ),
            "corners",
        ),
        (("max = 0.01\n", "max = 0.01\nregion_mm = [-1, -1, 1, 1]\n"), "either 'region_mm' or"),
        (("line_mm = [-35, 0, 35, 0]", "line_mm = [1, 1, 1, 1]"), "zero length"),
        (("line_mm = [-35, 0, 35, 0]", ""), "needs 'line_mm'"),
        (('tool = "flatness"', 'tool = "flatness"\nline_mm = [0, 0, 1, 1]'), "takes no line"),
        (('tool = "profile_height"', 'tool = "height"'), "takes no line"),
    ],
)
def test_polygon_and_line_errors_name_the_key(change, message):
    old, new = change
    text = _SHAPES.replace(old, new, 1)
    assert text != _SHAPES
    assert message in _error(text)


# ---------------------------------------------------------------- ISO 25178 operators


class TestRecipeOperators:
    """Recipes name the ISO 25178 operators per measurement (issue 17)."""

    RECIPE = (
        'name = "texture"\n[[measurement]]\nname = "roughness"\ntool = "Sq"\nmax = 1.0\n{extra}'
    )

    def _recipe(self, extra: str):
        from lumiform.inspect import parse_recipe

        return parse_recipe(self.RECIPE.format(extra=extra), source="r.toml")

    def test_l_filter_removes_waviness(self):
        # roughness λ = 50 µm (A 1 µm) on waviness λ = 2 mm (A 20 µm): the recipe's
        # λc = 0.25 mm passes the roughness and keeps 1 − exp(−π(α λc/λ)²) = 1.1 % of
        # the waviness (ISO 16610-21): Sq = sqrt((A_r² T_r² + A_w² T_w²)/2), 1 %
        from lumiform.inspect import take_measurements
        from lumiform.measure import gaussian_transmission

        x = np.arange(1000) * 0.002
        z = 0.001 * np.sin(2 * np.pi * x / 0.05) + 0.02 * np.sin(2 * np.pi * x / 2.0)
        hm = HeightMap(np.tile(z, (300, 1)), (0.002, 0.002))  # 2 × 0.6 mm
        plain = self._recipe("")
        filtered = self._recipe('l_filter_mm = 0.25\nedge_mm = 0.25\nform = "plane"\n')
        sq_plain = take_measurements(hm, plain)["roughness"]
        sq_filtered = take_measurements(hm, filtered)["roughness"]
        assert sq_plain > 0.01  # the waviness dominates an unfiltered Sq
        t_r = 1 - gaussian_transmission(0.05, 0.25)
        t_w = 1 - gaussian_transmission(2.0, 0.25)
        want = np.sqrt(((0.001 * t_r) ** 2 + (0.02 * t_w) ** 2) / 2)
        assert sq_filtered == pytest.approx(want, rel=0.01)
        assert filtered.measurements[0].l_filter_mm == 0.25
        assert plain.content_hash != filtered.content_hash

    def test_hash_of_recipes_without_operators_unchanged(self):
        spec = self._recipe("").measurements[0]
        assert not spec.has_operators
        assert "l_filter_mm" not in self._recipe("").to_dict()["measurement"][0]

    @pytest.mark.parametrize(
        ("extra", "message"),
        [
            ('form = "cone"\n', "`form` must be one of"),
            ("l_filter_mm = 0\n", "must be a cut-off > 0"),
            ("s_filter_um = 900\nl_filter_mm = 0.8\n", "is not below λc"),
            ("robust = true\n", "a robust filter is an L-filter"),
            ('robust = "yes"\nl_filter_mm = 0.8\n', "must be true or false"),
        ],
    )
    def test_invalid_operators(self, extra, message):
        with pytest.raises(InputError, match=message):
            self._recipe(extra)

    def test_operators_only_on_areal_tools(self):
        from lumiform.inspect import parse_recipe

        text = 'name = "p"\n[[measurement]]\nname = "h"\ntool = "height"\nmax = 1.0\n'
        with pytest.raises(InputError, match="tool 'height' takes no ISO 25178 operators"):
            parse_recipe(text + "l_filter_mm = 0.8\n", source="r.toml")
