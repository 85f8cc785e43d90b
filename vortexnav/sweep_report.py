"""Sweep outputs: results table (CSV, Parquet when pyarrow is present), summary and plots."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pandas as pd

log = logging.getLogger(__name__)


def summarize(df: pd.DataFrame) -> dict:
    """Success rate, collision rate and the distributions of e_mean_px and delta_cm.

    A run succeeds when it completed (last key image reached) without any collision."""
    n = len(df)
    ok = df[df["status"] == "ok"] if n else df
    failed = n - len(ok)
    completed = ok["completed"].astype(bool) if len(ok) else pd.Series(dtype=bool)
    collided = ok["collisions"].astype(float) > 0 if len(ok) else pd.Series(dtype=bool)
    success = completed & ~collided

    def stats(col: str) -> dict:
        v = pd.to_numeric(ok[col], errors="coerce").dropna() if len(ok) else pd.Series([])
        if v.empty:
            return {"median": None, "p10": None, "p90": None, "mean": None}
        return {
            "median": float(v.median()),
            "p10": float(v.quantile(0.1)),
            "p90": float(v.quantile(0.9)),
            "mean": float(v.mean()),
        }

    return {
        "runs": n,
        "failed_runs": int(failed),
        "completed": int(completed.sum()),
        "collided": int(collided.sum()),
        "succeeded": int(success.sum()),
        "success_rate": float(success.mean()) if len(ok) else math.nan,
        "collision_rate": float(collided.mean()) if len(ok) else math.nan,
        "e_mean_px": stats("e_mean_px"),
        "delta_cm": stats("delta_cm"),
    }


def plot_distribution(ax, values: np.ndarray, *, label: str, unit: str, color: str = "tab:blue"):
    """Histogram of one metric over the runs of a sweep; returns the ax."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size:
        ax.hist(v, bins=min(30, max(5, v.size // 5)), color=color, alpha=0.8)
        ax.axvline(float(np.median(v)), color="black", ls="--", label=f"median {np.median(v):.1f}")
        ax.legend()
    ax.set_xlabel(f"{label} [{unit}]")
    ax.set_ylabel("runs")
    return ax


def write_sweep_outputs(result, spec) -> Path:
    """results.csv (+ results.parquet), summary.md, distributions.png under result.out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(result.out)
    df = result.to_pandas()
    df.drop(columns=["cached"], errors="ignore").to_csv(out / "results.csv", index=False)
    try:
        import pyarrow  # noqa: F401

        df.drop(columns=["cached"], errors="ignore").to_parquet(out / "results.parquet")
    except ImportError:
        log.info("pyarrow not installed: results.parquet not written")
    s = summarize(df)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    ok = df[df["status"] == "ok"] if len(df) else df
    plot_distribution(axes[0], ok.get("e_mean_px", []), label="ē (mean image error)", unit="px")
    plot_distribution(
        axes[1], ok.get("delta_cm", []), label="Δ (final distance)", unit="cm", color="tab:orange"
    )
    fig.suptitle(f"sweep {spec.name}: {s['runs']} runs")
    fig.tight_layout()
    fig.savefig(out / "distributions.png", dpi=110)
    plt.close(fig)

    def fmt(d: dict) -> str:
        if d["median"] is None:
            return "—"
        return f"median {d['median']:.1f} (p10 {d['p10']:.1f}, p90 {d['p90']:.1f})"

    lines = [
        f"# Sweep `{spec.name}`",
        "",
        f"Spec: `{spec.file.name}`; {s['runs']} runs ({s['failed_runs']} failed to run).",
        "",
        "| quantity | value |",
        "| --- | --- |",
        f"| success (last key image reached, no collision) | {s['succeeded']} / {s['runs']}"
        f" ({100 * s['success_rate']:.0f} %) |"
        if s["runs"]
        else "| success | — |",
        f"| completed | {s['completed']} |",
        f"| runs with a collision | {s['collided']} |",
        f"| ē [px] | {fmt(s['e_mean_px'])} |",
        f"| Δ [cm] | {fmt(s['delta_cm'])} |",
        "",
        "![distributions](distributions.png)",
        "",
    ]
    failed = df[df["status"] != "ok"] if len(df) else df
    if len(failed):
        lines += ["## Failed runs", ""]
        lines += [f"- `{r.run_id}`: {r.error}" for r in failed.itertuples()]
        lines.append("")
    (out / "summary.md").write_text("\n".join(lines))
    return out / "summary.md"
