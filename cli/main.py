"""Entry point of the ``vortexnav`` command: a click group that turns every error into one line.

- bad input (a :class:`~vortexnav.errors.VortexnavError` from the library, or an option that
  click refuses): ``Error: ...`` on stderr and exit code 2;
- anything else is a bug: ``Error: internal error ...`` and exit code 1;
- with ``-v`` the traceback is printed before the ``Error:`` line, whatever the error.
"""

from __future__ import annotations

import gc
import importlib
import logging
import sys
import traceback

import click

from vortexnav import __version__
from vortexnav.cli.sections import SectionedGroup, option
from vortexnav.errors import VortexnavError


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class _Group(SectionedGroup):
    def invoke(self, ctx: click.Context):
        verbose = bool(ctx.params.get("verbose"))
        try:
            return super().invoke(ctx)
        except VortexnavError as err:
            if verbose:
                traceback.print_exc(file=sys.stderr)
            click.echo(f"Error: {_one_line(str(err))}", err=True)
            ctx.exit(2)
        except (click.ClickException, click.exceptions.Exit, click.Abort):
            if verbose and not isinstance(sys.exc_info()[1], click.exceptions.Exit):
                traceback.print_exc(file=sys.stderr)
            raise
        except Exception as err:  # a bug: still one line, the traceback with -v
            if verbose:
                traceback.print_exc(file=sys.stderr)
            hint = "" if verbose else "; run with -v for the traceback"
            click.echo(
                f"Error: internal error ({type(err).__name__}: {_one_line(str(err))}){hint}",
                err=True,
            )
            ctx.exit(1)

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        """Click's main, with a usage error shown as one ``Error:`` line (exit code 2)."""
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, False, **extra)
        except click.ClickException as err:
            click.echo(f"Error: {_one_line(err.format_message())}", err=True)
            sys.exit(err.exit_code if isinstance(err, click.UsageError) else 2)
        except click.Abort:
            click.echo("Error: aborted", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


LOGGING = "Logging and progress"  # a section of --help (vortexnav.cli.sections)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vortexnav")
@option(LOGGING, "-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
@option(
    LOGGING,
    "--progress/--no-progress",
    default=None,
    help="Force a progress bar (--progress) or plain log lines (--no-progress) for long tasks; "
    "default: a bar on a terminal, else lines.",
)
@option(
    LOGGING,
    "--progress-every",
    default=10.0,
    show_default=True,
    type=click.FloatRange(min=0.0),
    help="Seconds between the plain progress lines (0: none).",
)
@click.pass_context
def cli(ctx: click.Context, verbose: int, progress: bool | None, progress_every: float) -> None:
    """Visual teach-and-repeat navigation with vortex-field obstacle avoidance.

    A reproduction of Cherubini & Chaumette's redundancy-based controller: teach a path in a
    pybullet world, build a key-image database, replay it among obstacles, evaluate.
    Run `vortexnav reproduce --out reports/paper` for the whole pipeline.
    """
    from vortexnav.progress import ProgressMode

    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    kind = "auto" if progress is None else ("bar" if progress else "lines")
    ctx.obj = {"progress": ProgressMode(kind, progress_every)}
    logging.getLogger("vortexnav.progress").setLevel(min(level, logging.INFO))


# Each module below defines ``COMMANDS``, a list of click commands added to the group.
COMMAND_MODULES = ("commands", "pipeline", "world_cmd")


def _register() -> None:
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"vortexnav.cli.{name}")
        for command in module.COMMANDS:
            cli.add_command(command)


_register()


def main() -> None:
    """The ``vortexnav`` console script: run the group; the process ends with it."""
    try:
        cli.main(prog_name="vortexnav", standalone_mode=True)
    finally:
        # What is left is freed by reference counting as the interpreter shuts down; frozen, it
        # is spared the shutdown's repeated cyclic collections, each a traversal of every
        # object (after a replay, most of the tear-down), which would find only cycles that
        # the end of the process frees anyway.
        gc.freeze()


if __name__ == "__main__":
    sys.exit(main())
