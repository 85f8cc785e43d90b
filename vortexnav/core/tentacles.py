"""Tentacle-based obstacle avoidance over the local occupancy grid.

After the tentacles of Cherubini and Chaumette's follow-up work: a fan of circular arcs (the
*tentacles*) of curvatures kappa_j spread evenly over [-kappa_max, kappa_max] is drawn from R in
the robot frame (x' right, z' forward). Each tentacle classifies the obstacle points around it
in two bands: the *dangerous* band (within ``danger_width`` w_d of the arc: the robot's
half-width and a margin) and the *safe* band (out to ``safe_width`` w_s). A point that enters
the dangerous band collides at s, the first arc length at which it is within w_d of the arc; a
point that stays in the safe band (closest approach r at arc length s) counts as a collision
further away, s + l (d_s - s) with l = (r - w_d)/(w_s - w_d) growing from 0 at the dangerous
band's edge to 1 at the safe band's edge (where it no longer matters). The tentacle's *collision
distance* d_j is the smallest of these (inf when nothing is in its bands), and its *danger* is

    H_j = 0 if d_j >= d_s,   H_j = 1 if d_j <= d_d,
    H_j = activation(x, 1) with x = (d_s - d_j)/(d_s - d_d) in between

(:func:`vortexnav.core.activation.activation`, the paper's smooth step, applied to the collision
distance instead of the heading). The *safest* tentacle has the smallest danger; among those
within a tolerance of it, the one whose curvature is closest to the current tentacle's (then
the left one, for a deterministic choice in a symmetric scene).

Prediction: obstacle points may carry a velocity (world velocity expressed in the robot frame
[m/s]); a point is then compared with the arc's point at arc length s where it will be when the
robot gets there, moved by u s / v for the robot's speed v.

Curvature kappa is counter-clockwise positive (a positive kappa turns left, towards -x'), as the
angles of :mod:`vortexnav.core`. A tentacle of curvature kappa turns through at most
``max_turn`` [rad]: its length is min(length, max_turn/|kappa|).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from vortexnav.core.activation import activation


@dataclass(frozen=True)
class TentacleSpec:
    """The tentacle fan and its classification. Lengths in metres, curvatures in 1/m.

    Attributes:
        n: number of tentacles (odd: the middle one is straight).
        kappa_max: largest curvature |kappa| [1/m].
        length: arc length of the straight tentacle [m] (the grid's forward extent).
        max_turn: the largest heading change along a tentacle [rad].
        step: arc-length spacing of the points sampled along a tentacle [m].
        danger_width: half-width of the dangerous band [m].
        safe_width: half-width of the safe band [m] (> danger_width).
        d_danger: collision distance at and under which the danger is 1 [m].
        d_safe: collision distance at and over which the danger is 0 [m] (> d_danger).
    """

    n: int = 21
    kappa_max: float = 0.8
    length: float = 3.5
    max_turn: float = math.pi / 2
    step: float = 0.05
    danger_width: float = 0.4
    safe_width: float = 0.8
    d_danger: float = 1.2
    d_safe: float = 3.0

    def __post_init__(self) -> None:
        if self.n < 1 or self.n % 2 == 0:
            raise ValueError(f"the number of tentacles must be odd and >= 1, got {self.n}")
        for name in ("kappa_max", "length", "max_turn", "step", "danger_width", "d_danger"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"tentacle {name} must be > 0, got {value}")
        if not self.safe_width > self.danger_width:
            raise ValueError("tentacle safe_width must be > danger_width")
        if not (math.isfinite(self.d_safe) and self.d_safe > self.d_danger):
            raise ValueError("tentacle d_safe must be > d_danger")

    @property
    def kappas(self) -> np.ndarray:
        """(n,) curvatures, from -kappa_max to kappa_max, exactly mirrored about 0 [1/m]."""
        m = self.n // 2
        if m == 0:
            return np.zeros(1)
        return self.kappa_max * (np.arange(-m, m + 1) / m)

    @property
    def straight(self) -> int:
        """Index of the straight tentacle (kappa = 0)."""
        return self.n // 2


class TentacleDanger(NamedTuple):
    """What the tentacles give for one set of obstacle points.

    distance: (n,) collision distance of each tentacle [m] (inf: clear); danger: (n,) H_j in
    [0, 1]; best: index of the safest tentacle; kappa: its curvature [1/m].
    """

    distance: np.ndarray
    danger: np.ndarray
    best: int
    kappa: float


def arc_points(kappa: float, s: np.ndarray) -> np.ndarray:
    """Points of the arc of curvature ``kappa`` [1/m] from R, heading forward, at arc lengths
    ``s`` (m,) [m]: (m, 2) as (x', z') [m]. kappa = 0 is the segment x' = 0, z' = s."""
    s = np.asarray(s, dtype=float)
    if kappa == 0.0:
        return np.stack([np.zeros_like(s), s], axis=1)
    a = kappa * s
    return np.stack([-(1.0 - np.cos(a)) / kappa, np.sin(a) / kappa], axis=1)


@functools.lru_cache(maxsize=8)
def tentacle_samples(spec: TentacleSpec) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """For each tentacle: (arc lengths (m_j,) [m], points (m_j, 2) as (x', z') [m]), sampled
    every ``spec.step`` from 0 to the tentacle's length (read-only arrays, shared)."""
    out = []
    for kappa in spec.kappas:
        k = float(kappa)
        length = spec.length if k == 0.0 else min(spec.length, spec.max_turn / abs(k))
        m = max(1, math.ceil(length / spec.step - 1e-9))
        s = np.linspace(0.0, length, m + 1)
        pts = arc_points(k, s)
        for a in (s, pts):
            a.setflags(write=False)
        out.append((s, pts))
    return tuple(out)


def collision_distances(
    spec: TentacleSpec,
    points: np.ndarray,
    velocities: np.ndarray | None = None,
    speed: float = 0.0,
) -> np.ndarray:
    """Collision distance d_j of every tentacle (see the module docstring).

    Args:
        spec: the tentacles.
        points: (p, 2) obstacle points as (x', z') in the robot frame [m] (e.g. occupied cell
            centres).
        velocities: (p, 2) their velocities in the robot frame's axes [m/s], or None (static).
        speed: the robot's speed along the tentacles [m/s]; with velocities, a point is moved
            by u s / speed for the arc point at s (no move when speed <= 0).

    Returns:
        (n,) distances [m], inf for a tentacle with no point in its bands.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.full(spec.n, np.inf)
    if not len(pts):
        return out
    moving = velocities is not None and speed > 0.0
    vel = np.asarray(velocities, dtype=float).reshape(-1, 2) / speed if moving else None
    w_d, w_s = spec.danger_width, spec.safe_width
    for j, (s, arc) in enumerate(tentacle_samples(spec)):
        # (p, m) distances from each point (moved to when the robot reaches s) to arc point s
        dx = pts[:, None, 0] - arc[None, :, 0]
        dz = pts[:, None, 1] - arc[None, :, 1]
        if vel is not None:
            dx = dx + vel[:, None, 0] * s[None, :]
            dz = dz + vel[:, None, 1] * s[None, :]
        d = np.hypot(dx, dz)
        k = np.argmin(d, axis=1)
        r = d[np.arange(len(pts)), k]
        near = r < w_s
        if not near.any():
            continue
        inside = d[near] <= w_d  # (q, m): where the robot would touch the point
        s_close = s[k[near]]
        s_first = s[np.argmax(inside, axis=1)]  # the first arc point within the band
        lam = np.clip((r[near] - w_d) / (w_s - w_d), 0.0, 1.0)
        safe_band = s_close + lam * np.maximum(spec.d_safe - s_close, 0.0)
        out[j] = float(np.min(np.where(inside.any(axis=1), s_first, safe_band)))
    return out


def danger(spec: TentacleSpec, distance: float) -> float:
    """H_j of a collision distance [m]: 1 at and under d_danger, 0 at and over d_safe (and for
    inf), the activation's smooth step between; non-increasing in the distance."""
    d = float(distance)
    if d >= spec.d_safe:
        return 0.0
    if d <= spec.d_danger:
        return 1.0
    return activation((spec.d_safe - d) / (spec.d_safe - spec.d_danger), 1.0)


def safest(spec: TentacleSpec, dangers: np.ndarray, current: int, tol: float = 0.05) -> int:
    """Index of the safest tentacle: among those whose danger is within ``tol`` of the least,
    the one whose curvature is closest to the ``current`` tentacle's, then the larger
    curvature (left)."""
    kappas = spec.kappas
    dangers = np.asarray(dangers, dtype=float)
    ok = dangers <= dangers.min() + tol
    far = np.where(ok, np.abs(kappas - kappas[current]), np.inf)
    order = np.lexsort((-kappas, far))
    return int(order[0])


def evaluate(
    spec: TentacleSpec,
    points: np.ndarray,
    velocities: np.ndarray | None = None,
    speed: float = 0.0,
    current: int | None = None,
) -> TentacleDanger:
    """Collision distances, dangers and the safest tentacle for obstacle ``points`` (p, 2)
    [m] (optionally moving at ``velocities`` (p, 2) [m/s], the robot at ``speed`` [m/s]);
    ``current`` is the index of the tentacle the robot follows (the straight one by default)."""
    dist = collision_distances(spec, points, velocities, speed)
    dangers = np.array([danger(spec, d) for d in dist])
    cur = spec.straight if current is None else current
    best = safest(spec, dangers, cur)
    return TentacleDanger(dist, dangers, best, float(spec.kappas[best]))


def occupied_points(centres: tuple[np.ndarray, np.ndarray], mu: np.ndarray) -> np.ndarray:
    """Centres (p, 2) as (x', z') [m] of the grid cells with mu > 0; ``centres`` is
    :attr:`vortexnav.core.grid.GridSpec.centres`, ``mu`` (n_z, n_x)."""
    occ = np.asarray(mu) > 0
    x, z = centres
    return np.stack([x[occ], z[occ]], axis=1)
