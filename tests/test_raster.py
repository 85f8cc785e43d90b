"""The numpy renderer (``camera.renderer = "numpy"``, :mod:`vortexnav.sim.raster`): its geometry
against closed forms, its frames against the tiny renderer's on the same poses, and a taught
and replayed textured world drawn by it, whose image matches keep their precision."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vortexnav.sim.raster import Boxes, Raster
from vortexnav.world.specs import CameraSpec

CAM = CameraSpec()
LOOK_X = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
"""Camera link axes (columns: forward, left, up) of a camera looking along world +x."""


def _z(raster: Raster, d: np.ndarray) -> np.ndarray:
    """Depth along the optical axis [m] of depth buffer values ``d``."""
    return raster._depth_g / (raster._depth_f - d.astype(np.float64))


def test_a_sphere_ahead_is_a_disc_at_the_axis_with_its_depth():
    """A sphere of radius r at distance z on the optical axis: a disc of radius
    f r / sqrt(z^2 - r^2) [px] centred on the axis's pixel (cx + 1/2, cy - 1/2: the renderer's
    convention), its nearest point at depth z - r, lit more on the side the light comes from."""
    raster = Raster(CAM, (0.0, 1.0, 0.0))  # light from the left (world +y)
    z, r = 6.0, 0.5
    rgba, seg, depth = raster.draw(np.zeros(3), LOOK_X, [[z, 0.0, 0.0]], r, (0.2, 0.8, 0.2), [7])
    v, u = np.nonzero(seg == 7)
    radius_px = CAM.fx * r / math.sqrt(z * z - r * r)
    assert len(u) == pytest.approx(math.pi * radius_px**2, rel=0.03)
    assert u.mean() == pytest.approx(CAM.cx + 0.5, abs=0.05)
    assert v.mean() == pytest.approx(CAM.cy - 0.5, abs=0.05)
    assert _z(raster, depth[seg == 7]).min() == pytest.approx(z - r, abs=1e-3)
    assert np.all(seg[seg != 7] == -1) and np.all(depth[seg != 7] == 1.0)
    assert np.all(rgba[seg != 7] == 255)
    green = rgba[..., 1].astype(int)
    left, right = green[seg == 7][u < CAM.cx - 5], green[seg == 7][u > CAM.cx + 5]
    assert left.mean() > right.mean() + 10  # the left half faces the light


def test_the_nearer_sphere_hides_the_farther_one():
    raster = Raster(CAM, (0.3, 0.5, 1.0))
    centres = [[10.0, 0.0, 0.0], [5.0, 0.1, 0.0]]  # the second nearer, in front of the first
    _, seg, depth = raster.draw(np.zeros(3), LOOK_X, centres, 0.5, (0.1, 0.7, 0.1), [1, 2])
    far_alone = raster.draw(np.zeros(3), LOOK_X, centres[:1], 0.5, (0.1, 0.7, 0.1), [1])[1]
    both = (far_alone == 1) & (seg >= 0)
    assert (seg[both] == 2).mean() > 0.9  # the near disc (radius 13.5 px) covers the far one
    assert (seg == 1).sum() < (far_alone == 1).sum()
    assert _z(raster, depth[seg == 2]).max() < 5.0


def test_of_two_spheres_at_one_place_the_first_listed_shows_and_frames_do_not_carry_over():
    """Equal depths at a pixel (two spheres at one centre): the first listed shows, wherever
    the pair stands in the list; a frame is the same after any earlier frame (the renderer's
    per-pixel scratch is cleared between frames)."""
    raster = Raster(CAM, (0.3, 0.5, 1.0))
    colour = (0.1, 0.7, 0.1)
    far = [[12.0, -0.3, 0.2]]  # partly behind the pair
    alone = raster.draw(np.zeros(3), LOOK_X, far, 0.5, colour, [5])
    for centres, ids in (([[6.0, 0.0, 0.0]] * 2, [3, 4]), ([[6.0, 0.0, 0.0]] * 2 + far, [4, 3, 5])):
        _, seg, _ = raster.draw(np.zeros(3), LOOK_X, centres, 0.5, colour, ids)
        assert (seg == ids[0]).sum() > 100 and not (seg == ids[1]).any()
    again = raster.draw(np.zeros(3), LOOK_X, far, 0.5, colour, [5])
    for a, b in zip(alone, again, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_box_face_is_the_rectangle_of_its_plane():
    """A box whose near face stands 4 m ahead, 2 x 1 m, facing the camera: the pixels of the
    rectangle's image, at depth 4; a wall whose face starts behind the near plane draws the
    part ahead of it."""
    raster = Raster(CAM, (0.3, 0.5, 1.0))
    boxes = Boxes(
        centres=np.array([[4.5, 0.0, 0.0]]),
        half=np.array([[0.5, 1.0, 0.5]]),
        world_to_box=np.eye(3)[None],
        colours=np.array([[0.5, 0.0, 0.5]]),
        ids=np.array([3]),
    )
    _, seg, depth = raster.draw(np.zeros(3), LOOK_X, np.zeros((0, 3)), 0.3, (0, 1, 0), [], boxes)
    v, u = np.nonzero(seg == 3)
    f = CAM.fx
    assert u.max() - u.min() + 1 == pytest.approx(2 * f * 1.0 / 4.0, abs=1.5)
    assert v.max() - v.min() + 1 == pytest.approx(2 * f * 0.5 / 4.0, abs=1.5)
    assert np.allclose(_z(raster, depth[seg == 3]), 4.0, atol=1e-3)
    # a wall from beside the camera to 4 m ahead, on the right: clipped at the near plane
    wall = dataclasses.replace(
        boxes, centres=np.array([[2.0, -1.5, 0.0]]), half=np.array([[2.0, 1.0, 0.5]])
    )
    _, seg, depth = raster.draw(np.zeros(3), LOOK_X, np.zeros((0, 3)), 0.3, (0, 1, 0), [], wall)
    v, u = np.nonzero(seg == 3)
    assert len(u) > 2000 and u.min() > CAM.cx  # its inner face, on the right half
    assert _z(raster, depth[seg == 3]).min() >= CAM.near


def _small_world(small_teach, tmp_path, renderer: str):
    from vortexnav.world.files import load_world

    text = (small_teach.parent / "small.toml").read_text()
    path = tmp_path / f"small-{renderer}.toml"
    path.write_text(text + f'\n[camera]\nrenderer = "{renderer}"\n')
    return path, load_world(path)


def test_its_frames_agree_with_the_tiny_renderers(small_teach, tmp_path):
    """Along the small textured world's path, the numpy renderer and the tiny renderer see the
    same features at nearly the same centroids (the tiny renderer's spheres are hulls inside the
    true ones) and nearly the same grey levels."""
    from vortexnav.sim import Simulator

    frames = {}
    for renderer in ("tiny", "numpy"):
        _, world = _small_world(small_teach, tmp_path, renderer)
        with Simulator(world) as sim:
            out = []
            for s in np.linspace(0.0, world.path.length, 24, endpoint=False):
                x, y, th = world.path.pose_at(s)
                sim.reset(x, y, th, 0.3 * math.sin(s))
                rgb, seg = sim.capture()
                f = sim.extract_features(seg)
                out.append(
                    (rgb, dict(zip(np.asarray(f.ids).tolist(), np.asarray(f.uv), strict=True)))
                )
            frames[renderer] = out
    shared, alone, moved, grey = 0, 0, [], []
    for (rgb_t, ft), (rgb_n, fn) in zip(frames["tiny"], frames["numpy"], strict=True):
        grey.append(np.abs(rgb_t.astype(int).mean(-1) - rgb_n.astype(int).mean(-1)).mean())
        common = ft.keys() & fn.keys()
        shared += len(common)
        alone += len(ft.keys() ^ fn.keys())
        moved += [float(np.hypot(*(ft[k] - fn[k]))) for k in common]
    assert shared > 100 and alone <= 0.05 * shared
    assert np.percentile(moved, 95) < 0.7 and max(grey) < 1.0


def test_a_textured_world_drawn_in_numpy_is_taught_and_replayed_with_precise_matches(
    small_teach, tmp_path
):
    """Teach, build an ORB database and replay the small textured world drawn by the numpy
    renderer: the replay tracks and matches, and >= 95 % of its inliers lie within 2 px of the
    ground truth's reprojection (``Simulator.depth_image`` drawn the same way)."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.pipeline.teach import teach
    from vortexnav.studies.precision import match_precision
    from vortexnav.vision.tracking import TrackSpec

    world, _ = _small_world(small_teach, tmp_path, "numpy")
    teach(world, tmp_path / "teach.mcap", progress=False)
    db = build_database(tmp_path / "teach.mcap", tmp_path / "db", features="orb")
    scn = tmp_path / "scn.toml"
    scn.write_text(f'name = "s"\ndescription = "no obstacle"\nworld = "{world.as_posix()}"\n')
    opts = ReplayOptions(max_time_s=4.0)
    replay(db.path, scn, tmp_path / "r.mcap", options=opts, progress=False)
    df = Recording.open(tmp_path / "r.mcap").control_frame()
    assert df["tracked"].mean() >= 0.5 and df["n_inliers"].median() >= 10
    prec = match_precision(tmp_path / "r.mcap", db.path, every=2, tracking=TrackSpec())
    assert prec.e_mismatch == 0 and prec.within(2.0) >= 0.95, prec.to_dict()


def test_a_renderer_the_project_does_not_have_is_refused(small_teach, tmp_path):
    from vortexnav.errors import ConfigError
    from vortexnav.world.files import load_world

    bad = tmp_path / "bad.toml"
    text = (small_teach.parent / "small.toml").read_text()
    bad.write_text(text + '\n[camera]\nrenderer = "opengl"\n')
    with pytest.raises(ConfigError, match=r"camera\.renderer must be one of"):
        load_world(bad)


def test_the_numpy_renderer_needs_the_fast_path(small_teach, tmp_path):
    from vortexnav.sim.simulator import Simulator, SimulatorError

    _, world = _small_world(small_teach, tmp_path, "numpy")
    with pytest.raises(SimulatorError, match="fast render path"):
        Simulator(world, fast_render=False)


def test_a_world_drawn_by_another_renderer_is_the_same_world(small_teach, tmp_path):
    """``World.drawn_by``: the same world (text, hash, features) whose frames another renderer
    draws, frame for frame those of the world whose ``[camera]`` names that renderer."""
    from vortexnav.errors import ConfigError
    from vortexnav.sim import Simulator
    from vortexnav.world.files import load_world

    tiny = load_world(small_teach.parent / "small.toml")
    drawn = tiny.drawn_by("numpy")
    assert tiny.camera.renderer == "tiny" and drawn.camera.renderer == "numpy"
    assert drawn.sha256 == tiny.sha256 and drawn.source_text == tiny.source_text
    np.testing.assert_array_equal(drawn.features, tiny.features)
    assert tiny.drawn_by(None) is tiny and tiny.drawn_by("tiny") is tiny
    with pytest.raises(ConfigError, match="renderer must be one of tiny, numpy"):
        tiny.drawn_by("opengl")
    _, own = _small_world(small_teach, tmp_path, "numpy")
    with Simulator(drawn) as a, Simulator(own) as b:
        for s in (0.0, 7.0, 15.0):
            for sim in (a, b):
                sim.reset(*tiny.path.pose_at(s), 0.2)
            for x, y in zip(a.capture(), b.capture(), strict=True):
                np.testing.assert_array_equal(x, y)


def test_a_database_taught_with_one_renderer_replays_with_the_other(orb_db, small_teach, tmp_path):
    """A replay drawn by the numpy renderer (``ReplayOptions.renderer``) on the ORB database of
    a teach drawn by the tiny one: it matches and tracks, records its renderer, and the match
    precision is measured in the frames it saw (``recorded_world``)."""
    from vortexnav.errors import ParameterError
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.studies.precision import match_precision
    from vortexnav.vision.tracking import TrackSpec
    from vortexnav.world.files import recorded_world

    world = small_teach.parent / "small.toml"
    scn = tmp_path / "scn.toml"
    scn.write_text(f'name = "s"\ndescription = "no obstacle"\nworld = "{world.as_posix()}"\n')
    opts = ReplayOptions(max_time_s=4.0, renderer="numpy")
    replay(orb_db.path, scn, tmp_path / "r.mcap", options=opts, progress=False)
    rec = Recording.open(tmp_path / "r.mcap")
    meta = rec.metadata["vortexnav"]
    assert meta["renderer"] == "numpy" and recorded_world(meta, "w").camera.renderer == "numpy"
    df = rec.control_frame()
    assert df["tracked"].mean() >= 0.5 and df["n_inliers"].median() >= 10
    prec = match_precision(tmp_path / "r.mcap", orb_db.path, every=2, tracking=TrackSpec())
    assert prec.e_mismatch == 0 and prec.within(2.0) >= 0.95, prec.to_dict()
    with pytest.raises(ParameterError, match="renderer must be one of"):
        ReplayOptions(renderer="opengl")


def test_boxes_out_of_view_are_skipped_without_changing_a_pixel(monkeypatch):
    """Seeded random boxes around a camera (ahead, beside, behind, straddling the near plane,
    around the optical centre): the frame with the view-frustum cull is the frame of every box
    drawn, and the cull does drop boxes."""
    rng = np.random.default_rng(5)
    raster = Raster(CAM, (0.3, 0.5, 1.0))
    dropped = 0
    for _ in range(60):
        n = int(rng.integers(1, 6))
        yaws = rng.uniform(-np.pi, np.pi, n)
        rot = np.array(
            [[[np.cos(a), np.sin(a), 0], [-np.sin(a), np.cos(a), 0], [0, 0, 1]] for a in yaws]
        )
        boxes = Boxes(
            centres=rng.uniform([-4, -4, -1], [8, 4, 1], (n, 3)),
            half=rng.uniform(0.05, 1.5, (n, 3)),
            world_to_box=rot,
            colours=rng.uniform(0, 1, (n, 3)),
            ids=np.arange(10, 10 + n),
        )
        centres = rng.uniform([1, -3, -1], [9, 3, 1], (4, 3))
        args = (np.zeros(3), LOOK_X, centres, 0.3, (0.2, 0.6, 0.2), [1, 2, 3, 4], boxes)
        culled = raster.draw(*args)
        with monkeypatch.context() as m:
            m.setattr(Raster, "_boxes_in_view", lambda self, c, axes, half: np.ones(len(c), bool))
            every = raster.draw(*args)
        for a, b in zip(culled, every, strict=True):
            assert np.array_equal(a, b)
        basis = LOOK_X[:, [1, 2, 0]] * np.array([-1.0, -1.0, 1.0])
        dropped += int(
            (~raster._boxes_in_view(boxes.centres @ basis, rot @ basis, boxes.half)).sum()
        )
    assert dropped > 20


def test_a_spheres_rows_are_cut_to_its_disc_without_changing_a_pixel(monkeypatch):
    """Seeded random spheres (far and small, near and large, half out of the image, around
    the near plane, around the camera): the frame from the candidates cut to each row's disc
    is the frame from the spheres' whole pixel boxes, and the cut drops candidates."""
    rng = np.random.default_rng(9)
    raster = Raster(CAM, (0.3, 0.5, 1.0))
    counts = {"box": 0, "disc": 0}

    def whole_boxes(self, c, r, u0, u1, v0, v1, ahead):
        got = self._candidates(u0, u1, v0, v1)
        counts["box"] += len(got[0])
        return got

    disc = Raster._disc_candidates

    def counted(self, *args):
        got = disc(self, *args)
        counts["disc"] += len(got[0])
        return got

    for trial in range(60):
        n = int(rng.integers(1, 40))
        centres = np.column_stack(
            [
                rng.uniform(-1.0, 40.0, n),  # ahead (world +x), some behind or around the camera
                rng.uniform(-12.0, 12.0, n),
                rng.uniform(-4.0, 4.0, n),
            ]
        )
        radius = float(rng.choice([0.05, 0.35, 1.5]))
        if trial % 10 == 0:  # one sphere about the camera or cut by the near plane
            centres[0] = (rng.uniform(-0.2, 0.3), 0.0, 0.0)
        for i in range(1, min(n, 6)):  # spheres that graze one row's rays, or just miss them
            Y = raster._yr[int(rng.integers(0, CAM.height))]
            depth, side = rng.uniform(3.0, 30.0), rng.uniform(-0.3, 0.3) * 30.0
            normal = np.array([0.0, 1.0, -Y]) / math.hypot(1.0, Y)  # optical frame
            gap = radius + float(rng.choice([-1e-9, -1e-13, 0.0, 1e-13, 1e-9])) * depth
            opt = np.array([side, Y * depth, depth]) + gap * normal * rng.choice([-1.0, 1.0])
            centres[i] = (opt[2], -opt[0], -opt[1])  # world: forward, left, up
        args = (np.zeros(3), LOOK_X, centres, radius, (0.2, 0.6, 0.2), np.arange(1, n + 1))
        before = dict(counts)
        with monkeypatch.context() as m:
            m.setattr(Raster, "_disc_candidates", counted)
            cut = raster.draw(*args)
        with monkeypatch.context() as m:
            m.setattr(Raster, "_disc_candidates", whole_boxes)
            boxed = raster.draw(*args)
        for a, b in zip(cut, boxed, strict=True):
            assert np.array_equal(a, b), trial
        if trial % 10 == 0:  # a sphere about the camera keeps every pixel: not counted
            counts.update(before)
    assert counts["disc"] < 0.9 * counts["box"], counts


def test_frames_drawn_into_given_buffers_are_the_new_buffers_frames(monkeypatch):
    """``out``: the rgba and depth are drawn into the buffers given (whatever they held),
    bit for bit the frame of new buffers; the seg is new each time."""
    rng = np.random.default_rng(11)
    raster = Raster(CAM, (0.3, 0.5, 1.0))
    out = (
        rng.integers(0, 256, (CAM.height, CAM.width, 4), dtype=np.uint8),
        rng.uniform(0, 1, (CAM.height, CAM.width)).astype(np.float32),
    )
    segs = []
    for _ in range(8):
        centres = rng.uniform([2, -3, -1], [12, 3, 1], (6, 3))
        boxes = Boxes(
            centres=rng.uniform([2, -3, -1], [9, 3, 1], (2, 3)),
            half=rng.uniform(0.1, 1.0, (2, 3)),
            world_to_box=np.broadcast_to(np.eye(3), (2, 3, 3)),
            colours=rng.uniform(0, 1, (2, 3)),
            ids=np.array([20, 21]),
        )
        args = (np.zeros(3), LOOK_X, centres, 0.4, (0.2, 0.6, 0.2), np.arange(1, 7), boxes)
        fresh = raster.draw(*args)
        drawn = raster.draw(*args, out=out)
        assert drawn[0] is out[0] and drawn[2] is out[1]
        for a, b in zip(fresh, drawn, strict=True):
            assert np.array_equal(a, b)
        segs.append(drawn[1])
    assert len({id(s) for s in segs}) == len(segs)


def test_a_simulator_drawing_in_numpy_keeps_its_buffers_and_returns_new_frames(
    small_teach, tmp_path
):
    """The simulator draws each frame into the same rgba and depth buffers (no page faults
    for new ones), and what it returns does not change with the next frame."""
    from vortexnav.sim import Simulator

    _, world = _small_world(small_teach, tmp_path, "numpy")
    with Simulator(world) as sim:
        buffers = sim._raster_buffers
        frames = []
        for s in (0.0, 3.0, 6.0):
            sim.reset(*world.path.pose_at(s), 0.0)
            rgb, seg = sim.capture()
            frames.append((rgb, seg, rgb.copy(), seg.copy(), sim.depth_image()))
            rgba, _, depth = sim._raster_frame(*_pose_rot(sim))
            assert rgba is buffers[0] and depth is buffers[1]
        for rgb, seg, rgb0, seg0, depth in frames:
            assert np.array_equal(rgb, rgb0) and np.array_equal(seg, seg0)
            assert not np.shares_memory(rgb, buffers[0]) and not np.shares_memory(depth, buffers[1])
        assert not np.array_equal(frames[0][0], frames[2][0])


def _pose_rot(sim):
    import pybullet as p

    pos, quat = sim._camera_link()
    return pos, np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)


@pytest.mark.parametrize("taught_with", [None, "tiny"])
def test_the_textured_study_reuses_a_teach_only_when_drawn_by_the_same_renderer(
    taught_with, monkeypatch, tmp_path
):
    """``--reuse`` keeps the teach recording and its databases when they were drawn by the
    renderer asked for; drawn by another, both are made again."""
    from mcap.writer import Writer

    import vortexnav.database.store as store
    import vortexnav.pipeline.build_db as build_db
    import vortexnav.pipeline.teach as teach_mod
    from vortexnav.studies import textured

    teach_file = tmp_path / "teach.mcap"
    with open(teach_file, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata(
            "vortexnav", {"stage": "teach", **({"renderer": taught_with} if taught_with else {})}
        )
        w.finish()
    for fe in textured.FRONTENDS:
        (tmp_path / f"db-{fe}").mkdir()
        (tmp_path / f"db-{fe}" / "database.json").write_text("{}")
    calls = []
    monkeypatch.setattr(teach_mod, "teach", lambda *a, **k: calls.append(("teach", k["renderer"])))
    monkeypatch.setattr(build_db, "build_database", lambda *a, **k: calls.append(("build",)))
    monkeypatch.setattr(store, "load_database", lambda path: calls.append(("load",)))
    textured._teach_and_build("w.toml", tmp_path, teach_file, True, "tiny")
    if taught_with == "tiny":
        assert calls == [("load",)] * len(textured.FRONTENDS)
    else:
        assert calls == [("teach", "tiny")] + [("build",)] * len(textured.FRONTENDS)
