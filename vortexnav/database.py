"""The key-image database: built from a teach recording alone, versioned and checked on load.

On disk a database is a folder::

    database.json     version, source recording hash, world hash, camera, selection rule and,
                      per key image: index, time, key pose, feature ids, pixel and normalized
                      coordinates; plus a SHA-256 of its own canonical content
    key_000.jpg ...   the key images as recorded (JPEG bytes copied from the MCAP)

Key-image selection rule: the first frame is a key image; walking through the recording, the
next key image is the first frame that is ``spacing_m`` of recorded odometry past the previous
key image, or whose image error e with respect to it reaches ``max_e_px``, or which shares fewer
than ``min_shared`` of its features (so turns, where the image changes fast, get denser key
images). The last frame of the loop is always the last key image; it replaces the previous one
when they are closer than ``spacing_m / 2``. The default spacing, 60 m / 32, gives the paper's
N = 32 on its 60 m loop.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vortexnav.core.matching import image_error
from vortexnav.errors import DatabaseError, RecordingError

DB_VERSION = 1
DB_FILE = "database.json"
FEATURES_TOPIC = "/camera/features"

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SelectionRule:
    """Key-image selection: spacing_m [m] of travel, max_e_px [px] of image error and
    min_shared [0..1] of shared features between consecutive key images."""

    spacing_m: float = 60.0 / 32
    max_e_px: float = 60.0
    min_shared: float = 0.5

    def __post_init__(self) -> None:
        for name in ("spacing_m", "max_e_px"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise DatabaseError(f"key-image rule: {name} must be > 0, got {value}")
        if not 0 < self.min_shared <= 1:
            raise DatabaseError(f"min_shared must be in (0, 1], got {self.min_shared}")


@dataclass(frozen=True)
class KeyImage:
    """One key image. pose = (x [m], y [m], theta [rad]) of R in the world frame at capture;
    ids (n,), uv_px (n, 2) pixel centroids, XY (n, 2) normalized coordinates."""

    index: int
    t_ns: int
    pose: tuple[float, float, float]
    ids: np.ndarray
    uv_px: np.ndarray
    XY: np.ndarray
    image_file: str


@dataclass(frozen=True)
class Database:
    path: Path
    version: int
    source_sha256: str
    world_sha256: str
    content_sha256: str
    camera: dict
    rule: SelectionRule
    keys: tuple[KeyImage, ...]

    @property
    def n_keys(self) -> int:
        return len(self.keys)

    @property
    def key_poses(self) -> np.ndarray:
        """(N, 3) array of key poses (x, y, theta)."""
        return np.array([k.pose for k in self.keys], dtype=float)

    def key_image_bytes(self, index: int) -> bytes:
        return (self.path / self.keys[index].image_file).read_bytes()


@dataclass(frozen=True)
class Frame:
    """A recorded camera frame with its ideal features."""

    t_ns: int
    ids: np.ndarray
    uv_px: np.ndarray
    XY: np.ndarray
    jpeg: bytes
    pose: tuple[float, float, float]


def select_keys(frames: list[Frame], rule: SelectionRule) -> list[int]:
    """Indices of the frames chosen as key images (see the module docstring)."""
    if not frames:
        raise DatabaseError("the recording holds no camera frame")
    xy = np.array([f.pose[:2] for f in frames], dtype=float)
    odometry = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    keys = [0]
    for i in range(1, len(frames)):
        ref, cur = frames[keys[-1]], frames[i]
        m = image_error(cur.ids, cur.uv_px, cur.XY, ref.ids, ref.uv_px, ref.XY)
        shared = m.n_matched / max(1, len(ref.ids))
        travelled = odometry[i] - odometry[keys[-1]]
        if travelled >= rule.spacing_m or m.e_px >= rule.max_e_px or shared < rule.min_shared:
            keys.append(i)
    last = len(frames) - 1
    if keys[-1] != last:
        if odometry[last] - odometry[keys[-1]] < rule.spacing_m / 2 and len(keys) > 1:
            keys[-1] = last
        else:
            keys.append(last)
    return keys


def _canonical(obj: dict) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _key_to_json(k: KeyImage) -> dict:
    return {
        "index": k.index,
        "t_ns": k.t_ns,
        "pose": [float(v) for v in k.pose],
        "ids": [int(i) for i in k.ids],
        "uv_px": np.asarray(k.uv_px, dtype=float).round(4).tolist(),
        "XY": np.asarray(k.XY, dtype=float).round(8).tolist(),
        "image_file": k.image_file,
    }


def read_frames(recording) -> Iterator[Frame]:
    """Camera frames of a teach recording joined with their features and poses, by time."""
    recording.require_topics(["/camera/image", FEATURES_TOPIC, "/robot/pose"])
    images: dict[int, bytes] = {}
    feats: dict[int, dict] = {}
    poses: dict[int, tuple[float, float, float]] = {}
    for topic, t_ns, msg in recording.messages(["/camera/image", FEATURES_TOPIC, "/robot/pose"]):
        if topic == "/camera/image":
            images[t_ns] = bytes(msg.data)
        elif topic == FEATURES_TOPIC:
            feats[t_ns] = msg
        else:
            q = msg.pose.orientation
            theta = 2.0 * np.arctan2(q.z, q.w)
            poses[t_ns] = (msg.pose.position.x, msg.pose.position.y, float(theta))
    for t_ns in sorted(images):
        if t_ns not in feats or t_ns not in poses:
            raise RecordingError(
                f"{recording.path}: camera frame at t_ns={t_ns} has no features or pose"
            )
        f = feats[t_ns]
        ids = np.asarray(f["ids"], dtype=np.int64)
        uv = np.asarray(f["uv_px"], dtype=float).reshape(-1, 2)
        XY = np.asarray(f["XY"], dtype=float).reshape(-1, 2)
        yield Frame(t_ns, ids, uv, XY, images[t_ns], poses[t_ns])


def build_database(
    recording_path: str | Path,
    out: str | Path,
    *,
    rule: SelectionRule | None = None,
    force: bool = False,
) -> Database:
    """Build a key-image database from a teach recording (no simulator involved)."""
    from vortexnav.io.reader import Recording, file_sha256
    from vortexnav.io.writer import atomic_output_dir

    rule = rule or SelectionRule()
    recording = Recording.open(recording_path)
    recording.require_topics(
        ["/camera/image", "/camera/calibration", FEATURES_TOPIC, "/robot/pose"]
    )
    meta = recording.metadata.get("vortexnav")
    if meta is None:
        raise RecordingError(f"{recording_path}: no 'vortexnav' metadata record")
    calib = None
    for _, _, msg in recording.messages(["/camera/calibration"]):
        calib = msg
        break
    if calib is None:
        raise RecordingError(f"{recording_path}: no /camera/calibration message")
    frames = list(read_frames(recording))
    idx = select_keys(frames, rule)
    log.info("selected %d key images out of %d frames", len(idx), len(frames))
    keys = tuple(
        KeyImage(
            n,
            frames[i].t_ns,
            frames[i].pose,
            frames[i].ids,
            frames[i].uv_px,
            frames[i].XY,
            f"key_{n:03d}.jpg",
        )
        for n, i in enumerate(idx)
    )
    camera = {
        "width": int(calib.width),
        "height": int(calib.height),
        "fx": float(calib.K[0]),
        "fy": float(calib.K[4]),
        "cx": float(calib.K[2]),
        "cy": float(calib.K[5]),
    }
    content = {
        "version": DB_VERSION,
        "source_sha256": file_sha256(recording_path),
        "world_sha256": meta.get("world_sha256", ""),
        "camera": camera,
        "rule": {
            "spacing_m": rule.spacing_m,
            "max_e_px": rule.max_e_px,
            "min_shared": rule.min_shared,
        },
        "keys": [_key_to_json(k) for k in keys],
        "images_sha256": {
            k.image_file: hashlib.sha256(frames[i].jpeg).hexdigest()
            for k, i in zip(keys, idx, strict=True)
        },
    }
    content["content_sha256"] = hashlib.sha256(_canonical(content)).hexdigest()
    with atomic_output_dir(out, force=force) as tmp:
        tmp = Path(tmp)
        for k, i in zip(keys, idx, strict=True):
            (tmp / k.image_file).write_bytes(frames[i].jpeg)
        (tmp / DB_FILE).write_text(json.dumps(content, sort_keys=True, indent=1) + "\n")
    return load_database(out)


def load_database(path: str | Path) -> Database:
    """Load and verify a database folder (version, content checksum, image checksums)."""
    path = Path(path)
    file = path / DB_FILE
    if not file.is_file():
        raise DatabaseError(f"{path}: not a vortexnav database (no {DB_FILE})")
    try:
        content = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatabaseError(f"{file}: unreadable ({err})") from None
    if not isinstance(content, dict) or content.get("version") != DB_VERSION:
        got = content.get("version") if isinstance(content, dict) else None
        raise DatabaseError(f"{file}: database version {got!r}, this vortexnav reads {DB_VERSION}")
    try:
        stored = content.pop("content_sha256")
        if hashlib.sha256(_canonical(content)).hexdigest() != stored:
            raise DatabaseError(f"{file}: content checksum mismatch (file edited or damaged)")
        for name, digest in content["images_sha256"].items():
            img = path / name
            if not img.is_file() or hashlib.sha256(img.read_bytes()).hexdigest() != digest:
                raise DatabaseError(f"{img}: key image missing or damaged")
        keys = tuple(
            KeyImage(
                int(k["index"]),
                int(k["t_ns"]),
                tuple(float(v) for v in k["pose"]),
                np.asarray(k["ids"], dtype=np.int64),
                np.asarray(k["uv_px"], dtype=float).reshape(-1, 2),
                np.asarray(k["XY"], dtype=float).reshape(-1, 2),
                str(k["image_file"]),
            )
            for k in content["keys"]
        )
        rule = SelectionRule(**content["rule"])
        return Database(
            path,
            DB_VERSION,
            str(content["source_sha256"]),
            str(content["world_sha256"]),
            stored,
            dict(content["camera"]),
            rule,
            keys,
        )
    except (KeyError, TypeError, ValueError) as err:
        if isinstance(err, DatabaseError):
            raise
        raise DatabaseError(f"{file}: malformed database ({err!r})") from None
