"""The generic two-task redundancy framework of Section II, eqs. (2)-(5) and (8).

For m control inputs, a primary task of dimension k < m and secondary tasks (here 1-D each),
the projected-gradient law with the smooth blend of two secondary tasks is

    u = J1+ s1*' + H h_d + (1 - H) h_s                                  # eq. (8)
    h_i = (J_i P1)+ (s_i*' - J_i J1+ s1*')                              # eq. (3)
    P1 = I - J1+ J1                                                     # eq. (2)
"""

from __future__ import annotations

import numpy as np


def pseudo_inverse(J: np.ndarray) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of a full-row-rank matrix, J+ = J^T (J J^T)^-1 (Section II).

    Args:
        J: (k, m) matrix with k <= m and full row rank.

    Returns:
        (m, k) matrix with J @ J+ = I_k.
    """
    J = np.atleast_2d(np.asarray(J, dtype=float))
    return J.T @ np.linalg.inv(J @ J.T)


def row_pseudo_inverse(row: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a (1, m) row that may be zero (then the result is zero), shape (m, 1)."""
    row = np.atleast_2d(np.asarray(row, dtype=float))
    n2 = float(np.sum(row * row))
    if n2 == 0.0:
        return np.zeros(row.T.shape)
    return row.T / n2


def null_space_projector(J1: np.ndarray) -> np.ndarray:
    """P1 = I - J1+ J1, the orthogonal projector onto the null space of J1 (eq. 2), (m, m)."""
    J1 = np.atleast_2d(np.asarray(J1, dtype=float))
    return np.eye(J1.shape[1]) - pseudo_inverse(J1) @ J1


def secondary_input(
    J1: np.ndarray, s1_dot: np.ndarray, J2: np.ndarray, s2_dot: np.ndarray
) -> np.ndarray:
    """h = (J2 P1)+ (s2*' - J2 J1+ s1*'), eq. (3).

    Args:
        J1: (k, m) primary Jacobian; s1_dot: (k,) desired primary dynamics s1*'.
        J2: (l, m) secondary Jacobian; s2_dot: (l,) desired secondary dynamics s2*'.

    Returns:
        (m,) control input lying in the null space of J1.
    """
    J1 = np.atleast_2d(np.asarray(J1, dtype=float))
    J2 = np.atleast_2d(np.asarray(J2, dtype=float))
    s1_dot = np.atleast_1d(np.asarray(s1_dot, dtype=float))
    s2_dot = np.atleast_1d(np.asarray(s2_dot, dtype=float))
    J1p = pseudo_inverse(J1)
    JP = J2 @ null_space_projector(J1)
    JP_pinv = row_pseudo_inverse(JP) if JP.shape[0] == 1 else np.linalg.pinv(JP)
    return JP_pinv @ (s2_dot - J2 @ J1p @ s1_dot)


def projected_gradient_law(
    J1: np.ndarray,
    s1_dot: np.ndarray,
    J_d: np.ndarray,
    s_d_dot: np.ndarray,
    J_s: np.ndarray,
    s_s_dot: np.ndarray,
    H: float,
) -> np.ndarray:
    """Controller (8): primary task plus the H-blend of a dangerous and a safe secondary task.

    Args:
        J1: (k, m) primary task Jacobian (full row rank).
        s1_dot: (k,) desired primary task dynamics s1*' of eq. (5).
        J_d, J_s: (l, m) Jacobians of the dangerous and safe secondary tasks.
        s_d_dot, s_s_dot: (l,) their desired dynamics, eq. (9).
        H: activation in [0, 1].

    Returns:
        (m,) control input u. For every H, J1 @ u = s1_dot.
    """
    J1p = pseudo_inverse(J1)
    h_d = secondary_input(J1, s1_dot, J_d, s_d_dot)
    h_s = secondary_input(J1, s1_dot, J_s, s_s_dot)
    return J1p @ np.atleast_1d(np.asarray(s1_dot, dtype=float)) + H * h_d + (1.0 - H) * h_s
