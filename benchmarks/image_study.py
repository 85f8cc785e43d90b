"""The rendered image D study's time: a sample on 1 and 2 workers, and the study itself.

    python benchmarks/image_study.py [--draws 4] [--repeat 3] [--out DIR | --from-sweep DIR]
                                     [--update reports]

The study is ``sweeps/image-d-100.toml``: the textured world's scenario D over 100 feature
draws, each taught at 10 Hz and built with ORB, replayed by the paper's method and by the
image-only variant (the lateral primary task with the robust switching rule), the realistic
noise set on every replay: 100 teaches and 200 rendered replays with the image front-end.

- the sample: its first ``--draws`` draws (both methods each), from scratch, on 1 worker and
  on 2, ``--repeat`` pairs in ABBA order (``run_all.bench_d_study``): the 2-worker speed-up
  of each pair, their median, and the whole study's time on 2 workers extrapolated from the
  median 2-worker wall time;
- ``--out DIR``: the study itself, run on 2 workers into ``DIR`` through the sweep engine
  (``run_all.run_d_study``; resumable: what a part of it reused is reported);
- ``--from-sweep DIR``: instead, the study as ``vortexnav sweep --spec
  sweeps/image-d-100.toml --out DIR --workers 2`` ran it, read from the sweep's own
  ``timing.json`` and ``results.csv`` (the engine's wall time, its workers' CPU time).

With ``--update DIR`` the results replace this benchmark's rows of ``DIR/benchmarks.json``'s
Must-show table and its section, and ``DIR/benchmarks.md`` is written again, as
``startup.py --update`` does. Otherwise the section is printed.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import tempfile
from pathlib import Path

import run_all
from run_all import _readings

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "sweeps" / "image-d-100.toml"
SOURCE = "image_study"
"""The ``source`` of this benchmark's rows in the Must-show table (``--update`` replaces them)."""
TARGET_MIN = 30.0


def sample(work: Path, draws: int, repeat: int) -> dict:
    """The first ``draws`` draws on 1 and 2 workers, ``repeat`` ABBA pairs; the whole
    study's minutes on 2 workers extrapolated from each pair's 2-worker wall time."""
    from vortexnav.sweep.spec import load_sweep

    total = len(load_sweep(SPEC).feature_seeds)
    d = run_all.bench_d_study(work, draws, repeat, spec=SPEC)
    t2 = [x["workers_2"]["wall_s"] for x in d["pairs"]]
    c1 = [x["workers_1"]["cpu_s_per_draw"] for x in d["pairs"]]
    return {
        **{k: v for k, v in d.items() if not k.startswith("study_1000")},
        "study_draws": total,
        "study_min_2_workers": total * statistics.median(t2) / draws / 60,
        "study_min_readings": [total * t / draws / 60 for t in t2],
        "study_min_2_workers_cpu": total * statistics.median(c1) / 2 / 60,
    }


def from_sweep(folder: Path) -> dict:
    """The study as ``vortexnav sweep`` ran it into ``folder``: its ``timing.json`` (the
    engine's elapsed time, the workers' CPU) and its rows."""
    from vortexnav.sweep.spec import load_sweep

    timing = json.loads((folder / "timing.json").read_text())
    with (folder / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    draws = len(load_sweep(SPEC).feature_seeds)
    runs = draws * run_all._runs_per_draw(SPEC)
    ok = sum(r["status"] == "ok" for r in rows)
    replayed = int(timing["runs_replayed"])
    return {
        "spec": str(SPEC.relative_to(ROOT)),
        "out": str(folder),
        "draws": draws,
        "study_draws": draws,
        "finished": len(rows) == runs and ok == runs and replayed == runs,
        "workers": int(timing["workers"]),
        "wall_s": float(timing["elapsed_s"]),
        "workers_cpu_s": float(timing["workers_cpu_s"]),
        "utilisation": float(timing["timeline"]["utilisation"]),
        "runs_replayed": replayed,
        "runs_reused": len(rows) - replayed,
        "completed": sum(r["completed"] == "True" for r in rows),
        "failed": len(rows) - ok,
        "read_from_sweep": True,
    }


def check_rows(res: dict) -> list[dict]:
    """This benchmark's rows of the Must-show table (``source`` marks them)."""
    rows = []
    s = res.get("sample")
    if s:
        n = s["repeat"]
        how = "one reading" if n == 1 else f"median of {n} interleaved readings"
        rows.append(
            {
                "source": SOURCE,
                "check": f"rendered image D study (`{s['spec']}`: {s['study_draws']} teaches, "
                f"{s['study_draws'] * 2} replays, ORB, the noise set), 2 workers (extrapolated "
                f"from {s['draws']} draws)",
                "target": f"< {TARGET_MIN:.0f} min",
                "wall": f"{s['study_min_2_workers']:.0f} min",
                "cpu": f"{s['study_min_2_workers_cpu']:.0f} min",
                "how": how + " (the 2-worker runs of the pairs)",
                "readings": _readings(s["study_min_readings"], " min", 1),
            }
        )
        rows.append(
            {
                "source": SOURCE,
                "check": "sweep speed-up on 2 workers (the image D study's draws)",
                "target": "≥ 1.9×",
                "wall": f"{s['speedup_2_workers']:.2f}×",
                "cpu": f"utilisation {s['workers_2']['utilisation']:.2f}",
                "how": how + ", 1 and 2 workers alternated ABBA, one speed-up per pair",
                "readings": _readings(s["speedup_readings"], "×")
                + " (utilisation: "
                + _readings([x["workers_2"]["utilisation"] for x in s["pairs"]])
                + ")",
            }
        )
    f = res.get("study")
    if f:
        rows.append(
            {
                "source": SOURCE,
                "check": f"rendered image D study, {f['draws'] * 2} replays on {f['workers']} "
                "workers, " + ("finished" if f["finished"] else "not finished"),
                "target": f"< {TARGET_MIN:.0f} min",
                "wall": f"{f['wall_s'] / 60:.1f} min",
                "cpu": f"{f['workers_cpu_s'] / 60 / f['workers']:.1f} min per worker",
                "how": "one run (the study itself"
                + (", `vortexnav sweep`'s own timing)" if f.get("read_from_sweep") else ")"),
                "readings": "",
            }
        )
    return rows


def markdown(res: dict) -> str:
    """The section of ``benchmarks.md``."""
    L = ["## The rendered image D study (`benchmarks/image_study.py`)", ""]
    L.append(
        f"`{SPEC.relative_to(ROOT)}`: each draw a 10 Hz teach of the textured world, build-db "
        "with ORB, and two rendered replays of D with the image front-end and the noise set "
        "(the paper's method; lateral+robust), in the sweep's worker processes. Measured in a "
        "run of its own (`benchmarks/image_study.py --update`), not with the rest of this "
        "report."
    )
    if "machine" in res:  # reports written before the stamp have none
        import machine_ceiling

        L += ["", machine_ceiling.stamp_markdown(res["machine"])]
    s = res.get("sample")
    if s:
        L += [
            "",
            "| workers | wall [s] | s per draw per worker | CPU per draw [s] | utilisation | "
            "completed | failed |",
            "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        for w in (1, 2):
            x = s[f"workers_{w}"]
            L.append(
                f"| {w} | {x['wall_s']:.1f} | {x['s_per_draw_per_worker']:.2f} | "
                f"{x['cpu_s_per_draw']:.2f} | {x['utilisation']:.2f} | {x['completed']} | "
                f"{x['failed']} |"
            )
        L += [
            "",
            f"The first {s['draws']} draws ({s['draws'] * 2} replays): 2-worker speed-up "
            f"**{s['speedup_2_workers']:.2f}×**"
            + run_all._timeline_md(s["workers_1"], s["workers_2"], s["draws"] * 2, uneven=True)
            + run_all._pairs_md(s)
            + "; the whole study on 2 workers: "
            f"**{s['study_min_2_workers']:.0f} min** at this sample's 2-worker rate "
            f"({s['study_min_2_workers_cpu']:.0f} min from the CPU time per draw on two free "
            "cores)."
            + (
                f" On one worker the runs used {s['workers_1']['utilisation']:.2f} cores, the "
                "other core being free (OpenCV's own thread pool in the worker, before the "
                "workers ran OpenCV on one thread): the 1-worker wall time is shorter than its "
                "CPU time, and the speed-up reads below the ratio of the CPU times per draw."
                if s["workers_1"]["utilisation"] > 1.05
                else ""
            ),
        ]
    f = res.get("study")
    if f:
        state = (
            "**finished**: every run of the study ran"
            if f["finished"]
            else f"**not finished**: {f['runs_replayed']} runs replayed"
        )
        source = (
            "as `vortexnav sweep` ran it (its own `timing.json`: the engine's elapsed time and "
            "its workers' CPU time)"
            if f.get("read_from_sweep")
            else "through the sweep engine"
        )
        L += [
            "",
            f"The study itself, {source}: {state}, on {f['workers']} workers in **"
            f"{f['wall_s'] / 60:.1f} min wall** ({f['workers_cpu_s'] / 60:.1f} min of the "
            f"workers' CPU time, utilisation {f['utilisation']:.2f}, "
            f"{f['workers_cpu_s'] / f['draws']:.1f} s of CPU a draw); completed "
            f"{f['completed']}, failed {f['failed']}"
            + (f", {f['runs_reused']} reused from an earlier call" if f["runs_reused"] else "")
            + ".",
        ]
    L.append("")
    return "\n".join(L)


def update(out: Path, res: dict) -> str:
    """Replace this benchmark's part of ``out/benchmarks.json`` and write ``benchmarks.md``
    again from it (``run_all.update_part``); the new markdown."""
    return run_all.update_part(out, "image_study", res, SOURCE, check_rows(res))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default=None, help="scratch folder (default: a temp dir)")
    parser.add_argument("--draws", type=int, default=4, help="draws of the sample (0: none)")
    parser.add_argument("--repeat", type=int, default=3, help="ABBA pairs of the sample")
    whole = parser.add_mutually_exclusive_group()
    whole.add_argument("--out", default=None, help="also run the study into this folder")
    whole.add_argument(
        "--from-sweep", default=None, help="read the study from this finished sweep folder"
    )
    parser.add_argument(
        "--update", default=None, help="replace this part of DIR/benchmarks.json and .md"
    )
    args = parser.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="vortexnav-image-study-"))
    work.mkdir(parents=True, exist_ok=True)
    import machine_ceiling  # benchmarks/machine_ceiling.py: which machine, how fast today

    res: dict = {"machine": machine_ceiling.stamp()}
    try:
        if args.draws > 0:
            res["sample"] = sample(work, args.draws, max(1, args.repeat))
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    if args.out:
        res["study"] = run_all.run_d_study(Path(args.out), None, 2, spec=SPEC)
    elif args.from_sweep:
        res["study"] = from_sweep(Path(args.from_sweep))
    if "study" in res:  # the report names the folder, not where this machine keeps it
        res["study"]["out"] = run_all._shown(res["study"]["out"])
    if args.update:
        update(Path(args.update), res)
    print(markdown(res))
    for row in check_rows(res):
        print(f"{row['check']}: {row['wall']} (target {row['target']})")


if __name__ == "__main__":
    main()
