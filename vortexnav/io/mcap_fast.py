"""mcap-python's :class:`mcap.writer.Writer` with a cheaper ``add_message``: the same bytes.

A replay writes about ten messages a step; mcap-python spends ~7 us of Python on each (a
``Message`` dataclass, six small writes into the chunk's buffer, a seek back to patch the record
length, two dictionary updates through properties). :class:`FastWriter` packs the record's
header in one ``struct.pack`` and appends it and the data to the open chunk, updating the
writer's statistics, the chunk's message index and its time range exactly as
``Writer.add_message`` does, and writes each chunk's message indexes in two packs per channel
instead of two writes per message. The file is byte-identical (``tests/test_writer_fast.py``
writes the same messages both ways and compares the files).

It reads the base class' private state (mcap-python 1.x). If a version of mcap-python lays it
out differently, :func:`fast_path_available` is False and ``add_message`` is the base class' own.
"""

from __future__ import annotations

import itertools
import struct

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

__all__ = ["FastWriter", "fast_path_available"]

_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish time
_MESSAGE = int(Opcode.MESSAGE)
_FIXED = _HEADER.size - 9  # the record's own fields before the data (22 bytes)
_INDEX_HEADER = struct.Struct("<BQHI")  # opcode, record length, channel, bytes of entries
_INDEX = int(Opcode.MESSAGE_INDEX)


class _PackedMessageIndex(MessageIndex):
    """A chunk's message index for one channel, written in two ``struct.pack`` calls instead
    of two small writes per message (the same bytes as :meth:`MessageIndex.write`)."""

    def write(self, stream) -> None:
        n = 16 * len(self.records)
        stream.write(_INDEX_HEADER.pack(_INDEX, 6 + n, self.channel_id, n))
        stream.write(struct.pack(f"<{n // 8}Q", *itertools.chain.from_iterable(self.records)))


class FastWriter(Writer):
    """:class:`mcap.writer.Writer` whose ``add_message`` writes the same record cheaper
    (module docstring); chunked writers only (the default), else the base class' method."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._fast = _layout_ok(self)

    def add_message(
        self,
        channel_id: int,
        log_time: int,
        data: bytes,
        publish_time: int,
        sequence: int = 0,
    ) -> None:
        if not self._fast:
            return super().add_message(
                channel_id=channel_id,
                log_time=log_time,
                data=data,
                publish_time=publish_time,
                sequence=sequence,
            )
        stats = self._Writer__statistics
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1

        chunk = self._Writer__chunk_builder
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        buf = chunk.record_writer._buffer
        offset = buf.tell()
        index = chunk.message_indices.get(channel_id)
        if not index:
            index = chunk.message_indices[channel_id] = _PackedMessageIndex(
                channel_id=channel_id, records=[]
            )
        index.records.append((log_time, offset))
        chunk.num_messages += 1
        buf.write(
            _HEADER.pack(_MESSAGE, _FIXED + len(data), channel_id, sequence, log_time, publish_time)
        )
        buf.write(data)
        if offset + _HEADER.size + len(data) > self._Writer__chunk_size:
            self._Writer__maybe_finalize_chunk()


def _layout_ok(writer: Writer) -> bool:
    """True when ``writer`` has the private state the fast path uses (and chunks)."""
    try:
        stats = writer._Writer__statistics
        chunk = writer._Writer__chunk_builder
        return (
            chunk is not None
            and hasattr(stats, "channel_message_counts")
            and hasattr(stats, "message_count")
            and hasattr(chunk, "message_indices")
            and hasattr(chunk, "num_messages")
            and hasattr(chunk.record_writer, "_buffer")
            and isinstance(writer._Writer__chunk_size, int)
            and callable(writer._Writer__maybe_finalize_chunk)
        )
    except AttributeError:
        return False


def fast_path_available() -> bool:
    """True when this mcap-python has the layout :class:`FastWriter` relies on."""
    import io

    return FastWriter(io.BytesIO())._fast
