"""The pybullet world: kinematic unicycle with a pan camera and a planar range scanner.

Every pybullet call carries ``physicsClientId``, so several simulators can live in one process.
The simulation is purely kinematic: poses are set with ``resetBasePositionAndOrientation`` and
``resetJointState`` after integrating the unicycle exactly; ``stepSimulation`` is never called.

Bodies:

- ground: a big thin visual-only box (GEOM_PLANE has no visual in the tiny renderer), top at z = 0;
- features: visual-only spheres (no collision shape: the scanner and contacts never see them),
  created in one ``batchPositions`` call;
- posters (textured worlds): visual-only two-sided quads, each with its own generated texture
  (``vortexnav.world.textures``), loaded with ``loadTexture`` / ``changeVisualShape``;
- obstacles: boxes with collision and visual shapes, collision group ``OBSTACLE_GROUP``;
- robot: a multibody whose base link is the collision box and whose link 0 is the camera, on a
  REVOLUTE pan joint about the vertical axis, ``delta`` ahead of R at the camera height.

Determinism: the same world, obstacles and commands give bit-identical images, scans and poses
(single-threaded ray casts, no physics stepping, no randomness).

The render path spends pybullet's tiny renderer only on what the camera can see; what
the controller sees (the segmentation mask of the spheres, hence every feature) is unchanged:

- **ground compositing**: the camera is level and the ground is flat and lit by a directional
  light, so it is one flat colour (measured at construction by one reference render; compositing
  is off when the ground pixels are not one colour). The ground body is hidden from the renderer
  (alpha 0 makes the tiny renderer skip a body) and numpy paints the empty pixels that lie on
  the ground box's top face, column by column: row v is ground when
  v + 1/2 >= cy + fy h / t_max(u), t_max(u) the depth [m] at which the column's ground ray
  leaves the box (or the far plane). The image differs from a rendered ground only on the
  horizon row where the renderer's own rounding ties (measured: < 1 pixel per frame), and where
  a box meets the ground (the renderer's z-fight there is gone);
- **frustum culling**: every sphere whose bounding sphere (radius with a margin) lies outside the
  view frustum is hidden (alpha 0) for that frame: it covers no pixel, so nothing changes, but
  the renderer no longer transforms its mesh. In textured worlds so is every sphere a poster
  in front hides wholly (:meth:`PosterPainter.covered`: its image box inside the poster's
  image and texture, the poster nearer by 5 cm; the poster is painted over it anyway): about
  half of the spheres in view there, 1.2 ms of the renderer's 5.4 ms a frame, for 0.8 ms of
  numpy that the painting then reuses;
- **posters painted in numpy** (textured worlds, :mod:`vortexnav.sim.posters`): the poster
  bodies are hidden (alpha 0) and each poster in view is painted after the render, its texture
  warped by the homography of its plane (the renderer's pixel convention and nearest texel),
  lit as the renderer lights that side, and drawn where it is nearer than the depth buffer
  (z-buffered against everything rendered and against the other posters, clipped at the near
  plane); its pixels carry its body id in the mask, and :meth:`Simulator.depth_image` paints
  its depth. Against the reference render on 300 poses along the textured world's path
  (benchmarks/poster_render.py): mean absolute difference 0.0002 grey levels, 3e-6 of the
  pixels more than 2 levels apart (ties of a sphere crossing a poster's plane, to float32
  rounding), 99.9998 % of the poster pixels with the reference's body id; the spheres'
  features the same but where such a tie moves one pixel (2 frames in 120, centroids within
  0.05 px). Cost per capture (main-thread CPU, median over the 300 poses, measured on a shared
  machine): 11.2 ms painted against 12.5 ms with the renderer drawing the posters, 29.7 ms for
  the reference path and 8.9 ms for the paper world; the painting itself 1.2 ms per frame (13
  posters in view on average). ORB on the painted images: 96.0 % of 2479 inliers within 2 px
  of their reprojection (40 key views, current views 0.3-1 m aside).

With ``camera.renderer = "numpy"`` (a world's ``[camera]`` table) the spheres and boxes are
not drawn by the tiny renderer either but ray-cast in numpy (:mod:`vortexnav.sim.raster`: true
spheres, the same pixel and depth conventions), so a frame never goes through pybullet's frame
buffers; the posters and the ground are painted over it as above.

``Simulator(..., fast_render=False)`` renders the reference way (everything drawn), for tests.
``Simulator(..., camera=False)`` builds no visual body of the features or posters and never
renders (the analytic vision mode without images: the spheres would only cost their creation).
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vortexnav.errors import ParameterError, VortexnavError
from vortexnav.io.topics import Q_PAN_TO_OPTICAL  # xyzw of _R_OPT
from vortexnav.sim._pybullet import import_pybullet
from vortexnav.sim.posters import PosterPainter
from vortexnav.sim.raster import Boxes, Raster
from vortexnav.world.files import Obstacle, World

p = import_pybullet()
log = logging.getLogger(__name__)
OBSTACLE_GROUP = 1
SCAN_CULL_MARGIN_M = 0.1
"""Widening of an obstacle's footprint circle when the scan decides which rays may hit it [m]
(pybullet's box shapes have their collision margin inside the box; this is far above it)."""
ROBOT_GROUP = 2
OCCLUSION_TESTS = ("boxes", "raytest")
"""How :meth:`Simulator.analytic_features` tests occlusion by obstacles: ``boxes`` (the default:
the slab test in numpy against the boxes the renderer draws) or ``raytest`` (one pybullet
rayTestBatch against the collision boxes, which carry pybullet's collision margin)."""
CLEARANCE_CAP_M = 10.0
"""``contact().min_clearance`` is capped here: the value when no obstacle is within 10 m (or the
scenario has none), so it is always finite (JSON-safe)."""

LIGHT_DIRECTION = (0.3, 0.5, 1.0)
"""The renderer's directional light (towards the light, world frame; normalised by pybullet)."""
GROUND_COLOR = (0.78, 0.74, 0.66, 1.0)
ROBOT_COLOR = (0.95, 0.55, 0.1, 1.0)
CAMERA_COLOR = (0.15, 0.15, 0.15, 1.0)

# optical frame (z forward, x right, y down) expressed in the camera_pan link frame
# (x forward, y left, z up): columns are the optical axes
_R_OPT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class SimulatorError(VortexnavError, RuntimeError):
    """The pybullet client could not be created or was used after close()."""


class RobotState(NamedTuple):
    """Pose of R in the world frame [m, m, rad] and camera pan [rad], CCW positive, z up."""

    x: float
    y: float
    theta: float
    phi: float


class SceneView(NamedTuple):
    """What a camera image of a simulator depends on besides its world and obstacles: the
    robot's state and the centre (x, y) [m] of each moving obstacle (in scenario order of the
    moving ones; static obstacles never move). :meth:`Simulator.scene_view` takes it,
    :meth:`Simulator.show` puts another simulator of the same world and obstacles in it."""

    robot: RobotState
    moving_xy: tuple[tuple[float, float], ...]


class StepApplied(NamedTuple):
    """The command actually applied by :meth:`Simulator.step` (phi_dot after the pan clip) and
    the resulting pan angle phi [rad]."""

    v: float
    omega: float
    phi_dot: float
    phi: float


@dataclass(frozen=True, eq=False)
class FeatureObs:
    """Features seen in one frame.

    Attributes:
        ids: (n,) feature indices into ``world.features``, increasing.
        uv: (n, 2) pixel centroid of each sphere's visible pixels (column, row) [px].
        XY: (n, 2) normalized coordinates (X right, Y down).
        n_pixels: (n,) number of visible pixels of each sphere.
    """

    ids: np.ndarray
    uv: np.ndarray
    XY: np.ndarray
    n_pixels: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One camera image: rgb (H, W, 3) uint8, the features, and the state it was taken at."""

    rgb: np.ndarray
    features: FeatureObs
    state: RobotState


@dataclass(frozen=True, eq=False)
class Scan:
    """One scan.

    Attributes:
        angles: (n_rays,) [rad] in the scanner frame, 0 forward, CCW positive.
        ranges: (n_rays,) [m] from the scanner origin, +inf where nothing is hit within range.
        points_robot: (n_hit, 2) hit points in the robot frame as (x' to the RIGHT, z' FORWARD)
            relative to R [m] (what ``vortexnav.core.grid.occupancy`` takes).
        range_max: the scanner range [m].
    """

    angles: np.ndarray
    ranges: np.ndarray
    points_robot: np.ndarray
    range_max: float


class Contact(NamedTuple):
    """collision: the robot body touches or penetrates an obstacle (closest distance <= 0).
    min_clearance: smallest body-obstacle distance [m], negative when penetrating, capped at
    ``CLEARANCE_CAP_M``."""

    collision: bool
    min_clearance: float


_OPTICAL_SIGNS = np.array([-1.0, -1.0, 1.0])
_least, _most = np.minimum.reduce, np.maximum.reduce  # a.min(), a.max() without the wrappers


def _quat_z(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2))


def _distinct(values: np.ndarray) -> np.ndarray:
    """The distinct values of a 1-D array, sorted: ``np.unique(values)``, without the import of
    ``numpy.ma`` that ``np.unique`` makes on its first call."""
    s = np.sort(values)
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


class Simulator:
    """pybullet simulation of ``world`` with ``obstacles``. Use as a context manager or call
    :meth:`close`. The robot starts at the path's pose s = 0 with phi = 0."""

    def __init__(
        self,
        world: World,
        obstacles: Sequence[Obstacle] = (),
        *,
        fast_render: bool = True,
        camera: bool = True,
    ) -> None:
        self.world = world
        self.obstacles = tuple(obstacles)
        self.camera = bool(camera)
        self.fast_render = bool(fast_render) and self.camera
        self._cid = p.connect(p.DIRECT)
        if self._cid < 0:
            raise SimulatorError("cannot connect a pybullet DIRECT client")
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        x, y, th = world.path.pose_at(0.0)
        self.reset(x, y, th, 0.0)
        self._ground_rgb: np.ndarray | None = None
        self._cull_view: tuple | None = None
        self._last_capture: tuple | None = None
        self._posters: PosterPainter | None = None
        self._raster = None  # the numpy renderer (camera.renderer "numpy"), after the reference
        if self.fast_render:
            self._init_fast_render()
        if self.camera and world.camera.renderer == "numpy":
            self._init_raster()

    # -- construction ----------------------------------------------------------------------
    def _draws_in_numpy(self) -> bool:
        """Whether frames are drawn by the numpy renderer (``camera.renderer`` "numpy", on the
        fast path): the posters are then painted in numpy only, pybullet never draws them."""
        return self.fast_render and self.world.camera.renderer == "numpy"

    def _build(self) -> None:
        """Create the bodies (ground, features, posters, obstacles, robot, in this order: it
        fixes their body ids) and the constant buffers of rendering, scanning, contact and TF."""
        self._build_ground()
        self._build_features()
        self._poster_ids = self._build_posters() if self.camera else []
        self._build_obstacles()
        self._build_robot()
        self._build_segmentation_lut()
        self._build_camera_buffers()
        self._build_scan_buffers()
        self._build_contact_reach()
        self._build_tf_constants()

    def _build_ground(self) -> None:
        """The ground: a visual-only box 0.1 m thick, top at z = 0, covering the path, the
        features and the posters with 10 m to spare; its (2,) xy corners lo, hi [m] are kept."""
        cid = self._cid
        w = self.world
        pts = np.vstack([w.path.points, w.features[:, :2]]) if w.n_features else w.path.points
        if w.posters:
            pts = np.vstack([pts, [ps.center[:2] for ps in w.posters]])
        lo, hi = pts.min(axis=0) - 10.0, pts.max(axis=0) + 10.0
        self._ground_lo, self._ground_hi = lo, hi
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        gvis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[half[0], half[1], 0.05],
            rgbaColor=GROUND_COLOR,
            physicsClientId=cid,
        )
        self._ground = p.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=gvis,
            basePosition=[centre[0], centre[1], -0.05],
            physicsClientId=cid,
        )

    def _build_features(self) -> None:
        """The features: visual-only spheres created in one batch (none without a camera);
        ``_feature_ids`` (n,) their body ids, in the order of ``world.features``."""
        cid = self._cid
        w = self.world
        self._feature_ids = np.zeros(0, dtype=int)
        if w.n_features and self.camera:
            # drawn in numpy, the bodies keep the ids only: pybullet's visual instances of a
            # few hundred spheres cost it a quarter of a second, for frames it never draws
            svis = -1
            if not self._draws_in_numpy():
                svis = p.createVisualShape(
                    p.GEOM_SPHERE,
                    radius=w.feature_radius,
                    rgbaColor=[*w.feature_color, 1.0],
                    physicsClientId=cid,
                )
            if w.n_features == 1:
                ids = [
                    p.createMultiBody(
                        baseMass=0,
                        baseCollisionShapeIndex=-1,
                        baseVisualShapeIndex=svis,
                        basePosition=w.features[0].tolist(),
                        physicsClientId=cid,
                    )
                ]
            else:  # the bodies after the first reuse its graphics shape (pybullet builds a
                # convex hull of the sphere for each one otherwise: half of their 0.2 s); the
                # tiny renderer's own shape of each body is made as before
                ids = p.createMultiBody(
                    baseMass=0,
                    baseCollisionShapeIndex=-1,
                    baseVisualShapeIndex=svis,
                    batchPositions=w.features.tolist(),
                    flags=p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES,
                    physicsClientId=cid,
                )
            self._feature_ids = np.asarray(ids, dtype=int)

    def _build_obstacles(self) -> None:
        """The obstacles: boxes with collision and visual shapes standing on the ground, and
        their geometry for the numpy tests: corners (8, 3) each and (8 nb, 3) in all, centres
        (nb, 3) and half sizes (nb, 3) [m], world-to-box rotations (nb, 3, 3)."""
        cid = self._cid
        self._obstacle_ids: list[int] = []
        self._obstacle_corners: list[np.ndarray] = []
        self._moving: list[int] = []  # indices of the obstacles with a motion
        self._start_s: list[float | None] = []  # when each started moving [s] (None: not yet)
        self._velocity: list[tuple[float, float]] = []  # each one's velocity now [m/s]
        for ob in self.obstacles:
            he = [ob.size[0] / 2, ob.size[1] / 2, ob.size[2] / 2]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=he, physicsClientId=cid)
            vis = p.createVisualShape(
                p.GEOM_BOX, halfExtents=he, rgbaColor=[*ob.color, 1.0], physicsClientId=cid
            )
            bid = p.createMultiBody(
                baseMass=0,
                baseCollisionShapeIndex=col,
                baseVisualShapeIndex=vis,
                basePosition=[ob.center[0], ob.center[1], ob.size[2] / 2],
                baseOrientation=_quat_z(ob.yaw),
                physicsClientId=cid,
            )
            p.setCollisionFilterGroupMask(
                bid, -1, OBSTACLE_GROUP, OBSTACLE_GROUP | ROBOT_GROUP, physicsClientId=cid
            )
            self._obstacle_ids.append(bid)
            self._build_motion(ob)
            sx, sy, sz = (np.array([-1.0, 1.0])[:, None] * np.asarray(he)[None, :]).T
            local = np.array([[a, b, c] for a in sx for b in sy for c in sz])
            cy_, sy_ = math.cos(ob.yaw), math.sin(ob.yaw)
            rz = np.array([[cy_, -sy_, 0.0], [sy_, cy_, 0.0], [0.0, 0.0, 1.0]])
            centre = np.array([ob.center[0], ob.center[1], ob.size[2] / 2])
            self._obstacle_corners.append(local @ rz.T + centre)
        self._corners_built = tuple(self._obstacle_corners)
        nb = len(self.obstacles)
        self._corners_all = np.concatenate(self._obstacle_corners) if nb else np.zeros((0, 3))
        self._box_centres = np.array(
            [[o.center[0], o.center[1], o.size[2] / 2] for o in self.obstacles]
        ).reshape(nb, 3)
        self._box_half = np.array([np.asarray(o.size) / 2 for o in self.obstacles]).reshape(nb, 3)
        self._box_world_to_local = np.array(
            [
                [
                    [math.cos(o.yaw), math.sin(o.yaw), 0.0],
                    [-math.sin(o.yaw), math.cos(o.yaw), 0.0],
                    [0.0, 0.0, 1.0],
                ]
                for o in self.obstacles
            ]
        ).reshape(nb, 3, 3)

    def _build_motion(self, ob: Obstacle) -> None:
        """The motion bookkeeping of the obstacle ``ob`` just built: a moving one without a
        trigger starts at t = 0, one with a trigger when the robot comes near."""
        if ob.motion is not None:
            self._moving.append(len(self._start_s))
        waits = ob.motion is None or ob.motion.triggered
        self._start_s.append(None if waits else 0.0)
        self._velocity.append((0.0, 0.0))

    def _build_robot(self) -> None:
        """The robot: a multibody whose base is the collision box of the body and whose link 0
        is the camera housing, on a REVOLUTE pan joint ``delta`` ahead of R at the camera
        height."""
        cid = self._cid
        r = self.world.robot
        he = [s / 2 for s in r.body_size]
        bcol = p.createCollisionShape(
            p.GEOM_BOX,
            halfExtents=he,
            collisionFramePosition=list(r.body_offset),
            physicsClientId=cid,
        )
        bvis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=he,
            visualFramePosition=list(r.body_offset),
            rgbaColor=ROBOT_COLOR,
            physicsClientId=cid,
        )
        # camera housing behind the optical centre (never inside the view frustum)
        cvis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[0.06, 0.06, 0.04],
            visualFramePosition=[-0.07, 0.0, 0.0],
            rgbaColor=CAMERA_COLOR,
            physicsClientId=cid,
        )
        self._robot = p.createMultiBody(
            baseMass=1.0,
            baseCollisionShapeIndex=bcol,
            baseVisualShapeIndex=bvis,
            basePosition=[0, 0, 0],
            linkMasses=[0.1],
            linkCollisionShapeIndices=[-1],
            linkVisualShapeIndices=[cvis],
            linkPositions=[[r.delta, 0.0, r.camera_height]],
            linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[[0, 0, 0]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0],
            linkJointTypes=[p.JOINT_REVOLUTE],
            linkJointAxis=[[0, 0, 1]],
            physicsClientId=cid,
        )
        p.setCollisionFilterGroupMask(
            self._robot, -1, ROBOT_GROUP, OBSTACLE_GROUP, physicsClientId=cid
        )

    def _build_segmentation_lut(self) -> None:
        """The segmentation lookup: body unique id (+1, background is -1) -> feature index or
        -1, and the feature bodies' ids as one span (lo, hi) when they are consecutive."""
        bodies = [self._robot, self._ground, *self._obstacle_ids, *self._poster_ids]
        top = max([*bodies, *self._feature_ids.tolist()])
        self._lut = np.full(top + 2, -1, dtype=np.int64)
        self._lut[self._feature_ids + 1] = np.arange(len(self._feature_ids))
        # the feature bodies' ids as one span lo..hi (they are created in one batch), so that
        # a mask pixel's feature index is its id - lo: extract_features' one-pass path
        nf = len(self._feature_ids)
        lo = int(self._feature_ids[0]) if nf else 0
        span = nf and np.array_equal(self._feature_ids, np.arange(lo, lo + nf))
        self._feature_span = (lo, lo + nf - 1) if span else None

    def _build_camera_buffers(self) -> None:
        """The camera's projection matrix and every pixel's column and row, (H W,) float [px]
        in row-major order."""
        cam = self.world.camera
        self._proj = p.computeProjectionMatrixFOV(
            fov=cam.vfov_deg,
            aspect=cam.width / cam.height,
            nearVal=cam.near,
            farVal=cam.far,
            physicsClientId=self._cid,
        )
        self._cols = np.tile(np.arange(cam.width, dtype=np.float64), cam.height)
        self._rows = np.repeat(np.arange(cam.height, dtype=np.float64), cam.width)

    def _build_scan_buffers(self) -> None:
        """The scanner's ray angles (n_rays,) [rad], its ray buffers (n_rays, 3) [m], the
        obstacles' footprint circles (nb, 3) (x, y, radius + margin) [m] for the ray culling,
        the largest angular step between rays [rad] and the scan that hits nothing."""
        w = self.world
        self._angles = w.scanner.angles
        self._angles.setflags(write=False)
        n = len(self._angles)
        # the scan's ray buffers, refilled at each scan (the height column stays)
        self._ray_from = np.full((n, 3), float(w.scanner.mount_height))
        self._ray_to = np.full((n, 3), float(w.scanner.mount_height))
        self._ray_trig = np.empty(n)
        # each obstacle's footprint circle (centre x, y, radius + margin), for the ray culling
        self._obstacle_circles = np.array(
            [
                (ob.center[0], ob.center[1], 0.5 * math.hypot(ob.size[0], ob.size[1]))
                for ob in self.obstacles
            ],
            dtype=float,
        ).reshape(-1, 3)
        self._obstacle_circles[:, 2] += SCAN_CULL_MARGIN_M
        self._scan_circles = [tuple(float(v) for v in c) for c in self._obstacle_circles]
        step = np.diff(self._angles)
        self._ray_spacing = float(np.abs(step).max()) if len(step) else 0.0
        # the scan of a step with no obstacle within reach: every ray a miss (read-only, shared)
        no_hit = np.full(n, np.inf)
        no_points = np.zeros((0, 2))
        for a in (no_hit, no_points):
            a.setflags(write=False)
        self._no_hit_scan = Scan(self._angles, no_hit, no_points, w.scanner.range_m)

    def _build_contact_reach(self) -> None:
        """Contact's culling: the obstacles as (centre x, y, the footprint's half diagonal) in
        plain floats [m], and the farthest a point of the robot body reaches from R in the
        plane [m]."""
        self._obstacle_reach = [
            (float(ob.center[0]), float(ob.center[1]), 0.5 * math.hypot(ob.size[0], ob.size[1]))
            for ob in self.obstacles
        ]
        bx, by, _ = self.world.robot.body_size
        ox, oy, _ = self.world.robot.body_offset
        self._body_reach = math.hypot(ox, oy) + 0.5 * math.hypot(bx, by)

    def _build_tf_constants(self) -> None:
        """The TF tree's constant transforms (read-only, shared by every step's tree): the pan
        joint's translation (3,) [m] in base_link, camera_pan -> camera and base_link ->
        scanner."""
        r = self.world.robot
        pan_t = np.array([r.delta, 0.0, r.camera_height])
        optical = (np.zeros(3), np.array(Q_PAN_TO_OPTICAL))
        scanner = self.scanner_pose_robot()
        for a in (pan_t, *optical, *scanner):
            a.setflags(write=False)
        self._tf_pan_t = pan_t
        self._tf_optical = ("camera_pan", "camera", *optical)
        self._tf_scanner = ("base_link", "scanner", *scanner)

    def _build_posters(self) -> list[int]:
        """Textured posters (visual only): a two-sided quad mesh scaled to each poster, with
        the poster's generated texture. pybullet reads meshes and textures from files, so they
        are written to a temporary folder that is removed once loaded. Drawn in numpy, they are
        bodies without a shape (their ids), and only the painter has the textures."""
        posters = self.world.posters
        self._poster_textures: list[np.ndarray] = []
        if not posters:
            return []
        import tempfile

        import cv2

        from vortexnav.world.textures import QUAD_OBJ, poster_texture

        cid = self._cid
        ids: list[int] = []
        # the painter's textures (drawn once), and pybullet's where it draws the posters
        self._poster_textures = [
            poster_texture(ps.texture_seed, ps.texture_px, ps.shapes) for ps in posters
        ]
        if self._draws_in_numpy():  # painted in numpy: a body each keeps the ids, no mesh
            return [
                p.createMultiBody(baseMass=0, basePosition=list(ps.center), physicsClientId=cid)
                for ps in posters
            ]
        with tempfile.TemporaryDirectory(prefix="vortexnav-tex-") as tmp:
            quad = Path(tmp) / "quad.obj"
            quad.write_text(QUAD_OBJ)
            for i, (ps, rgb) in enumerate(zip(posters, self._poster_textures, strict=True)):
                png = Path(tmp) / f"poster_{i:04d}.png"
                if not cv2.imwrite(str(png), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
                    raise SimulatorError(f"cannot write the poster texture {png}")
                tex = p.loadTexture(str(png), physicsClientId=cid)
                vis = p.createVisualShape(
                    p.GEOM_MESH,
                    fileName=str(quad),
                    meshScale=[1.0, ps.size[0], ps.size[1]],
                    rgbaColor=[1.0, 1.0, 1.0, 1.0],
                    physicsClientId=cid,
                )
                bid = p.createMultiBody(
                    baseMass=0,
                    baseCollisionShapeIndex=-1,
                    baseVisualShapeIndex=vis,
                    basePosition=list(ps.center),
                    baseOrientation=_quat_z(ps.yaw),
                    physicsClientId=cid,
                )
                p.changeVisualShape(bid, -1, textureUniqueId=tex, physicsClientId=cid)
                ids.append(bid)
        return ids

    # -- lifecycle -------------------------------------------------------------------------
    def close(self) -> None:
        if getattr(self, "_cid", -1) >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            finally:
                self._cid = -1

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def _client(self) -> int:
        if self._cid < 0:
            raise SimulatorError("simulator is closed")
        return self._cid

    # -- state -----------------------------------------------------------------------------
    @property
    def state(self) -> RobotState:
        return RobotState(self._x, self._y, self._theta, self._phi)

    @property
    def robot_id(self) -> int:
        return self._robot

    @property
    def obstacle_ids(self) -> tuple[int, ...]:
        return tuple(self._obstacle_ids)

    @property
    def feature_body_ids(self) -> np.ndarray:
        return self._feature_ids.copy()

    def reset(self, x: float, y: float, theta: float, phi: float = 0.0) -> RobotState:
        """Place R at (x, y) heading theta, camera pan phi (clipped to the pan limit)."""
        vals = [float(x), float(y), float(theta), float(phi)]
        if not all(math.isfinite(v) for v in vals):
            raise ParameterError(f"reset: pose must be finite, got {vals}")
        lim = self.world.robot.pan_limit
        self._x, self._y, self._theta = vals[0], vals[1], _wrap(vals[2])
        self._phi = min(lim, max(-lim, vals[3]))
        self._apply()
        return self.state

    def restore(self, state: RobotState) -> None:
        """Put the robot back in a ``state`` this simulator had (:attr:`state`), verbatim (no
        wrapping or clipping): what it senses then is what it sensed in that state."""
        self._x, self._y, self._theta, self._phi = (float(v) for v in state)
        self._apply()

    def scene_view(self) -> SceneView:
        """The robot's state and where the moving obstacles stand now (:class:`SceneView`)."""
        centres = self._box_centres
        xy = tuple((float(centres[i, 0]), float(centres[i, 1])) for i in self._moving)
        return SceneView(self.state, xy)

    def show(self, view: SceneView) -> None:
        """Put the robot and the moving obstacles where ``view`` (:meth:`scene_view` of a
        simulator of the same world and obstacles) has them, verbatim: what the camera sees
        then is what that simulator's saw. Obstacles start no motion here (no trigger)."""
        if len(view.moving_xy) != len(self._moving):
            raise ParameterError(
                f"show: the view has {len(view.moving_xy)} moving obstacles, this simulator "
                f"{len(self._moving)}"
            )
        cid = self._client()
        for i, (x, y) in zip(self._moving, view.moving_xy, strict=True):
            self._move_obstacle(i, x, y, cid)
        self.restore(view.robot)

    def reset_on_path(self, s: float, lateral: float = 0.0, phi: float = 0.0) -> RobotState:
        """Place R on the taught path at arc length s, ``lateral`` metres to its left."""
        x, y, th = self.world.path.pose_at(s)
        return self.reset(x - lateral * math.sin(th), y + lateral * math.cos(th), th, phi)

    @property
    def has_moving_obstacles(self) -> bool:
        """True when an obstacle of the scenario has a motion (:meth:`advance` moves it)."""
        return bool(self._moving)

    def advance(self, t_s: float) -> None:
        """Put the moving obstacles where they are at time ``t_s`` [s from the run's start]
        (:func:`vortexnav.world.motion.motion_state`, a closed form of the time): a triggered
        one that has not started starts now if R is within its trigger distance of its centre.
        The bodies are moved with resetBasePositionAndOrientation (kinematic, yaw unchanged),
        and the scan culling, contact culling and the analytic occlusion boxes follow them.
        Static obstacles are never touched."""
        if not self._moving:
            return
        t = float(t_s)
        if not math.isfinite(t):
            raise ParameterError(f"advance: time must be finite, got {t_s!r}")
        from vortexnav.world.motion import motion_state

        cid = self._client()
        for i in self._moving:
            ob = self.obstacles[i]
            motion = ob.motion
            if self._start_s[i] is None:
                cx, cy = self._box_centres[i, 0], self._box_centres[i, 1]
                if math.hypot(self._x - cx, self._y - cy) <= motion.trigger_distance_m:
                    self._start_s[i] = t
            (x, y), vel = motion_state(motion, ob.center, t, self._start_s[i])
            self._velocity[i] = vel
            self._move_obstacle(i, x, y, cid)

    def _move_obstacle(self, i: int, x: float, y: float, cid: int) -> None:
        """Place obstacle ``i``'s body with its centre at (x, y) [m] and update the numpy
        geometry that follows it (corners, centres, culling circles)."""
        ob = self.obstacles[i]
        p.resetBasePositionAndOrientation(
            self._obstacle_ids[i], [x, y, ob.size[2] / 2], _quat_z(ob.yaw), physicsClientId=cid
        )
        self._box_centres[i, 0], self._box_centres[i, 1] = x, y
        shift = np.array([x - ob.center[0], y - ob.center[1], 0.0])  # from where it was built
        self._obstacle_corners[i] = self._corners_built[i] + shift
        self._corners_all[8 * i : 8 * i + 8] = self._obstacle_corners[i]
        self._obstacle_circles[i, 0], self._obstacle_circles[i, 1] = x, y
        self._scan_circles[i] = (x, y, self._scan_circles[i][2])
        self._obstacle_reach[i] = (x, y, self._obstacle_reach[i][2])

    def obstacle_states(self) -> list[tuple[float, float, float, float, float | None]]:
        """Per obstacle, in scenario order: (x, y) of its centre now [m], its velocity (vx, vy)
        [m/s] and when it started moving [s] (None: it has not, or never moves)."""
        return [
            (float(c[0]), float(c[1]), v[0], v[1], s)
            for c, v, s in zip(self._box_centres, self._velocity, self._start_s, strict=True)
        ]

    def _apply(self) -> None:
        cid = self._client()
        p.resetBasePositionAndOrientation(
            self._robot, [self._x, self._y, 0.0], _quat_z(self._theta), physicsClientId=cid
        )
        p.resetJointState(self._robot, 0, self._phi, physicsClientId=cid)

    def step(self, v: float, omega: float, phi_dot: float, dt: float) -> StepApplied:
        """Integrate the unicycle exactly over dt (an arc, or a segment when omega == 0) and the
        pan phi += phi_dot dt clipped to |phi| <= pan_limit. Returns what was applied."""
        v, omega, phi_dot, dt = float(v), float(omega), float(phi_dot), float(dt)
        finite = math.isfinite
        if not (finite(v) and finite(omega) and finite(phi_dot) and finite(dt)):
            raise ParameterError(f"step: commands must be finite, got {(v, omega, phi_dot, dt)}")
        if dt <= 0:
            raise ParameterError(f"step: dt must be > 0, got {dt}")
        th = self._theta
        if omega == 0.0:
            self._x += v * dt * math.cos(th)
            self._y += v * dt * math.sin(th)
        else:
            th1 = th + omega * dt
            self._x += v / omega * (math.sin(th1) - math.sin(th))
            self._y -= v / omega * (math.cos(th1) - math.cos(th))
            self._theta = _wrap(th1)
        lim = self.world.robot.pan_limit
        phi1 = min(lim, max(-lim, self._phi + phi_dot * dt))
        applied = (phi1 - self._phi) / dt if phi1 != self._phi + phi_dot * dt else phi_dot
        self._phi = phi1
        self._apply()
        return StepApplied(v, omega, applied, phi1)

    # -- sensors ---------------------------------------------------------------------------
    def camera_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Optical centre position (3,) and orientation quaternion xyzw (4,) of the OPTICAL
        frame (z along the view direction, x right, y down), read from the camera link."""
        pos, quat = self._camera_link()
        rot = np.array(p.getMatrixFromQuaternion(quat, physicsClientId=self._cid)).reshape(3, 3)
        q_opt = _quat_from_matrix(rot @ _R_OPT)
        return pos, q_opt

    def _camera_link(self) -> tuple[np.ndarray, tuple]:
        ls = p.getLinkState(
            self._robot, 0, computeForwardKinematics=True, physicsClientId=self._client()
        )
        return np.array(ls[4], dtype=float), ls[5]

    def render(self) -> CameraFrame:
        """Render the camera (tiny renderer) and extract the visible features from the
        segmentation mask: a sphere is observed when at least ``camera.min_pixels`` of its pixels
        are visible; its image point is the centroid of those pixels."""
        rgb, seg = self.capture()
        return CameraFrame(rgb=rgb, features=self.extract_features(seg), state=self.state)

    def capture(self) -> tuple[np.ndarray, np.ndarray]:
        """The raw camera image: rgb (H, W, 3) uint8 and the segmentation mask (H*W,) int32
        (pybullet's own array: body unique id, -1 for the background).

        With ``fast_render`` the ground is composited and out-of-view spheres are culled (see
        the module docstring): the ground's pixels read -1 (background) in the mask."""
        cid = self._client()
        if not self.camera:
            raise SimulatorError("this simulator was built without the camera (camera=False)")
        pos, quat = self._camera_link()
        rot = np.array(p.getMatrixFromQuaternion(quat, physicsClientId=cid)).reshape(3, 3)
        self._cull_view = None
        if self.fast_render:
            self._cull(pos, rot)
        rgba, seg, depth = self._render(pos, rot)
        if self._posters is not None:
            self._posters.paint(pos, rot, depth, rgba, seg)
        if self._ground_rgb is not None:
            self._composite_ground(rgba, seg, pos, rot)
        import cv2  # here: a simulator that never captures (analytic mode) does not load it

        rgb = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        seg = seg.reshape(-1)  # int32 as rendered (an int64 copy costs 0.05 ms)
        # which spheres this mask can show (the mask itself is not kept alive for it)
        self._last_capture = (weakref.ref(seg), self._cull_view)
        return rgb, seg

    def _camera_image(self, pos: np.ndarray, rot: np.ndarray, **options) -> tuple:
        """``getCameraImage`` with the tiny renderer from the optical centre ``pos`` (3,) [m]
        looking along ``rot[:, 0]`` with ``rot[:, 2]`` up (camera2world (3, 3)); ``options``
        are passed on (light direction, flags). Returns pybullet's 5-tuple."""
        cid = self._cid
        cam = self.world.camera
        view = p.computeViewMatrix(
            pos.tolist(), (pos + rot[:, 0]).tolist(), rot[:, 2].tolist(), physicsClientId=cid
        )
        return p.getCameraImage(
            cam.width,
            cam.height,
            viewMatrix=view,
            projectionMatrix=self._proj,
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            physicsClientId=cid,
            **options,
        )

    def _render(
        self, pos: np.ndarray, rot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """getCameraImage from the optical centre: rgba (H, W, 4) uint8, seg (H, W) int32 and
        the depth buffer (H, W) (pybullet's, 0 at the near plane .. 1 at the far one)."""
        if self._raster is not None:
            return self._raster_frame(pos, rot)
        cam = self.world.camera
        _, _, rgba, depth, seg = self._camera_image(pos, rot, lightDirection=LIGHT_DIRECTION)
        rgba = np.ascontiguousarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
        depth = np.asarray(depth).reshape(cam.height, cam.width)
        return rgba, np.asarray(seg).reshape(cam.height, cam.width), depth

    # -- fast render path ------------------------------------------------------------------
    def _init_fast_render(self) -> None:
        """Measure the ground's colour with one reference render from the start pose; enable
        compositing only if every ground pixel has the same colour; set up culling."""
        cid = self._cid
        w = self.world
        pos, quat = self._camera_link()
        rot = np.array(p.getMatrixFromQuaternion(quat, physicsClientId=cid)).reshape(3, 3)
        rgba, seg, _ = self._render(pos, rot)
        ground = rgba[seg == self._ground]  # (n, 4) uint8
        colours = _distinct(ground.view(np.uint32).ravel())  # one uint32 per RGBA
        if len(colours) == 1:
            self._ground_rgba32 = colours[0]
            self._ground_rgb = colours[:1].view(np.uint8)[:3].copy()
            p.changeVisualShape(
                self._ground, -1, rgbaColor=[*GROUND_COLOR[:3], 0.0], physicsClientId=cid
            )
        else:
            log.info("ground is not one flat colour (%d colours): not composited", len(colours))
        cam = w.camera
        # frustum half-widths with two pixels of margin, and the spheres' cull radius
        self._tan_h = (cam.width / 2 + 2) / cam.fx
        self._tan_v = (cam.height / 2 + 2) / cam.fy
        self._cull_radius = 1.1 * w.feature_radius + 0.01
        self._shown = np.ones(len(self._feature_ids), dtype=bool)
        self._feature_rgba = [*w.feature_color, 1.0]
        self._feature_rgba_hidden = [*w.feature_color, 0.0]
        self._col_X = (np.arange(cam.width, dtype=np.float64) - cam.cx) / cam.fx
        self._row_idx = np.arange(cam.height, dtype=np.float64)[:, None]
        if self._poster_ids:
            self._init_poster_painter()

    def _init_raster(self) -> None:
        """Draw the spheres and boxes in numpy (:mod:`vortexnav.sim.raster`) instead of the tiny
        renderer: on the fast path only, whose ground is composited and posters painted."""
        if not self.fast_render or self._ground_rgb is None:
            raise SimulatorError(
                "camera.renderer 'numpy' needs the fast render path and a ground of one flat "
                "colour (it draws spheres and boxes only)"
            )
        self._raster = Raster(self.world.camera, LIGHT_DIRECTION)
        r = self.world.robot
        colours = [ob.color for ob in self.obstacles] + [ROBOT_COLOR[:3]]
        self._raster_colours = np.array(colours, dtype=np.float64).reshape(-1, 3)
        self._raster_ids = np.array([*self._obstacle_ids, self._robot], dtype=np.int64)
        self._raster_half = np.vstack([self._box_half, np.asarray(r.body_size) / 2])
        cam = self.world.camera  # the frames' rgba and depth, drawn into again at each frame
        self._raster_buffers = (
            np.empty((cam.height, cam.width, 4), dtype=np.uint8),
            np.empty((cam.height, cam.width), dtype=np.float32),
        )

    def _raster_frame(self, pos: np.ndarray, rot: np.ndarray) -> tuple:
        """The numpy renderer's rgba, seg and depth (as :meth:`_render`'s) of the spheres the
        last cull shows, the obstacles where they are now and the robot's body (its camera
        housing lies behind the optical centre, never in view). The rgba and the depth are
        this simulator's buffers, drawn into again at the next frame: :meth:`capture` returns
        a new rgb and seg, :meth:`depth_image` a copy."""
        w, r = self.world, self.world.robot
        c, s = math.cos(self._theta), math.sin(self._theta)
        yaw = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> robot rows
        body = np.array([self._x, self._y, 0.0]) + np.asarray(r.body_offset) @ yaw
        boxes = Boxes(
            centres=np.vstack([self._box_centres, body]),
            half=self._raster_half,
            world_to_box=np.concatenate([self._box_world_to_local, yaw[None]]),
            colours=self._raster_colours,
            ids=self._raster_ids,
        )
        k = np.flatnonzero(self._shown)
        return self._raster.draw(
            pos, rot, w.features[k], w.feature_radius, w.feature_color, self._feature_ids[k], boxes,
            out=self._raster_buffers,
        )  # fmt: skip

    def _init_poster_painter(self) -> None:
        """Hide the posters from the renderer (alpha 0) and paint them in numpy instead
        (:mod:`vortexnav.sim.posters`)."""
        posters = self.world.posters
        self._posters = PosterPainter(
            centers=[ps.center for ps in posters],
            yaws=[ps.yaw for ps in posters],
            sizes=[ps.size for ps in posters],
            textures=self._poster_textures,
            body_ids=self._poster_ids,
            camera=self.world.camera,
            light_direction=LIGHT_DIRECTION,
        )
        if self._draws_in_numpy():  # their bodies have no visual shape
            return
        for bid in self._poster_ids:
            p.changeVisualShape(bid, -1, rgbaColor=[1.0, 1.0, 1.0, 0.0], physicsClientId=self._cid)

    def _cull(self, pos: np.ndarray, rot: np.ndarray) -> None:
        """Hide the spheres outside the view frustum and those a poster hides wholly
        (:meth:`PosterPainter.covered`), show the others (only changes are sent)."""
        if not len(self._feature_ids):
            return
        d = self.world.features - pos
        z = d @ rot[:, 0]  # forward
        x = -(d @ rot[:, 1])  # right
        y = -(d @ rot[:, 2])  # down
        cam = self.world.camera
        r = self._cull_radius
        nh = math.sqrt(1 + self._tan_h**2)
        nv = math.sqrt(1 + self._tan_v**2)
        inside = (
            (z > cam.near - r)
            & (z < cam.far + r)
            & (np.abs(x) - self._tan_h * z < r * nh)
            & (np.abs(y) - self._tan_v * z < r * nv)
        )
        shown = inside
        # wholly behind a poster: painted over anyway (the numpy renderer draws such a sphere
        # for less than the test costs, and the poster paints over it all the same)
        if self._posters is not None and self._raster is None:
            k = np.flatnonzero(inside)
            hidden = self._posters.covered(pos, rot, np.column_stack([x[k], y[k], z[k]]), r)
            shown = inside.copy()
            shown[k[hidden]] = False
        cid = self._cid
        changed = np.flatnonzero(shown != self._shown) if self._raster is None else ()
        for i in changed:  # the numpy renderer draws the shown spheres itself
            rgba = self._feature_rgba if shown[i] else self._feature_rgba_hidden
            p.changeVisualShape(int(self._feature_ids[i]), -1, rgbaColor=rgba, physicsClientId=cid)
        self._shown = shown
        self._cull_view = (z, y, inside)  # for extract_features' rows (_feature_rows)

    def _composite_ground(
        self, rgba: np.ndarray, seg: np.ndarray, pos: np.ndarray, rot: np.ndarray
    ) -> None:
        """Paint the ground colour on the empty pixels below each column's far ground edge
        (in place, rgba (H, W, 4) uint8, seg (H, W))."""
        cam = self.world.camera
        fwd, left = rot[:2, 0], rot[:2, 1]
        wx = fwd[0] - self._col_X * left[0]  # ground ray of each column, per metre of depth
        wy = fwd[1] - self._col_X * left[1]
        lo, hi = self._ground_lo, self._ground_hi
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(wx > 0, (hi[0] - pos[0]) / wx, (lo[0] - pos[0]) / wx)
            ty = np.where(wy > 0, (hi[1] - pos[1]) / wy, (lo[1] - pos[1]) / wy)
        tx[wx == 0] = np.inf
        ty[wy == 0] = np.inf
        t_max = np.minimum(np.minimum(tx, ty), cam.far)
        v_min = cam.cy + cam.fy * pos[2] / np.maximum(t_max, 1e-9) - 0.5
        top = max(0, math.floor(v_min.min()))
        if top >= cam.height:
            return
        rows = self._row_idx[top:]
        ground = (rows >= v_min) & (seg[top:] < 0)
        np.copyto(rgba[top:].view(np.uint32)[:, :, 0], self._ground_rgba32, where=ground)

    def depth_image(self) -> np.ndarray:
        """(H, W) distance along the optical axis [m] of each pixel of the current view (far
        where nothing is seen). Ground truth for evaluating image matches (a separate render;
        replay never calls it)."""
        cid = self._client()
        cam = self.world.camera
        pos, quat = self._camera_link()
        rot = np.array(p.getMatrixFromQuaternion(quat, physicsClientId=cid)).reshape(3, 3)
        if self.fast_render:
            self._cull(pos, rot)  # the spheres in view at this pose, whatever was captured last
        if self._raster is not None:
            depth = self._raster_frame(pos, rot)[2]
        else:
            _, _, _, depth, _ = self._camera_image(pos, rot, flags=p.ER_NO_SEGMENTATION_MASK)
        d = np.array(depth, dtype=np.float64).reshape(cam.height, cam.width)  # a copy
        if self._posters is not None:  # the posters are not drawn: their depth in numpy
            self._posters.paint(pos, rot, d)
        z = cam.far * cam.near / (cam.far - (cam.far - cam.near) * d)
        # the composited ground is not in the depth buffer: the ground plane z = 0 seen by the
        # level camera at height h is at depth h fy / (v - cy) on row v below the horizon
        h = float(pos[2])
        rows = np.arange(cam.height, dtype=np.float64)[:, None]
        with np.errstate(divide="ignore"):
            ground = np.where(rows > cam.cy, h * cam.fy / (rows - cam.cy), np.inf)
        return np.where(z >= 0.999 * cam.far, np.minimum(ground, cam.far), z)

    # -- analytic vision mode --------------------------------------------------------------
    def _camera_basis(self) -> tuple[np.ndarray, np.ndarray]:
        """Optical centre (3,) and the optical axes as columns (3, 3): x right, y down,
        z forward, in the world frame."""
        pos, quat = self._camera_link()
        m = p.getMatrixFromQuaternion(quat, physicsClientId=self._cid)  # row-major (3, 3)
        # columns (-y, -z, x) of the link (the signs of _OPTICAL_SIGNS, exact)
        basis = [-m[1], -m[2], m[0], -m[4], -m[5], m[3], -m[7], -m[8], m[6]]
        return pos, np.array(basis).reshape(3, 3)

    def _obstacle_rects(self, pos: np.ndarray, basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rects, front): rects (b', 5) rows (u0, u1, v0, v1, d), one per obstacle in front of
        the camera (their indices ``front`` (b',)): the image rectangle [px] bounding it (the
        whole image for one that straddles the camera's plane) and its distance [m] from the
        optical centre (exact: the camera clamped into the box)."""
        cam = self._analytic_camera()
        nb = len(self.obstacles)
        if not nb:
            return np.zeros((0, 5)), np.zeros(0, dtype=int)
        c = ((self._corners_all - pos) @ basis).reshape(nb, 8, 3)
        # the camera in each box's frame, clamped into the box: the nearest point's distance
        # (np.linalg.norm's and np.clip's own arithmetic, without their wrappers' cost)
        rel = pos - self._box_centres  # (nb, 3)
        local = np.einsum("bij,bj->bi", self._box_world_to_local, rel)
        gap = local - np.minimum(np.maximum(local, -self._box_half), self._box_half)
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = c[:, :, :2] * cam.f_xy / c[:, :, 2:] + cam.c_xy  # fx x / z + cx, fy y / z + cy
        rects = np.empty((nb, 5))
        np.subtract(_least(uv, axis=1), 1, out=rects[:, 0:4:2])  # u0, v0
        np.add(_most(uv, axis=1), 1, out=rects[:, 1:4:2])  # u1, v1
        np.sqrt(np.add.reduce(gap * gap, axis=1), out=rects[:, 4])
        n_ahead = np.add.reduce(c[:, :, 2] > cam.near, axis=1)
        straddle = (n_ahead > 0) & (n_ahead < 8)
        if np.count_nonzero(straddle):
            rects[straddle, :4] = (-np.inf, np.inf, -np.inf, np.inf)
        front = n_ahead.nonzero()[0]
        return rects[front], front

    def _analytic_camera(self):
        """The camera's constants as plain attributes (``CameraSpec`` computes fx, cx, ... on
        every access): width, height, fx, fy, cx, cy, near, far, min_pixels, tan_h, tan_v,
        and c_xy = (cx, cy), f_xy = (fx, fy) as arrays."""
        consts = self.__dict__.get("_cam_consts")
        if consts is None:
            from types import SimpleNamespace

            cam = self.world.camera
            consts = SimpleNamespace(
                width=cam.width, height=cam.height, fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy,
                near=cam.near, far=cam.far, min_pixels=cam.min_pixels,
                tan_h=(cam.width / 2) / cam.fx, tan_v=(cam.height / 2) / cam.fy,
                c_xy=np.array([cam.cx, cam.cy]), f_xy=np.array([cam.fx, cam.fy]),
            )  # fmt: skip
            self._cam_consts = consts
        return consts

    def analytic_features(self, occlusion: str = "boxes") -> FeatureObs:
        """Ideal features without rendering (:mod:`vortexnav.sim.analytic`): the spheres'
        image points and pixel counts from geometry, occlusion by other spheres in numpy and
        by obstacles with ``occlusion``: ``"boxes"`` (the default: the segments to the samples
        that may be hidden against the boxes the renderer draws, one numpy slab test per
        frame, measured 2x cheaper than the ray test) or ``"raytest"`` (one pybullet
        rayTestBatch per frame against the collision boxes, which carry pybullet's margin:
        measured to change the features of 1 frame in 400 on A). Same fields as
        :meth:`extract_features`."""
        if occlusion not in OCCLUSION_TESTS:
            raise ParameterError(f"occlusion must be one of {OCCLUSION_TESTS}, got {occlusion!r}")
        from vortexnav.sim import analytic

        cid = self._client()
        w = self.world
        cam = self._analytic_camera()
        pos, basis = self._camera_basis()
        r = w.feature_radius
        if not w.n_features:
            empty = np.zeros(0, dtype=int)
            return FeatureObs(empty, np.zeros((0, 2)), np.zeros((0, 2)), empty)
        P_cam = (w.features - pos) @ basis
        cand = analytic.frustum_mask(P_cam, r, cam.tan_h, cam.tan_v, cam.near, cam.far)
        cand &= P_cam[:, 2] > max(cam.near, 1.01 * r)  # wholly in front: an ellipse
        idx = cand.nonzero()[0]
        rects, front = self._obstacle_rects(pos, basis)

        def blocked(pts_cam: np.ndarray, which: np.ndarray | None = None) -> np.ndarray:
            if occlusion == "boxes":  # in the optical frame: the boxes in front, as rects
                return analytic.hidden_by_boxes(
                    np.zeros(3),
                    pts_cam,
                    (self._box_centres[front] - pos) @ basis,
                    self._box_world_to_local[front] @ basis,
                    self._box_half[front],
                    which,
                )
            ends = pos + np.ascontiguousarray(pts_cam) @ basis.T
            starts = np.broadcast_to(pos, ends.shape)
            res = p.rayTestBatch(
                starts.tolist(),
                ends.tolist(),
                numThreads=1,
                collisionFilterMask=OBSTACLE_GROUP,
                physicsClientId=cid,
            )
            return np.array([hit[0] >= 0 for hit in res], dtype=bool)

        keep, uv, n_px = analytic.analytic_features(P_cam[idx], r, cam, blocked, rects)
        ids = idx[keep]
        uv = uv[keep]
        # CameraSpec.to_normalized's arithmetic: X = (u - cx) / fx, Y = (v - cy) / fy
        XY = (uv - cam.c_xy) / cam.f_xy
        return FeatureObs(ids=ids, uv=uv, XY=XY, n_pixels=n_px[keep])

    def extract_features(self, seg: np.ndarray) -> FeatureObs:
        """Ideal features from a segmentation mask (H*W,): ids, pixel centroids, normalized
        coordinates and pixel counts of the spheres with >= ``camera.min_pixels`` pixels.

        A sphere's pixel count and its sums of columns and rows are integers, exact in float64
        whatever the order of the additions, so both ways of counting below give the same bits
        (tested): pybullet's int32 mask with the feature bodies' ids in one span goes through
        OpenCV (one pass for the mask, one for the pixels' coordinates); any other mask through
        a lookup table over the body ids."""
        cam = self._analytic_camera()
        rows = self._feature_rows(seg)
        seg = np.asarray(seg)
        if (
            self._feature_span is not None
            and seg.dtype == np.int32
            and seg.size == cam.width * cam.height
        ):
            v0, v1 = (0, cam.height) if rows is None else rows
            counts, su, sv = self._pixel_sums_span(seg.reshape(cam.height, cam.width)[v0:v1], v0)
        else:
            counts, su, sv = self._pixel_sums_lut(seg.reshape(-1))
        ids = (counts >= cam.min_pixels).nonzero()[0]
        n_px = counts[ids]
        uv = np.empty((len(ids), 2))
        np.divide(su[ids], n_px, out=uv[:, 0])
        np.divide(sv[ids], n_px, out=uv[:, 1])
        # CameraSpec.to_normalized's arithmetic: X = (u - cx) / fx, Y = (v - cy) / fy
        XY = (uv - cam.c_xy) / cam.f_xy
        return FeatureObs(ids=ids, uv=uv, XY=XY, n_pixels=n_px)

    def _pixel_sums_span(
        self, seg: np.ndarray, row0: int = 0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(counts, column sums, row sums) (n_features,) of each feature's pixels in rows
        ``row0`` ... of an int32 mask, ``seg`` (h, W), whose feature ids span
        ``_feature_span``."""
        import cv2

        lo, hi = self._feature_span
        n = len(self._feature_ids)
        pts = cv2.findNonZero(cv2.inRange(seg, lo, hi)) if seg.size else None
        if pts is None:  # int32 (column, row) of each feature pixel, in row order
            return np.zeros(n, dtype=np.intp), np.zeros(n), np.zeros(n)
        pts = pts.reshape(-1, 2)  # OpenCV 4 gives (k, 1, 2), OpenCV 5 (k, 2)
        cols, rows = pts[:, 0], pts[:, 1]
        fi = seg.ravel().take(rows * seg.shape[1] + cols) - lo  # seg[rows, cols], 2x cheaper
        return (
            np.bincount(fi, minlength=n),
            np.bincount(fi, weights=cols, minlength=n),
            np.bincount(fi, weights=rows + row0 if row0 else rows, minlength=n),
        )

    def _feature_rows(self, seg) -> tuple[int, int] | None:
        """Rows [v0, v1) outside which the mask ``seg`` of the last :meth:`capture` holds no
        sphere pixel, or None (the whole image: another mask, the reference render, or a
        sphere that reaches the near plane).

        Every sphere drawn in that frame (radius r with the culling's margin) lies in the
        box y0 <= y <= y1, z >= z0 > 0 of the optical frame (y down, z forward; the extremes
        over the drawn spheres), where the image row cy + fy y / z is at least
        cy + fy min(y0, 0) / z0 and at most cy + fy max(y1, 0) / z0; two rows of margin. Along
        A's path, about a quarter of the rows."""
        last = self._last_capture
        if last is None or last[0]() is not seg or last[1] is None:
            return None
        z, y, inside = last[1]
        zs = z[inside]
        if not len(zs):
            return 0, 0  # no sphere drawn
        cam = self._analytic_camera()
        r = self._cull_radius
        z0 = float(_least(zs)) - r
        if z0 <= cam.near:
            return None
        ys = y[inside]
        top = min(float(_least(ys)) - r, 0.0) / z0
        bottom = max(float(_most(ys)) + r, 0.0) / z0
        v0 = math.floor(cam.cy + cam.fy * top) - 2
        v1 = math.ceil(cam.cy + cam.fy * bottom) + 3
        return min(max(v0, 0), cam.height), min(max(v1, 0), cam.height)

    def _pixel_sums_lut(self, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_pixel_sums_span` for any mask (H*W,), through the body id lookup table."""
        n = len(self._feature_ids)
        # only pixels of bodies that may be features
        lo = int(self._feature_ids.min()) if n else len(self._lut)
        px = np.flatnonzero((seg >= lo) & (seg < len(self._lut) - 1))
        idx = self._lut[seg[px] + 1]
        keep = idx >= 0
        fi = idx[keep]
        px = px[keep]
        return (
            np.bincount(fi, minlength=n),
            np.bincount(fi, weights=self._cols[px], minlength=n),
            np.bincount(fi, weights=self._rows[px], minlength=n),
        )

    def scan(self) -> Scan:
        """Cast the scanner's rays (rayTestBatch, obstacles only) in the horizontal plane.

        Ray i goes from the scanner origin O to O + range (cos(theta + a_i), sin(theta + a_i)).
        Only the rays that can reach an obstacle are cast (:meth:`_rays_to_cast`); the others
        are misses without asking pybullet, which casts each ray of a batch on its own, so the
        result is the same, ray for ray, as casting all of them (tested). The ray arrays are
        filled in place and given to pybullet as numpy arrays (the same doubles as lists)."""
        cid = self._client()
        sc = self.world.scanner
        c, s = math.cos(self._theta), math.sin(self._theta)
        ox = self._x + sc.mount_forward * c
        oy = self._y + sc.mount_forward * s
        n = len(self._angles)
        cast = self._rays_to_cast(ox, oy, sc.range_m)
        if cast is not None and not len(cast):
            return self._no_hit_scan  # what the arrays below give when no ray is cast
        hit = np.zeros(n, dtype=bool)
        frac = np.ones(n)
        if cast is None or len(cast):
            world_ang = self._theta + self._angles
            start, end, trig = self._ray_from, self._ray_to, self._ray_trig
            start[:, 0] = ox
            start[:, 1] = oy
            np.cos(world_ang, out=trig)
            trig *= sc.range_m
            np.add(trig, ox, out=end[:, 0])
            np.sin(world_ang, out=trig)
            trig *= sc.range_m
            np.add(trig, oy, out=end[:, 1])
            if cast is not None:
                start, end = start[cast], end[cast]
            res = p.rayTestBatch(
                start,
                end,
                numThreads=1,
                collisionFilterMask=OBSTACLE_GROUP,
                physicsClientId=cid,
            )
            m = len(res)
            got = np.fromiter(map(itemgetter(0), res), np.int64, m) >= 0
            got_frac = np.fromiter(map(itemgetter(2), res), np.float64, m)
            where = slice(None) if cast is None else cast
            hit[where] = got
            frac[where] = got_frac
        ranges = np.where(hit, frac * sc.range_m, np.inf)
        a = self._angles[hit]
        rr = ranges[hit]
        pts = np.column_stack((-rr * np.sin(a), sc.mount_forward + rr * np.cos(a)))
        return Scan(angles=self._angles, ranges=ranges, points_robot=pts, range_max=sc.range_m)

    def _rays_to_cast(self, ox: float, oy: float, range_m: float) -> np.ndarray | None:
        """Indices of the scan rays that may hit an obstacle from the scanner origin (ox, oy),
        or None for all of them.

        A ray of length ``range_m`` can only hit a box whose footprint circle (half diagonal +
        ``SCAN_CULL_MARGIN_M``) it enters: none when the circle lies beyond the range, else the
        rays within the circle's angular half-width asin(R / d) of its bearing, widened by one
        ray spacing. Conservative: a ray left out cannot hit (a moving obstacle's circle is
        moved with its body by :meth:`advance`, so it holds at every step)."""
        circles = self._obstacle_circles
        if not len(circles):
            return np.zeros(0, dtype=np.intp)
        # no circle within reach, by a margin far above the rounding of the test below: the
        # same answer without its numpy calls (most steps)
        far = range_m + 1e-6
        if all(
            (cx - ox) ** 2 + (cy - oy) ** 2 > (far + r) ** 2 for cx, cy, r in self._scan_circles
        ):
            return np.zeros(0, dtype=np.intp)
        dx = circles[:, 0] - ox
        dy = circles[:, 1] - oy
        d = np.hypot(dx, dy)
        radius = circles[:, 2]
        near = d < range_m + radius
        if not near.any():
            return np.zeros(0, dtype=np.intp)
        if np.any(d[near] <= radius[near]):
            return None  # inside a circle: any ray may hit
        bearing = np.arctan2(dy[near], dx[near]) - self._theta
        half = np.arcsin(radius[near] / d[near]) + self._ray_spacing
        off = self._angles[:, None] - bearing[None, :]
        off = np.abs((off + math.pi) % (2 * math.pi) - math.pi)
        return np.flatnonzero((off <= half[None, :]).any(axis=1))

    def contact(self) -> Contact:
        """Closest distance between the robot body and every obstacle (pybullet
        getClosestPoints); collision when it is <= 0."""
        cid = self._client()
        best = CLEARANCE_CAP_M
        # an obstacle whose footprint lies farther than the cap (and a metre) from every point
        # of the body has no closest point within the cap: it is not asked
        reach = CLEARANCE_CAP_M + 1.0 + self._body_reach
        x, y = self._x, self._y
        for bid, (cx, cy, r) in zip(self._obstacle_ids, self._obstacle_reach, strict=True):
            if (cx - x) ** 2 + (cy - y) ** 2 > (reach + r) ** 2:
                continue
            pts = p.getClosestPoints(
                self._robot, bid, CLEARANCE_CAP_M, linkIndexA=-1, physicsClientId=cid
            )
            for cp in pts:
                best = min(best, float(cp[8]))
        return Contact(collision=best <= 0.0, min_clearance=best)

    # -- frames ----------------------------------------------------------------------------
    def scanner_pose_robot(self) -> tuple[np.ndarray, np.ndarray]:
        """Scanner origin in base_link (x forward, y left, z up) and its quaternion xyzw."""
        sc = self.world.scanner
        return np.array([sc.mount_forward, 0.0, sc.mount_height]), np.array([0.0, 0, 0, 1])

    def camera_pan_pose_robot(self) -> tuple[np.ndarray, np.ndarray]:
        """camera_pan link (x along the view direction, z up) in base_link, at the pan angle."""
        r = self.world.robot
        return np.array([r.delta, 0.0, r.camera_height]), np.array(_quat_z(self._phi))

    def transforms(self) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """TF tree for the current state: (parent, child, translation (3,), quaternion xyzw
        (4,)) for world->base_link, base_link->camera_pan, camera_pan->camera (optical frame:
        z forward, x right, y down) and base_link->scanner."""
        # the constant transforms are shared read-only arrays, made once
        return [
            ("world", "base_link", np.array([self._x, self._y, 0.0]),
             np.array(_quat_z(self._theta))),
            ("base_link", "camera_pan", self._tf_pan_t, np.array(_quat_z(self._phi))),
            self._tf_optical,
            self._tf_scanner,
        ]  # fmt: skip


def _quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """xyzw quaternion of a rotation matrix (Shepperd's method)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q
