"""Top-view drawing primitives (world frame, metres), shared by every top view of the project:
``vortexnav show-world`` (:mod:`vortexnav.plots.world`) and the evaluation's Fig. 3 and Fig. 4
(:mod:`vortexnav.evaluate.figures`). Each draws on the ``ax`` it is given; none computes.

Obstacles are accepted as :class:`vortexnav.world.Obstacle`, any object or mapping with
``name, center, size`` and ``yaw`` [rad] or ``yaw_deg`` (optional ``color``, rgb 0..1), or a
tuple ``(name, center, size, yaw_rad[, color])``. A moving obstacle's mapping may also give its
``track`` ((n, 2) centres [m] over time) and ``at`` (the row to draw the filled box at, e.g. the
closest approach; default: the first): :func:`draw_obstacles` then draws the track dashed and the
box's outline at a few times along it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Polygon, Wedge

from vortexnav.world.geometry import rectangle_corners

__all__ = [
    "FEATURE_COLOR",
    "SCANNER_COLOR",
    "draw_features",
    "draw_obstacles",
    "draw_robot",
    "draw_scanner",
    "draw_start",
    "draw_taught_path",
    "draw_track",
    "obstacle_footprint",
]

FEATURE_COLOR = "limegreen"
#: Fig. 3 caption: "the range scanner by a yellow disk".
SCANNER_COLOR = "gold"


def _get(obj: Any, key: str, index: int | None = None, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(key, default)
    if hasattr(obj, key):
        return getattr(obj, key)
    if index is not None and isinstance(obj, Sequence) and not isinstance(obj, str):
        return obj[index] if index < len(obj) else default
    return default


def obstacle_footprint(obstacle: Any) -> tuple[str, np.ndarray, Any]:
    """(name, (4, 2) world corners, matplotlib colour) of an obstacle (see the module)."""
    name = str(_get(obstacle, "name", 0, "obstacle"))
    center = np.asarray(_get(obstacle, "center", 1), dtype=float).reshape(-1)[:2]
    size = np.asarray(_get(obstacle, "size", 2), dtype=float).reshape(-1)
    yaw = _get(obstacle, "yaw", 3)
    if yaw is None:
        yaw = math.radians(float(_get(obstacle, "yaw_deg", None, 0.0)))
    if center.size != 2 or size.size < 2:
        raise ValueError(f"obstacle {name!r}: needs a 2-D center and a size of >= 2 extents")
    color = _get(obstacle, "color", 4)
    if color is None:
        color = "gray"
    else:
        color = tuple(float(v) for v in np.asarray(color, dtype=float).reshape(-1)[:3])
    return name, rectangle_corners(center, size[:2], float(yaw)), color


def draw_features(ax: Axes, xy: np.ndarray | None, *, color: Any = FEATURE_COLOR, label=None):
    """The visual features (F, 2 or 3) as small green points."""
    if xy is None:
        return ax
    f = np.asarray(xy, dtype=float)
    if f.size:
        f = f.reshape(f.shape[0], -1)
        ax.scatter(
            f[:, 0], f[:, 1], s=6, color=color, alpha=0.7, linewidths=0, label=label, zorder=1
        )
    return ax


def draw_taught_path(ax: Axes, path_xy: np.ndarray, *, closed: bool = True, label="taught path"):
    """The taught path, black."""
    pts = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if closed and len(pts) > 2:
        pts = np.vstack([pts, pts[:1]])
    ax.plot(pts[:, 0], pts[:, 1], color="black", linewidth=2.2, label=label, zorder=3)
    return ax


def draw_obstacles(
    ax: Axes,
    obstacles: Sequence[Any],
    *,
    label_away_from: np.ndarray | None = None,
    label_distance_m: float = 1.6,
    legend_label: str | None = "obstacles",
    fontsize: float = 7.5,
):
    """Filled boxes, each named. With ``label_away_from`` (a point, e.g. the middle of the
    loop), every name is put ``label_distance_m`` beyond the box on the far side from that point
    with a thin leader line, so names never cover a box or the path; else just above the box."""
    for i, obstacle in enumerate(obstacles or ()):
        name, corners, color = obstacle_footprint(obstacle)
        track = _get(obstacle, "track")
        if track is not None:
            corners = draw_track(ax, corners, color, track, _get(obstacle, "at"))
        ax.add_patch(
            Polygon(
                corners,
                closed=True,
                facecolor=color,
                edgecolor="black",
                linewidth=0.6,
                alpha=0.95,
                zorder=4,
                label=legend_label if i == 0 else None,
            )
        )
        c = corners.mean(axis=0)
        if label_away_from is None:
            ax.annotate(
                name,
                c,
                xytext=(0, 6),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=fontsize,
                zorder=7,
            )
            continue
        d = c - np.asarray(label_away_from, dtype=float).reshape(2)
        n = float(np.hypot(*d))
        d = d / n if n > 0 else np.array([0.0, 1.0])
        radius = float(np.hypot(*(corners - c).T).max())
        at = c + d * (radius + label_distance_m)
        ax.annotate(
            name,
            xy=c + d * radius,
            xytext=at,
            ha="left" if d[0] > 0.3 else "right" if d[0] < -0.3 else "center",
            va="bottom" if d[1] > 0.3 else "top" if d[1] < -0.3 else "center",
            fontsize=fontsize,
            zorder=7,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75},
            arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 0.6},
        )
    return ax


def draw_track(
    ax: Axes, corners: np.ndarray, color: Any, track: np.ndarray, at: int | None = None, n: int = 5
) -> np.ndarray:
    """A moving box's track: its centre's path ``track`` (m, 2) [m] dashed, and the outline
    of the box (footprint ``corners`` (4, 2) where it stands at the track's first row) at ``n``
    times spread over the rows where it moved. Returns the corners at row ``at`` (default 0),
    where the caller draws the filled box."""
    pts = np.asarray(track, dtype=float).reshape(-1, 2)
    if not len(pts):
        return corners
    offset = corners - pts[0]
    ax.plot(pts[:, 0], pts[:, 1], linestyle="--", color=color, linewidth=1.1, zorder=4)
    step = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
    moved = np.flatnonzero(step > 0)
    if len(moved):
        rows = np.linspace(moved[0], moved[-1] + 1, n).round().astype(int)
        for r in rows:
            ax.add_patch(
                Polygon(
                    pts[r] + offset,
                    closed=True,
                    fill=False,
                    edgecolor=color,
                    linestyle=":",
                    linewidth=0.8,
                    zorder=4,
                )
            )
    return pts[int(at) if at is not None else 0] + offset


def draw_start(ax: Axes, pose: Sequence[float], *, length_m: float = 2.0, label="start"):
    """The start point (black dot) and an arrow of ``length_m`` along its heading."""
    x, y, th = (float(v) for v in pose[:3])
    ax.annotate(
        "",
        xy=(x + length_m * math.cos(th), y + length_m * math.sin(th)),
        xytext=(x, y),
        arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.4},
        zorder=8,
    )
    ax.plot([x], [y], "o", color="black", markersize=5, label=label, zorder=8)
    return ax


def draw_scanner(
    ax: Axes,
    pose: Sequence[float],
    *,
    range_m: float,
    fov_deg: float = 180.0,
    mount_forward: float = 0.0,
    label="range scanner",
    alpha: float = 0.35,
):
    """The scanner's reach (the paper's yellow disk): a wedge of ``range_m`` over ``fov_deg``
    from the mount point ``mount_forward`` ahead of R at ``pose`` = (x, y, θ)."""
    x, y, th = (float(v) for v in pose[:3])
    ox, oy = x + mount_forward * math.cos(th), y + mount_forward * math.sin(th)
    deg = math.degrees(th)
    ax.add_patch(
        Wedge(
            (ox, oy),
            range_m,
            deg - fov_deg / 2,
            deg + fov_deg / 2,
            facecolor=SCANNER_COLOR,
            edgecolor="darkgoldenrod",
            linewidth=0.5,
            alpha=alpha,
            label=label,
            zorder=2,
        )
    )
    return ax


def draw_robot(
    ax: Axes,
    pose: Sequence[float],
    *,
    body_size: Sequence[float] = (0.6, 0.45),
    body_offset: Sequence[float] = (0.0, 0.0),
    label="robot",
):
    """The robot body (orange, Fig. 1) at ``pose`` = (x, y, θ)."""
    x, y, th = (float(v) for v in pose[:3])
    body = rectangle_corners((x, y), body_size[:2], th, offset=(body_offset[0], body_offset[1]))
    ax.add_patch(
        Polygon(body, closed=True, facecolor="orange", edgecolor="black", label=label, zorder=6)
    )
    return ax
