"""Messages of chosen channels out of an indexed MCAP file, without a Python object per record.

mcap-python's ``SeekingReader.iter_messages`` decompresses every chunk that holds a wanted
channel and builds a record object for *every* record in it (schemas, channels, messages of
every topic) before it drops the unwanted ones, and orders the rest through a heap of wrapper
objects. Reading ``/control`` back for a run's metrics (one message in eight) spends most of its
time there (~60 ms of a sweep run's ~75 ms metrics read). :func:`iter_channel_messages` walks
each decompressed chunk with ``struct`` instead, keeps only the wanted channels' messages, and
sorts them by the key that reader's heap orders by: (log time, chunk offset, record position in
its chunk). Same chunks, decompressed and CRC-checked by mcap's own ``get_chunk_data_stream``
(``validate_crcs``), same bytes, same order
(``tests/test_reader_fast.py`` compares both on recordings of every kind).

Only for files with a summary and chunk indexes; :class:`vortexnav.io.reader.Recording` uses
mcap's own reader otherwise.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from typing import Any, BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream

_OP_MESSAGE = 0x05
_OP_CHANNEL = 0x04
_OP_SCHEMA = 0x03
_HEAD = struct.Struct("<BQ")  # opcode, record length
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time: 22 bytes


def chunks_for(summary: Any, channel_ids: set[int]) -> list[Any]:
    """The chunk indexes that may hold a message of ``channel_ids`` (mcap's own rule: a chunk
    without message indexes may hold anything)."""
    return [
        ci
        for ci in summary.chunk_indexes
        if not ci.message_index_offsets or not channel_ids.isdisjoint(ci.message_index_offsets)
    ]


def iter_channel_messages(
    f: BinaryIO, summary: Any, channel_ids: set[int], *, validate_crcs: bool = True
) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time [ns], data) of every message of ``channel_ids`` in ``f`` (an MCAP
    file with ``summary``), in log-time order, ties in file order, as
    ``SeekingReader.iter_messages(topics=...)`` yields them. A message of a channel the summary
    does not know raises KeyError, as in that reader."""
    found: list[tuple[int, int, int, int, bytes]] = []
    known = summary.channels
    for ci in chunks_for(summary, channel_ids):
        f.seek(ci.chunk_start_offset + 1 + 8)
        stream, size = get_chunk_data_stream(Chunk.read(ReadDataStream(f)), validate_crcs)
        data = stream.read(size)  # mcap's own decompression and CRC check of the chunk
        end, pos, index = len(data), 0, 0
        while pos < end:
            op, length = _HEAD.unpack_from(data, pos)
            body = pos + 9
            pos = body + length
            if pos > end:
                raise ValueError("chunk record runs past the chunk's end")
            if op == _OP_MESSAGE:
                if length < _MSG.size:
                    raise ValueError("message record shorter than its header")
                cid, _, t, _ = _MSG.unpack_from(data, body)
                if cid in channel_ids:
                    found.append((t, ci.chunk_start_offset, index, cid, data[body + 22 : pos]))
                elif cid not in known:
                    raise KeyError(cid)
            elif op not in (_OP_CHANNEL, _OP_SCHEMA):
                continue  # mcap skips unknown records without counting them
            index += 1
    found.sort(key=lambda m: m[:3])
    for t, _, _, cid, payload in found:
        yield cid, t, payload
