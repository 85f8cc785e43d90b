"""A sweep's plan: the teach drives and the replays a spec asks for, each with its identity (the
hash its cached result is found by)."""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vortexnav.errors import ConfigError, VortexnavError
from vortexnav.sweep.spec import SweepSpec, _fail
from vortexnav.world.layouts import (
    layout_boxes,
    scenario_text,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TeachTask:
    feature_seed: int | None
    world_file: str
    teach_file: str
    db_dir: str
    vision: str = "rendered"
    features: str = "ideal"  # the database's front-end: "ideal" or an image front-end
    teach_dt_s: float | None = None  # the teach drive's period (None: vortexnav teach's)
    #: the teach drive's odometry drift (OdometryDrift levels), () for none
    teach_odometry: tuple[tuple[str, float], ...] = ()
    renderer: str | None = None  # what draws the frames (None: the world's)


@dataclass(frozen=True)
class RunTask:
    """One replay; everything a worker process needs, picklable."""

    run_id: str
    scenario_name: str
    scenario_text: str
    scenario_file: str  # where the text's relative world path resolves from
    db_dir: str
    feature_seed: int | None
    seed: int
    avoidance: bool | str  # True: vortex, False: none, or a name of nav.avoidance.AVOIDANCE
    params: tuple[tuple[str, float], ...]
    max_time_s: float | None
    run_dir: str
    switch_rule: str = "raw"
    vision: str = "rendered"
    image_rate_hz: float | None = None
    identity_sha256: str = ""  # see run_identity: everything that determines the result
    safety_stop: bool = False
    primary: str = "paper"
    log: str = "full"  # what replay.mcap keeps (vortexnav.nav.choices.LOG_LEVELS)
    noise: tuple[tuple[str, float], ...] = ()  # NoiseSpec levels that differ from no noise
    #: the teach recording whose /ground_truth/pose gives the key images' true poses (a
    #: drifting teach odometry: Delta is measured against them), or None
    truth_file: str | None = None
    renderer: str | None = None  # what draws the frames (None: the world's)


#: where things are, not what they are
_PATH_FIELDS = ("scenario_file", "db_dir", "run_dir", "truth_file")


#: a scenario's top-level ``world`` line naming an absolute path (POSIX or a drive letter)
_ABSOLUTE_WORLD = re.compile(r'(?m)^world\s*=\s*"(?:/|[A-Za-z]:[/\\])[^"\n]*"[ \t]*$')


def portable_scenario_text(text: str) -> str:
    """``text`` with an absolute world path replaced by ``<absolute>``: what a run's identity
    and the reuse of a stored run compare (the world's content is compared apart)."""
    return _ABSOLUTE_WORLD.sub('world = "<absolute>"', text)


def run_identity(
    *,
    scenario_text: str,
    world_text: str,
    database: str,
    params: dict[str, Any],
    max_time_s: float | None,
    seed: int,
    feature_seed: int | None,
    avoidance: bool | str,
    switch_rule: str,
    vision: str = "rendered",
    image_rate_hz: float | None = None,
    safety_stop: bool = False,
    primary: str = "paper",
    log: str = "full",
    noise: tuple[tuple[str, float], ...] = (),
    renderer: str | None = None,
) -> str:
    """SHA-256 over everything that determines a run's result: the scenario and world file
    contents, every controller parameter (the defaults included), the time limit, the seeds,
    the avoidance (the flag, or a method's name), the switch rule, the safety stop (when on),
    the primary task and its revision (when not the paper's), the vision mode and image rate,
    the log level (when light: the recording differs), the renderer (when not the world's), the
    noise levels (when any; the
    odometry's ``odom_*`` not for the paper's primary task, which reads no odometry), the
    database content (its checksum, or for a taught one the world it is taught in and its
    front-end) and the package version. An absolute world path in the scenario text (the
    random layouts name the sweep's world so) is left out, the world's content standing for
    it: a study's identities do not depend on where its files are."""
    from vortexnav import __version__

    identity = {
        "version": __version__,
        "scenario": portable_scenario_text(scenario_text),
        "world": world_text,
        "database": database,
        "params": params,
        "max_time_s": max_time_s,
        "seed": seed,
        "feature_seed": feature_seed,
        "avoidance": avoidance,
        "switch_rule": switch_rule,
        "vision": vision,
        "image_rate_hz": image_rate_hz,
    }
    if safety_stop:  # only when on: the identities of the other runs stay as they were
        identity["safety_stop"] = True
    if primary != "paper":  # likewise
        identity["primary"] = primary
        from vortexnav.nav.primary import PRIMARY_TASKS

        revision = getattr(PRIMARY_TASKS.get(primary), "revision", 1)
        if revision > 1:  # a changed variant is a new run (its old results are not reused)
            identity["primary_revision"] = revision
    if log != "full":  # the recording differs (the result does not): a run of its own
        identity["log"] = log
    levels = dict(run_noise(noise, primary))
    if levels:  # only when any: noiseless runs keep their identities
        identity["noise"] = levels
    if renderer is not None:  # likewise: the world's own renderer keeps them
        identity["renderer"] = renderer
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def run_noise(noise: tuple[tuple[str, float], ...], primary: str) -> tuple[tuple[str, float], ...]:
    """The noise levels a run of ``primary`` is given: the sweep's, but for the paper's task
    without the odometry's ``odom_*`` (its replay measures no odometry: they change nothing,
    and its identity and stored task stay those of the same run without them)."""
    if primary != "paper":
        return noise
    from vortexnav.nav.noise import ODOMETRY_LEVELS

    return tuple((k, v) for k, v in noise if k not in ODOMETRY_LEVELS)


def world_text_with_seed(text: str, seed: int) -> str:
    """The world TOML text with its top-level ``seed`` set (the features are re-drawn)."""
    head, sep, rest = text.partition("\n[")
    if re.search(r"(?m)^seed\s*=.*$", head):
        head = re.sub(r"(?m)^seed\s*=.*$", f"seed = {seed}", head, count=1)
    else:
        head = f"seed = {seed}\n" + head
    return head + sep + rest


def _random_scenarios(spec: SweepSpec) -> Iterator[tuple[str, str]]:
    """(name, scenario TOML text) of the random-obstacle scenarios of every group
    (:mod:`vortexnav.world.layouts`; world path: the sweep's)."""
    from vortexnav.world.files import load_world

    if not any(g.count for g in spec.random_obstacles):
        return
    world = load_world(spec.world)
    half_width = world.robot.body_size[1] / 2
    for ro in spec.random_obstacles:
        if ro.kind == "moving":
            yield from _moving_scenarios(spec, world.path, ro)
            continue
        layouts = layout_boxes(world.path, ro, half_width)
        i = ro.start
        while True:
            try:
                boxes = next(layouts)
            except StopIteration:
                break
            except ConfigError as err:  # no passable layout: the spec's bands are wrong
                raise ConfigError(f"{spec.file}: {err}") from None
            name = f"{ro.prefix}-{i:04d}"
            yield name, scenario_text(name, spec.world.as_posix(), boxes)
            i += 1


def _moving_scenarios(spec: SweepSpec, path, ro) -> Iterator[tuple[str, str]]:
    """(name, scenario TOML text) of a ``kind = "moving"`` group
    (:mod:`vortexnav.world.moving_layouts`), timed for R's progress ``progress_mps`` (0:
    the default desired speed v_hat)."""
    from vortexnav.params import Params
    from vortexnav.world.moving_layouts import moving_layouts, moving_scenario_text

    try:
        draws = moving_layouts(path, ro, ro.progress_mps or Params().v_hat)
        for i, (kind, obstacles) in enumerate(draws, ro.start):
            name = f"{ro.prefix}-{i:04d}"
            yield name, moving_scenario_text(name, spec.world.as_posix(), kind, obstacles)
    except ConfigError as err:
        raise ConfigError(f"{spec.file}: {err}") from None


def _database_identity(spec: SweepSpec, world_text: str) -> str:
    """What a run's database is: for a taught one the world it is taught in, for the spec's
    ``db`` its checksum (ConfigError naming the spec's ``db`` when it is not a database)."""
    if spec.db is None:  # taught by the sweep: a function of the world (and the version)
        taught = "taught:" + hashlib.sha256(world_text.encode()).hexdigest()
        drawn = "" if spec.renderer is None else f":drawn-{spec.renderer}"
        if spec.features == "ideal":
            return taught + drawn
        rate = "" if spec.teach_rate_hz is None else f":{spec.teach_rate_hz:g}hz"
        drift = _teach_odometry_tag(spec)
        return f"{taught}:{spec.features}{rate}" + (f":{drift}" if drift else "") + drawn
    from vortexnav.database.store import load_database

    try:
        return "db:" + load_database(spec.db).content_sha256
    except VortexnavError as err:  # no run could replay it: refused before any is planned
        raise _fail(spec.file, "db", str(err)) from None


def _teach_odometry_tag(spec: SweepSpec) -> str:
    """``odom-`` and 8 hex digits of the teach drive's odometry drift levels ("" for none): a
    drifted teach is a database (and a teach folder) of its own."""
    if not spec.teach_odometry:
        return ""
    text = json.dumps(dict(spec.teach_odometry), sort_keys=True)
    return "odom-" + hashlib.sha256(text.encode()).hexdigest()[:8]


MAX_RUNS = 100_000
"""Runs one sweep plans at most (after ``--limit``): every task is held in memory."""


def count_runs(spec: SweepSpec) -> int:
    """The runs of a sweep: feature draws x scenarios (files and random layouts) x seeds x
    avoidance x methods (switch rules x primary tasks, or ``methods``) x safety stops x the
    parameter grid."""
    n = len(spec.scenarios) + sum(g.count for g in spec.random_obstacles)
    for axis in (
        spec.feature_seeds,
        spec.seeds,
        spec.avoidance,
        spec.method_pairs(),
        spec.safety_stop,
        *(values for _, values in spec.params),
    ):
        n *= len(axis)
    return n


def _scenario_texts(spec: SweepSpec, out: Path) -> Callable[[], Iterator[tuple[str, str, str]]]:
    """An iterable of (name, text, file) of every scenario, the spec's files first, then the
    random layouts, drawn as they are read and kept: every feature draw iterates the same
    ones, and a sweep with ``--limit`` draws only those its runs replay."""
    kept: list[tuple[str, str, str]] = []
    files = ((p.stem, p.read_text(encoding="utf-8"), str(p)) for p in spec.scenarios)
    drawn = ((n, t, str(out / "scenarios" / f"{n}.toml")) for n, t in _random_scenarios(spec))
    fresh = itertools.chain(files, drawn)

    def scenarios() -> Iterator[tuple[str, str, str]]:
        yield from kept
        for item in fresh:
            kept.append(item)
            yield item

    return scenarios


def plan(
    spec: SweepSpec, out: Path, limit: int | None = None
) -> tuple[list[TeachTask], list[RunTask]]:
    """The teach tasks (one per feature seed) and the replay tasks of a sweep; with ``limit``
    the first ``limit`` replays only (and the random layouts they replay: drawn lazily).

    A run's id is a readable label plus the first 10 hex digits of :func:`run_identity`, so a
    changed input gives a new run (the old one is never mistaken for it). ConfigError naming
    the spec when it asks for more than ``MAX_RUNS`` runs."""
    total = count_runs(spec)
    if min(total, limit or total) > MAX_RUNS:
        raise ConfigError(
            f"{spec.file}: {total} runs (feature_seeds x scenarios and random_obstacles counts x "
            f"seeds x avoidance x switch_rules x safety_stop x primary_tasks x params), more "
            f"than {MAX_RUNS}: split the sweep, or run part of it with --limit"
        )
    world_src = spec.world.read_text(encoding="utf-8")
    scenarios = _scenario_texts(spec, out)
    grid = list(itertools.product(*[v for _, v in spec.params])) or [()]
    teach_tasks: list[TeachTask] = []
    runs: list[RunTask] = []
    for fseed in spec.feature_seeds:
        if limit is not None and len(runs) >= limit:
            break
        tag = "world" if fseed is None else f"features-{fseed:03d}"
        if spec.teach_rate_hz is not None:
            tag += f"-{spec.teach_rate_hz:g}hz"
        if spec.teach_odometry:
            tag += "-" + _teach_odometry_tag(spec)
        if spec.renderer is not None:  # drawn by another renderer: a teach of its own
            tag += f"-{spec.renderer}"
        wdir = out / "teach" / tag
        world_file = str(spec.world) if fseed is None else str(wdir / "world.toml")
        db_dir = str(spec.db) if spec.db else str(wdir / "db")
        world_text = world_src if fseed is None else world_text_with_seed(world_src, fseed)
        db_ident = _database_identity(spec, world_text)
        if spec.db is None:
            dt = None if spec.teach_rate_hz is None else 1.0 / spec.teach_rate_hz
            teach_file = str(wdir / "teach.mcap")
            teach_tasks.append(
                TeachTask(
                    fseed, world_file, teach_file, db_dir, spec.vision, spec.features, dt,
                    spec.teach_odometry, spec.renderer,
                )
            )  # fmt: skip
        truth = str(wdir / "teach.mcap") if spec.teach_odometry and spec.db is None else None
        draw = (fseed, tag, world_text, db_dir, db_ident, truth)
        for scenario in scenarios():
            for combo in _combos(spec, grid):
                if limit is not None and len(runs) >= limit:
                    return teach_tasks, runs
                runs.append(_run_task(spec, out, draw, scenario, combo))
    return teach_tasks, runs


def _combos(spec: SweepSpec, grid: list) -> Iterator[tuple]:
    """(seed, avoidance, switch rule, safety stop, primary task, parameter values) of every run
    of one scenario in one draw, in the sweep's order (with ``methods``: each method in place
    of the switch rules x primary tasks)."""
    if spec.methods is None:
        yield from itertools.product(
            spec.seeds,
            spec.avoidance,
            spec.switch_rules,
            spec.safety_stop,
            spec.primary_tasks,
            grid,
        )
        return
    for seed, avoid, (rule, prim), safe, values in itertools.product(
        spec.seeds, spec.avoidance, spec.methods, spec.safety_stop, grid
    ):
        yield seed, avoid, rule, safe, prim, values


def _run_task(spec: SweepSpec, out: Path, draw: tuple, scenario: tuple, combo: tuple) -> RunTask:
    """The replay of one scenario (name, text, file) in one feature ``draw`` (seed, tag, world
    text, database folder and identity, the teach recording of true key poses or None) for
    one ``combo`` of seed, avoidance, switch rule, safety stop, primary task and parameter
    values."""
    from vortexnav.params import Params

    fseed, tag, world_text, db_dir, db_ident, truth = draw
    sname, stext, sfile = scenario
    seed, avoid, rule, safe, prim, values = combo
    pv = tuple(zip([k for k, _ in spec.params], values, strict=True))
    noise = run_noise(spec.noise, prim)
    ident = run_identity(
        scenario_text=stext,
        world_text=world_text,
        database=db_ident,
        params=Params().replace(**dict(pv)).to_dict(),
        max_time_s=spec.max_time_s,
        seed=seed,
        feature_seed=fseed,
        avoidance=avoid,
        switch_rule=rule,
        vision=spec.vision,
        image_rate_hz=spec.image_rate_hz,
        safety_stop=safe,
        primary=prim,
        log=spec.log,
        noise=noise,
        renderer=spec.renderer,
    )
    label = "_".join(
        [sname, tag, f"seed{seed}", _avoid_label(avoid)]
        + ([] if rule == "raw" else [rule])
        + (["safety-stop"] if safe else [])
        + ([] if prim == "paper" else [prim])
        + (["noise"] if noise else [])
        + [f"{k}{v:g}" for k, v in pv]
        + [ident[:10]]
    )
    return RunTask(
        label,
        sname,
        stext,
        sfile,
        db_dir,
        fseed,
        seed,
        avoid,
        pv,
        spec.max_time_s,
        str(out / "runs" / label),
        rule,
        spec.vision,
        spec.image_rate_hz,
        ident,
        safe,
        prim,
        spec.log,
        noise,
        truth,
        spec.renderer,
    )


def _avoid_label(avoid: bool | str) -> str:
    """The run id's avoidance part: ``avoid`` (vortex), ``noavoid`` (none) or the name."""
    if isinstance(avoid, bool):
        return "avoid" if avoid else "noavoid"
    return avoid
