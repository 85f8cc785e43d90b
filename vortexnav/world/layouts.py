"""Random obstacle layouts on the taught path, by kind (the sweeps' ``[random_obstacles]``).

Every layout is a scenario of the usual format (``[[obstacles]]`` with ``name``, ``center``,
``size``, ``yaw_deg``), so a generated scenario is what a user would write by hand and a
hand-written one goes through the same checks (:func:`vortexnav.world.layouts.layout_check`).
Boxes are placed with :func:`vortexnav.world.obstacle_on_path` (arc length ``s`` along the path,
``lateral`` offset of the centre, left positive; yaw relative to the path tangent), never in the
first or last 5 m of the loop (start and home). Kinds:

- ``boxes`` (the default; the generator of the earlier studies, its random stream unchanged):
  ``boxes`` boxes on distinct fifths of the loop, extents ``size_x`` x ``size_y`` x ``size_z``,
  centre offset ``offset_m`` from the path, yaw 90 +- 45 deg to the path (across it). Layouts
  are not redrawn: whether they block and are passable is reported, not enforced.
- ``wall``: one wide box across the path (``size_x`` across it, ``size_y`` along it, yaw
  90 +- 15 deg), its centre offset ``offset_m`` from the path, still with a free way of at least
  the robot's width plus 0.2 m on one side within 4 m of the path.
- ``slalom``: ``boxes`` boxes (a list [low, high] draws their number) in one stretch of the
  loop, ``spacing_m`` apart along the path, on alternating sides: each centre ``offset_m`` (its
  absolute value) to the left, then to the right, ..., each close enough to block the path.
- ``gate``: two boxes on one normal of the path leaving a gap of ``gap_m`` between them, the
  gap's centre off the path by ``offset_m`` (absolute value, random side) so that one post
  still blocks the path: the robot must go through the gap. Posts ``size_x`` across,
  ``size_y`` along the path.
- ``moving``: one moving-obstacle scenario per layout (a pedestrian crossing, a walker
  head-on, a vehicle to overtake, a crossing beside a static box), drawn by
  :mod:`vortexnav.world.moving_layouts`.

``wall``, ``slalom`` and ``gate`` layouts are redrawn (same stream, up to ``MAX_TRIES``) until
:func:`~vortexnav.world.layouts.layout_check` says they block the taught path and are
passable, so each is an avoidance case and never a dead end (impassable ways are the safety
stop's case, ``datasets/scenarios/blocked/``).

Bounds (the time and memory a group may ask for): layouts ``start`` .. ``start + count - 1``
are drawn in order, so ``start + count`` is at most ``MAX_LAYOUTS``; a slalom has at most
``MAX_SLALOM_BOXES`` boxes, and its longest draw must fit on the loop outside the first and
last ``END_MARGIN_M`` (:func:`slalom_fit`).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from vortexnav.errors import ConfigError

KINDS = ("boxes", "wall", "slalom", "gate", "moving")
MAX_TRIES = 50  # redraws of a wall, slalom or gate until it blocks the path and is passable
END_MARGIN_M = 5.0  # no box in the first or last 5 m of the loop
MAX_LAYOUTS = 10_000  # start + count of a group: up to ~10 min of drawing for slaloms
MAX_SLALOM_BOXES = 20  # boxes of a slalom (each draw checks every box against the path)


@dataclass(frozen=True)
class RandomObstacles:
    """One group of random layouts (a ``[random_obstacles]`` table of a sweep file).

    Attributes:
        count: layouts; kind: one of :data:`KINDS`; boxes: boxes per layout (``boxes``,
            ``slalom``), for a slalom ``boxes_max`` > ``boxes`` draws it in [boxes, boxes_max];
        size_x, size_y, size_z: box extents drawn uniformly [m] (x across the path);
        offset_m: the centre's (gate: the gap's) lateral offset from the path [m];
        spacing_m: slalom boxes' spacing along the path [m]; gap_m: the gate's gap [m];
        seed: the group's random stream; prefix: scenario names ``{prefix}-0000`` ...;
        start: the group's first layout (layouts start .. start + count - 1 of the stream,
            named by their index: a study split into jobs gives the same layouts).
        moving_kinds, speed_mps, vehicle_speed_mps, timing_s, cross_from_m,
            head_on_trigger_m, overtake_trigger_m: the ``moving`` kind's draws
            (:mod:`vortexnav.world.moving_layouts`): its kinds, the pedestrians' and the
            vehicles' speeds [m/s], when a pedestrian reaches the path after R [s], how far
            from the path it starts [m], the head-on and overtake trigger distances [m];
        progress_mps: R's progress along the path [m/s] the crossings are timed for (0: the
            robot's desired speed v_hat).
    """

    count: int = 0
    boxes: int = 1
    size_x: tuple[float, float] = (0.8, 2.0)
    size_y: tuple[float, float] = (0.4, 1.0)
    size_z: tuple[float, float] = (1.0, 1.0)
    offset_m: tuple[float, float] = (-0.3, 0.3)
    seed: int = 0
    kind: str = "boxes"
    prefix: str = "random"
    boxes_max: int = 0
    spacing_m: tuple[float, float] = (4.0, 6.0)
    gap_m: tuple[float, float] = (1.2, 1.8)
    start: int = 0
    moving_kinds: tuple[str, ...] = ("crossing", "head-on", "overtake", "crossing-box")
    speed_mps: tuple[float, float] = (0.5, 1.5)
    vehicle_speed_mps: tuple[float, float] = (0.6, 1.4)
    timing_s: tuple[float, float] = (-0.3, 0.3)
    cross_from_m: tuple[float, float] = (3.0, 5.0)
    head_on_trigger_m: tuple[float, float] = (6.0, 12.0)
    overtake_trigger_m: tuple[float, float] = (3.0, 6.0)
    progress_mps: float = 0.0


Box = tuple[str, tuple[float, float], tuple[float, float, float], float]  # name, centre, size, yaw


def _box(path, name, s, size, lateral, yaw_to_path_deg) -> Box:
    from vortexnav.world.files import obstacle_on_path

    ob = obstacle_on_path(path, name, s, size, lateral=lateral, yaw_to_path_deg=yaw_to_path_deg)
    return name, (float(ob.center[0]), float(ob.center[1])), size, ob.yaw_deg


def _boxes(path, ro: RandomObstacles, rng) -> list[Box]:
    out = []
    slots = rng.permutation(5)[: ro.boxes]  # distinct fifths of the loop
    for b, slot in enumerate(slots):
        s = END_MARGIN_M + (slot + rng.uniform(0.1, 0.9)) * (path.length - 2 * END_MARGIN_M) / 5
        off = rng.uniform(*ro.offset_m)
        yaw_to_path = 90.0 + rng.uniform(-45.0, 45.0)
        size = (rng.uniform(*ro.size_x), rng.uniform(*ro.size_y), rng.uniform(*ro.size_z))
        out.append(_box(path, f"box{b}", s, size, off, yaw_to_path))
    return out


def _size(ro, rng) -> tuple[float, float, float]:
    return (rng.uniform(*ro.size_x), rng.uniform(*ro.size_y), rng.uniform(*ro.size_z))


def _wall(path, ro: RandomObstacles, rng) -> list[Box]:
    s = rng.uniform(END_MARGIN_M, path.length - END_MARGIN_M)
    size = _size(ro, rng)
    return [_box(path, "wall", s, size, rng.uniform(*ro.offset_m), 90.0 + rng.uniform(-15, 15))]


def _slalom(path, ro: RandomObstacles, rng) -> list[Box]:
    n = int(rng.integers(ro.boxes, max(ro.boxes, ro.boxes_max) + 1))
    gaps = rng.uniform(*ro.spacing_m, size=n - 1)
    span = float(gaps.sum())
    s0 = rng.uniform(END_MARGIN_M, path.length - END_MARGIN_M - span)
    side = rng.choice([-1.0, 1.0])
    out = []
    for b in range(n):
        s = s0 + float(gaps[:b].sum())
        off = side * (-1) ** b * abs(rng.uniform(*ro.offset_m))
        out.append(_box(path, f"slalom{b}", s, _size(ro, rng), off, 90.0 + rng.uniform(-20, 20)))
    return out


def _gate(path, ro: RandomObstacles, rng) -> list[Box]:
    s = rng.uniform(END_MARGIN_M, path.length - END_MARGIN_M)
    gap = rng.uniform(*ro.gap_m)
    centre = rng.choice([-1.0, 1.0]) * abs(rng.uniform(*ro.offset_m))
    out = []
    for b, sign in enumerate((-1.0, 1.0)):  # right post, left post (lateral: left positive)
        size = _size(ro, rng)
        off = centre + sign * (gap / 2 + size[0] / 2)  # the posts' x axes across the path
        out.append(_box(path, f"post{b}", s, size, off, 90.0))
    return out


_DRAW = {"wall": _wall, "slalom": _slalom, "gate": _gate}


def layout_boxes(path, ro: RandomObstacles, half_width: float) -> Iterator[list[Box]]:
    """The ``ro.count`` layouts of a group from ``ro.start`` on, each a list of (name, centre,
    size, yaw_deg).

    ``path``: the taught :class:`~vortexnav.world.path.ClosedPath`; ``half_width``: half the robot
    body's width [m], for the redraw test of the wall, slalom and gate kinds."""
    from vortexnav.world.layouts import layout_check

    if ro.kind == "moving":
        raise ConfigError("moving layouts are drawn by vortexnav.world.moving_layouts")
    rng = np.random.default_rng(ro.seed)
    xy = np.asarray(path.points, dtype=float)
    for i in range(ro.start + ro.count):
        if ro.kind == "boxes":
            boxes = _boxes(path, ro, rng)
            if i >= ro.start:
                yield boxes
            continue
        for _try in range(MAX_TRIES):
            boxes = _DRAW[ro.kind](path, ro, rng)
            footprints = [(c, sz[:2], math.radians(yaw)) for _, c, sz, yaw in boxes]
            if all(layout_check(xy, footprints, half_width)):
                break
        else:
            raise ConfigError(
                f"random_obstacles {ro.prefix!r}: no {ro.kind} layout blocking the path and "
                f"passable in {MAX_TRIES} draws: widen the bands"
            )
        if i >= ro.start:
            yield boxes


def slalom_fit(ro: RandomObstacles, path_length: float) -> str:
    """Why the longest slalom of ``ro`` does not fit on a loop of ``path_length`` [m] outside
    its first and last ``END_MARGIN_M`` ("" when it fits, or ``ro`` is not a slalom)."""
    if ro.kind != "slalom":
        return ""
    n = max(ro.boxes, ro.boxes_max)
    span = (n - 1) * ro.spacing_m[1]
    room = path_length - 2 * END_MARGIN_M
    if span <= room:
        return ""
    return (
        f"{n} boxes up to {ro.spacing_m[1]:g} m apart span up to {span:g} m, more than the "
        f"{max(room, 0.0):.1f} m of the {path_length:.1f} m loop outside its first and last "
        f"{END_MARGIN_M:g} m"
    )


def scenario_text(name: str, world: str, boxes: list[Box]) -> str:
    """A scenario TOML text (the format users write) for ``boxes``."""
    lines = [f'name = "{name}"', f'world = "{world}"']
    for bname, (cx, cy), size, yaw in boxes:
        lines += [
            "[[obstacles]]",
            f'name = "{bname}"',
            f"center = [{cx:.4f}, {cy:.4f}]",
            f"size = [{size[0]:.3f}, {size[1]:.3f}, {size[2]:.3f}]",
            f"yaw_deg = {yaw:.3f}",
        ]
    return "\n".join(lines) + "\n"


_ROWS = 2048  # path samples checked at a time (memory: rows x offsets x a few arrays)


def layout_check(
    path_xy: np.ndarray,
    boxes: Sequence[tuple[tuple[float, float], tuple[float, float], float]],
    half_width: float,
    margin: float = 0.1,
    reach: float = 4.0,
) -> tuple[bool, bool]:
    """(blocks, passable) of an obstacle layout, by geometry on the taught path.

    Args:
        path_xy: (n, 2) taught path samples [m] (closed loop, in order).
        boxes: ((cx, cy), (sx, sy), yaw) of each box footprint [m, rad].
        half_width: half the robot body's width [m].

    blocks: some box comes within ``half_width`` of the path (a robot replaying the taught path
    exactly, without avoidance, touches it). passable: at every path sample the normal line
    within +-``reach`` has a free run at least 2 (half_width + margin) wide, and those runs
    connect: a robot of that half width plus ``margin`` (the boxes grown by it) can drive from
    the path's start to its end, forward along it, beside it (on each normal, within the reach
    and within half the way to where it meets the normals of another part of the path: a small
    loop gives no short cut across it). A heuristic, not a path planner: a pocket open
    backwards passes it. A wall across the path and longer than the reach on both sides of it
    (a wall longer than the world) is impassable, however oblique. Impassable layouts are the
    safety stop's case. Memory and time are linear in the number of path samples.
    """
    p = np.asarray(path_xy, dtype=float)
    t = np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    normal = np.column_stack([-t[:, 1], t[:, 0]])
    offs = np.arange(-reach, reach + 1e-9, 0.02)
    lo, hi = _tube_of(p, normal, reach)
    need = int(np.ceil(2 * (half_width + margin) / 0.02))
    near = np.abs(offs) <= half_width
    way = _Way(int(np.argmin(np.abs(offs))), len(offs))
    blocks, wide = False, True
    for start in range(0, len(p), _ROWS):
        rows = slice(start, start + _ROWS)
        inside, grown = _footprints(p[rows], normal[rows], offs, boxes, half_width + margin)
        blocks = blocks or bool(inside[:, near].any())
        free = ~inside
        run = np.zeros(free.shape[0], dtype=int)
        best = np.zeros(free.shape[0], dtype=int)
        for j in range(free.shape[1]):
            run = np.where(free[:, j], run + 1, 0)
            best = np.maximum(best, run)
        wide = wide and bool((best >= need).all())
        beside = (offs >= lo[rows, None]) & (offs <= hi[rows, None])
        way.drive(~grown & beside)
    return blocks, wide and way.arrived()


def _footprints(p, normal, offs, boxes, grow: float) -> tuple[np.ndarray, np.ndarray]:
    """(inside, grown): (rows, offsets) bool, whether the point at each offset on each normal
    is inside a box, and inside a box grown by ``grow`` [m] on every side (each box tested on
    the normals that can reach it only)."""
    inside = np.zeros((len(p), len(offs)), dtype=bool)
    grown = np.zeros((len(p), len(offs)), dtype=bool)
    span = float(np.abs(offs).max())
    for (cx, cy), (sx, sy), yaw in boxes:
        centre = np.array([cx, cy], dtype=float)
        radius = math.hypot(sx / 2 + grow, sy / 2 + grow) + span + 1e-6  # (rounding)
        rows = np.flatnonzero(((p - centre) ** 2).sum(axis=1) <= radius**2)
        if not len(rows):
            continue
        d = p[rows, None, :] + offs[None, :, None] * normal[rows, None, :] - centre
        c, s = np.cos(yaw), np.sin(yaw)
        u = np.abs(d[..., 0] * c + d[..., 1] * s)
        v = np.abs(-d[..., 0] * s + d[..., 1] * c)
        inside[rows] |= (u <= sx / 2) & (v <= sy / 2)
        grown[rows] |= (u <= sx / 2 + grow) & (v <= sy / 2 + grow)
    return inside, grown


_TUBES: dict[tuple[bytes, float], tuple[np.ndarray, np.ndarray]] = {}
"""The last few paths' :func:`_tube`, by their samples' bytes and the reach (a layout is
redrawn and checked many times on one path)."""


def _tube_of(p: np.ndarray, normal: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    key = (hashlib.sha256(p.tobytes()).digest(), float(reach))
    if key not in _TUBES:
        while len(_TUBES) >= 4:
            _TUBES.pop(next(iter(_TUBES)))
        _TUBES[key] = _tube(p, normal, reach)
    return _TUBES[key]


def _tube(p: np.ndarray, normal: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi): per path sample, the offsets [m] along its normal (lo <= 0 <= hi, within
    +-``reach``) that are less than half the way to where the normal meets that of another
    sample (the point equidistant to both lies at |d|^2 / (2 |n . d|) along it, d the samples'
    difference). Only samples within 4 ``reach`` can matter; they are found in chunks of the
    path by their bounding box, so time and memory stay near linear in the samples."""
    n = len(p)
    lo, hi = np.full(n, -reach), np.full(n, reach)
    window = 4.0 * reach
    for start in range(0, n, 256):
        rows = slice(start, start + 256)
        q = p[rows]
        box_lo, box_hi = q.min(axis=0) - window, q.max(axis=0) + window
        cand = np.flatnonzero(((p >= box_lo) & (p <= box_hi)).all(axis=1))
        d = p[cand][None, :, :] - q[:, None, :]  # (rows, c, 2): other sample - this one
        along = np.einsum("rj,rcj->rc", normal[rows], d)
        dist2 = (d**2).sum(axis=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            meet = dist2 / (2.0 * np.abs(along))
        tiny = np.abs(along) <= 1e-12
        hi[rows] = np.minimum(hi[rows], 0.5 * np.where((along > 0) & ~tiny, meet, np.inf).min(1))
        lo[rows] = np.maximum(lo[rows], -0.5 * np.where((along < 0) & ~tiny, meet, np.inf).min(1))
    return lo, hi


class _Way:
    """A robot's way forward through the free cells of the path's normals, fed in order a block
    of samples at a time (:meth:`drive`): from the first sample's ``centre`` offset, forward one
    sample at a time and sideways within a sample's free run."""

    def __init__(self, centre: int, m: int) -> None:
        self.centre = centre
        self.reach = np.zeros(m, dtype=bool)
        self.reach[centre] = True
        self.started = False

    def drive(self, free: np.ndarray) -> None:
        reach = self.reach
        if not self.started:
            self.started = True
            if not free[0, self.centre]:
                reach[:] = False
        starts = free.copy()
        starts[:, 1:] &= ~free[:, :-1]
        runs = np.cumsum(starts, axis=1)  # each cell's free run, numbered along its normal
        single = runs[:, -1] == 1  # one free run: every free cell of the normal is reached
        for i in range(len(free)):
            row = free[i]
            seeds = reach & row
            if not seeds.any():
                reach = seeds
                break
            if single[i]:
                reach = row
                continue
            hit = np.zeros(runs[i, -1] + 1, dtype=bool)
            hit[runs[i][seeds]] = True
            reach = row & hit[runs[i]]
        self.reach = reach

    def arrived(self) -> bool:
        """Whether the way reaches the last sample at its centre offset (back on the path)."""
        return bool(self.reach[self.centre])
