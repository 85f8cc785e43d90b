"""The robustness study (vortexnav.studies.robustness): the shipped sweep file loads, clean runs
are shared between curves, the summary finds the first level below 90 %, and a tiny study runs
end to end (analytic, 1 s replays) and resumes without running again."""

from __future__ import annotations

import json

import pytest

from vortexnav.errors import ConfigError, ParameterError
from vortexnav.resources import shipped
from vortexnav.studies.robustness import (
    FRONT_ENDS,
    Curve,
    load_curves,
    run_study,
    runs_of,
    summarise,
)


def test_shipped_sweep_loads_and_shares_clean_runs():
    curves = load_curves(shipped("datasets/studies/robustness.toml"))
    assert {"ideal", "orb"} <= {c.front_end for c in curves} <= set(FRONT_ENDS)
    runs = runs_of(curves)
    names = [r.name for r in runs]
    assert len(names) == len(set(names))
    for fe in {c.front_end for c in curves}:
        cs = [c for c in curves if c.front_end == fe]
        clean = {(c.scenarios, c.seeds) for c in cs}
        assert len(clean) == 1  # one clean set per front-end
        ((scen, seeds),) = clean
        noisy = sum(len([v for v in c.levels if v != (1.0 if "gain" in c.noise else 0.0)])
                    for c in cs) * len(scen) * len(seeds)  # fmt: skip
        assert sum(r.front_end == fe for r in runs) == noisy + len(scen) * len(seeds)


@pytest.mark.parametrize(
    ("text", "err"),
    [
        ('[[curve]]\nnoise = "typo"\nfront_end = "ideal"\nlevels = [0.1]\n', ParameterError),
        ('[[curve]]\nnoise = "scan_drop"\nfront_end = "x"\nlevels = [0.1]\n', ConfigError),
        ('[[curve]]\nnoise = "scan_drop"\nfront_end = "ideal"\nlevels = [2.0]\n', ParameterError),
        ('[[curve]]\nnoise = "scan_drop"\nfront_end = "ideal"\nbad = 1\n', ConfigError),
        ("name = 'x'\n", ConfigError),
    ],
)
def test_bad_sweep_files(tmp_path, text, err):
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(err):
        load_curves(f)


def test_summary_names_the_first_level_below_90():
    c = Curve("scan_drop", "drops", "ideal", (0.0, 0.5, 0.9), ("A", "B"), (0,))

    def row(noise, level, scen, ok, e):
        return {"front_end": "ideal", "noise": noise, "level": level, "scenario": scen,
                "seed": 0, "success": ok, "e_mean_px": e, "stop_reason": "x",
                "collisions": 0}  # fmt: skip

    rows = [
        row("none", 0.0, "A", True, 10.0),
        row("none", 0.0, "B", True, 12.0),
        row("scan_drop", 0.5, "A", True, 11.0),
        row("scan_drop", 0.5, "B", False, 13.0),
        row("scan_drop", 0.9, "A", False, None),
    ]
    (s,) = summarise([c], rows)["curves"]
    assert [p["success_rate"] for p in s["points"]] == [1.0, 0.5, 0.0]
    assert s["points"][0]["e_mean_px"] == 11.0 and s["points"][2]["e_mean_px"] is None
    assert s["points"][2]["runs"] == 1 and s["points"][2]["expected_runs"] == 2
    assert s["first_level_below_90"] == 0.5


def test_tiny_study_end_to_end(database, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        '[[curve]]\nnoise = "scan_drop"\nfront_end = "ideal"\nlevels = [0.0, 0.5]\n'
        'scenarios = ["A"]\nseeds = [0]\n'
    )
    kw = {"front_ends": ("ideal",), "reuse_db": {"ideal": str(database.path)}, "max_time_s": 1.0}
    res = run_study(spec, tmp_path / "out", tmp_path / "work", **kw)
    assert res["runs"] == 2
    for name in ("results.csv", "metrics.json", "report.md", "robustness.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    rows = [json.loads(f.read_text()) for f in sorted((tmp_path / "work" / "runs").iterdir())]
    assert {r["noise"] for r in rows} == {"none", "scan_drop"}
    assert all(r["stop_reason"] == "time_limit" and r["steps"] == 30 for r in rows)
    before = {f.name: f.stat().st_mtime_ns for f in (tmp_path / "work" / "runs").iterdir()}
    run_study(spec, tmp_path / "out", tmp_path / "work", **kw)  # resumes: nothing run again
    after = {f.name: f.stat().st_mtime_ns for f in (tmp_path / "work" / "runs").iterdir()}
    assert before == after
    assert "scan_drop" in (tmp_path / "out" / "report.md").read_text()
    assert all(r["primary_revision"] == 1 for r in rows)


def test_a_run_of_another_primary_revision_is_not_reused(tmp_path, monkeypatch):
    """A stored run is reused only when it was replayed with its front-end's primary-task
    revision (runs stored without one count as revision 1): a changed variant runs again."""
    from vortexnav.nav.primary import LateralTask
    from vortexnav.studies import robustness as rb

    file = tmp_path / "run.json"
    file.write_text(json.dumps({"stop_reason": "completed"}))
    assert rb._done(file, "orb") and rb._done(file, "orb-robust")
    assert rb.primary_revision("orb-lateral-robust") == LateralTask.revision > 1
    assert not rb._done(file, "orb-lateral-robust")
    file.write_text(json.dumps({"primary_revision": LateralTask.revision}))
    assert rb._done(file, "orb-lateral-robust")
    monkeypatch.setattr(LateralTask, "revision", LateralTask.revision + 1)
    assert not rb._done(file, "orb-lateral-robust") and not rb._done(tmp_path / "no", "orb")


def test_image_sweep_loads_with_the_variant_beside_the_paper():
    """The image variants' sweep: every noise of orb-robust and orb-lateral-robust has its
    paper counterpart (orb)
    on the same scenarios and seeds, and each front-end's replay options are valid options."""
    from vortexnav.pipeline.replay import ReplayOptions
    from vortexnav.studies.robustness import REPLAY, load_report

    path = shipped("datasets/studies/robustness-image.toml")
    curves = load_curves(path)
    paper = {(c.noise, c.scenarios, c.seeds) for c in curves if c.front_end == "orb"}
    for fe in ("orb-robust", "orb-lateral-robust"):
        variant = {(c.noise, c.scenarios, c.seeds) for c in curves if c.front_end == fe}
        assert variant and variant == paper, fe
    assert load_report(path)["title"]
    for fe, opts in REPLAY.items():
        assert fe in FRONT_ENDS and ReplayOptions(**opts).switch_rule == opts["switch_rule"]
