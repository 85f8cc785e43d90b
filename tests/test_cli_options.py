"""The CLI's option layer: ranges refused before any work, one ``Error:`` line, ``-v`` traceback."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from vortexnav.cli.main import cli


def _run(args):
    return CliRunner().invoke(cli, args)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["teach", "--out", "t.mcap", "--seed", "-1"], "--seed"),
        (["teach", "--out", "t.mcap", "--v-hat", "1e308"], "--v-hat"),
        (["teach", "--out", "t.mcap", "--v-hat", "nan"], "--v-hat"),
        (["teach", "--out", "t.mcap", "--v-hat", "0"], "--v-hat"),
        (["build-db", "r.mcap", "--out", "db", "--spacing-px", "-3"], "--spacing-px"),
        (["build-db", "r.mcap", "--out", "db", "--spacing-m", "inf"], "--spacing-m"),
        (["build-db", "r.mcap", "--out", "db", "--min-shared", "1.5"], "--min-shared"),
        (["replay", "--db", "d", "--scenario", "s", "--out", "o", "--seed", "-1"], "--seed"),
        (["replay", "--db", "d", "--scenario", "s", "--out", "o", "--max-time", "0.01"], "dt"),
        (["replay", "--db", "d", "--scenario", "s", "--out", "o", "--max-time", "nan"], "--max"),
        (
            ["replay", "--db", "d", "--scenario", "s", "--out", "o", "--param", "cell_size=1e-9"],
            "cell_size",
        ),
        (["sweep", "--spec", "s", "--out", "o", "--workers", "-1"], "--workers"),
        (["sweep", "--spec", "s", "--out", "o", "--limit", "-1"], "--limit"),
        (["sweep", "--spec", "s", "--out", "o", "--limit", "0"], "--limit"),
        (
            ["sweep", "--spec", "s", "--out", "o", "--engine", "dask", "--address", "nonsense"],
            "--address",
        ),
        (["reproduce", "--workers", "0"], "--workers"),
        (["teach", "--out", "t.mcap", "--renderer", "opengl"], "--renderer"),
        (
            ["replay", "--db", "d", "--scenario", "s", "--out", "o", "--renderer", "gl"],
            "--renderer",
        ),
        (
            ["replay", "--db", "d", "--from-recording", "r", "--out", "o", "--renderer", "numpy"],
            "--renderer",
        ),
    ],
)
def test_bad_options_give_one_error_line_and_exit_2(tmp_path, monkeypatch, args, field):
    monkeypatch.chdir(tmp_path)
    res = _run(args)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and field in lines[0], lines
    assert "Traceback" not in res.output
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_verbose_shows_the_traceback(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    quiet = _run(["replay", "--db", "nodb", "--scenario", "s.toml", "--out", "o.mcap"])
    loud = _run(["-v", "replay", "--db", "nodb", "--scenario", "s.toml", "--out", "o.mcap"])
    assert quiet.exit_code == loud.exit_code == 2
    assert "Traceback" not in quiet.stderr and "Traceback" in loud.stderr
    assert loud.stderr.strip().splitlines()[-1] == quiet.stderr.strip()


def test_spacing_px_builds_a_valid_rule(teach_mcap, tmp_path):
    res = _run(["build-db", str(teach_mcap), "--out", str(tmp_path / "db"), "--spacing-px", "30"])
    assert res.exit_code == 0, res.output
    from vortexnav.database.store import load_database

    rule = load_database(tmp_path / "db").rule
    assert rule.max_e_px == 30.0 and rule.spacing_m == pytest.approx(60 / 32)


@pytest.mark.parametrize(
    ("args", "out", "work"),
    [
        ([], "reports/paper", "runs/paper"),
        (["--out", "x"], "x", "runs/x"),
        (["--out", "elsewhere/quick"], "elsewhere/quick", "runs/quick"),
        (["--out", "runs/x"], "runs/x", "runs/x-work"),
        (["--out", "x", "--work", "w"], "x", "w"),
        (["--check"], "runs/paper-check", "runs/paper"),
    ],
)
def test_reproduce_work_follows_out(monkeypatch, tmp_path, args, out, work):
    """The work folder is ``runs/<name of --out>`` unless given: a quick check with its own
    --out never overwrites the recordings of ``runs/paper``."""
    import vortexnav.pipeline.reproduce as rp

    seen = {}

    def fake_run(out, *, work, **_):
        seen["out"], seen["work"] = str(out), str(work)
        raise SystemExit(0)

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(rp, "reproduce", fake_run)
    monkeypatch.setattr(rp, "check_reference", lambda ref: None)
    r = _run(["reproduce", *args])
    assert r.exit_code == 0, r.output
    assert (seen["out"], seen["work"]) == (out, work)
