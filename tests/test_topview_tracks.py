"""Top views of moving obstacles: the track dashed, the box's outline along it, the filled box
where it is asked (the closest approach in a replay's figure), static obstacles as before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from vortexnav.plots.topview import draw_obstacles, obstacle_footprint
from vortexnav.plots.world import PLANNED_TRACK_S, planned_tracks
from vortexnav.world import load_scenario
from vortexnav.world.motion import motion_track

MOVING = Path(__file__).resolve().parent.parent / "datasets" / "scenarios" / "moving"


def _patches(ax):
    return [p for p in ax.patches if isinstance(p, Polygon)]


def test_a_track_is_drawn_dashed_with_outlines_and_the_box_where_asked():
    track = np.column_stack([np.linspace(0.0, 4.0, 41), np.zeros(41)])
    track = np.vstack([np.zeros((5, 2)), track])  # it waits 5 rows, then moves
    ob = {"name": "p", "center": (0.0, 0.0), "size": (0.5, 0.5, 1.7), "yaw": 0.0,
          "color": (0.8, 0.2, 0.2), "track": track, "at": 25}  # fmt: skip
    ax = Figure().subplots()
    draw_obstacles(ax, [ob])
    (line,) = ax.lines
    assert line.get_linestyle() == "--"
    np.testing.assert_array_equal(line.get_xydata(), track)
    patches = _patches(ax)
    outlines = [p for p in patches if not p.get_fill()]
    (filled,) = [p for p in patches if p.get_fill()]
    assert len(outlines) == 5
    # the outlines spread from where it starts moving to where it ends
    xs = sorted(float(p.get_xy()[:4, 0].mean()) for p in outlines)
    assert xs[0] == 0.0 and xs[-1] == 4.0
    # the filled box at row 25: centred on track[25]
    np.testing.assert_allclose(filled.get_xy()[:4].mean(axis=0), track[25], atol=1e-12)


def test_static_obstacles_draw_as_before():
    scn = load_scenario(MOVING.parent / "A.toml")
    assert planned_tracks(scn.obstacles) == list(scn.obstacles)
    ax = Figure().subplots()
    draw_obstacles(ax, scn.obstacles)
    assert not ax.lines and all(p.get_fill() for p in _patches(ax))
    for p, ob in zip(_patches(ax), scn.obstacles, strict=True):
        np.testing.assert_array_equal(p.get_xy()[:4], obstacle_footprint(ob)[1])


def test_a_scenario_top_view_draws_the_planned_tracks():
    scn = load_scenario(MOVING / "crossing-box.toml")
    drawn = planned_tracks(scn.obstacles)
    ped = next(d for d in drawn if isinstance(d, dict))
    (ob,) = [o for o in scn.obstacles if o.moving]
    t = np.arange(0.0, PLANNED_TRACK_S + 1e-9, 0.1)
    np.testing.assert_array_equal(ped["track"], motion_track(ob.motion, ob.center, t, 0.0)[0])
    np.testing.assert_allclose(ped["track"][-1], ob.motion.waypoints[-1])  # it got there
