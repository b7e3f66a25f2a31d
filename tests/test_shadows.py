"""Heights from cast shadows, against analytic shadows and the simulated rig."""

from __future__ import annotations

import numpy as np
import pytest

import lumiform as lf
from lumiform.errors import InputError
from lumiform.photometric.shadows import heights_from_shadows


def light(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def box_shadow_images(height_mm: float, lights: np.ndarray, px_mm: float = 0.1):
    """Flat base with a box (cols < 100) that is lit everywhere except its cast shadows.

    The box's wall sits at the pixel boundary x = 100 px; a base pixel is in shadow
    when the ray from its centre toward the light passes below the box's top edge,
    i.e. its distance from the wall is below height / tan(e) — analytic truth.
    """
    H, W = 60, 400
    cols = np.arange(W) + 0.5  # pixel centres from the wall at 0
    images = np.ones((len(lights), H, W))
    for k, d in enumerate(lights):
        horizontal = np.hypot(d[0], d[1])
        length_px = height_mm * horizontal / d[2] / px_mm
        if d[0] < 0:  # light from the left: shadow on the base right of the wall at col 100
            dist = cols - 100
            images[k][:, (dist > 0) & (dist < length_px)] = 0.02
    return images


@pytest.mark.parametrize("height", [1.0, 5.0, 12.34])
def test_box_height_from_analytic_shadow(height):
    """Pixel-centre sampling of an exact shadow: tip quantisation ±0.5 px, unbiased."""
    lights = np.stack([light(50, 180), light(60, 0), light(70, 90)])
    res = heights_from_shadows(box_shadow_images(height, lights), lights, pixel_size_mm=(0.1, 0.1))
    tan_e = np.tan(np.radians(50))
    # half a pixel of shadow length at the tip is the worst case
    assert res.height_mm == pytest.approx(height, abs=0.5 * 0.1 * tan_e + 1e-9)
    assert res.tips_per_light[0] == 60 and res.tips_per_light[1] == 0
    assert np.isnan(res.per_light_mm[1])
    assert res.rim[0][:, 99].all() and res.rim[0].sum() == 60  # the box's last lit column


def test_simulated_cube_height():
    """The seed's 20 mm cube (height unmeasurable by normals): within 0.5 % from shadows.

    The simulator puts occluding walls at pixel centres, which makes its shadows
    about half a pixel short: 19.91 mm is measured (a −0.43 % bias of the simulator,
    not of the estimator — see the analytic test above).
    """
    rig = lf.sim.PhotometricRig(ring=lf.sim.RingLight(mode="distant"))
    scan = lf.sim.simulate_ps_scan("cube-20", rig=rig, seed=0)
    dirs = lf.calibrate.lights_from_chrome_sphere(scan.frames["chrome_sphere"])
    res = heights_from_shadows(scan.images, dirs, pixel_size_mm=(0.1, 0.1))
    assert res.height_mm == pytest.approx(20.0, rel=0.005)
    assert (res.tips_per_light == 200).all()  # every light, all 200 rim pixels of its side


def test_no_shadow_gives_nan():
    lights = np.stack([light(50, 0), light(50, 120), light(50, 240)])
    res = heights_from_shadows(np.ones((3, 10, 10)), lights, pixel_size_mm=(0.1, 0.1))
    assert np.isnan(res.height_mm) and not res.shadow.any()


def test_input_not_modified_and_dtype():
    lights = np.stack([light(50, 180), light(60, 0)])
    images = (box_shadow_images(2.0, lights) * 1000).astype(np.uint16)
    before = images.copy()
    res = heights_from_shadows(images, lights, pixel_size_mm=(0.1, 0.1))
    np.testing.assert_array_equal(images, before)
    assert res.height_mm == pytest.approx(2.0, abs=0.06)


def test_invalid_input():
    lights = np.stack([light(50, 180), light(60, 0)])
    with pytest.raises(InputError, match="gray"):
        heights_from_shadows(np.ones((2, 5, 5, 3)), lights, pixel_size_mm=(0.1, 0.1))
    with pytest.raises(InputError, match=r"shape \(2, 3\)"):
        heights_from_shadows(np.ones((2, 5, 5)), lights[:1], pixel_size_mm=(0.1, 0.1))
    with pytest.raises(InputError, match="below the horizon"):
        below = np.array([[0.6, 0.0, -0.8], [0.6, 0.0, 0.8]])
        heights_from_shadows(np.ones((2, 5, 5)), below, pixel_size_mm=(0.1, 0.1))
    with pytest.raises(InputError, match=r"`shadow_ratio` must be in \(0, 1\)"):
        heights_from_shadows(np.ones((2, 5, 5)), lights, pixel_size_mm=(0.1, 0.1), shadow_ratio=2)
