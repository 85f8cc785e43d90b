"""Frame-to-frame tracking of the image front-end's pairs (vortexnav.vision.tracking)."""

from __future__ import annotations

import itertools
import json

import cv2
import numpy as np
import pytest

from vortexnav.errors import ParameterError
from vortexnav.vision.features import DetectorSpec
from vortexnav.vision.frontend import ImageMatcher, Intrinsics
from vortexnav.vision.tracking import PairTracker, TrackSpec
from vortexnav.world.textures import poster_texture

INTR = Intrinsics(fx=134.3, fy=134.3, cx=159.5, cy=119.5, width=320, height=240)


def _scene(seed: int = 1) -> np.ndarray:
    """A 240 x 320 grayscale picture of three generated textures side by side on grey."""
    img = np.full((240, 320, 3), 128, np.uint8)
    for i in range(3):
        tex = cv2.resize(poster_texture((seed, i), 128, 24), (96, 96), interpolation=cv2.INTER_AREA)
        img[60:156, 10 + 104 * i : 106 + 104 * i] = tex
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)


def _shifted(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    m = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)  # fmt: skip


def _start(key_gray, first_gray, spec=None, kind="orb"):
    fe = ImageMatcher(INTR, DetectorSpec(kind))
    key = fe.keypoints(key_gray)
    pairs, cand = fe.matcher.match_candidates(fe.keypoints(first_gray), key, first_gray, key_gray)
    tracker = PairTracker(fe.matcher, spec)
    tracker.start(cand, pairs.n_inliers)
    return fe, key, pairs, tracker


@pytest.mark.parametrize("kind", ["orb", "sift"])
def test_tracked_pairs_follow_a_known_motion(kind: str) -> None:
    """A picture drifting by (1.3, 0.4) px a frame: every tracked frame's pairs are displaced
    from their key points by the frame's shift (95 % within 0.5 px, refined against the key
    image, so the error does not grow with the frames), as many as a full match keeps."""
    key_gray = _scene()
    frames = [_shifted(key_gray, 1.3 * t, 0.4 * t) for t in range(1, 10)]
    _, key, pairs, tracker = _start(key_gray, frames[0], TrackSpec(max_frames=20), kind)
    assert pairs.n_inliers >= 20
    for t, (prev, cur) in enumerate(itertools.pairwise(frames), start=2):
        p = tracker.track(prev, cur, key, key_gray)
        assert p is not None, f"tracking gave up at frame {t}"
        d = p.uv_px - p.key_uv_px
        err = np.hypot(d[:, 0] - 1.3 * t, d[:, 1] - 0.4 * t)
        assert np.mean(err < 0.5) >= 0.95, (t, np.median(err))
        assert p.n_inliers >= 0.8 * pairs.n_inliers
        assert p.cur_index is not None and len(p.cur_index) == p.n_inliers


def test_tracking_gives_up_when_it_must() -> None:
    """After max_frames frames, on an unrelated picture, and once reset, track() returns None
    (a full match is due); a tracker never started tracks nothing."""
    key_gray = _scene()
    f1, f2, f3 = (_shifted(key_gray, s, 0.0) for s in (1.0, 2.0, 3.0))
    fe, key, _, tracker = _start(key_gray, f1, TrackSpec(max_frames=1))
    assert tracker.track(f1, f2, key, key_gray) is not None
    assert tracker.track(f2, f3, key, key_gray) is None  # age 1 = max_frames
    fe, key, _, tracker = _start(key_gray, f1)
    noise = np.random.default_rng(5).integers(0, 256, key_gray.shape, dtype=np.uint8)
    assert tracker.track(f1, cv2.GaussianBlur(noise, (0, 0), 1.5), key, key_gray) is None
    fe, key, _, tracker = _start(key_gray, f1)
    tracker.reset()
    assert tracker.track(f1, f2, key, key_gray) is None
    assert PairTracker(fe.matcher).track(f1, f2, key, key_gray) is None


def test_track_spec_validation() -> None:
    assert TrackSpec().enabled and not TrackSpec(max_frames=0).enabled
    for bad in ({"max_frames": -1}, {"min_fraction": 1.5}, {"min_fraction": True},
                {"win_px": 1}, {"levels": 9}, {"min_pairs": 0}):  # fmt: skip
        with pytest.raises(ParameterError):
            TrackSpec(**bad)
    assert TrackSpec(**TrackSpec().to_dict()) == TrackSpec()


def test_full_match_unchanged_by_candidates() -> None:
    """match() is match_candidates()'s pairs; the candidates hold every pair of the first
    geometric check, at the refined point where the refinement kept it."""
    key_gray = _scene()
    cur_gray = _shifted(key_gray, 4.0, 1.0)
    fe = ImageMatcher(INTR)
    key, cur = fe.keypoints(key_gray), fe.keypoints(cur_gray)
    a = fe.matcher.match(cur, key, cur_gray, key_gray)
    b, cand = fe.matcher.match_candidates(cur, key, cur_gray, key_gray)
    assert np.array_equal(a.uv_px, b.uv_px) and np.array_equal(a.key_index, b.key_index)
    assert len(cand.raw_px) >= b.n_inliers
    pos = {int(k): tuple(cand.raw_px[i]) for i, k in enumerate(cand.key_index)}
    assert all(pos[int(k)] == tuple(b.uv_px[i]) for i, k in enumerate(b.key_index))


def test_replay_with_tracking_is_what_its_precision_check_sees(orb_db, small_teach, tmp_path):
    """A short closed-loop replay of the small textured world with tracking (the default):
    most frames are tracked; matching the logged poses again in order, as the replay did,
    gives every step's e exactly (the tracker is deterministic and depends on nothing but the
    images), and >= 95 % of the inliers lie within 2 px of the ground-truth reprojection.
    With --no-image-tracking no frame is tracked and the metadata says so."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.studies.precision import match_precision

    scn = tmp_path / "small.toml"
    world = (small_teach.parent / "small.toml").as_posix()
    scn.write_text(f'name = "small"\ndescription = "no obstacle"\nworld = "{world}"\n')
    opts = ReplayOptions(max_time_s=4.0)
    replay(orb_db.path, scn, tmp_path / "t.mcap", options=opts, progress=False)
    rec = Recording.open(tmp_path / "t.mcap")
    df = rec.control_frame()
    assert df["tracked"].mean() >= 0.5 and df["n_inliers"].median() >= 10
    assert json.loads(rec.metadata["vortexnav"]["image_tracking"]) == TrackSpec().to_dict()
    prec = match_precision(tmp_path / "t.mcap", orb_db.path, every=2, tracking=TrackSpec())
    assert prec.e_mismatch == 0 and prec.steps == (len(df) + 1) // 2
    assert prec.within(2.0) >= 0.95, prec.to_dict()
    opts = ReplayOptions(max_time_s=1.0, image_tracking=False)
    replay(orb_db.path, scn, tmp_path / "f.mcap", options=opts, progress=False)
    rec = Recording.open(tmp_path / "f.mcap")
    assert "tracked" not in rec.control_frame().columns
    assert rec.metadata["vortexnav"]["image_tracking"] == "off"


def test_the_same_observation_and_key_image_give_the_same_pairs(orb_db, small_teach):
    """The navigator may ask for one key image twice in a step (the lateral task's local map):
    the second answer is the first, and the frames after it are tracked as if it had been
    asked once."""
    from types import SimpleNamespace

    from vortexnav.io.reader import Recording
    from vortexnav.nav.image_frontend import ImageFrontEnd

    images = [
        im for _, (_, im) in zip(range(12), Recording.open(small_teach).images(), strict=False)
    ]
    key = orb_db.keys[0]
    once, twice = ImageFrontEnd(orb_db, TrackSpec()), ImageFrontEnd(orb_db, TrackSpec())
    for img in images:
        obs = SimpleNamespace(image=img)
        a = once.match(obs, key)
        b, c = twice.match(obs, key), twice.match(obs, key)
        for m in (b, c):
            assert np.array_equal(a.uv_px, m.uv_px) and np.array_equal(a.ids, m.ids)
            assert a.info["tracked"] == m.info["tracked"]
    assert a.info["tracked"]


def test_tracking_is_on_for_orb_and_off_for_sift_unless_asked():
    from types import SimpleNamespace

    from vortexnav.pipeline.replay import ReplayOptions, tracks_images

    orb, sift, ideal = (SimpleNamespace(frontend=f) for f in ("orb", "sift", "ideal"))
    assert tracks_images(ReplayOptions(), orb) and not tracks_images(ReplayOptions(), sift)
    assert not tracks_images(ReplayOptions(), ideal)
    assert tracks_images(ReplayOptions(image_tracking=True), sift)
    assert not tracks_images(ReplayOptions(image_tracking=False), orb)
    assert not tracks_images(ReplayOptions(image_tracking=True), ideal)


def test_precision_check_of_a_lateral_replay_matches_its_neighbour_keys(
    orb_db, small_teach, tmp_path
):
    """The lateral task also matches key images i - 1 and i + 1 every step, so key i + 1 is
    already tracked when it becomes the current one: the precision check matches them too and
    sees every step's e exactly, across the key switches."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.studies.precision import match_precision

    scn = tmp_path / "small.toml"
    world = (small_teach.parent / "small.toml").as_posix()
    scn.write_text(f'name = "small"\ndescription = "no obstacle"\nworld = "{world}"\n')
    opts = ReplayOptions(max_time_s=4.0, primary="lateral")
    replay(orb_db.path, scn, tmp_path / "l.mcap", options=opts, progress=False)
    df = Recording.open(tmp_path / "l.mcap").control_frame()
    assert df["key_index"].nunique() >= 3 and df["tracked"].mean() >= 0.5
    prec = match_precision(tmp_path / "l.mcap", orb_db.path, every=2, tracking=TrackSpec())
    assert prec.e_mismatch == 0 and prec.steps == (len(df) + 1) // 2


def test_one_prediction_call_for_several_trackers_gives_each_its_own() -> None:
    """Lucas-Kanade tracks each point on its own: the points of several trackers predicted in
    one call (the image front-end's frame) are, bit for bit, each tracker's call alone, and a
    tracker given them tracks as it does by itself."""
    from vortexnav.vision.tracking import predict

    prev, cur = _scene(3), _shifted(_scene(3), 2.5, -1.25)
    rng = np.random.default_rng(4)
    sets = [rng.uniform((5, 50), (315, 170), size=(n, 2)) for n in (40, 0, 7, 120)]
    spec = TrackSpec()
    together = predict(prev, cur, sets, spec)
    assert [len(p) for p, _ in together] == [40, 0, 7, 120]
    for pts, (pred, alive) in zip(sets, together, strict=True):
        ((alone_pred, alone_alive),) = predict(prev, cur, [pts], spec)
        assert np.array_equal(pred, alone_pred) and np.array_equal(alive, alone_alive)
    assert sum(int(a.sum()) for _, a in together) > 100  # most points were tracked

    key_gray, first = _scene(5), _shifted(_scene(5), 1.0, 0.5)
    nxt = _shifted(_scene(5), 2.0, 1.0)
    results = []
    for shared in (False, True):
        _, key, _, tracker = _start(key_gray, first)
        other = rng.uniform((5, 50), (315, 170), size=(30, 2))
        given = predict(first, nxt, [other, tracker.points], spec)[1] if shared else None
        results.append(tracker.track(first, nxt, key, key_gray, given))
    a, b = results
    assert a is not None and len(a.uv_px) >= 10
    assert np.array_equal(a.uv_px, b.uv_px) and np.array_equal(a.key_index, b.key_index)
    _, key, _, tracker = _start(key_gray, first)
    lost = (np.zeros((len(tracker.points), 2)), np.zeros(len(tracker.points), dtype=bool))
    assert tracker.track(first, nxt, key, key_gray, lost) is None  # the prediction is used


def test_opencv_threads_sets_the_count_for_the_block_and_puts_it_back() -> None:
    from vortexnav.vision.threads import loop_threads, opencv_threads

    before = cv2.getNumThreads()
    with opencv_threads(1):
        assert cv2.getNumThreads() == 1
    assert cv2.getNumThreads() == before
    with loop_threads(images=True):
        assert cv2.getNumThreads() == 1
    with loop_threads(images=False):  # a loop without images leaves OpenCV as it is
        assert cv2.getNumThreads() == before
    with pytest.raises(RuntimeError), opencv_threads(1):
        raise RuntimeError("the block fails")
    assert cv2.getNumThreads() == before


def _thread_counts():
    """A sweep's ``/control`` sink that also notes OpenCV's thread count at every row."""
    from vortexnav.sweep.worker import ControlRows

    class ThreadCounts(ControlRows):
        def __init__(self) -> None:
            super().__init__()
            self.counts: list[int] = []

        def log(self, topic: str, t_ns: int, data: bytes) -> None:
            if topic == "/control":
                self.counts.append(cv2.getNumThreads())
            super().log(topic, t_ns, data)

        @property
        def control(self) -> list[dict]:
            """The rows without their timings (``*_ms``)."""
            return [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in self.rows]

    return ThreadCounts()


def test_an_image_replay_runs_opencv_on_one_thread_with_the_same_results(
    orb_db, small_teach, tmp_path, monkeypatch
) -> None:
    """The loop of a rendered ORB replay runs OpenCV on its own thread and puts the caller's
    count back; the same replay with OpenCV's pool of four threads logs the same ``/control``
    (the timings aside)."""
    import contextlib

    import vortexnav.vision.threads as threads
    from vortexnav.pipeline.replay import ReplayOptions, replay

    scn = tmp_path / "small.toml"
    world = (small_teach.parent / "small.toml").as_posix()
    scn.write_text(f'name = "small"\ndescription = "no obstacle"\nworld = "{world}"\n')
    opts = ReplayOptions(max_time_s=3.0, switch_rule="robust")
    before = cv2.getNumThreads()
    one = _thread_counts()
    replay(orb_db.path, scn, tmp_path / "1.mcap", options=opts, progress=False, sinks=(one,))
    assert one.counts and set(one.counts) == {1}
    assert cv2.getNumThreads() == before

    @contextlib.contextmanager
    def four_threads(n: int = 1):
        cv2.setNumThreads(4)
        try:
            yield
        finally:
            cv2.setNumThreads(before)

    monkeypatch.setattr(threads, "opencv_threads", four_threads)
    pool = _thread_counts()
    replay(orb_db.path, scn, tmp_path / "4.mcap", options=opts, progress=False, sinks=(pool,))
    assert set(pool.counts) == {4}
    assert pool.control == one.control and len(one.control) > 60
