"""Analytic ideal features (the ``analytic`` vision mode): no rendering.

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
   share of the disc's area it stands for (``WEIGHTS``). Only the spheres *at risk* are
   sampled (:func:`at_risk`: the image's bounding box leaves the image or meets an obstacle's
   rectangle, or the angular disc overlaps a nearer sphere's); every sample lies inside the
   tangent cone, so the others are wholly visible and need none.
4. **Occlusion**: a sample is hidden when it projects outside the image, when its direction
   lies in the tangent cone of a nearer sphere whose disc overlaps (numpy, one pair test per
   frame), or when an obstacle is on its line of sight (one test per frame over the samples
   inside an obstacle's image rectangle and beyond its distance: the slab test against the
   drawn boxes, or one pybullet ``rayTestBatch``; see ``Simulator.analytic_features``).
5. **Observation**: with every sample visible, the image point is the ellipse's centre and the
   pixel count its area; with some hidden, the mean of the visible samples' image points and
   the area times the visible fraction. A sphere is observed when that count is
   >= ``camera.min_pixels`` (as in rendered mode) and at least one sample is visible.

Cost: about 100 numpy operations per frame whatever the number of spheres; no
Python loop over spheres, samples or obstacles.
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


def _cone(P_cam: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(c (n, 3), k (n,)): the unit vector to each sphere's centre and cos^2 of its angular
    radius, k = 1 - (r / |P|)^2 (shared by :func:`ellipse_of_sphere` and
    :func:`ellipse_half_extents`)."""
    d = np.sqrt(np.add.reduce(P_cam * P_cam, axis=1))  # np.linalg.norm's own arithmetic
    return P_cam / d[:, None], 1.0 - (radius / d) ** 2


def _conic(cone: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, ...]:
    """The conic q^T M q = 0 of the tangent cone, M = c c^T - k I (``cone`` = (c, k) of
    :func:`_cone`): (a11, a22, a12, a13, a23, a33, detA, cx2, cy2) with A the top-left 2x2
    block, detA its determinant and cx2, cy2 = c_x^2, c_y^2 (shared by
    :func:`ellipse_of_sphere` and :func:`ellipse_half_extents`)."""
    c, k = cone
    cx, cy, cz = c[:, 0], c[:, 1], c[:, 2]
    cx2, cy2 = cx * cx, cy * cy
    a11, a22, a12 = cx2 - k, cy2 - k, cx * cy
    detA = a11 * a22 - a12 * a12
    return a11, a22, a12, cx * cz, cy * cz, cz * cz - k, detA, cx2, cy2


def _ellipse(
    k: np.ndarray, conic: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X0 (n,), Y0 (n,), area (n,)) of :func:`ellipse_of_sphere` from its :func:`_conic`."""
    a11, a22, a12, a13, a23, a33, detA, cx2, cy2 = conic
    den = k - cx2 - cy2
    X0 = a13 / den  # c_x c_z / (k - c_x^2 - c_y^2)
    Y0 = a23 / den
    detM = (
        a11 * (a22 * a33 - a23 * a23)
        - a12 * (a12 * a33 - a23 * a13)
        + a13 * (a12 * a23 - a22 * a13)
    )
    area = math.pi * (detM / detA) / np.sqrt(detA)  # A is negative definite here
    return X0, Y0, area


def ellipse_of_sphere(
    P_cam: np.ndarray, radius: float, cone: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Centre (n, 2) and area (n,) of the image of each sphere in NORMALIZED coordinates.

    The tangent cone (q . c)^2 = k |q|^2, q = (X, Y, 1), is the conic
    q^T (c c^T - k I) q = 0; its centre solves the 2x2 linear part, its area is
    pi / sqrt(det A) * (-det M / det A) with A the 2x2 block and M the 3x3 matrix.
    Requires |P| > radius and the sphere in front of the camera (the conic an ellipse).
    ``cone``: :func:`_cone` of the same arguments, when already computed.
    """
    cone = _cone(P_cam, radius) if cone is None else cone
    X0, Y0, area = _ellipse(cone[1], _conic(cone))
    centre = np.empty((len(X0), 2))
    centre[:, 0], centre[:, 1] = X0, Y0
    return centre, area


def _half_extents(conic: tuple[np.ndarray, ...]) -> np.ndarray:
    """(n, 2) :func:`ellipse_half_extents` from the :func:`_conic`."""
    a11, a22, a12, b1, b2, a33, detA = conic[:7]
    x0 = -(a22 * b1 - a12 * b2) / detA  # q0 = -A^-1 b
    y0 = -(a11 * b2 - a12 * b1) / detA
    f = a33 + b1 * x0 + b2 * y0  # F': the conic's value at its centre (> 0)
    out = np.empty((len(f), 2))
    out[:, 0], out[:, 1] = -f * a22 / detA, -f * a11 / detA
    return np.sqrt(out, out=out)


def ellipse_half_extents(
    P_cam: np.ndarray, radius: float, cone: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """(n, 2) half width and half height of the image of each sphere, NORMALIZED coordinates:
    with the conic of :func:`ellipse_of_sphere` written (q - q0)^T A (q - q0) = -F', the half
    extents are sqrt(-F' (A^-1)_11) and sqrt(-F' (A^-1)_22)."""
    return _half_extents(_conic(_cone(P_cam, radius) if cone is None else cone))


_RING_COS = np.concatenate(
    [[0.0]]
    + [
        rad * np.cos(2 * math.pi * (np.arange(n) + 0.5 * (k > 0)) / n)
        for k, (n, rad) in enumerate(RINGS)
    ]
)
_RING_SIN = np.concatenate(
    [[0.0]]
    + [
        rad * np.sin(2 * math.pi * (np.arange(n) + 0.5 * (k > 0)) / n)
        for k, (n, rad) in enumerate(RINGS)
    ]
)
"""(N_SAMPLES,) sample offsets on the disc in units of r along its horizontal (e1) and vertical
(e2) axes: the centre, then each ring (the second ring turned by half a step)."""


def _norms(P: np.ndarray) -> np.ndarray:
    """(n,) |P| of each row, as every function of this module computes it (einsum, sqrt)."""
    return np.sqrt(np.einsum("ij,ij->i", P, P))


def _disc_xyz(P_t: np.ndarray, radius: float, view_t: np.ndarray) -> np.ndarray:
    """(3, N_SAMPLES, n) the points of :func:`disc_samples` of the centres P_t (3, n) (view_t
    (3, n) their unit vectors), coordinate and sample first: x, y, z each (N_SAMPLES, n) and
    contiguous (the same arithmetic, element by element; the long axis innermost, the cheap
    one for numpy's loops: every operand here is contiguous along it)."""
    vx, vy, vz = view_t
    h = np.sqrt(vx * vx + vz * vz)
    e = np.empty((2, 3, len(vx)))  # e1 = (0, 1, 0) x view (unit), e2 = view x e1
    e1x, e1z = np.divide(vz, h, out=e[0, 0]), np.divide(-vx, h, out=e[0, 2])
    e[0, 1] = 0.0
    e[1, 0], e[1, 1], e[1, 2] = vy * e1z, vz * e1x - vx * e1z, -vy * e1x
    # P + r (cos e1 + sin e2), evaluated in place in that order
    out = e[0, :, None, :] * _RING_COS[:, None]
    out += e[1, :, None, :] * _RING_SIN[:, None]
    out *= radius
    out += P_t[:, None, :]
    return out


def disc_samples(P_cam: np.ndarray, radius: float, view: np.ndarray | None = None) -> np.ndarray:
    """(n, N_SAMPLES, 3) points of each sphere's visible disc: the centre and the ``RINGS``,
    in the plane through the centre perpendicular to the line of sight (e1 horizontal in the
    image, e2 = view x e1). ``view``: the unit vectors P_cam / |P_cam|, when already computed."""
    if view is None:
        view = P_cam / _norms(P_cam)[:, None]
    xyz = _disc_xyz(np.ascontiguousarray(P_cam.T), radius, np.ascontiguousarray(view.T))
    return np.ascontiguousarray(xyz.transpose(2, 1, 0))


def _sum3(prod: np.ndarray) -> np.ndarray:
    """prod[0] + prod[1] + prod[2] in the order numpy's ``einsum`` adds three terms on this
    build ((p0 + p2) + p1: its two-lane loop): the bits of the einsum it replaces."""
    out = prod[0] + prod[2]
    out += prod[1]
    return out


def overlap_pairs(
    P_cam: np.ndarray,
    radius: float,
    occluders: np.ndarray | None = None,
    d: np.ndarray | None = None,
):
    """(i, j) index arrays: occluder j (of ``occluders`` (m, 3), default P_cam) is nearer than
    sphere i (of P_cam (n, 3)) and their angular discs overlap: cos(angle) > cos(a_i + a_j),
    a = asin(r / d) the angular radius. Sorted by i. ``d``: :func:`_norms` of P_cam, when
    already computed (only without ``occluders``).

    The exact test runs only on the pairs that pass a conservative one, cos(angle) >
    cos(a_i + a_max) (a_max the largest occluder's angular radius, less a 1e-9 margin far above
    the rounding): the same pairs as testing all of them, at a fraction of the cost."""
    if occluders is None:
        d = _norms(P_cam) if d is None else d
        return _overlap_pairs(P_cam / d[:, None], d, radius)
    d, d_o = _norms(P_cam), _norms(occluders)
    return _overlap_pairs(P_cam / d[:, None], d, radius, occluders / d_o[:, None], d_o)


def _overlap_pairs(
    unit: np.ndarray,
    d: np.ndarray,
    radius: float,
    unit_o: np.ndarray | None = None,
    d_o: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`overlap_pairs` from the spheres' unit vectors (n, 3) and distances d (n,) (and
    the occluders' ``unit_o``, ``d_o``; default the spheres themselves)."""
    csd = _angular_radii(d, radius)
    if unit_o is None:  # a copy: A @ A.T would be BLAS's syrk, not the gemm of two arrays
        unit_o, csd_o = unit.copy(), csd
    else:
        csd_o = _angular_radii(d_o, radius)
    cos_ang = unit @ unit_o.T
    if not cos_ang.size:
        return np.nonzero(np.zeros(cos_ang.shape, dtype=bool))
    m = int(csd_o[1].argmax())
    cc_ss = csd[:2] * csd_o[:2, m : m + 1]
    bound = cc_ss[0] - cc_ss[1] - 1e-9  # <= cos(a_i + a_j) for every j
    flat = (cos_ang > bound[:, None]).ravel().nonzero()[0]
    i = flat // cos_ang.shape[1]
    j = flat - i * cos_ang.shape[1]
    g, g_o = csd.take(i, axis=1), csd_o.take(j, axis=1)
    cc_ss = g[:2] * g_o[:2]
    pair = cos_ang.take(flat) > cc_ss[0] - cc_ss[1]  # cos(angle) > cos(a_i + a_j)
    pair &= g_o[2] < g[2]  # the occluder nearer
    return i[pair], j[pair]


def _angular_radii(d: np.ndarray, radius: float) -> np.ndarray:
    """(3, n) rows cos a, sin a and d of the spheres at distances d (n,): a = asin(r / d) their
    angular radius (sin a clipped to 1)."""
    csd = np.empty((3, len(d)))
    s = np.minimum(1.0, radius / d, out=csd[1])
    np.sqrt(1.0 - s * s, out=csd[0])
    csd[2] = d
    return csd


def overlapped_by_nearer(P_cam: np.ndarray, radius: float) -> np.ndarray:
    """(n,) bool: the angular disc of sphere i overlaps that of a nearer sphere (the only
    spheres another one can hide, as in :func:`hidden_by_spheres`)."""
    i, _ = overlap_pairs(P_cam, radius)
    return np.bincount(i, minlength=len(P_cam)) > 0


def hidden_by_spheres(
    samples: np.ndarray, P_cam: np.ndarray, radius: float, occluders: np.ndarray | None = None
) -> np.ndarray:
    """(n, S) bool: the line of sight to sample s of sphere i (centres P_cam (n, 3), samples
    (n, S, 3)) passes through a sphere j of ``occluders`` (default P_cam) nearer than sphere i
    (common radius r) before reaching the sample. Only the pairs of :func:`overlap_pairs` are
    tested (see :func:`_hidden_by_pairs`)."""
    occ = P_cam if occluders is None else occluders
    if len(samples) == 0 or len(occ) == 0:
        return np.zeros(samples.shape[:2], dtype=bool)
    i, j = overlap_pairs(P_cam, radius, occ)
    d = _norms(occ[j])
    q2 = np.einsum("nsk,nsk->ns", samples, samples)
    xyz = np.ascontiguousarray(samples.transpose(2, 1, 0))
    unit_t = np.ascontiguousarray((occ[j] / d[:, None]).T)
    out = np.zeros(xyz.shape[1:], dtype=bool)
    out.ravel()[_hidden_by_pairs(xyz, i, radius, np.ascontiguousarray(q2.T), d, unit_t)] = True
    return out.T


def _hidden_by_pairs(
    xyz: np.ndarray, i: np.ndarray, radius: float, q2: np.ndarray, d: np.ndarray, unit_t: np.ndarray
) -> np.ndarray:
    """Flat indices into (S, n) (each at least once) of the hidden samples: sample s of
    sphere i[p] (``xyz`` (3, S, n) the samples, coordinate and
    sample first, and ``q2`` (S, n) their |q|^2) is hidden by occluder p (p pairs, in any
    order; ``d`` (p,) and ``unit_t`` (3, p) its distance, :func:`_norms`, and unit vector c,
    each array contiguous): its direction q lies in that sphere's tangent cone,
    (q . c)^2 > (1 - r^2 / d^2) |q|^2 with q . c > 0, and the occluder's centre projects on
    the ray nearer than the sample, (q . c) d < |q|^2."""
    s, n = q2.shape
    if not len(i):
        return np.zeros(0, dtype=np.intp)
    t = _sum3(xyz.take(i, axis=2) * unit_t[:, None, :])  # (S, p) q . c
    q2 = q2.take(i, axis=1)
    hit = t > 0
    hit &= t * t > (1.0 - (radius / d) ** 2) * q2
    hit &= t * d < q2
    flat = np.arange(0, s * n, n)[:, None] + i  # (S, p) the flat index of (s, i[p])
    return flat.ravel().compress(hit.ravel())


def in_rects(uv: np.ndarray, depth: np.ndarray, rects) -> np.ndarray:
    """(b, m) bool: points uv (m, 2) [px] at distance depth (m,) [m] inside rectangle k of
    ``rects`` (b rows (u0, u1, v0, v1, d): its image bounds and d its distance from the optical
    centre) and farther than its d: the points obstacle k may hide."""
    return _in_rects(uv[:, 0], uv[:, 1], depth, rects)


def _in_rects(u: np.ndarray, v: np.ndarray, depth: np.ndarray, rects) -> np.ndarray:
    """:func:`in_rects` of the points (u, v) (m,) each."""
    r = np.asarray(rects, dtype=float).reshape(-1, 5)
    u, v = u[None, :], v[None, :]
    return (
        (u >= r[:, 0:1]) & (u <= r[:, 1:2]) & (v >= r[:, 2:3]) & (v <= r[:, 3:4])
        & (depth[None, :] > r[:, 4:5])
    )  # fmt: skip


def hidden_by_boxes(
    origin: np.ndarray,
    points: np.ndarray,
    centres: np.ndarray,
    to_box: np.ndarray,
    half: np.ndarray,
    which: np.ndarray | None = None,
) -> np.ndarray:
    """(m,) bool: the segment from ``origin`` (3,) to each of ``points`` (m, 3) crosses one of
    the boxes (centres (b, 3), rotations frame -> box (b, 3, 3), half extents (b, 3), all in
    the points' frame): the slab test, exact for the boxes the renderer draws, vectorised over
    the (box, point) pairs (every pair, then kept where ``which`` (b, m) bool is set: test
    point i against box k only there; default all)."""
    o = np.einsum("bij,bj->bi", to_box, origin - centres)[:, :, None]  # origin, box frames
    # (b, 3, m) the segment directions in each box's frame (the rotation's rows . (p - o));
    # every operand contiguous along m, the inner loop
    seg = (points - origin).T.copy()
    d = _sum3(to_box.transpose(2, 0, 1)[:, :, :, None] * seg[:, None, None, :])
    h = half[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-h - o) / d
        t2 = (h - o) / d
    zero = d == 0
    # parallel to a slab: inside it throughout (-inf, inf), or never (inf, inf)
    if np.count_nonzero(zero):
        t1 = np.where(zero, np.where(np.abs(o) <= h, -np.inf, np.inf), t1)
        t2 = np.where(zero, np.inf, t2)
    lo = np.maximum.reduce(np.minimum(t1, t2), axis=1)
    hi = np.minimum.reduce(np.maximum(t1, t2), axis=1)
    hit = (lo <= np.minimum(hi, 1.0)) & (hi >= 0.0)  # lo <= hi, lo <= 1, hi >= 0
    if which is not None:
        hit &= which
    return np.logical_or.reduce(hit, axis=0)


def at_risk(
    P_cam: np.ndarray,
    radius: float,
    camera,
    uv0: np.ndarray,
    rects: Sequence[tuple[float, float, float, float, float]] = (),
    overlapped: np.ndarray | None = None,
    cone: tuple[np.ndarray, np.ndarray] | None = None,
    d: np.ndarray | None = None,
) -> np.ndarray:
    """(n,) bool: the spheres (centres P_cam (n, 3), image centres uv0 (n, 2) [px]) of which a
    sample may be hidden: the image's bounding box (one pixel of margin) leaves the image or
    meets an obstacle's rectangle nearer than the sphere's far side, its disc overlaps a nearer
    sphere's (``overlapped``, default :func:`overlapped_by_nearer`), or it reaches the near
    plane. Every sample lies inside the tangent cone (its angular offset atan(0.85 r / d) <
    asin(r / d)), hence inside the image's bounding box: the others are wholly visible.
    ``cone`` (:func:`_cone`) and ``d`` (:func:`_norms`): precomputed, when at hand."""
    if overlapped is None:
        overlapped = overlapped_by_nearer(P_cam, radius)
    half = ellipse_half_extents(P_cam, radius, cone)
    d = _norms(P_cam) if d is None and len(rects) else d
    return _at_risk(P_cam, radius, camera, uv0, half, rects, overlapped, d)


def _at_risk(
    P_cam: np.ndarray,
    radius: float,
    cam,
    uv0: np.ndarray,
    half_n: np.ndarray,
    rects: Sequence[tuple[float, float, float, float, float]],
    overlapped: np.ndarray,
    d: np.ndarray | None,
) -> np.ndarray:
    """:func:`at_risk` from the images' half extents ``half_n`` (n, 2) (NORMALIZED,
    :func:`ellipse_half_extents`) and the spheres' distances ``d`` (n,) (needed with rects)."""
    half = half_n * np.array([cam.fx, cam.fy]) + 1.0
    lo, hi = uv0 - half, uv0 + half
    out = (lo < -0.5) | (hi >= np.array([cam.width - 0.5, cam.height - 0.5]))  # (n, 2)
    risk = out[:, 0] | out[:, 1]
    risk |= P_cam[:, 2] - radius <= cam.near
    if len(rects):
        r = np.asarray(rects, dtype=float).T[:, :, None]  # (5, b, 1)
        meets = (hi[:, 0] >= r[0]) & (lo[:, 0] <= r[1])  # (b, n)
        meets &= (hi[:, 1] >= r[2]) & (lo[:, 1] <= r[3])
        meets &= d + radius > r[4]  # nearer than the sphere's far side
        risk |= np.logical_or.reduce(meets, axis=0)
    risk |= overlapped
    return risk


_WHOLE = float(np.ones(N_SAMPLES) @ WEIGHTS)
"""The visible share of a disc with every sample visible (the sum of ``WEIGHTS``)."""


def _visible_samples(
    P_t: np.ndarray,
    radius: float,
    camera,
    principal: tuple[float, float],
    idx: np.ndarray,
    d: np.ndarray,
    unit_t: np.ndarray,
    pairs: tuple[np.ndarray, np.ndarray],
    blocked: Callable[[np.ndarray], np.ndarray],
    rects: Sequence[tuple[float, float, float, float, float]],
) -> tuple[np.ndarray, np.ndarray]:
    """The disc samples of the spheres ``idx`` (k,) among P_t (3, n) and which of them are
    visible: inside the image and in front of the near plane, hidden by no nearer sphere of the
    ``pairs`` (:func:`overlap_pairs`, every i among idx) and by no obstacle (``blocked``, only
    for the samples in one of the ``rects``; :func:`analytic_features`). ``principal``: (cx, cy)
    [px] with the renderer's offset, ``d`` (n,) and ``unit_t`` (3, n): the centres' distances
    [m] (:func:`_norms`) and unit vectors (P_t and unit_t contiguous, coordinate first).

    Returns:
        (visible (N_SAMPLES, k) bool, suv (2, N_SAMPLES, k)) the samples' visibility and
        pixel coordinates (u, v) [px], sample first (see :func:`_disc_xyz`).
    """
    cam = camera
    cx, cy = principal
    pi, pj = pairs
    xyz = _disc_xyz(P_t.take(idx, axis=1), radius, unit_t.take(idx, axis=1))  # (3, S, k)
    z = xyz[2]
    q2 = _sum3(xyz * xyz)  # |q|^2
    with np.errstate(divide="ignore", invalid="ignore"):  # fx x / z + cx, fy y / z + cy
        suv = xyz[:2] * np.array([[[cam.fx]], [[cam.fy]]]) / z + np.array([[[cx]], [[cy]]])
    inside = (suv >= -0.5) & (suv < np.array([[[cam.width - 0.5]], [[cam.height - 0.5]]]))
    visible = (z > cam.near) & inside[0] & inside[1]
    if len(pi):
        local = np.empty(len(d), dtype=np.intp)
        local[idx] = np.arange(len(idx))
        hidden = _hidden_by_pairs(xyz, local[pi], radius, q2, d[pj], unit_t.take(pj, axis=1))
        visible.ravel()[hidden] = False
    if len(rects):
        which = _in_rects(suv[0].ravel(), suv[1].ravel(), np.sqrt(q2).ravel(), rects)
        rays = (visible.ravel() & np.logical_or.reduce(which, axis=0)).nonzero()[0]
        if len(rays):  # the visible samples in a rectangle: (m, 3) points, (b, m) which
            hit = blocked(xyz.reshape(3, -1).take(rays, axis=1).T, which.take(rays, axis=1))
            visible.ravel()[rays.compress(hit)] = False
    return visible, suv


def analytic_features(
    P_cam: np.ndarray,
    radius: float,
    camera,
    blocked: Callable[[np.ndarray], np.ndarray],
    rects: Sequence[tuple[float, float, float, float, float]] = (),
    *,
    prune: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observed spheres among candidates P_cam (n, 3) (optical frame, in front).

    Args:
        blocked: maps sample points (m, 3) in the optical frame and (b, m) bool "obstacle k
            may hide point i" (:func:`in_rects`) to (m,) bool "an obstacle is on the line of
            sight from the optical centre"; called once per frame at most.
        rects: (u0, u1, v0, v1, d) per obstacle: image rectangle [px] bounding its image and
            its distance d [m] from the optical centre. Only the samples inside a rectangle and
            farther than its d can be hidden by that obstacle, and only those are tested.
        prune: sample only the spheres :func:`at_risk` (the others are wholly visible: the
            same result, tests/test_analytic.py); False samples every sphere.

    Returns:
        (keep (n,) bool, uv (n, 2) [px], n_pixels (n,)) for the candidates.

    Each per-sphere quantity (distance, unit vector, cone, conic) is computed once per frame
    and shared by the steps below, with the same operations as each step alone (bit-identical
    results, ``tests/test_analytic_digest.py``).
    """
    n = len(P_cam)
    if n == 0:
        return np.zeros(0, dtype=bool), np.zeros((0, 2)), np.zeros(0)
    cam = camera
    fx, fy = cam.fx, cam.fy
    cx, cy = cam.cx + RENDER_OFFSET_PX[0], cam.cy + RENDER_OFFSET_PX[1]
    cone = _cone(P_cam, radius)
    conic = _conic(cone)
    uv = np.empty((n, 2))
    uv[:, 0], uv[:, 1], area_n = _ellipse(cone[1], conic)
    uv *= (fx, fy)  # fx X0 + cx, fy Y0 + cy
    uv += (cx, cy)
    frac = np.empty(n)  # visible share of each disc
    frac.fill(_WHOLE)
    n_vis = np.empty(n, dtype=np.intp)
    n_vis.fill(N_SAMPLES)
    d = _norms(P_cam)
    unit = P_cam / d[:, None]
    pi, pj = _overlap_pairs(unit, d, radius)  # one pair test for the whole frame
    if prune:
        overlapped = np.zeros(n, dtype=bool)
        overlapped[pi] = True
        risk = _at_risk(P_cam, radius, cam, uv, _half_extents(conic), rects, overlapped, d)
        idx = risk.nonzero()[0]
    else:
        idx = np.arange(n)
    if len(idx):
        visible, suv = _visible_samples(
            P_cam.T.copy(), radius, cam, (cx, cy), idx, d, unit.T.copy(), (pi, pj), blocked, rects
        )
        nv = np.add.reduce(visible, axis=0)  # visible samples per sphere
        visible = np.ascontiguousarray(visible.T)  # (k, N_SAMPLES): the sums' own layout
        f = visible.astype(float) @ WEIGHTS
        part = (nv < N_SAMPLES) & (nv > 0)
        if np.count_nonzero(part):  # weighted mean of the visible samples' (u, v)
            w = visible[part] * WEIGHTS[None, :]
            suv = np.ascontiguousarray(suv[:, :, part].transpose(0, 2, 1))  # (2, parts, S)
            uv[idx[part]] = (np.add.reduce(suv * w, axis=2) / f[part]).T
        frac[idx] = f
        n_vis[idx] = nv
    n_pixels = area_n * fx * fy * frac
    keep = (n_vis > 0) & (n_pixels >= cam.min_pixels)
    return keep, uv, n_pixels
