"""io.atomic, the one atomic writer: output checks, stale temporaries, OS errors as OutputError."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import pytest

from vortexnav.errors import OutputError, OutputExistsError, VortexnavError
from vortexnav.io.atomic import (
    atomic_output,
    atomic_output_dir,
    atomic_write_text,
    check_output_path,
    remove_stale_partials,
)


def _dead_pid() -> int:
    """The pid of a process that has exited (and been reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_output_equal_to_an_input_is_refused_even_with_force(tmp_path):
    src = tmp_path / "world.toml"
    src.write_text("x")
    with pytest.raises(OutputError, match="also an input"):
        check_output_path(
            tmp_path / "sub" / ".." / "world.toml", True, directory=False, inputs=[src]
        )
    with pytest.raises(OutputError, match="contains the input"):
        check_output_path(tmp_path, True, directory=True, inputs=[src])
    assert src.read_text() == "x"


def test_parent_that_is_a_file_is_an_output_error(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        atomic_write_text(f / "out.txt", "y")


def test_temporary_file_errors_become_output_errors(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(OutputError, match="Permission denied") as info:
        atomic_write_text(tmp_path / "out.txt", "y")
    assert isinstance(info.value, VortexnavError) and isinstance(info.value, OSError)
    assert list(tmp_path.iterdir()) == []


def test_write_errors_inside_the_block_name_the_output(tmp_path):
    out = tmp_path / "out.bin"
    with pytest.raises(OutputError, match=r"out\.bin"), atomic_output(out) as tmp:
        raise OSError(28, "No space left on device", str(tmp))
    assert list(tmp_path.iterdir()) == []
    # an OSError about another file (an input) is not relabelled
    with pytest.raises(FileNotFoundError), atomic_output(out):
        (tmp_path / "missing-input").read_bytes()
    assert list(tmp_path.iterdir()) == []


def test_stale_partials_of_the_same_output_are_removed(tmp_path):
    dead = _dead_pid()
    stale_file = tmp_path / f".run.mcap.{dead}-abc.partial"
    stale_file.write_bytes(b"half")
    stale_old_style = tmp_path / ".run.mcap.xyz.partial"
    stale_old_style.write_bytes(b"half")
    live = tmp_path / f".run.mcap.{os.getpid()}-live.partial"  # a writer still running
    live.write_bytes(b"in progress")
    other = tmp_path / f".other.mcap.{dead}-abc.partial"  # another output's
    other.write_bytes(b"half")
    stale_dir = tmp_path / f".db.{dead}-q.partial"
    stale_dir.mkdir()
    (stale_dir / "database.json").write_text("{}")
    with atomic_output(tmp_path / "run.mcap") as tmp:
        tmp.write_bytes(b"whole")
    assert not stale_file.exists() and not stale_old_style.exists()
    assert live.exists() and other.exists()
    with atomic_output_dir(tmp_path / "db") as tmp:
        (tmp / "database.json").write_text("{}")
    assert not stale_dir.exists()
    assert remove_stale_partials(tmp_path / "run.mcap") == []
    assert (tmp_path / "run.mcap").read_bytes() == b"whole"


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="zombies are read from /proc")
def test_the_partial_of_a_killed_unreaped_writer_is_stale(tmp_path):
    # a killed pool worker whose parent died too stays a zombie until init reaps it, which in
    # a container may be never: os.kill(pid, 0) still succeeds on it
    zombie = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        while open(f"/proc/{zombie.pid}/stat", "rb").read().rsplit(b")", 1)[1][1:2] != b"Z":
            pass  # exited but not reaped (no wait yet)
        os.kill(zombie.pid, 0)  # the pid still answers
        left = tmp_path / f".run.mcap.{zombie.pid}-abc.partial"
        left.write_bytes(b"half")
        assert remove_stale_partials(tmp_path / "run.mcap") == [left]
        assert not left.exists()
    finally:
        zombie.wait()


def test_existing_output_needs_force(tmp_path):
    out = tmp_path / "a.txt"
    atomic_write_text(out, "1")
    with pytest.raises(OutputExistsError):
        atomic_write_text(out, "2", force=False)
    assert atomic_write_text(out, "3").read_text() == "3"


def test_failed_swap_of_a_directory_puts_the_old_one_back(tmp_path, monkeypatch):
    """Replacing a non-empty directory moves the old one aside first; when moving the new one
    in fails, the old one is back under its name, whole, and nothing else is left."""
    import vortexnav.io.atomic as atomic

    out = tmp_path / "db"
    out.mkdir()
    (out / "database.json").write_text("old")
    real_replace = os.replace

    def replace(src, dst):
        if str(dst) == str(out) and ".partial" in str(src):
            raise OSError(28, "No space left on device", str(dst))
        return real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    with pytest.raises(OutputError, match="cannot rename the finished output"):
        with atomic_output_dir(out, force=True) as tmp:
            (tmp / "database.json").write_text("new")
    assert (out / "database.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db"]
