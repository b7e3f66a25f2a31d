"""Cast-shadow visibility from horizon maps (lumiform._horizon) against exact geometry.

Truth: (1) the horizon of a single step written out by hand; (2) exact ray–box
intersections (slab test) for a box on a plane, seen from every pixel toward
emitters of the simulated SL-120W ring.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import _horizon, sim
from lumiform._grid import grid_mm

PX = (0.4, 0.4)


def box_visible(points: np.ndarray, emitter: np.ndarray, half: float, top: float) -> np.ndarray:
    """Exact: the segment from each point to the emitter misses the box |x|,|y| < half, z < top."""
    d = emitter - points
    t0 = np.full(points.shape[:-1], 1e-9)
    t1 = np.ones(points.shape[:-1])
    for axis, (lo, hi) in enumerate([(-half, half), (-half, half), (-1.0, top)]):
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo - points[..., axis]) / d[..., axis]
            tb = (hi - points[..., axis]) / d[..., axis]
        flat = np.abs(d[..., axis]) < 1e-12
        inside = (points[..., axis] > lo) & (points[..., axis] < hi)
        t_lo = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
        t_hi = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
        t0, t1 = np.maximum(t0, t_lo), np.minimum(t1, t_hi)
    return ~(t0 < t1)


def test_horizon_of_a_step_is_its_tangent():
    # a 2 mm step at x >= 0 on a row of pixels: from x = -4 mm the horizon toward +x
    # is atan(2 / 4) away (tangent 0.5, to the step's nearest pixel centre at x = 0.2)
    z = np.zeros((3, 41))
    x, _ = grid_mm(z.shape, PX)
    z[:, x[0] > 0] = 2.0
    hor = _horizon.horizon_slopes(z, PX, n_directions=4)
    assert hor.shape == (3, 41, 4) and hor.dtype == np.float32
    col = int(np.argmin(np.abs(x[0] + 4.0)))
    step = float(x[0][x[0] > 0].min())
    np.testing.assert_allclose(hor[1, col, 0], 2.0 / (step - x[0][col]), rtol=1e-6)
    assert hor[1, col, 2] == pytest.approx(0.0)  # toward −x: the flat base
    assert hor[1, -1, 0] < -1e29  # nothing ahead at the border


def test_flat_plane_sees_every_emitter():
    ring = sim.RingLight()
    z = np.zeros((30, 30))
    vis = _horizon.emitter_visibility(z, PX, ring.emitters(0))
    assert vis.shape == (32, 30, 30) and vis.dtype == bool and vis.all()


def test_box_shadows_match_exact_intersections():
    # 0.4 mm pixels: the box's outline is quantised to the pixel grid, which the
    # exact test is not; measured 0.4 % of (pixel, emitter) pairs disagree (ray
    # marching in 1-pixel steps: 0.25 %); tolerance 1 %.
    shape = (120, 120)
    part = sim.render_truth("cube-20", shape, PX)
    x, y = grid_mm(shape, PX)
    points = np.stack([x, y, part.height_mm], axis=-1)
    ring = sim.RingLight()
    emitters = np.concatenate([ring.emitters(k) for k in range(4)])
    vis = _horizon.emitter_visibility(part.height_mm, PX, emitters)
    exact = np.stack([box_visible(points, e, 10.0, 20.0) for e in emitters])
    base = ~part.mask
    wrong = np.mean(vis[:, base] != exact[:, base])
    assert wrong < 0.01
    shadowed = 1.0 - exact[:, base].mean()
    assert shadowed > 0.05  # the test has shadows to find
