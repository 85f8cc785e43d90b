"""Obstacle avoidance methods: from a scan to the heading alpha and the activation H of law (13).

A method implements :class:`Avoidance`: ``update(scan_points_robot) -> AvoidanceOutput`` with
(alpha, H, mu, f, alpha_field), called once per control step; it owns its memory (the grid of the
last K scans). Names for the CLI and the sweeps are in :data:`AVOIDANCE`: ``vortex`` (the
paper's, the default), ``tentacles`` and ``tentacles-predict`` (:class:`TentacleAvoidance`) and
``none``.

Optional hooks the navigator calls when a method has them: ``observe(obs)`` before ``update``
(the observation: pose and time, for the obstacle observer), ``info()`` after it (more
``/control`` fields) and ``topics()`` (more JSON topics of the step, ``{topic: message}``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from vortexnav.core import observer as obs_core
from vortexnav.core import tentacles as tent
from vortexnav.core.activation import activation
from vortexnav.core.grid import GridMemory, GridSpec, occupancy
from vortexnav.core.vortex import heading_alpha, vortex_field
from vortexnav.errors import ParameterError
from vortexnav.nav.types import AvoidanceOutput

TENTACLE_LOG_CAP_M = 1e3  # /control tentacle distances never exceed this (inf: clear)


@runtime_checkable
class Avoidance(Protocol):
    name: str

    def update(self, scan_points_robot: np.ndarray) -> AvoidanceOutput:
        """Feed one scan's hit points (n, 2) in the robot frame (x' right, z' forward) [m]."""
        ...


class VortexAvoidance:
    """The paper's method (Section IV-B): occupancy grid over the last scans -> obstacle
    weights mu -> vortex field f -> heading alpha -> activation H(alpha, beta).

    Args:
        spec: the grid geometry; memory: K, the grid sums the current scan and the K previous
            ones; beta: width of the activation transition [rad].
    """

    name = "vortex"

    def __init__(self, spec: GridSpec, memory: int, beta: float) -> None:
        self.spec = spec
        self.beta = beta
        self._memory = GridMemory(spec, memory)
        self._since_hit = memory + 1  # scans since the last one with a hit point (> K: none)
        self._empty: tuple[np.ndarray, np.ndarray, float] | None = None
        self._no_hit = spec.empty()  # the occupancy of a scan without hit points
        self._no_hit.setflags(write=False)

    @classmethod
    def from_params(cls, params) -> VortexAvoidance:
        """From a parameter set with ``cell_size, grid_lateral, grid_forward, K, beta``."""
        spec = GridSpec(params.cell_size, params.grid_lateral, params.grid_forward)
        return cls(spec, params.K, params.beta)

    def _field(self, scan_points_robot: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        if len(scan_points_robot):
            self._memory = self._memory.push(occupancy(self.spec, scan_points_robot))
            self._since_hit = 0
        else:
            self._memory = self._memory.push(self._no_hit)
            self._since_hit += 1
            if self._since_hit > self._memory.K:  # no hit in the K + 1 scans of the memory
                return self._empty_field()
        mu = self._memory.mu()
        f = vortex_field(self.spec, mu)
        return mu, f, heading_alpha(f)

    def _empty_field(self) -> tuple[np.ndarray, np.ndarray, float]:
        """mu, f and alpha of a memory of empty grids (most steps: no obstacle in range): mu is
        0 (+0.0 in every cell, as the weighted sum gives it), and f and alpha are what the
        field gives for it, computed once (the same bits: tests/test_step_speedups.py); mu and
        f are shared, read-only arrays."""
        if self._empty is None:
            mu = np.zeros(self.spec.shape)
            f = vortex_field(self.spec, mu)
            for a in (mu, f):
                a.setflags(write=False)
            self._empty = (mu, f, heading_alpha(f))
        return self._empty

    def update(self, scan_points_robot: np.ndarray) -> AvoidanceOutput:
        mu, f, alpha = self._field(scan_points_robot)
        return AvoidanceOutput(alpha, activation(alpha, self.beta), mu, f, alpha)


class NoAvoidance(VortexAvoidance):
    """No avoidance: alpha = 0, so H = 0 (the controller of the authors' earlier work). The grid
    and the field are still computed, to be logged and shown."""

    name = "none"

    def update(self, scan_points_robot: np.ndarray) -> AvoidanceOutput:
        mu, f, alpha_field = self._field(scan_points_robot)
        return AvoidanceOutput(0.0, activation(0.0, self.beta), mu, f, alpha_field)


class TentacleAvoidance(VortexAvoidance):
    """Tentacles over the same grid (:mod:`vortexnav.core.tentacles`): the occupied cells of
    the memory (mu > 0) give each tentacle a collision distance and a danger; H is the danger
    of the straight tentacle and alpha = kappa* v_hat / lambda2 for the safest tentacle's
    curvature kappa*, so that the dangerous task of law (13), omega = lambda2 alpha, drives the
    robot along that tentacle at v_hat (omega = kappa* v_hat). The paper's primary task and
    null-space projection are unchanged. The vortex field is still computed and logged
    (``alpha_field``).

    With ``observer`` (``tentacles-predict``), the scan is clustered and tracked in the world
    frame (:mod:`vortexnav.core.observer`), and the occupied cells next to a confirmed track's
    cluster moving faster than ``min_speed`` are moved along its velocity while the robot
    travels the tentacles at v_hat.

    Args:
        spec, memory, beta: as :class:`VortexAvoidance`.
        tentacles: the tentacle fan; speed: v_hat [m/s]; lambda2: the secondary gain [1/s].
        observer: the observer's numbers, or None (no prediction).
        dt: the control period [s] (the observer's step before a second observation).
        min_speed: tracks slower than this are taken as static [m/s].
    """

    name = "tentacles"

    def __init__(
        self,
        spec: GridSpec,
        memory: int,
        beta: float,
        tentacles: tent.TentacleSpec,
        speed: float,
        lambda2: float,
        observer: obs_core.ObserverSpec | None = None,
        dt: float = 1.0 / 30.0,
        min_speed: float = 0.3,
    ) -> None:
        super().__init__(spec, memory, beta)
        self.tentacles = tentacles
        self.speed = speed
        self.lambda2 = lambda2
        self.observer = obs_core.Observer(observer) if observer is not None else None
        self.dt = dt
        self.min_speed = min_speed
        self._pose = None
        self._t_ns: int | None = None
        self._last_t_ns: int | None = None
        self._result = tent.evaluate(tentacles, np.zeros((0, 2)))

    @classmethod
    def from_params(cls, params) -> TentacleAvoidance:
        """From a parameter set (the grid, ``K``, ``beta``, ``v_hat``, ``lambda2``, ``dt``);
        the tentacles reach the grid's forward extent."""
        spec = GridSpec(params.cell_size, params.grid_lateral, params.grid_forward)
        fan = tent.TentacleSpec(length=params.grid_forward)
        return cls(spec, params.K, params.beta, fan, params.v_hat, params.lambda2, dt=params.dt)

    def observe(self, obs) -> None:
        """Keep the observation's pose and time (for the observer)."""
        self._pose, self._t_ns = obs.pose, int(obs.t_ns)

    def update(self, scan_points_robot: np.ndarray) -> AvoidanceOutput:
        mu, f, alpha_field = self._field(scan_points_robot)
        velocities = self._track(scan_points_robot)
        points = tent.occupied_points(self.spec.centres, mu)
        if len(points):
            vel = None if velocities is None else _cell_velocities(points, *velocities)
            self._result = tent.evaluate(self.tentacles, points, vel, self.speed)
        else:
            self._result = tent.evaluate(self.tentacles, points)
        r = self._result
        H = float(r.danger[self.tentacles.straight])
        alpha = r.kappa * self.speed / self.lambda2
        return AvoidanceOutput(alpha, H, mu, f, alpha_field)

    def _track(self, scan_points_robot: np.ndarray):
        """Run the observer on the scan (prediction only): (scan points (n, 2), their
        velocities (n, 2) in the robot axes [m/s]), or None."""
        if self.observer is None or self._pose is None:
            return None
        pose = self._pose
        dt = self.dt
        if self._last_t_ns is not None and self._t_ns is not None and self._t_ns > self._last_t_ns:
            dt = (self._t_ns - self._last_t_ns) / 1e9
        self._last_t_ns = self._t_ns
        pts = np.asarray(scan_points_robot, dtype=float).reshape(-1, 2)
        groups = self.observer.update(obs_core.robot_to_world(pts, *pose), dt)
        vel = np.zeros_like(pts)
        tracks = {t.id: t for t in self.observer.confirmed()}
        for g, tid in zip(groups, self.observer.cluster_track, strict=True):
            t = tracks.get(tid)
            if t is not None and float(np.hypot(*t.velocity)) >= self.min_speed:
                vel[g] = obs_core.world_to_robot_velocity(t.velocity, pose.theta)
        return pts, vel

    def info(self) -> dict[str, float | int]:
        """The ``/control`` fields of the step: the chosen tentacle (``tentacle_index``,
        ``tentacle_kappa`` [1/m]), the straight tentacle's collision distance
        (``tentacle_distance`` [m], capped at 1000 when clear) and the chosen one's danger
        (``tentacle_danger``); with prediction, ``n_tracks`` (confirmed tracks)."""
        r = self._result
        straight = self.tentacles.straight
        out: dict[str, float | int] = {
            "tentacle_index": int(r.best),
            "tentacle_kappa": float(r.kappa),
            "tentacle_distance": float(min(r.distance[straight], TENTACLE_LOG_CAP_M)),
            "tentacle_danger": float(r.danger[r.best]),
        }
        if self.observer is not None:
            out["n_tracks"] = len(self.observer.confirmed())
        return out

    def topics(self) -> dict[str, dict]:
        """With prediction, ``/tracks``: the confirmed tracks' ``ids``, world ``x``, ``y`` [m]
        and ``vx``, ``vy`` [m/s] (parallel lists)."""
        if self.observer is None:
            return {}
        tracks = self.observer.confirmed()
        states = np.array([t.x for t in tracks]).reshape(-1, 4)
        return {
            "/tracks": {
                "ids": np.array([t.id for t in tracks], dtype=np.int64),
                "x": states[:, 0],
                "y": states[:, 1],
                "vx": states[:, 2],
                "vy": states[:, 3],
            }
        }


class PredictingTentacleAvoidance(TentacleAvoidance):
    """:class:`TentacleAvoidance` with the obstacle observer's predictions."""

    name = "tentacles-predict"

    @classmethod
    def from_params(cls, params) -> PredictingTentacleAvoidance:
        spec = GridSpec(params.cell_size, params.grid_lateral, params.grid_forward)
        fan = tent.TentacleSpec(length=params.grid_forward)
        return cls(
            spec,
            params.K,
            params.beta,
            fan,
            params.v_hat,
            params.lambda2,
            observer=obs_core.ObserverSpec(),
            dt=params.dt,
        )


class StaticTestTentacleAvoidance(PredictingTentacleAvoidance):
    """:class:`PredictingTentacleAvoidance` whose observer tests whether the surface a track
    sees has moved (:class:`~vortexnav.core.observer.ObserverSpec` ``static_lag = 10``: the
    scan 1/3 s before at 30 Hz): the slide of a static box's visible faces is not taken for a
    velocity."""

    name = "tentacles-predict-static"

    @classmethod
    def from_params(cls, params) -> StaticTestTentacleAvoidance:
        out = super().from_params(params)
        out.observer = obs_core.Observer(obs_core.ObserverSpec(static_lag=10))
        return out


def _cell_velocities(
    cells: np.ndarray, scan_points: np.ndarray, scan_velocities: np.ndarray
) -> np.ndarray:
    """Velocities (p, 2) of occupied cell centres (p, 2): that of the nearest scan point
    within 0.3 m (0 farther, or with no scan point) [m/s]."""
    out = np.zeros_like(cells)
    if not len(scan_points):
        return out
    d = np.hypot(
        cells[:, None, 0] - scan_points[None, :, 0], cells[:, None, 1] - scan_points[None, :, 1]
    )
    k = np.argmin(d, axis=1)
    near = d[np.arange(len(cells)), k] < 0.3
    out[near] = scan_velocities[k[near]]
    return out


#: the avoidance methods by name (the names of vortexnav.nav.choices.AVOIDANCE_NAMES, in order)
AVOIDANCE: dict[str, type[VortexAvoidance]] = {
    "vortex": VortexAvoidance,
    "tentacles": TentacleAvoidance,
    "tentacles-predict": PredictingTentacleAvoidance,
    "tentacles-predict-static": StaticTestTentacleAvoidance,
    "none": NoAvoidance,
}


def make_avoidance(name: str, params) -> VortexAvoidance:
    """The avoidance method ``name`` (a key of :data:`AVOIDANCE`) for ``params``."""
    if name not in AVOIDANCE:
        raise ParameterError(f"avoidance must be one of {', '.join(AVOIDANCE)}, got {name!r}")
    return AVOIDANCE[name].from_params(params)
