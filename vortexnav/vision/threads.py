"""OpenCV's thread pool, set for a block of work.

OpenCV runs many of its functions on a pool of threads, one per core by default. On the small
images of a closed loop (320 x 240) each call is a fraction of a millisecond, so waking and
joining the pool costs more than the parallel work saves, and the pool competes for the cores
with the background writer and, in a sweep, with the other workers. The replay's and the
teach drive's loops and a sweep's workers therefore run OpenCV on their own thread. The
results are the same: OpenCV's parallel loops split rows or points, and each output element
is computed as on one thread (tested on recordings: the same ``/control``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext

__all__ = ["loop_threads", "opencv_threads"]


@contextmanager
def opencv_threads(n: int = 1) -> Iterator[None]:
    """Run OpenCV on ``n`` threads inside the block (``cv2.setNumThreads``), and put back the
    count it had before at its end. Imports OpenCV."""
    import cv2

    before = cv2.getNumThreads()
    if before != n:
        cv2.setNumThreads(n)
    try:
        yield
    finally:
        if cv2.getNumThreads() != before:
            cv2.setNumThreads(before)


def loop_threads(images: bool) -> AbstractContextManager[None]:
    """For a closed loop: :func:`opencv_threads` (1) when it handles images; a null context
    when it does not (the analytic mode), which leaves OpenCV unloaded."""
    return opencv_threads(1) if images else nullcontext()
