"""A recorded drive as a platform: the navigator run open loop on an MCAP recording.

:class:`RecordingPlatform` reads ``/camera/image``, ``/camera/calibration``, ``/camera/features``,
``/scan``, ``/robot/pose`` and, when present, ``/tf`` (the camera pan and the scanner mount) from
a recording; every ``/camera/image`` message is a frame. :meth:`RecordingPlatform.observe` gives
the frame at a time with, for each other topic, its latest message at or before that time.
:meth:`RecordingPlatform.act` changes nothing (the drive is recorded): it returns the command as
if applied, so the run logs, frame by frame, what the navigator would have commanded.
"""

from __future__ import annotations

import bisect
import logging
import math
from pathlib import Path

import numpy as np

from vortexnav.errors import RecordingError
from vortexnav.io import topics
from vortexnav.nav.types import (
    Applied,
    Command,
    Features,
    Intrinsics,
    Observation,
    Pose2D,
    ScanData,
)

log = logging.getLogger(__name__)

REQUIRED_TOPICS = (topics.IMAGE, topics.CALIBRATION, topics.FEATURES, topics.SCAN, topics.POSE)


def _yaw(q) -> float:
    """Rotation about +z of a quaternion that rotates about +z only [rad]."""
    return 2.0 * math.atan2(q.z, q.w)


def scan_points_robot(angles: np.ndarray, ranges: np.ndarray, mount_forward: float) -> np.ndarray:
    """Hit points (n_hit, 2) of a scan in the robot frame (x' right, z' forward) [m] from the
    ray angles (0 forward, CCW) [rad] and ranges [m] (+inf: no hit) of a scanner mounted
    ``mount_forward`` [m] ahead of R."""
    hit = np.isfinite(ranges)
    a, rr = angles[hit], ranges[hit]
    return np.column_stack((-rr * np.sin(a), mount_forward + rr * np.cos(a)))


def _check_message(path: Path, topic: str, t_ns: int, msg) -> None:
    """RecordingError naming the file, the topic and the time unless the message holds what
    the observations are made of: a plausible calibration and pose, finite scan angles and
    transforms, features with as many finite points as ids (:mod:`vortexnav.limits`)."""
    from vortexnav.io.source import calibration_intrinsics, laser_scan, planar_pose

    try:
        if topic == topics.CALIBRATION:
            calibration_intrinsics("foxglove.CameraCalibration", msg)
        elif topic == topics.POSE:
            planar_pose("foxglove.PoseInFrame", msg)
        elif topic == topics.SCAN:
            laser_scan("foxglove.LaserScan", msg)
        elif topic == topics.FEATURES:
            ids = np.asarray(msg["ids"], dtype=np.int64).reshape(-1)
            uv = np.asarray(msg["uv_px"], dtype=float).reshape(-1, 2)
            XY = np.asarray(msg["XY"], dtype=float).reshape(-1, 2)
            if not len(ids) == len(uv) == len(XY):
                raise ValueError("ids, uv_px and XY differ in length")
            if not (np.all(np.isfinite(uv)) and np.all(np.isfinite(XY))):
                raise ValueError("uv_px or XY is not finite")
        elif topic == topics.TF:
            for tf in msg.transforms:
                tv, q = tf.translation, tf.rotation
                if not all(math.isfinite(v) for v in (tv.x, tv.y, tv.z, q.x, q.y, q.z, q.w)):
                    raise ValueError(
                        f"transform {tf.parent_frame_id} -> {tf.child_frame_id} is not finite"
                    )
    except (AttributeError, KeyError, TypeError, ValueError, OverflowError) as err:
        raise RecordingError(f"{path}: {topic} at t_ns={t_ns}: malformed ({err})") from None


class _Track:
    """The messages of one topic, by time: the latest at or before a given time."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.times: list[int] = []
        self.values: list = []

    def add(self, t_ns: int, value) -> None:
        self.times.append(t_ns)
        self.values.append(value)

    def at(self, t_ns: int):
        i = bisect.bisect_right(self.times, t_ns) - 1
        if i < 0:
            raise RecordingError(f"no {self.topic} message at or before t = {t_ns} ns")
        return self.values[i]


class RecordingPlatform:
    """Plays back a recorded drive (open loop).

    Args:
        path: the MCAP recording (a vortexnav teach or replay recording, or any recording with
            the same topics and schemas).
        decode_images: decode each frame's JPEG into ``Observation.image`` (needed by an image
            front-end; the ideal front-end uses the recorded features only).

    Attributes:
        times_ns: the frame times, in order.
    """

    def __init__(self, path: str | Path, *, decode_images: bool = True) -> None:
        from vortexnav.io.reader import Recording

        self.path = Path(path)
        self.decode_images = decode_images
        rec = Recording.open(self.path)
        rec.require_topics(REQUIRED_TOPICS)
        rec.check_times([topics.IMAGE, topics.POSE])
        self.metadata = rec.metadata
        wanted = [*REQUIRED_TOPICS, *([topics.TF] if topics.TF in rec.topics else [])]
        self._tracks = {t: _Track(t) for t in wanted}
        for topic, t_ns, msg in rec.messages(wanted):
            _check_message(self.path, topic, t_ns, msg)
            self._tracks[topic].add(t_ns, msg)
        self.times_ns: tuple[int, ...] = tuple(self._tracks[topics.IMAGE].times)
        if not self.times_ns:
            raise RecordingError(f"recording {self.path} has no camera frame")
        self._now: Observation | None = None

    def __enter__(self) -> RecordingPlatform:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def observe(self, t_ns: int) -> Observation:
        tr = self._tracks
        image = tr[topics.IMAGE].at(t_ns)
        cal = tr[topics.CALIBRATION].at(t_ns)
        camera = Intrinsics(int(cal.width), int(cal.height), cal.K[0], cal.K[4], cal.K[2], cal.K[5])
        f = tr[topics.FEATURES].at(t_ns)
        ids = np.asarray(f["ids"], dtype=np.int64)
        feats = Features(
            ids,
            np.asarray(f["uv_px"], dtype=float).reshape(-1, 2),
            np.asarray(f["XY"], dtype=float).reshape(-1, 2),
        )
        pose_msg = tr[topics.POSE].at(t_ns).pose
        pose = Pose2D(pose_msg.position.x, pose_msg.position.y, _yaw(pose_msg.orientation))
        phi, mount_forward, transforms = 0.0, 0.0, None
        if topics.TF in tr:
            transforms = []
            for tf in tr[topics.TF].at(t_ns).transforms:
                tv, q = tf.translation, tf.rotation
                transforms.append(
                    (
                        tf.parent_frame_id,
                        tf.child_frame_id,
                        np.array([tv.x, tv.y, tv.z]),
                        np.array([q.x, q.y, q.z, q.w]),
                    )
                )
                if (tf.parent_frame_id, tf.child_frame_id) == ("base_link", "camera_pan"):
                    phi = _yaw(q)
                elif (tf.parent_frame_id, tf.child_frame_id) == ("base_link", "scanner"):
                    mount_forward = tv.x
        s = tr[topics.SCAN].at(t_ns)
        ranges = np.asarray(s.ranges, dtype=float)
        n = len(ranges)
        angles = np.linspace(s.start_angle, s.end_angle, n) if n > 1 else np.full(n, s.start_angle)
        rgb = None
        if self.decode_images:
            from vortexnav.io.images import decode_jpeg

            rgb = decode_jpeg(image.data, source=f"{self.path} at {t_ns} ns")
        self._now = Observation(
            t_ns=t_ns,
            pose=pose,
            phi=phi,
            scan=ScanData(angles, ranges, scan_points_robot(angles, ranges, mount_forward)),
            features=feats,
            image=rgb,
            camera=camera,
            contact=None,
            transforms=transforms,
            image_jpeg=bytes(image.data),
        )
        return self._now

    def act(self, command: Command, dt: float) -> Applied:
        """Nothing moves: the command is returned as if applied (open loop)."""
        phi = self._now.phi if self._now is not None else 0.0
        return Applied(command.v, command.omega, command.phi_dot, phi)
