"""The textured-world study: scenarios A-D with ideal matching and with image features, side by
side, plus the match precision of every image run (simulation only).

teach the textured world -> build-db ideal and orb -> replay A-D with each front-end and each
switching rule of ``RULES`` -> metrics (ē, Δ, collisions, completed) and, for the image runs,
the ground-truth precision of the inliers (:mod:`vortexnav.studies.precision`) and the real-time
factor of the replay -> ``report.md`` and ``metrics.json`` in ``out``.

    python -m vortexnav.studies.textured --out reports/textured --work runs/textured
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

from vortexnav import resources

log = logging.getLogger(__name__)

RULES = ("raw", "matched-set")
FRONTENDS = ("ideal", "orb")


@dataclass(frozen=True)
class RunSpec:
    scenario: str
    frontend: str
    rule: str

    @property
    def name(self) -> str:
        return f"{self.scenario}-{self.frontend}-{self.rule}"


def _replay_one(db: str, scenario: str, out: str, rule: str) -> dict:
    from vortexnav.replay import ReplayOptions, replay

    t0 = time.perf_counter()
    r = replay(
        db, scenario, out, options=ReplayOptions(switch_rule=rule), force=True, progress=False
    )
    wall = time.perf_counter() - t0
    return {
        "steps": r.steps,
        "completed": r.completed,
        "stop_reason": r.stop_reason,
        "key_images_reached": r.key_images_reached,
        "e_mean_px": r.e_mean_px,
        "delta_cm": r.delta_cm,
        "collisions": r.collisions,
        "min_clearance_m": r.min_clearance_m,
        "wall_s": wall,
        "realtime_factor": r.steps / 30.0 / wall,
        "navigate_ms_per_step": 1e3 * r.timings_s.get("navigate", 0.0) / max(1, r.steps),
    }


def _precision_one(out: str, db: str, every: int) -> dict:
    from vortexnav.studies.precision import match_precision

    return match_precision(out, db, every=every).to_dict()


def run_study(
    out: str | Path,
    work: str | Path,
    *,
    scenarios: tuple[str, ...] = ("A", "B", "C", "D"),
    every: int = 3,
    workers: int = 2,
    reuse: bool = False,
) -> dict:
    """Run the study (see the module docstring); returns the metrics written to ``out``."""
    from vortexnav.database import build_database, load_database
    from vortexnav.pool import SpawnPool
    from vortexnav.teach import teach

    load_start = os.getloadavg()[0]
    out, work = Path(out), Path(work)
    work.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    world = resources.shipped("datasets/worlds/textured.toml")
    teach_file = work / "teach.mcap"
    if not (reuse and teach_file.is_file()):
        teach(world, teach_file, force=True, progress=False)
    dbs = {}
    build_s = {}
    for fe in FRONTENDS:
        t0 = time.perf_counter()
        if reuse and (work / f"db-{fe}" / "database.json").is_file():
            db = load_database(work / f"db-{fe}")
        else:
            db = build_database(teach_file, work / f"db-{fe}", force=True, features=fe)
        build_s[fe] = time.perf_counter() - t0
        dbs[fe] = db
    specs = [RunSpec(s, fe, rule) for s in scenarios for fe in FRONTENDS for rule in RULES]
    runs: dict[str, dict] = {}
    with SpawnPool(workers) as ex:
        futs = {
            ex.submit(
                _replay_one,
                str(dbs[sp.frontend].path),
                str(resources.shipped(f"datasets/scenarios/textured/{sp.scenario}.toml")),
                str(work / f"{sp.name}.mcap"),
                sp.rule,
            ): sp
            for sp in specs
        }
        for f in cf.as_completed(futs):
            sp = futs[f]
            runs[sp.name] = {"scenario": sp.scenario, "frontend": sp.frontend, "rule": sp.rule}
            runs[sp.name].update(f.result())
            log.info("%s: %s", sp.name, runs[sp.name]["stop_reason"])
        image = [sp for sp in specs if sp.frontend != "ideal"]
        futs = {
            ex.submit(
                _precision_one, str(work / f"{sp.name}.mcap"), str(dbs[sp.frontend].path), every
            ): sp
            for sp in image
        }
        for f in cf.as_completed(futs):
            runs[futs[f].name]["precision"] = f.result()
    result = {
        "world": "datasets/worlds/textured.toml",
        "key_images": {fe: dbs[fe].n_keys for fe in FRONTENDS},
        "build_db_s": build_s,
        "precision_every": every,
        "load_average": [load_start, os.getloadavg()[0]],
        "runs": {k: runs[k] for k in sorted(runs)},
    }
    (out / "metrics.json").write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    (out / "report.md").write_text(report_markdown(result))
    return result


def _fmt(x, spec: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return format(x, spec)


def report_markdown(result: dict) -> str:
    """The study's report.md from its metrics."""
    runs = result["runs"]
    lines = [
        "# Textured world: ideal matching beside ORB image features",
        "",
        f"World `{result['world']}` (the paper's loop and spheres plus 45 textured posters), "
        f"scenarios `datasets/scenarios/textured/A-D` (the paper's obstacles). Key images: "
        + ", ".join(f"{fe} {n}" for fe, n in result["key_images"].items())
        + ". The paper's controller and parameters in every run; the front-end comes from the "
        "database; the switching rule is the paper's (`raw`) or the `matched-set` variant.",
        "",
        "| scenario | front-end | switch rule | ē [px] | Δ [cm] | collisions | completed | "
        "key images | steps | inliers within 2 px | median error [px] | real-time factor |",
        "| --- | --- | --- | ---: | ---: | ---: | :---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in runs.values():
        pr = r.get("precision")
        lines.append(
            f"| {r['scenario']} | {r['frontend']} | {r['rule']} | {_fmt(r['e_mean_px'], '.1f')} "
            f"| {_fmt(r['delta_cm'], '.0f')} | {r['collisions']} | "
            f"{'yes' if r['completed'] else 'no (' + r['stop_reason'] + ')'} | "
            f"{r['key_images_reached']} | {r['steps']} | "
            f"{_fmt(pr['within_2px'] * 100, '.1f') + ' %' if pr else '–'} | "
            f"{_fmt(pr['median_px'], '.2f') if pr else '–'} | "
            f"{_fmt(r['realtime_factor'], '.2f')} |"
        )
    image = [r for r in runs.values() if r["frontend"] != "ideal"]
    ok = [r for r in image if r["completed"] and r["collisions"] == 0]
    within = [(r["precision"]["within_2px"], r) for r in image if r.get("precision")]
    lines += [""]
    if within:
        worst, wr = min(within, key=lambda w: w[0])
        lines.append(
            f"Image runs: {len(ok)} of {len(image)} completed without collision; inliers within "
            f"2 px of their ground-truth reprojection: {100 * worst:.1f} % in the worst run "
            f"({wr['scenario']}, {wr['rule']}), {100 * max(w for w, _ in within):.1f} % in the "
            "best."
        )
    n = result["precision_every"]
    nth = {1: "every", 2: "every 2nd", 3: "every 3rd"}.get(n, f"every {n}th")
    lines += [
        "",
        f"Precision: {nth} step of each image run is rendered again at its logged "
        "pose, matched again (the same pairs: the step's e is checked against the logged one) "
        "and each inlier's key-image point is reprojected with the rendered depth and the known "
        "poses (`vortexnav.studies.precision`). Real-time factor: simulated time over wall-clock "
        "time of the whole replay (render, matching, logging), two replays at a time, on a "
        "shared 2-core machine"
        + (
            " (1-minute load average "
            + ", ".join(
                f"{v:.1f} at the {when}"
                for v, when in zip(result["load_average"], ("start", "end"), strict=False)
                if v is not None
            )
            + ": these factors are not the machine's; see `benchmarks/vision_matching.py`)."
            if "load_average" in result
            else "."
        ),
        "",
    ]
    return "\n".join(lines)


def main() -> None:  # pragma: no cover - the study's entry point
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="reports/textured")
    ap.add_argument("--work", default="runs/textured")
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--scenarios", default="ABCD")
    ap.add_argument("--reuse", action="store_true", help="reuse teach.mcap and the databases")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    run_study(
        args.out,
        args.work,
        scenarios=tuple(args.scenarios),
        every=args.every,
        reuse=args.reuse,
        workers=args.workers,
    )


if __name__ == "__main__":  # pragma: no cover
    # run the importable module's main, so pool workers find its functions by name
    from vortexnav.studies import textured

    textured.main()
