"""What every recorder shares, without the MCAP library: the life cycle of its atomic output
(:class:`RecorderLifecycle`) and the check of its writer options (:func:`check_writer_options`).

:class:`vortexnav.io.writer.Recorder` writes a recording in this process;
:class:`vortexnav.io.background.BackgroundRecorder` hands the same calls to a child process,
which alone imports the writer (MCAP, the protobuf schemas, OpenCV for the JPEG images).
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Self

__all__ = ["COMPRESSIONS", "RecorderLifecycle", "check_writer_options"]

COMPRESSIONS = ("zstd", "lz4", "none")
"""The chunk compressions a recorder writes (MCAP's zstd, lz4, or none)."""


def check_writer_options(chunk_size: int, compression: str) -> None:
    """Raise ``ValueError`` for an unknown ``compression`` or a ``chunk_size`` <= 0."""
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
    if int(chunk_size) <= 0:
        raise ValueError(f"chunk_size must be > 0, got {chunk_size}")


class RecorderLifecycle:
    """What every recorder does with its life cycle, on top of its own :meth:`close` and
    ``_fail`` (which marks it closed and removes the temporary file): a context manager that
    closes on success and aborts on an exception, ``closed``, and :meth:`abort`.

    An ``OSError`` of the recording itself (a full disk: ENOSPC, EFBIG) leaves the ``with``
    block, or :meth:`close`, as the :class:`~vortexnav.errors.OutputError` of its atomic output,
    which names the recording's path (never the temporary file's)."""

    _closed: bool
    _failure: BaseException | None = None  # what the atomic output made of the error
    renders_frames: bool = False
    """True when the recorder renders the frames given to it as
    :class:`~vortexnav.io.background.DeferredFrame` (a background recorder with a renderer)."""

    def _discard(self, exc: BaseException) -> None:
        """Close the atomic output ``output`` after ``exc``: the temporary file is removed, and
        :attr:`_failure` is what the output raised for it (``exc`` itself, or an OutputError
        naming the target for an OSError about the temporary file)."""
        try:
            self._output.__exit__(type(exc), exc, exc.__traceback__)
        except BaseException as err:  # the generator re-raises exc after removing the temp file
            self._failure = err

    def _reraise(self, exc: BaseException) -> None:
        """Raise what the atomic output made of ``exc`` (see :meth:`_discard`), if not ``exc``."""
        failure = self._failure
        if failure is not None and failure is not exc:
            raise failure from None

    def close(self) -> Path:  # pragma: no cover - every recorder defines it
        raise NotImplementedError

    def _fail(self, exc: BaseException) -> None:  # pragma: no cover - likewise
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close()
        else:
            self.abort(exc)
            self._reraise(exc)

    @property
    def closed(self) -> bool:
        return self._closed

    def abort(self, exc: BaseException | None = None) -> None:
        """Discard the recording: delete the temporary file; the target is untouched."""
        if self._closed:
            return
        self._fail(exc if exc is not None else RuntimeError("recording aborted"))
