"""The shipped moving-obstacle scenarios, closed loop (analytic vision mode): without avoidance
the robot really meets the moving obstacle (a contact while its body is at the obstacle, read
from the recording's ``/obstacles``), the recording carries the obstacles' poses and velocities
at every step, evaluation attributes the scans to the moving obstacle, and a run is bit-identical
run to run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vortexnav.evaluate.recordings import behaviour_of, load_run, obstacle_tracks
from vortexnav.io.reader import Recording
from vortexnav.pipeline.replay import ReplayOptions, replay
from vortexnav.world import load_scenario

MOVING = Path(__file__).resolve().parent.parent / "datasets" / "scenarios" / "moving"
# scenario -> (the moving obstacle, simulated seconds enough to meet it)
MEETINGS = {
    "crossing": ("pedestrian", 9.0),
    "head-on": ("walker", 12.0),
    "overtake": ("cart", 10.0),
    "crossing-box": ("pedestrian", 9.0),
}


def _replay(database, name: str, out: Path, max_time_s: float, avoidance: bool = False):
    options = ReplayOptions(
        avoidance=avoidance, vision="analytic", max_time_s=max_time_s, log="light"
    )
    return replay(database, load_scenario(MOVING / f"{name}.toml"), out, options=options)


def _contact_reach(scn, name: str) -> float:
    """The farthest R can be from the obstacle's centre while the two touch [m]: the body's
    reach from R plus the box's half diagonal (and a centimetre)."""
    r = scn.world.robot
    body = math.hypot(r.body_offset[0], r.body_offset[1]) + 0.5 * math.hypot(*r.body_size[:2])
    (ob,) = [o for o in scn.obstacles if o.name == name]
    return body + 0.5 * math.hypot(*ob.size[:2]) + 0.01


@pytest.mark.parametrize("name", list(MEETINGS))
def test_without_avoidance_the_moving_obstacle_is_hit(database, tmp_path, name):
    moving, seconds = MEETINGS[name]
    out = tmp_path / f"{name}.mcap"
    res = _replay(database, name, out, seconds)
    assert res.collisions > 0
    scn = load_scenario(MOVING / f"{name}.toml")
    control = Recording.open(out).control_frame()
    t, xy, vel = obstacle_tracks(out)[moving]
    # /obstacles at every step, at the step's time, with the velocity
    assert np.array_equal(t, control["t_ns"].to_numpy(np.int64))
    speed = np.hypot(*vel.T)
    (ob,) = [o for o in scn.obstacles if o.name == moving]
    assert speed.max() == pytest.approx(max(ob.motion.speeds), rel=1e-9)
    assert speed[0] == 0.0  # it waits for the robot
    # a contact while the robot's body is at the moving obstacle (not only at a static box)
    hit = control["collision"].to_numpy(bool)
    d = np.hypot(control["x"].to_numpy() - xy[:, 0], control["y"].to_numpy() - xy[:, 1])
    assert np.any(hit & (d <= _contact_reach(scn, moving)))
    assert np.any(hit & (d <= _contact_reach(scn, moving)) & (speed > 0))  # while it moved
    # evaluation casts the scans where the obstacle was: it is detected
    run = load_run(out, database)
    assert moving in behaviour_of(run).detected


def test_moving_replay_is_bit_identical(database, tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    for out in (a, b):
        _replay(database, "crossing", out, 6.0)
    ca, cb = (Recording.open(p).control_frame() for p in (a, b))
    assert ca.equals(cb)
    ta, tb = obstacle_tracks(a), obstacle_tracks(b)
    assert all(np.array_equal(u, v) for k in ta for u, v in zip(ta[k], tb[k], strict=True))


def test_the_replay_top_view_draws_the_track_and_the_closest_approach(database, tmp_path):
    from vortexnav.evaluate.recordings import obstacles_drawn

    out = tmp_path / "crossing.mcap"
    _replay(database, "crossing", out, 9.0)
    run = load_run(out, database)
    (ped,) = obstacles_drawn(run)
    _, xy, _ = obstacle_tracks(out)["pedestrian"]
    np.testing.assert_array_equal(ped["track"], xy)
    d = np.hypot(xy[:, 0] - run.control["x"].to_numpy(), xy[:, 1] - run.control["y"].to_numpy())
    assert ped["at"] == int(np.argmin(d)) and d[ped["at"]] < 1.0
