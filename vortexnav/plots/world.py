"""Top view of a world and its obstacles (``vortexnav show-world``), drawn with the shared
primitives of :mod:`vortexnav.plots.topview`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vortexnav.plots.topview import (
    draw_features,
    draw_obstacles,
    draw_robot,
    draw_scanner,
    draw_start,
    draw_taught_path,
)
from vortexnav.world.files import Obstacle, World

PLANNED_TRACK_S = 30.0
"""How long a moving obstacle's planned track is drawn in a scenario's top view [s of its
motion, from its start]."""


def planned_tracks(obstacles: Sequence[Obstacle]) -> list:
    """The obstacles to draw: the static ones as they are, a moving one as a mapping with its
    ``track``, where its motion takes it over ``PLANNED_TRACK_S`` from its start (sampled every
    0.1 s; the start itself waits for the robot when triggered)."""
    from vortexnav.world.motion import motion_track

    out: list = []
    t = np.arange(0.0, PLANNED_TRACK_S + 1e-9, 0.1)
    for ob in obstacles:
        if ob.motion is None:
            out.append(ob)
            continue
        track, _ = motion_track(ob.motion, ob.center, t, 0.0)
        out.append(
            {"name": ob.name, "center": ob.center, "size": ob.size, "yaw": ob.yaw,
             "color": ob.color, "track": track}
        )  # fmt: skip
    return out


def plot_topview(
    ax,
    world: World,
    obstacles: Sequence[Obstacle] = (),
    *,
    robot_pose: tuple[float, float, float] | None = None,
    show_features: bool = True,
    show_start: bool = True,
    path_label: str = "taught path",
    legend: bool = True,
    title: str | None = None,
):
    """Draw the taught path (black), the feature spheres (green points), the obstacles (filled
    boxes in their colours, named away from the loop), optionally the robot at ``robot_pose`` =
    (x, y, theta) with its scanner's reach, on ``ax`` (metres, equal aspect). Returns ``ax``."""
    draw_taught_path(ax, world.path.points, label=path_label)
    if show_start:
        draw_start(ax, world.path.pose_at(0.0), label="start (s = 0)")
    if show_features and world.n_features:
        draw_features(
            ax, world.features, color=world.feature_color, label=f"features ({world.n_features})"
        )
    draw_obstacles(ax, planned_tracks(obstacles), label_away_from=world.path.points.mean(axis=0))
    if robot_pose is not None:
        sc = world.scanner
        draw_scanner(
            ax,
            robot_pose,
            range_m=sc.range_m,
            fov_deg=sc.fov_deg,
            mount_forward=sc.mount_forward,
            label="scanner",
        )
        r = world.robot
        draw_robot(ax, robot_pose, body_size=r.body_size, body_offset=r.body_offset)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    return ax
