"""teach, build-db and replay: parse options, call the library, print a one-line summary."""

from __future__ import annotations

import math

import click

from vortexnav import resources
from vortexnav.cli import progress_mode
from vortexnav.cli.sections import SectionedCommand, option
from vortexnav.cli.types import SEED, FiniteFloat, positive
from vortexnav.nav.choices import (
    AVOIDANCE_NAMES,
    LOG_LEVELS,
    PRIMARY_TASK_SUMMARIES,
    RENDERERS,
    SWITCH_RULE_SUMMARIES,
    VISION_MODES,
)
from vortexnav.params import Params, parse_overrides

# the sections of the commands' --help (vortexnav.cli.sections)
IO = "Inputs and outputs"
DRIVE = "Teach drive"
SELECTION = "Key-image selection"
FRONTEND = "Front-end"
RUN = "Run and controller"
NOISE = "Noise and actuators"
VARIANTS = "Variants"
VISION = "Vision"
TOPICS = "Recordings of other programs"
LOGGING = "Logging and live view"

VISION_OPTION = option(
    VISION,
    "--vision",
    type=click.Choice(VISION_MODES),
    default="rendered",
    show_default=True,
    help="How features are seen: rendered (the paper's pipeline) or analytic (ideal features "
    "from geometry, for Monte-Carlo sweeps; never the default).",
)

RENDERER_OPTION = option(
    VISION,
    "--renderer",
    type=click.Choice(RENDERERS),
    default=None,
    help="Draw the camera frames with this renderer instead of the world's [camera] renderer "
    "(tiny: pybullet's tiny renderer; numpy: true spheres and boxes ray-cast in numpy, for "
    "worlds of flat ground, spheres, posters and boxes); recorded in the metadata. The world "
    "and its hash stay the same, so a database taught with one renderer replays with the other.",
)


@click.command(cls=SectionedCommand)
@option(
    IO,
    "--world",
    default=resources.DEFAULT_WORLD,
    show_default=True,
    type=click.Path(dir_okay=False),
    help="World TOML file: the taught path, the features, the sensors (datasets/... names "
    "the shipped files when no such file is here).",
)
@option(
    IO, "--out", required=True, type=click.Path(dir_okay=False), help="MCAP recording to write."
)
@option(
    DRIVE,
    "--seed",
    default=0,
    show_default=True,
    type=SEED,
    help="Seed recorded with the run (>= 0).",
)
@option(
    DRIVE,
    "--v-hat",
    default=2.0,
    show_default=True,
    type=positive(max=30.0),
    help="Teach speed [m/s], in (0, 30]: at most the 1 m look-ahead per 30 Hz step.",
)
@option(
    DRIVE,
    "--odom-drift",
    "odom_drift",
    multiple=True,
    metavar="KEY=VALUE",
    help="Opt-in wheel-odometry drift of the recorded /robot/pose, seeded by --seed "
    "(repeatable, each key once): scale_pct, yaw_deg_per_m, noise_pct, "
    "yaw_noise_deg_per_sqrt_m (vortexnav.nav.noise.OdometryDrift); /tf keeps the true pose.",
)
@VISION_OPTION
@RENDERER_OPTION
@option(IO, "--force", is_flag=True, help="Overwrite an existing --out.")
def teach(
    world: str,
    out: str,
    seed: int,
    v_hat: float,
    odom_drift: tuple[str, ...],
    vision: str,
    renderer: str | None,
    force: bool,
) -> None:
    """Drive the taught path once in pybullet and record it to MCAP.

    Records /camera/image, /camera/calibration, /camera/features, /scan, /tf and /robot/pose at
    30 Hz, plus a 'vortexnav' metadata record. Open the file in Foxglove to see it.
    """
    from vortexnav.io.atomic import check_output_path
    from vortexnav.nav.noise import OdometryDrift
    from vortexnav.pipeline.teach import teach as run

    world = resources.resolve(world)
    check_output_path(out, force, directory=False, inputs=[world])
    drift = OdometryDrift.from_items(odom_drift) if odom_drift else None
    r = run(
        world, out, seed=seed, v_hat=v_hat, force=force, progress=progress_mode(), vision=vision,
        odom_drift=drift, renderer=renderer,
    )  # fmt: skip
    click.echo(f"teach: {r.steps} steps, {r.length_m:.1f} m in {r.duration_s:.1f} s -> {r.path}")


def topic_options(*, pan: bool = False):
    """--image-topic, --info-topic, --scan-topic, --pose-topic and --reorder-stamps (recordings
    of other programs); with ``pan`` also --joint-topic and --pan-joint."""
    from vortexnav.io.topics import ROLES

    roles = [r for r in ROLES if pan or r != "joint"]

    def add(fn):
        if pan:
            fn = option(
                TOPICS,
                "--pan-joint",
                default=None,
                metavar="NAME",
                help="The camera pan is this joint's position in the JointState topic, "
                "interpolated to each frame; default: the base_link -> camera_pan transform "
                "when the recording has one, else 0 (a fixed camera).",
            )(fn)
        fn = option(
            TOPICS,
            "--reorder-stamps",
            is_flag=True,
            help="Sort the image, pose (and joint-state) messages by stamp instead of refusing "
            "stamps that go back or repeat (a repeated stamp's later messages are dropped).",
        )(fn)
        for role in reversed(roles):
            extra = " (read with --pan-joint)" if role == "joint" else ""
            fn = option(
                TOPICS,
                f"--{role}-topic",
                f"{role}_topic",
                default=None,
                metavar="TOPIC",
                help=f"The {role} topic ({', '.join(ROLES[role])}){extra}; default: the only one.",
            )(fn)
        return fn

    return add


def _topics(names: dict):
    """A Topics from the --*-topic options, None when none is given."""
    from vortexnav.io.source import Topics

    chosen = {k.removesuffix("_topic"): v for k, v in names.items() if v is not None}
    return Topics(**chosen) if chosen else None


@click.command("build-db", cls=SectionedCommand)
@click.argument("recording", type=click.Path())
@option(
    IO, "--out", required=True, type=click.Path(file_okay=False), help="Database folder to write."
)
@option(
    SELECTION,
    "--spacing-m",
    default=None,
    type=positive(max=1000.0),
    help="Odometry travelled between consecutive key images [m] (default 60/32 = 1.875 m).",
)
@option(
    SELECTION,
    "--spacing-px",
    default=None,
    type=positive(max=1000.0),
    help="Image error that makes the next key image [px] (default 60 px).",
)
@option(
    SELECTION,
    "--min-shared",
    default=None,
    type=FiniteFloat(min=0.0, min_open=True, max=1.0),
    help="Fraction of features a frame must share with the last key image, in (0, 1] "
    "(default 0.5).",
)
@option(
    FRONTEND,
    "--features",
    type=click.Choice(["ideal", "orb", "sift"]),
    default="ideal",
    show_default=True,
    help="Front-end: ideal matching of /camera/features (the paper's), or ORB / SIFT keypoints "
    "detected on the camera images (then /camera/features is not needed; the only choice for "
    "a recording made by another program, e.g. a ROS 2 bag).",
)
@topic_options()
@option(IO, "--force", is_flag=True, help="Replace an existing non-empty --out.")
def build_db(
    recording: str,
    out: str,
    spacing_m: float | None,
    spacing_px: float | None,
    min_shared: float | None,
    features: str,
    force: bool,
    reorder_stamps: bool,
    **topic_names: str | None,
) -> None:
    """Select key images from a teach recording and store their features (no simulator).

    The next key image is the first frame --spacing-m past the last one, or --spacing-px of
    image error from it, or sharing less than --min-shared of its features (defaults: those of
    the front-end).

    The recording may be vortexnav's own, a ROS 2 bag (its directory, with metadata.yaml;
    sqlite3 or mcap storage; or one .db3/.mcap file), a ROS 1 .bag or a folder of the .bag
    files of one recording split across them (sensor_msgs Image or
    CompressedImage, CameraInfo, nav_msgs Odometry or geometry_msgs PoseStamped) or a
    Foxglove-schema MCAP of another program; topics are detected when there is one of each
    type, else named with the --*-topic options. Example for a real bag:

    \b
        vortexnav build-db bag/ --features orb --image-topic /camera/image_raw
        --out runs/robot-db
    """
    from vortexnav.database.store import SelectionRule
    from vortexnav.pipeline.build_db import build_database

    given = {"spacing_m": spacing_m, "max_e_px": spacing_px, "min_shared": min_shared}
    given = {k: v for k, v in given.items() if v is not None}
    rule = SelectionRule(**given) if given else None  # None: the default of the front-end
    topics = _topics(topic_names)
    db = build_database(
        recording,
        out,
        rule=rule,
        force=force,
        features=features,
        topics=topics,
        progress=progress_mode(),
        reorder_stamps=reorder_stamps,
    )
    click.echo(f"build-db: {db.n_keys} key images ({db.frontend}) -> {db.path}")


@click.command(cls=SectionedCommand)
@option(
    IO,
    "--db",
    "db",
    required=True,
    type=click.Path(file_okay=False),
    help="Key-image database folder (from build-db).",
)
@option(
    IO,
    "--scenario",
    type=click.Path(dir_okay=False),
    help="Scenario TOML file (names its world and lists obstacles); datasets/... names the "
    "shipped files when no such file is here. Required unless --from-recording.",
)
@option(
    IO,
    "--from-recording",
    "recording",
    type=click.Path(),
    help="Instead of simulating, run the navigator open loop on this recorded drive and log what "
    "it would have commanded at every frame: a vortexnav recording, or a ROS 1 / ROS 2 bag (a "
    "bag directory or file) / Foxglove MCAP of another program (then with a database of image "
    "features; topics as for build-db).",
)
@option(
    IO, "--out", required=True, type=click.Path(dir_okay=False), help="MCAP recording to write."
)
@option(
    RUN,
    "--seed",
    default=0,
    show_default=True,
    type=SEED,
    help="Seed of the run's random generator (>= 0).",
)
@option(
    RUN,
    "--param",
    "params",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a controller parameter, e.g. --param beta=0.3 (repeatable, each key once).",
)
@option(
    NOISE,
    "--noise",
    "noise",
    multiple=True,
    metavar="KEY=VALUE",
    help="Opt-in sensor/matching noise, seeded by --seed (repeatable, each key once): "
    "image_sigma [grey levels], blur_px (<= 50), brightness_gain, brightness_offset, "
    "scan_sigma_m, scan_drop, feature_dropout, outlier_fraction (vortexnav.nav.noise); recorded in "
    "the metadata.",
)
@option(
    RUN,
    "--no-avoidance",
    is_flag=True,
    help="Force H = 0: visual path following only (the baseline); the same as --avoidance none.",
)
@option(
    VARIANTS,
    "--avoidance",
    "avoidance",
    type=click.Choice(list(AVOIDANCE_NAMES)),
    default=None,
    help="Obstacle avoidance: vortex (the paper's vortex field, the default), tentacles (arcs "
    "over the grid, the safest one's curvature), tentacles-predict (the tentacles with the "
    "obstacle observer's velocity predictions), tentacles-predict-static (the same, the observer "
    "testing whether a tracked surface moved) or none (H = 0). See docs/avoidance.md.",
)
@option(
    VARIANTS,
    "--switch-rule",
    type=click.Choice(list(SWITCH_RULE_SUMMARIES)),
    default="raw",
    show_default=True,
    help="Key-image switching: "
    + "; ".join(f"{name} ({summary})" for name, summary in SWITCH_RULE_SUMMARIES.items())
    + ". All but raw are opt-in variants.",
)
@option(
    NOISE,
    "--actuators",
    is_flag=True,
    help="Opt-in: rate and acceleration limits of the base and the pan unit after law (13) "
    "(vortexnav.nav.actuators.ActuatorLimits defaults); the applied values go to *_applied.",
)
@option(
    VARIANTS,
    "--safety-stop",
    is_flag=True,
    help="Opt-in variant: v_hat ramps down to 0 when no heading is free or the way ahead is "
    "short (the paper's 'set v_hat = 0'), back up when it clears; stops as 'blocked' when it "
    "stays stopped (vortexnav.nav.safety).",
)
@option(
    VARIANTS,
    "--primary",
    type=click.Choice(list(PRIMARY_TASK_SUMMARIES)),
    default="paper",
    show_default=True,
    help="Primary task: "
    + "; ".join(f"{name} ({summary})" for name, summary in PRIMARY_TASK_SUMMARIES.items())
    + ". All but paper are opt-in variants (vortexnav.nav.primary).",
)
@option(
    RUN,
    "--max-time",
    default=None,
    type=positive(),
    help="Time limit [s], at least one control period (default: 2 x the teach time + 10 s).",
)
@topic_options(pan=True)
@option(
    LOGGING,
    "--live",
    is_flag=True,
    help="Also stream every topic to the Foxglove app (WebSocket, ws://localhost:PORT) while "
    "the replay runs; needs pip install 'vortexnav[live]'.",
)
@option(
    LOGGING,
    "--port",
    default=8765,
    show_default=True,
    type=click.IntRange(0, 65535),
    help="Port of the --live server (0: any free port).",
)
@VISION_OPTION
@RENDERER_OPTION
@option(
    VISION,
    "--image-rate",
    default=None,
    type=float,
    help="With --vision analytic: camera images rendered per second for the recording "
    "(0: none; default 2).",
)
@option(
    VISION,
    "--image-tracking/--no-image-tracking",
    default=None,
    help="With an ORB/SIFT database: carry the matched pairs over from frame to frame between "
    "full matches (pyramidal Lucas-Kanade, every point refined against the key image again; "
    "vortexnav.vision.tracking), or match every frame in full. Default: tracking with ORB, "
    "full matches with SIFT (it keeps too few pairs to track them).",
)
@option(
    LOGGING,
    "--log",
    "log_level",
    type=click.Choice(list(LOG_LEVELS)),
    default="full",
    show_default=True,
    help="What the recording keeps: full (every topic) or light (/control with every field, "
    "/robot/pose, /obstacles and the metadata: what evaluate and the sweep reports read; no "
    "images, features, scan, TF, grid, vortex, key image; for sweeps and Monte-Carlo studies).",
)
@option(IO, "--force", is_flag=True, help="Overwrite an existing --out.")
def replay(
    db: str,
    scenario: str | None,
    recording: str | None,
    out: str,
    seed: int,
    params: tuple[str, ...],
    noise: tuple[str, ...],
    no_avoidance: bool,
    avoidance: str | None,
    switch_rule: str,
    actuators: bool,
    safety_stop: bool,
    primary: str,
    max_time: float | None,
    live: bool,
    port: int,
    vision: str,
    renderer: str | None,
    image_rate: float | None,
    image_tracking: bool | None,
    log_level: str,
    force: bool,
    reorder_stamps: bool,
    pan_joint: str | None,
    **topic_names: str | None,
) -> None:
    """Replay the taught visual path among a scenario's obstacles, closed loop, to MCAP (or,
    with --from-recording, open loop on a recorded drive)."""
    from vortexnav.io.atomic import check_output_path
    from vortexnav.pipeline.replay import replay as run
    from vortexnav.pipeline.replay import replay_recording
    from vortexnav.world import referenced_world

    if (scenario is None) == (recording is None):
        raise click.UsageError("give exactly one of --scenario and --from-recording")
    chosen = [k for k, v in topic_names.items() if v is not None]
    if scenario is not None and (chosen or reorder_stamps or pan_joint is not None):
        raise click.UsageError(
            "the --*-topic, --reorder-stamps and --pan-joint options need --from-recording"
        )
    if recording is not None and renderer is not None:
        raise click.UsageError("--renderer draws a closed-loop run's frames: it needs --scenario")
    if no_avoidance and avoidance not in (None, "none"):
        raise click.UsageError(f"--no-avoidance contradicts --avoidance {avoidance}")
    method = "none" if no_avoidance else (avoidance or "vortex")
    opts = _replay_options(
        params=params, noise=noise, seed=seed, avoidance=method, max_time=max_time,
        switch_rule=switch_rule, safety_stop=safety_stop, primary=primary, actuators=actuators,
        vision=vision, image_rate=image_rate, log_level=log_level, image_tracking=image_tracking,
        renderer=renderer,
    )  # fmt: skip
    if scenario is not None:
        scenario = str(resources.resolve(scenario))
    inputs = [db, recording] if scenario is None else [db, scenario, referenced_world(scenario)]
    check_output_path(out, force, directory=False, inputs=inputs)
    sinks = _live_sinks(port) if live else ()
    run_args = {"options": opts, "force": force, "progress": progress_mode(), "sinks": sinks}
    try:
        if recording is not None:
            source = {"reorder_stamps": reorder_stamps, "pan_joint": pan_joint}
            r = replay_recording(
                recording, db, out, topics=_topics(topic_names), **source, **run_args
            )
        else:
            r = run(db, resources.resolve(scenario), out, **run_args)
    finally:
        for sink in sinks:
            sink.close()
    click.echo(_summary(r))


def _summary(r) -> str:
    """One line on a replay: closed loop, what the run did (distance to the final key image,
    contacts); open loop (a recording), only what the navigator saw and commanded."""
    e = "n/a" if math.isnan(r.e_mean_px) else f"{r.e_mean_px:.1f} px"
    if not r.closed_loop:
        return (
            f"open loop: {r.stop_reason}, {r.steps} frames, {r.steps} commands "
            f"({r.matched_steps} from matched features), {r.key_images_reached} of {r.n_keys} "
            f"key images reached, e_mean {e} -> {r.path}"
        )
    return (
        f"replay: {r.stop_reason}, {r.key_images_reached} key images, {r.steps} steps, "
        f"e_mean {e}, delta {r.delta_cm:.0f} cm, collision steps {r.collisions}, "
        f"min clearance {r.min_clearance_m:.2f} m -> {r.path}"
    )


def _replay_options(
    *,
    params: tuple[str, ...],
    noise: tuple[str, ...],
    seed: int,
    avoidance: str,
    max_time: float | None,
    switch_rule: str,
    safety_stop: bool,
    primary: str,
    actuators: bool,
    vision: str,
    image_rate: float | None,
    log_level: str,
    image_tracking: bool | None = None,
    renderer: str | None = None,
):
    """The :class:`vortexnav.pipeline.replay.ReplayOptions` of ``replay``'s options."""
    from vortexnav.nav.actuators import ActuatorLimits
    from vortexnav.nav.noise import NoiseSpec
    from vortexnav.pipeline.replay import ReplayOptions

    noise_spec = NoiseSpec.from_items(noise) if noise else None
    return ReplayOptions(
        params=Params().with_overrides(parse_overrides(params)),
        avoidance=avoidance,
        seed=seed,
        max_time_s=max_time,
        switch_rule=switch_rule,
        vision=vision,
        image_rate_hz=image_rate,
        actuators=ActuatorLimits() if actuators else None,
        safety_stop=safety_stop,
        noise=noise_spec,
        primary=primary,
        log=log_level,
        image_tracking=image_tracking,
        renderer=renderer,
    )


def _live_sinks(port: int) -> tuple:
    """The --live sink: a Foxglove WebSocket server on ``port``."""
    from vortexnav.io.live import LiveSink

    sinks = (LiveSink(port),)
    click.echo(f"live view: open {sinks[0].url} in the Foxglove app", err=True)
    return sinks


COMMANDS = [teach, build_db, replay]
