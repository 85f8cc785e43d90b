"""Paper-style figures of replays (matplotlib). Every ``plot_*`` function draws on the
``ax`` it is given and returns it; nothing here computes a metric or reads a file.

* :func:`plot_paths` — Fig. 3: top view of the taught path (black), the replayed paths (A red,
  B green, C blue, D brown), the visual features (green points) and the obstacles;
* :func:`plot_activation` — Fig. 5: the obstacle activation H against the iteration;
* :func:`plot_variables` — Fig. 6: ω, e, φ and φ̇ of one run, iterations with H > 0 in yellow;
* :func:`plot_image_error`, :func:`plot_key_index` — e and the key image index of every run;
* :func:`save_figure` writes PNG and SVG; :func:`standard_figures` makes the whole set.

Figures are made as :class:`matplotlib.figure.Figure` objects, never through ``pyplot``: no
global state, no GUI backend, nothing to close, safe in worker processes (Agg renders them).
"""

from __future__ import annotations

import logging
import math
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from vortexnav.evaluate.metrics import EvaluationError, paper_scenario

__all__ = [
    "SCENARIO_COLORS",
    "h_positive_spans",
    "plot_activation",
    "plot_image_error",
    "plot_key_index",
    "plot_paths",
    "plot_variables",
    "run_colors",
    "save_figure",
    "standard_figures",
]

log = logging.getLogger(__name__)

#: Colours of the paper's scenarios (Fig. 3 and Fig. 5 captions).
SCENARIO_COLORS: dict[str, str] = {"A": "red", "B": "green", "C": "blue", "D": "saddlebrown"}
#: Colours of runs that are not a paper scenario, in order of appearance.
_OTHER_COLORS = ("darkorange", "purple", "magenta", "olive", "teal", "dimgray", "gold", "navy")
#: Fig. 6 colours (its caption): ω green, e black, φ blue, φ̇ red.
_VARIABLE_COLORS = {"omega": "green", "e_px": "black", "phi": "blue", "phi_dot": "red"}
_FEATURE_COLOR = "limegreen"
_H_SPAN_COLOR = "yellow"
_SCENARIO_SUFFIX = re.compile(r"(?:^|[_\-/ .:])([A-Da-d])$")


def _scenario_of(name: str) -> str | None:
    """ "A" for names such as "A", "a", "scenario_A", "paper-A"; None for other names."""
    match = _SCENARIO_SUFFIX.search(str(name))
    return match.group(1).upper() if match else None


def run_colors(names: Sequence[str]) -> dict[str, str]:
    """A colour per run: the paper's for scenarios A-D, a fixed cycle for the others."""
    out: dict[str, str] = {}
    i = 0
    for name in names:
        scenario = _scenario_of(name)
        if scenario is not None:
            out[name] = SCENARIO_COLORS[scenario]
        else:
            out[name] = _OTHER_COLORS[i % len(_OTHER_COLORS)]
            i += 1
    return out


def _get(obj: Any, key: str, index: int | None = None, default: Any = None) -> Any:
    """Field ``key`` of a mapping, an object or (by ``index``) a tuple."""
    if isinstance(obj, Mapping):
        return obj.get(key, default)
    if hasattr(obj, key):
        return getattr(obj, key)
    if index is not None and isinstance(obj, Sequence) and not isinstance(obj, str):
        return obj[index] if index < len(obj) else default
    return default


def _obstacle_polygon(obstacle: Any) -> tuple[str, np.ndarray, Any]:
    """(name, 4x2 corners in the world frame, colour) of an obstacle.

    Accepts a mapping or an object with ``name, center, size, yaw`` (rad) or ``yaw_deg`` and an
    optional ``color`` (rgb 0..1), or a tuple ``(name, center, size, yaw_rad[, color])``.
    """
    name = str(_get(obstacle, "name", 0, "obstacle"))
    center = np.asarray(_get(obstacle, "center", 1), dtype=float).reshape(-1)[:2]
    size = np.asarray(_get(obstacle, "size", 2), dtype=float).reshape(-1)
    yaw = _get(obstacle, "yaw", 3)
    if yaw is None:
        yaw_deg = _get(obstacle, "yaw_deg", None, 0.0)
        yaw = math.radians(float(yaw_deg))
    color = _get(obstacle, "color", 4)
    if center.size != 2 or size.size < 2:
        raise EvaluationError(f"obstacle {name!r}: needs a 2-D center and a size of >= 2 extents")
    hx, hy = size[0] / 2.0, size[1] / 2.0
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(float(yaw)), math.sin(float(yaw))
    corners = local @ np.array([[c, s], [-s, c]]) + center
    if color is None:
        color = "gray"
    else:
        color = tuple(float(v) for v in np.asarray(color, dtype=float).reshape(-1)[:3])
    return name, corners, color


def plot_paths(
    ax: Axes,
    taught_xy: np.ndarray,
    runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    features_xy: np.ndarray | None = None,
    obstacles: Sequence[Any] | None = None,
    key_poses: np.ndarray | None = None,
    colors: Mapping[str, str] | None = None,
    title: str | None = None,
    margin_m: float | None = 5.0,
) -> Axes:
    """Fig. 3: top view (world frame, metres) of the taught and replayed paths.

    Args:
        ax: where to draw.
        taught_xy: (M, 2) taught path [m], drawn black.
        runs: run name -> (x (n,), y (n,)) replayed path [m]; a start marker (circle) and an end
            marker (cross) are drawn in the run's colour.
        features_xy: (F, 2) or (F, 3) visual features (x, y[, z]) [m], drawn as green points.
        obstacles: boxes drawn as filled rotated rectangles in their colour, labelled by name
            (see :func:`_obstacle_polygon` for the accepted forms).
        key_poses: (N, 3) key poses (x, y, theta): small gray circles with a heading tick, the
            last one (the pose Δ is measured to) circled in black.
        colors: run name -> colour, overriding :func:`run_colors`.
        title: axes title.
        margin_m: show the box around the taught and replayed paths with this margin [m]
            (farther features are cut off); None shows everything.
    """
    palette = {**run_colors(list(runs)), **(dict(colors) if colors else {})}
    if features_xy is not None:
        f = np.asarray(features_xy, dtype=float)
        if f.size:
            f = f.reshape(f.shape[0], -1)
            ax.scatter(
                f[:, 0],
                f[:, 1],
                s=6,
                color=_FEATURE_COLOR,
                alpha=0.7,
                linewidths=0,
                label="visual features",
                zorder=1,
            )
    for i, obstacle in enumerate(obstacles or ()):
        name, corners, color = _obstacle_polygon(obstacle)
        ax.add_patch(
            Polygon(
                corners,
                closed=True,
                facecolor=color,
                edgecolor="black",
                linewidth=0.6,
                alpha=0.9,
                zorder=2,
                label="obstacles" if i == 0 else None,
            )
        )
        cx, cy = corners.mean(axis=0)
        ax.annotate(
            name,
            (cx, cy),
            xytext=(0, 6),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=7,
            zorder=6,
        )
    taught = np.asarray(taught_xy, dtype=float).reshape(-1, 2)
    ax.plot(taught[:, 0], taught[:, 1], color="black", linewidth=2.6, label="taught path", zorder=3)
    if key_poses is not None:
        k = np.asarray(key_poses, dtype=float)
        if k.size:
            k = k.reshape(k.shape[0], -1)
            ax.plot(
                k[:, 0],
                k[:, 1],
                linestyle="none",
                marker="o",
                markersize=3.5,
                markerfacecolor="white",
                markeredgecolor="dimgray",
                markeredgewidth=0.8,
                label="key poses (last circled)",
                zorder=4,
            )
            if k.shape[1] >= 3:  # heading of each key pose, 0.4 m long
                ax.quiver(
                    k[:, 0],
                    k[:, 1],
                    0.4 * np.cos(k[:, 2]),
                    0.4 * np.sin(k[:, 2]),
                    angles="xy",
                    scale_units="xy",
                    scale=1.0,
                    width=0.002,
                    color="dimgray",
                    zorder=4,
                )
            ax.plot(
                k[-1, 0],
                k[-1, 1],
                linestyle="none",
                marker="o",
                markersize=9,
                markerfacecolor="none",
                markeredgecolor="black",
                zorder=4,
            )
    for name, (x, y) in runs.items():
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        color = palette[name]
        ax.plot(x, y, color=color, linewidth=1.2, label=f"replay {name}", zorder=5)
        if x.size:
            ax.plot(x[0], y[0], marker="o", markersize=4, color=color, zorder=5)
            ax.plot(x[-1], y[-1], marker="x", markersize=6, color=color, zorder=5)
    if margin_m is not None:
        pts = [taught] + [
            np.column_stack((np.asarray(x, float), np.asarray(y, float))) for x, y in runs.values()
        ]
        allp = np.concatenate([q for q in pts if q.size])
        lo, hi = allp.min(axis=0) - margin_m, allp.max(axis=0) + margin_m
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
    else:
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=7, framealpha=0.85)
    return ax


def plot_activation(
    ax: Axes,
    runs: Mapping[str, np.ndarray],
    *,
    colors: Mapping[str, str] | None = None,
    title: str | None = "Obstacle activation H",
) -> Axes:
    """Fig. 5: the activation H (dimensionless, 0..1) against the iteration, a line per run."""
    palette = {**run_colors(list(runs)), **(dict(colors) if colors else {})}
    for name, h in runs.items():
        h = np.asarray(h, dtype=float)
        ax.plot(np.arange(h.size), h, color=palette[name], linewidth=1.0, label=name)
    ax.set_xlabel("iteration")
    ax.set_ylabel("H [-]")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    return ax


def h_positive_spans(h: np.ndarray, threshold: float = 0.0) -> list[tuple[int, int]]:
    """Contiguous iteration ranges [start, stop) where H > threshold."""
    mask = np.asarray(h, dtype=float) > threshold
    if not mask.any():
        return []
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def _image_error(control: pd.DataFrame) -> np.ndarray:
    """e_px with the steps without a matched feature (logged as 0) made NaN: a gap, not a 0."""
    e = control["e_px"].to_numpy(dtype=float).copy()
    if "n_matched" in control.columns:
        e[control["n_matched"].to_numpy(dtype=float) <= 0] = np.nan
    return e


def plot_variables(
    ax: Axes,
    control: pd.DataFrame,
    name: str,
    *,
    h_threshold: float = 0.0,
    title: str | None = None,
) -> Axes:
    """Fig. 6: ω (green, rad/s), φ (blue, rad), φ̇ (red, rad/s) on ``ax``, and the image error e
    (black, px) on a twin y axis at the right; iterations with H > ``h_threshold`` in yellow.

    Returns ``ax``; the twin axis is ``ax.vortexnav_error_axis``.
    """
    missing = [c for c in ("omega", "phi", "phi_dot", "e_px", "H") if c not in control.columns]
    if missing:
        raise EvaluationError(f"control table lacks column(s): {', '.join(missing)}")
    it = np.arange(len(control))
    spans = h_positive_spans(control["H"].to_numpy(dtype=float), h_threshold)
    for i, (a, b) in enumerate(spans):
        ax.axvspan(
            a - 0.5,
            b - 0.5,
            color=_H_SPAN_COLOR,
            alpha=0.35,
            linewidth=0,
            zorder=0,
            label=f"H > {h_threshold:g}" if i == 0 else None,
        )
    ax.axhline(0.0, color="gray", linewidth=0.5, zorder=1)
    for column, label in (
        ("omega", "ω [rad/s]"),
        ("phi", "φ [rad]"),
        ("phi_dot", "φ̇ [rad/s]"),
    ):
        ax.plot(
            it,
            control[column].to_numpy(dtype=float),
            color=_VARIABLE_COLORS[column],
            linewidth=1.0,
            label=label,
            zorder=3,
        )
    ax.set_xlabel("iteration")
    ax.set_ylabel("ω [rad/s], φ [rad], φ̇ [rad/s]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    twin = ax.twinx()
    twin.plot(
        it,
        _image_error(control),
        color=_VARIABLE_COLORS["e_px"],
        linewidth=1.0,
        label="e [px] (right axis)",
    )
    twin.set_ylabel("image error e [px]")
    twin.set_ylim(bottom=0.0)
    handles, labels = ax.get_legend_handles_labels()
    h2, l2 = twin.get_legend_handles_labels()
    ax.legend(handles + h2, labels + l2, loc="upper right", fontsize=7, framealpha=0.85)
    ax.set_title(title if title is not None else f"Scenario {name}: ω, e, φ, φ̇")
    ax.vortexnav_error_axis = twin  # type: ignore[attr-defined]
    return ax


def plot_image_error(
    ax: Axes,
    runs: Mapping[str, pd.DataFrame | np.ndarray],
    *,
    tau_px: float | None = 10.0,
    colors: Mapping[str, str] | None = None,
    title: str | None = "Image error e",
) -> Axes:
    """e [px] against the iteration for every run (a control table, or an e array with NaN
    where no feature is matched); the switching threshold τ dashed."""
    palette = {**run_colors(list(runs)), **(dict(colors) if colors else {})}
    for name, data in runs.items():
        e = _image_error(data) if isinstance(data, pd.DataFrame) else np.asarray(data, float)
        ax.plot(np.arange(e.size), e, color=palette[name], linewidth=0.9, label=name)
    if tau_px is not None:
        ax.axhline(tau_px, color="black", linestyle="--", linewidth=0.8, label=f"τ = {tau_px:g} px")
    ax.set_xlabel("iteration")
    ax.set_ylabel("image error e [px]")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    return ax


def plot_key_index(
    ax: Axes,
    runs: Mapping[str, np.ndarray],
    *,
    n_keys: int | None = None,
    colors: Mapping[str, str] | None = None,
    title: str | None = "Current key image",
) -> Axes:
    """The index of the desired key image (0-based) against the iteration, a step line per run."""
    palette = {**run_colors(list(runs)), **(dict(colors) if colors else {})}
    for name, k in runs.items():
        k = np.asarray(k, dtype=float)
        ax.step(np.arange(k.size), k, where="post", color=palette[name], linewidth=1.0, label=name)
    if n_keys is not None:
        ax.axhline(
            n_keys - 1,
            color="black",
            linestyle="--",
            linewidth=0.8,
            label=f"last key image ({n_keys - 1})",
        )
    ax.set_xlabel("iteration")
    ax.set_ylabel("key image index [-]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    return ax


def _atomic_savefig(fig: Figure, path: Path, fmt: str, dpi: int) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        # no date / fixed ids, so the same figure gives the same bytes (reproducibility checks)
        metadata = {"Date": None} if fmt == "svg" else {"Software": None}
        with matplotlib.rc_context({"svg.hashsalt": "vortexnav"}):
            fig.savefig(tmp, format=fmt, dpi=dpi, metadata=metadata)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_figure(
    fig: Figure,
    out_dir: str | os.PathLike[str],
    stem: str,
    *,
    dpi: int = 150,
    formats: Sequence[str] = ("png", "svg"),
) -> list[Path]:
    """Write ``out_dir/stem.png`` and ``out_dir/stem.svg`` (each atomically, with no date in the
    file, so the same figure gives the same bytes); their paths, in ``formats`` order."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        if fmt not in ("png", "svg"):
            raise EvaluationError(f"figure format {fmt!r} is not png or svg")
        path = out / f"{stem}.{fmt}"
        _atomic_savefig(fig, path, fmt, dpi)
        paths.append(path)
    log.info("wrote figure %s (%s)", out / stem, ", ".join(formats))
    return paths


def _per_run(value: Any, name: str) -> Any:
    """``value[name]`` when value is a mapping of runs, else value itself (shared by all)."""
    if isinstance(value, Mapping):
        return value.get(name)
    return value


def standard_figures(
    out_dir: str | os.PathLike[str],
    controls: Mapping[str, pd.DataFrame],
    *,
    taught_xy: np.ndarray,
    features_xy: np.ndarray | None = None,
    obstacles: Mapping[str, Sequence[Any]] | Sequence[Any] | None = None,
    key_poses: np.ndarray | None = None,
    variables_run: str | None = None,
    tau_px: float = 10.0,
) -> list[str]:
    """The report's figure set, written as PNG + SVG under ``out_dir``; the PNG names, relative
    to ``out_dir``, in order (ready for :func:`vortexnav.evaluate.report.write_report`).

    * ``paths`` — Fig. 3, one panel per run (its own obstacles: ``obstacles`` maps run name ->
      obstacles, or is one list shared by all), and ``paths_all`` with every run on one panel;
    * ``activation`` — Fig. 5; ``variables_<run>`` — Fig. 6 for ``variables_run`` (default: C
      when present, else the first run); ``image_error``; ``key_index``.
    """
    if not controls:
        raise EvaluationError("no run to plot")
    names = list(controls)
    xy = {n: (c["x"].to_numpy(float), c["y"].to_numpy(float)) for n, c in controls.items()}
    written: list[str] = []
    n_keys = None if key_poses is None else int(np.asarray(key_poses).shape[0])

    cols = min(2, len(names))
    rows = math.ceil(len(names) / cols)
    fig = Figure(figsize=(6.0 * cols, 5.0 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        plot_paths(
            ax,
            taught_xy,
            {name: xy[name]},
            features_xy=features_xy,
            obstacles=_per_run(obstacles, name),
            key_poses=key_poses,
            colors=run_colors(names),
            title=f"Scenario {name}",
        )
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    fig.tight_layout()
    save_figure(fig, out_dir, "paths")
    written.append("paths.png")

    fig = Figure(figsize=(8.0, 6.5))
    ax = fig.subplots()
    shared = obstacles if not isinstance(obstacles, Mapping) else None
    plot_paths(
        ax,
        taught_xy,
        xy,
        features_xy=features_xy,
        obstacles=shared,
        key_poses=key_poses,
        title="Taught and replayed paths",
    )
    fig.tight_layout()
    save_figure(fig, out_dir, "paths_all")
    written.append("paths_all.png")

    fig = Figure(figsize=(8.0, 3.5))
    ax = fig.subplots()
    plot_activation(ax, {n: c["H"].to_numpy(float) for n, c in controls.items()})
    fig.tight_layout()
    save_figure(fig, out_dir, "activation")
    written.append("activation.png")

    if variables_run is None:
        variables_run = next((n for n in names if paper_scenario(n) == "C"), names[0])
    if variables_run in controls:
        fig = Figure(figsize=(8.0, 4.0))
        ax = fig.subplots()
        plot_variables(ax, controls[variables_run], variables_run)
        fig.tight_layout()
        stem = f"variables_{re.sub(r'[^A-Za-z0-9_.-]', '_', variables_run)}"
        save_figure(fig, out_dir, stem)
        written.append(f"{stem}.png")
    else:
        log.warning("no run %r: Fig. 6 (variables) not drawn", variables_run)

    fig = Figure(figsize=(8.0, 3.5))
    ax = fig.subplots()
    plot_image_error(ax, dict(controls), tau_px=tau_px)
    fig.tight_layout()
    save_figure(fig, out_dir, "image_error")
    written.append("image_error.png")

    fig = Figure(figsize=(8.0, 3.5))
    ax = fig.subplots()
    plot_key_index(
        ax, {n: c["key_index"].to_numpy(float) for n, c in controls.items()}, n_keys=n_keys
    )
    fig.tight_layout()
    save_figure(fig, out_dir, "key_index")
    written.append("key_index.png")
    return written
