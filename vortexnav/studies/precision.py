"""Match precision against ground truth (simulation only).

For each checked step of an image-front-end replay, the current image is rendered again at the
logged pose (the renderer is deterministic, so it is the image the front-end saw), matched again
with the database's key image (the matcher is deterministic: the same pairs; the step's e is
checked against the logged ``e_px``), and every inlier's key-image point is reprojected into the
current view:

1. its depth is read from the key view's depth buffer, rendered at the key pose in the taught
   world (no obstacles, pan 0, as at teach time); a keypoint on a silhouette whose own pixel is
   sky takes the nearest surface of its 3 x 3 neighbourhood; one with only sky around is skipped;
2. the 3-D point goes through the key camera pose to the world, then into the current camera
   (pose from the simulator at the logged x, y, theta, phi) and through the pinhole model;
3. a reprojection hidden in the current view (the current depth buffer is nearer by more than
   5 % + 0.1 m: an obstacle in front) is counted as occluded and left out.

The error of an inlier is the pixel distance between its matched current point and that
reprojection. A failure of the image front-end is thus told apart from a failure of the
controller: with >= 95 % of inliers within 2 px, the matches are right.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Precision:
    """Per run: errors_px (n,) of every reprojected inlier [px]; steps checked; occluded and
    skipped (sky) inliers; e_mismatch: steps whose re-matched e differs from the logged one."""

    errors_px: np.ndarray
    steps: int
    occluded: int
    skipped: int
    e_mismatch: int

    def within(self, tol_px: float = 2.0) -> float:
        """Fraction of reprojected inliers within ``tol_px`` of their match."""
        return float(np.mean(self.errors_px <= tol_px)) if len(self.errors_px) else math.nan

    @property
    def median_px(self) -> float:
        return float(np.median(self.errors_px)) if len(self.errors_px) else math.nan

    def to_dict(self, tol_px: float = 2.0) -> dict:
        return {
            "inliers_checked": len(self.errors_px),
            "within_2px": self.within(tol_px),
            "median_px": self.median_px,
            "p95_px": float(np.percentile(self.errors_px, 95)) if len(self.errors_px) else None,
            "steps_checked": self.steps,
            "occluded": self.occluded,
            "skipped_sky": self.skipped,
            "e_mismatch_steps": self.e_mismatch,
        }


def metric_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """pybullet's non-linear depth buffer (0..1) -> distance along the optical axis [m]."""
    d = np.asarray(buffer, dtype=np.float64)
    return far * near / (far - (far - near) * d)


def _rot(q_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = q_xyzw
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def reproject(
    key_uv: np.ndarray,
    key_depth: np.ndarray,
    key_pose: tuple[np.ndarray, np.ndarray],
    cur_pose: tuple[np.ndarray, np.ndarray],
    K: np.ndarray,
    far: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Key-image pixels (n, 2) -> (current pixels (n, 2), their depth in the current camera
    (n,) [m], valid (n,) bool: a surface was found under the key pixel). Poses are (position
    (3,), optical-frame quaternion xyzw (4,)) in the world frame; K the (3, 3) intrinsics."""
    uv = np.asarray(key_uv, dtype=float).reshape(-1, 2)
    h, w = key_depth.shape
    cols = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.round(uv[:, 1]).astype(int), 0, h - 1)
    z = key_depth[rows, cols].copy()
    sky = z >= 0.99 * far
    for i in np.flatnonzero(sky):  # silhouette: the nearest surface around the keypoint
        r0, c0 = rows[i], cols[i]
        patch = key_depth[max(0, r0 - 1) : r0 + 2, max(0, c0 - 1) : c0 + 2]
        z[i] = patch.min()
    valid = z < 0.99 * far
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    p_key = np.column_stack(((uv[:, 0] - cx) / fx * z, (uv[:, 1] - cy) / fy * z, z))
    p_world = p_key @ _rot(key_pose[1]).T + key_pose[0]
    p_cur = (p_world - cur_pose[0]) @ _rot(cur_pose[1])
    zc = p_cur[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        proj = np.column_stack((fx * p_cur[:, 0] / zc + cx, fy * p_cur[:, 1] / zc + cy))
    return proj, zc, valid & (zc > 0)


def match_precision(
    recording: str | Path,
    db_path: str | Path,
    *,
    every: int = 1,
    matcher=None,
    tracking=None,
) -> Precision:
    """Reproject the inliers of every ``every``-th step of an image-front-end replay (see the
    module docstring). ``matcher``: a :class:`~vortexnav.vision.MatchSpec` to match with
    instead of the database's (to compare matchers on the same poses; the steps' e then
    differ from the logged ones, and ``e_mismatch`` counts them). ``tracking``: a
    :class:`~vortexnav.vision.tracking.TrackSpec` to match as a replay's front-end with
    tracking does (:class:`~vortexnav.nav.image_frontend.ImageFrontEnd`: every step is
    matched in order, since a tracked step depends on the ones before; ``every`` then only
    thins the steps checked, and the key images a lateral replay also matched, i - 1 and
    i + 1, are matched too); None matches each checked step in full."""
    from vortexnav.database.store import load_database
    from vortexnav.errors import DatabaseError
    from vortexnav.io.reader import Recording
    from vortexnav.sim.simulator import Simulator
    from vortexnav.world.files import parse_scenario, recorded_world

    db = load_database(db_path)
    if db.frontend == "ideal":
        raise DatabaseError(f"{db_path}: an ideal-matching database has no image matches")
    rec = Recording.open(recording)
    meta = rec.metadata["vortexnav"]
    world = recorded_world(meta, meta.get("scenario_file", "world"))
    scn = parse_scenario(meta["scenario"], meta["scenario_file"], world=world)
    df = rec.control_frame()
    frontend = _frontend(db, matcher, tracking)
    also = _also_matched(meta)
    every = max(1, int(every))
    stride = 1 if tracking is not None else every
    cam = world.camera
    key_views: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] = {}
    errors: list[np.ndarray] = []
    occluded = skipped = mismatch = steps = 0
    with Simulator(world) as teach_sim, Simulator(world, scn.obstacles) as sim:
        for i, row in enumerate(df.iloc[::stride].itertuples()):
            k = int(row.key_index)
            sim.reset(float(row.x), float(row.y), float(row.theta), float(row.phi))
            rgb, _ = sim.capture()
            obs = SimpleNamespace(image=rgb)
            m = frontend.match(obs, db.keys[k])
            for o in also:  # the keys the replay matched besides (tracked ones carry state)
                if tracking is not None and 0 <= k + o < db.n_keys:
                    frontend.match(obs, db.keys[k + o])
            if (i * stride) % every:
                continue
            if k not in key_views:
                x, y, th = db.keys[k].pose
                teach_sim.reset(x, y, th, 0.0)
                key_views[k] = (teach_sim.depth_image(), teach_sim.camera_pose_world())
            steps += 1
            e = m.error()
            if abs(e.e_px - float(row.e_px)) > 1e-6 or e.n_matched != row.n_matched:
                mismatch += 1
            if e.n_matched == 0:
                continue
            key_depth, key_pose = key_views[k]
            proj, zc, valid = reproject(
                m.key_uv_px, key_depth, key_pose, sim.camera_pose_world(), cam.K, cam.far
            )
            skipped += int(np.sum(~valid))
            errs, hidden = _errors(m.uv_px, proj, zc, valid, sim.depth_image(), cam)
            occluded += hidden
            errors.append(errs)
    errs = np.concatenate(errors) if errors else np.zeros(0)
    if mismatch:
        log.warning("%s: %d of %d steps re-matched to a different e", recording, mismatch, steps)
    return Precision(errs, steps, occluded, skipped, mismatch)


def _also_matched(meta) -> tuple[int, ...]:
    """The offsets of the key images a replay matched every step besides the current one: the
    lateral task's local map (key images i - 1 and i + 1); none for the paper's task."""
    if meta.get("primary") != "lateral":
        return ()
    from vortexnav.nav.primary import MAP_KEYS

    return tuple(o for o in MAP_KEYS if o != 0)


def _frontend(db, matcher, tracking):
    """The image front-end of a replay of ``db``, its matcher settings replaced by
    ``matcher`` (a MatchSpec) when given."""
    import dataclasses

    from vortexnav.nav.image_frontend import ImageFrontEnd

    if matcher is not None:
        vision = dict(db.vision or {})
        vision["matcher"] = matcher.to_dict()
        db = dataclasses.replace(db, vision=vision)
    return ImageFrontEnd(db, tracking)


def _errors(uv_px, proj, zc, valid, cur_depth, cam) -> tuple[np.ndarray, int]:
    """(errors (k,) [px] of the visible reprojections, inf for one outside the image: a wrong
    match; the number hidden behind a nearer surface)."""
    inside = (
        valid
        & (proj[:, 0] >= 0)
        & (proj[:, 0] <= cam.width - 1)
        & (proj[:, 1] >= 0)
        & (proj[:, 1] <= cam.height - 1)
    )
    idx = np.flatnonzero(inside)
    r = np.round(proj[idx, 1]).astype(int)
    c = np.round(proj[idx, 0]).astype(int)
    hidden = cur_depth[r, c] < zc[idx] - (0.05 * zc[idx] + 0.1)
    good = idx[~hidden]
    outside = valid & ~inside  # a reprojection outside the image is a wrong match
    errs = np.concatenate([np.hypot(*(uv_px[good] - proj[good]).T), np.full(outside.sum(), np.inf)])
    return errs, int(hidden.sum())
