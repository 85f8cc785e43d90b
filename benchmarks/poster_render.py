"""Cost and fidelity of the textured world's posters painted in numpy (``vortexnav.sim.posters``).

    python benchmarks/poster_render.py [--poses 300] [--rounds 2] [--pairs 40] [--json FILE]

On ``--poses`` poses spread along the textured world's taught path (pan 0, as a teach drive):

- the main-thread CPU time of ``Simulator.capture`` [ms] (``time.thread_time``, median over
  the poses, best of ``--rounds`` rounds in a rotated order) of: the fast path with painted
  posters (the default), the fast path with the posters drawn by the tiny renderer (ground
  compositing and sphere culling only: the path before the painter), the reference path
  (``fast_render=False``) and the paper world's fast path (no posters);
- the image difference of the fast path against the reference at those poses, on the grey
  levels: mean absolute difference, fraction of pixels more than 2 and 8 levels apart, and the
  fraction of the reference's poster pixels with the same body id in the fast mask;
- ORB match precision on the fast path's images (``vortexnav.studies.precision.reproject``
  with ``depth_image`` as ground truth): ``--pairs`` key views on the path (pan 0) matched
  with current views 0.3-1.0 m to the side, 0-0.3 rad off the heading; the fraction of inliers
  whose reprojection lies within 2 px of their match.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import pybullet as p

ROOT = Path(__file__).resolve().parent.parent
TEXTURED = ROOT / "datasets" / "scenarios" / "textured" / "A.toml"
PAPER = ROOT / "datasets" / "scenarios" / "A.toml"


def _sim(scenario: Path, mode: str):
    from vortexnav.sim import Simulator
    from vortexnav.world import load_scenario

    scn = load_scenario(scenario)
    sim = Simulator(scn.world, scn.obstacles, fast_render=mode != "reference")
    if mode == "renderer posters":  # the fast path as it was: the renderer draws the posters
        sim._posters = None
        for bid in sim._poster_ids:
            p.changeVisualShape(bid, -1, rgbaColor=[1, 1, 1, 1], physicsClientId=sim._cid)
    return sim


def _capture_ms(sim, arcs: np.ndarray) -> float:
    times = []
    for s in arcs:
        sim.reset_on_path(float(s))
        t0 = time.thread_time()
        sim.capture()
        times.append(time.thread_time() - t0)
    return 1e3 * statistics.median(times)


def timings(n_poses: int, rounds: int) -> dict:
    cases = {
        "painted posters": (TEXTURED, "fast"),
        "renderer posters": (TEXTURED, "renderer posters"),
        "reference": (TEXTURED, "reference"),
        "paper world": (PAPER, "fast"),
    }
    sims = {k: _sim(*v) for k, v in cases.items()}
    arcs = np.linspace(0.0, sims["painted posters"].world.path.length, n_poses, endpoint=False)
    best = {k: [] for k in cases}
    names = list(cases)
    for r in range(rounds):
        for k in names[r % len(names) :] + names[: r % len(names)]:
            best[k].append(_capture_ms(sims[k], arcs))
    for s in sims.values():
        s.close()
    return {k: {"capture_cpu_ms": min(v), "readings": v} for k, v in best.items()}


def image_difference(n_poses: int) -> dict:
    ref, fast = _sim(TEXTURED, "reference"), _sim(TEXTURED, "fast")
    arcs = np.linspace(0.0, ref.world.path.length, n_poses, endpoint=False)
    mean_abs, off2, off8, agree = [], [], [], []
    for s in arcs:
        ref.reset_on_path(float(s))
        fast.reset_on_path(float(s))
        a, seg_a = ref.capture()
        b, seg_b = fast.capture()
        d = np.abs(a.astype(float).mean(axis=2) - b.astype(float).mean(axis=2))
        mean_abs.append(d.mean())
        off2.append(np.mean(d > 2))
        off8.append(np.mean(d > 8))
        poster = np.isin(seg_a, ref._poster_ids)
        if poster.any():
            agree.append(np.mean(seg_a[poster] == seg_b[poster]))
    ref.close()
    fast.close()
    return {
        "mean_abs_grey": float(np.mean(mean_abs)),
        "max_frame_mean_abs_grey": float(np.max(mean_abs)),
        "frac_px_over_2": float(np.mean(off2)),
        "frac_px_over_8": float(np.mean(off8)),
        "poster_seg_agree": float(np.mean(agree)),
    }


def orb_precision(n_pairs: int, seed: int = 5) -> dict:
    from vortexnav.core.camera import Intrinsics
    from vortexnav.studies.precision import reproject
    from vortexnav.vision.features import DetectorSpec
    from vortexnav.vision.frontend import ImageMatcher

    sim = _sim(TEXTURED, "fast")
    cam = sim.world.camera
    matcher = ImageMatcher(
        Intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy), DetectorSpec()
    )
    rng = np.random.default_rng(seed)
    errors = []
    for s in np.linspace(0.0, sim.world.path.length, n_pairs, endpoint=False):
        sim.reset_on_path(float(s))
        key_rgb, _ = sim.capture()
        key_rgb = key_rgb.copy()
        key_depth, key_pose = sim.depth_image(), sim.camera_pose_world()
        key = matcher.keypoints(key_rgb)
        lateral = rng.choice([-1, 1]) * rng.uniform(0.3, 1.0)
        st = sim.reset_on_path(float(s) + rng.uniform(-0.5, 0.5), lateral)
        sim.reset(st.x, st.y, st.theta + rng.uniform(-0.3, 0.3))
        rgb, _ = sim.capture()
        m = matcher.match_image(rgb, key, key_rgb)
        if m.error.n_matched == 0:
            continue
        proj, _, valid = reproject(
            m.pairs.key_uv_px, key_depth, key_pose, sim.camera_pose_world(), cam.K, cam.far
        )
        errors.append(np.hypot(*(m.pairs.uv_px[valid] - proj[valid]).T))
    sim.close()
    e = np.concatenate(errors) if errors else np.zeros(0)
    return {
        "pairs": n_pairs,
        "inliers_checked": len(e),
        "within_2px": float(np.mean(e <= 2.0)) if len(e) else None,
        "median_px": float(np.median(e)) if len(e) else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    out = {
        "timings": timings(a.poses, a.rounds),
        "image_difference": image_difference(a.poses),
        "orb_precision": orb_precision(a.pairs),
    }
    for k, v in out["timings"].items():
        print(f"{k:>18}: {v['capture_cpu_ms']:.2f} ms per capture  {v['readings']}")
    print("image difference:", json.dumps(out["image_difference"]))
    print("ORB precision:", json.dumps(out["orb_precision"]))
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
