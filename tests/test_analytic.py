"""The analytic ideal-feature mode: geometry against closed forms, occlusion, and
agreement with the rendered mode frame by frame.

Measured (60 random poses on and off the path of A, any pan; 3646 spheres seen by both):
image points agree to 0.11 px median per axis (mean bias 0.02 px, p95 0.8 px: spheres cut by
an obstacle or the image border), 95 % of the spheres the renderer shows are found (the
misses: slivers of 2-6 pixels behind an obstacle's edge or at the image border).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vortexnav.sim import analytic
from vortexnav.sim.simulator import Simulator
from vortexnav.world import Obstacle, load_scenario
from vortexnav.world.specs import CameraSpec

SCEN = Path(__file__).resolve().parent.parent / "datasets" / "scenarios"


def test_ellipse_centre_and_area_closed_forms():
    rng = np.random.default_rng(0)
    P = np.column_stack(
        (rng.uniform(-5, 5, 200), rng.uniform(-3, 3, 200), rng.uniform(4.0, 40.0, 200))
    )
    r = 0.35
    centre, _ = analytic.ellipse_of_sphere(P, r)
    # far spheres: the centre tends to the projection of the sphere's centre
    c_tiny, a_tiny = analytic.ellipse_of_sphere(P, 1e-4)
    assert np.allclose(c_tiny, P[:, :2] / P[:, 2:], atol=1e-9)
    assert np.allclose(a_tiny, math.pi * (1e-4) ** 2 / P[:, 2] ** 2, rtol=1e-3)
    # on the axis: a circle of radius tan(asin(r/d))
    on_axis = np.array([[0.0, 0.0, 5.0]])
    c0, a0 = analytic.ellipse_of_sphere(on_axis, r)
    assert np.allclose(c0, 0.0)
    assert a0[0] == pytest.approx(math.pi * math.tan(math.asin(r / 5.0)) ** 2, rel=1e-12)
    # off axis the centre moves outwards (perspective), never inwards
    assert np.all(np.abs(centre) >= np.abs(P[:, :2] / P[:, 2:]) - 1e-12)
    # in the x-z plane the ellipse spans the two tangent rays at theta -+ a: its centre is the
    # midpoint of their projections tan(theta -+ a)
    for theta in (0.2, 0.6, 0.8):
        d = 7.0
        c, _ = analytic.ellipse_of_sphere(
            np.array([[d * math.sin(theta), 0, d * math.cos(theta)]]), r
        )
        a_ = math.asin(r / d)
        assert c[0, 0] == pytest.approx(
            (math.tan(theta + a_) + math.tan(theta - a_)) / 2, rel=1e-12
        )
        assert c[0, 1] == 0.0


def test_disc_samples_lie_on_the_visible_disc():
    P = np.array([[1.0, -0.5, 6.0], [-3.0, 0.2, 12.0]])
    smp = analytic.disc_samples(P, 0.35)
    assert smp.shape == (2, analytic.N_SAMPLES, 3)
    rel = smp - P[:, None, :]
    view = P / np.linalg.norm(P, axis=1)[:, None]
    assert np.allclose(np.einsum("nsk,nk->ns", rel, view), 0.0, atol=1e-12)
    radii = np.linalg.norm(rel, axis=2)
    assert np.all(radii <= 0.35 + 1e-12)
    assert analytic.WEIGHTS.sum() == pytest.approx(1.0)


def test_a_nearer_sphere_hides_the_one_behind():
    P = np.array([[0.0, 0.0, 20.0], [0.0, 0.0, 10.0], [3.0, 0.0, 10.0]])
    smp = analytic.disc_samples(P, 0.35)
    hidden = analytic.hidden_by_spheres(smp, P, 0.35)
    assert hidden[0].all()  # the far one is fully behind the middle one
    assert not hidden[1].any() and not hidden[2].any()
    # half behind: only some samples hidden
    P2 = np.array([[0.8, 0.0, 20.0], [0.0, 0.0, 10.0]])
    h2 = analytic.hidden_by_spheres(analytic.disc_samples(P2, 0.35), P2, 0.35)
    assert 0 < h2[0].sum() < analytic.N_SAMPLES


def _straight_world(features):
    from vortexnav.world import World
    from vortexnav.world.path import ClosedPath

    path = ClosedPath.from_control_points([[0, 0], [40, 0], [40, 40], [0, 40]])
    return World(path=path, features=np.array(features, dtype=float), feature_radius=0.35)


def test_obstacle_occlusion_full_and_partial():
    world = _straight_world([(20.0, 0.0, 0.8), (20.0, 3.0, 0.8), (20.0, -1.2, 0.8)])
    wall = Obstacle("wall", (10.0, -0.3), (0.4, 1.6, 1.5), 0.0)
    with Simulator(world, [wall]) as sim:
        sim.reset(0.0, 0.0, 0.0, 0.0)
        fa = sim.analytic_features()
        _, seg = sim.capture()
        fr = sim.extract_features(seg)
    assert list(fr.ids) == list(fa.ids)
    assert 0 not in fa.ids  # straight behind the wall
    assert 1 in fa.ids  # beside it
    assert np.allclose(fa.uv, fr.uv, atol=0.5)


@pytest.mark.parametrize("occlusion", ["raytest", "boxes"])
def test_pruned_extraction_equals_sampling_every_sphere(occlusion, monkeypatch):
    """Only the spheres at risk of a hidden sample are sampled (most frames' cost);
    the others are wholly visible, so the result is the one of sampling every sphere."""
    scn = load_scenario(SCEN / "D.toml")
    rng = np.random.default_rng(5)
    full = analytic.analytic_features
    n_frames = 0
    with Simulator(scn.world, scn.obstacles) as sim:
        for _ in range(40):
            sim.reset_on_path(rng.uniform(0, 59), rng.uniform(-2, 2), rng.uniform(-1.5, 1.5))
            fast = sim.analytic_features(occlusion)
            monkeypatch.setattr(
                analytic, "analytic_features", lambda *a, **k: full(*a, **k, prune=False)
            )
            ref = sim.analytic_features(occlusion)
            monkeypatch.setattr(analytic, "analytic_features", full)
            assert np.array_equal(fast.ids, ref.ids)
            assert np.allclose(fast.uv, ref.uv, rtol=0, atol=1e-9)
            assert np.allclose(fast.n_pixels, ref.n_pixels, rtol=1e-12, atol=0)
            n_frames += len(ref) > 0
    assert n_frames >= 35


def test_box_occlusion_slab_test_against_known_segments():
    centres = np.array([[5.0, 0.0, 0.0], [0.0, 5.0, 0.0]])
    rot = np.stack([np.eye(3), np.eye(3)])
    half = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]])
    pts = np.array([[10.0, 0.0, 0.0], [4.0, 0.0, 0.0], [10.0, 2.0, 0.0], [0.0, 9.0, 0.3]])
    hit = analytic.hidden_by_boxes(np.zeros(3), pts, centres, rot, half)
    assert list(hit) == [True, False, False, True]
    only_first = np.array([[True] * 4, [False] * 4])
    assert list(analytic.hidden_by_boxes(np.zeros(3), pts, centres, rot, half, only_first)) == [
        True, False, False, False,
    ]  # fmt: skip


def test_features_in_front_only_and_inside_the_image():
    cam = CameraSpec()
    P = np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 10.0]])
    keep, uv, npx = analytic.analytic_features(P, 0.35, cam, lambda pts, which: pts[:, 0] > 1e9)
    assert list(keep) == [True, False]
    assert uv[0] == pytest.approx([cam.cx + 0.5, cam.cy - 0.5])
    assert npx[0] == pytest.approx(math.pi * (cam.fx * math.tan(math.asin(0.035))) ** 2, rel=1e-9)


@pytest.mark.parametrize("name", "AD")
def test_analytic_agrees_with_rendered_frame_by_frame(name):
    scn = load_scenario(SCEN / f"{name}.toml")
    rng = np.random.default_rng(11)
    errs, n_rendered, n_found, n_extra = [], 0, 0, 0
    with Simulator(scn.world, scn.obstacles) as sim:
        for _ in range(25):
            sim.reset_on_path(rng.uniform(0, 59), rng.uniform(-2, 2), rng.uniform(-1.5, 1.5))
            _, seg = sim.capture()
            fr = sim.extract_features(seg)
            fa = sim.analytic_features()
            _, ir, ia = np.intersect1d(fr.ids, fa.ids, return_indices=True)
            errs.append(fa.uv[ia] - fr.uv[ir])
            assert np.allclose(fa.XY, scn.world.camera.to_normalized(fa.uv))
            n_rendered += len(fr)
            n_found += len(ir)
            n_extra += len(fa) - len(ia)
    e = np.vstack(errs)
    assert np.all(np.median(np.abs(e), axis=0) < 0.2), np.median(np.abs(e), axis=0)
    assert np.all(np.abs(e.mean(axis=0)) < 0.1), e.mean(axis=0)
    assert np.percentile(np.linalg.norm(e, axis=1), 95) < 1.5
    assert n_found >= 0.92 * n_rendered, (n_found, n_rendered)
    assert n_extra <= 0.02 * n_rendered, (n_extra, n_rendered)


def test_explicit_sums_keep_einsums_bits():
    """The three-term sums written out (``analytic._sum3``, in the order numpy's einsum adds
    three terms on this build) give the einsum's bits, for each einsum they replace: |q|^2 of
    the samples, q . c of the sample-occluder pairs and the box-frame directions."""
    rng = np.random.default_rng(11)
    q = rng.normal(size=(500, 19, 3)) * rng.choice([1e-3, 1.0, 1e3], size=(500, 19, 3))
    c = rng.normal(size=(500, 3))
    rot = rng.normal(size=(500, 3, 3))
    q_t = np.ascontiguousarray(q.transpose(2, 1, 0))  # (3, S, n) as the samples are built
    assert np.array_equal(analytic._sum3(q_t * q_t).T, np.einsum("nsk,nsk->ns", q, q))
    dot = analytic._sum3(q_t * np.ascontiguousarray(c.T)[:, None, :]).T
    assert np.array_equal(dot, np.einsum("psk,pk->ps", q, c))
    seg = np.ascontiguousarray(c.T)  # (3, m) segment directions
    box = analytic._sum3(rot[:3].transpose(2, 0, 1)[:, :, :, None] * seg[:, None, None, :])
    ref = np.einsum(
        "pij,pj->pi", rot[:3][:, None].repeat(500, 1).reshape(-1, 3, 3), np.tile(c, (3, 1))
    )
    assert np.array_equal(box.transpose(0, 2, 1).reshape(-1, 3), ref)
