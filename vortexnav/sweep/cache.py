"""Reuse of a finished run: its metrics are reused only when the recorded task is the planned one
and its recording is the one they were computed from."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

from vortexnav.errors import VortexnavError
from vortexnav.io.reader import file_sha256
from vortexnav.sweep.plan import _PATH_FIELDS, RunTask, portable_scenario_text


def _same_task(stored: Any, task: RunTask) -> str:
    """ "" when the stored task is the new one (paths aside), else the first field that differs."""
    if not isinstance(stored, dict):
        return "no stored task"
    new = asdict(task)
    defaults = {f.name: f.default for f in fields(RunTask)}
    for key in sorted(set(new) | set(stored)):
        if key in _PATH_FIELDS:
            continue
        # a field added later matches a task stored before it when it has its default value
        a, b = stored.get(key, defaults.get(key)), new.get(key)
        if key in ("params", "noise") and isinstance(a, list):
            a = tuple(tuple(x) if isinstance(x, list) else x for x in a)
        if key == "scenario_text" and isinstance(a, str) and isinstance(b, str):
            a, b = portable_scenario_text(a), portable_scenario_text(b)  # where files are aside
        if a != b:
            return f"stored task differs in {key}"
    return ""


def _canonical_metrics(metrics: Any) -> str:
    return json.dumps(metrics, sort_keys=True)  # NaN written alike on both sides


def cached_metrics(task: RunTask, done: Path, mcap: Path) -> tuple[dict | None, str]:
    """(metrics, "") of a finished run that may be reused, else (None, why not).

    Reused only when metrics.json and replay.mcap both exist, the stored task equals ``task``
    (everything but paths), the recording still has its stored hash, and its metrics recompute
    from the recording to exactly the stored ones (a hand-edited metrics.json is caught)."""
    if not (done.is_file() and mcap.is_file()):
        return None, "metrics.json or replay.mcap missing (an interrupted run)"
    try:
        stored = json.loads(done.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        return None, f"metrics.json unreadable ({type(err).__name__})"
    if not isinstance(stored, dict) or not isinstance(stored.get("metrics"), dict):
        return None, "metrics.json malformed"
    why = _same_task(stored.get("task"), task)
    if why:
        return None, why
    try:
        if stored.get("recording_sha256") != file_sha256(mcap):
            return None, "replay.mcap changed since its metrics were computed"
        from vortexnav.evaluate import run_metrics

        metrics = run_metrics(mcap, task.db_dir, truth=task.truth_file).to_dict()
    except VortexnavError as err:
        return None, f"recording unreadable ({err})"
    if _canonical_metrics(metrics) != _canonical_metrics(stored["metrics"]):
        return None, "metrics.json does not match its recording (edited?)"
    return metrics, ""
