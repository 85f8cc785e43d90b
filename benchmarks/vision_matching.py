"""Image front-end cost per step and the replay's real-time factor with image features
(issue 12's benchmark).

On the textured world's teach frames (320 x 240): detection and matching time per frame for
ORB and SIFT (each frame against the key image 20 frames, 1.3 m, earlier: a typical replay
distance), the descriptor matches and the checked pairs. Then one replay of scenario A on an ORB
database with the per-stage time split, and its real-time factor (simulated / wall-clock).
Target: >= 1 (real time) at 320 x 240 on a 2-core machine. Run it on an idle machine (uptime
load < 1.5) for meaningful numbers; it prints the load it ran under.

    python benchmarks/vision_matching.py [--work DIR] [--frames 200]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    from vortexnav.database import build_database
    from vortexnav.io.reader import Recording, decode_jpeg
    from vortexnav.replay import ReplayOptions, replay
    from vortexnav.teach import teach
    from vortexnav.vision import DetectorSpec, ImageMatcher, Intrinsics

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default=None, help="folder for teach.mcap / db (kept)")
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--switch-rule", default="matched-set")
    args = parser.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="vortexnav-vision-bench-"))
    teach_file = work / "teach.mcap"
    if not teach_file.is_file():
        teach(ROOT / "datasets" / "worlds" / "textured.toml", teach_file, force=True)
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    rec = Recording.open(teach_file)
    imgs = [decode_jpeg(bytes(m.data)) for _, _, m in rec.messages(["/camera/image"])]
    imgs = imgs[: args.frames + 20]
    calib = next(m for _, _, m in rec.messages(["/camera/calibration"]))
    intr = Intrinsics(calib.K[0], calib.K[4], calib.K[2], calib.K[5])
    for kind in ("orb", "sift"):
        fe = ImageMatcher(intr, DetectorSpec(kind))
        keys = [fe.keypoints(im) for im in imgs[: len(imgs) - 20]]
        det_ms, match_ms, n_put, n_in = [], [], [], []
        for i in range(20, len(imgs)):
            t0 = time.perf_counter()
            cur = fe.keypoints(imgs[i])
            t1 = time.perf_counter()
            pairs = fe.matcher.match(cur, keys[i - 20])
            t2 = time.perf_counter()
            det_ms.append(1e3 * (t1 - t0))
            match_ms.append(1e3 * (t2 - t1))
            n_put.append(pairs.n_matched)
            n_in.append(pairs.n_inliers)
        print(
            f"{kind}: detect {np.median(det_ms):.1f} ms, match + check {np.median(match_ms):.1f}"
            f" ms (medians over {len(det_ms)} frames); {np.mean([len(k) for k in keys]):.0f} "
            f"keypoints, {np.mean(n_put):.0f} descriptor matches, {np.mean(n_in):.0f} checked "
            "pairs 1.3 m apart"
        )
    db = work / "db-orb"
    if not (db / "database.json").is_file():
        build_database(teach_file, db, force=True, features="orb")
    t0 = time.perf_counter()
    r = replay(
        db,
        ROOT / "datasets" / "scenarios" / "textured" / "A.toml",
        work / "replay.mcap",
        options=ReplayOptions(switch_rule=args.switch_rule),
        force=True,
        progress=False,
    )
    wall = time.perf_counter() - t0
    sim = r.steps / 30.0
    print(
        f"replay A (orb, {args.switch_rule}): {r.steps} steps = {sim:.1f} s simulated in "
        f"{wall:.1f} s wall: real-time factor {sim / wall:.2f} ({r.stop_reason})"
    )
    for stage, s in sorted(r.timings_s.items(), key=lambda kv: -kv[1]):
        print(f"  {stage:10s} {1e3 * s / r.steps:6.2f} ms/step")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
