"""The obstacle velocity observer (vortexnav.core.observer): clustering, the constant-velocity
Kalman filter on synthetic tracks, gating, track birth and death, and a box moving at 1 m/s
seen by a simulated planar scan (the velocity error after 1 s)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vortexnav.core import observer as O

DT = 1.0 / 30.0


def test_clusters_single_linkage():
    rng = np.random.default_rng(0)
    for _ in range(20):
        centres = rng.uniform(-10, 10, (int(rng.integers(1, 6)), 2))
        centres = centres[np.argsort(centres[:, 0])]
        # keep the groups > 1 m apart, points within a group 0.1 m apart along a segment
        if (
            len(centres) > 1
            and np.min(
                np.hypot(*(centres[:, None] - centres[None]).T)[~np.eye(len(centres), dtype=bool)]
            )
            < 2.0
        ):
            continue
        pts = np.vstack([c + np.column_stack((np.arange(6) * 0.1, np.zeros(6))) for c in centres])
        order = rng.permutation(len(pts))
        groups = O.clusters(pts[order], gap=0.3)
        assert len(groups) == len(centres)
        assert sorted(len(g) for g in groups) == [6] * len(centres)
        for g in groups:  # one group's points all near one centre
            p = pts[order][g]
            assert np.ptp(p[:, 1]) == pytest.approx(0.0) and np.ptp(p[:, 0]) < 0.6
    assert O.clusters(np.zeros((0, 2)), 0.3) == []


def _run(track, noise, rng, spec=None):
    obs = O.Observer(spec or O.ObserverSpec())
    for p in track:
        obs.update(p + rng.normal(0, noise, (3, 2)), DT)
    return obs


def test_velocity_converges_on_a_straight_track():
    """Three points around a centroid moving at a random constant velocity, 5 cm noise: after
    2 s the confirmed track's velocity is within 0.1 m/s (over seeded draws)."""
    rng = np.random.default_rng(1)
    offsets = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])
    for _ in range(10):
        v = rng.uniform(-1.5, 1.5, 2)
        p0 = rng.uniform(-5, 5, 2)
        t = np.arange(60) * DT
        track = [p0 + v * ti + offsets for ti in t]
        obs = _run(track, 0.02, rng)
        (tr,) = obs.confirmed()
        assert np.hypot(*(tr.velocity - v)) < 0.1
        assert np.hypot(*(tr.position - (p0 + v * t[-1] + offsets.mean(0)))) < 0.05


def test_gate_rejects_a_far_outlier_and_tracks_are_born_and_dropped():
    spec = O.ObserverSpec(max_misses=3)
    obs = O.Observer(spec)
    blob = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])
    for k in range(10):
        obs.update(blob + np.array([0.03 * k, 0.0]), DT)  # 0.9 m/s along x
    (tr,) = obs.confirmed()
    # a cluster 3 m away (beyond the 1 m gate) in place of the tracked one: not associated
    obs.update(blob + np.array([3.0, 0.0]), DT)
    ids = {t.id for t in obs.tracks}
    assert tr.id in ids and len(ids) == 2  # the old track kept (missed), a new one born
    old = next(t for t in obs.tracks if t.id == tr.id)
    assert old.misses == 1 and np.allclose(old.velocity, tr.velocity)  # predicted only
    for _ in range(spec.max_misses):  # missed for more than max_misses scans: dropped
        obs.update(blob + np.array([3.0, 0.0]), DT)
    assert tr.id not in {t.id for t in obs.tracks}
    # one point (under min_points): no cluster, no track
    assert O.Observer(spec).update(np.array([[1.0, 1.0]]), DT) == []


def test_two_crossing_tracks_keep_their_identities():
    """Two obstacles 2 m apart moving in parallel keep one track each."""
    obs = O.Observer()
    blob = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])
    for k in range(45):
        t = k * DT
        obs.update(
            np.vstack([blob + np.array([t, 0.0]), blob + np.array([0.0, 2.0 - 0.5 * t])]), DT
        )
    a, b = sorted(obs.confirmed(), key=lambda tr: tr.position[1])
    assert np.hypot(*(a.velocity - [1.0, 0.0])) < 0.1
    assert np.hypot(*(b.velocity - [0.0, -0.5])) < 0.1
    assert obs.next_id == 2


def _scan_box(centre, size, yaw, sensor, n_rays=181, range_m=5.0):
    """Hit points (n, 2) of a planar scan from ``sensor`` (x, y, heading) over 180 deg on a
    rectangle (centre, size (length, width), yaw): exact ray-rectangle intersections."""
    x0, y0, th = sensor
    ang = th + np.radians(np.linspace(-90, 90, n_rays))
    d = np.column_stack((np.cos(ang), np.sin(ang)))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])  # world -> box frame
    o = rot @ (np.array([x0, y0]) - centre)
    db = d @ rot.T
    half = np.asarray(size) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half[None] - o[None]) / db
        t2 = (half[None] - o[None]) / db
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmin > 0) & (tmin < range_m)
    return np.array([x0, y0]) + d[hit] * tmin[hit, None]


@pytest.mark.parametrize(
    ("start", "velocity"),
    [((3.0, -2.0), (0.0, 1.0)), ((4.0, 0.2), (-1.0, 0.0)), ((1.5, 0.5), (0.7071, 0.7071))],
    ids=["crossing", "head-on", "ahead-diagonal"],
)
def test_a_box_moving_at_1_m_s_seen_by_a_scan(start, velocity):
    """A 0.5 x 0.5 m box moving at 1 m/s, scanned at 30 Hz from a still sensor at the origin
    (1 deg rays, 1 cm range noise): after 1 s the observer's velocity error is < 0.1 m/s."""
    rng = np.random.default_rng(7)
    obs = O.Observer()
    v = np.array(velocity)
    for k in range(31):  # 0 .. 1 s
        centre = np.array(start) + v * k * DT
        pts = _scan_box(centre, (0.5, 0.5), 0.3, (0.0, 0.0, 0.0))
        pts = pts + rng.normal(0, 0.01, pts.shape)
        obs.update(pts, DT)
    (tr,) = obs.confirmed()
    assert np.hypot(*(tr.velocity - v)) < 0.1


def test_frames():
    """robot_to_world and world_to_robot_velocity agree with the robot frame's axes: x' to the
    right, z' forward."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        x, y, th = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)
        fwd = O.robot_to_world(np.array([[0.0, 1.0]]), x, y, th)[0] - [x, y]
        right = O.robot_to_world(np.array([[1.0, 0.0]]), x, y, th)[0] - [x, y]
        assert fwd == pytest.approx([math.cos(th), math.sin(th)])
        assert right == pytest.approx([math.sin(th), -math.cos(th)])
        v = rng.normal(size=(4, 2))
        vr = O.world_to_robot_velocity(v, th)
        back = O.robot_to_world(vr, 0.0, 0.0, th)
        assert back == pytest.approx(v)


def _pass_by(spec, centre, size, yaw, velocity, seed, steps=90):
    """Velocity errors [m/s] after 1 s of the confirmed track nearest a box (centre (x, y) at
    t = 0, moving at ``velocity``) scanned at 30 Hz from a sensor driving along x at 2 m/s with
    the paper world's scanner (1 deg rays over 180 deg out to 3 m, 1 cm range noise)."""
    rng = np.random.default_rng(seed)
    obs = O.Observer(spec)
    v = np.asarray(velocity, dtype=float)
    errors = []
    for k in range(steps):
        c = np.asarray(centre) + v * k * DT
        pts = _scan_box(c, size, yaw, (2.0 * k * DT, 0.0, 0.0), n_rays=181, range_m=3.0)
        obs.update(pts + rng.normal(0, 0.01, pts.shape), DT)
        if k * DT >= 1.0 and obs.confirmed():
            tr = min(obs.confirmed(), key=lambda t: np.hypot(*(t.position - c)))
            if np.hypot(*(tr.position - c)) < 1.0:
                errors.append(float(np.hypot(*(tr.velocity - v))))
    return np.array(errors)


def test_the_static_surface_test_steadies_static_boxes():
    """Static boxes (1.4 x 0.3, 0.8 x 0.8, 2 x 1 m) beside the way of a scanner driving past:
    with ``static_lag = 10`` the median apparent speed is under 0.05 m/s and under the plain
    observer's (three seeds each); the velocity of a box moving at 1 m/s (a vehicle ahead, a
    walker head-on) is still estimated within 0.1 m/s (median)."""
    plain, static = O.ObserverSpec(), O.ObserverSpec(static_lag=10)
    boxes = (((6.0, 0.9), (1.4, 0.3), 0.5), ((6.0, -1.0), (0.8, 0.8), 0.3),
             ((7.0, 1.2), (2.0, 1.0), 1.0))  # fmt: skip
    for centre, size, yaw in boxes:
        a = np.concatenate([_pass_by(plain, centre, size, yaw, (0, 0), s) for s in range(3)])
        b = np.concatenate([_pass_by(static, centre, size, yaw, (0, 0), s) for s in range(3)])
        assert np.median(b) < 0.05 and np.median(b) < np.median(a)
    for centre, velocity in (((4.0, 0.0), (1.0, 0.0)), ((8.0, 0.1), (-1.0, 0.0))):
        for seed in range(3):
            e = _pass_by(static, centre, (0.5, 0.5), 0.0, velocity, seed, steps=75)
            assert len(e) and np.median(e) < 0.1
