"""Image sweeps: each feature draw taught and built with an image front-end (ORB), the posters
drawn with the spheres, and the spec's noise applied to every replay."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vortexnav.errors import ConfigError
from vortexnav.sweep.plan import plan
from vortexnav.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parent.parent
TEXTURED = ROOT / "datasets" / "worlds" / "textured.toml"
SCENARIO = ROOT / "datasets" / "scenarios" / "textured" / "A.toml"

# a small textured loop (30 m): a teach and an ORB database in a few seconds
SMALL_WORLD = """seed = 5
[posters]
size_m = [3.0, 2.0]
spacing_m = 3.5
twist_deg = 30.0
outside = { count = 12, distance_m = [4.0, 9.0] }
[path]
control_points = [[0.0, 0.0], [5.0, 0.0], [9.0, 2.0], [9.0, 6.0], [5.0, 8.0], [0.0, 8.0],
                  [-4.0, 6.0], [-4.0, 2.0]]
[features]
radius = 0.3
height_m = [0.4, 1.3]
outside = { count = 60, distance_m = [4.0, 12.0] }
inside = { count = 10, distance_m = [2.0, 3.5] }
"""
SMALL_SCENARIO = """name = "one"
world = "world.toml"
[[obstacles]]
name = "box"
center = [40.0, 40.0]
size = [0.5, 0.5, 1.0]
yaw_deg = 0.0
"""
NOISE = "[noise]\nimage_sigma = 2.0\nblur_px = 0.5\nbrightness_gain = 0.9\nscan_sigma_m = 0.02\n"


def _spec(tmp_path: Path, extra: str, world: Path = TEXTURED, scenario: Path = SCENARIO) -> Path:
    f = tmp_path / "images.toml"
    f.write_text(
        f'name = "images"\nworld = "{world}"\nscenarios = ["{scenario}"]\n'
        f"feature_seeds = [1, 2]\nmax_time_s = 2.0\n{extra}"
    )
    return f


def test_features_and_noise_are_checked_at_the_boundary(tmp_path) -> None:
    for extra, needle in [
        ('features = "surf"', "features"),
        ('features = "orb"\nvision = "analytic"', 'vision = "rendered"'),
        ("[noise]\nimage_sigam = 1.0", "image_sigam"),
        ("[noise]\nblur_px = -1.0", "blur_px"),
        ('[noise]\nimage_sigma = "a"', r"noise\.image_sigma"),
        ("noise = 3", "noise"),
    ]:
        with pytest.raises(ConfigError, match=needle):
            load_sweep(_spec(tmp_path, extra))


def test_features_and_noise_enter_the_plan_and_the_identity(tmp_path) -> None:
    base_teach, base = plan(load_sweep(_spec(tmp_path, "")), tmp_path / "out")
    teach, runs = plan(load_sweep(_spec(tmp_path, f'features = "orb"\n{NOISE}')), tmp_path / "o")
    assert [t.features for t in teach] == ["orb", "orb"]
    assert [t.features for t in base_teach] == ["ideal", "ideal"]
    assert all(r.noise == runs[0].noise for r in runs)
    assert dict(runs[0].noise) == {
        "image_sigma": 2.0,
        "blur_px": 0.5,
        "brightness_gain": 0.9,
        "scan_sigma_m": 0.02,
    }
    assert base[0].noise == () and "noise" in runs[0].run_id
    assert {r.identity_sha256 for r in runs}.isdisjoint({r.identity_sha256 for r in base})
    # no noise and ideal features: the identity of the sweeps before the two keys
    plain = load_sweep(_spec(tmp_path, 'features = "ideal"\n[noise]\nbrightness_gain = 1.0'))
    _, same = plan(plain, tmp_path / "p")
    assert [r.identity_sha256 for r in same] == [r.identity_sha256 for r in base]


@pytest.mark.slow
def test_an_image_sweep_teaches_orb_per_draw_with_new_posters_and_noisy_replays(tmp_path):
    """2 draws x 1 scenario, rendered, ORB databases, the spec's noise (~1 min on 2 cores)."""
    from vortexnav.database.store import load_database
    from vortexnav.io.reader import Recording
    from vortexnav.sweep.run import run_sweep
    from vortexnav.world import load_world

    (tmp_path / "world.toml").write_text(SMALL_WORLD)
    (tmp_path / "one.toml").write_text(SMALL_SCENARIO)
    spec = _spec(
        tmp_path,
        f'features = "orb"\nrenderer = "numpy"\n{NOISE}',
        tmp_path / "world.toml",
        tmp_path / "one.toml",
    )  # the small world's own renderer is the tiny one: drawn in numpy all the same
    out = tmp_path / "out"
    result = run_sweep(spec, out, workers=2, progress=False)
    assert len(result.rows) == 2 and all(r["status"] == "ok" for r in result.rows), result.rows
    teach = [out / "teach" / f"features-{k:03d}-numpy" for k in (1, 2)]
    worlds = [load_world(t / "world.toml") for t in teach]
    a, b = ([p.center for p in w.posters] for w in worlds)
    assert a != b  # posters placed again per draw
    assert {p.texture_seed for p in worlds[0].posters}.isdisjoint(
        {p.texture_seed for p in worlds[1].posters}
    )  # and textured again
    for t in teach:
        db = load_database(t / "db")
        assert db.frontend == "orb" and db.tracks is not None, t
        assert Recording.open(t / "teach.mcap").metadata["vortexnav"]["renderer"] == "numpy"
    for row in result.rows:
        rec = Recording.open(out / "runs" / row["run_id"] / "replay.mcap")
        meta = rec.metadata["vortexnav"]
        assert json.loads(meta["noise"])["image_sigma"] == 2.0
        assert meta["frontend"] == "orb" and meta["renderer"] == "numpy"
    again = run_sweep(spec, out, workers=1, progress=False)
    assert all(r["cached"] for r in again.rows) and again.timing["teaches"] == 2


def test_teach_rate_enters_the_teach_tasks_and_the_identity(tmp_path) -> None:
    """``teach_rate_hz`` (image databases only, 1-30 Hz) sets each draw's teach period, its
    teach folder and the runs' identity; without it nothing changes."""
    from vortexnav.pipeline.teach import DEFAULT_DT

    base_teach, base = plan(load_sweep(_spec(tmp_path, 'features = "orb"')), tmp_path / "a")
    teach, runs = plan(
        load_sweep(_spec(tmp_path, 'features = "orb"\nteach_rate_hz = 10')), tmp_path / "b"
    )
    assert [t.teach_dt_s for t in base_teach] == [None, None]
    assert [t.teach_dt_s for t in teach] == [0.1, 0.1] and DEFAULT_DT != 0.1
    assert [Path(t.teach_file).parent.name for t in teach] == [
        "features-001-10hz",
        "features-002-10hz",
    ]
    assert {r.identity_sha256 for r in runs}.isdisjoint({r.identity_sha256 for r in base})
    for extra, needle in [
        ("teach_rate_hz = 10", "set features"),
        ('features = "orb"\nteach_rate_hz = 0.5', r"\[1, 30\]"),
        ('features = "orb"\nteach_rate_hz = 60', r"\[1, 30\]"),
        ('features = "orb"\nteach_rate_hz = "10"', "teach_rate_hz"),
    ]:
        with pytest.raises(ConfigError, match=needle):
            load_sweep(_spec(tmp_path, extra))


def test_a_renderer_pins_the_teaches_and_replays_and_enters_the_identity(tmp_path) -> None:
    """``renderer`` draws every teach and replay of the sweep in place of the world's own:
    in the teach and run tasks, a teach folder of its own and the runs' identity; without it
    nothing changes; a renderer the project does not have is refused."""
    base_teach, base = plan(load_sweep(_spec(tmp_path, 'features = "orb"')), tmp_path / "a")
    teach, runs = plan(
        load_sweep(_spec(tmp_path, 'features = "orb"\nrenderer = "tiny"')), tmp_path / "b"
    )
    assert [t.renderer for t in base_teach] == [None, None] and base[0].renderer is None
    assert [t.renderer for t in teach] == ["tiny", "tiny"] and {r.renderer for r in runs} == {
        "tiny"
    }
    assert [Path(t.teach_file).parent.name for t in teach] == [
        "features-001-tiny",
        "features-002-tiny",
    ]
    assert {r.identity_sha256 for r in runs}.isdisjoint({r.identity_sha256 for r in base})
    with pytest.raises(ConfigError, match="renderer: expected one of tiny, numpy"):
        load_sweep(_spec(tmp_path, 'renderer = "opengl"'))
    from vortexnav.sweep.spec import with_renderer  # vortexnav sweep --renderer

    pinned = load_sweep(_spec(tmp_path, 'features = "orb"\nrenderer = "tiny"'))
    assert with_renderer(pinned, None) is pinned
    _, other = plan(with_renderer(pinned, "numpy"), tmp_path / "c")
    assert {r.renderer for r in other} == {"numpy"}
    with pytest.raises(ConfigError, match="renderer: expected one of"):
        with_renderer(pinned, "opengl")


TEACH_DRIFT = "[teach_odometry]\nscale_pct = 2.0\nyaw_deg_per_m = 0.5\n"


def test_teach_odometry_enters_the_teach_tasks_and_the_identity(tmp_path) -> None:
    """``[teach_odometry]`` (image databases only) drifts each draw's teach drive: a teach
    folder and database identity of its own, and every run measured against the teach
    recording's true key poses (``truth_file``); without it nothing changes. A paper's run is
    given the noise without the odometry's levels (it reads no odometry), a lateral one all."""
    odom = "[noise]\nscan_sigma_m = 0.02\nodom_scale_pct = 1.5\n"
    methods = (
        'methods = [{switch_rule = "raw", primary = "paper"},'
        ' {switch_rule = "robust", primary = "lateral"}]\n'
    )
    base_teach, base = plan(
        load_sweep(_spec(tmp_path, f'features = "orb"\n{methods}{odom}')), tmp_path / "a"
    )
    teach, runs = plan(
        load_sweep(_spec(tmp_path, f'features = "orb"\n{methods}{odom}{TEACH_DRIFT}')),
        tmp_path / "b",
    )
    assert [t.teach_odometry for t in base_teach] == [(), ()]
    assert [dict(t.teach_odometry) for t in teach] == [{"scale_pct": 2.0, "yaw_deg_per_m": 0.5}] * 2
    assert all(Path(t.teach_file).parent.name.startswith("features-001-odom-") for t in teach[:1])
    assert [r.truth_file for r in base] == [None] * 4
    assert [r.truth_file for r in runs] == [t.teach_file for t in teach for _ in range(2)]
    assert {r.identity_sha256 for r in runs}.isdisjoint({r.identity_sha256 for r in base})
    assert [dict(r.noise) for r in base[:2]] == [
        {"scan_sigma_m": 0.02},
        {"scan_sigma_m": 0.02, "odom_scale_pct": 1.5},
    ]
    _, plain = plan(load_sweep(_spec(tmp_path, f'features = "orb"\n{methods}')), tmp_path / "c")
    _, scan = plan(
        load_sweep(_spec(tmp_path, f'features = "orb"\n{methods}[noise]\nscan_sigma_m = 0.02\n')),
        tmp_path / "d",
    )
    assert base[0].identity_sha256 == scan[0].identity_sha256  # paper: as without odom_*
    assert base[1].identity_sha256 != scan[1].identity_sha256  # lateral: its own
    assert plain[0].identity_sha256 != scan[0].identity_sha256
    for extra, needle in [
        (TEACH_DRIFT, "set features"),
        ('features = "orb"\n[teach_odometry]\nscale = 1.0', "unknown level"),
        ('features = "orb"\n[teach_odometry]\nnoise_pct = -1.0', "noise_pct"),
        ('features = "orb"\n[teach_odometry]\nscale_pct = "1"', r"teach_odometry\.scale_pct"),
        ('features = "orb"\nteach_odometry = 2', "teach_odometry"),
    ]:
        with pytest.raises(ConfigError, match=needle):
            load_sweep(_spec(tmp_path, extra))


@pytest.mark.slow
def test_a_drifted_teach_is_measured_against_the_true_key_poses(tmp_path) -> None:
    """A sweep whose teach odometry drifts (3 %, 1 deg/m): the database's key poses are the
    dead reckoning, metres off at the loop's end; Delta is the distance to the true last key
    pose (from the teach's /ground_truth/pose), recomputed alike when the cached run is
    reused (~1 min on 2 cores)."""
    import numpy as np

    from vortexnav.database.store import load_database
    from vortexnav.evaluate.recordings import run_metrics, true_key_poses
    from vortexnav.io.reader import Recording
    from vortexnav.sweep.run import run_sweep

    (tmp_path / "world.toml").write_text(SMALL_WORLD)
    (tmp_path / "one.toml").write_text(SMALL_SCENARIO)
    drift = "[teach_odometry]\nscale_pct = 3.0\nyaw_deg_per_m = 1.0\n"
    spec = _spec(
        tmp_path, f'features = "orb"\n{drift}', tmp_path / "world.toml", tmp_path / "one.toml"
    )
    spec.write_text(spec.read_text().replace("feature_seeds = [1, 2]", "feature_seeds = [1]"))
    out = tmp_path / "out"
    result = run_sweep(spec, out, workers=1, progress=False)
    (row,) = result.rows
    assert row["status"] == "ok", row
    (teach_dir,) = (out / "teach").iterdir()
    db = load_database(teach_dir / "db")
    truth = true_key_poses(teach_dir / "teach.mcap", db)
    off = np.hypot(*(np.asarray(db.key_poses)[:, :2] - truth[:, :2]).T)
    assert off[0] < 0.05 and off[-1] > 0.5  # the recorded key poses drift away from the truth
    mcap = out / "runs" / row["run_id"] / "replay.mcap"
    with Recording(mcap) as rec:
        *_, (_, _, last) = rec.messages(["/robot/pose"])
    final = np.array([last.pose.position.x, last.pose.position.y])
    assert row["delta_cm"] == pytest.approx(100 * np.hypot(*(final - truth[-1, :2])), abs=1e-6)
    recorded = run_metrics(mcap, db).delta_cm
    assert abs(recorded - row["delta_cm"]) > 10  # against the drifted pose: another number
    again = run_sweep(spec, out, workers=1, progress=False)
    assert [r["cached"] for r in again.rows] == [True]
    assert again.rows[0]["delta_cm"] == row["delta_cm"]
