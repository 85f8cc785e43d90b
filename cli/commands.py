"""The sub-commands. Each parses its options and calls one library function."""

from __future__ import annotations

import click

from vortexnav.errors import VortexnavError

STAGES = ("teach", "build-db", "replay", "evaluate")


class NotBuiltError(VortexnavError, NotImplementedError):
    """A pipeline stage that does not exist yet."""


@click.command()
@click.option(
    "--out",
    "out",
    default="reports/paper",
    show_default=True,
    help="Folder for the reproduction report.",
)
def reproduce(out: str) -> None:
    """Teach, build the database, replay scenarios A-D and evaluate, on the shipped world."""
    raise NotBuiltError(
        f"reproduce: stages not built yet: {', '.join(STAGES)} (report would go to {out})"
    )


COMMANDS = [reproduce]
