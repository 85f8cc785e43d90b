"""How noisy is the image error the switching rule reads, and where does each rule fire?

Two measurements on an image (ORB / SIFT) database:

1. Replay noise. From a replay's ``/control`` (the key image of each step) and ``/camera/image``,
   each step's frame is matched again with its key image (the database's front-end, the same
   pairs as the replay's) and the candidate image errors are computed: the paper's mean e, the
   median and a trimmed mean of the per-feature distances, the change of the mean on the
   features matched at both steps, and a Lucas-Kanade tracker (the matched corners tracked from
   step to step with a forward-backward check, re-anchored to the descriptor matches when
   tracks are lost). Printed per candidate: the step-to-step |Δe| median and 90th percentile
   over the steps whose key image is the same as the previous step's, both matched.
2. Approach. The teach frames from key pose k-1 to key pose k+1, each matched with key image k
   (a drive through the key pose with real matching noise and known ground truth): for every
   rule of :mod:`vortexnav.nav.switching`, the along-track distance still to go to key pose k
   when the rule fires (median and largest |to go| over the keys; + before the pose).

    python benchmarks/switch_signal.py --db DB --teach TEACH.mcap [--replay A.mcap] [--json F]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

import numpy as np

TRIM = 0.2  # trimmed mean: the largest 20 % of the distances left out
LAST_KEY_PAST = 40  # the last key: this many teach frames past its pose (the loop's start)


def _frontend(db):
    from vortexnav.nav.image_frontend import ImageFrontEnd

    return ImageFrontEnd(db)


def _obs(t_ns: int, rgb: np.ndarray):
    """A minimal observation carrying only an image (what the image front-end reads)."""
    from types import SimpleNamespace

    return SimpleNamespace(t_ns=t_ns, image=rgb)


def _trimmed(d: np.ndarray) -> float:
    d = np.sort(d)
    k = max(1, math.ceil((1 - TRIM) * len(d)))
    return float(d[:k].mean())


class LKTracker:
    """The matched corners of the previous step tracked into this frame (pyramidal
    Lucas-Kanade, forward-backward check), keyed by their key-image keypoint index; the
    descriptor matches fill in the ids that are not tracked and replace all tracks when fewer
    than half of them survive (re-anchoring)."""

    def __init__(self, fb_px: float = 0.5) -> None:
        self.fb_px = fb_px
        self.reset()

    def reset(self) -> None:
        self.gray = None
        self.pts: dict[int, np.ndarray] = {}

    def update(self, gray: np.ndarray, m, key_uv: dict[int, np.ndarray]) -> float | None:
        import cv2

        tracked: dict[int, np.ndarray] = {}
        if self.gray is not None and self.pts:
            ids = np.array(list(self.pts))
            p0 = np.array([self.pts[i] for i in ids], dtype=np.float32).reshape(-1, 1, 2)
            p1, st, _ = cv2.calcOpticalFlowPyrLK(self.gray, gray, p0, None, winSize=(15, 15))
            p0b, st2, _ = cv2.calcOpticalFlowPyrLK(gray, self.gray, p1, None, winSize=(15, 15))
            fb = np.hypot(*(p0b - p0).reshape(-1, 2).T)
            ok = st.ravel().astype(bool) & st2.ravel().astype(bool) & (fb < self.fb_px)
            tracked = {int(i): p1.reshape(-1, 2)[k] for k, i in enumerate(ids) if ok[k]}
        fresh = {int(i): np.asarray(u, float) for i, u in zip(m.ids, m.uv_px, strict=True)}
        if len(tracked) < 0.5 * max(len(self.pts), 1) or len(tracked) < 4:
            pts = fresh
        else:
            pts = {**fresh, **tracked}
        self.gray, self.pts = gray, pts
        if not pts:
            return None
        d = [np.hypot(*(pts[i] - key_uv[i])) for i in pts if i in key_uv]
        return float(np.median(d)) if d else None


def _rendered(rec, df):
    """(t_ns, key index, RGB frame) of each step, rendered again at its logged pose and pan (the
    renderer is deterministic: the frame the front-end saw, not the recorded JPEG)."""
    from vortexnav.sim.simulator import Simulator
    from vortexnav.world.files import parse_scenario, recorded_world

    meta = rec.metadata["vortexnav"]
    world = recorded_world(meta, meta.get("scenario_file", "world"))
    scn = parse_scenario(meta["scenario"], meta["scenario_file"], world=world)
    with Simulator(world, scn.obstacles) as sim:
        for row in df.itertuples():
            sim.reset(float(row.x), float(row.y), float(row.theta), float(row.phi))
            yield int(row.t_ns), int(row.key_index), sim.capture()[0]


def _teach_frames(teach_path: str, poses: np.ndarray) -> list[np.ndarray]:
    """The teach drive's frames rendered again at its poses (pan 0), without obstacles."""
    from vortexnav.io.reader import Recording
    from vortexnav.sim.simulator import Simulator
    from vortexnav.world.files import recorded_world

    meta = Recording.open(teach_path).metadata["vortexnav"]
    out = []
    with Simulator(recorded_world(meta, meta["world_file"])) as sim:
        for x, y, th in poses:
            sim.reset(float(x), float(y), float(th), 0.0)
            out.append(sim.capture()[0])
    return out


def replay_noise(db_path: str, replay_path: str) -> dict:
    """Step-to-step |Δe| of each candidate over one replay (see the module docstring)."""
    from vortexnav.core.matching import image_expansion, median_distance
    from vortexnav.database.store import load_database
    from vortexnav.io.reader import Recording
    from vortexnav.vision.features import to_gray

    db = load_database(db_path)
    fe = _frontend(db)
    rec = Recording.open(replay_path)
    df = rec.control_frame()
    rows, lk, last_key, prev = [], LKTracker(), None, None
    for t, k, rgb in _rendered(rec, df):
        m = fe.match(_obs(t, rgb), db.keys[k])
        if k != last_key:
            lk.reset()
            prev = None
        key_uv = {int(i): u for i, u in enumerate(np.asarray(db.keys[k].uv_px, float))}
        e = m.error()
        row = {"t": int(t), "key": k, "n": e.n_matched}
        if e.n_matched:
            d = m.distances()
            row.update(mean=e.e_px, median=median_distance(m.uv_px, m.key_uv_px))
            row["trimmed"] = _trimmed(d[1])
            row["expansion"] = image_expansion(m.uv_px, m.key_uv_px)
            if prev is not None:
                common, i_p, i_n = np.intersect1d(prev[0], d[0], return_indices=True)
                if len(common):
                    row["common_delta"] = float(np.mean(d[1][i_n] - prev[1][i_p]))
                    row["common_median_delta"] = float(np.median(d[1][i_n] - prev[1][i_p]))
            prev = d
        else:
            prev = None
        row["lk"] = lk.update(to_gray(rgb), m, key_uv)
        rows.append(row)
        last_key = k
    return {"rows": rows, "stats": _noise_stats(rows)}


def _noise_stats(rows: list[dict]) -> dict:
    """|Δe| of each candidate from step to step (same key image, both steps matched), as it is
    and about the local trend (each change less the median of the 5 changes around it)."""
    deltas: dict[str, list[float | None]] = {}
    for name in ("mean", "median", "trimmed", "lk"):
        deltas[name] = [None] + [
            b[name] - a[name]
            if a["key"] == b["key"] and a.get(name) is not None and b.get(name) is not None
            else None
            for a, b in itertools.pairwise(rows)
        ]
    for name in ("common_delta", "common_median_delta"):
        deltas[name] = [r.get(name) for r in rows]
    out = {}
    for name, d in deltas.items():
        out[name] = _pct([abs(v) for v in d if v is not None])
        res = []
        for i in range(2, len(d) - 2):
            win = d[i - 2 : i + 3]
            same_key = len({r["key"] for r in rows[i - 2 : i + 3]}) == 1
            if same_key and all(v is not None for v in win):
                res.append(abs(d[i] - float(np.median(win))))
        out[name + "_detrended"] = _pct(res)
    return out


def _pct(x: list[float]) -> dict:
    if not x:
        return {"n": 0}
    a = np.asarray(x)
    return {
        "n": len(a),
        "median_px": float(np.median(a)),
        "p90_px": float(np.percentile(a, 90)),
        "max_px": float(a.max()),
    }


def approach(db_path: str, teach_path: str, rules: list[str], tau_px: float) -> dict:
    """Where each rule fires on the teach drive through each key pose (module docstring)."""
    from vortexnav.database.store import load_database
    from vortexnav.nav.switching import SwitchStep, make_switch_rule
    from vortexnav.studies.textured import taught_path

    db = load_database(db_path)
    fe = _frontend(db)
    poses = taught_path(teach_path)
    images = _teach_frames(teach_path, poses)
    kp = db.key_poses
    frame_of = [int(np.argmin(np.hypot(*(poses[:, :2] - p[:2]).T))) for p in kp]
    fired: dict[str, list[float]] = {r: [] for r in rules}
    for k in range(1, db.n_keys):
        lo = frame_of[k - 1]
        if k + 1 < db.n_keys:
            frames = list(range(lo + 1, frame_of[k + 1] + 1))
        else:  # the last key pose closes the loop: drive on over the first teach frames
            frames = list(range(lo + 1, len(images))) + list(range(1, LAST_KEY_PAST))
        seq = [fe.match(_obs(i, images[i]), db.keys[k]) for i in frames]
        x, y, th = kp[k]
        c, s = math.cos(th), math.sin(th)
        to_go = [(x - poses[i, 0]) * c + (y - poses[i, 1]) * s for i in frames]
        for name in rules:
            rule = make_switch_rule(name, tau_px)
            has_next = k + 1 < db.n_keys
            for m, g in zip(seq, to_go, strict=True):
                d = rule.update(SwitchStep(m, m.error(), has_next, lambda: None))
                if d.reached:
                    fired[name].append(g)
                    break
            else:
                fired[name].append(float("nan"))
    out = {}
    for name, g in fired.items():
        a = np.asarray(g)
        ok = a[np.isfinite(a)]
        out[name] = {
            "fired": int(ok.size),
            "keys": int(a.size),
            "to_go_median_m": float(np.median(ok)) if ok.size else None,
            "abs_to_go_max_m": float(np.abs(ok).max()) if ok.size else None,
            "last_key_to_go_m": float(a[-1]),
            "to_go_m": [float(v) for v in a],
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", required=True)
    ap.add_argument("--teach")
    ap.add_argument("--replay")
    ap.add_argument("--rules", default="raw,median,matched-set,robust")
    ap.add_argument("--tau-px", type=float, default=10.0)
    ap.add_argument("--json")
    a = ap.parse_args()
    res: dict = {}
    if a.replay:
        res["replay_noise"] = replay_noise(a.db, a.replay)
        print(json.dumps(res["replay_noise"]["stats"], indent=1))
    if a.teach:
        res["approach"] = approach(a.db, a.teach, a.rules.split(","), a.tau_px)
        for name, r in res["approach"].items():
            print(name, {k: v for k, v in r.items() if k != "to_go_m"})
    if a.json:
        if "replay_noise" in res:
            res["replay_noise"] = {"replay": Path(a.replay).name, **res["replay_noise"]}
            del res["replay_noise"]["rows"]  # the per-step values: too many to keep
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
