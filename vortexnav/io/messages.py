"""Builders of the recorded messages: numpy arrays and numbers in, Foxglove protobuf messages out.

Pure functions (no file I/O), so each message can be tested on its own. All times are integer
nanoseconds of simulated time. The topic/schema table and the ``/control`` field names are the
contract of ``DESIGN.md`` ("MCAP recordings").

Frames (Foxglove convention, right-handed, z up): ``world``; ``base_link`` at the robot centre R,
x forward, y left; ``scanner`` (x forward); ``camera_pan``; ``camera`` (the optical frame of the
image: x right, y down, z along the optical axis).

The occupancy grid of :mod:`vortexnav.core.grid` lives in the paper's robot frame F_R, x' to the
RIGHT, z' FORWARD: ``mu[row, col]`` is the cell centred at z' = (row + 1/2) c and
x' = (col - (n_x - 1)/2) c (c the cell size). In ``base_link`` that is the point
(x, y) = (z', -x'). :func:`grid` maps it *without copying or transposing mu*: the Foxglove grid's
own x axis (along a row of the data, column index) is laid along x' = -y of ``base_link``, its own
y axis (row index) along z' = +x, i.e. the grid pose is a rotation of -90 deg about z, with its
origin (the outer corner of cell (0, 0)) at base_link (0, +n_x c / 2). See
:func:`grid_cell_to_base_link`.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import orjson
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector2_pb2 import Vector2
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from vortexnav.io.images import encode_image

__all__ = [
    "CONTROL_FIELDS",
    "CONTROL_SCHEMA_NAME",
    "REPLAY_TOPICS",
    "TEACH_TOPICS",
    "camera_calibration",
    "compressed_image",
    "control_encode",
    "control_schema",
    "control_values",
    "decode_grid",
    "decode_scene",
    "default_schema_name",
    "frame_transforms",
    "grid",
    "grid_cell_to_base_link",
    "json_bytes",
    "json_schema",
    "json_value",
    "laser_scan",
    "pose_in_frame",
    "robot_to_base_link",
    "scene_update",
    "timestamp",
    "to_ns",
    "vortex_update",
    "yaw_quaternion",
]

#: topic -> schema name of every recording (DESIGN.md, "MCAP recordings")
TEACH_TOPICS: dict[str, str] = {
    "/camera/image": "foxglove.CompressedImage",
    "/camera/calibration": "foxglove.CameraCalibration",
    "/scan": "foxglove.LaserScan",
    "/tf": "foxglove.FrameTransforms",
    "/robot/pose": "foxglove.PoseInFrame",
}
#: topic -> schema name added by a replay
REPLAY_TOPICS: dict[str, str] = {
    **TEACH_TOPICS,
    "/control": "vortexnav.Control",
    "/grid": "foxglove.Grid",
    "/obstacles": "foxglove.SceneUpdate",
    "/key_image": "foxglove.CompressedImage",
}
CONTROL_SCHEMA_NAME = "vortexnav.Control"

#: the /control fields DESIGN.md requires, with their meaning (shown by Foxglove as descriptions)
CONTROL_FIELDS: dict[str, str] = {
    "step": "control step index, from 0",
    "t": "simulated time [s]",
    "key_index": "index of the current desired key image",
    "X": "current feature centroid abscissa, normalized (x/z)",
    "X_hat": "desired (key image) centroid abscissa, normalized (x/z)",
    "e_px": "image error [px]",
    "n_matched": "number of matched features",
    "phi": "camera pan angle [rad]",
    "phi_dot": "pan velocity, output of law (13) [rad/s]",
    "v": "linear velocity, output of law (13) [m/s]",
    "v_hat": "desired linear velocity [m/s]",
    "omega": "angular velocity, output of law (13) [rad/s]",
    "alpha": "vortex-field heading [rad]",
    "H": "activation H(alpha)",
    "x": "robot x in the world frame [m]",
    "y": "robot y in the world frame [m]",
    "theta": "robot heading in the world frame [rad]",
    "collision": "robot in contact with an obstacle",
    "min_clearance": "smallest robot-obstacle distance [m]",
}

#: fields an image front-end adds (DESIGN.md "Contract additions")
CONTROL_FIELDS_IMAGE: dict[str, str] = {
    "frontend": "matching front-end: ideal, orb or sift",
    "n_putative": "descriptor matches before the geometric check",
    "n_inliers": "matches kept by the geometric check (the matched points used)",
    "match_ms": "wall-clock time of keypoint detection and matching [ms]",
}


# --------------------------------------------------------------------------- scalars and time


def to_ns(t_ns: Any) -> int:
    """Check that ``t_ns`` is a non-negative integer number of nanoseconds; return it as int."""
    if type(t_ns) is int and 0 <= t_ns < 2**64:  # the common case, without the ABC checks
        return t_ns
    if isinstance(t_ns, bool | np.bool_) or not isinstance(t_ns, numbers.Integral):
        raise TypeError(
            f"times are integer nanoseconds, got {t_ns!r} ({type(t_ns).__name__}); "
            "use e.g. round(t * 1e9)"
        )
    t = int(t_ns)
    if t < 0 or t >= 2**64:
        raise ValueError(f"time {t} ns is out of the MCAP range [0, 2^64)")
    return t


def timestamp(t_ns: int) -> Timestamp:
    t = to_ns(t_ns)
    return Timestamp(seconds=t // 1_000_000_000, nanos=t % 1_000_000_000)


def _finite(name: str, value: Any) -> float:
    if type(value) is float and value - value == 0.0:  # finite (inf - inf, NaN: NaN)
        return value
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def _vector(name: str, value: Any, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} elements, got shape {np.shape(value)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _floats(name: str, value: Any, n: int) -> list[float]:
    """:func:`_vector` as a list of Python floats (the same values), cheaper for the small
    float64 arrays and tuples of floats of every step."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (n,):
        out = value.tolist()
    elif type(value) in (tuple, list) and len(value) == n and all(type(x) is float for x in value):
        out = list(value)
    else:
        return _vector(name, value, n).tolist()
    if not all(map(math.isfinite, out)):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def yaw_quaternion(theta: float) -> Quaternion:
    """Rotation by ``theta`` about +z (counter-clockwise seen from above)."""
    h = 0.5 * _finite("yaw", theta)
    return Quaternion(x=0.0, y=0.0, z=math.sin(h), w=math.cos(h))


def _quaternion(name: str, xyzw: Any) -> Quaternion:
    """The unit quaternion of ``xyzw``: each component divided by the norm, computed as
    ``np.linalg.norm`` does (the square root of ``q.dot(q)``), so the same bits."""
    if type(xyzw) is np.ndarray and xyzw.dtype == np.float64 and xyzw.shape == (4,):
        q = xyzw
    else:
        q = _vector(name, xyzw, 4)
    x, y, z, w = q.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
        raise ValueError(f"{name} must be finite, got {[x, y, z, w]}")
    n = math.sqrt(q.dot(q))
    if n < 1e-9:
        raise ValueError(f"{name} is a zero quaternion")
    return Quaternion(x=x / n, y=y / n, z=z / n, w=w / n)


# --------------------------------------------------------------------------- camera


def _image_format(data: bytes) -> str:
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    raise ValueError(f"encoded image bytes are neither JPEG nor PNG (starts {data[:8]!r})")


def compressed_image(
    t_ns: int,
    rgb: np.ndarray | bytes,
    *,
    frame_id: str = "camera",
    jpeg_quality: int = 90,
    format: str = "jpeg",
) -> CompressedImage:
    """foxglove.CompressedImage from an (H, W, 3) uint8 RGB array (``format`` "jpeg" or "png").

    Already encoded JPEG/PNG ``bytes`` (e.g. a database key image) are stored as they are, not
    re-encoded; their format is read from their magic bytes.
    """
    if isinstance(rgb, bytes | bytearray | memoryview):
        data = bytes(rgb)
        return CompressedImage(
            timestamp=timestamp(t_ns), frame_id=frame_id, data=data, format=_image_format(data)
        )
    data = encode_image(rgb, format=format, jpeg_quality=jpeg_quality)
    return CompressedImage(timestamp=timestamp(t_ns), frame_id=frame_id, data=data, format=format)


def camera_calibration(
    t_ns: int,
    *,
    width: int,
    height: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    frame_id: str = "camera",
) -> CameraCalibration:
    """foxglove.CameraCalibration of an undistorted pinhole camera (plumb_bob, D = 0, R = I)."""
    w, h = int(width), int(height)
    if w <= 0 or h <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    fx, fy = _finite("fx", fx), _finite("fy", fy)
    cx, cy = _finite("cx", cx), _finite("cy", cy)
    if fx <= 0 or fy <= 0:
        raise ValueError(f"focal lengths must be > 0, got fx={fx}, fy={fy}")
    return CameraCalibration(
        timestamp=timestamp(t_ns),
        frame_id=frame_id,
        width=w,
        height=h,
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


# --------------------------------------------------------------------------- scanner, poses


def laser_scan(
    t_ns: int,
    ranges: np.ndarray,
    start_angle: float,
    end_angle: float,
    *,
    frame_id: str = "scanner",
    intensities: np.ndarray | None = None,
) -> LaserScan:
    """foxglove.LaserScan; ray i at start + i (end - start)/(n - 1) about the frame's +z from +x.

    ``inf`` marks a ray without a hit (Foxglove draws nothing there); NaN is refused.
    """
    r = np.asarray(ranges, dtype=float).reshape(-1)
    if not (r >= 0).all():  # NaN or negative (one pass for the common, valid case)
        if np.any(np.isnan(r)):
            raise ValueError("scan ranges contain NaN (use inf for no hit)")
        raise ValueError("scan ranges must be >= 0")
    msg = LaserScan(
        timestamp=timestamp(t_ns),
        frame_id=frame_id,
        pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
        start_angle=_finite("start_angle", start_angle),
        end_angle=_finite("end_angle", end_angle),
        ranges=r.tolist(),
    )
    if intensities is not None:
        i = np.asarray(intensities, dtype=float).reshape(-1)
        if i.shape != r.shape:
            raise ValueError(f"intensities shape {i.shape} differs from ranges {r.shape}")
        msg.intensities.extend(i.tolist())
    return msg


def frame_transforms(
    t_ns: int, frames: Iterable[tuple[str, str, Sequence[float], Sequence[float]]]
) -> FrameTransforms:
    """foxglove.FrameTransforms from (parent, child, translation (3,), quaternion x, y, z, w)."""
    ts = timestamp(t_ns)
    transforms = []
    for k, item in enumerate(frames):
        try:
            parent, child, translation, quat = item
        except (TypeError, ValueError):
            raise ValueError(
                f"transform {k} must be (parent, child, translation, quaternion_xyzw)"
            ) from None
        if not parent or not child or parent == child:
            raise ValueError(f"transform {k}: bad frame names {parent!r} -> {child!r}")
        px, py, pz = _floats(f"transform {parent}->{child} translation", translation, 3)
        transforms.append(
            FrameTransform(
                timestamp=ts,
                parent_frame_id=str(parent),
                child_frame_id=str(child),
                translation=Vector3(x=px, y=py, z=pz),
                rotation=_quaternion(f"transform {parent}->{child} rotation", quat),
            )
        )
    return FrameTransforms(transforms=transforms)


def pose_in_frame(
    t_ns: int, x: float, y: float, theta: float, *, z: float = 0.0, frame_id: str = "world"
) -> PoseInFrame:
    """foxglove.PoseInFrame of a planar pose (yaw ``theta`` about +z)."""
    return PoseInFrame(
        timestamp=timestamp(t_ns),
        frame_id=frame_id,
        pose=Pose(
            position=Vector3(x=_finite("x", x), y=_finite("y", y), z=_finite("z", z)),
            orientation=yaw_quaternion(theta),
        ),
    )


# --------------------------------------------------------------------------- grid


def _grid_geometry(shape: tuple[int, int], cell_size: float, lateral: float) -> float:
    """Half width of the grid [m]; checks that ``shape`` fits ``cell_size`` and ``lateral``."""
    n_x = shape[1]
    c = _finite("cell_size", cell_size)
    lat = _finite("lateral", lateral)
    if c <= 0 or lat <= 0:
        raise ValueError(f"cell_size and lateral must be > 0, got {cell_size}, {lateral}")
    # the same rule as vortexnav.core.grid.GridSpec.shape
    want = max(1, math.ceil(2 * lat / c - 1e-9))
    if n_x != want:
        raise ValueError(
            f"grid has {n_x} columns, but lateral {lat} m with cells of {c} m needs {want} "
            "(mu must be (n_z, n_x): rows forward along z', columns rightwards along x')"
        )
    return n_x * c / 2


def grid_cell_to_base_link(
    row: float, col: float, shape: tuple[int, int], cell_size: float, lateral: float
) -> tuple[float, float]:
    """Centre of ``mu[row, col]`` in ``base_link`` (x forward, y left) [m].

    The core's definition: z' = (row + 1/2) c forward, x' = (col - (n_x - 1)/2) c to the right,
    so (x, y) = (z', -x').
    """
    half = _grid_geometry(shape, cell_size, lateral)
    z_p = (row + 0.5) * cell_size
    x_p = (col + 0.5) * cell_size - half
    return z_p, -x_p


def grid(
    t_ns: int,
    mu: np.ndarray,
    *,
    cell_size: float,
    lateral: float,
    frame_id: str = "base_link",
    field: str = "mu",
) -> Grid:
    """foxglove.Grid of the obstacle weights mu (float32 field ``mu``) in ``base_link``.

    ``mu`` is (n_z, n_x) as in :mod:`vortexnav.core.grid`. Data are mu in C order (row-major,
    unchanged); the grid pose rotates the grid's own axes by -90 deg about z so that its x axis
    (columns) points along x' = -y (right) and its y axis (rows) along z' = +x (forward), from the
    corner (0, +n_x c/2): cell (row, col) lands at :func:`grid_cell_to_base_link`.
    """
    a = np.asarray(mu, dtype=float)
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"grid mu must be a non-empty (n_z, n_x) array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("grid mu contains NaN or inf")
    half = _grid_geometry(a.shape, cell_size, lateral)
    n_x = a.shape[1]
    c = float(cell_size)
    h = -math.pi / 4  # half of the -90 deg yaw
    return Grid(
        timestamp=timestamp(t_ns),
        frame_id=frame_id,
        pose=Pose(
            position=Vector3(x=0.0, y=half, z=0.0),
            orientation=Quaternion(x=0.0, y=0.0, z=math.sin(h), w=math.cos(h)),
        ),
        column_count=n_x,
        cell_size=Vector2(x=c, y=c),
        row_stride=4 * n_x,
        cell_stride=4,
        fields=[PackedElementField(name=field, offset=0, type=PackedElementField.FLOAT32)],
        data=np.ascontiguousarray(a, dtype="<f4").tobytes(),
    )


def decode_grid(msg: Grid, field: str = "mu") -> np.ndarray:
    """Inverse of :func:`grid` for a single-float32-field grid: the (n_z, n_x) array."""
    (f,) = [f for f in msg.fields if f.name == field]
    if f.type != PackedElementField.FLOAT32 or msg.cell_stride != 4:
        raise ValueError(f"grid field {field!r} is not a packed float32 field")
    n_x = msg.column_count
    data = np.frombuffer(msg.data, dtype="<f4")
    if n_x == 0 or data.size % n_x:
        raise ValueError(f"grid data of {data.size} cells do not fill rows of {n_x}")
    return data.reshape(-1, n_x).astype(float)


def robot_to_base_link(x_p: float, z_p: float) -> tuple[float, float]:
    """A point or vector of the robot frame F_R (x' right, z' forward) in ``base_link``."""
    return float(z_p), -float(x_p)


def vortex_update(
    t_ns: int,
    f: Sequence[float],
    alpha: float,
    H: float,
    *,
    frame_id: str = "base_link",
    length: float = 1.0,
    entity_id: str = "vortex",
) -> SceneUpdate:
    """foxglove.SceneUpdate with the avoidance heading as an arrow from R (one entity).

    The arrow points along the vortex heading ``alpha`` (counter-clockwise from straight
    ahead, so alpha > 0 turns left = +y of ``base_link``); its colour goes from green (H = 0,
    the visual task rules) to red (H = 1, avoidance rules). The field ``f`` = (f_x', f_z') and
    H are attached as entity metadata.
    """
    a = _finite("alpha", alpha)
    h = min(1.0, max(0.0, _finite("H", H)))
    fx, fz = _floats("vortex field f", f, 2)
    ln = _finite("length", length)
    head = min(0.25, 0.3 * ln)
    return SceneUpdate(
        entities=[
            SceneEntity(
                timestamp=timestamp(t_ns),
                frame_id=frame_id,
                id=entity_id,
                frame_locked=True,
                metadata=[
                    KeyValuePair(key="alpha", value=repr(a)),
                    KeyValuePair(key="H", value=repr(h)),
                    KeyValuePair(key="f_x", value=repr(float(fx))),
                    KeyValuePair(key="f_z", value=repr(float(fz))),
                ],
                arrows=[
                    ArrowPrimitive(
                        pose=Pose(position=Vector3(z=0.05), orientation=yaw_quaternion(a)),
                        shaft_length=max(ln - head, 1e-3),
                        shaft_diameter=0.04,
                        head_length=head,
                        head_diameter=0.12,
                        color=Color(r=h, g=1.0 - h, b=0.0, a=1.0),
                    )
                ],
            )
        ]
    )


# --------------------------------------------------------------------------- scene


def scene_update(
    t_ns: int,
    boxes: Iterable[Sequence[Any]],
    *,
    frame_id: str = "world",
    labels: bool = True,
) -> SceneUpdate:
    """foxglove.SceneUpdate with one entity per box, standing on the ground (z = size_z / 2).

    Each box is (name, center_xy (2,), size (3,), yaw_rad[, color_rgb (3,) in 0..1[, metadata]]);
    the entity id is the name (so re-publishing replaces, never duplicates). The entity's
    metadata holds ``name`` and then the box's own ``metadata`` mapping (str -> str; a moving
    obstacle's velocity ``vx``, ``vy`` [m/s]). With ``labels`` each entity also carries its name
    as a billboard text above the box.
    """
    ts = timestamp(t_ns)
    out = SceneUpdate()
    seen: set[str] = set()
    for k, box in enumerate(boxes):
        box = tuple(box)
        if len(box) not in (4, 5, 6):
            raise ValueError(
                f"box {k} must be (name, center_xy, size, yaw_rad[, color_rgb[, metadata]]), "
                f"got {box!r}"
            )
        name, center, size, yaw = (str(box[0]), *box[1:4])
        color = box[4] if len(box) >= 5 and box[4] is not None else (0.6, 0.6, 0.6)
        extra = dict(box[5]) if len(box) == 6 else {}
        if name in seen:
            raise ValueError(f"two boxes are named {name!r}: entity ids must be unique")
        seen.add(name)
        cxy = _vector(f"box {name} center", center, 2)
        sz = _vector(f"box {name} size", size, 3)
        if np.any(sz <= 0):
            raise ValueError(f"box {name} size must be > 0, got {sz.tolist()}")
        rgb = _vector(f"box {name} color", color, 3)
        if np.any((rgb < 0) | (rgb > 1)):
            raise ValueError(f"box {name} color must be rgb in 0..1, got {rgb.tolist()}")
        col = Color(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0)
        entity = SceneEntity(
            timestamp=ts,
            frame_id=frame_id,
            id=name,
            frame_locked=False,
            metadata=[
                KeyValuePair(key="name", value=name),
                *(KeyValuePair(key=str(a), value=str(b)) for a, b in extra.items()),
            ],
            cubes=[
                CubePrimitive(
                    pose=Pose(
                        position=Vector3(x=cxy[0], y=cxy[1], z=sz[2] / 2),
                        orientation=yaw_quaternion(float(yaw)),
                    ),
                    size=Vector3(x=sz[0], y=sz[1], z=sz[2]),
                    color=col,
                )
            ],
        )
        if labels:
            entity.texts.append(
                TextPrimitive(
                    pose=Pose(
                        position=Vector3(x=cxy[0], y=cxy[1], z=sz[2] + 0.3),
                        orientation=Quaternion(w=1.0),
                    ),
                    billboard=True,
                    font_size=14.0,
                    scale_invariant=True,
                    color=Color(r=1.0, g=1.0, b=1.0, a=1.0),
                    text=name,
                )
            )
        out.entities.append(entity)
    return out


def decode_scene(msg: SceneUpdate) -> dict[str, tuple[float, float, float, float]]:
    """Inverse of :func:`scene_update` for what evaluation needs: entity id -> (x, y, vx, vy),
    the box's centre [m] and its velocity [m/s] from the entity's ``vx``, ``vy`` metadata (0
    for a box without them: a static obstacle)."""
    out = {}
    for e in msg.entities:
        if not e.cubes:
            continue
        meta = {kv.key: kv.value for kv in e.metadata}
        pos = e.cubes[0].pose.position
        out[e.id] = (pos.x, pos.y, float(meta.get("vx", 0.0)), float(meta.get("vy", 0.0)))
    return out


# --------------------------------------------------------------------------- /control (JSON)

_JSON_TYPE = {bool: "boolean", int: "integer", float: "number", str: "string"}

LABEL_FIELDS = frozenset({"frontend", "switch_rule", "variant"})
"""/control fields that carry a name (DESIGN.md "Contract additions"), not a number."""


def control_values(values: Mapping[str, Any]) -> dict[str, bool | int | float | str]:
    """Plain Python scalars from numbers or numpy scalars; NaN/inf and non-numbers are refused,
    except a non-empty string in one of the ``LABEL_FIELDS``."""
    if not isinstance(values, Mapping) or not values:
        raise ValueError("control values must be a non-empty mapping name -> number")
    out: dict[str, bool | int | float] = {}
    for key, value in values.items():
        kind = type(value)  # the plain kinds first, without the slower ABC checks
        if kind is float or kind is np.float64:
            x = float(value)
            if x - x == 0.0 and type(key) is str and key:  # finite (inf - inf, NaN: NaN)
                out[key] = x
                continue
        elif (kind is int or kind is bool) and type(key) is str and key:
            out[key] = value
            continue
        out[key] = _control_value(key, value)
    return out


def _control_value(key: Any, value: Any) -> bool | int | float | str:
    """One /control value converted, or the ``ValueError`` that says why it cannot be."""
    if not isinstance(key, str) or not key:
        raise ValueError(f"control field names must be non-empty strings, got {key!r}")
    v = value
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v.item()
    if isinstance(v, np.generic):
        v = v.item()
    if key in LABEL_FIELDS and isinstance(v, str) and v:
        return v
    if isinstance(v, bool):
        return v
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(
                f"control field {key!r} is {x}: JSON cannot carry NaN/inf, never log it "
                "(log a finite value and a flag instead)"
            )
        return x
    raise ValueError(f"control field {key!r} must be a bool, integer or real number, got {value!r}")


def control_schema(values: Mapping[str, bool | int | float]) -> dict[str, Any]:
    """JSON schema (draft 2020-12) of a /control message, typed from (converted) ``values``."""
    props: dict[str, Any] = {}
    for key, v in values.items():
        prop: dict[str, Any] = {"type": _JSON_TYPE[type(v)]}
        if key in CONTROL_FIELDS or key in CONTROL_FIELDS_IMAGE:
            prop["description"] = CONTROL_FIELDS.get(key) or CONTROL_FIELDS_IMAGE[key]
        props[key] = prop
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": CONTROL_SCHEMA_NAME,
        "description": "one vortexnav control step: controller inputs and the law (13) output",
        "type": "object",
        "properties": props,
        "required": list(values),
        "additionalProperties": False,
    }


def control_encode(schema: Mapping[str, Any], values: Mapping[str, bool | int | float]) -> bytes:
    """Check converted ``values`` against ``schema`` and encode them (compact, schema order)."""
    props = schema["properties"]
    if values.keys() != props.keys():
        missing = [k for k in props if k not in values]
        extra = [k for k in values if k not in props]
        raise ValueError(
            "control fields differ from the channel's first message: "
            + ", ".join(
                part
                for part in (
                    f"missing {missing}" if missing else "",
                    f"unexpected {extra}" if extra else "",
                )
                if part
            )
        )
    ordered = {}
    for key, prop in props.items():
        v, want = values[key], prop["type"]
        got = _JSON_TYPE[type(v)]
        if got != want:
            if not (want == "number" and got == "integer"):
                raise ValueError(f"control field {key!r} is {want} in the schema, got {v!r}")
            # a "number" field given an int is written as a float (3.0): every message alike
            v = float(v)
        ordered[key] = v
    return json_bytes(ordered)


def json_bytes(value: Any) -> bytes:
    """Compact JSON of a converted message (plain dicts, lists, str, int, float, bool; finite
    floats only: the converters above refuse NaN/inf, which orjson would write as ``null``).

    orjson, 8x faster than :func:`json.dumps` on a step's messages: the same keys in the same
    order and the same numbers (each float in its shortest round-trip digits, parsed back bit for
    bit), only exponents are laid out differently (``1e-5`` or ``0.00001``, not ``1e-05``).
    """
    try:
        return orjson.dumps(value)
    except orjson.JSONEncodeError:  # an integer beyond 64 bits: the standard library's way
        return json.dumps(value, allow_nan=False, separators=(",", ":")).encode()


# --------------------------------------------------------------------------- other JSON topics


def json_value(name: str, value: Any) -> Any:
    """A JSON-ready copy of ``value``: numbers, bools, strings, numpy arrays/scalars, lists and
    mappings of those. NaN/inf and anything else raise ``ValueError`` naming the field."""
    v = value
    if isinstance(v, np.ndarray):
        if v.ndim == 0:
            v = v.item()
        else:
            if v.dtype.kind not in "biuf":
                raise ValueError(f"JSON field {name!r}: array of {v.dtype} is not numeric")
            if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
                raise ValueError(f"JSON field {name!r} contains NaN/inf: never log it")
            return v.tolist()
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bool | str):
        return v
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"JSON field {name!r} is {x}: JSON cannot carry NaN/inf")
        return x
    if isinstance(v, Mapping):
        out = {}
        for k, item in v.items():
            if not isinstance(k, str):
                raise ValueError(f"JSON field {name!r}: key {k!r} is not a string")
            out[k] = json_value(f"{name}.{k}", item)
        return out
    if isinstance(v, list | tuple):
        kinds = set(map(type, v))
        if kinds <= {int} or (kinds <= {float} and all(map(math.isfinite, v))):
            return list(v)  # the common case (plain ints or finite floats), the same values
        return [json_value(f"{name}[{i}]", item) for i, item in enumerate(v)]
    raise ValueError(f"JSON field {name!r}: cannot encode {type(value).__name__} {value!r}")


def _json_type(v: Any) -> dict[str, Any]:
    if isinstance(v, bool):
        return {"type": "boolean"}
    if isinstance(v, int):
        return {"type": "integer"}
    if isinstance(v, float):
        return {"type": "number"}
    if isinstance(v, str):
        return {"type": "string"}
    if isinstance(v, dict):
        return {"type": "object", "properties": {k: _json_type(x) for k, x in v.items()}}
    items = [_json_type(x) for x in v]
    out: dict[str, Any] = {"type": "array"}
    kinds = {json.dumps(i, sort_keys=True) for i in items}
    if len(kinds) == 1:
        out["items"] = items[0]
    elif kinds <= {'{"type": "integer"}', '{"type": "number"}'}:
        out["items"] = {"type": "number"}
    return out


def json_schema(name: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """JSON schema (draft 2020-12) typed from a first, converted message of a JSON topic."""
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": name,
        "type": "object",
        "properties": {k: _json_type(v) for k, v in values.items()},
        "required": list(values),
    }


def default_schema_name(topic: str) -> str:
    """``/camera/features`` -> ``vortexnav.camera.features``."""
    parts = [p for p in topic.split("/") if p]
    return "vortexnav." + ".".join(parts) if parts else "vortexnav.json"
