"""Sweep run identity and resume: a run id hashes everything that determines the
result; a cached run is reused only when its stored task is the new one and its metrics
recompute from its recording; results come in a stable column order."""

from __future__ import annotations

import json
import logging
from dataclasses import replace
from pathlib import Path

import pytest

from vortexnav.errors import ConfigError
from vortexnav.sweep.engines import make_executor
from vortexnav.sweep.plan import plan
from vortexnav.sweep.run import SweepResult, result_columns
from vortexnav.sweep.spec import load_sweep
from vortexnav.sweep.worker import run_task

ROOT = Path(__file__).resolve().parent.parent
WORLD = ROOT / "datasets" / "worlds" / "paper.toml"
SCEN = ROOT / "datasets" / "scenarios"


def _spec(tmp_path, db, body="max_time_s = 1.0\n", scen=SCEN / "A.toml", name="s.toml"):
    f = tmp_path / name
    f.write_text(f'world = "{WORLD}"\ndb = "{db}"\nscenarios = ["{scen}"]\n{body}')
    return load_sweep(f)


def _ids(spec, out):
    return [r.run_id for r in plan(spec, out)[1]]


def test_run_id_changes_with_every_input_that_determines_the_result(database, tmp_path):
    out = tmp_path / "out"
    base = _ids(_spec(tmp_path, database.path), out)
    assert len(base) == 1 and base == _ids(_spec(tmp_path, database.path), out)  # stable
    changed = {
        "max_time_s": _spec(tmp_path, database.path, "max_time_s = 2.0\n"),
        "seeds": _spec(tmp_path, database.path, "max_time_s = 1.0\nseeds = [1]\n"),
        "params": _spec(tmp_path, database.path, "max_time_s = 1.0\n[params]\nbeta = [0.3]\n"),
        "switch rule": _spec(
            tmp_path, database.path, 'max_time_s = 1.0\nswitch_rules = ["matched-set"]\n'
        ),
        "primary task": _spec(
            tmp_path, database.path, 'max_time_s = 1.0\nprimary_tasks = ["lateral"]\n'
        ),
    }
    # naming the default primary task keeps the ids (and the cache) of the paper's runs
    assert (
        _ids(_spec(tmp_path, database.path, 'max_time_s = 1.0\nprimary_tasks = ["paper"]\n'), out)
        == base
    )
    with pytest.raises(ConfigError, match="primary_tasks"):
        _spec(tmp_path, database.path, 'max_time_s = 1.0\nprimary_tasks = ["nope"]\n')
    moved = tmp_path / "A-moved.toml"  # the same name, one obstacle moved by 1 cm
    moved.write_text((SCEN / "A.toml").read_text().replace("6.748", "6.758"))
    (tmp_path / "A").mkdir()
    (tmp_path / "A" / "A.toml").write_text(moved.read_text())
    changed["scenario content"] = _spec(tmp_path, database.path, scen=tmp_path / "A" / "A.toml")
    for what, spec in changed.items():
        assert _ids(spec, out) != base, what


def test_methods_replace_the_product_of_rules_and_tasks(database, tmp_path):
    """``methods`` runs the listed (switch rule, primary task) pairs only, in their order, and
    each run keeps the id the product would give it (a study's cached runs are reused)."""
    out = tmp_path / "out"
    product = _spec(
        tmp_path,
        database.path,
        'switch_rules = ["raw", "robust"]\nprimary_tasks = ["paper", "lateral"]\n',
    )
    methods = _spec(
        tmp_path,
        database.path,
        'methods = [{ primary = "lateral", switch_rule = "robust" }, {}]\n',
    )
    by_method = {(r.switch_rule, r.primary): r.run_id for r in plan(product, out)[1]}
    runs = plan(methods, out)[1]
    assert [(r.switch_rule, r.primary) for r in runs] == [("robust", "lateral"), ("raw", "paper")]
    assert [r.run_id for r in runs] == [by_method["robust", "lateral"], by_method["raw", "paper"]]
    for body, match in (
        ('methods = [{ primary = "paper" }]\nswitch_rules = ["raw"]\n', "not both"),
        ('methods = [{ primary = "nope" }]\n', r"methods\[0\]\.primary"),
        ('methods = [{ switch_rule = "nope" }]\n', r"methods\[0\]\.switch_rule"),
        ('methods = [{ rule = "raw" }]\n', r"methods\[0\]\.rule: unknown key"),
        ("methods = [{}, {}]\n", "given twice"),
        ("methods = []\n", "non-empty list of tables"),
    ):
        with pytest.raises(ConfigError, match=match):
            _spec(tmp_path, database.path, body)


def test_run_id_covers_the_database_content(database, tmp_path):
    import shutil

    from contract_corpus import write_database

    def nudge(content):
        content["keys"][0]["pose"][0] += 0.01  # still a valid database, another content

    other = write_database(database.path, tmp_path / "db2", nudge)
    a = _ids(_spec(tmp_path, database.path), tmp_path / "o")
    copy = tmp_path / "dbcopy"
    shutil.copytree(database.path, copy)
    assert (
        _ids(_spec(tmp_path, copy), tmp_path / "o")[0].rsplit("_", 1)[1] == a[0].rsplit("_", 1)[1]
    )
    assert _ids(_spec(tmp_path, other), tmp_path / "o") != a


def test_cached_run_reused_only_when_it_recomputes(database, tmp_path, caplog):
    spec = _spec(tmp_path, database.path, "max_time_s = 0.5\n")
    (task,) = plan(spec, tmp_path / "out")[1]
    first = run_task(task, str(WORLD))
    assert first["status"] == "ok" and not first["cached"], first
    again = run_task(task, str(WORLD))
    assert again["cached"] and {k: again[k] for k in first if k != "cached"} == {
        k: first[k] for k in first if k != "cached"
    }
    # a run stored before a task field existed (here: primary) is reused when the new task
    # has that field's default
    done = Path(task.run_dir) / "metrics.json"
    stored = json.loads(done.read_text())
    del stored["task"]["primary"]
    done.write_text(json.dumps(stored))
    assert run_task(task, str(WORLD))["cached"]
    # a hand-edited metrics.json is not trusted
    stored = json.loads(done.read_text())
    stored["metrics"]["e_mean_px"] = 1.0
    done.write_text(json.dumps(stored))
    with caplog.at_level(logging.WARNING, logger="vortexnav.sweep"):
        redone = run_task(task, str(WORLD))
    assert not redone["cached"] and redone["e_mean_px"] == first["e_mean_px"]
    assert "does not match its recording" in caplog.text
    # a stored task that differs (here: the time limit, same folder) is not reused either
    caplog.clear()
    other = replace(task, max_time_s=0.4)
    with caplog.at_level(logging.WARNING, logger="vortexnav.sweep"):
        row = run_task(other, str(WORLD))
    assert not row["cached"] and "stored task differs in max_time_s" in caplog.text


def test_result_columns_are_stable_whatever_the_row_order():
    a = {"run_id": "x", "status": "ok", "e_mean_px": 1.0, "beta": 0.3, "steps": 3}
    b = dict(reversed(list(a.items())))
    assert result_columns([a]) == result_columns([b])
    cols = list(SweepResult(Path("."), (b,)).to_pandas().columns)
    assert cols[:2] == ["run_id", "scenario"] and cols.index("beta") < cols.index("e_mean_px")
    assert cols[-3:] == ["status", "error", "cached"]


def test_engine_options_are_checked():
    with pytest.raises(ConfigError, match="--workers"), make_executor("local", workers=0):
        pass
    with pytest.raises(ConfigError, match="--address"), make_executor("dask", address="x:y:z"):
        pass


def test_unreachable_dask_scheduler_names_the_timeout():
    pytest.importorskip("distributed")
    with (
        pytest.raises(ConfigError, match=r"within the 0\.5 s --connect-timeout"),
        make_executor("dask", workers=1, address="tcp://127.0.0.1:9", connect_timeout_s=0.5),
    ):
        pass


def test_stored_task_with_other_params_is_not_reused(database, tmp_path, caplog):
    """The parameters are part of what a stored run is compared on: a run folder whose stored
    task ran with another beta is redone, even under the same folder name."""
    spec = _spec(tmp_path, database.path, "max_time_s = 0.3\n[params]\nbeta = [0.3]\n")
    (task,) = plan(spec, tmp_path / "out")[1]
    assert dict(task.params)["beta"] == 0.3
    assert run_task(task, str(WORLD))["status"] == "ok"
    assert run_task(task, str(WORLD))["cached"]  # the same params, read back from JSON
    other = replace(task, params=tuple((k, 0.4 if k == "beta" else v) for k, v in task.params))
    with caplog.at_level(logging.WARNING, logger="vortexnav.sweep"):
        row = run_task(other, str(WORLD))
    assert not row["cached"] and "stored task differs in params" in caplog.text


def test_rewritten_recording_is_not_reused_even_when_its_metrics_recompute(
    database, tmp_path, caplog
):
    """A replay.mcap that is no longer the file its metrics came from (here: the same
    messages, written again with one more metadata record, so the metrics recompute alike) is
    not trusted: the run is redone."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    spec = _spec(tmp_path, database.path, "max_time_s = 0.3\n")
    (task,) = plan(spec, tmp_path / "out")[1]
    first = run_task(task, str(WORLD))
    assert first["status"] == "ok"
    mcap = Path(task.run_dir) / "replay.mcap"
    copy = tmp_path / "copy.mcap"
    with open(mcap, "rb") as src, open(copy, "wb") as dst:
        reader = make_reader(src)
        summary = reader.get_summary()
        w = Writer(dst)
        w.start(profile=reader.get_header().profile, library="test")
        schema_ids = {
            s.id: w.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()
        }
        channel_ids = {
            c.id: w.register_channel(
                c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), dict(c.metadata)
            )
            for c in summary.channels.values()
        }
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            w.add_message(channel_ids[channel.id], msg.log_time, msg.data, msg.publish_time)
        for md in reader.iter_metadata():
            w.add_metadata(md.name, dict(md.metadata))
        w.add_metadata("note", {"edited": "by hand"})
        w.finish()
    from vortexnav.evaluate import run_metrics

    assert run_metrics(copy, task.db_dir).to_dict() == run_metrics(mcap, task.db_dir).to_dict()
    copy.replace(mcap)
    with caplog.at_level(logging.WARNING, logger="vortexnav.sweep"):
        row = run_task(task, str(WORLD))
    assert not row["cached"] and "replay.mcap changed" in caplog.text
    assert row["e_mean_px"] == first["e_mean_px"]
