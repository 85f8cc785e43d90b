"""The opt-in robust switching rule and the odometry drift model of teach.

The rule is driven with synthetic approaches through a key pose: points of a scene at depth
DEPTH_M seen from ``to_go`` metres before the key pose appear at c + (u^ - c) Z / (Z + to_go)
(a pinhole camera moving along its axis), plus a lateral shift, keypoint noise, gross outliers
and features entering the matched set.
"""

import json
import math

import numpy as np
import pytest

from vortexnav.core.matching import image_expansion, matched_distances, median_change
from vortexnav.nav.noise import DriftingOdometry, OdometryDrift
from vortexnav.nav.switching import SWITCH_RULES, RawRule, RobustRule, SwitchStep
from vortexnav.nav.types import Matches

TAU_PX = 10.0
DEPTH_M = 6.0
STEP_M = 2.0 / 30.0  # the paper's v_hat over one 30 Hz period
CENTRE = np.array([160.0, 120.0])
F_PX = 200.0


def _key_points(rng, n: int = 30) -> np.ndarray:
    return CENTRE + rng.uniform(-140, 140, (n, 2)) * np.array([1.0, 0.7])


def _matches(key_uv, uv, ids) -> Matches:
    XY = (uv - CENTRE) / F_PX
    kXY = (key_uv - CENTRE) / F_PX
    return Matches(ids=ids, uv_px=uv, key_uv_px=key_uv, XY=XY, key_XY=kXY)


def _approach(seed: int, to_go: np.ndarray, *, shift_px=None, spikes=True, fake_rise_at=None):
    """One Matches per step of a drive with ``to_go`` [m] still to go to the key pose."""
    rng = np.random.default_rng(seed)
    key_uv = _key_points(rng)
    n = len(key_uv)
    out = []
    for k, g in enumerate(to_go):
        uv = CENTRE + (key_uv - CENTRE) * DEPTH_M / (DEPTH_M + g)
        if shift_px is not None:
            uv = uv + shift_px(k, g)
        uv = uv + rng.normal(0, 0.3, uv.shape)
        seen = rng.random(n) < 0.7  # the matched set changes every step
        if spikes and k % 4 == 1:
            wrong = np.flatnonzero(seen)[:3]
            uv[wrong] += rng.choice([-1, 1], (len(wrong), 2)) * 40.0 / math.sqrt(2)  # 40 px
        ids = np.flatnonzero(seen)
        kuv, cuv = key_uv[ids], uv[ids]
        if fake_rise_at is not None and k == fake_rise_at:
            # a feature enters the matched set, far from its key point: the mean e rises 0.2 px
            # above the last step's while every feature still approaches its key point
            total = np.hypot(*(cuv - kuv).T).sum()
            far = (out[-1].error().e_px + 0.2) * (len(ids) + 1) - total
            ids = np.append(ids, n + k)
            kuv = np.vstack([kuv, CENTRE])
            cuv = np.vstack([cuv, CENTRE + np.array([far, 0.0])])
        out.append(_matches(kuv, cuv, ids))
    return out


def _first_fire(rule, seq, to_go, has_next: bool) -> float | None:
    for m, g in zip(seq, to_go, strict=True):
        if rule.update(SwitchStep(m, m.error(), has_next, lambda: None)).reached:
            return float(g)
    return None


def test_registered_with_a_summary():
    assert SWITCH_RULES["robust"] is RobustRule
    assert RobustRule.summary and next(iter(SWITCH_RULES)) == "raw"


def test_median_change_ignores_outliers_and_entering_features():
    key_ids, key_uv = np.arange(5), np.zeros((5, 2))
    prev = matched_distances(np.arange(4), np.array([[10.0, 0]] * 4), key_ids, key_uv)
    now_uv = np.array([[9.0, 0], [9.0, 0], [9.0, 0], [49.0, 0], [80.0, 0]])  # 3 ok, 1 spike, new
    now = matched_distances(np.arange(5), now_uv, key_ids, key_uv)
    assert median_change(prev, now) == pytest.approx(-1.0)
    assert np.mean(now[1]) > np.mean(prev[1])  # the mean e rises by 21 px
    assert median_change(None, now) is None


def test_image_expansion_sign_follows_the_key_pose():
    rng = np.random.default_rng(0)
    key_uv = _key_points(rng)
    for g, sign in ((1.0, 1), (-1.0, -1)):
        uv = CENTRE + (key_uv - CENTRE) * DEPTH_M / (DEPTH_M + g)
        assert np.sign(image_expansion(uv, key_uv)) == sign
    moved = key_uv + np.array([35.0, -4.0])  # a heading change: a shift, no expansion
    assert abs(image_expansion(moved, key_uv)) < 1e-9
    assert image_expansion(key_uv[:1], key_uv[:1]) is None


@pytest.mark.parametrize("seed", range(5))
def test_robust_rule_ignores_spikes_and_a_fake_rise_and_switches_at_the_pose(seed):
    """Spikes of 40 px on 3 features every 4th step and a 0.2 px rise of the mean e on the
    falling trend (a feature entering the matched set):
    the paper's rule fires on them, far from the key pose; the robust rule within a few steps
    of it (where e is smallest)."""
    to_go = np.arange(2.0, -1.0, -STEP_M)
    fake = int(np.argmin(np.abs(to_go - 0.5)))
    seq = _approach(seed, to_go, fake_rise_at=fake)
    e = np.array([m.error().e_px for m in seq])
    assert e[fake - 1] < TAU_PX and e[fake] == pytest.approx(e[fake - 1] + 0.2)
    assert to_go[int(np.argmin(e))] == pytest.approx(0, abs=0.35)
    raw = _first_fire(RawRule(TAU_PX), seq, to_go, True)
    assert raw is not None and raw > 0.3  # the paper's rule is fooled ...
    fired = _first_fire(RobustRule(TAU_PX), seq, to_go, True)
    assert fired is not None and -3 * STEP_M <= fired <= 2 * STEP_M  # ... the robust one not


@pytest.mark.parametrize("seed", range(5))
def test_robust_rise_switches_after_the_minimum_of_e(seed):
    """The key pose stays 0.15 m ahead (the image still expands: the pose test does not fire)
    while a heading change sweeps the view across the key image: e has its minimum where the
    sweep passes zero, and the rule switches on the rise within a few steps of it, not before."""
    n, k0 = 40, 26  # k0 not a spike step
    to_go = np.full(n, 0.15)

    def shift(k, g):
        return np.array([2.5 * (k - k0), 0.0])

    seq = _approach(seed, to_go, shift_px=shift)
    e = np.array([m.error().e_px for m in seq])
    assert e[k0] < TAU_PX and abs(int(np.argmin(e)) - k0) <= 1
    rule = RobustRule(TAU_PX)
    fired = None
    for k, m in enumerate(seq):
        if rule.update(SwitchStep(m, m.error(), True, lambda: None)).reached:
            fired = k
            break
    assert fired is not None and k0 < fired <= k0 + 3


@pytest.mark.parametrize("seed", range(5))
def test_last_key_not_reached_a_metre_early(seed):
    """The last key image: e falls below tau well before the pose and wobbles there (spikes and
    a fake rise 1 m before): the rule waits for the pose; the paper's fires a metre early."""
    to_go = np.arange(2.5, -0.6, -STEP_M)
    fake = int(np.argmin(np.abs(to_go - 1.0)))

    def shift(k, g):
        return np.array([2.0 + 0.5 * g, 0.0])  # a robot beside the path: e has no clean zero

    seq = _approach(seed, to_go, shift_px=shift, fake_rise_at=fake)
    raw = _first_fire(RawRule(TAU_PX), seq, to_go, False)
    assert raw is not None and raw > 0.5
    fired = _first_fire(RobustRule(TAU_PX), seq, to_go, False)
    assert fired is not None and abs(fired) <= 3 * STEP_M


def test_steps_without_matches_hold_the_error():
    rng = np.random.default_rng(1)
    key_uv = _key_points(rng)
    m = _matches(key_uv, key_uv + 5.0, np.arange(len(key_uv)))
    empty = _matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64))
    rule = RobustRule(TAU_PX)
    for step in (m, empty, empty, m):
        rule.update(SwitchStep(step, step.error(), True, lambda: None))
    assert rule.e_r == pytest.approx(5.0 * math.sqrt(2))
    rule.reset()
    assert rule.e_r is None and rule.e_min == math.inf


# --- odometry drift --------------------------------------------------------------------------


def _drive(spec: OdometryDrift, seed: int, n: int = 900, v: float = 2.0, omega: float = 0.2):
    """(true path length, recorded path length, final true pose, final recorded pose) of a
    unicycle arc at v [m/s], omega [rad/s] over n 30 Hz steps."""
    odo = DriftingOdometry(spec, np.random.default_rng(seed))
    dt = 1 / 30
    x = y = th = 0.0
    rec = [odo.update(x, y, th)]
    for _ in range(n):
        x += v * dt * math.cos(th + 0.5 * omega * dt)
        y += v * dt * math.sin(th + 0.5 * omega * dt)
        th += omega * dt
        rec.append(odo.update(x, y, th))
    r = np.array(rec)
    return n * v * dt, float(np.hypot(*np.diff(r[:, :2], axis=0).T).sum()), (x, y, th), rec[-1]


def test_no_drift_records_the_true_pose():
    _, _, true, rec = _drive(OdometryDrift(), 0)
    assert np.allclose(rec[:2], true[:2], atol=1e-9)
    assert math.remainder(rec[2] - true[2], math.tau) == pytest.approx(0, abs=1e-12)
    assert not OdometryDrift().active


def test_scale_error_over_seeded_drives_is_the_set_percentage():
    """Systematic 1.5 % plus a 1 %/sqrt(m) random walk: over 200 seeded 60 m drives the mean
    recorded length is 1.5 % too long (within 3 standard errors of the walk's spread) and the
    spread is the walk's, 1 % x sqrt(60 m) / 60 m."""
    spec = OdometryDrift(scale_pct=1.5, noise_pct=1.0)
    errs = []
    for seed in range(200):
        true_len, rec_len, _, _ = _drive(spec, seed, omega=0.0)
        errs.append(rec_len / true_len - 1)
    errs = np.array(errs)
    sd = 0.01 * math.sqrt(60.0) / 60.0
    assert errs.mean() == pytest.approx(0.015, abs=3 * sd / math.sqrt(len(errs)))
    assert errs.std() == pytest.approx(sd, rel=0.2)


def test_yaw_drift_rate_and_random_walk():
    """A systematic 0.5 deg/m turns the recorded heading 30 deg over 60 m; a 1 deg/sqrt(m)
    random walk spreads it by sqrt(60) deg over seeded drives."""
    _, _, true, rec = _drive(OdometryDrift(yaw_deg_per_m=0.5), 0)
    assert math.degrees(math.remainder(rec[2] - true[2], math.tau)) == pytest.approx(30.0, abs=1e-6)
    spec = OdometryDrift(yaw_noise_deg_per_sqrt_m=1.0)
    d = [
        math.degrees(math.remainder(r[2] - t[2], math.tau))
        for t, r in (_drive(spec, s)[2:] for s in range(200))
    ]
    assert np.mean(d) == pytest.approx(0.0, abs=3 * math.sqrt(60) / math.sqrt(200))
    assert np.std(d) == pytest.approx(math.sqrt(60), rel=0.2)


def test_drift_spec_from_items_and_errors():
    from vortexnav.errors import ParameterError

    s = OdometryDrift.from_items(["scale_pct=1.5", "yaw_deg_per_m=-0.2"])
    assert s == OdometryDrift(scale_pct=1.5, yaw_deg_per_m=-0.2) and s.active
    for bad in (["scale=1"], ["noise_pct=-1"], ["scale_pct=1", "scale_pct=2"], ["noise_pct=x"]):
        with pytest.raises(ParameterError):
            OdometryDrift.from_items(bad)


def test_teach_records_drifting_odometry(tmp_path):
    """teach with a 1 % scale drift: /robot/pose (and the frames build-db reads) is the dead
    reckoning, 1 % longer over the loop, of a drive of as many steps as without drift; the
    true pose is on /ground_truth/pose (and only then); the spec is in the metadata."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.teach import teach
    from vortexnav.resources import shipped

    runs = {}
    for name, drift in (("clean", None), ("drift", OdometryDrift(scale_pct=1.0))):
        frames: list = []
        out = tmp_path / f"{name}.mcap"
        teach(
            shipped("datasets/worlds/paper.toml"), out, vision="analytic", log_level="light",
            frames=frames, odom_drift=drift, progress=False,
        )  # fmt: skip
        poses = np.array([f.pose for f in frames])
        rec = Recording.open(out)
        logged = [
            (m.pose.position.x, m.pose.position.y) for _, _, m in rec.messages(["/robot/pose"])
        ]
        assert np.allclose(np.array(logged), poses[:, :2])
        truth = (
            [
                (m.pose.position.x, m.pose.position.y)
                for _, _, m in rec.messages(["/ground_truth/pose"])
            ]
            if "/ground_truth/pose" in rec.topics
            else []
        )
        runs[name] = (poses, rec.metadata["vortexnav"], np.array(truth).reshape(-1, 2))
    clean, drift = runs["clean"][0], runs["drift"][0]
    assert len(clean) == len(drift) and "odom_drift" not in runs["clean"][1]
    # the true pose beside the dead reckoning, only when it drifts: the clean drive's poses
    assert len(runs["clean"][2]) == 0 and np.allclose(runs["drift"][2], clean[:, :2])
    assert json.loads(runs["drift"][1]["odom_drift"])["scale_pct"] == 1.0
    length = np.hypot(*np.diff(clean[:, :2], axis=0).T).sum()
    drift_length = np.hypot(*np.diff(drift[:, :2], axis=0).T).sum()
    assert drift_length / length - 1 == pytest.approx(0.01, abs=1e-6)


def test_evaluate_measures_a_drifted_teach_against_its_true_key_poses(tmp_path):
    """``vortexnav evaluate --truth TEACH``: Delta of a replay against the key images' true
    poses (the teach's /ground_truth/pose), as ``run_metrics(truth=)`` gives it, and not the
    drifted ones of the database; without ``--truth`` the database's key poses."""
    from click.testing import CliRunner

    from vortexnav.cli.main import cli
    from vortexnav.evaluate import run_metrics
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.pipeline.teach import teach
    from vortexnav.resources import shipped

    teach_mcap = tmp_path / "teach.mcap"
    teach(
        shipped("datasets/worlds/paper.toml"), teach_mcap, vision="analytic",
        odom_drift=OdometryDrift(scale_pct=3.0, yaw_deg_per_m=1.0), progress=False,
    )  # fmt: skip
    db = build_database(teach_mcap, tmp_path / "db")
    run = tmp_path / "A.mcap"
    opts = ReplayOptions(vision="analytic", max_time_s=3.0)
    replay(db, shipped("datasets/scenarios/A.toml"), run, options=opts, progress=False)
    delta = {}
    for name, extra in (("db", []), ("truth", ["--truth", str(teach_mcap)])):
        out = tmp_path / f"report-{name}"
        args = ["evaluate", str(run), "--db", str(db.path), "--out", str(out), *extra]
        r = CliRunner().invoke(cli, args)
        assert r.exit_code == 0, r.output
        delta[name] = json.loads((out / "metrics.json").read_text())["runs"]["A"]["delta_cm"]
    assert delta["truth"] == pytest.approx(run_metrics(run, db, truth=teach_mcap).delta_cm)
    assert delta["db"] == pytest.approx(run_metrics(run, db).delta_cm)
    assert abs(delta["truth"] - delta["db"]) > 10.0


def test_image_expansion_is_its_formula_bit_for_bit():
    """Seeded random sets of 0..200 pairs, some points closer than the threshold: the value of
    the docstring's formula written out over every pair (i < j), to the last bit."""
    rng = np.random.default_rng(11)
    for n in [0, 1, 2, 3, *rng.integers(4, 200, size=12).tolist()]:
        uv = rng.uniform(0, 320, (n, 2))
        key_uv = uv * rng.uniform(0.8, 1.3) + rng.normal(0, 2, (n, 2))
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        ratios = [
            np.log(np.hypot(*(key_uv[i] - key_uv[j])) / np.hypot(*(uv[i] - uv[j])))
            for i, j in pairs
            if min(np.hypot(*(uv[i] - uv[j])), np.hypot(*(key_uv[i] - key_uv[j]))) >= 20.0
        ]
        want = float(np.median(ratios)) if len(ratios) >= 2 else None
        assert image_expansion(uv, key_uv) == want
