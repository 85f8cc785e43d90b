"""The lateral-correction variant's core (vortexnav.core.lateral): triangulation, resection and
the key-line error against ground truth, the lateral feature's Jacobian row against finite
differences of the estimate itself (exact unicycle motion), and its law against the generic
projected-gradient law (8) (as for (13))."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vortexnav import Params
from vortexnav.core import closed_form_law, primary_jacobian, primary_projector
from vortexnav.core.lateral import (
    abscissae,
    key_line_error,
    lateral_generic_law,
    lateral_law,
    lateral_primary_jacobian,
    lateral_row,
    resect,
    triangulate,
)
from vortexnav.core.redundancy import null_space_projector, pseudo_inverse

DELTA = 0.7


def _scene(rng, n=40):
    """Two key poses 1.9 m apart along a gently curving path, features 3-25 m from it
    (ground plane), and a robot pose near the second key: offset up to 2 m, up to 3 m behind,
    heading +-0.5 rad, pan +-0.6 rad."""
    turn = rng.uniform(-0.3, 0.3)
    k0 = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
    k1 = np.array([1.9 * math.cos(k0[2]), 1.9 * math.sin(k0[2]), k0[2] + turn])
    ang = rng.uniform(-0.8, 0.8, n) + k1[2]
    r = rng.uniform(3.0, 25.0, n)
    pts = k1[:2] + np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    back, off = rng.uniform(-3.0, 0.5), rng.uniform(-2.0, 2.0)
    h = k1[2]
    pose = np.array(
        [
            k1[0] + back * math.cos(h) + off * math.sin(h),
            k1[1] + back * math.sin(h) - off * math.cos(h),
            h + rng.uniform(-0.5, 0.5),
        ]
    )
    return k0, k1, pts, pose, rng.uniform(-0.6, 0.6)


@pytest.mark.parametrize("seed", range(25))
def test_triangulate_and_resect_recover_the_truth(seed):
    rng = np.random.default_rng(seed)
    k0, k1, pts, pose, phi = _scene(rng)
    X0, X1 = abscissae(pts, k0, 0.0, DELTA), abscissae(pts, k1, 0.0, DELTA)
    ok = (np.abs(X0) < 1.19) & (np.abs(X1) < 1.19)  # in a 100 deg field of view
    mapped = {i: triangulate(np.array([k0, k1]), [X0[i], X1[i]], DELTA) for i in np.flatnonzero(ok)}
    good = [i for i, p in mapped.items() if p is not None]
    assert len(good) >= 10
    for i in good:
        assert np.allclose(mapped[i], pts[i], atol=1e-7)
    X = abscissae(pts[good], pose, phi, DELTA)
    vis = np.abs(X) < 1.19
    res = resect(np.array([mapped[i] for i in good])[vis], X[vis], phi, k1, DELTA, iterations=30)
    assert res is not None and res.rms < 1e-10
    assert np.allclose(res.pose, pose, atol=1e-8)


def test_triangulate_refuses_too_little_parallax_and_points_behind():
    k0, k1 = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    far = np.array([[500.0, 0.01]])  # straight ahead, far: bearings differ by ~1e-5 rad
    X = [abscissae(far, k, 0.0, DELTA)[0] for k in (k0, k1)]
    assert triangulate(np.array([k0, k1]), X, DELTA) is None
    assert triangulate(np.array([k0, k1]), [0.5, -0.5], DELTA) is None  # lines meet behind


def test_key_line_error_signs():
    key = np.array([2.0, 0.0, 0.0])  # heading +x: right is -y
    lat, dth, along = key_line_error(np.array([1.0, -0.5, 0.2]), key)
    assert (lat, dth, along) == pytest.approx((0.5, 0.2, -1.0))
    lat, dth, along = key_line_error(np.array([2.5, 0.5, -3.0]), key)
    assert (lat, dth, along) == pytest.approx((-0.5, -3.0, 0.5))
    key = np.array([0.0, 0.0, math.pi / 2])  # heading +y: right is +x
    assert key_line_error(np.array([0.3, 1.0, math.pi]), key) == pytest.approx(
        (0.3, math.pi / 2, 1.0)
    )


@pytest.mark.parametrize("seed", range(25))
def test_row_against_finite_differences(seed):
    """d sigma / dt of the estimate (resection of the re-projected features after a tiny exact
    unicycle motion) equals lateral_row . u."""
    rng = np.random.default_rng(100 + seed)
    _, k1, pts, pose, phi = _scene(rng)
    u = np.array([rng.uniform(0.5, 2.5), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)])
    z, h = 5.0, 1e-6

    def sigma_at(t):
        x, y, theta = pose
        v, omega, phi_dot = u
        th = theta + omega * t  # exact unicycle motion over t
        if abs(omega) > 1e-12:
            q = [x + v / omega * (math.sin(th) - math.sin(theta)),
                 y - v / omega * (math.cos(th) - math.cos(theta)), th]  # fmt: skip
        else:
            q = [x + v * t * math.cos(theta), y + v * t * math.sin(theta), th]
        X = abscissae(pts, np.array(q), phi + phi_dot * t, DELTA)
        vis = np.abs(X) < 1.19
        res = resect(pts[vis], X[vis], phi + phi_dot * t, k1, DELTA, iterations=30)
        lat, dth, _ = key_line_error(res.pose, k1)
        return lat / z, dth

    _, dth = sigma_at(0.0)
    fd = (sigma_at(h)[0] - sigma_at(-h)[0]) / (2 * h)
    assert fd == pytest.approx(np.array(lateral_row(dth, z)) @ u, rel=1e-5, abs=1e-7)


def test_a_robot_right_of_the_key_line_turns_left():
    for side in (1.0, -1.0):
        sigma = side * 1.2 / 5.0  # 1.2 m to the right (left), heading along the key's
        cmd = lateral_law(0.0, 0.0, sigma, 0.0, 0.0, 0.0, 0.0, Params(), k=1.0, H=0.0)
        assert np.sign(cmd.omega) == side  # right of the path: omega > 0, a left turn


X_ = st.floats(-2.0, 2.0)
SIG = st.floats(-0.5, 0.5)
ANG = st.floats(-math.pi / 2, math.pi / 2)
H_ = st.floats(0.0, 1.0)
Z_ = st.floats(0.4, 50.0)
D_ = st.floats(0.0, 0.79)
K_ = st.floats(0.0, 5.0)


@settings(max_examples=2000, deadline=None)
@given(X_, X_, SIG, ANG, ANG, ANG, st.floats(-1, 1), Z_, D_, H_, K_)
def test_closed_form_equals_generic_law(X, X_hat, sigma, dth, phi, alpha, vint, z, delta, H, k):
    params = Params(z=z, delta=delta)
    a = lateral_law(X, X_hat, sigma, dth, phi, alpha, vint, params, k, H=H)
    b = lateral_generic_law(X, X_hat, sigma, dth, phi, alpha, vint, params, k, H=H)
    assert np.allclose(a, b, rtol=0, atol=1e-9)
    J1 = lateral_primary_jacobian(X, phi, dth, z, delta, k)
    s1_dot = [params.lambda1 * (X_hat - X + k * sigma), params.v_hat + params.lambda1 * vint]
    assert np.allclose(J1 @ np.array(a), s1_dot, atol=1e-9)  # the primary task is untouched


@settings(max_examples=1000, deadline=None)
@given(X_, ANG, ANG, Z_, D_, K_)
def test_projector_is_the_papers(X, phi, dth, z, delta, k):
    """Only j_v changes: the null space of the new J1 is the paper's, P1 in closed form."""
    J1 = lateral_primary_jacobian(X, phi, dth, z, delta, k)
    P1 = primary_projector(X, phi, z, delta)
    assert np.allclose(P1, null_space_projector(J1), atol=1e-12)
    assert np.allclose(J1 @ P1, 0.0, atol=1e-12)
    assert np.allclose(J1 @ pseudo_inverse(J1), np.eye(2), atol=1e-12)
    assert np.array_equal(J1[:, 1:], primary_jacobian(X, phi, z, delta)[:, 1:])


@settings(max_examples=500, deadline=None)
@given(X_, X_, SIG, ANG, ANG, ANG, st.floats(-1, 1), H_)
def test_zero_gain_is_the_papers_law(X, X_hat, sigma, dth, phi, alpha, vint, H):
    p = Params()
    a = lateral_law(X, X_hat, sigma, dth, phi, alpha, vint, p, 0.0, H=H)
    assert tuple(a) == tuple(closed_form_law(X, X_hat, phi, alpha, vint, p, H=H))


def _straight_db(rng, n_keys=4, spacing=1.9, n=60):
    """Key images every ``spacing`` m along +x (pan 0), ideal features: ids, XY of the
    features in view (|X| < 1.19, 100 deg), sphere heights irrelevant (X only)."""
    from types import SimpleNamespace

    pts = np.column_stack(
        [rng.uniform(-2.0, 30.0, n), rng.choice([-1, 1], n) * rng.uniform(3, 20, n)]
    )
    keys = []
    for i in range(n_keys):
        pose = np.array([i * spacing, 0.0, 0.0])
        X = abscissae(pts, pose, 0.0, DELTA)
        ids = np.flatnonzero(np.abs(X) < 1.19)
        XY = np.column_stack([X[ids], np.zeros(len(ids))])
        keys.append(SimpleNamespace(pose=tuple(pose), ids=ids, XY=XY))
    return SimpleNamespace(keys=tuple(keys), frontend="ideal"), pts


def _observation(pts, pose, phi, t_ns=0):
    from types import SimpleNamespace

    from vortexnav.nav.types import Features

    X = abscissae(pts, np.asarray(pose, dtype=float), phi, DELTA)
    ids = np.flatnonzero(np.abs(X) < 1.19)
    XY = np.column_stack([X[ids], np.zeros(len(ids))])
    return SimpleNamespace(features=Features(ids, XY * 134.0, XY), phi=phi, t_ns=t_ns)


def test_the_navigator_part_estimates_the_offset_and_passes_keys():
    from vortexnav.nav.primary import LateralTask, make_primary

    rng = np.random.default_rng(5)
    db, pts = _straight_db(rng)
    task = make_primary("lateral", db, Params())
    assert isinstance(task, LateralTask) and make_primary("paper", db, Params()) is None
    ids, mapped = task.local_map(2)
    assert len(ids) >= 10 and np.allclose(mapped, pts[ids], atol=1e-8)
    pose = (2 * 1.9 - 1.0, -0.8, 0.15)  # 1 m before key 2, 0.8 m to its right
    sigma, dth, valid, n = task.estimate(_observation(pts, pose, 0.2), 2, 5.0)
    assert valid and n >= 10
    assert (sigma, dth) == pytest.approx((0.8 / 5.0, 0.15), abs=1e-6)
    assert not task.passed(_observation(pts, pose, 0.2, 1), 2)
    assert task.passed(_observation(pts, (2 * 1.9 + 0.05, -0.8, 0.15), 0.2, 2), 2)
    with pytest.raises(ValueError, match="primary must be one of"):
        make_primary("nope", db, Params())


def test_with_no_mapped_features_the_law_is_the_papers():
    from vortexnav.nav.primary import LateralTask
    from vortexnav.nav.types import AvoidanceOutput, ImageError

    rng = np.random.default_rng(6)
    db, pts = _straight_db(rng)
    task = LateralTask(db, Params())
    obs = _observation(pts[:0], (1.0, 0.0, 0.0), 0.1)  # nothing in view
    err = ImageError(0.05, -0.02, 12.0, 0)
    av = AvoidanceOutput(0.1, 0.3, np.zeros((1, 1)), np.zeros(2), 0.1)
    cmd, extra = task.command(obs, 1, None, err, av, 0.0, Params())
    assert not extra["lateral_valid"] and extra["lateral_sigma"] == 0.0
    assert tuple(cmd) == tuple(closed_form_law(0.05, -0.02, 0.1, 0.1, 0.0, Params(), H=0.3))


def test_the_last_key_is_reached_only_at_its_normal_line():
    """Revision 2 (home): at the last key image a valid pose alone decides, so the image test
    cannot end the run early; elsewhere, or without a valid pose, the task defers (None)."""
    from vortexnav.nav.primary import LateralTask, PaperTask

    rng = np.random.default_rng(5)
    db, pts = _straight_db(rng)
    task = LateralTask(db, Params())
    last = len(db.keys) - 1
    before = (last * 1.9 - 2.2, -0.2, 0.0)  # 2.2 m before home (the revision-1 failures)
    assert task.decides(_observation(pts, before, 0.0, 1), last, False) is False
    assert task.decides(_observation(pts, before, 0.0, 2), last - 1, True) is None
    after = (last * 1.9 + 0.05, -0.2, 0.0)
    assert task.decides(_observation(pts, after, 0.0, 3), last, False) is True
    assert task.decides(_observation(pts[:0], after, 0.0, 4), last, False) is None  # no pose
    assert PaperTask().decides(_observation(pts, after, 0.0, 5), last, False) is None


def test_a_navigator_with_the_lateral_task_ignores_the_image_test_at_the_last_key():
    from types import SimpleNamespace

    from vortexnav.nav.navigator import Navigator
    from vortexnav.nav.primary import LateralTask
    from vortexnav.nav.switching import Decision

    rng = np.random.default_rng(5)
    db, pts = _straight_db(rng)
    last = len(db.keys) - 1

    class Always:  # a switching rule whose image test always fires
        name, summary = "always", "always reached"

        def update(self, step):
            return Decision(True)

        def reset(self):
            pass

    nav = Navigator(db, Params(), switch_rule=Always(), primary=LateralTask(db, Params()))
    nav.key_index = last
    scan = SimpleNamespace(points_robot=np.zeros((0, 2)))

    def obs(pose, t):
        o = _observation(pts, pose, 0.0, t)
        return SimpleNamespace(features=o.features, phi=0.0, t_ns=t, scan=scan)

    class Front:
        def match(self, ob, key):
            from vortexnav.nav.types import ImageError

            return SimpleNamespace(error=lambda: ImageError(0.0, 0.0, 5.0, 10), info={})

    nav.frontend = Front()
    assert not nav.step(obs((last * 1.9 - 2.2, -0.2, 0.0), 1)).done
    assert nav.step(obs((last * 1.9 + 0.05, -0.2, 0.0), 2)).done
