"""The avoidance registry with the tentacles: the registry and ReplayOptions' names, the
tentacle avoidance's output in law (13), prediction with the observer, the replay CLI's
--avoidance flag (round trip through the recording's metadata and /control), the sweep's
``avoidances`` key, and a closed-loop run of scenario A with the tentacles."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from vortexnav import Params
from vortexnav.core.visual import closed_form_law
from vortexnav.errors import ConfigError, ParameterError
from vortexnav.nav.avoidance import (
    AVOIDANCE,
    Avoidance,
    PredictingTentacleAvoidance,
    TentacleAvoidance,
    VortexAvoidance,
    make_avoidance,
)
from vortexnav.nav.types import Pose2D
from vortexnav.pipeline.replay import ReplayOptions

ROOT = Path(__file__).resolve().parent.parent
SCEN = ROOT / "datasets" / "scenarios"
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
DT = 1.0 / 30.0


def test_registry_names_and_options():
    assert list(AVOIDANCE) == [
        "vortex",
        "tentacles",
        "tentacles-predict",
        "tentacles-predict-static",
        "none",
    ]
    p = Params()
    for name in AVOIDANCE:
        a = make_avoidance(name, p)
        assert a.name == name and isinstance(a, Avoidance)
    assert type(make_avoidance("vortex", p)) is VortexAvoidance
    assert make_avoidance("tentacles-predict-static", p).observer.spec.static_lag == 10
    assert make_avoidance("tentacles-predict", p).observer.spec.static_lag == 0
    with pytest.raises(ParameterError, match="avoidance"):
        make_avoidance("potential", p)
    # "vortex" and "none" are the paper's flag (same identity), the others stay names
    assert ReplayOptions(avoidance="vortex").avoidance is True
    assert ReplayOptions(avoidance="none").avoidance is False
    assert ReplayOptions(avoidance="tentacles").avoidance == "tentacles"
    for value, name in ((True, "vortex"), (False, "none"), ("tentacles-predict",) * 2):
        assert ReplayOptions(avoidance=value).avoidance_name == name
    with pytest.raises(ParameterError, match="avoidance"):
        ReplayOptions(avoidance="potential")


def _box(x0, x1, z0, z1, step=0.05):
    """Scan-like points on the outline of a rectangle in the robot frame [m]."""
    xs, zs = np.arange(x0, x1 + 1e-9, step), np.arange(z0, z1 + 1e-9, step)
    return np.vstack(
        [np.column_stack((xs, np.full_like(xs, z0))), np.column_stack((np.full_like(zs, x0), zs))]
    )


def test_tentacles_turn_away_and_drive_the_safest_arc():
    """A box just right of the way ahead: H > 0, the safest tentacle turns left (alpha > 0),
    and with H = 1 law (13) turns at omega = kappa v_hat; a clear scan gives H = 0."""
    p = Params()
    av = TentacleAvoidance.from_params(p)
    out = av.update(_box(0.05, 0.6, 1.6, 2.0))
    info = av.info()
    assert out.H > 0.5 and out.alpha > 0 and info["tentacle_kappa"] > 0
    assert out.alpha == pytest.approx(info["tentacle_kappa"] * p.v_hat / p.lambda2)
    cmd = closed_form_law(0.0, 0.0, 0.0, out.alpha, 0.0, p, H=1.0)
    assert cmd.omega == pytest.approx(info["tentacle_kappa"] * p.v_hat)
    # the vortex field is still computed and logged
    assert out.mu.shape == av.spec.shape and out.alpha_field > 0
    clear = TentacleAvoidance.from_params(p)
    empty = clear.update(np.zeros((0, 2)))
    assert empty.H == 0.0 and empty.alpha == 0.0 and clear.topics() == {}
    assert clear.info()["tentacle_distance"] == 1e3


def _crossing(avoidance, steps=30):
    """Feed a 0.4 m box crossing from the right at 1 m/s, 3 m ahead of a robot at rest at the
    origin heading +x (robot frame: x' right, z' forward); returns the last output."""
    out = None
    for k in range(steps):
        t = k * DT
        pts = _box(1.6 - t, 2.0 - t, 3.0, 3.2)
        avoidance.observe(SimpleNamespace(pose=Pose2D(0.0, 0.0, 0.0), t_ns=round(t * 1e9)))
        out = avoidance.update(pts)
    return out


def test_prediction_sees_a_crossing_obstacle_coming():
    """The box is still 1 m right of the path after 1/2 s: the plain tentacles see the straight
    way as clear (H = 0); with the observer's tracks (velocity about -1 m/s along x', i.e.
    -y in the world frame) the straight tentacle meets it (H > 0)."""
    p = Params()
    plain = _crossing(TentacleAvoidance.from_params(p), 15)
    pred_av = PredictingTentacleAvoidance.from_params(p)
    pred = _crossing(pred_av, 15)
    assert plain.H == 0.0
    assert pred.H > 0.0
    tracks = pred_av.topics()["/tracks"]
    assert len(tracks["ids"]) == 1 and pred_av.info()["n_tracks"] == 1
    # world velocity: x' right of a robot heading +x is -y; moving left in x' is +y
    assert tracks["vy"][0] == pytest.approx(1.0, abs=0.2) and abs(tracks["vx"][0]) < 0.2


def _control(path):
    from vortexnav.io.reader import Recording

    rec = Recording.open(path)
    return rec.metadata["vortexnav"], [m for _, _, m in rec.messages(["/control"])], rec


def test_cli_flag_round_trip(database, tmp_path):
    from vortexnav.cli.main import cli

    base = ["replay", "--db", str(database.path), "--scenario", str(SCEN / "A.toml")]
    base += ["--vision", "analytic", "--log", "light", "--max-time", "1"]
    runner = CliRunner()
    bad = runner.invoke(cli, [*base, "--out", str(tmp_path / "x.mcap"), "--no-avoidance",
                              "--avoidance", "tentacles"])  # fmt: skip
    assert bad.exit_code != 0 and "contradicts" in bad.output
    for flags, meta_value in (
        (["--avoidance", "tentacles-predict"], "tentacles-predict"),
        (["--avoidance", "none"], "false"),
        (["--no-avoidance"], "false"),
        ([], "true"),
    ):
        out = tmp_path / f"{meta_value}-{len(flags)}.mcap"
        r = runner.invoke(cli, [*base, *flags, "--out", str(out)])
        assert r.exit_code == 0, r.output
        meta, rows, rec = _control(out)
        assert meta["avoidance"] == meta_value
        assert ("tentacle_kappa" in rows[0]) == meta_value.startswith("tentacles")
        assert (rec.message_count("/tracks") > 0) == (meta_value == "tentacles-predict")


@pytest.mark.slow
def test_closed_loop_A_with_tentacles(database, tmp_path):
    """Scenario A (paper world, analytic vision) with the tentacles completes without a
    collision."""
    from vortexnav.pipeline.replay import replay
    from vortexnav.world import load_scenario

    opts = ReplayOptions(avoidance="tentacles", vision="analytic", log="light")
    r = replay(database, load_scenario(SCEN / "A.toml"), tmp_path / "A.mcap", options=opts)
    assert r.stop_reason == "completed" and r.collisions == 0
    assert r.min_clearance_m > 0.1
    meta, rows, _ = _control(tmp_path / "A.mcap")
    assert meta["avoidance"] == "tentacles"
    assert max(row["H"] for row in rows) > 0.99  # it did avoid


def _sweep(tmp_path, db, body):
    from vortexnav.sweep.spec import load_sweep

    f = tmp_path / "s.toml"
    f.write_text(
        f'world = "{WORLD}"\ndb = "{db}"\nscenarios = ["{SCEN / "A.toml"}"]\nmax_time_s = 1.0\n'
        + body
    )
    return load_sweep(f)


def test_sweep_avoidances_key(database, tmp_path):
    from vortexnav.sweep.plan import plan
    from vortexnav.sweep.worker import run_task

    out = tmp_path / "out"
    spec = _sweep(tmp_path, database.path, 'avoidances = ["vortex", "tentacles", "none"]\n')
    runs = plan(spec, out)[1]
    assert [r.avoidance for r in runs] == [True, "tentacles", False]
    ids = [r.run_id for r in runs]
    assert "_avoid_" in ids[0] and "_tentacles_" in ids[1] and "_noavoid_" in ids[2]
    # the paper's runs keep their ids (and cache) whichever key names them
    flags = plan(_sweep(tmp_path, database.path, "avoidance = [true, false]\n"), out)[1]
    assert [r.run_id for r in flags] == [ids[0], ids[2]]
    assert len({r.identity_sha256 for r in runs}) == 3
    with pytest.raises(ConfigError, match="avoidances"):
        _sweep(tmp_path, database.path, 'avoidance = [true]\navoidances = ["vortex"]\n')
    with pytest.raises(ConfigError, match="avoidances"):
        _sweep(tmp_path, database.path, 'avoidances = ["potential"]\n')
    row = run_task(runs[1], str(WORLD))
    assert row["status"] == "ok" and row["avoidance"] == "tentacles", row.get("error")


def test_study_smoothness_and_methods():
    """The study's smoothness figures on a synthetic /control: one omega step of 0.5 rad/s;
    a constant v omega has no jerk, a ramp of v omega of 1 m/s^2 per second has 1 m/s^3."""
    import pandas as pd

    from experiments.avoidance.study import method_of, smoothness

    t = np.arange(31) * DT
    step = pd.DataFrame({"t": t, "v": 2.0, "omega": np.where(t > 0.5, 0.5, 0.0)})
    assert smoothness(step)["max_omega_step"] == pytest.approx(0.5)
    flat = pd.DataFrame({"t": t, "v": 2.0, "omega": 0.3})
    assert smoothness(flat)["jerk_rms"] == 0.0
    ramp = pd.DataFrame({"t": t, "v": 1.0, "omega": t})
    assert smoothness(ramp)["jerk_rms"] == pytest.approx(1.0)
    assert method_of(True, False) == "vortex" and method_of("False", "False") == "none"
    assert method_of("tentacles", True) == "tentacles+safety-stop"


def test_sweep_results_avoidance_column_has_one_type():
    """With a named method in the sweep, the results' avoidance column holds names throughout
    (parquet needs one type); a sweep of the flag alone keeps its booleans."""
    from vortexnav.sweep.run import SweepResult

    rows = (
        {"run_id": "a", "avoidance": True},
        {"run_id": "b", "avoidance": "tentacles"},
        {"run_id": "c", "avoidance": False},
    )
    assert SweepResult(Path("."), rows).to_pandas()["avoidance"].tolist() == [
        "vortex",
        "tentacles",
        "none",
    ]
    flags = SweepResult(Path("."), (rows[0], rows[2])).to_pandas()
    assert flags["avoidance"].tolist() == [True, False]
