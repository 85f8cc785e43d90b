"""The visual-navigation instance of the framework, Section IV: Jacobians (10)-(12), law (13).

The printed pseudo-inverse J1+ and projector P1 of Section IV-A contain typos (the off-diagonal
terms of J1+ must carry j_v, and the diagonal of P1 has j_omega^2 and j_phi^2 swapped); the
closed forms below are derived from J1 J1+ = I and P1 = I - J1+ J1, and the tests check them.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from vortexnav.core.activation import activation
from vortexnav.core.redundancy import projected_gradient_law


class LawParams(Protocol):
    """The numbers law (13) reads (:class:`vortexnav.params.Params` has them all): gains
    lambda1, lambda2 [1/s], activation width beta [rad], depth z [m], R-to-C distance delta
    [m], desired linear velocity v_hat [m/s]."""

    lambda1: float
    lambda2: float
    beta: float
    z: float
    delta: float
    v_hat: float


class Command(NamedTuple):
    """Output of law (13): linear velocity v [m/s], angular velocity omega [rad/s] and camera
    pan velocity phi_dot [rad/s] (both counter-clockwise positive)."""

    v: float
    omega: float
    phi_dot: float


def visual_row(X: float, phi: float, z: float, delta: float) -> tuple[float, float, float]:
    """Row (10) of J1, the Jacobian of the centroid abscissa X, eq. (11).

    Args:
        X: normalized abscissa of the matched-points centroid (x/z, dimensionless).
        phi: camera pan angle [rad]; z: fixed feature depth [m]; delta: R-to-C distance [m].

    Returns:
        (j_v [1/m], j_omega [1], j_phi [1]).
    """
    j_v = (-math.sin(phi) + X * math.cos(phi)) / z  # eq. (11)
    j_omega = delta * (math.cos(phi) + X * math.sin(phi)) / z + 1.0 + X * X  # eq. (11)
    j_phi = 1.0 + X * X  # eq. (11)
    return j_v, j_omega, j_phi


def primary_jacobian(X: float, phi: float, z: float, delta: float) -> np.ndarray:
    """J1, rows (10) and (12) stacked, shape (2, 3), acting on u = [v, omega, phi_dot]."""
    j_v, j_omega, j_phi = visual_row(X, phi, z, delta)
    return np.array([[j_v, j_omega, j_phi], [1.0, 0.0, 0.0]])


def primary_jacobian_pinv(X: float, phi: float, z: float, delta: float) -> np.ndarray:
    """Closed form of J1+ (corrected; the printed one has -j_omega j_phi where -j_v j_omega
    belongs), shape (3, 2)."""
    j_v, j_omega, j_phi = visual_row(X, phi, z, delta)
    n = j_omega**2 + j_phi**2
    return np.array([[0.0, 1.0], [j_omega / n, -j_v * j_omega / n], [j_phi / n, -j_v * j_phi / n]])


def primary_projector(X: float, phi: float, z: float, delta: float) -> np.ndarray:
    """Closed form of P1 = I - J1+ J1 (corrected: the printed diagonal is swapped), (3, 3)."""
    _, j_omega, j_phi = visual_row(X, phi, z, delta)
    n = j_omega**2 + j_phi**2
    return np.array(
        [
            [0.0, 0.0, 0.0],
            [0.0, j_phi**2 / n, -j_omega * j_phi / n],
            [0.0, -j_omega * j_phi / n, j_omega**2 / n],
        ]
    )


def closed_form_law(
    X: float,
    X_hat: float,
    phi: float,
    alpha: float,
    v_integral: float,
    params: LawParams,
    H: float | None = None,
) -> Command:
    """Law (13).

    Args:
        X, X_hat: current and desired centroid abscissa (normalized, x/z).
        phi: camera pan [rad]; alpha: vortex-field heading [rad].
        v_integral: integral of (v_hat - v) dt since the start [m].
        params: gains, z, delta, beta, v_hat.
        H: activation; by default H(alpha, beta). Pass 0.0 to disable avoidance.
    """
    if H is None:
        H = activation(alpha, params.beta)
    l1, l2 = params.lambda1, params.lambda2
    j_v, j_omega, j_phi = visual_row(X, phi, params.z, params.delta)
    v = params.v_hat + l1 * v_integral  # eq. (13), first row
    visual = l1 * (X_hat - X) - j_v * v
    omega = (1.0 - H) * (visual + j_phi * l2 * phi) / j_omega + H * l2 * alpha  # eq. (13)
    phi_dot = H * (visual - j_omega * l2 * alpha) / j_phi - (1.0 - H) * l2 * phi  # eq. (13)
    return Command(v, omega, phi_dot)


def generic_law(
    X: float,
    X_hat: float,
    phi: float,
    alpha: float,
    v_integral: float,
    params: LawParams,
    H: float | None = None,
) -> Command:
    """The same command computed through the generic projected-gradient law (8), with
    J_d = [0 1 0], s_d*' = lambda2 alpha and J_s = [0 0 1], s_s*' = -lambda2 phi (Section IV-B).
    Slower than :func:`closed_form_law`; it exists to check it."""
    if H is None:
        H = activation(alpha, params.beta)
    J1 = primary_jacobian(X, phi, params.z, params.delta)
    l1 = params.lambda1
    s1_dot = np.array([l1 * (X_hat - X), params.v_hat + l1 * v_integral])  # eq. (5), (12)
    return secondary_tasks_law(J1, s1_dot, phi, alpha, params.lambda2, H)


def secondary_tasks_law(
    J1: np.ndarray, s1_dot: np.ndarray, phi: float, alpha: float, lambda2: float, H: float
) -> Command:
    """Law (8) for a primary task (J1 (2, 3), its desired rate s1_dot (2,)) with the paper's
    secondary tasks (Section IV-B): J_d = [0 1 0], s_d*' = lambda2 alpha (heading to the vortex
    field) and J_s = [0 0 1], s_s*' = -lambda2 phi (the pan back to 0), blended by H."""
    u = projected_gradient_law(
        J1,
        s1_dot,
        np.array([[0.0, 1.0, 0.0]]),
        np.array([lambda2 * alpha]),
        np.array([[0.0, 0.0, 1.0]]),
        np.array([-lambda2 * phi]),
        H,
    )
    return Command(float(u[0]), float(u[1]), float(u[2]))
