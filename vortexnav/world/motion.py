"""How a scenario obstacle moves: a pure function of time (numpy only, no simulator).

An obstacle with a :class:`Motion` translates (its yaw never changes) from its ``center``:

- **constant velocity** ``velocity`` (vx, vy) [m/s]: at ``center + velocity * tau``;
- **waypoints** with speeds: from ``center`` to each waypoint in turn along straight legs, leg
  ``i`` at ``speeds[i]`` [m/s] (> 0); at the end it stops on the last waypoint (``end =
  "stop"``) or goes back to ``center`` along one more leg and starts again (``end = "loop"``,
  whose closing leg has its own speed, the last of ``speeds``).

``tau`` is the time since the obstacle started moving [s]: it starts at ``t = 0`` unless it has a
trigger (``trigger_distance_m``: it starts at the first instant the robot's reference point R is
within that distance of the obstacle's centre, decided by whoever simulates the robot). Before
it starts, it stands at ``center`` with zero velocity.

Everything here is a closed form of ``tau``: the same times give the same positions, bit for
bit, whatever order they are asked in (no integration).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vortexnav.errors import ConfigError

__all__ = ["MOTION_ENDS", "Motion", "motion_state", "motion_track"]

MOTION_ENDS = ("stop", "loop")
"""What an obstacle moving along waypoints does after the last one."""


def _finite(values: Sequence[float], what: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ConfigError(f"motion: {what}: expected numbers, got {values!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise ConfigError(f"motion: {what}: values must be finite, got {values!r}")
    return out


@dataclass(frozen=True)
class Motion:
    """The motion of one obstacle (see the module docstring).

    Attributes:
        velocity: (vx, vy) [m/s] of a constant-velocity motion, or None (waypoints).
        waypoints: (x, y) [m] points visited in order after the obstacle's centre (empty with
            ``velocity``).
        speeds: [m/s] (> 0) one per leg: ``len(waypoints)`` legs, plus the closing leg back to
            the centre with ``end = "loop"``.
        end: ``"stop"`` or ``"loop"`` (waypoints only).
        trigger_distance_m: start when R comes within this distance [m] of the obstacle's
            centre (> 0), or None to start at t = 0.
    """

    velocity: tuple[float, float] | None = None
    waypoints: tuple[tuple[float, float], ...] = ()
    speeds: tuple[float, ...] = ()
    end: str = "stop"
    trigger_distance_m: float | None = None

    def __post_init__(self) -> None:
        if self.velocity is not None:
            vel = _finite(self.velocity, "velocity")
            if len(vel) != 2:
                raise ConfigError(f"motion: velocity: expected 2 numbers, got {len(vel)}")
            object.__setattr__(self, "velocity", vel)
            if self.waypoints or self.speeds:
                raise ConfigError("motion: give either a velocity or waypoints with speeds")
        wps = tuple(_finite(w, f"waypoints[{i}]") for i, w in enumerate(self.waypoints))
        if any(len(w) != 2 for w in wps):
            raise ConfigError("motion: waypoints: each must be 2 numbers (x, y)")
        object.__setattr__(self, "waypoints", wps)
        speeds = _finite(self.speeds, "speeds")
        object.__setattr__(self, "speeds", speeds)
        if self.end not in MOTION_ENDS:
            raise ConfigError(f"motion: end must be one of {MOTION_ENDS}, got {self.end!r}")
        if self.velocity is None:
            if not wps:
                raise ConfigError("motion: give a velocity or at least one waypoint")
            if len(speeds) != self.n_legs:
                raise ConfigError(
                    f"motion: {self.n_legs} leg(s) need {self.n_legs} speed(s), got {len(speeds)}"
                )
            if min(speeds) <= 0:
                raise ConfigError(f"motion: speeds must be > 0, got {list(speeds)}")
        if self.trigger_distance_m is not None:
            d = float(self.trigger_distance_m)
            if not (math.isfinite(d) and d > 0):
                raise ConfigError(f"motion: trigger_distance_m must be > 0, got {d!r}")
            object.__setattr__(self, "trigger_distance_m", d)

    @property
    def n_legs(self) -> int:
        """Legs of a waypoint motion (one per waypoint, plus the closing leg of a loop)."""
        return len(self.waypoints) + (1 if self.end == "loop" else 0)

    @property
    def triggered(self) -> bool:
        """True when the motion waits for the robot (a trigger distance)."""
        return self.trigger_distance_m is not None


def _legs(motion: Motion, center: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts (n, 2) [m], leg vectors (n, 2) [m], cumulative end times (n,) [s]) of the legs."""
    pts = np.array([tuple(center), *motion.waypoints], dtype=float)
    if motion.end == "loop":
        pts = np.vstack([pts, pts[:1]])
    starts, vec = pts[:-1], np.diff(pts, axis=0)
    durations = np.hypot(vec[:, 0], vec[:, 1]) / np.asarray(motion.speeds, dtype=float)
    return starts, vec, np.cumsum(durations)


def motion_track(
    motion: Motion, center: Sequence[float], t_s: np.ndarray, start_s: float | None = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of an obstacle at times ``t_s`` (n,) [s].

    Args:
        motion: the obstacle's motion.
        center: (x, y) [m] where it stands before it starts (its scenario centre).
        t_s: (n,) times [s] from the run's start.
        start_s: when it starts moving [s] (0 without a trigger), or None: not started (yet).

    Returns:
        (n, 2) positions [m] and (n, 2) velocities [m/s].
    """
    t = np.asarray(t_s, dtype=float).reshape(-1)
    c = np.asarray(center, dtype=float).reshape(2)
    pos = np.broadcast_to(c, (len(t), 2)).copy()
    vel = np.zeros((len(t), 2))
    if start_s is None:
        return pos, vel
    tau = t - float(start_s)
    moving = tau >= 0
    if motion.velocity is not None:
        v = np.asarray(motion.velocity)
        pos[moving] = c + tau[moving, None] * v
        vel[moving] = v
        return pos, vel
    starts, vec, ends = _legs(motion, c)
    total = float(ends[-1])
    if total <= 0:  # every waypoint on the centre: it never leaves
        return pos, vel
    tm = tau[moving]
    if motion.end == "loop":
        tm = np.mod(tm, total)
        done = np.zeros(len(tm), dtype=bool)
    else:
        done = tm >= total
    leg = np.minimum(np.searchsorted(ends, tm, side="right"), len(ends) - 1)
    t0 = np.where(leg > 0, ends[leg - 1], 0.0)
    dur = ends[leg] - t0
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(dur > 0, (tm - t0) / dur, 1.0)
    p = starts[leg] + frac[:, None] * vec[leg]
    v = np.where((dur > 0)[:, None], vec[leg] / np.where(dur > 0, dur, 1.0)[:, None], 0.0)
    p[done] = motion.waypoints[-1]  # exactly the last waypoint
    v[done] = 0.0
    pos[moving], vel[moving] = p, v
    return pos, vel


def motion_state(
    motion: Motion, center: Sequence[float], t_s: float, start_s: float | None = 0.0
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Position (x, y) [m] and velocity (vx, vy) [m/s] at one time ``t_s`` [s] (see
    :func:`motion_track`, whose arithmetic it shares)."""
    pos, vel = motion_track(motion, center, np.array([float(t_s)]), start_s)
    return (float(pos[0, 0]), float(pos[0, 1])), (float(vel[0, 0]), float(vel[0, 1]))
