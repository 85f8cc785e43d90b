"""Entry point of the ``vortexnav`` command: a click group that turns library errors into
``Error: ...`` and exit code 2."""

from __future__ import annotations

import importlib
import logging
import sys

import click

from vortexnav import __version__
from vortexnav.errors import VortexnavError


class _Group(click.Group):
    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except VortexnavError as err:
            message = " ".join(str(err).split())
            click.echo(f"Error: {message}", err=True)
            ctx.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vortexnav")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
def cli(verbose: int) -> None:
    """Visual teach-and-repeat navigation with vortex-field obstacle avoidance.

    A reproduction of Cherubini & Chaumette's redundancy-based controller: teach a path in a
    pybullet world, build a key-image database, replay it among obstacles, evaluate.
    Run `vortexnav reproduce --out reports/paper` for the whole pipeline.
    """
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


# Each module below defines ``COMMANDS``, a list of click commands added to the group.
COMMAND_MODULES = ("commands", "pipeline", "world_cmd")


def _register() -> None:
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"vortexnav.cli.{name}")
        for command in module.COMMANDS:
            cli.add_command(command)


_register()


def main() -> None:
    cli.main(prog_name="vortexnav", standalone_mode=True)


if __name__ == "__main__":
    sys.exit(main())
