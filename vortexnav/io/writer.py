"""The MCAP recorder: Foxglove protobuf messages plus a JSON ``/control`` channel, all-or-nothing.

>>> import pathlib, tempfile, numpy as np
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run.mcap"
>>> with Recorder(out) as rec:
...     rec.metadata("vortexnav", {"seed": 1})
...     rec.pose(0, 1.0, 2.0, 0.5)
...     rec.control(0, {"step": 0, "v": 2.0}, require=())
>>> out.exists()
True

While the recorder is open the data go to a temporary hidden ``.partial`` file next to the
target; only a clean :meth:`Recorder.close` (or leaving the ``with`` block without an exception)
writes the MCAP summary and renames the file to its name. An exception inside the ``with`` block
removes the temporary file and leaves any previous target untouched.

Determinism: every byte comes from the arguments. Log and publish times are the messages' own
(simulated) timestamps, sequence numbers count per channel, attachments get ``create_time`` 0
unless given, and the header names the library versions (``vortexnav/<v>; mcap-python/<v>``),
not a date. mcap-python 1.6 itself writes no wall-clock time or random value (checked by the
tests: the same content written twice gives byte-identical files).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType
from mcap_protobuf.schema import build_file_descriptor_set

from vortexnav.io import messages as m
from vortexnav.io.atomic import atomic_output, atomic_output_dir, check_output_path
from vortexnav.io.lifecycle import COMPRESSIONS, RecorderLifecycle, check_writer_options
from vortexnav.io.mcap_fast import FastWriter as McapWriter

__all__ = ["Recorder", "atomic_output", "atomic_output_dir"]

_TYPES = (CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE)
_COMPRESSION = dict(zip(COMPRESSIONS, _TYPES, strict=True))


def _library() -> str:
    from vortexnav import __version__  # here: avoids an import cycle

    return f"vortexnav/{__version__}; {LIBRARY_IDENTIFIER}"


class Recorder(RecorderLifecycle):
    """Writes one MCAP recording. Use as a context manager, or call :meth:`close`.

    Args:
        path: the final ``.mcap`` file. Its parent directory is created.
        force: overwrite an existing ``path``; otherwise it raises
            :class:`~vortexnav.errors.OutputExistsError` (at once, and again at the rename).
        chunk_size: bytes of messages per MCAP chunk. A writer killed before :meth:`close` loses
            at most the last, incomplete chunk (see ``Recording(..., allow_truncated=True)``).
        compression: "zstd" (default), "lz4" or "none".
        inputs: files the recording must not replace (the run's inputs), even with ``force``.
        sinks: objects that get every channel and message as written (serialized bytes, same
            schemas), e.g. :class:`vortexnav.io.live.LiveSink`; they are not closed here.

    Every writing method takes ``t_ns``, the simulated time in integer nanoseconds, used as the
    message's header timestamp, log time and publish time. Times must not decrease on a topic.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        force: bool = False,
        chunk_size: int = 256 * 1024,
        compression: str = "zstd",
        inputs: Iterable[str | os.PathLike[str]] = (),
        sinks: Sequence[Any] = (),
    ) -> None:
        check_writer_options(chunk_size, compression)
        self.path = check_output_path(path, force, directory=False, inputs=inputs)
        self._output = atomic_output(self.path, force, inputs=inputs)
        self.tmp_path: Path = self._output.__enter__()
        self._start(int(chunk_size), compression, sinks)

    @classmethod
    def _unmanaged(cls, path: Path, *, chunk_size: int, compression: str) -> Recorder:
        """A recorder writing ``path`` itself, with no temporary name and no rename: for the
        child process of :class:`vortexnav.io.background.BackgroundRecorder`, whose parent owns
        the atomic output (``path`` is the parent's temporary file)."""
        rec = cls.__new__(cls)
        rec.path = rec.tmp_path = Path(path)
        rec._output = contextlib.nullcontext()
        rec._start(int(chunk_size), compression, ())
        return rec

    def _start(self, chunk_size: int, compression: str, sinks: Sequence[Any]) -> None:
        self._stream: IO[bytes] | None = None
        try:
            self._stream = open(self.tmp_path, "wb")  # closed in close()/abort()
            self._writer = McapWriter(
                self._stream, chunk_size=chunk_size, compression=_COMPRESSION[compression]
            )
            self._writer.start(profile="", library=_library())
        except BaseException as exc:
            self._fail(exc)
            self._reraise(exc)
            raise
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}  # topic -> (channel id, schema name)
        self._sequence: dict[int, int] = {}
        self._last_t: dict[str, int] = {}
        self._json_schema: dict[str, dict[str, Any]] = {}
        self._closed = False
        self._sinks = tuple(sinks)
        self._topic_of: dict[int, str] = {}
        self._schema_records: dict[int, tuple[str, str, bytes]] = {}

    # ------------------------------------------------------------------ life cycle

    def close(self) -> Path:
        """Write the summary, close, and rename the temporary file to :attr:`path`."""
        if self._closed:
            return self.path
        try:
            self._writer.finish()
            assert self._stream is not None
            self._stream.close()
        except BaseException as exc:
            self._fail(exc)
            self._reraise(exc)
            raise
        self._closed = True
        self._output.__exit__(None, None, None)
        return self.path

    def flush(self) -> None:
        """Nothing to do: every message is written when it is given (the method exists for
        :class:`~vortexnav.io.background.BackgroundRecorder`, which sends its messages in
        batches)."""
        self._check_open()

    def _fail(self, exc: BaseException) -> None:
        self._closed = True
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError:
                pass
        self._discard(exc)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"recorder for {self.path} is closed")

    # ------------------------------------------------------------------ low level

    def _time(self, topic: str, t_ns: int) -> int:
        t = m.to_ns(t_ns)
        last = self._last_t.get(topic)
        if last is not None and t < last:
            raise ValueError(f"time goes back on {topic}: {t} ns after {last} ns")
        self._last_t[topic] = t
        return t

    def _channel(self, topic: str, schema_name: str, register: Any) -> int:
        known = self._channels.get(topic)
        if known is not None:
            if known[1] != schema_name:
                raise ValueError(f"topic {topic} carries {known[1]}, cannot write a {schema_name}")
            return known[0]
        channel_id = register()
        self._channels[topic] = (channel_id, schema_name)
        self._sequence[channel_id] = 0
        self._topic_of[channel_id] = topic
        return channel_id

    def _register_schema(self, *, name: str, encoding: str, data: bytes) -> int:
        schema_id = self._writer.register_schema(name=name, encoding=encoding, data=data)
        self._schema_records[schema_id] = (name, encoding, data)
        return schema_id

    def _register_channel(self, *, topic: str, message_encoding: str, schema_id: int) -> int:
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=message_encoding, schema_id=schema_id
        )
        for sink in self._sinks:
            sink.add_channel(topic, *self._schema_records[schema_id], message_encoding)
        return channel_id

    def _add(self, channel_id: int, t: int, data: bytes) -> None:
        seq = self._sequence[channel_id]
        self._sequence[channel_id] = seq + 1
        self._writer.add_message(channel_id, t, data, t, seq)
        for sink in self._sinks:
            sink.log(self._topic_of[channel_id], t, data)

    def write_proto(self, t_ns: int, topic: str, message: Any) -> None:
        """Write any protobuf message (e.g. another Foxglove schema) on ``topic`` at ``t_ns``."""
        self._check_open()
        t = self._time(topic, t_ns)
        name = type(message).DESCRIPTOR.full_name
        known = self._channels.get(topic)
        if known is not None and known[1] == name:  # the common case: a known channel
            self._add(known[0], t, message.SerializeToString(deterministic=True))
            return

        def register() -> int:
            schema_id = self._schemas.get(name)
            if schema_id is None:
                fds = build_file_descriptor_set(type(message))
                schema_id = self._register_schema(
                    name=name, encoding="protobuf", data=fds.SerializeToString(deterministic=True)
                )
                self._schemas[name] = schema_id
            return self._register_channel(
                topic=topic, message_encoding="protobuf", schema_id=schema_id
            )

        channel_id = self._channel(topic, name, register)
        self._add(channel_id, t, message.SerializeToString(deterministic=True))

    # ------------------------------------------------------------------ topics

    def image(
        self,
        t_ns: int,
        rgb: np.ndarray | bytes,
        *,
        topic: str = "/camera/image",
        frame_id: str = "camera",
        jpeg_quality: int = 90,
        format: str = "jpeg",
    ) -> None:
        """An (H, W, 3) uint8 RGB frame as foxglove.CompressedImage (JPEG by default).

        ``rgb`` may also be already encoded JPEG/PNG bytes: they are stored unchanged.
        """
        self._check_open()
        msg = m.compressed_image(
            t_ns, rgb, frame_id=frame_id, jpeg_quality=jpeg_quality, format=format
        )
        self.write_proto(t_ns, topic, msg)

    def key_image(
        self,
        t_ns: int,
        rgb: np.ndarray | bytes,
        *,
        topic: str = "/key_image",
        frame_id: str = "camera",
        jpeg_quality: int = 90,
        format: str = "jpeg",
    ) -> None:
        """The current desired key image (RGB array or JPEG bytes), as :meth:`image`."""
        self.image(
            t_ns, rgb, topic=topic, frame_id=frame_id, jpeg_quality=jpeg_quality, format=format
        )

    def calibration(
        self,
        t_ns: int,
        *,
        width: int,
        height: int,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        topic: str = "/camera/calibration",
        frame_id: str = "camera",
    ) -> None:
        """foxglove.CameraCalibration of the undistorted pinhole camera."""
        self._check_open()
        msg = m.camera_calibration(
            t_ns, width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy, frame_id=frame_id
        )
        self.write_proto(t_ns, topic, msg)

    def scan(
        self,
        t_ns: int,
        ranges: np.ndarray,
        start_angle: float,
        end_angle: float,
        *,
        topic: str = "/scan",
        frame_id: str = "scanner",
        intensities: np.ndarray | None = None,
    ) -> None:
        """foxglove.LaserScan (inf = no hit) with an identity pose in ``frame_id``."""
        self._check_open()
        msg = m.laser_scan(
            t_ns, ranges, start_angle, end_angle, frame_id=frame_id, intensities=intensities
        )
        self.write_proto(t_ns, topic, msg)

    def transforms(
        self,
        t_ns: int,
        frames: Iterable[tuple[str, str, Sequence[float], Sequence[float]]],
        topic: str = "/tf",
    ) -> None:
        """foxglove.FrameTransforms from (parent, child, translation, quaternion_xyzw) tuples."""
        self._check_open()
        self.write_proto(t_ns, topic, m.frame_transforms(t_ns, frames))

    def pose(
        self,
        t_ns: int,
        x: float,
        y: float,
        theta: float,
        *,
        z: float = 0.0,
        topic: str = "/robot/pose",
        frame_id: str = "world",
    ) -> None:
        """foxglove.PoseInFrame of the planar pose (x, y, theta)."""
        self._check_open()
        self.write_proto(t_ns, topic, m.pose_in_frame(t_ns, x, y, theta, z=z, frame_id=frame_id))

    def grid(
        self,
        t_ns: int,
        mu: np.ndarray,
        *,
        cell_size: float,
        lateral: float,
        topic: str = "/grid",
        frame_id: str = "base_link",
    ) -> None:
        """foxglove.Grid of mu (n_z, n_x) in ``base_link``; see :func:`messages.grid`."""
        self._check_open()
        msg = m.grid(t_ns, mu, cell_size=cell_size, lateral=lateral, frame_id=frame_id)
        self.write_proto(t_ns, topic, msg)

    def scene(
        self,
        t_ns: int,
        boxes: Iterable[Sequence[Any]],
        *,
        topic: str = "/obstacles",
        frame_id: str = "world",
        labels: bool = True,
    ) -> None:
        """foxglove.SceneUpdate, one entity per (name, center_xy, size, yaw_rad[, color]) box."""
        self._check_open()
        self.write_proto(t_ns, topic, m.scene_update(t_ns, boxes, frame_id=frame_id, labels=labels))

    def vortex(
        self,
        t_ns: int,
        f: Sequence[float],
        alpha: float,
        H: float,
        *,
        topic: str = "/vortex",
        frame_id: str = "base_link",
    ) -> None:
        """The vortex heading alpha as an arrow from R (foxglove.SceneUpdate), coloured by H."""
        self._check_open()
        self.write_proto(t_ns, topic, m.vortex_update(t_ns, f, alpha, H, frame_id=frame_id))

    def control(
        self,
        t_ns: int,
        values: Mapping[str, Any],
        topic: str = "/control",
        *,
        require: Iterable[str] | None = None,
    ) -> None:
        """One JSON message of controller variables (numbers, numpy scalars or bools).

        The channel's JSON schema is typed from its first message (integer/number/boolean);
        later messages must have the same fields. NaN/inf raise ``ValueError`` (JSON cannot carry
        them). ``require`` lists fields the first message must have; by default DESIGN.md's
        :data:`~vortexnav.io.messages.CONTROL_FIELDS` on ``/control`` and none elsewhere.
        """
        self._check_open()
        values = m.control_values(values)
        schema = self._json_schema.get(topic)
        if schema is None:
            if require is None:
                require = m.CONTROL_FIELDS if topic == "/control" else ()
            needed = list(require)
            missing = [k for k in needed if k not in values]
            if missing:
                raise ValueError(f"{topic} lacks the required field(s) {', '.join(missing)}")
            schema = m.control_schema(values)
        data = m.control_encode(schema, values)
        self._write_json(topic, t_ns, schema, data)

    def _write_json(self, topic: str, t_ns: int, schema: dict[str, Any], data: bytes) -> None:
        t = self._time(topic, t_ns)
        name = schema["title"]

        def register() -> int:
            schema_id = self._register_schema(
                name=name,
                encoding="jsonschema",
                data=json.dumps(schema, separators=(",", ":")).encode(),
            )
            return self._register_channel(topic=topic, message_encoding="json", schema_id=schema_id)

        channel_id = self._channel(topic, name, register)
        self._json_schema[topic] = schema
        self._add(channel_id, t, data)

    def json(
        self,
        topic: str,
        t_ns: int,
        values: Mapping[str, Any],
        *,
        schema_name: str | None = None,
    ) -> None:
        """One JSON message on any topic (note: topic first), e.g. per-frame feature lists.

        Values may be numbers, bools, strings, numpy scalars/arrays, lists and mappings; NaN and
        inf raise ``ValueError``. The channel's JSON schema (named ``schema_name``, by default
        ``vortexnav.<topic parts>``) is typed from the first message; later messages must have
        the same top-level fields. Use :meth:`control` for ``/control``.
        """
        self._check_open()
        if not isinstance(values, Mapping) or not values:
            raise ValueError(f"{topic}: JSON message must be a non-empty mapping")
        plain = m.json_value(topic, values)
        schema = self._json_schema.get(topic)
        if schema is None:
            schema = m.json_schema(schema_name or m.default_schema_name(topic), plain)
        elif set(plain) != set(schema["properties"]):
            missing = [k for k in schema["properties"] if k not in plain]
            extra = [k for k in plain if k not in schema["properties"]]
            raise ValueError(
                f"{topic}: fields differ from the first message (missing {missing}, "
                f"unexpected {extra})"
            )
        self._write_json(topic, t_ns, schema, m.json_bytes(plain))

    def metadata(self, name: str, values: Mapping[str, Any]) -> None:
        """An MCAP metadata record; keys and values are converted to ``str``.

        Metadata records go straight to the data section, so a record written early survives a
        crash of the writer.
        """
        self._check_open()
        if not name:
            raise ValueError("metadata name must not be empty")
        self._writer.add_metadata(str(name), {str(k): str(v) for k, v in values.items()})

    def attachment(
        self,
        name: str,
        data: bytes,
        *,
        media_type: str = "application/octet-stream",
        t_ns: int = 0,
        create_time_ns: int = 0,
    ) -> None:
        """An MCAP attachment (e.g. the scenario file); times default to 0 (deterministic)."""
        self._check_open()
        self._writer.add_attachment(
            create_time=m.to_ns(create_time_ns),
            log_time=m.to_ns(t_ns),
            name=str(name),
            media_type=media_type,
            data=bytes(data),
        )
