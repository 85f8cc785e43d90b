"""Sensor and matching noise models for robustness studies, seeded, all off by default.

A :class:`NoiseSpec` names the noise of one run; :class:`NoisyPlatform` wraps a platform and
applies it to every observation, drawing from the run's one random generator (the replay's, so
the same seed gives the same noise). With every level 0 (the default) the wrapper is not used at
all: the paper's runs are untouched.

Models (each field of :class:`NoiseSpec`; units in the name):

- ``image_sigma``: additive Gaussian noise on every RGB channel [grey levels, 0..255], drawn per
  pixel and step (sensor noise), then rounded and clipped to uint8;
- ``blur_px``: Gaussian blur of standard deviation ``blur_px`` [px] (defocus, motion), at most
  ``MAX_BLUR_PX`` (a kernel of ~8 sigma is allocated per frame);
- ``brightness_gain``, ``brightness_offset``: the replay's image is ``gain * I + offset``
  [grey levels] before blur and noise (the scene lit differently from teach time; the key
  images are the teach images, unchanged);
- ``scan_sigma_m``: additive Gaussian range noise on every returned ray [m]; a ray pushed past
  the scanner's range returns nothing, one pushed below 1 cm is held at 1 cm;
- ``scan_drop``: probability that a ray returns nothing (dropped), each ray independently;
- ``feature_dropout``: probability that an ideal feature is not seen (each feature and step);
- ``outlier_fraction``: probability that a matched point is matched to a wrong place: its
  current pixel is replaced by one drawn uniformly in the image (a gross outlier that passed
  the checks). With ideal features, each seen ideal feature (the identity matching cannot
  reject it); with an image database (``build-db --features orb|sift``), each checked pair
  the image front-end gives the controller instead (:class:`OutlierFrontEnd`, after the
  geometric check and the frame-to-frame tracking, whose own state keeps the clean points:
  an outlier lasts one step), the ideal features then left alone.

The image models apply to rendered frames (the image front-ends see them; ideal features come
from the segmentation mask and do not); the ideal-matching models apply to the observation's
ideal features, in either vision mode; the scan models to every scan. Order within a step:
scan, features, image (brightness, blur, noise), then the image front-end's outliers, drawn
once per observation and key image matched (the switching rules may match the observation
with several key images; each draws its own, and a key matched again at the same step gives
the same pairs). Every draw is from the run's one generator, in that order: the same seed gives
bit-identical noise, and a level of 0 draws nothing.

- ``odom_scale_pct``, ``odom_yaw_deg_per_m``, ``odom_noise_pct``,
  ``odom_yaw_noise_deg_per_sqrt_m``: the drift of the odometry the navigator is given (the
  velocities the platform applied, as wheel odometry measures them: the model of
  :class:`OdometryDrift` on each step's distance and turn, drawn after the step's observation;
  :meth:`NoisyPlatform.odometry_velocities`). Only a primary task that reads odometry uses it
  (the lateral task on image databases, between resections); the robot moves as commanded and
  the paper's integral of v is the applied one. The teach drive's own drift is
  ``vortexnav teach --odom-drift`` (:class:`OdometryDrift`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from vortexnav.errors import ParameterError
from vortexnav.nav.types import Features, Matches, Observation, ScanData

MIN_RANGE_M = 0.01
MAX_BLUR_PX = 50.0  # a 401 px kernel: a frame blurred past any feature, still ~ms per frame
#: the :class:`NoiseSpec` levels of the odometry the navigator is given (read by a primary task
#: that carries its pose on odometry only)
ODOMETRY_LEVELS = (
    "odom_scale_pct",
    "odom_yaw_deg_per_m",
    "odom_noise_pct",
    "odom_yaw_noise_deg_per_sqrt_m",
)


@dataclass(frozen=True)
class NoiseSpec:
    """The noise of one run (see the module docstring); the defaults are no noise at all."""

    image_sigma: float = 0.0
    blur_px: float = 0.0
    brightness_gain: float = 1.0
    brightness_offset: float = 0.0
    scan_sigma_m: float = 0.0
    scan_drop: float = 0.0
    feature_dropout: float = 0.0
    outlier_fraction: float = 0.0
    odom_scale_pct: float = 0.0
    odom_yaw_deg_per_m: float = 0.0
    odom_noise_pct: float = 0.0
    odom_yaw_noise_deg_per_sqrt_m: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                raise ParameterError(f"noise {f.name} must be a finite number, got {v!r}")
        nonnegative = (
            "image_sigma",
            "blur_px",
            "scan_sigma_m",
            "odom_noise_pct",
            "odom_yaw_noise_deg_per_sqrt_m",
        )
        for name in nonnegative:
            if getattr(self, name) < 0:
                raise ParameterError(f"noise {name} must be >= 0, got {getattr(self, name)}")
        if self.blur_px > MAX_BLUR_PX:
            raise ParameterError(f"noise blur_px must be <= {MAX_BLUR_PX:g} px, got {self.blur_px}")
        for name in ("scan_drop", "feature_dropout", "outlier_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise ParameterError(f"noise {name} must be in [0, 1], got {getattr(self, name)}")
        if self.brightness_gain <= 0:
            raise ParameterError(f"noise brightness_gain must be > 0, got {self.brightness_gain}")
        if self.odom_scale_pct <= -100:
            raise ParameterError(f"noise odom_scale_pct must be > -100, got {self.odom_scale_pct}")

    @classmethod
    def from_dict(cls, d: dict, source: str = "noise") -> NoiseSpec:
        """From ``{"image_sigma": 3.0, ...}`` (values may be strings, as from ``--noise``)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ParameterError(
                f"{source}: unknown noise {unknown[0]!r} (known: {', '.join(sorted(known))})"
            )
        out = {}
        for k, v in d.items():
            try:
                out[k] = float(v)
            except (TypeError, ValueError):
                raise ParameterError(f"{source}: noise {k} must be a number, got {v!r}") from None
        return cls(**out)

    @classmethod
    def from_items(cls, items, source: str = "--noise") -> NoiseSpec:
        """From ``["image_sigma=3", "blur_px=1"]`` (the CLI's repeatable option; a key given
        twice is an error, not the last one winning)."""
        d: dict[str, str] = {}
        for item in items:
            key, sep, value = str(item).partition("=")
            if not sep or not key.strip():
                raise ParameterError(f"{source} expects key=value, got {item!r}")
            key = key.strip()
            if key in d:
                raise ParameterError(
                    f"{source} {key}: given twice ({key}={d[key]} and {key}={value.strip()})"
                )
            d[key] = value.strip()
        return cls.from_dict(d, source)

    def to_dict(self, *, changed_only: bool = False) -> dict[str, float]:
        """Every level, or only those that differ from no noise."""
        base = NoiseSpec()
        return {
            f.name: float(getattr(self, f.name))
            for f in fields(self)
            if not changed_only or getattr(self, f.name) != getattr(base, f.name)
        }

    @property
    def active(self) -> bool:
        """Any noise at all."""
        return self != NoiseSpec()

    @property
    def odometry_active(self) -> bool:
        return self.odometry_drift().active

    def odometry_drift(self) -> OdometryDrift:
        """The ``odom_*`` levels: the drift of the odometry the navigator is given."""
        return OdometryDrift(
            self.odom_scale_pct,
            self.odom_yaw_deg_per_m,
            self.odom_noise_pct,
            self.odom_yaw_noise_deg_per_sqrt_m,
        )

    @property
    def image_active(self) -> bool:
        return (
            self.image_sigma > 0
            or self.blur_px > 0
            or self.brightness_gain != 1
            or self.brightness_offset != 0
        )


def noisy_image(image: np.ndarray, spec: NoiseSpec, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> the same with brightness change, blur and noise (in that order).

    One float32 copy of the image, worked on in place (each step as its plain expression
    computes it: the same bits, a third less time than a new array per step)."""
    import cv2

    img = np.asarray(image, dtype=np.float32)
    if img is image or not img.flags.writeable:  # never the caller's own array
        img = img.copy()
    if spec.brightness_gain != 1 or spec.brightness_offset != 0:
        np.multiply(img, spec.brightness_gain, out=img)
        if spec.brightness_offset != 0:  # adding 0 changes no value of a non-negative image
            np.add(img, spec.brightness_offset, out=img)
    if spec.blur_px > 0:
        cv2.GaussianBlur(img, (0, 0), sigmaX=spec.blur_px, sigmaY=spec.blur_px, dst=img)
    if spec.image_sigma > 0:
        # OpenCV's normal generator, seeded from the run's generator at every frame: the same
        # draws for the same seed, a third of the time of numpy's for a 320 x 240 x 3 frame
        cv2.setRNGSeed(int(rng.integers(2**31)))
        noise = np.empty(img.shape, np.float32)
        sigma = (float(spec.image_sigma),) * (img.shape[2] if img.ndim == 3 else 1)
        cv2.randn(noise, (0.0,) * len(sigma), sigma)
        np.add(img, noise, out=img)
    np.rint(img, out=img)
    np.clip(img, 0, 255, out=img)
    return img.astype(np.uint8)


def noisy_scan(
    scan: ScanData, spec: NoiseSpec, rng: np.random.Generator, range_max: float
) -> ScanData:
    """Range noise and dropped rays; hit points moved along their rays (``points_robot`` is
    rebuilt from the hits' own directions, so the scanner's mounting is kept)."""
    ranges = np.asarray(scan.ranges, dtype=float)
    angles = np.asarray(scan.angles, dtype=float)
    hit = np.isfinite(ranges)
    pts = np.asarray(scan.points_robot, dtype=float).reshape(-1, 2)
    # ray direction in the (x' right, z' forward) frame of points_robot
    d_hit = np.column_stack((-np.sin(angles[hit]), np.cos(angles[hit])))
    r_hit = ranges[hit]
    new_r = r_hit.copy()
    if spec.scan_sigma_m > 0:
        new_r = np.maximum(r_hit + rng.normal(0.0, spec.scan_sigma_m, r_hit.shape), MIN_RANGE_M)
    keep = new_r <= range_max
    if spec.scan_drop > 0:
        keep &= rng.random(len(ranges))[hit] >= spec.scan_drop
    new_pts = pts + (new_r - r_hit)[:, None] * d_hit
    out_r = np.full_like(ranges, np.inf)
    idx = np.flatnonzero(hit)
    out_r[idx[keep]] = new_r[keep]
    return ScanData(angles, out_r, new_pts[keep])


def noisy_features(feats: Features, spec: NoiseSpec, rng: np.random.Generator, camera) -> Features:
    """Dropout, then gross outliers, of ideal features (``camera``: width, height, fx, fy,
    cx, cy)."""
    ids = np.asarray(feats.ids)
    uv = np.asarray(feats.uv, dtype=float).reshape(-1, 2)
    if spec.feature_dropout > 0:
        seen = rng.random(len(ids)) >= spec.feature_dropout
        ids, uv = ids[seen], uv[seen]
    if spec.outlier_fraction > 0:
        wrong = rng.random(len(ids)) < spec.outlier_fraction
        k = int(wrong.sum())
        uv = uv.copy()
        uv[wrong] = rng.uniform((0.0, 0.0), (camera.width - 1.0, camera.height - 1.0), (k, 2))
    XY = np.column_stack(((uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy))
    return Features(ids, uv, XY)


def noisy_matches(
    matches: Matches, fraction: float, rng: np.random.Generator, intrinsics
) -> Matches:
    """Gross outliers among an image front-end's checked pairs: each pair's current point
    (``uv_px`` and ``XY``) replaced, with probability ``fraction``, by a pixel drawn uniformly
    in the image; the key points, ids, tracks and info kept (``intrinsics``: width, height and
    ``normalized``, the front-end's camera)."""
    uv = np.asarray(matches.uv_px, dtype=float).reshape(-1, 2)
    wrong = rng.random(len(uv)) < fraction
    k = int(wrong.sum())
    if k == 0:
        return matches
    uv = uv.copy()
    size = (intrinsics.width - 1.0, intrinsics.height - 1.0)
    uv[wrong] = rng.uniform((0.0, 0.0), size, (k, 2))
    XY = np.asarray(matches.XY, dtype=float).copy()
    XY[wrong] = intrinsics.normalized(uv[wrong])
    return replace(matches, uv_px=uv, XY=XY)


class OutlierFrontEnd:
    """An image front-end whose checked pairs carry the gross outliers of ``outlier_fraction``
    (:func:`noisy_matches`), drawn once per observation and key image: the same observation
    and key give the same matches (the front-end contract), the inner front-end asked once.

    Args:
        inner: the image front-end (:class:`vortexnav.nav.image_frontend.ImageFrontEnd`;
            other attributes pass through).
        fraction: the probability that a pair's current point is replaced, in (0, 1].
        rng: the run's random generator.
        intrinsics: the front-end's camera (width, height [px], ``normalized``).
    """

    def __init__(self, inner, fraction: float, rng: np.random.Generator, intrinsics) -> None:
        self.inner = inner
        self.fraction = float(fraction)
        self.rng = rng
        self.intrinsics = intrinsics
        self._observation: Observation | None = None
        self._matches: dict[int, Matches] = {}  # key index -> this observation's matches

    def __getattr__(self, name):
        return getattr(self.inner, name)

    @property
    def name(self) -> str:
        return self.inner.name

    def match(self, observation: Observation, key) -> Matches:
        if observation is not self._observation:
            self._observation, self._matches = observation, {}
        hit = self._matches.get(key.index)
        if hit is None:
            clean = self.inner.match(observation, key)
            hit = noisy_matches(clean, self.fraction, self.rng, self.intrinsics)
            self._matches[key.index] = hit
        return hit


class NoisyPlatform:
    """A platform whose observations carry the noise of ``spec``.

    Args:
        inner: the platform to wrap (``observe``/``act``; other attributes pass through).
        spec: the noise levels.
        rng: the run's random generator.
        range_max: the scanner's range [m] (a ray pushed past it returns nothing).
    """

    def __init__(self, inner, spec: NoiseSpec, rng: np.random.Generator, range_max: float):
        self.inner = inner
        self.spec = spec
        self.rng = rng
        self.range_max = float(range_max)
        self._drift = spec.odometry_drift()  # the odometry's, made once (read every step)

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def observe(self, t_ns: int) -> Observation:
        obs = self.inner.observe(t_ns)
        s, rng = self.spec, self.rng
        changes = {}
        if s.scan_sigma_m > 0 or s.scan_drop > 0:
            changes["scan"] = noisy_scan(obs.scan, s, rng, self.range_max)
        if (s.feature_dropout > 0 or s.outlier_fraction > 0) and obs.features is not None:
            changes["features"] = noisy_features(obs.features, s, rng, obs.camera)
        if s.image_active and obs.image is not None:
            changes["image"] = noisy_image(obs.image, s, rng)
            changes["image_jpeg"] = None  # the held JPEG (if any) shows the clean frame
        return replace(obs, **changes) if changes else obs

    def act(self, command, dt: float):
        return self.inner.act(command, dt)

    def odometry_velocities(self, v: float, omega: float, dt: float) -> tuple[float, float]:
        """The odometry of the velocities the platform applied over ``dt`` [s]: (v [m/s],
        omega [rad/s]) with the ``odom_*`` drift of the spec (:meth:`OdometryDrift.step` on
        the step's distance and turn), drawn after the step's observation; unchanged (and
        nothing drawn) without it."""
        drift = self._drift
        if not drift.active or dt <= 0:
            return v, omega
        ds, dth = drift.step(v * dt, omega * dt, self.rng)
        return ds / dt, dth / dt


@dataclass(frozen=True)
class OdometryDrift:
    """Wheel-odometry error of a teach drive: what a real robot's recorded key poses carry.

    The recorded pose is dead reckoning of the true motion, step by step: each step's distance
    ds [m] and heading change dtheta [rad] (from the true poses) are recorded as

        ds' = ds (1 + scale_pct / 100) + N(0, (noise_pct / 100)^2 |ds| [m])
        dtheta' = dtheta + yaw_deg_per_m |ds| + N(0, yaw_noise_deg_per_sqrt_m^2 |ds|)

    (the angles converted to radians), and integrated from the true start pose. ``scale_pct``
    is the systematic distance error (a wheel radius off by that fraction; + records more
    distance than driven), ``yaw_deg_per_m`` the systematic heading drift (unequal wheels, a
    wheel base off), ``noise_pct`` and ``yaw_noise_deg_per_sqrt_m`` the random walks (slip,
    encoder quantisation): the standard deviation of the distance error after 1 m of path [%
    of 1 m] and of the heading error after 1 m [deg]. Every level 0 (the default): no drift.
    The random parts are drawn from the run's generator.
    """

    scale_pct: float = 0.0
    yaw_deg_per_m: float = 0.0
    noise_pct: float = 0.0
    yaw_noise_deg_per_sqrt_m: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                raise ParameterError(f"odometry drift {f.name} must be a finite number, got {v!r}")
        for name in ("noise_pct", "yaw_noise_deg_per_sqrt_m"):
            if getattr(self, name) < 0:
                raise ParameterError(
                    f"odometry drift {name} must be >= 0, got {getattr(self, name)}"
                )
        if self.scale_pct <= -100:
            raise ParameterError(f"odometry drift scale_pct must be > -100, got {self.scale_pct}")

    @classmethod
    def from_items(cls, items, source: str = "--odom-drift") -> OdometryDrift:
        """From ``["scale_pct=1.5", "yaw_deg_per_m=0.5"]`` (the CLI's repeatable option)."""
        known = {f.name for f in fields(cls)}
        out: dict[str, float] = {}
        for item in items:
            key, sep, value = str(item).partition("=")
            key = key.strip()
            if not sep or key not in known:
                raise ParameterError(
                    f"{source} expects key=value with a key of {', '.join(sorted(known))}, "
                    f"got {item!r}"
                )
            if key in out:
                raise ParameterError(f"{source} {key}: given twice")
            try:
                out[key] = float(value)
            except ValueError:
                raise ParameterError(f"{source} {key} must be a number, got {value!r}") from None
        return cls(**out)

    def to_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @property
    def active(self) -> bool:
        return self != OdometryDrift()

    def step(self, ds: float, dth: float, rng: np.random.Generator) -> tuple[float, float]:
        """The recorded (ds' [m], dtheta' [rad]) of one step's true distance ``ds`` and turn
        ``dth`` (the model of the class docstring; the random parts drawn from ``rng``)."""
        a = abs(ds)
        ds_o = ds * (1.0 + self.scale_pct / 100.0)
        if self.noise_pct > 0:
            ds_o += rng.normal(0.0, self.noise_pct / 100.0 * math.sqrt(a))
        dth_o = dth + math.radians(self.yaw_deg_per_m) * a
        if self.yaw_noise_deg_per_sqrt_m > 0:
            dth_o += rng.normal(0.0, math.radians(self.yaw_noise_deg_per_sqrt_m) * math.sqrt(a))
        return ds_o, dth_o


class DriftingOdometry:
    """Dead reckoning with the errors of an :class:`OdometryDrift`: feed it the true pose of
    each step (:meth:`update`), it returns the recorded one. The first pose is recorded as is.

    Args:
        spec: the drift levels.
        rng: the run's random generator.
    """

    def __init__(self, spec: OdometryDrift, rng: np.random.Generator) -> None:
        self.spec = spec
        self.rng = rng
        self._true = None  # the last true pose (x, y, theta)
        self._odom = None  # the last recorded pose

    def update(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        """The recorded pose (x [m], y [m], theta [rad]) for the true pose of this step."""
        if self._true is None:
            self._true = self._odom = (float(x), float(y), float(theta))
            return self._odom
        tx, ty, tth = self._true
        dth = math.remainder(theta - tth, math.tau)
        mid_t = tth + 0.5 * dth  # a unicycle's chord over one step lies along its mid heading
        ds = math.cos(mid_t) * (x - tx) + math.sin(mid_t) * (y - ty)
        ds_o, dth_o = self.spec.step(ds, dth, self.rng)
        ox, oy, oth = self._odom
        mid = oth + 0.5 * dth_o
        th_o = math.remainder(oth + dth_o, math.tau)
        self._odom = (ox + ds_o * math.cos(mid), oy + ds_o * math.sin(mid), th_o)
        self._true = (float(x), float(y), float(theta))
        return self._odom
