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

from vortexnav.nav.choices import VISION_MODES
from vortexnav.nav.types import (
    Applied,
    Command,
    Contact,
    Features,
    Intrinsics,
    Observation,
    ObstacleState,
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


DEFAULT_IMAGE_RATE_HZ = 2.0
"""Images rendered per second for the recording in analytic mode, unless told."""


_NO_SCAN = ScanData(np.zeros(0), np.zeros(0), np.zeros((0, 2)))
"""The scan of a platform that senses none (``SimPlatform(scan=False)``)."""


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
        vision: ``"rendered"`` (the default: features from the rendered frame's segmentation
            mask) or ``"analytic"`` (:mod:`vortexnav.sim.analytic`: projected sphere centres
            with ray-tested occlusion, for Monte-Carlo sweeps; never for the paper's report).
        image_rate_hz: analytic mode only: render a camera image this often [Hz] for the
            recording, logged as held JPEG bytes in between (0: never, no ``/camera/image``);
            default ``DEFAULT_IMAGE_RATE_HZ``. Rendered mode renders every step.
        scan: False senses neither the scan, nor contact, nor the TF tree (an empty scan,
            ``contact`` and ``transforms`` None): for a drive that records only features,
            images and poses (the sweeps' light teach,
            :func:`vortexnav.pipeline.teach.teach_database`).
        defer_images: analytic mode only: render no image during the drive; keep the state at
            the first step of each image period instead (:attr:`image_slot` counts them), so
            that :meth:`render_slot` renders afterwards exactly the image that step would have
            rendered, for the few steps that need one (a teach's key images).
        images_elsewhere: analytic mode only: render no image here either; each step's
            ``image_jpeg`` is a :class:`~vortexnav.io.background.DeferredFrame` of its image
            period and the scene (:meth:`Simulator.scene_view
            <vortexnav.sim.simulator.Simulator.scene_view>`) at the period's first step, which
            a background recorder renders with :func:`log_image_renderer` in its own process:
            the same JPEG bytes. The simulator then has no camera (no sphere bodies). Only for
            a run whose images nothing else reads (no image noise, an ideal front-end).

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
        vision: str = "rendered",
        image_rate_hz: float | None = None,
        scan: bool = True,
        defer_images: bool = False,
        images_elsewhere: bool = False,
    ) -> None:
        from vortexnav.sim import Simulator

        if vision not in VISION_MODES:
            raise ValueError(f"vision must be one of {', '.join(VISION_MODES)}, got {vision!r}")
        if vision == "rendered" and image_rate_hz is not None:
            raise ValueError("image_rate_hz applies to the analytic vision mode only")
        rate = DEFAULT_IMAGE_RATE_HZ if image_rate_hz is None else float(image_rate_hz)
        if not (math.isfinite(rate) and rate >= 0):
            raise ValueError(f"image_rate_hz must be >= 0, got {image_rate_hz}")
        self.vision = vision
        self.senses_scan = bool(scan)
        if defer_images and vision != "analytic":
            raise ValueError("defer_images applies to the analytic vision mode only")
        self.defer_images = bool(defer_images)
        if images_elsewhere and vision != "analytic":
            raise ValueError("images_elsewhere applies to the analytic vision mode only")
        self.images_elsewhere = bool(images_elsewhere)
        self._frame = None  # the DeferredFrame of the current image period (images_elsewhere)
        self._slot_states: list = []
        self.image_rate_hz = rate if vision == "analytic" else None
        self._image_slot = -1
        self._jpeg: bytes | None = None

        if not (math.isfinite(pixel_noise_px) and pixel_noise_px >= 0):
            raise ValueError(f"pixel_noise_px must be >= 0, got {pixel_noise_px}")
        self.world = world
        self.pixel_noise_px = float(pixel_noise_px)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.clock = clock if clock is not None else StageClock()
        self.camera = intrinsics(world.camera)
        # analytic mode without images here never renders: no visual body for the features
        here = self.image_rate_hz != 0.0 and not self.images_elsewhere
        self.sim = Simulator(world, obstacles, camera=here)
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
        moving = None
        if sim.has_moving_obstacles:  # they move with the simulated time (static: untouched)
            sim.advance(t_ns / 1e9)
            moving = self._obstacle_states()
            clock.lap("physics")
        rgb, jpeg = None, None
        if self.vision == "rendered":
            rgb, seg = sim.capture()
            clock.lap("render")
            feats = sim.extract_features(seg)
        else:
            rgb, jpeg = self._analytic_image(t_ns)
            clock.lap("render")
            feats = sim.analytic_features()
        uv = np.asarray(feats.uv, dtype=float)
        XY = np.asarray(feats.XY, dtype=float)
        if self.pixel_noise_px > 0 and len(uv):
            noise = self.rng.normal(0.0, self.pixel_noise_px, uv.shape)
            uv = uv + noise
            XY = XY + noise / np.array([self.camera.fx, self.camera.fy])
        clock.lap("features")
        if not self.senses_scan:
            state = sim.state
            return Observation(
                t_ns=t_ns,
                pose=Pose2D(state.x, state.y, state.theta),
                phi=state.phi,
                scan=_NO_SCAN,
                features=Features(feats.ids, uv, XY),
                image=rgb,
                image_jpeg=jpeg,
                camera=self.camera,
                obstacles=moving,
            )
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
            image_jpeg=jpeg,
            camera=self.camera,
            contact=Contact(bool(contact.collision), float(contact.min_clearance)),
            transforms=sim.transforms(),
            obstacles=moving,
        )

    def _obstacle_states(self) -> tuple[ObstacleState, ...]:
        """Every obstacle where the simulator has it now, with its velocity."""
        return tuple(
            ObstacleState(ob.name, x, y, ob.size, ob.yaw, ob.color, vx, vy)
            for ob, (x, y, vx, vy, _) in zip(
                self.sim.obstacles, self.sim.obstacle_states(), strict=True
            )
        )

    def _analytic_image(self, t_ns: int) -> tuple[np.ndarray | None, bytes | None]:
        """Analytic mode: a rendered frame at the first step of each image period (held as
        JPEG bytes until the next one), none at all at rate 0."""
        if not self.image_rate_hz:
            return None, None
        slot = t_ns * self.image_rate_hz // 1_000_000_000
        if self.images_elsewhere:
            if slot != self._image_slot or self._frame is None:
                from vortexnav.io.background import DeferredFrame

                self._image_slot = slot
                self._frame = DeferredFrame(int(slot), self.sim.scene_view())
            return None, self._frame
        if self.defer_images:
            if slot != self._image_slot:
                self._image_slot = slot
                self._slot_states.append(self.sim.state)
            return None, None
        if slot != self._image_slot or self._jpeg is None:
            from vortexnav.io.images import encode_image

            self._image_slot = slot
            rgb, _ = self.sim.capture()
            self._jpeg = encode_image(rgb)
            return rgb, self._jpeg
        return None, self._jpeg

    @property
    def image_slot(self) -> int:
        """With ``defer_images``: the index of the current image period (-1 before the first)."""
        return len(self._slot_states) - 1

    def render_slot(self, slot: int) -> bytes:
        """With ``defer_images``: the JPEG bytes the first step of image period ``slot`` would
        have rendered (the robot is put back in that step's state, then where it was)."""
        from vortexnav.io.images import encode_image

        now = self.sim.state
        self.sim.restore(self._slot_states[slot])
        rgb, _ = self.sim.capture()
        self.sim.restore(now)
        return encode_image(rgb)

    def act(self, command: Command, dt: float) -> Applied:
        self.clock.start()
        a = self.sim.step(command.v, command.omega, command.phi_dot, dt)
        self.clock.lap("physics")
        return Applied(a.v, a.omega, a.phi_dot, a.phi)


def log_image_renderer(world, obstacles: Sequence = ()):
    """The function that renders a :class:`~vortexnav.sim.simulator.SceneView` of a simulator
    of ``world`` and ``obstacles`` into the JPEG bytes an analytic :class:`SimPlatform` logs
    (its image at that view): a background recorder's ``renderer``
    (:class:`vortexnav.io.background.BackgroundRecorder`), called in its child, where it builds
    a simulator with the camera of its own once."""
    from vortexnav.io.images import encode_image
    from vortexnav.sim import Simulator

    sim = Simulator(world, obstacles)

    def render(view) -> bytes:
        sim.show(view)
        rgb, _ = sim.capture()
        return encode_image(rgb)

    return render
