"""Opt-in variant ``safety-stop``: v_hat ramps down to 0 when the way is not free (Section IV-B).

The paper names it and leaves it out: "in particularly constrained environments, the only way of
avoiding collisions is to set v_hat = 0". This module is that rule, made explicit, for a robot
whose body is a rectangle ahead of R.

The rule, on the current scan's hit points p = (x', z') in the robot frame (x' right, z' forward,
from R) [m]:

- **corridor of a heading** theta (0 forward, positive to the LEFT): the points with
  ``0 < p.d(theta) < length`` and ``|p.n(theta)| < w``, where d = (-sin theta, cos theta) is the
  heading's direction, n = (cos theta, sin theta) its normal, and w = half the robot's width plus
  ``margin_m``. :func:`corridor_distance` is the distance along d to the nearest point of the
  corridor (inf when it is empty).
- **free heading**: a heading of the scan's span (the scanner's field of view, every
  ``heading_step`` rad) whose corridor is empty up to ``free_length_m`` from R.
- **target speed scale** s* in [0, 1]: 0 when no heading is free; otherwise, with the distance
  d0 to the nearest point of the forward corridor (theta = 0) measured from the body's front
  (``front_m`` ahead of R), s* = clip((d0 - stop_m) / (slow_m - stop_m), 0, 1): full speed with
  ``slow_m`` of free way ahead, 0 at ``stop_m``.
- **ramp**: the applied scale s moves toward s* by at most dt / ``down_s`` per step when falling
  and dt / ``up_s`` when rising; the navigator uses v_hat_eff = s v_hat in law (13) (the paper's
  v_hat = 0 when s = 0: the robot then only turns, in place, as (13) commands).
- **turning in place**: at s = 0 the robot turns as (13) commands only if no scan point lies
  within the circle its body sweeps about R (radius: R to the body's front corner, plus
  ``margin_m``); otherwise omega = 0 too (the robot stands still; the camera pan still moves).
- **blocked**: s = 0 for ``blocked_s`` seconds in a row; the replay then stops with stop reason
  ``blocked``.

With no obstacle within ``slow_m`` of the body's front, s = 1 and the command is the paper's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def corridor_distance(points_robot: np.ndarray, headings: np.ndarray, half_width: float):
    """Distance from R along each heading to the nearest point of its corridor [m].

    Args:
        points_robot: (n, 2) scan hit points (x' right, z' forward) [m]; NaN rows are ignored.
        headings: (m,) headings theta [rad], 0 forward, positive to the left.
        half_width: half the corridor's width w [m].

    Returns:
        (m,) distances, +inf where no point lies in the corridor ahead of R.
    """
    pts = np.asarray(points_robot, dtype=float).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    th = np.asarray(headings, dtype=float).reshape(-1)
    if not len(pts):
        return np.full(th.shape, math.inf)
    s, c = np.sin(th)[:, None], np.cos(th)[:, None]
    along = -s * pts[:, 0] + c * pts[:, 1]  # p . d(theta), (m, n)
    across = c * pts[:, 0] + s * pts[:, 1]  # p . n(theta)
    inside = (along > 0) & (np.abs(across) < half_width)
    return np.where(inside, along, math.inf).min(axis=1)


@dataclass(frozen=True)
class SafetySpec:
    """The numbers of the safety stop (lengths [m], times [s], angles [rad]).

    Attributes:
        half_width_m: half the robot's width (0.3 m in the paper world).
        front_m: the body's front ahead of R (0.7 m in the paper world).
        margin_m: added to the half width of every corridor.
        stop_m, slow_m: free way ahead of the body's front at which s* is 0 and 1.
        free_length_m: how far from R a heading's corridor must be empty to be free.
        fov: the headings tried span [-fov/2, fov/2] (the scanner's field of view).
        heading_step: spacing of the headings tried.
        down_s, up_s: time for the scale to ramp from 1 to 0 and from 0 to 1.
        blocked_s: stopped this long in a row -> ``blocked``.
    """

    half_width_m: float = 0.3
    front_m: float = 0.7
    margin_m: float = 0.1
    stop_m: float = 0.3
    slow_m: float = 1.0
    free_length_m: float = 1.6
    fov: float = math.pi
    heading_step: float = math.radians(5.0)
    down_s: float = 0.25
    up_s: float = 1.0
    blocked_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("half_width_m", "front_m", "free_length_m", "fov", "heading_step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"safety: {name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.stop_m < self.slow_m:
            raise ValueError(f"safety: need 0 <= stop_m < slow_m, got {self.stop_m}, {self.slow_m}")
        for name in ("margin_m", "down_s", "up_s", "blocked_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"safety: {name} must be >= 0, got {getattr(self, name)}")

    @classmethod
    def for_robot(cls, robot, scanner=None, **overrides) -> SafetySpec:
        """From a world's robot spec (``body_size``, ``body_offset``) and scanner (``fov``)."""
        length, width = robot.body_size[0], robot.body_size[1]
        values = {
            "half_width_m": width / 2 + abs(robot.body_offset[1]),
            "front_m": robot.body_offset[0] + length / 2,
        }
        if scanner is not None and getattr(scanner, "fov_deg", None):
            values["fov"] = math.radians(scanner.fov_deg)
        values.update(overrides)
        return cls(**values)

    @property
    def sweep_m(self) -> float:
        """Radius of the circle the body sweeps turning in place about R, plus the margin [m]."""
        return math.hypot(self.front_m, self.half_width_m) + self.margin_m

    @property
    def headings(self) -> np.ndarray:
        n = max(1, round(self.fov / 2 / self.heading_step))
        return np.linspace(-self.fov / 2, self.fov / 2, 2 * n + 1)


def nearest_m(points_robot: np.ndarray) -> float:
    """Distance from R to the nearest finite scan point [m] (inf when none)."""
    pts = np.asarray(points_robot, dtype=float).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    return float(np.hypot(pts[:, 0], pts[:, 1]).min()) if len(pts) else math.inf


def target_scale(spec: SafetySpec, points_robot: np.ndarray) -> tuple[float, bool, float]:
    """(s* in [0, 1], whether any heading is free, free way ahead of the body's front [m])."""
    w = spec.half_width_m + spec.margin_m
    dist = corridor_distance(points_robot, spec.headings, w)
    free = bool((dist > spec.free_length_m).any())
    ahead = float(corridor_distance(points_robot, np.zeros(1), w)[0]) - spec.front_m
    if not free:
        return 0.0, False, ahead
    s = (ahead - spec.stop_m) / (spec.slow_m - spec.stop_m)
    return float(min(1.0, max(0.0, s))), True, ahead


class SafetyStop:
    """The ramped speed scale of the safety stop (see the module docstring); one per run."""

    name = "safety-stop"

    def __init__(self, spec: SafetySpec | None = None) -> None:
        self.spec = spec if spec is not None else SafetySpec()
        self.scale = 1.0
        self.stopped_s = 0.0
        self.turn_ok = True

    def update(self, points_robot: np.ndarray, dt: float) -> dict[str, float | bool]:
        """Advance the scale by one step of ``dt`` [s]; returns the ``/control`` fields."""
        sp = self.spec
        target, free, ahead = target_scale(sp, points_robot)
        if target < self.scale:
            step = dt / sp.down_s if sp.down_s > 0 else math.inf
            self.scale = max(target, self.scale - step)
        else:
            step = dt / sp.up_s if sp.up_s > 0 else math.inf
            self.scale = min(target, self.scale + step)
        self.stopped_s = self.stopped_s + dt if self.scale == 0.0 else 0.0
        self.turn_ok = self.scale > 0.0 or nearest_m(points_robot) > sp.sweep_m
        return {
            "safety_scale": self.scale,
            "turn_ok": self.turn_ok,
            "free_heading": free,
            "free_ahead_m": min(ahead, 1e3),
            "blocked": self.stopped_s >= sp.blocked_s,
        }
