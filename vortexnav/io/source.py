"""Recordings as a stream of camera frames, whatever program made them.

A :class:`RecordingSource` reads an MCAP file written by vortexnav, by another program with
Foxglove's protobuf schemas, or by ROS 2 (rosbag2's MCAP storage, CDR-encoded messages), and
gives :class:`SourceFrame` objects: the image (as recorded), the camera intrinsics, the range
scan and the robot pose at each camera frame, with its time. The database builder and the
recording platform of ``replay --from-recording`` consume these frames; nothing downstream
needs to know the message types.

Topics per role, by message type (ROS 2 or Foxglove schema):

- image (``--image-topic``): ``sensor_msgs/msg/Image``, ``sensor_msgs/msg/CompressedImage``,
  ``foxglove.CompressedImage``, ``foxglove.RawImage``;
- info (``--info-topic``): ``sensor_msgs/msg/CameraInfo``, ``foxglove.CameraCalibration``;
- scan (``--scan-topic``): ``sensor_msgs/msg/LaserScan``, ``foxglove.LaserScan``;
- pose (``--pose-topic``): ``nav_msgs/msg/Odometry``, ``geometry_msgs/msg/PoseStamped``,
  ``foxglove.PoseInFrame``.

Transforms: every ``tf2_msgs/msg/TFMessage`` or ``foxglove.FrameTransforms`` topic (``/tf``
and ``/tf_static`` together) is read; a frame carries, per (parent, child) edge, the latest
transform at or before it (e.g. the scanner mount, the camera pan).

A role's topic is the one named by its option; without it, the only topic of a fitting type
(in a vortexnav recording, vortexnav's own topic when several fit). A missing or ambiguous
topic is a :class:`~vortexnav.errors.RecordingError` that lists the candidates. No metadata
record is needed.

Times: a frame's ``t_ns`` is the image's header stamp (ROS 2 ``header.stamp``, Foxglove
``timestamp``), or its log time when the stamp is zero. Intrinsics are the latest calibration
at or before the frame (the first one for frames before it); scan and pose are the nearest in
time (``scan_dt_ns``/``pose_dt_ns`` say how far). Poses are planar: x, y [m] and the yaw theta
[rad] of the orientation quaternion.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vortexnav.core.camera import Intrinsics
from vortexnav.errors import RecordingError

ROLES: dict[str, tuple[str, ...]] = {
    "image": (
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/CompressedImage",
        "foxglove.CompressedImage",
        "foxglove.RawImage",
    ),
    "info": ("sensor_msgs/msg/CameraInfo", "foxglove.CameraCalibration"),
    "scan": ("sensor_msgs/msg/LaserScan", "foxglove.LaserScan"),
    "pose": ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "foxglove.PoseInFrame"),
}
OPTIONS = {r: f"--{r}-topic" for r in ROLES}
#: transform topics: every one of these types is read (``/tf`` and ``/tf_static`` together)
TF_TYPES = ("tf2_msgs/msg/TFMessage", "foxglove.FrameTransforms")
#: vortexnav's own topics, preferred in its own recordings when a role has several candidates
NATIVE_TOPICS = {
    "image": "/camera/image",
    "info": "/camera/calibration",
    "scan": "/scan",
    "pose": "/robot/pose",
}


def _type_name(schema: str) -> str:
    """``sensor_msgs/Image`` (ROS 1 style) and ``sensor_msgs/msg/Image`` are the same type."""
    parts = schema.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 and "." not in schema else schema


@dataclass(frozen=True)
class Topics:
    """The topic of each role; ``None``: detect it (see the module docstring)."""

    image: str | None = None
    info: str | None = None
    scan: str | None = None
    pose: str | None = None


@dataclass(frozen=True, eq=False)
class Scan:
    """ranges (n,) [m], ray i at ``angle_min + i * angle_increment`` [rad] about the scanner
    frame's +z from its +x; readings outside [range_min, range_max] are no return."""

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    frame_id: str

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))


@dataclass(frozen=True, eq=False)
class SourceFrame:
    """One camera frame of a recording with what was sensed around it.

    ``image``: the bytes as recorded: compressed (``encoding`` ``jpeg`` or ``png``) or raw
    pixels (``rgb8``, ``bgr8``, ``mono8``, ... with ``step`` bytes per row); use :meth:`rgb`
    for an (H, W, 3) uint8 array and :meth:`jpeg` for JPEG bytes."""

    index: int
    t_ns: int
    image: bytes
    encoding: str
    width: int
    height: int
    step: int
    intrinsics: Intrinsics | None
    scan: Scan | None
    pose: tuple[float, float, float] | None
    scan_dt_ns: int | None = None
    pose_dt_ns: int | None = None
    source: str = field(default="", repr=False)
    transforms: tuple = field(default=(), repr=False)

    def transform(self, parent: str, child: str):
        """(translation (3,), quaternion xyzw (4,)) of ``child`` in ``parent``, or None."""
        for p, c, xyz, q in self.transforms:
            if (p, c) == (parent, child):
                return xyz, q
        return None

    def rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB."""
        return decode_image(
            self.image,
            self.encoding,
            self.width,
            self.height,
            self.step,
            source=f"{self.source} frame {self.index}",
        )

    def jpeg(self, quality: int = 90) -> bytes:
        """JPEG bytes: the recorded ones when the recording holds JPEG, else encoded."""
        if self.encoding == "jpeg":
            return self.image
        import cv2

        ok, buf = cv2.imencode(".jpg", self.rgb()[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise RecordingError(f"{self.source}: cannot encode frame {self.index} as JPEG")
        return buf.tobytes()


def decode_image(
    data: bytes, encoding: str, width: int, height: int, step: int, *, source: str = "image"
) -> np.ndarray:
    """(H, W, 3) uint8 RGB from compressed bytes or raw pixels (8-bit encodings)."""
    if encoding in ("jpeg", "png"):
        from vortexnav.io.reader import decode_jpeg

        return decode_jpeg(data, source=source)
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "8uc3": 3}
    n = channels.get(encoding.lower())
    if n is None:
        raise RecordingError(
            f"{source}: image encoding {encoding!r} is not supported "
            f"(8-bit: {', '.join(channels)}, or jpeg/png)"
        )
    step = step or width * n
    buf = np.frombuffer(bytes(data), dtype=np.uint8)
    if width <= 0 or height <= 0 or step < width * n or buf.size < step * height:
        raise RecordingError(
            f"{source}: raw image of {buf.size} bytes does not hold "
            f"{width}x{height} {encoding} with {step} bytes a row"
        )
    px = buf[: step * height].reshape(height, step)[:, : width * n].reshape(height, width, n)
    enc = encoding.lower()
    if n == 1:
        return np.repeat(px, 3, axis=2)
    if enc.startswith("bgr"):
        px = px[:, :, 2::-1] if n == 3 else px[:, :, [2, 1, 0]]
    return np.ascontiguousarray(px[:, :, :3])


# ---------------------------------------------------------------- message field access


def _stamp_ns(msg: Any) -> int:
    header = getattr(msg, "header", None)
    if header is not None and hasattr(header, "stamp"):  # ROS 2
        st = header.stamp
        return int(st.sec) * 1_000_000_000 + int(st.nanosec)
    ts = getattr(msg, "timestamp", None)
    if ts is not None and hasattr(ts, "seconds"):  # Foxglove
        return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)
    return 0


def _yaw(q: Any) -> float:
    """Yaw of a quaternion (x, y, z, w) [rad]; a rotation about z alone as 2 atan2(z, w), as
    vortexnav's own recordings are read everywhere else (bit-identical key poses)."""
    if q.x == 0 and q.y == 0:
        return 2.0 * math.atan2(q.z, q.w)
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pose(kind: str, msg: Any) -> tuple[float, float, float]:
    if kind == "nav_msgs/msg/Odometry":
        p = msg.pose.pose
    else:  # geometry_msgs/msg/PoseStamped, foxglove.PoseInFrame
        p = msg.pose
    return float(p.position.x), float(p.position.y), _yaw(p.orientation)


def _intrinsics(kind: str, msg: Any) -> Intrinsics:
    k = list(msg.k) if kind == "sensor_msgs/msg/CameraInfo" else list(msg.K)
    if len(k) != 9:
        raise ValueError(f"camera matrix has {len(k)} entries, expected 9")
    return Intrinsics(
        int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5])
    )


def _scan(kind: str, msg: Any) -> Scan:
    ranges = np.asarray(msg.ranges, dtype=float)
    if kind == "sensor_msgs/msg/LaserScan":
        return Scan(
            ranges,
            float(msg.angle_min),
            float(msg.angle_increment),
            float(msg.range_min),
            float(msg.range_max),
            str(msg.header.frame_id),
        )
    n = len(ranges)
    inc = (msg.end_angle - msg.start_angle) / (n - 1) if n > 1 else 0.0
    # foxglove.LaserScan has no range limits: inf marks a ray without a hit
    return Scan(ranges, float(msg.start_angle), float(inc), 0.0, math.inf, str(msg.frame_id))


def _image(kind: str, msg: Any) -> tuple[bytes, str, int, int, int]:
    """(data, encoding, width, height, step); compressed images have size 0 until decoded."""
    if kind in ("sensor_msgs/msg/CompressedImage", "foxglove.CompressedImage"):
        fmt = str(msg.format).lower()
        data = bytes(msg.data)
        if "png" in fmt or data[:4] == b"\x89PNG":
            return data, "png", 0, 0, 0
        return data, "jpeg", 0, 0, 0
    return bytes(msg.data), str(msg.encoding), int(msg.width), int(msg.height), int(msg.step)


# ---------------------------------------------------------------- the source


def _transforms(kind: str, msg: Any) -> list[tuple[int, str, str, np.ndarray, np.ndarray]]:
    """(t_ns, parent, child, translation (3,), quaternion xyzw (4,)) of each transform."""
    out = []
    for tf in msg.transforms:
        if kind == "tf2_msgs/msg/TFMessage":
            t = _stamp_ns(tf)
            parent, child = str(tf.header.frame_id), str(tf.child_frame_id)
            tv, q = tf.transform.translation, tf.transform.rotation
        else:
            ts = tf.timestamp
            t = int(ts.seconds) * 1_000_000_000 + int(ts.nanos)
            parent, child = str(tf.parent_frame_id), str(tf.child_frame_id)
            tv, q = tf.translation, tf.rotation
        out.append((t, parent, child, np.array([tv.x, tv.y, tv.z]), np.array([q.x, q.y, q.z, q.w])))
    return out


def _nearest(times: list[int], t: int) -> int:
    i = bisect.bisect_left(times, t)
    if i == 0:
        return 0
    if i == len(times):
        return len(times) - 1
    return i if times[i] - t < t - times[i - 1] else i - 1


class RecordingSource:
    """Camera frames of one recording (see the module docstring).

    Args:
        path: the MCAP file.
        topics: the topic of each role (None: detect).
        need: the roles that must be present (the others may be absent: their frame fields are
            None).
    """

    def __init__(
        self,
        path: str | Path,
        topics: Topics | None = None,
        *,
        need: tuple[str, ...] = ("image", "info", "pose"),
    ) -> None:
        from vortexnav.io.reader import Recording

        self.path = Path(path)
        self.recording = Recording.open(path)
        types = {t: _type_name(s) for t, s in self.recording.topics.items()}
        self.native = "vortexnav" in self.recording.metadata
        chosen = topics or Topics()
        self.topics: dict[str, str | None] = {}
        self.types: dict[str, str] = {}
        for role in ROLES:
            topic = self._choose(role, getattr(chosen, role), types, required=role in need)
            self.topics[role] = topic
            if topic is not None:
                self.types[role] = types[topic]
        self.tf_topics = tuple(t for t, s in types.items() if s in TF_TYPES)
        self._tf_type = {t: types[t] for t in self.tf_topics}
        encodings = {self.recording.topics.get(t) for t in self.topics.values() if t}
        self.kind = "ros2" if any("/msg/" in _type_name(e or "") for e in encodings) else "foxglove"
        self._side: dict[str, tuple[list[int], list[Any]]] | None = None

    def _choose(self, role: str, wanted: str | None, types: dict[str, str], *, required: bool):
        fits = [t for t, s in types.items() if s in ROLES[role]]
        listing = ", ".join(f"{t} ({types[t]})" for t in fits) or "none"
        if wanted is not None:
            if wanted not in types:
                raise RecordingError(
                    f"{self.path}: {OPTIONS[role]} {wanted}: no such topic "
                    f"(topics of a fitting type: {listing})"
                )
            if types[wanted] not in ROLES[role]:
                raise RecordingError(
                    f"{self.path}: {OPTIONS[role]} {wanted} is a {types[wanted]}, not one of "
                    f"{', '.join(ROLES[role])} (topics of a fitting type: {listing})"
                )
            return wanted
        if len(fits) == 1:
            return fits[0]
        if len(fits) > 1 and self.native and NATIVE_TOPICS[role] in fits:
            return NATIVE_TOPICS[role]
        if len(fits) > 1:
            raise RecordingError(
                f"{self.path}: several {role} topics, choose one with {OPTIONS[role]}: {listing}"
            )
        if required:
            every = ", ".join(f"{t} ({s})" for t, s in types.items()) or "none"
            raise RecordingError(
                f"{self.path}: no {role} topic (a {' or '.join(ROLES[role])}); pick one with "
                f"{OPTIONS[role]} (topics in the file: {every})"
            )
        return None

    def __repr__(self) -> str:
        return f"RecordingSource({str(self.path)!r}, {self.kind}, {self.topics})"

    @property
    def n_frames(self) -> int:
        return self.recording.message_count(self.topics["image"])

    def _messages(self, role: str) -> Iterator[tuple[int, Any]]:
        """(t_ns, decoded message) of a role's topic: header stamp, else log time."""
        for _, log_ns, msg in self.recording.messages([self.topics[role]]):
            stamp = _stamp_ns(msg)
            yield (stamp if stamp > 0 else log_ns), msg

    def _read_side(self) -> dict[str, tuple[list[int], list[Any]]]:
        """Calibrations, scans and poses, sorted by time (small: read once, kept)."""
        if self._side is None:
            convert = {"info": _intrinsics, "scan": _scan, "pose": _pose}
            side = {}
            for role, fn in convert.items():
                if self.topics[role] is None:
                    continue
                kind = self.types[role]
                items = []
                for t, msg in self._messages(role):
                    try:
                        items.append((t, fn(kind, msg)))
                    except (AttributeError, TypeError, ValueError) as err:
                        raise RecordingError(
                            f"{self.path}: {self.topics[role]} at t_ns={t}: not a valid "
                            f"{kind} ({err})"
                        ) from None
                items.sort(key=lambda x: x[0])
                side[role] = ([t for t, _ in items], [v for _, v in items])
            edges: dict[tuple[str, str], list] = {}
            for topic in self.tf_topics:
                for _, log_ns, msg in self.recording.messages([topic]):
                    for t, parent, child, xyz, q in _transforms(self._tf_type[topic], msg):
                        edges.setdefault((parent, child), []).append((t or log_ns, xyz, q))
            side["tf"] = {
                edge: ([t for t, _, _ in v], [(xyz, q) for _, xyz, q in v])
                for edge, v in ((e, sorted(v, key=lambda x: x[0])) for e, v in edges.items())
            }
            self._side = side
        return self._side

    def intrinsics(self) -> Intrinsics | None:
        """The first calibration of the recording (None without an info topic)."""
        side = self._read_side()
        return side["info"][1][0] if "info" in side and side["info"][1] else None

    def frames(self) -> Iterator[SourceFrame]:
        """The camera frames in time order, with intrinsics, scan and pose joined."""
        side = self._read_side()
        for role in ("info", "pose", "scan"):
            if role in side and not side[role][0]:
                raise RecordingError(f"{self.path}: topic {self.topics[role]} has no message")
        kind = self.types["image"]
        for index, (t, msg) in enumerate(self._messages("image")):
            data, enc, w, h, step = _image(kind, msg)
            intr = scan = pose = None
            scan_dt = pose_dt = None
            if "info" in side:
                times, values = side["info"]
                i = max(0, bisect.bisect_right(times, t) - 1)
                intr = values[i]
                if enc in ("jpeg", "png"):
                    w, h = intr.width, intr.height
            if "scan" in side:
                times, values = side["scan"]
                i = _nearest(times, t)
                scan, scan_dt = values[i], times[i] - t
            if "pose" in side:
                times, values = side["pose"]
                i = _nearest(times, t)
                pose, pose_dt = values[i], times[i] - t
            tfs = []
            for (parent, child), (times, values) in side["tf"].items():
                i = bisect.bisect_right(times, t) - 1  # latest at or before the frame
                if i >= 0:
                    tfs.append((parent, child, *values[i]))
            yield SourceFrame(
                index,
                t,
                data,
                enc,
                w,
                h,
                step,
                intr,
                scan,
                pose,
                scan_dt,
                pose_dt,
                source=str(self.path),
                transforms=tuple(tfs),
            )


def open_source(
    path: str | Path,
    topics: Topics | None = None,
    *,
    need: tuple[str, ...] = ("image", "info", "pose"),
) -> RecordingSource:
    """A :class:`RecordingSource` over ``path`` (raises RecordingError, see the class)."""
    return RecordingSource(path, topics, need=need)
