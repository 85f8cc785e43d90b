"""The obstacle activation function H of Section IV-B.

The paper defines H for alpha >= 0 and says it grows with |alpha|; it is made even here:

    H = 0                                                  if alpha = 0
    H = 1                                                  if |alpha| >= beta
    H = (1 + tanh(1 / (1 - |alpha|/beta) - beta/|alpha|)) / 2   otherwise

which is C-infinity everywhere (all derivatives vanish at 0 and at +-beta).
"""

from __future__ import annotations

import math

import numpy as np


def activation(alpha: float, beta: float) -> float:
    """H(alpha, beta) in [0, 1]; alpha [rad], beta > 0 [rad]."""
    a = abs(float(alpha))
    if a == 0.0:
        return 0.0
    if a >= beta:
        return 1.0
    return 0.5 * (1.0 + math.tanh(1.0 / (1.0 - a / beta) - beta / a))


def activation_array(alpha: np.ndarray, beta: float) -> np.ndarray:
    """Vectorised :func:`activation` over an array of alpha [rad]; same shape out."""
    a = np.abs(np.asarray(alpha, dtype=float))
    out = np.ones_like(a)
    out[a == 0.0] = 0.0
    mid = (a > 0.0) & (a < beta)
    am = a[mid]
    out[mid] = 0.5 * (1.0 + np.tanh(1.0 / (1.0 - am / beta) - beta / am))
    return out
