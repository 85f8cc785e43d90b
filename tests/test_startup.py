"""What a command imports: the CLI loads only what the command it runs needs.

Each check runs in a fresh interpreter, where nothing else imported the packages it looks for:
``--help`` needs click and the option tables (plain data), not numpy, pandas, matplotlib,
OpenCV, pybullet or the MCAP and protobuf libraries; a replay that records in the background
leaves the MCAP writer, the protobuf schemas and the message builders to its forked child;
pandas and matplotlib stay out of a replay altogether (its summary comes from the run, not
from reading the recording back). The option tables agree with the registries they name.
Imports, not timings: ``benchmarks/startup.py`` measures the times.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = (
    "numpy",
    "pandas",
    "matplotlib",
    "cv2",
    "pybullet",
    "mcap",
    "google.protobuf",
    "pyarrow",
    "scipy",
)
"""Packages no ``--help`` may import (its option tables are plain data:
:mod:`vortexnav.nav.choices`, :mod:`vortexnav.io.topics`)."""

RECORDING = ("mcap", "mcap_protobuf", "google.protobuf", "foxglove_schemas_protobuf")
"""The writer's packages: in a background recording, the child's alone."""

_LOADED = (
    "import json, sys\n"
    "print(json.dumps(sorted({m for m in sys.modules for p in PACKAGES "
    "if m == p or m.startswith(p + '.')})))\n"
)


def _loaded_after(code: str, packages: tuple[str, ...]) -> list[str]:
    """The modules of ``packages`` in ``sys.modules`` after ``code`` ran in a fresh interpreter
    (the last line of its standard output)."""
    script = f"PACKAGES = {packages!r}\n{code}\n{_LOADED}"
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _cli(*args: str) -> str:
    """Code that runs ``vortexnav ARGS`` in this process and checks its exit code is 0."""
    return (
        "from vortexnav.cli.main import cli\n"
        f"rc = cli.main({list(args)!r}, prog_name='vortexnav', standalone_mode=False)\n"
        "assert rc in (None, 0), rc\n"
    )


def test_the_check_sees_an_import():
    """The check itself: a package the code imports is reported, one it does not is not."""
    assert _loaded_after("pass", ("xml",)) == []
    assert {"xml", "xml.dom"} <= set(_loaded_after("import xml.dom", ("xml",)))


def test_importing_the_cli_loads_no_heavy_package():
    assert _loaded_after("import vortexnav.cli.main", HEAVY) == []


@pytest.mark.parametrize(
    "args", [("--help",), ("replay", "--help"), ("teach", "--help"), ("evaluate", "--help")]
)
def test_help_loads_no_heavy_package(args):
    """``vortexnav [COMMAND] --help``: the help text, and nothing a command would run with."""
    assert _loaded_after(_cli(*args), HEAVY) == []


def test_the_replay_modules_load_no_recording_format_pandas_or_matplotlib():
    """What a replay imports before its first step (the CLI, the replay stage, the background
    recorder, the simulator and the analytic features): no MCAP writer, no protobuf, no
    pandas, no matplotlib."""
    code = (
        "import vortexnav.cli.main, vortexnav.pipeline.replay, vortexnav.io.background, "
        "vortexnav.sim.simulator, vortexnav.sim.analytic, vortexnav.database.store, "
        "vortexnav.world.files"
    )
    assert _loaded_after(code, (*RECORDING, "pandas", "matplotlib")) == []


def test_a_background_replay_leaves_the_writer_to_its_child(database, tmp_path):
    """A short closed-loop replay of A through the CLI, recorded in the background: the file is
    written, and the parent never imported the MCAP writer or the protobuf schemas, nor pandas
    or matplotlib."""
    import multiprocessing

    # the replay runs in a fresh interpreter (one thread, no pool): only fork itself decides
    # there, not the threads this test process may hold from earlier tests
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork here: the recording is written inline")
    from conftest import SCENARIOS

    out = tmp_path / "A.mcap"
    code = _cli(
        "replay", "--db", str(database.path), "--scenario", str(SCENARIOS / "A.toml"),
        "--vision", "analytic", "--max-time", "2", "--out", str(out),
    )  # fmt: skip
    assert _loaded_after(code, (*RECORDING, "pandas", "matplotlib")) == []
    from vortexnav.io.reader import Recording

    with Recording(out) as rec:
        assert len(rec.control_frame()) > 0


def test_an_image_replay_loads_no_pandas_or_matplotlib(orb_db, small_teach, tmp_path):
    """A short rendered replay with an ORB database (the image front-end, which decodes the key
    images): the parent never imports pandas or matplotlib, nor the recording reader that
    would bring pandas in."""
    scn = tmp_path / "small.toml"
    world = (small_teach.parent / "small.toml").as_posix()
    scn.write_text(f'name = "small"\ndescription = "no obstacle"\nworld = "{world}"\n')
    code = _cli(
        "replay", "--db", str(orb_db.path), "--scenario", str(scn), "--switch-rule", "robust",
        "--max-time", "1", "--out", str(tmp_path / "i.mcap"),
    )  # fmt: skip
    loaded = _loaded_after(code, ("pandas", "matplotlib", "vortexnav.io.reader", "cv2"))
    assert "cv2" in loaded  # the image front-end ran
    assert [m for m in loaded if m.split(".")[0] != "cv2"] == []
    assert (tmp_path / "i.mcap").is_file()


def test_the_choices_are_the_registries_names_in_order():
    from vortexnav.nav.choices import PRIMARY_TASK_SUMMARIES, SWITCH_RULE_SUMMARIES
    from vortexnav.nav.primary import PRIMARY_TASKS
    from vortexnav.nav.switching import SWITCH_RULES

    assert list(SWITCH_RULES) == list(SWITCH_RULE_SUMMARIES)
    from vortexnav.nav.avoidance import AVOIDANCE
    from vortexnav.nav.choices import AVOIDANCE_NAMES

    assert list(AVOIDANCE) == list(AVOIDANCE_NAMES)
    assert list(PRIMARY_TASKS) == list(PRIMARY_TASK_SUMMARIES)
    assert all(SWITCH_RULES[k].summary == v for k, v in SWITCH_RULE_SUMMARIES.items())
    assert all(PRIMARY_TASKS[k].summary == v for k, v in PRIMARY_TASK_SUMMARIES.items())


def test_the_summaries_quote_their_modules_constants():
    """A summary is plain text; the numbers it states are the constants of the rule or task."""
    from vortexnav.nav import primary as P
    from vortexnav.nav import switching as S
    from vortexnav.nav.choices import PRIMARY_TASK_SUMMARIES, SWITCH_RULE_SUMMARIES

    quoted = {
        "fallback": [f"closer {S.FALLBACK_STEPS} steps"],
        "median": [f"the last {S.MedianRule.MEDIAN_STEPS} steps'"],
        "relocalise": [
            f"key images i{S.RELOC_WINDOW[0]:+d}..i{S.RELOC_WINDOW[1]:+d} ",
            f"for {S.RELOC_STUCK_S:g} s ",
        ],
        "robust": [f"a rise of {S.ROBUST_RISE_PX:g} px"],
    }
    for name, parts in quoted.items():
        for part in parts:
            assert part in SWITCH_RULE_SUMMARIES[name], (name, part)
    assert f"(k = {P.LATERAL_GAIN:g})" in PRIMARY_TASK_SUMMARIES["lateral"]


def test_the_cli_offers_the_registries_names():
    from vortexnav.cli.main import cli
    from vortexnav.io.source import ROLES
    from vortexnav.nav.logger import LOG_LEVELS
    from vortexnav.nav.platform import VISION_MODES
    from vortexnav.nav.primary import PRIMARY_TASKS
    from vortexnav.nav.switching import SWITCH_RULES

    params = {p.name: p for p in cli.commands["replay"].params}
    assert list(params["switch_rule"].type.choices) == list(SWITCH_RULES)
    assert list(params["primary"].type.choices) == list(PRIMARY_TASKS)
    assert list(params["vision"].type.choices) == list(VISION_MODES)
    assert list(params["log_level"].type.choices) == list(LOG_LEVELS)
    assert {f"{role}_topic" for role in ROLES} <= set(params)
    from vortexnav.nav.choices import RENDERERS
    from vortexnav.world.specs import RENDERERS as WORLD_RENDERERS

    assert RENDERERS == WORLD_RENDERERS  # the world package cannot import nav's (a cycle)
    for command in ("replay", "teach", "sweep"):
        options = {p.name: p for p in cli.commands[command].params}
        assert list(options["renderer"].type.choices) == list(WORLD_RENDERERS), command
