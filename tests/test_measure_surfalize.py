"""lumiform's ISO 25178-2 parameters against surfalize, an independent implementation.

surfalize (Fraunhofer IWS, in the ``test`` extra) works in µm and %; these tests
feed it the same heights in µm. Bar of issue 17: within 1 % on random, sinusoidal,
stepped and pitted surfaces, except where a stated convention differs — then the
difference is the documented one:

* Spd, Svd: surfalize divides by (W − 1)(H − 1)·dx·dy, lumiform by the area of the
  valid pixels W·H·dx·dy (the pixels a map holds): lumiform = surfalize ·
  (W − 1)(H − 1)/(W·H), 0.58 % on 300 × 400.
* Std: surfalize reports the direction of the dominant spatial frequency, lumiform
  the direction of the lay, 90° from it.
* Feature parameters compared with ``exclude_edge=True`` (surfalize's only mode);
  lumiform's default follows ISO 25178-2 Table 3 (all motifs for Spd, Spc, S5p).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import ndimage

from lumiform.measure import areal_parameters, feature_parameters, spatial_parameters
from lumiform.types import HeightMap

surfalize = pytest.importorskip("surfalize", reason="surfalize (test extra) is not installed")

H, W, D_UM = 150, 200, 0.5  # small maps keep the test fast
REL = 0.01  # issue 17: within 1 % of surfalize


def _surfaces() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    noise = rng.standard_normal((H, W))
    out = {"random": 2.0 * ndimage.gaussian_filter(noise, 3, mode="wrap")}
    x, y = np.arange(W) * D_UM, np.arange(H) * D_UM
    out["sinusoidal"] = (
        1.5 * np.sin(2 * np.pi * x / 23.7 + 0.3)[None, :]
        + 0.7 * np.sin(2 * np.pi * y / 31.0)[:, None]
    )
    step = np.zeros((H, W))
    step[:, W // 2 :] = 5.0
    out["stepped"] = step + 0.05 * rng.standard_normal((H, W))
    pitted = 0.02 * rng.standard_normal((H, W))
    yy, xx = np.mgrid[:H, :W]
    for cy, cx in rng.integers(15, [H - 15, W - 15], size=(8, 2)):
        pitted -= 3.0 * np.clip(1 - ((yy - cy) ** 2 + (xx - cx) ** 2) / 64.0, 0, None)
    out["pitted"] = pitted
    return out


SURFACES = _surfaces()


def _pair(name):
    z_um = SURFACES[name]
    return HeightMap(z_um * 1e-3, (D_UM * 1e-3, D_UM * 1e-3)), surfalize.Surface(z_um, D_UM, D_UM)


def _close(ours, theirs, rel=REL, abs_=1e-9):
    assert ours == pytest.approx(theirs, rel=rel, abs=abs_)


@pytest.mark.parametrize("name", list(SURFACES))
def test_height_hybrid_functional_volume(name):
    hm, surf = _pair(name)
    p = areal_parameters(hm)
    um = 1e3
    pairs = {
        "Sa": (p.sa_mm * um, surf.Sa()),
        "Sq": (p.sq_mm * um, surf.Sq()),
        "Sp": (p.sp_mm * um, surf.Sp()),
        "Sv": (p.sv_mm * um, surf.Sv()),
        "Sz": (p.sz_mm * um, surf.Sz()),
        "Ssk": (p.ssk, surf.Ssk()),
        "Sku": (p.sku, surf.Sku()),
        "Sdq": (p.sdq, surf.Sdq()),
        "Sdr": (100 * p.sdr, surf.Sdr()),
        "Sk": (p.sk_mm * um, surf.Sk()),
        "Spk": (p.spk_mm * um, surf.Spk()),
        "Svk": (p.svk_mm * um, surf.Svk()),
        "Smr1": (100 * p.smr1, surf.Smr1()),
        "Smr2": (100 * p.smr2, surf.Smr2()),
        "Vmp": (p.vmp_mm3_per_mm2 * um, surf.Vmp()),
        "Vmc": (p.vmc_mm3_per_mm2 * um, surf.Vmc()),
        "Vvc": (p.vvc_mm3_per_mm2 * um, surf.Vvc()),
        "Vvv": (p.vvv_mm3_per_mm2 * um, surf.Vvv()),
    }
    for symbol, (ours, theirs) in pairs.items():
        # Ssk of the symmetric surfaces is ~1e-3: compare it absolutely
        abs_ = 1e-4 if symbol == "Ssk" else 1e-9
        assert ours == pytest.approx(theirs, rel=REL, abs=abs_), symbol


def test_hybrid_identical_by_construction():
    # Sdq (two-point differences, each axis over its own pairs) and Sdr (ISO 25178-2:2021
    # Eq. D.15) are the same discretisation in both: agreement to rounding
    hm, surf = _pair("stepped")
    p = areal_parameters(hm)
    assert p.sdq == pytest.approx(surf.Sdq(), rel=1e-12)
    assert 100 * p.sdr == pytest.approx(surf.Sdr(), rel=1e-12)


@pytest.mark.parametrize("name", ["random", "pitted"])
def test_spatial(name):
    hm, surf = _pair(name)
    sp = spatial_parameters(hm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # surfalize warns where Str is undefined
        sal, str_, std = surf.Sal(), surf.Str(), surf.Std()
    _close(sp.sal_mm * 1e3, sal)
    if sp.str_defined:
        _close(sp.str_, str_)
    # an isotropic surface has no lay: Std is not compared here (see the tests below)
    assert 0.0 <= sp.std_deg < 180.0 and 0.0 <= std < 180.0


def test_std_on_a_lay():
    # a sinusoid at 30° (frequency direction, y up) with whole periods on the grid:
    # surfalize reports 30°, lumiform the lay at 120° (stated convention)
    n = 192
    yy, xx = np.mgrid[:n, :n]
    y_up = (n - 1 - yy) * D_UM
    z = np.sin(2 * np.pi * (8 * xx * D_UM + 4 * y_up) / (n * D_UM)) + 0.0
    hm, surf = HeightMap(z * 1e-3, (D_UM * 1e-3,) * 2), surfalize.Surface(z, D_UM, D_UM)
    want = math.degrees(math.atan2(4, 8))
    assert surf.Std() == pytest.approx(want, abs=0.5)  # its 0.5° bins
    assert spatial_parameters(hm).std_deg == pytest.approx(want + 90.0, abs=1e-6)


def test_spatial_anisotropic():
    rng = np.random.default_rng(11)
    z = ndimage.gaussian_filter(rng.standard_normal((H, W)), (6, 2.5), mode="wrap")
    hm, surf = HeightMap(z * 1e-3, (D_UM * 1e-3,) * 2), surfalize.Surface(z, D_UM, D_UM)
    sp = spatial_parameters(hm)
    _close(sp.sal_mm * 1e3, surf.Sal())
    _close(sp.str_, surf.Str())
    assert sp.std_deg == pytest.approx(90.0, abs=1.0)  # correlated along y: the lay is y
    assert surf.Std() == pytest.approx(0.0, abs=1.0)


@pytest.mark.parametrize("name", ["random", "sinusoidal", "pitted"])
def test_features(name):
    hm, surf = _pair(name)
    ft = feature_parameters(hm, exclude_edge=True)
    area_ratio = (W - 1) * (H - 1) / (W * H)  # stated convention (module docstring)
    _close(ft.spd_per_mm2 * 1e-6, surf.Spd() * area_ratio, rel=1e-9)
    _close(ft.svd_per_mm2 * 1e-6, surf.Svd() * area_ratio, rel=1e-9)
    for ours, theirs in (
        (ft.spc_per_mm * 1e-3, surf.Spc()),
        (ft.svc_per_mm * 1e-3, surf.Svc()),
        (ft.s5p_mm * 1e3, surf.S5p()),
        (ft.s5v_mm * 1e3, surf.S5v()),
        (ft.s10z_mm * 1e3, surf.S10z()),
    ):
        if math.isnan(theirs):
            assert math.isnan(ours)
        else:
            _close(ours, theirs)
