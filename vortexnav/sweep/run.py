"""A whole sweep: plan, schedule the runs on an engine, collect their metrics into one table, time
it."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import itertools
import logging
import os
import resource
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

from vortexnav.errors import ConfigError, OutputError, VortexnavError
from vortexnav.io.atomic import atomic_write_text, check_not_input, check_output_folder
from vortexnav.progress import Progress, ProgressMode
from vortexnav.provenance import runs_by_other_code
from vortexnav.sweep.engines import check_engine_options, make_executor
from vortexnav.sweep.plan import RunTask, TeachTask, plan
from vortexnav.sweep.spec import SweepSpec, load_sweep, with_renderer
from vortexnav.sweep.worker import _teach_and_run, run_task

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SweepResult:
    """A sweep's rows and how it ran: ``timing`` holds the engine, the workers, the elapsed
    wall time [s] from the engine's start to the last run, the workers' CPU time [s] (local
    engine), the runs, the runs replayed (not reused) and the feature draws taught."""

    out: Path
    rows: tuple[dict, ...]
    timing: dict = field(default_factory=dict)

    def to_pandas(self):
        """One row per run, in run_id order, columns in :func:`result_columns` order. In a
        sweep that names an avoidance method besides the flag's two (``avoidances``), the
        ``avoidance`` column holds names throughout (True -> "vortex", False -> "none"), so it
        has one type."""
        import pandas as pd

        rows = list(self.rows)
        if any(isinstance(r.get("avoidance"), str) for r in rows):
            names = {True: "vortex", False: "none"}
            rows = [
                {**r, "avoidance": names.get(r["avoidance"], r["avoidance"])}
                if isinstance(r.get("avoidance"), bool)
                else r
                for r in rows
            ]
        return pd.DataFrame(rows, columns=result_columns(rows))


_ID_COLUMNS = ("run_id", "scenario", "feature_seed", "seed", "avoidance", "switch_rule", "vision")
_END_COLUMNS = ("status", "error", "cached")


def result_columns(rows: list[dict]) -> list[str]:
    """A fixed column order, whatever order the rows' keys come in (fresh or cached runs): the
    run's identity, its parameters (sorted), every metric in RunMetrics order, then status."""

    from vortexnav.evaluate import RunMetrics

    metrics = [f.name for f in fields(RunMetrics)]
    present = {k for r in rows for k in r}
    fixed = set(_ID_COLUMNS) | set(metrics) | set(_END_COLUMNS)
    params = sorted(present - fixed)
    return [*_ID_COLUMNS, *params, *metrics, *_END_COLUMNS]


def _children_cpu_s() -> float:
    """CPU time [s] of this process's finished children (the local pool's workers, once shut
    down)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _timed(fn, *args):
    """Worker: ``fn(*args)`` and where and when it ran: (result, span), span = (pid, start,
    end [s, epoch], CPU [s] of the call). The parent turns the spans into the timeline summary
    of :func:`task_timeline` (worker start-up, gaps, tail)."""
    w0, c0 = time.time(), time.process_time()
    result = fn(*args)
    return result, (os.getpid(), w0, time.time(), time.process_time() - c0)


def task_timeline(spans: list[tuple[int, float, float, float]], t0: float, t1: float) -> dict:
    """Where a sweep's workers spent its elapsed time, from the tasks' spans (:func:`_timed`)
    and the engine's start ``t0`` and the last result's arrival ``t1`` [s, epoch]:

    - ``startup_s``: from the engine's start to each worker's first task, mean over workers
      (interpreter start, imports, the first task's transfer);
    - ``gaps_s``: time between a worker's tasks, summed over workers (waiting for the parent);
    - ``tail_s``: from the first worker to run out of tasks to the end of the last task (a
      worker idle while the last ones run: the batch's tail);
    - ``busy_s``: the tasks' wall time summed over workers; ``task_cpu_s`` their CPU time,
      ``first_task_cpu_s`` that of each worker's first task (which also pays the imports of
      the replay, the simulator and the evaluation, and the first world's parsing);
    - ``utilisation``: busy / (workers x (t1 - t0)).

    Times of one machine's clock: with a remote Dask cluster they compare clocks of several.
    """
    by_pid: dict[int, list[tuple[float, float, float]]] = {}
    for pid, a, b, c in spans:
        by_pid.setdefault(pid, []).append((a, b, c))
    if not by_pid:
        return {}
    firsts, lasts, gaps, busy, first_cpu = [], [], 0.0, 0.0, 0.0
    for items in by_pid.values():
        items.sort()
        firsts.append(items[0][0])
        first_cpu += items[0][2]
        lasts.append(items[-1][1])
        busy += sum(b - a for a, b, _ in items)
        gaps += sum(max(0.0, n[0] - p[1]) for p, n in itertools.pairwise(items))
    n = len(by_pid)
    return {
        "tasks": len(spans),
        "workers_seen": n,
        "startup_s": sum(f - t0 for f in firsts) / n,
        "gaps_s": gaps,
        "tail_s": max(lasts) - min(lasts),
        "busy_s": busy,
        "task_cpu_s": sum(c for *_, c in spans),
        "first_task_cpu_s": first_cpu,
        "utilisation": busy / (n * (t1 - t0)) if t1 > t0 else None,
    }


def _schedule(
    ex, spec, teach_tasks, runs, world_src, progress, spans=None, workers=1, cpu=None, marks=None
):
    """Run the teach tasks and the replays on ``ex`` with no barrier between them: each feature
    draw is one task that teaches it and replays its first run (:func:`_teach_and_run`); its
    other runs are submitted as soon as it is taught; runs of a given database start at once.
    The parent only collects rows (metrics are computed and written by the workers) and each
    task's span (appended to ``spans``).

    It also imports what the report will need (matplotlib: ~0.4 s of CPU) while a core is free,
    so that neither the workers nor the report wait for it: at once when the ``workers`` leave a
    core of the machine's ``cpu`` free, else as soon as a worker is out of tasks (the sweep's
    tail: fewer tasks left than workers, nothing more to submit), else after the last run. On
    cores all busy it would take its CPU time from the workers."""
    world_of = {t.db_dir: t.world_file for t in teach_tasks}
    if spec.db is not None:
        world_of[str(spec.db)] = str(spec.world)
    by_db: dict[str, list[RunTask]] = {}
    for r in runs:
        by_db.setdefault(r.db_dir, []).append(r)
    rows: list[dict] = []
    spans = [] if spans is None else spans
    pending: dict[cf.Future, str] = {}
    for t in teach_tasks:
        mine = by_db.get(t.db_dir, [])
        first = mine[0] if mine else None
        pending[ex.submit(_timed, _teach_and_run, t, world_src, first)] = t.db_dir
    taught = {t.db_dir for t in teach_tasks}
    for db_dir, mine in by_db.items():
        if db_dir not in taught:
            for r in mine:
                pending[ex.submit(_timed, run_task, r, world_of[db_dir])] = ""
    cpus = os.cpu_count() if cpu is None else cpu
    prepared = False
    marks = {} if marks is None else marks  # this process's CPU time when the tail began

    def prepare() -> None:
        nonlocal prepared
        if not prepared:
            from vortexnav.sweep.report import prepare_report

            prepare_report()
            prepared = True

    if cpus is None or workers < cpus:  # a core is free beside the workers
        prepare()
    # teach tasks still out: they may submit more runs, so a short queue is not the tail yet
    teaching = len(teach_tasks)
    with Progress(len(runs), f"sweep {spec.name}", "runs", progress) as bar:
        while pending:
            if not teaching and len(pending) < workers:  # a worker is out of tasks
                marks.setdefault("tail_cpu_s", time.process_time())
                prepare()
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for f in done:
                db_dir = pending.pop(f)
                result, span = f.result()  # a teach that fails ends the sweep, as before
                spans.append(span)
                if db_dir:  # a teach (and its first run)
                    teaching -= 1
                    _, row = result
                    rest = by_db.get(db_dir, [])[1:]
                    for r in rest:
                        pending[ex.submit(_timed, run_task, r, world_of[db_dir])] = ""
                    if not row:
                        continue
                else:
                    row = result
                rows.append(row)
                bar.update(1)
    marks.setdefault("tail_cpu_s", time.process_time())
    prepare()
    return rows


def warm_for_fork(spec: SweepSpec, teach_tasks: list[TeachTask]) -> None:
    """Import what a worker's tasks need and parse the world its runs replay in, here, before
    the local engine forks its workers (:class:`vortexnav.pool.WorkerPool`): they start with it,
    so it is done once, not once per worker on cores that are both busy. Connects no pybullet
    client (a fork stays safe). A world that cannot be read is left to the runs, which record
    the error as before."""
    import vortexnav.evaluate.recordings
    import vortexnav.pipeline.replay
    from vortexnav.sim._pybullet import import_pybullet
    from vortexnav.world.files import load_world

    import_pybullet()
    if teach_tasks:
        import vortexnav.pipeline.teach  # noqa: F401
    if any(t.feature_seed is None for t in teach_tasks) or spec.db is not None:
        with contextlib.suppress(VortexnavError):
            load_world(spec.world)


def _planned_tasks(
    spec: SweepSpec, out: Path, limit: int | None
) -> tuple[list[TeachTask], list[RunTask]]:
    """The sweep's teach tasks and runs (:func:`vortexnav.sweep.plan.plan`); with a ``limit``,
    only the teach tasks of the feature draws that the first ``limit`` runs replay."""
    teach_tasks, runs = plan(spec, out, limit)
    if limit is not None:
        needed = {r.db_dir for r in runs}  # teach only the feature draws these runs replay
        teach_tasks = [t for t in teach_tasks if t.db_dir in needed]
    return teach_tasks, runs


def _write_scenarios(out: Path, runs: list[RunTask]) -> None:
    """Create the output folder ``out`` and write the runs' scenario files that belong under
    it (random layouts) unless already there with the same text."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"output {out}: cannot create it ({err.strerror})") from None
    for r in runs:
        file = Path(r.scenario_file)
        if out in file.parents and (not file.is_file() or file.read_text() != r.scenario_text):
            atomic_write_text(file, r.scenario_text)


def _reused_by_other_code(rows: list[dict], runs: list[RunTask]) -> list[Path]:
    """The metrics files of the reused (cached) runs among ``rows`` that were replayed by other
    code than this package's (:func:`vortexnav.provenance.runs_by_other_code`), with a warning
    when there are any."""
    by_run = {r.run_id: r for r in runs}
    other_code = runs_by_other_code(
        Path(by_run[r["run_id"]].run_dir) / "metrics.json"
        for r in rows
        if r.get("cached") and r["run_id"] in by_run
    )
    if other_code:
        log.warning(
            "%d of the reused runs were replayed by other code (the package's sources differ "
            "from this one's, e.g. %s): their recordings are that code's; for this code's, "
            "sweep into a new --out or delete those run folders",
            len(other_code),
            other_code[0].parent,
        )
    return other_code


def run_sweep(
    spec_path: str | Path,
    out: str | Path,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    limit: int | None = None,
    progress: ProgressMode | bool | None = None,
    connect_timeout_s: float = 10.0,
    start_method: str | None = None,
    renderer: str | None = None,
) -> SweepResult:
    """Run (or resume) a sweep: results.csv (+ .parquet with pyarrow), summary.md and plots in
    ``out``. ``start_method``: of the local engine's workers (:class:`vortexnav.pool.WorkerPool`;
    None: fork where safe); ``renderer``: draws every teach and replay, in place of the spec's."""
    check_engine_options(engine, workers, address, connect_timeout_s)
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ConfigError(f"--limit: expected an integer >= 1, got {limit!r}")
    spec = with_renderer(load_sweep(spec_path), renderer)
    out = Path(out)
    check_not_input(out, [spec.file, spec.world, *spec.scenarios, spec.db], directory=True)
    check_output_folder(out)
    teach_tasks, runs = _planned_tasks(spec, out, limit)
    world_src = spec.world.read_text(encoding="utf-8")
    n_workers = workers or os.cpu_count() or 1
    spans: list = []
    t0, cpu0, epoch0 = time.perf_counter(), _children_cpu_s(), time.time()
    own0 = time.process_time()
    if engine == "local" and start_method != "spawn" and (runs or teach_tasks):
        from vortexnav.pool import fork_is_safe

        if not fork_is_safe():
            warm_for_fork(spec, teach_tasks)
    with make_executor(engine, workers, address, connect_timeout_s, start_method) as ex:
        started = getattr(ex, "start_method", None)
        if getattr(ex, "spawn_reason", ""):
            log.info("sweep %s: workers spawned (%s)", spec.name, ex.spawn_reason)
        _write_scenarios(out, runs)  # nothing is written before the engine is up
        own1, marks = time.process_time(), {}
        rows = _schedule(
            ex,
            spec,
            teach_tasks,
            runs,
            world_src,
            progress,
            spans,
            n_workers if address is None else 1,  # a remote cluster's workers: not our cores
            marks=marks,
        )
        epoch1, own2 = time.time(), time.process_time()
    elapsed = time.perf_counter() - t0
    cpu = _children_cpu_s() - cpu0 if engine == "local" else None
    rows.sort(key=lambda r: r["run_id"])
    other_code = _reused_by_other_code(rows, runs)
    timing = {
        "engine": engine,
        "workers": n_workers if address is None else None,
        "start_method": started,
        "elapsed_s": elapsed,
        "workers_cpu_s": cpu,
        "runs": len(rows),
        "runs_replayed": sum(not r.get("cached") for r in rows),
        "runs_reused_by_other_code": len(other_code),
        "teaches": len(teach_tasks),
        "timeline": task_timeline(spans, epoch0, epoch1),
        # this process's CPU [s]: warm-up and the engine's start; while every worker had
        # tasks (results); in the tail (the report's imports when no core was free before)
        "parent_cpu_s": {
            "start": own1 - own0,
            "busy": marks["tail_cpu_s"] - own1,
            "tail": own2 - marks["tail_cpu_s"],
        },
    }
    result = SweepResult(out, tuple(rows), timing)
    from vortexnav.sweep.report import write_sweep_outputs

    write_sweep_outputs(result, spec)
    return result
