"""The tentacles (vortexnav.core.tentacles): arc geometry, dangers over seeded random obstacle
sets (mirror symmetry, an obstacle on the straight tentacle, the safest tentacle), the danger's
bounds and monotonicity, and prediction with moving points."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vortexnav.core import tentacles as T
from vortexnav.core.grid import GridSpec

SPEC = T.TentacleSpec()


def test_fan_is_mirrored_and_odd():
    k = SPEC.kappas
    assert len(k) == SPEC.n and k[SPEC.straight] == 0.0
    assert np.array_equal(k, -k[::-1])  # exactly, not up to rounding
    assert k.min() == -SPEC.kappa_max and k.max() == SPEC.kappa_max
    with pytest.raises(ValueError):
        T.TentacleSpec(n=20)
    with pytest.raises(ValueError):
        T.TentacleSpec(danger_width=0.5, safe_width=0.4)


def test_straight_tentacle_is_a_segment_and_arcs_have_their_curvature():
    rng = np.random.default_rng(1)
    s = np.sort(rng.uniform(0, 3.5, 50))
    seg = T.arc_points(0.0, s)
    assert np.array_equal(seg[:, 0], np.zeros(50)) and np.array_equal(seg[:, 1], s)
    for kappa in rng.uniform(-1.5, 1.5, 10):
        pts = T.arc_points(float(kappa), s)
        # every point lies on the circle of radius 1/|kappa| centred at x' = -1/kappa
        r = np.hypot(pts[:, 0] + 1.0 / kappa, pts[:, 1])
        assert np.allclose(r, 1.0 / abs(kappa), rtol=0, atol=1e-12)
        # arc length: the chord between neighbours tends to the arc-length step
        step = np.hypot(*np.diff(T.arc_points(float(kappa), np.linspace(0, 1, 1001)), axis=0).T)
        assert step.sum() == pytest.approx(1.0, rel=1e-6)
        # a positive curvature turns left (towards -x')
        assert np.sign(pts[-1, 0]) == -np.sign(kappa)
    for (s_j, _), kappa in zip(T.tentacle_samples(SPEC), SPEC.kappas, strict=True):
        turn = abs(kappa) * s_j[-1]
        assert turn <= SPEC.max_turn + 1e-12 and s_j[-1] <= SPEC.length + 1e-12
        assert np.all(np.diff(s_j) <= SPEC.step + 1e-12)


def _random_points(rng, n):
    return np.column_stack((rng.uniform(-1.5, 1.5, n), rng.uniform(0.2, 3.5, n)))


def test_mirrored_obstacles_give_mirrored_dangers():
    rng = np.random.default_rng(2)
    for _ in range(30):
        pts = _random_points(rng, int(rng.integers(1, 40)))
        both = np.vstack([pts, pts * [-1.0, 1.0]])
        r = T.evaluate(SPEC, both)
        assert np.array_equal(r.danger, r.danger[::-1])
        assert np.array_equal(r.distance, r.distance[::-1])
        mirrored = T.evaluate(SPEC, pts * [-1.0, 1.0])
        assert np.array_equal(T.evaluate(SPEC, pts).danger[::-1], mirrored.danger)


def test_symmetric_grid_gives_symmetric_dangers():
    """Occupied cells of a grid that is symmetric about x' = 0 (the grid's centres are exactly
    mirrored) give mirrored dangers."""
    grid = GridSpec()
    rng = np.random.default_rng(3)
    for _ in range(10):
        occ = rng.random(grid.shape) < 0.02
        occ = occ | occ[:, ::-1]
        r = T.evaluate(SPEC, T.occupied_points(grid.centres, occ))
        assert np.array_equal(r.danger, r.danger[::-1])


def test_obstacle_on_the_straight_tentacle_and_a_clear_side():
    """A box on the straight tentacle (just right of it) makes its danger > 0; with the left
    side clear and the right side blocked by a wall, the safest tentacle turns left and is as
    safe as the clear ones."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        z = rng.uniform(1.5, 2.0)  # the straight tentacle meets it within 1.6 m: danger > 0.5
        box = np.column_stack((rng.uniform(0.0, 0.3, 8), z + rng.uniform(0, 0.3, 8)))
        wall = np.column_stack((rng.uniform(0.9, 1.5, 20), rng.uniform(0.2, 3.5, 20)))
        r = T.evaluate(SPEC, np.vstack([box, wall]))
        assert r.danger[SPEC.straight] > 0.5
        assert r.danger[-1] == 0.0  # the sharpest left turn is clear
        # the safest: left, as safe as the clear one (within the choice's tolerance)
        assert r.kappa > 0 and r.danger[r.best] <= 0.05


def test_clear_scene_keeps_the_current_tentacle():
    r = T.evaluate(SPEC, np.zeros((0, 2)))
    assert np.all(np.isinf(r.distance)) and np.all(r.danger == 0.0)
    assert r.best == SPEC.straight and r.kappa == 0.0
    assert T.evaluate(SPEC, np.zeros((0, 2)), current=3).best == 3


def test_distance_against_brute_force():
    """d_j from a dense walk along each arc, point by point."""
    rng = np.random.default_rng(5)
    spec = T.TentacleSpec(n=5, step=0.01)
    for _ in range(10):
        pts = _random_points(rng, 5)
        got = T.collision_distances(spec, pts)
        for j, (s, arc) in enumerate(T.tentacle_samples(spec)):
            best = math.inf
            for p in pts:
                d = np.hypot(*(arc - p).T)
                if d.min() >= spec.safe_width:
                    continue
                if (d <= spec.danger_width).any():
                    best = min(best, s[np.argmax(d <= spec.danger_width)])
                else:
                    k = np.argmin(d)
                    lam = (d[k] - spec.danger_width) / (spec.safe_width - spec.danger_width)
                    best = min(best, s[k] + lam * max(spec.d_safe - s[k], 0.0))
            assert got[j] == pytest.approx(best, rel=1e-12, abs=1e-12)


def test_danger_bounds_and_monotonicity():
    d = np.linspace(0.0, 5.0, 2001)
    h = np.array([T.danger(SPEC, x) for x in d])
    assert np.all((h >= 0) & (h <= 1))
    assert np.all(np.diff(h) <= 0)  # non-increasing in the distance
    assert np.all(h[d <= SPEC.d_danger] == 1.0) and np.all(h[d >= SPEC.d_safe] == 0.0)
    # half way between the two distances the smooth step is 1/2 (tanh(1/(1 - 1/2) - 2) = 0)
    assert T.danger(SPEC, (SPEC.d_danger + SPEC.d_safe) / 2) == pytest.approx(0.5, abs=1e-12)
    mid = (d > SPEC.d_danger + 0.3) & (d < SPEC.d_safe - 0.3)
    assert np.all((h[mid] > 0) & (h[mid] < 1))
    assert T.danger(SPEC, math.inf) == 0.0
    # continuous: no step larger than the finest one of the smooth transition allows
    assert np.abs(np.diff(h)).max() < 0.01


def test_prediction_moves_the_points_ahead():
    """A point 1.5 m to the right, crossing at 1 m/s towards the path: static, the straight
    tentacle is clear; predicted, the robot at 2 m/s meets it (it crosses x' = 0 after 1.5 s,
    when the robot is 3 m ahead, where the point is)."""
    pts = np.array([[1.5, 3.0]])
    vel = np.array([[-1.0, 0.0]])
    static = T.evaluate(SPEC, pts)
    moving = T.evaluate(SPEC, pts, vel, speed=2.0)
    assert static.danger[SPEC.straight] == 0.0
    # it is within the dangerous band when |(1.5 - s/2, 3 - s)| <= 0.4, from s = 2.64 m on
    assert moving.distance[SPEC.straight] == pytest.approx(2.65, abs=SPEC.step)
    assert moving.danger[SPEC.straight] > 0.0
    # zero velocity or a robot at rest: the static answer
    assert np.array_equal(T.evaluate(SPEC, pts, np.zeros((1, 2)), 2.0).distance, static.distance)
    assert np.array_equal(T.evaluate(SPEC, pts, vel, 0.0).distance, static.distance)
