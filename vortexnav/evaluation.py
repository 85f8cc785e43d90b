"""``vortexnav evaluate``: read replay recordings (no simulator), compute the metrics, draw the
paper's figures and write the report. The computing lives in :mod:`vortexnav.evaluate`; this
module does the IO around it and never trusts its input."""

from __future__ import annotations

import logging
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from vortexnav.database import Database, load_database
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
    standard_figures,
    write_claims,
    write_metrics,
    write_report,
)
from vortexnav.evaluate.behaviour import SensorGeometry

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
    from vortexnav.world import parse_scenario, parse_world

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
    if meta.get("switch_rule", "raw") != "raw":  # variants are named so, set beside the paper
        name += f"-{meta['switch_rule']}"
    if meta.get("avoidance") == "false":
        name += "-no-avoidance"
    return LoadedRun(Path(recording_path), name, control, dict(meta), scenario)


def metrics_of(run: LoadedRun, db: Database) -> RunMetrics:
    return compute_metrics(
        run.control,
        db.key_poses,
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


def claims_of(run: LoadedRun, metrics: RunMetrics, table: ClaimTable) -> list[ClaimResult]:
    """The Section V claims of the run's paper scenario, checked (empty for other runs)."""
    scenario = paper_scenario(run.name)
    if scenario is None or not table.for_scenario(scenario):
        return []
    taught = run.scenario.world.path.points
    behaviour = analyse_run(
        run.control,
        run.scenario.obstacles,
        taught_xy=taught,
        sensor=sensor_of(run),
        h_threshold=table.settings["h_threshold"],
    )
    evidence = RunEvidence(run.control, metrics, behaviour, taught)
    return check_claims(table, scenario, run.name, evidence)


def default_claims_path() -> Path | None:
    """The shipped claims table of Section V (None if this install lacks it)."""
    from vortexnav.resources import shipped

    try:
        return shipped(DEFAULT_CLAIMS)
    except VortexnavError:
        return None


def run_metrics(recording_path: str | Path, db_path: str | Path | Database) -> RunMetrics:
    """Metrics of one replay recording."""
    db = db_path if isinstance(db_path, Database) else load_database(db_path)
    return metrics_of(load_run(recording_path, db), db)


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
) -> EvaluationResult:
    """Evaluate replay recordings against database ``db_path`` into the folder ``out``:
    ``<run>/metrics.json``, ``metrics.json``, ``metrics.csv``, figures (PNG + SVG), report.md,
    and ``claims.json``/``claims.csv``: every run named after a paper scenario checked against
    the Section V claims table ``claims`` (default: the shipped ``datasets/claims/section5.toml``).
    """
    from vortexnav.io.writer import atomic_output_dir

    if not recordings:
        raise RecordingError("evaluate: no recording given")
    db = load_database(db_path)
    runs: dict[str, LoadedRun] = {}
    for path in recordings:
        run = load_run(path, db)
        name = run.name if run.name not in runs else Path(path).stem
        if name in runs:
            raise RecordingError(f"{path}: two recordings are named {name!r}")
        runs[name] = run
    metrics = {name: metrics_of(run, db) for name, run in runs.items()}
    claims_path = Path(claims) if claims is not None else default_claims_path()
    table = load_claims(claims_path) if claims_path is not None else None
    checked = (
        [r for n, run in runs.items() for r in claims_of(run, metrics[n], table)] if table else []
    )
    first = next(iter(runs.values()))
    world = first.scenario.world
    with atomic_output_dir(out, force=force) as tmp:
        figures = standard_figures(
            tmp,
            {n: r.control for n, r in runs.items()},
            taught_xy=world.path.points,
            features_xy=world.features[:, :2],
            obstacles={n: r.scenario.obstacles for n, r in runs.items()},
            key_poses=db.key_poses,
            tau_px=db_tau(first),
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
    out = Path(out)
    log.info("evaluation of %d runs written to %s", len(runs), out)
    return EvaluationResult(out, metrics, out / "report.md", tuple(checked))


def db_tau(run: LoadedRun) -> float:
    try:
        return float(run.meta.get("tau_px", "10.0"))
    except ValueError:
        return 10.0
