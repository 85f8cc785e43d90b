"""The pybullet simulator: camera, scanner, contacts, kinematics, determinism, show-world."""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vortexnav.core.grid import GridSpec, occupancy
from vortexnav.errors import ConfigError, ParameterError
from vortexnav.sim.simulator import CLEARANCE_CAP_M, Simulator, SimulatorError
from vortexnav.world import Obstacle, World, load_scenario, load_world
from vortexnav.world.path import ClosedPath

ROOT = Path(__file__).resolve().parent.parent
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
SCEN = ROOT / "datasets" / "scenarios"
ON_PATH = ("purple", "gray", "cyan")


@pytest.fixture(scope="module")
def world() -> World:
    return load_world(WORLD)


@pytest.fixture(scope="module")
def scenarios():
    return {k: load_scenario(SCEN / f"{k}.toml") for k in "ABCD"}


@pytest.fixture(scope="module")
def teach_sim(world):
    with Simulator(world) as sim:
        yield sim


def straight_world(features=((30.0, 0.0, 0.8),), radius=0.35) -> World:
    """A big square loop whose first side runs along +x from the origin."""
    path = ClosedPath.from_control_points([[0, 0], [40, 0], [40, 40], [0, 40]])
    return World(path=path, features=np.array(features, dtype=float), feature_radius=radius)


def project(world: World, state, pts: np.ndarray) -> np.ndarray:
    """Analytic pinhole projection of world points for a robot state (the test's own model)."""
    r, cam = world.robot, world.camera
    cx = state.x + r.delta * math.cos(state.theta)
    cy = state.y + r.delta * math.sin(state.theta)
    a = state.theta + state.phi
    d = pts - [cx, cy, r.camera_height]
    fwd = d[:, 0] * math.cos(a) + d[:, 1] * math.sin(a)
    left = -d[:, 0] * math.sin(a) + d[:, 1] * math.cos(a)
    up = d[:, 2]
    return np.column_stack((cam.cx - cam.fx * left / fwd, cam.cy - cam.fy * up / fwd))


# -- camera ----------------------------------------------------------------------------------


def test_render_shape_and_features_match_the_pinhole_model(teach_sim, world):
    teach_sim.reset_on_path(10.0, phi=0.3)
    frame = teach_sim.render()
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    obs = frame.features
    assert len(obs) >= 15 and np.all(np.diff(obs.ids) > 0)
    assert np.all(obs.n_pixels >= world.camera.min_pixels)
    assert np.allclose(obs.XY, world.camera.to_normalized(obs.uv))
    # unoccluded, well-resolved spheres whose disc lies inside the image sit where the pinhole
    # model puts their centres (a disc cut by the image border has a shifted centroid)
    pred = project(world, frame.state, world.features[obs.ids])
    radius_px = np.sqrt(obs.n_pixels / np.pi)
    margin = 2 * radius_px + 1
    inside = (
        (pred[:, 0] > margin)
        & (pred[:, 0] < world.camera.width - 1 - margin)
        & (pred[:, 1] > margin)
        & (pred[:, 1] < world.camera.height - 1 - margin)
    )
    big = (obs.n_pixels >= 20) & inside
    assert big.sum() >= 3
    assert np.abs(pred[big] - obs.uv[big]).max() < 1.5


def test_image_axes_convention():
    # spheres 10 m ahead: one to the right and above, one to the left and below
    w = straight_world([(10.0, -3.0, 2.0), (10.0, 3.0, 0.2)], radius=0.3)
    with Simulator(w) as sim:
        sim.reset(0.0, 0.0, 0.0)
        obs = sim.render().features
        assert list(obs.ids) == [0, 1]
        right_up, left_down = obs.XY
        assert right_up[0] > 0 and right_up[1] < 0  # X right, Y down
        assert left_down[0] < 0 and left_down[1] > 0
        pred = project(w, sim.state, w.features)
        assert np.abs(pred - obs.uv).max() < 1.0
        # panning left (CCW) moves the image points to the right
        sim.reset(0.0, 0.0, 0.0, phi=0.2)
        assert np.all(sim.render().features.XY[:, 0] > obs.XY[:, 0])


def test_sphere_visible_at_25m():
    w = straight_world([(0.7 + 25.0, 0.0, 0.8), (0.7 + 25.0, 8.0, 0.6)])
    with Simulator(w) as sim:
        sim.reset(0.0, 0.0, 0.0)
        obs = sim.render().features
        assert list(obs.ids) == [0, 1] and obs.n_pixels.min() >= 2


def test_occlusion_by_an_obstacle_is_real():
    w = straight_world([(12.0, 0.0, 0.8), (12.0, 6.0, 0.8)])
    wall = Obstacle("wall", (5.0, 0.0), (0.4, 1.6, 1.0))
    with Simulator(w) as free, Simulator(w, [wall]) as blocked:
        free.reset(0.0, 0.0, 0.0)
        blocked.reset(0.0, 0.0, 0.0)
        assert list(free.render().features.ids) == [0, 1]
        assert list(blocked.render().features.ids) == [1]  # hidden behind the box
        # the scanner sees the box; it does not see feature spheres
        scan = free.scan()
        assert np.all(np.isinf(scan.ranges))


def test_features_visible_all_along_the_loop(teach_sim, world):
    counts = []
    for s in np.arange(0.0, world.path.length, 2.0):
        teach_sim.reset_on_path(s)
        counts.append(len(teach_sim.render().features))
    assert min(counts) >= 15, counts


def test_camera_pose_and_transforms(teach_sim, world):
    st = teach_sim.reset(1.0, 2.0, 0.4, phi=-0.5)
    pos, q = teach_sim.camera_pose_world()
    r = world.robot
    assert np.allclose(
        pos, [1 + r.delta * math.cos(0.4), 2 + r.delta * math.sin(0.4), r.camera_height], atol=1e-6
    )
    # optical z axis = viewing direction theta + phi in the ground plane
    x, y, z, w = q
    z_axis = [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]
    assert np.allclose(
        z_axis, [math.cos(st.theta + st.phi), math.sin(st.theta + st.phi), 0], atol=1e-6
    )
    # the TF chain world -> base_link -> camera_pan -> camera gives the same pose
    tfs = {(p, c): (t, qq) for p, c, t, qq in teach_sim.transforms()}
    assert set(tfs) == {
        ("world", "base_link"),
        ("base_link", "camera_pan"),
        ("camera_pan", "camera"),
        ("base_link", "scanner"),
    }
    T = np.eye(4)
    for key in [("world", "base_link"), ("base_link", "camera_pan"), ("camera_pan", "camera")]:
        t, qq = tfs[key]
        T = T @ _homog(t, qq)
    assert np.allclose(T[:3, 3], pos, atol=1e-6)
    assert np.allclose(T[:3, :3], _homog(np.zeros(3), q)[:3, :3], atol=1e-6)


def _homog(t, q):
    x, y, z, w = q
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


# -- scanner ---------------------------------------------------------------------------------


def test_box_at_known_distance_ahead():
    w = straight_world([])
    # front face of the box 2.05 m ahead of the scanner origin, 2.55 m ahead of R (mid-cell)
    box = Obstacle("box", (0.5 + 2.05 + 0.25, 0.0), (0.5, 1.0, 1.0))
    with Simulator(w, [box]) as sim:
        sim.reset(0.0, 0.0, 0.0)
        scan = sim.scan()
        assert scan.angles.shape == scan.ranges.shape == (181,)
        i0 = int(np.argmin(np.abs(scan.angles)))
        assert scan.ranges[i0] == pytest.approx(2.05, abs=1e-3)
        hit = np.isfinite(scan.ranges)
        # the box is 1 m wide: only rays within atan(0.5/2) of forward hit it
        assert np.all(np.abs(scan.angles[hit]) <= math.atan2(0.5, 2.05) + 1e-3)
        pts = scan.points_robot
        assert len(pts) == hit.sum()
        assert np.allclose(pts[:, 1], 2.55, atol=1e-3)  # z' forward from R
        assert pts[:, 0].min() == pytest.approx(-0.5, abs=0.05)
        assert pts[:, 0].max() == pytest.approx(0.5, abs=0.05)
        grid = GridSpec()
        occ = occupancy(grid, pts)
        rows, _ = np.nonzero(occ)
        assert set(rows) == {25}  # the 2.5-2.6 m row (cells of 0.1 m)
        # the box to the left of the robot shows at negative x' (x' points right)
        sim.reset(3.6, -1.5, math.pi / 2)
        pts = sim.scan().points_robot
        assert len(pts) and np.all(pts[:, 0] < 0)


def test_scan_and_frame_in_every_scenario(scenarios):
    for name, sc in scenarios.items():
        with Simulator(sc.world, sc.obstacles) as sim, Simulator(sc.world) as free:
            for ob in sc.obstacles:
                if ob.name not in ON_PATH:
                    continue
                s_ob, _ = sc.world.path.project(ob.center)
                sim.reset_on_path(s_ob - 2.5)
                scan = sim.scan()
                hit = np.isfinite(scan.ranges)
                assert hit.sum() >= 5, (name, ob.name)
                # every hit lies on the surface of this obstacle's box
                st = sim.state
                c, s = math.cos(st.theta), math.sin(st.theta)
                xr, zf = scan.points_robot[:, 0], scan.points_robot[:, 1]
                wx = st.x + zf * c + xr * s
                wy = st.y + zf * s - xr * c
                cy, sy = math.cos(ob.yaw), math.sin(ob.yaw)
                lx = (wx - ob.center[0]) * cy + (wy - ob.center[1]) * sy
                ly = -(wx - ob.center[0]) * sy + (wy - ob.center[1]) * cy
                hx, hy = ob.size[0] / 2, ob.size[1] / 2
                on_face = np.minimum(np.abs(np.abs(lx) - hx), np.abs(np.abs(ly) - hy))
                assert np.all(on_face < 1e-3), (name, ob.name)
                assert np.all((np.abs(lx) <= hx + 1e-3) & (np.abs(ly) <= hy + 1e-3))
                # the obstacle hides features the free world shows; never adds any
                sim.reset_on_path(s_ob - 4.0)
                free.reset_on_path(s_ob - 4.0)
                seen = set(sim.render().features.ids)
                seen_free = set(free.render().features.ids)
                assert seen < seen_free, (name, ob.name)


# -- contacts --------------------------------------------------------------------------------


def test_driving_into_an_obstacle_collides():
    w = straight_world([])
    box = Obstacle("box", (5.0, 0.0), (0.5, 1.0, 1.0))
    with Simulator(w, [box]) as sim:
        sim.reset(0.0, 0.0, 0.0)
        c0 = sim.contact()
        # body front at 0.7 m, box face at 4.75 m
        assert not c0.collision and c0.min_clearance == pytest.approx(4.05, abs=1e-3)
        first = None
        for k in range(200):
            sim.step(1.0, 0.0, 0.0, 1 / 30)
            c = sim.contact()
            if c.collision:
                first = k
                break
        assert first is not None
        assert sim.state.x + 0.7 == pytest.approx(4.75, abs=1 / 30 + 1e-6)
        assert c.min_clearance <= 0.0
    with Simulator(w) as sim:
        assert sim.contact() == (False, CLEARANCE_CAP_M)


def test_on_path_obstacles_really_block_the_path(scenarios):
    for name, sc in scenarios.items():
        path = sc.world.path
        for ob in sc.obstacles:
            with Simulator(sc.world, [ob]) as sim:
                s_ob, _ = path.project(ob.center)
                hits = []
                for s in np.arange(s_ob - 3.0, s_ob + 3.0, 0.05):
                    sim.reset_on_path(s)
                    hits.append(sim.contact().collision)
                if ob.name in ON_PATH:
                    assert any(hits), (name, ob.name)
                else:  # green: near the path, not on it
                    assert not any(hits), (name, ob.name)


# -- kinematics ------------------------------------------------------------------------------


def test_unicycle_integrates_exact_arcs(teach_sim):
    teach_sim.reset(0.0, 0.0, 0.0)
    applied = teach_sim.step(1.0, 1.0, 0.0, math.pi)
    st = teach_sim.state
    assert applied == (1.0, 1.0, 0.0, 0.0)
    assert (st.x, st.y) == pytest.approx((0.0, 2.0), abs=1e-12)
    assert abs(abs(st.theta) - math.pi) < 1e-12
    # many small steps on the same circle agree with one big step
    teach_sim.reset(0.0, 0.0, 0.0)
    for _ in range(30):
        teach_sim.step(2.0, -0.5, 0.0, 1 / 30)
    a = teach_sim.state
    teach_sim.reset(0.0, 0.0, 0.0)
    teach_sim.step(2.0, -0.5, 0.0, 1.0)
    assert np.allclose(a[:3], teach_sim.state[:3], atol=1e-12)
    teach_sim.reset(0.0, 0.0, 0.5)
    teach_sim.step(2.0, 0.0, 0.0, 0.5)
    assert teach_sim.state[:2] == pytest.approx((math.cos(0.5), math.sin(0.5)))
    with pytest.raises(ParameterError):
        teach_sim.step(float("nan"), 0.0, 0.0, 0.1)
    with pytest.raises(ParameterError):
        teach_sim.step(1.0, 0.0, 0.0, 0.0)


def test_pan_is_clipped(teach_sim):
    teach_sim.reset_on_path(0.0)
    dt = 1 / 30
    a = teach_sim.step(0.0, 0.0, 0.5, dt)
    assert a.phi_dot == 0.5 and a.phi == pytest.approx(0.5 * dt)
    applied = [teach_sim.step(0.0, 0.0, 10.0, dt) for _ in range(10)]
    assert teach_sim.state.phi == math.pi / 2 and applied[-1].phi == math.pi / 2
    assert applied[-1].phi_dot == 0.0
    assert 0 < applied[4].phi_dot < 10.0  # the step that hit the limit
    assert sum(s.phi_dot for s in applied) * dt == pytest.approx(math.pi / 2 - 0.5 * dt)
    teach_sim.step(0.0, 0.0, -100.0, 1.0)
    assert teach_sim.state.phi == -math.pi / 2
    # the camera link follows the pan joint: the optical axis looks along theta - pi/2
    _, (x, y, z, w) = teach_sim.camera_pose_world()
    th = teach_sim.state.theta - math.pi / 2
    z_axis = [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]
    assert np.allclose(z_axis, [math.cos(th), math.sin(th), 0.0], atol=1e-6)
    assert teach_sim.reset(0.0, 0.0, 0.0, phi=3.0).phi == math.pi / 2


# -- determinism, lifecycle, speed -----------------------------------------------------------

_RUN = """
import hashlib, sys, numpy as np
from vortexnav.world import load_scenario
from vortexnav.sim.simulator import Simulator
sc = load_scenario(sys.argv[1])
h = hashlib.sha256()
with Simulator(sc.world, sc.obstacles) as sim:
    sim.reset_on_path(3.0)
    for k in range(12):
        sim.step(2.0, 0.3 * np.sin(k), 0.4 * np.cos(k), 1 / 30)
        f = sim.render(); s = sim.scan()
        for a in (f.rgb, f.features.ids, f.features.uv, s.ranges, np.array(sim.state)):
            h.update(np.ascontiguousarray(a).tobytes())
print(h.hexdigest())
"""


def test_determinism_across_processes():
    scen = str(SCEN / "A.toml")
    ns: dict = {}
    exec_src = _RUN.replace("print(h.hexdigest())", "OUT = h.hexdigest()")
    old = sys.argv
    try:
        sys.argv = ["x", scen]
        exec(compile(exec_src, "run", "exec"), ns)
    finally:
        sys.argv = old
    here = ns["OUT"]
    out = subprocess.run(
        [sys.executable, "-c", _RUN, scen], capture_output=True, text=True, check=True, timeout=60
    )
    assert out.stdout.strip().splitlines()[-1] == here
    assert len(hashlib.sha256(b"").hexdigest()) == len(here)


def test_two_simulators_are_independent_and_close(world):
    a = Simulator(world)
    b = Simulator(world, [Obstacle("x", (1.0, 0.0), (1.0, 1.0, 1.0))])
    try:
        a.reset_on_path(5.0)
        b.reset_on_path(5.0)
        assert a.contact().min_clearance == CLEARANCE_CAP_M
        assert np.array_equal(a.render().rgb, Simulator.render(a).rgb)
    finally:
        a.close()
        b.close()
    with pytest.raises(SimulatorError):
        a.render()
    a.close()  # idempotent


# -- show-world ------------------------------------------------------------------------------


def test_show_world_writes_pictures(tmp_path):
    import cv2
    from click.testing import CliRunner

    from vortexnav.cli.world_cmd import show_world

    out, frame = tmp_path / "w.png", tmp_path / "sub" / "f.png"
    res = CliRunner().invoke(
        show_world,
        ["--scenario", str(SCEN / "D.toml"), "--out", str(out), "--frame", str(frame), "--at", "3"],
    )
    assert res.exit_code == 0, res.output
    img = cv2.imread(str(out))
    fr = cv2.imread(str(frame))
    assert img is not None and img.shape[0] > 300
    assert fr is not None and fr.shape == (240, 320, 3)
    # the purple box ahead appears purple-ish in the frame (BGR: blue and red over green)
    purple = (fr[:, :, 0] > fr[:, :, 1] + 30) & (fr[:, :, 2] > fr[:, :, 1] + 30)
    assert purple.sum() > 100
    res = CliRunner().invoke(show_world, ["--scenario", str(tmp_path / "no.toml")])
    assert isinstance(res.exception, ConfigError) and "no.toml" in str(res.exception)


def test_depth_image_of_a_box_ahead_and_of_the_ground():
    """depth_image: the optical-axis distance [m] to a box face 2 m ahead of the camera at the
    image centre, and the ground plane's h fy / (v - cy) on the bottom row beside the box."""
    w = straight_world([])
    cam = w.camera
    box = Obstacle("box", (0.7 + 2.0 + 0.25, 0.0), (0.5, 1.0, 1.0))  # face 2 m ahead of C
    with Simulator(w, [box]) as sim:
        sim.reset(0.0, 0.0, 0.0)
        depth = sim.depth_image()
        assert depth.shape == (cam.height, cam.width)
        assert depth[cam.height // 2, cam.width // 2] == pytest.approx(2.0, abs=0.02)
        v = cam.height - 1
        h = 0.8  # camera height of the shipped robot
        assert depth[v, 2] == pytest.approx(h * cam.fy / (v - cam.cy), rel=0.02)


def test_a_scene_view_shown_to_another_simulator_gives_the_same_image(world):
    """What a camera image depends on besides the world (the robot's state, the moving
    obstacles' places) is the scene view: a fresh simulator shown it renders the same frame
    and mask, a moving obstacle in view included."""
    from vortexnav.world.motion import Motion

    x, y, th = world.path.pose_at(0.0)
    ahead = (x + 5.0 * math.cos(th), y + 5.0 * math.sin(th))
    walker = Obstacle("walker", ahead, (0.5, 0.5, 1.7), motion=Motion(velocity=(0.0, 0.6)))
    still = Obstacle("box", (x - 3.0 * math.cos(th), y - 3.0 * math.sin(th)), (1.0, 1.0, 1.0))
    with Simulator(world, [still, walker]) as a, Simulator(world, [still, walker]) as b:
        for k in range(20):
            a.advance(k / 30)
            a.step(0.8, 0.2, 0.3, 1 / 30)
        a.advance(20 / 30)
        before_rgb, _ = b.capture()
        view = a.scene_view()
        assert len(view.moving_xy) == 1 and view.moving_xy[0] != ahead
        b.show(view)
        assert b.state == a.state
        (rgb_a, seg_a), (rgb_b, seg_b) = a.capture(), b.capture()
        assert np.array_equal(rgb_a, rgb_b) and np.array_equal(seg_a, seg_b)
        assert not np.array_equal(rgb_b, before_rgb)
        assert (seg_a == a.obstacle_ids[1]).sum() > 100  # the walker is in view
    with Simulator(world) as c, pytest.raises(ParameterError, match="moving obstacles"):
        c.show(view)
