"""``experiments/variants/make_comparison.py`` reads the runs of a folder's last sweep: a folder
swept again keeps its earlier sweeps' runs, which its results.csv does not list."""

from __future__ import annotations

import os

from experiments.variants.make_comparison import _listed_runs


def _stored(tmp_path, names, mtime):
    out = []
    for name in names:
        f = tmp_path / "runs" / name / "metrics.json"
        f.parent.mkdir(parents=True)
        f.write_text("{}")
        os.utime(f, (mtime, mtime))
        out.append(f)
    return out


def _results(tmp_path, names, mtime):
    csv = tmp_path / "results.csv"
    csv.write_text("run_id,status\n" + "".join(f"{n},ok\n" for n in names))
    os.utime(csv, (mtime, mtime))


def test_runs_of_an_earlier_sweep_are_left_out(tmp_path, capsys):
    old = _stored(tmp_path, ["a-rev4", "b-rev4"], 1_000)
    new = _stored(tmp_path, ["a-rev5", "b-rev5"], 2_000)
    _results(tmp_path, ["a-rev5", "b-rev5"], 3_000)
    assert _listed_runs(tmp_path, sorted(old + new)) == sorted(new)
    assert "2 finished runs of an earlier sweep" in capsys.readouterr().err


def test_a_running_sweep_is_read_whole(tmp_path, capsys):
    # results.csv of the first sweep; the second, still running, has finished two more runs
    first = _stored(tmp_path, ["a-paper", "b-paper"], 1_000)
    _results(tmp_path, ["a-paper", "b-paper"], 2_000)
    running = _stored(tmp_path, ["a-lateral", "b-lateral"], 3_000)
    stored = sorted(first + running)
    assert _listed_runs(tmp_path, stored) == stored
    assert "a sweep running" in capsys.readouterr().err


def test_a_folder_without_results_or_other_runs_is_read_whole(tmp_path):
    stored = _stored(tmp_path, ["a", "b"], 1_000)
    assert _listed_runs(tmp_path, stored) == stored
    _results(tmp_path, ["a", "b"], 2_000)
    assert _listed_runs(tmp_path, stored) == stored
