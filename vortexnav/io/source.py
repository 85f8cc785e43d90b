"""Recordings as a stream of camera frames, whatever program made them.

A :class:`RecordingSource` reads a recording written by vortexnav, by another program with
Foxglove's protobuf schemas (MCAP), by ROS 2 (a bag directory with ``metadata.yaml``, split
files included, in rosbag2's ``sqlite3`` or ``mcap`` storage, or one ``.db3``/``.mcap`` storage
file) or by ROS 1 (a ``.bag`` file, or a folder of them: one recording split across them), and
gives :class:`SourceFrame` objects: the image (as
recorded), the camera intrinsics, the range scan, the robot pose and, when asked, the camera pan
at each camera frame, with its time. MCAP files are read by the fast MCAP reader
(:class:`vortexnav.io.reader.Recording`), bags by ``rosbags``
(:class:`vortexnav.io.bags.BagRecording`); which one is told by the path
(:func:`vortexnav.io.bags.open_recording`). The database builder and the recording platform of
``replay --from-recording`` consume these frames; nothing downstream needs to know the message
types or the file format.

Topics per role, by message type (ROS 1 names such as ``sensor_msgs/Image`` are the same type
as ROS 2's ``sensor_msgs/msg/Image``; Foxglove schemas):

- image (``--image-topic``): ``sensor_msgs/msg/Image``, ``sensor_msgs/msg/CompressedImage``,
  ``foxglove.CompressedImage``, ``foxglove.RawImage``;
- info (``--info-topic``): ``sensor_msgs/msg/CameraInfo``, ``foxglove.CameraCalibration``;
- scan (``--scan-topic``): ``sensor_msgs/msg/LaserScan``, ``foxglove.LaserScan``;
- pose (``--pose-topic``): ``nav_msgs/msg/Odometry``, ``geometry_msgs/msg/PoseStamped``,
  ``foxglove.PoseInFrame``;
- joint (``--joint-topic``, read only with ``pan_joint``): ``sensor_msgs/msg/JointState``.

Transforms: every ``tf2_msgs/msg/TFMessage`` or ``foxglove.FrameTransforms`` topic (``/tf``
and ``/tf_static`` together) is read; a frame carries, per (parent, child) edge, the latest
transform at or before it (e.g. the scanner mount, the camera pan).

A role's topic is the one named by its option; without it, the only topic of a fitting type
(in a vortexnav recording, vortexnav's own topic when several fit). A missing or ambiguous
topic is a :class:`~vortexnav.errors.RecordingError` that lists the candidates. No metadata
record is needed.

Times: a message's time is its header stamp (ROS ``header.stamp``, Foxglove ``timestamp``),
or its log time when the stamp is zero; a frame's ``t_ns`` is its image's. The image, pose and
joint-state times must strictly increase in the order the recording logged them; with
``reorder_stamps`` they are sorted instead (stable), and a message whose time repeats an
earlier one of its topic is dropped (both counted in a warning). Intrinsics are the latest
calibration at or before the frame (the first one for frames before it); scan and pose are the
nearest in time (``scan_dt_ns``/``pose_dt_ns`` say how far). Poses are planar: x, y [m] and the
yaw theta [rad] of the orientation quaternion. The pan (``pan_joint``: the name of a joint of
the JointState topic) is that joint's position [rad] linearly interpolated to the frame's time
between the two joint states around it (the first or last one for frames outside them);
messages of the topic without that joint are skipped.

Images: :meth:`SourceFrame.rgb` gives the pixels as the front-end sees them
(:func:`decode_image`): compressed JPEG or PNG decoded; raw ``rgb8``, ``bgr8``, ``rgba8``,
``bgra8``, ``mono8`` (``8UC1``, ``8UC3`` as rgb) as they are; the Bayer mosaics
``bayer_rggb8``, ``bayer_bggr8``, ``bayer_gbrg8``, ``bayer_grbg8`` demosaiced (OpenCV's
bilinear demosaicing); ``mono16`` and ``16UC1`` scaled to 8 bit as ``round(v / 257)`` (0 -> 0,
65535 -> 255, the scale ROS's cv_bridge uses; byte order from ``is_bigendian``). No raw frame is
re-encoded lossily: :meth:`SourceFrame.stored` is the recorded bytes of a compressed frame and
PNG (lossless) of a raw one. Any other encoding is a RecordingError naming the file, the topic
and the encoding.

Checks, where each message is read, every one a :class:`~vortexnav.errors.RecordingError`
naming the file and the topic: the stamp rule above; a calibration is plausible
(:func:`vortexnav.limits.intrinsics_problem`: no all-zero camera matrix, the principal point
inside the image) and raw frames have its size; poses are finite and within
:data:`vortexnav.limits.MAX_POSE_M`; scan angles and limits, transforms and pan positions are
finite. A compressed frame is checked when decoded (:func:`decode_image`: it must decode, to the
calibrated size). Readings themselves may be NaN or inf (no return).
"""

from __future__ import annotations

import bisect
import itertools
import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vortexnav.core.camera import Intrinsics
from vortexnav.errors import RecordingError
from vortexnav.io.topics import ROLES
from vortexnav.limits import intrinsics_problem, pose_problem

log = logging.getLogger(__name__)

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
    joint: str | None = None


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
    pixels (``rgb8``, ``bgr8``, ``mono8``, ... with ``step`` bytes per row, ``big_endian`` for
    16-bit ones); use :meth:`rgb` for an (H, W, 3) uint8 array, :meth:`stored` for the bytes a
    database keeps and :meth:`jpeg` for JPEG bytes. ``width`` and ``height`` of a compressed
    image are the calibration's, checked when it is decoded. ``pan``: the camera pan [rad] of
    the ``pan_joint`` (None without one). ``source`` names the recording and the image topic in
    errors."""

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
    big_endian: bool = False
    pan: float | None = None

    def transform(self, parent: str, child: str):
        """(translation (3,), quaternion xyzw (4,)) of ``child`` in ``parent``, or None."""
        for p, c, xyz, q in self.transforms:
            if (p, c) == (parent, child):
                return xyz, q
        return None

    @property
    def label(self) -> str:
        """The recording, the image topic, the frame's index and time (for messages)."""
        return f"{self.source} frame {self.index} (t_ns={self.t_ns})"

    def rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB (see the module docstring)."""
        return decode_image(
            self.image,
            self.encoding,
            self.width,
            self.height,
            self.step,
            source=self.label,
            big_endian=self.big_endian,
        )

    def stored(self) -> bytes:
        """The image as a database keeps it: the recorded bytes of a compressed frame (JPEG or
        PNG), PNG of the pixels of a raw one (lossless: decoding it gives :meth:`rgb`)."""
        if self.encoding in ("jpeg", "png"):
            return self.image
        return self._encoded(".png", [])

    def jpeg(self, quality: int = 90) -> bytes:
        """JPEG bytes: the recorded ones when the recording holds JPEG, else encoded (lossy:
        for display, not for feature extraction)."""
        if self.encoding == "jpeg":
            return self.image
        import cv2

        return self._encoded(".jpg", [cv2.IMWRITE_JPEG_QUALITY, quality])

    def _encoded(self, ext: str, params: list[int]) -> bytes:
        import cv2

        ok, buf = cv2.imencode(ext, self.rgb()[:, :, ::-1], params)
        if not ok:
            raise RecordingError(f"{self.label}: cannot encode it as {ext[1:].upper()}")
        return buf.tobytes()


#: raw encodings (lower case) -> (channels, bytes per channel) of their pixels
RAW_ENCODINGS: dict[str, tuple[int, int]] = {
    "rgb8": (3, 1),
    "bgr8": (3, 1),
    "rgba8": (4, 1),
    "bgra8": (4, 1),
    "mono8": (1, 1),
    "8uc1": (1, 1),
    "8uc3": (3, 1),
    "bayer_rggb8": (1, 1),
    "bayer_bggr8": (1, 1),
    "bayer_gbrg8": (1, 1),
    "bayer_grbg8": (1, 1),
    "mono16": (1, 2),
    "16uc1": (1, 2),
}
#: OpenCV's name of each ROS Bayer pattern (OpenCV names a mosaic by its second row's second
#: and third pixels: ROS's rggb is OpenCV's BG)
_BAYER = {"bayer_rggb8": "BG", "bayer_bggr8": "RG", "bayer_gbrg8": "GR", "bayer_grbg8": "GB"}


def decode_image(
    data: bytes,
    encoding: str,
    width: int,
    height: int,
    step: int,
    *,
    source: str = "image",
    big_endian: bool = False,
) -> np.ndarray:
    """(H, W, 3) uint8 RGB from compressed bytes or raw pixels (the encodings of the module
    docstring; ``big_endian`` for the byte order of 16-bit ones).

    A compressed image must decode to ``width`` x ``height`` when they are given (> 0: the
    size its calibration says); RecordingError naming ``source`` otherwise, and for an
    encoding not supported."""
    if encoding in ("jpeg", "png"):
        from vortexnav.io.images import decode_jpeg

        rgb = decode_jpeg(data, source=source)
        if width > 0 and height > 0 and rgb.shape[:2] != (height, width):
            raise RecordingError(
                f"{source}: the image is {rgb.shape[1]}x{rgb.shape[0]} px, but its camera "
                f"calibration is {width}x{height} px"
            )
        return rgb
    enc = encoding.lower()
    if enc not in RAW_ENCODINGS:
        raise RecordingError(
            f"{source}: image encoding {encoding!r} is not supported (raw: "
            f"{', '.join(RAW_ENCODINGS)}; compressed: jpeg, png)"
        )
    px = _raw_pixels(data, enc, width, height, step, source=source, big_endian=big_endian)
    if enc in _BAYER:
        import cv2

        return cv2.cvtColor(px[:, :, 0], getattr(cv2, f"COLOR_Bayer{_BAYER[enc]}2RGB"))
    if px.dtype != np.uint8:  # 16 bit: round(v / 257), as cv_bridge scales 16 to 8 bit
        px = np.rint(px / 257.0).astype(np.uint8)
    if px.shape[2] == 1:
        return np.repeat(px, 3, axis=2)
    if enc.startswith("bgr"):
        px = px[:, :, 2::-1]
    return np.ascontiguousarray(px[:, :, :3])


def _raw_pixels(
    data: bytes, enc: str, width: int, height: int, step: int, *, source: str, big_endian: bool
) -> np.ndarray:
    """(H, W, channels) uint8 or uint16 pixels of a raw image, rows of ``step`` bytes."""
    n, size = RAW_ENCODINGS[enc]
    row = width * n * size
    step = step or row
    buf = np.frombuffer(bytes(data), dtype=np.uint8)
    if width <= 0 or height <= 0 or step < row or buf.size < step * height:
        raise RecordingError(
            f"{source}: raw image of {buf.size} bytes does not hold "
            f"{width}x{height} {enc} with {step} bytes a row"
        )
    rows = buf[: step * height].reshape(height, step)[:, :row]
    if size == 2:
        rows = np.ascontiguousarray(rows).view(">u2" if big_endian else "<u2")
    return rows.reshape(height, width, n)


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


def planar_pose(kind: str, msg: Any) -> tuple[float, float, float]:
    """(x, y, theta) of a pose message, checked (:func:`vortexnav.limits.pose_problem`)."""
    if kind == "nav_msgs/msg/Odometry":
        p, prefix = msg.pose.pose, "pose.pose"
    else:  # geometry_msgs/msg/PoseStamped, foxglove.PoseInFrame
        p, prefix = msg.pose, "pose"
    pose = float(p.position.x), float(p.position.y), _yaw(p.orientation)
    problem = pose_problem(*pose)
    if problem:
        name, why = problem
        where = f"{prefix}.orientation (yaw)" if name == "theta" else f"{prefix}.position.{name}"
        raise ValueError(f"{where} {why}")
    return pose


def check_intrinsics(intr: Intrinsics, names: dict[str, str] | None = None) -> Intrinsics:
    """``intr`` when plausible (:func:`vortexnav.limits.intrinsics_problem`); else ValueError
    naming the field by ``names`` (field -> the message's name for it)."""
    problem = intrinsics_problem(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    if problem:
        name, why = problem
        raise ValueError(f"{(names or {}).get(name, name)} {why}")
    return intr


def _calibration_field(msg: Any, names: tuple[str, ...], default: Any = None):
    """(name, value) of the first of ``names`` the message has; (names[0], default) else."""
    for name in names:
        if hasattr(msg, name):
            return name, getattr(msg, name)
    if default is None:
        raise AttributeError(f"no field {' or '.join(names)}")
    return names[0], default


def calibration_intrinsics(kind: str, msg: Any) -> Intrinsics:
    """The camera of a calibration message, checked: ValueError naming the bad field.

    ``sensor_msgs/msg/CameraInfo`` (ROS 2 fields ``k``, ``d``, ``p``, ``distortion_model``;
    ROS 1 ``K``, ``D``, ``P``) or ``foxglove.CameraCalibration`` (``K``, ``D``, ``P``,
    ``distortion_model``). An :class:`~vortexnav.core.camera.Intrinsics` when the images are
    undistorted, a :class:`~vortexnav.core.camera.CameraModel` when D applies (the rule of
    :mod:`vortexnav.core.camera`: D all zero, or P's left 3x3 equal to K, means undistorted)."""
    from vortexnav.core.camera import calibration_model

    names = ("k", "K") if kind == "sensor_msgs/msg/CameraInfo" else ("K",)
    key, k = _calibration_field(msg, names)
    k = list(k)
    if len(k) != 9:
        raise ValueError(f"camera matrix {key} has {len(k)} entries, expected 9")
    d_key, d = _calibration_field(msg, ("d", "D") if key == "k" else ("D",), ())
    _, p = _calibration_field(msg, ("p", "P") if key == "k" else ("P",), ())
    model = str(getattr(msg, "distortion_model", "") or "")
    try:
        intr = calibration_model(msg.width, msg.height, k, model, list(d), list(p))
    except ValueError as err:
        raise ValueError(f"{d_key} / distortion_model: {err}") from None
    names = {"fx": f"{key}[0] (fx)", "fy": f"{key}[4] (fy)", "cx": f"{key}[2] (cx)"}
    return check_intrinsics(intr, {**names, "cy": f"{key}[5] (cy)"})


def laser_scan(kind: str, msg: Any) -> Scan:
    """The scan of a LaserScan message; its angles and range limits checked (finite; readings
    themselves may be NaN or inf: no return)."""
    ranges = np.asarray(msg.ranges, dtype=float).reshape(-1)
    if kind == "sensor_msgs/msg/LaserScan":
        scan = Scan(
            ranges,
            float(msg.angle_min),
            float(msg.angle_increment),
            float(msg.range_min),
            float(msg.range_max),
            str(msg.header.frame_id),
        )
    else:
        n = len(ranges)
        inc = (msg.end_angle - msg.start_angle) / (n - 1) if n > 1 else 0.0
        # foxglove.LaserScan has no range limits: inf marks a ray without a hit
        scan = Scan(ranges, float(msg.start_angle), float(inc), 0.0, math.inf, str(msg.frame_id))
    if not (math.isfinite(scan.angle_min) and math.isfinite(scan.angle_increment)):
        raise ValueError(f"angles must be finite, got {scan.angle_min}, {scan.angle_increment}")
    if not (math.isfinite(scan.range_min) and 0 <= scan.range_min < scan.range_max):
        raise ValueError(
            f"range limits must be 0 <= range_min < range_max, got {scan.range_min}, "
            f"{scan.range_max}"
        )
    return scan


def _image(kind: str, msg: Any) -> tuple[bytes, str, int, int, int, bool]:
    """(data, encoding, width, height, step, big endian); compressed images have size 0 until
    decoded (``compressedDepth``, a PNG behind a header of its own, keeps that name: refused)."""
    if kind in ("sensor_msgs/msg/CompressedImage", "foxglove.CompressedImage"):
        fmt = str(msg.format).lower()
        data = bytes(msg.data)
        if "compresseddepth" in fmt:
            return data, "compressedDepth", 0, 0, 0, False
        if "png" in fmt or data[:4] == b"\x89PNG":
            return data, "png", 0, 0, 0, False
        return data, "jpeg", 0, 0, 0, False
    big = bool(getattr(msg, "is_bigendian", 0))
    return bytes(msg.data), str(msg.encoding), int(msg.width), int(msg.height), int(msg.step), big


def joint_position(msg: Any, joint: str) -> float | None:
    """The position [rad] of ``joint`` in a ``sensor_msgs/msg/JointState`` (None when the
    message does not name it); ValueError when it has no finite position."""
    names = [str(n) for n in msg.name]
    if joint not in names:
        return None
    i = names.index(joint)
    positions = list(msg.position)
    if i >= len(positions) or not math.isfinite(float(positions[i])):
        raise ValueError(f"joint {joint!r} has no finite position ({len(positions)} positions)")
    return float(positions[i])


def _interpolated(times: list[int], values: list[float], t: int) -> float:
    """Linear interpolation of ``values`` at ``t`` [ns] (held at the ends), exact at a sample."""
    i = bisect.bisect_right(times, t)
    if i == 0:
        return values[0]
    if i == len(times):
        return values[-1]
    t0, t1 = times[i - 1], times[i]
    return values[i - 1] + (t - t0) / (t1 - t0) * (values[i] - values[i - 1])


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
        path: the recording: an MCAP file, a ROS 2 bag directory or storage file, a ROS 1
            ``.bag`` or a folder of them (:func:`vortexnav.io.bags.open_recording`).
        topics: the topic of each role (None: detect).
        need: the roles that must be present (the others may be absent: their frame fields are
            None).
        reorder_stamps: sort the image, pose and joint-state messages by time instead of
            refusing times that do not strictly increase (repeated times dropped).
        pan_joint: the joint of the JointState topic whose position is the camera pan
            (``SourceFrame.pan``); None: no joint state is read.
    """

    def __init__(
        self,
        path: str | Path,
        topics: Topics | None = None,
        *,
        need: tuple[str, ...] = ("image", "info", "pose"),
        reorder_stamps: bool = False,
        pan_joint: str | None = None,
    ) -> None:
        from vortexnav.io.bags import BagRecording, open_recording

        self.path = Path(path)
        self.recording = open_recording(path)
        self.reorder_stamps = reorder_stamps
        self.pan_joint = pan_joint
        types = {t: _type_name(s) for t, s in self.recording.topics.items()}
        self.native = "vortexnav" in self.recording.metadata
        chosen = topics or Topics()
        if chosen.joint is not None and pan_joint is None:
            raise RecordingError(f"{self.path}: --joint-topic needs --pan-joint (the joint's name)")
        required = {*need, *(("joint",) if pan_joint is not None else ())}
        self.topics: dict[str, str | None] = {}
        self.types: dict[str, str] = {}
        for role in ROLES:
            if role == "joint" and pan_joint is None:
                continue  # read only for the pan
            topic = self._choose(role, getattr(chosen, role), types, required=role in required)
            self.topics[role] = topic
            if topic is not None:
                self.types[role] = types[topic]
        self.tf_topics = tuple(t for t, s in types.items() if s in TF_TYPES)
        self._tf_type = {t: types[t] for t in self.tf_topics}
        if isinstance(self.recording, BagRecording):
            self.kind = "ros1" if self.recording.ros1 else "ros2"
        else:
            ros2 = any("/msg/" in self.types[r] for r in self.types)
            self.kind = "ros2" if ros2 else "foxglove"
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
        if len(fits) > 1 and self.native and NATIVE_TOPICS.get(role) in fits:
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

    def _messages(self, role: str, *, increasing: bool = False) -> Iterator[tuple[int, Any]]:
        """(t_ns, decoded message) of a role's topic: header stamp, else log time.

        ``increasing``: RecordingError unless these times strictly increase in the order the
        recording logged the messages (reversed, shuffled or repeated stamps would join frames
        to the wrong poses, or merge them); with ``reorder_stamps``, sorted instead."""
        topic = self.topics[role]
        stamped = (
            (stamp if (stamp := _stamp_ns(msg)) > 0 else log_ns, msg)
            for _, log_ns, msg in self.recording.messages([topic])
        )
        if increasing and self.reorder_stamps:
            yield from self._reordered(topic, stamped)
            return
        prev = None
        for t, msg in stamped:
            if increasing and prev is not None and t <= prev:
                how = "repeats" if t == prev else "goes back"
                raise RecordingError(
                    f"{self.path}: {topic}: stamp {how} ({t} ns after {prev} ns); the stamps "
                    "of a topic must strictly increase (--reorder-stamps sorts them instead)"
                )
            prev = t
            yield t, msg

    def _reordered(self, topic: str, stamped) -> list[tuple[int, Any]]:
        """The messages sorted by time (stable), each repeated time's later ones dropped."""
        items = list(stamped)
        moved = sum(b[0] < a[0] for a, b in itertools.pairwise(items))
        items.sort(key=lambda x: x[0])
        kept = [x for i, x in enumerate(items) if i == 0 or x[0] != items[i - 1][0]]
        if moved or len(kept) < len(items):
            log.warning(
                "%s: %s: %d stamp(s) went back (sorted), %d repeated one (dropped)",
                self.path,
                topic,
                moved,
                len(items) - len(kept),
            )
        return kept

    def _read_role(self, role: str) -> tuple[list[int], list[Any]]:
        """A side role's values by time: calibrations, scans, poses or pan positions."""
        convert = {
            "info": calibration_intrinsics,
            "scan": laser_scan,
            "pose": planar_pose,
            "joint": lambda _, msg: joint_position(msg, self.pan_joint),
        }[role]
        kind = self.types[role]
        items = []
        for t, msg in self._messages(role, increasing=role in ("pose", "joint")):
            try:
                value = convert(kind, msg)
            except (AttributeError, TypeError, ValueError) as err:
                raise RecordingError(
                    f"{self.path}: {self.topics[role]} at t_ns={t}: not a valid {kind} ({err})"
                ) from None
            if value is not None:
                items.append((t, value))
        if role == "joint" and not items:
            raise RecordingError(
                f"{self.path}: {self.topics[role]}: no joint state names the --pan-joint "
                f"{self.pan_joint!r} ({self._joint_names()})"
            )
        items.sort(key=lambda x: x[0])
        return [t for t, _ in items], [v for _, v in items]

    def _joint_names(self) -> str:
        names = set()
        for _, _, msg in self.recording.messages([self.topics["joint"]]):
            names.update(str(n) for n in msg.name)
        return f"joints named: {', '.join(sorted(names))}" if names else "no joint named"

    def _read_side(self) -> dict[str, tuple[list[int], list[Any]]]:
        """Calibrations, scans, poses, pan positions and transforms, sorted by time (small: read
        once, kept)."""
        if self._side is None:
            side: dict = {}
            for role in ("info", "scan", "pose", "joint"):
                if self.topics.get(role) is not None:
                    side[role] = self._read_role(role)
            edges: dict[tuple[str, str], list] = {}
            for topic in self.tf_topics:
                for _, log_ns, msg in self.recording.messages([topic]):
                    for t, parent, child, xyz, q in _transforms(self._tf_type[topic], msg):
                        if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(q))):
                            raise RecordingError(
                                f"{self.path}: {topic} at t_ns={t or log_ns}: transform "
                                f"{parent} -> {child} is not finite"
                            )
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
        """The camera frames in time order, with intrinsics, scan, pose and pan joined."""
        side = self._read_side()
        for role in ("info", "pose", "scan"):
            if role in side and not side[role][0]:
                raise RecordingError(f"{self.path}: topic {self.topics[role]} has no message")
        kind = self.types["image"]
        label = f"{self.path}: {self.topics['image']}"
        for index, (t, msg) in enumerate(self._messages("image", increasing=True)):
            data, enc, w, h, step, big = _image(kind, msg)
            where = f"{label} frame {index} (t_ns={t})"
            if enc not in ("jpeg", "png") and enc.lower() not in RAW_ENCODINGS:
                decode_image(data, enc, w, h, step, source=where)  # the encoding's error
            intr = scan = pose = pan = None
            scan_dt = pose_dt = None
            if "info" in side:
                times, values = side["info"]
                intr = values[max(0, bisect.bisect_right(times, t) - 1)]
                if enc in ("jpeg", "png"):  # the size is checked when decoded (decode_image)
                    w, h = intr.width, intr.height
                elif (w, h) != (intr.width, intr.height):
                    raise RecordingError(
                        f"{where}: the image is {w}x{h} px, but {self.topics['info']} "
                        f"calibrates {intr.width}x{intr.height} px"
                    )
            if "scan" in side:
                times, values = side["scan"]
                i = _nearest(times, t)
                scan, scan_dt = values[i], times[i] - t
            if "pose" in side:
                times, values = side["pose"]
                i = _nearest(times, t)
                pose, pose_dt = values[i], times[i] - t
            if "joint" in side:
                pan = _interpolated(*side["joint"], t)
            tfs = []
            for (parent, child), (times, values) in side["tf"].items():
                i = bisect.bisect_right(times, t) - 1  # latest at or before the frame
                if i >= 0:
                    tfs.append((parent, child, *values[i]))
            yield SourceFrame(
                index, t, data, enc, w, h, step, intr, scan, pose, scan_dt, pose_dt,
                source=label, transforms=tuple(tfs), big_endian=big, pan=pan,
            )  # fmt: skip


def open_source(
    path: str | Path,
    topics: Topics | None = None,
    *,
    need: tuple[str, ...] = ("image", "info", "pose"),
    reorder_stamps: bool = False,
    pan_joint: str | None = None,
) -> RecordingSource:
    """A :class:`RecordingSource` over ``path`` (raises RecordingError, see the class)."""
    return RecordingSource(
        path, topics, need=need, reorder_stamps=reorder_stamps, pan_joint=pan_joint
    )
