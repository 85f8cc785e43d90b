"""The image D study drawn by both renderers: the same draws, methods and noise, side by side.

The first draws of ``sweeps/image-d-100.toml`` (``--limit``: two runs a draw, the paper's method
and lateral+robust), once as the spec pins them (the tiny renderer) and once drawn by the numpy
renderer (``vortexnav sweep --renderer numpy``), then this script on the two sweep folders:

    vortexnav sweep --spec sweeps/image-d-100.toml --out runs/renderers-tiny --limit 60
    vortexnav sweep --spec sweeps/image-d-100.toml --out runs/renderers-numpy --limit 60 \\
        --renderer numpy
    python -m experiments.variants.renderers runs/renderers-tiny runs/renderers-numpy \\
        --out reports/renderers

Per method: successes (completed, no collision) with 95 % Wilson intervals, Δ of the
successful runs (median, 90th percentile), and per draw whether the two renderers agree (both
succeed, one only, neither); the sweeps' wall times. Writes ``report.md`` and ``metrics.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from vortexnav.evaluate.variants import wilson

METHODS = {("raw", "paper"): "the paper's method", ("robust", "lateral"): "lateral+robust"}


def _rows(folder: Path) -> pd.DataFrame:
    df = pd.read_csv(folder / "results.csv")
    df["ok"] = df["completed"].astype(bool) & (df["collisions"] == 0)
    return df


def compare(tiny: Path, numpy_: Path) -> dict:
    """The comparison of the two sweep folders (see the module docstring)."""
    a, b = _rows(tiny), _rows(numpy_)
    key = ["feature_seed", "switch_rule", "primary"]
    both = a.merge(b, on=key, suffixes=("_tiny", "_numpy"))
    if len(both) != len(a) or len(both) != len(b):
        raise SystemExit(f"{tiny} and {numpy_} hold other runs: {len(a)}, {len(b)}, {len(both)}")
    out = {"draws": int(both["feature_seed"].nunique()), "methods": []}
    for (rule, primary), g in both.groupby(["switch_rule", "primary"]):
        m = {"method": METHODS.get((rule, primary), f"{primary}+{rule}"), "runs": len(g)}
        for r in ("tiny", "numpy"):
            ok = g[f"ok_{r}"]
            lo, hi = wilson(int(ok.sum()), len(g))
            d = g.loc[ok, f"delta_cm_{r}"]
            m[r] = {
                "succeeded": int(ok.sum()),
                "interval": [lo, hi],
                "collided": int((g[f"collisions_{r}"] > 0).sum()),
                "delta_median_cm": float(d.median()) if len(d) else None,
                "delta_p90_cm": float(np.percentile(d, 90)) if len(d) else None,
            }
        t, n = g["ok_tiny"], g["ok_numpy"]
        m["agree"] = {
            "both": int((t & n).sum()),
            "tiny_only": int((t & ~n).sum()),
            "numpy_only": int((~t & n).sum()),
            "neither": int((~t & ~n).sum()),
        }
        out["methods"].append(m)
    for r, folder in (("tiny", tiny), ("numpy", numpy_)):
        out[f"wall_s_{r}"] = json.loads((folder / "timing.json").read_text())["elapsed_s"]
    return out


def report_markdown(res: dict) -> str:
    L = [
        "# The image D study drawn by both renderers",
        "",
        f"The first {res['draws']} draws of `sweeps/image-d-100.toml` (scenario D of the textured "
        "world, each draw taught at 10 Hz and built with ORB, the realistic noise set on every "
        "replay), drawn by the tiny renderer (as the spec pins it) and by the numpy renderer "
        "(`vortexnav sweep --renderer numpy`), the same draws, methods and seeds. Success: "
        "completed without a collision; the interval: 95 % Wilson; Δ over the successful runs.",
        "",
        "| method | renderer | succeeded | 95 % interval | collided | Δ median [cm] | Δ p90 [cm] |",
        "| --- | --- | ---: | --- | ---: | ---: | ---: |",
    ]
    for m in res["methods"]:
        for r in ("tiny", "numpy"):
            x = m[r]
            d50, d90 = x["delta_median_cm"], x["delta_p90_cm"]
            L.append(
                f"| {m['method']} | {r} | {x['succeeded']} of {m['runs']} | "
                f"{100 * x['interval'][0]:.0f}–{100 * x['interval'][1]:.0f} % | {x['collided']} | "
                f"{'–' if d50 is None else f'{d50:.1f}'} | {'–' if d90 is None else f'{d90:.1f}'} |"
            )
    L += ["", "Per draw, the two renderers' outcomes:", ""]
    L += [
        "| method | both succeed | tiny only | numpy only | neither |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for m in res["methods"]:
        a = m["agree"]
        counts = (a["both"], a["tiny_only"], a["numpy_only"], a["neither"])
        L.append(f"| {m['method']} | " + " | ".join(map(str, counts)) + " |")
    ratio = res["wall_s_numpy"] / res["wall_s_tiny"]
    L += [
        "",
        f"Wall time of the two sweeps on 2 workers: tiny {res['wall_s_tiny'] / 60:.1f} min, "
        f"numpy {res['wall_s_numpy'] / 60:.1f} min ({ratio:.2f}×; one reading each, on a "
        "shared machine).",
        "",
        "Regenerate: the three commands of `experiments/variants/renderers.py`'s docstring.",
        "",
    ]
    return "\n".join(L)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tiny", type=Path, help="the sweep folder drawn by the tiny renderer")
    ap.add_argument("numpy", type=Path, help="the same sweep drawn by the numpy renderer")
    ap.add_argument("--out", type=Path, default=Path("reports/renderers"))
    a = ap.parse_args()
    res = compare(a.tiny, a.numpy)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "metrics.json").write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")
    (a.out / "report.md").write_text(report_markdown(res))
    print(report_markdown(res))


if __name__ == "__main__":
    main()
