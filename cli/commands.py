"""evaluate, reproduce and sweep: parse options, call the library, print a summary."""

from __future__ import annotations

from pathlib import Path

import click

from vortexnav.cli import progress_mode
from vortexnav.cli.sections import SectionedCommand, option
from vortexnav.cli.types import COUNT, WORKERS, positive
from vortexnav.nav.choices import RENDERERS

# the sections of the commands' --help (vortexnav.cli.sections)
IO = "Inputs and outputs"
CLAIMS = "Claims"
RUNS = "Runs"
CHECK = "Check"
ENGINE = "Engine"
COPY = "Copy"


@click.command(cls=SectionedCommand)
@click.argument("recordings", nargs=-1, required=True, type=click.Path(dir_okay=False))
@option(
    IO,
    "--db",
    "db",
    required=True,
    type=click.Path(file_okay=False),
    help="The database the replays were made with (checked by hash).",
)
@option(
    IO,
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Report folder: metrics.json/csv, figures, report.md.",
)
@option(
    CLAIMS,
    "--claims",
    default=None,
    type=click.Path(dir_okay=False),
    help="Claims table to check runs against (default: datasets/claims/section5.toml).",
)
@option(
    IO,
    "--truth",
    default=None,
    type=click.Path(dir_okay=False, exists=True),
    help="The database's teach recording: when its odometry drifted (it has "
    "/ground_truth/pose), measure Delta against the key images' true poses.",
)
@option(IO, "--force", is_flag=True, help="Replace an existing non-empty --out.")
def evaluate(
    recordings: tuple[str, ...],
    db: str,
    out: str,
    claims: str | None,
    truth: str | None,
    force: bool,
) -> None:
    """Metrics (e, Delta, collisions, ...), paper-style figures and a report from replays.

    Reads the recordings only (no simulator). Example:

        vortexnav evaluate runs/A.mcap runs/B.mcap --db runs/db --out reports/mine
    """
    from vortexnav.evaluate.recordings import evaluate as run
    from vortexnav.io.atomic import check_output_path

    check_output_path(out, force, directory=True, inputs=[*recordings, db])
    r = run(
        list(recordings), db, out, force=force, claims=claims, progress=progress_mode(),
        truth=truth,
    )  # fmt: skip
    click.echo(r.to_pandas().to_string(index=False))
    if r.claims:
        held = sum(1 for c in r.claims if c.held is True)
        click.echo(f"Section V claims: {held} of {len(r.claims)} hold")
    click.echo(f"report: {r.report}")


@click.command(cls=SectionedCommand)
@option(
    IO,
    "--out",
    default=None,
    type=click.Path(file_okay=False),
    help="Report folder (a previous report there is replaced) [default: reports/paper; with "
    "--check: WORK-check, e.g. runs/paper-check].",
)
@option(
    IO,
    "--work",
    default=None,
    type=click.Path(file_okay=False),
    help="Folder for the recordings and the database [default: runs/<name of --out>, e.g. "
    "runs/paper for --out reports/paper; OUT-work when that is --out itself; runs/paper with "
    "--check and no --out].",
)
@option(
    RUNS, "--workers", default=None, type=WORKERS, help="Parallel replays, >= 1 (default: cores)."
)
@option(
    RUNS,
    "--scenarios",
    default="A,B,C,D",
    show_default=True,
    help="Comma-separated shipped scenario names or scenario files.",
)
@option(
    RUNS,
    "--max-time",
    default=None,
    type=positive(),
    help="Time limit of each replay [s], for a quick check (the report then is not the paper's).",
)
@option(
    CHECK,
    "--check",
    "reference",
    is_flag=False,
    flag_value="reports/paper",
    default=None,
    type=click.Path(file_okay=False),
    help="Compare the new report with a reference report (default: reports/paper) within the "
    "stated tolerances; print the table, write it to OUT/check.md and exit 1 on a regression.",
)
@option(IO, "--force", is_flag=True, help="Replace a non-empty --out that is not a report.")
def reproduce(
    out: str | None,
    work: str | None,
    workers: int | None,
    scenarios: str,
    max_time: float | None,
    reference: str | None,
    force: bool,
) -> None:
    """Teach, build the database, replay scenarios A-D and evaluate, on the shipped world.

    One command for the paper's Section V: the report compares the measured mean image error
    and final distance with the paper's table. Works from any folder (the world and the
    scenarios are shipped with the package).

    With --check, the run is also compared with a committed reference: every metric, claim and
    /control field within its tolerance (bit-identical on the machine that wrote the reference;
    see vortexnav.evaluate.check for the bounds across machines). A CI runs:

        vortexnav reproduce --check reports/paper
    """
    from vortexnav.io.atomic import check_not_input, check_output_folder
    from vortexnav.pipeline.reproduce import check_reference, check_reproduction, default_work
    from vortexnav.pipeline.reproduce import reproduce as run

    if work is None:
        work = str(default_work(out or "reports/paper"))
    if out is None:
        out = (
            str(Path(work).with_name(Path(work).name + "-check")) if reference else "reports/paper"
        )
    if reference is not None:
        check_reference(reference)
        check_not_input(out, [reference], directory=True)
    check_not_input(out, [work], directory=True)
    check_not_input(work, [out], directory=True)
    check_output_folder(out)
    check_output_folder(work)
    names = tuple(s.strip() for s in scenarios.split(",") if s.strip())
    r = run(out, work=work, scenarios=names, max_time_s=max_time, workers=workers, force=force)
    click.echo(r.to_pandas().to_string(index=False))
    click.echo(f"report: {r.evaluation.report}")
    if reference is not None:
        result = check_reproduction(reference, out)
        click.echo(result.to_markdown())
        click.echo(f"check: {Path(out) / 'check.md'}")
        if not result.passed:
            click.get_current_context().exit(1)


@click.command(cls=SectionedCommand)
@option(
    IO,
    "--spec",
    required=True,
    type=click.Path(dir_okay=False),
    help="Sweep file (TOML), e.g. sweeps/paper-d-minimum.toml (sweeps/... names the shipped "
    "files when no such file is here).",
)
@option(
    IO,
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Sweep folder (re-running it resumes).",
)
@option(
    ENGINE,
    "--engine",
    type=click.Choice(["local", "dask"]),
    default="local",
    show_default=True,
    help="Process pool on this machine, or Dask distributed.",
)
@option(
    ENGINE,
    "--address",
    default=None,
    help="Dask scheduler address (tcp://HOST:8786); default: a local cluster.",
)
@option(
    ENGINE,
    "--connect-timeout",
    default=10.0,
    show_default=True,
    type=positive(max=3600.0),
    help="Seconds to wait for the Dask scheduler at --address.",
)
@option(
    ENGINE, "--workers", default=None, type=WORKERS, help="Worker processes, >= 1 (default: cores)."
)
@option(RUNS, "--limit", default=None, type=COUNT, help="Run only the first N (>= 1) replays.")
@option(
    RUNS,
    "--renderer",
    type=click.Choice(RENDERERS),
    default=None,
    help="Draw every teach and replay with this renderer, in place of the spec's renderer "
    "(and of the world's [camera] renderer): a study run again drawn by the other one.",
)
def sweep(
    spec: str,
    out: str,
    engine: str,
    address: str | None,
    connect_timeout: float,
    workers: int | None,
    limit: int | None,
    renderer: str | None,
) -> None:
    """Many independent replays (scenarios x seeds x parameters), resumable.

    Writes <out>/runs/<run>/replay.mcap and metrics.json per run, results.csv (and .parquet
    with pyarrow) and summary.md. Dask needs `pip install -e '.[dask]'`.
    """
    from vortexnav.evaluate.sweeps import summarize
    from vortexnav.resources import resolve
    from vortexnav.sweep.run import run_sweep

    r = run_sweep(
        resolve(spec),
        out,
        engine=engine,
        workers=workers,
        address=address,
        limit=limit,
        connect_timeout_s=connect_timeout,
        progress=progress_mode(),
        renderer=renderer,
    )
    s = summarize(r.to_pandas())
    click.echo(
        f"sweep: {s['runs']} runs, {s['succeeded']} succeeded, {s['collided']} collided, "
        f"{s['failed_runs']} failed to run -> {r.out / 'summary.md'}"
    )


@click.command("data", cls=SectionedCommand)
@option(
    COPY,
    "--copy",
    "copy_to",
    default=None,
    type=click.Path(file_okay=False),
    help="Copy every shipped file here (keeping datasets/ and sweeps/), to edit them. A file "
    "already there is kept (and listed as kept), unless --force.",
)
@option(
    COPY,
    "--force",
    is_flag=True,
    help="With --copy: replace the files already there with the shipped.",
)
def data(copy_to: str | None, force: bool) -> None:
    """List the shipped worlds, scenarios, sweep specs and the Foxglove layout.

    Options that take such a file (--world, --scenario, --spec) accept these names from any
    folder; a file of the same name in the current folder wins. With --copy DIR they are
    copied to DIR, all or nothing; an existing file (e.g. an edited world) is never replaced
    without --force.
    """
    from vortexnav.resources import copy_shipped, list_shipped, shipped

    if copy_to is None:
        if force:
            raise click.UsageError("--force applies to --copy only")
        for name in list_shipped():
            click.echo(f"{name}  ({shipped(name)})")
        return
    r = copy_shipped(copy_to, force=force)
    for dest in r.copied:
        click.echo(f"copied {dest}")
    for dest in r.kept:
        click.echo(f"kept {dest} (it exists; --force replaces it)")
    kept = f", kept {len(r.kept)} that exist (--force replaces them)" if r.kept else ""
    click.echo(f"data: copied {len(r.copied)} files{kept} -> {copy_to}")


COMMANDS = [evaluate, reproduce, sweep, data]
