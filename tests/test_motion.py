"""Moving obstacles: the motion as a function of time (vortexnav.world.motion), its strict
reading from scenario files, and the simulator moving the bodies with the simulated time."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vortexnav.errors import ConfigError
from vortexnav.sim import Simulator
from vortexnav.world import Obstacle, load_scenario, load_world, parse_scenario
from vortexnav.world.motion import Motion, motion_state, motion_track

# ------------------------------------------------------------------ the motion, in closed form


def test_constant_velocity_is_a_straight_line_from_the_start():
    m = Motion(velocity=(1.0, -0.5))
    t = np.array([0.0, 1.0, 2.0, 4.0])
    pos, vel = motion_track(m, (2.0, 3.0), t, start_s=1.0)
    # before the start it stands at its centre, still; from the start on it moves at v
    np.testing.assert_allclose(pos, [[2.0, 3.0], [2.0, 3.0], [3.0, 2.5], [5.0, 1.5]])
    np.testing.assert_allclose(vel, [[0, 0], [1.0, -0.5], [1.0, -0.5], [1.0, -0.5]])


def test_not_started_stands_still():
    m = Motion(velocity=(1.0, 0.0), trigger_distance_m=3.0)
    pos, vel = motion_track(m, (1.0, 1.0), np.linspace(0, 10, 5), start_s=None)
    assert np.all(pos == [1.0, 1.0]) and np.all(vel == 0)


def test_waypoint_legs_with_their_speeds_then_stop():
    # leg 0: (0,0) -> (2,0) at 1 m/s (2 s); leg 1: (2,0) -> (2,3) at 3 m/s (1 s)
    m = Motion(waypoints=((2.0, 0.0), (2.0, 3.0)), speeds=(1.0, 3.0))
    pos, vel = motion_track(m, (0.0, 0.0), np.array([0.5, 2.0, 2.5, 3.0, 9.0]))
    np.testing.assert_allclose(pos, [[0.5, 0], [2, 0], [2, 1.5], [2, 3], [2, 3]])
    np.testing.assert_allclose(vel, [[1, 0], [0, 3], [0, 3], [0, 0], [0, 0]])


def test_loop_goes_back_to_the_centre_and_repeats():
    m = Motion(waypoints=((4.0, 0.0),), speeds=(2.0, 1.0), end="loop")  # 2 s out, 4 s back
    period = 6.0
    t = np.array([1.0, 3.0, 1.0 + 5 * period, 3.0 + 7 * period])
    pos, vel = motion_track(m, (0.0, 0.0), t)
    np.testing.assert_allclose(pos, [[2, 0], [3, 0], [2, 0], [3, 0]], atol=1e-9)
    np.testing.assert_allclose(vel, [[2, 0], [-1, 0], [2, 0], [-1, 0]])


def test_one_time_and_many_times_agree_bit_for_bit():
    m = Motion(waypoints=((3.0, 1.0), (0.5, 4.0), (-2.0, -1.0)), speeds=(1.3, 0.7, 2.1))
    t = np.linspace(-1.0, 15.0, 97)
    pos, vel = motion_track(m, (0.2, -0.3), t, start_s=0.4)
    for k in (0, 13, 50, 96):
        p, v = motion_state(m, (0.2, -0.3), float(t[k]), 0.4)
        assert p == tuple(pos[k]) and v == tuple(vel[k])


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("end", ["stop", "loop"])
def test_waypoint_invariants_over_seeded_samples(seed, end):
    """Continuous in time, speed equal to the leg's, never beyond the stated speeds, the path
    through the waypoints in order, and the motion's arc length equal to speed x time."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    wps = tuple(map(tuple, rng.uniform(-10, 10, (n, 2))))
    center = tuple(rng.uniform(-10, 10, 2))
    m = Motion(waypoints=wps, speeds=tuple(rng.uniform(0.3, 2.0, n + (end == "loop"))), end=end)
    start = float(rng.uniform(0, 3))
    t = np.linspace(0.0, 60.0, 6001)
    pos, vel = motion_track(m, center, t, start_s=start)
    dt = t[1] - t[0]
    step = np.hypot(*np.diff(pos, axis=0).T)
    speed = np.hypot(*vel.T)
    vmax = max(m.speeds)
    assert np.all(step <= vmax * dt + 1e-9)  # continuous, never faster than the fastest leg
    assert np.all(speed <= vmax + 1e-9)
    moving = speed > 0
    assert np.all(np.isin(np.round(speed[moving], 9), np.round(m.speeds, 9)))
    assert np.all(pos[t < start] == center)
    pts = np.array([center, *wps, *([center] if end == "loop" else [])])
    total = float(np.sum(np.hypot(*np.diff(pts, axis=0).T) / np.array(m.speeds)))
    if end == "stop" and start + total < t[-1]:
        after = t > start + total + 1e-9
        assert np.all(pos[after] == wps[-1])  # then it stands on the last one
        assert np.all(vel[after] == 0)
    if end == "loop":  # one period later, the same place
        on = t >= start
        later = motion_track(m, center, t[on] + total, start)[0]
        np.testing.assert_allclose(later, pos[on], atol=1e-6)
    # arc length walked up to each time = integral of the speed
    walked = np.concatenate([[0.0], np.cumsum(step)])
    integral = np.concatenate([[0.0], np.cumsum(speed[:-1] * dt)])
    # (a step across a waypoint cuts its corner: at most 2 vmax dt shorter, once per turn)
    turns = int(np.count_nonzero(np.any(np.diff(vel, axis=0) != 0, axis=1)))
    assert np.max(np.abs(walked - integral)) < 2 * vmax * dt * (turns + 1) + 1e-6


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, "velocity or at least one waypoint"),
        ({"velocity": (1.0, math.nan)}, "finite"),
        ({"velocity": (1.0, 0.0), "waypoints": ((1.0, 1.0),)}, "either"),
        ({"waypoints": ((1.0, 1.0),), "speeds": (-1.0,)}, "> 0"),
        ({"waypoints": ((1.0, 1.0),), "speeds": (1.0, 2.0)}, "1 speed"),
        ({"waypoints": ((1.0, 1.0),), "speeds": (1.0,), "end": "bounce"}, "end"),
        ({"velocity": (1.0, 0.0), "trigger_distance_m": 0.0}, "trigger_distance_m"),
    ],
)
def test_motion_rejects_bad_values(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        Motion(**kwargs)


# ------------------------------------------------------------------ scenario files

ROOT = Path(__file__).resolve().parent.parent
MOVING = ROOT / "datasets" / "scenarios" / "moving"
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
SHIPPED = ("crossing", "head-on", "overtake", "crossing-box")


def _scenario(obstacle: str) -> str:
    return f'world = "{WORLD.as_posix()}"\n[[obstacles]]\n{obstacle}\n'


def test_motion_fields_load():
    text = _scenario(
        'name = "p"\ncenter = [1.0, 2.0]\nsize = [0.5, 0.5, 1.7]\n'
        'waypoints = [[3.0, 2.0], [3.0, 5.0]]\nspeed_mps = [1.0, 0.5]\nend = "loop"\n'
        "trigger_distance_m = 4.0"
    )
    with pytest.raises(ConfigError, match=r"obstacles\[0\].speed_mps: expected 3 speeds"):
        parse_scenario(text, ROOT / "s.toml")
    ob = parse_scenario(text.replace("[1.0, 0.5]", "[1.0, 0.5, 2.0]"), ROOT / "s.toml").obstacles[0]
    assert ob.moving and ob.motion == Motion(
        waypoints=((3.0, 2.0), (3.0, 5.0)), speeds=(1.0, 0.5, 2.0), end="loop",
        trigger_distance_m=4.0,
    )  # fmt: skip
    v = parse_scenario(
        _scenario('name = "v"\ncenter = [0.0, 0.0]\nsize = [1, 1, 1]\nvelocity_mps = [0.5, -1]'),
        ROOT / "s.toml",
    ).obstacles[0]
    assert v.motion == Motion(velocity=(0.5, -1.0)) and not v.motion.triggered


def test_static_obstacles_are_unchanged():
    """A static obstacle has no motion and compares equal to the one built as before."""
    scn = load_scenario(ROOT / "datasets" / "scenarios" / "A.toml")
    for ob in scn.obstacles:
        assert ob.motion is None and not ob.moving
        assert ob == Obstacle(ob.name, ob.center, ob.size, ob.yaw, ob.color)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_moving_scenarios_load(name):
    scn = load_scenario(MOVING / f"{name}.toml")
    assert scn.world.name == "paper"
    assert any(ob.moving and ob.motion.triggered for ob in scn.obstacles)
    text = (MOVING / f"{name}.toml").read_text()
    assert text.startswith("# Moving obstacles")


# ------------------------------------------------------------------ the simulator


def _crossing_sim():
    """The paper world with a box crossing the robot's way at 1 m/s from t = 0 (no camera)."""
    world = load_world(WORLD)
    ob = Obstacle("walker", (3.0, -3.0), (0.5, 0.5, 1.7), 0.3, None, Motion(velocity=(0.0, 1.0)))
    still = Obstacle("still", (6.0, 2.0), (1.0, 1.0, 1.0))
    return Simulator(world, (ob, still), camera=False)


def test_simulator_moves_the_body_and_senses_it_there():
    from test_scan import scan_every_ray

    from vortexnav.sim import simulator as simmod

    with _crossing_sim() as sim:
        sim.reset(2.5, 0.0, 0.0, 0.0)  # the body spans x = 2.2 .. 3.2, the box 2.67 .. 3.33
        hits, culled, contacts = 0, 0, 0
        for k in range(240):
            t = k / 30.0
            sim.advance(t)
            (x, y, vx, vy, start), still = sim.obstacle_states()
            assert (x, y) == (3.0, -3.0 + t) and (vx, vy) == (0.0, 1.0) and start == 0.0
            assert still[:4] == (6.0, 2.0, 0.0, 0.0)
            pos, _ = simmod.p.getBasePositionAndOrientation(
                sim.obstacle_ids[0], physicsClientId=sim._cid
            )
            np.testing.assert_allclose(pos, [x, y, 0.85], atol=1e-12)
            got = sim.scan()
            ranges, pts = scan_every_ray(sim)  # the culled scan is every ray's, bit for bit
            assert got.ranges.tobytes() == ranges.tobytes()
            assert got.points_robot.tobytes() == pts.tobytes()
            hits += bool(len(pts))
            cast = sim._rays_to_cast(3.0, 0.0, sim.world.scanner.range_m)  # the scanner's origin
            culled += cast is not None and 0 < len(cast) < len(ranges)
            c = sim.contact()
            # the body (0.6 m wide) meets the 0.5 m box (turned 0.3 rad: 0.33 m each side of
            # its centre) when |y| < 0.63
            contacts += c.collision
            if abs(y) > 1.0:
                assert not c.collision
            if abs(y) < 0.3:
                assert c.collision
        assert hits > 30 and culled > 30 and contacts > 10


def test_trigger_starts_when_the_robot_comes_near():
    world = load_world(WORLD)
    m = Motion(velocity=(1.0, 0.0), trigger_distance_m=2.0)
    walker = Obstacle("w", (5.0, 0.0), (0.5, 0.5, 1.0), motion=m)
    with Simulator(world, (walker,), camera=False) as sim:
        sim.reset(0.0, 0.0, 0.0)
        for k in range(10):
            sim.reset(k * 0.5, 0.0, 0.0)
            sim.advance(k * 0.25)
        # R at 3.0 m (k = 6, t = 1.5 s) is the first within 2 m of the centre
        x, _, vx, _, start = sim.obstacle_states()[0]
        assert start == 1.5 and vx == 1.0 and x == 5.0 + (2.25 - 1.5)


def test_moving_simulation_is_deterministic():
    def run():
        out = []
        with _crossing_sim() as sim:
            sim.reset(2.0, 0.0, 0.0, 0.0)
            for k in range(120):
                sim.advance(k / 30.0)
                sim.step(1.0, 0.1, 0.0, 1 / 30.0)
                out.append((sim.scan().ranges.tobytes(), sim.contact(), sim.obstacle_states()))
        return out

    assert run() == run()
