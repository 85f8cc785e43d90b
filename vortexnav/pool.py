"""Process pools for the sweeps and the reproduction: safe from a script without
``if __name__ == "__main__"``, and cheap to start where that is safe.

Two start methods:

- **fork** (:class:`WorkerPool` where :func:`fork_is_safe`): each worker is a copy of this
  process, so it starts with every module the parent has imported (the sweep engine, numpy,
  pandas, cv2, mcap: ~0.5 s of CPU a worker with 'spawn'). It is used only when it is safe: on
  Linux, with no other Python thread in this process (a fork copies no thread, so a lock held by
  one would stay held in the child) and no pybullet client connected here (a forked child would
  hold a copy of the parent's physics servers). numpy's BLAS pool is fork-aware. OpenCV's is
  not once it has run: a child forked while its worker threads exist waits for them forever at
  its first ``cv2.setNumThreads`` (a sweep's worker runs OpenCV on one thread:
  :func:`vortexnav.sweep.worker.one_opencv_thread`). So the workers are forked with the
  parent's OpenCV on one thread (its pool stopped), and its thread count is restored after
  (:func:`_opencv_stopped`). A forked worker runs nothing of the caller's main module and
  inherits its logging configuration.
- **spawn** (:class:`SpawnPool`, and :class:`WorkerPool` elsewhere): each worker is a fresh
  interpreter that imports what its tasks need. 'spawn' starts a worker by importing the
  caller's main module again, as ``__mp_main__``: a script that calls
  :func:`vortexnav.pipeline.reproduce.reproduce` or :func:`vortexnav.sweep.run.run_sweep` at its
  top level, without the guard, would then run its whole body again in every worker, and the
  workers' own pools fail ("bootstrapping phase"). Our tasks are functions of the vortexnav
  package, never of the caller's main module, so the workers do not need it: while a worker is
  being spawned (inside ``submit``, where ProcessPoolExecutor starts its workers on demand), the
  main module's ``__file__`` and ``__spec__`` are hidden, so multiprocessing has no main module to
  re-import. They are restored at once.

A task defined in the caller's ``__main__`` cannot be sent to a spawned pool (it fails to
unpickle in the worker); use a plain ProcessPoolExecutor for that. Results do not depend on the
start method: every run seeds its own RNG and opens its own simulator (tests compare both).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import sys
import threading
from collections.abc import Iterator

_MISSING = object()
_LOCK = threading.Lock()
START_METHODS = ("fork", "spawn")
_MAX_PYBULLET_CLIENTS = 1024  # pybullet's MAX_PHYSICS_CLIENTS: client ids are 0..1023


@contextlib.contextmanager
def _main_hidden() -> Iterator[None]:
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    with _LOCK:
        saved = {k: main.__dict__.get(k, _MISSING) for k in ("__file__", "__spec__")}
        main.__dict__.pop("__file__", None)
        main.__dict__["__spec__"] = None
        try:
            yield
        finally:
            for key, value in saved.items():
                if value is _MISSING:
                    main.__dict__.pop(key, None)
                else:
                    main.__dict__[key] = value


@contextlib.contextmanager
def _opencv_stopped() -> Iterator[None]:
    """OpenCV on one thread (its worker threads stopped) while the block forks, when this
    process has loaded it; its thread count restored after."""
    cv2 = sys.modules.get("cv2")
    threads = cv2.getNumThreads() if cv2 is not None else 1
    if threads > 1:
        cv2.setNumThreads(1)
    try:
        yield
    finally:
        if threads > 1:
            cv2.setNumThreads(threads)


def pybullet_connected() -> bool:
    """True when this process has a pybullet client connected (False when pybullet was never
    imported: then it has none)."""
    p = sys.modules.get("pybullet")
    if p is None:
        return False
    return any(p.isConnected(physicsClientId=i) for i in range(_MAX_PYBULLET_CLIENTS))


def fork_is_safe() -> str:
    """Why workers may not be forked from this process, "" when they may: Linux only (macOS's
    system libraries are not fork-safe), this process runs one thread, it is not itself a pool
    worker, and it has no pybullet client connected."""
    if not sys.platform.startswith("linux") or "fork" not in mp.get_all_start_methods():
        return f"no safe fork on {sys.platform}"
    if threading.active_count() != 1:
        return f"{threading.active_count()} threads are running"
    if mp.parent_process() is not None:
        return "this process is a pool worker"
    if pybullet_connected():
        return "a pybullet client is connected in this process"
    return ""


class SpawnPool(cf.ProcessPoolExecutor):
    """``ProcessPoolExecutor`` on 'spawn' whose workers never re-import the caller's main."""

    start_method = "spawn"

    def __init__(self, max_workers: int | None = None) -> None:
        super().__init__(max_workers, mp_context=mp.get_context("spawn"))

    def submit(self, fn, /, *args, **kwargs):
        with _main_hidden():
            return super().submit(fn, *args, **kwargs)


class WorkerPool(SpawnPool):
    """``ProcessPoolExecutor`` whose workers are forked from this process where
    :func:`fork_is_safe`, else spawned as by :class:`SpawnPool`.

    ``start_method``: None (choose as above), "spawn", or "fork" (a ConfigError where it is
    not safe). The method chosen is the attribute ``start_method``, the reason for 'spawn'
    ``spawn_reason``. With 'fork', every worker is started here, at once (before the pool's
    manager thread exists): none waits for the others' start.
    """

    def __init__(self, max_workers: int | None = None, start_method: str | None = None) -> None:
        from vortexnav.errors import ConfigError

        if start_method not in (None, *START_METHODS):
            raise ConfigError(
                f"start method: expected one of {', '.join(START_METHODS)}, got {start_method!r}"
            )
        why = fork_is_safe() if start_method != "spawn" else "asked for"
        if start_method == "fork" and why:
            raise ConfigError(f"start method fork: not safe here ({why})")
        self.spawn_reason = why
        self.start_method = "spawn" if why else "fork"
        cf.ProcessPoolExecutor.__init__(
            self, max_workers, mp_context=mp.get_context(self.start_method)
        )
        if self.start_method == "fork":
            # ProcessPoolExecutor forks all its workers at the first submit, before its manager
            # thread; starting them now lets them begin while the caller still plans its tasks
            start = getattr(self, "_start_executor_manager_thread", None)
            if start is not None:
                with _opencv_stopped():
                    start()

    def submit(self, fn, /, *args, **kwargs):
        if self.start_method == "fork":
            return cf.ProcessPoolExecutor.submit(self, fn, *args, **kwargs)
        return super().submit(fn, *args, **kwargs)
