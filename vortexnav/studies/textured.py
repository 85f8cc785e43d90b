"""The textured-world study: scenarios A-D with ideal matching and with image features, side by
side, plus the match precision of every image run (simulation only).

teach the textured world -> build-db ideal and orb -> replay A-D with each front-end and each
switching rule of ``RULES`` -> metrics (ē, Δ, collisions, completed) and, for the image runs,
the ground-truth precision of the inliers (:mod:`vortexnav.studies.precision`) and the real-time
factor of the replay -> ``report.md`` and ``metrics.json`` in ``out``.

    python -m vortexnav.studies.textured --out reports/textured --work runs/textured \\
        --renderer tiny

``--renderer`` draws the teach and every replay with that renderer instead of the textured
world's ``[camera] renderer`` (the committed report: the tiny renderer).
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

import numpy as np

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


def _replay_one(db: str, scenario: str, out: str, rule: str, renderer: str | None = None) -> dict:
    from vortexnav.pipeline.replay import ReplayOptions, replay

    t0 = time.perf_counter()
    opts = ReplayOptions(switch_rule=rule, renderer=renderer)
    r = replay(db, scenario, out, options=opts, force=True, progress=False)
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


def path_analysis(recording: str | Path, db_path: str | Path, taught: np.ndarray) -> dict:
    """Where a replay drove, against the taught path ``taught`` (n, 3) (x, y, theta):
    its length [m], the signed lateral offset from the nearest taught pose (median [m]; +:
    left of the taught heading, the inside of the counter-clockwise loop), where each key image
    was declared reached (along-track distance still to go to its pose, median [m]), the final
    pose against the last key pose (along-track, lateral [m]) and the median step-to-step
    change of e while the key image stays the same [px] (how noisy e is)."""
    from vortexnav.database.store import load_database
    from vortexnav.io.reader import Recording

    df = Recording.open(recording).control_frame()
    keys = load_database(db_path).key_poses
    xy = df[["x", "y"]].to_numpy(dtype=float)
    j = np.argmin(np.hypot(*(xy[:, None, :] - taught[None, :, :2]).transpose(2, 0, 1)), axis=1)
    th = taught[j, 2]
    d = xy - taught[j, :2]
    lateral = -d[:, 0] * np.sin(th) + d[:, 1] * np.cos(th)

    def along_lat(i: int, k: int) -> tuple[float, float]:
        kx, ky, kth = keys[k]
        dx, dy = kx - xy[i, 0], ky - xy[i, 1]
        return dx * np.cos(kth) + dy * np.sin(kth), -dx * np.sin(kth) + dy * np.cos(kth)

    ki = df.key_index.to_numpy()
    switches = np.flatnonzero(np.diff(ki) != 0)
    along = [along_lat(i, ki[i])[0] for i in switches]
    fa, fl = along_lat(len(df) - 1, len(keys) - 1)
    last = [
        {
            "key": int(ki[i]),
            "step": int(i),
            "to_go_m": float(along_lat(i, ki[i])[0]),
            "lateral_m": float(-along_lat(i, ki[i])[1]),
            "e_px": float(df.e_px.iloc[i]),
            "n_matched": int(df.n_matched.iloc[i]),
        }
        for i in switches[-3:]
    ]
    e, n = df.e_px.to_numpy(dtype=float), df.n_matched.to_numpy()
    same = (np.diff(ki) == 0) & (n[1:] > 0) & (n[:-1] > 0)
    de = float(np.median(np.abs(np.diff(e)[same]))) if same.any() else None
    return {
        "path_m": float(np.sum(np.hypot(*np.diff(xy, axis=0).T))),
        "lateral_median_m": float(np.median(lateral)),
        "switch_along_median_m": float(np.median(along)) if along else None,
        "final_along_m": float(fa),
        "final_lateral_m": float(-fl),
        "e_step_change_median_px": de,
        "n_matched_median": float(np.median(n)),
        "last_switches": last,
        "steps_after_last_switch": int(len(df) - 1 - switches[-1]) if len(switches) else None,
    }


def taught_path(teach_file: str | Path) -> np.ndarray:
    """(n, 3) poses (x, y, theta) of a teach recording's ``/robot/pose``."""
    from vortexnav.io.reader import Recording

    out = []
    for _, _, m in Recording.open(teach_file).messages(["/robot/pose"]):
        q = m.pose.orientation
        th = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        out.append((m.pose.position.x, m.pose.position.y, th))
    return np.array(out, dtype=float)


def _precision_one(out: str, db: str, every: int) -> dict:
    from vortexnav.studies.precision import match_precision

    return match_precision(out, db, every=every).to_dict()


def _drawn_by(teach_file: Path) -> str | None:
    """The renderer a teach recording was drawn with in place of its world's (its metadata's
    ``renderer``), None when it was the world's own."""
    from vortexnav.io.reader import Recording

    with Recording.open(teach_file) as rec:
        return rec.metadata.get("vortexnav", {}).get("renderer")


def _teach_and_build(world, work: Path, teach_file: Path, reuse: bool, renderer) -> tuple:
    """Teach ``world`` into ``teach_file`` (drawn by ``renderer``) and build a database of each
    front-end of ``FRONTENDS`` in ``work`` (``reuse``: keep those there): (databases, build
    times [s]), each by front-end."""
    from vortexnav.database.store import load_database
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.teach import teach

    reuse = reuse and teach_file.is_file() and _drawn_by(teach_file) == renderer
    if not reuse:  # none there, or drawn by another renderer: taught again, its databases too
        teach(world, teach_file, force=True, progress=False, renderer=renderer)
    dbs, build_s = {}, {}
    for fe in FRONTENDS:
        t0 = time.perf_counter()
        if reuse and (work / f"db-{fe}" / "database.json").is_file():
            dbs[fe] = load_database(work / f"db-{fe}")
        else:
            dbs[fe] = build_database(teach_file, work / f"db-{fe}", force=True, features=fe)
        build_s[fe] = time.perf_counter() - t0
    return dbs, build_s


def run_study(
    out: str | Path,
    work: str | Path,
    *,
    scenarios: tuple[str, ...] = ("A", "B", "C", "D"),
    every: int = 3,
    workers: int = 2,
    reuse: bool = False,
    renderer: str | None = None,
) -> dict:
    """Run the study (see the module docstring); returns the metrics written to ``out``.
    ``renderer``: what draws the teach and the replays (None: the world's)."""
    from vortexnav.pool import SpawnPool
    from vortexnav.world.files import load_world

    load_start = os.getloadavg()[0]
    out, work = Path(out), Path(work)
    work.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    world = resources.shipped("datasets/worlds/textured.toml")
    teach_file = work / "teach.mcap"
    dbs, build_s = _teach_and_build(world, work, teach_file, reuse, renderer)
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
                renderer,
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
    taught = taught_path(teach_file)
    for sp in specs:
        runs[sp.name]["path"] = path_analysis(
            work / f"{sp.name}.mcap", dbs[sp.frontend].path, taught
        )
    result = {
        "world": "datasets/worlds/textured.toml",
        "renderer": renderer or load_world(world).camera.renderer,
        "key_images": {fe: dbs[fe].n_keys for fe in FRONTENDS},
        "build_db_s": build_s,
        "precision_every": every,
        "workers": workers,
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
        "database; the switching rule is the paper's (`raw`) or the `matched-set` variant."
        + (
            f" Every frame drawn by the {result['renderer']} renderer (`--renderer`)."
            if result.get("renderer")
            else ""
        ),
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
    if all("path" in r for r in runs.values()):
        lines += ["", *path_section(runs)]
    if result.get("sift"):
        orb_keys = result["key_images"].get("orb")
        lines += ["", *sift_section(result["sift"], runs, orb_keys)]
    n = result["precision_every"]
    nth = {1: "every", 2: "every 2nd", 3: "every 3rd"}.get(n, f"every {n}th")
    lines += [
        "",
        f"Precision: {nth} step of each image run is rendered again at its logged "
        "pose, matched again (the same pairs: the step's e is checked against the logged one) "
        "and each inlier's key-image point is reprojected with the rendered depth and the known "
        "poses (`vortexnav.studies.precision`). Real-time factor: simulated time over wall-clock "
        "time of the whole replay (render, matching, logging), "
        f"{result.get('workers', 2)} replay(s) at a time, on a shared 2-core machine: these "
        "real-time factors are indicative, not the front end's best; "
        "`benchmarks/vision_matching.py` measures its cost per step.",
        "",
    ]
    return "\n".join(lines)


def path_section(runs: dict) -> list[str]:
    """The report's "where the runs drove" table and what it says (paper's rule only)."""
    raw = [r for r in runs.values() if r["rule"] == "raw"]
    L = [
        "## Where the runs drove (paper's rule)",
        "",
        "Against the taught path: length driven, median lateral offset (+: left of the taught "
        "heading = inside the counter-clockwise loop), median along-track distance still to go "
        "to a key pose when it is declared reached, the final pose against the last key pose, "
        "and the median step-to-step change of e while the key image stays the same.",
        "",
        "| scenario | front-end | path [m] | lateral offset [m] | to go at a switch [m] | "
        "final: to go [m] | final: lateral [m] | step change of e [px] | matched points |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in raw:
        a = r["path"]
        L.append(
            f"| {r['scenario']} | {r['frontend']} | {a['path_m']:.1f} | "
            f"{a['lateral_median_m']:+.2f} | {_fmt(a['switch_along_median_m'], '+.2f')} | "
            f"{a['final_along_m']:+.2f} | {a['final_lateral_m']:+.2f} | "
            f"{_fmt(a['e_step_change_median_px'], '.2f')} | {a['n_matched_median']:.0f} |"
        )

    def rng(fe: str, key: str, spec: str, ok=lambda r: True) -> str:
        v = [r["path"][key] for r in raw if r["frontend"] == fe and ok(r)]
        v = [x for x in v if x is not None]
        return f"{format(min(v), spec)}–{format(max(v), spec)}" if v else "–"

    done = lambda r: r["completed"]  # noqa: E731
    L += [
        "",
        "ORB runs take fewer steps because they drive a shorter loop, not because they skip "
        f"key images: they settle inside the taught loop (median lateral offset "
        f"{rng('orb', 'lateral_median_m', '+.2f')} m; path {rng('orb', 'path_m', '.1f')} m) while "
        f"ideal matching settles outside ({rng('ideal', 'lateral_median_m', '+.2f')} m; path "
        f"{rng('ideal', 'path_m', '.1f')} m; the taught loop is 60 m). Their large Δ is "
        "along-track: the last key image is declared reached with "
        f"{rng('orb', 'final_along_m', '.2f')} m still to go (ideal, completed runs: "
        f"{rng('ideal', 'final_along_m', '+.2f', done)} m). ORB's e jumps "
        f"{rng('orb', 'e_step_change_median_px', '.1f')} px from step to step (ideal "
        f"{rng('ideal', 'e_step_change_median_px', '.1f')} px: the inlier set changes every "
        'frame), so the paper\'s "e < τ and e starts to rise" fires on the first upward jump '
        "after e falls below τ, well before the minimum. The controller keeps one heading "
        "degree of freedom (the mean abscissa): the lateral offset where the means agree "
        "depends on the depths of the matched points, which differ between the posters and "
        "spheres ORB matches and the spheres ideal matching uses (a reading of the numbers, not "
        "tested further).",
    ]
    for r in raw:
        if r["completed"]:
            continue
        a = r["path"]
        sw = "; ".join(
            f"key {x['key'] + 1} with {x['to_go_m']:+.1f} m to go, {x['lateral_m']:+.1f} m "
            f"lateral, e {x['e_px']:.1f} px on {x['n_matched']} points"
            for x in a["last_switches"]
        )
        L += [
            "",
            f"{r['scenario']} with {r['frontend']} matching stops ({r['stop_reason']}) at key "
            f"image {r['key_images_reached'] + 1} (1-based). Its last switches: {sw}. The robot "
            "is then metres to the side of the taught path (after the avoidance) and e of the "
            "current key image stays above τ: the paper's rule does not fire while the robot "
            "drives past, it switches late, far past the key pose, and the next key image's "
            f"features are out of view ({a['steps_after_last_switch']} steps after the last "
            "switch the features are lost): the failure mode DESIGN.md's feasibility notes "
            "describe. The matched-set rule, which judges the rise of e on the points matched "
            "at both steps, completes it.",
        ]
    return L


def run_sift(
    out: str | Path,
    work: str | Path,
    scenario: str = "A",
    every: int = 3,
    renderer: str | None = None,
) -> dict:
    """SIFT once, closed loop: build-db --features sift on the study's teach recording, replay
    ``scenario`` with the paper's rule (drawn by ``renderer``, None: the world's), its
    precision and path; written to ``out/sift-<scenario>.json`` (the report shows it beside
    ORB)."""
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.studies.precision import match_precision

    out, work = Path(out), Path(work)
    c0 = time.process_time()
    db = build_database(work / "teach.mcap", work / "db-sift", force=True, features="sift")
    res: dict = {"key_images": db.n_keys, "build_db_cpu_s": time.process_time() - c0}
    c0 = time.process_time()
    rec = work / f"{scenario}-sift-raw.mcap"
    scn = resources.shipped(f"datasets/scenarios/textured/{scenario}.toml")
    opts = ReplayOptions(renderer=renderer)
    r = replay(db.path, scn, rec, options=opts, force=True, progress=False)
    res.update(
        scenario=scenario,
        steps=r.steps,
        completed=r.completed,
        stop_reason=r.stop_reason,
        e_mean_px=r.e_mean_px,
        delta_cm=r.delta_cm,
        collisions=r.collisions,
        key_images_reached=r.key_images_reached,
        replay_cpu_s=time.process_time() - c0,
        navigate_ms_per_step=1e3 * r.timings_s.get("navigate", 0.0) / r.steps,
    )
    res["precision"] = match_precision(rec, db.path, every=every).to_dict()
    res["path"] = path_analysis(rec, db.path, taught_path(work / "teach.mcap"))
    (out / f"sift-{scenario}.json").write_text(json.dumps(res, indent=1) + "\n")
    return res


def sift_section(sift: dict, runs: dict, orb_keys: int | None = None) -> list[str]:
    """SIFT's one closed-loop run beside ORB's on the same scenario."""
    orb = runs.get(f"{sift['scenario']}-orb-raw")
    pr = sift["precision"]
    L = [
        f"## SIFT, once (scenario {sift['scenario']}, paper's rule)",
        "",
        "| front-end | key images | ē [px] | Δ [cm] | collisions | completed | steps | "
        "inliers within 2 px | median error [px] | matched points |",
        "| --- | ---: | ---: | ---: | ---: | :---: | ---: | ---: | ---: | ---: |",
        f"| sift | {sift['key_images']} | {sift['e_mean_px']:.1f} | {sift['delta_cm']:.0f} | "
        f"{sift['collisions']} | {'yes' if sift['completed'] else 'no'} | {sift['steps']} | "
        f"{100 * pr['within_2px']:.1f} % | {pr['median_px']:.2f} | "
        f"{sift['path']['n_matched_median']:.0f} |",
    ]
    if orb:
        po = orb.get("precision") or {}
        L.append(
            f"| orb | {orb_keys or '–'} | {orb['e_mean_px']:.1f} | {orb['delta_cm']:.0f} | "
            f"{orb['collisions']} | {'yes' if orb['completed'] else 'no'} | {orb['steps']} | "
            f"{_fmt(100 * po['within_2px'] if po else None, '.1f')} % | "
            f"{_fmt(po.get('median_px'), '.2f')} | "
            f"{_fmt(orb['path']['n_matched_median'] if 'path' in orb else None, '.0f')} |"
        )
    L += [
        "",
        f"SIFT's navigate stage takes {sift['navigate_ms_per_step']:.0f} ms a step on a shared "
        "2-core machine (detection dominates; see `benchmarks/vision_matching.py`). The matcher's "
        "forward-backward and second checks were tuned on ORB; SIFT's inliers keep a longer "
        f"tail (95th percentile {pr['p95_px']:.1f} px), below the 95 % target.",
    ]
    return L


def refresh_report(out: str | Path, work: str | Path) -> dict:
    """Recompute the path analysis of ``out/metrics.json``'s runs from the recordings in
    ``work`` and rewrite the report (no replay)."""
    out, work = Path(out), Path(work)
    result = json.loads((out / "metrics.json").read_text())
    taught = taught_path(work / "teach.mcap")
    for name, r in result["runs"].items():
        r["path"] = path_analysis(work / f"{name}.mcap", work / f"db-{r['frontend']}", taught)
    for f in sorted(out.glob("sift-*.json")):
        result["sift"] = json.loads(f.read_text())
    (out / "metrics.json").write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    (out / "report.md").write_text(report_markdown(result))
    return result


def main() -> None:  # pragma: no cover - the study's entry point
    import argparse

    from vortexnav.nav.choices import RENDERERS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="reports/textured")
    ap.add_argument("--work", default="runs/textured")
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--scenarios", default="ABCD")
    ap.add_argument("--reuse", action="store_true", help="reuse teach.mcap and the databases")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--refresh", action="store_true", help="only recompute the path analysis and the report"
    )
    ap.add_argument("--sift", action="store_true", help="also run SIFT once on scenario A")
    ap.add_argument("--renderer", choices=RENDERERS, help="default: the world's")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.sift:
        run_sift(args.out, args.work, renderer=args.renderer)
    if args.refresh or args.sift:
        refresh_report(args.out, args.work)
        return
    run_study(
        args.out,
        args.work,
        scenarios=tuple(args.scenarios),
        every=args.every,
        reuse=args.reuse,
        workers=args.workers,
        renderer=args.renderer,
    )


if __name__ == "__main__":  # pragma: no cover
    # run the importable module's main, so pool workers find its functions by name
    from vortexnav.studies import textured

    textured.main()
