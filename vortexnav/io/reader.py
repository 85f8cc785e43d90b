"""Reading recordings back, with every failure turned into one :class:`RecordingError`.

A damaged file fails in several libraries (mcap, zstandard, lz4, protobuf, json, struct...); all
of them surface here as :class:`~vortexnav.errors.RecordingError` (a ``VortexnavError`` and an
``OSError``) whose one-line message names the file.

A recording whose writer died before finishing has no summary section. By default that is an
error ("truncated"); with ``allow_truncated=True`` the file is read front to back with a
non-seeking reader in file order, and every complete chunk is recovered (DESIGN.md, "Facts").
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Message, Metadata, Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from vortexnav.errors import RecordingError
from vortexnav.io.images import decode_jpeg

log = logging.getLogger(__name__)

__all__ = ["MCAP_MAGIC", "Recording", "decode_jpeg", "file_sha256"]

MCAP_MAGIC = b"\x89MCAP0\r\n"


class _JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Any:
        if message_encoding == "json":
            return json.loads
        return None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


@contextlib.contextmanager
def _wrapped(path: Path, what: str) -> Iterator[None]:
    """Turn any exception raised while reading ``path`` into a one-line RecordingError."""
    try:
        yield
    except RecordingError:
        raise
    except Exception as exc:
        raise RecordingError(
            f"recording {path}: {what} failed ({type(exc).__name__}: {_one_line(exc)})"
        ) from exc


class Recording:
    """A finished (or, with ``allow_truncated``, a crashed) MCAP recording.

    Opening validates the file: missing, not an MCAP, or without summary (truncated) raise
    :class:`RecordingError`. The file is reopened for each query, so iterators may interleave.

    Attributes:
        path: the file.
        truncated: True when the summary is missing (only with ``allow_truncated``).
        topics: topic -> schema name ("" for a schema-less channel), in channel order.
        metadata: metadata record name -> {key: value}.
    """

    def __init__(self, path: str | os.PathLike[str], *, allow_truncated: bool = False) -> None:
        self.path = Path(path)
        self.allow_truncated = allow_truncated
        if not self.path.exists():
            raise RecordingError(f"recording {self.path} does not exist")
        if self.path.is_dir():
            raise RecordingError(f"recording {self.path} is a directory, not an MCAP file")
        with _wrapped(self.path, "opening"), open(self.path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise RecordingError(f"recording {self.path} is not an MCAP file (bad magic bytes)")
        self.truncated = False
        self._counts: dict[str, int] = {}
        self._time_range: tuple[int, int] | None = None
        summary, problem = self._summary()
        if summary is None:
            if not allow_truncated:
                log.debug("recording %s: no summary section: %s", self.path, problem)
                raise RecordingError(
                    f"recording {self.path} is truncated or damaged (no readable summary "
                    "section; was its writer killed?)"
                )
            self.truncated = True
            self._scan_truncated()
        else:
            self.topics = {
                ch.topic: (summary.schemas[ch.schema_id].name if ch.schema_id else "")
                for ch in summary.channels.values()
            }
            by_id = {cid: ch.topic for cid, ch in summary.channels.items()}
            stats = summary.statistics
            if stats is not None:
                for cid, n in stats.channel_message_counts.items():
                    topic = by_id.get(cid)
                    if topic is not None:
                        self._counts[topic] = self._counts.get(topic, 0) + n
                if stats.message_count:
                    self._time_range = (stats.message_start_time, stats.message_end_time)
            else:  # a valid MCAP without statistics: count from the chunk indexes' messages
                self._counts = Counter(t for t, _, _ in self._iter(None, decode=False))
            with _wrapped(self.path, "reading metadata"), open(self.path, "rb") as f:
                self.metadata = {
                    rec.name: dict(rec.metadata) for rec in SeekingReader(f).iter_metadata()
                }

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, allow_truncated: bool = False) -> Recording:
        return cls(path, allow_truncated=allow_truncated)

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def __repr__(self) -> str:
        state = ", truncated" if self.truncated else ""
        return f"Recording({str(self.path)!r}, {len(self.topics)} topics{state})"

    # ------------------------------------------------------------------ opening

    def _summary(self) -> tuple[Any, str]:
        """(summary or None, why it is missing)."""
        with _wrapped(self.path, "reading the header"), open(self.path, "rb") as f:
            SeekingReader(f).get_header()
        try:
            with open(self.path, "rb") as f:
                summary = SeekingReader(f).get_summary()
        except Exception as exc:
            return None, f"{type(exc).__name__}: {_one_line(exc)}"
        return summary, ""

    def _records(self) -> Iterator[Any]:
        """Records of a truncated file in file order, stopping quietly where the damage starts."""
        with open(self.path, "rb") as f:
            reader = NonSeekingReader(f)
            it = iter(reader._stream_reader.records)
            while True:
                try:
                    record = next(it)
                except StopIteration:
                    return
                except Exception:  # the incomplete tail: end of what can be recovered
                    return
                yield record

    def _scan_truncated(self) -> None:
        schemas: dict[int, str] = {}
        channels: dict[int, str] = {}
        self.topics = {}
        self.metadata = {}
        start = end = None
        for rec in self._records():
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = rec.topic
                self.topics.setdefault(rec.topic, schemas.get(rec.schema_id, ""))
            elif isinstance(rec, Metadata):
                self.metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Message):
                topic = channels.get(rec.channel_id)
                if topic is not None:
                    self._counts[topic] = self._counts.get(topic, 0) + 1
                    start = rec.log_time if start is None else min(start, rec.log_time)
                    end = rec.log_time if end is None else max(end, rec.log_time)
        if start is not None and end is not None:
            self._time_range = (start, end)

    # ------------------------------------------------------------------ queries

    @property
    def time_range_ns(self) -> tuple[int, int] | None:
        """(first, last) log time over all messages [ns], None when there are none."""
        return self._time_range

    def message_count(self, topic: str) -> int:
        """Number of messages on ``topic`` (0 for an absent topic)."""
        return int(self._counts.get(topic, 0))

    def require_topics(self, topics: Iterable[str]) -> None:
        """Raise :class:`RecordingError` naming every topic of ``topics`` the file lacks."""
        topics = [topics] if isinstance(topics, str) else list(topics)
        missing = [t for t in topics if t not in self.topics]
        if missing:
            raise RecordingError(
                f"recording {self.path} lacks topic(s) {', '.join(missing)} "
                f"(it has {', '.join(self.topics) or 'none'})"
            )

    def require_stage(self, *stages: str) -> dict[str, str]:
        """The ``vortexnav`` metadata record, checked to be of one of ``stages`` ("teach",
        "replay"); :class:`RecordingError` naming the file and the field otherwise."""
        meta = self.metadata.get("vortexnav")
        if meta is None:
            raise RecordingError(
                f"recording {self.path}: no 'vortexnav' metadata record (not made by vortexnav)"
            )
        stage = meta.get("stage")
        if stage not in stages:
            raise RecordingError(
                f"recording {self.path}: metadata vortexnav.stage is {stage!r}, expected a "
                f"{' or '.join(repr(s) for s in stages)} recording"
            )
        return meta

    def check_times(self, topics: Iterable[str]) -> None:
        """Raise :class:`RecordingError` unless, on each of ``topics``, the messages' log times
        strictly increase in file order (in the order they were written): a recording with
        reversed, shuffled or repeated timestamps is refused rather than read in a wrong order
        or with frames merged."""
        wanted = [topics] if isinstance(topics, str) else list(topics)
        self.require_topics(wanted)
        last: dict[str, int] = {}
        with _wrapped(self.path, "checking message times"):
            for topic, t in self._times_in_file_order(wanted):
                prev = last.get(topic)
                if prev is not None and t <= prev:
                    how = "repeats" if t == prev else "goes back"
                    raise RecordingError(
                        f"recording {self.path}: {topic}: log time {how} ({t} ns after "
                        f"{prev} ns); times must strictly increase"
                    )
                last[topic] = t

    def _times_in_file_order(self, topics: list[str]) -> Iterator[tuple[str, int]]:
        if self.truncated:
            for topic, t, _ in self._iter_truncated(topics, False, None):
                yield topic, t
            return
        with open(self.path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=True)
            for _, channel, message in reader.iter_messages(topics=topics, log_time_order=False):
                yield channel.topic, int(message.log_time)

    def _iter(self, topics: list[str] | None, *, decode: bool) -> Iterator[tuple[str, int, Any]]:
        factories = [ProtobufDecoderFactory(), Ros2DecoderFactory(), _JsonDecoderFactory()]
        decoders: dict[int, Any] = {}

        def decode_one(schema: Schema | None, channel: Any, data: bytes) -> Any:
            fn = decoders.get(channel.id)
            if fn is None:
                for factory in factories:
                    fn = factory.decoder_for(channel.message_encoding, schema)
                    if fn is not None:
                        break
                else:
                    raise RecordingError(
                        f"recording {self.path}: no decoder for topic {channel.topic} "
                        f"(encoding {channel.message_encoding!r})"
                    )
                decoders[channel.id] = fn
            return fn(data)

        if self.truncated:
            yield from self._iter_truncated(topics, decode, decode_one)
            return
        with open(self.path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=True)
            summary = reader.get_summary()
            iter_channel_messages = _chunk_scan()
            if iter_channel_messages and summary is not None and summary.chunk_indexes:
                # the same messages in the same order as iter_messages, without an object per
                # record of every topic (vortexnav.io.mcap_read_fast)
                channels = summary.channels
                ids = {c for c, ch in channels.items() if topics is None or ch.topic in topics}
                for cid, t, payload in iter_channel_messages(f, summary, ids):
                    channel = channels[cid]
                    if decode:
                        schema = summary.schemas[channel.schema_id] if channel.schema_id else None
                        payload = decode_one(schema, channel, payload)
                    yield channel.topic, t, payload
                return
            for schema, channel, message in reader.iter_messages(topics=topics):
                data = decode_one(schema, channel, message.data) if decode else message.data
                yield channel.topic, int(message.log_time), data

    def _iter_truncated(
        self, topics: list[str] | None, decode: bool, decode_one: Any
    ) -> Iterator[tuple[str, int, Any]]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Any] = {}
        wanted = None if topics is None else set(topics)
        for rec in self._records():
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                channel = channels.get(rec.channel_id)
                if channel is None or (wanted is not None and channel.topic not in wanted):
                    continue
                schema = schemas.get(channel.schema_id)
                data = decode_one(schema, channel, rec.data) if decode else rec.data
                yield channel.topic, int(rec.log_time), data

    def messages(
        self, topics: Iterable[str] | str | None = None, *, decode: bool = True
    ) -> Iterator[tuple[str, int, Any]]:
        """Yield (topic, log_time_ns, message) in log-time order (file order if truncated).

        Messages are protobuf objects for protobuf channels, dicts for JSON ones and dynamic
        objects (attributes as in the .msg definition) for ROS 2 CDR ones; with
        ``decode=False``, the raw bytes. ``topics`` None means all; a requested topic the file
        lacks raises :class:`RecordingError` (at the call, before iterating).
        """
        if topics is None:
            wanted = None
        else:
            wanted = [topics] if isinstance(topics, str) else list(topics)
            self.require_topics(wanted)
        return self._messages(wanted, decode)

    def _messages(self, wanted: list[str] | None, decode: bool) -> Iterator[tuple[str, int, Any]]:
        with _wrapped(self.path, "reading messages"):
            yield from self._iter(wanted, decode=decode)

    def images(self, topic: str = "/camera/image") -> Iterator[tuple[int, np.ndarray]]:
        """Yield (log_time_ns, (H, W, 3) uint8 RGB) of a CompressedImage topic."""
        for _, t, msg in self.messages([topic]):
            with _wrapped(self.path, f"decoding an image of {topic} at {t} ns"):
                yield t, decode_jpeg(msg.data)

    def control_frame(self, topic: str = "/control") -> pd.DataFrame:
        """The JSON control topic as a DataFrame: one row per message, ``t_ns`` then the fields."""
        if topic not in self.topics:
            raise RecordingError(f"recording {self.path} has no {topic} topic")
        rows: list[dict[str, Any]] = []
        times: list[int] = []
        for _, t, msg in self.messages([topic]):
            if not isinstance(msg, dict):
                raise RecordingError(f"recording {self.path}: {topic} is not a JSON object topic")
            rows.append(msg)
            times.append(t)
        columns: list[str] = []
        for row in rows[:1]:
            columns = list(row)
        df = pd.DataFrame.from_records(rows, columns=columns or None)
        df.insert(0, "t_ns", np.asarray(times, dtype=np.int64))
        return df


def _chunk_scan() -> Any:
    """:func:`vortexnav.io.mcap_read_fast.iter_channel_messages`, or None where this
    mcap-python lacks the chunk reader it calls (``mcap.stream_reader.get_chunk_data_stream``,
    not part of mcap's documented API): then mcap's own ``iter_messages`` reads, more slowly."""
    try:
        from vortexnav.io.mcap_read_fast import iter_channel_messages
    except ImportError as err:
        log.debug("the chunk scan is not available (%s): mcap's reader reads", err)
        return None
    return iter_channel_messages


def file_sha256(path: str | os.PathLike[str], *, chunk_size: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, read in chunks, as lowercase hex."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while block := f.read(chunk_size):
                h.update(block)
    except OSError as exc:
        raise RecordingError(f"cannot read {path}: {exc.strerror or exc}") from exc
    return h.hexdigest()


def recording_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a recording: :func:`file_sha256` of a file; of a directory (a ROS 2 bag),
    the SHA-256 of its files' lines ``<name relative to it>\\0<file_sha256>\\n`` in name order
    (every regular file under it), so a bag's digest changes with any of its files."""
    path = Path(path)
    if not path.is_dir():
        return file_sha256(path)
    h = hashlib.sha256()
    for file in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(f"{file.relative_to(path).as_posix()}\0{file_sha256(file)}\n".encode())
    return h.hexdigest()
