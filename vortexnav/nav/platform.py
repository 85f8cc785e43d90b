"""Platforms: where observations come from and where commands go.

A platform implements :class:`Platform`: ``observe(t_ns) -> Observation`` senses at time ``t_ns``
and ``act(command, dt) -> Applied`` applies a command for ``dt`` seconds and says what was
applied. :class:`SimPlatform` is the pybullet simulation (with optional pixel noise);
:class:`~vortexnav.nav.recording.RecordingPlatform` plays back a recorded drive (open loop).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from vortexnav.nav.types import (
    Applied,
    Command,
    Contact,
    Features,
    Intrinsics,
    Observation,
    Pose2D,
    ScanData,
)


@runtime_checkable
class Platform(Protocol):
    def observe(self, t_ns: int) -> Observation:
        """Sense at time ``t_ns`` [ns from the run's start]."""
        ...

    def act(self, command: Command, dt: float) -> Applied:
        """Apply (v, omega, phi_dot) for ``dt`` [s]; returns what was applied."""
        ...


def intrinsics(camera) -> Intrinsics:
    """The :class:`Intrinsics` of a camera spec (``width, height, fx, fy, cx, cy``)."""
    return Intrinsics(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)


class StageClock:
    """Accumulates wall-clock time per named stage of a loop (for the benchmarks)."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self._t = time.perf_counter()

    def start(self) -> None:
        self._t = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.totals[stage] = self.totals.get(stage, 0.0) + now - self._t
        self._t = now


class SimPlatform:
    """The pybullet simulation of a world with obstacles, seen through ideal features.

    Args:
        world, obstacles: what to simulate (:class:`vortexnav.world.World`, obstacles).
        pose: start pose (x, y, theta) of R; the camera pan starts at 0.
        pixel_noise_px: std of Gaussian noise added to the feature pixel coordinates (and the
            normalized ones accordingly); 0 for ideal features.
        rng: the run's random generator (used only for the noise).
        clock: optional :class:`StageClock` timing render, features, scan and contact.

    Use as a context manager (or call :meth:`close`).
    """

    def __init__(
        self,
        world,
        obstacles: Sequence = (),
        *,
        pose: tuple[float, float, float] | None = None,
        pixel_noise_px: float = 0.0,
        rng: np.random.Generator | None = None,
        clock: StageClock | None = None,
    ) -> None:
        from vortexnav.sim import Simulator

        if not (math.isfinite(pixel_noise_px) and pixel_noise_px >= 0):
            raise ValueError(f"pixel_noise_px must be >= 0, got {pixel_noise_px}")
        self.world = world
        self.pixel_noise_px = float(pixel_noise_px)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.clock = clock if clock is not None else StageClock()
        self.camera = intrinsics(world.camera)
        self.sim = Simulator(world, obstacles)
        if pose is not None:
            self.sim.reset(*pose, 0.0)

    def __enter__(self) -> SimPlatform:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.sim.close()

    def observe(self, t_ns: int) -> Observation:
        sim, clock = self.sim, self.clock
        clock.start()
        rgb, seg = sim.capture()
        clock.lap("render")
        feats = sim.extract_features(seg)
        uv = np.asarray(feats.uv, dtype=float)
        XY = np.asarray(feats.XY, dtype=float)
        if self.pixel_noise_px > 0 and len(uv):
            noise = self.rng.normal(0.0, self.pixel_noise_px, uv.shape)
            uv = uv + noise
            XY = XY + noise / np.array([self.camera.fx, self.camera.fy])
        clock.lap("features")
        scan = sim.scan()
        clock.lap("scan")
        contact = sim.contact()
        state = sim.state
        clock.lap("contact")
        return Observation(
            t_ns=t_ns,
            pose=Pose2D(state.x, state.y, state.theta),
            phi=state.phi,
            scan=ScanData(scan.angles, scan.ranges, scan.points_robot),
            features=Features(feats.ids, uv, XY),
            image=rgb,
            camera=self.camera,
            contact=Contact(bool(contact.collision), float(contact.min_clearance)),
            transforms=sim.transforms(),
        )

    def act(self, command: Command, dt: float) -> Applied:
        self.clock.start()
        a = self.sim.step(command.v, command.omega, command.phi_dot, dt)
        self.clock.lap("physics")
        return Applied(a.v, a.omega, a.phi_dot, a.phi)
