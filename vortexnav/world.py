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

    [camera]      # optional; width, height, hfov_deg, near, far, min_pixels
    [scanner]     # optional; range_m, n_rays, fov_deg, mount_forward, mount_height
    [robot]       # optional; body_size, body_offset, delta, camera_height, pan_limit_deg

A **scenario** file names its world (relative to the scenario file) and lists obstacles, with the
fields fixed by DESIGN.md (``name``, ``center``, ``size``, ``yaw_deg``, optional ``color``), plus an
optional top-level ``name`` and ``description``.

Unknown keys, wrong types, NaN/inf, non-positive sizes, missing files and TOML syntax errors raise
:class:`~vortexnav.errors.ConfigError` with ``"<file>: <field>: <problem>"``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vortexnav.errors import ConfigError
from vortexnav.path import ClosedPath
from vortexnav.sim.camera import CameraSpec, RobotSpec, ScannerSpec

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
    """

    name: str
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    color: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ConfigError(f"obstacle name must be a string, got {self.name!r}")
        label = f"obstacle {self.name!r}"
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

    def corners(self) -> np.ndarray:
        """(4, 2) footprint corners in the world frame, counter-clockwise."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center)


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

    def __post_init__(self) -> None:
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
        for ob in obstacles:
            if not isinstance(ob, Obstacle):
                raise ConfigError(f"scenario {self.name!r}: obstacles must be Obstacle, got {ob!r}")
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
        self, value: Any, where: str, *, positive: bool = False, minimum: float | None = None
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"expected a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(where, f"must be finite, got {value!r}")
        if positive and x <= 0:
            raise self.fail(where, f"must be > 0, got {value!r}")
        if minimum is not None and x < minimum:
            raise self.fail(where, f"must be >= {minimum}, got {value!r}")
        return x

    def integer(self, value: Any, where: str, *, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(where, f"must be >= {minimum}, got {value!r}")
        return int(value)

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"expected a string, got {value!r}")
        return value

    def vector(self, value: Any, where: str, n: int, *, positive: bool = False) -> tuple:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(where, f"expected an array of {n} numbers, got {value!r}")
        return tuple(
            self.number(v, f"{where}[{i}]", positive=positive) for i, v in enumerate(value)
        )

    def points(self, value: Any, where: str, dim: int, min_count: int = 1) -> np.ndarray:
        if not isinstance(value, list) or len(value) < min_count:
            raise self.fail(where, f"expected an array of at least {min_count} [{dim} numbers]")
        return np.array([self.vector(p, f"{where}[{i}]", dim) for i, p in enumerate(value)])

    def band(self, value: Any, where: str, *, minimum: float = 0.0) -> tuple[float, float]:
        lo, hi = self.vector(value, where, 2)
        if lo < minimum or hi <= lo:
            raise self.fail(
                where, f"expected [low, high] with {minimum} <= low < high, got {value}"
            )
        return lo, hi

    def color(self, value: Any, where: str) -> tuple[float, float, float]:
        rgb = self.vector(value, where, 3)
        if not all(0.0 <= c <= 1.0 for c in rgb):
            raise self.fail(where, f"rgb values must be in 0..1, got {value}")
        return rgb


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
    inside = np.zeros(len(q), dtype=bool)
    for (x1, y1), (x2, y2) in zip(a, b, strict=True):
        crosses = (y1 > q[:, 1]) != (y2 > q[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x1 + (q[:, 1] - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (q[:, 0] < x_at)
    return inside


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
    for _ in range(1000):
        xy = rng.uniform(bb_min, bb_max, size=(1024, 2))
        d = path.distance_to(xy)
        keep = (d >= lo) & (d <= hi)
        if side != "any":
            keep &= inside_loop(path, xy) == (side == "inside")
        ok = xy[keep]
        kept.append(ok)
        n += len(ok)
        if n >= count:
            break
    else:  # pragma: no cover - needs a pathological band
        raise ConfigError(f"cannot place {count} features at {lo}..{hi} m from the path")
    xy = np.concatenate(kept)[:count]
    z = rng.uniform(height_m[0], height_m[1], size=count)
    return np.column_stack((xy, z))


def _parse_world(text: str, data: dict[str, Any], label: str, source_path: str) -> World:
    r = _Reader(label)
    top = r.table(
        data,
        "",
        required=("path", "features"),
        optional=("name", "seed", "camera", "scanner", "robot", "description"),
    )
    name = r.string(top.get("name", Path(source_path).stem), "name")
    if "description" in top:
        r.string(top["description"], "description")
    seed = r.integer(top.get("seed", 0), "seed", minimum=0)

    pt = r.table(top["path"], "path", required=("control_points",), optional=("samples_per_m",))
    ctrl = r.points(pt["control_points"], "path.control_points", 2, min_count=3)
    spm = r.number(pt.get("samples_per_m", 20), "path.samples_per_m", positive=True)
    try:
        path = ClosedPath.from_control_points(ctrl, samples_per_m=spm)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise r.fail("path.control_points", str(err)) from None

    ft = r.table(
        top["features"],
        "features",
        required=("radius",),
        optional=("color", "count", "distance_m", "height_m", "positions", "outside", "inside"),
    )
    radius = r.number(ft["radius"], "features.radius", positive=True)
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
        for key in ("count", "distance_m"):
            if key in ft:
                raise r.fail(f"features.{key}", "give either count/distance_m or outside/inside")
        if "height_m" not in ft:
            raise r.fail("features.height_m", "missing")
        height = r.band(ft["height_m"], "features.height_m")
        rng = np.random.default_rng(seed)
        groups = []
        for side in ("outside", "inside"):  # this order: the generator is shared
            if side not in ft:
                continue
            g = r.table(ft[side], f"features.{side}", required=("count", "distance_m"))
            count = r.integer(g["count"], f"features.{side}.count", minimum=1)
            dist = r.band(g["distance_m"], f"features.{side}.distance_m")
            groups.append(generate_features(path, rng, count, dist, height, side))
        feats = np.concatenate(groups)
    else:
        for key in ("count", "distance_m", "height_m"):
            if key not in ft:
                raise r.fail(f"features.{key}", "missing (or give features.positions)")
        count = r.integer(ft["count"], "features.count", minimum=1)
        dist = r.band(ft["distance_m"], "features.distance_m")
        height = r.band(ft["height_m"], "features.height_m")
        feats = generate_features(path, np.random.default_rng(seed), count, dist, height)

    def spec(cls, key: str, renames: Mapping[str, str] | None = None):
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
            if isinstance(default, int):
                kwargs[target] = r.integer(v, where, minimum=1)
            elif isinstance(default, tuple):
                kwargs[target] = r.vector(v, where, len(default))
            elif k.endswith("_deg") and target != k:
                kwargs[target] = math.radians(r.number(v, where))
            else:
                kwargs[target] = r.number(v, where)
        try:
            return cls(**kwargs)
        except ValueError as err:
            raise r.fail(key, str(err)) from None

    camera = spec(CameraSpec, "camera")
    scanner = spec(ScannerSpec, "scanner")
    robot = spec(RobotSpec, "robot", {"pan_limit_deg": "pan_limit"})
    if camera.far < 40:
        raise r.fail("camera.far", f"must be >= 40 m to see far features, got {camera.far}")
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
    )


def parse_world(text: str, source_path: str | Path) -> World:
    """Parse world TOML ``text`` as if read from ``source_path`` (e.g. a recording's metadata)."""
    label = str(source_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{label}: TOML syntax error: {err}") from None
    return _parse_world(text, data, label, label)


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
    text, data, label = _read_toml(path)
    return _parse_world(text, data, label, str(path))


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
    obstacles = []
    for i, ob in enumerate(raw):
        where = f"obstacles[{i}]"
        tb = r.table(ob, where, required=("name", "center", "size"), optional=("yaw_deg", "color"))
        oname = r.string(tb["name"], f"{where}.name")
        center = r.vector(tb["center"], f"{where}.center", 2)
        size = r.vector(tb["size"], f"{where}.size", 3, positive=True)
        yaw = math.radians(r.number(tb.get("yaw_deg", 0.0), f"{where}.yaw_deg"))
        color = r.color(tb["color"], f"{where}.color") if "color" in tb else None
        obstacles.append(Obstacle(oname, center, size, yaw, color))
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


def load_world_or_scenario(path: str | Path) -> Scenario:
    """A scenario file, or a world file seen as a scenario with no obstacles."""
    text, data, label = _read_toml(path)
    if isinstance(data, dict) and "world" in data:
        return parse_scenario(text, label)
    world = _parse_world(text, data, label, str(path))
    return Scenario(world.name or Path(label).stem, world, (), text, str(path))
