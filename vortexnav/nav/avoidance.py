"""Obstacle avoidance methods: from a scan to the heading alpha and the activation H of law (13).

A method implements :class:`Avoidance`: ``update(scan_points_robot) -> AvoidanceOutput`` with
(alpha, H, mu, f, alpha_field), called once per control step; it owns its memory (the grid of the
last K scans). Names for the CLI and the sweeps are in :data:`AVOIDANCE`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from vortexnav.core.activation import activation
from vortexnav.core.grid import GridMemory, GridSpec, occupancy
from vortexnav.core.vortex import heading_alpha, vortex_field
from vortexnav.nav.types import AvoidanceOutput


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


#: the avoidance methods by name
AVOIDANCE: dict[str, type[VortexAvoidance]] = {"vortex": VortexAvoidance, "none": NoAvoidance}
