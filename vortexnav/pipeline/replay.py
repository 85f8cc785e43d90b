"""Replay: closed-loop visual path following with vortex-field obstacle avoidance (Section IV).

:func:`compose` wires the parts of :mod:`vortexnav.nav` (a :class:`SimPlatform`, a
:class:`Navigator` with the paper's front-end, avoidance and switching rule by default, and a
:class:`RunLogger` over an MCAP recorder) and :func:`replay` runs :func:`drive`: each 30 Hz
step (the period is ``params.dt``) observes, logs the sensors, steps the navigator, applies its
command and logs the step. The desired key image switches when e < tau and e starts to rise,
until the last one is reached.

Stop reasons (``stop_reason`` in the metadata): ``completed`` (last key image reached),
``features_lost`` (no feature matched for longer than ``lost_timeout_s``, while the primary task
holds no pose of its own: :class:`StopRule`), ``time_limit``, and
``collision`` only when ``stop_on_collision`` is set (a collision is otherwise just logged), and
``blocked`` with the opt-in safety stop (:mod:`vortexnav.nav.safety`) when v_hat has stayed 0 for
its ``blocked_s``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vortexnav import __version__
from vortexnav.core.clock import step_time_ns
from vortexnav.errors import ConfigError, ParameterError
from vortexnav.nav.actuators import ActuatedPlatform, ActuatorLimits
from vortexnav.nav.avoidance import AVOIDANCE, make_avoidance
from vortexnav.nav.choices import RENDERERS
from vortexnav.nav.frontend import IdentityFrontEnd
from vortexnav.nav.image_frontend import ImageFrontEnd
from vortexnav.nav.logger import LOG_LEVELS, RunLogger
from vortexnav.nav.navigator import Navigator
from vortexnav.nav.noise import NoiseSpec, NoisyPlatform
from vortexnav.nav.platform import VISION_MODES, Platform, SimPlatform, StageClock
from vortexnav.nav.primary import PRIMARY_TASKS, make_primary
from vortexnav.nav.switching import SWITCH_RULES, make_switch_rule
from vortexnav.nav.types import NavOutput, Observation
from vortexnav.params import Params
from vortexnav.progress import Progress, ProgressMode

if TYPE_CHECKING:
    from vortexnav.database.store import Database

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReplayOptions:
    """How a replay runs.

    Attributes:
        params: controller parameters (the paper's by default).
        avoidance: the avoidance method: True (the paper's vortex field, the default), False
            (none: H = 0, the controller of the authors' earlier work) or a name of
            :data:`vortexnav.nav.avoidance.AVOIDANCE` ("vortex" and "none" are stored as True
            and False, so the paper's runs keep their identity; "tentacles" and
            "tentacles-predict" stay names). Recorded in the metadata under ``avoidance``
            ("true", "false" or the name).
        seed: seeds the run's one random generator (pixel noise, when asked).
        pixel_noise_px: std of Gaussian noise added to feature pixel coordinates (0: ideal).
        max_time_s: time limit; None -> 2 x the teach duration + 10 s.
        lost_timeout_s: stop when no feature has matched for this long (and the primary
            task held no pose of its own: :class:`StopRule`).
        stop_on_collision: stop at the first contact.
        switch_rule: how the key-image switch is decided, a name of
            :data:`vortexnav.nav.switching.SWITCH_RULES`: "raw" (the paper's rule, the default)
            or an opt-in variant.
        vision: ``"rendered"`` (the paper's pipeline, the default) or ``"analytic"`` (ideal
            features from geometry, for Monte-Carlo sweeps: :class:`SimPlatform`).
        image_rate_hz: analytic mode only: camera images rendered per second for the
            recording (0: none; None: ``DEFAULT_IMAGE_RATE_HZ``).
        actuators: opt-in rate and acceleration limits of the base and the pan unit, applied
            after law (13) (:class:`vortexnav.nav.actuators.ActuatorLimits`); None (the paper's
            kinematic robot, the default) applies every command at once.
        safety_stop: the opt-in safety stop (:mod:`vortexnav.nav.safety`): v_hat ramps down to 0
            when no heading is free or the way ahead is short, and the run stops as ``blocked``
            when it stays stopped. Off (the paper) by default.
        noise: sensor and matching noise (:class:`vortexnav.nav.noise.NoiseSpec`: image noise and
            blur, brightness change, scan range noise and dropped rays, ideal-feature dropout
            and outliers; with an image database, outliers among the checked image pairs),
            drawn from the run's generator; None (no noise, the paper) by default. Recorded in
            the metadata under ``noise`` when any level is set.
        primary: the primary task, a name of :data:`vortexnav.nav.primary.PRIMARY_TASKS`:
            "paper" (s1 = [X, integral of v], law (13), the default) or the opt-in "lateral".
        log: what the recording keeps, one of :data:`vortexnav.nav.choices.LOG_LEVELS`:
            ``"full"`` (every topic, the default) or ``"light"`` (``/control``, poses,
            obstacles and the metadata: what evaluation and the sweep reports read; for sweeps
            and Monte-Carlo studies). The run itself is the same. Recorded in the metadata
            under ``log`` when light. An analytic light replay renders no image.
        image_tracking: with an image database, carry the checked pairs over from frame to
            frame between full matches (:mod:`vortexnav.vision.tracking`; True) or match every
            frame in full (False); None (the default): tracking for ORB databases, full
            matches for SIFT ones (:data:`TRACKED_FRONTENDS`). No effect with ideal features.
        renderer: closed loop only: draw the camera frames with this renderer (a name of
            :data:`vortexnav.nav.choices.RENDERERS`) instead of the world's ``[camera]
            renderer`` (:meth:`vortexnav.world.World.drawn_by`); recorded in the metadata under
            ``renderer`` when given. None (the default): the world's.
    """

    params: Params = field(default_factory=Params)
    avoidance: bool | str = True
    seed: int = 0
    pixel_noise_px: float = 0.0
    max_time_s: float | None = None
    lost_timeout_s: float = 1.0
    stop_on_collision: bool = False
    switch_rule: str = "raw"
    vision: str = "rendered"
    image_rate_hz: float | None = None
    actuators: ActuatorLimits | None = None
    safety_stop: bool = False
    noise: NoiseSpec | None = None
    primary: str = "paper"
    log: str = "full"
    image_tracking: bool | None = None
    renderer: str | None = None

    def __post_init__(self) -> None:
        if self.renderer is not None and self.renderer not in RENDERERS:
            raise ParameterError(
                f"renderer must be one of {', '.join(RENDERERS)}, got {self.renderer!r}"
            )
        if self.vision not in VISION_MODES:
            raise ParameterError(
                f"vision must be one of {', '.join(VISION_MODES)}, got {self.vision!r}"
            )
        if self.image_rate_hz is not None and (
            self.vision != "analytic"
            or not (math.isfinite(self.image_rate_hz) and self.image_rate_hz >= 0)
        ):
            raise ParameterError(
                f"image_rate_hz must be >= 0 and needs vision 'analytic', got "
                f"{self.image_rate_hz} with vision {self.vision!r}"
            )
        self._check_avoidance()
        if self.switch_rule not in SWITCH_RULES:
            raise ParameterError(
                f"switch_rule must be one of {', '.join(SWITCH_RULES)}, got {self.switch_rule!r}"
            )
        if self.primary not in PRIMARY_TASKS:
            raise ParameterError(
                f"primary must be one of {', '.join(PRIMARY_TASKS)}, got {self.primary!r}"
            )
        if not (math.isfinite(self.pixel_noise_px) and self.pixel_noise_px >= 0):
            raise ParameterError(f"pixel_noise_px must be >= 0, got {self.pixel_noise_px}")
        if self.max_time_s is not None and not (
            math.isfinite(self.max_time_s) and self.max_time_s >= self.params.dt
        ):  # at least one control step
            raise ParameterError(
                f"max_time_s must be >= dt = {self.params.dt:.4g} s (one control step), "
                f"got {self.max_time_s}"
            )
        if not (math.isfinite(self.lost_timeout_s) and self.lost_timeout_s > 0):
            raise ParameterError(f"lost_timeout_s must be > 0, got {self.lost_timeout_s}")
        if self.log not in LOG_LEVELS:
            raise ParameterError(f"log must be one of {', '.join(LOG_LEVELS)}, got {self.log!r}")
        if self.log == "light" and self.image_rate_hz:
            raise ParameterError(
                f"image_rate_hz {self.image_rate_hz} asks for images, but log 'light' keeps none"
            )

    def _check_avoidance(self) -> None:
        """Validate ``avoidance`` and store "vortex" and "none" as True and False."""
        a = self.avoidance
        if isinstance(a, bool):
            return
        if not isinstance(a, str) or a not in AVOIDANCE:
            raise ParameterError(
                f"avoidance must be True, False or one of {', '.join(AVOIDANCE)}, got {a!r}"
            )
        if a in ("vortex", "none"):
            object.__setattr__(self, "avoidance", a == "vortex")

    @property
    def avoidance_name(self) -> str:
        """The avoidance method's name in :data:`vortexnav.nav.avoidance.AVOIDANCE`."""
        if isinstance(self.avoidance, bool):
            return "vortex" if self.avoidance else "none"
        return self.avoidance


@dataclass(frozen=True)
class ReplayResult:
    path: Path
    steps: int
    completed: bool
    stop_reason: str
    key_images_reached: int
    e_mean_px: float
    delta_cm: float
    collisions: int
    min_clearance_m: float
    timings_s: dict[str, float] = field(default_factory=dict)
    """Total wall-clock time per stage of the loop: render, features, scan, contact (the
    simulator's sensing), navigate, physics, logging."""
    closed_loop: bool = True
    """False for an open-loop run on a recording: then only ``steps`` (frames, one command
    each), ``matched_steps``, ``key_images_reached`` and ``e_mean_px`` measure anything."""
    matched_steps: int = 0
    """Steps whose command came from matched features (e_mean is over these)."""
    n_keys: int = 0
    """Key images of the database."""


class StopRule:
    """When a closed-loop run ends: the last key image reached (``completed``), no feature
    matched for ``lost_steps`` steps in a row (``features_lost``; a step whose primary task
    navigates on a pose of its own, :attr:`NavOutput.holds_pose`, is not lost), or a contact
    when ``stop_on_collision`` (``collision``). Called once per step; None to go on."""

    def __init__(self, lost_steps: int, stop_on_collision: bool = False) -> None:
        self.lost_steps = lost_steps
        self.stop_on_collision = stop_on_collision
        self._lost = 0

    def __call__(self, obs: Observation, out: NavOutput) -> str | None:
        if out.done:
            return "completed"
        lost = out.error.n_matched == 0 and not out.holds_pose
        self._lost = self._lost + 1 if lost else 0
        if self._lost >= self.lost_steps:
            return "features_lost"
        if self.stop_on_collision and obs.contact is not None and obs.contact.collision:
            return "collision"
        if out.extra.get("blocked"):
            return "blocked"
        return None


@dataclass
class RunStats:
    """What :func:`drive` measured: steps run, why it stopped, the last observation, the sums
    behind e_mean (over the steps with a match), collision steps and the smallest clearance."""

    steps: int = 0
    stop_reason: str = "time_limit"
    last: Observation | None = None
    e_sum: float = 0.0
    e_n: int = 0
    collisions: int = 0
    min_clearance: float = math.inf

    def add(self, obs: Observation, out: NavOutput) -> None:
        self.steps += 1
        self.last = obs
        if out.error.n_matched:
            self.e_sum += out.error.e_px
            self.e_n += 1
        if obs.contact is not None:
            self.collisions += int(obs.contact.collision)
            self.min_clearance = min(self.min_clearance, obs.contact.min_clearance)

    @property
    def e_mean_px(self) -> float:
        return self.e_sum / self.e_n if self.e_n else math.nan


def drive(
    platform: Platform,
    navigator: Navigator,
    logger: RunLogger,
    times_ns: Iterable[int],
    dt: float,
    stop: Callable[[Observation, NavOutput], str | None] | None = None,
    *,
    clock: StageClock | None = None,
    on_switch: Callable[[], None] | None = None,
) -> RunStats:
    """The navigation loop: at each time of ``times_ns``, observe, log the sensors, step the
    navigator, apply its command for ``dt`` [s], log the step, and ask ``stop``."""
    clock = clock or StageClock()
    stats = RunStats()
    # a drifting odometry, if any, measured only for a primary task that reads it (a paper's
    # run draws nothing for it: its result does not depend on the odometry's levels)
    odometry = getattr(platform, "odometry_velocities", None)
    if not getattr(navigator, "reads_odometry", True):
        odometry = None
    for step, t_ns in enumerate(times_ns):
        obs = platform.observe(t_ns)
        clock.start()
        logger.sensors(obs)
        clock.lap("logging")
        out = navigator.step(obs)
        clock.lap("navigate")
        applied = platform.act(out.command, dt)
        measured = odometry(applied.v, applied.omega, dt) if odometry is not None else None
        navigator.applied(applied.v, dt, omega=applied.omega, odometry=measured)
        clock.start()
        logger.step(step, obs, out, applied)
        clock.lap("logging")
        stats.add(obs, out)
        if out.switched and on_switch is not None:
            on_switch()
        reason = stop(obs, out) if stop is not None else None
        if reason is not None:
            stats.stop_reason = reason
            break
    return stats


def make_navigator(
    db, options: ReplayOptions, world=None, rng: np.random.Generator | None = None
) -> Navigator:
    """The navigator a replay with ``options`` runs: the database's front-end (ideal matching,
    or image features for a database built with ``--features orb|sift``, with the opt-in
    outliers of ``options.noise`` drawn from ``rng``, the run's generator, when given:
    :func:`wrap_frontend`), the named avoidance (the vortex field by default), the named
    switching rule and, if asked, the safety stop sized for ``world``'s robot and scanner (the
    paper world's when None)."""
    p = options.params
    avoidance = make_avoidance(options.avoidance_name, p)
    rule = make_switch_rule(options.switch_rule, p.tau_px)
    if db.frontend != "ideal" and options.vision == "analytic":
        raise ParameterError(
            f"vision 'analytic' gives ideal features only, but the database {db.path} was "
            f"built with --features {db.frontend}: replay it with vision 'rendered'"
        )
    if db.frontend == "ideal":
        frontend = IdentityFrontEnd()
    else:
        from vortexnav.vision.tracking import TrackSpec

        frontend = ImageFrontEnd(db, TrackSpec() if tracks_images(options, db) else None)
        if rng is not None:
            frontend = wrap_frontend(frontend, options, rng)
    safety = None
    if options.safety_stop:
        from vortexnav.nav.safety import SafetySpec, SafetyStop

        spec = SafetySpec() if world is None else SafetySpec.for_robot(world.robot, world.scanner)
        safety = SafetyStop(spec)
    return Navigator(db, p, frontend, avoidance, rule, safety, make_primary(options.primary, db, p))


def run_metadata(options: ReplayOptions, scn, db, db_path) -> dict[str, str]:
    """The ``vortexnav`` metadata record of a replay, before the run's outcome is added."""
    p = options.params
    return (
        {
            "stage": "replay",
            "version": __version__,
            **{k: repr(v) for k, v in p.to_dict().items()},
            "seed": str(options.seed),
            "avoidance": str(options.avoidance).lower(),
            "switch_rule": options.switch_rule,
            **({"safety_stop": "true"} if options.safety_stop else {}),
            **({"primary": options.primary} if options.primary != "paper" else {}),
            "pixel_noise_px": repr(options.pixel_noise_px),
            **_vision_metadata(options),
            "scenario_name": scn.name,
            "scenario_file": str(scn.source_path),
            "scenario": scn.source_text,
            "world": scn.world.source_text,
            "world_sha256": scn.world.sha256,
            "db_path": str(db_path),
            "db_sha256": db.content_sha256,
            "db_source_sha256": db.source_sha256,
            "n_keys": str(db.n_keys),
            "frontend": db.frontend,
        }
        | _tracking_metadata(options, db)
        | ({"actuators": repr(options.actuators)} if options.actuators else {})
        | _noise_metadata(options)
        | ({"renderer": options.renderer} if options.renderer is not None else {})
    )


TRACKED_FRONTENDS = ("orb",)
"""The image front-ends that track their pairs between full matches unless told otherwise. SIFT
is not among them: it keeps fewer pairs (a median of 13-16 a frame on the textured world against
ORB's 22-25), and tracked they fell to 94.9 % within 2 px of the truth on textured A with the
robust rule, where matching every frame in full keeps 98.0 % (``reports/robust-switch``)."""


def tracks_images(options: ReplayOptions, db) -> bool:
    """Whether a replay of ``db`` with ``options`` tracks its image pairs: ``image_tracking``
    when set, else for the front-ends of :data:`TRACKED_FRONTENDS`."""
    if db.frontend == "ideal":
        return False
    if options.image_tracking is not None:
        return bool(options.image_tracking)
    return db.frontend in TRACKED_FRONTENDS


def _tracking_metadata(options: ReplayOptions, db) -> dict[str, str]:
    """``image_tracking`` (the tracker's settings, JSON, or "off") with an image database."""
    if db.frontend == "ideal":
        return {}
    if not tracks_images(options, db):
        return {"image_tracking": "off"}
    from vortexnav.vision.tracking import TrackSpec

    return {"image_tracking": json.dumps(TrackSpec().to_dict(), sort_keys=True)}


def _noise_metadata(options: ReplayOptions) -> dict[str, str]:
    """``noise`` (the levels that are set, JSON) when the run has any; nothing otherwise."""
    if options.noise is None or not options.noise.active:
        return {}
    return {"noise": json.dumps(options.noise.to_dict(changed_only=True), sort_keys=True)}


def _vision_metadata(options: ReplayOptions) -> dict[str, str]:
    """``vision`` (and ``image_rate_hz``), and ``log`` when light, for the metadata; nothing
    for the defaults, so the paper's recordings keep their exact metadata."""
    light = {"log": options.log} if options.log != "full" else {}
    if options.vision == "rendered":
        return light
    return {"vision": options.vision, "image_rate_hz": repr(_image_rate(options))} | light


def _image_rate(options: ReplayOptions) -> float | None:
    """The analytic mode's image rate [Hz] (0 at the light level: no image is kept); None in
    rendered mode."""
    if options.vision == "rendered":
        return None
    from vortexnav.nav.platform import DEFAULT_IMAGE_RATE_HZ

    if options.log == "light":
        return 0.0
    rate = DEFAULT_IMAGE_RATE_HZ if options.image_rate_hz is None else options.image_rate_hz
    return float(rate)


def obstacle_boxes(obstacles) -> list[tuple]:
    """(name, center, size, yaw, color) of each obstacle, for ``/obstacles``."""
    return [(o.name, o.center, o.size, o.yaw, o.color) for o in obstacles]


def wrap_frontend(frontend, options: ReplayOptions, rng: np.random.Generator):
    """An image front-end with the opt-in outliers of ``options.noise.outlier_fraction`` on its
    checked pairs (:class:`vortexnav.nav.noise.OutlierFrontEnd`, drawing from ``rng``, the
    run's generator); ``frontend`` itself without them."""
    noise = options.noise
    if noise is None or noise.outlier_fraction == 0:
        return frontend
    from vortexnav.nav.noise import OutlierFrontEnd

    return OutlierFrontEnd(frontend, noise.outlier_fraction, rng, frontend.intrinsics)


def wrap_platform(
    platform: Platform,
    options: ReplayOptions,
    rng: np.random.Generator,
    range_max: float,
    *,
    image_matches: bool = False,
) -> Platform:
    """The platform the navigator drives: ``platform`` with the opt-in sensor noise
    (:class:`NoisyPlatform`, on what is observed) inside the opt-in actuator limits
    (:class:`ActuatedPlatform`, on what is commanded); each wrapper only when asked for.

    Args:
        platform: the simulator's (or a recording's) platform.
        options: the run's options (``noise``, ``actuators``).
        rng: the run's random generator (the noise draws from it).
        range_max: the scanner's range [m].
        image_matches: the navigator matches image features: ``outlier_fraction`` applies to
            the image front-end's pairs (:func:`wrap_frontend`), not to the ideal features.
    """
    noise = options.noise
    if noise is not None and image_matches:
        noise = replace(noise, outlier_fraction=0.0)
    if noise is not None and noise.active:  # opt-in: noisy sensors
        platform = NoisyPlatform(platform, noise, rng, range_max)
    if options.actuators is not None:  # opt-in: limits between law (13) and the robot
        platform = ActuatedPlatform(platform, options.actuators)
    return platform


@dataclass(frozen=True)
class RunParts:
    """The parts of one run, composed from its options by :func:`compose`: the platform the
    navigator drives (wrapped), the navigator, the logger, the stop rule (None open loop), the
    step times, the metadata record before the run's outcome is added, and whether the loop
    handles images (``images``: not in the analytic mode)."""

    platform: Platform
    navigator: Navigator
    logger: RunLogger
    stop: StopRule | None
    times_ns: Iterable[int]
    metadata: dict[str, str]
    db: Database
    out: Path
    clock: StageClock
    on_switch: Callable[[], None]
    images: bool = True

    @property
    def closed_loop(self) -> bool:
        return self.stop is not None

    def drive(self) -> RunStats:
        """Run the navigation loop (:func:`drive`) over the parts; with images, OpenCV on this
        thread alone (:func:`vortexnav.vision.threads.opencv_threads`: the same results, and
        a 320 x 240 frame's calls are too small for its pool)."""
        from vortexnav.vision.threads import loop_threads

        p = self.navigator.params
        with loop_threads(self.images):
            return drive(
                self.platform, self.navigator, self.logger, self.times_ns, p.dt, self.stop,
                clock=self.clock, on_switch=self.on_switch,
            )  # fmt: skip

    def finish(self, stats: RunStats) -> ReplayResult:
        """Log the metadata record with the run's outcome; the run's result. Open loop, the
        stop reason is ``completed`` or ``end_of_recording`` and there is no contact."""
        nav, db = self.navigator, self.db
        if self.closed_loop:
            reason = stats.stop_reason
        else:
            reason = "completed" if nav.done else "end_of_recording"
        reached = db.n_keys if nav.done else nav.key_index
        outcome = {
            "completed": str(nav.done).lower(),
            "stop_reason": reason,
            "steps": str(stats.steps),
            "key_images_reached": str(reached),
            "params_json": json.dumps(nav.params.to_dict(), sort_keys=True),
        }
        self.logger.metadata("vortexnav", self.metadata | outcome)
        final = stats.last.pose  # the last logged pose: the one evaluate measures Delta from
        kx, ky, _ = db.keys[-1].pose
        return ReplayResult(
            self.out,
            stats.steps,
            nav.done,
            reason,
            reached,
            stats.e_mean_px,
            100.0 * math.hypot(final.x - kx, final.y - ky),
            stats.collisions if self.closed_loop else 0,
            stats.min_clearance if self.closed_loop else math.inf,
            dict(self.clock.totals),
            self.closed_loop,
            stats.e_n,
            db.n_keys,
        )


@contextmanager
def compose(
    options: ReplayOptions,
    db: Database,
    db_path: str | Path,
    out: str | Path,
    *,
    scenario=None,
    recording: str | Path | None = None,
    platform: Platform | None = None,
    force: bool = False,
    sinks: Sequence = (),
    background: bool | None = None,
    progress: ProgressMode | bool | None = None,
) -> Iterator[RunParts]:
    """The parts of a run (:class:`RunParts`), composed from ``options`` in this one place, and
    open for the run: closed loop in ``scenario`` (a :class:`SimPlatform` in the noise and
    actuator wrappers of :func:`wrap_platform`, the :class:`StopRule`, :func:`run_metadata`),
    or open loop on ``platform``, which plays ``recording`` back (nothing wrapped, no stop rule,
    :func:`open_loop_metadata`). The navigator is :func:`make_navigator`'s; the recorder
    (``out``, ``force``, ``sinks``, ``background``: see :func:`replay`) and the progress bar
    close when the block ends."""
    from vortexnav.io.background import open_recorder

    p = options.params
    closed = scenario is not None
    rng = np.random.default_rng(options.seed)
    navigator = make_navigator(
        db, options, scenario.world if closed else None, rng if closed else None
    )  # open loop: no noise
    if closed:
        teach_s = db.keys[-1].t_ns / 1e9
        max_time = options.max_time_s if options.max_time_s is not None else 2 * teach_s + 10
        times = (step_time_ns(k, p.dt) for k in range(int(max_time / p.dt)))
        stop = StopRule(max(1, round(options.lost_timeout_s / p.dt)), options.stop_on_collision)
        meta = run_metadata(options, scenario, db, db_path)
        inputs = (db_path, scenario.source_path, scenario.world.source_path)
        if background is None and options.log == "light":
            background = False  # too little to write to be worth a second process
    else:
        _check_source(platform, navigator, recording, db_path)
        times, stop = platform.times_ns, None
        meta = open_loop_metadata(options, recording, platform, db, db_path)
        inputs, background = (db_path, recording), False
    clock = StageClock()
    renderer = _log_image_renderer(options, scenario) if closed else None
    with ExitStack() as stack:
        # the recorder first: a background writer's child imports the MCAP writer (and builds
        # the simulator of the log images) while this process builds the simulator
        rec = stack.enter_context(
            open_recorder(
                out, background=background, force=force, sinks=sinks, inputs=inputs,
                renderer=renderer,
            )
        )  # fmt: skip
        if closed:
            platform = stack.enter_context(
                _sim_platform(
                    scenario, db, options, rng, clock, images_elsewhere=rec.renders_frames
                )
            )
        label = f"replay {scenario.name}" if closed else "open loop"
        bar = stack.enter_context(Progress(db.n_keys, label, "keys", progress))
        if closed:
            platform = wrap_platform(
                platform, options, rng, scenario.world.scanner.range_m,
                image_matches=db.frontend != "ideal",
            )  # fmt: skip
        spec = navigator.avoidance.spec
        logger = RunLogger(
            [rec],
            dt=p.dt,
            db=db,
            boxes=obstacle_boxes(scenario.obstacles) if closed else (),
            grid_geometry=(spec.cell_size, spec.lateral),
            level=options.log,
        )
        yield RunParts(
            platform, navigator, logger, stop, times, meta, db, Path(out), clock, bar.update,
            images=options.vision != "analytic",
        )  # fmt: skip


def _sim_platform(
    scn, db, options: ReplayOptions, rng, clock: StageClock, *, images_elsewhere: bool = False
) -> SimPlatform:
    """The simulator of a closed-loop run in ``scn``, from the database's first key pose
    (``images_elsewhere``: see :class:`SimPlatform`)."""
    return SimPlatform(
        scn.world,
        scn.obstacles,
        pose=db.keys[0].pose,
        pixel_noise_px=options.pixel_noise_px,
        rng=rng,
        clock=clock,
        vision=options.vision,
        image_rate_hz=_image_rate(options),
        images_elsewhere=images_elsewhere,
    )


def _log_image_renderer(options: ReplayOptions, scn):
    """The background recorder's ``renderer`` of an analytic run's log images
    (:func:`~vortexnav.nav.platform.log_image_renderer`: rendered in the writer's process, on
    the other core, the same bytes), or None where this process must render them: in rendered
    mode, without images, or when the image noise changes them."""
    if options.vision != "analytic" or not _image_rate(options):
        return None
    if options.noise is not None and options.noise.image_active:
        return None  # the noise draws from the run's generator and changes what is logged
    from functools import partial

    from vortexnav.nav.platform import log_image_renderer

    return partial(log_image_renderer, scn.world, scn.obstacles)


def _check_source(platform, navigator: Navigator, recording, db_path) -> None:
    """A recording of another program needs a database of image features."""
    from vortexnav.errors import DatabaseError
    from vortexnav.nav.source_platform import SourcePlatform

    if isinstance(platform, SourcePlatform) and navigator.frontend.name == "ideal":
        raise DatabaseError(
            f"{recording}: a recording of another program has no ideal features; replay it "
            f"with a database of image features (build-db --features orb or sift), not {db_path}"
        )


def open_loop_metadata(options: ReplayOptions, recording, platform, db, db_path) -> dict[str, str]:
    """The ``vortexnav`` metadata record of an open-loop run on ``recording`` (played back by
    ``platform``), before the run's outcome is added."""
    from vortexnav.io.reader import recording_sha256

    p = options.params
    meta = {
        "stage": "open-loop",
        "version": __version__,
        **{k: repr(v) for k, v in p.to_dict().items()},
        "seed": str(options.seed),
        "avoidance": str(options.avoidance).lower(),
        "switch_rule": options.switch_rule,
        **({"primary": options.primary} if options.primary != "paper" else {}),
        "source_recording": str(recording),
        "source_recording_sha256": recording_sha256(recording),
        "source_t0_ns": str(getattr(platform, "t0_ns", 0)),
        "db_path": str(db_path),
        "db_sha256": db.content_sha256,
        "db_source_sha256": db.source_sha256,
        "n_keys": str(db.n_keys),
    }
    source = platform.metadata.get("vortexnav", {})
    for key in ("scenario_name", "scenario", "world", "world_sha256"):
        if key in source:
            meta[key] = source[key]
    return meta


def replay(
    db_path: str | Path | Database,
    scenario,
    out: str | Path,
    *,
    options: ReplayOptions | None = None,
    force: bool = False,
    progress: ProgressMode | bool | None = None,
    sinks: Sequence = (),
    background: bool | None = None,
) -> ReplayResult:
    """Replay the database's visual path in a scenario and record it to ``out`` (MCAP).

    Args:
        db_path: key-image database folder (see :mod:`vortexnav.database`), or a
            :class:`vortexnav.database.store.Database` loaded from one.
        scenario: a :class:`vortexnav.world.Scenario` or the path of a scenario TOML file.
        out: recording to write (temporary name, renamed when complete).
        options: see :class:`ReplayOptions`.
        progress: see :mod:`vortexnav.progress` (key images reached).
        sinks: also stream every recorded message there (e.g. a
            :class:`vortexnav.io.live.LiveSink`).
        background: write the recording from a child process, off the step
            (:mod:`vortexnav.io.background`; the same bytes); None: when it is available and
            there are no ``sinks`` (not in pool workers), and the log level is full (a light
            recording is too little work to be worth a second process: it is written inline,
            as in a sweep's worker).
    """
    from vortexnav.database.store import Database, load_database
    from vortexnav.world.files import load_scenario

    options = options or ReplayOptions()
    scn = load_scenario(scenario) if isinstance(scenario, str | Path) else scenario
    if options.renderer is not None:  # the same world (and hash), drawn by another renderer
        scn = replace(scn, world=scn.world.drawn_by(options.renderer))
    if isinstance(db_path, Database):  # loaded (and verified) by the caller: a sweep's run
        db, db_path = db_path, db_path.path
    else:
        db = load_database(db_path)
    if db.world_sha256 and db.world_sha256 != scn.world.sha256:
        raise ConfigError(
            f"{scn.source_path}: its world differs from the one the database {db_path} was "
            "taught in (world hash mismatch)"
        )
    with compose(
        options, db, db_path, out, scenario=scn, force=force, sinks=sinks,
        background=background, progress=progress,
    ) as run:  # fmt: skip
        result = run.finish(run.drive())
    log.info(
        "replay %s: %s after %d steps, e_mean %.1f px, delta %.0f cm, %d collision steps",
        scn.name,
        result.stop_reason,
        result.steps,
        result.e_mean_px,
        result.delta_cm,
        result.collisions,
    )
    return result


def replay_recording(
    recording: str | Path,
    db_path: str | Path,
    out: str | Path,
    *,
    options: ReplayOptions | None = None,
    force: bool = False,
    progress: ProgressMode | bool | None = None,
    sinks: Sequence = (),
    topics=None,
    reorder_stamps: bool = False,
    pan_joint: str | None = None,
) -> ReplayResult:
    """Run the navigator open loop on a recorded drive and record, at every frame, what it
    would have commanded (``/control``, ``/grid``, ``/vortex``, ``/key_image``) beside the
    recorded sensor topics, to ``out`` (MCAP).

    This is how a controller is evaluated on data from a real robot: the observations are the
    recording's (:class:`~vortexnav.nav.recording.RecordingPlatform`), nothing is applied, and
    the ``*_applied`` fields are the commands themselves. Every frame is processed
    (``stop_reason`` is ``end_of_recording``, or ``completed`` when the last key image is reached
    on the last frame or before). ``options.max_time_s``, ``lost_timeout_s`` and
    ``stop_on_collision`` do not apply; a recording has no contact sensor (``collision`` is
    false, ``min_clearance`` the cap).

    The recording may also be a ROS 1 or ROS 2 bag (a bag directory, or its storage file) or a
    Foxglove-schema MCAP of another program
    (:class:`~vortexnav.nav.source_platform.SourcePlatform`; ``topics``: a
    :class:`vortexnav.io.source.Topics`, None: detected; ``reorder_stamps`` and ``pan_joint``:
    see :class:`vortexnav.io.source.RecordingSource`); it then needs a database of image
    features. Its ``/tf`` is the recording's, with vortexnav's tree (``world -> base_link`` from
    the recorded pose, the camera frames from the pan, the camera pan axis ``delta`` ahead of R)
    when none of the recording's transforms leads to ``base_link``. ``sinks``: also stream every
    recorded message there.
    """
    from vortexnav.database.store import load_database
    from vortexnav.nav.source_platform import open_platform

    options = options or ReplayOptions()
    db = load_database(db_path)
    platform = open_platform(
        recording,
        topics,
        reorder_stamps=reorder_stamps,
        pan_joint=pan_joint,
        camera_forward_m=options.params.delta,
    )
    with compose(
        options, db, db_path, out, recording=recording, platform=platform, force=force,
        sinks=sinks, progress=progress,
    ) as run:  # fmt: skip
        return run.finish(run.drive())
