"""The run logger: what one run writes, to every sink, at every step.

:class:`RunLogger` owns the ``/control`` record (its fields and their order), the per-step
``/grid`` and ``/vortex``, the throttled topics (``/obstacles`` once a second, or at every step
with the velocities when an obstacle moves; ``/key_image`` once a second and at every switch),
an avoidance's own JSON topics of the step (the obstacle observer's ``/tracks``, at both
levels), the sensor topics and the metadata record. A sink is
anything with the writing methods of :class:`vortexnav.io.writer.Recorder` that the logger
uses (:class:`Sink`): the MCAP recorder, or a live viewer beside it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from vortexnav.io import topics
from vortexnav.nav.choices import LOG_LEVELS
from vortexnav.nav.types import Applied, NavOutput, Observation, ObstacleState

CLEARANCE_LOG_CAP_M = 1e3  # /control min_clearance never exceeds this (JSON-safe)


class Sink(Protocol):
    """The writing methods of :class:`vortexnav.io.writer.Recorder` the logger calls."""

    def image(self, t_ns: int, rgb: np.ndarray | bytes) -> None: ...
    def calibration(self, t_ns: int, **intrinsics: Any) -> None: ...
    def json(self, topic: str, t_ns: int, values: Mapping[str, Any]) -> None: ...
    def scan(self, t_ns: int, ranges: np.ndarray, start: float, end: float) -> None: ...
    def transforms(self, t_ns: int, frames: Sequence) -> None: ...
    def pose(self, t_ns: int, x: float, y: float, theta: float) -> None: ...
    def control(self, t_ns: int, values: Mapping[str, Any]) -> None: ...
    def grid(self, t_ns: int, mu: np.ndarray, *, cell_size: float, lateral: float) -> None: ...
    def vortex(self, t_ns: int, f: Sequence[float], alpha: float, H: float) -> None: ...
    def scene(self, t_ns: int, boxes: Sequence) -> None: ...
    def key_image(self, t_ns: int, rgb: np.ndarray | bytes) -> None: ...
    def metadata(self, name: str, values: Mapping[str, Any]) -> None: ...
    def flush(self) -> None:
        """Optional: called after each batch of a step (see
        :class:`vortexnav.io.background.BackgroundRecorder`)."""


def throttle_steps(dt: float) -> int:
    """Steps per second of simulated time (at least 1): the period of the throttled topics."""
    return max(1, round(1.0 / dt))


def control_record(step: int, obs: Observation, out: NavOutput, applied: Applied) -> dict[str, Any]:
    """The ``/control`` message of one step (DESIGN.md field names, then the extra ones)."""
    cmd, err, av = out.command, out.error, out.avoidance
    contact = obs.contact
    record = {
        "step": step,
        "t": obs.t_ns / 1e9,
        "key_index": out.key_index,
        "X": err.X,
        "X_hat": err.X_hat,
        "e_px": err.e_px,
        "n_matched": err.n_matched,
        "phi": out.phi,
        "phi_dot": cmd.phi_dot,
        "v": cmd.v,
        "v_hat": out.v_hat,
        "omega": cmd.omega,
        "alpha": av.alpha,
        "alpha_field": av.alpha_field,
        "H": av.H,
        "x": obs.pose.x,
        "y": obs.pose.y,
        "theta": obs.pose.theta,
        "collision": bool(contact.collision) if contact else False,
        "min_clearance": (
            float(min(contact.min_clearance, CLEARANCE_LOG_CAP_M))
            if contact
            else CLEARANCE_LOG_CAP_M
        ),
        "v_applied": applied.v,
        "omega_applied": applied.omega,
        "phi_dot_applied": applied.phi_dot,
        "v_integral": out.v_integral,
        "switched": out.switched,
        "fallback": out.fallback,
    }
    record.update(out.extra)
    return record


def moving_boxes(states: Sequence[ObstacleState]) -> list[tuple]:
    """The ``/obstacles`` boxes of obstacles ``states`` at one instant: (name, center_xy, size,
    yaw, color, metadata), the metadata holding the velocity as ``vx``, ``vy`` [m/s] (repr of
    the float, so it reads back exactly)."""
    return [(*st.box(), {"vx": repr(float(st.vx)), "vy": repr(float(st.vy))}) for st in states]


class RunLogger:
    """Writes one run to ``sinks``.

    Args:
        sinks: where to write (e.g. ``[recorder]``).
        dt: control period [s]; the throttled topics are written every ``throttle_steps(dt)``.
        db: the key-image database (for ``/key_image``), or None to log no key image.
        boxes: the scenario's obstacles as (name, center_xy, size, yaw_rad, color) for
            ``/obstacles``.
        grid_geometry: (cell_size, lateral) [m] of the occupancy grid for ``/grid``.
        feature_decimals: round ``/camera/features`` pixels and normalized coordinates to
            these decimals (teach, whose rounded values the database holds), or None for the
            full float64 values (replay: so a recording replays open loop bit for bit).
        level: one of :data:`LOG_LEVELS`: ``"full"`` (the default) or ``"light"``.
    """

    def __init__(
        self,
        sinks: Sequence[Sink],
        *,
        dt: float,
        db=None,
        boxes: Sequence = (),
        grid_geometry: tuple[float, float] | None = None,
        feature_decimals: tuple[int, int] | None = None,
        level: str = "full",
    ) -> None:
        if level not in LOG_LEVELS:
            raise ValueError(f"log level must be one of {', '.join(LOG_LEVELS)}, got {level!r}")
        self.full = level == "full"
        self.sinks = tuple(sinks)
        self.every = throttle_steps(dt)
        self.db = db
        self.boxes = list(boxes)
        self.grid_geometry = grid_geometry
        self.feature_decimals = feature_decimals
        # sinks whose class defines flush (looked up on the class: a catch-all __getattr__
        # of a test double is not a flush)
        self._flushes = tuple(s.flush for s in self.sinks if hasattr(type(s), "flush"))

    def flush(self) -> None:
        """Hand what was logged so far to the sinks that batch (after each batch of a step)."""
        for f in self._flushes:
            f()

    def sensors(self, obs: Observation) -> None:
        """The sensor topics of one observation: image, calibration, features, scan, TF, pose
        (only the pose at the light level)."""
        if not self.full:
            for s in self.sinks:
                s.pose(obs.t_ns, obs.pose.x, obs.pose.y, obs.pose.theta)
            self.flush()
            return
        t, cam = obs.t_ns, obs.camera
        feats = obs.features
        if feats is not None:
            uv = np.asarray(feats.uv, dtype=float)
            XY = np.asarray(feats.XY, dtype=float)
            if self.feature_decimals is not None:
                uv, XY = uv.round(self.feature_decimals[0]), XY.round(self.feature_decimals[1])
            # arrays, which the recorder turns into the same JSON lists: a background writer
            # does it in its own process, and an array travels there as its bytes
            features = {
                "ids": np.asarray(feats.ids, dtype=np.int64),
                "uv_px": uv.ravel(),
                "XY": XY.ravel(),
            }
        scan = obs.scan
        image = obs.image_jpeg if obs.image_jpeg is not None else obs.image
        for s in self.sinks:
            if image is not None:
                s.image(t, image)
            s.calibration(
                t, width=cam.width, height=cam.height, fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy
            )
            if feats is not None:
                s.json(topics.FEATURES, t, features)
            s.scan(t, scan.ranges, float(scan.angles[0]), float(scan.angles[-1]))
            if obs.transforms is not None:
                s.transforms(t, obs.transforms)
            s.pose(t, obs.pose.x, obs.pose.y, obs.pose.theta)
        self.flush()

    def ground_truth(self, t_ns: int, pose) -> None:
        """The true pose (x, y, theta) of a simulated drive whose recorded odometry drifts, on
        ``/ground_truth/pose`` (evaluation only), at both levels."""
        for s in self.sinks:
            s.pose(t_ns, pose.x, pose.y, pose.theta, topic=topics.GROUND_TRUTH_POSE)
        self.flush()

    def step(self, step: int, obs: Observation, out: NavOutput, applied: Applied) -> None:
        """The navigator's topics of one step: ``/control``, ``/grid``, ``/vortex`` and the
        throttled ``/obstacles`` and ``/key_image`` (``/control`` and ``/obstacles`` only at the
        light level)."""
        t, av = obs.t_ns, out.avoidance
        record = control_record(step, obs, out, applied)
        tick = step % self.every == 0
        boxes = self.boxes
        if obs.obstacles is not None:  # moving obstacles: where they are, at every step
            tick, boxes = True, moving_boxes(obs.obstacles)
        if not self.full:
            for s in self.sinks:
                s.control(t, record)
                for topic, values in out.topics.items():
                    s.json(topic, t, values)
                if tick:
                    s.scene(t, boxes)
            self.flush()
            return
        key_jpeg = None
        if self.db is not None and (out.switched or tick):
            key_jpeg = self.db.key_image_bytes(out.next_key_index)
        for s in self.sinks:
            s.control(t, record)
            for topic, values in out.topics.items():
                s.json(topic, t, values)
            if self.grid_geometry is not None:
                cell, lateral = self.grid_geometry
                s.grid(t, av.mu, cell_size=cell, lateral=lateral)
            s.vortex(t, av.f, av.alpha_field, av.H)
            if tick:
                s.scene(t, boxes)
            if key_jpeg is not None:
                s.key_image(t, key_jpeg)
        self.flush()

    def metadata(self, name: str, values: Mapping[str, Any]) -> None:
        for s in self.sinks:
            s.metadata(name, values)
