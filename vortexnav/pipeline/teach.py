"""Teach: drive the taught path once and record everything to MCAP.

The "person driving the robot" is a pure-pursuit path follower on the world's taught path at
v_hat with the camera pan at 0. Every 30 Hz step records the camera image and its ideal
features, the scan, the TF tree, the robot pose and the camera calibration.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vortexnav import __version__
from vortexnav.core.clock import rate_hz, step_time_ns
from vortexnav.errors import ParameterError
from vortexnav.nav.types import Command, Pose2D
from vortexnav.params import Params
from vortexnav.progress import Progress, ProgressMode

log = logging.getLogger(__name__)

TEACH_FEATURE_DECIMALS = (4, 8)
"""``/camera/features`` of a teach recording: pixels rounded to 1e-4 px, normalized coordinates to
1e-8 (the key images of a database hold these values)."""
DEFAULT_DT = Params().dt  # the sensor period of the paper (30 Hz) [s]


def pure_pursuit(x: float, y: float, theta: float, target_xy: np.ndarray, v: float) -> float:
    """Angular velocity [rad/s] steering a unicycle at speed v [m/s] towards target_xy (2,):
    omega = 2 v sin(eta) / L, eta the bearing of the target, L its distance."""
    dx, dy = float(target_xy[0]) - x, float(target_xy[1]) - y
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return 0.0
    eta = math.atan2(dy, dx) - theta
    return 2.0 * v * math.sin(eta) / dist


def recorded_frame(obs, jpeg: bytes | None = None):
    """The :class:`vortexnav.pipeline.build_db.Frame` that
    :func:`vortexnav.pipeline.build_db.read_frames` reads back from the teach recording of
    observation ``obs``: the features rounded as the logger records them
    (``TEACH_FEATURE_DECIMALS``; JSON floats read back exactly), the heading through the pose
    message's quaternion (theta = 2 atan2(q_z, q_w)), the image's JPEG bytes as the recorder stores
    them. Equal to the read-back frame bit for bit (tests/test_teach_memory.py)."""
    from vortexnav.io import messages
    from vortexnav.pipeline.build_db import Frame

    f = obs.features
    uv = np.asarray(f.uv, dtype=float).round(TEACH_FEATURE_DECIMALS[0]).reshape(-1, 2)
    XY = np.asarray(f.XY, dtype=float).round(TEACH_FEATURE_DECIMALS[1]).reshape(-1, 2)
    ids = np.asarray([int(i) for i in f.ids], dtype=np.int64).reshape(-1)
    if jpeg is None:
        jpeg = obs.image_jpeg
    if jpeg is None:
        jpeg = messages.compressed_image(obs.t_ns, obs.image).data
    h = 0.5 * float(obs.pose.theta)  # the quaternion of messages.yaw_quaternion
    theta = 2.0 * np.arctan2(math.sin(h), math.cos(h))
    xy_theta = (float(obs.pose.x), float(obs.pose.y), float(theta))
    return Frame(obs.t_ns, ids, uv, XY, bytes(jpeg), xy_theta)


@dataclass(frozen=True)
class TeachResult:
    path: Path
    steps: int
    length_m: float
    duration_s: float
    metadata: dict | None = None
    """the recording's ``vortexnav`` metadata record"""
    camera: dict | None = None
    """the recorded calibration as build-db reads it: width, height, fx, fy, cx, cy"""


def teach(
    world_path: str | Path,
    out: str | Path,
    *,
    seed: int = 0,
    v_hat: float = 2.0,
    lookahead_m: float = 1.0,
    dt: float = DEFAULT_DT,
    force: bool = False,
    progress: ProgressMode | bool | None = None,
    vision: str = "rendered",
    log_level: str = "full",
    frames: list | None = None,
    key_frames=None,
    odom_drift=None,
    renderer: str | None = None,
) -> TeachResult:
    """Drive the closed taught path of a world once and record it to ``out`` (MCAP).

    Args:
        world_path: world TOML file.
        out: recording to write (written to a temporary name, renamed when complete).
        seed: recorded in the metadata (the teach drive itself is deterministic).
        v_hat: driving speed [m/s]; lookahead_m: pure-pursuit look-ahead [m].
        dt: sensor and control period [s] (30 Hz by default); step k is at
            :func:`vortexnav.core.clock.step_time_ns` (k, dt).
        force: overwrite an existing ``out``.
        progress: see :mod:`vortexnav.progress` (None: a bar on a terminal, else log lines).
        vision: ``"rendered"`` (the default) or ``"analytic"`` (features from geometry, images at
            ``DEFAULT_IMAGE_RATE_HZ``: :class:`vortexnav.nav.platform.SimPlatform`).
        log_level: ``"full"`` (the default: every sensor topic) or ``"light"`` (``/robot/pose``
            and the metadata: a drive whose database is built from ``frames``, as sweeps do).
        frames: a list to append, per step, the :class:`vortexnav.pipeline.build_db.Frame` that
            :func:`vortexnav.pipeline.build_db.read_frames` would read back from the full
            recording (:func:`recorded_frame`), for ``build_database_from_frames``.
        key_frames: with ``frames``, analytic vision and the light log only: a function of the
            frames (at the end of the drive) returning the indices of the key images, whose
            images are then rendered after the drive, in the state of the step that would have
            rendered each (the same bytes); the other frames hold empty JPEG bytes.
        renderer: draw the frames with this renderer instead of the world's ``[camera]
            renderer`` (:meth:`vortexnav.world.World.drawn_by`; recorded in the metadata).
    """
    from vortexnav.io.writer import Recorder
    from vortexnav.nav.logger import RunLogger
    from vortexnav.nav.platform import SimPlatform
    from vortexnav.vision.threads import loop_threads
    from vortexnav.world.files import load_world

    _check_teach_options(v_hat, lookahead_m, dt, vision, log_level, frames, key_frames)
    defer = key_frames is not None
    world = load_world(world_path).drawn_by(renderer)
    path = world.path
    meta = _teach_metadata(world, world_path, seed, v_hat, lookahead_m, dt, vision, log_level)
    meta |= {"renderer": renderer} if renderer is not None else {}
    odometry = _odometry(odom_drift, seed, meta)
    slots: list[int] = []  # with key_frames: each frame's image period
    with (
        SimPlatform(
            world,
            pose=path.pose_at(0.0),
            vision=vision,
            scan=log_level == "full",
            defer_images=defer,
        ) as platform,
        Recorder(out, force=force, inputs=(world_path,)) as rec,
        Progress(math.ceil(path.length / (v_hat * dt)) + 1, "teach", "steps", progress) as bar,
    ):
        logger = RunLogger([rec], dt=dt, feature_decimals=TEACH_FEATURE_DECIMALS, level=log_level)
        with loop_threads(vision != "analytic"):  # OpenCV on this thread: the same bytes
            steps = _follow_path(
                platform, logger, bar, path, (v_hat, lookahead_m, dt), frames,
                slots if defer else None, odometry,
            )  # fmt: skip
        if defer:
            _render_key_images(platform, frames, slots, key_frames)
        meta["steps"] = str(steps)
        logger.metadata("vortexnav", meta)
    log.info("teach: %d steps, %.1f m, written to %s", steps, path.length, out)
    camera = _camera_dict(world.camera)
    return TeachResult(Path(out), steps, path.length, steps * dt, dict(meta), camera)


def _odometry(odom_drift, seed: int, meta: dict):
    """The drifting odometry of an active ``odom_drift`` (recorded in ``meta``), else None."""
    if odom_drift is None or not odom_drift.active:
        return None
    from vortexnav.nav.noise import DriftingOdometry

    meta["odom_drift"] = json.dumps(odom_drift.to_dict(), sort_keys=True)
    return DriftingOdometry(odom_drift, np.random.default_rng(seed))


def _odometry_obs(obs, pose: Pose2D):
    """``obs`` as a robot with a drifting odometry records it: ``pose`` (its dead reckoning)
    as the pose and as the ``/tf`` world -> base_link edge (the other edges as they are)."""
    edges = obs.transforms
    if edges is not None:
        base = np.array([pose.x, pose.y, 0.0])
        quat = np.array([0.0, 0.0, math.sin(pose.theta / 2), math.cos(pose.theta / 2)])
        edges = [
            (p, c, base, quat) if (p, c) == ("world", "base_link") else (p, c, t, q)
            for p, c, t, q in edges
        ]
    return dataclasses.replace(obs, pose=pose, transforms=edges)


def _check_teach_options(v_hat, lookahead_m, dt, vision, log_level, frames, key_frames) -> None:
    """Raise :class:`ParameterError` for options :func:`teach` cannot run with."""
    from vortexnav.nav.logger import LOG_LEVELS

    if not (math.isfinite(v_hat) and v_hat > 0):
        raise ParameterError(f"v_hat must be > 0, got {v_hat}")
    if not (math.isfinite(lookahead_m) and lookahead_m > 0):
        raise ParameterError(f"lookahead_m must be > 0, got {lookahead_m}")
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be > 0, got {dt}")
    if log_level not in LOG_LEVELS:
        raise ParameterError(f"log_level must be one of {', '.join(LOG_LEVELS)}, got {log_level!r}")
    if key_frames is not None and (frames is None or vision != "analytic" or log_level != "light"):
        raise ParameterError("key_frames needs frames, analytic vision and the light log level")
    if v_hat * dt > lookahead_m:  # the follower must not overrun its look-ahead in one step
        raise ParameterError(f"v_hat must be <= {lookahead_m / dt:g} m/s, got {v_hat}")


def _teach_metadata(world, world_path, seed, v_hat, lookahead_m, dt, vision, log_level) -> dict:
    """The ``vortexnav`` metadata record of a teach recording, before ``steps`` is added."""
    meta = {
        "stage": "teach",
        "version": __version__,
        "seed": str(seed),
        "v_hat": repr(v_hat),
        "lookahead_m": repr(lookahead_m),
        "rate_hz": rate_hz(dt),
        "world_file": str(world_path),
        "world": world.source_text,
        "world_sha256": world.sha256,
        "path_length_m": repr(world.path.length),
    }
    if vision != "rendered":
        meta["vision"] = vision
    if log_level != "full":
        meta["log"] = log_level
    return meta


def _follow_path(platform, logger, bar, path, drive, frames, slots, odometry=None) -> int:
    """The person driving the robot: pure pursuit on ``path`` at ``v_hat``, once around
    (``drive`` = (v_hat, lookahead_m, dt)), logging each step's sensors (and appending its
    frame to ``frames``, with empty JPEG bytes and its image period in ``slots`` when ``slots``
    is given; with ``odometry``, a :class:`vortexnav.nav.noise.DriftingOdometry`, the pose
    logged is its dead reckoning, the one driven on the true one); the number of steps."""
    v_hat, lookahead_m, dt = drive
    max_steps = math.ceil(1.5 * path.length / (v_hat * dt)) + 1
    travelled = 0.0
    s_prev = 0.0
    for step in range(max_steps):
        obs = true_obs = platform.observe(step_time_ns(step, dt))
        if odometry is not None:
            obs = _odometry_obs(obs, Pose2D(*odometry.update(*obs.pose)))
        logger.sensors(obs)
        if odometry is not None:
            logger.ground_truth(true_obs.t_ns, true_obs.pose)
        if slots is not None:
            frames.append(recorded_frame(obs, b""))
            slots.append(platform.image_slot)
        elif frames is not None:
            frames.append(recorded_frame(obs))
        bar.update(1)
        obs = true_obs
        s_now, _ = path.project(np.array([obs.pose.x, obs.pose.y]))
        travelled += (s_now - s_prev + path.length / 2) % path.length - path.length / 2
        s_prev = s_now
        if travelled >= path.length - 0.5 * v_hat * dt:
            return step + 1
        target = np.asarray(path.pose_at(s_now + lookahead_m)[:2])
        omega = pure_pursuit(obs.pose.x, obs.pose.y, obs.pose.theta, target, v_hat)
        platform.act(Command(v_hat, omega, 0.0), dt)
    raise ParameterError(f"teach did not close the loop in {max_steps} steps")


def _render_key_images(platform, frames: list, slots: list[int], key_frames) -> None:
    """Render the images of the frames ``key_frames`` picks, after the drive, each in the state
    of the step that would have rendered it (the same bytes), into ``frames``."""
    rendered: dict[int, bytes] = {}
    for i in key_frames(frames):
        k = slots[i]
        if k not in rendered:
            rendered[k] = platform.render_slot(k)
        frames[i] = dataclasses.replace(frames[i], jpeg=rendered[k])


def _camera_dict(cam) -> dict:
    """The recorded calibration as build-db reads it: width, height, fx, fy, cx, cy."""
    return {
        "width": int(cam.width),
        "height": int(cam.height),
        "fx": float(cam.fx),
        "fy": float(cam.fy),
        "cx": float(cam.cx),
        "cy": float(cam.cy),
    }


def teach_database(
    world_path: str | Path,
    teach_file: str | Path,
    db_dir: str | Path,
    *,
    vision: str = "rendered",
    force: bool = False,
    renderer: str | None = None,
):
    """Teach a world with a light recording and build its ideal-feature database from the
    drive's frames in memory (the sweeps' teach of each feature draw): the key images of
    ``teach`` + ``build_database`` on a full recording, without writing and reading back its
    sensor topics (``renderer``: :func:`teach`'s). ``teach_file`` holds ``/robot/pose`` and
    the metadata. Returns the
    :class:`vortexnav.database.store.Database`."""
    from vortexnav.database.store import SelectionRule
    from vortexnav.pipeline.build_db import build_database_from_frames, select_keys

    frames: list = []
    rule = SelectionRule()
    keys: list[int] = []

    def key_frames(frames: list) -> list[int]:
        keys.extend(select_keys(frames, rule))
        return keys

    tr = teach(
        world_path, teach_file, progress=False, force=force, vision=vision, log_level="light",
        frames=frames, key_frames=key_frames if vision == "analytic" else None,
        renderer=renderer,
    )  # fmt: skip
    return build_database_from_frames(
        teach_file, frames, tr.camera, tr.metadata, db_dir, rule=rule, force=force,
        keys=keys or None,
    )  # fmt: skip
