"""The sensor and robot specs of a world (pure, no pybullet): the camera, the scanner, the robot.

A world file's ``[camera]``, ``[scanner]`` and ``[robot]`` tables become these dataclasses; the
simulator builds its robot and sensors from them.

Frames: the world frame has z up; the robot frame F_R has its origin at R on the ground, x
forward, y left (the paper's image-style robot frame has x' to the RIGHT and z' FORWARD, used by
the scan's ``points_robot``). The pinhole camera has X growing to the RIGHT of the image and Y
growing DOWN; pixel (u, v) = (column, row) index, so the principal point of a W x H image is at
((W - 1) / 2, (H - 1) / 2) and pixel centres sit on integers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RENDERERS = ("tiny", "numpy")
"""What can draw a camera's frames (:attr:`CameraSpec.renderer`): pybullet's tiny renderer,
or :mod:`vortexnav.sim.raster`. The command line's choices are
:data:`vortexnav.nav.choices.RENDERERS` (the same names: ``tests/test_startup.py``)."""


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{owner}.{name} must be a number, got {value!r}")
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"{owner}.{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole camera with square pixels.

    Attributes:
        width, height: image size [px] (paper: 320 x 240).
        hfov_deg: HORIZONTAL field of view [deg]. 100 deg by default (DESIGN.md feasibility notes:
            the method needs a wide FOV); the vertical FOV follows from square pixels.
        near, far: clipping planes [m].
        min_pixels: a feature sphere is observed when it covers at least this many pixels of the
            segmentation mask (smaller blobs give centroids too noisy to be worth matching).
        renderer: what draws the spheres and boxes of a frame: "tiny" (pybullet's tiny
            renderer, the default) or "numpy" (:mod:`vortexnav.sim.raster`: true spheres and
            box faces ray-cast in numpy, without the tiny renderer's frame buffers).
    """

    width: int = 320
    height: int = 240
    hfov_deg: float = 100.0
    near: float = 0.05
    far: float = 60.0
    min_pixels: int = 2
    renderer: str = "tiny"

    def __post_init__(self) -> None:
        for name in ("width", "height", "min_pixels"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"camera.{name} must be an integer >= 1, got {value!r}")
        _check_positive("camera", hfov_deg=self.hfov_deg, near=self.near, far=self.far)
        if self.hfov_deg >= 170:
            raise ValueError(f"camera.hfov_deg must be < 170, got {self.hfov_deg}")
        if self.far <= self.near:
            raise ValueError(f"camera.far ({self.far}) must be > camera.near ({self.near})")
        if self.renderer not in RENDERERS:
            raise ValueError(f"camera.renderer must be one of {RENDERERS}, got {self.renderer!r}")

    @property
    def fx(self) -> float:
        """Focal length [px] along u: (W/2) / tan(hfov/2)."""
        return (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        """Focal length [px] along v; square pixels, so fy = fx = (H/2) / tan(vfov/2)."""
        return self.fx

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2

    @property
    def vfov_deg(self) -> float:
        """Vertical FOV [deg], what pybullet's computeProjectionMatrixFOV takes."""
        return math.degrees(2 * math.atan((self.height / 2) / self.fy))

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (n, 2) -> normalized coordinates (n, 2): X = (u - cx)/fx, Y = (v - cy)/fy."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return np.column_stack(((uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy))

    def to_pixels(self, XY: np.ndarray) -> np.ndarray:
        """Normalized coordinates (n, 2) -> pixels (n, 2)."""
        XY = np.asarray(XY, dtype=float).reshape(-1, 2)
        return np.column_stack((XY[:, 0] * self.fx + self.cx, XY[:, 1] * self.fy + self.cy))


@dataclass(frozen=True)
class ScannerSpec:
    """Planar range scanner in front of the robot.

    Attributes:
        range_m: maximum range [m] (paper: 3 m).
        n_rays: number of rays, equally spaced over ``fov_deg`` (181 over 180 deg: 1 deg apart).
        fov_deg: angular span, centred on the robot's forward axis [deg].
        mount_forward: scanner origin ahead of R along the robot's x axis [m]. With the default
            0.5 m and 3 m range it reaches 3.5 m ahead of R, the grid's forward extent.
        mount_height: height of the scan plane above the ground [m].
    """

    range_m: float = 3.0
    n_rays: int = 181
    fov_deg: float = 180.0
    mount_forward: float = 0.5
    mount_height: float = 0.3

    def __post_init__(self) -> None:
        if isinstance(self.n_rays, bool) or not isinstance(self.n_rays, int) or self.n_rays < 1:
            raise ValueError(f"scanner.n_rays must be an integer >= 1, got {self.n_rays!r}")
        _check_positive(
            "scanner", range_m=self.range_m, fov_deg=self.fov_deg, mount_height=self.mount_height
        )
        if self.fov_deg > 360:
            raise ValueError(f"scanner.fov_deg must be <= 360, got {self.fov_deg}")
        if not math.isfinite(self.mount_forward):
            raise ValueError("scanner.mount_forward must be finite")

    @property
    def angles(self) -> np.ndarray:
        """Ray angles [rad] in the scanner frame: 0 forward, counter-clockwise positive."""
        half = math.radians(self.fov_deg) / 2
        if self.n_rays == 1:
            return np.zeros(1)
        return np.linspace(-half, half, self.n_rays)


@dataclass(frozen=True)
class RobotSpec:
    """Unicycle robot geometry.

    Attributes:
        body_size: collision box extents (length along x, width along y, height) [m].
        body_offset: centre of the box in the robot frame (forward, left, up) [m]; the default
            puts the box from 0.3 m behind R to 0.7 m ahead of it (the camera sits on its front
            edge) and 0.05 m above the ground.
        delta: distance R -> optical centre C along the robot's forward axis [m] (paper: 0.7).
        camera_height: height of the optical centre above the ground [m].
        pan_limit: |phi| <= pan_limit [rad] (paper: pi/2).
    """

    body_size: tuple[float, float, float] = (1.0, 0.6, 0.5)
    body_offset: tuple[float, float, float] = (0.2, 0.0, 0.3)
    delta: float = 0.7
    camera_height: float = 0.8
    pan_limit: float = math.pi / 2

    def __post_init__(self) -> None:
        size = tuple(float(v) for v in self.body_size)
        offset = tuple(float(v) for v in self.body_offset)
        if len(size) != 3 or len(offset) != 3:
            raise ValueError("robot.body_size and robot.body_offset need 3 values")
        _check_positive("robot", **{f"body_size[{i}]": v for i, v in enumerate(size)})
        if not all(math.isfinite(v) for v in offset):
            raise ValueError("robot.body_offset must be finite")
        _check_positive("robot", camera_height=self.camera_height, pan_limit=self.pan_limit)
        if not math.isfinite(self.delta) or self.delta < 0:
            raise ValueError(f"robot.delta must be finite and >= 0, got {self.delta}")
        object.__setattr__(self, "body_size", size)
        object.__setattr__(self, "body_offset", offset)
