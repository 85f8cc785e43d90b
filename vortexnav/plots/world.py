"""Top view of a world and its obstacles."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vortexnav.world import Obstacle, World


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
    boxes in their colours, labelled), optionally the robot at ``robot_pose`` = (x, y, theta) with
    its scanner's reach, on ``ax`` (metres, equal aspect). Returns ``ax``."""
    from matplotlib.patches import Polygon, Wedge

    pts = np.vstack([world.path.points, world.path.points[:1]])
    ax.plot(pts[:, 0], pts[:, 1], "-", color="black", lw=1.5, label=path_label, zorder=3)
    if show_start:
        x0, y0, th0 = world.path.pose_at(0.0)
        ax.annotate(
            "",
            xy=(x0 + 2.0 * math.cos(th0), y0 + 2.0 * math.sin(th0)),
            xytext=(x0, y0),
            arrowprops={"arrowstyle": "->", "color": "black", "lw": 1.5},
            zorder=4,
        )
        ax.plot([x0], [y0], "o", color="black", ms=5, label="start (s = 0)", zorder=4)
    if show_features and world.n_features:
        ax.scatter(
            world.features[:, 0],
            world.features[:, 1],
            s=9,
            color=world.feature_color,
            label=f"features ({world.n_features})",
            zorder=2,
        )
    for ob in obstacles:
        poly = Polygon(
            ob.corners(),
            closed=True,
            facecolor=ob.color,
            edgecolor="black",
            lw=0.8,
            label=f"{ob.name} {ob.size[0]:g}x{ob.size[1]:g} m",
            zorder=5,
        )
        ax.add_patch(poly)
        ax.annotate(
            ob.name,
            ob.center,
            xytext=(6, 6),
            textcoords="offset points",
            fontsize=8,
            zorder=6,
        )
    if robot_pose is not None:
        x, y, th = robot_pose
        sc = world.scanner
        c, s = math.cos(th), math.sin(th)
        ox, oy = x + sc.mount_forward * c, y + sc.mount_forward * s
        ax.add_patch(
            Wedge(
                (ox, oy),
                sc.range_m,
                math.degrees(th) - sc.fov_deg / 2,
                math.degrees(th) + sc.fov_deg / 2,
                color="gold",
                alpha=0.4,
                label="scanner",
                zorder=4,
            )
        )
        r = world.robot
        hx, hy = r.body_size[0] / 2, r.body_size[1] / 2
        bx, by = r.body_offset[0], r.body_offset[1]
        local = np.array([[bx + hx, by + hy], [bx - hx, by + hy], [bx - hx, by - hy],
                          [bx + hx, by - hy]])  # fmt: skip
        body = local @ np.array([[c, s], [-s, c]]) + [x, y]
        ax.add_patch(Polygon(body, closed=True, facecolor="orange", edgecolor="black",
                             label="robot", zorder=6))  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    return ax
