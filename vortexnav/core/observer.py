"""An obstacle velocity observer: scan clusters tracked by constant-velocity Kalman filters.

Each scan's hit points, in the world frame, are clustered by single linkage (two points closer
than ``gap`` are in the same cluster); each cluster's centroid is a measurement of an obstacle's
position. A track holds the state [x, y, vx, vy] [m, m/s] of one obstacle and its 4x4
covariance, predicted with the constant-velocity model over the scan period (white-noise
acceleration of standard deviation ``accel_sigma``) and corrected with the centroid
(measurement noise ``meas_sigma`` on x and y). Association is greedy nearest neighbour: the
closest (track, cluster) pairs first, a pair farther than ``gate`` from the track's prediction
never matched. A cluster left unmatched starts a track at rest (velocity variance
``init_speed_sigma`` ^ 2); a track unmatched for more than ``max_misses`` scans is dropped; a
track is *confirmed* after ``min_hits`` updates.

A centroid measures the visible face of an obstacle, which shifts as the robot moves around a
static one: static obstacles get apparent velocities, which is why a user of the tracks should
ignore speeds under a threshold. With ``static_lag`` > 0 (off by default) the observer also
compares each matched cluster's points with those of the same track ``static_lag`` scans
before: when the median distance from each point to the nearest earlier one is under
``static_gap``, the surface it sees has not moved (the hit points of a static box slide along
its faces, not off them) and the track is corrected with a zero-velocity measurement
(``static_sigma`` on vx and vy).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ObserverSpec:
    """The observer's numbers (SI units).

    Attributes:
        gap: single-linkage distance of the clustering [m].
        min_points: clusters with fewer points are ignored.
        gate: largest distance between a track's predicted position and a cluster centroid
            that may be associated [m].
        accel_sigma: std of the white-noise acceleration of the motion model [m/s^2].
        meas_sigma: std of a centroid's x and y [m].
        init_speed_sigma: std of a new track's velocity [m/s].
        max_misses: a track unmatched for more scans than this is dropped.
        min_hits: updates before a track is confirmed.
        static_lag: scans back to compare a cluster's points with (0: no static test).
        static_gap: median nearest-point distance under which the surface is static [m].
        static_sigma: std of the zero-velocity measurement of a static surface [m/s].
    """

    gap: float = 0.3
    min_points: int = 2
    gate: float = 1.0
    accel_sigma: float = 2.0
    meas_sigma: float = 0.05
    init_speed_sigma: float = 2.0
    max_misses: int = 5
    min_hits: int = 3
    static_lag: int = 0
    static_gap: float = 0.05
    static_sigma: float = 0.05

    def __post_init__(self) -> None:
        for name in ("gap", "gate", "accel_sigma", "meas_sigma", "init_speed_sigma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"observer {name} must be > 0, got {getattr(self, name)}")
        if self.static_lag < 0 or not (self.static_gap > 0 and self.static_sigma > 0):
            raise ValueError("observer static_lag must be >= 0, static_gap, static_sigma > 0")
        if self.min_points < 1 or self.max_misses < 0 or self.min_hits < 1:
            raise ValueError("observer min_points, min_hits must be >= 1, max_misses >= 0")


def clusters(points: np.ndarray, gap: float) -> list[np.ndarray]:
    """Single-linkage clusters of ``points`` (n, 2) [m]: a list of index arrays (increasing),
    ordered by their smallest index; two points closer than ``gap`` [m] share a cluster."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    n = len(pts)
    if n == 0:
        return []
    d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    adj = d < gap
    label = np.full(n, -1)
    out = []
    for start in range(n):
        if label[start] >= 0:
            continue
        label[start] = len(out)
        frontier = np.array([start])
        while len(frontier):
            nxt = np.flatnonzero(adj[frontier].any(axis=0) & (label < 0))
            label[nxt] = len(out)
            frontier = nxt
        out.append(np.flatnonzero(label == len(out)))
    return out


def predict(x: np.ndarray, P: np.ndarray, dt: float, accel_sigma: float):
    """Constant-velocity prediction of state x (4,) [x, y, vx, vy] and covariance P (4, 4)
    over ``dt`` [s]: (x (4,), P (4, 4))."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    g = np.array([0.5 * dt * dt, 0.5 * dt * dt, dt, dt])
    q = accel_sigma**2
    Q = np.zeros((4, 4))
    for a, b in ((0, 0), (0, 2), (2, 0), (2, 2)):
        Q[a, b] = Q[a + 1, b + 1] = g[a] * g[b] * q
    return F @ x, F @ P @ F.T + Q


def _update(x: np.ndarray, P: np.ndarray, z: np.ndarray, Hm: np.ndarray, sigma: float):
    """Kalman update of (x (4,), P (4, 4)) with a measurement z (2,) = Hm (2, 4) x, noise
    std ``sigma`` on each component."""
    S = Hm @ P @ Hm.T + np.eye(2) * sigma**2
    K = P @ Hm.T @ np.linalg.inv(S)
    x = x + K @ (np.asarray(z, dtype=float) - Hm @ x)
    P = (np.eye(4) - K @ Hm) @ P
    return x, 0.5 * (P + P.T)


def correct(x: np.ndarray, P: np.ndarray, z: np.ndarray, meas_sigma: float):
    """Kalman update of (x (4,), P (4, 4)) with a position measurement z (2,) [m]."""
    Hm = np.zeros((2, 4))
    Hm[0, 0] = Hm[1, 1] = 1.0
    return _update(x, P, z, Hm, meas_sigma)


def correct_velocity(x: np.ndarray, P: np.ndarray, z: np.ndarray, sigma: float):
    """Kalman update of (x (4,), P (4, 4)) with a velocity measurement z (2,) [m/s]."""
    Hm = np.zeros((2, 4))
    Hm[0, 2] = Hm[1, 3] = 1.0
    return _update(x, P, z, Hm, sigma)


@dataclass(frozen=True)
class Track:
    """One tracked obstacle: ``id``, state x (4,) [x, y, vx, vy] [m, m/s] in the world frame,
    covariance P (4, 4), ``hits`` (updates), ``misses`` (scans since the last update)."""

    id: int
    x: np.ndarray
    P: np.ndarray
    hits: int = 1
    misses: int = 0

    @property
    def position(self) -> np.ndarray:
        return self.x[:2]

    @property
    def velocity(self) -> np.ndarray:
        return self.x[2:]


@dataclass
class Observer:
    """Tracks the obstacles of successive scans (mutable: :meth:`update` advances it).

    Args:
        spec: the observer's numbers.
    """

    spec: ObserverSpec = field(default_factory=ObserverSpec)
    tracks: list[Track] = field(default_factory=list)
    next_id: int = 0
    cluster_track: list[int] = field(default_factory=list)
    history: dict[int, list[np.ndarray]] = field(default_factory=dict)

    def update(self, points_world: np.ndarray, dt: float) -> list[np.ndarray]:
        """Feed one scan's hit points (n, 2) in the world frame [m], ``dt`` [s] after the last
        one; returns the clusters (index arrays into the points) and updates the tracks
        (``cluster_track`` then maps each cluster to the id of its track)."""
        sp = self.spec
        pts = np.asarray(points_world, dtype=float).reshape(-1, 2)
        groups = [g for g in clusters(pts, sp.gap) if len(g) >= sp.min_points]
        centroids = np.array([pts[g].mean(axis=0) for g in groups]).reshape(-1, 2)
        predicted = [Track(t.id, *predict(t.x, t.P, dt, sp.accel_sigma), t.hits, t.misses)
                     for t in self.tracks]  # fmt: skip
        pairs = _associate([t.position for t in predicted], centroids, sp.gate)
        kept, ids = [], [-1] * len(groups)
        for i, t in enumerate(predicted):
            c = pairs.get(i)
            if c is None:
                if t.misses + 1 <= sp.max_misses:
                    kept.append(Track(t.id, t.x, t.P, t.hits, t.misses + 1))
                continue
            x, P = correct(t.x, t.P, centroids[c], sp.meas_sigma)
            if sp.static_lag:
                x, P = self._static_test(t.id, pts[groups[c]], x, P)
            kept.append(Track(t.id, x, P, t.hits + 1, 0))
            ids[c] = t.id
        matched = set(pairs.values())
        for c in range(len(groups)):
            if c not in matched:
                kept.append(self._new_track(centroids[c]))
                ids[c] = kept[-1].id
        self.tracks = kept
        self.cluster_track = ids
        if sp.static_lag:
            alive = {t.id for t in kept}
            self.history = {k: h for k, h in self.history.items() if k in alive}
        return groups

    def _static_test(self, track_id: int, points: np.ndarray, x: np.ndarray, P: np.ndarray):
        """(x, P) after the static-surface test of a track's cluster ``points`` (k, 2) [m]."""
        sp = self.spec
        h = self.history.setdefault(track_id, [])
        if len(h) >= sp.static_lag:
            old = h[-sp.static_lag]
            d = np.hypot(points[:, None, 0] - old[None, :, 0], points[:, None, 1] - old[None, :, 1])
            if float(np.median(d.min(axis=1))) < sp.static_gap:
                x, P = correct_velocity(x, P, np.zeros(2), sp.static_sigma)
        h.append(points)
        del h[: -sp.static_lag]
        return x, P

    def _new_track(self, position: np.ndarray) -> Track:
        sp = self.spec
        P = np.diag([sp.meas_sigma**2] * 2 + [sp.init_speed_sigma**2] * 2)
        track = Track(self.next_id, np.array([position[0], position[1], 0.0, 0.0]), P)
        self.next_id += 1
        return track

    def confirmed(self) -> list[Track]:
        """The tracks updated at least ``min_hits`` times and matched at the last scan."""
        return [t for t in self.tracks if t.hits >= self.spec.min_hits and t.misses == 0]


def _associate(predicted: list[np.ndarray], centroids: np.ndarray, gate: float) -> dict[int, int]:
    """Greedy nearest-neighbour pairs {track index: cluster index} within ``gate`` [m]."""
    if not predicted or not len(centroids):
        return {}
    p = np.array(predicted)
    d = np.hypot(p[:, None, 0] - centroids[None, :, 0], p[:, None, 1] - centroids[None, :, 1])
    pairs: dict[int, int] = {}
    for flat in np.argsort(d, axis=None, kind="stable"):
        i, c = divmod(int(flat), d.shape[1])
        if d[i, c] > gate:
            break
        if i in pairs or c in pairs.values():
            continue
        pairs[i] = c
    return pairs


def robot_to_world(points_robot: np.ndarray, x: float, y: float, theta: float) -> np.ndarray:
    """Points (n, 2) as (x' right, z' forward) from R [m] to the world frame (n, 2) [m], for
    R at (x, y) [m] with heading theta [rad] (CCW from the world x axis)."""
    pts = np.asarray(points_robot, dtype=float).reshape(-1, 2)
    c, s = np.cos(theta), np.sin(theta)
    # forward (c, s), right (s, -c)
    return np.stack([x + pts[:, 1] * c + pts[:, 0] * s, y + pts[:, 1] * s - pts[:, 0] * c], 1)


def world_to_robot_velocity(v_world: np.ndarray, theta: float) -> np.ndarray:
    """Velocities (n, 2) in the world frame [m/s] to the robot frame's axes (x', z') [m/s]."""
    v = np.asarray(v_world, dtype=float).reshape(-1, 2)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([v[:, 0] * s - v[:, 1] * c, v[:, 0] * c + v[:, 1] * s], axis=1)
