"""The ``vortexnav`` command-line application (installed as ``vortexnav.cli``).

The CLI only parses arguments and delegates to library functions; every stage can be called
from Python without it.
"""


def progress_mode():
    """The ``--progress/--no-progress`` choice of the ``vortexnav`` group, for the library's
    ``progress`` arguments (a :class:`vortexnav.progress.ProgressMode`)."""
    import click

    from vortexnav.progress import ProgressMode

    ctx = click.get_current_context(silent=True)
    obj = ctx.find_root().obj if ctx is not None else None
    return obj.get("progress", ProgressMode()) if isinstance(obj, dict) else ProgressMode()
