"""Opt-in variant ``lateral``: a primary task that regulates the lateral error as well.

The paper's primary task s1 = [X, integral of v] corrects the heading through the centroid
abscissa X; a lateral offset from the taught path shows in X only through the parallax of near
features, so far features hardly pull the robot back (Section V: "some portions of the replayed
path are far from the taught one"). Teach-and-repeat systems that get home regulate the lateral
error too, from a local reconstruction of the taught path: VT&R (Furgale & Barfoot, J. Field
Robotics 2010: a local metric map per teach segment, localisation against it), and the
visual-memory controllers of Royer et al. (IJCV 2007) and Courbon et al. (2009), which control
the lateral and angular error to the segment between two key images.

**What is measured.** Only image bearings and the teach pass's key poses (the odometry a teach
pass records, as VT&R's does): no depth sensor, and nothing of the replay's own pose.

- *Local map* (:func:`triangulate`): a feature matched in neighbouring key images (i - 1, i,
  i + 1, taken with the pan at 0) is triangulated in the ground plane from its bearings
  ``yaw - atan X`` seen from the key optical centres (C = R + delta ahead), least squares over
  the views; features with less than ``MIN_PARALLAX`` rad of parallax are left out.
- *Resection* (:func:`resect`): the robot pose (x, y, theta) that best explains the current
  image's X of the mapped features (Gauss-Newton on the abscissa residuals, pan phi known),
  started at the key pose.
- *Lateral error* (:func:`key_line_error`): the robot's signed offset ``l`` from the key's
  line (through the key pose along its heading; positive to its right) and its heading
  relative to the key's, dtheta (CCW). The key's line, not the chord between two key images:
  X regulates the camera toward the key's heading, and on a curve a chord reference (0.13 rad
  off the key's heading here) made the two terms settle against each other 0.35-0.5 m off.

In this world a two-view estimate from the images alone (the planar essential matrix, whose
depth cue is the points' Y) was tried first and failed: the features lie within 0.5 m of the
camera's height, so their Y is 1-3 px, the size of the features' centroid errors.

**The task.** The lateral feature is ``sigma = l / z``: the abscissa shift a point at the
paper's fixed depth z shows for the offset l. With the key's line fixed, dl/dt = -v sin(dtheta)
(unicycle; omega and phi_dot do not move R sideways), so its row is
``[-sin(dtheta) / z, 0, 0]`` (:func:`lateral_row`). s1 = [X - k sigma, integral of v], desired
[X^, integral of v^] (sigma^ = 0): row (10) becomes ``[j_v + k sin(dtheta)/z, j_omega, j_phi]``,
row (12) is unchanged. Only j_v changes, so J1 stays full rank (j_phi = 1 + X^2 > 0), Theorem 1
holds as it is, P1 is the paper's projector exactly (avoidance acts in the same null space), and
law (13) keeps its closed form with the new j_v and lambda1 (X^ - X + k sigma) in place of
lambda1 (X^ - X) (:func:`lateral_law`, checked against the generic law (8) in the tests).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from vortexnav.core.activation import activation
from vortexnav.core.visual import Command, LawParams, secondary_tasks_law, visual_row

MIN_PARALLAX = 0.02  # rad between the extreme bearings of a mapped feature
MIN_POINTS = 4  # mapped features needed in the current image for a resection
MAX_RMS = 0.02  # normalized abscissa residual (about 2.7 px at fx = 134) for a valid pose
MAX_SIGMA = 0.5  # |sigma| is clipped here (2.5 m of offset at z = 5 m)


def _camera(pose: np.ndarray, delta: float) -> np.ndarray:
    """Optical centre (x, y) of a robot at pose (x, y, theta): delta ahead of R."""
    return pose[:2] + delta * np.array([math.cos(pose[2]), math.sin(pose[2])])


def triangulate(
    poses: np.ndarray, X: np.ndarray, delta: float, min_parallax: float = MIN_PARALLAX
) -> np.ndarray | None:
    """Ground-plane position of a point from its abscissae in several views (pan 0).

    Args:
        poses: (m, 3) robot poses (x, y, theta) of the views [m, rad]; X: (m,) its normalized
            abscissa in each (right positive); delta: R-to-C distance [m].

    Returns:
        (2,) the point (least squares intersection of the bearing lines), or None when its
        bearings span less than ``min_parallax`` rad or it lies behind a view.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    beta = poses[:, 2] - np.arctan(np.asarray(X, dtype=float))  # bearing, CCW from world x
    if len(beta) < 2 or np.ptp(np.unwrap(beta)) < min_parallax:
        return None
    C = np.array([_camera(p, delta) for p in poses])
    n = np.column_stack([-np.sin(beta), np.cos(beta)])  # normal of each bearing line
    A = n.T @ n
    b = n.T @ np.sum(n * C, axis=1)
    p = np.linalg.solve(A, b)
    ahead = np.sum((p - C) * np.column_stack([np.cos(beta), np.sin(beta)]), axis=1)
    return p if (ahead > 0).all() else None


def abscissae(points: np.ndarray, pose: np.ndarray, phi: float, delta: float) -> np.ndarray:
    """Normalized abscissae X (n,) of ground-plane points (n, 2) seen by a robot at pose
    (x, y, theta) with pan phi; points behind the camera give inf."""
    yaw = pose[2] + phi
    d = np.asarray(points, dtype=float) - _camera(np.asarray(pose, dtype=float), delta)
    xc = d @ np.array([math.sin(yaw), -math.cos(yaw)])  # right
    zc = d @ np.array([math.cos(yaw), math.sin(yaw)])  # forward
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(zc > 1e-6, xc / zc, np.inf)


class Resection(NamedTuple):
    """pose: (3,) robot pose (x, y, theta) [m, rad]; rms: abscissa residual (normalized);
    n: points used."""

    pose: np.ndarray
    rms: float
    n: int


def resect(
    points: np.ndarray,
    X: np.ndarray,
    phi: float,
    start: np.ndarray,
    delta: float,
    iterations: int = 8,
) -> Resection | None:
    """The robot pose whose view of ``points`` (n, 2) gives the abscissae ``X`` (n,), pan phi
    [rad] known: Gauss-Newton on the abscissa residuals from ``start`` (x, y, theta), with
    analytic derivatives. None with fewer than ``MIN_POINTS`` points or a point behind the
    camera at the solution."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float)
    if len(P) < MIN_POINTS:
        return None
    return _gauss_newton(P, X, phi, np.asarray(start, dtype=float).copy(), delta, iterations)


def _gauss_newton(P, X, phi, q, delta, iterations) -> Resection | None:
    """Gauss-Newton of :func:`resect` from q (3,) on the points P (n, 2) and abscissae X (n,),
    any n >= 1 (a minimal sample has 3); None when a point is behind the camera at q."""
    lin = _linearise(P, X, phi, q, delta)
    if lin is None:
        return None
    rcond = np.finfo(np.float64).eps * max(len(P), 3)  # numpy.linalg.lstsq's default
    for _ in range(iterations):
        r, J = lin
        step = _lstsq(J, -r, rcond)
        for _halving in range(6):  # keep every point in front of the camera
            new = _linearise(P, X, phi, q + step, delta)
            if new is not None and float(new[0] @ new[0]) <= float(r @ r) + 1e-30:
                break
            step = 0.5 * step
        else:
            break
        q, lin = q + step, new
        if np.abs(step).max() < 1e-12:
            break
    r = lin[0]
    return Resection(q, float(np.sqrt(np.mean(r**2))), len(P))


def _lstsq_failed(err, flag):
    raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares")


def _lapack_lstsq():
    """numpy's own least-squares gufunc (numpy >= 2.0; None before, or if it moves)."""
    try:
        from numpy.linalg import _umath_linalg
    except ImportError:  # pragma: no cover
        return None
    return getattr(_umath_linalg, "lstsq", None)


_LAPACK_LSTSQ = _lapack_lstsq()


def _lstsq(J: np.ndarray, b: np.ndarray, rcond: float) -> np.ndarray:
    """``numpy.linalg.lstsq(J, b, rcond)[0]`` for a (m, 3) float64 J and (m,) b: the same
    LAPACK routine on the same arrays (so the same bits), without the wrapper's checks and
    conversions, which cost more than the solve of a resection's small systems (the wrapper
    itself where numpy has no such gufunc)."""
    if _LAPACK_LSTSQ is None:  # pragma: no cover
        return np.linalg.lstsq(J, b, rcond=rcond)[0]
    with np.errstate(call=_lstsq_failed, invalid="call", over="ignore", divide="ignore",
                     under="ignore"):  # fmt: skip
        x = _LAPACK_LSTSQ(J, b[:, None], rcond, signature="ddd->ddid")[0]
    return x[:, 0]


def _linearise(P, X, phi, q, delta):
    """(residuals X(q) - X (n,), their Jacobian (n, 3) with respect to (x, y, theta)), or None
    when a point is not in front of the camera at q. A few points (a RANSAC sample) in plain
    floats, more in numpy: the same operations in the same order, so the same bits."""
    if len(P) <= SCALAR_POINTS:
        return _linearise_few(P, X, phi, q, delta)
    yaw = q[2] + phi
    cy, sy = math.cos(yaw), math.sin(yaw)
    ct, st = math.cos(q[2]), math.sin(q[2])
    d0 = P[:, 0] - (q[0] + delta * ct)  # the offset from the optical centre
    d1 = P[:, 1] - (q[1] + delta * st)
    xc = d0 * sy - d1 * cy
    zc = d0 * cy + d1 * sy
    if np.count_nonzero(zc <= 1e-6):
        return None
    # d(xc, zc)/d(x, y): the offset d changes by -I; d/dtheta: d changes by -delta (-st, ct),
    # and the yaw too (d xc/d yaw = zc, d zc/d yaw = -xc)
    dd0, dd1 = -delta * -st, -delta * ct
    dxc_th = dd0 * sy - dd1 * cy + zc
    dzc_th = dd0 * cy + dd1 * sy - xc
    z2 = zc * zc
    J = np.empty((len(P), 3))
    np.divide(-sy * zc + xc * cy, z2, out=J[:, 0])
    np.divide(cy * zc + xc * sy, z2, out=J[:, 1])
    np.divide(dxc_th * zc - xc * dzc_th, z2, out=J[:, 2])
    return xc / zc - X, J


SCALAR_POINTS = 8  # _linearise in plain floats up to this many points (numpy's per-call cost)


def _linearise_few(P, X, phi, q, delta):
    """:func:`_linearise` of a few points, element by element in plain floats."""
    th = float(q[2])
    yaw = th + phi
    cy, sy = math.cos(yaw), math.sin(yaw)
    ct, st = math.cos(th), math.sin(th)
    ox, oy = float(q[0]) + delta * ct, float(q[1]) + delta * st
    dd0, dd1 = -delta * -st, -delta * ct
    res, rows = [], []
    for (px, py), x in zip(P.tolist(), X.tolist(), strict=True):
        d0, d1 = px - ox, py - oy
        xc = d0 * sy - d1 * cy
        zc = d0 * cy + d1 * sy
        if zc <= 1e-6:
            return None
        dxc_th = dd0 * sy - dd1 * cy + zc
        dzc_th = dd0 * cy + dd1 * sy - xc
        z2 = zc * zc
        rows.append(((-sy * zc + xc * cy) / z2, (cy * zc + xc * sy) / z2,
                     (dxc_th * zc - xc * dzc_th) / z2))  # fmt: skip
        res.append(xc / zc - x)
    return np.array(res), np.array(rows)


class RobustResection(NamedTuple):
    """The outcome of :func:`robust_resect`.

    pose: (3,) robot pose (x, y, theta) [m, rad], or None when not valid; rms: abscissa
    residual of the inliers (normalized; nan when not valid); n: points given; inliers: (n,)
    bool; reason: "" when the pose is valid, else why not: ``few_points`` (fewer than
    ``min_inliers`` given), ``few_inliers`` (no hypothesis with that many inliers),
    ``degenerate`` (the inliers' bearings span less than ``MIN_SPREAD`` rad, or the pose is
    not determined by them: the Jacobian's condition number above ``MAX_CONDITION``) or
    ``residual`` (the inliers' rms above ``MAX_RMS``)."""

    pose: np.ndarray | None
    rms: float
    n: int
    inliers: np.ndarray
    reason: str

    @property
    def valid(self) -> bool:
        return not self.reason


RANSAC_SAMPLE = 3  # a minimal set: three abscissae fix (x, y, theta)
MIN_INLIERS = 6  # inliers a robust pose needs
MIN_SPREAD = 0.1  # rad: the inliers' bearings in the image must span this
MAX_CONDITION = 1e6  # of the inliers' Jacobian at the pose


def _not_valid(n: int, reason: str, inliers: np.ndarray | None = None) -> RobustResection:
    mask = np.zeros(n, dtype=bool) if inliers is None else inliers
    return RobustResection(None, math.nan, n, mask, reason)


def robust_resect(
    points: np.ndarray,
    X: np.ndarray,
    phi: float,
    start: np.ndarray,
    delta: float,
    *,
    threshold: float,
    seed: int = 0,
    max_trials: int = 64,
    confidence: float = 0.999,
    min_inliers: int = MIN_INLIERS,
) -> RobustResection:
    """:func:`resect` robust to wrong correspondences: RANSAC over minimal sets of
    ``RANSAC_SAMPLE`` points (Gauss-Newton from ``start`` on each sample), scored by the MSAC
    cost (squared residuals capped at ``threshold``^2), the number of trials adapted to the
    best inlier fraction (``confidence``, at most ``max_trials``), then Gauss-Newton on the
    inliers, re-selected twice. The samples come from ``numpy.random.default_rng(seed)``: the
    same input gives the same pose.

    Args:
        points: (n, 2) ground-plane points [m]; X: (n,) their abscissae (normalized); phi: pan
            [rad]; start: (3,) first guess (x, y, theta); delta: R-to-C distance [m];
            threshold: inlier residual (normalized abscissa).

    Returns:
        A :class:`RobustResection`; its ``reason`` says why a pose is not valid.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float).reshape(-1)
    n = len(P)
    if n < max(min_inliers, RANSAC_SAMPLE):
        return _not_valid(n, "few_points")
    if np.ptp(np.arctan(X)) < MIN_SPREAD:
        return _not_valid(n, "degenerate")
    start = np.asarray(start, dtype=float)
    best = _ransac(P, X, phi, start, delta, threshold, seed, max_trials, confidence)
    if best is None or best[1].sum() < min_inliers:
        return _not_valid(n, "few_inliers")
    q, inl = best
    for _ in range(2):
        res = _gauss_newton(P[inl], X[inl], phi, q.copy(), delta, 8)
        if res is None:
            break
        q = res.pose
        inl = np.abs(abscissae(P, q, phi, delta) - X) <= threshold
        if inl.sum() < min_inliers:
            return _not_valid(n, "few_inliers", inl)
    return _checked(P, X, phi, q, delta, inl)


def _ransac(P, X, phi, start, delta, threshold, seed, max_trials, confidence):
    """(pose (3,), inliers (n,)) of the best MSAC hypothesis, or None (no sample fitted)."""
    rng = np.random.default_rng(seed)
    n = len(P)
    best, best_cost = None, math.inf
    trials, t = max_trials, 0
    while t < trials:
        t += 1
        sample = rng.choice(n, RANSAC_SAMPLE, replace=False)
        if np.ptp(np.arctan(X[sample])) < 1e-3:  # one bearing: no pose
            continue
        hyp = _gauss_newton(P[sample], X[sample], phi, start.copy(), delta, 8)
        if hyp is None or not hyp.rms <= threshold:
            continue
        r = np.abs(abscissae(P, hyp.pose, phi, delta) - X)
        cost = float(np.sum(np.minimum(r, threshold) ** 2))
        if cost < best_cost:
            inl = r <= threshold
            best, best_cost = (hyp.pose, inl), cost
            w = float(inl.mean()) ** RANSAC_SAMPLE
            if w >= 1.0:
                break
            if w > 0:
                trials = min(max_trials, math.ceil(math.log(1 - confidence) / math.log(1 - w)))
    return best


def _checked(P, X, phi, q, delta, inl) -> RobustResection:
    """The final pose's checks: spread, conditioning and residual of the inliers."""
    n = len(P)
    if np.ptp(np.arctan(X[inl])) < MIN_SPREAD:
        return _not_valid(n, "degenerate", inl)
    lin = _linearise(P[inl], X[inl], phi, q, delta)
    if lin is None:
        return _not_valid(n, "degenerate", inl)
    sv = np.linalg.svd(lin[1], compute_uv=False)
    if not sv[-1] * MAX_CONDITION > sv[0]:
        return _not_valid(n, "degenerate", inl)
    rms = float(np.sqrt(np.mean(lin[0] ** 2)))
    if rms > MAX_RMS:
        return RobustResection(None, rms, n, inl, "residual")
    return RobustResection(q, rms, n, inl, "")


def key_line_error(pose: np.ndarray, key_pose: np.ndarray) -> tuple[float, float, float]:
    """(l, dtheta, s): the signed offset of R [m] from the key's line (through the key pose,
    along its heading), positive to its right; the robot heading relative to the key's [rad],
    CCW, in (-pi, pi]; and how far R is past the key along that line [m] (> 0: passed)."""
    th = float(key_pose[2])
    d = np.asarray(pose[:2], dtype=float) - np.asarray(key_pose[:2], dtype=float)
    lat = float(d @ np.array([math.sin(th), -math.cos(th)]))
    along = float(d @ np.array([math.cos(th), math.sin(th)]))
    dth = (float(pose[2]) - th + math.pi) % (2 * math.pi) - math.pi
    return lat, dth, along


def lateral_row(dtheta: float, z: float) -> tuple[float, float, float]:
    """The Jacobian row of sigma = l / z with respect to u = [v, omega, phi_dot]:
    dl/dt = -v sin(dtheta) for a fixed reference line."""
    return -math.sin(dtheta) / z, 0.0, 0.0


def lateral_visual_row(
    X: float, phi: float, dtheta: float, z: float, delta: float, k: float
) -> tuple[float, float, float]:
    """Row of s_{1,1} = X - k sigma: row (11) minus k times :func:`lateral_row`."""
    j_v, j_omega, j_phi = visual_row(X, phi, z, delta)  # eq. (11)
    return j_v - k * lateral_row(dtheta, z)[0], j_omega, j_phi


def lateral_primary_jacobian(
    X: float, phi: float, dtheta: float, z: float, delta: float, k: float
) -> np.ndarray:
    """J1 of the lateral task: :func:`lateral_visual_row` and row (12) stacked, (2, 3)."""
    return np.array([lateral_visual_row(X, phi, dtheta, z, delta, k), (1.0, 0.0, 0.0)])


def lateral_law(
    X: float,
    X_hat: float,
    sigma: float,
    dtheta: float,
    phi: float,
    alpha: float,
    v_integral: float,
    params: LawParams,
    k: float,
    H: float | None = None,
) -> Command:
    """Law (13) for the lateral task: the closed form with the row of
    :func:`lateral_visual_row` and the error lambda1 (X^ - X + k sigma).

    Args:
        X, X_hat: centroid abscissae (normalized); sigma: l / z; dtheta: heading to the
            key's [rad]; phi: pan [rad]; alpha: vortex heading [rad]; v_integral: integral
            of (v^ - v) dt [m]; params: gains, z, delta, beta, v_hat; k: lateral gain (0: the
            paper's law (13)); H: activation, by default H(alpha, beta).
    """
    if H is None:
        H = activation(alpha, params.beta)
    l1, l2 = params.lambda1, params.lambda2
    j_v, j_omega, j_phi = lateral_visual_row(X, phi, dtheta, params.z, params.delta, k)
    v = params.v_hat + l1 * v_integral  # eq. (13), first row
    visual = l1 * (X_hat - X + k * sigma) - j_v * v
    omega = (1.0 - H) * (visual + j_phi * l2 * phi) / j_omega + H * l2 * alpha  # eq. (13)
    phi_dot = H * (visual - j_omega * l2 * alpha) / j_phi - (1.0 - H) * l2 * phi  # eq. (13)
    return Command(v, omega, phi_dot)


def lateral_generic_law(
    X: float,
    X_hat: float,
    sigma: float,
    dtheta: float,
    phi: float,
    alpha: float,
    v_integral: float,
    params: LawParams,
    k: float,
    H: float | None = None,
) -> Command:
    """The same command through the generic projected-gradient law (8) (to check
    :func:`lateral_law`)."""
    if H is None:
        H = activation(alpha, params.beta)
    l1 = params.lambda1
    J1 = lateral_primary_jacobian(X, phi, dtheta, params.z, params.delta, k)
    s1_dot = np.array([l1 * (X_hat - (X - k * sigma)), params.v_hat + l1 * v_integral])  # (5)
    return secondary_tasks_law(J1, s1_dot, phi, alpha, params.lambda2, H)
