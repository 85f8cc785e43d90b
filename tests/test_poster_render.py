"""The textured world's posters painted in numpy (``vortexnav.sim.posters``) against the
reference render (``fast_render=False``: pybullet's tiny renderer draws them).

The painter reproduces the renderer's pixel convention, nearest texel and lighting, so the
images agree but for ties: a poster pixel whose depth equals, to float32 rounding, that of a
sphere crossing the poster's plane, or one on a poster's edge. Tolerances below: mean absolute
difference <= ``MAX_MEAN_ABS`` grey levels per frame, at most ``MAX_FRAC_OFF`` of the pixels
more than 8 levels apart, and >= 99.9 % of the poster pixels with the reference's body id
(measured on 40 frames: mean 0.0003 levels, 3e-6 of the pixels, every poster pixel's id).
The worlds are drawn by the tiny renderer here (``World.drawn_by("tiny")``): the fast path
against pybullet's own drawing, the sphere culling of the tiny renderer's frames.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from vortexnav.sim.simulator import Simulator
from vortexnav.world import load_scenario

SCEN = Path(__file__).resolve().parent.parent / "datasets" / "scenarios"
MAX_MEAN_ABS = 0.1
MAX_FRAC_OFF = 0.002
MIN_SEG_AGREE = 0.999


@pytest.fixture(scope="module")
def sims():
    scn = load_scenario(SCEN / "textured" / "A.toml")
    world = scn.world.drawn_by("tiny")
    with (
        Simulator(world, scn.obstacles, fast_render=False) as ref,
        Simulator(world, scn.obstacles) as fast,
    ):
        yield ref, fast


def _place_camera(sim: Simulator, cam_xy, heading: float) -> None:
    """Put the optical centre at ``cam_xy`` looking along ``heading`` (pan 0)."""
    d = sim.world.robot.delta
    sim.reset(cam_xy[0] - d * math.cos(heading), cam_xy[1] - d * math.sin(heading), heading)


def _compare(ref: Simulator, fast: Simulator) -> dict:
    a, seg_a = ref.capture()
    b, seg_b = fast.capture()
    grey_a = a.astype(np.float64).mean(axis=2)
    grey_b = b.astype(np.float64).mean(axis=2)
    diff = np.abs(grey_a - grey_b)
    poster = np.isin(seg_a, ref._poster_ids) | np.isin(seg_b, ref._poster_ids)
    return {
        "mean_abs": float(diff.mean()),
        "frac_off": float(np.mean(diff > 8)),
        "seg_agree": float(np.mean(seg_a[poster] == seg_b[poster])) if poster.any() else 1.0,
        "poster_px": int(poster.sum()),
        "seg_a": seg_a.reshape(diff.shape),
        "seg_b": seg_b.reshape(diff.shape),
    }


def _assert_close(r: dict) -> None:
    assert r["mean_abs"] <= MAX_MEAN_ABS, r["mean_abs"]
    assert r["frac_off"] <= MAX_FRAC_OFF, r["frac_off"]
    assert r["seg_agree"] >= MIN_SEG_AGREE, r["seg_agree"]


def _poster_corners_cam(sim: Simulator, i: int) -> np.ndarray:
    pos, quat = sim._camera_link()
    rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    basis = rot[:, [1, 2, 0]] * np.array([-1.0, -1.0, 1.0])
    return (sim._posters._corners[i] - pos) @ basis


def test_seeded_poses_agree_with_the_reference(sims):
    ref, fast = sims
    rng = np.random.default_rng(20)
    length = ref.world.path.length
    shown = []
    for k in range(12):
        s, lateral, phi = rng.uniform(0, length), rng.uniform(-2.5, 2.5), rng.uniform(-1.5, 1.5)
        turn = rng.uniform(-math.pi, math.pi) if k % 4 == 3 else 0.0  # any heading
        for sim in (ref, fast):
            sim.reset_on_path(s, lateral, phi)
            st = sim.state
            sim.reset(st.x, st.y, st.theta + turn, phi)
        r = _compare(ref, fast)
        _assert_close(r)
        shown.append(r["poster_px"])
    assert min(shown) > 0, "every pose sees posters"


def test_poster_partly_off_screen_and_partly_near_clipped(sims):
    """A poster seen from 0.4 m in front of one end, looking along it: part of it is off the
    image and its near corners lie behind the near plane (clipped before projecting)."""
    ref, fast = sims
    ps = ref.world.posters[3]
    c = np.asarray(ps.center)
    n = np.array([math.cos(ps.yaw), math.sin(ps.yaw)])
    along = np.array([-n[1], n[0]])
    cam = c[:2] + 0.4 * n + 0.3 * ps.size[0] * along  # near one end, in front of the face
    heading = math.atan2(-along[1], -along[0]) + 0.5  # looking along the face, towards it
    for sim in (ref, fast):
        _place_camera(sim, cam, heading)
    pc = _poster_corners_cam(fast, 3)
    assert (pc[:, 2] < fast.world.camera.near).any() and (pc[:, 2] > 1.0).any(), pc
    r = _compare(ref, fast)
    mask = r["seg_b"] == fast._poster_ids[3]
    assert mask.sum() > 1000
    assert mask[:, 0].any() or mask[:, -1].any() or mask[0].any() or mask[-1].any()
    _assert_close(r)


def test_poster_behind_an_obstacle_is_occluded(sims):
    """The camera on the line from a poster through an obstacle box: the box hides part of the
    poster in both renders."""
    ref, fast = sims
    ob = ref.obstacles[0]
    centres = np.array([ps.center[:2] for ps in ref.world.posters])
    i = int(np.argmin(np.hypot(*(centres - np.asarray(ob.center)).T)))
    toward = centres[i] - np.asarray(ob.center)
    toward /= np.linalg.norm(toward)
    cam = np.asarray(ob.center) - 2.5 * toward
    heading = math.atan2(toward[1], toward[0])
    for sim in (ref, fast):
        _place_camera(sim, cam, heading)
    r = _compare(ref, fast)
    seg_a, seg_b = r["seg_a"], r["seg_b"]
    pid, oid = fast._poster_ids[i], fast.obstacle_ids[0]
    assert (seg_b == pid).sum() > 100, "the poster shows around the box"
    rows, cols = np.nonzero(seg_b == pid)
    box = seg_a[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
    assert (box == oid).sum() > 100, "the box stands in front of the poster"
    assert np.array_equal(seg_a == oid, seg_b == oid)
    _assert_close(r)


def test_features_match_but_for_ties(sims):
    """The spheres' features: the same ids; centroids the same but where a sphere crossing a
    poster's plane ties with it on a pixel (within 0.5 px, pixel counts within 2)."""
    ref, fast = sims
    rng = np.random.default_rng(21)
    for _ in range(10):
        s, lateral, phi = rng.uniform(0, ref.world.path.length), rng.uniform(-2, 2), 0.3
        for sim in (ref, fast):
            sim.reset_on_path(s, lateral, phi)
        fa = ref.extract_features(ref.capture()[1])
        fb = fast.extract_features(fast.capture()[1])
        assert np.array_equal(fa.ids, fb.ids)
        assert np.abs(fa.uv - fb.uv).max(initial=0.0) <= 0.5
        assert np.abs(fa.n_pixels - fb.n_pixels).max(initial=0) <= 2


def test_capture_is_deterministic(sims):
    _, fast = sims
    fast.reset_on_path(30.0, 0.5, -0.4)
    a, seg_a = fast.capture()
    a, seg_a = a.copy(), seg_a.copy()
    fast.reset_on_path(5.0)
    fast.capture()
    fast.reset_on_path(30.0, 0.5, -0.4)
    b, seg_b = fast.capture()
    assert np.array_equal(a, b) and np.array_equal(seg_a, seg_b)
    scn = load_scenario(SCEN / "textured" / "A.toml")
    with Simulator(scn.world.drawn_by("tiny"), scn.obstacles) as other:
        other.reset_on_path(30.0, 0.5, -0.4)
        c, seg_c = other.capture()
    assert np.array_equal(a, c) and np.array_equal(seg_a, seg_c)
    frames = []  # the world's own renderer (numpy): the same frame from two simulators
    for _ in range(2):
        with Simulator(scn.world, scn.obstacles) as sim:
            sim.reset_on_path(5.0)
            sim.capture()
            sim.reset_on_path(30.0, 0.5, -0.4)
            frames.append(sim.capture())
    assert scn.world.camera.renderer == "numpy"
    assert all(np.array_equal(x, y) for x, y in zip(*frames, strict=True))


def test_depth_image_sees_the_posters(sims):
    """depth_image (ground truth of the match precision study) with the posters painted: the
    reference's depth on the posters' pixels, to float32 rounding of the depth buffer."""
    ref, fast = sims
    rng = np.random.default_rng(22)
    for _ in range(4):
        s, phi = rng.uniform(0, ref.world.path.length), rng.uniform(-1, 1)
        for sim in (ref, fast):
            sim.reset_on_path(s, 0.0, phi)
        _, seg = ref.capture()
        on_poster = np.isin(seg, ref._poster_ids).reshape(ref.world.camera.height, -1)
        za, zb = ref.depth_image(), fast.depth_image()
        assert on_poster.sum() > 500
        rel = np.abs(za - zb) / za
        assert np.mean(rel[on_poster] < 1e-4) >= MIN_SEG_AGREE
        assert np.all(zb[on_poster] < 0.99 * ref.world.camera.far)  # not the sky behind


def test_the_paper_world_paints_no_poster():
    scn = load_scenario(SCEN / "A.toml")
    with Simulator(scn.world, scn.obstacles) as sim:
        assert sim._posters is None and not sim._poster_ids


@pytest.mark.parametrize("world", ["textured", "textured-rect"])
def test_spheres_hidden_behind_posters_change_no_pixel(world):
    """The spheres a poster hides wholly are not given to the renderer
    (``PosterPainter.covered``): every frame, mask, depth image and feature is what it is with
    all of them drawn, over seeded poses off the path, turned and panned; and a good share of
    the spheres in view is spared (the textured worlds' far spheres stand behind posters)."""
    from vortexnav.world import load_world

    w = load_world(SCEN.parent / "worlds" / f"{world}.toml").drawn_by("tiny")
    rng = np.random.default_rng(21)
    with Simulator(w) as culled, Simulator(w) as drawn:
        drawn._posters.covered = lambda pos, rot, pts, r: np.zeros(len(pts), dtype=bool)
        spared = in_view = 0
        for i in range(40):
            x, y, th = w.path.pose_at(rng.uniform(0, w.path.length))
            dx, dy = rng.normal(0, 1.0, 2)
            pose = (x + dx, y + dy, th + rng.normal(0, 0.5), rng.uniform(-1.5, 1.5) * (i % 2))
            culled.reset(*pose)
            drawn.reset(*pose)
            (rgb_a, seg_a), (rgb_b, seg_b) = culled.capture(), drawn.capture()
            assert np.array_equal(rgb_a, rgb_b) and np.array_equal(seg_a, seg_b), i
            fa, fb = culled.extract_features(seg_a), drawn.extract_features(seg_b)
            for name in ("ids", "uv", "XY", "n_pixels"):
                assert np.array_equal(getattr(fa, name), getattr(fb, name)), (i, name)
            spared += int((culled._shown != drawn._shown).sum())
            in_view += int(drawn._shown.sum())
            if i % 8 == 0:
                assert np.array_equal(culled.depth_image(), drawn.depth_image()), i
        assert spared > 0.25 * in_view
