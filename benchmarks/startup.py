"""Whole-process times of the command line: start-up (``--help``) and whole replay calls beside
their loops.

    python benchmarks/startup.py [--work DIR] [--repeat 3] [--update reports]

Every reading is one fresh process, run as a user runs it (the ``vortexnav`` console script
of this interpreter's environment):

- ``python -c pass`` (the interpreter alone), ``vortexnav --help`` and ``vortexnav replay
  --help``: wall and CPU time of the process; and the import of ``vortexnav.cli.main`` as
  ``python -X importtime`` reports it (cumulative);
- ``vortexnav replay --db DB --scenario A.toml --vision analytic --out X`` with its defaults
  (2 Hz images, the full log), the rendered replay of A (``--vision`` left out), the
  rendered replay of textured A with its ORB database and ``--switch-rule robust`` (the
  textured world's own renderer, numpy), and the same drawn by the tiny renderer
  (``--renderer tiny``, its own teach drive and database, for comparison): the
  process's wall time, its CPU time (with its children's: the background writer), the
  real-time factor (simulated time / wall time of the process), and beside them the loop alone
  (``RunParts.drive``: the steps), timed inside the same process by a wrapper around the
  console script, so that the whole call and its loop come from one run. What lies outside the
  loop is start-up (interpreter, imports), the database, the scenario, the simulator, the
  recorder's opening and closing, the summary and the interpreter's tear-down;
- the match precision of the last timed textured replay: its inliers reprojected from the
  simulator's ground truth, within 2 px (the textured-world study's measure,
  :mod:`vortexnav.studies.precision`), so that the speed and the precision come from one run.

The readings are interleaved (each round runs every command once) and the median is reported
with every reading. The processes run with compiled bytecode, as an installed package has it
(``PYTHONDONTWRITEBYTECODE`` unset, a pycache prefix in the work folder, filled by one untimed
call of each command first); one more ``--help`` reading compiles every module, as a checkout
run with ``PYTHONDONTWRITEBYTECODE=1`` does at each start.

With ``--update DIR`` the results replace this benchmark's part of ``DIR/benchmarks.json`` (its
rows of the Must-show table and its section) and ``DIR/benchmarks.md`` is written again from
the JSON, as ``run_all.py`` writes it; the rest of the report stays as it was. Otherwise the
section is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCEN_A = ROOT / "datasets" / "scenarios" / "A.toml"
SCEN_TEXTURED_A = ROOT / "datasets" / "scenarios" / "textured" / "A.toml"
TEXTURED = ROOT / "datasets" / "worlds" / "textured.toml"
RATE_HZ = 30.0
SOURCE = "startup"
"""The ``source`` of this benchmark's rows in the Must-show table (``--update`` replaces them)."""

_TIMED_CLI = r"""
import atexit, json, sys, time
import vortexnav.pipeline.replay as rp
loop = {}
drive = rp.RunParts.drive
def timed(self):
    w0, c0 = time.perf_counter(), time.process_time()
    stats = drive(self)
    loop.update(wall_s=time.perf_counter() - w0, cpu_s=time.process_time() - c0,
                steps=stats.steps)
    return stats
rp.RunParts.drive = timed
atexit.register(lambda: print("LOOP " + json.dumps(loop), file=sys.stderr))
sys.argv[0] = "vortexnav"
from vortexnav.cli.main import main
main()
"""


def _console_script() -> list[str]:
    """The ``vortexnav`` command of this interpreter's environment (else ``-m``)."""
    script = Path(sys.executable).parent / "vortexnav"
    return [str(script)] if script.is_file() else [sys.executable, "-m", "vortexnav.cli.main"]


def _env(pycache: Path | None) -> dict[str, str]:
    """The children's environment: bytecode cached under ``pycache`` (None: none written)."""
    env = dict(os.environ)
    if pycache is None:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        env.pop("PYTHONPYCACHEPREFIX", None)
    else:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(pycache)
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(cmd: list[str], env: dict[str, str]) -> dict:
    """One process: its wall time, CPU time (with its waited-for children) and stderr."""
    c0, w0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    wall, cpu = time.perf_counter() - w0, _children_cpu() - c0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    return {"wall_s": wall, "cpu_s": cpu, "stderr": proc.stderr}


def _import_ms(env: dict[str, str]) -> float:
    """``import vortexnav.cli.main``'s cumulative time [ms] as ``-X importtime`` reports it."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import vortexnav.cli.main"],
        capture_output=True, text=True, env=env, check=True,
    )  # fmt: skip
    found = re.search(r"\|\s*(\d+) \| vortexnav\.cli\.main$", proc.stderr, re.MULTILINE)
    return int(found[1]) / 1000 if found else float("nan")


def _replay_cmd(db: Path, out: Path, vision: str | None, *extra: str, scen=SCEN_A) -> list[str]:
    args = ["replay", "--db", str(db), "--scenario", str(scen), "--out", str(out), "--force"]
    vis = ["--vision", vision] if vision else []
    return [sys.executable, "-c", _TIMED_CLI, *args, *vis, *extra]


def _replay_reading(cmd: list[str], env: dict[str, str]) -> dict:
    r = _run(cmd, env)
    line = [x for x in r["stderr"].splitlines() if x.startswith("LOOP ")][-1]
    loop = json.loads(line[5:])
    sim_s = loop["steps"] / RATE_HZ
    return {
        "wall_s": r["wall_s"],
        "cpu_s": r["cpu_s"],
        "steps": loop["steps"],
        "loop_wall_s": loop["wall_s"],
        "loop_cpu_s": loop["cpu_s"],
        "outside_loop_s": r["wall_s"] - loop["wall_s"],
        "real_time_factor": sim_s / r["wall_s"],
        "loop_real_time_factor": sim_s / loop["wall_s"],
    }


def _median(readings: list[dict]) -> dict:
    return {k: statistics.median(r[k] for r in readings) for k in readings[0]}


def ensure_db(work: Path) -> Path:
    """The database of the shipped world's teach drive under ``work`` (made when missing)."""
    db = work / "db"
    if not (db / "database.json").is_file():
        from vortexnav.pipeline.build_db import build_database
        from vortexnav.pipeline.teach import teach

        teach(ROOT / "datasets" / "worlds" / "paper.toml", work / "teach.mcap", force=True)
        build_database(work / "teach.mcap", db, force=True)
    return db


def ensure_textured_db(work: Path, renderer: str | None = None) -> Path:
    """The ORB database of the textured world's teach drive under ``work``, drawn by
    ``renderer`` (None: the world's own), made when missing."""
    from vortexnav.world.files import load_world

    drawn = renderer or load_world(TEXTURED).camera.renderer
    db = work / f"db-textured-orb-{drawn}"
    if not (db / "database.json").is_file():
        from vortexnav.pipeline.build_db import build_database
        from vortexnav.pipeline.teach import teach

        rec = work / f"teach-textured-{drawn}.mcap"
        teach(TEXTURED, rec, force=True, renderer=renderer)
        build_database(rec, db, features="orb", force=True)
    return db


def bench(work: Path, repeat: int = 3) -> dict:
    """Every command of the module docstring, ``repeat`` interleaved rounds; the medians and
    every reading."""
    db = ensure_db(work)
    pycache = work / "pycache"
    env = _env(pycache)
    cli = _console_script()
    helps = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "vortexnav --help": [*cli, "--help"],
        "vortexnav replay --help": [*cli, "replay", "--help"],
    }
    replays = {
        "analytic": _replay_cmd(db, work / "startup-analytic.mcap", "analytic"),
        "rendered": _replay_cmd(db, work / "startup-rendered.mcap", None),
        "textured": _replay_cmd(
            ensure_textured_db(work), work / "startup-textured.mcap", None,
            "--switch-rule", "robust", scen=SCEN_TEXTURED_A,
        ),
        "textured-tiny": _replay_cmd(
            ensure_textured_db(work, "tiny"), work / "startup-textured-tiny.mcap", None,
            "--switch-rule", "robust", "--renderer", "tiny", scen=SCEN_TEXTURED_A,
        ),
    }  # fmt: skip
    for cmd in [*helps.values(), *replays.values()]:  # untimed: compiles the bytecode
        _run(cmd, env)
    got: dict[str, list[dict]] = {k: [] for k in [*helps, *replays]}
    for _ in range(repeat):
        for name, cmd in helps.items():
            r = _run(cmd, env)
            got[name].append({"wall_s": r["wall_s"], "cpu_s": r["cpu_s"]})
        for name, cmd in replays.items():
            got[name].append(_replay_reading(cmd, env))
    uncached = _run(helps["vortexnav --help"], _env(None))
    return {
        "textured_precision": precision_of(
            work / "startup-textured.mcap", ensure_textured_db(work)
        ),
        "repeat": repeat,
        "command": " ".join(Path(c).name if i == 0 else c for i, c in enumerate(cli)),
        "import_cli_ms": statistics.median(_import_ms(env) for _ in range(repeat)),
        "help_without_bytecode_s": uncached["wall_s"],
        "processes": {k: {**_median(v), "readings": v} for k, v in got.items()},
    }


PRECISION_EVERY = 3
"""The textured replay's matches are checked at every third step, as the textured-world study
checks its runs (its ``every``)."""


def precision_of(recording: Path, db: Path) -> dict:
    """The match precision of the last timed textured replay: its inliers reprojected from the
    simulator's ground truth (:func:`vortexnav.studies.precision.match_precision`, matched as
    the replay's front-end with tracking matched them), at every ``PRECISION_EVERY``-th step."""
    from vortexnav.studies.precision import match_precision
    from vortexnav.vision.tracking import TrackSpec

    return match_precision(recording, db, every=PRECISION_EVERY, tracking=TrackSpec()).to_dict()


def _readings(values: list[float], unit: str = "", digits: int = 2) -> str:
    text = ", ".join(f"{v:.{digits}f}{unit}" for v in values)
    if len(values) > 1:
        text += f"; spread {max(values) - min(values):.{digits}f}"
    return text


def _how(n: int) -> str:
    return "one reading" if n == 1 else f"median of {n} interleaved readings, one process each"


def check_rows(res: dict) -> list[dict]:
    """This benchmark's rows of the Must-show table (``source`` marks them)."""
    p, n = res["processes"], res["repeat"]
    bare = p["python -c pass"]["wall_s"]
    rows = []
    for name in ("vortexnav --help", "vortexnav replay --help"):
        x = p[name]
        rows.append(
            {
                "source": SOURCE,
                "check": f"`{name}`, whole process (bare `python -c pass`: {bare:.3f} s)",
                "target": "≤ 0.3 s",
                "wall": f"{x['wall_s']:.3f} s",
                "cpu": f"{x['cpu_s']:.3f} s",
                "how": _how(n),
                "readings": _readings([r["wall_s"] for r in x["readings"]], " s", 3),
            }
        )
    for name, what, target in (
        ("analytic", "analytic replay of A with its defaults (2 Hz images, full log)", "≥ 20×"),
        ("rendered", "rendered replay of A", "≥ 5×"),
        (
            "textured",
            "rendered replay of textured A (drawn by its world's renderer, numpy), ORB "
            "database, the image-only variant (`--switch-rule robust`, frame-to-frame tracking)",
            "≥ 5×",
        ),
    ):
        x = p[name]
        rd = x["readings"]
        rows.append(
            {
                "source": SOURCE,
                "check": f"{what}, whole CLI call, real-time factor (the loop alone: "
                f"{x['loop_real_time_factor']:.2f}×)",
                "target": target,
                "wall": f"{x['real_time_factor']:.2f}×",
                "cpu": f"{x['steps'] / RATE_HZ / x['cpu_s']:.2f}×",
                "how": _how(n) + "; the loop timed inside the same process",
                "readings": _readings([r["real_time_factor"] for r in rd], "×")
                + " (loop alone: "
                + _readings([r["loop_real_time_factor"] for r in rd], "×")
                + ")",
            }
        )
    prec = res.get("textured_precision")
    if prec is not None:  # reports written before the row have none
        rows.append(
            {
                "source": SOURCE,
                "check": "match precision of the timed textured A replay (its inliers within "
                "2 px of their ground-truth reprojection, every "
                f"{PRECISION_EVERY}rd step: {prec['inliers_checked']} pairs at "
                f"{prec['steps_checked']} steps, "
                f"median {prec['median_px']:.2f} px)",
                "target": "≥ 95 %",
                "wall": f"{100 * prec['within_2px']:.1f} %",
                "cpu": "–",
                "how": "one reading: the last timed replay's recording",
                "readings": "",
            }
        )
    return rows


def markdown(res: dict) -> str:
    """The section of ``benchmarks.md``."""
    p, n = res["processes"], res["repeat"]
    L = ["## Start-up and whole calls (`benchmarks/startup.py`)", ""]
    how = "one reading" if n == 1 else f"median of {n} interleaved readings"
    L.append(
        f"Each a fresh process (`{res['command']}`, compiled bytecode), {how}. "
        "`import vortexnav.cli.main`: "
        f"**{res['import_cli_ms']:.0f} ms** (`python -X importtime`, cumulative); `vortexnav "
        f"--help` compiling every module (no cached bytecode): {res['help_without_bytecode_s']:.2f}"
        " s, one reading."
        + (
            " Measured in a run of its own (`benchmarks/startup.py --update`), not with the "
            "rest of this report: compare each whole call with the loop beside it, timed in "
            "the same process, rather than with the loops above."
            if res.get("separate_run")
            else ""
        )
    )
    if "machine" in res:  # reports written before the stamp have none
        import machine_ceiling

        L += ["", machine_ceiling.stamp_markdown(res["machine"])]
    L += ["", "| process | wall [s] | CPU [s] | readings (wall) |", "| --- | ---: | ---: | --- |"]
    for name in ("python -c pass", "vortexnav --help", "vortexnav replay --help"):
        x = p[name]
        L.append(
            f"| `{name}` | {x['wall_s']:.3f} | {x['cpu_s']:.3f} | "
            f"{_readings([r['wall_s'] for r in x['readings']], '', 3)} |"
        )
    L += [
        "",
        "Whole replay calls of A (`vortexnav replay --db DB --scenario A.toml --out X`; textured A "
        "with the textured world's ORB database and `--switch-rule robust`, drawn by the "
        "world's own renderer, numpy; the last row the same drawn by the tiny renderer, "
        "`--renderer tiny`, its own teach drive and database: not a Must-show row), the "
        "loop alone timed inside the same process; CPU with the background writer's:",
        "",
        "| vision | steps | whole call wall [s] | CPU [s] | loop alone wall [s] | outside the "
        "loop [s] | real-time factor, whole call | the loop alone |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    labels = {
        "textured": "rendered, textured A, ORB + robust",
        "textured-tiny": "the same, drawn by the tiny renderer (`--renderer tiny`)",
    }
    for name in ("analytic", "rendered", "textured", "textured-tiny"):
        if name not in p:  # a report written before the row
            continue
        x = p[name]
        label = labels.get(name, name)
        L.append(
            f"| {label} | {x['steps']:.0f} | {x['wall_s']:.2f} | {x['cpu_s']:.2f} | "
            f"{x['loop_wall_s']:.2f} | {x['outside_loop_s']:.2f} | "
            f"{x['real_time_factor']:.2f}× | {x['loop_real_time_factor']:.2f}× |"
        )
    L.append("")
    return "\n".join(L)


def update(out: Path, res: dict) -> str:
    """Replace this benchmark's part of ``out/benchmarks.json`` and write ``benchmarks.md``
    again from it (``run_all.update_part``); the new markdown."""
    import run_all

    return run_all.update_part(
        out, "startup", {**res, "separate_run": True}, SOURCE, check_rows(res)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default=None, help="scratch folder (default: a temp dir)")
    parser.add_argument("--repeat", type=int, default=3, help="interleaved rounds")
    parser.add_argument(
        "--update", default=None, help="replace this part of DIR/benchmarks.json and .md"
    )
    args = parser.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="vortexnav-startup-"))
    work.mkdir(parents=True, exist_ok=True)
    import machine_ceiling  # benchmarks/machine_ceiling.py: which machine, how fast today

    stamp = machine_ceiling.stamp()
    try:
        res = {**bench(work, max(1, args.repeat)), "machine": stamp}
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    if args.update:
        update(Path(args.update), res)
    print(markdown(res))
    for row in check_rows(res):
        print(f"{row['check']}: {row['wall']} (target {row['target']})")


if __name__ == "__main__":
    main()
