"""All-or-nothing outputs: the one place in vortexnav that writes a file or folder atomically.

Every output (recordings, databases, reports, figures, sweep tables, pictures) is written under a
temporary name next to the target and renamed when whole, so a crash, an exception, Ctrl-C or a
SIGKILL never leaves a half-written output under the target name: either the previous content
stays (or nothing), or the complete new output appears in one ``os.replace``.

Temporary names are short and of bounded length whatever the target's name, so any name the
file system takes for the target also fits its temporary: ``.<first 16 bytes of the name>~<hash
of the name>.<pid>-<random>.partial`` in the target's own folder (so the rename never crosses
file systems). A killed writer leaves its ``.partial`` behind; the next write of the same target
removes every such file whose writer process is gone (see :func:`remove_stale_partials`).

Output checks (:func:`check_output_path`), all raising a :class:`~vortexnav.errors.VortexnavError`
that names the path: an existing output needs ``force``; an output may never be one of the
inputs (nor, for a folder output, contain one), even with ``force``; its folder must be creatable
and writable, and every name in it short enough for the file system. Any ``OSError`` while
checking, creating, writing or renaming the temporary output becomes an
:class:`~vortexnav.errors.OutputError` naming the target (never its temporary name, also for an
output written inside another one's temporary folder); folders created for an output that then
fails are removed again.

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
import errno
import glob
import hashlib
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from vortexnav.errors import OutputError, OutputExistsError, VortexnavError

__all__ = [
    "atomic_output",
    "atomic_output_dir",
    "atomic_savefig",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_not_input",
    "check_output_folder",
    "check_output_path",
    "partials_of",
    "remove_stale_partials",
]

# mkstemp/mkdtemp create private (0600/0700) entries; the finished output gets the usual
# permissions of a newly created file instead (umask read once, at import)
_UMASK = os.umask(0o022)
os.umask(_UMASK)

_PARTIAL = ".partial"
_STEM_BYTES = 16  # of the target's name kept in its temporary name (the rest is a hash)
_HASH_CHARS = 10
_NAME_MAX = 255  # where the file system does not say (pathconf)
_PATH_MAX = 4096

_ACTIVE: dict[Path, Path] = {}
"""The temporary outputs being written in this process -> their targets (error messages name a
file written inside a temporary folder by the target's name)."""


def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink() and not any(path.iterdir())


def _why(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _label(path: str | os.PathLike[str]) -> Path:
    """``path`` as the user knows it: a path inside a temporary output of this process is
    shown under that output's target."""
    p = Path(path)
    for tmp, target in _ACTIVE.items():
        if p == tmp or tmp in p.parents:
            return _label(target / p.relative_to(tmp))
    return p


def _resolved(path: str | os.PathLike[str]) -> Path:
    # os.path.realpath, not Path.resolve: a symbolic link loop is left as it is (Path.resolve
    # raises RuntimeError on one); the loader or the writer then says what is wrong
    return Path(os.path.realpath(os.path.abspath(path)))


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


def _is_loop(path: Path) -> bool:
    try:
        os.stat(path)
    except OSError as err:
        return err.errno == errno.ELOOP
    return False


def _exists(path: Path) -> bool:
    """``path.exists()``, also False where a name in it is too long (that is said later)."""
    try:
        os.stat(path)
    except OSError as err:
        if err.errno in (errno.ENOENT, errno.ENOTDIR, errno.ENAMETOOLONG, errno.ELOOP):
            return False
        raise
    return True


def _existing_ancestor(path: Path) -> Path:
    """The nearest ancestor of ``path`` that exists (a folder is checked by the caller)."""
    parent = Path(os.path.abspath(path)).parent
    while not _exists(parent):
        if os.path.islink(parent):  # False too where a name is too long (said later)
            what = "a symbolic link loop" if _is_loop(parent) else "a dangling link"
            raise OutputError(f"output {_label(path)}: its folder {parent} is {what}")
        parent = parent.parent
    return parent


def _pathconf(folder: Path, name: str, default: int) -> int:
    try:
        value = os.pathconf(folder, name)
    except (OSError, ValueError):
        return default
    return value if value > 0 else default


def _check_names(path: Path, folder: Path) -> None:
    """Every name of ``path`` fits the file system of its nearest existing ``folder``."""
    absolute = Path(os.path.abspath(path))
    name_max = _pathconf(folder, "PC_NAME_MAX", _NAME_MAX)
    for part in absolute.parts[1:]:
        size = len(os.fsencode(part))
        if size > name_max:
            raise OutputError(
                f"output {_label(path)}: the name {part[:24]}... is {size} bytes long, more "
                f"than the {name_max} of a file name on this file system"
            )
    path_max = _pathconf(folder, "PC_PATH_MAX", _PATH_MAX)
    size = len(os.fsencode(str(path)))  # as given: a relative path is taken relative
    if size >= path_max:
        raise OutputError(
            f"output {_label(path)}: the path is {size} bytes long, more than the "
            f"{path_max - 1} this file system takes"
        )


def _check_parent(path: Path) -> None:
    """The nearest existing ancestor of ``path`` must be a writable folder, and every name of
    ``path`` short enough for its file system."""
    parent = _existing_ancestor(path)
    if not parent.is_dir():
        raise OutputError(f"output {_label(path)}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"output {_label(path)}: folder {parent} is not writable")
    _check_names(path, parent)


def check_output_folder(path: str | os.PathLike[str]) -> Path:
    """Check that ``path`` (a file or folder, existing or not) could be created or written: its
    nearest existing folder is writable and every name in it short enough for the file system.
    Raises :class:`OutputError` naming ``path``; returns it as a :class:`Path`."""
    path = Path(path)
    try:
        _check_parent(path)
    except OSError as err:
        if isinstance(err, VortexnavError):
            raise
        raise OutputError(f"output {_label(path)}: {_why(err)}") from None
    return path


def check_output_path(
    path: str | os.PathLike[str],
    force: bool,
    *,
    directory: bool,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Check that ``path`` may be written; returns it as a :class:`Path`.

    Raises :class:`OutputExistsError` if it exists and may not be replaced (an existing *empty*
    folder is never an obstacle to a folder output), :class:`OutputError` if it is an input, its
    folder is not writable, a name in it is too long for the file system, or the file system
    refuses to say what is there (any ``OSError``).
    """
    path = Path(path)
    try:
        return _check_output_path(path, force, directory=directory, inputs=inputs)
    except OSError as err:
        if isinstance(err, VortexnavError):
            raise
        raise OutputError(f"output {_label(path)}: {_why(err)}") from None


def _check_output_path(path: Path, force: bool, *, directory: bool, inputs: Iterable) -> Path:
    check_not_input(path, inputs, directory=directory)
    _check_parent(path)
    shown = _label(path)
    if not (path.exists() or path.is_symlink()):
        return path
    if not path.exists():  # a link to nothing, or a loop of links: --force replaces the link
        if not force:
            what = "a symbolic link loop" if _is_loop(path) else "a dangling symbolic link"
            raise OutputExistsError(f"output {shown} is {what}; use --force to replace it")
        return path
    if directory and _is_empty_dir(path):
        return path
    if directory and not path.is_dir():
        if not force:
            raise OutputExistsError(f"output {shown} exists (a file); use --force to overwrite it")
        return path
    if not force:
        what = "directory" if path.is_dir() else "file"
        raise OutputExistsError(
            f"output {shown} exists (a non-empty {what}); use --force to overwrite it"
            if directory
            else f"output {shown} exists; use --force to overwrite it"
        )
    if path.is_dir() and not directory:
        raise OutputExistsError(f"output {shown} is a directory, expected a file")
    return path


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine. A zombie (killed, not yet reaped: a killed
    pool worker whose parent died too waits for the init process, which in a container may
    never reap it) writes nothing more, so it counts as gone."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return not _is_zombie(pid)


def _is_zombie(pid: int) -> bool:
    """Whether ``pid`` is dead but not reaped (Linux ``/proc``; elsewhere: not known, False)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return False
    # the state follows the command name in parentheses, which may itself hold ')'
    state = stat[stat.rfind(b")") + 2 : stat.rfind(b")") + 3]
    return state in (b"Z", b"X")


def _stem(path: Path) -> str:
    """The start of every temporary name of ``path``: ``.<name's first bytes>~<its hash>.``,
    at most 1 + 16 + 1 + 10 + 1 bytes whatever the name."""
    raw = os.fsencode(path.name)
    head = raw[:_STEM_BYTES].decode("utf-8", "ignore").replace("~", "_")
    return f".{head}~{hashlib.sha256(raw).hexdigest()[:_HASH_CHARS]}."


def partials_of(path: str | os.PathLike[str]) -> list[Path]:
    """The temporary outputs of ``path`` in its folder (of any writer, alive or not), sorted:
    ``.<stem>~<hash>.<pid>-*.partial``, and the longer ``.<name>.*.partial`` of earlier
    versions."""
    path = Path(path)
    folder = path.parent
    if not folder.is_dir():
        return []
    found = set()
    for stem in (_stem(path), f".{path.name}."):
        pattern = os.path.join(glob.escape(str(folder)), f"{glob.escape(stem)}*{_PARTIAL}")
        found.update(Path(n) for n in glob.glob(pattern))
    return sorted(found)


def remove_stale_partials(path: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary outputs of ``path`` left by killed writers; returns what went.

    These are the temporaries of :func:`partials_of` whose writer process ``pid`` is not running
    on this machine, and older ``.<name>.*.partial`` names without a pid. Temporaries of a
    writer still running (another process writing the same target) stay.
    """
    path = Path(path)
    removed = []
    patterns = [
        re.compile(rf"^{re.escape(stem)}(\d+)-[^/]*{re.escape(_PARTIAL)}$")
        for stem in (_stem(path), f".{path.name}.")
    ]
    for p in partials_of(path):
        pid = next((int(m.group(1)) for m in (r.match(p.name) for r in patterns) if m), None)
        if pid is not None and _pid_alive(pid):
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
    if not directory or not path.is_dir() or path.is_symlink():
        # a file target (or, with force, a file or link where a directory goes): replaced in
        # one step; a directory cannot be renamed over a file, so that one goes first
        if path.is_dir() and not path.is_symlink():
            _remove(path)
        elif directory:
            path.unlink()
        os.replace(tmp, path)
        return
    if _is_empty_dir(path):
        path.rmdir()
        os.replace(tmp, path)
        return
    # force, non-empty directory: move the old one aside, put the new one in, drop the old one
    trash = Path(
        tempfile.mkdtemp(prefix=f"{_stem(path)}{os.getpid()}-", suffix=".old", dir=path.parent)
    )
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


def _make_folder(path: Path) -> list[Path]:
    """Create the folder of ``path`` if needed; returns the folders created (deepest first)."""
    created = []
    folder = Path(os.path.abspath(path)).parent
    while not _exists(folder):
        created.append(folder)
        folder = folder.parent
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        _remove_folders(created)
        raise OutputError(
            f"output {_label(path)}: cannot create its folder ({_why(err)})"
        ) from None
    return created


def _remove_folders(created: list[Path]) -> None:
    """Remove the folders an output created, deepest first, as long as they are empty."""
    for folder in created:
        try:
            folder.rmdir()
        except OSError:
            return


def _temporary(path: Path, directory: bool) -> Path:
    """Create the temporary output of ``path`` (a file, or a folder when ``directory``)."""
    prefix, suffix = f"{_stem(path)}{os.getpid()}-", _PARTIAL
    try:
        remove_stale_partials(path)
        if directory:
            return Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=path.parent))
        fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=path.parent)
        os.close(fd)
        return Path(name)
    except OSError as err:
        if isinstance(err, OutputError):
            raise
        why = _why(err)
        raise OutputError(
            f"output {_label(path)}: cannot create a temporary output ({why})"
        ) from None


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

    On any exception the temporary output is removed, and so are the folders created for it,
    and the exception re-raised (an ``OSError`` about the temporary output as
    :class:`~vortexnav.errors.OutputError` naming ``path``); the target is left untouched. The
    parent directory is created if needed, and stale temporaries of the same target are
    removed first.
    """
    path = check_output_path(path, force, directory=directory, inputs=inputs)
    created = _make_folder(path)
    try:
        tmp = _temporary(path, directory)
    except BaseException:
        _remove_folders(created)
        raise
    _ACTIVE[tmp] = path
    try:
        yield tmp
        try:
            _install(tmp, path, force, directory)
        except OSError as err:
            if isinstance(err, VortexnavError):
                raise
            raise OutputError(
                f"output {_label(path)}: cannot rename the finished output ({_why(err)})"
            ) from None
    except OSError as err:
        _remove(tmp)
        _remove_folders(created)
        if isinstance(err, VortexnavError) or not _concerns(err, tmp):
            raise
        raise OutputError(f"output {_label(path)}: cannot write ({_why(err)})") from None
    except BaseException:
        _remove(tmp)
        _remove_folders(created)
        raise
    finally:
        _ACTIVE.pop(tmp, None)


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
