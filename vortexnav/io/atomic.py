"""All-or-nothing outputs: the one place in vortexnav that writes a file or folder atomically.

Every output (recordings, databases, reports, figures, sweep tables, pictures) is written under a
temporary name next to the target and renamed when whole, so a crash, an exception, Ctrl-C or a
SIGKILL never leaves a half-written output under the target name: either the previous content
stays (or nothing), or the complete new output appears in one ``os.replace``.

Temporary names are ``.<target name>.<pid>-<random>.partial`` in the target's own folder (so the
rename never crosses file systems). A killed writer leaves its ``.partial`` behind; the next
write of the same target removes every such file whose writer process is gone (see
:func:`remove_stale_partials`).

Output checks (:func:`check_output_path`), all raising a :class:`~vortexnav.errors.VortexnavError`
that names the path: an existing output needs ``force``; an output may never be one of the
inputs (nor, for a folder output, contain one), even with ``force``; its folder must be creatable
and writable. Any ``OSError`` while creating, writing or renaming the temporary output becomes an
:class:`~vortexnav.errors.OutputError`.

>>> import pathlib, tempfile
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with atomic_output(d / "a.txt") as tmp:
...     _ = tmp.write_text("whole")
>>> (d / "a.txt").read_text()
'whole'
>>> atomic_write_text(d / "b.txt", "also whole").read_text()
'also whole'
"""

from __future__ import annotations

import contextlib
import glob
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from vortexnav.errors import OutputError, OutputExistsError

__all__ = [
    "atomic_output",
    "atomic_output_dir",
    "atomic_savefig",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_not_input",
    "check_output_path",
    "remove_stale_partials",
]

# mkstemp/mkdtemp create private (0600/0700) entries; the finished output gets the usual
# permissions of a newly created file instead (umask read once, at import)
_UMASK = os.umask(0o022)
os.umask(_UMASK)

_PARTIAL = ".partial"


def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink() and not any(path.iterdir())


def _why(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _resolved(path: str | os.PathLike[str]) -> Path:
    return Path(os.path.abspath(path)).resolve()


def check_not_input(
    path: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str]], *, directory: bool
) -> None:
    """Raise :class:`OutputError` if the output ``path`` is one of ``inputs`` or, for a folder
    output (which replacing would delete), contains one. ``force`` does not lift this."""
    out = _resolved(path)
    for item in inputs:
        if item is None or str(item) == "":  # e.g. a scenario built in Python has no file
            continue
        src = _resolved(item)
        if src == out:
            raise OutputError(f"output {path} is also an input; choose another --out")
        if directory and out in src.parents:
            raise OutputError(
                f"output folder {path} contains the input {item}; choose another --out"
            )


def _check_parent(path: Path) -> None:
    """The nearest existing ancestor of ``path`` must be a writable folder."""
    parent = Path(os.path.abspath(path)).parent
    while not parent.exists():
        if parent.is_symlink():
            raise OutputError(f"output {path}: its folder {parent} is a dangling link")
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"output {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"output {path}: folder {parent} is not writable")


def check_output_path(
    path: str | os.PathLike[str],
    force: bool,
    *,
    directory: bool,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Check that ``path`` may be written; returns it as a :class:`Path`.

    Raises :class:`OutputExistsError` if it exists and may not be replaced (an existing *empty*
    folder is never an obstacle to a folder output), :class:`OutputError` if it is an input or its
    folder is not writable.
    """
    path = Path(path)
    check_not_input(path, inputs, directory=directory)
    _check_parent(path)
    if not (path.exists() or path.is_symlink()):
        return path
    if directory and _is_empty_dir(path):
        return path
    if directory and not path.is_dir():
        if not force:
            raise OutputExistsError(f"output {path} exists (a file); use --force to overwrite it")
        return path
    if not force:
        what = "directory" if path.is_dir() else "file"
        raise OutputExistsError(
            f"output {path} exists (a non-empty {what}); use --force to overwrite it"
            if directory
            else f"output {path} exists; use --force to overwrite it"
        )
    if path.is_dir() and not directory:
        raise OutputExistsError(f"output {path} is a directory, expected a file")
    return path


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def remove_stale_partials(path: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary outputs of ``path`` left by killed writers; returns what went.

    These are the ``.<name>.<pid>-*.partial`` files and folders in the target's folder whose writer
    process ``pid`` is not running on this machine, and older ``.<name>.*.partial`` names without a
    pid. Temporaries of a writer still running (another process writing the same target) stay.
    """
    path = Path(path)
    folder = path.parent
    if not folder.is_dir():
        return []
    stem = glob.escape(f".{path.name}.")
    removed = []
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.(\d+)-[^/]*\{_PARTIAL}$")
    for name in glob.glob(os.path.join(glob.escape(str(folder)), f"{stem}*{_PARTIAL}")):
        p = Path(name)
        m = pattern.match(p.name)
        if m and _pid_alive(int(m.group(1))):
            continue
        _remove(p)
        removed.append(p)
    return removed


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
    prefix = f".{path.name}.{os.getpid()}-"
    trash = Path(tempfile.mkdtemp(prefix=prefix, suffix=".old", dir=path.parent))
    trash.rmdir()
    os.replace(path, trash)
    try:
        os.replace(tmp, path)
    except BaseException:
        os.replace(trash, path)
        raise
    _remove(trash)


def _concerns(err: OSError, tmp: Path) -> bool:
    """Whether an OSError raised while writing is about the temporary output (not an input)."""
    names = [n for n in (err.filename, getattr(err, "filename2", None)) if n is not None]
    if not names:
        return True
    for n in names:
        p = Path(os.fsdecode(n)) if isinstance(n, str | bytes | os.PathLike) else None
        if p is not None and (p == tmp or tmp in p.parents):
            return True
    return False


@contextlib.contextmanager
def atomic_output(
    path: str | os.PathLike[str],
    force: bool = False,
    *,
    directory: bool = False,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Iterator[Path]:
    """Yield a temporary path to write; on a clean exit it is renamed to ``path``.

    Args:
        path: the final output (a file, or a directory when ``directory``).
        force: replace an existing output. Without it an existing file, or a non-empty
            directory, raises :class:`~vortexnav.errors.OutputExistsError` at entry (before any
            work is done) and again at the rename.
        directory: the output is a directory: the yielded temporary directory exists (empty).
            For a file output the yielded temporary file exists (empty) and may be overwritten.
        inputs: files or folders the output must not be (see :func:`check_not_input`).

    On any exception the temporary output is removed and the exception re-raised (an
    ``OSError`` about the temporary output as :class:`~vortexnav.errors.OutputError`); the target
    is left untouched. The parent directory is created if needed, and stale temporaries of the
    same target are removed first.
    """
    path = check_output_path(path, force, directory=directory, inputs=inputs)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"output {path}: cannot create its folder ({_why(err)})") from None
    try:
        remove_stale_partials(path)
        prefix, suffix = f".{path.name}.{os.getpid()}-", _PARTIAL
        if directory:
            tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=path.parent))
        else:
            fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=path.parent)
            os.close(fd)
            tmp = Path(name)
    except OSError as err:
        if isinstance(err, OutputError):
            raise
        why = _why(err)
        raise OutputError(f"output {path}: cannot create a temporary output ({why})") from None
    try:
        yield tmp
        try:
            _install(tmp, path, force, directory)
        except OSError as err:
            if isinstance(err, OutputExistsError | OutputError):
                raise
            why = _why(err)
            raise OutputError(f"output {path}: cannot rename the finished output ({why})") from None
    except OSError as err:
        _remove(tmp)
        from vortexnav.errors import VortexnavError

        if isinstance(err, VortexnavError) or not _concerns(err, tmp):
            raise
        raise OutputError(f"output {path}: cannot write ({_why(err)})") from None
    except BaseException:
        _remove(tmp)
        raise


def atomic_output_dir(
    path: str | os.PathLike[str], force: bool = False, *, inputs: Iterable[Any] = ()
) -> contextlib.AbstractContextManager[Path]:
    """:func:`atomic_output` for a directory: yields an empty temporary directory."""
    return atomic_output(path, force, directory=True, inputs=inputs)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, force: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (replacing it unless ``force`` is False)."""
    with atomic_output(path, force) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, force: bool = True) -> Path:
    """Write ``text`` (UTF-8, LF line ends) to ``path`` atomically."""
    with atomic_output(path, force) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    return Path(path)


def atomic_savefig(
    fig: Any, path: str | os.PathLike[str], *, force: bool = True, **savefig_kwargs: Any
) -> Path:
    """``fig.savefig`` to ``path`` atomically; the format follows the suffix unless given."""
    path = Path(path)
    savefig_kwargs.setdefault("format", path.suffix.lstrip(".").lower() or "png")
    with atomic_output(path, force) as tmp:
        fig.savefig(tmp, **savefig_kwargs)
    return path
