"""Speed-ups that must return the very same bits as the plain computation they replace:
each fast path against a reference written the straightforward way, on seeded random inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _inside_loop_reference(path, xy):
    """Even-odd ray casting, one polyline edge at a time."""
    q = np.asarray(xy, dtype=float).reshape(-1, 2)
    a = path.points
    b = np.roll(a, -1, axis=0)
    inside = np.zeros(len(q), dtype=bool)
    for (x1, y1), (x2, y2) in zip(a, b, strict=True):
        crosses = (y1 > q[:, 1]) != (y2 > q[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x1 + (q[:, 1] - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (q[:, 0] < x_at)
    return inside


def _deviation_reference(xy, path_xy, closed):
    """Distance to every segment of the polyline, then the minimum."""
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    a = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if closed and a.shape[0] > 2:
        a = np.vstack([a, a[:1]])
    s0, d = a[:-1], a[1:] - a[:-1]
    len2 = np.einsum("ij,ij->i", d, d)
    len2 = np.where(len2 > 0, len2, 1.0)
    q = p[:, None, :]
    u = np.clip(np.einsum("kij,ij->ki", q - s0[None], d) / len2, 0.0, 1.0)
    return np.linalg.norm(q - (s0[None] + u[..., None] * d[None]), axis=2).min(axis=1)


def test_inside_loop_equals_the_edge_by_edge_loop():
    from vortexnav.world import inside_loop, load_world

    path = load_world(ROOT / "datasets" / "worlds" / "paper.toml").path
    rng = np.random.default_rng(3)
    for trial in range(6):
        xy = rng.uniform(path.points.min(0) - 20, path.points.max(0) + 20, (700, 2))
        xy[:50] = path.points[rng.integers(0, len(path.points), 50)]  # on vertices
        xy[50:100, 1] = path.points[rng.integers(0, len(path.points), 50), 1]  # vertex heights
        got, want = inside_loop(path, xy), _inside_loop_reference(path, xy)
        assert np.array_equal(got, want), trial
        assert 0 < got.sum() < len(xy)


def test_path_deviation_equals_the_search_over_every_segment():
    from vortexnav.evaluate.metrics import path_deviation
    from vortexnav.world import load_world

    taught = load_world(ROOT / "datasets" / "worlds" / "paper.toml").path.points
    rng = np.random.default_rng(4)
    for trial in range(8):
        near = taught[rng.integers(0, len(taught), 900)] + rng.normal(0, 0.3 + trial, (900, 2))
        far = rng.uniform(-40, 60, (300, 2))
        xy = np.concatenate([near, far])
        path = taught if trial % 2 else rng.normal(0, 1, (300, 2)).cumsum(axis=0)
        for closed in (False, True):
            got = path_deviation(xy, path, closed=closed)
            assert got.tobytes() == _deviation_reference(xy, path, closed).tobytes(), trial


def test_one_point_projection_equals_the_batched_search():
    """path.project of one point (the teach drive's query: nearest block and its neighbours)
    gives the bits of the batched block search, itself the brute-force argmin."""
    from vortexnav.world import load_world

    path = load_world(ROOT / "datasets" / "worlds" / "paper.toml").path
    rng = np.random.default_rng(5)
    on = path.points[rng.integers(0, len(path.points), 400)]
    qs = np.concatenate(
        [on + rng.normal(0, 1, (400, 1)) * 10.0 ** rng.uniform(-7, 0.5, (400, 1)),
         rng.uniform(-30, 60, (200, 2))]
    )  # fmt: skip
    for q in qs:
        single = path._nearest(q[None, :])
        batch = path._nearest(np.stack([q, q + 100.0]))  # two points: the block search
        for x, y in zip(single, batch, strict=True):
            assert np.asarray(x).tobytes() == np.asarray(y)[:1].tobytes()
        s, off = path.project(q)
        s_b, off_b = path.project(q[None, :])
        assert (s, off) == (float(s_b[0]), float(off_b[0]))


def _spline_reference(pts, knots, m, t, order):
    """The periodic cubic spline's value (0) or first derivative (1), one order per call."""
    n = len(pts)
    t = np.mod(np.asarray(t, dtype=float), knots[-1])
    i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n - 1)
    j = (i + 1) % n
    h = (knots[i + 1] - knots[i])[:, None]
    u = (t - knots[i])[:, None]
    w = h - u
    ci = pts[i] / h - m[i] * h / 6.0
    cj = pts[j] / h - m[j] * h / 6.0
    if order == 0:
        return m[i] * w**3 / (6 * h) + m[j] * u**3 / (6 * h) + ci * w + cj * u
    return -m[i] * w**2 / (2 * h) + m[j] * u**2 / (2 * h) - ci + cj


def test_pose_at_equals_its_value_and_derivative_evaluated_apart():
    from vortexnav.world import load_world

    path = load_world(ROOT / "datasets" / "worlds" / "paper.toml").path
    s = np.random.default_rng(6).uniform(-70, 130, 500)
    x, y, th = path.pose_at(s)
    t = path._t_at(s)
    xy = _spline_reference(path.control_points, path._knots, path._m, t, 0)
    d = _spline_reference(path.control_points, path._knots, path._m, t, 1)
    assert x.tobytes() == xy[:, 0].tobytes() and y.tobytes() == xy[:, 1].tobytes()
    assert th.tobytes() == np.arctan2(d[:, 1], d[:, 0]).tobytes()
    one = path.pose_at(float(s[0]))
    assert one == (float(x[0]), float(y[0]), float(th[0]))


def test_distance_band_equals_the_exact_distances_compared():
    """ClosedPath.within (the features' rejection sampling) against distance_to compared with
    the band's ends, on points drawn as a world draws them and on points placed at the ends."""
    from vortexnav.world import load_world

    path = load_world(ROOT / "datasets" / "worlds" / "paper.toml").path
    rng = np.random.default_rng(11)
    for lo, hi in ((6.0, 25.0), (0.0, 3.0), (1.5, 9.0), (10.0, 40.0)):
        q = rng.uniform(path.points.min(0) - hi - 2, path.points.max(0) + hi + 2, (6000, 2))
        d = path.distance_to(q)
        np.testing.assert_array_equal(path.within(q, lo, hi), (d >= lo) & (d <= hi))
        # points at (about) the band's ends, where only the exact distance decides
        s = rng.uniform(0.0, path.length, 400)
        x, y, th = (np.asarray(v) for v in path.pose_at(s))
        normal = np.column_stack((-np.sin(th), np.cos(th)))
        off = np.where(rng.random(400) < 0.5, lo, hi) * (1 + rng.normal(0, 1e-12, 400))
        e = np.column_stack((x, y)) + normal * off[:, None] * rng.choice([-1, 1], 400)[:, None]
        de = path.distance_to(e)
        np.testing.assert_array_equal(path.within(e, lo, hi), (de >= lo) & (de <= hi))


def _linearise_reference(P, X, phi, q, delta):
    """The resection's residuals and Jacobian written with whole-array numpy operations."""
    import math

    yaw = q[2] + phi
    cy, sy = math.cos(yaw), math.sin(yaw)
    ct, st = math.cos(q[2]), math.sin(q[2])
    d = P - (q[:2] + delta * np.array([ct, st]))
    xc = d[:, 0] * sy - d[:, 1] * cy
    zc = d[:, 0] * cy + d[:, 1] * sy
    if (zc <= 1e-6).any():
        return None
    dd = -delta * np.array([-st, ct])
    dxc_th = dd[0] * sy - dd[1] * cy + zc
    dzc_th = dd[0] * cy + dd[1] * sy - xc
    z2 = zc * zc
    J = np.column_stack(
        [(-sy * zc + xc * cy) / z2, (cy * zc + xc * sy) / z2, (dxc_th * zc - xc * dzc_th) / z2]
    )
    return xc / zc - X, J


def test_resection_linearisation_equals_the_whole_array_reference():
    """Both paths of the resection's linearisation (plain floats for a RANSAC sample, numpy
    for more points) give the reference's bits, and refuse the same poses."""
    from vortexnav.core.lateral import SCALAR_POINTS, _linearise

    rng = np.random.default_rng(11)
    refused = 0
    for trial in range(400):
        n = int(rng.integers(1, 3 * SCALAR_POINTS))
        P = rng.uniform(-15, 15, (n, 2))
        X = rng.normal(0, 0.5, n)
        q = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        phi, delta = float(rng.uniform(-1.5, 1.5)), float(rng.uniform(0.0, 0.5))
        got, want = _linearise(P, X, phi, q, delta), _linearise_reference(P, X, phi, q, delta)
        if want is None:
            refused += 1
            assert got is None, trial
            continue
        assert got[0].tobytes() == want[0].tobytes(), trial
        assert got[1].tobytes() == want[1].tobytes(), trial
    assert 0 < refused < 400  # both outcomes were exercised


def test_resection_least_squares_equals_numpy_lstsq():
    from vortexnav.core.lateral import _lstsq

    rng = np.random.default_rng(12)
    for trial in range(300):
        m = int(rng.integers(1, 40))
        J, b = rng.normal(size=(m, 3)), rng.normal(size=m)
        if trial % 5 == 0:
            J[:, 2] = J[:, 0]  # rank-deficient
        rcond = np.finfo(np.float64).eps * max(m, 3)
        want = np.linalg.lstsq(J, b, rcond=None)[0]
        assert _lstsq(J, b, rcond).tobytes() == want.tobytes(), trial


def _noisy_image_reference(image, spec, rng):
    """Image noise with a new array at every step."""
    import cv2

    img = np.asarray(image, dtype=np.float32)
    if spec.brightness_gain != 1 or spec.brightness_offset != 0:
        img = spec.brightness_gain * img + spec.brightness_offset
    if spec.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=spec.blur_px, sigmaY=spec.blur_px)
    if spec.image_sigma > 0:
        cv2.setRNGSeed(int(rng.integers(2**31)))
        noise = np.empty(img.shape, np.float32)
        sigma = (float(spec.image_sigma),) * (img.shape[2] if img.ndim == 3 else 1)
        cv2.randn(noise, (0.0,) * len(sigma), sigma)
        img = img + noise
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_noisy_image_in_place_equals_a_new_array_per_step():
    from vortexnav.nav.noise import NoiseSpec, noisy_image

    rng = np.random.default_rng(13)
    specs = [
        NoiseSpec(image_sigma=3.0, blur_px=0.6, brightness_gain=0.84),
        NoiseSpec(image_sigma=8.0),
        NoiseSpec(blur_px=1.5),
        NoiseSpec(brightness_gain=1.3, brightness_offset=-20.0),
        NoiseSpec(brightness_gain=0.7),
    ]
    for k, spec in enumerate(specs):
        images = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(4)]
        images.append(images[0].astype(np.float32))  # a float image is not written to
        kept = images[-1].copy()
        got_rng, want_rng = np.random.default_rng(k), np.random.default_rng(k)
        for i, image in enumerate(images):
            got = noisy_image(image, spec, got_rng)
            want = _noisy_image_reference(image, spec, want_rng)
            assert got.dtype == np.uint8 and np.array_equal(got, want), (k, i)
        assert np.array_equal(images[-1], kept)


def _refine_reference(spec, a, b, cur_gray, key_gray):
    """The refinement's forward-backward check with every point tracked back."""
    import cv2

    w = int(spec.refine_px)
    p0 = np.ascontiguousarray(b, dtype=np.float32).reshape(-1, 1, 2)
    p1 = np.ascontiguousarray(a, dtype=np.float32).reshape(-1, 1, 2).copy()
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    p1, status, _ = cv2.calcOpticalFlowPyrLK(
        key_gray, cur_gray, p0, p1, winSize=(w, w), maxLevel=1, criteria=crit,
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )  # fmt: skip
    refined = p1.reshape(-1, 2).astype(np.float64)
    ok = status.ravel().astype(bool) & (np.hypot(*(refined - a).T) <= spec.refine_max_px)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(
        cur_gray, key_gray, p1, p0.copy(), winSize=(w, w), maxLevel=1, criteria=crit,
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )  # fmt: skip
    fb = np.hypot(*(back.reshape(-1, 2).astype(np.float64) - b).T)
    return refined, ok & st2.ravel().astype(bool) & (fb <= spec.fb_max_px)


def test_refinement_tracks_back_only_the_points_it_keeps():
    """The matcher's refinement tracks back only the points the forward step kept: the same
    refined points and the same kept set as tracking every point back, on seeded textured
    frames with points that fail either step (far guesses, image edges, occluded patches)."""
    import cv2

    from vortexnav.vision.match import Matcher, MatchSpec

    matcher = Matcher(MatchSpec())
    assert matcher.spec.refine_px and matcher.spec.fb_max_px
    rng = np.random.default_rng(14)
    for trial in range(12):
        key = cv2.GaussianBlur(rng.integers(0, 256, (240, 320), dtype=np.uint8), (0, 0), 2.0)
        shift = rng.uniform(-3, 3, 2)
        m = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
        cur = cv2.warpAffine(key, m, (320, 240), borderMode=cv2.BORDER_REFLECT)
        cur[100:140, 150:200] = rng.integers(0, 256, (40, 50), dtype=np.uint8)  # occluded
        b = rng.uniform(-5, [325, 245], (150, 2))
        a = b + shift + rng.normal(0, 1.0, b.shape)
        a[::7] += rng.uniform(-12, 12, (len(a[::7]), 2))  # far first guesses
        got = matcher._refine(a, b, cur, key)
        want = _refine_reference(matcher.spec, a, b, cur, key)
        assert got[0].tobytes() == want[0].tobytes(), trial
        assert np.array_equal(got[1], want[1]), trial
        assert 0 < want[1].sum() < len(a), trial  # both outcomes
