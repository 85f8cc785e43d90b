"""The robust switching rule beside the paper's on the textured world, image front-ends.

Teach the textured world once, build its ideal, ORB and SIFT databases, then replay scenarios
A-D (``datasets/scenarios/textured``) with each (front-end, rule) of ``RUNS``,
one replay at a time (each a ``vortexnav replay`` process under a time limit), and measure:
completed, collisions, Δ [cm], ē [px], the mean distance to the taught path over the whole run
and away from the boxes (the positions farther than 3 m of path length from every box, as the
Section V claim ``*-path`` measures it); for the image runs, the whole call's real-time factor,
the share of tracked frames, the median matching time and the match precision against the
rendered scene (:func:`vortexnav.studies.precision.match_precision`, matched as the replay
did). Replays track their image pairs as the replay's default does (ORB: tracked; SIFT: every
frame matched in full); a run named ``...-full`` matches every frame in full
(``--no-image-tracking``). Writes
``metrics.json`` and ``report.md`` to ``--out``.

    python -m experiments.variants.robust_switch --work runs/robust-switch \\
        --out reports/robust-switch --renderer tiny

``--renderer``: what draws the frames of the teach and of every replay (``vortexnav
--renderer``); the committed report was drawn by the tiny renderer, the textured world's
``[camera] renderer`` when it was made.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

NEAR_OBSTACLE_M = 3.0  # as datasets/claims/section5.toml's near_obstacle_m
RUNS = [
    (s, fe, rule)
    for s in "ABCD"
    for fe, rule in (
        ("ideal", "raw"), ("orb", "raw"), ("orb", "raw-full"), ("orb", "robust"),
        ("orb", "robust-full"), ("sift", "raw"), ("sift", "robust"), ("orb", "lateral+robust"),
        ("sift", "lateral+robust"),
    )
]  # fmt: skip
"""(scenario, front-end, rule): a rule ending in ``-full`` runs without image tracking, one
starting with ``lateral+`` with the lateral primary task (the image-only variant)."""
TIME_LIMIT_S = 900


def _cli(*args: str) -> float:
    """Run ``vortexnav ARGS``; its wall time [s]."""
    cmd = [sys.executable, "-m", "vortexnav.cli.main", "--no-progress", *args]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, timeout=TIME_LIMIT_S, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def image_measures(recording: Path, db_dir: Path, wall_s: float) -> dict:
    """Real-time factor of the whole call, tracked share, median match time and precision
    (matched as the replay matched: with tracking when its metadata says so)."""
    from vortexnav.io.reader import Recording
    from vortexnav.studies.precision import match_precision
    from vortexnav.vision.tracking import TrackSpec

    rec = Recording.open(recording)
    df = rec.control_frame()
    tracked = rec.metadata["vortexnav"].get("image_tracking", "off") != "off"
    prec = match_precision(recording, db_dir, every=3, tracking=TrackSpec() if tracked else None)
    return {
        "realtime_factor": float(df["t"].iloc[-1]) / wall_s,
        "tracked_share": float(df["tracked"].mean()) if "tracked" in df else 0.0,
        "match_ms_median": float(df["match_ms"].median()),
        "inliers_median": float(df["n_inliers"].median()),
        "precision": prec.to_dict(),
    }


def _drawn(renderer: str | None) -> tuple[str, ...]:
    """The ``--renderer`` option of the study's ``vortexnav`` calls (none: the world's)."""
    return () if renderer is None else ("--renderer", renderer)


def prepare(work: Path, renderer: str | None = None) -> None:
    """The teach recording and the three databases in ``work`` (kept when already there)."""
    work.mkdir(parents=True, exist_ok=True)
    teach = work / "teach.mcap"
    if not teach.is_file():
        world = "datasets/worlds/textured.toml"
        _cli("teach", "--world", world, "--out", str(teach), *_drawn(renderer))
    for fe in ("ideal", "orb", "sift"):
        if not (work / f"db-{fe}" / "database.json").is_file():
            _cli("build-db", str(teach), "--features", fe, "--out", str(work / f"db-{fe}"))


def away_from_boxes(xy: np.ndarray, taught: np.ndarray, obstacles) -> tuple[float, float]:
    """(mean distance to the taught path away from the boxes, near them) [m]."""
    from vortexnav.evaluate.behaviour import Box
    from vortexnav.world.geometry import polyline_project

    closed = np.vstack([taught, taught[:1]])
    length = float(np.hypot(*np.diff(closed, axis=0).T).sum())
    s_run, off = polyline_project(xy, taught, closed=True)
    centres = np.array([Box.of(o).corners.mean(axis=0) for o in obstacles]).reshape(-1, 2)
    s_box, _ = polyline_project(centres, taught, closed=True)
    near = np.zeros(len(xy), dtype=bool)
    for s_o in s_box:
        d = np.abs(s_run - s_o)
        near |= np.minimum(d, length - d) <= NEAR_OBSTACLE_M
    off = np.abs(off)
    return float(off[~near].mean()), float(off[near].mean()) if near.any() else float("nan")


def measure(recording: Path, db_dir: Path, scenario: str, taught: np.ndarray) -> dict:
    """The metrics of one replay."""
    from vortexnav.database.store import load_database
    from vortexnav.evaluate.metrics import compute_metrics
    from vortexnav.io.reader import Recording
    from vortexnav.world.files import load_scenario

    rec = Recording.open(recording)
    df = rec.control_frame()
    meta = rec.metadata["vortexnav"]
    keys = load_database(db_dir).key_poses
    m = compute_metrics(
        df, keys, meta.get("stop_reason", meta.get("completed")), taught_xy=taught,
        closed_path=True,
    )  # fmt: skip
    xy = df[["x", "y"]].to_numpy(float)
    away, near = away_from_boxes(xy, taught, load_scenario(scenario).obstacles)
    return {
        "completed": m.completed,
        "stop_reason": m.stop_reason,
        "collisions": m.collisions,
        "delta_cm": m.delta_cm,
        "e_mean_px": m.e_mean_px,
        "key_images_reached": m.key_images_reached,
        "n_keys": m.n_keys,
        "steps": m.steps,
        "path_dev_mean_m": m.path_dev_mean_m,
        "away_from_boxes_m": away,
        "near_boxes_m": near,
    }


def report(runs: dict, renderer: str | None = None) -> str:
    lines = [
        "# Robust switching on the textured world",
        "",
        "The paper's switching rule (`raw`) and the opt-in `robust` rule on the same databases "
        "(ideal matching as the reference), and the image-only variant `lateral+robust` (the "
        "lateral primary task, `--primary lateral`, with the robust rule). ORB runs track "
        "their matched pairs from frame to frame between full matches, SIFT runs match every "
        "frame in full (the replay's defaults); a rule marked *full* matches every frame in "
        "full (`--no-image-tracking`). Path: mean distance to the taught path over the "
        f"run, and away from the boxes (farther than {NEAR_OBSTACLE_M:g} m of path length from "
        "every box).",
        "",
        "Regenerate (one replay at a time; `--only A-orb-robust,...` reruns some rows):",
        "",
        "```bash",
        "python -m experiments.variants.robust_switch --work runs/robust-switch "
        "--out reports/robust-switch" + "".join(f" {a}" for a in _drawn(renderer)),
        "```",
        *(
            ["", f"Every frame drawn by the {renderer} renderer (`--renderer {renderer}`)."]
            if renderer
            else []
        ),
        "",
        "| scenario | front-end | rule | completed | collisions | Δ [cm] | ē [px] | key images "
        "| path [m] | away from boxes [m] |",
        "| --- | --- | --- | :---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, r in runs.items():
        s, fe, rule = name.split("-", 2)
        done = "yes" if r["completed"] else f"no ({r['stop_reason']})"
        lines.append(
            f"| {s} | {fe} | {_rule(rule)} | {done} | {r['collisions']} | {r['delta_cm']:.0f} | "
            f"{r['e_mean_px']:.1f} | {r['key_images_reached']}/{r['n_keys']} | "
            f"{r['path_dev_mean_m']:.2f} | {r['away_from_boxes_m']:.2f} |"
        )
    return "\n".join(lines + _image_table(runs)) + "\n"


def _rule(rule: str) -> str:
    return rule.replace("-full", " (full)")


def _image_table(runs: dict) -> list[str]:
    """The image runs' speed and precision (runs measured before these columns: none)."""
    rows = [(n, r) for n, r in runs.items() if "precision" in r]
    if not rows:
        return []
    lines = [
        "",
        "## Image runs: speed and match precision",
        "",
        "Real-time factor of the whole `vortexnav replay` call (simulated time over wall time, "
        "start-up included; one reading, on a machine shared with other work, so a lower bound); "
        "share of frames whose pairs were tracked; median matching time per frame; median "
        "inliers; precision: the inliers of every third step within 2 px of the ground-truth "
        "reprojection (the step matched as the replay matched it).",
        "",
        "| scenario | front-end | rule | real time | tracked | match [ms] | inliers "
        "| within 2 px | median error [px] |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, r in rows:
        s, fe, rule = name.split("-", 2)
        p = r["precision"]
        lines.append(
            f"| {s} | {fe} | {_rule(rule)} | {r['realtime_factor']:.2f}× | "
            f"{100 * r['tracked_share']:.0f} % | {r['match_ms_median']:.1f} | "
            f"{r['inliers_median']:.0f} | {100 * p['within_2px']:.1f} % | {p['median_px']:.2f} |"
        )
    return lines


def main() -> None:
    from vortexnav.studies.textured import taught_path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="runs/robust-switch", type=Path)
    ap.add_argument("--out", default="reports/robust-switch", type=Path)
    ap.add_argument("--only", help="comma-separated run names (e.g. A-orb-robust)")
    ap.add_argument("--renderer", choices=("tiny", "numpy"), help="default: the world's")
    a = ap.parse_args()
    prepare(a.work, a.renderer)
    taught = taught_path(a.work / "teach.mcap")[:, :2]
    out_json = a.out / "metrics.json"
    runs = json.loads(out_json.read_text()) if out_json.is_file() else {}
    wanted = set(a.only.split(",")) if a.only else None
    for s, fe, rule in RUNS:
        name = f"{s}-{fe}-{rule}"
        if wanted is not None and name not in wanted:
            continue
        scenario = f"datasets/scenarios/textured/{s}.toml"
        rec = a.work / f"{name}.mcap"
        full, lateral = rule.endswith("-full"), rule.startswith("lateral+")
        switch = rule.removesuffix("-full").removeprefix("lateral+")
        wall = _cli(
            "replay", "--db", str(a.work / f"db-{fe}"), "--scenario", scenario,
            "--out", str(rec), "--force", "--switch-rule", switch,
            *(("--no-image-tracking",) if full else ()),
            *(("--primary", "lateral") if lateral else ()), *_drawn(a.renderer),
        )  # fmt: skip
        runs[name] = measure(rec, a.work / f"db-{fe}", scenario, taught)
        if fe != "ideal":
            runs[name] |= image_measures(rec, a.work / f"db-{fe}", wall)
        print(name, json.dumps(runs[name]), flush=True)
        a.out.mkdir(parents=True, exist_ok=True)
        order = {f"{s}-{fe}-{r}": i for i, (s, fe, r) in enumerate(RUNS)}
        runs = dict(sorted(runs.items(), key=lambda kv: order.get(kv[0], 99)))
        out_json.write_text(json.dumps(runs, indent=1) + "\n")
        (a.out / "report.md").write_text(report(runs, a.renderer))


if __name__ == "__main__":
    main()
