"""A process pool that is safe to start from a script without ``if __name__ == "__main__"``.

The 'spawn' start method (the only safe one with pybullet: a forked child would share the
parent's physics servers and threads) starts each worker by importing the caller's main module
again, as ``__mp_main__``. A script that calls :func:`vortexnav.reproduce.reproduce` or
:func:`vortexnav.sweep.run_sweep` at its top level, without the guard, would then run its whole
body again in every worker, and the workers' own pools fail ("bootstrapping phase").

Our tasks are functions of the vortexnav package, never of the caller's main module, so the
workers do not need it: while a worker is being spawned (inside ``submit``, where
ProcessPoolExecutor starts its workers on demand), the main module's ``__file__`` and
``__spec__`` are hidden, so multiprocessing has no main module to re-import. They are restored
at once. A task defined in the caller's ``__main__`` cannot be sent to this pool (it fails to
unpickle in the worker); use a plain ProcessPoolExecutor for that.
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


class SpawnPool(cf.ProcessPoolExecutor):
    """``ProcessPoolExecutor`` on 'spawn' whose workers never re-import the caller's main."""

    def __init__(self, max_workers: int | None = None) -> None:
        super().__init__(max_workers, mp_context=mp.get_context("spawn"))

    def submit(self, fn, /, *args, **kwargs):
        with _main_hidden():
            return super().submit(fn, *args, **kwargs)
