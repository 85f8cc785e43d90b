"""Shipped data through importlib.resources, and a process pool safe without a main guard."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from vortexnav import resources
from vortexnav.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent


def test_every_file_of_datasets_and_sweeps_is_shipped():
    files = [
        f
        for top in ("datasets", "sweeps")
        for f in (ROOT / top).rglob("*")
        if f.is_file() and "__pycache__" not in f.parts
    ]
    # data folders hold data: no Python file but the data packages' __init__.py
    code = sorted(f.relative_to(ROOT).as_posix() for f in files if f.suffix == ".py")
    assert code == ["datasets/__init__.py", "sweeps/__init__.py"]
    want = sorted(f.relative_to(ROOT).as_posix() for f in files if f.suffix != ".py")
    assert resources.list_shipped() == want
    for name in want:
        assert resources.shipped(name).read_bytes() == (ROOT / name).read_bytes()


def test_sweep_specs_point_at_shipped_files():
    for name in resources.list_shipped():
        if name.startswith("sweeps/") and name.endswith(".toml"):
            spec = resources.shipped(name)
            data = tomllib.loads(spec.read_text())
            for rel in [data["world"], *data["scenarios"]]:
                assert (spec.parent / rel).resolve().is_file(), (name, rel)


def test_resolve_prefers_a_local_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    name = "datasets/worlds/paper.toml"
    assert resources.resolve(name) == resources.shipped(name)
    assert resources.resolve("datasets/worlds/none.toml") == Path("datasets/worlds/none.toml")
    assert resources.resolve("mine.toml") == Path("mine.toml")
    local = tmp_path / name
    local.parent.mkdir(parents=True)
    local.write_text("x")
    assert resources.resolve(name) == Path(name)
    assert resources.scenario("B") == resources.shipped("datasets/scenarios/B.toml")
    with pytest.raises(ConfigError, match="no such shipped file"):
        resources.scenario("Q")
    with pytest.raises(ConfigError, match="not a shipped file name"):
        resources.shipped("datasets/../pyproject.toml")


def test_pool_from_a_script_without_main_guard(tmp_path):
    """The script's body runs once: the workers never re-import it."""
    marks = tmp_path / "marks.txt"
    script = tmp_path / "unguarded.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import math
            from vortexnav.pool import SpawnPool

            with open({str(marks)!r}, "a") as f:
                f.write("body\\n")
            with SpawnPool(2) as ex:
                print(sum(ex.map(math.sqrt, [1.0, 4.0, 9.0, 16.0])))
            """
        )
    )
    r = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "10.0"
    assert marks.read_text() == "body\n"


def test_pool_restores_the_main_module():
    from vortexnav.pool import SpawnPool

    main = sys.modules["__main__"]
    before = (main.__dict__.get("__file__"), main.__dict__.get("__spec__"))
    with SpawnPool(1) as ex:
        assert ex.submit(abs, -3).result() == 3
    assert (main.__dict__.get("__file__"), main.__dict__.get("__spec__")) == before


def test_worker_pool_forks_from_an_unguarded_script(tmp_path):
    """Forked workers (the sweeps' default where safe) never run the script's body either."""
    marks = tmp_path / "marks.txt"
    script = tmp_path / "unguarded_fork.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import math
            from vortexnav.pool import WorkerPool

            with open({str(marks)!r}, "a") as f:
                f.write("body\\n")
            with WorkerPool(2) as ex:
                print(ex.start_method, sum(ex.map(math.sqrt, [1.0, 4.0, 9.0, 16.0])))
            """
        )
    )
    r = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
    want = "fork" if sys.platform.startswith("linux") else "spawn"
    assert r.stdout.split() == [want, "10.0"]
    assert marks.read_text() == "body\n"


def test_worker_pool_spawns_where_a_fork_is_unsafe():
    import threading

    from vortexnav.pool import WorkerPool, fork_is_safe, pybullet_connected
    from vortexnav.sim._pybullet import import_pybullet

    with pytest.raises(ConfigError, match="start method"):
        WorkerPool(1, start_method="forkserver")
    with WorkerPool(1, start_method="spawn") as ex:
        assert ex.start_method == "spawn" and ex.submit(abs, -2).result() == 2
    before = fork_is_safe()  # other tests may have left a thread running: then that is why
    p = import_pybullet()
    cid = p.connect(p.DIRECT)
    try:
        assert pybullet_connected()
        assert "pybullet" in fork_is_safe() or before
        with pytest.raises(ConfigError, match="not safe"):
            WorkerPool(1, start_method="fork")
        with WorkerPool(1) as ex:
            assert ex.start_method == "spawn" and ex.spawn_reason == fork_is_safe()
    finally:
        p.disconnect(physicsClientId=cid)
    assert not pybullet_connected()
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert "threads" in fork_is_safe() or not sys.platform.startswith("linux")
        with WorkerPool(1) as ex:
            assert ex.start_method == "spawn" and ex.submit(abs, -4).result() == 4
    finally:
        stop.set()
        t.join()


FORK_AFTER_OPENCV = """
import numpy as np, cv2
from vortexnav.pool import WorkerPool
from vortexnav.sweep.worker import one_opencv_thread
img = np.zeros((1500, 1500), dtype=np.uint8)
for _ in range(3):
    cv2.GaussianBlur(img, (31, 31), 5)  # a parallel operation: OpenCV's worker threads run
threads = cv2.getNumThreads()
with WorkerPool(2, start_method="fork") as ex:
    futures = [ex.submit(one_opencv_thread) for _ in range(2)]
    assert [f.result(timeout=30) for f in futures] == [None, None]
assert cv2.getNumThreads() == threads  # restored in this process
print("ok")
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork: Linux only")
def test_workers_forked_after_opencv_ran_start():
    """A process whose OpenCV ran a parallel operation (its worker threads exist) forks sweep
    workers, which set OpenCV to one thread: they start (forked with the parent's OpenCV pool
    running, a child waits forever in ``cv2.setNumThreads``), and the parent's OpenCV keeps its
    thread count."""
    import os
    import subprocess

    if (os.cpu_count() or 1) < 2:
        pytest.skip("OpenCV runs one thread on one core")
    r = subprocess.run(
        [sys.executable, "-c", FORK_AFTER_OPENCV], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
