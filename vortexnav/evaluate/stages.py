"""Fig. 4: stages of a replay around one obstacle ("The robot overtakes the gray obstacle in
scenario A. For each iteration we show: the occupancy grid (bottom left), and current and next
key image (bottom right)"), plus the top view of the robot and the field f.

:class:`Stage` holds what one iteration showed (read from the replay's ``/camera/image``,
``/key_image`` and ``/grid`` by :func:`vortexnav.evaluate.recordings.read_stages`);
:func:`stage_steps` picks the iterations, :func:`plot_stage` draws one. Nothing here reads files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vortexnav.evaluate.behaviour import RunBehaviour
from vortexnav.plots.topview import (
    draw_obstacles,
    draw_robot,
    draw_scanner,
    draw_taught_path,
)

__all__ = ["Stage", "plot_stage", "stage_steps", "stages_figure"]


@dataclass(frozen=True)
class Stage:
    """One iteration of a replay, as Fig. 4 shows it.

    Attributes:
        step: the iteration (0-based).
        image: (H, W, 3) uint8 current camera image.
        key_image: (H, W, 3) uint8 desired key image; key_index its 0-based index of n_keys.
        mu: (n_z, n_x) grid weights μ(c), robot frame (rows forward along z', columns right).
        f: (2,) vortex field (f_x', f_z').
        pose: (x, y, θ) of R [m, rad]; path_xy: (k, 2) the replayed path up to this step.
        H, e_px, phi, alpha: the controller's values at this step.
    """

    step: int
    image: np.ndarray
    key_image: np.ndarray
    key_index: int
    n_keys: int
    mu: np.ndarray
    f: np.ndarray
    pose: tuple[float, float, float]
    path_xy: np.ndarray
    H: float
    e_px: float
    phi: float
    alpha: float


def stage_steps(behaviour: RunBehaviour, obstacle: str, n_steps: int) -> list[int]:
    """Four iterations around ``obstacle`` (as the paper's Fig. 4 text reads): the features
    drive the robot towards it (30 before detection); it is detected (first H above the
    threshold); the robot goes round it (its last active step); back to the path with the
    camera forward (60 after). Without an activation: evenly spread over the run."""
    steps = behaviour.active_steps.get(obstacle)
    det = behaviour.detected.get(obstacle)
    if steps is None or not len(steps) or det is None:
        return [int(v) for v in np.linspace(0, n_steps - 1, 4)]
    first, last = int(steps[0]), int(steps[-1])
    wanted = [det - 30, first + 3, last, last + 60]
    return [min(max(0, s), n_steps - 1) for s in wanted]


def _field_arrow(ax: Axes, origin, direction, length: float, color: str = "crimson") -> None:
    d = np.asarray(direction, dtype=float)
    n = float(np.hypot(*d))
    if n == 0:
        return
    d = d / n * length
    ax.annotate(
        "",
        xy=(origin[0] + d[0], origin[1] + d[1]),
        xytext=tuple(origin),
        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.6},
        zorder=9,
    )


def plot_stage(
    axes: Sequence[Axes],
    stage: Stage,
    *,
    taught_xy: np.ndarray,
    obstacles: Sequence[Any] = (),
    lateral_m: float = 1.5,
    forward_m: float = 3.5,
    scanner_range_m: float = 3.0,
    scanner_mount_m: float = 0.5,
    view_m: float = 6.0,
    delta_m: float = 0.7,
) -> Sequence[Axes]:
    """Draw one stage on four axes: current image, key image, grid μ with f (robot frame:
    x' right, z' forward, R at the origin), top view (world) with the robot, its scanner reach,
    the replayed path so far, f (red) and the camera's optical axis (blue, from the optical
    centre C, ``delta_m`` ahead of R, at θ + φ: the pan the text describes)."""
    ax_img, ax_key, ax_grid, ax_top = axes
    ax_img.imshow(stage.image)
    ax_img.set_title(f"current image\ne = {stage.e_px:.0f} px", fontsize=7)
    ax_key.imshow(stage.key_image)
    ax_key.set_title(f"key image\n{stage.key_index + 1} of {stage.n_keys}", fontsize=7)
    for ax in (ax_img, ax_key):
        ax.set_xticks([])
        ax.set_yticks([])
    vmax = max(1.0, float(np.max(stage.mu)))
    ax_grid.imshow(
        stage.mu,
        origin="lower",
        cmap="Greys",
        vmin=0.0,
        vmax=vmax,
        extent=(-lateral_m, lateral_m, 0.0, forward_m),
        aspect="equal",
    )
    ax_grid.plot([0], [0], marker="^", color="orange", markeredgecolor="black", markersize=8)
    _field_arrow(ax_grid, (0.0, 0.0), stage.f, 1.4)
    ax_grid.set_xlim(-lateral_m, lateral_m)
    ax_grid.set_ylim(-0.2, forward_m)
    ax_grid.set_xlabel("x' [m]", fontsize=7)
    ax_grid.set_ylabel("z' [m]", fontsize=7)
    ax_grid.tick_params(labelsize=6)
    ax_grid.set_title(f"grid μ, α = {stage.alpha:+.2f}, H = {stage.H:.2f}", fontsize=7)
    x, y, th = stage.pose
    draw_taught_path(ax_top, taught_xy, label=None)
    draw_obstacles(ax_top, obstacles, legend_label=None, fontsize=6)
    p = np.asarray(stage.path_xy, dtype=float).reshape(-1, 2)
    ax_top.plot(p[:, 0], p[:, 1], color="red", linewidth=1.0, zorder=5)
    draw_scanner(
        ax_top, stage.pose, range_m=scanner_range_m, mount_forward=scanner_mount_m, label=None
    )
    draw_robot(ax_top, stage.pose, label=None)
    # f in the world: z' along the heading, x' to the right of it
    fx, fz = float(stage.f[0]), float(stage.f[1])
    c, s = math.cos(th), math.sin(th)
    _field_arrow(ax_top, (x, y), (fz * c + fx * s, fz * s - fx * c), 2.0)
    cx, cy = x + delta_m * c, y + delta_m * s
    pan = th + float(stage.phi)
    ax_top.plot(
        [cx, cx + 3.0 * math.cos(pan)],
        [cy, cy + 3.0 * math.sin(pan)],
        color="royalblue",
        linewidth=1.2,
        zorder=6,
    )
    ax_top.set_xlim(x - view_m, x + view_m)
    ax_top.set_ylim(y - view_m, y + view_m)
    ax_top.set_aspect("equal", adjustable="box")
    ax_top.tick_params(labelsize=6)
    ax_top.set_xlabel("x [m]", fontsize=7)
    ax_top.set_ylabel("y [m]", fontsize=7)
    ax_top.set_title(f"iteration {stage.step}, φ = {stage.phi:+.2f} rad", fontsize=7)
    return axes


def stages_figure(
    stages: Sequence[Stage],
    *,
    taught_xy: np.ndarray,
    obstacles: Sequence[Any] = (),
    title=None,
    **kw: Any,
) -> Figure:
    """The whole Fig. 4: one column per stage (images on top, grid, top view)."""
    n = len(stages)
    fig = Figure(figsize=(3.3 * n, 8.2))
    gs = fig.add_gridspec(
        3,
        2 * n,
        height_ratios=[1.0, 1.35, 1.9],
        hspace=0.4,
        wspace=0.12,
        left=0.04,
        right=0.99,
        top=0.9,
        bottom=0.06,
    )
    for i, st in enumerate(stages):
        axes = [
            fig.add_subplot(gs[0, 2 * i]),
            fig.add_subplot(gs[0, 2 * i + 1]),
            fig.add_subplot(gs[1, 2 * i : 2 * i + 2]),
            fig.add_subplot(gs[2, 2 * i : 2 * i + 2]),
        ]
        plot_stage(axes, st, taught_xy=taught_xy, obstacles=obstacles, **kw)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
