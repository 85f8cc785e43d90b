"""evaluate, reproduce and sweep: parse options, call the library, print a summary."""

from __future__ import annotations

import click


@click.command()
@click.argument("recordings", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--db",
    "db",
    required=True,
    type=click.Path(file_okay=False),
    help="The database the replays were made with (checked by hash).",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Report folder: metrics.json/csv, figures, report.md.",
)
@click.option(
    "--claims",
    default=None,
    type=click.Path(dir_okay=False),
    help="Claims table to check runs against (default: datasets/claims/section5.toml).",
)
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out.")
def evaluate(
    recordings: tuple[str, ...], db: str, out: str, claims: str | None, force: bool
) -> None:
    """Metrics (e, Delta, collisions, ...), paper-style figures and a report from replays.

    Reads the recordings only (no simulator). Example:

        vortexnav evaluate runs/A.mcap runs/B.mcap --db runs/db --out reports/mine
    """
    from vortexnav.evaluate.recordings import evaluate as run

    r = run(list(recordings), db, out, force=force, claims=claims)
    click.echo(r.to_pandas().to_string(index=False))
    if r.claims:
        held = sum(1 for c in r.claims if c.held is True)
        click.echo(f"Section V claims: {held} of {len(r.claims)} hold")
    click.echo(f"report: {r.report}")


@click.command()
@click.option(
    "--out",
    default="reports/paper",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Report folder (a previous report there is replaced).",
)
@click.option(
    "--work",
    default="runs/paper",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Folder for the recordings and the database.",
)
@click.option("--workers", default=None, type=int, help="Parallel replays (default: cores).")
@click.option(
    "--scenarios",
    default="A,B,C,D",
    show_default=True,
    help="Comma-separated shipped scenario names or scenario files.",
)
@click.option(
    "--max-time",
    default=None,
    type=float,
    help="Time limit of each replay [s], for a quick check (the report then is not the paper's).",
)
@click.option("--force", is_flag=True, help="Replace a non-empty --out that is not a report.")
def reproduce(
    out: str, work: str, workers: int | None, scenarios: str, max_time: float | None, force: bool
) -> None:
    """Teach, build the database, replay scenarios A-D and evaluate, on the shipped world.

    One command for the paper's Section V: the report compares the measured mean image error
    and final distance with the paper's table. Works from any folder (the world and the
    scenarios are shipped with the package).
    """
    from vortexnav.reproduce import reproduce as run

    names = tuple(s.strip() for s in scenarios.split(",") if s.strip())
    r = run(out, work=work, scenarios=names, max_time_s=max_time, workers=workers, force=force)
    click.echo(r.to_pandas().to_string(index=False))
    click.echo(f"report: {r.evaluation.report}")


@click.command()
@click.option(
    "--spec",
    required=True,
    type=click.Path(dir_okay=False),
    help="Sweep file (TOML), e.g. sweeps/paper-d-minimum.toml (sweeps/... names the shipped "
    "files when no such file is here).",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Sweep folder (re-running it resumes).",
)
@click.option(
    "--engine",
    type=click.Choice(["local", "dask"]),
    default="local",
    show_default=True,
    help="Process pool on this machine, or Dask distributed.",
)
@click.option(
    "--address",
    default=None,
    help="Dask scheduler address (tcp://HOST:8786); default: a local cluster.",
)
@click.option("--workers", default=None, type=int, help="Worker processes (default: cores).")
@click.option("--limit", default=None, type=int, help="Run only the first N replays.")
def sweep(
    spec: str, out: str, engine: str, address: str | None, workers: int | None, limit: int | None
) -> None:
    """Many independent replays (scenarios x seeds x parameters), resumable.

    Writes <out>/runs/<run>/replay.mcap and metrics.json per run, results.csv (and .parquet
    with pyarrow) and summary.md. Dask needs `pip install -e '.[dask]'`.
    """
    from vortexnav.evaluate.sweeps import summarize
    from vortexnav.resources import resolve
    from vortexnav.sweep import run_sweep

    r = run_sweep(resolve(spec), out, engine=engine, workers=workers, address=address, limit=limit)
    s = summarize(r.to_pandas())
    click.echo(
        f"sweep: {s['runs']} runs, {s['succeeded']} succeeded, {s['collided']} collided, "
        f"{s['failed_runs']} failed to run -> {r.out / 'summary.md'}"
    )


@click.command("data")
@click.option(
    "--copy",
    "copy_to",
    default=None,
    type=click.Path(file_okay=False),
    help="Copy every shipped file here (keeping datasets/ and sweeps/), to edit them.",
)
def data(copy_to: str | None) -> None:
    """List the shipped worlds, scenarios, sweep specs and the Foxglove layout.

    Options that take such a file (--world, --scenario, --spec) accept these names from any
    folder; a file of the same name in the current folder wins.
    """
    import shutil
    from pathlib import Path

    from vortexnav.cli.world_cmd import OutputError
    from vortexnav.resources import list_shipped, shipped

    for name in list_shipped():
        if copy_to is None:
            click.echo(f"{name}  ({shipped(name)})")
            continue
        dest = Path(copy_to) / name
        try:
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shipped(name), dest)
        except OSError as err:
            raise OutputError(f"{dest}: cannot write ({err.strerror})") from None
        click.echo(f"copied {dest}")


COMMANDS = [evaluate, reproduce, sweep, data]
