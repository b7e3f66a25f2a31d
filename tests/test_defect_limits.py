"""Defects at the rule's limits: sub-pixel area, depth against a local fit, the guard band.

Small generated cases (issue 18): flat-bottomed pits of exactly 1 mm² and 0.05 mm on a
0.075 mm grid, each pixel the mean depth over 8 × 8 points of its footprint (a sensor
integrates its pixel), on a tilted, offset surface with 2 µm white noise.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform.errors import InputError
from lumiform.inspect import find_defects, judge, parse_recipe
from lumiform.inspect.defects import Defect
from lumiform.types import HeightMap

PIXEL = 0.075
SHAPE = (48, 48)
DIAMETER = 2 * np.sqrt(1.0 / np.pi)  # 1 mm²


def pit_map(rng, centre_px, *, depth=0.05, diameter=DIAMETER, noise=0.002, bump=False):
    """A flat pit (or bump) of `diameter` at a sub-pixel centre, area-averaged per pixel."""
    s = 8
    sub = (np.arange(s) + 0.5) / s - 0.5
    rows, cols = np.indices(SHAPE, dtype=float)
    cover = np.zeros(SHAPE)
    for oy in sub:
        for ox in sub:
            r = np.hypot(cols + ox - centre_px[1], rows + oy - centre_px[0]) * PIXEL
            cover += r < diameter / 2
    cover /= s * s
    surface = 0.3 + 0.01 * cols * PIXEL - 0.02 * rows * PIXEL  # offset and tilt
    z = surface + (1 if bump else -1) * depth * cover + rng.normal(0, noise, SHAPE)
    return HeightMap(z - surface, (PIXEL, PIXEL)), float(cover.sum() * PIXEL**2)


RULE = """
name = "limits"
[reference]
heightmap = "golden.tiff"
[[defect_rule]]
name = "d"
threshold_mm = 0.025
min_area_mm2 = 1.0
min_depth_mm = 0.05
{extra}
"""


def test_area_subpixel_and_depth_unbiased_at_the_limits():
    """Over 30 placements: mean area 1 mm² within 0.01 (the pixel count above the
    threshold moves by 4 % between placements), mean depth 0.05 within 1 µm
    (the largest |deviation| is biased up by the noise, about +5 µm), and each
    measurement's stated uncertainty covers its error (|error| < 4 σ)."""
    rng = np.random.default_rng(18)
    areas, depths, counts, peaks = [], [], [], []
    for _ in range(30):
        centre = rng.uniform(20, 28, 2)
        hm, true_area = pit_map(rng, centre)
        assert true_area == pytest.approx(1.0, abs=0.003)  # the rendered footprint
        (d,) = find_defects(hm, threshold_mm=0.025)
        assert d.kind == "dent" and d.depth_mm is not None
        assert abs(d.area_mm2 - true_area) < 4 * d.area_sigma_mm2
        assert abs(d.depth_mm - 0.05) < 4 * d.depth_sigma_mm
        areas.append(d.area_mm2)
        depths.append(d.depth_mm)
        counts.append(d.n_pixels * PIXEL**2)
        peaks.append(d.max_depth_mm)
    assert np.mean(areas) == pytest.approx(1.0, abs=0.01)
    assert np.std(areas) < 0.02
    assert np.mean(depths) == pytest.approx(0.05, abs=0.001)
    assert np.mean(peaks) > 0.053  # what the largest deviation gives
    assert np.ptp(counts) > 0.03  # what the pixel count gives


def test_depth_against_local_fit_ignores_the_surrounding_slope():
    """A pit on a surface the deviation map still holds a slope of 0.01 in (an imperfect
    reference): the local fit takes the slope out, the depth stays 0.05."""
    rng = np.random.default_rng(3)
    hm, _ = pit_map(rng, (24.3, 23.6), noise=0.001)
    cols = np.indices(SHAPE)[1]
    sloped = hm.with_z(hm.z_mm + 0.01 * (cols - 24) * PIXEL)
    (d,) = find_defects(sloped, threshold_mm=0.025)
    assert d.depth_mm == pytest.approx(0.05, abs=0.002)
    assert d.area_mm2 == pytest.approx(1.0, abs=0.03)


@pytest.mark.parametrize("bump", [False, True])
def test_guard_band_finds_defects_exactly_at_the_limits(bump):
    """40 pits (bumps) of exactly 1 mm² and 0.05 mm: the default guard band (2σ) counts at
    least 95 % of them; comparing the measured values alone (guard_band = 0) counts about
    half (an unbiased measurement of a value at the limit falls below it half the time)."""
    rng = np.random.default_rng(7 + bump)
    guarded = parse_recipe(RULE.format(extra=""))
    plain = parse_recipe(RULE.format(extra="guard_band = 0.0"))
    hits = {"guarded": 0, "plain": 0}
    for _ in range(40):
        hm, _ = pit_map(rng, rng.uniform(20, 28, 2), bump=bump)
        defects = find_defects(hm, threshold_mm=0.025)
        hits["guarded"] += judge(guarded, {}, defects)[0] == "FAIL"
        hits["plain"] += judge(plain, {}, defects)[0] == "FAIL"
    assert hits["guarded"] >= 38, hits
    assert 8 <= hits["plain"] <= 32, hits


def test_guard_band_does_not_count_clearly_smaller_defects_or_noise():
    """A pit of 0.8 mm² (20 % under the limit, 10 uncertainties) and a noise-only map are
    not counted with the default guard band."""
    rng = np.random.default_rng(11)
    recipe = parse_recipe(RULE.format(extra=""))
    small, _ = pit_map(rng, (24.2, 23.7), diameter=2 * np.sqrt(0.8 / np.pi))
    assert judge(recipe, {}, find_defects(small, threshold_mm=0.025))[0] == "PASS"
    shallow, _ = pit_map(rng, (24.2, 23.7), depth=0.04)
    assert judge(recipe, {}, find_defects(shallow, threshold_mm=0.025))[0] == "PASS"
    noise = HeightMap(rng.normal(0, 0.004, SHAPE), (PIXEL, PIXEL))
    assert judge(recipe, {}, find_defects(noise, threshold_mm=0.0125))[0] == "PASS"


def test_guard_band_in_recipe_default_round_trip_and_invalid():
    recipe = parse_recipe(RULE.format(extra=""))
    assert recipe.defect_rules[0].guard_band == 2.0
    assert recipe.to_dict()["defect_rule"][0]["guard_band"] == 2.0
    other = parse_recipe(RULE.format(extra="guard_band = 1.0"))
    assert other.content_hash != recipe.content_hash
    with pytest.raises(InputError, match="guard_band"):
        parse_recipe(RULE.format(extra="guard_band = -1.0"))


def _defect(entry: dict) -> Defect:
    """A Defect as a stored result holds it (lists for the tuples)."""
    return Defect(**{k: tuple(v) if isinstance(v, list) else v for k, v in entry.items()})


def test_stored_defect_without_uncertainty_uses_measured_values():
    """A defect stored before the uncertainties existed (no depth_mm, no sigmas): the rule
    compares its area and its largest depth as before."""
    recipe = parse_recipe(RULE.format(extra=""))
    data = {
        "kind": "dent", "area_mm2": 0.99, "max_depth_mm": 0.06, "volume_mm3": 0.05,
        "peak_deviation_mm": -0.06, "centroid_mm": [0, 0], "bbox_mm": [0, 0, 1, 1],
        "length_mm": 1.0, "width_mm": 1.0, "n_pixels": 170, "threshold_mm": 0.025,
    }  # fmt: skip
    old = _defect(data)
    assert old.depth_mm is None and old.area_sigma_mm2 is None
    assert judge(recipe, {}, [old])[0] == "PASS"
    assert judge(recipe, {}, [_defect({**data, "area_mm2": 1.0})])[0] == "FAIL"
    again = _defect({**data, "depth_mm": 0.05, "area_sigma_mm2": 0.01})
    assert again.to_dict()["area_sigma_mm2"] == 0.01
    assert judge(recipe, {}, [again])[0] == "FAIL"  # 0.99 + 2 · 0.01 >= 1
