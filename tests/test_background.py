"""The background recorder: a child process writes the same bytes as the plain
recorder, errors reach the caller, and nothing half-written is left under the target's name."""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from vortexnav.errors import OutputError, OutputExistsError
from vortexnav.io.background import (
    IMAGE_SLOTS,
    BackgroundRecorder,
    DeferredFrame,
    background_available,
    open_recorder,
)
from vortexnav.io.reader import Recording
from vortexnav.io.writer import Recorder

pytestmark = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="needs fork"
)

TF = [
    ("world", "base_link", np.array([1.0, 2.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0])),
    ("base_link", "scanner", (0.3, 0.0, 0.2), (0.0, 0.0, 0.0, 1.0)),
]
BOXES = [("purple", (4.0, 1.2), (2.0, 0.4, 1.0), 0.5, (0.5, 0.0, 0.5))]


def frame(k: int, shape=(24, 32, 3)) -> np.ndarray:
    rng = np.random.default_rng(k)
    return rng.integers(0, 256, shape, dtype=np.uint8)


def write(rec, steps: int = 3 * IMAGE_SLOTS) -> None:
    """Every kind of call, over more steps than the ring has slots (so slots are reused)."""
    rec.metadata("vortexnav", {"seed": 7})
    rec.attachment("scenario.toml", b"x = 1\n")
    rec.scene(0, BOXES)
    for k in range(steps):
        t = k * 33_333_333
        rec.image(t, frame(k))
        rec.key_image(t, _jpeg(k))
        rec.image(t, frame(k, (8, 8, 3)), topic="/camera/small", format="png")
        rec.calibration(t, width=32, height=24, fx=20.0, fy=20.0, cx=15.5, cy=11.5)
        ranges = np.full(11, np.inf)
        ranges[3:6] = 2.0 - 0.01 * k
        rec.scan(t, ranges, -math.pi / 2, math.pi / 2)
        rec.transforms(t, TF)
        rec.pose(t, 0.06 * k, 0.01 * k, 0.002 * k)
        rec.json("/camera/features", t, {"ids": [1, 2], "uv_px": [0.5 * k, 1.0, 2.0, 3.0]})
        rec.control(t, {"step": k, "v": 2.0, "ok": True}, require=())
        rec.grid(t, np.full((30, 30), 0.1 * k), cell_size=0.1, lateral=1.5)
        rec.vortex(t, (0.1, 1.0), 0.2, 0.5)
        rec.flush()


def _jpeg(k: int) -> bytes:
    from vortexnav.io.messages import compressed_image

    return compressed_image(0, frame(50 + k % 2)).data


def test_the_same_calls_give_the_same_bytes(tmp_path):
    with Recorder(tmp_path / "plain.mcap") as rec:
        write(rec)
    with BackgroundRecorder(tmp_path / "bg.mcap") as rec:
        write(rec)
    plain = (tmp_path / "plain.mcap").read_bytes()
    assert (tmp_path / "bg.mcap").read_bytes() == plain
    with Recording(tmp_path / "bg.mcap") as r:
        assert r.metadata["vortexnav"]["seed"] == "7"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bg.mcap", "plain.mcap"]


def test_more_frames_than_slots_between_flushes_do_not_block(tmp_path):
    """The child frees only the slots of frames it was sent: when the ring is full, the queued
    frames go to it first (else the parent would wait for ever)."""
    frames = [frame(k) for k in range(3 * IMAGE_SLOTS)]
    with BackgroundRecorder(tmp_path / "bg.mcap") as rec:
        for k, f in enumerate(frames):
            rec.image(k, f)  # no flush at all
    with Recorder(tmp_path / "plain.mcap") as rec:
        for k, f in enumerate(frames):
            rec.image(k, f)
    assert (tmp_path / "bg.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()


def test_calls_go_to_the_child_in_batches_of_several_steps(tmp_path, monkeypatch):
    """One pipe write per ``SEND_FRAMES`` frames when the child keeps up (a step here takes
    5 ms, as a render would: the child has encoded the frames by the next batch)."""
    import time

    import vortexnav.io.background as bg

    sent = []
    monkeypatch.setattr(
        bg.BackgroundRecorder, "_send", _spy_send(bg.BackgroundRecorder._send, sent)
    )
    steps = 6 * bg.SEND_FRAMES
    with BackgroundRecorder(tmp_path / "bg.mcap") as rec:
        for k in range(steps):
            rec.image(k, frame(k))
            rec.pose(k, 0.1 * k, 0.0, 0.0)
            rec.flush()
            time.sleep(0.005)
    assert len(sent) == steps // bg.SEND_FRAMES + 1  # the batches and the close
    with Recorder(tmp_path / "plain.mcap") as rec:
        for k in range(steps):
            rec.image(k, frame(k))
            rec.pose(k, 0.1 * k, 0.0, 0.0)
    assert (tmp_path / "bg.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()


def _gated_renderer(gate):
    """A renderer whose making waits for ``gate``: a child slow to start (its imports, the
    simulator of its log images)."""
    if not gate.wait(60):
        raise RuntimeError("the test never opened the gate")
    return lambda view: frame(view)


def _grids(rec, steps: int) -> None:
    for k in range(steps):
        rec.grid(k, np.full((200, 200), 0.01 * k), cell_size=0.1, lateral=10.0)
        rec.pose(k, 0.1 * k, 0.0, 0.0)
        rec.flush()


def test_a_child_slow_to_start_does_not_stop_the_parent(tmp_path, monkeypatch):
    """What the pipe cannot take waits in the parent: the parent logs 6 MB (six pipes' worth)
    while the child has not read a byte, then the file holds the same bytes as the plain
    recorder's; beyond ``PENDING_BYTES`` the parent waits for the child (the same bytes)."""
    import functools

    import vortexnav.io.background as bg

    def stuck(signum, frame_):
        raise AssertionError("the parent waited for a child that had not started")

    monkeypatch.setattr(bg, "SEND_CALLS", 2)  # a batch per step
    with Recorder(tmp_path / "plain.mcap") as rec:
        _grids(rec, 20)
    plain = (tmp_path / "plain.mcap").read_bytes()
    for capped, out in ((False, "bg.mcap"), (True, "capped.mcap")):
        if capped:
            monkeypatch.setattr(bg, "PENDING_BYTES", 1 << 20)
        gate = multiprocessing.get_context("fork").Event()
        renderer = functools.partial(_gated_renderer, gate)
        with BackgroundRecorder(tmp_path / out, renderer=renderer) as rec:
            if not capped:
                previous = signal.signal(signal.SIGALRM, stuck)
                signal.alarm(20)
                try:
                    _grids(rec, 20)
                finally:
                    signal.alarm(0)
                    signal.signal(signal.SIGALRM, previous)
                assert rec._pending_bytes > 4 << 20  # waiting here, not in a blocked write
                gate.set()
            else:
                opener = threading.Timer(0.5, gate.set)  # the parent waits for it
                opener.start()
                _grids(rec, 20)
                assert rec._pending_bytes <= 1 << 20
                opener.join()
        assert (tmp_path / out).read_bytes() == plain


def _spy_send(method, calls: list):
    def wrapped(self, data):
        calls.append(len(data))
        return method(self, data)

    return wrapped


def test_an_error_in_the_child_is_raised_in_the_parent_and_nothing_is_left(tmp_path):
    out = tmp_path / "r.mcap"
    with pytest.raises(ValueError, match="'v' is nan"), BackgroundRecorder(out) as rec:
        rec.control(0, {"step": 0, "v": 1.0}, require=())
        rec.control(1, {"step": 1, "v": math.nan}, require=())
        for k in range(2, 40):  # the parent goes on until the error comes back
            rec.image(k, frame(k))
            rec.flush()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="time goes back"), BackgroundRecorder(out) as rec:
        rec.pose(5, 0.0, 0.0, 0.0)
        rec.pose(4, 0.0, 0.0, 0.0)
    assert list(tmp_path.iterdir()) == []


def test_the_error_is_raised_again_by_later_calls(tmp_path):
    rec = BackgroundRecorder(tmp_path / "r.mcap")
    rec.pose(5, 0.0, 0.0, 0.0)
    rec.pose(4, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="time goes back"):
        rec.close()
    with pytest.raises(ValueError, match="time goes back"):
        rec.pose(6, 0.0, 0.0, 0.0)
    assert rec.closed and list(tmp_path.iterdir()) == []


def test_an_exception_in_the_block_keeps_the_previous_target(tmp_path):
    out = tmp_path / "r.mcap"
    out.write_bytes(b"previous")
    with pytest.raises(KeyError), BackgroundRecorder(out, force=True) as rec:
        write(rec, steps=2)
        raise KeyError("boom")
    assert out.read_bytes() == b"previous"
    assert list(tmp_path.iterdir()) == [out]


def test_output_checks_are_at_once(tmp_path):
    out = tmp_path / "r.mcap"
    out.write_bytes(b"x")
    with pytest.raises(OutputExistsError):
        BackgroundRecorder(out)
    with pytest.raises(ValueError, match="compression"):
        BackgroundRecorder(tmp_path / "s.mcap", compression="gzip")


def test_a_dead_child_is_an_output_error_and_nothing_is_left(tmp_path):
    out = tmp_path / "r.mcap"
    with pytest.raises(OutputError, match="writer process ended"), BackgroundRecorder(out) as rec:
        rec.pose(0, 0.0, 0.0, 0.0)
        rec.flush()
        os.kill(rec._proc.pid, signal.SIGKILL)
        rec._proc.join()
        for k in range(1, 3 * IMAGE_SLOTS):
            rec.image(k, frame(k))
            rec.flush()
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_open_recorder_writes_inline_with_sinks_or_threads(tmp_path, monkeypatch):
    with open_recorder(tmp_path / "a.mcap") as rec:  # threads left by earlier tests count
        assert isinstance(rec, BackgroundRecorder) == background_available()
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    with open_recorder(tmp_path / "a2.mcap") as rec:
        assert isinstance(rec, BackgroundRecorder)
    monkeypatch.undo()
    with open_recorder(tmp_path / "b.mcap", background=False) as rec:
        assert type(rec) is Recorder
    with open_recorder(tmp_path / "c.mcap", sinks=[_NullSink()]) as rec:
        assert type(rec) is Recorder
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)  # a second thread, whatever ran before
    t.start()
    try:
        with open_recorder(tmp_path / "d.mcap", background=True) as rec:
            assert type(rec) is Recorder  # a fork would copy a process with two threads
    finally:
        stop.set()
        t.join()


class _NullSink:
    def add_channel(self, *args) -> None:
        pass

    def log(self, *args) -> None:
        pass


def test_a_replay_written_in_the_background_is_byte_identical(database, tmp_path, monkeypatch):
    from pathlib import Path

    import vortexnav.io.background as bg
    from vortexnav.pipeline.replay import ReplayOptions, replay

    monkeypatch.setattr(bg, "background_available", lambda: True)  # whatever ran before
    made = []
    monkeypatch.setattr(bg.BackgroundRecorder, "flush", _spy(bg.BackgroundRecorder.flush, made))

    scenario = Path(__file__).resolve().parent.parent / "datasets" / "scenarios" / "A.toml"
    opts = ReplayOptions(max_time_s=1.0)
    runs = {}
    for background in (False, True):
        out = tmp_path / f"{background}.mcap"
        runs[background] = replay(
            database.path, scenario, out, options=opts, progress=False, background=background
        )
    assert runs[True].steps == runs[False].steps == 30
    assert len(made) >= 2 * 30  # the background run went through the child (two batches a step)
    assert (tmp_path / "True.mcap").read_bytes() == (tmp_path / "False.mcap").read_bytes()


def _spy(method, calls: list):
    def wrapped(self):
        calls.append(1)
        return method(self)

    return wrapped


def test_child_encodes_after_the_parent_used_opencvs_thread_pool(tmp_path) -> None:
    """A parent that has run OpenCV's parallel code (its thread pool exists; the replay's
    feature pass uses OpenCV) forks the writer: the child, which has none of the pool's threads,
    must still encode and finish (a forked child that reconfigures the pool, cv2.setNumThreads,
    was seen to wait for ever). In a subprocess, so that a hang fails this test, not the suite."""
    import subprocess
    import sys

    script = f"""
import cv2, numpy as np
from vortexnav.io.background import BackgroundRecorder
img = np.random.default_rng(0).integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
for _ in range(3):
    cv2.GaussianBlur(cv2.cvtColor(img, cv2.COLOR_RGB2BGR), (9, 9), 3)
with BackgroundRecorder({str(tmp_path / "cv.mcap")!r}) as rec:
    for k in range(6):
        rec.image(k, img[:240, :320].copy())
        rec.flush()
"""
    proc = subprocess.run([sys.executable, "-c", script], timeout=120, capture_output=True)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    with Recording(tmp_path / "cv.mcap") as rec:
        assert sum(1 for _ in rec.messages(["/camera/image"])) == 6


def _counting_renderer():
    """A renderer whose n-th render is frame(100 + n): rendering a key twice would show."""
    renders = iter(range(100, 10_000))
    return lambda view: frame(next(renders) + 0 * view)


def test_deferred_frames_are_rendered_by_the_child_once_per_key(tmp_path):
    keys = [0, 0, 0, 1, 1, 2, 2, 2, 2, 3]
    with BackgroundRecorder(tmp_path / "bg.mcap", renderer=_counting_renderer) as rec:
        assert rec.renders_frames
        for k, key in enumerate(keys):
            rec.image(k, DeferredFrame(key, key))
            rec.pose(k, 0.1 * k, 0.0, 0.0)
            rec.flush()
    with Recorder(tmp_path / "plain.mcap") as rec:
        for k, key in enumerate(keys):
            rec.image(k, frame(100 + key))  # the key-th render
            rec.pose(k, 0.1 * k, 0.0, 0.0)
    assert (tmp_path / "bg.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()


def test_a_deferred_frame_without_a_renderer_is_an_output_error(tmp_path):
    target = tmp_path / "bg.mcap"
    with pytest.raises(OutputError, match="without a renderer"):
        with BackgroundRecorder(target) as rec:
            assert not rec.renders_frames
            rec.image(0, DeferredFrame(0, None))
    assert not target.exists()


def test_an_analytic_replay_with_its_images_rendered_by_the_writer_is_byte_identical(
    database, tmp_path, monkeypatch
):
    """The analytic mode's log images rendered in the writer's process from the scene views
    (a moving obstacle in view, two image periods a second) give the file the replay writes
    when it renders them itself, and the replay's own simulator then has no camera."""
    import vortexnav.io.background as bg
    from vortexnav.nav import platform as plat
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.world import Scenario
    from vortexnav.world.files import Obstacle, load_world
    from vortexnav.world.motion import Motion

    monkeypatch.setattr(bg, "background_available", lambda: True)  # whatever ran before
    world = load_world(Path(__file__).resolve().parent.parent / "datasets/worlds/paper.toml")
    x, y, th = database.keys[0].pose
    ahead = (
        x + 4.0 * math.cos(th) - 1.5 * math.sin(th),
        y + 4.0 * math.sin(th) + 1.5 * math.cos(th),
    )
    walker = Obstacle("walker", ahead, (0.5, 0.5, 1.7), motion=Motion(velocity=(0.0, -0.8)))
    scenario = Scenario("walker", world, (walker,))
    cameras = []
    init = plat.SimPlatform.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        cameras.append(self.sim.camera)

    monkeypatch.setattr(plat.SimPlatform, "__init__", spy)
    opts = ReplayOptions(vision="analytic", max_time_s=3.0)
    for background in (False, True):
        replay(
            database.path, scenario, tmp_path / f"{background}.mcap", options=opts, progress=False,
            background=background,
        )  # fmt: skip
    assert cameras == [True, False]
    assert (tmp_path / "True.mcap").read_bytes() == (tmp_path / "False.mcap").read_bytes()
    with Recording(tmp_path / "True.mcap") as rec:
        jpegs = {bytes(m.data) for _, _, m in rec.messages(["/camera/image"])}
    assert len(jpegs) == 6  # 3 s at 2 Hz


def test_the_writer_renders_the_log_images_only_of_analytic_runs_without_image_noise():
    """Image noise draws from the run's generator and changes what is logged, rendered mode
    needs its frames in the loop, and a run without images has none: the loop renders (or
    not) as before in each of those."""
    from vortexnav.nav.noise import NoiseSpec
    from vortexnav.pipeline.replay import ReplayOptions, _log_image_renderer
    from vortexnav.world import load_scenario

    scn = load_scenario(Path(__file__).resolve().parent.parent / "datasets/scenarios/A.toml")
    assert callable(_log_image_renderer(ReplayOptions(vision="analytic"), scn))
    scan_noise = NoiseSpec(scan_sigma_m=0.02)  # noise, but none on the image
    assert callable(_log_image_renderer(ReplayOptions(vision="analytic", noise=scan_noise), scn))
    for opts in (
        ReplayOptions(),
        ReplayOptions(vision="analytic", image_rate_hz=0.0),
        ReplayOptions(vision="analytic", noise=NoiseSpec(image_sigma=2.0)),
        ReplayOptions(vision="analytic", noise=NoiseSpec(blur_px=1.0)),
    ):
        assert _log_image_renderer(opts, scn) is None
