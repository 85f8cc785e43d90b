"""The reference's claims beside the opt-in configurations' (vortexnav.evaluate.compare), on
hand-written report folders whose counts are known."""

from __future__ import annotations

import json

from vortexnav.evaluate.compare import render_comparison


def _report(folder, held: dict[str, list[bool]], metrics: dict[str, tuple[float, float]]):
    folder.mkdir(parents=True)
    claims = [
        {"id": f"{sc}-{i}", "scenario": sc, "paper": "p|q", "ours": f"{sc} {i}", "held": h}
        for sc, hs in held.items()
        for i, h in enumerate(hs)
    ]
    (folder / "claims.json").write_text(json.dumps({"claims": claims}))
    runs = {n: {"e_mean_px": e, "delta_cm": d} for n, (e, d) in metrics.items()}
    (folder / "metrics.json").write_text(json.dumps({"runs": runs}))


def test_counts_goal_and_best_configuration(tmp_path):
    ref = tmp_path / "paper"
    _report(ref, {"A": [True, False], "C": [False]}, {"A": (12.0, 10.0), "C": (9.0, 30.0)})
    _report(tmp_path / "one", {"A": [True, True], "C": [False]}, {"A": (11.0, 61.0)})
    _report(tmp_path / "two", {"A": [True, True], "C": [True]}, {"A-actuators": (10.5, 20.0)})
    (tmp_path / "claims").mkdir()
    (tmp_path / "claims" / "conflicts.md").write_text("### Conflicts\n\n- x breaks y\n")
    lines = render_comparison(ref, (("one", "first"), ("two", "second"), ("absent", "none")))
    text = "\n".join(lines)
    # A: 12 > 9 + 2 px; C: 9 <= 8 + 2 and 30 <= 60 cm
    assert (
        "| reference (`reports/paper`) | the paper's method on the shipped world "
        "| 1 / 2 | — | 0 / 1 | — | 1 / 3 | C |" in text
    )
    assert "| [one](../one/report.md) | first | 2 / 2 | — | 0 / 1 | — | 2 / 3 | none |" in text
    assert "| [two](../two/report.md) | second | 2 / 2 | — | 1 / 1 | — | 3 / 3 | A |" in text
    assert "absent" not in text
    assert "### Conflicts\n\n- x breaks y\n" in text
    # claim by claim beside the best one ("two"), the paper's | escaped
    assert "[two](../two/report.md): second" in text
    assert "| C-0 | p\\|q | C 0 | no | C 0 | yes | 1: two |" in text
    assert "held in (of the 2 configurations)" in text
    assert "| A-0 | p\\|q | A 0 | yes | A 0 | yes | 2: one, two |" in text


def test_nothing_beside_the_reference_adds_nothing(tmp_path):
    _report(tmp_path / "paper", {"A": [True]}, {"A": (9.0, 1.0)})
    assert render_comparison(tmp_path / "paper", (("one", "x"),)) == []
    assert render_comparison(tmp_path / "missing", (("paper", "x"),)) == []


def test_held_in_names_up_to_four():
    from vortexnav.evaluate.compare import _held_in

    def cfg(name: str, held: bool):
        return (name, "", ([{"id": "X", "held": held}, {"id": "Y", "held": False}], {}))

    found = [cfg(f"c{i}", i % 2 == 0) for i in range(6)]
    assert _held_in("X", found) == "3: c0, c2, c4"
    assert _held_in("Y", found) == "none"
    assert _held_in("X", [cfg(f"c{i}", True) for i in range(5)]) == "5"
