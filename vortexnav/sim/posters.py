"""Textured posters painted in numpy and OpenCV after the render (the fast render path).

A poster is a planar rectangle with a known pose, so its image is its texture warped by a
homography, and its inverse depth is affine in the pixel coordinates. :class:`PosterPainter`
paints every poster in view over a frame the tiny renderer drew without them:

- **culling**: a poster whose four corners lie all behind the near plane, or all outside one
  side of the view frustum (two pixels of margin), is skipped; the others are clipped at the
  near plane (Sutherland-Hodgman, one plane) and only their bounding box in the image is warped;
- **sampling** as the renderer samples: the renderer draws pixel (u, v) from the point that the
  pinhole model (``CameraSpec``'s cx = (W - 1) / 2, cy = (H - 1) / 2) puts at (u - 1/2,
  v + 1/2), and reads the texel of that point without interpolation (nearest, texture rows
  from the bottom up); ``cv2.warpPerspective`` with ``INTER_NEAREST`` does the same;
- **lighting** as the renderer lights: the tiny renderer's intensity is ambient 0.6 + diffuse
  0.35 max(0, n . l) + specular 0.05 (r_z)^k (capped at 1), l the normalised light direction;
  an upright poster's reflected light points down (r_z < 0), so its specular term is 0 and each
  side of a poster is one constant factor. The quad mesh's normals are those of the other side
  (measured: the side that faces the camera is lit with the normal pointing away from it), so
  the face seen from the side s is lit with -s n. The colour is the texel times the factor,
  truncated to an integer (the renderer's colour arithmetic), so both textures of a poster are
  precomputed;
- **occlusion**: a poster pixel is painted where the poster is nearer than the depth buffer
  (pybullet's, 0 at the near plane .. 1 at the far plane, whose value is affine in the inverse
  depth), and the buffer is updated, so posters occlude each other and are occluded by every
  body the renderer drew; points nearer than the near plane are not drawn (the renderer clips
  its triangles there).

Pure numpy and OpenCV (no pybullet): the simulator hides the poster bodies from the renderer
and calls :meth:`PosterPainter.paint`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

AMBIENT = 0.6
DIFFUSE = 0.35
"""The tiny renderer's ambient and diffuse coefficients (pybullet's defaults)."""
_CULL_MARGIN_PX = 2.0
COVER_MARGIN_M = 0.05
"""How much nearer than a sphere a poster must be to hide it from the renderer [m]."""


def side_intensity(normal: np.ndarray, light_direction: Sequence[float]) -> np.ndarray:
    """The renderer's intensity of the two sides of an upright plane of unit ``normal`` (3,):
    (2,) float32, [seen from the side the normal points to, seen from the other side]."""
    light = np.asarray(light_direction, dtype=np.float64)
    light = (light / np.linalg.norm(light)).astype(np.float32)
    n = np.asarray(normal, dtype=np.float32)
    out = []
    for lit_normal in (-n, n):  # the side seen from +n is lit with -n (module docstring)
        diffuse = max(np.float32(0.0), np.float32(lit_normal @ light))
        out.append(np.float32(AMBIENT) + np.float32(min(np.float32(DIFFUSE) * diffuse, 0.4)))
    return np.array(out, dtype=np.float32)


class PosterPainter:
    """Paints upright rectangular posters into frames of one pinhole camera.

    Args:
        centers: (P, 3) poster centres [m] in the world frame.
        yaws: (P,) direction of each poster's normal about world z [rad].
        sizes: (P, 2) width and height [m].
        textures: P (N, N, 3) uint8 RGB textures (square, as ``poster_texture`` draws them).
        body_ids: (P,) the ids the segmentation mask gives each poster's pixels.
        camera: the ``CameraSpec`` (width, height, fx, fy, cx, cy, near, far).
        light_direction: (3,) the renderer's light direction (world frame).
    """

    def __init__(self, centers, yaws, sizes, textures, body_ids, camera, light_direction):
        self._c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
        yaws = np.asarray(yaws, dtype=np.float64)
        cs, sn = np.cos(yaws), np.sin(yaws)
        zero = np.zeros_like(yaws)
        self._n = np.column_stack([cs, sn, zero])  # normal (local x)
        self._e_y = np.column_stack([-sn, cs, zero])  # local y (texture u runs along -y)
        self._size = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
        self._ids = [int(b) for b in body_ids]
        hw, hh = self._size[:, 0] / 2, self._size[:, 1] / 2
        up = np.array([0.0, 0.0, 1.0])
        self._corners = np.stack(
            [self._c + sy * hw[:, None] * self._e_y + sz * hh[:, None] * up
             for sy, sz in ((1, -1), (-1, -1), (-1, 1), (1, 1))],
            axis=1,
        )  # (P, 4, 3), in order around the rectangle  # fmt: skip
        self._lit = []  # per poster: (front, back) RGBA uint8 textures, lit
        for tex, n in zip(textures, self._n, strict=True):
            rgb = np.asarray(tex, dtype=np.uint8)
            pair = []
            for k in side_intensity(n, light_direction):
                rgba = np.full((*rgb.shape[:2], 4), 255, dtype=np.uint8)
                rgba[..., :3] = (rgb.astype(np.float32) * k).astype(np.uint8)
                pair.append(rgba)
            self._lit.append(tuple(pair))
        self._cam = camera
        self._last_view: tuple | None = None  # (pos, rot bytes), what _view gave
        w, h = camera.width, camera.height
        self._tan_h = (w / 2 + _CULL_MARGIN_PX) / camera.fx
        self._tan_v = (h / 2 + _CULL_MARGIN_PX) / camera.fy
        # pixel (u, v) -> the ray (x/z, y/z, 1) the renderer samples (module docstring)
        self._k_inv = np.array(
            [
                [1 / camera.fx, 0.0, -(camera.cx + 0.5) / camera.fx],
                [0.0, 1 / camera.fy, -(camera.cy - 0.5) / camera.fy],
                [0.0, 0.0, 1.0],
            ]
        )
        self._xs = np.arange(w, dtype=np.float64)
        self._ys = np.arange(h, dtype=np.float64)
        near, far = camera.near, camera.far
        # depth buffer value d = F - G / z (the inverse of depth_image's conversion)
        self._depth_f, self._depth_g = far / (far - near), far * near / (far - near)

    def __len__(self) -> int:
        return len(self._ids)

    def in_view(self, pc: np.ndarray) -> np.ndarray:
        """Indices of the posters not culled, from their corners ``pc`` (P, 4, 3) in the
        optical frame (x right, y down, z forward)."""
        x, y, z = pc[..., 0], pc[..., 1], pc[..., 2]
        th, tv = self._tan_h, self._tan_v
        out = (
            (z < self._cam.near).all(axis=1)
            | (x > th * z).all(axis=1)
            | (-x > th * z).all(axis=1)
            | (y > tv * z).all(axis=1)
            | (-y > tv * z).all(axis=1)
            | (z > self._cam.far).all(axis=1)
        )
        return np.flatnonzero(~out)

    def paint(self, pos, rot, depth, rgba=None, seg=None) -> list[int]:
        """Paint the posters in view (in place) and return the indices of those that showed.

        Args:
            pos: (3,) optical centre [m]; rot: (3, 3) camera link axes as columns (forward,
                left, up) in the world frame.
            depth: (H, W) depth buffer (0 near .. 1 far), updated where a poster is painted.
            rgba: (H, W, 4) uint8 image to paint, or None (the depth only).
            seg: (H, W) int segmentation mask, given the poster's body id where painted.
        """
        idx, straddle, boxes, warps, planes = self._view(pos, rot)
        if not len(idx):
            return []
        import cv2  # here: a simulator that never paints (analytic mode) does not load it

        shown = []
        rgba32 = None if rgba is None else rgba.view(np.uint32)[:, :, 0]
        xs, ys, lit, ids = self._xs, self._ys, self._lit, self._ids
        for i, (u0, u1, v0, v1), warp_map, (dx, dy, d0), near_cut in zip(
            idx.tolist(), boxes, warps, planes, straddle.tolist(), strict=True
        ):
            if u0 >= u1 or v0 >= v1 or warp_map is None:
                continue
            warp = cv2.warpPerspective(
                lit[i][warp_map[1]],
                warp_map[0],
                (u1 - u0, v1 - v0),
                flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=(0, 0, 0, 0),
            )
            # the depth buffer value of the plane in the box, against what is drawn
            d = np.add.outer(ys[: v1 - v0] * dy + d0, xs[: u1 - u0] * dx)
            dbox = depth[v0:v1, u0:u1]
            mask = d < dbox  # also rejects the plane behind the camera (d > 1 there)
            if near_cut:
                mask &= d >= 0.0  # beyond the near plane
            mask &= warp[:, :, 3] != 0  # inside the rectangle
            np.copyto(dbox, d, where=mask, casting="same_kind")
            if rgba32 is not None:
                np.copyto(rgba32[v0:v1, u0:u1], warp.view(np.uint32)[:, :, 0], where=mask)
            if seg is not None:
                np.copyto(seg[v0:v1, u0:u1], ids[i], where=mask, casting="unsafe")
            shown.append(i)
        return shown

    def _view(self, pos: np.ndarray, rot: np.ndarray) -> tuple:
        """The posters in view from ``pos``, ``rot`` (as :meth:`paint`'s) and their geometry:
        (indices (k,), straddle (k,) bool: clipped at the near plane, image boxes, warps,
        planes: see :meth:`_boxes` and :meth:`_warps`); the last view's kept, as
        :meth:`covered` and :meth:`paint` of one frame ask for the same."""
        key = (pos.tobytes(), rot.tobytes())
        if self._last_view is not None and self._last_view[0] == key:
            return self._last_view[1]
        basis = rot[:, [1, 2, 0]] * np.array([-1.0, -1.0, 1.0])
        pc = (self._corners - pos) @ basis  # (P, 4, 3) in the optical frame
        idx = self.in_view(pc)
        if not len(idx):
            view = (idx, np.zeros(0, dtype=bool), [], [], [])
        else:
            straddle = (pc[idx, :, 2] < self._cam.near).any(axis=1)
            boxes = self._boxes(pc[idx], straddle)
            view = (idx, straddle, boxes, *self._warps(idx, pos, basis, boxes))
        self._last_view = (key, view)
        return view

    def covered(self, pos, rot, points, radius: float) -> np.ndarray:
        """(k,) bool: which spheres of centres ``points`` (k, 3) (optical frame: x right, y
        down, z forward) [m] and ``radius`` [m] a poster in front hides wholly, so that
        drawing them changes no pixel, depth or mask value of the frame :meth:`paint` paints.

        A sphere is covered by a poster wholly beyond the near plane when every pixel its
        bounding cube's image reaches (``_CULL_MARGIN_PX`` more on each side, within the
        image) lies in the poster's image box, maps inside the poster's texture (one texel
        from its edges) by the warp :meth:`paint` draws it with, and has the poster's depth
        below that of the sphere's nearest point less ``COVER_MARGIN_M``: :meth:`paint` then
        paints each of those pixels whether the sphere is drawn or not. The pixel box is
        convex and the homography keeps it convex in front of the camera, so its four
        corners decide (the depth is affine in the pixel). Arguments as :meth:`paint`'s."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(pts), dtype=bool)
        cam = self._cam
        z_near = pts[:, 2] - radius
        c = np.flatnonzero(z_near > cam.near + COVER_MARGIN_M)
        idx, straddle, boxes, warps, planes = self._view(pos, rot)
        use = [j for j in range(len(idx)) if not straddle[j] and warps[j] is not None]
        if not len(c) or not use:
            return out
        x, y, z_near = pts[c, 0], pts[c, 1], z_near[c]
        z_far, m = z_near + 2 * radius, _CULL_MARGIN_PX
        # pixel = pinhole point + (1/2, -1/2) (module docstring); x/z is extreme at a corner
        us = [cam.fx * (x + s * radius) / zz for s in (-1, 1) for zz in (z_near, z_far)]
        vs = [cam.fy * (y + s * radius) / zz for s in (-1, 1) for zz in (z_near, z_far)]
        u0 = np.clip(np.floor(np.minimum.reduce(us) + cam.cx + 0.5 - m), 0, cam.width - 1)
        u1 = np.clip(np.ceil(np.maximum.reduce(us) + cam.cx + 0.5 + m), 0, cam.width - 1)
        v0 = np.clip(np.floor(np.minimum.reduce(vs) + cam.cy - 0.5 - m), 0, cam.height - 1)
        v1 = np.clip(np.ceil(np.maximum.reduce(vs) + cam.cy - 0.5 + m), 0, cam.height - 1)
        box = np.array([boxes[j] for j in use], dtype=np.float64)  # (P', 4): u0, u1, v0, v1
        dx, dy, d0 = np.array([planes[j] for j in use], dtype=np.float64).T
        # the largest depth buffer value in each box: the affine plane's, at a corner
        d_max = (
            d0
            + np.maximum(dx * (box[:, 1] - box[:, 0]), 0)
            + np.maximum(dy * (box[:, 3] - box[:, 2]), 0)
        )
        # the depth buffer value of each sphere's nearest point, less the margin
        d_sphere = self._depth_f - self._depth_g / (z_near - COVER_MARGIN_M)
        pairs = (
            (u0[:, None] >= box[:, 0])
            & (u1[:, None] < box[:, 1])
            & (v0[:, None] >= box[:, 2])
            & (v1[:, None] < box[:, 3])
            & (d_max < d_sphere[:, None])  # the poster's box nearer than the sphere
        )  # (k', P'): the candidates
        si, pj = np.nonzero(pairs)
        if not len(si):
            return out
        w = np.stack([warps[j][0] for j in use])[pj]  # box pixel -> texel
        n_tex = np.array([self._lit[int(idx[j])][0].shape[0] for j in use])[pj]
        us = np.stack([u0[si], u1[si], u0[si], u1[si]], axis=1) - box[pj, 0, None]
        vs = np.stack([v0[si], v0[si], v1[si], v1[si]], axis=1) - box[pj, 2, None]
        den = w[:, 2, 0, None] * us + w[:, 2, 1, None] * vs + w[:, 2, 2, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            col = (w[:, 0, 0, None] * us + w[:, 0, 1, None] * vs + w[:, 0, 2, None]) / den
            row = (w[:, 1, 0, None] * us + w[:, 1, 1, None] * vs + w[:, 1, 2, None]) / den
        top = (n_tex - 2)[:, None]
        ok = (col >= 1) & (col <= top) & (row >= 1) & (row <= top)
        out[c[si[ok.all(axis=1)]]] = True
        return out

    def _boxes(self, pc: np.ndarray, straddle: np.ndarray) -> list[tuple[int, int, int, int]]:
        """(u0, u1, v0, v1) per poster of corners ``pc`` (k, 4, 3) (optical frame): its image
        box [px] (end excluded, one pixel of margin), clipped at the near plane (``straddle``
        (k,): those with a corner nearer than it) and to the image (empty when nothing of it
        is in the image)."""
        cam = self._cam
        near = cam.near
        u_lo, u_hi, v_lo, v_hi = (np.empty(len(pc)) for _ in range(4))
        ahead = ~straddle
        for j in np.flatnonzero(straddle):  # straddles the near plane: clip the polygon
            poly = clip_near(pc[j], near)
            u = cam.fx * poly[:, 0] / poly[:, 2]
            v = cam.fy * poly[:, 1] / poly[:, 2]
            u_lo[j], u_hi[j], v_lo[j], v_hi[j] = u.min(), u.max(), v.min(), v.max()
        a = pc[ahead]
        u = cam.fx * a[..., 0] / a[..., 2]
        v = cam.fy * a[..., 1] / a[..., 2]
        u_lo[ahead], u_hi[ahead] = u.min(axis=1), u.max(axis=1)
        v_lo[ahead], v_hi[ahead] = v.min(axis=1), v.max(axis=1)
        # the pixel of a point at pinhole (u, v) is (u + 1/2, v - 1/2) (module docstring)
        u0 = np.clip(np.floor(u_lo + cam.cx + 0.5) - 1, 0, cam.width).astype(int)
        u1 = np.clip(np.ceil(u_hi + cam.cx + 0.5) + 2, 0, cam.width).astype(int)
        v0 = np.clip(np.floor(v_lo + cam.cy - 0.5) - 1, 0, cam.height).astype(int)
        v1 = np.clip(np.ceil(v_hi + cam.cy - 0.5) + 2, 0, cam.height).astype(int)
        return list(zip(u0.tolist(), u1.tolist(), v0.tolist(), v1.tolist(), strict=True))

    def _warps(self, idx, pos, basis, boxes) -> tuple[list, list]:
        """Per poster ``idx`` (k,) with its image box: (the (3, 3) map from box pixel to
        texel for ``cv2.warpPerspective``, the lit side 0 or 1) or None (seen edge-on), and
        (dx, dy, d0): the depth buffer value d0 + dx x + dy y of its plane at box pixel
        (x, y)."""
        n = self._n[idx] @ basis  # the planes and the posters' axes in the optical frame
        c = (self._c[idx] - pos) @ basis
        e_y = self._e_y[idx] @ basis
        e_z = basis[2]  # world up
        k = np.einsum("ij,ij->i", n, c)  # plane: n . X = k
        w, h = self._size[idx, 0], self._size[idx, 1]
        size = np.array([self._lit[i][0].shape[0] for i in idx.tolist()], dtype=np.float64)
        half = size / 2 - 0.5
        # texel column = tu N - 1/2 and row = N - 1/2 - tv N (nearest: rounded), with
        # tu = 1/2 - (X - c) . e_y / w, tv = 1/2 + (X - c) . e_z / h and X = k d / (n . d)
        rows = np.empty((len(idx), 3, 3))
        rows[:, 0] = (half + size * np.einsum("ij,ij->i", c, e_y) / w)[:, None] * n
        rows[:, 0] -= (size * k / w)[:, None] * e_y
        rows[:, 1] = (half + size * (c @ e_z) / h)[:, None] * n
        rows[:, 1] -= (size * k / h)[:, None] * e_z
        rows[:, 2] = n
        m = rows @ self._k_inv  # pixel -> texel, then moved to each box's corner
        origin = (
            np.array([b[0] for b in boxes], dtype=np.float64),
            np.array([b[2] for b in boxes], dtype=np.float64),
        )
        m[:, :, 2] += m[:, :, 0] * origin[0][:, None] + m[:, :, 1] * origin[1][:, None]
        edge_on = np.abs(k) < 1e-9
        q = (n @ self._k_inv) / np.where(edge_on, 1.0, k)[:, None]  # inverse depth per pixel
        q[:, 2] += q[:, 0] * origin[0] + q[:, 1] * origin[1]
        f, g = self._depth_f, self._depth_g
        planes = np.column_stack([-g * q[:, 0], -g * q[:, 1], f - g * q[:, 2]]).tolist()
        warps = [None if edge_on[j] else (m[j], 0 if k[j] < 0 else 1) for j in range(len(idx))]
        return warps, planes


def clip_near(pts: np.ndarray, near: float) -> np.ndarray:
    """The polygon ``pts`` (n, 3) (optical frame) clipped to z >= near: (m, 3), m >= 0."""
    out = []
    n = len(pts)
    for j in range(n):
        a, b = pts[j], pts[(j + 1) % n]
        a_in, b_in = a[2] >= near, b[2] >= near
        if a_in:
            out.append(a)
        if a_in != b_in:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)
