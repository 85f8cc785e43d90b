"""The values that flow between the navigator's parts (pure data, numpy arrays, SI units).

A :class:`~vortexnav.nav.platform.Platform` turns the world into an :class:`Observation`; the
:class:`~vortexnav.nav.navigator.Navigator` turns one into a :class:`NavOutput`: the command of
law (13) and every variable of the step, which the run logger writes as one ``/control`` record.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from vortexnav.core.camera import Intrinsics
from vortexnav.core.matching import ImageError, pairs_error
from vortexnav.core.visual import Command

__all__ = [
    "Applied",
    "AvoidanceOutput",
    "Command",
    "Contact",
    "Features",
    "ImageError",
    "Intrinsics",
    "Matches",
    "NavOutput",
    "Observation",
    "ObstacleState",
    "Pose2D",
    "ScanData",
]


class Pose2D(NamedTuple):
    """Pose of R in the world frame: x, y [m], theta [rad] (CCW positive, z up)."""

    x: float
    y: float
    theta: float


class Applied(NamedTuple):
    """What the platform applied over one period: v [m/s], omega, phi_dot [rad/s] (after its
    limits, e.g. the pan range) and the resulting pan phi [rad]."""

    v: float
    omega: float
    phi_dot: float
    phi: float


class Contact(NamedTuple):
    """collision: the robot touches an obstacle; min_clearance: smallest robot-obstacle distance
    [m] (negative when penetrating, capped by the platform; finite)."""

    collision: bool
    min_clearance: float


@dataclass(frozen=True, eq=False)
class Features:
    """Point features detected in one image.

    Attributes:
        ids: (n,) integer identities (the world's feature indices for ideal features), increasing.
        uv: (n, 2) pixel coordinates (column, row) [px].
        XY: (n, 2) normalized coordinates (X right, Y down).
    """

    ids: np.ndarray
    uv: np.ndarray
    XY: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True, eq=False)
class ScanData:
    """One planar scan.

    Attributes:
        angles: (n_rays,) [rad] in the scanner frame, 0 forward, CCW positive.
        ranges: (n_rays,) [m], +inf where nothing was hit.
        points_robot: (n_hit, 2) hit points in the robot frame as (x' to the RIGHT, z' FORWARD)
            from R [m], what :func:`vortexnav.core.grid.occupancy` takes.
    """

    angles: np.ndarray
    ranges: np.ndarray
    points_robot: np.ndarray


class ObstacleState(NamedTuple):
    """An obstacle at one instant (the simulator's truth): its scenario name, its centre x, y
    [m] (world frame), size (sx, sy, sz) [m], yaw [rad], color (rgb 0..1) and velocity vx, vy
    [m/s] (0 when it stands still)."""

    name: str
    x: float
    y: float
    size: tuple[float, float, float]
    yaw: float
    color: tuple[float, float, float] | None
    vx: float
    vy: float

    def box(self) -> tuple:
        """(name, center_xy, size, yaw, color): the box of ``/obstacles``."""
        return (self.name, (self.x, self.y), self.size, self.yaw, self.color)


@dataclass(frozen=True, eq=False)
class Observation:
    """Everything a platform senses at one instant ``t_ns`` (integer ns from the run's start).

    Attributes:
        t_ns: time of the observation [ns].
        pose: pose of R in the world frame (ground truth in simulation, recorded pose otherwise).
        phi: camera pan angle [rad].
        scan: the range scan.
        features: point features of ``image`` (ideal ones in simulation); None when the platform
            provides only the image (an image front-end then detects its own).
        image: (H, W, 3) uint8 RGB camera frame, or None when the platform renders none at this
            step (e.g. an analytic vision mode).
        camera: the pinhole intrinsics of ``image`` and ``features``.
        contact: contact state, None when the platform cannot sense it (a recording).
        transforms: the TF tree (parent, child, translation (3,), quaternion xyzw (4,)) to log,
            or None.
        image_jpeg: the encoded frame when the platform has it (a recording), logged as is.
        obstacles: every obstacle where it is at ``t_ns`` (ground truth) when the scenario has
            a moving one; None otherwise (static obstacles are the scenario's).
    """

    t_ns: int
    pose: Pose2D
    phi: float
    scan: ScanData
    features: Features | None
    image: np.ndarray | None
    camera: Intrinsics
    contact: Contact | None = None
    transforms: Sequence[tuple[str, str, np.ndarray, np.ndarray]] | None = None
    image_jpeg: bytes | None = None
    obstacles: Sequence[ObstacleState] | None = None


@dataclass(frozen=True, eq=False)
class Matches:
    """Point pairs matched between the current image I and a key image I^: row i of the current
    arrays matches row i of the key arrays.

    Attributes:
        ids: (n,) identities of the matched points, increasing (the feature ids for ideal
            matching, the key image's keypoint indices for an image front-end): the matched-set
            switching rule compares the distances of the same ids across steps.
        uv_px, key_uv_px: (n, 2) pixel coordinates in I and I^ [px].
        XY, key_XY: (n, 2) normalized coordinates in I and I^.
        info: extra per-match numbers to log in ``/control`` (e.g. ``n_inliers``, ``match_ms``).
        track_ids: (n,) the feature track of each pair's key-image point (a version-3 image
            database's tracks, :mod:`vortexnav.vision.tracks`), -1 where it is in no track;
            None when the database has no tracks (ideal matching: the ids are the features').
    """

    ids: np.ndarray
    uv_px: np.ndarray
    key_uv_px: np.ndarray
    XY: np.ndarray
    key_XY: np.ndarray
    info: Mapping[str, Any] = field(default_factory=dict)
    track_ids: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ids)

    def error(self) -> ImageError:
        """X, X^, e and the number of matches (:func:`vortexnav.core.matching.pairs_error`)."""
        return pairs_error(self.uv_px, self.key_uv_px, self.XY, self.key_XY)

    def distances(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (n,), pixel distance between I and I^ of each pair (n,) [px])."""
        d = np.asarray(self.uv_px, dtype=float) - np.asarray(self.key_uv_px, dtype=float)
        return self.ids, np.hypot(d[:, 0], d[:, 1])


class AvoidanceOutput(NamedTuple):
    """What an avoidance method gives for one scan.

    alpha: heading the controller avoids along [rad]; H: activation in [0, 1] of law (13);
    mu: (n_z, n_x) obstacle weights of the grid; f: (2,) vortex field (x' right, z' forward);
    alpha_field: the heading of the field itself (logged even when the method ignores it).
    """

    alpha: float
    H: float
    mu: np.ndarray
    f: np.ndarray
    alpha_field: float


@dataclass(frozen=True, eq=False)
class NavOutput:
    """One step of the navigator.

    Attributes:
        command: output of law (13) (v [m/s], omega, phi_dot [rad/s]).
        key_index: index of the key image the command was computed against.
        next_key_index: the target from the next step on (differs after a switch).
        switched: the key image ``key_index`` was reached (or skipped) at this step.
        done: the last key image has been reached.
        fallback: the switching rule's fallback condition held (the fallback variant only).
        error: X, X^, e [px] and the number of matched points against ``key_index``.
        avoidance: alpha, H, mu, f and the field's heading.
        phi: the pan angle the law used [rad].
        v_hat: the desired linear velocity [m/s].
        v_integral: the integral of (v_hat - v) dt the law used [m].
        extra: more ``/control`` fields (front-end numbers such as ``n_inliers``).
        holds_pose: the primary task navigates on a pose of its own this step (the lateral
            task on an image database: resected or carried by odometry), so a step without a
            matched feature is not lost; False for the paper's method.
        topics: more JSON topics of the step, ``{topic: message}`` (the obstacle observer's
            ``/tracks``); empty for the paper's method.
    """

    command: Command
    key_index: int
    next_key_index: int
    switched: bool
    done: bool
    fallback: bool
    error: ImageError
    avoidance: AvoidanceOutput
    phi: float
    v_hat: float
    v_integral: float
    extra: Mapping[str, Any] = field(default_factory=dict)
    topics: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    holds_pose: bool = False
