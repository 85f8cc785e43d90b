"""Write reports/variants/comparison.md (+ one plot per study) from the variant sweeps' results.

    vortexnav sweep --spec sweeps/variants-abcd.toml --out runs/variants-abcd
    vortexnav sweep --spec sweeps/variants-d-10.toml --out runs/variants-d-10
    python reports/variants/make_comparison.py runs/variants-abcd runs/variants-d-10

Each sweep's results.csv is copied to reports/variants/<sweep name>/results.csv.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from vortexnav.variants_report import markdown, per_run, summarize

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


def table_md(df: pd.DataFrame) -> str:
    """A plain markdown table (floats to 0.1)."""

    def cell(v) -> str:
        return f"{v:.1f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(df.columns) + " |", "|" + " --- |" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def main(sweeps: list[str]) -> None:
    studies, per = {}, {}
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
    for name, df in per.items():
        text += [f"#### {name}: every run", "", table_md(df), ""]
    (HERE / "comparison-tables.md").write_text("\n".join(text) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
