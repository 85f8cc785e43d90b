"""Metrics files and the markdown report of an evaluation (deterministic bytes: same metrics in,
same files out, so a reproducibility check can compare them).

Layout written under ``out_dir``::

    metrics.json          {"runs": {name: metrics, ...}, "paper": {...}, "band": {...}}
    metrics.csv           one row per run, a ``name`` column first
    <name>/metrics.json   the metrics of one run
    report.md             measured ē and Δ beside the paper's, pass/fail, the claims, figures
    claims.json/.csv      every Section V claim checked on every run of its scenario
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

from vortexnav.evaluate.claims import ClaimResult, summarize
from vortexnav.evaluate.metrics import (
    PAPER_RESULTS,
    Band,
    EvaluationError,
    RunMetrics,
    paper_scenario,
)

__all__ = [
    "format_run_sentence",
    "read_metrics",
    "render_claims",
    "render_report",
    "write_claims",
    "write_metrics",
    "write_report",
]

log = logging.getLogger(__name__)

_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")
_DASH = "—"


def _check_name(name: str) -> str:
    name = str(name)
    if not _SAFE_NAME.match(name) or ".." in name:
        raise EvaluationError(
            f"run name {name!r} is not a safe directory name (letters, digits, _ . - only)"
        )
    return name


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8, LF) to ``path`` through a temporary file and a rename."""
    from vortexnav.io.atomic import atomic_write_text  # here: keeps this module's imports light

    atomic_write_text(path, text)


def _json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)  # to_dict floats are already rounded: repr is short and stable


def _sorted_runs(metrics: Mapping[str, RunMetrics]) -> list[tuple[str, RunMetrics]]:
    return sorted(((_check_name(n), m) for n, m in metrics.items()), key=lambda item: item[0])


def write_metrics(
    out_dir: str | os.PathLike[str],
    metrics: Mapping[str, RunMetrics],
    *,
    band: Band | None = None,
) -> list[Path]:
    """Write ``metrics.json`` (combined), ``metrics.csv`` and ``<name>/metrics.json`` per run.

    Runs are written in name order, JSON with sorted keys, floats rounded to 6 decimals (done
    by :meth:`RunMetrics.to_dict`), never NaN. Returns the paths written.
    """
    band = band or Band()
    out = Path(out_dir)
    runs = _sorted_runs(metrics)
    if not runs:
        raise EvaluationError("no run to write metrics for")
    written: list[Path] = []
    for name, m in runs:
        path = out / name / "metrics.json"
        _write_atomic(path, _json({"name": name, **m.to_dict()}))
        written.append(path)
    combined = {
        "runs": {name: m.to_dict() for name, m in runs},
        "paper": {k: {"e_mean_px": e, "delta_cm": d} for k, (e, d) in PAPER_RESULTS.items()},
        "band": asdict(band),
        "passed": {name: band.passes(m) for name, m in runs},
    }
    path = out / "metrics.json"
    _write_atomic(path, _json(combined))
    written.append(path)

    columns = ["name", *(f.name for f in fields(RunMetrics)), "passed"]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for name, m in runs:
        row = {"name": name, **m.to_dict(), "passed": band.passes(m)}
        writer.writerow([_csv_cell(row[c]) for c in columns])
    path = out / "metrics.csv"
    _write_atomic(path, buf.getvalue())
    written.append(path)
    log.info("wrote metrics of %d run(s) under %s", len(runs), out)
    return written


def _held_word(held: bool | None) -> str:
    return "yes" if held is True else "no" if held is False else "undecided"


def write_claims(out_dir: str | os.PathLike[str], results: Sequence[ClaimResult]) -> list[Path]:
    """Write ``claims.json`` (rows and counts per run) and ``claims.csv`` (one row per check)."""
    out = Path(out_dir)
    rows = [
        {
            "run": r.run,
            "id": r.claim.id,
            "scenario": r.claim.scenario,
            "kind": r.claim.kind,
            "basis": r.claim.basis,
            "paper": r.claim.paper,
            "ours": r.ours,
            "held": r.held,
        }
        for r in results
    ]
    runs = sorted({r.run for r in results})
    counts = {run: summarize([r for r in results if r.run == run]) for run in runs}
    json_path = out / "claims.json"
    _write_atomic(json_path, _json({"claims": rows, "counts": counts, "total": summarize(results)}))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    columns = ["run", "id", "scenario", "kind", "basis", "paper", "ours", "held"]
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_cell(row[c]) for c in columns])
    csv_path = out / "claims.csv"
    _write_atomic(csv_path, buf.getvalue())
    return [json_path, csv_path]


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render_claims(results: Sequence[ClaimResult]) -> list[str]:
    """The markdown lines of the claims section: counts per run, then one row per check."""
    if not results:
        return []
    runs = sorted({r.run for r in results})
    total = summarize(results)
    lines = [
        "## Section V claims",
        "",
        "Each sentence of Section V about a scenario, checked on the runs of that scenario "
        "(table: `datasets/claims/section5.toml`; metrics: `vortexnav/evaluate/claims.py`; an "
        "activation is attributed to the box the grid's scanner hits come from). "
        f"**{total['held']} of {total['total']} claims hold**"
        + (f" ({total['undecided']} undecided)" if total["undecided"] else "")
        + ".",
        "",
        "| run | claims held |",
        "| --- | ---: |",
    ]
    for run in runs:
        c = summarize([r for r in results if r.run == run])
        lines.append(f"| {run} | {c['held']} / {c['total']} |")
    lines += [
        "",
        "| claim | run | paper (Section V) | ours | holds |",
        "| --- | --- | --- | --- | :---: |",
    ]
    for r in sorted(results, key=lambda r: (r.run, r.claim.scenario)):
        paper = f"“{r.claim.paper}”" + (" (implied)" if r.claim.basis == "implied" else "")
        lines.append(
            f"| {r.claim.id} | {r.run} | {_md_cell(paper)} | {_md_cell(r.ours)} "
            f"| {_held_word(r.held)} |"
        )
    return lines


def read_metrics(path: str | os.PathLike[str]) -> dict[str, RunMetrics]:
    """Read a combined ``metrics.json`` back (name -> RunMetrics)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        runs = data["runs"]
    except FileNotFoundError:
        raise EvaluationError(f"{p}: no such metrics file") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise EvaluationError(f"{p}: not a vortexnav metrics.json ({exc})") from None
    try:
        return {str(n): RunMetrics.from_dict(m) for n, m in runs.items()}
    except (TypeError, AttributeError) as exc:
        raise EvaluationError(f"{p}: malformed run metrics ({exc})") from None


def _num(value: float | None, decimals: int = 1) -> str:
    return _DASH if value is None else f"{value:.{decimals}f}"


def _compare(measured: float | None, paper: float, unit: str, symbol: str, tol: float) -> str:
    if measured is None:
        return f"{symbol} is undefined (the paper's is {paper:g} {unit})"
    diff = measured - paper
    if abs(diff) < tol:
        return f"{symbol} = {measured:.1f} {unit} matches the paper's {paper:g} {unit}"
    where = "above" if diff > 0 else "below"
    return (
        f"{symbol} = {measured:.1f} {unit} is {abs(diff):.1f} {unit} {where} the paper's "
        f"{paper:g} {unit}"
    )


def format_run_sentence(
    name: str, m: RunMetrics, *, band: Band | None = None, note: str | None = None
) -> str:
    """One sentence on how run ``name`` differs from the paper, generated from the numbers."""
    band = band or Band()
    scenario = paper_scenario(name)
    paper = PAPER_RESULTS[scenario] if scenario else None
    if paper is not None:
        parts = [
            _compare(m.e_mean_px, paper[0], "px", "ē", 0.5),
            _compare(m.delta_cm, paper[1], "cm", "Δ", 0.5),
        ]
        if scenario != name:
            parts[0] = f"against the paper's scenario {scenario}, {parts[0]}"
    else:
        parts = [
            f"not a scenario of the paper; ē = {_num(m.e_mean_px)} px, Δ = {_num(m.delta_cm)} cm"
        ]
    if m.collisions == 0:
        parts.append("no collision" + (" (as in the paper)" if paper else ""))
    else:
        parts.append(
            f"{m.collisions} contact step(s) in {m.collision_events} episode(s)"
            + (", where the paper has none" if paper else "")
        )
    if m.completed:
        parts.append(f"all {m.n_keys} key images reached")
    else:
        reason = f" ({m.stop_reason})" if m.stop_reason else ""
        parts.append(f"stopped{reason} after {m.key_images_reached} of {m.n_keys} key images")
    failures = band.failures(m)
    verdict = "inside the band" if not failures else "outside the band on " + ", ".join(failures)
    sentence = f"**{name}**: " + "; ".join(parts) + f"; {verdict}."
    if note:
        sentence += " " + note.strip()
    return sentence


def render_report(
    metrics: Mapping[str, RunMetrics],
    *,
    figures: Sequence[str] = (),
    notes: Mapping[str, str] | None = None,
    title: str = "vortexnav: reproduction of Cherubini & Chaumette, Section V",
    band: Band | None = None,
    preamble: str | None = None,
    claims: Sequence[ClaimResult] = (),
) -> str:
    """The markdown text of the report (see :func:`write_report`)."""
    band = band or Band()
    notes = dict(notes or {})
    runs = _sorted_runs(metrics)
    lines = [f"# {title}", ""]
    if preamble:
        lines += [preamble.strip(), ""]
    lines += [
        "ē: image error with respect to the key-image database averaged over the run, steps "
        "without any matched feature excluded (px). Δ: distance at the end of the run from the "
        "final key pose (cm). Paper values: Section V of the paper (a run named after a scenario, "
        'e.g. "A-fallback", is set beside that scenario).',
        "",
        f"Pass band: {band.describe()}.",
        "",
        "| run | ē (px) | ē paper (px) | Δ (cm) | Δ paper (cm) | collisions (steps / episodes) "
        "| min clearance (m) | completed | key images reached | time H > 0 (s) | pass |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | :---: | ---: | ---: | :---: |",
    ]
    for name, m in runs:
        scenario = paper_scenario(name)
        paper = PAPER_RESULTS[scenario] if scenario else None
        failures = band.failures(m)
        verdict = "pass" if not failures else "FAIL (" + ", ".join(failures) + ")"
        lines.append(
            f"| {name} | {_num(m.e_mean_px)} | {paper[0] if paper else _DASH} "
            f"| {_num(m.delta_cm)} | {paper[1] if paper else _DASH} "
            f"| {m.collisions} / {m.collision_events} | {_num(m.min_clearance_m, 2)} "
            f"| {'yes' if m.completed else 'no'} | {m.key_images_reached} / {m.n_keys} "
            f"| {m.time_H_positive_s:.2f} | {verdict} |"
        )
    lines += ["", "## Differences to the paper", ""]
    for name, m in runs:
        lines.append(f"- {format_run_sentence(name, m, band=band, note=notes.get(name))}")
    extra = sorted(set(notes) - {n for n, _ in runs})
    for name in extra:
        lines.append(f"- **{name}**: {notes[name].strip()}")
    if claims:
        lines += ["", *render_claims(claims)]
    if figures:
        lines += ["", "## Figures", ""]
        for fig in figures:
            stem = Path(fig).stem.replace("_", " ")
            lines += [f"![{stem}]({Path(fig).as_posix()})", ""]
        lines.pop()
    return "\n".join(lines) + "\n"


def write_report(
    out_dir: str | os.PathLike[str],
    metrics: Mapping[str, RunMetrics],
    *,
    figures: Sequence[str] = (),
    notes: Mapping[str, str] | None = None,
    title: str = "vortexnav: reproduction of Cherubini & Chaumette, Section V",
    band: Band | None = None,
    preamble: str | None = None,
    claims: Sequence[ClaimResult] = (),
) -> Path:
    """Write ``out_dir/report.md`` and return its path.

    Args:
        out_dir: report directory (created if needed).
        metrics: run name -> metrics; rows are in name order.
        figures: paths relative to ``out_dir`` embedded in this order (e.g. from
            :func:`vortexnav.evaluate.figures.standard_figures`).
        notes: run name -> a sentence appended to the run's generated one (a note for a name
            that is not a run gets its own line).
        title: the report's heading.
        band: the pass/fail band (default :class:`Band`).
        preamble: markdown put under the title (e.g. the world and the parameters used).
        claims: checked Section V claims, shown as a table (see :func:`render_claims`).
    """
    if not metrics:
        raise EvaluationError("no run to report")
    text = render_report(
        metrics,
        figures=figures,
        notes=notes,
        title=title,
        band=band,
        preamble=preamble,
        claims=claims,
    )
    path = Path(out_dir) / "report.md"
    _write_atomic(path, text)
    log.info("wrote %s", path)
    return path
