"""The vortex potential field of Section IV-B and its heading alpha.

For a cell c = (x', z') with weight mu(c), U_c = mu(c)/||c|| and the field is the rotor of U_c,
turning clockwise for x' > 0 and counter-clockwise for x' < 0 so that it always points forward:

    f_c = mu(c) sgn(x') [-z', x'] / ||c||^3

(so f_z' = mu |x'| / ||c||^3 >= 0). Cells on the z' axis (x' = 0) contribute nothing: an obstacle
centred on the robot's axis and symmetric about it gives f_x' = 0, alpha = 0 (the local minimum
of scenario D). The heading is alpha = -atan2(f_x', f_z') (0 when f = 0), in [-pi/2, pi/2],
positive (turn left, counter-clockwise) when the obstacle lies to the right.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from vortexnav.core.grid import GridSpec


def cell_kernels(spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell field for mu = 1: (k_x, k_z), two (n_z, n_x) arrays [1/m^2]."""
    x, z = spec.centres
    r3 = np.hypot(x, z) ** 3
    s = np.sign(x)
    return s * -z / r3, s * x / r3


@functools.lru_cache(maxsize=16)
def _half_kernels(spec: GridSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Column indices of the right half and their mirrors, and the right-half kernels."""
    n_x = spec.shape[1]
    right = np.arange((n_x + 1) // 2, n_x) if n_x % 2 else np.arange(n_x // 2, n_x)
    left = n_x - 1 - right
    k_x, k_z = cell_kernels(spec)
    return right, left, np.ascontiguousarray(k_x[:, right]), np.ascontiguousarray(k_z[:, right])


def vortex_field(spec: GridSpec, mu: np.ndarray) -> np.ndarray:
    """Total field f = sum_c f_c, shape (2,) as (f_x', f_z').

    The left half is folded onto the right one (k_x is odd in x', k_z even), so a mu that is
    symmetric about x' = 0 gives f_x' = 0 exactly, not up to rounding.
    """
    right, left, k_x, k_z = _half_kernels(spec)
    mu = np.asarray(mu, dtype=float)
    mu_r, mu_l = mu[:, right], mu[:, left]
    f_x = float(np.vdot(mu_r, k_x)) - float(np.vdot(mu_l, k_x))
    f_z = float(np.vdot(mu_r + mu_l, k_z))
    return np.array([f_x, f_z])


def heading_alpha(f: np.ndarray) -> float:
    """alpha = -atan2(f_x', f_z'), 0 when f = 0 [rad]."""
    fx, fz = float(f[0]), float(f[1])
    if fx == 0.0 and fz == 0.0:
        return 0.0
    return -math.atan2(fx, fz)
