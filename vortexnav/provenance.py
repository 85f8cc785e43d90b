"""Which code made a result: a digest of the package's own sources, stored beside a sweep run's
metrics, so that a resumed sweep can tell the runs an earlier version of the code replayed.

A sweep reuses a finished run when its task is the same (:func:`vortexnav.sweep.run_identity`
includes the package version, not the sources) and its metrics recompute from its recording
to the same values; a change to the replay itself between two versions with the same version
number would go unseen. The digest sees it: the sweep says how many reused runs other code
made (it does not replay them: that is the user's call, a new ``--out`` or deleted run folders).
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

__all__ = ["code_sha256", "runs_by_other_code"]


@functools.cache
def code_sha256() -> str:
    """SHA-256 over the ``vortexnav`` package's ``*.py`` files: each one's path relative to the
    package and its bytes, in path order (a few ms, once per process)."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for file in sorted(root.rglob("*.py")):
        digest.update(file.relative_to(root).as_posix().encode() + b"\0")
        digest.update(file.read_bytes() + b"\0")
    return digest.hexdigest()


def runs_by_other_code(metrics_files: Iterable[Path]) -> list[Path]:
    """The ``metrics.json`` files among ``metrics_files`` that another code made: their stored
    ``code_sha256`` differs from :func:`code_sha256`, or they have none (written before it was
    stored). Unreadable files are left out: the sweep has already replayed those runs."""
    here, out = code_sha256(), []
    for file in metrics_files:
        try:
            stored = json.loads(Path(file).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError):
            continue
        if isinstance(stored, dict) and stored.get("code_sha256") != here:
            out.append(Path(file))
    return out
