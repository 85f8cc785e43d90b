"""Random moving-obstacle scenarios on the taught path (``kind = "moving"`` of the sweeps'
``[random_obstacles]``).

Each draw is a scenario of the usual format: ``[[obstacles]]`` entries with ``center``,
``size``, ``waypoints``, ``speed_mps`` and ``trigger_distance_m``
(:mod:`vortexnav.world.motion`), so a drawn scenario is one a user could write by hand. The
draws are timed for a robot whose reference point R progresses along the taught loop from
s = 0 at ``progress_mps`` (by default its desired speed v_hat, the default parameters' 2 m/s;
without avoidance the replay's v is v_hat throughout, but R runs about 0.4 m inside the
paper world's counter-clockwise loop and so progresses along it at about 2.07 m/s, the rate
``sweeps/moving-study.toml`` gives), so that each draw threatens it. Per draw, its ``kind`` (one of
``moving_kinds``, uniformly):

- ``crossing``: a pedestrian (0.5 x 0.5 x 1.7 m) crosses the path at a point drawn along the
  loop (outside its first and last ``END_MARGIN_M``), from ``cross_from_m`` metres on a random
  side to as far on the other, at ``speed_mps``, its line within 30 deg of the path's normal; its
  trigger distance is the one at which it reaches the path ``timing_s`` seconds after R does (a
  band around 0: the crossing point is reached by both at about the same time).
- ``head-on``: a walker on the path (lateral offset within 0.2 m) walks back along it towards
  the robot at ``speed_mps``, over 10-16 m, starting when R is within ``head_on_trigger_m``.
- ``overtake``: a slow vehicle (0.9 x 0.9 x 1.0 m) on the path (within 0.2 m) goes forward
  along it at ``vehicle_speed_mps`` (below v_hat) for up to 25 m, starting when R is within
  ``overtake_trigger_m``: the robot comes up behind it.
- ``crossing-box``: a static box on the path (extents ``size_x`` x ``size_y`` x ``size_z``,
  centre ``offset_m`` from the path, 90 +- 45 deg to it) and a pedestrian crossing 3-6 m after
  it, timed as a ``crossing`` for a robot driving the path (the detour around the box delays a
  robot that avoids it).

A draw is redrawn (same stream, up to ``MAX_TRIES``) when its trigger would fire before R is
1 m along the loop or earlier than planned (R passing near the obstacle on another part of the
loop), when a pedestrian's start or end lies within 1.5 m of the path (it would block the path
while standing), or when a crossing line passes through the static box. The draws are not
checked against any avoidance's outcome.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from vortexnav.errors import ConfigError

__all__ = [
    "MOVING_KINDS",
    "MovingObstacle",
    "moving_layouts",
    "moving_scenario_text",
    "scenario_kind",
]

MOVING_KINDS = ("crossing", "head-on", "overtake", "crossing-box")
"""The kinds of moving draws."""
END_MARGIN_M = 5.0  # no crossing point or box in the first or last 5 m of the loop
MAX_TRIES = 50
PEDESTRIAN = (0.5, 0.5, 1.7)
PEDESTRIAN_COLOR = (0.85, 0.2, 0.2)
VEHICLE = (0.9, 0.9, 1.0)
VEHICLE_COLOR = (0.2, 0.3, 0.8)
BOX_COLOR = (0.5, 0.0, 0.5)
CLEAR_OF_PATH_M = 1.5  # a pedestrian's start and end are at least this far from the path


@dataclass(frozen=True)
class MovingObstacle:
    """One obstacle of a draw (a ``[[obstacles]]`` entry).

    Attributes:
        name: its name; center: (x, y) where it stands before it moves [m];
        size: (sx, sy, sz) [m]; yaw_deg: [deg]; color: RGB in [0, 1];
        waypoints: (x, y) points it goes through after ``center`` [m] (empty: static);
        speed_mps: its speed on every leg [m/s] (0 when static);
        trigger_distance_m: it starts when R is this near its centre [m] (0: static);
        note: a comment for the scenario file (how it was drawn).
    """

    name: str
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw_deg: float
    color: tuple[float, float, float]
    waypoints: tuple[tuple[float, float], ...] = ()
    speed_mps: float = 0.0
    trigger_distance_m: float = 0.0
    note: str = ""


def _left(path, s: float, lateral: float) -> np.ndarray:
    """The point ``lateral`` m left of the path at arc length ``s`` [m]."""
    x, y, th = path.pose_at(s % path.length)
    return np.array([x - lateral * math.sin(th), y + lateral * math.cos(th)])


def _first_within(path, point: np.ndarray, d: float) -> float:
    """The first arc length [m] (path samples, from s = 0) at which R is within ``d`` of
    ``point`` (inf: never)."""
    pts = np.asarray(path.points, dtype=float)
    near = np.flatnonzero(np.hypot(*(pts - point).T) <= d)
    return float(near[0] * path.length / len(pts)) if len(near) else math.inf


def _path_distance(path, point: np.ndarray) -> float:
    pts = np.asarray(path.points, dtype=float)
    return float(np.hypot(*(pts - point).T).min())


def _trigger_ok(path, center: np.ndarray, d: float, s_trigger: float) -> bool:
    """Whether R first comes within ``d`` of ``center`` at about ``s_trigger`` (at least 1 m
    along the loop, not more than 0.5 m of path earlier)."""
    return s_trigger >= 1.0 and _first_within(path, center, d) >= s_trigger - 0.5


def _crossing(path, ro, rng, v_hat: float, s: float | None = None) -> MovingObstacle | None:
    """A pedestrian crossing the path at ``s`` (drawn when None); None: redraw."""
    if s is None:
        s = rng.uniform(END_MARGIN_M, path.length - END_MARGIN_M)
    side = float(rng.choice([-1.0, 1.0]))
    dist = rng.uniform(*ro.cross_from_m)
    angle = math.radians(rng.uniform(-30.0, 30.0))
    u = rng.uniform(*ro.speed_mps)
    late = rng.uniform(*ro.timing_s)
    x, y, th = path.pose_at(s)
    normal = np.array([-math.sin(th), math.cos(th)]) * side  # towards the start side
    c, si = math.cos(angle), math.sin(angle)
    towards = np.array([c * normal[0] - si * normal[1], si * normal[0] + c * normal[1]])
    start, end = np.array([x, y]) + dist * towards, np.array([x, y]) - dist * towards
    s_trigger = s + v_hat * (late - dist / u)  # where R is when it must start
    if s_trigger < 1.0 or min(_path_distance(path, p) for p in (start, end)) < CLEAR_OF_PATH_M:
        return None
    d = float(np.hypot(*(start - _left(path, s_trigger, 0.0))))
    if not _trigger_ok(path, start, d, s_trigger):
        return None
    where = "left" if side > 0 else "right"
    note = (f"a pedestrian crosses at s = {s:.2f} m from {dist:.2f} m {where}, {u:.2f} m/s, "
            f"reaches the path {late:+.2f} s after R")  # fmt: skip
    return MovingObstacle(
        "pedestrian", (float(start[0]), float(start[1])), PEDESTRIAN, 0.0, PEDESTRIAN_COLOR,
        ((float(end[0]), float(end[1])),), float(u), d, note,
    )  # fmt: skip


def _along(path, rng, s0: float, length: float) -> tuple:
    """(centre, waypoints every metre) of an obstacle going ``length`` m along the path from
    ``s0`` (backwards when negative), at a lateral offset within 0.2 m."""
    lateral = rng.uniform(-0.2, 0.2)
    n = max(1, round(abs(length)))
    pts = [_left(path, s0 + length * k / n, lateral) for k in range(n + 1)]
    way = tuple((float(p[0]), float(p[1])) for p in pts[1:])
    return (float(pts[0][0]), float(pts[0][1])), way, lateral


def _head_on(path, ro, rng, v_hat: float) -> list[MovingObstacle] | None:
    length = rng.uniform(10.0, 16.0)
    s0 = rng.uniform(END_MARGIN_M + 13.0, path.length - END_MARGIN_M)
    u = rng.uniform(*ro.speed_mps)
    d = rng.uniform(*ro.head_on_trigger_m)
    centre, way, lateral = _along(path, rng, s0, -length)
    if not _trigger_ok(path, np.array(centre), d, s0 - d):
        return None
    note = (f"a walker from s = {s0:.2f} m ({lateral:+.2f} m) back {length:.1f} m, {u:.2f} m/s, "
            f"trigger {d:.2f} m")  # fmt: skip
    return [MovingObstacle("walker", centre, PEDESTRIAN, 0.0, PEDESTRIAN_COLOR, way, u, d, note)]


def _overtake(path, ro, rng, v_hat: float) -> list[MovingObstacle] | None:
    s0 = rng.uniform(END_MARGIN_M, path.length - END_MARGIN_M - 25.0)
    u = rng.uniform(*ro.vehicle_speed_mps)
    d = rng.uniform(*ro.overtake_trigger_m)
    centre, way, lateral = _along(path, rng, s0, 25.0)
    if not _trigger_ok(path, np.array(centre), d, s0 - d):
        return None
    yaw = math.degrees(path.pose_at(s0)[2])
    note = (f"a vehicle from s = {s0:.2f} m ({lateral:+.2f} m) on 25 m, {u:.2f} m/s, "
            f"trigger {d:.2f} m")  # fmt: skip
    return [MovingObstacle("vehicle", centre, VEHICLE, yaw, VEHICLE_COLOR, way, u, d, note)]


def _crossing_only(path, ro, rng, v_hat: float) -> list[MovingObstacle] | None:
    ped = _crossing(path, ro, rng, v_hat)
    return None if ped is None else [ped]


def _crossing_box(path, ro, rng, v_hat: float) -> list[MovingObstacle] | None:
    from vortexnav.world.files import obstacle_on_path

    s_box = rng.uniform(END_MARGIN_M, path.length - END_MARGIN_M - 6.0)
    size = (rng.uniform(*ro.size_x), rng.uniform(*ro.size_y), rng.uniform(*ro.size_z))
    off = rng.uniform(*ro.offset_m)
    box = obstacle_on_path(path, "box", s_box, size, lateral=off,
                           yaw_to_path_deg=90.0 + rng.uniform(-45.0, 45.0))  # fmt: skip
    ped = _crossing(path, ro, rng, v_hat, s_box + rng.uniform(3.0, 6.0))
    if ped is None:
        return None
    a, b, c = np.array(ped.center), np.array(ped.waypoints[0]), np.array(box.center)
    t = float(np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0))
    if np.hypot(*(a + t * (b - a) - c)) < math.hypot(size[0], size[1]) / 2 + 0.5:
        return None  # the crossing line goes through the box
    note = f"a static box at s = {s_box:.2f} m ({off:+.2f} m)"
    static = MovingObstacle("box", (float(box.center[0]), float(box.center[1])), size,
                            float(box.yaw_deg), BOX_COLOR, note=note)  # fmt: skip
    return [static, ped]


_DRAW = {
    "crossing": _crossing_only,
    "head-on": _head_on,
    "overtake": _overtake,
    "crossing-box": _crossing_box,
}


def moving_layouts(path, ro, v_hat: float = 2.0) -> Iterator[tuple[str, list[MovingObstacle]]]:
    """The ``ro.count`` draws of a ``kind = "moving"`` group from ``ro.start`` on, each as
    (kind, obstacles).

    ``path``: the taught :class:`~vortexnav.world.path.ClosedPath`; ``ro``: the group
    (:class:`~vortexnav.world.layouts.RandomObstacles`); ``v_hat``: R's progress along the
    path [m/s] the crossings are timed for. Draws ``start`` .. ``start + count - 1`` of the
    group's stream, in order (a study split into jobs gives the same draws)."""
    rng = np.random.default_rng(ro.seed)
    kinds = tuple(ro.moving_kinds)
    for i in range(ro.start + ro.count):
        kind = kinds[int(rng.integers(len(kinds)))]
        for _try in range(MAX_TRIES):
            obstacles = _DRAW[kind](path, ro, rng, v_hat)
            if obstacles is not None:
                break
        else:
            raise ConfigError(
                f"random_obstacles {ro.prefix!r}: no {kind} draw that threatens the robot in "
                f"{MAX_TRIES} tries: widen the bands"
            )
        if i >= ro.start:
            yield kind, obstacles


def _entry(ob: MovingObstacle) -> list[str]:
    lines = [
        "[[obstacles]]",
        f'name = "{ob.name}"',
        f"center = [{ob.center[0]:.4f}, {ob.center[1]:.4f}]",
        f"size = [{ob.size[0]:.3f}, {ob.size[1]:.3f}, {ob.size[2]:.3f}]",
        f"yaw_deg = {ob.yaw_deg:.3f}",
        f"color = [{ob.color[0]:g}, {ob.color[1]:g}, {ob.color[2]:g}]",
    ]
    if ob.waypoints:
        way = ", ".join(f"[{x:.4f}, {y:.4f}]" for x, y in ob.waypoints)
        lines += [
            f"waypoints = [{way}]",
            f"speed_mps = {ob.speed_mps:.4f}",
            'end = "stop"',
            f"trigger_distance_m = {ob.trigger_distance_m:.4f}",
        ]
    return lines


def moving_scenario_text(name: str, world: str, kind: str, obstacles: list[MovingObstacle]) -> str:
    """A scenario TOML text (the format users write) of one draw; its ``description`` starts
    with the kind (``"crossing: ..."``)."""
    notes = "; ".join(ob.note for ob in obstacles if ob.note)
    lines = [f"# {notes}", f'name = "{name}"', f'description = "{kind}: {notes}"',
             f'world = "{world}"']  # fmt: skip
    for ob in obstacles:
        lines += ["", *_entry(ob)]
    return "\n".join(lines) + "\n"


def scenario_kind(description: str) -> str:
    """The kind of a drawn scenario from its ``description`` ("" when not one of
    :data:`MOVING_KINDS`)."""
    head = description.split(":", 1)[0].strip()
    return head if head in MOVING_KINDS else ""
