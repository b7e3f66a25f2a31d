"""Structured light: the fused seed decoder against the previous implementation.

Truth: the statistics of the decode of the row-by-row kernels this one
replaced (commit c1fc19f, same scenes and seeds), ``numpy.arctan2``, and
:func:`~lumiform.structured.height_from_reference_plane` for the height the
decoder computes in its last pass.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lumiform.sim.camera import OrthographicCamera
from lumiform.sim.structured import StructuredLightRig, render_structured
from lumiform.structured import _kernels, decode, height_from_reference_plane, make_patterns

FS12 = 4095


@pytest.fixture(scope="module")
def seed_patterns():
    return make_patterns(1024, 768)


def _capture(part, ps):
    cam = OrthographicCamera(256, 192, (0.2, 0.2), bit_depth=12, noise=True)
    return render_structured(part, ps, StructuredLightRig(camera=cam), seed=3)


def test_atan2_within_two_ulp():
    """The decoder's atan2 (Eq. 6) is within 4.5e-16 rad of numpy's, signed zeros included."""
    rng = np.random.default_rng(0)
    y = rng.normal(size=20000) * rng.choice([1e-6, 1.0, 1e6], 20000)
    x = rng.normal(size=20000)
    special = np.array([0.0, -0.0, 1.0, -1.0, 0.5, -2.0])
    y = np.concatenate([y, np.repeat(special, special.size)])
    x = np.concatenate([x, np.tile(special, special.size)])
    got = np.array([_kernels._atan2(a, b) for a, b in zip(y, x, strict=True)])
    want = np.arctan2(y, x)
    assert np.max(np.abs(got - want)) <= 4.5e-16  # 2 ulp of pi
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))


@pytest.mark.parametrize(
    ("part", "n_valid", "code_sum", "coord_sum", "height_sum"),
    [
        ("pyramid-20", 46848, 2979146, 24016355.14416357, 33446.89715833883),
        ("face", 41329, 2909889, 23486392.29690335, 1493344.7034607918),
    ],
)
def test_same_decode_as_row_kernels(seed_patterns, part, n_valid, code_sum, coord_sum, height_sum):
    """Valid pixels and codes identical, coordinates and heights to 1e-9 relative.

    The only arithmetic change is atan2 (2 ulp) and the modulation as
    sqrt(x² + y²) (correctly rounded): measured 2e-13 px, 1e-12 mm at 1920×1080.
    """
    cap = _capture(part, seed_patterns)
    res = decode(cap.captures, seed_patterns, full_scale=FS12, model=cap.model)
    h = height_from_reference_plane(res.projector_px, cap.model)
    assert int(res.valid.sum()) == n_valid
    assert int(res.code.astype(np.int64).sum()) == code_sum
    assert float(np.nansum(res.projector_px)) == pytest.approx(coord_sum, rel=1e-9)
    assert float(np.nansum(h)) == pytest.approx(height_sum, rel=1e-9)
    np.testing.assert_array_equal(res.height_mm, h)  # fused Eq. 4 = the separate call
    assert np.array_equal(np.isnan(res.height_mm), ~res.valid)


def test_fused_height_camera_axis_y(seed_patterns):
    """Transposed captures decoded along camera y give the transposed maps and heights."""
    cap = _capture("pyramid-20", seed_patterns)
    res = decode(cap.captures, seed_patterns, full_scale=FS12, model=cap.model)
    model_y = dataclasses.replace(cap.model, axis="y")
    res_y = decode(
        np.swapaxes(cap.captures, 1, 2),
        seed_patterns,
        full_scale=FS12,
        camera_axis="y",
        model=model_y,
    )
    np.testing.assert_array_equal(res_y.valid, res.valid.T)
    np.testing.assert_array_equal(res_y.height_mm, res.height_mm.T)
    h_y = height_from_reference_plane(res_y.projector_px, model_y)
    np.testing.assert_array_equal(res_y.height_mm, h_y)
    assert decode(cap.captures, seed_patterns, full_scale=FS12).height_mm is None


def test_model_only_for_seed(seed_patterns):
    cap = _capture("pyramid-20", seed_patterns)
    gray = make_patterns(64, 4, scheme="gray")
    from lumiform.errors import InputError

    with pytest.raises(InputError, match="applies to scheme 'seed' only"):
        decode(gray.stack, gray, model=cap.model)
    with pytest.raises(InputError, match="must be a ReferencePlaneModel"):
        decode(cap.captures, seed_patterns, full_scale=FS12, model="plane")


def _box_reference(src, width):
    """The fractional box of each sample, ends clamped: the formula, pixel by pixel."""
    n = src.size
    cum = [0.0]
    for v in src:
        cum.append(cum[-1] + float(v))
    out = np.empty(n)
    for i in range(n):
        half = 0.5 * width[i]
        lo = max(i + 0.5 - half, 0.0)
        hi = min(i + 0.5 + half, float(n))
        il, ih = int(lo), int(hi)
        il1, ih1 = min(il + 1, n), min(ih + 1, n)
        fl = cum[il] + (cum[il1] - cum[il]) * (lo - il)
        fh = cum[ih] + (cum[ih1] - cum[ih]) * (hi - ih)
        out[i] = (fh - fl) / (hi - lo)
    return out


def test_box_runs_exact():
    """The run-wise (vectorised) box is the per-pixel formula to the last bit.

    Runs of equal widths (as the local period gives), single odd widths, boxes
    wider than the row, and widths whose ends fall on integers.
    """
    rng = np.random.default_rng(1)
    n = 700
    src0, src1 = rng.normal(size=n), rng.normal(size=n) * 1e3
    widths = np.repeat(rng.uniform(3.0, 60.0, 20), rng.integers(1, 70, 20))[:n]
    widths = np.concatenate([widths, np.full(n - widths.size, 37.6)])
    widths[[5, 300, 301, 650]] = [2.0, 21.0, 1e4, 0.7]  # integer ends, wider than the row
    widths[400:460] = 2.0 * 17.0  # box ends on half-integers of c + 0.5 ± 17
    widths[460:520] = 13.0 / 3.0
    dst0, dst1 = np.empty(n), np.empty(n)
    cum0, cum1 = np.empty(n + 1), np.empty(n + 1)
    _kernels._box2(src0, src1, dst0, dst1, widths, n, cum0, cum1)
    np.testing.assert_array_equal(dst0, _box_reference(src0, widths))
    np.testing.assert_array_equal(dst1, _box_reference(src1, widths))


def test_local_period_per_interval():
    """The local period: twice the mean half-period spacing of the 3 crossings around a pixel."""
    n = 400
    x = np.arange(n)
    diff = np.sin(2 * np.pi * x / (40.0 + 0.05 * x))
    diff[100:103] = 0.0  # zeros: a crossing at an integer, twice
    bad = np.zeros(n, bool)
    bad[250:260] = True
    out, xs = np.empty(n), np.empty(n)
    _kernels._local_period(diff, bad, 50.0, n, out, xs)
    cross = [
        c + diff[c] / (diff[c] - diff[c + 1])
        for c in range(n - 1)
        if not bad[c] and not bad[c + 1] and (diff[c] > 0) != (diff[c + 1] > 0)
    ]
    m = len(cross)
    want = np.full(n, 50.0)
    for c in range(n):
        j = sum(1 for v in cross if v <= c)  # crossings cross[j-1] <= c < cross[j]
        if 1 <= j < m:
            lo, hi = max(j - 2, 0), min(j + 1, m - 1)
            want[c] = 2.0 * (cross[hi] - cross[lo]) / (hi - lo)
    np.testing.assert_array_equal(out, want)
    # the chirp's period at x: 2π / φ'(x) = (40 + 0.05 x)² / 40, 62.5 px at x = 200
    assert out[200] == pytest.approx(62.5, rel=0.05)


def test_column_jumps_in_blocks_and_seams():
    """Jump marks within blocks of rows plus :func:`seam_jump_flags` = one pass down the columns.

    Invalid runs span whole blocks in some columns (the pair straddles several
    seams), and jumps sit at seams and inside blocks.
    """
    rng = np.random.default_rng(2)
    n_rows, n, n_blocks = 90, 40, 7
    coord = np.cumsum(rng.normal(0.0, 0.3, (n_rows, n)), axis=0)
    coord[rng.random((n_rows, n)) < 0.05] += 20.0  # single-pixel jumps
    coord[38:, 5] += 30.0  # a jump at a seam row (38 = 3·90 // 7)
    valid = rng.random((n_rows, n)) > 0.3
    valid[10:70, 7] = False  # invalid across several blocks
    valid[:, 8] = False
    valid[36:40, 5] = True
    coord[~valid] = np.nan
    want = np.zeros((n_rows, n), np.uint8)
    _kernels.row_jump_flags(coord, valid, 4.0, want)
    got = np.zeros((n_rows, n), np.uint8)
    for b in range(n_blocks):
        r0, r1 = b * n_rows // n_blocks, (b + 1) * n_rows // n_blocks
        part = np.zeros((r1 - r0, n), np.uint8)
        _kernels.row_jump_flags(coord[r0:r1].copy(), valid[r0:r1].copy(), 4.0, part)
        got[r0:r1] = part
    _kernels.seam_jump_flags(coord, valid, 4.0, got, n_blocks)
    np.testing.assert_array_equal(got, want)
    assert want.sum() > 100 and want[37, 5] == want[38, 5] == 1


def test_seed_phase_from_coordinate(seed_patterns):
    """Seed `phase` (from `projector_px` on access) is the unwrapped Eq. 6 phase of the 2^0 period.

    Truth: the wrapped phase the decoder measured (Eq. 6) differs from it by
    whole turns; the stripe code k puts stripe k around phase π(k − 1).
    """
    cap = _capture("face", seed_patterns)
    res = decode(cap.captures, seed_patterns, full_scale=FS12)
    ok = res.valid & ~res.hazard
    phase = res.phase
    assert phase is res.phase  # computed once
    assert np.array_equal(np.isnan(phase), ~res.valid)
    turns = (phase[ok] - res.wrapped_phase[ok]) / (2 * np.pi)
    assert np.max(np.abs(turns - np.rint(turns))) < 1e-6  # float32 wrapped phase
    k = res.code[ok]
    assert np.max(np.abs(phase[ok] - np.pi * (k - 1.0))) <= np.pi + 1e-9
