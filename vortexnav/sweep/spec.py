"""Sweep files (TOML): their fields, checked at the boundary, as a :class:`SweepSpec`."""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import os
import re
import tomllib
from dataclasses import dataclass
from dataclasses import fields as dataclass_fields
from pathlib import Path
from typing import Any

from vortexnav.errors import ConfigError, VortexnavError
from vortexnav.nav.logger import LOG_LEVELS
from vortexnav.nav.switching import SWITCH_RULES
from vortexnav.world.layouts import (
    KINDS,
    MAX_LAYOUTS,
    MAX_SLALOM_BOXES,
    RandomObstacles,
    slalom_fit,
)

log = logging.getLogger(__name__)


_TOP_KEYS = {
    "name",
    "description",
    "world",
    "db",
    "scenarios",
    "feature_seeds",
    "seeds",
    "avoidance",
    "avoidances",
    "switch_rules",
    "safety_stop",
    "primary_tasks",
    "methods",
    "max_time_s",
    "vision",
    "image_rate_hz",
    "log",
    "params",
    "random_obstacles",
    "features",
    "teach_rate_hz",
    "teach_odometry",
    "noise",
    "renderer",
}
_MOVING_BANDS = (
    "speed_mps",
    "vehicle_speed_mps",
    "timing_s",
    "cross_from_m",
    "head_on_trigger_m",
    "overtake_trigger_m",
)
_RANDOM_KEYS = {
    "count",
    "boxes",
    "boxes_max",
    "size_x",
    "size_y",
    "size_z",
    "offset_m",
    "spacing_m",
    "gap_m",
    "seed",
    "kind",
    "prefix",
    "start",
    "moving_kinds",
    *_MOVING_BANDS,
    "progress_mps",
}


@dataclass(frozen=True)
class SweepSpec:
    name: str
    file: Path
    world: Path
    scenarios: tuple[Path, ...]
    feature_seeds: tuple[int | None, ...] = (None,)
    seeds: tuple[int, ...] = (0,)
    avoidance: tuple[bool | str, ...] = (True,)  # True: vortex, False: none, or a method name
    max_time_s: float | None = None
    params: tuple[tuple[str, tuple[float, ...]], ...] = ()
    random_obstacles: tuple[RandomObstacles, ...] = ()  # groups of random layouts
    db: Path | None = None
    switch_rules: tuple[str, ...] = ("raw",)
    vision: str = "rendered"
    image_rate_hz: float | None = None
    safety_stop: tuple[bool, ...] = (False,)
    primary_tasks: tuple[str, ...] = ("paper",)
    log: str = "full"
    features: str = "ideal"  # the taught databases' front-end (vortexnav.vision.features)
    noise: tuple[tuple[str, float], ...] = ()  # every replay's noise levels (changed ones)
    teach_rate_hz: float | None = None  # image databases: the teach drive's rate (None: 30 Hz)
    #: (switch rule, primary task) pairs replacing the product switch_rules x primary_tasks
    methods: tuple[tuple[str, str], ...] | None = None
    #: image databases: the teach drive's odometry drift (OdometryDrift levels that differ
    #: from none), () for none
    teach_odometry: tuple[tuple[str, float], ...] = ()
    #: what draws the camera frames of every teach and replay (a name of
    #: vortexnav.nav.choices.RENDERERS), None: the world's [camera] renderer
    renderer: str | None = None

    def method_pairs(self) -> tuple[tuple[str, str], ...]:
        """The (switch rule, primary task) of every method the sweep runs: ``methods``, or
        every switch rule with every primary task."""
        if self.methods is not None:
            return self.methods
        return tuple(itertools.product(self.switch_rules, self.primary_tasks))


def _fail(file: Path, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{file}: {where}: {msg}")


def _int_list(file: Path, key: str, value: Any) -> tuple[int, ...]:
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value)
    ):
        raise _fail(file, key, f"expected a non-empty list of integers >= 0, got {value!r}")
    return tuple(value)


def _band(file: Path, key: str, value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(v, int | float) and math.isfinite(v) for v in value)
        or value[0] > value[1]
    ):
        raise _fail(file, key, f"expected [low, high] with low <= high, got {value!r}")
    return float(value[0]), float(value[1])


def _random_group(file: Path, where: str, raw: dict) -> RandomObstacles:
    """One ``[random_obstacles]`` table (unknown keys are errors)."""
    bad = set(raw) - _RANDOM_KEYS
    if bad:
        raise _fail(file, f"{where}.{sorted(bad)[0]}", "unknown key")
    kw: dict[str, Any] = {}
    for key in ("count", "boxes", "boxes_max", "seed", "start"):
        if key in raw:
            v = raw[key]
            if not isinstance(v, int) or isinstance(v, bool) or v < (key in ("count", "boxes")):
                raise _fail(file, f"{where}.{key}", f"bad integer {v!r}")
            kw[key] = v
    for key in ("size_x", "size_y", "size_z", "offset_m", "spacing_m", "gap_m"):
        if key in raw:
            kw[key] = _band(file, f"{where}.{key}", raw[key])
            if key != "offset_m" and kw[key][0] <= 0:
                raise _fail(file, f"{where}.{key}", "sizes must be > 0")
    if "kind" in raw and raw["kind"] not in KINDS:
        raise _fail(
            file, f"{where}.kind", f"expected one of {', '.join(KINDS)}, got {raw['kind']!r}"
        )
    if "prefix" in raw and not (
        isinstance(raw["prefix"], str) and re.fullmatch(r"[A-Za-z0-9_.]+", raw["prefix"])
    ):
        raise _fail(file, f"{where}.prefix", f"expected a plain name, got {raw['prefix']!r}")
    kw.update({k: raw[k] for k in ("kind", "prefix") if k in raw})
    kw.update(_moving_keys(file, where, raw))
    ro = RandomObstacles(**kw)
    if ro.kind == "boxes" and ro.boxes > 5:
        raise _fail(file, f"{where}.boxes", "at most 5 (one per fifth of the loop)")
    if ro.kind == "slalom" and ro.boxes < 2:
        raise _fail(file, f"{where}.boxes", "a slalom needs at least 2 boxes")
    for key in ("boxes", "boxes_max"):
        if ro.kind == "slalom" and getattr(ro, key) > MAX_SLALOM_BOXES:
            raise _fail(
                file, f"{where}.{key}", f"at most {MAX_SLALOM_BOXES}, got {getattr(ro, key)}"
            )
    if ro.start + ro.count > MAX_LAYOUTS:
        key = "start" if ro.start > ro.count else "count"
        raise _fail(
            file,
            f"{where}.{key}",
            f"layouts start + count = {ro.start + ro.count} are drawn in order, at most "
            f"{MAX_LAYOUTS} (split a larger study into groups with seeds of their own)",
        )
    return ro


def _moving_keys(file: Path, where: str, raw: dict) -> dict[str, Any]:
    """The ``moving`` kind's keys of a ``[random_obstacles]`` table (only with that kind):
    ``moving_kinds`` (a list of :data:`vortexnav.world.moving_layouts.MOVING_KINDS`) and the
    bands; speeds, distances > 0, a vehicle slower than the robot's desired speed."""
    from vortexnav.params import Params
    from vortexnav.world.moving_layouts import MOVING_KINDS

    given = [k for k in ("moving_kinds", "progress_mps", *_MOVING_BANDS) if k in raw]
    if given and raw.get("kind") != "moving":
        raise _fail(file, f"{where}.{given[0]}", 'applies to kind = "moving" only')
    kw: dict[str, Any] = {}
    if "moving_kinds" in raw:
        names = _choice_list(file, f"{where}.moving_kinds", raw["moving_kinds"], MOVING_KINDS)
        kw["moving_kinds"] = tuple(dict.fromkeys(names))
    for key in _MOVING_BANDS:
        if key in raw:
            kw[key] = _band(file, f"{where}.{key}", raw[key])
            if key != "timing_s" and kw[key][0] <= 0:
                raise _fail(file, f"{where}.{key}", "must be > 0")
    if "progress_mps" in raw:
        v = raw["progress_mps"]
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < math.inf:
            raise _fail(file, f"{where}.progress_mps", f"expected a speed > 0, got {v!r}")
        kw["progress_mps"] = float(v)
    v_hat = Params().v_hat
    if kw.get("vehicle_speed_mps", (0.0, 0.0))[1] >= v_hat:
        raise _fail(
            file,
            f"{where}.vehicle_speed_mps",
            f"a vehicle to overtake must be slower than the robot's desired speed {v_hat:g} m/s",
        )
    return kw


def _random_groups(file: Path, raw: Any, world: Path) -> tuple[RandomObstacles, ...]:
    """The ``[random_obstacles]`` table or ``[[random_obstacles]]`` tables of a spec; a slalom
    must fit on the loop of ``world`` (:func:`vortexnav.world.layouts.slalom_fit`)."""
    if isinstance(raw, dict):
        wheres = ["random_obstacles"]
        groups = (_random_group(file, wheres[0], raw),)
    elif isinstance(raw, list) and raw and all(isinstance(g, dict) for g in raw):
        wheres = [f"random_obstacles[{k}]" for k in range(len(raw))]
        groups = tuple(_random_group(file, w, g) for w, g in zip(wheres, raw, strict=True))
    else:
        raise _fail(file, "random_obstacles", "expected a table or an array of tables")
    prefixes = [g.prefix for g in groups]
    dup = sorted({p for p in prefixes if prefixes.count(p) > 1})
    if dup:
        raise _fail(file, "random_obstacles", f"prefix {dup[0]!r} used by two groups")
    if any(g.kind == "slalom" and g.count for g in groups):
        from vortexnav.world.files import load_world

        length = load_world(world).path.length  # parsed once per process (vortexnav.world)
        for where, g in zip(wheres, groups, strict=True):
            why = slalom_fit(g, length) if g.count else ""
            if why:
                raise _fail(file, f"{where}.spacing_m", why)
    return groups


def _input_path(file: Path, key: str, path: Path, *, folder: bool = False) -> Path:
    """The absolute, resolved ``path`` of a spec's input ``key`` (a file, or a ``folder``);
    ConfigError naming the spec and the key when it is not there or cannot be read."""
    # os.path.realpath, not Path.resolve: a symbolic link loop raises no RuntimeError
    p = Path(os.path.realpath(path))
    if p.is_dir() if folder else p.is_file():
        return p
    try:
        os.stat(p)
        why = "is a file, expected a folder" if folder else "is a folder, expected a file"
    except FileNotFoundError:
        why = "not found"
    except OSError as err:
        why = f"cannot be read ({err.strerror})"
    what = "database folder" if key == "db" else "file"
    raise _fail(file, key, f"{what} {str(p)!r} {why}")


def _read_toml(file: Path) -> dict[str, Any]:
    """The TOML table of ``file``; ConfigError when it cannot be read or parsed."""
    try:
        return tomllib.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{file}: file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{file}: cannot read ({err})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{file}: TOML syntax error: {err}") from None


def _world_and_scenarios(file: Path, data: dict) -> tuple[Path, tuple[Path, ...]]:
    """The resolved ``world`` file and ``scenarios`` files, relative to the spec's folder."""
    base = file.parent
    if not isinstance(data["world"], str):
        raise _fail(file, "world", "expected a path string")
    world = _input_path(file, "world", base / data["world"])
    scen = data["scenarios"]
    if not isinstance(scen, list) or not all(isinstance(s, str) for s in scen):
        raise _fail(file, "scenarios", "expected a list of paths")
    return world, tuple(_input_path(file, "scenarios", base / s) for s in scen)


def _bool_list(file: Path, key: str, value: Any) -> tuple[bool, ...]:
    """A non-empty list of booleans (``avoidance``, ``safety_stop``)."""
    if not isinstance(value, list) or not value or not all(isinstance(a, bool) for a in value):
        raise _fail(file, key, "expected a list of booleans")
    return tuple(value)


def _avoidances(file: Path, data: dict) -> tuple[bool | str, ...]:
    """The avoidance axis: ``avoidance`` (booleans: the vortex field or none) or
    ``avoidances`` (names of :data:`vortexnav.nav.avoidance.AVOIDANCE`), not both; "vortex"
    and "none" become True and False (the paper's runs keep their identities and ids)."""
    if "avoidances" not in data:
        return _bool_list(file, "avoidance", data.get("avoidance", [True]))
    if "avoidance" in data:
        raise _fail(file, "avoidances", "give avoidance (booleans) or avoidances, not both")
    from vortexnav.nav.avoidance import AVOIDANCE

    names = _choice_list(file, "avoidances", data["avoidances"], AVOIDANCE)
    if len(set(names)) != len(names):
        raise _fail(file, "avoidances", f"a method is given twice in {list(names)!r}")
    return tuple({"vortex": True, "none": False}.get(n, n) for n in names)


def _choice_list(file: Path, key: str, value: Any, choices) -> tuple[str, ...]:
    """A non-empty list of names among ``choices`` (``switch_rules``, ``primary_tasks``)."""
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(r, str) for r in value)
        or not set(value) <= set(choices)
    ):
        raise _fail(file, key, f"expected a list of {', '.join(choices)}, got {value!r}")
    return tuple(value)


def _params(file: Path, raw: Any) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """The ``[params]`` table: each parameter's values to sweep, each one checked by
    :meth:`vortexnav.params.Params.with_overrides`."""
    from vortexnav.params import Params

    if not isinstance(raw, dict):
        raise _fail(file, "params", "expected a table of lists")
    params = []
    for key, values in raw.items():
        if not isinstance(values, list) or not values:
            raise _fail(file, f"params.{key}", "expected a non-empty list")
        for v in values:
            try:
                Params().with_overrides({key: v})
            except VortexnavError as err:
                raise _fail(file, f"params.{key}", str(err)) from None
        params.append((key, tuple(float(v) for v in values)))
    return tuple(params)


def _db(file: Path, data: dict) -> Path | None:
    """The resolved ``db`` folder (relative to the spec's folder), or None; a database fixes
    the features, so it excludes ``feature_seeds``."""
    if "db" not in data:
        return None
    if not isinstance(data["db"], str):
        raise _fail(file, "db", "expected a path string")
    if "feature_seeds" in data:
        raise _fail(file, "db", "a database fixes the features: drop feature_seeds")
    return _input_path(file, "db", file.parent / data["db"], folder=True)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file (unknown keys are errors)."""
    file = Path(path)
    data = _read_toml(file)
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise _fail(file, sorted(unknown)[0], "unknown key")
    for key in ("world", "scenarios"):
        if key not in data:
            raise _fail(file, key, "missing")
    world, scenarios = _world_and_scenarios(file, data)
    fseeds: tuple[int | None, ...] = (None,)
    if "feature_seeds" in data:
        fseeds = _int_list(file, "feature_seeds", data["feature_seeds"])
    seeds = _int_list(file, "seeds", data["seeds"]) if "seeds" in data else (0,)
    avoid = _avoidances(file, data)
    safety = _bool_list(file, "safety_stop", data.get("safety_stop", [False]))
    max_time = data.get("max_time_s")
    if max_time is not None and not (
        isinstance(max_time, int | float) and math.isfinite(max_time) and max_time > 0
    ):
        raise _fail(file, "max_time_s", f"expected a number > 0, got {max_time!r}")
    params = _params(file, data.get("params", {}))
    ro = _random_groups(file, data["random_obstacles"], world) if "random_obstacles" in data else ()
    db = _db(file, data)
    rules = _choice_list(file, "switch_rules", data.get("switch_rules", ["raw"]), SWITCH_RULES)
    from vortexnav.nav.primary import PRIMARY_TASKS

    primaries = _choice_list(
        file, "primary_tasks", data.get("primary_tasks", ["paper"]), PRIMARY_TASKS
    )
    methods = _methods(file, data, PRIMARY_TASKS)
    vision, image_rate = _vision(file, data)
    log_level = data.get("log", "full")
    if log_level not in LOG_LEVELS:
        raise _fail(file, "log", f"expected one of {', '.join(LOG_LEVELS)}, got {log_level!r}")
    if log_level == "light" and image_rate:
        raise _fail(file, "image_rate_hz", 'asks for images, but log = "light" keeps none')
    features, noise = _features(file, data, vision, db), _noise(file, data)
    teach_rate = _teach_rate(file, data, features)
    teach_odometry = _teach_odometry(file, data, features)
    name = data.get("name", file.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise _fail(file, "name", f"expected a plain name, got {name!r}")
    return SweepSpec(
        name,
        file,
        world,
        scenarios,
        fseeds,
        seeds,
        avoid,
        None if max_time is None else float(max_time),
        params,
        ro,
        db,
        rules,
        vision,
        image_rate,
        safety,
        primaries,
        log_level,
        features,
        noise,
        teach_rate,
        methods,
        teach_odometry,
        _renderer(file, data),
    )


def with_renderer(spec: SweepSpec, renderer: str | None) -> SweepSpec:
    """``spec`` drawing every teach and replay with ``renderer`` in place of its own
    ``renderer`` (None: ``spec``); ConfigError for a renderer the project does not have."""
    if renderer is None:
        return spec
    return dataclasses.replace(spec, renderer=_renderer(spec.file, {"renderer": renderer}))


def _renderer(file: Path, data: dict) -> str | None:
    """``renderer``: what draws the frames of the sweep's teaches and replays, in place of the
    world's ``[camera] renderer`` (a study pinned to the renderer its results were drawn
    with); None when absent."""
    from vortexnav.nav.choices import RENDERERS

    value = data.get("renderer")
    if value is not None and value not in RENDERERS:
        raise _fail(file, "renderer", f"expected one of {', '.join(RENDERERS)}, got {value!r}")
    return value


def _methods(file: Path, data: dict, primaries) -> tuple[tuple[str, str], ...] | None:
    """``methods``: a list of tables ``{switch_rule = "robust", primary = "lateral"}`` (each key
    optional: "raw" and "paper"), the methods to compare instead of the product of
    ``switch_rules`` and ``primary_tasks`` (which it excludes); None when absent."""
    if "methods" not in data:
        return None
    for key in ("switch_rules", "primary_tasks"):
        if key in data:
            raise _fail(file, "methods", f"give methods or {key}, not both")
    raw = data["methods"]
    if not isinstance(raw, list) or not raw or not all(isinstance(m, dict) for m in raw):
        raise _fail(file, "methods", f"expected a non-empty list of tables, got {raw!r}")
    out = []
    for i, m in enumerate(raw):
        bad = set(m) - {"switch_rule", "primary"}
        if bad:
            raise _fail(file, f"methods[{i}].{sorted(bad)[0]}", "unknown key")
        rule, prim = m.get("switch_rule", "raw"), m.get("primary", "paper")
        if rule not in SWITCH_RULES:
            raise _fail(
                file,
                f"methods[{i}].switch_rule",
                f"expected one of {', '.join(SWITCH_RULES)}, got {rule!r}",
            )
        if prim not in primaries:
            raise _fail(
                file,
                f"methods[{i}].primary",
                f"expected one of {', '.join(primaries)}, got {prim!r}",
            )
        out.append((rule, prim))
    if len(set(out)) != len(out):
        raise _fail(file, "methods", "a method is given twice")
    return tuple(out)


def _teach_rate(file: Path, data: dict, features: str) -> float | None:
    """``teach_rate_hz``: the rate [Hz] of the teach drive an image database is built from
    (None, the default: the 30 Hz of ``vortexnav teach``). A slower drive renders and
    describes fewer frames; key images are then chosen among them."""
    if "teach_rate_hz" not in data:
        return None
    rate = data["teach_rate_hz"]
    if features == "ideal":
        raise _fail(file, "teach_rate_hz", "sets the teach rate of image databases: set features")
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not 1 <= rate <= 30:
        raise _fail(file, "teach_rate_hz", f"expected a number in [1, 30] Hz, got {rate!r}")
    return float(rate)


def _teach_odometry(file: Path, data: dict, features: str) -> tuple[tuple[str, float], ...]:
    """``[teach_odometry]``: the drift of the odometry an image database's teach drive records
    (:class:`vortexnav.nav.noise.OdometryDrift` levels: its key poses are that dead reckoning;
    Δ is then measured against the key images' true poses). () for none."""
    from vortexnav.nav.noise import OdometryDrift

    raw = _number_table(file, data, "teach_odometry", "odometry drift levels")
    if raw and features == "ideal":
        raise _fail(
            file, "teach_odometry", "drifts the teach drive of image databases: set features"
        )
    try:
        drift = OdometryDrift(**raw)
    except TypeError:
        known = ", ".join(f.name for f in dataclass_fields(OdometryDrift))
        raise _fail(file, "teach_odometry", f"unknown level; expected one of {known}") from None
    except VortexnavError as err:
        raise _fail(file, "teach_odometry", str(err)) from None
    return tuple((k, v) for k, v in drift.to_dict().items() if v != 0.0)


def _vision(file: Path, data: dict) -> tuple[str, float | None]:
    """The sweep's vision mode (``vision``, default "rendered") and, for analytic sweeps, the
    replays' ``image_rate_hz`` (default 0: no images; teaching renders at 2 Hz regardless)."""
    from vortexnav.nav.platform import VISION_MODES

    vision = data.get("vision", "rendered")
    if vision not in VISION_MODES:
        raise _fail(file, "vision", f"expected one of {', '.join(VISION_MODES)}, got {vision!r}")
    rate = data.get("image_rate_hz")
    if rate is not None:
        if vision != "analytic":
            raise _fail(file, "image_rate_hz", 'applies to vision = "analytic" only')
        if isinstance(rate, bool) or not isinstance(rate, int | float) or not rate >= 0:
            raise _fail(file, "image_rate_hz", f"expected a number >= 0, got {rate!r}")
        rate = float(rate)
    elif vision == "analytic":
        rate = 0.0
    return vision, rate


def _features(file: Path, data: dict, vision: str, db: Path | None) -> str:
    """The front-end of the databases the sweep teaches (``features``, default "ideal"): an
    image front-end (orb, sift) teaches each draw with a full recording and builds its database
    with ``build-db --features``; it needs rendered vision and no ``db`` (a database has its
    own front-end)."""
    from vortexnav.vision.features import FRONTENDS

    features = data.get("features", "ideal")
    if features not in FRONTENDS:
        raise _fail(file, "features", f"expected one of {', '.join(FRONTENDS)}, got {features!r}")
    if features != "ideal" and vision != "rendered":
        raise _fail(
            file,
            "features",
            f'{features} detects keypoints on rendered images: set vision = "rendered"',
        )
    if features != "ideal" and db is not None:
        raise _fail(file, "features", "a database has its own front-end: drop features or db")
    return features


def _number_table(file: Path, data: dict, key: str, what: str) -> dict:
    """The table ``key`` of the sweep file ({} when absent), every value a number (ConfigError
    naming ``key``, or ``key.name`` for a value, otherwise)."""
    raw = data.get(key, {})
    if not isinstance(raw, dict):
        raise _fail(file, key, f"expected a table of {what}")
    for name, value in raw.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(file, f"{key}.{name}", f"expected a number, got {value!r}")
    return raw


def _noise(file: Path, data: dict) -> tuple[tuple[str, float], ...]:
    """The ``[noise]`` table: noise levels of every replay of the sweep
    (:class:`vortexnav.nav.noise.NoiseSpec` fields), as (name, value) pairs of the levels that
    differ from no noise, in the spec's field order; () for none."""
    from vortexnav.nav.noise import NoiseSpec

    raw = _number_table(file, data, "noise", "noise levels")
    try:
        spec = NoiseSpec.from_dict(raw, "noise")
    except VortexnavError as err:
        raise _fail(file, "noise", str(err)) from None
    return tuple(spec.to_dict(changed_only=True).items())
