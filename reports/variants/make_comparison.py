"""Write reports/variants/comparison-tables.md (+ plots per study) from the variant sweeps.

    vortexnav sweep --spec sweeps/variants-abcd.toml --out runs/variants-abcd
    vortexnav sweep --spec sweeps/variants-d-10.toml --out runs/variants-d-10
    python reports/variants/make_comparison.py runs/variants-abcd runs/variants-d-10

Each sweep's results.csv is copied to reports/variants/<name>/results.csv (the name is the
sweep folder's), with ``success.png`` (success per method, 95 % Wilson intervals) and
``failures.png`` (a top view: where each failed run lost its way, i.e. its pose when it reached
its last key image, and where it ended).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from vortexnav.variants_report import HOME_CM, markdown, methods_of, per_run, summarize

HERE = Path(__file__).resolve().parent


def plot_success(ax, table: pd.DataFrame, title: str) -> None:
    """Success rate per method with its 95 % Wilson interval."""
    y = range(len(table))
    rate = 100 * table["success_rate"]
    err = [rate - 100 * table["wilson_lo"], 100 * table["wilson_hi"] - rate]
    ax.errorbar(rate, list(y), xerr=err, fmt="o", capsize=4)
    ax.set_yticks(list(y), table["method"])
    ax.set_xlim(0, 105)
    ax.set_xlabel("success (completed, no collision) [%], 95 % Wilson interval")
    ax.set_title(title)
    ax.grid(axis="x", alpha=0.3)


def failure_locations(sweep: Path, results: pd.DataFrame) -> pd.DataFrame:
    """One row per unsuccessful run: method, run id, where it reached its last key image
    (x_lost, y_lost) and its final position (x_end, y_end) [m], read from its recording."""
    from vortexnav.io.reader import Recording

    df = results.copy()
    df["method"] = methods_of(df)
    ok = df["status"].eq("ok") & df["completed"].astype(str).str.lower().eq("true")
    ok &= pd.to_numeric(df["collisions"], errors="coerce").fillna(0).eq(0)
    ok &= pd.to_numeric(df["delta_cm"], errors="coerce") <= HOME_CM
    rows = []
    for r in df[~ok].itertuples():
        mcap = sweep / "runs" / r.run_id / "replay.mcap"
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


def layouts(sweep: Path, path_xy, half_width: float) -> pd.DataFrame:
    """Per random layout of a sweep (its scenarios/ folder): blocks, passable
    (:func:`vortexnav.variants_report.layout_check`)."""
    import math
    import tomllib

    from vortexnav.variants_report import layout_check

    rows = []
    for f in sorted((sweep / "scenarios").glob("*.toml")):
        obs = tomllib.loads(f.read_text())["obstacles"]
        boxes = [(o["center"], o["size"][:2], math.radians(o["yaw_deg"])) for o in obs]
        rows.append((f.stem, *layout_check(path_xy, boxes, half_width)))
    return pd.DataFrame(rows, columns=["scenario", "blocks", "passable"])


def table_md(df: pd.DataFrame) -> str:
    """A plain markdown table (floats to 0.1)."""

    def cell(v) -> str:
        return f"{v:.1f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(df.columns) + " |", "|" + " --- |" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def main(sweeps: list[str]) -> None:
    from vortexnav import resources
    from vortexnav.world import load_world

    world = load_world(resources.default_world())
    path_xy = world.path.points
    half_width = world.robot.body_size[1] / 2
    studies, per, checks = {}, {}, {}
    for d in map(Path, sweeps):
        name = d.name
        results = pd.read_csv(d / "results.csv")
        (HERE / name).mkdir(exist_ok=True)
        shutil.copyfile(d / "results.csv", HERE / name / "results.csv")
        table = summarize(results)
        studies[name] = table
        fig, ax = plt.subplots(figsize=(6, 0.6 * len(table) + 1.2))
        plot_success(ax, table, name)
        fig.tight_layout()
        fig.savefig(HERE / name / "success.png", dpi=110)
        plt.close(fig)
        if (d / "scenarios").is_dir():
            lay = layouts(d, path_xy, half_width)
            lay = lay[lay.scenario.isin(set(results.scenario))]
            checks[name] = (len(lay), int(lay.blocks.sum()), int(lay.passable.sum()))
        fails = failure_locations(d, results)
        fig, ax = plt.subplots(figsize=(7, 5))
        plot_failures(ax, path_xy, fails, list(table["method"]), name)
        fig.tight_layout()
        fig.savefig(HERE / name / "failures.png", dpi=110)
        plt.close(fig)
        per[name] = per_run(
            results,
            [
                "scenario",
                "feature_seed",
                "completed",
                "stop_reason",
                "key_images_reached",
                "collisions",
                "e_mean_px",
                "delta_cm",
                "path_dev_mean_m",
            ],
        )
    text = ["<!-- written by make_comparison.py -->", markdown(studies)]
    for name, (n, blocks, passable) in checks.items():
        text += [
            f"{name}: {n} layouts, {blocks} block the taught path (a box within the robot's "
            f"half width {half_width:g} m of it), {passable} passable (a free way at least "
            f"{2 * half_width + 0.2:g} m wide beside the boxes within 4 m of the path).",
            "",
        ]
    for name, df in per.items():
        text += [f"#### {name}: every run", "", table_md(df), ""]
    (HERE / "comparison-tables.md").write_text("\n".join(text) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
