"""Image features (ORB/SIFT), matching with a geometric check, the keypoint store and
database version 2."""

from __future__ import annotations

import hashlib
import json
import math

import cv2
import numpy as np
import pytest

from vortexnav.core.matching import pairs_error
from vortexnav.errors import DatabaseError
from vortexnav.vision import (
    DetectorSpec,
    ImageMatcher,
    Intrinsics,
    Keypoints,
    Matcher,
    MatchSpec,
    store,
)
from vortexnav.vision.features import Detector
from vortexnav.world.textures import poster_texture

INTR = Intrinsics(320, 240, 134.3, 134.3, 159.5, 119.5)


def _scene(seed: int = 1) -> np.ndarray:
    """A 240 x 320 RGB picture of three generated textures, side by side on grey."""
    img = np.full((240, 320, 3), 128, np.uint8)
    for i in range(3):
        tex = cv2.resize(poster_texture((seed, i), 128, 24), (96, 96), interpolation=cv2.INTER_AREA)
        img[60:156, 10 + 104 * i : 106 + 104 * i] = tex
    return img


def _shifted(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    m = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), borderValue=(128, 128, 128))


@pytest.mark.parametrize("kind", ["orb", "sift"])
def test_matches_follow_a_known_shift(kind: str) -> None:
    """Shift a picture by a known amount: every checked pair is displaced by it (to the
    detector's precision) and X - X^ is the shift over fx, as the paper's X defines it."""
    img = _scene()
    moved = _shifted(img, 6.0, 2.0)
    fe = ImageMatcher(INTR, DetectorSpec(kind))
    key = fe.keypoints(img)
    m = fe.match_image(moved, key)
    assert m.error.n_matched >= 20
    d = m.pairs.uv_px - m.pairs.key_uv_px
    err = np.hypot(d[:, 0] - 6.0, d[:, 1] - 2.0)
    assert np.mean(err < 2.0) >= 0.95
    assert abs(m.error.X - m.error.X_hat - 6.0 / INTR.fx) < 0.5 / INTR.fx
    assert abs(m.error.e_px - math.hypot(6.0, 2.0)) < 1.0
    assert m.match_ms > 0 and m.n_descriptor >= m.error.n_matched


def test_matching_is_deterministic_and_rejects_unrelated_images() -> None:
    fe = ImageMatcher(INTR)
    key = fe.keypoints(_scene(1))
    a = fe.match_image(_shifted(_scene(1), 3.0, 0.0), key)
    b = fe.match_image(_shifted(_scene(1), 3.0, 0.0), key)
    assert np.array_equal(a.pairs.uv_px, b.pairs.uv_px)
    assert a.error == b.error
    other = fe.match_image(_scene(2), key)
    assert other.error.n_matched <= 0.1 * a.error.n_matched


def test_pairs_error_is_the_papers_definition() -> None:
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 320, (30, 2))
    kuv = uv + rng.normal(0, 3, (30, 2))
    e = pairs_error(uv, kuv, INTR.normalized(uv), INTR.normalized(kuv))
    assert e.n_matched == 30
    assert math.isclose(e.X, np.mean((uv[:, 0] - INTR.cx) / INTR.fx))
    assert math.isclose(e.X_hat, np.mean((kuv[:, 0] - INTR.cx) / INTR.fx))
    assert math.isclose(e.e_px, np.mean(np.linalg.norm(uv - kuv, axis=1)))
    assert (
        pairs_error(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)))[3] == 0
    )


def test_too_few_matches_give_no_pair() -> None:
    det = Detector(DetectorSpec("orb"))
    kp = det.detect(_scene())
    few = Keypoints(kp.uv_px[:5], kp.descriptors[:5])
    assert Matcher().match(few, few).n_inliers == 0
    empty = det.detect(np.full((240, 320, 3), 128, np.uint8))
    assert len(empty) == 0 and Matcher().match(empty, kp).n_inliers == 0


def test_specs_validate() -> None:
    with pytest.raises(ValueError):
        DetectorSpec("akaze")
    with pytest.raises(ValueError):
        MatchSpec(method="lmeds")
    with pytest.raises(ValueError):
        MatchSpec(ratio=0.0)


def test_magsac_gives_pairs_too() -> None:
    fe = ImageMatcher(INTR, matcher=MatchSpec(method="magsac"))
    key = fe.keypoints(_scene())
    assert fe.match_image(_shifted(_scene(), 4.0, 0.0), key).error.n_matched >= 20


def test_store_round_trip_and_damage() -> None:
    det = Detector(DetectorSpec("orb"))
    sift = Detector(DetectorSpec("sift"))
    keys = [
        det.detect(_scene(1)),
        sift.detect(_scene(2)),
        Keypoints(np.zeros((0, 2)), np.zeros((0, 32), np.uint8)),
    ]
    blob = store.encode(keys)
    assert blob == store.encode(keys)
    back = store.decode(blob)
    for a, b in zip(keys, back, strict=True):
        assert np.array_equal(np.asarray(a.uv_px, np.float32), b.uv_px)
        assert (
            np.array_equal(a.descriptors, b.descriptors)
            and a.descriptors.dtype == b.descriptors.dtype
        )
    bad = bytearray(blob)
    bad[100] ^= 1
    with pytest.raises(DatabaseError, match="checksum"):
        store.decode(bytes(bad))
    with pytest.raises(DatabaseError):
        store.decode(blob[: len(blob) // 2])
    with pytest.raises(DatabaseError, match="not a vortexnav"):
        store.decode(b"garbage" * 10)


# ------------------------------------------------------------------------------------------
# image databases of the small textured world (fixtures small_teach, orb_db: conftest.py)


def test_build_db_progress_times_are_the_wall_time(small_teach, tmp_path, caplog, monkeypatch):
    """build-db's progress lines cover the time it spends: detection and key-image selection
    (most of it with image features) show their own lines, and the closing lines' times add up
    to the wall time of the call. Detection is slowed by a known 20 ms a frame, so the
    features line must say at least that."""
    import logging
    import re
    import time

    from vortexnav.pipeline.build_db import build_database
    from vortexnav.progress import ProgressMode
    from vortexnav.vision.frontend import ImageMatcher

    slow_s = 0.02
    keypoints = ImageMatcher.keypoints

    def slow(self, image):
        time.sleep(slow_s)
        return keypoints(self, image)

    monkeypatch.setattr(ImageMatcher, "keypoints", slow)
    caplog.set_level(logging.INFO, logger="vortexnav.progress")
    t0 = time.monotonic()
    build_database(
        small_teach, tmp_path / "db", features="orb", progress=ProgressMode("lines", 1e-9)
    )
    wall = time.monotonic() - t0
    done = {}
    for r in caplog.records:
        m = re.fullmatch(r"(build-db[a-z ]*): done, (\d+) frames in ([\d.]+) s", r.getMessage())
        if m:
            done[m[1]] = (int(m[2]), float(m[3]))
    assert set(done) == {"build-db", "build-db features", "build-db key images"}, done
    n = done["build-db"][0]
    assert done["build-db features"][0] == n and done["build-db key images"][0] == n - 1
    assert done["build-db features"][1] >= n * slow_s - 0.05
    covered = sum(t for _, t in done.values())
    assert covered <= wall + 0.15  # each time is rounded to 0.1 s
    assert covered >= 0.7 * wall, (covered, wall)


def test_orb_database_stores_keypoints_and_descriptors(orb_db) -> None:
    from vortexnav.database.store import load_database

    db = load_database(orb_db.path)
    assert db.version == 3 and db.frontend == "orb" and db.n_keys >= 5
    assert db.vision["detector"]["kind"] == "orb"
    for k in db.keys:
        assert k.frontend == "orb"
        assert k.descriptors.shape == (len(k.uv_px), 32) and k.descriptors.dtype == np.uint8
        assert len(k.uv_px) >= 100
        assert np.allclose(k.XY[:, 0], (k.uv_px[:, 0] - db.camera["cx"]) / db.camera["fx"])
    # the keypoints are those of the stored key image, detected again
    img = cv2.cvtColor(
        cv2.imdecode(np.frombuffer(db.key_image_bytes(3), np.uint8), 1), cv2.COLOR_BGR2RGB
    )
    again = Detector(DetectorSpec(**db.vision["detector"])).detect(img)
    assert np.array_equal(again.uv_px, db.keys[3].uv_px.astype(np.float32))
    assert np.array_equal(again.descriptors, db.keys[3].descriptors)
    # consecutive key images match with the replay's matcher
    fe = ImageMatcher(Intrinsics.from_dict(db.camera), DetectorSpec(**db.vision["detector"]))
    for a, b in zip(db.keys[:-1], db.keys[1:], strict=True):
        err, _ = fe.match_keypoints(
            Keypoints(b.uv_px, b.descriptors), Keypoints(a.uv_px, a.descriptors)
        )
        assert err.n_matched >= 8


def test_orb_database_is_reproducible_and_checked(orb_db, small_teach, tmp_path) -> None:
    from vortexnav.database.store import FEATURES_FILE, load_database
    from vortexnav.pipeline.build_db import build_database

    again = build_database(small_teach, tmp_path / "again", features="orb")
    for name in ("database.json", FEATURES_FILE):
        assert (again.path / name).read_bytes() == (orb_db.path / name).read_bytes()
    blob = bytearray((again.path / FEATURES_FILE).read_bytes())
    blob[-40] ^= 0xFF
    (again.path / FEATURES_FILE).write_bytes(bytes(blob))
    with pytest.raises(DatabaseError, match="keypoint file"):
        load_database(again.path)
    (again.path / FEATURES_FILE).unlink()
    with pytest.raises(DatabaseError, match="missing"):
        load_database(again.path)


def test_image_database_needs_no_feature_topic(small_teach, tmp_path) -> None:
    """build-db with image features reads only images, calibration and poses: a copy of the
    recording without /camera/features builds the same database."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from vortexnav.pipeline.build_db import build_database

    stripped = tmp_path / "no-features.mcap"
    with open(small_teach, "rb") as f, open(stripped, "wb") as g:
        reader = make_reader(f)
        w = Writer(g)
        w.start()
        schema_ids, channel_ids = {}, {}
        for schema, channel, message in reader.iter_messages():
            if channel.topic == "/camera/features":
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
    a = build_database(small_teach, tmp_path / "a", features="orb")
    b = build_database(stripped, tmp_path / "b", features="orb")
    assert (a.path / "features.bin").read_bytes() == (b.path / "features.bin").read_bytes()
    with pytest.raises(Exception, match="/camera/features"):
        build_database(stripped, tmp_path / "c", features="ideal")


def test_version_1_database_still_loads(database, tmp_path) -> None:
    """A version-1 database (no front-end field) loads as ideal matching."""
    import shutil

    from vortexnav.database.store import DB_FILE, load_database

    old = tmp_path / "v1"
    shutil.copytree(database.path, old)
    content = json.loads((old / DB_FILE).read_text())
    content.pop("content_sha256")
    content.pop("frontend", None)
    content["version"] = 1
    for k in content["keys"]:
        k.pop("frontend", None)
    canon = json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    content["content_sha256"] = hashlib.sha256(canon).hexdigest()
    (old / DB_FILE).write_text(json.dumps(content))
    db = load_database(old)
    assert db.version == 1 and db.frontend == "ideal"
    assert all(k.frontend == "ideal" and k.descriptors is None for k in db.keys)
    for a, b in zip(db.keys, database.keys, strict=True):
        assert np.array_equal(a.ids, b.ids) and np.array_equal(a.uv_px, b.uv_px)
    content["version"] = 4
    (old / DB_FILE).write_text(json.dumps(content))
    with pytest.raises(DatabaseError, match="version 4"):
        load_database(old)


# ------------------------------------------------------------------------------------------
# the image front-end in the replay loop


def test_replay_with_image_features_logs_its_matches(orb_db, small_teach, tmp_path) -> None:
    """A short closed-loop replay on ORB features: the database picks the front-end; /control
    carries frontend, n_putative, n_inliers (= the matched points used) and match_ms; the same
    run again gives the same values except the wall-clock match_ms."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.world import Scenario, load_world

    world = load_world(small_teach.parent / "small.toml")
    scn = Scenario("small", world)
    opts = ReplayOptions(max_time_s=3.0, switch_rule="matched-set")
    frames = []
    for name in ("a", "b"):
        replay(orb_db.path, scn, tmp_path / f"{name}.mcap", options=opts, progress=False)
        rec = Recording.open(tmp_path / f"{name}.mcap")
        assert rec.metadata["vortexnav"]["frontend"] == "orb"
        frames.append(rec.control_frame())
    df = frames[0]
    assert set(df.frontend) == {"orb"}
    assert (df.n_inliers == df.n_matched).all() and (df.n_putative >= df.n_inliers).all()
    assert (df.match_ms > 0).all()
    assert df.n_matched.min() >= 8 and df.key_index.max() >= 2
    assert not df.collision.any()
    cols = [c for c in df.columns if c != "match_ms"]
    assert frames[0][cols].equals(frames[1][cols])


def test_median_switch_rule_ignores_a_one_step_rise() -> None:
    from vortexnav.nav.switching import SwitchStep, make_switch_rule
    from vortexnav.nav.types import ImageError, Matches

    z = np.zeros((0, 2))
    empty = Matches(np.zeros(0, np.int64), z, z, z, z)

    def run(errors):
        rule = make_switch_rule("median", 10.0)
        out = []
        for e in errors:
            step = SwitchStep(empty, ImageError(0.0, 0.0, e, 5), False, lambda: None)
            out.append(rule.update(step).reached)
        return out

    # a one-step blip (6 -> 8 -> 5) is not a rise of the median; a lasting one is
    assert run([9.0, 7.0, 6.0, 8.0, 5.0, 4.0]) == [False] * 6
    assert run([9.0, 7.0, 6.0, 5.0, 8.0, 9.0]) == [False] * 5 + [True]
    assert run([30.0, 25.0, 20.0, 22.0, 24.0]) == [False] * 5  # above tau: never


def test_reprojection_geometry() -> None:
    """Same pose: every point maps to itself; camera moved by b along its x axis in front of a
    wall at depth Z: points shift by -fx b / Z; sky (far) points are not valid."""
    from vortexnav.studies.precision import reproject

    K = np.array([[134.3, 0.0, 159.5], [0.0, 134.3, 119.5], [0.0, 0.0, 1.0]])
    depth = np.full((240, 320), 5.0)
    depth[:20] = 60.0  # sky rows
    q = np.array([0.3, -0.2, 0.1, 0.9])
    q = q / np.linalg.norm(q)
    pose = (np.array([1.0, 2.0, 0.8]), q)
    rng = np.random.default_rng(3)
    uv = np.column_stack((rng.uniform(5, 315, 50), rng.uniform(30, 235, 50)))
    proj, z, valid = reproject(uv, depth, pose, pose, K, 60.0)
    assert valid.all() and np.allclose(proj, uv) and np.allclose(z, 5.0)
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    moved = (np.array([0.5, 0.0, 0.0]), ident)
    proj, _, _ = reproject(uv, depth, (np.zeros(3), ident), moved, K, 60.0)
    assert np.allclose(proj[:, 0], uv[:, 0] - 134.3 * 0.5 / 5.0)
    assert np.allclose(proj[:, 1], uv[:, 1])
    _, _, valid = reproject(np.array([[100.0, 5.0]]), depth, pose, pose, K, 60.0)
    assert not valid.any()


def test_build_db_cli_with_image_features(small_teach, tmp_path) -> None:
    from click.testing import CliRunner

    from vortexnav.cli.main import cli

    out = tmp_path / "db"
    args = ["build-db", str(small_teach), "--out", str(out)]
    res = CliRunner().invoke(cli, [*args, "--features", "sift"])
    assert res.exit_code == 0, res.output
    assert "(sift)" in res.output and (out / "features.bin").is_file()
    res = CliRunner().invoke(cli, [*args, "--features", "akaze", "--force"])
    assert res.exit_code == 2


def test_study_report_names_the_worst_precision() -> None:
    from vortexnav.studies.textured import report_markdown

    def run(sc, fe, rule, within=None, completed=True):
        r = {
            "scenario": sc, "frontend": fe, "rule": rule, "e_mean_px": 12.0, "delta_cm": 40.0,
            "collisions": 0, "completed": completed,
            "stop_reason": "completed" if completed else "features_lost",
            "key_images_reached": 32, "steps": 1000, "realtime_factor": 1.1,
        }  # fmt: skip
        if within is not None:
            r["precision"] = {"within_2px": within, "median_px": 0.5}
        return r

    result = {
        "world": "w.toml",
        "key_images": {"ideal": 32, "orb": 33},
        "precision_every": 3,
        "load_average": [0.5, None],
        "runs": {
            "A-ideal-raw": run("A", "ideal", "raw"),
            "A-orb-raw": run("A", "orb", "raw", 0.97),
            "B-orb-raw": run("B", "orb", "raw", 0.93, completed=False),
        },
    }
    text = report_markdown(result)
    assert "1 of 2 completed without collision" in text
    assert "93.0 % in the worst run (B, raw)" in text and "97.0 % in the best" in text
    assert "every 3rd step" in text and "real-time factors are indicative" in text
    assert "no (features_lost)" in text
    assert text.count("\n| ") == 5  # header, rule, three runs


def test_study_report_path_and_sift_sections() -> None:
    from vortexnav.studies.textured import report_markdown

    def run(sc, fe, completed=True, lateral=1.5):
        path = {
            "path_m": 50.0, "lateral_median_m": lateral, "switch_along_median_m": 0.5,
            "final_along_m": 1.2, "final_lateral_m": 0.1, "e_step_change_median_px": 2.5,
            "n_matched_median": 12.0, "steps_after_last_switch": 40,
            "last_switches": [{"key": 26, "step": 9, "to_go_m": -23.0, "lateral_m": -2.9,
                               "e_px": 23.7, "n_matched": 2}],
        }  # fmt: skip
        return {
            "scenario": sc, "frontend": fe, "rule": "raw", "e_mean_px": 12.0, "delta_cm": 40.0,
            "collisions": 0, "completed": completed,
            "stop_reason": "completed" if completed else "features_lost",
            "key_images_reached": 27, "steps": 700, "realtime_factor": 1.1, "path": path,
            "precision": {"within_2px": 0.97, "median_px": 0.4} if fe == "orb" else None,
        }  # fmt: skip

    sift = {
        "scenario": "A", "key_images": 33, "e_mean_px": 27.3, "delta_cm": 342.0, "collisions": 0,
        "completed": True, "steps": 744, "navigate_ms_per_step": 50.0,
        "precision": {"within_2px": 0.918, "median_px": 0.5, "p95_px": 5.7},
        "path": {"n_matched_median": 10.0},
    }  # fmt: skip
    result = {
        "world": "w.toml",
        "key_images": {"ideal": 32, "orb": 36},
        "precision_every": 3,
        "workers": 1,
        "runs": {
            "A-orb-raw": run("A", "orb", lateral=1.8),
            "A-ideal-raw": run("A", "ideal", lateral=-1.2),
            "C-ideal-raw": run("C", "ideal", completed=False),
        },
        "sift": sift,
    }
    text = report_markdown(result)
    assert "## Where the runs drove" in text and "+1.80–+1.80 m" in text
    assert "C with ideal matching stops (features_lost) at key image 28" in text
    assert "key 27 with -23.0 m to go" in text
    assert "| sift | 33 | 27.3 | 342 | 0 | yes | 744 | 91.8 % | 0.50 | 10 |" in text
    assert "| orb | 36 | 12.0 |" in text and "1 replay(s) at a time" in text


def test_photometric_refinement_survives_a_brightness_change() -> None:
    """Lucas-Kanade assumes equal brightness: at half the brightness most refined pairs fail
    its checks; with refine_photometric the current image is first scaled to the key image's
    mean and spread, and the pairs stay (and stay on the known shift)."""
    from vortexnav.nav.noise import NoiseSpec, noisy_image

    img = _scene()
    dark = noisy_image(_shifted(img, 6.0, 2.0), NoiseSpec(brightness_gain=0.5), None)
    plain = ImageMatcher(INTR)
    photo = ImageMatcher(INTR, matcher=MatchSpec(refine_photometric=True))
    key = plain.keypoints(img)
    a = plain.match_image(dark, key, img).error.n_matched
    m = photo.match_image(dark, key, img)
    assert m.error.n_matched >= max(20, 2 * a)
    d = m.pairs.uv_px - m.pairs.key_uv_px
    assert np.median(np.hypot(d[:, 0] - 6.0, d[:, 1] - 2.0)) < 0.5
    assert MatchSpec().to_dict() == MatchSpec(refine_photometric=False).to_dict()  # old dbs


def test_one_intrinsics_class_from_a_database_camera_and_back_to_pixels():
    from vortexnav.io.source import Intrinsics as SourceIntrinsics
    from vortexnav.nav import Intrinsics as NavIntrinsics

    assert Intrinsics is NavIntrinsics is SourceIntrinsics
    camera = {"width": 320, "height": 240, "fx": 134.3, "fy": 134.3, "cx": 159.5, "cy": 119.5}
    assert Intrinsics.from_dict(camera) == INTR
    uv = np.random.default_rng(3).uniform([0, 0], [320, 240], (50, 2))
    XY = INTR.normalized(uv)
    assert np.allclose(XY[:, 0] * INTR.fx + INTR.cx, uv[:, 0], atol=1e-12)
    assert np.allclose(XY[:, 1] * INTR.fy + INTR.cy, uv[:, 1], atol=1e-12)
    assert np.allclose(INTR.normalized([159.5, 119.5]), 0.0)


def test_the_second_geometric_check_uses_its_own_tighter_threshold() -> None:
    """Pairs 0.85 px off their epipolar line pass the first check (1 px) and fail the second
    (0.7 px): the second check drops them, where one with the first threshold would not."""
    rng = np.random.default_rng(3)
    n = 120
    pts = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-2, 2, n), rng.uniform(4, 12, n)])
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    th, t = 0.1, np.array([0.5, 0.05, 0.3])
    R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])

    def project(P: np.ndarray) -> np.ndarray:
        q = P @ K.T
        return q[:, :2] / q[:, 2:]

    a, b = project(pts), project(pts @ R.T + t)
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    F = np.linalg.inv(K).T @ tx @ R @ np.linalg.inv(K)  # the true fundamental matrix
    off = np.arange(0, n, 10)
    for i in off:  # 0.85 px across the epipolar line of a[i]
        line = F @ np.r_[a[i], 1.0]
        b[i] += 0.85 * line[:2] / np.linalg.norm(line[:2])
    on = np.setdiff1d(np.arange(n), off)
    kept = Matcher(MatchSpec(ransac_px=1.0, recheck_px=0.7))._recheck(a, b)
    assert kept[off].sum() <= 2 and kept[on].mean() >= 0.95
    loose = Matcher(MatchSpec(ransac_px=1.0, recheck_px=1.0))._recheck(a, b)
    assert loose[off].sum() >= 9  # what the first threshold would keep


def _bf_mutual_ratio(cur: np.ndarray, key: np.ndarray, ratio: float):
    """The mutual ratio-test matches by ``cv2.BFMatcher`` (knnMatch one way, match back): the
    reference the matcher's batched distances must reproduce exactly."""
    bf = cv2.BFMatcher(cv2.NORM_HAMMING if cur.dtype == np.uint8 else cv2.NORM_L2)
    back = {m.queryIdx: m.trainIdx for m in bf.match(key, cur)}
    out = [
        (a.queryIdx, a.trainIdx)
        for a, b in bf.knnMatch(cur, key, k=2)
        if a.distance < ratio * b.distance and back[a.trainIdx] == a.queryIdx
    ]
    return np.array(out, dtype=np.int64).reshape(-1, 2).T


@pytest.mark.parametrize("kind", ["orb", "sift"])
def test_descriptor_matches_are_the_brute_force_matchers(kind: str) -> None:
    """Detected descriptors of two views, and random ones full of ties (few distinct values):
    the same pairs as BFMatcher's, in the same order, ties to the first listed."""
    det = Detector(DetectorSpec(kind))
    sets = [(det.detect(_scene(1)).descriptors, det.detect(_shifted(_scene(1), 5, 1)).descriptors)]
    rng = np.random.default_rng(3)
    for _ in range(40):
        n, m = rng.integers(2, 70, size=2)
        if kind == "orb":  # one or two set bits of few bytes: many equal distances
            a, b = (rng.integers(0, 3, (k, 32)).astype(np.uint8) for k in (n, m))
        else:
            a, b = (rng.integers(0, 3, (k, 128)).astype(np.float32) for k in (n, m))
        sets.append((a, b))
    matcher = Matcher(MatchSpec(ratio=0.8))
    for a, b in sets:
        cur, key = (Keypoints(np.zeros((len(d), 2), np.float32), d) for d in (a, b))
        got = np.vstack(matcher.descriptor_matches(cur, key))
        assert np.array_equal(got, _bf_mutual_ratio(a, b, 0.8)), (len(a), len(b))
    assert sets[0][0].shape[0] > 100 and got.shape == (2, len(got[0]))
