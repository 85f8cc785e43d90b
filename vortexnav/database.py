"""The key-image database: built from a teach recording alone, versioned and checked on load.

On disk a database is a folder::

    database.json     version, source recording hash, world hash, camera, selection rule and,
                      per key image: index, time, key pose, feature ids, pixel and normalized
                      coordinates; plus a SHA-256 of its own canonical content
    key_000.jpg ...   the key images as recorded (JPEG bytes copied from the MCAP)
    features.bin      (version 2, image front-ends only) keypoints [px] and descriptors of every
                      key image, checksummed (:mod:`vortexnav.vision.store`)

Version 2 (this one) records the front-end the key images were described with: ``ideal`` (the
paper's identity matching: the sphere ids and centroids of ``/camera/features``) or ``orb`` /
``sift`` (keypoints detected on the recorded images; ``/camera/features`` is then not needed).
Version 1 databases (ideal only) still load.

Key-image selection rule: the first frame is a key image; walking through the recording, the
next key image is the first frame that is ``spacing_m`` of recorded odometry past the previous
key image, or whose image error e with respect to it reaches ``max_e_px``, or which shares fewer
than ``min_shared`` of its features (so turns, where the image changes fast, get denser key
images). With image features the measure is the one replay uses (the same detector, matcher and
geometric check; e over the checked pairs), and "shared" is the number of checked pairs relative
to those of the frame right after the key image (a key image never shares all 500 keypoints
with any other frame). The last frame of the loop is always the last key image; it replaces the
previous one when they are closer than ``spacing_m / 2``. The default spacing, 60 m / 32, gives
the paper's N = 32 on its 60 m loop.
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
from vortexnav.io.topics import FEATURES as FEATURES_TOPIC

DB_VERSION = 2
READ_VERSIONS = (1, 2)
DB_FILE = "database.json"
FEATURES_FILE = "features.bin"
IMAGE_MIN_SHARED = 0.25
"""The default rule's min_shared with image features (measured on the textured world's teach
recording with ORB: 0.5 -> 67 key images, 0.35 -> 40, 0.25 -> 33, about the paper's N = 32: the
travelled distance then sets most key images, as with ideal features)."""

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
    ids (n,), uv_px (n, 2) pixel centroids, XY (n, 2) normalized coordinates. With an image
    front-end (``frontend`` orb/sift) the points are keypoints: ids = 0..n-1 and ``descriptors``
    (n, d) their descriptors; with ``ideal``, sphere ids and centroids and no descriptors."""

    index: int
    t_ns: int
    pose: tuple[float, float, float]
    ids: np.ndarray
    uv_px: np.ndarray
    XY: np.ndarray
    image_file: str
    frontend: str = "ideal"
    descriptors: np.ndarray | None = None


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
    frontend: str = "ideal"
    vision: dict | None = None
    """detector and matcher settings of an image front-end (None for ideal)."""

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


def _ideal_measure(frames: list[Frame]):
    def measure(i: int, ref: int):
        r, c = frames[ref], frames[i]
        m = image_error(c.ids, c.uv_px, c.XY, r.ids, r.uv_px, r.XY)
        return m, m.n_matched / max(1, len(r.ids))

    return measure


def select_keys(frames: list[Frame], rule: SelectionRule, measure=None) -> list[int]:
    """Indices of the frames chosen as key images (see the module docstring).

    ``measure(i, ref) -> (ImageError, shared fraction)`` compares frame i with the key image at
    frame ref; the default is ideal matching of the frames' features."""
    if not frames:
        raise DatabaseError("the recording holds no camera frame")
    measure = measure or _ideal_measure(frames)
    xy = np.array([f.pose[:2] for f in frames], dtype=float)
    odometry = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    keys = [0]
    for i in range(1, len(frames)):
        m, shared = measure(i, keys[-1])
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
    out = {
        "index": k.index,
        "t_ns": k.t_ns,
        "pose": [float(v) for v in k.pose],
        "image_file": k.image_file,
        "frontend": k.frontend,
    }
    if k.frontend == "ideal":
        out["ids"] = [int(i) for i in k.ids]
        out["uv_px"] = np.asarray(k.uv_px, dtype=float).round(4).tolist()
        out["XY"] = np.asarray(k.XY, dtype=float).round(8).tolist()
    else:  # keypoints and descriptors live in FEATURES_FILE
        out["n_keypoints"] = len(k.uv_px)
    return out


def read_frames(recording, *, features: bool = True) -> Iterator[Frame]:
    """Camera frames of a teach recording joined with their features and poses, by time
    (``features=False``: without ``/camera/features``, ids and points left empty)."""
    topics = ["/camera/image", FEATURES_TOPIC, "/robot/pose"]
    if not features:
        topics.remove(FEATURES_TOPIC)
    recording.require_topics(topics)
    images: dict[int, bytes] = {}
    feats: dict[int, dict] = {}
    poses: dict[int, tuple[float, float, float]] = {}
    for topic, t_ns, msg in recording.messages(topics):
        if topic == "/camera/image":
            images[t_ns] = bytes(msg.data)
        elif topic == FEATURES_TOPIC:
            feats[t_ns] = msg
        else:
            q = msg.pose.orientation
            theta = 2.0 * np.arctan2(q.z, q.w)
            poses[t_ns] = (msg.pose.position.x, msg.pose.position.y, float(theta))
    for t_ns in sorted(images):
        if not features:
            if t_ns not in poses:
                raise RecordingError(f"{recording.path}: camera frame at t_ns={t_ns} has no pose")
            none = np.zeros((0, 2))
            yield Frame(t_ns, np.zeros(0, np.int64), none, none, images[t_ns], poses[t_ns])
            continue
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
    features: str = "ideal",
    vision: dict | None = None,
) -> Database:
    """Build a key-image database from a teach recording (no simulator involved).

    Args:
        features: the front-end: ``ideal`` (features of ``/camera/features``), ``orb`` or
            ``sift`` (keypoints detected on ``/camera/image``; no ``/camera/features`` needed).
        vision: image front-ends only: ``{"detector": {...}, "matcher": {...}}`` overriding
            fields of :class:`vortexnav.vision.DetectorSpec` / :class:`~vortexnav.vision.MatchSpec`.
    """
    from vortexnav.io.reader import Recording, file_sha256
    from vortexnav.io.writer import atomic_output_dir
    from vortexnav.vision.features import FRONTENDS

    if features not in FRONTENDS:
        raise DatabaseError(f"features must be one of {', '.join(FRONTENDS)}, got {features!r}")
    ideal = features == "ideal"
    if rule is None:
        rule = SelectionRule() if ideal else SelectionRule(min_shared=IMAGE_MIN_SHARED)
    recording = Recording.open(recording_path)
    needed = ["/camera/image", "/camera/calibration", "/robot/pose"]
    recording.require_topics(needed + ([FEATURES_TOPIC] if ideal else []))
    meta = recording.metadata.get("vortexnav")
    if meta is None:
        raise RecordingError(f"{recording_path}: no 'vortexnav' metadata record")
    calib = None
    for _, _, msg in recording.messages(["/camera/calibration"]):
        calib = msg
        break
    if calib is None:
        raise RecordingError(f"{recording_path}: no /camera/calibration message")
    camera = {
        "width": int(calib.width),
        "height": int(calib.height),
        "fx": float(calib.K[0]),
        "fy": float(calib.K[4]),
        "cx": float(calib.K[2]),
        "cy": float(calib.K[5]),
    }
    frames = list(read_frames(recording, features=ideal))
    extra: dict = {}
    if ideal:
        idx = select_keys(frames, rule)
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
        blob = None
    else:
        idx, keys, blob, extra = _image_keys(frames, camera, rule, features, vision or {})
    log.info("selected %d key images out of %d frames (%s)", len(idx), len(frames), features)
    content = {
        "version": DB_VERSION,
        "frontend": features,
        **extra,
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
        if blob is not None:
            (tmp / FEATURES_FILE).write_bytes(blob)
        (tmp / DB_FILE).write_text(json.dumps(content, sort_keys=True, indent=1) + "\n")
    return load_database(out)


def _image_keys(frames: list[Frame], camera: dict, rule: SelectionRule, kind: str, vision: dict):
    """Key images chosen and described with image features: (frame indices, key images, the
    keypoint file's bytes, extra database.json content)."""
    from vortexnav.io.reader import decode_jpeg
    from vortexnav.vision import store
    from vortexnav.vision.features import DetectorSpec
    from vortexnav.vision.frontend import ImageMatcher, Intrinsics
    from vortexnav.vision.keyframes import describe, image_measure
    from vortexnav.vision.match import MatchSpec

    unknown = set(vision) - {"detector", "matcher"}
    if unknown:
        raise DatabaseError(f"vision settings: unknown key {sorted(unknown)[0]!r}")
    try:
        det = DetectorSpec(**{**vision.get("detector", {}), "kind": kind})
        mspec = MatchSpec(**vision.get("matcher", {}))
    except TypeError as err:
        raise DatabaseError(f"vision settings: {err}") from None
    intr = Intrinsics.from_dict(camera)
    matcher = ImageMatcher(intr, det, mspec)
    images = (decode_jpeg(f.jpeg, source=f"frame t_ns={f.t_ns}") for f in frames)
    kps, grays = describe(images, matcher)
    idx = select_keys(frames, rule, image_measure(kps, matcher, grays))
    del grays
    keys = tuple(
        KeyImage(
            n,
            frames[i].t_ns,
            frames[i].pose,
            np.arange(len(kps[i]), dtype=np.int64),
            np.asarray(kps[i].uv_px, dtype=float),
            intr.normalized(kps[i].uv_px),
            f"key_{n:03d}.jpg",
            kind,
            kps[i].descriptors,
        )
        for n, i in enumerate(idx)
    )
    blob = store.encode([kps[i] for i in idx])
    extra = {
        "vision": {"detector": det.to_dict(), "matcher": mspec.to_dict()},
        "features_file": FEATURES_FILE,
        "features_sha256": hashlib.sha256(blob).hexdigest(),
    }
    return idx, keys, blob, extra


def _load_image_keys(path: Path, content: dict, keys: tuple[KeyImage, ...]):
    """Attach keypoints and descriptors from the database's keypoint file to its key images."""
    from vortexnav.vision import store
    from vortexnav.vision.frontend import Intrinsics

    file = path / str(content["features_file"])
    if not file.is_file():
        raise DatabaseError(f"{file}: keypoint file missing")
    data = file.read_bytes()
    if hashlib.sha256(data).hexdigest() != content["features_sha256"]:
        raise DatabaseError(f"{file}: keypoint file damaged (checksum mismatch)")
    kps = store.decode(data, str(file))
    if len(kps) != len(keys):
        raise DatabaseError(f"{file}: {len(kps)} key images, database.json lists {len(keys)}")
    intr = Intrinsics.from_dict(content["camera"])
    out = []
    for k, kp, raw in zip(keys, kps, content["keys"], strict=True):
        if int(raw["n_keypoints"]) != len(kp):
            raise DatabaseError(f"{file}: key image {k.index} keypoint count differs")
        uv = np.asarray(kp.uv_px, dtype=float)
        ids = np.arange(len(kp), dtype=np.int64)
        xy = intr.normalized(uv)
        out.append(
            KeyImage(k.index, k.t_ns, k.pose, ids, uv, xy, k.image_file, k.frontend, kp.descriptors)
        )
    return tuple(out)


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
    if not isinstance(content, dict) or content.get("version") not in READ_VERSIONS:
        got = content.get("version") if isinstance(content, dict) else None
        raise DatabaseError(
            f"{file}: database version {got!r}, this vortexnav reads "
            + " and ".join(str(v) for v in READ_VERSIONS)
        )
    try:
        stored = content.pop("content_sha256")
        if hashlib.sha256(_canonical(content)).hexdigest() != stored:
            raise DatabaseError(f"{file}: content checksum mismatch (file edited or damaged)")
        for name, digest in content["images_sha256"].items():
            img = path / name
            if not img.is_file() or hashlib.sha256(img.read_bytes()).hexdigest() != digest:
                raise DatabaseError(f"{img}: key image missing or damaged")
        version = int(content["version"])
        frontend = str(content.get("frontend", "ideal")) if version >= 2 else "ideal"
        if frontend not in ("ideal", "orb", "sift"):
            raise DatabaseError(f"{file}: unknown front-end {frontend!r}")
        ideal = frontend == "ideal"
        keys = tuple(
            KeyImage(
                int(k["index"]),
                int(k["t_ns"]),
                tuple(float(v) for v in k["pose"]),
                np.asarray(k["ids"] if ideal else [], dtype=np.int64),
                np.asarray(k["uv_px"] if ideal else [], dtype=float).reshape(-1, 2),
                np.asarray(k["XY"] if ideal else [], dtype=float).reshape(-1, 2),
                str(k["image_file"]),
                frontend,
            )
            for k in content["keys"]
        )
        if not ideal:
            keys = _load_image_keys(path, content, keys)
        rule = SelectionRule(**content["rule"])
        return Database(
            path,
            version,
            str(content["source_sha256"]),
            str(content["world_sha256"]),
            stored,
            dict(content["camera"]),
            rule,
            keys,
            frontend,
            dict(content["vision"]) if not ideal else None,
        )
    except (KeyError, TypeError, ValueError) as err:
        if isinstance(err, DatabaseError):
            raise
        raise DatabaseError(f"{file}: malformed database ({err!r})") from None
