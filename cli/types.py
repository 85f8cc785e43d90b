"""Click parameter types with ranges: the validation layer of every command-line option.

A value outside its range ends the command with ``Error: Invalid value for '--opt': ...`` and
exit code 2 before any work is done (see :mod:`vortexnav.cli.main`).
"""

from __future__ import annotations

import math

import click

SEED = click.IntRange(min=0, max=2**63 - 1)
"""A run's seed: numpy's generators take integers >= 0."""

WORKERS = click.IntRange(min=1, max=1024)
"""Worker processes of a pool."""

COUNT = click.IntRange(min=1)
"""A positive count (e.g. ``--limit``)."""


class FiniteFloat(click.FloatRange):
    """A float in a range that is also finite (click's FloatRange lets ``nan`` through)."""

    name = "finite float"

    def convert(self, value, param, ctx):
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{rv} is not a finite number.", param, ctx)
        return rv


def positive(max: float | None = None) -> FiniteFloat:
    """A finite float > 0 (and <= ``max`` if given)."""
    return FiniteFloat(min=0.0, min_open=True, max=max)
