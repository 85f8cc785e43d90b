"""Write reports/variants/comparison-tables.md (+ plots per study) from the variant sweeps.

    vortexnav sweep --spec sweeps/variants-abcd.toml --out runs/variants-abcd
    vortexnav sweep --spec sweeps/variants-d-10.toml --out runs/variants-d-10
    python -m experiments.variants.make_comparison runs/variants-abcd runs/variants-d-10

A study is one sweep folder, or ``NAME=DIR[,DIR...]``: the rows of several folders put together
(e.g. the paper's rows of D-1000 from a run of ``sweeps/paper-d-minimum-1000.toml`` beside the
variant's rows from ``sweeps/variants-d-1000.toml``)::

    python -m experiments.variants.make_comparison \
        variants-d-1000=runs/variants-d-1000-lateral,runs/paper-d-minimum-1000

Rows are matched by their layout (scenario name) and feature draw (feature seed); rows of one
layout and draw must agree on the run configuration (vision mode, image rate, time limit,
parameters, replay seed, avoidance, the obstacles of the scenario, the world the database was
taught in), else the script stops and names the difference. A run present in two folders
(same method, layout and draw) is taken once, and its metrics must agree.

Each study's rows are written to reports/variants/<name>/results.csv, with ``success.png``
(success per method, 95 % Wilson intervals), ``deltas.png`` (per method, the share of its runs
that completed within a Δ) and ``failures.png`` (a top view: where each failed run lost its
way, i.e. its pose when it reached its last key image, and where it ended).
``--out DIR`` (first) writes them to DIR instead (a trial).

The tables name each study's folders relative to the repository root (by their name when they
are outside it).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from experiments import ROOT
from vortexnav.evaluate.variants import HOME_CM, markdown, methods_of, per_run, summarize

HERE = ROOT / "reports" / "variants"


def plot_success(ax, table: pd.DataFrame, title: str) -> None:
    """Success rate per method with its 95 % Wilson interval."""
    y = range(len(table))
    rate = 100 * table["success_rate"]
    err = [rate - 100 * table["wilson_lo"], 100 * table["wilson_hi"] - rate]
    ax.errorbar(rate, list(y), xerr=err, fmt="o", capsize=4)
    labels = [f"{r.method}\n{r.success} / {r.runs}" for r in table.itertuples()]
    ax.set_yticks(list(y), labels)
    ax.set_xlim(0, 105)
    ax.set_xlabel("success (completed, no collision) [%], 95 % Wilson interval")
    ax.set_title(title)
    ax.grid(axis="x", alpha=0.3)


def plot_deltas(ax, rows: pd.DataFrame, title: str) -> None:
    """Per method, the share of its completed runs that end within a Delta (an empirical
    distribution, Delta on a log axis), with the 50 cm mark and the 2 m of a success."""
    done = rows[rows["completed"].astype(str).str.lower().eq("true")]
    for method, g in done.groupby("method", sort=False):
        d = np.sort(pd.to_numeric(g["delta_cm"], errors="coerce").dropna().to_numpy())
        if d.size:
            share = 100 * np.arange(1, d.size + 1) / (rows["method"] == method).sum()
            ax.step(np.maximum(d, 1.0), share, where="post", label=f"{method} ({d.size} completed)")
    for x, what in ((50, "50 cm"), (HOME_CM, "success: 2 m")):
        ax.axvline(x, color="grey", ls=":", lw=1)
        ax.text(x, 2, f" {what}", color="grey", fontsize=7, rotation=90, va="bottom")
    ax.set_xscale("log")
    ax.set_ylim(0, 102)
    ax.set_xlabel("Δ: final distance to the last key pose [cm] (log)")
    ax.set_ylabel("completed within Δ [% of runs]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def failure_locations(results: pd.DataFrame) -> pd.DataFrame:
    """One row per unsuccessful run: method, run id, where it reached its last key image
    (x_lost, y_lost) and its final position (x_end, y_end) [m], read from its recording."""
    from vortexnav.io.reader import Recording

    df = results.copy()
    df["method"] = methods_of(df)
    ok = summarize_success(df, HOME_CM)
    rows = []
    for r in df[~ok].itertuples():
        mcap = Path(r.sweep_dir) / "runs" / r.run_id / "replay.mcap"
        if not mcap.is_file():
            continue
        c = Recording.open(mcap).control_frame()
        sw = c[c["switched"].astype(bool)]
        lost = sw.iloc[-1] if len(sw) else c.iloc[0]
        end = c.iloc[-1]
        rows.append((r.method, r.run_id, lost.x, lost.y, end.x, end.y))
    return pd.DataFrame(rows, columns=["method", "run_id", "x_lost", "y_lost", "x_end", "y_end"])


def plot_failures(ax, path_xy, fails: pd.DataFrame, methods: list[str], title: str) -> None:
    """Top view: the taught path, and per method where its failed runs lost their way (filled)
    and ended (hollow)."""
    ax.plot(path_xy[:, 0], path_xy[:, 1], "k-", lw=1, label="taught path")
    markers = "osD^v<>"
    for i, m in enumerate(methods):
        f = fails[fails["method"] == m]
        color = f"C{i}"
        ax.scatter(f.x_lost, f.y_lost, marker=markers[i % 7], color=color, label=f"{m}: lost "
                   f"({len(f)})")  # fmt: skip
        ax.scatter(f.x_end, f.y_end, marker=markers[i % 7], facecolors="none", edgecolors=color)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title + " (filled: last key image reached; hollow: end)")
    ax.legend(fontsize=7, loc="best")


def layouts(results: pd.DataFrame, path_xy, half_width: float) -> pd.DataFrame:
    """Per layout of a study (the scenario text each run replayed: generated or written by a
    user): blocks, passable (:func:`vortexnav.world.layouts.layout_check`)."""
    import math
    import tomllib

    from vortexnav.world.layouts import layout_check

    rows = []
    for name, text in results.groupby("scenario")["scenario_text"].first().items():
        obs = tomllib.loads(text).get("obstacles", [])
        boxes = [(o["center"], o["size"][:2], math.radians(o.get("yaw_deg", 0.0))) for o in obs]
        rows.append((name, *layout_check(path_xy, boxes, half_width)))
    return pd.DataFrame(rows, columns=["scenario", "blocks", "passable"])


CONFIG = ("vision", "image_rate_hz", "max_time_s", "params", "seed", "avoidance")


def _obstacles(text: str) -> str:
    """The obstacles of a scenario text, canonical (its world path left out)."""
    import tomllib

    return json.dumps(tomllib.loads(text).get("obstacles", []), sort_keys=True)


def _scenario_world(task: dict) -> Path:
    """The world file a stored task's scenario names (relative to the scenario's file)."""
    import tomllib

    world = Path(tomllib.loads(task["scenario_text"]).get("world", ""))
    return world if world.is_absolute() else Path(task["scenario_file"]).parent / world


def _listed_runs(sweep: Path, stored: list[Path]) -> list[Path]:
    """The runs of ``stored`` (``runs/*/metrics.json``) to read: a folder swept again keeps
    the runs of its earlier sweeps (another revision, another spec), which its results.csv
    does not list; those older than the results.csv are left out (and said). A run newer than
    it means a sweep is running (it writes results.csv at its end): then every finished run
    is read."""
    csv = sweep / "results.csv"
    if not csv.is_file():
        return stored
    listed = set(pd.read_csv(csv, usecols=["run_id"])["run_id"].astype(str))
    others = [f for f in stored if f.parent.name not in listed]
    if not others:
        return stored
    if max(f.stat().st_mtime for f in others) > csv.stat().st_mtime:
        print(f"{sweep}: runs newer than its results.csv (a sweep running?): every finished "
              f"run read ({len(stored)})", file=sys.stderr)  # fmt: skip
        return stored
    print(f"{sweep}: {len(others)} finished runs of an earlier sweep (not in its results.csv) "
          f"left out", file=sys.stderr)  # fmt: skip
    return [f for f in stored if f.parent.name in listed]


def finished_runs(sweep: Path) -> tuple[pd.DataFrame, list[dict]]:
    """The rows of a sweep folder's finished runs (``runs/*/metrics.json``: a study still
    running, or stopped, gives the runs it finished; results.csv is only written at the end;
    a folder swept more than once: :func:`_listed_runs`) and their tasks, in run id order; the
    columns of the sweep's results.csv."""
    from vortexnav.sweep.run import result_columns

    rows, tasks = [], []
    for f in _listed_runs(sweep, sorted((sweep / "runs").glob("*/metrics.json"))):
        stored = json.loads(f.read_text())
        t = stored["task"]
        row = {k: t[k] for k in ("run_id", "feature_seed", "seed", "avoidance", "switch_rule")}
        row |= {"scenario": t["scenario_name"], "safety_stop": t.get("safety_stop", False)}
        row |= {"primary": t.get("primary", "paper"), "vision": t["vision"], **dict(t["params"])}
        rows.append({**row, **stored["metrics"], "status": "ok", "error": "", "cached": ""})
        tasks.append(t)
    if not rows:
        raise SystemExit(f"{sweep}: no finished run (runs/*/metrics.json)")
    return pd.DataFrame(rows, columns=result_columns(rows)), tasks


def load_study(dirs: list[Path]) -> tuple[pd.DataFrame, dict]:
    """The rows of ``dirs`` put together (see the module docstring), with ``sweep_dir``,
    ``scenario_text`` and ``config`` columns; and what was checked (rows per folder,
    duplicates)."""
    from vortexnav.database.store import load_database
    from vortexnav.evaluate.variants import methods_of

    frames, world_of, named = [], {}, []
    for d in dirs:
        df, tasks = finished_runs(d)
        named.append(_scenario_world(tasks[0]))
        texts, configs = [], []
        for task in tasks:
            db = task["db_dir"]
            local = d / "teach" / Path(db).parent.name / "db"  # the folder moved or copied
            db = str(local) if local.is_dir() else db
            if db not in world_of:
                world_of[db] = load_database(db).world_sha256
            conf = {k: task.get(k) for k in CONFIG}
            conf["obstacles"] = _obstacles(task["scenario_text"])
            conf["world_sha256"] = world_of[db]
            texts.append(task["scenario_text"])
            configs.append(json.dumps(conf, sort_keys=True))
        df["sweep_dir"] = str(d)
        df["scenario_text"] = texts
        df["config"] = configs
        frames.append(df)
    rows = pd.concat(frames, ignore_index=True)
    rows["method"] = methods_of(rows)
    rows["draw"] = rows["feature_seed"].fillna(-1).astype(int)
    for (scen, draw), g in rows.groupby(["scenario", "draw"]):
        if g["config"].nunique() > 1:
            a, b = (json.loads(c) for c in g["config"].unique()[:2])
            diff = sorted(k for k in a if a[k] != b.get(k))
            raise SystemExit(
                f"layout {scen}, feature draw {draw}: the folders' runs differ in {diff} "
                f"({', '.join(sorted(set(g.sweep_dir)))})"
            )
    key = ["method", "scenario", "draw"]
    dup = rows[rows.duplicated(key, keep=False)]
    for _, g in dup.groupby(key):
        same = g[["completed", "collisions", "key_images_reached", "steps"]].astype(str)
        if len(same.drop_duplicates()) > 1:
            raise SystemExit(f"run {tuple(g.iloc[0][key])}: two folders give different metrics")
    taught = [Path(db).parent / "world.toml" for db in world_of]  # a draw's world file
    taught += named  # else the world the scenarios name
    checked = {
        "rows": {shown_path(d): int((rows.sweep_dir == str(d)).sum()) for d in dirs},
        "duplicates": int(rows.duplicated(key).sum()),
        "world_file": next((str(w) for w in taught if w.is_file()), None),
    }
    return rows.drop_duplicates(key).reset_index(drop=True), checked


def by_kind(rows: pd.DataFrame) -> pd.DataFrame:
    """Success per method and layout kind (the scenario name's prefix: random, wall, ...)."""
    from vortexnav.evaluate.variants import summarize

    out = []
    kinds = rows["scenario"].str.rsplit("-", n=1).str[0]
    for kind, g in rows.groupby(kinds, sort=False):
        t = summarize(g.drop(columns=["method"]))
        for r in t.itertuples():
            out.append((kind, r.method, f"{r.success} / {r.runs}",
                        f"{100 * r.wilson_lo:.1f}–{100 * r.wilson_hi:.1f} %",
                        f"{100 * r.collision_rate:.1f} %", r.completed_far))  # fmt: skip
    cols = ["kind", "method", "success", "95 % Wilson", "collision rate", "completed far"]
    return pd.DataFrame(out, columns=cols)


def table_md(df: pd.DataFrame) -> str:
    """A plain markdown table (floats to 0.1)."""

    def cell(v) -> str:
        return f"{v:.1f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(df.columns) + " |", "|" + " --- |" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


PER_RUN = [
    "scenario",
    "feature_seed",
    "completed",
    "stop_reason",
    "key_images_reached",
    "collisions",
    "e_mean_px",
    "delta_cm",
    "path_dev_mean_m",
]
EVERY_RUN_UP_TO = 100  # larger studies list their unsuccessful runs only


def shown_path(folder: Path) -> str:
    """``folder`` relative to the repository root, or its name when it is outside the root."""
    try:
        return folder.resolve().relative_to(ROOT.resolve()).as_posix()
    except ValueError:
        return folder.name


def parse_study(arg: str) -> tuple[str, list[Path]]:
    """``DIR`` (named after the folder) or ``NAME=DIR[,DIR...]``."""
    if "=" in arg:
        name, dirs = arg.split("=", 1)
        return name, [Path(d) for d in dirs.split(",") if d]
    return Path(arg).name, [Path(arg)]


def main(args: list[str]) -> None:
    from vortexnav import resources
    from vortexnav.world import load_world

    global HERE
    if args[:1] == ["--out"]:  # elsewhere than reports/variants (a trial)
        HERE, args = Path(args[1]), args[2:]
        HERE.mkdir(parents=True, exist_ok=True)

    world = load_world(resources.default_world())
    path_xy = world.path.points
    half_width = world.robot.body_size[1] / 2
    studies, per, checks, sources, kinds = {}, {}, {}, {}, {}
    for arg in args:
        name, dirs = parse_study(arg)
        rows, checked = load_study(dirs)
        sources[name] = checked
        (HERE / name).mkdir(exist_ok=True)
        drop = ["config", "scenario_text", "draw", "method"]
        table_rows = rows.drop(columns=drop)
        table_rows["sweep_dir"] = [shown_path(Path(d)) for d in table_rows["sweep_dir"]]
        table_rows.to_csv(HERE / name / "results.csv", index=False)
        results = rows.drop(columns=["method"])
        table = summarize(results)
        studies[name] = table
        fig, ax = plt.subplots(figsize=(6, 0.6 * len(table) + 1.2))
        plot_success(ax, table, name)
        _save(fig, HERE / name / "success.png")
        fig, ax = plt.subplots(figsize=(6, 4))
        plot_deltas(ax, rows, name)
        _save(fig, HERE / name / "deltas.png")
        study_path = path_xy  # the study's own world (a drawn one has the taught path of its own)
        if checked["world_file"] is not None:
            study_path = load_world(checked["world_file"]).path.points
        if rows["scenario"].nunique() > 4:  # random layouts: check them, and count per kind
            lay = layouts(rows, study_path, half_width)
            checks[name] = (len(lay), int(lay.blocks.sum()), int(lay.passable.sum()))
            kinds[name] = by_kind(rows)
        fails = failure_locations(results)
        fig, ax = plt.subplots(figsize=(7, 5))
        plot_failures(ax, study_path, fails, list(table["method"]), name)
        _save(fig, HERE / name / "failures.png")
        shown = results
        if len(results) > EVERY_RUN_UP_TO:
            s = summarize_success(results, HOME_CM)
            shown = results[~s.to_numpy()]
        per[name] = per_run(shown, PER_RUN)
    text = ["<!-- written by experiments/variants/make_comparison.py -->", markdown(studies)]
    for name, checked in sources.items():
        folders = "; ".join(f"`{d}` {n} rows" for d, n in checked["rows"].items())
        dup = checked["duplicates"]
        text += [f"{name}: {folders}; {dup} runs found twice (equal metrics, counted once).", ""]
    for name, (n, blocks, passable) in checks.items():
        text += [
            f"{name}: {n} layouts, {blocks} block the taught path (a box within the robot's "
            f"half width {half_width:g} m of it), {passable} passable (a free way at least "
            f"{2 * half_width + 0.2:g} m wide beside the boxes within 4 m of the path).",
            "",
            f"#### {name}: by layout kind",
            "",
            table_md(kinds[name]),
            "",
        ]
    for name, df in per.items():
        what = "every run" if len(studies[name]) and len(df) == studies[name].runs.sum() else (
            "the unsuccessful runs")  # fmt: skip
        text += [f"#### {name}: {what}", "", table_md(df), ""]
    (HERE / "comparison-tables.md").write_text("\n".join(text) + "\n")
    write_headline(HERE / "comparison.md", studies)


HEAD, TAIL = "<!-- headline: make_comparison.py -->", "<!-- /headline -->"


def write_headline(md: Path, studies: dict[str, pd.DataFrame]) -> None:
    """Put the table of the studies of more than ``EVERY_RUN_UP_TO`` runs between the
    headline markers of ``md`` (comparison.md), when it has them."""
    if not md.is_file() or HEAD not in (text := md.read_text()) or TAIL not in text:
        return
    lines = [
        HEAD,
        "| study | method | success | 95 % Wilson | collision rate | completed far "
        "| ē median (px) | Δ median (cm) | path dev. median (m) |",
        "| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, t in studies.items():
        if t.runs.sum() <= EVERY_RUN_UP_TO:
            continue
        for r in t.itertuples():
            lines.append(
                f"| {name} | {r.method} | {r.success} / {r.runs} ({100 * r.success_rate:.1f} %) "
                f"| {100 * r.wilson_lo:.1f}–{100 * r.wilson_hi:.1f} % "
                f"| {100 * r.collision_rate:.1f} % | {r.completed_far} | {r.e_median_px:.1f} "
                f"| {r.delta_median_cm:.0f} | {r.path_dev_median_m:.2f} |"
            )
    head, rest = text.split(HEAD, 1)
    md.write_text(head + "\n".join(lines) + "\n" + TAIL + rest.split(TAIL, 1)[1])


def summarize_success(results: pd.DataFrame, home_cm: float) -> pd.Series:
    """Per row: a success (completed, no collision step, within ``home_cm`` of home)."""
    ok = results["status"].eq("ok") & results["completed"].astype(str).str.lower().eq("true")
    ok &= pd.to_numeric(results["collisions"], errors="coerce").fillna(0).eq(0)
    return ok & (pd.to_numeric(results["delta_cm"], errors="coerce") <= home_cm)


if __name__ == "__main__":
    main(sys.argv[1:])
