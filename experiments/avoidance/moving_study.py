"""The moving-obstacle study over finished sweep folders: the methods side by side, per kind of
draw, the tentacles with and without the observer's predictions paired on the same draws, the
observer's velocity error against the simulator's truth, and top views of failures.

    vortexnav sweep --spec sweeps/moving-study.toml --out runs/moving-study --workers 2
    vortexnav sweep --spec sweeps/moving-study-stop.toml --out runs/moving-study-stop --workers 2
    vortexnav sweep --spec sweeps/moving-study-none.toml --out runs/moving-study-none --workers 2
    vortexnav sweep --spec sweeps/moving-study-static.toml --out runs/moving-study-static \
        --workers 2
    python -m experiments.avoidance.moving_study runs/moving-study runs/moving-study-stop \
        runs/moving-study-none runs/moving-study-static

(``python -m experiments.avoidance.moving_study --run`` runs the four sweeps first, then the
study: the one command that regenerates the report.) The
scenarios are the sweeps' random moving draws (``kind = "moving"``,
:mod:`vortexnav.world.moving_layouts`); a draw's kind is the first word of its description.

Per method (the avoidance, ``+safety-stop`` when on; :mod:`experiments.avoidance.study`): the
collision and completion rates with 95 % Wilson intervals, the minimum clearance, the run time,
the largest omega step and the RMS jerk of v omega. Per kind and method: the collision rate.
Paired (``tentacles`` vs ``tentacles-predict`` on the same draws, the T-ITS claim that the
velocities make the tentacles "safer, smoother and faster"): the draws where only one of them
collides (with the exact McNemar p-value), and the medians of the per-draw differences
(predict minus plain) of the clearance, the time (draws both complete without a collision),
the omega step and the jerk, with the share of draws where the prediction is better.

The observer (the runs of each ``tentacles-predict*`` method, ``/tracks`` against
``/obstacles``): at every step a
moving obstacle moves (true speed > 0), the confirmed track nearest its true centre within
0.75 m, once that track is at least 1 s old; its velocity error |v_track - v_true| [m/s]
(median, 90th percentile, per kind), the share of the steps a moving obstacle moves within the
scanner's reach (its range plus the obstacle's half diagonal, in front of the scanner) that
have such a track (coverage), and the speed of tracks on the static box of ``crossing-box``
draws (the observer's centroid limit).

Writes ``reports/avoidance/moving-study/`` (``--out DIR``: DIR): ``results.csv`` (a row per
run with its kind), ``table.md`` (every table), ``methods.png`` (rates and clearances per
method), ``kinds.png`` (collision rate per kind and method) and ``failures.png`` (top views of
collided runs, the obstacles with their tracks).
"""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from experiments.avoidance.study import ORDER, figure, markdown, method_table, run_rows
from vortexnav.evaluate.variants import wilson

ROOT = Path(__file__).resolve().parents[2]
KINDS = ("crossing", "head-on", "overtake", "crossing-box")
SWEEPS = ("moving-study", "moving-study-stop", "moving-study-none", "moving-study-static")
PAIRS = (
    ("tentacles", "tentacles-predict"),  # the T-ITS claim
    ("tentacles-predict", "tentacles-predict-static"),
    ("vortex", "vortex+safety-stop"),
    ("tentacles", "tentacles+safety-stop"),
    ("tentacles-predict", "tentacles-predict+safety-stop"),
)
"""The paired comparisons of the report (a, b): b against a on the draws both ran."""
MATCH_M = 0.75  # a track within this of an obstacle's true centre is its estimate
MIN_AGE_S = 1.0  # track-steps of tracks younger than this are left out


def kind_of(folder: Path, scenario: str) -> str:
    """The kind of a drawn scenario (the first word of its description)."""
    text = (folder / "scenarios" / f"{scenario}.toml").read_text(encoding="utf-8")
    return tomllib.loads(text).get("description", "").split(":", 1)[0]


def study_rows(folders: list[Path]) -> pd.DataFrame:
    """Every run of the folders: :func:`run_rows` with the ``kind`` and the ``folder``."""
    parts = []
    for f in folders:
        rows = run_rows(f)
        rows.insert(2, "kind", [kind_of(f, s) for s in rows["scenario"]])
        rows["folder"] = str(f)
        parts.append(rows)
    return pd.concat(parts, ignore_index=True)


def observer_errors(run_dir: Path, scenario) -> dict[str, list[float]]:
    """The observer's errors of one ``tentacles-predict`` run of ``scenario``: ``moving``
    (velocity errors of the moving obstacles' tracks [m/s]), ``missed`` (0/1 per step a
    moving obstacle moves within the scanner's reach: no track of it at least 1 s old),
    ``static`` (speeds of tracks on static obstacles [m/s])."""
    from vortexnav.evaluate.recordings import obstacle_tracks
    from vortexnav.io.reader import Recording

    rec = Recording.open(run_dir / "replay.mcap")
    truth = obstacle_tracks(run_dir / "replay.mcap")
    control = rec.control_frame().set_index("t_ns")
    sc = scenario.world.scanner
    born: dict[int, int] = {}
    tracks = {}
    for _, t, m in rec.messages(["/tracks"]):
        for i in m["ids"]:
            born.setdefault(int(i), t)
        tracks[t] = m
    out: dict[str, list[float]] = {"moving": [], "missed": [], "static": []}
    for o in scenario.obstacles:
        t_ns, xy, vel = truth[o.name]
        reach = sc.range_m + 0.5 * float(np.hypot(*o.size[:2]))
        for k, t in enumerate(t_ns):
            m = tracks.get(int(t))
            if m is None or (o.moving and not np.hypot(*vel[k]) > 0):
                continue
            err = _nearest(m, xy[k], vel[k], born, int(t))
            if not o.moving:
                out["static"] += [] if err is None else [err[1]]
                continue
            c = control.loc[int(t)]
            ahead = np.array([np.cos(c["theta"]), np.sin(c["theta"])])
            d = xy[k] - (np.array([c["x"], c["y"]]) + sc.mount_forward * ahead)
            if np.hypot(*d) <= reach and d @ ahead > -reach + sc.range_m:
                out["missed"].append(float(err is None))
            if err is not None:
                out["moving"].append(err[0])
    return out


def _nearest(m: dict, xy, vel, born: dict[int, int], t: int):
    """(velocity error, speed) [m/s] of the track of ``m`` nearest ``xy`` within MATCH_M and
    at least MIN_AGE_S old, or None."""
    if not len(m["ids"]):
        return None
    d = np.hypot(np.asarray(m["x"]) - xy[0], np.asarray(m["y"]) - xy[1])
    j = int(np.argmin(d))
    if d[j] > MATCH_M or (t - born[int(m["ids"][j])]) < MIN_AGE_S * 1e9:
        return None
    v = np.array([m["vx"][j], m["vy"][j]])
    return float(np.hypot(*(v - vel))), float(np.hypot(*v))


def observer_table(rows: pd.DataFrame, method: str = "tentacles-predict") -> pd.DataFrame:
    """Per kind (and all): the observer's velocity error, coverage and static-box speeds in
    the runs of ``method``."""
    per: dict[str, dict[str, list[float]]] = {}
    from vortexnav.world import load_scenario

    for r in rows[rows["method"] == method].itertuples():
        scn = load_scenario(Path(r.folder) / "scenarios" / f"{r.scenario}.toml")
        errs = observer_errors(Path(r.folder) / "runs" / r.run_id, scn)
        for key in (r.kind, "all"):
            acc = per.setdefault(key, {"moving": [], "missed": [], "static": []})
            for k, v in errs.items():
                acc[k].extend(v)
    out = []
    for kind in (*KINDS, "all"):
        e = per.get(kind)
        if e is None:
            continue
        mv, st = np.array(e["moving"]), np.array(e["static"])
        out.append(
            {
                "kind": kind,
                "track_steps": len(mv),
                "coverage": 1.0 - float(np.mean(e["missed"])) if e["missed"] else np.nan,
                "error_median": float(np.median(mv)) if len(mv) else np.nan,
                "error_p90": float(np.percentile(mv, 90)) if len(mv) else np.nan,
                "static_steps": len(st),
                "static_speed_median": float(np.median(st)) if len(st) else np.nan,
                "static_speed_p90": float(np.percentile(st, 90)) if len(st) else np.nan,
            }
        )
    return pd.DataFrame(out)


def kind_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Collision rate [95 % Wilson] per kind (rows) and method (columns), as text."""
    out = {}
    for method, g in rows.groupby("method", sort=False):
        col = {}
        for kind in KINDS:
            k = g[g["kind"] == kind]
            hit, n = int((k["collisions"] > 0).sum()), len(k)
            lo, hi = wilson(hit, n)
            col[kind] = f"{hit}/{n} = {hit / n:.2f} [{lo:.2f}, {hi:.2f}]" if n else ""
        out[method] = col
    table = pd.DataFrame(out)
    rank = {m: i for i, m in enumerate(ORDER)}
    cols = sorted(table.columns, key=lambda m: (rank.get(m.split("+")[0], 99), m))
    return table[cols]


def paired(rows: pd.DataFrame, a: str = "tentacles", b: str = "tentacles-predict") -> dict:
    """``b`` against ``a`` on the same draws (see the module docstring)."""
    main = rows[rows["method"].isin([a, b])]
    wide = main.pivot_table(
        index="scenario",
        columns="method",
        values=["collisions", "min_clearance_m", "duration_s", "max_omega_step", "jerk_rms"],
        aggfunc="first",
    )
    wide = wide[wide["collisions"][[a, b]].notna().all(axis=1)]  # the draws both ran
    hit_a, hit_b = wide["collisions"][a] > 0, wide["collisions"][b] > 0
    both_ok = ~hit_a & ~hit_b
    out = {"draws": len(wide), "only_a": int((hit_a & ~hit_b).sum()),
           "only_b": int((~hit_a & hit_b).sum()), "both": int((hit_a & hit_b).sum())}  # fmt: skip
    out["mcnemar_p"] = mcnemar_p(out["only_a"], out["only_b"])
    for col, better in (("min_clearance_m", 1), ("duration_s", -1), ("max_omega_step", -1),
                        ("jerk_rms", -1)):  # fmt: skip
        d = wide[col][b] - wide[col][a]
        if col == "duration_s":
            d = d[both_ok]
        out[col] = (float(d.median()), float((better * d > 0).mean()), len(d))
    return out


def mcnemar_p(a: int, b: int) -> float:
    """The exact two-sided McNemar p-value of ``a`` and ``b`` discordant pairs (the binomial
    test of a against n = a + b at 1/2)."""
    n, k = a + b, min(a, b)
    if n == 0:
        return 1.0
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n)


def _paired_md(p: dict, a: str = "tentacles", b: str = "tentacles-predict") -> str:
    lines = [
        f"Paired on {p['draws']} draws: only `{a}` collides on {p['only_a']}, only `{b}` on "
        f"{p['only_b']}, both on {p['both']} (exact McNemar p = {p['mcnemar_p']:.2g}).",
        "",
        f"| quantity | median of {b} − {a} | draws where {b} is better | draws |",
        "| --- | ---: | ---: | ---: |",
    ]
    names = {"min_clearance_m": "min clearance [m] (higher better)",
             "duration_s": "time [s] (both without collision; lower better)",
             "max_omega_step": "max omega step [rad/s] (lower better)",
             "jerk_rms": "jerk RMS [m/s³] (lower better)"}  # fmt: skip
    for key, label in names.items():
        med, share, n = p[key]
        lines.append(f"| {label} | {med:+.3f} | {share:.0%} | {n} |")
    return "\n".join(lines) + "\n"


def _md(frame: pd.DataFrame) -> str:
    """A frame as a Markdown table (floats to 3 decimals)."""

    def cell(v) -> str:
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(map(str, frame.columns)) + " |",
             "| " + " | ".join("---" for _ in frame.columns) + " |"]  # fmt: skip
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(False)]
    return "\n".join(lines)


def kinds_figure(rows: pd.DataFrame, path: Path) -> None:
    """Collision rate per kind and method with 95 % Wilson bars."""
    methods = list(kind_table(rows).columns)
    fig, ax = plt.subplots(figsize=(10, 3.8))
    width = 0.8 / max(1, len(methods))
    for j, method in enumerate(methods):
        g = rows[rows["method"] == method]
        p, lo, hi = [], [], []
        for kind in KINDS:
            k = g[g["kind"] == kind]
            hit, n = int((k["collisions"] > 0).sum()), len(k)
            ci = wilson(hit, n)
            p.append(hit / n if n else np.nan)
            lo.append(p[-1] - ci[0])
            hi.append(ci[1] - p[-1])
        x = np.arange(len(KINDS)) + (j - (len(methods) - 1) / 2) * width
        ax.bar(x, p, width, yerr=[lo, hi], capsize=3, label=method)
    ax.set_xticks(np.arange(len(KINDS)), KINDS)
    ax.set_ylabel("runs with a collision")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def failures_figure(rows: pd.DataFrame, path: Path, n: int = 6) -> None:
    """Top views of up to ``n`` collided runs of vortex, tentacles and tentacles-predict (the
    first of each kind and method, a kind at a time):
    the taught path, the robot's path (its collision steps in red), its body at the first
    collision and the obstacles with their tracks, filled where they were then."""
    from vortexnav.evaluate.recordings import obstacle_tracks
    from vortexnav.io.reader import Recording
    from vortexnav.plots.topview import draw_obstacles, draw_robot, draw_taught_path
    from vortexnav.world import load_scenario

    hit = rows[(rows["collisions"] > 0) & rows["method"].isin(ORDER[:3])]
    picks = hit.groupby(["kind", "method"], sort=False).head(1)  # a run per kind and method,
    turn = picks.groupby("kind", sort=False).cumcount()  # taken a kind at a time
    picks = picks.iloc[np.argsort(turn.to_numpy(), kind="stable")].head(n)
    if not len(picks):
        return
    ncol = min(3, len(picks))
    nrow = -(-len(picks) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.4 * ncol, 4.6 * nrow), squeeze=False)
    for ax in axes.flat[len(picks) :]:
        ax.set_axis_off()
    for ax, r in zip(axes.flat, picks.itertuples(), strict=False):
        run = Path(r.folder) / "runs" / r.run_id
        scn = load_scenario(Path(r.folder) / "scenarios" / f"{r.scenario}.toml")
        c = Recording.open(run / "replay.mcap").control_frame()
        k0 = int(np.flatnonzero(c["collision"].to_numpy(bool))[0])
        tracks = obstacle_tracks(run / "replay.mcap")
        obs = []
        for o in scn.obstacles:
            t, xy, _ = tracks[o.name]
            at = int(np.searchsorted(t, c["t_ns"].iloc[k0], side="right")) - 1
            entry = {"name": o.name, "center": o.center, "size": o.size, "yaw": o.yaw,
                     "color": o.color}  # fmt: skip
            if o.moving:
                entry.update(track=xy, at=max(at, 0))
            obs.append(entry)
        draw_taught_path(ax, scn.world.path.points)
        ax.plot(c["x"], c["y"], color="tab:blue", lw=1.2, label="robot")
        bad = c["collision"].to_numpy(bool)
        ax.plot(c["x"][bad], c["y"][bad], ".", color="red", ms=3, label="collision")
        draw_obstacles(ax, obs, legend_label=None)
        x0, y0 = c["x"].iloc[k0], c["y"].iloc[k0]
        robot = scn.world.robot
        pose = (x0, y0, c["theta"].iloc[k0])
        draw_robot(ax, pose, body_size=robot.body_size[:2], body_offset=robot.body_offset[:2],
                   label="robot at the first collision")  # fmt: skip
        ax.set_xlim(x0 - 6, x0 + 6)
        ax.set_ylim(y0 - 6, y0 + 6)
        ax.set_aspect("equal")
        ax.set_title(f"{r.scenario} ({r.kind})\n{r.method}", fontsize=9)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(rows: pd.DataFrame, out: Path) -> str:
    """Every table as Markdown (and the figures written into ``out``)."""
    table = method_table(rows)
    text = markdown(table, "moving-study")
    text += "\n## Collision rate per kind [95 % Wilson]\n\n"
    text += _md(kind_table(rows).reset_index(names="kind")) + "\n"
    methods = set(rows["method"])
    for a, b in PAIRS:
        if {a, b} <= methods:
            text += f"\n## {b} against {a}, paired\n\n" + _paired_md(paired(rows, a, b), a, b)
    per_method = rows.groupby("method")["scenario"].agg(set)
    common = set.intersection(*per_method)
    same = rows[rows["scenario"].isin(common)]
    if len(common) < rows["scenario"].nunique():
        text += f"\n## Every method on the {len(common)} draws all of them ran\n\n"
        text += "\n".join(markdown(method_table(same), "").splitlines()[2:]) + "\n"
    for method in sorted(m for m in methods if m.startswith("tentacles-predict")):
        text += f"\n## The observer against the truth ({method} runs)\n\n"
        text += _md(observer_table(rows, method)) + "\n"
        if len(common) < len(per_method[method]):
            text += f"\nOn the {len(common)} draws every method ran:\n\n"
            text += _md(observer_table(same, method)) + "\n"
    figure(rows, table, out / "methods.png")
    kinds_figure(rows, out / "kinds.png")
    failures_figure(rows, out / "failures.png")
    return text


def run_sweeps() -> list[Path]:
    """Run the study's sweeps (2 workers) into ``runs/`` (finished runs are reused)."""
    folders = []
    for name in SWEEPS:
        folder = ROOT / "runs" / name
        cmd = [sys.executable, "-c", "from vortexnav.cli.main import main; main()", "sweep",
               "--spec", str(ROOT / "sweeps" / f"{name}.toml"), "--out", str(folder),
               "--workers", "2"]  # fmt: skip
        subprocess.run(cmd, check=True)
        folders.append(folder)
    return folders


def main(argv: list[str]) -> None:
    out = None
    if len(argv) >= 2 and argv[0] == "--out":
        out, argv = Path(argv[1]), argv[2:]
    folders = run_sweeps() if argv == ["--run"] else [Path(a) for a in argv]
    if not folders:
        raise SystemExit(__doc__)
    out = out or ROOT / "reports" / "avoidance" / "moving-study"
    out.mkdir(parents=True, exist_ok=True)
    rows = study_rows(folders)
    text = report(rows, out)
    rows.drop(columns=["folder"]).to_csv(out / "results.csv", index=False)
    (out / "table.md").write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main(sys.argv[1:])
