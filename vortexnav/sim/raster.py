"""A renderer of the simulator's primitives in numpy: spheres and boxes, ray-cast per pixel.

The simulator's scenes are made of a flat ground (composited by the simulator), upright posters
(painted by :mod:`vortexnav.sim.posters`), spheres and boxes. This module draws the spheres and
the boxes of a frame into the buffers the tiny renderer would fill, in its conventions, so that
the posters and the ground are painted over it as over a tiny-renderer frame:

- **pixels**: pixel (u, v) shows the ray of the pinhole point (u - 1/2, v + 1/2) (``CameraSpec``'s
  cx = (W - 1) / 2, cy = (H - 1) / 2), as the tiny renderer samples it (module docstring of
  :mod:`vortexnav.sim.posters`);
- **buffers**: RGBA uint8 (H, W, 4) cleared to white, a segmentation mask (H, W) int32 of body
  ids cleared to -1, a depth buffer (H, W) float32 cleared to 1: d = F - G / z for a point at
  depth z along the optical axis, F = far / (far - near), G = far near / (far - near);
- **geometry**: a sphere is the true sphere (the tiny renderer draws an 80-triangle hull inside
  it), hit by the nearer root of the ray's quadratic; a box face is the rectangle it bounds,
  hit where the ray meets its plane inside it; a point nearer than the near plane is not drawn;
- **lighting**: the tiny renderer's intensity without its specular term (at most 0.05):
  ambient 0.6 plus diffuse 0.35 max(0, n . l), capped at 1, with the outward normal n and the
  normalised light direction l; the colour is the body's colour times 255 times the
  intensity, truncated.

Each frame's candidate pixels (the image box of every primitive in view, margins included)
are tested at once, and the nearest hit of each pixel wins. Pure numpy: no pybullet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vortexnav.sim.posters import AMBIENT, DIFFUSE, clip_near

_CORNERS = np.array([[a, b, d] for a in (-1, 1) for b in (-1, 1) for d in (-1, 1)], dtype=float)
"""(8, 3) the signs of a box's corners along its three axes."""


def _runs(first: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(N,) int64: run i's ``counts[i]`` consecutive integers from ``first[i]``, run after
    run (N = counts.sum())."""
    return np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts - first, counts)


def _box_rows(u0, u1, v0, v1) -> tuple[np.ndarray, np.ndarray]:
    """(box index (R,), row (R,)): every row of the pixel boxes (k,) (end excluded) that holds
    a pixel, box after box."""
    rows = np.maximum(v1 - v0, 0) * (u1 > u0)
    return np.repeat(np.arange(len(rows)), rows), _runs(v0, rows)


@dataclass(frozen=True)
class Boxes:
    """Boxes in the world frame: centres (n, 3) [m], half sizes (n, 3) [m], world-to-box
    rotations (n, 3, 3) (rows: the box's axes), colours (n, 3) in [0, 1] and body ids (n,)."""

    centres: np.ndarray
    half: np.ndarray
    world_to_box: np.ndarray
    colours: np.ndarray
    ids: np.ndarray


class Raster:
    """Draws spheres and boxes into the frames of one pinhole camera.

    Args:
        camera: the ``CameraSpec`` (width, height, fx, fy, cx, cy, near, far).
        light_direction: (3,) the light direction (world frame), as given to the tiny renderer.
    """

    def __init__(self, camera, light_direction) -> None:
        self._cam = camera
        w, h = camera.width, camera.height
        self._xr = (np.arange(w, dtype=np.float64) - camera.cx - 0.5) / camera.fx  # x/z per u
        self._yr = (np.arange(h, dtype=np.float64) - camera.cy + 0.5) / camera.fy  # y/z per v
        light = np.asarray(light_direction, dtype=np.float64)
        self._light = light / np.linalg.norm(light)
        near, far = camera.near, camera.far
        self._depth_f, self._depth_g = far / (far - near), far * near / (far - near)
        # scratch of every frame, kept (a fresh (H W,) array costs its page faults each time):
        # the nearest hit per pixel (inf between frames) and the hit that wrote each pixel
        self._nearest = np.full(w * h, np.inf)
        self._owner = np.zeros(w * h, dtype=np.int64)

    def frame(self, out=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cleared buffers: rgba (H, W, 4) uint8 white, seg (H, W) int32 -1, depth (H, W)
        float32 1. ``out``: an (rgba, depth) pair of such arrays to clear and return instead of
        new ones (a new one costs its page faults, about 0.1 ms each); the seg is always new."""
        h, w = self._cam.height, self._cam.width
        seg = np.full((h, w), -1, dtype=np.int32)
        if out is None:
            return np.full((h, w, 4), 255, dtype=np.uint8), seg, np.ones((h, w), dtype=np.float32)
        rgba, depth = out
        rgba.fill(255)
        depth.fill(1.0)
        return rgba, seg, depth

    def draw(self, pos, rot, centres, radius, colour, ids, boxes: Boxes | None = None, out=None):
        """A frame of the spheres of ``centres`` (k, 3) [m] (world frame), all of ``radius``
        [m] and ``colour`` (3,) in [0, 1], with body ids ``ids`` (k,), and of ``boxes``, seen
        from the optical centre ``pos`` (3,) [m] with the camera link's axes ``rot`` (3, 3)
        (columns: forward, left, up; world frame): rgba, seg, depth as :meth:`frame` (``out``:
        the rgba and depth buffers to draw into, see there)."""
        basis = rot[:, [1, 2, 0]] * np.array([-1.0, -1.0, 1.0])  # world -> optical columns
        light = self._light @ basis
        lit, pix, t, which = self._spheres(
            (np.asarray(centres, float) - pos) @ basis, radius, light
        )
        prim = np.asarray(ids, dtype=np.int32)[which]
        rgb = np.broadcast_to(np.asarray(colour, dtype=np.float64), (len(which), 3))
        if boxes is not None and len(boxes.ids):
            f_lit, f_pix, f_t, box = self._faces(pos, basis, boxes, light)
            lit, pix, t = (np.concatenate(pair) for pair in ((lit, f_lit), (pix, f_pix), (t, f_t)))
            prim = np.concatenate([prim, boxes.ids.astype(np.int32)[box]])
            rgb = np.concatenate([rgb, boxes.colours[box]])
        rgba, seg, depth = self.frame(out)
        if not len(pix):
            return rgba, seg, depth
        win, px = self._nearest_hits(pix, t)
        k = np.minimum(AMBIENT + np.minimum(DIFFUSE * np.maximum(lit[win], 0.0), 0.4), 1.0)
        shade = np.full((len(win), 4), 255, dtype=np.uint8)  # rgb truncated, alpha opaque
        shade[:, :3] = rgb[win] * 255.0 * k[:, None]
        rgba.reshape(-1, 4).view(np.uint32)[px, 0] = shade.view(np.uint32)[:, 0]  # a pixel a write
        seg.reshape(-1)[px] = prim[win]
        depth.reshape(-1)[px] = self._depth_f - self._depth_g / t[win]
        return rgba, seg, depth

    def _nearest_hits(self, pix: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The hit that each pixel shows among the hits at pixels ``pix`` (N,) and depths
        ``t`` (N,): (indices (n,) into the hits, their pixels (n,), each pixel once): the
        nearest; of equal depths the first listed."""
        nearest = self._nearest
        np.minimum.at(nearest, pix, t)
        win = np.flatnonzero(t == nearest[pix])
        nearest[pix] = np.inf  # cleared again for the next frame
        px = pix[win]
        order = np.arange(len(px))
        self._owner[px] = order  # a pixel listed twice keeps one of its writers only
        if (self._owner[px] != order).any():  # ties: the first hit listed
            win = win[np.unique(px, return_index=True)[1]]
            px = pix[win]
        return win, px

    def _boxes_px(self, u_lo, u_hi, v_lo, v_hi):
        """Pinhole extents (k,) -> pixel boxes (u0, u1, v0, v1) (k,) each, end excluded, clipped
        to the image: every pixel whose ray's pinhole point (u - 1/2 - cx, v + 1/2 - cy) lies
        in the extents, and one more on each side for the rounding of the extents."""
        cam = self._cam
        u0 = np.clip(np.floor(u_lo + cam.cx + 0.5), 0, cam.width).astype(np.int64)
        u1 = np.clip(np.ceil(u_hi + cam.cx + 0.5) + 1, 0, cam.width).astype(np.int64)
        v0 = np.clip(np.floor(v_lo + cam.cy - 0.5), 0, cam.height).astype(np.int64)
        v1 = np.clip(np.ceil(v_hi + cam.cy - 0.5) + 1, 0, cam.height).astype(np.int64)
        return u0, u1, v0, v1

    def _candidates(self, u0, u1, v0, v1):
        """Every pixel of the boxes (k,): (primitive index (N,), u (N,), v (N,)), by box, row
        and column."""
        k, v = _box_rows(u0, u1, v0, v1)
        w = np.maximum(u1 - u0, 0)[k]
        return np.repeat(k, w), _runs(u0[k], w), np.repeat(v, w)

    def _disc_candidates(self, c, r, u0, u1, v0, v1, ahead):
        """:meth:`_candidates` of the spheres' pixel boxes (k,) cut, row by row, to the columns
        whose rays can meet the sphere (centres ``c`` (k, 3), optical frame, radius ``r``),
        with a pixel to spare on each side: every pixel a ray of which meets the sphere, in
        the same order (by sphere, row, column), about half the box's pixels. A sphere not
        wholly beyond the near plane (not ``ahead``) keeps its whole box.

        A row's rays (X, Y, 1), Y fixed, meet the sphere where the quadratic in X
        (X x + Y y + z)^2 - (X^2 + Y^2 + 1)(|c|^2 - r^2) >= 0, i.e. between its roots."""
        cam = self._cam
        k, v = _box_rows(u0, u1, v0, v1)  # a sphere per row of its box
        x, y, z = c[k, 0], c[k, 1], c[k, 2]
        Y = self._yr[v]
        cc = x * x + y * y + z * z - r * r
        w = Y * y + z
        a2 = x * x - cc  # < 0 for a sphere ahead: the camera is outside it
        a1 = 2.0 * x * w
        a0 = w * w - (Y * Y + 1.0) * cc
        dq = a1 * a1 - 4.0 * a2 * a0
        # a row that grazes the sphere may round either way: kept (the columns of the tangent)
        meets = (dq >= -1e-9 * (a1 * a1 + np.abs(4.0 * a2 * a0))) & (a2 < 0)
        sq = np.sqrt(np.where(meets, np.maximum(dq, 0.0), 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            xa, xb = (-a1 + sq) / (2.0 * a2), (-a1 - sq) / (2.0 * a2)  # xa <= xb (a2 < 0)
        ua = np.floor(np.where(meets, xa, 0.0) * cam.fx + cam.cx + 0.5) - 1
        ub = np.ceil(np.where(meets, xb, 0.0) * cam.fx + cam.cx + 0.5) + 2  # end excluded
        first, end = u0[k], u1[k]
        lo = np.clip(ua, first, end).astype(np.int64)
        hi = np.clip(ub, first, end).astype(np.int64)
        whole = ~ahead[k]
        lo[whole], hi[whole] = first[whole], end[whole]
        hi[~meets & ~whole] = lo[~meets & ~whole]
        n = np.maximum(hi - lo, 0)
        return np.repeat(k, n), _runs(lo, n), np.repeat(v, n)

    def _spheres(self, c, radius, light):
        """Hits of the spheres of centres ``c`` (k, 3) (optical frame): (n . l (N,), pixel
        (N,), depth z (N,), sphere index (N,)) of the pixels they cover."""
        cam = self._cam
        r = float(radius)
        x, y, z = c[:, 0], c[:, 1], c[:, 2]
        ahead = z - r > cam.near
        zn = np.where(ahead, z - r, 1.0)
        zf = z + r
        us = [cam.fx * (x + s * r) / zz for s in (-1, 1) for zz in (zn, zf)]
        vs = [cam.fy * (y + s * r) / zz for s in (-1, 1) for zz in (zn, zf)]
        lo_u, hi_u = np.minimum.reduce(us), np.maximum.reduce(us)
        u0, u1, v0, v1 = self._boxes_px(lo_u, hi_u, np.minimum.reduce(vs), np.maximum.reduce(vs))
        full = ~ahead  # the camera within a radius of the near plane: every pixel a candidate
        u0[full], u1[full], v0[full], v1[full] = 0, cam.width, 0, cam.height
        prim, u, v = self._disc_candidates(c, r, u0, u1, v0, v1, ahead)
        xr, yr = self._xr[u], self._yr[v]  # the ray (xr, yr, 1) of each candidate pixel
        A = xr * xr + yr * yr + 1.0
        B = xr * x[prim] + yr * y[prim] + z[prim]
        disc = B * B - A * ((x * x + y * y + z * z - r * r)[prim])
        hit = disc >= 0
        root = np.sqrt(np.where(hit, disc, 0.0))
        t = (B - root) / A
        t = np.where(t < cam.near, (B + root) / A, t)  # inside the near plane: the far side
        hit &= t >= cam.near
        prim, t, xr, yr = prim[hit], t[hit], xr[hit], yr[hit]
        lx, ly, lz = (light / r).tolist()
        lit = (xr * t - x[prim]) * lx + (yr * t - y[prim]) * ly + (t - z[prim]) * lz
        return lit, v[hit] * cam.width + u[hit], t, prim

    def _faces(self, pos, basis, boxes: Boxes, light):
        """Hits of the boxes' faces that face the camera: as :meth:`_spheres`'s, the index that
        of the box."""
        axes = boxes.world_to_box @ basis  # (b, 3, 3) rows: each box's axes, optical frame
        c = (boxes.centres - pos) @ basis  # (b, 3)
        seen = self._boxes_in_view(c, axes, boxes.half)
        if not seen.all():  # the robot's own body, obstacles behind or beside the camera
            if not seen.any():
                none = np.zeros(0, dtype=np.int64)
                return np.zeros(0), none, np.zeros(0), none.copy()
            keep = np.flatnonzero(seen)
            lit, pix, t, box = self._faces_in_view(c[keep], axes[keep], boxes.half[keep], light)
            return lit, pix, t, keep[box]
        return self._faces_in_view(c, axes, boxes.half, light)

    def _boxes_in_view(self, c: np.ndarray, axes: np.ndarray, half: np.ndarray) -> np.ndarray:
        """(b,) bool: False for a box that no pixel's ray can meet beyond the near plane: its
        8 corners (centres ``c`` (b, 3), ``axes`` (b, 3, 3), ``half`` sizes (b, 3), optical
        frame) all on the outer side of one plane of the view frustum (the near plane, or a
        side through the outermost pixels' rays plus two pixels). A box is convex, so none of
        its points is then in the frustum, where every hit :meth:`_faces_in_view` can find
        lies."""
        cam = self._cam
        corners = c[:, None, :] + (_CORNERS[None] * half[:, None, :]) @ axes  # (b, 8, 3)
        x, y, z = corners[..., 0], corners[..., 1], corners[..., 2]
        th = (cam.width / 2 + 2) / cam.fx  # every pixel's ray has |x / z| < th
        tv = (cam.height / 2 + 2) / cam.fy
        out = (
            (z < cam.near).all(axis=1)
            | (x > th * z).all(axis=1)
            | (-x > th * z).all(axis=1)
            | (y > tv * z).all(axis=1)
            | (-y > tv * z).all(axis=1)
        )
        return ~out

    def _faces_in_view(self, c, axes, half, light):
        """:meth:`_faces` of boxes with centres ``c`` (b, 3), ``axes`` (b, 3, 3) (optical
        frame) and ``half`` sizes (b, 3) [m]; the index that into these."""
        cam = self._cam
        i = np.array([0, 0, 1, 1, 2, 2])  # the faces: +-axis i, spanned by axes j and k
        sign = np.array([-1.0, 1.0] * 3)
        j, k = (i + 1) % 3, (i + 2) % 3
        n = sign[None, :, None] * axes[:, i]  # (b, 6, 3) outward normals
        fc = c[:, None, :] + n * half[:, i][..., None]  # (b, 6, 3) face centres
        e1, e2 = axes[:, j], axes[:, k]  # (b, 6, 3)
        h1, h2 = half[:, j], half[:, k]  # (b, 6)
        front = np.einsum("bfi,bfi->bf", n, fc) < 0  # the camera on the outer side
        box = np.broadcast_to(np.arange(len(c))[:, None], front.shape)[front]
        fc, n, e1, e2, h1, h2 = fc[front], n[front], e1[front], e2[front], h1[front], h2[front]
        signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # around it
        half_axes = np.stack([e1 * h1[:, None], e2 * h2[:, None]], axis=1)  # (f, 2, 3)
        corners = fc[:, None, :] + signs @ half_axes  # (f, 4, 3)
        zc = corners[..., 2]
        ahead = (zc >= cam.near).all(axis=1)
        lo_u, hi_u, lo_v, hi_v = (np.zeros(len(fc)) for _ in range(4))
        with np.errstate(divide="ignore", invalid="ignore"):
            u = cam.fx * corners[..., 0] / zc
            v = cam.fy * corners[..., 1] / zc
        lo_u[ahead], hi_u[ahead] = u[ahead].min(1), u[ahead].max(1)
        lo_v[ahead], hi_v[ahead] = v[ahead].min(1), v[ahead].max(1)
        keep = ahead.copy()
        for f in np.flatnonzero(~ahead & (zc >= cam.near).any(axis=1)):  # cut by the near plane
            poly = clip_near(corners[f], cam.near)
            pu, pv = cam.fx * poly[:, 0] / poly[:, 2], cam.fy * poly[:, 1] / poly[:, 2]
            lo_u[f], hi_u[f], lo_v[f], hi_v[f] = pu.min(), pu.max(), pv.min(), pv.max()
            keep[f] = True
        u0, u1, v0, v1 = self._boxes_px(lo_u, hi_u, lo_v, hi_v)
        u1[~keep] = u0[~keep]  # wholly behind the near plane
        prim, u, v = self._candidates(u0, u1, v0, v1)
        xr, yr = self._xr[u], self._yr[v]

        def along(vec):  # (N,): the ray (xr, yr, 1) dotted with each candidate's face vector
            return xr * vec[prim, 0] + yr * vec[prim, 1] + vec[prim, 2]

        den = along(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.einsum("ij,ij->i", fc, n)[prim] / den
            d1 = t * along(e1) - np.einsum("ij,ij->i", fc, e1)[prim]
            d2 = t * along(e2) - np.einsum("ij,ij->i", fc, e2)[prim]
            hit = (den < 0) & (t >= cam.near) & (np.abs(d1) <= h1[prim]) & (np.abs(d2) <= h2[prim])
        prim = prim[hit]
        return (n @ light)[prim], v[hit] * cam.width + u[hit], t[hit], box[prim]
