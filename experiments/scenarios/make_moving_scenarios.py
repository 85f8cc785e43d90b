"""Write the moving-obstacle scenarios into ``datasets/scenarios/moving/``.

Each scenario puts one obstacle that moves (``vortexnav.world.motion``) on the taught path of
``datasets/worlds/paper.toml`` (driven counter-clockwise from s = 0 at v_hat = 2 m/s; the robot
is 0.6 m wide and 1.0 m long), triggered by the robot's distance so that it meets the robot:

- ``crossing``: a pedestrian (0.5 x 0.5 m) crosses the path at s = 14 m from 4 m on its right to
  4 m on its left at 1.0 m/s, starting when R is 8 m of path before the crossing point (the
  pedestrian reaches the path when the robot, at 2 m/s, does);
- ``head-on``: a walker (0.5 x 0.5 m) comes along the path toward the robot at 1.2 m/s from
  s = 26 m to s = 12 m, starting when R is within 10 m of it;
- ``overtake``: a slow cart (0.9 x 0.9 m) goes along the path at 0.8 m/s (v_hat is 2 m/s) from
  s = 8 m to s = 40 m, starting when R is within 5 m of it: the robot comes up behind it;
- ``crossing-box``: a static box on the path at s = 7 m (scenario A's purple) and a pedestrian
  crossing at s = 11 m from the left (inside the loop) at 1.0 m/s, there when the robot has
  gone round the box.

The triggers place the meeting for the robot at its desired speed (no avoidance); they are not
tuned to any avoidance's outcome.

    python -m experiments.scenarios.make_moving_scenarios
"""

from __future__ import annotations

import math

from experiments import ROOT
from vortexnav.world import load_world

OUT = ROOT / "datasets" / "scenarios" / "moving"
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
V_ROBOT = 2.0  # the paper's v_hat [m/s]
PEDESTRIAN = (0.5, 0.5, 1.7)
PED_COLOR = (0.85, 0.2, 0.2)
CART = (0.9, 0.9, 1.0)
CART_COLOR = (0.2, 0.3, 0.8)


def _lateral(path, s: float, lateral: float) -> tuple[float, float]:
    """The point ``lateral`` m to the left of the path at arc length ``s``."""
    x, y, th = path.pose_at(s)
    return x - lateral * math.sin(th), y + lateral * math.cos(th)


def _fmt(v: float) -> str:
    return f"{v:.3f}"


def _pt(p) -> str:
    return f"[{_fmt(p[0])}, {_fmt(p[1])}]"


def _crossing(path, name: str, s_cross: float, side: float, speed: float) -> list[str]:
    """A pedestrian crossing the path at ``s_cross`` from ``side`` (4 or -4 m: left or right)
    to the other side, triggered so that it reaches the path when R does at ``V_ROBOT``."""
    start, end = _lateral(path, s_cross, side), _lateral(path, s_cross, -side)
    lead = abs(side) / speed  # time to reach the path [s]
    x, y, _ = path.pose_at(s_cross - V_ROBOT * lead)  # where R is then
    trigger = math.hypot(start[0] - x, start[1] - y)
    where = "left" if side > 0 else "right"
    return [
        "[[obstacles]]",
        f'name = "{name}"   # crosses at s = {s_cross:g} m from {abs(side):g} m {where} of '
        f"the path, {speed:g} m/s",
        f"center = {_pt(start)}",
        f"size = [{PEDESTRIAN[0]}, {PEDESTRIAN[1]}, {PEDESTRIAN[2]}]",
        f"color = [{PED_COLOR[0]}, {PED_COLOR[1]}, {PED_COLOR[2]}]",
        f"waypoints = [{_pt(end)}]",
        f"speed_mps = {speed:g}",
        f"trigger_distance_m = {trigger:.2f}   # R at s = {s_cross - V_ROBOT * lead:g} m",
    ]


def _along(path, name: str, s0: float, s1: float, speed: float, size, color, trigger) -> list:
    """An obstacle going along the path from ``s0`` to ``s1`` (backwards when s1 < s0),
    through the path's points every metre."""
    n = max(1, round(abs(s1 - s0)))
    pts = [path.pose_at(s0 + (s1 - s0) * k / n)[:2] for k in range(1, n + 1)]
    way = ",\n    ".join(_pt(p) for p in pts)
    return [
        "[[obstacles]]",
        f'name = "{name}"   # along the path from s = {s0:g} m to s = {s1:g} m at {speed:g} m/s',
        f"center = {_pt(path.pose_at(s0)[:2])}",
        f"size = [{size[0]}, {size[1]}, {size[2]}]",
        f"color = [{color[0]}, {color[1]}, {color[2]}]",
        f"waypoints = [\n    {way},\n]",
        f"speed_mps = {speed:g}",
        'end = "stop"',
        f"trigger_distance_m = {trigger:g}",
    ]


def _static_box(path) -> list[str]:
    """Scenario A's purple box: s = 7 m, 0.1 m left of the path, 30 deg to it."""
    x, y, th = path.pose_at(7.0)
    cx, cy = x - 0.1 * math.sin(th), y + 0.1 * math.cos(th)
    return [
        "[[obstacles]]",
        'name = "purple"   # static: s = 7.0 m, +0.10 m left of the path, +30 deg to it',
        f"center = {_pt((cx, cy))}",
        "size = [1.4, 0.3, 1]",
        f"yaw_deg = {math.degrees(th) + 30.0:.2f}",
        "color = [0.5, 0, 0.5]",
    ]


def scenarios(path) -> dict[str, tuple[str, list[str]]]:
    """name -> (description, the obstacle lines)."""
    return {
        "crossing": (
            "a pedestrian crosses the path at s = 14 m from its right, 1.0 m/s",
            _crossing(path, "pedestrian", 14.0, -4.0, 1.0),
        ),
        "head-on": (
            "a walker comes along the path toward the robot, s = 26 -> 12 m at 1.2 m/s",
            _along(path, "walker", 26.0, 12.0, 1.2, PEDESTRIAN, PED_COLOR, 10.0),
        ),
        "overtake": (
            "a slow cart ahead on the path, s = 8 -> 40 m at 0.8 m/s (the robot: 2 m/s)",
            _along(path, "cart", 8.0, 40.0, 0.8, CART, CART_COLOR, 5.0),
        ),
        "crossing-box": (
            "scenario A's purple box at s = 7 m, then a pedestrian crossing at s = 11 m "
            "from the left, 1.0 m/s",
            [*_static_box(path), "", *_crossing(path, "pedestrian", 11.0, 4.0, 1.0)],
        ),
    }


def main() -> None:
    path = load_world(WORLD).path
    OUT.mkdir(parents=True, exist_ok=True)
    for name, (desc, lines) in scenarios(path).items():
        text = "\n".join(
            [
                f"# Moving obstacles '{name}': {desc}.",
                "# Generated by make_moving_scenarios.py (placed relative to the path; the",
                "# trigger starts the motion when the robot's R comes within that distance).",
                f'name = "{name}"',
                f'description = "{desc}"',
                'world = "../../worlds/paper.toml"',
                "",
                *lines,
                "",
            ]
        )
        (OUT / f"{name}.toml").write_text(text)
        print(f"wrote {OUT / name}.toml")


if __name__ == "__main__":
    main()
