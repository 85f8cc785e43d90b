"""The reference's Section V claims beside those of the opt-in gap-closing configurations
(issue 14): a section appended to the reference report by ``vortexnav reproduce`` when the
configurations' committed reports sit beside it (``reports/<name>/claims.json``).

Only reads reports (``claims.json``, ``metrics.json``); the configurations are made by their own
scripts (``datasets/scenarios/section5/``, ``sparse/``), never by ``reproduce``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from vortexnav.evaluate.metrics import PAPER_RESULTS, paper_scenario

__all__ = ["CONFIGURATIONS", "render_comparison"]

# folder under reports/ -> what it changes (all opt-in; the reference is reports/paper)
CONFIGURATIONS: tuple[tuple[str, str], ...] = (
    ("section5", "scenarios re-placed from the text (timings, on-path boxes)"),
    ("keyspacing-48", "key images every 1.25 m (N = 48)"),
    ("keyspacing-64", "key images every 0.94 m (N = 61)"),
    ("sparse", "a third of the features (127 spheres)"),
    ("actuators", "rate and acceleration limits after law (13)"),
    ("rotated", "C's purple at −120° to the path (≡ +60°, symmetric box) instead of −30°"),
    ("rotated-48", "C's purple at −120° and key images every 1.25 m (N = 48)"),
    ("draw1-44", "another draw of the features (seed 1) and key images every 1.375 m (N = 44)"),
    ("draw1-tall", "draw1-44 with every box 2 m high instead of 1 m (occlusion)"),
    ("draw1-start180", "draw1-44 with the loop started 1.8 m later (purple at iteration 15)"),
    ("overlap-44", "key images by feature overlap (a new one below 85 % shared; N = 44)"),
    ("imgerr-36", "key images every 1.875 m or when e reaches 40 px (N = 36)"),
    ("mid-54", "outside features 6-15 m instead of 6-25 m, key images every 1.1 m (N = 54)"),
    ("third-44", "a third of the features (127 spheres, seed 1), key images every 1.375 m"),
    (
        "tenth-46",
        "a tenth of the features (38 spheres, seed 1), key images every 1.3 m (N = 46); "
        "D's wall as placed for N = 44 (α ≠ 0 at detection)",
    ),
    ("tenth-46-d", "tenth-46 with D's wall re-placed on its database (α = 0 at detection)"),
    (
        "grid-fine",
        "occupancy grid cells 2.5 cm instead of 10 cm, scanner rays 0.25° apart instead of 1°; "
        "D's wall re-placed at that grid",
    ),
    (
        "fov140-44",
        "the shipped features seen with a 140° FOV instead of 100°, key images every 1.375 m",
    ),
)


# the measured conflicts between claims (markdown, under reports/), embedded when present
CONFLICTS = "claims/conflicts.md"


def _load(folder: Path) -> tuple[list[dict], dict] | None:
    try:
        claims = json.loads((folder / "claims.json").read_text(encoding="utf-8"))["claims"]
        runs = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))["runs"]
    except (OSError, ValueError, KeyError):
        return None
    return claims, runs


def _goal(runs: dict, margin_px: float = 2.0, delta_max_cm: float = 60.0) -> str:
    """Scenarios with ē ≤ paper + margin and Δ ≤ the limit, e.g. "A, B" ("none")."""
    ok = []
    for name, m in sorted(runs.items()):
        sc = paper_scenario(name)
        if sc is None or m.get("e_mean_px") is None or m.get("delta_cm") is None:
            continue
        if m["e_mean_px"] <= PAPER_RESULTS[sc][0] + margin_px and m["delta_cm"] <= delta_max_cm:
            ok.append(sc)
    return ", ".join(ok) or "none"


def _counts(claims: list[dict]) -> dict[str, tuple[int, int]]:
    out: dict[str, tuple[int, int]] = {}
    for row in claims:
        held, total = out.get(row["scenario"], (0, 0))
        out[row["scenario"]] = (held + (row["held"] is True), total + 1)
    return out


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _word(held: bool | None) -> str:
    return "yes" if held is True else "no" if held is False else "undecided"


def render_comparison(
    reference: Path, configurations: Sequence[tuple[str, str]] = CONFIGURATIONS
) -> list[str]:
    """Markdown lines: the claim counts of the reference (folder ``reference``) and of every
    configuration found beside it, the conflicts between claims (``reports/`` + CONFLICTS, when
    there), then claim by claim the reference beside the configuration that holds the most
    claims, and in which configurations each claim holds. Empty when no configuration is
    there."""
    ref = _load(reference)
    found = [(n, d, r) for n, d in configurations if (r := _load(reference.parent / n))]
    if ref is None or not found:
        return []
    rows = [("reference (`reports/paper`)", "the paper's method on the shipped world", ref)]
    rows += [(f"[{n}](../{n}/report.md)", d, r) for n, d, r in found]
    lines = [
        "## Before and after: the opt-in configurations",
        "",
        "The same claims checked on the configurations that close gaps by what the paper "
        "leaves open (each made by its own script, reported in its own folder; the paper's "
        "controller and parameters everywhere). The goal column lists the scenarios with "
        "ē ≤ paper + 2 px and Δ ≤ 60 cm.",
        "",
        "| configuration | what changes | A | B | C | D | claims held | ē and Δ goal met in |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for label, what, (claims, runs) in rows:
        c = _counts(claims)
        cells = [f"{c[s][0]} / {c[s][1]}" if s in c else "—" for s in "ABCD"]
        held = sum(h for h, _ in c.values())
        total = sum(t for _, t in c.values())
        lines.append(
            f"| {label} | {what} | {' | '.join(cells)} | {held} / {total} | {_goal(runs)} |"
        )
    conflicts = reference.parent / CONFLICTS
    if conflicts.is_file():
        lines += ["", *conflicts.read_text(encoding="utf-8").rstrip("\n").split("\n")]
    best = max(found, key=lambda f: sum(r["held"] is True for r in f[2][0]))
    by_id = {r["id"]: r for r in best[2][0]}
    lines += [
        "",
        f"Claim by claim, the reference beside the configuration holding the most claims "
        f"([{best[0]}](../{best[0]}/report.md): {best[1]}):",
        "",
        f"| claim | paper (Section V) | reference | holds | {best[0]} | holds "
        f"| held in (of the {len(found)} configurations) |",
        "| --- | --- | --- | :---: | --- | :---: | --- |",
    ]
    for r in ref[0]:
        b = by_id.get(r["id"])
        lines.append(
            f"| {r['id']} | {_cell(r['paper'])} | {_cell(r['ours'])} | {_word(r['held'])} | "
            + (f"{_cell(b['ours'])} | {_word(b['held'])} |" if b else "— | — |")
            + f" {_held_in(r['id'], found)} |"
        )
    return lines


def _held_in(claim_id: str, found: Sequence[tuple[str, str, tuple[list[dict], dict]]]) -> str:
    """Where a claim holds among the configurations: "none", "3: a, b, c" (named up to 4),
    or "11" (their number only)."""
    names = [n for n, _, (claims, _) in found for c in claims if c["id"] == claim_id and c["held"]]
    if not names:
        return "none"
    return f"{len(names)}: {', '.join(names)}" if len(names) <= 4 else str(len(names))
