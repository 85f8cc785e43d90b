"""World and scenario files (TOML), loaded strictly.

A **world** file describes the taught path, the visual features and the sensors::

    name = "paper"
    seed = 7                          # seeds the feature generator (numpy default_rng)

    [path]
    control_points = [[0.0, 0.0], [10.0, 0.0], [10.0, 8.0], [0.0, 8.0]]   # periodic spline
    samples_per_m = 20                # optional

    [features]                        # green spheres, visual only
    radius = 0.35
    color = [0.1, 0.75, 0.1]          # optional
    count = 280                       # generated: uniform in the band around the path,
    distance_m = [5.0, 25.0]          #   horizontal distance from the path [m]
    height_m = [0.4, 1.4]             #   centre height above the ground [m]
    # outside = { count = 300, distance_m = [6.0, 25.0] }   # ... or per side of the loop,
    # inside = { count = 80, distance_m = [3.0, 20.0] }     #   instead of count/distance_m
    # positions = [[x, y, z], ...]    # ... or explicit centres (not with count/distance/height)

    [posters]     # optional; textured boards facing the path (see _parse_posters)
    [camera]      # optional; width, height, hfov_deg, near, far, min_pixels, renderer
    [scanner]     # optional; range_m, n_rays, fov_deg, mount_forward, mount_height
    [robot]       # optional; body_size, body_offset, delta, camera_height, pan_limit_deg

A **scenario** file names its world (relative to the scenario file) and lists obstacles, with the
fields fixed by DESIGN.md (``name``, ``center``, ``size``, ``yaw_deg``, optional ``color``), plus an
optional top-level ``name`` and ``description``. An obstacle may move
(:mod:`vortexnav.world.motion`)::

    velocity_mps = [0.0, 1.2]          # constant velocity [m/s] ...
    waypoints = [[4.0, 3.0], [4.0, 9.0]]   # ... or straight legs from center through these
    speed_mps = 1.0                    #   one speed [m/s] for every leg, or one per leg
    end = "stop"                       #   after the last waypoint: "stop" (default) or "loop"
    trigger_distance_m = 6.0           # optional: start when R is this near its center

Unknown keys, wrong types, NaN/inf, non-positive sizes, missing files and TOML syntax errors raise
:class:`~vortexnav.errors.ConfigError` with ``"<file>: <field>: <problem>"``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import tomllib
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vortexnav.errors import ConfigError
from vortexnav.world.geometry import rectangle_corners
from vortexnav.world.motion import MOTION_ENDS, Motion
from vortexnav.world.path import ClosedPath
from vortexnav.world.specs import RENDERERS, CameraSpec, RobotSpec, ScannerSpec

log = logging.getLogger(__name__)

# Physical and memory bounds of what a world or scenario file may ask for (a typo such as
# samples_per_m = 1e15 must not become a PiB allocation). Lengths in metres.
MAX_COORD_M = 1e4  # |x|, |y| of control points, features and obstacle centres
MAX_CONTROL_POINTS = 2000  # the spline solves an (n, n) system
MAX_SAMPLES_PER_M = 1000.0
MIN_SAMPLES_PER_M = 1.0  # a sample a metre at least: the polyline's chords stay within cm
MAX_PATH_SAMPLES = 200_000  # control-polygon length x samples_per_m
MAX_FEATURES = 100_000
MAX_FEATURE_RADIUS_M = 10.0
MAX_FEATURE_DISTANCE_M = 1000.0
MAX_HEIGHT_M = 100.0
MAX_OBSTACLES = 1000
MAX_POSTERS = 1000  # per side of the loop; each is placed against every one before it
MAX_POSTER_SHAPES = 1000  # shapes drawn on each poster's texture
MAX_OBSTACLE_SIZE_M = 1000.0
MAX_IMAGE_PX = 4096
MAX_SCAN_RAYS = 100_000
MAX_SENSOR_RANGE_M = 1e4
MAX_ROBOT_SIZE_M = 100.0
MAX_OBSTACLE_SPEED_MPS = 100.0  # |velocity| components and waypoint speeds of a moving obstacle
MAX_WAYPOINTS = 1000
MOTION_KEYS = ("velocity_mps", "waypoints", "speed_mps", "end", "trigger_distance_m")
"""The optional keys of an ``[[obstacles]]`` entry that make it move (:func:`_parse_motion`)."""

DEFAULT_OBSTACLE_COLOR = (0.55, 0.55, 0.55)
DEFAULT_FEATURE_COLOR = (0.1, 0.75, 0.1)
NAMED_COLORS = {
    "purple": (0.5, 0.0, 0.5),
    "gray": (0.5, 0.5, 0.5),
    "grey": (0.5, 0.5, 0.5),
    "cyan": (0.0, 0.8, 0.8),
    "green": (0.1, 0.6, 0.1),
}


def _finite_vector(value: Any, n: int, what: str) -> tuple[float, ...]:
    try:
        vec = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: expected {n} numbers, got {value!r}") from None
    if len(vec) != n:
        raise ConfigError(f"{what}: expected {n} numbers, got {len(vec)}")
    if not all(math.isfinite(v) for v in vec):
        raise ConfigError(f"{what}: values must be finite, got {value!r}")
    return vec


@dataclass(frozen=True)
class Obstacle:
    """A box obstacle standing on the ground.

    Attributes:
        name: any label (shown in Foxglove and figures).
        center: (x, y) of the box centre in the world frame [m].
        size: extents (sx, sy, sz) along the box's own axes [m], all > 0.
        yaw: rotation about world z [rad] (the files give ``yaw_deg``).
        color: rgb in 0..1; if omitted, a colour matching a known name (purple, gray, cyan, green)
            or gray.
        motion: how it moves (:class:`vortexnav.world.motion.Motion`), or None: it stands still
            (every obstacle of the paper's scenarios). ``center`` is where a moving one stands
            before it starts.
    """

    name: str
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    color: tuple[float, float, float] | None = None
    motion: Motion | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ConfigError(f"obstacle name must be a string, got {self.name!r}")
        label = f"obstacle {self.name!r}"
        if self.motion is not None and not isinstance(self.motion, Motion):
            raise ConfigError(f"{label}: motion must be a Motion, got {self.motion!r}")
        object.__setattr__(self, "center", _finite_vector(self.center, 2, f"{label}: center"))
        size = _finite_vector(self.size, 3, f"{label}: size")
        if min(size) <= 0:
            raise ConfigError(f"{label}: size: every extent must be > 0, got {list(size)}")
        object.__setattr__(self, "size", size)
        yaw = float(self.yaw)
        if not math.isfinite(yaw):
            raise ConfigError(f"{label}: yaw must be finite, got {self.yaw!r}")
        object.__setattr__(self, "yaw", yaw)
        if self.color is None:
            color = NAMED_COLORS.get(self.name.lower(), DEFAULT_OBSTACLE_COLOR)
        else:
            color = _finite_vector(self.color, 3, f"{label}: color")
            if not all(0.0 <= c <= 1.0 for c in color):
                raise ConfigError(f"{label}: color: rgb values must be in 0..1, got {color}")
        object.__setattr__(self, "color", color)

    @property
    def yaw_deg(self) -> float:
        return math.degrees(self.yaw)

    @property
    def moving(self) -> bool:
        """True when the obstacle has a motion."""
        return self.motion is not None

    def corners(self) -> np.ndarray:
        """(4, 2) footprint corners in the world frame, counter-clockwise."""
        return rectangle_corners(self.center, self.size[:2], self.yaw)


@dataclass(frozen=True)
class Poster:
    """A textured board standing upright, visual only (no collision shape: the scanner and
    contacts never see it), drawn by :func:`vortexnav.world.textures.poster_texture`.

    Attributes:
        center: (x, y, z) centre of the board in the world frame [m].
        yaw: direction of the board's normal (the side facing the path) about world z [rad].
        size: (width, height) [m].
        texture_seed: seed of its texture; texture_px: texture side [px]; shapes: shapes drawn.
    """

    center: tuple[float, float, float]
    yaw: float
    size: tuple[float, float]
    texture_seed: tuple[int, ...]
    texture_px: int = 128
    shapes: int = 24


@dataclass(frozen=True, eq=False)
class World:
    """The static world: taught path, features, sensors and robot.

    Attributes:
        path: the taught closed path.
        features: (n, 3) sphere centres in the world frame [m].
        feature_radius: sphere radius [m].
        camera, scanner, robot: sensor and body specs.
        seed: the seed the features were generated with.
        source_text: the TOML text ("" when built in Python); source_path: its file.
        name: a label; feature_color: rgb 0..1 of the spheres.
        posters: textured boards (the textured world; none in the paper's).
    """

    path: ClosedPath
    features: np.ndarray
    feature_radius: float
    camera: CameraSpec = field(default_factory=CameraSpec)
    scanner: ScannerSpec = field(default_factory=ScannerSpec)
    robot: RobotSpec = field(default_factory=RobotSpec)
    seed: int = 0
    source_text: str = ""
    source_path: str = ""
    name: str = ""
    feature_color: tuple[float, float, float] = DEFAULT_FEATURE_COLOR
    posters: tuple[Poster, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "posters", tuple(self.posters))
        feats = np.array(self.features, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(feats)):
            raise ConfigError("world features must be finite")
        feats.setflags(write=False)
        object.__setattr__(self, "features", feats)
        if not (math.isfinite(self.feature_radius) and self.feature_radius > 0):
            raise ConfigError(f"world feature_radius must be > 0, got {self.feature_radius}")

    @property
    def n_features(self) -> int:
        return len(self.features)

    @property
    def sha256(self) -> str:
        """SHA-256 of the world's TOML text: what a database records of the world it was taught
        in, and what a replay checks."""
        return hashlib.sha256(self.source_text.encode()).hexdigest()

    def drawn_by(self, renderer: str | None) -> World:
        """This world with its camera's frames drawn by ``renderer`` (a name of
        :data:`~vortexnav.world.specs.RENDERERS`) in place of its ``[camera] renderer``; None:
        this world. Its text and :attr:`sha256` stay as they are: what draws the frames is not
        what the world is, so a database taught with one renderer replays with the other.
        ConfigError for a renderer the project does not have."""
        if renderer is None or renderer == self.camera.renderer:
            return self
        if renderer not in RENDERERS:
            raise ConfigError(f"renderer must be one of {', '.join(RENDERERS)}, got {renderer!r}")
        return dataclasses.replace(self, camera=dataclasses.replace(self.camera, renderer=renderer))


@dataclass(frozen=True, eq=False)
class Scenario:
    """A world plus obstacles. Build one in Python or load it with :func:`load_scenario`."""

    name: str
    world: World
    obstacles: tuple[Obstacle, ...] = ()
    source_text: str = ""
    source_path: str = ""

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        seen = set()
        for ob in obstacles:
            if not isinstance(ob, Obstacle):
                raise ConfigError(f"scenario {self.name!r}: obstacles must be Obstacle, got {ob!r}")
            if ob.name in seen:
                raise ConfigError(f"scenario {self.name!r}: duplicate obstacle name {ob.name!r}")
            seen.add(ob.name)
        object.__setattr__(self, "obstacles", obstacles)


# --------------------------------------------------------------------------------------------
# strict TOML reading


class _Reader:
    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, where: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.file}: {where}: {msg}")

    def table(
        self,
        data: Any,
        where: str,
        required: Sequence[str] = (),
        optional: Sequence[str] = (),
    ) -> Mapping[str, Any]:
        if not isinstance(data, dict):
            raise self.fail(where or "(top level)", f"expected a table, got {type(data).__name__}")
        prefix = f"{where}." if where else ""
        unknown = sorted(set(data) - set(required) - set(optional))
        if unknown:
            known = ", ".join(sorted([*required, *optional]))
            raise self.fail(f"{prefix}{unknown[0]}", f"unknown key (known keys: {known})")
        for key in required:
            if key not in data:
                raise self.fail(f"{prefix}{key}", "missing required key")
        return data

    def number(
        self,
        value: Any,
        where: str,
        *,
        positive: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"expected a number, got {value!r}")
        try:
            x = float(value)
        except OverflowError:  # an integer beyond any float
            raise self.fail(where, f"must be finite, got {value!r}") from None
        if not math.isfinite(x):
            raise self.fail(where, f"must be finite, got {value!r}")
        if positive and x <= 0:
            raise self.fail(where, f"must be > 0, got {value!r}")
        if minimum is not None and x < minimum:
            raise self.fail(where, f"must be >= {minimum}, got {value!r}")
        if maximum is not None and x > maximum:
            raise self.fail(where, f"must be <= {maximum:g}, got {value!r}")
        return x

    def integer(
        self,
        value: Any,
        where: str,
        *,
        minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(where, f"must be >= {minimum}, got {value!r}")
        if maximum is not None and value > maximum:
            raise self.fail(where, f"must be <= {maximum}, got {value!r}")
        return int(value)

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"expected a string, got {value!r}")
        return value

    def vector(
        self,
        value: Any,
        where: str,
        n: int,
        *,
        positive: bool = False,
        bound: float = MAX_COORD_M,
    ) -> tuple:
        """``n`` finite numbers, each of magnitude <= ``bound``."""
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(where, f"expected an array of {n} numbers, got {_short(value)}")
        out = tuple(self.number(v, f"{where}[{i}]", positive=positive) for i, v in enumerate(value))
        for i, v in enumerate(out):
            if abs(v) > bound:
                raise self.fail(f"{where}[{i}]", f"must be within +-{bound:g}, got {v:g}")
        return out

    def points(
        self, value: Any, where: str, dim: int, min_count: int = 1, max_count: int = MAX_FEATURES
    ) -> np.ndarray:
        if not isinstance(value, list) or len(value) < min_count:
            raise self.fail(where, f"expected an array of at least {min_count} [{dim} numbers]")
        if len(value) > max_count:
            raise self.fail(where, f"at most {max_count} points, got {len(value)}")
        return np.array([self.vector(p, f"{where}[{i}]", dim) for i, p in enumerate(value)])

    def band(
        self,
        value: Any,
        where: str,
        *,
        minimum: float = 0.0,
        maximum: float = MAX_COORD_M,
        point: bool = False,
    ) -> tuple[float, float]:
        """[low, high] within [minimum, maximum]; ``point``: low == high allowed (one value)."""
        lo, hi = self.vector(value, where, 2)
        if lo < minimum or hi < lo or (hi == lo and not point) or hi > maximum:
            less = "<=" if point else "<"
            raise self.fail(
                where,
                f"expected [low, high] with {minimum:g} <= low {less} high <= {maximum:g}, "
                f"got {value}",
            )
        return lo, hi

    def color(self, value: Any, where: str) -> tuple[float, float, float]:
        rgb = self.vector(value, where, 3)
        if not all(0.0 <= c <= 1.0 for c in rgb):
            raise self.fail(where, f"rgb values must be in 0..1, got {value}")
        return rgb


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _read_toml(path: str | Path, label: str | None = None) -> tuple[str, dict[str, Any], str]:
    p = Path(path)
    name = label or str(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{name}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{name}: is a directory, not a TOML file") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{name}: not UTF-8 text ({err.reason})") from None
    except OSError as err:
        raise ConfigError(f"{name}: cannot read ({err.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{name}: TOML syntax error: {err}") from None
    return text, data, name


def inside_loop(path: ClosedPath, xy: np.ndarray) -> np.ndarray:
    """(n,) bool: whether each of the (n, 2) points lies inside the closed path (even-odd
    ray casting against the path's dense polyline)."""
    q = np.asarray(xy, dtype=float).reshape(-1, 2)
    a = path.points
    b = np.roll(a, -1, axis=0)
    # edge k crosses the horizontal line of point i iff min(y1, y2) <= y_i < max(y1, y2): with
    # the points sorted by y those are a contiguous range per edge, found by binary search
    order = np.argsort(q[:, 1], kind="stable")
    ys = q[order, 1]
    y1, y2 = a[:, 1], b[:, 1]
    start = np.searchsorted(ys, np.minimum(y1, y2), side="left")
    stop = np.searchsorted(ys, np.maximum(y1, y2), side="left")
    count = np.maximum(stop - start, 0)
    edge = np.repeat(np.arange(len(a)), count)  # one row per (edge, crossed point) pair
    first = np.cumsum(count) - count
    pt = order[start[edge] + np.arange(len(edge)) - first[edge]]
    x1, e_y1, x2, e_y2 = a[edge, 0], y1[edge], b[edge, 0], y2[edge]
    x_at = x1 + (q[pt, 1] - e_y1) * (x2 - x1) / (e_y2 - e_y1)  # the loop's own formula
    hits = np.bincount(pt[q[pt, 0] < x_at], minlength=len(q))
    return hits % 2 == 1


def generate_features(
    path: ClosedPath,
    rng: np.random.Generator,
    count: int,
    distance_m: tuple[float, float],
    height_m: tuple[float, float],
    side: str = "any",
) -> np.ndarray:
    """``count`` sphere centres (count, 3) uniform over the ground area whose horizontal distance
    to the path is in ``distance_m`` (and, for ``side`` "inside"/"outside", on that side of the
    loop), at heights uniform in ``height_m``. Deterministic for a given generator state
    (rejection sampling in batches of 1024)."""
    lo, hi = distance_m
    bb_min = path.points.min(axis=0) - hi
    bb_max = path.points.max(axis=0) + hi
    kept: list[np.ndarray] = []
    n = 0
    for batch in range(1000):
        if batch == 20 and n == 0:  # nothing accepted out of 20480 draws: the band is too thin
            break
        xy = rng.uniform(bb_min, bb_max, size=(1024, 2))
        keep = path.within(xy, lo, hi)  # (lo <= path.distance_to(xy) <= hi), the same bits
        if side != "any":
            keep &= inside_loop(path, xy) == (side == "inside")
        ok = xy[keep]
        kept.append(ok)
        n += len(ok)
        if n >= count:
            break
    if n < count:
        raise ConfigError(
            f"cannot place {count} features at {lo}..{hi} m from the path"
            + ("" if side == "any" else f" {side} the loop")
        )
    xy = np.concatenate(kept)[:count]
    z = rng.uniform(height_m[0], height_m[1], size=count)
    return np.column_stack((xy, z))


def _closed_polyline_distance(points: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(n,) distance [m] from the (n, 2) points ``xy`` to the closed polyline ``points``."""
    a = np.asarray(points, dtype=float)
    ab = np.roll(a, -1, axis=0) - a
    p = np.asarray(xy, dtype=float).reshape(-1, 1, 2)
    u = np.clip(((p - a) * ab).sum(axis=2) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return np.sqrt(((p - (a + u[..., None] * ab)) ** 2).sum(axis=2).min(axis=1))


def generate_posters(
    path: ClosedPath,
    rng: np.random.Generator,
    count: int,
    distance_m: tuple[float, float],
    side: str,
    spacing_m: float,
    twist_rad: float,
    taken: np.ndarray,
) -> np.ndarray:
    """``count`` poster placements (count, 3) as (x, y, yaw): centres uniform over the ground
    band ``distance_m`` from the path on ``side`` ("inside", "outside" or "any"), at least
    ``spacing_m`` from each other and from the (k, 2) centres already ``taken``; yaw turns the
    board's normal towards the nearest point of the path, then by a uniform twist in
    ±``twist_rad``. Deterministic for a given generator state.

    Placement is sequential and random, so a tight band can jam (the first boards leave gaps
    too small for the rest): then it starts again, drawing on from the same generator, up to
    ``_POSTER_ATTEMPTS`` times in all before the band is declared too small."""
    lo, hi = distance_m
    for _ in range(_POSTER_ATTEMPTS):
        out = _place_posters(path, rng, count, distance_m, side, spacing_m, twist_rad, taken)
        if len(out) == count:
            return np.array(out)
    raise ConfigError(
        f"cannot place {count} posters {spacing_m:g} m apart at {lo}..{hi} m from the path"
    )


_POSTER_ATTEMPTS = 10  # fresh starts of a jammed placement before the band counts as too small


def _place_posters(path, rng, count, distance_m, side, spacing_m, twist_rad, taken) -> list:
    """One sequential placement for :func:`generate_posters`: up to ``count`` (x, y, yaw),
    fewer when five batches of 1024 candidates in a row (or 50 in all) add none."""
    lo, hi = distance_m
    bb_min = path.points.min(axis=0) - hi
    bb_max = path.points.max(axis=0) + hi
    placed = [np.asarray(t, dtype=float) for t in np.asarray(taken, dtype=float).reshape(-1, 2)]
    out: list[tuple[float, float, float]] = []
    coarse = path.points[::10]  # chords of ~0.5 m: within a few mm of the path on gentle turns
    idle = 0
    for _ in range(50):
        n_before = len(out)
        if idle >= 5:  # five batches in a row without room for one more: the band is full
            break
        xy = rng.uniform(bb_min, bb_max, size=(1024, 2))
        d0 = _closed_polyline_distance(coarse, xy)
        xy = xy[(d0 >= lo - 0.1) & (d0 <= hi + 0.1)]
        d = path.distance_to(xy)
        keep = (d >= lo) & (d <= hi)
        if side != "any":
            keep &= inside_loop(path, xy) == (side == "inside")
        for q in xy[keep]:
            if placed and np.min(np.hypot(*(np.asarray(placed) - q).T)) < spacing_m:
                continue
            s, _ = path.project(q)
            px, py, _ = path.pose_at(s)
            yaw = math.atan2(py - q[1], px - q[0]) + float(rng.uniform(-twist_rad, twist_rad))
            placed.append(q)
            out.append((float(q[0]), float(q[1]), yaw))
            if len(out) == count:
                return out
        idle = idle + 1 if len(out) == n_before else 0
    return out


POSTER_KEYS = (
    "size_m",
    "bottom_m",
    "texture_px",
    "shapes",
    "twist_deg",
    "spacing_m",
    "outside",
    "inside",
)


def _parse_posters(r: _Reader, data: Any, path: ClosedPath, seed: int) -> tuple[Poster, ...]:
    """The ``[posters]`` table of a world file::

        [posters]
        size_m = [3.0, 2.0]     # width, height [m]
        bottom_m = 0.2          # lower edge above the ground [m] (default 0)
        texture_px = 128        # texture side [px] (default 128, 16..1024)
        shapes = 24             # shapes drawn per texture (default 24)
        twist_deg = 30.0        # random yaw away from facing the path, uniform +- (default 0)
        spacing_m = 4.0         # least distance between poster centres (default: the width)
        outside = { count = 40, distance_m = [6.0, 20.0] }   # per side of the loop
        inside = { count = 12, distance_m = [4.0, 12.0] }    # (at least one of the two)

    Placement draws from ``default_rng([seed, 2])``, so adding posters leaves the spheres of
    the same world exactly where they were; poster i's texture is seeded with
    ``(seed, 3, i)``."""
    tb = r.table(data, "posters", required=("size_m",), optional=POSTER_KEYS)
    width, height = r.vector(tb["size_m"], "posters.size_m", 2, positive=True)
    bottom = r.number(
        tb.get("bottom_m", 0.0), "posters.bottom_m", minimum=0.0, maximum=MAX_HEIGHT_M
    )
    texture_px = r.integer(tb.get("texture_px", 128), "posters.texture_px", minimum=16)
    if texture_px > 1024:
        raise r.fail("posters.texture_px", f"must be <= 1024, got {texture_px}")
    shapes = r.integer(tb.get("shapes", 24), "posters.shapes", minimum=0, maximum=MAX_POSTER_SHAPES)
    twist = r.number(tb.get("twist_deg", 0.0), "posters.twist_deg", minimum=0.0)
    if twist >= 90:
        raise r.fail("posters.twist_deg", f"must be < 90, got {twist}")
    spacing = r.number(tb.get("spacing_m", width), "posters.spacing_m", positive=True)
    if "outside" not in tb and "inside" not in tb:
        raise r.fail("posters", "give outside = {...} and/or inside = {...}")
    rng = np.random.default_rng([seed, 2])
    placed = np.zeros((0, 3))
    for side in ("outside", "inside"):  # this order: the generator is shared
        if side not in tb:
            continue
        g = r.table(tb[side], f"posters.{side}", required=("count", "distance_m"))
        count = r.integer(g["count"], f"posters.{side}.count", minimum=1, maximum=MAX_POSTERS)
        dist = r.band(g["distance_m"], f"posters.{side}.distance_m")
        if dist[0] < width / 2 + 1.0:
            raise r.fail(
                f"posters.{side}.distance_m",
                f"posters must stand >= width/2 + 1 m = {width / 2 + 1:g} m from the path",
            )
        new = generate_posters(
            path, rng, count, dist, side, spacing, math.radians(twist), placed[:, :2]
        )
        placed = np.vstack([placed, new])
    z = bottom + height / 2
    return tuple(
        Poster((x, y, z), yaw, (width, height), (seed, 3, i), texture_px, shapes)
        for i, (x, y, yaw) in enumerate(placed)
    )


def _height_band(r: _Reader, value: Any) -> tuple[float, float]:
    """``features.height_m``: [low, high] [m], or [h, h] for every sphere at height h."""
    return r.band(
        value, "features.height_m", minimum=-MAX_HEIGHT_M, maximum=MAX_HEIGHT_M, point=True
    )


def _generate(r: _Reader, where: str, path: ClosedPath, rng, count, dist, height, side):
    """:func:`generate_features`, its failure naming the file and the field."""
    try:
        return generate_features(path, rng, count, dist, height, side)
    except ConfigError as err:
        raise r.fail(f"{where}.distance_m", str(err)) from None


def features_in_view(
    path: ClosedPath, features: np.ndarray, camera: CameraSpec, robot: RobotSpec, step_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(s, counts): arc lengths every ``step_m`` along the path [m] and how many feature centres
    lie in the field of view of the camera (pan 0, no occlusion) of a robot on the path there."""
    s = np.arange(0.0, path.length, step_m)
    x, y, th = (np.asarray(a) for a in path.pose_at(s))
    fwd = np.stack([np.cos(th), np.sin(th)], axis=1)  # (m, 2)
    cam = np.stack([x, y], axis=1) + robot.delta * fwd
    rel = features[None, :, :2] - cam[:, None, :]  # (m, n, 2)
    depth = np.einsum("mnk,mk->mn", rel, fwd)
    lateral = rel[:, :, 0] * -fwd[:, None, 1] + rel[:, :, 1] * fwd[:, None, 0]
    up = features[None, :, 2] - robot.camera_height
    h_half = math.radians(camera.hfov_deg) / 2
    v_half = math.radians(camera.vfov_deg) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        seen = (
            (depth > camera.near)
            & (np.hypot(depth, lateral) < camera.far)
            & (np.abs(lateral) < depth * math.tan(h_half))
            & (np.abs(up) < depth * math.tan(v_half))
        )
    return s, seen.sum(axis=1)


MIN_FEATURES_IN_VIEW = 3  # fewer, and the image error rests on one or two points


def _check_visibility(r: _Reader, path: ClosedPath, feats, camera, robot) -> None:
    """No feature in view anywhere on the path is an error; a stretch with fewer than
    ``MIN_FEATURES_IN_VIEW`` is a warning naming where it starts."""
    if len(feats) == 0:
        raise r.fail("features", "the world has no feature")
    step = max(1.0, path.length / 2000)
    s, counts = features_in_view(path, np.asarray(feats, dtype=float), camera, robot, step)
    if counts.max(initial=0) == 0:
        raise r.fail(
            "features",
            "no feature is in the camera's field of view from any point of the path "
            "(every frame would be a key image with nothing to match)",
        )
    few = counts < MIN_FEATURES_IN_VIEW
    if few.any():
        log.warning(
            "%s: features: only %d feature(s) in the camera's view at s = %.1f m of the path "
            "(%d of %d stations every %.1f m have fewer than %d)",
            r.file,
            int(counts[few].min()),
            float(s[np.argmax(few)]),
            int(few.sum()),
            len(s),
            step,
            MIN_FEATURES_IN_VIEW,
        )


def _parse_path(r: _Reader, raw: Any) -> ClosedPath:
    """The ``[path]`` table: the periodic spline through its control points, sampled
    ``samples_per_m`` times a metre (the control polygon's length bounds the samples)."""
    pt = r.table(raw, "path", required=("control_points",), optional=("samples_per_m",))
    ctrl = r.points(
        pt["control_points"], "path.control_points", 2, min_count=3, max_count=MAX_CONTROL_POINTS
    )
    spm = r.number(
        pt.get("samples_per_m", 20),
        "path.samples_per_m",
        positive=True,
        minimum=MIN_SAMPLES_PER_M,
        maximum=MAX_SAMPLES_PER_M,
    )
    perimeter = float(np.linalg.norm(np.roll(ctrl, -1, axis=0) - ctrl, axis=1).sum())
    if perimeter * spm > MAX_PATH_SAMPLES:
        raise r.fail(
            "path.samples_per_m",
            f"{spm:g} samples per m over a {perimeter:.0f} m control polygon is more than "
            f"{MAX_PATH_SAMPLES} samples",
        )
    try:
        return ClosedPath.from_control_points(ctrl, samples_per_m=spm)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise r.fail("path.control_points", str(err)) from None


def _parse_features(
    r: _Reader, raw: Any, path: ClosedPath, seed: int
) -> tuple[float, tuple[float, float, float], np.ndarray]:
    """The ``[features]`` table: (radius [m], colour, centres (n, 3) [m]), the centres given
    as ``positions`` or generated (seeded by ``seed``) around ``path``, on either side of it
    (``count``, ``distance_m``) or per side (``outside`` / ``inside`` tables)."""
    ft = r.table(
        raw,
        "features",
        required=("radius",),
        optional=("color", "count", "distance_m", "height_m", "positions", "outside", "inside"),
    )
    radius = r.number(ft["radius"], "features.radius", positive=True, maximum=MAX_FEATURE_RADIUS_M)
    fcolor = r.color(ft["color"], "features.color") if "color" in ft else DEFAULT_FEATURE_COLOR
    generator_keys = [
        k for k in ("count", "distance_m", "height_m", "outside", "inside") if k in ft
    ]
    if "positions" in ft:
        if generator_keys:
            raise r.fail(
                f"features.{generator_keys[0]}",
                "give either positions or count/distance_m/height_m",
            )
        feats = r.points(ft["positions"], "features.positions", 3)
    elif "outside" in ft or "inside" in ft:
        feats = _features_by_side(r, ft, path, seed)
    else:
        for key in ("count", "distance_m", "height_m"):
            if key not in ft:
                raise r.fail(f"features.{key}", "missing (or give features.positions)")
        count = r.integer(ft["count"], "features.count", minimum=1, maximum=MAX_FEATURES)
        dist = r.band(ft["distance_m"], "features.distance_m", maximum=MAX_FEATURE_DISTANCE_M)
        height = _height_band(r, ft["height_m"])
        feats = _generate(
            r, "features", path, np.random.default_rng(seed), count, dist, height, "any"
        )
    return radius, fcolor, feats


def _features_by_side(r: _Reader, ft: Mapping[str, Any], path: ClosedPath, seed: int) -> np.ndarray:
    """The centres (n, 3) [m] of the ``features.outside`` and ``features.inside`` tables, drawn
    in this order from one generator seeded by ``seed``, at the ``features.height_m`` band."""
    for key in ("count", "distance_m"):
        if key in ft:
            raise r.fail(f"features.{key}", "give either count/distance_m or outside/inside")
    if "height_m" not in ft:
        raise r.fail("features.height_m", "missing")
    height = _height_band(r, ft["height_m"])
    rng = np.random.default_rng(seed)
    groups = []
    for side in ("outside", "inside"):  # this order: the generator is shared
        if side not in ft:
            continue
        g = r.table(ft[side], f"features.{side}", required=("count", "distance_m"))
        count = r.integer(g["count"], f"features.{side}.count", minimum=1, maximum=MAX_FEATURES)
        dist = r.band(
            g["distance_m"], f"features.{side}.distance_m", maximum=MAX_FEATURE_DISTANCE_M
        )
        groups.append(_generate(r, f"features.{side}", path, rng, count, dist, height, side))
    return np.concatenate(groups)


def _parse_spec(
    r: _Reader, top: Mapping[str, Any], cls, key: str, renames: Mapping[str, str] | None = None
):
    """The sensor or robot table ``key`` of ``top`` as a ``cls`` (its defaults when absent):
    integers, vectors, angles (``*_deg``: degrees, converted to radians when ``renames`` maps
    the key to a field of another name) and lengths, each within its bound."""
    if key not in top:
        return cls()
    renames = renames or {}
    names = [f for f in cls.__dataclass_fields__ if f not in renames.values()]
    names += list(renames)
    tb = r.table(top[key], key, optional=names)
    kwargs: dict[str, Any] = {}
    defaults = cls()
    for k, v in tb.items():
        where = f"{key}.{k}"
        target = renames.get(k, k)
        default = getattr(defaults, target)
        if isinstance(default, bool):  # pragma: no cover - no bool fields today
            raise r.fail(where, "unsupported")
        if isinstance(default, str):
            kwargs[target] = r.string(v, where)
            continue
        if isinstance(default, int):
            top_int = MAX_IMAGE_PX if k in ("width", "height") else MAX_SCAN_RAYS
            kwargs[target] = r.integer(v, where, minimum=1, maximum=top_int)
        elif isinstance(default, tuple):
            kwargs[target] = r.vector(v, where, len(default), bound=MAX_ROBOT_SIZE_M)
        elif k.endswith("_deg"):
            deg = r.number(v, where, minimum=-360.0, maximum=360.0)
            kwargs[target] = math.radians(deg) if target != k else deg
        else:
            bound = MAX_SENSOR_RANGE_M
            kwargs[target] = r.number(v, where, minimum=-bound, maximum=bound)
    try:
        return cls(**kwargs)
    except ValueError as err:
        raise r.fail(key, str(err)) from None


def _parse_world(text: str, data: dict[str, Any], label: str, source_path: str) -> World:
    r = _Reader(label)
    top = r.table(
        data,
        "",
        required=("path", "features"),
        optional=("name", "seed", "camera", "scanner", "robot", "description", "posters"),
    )
    name = r.string(top.get("name", Path(source_path).stem), "name")
    if "description" in top:
        r.string(top["description"], "description")
    seed = r.integer(top.get("seed", 0), "seed", minimum=0, maximum=2**63 - 1)
    path = _parse_path(r, top["path"])
    radius, fcolor, feats = _parse_features(r, top["features"], path, seed)
    posters = _parse_posters(r, top["posters"], path, seed) if "posters" in top else ()
    camera = _parse_spec(r, top, CameraSpec, "camera")
    scanner = _parse_spec(r, top, ScannerSpec, "scanner")
    robot = _parse_spec(r, top, RobotSpec, "robot", {"pan_limit_deg": "pan_limit"})
    if camera.far < 40:
        raise r.fail("camera.far", f"must be >= 40 m to see far features, got {camera.far}")
    _check_visibility(r, path, feats, camera, robot)
    return World(
        path=path,
        features=feats,
        feature_radius=radius,
        camera=camera,
        scanner=scanner,
        robot=robot,
        seed=seed,
        source_text=text,
        source_path=source_path,
        name=name,
        feature_color=fcolor,
        posters=posters,
    )


def parse_world(text: str, source_path: str | Path) -> World:
    """Parse world TOML ``text`` as if read from ``source_path`` (e.g. a recording's metadata)."""
    label = str(source_path)
    return _parse_world_text(text, label, label)


def recorded_world(meta: Mapping[str, str], source_path: str | Path) -> World:
    """The world of a recording's ``vortexnav`` metadata record ``meta`` (its ``world`` text,
    parsed as if read from ``source_path``), drawn as the recording's frames were: by its
    ``renderer`` when one is recorded (:meth:`World.drawn_by`), else by the world's own."""
    return parse_world(meta["world"], source_path).drawn_by(meta.get("renderer"))


def obstacle_on_path(
    path: ClosedPath,
    name: str,
    s: float,
    size: tuple[float, float, float],
    *,
    lateral: float = 0.0,
    yaw_to_path_deg: float = 0.0,
    color: tuple[float, float, float] | None = None,
) -> Obstacle:
    """A box placed relative to the taught path: centred at arc length ``s`` [m], ``lateral`` [m]
    to the left of the path (negative: right), its own x axis at ``yaw_to_path_deg`` from the
    path tangent (counter-clockwise). Handy for writing scenarios that really block the path."""
    x, y, th = path.pose_at(float(s))
    cx, cy = x - lateral * math.sin(th), y + lateral * math.cos(th)
    return Obstacle(name, (cx, cy), size, th + math.radians(yaw_to_path_deg), color)


def load_world(path: str | Path) -> World:
    """Load a world TOML file (see the module docstring). Raises ConfigError."""
    text, _, label = _read_toml(path)
    return _parse_world_text(text, label, str(path))


_WORLDS: OrderedDict[str, World] = OrderedDict()
"""The last ``_WORLDS_KEPT`` worlds parsed in this process, by TOML text (see
:func:`_parse_world_text`)."""
_WORLDS_KEPT = 8


def _parse_world_text(text: str, label: str, source_path: str) -> World:
    """The world of ``text``, read from ``source_path``. The path and the generated features
    are made once per process for one text (a sweep worker's teach, replay and metrics of one
    feature draw generate its features once): a :class:`World` is immutable (its arrays are
    read-only), so the cached one is handed out again, with this ``source_path``. Parse errors
    are never cached (they name ``label``); a world's warnings are logged once per process."""
    world = _WORLDS.get(text)
    if world is None:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{label}: TOML syntax error: {err}") from None
        world = _parse_world(text, data, label, source_path)
        _WORLDS[text] = world
        while len(_WORLDS) > _WORLDS_KEPT:
            _WORLDS.popitem(last=False)
    else:
        _WORLDS.move_to_end(text)
    if world.source_path != source_path:
        world = dataclasses.replace(world, source_path=source_path)
    return world


def _parse_motion(r: _Reader, tb: Mapping[str, Any], where: str) -> Motion | None:
    """The motion of the ``[[obstacles]]`` entry ``tb`` (at ``where``), or None when it has no
    motion key: ``velocity_mps = [vx, vy]`` (constant velocity), or ``waypoints = [[x, y], ...]``
    with ``speed_mps`` (one speed [m/s] for every leg, or one per leg) and ``end = "stop"`` (the
    default) or ``"loop"``; either with an optional ``trigger_distance_m``."""
    if not any(k in tb for k in MOTION_KEYS):
        return None
    trigger = None
    if "trigger_distance_m" in tb:
        key = f"{where}.trigger_distance_m"
        trigger = r.number(tb["trigger_distance_m"], key, positive=True, maximum=MAX_COORD_M)
    if "velocity_mps" in tb:
        for k in ("waypoints", "speed_mps", "end"):
            if k in tb:
                raise r.fail(f"{where}.{k}", "give either velocity_mps or waypoints with speed_mps")
        vel = r.vector(tb["velocity_mps"], f"{where}.velocity_mps", 2, bound=MAX_OBSTACLE_SPEED_MPS)
        return Motion(velocity=vel, trigger_distance_m=trigger)
    if "waypoints" not in tb:
        first = next(k for k in MOTION_KEYS if k in tb)
        raise r.fail(f"{where}.{first}", "a moving obstacle needs velocity_mps or waypoints")
    wps = r.points(tb["waypoints"], f"{where}.waypoints", 2, max_count=MAX_WAYPOINTS)
    end = r.string(tb.get("end", "stop"), f"{where}.end")
    if end not in MOTION_ENDS:
        raise r.fail(f"{where}.end", f"expected one of {', '.join(MOTION_ENDS)}, got {end!r}")
    n_legs = len(wps) + (end == "loop")
    if "speed_mps" not in tb:
        raise r.fail(f"{where}.speed_mps", "missing (waypoints need a speed)")
    raw = tb["speed_mps"]
    key = f"{where}.speed_mps"
    if isinstance(raw, list):
        if len(raw) != n_legs:
            raise r.fail(key, f"expected {n_legs} speeds (one per leg), got {len(raw)}")
        speeds = tuple(
            r.number(v, f"{key}[{i}]", positive=True, maximum=MAX_OBSTACLE_SPEED_MPS)
            for i, v in enumerate(raw)
        )
    else:
        speeds = (r.number(raw, key, positive=True, maximum=MAX_OBSTACLE_SPEED_MPS),) * n_legs
    return Motion(
        waypoints=tuple(map(tuple, wps)), speeds=speeds, end=end, trigger_distance_m=trigger
    )


def parse_scenario(text: str, source_path: str | Path, world: World | None = None) -> Scenario:
    """Parse scenario TOML ``text`` as if read from ``source_path`` (the world path is relative
    to it). ``world`` skips loading the named world (it is still checked to be a string)."""
    label = str(source_path)
    r = _Reader(label)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{label}: TOML syntax error: {err}") from None
    top = r.table(data, "", required=("world",), optional=("name", "description", "obstacles"))
    world_rel = r.string(top["world"], "world")
    name = r.string(top.get("name", Path(label).stem), "name")
    if "description" in top:
        r.string(top["description"], "description")
    raw = top.get("obstacles", [])
    if not isinstance(raw, list):
        raise r.fail("obstacles", "expected an array of tables ([[obstacles]])")
    if len(raw) > MAX_OBSTACLES:
        raise r.fail("obstacles", f"at most {MAX_OBSTACLES} obstacles, got {len(raw)}")
    obstacles = []
    names: dict[str, int] = {}
    for i, ob in enumerate(raw):
        where = f"obstacles[{i}]"
        tb = r.table(
            ob,
            where,
            required=("name", "center", "size"),
            optional=("yaw_deg", "color", *MOTION_KEYS),
        )
        oname = r.string(tb["name"], f"{where}.name")
        if oname in names:
            raise r.fail(
                f"{where}.name",
                f"duplicate obstacle name {oname!r} (also obstacles[{names[oname]}])",
            )
        names[oname] = i
        center = r.vector(tb["center"], f"{where}.center", 2)
        size = r.vector(tb["size"], f"{where}.size", 3, positive=True, bound=MAX_OBSTACLE_SIZE_M)
        yaw_deg = r.number(tb.get("yaw_deg", 0.0), f"{where}.yaw_deg", minimum=-1e4, maximum=1e4)
        yaw = math.radians(yaw_deg)
        color = r.color(tb["color"], f"{where}.color") if "color" in tb else None
        motion = _parse_motion(r, tb, where)
        obstacles.append(Obstacle(oname, center, size, yaw, color, motion))
    if world is None:
        world_path = Path(source_path).parent / world_rel
        try:
            world = load_world(world_path)
        except ConfigError as err:
            if not world_path.is_file():
                raise r.fail("world", f"world file {str(world_path)!r} not found") from None
            raise ConfigError(f"{label}: world: {err}") from None
    return Scenario(name, world, tuple(obstacles), source_text=text, source_path=label)


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario TOML file; its ``world`` is resolved relative to the file. Raises
    ConfigError."""
    text, _, label = _read_toml(path)
    return parse_scenario(text, label)


def referenced_world(scenario_path: str | Path) -> Path | None:
    """The world file a scenario file names (relative to it), or None when the file cannot be
    read or names none (the loaders then say why)."""
    try:
        data = tomllib.loads(Path(scenario_path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    world = data.get("world")
    return Path(scenario_path).parent / world if isinstance(world, str) else None


def load_world_or_scenario(path: str | Path) -> Scenario:
    """A scenario file, or a world file seen as a scenario with no obstacles."""
    text, data, label = _read_toml(path)
    if isinstance(data, dict) and "world" in data:
        return parse_scenario(text, label)
    world = _parse_world(text, data, label, str(path))
    return Scenario(world.name or Path(label).stem, world, (), text, str(path))
