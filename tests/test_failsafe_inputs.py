"""The error contract over the contents of recordings and databases.

Each bad case runs one command line through the real click application and asserts: exit code
2, exactly one stderr line, starting with ``Error:`` and naming the culprit (the file and the
topic or field), no traceback, nothing left in the output folder (not even a temporary one)
and no input changed. The inputs are made from a short teach recording: ROS 2 bags rewritten
message by message (calibration, odometry, stamps, frames) and databases with valid checksums
over bad content (keypoints, descriptors, poses, camera, paths). Every validator also gets a
valid input that still works, so no check is vacuous.
"""

from __future__ import annotations

import math
import os
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from contract_corpus import (
    SCENARIO_A,
    WORLD,
    Case,
    edit_native_topic,
    rewrite_mcap,
    rewrite_ros2_bag,
    snapshot,
    write_database,
    write_image_database,
)
from ros2_bag import write_ros2_bag

from vortexnav.cli.main import cli

IMAGE, INFO, ODOM = "/camera/color/image_raw", "/camera/color/camera_info", "/odom"


# ------------------------------------------------------------------ bags, message by message


def _bag(name: str, edit, raw: bool = False):
    """A copy of the module's bag (``raw``: its raw-image twin) edited by ``edit``."""
    return lambda e: rewrite_ros2_bag(e["raw_bag" if raw else "bag"], e["root"] / name, edit)


def _on(topic: str, change):
    """An edit that applies ``change(msg)`` to the messages of ``topic``."""

    def edit(t, msg, log_time):
        if t == topic:
            change(msg)
        return msg, log_time

    return edit


def _set(**values):
    return lambda msg: [setattr(msg, k, v) for k, v in values.items()]


def _stamps(fn):
    """Image header stamps mapped by ``fn`` (ns -> ns); log times untouched."""

    def change(msg):
        st = msg.header.stamp
        st.sec, st.nanosec = divmod(fn(st.sec * 1_000_000_000 + st.nanosec), 1_000_000_000)

    return change


def _odom_x(value):
    return lambda msg: setattr(msg.pose.pose.position, "x", value)


def _nan_quaternion(msg):
    msg.pose.pose.orientation.w = math.nan


def _tf_nan(msg):
    for tf in msg.transforms:
        tf.transform.translation.x = math.nan


def build_orb(rec_fn):
    return lambda e: ["build-db", rec_fn(e), "--features", "orb", "--out", e["out"] / "db"]


def open_loop(rec_fn, db: str = "orb_db"):
    return lambda e: [
        "replay",
        "--db",
        e[db],
        "--from-recording",
        rec_fn(e),
        "--out",
        e["out"] / "r.mcap",
    ]


def _native(name: str, topic: str, change):
    """The module's short vortexnav teach with the messages of ``topic`` changed (made once)."""

    def make(e):
        path = e["root"] / name
        return path if path.exists() else edit_native_topic(e["short"], path, topic, change)

    return make


def _zero_k_native(msg):
    del msg.K[:]
    msg.K.extend([0.0] * 9)


def _nan_x_native(msg):
    msg.pose.position.x = math.nan


_native_zero_k = _native("native-zero-k.mcap", "/camera/calibration", _zero_k_native)
_native_nan_pose = _native("native-nan-pose.mcap", "/robot/pose", _nan_x_native)


def _zero_k(msg):
    msg.k = [0.0] * 9


# ------------------------------------------------------------------ databases


def _db(name, edit):
    return lambda e: write_database(e["db"], e["root"] / name, edit)


def _orb(name, keypoints=lambda kps: kps, edit=lambda c: None):
    return lambda e: write_image_database(e["orb_db"], e["root"] / name, keypoints, edit)


def _kps(fn):
    """Every key image's Keypoints mapped by ``fn(uv (n, 2), descriptors (n, d))``."""
    from vortexnav.vision.features import Keypoints

    return lambda kps: [Keypoints(*fn(k.uv_px.copy(), k.descriptors.copy())) for k in kps]


def _features_outside(e):
    """A database whose features_file is a valid keypoint file beside its folder."""
    d = write_database(
        e["orb_db"],
        e["root"] / "db-outside",
        lambda c: c.update(features_file="../outside-features.bin"),
    )
    shutil.move(d / "features.bin", e["root"] / "outside-features.bin")
    return d


def _features_link(e):
    d = e["root"] / "db-link"
    shutil.copytree(e["orb_db"], d)
    outside = e["root"] / "linked-features.bin"
    shutil.move(d / "features.bin", outside)
    os.symlink(outside, d / "features.bin")
    return d


def _key(n, **values):
    return lambda c: c["keys"][n].update(values)


def _camera(**values):
    return lambda c: c["camera"].update(values)


def _detector(**values):
    return lambda c: c["vision"]["detector"].update(values)


def _image_out(c):
    old = c["keys"][0]["image_file"]
    c["keys"][0]["image_file"] = "../key_000.jpg"
    c["images_sha256"]["../key_000.jpg"] = c["images_sha256"].pop(old)


def replay_db(db_fn, *extra):
    return lambda e: [
        "replay",
        "--db",
        db_fn(e),
        "--scenario",
        e["scen"],
        "--out",
        e["out"] / "r.mcap",
        "--max-time",
        "0.1",
        *extra,
    ]


def const(*parts):
    return lambda e: parts


MOVING = WORLD.parent.parent / "scenarios" / "moving" / "crossing.toml"


def moving_replay(name: str, old: str, new: str):
    """``replay`` in the shipped crossing scenario with ``old`` replaced by ``new`` in its text
    (written as ``name`` beside the corpus' world)."""

    def build(e):
        text = MOVING.read_text().replace("../../worlds/paper.toml", "world.toml")
        assert old in text, old
        (e["root"] / name).write_text(text.replace(old, new, 1))
        args = replay_db(lambda e: e["db"])(e)
        args[args.index("--scenario") + 1] = e["root"] / name
        return args

    return build


def _moving_case(label: str, old: str, new: str, field: str) -> Case:
    name = "moving-" + "".join(c if c.isalnum() else "-" for c in label) + ".toml"
    return Case(f"moving scenario: {label}", moving_replay(name, old, new), const(name, field))


MOVING_CASES = [
    _moving_case("unknown motion key", "speed_mps = 1", "speed = 1", "obstacles[0].speed"),
    _moving_case("negative speed", "speed_mps = 1", "speed_mps = -1", "obstacles[0].speed_mps"),
    _moving_case("zero speed", "speed_mps = 1", "speed_mps = 0", "obstacles[0].speed_mps"),
    _moving_case("NaN speed", "speed_mps = 1", "speed_mps = nan", "obstacles[0].speed_mps"),
    _moving_case("speed as text", "speed_mps = 1", 'speed_mps = "1"', "obstacles[0].speed_mps"),
    _moving_case(
        "one speed per leg, too many",
        "speed_mps = 1",
        "speed_mps = [1.0, 2.0]",
        "obstacles[0].speed_mps",
    ),
    _moving_case(
        "inf in a per-leg speed", "speed_mps = 1", "speed_mps = [inf]", "obstacles[0].speed_mps[0]"
    ),
    _moving_case(
        "waypoint with NaN", "waypoints = [[", "waypoints = [[nan, 0.0], [", "waypoints[0][0]"
    ),
    _moving_case("waypoints empty", "waypoints = [[7.433, 7.278]]", "waypoints = []", "waypoints"),
    _moving_case("unknown end", "speed_mps = 1", 'speed_mps = 1\nend = "bounce"', "end"),
    _moving_case(
        "velocity beside waypoints",
        "speed_mps = 1",
        "speed_mps = 1\nvelocity_mps = [1.0, 0.0]",
        "obstacles[0].waypoints",
    ),
    _moving_case(
        "velocity of 3 numbers",
        "waypoints = [[7.433, 7.278]]\nspeed_mps = 1",
        "velocity_mps = [1.0, 0.0, 0.0]",
        "obstacles[0].velocity_mps",
    ),
    _moving_case(
        "infinite velocity",
        "waypoints = [[7.433, 7.278]]\nspeed_mps = 1",
        "velocity_mps = [inf, 0.0]",
        "obstacles[0].velocity_mps[0]",
    ),
    _moving_case(
        "negative trigger distance",
        "trigger_distance_m = 10.43",
        "trigger_distance_m = -1.0",
        "obstacles[0].trigger_distance_m",
    ),
    _moving_case(
        "trigger distance as text",
        "trigger_distance_m = 10.43",
        'trigger_distance_m = "near"',
        "obstacles[0].trigger_distance_m",
    ),
    _moving_case(
        "trigger without a motion",
        "waypoints = [[7.433, 7.278]]\nspeed_mps = 1\n",
        "",
        "obstacles[0].trigger_distance_m",
    ),
]


CASES: list[Case] = [
    *MOVING_CASES,
    # --- bags: calibration
    Case(
        "bag camera_info K all zeros",
        build_orb(_bag("zero-k.mcap", _on(INFO, _zero_k))),
        const("zero-k.mcap", INFO, "k[0] (fx)"),
    ),
    Case(
        "bag camera_info principal point outside the image",
        build_orb(_bag("cx.mcap", _on(INFO, lambda m: setattr(m, "k", [*m.k[:2], 1e9, *m.k[3:]])))),
        const("cx.mcap", INFO, "k[2] (cx)"),
    ),
    Case(
        "bag camera_info 640x480 over 320x240 compressed frames",
        build_orb(_bag("big-info.mcap", _on(INFO, _set(width=640, height=480)))),
        const("big-info.mcap", IMAGE, "640x480"),
    ),
    Case(
        "bag camera_info 640x480 over 320x240 raw frames",
        build_orb(_bag("big-info-raw.mcap", _on(INFO, _set(width=640, height=480)), raw=True)),
        const("big-info-raw.mcap", IMAGE, "640x480"),
    ),
    Case(
        "native teach calibration K all zeros (ideal build-db)",
        lambda e: ["build-db", _native_zero_k(e), "--out", e["out"] / "db"],
        const("native-zero-k.mcap", "/camera/calibration", "K[0] (fx)"),
    ),
    Case(
        "native teach calibration K all zeros (open loop)",
        open_loop(_native_zero_k, db="db"),
        const("native-zero-k.mcap", "/camera/calibration", "K[0] (fx)"),
    ),
    Case(
        "native teach pose NaN (ideal build-db)",
        lambda e: ["build-db", _native_nan_pose(e), "--out", e["out"] / "db"],
        const("native-nan-pose.mcap", "/robot/pose", "pose x"),
    ),
    Case(
        "native teach pose NaN (open loop)",
        open_loop(_native_nan_pose, db="db"),
        const("native-nan-pose.mcap", "/robot/pose", "position.x"),
    ),
    # --- bags: odometry
    Case(
        "bag odometry NaN",
        build_orb(_bag("nan-odom.mcap", _on(ODOM, _odom_x(math.nan)))),
        const("nan-odom.mcap", ODOM, "position.x"),
    ),
    Case(
        "bag odometry beyond any map (1e300 m)",
        build_orb(_bag("far-odom.mcap", _on(ODOM, _odom_x(1e300)))),
        const("far-odom.mcap", ODOM, "position.x"),
    ),
    Case(
        "bag odometry orientation NaN",
        build_orb(_bag("nan-yaw.mcap", _on(ODOM, _nan_quaternion))),
        const("nan-yaw.mcap", ODOM, "orientation"),
    ),
    Case(
        "bag odometry stamps all equal",
        build_orb(_bag("odom-equal.mcap", _on(ODOM, _stamps(lambda t: 1_700_000_000_000_000_005)))),
        const("odom-equal.mcap", ODOM, "repeats"),
    ),
    Case(
        "bag transform NaN (open loop)",
        open_loop(_bag("tf-nan.mcap", _on("/tf", _tf_nan))),
        const("tf-nan.mcap", "/tf", "not finite"),
    ),
    Case(
        "bag odometry NaN (open loop)",
        open_loop(_bag("nan-odom-ol.mcap", _on(ODOM, _odom_x(math.nan)))),
        const("nan-odom-ol.mcap", ODOM, "position.x"),
    ),
    # --- bags: image stamps and frames
    Case(
        "bag image stamps reversed",
        build_orb(
            _bag("reversed.mcap", _on(IMAGE, _stamps(lambda t: 3_400_000_010_000_000_000 - t)))
        ),
        const("reversed.mcap", IMAGE, "goes back"),
    ),
    Case(
        "bag image stamps all equal",
        build_orb(_bag("equal.mcap", _on(IMAGE, _stamps(lambda t: 1_700_000_000_000_000_005)))),
        const("equal.mcap", IMAGE, "repeats"),
    ),
    Case(
        "bag frames not decodable",
        build_orb(_bag("garbage.mcap", _on(IMAGE, _set(data=b"\x00" * 10)))),
        const("garbage.mcap", IMAGE, "not a decodable image"),
    ),
    Case(
        "bag frames not decodable (open loop)",
        open_loop(_bag("garbage-ol.mcap", _on(IMAGE, _set(data=b"\x00" * 10)))),
        const("garbage-ol.mcap", IMAGE, "not a decodable image"),
    ),
    # --- databases: keypoint file
    Case(
        "database descriptors of another size",
        replay_db(_orb("db-dim", _kps(lambda uv, d: (uv, d[:, :16].copy())))),
        const("db-dim", "features.bin", "descriptors"),
    ),
    Case(
        "database descriptors of another dtype",
        replay_db(_orb("db-dtype", _kps(lambda uv, d: (uv, d.astype(np.float32))))),
        const("db-dtype", "features.bin", "descriptors"),
    ),
    Case(
        "database every keypoint NaN",
        replay_db(_orb("db-nan-kp", _kps(lambda uv, d: (np.full_like(uv, np.nan), d)))),
        const("db-nan-kp", "features.bin", "keypoint 0"),
    ),
    Case(
        "database keypoints outside the image",
        replay_db(_orb("db-far-kp", _kps(lambda uv, d: (uv + 1e4, d)))),
        const("db-far-kp", "features.bin", "keypoint 0"),
    ),
    Case(
        "database features_file outside its folder",
        replay_db(_features_outside),
        const("db-outside", "database.json", "features_file"),
    ),
    Case(
        "database features_file a link out of its folder",
        replay_db(_features_link),
        const("db-link", "database.json", "features_file"),
    ),
    Case(
        "database detector setting of the wrong type",
        replay_db(_orb("db-nfeat", edit=_detector(n_features="500"))),
        const("db-nfeat", "database.json", "vision.detector.n_features"),
    ),
    Case(
        "database detector of another front-end",
        replay_db(_orb("db-kind", edit=_detector(kind="sift"))),
        const("db-kind", "database.json", "vision.detector.kind"),
    ),
    Case(
        "database matcher setting unknown",
        replay_db(_orb("db-matcher", edit=lambda c: c["vision"]["matcher"].update(ratoi=0.8))),
        const("db-matcher", "database.json", "vision.matcher.ratoi"),
    ),
    # --- databases: database.json fields
    Case(
        "database key pose 1e300",
        replay_db(_db("db-far-pose", lambda c: c["keys"][1]["pose"].__setitem__(0, 1e300))),
        const("db-far-pose", "database.json", "keys[1].pose[0]"),
    ),
    Case(
        "database key pose true",
        replay_db(_db("db-pose-true", _key(1, pose=True))),
        const("db-pose-true", "database.json", "keys[1].pose"),
    ),
    Case(
        "database key pose with a bool",
        replay_db(_db("db-pose-bool", _key(1, pose=[True, 0.0, 0.0]))),
        const("db-pose-bool", "database.json", "keys[1].pose[0]"),
    ),
    Case(
        "database camera.cy = 2**63",
        replay_db(_db("db-cy", _camera(cy=2**63))),
        const("db-cy", "database.json", "camera.cy"),
    ),
    Case(
        "database camera.width not an integer",
        replay_db(_db("db-width", _camera(width=320.0))),
        const("db-width", "database.json", "camera.width"),
    ),
    Case(
        "database camera.fx zero",
        replay_db(_db("db-fx", _camera(fx=0))),
        const("db-fx", "database.json", "camera.fx"),
    ),
    Case(
        "database unknown top-level key",
        replay_db(_db("db-top", lambda c: c.update(extra=1))),
        const("db-top", "database.json", "extra"),
    ),
    Case(
        "database unknown key-image key",
        replay_db(_db("db-poze", _key(0, poze=[0.0, 0.0, 0.0]))),
        const("db-poze", "database.json", "keys[0].poze"),
    ),
    Case(
        "database ideal feature outside the image",
        replay_db(_db("db-uv", lambda c: c["keys"][0]["uv_px"].__setitem__(0, [1e6, 0.0]))),
        const("db-uv", "database.json", "keys[0].uv_px[0]"),
    ),
    Case(
        "database feature id a bool",
        replay_db(_db("db-id", lambda c: c["keys"][0]["ids"].__setitem__(0, True))),
        const("db-id", "database.json", "keys[0].ids[0]"),
    ),
    Case(
        "database key time negative",
        replay_db(_db("db-t", _key(0, t_ns=-1))),
        const("db-t", "database.json", "keys[0].t_ns"),
    ),
    Case(
        "database key image name leads out of the folder",
        replay_db(_db("db-img", _image_out)),
        const("db-img", "database.json", "images_sha256"),
    ),
    Case(
        "database rule not a number",
        replay_db(_db("db-rule", lambda c: c["rule"].update(spacing_m="1.875"))),
        const("db-rule", "database.json", "rule.spacing_m"),
    ),
    Case(
        "database source digest malformed",
        replay_db(_db("db-sha", lambda c: c.update(source_sha256="abc"))),
        const("db-sha", "database.json", "source_sha256"),
    ),
    # --- a database the command cannot use
    Case(
        "replay --primary lateral on a version-2 ORB database (no tracks)",
        replay_db(lambda e: e["orb_db_v2"], "--primary", "lateral"),
        const("orb-db-v2", "lateral", "feature tracks", "rebuild", "build-db"),
    ),
    Case(
        "replay --primary lateral on a version-2 ORB database (open loop)",
        lambda e: [*open_loop(lambda e: e["bag"], "orb_db_v2")(e), "--primary", "lateral"],
        const("orb-db-v2", "lateral", "feature tracks", "rebuild", "build-db"),
    ),
]


@pytest.fixture(scope="module")
def env(teach_mcap, database, tmp_path_factory):
    from vortexnav.pipeline.build_db import build_database

    root = tmp_path_factory.mktemp("failsafe")
    short = rewrite_mcap(teach_mcap, root / "short.mcap", max_t_ns=1_000_000_000)
    bag = write_ros2_bag(short, root / "bag.mcap")
    raw_bag = write_ros2_bag(short, root / "raw-bag.mcap", raw_images=True)
    orb_db = build_database(bag, root / "orb-db", features="orb")
    # the same database as version 2 wrote it: no tracks
    orb_db_v2 = write_database(
        orb_db.path, root / "orb-db-v2", lambda c: (c.pop("tracks"), c.update(version=2))
    )
    (orb_db_v2 / "tracks.bin").unlink()
    world = root / "world.toml"
    shutil.copy(WORLD, world)
    scen = root / "A.toml"
    scen.write_text(SCENARIO_A.read_text().replace("../worlds/paper.toml", world.as_posix()))
    out = root / "out"
    out.mkdir()
    return {
        "root": root,
        "out": out,
        "short": short,
        "bag": bag,
        "raw_bag": raw_bag,
        "orb_db": orb_db.path,
        "orb_db_v2": orb_db_v2,
        "db": database.path,
        "teach": teach_mcap,
        "scen": scen,
    }


def _run(env, args):
    watched = [env["root"], env["teach"].parent, env["db"]]
    before = snapshot(*watched)
    res = CliRunner().invoke(cli, [str(a) for a in args])
    after = snapshot(*watched)
    return res, before, after


@pytest.mark.parametrize("index", range(len(CASES)), ids=[c.klass for c in CASES])
def test_bad_content_fails_well(env, index):
    case = CASES[index]
    args = case.args(env)
    res, before, after = _run(env, args)
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 2, (args, res.output, res.exception)
    assert len(lines) == 1 and lines[0].startswith("Error: "), res.stderr
    assert "Traceback" not in res.output
    for part in case.names(env):
        assert part in lines[0], (part, lines[0])
    assert list(env["out"].iterdir()) == []
    assert after == before, sorted(set(after.items()) ^ set(before.items()))


# ------------------------------------------------------------------ valid inputs still work


def _ok(env, args, made: str):
    res = CliRunner().invoke(cli, [str(a) for a in args])
    assert res.exit_code == 0, (args, res.output, res.exception)
    target = env["out"] / made
    assert target.exists()
    return target


@pytest.fixture
def clean_out(env):
    yield env
    for p in env["out"].iterdir():
        shutil.rmtree(p) if p.is_dir() else p.unlink()


@pytest.mark.parametrize("bag", ["bag", "raw_bag"])
def test_a_valid_bag_builds_a_database(clean_out, bag):
    from vortexnav.database.store import load_database

    e = clean_out
    db = _ok(e, ["build-db", e[bag], "--features", "orb", "--out", e["out"] / "db"], "db")
    assert load_database(db).n_keys >= 2
    assert not [p for p in e["out"].iterdir() if p.name.startswith(".")]


def test_a_valid_native_teach_builds_an_ideal_database(clean_out):
    e = clean_out
    _ok(e, ["build-db", e["short"], "--out", e["out"] / "db"], "db")


def test_valid_databases_replay(clean_out):
    e = clean_out
    _ok(e, replay_db(lambda e: e["db"])(e), "r.mcap")
    (e["out"] / "r.mcap").unlink()
    _ok(e, replay_db(lambda e: e["orb_db"])(e), "r.mcap")
    (e["out"] / "r.mcap").unlink()
    _ok(e, replay_db(lambda e: e["db"], "--primary", "lateral")(e), "r.mcap")


def test_the_open_loop_replays_valid_recordings(clean_out):
    e = clean_out
    _ok(e, open_loop(lambda e: e["bag"])(e), "r.mcap")
    (e["out"] / "r.mcap").unlink()
    _ok(e, open_loop(lambda e: e["short"], db="db")(e), "r.mcap")


def test_values_at_their_bounds_load(env, tmp_path):
    """The loader's bounds are the format's own: a yaw of 2 pi, the principal point on the
    image's edge, a feature on its corner, keypoints on the border, a database.json without
    the optional ``frontend`` keys, all load."""
    from vortexnav.database.store import load_database

    def edges(c):
        c["keys"][0]["pose"][2] = 2 * math.pi
        c["keys"][1]["pose"][:2] = [-1e7, 1e7]
        c["camera"].update(cx=320, cy=0.0)
        c["keys"][0]["uv_px"][0] = [320, 240]
        c["keys"][0]["XY"][0] = [-100, 100.0]
        c.pop("frontend")
        for k in c["keys"]:
            k.pop("frontend")

    db = load_database(write_database(env["db"], tmp_path / "edges", edges))
    assert db.keys[0].pose[2] == 2 * math.pi and db.camera["cx"] == 320

    def border(uv, d):
        uv[0], uv[1] = (0.0, 0.0), (320.0, 240.0)
        return uv, d

    orb = load_database(write_image_database(env["orb_db"], tmp_path / "border", _kps(border)))
    assert orb.keys[0].uv_px[1].tolist() == [320.0, 240.0]


def test_a_database_is_checked_before_it_is_published(env, tmp_path, monkeypatch):
    """build-db loads and checks the database in its temporary folder; one that fails (here
    a check made to fail) is an error naming the recording, and nothing is published."""
    import vortexnav.database.check as check
    from vortexnav.errors import RecordingError
    from vortexnav.pipeline.build_db import build_database

    def failing(f, value):
        raise f.fail("camera.fx", "made to fail")

    monkeypatch.setattr(check, "check_camera", failing)
    out = tmp_path / "out"
    with pytest.raises(RecordingError) as err:
        build_database(env["short"], out / "db")
    msg = str(err.value)
    assert msg.startswith(f"{env['short']}: ") and f"{out / 'db' / 'database.json'}" in msg
    assert ".partial" not in msg
    assert not out.exists() or list(out.iterdir()) == []


def test_the_library_raises_the_projects_errors(env):
    """The same refusals without the CLI: each is a VortexnavError and its builtin."""
    from vortexnav.database.store import load_database
    from vortexnav.errors import DatabaseError, ParameterError
    from vortexnav.nav.primary import make_primary
    from vortexnav.params import Params
    from vortexnav.vision.features import DetectorSpec
    from vortexnav.vision.match import MatchSpec

    with pytest.raises(DatabaseError, match="feature tracks"):
        make_primary("lateral", load_database(env["orb_db_v2"]), Params())
    with pytest.raises(ParameterError, match="primary must be one of"):
        make_primary("nope", None, Params())
    with pytest.raises(ParameterError, match="orb_levels"):
        DetectorSpec(orb_levels=0)
    with pytest.raises(ParameterError, match="n_features"):
        DetectorSpec(n_features=True)
    with pytest.raises(ParameterError, match="confidence"):
        MatchSpec(confidence=1.0)
    with pytest.raises(ParameterError, match="refine_max_px"):
        MatchSpec(refine_max_px=math.inf)
    assert DetectorSpec().to_dict()["n_features"] == 500 and MatchSpec().ratio == 0.8
