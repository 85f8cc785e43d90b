"""The local occupancy grid of Section IV-B, rigidly attached to the robot frame F_R.

Cells are squares of side ``cell_size`` with sides parallel to x' (right) and z' (forward). The
grid spans x' in [-lateral, lateral] (obstacles farther on the sides are ignored, as the paper
does) and z' in [0, forward]. Cell centres sit at half-cell offsets, so no cell is centred at
R = (0, 0) and the potential U_c = mu(c)/||c|| is never singular (footnote 2).

Memory: the paper says "the latest K scans" but sums j = 0..K. We follow the sum: mu combines
the current scan (j = 0) and the K previous ones, K + 1 scans in all, with weights e^(-j/K).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class GridSpec:
    """Geometry of the grid. Lengths in metres."""

    cell_size: float = 0.1
    lateral: float = 1.5
    forward: float = 3.5

    @cached_property
    def shape(self) -> tuple[int, int]:
        """(n_z, n_x): rows go forward along z', columns to the right along x'."""
        return (
            max(1, math.ceil(self.forward / self.cell_size - 1e-9)),
            max(1, math.ceil(2 * self.lateral / self.cell_size - 1e-9)),
        )

    @cached_property
    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(x', z') of every cell centre, two (n_z, n_x) arrays [m]."""
        n_z, n_x = self.shape
        # (i - (n_x - 1)/2) * cell: exactly mirrored about x' = 0, so symmetric obstacles
        # give exactly symmetric occupancies and fields
        xs = (np.arange(n_x) - (n_x - 1) / 2) * self.cell_size
        zs = (np.arange(n_z) + 0.5) * self.cell_size
        return np.meshgrid(xs, zs)

    def empty(self) -> np.ndarray:
        return np.zeros(self.shape, dtype=bool)


def occupancy(spec: GridSpec, points_robot: np.ndarray) -> np.ndarray:
    """Occupancy r(c) of one scan: True where a scan hit point falls in the cell.

    Args:
        spec: grid geometry.
        points_robot: (n, 2) hit points as (x', z') in the robot frame [m]; NaN rows are skipped.

    Returns:
        (n_z, n_x) bool array.
    """
    occ = spec.empty()
    pts = np.asarray(points_robot, dtype=float).reshape(-1, 2)
    if pts.size == 0:
        return occ
    n_z, n_x = spec.shape
    col = np.floor(pts[:, 0] / spec.cell_size + n_x / 2)
    row = np.floor(pts[:, 1] / spec.cell_size)
    keep = (
        np.isfinite(col)
        & np.isfinite(row)
        & (np.abs(pts[:, 0]) <= spec.lateral)
        & (col >= 0)
        & (col < n_x)
        & (row >= 0)
        & (row < n_z)
    )
    occ[row[keep].astype(int), col[keep].astype(int)] = True
    return occ


@dataclass(frozen=True)
class GridMemory:
    """The last K + 1 occupancy grids, newest first, and their weighted sum mu(c).

    Immutable: :meth:`push` returns a new memory.
    """

    spec: GridSpec
    K: int
    scans: tuple[np.ndarray, ...] = field(default=())

    def push(self, occ: np.ndarray) -> GridMemory:
        """Add the newest occupancy (j = 0); the oldest beyond j = K is dropped."""
        return GridMemory(self.spec, self.K, ((occ, *self.scans))[: self.K + 1])

    def weights(self) -> np.ndarray:
        """e^(-j/K) for j = 0 .. len(scans) - 1."""
        return _weights(len(self.scans), self.K).copy()

    def mu(self) -> np.ndarray:
        """mu(c) = sum_j e^(-j/K) r_j(c), shape (n_z, n_x), values in [0, sum of weights]."""
        m = len(self.scans)
        if not m:
            return np.zeros(self.spec.shape)
        stack = np.array(self.scans, dtype=float).reshape(m, -1)
        # np.tensordot(weights, stack, axes=1) is this very product: the (1, m) by (m, cells)
        # dot, without its wrapper's bookkeeping (the same bits: tests/test_exact_speedups.py)
        return np.dot(_weights(m, self.K).reshape(1, m), stack).reshape(self.spec.shape)


@functools.lru_cache(maxsize=64)
def _weights(m: int, K: int) -> np.ndarray:
    """e^(-j/K) for j = 0 .. m - 1 (read-only: shared by every grid memory)."""
    w = np.exp(-np.arange(m) / K)
    w.setflags(write=False)
    return w
