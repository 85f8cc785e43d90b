"""All-or-nothing outputs: write under a temporary name next to the target, rename when whole.

A crash, an exception or Ctrl-C while writing never leaves a half-written file or directory under
the target name: either the previous content stays (or nothing), or the complete new output
appears in one ``os.replace``. Temporary names start with ``.<target name>.`` and end with
``.partial``, in the target's own directory (so the rename never crosses file systems).

>>> import pathlib, tempfile
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with atomic_output(d / "a.txt") as tmp:
...     _ = tmp.write_text("whole")
>>> (d / "a.txt").read_text()
'whole'
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from vortexnav.errors import OutputExistsError

__all__ = ["atomic_output", "atomic_output_dir", "check_output_path"]

# mkstemp/mkdtemp create private (0600/0700) entries; the finished output gets the usual
# permissions of a newly created file instead (umask read once, at import)
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink() and not any(path.iterdir())


def check_output_path(path: str | os.PathLike[str], force: bool, *, directory: bool) -> Path:
    """Raise :class:`OutputExistsError` if ``path`` exists and may not be replaced.

    An existing *empty* directory is never an obstacle to a directory output. Returns ``path`` as
    a :class:`Path`.
    """
    path = Path(path)
    if not (path.exists() or path.is_symlink()):
        return path
    if directory and _is_empty_dir(path):
        return path
    if not force:
        what = "directory" if path.is_dir() else "file"
        raise OutputExistsError(
            f"output {path} exists (a non-empty {what}); use --force to overwrite it"
            if directory and path.is_dir()
            else f"output {path} exists; use --force to overwrite it"
        )
    if path.is_dir() and not directory:
        raise OutputExistsError(f"output {path} is a directory, expected a file")
    return path


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _install(tmp: Path, path: Path, force: bool, directory: bool) -> None:
    """Move the finished ``tmp`` onto ``path`` (checked again: the target may have appeared)."""
    check_output_path(path, force, directory=directory)
    with contextlib.suppress(OSError):
        os.chmod(tmp, (0o777 if tmp.is_dir() else 0o666) & ~_UMASK)
    if not (path.exists() or path.is_symlink()):
        os.replace(tmp, path)
        return
    if not directory or not path.is_dir():
        # a file target (or a file where a directory goes, with force): replace in one step
        if path.is_dir():
            _remove(path)
        os.replace(tmp, path)
        return
    if _is_empty_dir(path):
        path.rmdir()
        os.replace(tmp, path)
        return
    # force, non-empty directory: move the old one aside, put the new one in, drop the old one
    trash = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
    trash.rmdir()
    os.replace(path, trash)
    try:
        os.replace(tmp, path)
    except BaseException:
        os.replace(trash, path)
        raise
    _remove(trash)


@contextlib.contextmanager
def atomic_output(
    path: str | os.PathLike[str], force: bool = False, *, directory: bool = False
) -> Iterator[Path]:
    """Yield a temporary path to write; on a clean exit it is renamed to ``path``.

    Args:
        path: the final output (a file, or a directory when ``directory``).
        force: replace an existing output. Without it an existing file, or a non-empty
            directory, raises :class:`~vortexnav.errors.OutputExistsError` at entry (before any
            work is done) and again at the rename.
        directory: the output is a directory: the yielded temporary directory exists (empty).
            For a file output the yielded temporary file exists (empty) and may be overwritten.

    On any exception the temporary output is removed and the exception re-raised; the target is
    left untouched. The parent directory is created if needed.
    """
    path = check_output_path(path, force, directory=directory)
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix, suffix = f".{path.name}.", ".partial"
    if directory:
        tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=path.parent))
    else:
        fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=path.parent)
        os.close(fd)
        tmp = Path(name)
    try:
        yield tmp
        _install(tmp, path, force, directory)
    except BaseException:
        _remove(tmp)
        raise


def atomic_output_dir(
    path: str | os.PathLike[str], force: bool = False
) -> contextlib.AbstractContextManager[Path]:
    """:func:`atomic_output` for a directory: yields an empty temporary directory."""
    return atomic_output(path, force, directory=True)
