"""The fast render path: ground composited in numpy, out-of-view spheres culled.

The controller sees the same thing: over random poses of every scenario (on and off the path,
any pan, any heading) the features (ids, pixel centroids, pixel counts) are bit-identical to the
reference render (everything drawn by pybullet) in the paper's world, and the image differs only
where the reference
drew the ground (or left the background), on at most ``MAX_DIFF_PX`` pixels per frame. Measured
on 400 frames: at most 2 pixels, 0.8 on average, all on the horizon row where the renderer's own
rounding of the ground's far edge ties. The textured world's posters are painted in numpy as
well: tests/test_poster_render.py compares that world with the reference.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vortexnav.sim.simulator import Simulator
from vortexnav.world import load_scenario

SCEN = Path(__file__).resolve().parent.parent / "datasets" / "scenarios"
MAX_DIFF_PX = 4
FRAMES = 20


def _random_poses(rng: np.random.Generator, n: int):
    for k in range(n):
        s = rng.uniform(0.0, 59.0)
        lateral = rng.uniform(-2.5, 2.5)
        phi = rng.uniform(-math.pi / 2, math.pi / 2)
        heading = rng.uniform(-math.pi, math.pi) if k % 4 == 3 else None
        yield s, lateral, phi, heading


def _place(sim: Simulator, s: float, lateral: float, phi: float, heading: float | None) -> None:
    sim.reset_on_path(s, lateral, phi)
    if heading is not None:
        st = sim.state
        sim.reset(st.x, st.y, heading, phi)


@pytest.mark.parametrize("name", [*"ABCD"])
def test_fast_render_sees_what_the_reference_render_sees(name):
    scn = load_scenario(SCEN / f"{name}.toml")
    rng = np.random.default_rng([15, *map(ord, name)])
    with (
        Simulator(scn.world, scn.obstacles, fast_render=False) as ref,
        Simulator(scn.world, scn.obstacles) as fast,
    ):
        assert fast._ground_rgb is not None, "the shipped ground is one flat colour"
        diffs, shown = [], []
        for pose in _random_poses(rng, FRAMES):
            _place(ref, *pose)
            _place(fast, *pose)
            a, seg_a = ref.capture()
            b, seg_b = fast.capture()
            fa, fb = ref.extract_features(seg_a), fast.extract_features(seg_b)
            assert np.array_equal(fa.ids, fb.ids), pose
            assert np.array_equal(fa.uv, fb.uv), pose
            assert np.array_equal(fa.XY, fb.XY), pose
            assert np.array_equal(fa.n_pixels, fb.n_pixels), pose
            # every sphere the reference shows is drawn (not culled) by the fast path
            assert fast._shown[fa.ids].all()
            diff = np.any(a != b, axis=2).reshape(-1)
            drew_ground = seg_a == ref._ground
            assert not np.any(diff & ~drew_ground & (seg_a != -1)), "changed a non-ground pixel"
            # where the reference drew the ground, the fast path drew the same colour
            ground_pixels = b.reshape(-1, 3)[drew_ground & ~diff]
            assert np.all(ground_pixels == fast._ground_rgb)
            diffs.append(int(diff.sum()))
            shown.append(int(fast._shown.sum()))
        assert max(diffs) <= MAX_DIFF_PX, diffs
        assert len(fast._shown) == scn.world.n_features
        assert np.mean(shown) < 0.5 * scn.world.n_features  # culling really removes spheres


def test_ground_colour_is_measured_not_assumed(tmp_path):
    """The composited colour is the one the renderer gives the ground box (one flat colour)."""
    scn = load_scenario(SCEN / "A.toml")
    with Simulator(scn.world, scn.obstacles, fast_render=False) as ref:
        ref.reset_on_path(20.0, 0.0, 0.4)
        rgb, seg = ref.capture()
        ground = rgb.reshape(-1, 3)[seg == ref._ground]
        assert len(ground) > 10_000
        colours = np.unique(ground, axis=0)
        assert len(colours) == 1
    with Simulator(scn.world, scn.obstacles) as fast:
        assert np.array_equal(fast._ground_rgb, colours[0])


def test_culling_follows_the_camera():
    """A sphere leaves the drawn set when the camera turns away from it and comes back."""
    scn = load_scenario(SCEN / "A.toml")
    with Simulator(scn.world, scn.obstacles) as sim:
        sim.reset_on_path(10.0, 0.0, 0.0)
        _, seg = sim.capture()
        seen = sim.extract_features(seg).ids
        shown_fwd = sim._shown.copy()
        st = sim.state
        sim.reset(st.x, st.y, st.theta + math.pi, 0.0)
        _, seg = sim.capture()
        assert not np.any(sim._shown[seen]), "spheres behind the camera are culled"
        assert not np.any(sim._shown & shown_fwd)
        sim.reset(st.x, st.y, st.theta, 0.0)
        _, seg = sim.capture()
        assert np.array_equal(sim.extract_features(seg).ids, seen)


def test_sphere_bodies_sharing_one_graphics_shape_draw_the_same_frames(monkeypatch):
    """The feature spheres are created in one batch whose bodies after the first reuse its
    graphics shape (``URDF_ENABLE_CACHED_GRAPHICS_SHAPES``): the same body ids, the same frames
    and the same features as spheres each given their own, over random poses of D."""
    import pybullet as p

    scn = load_scenario(SCEN / "D.toml")
    create = p.createMultiBody
    flags_seen = []

    def own_shapes(*args, **kwargs):
        flags_seen.append(kwargs.pop("flags", 0))
        return create(*args, **kwargs)

    with Simulator(scn.world, scn.obstacles) as cached:
        monkeypatch.setattr(p, "createMultiBody", own_shapes)
        with Simulator(scn.world, scn.obstacles) as own:
            monkeypatch.undo()
            assert p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES in flags_seen
            assert np.array_equal(cached._feature_ids, own._feature_ids)
            rng = np.random.default_rng(23)
            for pose in _random_poses(rng, FRAMES):
                _place(cached, *pose)
                _place(own, *pose)
                (a, seg_a), (b, seg_b) = cached.capture(), own.capture()
                assert np.array_equal(a, b) and np.array_equal(seg_a, seg_b), pose
