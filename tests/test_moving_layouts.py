"""Random moving-obstacle scenarios (vortexnav.world.moving_layouts, ``kind = "moving"``):
every draw is a valid scenario file, threatens a robot driving the path (its trigger fires
where planned, a crossing pedestrian reaches the path when R does, to the timing band), the
stream splits into jobs, the sweep keys are checked, and one draw collides without avoidance."""

from __future__ import annotations

import math
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from vortexnav.errors import ConfigError
from vortexnav.sweep.plan import _random_scenarios
from vortexnav.sweep.spec import load_sweep
from vortexnav.world import load_world, parse_scenario
from vortexnav.world.layouts import RandomObstacles
from vortexnav.world.motion import motion_state
from vortexnav.world.moving_layouts import (
    MOVING_KINDS,
    moving_layouts,
    moving_scenario_text,
    scenario_kind,
)

ROOT = Path(__file__).resolve().parent.parent
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
V = 2.0  # R's progress along the path the draws are timed for [m/s]


@pytest.fixture(scope="module")
def world():
    return load_world(WORLD)


@pytest.fixture(scope="module")
def draws(world):
    ro = RandomObstacles(count=60, kind="moving", seed=11)
    return list(moving_layouts(world.path, ro, V))


def _start_time(world, ob) -> float:
    """When the obstacle starts: the first time R, driving the path from s = 0 at V, is within
    its trigger distance [s] (path samples)."""
    pts = np.asarray(world.path.points)
    near = np.flatnonzero(np.hypot(*(pts - np.asarray(ob.center)).T) <= ob.trigger_distance_m)
    return float(near[0]) * world.path.length / len(pts) / V


def test_every_draw_is_a_valid_scenario(world, draws, tmp_path):
    assert set(Counter(k for k, _ in draws)) == set(MOVING_KINDS)
    for i, (kind, obstacles) in enumerate(draws):
        text = moving_scenario_text(f"m-{i}", WORLD.as_posix(), kind, obstacles)
        scn = parse_scenario(text, tmp_path / "s.toml", world)
        assert scenario_kind(tomllib.loads(text)["description"]) == kind
        moving = [o for o in scn.obstacles if o.moving]
        assert len(moving) == 1 and len(scn.obstacles) == (2 if kind == "crossing-box" else 1)
        assert moving[0].motion.triggered


def test_triggers_fire_on_the_way_and_crossings_meet_r(world, draws):
    ro = RandomObstacles()
    for kind, obstacles in draws:
        ob = [o for o in obstacles if o.waypoints][-1]
        t0 = _start_time(world, ob)
        assert t0 * V >= 1.0 - 0.05  # R is on its way when it starts (a sample's rounding)
        if kind in ("head-on", "overtake"):
            lo, hi = ro.head_on_trigger_m if kind == "head-on" else ro.overtake_trigger_m
            assert lo <= ob.trigger_distance_m <= hi
            assert ob.speed_mps < V if kind == "overtake" else True
            continue
        assert ro.speed_mps[0] <= ob.speed_mps <= ro.speed_mps[1]
        # the pedestrian passes the path point nearest its line's middle ...
        a, b = np.asarray(ob.center), np.asarray(ob.waypoints[0])
        mid = 0.5 * (a + b)
        pts = np.asarray(world.path.points)
        i = int(np.argmin(np.hypot(*(pts - mid).T)))
        assert np.hypot(*(pts[i] - mid)) < 0.05
        s = i * world.path.length / len(pts)
        # ... at the time R gets there, within the timing band (and a sample's rounding)
        late = t0 + np.hypot(*(mid - a)) / ob.speed_mps - s / V
        assert ro.timing_s[0] - 0.05 <= late <= ro.timing_s[1] + 0.05
        for p in (a, b):
            assert np.hypot(*(pts - p).T).min() >= 1.5


def test_the_stream_splits_into_jobs(world):
    whole = list(moving_layouts(world.path, RandomObstacles(count=8, kind="moving", seed=3), V))
    part = list(
        moving_layouts(world.path, RandomObstacles(count=3, start=5, kind="moving", seed=3), V)
    )
    assert part == whole[5:]


def _spec(tmp_path, table: str) -> Path:
    f = tmp_path / "s.toml"
    f.write_text(f'world = "{WORLD.as_posix()}"\nscenarios = []\n{table}', encoding="utf-8")
    return f


def test_sweep_group_and_its_checks(tmp_path):
    spec = load_sweep(
        _spec(
            tmp_path,
            '[random_obstacles]\nkind = "moving"\ncount = 4\nmoving_kinds = ["overtake"]\n'
            "vehicle_speed_mps = [0.5, 1.0]\nprogress_mps = 2.07\n",
        )
    )
    scen = list(_random_scenarios(spec))
    assert [n for n, _ in scen] == [f"random-{i:04d}" for i in range(4)]
    for _, text in scen:
        assert text.splitlines()[2].startswith('description = "overtake: ')
        speed = float(next(x for x in text.splitlines() if x.startswith("speed_mps")).split()[-1])
        assert 0.5 <= speed <= 1.0
    for table, where in (
        ('[random_obstacles]\nkind = "moving"\nvehicle_speed_mps = [1.0, 2.5]\n', "vehicle"),
        ('[random_obstacles]\nkind = "moving"\nmoving_kinds = ["jog"]\n', "moving_kinds"),
        ("[random_obstacles]\nspeed_mps = [0.5, 1.5]\n", "speed_mps"),
        ('[random_obstacles]\nkind = "moving"\nspeed_mps = [0.0, 1.5]\n', "speed_mps"),
        ('[random_obstacles]\nkind = "moving"\nprogress_mps = -1\n', "progress_mps"),
    ):
        with pytest.raises(ConfigError, match=where):
            load_sweep(_spec(tmp_path, table))


def test_the_study_spec_draws_200_of_every_kind():
    spec = load_sweep(ROOT / "sweeps" / "moving-study.toml")
    (ro,) = spec.random_obstacles
    assert ro.kind == "moving" and ro.count >= 200
    assert set(ro.moving_kinds) == set(MOVING_KINDS)
    assert ro.vehicle_speed_mps[1] < 2.0 and ro.speed_mps == (0.5, 1.5)


@pytest.mark.slow
def test_a_crossing_draw_collides_without_avoidance(database, world, draws, tmp_path):
    from vortexnav.pipeline.replay import ReplayOptions, replay

    kind, obstacles = next(d for d in draws if d[0] == "crossing")
    ob = obstacles[0]
    a, b = np.asarray(ob.center), np.asarray(ob.waypoints[0])
    meet = _start_time(world, ob) + 0.5 * math.hypot(*(b - a)) / ob.speed_mps
    text = moving_scenario_text("m", WORLD.as_posix(), kind, obstacles)
    scn = parse_scenario(text, tmp_path / "m.toml", world)
    options = ReplayOptions(avoidance=False, vision="analytic", max_time_s=meet + 2.0, log="light")
    res = replay(database, scn, tmp_path / "m.mcap", options=options)
    assert res.collisions > 0
    pos, _ = motion_state(scn.obstacles[0].motion, scn.obstacles[0].center, 0.0, None)
    assert pos == pytest.approx(ob.center, abs=1e-4)  # it waits for the robot (4 decimals)


def test_study_tables_pair_the_draws():
    """The moving study's paired comparison and per-kind table on a small frame: only-one
    collision counts, medians of per-draw differences, Wilson intervals per kind."""
    import pandas as pd

    from experiments.avoidance.moving_study import kind_table, mcnemar_p, paired
    from vortexnav.evaluate.variants import wilson

    rows = pd.DataFrame(
        {
            "scenario": ["a", "b", "c", "a", "b", "c"],
            "method": ["tentacles"] * 3 + ["tentacles-predict"] * 3,
            "kind": ["crossing", "crossing", "overtake"] * 2,
            "collisions": [3, 0, 0, 0, 0, 2],
            "min_clearance_m": [-0.1, 0.3, 0.2, 0.2, 0.5, -0.1],
            "duration_s": [30.0, 28.0, 29.0, 31.0, 27.0, 30.0],
            "max_omega_step": [1.0, 1.0, 1.0, 0.5, 2.0, 1.0],
            "jerk_rms": [9.0, 9.0, 9.0, 8.0, 8.0, 10.0],
        }
    )
    p = paired(rows)
    assert (p["draws"], p["only_a"], p["only_b"], p["both"]) == (3, 1, 1, 0)
    assert p["mcnemar_p"] == 1.0 and mcnemar_p(25, 7) == pytest.approx(0.0021, abs=1e-4)
    assert p["min_clearance_m"] == pytest.approx((0.2, 2 / 3, 3))
    assert p["duration_s"] == pytest.approx((-1.0, 1.0, 1))  # b only: both without collision
    assert p["jerk_rms"] == pytest.approx((-1.0, 2 / 3, 3))
    table = kind_table(rows)
    lo, hi = wilson(1, 2)
    assert table.loc["crossing", "tentacles"] == f"1/2 = 0.50 [{lo:.2f}, {hi:.2f}]"
    assert table.loc["head-on", "tentacles"] == ""
