"""Primary tasks: the command of one step from the matches, the pan, the avoidance and v_hat.

A primary task turns the step's observation and matched points into (v, omega, phi_dot), with
avoidance in the null space of its Jacobian. ``"paper"`` is Section IV-A's s1 = [X, integral of
v] with law (13), the default; the navigator calls :func:`vortexnav.core.visual.closed_form_law`
itself for it, so the paper's numbers do not depend on this module. :data:`PRIMARY_TASKS` is the
registry the sweep files (``primary_tasks``) and the reports use; the CLI's ``--primary``
choices are its names and summaries in :data:`vortexnav.nav.choices.PRIMARY_TASK_SUMMARIES`.

- ``lateral`` (:class:`LateralTask`, opt-in): s1 = [X - k sigma, integral of v], sigma = l / z
  the lateral offset l from the key image's line (its pose and heading) over the fixed depth z,
  l from
  a resection of the current image's feature bearings against a local map triangulated from
  the neighbouring key images and their teach poses (:mod:`vortexnav.core.lateral`, which gives
  the law and its checks). As in VT&R (Furgale & Barfoot, J. Field Robotics 2010: local maps
  of the teach pass) and the visual-memory controllers of Royer et al. (IJCV 2007) and Courbon
  et al. (2009) (lateral and angular error to the segment between two key images). It uses the
  current image's matched points (abscissae), the pan angle, the key images' points and the
  teach pass's key poses; nothing of the replay's own pose. With ideal (identity) features
  the local map is triangulated here from the feature ids; with an image database (ORB,
  SIFT) it is the database's feature tracks (version 3, :mod:`vortexnav.vision.tracks`): the
  front-end gives each matched pair's track id, and a robust resection
  (:func:`vortexnav.core.lateral.robust_resect`) tolerates wrong matches.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from vortexnav.core.lateral import (
    MAX_RMS,
    MAX_SIGMA,
    MIN_INLIERS,
    key_line_error,
    lateral_law,
    resect,
    robust_resect,
    triangulate,
)
from vortexnav.core.visual import Command, closed_form_law
from vortexnav.errors import DatabaseError, ParameterError
from vortexnav.nav.choices import PRIMARY_TASK_SUMMARIES
from vortexnav.nav.types import AvoidanceOutput, ImageError, Matches, Observation

LATERAL_GAIN = 2.0  # k: sigma = l / z weighs twice as much as X
MAP_KEYS = (-1, 0, 1)  # the local map of key i: features of key images i-1, i, i+1
MAX_JUMP_M = 5.0  # a resected pose farther than this from the key pose is not trusted
INLIER_PX = 4.0  # image databases: a track's abscissa within this of the pose's [px] is an inlier
RANSAC_SEED = 0  # the robust resection's samples (the same step gives the same pose)
#: image databases: between resected poses the pose is carried by the applied velocities for
#: at most this distance [m] (wheel odometry drifts ~1-2 % of it along the path, 20-40 cm, and
#: 0.3 deg/m of heading bends it ~1 m sideways: still within the 5 m a resection may jump and
#: the 1 m gate a fix is pulled back through; an avoidance detour that keeps the camera off the
#: taught views drives 10-15 m)
ODOMETRY_SPAN_M = 20.0
#: image databases: a resected pose farther than this from the carried one is refused [m] ...
GATE_M = 1.0
#: ... unless the resections were refused this many steps minus one in a row (0.5 s at 30 Hz:
#: then the carried pose is the wrong one)
GATE_STEPS = 15
#: image databases: an accepted resection moves the carried pose this fraction of the way (a
#: first-order filter of ~3 steps: one resection's landmark errors do not jerk the command)
FIX_GAIN = 0.3
#: image databases: a pose carried by odometry leaves a key image (or ends the run at the last
#: one) only this far past the key's normal line per metre carried [m/m]: ~7 times the
#: along-track drift of a wheel odometry (1-1.5 % of the distance), so a carried pose that
#: switches is past the line on the ground too; a resected pose switches at the line itself
CARRIED_SWITCH_MARGIN = 0.1
#: image databases: the switching rule's image test does not leave a key image while the step's
#: pose (resected or carried) is more than this before the key's normal line [m] (key images
#: are ~1.7 m apart: a run of similar images, a long straight towards far posters, otherwise
#: lets the test fire key after key metres early, until no pose is near its key any more)
EARLY_SWITCH_M = 1.0
#: ``lateral_reason`` in ``/control`` (image databases): why the step's resection was not taken,
#: by code (the pose is then carried by odometry when there is one)
LATERAL_REASONS = (
    "",  # 0: a resection taken
    "few_points",  # 1: fewer than MIN_INLIERS matched points in a track
    "few_inliers",  # 2: no pose with MIN_INLIERS inliers
    "degenerate",  # 3: the inliers do not fix the pose
    "residual",  # 4: the inliers' rms above MAX_RMS
    "jump",  # 5: the pose is more than MAX_JUMP_M from the key pose
    "no_matches",  # 6: the front-end gave no matches with track ids
    "gated",  # 7: the resected pose is more than GATE_M from the one carried by odometry
)


class PaperTask:
    """Section IV-A: s1 = [X, integral of v], law (13)."""

    name: ClassVar[str] = "paper"
    revision: ClassVar[int] = 1
    summary: ClassVar[str] = PRIMARY_TASK_SUMMARIES["paper"]

    def __init__(self, db=None, params=None) -> None:
        pass

    def passed(self, obs: Observation, index: int) -> bool:
        return False

    def decides(self, obs: Observation, index: int, has_next: bool) -> bool | None:
        return None

    def command(
        self,
        obs: Observation,
        index: int,
        matches: Matches,
        error: ImageError,
        av: AvoidanceOutput,
        v_integral: float,
        params,
    ) -> tuple[Command, Mapping[str, Any]]:
        cmd = closed_form_law(error.X, error.X_hat, obs.phi, av.alpha, v_integral, params, H=av.H)
        return cmd, {}


class LateralTask:
    """Opt-in variant: s1 = [X - k sigma, integral of v] (:mod:`vortexnav.core.lateral`).

    Each step: the local map of the current key image i (its features and those of keys i-1
    and i+1 seen in at least two of them, triangulated from the teach poses; built once per
    key), a resection of the robot pose from the current features that are in the map (started
    at the last estimate, or at the key pose), and the offset l and heading dtheta to the key's
    line (through the key pose along its heading). The key image is also reached (besides the
    switching rule's test) once the pose crosses the line through the key normal to it
    (:meth:`passed`), as the visual-memory controllers switch; the last key image is reached
    only so while the pose is valid (:meth:`decides`: home at the last key pose). With no
    valid pose
    (fewer than 4 mapped points, residual above ``MAX_RMS``, a pose more than ``MAX_JUMP_M``
    from the key) sigma = dtheta = 0, which is law (13) exactly. Logs ``lateral_sigma``,
    ``lateral_dtheta``, ``lateral_valid``, ``lateral_n`` in ``/control`` (the recording's
    metadata names the task: ``primary = lateral``).

    With an image database (version 3) the map is the database's tracks: the pairs the
    front-end matched with key image i whose key keypoint is in a track give (landmark x, y,
    current abscissa) pairs (``lateral_n`` of them), and :func:`robust_resect` (RANSAC over
    minimal sets, ``INLIER_PX``, seeded) gives the pose or says why there is none. A pose that
    is not valid (fewer than ``MIN_INLIERS`` inliers, degenerate geometry, residual above
    ``MAX_RMS``, or more than ``MAX_JUMP_M`` from the key) is replaced by the last pose
    carried forward by the applied velocities (:meth:`applied`: the robot's odometry) for at
    most ``ODOMETRY_SPAN_M`` of driving; only a step with neither is the paper's task, as
    above. While a carried pose exists a valid resection corrects it by ``FIX_GAIN`` of the
    difference, and one more than ``GATE_M`` away is refused (``gated``) unless
    ``GATE_STEPS`` resections in a row say so; a carried pose switches (:meth:`passed`,
    :meth:`decides`) only ``CARRIED_SWITCH_MARGIN`` per metre carried past the key's normal
    line, and the switching rule's test does not leave a key image while the pose is more than
    ``EARLY_SWITCH_M`` before it. Such runs also log ``lateral_inliers``,
    ``lateral_reason`` (the index of the resection's reason in ``LATERAL_REASONS``: 0 for an
    accepted resection, else :class:`vortexnav.core.lateral.RobustResection`'s reason,
    ``jump``, ``no_matches`` or ``gated``, the pose then carried when ``lateral_valid``) and
    ``lateral_odometry_m`` (the distance carried since the last accepted resection [m]),
    ``lateral_x``, ``lateral_y``, ``lateral_theta`` (the pose the step steered by, resected
    and filtered or carried, in the frame of the database's key poses; zeros when
    ``lateral_valid`` is false) and ``resected_x``, ``resected_y``, ``resected_theta``,
    ``resected_valid`` (the step's robust resection before the jump test, the gate and the
    filter: what the image alone says; zeros and False when it gave no pose).
    """

    name: ClassVar[str] = "lateral"
    #: 5: on image databases a run is not lost while the task holds a pose (:meth:`holds_pose`:
    #: it drives on its carried pose through steps without a matched feature), and the pose is
    #: carried up to ``ODOMETRY_SPAN_M`` = 20 m (was 10);
    #: 4: on image databases a carried pose switches too, ``CARRIED_SWITCH_MARGIN`` per
    #: metre carried past the key's normal line, and the rule's test waits until the pose
    #: is within ``EARLY_SWITCH_M`` of the line (ideal databases as in 2);
    #: 3: on image databases the pose is carried by odometry between resections and the
    #: resections filtered and gated against it (:meth:`applied`), and a key image is left on
    #: a pose of the step's image only;
    #: 2: the last key image is reached at its normal line only (:meth:`decides`); 1 (before)
    #: let the switching rule's image test end the run there too. Part of a run's identity.
    revision: ClassVar[int] = 5
    summary: ClassVar[str] = PRIMARY_TASK_SUMMARIES["lateral"]

    def __init__(self, db, params, k: float = LATERAL_GAIN) -> None:
        frontend = getattr(db, "frontend", "ideal")
        self.tracks = None
        if frontend != "ideal":
            self.tracks = getattr(db, "tracks", None)
            if self.tracks is None or len(self.tracks) < MIN_INLIERS:
                raise DatabaseError(
                    f"{getattr(db, 'path', 'the database')}: the lateral primary task needs "
                    f"the feature tracks of a version-3 image database, and this {frontend} "
                    f"database (version {getattr(db, 'version', '?')}) has none: rebuild it "
                    f"with this version's build-db (vortexnav build-db RECORDING --features "
                    f"{frontend})"
                )
            self.threshold = INLIER_PX / float(db.camera["fx"])
        self.keys = tuple(db.keys)
        self.delta = params.delta
        self.k = k
        self._maps: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._last: np.ndarray | None = None
        self._cache: tuple | None = None
        self._matches: tuple | None = None  # (t_ns, index, Matches, match) of the step
        # image databases: the pose carried by odometry since the last resection (3,), and the
        # distance driven since then [m]; None before the first resected pose
        self._odometry: np.ndarray | None = None
        self._odometry_m = 0.0
        self._gated = 0  # consecutive resections refused as too far from the carried pose

    def observe(self, obs: Observation, index: int, matches: Matches, match=None) -> None:
        """The step's matches with key image ``index`` and ``match(k) -> Matches`` with key
        image k (the navigator gives them before it asks :meth:`decides` and :meth:`passed`):
        an image database's track ids, from key images i - 1, i and i + 1 (``MAP_KEYS``)."""
        self._matches = (obs.t_ns, index, matches, match)

    def _tracked(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(track ids (n,), current abscissae (n,)) of the step's matches with the key images
        of the local map (key i's first; a track matched twice keeps its first pair)."""
        _, _, matches, match = self._matches
        ids, X = [], []
        offsets = (0, *(o for o in MAP_KEYS if o != 0)) if match is not None else (0,)
        for o in offsets:  # key i first
            k = index + o
            if not 0 <= k < len(self.keys):
                continue
            m = matches if o == 0 else match(k)
            if m.track_ids is not None:
                ids.append(np.asarray(m.track_ids, dtype=np.int64))
                X.append(np.asarray(m.XY, dtype=float).reshape(-1, 2)[:, 0])
        ids = np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64)
        X = np.concatenate(X) if X else np.zeros(0)
        keep = ids >= 0
        _, first = np.unique(ids[keep], return_index=True)
        return ids[keep][np.sort(first)], X[keep][np.sort(first)]

    def local_map(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(ids (n,), ground-plane points (n, 2)) of key image ``index``'s local map."""
        if index not in self._maps:
            views = [self.keys[index + o] for o in MAP_KEYS if 0 <= index + o < len(self.keys)]
            seen: dict[int, list[tuple[np.ndarray, float]]] = {}
            for key in views:
                pose = np.asarray(key.pose, dtype=float)
                for fid, xy in zip(np.asarray(key.ids), np.asarray(key.XY), strict=True):
                    seen.setdefault(int(fid), []).append((pose, float(xy[0])))
            ids, pts = [], []
            for fid, obs in sorted(seen.items()):
                if len(obs) >= 2:
                    p = triangulate(np.array([o[0] for o in obs]), [o[1] for o in obs], self.delta)
                    if p is not None:
                        ids.append(fid)
                        pts.append(p)
            self._maps[index] = (np.array(ids, dtype=int), np.array(pts).reshape(-1, 2))
        return self._maps[index]

    def _pose(self, obs: Observation, index: int) -> tuple[np.ndarray | None, int]:
        """(the resected robot pose (3,), or None; mapped points seen), once per step."""
        return self._estimate(obs, index)[:2]

    def _estimate(self, obs: Observation, index: int) -> tuple:
        """(pose or None, points, inliers, reason, the step's valid resection or None) of the
        step, computed once."""
        if self._cache is not None and self._cache[:2] == (obs.t_ns, index):
            return self._cache[2:]
        if self.tracks is not None:
            out = self._track_pose(obs, index)
        else:
            out = (*self._ideal_pose(obs, index), None, None, None)
        self._last = out[0]
        self._cache = (obs.t_ns, index, *out)
        if self.tracks is not None and out[3] == "":
            self._odometry, self._odometry_m = np.array(out[0], dtype=float), 0.0
        return out

    def applied(self, v: float, omega: float, dt: float) -> None:
        """The velocities the platform applied over the last ``dt`` [s] (v [m/s], omega
        [rad/s]: the robot's odometry, no pose of the platform's): on image databases they
        carry the last pose forward (unicycle, heading at mid-step), so a step with no
        resection taken still has a pose within ``ODOMETRY_SPAN_M`` of driving."""
        if self._odometry is None:
            return
        x, y, th = self._odometry
        mid = th + 0.5 * omega * dt
        self._odometry = np.array(
            [x + v * dt * np.cos(mid), y + v * dt * np.sin(mid), th + omega * dt]
        )
        self._odometry_m += abs(v) * dt

    def _track_pose(self, obs: Observation, index: int) -> tuple:
        """(pose or None, points, inliers, reason, the robust resection's pose or None) from
        the tracks of the step's matches."""
        if not self._matches or self._matches[:2] != (obs.t_ns, index):
            return None, 0, 0, "no_matches", None
        ids, X = self._tracked(index)
        pts = self.tracks.landmarks(ids)[:, :2]
        key_pose = np.asarray(self.keys[index].pose, dtype=float)
        start = self._last if self._last is not None else key_pose
        if np.hypot(*(start[:2] - key_pose[:2])) > MAX_JUMP_M:
            start = key_pose
        res = robust_resect(
            pts, X, obs.phi, start, self.delta, threshold=self.threshold, seed=RANSAC_SEED
        )
        raw = res.pose if res.valid else None
        n_in = int(res.inliers.sum())
        reason = res.reason if not res.valid else ""
        if res.valid and np.hypot(*(res.pose[:2] - key_pose[:2])) > MAX_JUMP_M:
            reason = "jump"
        carried = self._carried(key_pose)
        if reason:
            return carried, len(X), n_in, reason, raw
        if carried is None:
            self._gated = 0
            return res.pose, len(X), n_in, "", raw
        d = res.pose - carried
        d[2] = np.arctan2(np.sin(d[2]), np.cos(d[2]))
        if np.hypot(d[0], d[1]) > GATE_M and self._gated + 1 < GATE_STEPS:
            self._gated += 1
            return carried, len(X), n_in, "gated", raw
        self._gated = 0
        return carried + FIX_GAIN * d, len(X), n_in, "", raw

    def _carried(self, key_pose: np.ndarray) -> np.ndarray | None:
        """The pose carried by odometry from the last resection (None: none yet, driven more
        than ``ODOMETRY_SPAN_M`` since, or more than ``MAX_JUMP_M`` from ``key_pose``)."""
        if self._odometry is None or self._odometry_m > ODOMETRY_SPAN_M:
            return None
        if np.hypot(*(self._odometry[:2] - key_pose[:2])) > MAX_JUMP_M:
            return None
        return self._odometry.copy()

    def _ideal_pose(self, obs: Observation, index: int) -> tuple[np.ndarray | None, int]:
        """(pose or None, mapped points seen) from the ideal features' ids."""
        ids, pts = self.local_map(index)
        feats = obs.features
        key_pose = np.asarray(self.keys[index].pose, dtype=float)
        pose, n = None, 0
        if feats is not None and len(ids):
            _, i_map, i_cur = np.intersect1d(
                ids, np.asarray(feats.ids), assume_unique=True, return_indices=True
            )
            n = len(i_map)
            start = self._last if self._last is not None else key_pose
            if np.hypot(*(start[:2] - key_pose[:2])) > MAX_JUMP_M:
                start = key_pose
            res = resect(pts[i_map], np.asarray(feats.XY)[i_cur, 0], obs.phi, start, self.delta)
            if (
                res is not None
                and res.rms <= MAX_RMS
                and np.hypot(*(res.pose[:2] - key_pose[:2])) <= MAX_JUMP_M
            ):
                pose, n = res.pose, res.n
        return pose, n

    def estimate(self, obs: Observation, index: int, z: float) -> tuple[float, float, bool, int]:
        """(sigma = l / z (dimensionless), dtheta [rad], valid, mapped points used) for the
        fixed depth z [m]."""
        pose, n = self._pose(obs, index)
        if pose is None:
            return 0.0, 0.0, False, n
        lat, dth, _ = key_line_error(pose, np.asarray(self.keys[index].pose, dtype=float))
        return float(np.clip(lat / z, -MAX_SIGMA, MAX_SIGMA)), dth, True, n

    def _measured(self, obs: Observation, index: int) -> bool:
        """Whether the step's pose rests on this step's image: a resection taken (image
        databases), any pose (ideal ones); a pose carried by odometry does not."""
        return self._estimate(obs, index)[3] in ("", None)

    def _margin(self, obs: Observation, index: int) -> float:
        """How far past a key's normal line the step's pose must be to switch [m]: 0 for a
        pose of this step's image (a resection taken; any pose of an ideal database), else
        ``CARRIED_SWITCH_MARGIN`` per metre carried by odometry since the last resection."""
        if self._measured(obs, index):
            return 0.0
        return CARRIED_SWITCH_MARGIN * self._odometry_m

    def _along(self, obs: Observation, index: int) -> float | None:
        """How far the step's pose is past key ``index``'s normal line [m] (< 0: before it;
        None: no pose)."""
        pose, _ = self._pose(obs, index)
        if pose is None:
            return None
        return key_line_error(pose, np.asarray(self.keys[index].pose, dtype=float))[2]

    def _past_line(self, obs: Observation, index: int) -> bool | None:
        """Whether the step's pose is past key ``index``'s normal line by :meth:`_margin`
        (None: no pose)."""
        along = self._along(obs, index)
        return None if along is None else bool(along > self._margin(obs, index))

    def passed(self, obs: Observation, index: int) -> bool:
        """The pose has crossed the line through key ``index`` normal to its heading: the key
        image is reached (the visual-memory controllers' switching). A pose of this step's
        image switches at the line; one carried by odometry only ``CARRIED_SWITCH_MARGIN``
        per metre carried past it (a switch cannot be undone, and a carried pose is only as
        good as its last fix; but a robot that passes a key image while its features are
        lost must not wait there for them)."""
        return bool(self._past_line(obs, index))

    def decides(self, obs: Observation, index: int, has_next: bool) -> bool | None:
        """Home at the last key pose: at the last key image (``has_next`` false) with a valid
        pose, the key image is reached exactly when :meth:`passed` (the pose crosses the key's
        normal line, a carried one by its margin), and the switching rule's image test does
        not count. At any other key image of an image database, False while the pose is more
        than ``EARLY_SWITCH_M`` before the key's normal line (:meth:`_not_yet`); None (the
        rule's test or :meth:`passed`) otherwise.

        Why: the last key image is where the run ends and where Delta is measured. While the
        lateral term turns the robot back onto the key's line, e falls slowly on the final
        straight and a heading correction can make it rise by a few hundredths of a pixel
        just under tau, 2.2 m before the key (3 of 250 two-box layouts in revision 1 ended
        2.2-2.3 m from home that way). At any other key image an early switch only hands
        over to the next key image, so the paper's test is kept there, but on image
        databases not metres early: there an early switch leaves the robot with a key
        image, and a local map, it is too far from to resect (a cascade of switches 2-9 m
        early ended two of 100 drawn D runs with the features lost)."""
        if has_next:
            return self._not_yet(obs, index)
        return self._past_line(obs, index)

    def holds_pose(self, obs: Observation, index: int) -> bool:
        """Whether an image database's step has a pose, resected or carried by odometry (the
        run is not lost while it has: the task drives on it through steps without a matched
        feature). False on ideal databases: their runs are lost, as the paper's, when no
        feature matches."""
        return self.tracks is not None and self._pose(obs, index)[0] is not None

    def _not_yet(self, obs: Observation, index: int) -> bool | None:
        """False (key image ``index`` is not left) on an image database whose step pose is
        more than ``EARLY_SWITCH_M`` before the key's normal line; None (the switching rule's
        test or :meth:`passed`) otherwise, and always on ideal databases."""
        if self.tracks is None:
            return None
        along = self._along(obs, index)
        return False if along is not None and along < -EARLY_SWITCH_M else None

    def command(
        self,
        obs: Observation,
        index: int,
        matches: Matches,
        error: ImageError,
        av: AvoidanceOutput,
        v_integral: float,
        params,
    ) -> tuple[Command, Mapping[str, Any]]:
        sigma, dth, valid, n = self.estimate(obs, index, params.z)
        cmd = lateral_law(
            error.X, error.X_hat, sigma, dth, obs.phi, av.alpha, v_integral, params, self.k, H=av.H
        )
        extra = {
            "lateral_sigma": sigma,
            "lateral_dtheta": dth,
            "lateral_valid": valid,
            "lateral_n": n,
        }
        if self.tracks is not None:  # image databases only: the ideal runs' fields unchanged
            pose, _, n_in, reason, resected = self._estimate(obs, index)
            extra.update(
                lateral_inliers=n_in,
                lateral_reason=LATERAL_REASONS.index(reason),
                lateral_odometry_m=self._odometry_m if valid else 0.0,
            )
            extra.update(_pose_fields("lateral", pose))
            extra.update(_pose_fields("resected", resected), resected_valid=resected is not None)
        return cmd, extra


def _pose_fields(prefix: str, pose: np.ndarray | None) -> dict[str, float]:
    """``{prefix}_x``, ``_y``, ``_theta`` of a pose (3,) [m, rad], its heading wrapped; zeros
    for None (/control carries no NaN: a flag says whether there is one)."""
    if pose is None:
        return {f"{prefix}_x": 0.0, f"{prefix}_y": 0.0, f"{prefix}_theta": 0.0}
    th = math.atan2(math.sin(pose[2]), math.cos(pose[2]))  # in (-pi, pi], as /control's theta
    return {f"{prefix}_x": float(pose[0]), f"{prefix}_y": float(pose[1]), f"{prefix}_theta": th}


#: every primary task by name; "paper" first (the default)
PRIMARY_TASKS: dict[str, type] = {task.name: task for task in (PaperTask, LateralTask)}


def make_primary(name: str, db, params) -> LateralTask | None:
    """The primary task called ``name`` for database ``db``: None for ``"paper"`` (the
    navigator's own law (13) call), else an instance. ParameterError for an unknown name,
    DatabaseError for a database the task cannot use."""
    if name not in PRIMARY_TASKS:
        raise ParameterError(f"primary must be one of {', '.join(PRIMARY_TASKS)}, got {name!r}")
    return None if name == "paper" else PRIMARY_TASKS[name](db, params)
