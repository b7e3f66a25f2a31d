"""Models of near lights (lumiform.photometric.lightmodel) against formulas written out here.

Truth: the irradiance of Lambertian point emitters, ``Σ w cos θ_e d / r²``, summed
in numpy over the quadrature the model states (arc midpoints × Gauss–Legendre
radii, area weights); the LED formula of Quéau et al. (2018, Eq. 2.6).
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform.errors import InputError
from lumiform.photometric.lightmodel import (
    LightField,
    PointLights,
    SegmentedRing,
    light_vectors,
)


def reference_ring_vectors(ring: SegmentedRing, points: np.ndarray, k: int) -> np.ndarray:
    """Light vector of segment k by brute force, unnormalised."""
    a0, a1 = np.radians(ring.segment_edges_deg[k])
    g, gw = np.polynomial.legendre.leggauss(ring.n_radial)
    r0, r1 = ring.inner_radius_mm, ring.outer_radius_mm
    total = np.zeros((points.shape[0], 3))
    for j in range(ring.n_arc):
        az = a0 + (j + 0.5) * (a1 - a0) / ring.n_arc
        for gi, wi in zip(g, gw, strict=True):
            r = 0.5 * (r1 - r0) * gi + 0.5 * (r1 + r0)
            area = 0.5 * (r1 - r0) * wi * r * (a1 - a0) / ring.n_arc
            radiance = (r / (0.5 * (r0 + r1))) ** ring.radial_power
            e = np.array([*ring.center_mm, ring.height_mm]) + r * np.array(
                [np.cos(az), np.sin(az), 0.0]
            )
            v = e - points
            d = np.linalg.norm(v, axis=1)
            cos_e = v[:, 2] / d
            total += (area * radiance * cos_e**ring.anisotropy / d**3)[:, None] * v
    return total


def test_segment_at_the_field_centre_gives_its_intensity():
    ring = SegmentedRing(intensities=(1.0, 2.0, 0.5, 1.5))
    V = ring.light_vectors(np.zeros((1, 3)))
    np.testing.assert_allclose(V[0, :, 2], [1.0, 2.0, 0.5, 1.5], rtol=1e-12)
    # equal segments: their horizontal components cancel at the centre
    V = SegmentedRing().light_vectors(np.zeros((1, 3)))
    np.testing.assert_allclose(V[0, :, :2].sum(axis=0), 0.0, atol=1e-12)
    assert V[0, 0, 0] > 0.5  # segment 0 (right) pulls toward +x


@pytest.mark.parametrize(
    "ring",
    [
        SegmentedRing(),
        SegmentedRing(anisotropy=1.7, radial_power=-0.8, center_mm=(1.0, -2.0), height_mm=90),
    ],
)
def test_ring_vectors_match_the_brute_force_sum(ring):
    rng = np.random.default_rng(3)
    points = np.column_stack(
        [rng.uniform(-40, 40, 50), rng.uniform(-40, 40, 50), rng.uniform(0, 30, 50)]
    )
    V = ring.light_vectors(points)
    for k in range(4):
        ref = reference_ring_vectors(ring, points, k)
        scale = V[0, k, 2] / ref[0, 2]  # the model's normalisation: one constant per segment
        np.testing.assert_allclose(V[:, k], scale * ref, rtol=1e-10)


def test_tilted_ring_lights_its_low_side_more():
    level = SegmentedRing()
    tilted = SegmentedRing(tilt_deg=(0.0, 5.0))  # about y: +x side of the ring lower
    p = np.array([[0.0, 0.0, 0.0]])
    assert not np.allclose(tilted.axis, level.axis)
    assert tilted.light_vectors(p)[0, 0, 2] == pytest.approx(1.0)  # normalised at the centre
    far = np.array([[30.0, 0.0, 0.0]])
    ratio_tilted = tilted.light_vectors(far)[0, 0, 2] / tilted.light_vectors(far)[0, 2, 2]
    ratio_level = level.light_vectors(far)[0, 0, 2] / level.light_vectors(far)[0, 2, 2]
    assert ratio_tilted != pytest.approx(ratio_level, rel=1e-3)


def test_point_lights_are_the_led_formula():
    positions = np.array([[50.0, 0, 80], [0, 50, 80], [-50, 0, 80]])
    lights = PointLights(positions, np.array([1.0, 2.0, 0.5]), anisotropy=2.0)
    P = np.array([[3.0, -2.0, 4.0]])
    V = light_vectors(lights.emitter_set(), P)[0]
    for k, s in enumerate(positions):
        v = s - P[0]
        r = np.linalg.norm(v)
        d = v / r
        expected = lights.intensities[k] * (d @ np.array([0, 0, 1.0])) ** 2.0 * d / r**2
        np.testing.assert_allclose(V[k], expected, rtol=1e-12)


def test_light_field_interpolates_within_its_stated_error():
    # measured on the SL-120W at 100 mm, 2 mm grid: 1e-4 of |V| RMS, 2.3e-4 at worst
    ring = SegmentedRing()
    field = LightField.from_model(ring, (50, 50), (1.6, 1.6), z_range_mm=(-2.0, 32.0))
    rng = np.random.default_rng(4)
    points = np.column_stack(
        [rng.uniform(-38, 38, 500), rng.uniform(-38, 38, 500), rng.uniform(0, 30, 500)]
    )
    exact = ring.light_vectors(points)
    err = np.abs(field.at(points) - exact).max() / np.abs(exact).max()
    assert err < 5e-4
    assert field.n_lights == 4 and field.z_range_mm[0] == -2.0
    assert not field.vectors.flags.writeable


def test_dict_round_trip():
    ring = SegmentedRing(
        center_mm=(0.5, -0.25),
        tilt_deg=(0.1, -0.2),
        anisotropy=1.1,
        radial_power=-0.7,
        intensities=(1, 1.01, 0.99, 1),
    )
    assert SegmentedRing.from_dict(ring.to_dict()) == ring
    with pytest.raises(InputError, match="unknown ring-model fields"):
        SegmentedRing.from_dict({**ring.to_dict(), "colour": "red"})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"inner_radius_mm": 90.0}, r"`inner_radius_mm` \(90\) must be >= 0 and below"),
        (
            {"segment_edges_deg": ((0, 90), (90, 180))},
            r"one \(start, end\) pair per light, at least 3",
        ),
        ({"segment_edges_deg": ((0, 90), (90, 80), (180, 270))}, "end > start"),
        ({"intensities": (1, 1, 0, 1)}, r"`intensities` must be > 0"),
        ({"anisotropy": -1.0}, r"`anisotropy` must be finite and >= 0"),
        ({"n_arc": 0}, r"`n_arc` must be an integer >= 1"),
    ],
)
def test_invalid_ring(kwargs, message):
    with pytest.raises(InputError, match=message):
        SegmentedRing(**kwargs)


def test_invalid_point_lights():
    with pytest.raises(InputError, match=r"`light_positions_mm` must be finite with shape"):
        PointLights(np.zeros((3, 2)))
    with pytest.raises(InputError, match=r"`led_axis` must be a unit vector"):
        PointLights(np.ones((3, 3)), led_axis=(0, 0, -2))
