"""The activation function H(alpha, beta) of Section IV-B, made even in alpha."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vortexnav.core import activation
from vortexnav.core.activation import activation_array

BETA = 0.45


def test_limits():
    assert activation(0.0, BETA) == 0.0
    assert activation(BETA, BETA) == 1.0
    assert activation(-BETA, BETA) == 1.0
    assert activation(math.pi / 2, BETA) == 1.0
    assert 0.0 < activation(BETA / 2, BETA) < 1.0
    # reference value, computed by hand: 1/(1-0.5) - 2 = 0 -> tanh(0) = 0 -> H = 0.5
    assert math.isclose(activation(BETA / 2, BETA), 0.5)


@settings(max_examples=500)
@given(st.floats(-math.pi / 2, math.pi / 2), st.floats(0.01, 1.5))
def test_even_and_bounded(alpha, beta):
    h = activation(alpha, beta)
    assert 0.0 <= h <= 1.0
    assert activation(-alpha, beta) == h


@settings(max_examples=500)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.05, 1.5))
def test_monotonic_in_abs_alpha(a, b, beta):
    lo, hi = sorted((a, b))
    assert activation(lo, beta) <= activation(hi, beta)
    assert activation(-lo, beta) <= activation(-hi, beta)


def test_continuity_at_zero_and_beta():
    for eps in (1e-2, 1e-3, 1e-4):
        assert activation(eps, BETA) < 1e-6
        assert activation(-eps, BETA) < 1e-6
        assert activation(BETA - eps, BETA) > 1 - 1e-6
    # flat to all orders at the joins: H(eps) / eps^n -> 0
    for n in (1, 2, 4):
        assert activation(1e-2, BETA) / 1e-2**n < 1e-3
        assert (1 - activation(BETA - 1e-2, BETA)) / 1e-2**n < 1e-3


def test_array_matches_scalar():
    alphas = np.linspace(-1.6, 1.6, 1001)
    ref = np.array([activation(a, BETA) for a in alphas])
    assert np.allclose(activation_array(alphas, BETA), ref, rtol=0, atol=1e-15)
