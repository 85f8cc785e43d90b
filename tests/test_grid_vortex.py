"""Occupancy grid memory and the vortex field (Section IV-B)."""

import math

import numpy as np

from vortexnav.core import GridMemory, GridSpec, heading_alpha, occupancy, vortex_field

SPEC = GridSpec(cell_size=0.1, lateral=1.5, forward=3.5)


def _alpha(points):
    mem = GridMemory(SPEC, K=5).push(occupancy(SPEC, np.asarray(points)))
    return heading_alpha(vortex_field(SPEC, mem.mu()))


def _segment(x0, x1, z, n=40):
    return np.stack([np.linspace(x0, x1, n), np.full(n, z)], axis=1)


def test_no_cell_at_R_and_shape():
    x, z = SPEC.centres
    assert SPEC.shape == (35, 30)
    assert np.min(np.hypot(x, z)) > 0.0
    assert np.all(z > 0)


def test_obstacle_ahead_right_turns_left():
    assert _alpha(_segment(0.2, 0.8, 2.0)) > 0.1


def test_obstacle_ahead_left_turns_right():
    assert _alpha(_segment(-0.8, -0.2, 2.0)) < -0.1


def test_centred_symmetric_obstacle_gives_zero_alpha():
    """The scenario D local minimum: a wall centred on z' and orthogonal to it."""
    wall = _segment(-0.55, 0.55, 1.85, n=12)  # cell centres mirrored about x' = 0
    mem = GridMemory(SPEC, 5).push(occupancy(SPEC, wall))
    f = vortex_field(SPEC, mem.mu())
    assert abs(f[0]) < 1e-12
    assert f[1] > 0
    assert heading_alpha(f) == 0.0


def test_empty_grid_gives_zero_alpha():
    assert heading_alpha(vortex_field(SPEC, GridSpec().empty())) == 0.0
    assert heading_alpha(np.zeros(2)) == 0.0


def test_field_always_points_forward():
    rng = np.random.default_rng(0)
    for _ in range(200):
        pts = rng.uniform([-1.5, 0], [1.5, 3.5], size=(rng.integers(1, 30), 2))
        mem = GridMemory(SPEC, 5).push(occupancy(SPEC, pts))
        f = vortex_field(SPEC, mem.mu())
        assert f[1] >= 0
        assert -math.pi / 2 <= heading_alpha(f) <= math.pi / 2


def test_mu_decays_with_scan_age():
    occ = occupancy(SPEC, np.array([[0.5, 1.0]]))
    empty = SPEC.empty()
    K = 5
    mem = GridMemory(SPEC, K).push(occ)
    cell = np.unravel_index(np.argmax(occ), occ.shape)
    for j in range(K + 1):
        assert math.isclose(mem.mu()[cell], math.exp(-j / K), rel_tol=1e-12)
        mem = mem.push(empty)
    # after K + 1 newer scans the hit is forgotten: the memory holds j = 0..K
    assert mem.mu()[cell] == 0.0
    assert len(mem.scans) == K + 1


def test_mu_sums_repeated_hits():
    occ = occupancy(SPEC, np.array([[0.5, 1.0]]))
    mem = GridMemory(SPEC, 5)
    for _ in range(10):
        mem = mem.push(occ)
    expected = sum(math.exp(-j / 5) for j in range(6))
    assert math.isclose(mem.mu().max(), expected)


def test_cells_beyond_lateral_limit_are_ignored():
    assert not occupancy(SPEC, np.array([[1.6, 1.0], [-2.0, 0.5], [0.0, 3.6], [0, -0.1]])).any()
    assert occupancy(SPEC, np.array([[1.45, 1.0]])).any()
    assert _alpha(np.array([[2.0, 1.0], [-1.8, 2.0]])) == 0.0


def test_nan_points_skipped():
    occ = occupancy(SPEC, np.array([[np.nan, 1.0], [0.3, np.nan], [0.3, 1.0]]))
    assert occ.sum() == 1


def test_folded_field_equals_direct_sum():
    from vortexnav.core.vortex import cell_kernels

    rng = np.random.default_rng(5)
    for spec in (SPEC, GridSpec(0.15, 1.5, 3.0), GridSpec(0.2, 1.1, 2.0)):
        k_x, k_z = cell_kernels(spec)
        for _ in range(20):
            mu = rng.uniform(size=spec.shape) * (rng.uniform(size=spec.shape) < 0.1)
            direct = np.array([np.sum(mu * k_x), np.sum(mu * k_z)])
            assert np.allclose(vortex_field(spec, mu), direct, rtol=1e-12, atol=1e-12)
