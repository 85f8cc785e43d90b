"""The avoidance methods side by side over finished sweep folders: a table and a figure.

    vortexnav sweep --spec sweeps/avoidance-abcd.toml --out runs/avoidance-abcd
    python -m experiments.avoidance.study runs/avoidance-abcd

A *method* is the avoidance (``vortex``, ``tentacles``, ``tentacles-predict``, ``none``) with
``+safety-stop`` when the safety stop was on. Per method, over the sweep's runs: the collision
rate (runs with a collision step) and the completion rate with their 95 % Wilson intervals, the
median and 10th percentile of the minimum clearance, the median run time, and two smoothness
figures read from each run's ``/control``: the largest step of the command omega between two
control steps [rad/s], and the RMS jerk of the lateral acceleration v omega [m/s^3] (its
difference quotient over the control period). With ``tentacles-predict`` runs, the observer's
``/tracks`` are counted (track-steps and median speed) for a comparison with the scenario's
obstacle velocities.

Writes ``reports/avoidance/<sweep name>/`` (``--out DIR`` first: DIR instead): ``results.csv``
(one row per run, the sweep's columns and the smoothness ones), ``table.md`` and
``methods.png`` (collision and completion rates with their intervals, and the clearances).
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from vortexnav.evaluate.variants import wilson

ROOT = Path(__file__).resolve().parents[2]
ORDER = ("vortex", "tentacles", "tentacles-predict", "tentacles-predict-static", "none")


def method_of(avoidance, safety_stop) -> str:
    """The method of one results.csv row: the avoidance's name, ``+safety-stop`` when on."""
    a = str(avoidance)
    name = {"True": "vortex", "False": "none", "true": "vortex", "false": "none"}.get(a, a)
    return name + ("+safety-stop" if str(safety_stop).lower() == "true" else "")


def smoothness(control: pd.DataFrame) -> dict[str, float]:
    """The largest |omega step| [rad/s] and the RMS jerk of v omega [m/s^3] of a run's
    ``/control`` frame (columns ``t``, ``v``, ``omega``)."""
    t = control["t"].to_numpy(float)
    omega = control["omega"].to_numpy(float)
    lateral = control["v"].to_numpy(float) * omega
    if len(t) < 2:
        return {"max_omega_step": 0.0, "jerk_rms": 0.0}
    jerk = np.diff(lateral) / np.diff(t)
    return {
        "max_omega_step": float(np.abs(np.diff(omega)).max()),
        "jerk_rms": float(np.sqrt(np.mean(jerk**2))),
    }


def track_summary(rec) -> dict[str, float]:
    """Track-steps and the median speed [m/s] of a recording's ``/tracks`` (none: 0, nan)."""
    speeds = []
    if not rec.message_count("/tracks"):
        return {"track_steps": 0, "track_speed_median": float("nan")}
    for _, _, m in rec.messages(["/tracks"]):
        speeds.extend(np.hypot(m["vx"], m["vy"]))
    return {"track_steps": len(speeds), "track_speed_median": float(np.median(speeds))
            if speeds else float("nan")}  # fmt: skip


def run_rows(folder: Path) -> pd.DataFrame:
    """The sweep's results.csv with the method and, per run, the smoothness and track columns
    read from its recording."""
    from vortexnav.io.reader import Recording

    rows = pd.read_csv(folder / "results.csv")
    extra = []
    for run_id in rows["run_id"]:
        rec = Recording.open(folder / "runs" / run_id / "replay.mcap")
        extra.append({**smoothness(rec.control_frame()), **track_summary(rec)})
    rows = pd.concat([rows, pd.DataFrame(extra, index=rows.index)], axis=1)
    safety = rows.get("safety_stop", pd.Series(False, index=rows.index))
    methods = [method_of(a, s) for a, s in zip(rows["avoidance"], safety, strict=True)]
    rows.insert(1, "method", methods)
    return rows


def method_table(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per method: runs, rates with their Wilson intervals, clearance, time, smoothness."""
    out = []
    for method, g in rows.groupby("method", sort=False):
        n = len(g)
        hit = int((g["collisions"] > 0).sum())
        done = int(g["completed"].astype(str).str.lower().eq("true").sum())
        out.append(
            {
                "method": method,
                "runs": n,
                "collision_rate": hit / n,
                "collision_ci": wilson(hit, n),
                "completion_rate": done / n,
                "completion_ci": wilson(done, n),
                "clearance_median_m": g["min_clearance_m"].median(),
                "clearance_p10_m": g["min_clearance_m"].quantile(0.1),
                "time_median_s": g["duration_s"].median(),
                "omega_step_median": g["max_omega_step"].median(),
                "jerk_rms_median": g["jerk_rms"].median(),
            }
        )
    table = pd.DataFrame(out)
    rank = {m: i for i, m in enumerate(ORDER)}
    key = table["method"].map(lambda m: (rank.get(m.split("+")[0], 99), m))
    return table.iloc[np.argsort(key.to_numpy())].reset_index(drop=True)


def markdown(table: pd.DataFrame, name: str) -> str:
    """The table as Markdown."""
    head = (
        "| method | runs | collision rate [95 % CI] | completed [95 % CI] | min clearance: "
        "median, p10 [m] | time [s] | max omega step [rad/s] | jerk RMS [m/s³] |\n"
        "| --- | ---: | --- | --- | --- | ---: | ---: | ---: |\n"
    )
    lines = []
    for r in table.itertuples():
        lines.append(
            f"| {r.method} | {r.runs} | {r.collision_rate:.2f} [{r.collision_ci[0]:.2f}, "
            f"{r.collision_ci[1]:.2f}] | {r.completion_rate:.2f} [{r.completion_ci[0]:.2f}, "
            f"{r.completion_ci[1]:.2f}] | {r.clearance_median_m:.2f}, {r.clearance_p10_m:.2f} | "
            f"{r.time_median_s:.1f} | {r.omega_step_median:.2f} | {r.jerk_rms_median:.2f} |"
        )
    return f"# Avoidance methods: {name}\n\n" + head + "\n".join(lines) + "\n"


def figure(rows: pd.DataFrame, table: pd.DataFrame, path: Path) -> None:
    """Collision and completion rates (95 % Wilson bars) and the clearances, per method."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.4))
    x = np.arange(len(table))
    labels = [m.replace("+", "\n+").replace("-static", "\n-static") for m in table["method"]]
    for off, rate, ci, label in (
        (-0.15, "collision_rate", "collision_ci", "collision"),
        (0.15, "completion_rate", "completion_ci", "completed"),
    ):
        p = table[rate].to_numpy()
        lo = p - np.array([c[0] for c in table[ci]])
        hi = np.array([c[1] for c in table[ci]]) - p
        ax1.errorbar(x + off, p, yerr=[lo, hi], fmt="o", capsize=4, label=label)
    ax1.set_xticks(x, labels, rotation=35, ha="right", fontsize=8)
    ax1.set_ylim(-0.05, 1.05)
    ax1.set_ylabel("rate of runs")
    ax1.legend()
    data = [rows.loc[rows["method"] == m, "min_clearance_m"].dropna() for m in table["method"]]
    ax2.boxplot(data)
    ax2.set_xticks(np.arange(1, len(data) + 1), labels, rotation=35, ha="right", fontsize=8)
    ax2.axhline(0.0, color="k", lw=0.8)
    ax2.set_ylabel("minimum clearance [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> None:
    out = None
    if len(argv) >= 2 and argv[0] == "--out":
        out, argv = Path(argv[1]), argv[2:]
    if not argv:
        raise SystemExit(__doc__)
    folders = [Path(a) for a in argv]
    rows = pd.concat([run_rows(f) for f in folders], ignore_index=True)
    name = "+".join(f.name for f in folders)
    out = out or ROOT / "reports" / "avoidance" / name
    out.mkdir(parents=True, exist_ok=True)
    table = method_table(rows)
    rows.to_csv(out / "results.csv", index=False)
    (out / "table.md").write_text(markdown(table, name), encoding="utf-8")
    figure(rows, table, out / "methods.png")
    print(markdown(table, name))


if __name__ == "__main__":
    main(sys.argv[1:])
