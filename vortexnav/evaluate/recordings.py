"""``vortexnav evaluate``: read replay recordings (no simulator), compute the metrics and the
Section V claims, draw the paper's figures and write the report. The computing lives in the
pure modules of :mod:`vortexnav.evaluate`; this one does the IO around them (the recordings,
the database, the claims table) and never trusts its input; :mod:`vortexnav.evaluate`
re-exports its public names."""

from __future__ import annotations

import logging
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from vortexnav.database.store import Database, load_database
from vortexnav.errors import RecordingError, VortexnavError
from vortexnav.evaluate import (
    Band,
    ClaimResult,
    ClaimTable,
    RunEvidence,
    RunMetrics,
    analyse_run,
    check_claims,
    compute_metrics,
    load_claims,
    metrics_table,
    paper_scenario,
    write_claims,
    write_metrics,
    write_report,
)
from vortexnav.evaluate.behaviour import RunBehaviour, SensorGeometry, activation_spans

if TYPE_CHECKING:  # the stages (Fig. 4) and the figures import matplotlib: only when drawn
    from vortexnav.evaluate.stages import Stage
    from vortexnav.progress import Progress

__all__ = [
    "EvaluationResult",
    "LoadedRun",
    "behaviour_of",
    "claims_of",
    "default_claims_path",
    "evaluate",
    "load_run",
    "metrics_of",
    "obstacle_shifts",
    "obstacle_tracks",
    "obstacles_drawn",
    "read_stages",
    "run_metrics",
    "sensor_of",
]

log = logging.getLogger(__name__)

DEFAULT_CLAIMS = "datasets/claims/section5.toml"


@dataclass(frozen=True)
class LoadedRun:
    """One replay read back: its /control table, metadata and scenario."""

    path: Path
    name: str
    control: pd.DataFrame
    meta: dict[str, str]
    scenario: object  # vortexnav.world.Scenario


def load_run(recording_path: str | Path, db: Database) -> LoadedRun:
    """Read a replay recording and check that it was made with database ``db``."""
    from vortexnav.io.reader import Recording
    from vortexnav.world.files import parse_scenario, parse_world

    rec = Recording.open(recording_path)
    meta = rec.metadata.get("vortexnav")
    if meta is None or meta.get("stage") != "replay":
        raise RecordingError(f"{recording_path}: not a vortexnav replay (no replay metadata)")
    if "/control" not in rec.topics:
        raise RecordingError(f"{recording_path}: no /control topic (not a replay recording)")
    if meta.get("db_sha256") != db.content_sha256:
        raise RecordingError(
            f"{recording_path}: recorded with database {meta.get('db_sha256', '?')[:12]}..., "
            f"not with {db.path} ({db.content_sha256[:12]}...)"
        )
    control = rec.control_frame()
    try:
        world = parse_world(meta["world"], meta.get("world_file", "world.toml"))
        scenario = parse_scenario(meta["scenario"], meta["scenario_file"], world)
    except (KeyError, tomllib.TOMLDecodeError) as err:
        raise RecordingError(f"{recording_path}: metadata lacks the scenario ({err})") from None
    name = meta.get("scenario_name") or Path(recording_path).stem
    if meta.get("frontend", "ideal") != "ideal":  # image features beside ideal matching
        name += f"-{meta['frontend']}"
    if meta.get("switch_rule", "raw") != "raw":  # variants are named so, set beside the paper
        name += f"-{meta['switch_rule']}"
    if meta.get("noise"):  # a robustness run (vortexnav.nav.noise)
        name += "-noise"
    if meta.get("avoidance") == "false":
        name += "-no-avoidance"
    if meta.get("actuators"):
        name += "-actuators"
    return LoadedRun(Path(recording_path), name, control, dict(meta), scenario)


def metrics_of(run: LoadedRun, db: Database, truth: str | Path | None = None) -> RunMetrics:
    """The run's metrics against :func:`measured_key_poses` (``truth``: the teach recording)."""
    return compute_metrics(
        run.control,
        measured_key_poses(db, truth),
        run.meta.get("completed", "false"),
        stop_reason=run.meta.get("stop_reason"),
        taught_xy=run.scenario.world.path.points,
        closed_path=True,
    )


def sensor_of(run: LoadedRun) -> SensorGeometry:
    """The scanner and grid geometry a run was made with (its world and its metadata)."""
    sc = run.scenario.world.scanner
    base = SensorGeometry()

    def num(key: str, default: float) -> float:
        try:
            return float(run.meta.get(key, default))
        except ValueError:
            return default

    return SensorGeometry(
        range_m=sc.range_m,
        n_rays=sc.n_rays,
        fov_deg=sc.fov_deg,
        mount_forward=sc.mount_forward,
        grid_lateral=num("grid_lateral", base.grid_lateral),
        grid_forward=num("grid_forward", base.grid_forward),
        K=int(num("K", base.K)),
    )


def obstacle_tracks(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Where each obstacle of a replay was, from its ``/obstacles``: name -> (t_ns (n,) int64,
    centres (n, 2) [m], velocities (n, 2) [m/s]), one row per message (every step when an
    obstacle moves, once a second otherwise)."""
    from vortexnav.io.messages import decode_scene
    from vortexnav.io.reader import Recording

    rows: dict[str, list] = {}
    for _, t, msg in Recording.open(path).messages(["/obstacles"]):
        for name, state in decode_scene(msg).items():
            rows.setdefault(name, []).append((t, *state))
    out = {}
    for name, r in rows.items():
        a = np.array([row[1:] for row in r], dtype=float).reshape(-1, 4)
        out[name] = (np.array([row[0] for row in r], dtype=np.int64), a[:, :2], a[:, 2:])
    return out


def obstacle_shifts(run: LoadedRun) -> np.ndarray | None:
    """(n_steps, n_obstacles, 2) [m]: each obstacle's offset from its scenario centre at each
    ``/control`` step (the last ``/obstacles`` at or before it), or None when none moves."""
    obstacles = run.scenario.obstacles
    if not any(getattr(o, "moving", False) for o in obstacles):
        return None
    tracks = obstacle_tracks(run.path)
    t = run.control["t_ns"].to_numpy(np.int64)
    out = np.zeros((len(t), len(obstacles), 2))
    for k, ob in enumerate(obstacles):
        if ob.name not in tracks:
            raise RecordingError(f"{run.path}: /obstacles has no {ob.name!r}")
        times, xy, _ = tracks[ob.name]
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
        out[:, k] = xy[i] - np.asarray(ob.center)
    return out


def obstacles_drawn(run: LoadedRun) -> list:
    """The run's obstacles for its top view: the static ones as the scenario has them, a
    moving one as a mapping with its ``track`` from ``/obstacles`` and the box drawn ``at``
    the step of the robot's closest approach (:mod:`vortexnav.plots.topview`)."""
    obstacles = run.scenario.obstacles
    shifts = obstacle_shifts(run)
    if shifts is None:
        return list(obstacles)
    x, y = (run.control[c].to_numpy(float) for c in ("x", "y"))
    out: list = []
    for k, ob in enumerate(obstacles):
        if not ob.moving:
            out.append(ob)
            continue
        track = np.asarray(ob.center) + shifts[:, k]
        d = np.hypot(track[:, 0] - x, track[:, 1] - y)
        at = int(np.nanargmin(d)) if np.isfinite(d).any() else 0
        out.append(
            {"name": ob.name, "center": ob.center, "size": ob.size, "yaw": ob.yaw,
             "color": ob.color, "track": track, "at": at}
        )  # fmt: skip
    return out


def behaviour_of(run: LoadedRun, h_threshold: float = 0.01) -> RunBehaviour:
    """What the run did around each of its obstacles (see :mod:`vortexnav.evaluate.behaviour`);
    moving ones where the recording has them at each step."""
    return analyse_run(
        run.control,
        run.scenario.obstacles,
        taught_xy=run.scenario.world.path.points,
        sensor=sensor_of(run),
        h_threshold=h_threshold,
        shifts=obstacle_shifts(run),
    )


def claims_of(
    run: LoadedRun, metrics: RunMetrics, table: ClaimTable, behaviour: RunBehaviour | None = None
) -> list[ClaimResult]:
    """The Section V claims of the run's paper scenario, checked (empty for other runs)."""
    scenario = paper_scenario(run.name)
    if scenario is None or not table.for_scenario(scenario):
        return []
    behaviour = behaviour or behaviour_of(run, table.settings["h_threshold"])
    evidence = RunEvidence(run.control, metrics, behaviour, run.scenario.world.path.points)
    return check_claims(table, scenario, run.name, evidence)


def read_stages(run: LoadedRun, steps: Sequence[int], n_keys: int) -> list[Stage]:
    """The Fig. 4 stages of ``run`` at ``steps``: current image, key image, grid μ, field f,
    read from its ``/camera/image``, ``/key_image`` and ``/grid`` (f is recomputed from μ with
    the core's vortex field, as the replay did)."""
    from vortexnav.core.grid import GridSpec
    from vortexnav.core.vortex import vortex_field
    from vortexnav.evaluate import stages
    from vortexnav.io.messages import decode_grid
    from vortexnav.io.reader import Recording, decode_jpeg

    control = run.control
    t_of = control["t_ns"].to_numpy(np.int64)
    wanted = {int(t_of[s]): int(s) for s in steps}
    sensor = sensor_of(run)
    cell = float(run.meta.get("cell_size", 0.1))
    spec = GridSpec(cell, sensor.grid_lateral, sensor.grid_forward)
    images: dict[int, bytes] = {}
    keys: dict[int, bytes] = {}
    grids: dict[int, np.ndarray] = {}
    last_key: bytes | None = None
    rec = Recording.open(run.path)
    rec.require_topics(["/camera/image", "/key_image", "/grid"])
    for topic, t, msg in rec.messages(["/camera/image", "/key_image", "/grid"]):
        if topic == "/key_image":
            last_key = bytes(msg.data)
        if t not in wanted:
            continue
        if topic == "/camera/image":
            images[t] = bytes(msg.data)
        elif topic == "/grid":
            grids[t] = decode_grid(msg)
        if last_key is not None:
            keys.setdefault(t, last_key)
    out = []
    for t, s in sorted(wanted.items(), key=lambda kv: kv[1]):
        if t not in images or t not in grids or t not in keys:
            raise RecordingError(f"{run.path}: no image, key image or grid at iteration {s}")
        row = control.iloc[s]
        mu = grids[t].astype(float)
        out.append(
            stages.Stage(
                step=s,
                image=decode_jpeg(images[t]),
                key_image=decode_jpeg(keys[t]),
                key_index=int(row["key_index"]),
                n_keys=n_keys,
                mu=mu,
                f=vortex_field(spec, mu),
                pose=(float(row["x"]), float(row["y"]), float(row["theta"])),
                path_xy=control[["x", "y"]].to_numpy(float)[: s + 1],
                H=float(row["H"]),
                e_px=float(row["e_px"]),
                phi=float(row["phi"]),
                alpha=float(row.get("alpha_field", row["alpha"])),
            )
        )
    return out


def _fig4_stages(
    runs: Mapping[str, LoadedRun], behaviours: Mapping[str, RunBehaviour], n_keys: int
) -> tuple[str, list[Stage], str] | None:
    """Fig. 4 of the paper: scenario A around the gray obstacle (else its first activation)."""
    name = next((n for n in runs if n == "A"), None) or next(
        (n for n in runs if paper_scenario(n) == "A"), None
    )
    if name is None:
        return None
    run, b = runs[name], behaviours[name]
    obstacle = (
        "gray" if b.first_active("gray") is not None else next(iter(b.activation_order()), None)
    )
    if obstacle is None:
        return None
    from vortexnav.evaluate.stages import stage_steps

    try:
        return name, read_stages(run, stage_steps(b, obstacle, len(run.control)), n_keys), obstacle
    except RecordingError as err:  # an old or partial recording: no Fig. 4, said so
        log.warning("Fig. 4 not drawn: %s", err)
        return None


def default_claims_path() -> Path | None:
    """The shipped claims table of Section V (None if this install lacks it)."""
    from vortexnav.resources import shipped

    try:
        return shipped(DEFAULT_CLAIMS)
    except VortexnavError:
        return None


def true_key_poses(teach_path: str | Path, db: Database) -> np.ndarray | None:
    """(N, 3) true poses (x [m], y [m], theta [rad], world frame) where ``db``'s key images
    were taken, from the ``/ground_truth/pose`` of its teach recording (a simulated drive whose
    recorded odometry drifts: the database's key poses are that odometry's); None when the
    recording has no such topic (its key poses are the truth, or there is none).
    RecordingError when a key image's time has no true pose."""
    from vortexnav.io import topics
    from vortexnav.io.reader import Recording

    with Recording(teach_path) as rec:
        if rec.message_count(topics.GROUND_TRUTH_POSE) == 0:
            return None
        truth = {}
        for _, t_ns, msg in rec.messages([topics.GROUND_TRUTH_POSE]):
            q = msg.pose.orientation
            truth[t_ns] = (msg.pose.position.x, msg.pose.position.y, 2.0 * np.arctan2(q.z, q.w))
    missing = [k.t_ns for k in db.keys if k.t_ns not in truth]
    if missing:
        raise RecordingError(
            f"{teach_path}: {topics.GROUND_TRUTH_POSE} has no pose at key image time(s) "
            f"t_ns={missing[:3]}: not the teach recording of {db.path}"
        )
    return np.array([truth[k.t_ns] for k in db.keys], dtype=float)


def measured_key_poses(db: Database, truth: str | Path | None = None) -> np.ndarray:
    """(N, 3) key poses a run is measured against: with ``truth`` (the database's teach
    recording) the key images' true poses when it has them (:func:`true_key_poses`), else
    the database's."""
    poses = true_key_poses(truth, db) if truth is not None else None
    return np.asarray(db.key_poses) if poses is None else poses


def run_metrics(
    recording_path: str | Path,
    db_path: str | Path | Database,
    truth: str | Path | None = None,
) -> RunMetrics:
    """Metrics of one replay recording; with ``truth`` (the database's teach recording) Δ and
    the key-image measures against the key images' true poses when it has them
    (:func:`true_key_poses`)."""
    db = db_path if isinstance(db_path, Database) else load_database(db_path)
    return metrics_of(load_run(recording_path, db), db, truth)


@dataclass(frozen=True)
class EvaluationResult:
    out: Path
    metrics: dict[str, RunMetrics]
    report: Path
    claims: tuple[ClaimResult, ...] = ()

    def to_pandas(self) -> pd.DataFrame:
        return metrics_table(self.metrics, with_paper=True)


def evaluate(
    recordings: Sequence[str | Path],
    db_path: str | Path,
    out: str | Path,
    *,
    notes: Mapping[str, str] | None = None,
    preamble: str | None = None,
    band: Band | None = None,
    force: bool = False,
    claims: str | Path | None = None,
    progress=None,
    truth: str | Path | None = None,
) -> EvaluationResult:
    """Evaluate replay recordings against database ``db_path`` into the folder ``out``:
    ``<run>/metrics.json``, ``metrics.json``, ``metrics.csv``, figures (PNG + SVG), report.md,
    and ``claims.json``/``claims.csv``: every run named after a paper scenario checked against
    the Section V claims table ``claims`` (default: the shipped ``datasets/claims/section5.toml``).
    ``progress``: see :mod:`vortexnav.progress` (recordings read, then the figures).
    ``truth``: the database's teach recording; when it has true poses (a teach whose odometry
    drifts, :func:`true_key_poses`) the metrics (Δ, the key-image measures) are measured
    against the key images' true poses; the figures draw the database's key poses.
    """
    from vortexnav.io.writer import atomic_output_dir
    from vortexnav.progress import Progress

    if not recordings:
        raise RecordingError("evaluate: no recording given")
    db = load_database(db_path)
    bar = Progress(len(recordings) + 1, "evaluate", "steps", progress)
    runs = _load_runs(recordings, db, bar)
    metrics = {name: metrics_of(run, db, truth) for name, run in runs.items()}
    claims_path = Path(claims) if claims is not None else default_claims_path()
    table = load_claims(claims_path) if claims_path is not None else None
    h_threshold = table.settings["h_threshold"] if table else 0.01
    behaviours = {n: behaviour_of(run, h_threshold) for n, run in runs.items()}
    checked = (
        [r for n, run in runs.items() for r in claims_of(run, metrics[n], table, behaviours[n])]
        if table
        else []
    )
    spans = {
        n: activation_spans(run.control["H"].to_numpy(float), behaviours[n])
        for n, run in runs.items()
    }
    bar.set_postfix_str("figures")
    # here, not at the top: matplotlib costs a sweep worker's start-up ~0.4 s, and workers only
    # compute metrics
    from vortexnav.evaluate.figures import standard_figures

    with bar, atomic_output_dir(out, force=force) as tmp:
        figures = standard_figures(
            tmp, **_figure_inputs(runs, db, metrics, behaviours, spans, h_threshold)
        )
        write_metrics(tmp, metrics, band=band)
        if checked:
            write_claims(tmp, checked)
        write_report(
            tmp,
            metrics,
            figures=figures,
            notes=notes,
            band=band,
            preamble=preamble,
            claims=checked,
        )
        bar.update(1)
    out = Path(out)
    log.info("evaluation of %d runs written to %s", len(runs), out)
    return EvaluationResult(out, metrics, out / "report.md", tuple(checked))


def _load_runs(
    recordings: Sequence[str | Path], db: Database, bar: Progress
) -> dict[str, LoadedRun]:
    """Every recording read and checked against ``db``, by run name (the file's stem when two
    runs have the same name; a third is an error)."""
    runs: dict[str, LoadedRun] = {}
    for path in recordings:
        bar.set_postfix_str(Path(path).name)
        run = load_run(path, db)
        name = run.name if run.name not in runs else Path(path).stem
        if name in runs:
            raise RecordingError(f"{path}: two recordings are named {name!r}")
        runs[name] = run
        bar.update(1)
    return runs


def _figure_inputs(
    runs: Mapping[str, LoadedRun],
    db: Database,
    metrics: Mapping[str, RunMetrics],
    behaviours: Mapping[str, RunBehaviour],
    spans: Mapping[str, list[tuple[int, int, str]]],
    h_threshold: float,
) -> dict[str, Any]:
    """The arguments of :func:`~vortexnav.evaluate.figures.standard_figures` but its folder:
    the runs' tables, the world of the first run, the database's key poses, Fig. 4's stages."""
    first = next(iter(runs.values()))
    world = first.scenario.world
    return dict(
        controls={n: r.control for n, r in runs.items()},
        taught_xy=world.path.points,
        features_xy=world.features[:, :2],
        obstacles={n: obstacles_drawn(r) for n, r in runs.items()},
        key_poses=db.key_poses,
        tau_px=db_tau(first),
        spans=spans,
        e_means={n: m.e_mean_px for n, m in metrics.items()},
        scanner={
            "range_m": world.scanner.range_m,
            "fov_deg": world.scanner.fov_deg,
            "mount_forward": world.scanner.mount_forward,
        },
        h_threshold=h_threshold,
        stages=_fig4_stages(runs, behaviours, db.n_keys),
    )


def db_tau(run: LoadedRun) -> float:
    try:
        return float(run.meta.get("tau_px", "10.0"))
    except ValueError:
        return 10.0
