"""Analytic ideal features (the ``analytic`` vision mode, issue 15): no rendering.

What the rendered mode measures from the segmentation mask (each visible sphere's pixel
centroid and pixel count), computed from geometry instead, for Monte-Carlo sweeps. Never the
default, never used for the paper's report; validated against the rendered mode
(``tests/test_analytic.py``, ``benchmarks/validate_analytic.py``).

The rule, per sphere (centre P, radius r; camera optical frame z forward, x right, y down):

1. **Candidates**: spheres whose bounding sphere intersects the view frustum (z > near).
2. **Image of the sphere**: the cone tangent to the sphere cuts the image plane in an ellipse
   (c the unit vector to P, k = cos^2 of its angular radius, sin = r / |P|); its centre is
   (X0, Y0) = (c_x, c_y) c_z / (k - c_x^2 - c_y^2), its area follows from the conic's matrix.
   Pixel coordinates follow the renderer's own convention, measured: ``RENDER_OFFSET_PX``.
3. **Samples**: the centre and two rings (``RINGS``: 6 points at 0.5 r, 12 at 0.85 r) in the
   plane through P perpendicular to the line of sight (the visible disc), each weighted by the
   share of the disc's area it stands for (``WEIGHTS``).
4. **Occlusion**: a sample is hidden when it projects outside the image, when a nearer sphere
   covers its line of sight (numpy, ray/sphere), or when an obstacle does (one pybullet
   ``rayTestBatch`` from the optical centre to every sample of every candidate whose image
   overlaps an obstacle's image; the others cannot be occluded by one).
5. **Observation**: with every sample visible, the image point is the ellipse's centre and the
   pixel count its area; with some hidden, the mean of the visible samples' image points and
   the area times the visible fraction. A sphere is observed when that count is
   >= ``camera.min_pixels`` (as in rendered mode) and at least one sample is visible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

RENDER_OFFSET_PX = (0.5, -0.5)
"""Where the tiny renderer puts a point (du, dv) [px], relative to the pinhole model of
``CameraSpec`` (u = fx X + cx, v = fy Y + cy): half a pixel right and half a pixel up (measured
on the ground's horizon and on the centroids of 7000 sphere images; tests/test_analytic.py)."""
RINGS = ((6, 0.5), (12, 0.85))
"""Sample rings of the visible disc: (count, radius / r). With the centre, 19 samples; each
stands for an equal share of its annulus (centre: r/4; rings split at 0.675 r)."""
N_SAMPLES = 1 + sum(n for n, _ in RINGS)
_EDGES = (0.0, 0.25, 0.675, 1.0)
WEIGHTS = np.concatenate(
    [[_EDGES[1] ** 2]]
    + [np.full(n, (_EDGES[k + 2] ** 2 - _EDGES[k + 1] ** 2) / n) for k, (n, _) in enumerate(RINGS)]
)
"""(N_SAMPLES,) share of the disc's area each sample stands for (sums to 1)."""


def frustum_mask(
    P_cam: np.ndarray, radius: float, tan_h: float, tan_v: float, near: float, far: float
) -> np.ndarray:
    """(n,) bool: the spheres (centres P_cam (n, 3) in the optical frame, radius [m]) whose
    bounding sphere meets the frustum |x| <= tan_h z, |y| <= tan_v z, near <= z <= far."""
    x, y, z = P_cam[:, 0], P_cam[:, 1], P_cam[:, 2]
    nh = math.sqrt(1 + tan_h**2)
    nv = math.sqrt(1 + tan_v**2)
    return (
        (z > near - radius)
        & (z < far + radius)
        & (np.abs(x) - tan_h * z < radius * nh)
        & (np.abs(y) - tan_v * z < radius * nv)
    )


def ellipse_of_sphere(P_cam: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre (n, 2) and area (n,) of the image of each sphere in NORMALIZED coordinates.

    The tangent cone (q . c)^2 = k |q|^2, q = (X, Y, 1), is the conic
    q^T (c c^T - k I) q = 0; its centre solves the 2x2 linear part, its area is
    pi / sqrt(det A) * (-det M / det A) with A the 2x2 block and M the 3x3 matrix.
    Requires |P| > radius and the sphere in front of the camera (the conic an ellipse).
    """
    d = np.linalg.norm(P_cam, axis=1)
    c = P_cam / d[:, None]
    k = 1.0 - (radius / d) ** 2  # cos^2 of the angular radius
    cx, cy, cz = c[:, 0], c[:, 1], c[:, 2]
    den = k - cx**2 - cy**2
    X0 = cx * cz / den
    Y0 = cy * cz / den
    # conic matrix M = c c^T - k I, A its top-left 2x2 block
    a11 = cx * cx - k
    a22 = cy * cy - k
    a12 = cx * cy
    detA = a11 * a22 - a12 * a12
    a13, a23, a33 = cx * cz, cy * cz, cz * cz - k
    detM = (
        a11 * (a22 * a33 - a23 * a23)
        - a12 * (a12 * a33 - a23 * a13)
        + a13 * (a12 * a23 - a22 * a13)
    )
    area = math.pi * (detM / detA) / np.sqrt(detA)  # A is negative definite here
    return np.column_stack((X0, Y0)), area


def disc_samples(P_cam: np.ndarray, radius: float) -> np.ndarray:
    """(n, N_SAMPLES, 3) points of each sphere's visible disc: the centre and the ``RINGS``,
    in the plane through the centre perpendicular to the line of sight."""
    n = len(P_cam)
    view = P_cam / np.linalg.norm(P_cam, axis=1)[:, None]
    # e1: horizontal in the image (perpendicular to view and to the optical y axis)
    e1 = np.cross(np.array([0.0, 1.0, 0.0]), view)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(view, e1)
    out = np.empty((n, N_SAMPLES, 3))
    out[:, 0] = P_cam
    k = 1
    for count, rad in RINGS:
        ang = 2 * math.pi * (np.arange(count) + 0.5 * (k > 1)) / count
        ring = (rad * radius) * (
            np.cos(ang)[None, :, None] * e1[:, None, :]
            + np.sin(ang)[None, :, None] * e2[:, None, :]
        )
        out[:, k : k + count] = P_cam[:, None, :] + ring
        k += count
    return out


def hidden_by_spheres(samples: np.ndarray, P_cam: np.ndarray, radius: float) -> np.ndarray:
    """(n, S) bool: the line of sight to sample s of sphere i passes through another sphere j
    nearer than that sample (spheres: centres P_cam (n, 3), common radius). Only pairs whose
    angular discs overlap are tested."""
    n, s, _ = samples.shape
    out = np.zeros((n, s), dtype=bool)
    if n < 2:
        return out
    dist = np.linalg.norm(P_cam, axis=1)
    u = P_cam / dist[:, None]
    alpha = np.arcsin(np.minimum(1.0, radius / dist))
    ang = np.arccos(np.clip(u @ u.T, -1.0, 1.0))
    pair = (ang < alpha[:, None] + alpha[None, :]) & (dist[None, :] < dist[:, None])
    i, j = np.nonzero(pair)  # sphere j is nearer than i and their discs overlap
    if not len(i):
        return out
    smp = samples[i]  # (p, S, 3)
    sd = np.linalg.norm(smp, axis=2)
    su = smp / sd[:, :, None]
    t = np.einsum("psk,pk->ps", su, P_cam[j])
    d2 = np.sum(P_cam[j] ** 2, axis=1)[:, None] - t**2
    hit = (d2 < radius**2) & (t > 0) & (t < sd)
    np.logical_or.at(out, i, hit)
    return out


def in_rects(uv: np.ndarray, depth: np.ndarray, rects) -> np.ndarray:
    """(m,) bool: points uv (m, 2) [px] at distance depth (m,) [m] inside any rectangle
    (u0, u1, v0, v1, d): its image bounds and d its distance from the optical centre."""
    out = np.zeros(len(uv), dtype=bool)
    for u0, u1, v0, v1, d in rects:
        inside = (uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1)
        out |= inside & (depth > d)
    return out


def hidden_by_boxes(
    origin: np.ndarray,
    points: np.ndarray,
    centres: np.ndarray,
    world_to_box: np.ndarray,
    half: np.ndarray,
) -> np.ndarray:
    """(m,) bool: the segment from ``origin`` (3,) to each of ``points`` (m, 3) (world frame)
    crosses one of the boxes (centres (b, 3), rotations world -> box (b, 3, 3), half extents
    (b, 3)): the slab test, exact for the boxes the renderer draws."""
    out = np.zeros(len(points), dtype=bool)
    for c, rot, h in zip(centres, world_to_box, half, strict=True):
        o = rot @ (origin - c)
        d = (points - c) @ rot.T - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-h - o) / d
            t2 = (h - o) / d
        inside = np.abs(o) <= h
        lo = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        hi = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        t_in = lo.max(axis=1)
        t_out = hi.min(axis=1)
        out |= (t_in <= t_out) & (t_out >= 0.0) & (t_in <= 1.0)
    return out


def analytic_features(
    P_cam: np.ndarray,
    radius: float,
    camera,
    blocked: Callable[[np.ndarray], np.ndarray],
    rects: Sequence[tuple[float, float, float, float, float]] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observed spheres among candidates P_cam (n, 3) (optical frame, in front).

    Args:
        blocked: maps sample points (m, 3) in the optical frame to (m,) bool "an obstacle is
            on the line of sight from the optical centre" (the simulator's rayTestBatch).
        rects: (u0, u1, v0, v1, d) per obstacle: image rectangle [px] bounding its image and
            its distance d [m] from the optical centre. Only the samples inside a rectangle and
            farther than its d can be hidden by that obstacle, and only those get a ray.

    Returns:
        (keep (n,) bool, uv (n, 2) [px], n_pixels (n,)) for the candidates.
    """
    n = len(P_cam)
    if n == 0:
        return np.zeros(0, dtype=bool), np.zeros((0, 2)), np.zeros(0)
    cam = camera
    fx, fy = cam.fx, cam.fy
    cx, cy = cam.cx + RENDER_OFFSET_PX[0], cam.cy + RENDER_OFFSET_PX[1]
    centre, area_n = ellipse_of_sphere(P_cam, radius)
    uv0 = np.column_stack((fx * centre[:, 0] + cx, fy * centre[:, 1] + cy))
    area_px = area_n * fx * fy
    samples = disc_samples(P_cam, radius)
    z = samples[:, :, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        su = fx * samples[:, :, 0] / z + cx
        sv = fy * samples[:, :, 1] / z + cy
    inside = (z > cam.near) & (su >= -0.5) & (su < cam.width - 0.5)
    inside &= (sv >= -0.5) & (sv < cam.height - 0.5)
    visible = inside & ~hidden_by_spheres(samples, P_cam, radius)
    dist = np.linalg.norm(samples, axis=2).ravel()
    near_obstacle = in_rects(np.column_stack((su.ravel(), sv.ravel())), dist, rects)
    rays = visible & near_obstacle.reshape(n, -1)
    if rays.any():
        visible[rays] &= ~blocked(samples[rays])
    frac = visible.astype(float) @ WEIGHTS  # visible share of the disc
    n_vis = visible.sum(axis=1)
    full = n_vis == N_SAMPLES
    uv = uv0.copy()
    part = (~full) & (n_vis > 0)
    if part.any():
        w = visible[part] * WEIGHTS[None, :]
        uv[part, 0] = (su[part] * w).sum(axis=1) / frac[part]
        uv[part, 1] = (sv[part] * w).sum(axis=1) / frac[part]
    n_pixels = area_px * frac
    keep = (n_vis > 0) & (n_pixels >= cam.min_pixels)
    return keep, uv, n_pixels
