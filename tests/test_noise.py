"""Noise models (vortexnav.nav.noise): validation, each model's invariants over seeded samples, and
a short noisy replay (recorded in the metadata, seeded, the default untouched)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from vortexnav.errors import ParameterError
from vortexnav.nav.noise import (
    MIN_RANGE_M,
    NoiseSpec,
    noisy_features,
    noisy_image,
    noisy_scan,
)
from vortexnav.nav.types import Features, Intrinsics, ScanData

CAM = Intrinsics(320, 240, 200.0, 200.0, 159.5, 119.5)
MOUNT = 0.3  # scanner ahead of R [m] in the synthetic scans


def _scan(rng, n=181, range_max=3.0) -> ScanData:
    angles = np.linspace(-math.pi / 2, math.pi / 2, n)
    ranges = rng.uniform(0.2, range_max, n)
    ranges[rng.random(n) < 0.4] = np.inf
    hit = np.isfinite(ranges)
    a, r = angles[hit], ranges[hit]
    pts = np.column_stack((-r * np.sin(a), MOUNT + r * np.cos(a)))
    return ScanData(angles, ranges, pts)


def test_default_is_no_noise_and_validation():
    assert not NoiseSpec().active and not NoiseSpec().image_active
    assert NoiseSpec().to_dict(changed_only=True) == {}
    s = NoiseSpec.from_items(["image_sigma=4", "scan_drop = 0.1"])
    assert s.active and s.to_dict(changed_only=True) == {"image_sigma": 4.0, "scan_drop": 0.1}
    for bad in (
        ["image_sigma=-1"],
        ["scan_drop=1.5"],
        ["outlier_fraction=nan"],
        ["brightness_gain=0"],
        ["typo=1"],
        ["blur_px"],
        ["blur_px=abc"],
        ["odom_noise_pct=-1"],
        ["odom_yaw_noise_deg_per_sqrt_m=-0.1"],
        ["odom_scale_pct=-100"],
    ):
        with pytest.raises(ParameterError):
            NoiseSpec.from_items(bad)


def test_odometry_drift_of_the_applied_velocities():
    """The odom_* levels: the navigator's odometry is the applied step with OdometryDrift's
    model (scale, heading drift per metre, random walks from the run's generator); without
    them the velocities pass unchanged and nothing is drawn; the teach model is the same."""
    from vortexnav.nav.noise import NoisyPlatform, OdometryDrift

    spec = NoiseSpec(odom_scale_pct=2.0, odom_yaw_deg_per_m=0.5)
    assert spec.active and spec.odometry_active and not spec.image_active
    plat = NoisyPlatform(None, spec, np.random.default_rng(0), 10.0)
    v, w = plat.odometry_velocities(2.0, 0.3, 0.1)
    assert v == pytest.approx(2.0 * 1.02) and w == pytest.approx(0.3 + math.radians(0.5) * 2.0)
    rng = np.random.default_rng(1)
    state = rng.bit_generator.state
    assert NoisyPlatform(None, NoiseSpec(scan_drop=0.1), rng, 10.0).odometry_velocities(
        2.0, 0.3, 0.1
    ) == (2.0, 0.3)
    assert rng.bit_generator.state == state  # nothing drawn
    walk = NoiseSpec(odom_noise_pct=1.0, odom_yaw_noise_deg_per_sqrt_m=0.5)
    a = NoisyPlatform(None, walk, np.random.default_rng(7), 10.0).odometry_velocities(2, 0.3, 0.1)
    drift = OdometryDrift(noise_pct=1.0, yaw_noise_deg_per_sqrt_m=0.5)
    ds, dth = drift.step(0.2, 0.03, np.random.default_rng(7))
    assert a == pytest.approx((ds / 0.1, dth / 0.1)) and a != (2.0, 0.3)


@pytest.mark.parametrize("seed", range(5))
def test_scan_noise_keeps_points_on_their_rays(seed):
    rng = np.random.default_rng(seed)
    scan = _scan(rng)
    assert noisy_scan(scan, NoiseSpec(), rng, 3.0).points_robot.tolist() == (
        scan.points_robot.tolist()
    )
    out = noisy_scan(scan, NoiseSpec(scan_sigma_m=0.05, scan_drop=0.2), rng, 3.0)
    hit = np.isfinite(out.ranges)
    assert hit.sum() == len(out.points_robot) and hit.sum() <= np.isfinite(scan.ranges).sum()
    assert not np.any(hit & ~np.isfinite(scan.ranges))  # noise never invents a return
    a, r = out.angles[hit], out.ranges[hit]
    assert np.all((r >= MIN_RANGE_M) & (r <= 3.0))
    expected = np.column_stack((-r * np.sin(a), MOUNT + r * np.cos(a)))
    assert np.allclose(out.points_robot, expected, atol=1e-12)
    moved = r - scan.ranges[hit]
    assert 0.03 < np.std(moved) < 0.07


def test_scan_drop_rate():
    rng = np.random.default_rng(1)
    scan = _scan(rng, n=20000)
    n0 = np.isfinite(scan.ranges).sum()
    out = noisy_scan(scan, NoiseSpec(scan_drop=0.3), rng, 3.0)
    assert abs(np.isfinite(out.ranges).sum() / n0 - 0.7) < 0.02
    assert len(noisy_scan(scan, NoiseSpec(scan_drop=1.0), rng, 3.0).points_robot) == 0


@pytest.mark.parametrize("seed", range(5))
def test_feature_dropout_and_outliers(seed):
    rng = np.random.default_rng(seed)
    n = 4000
    uv = rng.uniform((0, 0), (319, 239), (n, 2))
    XY = np.column_stack(((uv[:, 0] - CAM.cx) / CAM.fx, (uv[:, 1] - CAM.cy) / CAM.fy))
    feats = Features(np.arange(n), uv, XY)
    out = noisy_features(feats, NoiseSpec(feature_dropout=0.25), rng, CAM)
    assert abs(len(out) / n - 0.75) < 0.03
    assert np.all(np.diff(out.ids) > 0)  # ids stay increasing (the identity matching's rule)
    assert np.array_equal(out.uv, uv[out.ids])  # the seen ones are untouched
    out = noisy_features(feats, NoiseSpec(outlier_fraction=0.2), rng, CAM)
    moved = np.any(out.uv != uv, axis=1)
    assert len(out) == n and abs(moved.mean() - 0.2) < 0.03
    assert np.all((out.uv >= 0) & (out.uv <= [319, 239]))
    assert np.allclose(out.XY[:, 0], (out.uv[:, 0] - CAM.cx) / CAM.fx)
    assert np.allclose(out.XY[:, 1], (out.uv[:, 1] - CAM.cy) / CAM.fy)


def test_image_models():
    rng = np.random.default_rng(3)
    img = np.full((240, 320, 3), 100, np.uint8)
    img[:, 160:] = 200
    same = noisy_image(img, NoiseSpec(), rng)
    assert np.array_equal(same, img)
    bright = noisy_image(img, NoiseSpec(brightness_gain=1.2, brightness_offset=10), rng)
    assert bright[0, 0, 0] == 130 and bright[0, 300, 0] == 250
    assert noisy_image(img, NoiseSpec(brightness_gain=2.0), rng).max() == 255  # clipped
    blurred = noisy_image(img, NoiseSpec(blur_px=2.0), rng)
    assert 100 < blurred[120, 160, 0] < 200 and blurred[120, 20, 0] == 100
    noisy = noisy_image(img, NoiseSpec(image_sigma=5.0), rng).astype(float)
    assert abs(np.std(noisy[:, :150] - 100) - 5.0) < 0.2
    for c in range(3):  # every channel gets the noise, and the next frame new noise
        assert abs(np.std(noisy[:, :150, c] - 100) - 5.0) < 0.2
    assert abs(np.corrcoef(noisy[:, :150, 0].ravel(), noisy[:, :150, 1].ravel())[0, 1]) < 0.05
    nxt = noisy_image(img, NoiseSpec(image_sigma=5.0), rng).astype(float)
    assert abs(np.corrcoef(noisy[:, :150, 0].ravel(), nxt[:, :150, 0].ravel())[0, 1]) < 0.05
    again = noisy_image(img, NoiseSpec(image_sigma=5.0), np.random.default_rng(3))
    first = noisy_image(img, NoiseSpec(image_sigma=5.0), np.random.default_rng(3))
    assert np.array_equal(again, first)


def test_noisy_replay_is_recorded_and_seeded(database, tmp_path):
    """A short analytic replay with every non-image noise: the metadata says which, the same
    seed gives the same /control, and a default run has no noise key."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.resources import shipped
    from vortexnav.world import load_scenario

    scn = load_scenario(shipped("datasets/scenarios/A.toml"))
    noise = NoiseSpec(scan_sigma_m=0.02, scan_drop=0.1, feature_dropout=0.2, outlier_fraction=0.1)
    frames = []
    for name, spec in (("a", noise), ("b", noise), ("clean", None)):
        opts = ReplayOptions(max_time_s=2.0, vision="analytic", image_rate_hz=0.0, noise=spec)
        replay(database.path, scn, tmp_path / f"{name}.mcap", options=opts, progress=False)
        with Recording(tmp_path / f"{name}.mcap") as rec:
            meta = rec.metadata["vortexnav"]
            frames.append((meta, rec.control_frame()))
    (ma, a), (_, b), (mc, clean) = frames
    assert json.loads(ma["noise"]) == noise.to_dict(changed_only=True)
    assert "noise" not in mc
    assert a.equals(b)
    assert (a.n_matched < clean.n_matched).any()  # dropout seen by the controller
    assert not np.allclose(a.omega, clean.omega)
    from vortexnav.evaluate.recordings import load_run

    names = [load_run(tmp_path / f"{n}.mcap", database).name for n in ("a", "clean")]
    assert names == [f"{mc['scenario_name']}-noise", mc["scenario_name"]]  # evaluate tells them


@pytest.mark.parametrize(
    ("item", "field"),
    [("typo=1", "typo"), ("scan_drop=2", "scan_drop"), ("blur_px", "key=value")],
)
def test_cli_noise_option_refused_in_one_line(item, field, tmp_path):
    from click.testing import CliRunner

    from vortexnav.cli.main import cli

    args = ["replay", "--db", "d", "--scenario", "s", "--out", str(tmp_path / "o.mcap")]
    r = CliRunner().invoke(cli, [*args, "--noise", item])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:") and field in lines[0]


def test_drive_gives_the_navigator_the_platforms_odometry():
    """The replay loop hands the navigator the applied v (law (13)'s integral) and, for the
    primary task, the platform's odometry of the step when it has one (a drifting one)."""
    from types import SimpleNamespace

    from vortexnav.nav.types import Applied
    from vortexnav.pipeline.replay import drive

    seen = []

    class Platform:
        def observe(self, t_ns):
            return SimpleNamespace(t_ns=t_ns, contact=None)

        def act(self, command, dt):
            return Applied(1.0, 0.5, 0.0, 0.0)

        def odometry_velocities(self, v, omega, dt):
            return 2.0 * v, omega + 0.1

    class Navigator:
        def step(self, obs):
            return SimpleNamespace(command=None, error=SimpleNamespace(n_matched=0), switched=False)

        def applied(self, v, dt, omega=None, odometry=None):
            seen.append((v, dt, omega, odometry))

    logger = SimpleNamespace(sensors=lambda obs: None, step=lambda *a: None)
    drive(Platform(), Navigator(), logger, [0, 1], 0.1)
    assert seen == [(1.0, 0.1, 0.5, (2.0, 0.6))] * 2


def test_a_paper_run_reads_no_odometry(database, tmp_path):
    """The paper's law (13) reads no odometry: a replay with the odom_* levels on draws nothing
    for them (its /control is that of the same noise without them, scan noise drawing from the
    same generator), and a sweep gives both the same identity; a lateral run's differs."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.resources import shipped
    from vortexnav.sweep.plan import run_identity
    from vortexnav.world import load_scenario

    scn = load_scenario(shipped("datasets/scenarios/A.toml"))
    base = NoiseSpec(scan_sigma_m=0.02, feature_dropout=0.2)
    odom = dataclasses.replace(base, odom_scale_pct=1.5, odom_noise_pct=1.0)
    frames = []
    for name, spec in (("base", base), ("odom", odom)):
        opts = ReplayOptions(max_time_s=2.0, vision="analytic", image_rate_hz=0.0, noise=spec)
        replay(database.path, scn, tmp_path / f"{name}.mcap", options=opts, progress=False)
        with Recording(tmp_path / f"{name}.mcap") as rec:
            frames.append(rec.control_frame())
    assert frames[0].equals(frames[1])
    common = dict(
        scenario_text="s", world_text="w", database="d", params={}, max_time_s=1.0, seed=0,
        feature_seed=None, avoidance=True, switch_rule="raw",
    )  # fmt: skip

    def ident(primary, spec):
        return run_identity(
            **common, primary=primary, noise=tuple(spec.to_dict(changed_only=True).items())
        )

    assert ident("paper", base) == ident("paper", odom)
    assert ident("lateral", base) != ident("lateral", odom)
