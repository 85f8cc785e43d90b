"""Offline evaluation of replays: metrics from a ``/control`` table, the Section V claims,
paper-style figures and the markdown report.

``metrics``, ``behaviour``, ``claims``, ``report`` and ``sweeps`` are pure (pandas and numpy; no
simulator, no recording format). ``figures`` and ``stages`` (matplotlib, Agg backend) and
``recordings`` (``vortexnav evaluate`` on MCAP files: :func:`evaluate`, :func:`run_metrics`)
are imported on first use of one of their names, so importing this package stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

from vortexnav.evaluate.behaviour import Box, RunBehaviour, SensorGeometry, analyse_run
from vortexnav.evaluate.claims import (
    Claim,
    ClaimResult,
    ClaimTable,
    RunEvidence,
    check_claims,
    load_claims,
)
from vortexnav.evaluate.metrics import (
    PAPER_RESULTS,
    REQUIRED_COLUMNS,
    Band,
    EvaluationError,
    RunMetrics,
    compute_metrics,
    metrics_table,
    paper_scenario,
    path_deviation,
)
from vortexnav.evaluate.report import (
    format_run_sentence,
    read_metrics,
    render_claims,
    render_report,
    write_claims,
    write_metrics,
    write_report,
)

_FIGURES = (
    "SCENARIO_COLORS",
    "plot_activation",
    "plot_image_error",
    "plot_key_index",
    "plot_paths",
    "plot_variables",
    "run_colors",
    "save_figure",
    "standard_figures",
)

_RECORDINGS = ("EvaluationResult", "evaluate", "run_metrics")

__all__ = [
    "PAPER_RESULTS",
    "Box",
    "Claim",
    "ClaimResult",
    "ClaimTable",
    "RunBehaviour",
    "RunEvidence",
    "SensorGeometry",
    "analyse_run",
    "check_claims",
    "load_claims",
    "paper_scenario",
    "render_claims",
    "write_claims",
    "REQUIRED_COLUMNS",
    "Band",
    "EvaluationError",
    "RunMetrics",
    "compute_metrics",
    "format_run_sentence",
    "metrics_table",
    "path_deviation",
    "read_metrics",
    "render_report",
    "write_metrics",
    "write_report",
    *_FIGURES,
    *_RECORDINGS,
]


def __getattr__(name: str) -> Any:
    if name in _FIGURES:
        return getattr(importlib.import_module("vortexnav.evaluate.figures"), name)
    if name in _RECORDINGS:
        return getattr(importlib.import_module("vortexnav.evaluate.recordings"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
