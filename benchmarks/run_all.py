"""The benchmark suite: one command, one run, every number side by side.

    python benchmarks/run_all.py [--work DIR] [--out reports] [--sweep-runs 8]
        [--analytic-sweep-runs 64] [--d-draws 64] [--repeat 3] [--quick]

Every Must-show value is the **median of ``--repeat`` readings taken in this run, interleaved**
so that a slow drift of a noisy machine cancels, and every reading is reported beside it: the
rendered replay of A and the render-only loop over its poses alternate ABBA (replay, loop |
loop, replay | ...), one ratio per round from its adjacent pair (the analytic replays follow
each round); the 1- and 2-worker sweeps alternate ABBA (1 2 | 2 1 | ...), one speed-up per
pair. A calibration (``benchmarks/machine_ceiling.py``: a fixed pure-compute loop alone and two
at once) gives the 2-worker speed-up this VM offers work that shares nothing, as context only.

Measures, on the shipped world and scenario A:
- teach and build-db throughput;
- the render-only loop (``Simulator.capture`` at every pose of A's replay: the limit of a
  rendered replay), with the fast render path and with the reference one (everything drawn:
  the "before");
- a full replay of A per vision mode: real-time factor and the per-step split by stage;
- the ratio replay step / render-only step;
- sweep runs per minute on 1 and 2 workers (scenario A: 8 rendered replays, 64 analytic ones:
  32 per worker), each sweep from a fresh interpreter as ``vortexnav sweep`` would run it, with
  its fixed costs (the workers' start-up, a worker's first-run extra, plan and report);
- the D study in analytic mode (``sweeps/paper-d-minimum-1000.toml``, its first ``--d-draws``
  feature draws, each an analytic teach + build-db + replay + metrics) on 1 and 2 workers:
  seconds per draw per worker, the 2-worker speed-up, and the 1000-draw study's time on two
  workers extrapolated from it;
- the background MCAP writer (``benchmarks/writer_child.py``): the child's own CPU per step,
  and the main thread's render CPU in replays of A with the real child against a null one;
- whole processes (``benchmarks/startup.py``): ``vortexnav --help`` and ``vortexnav replay
  --help`` beside a bare ``python -c pass``, and whole ``vortexnav replay`` calls of A
  (analytic with its defaults, rendered) with the loop alone timed inside the same process;
- with ``--d-out DIR``, the D study itself, **run, not extrapolated**: its first ``--d-study-draws``
  draws (default: all 1000) through the normal sweep engine on 2 workers into ``DIR`` (the
  sweep's own output folder: results.csv, summary.md, one folder per run, reusable by
  ``vortexnav sweep`` and the variants comparison), with wall time, the workers' CPU time and
  peak memory; an interrupted study resumes from ``DIR`` (its finished draws are reused and the
  report says how many)::

      python benchmarks/run_all.py --d-out runs/paper-d-minimum-1000      # 38-48 min, idle machine

Wall-clock and CPU time (``time.process_time``) are both reported, with the machine's
run-queue length (``os.getloadavg``) before and after: the machine may be shared, and CPU
time is what a busy neighbour disturbs least; the CPU time of a replay counts its background
MCAP writer (a child process) too.
Prints a table and writes ``<out>/benchmarks.json`` and ``<out>/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
SCEN_A = ROOT / "datasets" / "scenarios" / "A.toml"
RATE_HZ = 30.0


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


class _Timer:
    def __enter__(self):
        self.w0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.w0
        self.cpu = time.process_time() - self.c0


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def bench_setup(work: Path) -> dict:
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.teach import teach

    with _Timer() as t_teach:
        tr = teach(WORLD, work / "teach.mcap", force=True, progress=False)
    with _Timer() as t_db:
        db = build_database(work / "teach.mcap", work / "db", force=True)
    return {
        "teach_steps": tr.steps,
        "teach_wall_s": t_teach.wall,
        "teach_cpu_s": t_teach.cpu,
        "teach_steps_per_s": tr.steps / t_teach.wall,
        "teach_real_time_factor": tr.steps / RATE_HZ / t_teach.wall,
        "build_db_wall_s": t_db.wall,
        "build_db_cpu_s": t_db.cpu,
        "build_db_frames_per_s": tr.steps / t_db.wall,
        "n_keys": db.n_keys,
    }


def _vision_supported() -> bool:
    from vortexnav.pipeline.replay import ReplayOptions

    return "vision" in {f.name for f in fields(ReplayOptions)}


def bench_replay(
    work: Path, vision: str, image_rate_hz: float | None = None, log: str = "full"
) -> dict:
    import vortexnav.pipeline.replay as replay_mod
    from vortexnav.pipeline.replay import ReplayOptions, replay

    kwargs = {"log": log} if log != "full" else {}
    if vision != "rendered" or _vision_supported():
        kwargs["vision"] = vision
        if image_rate_hz is not None:
            kwargs["image_rate_hz"] = image_rate_hz
    opts = ReplayOptions(**kwargs)
    out = work / f"A-{vision}{'' if log == 'full' else '-' + log}.mcap"
    loop = _Timer()
    drive = replay_mod.drive

    def timed_drive(*a, **k):  # the replay's loop alone (its steps), inside the whole call
        with loop:
            return drive(*a, **k)

    replay_mod.drive = timed_drive
    c0 = _children_cpu()
    try:
        with _Timer() as t:
            r = replay(work / "db", SCEN_A, out, options=opts, force=True, progress=False)
    finally:
        replay_mod.drive = drive
    child = _children_cpu() - c0  # the background writer, when there is one
    main_cpu = t.cpu
    t.cpu += child
    sim_s = r.steps / RATE_HZ
    return {
        "loop_ms_per_step": 1000 * loop.wall / r.steps,
        "loop_cpu_ms_per_step": 1000 * loop.cpu / r.steps,
        "main_cpu_ms_per_step": 1000 * main_cpu / r.steps,
        "writer_child_cpu_ms_per_step": 1000 * child / r.steps,
        "setup_close_s": t.wall - loop.wall,
        "vision": vision,
        "image_rate_hz": image_rate_hz,
        "log": log,
        "steps": r.steps,
        "completed": r.completed,
        "e_mean_px": r.e_mean_px,
        "collisions": r.collisions,
        "wall_s": t.wall,
        "cpu_s": t.cpu,
        "real_time_factor": sim_s / t.wall,
        "real_time_factor_cpu": sim_s / t.cpu,
        "ms_per_step": 1000 * t.wall / r.steps,
        "cpu_ms_per_step": 1000 * t.cpu / r.steps,
        "stages_ms_per_step": {k: 1000 * v / r.steps for k, v in sorted(r.timings_s.items())},
        "recording": str(out),
    }


def _poses(recording: Path) -> np.ndarray:
    from vortexnav.io.reader import Recording

    with Recording(recording) as rec:
        df = rec.control_frame()
    return df[["x", "y", "theta", "phi"]].to_numpy(dtype=float)


def bench_render_only(poses: np.ndarray, *, fast: bool) -> dict:
    import inspect

    from vortexnav.sim import Simulator
    from vortexnav.world import load_scenario

    scn = load_scenario(SCEN_A)
    kw = {"fast_render": fast} if "fast_render" in inspect.signature(Simulator).parameters else {}
    if not fast and not kw:
        return {}
    with _Timer() as t_setup:  # the scene's set-up, as a replay builds it
        sim = Simulator(scn.world, scn.obstacles, **kw)
    with sim:
        t_feat = 0.0
        with _Timer() as t:
            for x, y, th, phi in poses:
                sim.reset(x, y, th, phi)
                sim.capture()
        for x, y, th, phi in poses[::5]:
            sim.reset(x, y, th, phi)
            _, seg = sim.capture()
            c0 = time.perf_counter()
            sim.extract_features(seg)
            t_feat += time.perf_counter() - c0
    n = len(poses)
    return {
        "fast_render": fast,
        "frames": n,
        "ms_per_step": 1000 * t.wall / n,
        "cpu_ms_per_step": 1000 * t.cpu / n,
        "real_time_factor": n / RATE_HZ / t.wall,
        "features_ms_per_step": 1000 * t_feat / len(poses[::5]),
        "setup_s": t_setup.wall,
        "setup_cpu_s": t_setup.cpu,
        "whole_ms_per_step": 1000 * (t_setup.wall + t.wall) / n,
        "whole_cpu_ms_per_step": 1000 * (t_setup.cpu + t.cpu) / n,
    }


def bench_analytic_features(poses: np.ndarray) -> dict:
    from vortexnav.sim import Simulator
    from vortexnav.world import load_scenario

    scn = load_scenario(SCEN_A)
    with Simulator(scn.world, scn.obstacles) as sim:
        if not hasattr(sim, "analytic_features"):
            return {}
        with _Timer() as t:
            for x, y, th, phi in poses:
                sim.reset(x, y, th, phi)
                sim.analytic_features()
    n = len(poses)
    return {"frames": n, "ms_per_step": 1000 * t.wall / n, "cpu_ms_per_step": 1000 * t.cpu / n}


def _median_dict(readings: list[dict]) -> dict:
    """Field by field median of readings of one shape (floats; nested dicts likewise; other
    values from the first reading)."""
    out: dict = {}
    for key, value in readings[0].items():
        if isinstance(value, dict) and all(isinstance(r.get(key), dict) for r in readings):
            out[key] = _median_dict([r[key] for r in readings])
        elif isinstance(value, float) and not isinstance(value, bool):
            out[key] = statistics.median(r[key] for r in readings)
        else:
            out[key] = value
    return out


_READING_KEYS = (
    "real_time_factor",
    "real_time_factor_cpu",
    "loop_ms_per_step",
    "loop_cpu_ms_per_step",
    "ms_per_step",
    "cpu_ms_per_step",
    "writer_child_cpu_ms_per_step",
)
_RATIO_KEYS = ("loop_wall", "loop_cpu", "whole_wall", "whole_cpu")


def bench_rounds(work: Path, repeat: int, analytic: bool) -> dict:
    """``repeat`` rounds, each a rendered replay of A and the render-only loop over its poses,
    alternated ABBA (replay, loop | loop, replay | replay, loop ...: each ratio from one adjacent
    pair), then the analytic replays (0 Hz, 2 Hz, light). Returns the replays (the medians of
    their readings, every reading's key numbers under ``readings``), the render-only loop
    likewise, and the ratio replay step / render-only step of every round with its median."""
    kinds = [("rendered", None, "full")]
    if analytic:
        kinds += [("analytic", 0.0, "full"), ("analytic", 2.0, "full"), ("analytic", None, "light")]
    reps: list[list[dict]] = [[] for _ in kinds]
    loops: list[dict] = []
    ratios: list[dict] = []
    poses = None
    for i in range(repeat):
        order = ("replay", "loop") if i % 2 == 0 else ("loop", "replay")
        for what in order:
            if what == "replay":
                r = bench_replay(work, "rendered")
                r["load"] = _load()[0]
                reps[0].append(r)
                if poses is None:
                    poses = _poses(Path(r["recording"]))
            else:
                lp = bench_render_only(poses, fast=True)
                lp["load"] = _load()[0]
                loops.append(lp)
        r, lp = reps[0][-1], loops[-1]
        ratios.append(
            {
                "order": ",".join(order),
                "loop_wall": r["loop_ms_per_step"] / lp["ms_per_step"],
                "loop_cpu": r["loop_cpu_ms_per_step"] / lp["cpu_ms_per_step"],
                "whole_wall": r["ms_per_step"] / lp["whole_ms_per_step"],
                "whole_cpu": r["main_cpu_ms_per_step"] / lp["whole_cpu_ms_per_step"],
            }
        )
        for k, (vision, rate, log) in enumerate(kinds[1:], start=1):
            reps[k].append(bench_replay(work, vision, image_rate_hz=rate, log=log))
    replays = []
    for rs in reps:
        med = _median_dict(rs)
        med["readings"] = [
            {
                **{k: x[k] for k in _READING_KEYS if k in x},
                "render_ms_per_step": x["stages_ms_per_step"].get("render", 0.0),
                "load": x.get("load"),
            }
            for x in rs
        ]
        replays.append(med)
    loop = _median_dict(loops)
    loop["readings"] = [
        {k: x[k] for k in ("ms_per_step", "cpu_ms_per_step", "real_time_factor", "load")}
        for x in loops
    ]
    ratio = {k: statistics.median(x[k] for x in ratios) for k in _RATIO_KEYS}
    return {
        "replays": replays,
        "render_only": loop,
        "ratio": {"repeat": repeat, "median": ratio, "readings": ratios},
        "poses": poses,
    }


_SWEEP_CHILD = """
import json, resource, sys, time
t0 = time.perf_counter()
c0 = time.process_time()
from vortexnav.sweep.run import run_sweep
imports = (time.perf_counter() - t0, time.process_time() - c0)
spec, dest, workers, limit = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
k0, p0, t1 = ru.ru_utime + ru.ru_stime, time.process_time(), time.perf_counter()
r = run_sweep(spec, dest, engine="local", workers=workers, progress=False,
              limit=int(limit) if limit != "-" else None)
wall = time.perf_counter() - t1
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({
    "wall_s": wall,
    "parent_cpu_s": time.process_time() - p0,
    "children_cpu_s": ru.ru_utime + ru.ru_stime - k0,
    "imports_wall_s": imports[0],
    "imports_cpu_s": imports[1],
    "timing": r.timing,
    "ok": sum(x["status"] == "ok" for x in r.rows),
    "completed": sum(bool(x.get("completed")) for x in r.rows),
    "collided": sum(int(x.get("collisions") or 0) > 0 for x in r.rows),
    "failed": sum(x["status"] != "ok" for x in r.rows),
}, default=str))
"""


def _sweep_in_fresh_process(spec: Path, dest: Path, workers: int, limit: int | None = None):
    """``run_sweep`` in a fresh interpreter that has imported only ``vortexnav.sweep``, as
    ``vortexnav sweep`` has when it calls it: the workers (forked from it where that is safe)
    start with what a user's would, not with this process's imports and cached worlds. Its wall
    and CPU times are those of the ``run_sweep`` call; the import of ``vortexnav.sweep`` before
    it (``imports_*``) is reported beside them."""
    shutil.rmtree(dest, ignore_errors=True)
    proc = subprocess.run(
        [sys.executable, "-c", _SWEEP_CHILD, str(spec), str(dest), str(workers), str(limit or "-")],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"sweep {spec} on {workers} workers failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _abba(repeat: int, measure) -> list[dict]:
    """``repeat`` pairs of readings on 1 and 2 workers, alternated ABBA (1 2, 2 1, 1 2, ...) so
    that a slow drift of the machine cancels: ``measure(workers)`` gives one reading; each pair
    holds ``workers_1``, ``workers_2`` and its own ``speedup_2_workers`` (T1 / T2)."""
    pairs = []
    for i in range(repeat):
        got = {w: measure(w) for w in ((1, 2) if i % 2 == 0 else (2, 1))}
        pairs.append(
            {
                "order": "1,2" if i % 2 == 0 else "2,1",
                "workers_1": got[1],
                "workers_2": got[2],
                "speedup_2_workers": got[1]["wall_s"] / got[2]["wall_s"],
            }
        )
    return pairs


def _median_pair(pairs: list[dict]) -> dict:
    """The pair whose speed-up is the median's (the lower middle one for an even count)."""
    ranked = sorted(pairs, key=lambda x: x["speedup_2_workers"])
    return ranked[(len(ranked) - 1) // 2]


def _pairs_summary(pairs: list[dict], repeat: int) -> dict:
    """What every speed-up benchmark reports of its ABBA ``pairs``: the pairs, the median
    pair's ``workers_1`` and ``workers_2``, the median speed-up and every reading."""
    mid = _median_pair(pairs)
    return {
        "repeat": repeat,
        "pairs": pairs,
        "workers_1": mid["workers_1"],
        "workers_2": mid["workers_2"],
        "speedup_2_workers": statistics.median(x["speedup_2_workers"] for x in pairs),
        "speedup_readings": [x["speedup_2_workers"] for x in pairs],
    }


def bench_sweep(work: Path, runs: int, max_time: float, vision: str, repeat: int = 1) -> dict:
    """Sweeps of ``runs`` replays of A on 1 and 2 workers, ``repeat`` pairs in ABBA order: the
    speed-up of each pair, their median (the reported value) and every reading; ``workers_1``
    and ``workers_2`` are the median pair's."""
    spec = work / f"bench-{vision}.toml"
    lines = [
        f'name = "bench-{vision}"',
        f'world = "{WORLD}"',
        f'db = "{work / "db"}"',
        f'scenarios = ["{SCEN_A}"]',
        f"seeds = {list(range(runs))}",
        f"max_time_s = {max_time}",
    ]
    if vision != "rendered":
        lines.append(f'vision = "{vision}"')
    spec.write_text("\n".join(lines) + "\n")

    def measure(workers: int) -> dict:
        r = _sweep_in_fresh_process(spec, work / f"sweep-{vision}-{workers}", workers)
        return {
            "ok": r["ok"],
            "wall_s": r["wall_s"],
            "runs_per_min": 60 * runs / r["wall_s"],
            "children_cpu_s": r["children_cpu_s"],
            "parent_cpu_s": r["parent_cpu_s"],
            "imports_s": r["imports_wall_s"],
            "utilisation": r["children_cpu_s"] / (workers * r["wall_s"]),
            "elapsed_s": r["timing"].get("elapsed_s"),
            "start_method": r["timing"].get("start_method"),
            "timeline": r["timing"].get("timeline", {}),
            "parent_phases_cpu_s": r["timing"].get("parent_cpu_s"),
            "load": _load()[0],
        }

    pairs = _abba(repeat, measure)
    return {
        "runs": runs,
        "max_time_s": max_time,
        "vision": vision,
        **_pairs_summary(pairs, repeat),
    }


D_SPEC = ROOT / "sweeps" / "paper-d-minimum-1000.toml"


def _runs_per_draw(spec: Path) -> int:
    """Replays per feature draw of a D study's sweep file (its methods, seeds, ...)."""
    from vortexnav.sweep.plan import count_runs
    from vortexnav.sweep.spec import load_sweep

    sw = load_sweep(spec)
    return count_runs(sw) // len(sw.feature_seeds)


def bench_d_study(work: Path, draws: int, repeat: int = 1, spec: Path = D_SPEC) -> dict:
    """The first ``draws`` feature draws of the 1000-draw D study (analytic; or of ``spec``:
    its whole study's time is then that of all its draws), from scratch, on
    1 worker and on 2, ``repeat`` pairs in ABBA order: wall and CPU time per draw, the speed-up
    of each pair and their median, the workers' utilisation (their CPU time / (workers x
    wall): 1 when no worker waits for the parent or a barrier, and no neighbour takes the
    cores) and the whole study's time on 2 workers, extrapolated from the median 2-worker
    wall time. ``workers_1`` and ``workers_2`` are the median pair's."""

    per_draw = _runs_per_draw(spec)

    def measure(workers: int) -> dict:
        r = _sweep_in_fresh_process(spec, work / f"d-study-{workers}", workers, draws * per_draw)
        cpu, wall = r["children_cpu_s"], r["wall_s"]
        return {
            "wall_s": wall,
            "parent_cpu_s": r["parent_cpu_s"],
            "workers_cpu_s": cpu,
            "s_per_draw_per_worker": wall * workers / draws,
            "cpu_s_per_draw": cpu / draws,
            "utilisation": cpu / (workers * wall),
            "completed": r["completed"],
            "collided": r["collided"],
            "failed": r["failed"],
            "elapsed_s": r["timing"].get("elapsed_s"),
            "start_method": r["timing"].get("start_method"),
            "timeline": r["timing"].get("timeline", {}),
            "parent_phases_cpu_s": r["timing"].get("parent_cpu_s"),
            "load": _load()[0],
        }

    pairs = _abba(repeat, measure)
    t2 = [x["workers_2"]["wall_s"] for x in pairs]
    c1 = [x["workers_1"]["cpu_s_per_draw"] for x in pairs]
    return {
        "draws": draws,
        "spec": str(spec.relative_to(ROOT)),
        **_pairs_summary(pairs, repeat),
        "study_1000_min_2_workers": 1000 * statistics.median(t2) / draws / 60,
        "study_1000_min_readings": [1000 * t / draws / 60 for t in t2],
        "study_1000_min_2_workers_cpu": 1000 * statistics.median(c1) / 2 / 60,
    }


def _timeline_md(w1: dict, w2: dict, runs: int, uneven: bool = False) -> str:
    """Where the 2-worker run lost time against half the 1-worker one (the sweep's task
    timeline): start-up, the tail, and the runs' own CPU time on one and on two busy cores.
    ``uneven``: tasks of different lengths (the D study's draws), whose tail is up to one
    task."""
    t1, t2 = w1.get("timeline") or {}, w2.get("timeline") or {}
    if not (t1 and t2):
        return ""
    outside = w2["wall_s"] - w2["elapsed_s"]
    kind = (
        f"{runs} tasks of different lengths, ~{runs // 2} per worker (the tail: a worker out "
        "of tasks while the other finishes its last)"
        if uneven
        else f"{runs} runs of one length, {runs // 2} per worker (no tail but the workers' "
        "staggered start)"
    )
    how = {w.get("start_method") for w in (w1, w2)} - {None}
    text = (
        f"; {kind}: workers {'/'.join(f'{m}ed' for m in sorted(how)) or 'started'}, start-up "
        f"{t1['startup_s']:.2f} / {t2['startup_s']:.2f} s, tail "
        f"{t2['tail_s']:.2f} s, outside the engine (plan, report) {outside:.2f} s"
    )
    if "imports_s" in w2:
        text += (
            f" (each sweep from a fresh process, as `vortexnav sweep`: its import of the sweep "
            f"engine before, {w2['imports_s']:.2f} s, not counted)"
        )
    ph = w2.get("parent_phases_cpu_s")
    if ph:  # where the parent's CPU went on 2 workers (its imports while a core is free)
        after = w2["parent_cpu_s"] - sum(ph.values())
        text += (
            f"; the parent's CPU on 2 workers: start {ph['start']:.2f} s, while both workers "
            f"had tasks {ph['busy']:.3f} s, in the tail {ph['tail']:.2f} s, outside the engine "
            f"(plan, report) {after:.2f} s"
        )
    later = [
        (t["task_cpu_s"] - t.get("first_task_cpu_s", 0.0)) / (t["tasks"] - t["workers_seen"])
        for t in (t1, t2)
        if t["tasks"] > t["workers_seen"] and "first_task_cpu_s" in t
    ]
    if len(later) == 2:  # a worker's first run also pays its imports: left out
        c1, c2 = later
        text += (
            f"; a run's CPU (first run of each worker left out) {c1:.2f} s alone, {c2:.2f} s "
            f"with both cores busy ({100 * (c2 / c1 - 1):+.1f} %)"
        )
        if not uneven:  # tasks of one length: the first one's extra is the worker's warm-up
            first = t2["first_task_cpu_s"] / t2["workers_seen"] - c2
            text += f"; a worker's first run costs {first:+.2f} s of CPU more (imports, the world)"
    return text


def _children_maxrss_mb() -> float:
    """Peak resident memory [MB] of the largest finished child process (Linux: ru_maxrss kB)."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def run_d_study(dest: Path, draws: int | None, workers: int = 2, spec: Path = D_SPEC) -> dict:
    """The D study itself (``spec``; its first ``draws`` draws, None: all) on ``workers``
    workers through the normal sweep engine, into ``dest`` (resumed when it holds a part):
    wall time, the workers' CPU time (the pool's finished children), peak memory of a worker,
    and how many runs were replayed in this call (the rest reused from ``dest``)."""
    import logging

    from vortexnav.progress import ProgressMode
    from vortexnav.sweep.run import run_sweep
    from vortexnav.sweep.spec import load_sweep

    # as `vortexnav sweep` logs: the progress lines, and warnings (its forked workers inherit
    # this; at INFO each of them would log every run's key images, ~27 lines a draw)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(message)s")
    logging.getLogger("vortexnav.progress").setLevel(logging.INFO)
    total = len(load_sweep(spec).feature_seeds)
    n = total if draws is None else min(draws, total)
    per_draw = _runs_per_draw(spec)
    c0 = _children_cpu()
    with _Timer() as t:
        r = run_sweep(
            spec, dest, workers=workers, limit=n * per_draw, progress=ProgressMode("lines", 30.0)
        )
    cpu = _children_cpu() - c0
    rows = r.rows
    replayed = r.timing["runs_replayed"]
    return {
        "spec": str(spec.relative_to(ROOT)),
        "out": str(dest),
        "draws": n,
        "study_draws": total,
        "finished": n == total and sum(x["status"] == "ok" for x in rows) == total * per_draw,
        "workers": workers,
        "wall_s": t.wall,
        "parent_cpu_s": t.cpu,
        "workers_cpu_s": cpu,
        "runs_replayed": replayed,
        "runs_reused": len(rows) - replayed,
        "cpu_s_per_draw": cpu / replayed * per_draw if replayed else None,
        "utilisation": cpu / (workers * t.wall),
        "worker_peak_rss_mb": _children_maxrss_mb(),
        "completed": sum(bool(x.get("completed")) for x in rows),
        "collided": sum(int(x.get("collisions") or 0) > 0 for x in rows),
        "failed": sum(x["status"] != "ok" for x in rows),
    }


def _pairs_md(sw: dict) -> str:
    """Every pair of a repeated sweep benchmark: order, T1, T2, speed-up, CPU, load."""
    pairs = sw.get("pairs") or []
    if len(pairs) < 2:
        return ""
    cpu = "children_cpu_s" if "children_cpu_s" in pairs[0]["workers_1"] else "workers_cpu_s"
    items = [
        f"{x['order']}: {x['workers_1']['wall_s']:.2f} / {x['workers_2']['wall_s']:.2f} s "
        f"(workers' CPU {x['workers_1'][cpu]:.1f} / {x['workers_2'][cpu]:.1f} s, parent "
        f"{x['workers_1']['parent_cpu_s']:.2f} / {x['workers_2']['parent_cpu_s']:.2f} s) "
        f"-> {x['speedup_2_workers']:.2f}×"
        for x in pairs
    ]
    return (
        f". The speed-up is the median of {len(pairs)} pairs in ABBA order (the timeline above "
        "is the median pair's), T1 / T2 wall: " + "; ".join(items)
    )


def _shown(folder: str) -> str:
    """``folder`` relative to the repository root, or its name when it is outside the root
    (a relative name, as a report already gives it, stays as it is)."""
    if not Path(folder).is_absolute():
        return folder
    try:
        return Path(folder).resolve().relative_to(ROOT.resolve()).as_posix()
    except ValueError:
        return Path(folder).name


def _without_machine_paths(x):
    """``x`` (a report's JSON) with every ``recording`` and ``out`` named as ``_shown`` names
    it: a report says what was measured, not where one machine kept its scratch files."""
    if isinstance(x, dict):
        return {
            k: _shown(v)
            if k in ("recording", "out") and isinstance(v, str)
            else _without_machine_paths(v)
            for k, v in x.items()
        }
    if isinstance(x, list):
        return [_without_machine_paths(v) for v in x]
    return x


def _how(n: int) -> str:
    return "one reading" if n == 1 else f"median of {n} interleaved readings"


def _readings(values: list[float], unit: str = "", digits: int = 2) -> str:
    """The readings in measurement order and their spread (max - min)."""
    text = ", ".join(f"{v:.{digits}f}{unit}" for v in values)
    if len(values) > 1:
        text += f"; spread {max(values) - min(values):.{digits}f}"
    return text


def _md(res: dict) -> str:
    L = []
    m = res["machine"]
    L.append("# Benchmarks")
    L.append("")
    L.append(
        f"`python benchmarks/run_all.py` on {m['cpus']} cores ({m['platform']}, Python "
        f"{m['python']}): every benchmark of the suite, the numbers side by side. Wall-clock "
        "numbers compare only between readings of an otherwise idle machine; CPU time is shown "
        "beside them (the machine's load during the run is in `benchmarks.json`)."
    )
    L.append("")
    L.append("## Must show")
    L.append("")
    n = res.get("repeat", 1)
    L.append(
        f"Each value below is the **median of {n} readings taken in this run, interleaved**, "
        "unless its row says otherwise; every reading is listed beside it, in the order taken, "
        "with their spread (largest - smallest). The ratio replay step / render-only step: "
        f"{n} rounds, each a rendered replay of A and the render-only loop over that replay's "
        "poses, alternated ABBA (replay then loop, loop then replay, ...), one ratio per round "
        "from its adjacent pair. The real-time factors: one replay per round. The 2-worker "
        f"speed-ups: {n} pairs of sweeps, 1 and 2 workers alternated ABBA (1 2, 2 1, ...), one "
        "speed-up T1 / T2 per pair. The thresholds are the targets', on these medians; the "
        "machine's own ceiling (below the table) is context, not a correction."
        if n > 1
        else "One reading of each value (`--repeat 1`)."
    )
    L.append("")
    samples = [f"{sw['runs']} `{sw['vision']}` replays of A" for sw in res.get("sweeps", [])]
    if res.get("d_study"):
        samples.append(f"{res['d_study']['draws']} draws of the D study")
    if samples:
        L.append(
            "The speed-ups' samples: "
            + ", ".join(samples)
            + " per sweep. A sweep's fixed costs (start-up, plan, report) and its tail (up to "
            "one task with one worker idle) do not grow with its length, so a short sample "
            "reads a lower speed-up than a study gets. The default analytic and D samples were "
            "16 runs and 32 draws until 2026-12-15, where those costs were 6-8 % and ~3 % of "
            "the 2-worker wall time; the defaults since, 64 of each (about 80 and 150 s on one "
            "worker), bring them to a per cent or two, nearer the 1000-draw study's "
            "(utilisation 0.99)."
        )
        L.append("")
    L.append("| check | target | measured (wall) | measured (CPU) | how | readings |")
    L.append("| --- | --- | ---: | ---: | --- | --- |")
    for row in res["checks"]:
        L.append(
            f"| {row['check']} | {row['target']} | {row['wall']} | {row['cpu']} | "
            f"{row.get('how', 'one reading')} | {row.get('readings', '')} |"
        )
    L.append("")
    if res.get("machine_ceiling"):
        import machine_ceiling

        L.append(machine_ceiling.markdown(res["machine_ceiling"]))
    L.append("## Per step")
    L.append("")
    L.append("| loop | ms/step wall | ms/step CPU | real-time factor (wall) |")
    L.append("| --- | ---: | ---: | ---: |")
    for label, d in res["loops"].items():
        if d:
            L.append(
                f"| {label} | {d['ms_per_step']:.2f} | {d['cpu_ms_per_step']:.2f} | "
                f"{d.get('real_time_factor', float('nan')):.2f}× |"
            )
    L.append("")
    ro = res["loops"].get("render only, fast path (capture)")
    rr = res["replays"][0] if res["replays"] else {}
    if ro and "loop_ms_per_step" in rr:
        L.append(
            "The ratio replay step / render-only step compares the loops: the replay's "
            f"`drive` loop ({rr['loop_ms_per_step']:.2f} ms/step wall, "
            f"{rr['loop_cpu_ms_per_step']:.2f} ms CPU of the main process) against the "
            "capture loop over the same poses with the same camera "
            f"({ro['ms_per_step']:.2f} ms/step). The whole calls add their set-up: the "
            f"replay's {rr['setup_close_s']:.2f} s (database, simulator, recorder, closing) "
            f"against the render-only loop's {ro['setup_s']:.2f} s (the simulator). The "
            f"background writer's own CPU is {rr['writer_child_cpu_ms_per_step']:.2f} ms/step "
            "on the other core (in the replay's CPU column above, not in the ratios). The "
            "definition of the 04:07 UTC run (the replay's whole call over the bare capture "
            f"loop) gives {rr['ms_per_step'] / ro['ms_per_step']:.2f} here (medians)."
        )
        L.append("")
    ratio = res.get("ratio")
    if ratio:
        L += [
            "Every round of the ratio (replay's drive loop, render-only loop: ms/step, CPU of "
            "the main process; the render stage inside the replay: its stage clock, wall time, "
            "so above the CPU time when the main thread waits for a core; "
            "`benchmarks/render_in_replay.py` reads it in CPU time):",
            "",
            "| round | order | replay loop wall | replay loop CPU | render in replay (wall) | "
            "render-only wall | render-only CPU | ratio loops wall (CPU) | ratio whole wall "
            "(CPU) |",
            "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        reps = rr.get("readings") or []
        los = (ro.get("readings") or []) if ro else []
        for i, x in enumerate(ratio["readings"]):
            a = reps[i] if i < len(reps) else {}
            b = los[i] if i < len(los) else {}
            L.append(
                f"| {i + 1} | {x['order']} | {a.get('loop_ms_per_step', float('nan')):.2f} | "
                f"{a.get('loop_cpu_ms_per_step', float('nan')):.2f} | "
                f"{a.get('render_ms_per_step', float('nan')):.2f} | "
                f"{b.get('ms_per_step', float('nan')):.2f} | "
                f"{b.get('cpu_ms_per_step', float('nan')):.2f} | "
                f"{x['loop_wall']:.2f} ({x['loop_cpu']:.2f}) | "
                f"{x['whole_wall']:.2f} ({x['whole_cpu']:.2f}) |"
            )
        L.append("")
    for r in res["replays"]:
        L.append(
            f"### Replay of A, vision `{r['vision']}`"
            + (
                f", images at {r['image_rate_hz']:g} Hz"
                if r.get("image_rate_hz") is not None
                else ""
            )
            + (f", log `{r['log']}`" if r.get("log", "full") != "full" else "")
        )
        L.append("")
        nr = len(r.get("readings") or [None])
        if nr > 1:
            L.append(f"Medians of {nr} replays (one per round), stage by stage likewise.")
            L.append("")
        L.append(
            f"{r['steps']} steps ({r['steps'] / RATE_HZ:.1f} s simulated) in {r['wall_s']:.1f} s "
            f"wall ({r['cpu_s']:.1f} s CPU): **{r['real_time_factor']:.2f}× real time** "
            f"({r['real_time_factor_cpu']:.2f}× on CPU time); completed {r['completed']}, "
            f"ē {r['e_mean_px']:.2f} px, {r['collisions']} collision steps."
        )
        L.append("")
        L.append("| stage | ms/step | share |")
        L.append("| --- | ---: | ---: |")
        tot = sum(r["stages_ms_per_step"].values())
        for k, v in sorted(r["stages_ms_per_step"].items(), key=lambda kv: -kv[1]):
            L.append(f"| {k} | {v:.3f} | {100 * v / tot:.1f} % |")
        L.append("")
    s = res["setup"]
    L.append("## Teach, build-db, sweeps")
    L.append("")
    L.append(
        f"- teach: {s['teach_steps']} steps in {s['teach_wall_s']:.1f} s "
        f"({s['teach_steps_per_s']:.0f} steps/s, {s['teach_real_time_factor']:.2f}× real time)"
    )
    L.append(
        f"- build-db: {s['n_keys']} key images from {s['teach_steps']} frames in "
        f"{s['build_db_wall_s']:.2f} s ({s['build_db_frames_per_s']:.0f} frames/s)"
    )
    for sw in res["sweeps"]:
        w1, w2 = sw["workers_1"], sw["workers_2"]
        L.append(
            f"- sweep (`{sw['vision']}`, {sw['runs']} replays of A, {sw['max_time_s']:g} s "
            f"simulated each): {w1['runs_per_min']:.1f} runs/min on 1 worker, "
            f"{w2['runs_per_min']:.1f} on 2: speed-up **{sw['speedup_2_workers']:.2f}×**"
            + _timeline_md(w1, w2, sw["runs"])
            + _pairs_md(sw)
        )
    d = res.get("d_study")
    if d:
        L += ["", f"## The D study, analytic (`{d['spec']}`, first {d['draws']} draws)", ""]
        L.append(
            "Each draw: analytic teach + build-db + replay of D + metrics, in the sweep's "
            "persistent worker processes. Utilisation = workers' CPU / (workers × wall)."
        )
        L += [
            "",
            "| workers | wall [s] | s per draw per worker | CPU per draw [s] | utilisation | "
            "parent CPU [s] | completed | collided | failed |",
            "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        for w in (1, 2):
            x = d[f"workers_{w}"]
            L.append(
                f"| {w} | {x['wall_s']:.1f} | {x['s_per_draw_per_worker']:.2f} | "
                f"{x['cpu_s_per_draw']:.2f} | {x['utilisation']:.2f} | {x['parent_cpu_s']:.1f} | "
                f"{x['completed']} | {x['collided']} | {x['failed']} |"
            )
        L += [
            "",
            f"2-worker speed-up **{d['speedup_2_workers']:.2f}×**"
            + _timeline_md(d["workers_1"], d["workers_2"], d["draws"], uneven=True)
            + _pairs_md(d)
            + f"; the 1000-draw study on 2 "
            f"workers: **{d['study_1000_min_2_workers']:.0f} min** at this run's 2-worker rate "
            f"({d['study_1000_min_2_workers_cpu']:.0f} min from the CPU time per draw on two "
            "free cores).",
        ]
    f = res.get("d_study_run")
    if f:
        state = (
            "**finished**: every draw of the study ran"
            if f["finished"]
            else f"**not finished**: {f['draws']} of the study's {f['study_draws']} draws"
        )
        L += ["", f"## The D study, run (`{f['spec']}` into `{_shown(f['out'])}`)", ""]
        L.append(
            f"{state}, on {f['workers']} workers through the sweep engine, in "
            f"**{f['wall_s'] / 60:.1f} min wall** ({f['workers_cpu_s'] / 60:.1f} min of the "
            f"workers' CPU time, utilisation {f['utilisation']:.2f}; parent "
            f"{f['parent_cpu_s']:.0f} s CPU); {f['runs_replayed']} runs replayed in this call"
            + (
                f" ({f['cpu_s_per_draw']:.2f} s CPU per draw)"
                if f["cpu_s_per_draw"] is not None
                else ""
            )
            + (
                f", **{f['runs_reused']} reused** from an earlier, interrupted call (the time "
                "covers only the rest)"
                if f["runs_reused"]
                else ""
            )
            + f"; largest worker {f['worker_peak_rss_mb']:.0f} MB resident at its peak. "
            f"Completed {f['completed']}, collided {f['collided']}, failed {f['failed']}."
        )
    L.append("")
    return "\n".join(L)


def update_part(out: Path, key: str, part: dict, source: str, rows: list[dict]) -> str:
    """Replace one benchmark's part of ``out/benchmarks.json`` (its section ``key`` and its
    Must-show rows, those whose ``source`` is ``source``) and write ``benchmarks.md`` again
    from it; the new markdown. What a benchmark run on its own (``--update``) calls."""
    path = out / "benchmarks.json"
    full = json.loads(path.read_text())
    full[key] = part
    full["checks"] = [r for r in full["checks"] if r.get("source") != source] + rows
    full = _without_machine_paths(full)
    path.write_text(json.dumps(full, indent=2, default=str) + "\n")
    md = report_markdown(full)
    (out / "benchmarks.md").write_text(md)
    return md


def _keep_image_study(previous: Path, res: dict) -> None:
    """Carry the image study's part of the report at ``previous`` (its section and its
    Must-show rows) into ``res``: this suite never measures it (``image_study.py --update``
    does, in a run of its own), so writing the report again must not drop it."""
    if not previous.is_file():
        return
    old = json.loads(previous.read_text())
    if "image_study" in old and "image_study" not in res:
        import image_study

        res["image_study"] = old["image_study"]
        res["checks"] += [r for r in old.get("checks", []) if r.get("source") == image_study.SOURCE]


def report_markdown(res: dict) -> str:
    """``benchmarks.md`` from the results (``benchmarks.json``): the suite's sections, then
    those of the background writer, the image features and the start-up, when measured."""
    md = _md(res)
    if "writer" in res:
        import writer_child

        md += "\n" + writer_child.markdown(res["writer"])
    if "vision" in res:
        import vision_matching

        md += "\n" + vision_matching.markdown(res["vision"])
    if "startup" in res:
        import startup

        md += "\n" + startup.markdown(res["startup"])
    if "image_study" in res:
        import image_study

        md += "\n" + image_study.markdown(res["image_study"])
    return md


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default=None, help="scratch folder (default: a temp dir)")
    parser.add_argument("--out", default=str(ROOT / "reports"), help="where benchmarks.* go")
    parser.add_argument("--sweep-runs", type=int, default=8, help="rendered A sweep: runs")
    parser.add_argument(
        "--analytic-sweep-runs",
        type=int,
        default=64,
        help="analytic A sweep: runs (64: 32 per worker, ~80 s on one worker. Analytic mode is "
        "for long studies, where a sweep's fixed costs (start-up, plan, report) and its tail "
        "(up to one ~1.3 s run with one worker idle) are a per cent or two; in the 16-run "
        "sample of earlier runs they were 6-8 %% of the 2-worker wall time)",
    )
    parser.add_argument("--sweep-max-time", type=float, default=30.0)
    parser.add_argument(
        "--d-draws",
        type=int,
        default=64,
        help="draws of the D study sample (64: 32 per worker, ~150 s on one worker, so that "
        "the tail (up to one draw with one worker idle) and the fixed costs are a per cent or "
        "two of the 2-worker run, as they are of the study (utilisation 0.99); the 32 draws of "
        "earlier runs left them at ~3 %%)",
    )
    parser.add_argument(
        "--d-out",
        default=None,
        help="also run the D study itself on 2 workers into this sweep folder (resumable)",
    )
    parser.add_argument(
        "--d-study-draws", type=int, default=None, help="with --d-out: its first N draws (all)"
    )
    parser.add_argument("--quick", action="store_true", help="skip the sweeps")
    parser.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="readings of each Must-show value, interleaved (the median is reported): rounds "
        "of replay + render-only loop, pairs of 1- and 2-worker sweeps (3: a full run with "
        "--d-out 38-48 min on 2 idle cores)",
    )
    parser.add_argument(
        "--calibration-pairs",
        type=int,
        default=6,
        help="pairs of the machine-ceiling calibration (one pure-compute child alone, two at "
        "once; ~1.3 s a pair)",
    )
    parser.add_argument(
        "--no-vision", action="store_true", help="skip the image-feature benchmark (ORB and SIFT)"
    )
    parser.add_argument(
        "--no-writer", action="store_true", help="skip the background writer's benchmark"
    )
    parser.add_argument(
        "--no-startup",
        action="store_true",
        help="skip the whole-process benchmark (--help, whole replay calls of A)",
    )
    args = parser.parse_args()
    if args.repeat < 1 or args.calibration_pairs < 1:
        parser.error("--repeat and --calibration-pairs: at least 1")
    work = Path(args.work or tempfile.mkdtemp(prefix="vortexnav-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    res: dict = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "load_before": _load(),
        "repeat": args.repeat,
    }
    res["setup"] = bench_setup(work)
    n = args.repeat
    analytic = _vision_supported()
    rounds = bench_rounds(work, n, analytic)
    replays = rounds["replays"]
    res["replays"] = replays
    res["ratio"] = rounds["ratio"]
    poses = rounds["poses"]
    loops = {
        "render only, fast path (capture)": rounds["render_only"],
        "render only, reference path (everything drawn: before)": bench_render_only(
            poses, fast=False
        ),
        "analytic features only": bench_analytic_features(poses),
    }
    rendered = replays[0]
    loops["full replay, rendered"] = rendered
    res["loops"] = loops
    rat, ratr = rounds["ratio"]["median"], rounds["ratio"]["readings"]
    how = _how(n)

    def rtf_row(check: str, target: str, r: dict) -> dict:
        rd = r["readings"]
        return {
            "check": check,
            "target": target,
            "wall": f"{r['real_time_factor']:.2f}×",
            "cpu": f"{r['real_time_factor_cpu']:.2f}×",
            "how": how,
            "readings": _readings([x["real_time_factor"] for x in rd], "×")
            + " (CPU: "
            + _readings([x["real_time_factor_cpu"] for x in rd], "×")
            + ")",
        }

    def ratio_row(check: str, kw: str, kc: str) -> dict:
        return {
            "check": check,
            "target": "≤ 1.25",
            "wall": f"{rat[kw]:.2f}",
            "cpu": f"{rat[kc]:.2f}",
            "how": how + ", replay and render-only loop alternated ABBA, one ratio per pair",
            "readings": _readings([x[kw] for x in ratr])
            + " (CPU: "
            + _readings([x[kc] for x in ratr])
            + ")",
        }

    checks = [
        rtf_row("rendered replay of A, real-time factor", "≥ 3×", rendered),
        ratio_row(
            "replay step / render-only step (the loops; CPU: the main process)",
            "loop_wall",
            "loop_cpu",
        ),
        ratio_row(
            "replay / render only, whole calls (each with its scene set-up; CPU: the main process)",
            "whole_wall",
            "whole_cpu",
        ),
    ]
    for r in replays[1:]:
        checks.append(
            rtf_row(
                "analytic replay of A ("
                + (
                    "log light: a sweep's replay"
                    if r.get("log") == "light"
                    else f"images {r['image_rate_hz']:g} Hz"
                )
                + "), real-time factor",
                "≥ 20×",
                r,
            )
        )
    import machine_ceiling  # benchmarks/machine_ceiling.py: the VM's 2-worker ceiling (context)

    res["machine_ceiling"] = machine_ceiling.measure(args.calibration_pairs)
    res["sweeps"] = []
    if not args.quick:
        for vision in ("rendered", "analytic") if analytic else ("rendered",):
            runs = args.sweep_runs if vision == "rendered" else args.analytic_sweep_runs
            sw = bench_sweep(work, runs, args.sweep_max_time, vision, n)
            res["sweeps"].append(sw)
            checks.append(
                {
                    "check": f"sweep speed-up on 2 workers (`{vision}`)",
                    "target": "≥ 1.9×",
                    "wall": f"{sw['speedup_2_workers']:.2f}×",
                    "cpu": f"utilisation {sw['workers_2']['utilisation']:.2f}",
                    "how": how + ", 1 and 2 workers alternated ABBA, one speed-up per pair",
                    "readings": _readings(sw["speedup_readings"], "×")
                    + " (utilisation: "
                    + _readings([x["workers_2"]["utilisation"] for x in sw["pairs"]])
                    + ")",
                }
            )
        d = bench_d_study(work, args.d_draws, n)
        res["d_study"] = d
        checks.append(
            {
                "check": (
                    "D study in analytic mode, 1000 draws on 2 workers "
                    f"(extrapolated from {d['draws']})"
                ),
                "target": "< 30 min",
                "wall": f"{d['study_1000_min_2_workers']:.0f} min",
                "cpu": f"{d['study_1000_min_2_workers_cpu']:.0f} min",
                "how": how + " (the 2-worker runs of the pairs below)",
                "readings": _readings(d["study_1000_min_readings"], " min", 1),
            }
        )
        checks.append(
            {
                "check": "sweep speed-up on 2 workers (the D study's draws)",
                "target": "≥ 1.9×",
                "wall": f"{d['speedup_2_workers']:.2f}×",
                "cpu": f"utilisation {d['workers_2']['utilisation']:.2f}",
                "how": how + ", 1 and 2 workers alternated ABBA, one speed-up per pair",
                "readings": _readings(d["speedup_readings"], "×")
                + " (utilisation: "
                + _readings([x["workers_2"]["utilisation"] for x in d["pairs"]])
                + ")",
            }
        )
    if args.d_out:
        f = run_d_study(Path(args.d_out), args.d_study_draws)
        res["d_study_run"] = f
        checks.append(
            {
                "check": (
                    f"D study in analytic mode, {f['draws']} draws on {f['workers']} workers, "
                    + ("finished" if f["finished"] else "not finished")
                    + (f" ({f['runs_reused']} reused)" if f["runs_reused"] else "")
                ),
                "target": "< 30 min",
                "wall": f"{f['wall_s'] / 60:.1f} min",
                "cpu": f"{f['workers_cpu_s'] / 60 / f['workers']:.1f} min per worker",
                "how": "one run (the study itself)",
                "readings": "",
            }
        )
    if not args.no_startup:
        import startup  # benchmarks/startup.py: --help and whole replay calls as processes

        res["startup"] = startup.bench(work, n)
        checks.extend(startup.check_rows(res["startup"]))
    res["checks"] = checks
    if not args.no_writer:
        import writer_child  # benchmarks/writer_child.py: the background writer's cost

        res["writer"] = writer_child.bench(work)
    if not args.no_vision:
        import vision_matching  # benchmarks/vision_matching.py: the image features

        res["vision"] = vision_matching.bench(work / "vision")
        checks.append(vision_matching.check_row(res["vision"]))
    res["load_after"] = _load()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _keep_image_study(out / "benchmarks.json", res)
    res = _without_machine_paths(res)
    (out / "benchmarks.json").write_text(json.dumps(res, indent=2, default=str) + "\n")
    md = report_markdown(res)
    (out / "benchmarks.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
