"""One run of a sweep in a worker process: teach (once per world), build the database, replay,
evaluate, cache."""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import asdict
from pathlib import Path
from typing import Any

from vortexnav.errors import VortexnavError
from vortexnav.io.atomic import atomic_write_text
from vortexnav.io.reader import file_sha256
from vortexnav.provenance import code_sha256, platform_fingerprint
from vortexnav.sweep.cache import cached_metrics
from vortexnav.sweep.plan import RunTask, TeachTask, world_text_with_seed

log = logging.getLogger(__name__)


class ControlRows:
    """A recorder sink (:class:`vortexnav.io.writer.Recorder` ``sinks``) that keeps the
    ``/control`` messages as written, so that a run's metrics are computed without reading the
    recording back: :meth:`frame` is ``Recording.control_frame`` of the file, value for value
    (the same JSON bytes, decoded)."""

    def __init__(self) -> None:
        self.times: list[int] = []
        self.rows: list[dict] = []

    def add_channel(self, topic: str, *schema) -> None:
        return None

    def log(self, topic: str, t_ns: int, data: bytes) -> None:
        if topic == "/control":
            self.times.append(int(t_ns))
            self.rows.append(json.loads(data))

    def frame(self):
        """The ``/control`` table: ``t_ns``, then the fields, one row per step."""
        import numpy as np
        import pandas as pd

        df = pd.DataFrame.from_records(self.rows, columns=list(self.rows[0]) if self.rows else None)
        df.insert(0, "t_ns", np.asarray(self.times, dtype=np.int64))
        return df

    def metrics(self, db, scenario, result, truth=None):
        """The :class:`~vortexnav.evaluate.metrics.RunMetrics` of the replay whose
        :class:`~vortexnav.pipeline.replay.ReplayResult` is ``result``, as
        :func:`vortexnav.evaluate.recordings.run_metrics` computes them from the file (with
        ``truth``, the teach recording: against the key images' true poses)."""
        from vortexnav.evaluate.metrics import compute_metrics
        from vortexnav.evaluate.recordings import measured_key_poses

        return compute_metrics(
            self.frame(), measured_key_poses(db, truth), bool(result.completed),
            stop_reason=result.stop_reason,
            taught_xy=scenario.world.path.points, closed_path=True,
        )  # fmt: skip


def one_opencv_thread() -> None:
    """Run OpenCV on this worker's thread alone. The sweep's workers fill the cores, so
    OpenCV's own thread pool in each only adds its synchronisation: measured on an image D
    sweep, 14 % more CPU a draw with it, the same results without it. Set for the whole
    worker process, so that building the databases runs on one thread too (a replay's and a
    teach drive's loops set it themselves: :func:`vortexnav.vision.threads.loop_threads`)."""
    import cv2

    if cv2.getNumThreads() != 1:
        cv2.setNumThreads(1)


def _prepare_teach(task: TeachTask, world_src: str) -> dict:
    """Worker: teach and build the database for one feature seed (skipped when present)."""
    from vortexnav.database.store import load_database
    from vortexnav.pipeline.teach import teach_database

    one_opencv_thread()

    wdir = Path(task.teach_file).parent
    wdir.mkdir(parents=True, exist_ok=True)
    if task.feature_seed is not None:
        text = world_text_with_seed(world_src, task.feature_seed)
        wfile = Path(task.world_file)
        if not wfile.is_file() or wfile.read_text() != text:
            atomic_write_text(wfile, text)
    text = (
        world_src
        if task.feature_seed is None
        else world_text_with_seed(world_src, task.feature_seed)
    )
    try:
        db = load_database(task.db_dir)
        if db.world_sha256 == hashlib.sha256(text.encode()).hexdigest():
            if db.frontend == task.features:
                return {"db_dir": task.db_dir, "status": "cached"}
            log.warning("database %s: another front-end; teaching again", task.db_dir)
        else:
            log.warning("database %s: taught in another world; teaching again", task.db_dir)
    except VortexnavError:
        pass
    if task.features != "ideal":
        _teach_image_database(task)
        return {"db_dir": task.db_dir, "status": "ok"}
    # a light teach recording and the database built from the drive's frames in memory: the
    # key images of teach + build-db on a full recording, for half of their CPU time
    teach_database(
        task.world_file, task.teach_file, task.db_dir, vision=task.vision, force=True,
        renderer=task.renderer,
    )  # fmt: skip
    return {"db_dir": task.db_dir, "status": "ok"}


def _teach_image_database(task: TeachTask) -> None:
    """Worker: ``vortexnav teach`` (a full recording: the images and /tf the image front-end
    and its feature tracks read) and ``vortexnav build-db --features`` of one feature draw."""
    from vortexnav.nav.noise import OdometryDrift
    from vortexnav.pipeline.build_db import build_database
    from vortexnav.pipeline.teach import teach

    rate = {} if task.teach_dt_s is None else {"dt": task.teach_dt_s}
    if task.teach_odometry:  # the drift's random walk drawn per feature draw
        drift = OdometryDrift(**dict(task.teach_odometry))
        rate |= {"odom_drift": drift, "seed": task.feature_seed or 0}
    teach(
        task.world_file, task.teach_file, progress=False, force=True, vision=task.vision,
        renderer=task.renderer, **rate,
    )  # fmt: skip
    build_database(task.teach_file, task.db_dir, features=task.features, force=True)


def _teach_and_run(task: TeachTask, world_src: str, first: RunTask | None) -> tuple[dict, dict]:
    """Worker: teach one feature draw (:func:`_prepare_teach`) and replay its first run in the
    same process (its world is then generated once: :mod:`vortexnav.world` keeps it). Returns
    (teach status, the run's row or {} when there is none)."""
    status = _prepare_teach(task, world_src)
    return status, (run_task(first, task.world_file) if first is not None else {})


def run_task(task: RunTask, world_file: str) -> dict:
    """Worker: one replay + its metrics. Never raises: failures are returned as rows."""
    run_dir = Path(task.run_dir)
    row: dict[str, Any] = {
        "run_id": task.run_id,
        "scenario": task.scenario_name,
        "feature_seed": task.feature_seed,
        "seed": task.seed,
        "avoidance": task.avoidance,
        "switch_rule": task.switch_rule,
        "safety_stop": task.safety_stop,
        "primary": task.primary,
        "vision": task.vision,
        **dict(task.params),
    }
    done = run_dir / "metrics.json"
    mcap = run_dir / "replay.mcap"
    one_opencv_thread()
    if done.is_file() or mcap.is_file():
        cached, why = cached_metrics(task, done, mcap)
        if cached is not None:
            return {**row, **cached, "status": "ok", "error": "", "cached": True}
        log.warning("run %s: cached result not reused (%s); replaying it again", task.run_id, why)
    try:
        from vortexnav.database.store import load_database
        from vortexnav.nav.noise import NoiseSpec
        from vortexnav.params import Params
        from vortexnav.pipeline.replay import ReplayOptions, replay
        from vortexnav.world.files import load_world, parse_scenario

        world = load_world(world_file)
        scenario = parse_scenario(task.scenario_text, task.scenario_file, world)
        opts = ReplayOptions(
            params=Params().replace(**dict(task.params)),
            avoidance=task.avoidance,
            seed=task.seed,
            max_time_s=task.max_time_s,
            switch_rule=task.switch_rule,
            vision=task.vision,
            image_rate_hz=task.image_rate_hz if task.vision == "analytic" else None,
            safety_stop=task.safety_stop,
            primary=task.primary,
            log=task.log,
            noise=NoiseSpec(**dict(task.noise)) if task.noise else None,
            renderer=task.renderer,
        )
        run_dir.mkdir(parents=True, exist_ok=True)
        # the database loaded and verified once for the replay and its metrics (~10 ms each);
        # its folder as the task names it, so the recording's db_path stays the same string
        db = load_database(task.db_dir)
        db_arg = db if str(db.path) == task.db_dir else task.db_dir
        kept = ControlRows()  # the metrics from memory, not from the recording read back
        r = replay(db_arg, scenario, mcap, options=opts, force=True, progress=False, sinks=(kept,))
        metrics = kept.metrics(db, scenario, r, truth=task.truth_file).to_dict()
        atomic_write_text(
            done,
            json.dumps(
                {
                    "recording_sha256": file_sha256(mcap),
                    "metrics": metrics,
                    "task": asdict(task),
                    "code_sha256": code_sha256(),
                    "platform": platform_fingerprint(),
                },
                sort_keys=True,
                indent=1,
            ),
        )
        return {**row, **metrics, "status": "ok", "error": "", "cached": False}
    except Exception as err:  # a failing run is a result, not the end of the sweep
        log.warning("run %s failed: %s", task.run_id, err)
        return {**row, "status": "failed", "error": f"{type(err).__name__}: {err}", "cached": False}
