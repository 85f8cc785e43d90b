"""Sweeps: spec validation, resume, and the same metrics on both engines."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from vortexnav.errors import ConfigError
from vortexnav.sweep.plan import plan, world_text_with_seed
from vortexnav.sweep.run import run_sweep
from vortexnav.sweep.spec import load_sweep

SCENARIOS = Path(__file__).resolve().parent.parent / "datasets" / "scenarios"
WORLD = Path(__file__).resolve().parent.parent / "datasets" / "worlds" / "paper.toml"


def _spec(tmp_path, db, extra=""):
    f = tmp_path / "small.toml"
    f.write_text(
        f'name = "small"\nworld = "{WORLD}"\ndb = "{db}"\n'
        f'scenarios = ["{SCENARIOS / "A.toml"}"]\nseeds = [0]\navoidance = [true, false]\n'
        f"max_time_s = 3.0\n{extra}"
    )
    return f


def test_spec_validation(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'world = "{WORLD}"\nscenarios = []\nsedes = [1]\n')
    with pytest.raises(ConfigError, match="sedes"):
        load_sweep(bad)
    bad.write_text(f'world = "{WORLD}"\nscenarios = ["nope.toml"]\n')
    with pytest.raises(ConfigError, match=r"nope\.toml"):
        load_sweep(bad)
    bad.write_text(f'world = "{WORLD}"\nscenarios = []\n[params]\nz = [0.2]\n')
    with pytest.raises(ConfigError, match="Theorem 1"):
        load_sweep(bad)


def test_plan_grid_and_random_obstacles(tmp_path):
    f = tmp_path / "grid.toml"
    f.write_text(
        f'world = "{WORLD}"\nscenarios = ["{SCENARIOS / "A.toml"}", "{SCENARIOS / "D.toml"}"]\n'
        "seeds = [0, 1]\nfeature_seeds = [3, 4]\n[params]\nbeta = [0.3, 0.45]\n"
        "[random_obstacles]\ncount = 5\nboxes = 2\n"
    )
    teach, runs = plan(load_sweep(f), tmp_path / "out")
    assert len(teach) == 2
    assert len(runs) == (2 + 5) * 2 * 2 * 2
    assert len({r.run_id for r in runs}) == len(runs)
    assert sum("[[obstacles]]" in r.scenario_text for r in runs) == len(runs)


def test_random_layouts_have_the_same_identity_wherever_their_files_are(tmp_path):
    """A sweep of random layouts planned from two copies of its spec and world in different
    folders: the same run ids, and a run stored by one is the other's (its scenario text
    names the world by an absolute path: the world's content stands for it); a world of
    other content gives other ids."""
    from dataclasses import asdict

    from vortexnav.sweep.cache import _same_task

    def copy(name, world_text):
        folder = tmp_path / name
        folder.mkdir()
        (folder / "world.toml").write_text(world_text)
        f = folder / "layouts.toml"
        f.write_text(
            'world = "world.toml"\nscenarios = []\nseeds = [0]\n'
            "[random_obstacles]\ncount = 3\nboxes = 2\n"
        )
        return plan(load_sweep(f), folder / "out")[1]

    text = WORLD.read_text()
    a, b = copy("here", text), copy("there", text)
    assert str(tmp_path / "here") in a[0].scenario_text
    assert [r.run_id for r in a] == [r.run_id for r in b]
    assert [_same_task(asdict(x), y) for x, y in zip(a, b, strict=True)] == [""] * 3
    other = copy("other", world_text_with_seed(text, 99))
    assert not {r.run_id for r in other} & {r.run_id for r in a}


def test_world_seed_rewrite():
    text = WORLD.read_text()
    new = world_text_with_seed(text, 42)
    assert "seed = 42" in new and new.count("\nseed =") <= 1
    assert new.split("[path]")[1] == text.split("[path]")[1]


@pytest.mark.slow
def test_local_and_dask_engines_agree_and_resume(database, tmp_path):
    pytest.importorskip("distributed")
    spec = _spec(tmp_path, database.path)
    local = run_sweep(spec, tmp_path / "local", engine="local", workers=2, progress=False)
    dask = run_sweep(spec, tmp_path / "dask", engine="dask", workers=2, progress=False)
    cols = [
        "run_id",
        "status",
        "e_mean_px",
        "delta_cm",
        "collisions",
        "steps",
        "key_images_reached",
    ]
    a, b = local.to_pandas()[cols], dask.to_pandas()[cols]
    assert len(a) == 2 and (a.status == "ok").all()
    pd.testing.assert_frame_equal(a, b)
    assert (tmp_path / "local" / "results.csv").is_file()
    assert (tmp_path / "local" / "summary.md").is_file()
    # resume: nothing is replayed again, the results are the same
    again = run_sweep(spec, tmp_path / "local", engine="local", workers=1, progress=False)
    assert again.to_pandas()["cached"].all()
    pd.testing.assert_frame_equal(again.to_pandas()[cols], a)


def _recordings(out: Path) -> dict[str, tuple[str, str]]:
    """run id -> (the recording's SHA-256, the metrics as stored) of every run of a sweep."""
    import json

    got = {}
    for m in sorted(out.glob("runs/*/metrics.json")):
        stored = json.loads(m.read_text())
        got[m.parent.name] = (stored["recording_sha256"], json.dumps(stored["metrics"]))
    return got


@pytest.mark.slow
@pytest.mark.parametrize("vision", ["rendered", "analytic", "taught"])
def test_forked_and_spawned_workers_give_the_same_bits(database, tmp_path, vision):
    """The local engine forks its workers where that is safe: the recordings and metrics are
    byte for byte those of spawned workers, on 2 workers and on 1 ("taught": two feature draws
    taught in the sweep, analytic, light logs, as the D study; their databases too). The forked
    sweep runs in a fresh interpreter (this one may run other tests' threads: it would spawn)."""
    import subprocess
    import sys

    extra = 'vision = "analytic"\n' if vision != "rendered" else ""
    spec = (
        _spec(tmp_path, database.path, extra).read_text().replace("seeds = [0]", "seeds = [0, 1]")
    )
    if vision == "taught":
        spec = spec.replace(f'db = "{database.path}"\n', "feature_seeds = [1001, 1002]\n")
        spec = spec.replace("seeds = [0, 1]", "seeds = [0]") + 'log = "light"\n'
    (tmp_path / "bits.toml").write_text(spec)
    code = (
        "import sys; from vortexnav.sweep import run_sweep; "
        "r = run_sweep(sys.argv[1], sys.argv[2], workers=2, progress=False, start_method='fork')"
        "; print(r.timing['start_method'])"
    )
    out = tmp_path / "out"  # both sweeps write here (recordings name their database's path)
    forked = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "bits.toml"), str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert forked.returncode == 0, forked.stderr
    assert forked.stdout.split() == ["fork"]
    out.rename(tmp_path / "fork")
    spawned = run_sweep(
        tmp_path / "bits.toml", out, workers=1, progress=False, start_method="spawn"
    )
    assert spawned.timing["start_method"] == "spawn"
    out.rename(tmp_path / "spawn")
    a, b = _recordings(tmp_path / "fork"), _recordings(tmp_path / "spawn")
    assert len(a) == 4 and a == b
    assert (tmp_path / "fork" / "results.csv").read_bytes() == (
        tmp_path / "spawn" / "results.csv"
    ).read_bytes()
    dbs = sorted(p.relative_to(tmp_path / "fork") for p in (tmp_path / "fork").glob("teach/*/db/*"))
    assert sum(p.name == "database.json" for p in dbs) == (2 if vision == "taught" else 0)
    for p in dbs:
        assert (tmp_path / "fork" / p).read_bytes() == (tmp_path / "spawn" / p).read_bytes(), p


@pytest.mark.slow
def test_failing_run_is_recorded_not_fatal(database, tmp_path):
    spec = _spec(tmp_path, database.path)
    scen = tmp_path / "typo.toml"  # read by each run, which fails on it
    scen.write_text(f'world = "{WORLD}"\n[[obstacles]]\nname = "a"\ncenter = [1, 1]\nszie = [1]\n')
    broken = tmp_path / "broken.toml"
    broken.write_text(spec.read_text().replace(str(SCENARIOS / "A.toml"), str(scen)))
    r = run_sweep(broken, tmp_path / "out", engine="local", workers=1, progress=False)
    df = r.to_pandas()
    assert (df.status == "failed").all() and df.error.str.contains("szie").all()


def test_a_database_that_is_not_one_fails_the_sweep_before_any_run(database, tmp_path):
    spec = _spec(tmp_path, database.path)
    broken = tmp_path / "broken.toml"
    broken.write_text(spec.read_text().replace(f'db = "{database.path}"', f'db = "{tmp_path}"'))
    with pytest.raises(ConfigError, match=r"broken\.toml: db: .*database"):
        run_sweep(broken, tmp_path / "out", engine="local", workers=1, progress=False)
    assert not (tmp_path / "out").exists()


def test_task_timeline_finds_start_up_gaps_and_tail():
    from vortexnav.sweep.run import task_timeline

    # worker 1: tasks 1-3 s and 3.5-6 s; worker 2: 2-5 s; engine up at 0, last result at 6
    spans = [(1, 1.0, 3.0, 1.5), (2, 2.0, 5.0, 2.5), (1, 3.5, 6.0, 2.0)]
    tl = task_timeline(spans, 0.0, 6.0)
    assert tl["tasks"] == 3 and tl["workers_seen"] == 2
    assert tl["startup_s"] == pytest.approx(1.5)  # (1 + 2) / 2
    assert tl["gaps_s"] == pytest.approx(0.5)
    assert tl["tail_s"] == pytest.approx(1.0)  # worker 2 idle from 5 to 6
    assert tl["busy_s"] == pytest.approx(7.5)
    assert tl["task_cpu_s"] == pytest.approx(6.0)
    assert tl["first_task_cpu_s"] == pytest.approx(4.0)  # 1.5 + 2.5
    assert tl["utilisation"] == pytest.approx(7.5 / 12)
    assert task_timeline([], 0.0, 1.0) == {}


def test_run_task_row_is_the_plain_replay_and_metrics(database, tmp_path):
    """A sweep run (the database loaded once for the replay and its metrics; the metrics from
    the /control rows kept in memory, vortexnav.sweep.worker.ControlRows) gives the recording
    of a plain replay from the database folder, byte for byte, and the metrics of the /control
    table that mcap-python's own reader gives, value for value."""
    import dataclasses
    import json

    from mcap.reader import SeekingReader

    from vortexnav.evaluate.recordings import load_run, metrics_of
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.sweep.worker import run_task

    spec = load_sweep(_spec(tmp_path, database.path, 'vision = "analytic"\n'))
    _, runs = plan(spec, tmp_path / "out")
    task = runs[0]
    row = run_task(task, str(WORLD))
    assert row["status"] == "ok", row["error"]
    plain = tmp_path / "plain.mcap"
    opts = ReplayOptions(max_time_s=task.max_time_s, vision="analytic", image_rate_hz=0.0)
    replay(str(database.path), SCENARIOS / "A.toml", plain, options=opts, progress=False)
    mcap = Path(task.run_dir) / "replay.mcap"
    assert mcap.read_bytes() == plain.read_bytes()
    with open(plain, "rb") as f:
        msgs = list(SeekingReader(f).iter_messages(topics=["/control"]))
    control = pd.DataFrame.from_records([json.loads(m.data) for _, _, m in msgs])
    control.insert(0, "t_ns", [int(m.log_time) for _, _, m in msgs])
    run = load_run(plain, database)
    pd.testing.assert_frame_equal(run.control, control, check_exact=True)
    expected = metrics_of(dataclasses.replace(run, control=control), database).to_dict()
    got = {k: row[k] for k in expected}
    assert json.dumps(got, sort_keys=True) == json.dumps(expected, sort_keys=True)


@pytest.mark.parametrize(("workers", "cpus", "first"), [(2, 2, 4), (1, 2, 0)])
def test_report_imports_wait_for_a_free_core(database, tmp_path, monkeypatch, workers, cpus, first):
    """The parent imports the report's libraries once, while a core is free: at once when the
    workers leave one (1 worker, 2 cores: before any result), else only once a worker is out of
    tasks (2 workers, 2 cores, 6 equal tasks: fewer left than workers, after at least 4
    results); the parent's CPU time at the tail's start is marked."""
    import concurrent.futures as cf
    import dataclasses
    import time

    import vortexnav.sweep.report as report_mod
    import vortexnav.sweep.run as run_mod

    spec = load_sweep(_spec(tmp_path, database.path))
    spec = dataclasses.replace(spec, seeds=tuple(range(6)), avoidance=(True,))
    _, runs = plan(spec, tmp_path / "out")
    seen: list[int] = []
    results = 0

    def fake_run(task, world_file):
        nonlocal results
        time.sleep(0.05)
        results += 1
        return {"run_id": task.run_id}

    monkeypatch.setattr(run_mod, "run_task", fake_run)
    monkeypatch.setattr(report_mod, "prepare_report", lambda: seen.append(results))
    marks: dict = {}
    with cf.ThreadPoolExecutor(workers) as ex:
        rows = run_mod._schedule(ex, spec, [], runs, "", False, None, workers, cpus, marks)
    assert len(rows) == 6 and "tail_cpu_s" in marks
    assert len(seen) == 1
    assert seen[0] >= first if first else seen == [0]


def test_a_resumed_sweep_says_which_reused_runs_other_code_made(database, tmp_path, caplog):
    import json

    from vortexnav.provenance import code_sha256, platform_fingerprint

    spec, out = _spec(tmp_path, database.path), tmp_path / "out"
    first = run_sweep(spec, out, engine="local", workers=1, progress=False)
    stored = sorted(out.glob("runs/*/metrics.json"))
    assert len(stored) == 2 and first.timing["runs_reused_by_other_code"] == 0
    assert all(json.loads(m.read_text())["code_sha256"] == code_sha256() for m in stored)
    # and what picked its floating-point kernels: image runs differ by it across machines
    assert all(json.loads(m.read_text())["platform"] == platform_fingerprint() for m in stored)
    assert len(code_sha256()) == 64 and code_sha256() == code_sha256.__wrapped__()
    # another version of the code made one of them (written by hand here)
    content = json.loads(stored[0].read_text())
    content["code_sha256"] = "0" * 64
    stored[0].write_text(json.dumps(content))
    with caplog.at_level("WARNING", logger="vortexnav.sweep"):
        again = run_sweep(spec, out, engine="local", workers=1, progress=False)
    assert again.to_pandas()["cached"].all()  # reused, not replayed: the user decides
    assert again.timing["runs_reused_by_other_code"] == 1
    assert "1 of the reused runs were replayed by other code" in caplog.text
    summary = (out / "summary.md").read_text()
    assert "**1 of the reused runs were replayed by other code**" in summary
    # a run stored before the digest was (no code_sha256) counts as other code as well
    older = json.loads(stored[1].read_text())
    del older["code_sha256"]
    stored[1].write_text(json.dumps(older))
    third = run_sweep(spec, out, engine="local", workers=1, progress=False)
    assert third.timing["runs_reused_by_other_code"] == 2
