"""SIGKILL teach, replay and a sweep part-way: nothing left behind looks whole, and
running the same command again gives exactly what an uninterrupted run gives."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vortexnav.errors import RecordingError
from vortexnav.io.atomic import partials_of
from vortexnav.io.reader import Recording

ROOT = Path(__file__).resolve().parent.parent
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
SCEN = ROOT / "datasets" / "scenarios"

pytestmark = pytest.mark.slow


def _cli(*args: object, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "vortexnav.cli.main", *map(str, args)],
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill reaches pool workers too
    )


def _kill_when(proc: subprocess.Popen, ready, timeout_s: float = 240.0) -> None:
    """SIGKILL the process group of ``proc`` as soon as ``ready()`` holds."""
    t0 = time.monotonic()
    while not ready():
        assert proc.poll() is None, "the command ended before it could be killed"
        assert time.monotonic() - t0 < timeout_s, "never reached the kill point"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    while _group_runs(proc.pid):  # the signal reaches the pool workers a moment later
        assert time.monotonic() - t0 < timeout_s + 30, "the killed group kept running"
        time.sleep(0.01)


def _group_runs(pgid: int) -> bool:
    """Whether a process of group ``pgid`` still runs (zombies do not; Linux ``/proc``)."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_bytes().rsplit(b")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] not in (b"Z", b"X"):
            return True
    return False


def _partials(folder: Path, name: str) -> list[Path]:
    return partials_of(folder / name)


def _big_partial(folder: Path, name: str, size: int):
    return lambda: any(p.stat().st_size > size for p in _partials(folder, name) if p.is_file())


def _killed_then_resumed(tmp_path: Path, name: str, args: list, size: int) -> Path:
    """Kill ``args`` while writing ``name``; check the leftovers; run it again to the end."""
    out = tmp_path / name
    _kill_when(_cli(*args, cwd=tmp_path), _big_partial(tmp_path, name, size))
    assert not out.exists()  # nothing under the final name
    (left,) = _partials(tmp_path, name)  # only a hidden .partial, which does not read as whole
    with pytest.raises(RecordingError, match="truncated"):
        Recording.open(left)
    done = subprocess.run(
        [sys.executable, "-m", "vortexnav.cli.main", *map(str, args)], cwd=tmp_path, timeout=600
    )
    assert done.returncode == 0
    assert _partials(tmp_path, name) == []  # the stale temporary was removed
    return out


def test_killed_teach_and_replay_resume_to_the_uninterrupted_result(tmp_path, teach_mcap, database):
    teach = _killed_then_resumed(
        tmp_path, "t.mcap", ["teach", "--world", WORLD, "--out", "t.mcap"], 300_000
    )
    assert teach.read_bytes() == teach_mcap.read_bytes()  # conftest's uninterrupted teach
    replay = ["replay", "--db", database.path, "--scenario", SCEN / "A.toml", "--max-time", "4"]
    again = _killed_then_resumed(tmp_path, "r.mcap", [*replay, "--out", "r.mcap"], 300_000)
    whole = subprocess.run(
        [sys.executable, "-m", "vortexnav.cli.main", *map(str, replay), "--out", "w.mcap"],
        cwd=tmp_path,
        timeout=600,
    )
    assert whole.returncode == 0
    assert again.read_bytes() == (tmp_path / "w.mcap").read_bytes()


def test_killed_sweep_resumes_to_the_uninterrupted_result(tmp_path, database):
    from vortexnav.sweep.run import run_sweep

    spec = tmp_path / "kill.toml"
    spec.write_text(
        f'name = "kill"\nworld = "{WORLD}"\ndb = "{database.path}"\n'
        f'scenarios = ["{SCEN / "A.toml"}", "{SCEN / "B.toml"}"]\nseeds = [0, 1]\n'
        "max_time_s = 1.5\n"
    )
    out = tmp_path / "sw"
    proc = _cli("sweep", "--spec", spec, "--out", out, "--workers", "1", cwd=tmp_path)
    _kill_when(proc, lambda: len(list(out.glob("runs/*/metrics.json"))) >= 1)
    # nothing left looks whole: no summary, and every recording under its name is complete
    assert not (out / "results.csv").exists() and not (out / "summary.md").exists()
    for mcap in out.glob("runs/*/replay.mcap"):
        Recording.open(mcap)
    finished = {p.parent.name for p in out.glob("runs/*/metrics.json")}
    assert 1 <= len(finished) < 4
    resumed = run_sweep(spec, out, workers=1, progress=False)
    cached = {r["run_id"] for r in resumed.rows if r["cached"]}
    assert cached == finished  # the finished runs were reused, the others replayed
    whole = run_sweep(spec, tmp_path / "whole", workers=1, progress=False)
    assert [r["run_id"] for r in whole.rows] == [r["run_id"] for r in resumed.rows]
    assert (out / "results.csv").read_bytes() == (tmp_path / "whole" / "results.csv").read_bytes()
    assert list(out.rglob("*.partial")) == []
