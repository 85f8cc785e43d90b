"""Teach: drive the taught path once and record everything to MCAP.

The "person driving the robot" is a pure-pursuit path follower on the world's taught path at
v_hat with the camera pan at 0. Every 30 Hz step records the camera image and its ideal
features, the scan, the TF tree, the robot pose and the camera calibration.
"""

from __future__ import annotations

import hashlib
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vortexnav import __version__
from vortexnav.database import FEATURES_TOPIC
from vortexnav.errors import ParameterError

log = logging.getLogger(__name__)

DT_NS_NUM = 1_000_000_000  # t_ns(step) = step * DT_NS_NUM // rate_hz, exact integers


def step_time_ns(step: int, rate_hz: int = 30) -> int:
    """Simulated time of a step [ns]: floor(step * 1e9 / rate), strictly increasing."""
    return step * DT_NS_NUM // rate_hz


def pure_pursuit(x: float, y: float, theta: float, target_xy: np.ndarray, v: float) -> float:
    """Angular velocity [rad/s] steering a unicycle at speed v [m/s] towards target_xy (2,):
    omega = 2 v sin(eta) / L, eta the bearing of the target, L its distance."""
    dx, dy = float(target_xy[0]) - x, float(target_xy[1]) - y
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return 0.0
    eta = math.atan2(dy, dx) - theta
    return 2.0 * v * math.sin(eta) / dist


@dataclass(frozen=True)
class TeachResult:
    path: Path
    steps: int
    length_m: float
    duration_s: float


def world_sha256(world) -> str:
    return hashlib.sha256(world.source_text.encode()).hexdigest()


def record_sensors(rec, sim, t_ns: int, frame, scan) -> None:
    """Write the topics shared by teach and replay for one step."""
    cam = sim.world.camera
    state = sim.state
    rec.image(t_ns, frame.rgb)
    rec.calibration(
        t_ns, width=cam.width, height=cam.height, fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy
    )
    rec.json(
        FEATURES_TOPIC,
        t_ns,
        {
            "ids": [int(i) for i in frame.features.ids],
            "uv_px": np.asarray(frame.features.uv, dtype=float).round(4).ravel().tolist(),
            "XY": np.asarray(frame.features.XY, dtype=float).round(8).ravel().tolist(),
        },
    )
    rec.scan(t_ns, scan.ranges, float(scan.angles[0]), float(scan.angles[-1]))
    rec.transforms(t_ns, sim.transforms())
    rec.pose(t_ns, state.x, state.y, state.theta)


def teach(
    world_path: str | Path,
    out: str | Path,
    *,
    seed: int = 0,
    v_hat: float = 2.0,
    lookahead_m: float = 1.0,
    force: bool = False,
    progress: bool | None = None,
) -> TeachResult:
    """Drive the closed taught path of a world once and record it to ``out`` (MCAP).

    Args:
        world_path: world TOML file.
        out: recording to write (written to a temporary name, renamed when complete).
        seed: recorded in the metadata (the teach drive itself is deterministic).
        v_hat: driving speed [m/s]; lookahead_m: pure-pursuit look-ahead [m].
        force: overwrite an existing ``out``.
        progress: show a progress bar (None: only on a terminal).
    """
    from vortexnav.io.writer import Recorder
    from vortexnav.sim import Simulator
    from vortexnav.world import load_world

    if not (math.isfinite(v_hat) and v_hat > 0):
        raise ParameterError(f"v_hat must be > 0, got {v_hat}")
    if not (math.isfinite(lookahead_m) and lookahead_m > 0):
        raise ParameterError(f"lookahead_m must be > 0, got {lookahead_m}")
    world = load_world(world_path)
    path = world.path
    dt = 1.0 / 30.0
    max_steps = math.ceil(1.5 * path.length / (v_hat * dt)) + 1
    expected = math.ceil(path.length / (v_hat * dt)) + 1
    meta = {
        "stage": "teach",
        "version": __version__,
        "seed": str(seed),
        "v_hat": repr(v_hat),
        "lookahead_m": repr(lookahead_m),
        "rate_hz": "30",
        "world_file": str(world_path),
        "world": world.source_text,
        "world_sha256": world_sha256(world),
        "path_length_m": repr(path.length),
    }
    x0, y0, th0 = path.pose_at(0.0)
    travelled = 0.0
    s_prev = 0.0
    steps = 0
    with (
        Simulator(world) as sim,
        Recorder(out, force=force) as rec,
        tqdm(
            total=expected,
            disable=None if progress is None else not progress,
            desc="teach",
            unit="step",
        ) as bar,
    ):
        sim.reset(x0, y0, th0, 0.0)
        for step in range(max_steps):
            t_ns = step_time_ns(step)
            frame = sim.render()
            scan = sim.scan()
            record_sensors(rec, sim, t_ns, frame, scan)
            steps = step + 1
            bar.update(1)
            state = sim.state
            s_now, _ = path.project(np.array([state.x, state.y]))
            travelled += (s_now - s_prev + path.length / 2) % path.length - path.length / 2
            s_prev = s_now
            if travelled >= path.length - 0.5 * v_hat * dt:
                break
            target = np.asarray(path.pose_at(s_now + lookahead_m)[:2])
            omega = pure_pursuit(state.x, state.y, state.theta, target, v_hat)
            sim.step(v_hat, omega, 0.0, dt)
        else:
            raise ParameterError(f"teach did not close the loop in {max_steps} steps")
        meta["steps"] = str(steps)
        rec.metadata("vortexnav", meta)
    log.info("teach: %d steps, %.1f m, written to %s", steps, path.length, out)
    return TeachResult(Path(out), steps, path.length, steps * dt)
