"""What a replay did around each obstacle, from its ``/control`` table and its scenario (pure).

Attribution rule (which obstacle an activation comes from): the grid of the replay is built from
the scanner's hits, so the evaluation casts the same scanner rays (origin ``mount_forward``
ahead of R, ``n_rays`` over ``fov_deg``, ``range_m``) from every logged pose (x, y, θ, the pose
the step's scan was taken at) against the scenario's boxes, in the plane, and keeps the hits that
fall inside the grid (|x'| ≤ ``grid_lateral``, 0 ≤ z' < ``grid_forward``). Each box's count is
weighed like the grid memory, e^(−j/K) over the current and the K previous steps. A step is
attributed to the box with the largest weighed count (the first in scenario order on a tie);
a step whose grid holds no hit is attributed to none, except an active step (H above the
threshold), which goes to the nearest box within the scanner's reach (a ray that grazes a corner
in pybullet's 3-D cast may miss in ours). An obstacle is *detected* at the first
step with any in-grid hit of its own, and *activates* H on the steps attributed to it with
H > ``h_threshold``.

Moving obstacles are cast where the recording's ``/obstacles`` has them at each step (the
``shifts`` of :func:`analyse_run`); ``s_of_obstacle`` is then where they stood at the start.

The evaluation does not re-run the simulator: it recomputes geometry only. pybullet's rays hit
the boxes' 3-D faces at the scan height, ours hit their footprints: the same for upright boxes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from vortexnav.evaluate.metrics import EvaluationError
from vortexnav.world.geometry import cast_rays, polyline_project, rectangle_corners, to_robot_frame

__all__ = ["Box", "RunBehaviour", "SensorGeometry", "activation_spans", "analyse_run", "grid_hits"]


@dataclass(frozen=True)
class Box:
    """An obstacle footprint: name, (4, 2) world corners."""

    name: str
    corners: np.ndarray

    @classmethod
    def of(cls, obstacle: object) -> Box:
        """From a :class:`vortexnav.world.Obstacle` (or anything with name, center, size, yaw)."""
        name = str(obstacle.name)  # type: ignore[attr-defined]
        center, size = obstacle.center, obstacle.size  # type: ignore[attr-defined]
        return cls(name, rectangle_corners(center, size[:2], float(obstacle.yaw)))  # type: ignore[attr-defined]


@dataclass(frozen=True)
class SensorGeometry:
    """The scanner and grid geometry the replay used (defaults: the paper's, DESIGN.md)."""

    range_m: float = 3.0
    n_rays: int = 181
    fov_deg: float = 180.0
    mount_forward: float = 0.5
    grid_lateral: float = 1.5
    grid_forward: float = 3.5
    K: int = 5

    @property
    def angles(self) -> np.ndarray:
        half = math.radians(self.fov_deg) / 2
        return np.zeros(1) if self.n_rays == 1 else np.linspace(-half, half, self.n_rays)


def grid_hits(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    boxes: Sequence[Box],
    sensor: SensorGeometry,
    shifts: np.ndarray | None = None,
) -> np.ndarray:
    """(n_steps, n_boxes) number of scanner hits of each box that fall inside the grid;
    ``shifts`` (n_steps, n_boxes, 2) [m]: where moving boxes are at each step, as the offset
    of their centre from the scenario's (None: every box where the scenario puts it)."""
    out = np.zeros((len(x), len(boxes)), dtype=int)
    if not boxes:
        return out
    built = [b.corners for b in boxes]
    reach = sensor.range_m + abs(sensor.mount_forward)
    centres0 = np.array([p.mean(axis=0) for p in built])
    radii = np.array([np.hypot(*(p - p.mean(axis=0)).T).max() for p in built])
    for i, (xi, yi, ti) in enumerate(zip(x, y, theta, strict=True)):
        if not (math.isfinite(xi) and math.isfinite(yi) and math.isfinite(ti)):
            continue
        polys, centres = built, centres0
        if shifts is not None:
            polys = [p + d for p, d in zip(built, shifts[i], strict=True)]
            centres = centres0 + shifts[i]
        near = np.hypot(centres[:, 0] - xi, centres[:, 1] - yi) <= reach + radii
        if not near.any():
            continue
        idx = np.flatnonzero(near)
        c, s = math.cos(ti), math.sin(ti)
        origin = np.array([xi + sensor.mount_forward * c, yi + sensor.mount_forward * s])
        which, dist = cast_rays(origin, ti + sensor.angles, sensor.range_m, [polys[k] for k in idx])
        hit = which >= 0
        if not hit.any():
            continue
        ang = ti + sensor.angles[hit]
        pts = origin + dist[hit, None] * np.column_stack((np.cos(ang), np.sin(ang)))
        rob = to_robot_frame(pts, xi, yi, ti)
        inside = (
            (np.abs(rob[:, 0]) <= sensor.grid_lateral)
            & (rob[:, 1] >= 0)
            & (rob[:, 1] < sensor.grid_forward)
        )
        for k in which[hit][inside]:
            out[i, idx[k]] += 1
    return out


def attribute(hits: np.ndarray, K: int) -> np.ndarray:
    """(n_steps,) index of the box each step's grid comes from (-1: no hit), see the module."""
    n, m = hits.shape
    if n == 0 or m == 0:
        return np.full(n, -1, dtype=int)
    weighed = np.zeros((n, m))
    for j in range(min(K, n - 1) + 1):  # a run of n <= K steps has no scan j >= n back
        w = math.exp(-j / K) if K > 0 else 1.0
        weighed[j:] += w * hits[: n - j]
    out = weighed.argmax(axis=1)
    out[weighed.max(axis=1) <= 0] = -1
    return out


def _nearest_fallback(
    owner: np.ndarray,
    active: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    boxes: Sequence[Box],
    sensor: SensorGeometry,
    shifts: np.ndarray | None = None,
) -> np.ndarray:
    """An active step whose grid our rays leave empty (a ray grazing a corner that pybullet's
    3-D ray caught) goes to the nearest box within the scanner's reach, if any."""
    out = owner.copy()
    todo = np.flatnonzero(active & (owner < 0))
    if not len(todo) or not boxes:
        return out
    reach = sensor.range_m + abs(sensor.mount_forward)
    for i in todo:
        off = np.zeros((len(boxes), 2)) if shifts is None else shifts[i]
        d = [
            float(np.hypot(*(b.corners + o - (x[i], y[i])).T).min())
            for b, o in zip(boxes, off, strict=True)
        ]
        k = int(np.argmin(d))
        if d[k] <= reach + 0.1:
            out[i] = k
    return out


@dataclass(frozen=True)
class RunBehaviour:
    """Per obstacle, what the run did (steps are 0-based iterations).

    Attributes:
        names: obstacle names in scenario order.
        attribution: (n,) obstacle index per step (-1: none).
        detected: name -> first step with an in-grid hit (absent: never detected).
        active_steps: name -> the steps attributed to it with H > h_threshold, in order.
        unattributed_active: steps with H > h_threshold that no box explains (should be empty).
        s_of_obstacle: name -> arc length of the box centre on the taught path [m].
        closest_side: name -> "left"/"right": side of the robot the box was on at the closest
            approach (sign of the cross product of the heading with the robot→box vector).
        h_threshold: the H level above which a step counts as active.
    """

    names: tuple[str, ...]
    attribution: np.ndarray
    detected: Mapping[str, int]
    active_steps: Mapping[str, np.ndarray]
    unattributed_active: np.ndarray
    s_of_obstacle: Mapping[str, float]
    closest_side: Mapping[str, str]
    h_threshold: float

    def first_active(self, name: str) -> int | None:
        steps = self.active_steps.get(name)
        return int(steps[0]) if steps is not None and len(steps) else None

    def activation_order(self) -> list[str]:
        firsts = [(self.first_active(n), n) for n in self.names]
        return [n for s, n in sorted((s, n) for s, n in firsts if s is not None)]


def analyse_run(
    control: pd.DataFrame,
    obstacles: Sequence[object],
    *,
    taught_xy: np.ndarray | None = None,
    sensor: SensorGeometry | None = None,
    h_threshold: float = 0.01,
    shifts: np.ndarray | None = None,
) -> RunBehaviour:
    """The :class:`RunBehaviour` of one replay (``obstacles``: Obstacle objects or :class:`Box`;
    ``shifts`` (n_steps, n_boxes, 2) [m]: the moving ones' offsets from their scenario centres
    at each step, read from the recording's ``/obstacles``, or None: none moves)."""
    for col in ("x", "y", "theta", "H"):
        if col not in control.columns:
            raise EvaluationError(f"control table lacks column {col!r}")
    sensor = sensor or SensorGeometry()
    boxes = [o if isinstance(o, Box) else Box.of(o) for o in obstacles]
    names = tuple(b.name for b in boxes)
    x, y, th = (control[c].to_numpy(float) for c in ("x", "y", "theta"))
    h = control["H"].to_numpy(float)
    hits = grid_hits(x, y, th, boxes, sensor, shifts)
    owner = attribute(hits, sensor.K)
    active = h > h_threshold
    owner = _nearest_fallback(owner, active, x, y, boxes, sensor, shifts)
    detected = {
        n: int(np.flatnonzero(hits[:, k])[0]) for k, n in enumerate(names) if hits[:, k].any()
    }
    steps = {n: np.flatnonzero(active & (owner == k)) for k, n in enumerate(names)}
    s_obs: dict[str, float] = {}
    if taught_xy is not None and boxes:
        s, _ = polyline_project(np.array([b.corners.mean(axis=0) for b in boxes]), taught_xy)
        s_obs = {n: float(v) for n, v in zip(names, s, strict=True)}
    side: dict[str, str] = {}
    for k, b in enumerate(boxes):
        c = b.corners.mean(axis=0) + (0.0 if shifts is None else shifts[:, k])  # (2,) or (n, 2)
        c = np.broadcast_to(c, (len(x), 2))
        d = np.hypot(x - c[:, 0], y - c[:, 1])
        if not np.isfinite(d).any():
            continue
        i = int(np.nanargmin(d))
        cross = math.cos(th[i]) * (c[i, 1] - y[i]) - math.sin(th[i]) * (c[i, 0] - x[i])
        side[b.name] = "left" if cross > 0 else "right"
    return RunBehaviour(
        names=names,
        attribution=owner,
        detected=detected,
        active_steps=steps,
        unattributed_active=np.flatnonzero(active & (owner < 0)),
        s_of_obstacle=s_obs,
        closest_side=side,
        h_threshold=h_threshold,
    )


def activation_spans(h: np.ndarray, behaviour: RunBehaviour) -> list[tuple[int, int, str]]:
    """Contiguous runs [start, stop) of H > the behaviour's threshold, each named by the
    obstacle most of its steps are attributed to ("" when none)."""
    mask = np.asarray(h, dtype=float) > behaviour.h_threshold
    if not mask.any():
        return []
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    out = []
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        owners = behaviour.attribution[a:b]
        owners = owners[owners >= 0]
        name = behaviour.names[int(np.bincount(owners).argmax())] if owners.size else ""
        out.append((int(a), int(b), name))
    return out
