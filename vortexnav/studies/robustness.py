"""Robustness curves: success rate and ē of the paper's method against each noise level.

The sweep file (``datasets/studies/robustness.toml``) lists curves; each varies one field of
:class:`vortexnav.nav.noise.NoiseSpec` over its levels and replays its scenarios x seeds at each
level, with either front-end:

- ``ideal``: the paper's ideal matching on the paper world, ``vision = "analytic"`` (projected
  features, cheap: for the ideal-matching and scan models);
- ``orb``: ORB image features on the textured world, rendered (the image models need pixels);
- ``orb-photometric``: the same with the opt-in photometric normalisation before refinement;
- ``orb-robust``: the image-only variant, the same ORB database replayed with the opt-in
  ``robust`` switching rule (:class:`vortexnav.nav.switching.RobustRule`).

With an image database ``outlier_fraction`` corrupts the image front-end's checked pairs, not
the ideal features (:mod:`vortexnav.nav.noise`). An optional ``[report]`` table of the sweep
file gives the report's ``title`` and ``notes`` (Markdown, after the table).

A run succeeds when it reaches the last key image with no collision step. Each run's metrics go
to ``<work>/runs/<name>.json`` (a rerun skips the runs already there, so the study can be run in
parts, e.g. ``--front-ends ideal`` first); the whole is written to ``<out>``: ``results.csv``
(one row per run), ``metrics.json``, ``report.md`` and ``robustness.png``.

    python -m vortexnav.studies.robustness --spec datasets/studies/robustness.toml \
        --out reports/robustness --work runs/robustness [--front-ends ideal,orb]
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import math
import os
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

from vortexnav import resources
from vortexnav.errors import ConfigError
from vortexnav.nav.noise import NoiseSpec

log = logging.getLogger(__name__)

FRONT_ENDS = {
    # front-end: (world, scenario folder, vision mode)
    "ideal": ("datasets/worlds/paper.toml", "datasets/scenarios", "analytic"),
    "orb": ("datasets/worlds/textured.toml", "datasets/scenarios/textured", "rendered"),
    "orb-photometric": ("datasets/worlds/textured.toml", "datasets/scenarios/textured", "rendered"),
    "orb-robust": ("datasets/worlds/textured.toml", "datasets/scenarios/textured", "rendered"),
    "orb-lateral-robust": (
        "datasets/worlds/textured.toml",
        "datasets/scenarios/textured",
        "rendered",
    ),
}
VISION = {"orb-photometric": {"matcher": {"refine_photometric": True}}}
"""build-db vision settings of a front-end beyond its detector kind (the opt-in variants)."""
REPLAY = {
    "orb-robust": {"switch_rule": "robust"},
    "orb-lateral-robust": {"switch_rule": "robust", "primary": "lateral"},
}
"""Replay options of a front-end beyond its vision mode (:class:`ReplayOptions` fields)."""


def primary_revision(front_end: str) -> int:
    """The revision of the primary task a front-end's runs replay with (1: the paper's): a
    stored run of another revision is not reused."""
    from vortexnav.nav.primary import PRIMARY_TASKS

    name = REPLAY.get(front_end, {}).get("primary", "paper")
    return int(getattr(PRIMARY_TASKS[name], "revision", 1))


def _done(file: Path, front_end: str, renderer: str | None = None) -> bool:
    """Whether ``file`` holds a run of ``front_end`` replayed with its primary task's revision
    (runs stored without one: revision 1), drawn by ``renderer`` (None: the world's)."""
    if not file.is_file():
        return False
    stored = json.loads(file.read_text())
    if stored.get("renderer") != renderer:
        return False
    return int(stored.get("primary_revision", 1)) == primary_revision(front_end)


DESCRIPTIONS = {
    "ideal": "the paper's ideal matching, paper world, analytic vision",
    "orb": "the paper's method on ORB image features, textured world, rendered",
    "orb-photometric": "`orb` with the opt-in photometric normalisation before refinement",
    "orb-robust": "the same ORB database, switching rule `robust`",
    "orb-lateral-robust": "the image-only variant: the same ORB database, the lateral primary "
    "task with the switching rule `robust`",
}
TITLE = "Robustness of the paper's method to sensor and matching noise"
SUCCESS_THRESHOLD = 0.9


@dataclass(frozen=True)
class Curve:
    noise: str
    label: str
    front_end: str
    levels: tuple[float, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]


@dataclass(frozen=True)
class Run:
    front_end: str
    noise: str
    level: float
    scenario: str
    seed: int

    @property
    def name(self) -> str:
        spec = self.spec
        tag = "clean" if not spec.active else f"{self.noise}={self.level:g}"
        return f"{self.front_end}-{tag}-{self.scenario}-s{self.seed}"

    @property
    def spec(self) -> NoiseSpec:
        return NoiseSpec(**{self.noise: float(self.level)})


def load_curves(path: str | Path) -> list[Curve]:
    """The curves of a robustness sweep file (see ``datasets/studies/robustness.toml``)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{p}: cannot read the sweep file ({err})") from None
    curves = []
    for i, c in enumerate(data.get("curve", [])):
        where = f"{p}: curve {i + 1}"
        unknown = set(c) - {"noise", "label", "front_end", "levels", "scenarios", "seeds"}
        if unknown:
            raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]!r}")
        if c.get("front_end") not in FRONT_ENDS:
            raise ConfigError(f"{where}: front_end must be one of {', '.join(FRONT_ENDS)}")
        levels = tuple(float(v) for v in c.get("levels", ()))
        for v in levels:
            NoiseSpec.from_dict({c.get("noise", "?"): v}, where)  # validates name and level
        curves.append(
            Curve(
                c["noise"],
                str(c.get("label", c["noise"])),
                c["front_end"],
                levels,
                tuple(str(s) for s in c.get("scenarios", ("A", "B", "C", "D"))),
                tuple(int(s) for s in c.get("seeds", (0,))),
            )
        )
    if not curves:
        raise ConfigError(f"{p}: no [[curve]]")
    return curves


def load_renderer(path: str | Path) -> str | None:
    """The sweep file's top-level ``renderer``: what draws the frames of its teaches and
    replays in place of the worlds' ``[camera] renderer`` (None when absent)."""
    from vortexnav.nav.choices import RENDERERS

    p = Path(path)
    try:
        value = tomllib.loads(p.read_text(encoding="utf-8")).get("renderer")
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{p}: cannot read the sweep file ({err})") from None
    if value is not None and value not in RENDERERS:
        raise ConfigError(f"{p}: renderer must be one of {', '.join(RENDERERS)}, got {value!r}")
    return value


def load_report(path: str | Path) -> dict[str, str]:
    """The ``[report]`` table of a sweep file: ``title`` and ``notes`` (both optional)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8")).get("report", {})
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{p}: cannot read the sweep file ({err})") from None
    unknown = set(data) - {"title", "notes"}
    if unknown:
        raise ConfigError(f"{p}: [report]: unknown key {sorted(unknown)[0]!r}")
    return {"title": str(data.get("title", TITLE)), "notes": str(data.get("notes", ""))}


def runs_of(curves: list[Curve]) -> list[Run]:
    """Every distinct run; the no-noise runs of one front-end are shared by its curves."""
    seen: dict[str, Run] = {}
    for c in curves:
        for level in c.levels:
            for s in c.scenarios:
                for seed in c.seeds:
                    r = Run(c.front_end, c.noise, level, s, seed)
                    if not r.spec.active:
                        r = Run(c.front_end, "image_sigma", 0.0, s, seed)  # one clean run
                    seen.setdefault(r.name, r)
    return list(seen.values())


def _replay_task(
    run: Run, db: str, out: str, max_time_s: float | None, renderer: str | None = None
) -> dict:
    from vortexnav.pipeline.replay import ReplayOptions, replay

    _, folder, vision = FRONT_ENDS[run.front_end]
    scenario = resources.shipped(f"{folder}/{run.scenario}.toml")
    opts = ReplayOptions(
        seed=run.seed,
        vision=vision,
        image_rate_hz=0.0 if vision == "analytic" else None,
        noise=run.spec if run.spec.active else None,
        max_time_s=max_time_s,
        renderer=renderer,
        **REPLAY.get(run.front_end, {}),
    )
    c0, w0 = time.process_time(), time.perf_counter()
    r = replay(db, scenario, out, options=opts, force=True, progress=False)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    Path(out).unlink(missing_ok=True)  # the recording is not needed: keep the work folder small
    return {
        "front_end": run.front_end,
        "noise": run.noise if run.spec.active else "none",
        "level": run.level,
        "scenario": run.scenario,
        "seed": run.seed,
        "completed": r.completed,
        "stop_reason": r.stop_reason,
        "collisions": r.collisions,
        "success": bool(r.completed and r.collisions == 0),
        "e_mean_px": r.e_mean_px if math.isfinite(r.e_mean_px) else None,
        "delta_cm": r.delta_cm,
        "key_images_reached": r.key_images_reached,
        "steps": r.steps,
        "cpu_s": cpu,
        "wall_s": wall,
        "primary_revision": primary_revision(run.front_end),
        **({"renderer": renderer} if renderer is not None else {}),
    }


def _databases(
    work: Path, front_ends: set[str], reuse_db: dict[str, str], renderer: str | None = None
) -> dict[str, str]:
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.teach import teach

    dbs = {}
    for fe in sorted(front_ends):
        if fe in reuse_db:
            dbs[fe] = reuse_db[fe]
            continue
        world = resources.shipped(FRONT_ENDS[fe][0])
        drawn = "" if renderer is None else f"-{renderer}"  # a teach of its own per renderer
        teach_file = work / f"teach-{Path(FRONT_ENDS[fe][0]).stem}{drawn}.mcap"
        if not teach_file.is_file():
            teach(world, teach_file, force=True, progress=False, renderer=renderer)
        kind = fe.split("-")[0]
        db = work / f"db-{fe if fe in VISION else kind}{drawn}"  # front-ends of one share it
        if not (db / "database.json").is_file():
            build_database(
                teach_file, db, force=True, features=kind, vision=VISION.get(fe), progress=False
            )
        dbs[fe] = str(db)
    return dbs


def run_study(
    spec: str | Path,
    out: str | Path,
    work: str | Path,
    *,
    front_ends: tuple[str, ...] = tuple(FRONT_ENDS),
    workers: int = 1,
    reuse_db: dict[str, str] | None = None,
    max_time_s: float | None = None,
) -> dict:
    """Run the sweep's missing runs of ``front_ends`` and write the report of every run done."""
    from vortexnav.pool import SpawnPool

    curves, renderer = load_curves(spec), load_renderer(spec)
    out, work = Path(out), Path(work)
    (work / "runs").mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    todo = [
        r
        for r in runs_of(curves)
        if r.front_end in front_ends
        and not _done(work / "runs" / f"{r.name}.json", r.front_end, renderer)
    ]
    load_start = os.getloadavg()[0]
    if todo:
        dbs = _databases(work, {r.front_end for r in todo}, reuse_db or {}, renderer)
        with SpawnPool(workers) as ex:
            futs = {
                ex.submit(
                    _replay_task,
                    r,
                    dbs[r.front_end],
                    str(work / f"{r.name}.mcap"),
                    max_time_s,
                    renderer,
                ): r
                for r in todo
            }
            for f in cf.as_completed(futs):
                r = futs[f]
                res = f.result()
                (work / "runs" / f"{r.name}.json").write_text(json.dumps(res, sort_keys=True))
                log.info("%s: %s", r.name, res["stop_reason"])
    rows = []
    for r in runs_of(curves):
        file = work / "runs" / f"{r.name}.json"
        if _done(file, r.front_end, renderer):
            rows.append(json.loads(file.read_text()))
    result = summarise(curves, rows) | load_report(spec) | {"spec": Path(spec).name}
    if renderer is not None:
        result["renderer"] = renderer
    if todo:  # the load while this call ran its runs (none: a report of cached runs)
        result["load_average"] = [load_start, os.getloadavg()[0]]
    write_outputs(out, result, rows)
    return result


def summarise(curves: list[Curve], rows: list[dict]) -> dict:
    """Per curve and level: runs, successes, success rate, ē over the runs (mean of their ē),
    and the first level whose success rate is below 90 %."""
    out = []
    for c in curves:
        points = []
        for level in c.levels:
            want = ("none", None) if not NoiseSpec(**{c.noise: level}).active else (c.noise, level)
            sel = [
                r
                for r in rows
                if r["front_end"] == c.front_end
                and r["scenario"] in c.scenarios
                and r["seed"] in c.seeds
                and (r["noise"], r["level"] if want[1] is not None else None) == want
            ]
            es = [r["e_mean_px"] for r in sel if r["e_mean_px"] is not None]
            points.append(
                {
                    "level": level,
                    "runs": len(sel),
                    "expected_runs": len(c.scenarios) * len(c.seeds),
                    "successes": sum(r["success"] for r in sel),
                    "success_rate": sum(r["success"] for r in sel) / len(sel) if sel else None,
                    "e_mean_px": sum(es) / len(es) if es else None,
                    "failed": sorted(
                        f"{r['scenario']}/s{r['seed']} ({r['stop_reason']}, "
                        f"{r.get('key_images_reached', '?')} key images"
                        + (f", {r['collisions']} collision steps)" if r["collisions"] else ")")
                        for r in sel
                        if not r["success"]
                    ),
                }
            )
        below = next(
            (
                p["level"]
                for p in points
                if p["success_rate"] is not None and p["success_rate"] < SUCCESS_THRESHOLD
            ),
            None,
        )
        out.append(
            {
                "noise": c.noise,
                "label": c.label,
                "front_end": c.front_end,
                "scenarios": list(c.scenarios),
                "seeds": list(c.seeds),
                "points": points,
                "first_level_below_90": below,
            }
        )
    cpu = {
        fe: {
            "runs": sum(r["front_end"] == fe for r in rows),
            "cpu_s": sum(r.get("cpu_s", 0.0) for r in rows if r["front_end"] == fe),
        }
        for fe in sorted({r["front_end"] for r in rows})
    }
    return {"curves": out, "runs": len(rows), "cpu": cpu}


def plot_curve(ax_rate, ax_e, curve: dict, color: str = "C0") -> None:
    """Success rate (``ax_rate``) and ē (``ax_e``) against the noise level of one curve, in
    ``color``, labelled with its front-end."""
    pts = [p for p in curve["points"] if p["runs"]]
    x = [p["level"] for p in pts]
    fe = curve["front_end"]
    ax_rate.plot(x, [100 * p["success_rate"] for p in pts], "o-", color=color, label=fe)
    ax_e.plot(x, [p["e_mean_px"] if p["e_mean_px"] is not None else math.nan for p in pts],
              "s-", color=color, label=fe)  # fmt: skip


def _panels(curves: list[dict]) -> list[list[dict]]:
    """The curves grouped by noise, in their order: one panel each, front-ends overlaid."""
    groups: dict[str, list[dict]] = {}
    for c in curves:
        groups.setdefault(c["noise"], []).append(c)
    return list(groups.values())


def _plot(path: Path, curves: list[dict]) -> None:
    """``robustness.png``: per noise, success rate (top) and ē (bottom) against the level,
    the curves of each front-end overlaid (one colour a front-end), the 90 % line dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = _panels(curves)
    colors = {fe: f"C{i}" for i, fe in enumerate(dict.fromkeys(c["front_end"] for c in curves))}
    fig, axes = plt.subplots(2, len(panels), figsize=(2.9 * len(panels), 4.8), squeeze=False)
    for j, group in enumerate(panels):
        for c in group:
            plot_curve(axes[0, j], axes[1, j], c, colors[c["front_end"]])
        axes[0, j].axhline(100 * SUCCESS_THRESHOLD, color="0.6", ls="--", lw=0.8)
        axes[0, j].set_ylim(-5, 105)
        axes[0, j].set_title(group[0]["noise"], fontsize=9)
        axes[1, j].set_xlabel(" / ".join(dict.fromkeys(c["label"] for c in group)), fontsize=8)
        if len(group) > 1:
            axes[0, j].legend(fontsize=7)
    axes[0, 0].set_ylabel("success rate [%]")
    axes[1, 0].set_ylabel("ē [px]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(out: Path, result: dict, rows: list[dict]) -> None:
    from vortexnav.io.atomic import atomic_write_text

    cols = [
        "front_end", "noise", "level", "scenario", "seed", "success", "completed",
        "stop_reason", "collisions", "e_mean_px", "delta_cm", "key_images_reached", "steps",
        "cpu_s",
    ]  # fmt: skip
    lines = [",".join(cols)]
    for r in sorted(rows, key=lambda r: tuple(str(r[c]) for c in cols[:5])):
        lines.append(",".join("" if r[c] is None else str(r[c]) for c in cols))
    atomic_write_text(out / "results.csv", "\n".join(lines) + "\n")
    atomic_write_text(out / "metrics.json", json.dumps(result, indent=1, sort_keys=True) + "\n")
    _plot(out / "robustness.png", result["curves"])
    atomic_write_text(out / "report.md", report_markdown(result))


def _f(x, spec: str) -> str:
    return "–" if x is None else format(x, spec)


def _side_by_side(curves: list[dict]) -> list[str]:
    """A table of the first level below 90 % of each front-end, per noise run by several."""
    panels = [g for g in _panels(curves) if len(g) > 1]
    if not panels:
        return []
    fes = list(dict.fromkeys(c["front_end"] for g in panels for c in g))
    L = [
        "",
        "First level below 90 % side by side (–: not within the levels run; ✗: not run):",
        "",
        "| noise | " + " | ".join(fes) + " |",
        "| --- |" + " ---: |" * len(fes),
    ]
    for g in panels:
        by = {c["front_end"]: c["first_level_below_90"] for c in g}
        cells = [("✗" if fe not in by else _f(by[fe], "g")) for fe in fes]
        L.append(f"| {g[0]['noise']} | " + " | ".join(cells) + " |")
    return L


def report_markdown(result: dict) -> str:
    fes = dict.fromkeys(c["front_end"] for c in result["curves"])
    spec = result.get("spec", "robustness.toml")
    L = [
        f"# {result.get('title', TITLE)}",
        "",
        f"`python -m vortexnav.studies.robustness --spec datasets/studies/{spec}` "
        "(`vortexnav.nav.noise` models, seeded by the run's seed). Success: the last key image "
        "reached with no collision step. "
        + "; ".join(f"`{fe}`: {DESCRIPTIONS[fe]}" for fe in fes if fe in DESCRIPTIONS)
        + ". ē: the mean of "
        "the runs' ē at that level, failed runs included (a run that loses its features has "
        f"a large ē). {result['runs']} runs; the runs per level are in the table (a rate over "
        "n runs moves in steps of 1/n).",
        "",
        "![robustness curves](robustness.png)",
        "",
        "| front-end | noise | level | runs | success | ē [px] | failed runs |",
        "| --- | --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for c in result["curves"]:
        for p in c["points"]:
            runs = f"{p['runs']}" + (
                f" of {p['expected_runs']}" if p["runs"] != p["expected_runs"] else ""
            )
            rate = _f(None if p["success_rate"] is None else 100 * p["success_rate"], ".0f")
            L.append(
                f"| {c['front_end']} | {c['noise']} | {p['level']:g} | {runs} | "
                f"{rate}{' %' if p['success_rate'] is not None else ''} | "
                f"{_f(p['e_mean_px'], '.1f')} | {', '.join(p['failed']) or '–'} |"
            )
    L += ["", "Where success first drops below 90 %:", ""]
    for c in result["curves"]:
        b = c["first_level_below_90"]
        L.append(
            f"- {c['front_end']}, {c['label']} ({', '.join(c['scenarios'])} x "
            f"{len(c['seeds'])} seed{'s' if len(c['seeds']) > 1 else ''}): "
            + (f"at {b:g}" if b is not None else "not within the levels run")
        )
    L += _side_by_side(result["curves"])
    if result.get("renderer"):
        drawn = result["renderer"]
        L += ["", f"Every frame drawn by the {drawn} renderer (the spec's `renderer`)."]
    if result.get("notes"):
        L += ["", result["notes"].strip()]
    if result.get("cpu"):
        L += [
            "",
            "CPU time of the replays: "
            + "; ".join(
                f"{fe} {c['runs']} runs, {c['cpu_s']:.0f} s ({c['cpu_s'] / c['runs']:.1f} s a run)"
                for fe, c in result["cpu"].items()
            )
            + ".",
        ]
    la = result.get("load_average")
    if la:
        L += ["", "CPU times on a shared 2-core machine: indicative of a run's cost."]
    L.append("")
    return "\n".join(L)


def main() -> None:  # pragma: no cover - the study's entry point
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(resources.shipped("datasets/studies/robustness.toml")))
    ap.add_argument("--out", default="reports/robustness")
    ap.add_argument("--work", default="runs/robustness")
    ap.add_argument("--front-ends", default=",".join(FRONT_ENDS))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--max-time", type=float, default=None)
    ap.add_argument(
        "--db", action="append", default=[], metavar="FRONT_END=PATH", help="reuse a database"
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    reuse = dict(item.split("=", 1) for item in args.db)
    run_study(
        args.spec,
        args.out,
        args.work,
        front_ends=tuple(args.front_ends.split(",")),
        workers=args.workers,
        reuse_db=reuse,
        max_time_s=args.max_time,
    )


if __name__ == "__main__":  # pragma: no cover
    from vortexnav.studies import robustness

    robustness.main()
