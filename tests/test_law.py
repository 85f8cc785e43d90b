"""Law (13) against the generic projected-gradient law (8), and the corrected closed forms."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vortexnav import Params
from vortexnav.core import (
    closed_form_law,
    generic_law,
    primary_jacobian,
    primary_jacobian_pinv,
    primary_projector,
    projected_gradient_law,
    pseudo_inverse,
)
from vortexnav.core.redundancy import null_space_projector

X_ = st.floats(-2.0, 2.0)
PHI = st.floats(-math.pi / 2, math.pi / 2)
ALPHA = st.floats(-math.pi / 2, math.pi / 2)
H_ = st.floats(0.0, 1.0)
Z_ = st.floats(0.4, 50.0)
DELTA = st.floats(0.0, 0.79)


@settings(max_examples=3000, deadline=None)
@given(X_, X_, PHI, ALPHA, st.floats(-1, 1), Z_, DELTA, H_)
def test_closed_form_equals_generic_law(X, X_hat, phi, alpha, vint, z, delta, H):
    params = Params(z=z, delta=delta)
    a = closed_form_law(X, X_hat, phi, alpha, vint, params, H=H)
    b = generic_law(X, X_hat, phi, alpha, vint, params, H=H)
    assert np.allclose(a, b, rtol=0, atol=1e-9)


@settings(max_examples=1000, deadline=None)
@given(X_, X_, PHI, ALPHA, st.floats(-1, 1), H_)
def test_primary_task_untouched_by_secondary(X, X_hat, phi, alpha, vint, H):
    p = Params()
    u = np.array(closed_form_law(X, X_hat, phi, alpha, vint, p, H=H))
    J1 = primary_jacobian(X, phi, p.z, p.delta)
    s1_dot = np.array([p.lambda1 * (X_hat - X), p.v_hat + p.lambda1 * vint])
    assert np.allclose(J1 @ u, s1_dot, atol=1e-9)


@settings(max_examples=1000, deadline=None)
@given(X_, PHI, Z_, DELTA)
def test_closed_form_pinv_and_projector(X, phi, z, delta):
    J1 = primary_jacobian(X, phi, z, delta)
    J1p = primary_jacobian_pinv(X, phi, z, delta)
    P1 = primary_projector(X, phi, z, delta)
    assert np.allclose(J1 @ J1p, np.eye(2), atol=1e-12)
    assert np.allclose(P1 @ P1, P1, atol=1e-12)
    assert np.allclose(J1 @ P1, 0.0, atol=1e-12)
    assert np.allclose(P1, P1.T, atol=1e-15)
    assert np.allclose(J1p, pseudo_inverse(J1), atol=1e-12)
    assert np.allclose(P1, null_space_projector(J1), atol=1e-12)


def test_printed_pinv_and_projector_are_wrong():
    """The paper's printed J1+ (bottom-right -j_omega j_phi terms) and P1 (diagonal j_omega^2,
    j_phi^2) fail the defining identities for a generic state: the typos are real."""
    X, phi, z, delta = 0.3, 0.4, 5.0, 0.7
    J1 = primary_jacobian(X, phi, z, delta)
    _, j_w, j_p = J1[0]
    n = j_w**2 + j_p**2
    printed_pinv = np.array([[0, n], [j_w, -j_w * j_p], [j_p, -j_p * j_w]]) / n
    printed_P1 = np.array([[0, 0, 0], [0, j_w**2, -j_w * j_p], [0, -j_w * j_p, j_p**2]]) / n
    assert not np.allclose(J1 @ printed_pinv, np.eye(2))
    assert not np.allclose(J1 @ printed_P1, 0.0)


def test_generic_law_for_other_dimensions():
    """Law (8) is generic: m = 5, k = 3, 1-D secondary tasks keep J1 u = s1*'."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        J1 = rng.normal(size=(3, 5))
        s1 = rng.normal(size=3)
        Jd, Js = rng.normal(size=(1, 5)), rng.normal(size=(1, 5))
        H = rng.uniform()
        u = projected_gradient_law(J1, s1, Jd, rng.normal(size=1), Js, rng.normal(size=1), H)
        assert np.allclose(J1 @ u, s1, atol=1e-9)


def test_dangerous_context_aligns_with_field():
    """H = 1: omega = lambda2 alpha exactly, eq. (6)."""
    p = Params()
    rng = np.random.default_rng(2)
    for X, Xh, phi, alpha in rng.uniform(-1, 1, size=(100, 4)):
        u = closed_form_law(X, Xh, phi, alpha, 0.0, p, H=1.0)
        assert math.isclose(u.omega, p.lambda2 * alpha, abs_tol=1e-12)


def test_safe_context_centres_camera():
    """H = 0: phi_dot = -lambda2 phi, eq. (7) / (14)."""
    p = Params()
    rng = np.random.default_rng(3)
    for X, Xh, phi, alpha in rng.uniform(-1, 1, size=(100, 4)):
        u = closed_form_law(X, Xh, phi, alpha, 0.0, p, H=0.0)
        assert math.isclose(u.phi_dot, -p.lambda2 * phi, abs_tol=1e-12)


def test_dangerous_limit_pan_compensates_rotation():
    """Section IV-C property 1: for large z and small image error, phi_dot ~ -omega."""
    rng = np.random.default_rng(4)
    p = Params(z=1e6)
    for phi, alpha in rng.uniform(-1.2, 1.2, size=(200, 2)):
        X = 1e-4
        u = closed_form_law(X, X, phi, alpha, 0.0, p, H=1.0)
        assert abs(u.phi_dot + u.omega) <= 1e-3 * max(1.0, abs(u.omega))
    # and the approximation degrades with a near depth: the property is not trivially true
    u_near = closed_form_law(0.0, 0.0, 0.8, 0.5, 0.0, Params(z=0.5), H=1.0)
    assert abs(u_near.phi_dot + u_near.omega) > 0.05


def test_velocity_row_tracks_v_hat_with_integral():
    p = Params()
    assert closed_form_law(0, 0, 0, 0, 0.0, p).v == p.v_hat
    assert math.isclose(closed_form_law(0, 0, 0, 0, 0.1, p).v, p.v_hat + p.lambda1 * 0.1)
