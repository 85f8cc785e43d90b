"""The background recorder: the MCAP recorder's work moved off the simulation step.

A :class:`BackgroundRecorder` has the writing methods of :class:`~vortexnav.io.writer.Recorder`
but only queues each call (its arguments, unchanged). :meth:`BackgroundRecorder.flush` (the run
logger calls it after each batch of a step) pickles the queued calls and sends them through a pipe
to a child process, which applies them in order to a :class:`Recorder` on the same temporary
file: the message building, the JPEG encoding, the JSON/protobuf serialisation and the zstd
compression run on the other core while the simulator renders the next frame. A thread would not
do: pybullet holds the GIL while it renders, so a writer thread's Python work would wait for it.

The bytes are those of :class:`Recorder`, since the same code writes them from the same calls in
the same order (tested: byte-identical files). The calls go in batches of about eight steps
(``SEND_FRAMES`` frames or ``SEND_CALLS`` calls): one pickle, one pipe write and one wake-up of
the child per batch, which is what the parent pays for the recording. What stays as it was:

- **All or nothing.** The parent owns the atomic output (a hidden ``.partial`` file with the
  parent's pid in its name, see :mod:`vortexnav.io.atomic`); the child writes that file and
  never renames it. A clean :meth:`close` waits for the child to finish the summary, then
  renames. An exception, an :meth:`abort` or the child's death removes the temporary file. If
  the parent is killed, the child reads the end of its pipe and exits without finishing the
  file, which is left as the stale ``.partial`` of a dead writer (removed by the next write
  of the same target).
- **Errors.** An error in the child (a NaN in ``/control``, a time going back on a topic) is
  raised in the parent, with its type and message, at a later :meth:`flush` or at
  :meth:`close`: a few steps after the one that caused it, never lost. Later calls raise it
  again.
- **Bounded queue.** Camera frames (uint8 arrays) travel through a ring of ``IMAGE_SLOTS``
  shared-memory slots, not through the pipe (a copy into shared memory costs a tenth of a pipe
  write); the child frees a slot once it has encoded the frame. The batches go into the pipe
  (which holds about a megabyte) without waiting: what does not fit waits in the parent, up to
  ``PENDING_BYTES``, and goes in at the next flushes. So the child's start (its imports, the
  simulator of its log images: about half a second, in which an analytic replay logs some
  megabytes) no longer stops the parent's loop. When the child falls behind by more, the parent
  waits for room in the pipe, and for a free slot.

- **Frames rendered by the child.** Given a ``renderer``, the child also makes camera frames
  itself: a :class:`DeferredFrame` passed to :meth:`BackgroundRecorder.image` carries what to
  render (for an analytic replay: the simulator's scene view), and the child renders it, once per
  ``key``, with its own simulator (:func:`vortexnav.nav.platform.log_image_renderer`). The
  simulation step then renders no image and needs no camera: the same JPEG bytes, made on the
  other core.

It needs ``fork`` and a process with one thread (:func:`background_available`); otherwise
:func:`open_recorder` gives the plain :class:`Recorder`. Pool workers (sweeps) write inline too:
two workers on two cores have no core to spare.
"""

from __future__ import annotations

import collections
import copyreg
import fcntl
import io
import mmap
import multiprocessing
import os
import pickle
import select
import signal
import struct
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from vortexnav.errors import OutputError
from vortexnav.io.atomic import atomic_output, check_output_path
from vortexnav.io.lifecycle import RecorderLifecycle, check_writer_options

if TYPE_CHECKING:
    from vortexnav.io.writer import Recorder

__all__ = ["BackgroundRecorder", "DeferredFrame", "background_available", "open_recorder"]

_CLOSE = b"close"
_PIPE_BYTES = 1 << 20  # asked for the data pipe (Linux F_SETPIPE_SZ); the default is 64 KiB
_F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)
_JOIN_S = 30.0
IMAGE_SLOTS = 24
"""Frames in flight between the parent and the child at most."""
SEND_FRAMES = 8
"""A batch goes to the child once it holds this many camera frames (eight steps of a rendered
replay: one pipe write and one wake-up of the child per eight steps instead of two per step;
the child's CPU in a replay of A, 1.26 ms a step with batches of four, 1.04 with eight or
sixteen at load 3-4: each wake-up starts with cold caches)..."""
SEND_CALLS = 96
"""... or this many calls (about eight steps of a run without images)."""
IMAGE_SLOT_BYTES = 1 << 20
"""The largest frame that goes through shared memory (larger ones are pickled)."""
PENDING_BYTES = 64 << 20
"""The batches that may wait in the parent for room in the pipe, in bytes (beyond it, the
parent waits: a child far behind bounds what a run holds in memory)."""


class _Shared(NamedTuple):
    """A frame in slot ``slot`` of the shared ring: what the pipe carries instead of it."""

    slot: int
    shape: tuple[int, ...]


class DeferredFrame(NamedTuple):
    """A camera frame for :meth:`BackgroundRecorder.image` that the child renders itself: its
    renderer maps ``view`` to the frame (an (H, W, 3) uint8 array or encoded bytes). The frames
    of one ``key`` are one image: rendered once, at the first of them, and logged again as
    those bytes (an analytic replay's image period)."""

    key: int
    view: Any


Renderer = Callable[[], Callable[[Any], Any]]
"""A recorder's ``renderer``: called once in the child, it returns the function that renders a
:class:`DeferredFrame`'s view."""


#: the Recorder methods a BackgroundRecorder forwards (all take only picklable arguments)
FORWARDED = (
    "image",
    "key_image",
    "calibration",
    "scan",
    "transforms",
    "pose",
    "grid",
    "scene",
    "vortex",
    "control",
    "json",
    "metadata",
    "attachment",
    "write_proto",
)


def _array(data: bytes, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    """The child's copy of a pickled array (read-only: the recorder only reads it)."""
    return np.frombuffer(data, dtype).reshape(shape)


def _reduce_array(a: np.ndarray):
    if a.dtype.hasobject or a.dtype.fields is not None:
        return a.__reduce__()
    return _array, (a.tobytes(), a.dtype.str, a.shape)


class _BatchPickler(pickle.Pickler):
    """A pickler whose arrays travel as their bytes, dtype and shape: half the time of
    numpy's own reduction for the small arrays of a step (a scan, a grid, the transforms)."""

    dispatch_table = copyreg.dispatch_table.copy()
    dispatch_table[np.ndarray] = _reduce_array


def _dumps(batch: list) -> bytes:
    buf = io.BytesIO()
    _BatchPickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(batch)
    return buf.getvalue()


def background_available() -> bool:
    """True when a child writer can be forked safely: ``fork`` exists, this process runs one
    thread (a fork copies no other thread, so their locks could stay held in the child), and it
    is not itself a pool worker (``multiprocessing`` child or daemon)."""
    return (
        "fork" in multiprocessing.get_all_start_methods()
        and threading.active_count() == 1
        and multiprocessing.parent_process() is None
        and not multiprocessing.current_process().daemon
    )


def open_recorder(
    path: str | os.PathLike[str],
    *,
    background: bool | None = None,
    sinks: Any = (),
    renderer: Renderer | None = None,
    **kwargs: Any,
) -> Recorder | BackgroundRecorder:
    """A :class:`BackgroundRecorder` when ``background`` (None: when
    :func:`background_available` and there are no ``sinks``), else a :class:`Recorder`.

    ``sinks`` (live viewers) need the messages in this process: they force the plain recorder.
    ``background=True`` where it is not available also gives the plain recorder. ``renderer``:
    the background recorder's (see :class:`BackgroundRecorder`); the plain recorder has none,
    so check the recorder's ``renders_frames`` before passing a :class:`DeferredFrame`.
    """
    use = background_available() if background is None else bool(background)
    if use and not sinks and background_available():
        return BackgroundRecorder(path, renderer=renderer, **kwargs)
    from vortexnav.io.writer import Recorder

    return Recorder(path, sinks=sinks, **kwargs)


class BackgroundRecorder(RecorderLifecycle):
    """A :class:`~vortexnav.io.writer.Recorder` writing from a child process (module docstring).

    Args: as :class:`Recorder` (``path``, ``force``, ``chunk_size``, ``compression``,
    ``inputs``); no ``sinks``. ``renderer``: called in the child when it starts, it returns the
    function that renders each :class:`DeferredFrame` given to :meth:`image` (module
    docstring); None: frames are given as arrays or bytes only. Use as a context manager, or
    call :meth:`close`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        force: bool = False,
        chunk_size: int = 256 * 1024,
        compression: str = "zstd",
        inputs: Iterable[str | os.PathLike[str]] = (),
        renderer: Renderer | None = None,
    ) -> None:
        check_writer_options(chunk_size, compression)
        self.renders_frames = renderer is not None
        self.path = check_output_path(path, force, directory=False, inputs=inputs)
        self._output = atomic_output(self.path, force, inputs=inputs)
        self.tmp_path: Path = self._output.__enter__()
        self._closed = False
        self._error: BaseException | None = None
        self._batch: list[tuple[str, tuple, dict]] = []
        self._batch_frames = 0
        self._proc = None
        self._next_slot = 0
        self._pending: collections.deque[memoryview] = collections.deque()  # framed, unsent
        self._pending_bytes = 0
        try:
            ctx = multiprocessing.get_context("fork")
            self._ring = mmap.mmap(-1, IMAGE_SLOTS * IMAGE_SLOT_BYTES)  # shared with the child
            self._free = ctx.Semaphore(IMAGE_SLOTS)
            child_data, self._data = ctx.Pipe(duplex=False)
            self._replies, child_replies = ctx.Pipe(duplex=False)
            try:
                fcntl.fcntl(self._data.fileno(), _F_SETPIPE_SZ, _PIPE_BYTES)
            except OSError:  # above the system's pipe-max-size: keep the default
                pass
            self._proc = ctx.Process(
                target=_serve,
                args=(child_data, child_replies, (self._data, self._replies)),
                kwargs={
                    "ring": self._ring,
                    "free": self._free,
                    "path": self.tmp_path,
                    "chunk_size": int(chunk_size),
                    "compression": compression,
                    "renderer": renderer,
                },
                name=f"vortexnav-recorder {self.path.name}",
                daemon=True,
            )
            self._proc.start()
            self._poller = select.poll()  # a cheap "has the child said something?"
            self._poller.register(self._replies.fileno(), select.POLLIN)
            os.set_blocking(self._data.fileno(), False)  # a full pipe: the rest waits here
            child_data.close()
            child_replies.close()
        except BaseException as exc:
            self._fail(exc)
            raise

    # ------------------------------------------------------------------ life cycle

    def flush(self) -> None:
        """The end of a batch of calls (the run logger calls it after each batch of a step):
        send the queued calls to the child once they hold ``SEND_FRAMES`` frames or
        ``SEND_CALLS`` calls, and raise the child's error, if it has sent one."""
        self._check_open()
        if self._batch_frames >= SEND_FRAMES or len(self._batch) >= SEND_CALLS:
            self._send_batch()
        elif self._pending:
            self._pump()

    def _send_batch(self) -> None:
        """Send every queued call to the child now (after raising its error, if any)."""
        if self._poller.poll(0):
            self._take_reply()
        if self._batch:
            data = _dumps(self._batch)
            self._batch = []
            self._batch_frames = 0
            self._send(data)

    def close(self) -> Path:
        """Flush, let the child write the summary, and rename the temporary file to
        :attr:`path`."""
        if self._closed:
            return self.path
        try:
            self._check_open()
            self._send_batch()
            self._send(_CLOSE)
            self._drain()
            while self._take_reply() != "closed":
                pass
            self._join()
        except BaseException as exc:
            self._fail(exc)
            self._reraise(exc)
            raise
        self._closed = True
        self._output.__exit__(None, None, None)
        return self.path

    def _fail(self, exc: BaseException) -> None:
        self._closed = True
        for conn in ("_data", "_replies"):
            if hasattr(self, conn):
                getattr(self, conn).close()  # the child reads the end of its pipe and exits
        if self._proc is not None:
            self._join()
        self._discard(exc)

    def _join(self) -> None:
        assert self._proc is not None
        self._proc.join(_JOIN_S)
        if self._proc.is_alive():  # pragma: no cover - a child stuck in a write
            self._proc.kill()
            self._proc.join()

    def _check_open(self) -> None:
        if self._error is not None:
            raise self._error
        if self._closed:
            raise RuntimeError(f"recorder for {self.path} is closed")

    def _send(self, data: bytes) -> None:
        """Queue ``data`` as one message of the pipe (the framing of
        :meth:`multiprocessing.connection.Connection.send_bytes`, which the child reads) and
        write what the pipe takes now; wait for room only beyond ``PENDING_BYTES``."""
        n = len(data)
        header = struct.pack("!i", n) if n <= 0x7FFFFFFF else struct.pack("!iQ", -1, n)
        framed = memoryview(header + data)
        self._pending.append(framed)
        self._pending_bytes += len(framed)
        self._pump()
        if self._pending_bytes > PENDING_BYTES:
            self._drain()

    def _pump(self) -> None:
        """Write the waiting messages, in order, as far as the pipe takes them."""
        fd, pending = self._data.fileno(), self._pending
        try:
            while pending:
                n = os.write(fd, pending[0])
                self._pending_bytes -= n
                if n == len(pending[0]):
                    pending.popleft()
                else:
                    pending[0] = pending[0][n:]
        except BlockingIOError:  # the pipe is full: the rest at the next flush
            pass
        except OSError:  # the child is gone: its error, if it sent one, says why
            if self._replies.poll():
                self._take_reply()
            raise self._died() from None

    def _drain(self) -> None:
        """Write every waiting message, waiting for room in the pipe (and for the child)."""
        poller = select.poll()
        poller.register(self._data.fileno(), select.POLLOUT)
        while self._pending:
            self._pump()
            if self._pending and not poller.poll(1000) and not self._proc.is_alive():
                raise self._died()

    def _take_reply(self) -> str:
        try:
            status, payload = self._replies.recv()
        except (EOFError, OSError):
            raise self._died() from None
        if status == "error":
            self._error = pickle.loads(payload)
            raise self._error
        return status

    def _died(self) -> OutputError:
        self._error = OutputError(
            f"{self.path}: the recording's writer process ended unexpectedly"
            + (f" (exit code {self._proc.exitcode})" if self._proc.exitcode is not None else "")
        )
        return self._error

    def _queue(self, name: str, args: tuple, kwargs: dict) -> None:
        self._check_open()
        self._batch.append((name, args, kwargs))

    def image(self, t_ns: int, rgb: Any, **kwargs: Any) -> None:
        """Queue :meth:`Recorder.image`; an (H, W, 3) uint8 frame goes through shared memory."""
        self._check_open()
        if (
            isinstance(rgb, np.ndarray)
            and rgb.dtype == np.uint8
            and rgb.ndim == 3
            and 0 < rgb.nbytes <= IMAGE_SLOT_BYTES
        ):
            slot = self._take_slot()
            view = np.frombuffer(self._ring, np.uint8, rgb.size, slot * IMAGE_SLOT_BYTES).reshape(
                rgb.shape
            )
            view[...] = rgb
            rgb = _Shared(slot, rgb.shape)
            self._batch_frames += 1
        self._batch.append(("image", (t_ns, rgb), kwargs))

    def _take_slot(self) -> int:
        """The next slot of the ring, once the child has freed it (slots are freed in order;
        the queued frames are sent first if every slot is taken, else the child could not free
        one)."""
        if not self._free.acquire(block=False):
            self._send_batch()  # the child frees only the slots of frames it has been sent
            self._drain()
            while not self._free.acquire(timeout=1.0):
                if self._replies.poll():
                    self._take_reply()
                if not self._proc.is_alive():
                    raise self._died()
        slot = self._next_slot
        self._next_slot = (slot + 1) % IMAGE_SLOTS
        return slot


def _forwarder(name: str):
    def method(self: BackgroundRecorder, *args: Any, **kwargs: Any) -> None:
        self._queue(name, args, kwargs)

    method.__name__ = name
    method.__doc__ = f"Queue :meth:`Recorder.{name}` (written by the child at the next flush)."
    return method


for _name in FORWARDED:
    if _name in BackgroundRecorder.__dict__:  # image: its own method
        continue
    setattr(BackgroundRecorder, _name, _forwarder(_name))


# ---------------------------------------------------------------------- the child process


def _portable(exc: BaseException) -> bytes:
    """``exc`` pickled, or a RuntimeError with its type and message if it does not pickle."""
    try:
        data = pickle.dumps(exc)
        pickle.loads(data)
        return data
    except Exception:
        return pickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))


class _Frames:
    """The child's :class:`DeferredFrame` resolver: the renderer's frame of each key, rendered
    at its first frame and held for the next ones."""

    def __init__(self, renderer: Renderer | None) -> None:
        self._render = renderer() if renderer is not None else None
        self._key: int | None = None
        self._frame: Any = None

    def __call__(self, frame: DeferredFrame) -> Any:
        if self._render is None:
            raise OutputError("a deferred camera frame reached a recorder without a renderer")
        if frame.key != self._key:
            self._frame = self._render(frame.view)
            self._key = frame.key
        return self._frame


def _apply(
    rec: Recorder | None, batch: list, ring: mmap.mmap, free, frames: _Frames | None = None
) -> None:
    """Apply one batch of calls to ``rec`` (None: only free the batch's ring slots), the
    :class:`DeferredFrame` rendered by ``frames``."""
    for name, args, kwargs in batch:
        shared = args[1] if name == "image" and isinstance(args[1], _Shared) else None
        if shared is None:
            if rec is not None:
                if name == "image" and isinstance(args[1], DeferredFrame):
                    args = (args[0], frames(args[1]), *args[2:])
                getattr(rec, name)(*args, **kwargs)
            continue
        try:
            if rec is not None:
                size = int(np.prod(shared.shape))
                offset = shared.slot * IMAGE_SLOT_BYTES
                frame = np.frombuffer(ring, np.uint8, size, offset).reshape(shared.shape)
                rec.image(args[0], frame, **kwargs)  # encoded here: the slot is free after it
        finally:
            free.release()


def _serve(
    data,
    replies,
    parent_ends,
    *,
    ring: mmap.mmap,
    free,
    path: Path,
    chunk_size: int,
    compression: str,
    renderer: Renderer | None = None,
) -> None:
    """The child: apply each received batch of calls to a Recorder on ``path``, in order (the
    deferred frames rendered by ``renderer``'s function, made here first)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    for conn in parent_ends:
        conn.close()  # else this process would hold its own pipe open and never see its end
    try:
        from vortexnav.io.writer import Recorder  # here, after the fork: the parent never needs it

        rec = Recorder._unmanaged(path, chunk_size=chunk_size, compression=compression)
        frames = _Frames(renderer)  # its simulator is built while the parent builds its own
        while True:
            buf = data.recv_bytes()
            if buf == _CLOSE:
                rec.close()
                replies.send(("closed", None))
                return
            _apply(rec, pickle.loads(buf), ring, free, frames)
    except EOFError:  # the parent closed the pipe (abort) or died: leave the file unfinished
        return
    except BaseException as exc:
        replies.send(("error", _portable(exc)))
    try:  # read on to the end (freeing the slots), so that the parent never blocks
        while (buf := data.recv_bytes()) != _CLOSE:
            _apply(None, pickle.loads(buf), ring, free)
    except EOFError:
        pass
