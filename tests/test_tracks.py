"""Feature tracks and landmarks of image databases (version 3), the robust resection, and the
lateral primary task on an image database."""

from __future__ import annotations

import hashlib
import json
import math
import shutil

import cv2
import numpy as np
import pytest

from vortexnav.core.lateral import abscissae, robust_resect
from vortexnav.errors import DatabaseError
from vortexnav.vision import tracks as tr
from vortexnav.vision.features import Detector, DetectorSpec
from vortexnav.vision.frontend import Intrinsics
from vortexnav.vision.match import Matcher, MatchSpec
from vortexnav.world.textures import poster_texture

INTR = Intrinsics(320, 240, 134.3, 134.3, 159.5, 119.5)
DELTA = 0.7


# ------------------------------------------------------------------------------ chains


def test_chain_joins_links_and_drops_a_set_with_two_keypoints_of_one_key() -> None:
    """Key 0 kp 1 - key 1 kp 0 - key 2 kp 3 is one track; key 0 kp 2 - key 1 kp 1 and key 0
    kp 2 - key 2 kp 0 another (linked through key 0 only); key 0 kp 0 - key 1 kp 2 - key 2
    kp 1 - key 0 kp 3 holds two keypoints of key 0: dropped whole."""
    links = [
        (0, 1, np.array([1, 2, 0]), np.array([0, 1, 2])),
        (1, 2, np.array([0, 2]), np.array([3, 1])),
        (0, 2, np.array([2, 3]), np.array([0, 1])),
    ]
    sets, dropped = tr.chain([4, 3, 4], links)
    assert dropped == 1
    assert sets == [[(0, 1), (1, 0), (2, 3)], [(0, 2), (1, 1), (2, 0)]]
    assert tr.chain([4, 3, 4], links[::-1]) == (sets, dropped)  # order of the links: same


def _image(seed: int) -> np.ndarray:
    img = np.full((240, 320, 3), 128, np.uint8)
    for i in range(3):
        tex = cv2.resize(poster_texture((seed, i), 128, 24), (90, 90), interpolation=cv2.INTER_AREA)
        img[70:160, 20 + 100 * i : 110 + 100 * i] = tex
    return img


def test_linked_keypoints_are_the_same_scene_point() -> None:
    """Key images made by shifting one picture by known offsets: every track's observations
    sit where the shifts put the same scene point (within the keypoints' own grid, 1.5 px),
    and most keypoints of the first image are in a track."""
    base = _image(3)
    shifts = [(0.0, 0.0), (6.0, 1.0), (13.0, -1.0), (19.0, 2.0)]
    det = Detector(DetectorSpec())
    images, kps = [], []
    for dx, dy in shifts:
        m = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
        img = cv2.warpAffine(base, m, (320, 240), borderValue=(128, 128, 128))
        images.append(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
        kps.append(det.detect(img))
    links = tr.key_links(kps, images, Matcher(MatchSpec()), tr.NEIGHBOURS)
    sets, _ = tr.chain([len(k) for k in kps], [link[:4] for link in links])
    assert len(sets) >= 0.5 * len(kps[0]) and max(len(s) for s in sets) == 4
    spread = []
    for obs in sets:
        scene = np.array([np.asarray(kps[k].uv_px[i]) - shifts[k] for k, i in obs])
        spread.append(np.ptp(scene, axis=0).max())
    assert np.mean(np.array(spread) <= 2.0) >= 0.95 and max(spread) <= 4.0


# ------------------------------------------------------------------------- triangulation


@pytest.mark.parametrize("seed", range(5))
def test_triangulate_track_recovers_a_known_point(seed) -> None:
    """Exact projections of a 3-D point into 2-4 views (each with its own pan and a camera
    mount ahead of R and above it) give the point back, no reprojection error and the span of
    the bearings as parallax."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 5))
    poses = np.column_stack([np.arange(m) * 1.9, rng.normal(0, 0.3, m), rng.normal(0, 0.1, m)])
    mounts = [tr.Mount(0.7, 0.05, 0.8, float(rng.uniform(-0.3, 0.3))) for _ in range(m)]
    point = np.array([rng.uniform(8, 14), rng.uniform(-6, 6), rng.uniform(0.2, 2.0)])
    XY, beta = [], []
    for q, mt in zip(poses, mounts, strict=True):
        c = q[:2] + np.array(
            [
                mt.forward * math.cos(q[2]) - mt.left * math.sin(q[2]),
                mt.forward * math.sin(q[2]) + mt.left * math.cos(q[2]),
            ]
        )
        yaw = q[2] + mt.phi
        d = point[:2] - c
        zc = d @ [math.cos(yaw), math.sin(yaw)]
        xc = d @ [math.sin(yaw), -math.cos(yaw)]
        XY.append([xc / zc, (mt.up - point[2]) / zc])
        beta.append(yaw - math.atan(xc / zc))
    p, err_px, parallax = tr.triangulate_track(poses, mounts, np.array(XY), INTR.fx, INTR.fy)
    assert np.allclose(p, point, atol=1e-9) and err_px < 1e-6
    assert parallax == pytest.approx(np.ptp(beta), abs=1e-12)
    behind = np.array(XY) * [-1.0, 1.0]  # the mirrored bearings cross behind the cameras
    assert tr.triangulate_track(poses, mounts, behind, INTR.fx, INTR.fy) is None or m > 2


# ------------------------------------------------------------------------- the tracks file


def _tracks(n_tracks=5, n_keys=4, n_kp=20, seed=0) -> tr.Tracks:
    rng = np.random.default_rng(seed)
    obs_k, obs_i, off = [], [], [0]
    for t in range(n_tracks):
        keys = np.sort(rng.choice(n_keys, int(rng.integers(2, n_keys + 1)), replace=False))
        obs_k += keys.tolist()
        obs_i += [t] * len(keys)  # keypoint t of each key: no keypoint in two tracks
        off.append(len(obs_k))
    return tr.Tracks(
        np.arange(n_tracks, dtype=np.int64) * 3,
        np.array(off, dtype=np.int64),
        np.array(obs_k, dtype=np.int64),
        np.array(obs_i, dtype=np.int64),
        rng.normal(0, 10, (n_tracks, 3)),
        rng.uniform(0, 2, n_tracks),
        rng.uniform(0.02, 0.2, n_tracks),
    )


def test_tracks_file_round_trip_and_damage() -> None:
    t = _tracks()
    back = tr.decode(tr.encode(t))
    for name in ("ids", "offsets", "obs_key", "obs_keypoint", "position"):
        assert np.array_equal(getattr(back, name), getattr(t, name))
    assert np.array_equal(back.n_views, np.diff(t.offsets))
    assert tr.encode(back) == tr.encode(t)
    blob = bytearray(tr.encode(t))
    blob[20] ^= 0xFF
    with pytest.raises(DatabaseError, match="checksum"):
        tr.decode(bytes(blob))
    with pytest.raises(DatabaseError, match="not a vortexnav tracks file"):
        tr.decode(b"VXNFEAT1" + bytes(60))
    body = tr.encode(t)[:-32] + b"\0" * 8  # one word too many, with a valid trailer
    with pytest.raises(DatabaseError, match="bytes of arrays"):
        tr.decode(body + hashlib.sha256(body).digest())


def test_keypoint_tracks_and_landmarks_look_up_by_id() -> None:
    t = _tracks()
    for k in range(4):
        table = t.keypoint_tracks(k, 20)
        for row in np.flatnonzero(t.obs_key == k):
            track = np.searchsorted(t.offsets, row, side="right") - 1
            assert table[t.obs_keypoint[row]] == t.ids[track]
        assert (table[len(t) :] == -1).all()
    assert np.array_equal(t.landmarks(t.ids[[3, 0]]), t.position[[3, 0]])


# ------------------------------------------------------------------------ robust resection


def _resection_scene(rng, n=60, outliers=0.3, noise=0.002):
    """Points 3-20 m ahead of a robot near the origin, their abscissae (noisy), a fraction of
    them replaced by wrong ones (uniform over the image)."""
    truth = np.array([rng.uniform(-1, 1), rng.uniform(-1.5, 1.5), rng.uniform(-0.4, 0.4)])
    phi = rng.uniform(-0.4, 0.4)
    yaw = truth[2] + phi
    ang = yaw + rng.uniform(-0.8, 0.8, n)
    r = rng.uniform(3.0, 20.0, n)
    pts = truth[:2] + np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    X = abscissae(pts, truth, phi, DELTA) + rng.normal(0, noise, n)
    bad = rng.choice(n, round(outliers * n), replace=False)
    X[bad] = rng.uniform(-1.2, 1.2, len(bad))
    return pts, X, phi, truth, bad


@pytest.mark.parametrize("seed", range(8))
def test_robust_resection_recovers_the_pose_with_30_percent_outliers(seed) -> None:
    """30 % of the correspondences wrong, 0.27 px of noise on the rest, start at the origin:
    the pose within 10 cm and 0.01 rad, nearly every wrong pair left out; the same seed gives
    the same pose."""
    rng = np.random.default_rng(seed)
    pts, X, phi, truth, bad = _resection_scene(rng)
    thr = 4.0 / INTR.fx
    res = robust_resect(pts, X, phi, np.zeros(3), DELTA, threshold=thr, seed=1)
    assert res.valid and res.reason == ""
    assert np.hypot(*(res.pose[:2] - truth[:2])) < 0.10 and abs(res.pose[2] - truth[2]) < 0.01
    wrong_in = res.inliers[bad] & (np.abs(abscissae(pts[bad], truth, phi, DELTA) - X[bad]) > thr)
    assert wrong_in.sum() == 0
    again = robust_resect(pts, X, phi, np.zeros(3), DELTA, threshold=thr, seed=1)
    assert np.array_equal(again.pose, res.pose)


def test_robust_resection_says_not_valid() -> None:
    """Too few points, every point on one bearing, all correspondences wrong: no pose, and
    the reason."""
    rng = np.random.default_rng(0)
    pts, X, phi, truth, _ = _resection_scene(rng, n=40, outliers=0.0)
    thr = 4.0 / INTR.fx
    few = robust_resect(pts[:5], X[:5], phi, np.zeros(3), DELTA, threshold=thr)
    assert not few.valid and few.reason == "few_points" and few.pose is None
    # points along one line of sight of the true camera: the same abscissa
    c = truth[:2] + DELTA * np.array([math.cos(truth[2]), math.sin(truth[2])])
    ray = c + np.outer(np.linspace(3, 20, 12), [math.cos(truth[2] + phi), math.sin(truth[2] + phi)])
    line = robust_resect(ray, abscissae(ray, truth, phi, DELTA), phi, truth, DELTA, threshold=thr)
    assert not line.valid and line.reason == "degenerate"
    junk = robust_resect(
        pts, rng.uniform(-1.2, 1.2, len(pts)), phi, np.zeros(3), DELTA, threshold=0.2 / INTR.fx
    )
    assert not junk.valid and junk.reason in ("few_inliers", "residual")


# ------------------------- version-3 databases (the small textured world: conftest.py)


def test_version_3_round_trip(orb_db, tmp_path) -> None:
    """An ORB database is version 3 with tracks: the loaded tracks are the file's, valid
    against the key images, of the stated rule, and the recorded camera mount is the teach
    robot's (0.7 m ahead of R, 0.8 m up, pan 0)."""
    from vortexnav.database.check import check_tracks
    from vortexnav.database.store import load_database

    db = load_database(orb_db.path)
    t = db.tracks
    assert db.version == 3 and len(t) >= 100 and db.tracks_info["count"] == len(t)
    assert (tr.TRACKS_FILE in db.tracks_info["file"]) and (orb_db.path / tr.TRACKS_FILE).is_file()
    assert tr.encode(t) == (orb_db.path / tr.TRACKS_FILE).read_bytes()
    check_tracks(orb_db.path / tr.TRACKS_FILE, t, [len(k.uv_px) for k in db.keys])
    assert (t.n_views >= 2).all() and (t.parallax_rad >= tr.MIN_PARALLAX).all()
    assert (t.reprojection_px <= tr.MAX_REPROJECTION_PX).all()
    assert db.tracks_info["key_cameras"][0] == pytest.approx([0.7, 0.0, 0.8, 0.0])
    # every observation's pixel is its keypoint's, and the same keypoint appears once
    for k in db.keys:
        table = t.keypoint_tracks(k.index, len(k.uv_px))
        assert (table >= 0).sum() == (t.obs_key == k.index).sum()
    shutil.copytree(orb_db.path, tmp_path / "copy")
    again = load_database(tmp_path / "copy")
    assert np.array_equal(again.tracks.position, t.position)


def _rewrite_tracks(path, tracks) -> None:
    """Write ``tracks`` as the database's tracks file with valid checksums throughout."""
    from vortexnav.database.store import _canonical

    blob = tr.encode(tracks)
    (path / tr.TRACKS_FILE).write_bytes(blob)
    content = json.loads((path / "database.json").read_text())
    content.pop("content_sha256")
    content["tracks"]["sha256"] = hashlib.sha256(blob).hexdigest()
    content["tracks"]["count"] = len(tracks)
    content["content_sha256"] = hashlib.sha256(_canonical(content)).hexdigest()
    (path / "database.json").write_text(json.dumps(content))


def _edit(t: tr.Tracks, **arrays) -> tr.Tracks:
    fields = {n: getattr(t, n).copy() for n in tr.Tracks.__dataclass_fields__}
    for name, fn in arrays.items():
        fields[name] = fn(fields[name])
    return tr.Tracks(**fields)


def _set(i, value):
    def fn(a):
        a[i] = value
        return a

    return fn


CORRUPT = {
    "ids not increasing": (dict(ids=_set(1, 0)), "not increasing"),
    "key out of range": (dict(obs_key=_set(0, 99)), "key index"),
    "keypoint out of range": (dict(obs_keypoint=_set(0, 10**6)), "keypoint index"),
    "two views of one key": (dict(obs_key=lambda a: _set(1, a[0])(a)), "two observations"),
    "not finite": (dict(position=_set((2, 1), np.nan)), "not finite"),
    "negative error": (dict(reprojection_px=_set(0, -1.0)), "negative"),
    "one view": (dict(offsets=_set(1, 1)), "offsets"),
}


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_the_database_check_refuses_corrupt_tracks(orb_db, tmp_path, case) -> None:
    """A tracks file with a valid checksum but wrong content fails the load with a message
    naming the file and the problem; a damaged file, a missing file, a count that disagrees
    and a v3 image database without its tracks object fail too."""
    from vortexnav.database.store import load_database

    edits, message = CORRUPT[case]
    db = load_database(orb_db.path)
    path = tmp_path / "db"
    shutil.copytree(orb_db.path, path)
    _rewrite_tracks(path, _edit(db.tracks, **edits))
    with pytest.raises(DatabaseError, match=message) as err:
        load_database(path)
    assert tr.TRACKS_FILE in str(err.value)


def test_damaged_or_missing_tracks_are_refused(orb_db, tmp_path) -> None:
    from vortexnav.database.store import _canonical, load_database

    path = tmp_path / "db"
    shutil.copytree(orb_db.path, path)
    blob = bytearray((path / tr.TRACKS_FILE).read_bytes())
    blob[30] ^= 0xFF
    (path / tr.TRACKS_FILE).write_bytes(bytes(blob))
    with pytest.raises(DatabaseError, match="tracks file damaged"):
        load_database(path)
    (path / tr.TRACKS_FILE).unlink()
    with pytest.raises(DatabaseError, match="tracks file missing"):
        load_database(path)
    content = json.loads((orb_db.path / "database.json").read_text())
    content.pop("content_sha256")
    for edit, message in (
        (lambda c: c.pop("tracks"), "tracks: missing"),
        (lambda c: c["tracks"].update(count=1), "tracks.count"),
        (lambda c: c["tracks"]["key_cameras"][0].__setitem__(0, "x"), "key_cameras"),
    ):
        shutil.rmtree(path)
        shutil.copytree(orb_db.path, path)
        c = json.loads(json.dumps(content))
        edit(c)
        c["content_sha256"] = hashlib.sha256(_canonical(c)).hexdigest()
        (path / "database.json").write_text(json.dumps(c))
        with pytest.raises(DatabaseError, match=message):
            load_database(path)


def _as_version_2(src, dst) -> None:
    """A version-2 copy of an image database: no tracks object, no tracks file."""
    from vortexnav.database.store import _canonical

    shutil.copytree(src, dst)
    (dst / tr.TRACKS_FILE).unlink()
    content = json.loads((dst / "database.json").read_text())
    content.pop("content_sha256")
    content.pop("tracks")
    content["version"] = 2
    content["content_sha256"] = hashlib.sha256(_canonical(content)).hexdigest()
    (dst / "database.json").write_text(json.dumps(content))


def test_version_2_image_database_loads_and_lateral_refuses_it(orb_db, small_teach, tmp_path):
    """A version-2 ORB database loads as before (no tracks, the same keypoints); replay with
    --primary lateral on it ends with one 'Error:' line saying to rebuild it."""
    from click.testing import CliRunner

    from vortexnav.cli.main import cli
    from vortexnav.database.store import load_database

    _as_version_2(orb_db.path, tmp_path / "v2")
    v2, v3 = load_database(tmp_path / "v2"), load_database(orb_db.path)
    assert v2.version == 2 and v2.tracks is None and v2.frontend == "orb"
    for a, b in zip(v2.keys, v3.keys, strict=True):
        assert np.array_equal(a.uv_px, b.uv_px) and np.array_equal(a.descriptors, b.descriptors)
    scenario = tmp_path / "small-scenario.toml"
    scenario.write_text(f'world = "{(small_teach.parent / "small.toml").as_posix()}"\n')
    args = ["replay", "--db", str(tmp_path / "v2"), "--scenario", str(scenario)]
    args += ["--primary", "lateral"]
    res = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "r.mcap")])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:")
    assert "feature tracks" in lines[0] and "rebuild" in lines[0] and "build-db" in lines[0]


def _strip(src, dst, topics) -> None:
    """A copy of an MCAP recording without the messages of ``topics``."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f, open(dst, "wb") as g:
        reader = make_reader(f)
        w = Writer(g)
        w.start()
        schema_ids, channel_ids = {}, {}
        for schema, channel, message in reader.iter_messages():
            if channel.topic in topics:
                continue
            if schema.id not in schema_ids:
                schema_ids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channel_ids:
                channel_ids[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schema_ids[schema.id]
                )
            w.add_message(
                channel_ids[channel.id], message.log_time, message.data, message.publish_time
            )
        for record in reader.iter_metadata():
            w.add_metadata(record.name, dict(record.metadata))
        w.finish()


def _blind(obs):
    """The observation with no ideal features and a pose that is not the robot's."""
    from dataclasses import replace

    from vortexnav.nav.types import Pose2D

    return replace(obs, features=None, pose=Pose2D(-123.0, 456.0, 2.5))


def test_no_ground_truth_reaches_build_db_or_the_navigator(orb_db, small_teach, tmp_path):
    """build-db on the teach recording without /camera/features (the simulator's feature
    ids) writes the same database, keypoints and tracks; the navigator with the lateral task
    gives the same commands and /control fields (but the wall-clock match_ms) on the teach
    drive's observations with their ideal features removed and their pose replaced."""
    from vortexnav import Params
    from vortexnav.database.store import DB_FILE, FEATURES_FILE, load_database
    from vortexnav.io.topics import FEATURES
    from vortexnav.nav.image_frontend import ImageFrontEnd
    from vortexnav.nav.navigator import Navigator
    from vortexnav.nav.primary import make_primary
    from vortexnav.nav.recording import RecordingPlatform
    from vortexnav.pipeline.build_db import build_database

    _strip(small_teach, tmp_path / "stripped.mcap", {FEATURES})
    again = build_database(tmp_path / "stripped.mcap", tmp_path / "db", features="orb")
    for name in (FEATURES_FILE, tr.TRACKS_FILE):
        assert (again.path / name).read_bytes() == (orb_db.path / name).read_bytes()
    a, b = (json.loads((p / DB_FILE).read_text()) for p in (orb_db.path, again.path))
    a.pop("source_sha256"), b.pop("source_sha256"), a.pop("content_sha256"), b.pop("content_sha256")
    assert a == b
    db, p = load_database(orb_db.path), Params()
    runs = []
    for see in (lambda o: o, _blind):
        nav = Navigator(db, p, ImageFrontEnd(db), primary=make_primary("lateral", db, p))
        steps = []
        with RecordingPlatform(small_teach) as plat:
            for t_ns in plat.times_ns[:90:3]:
                out = nav.step(see(plat.observe(t_ns)))
                extra = {k: v for k, v in out.extra.items() if k != "match_ms"}
                steps.append((tuple(out.command), out.key_index, out.error.e_px, extra))
        runs.append(steps)
    assert runs[0] == runs[1]
    assert sum(s[3]["lateral_valid"] for s in runs[0]) >= 0.5 * len(runs[0])


@pytest.mark.slow
def test_landmarks_against_the_scene(orb_db, small_teach) -> None:
    """The landmarks of the small textured world against the rendered scene
    (:mod:`vortexnav.studies.landmarks`): median ground-plane error under 1.0 m and under 12 %
    of the range (measured 0.85 m and 11 % with keypoint pixels before the refined ones were
    used, 8.4 m median range)."""
    from vortexnav.studies.landmarks import landmark_errors
    from vortexnav.world import load_world

    errs = landmark_errors(orb_db, load_world(small_teach.parent / "small.toml")).to_dict()
    assert errs["tracks"] >= 100 and errs["skipped"] <= 0.1 * errs["tracks"]
    assert errs["ground_median_m"] < 1.0 and errs["relative_median"] < 0.12


def _check_logged_poses(df) -> None:
    """The poses an image database's lateral run logs: the one it steered by (``lateral_*``:
    zeros exactly where there is none) and the step's resection (``resected_*``: there when
    the resection was taken, gated or too far; absent when it gave no pose), both near the
    simulator's pose on most steps."""
    from vortexnav.nav.primary import LATERAL_REASONS

    pose = df[["lateral_x", "lateral_y", "lateral_theta"]].to_numpy()
    assert ((pose == 0).all(axis=1) == ~df.lateral_valid).all()
    has_pose = df.lateral_reason.isin([LATERAL_REASONS.index(r) for r in ("", "jump", "gated")])
    assert (df.resected_valid == has_pose).all()
    res = df[["resected_x", "resected_y", "resected_theta"]].to_numpy()
    assert (res[~df.resected_valid.to_numpy()] == 0).all()
    truth = df[["x", "y"]].to_numpy()
    for xy, valid in ((pose[:, :2], df.lateral_valid), (res[:, :2], df.resected_valid)):
        err = np.hypot(*(xy - truth)[valid.to_numpy()].T)
        assert len(err) and np.median(err) < 0.3
    assert (np.abs(df[["lateral_theta", "resected_theta"]].to_numpy()) <= math.pi).all()


def test_lateral_on_an_image_database_closed_loop(orb_db, small_teach, tmp_path) -> None:
    """A short closed-loop replay with --primary lateral on the ORB database: it runs, logs
    the new fields beside the existing ones, its valid poses are near the simulator's (the
    logged x, y, theta: 0.5 m, 0.1 rad; a resected one or one carried by odometry), and a step
    without a valid pose is the paper's law (13) (sigma = dtheta = 0)."""
    from vortexnav.core.lateral import key_line_error
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.world import Scenario, load_world

    world = load_world(small_teach.parent / "small.toml")
    opts = ReplayOptions(max_time_s=4.0, primary="lateral")
    replay(orb_db.path, Scenario("small", world), tmp_path / "r.mcap", options=opts, progress=False)
    df = Recording.open(tmp_path / "r.mcap").control_frame()
    assert {"lateral_valid", "lateral_n", "lateral_inliers", "lateral_reason"} <= set(df.columns)
    assert {"lateral_odometry_m"} <= set(df.columns)
    carried = df.lateral_odometry_m > 0  # a pose carried by odometry since the last resection
    assert (((df.lateral_reason == 0) | carried) == df.lateral_valid).all()
    _check_logged_poses(df)
    assert (df.lateral_inliers <= df.lateral_n).all() and df.lateral_valid.mean() >= 0.5
    bad = df[~df.lateral_valid]
    assert (bad.lateral_sigma == 0).all() and (bad.lateral_dtheta == 0).all()
    z = 5.0
    for r in df[df.lateral_valid].itertuples():
        lat, dth, _ = key_line_error(
            np.array([r.x, r.y, r.theta]), np.array(orb_db.keys[r.key_index].pose)
        )
        assert (
            abs(np.clip(lat / z, -0.5, 0.5) - r.lateral_sigma) * z < 0.5
            and abs(dth - r.lateral_dtheta) < 0.1
        )


@pytest.mark.slow
def test_landmarks_of_the_textured_world(tmp_path) -> None:
    """The textured world's ORB landmarks against the rendered scene: median ground-plane
    error under 1.5 m and under 10 % of the range (measured 1.13 m, 7.5 %, 16.6 m median range,
    1155 tracks; ``benchmarks/landmarks.py``)."""
    pytest.importorskip("pybullet")
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.teach import teach
    from vortexnav.resources import shipped
    from vortexnav.studies.landmarks import landmark_errors
    from vortexnav.world import load_world

    world = shipped("datasets/worlds/textured.toml")
    teach(world, tmp_path / "teach.mcap", progress=False)
    db = build_database(tmp_path / "teach.mcap", tmp_path / "db", features="orb")
    errs = landmark_errors(db, load_world(world)).to_dict()
    assert errs["tracks"] >= 800 and errs["skipped"] <= 0.05 * errs["tracks"]
    assert errs["ground_median_m"] < 1.5 and errs["relative_median"] < 0.10


def test_lateral_pose_is_carried_by_odometry_between_resections(orb_db, monkeypatch) -> None:
    """On an image database a step whose resection fails keeps the last resected pose carried
    by the applied velocities (within 1 mm of the exact arc of constant v and omega), logged
    as valid with the resection's reason and the distance carried; beyond ODOMETRY_SPAN_M of
    driving there is no pose (sigma = dtheta = 0, law (13)); the navigator passes the
    applied omega on."""
    from types import SimpleNamespace

    from vortexnav import Params
    from vortexnav.core.lateral import RobustResection, key_line_error
    from vortexnav.nav import primary as pr
    from vortexnav.nav.navigator import Navigator

    key = np.array(orb_db.keys[3].pose, dtype=float)
    calls = []

    def resect_once(pts, X, phi, start, delta, **kw):  # a valid pose at the first step only
        calls.append(1)
        if len(calls) == 1:
            return RobustResection(key.copy(), 0.0, len(X), np.ones(len(X), bool), "")
        return RobustResection(None, math.nan, len(X), np.zeros(len(X), bool), "few_points")

    monkeypatch.setattr(pr, "robust_resect", resect_once)
    task = pr.make_primary("lateral", orb_db, Params())
    nav = Navigator(orb_db, Params(), primary=task)
    n = 8
    matches = SimpleNamespace(track_ids=np.arange(n), XY=np.zeros((n, 2)))

    def step(t_ns):
        obs = SimpleNamespace(t_ns=t_ns, phi=0.0)
        task.observe(obs, 3, matches)
        return task.estimate(obs, 3, 5.0), task._estimate(obs, 3)

    (_, _, valid, _), _ = step(0)
    assert valid and task._odometry_m == 0.0
    v, omega, dt = 2.0, 0.4, 1 / 30
    for _ in range(30):  # 1 s: 2 m along an arc of radius 5 m
        nav.applied(v, dt, omega=omega)
    (sigma, dth, valid, _), (pose, _, _, reason, _) = step(1)
    th = key[2] + omega * 1.0
    turn = [np.sin(th) - np.sin(key[2]), np.cos(key[2]) - np.cos(th), omega * 1.0]
    arc = key + np.array([v / omega, v / omega, 1.0]) * turn
    assert valid and reason == "few_points" and np.allclose(pose, arc, atol=1e-3)
    lat, want_dth, _ = key_line_error(arc, key)
    assert sigma == pytest.approx(lat / 5.0, abs=1e-3) and dth == pytest.approx(want_dth, abs=1e-3)
    assert task._odometry_m == pytest.approx(2.0)
    # the carried pose is well past the key's normal line (more than CARRIED_SWITCH_MARGIN
    # per metre carried): the key image is left, home declared
    obs = SimpleNamespace(t_ns=1, phi=0.0)
    assert key_line_error(pose, key)[2] > pr.CARRIED_SWITCH_MARGIN * 2.0
    assert task.passed(obs, 3) and task.decides(obs, 3, has_next=False) is True
    nav.applied(v, pr.ODOMETRY_SPAN_M / v, omega=0.0)  # past the span: no pose any more
    (sigma, dth, valid, _), (pose, *_) = step(2)
    assert not valid and pose is None and sigma == dth == 0.0


def test_a_run_holding_a_pose_is_not_lost(orb_db, database, monkeypatch) -> None:
    """A step without a matched feature is lost (``features_lost`` after ``lost_steps`` such
    steps) unless the primary task holds a pose: the lateral task on an image database holds
    one while it carries its last resection by odometry, not past ODOMETRY_SPAN_M; on an ideal
    database it never does (its runs stop as the paper's)."""
    from types import SimpleNamespace

    from vortexnav import Params
    from vortexnav.nav import primary as pr
    from vortexnav.pipeline.replay import StopRule

    def out(holds):
        return SimpleNamespace(done=False, error=SimpleNamespace(n_matched=0),
                               holds_pose=holds, extra={})  # fmt: skip

    obs = SimpleNamespace(contact=None)
    stop = StopRule(3)
    assert [stop(obs, out(True)) for _ in range(10)] == [None] * 10
    assert [stop(obs, out(False)) for _ in range(3)] == [None, None, "features_lost"]
    answers, matches = _scripted_resections(monkeypatch)
    key = np.array(orb_db.keys[3].pose, dtype=float)
    task = pr.make_primary("lateral", orb_db, Params())
    for t_ns, answer in enumerate([key] + [None] * 10):  # back and forth, 0.1 span a step
        answers.append(answer)
        step = SimpleNamespace(t_ns=t_ns, phi=0.0)
        task.observe(step, 3, matches)
        assert task.holds_pose(step, 3)  # resected, then carried
        task.applied((-1) ** t_ns * 2.0, 0.0, 0.1 * pr.ODOMETRY_SPAN_M / 2.0)
    answers.append(None)
    step = SimpleNamespace(t_ns=11, phi=0.0)
    task.observe(step, 3, matches)
    assert task._odometry_m > pr.ODOMETRY_SPAN_M and not task.holds_pose(step, 3)
    ideal = pr.make_primary("lateral", database, Params())
    monkeypatch.setattr(ideal, "_pose", lambda obs, index: (key, 20))
    assert not ideal.holds_pose(step, 3)


def _scripted_resections(monkeypatch):
    """``robust_resect`` replaced by a script: each call pops the next pose of the returned
    list (None: no valid pose, ``few_points``); and matches of 8 tracked points for a step."""
    from types import SimpleNamespace

    from vortexnav.core.lateral import RobustResection
    from vortexnav.nav import primary as pr

    answers = []

    def resect(pts, X, phi, start, delta, **kw):
        pose = answers.pop(0)
        if pose is None:
            return RobustResection(None, math.nan, len(X), np.zeros(len(X), bool), "few_points")
        return RobustResection(pose, 0.0, len(X), np.ones(len(X), bool), "")

    monkeypatch.setattr(pr, "robust_resect", resect)
    return answers, SimpleNamespace(track_ids=np.arange(8), XY=np.zeros((8, 2)))


def test_a_carried_pose_switches_only_past_its_margin(orb_db, monkeypatch) -> None:
    """A resected pose leaves key image i at its normal line; a pose carried by odometry only
    CARRIED_SWITCH_MARGIN per metre carried past it (and so ends the run at the last key)."""
    from types import SimpleNamespace

    from vortexnav import Params
    from vortexnav.core.lateral import key_line_error
    from vortexnav.nav import primary as pr

    answers, matches = _scripted_resections(monkeypatch)

    def step(task, t_ns, answer, index):
        answers.append(answer)
        obs = SimpleNamespace(t_ns=t_ns, phi=0.0)
        task.observe(obs, index, matches)
        return obs

    last = len(orb_db.keys) - 1
    for index in (3, last):
        has_next = index < last
        key = np.array(orb_db.keys[index].pose, dtype=float)
        heading = np.array([np.cos(key[2]), np.sin(key[2]), 0.0])
        task = pr.make_primary("lateral", orb_db, Params())
        obs = step(task, 0, key + 0.02 * heading, index)  # resected 2 cm past: switches
        assert task.passed(obs, index)
        assert task.decides(obs, index, has_next) is (None if has_next else True)
        task = pr.make_primary("lateral", orb_db, Params())
        obs = step(task, 0, key - 0.5 * heading, index)  # resected 0.5 m before
        assert not task.passed(obs, index)
        task.applied(1.0, 0.0, 0.52)  # carried 0.52 m: 2 cm past, under its 5.2 cm margin
        obs = step(task, 1, None, index)
        pose = task._estimate(obs, index)[0]
        assert key_line_error(pose, key)[2] == pytest.approx(0.02)
        assert not task.passed(obs, index)
        assert task.decides(obs, index, has_next) is (None if has_next else False)
        task.applied(1.0, 0.0, 0.1)  # 12 cm past, margin 6.2 cm: switches
        obs = step(task, 2, None, index)
        assert pr.CARRIED_SWITCH_MARGIN * task._odometry_m == pytest.approx(0.062)
        assert task.passed(obs, index)
        assert task.decides(obs, index, has_next) is (None if has_next else True)


def test_the_rule_s_test_waits_until_the_pose_is_near_the_key(orb_db, database, monkeypatch):
    """On an image database a key image other than the last is not left (``decides`` False,
    whatever the switching rule says) while the step's pose, resected or carried, is more than
    EARLY_SWITCH_M before the key's normal line; nearer, the rule decides (None). On an ideal
    database ``decides`` leaves every key image but the last to the rule."""
    from types import SimpleNamespace

    from vortexnav import Params
    from vortexnav.nav import primary as pr

    answers, matches = _scripted_resections(monkeypatch)
    key = np.array(orb_db.keys[3].pose, dtype=float)
    heading = np.array([np.cos(key[2]), np.sin(key[2]), 0.0])
    for before, want in [(1.5, False), (0.9, None), (0.3, None)]:
        task = pr.make_primary("lateral", orb_db, Params())  # a first resection: taken as is
        answers.append(key - before * heading)
        obs = SimpleNamespace(t_ns=0, phi=0.0)
        task.observe(obs, 3, matches)
        assert task.decides(obs, 3, has_next=True) is want
    task = pr.make_primary("lateral", orb_db, Params())
    answers.append(key - 3.0 * heading)
    obs = SimpleNamespace(t_ns=0, phi=0.0)
    task.observe(obs, 3, matches)
    assert task.decides(obs, 3, has_next=True) is False
    task.applied(1.0, 0.0, 1.8)  # carried to 1.2 m before: still waits
    answers.append(None)
    obs = SimpleNamespace(t_ns=1, phi=0.0)
    task.observe(obs, 3, matches)
    assert task.decides(obs, 3, has_next=True) is False
    task.applied(1.0, 0.0, 0.5)  # carried to 0.7 m before: the rule decides
    answers.append(None)
    obs = SimpleNamespace(t_ns=2, phi=0.0)
    task.observe(obs, 3, matches)
    assert task.decides(obs, 3, has_next=True) is None
    ideal = pr.make_primary("lateral", database, Params())
    k = np.array(database.keys[3].pose, dtype=float)
    monkeypatch.setattr(ideal, "_pose", lambda obs, index: (k - 3.0 * heading, 20))
    assert ideal.decides(SimpleNamespace(t_ns=0, phi=0.0), 3, has_next=True) is None


def test_lateral_resection_far_from_the_carried_pose_is_gated(orb_db, monkeypatch) -> None:
    """A resection within GATE_M of the pose carried by odometry moves it FIX_GAIN of the way;
    one farther is refused (reason ``gated``, the carried pose kept) unless the resections
    have been refused GATE_STEPS - 1 steps in a row, then it is taken (a wrong carried pose
    is not kept for ever)."""
    from types import SimpleNamespace

    from vortexnav import Params
    from vortexnav.core.lateral import RobustResection
    from vortexnav.nav import primary as pr

    key = np.array(orb_db.keys[3].pose, dtype=float)
    answers = []

    def resect(pts, X, phi, start, delta, **kw):
        return RobustResection(answers.pop(0), 0.0, len(X), np.ones(len(X), bool), "")

    monkeypatch.setattr(pr, "robust_resect", resect)
    task = pr.make_primary("lateral", orb_db, Params())
    matches = SimpleNamespace(track_ids=np.arange(8), XY=np.zeros((8, 2)))

    def step(t_ns, answer):
        answers.append(np.asarray(answer, dtype=float))
        obs = SimpleNamespace(t_ns=t_ns, phi=0.0)
        task.observe(obs, 3, matches)
        pose, _, _, reason, _ = task._estimate(obs, 3)
        return pose, reason

    pose, reason = step(0, key)  # the first resection: taken as it is
    assert reason == "" and np.array_equal(pose, key)
    near = key + np.array([0.5, 0.0, 0.1])
    pose, reason = step(1, near)
    assert reason == "" and np.allclose(pose, key + pr.FIX_GAIN * (near - key))
    held = pose
    far = held + np.array([0.0, 2.0, 0.0])
    for t in range(2, 2 + pr.GATE_STEPS - 1):
        pose, reason = step(t, far)
        assert reason == "gated" and np.array_equal(pose, held)
    pose, reason = step(99, far)  # refused GATE_STEPS - 1 times in a row: taken
    assert reason == "" and np.allclose(pose, held + pr.FIX_GAIN * (far - held))
