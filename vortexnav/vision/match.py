"""Match the keypoints of the current image to those of a key image, then check them.

1. Descriptor matching, both ways: each current descriptor's two nearest key descriptors
   (Hamming for ORB, L2 for SIFT); a match is kept when it passes Lowe's ratio test
   (nearest < ``ratio`` x second nearest) and is mutual (the key descriptor's nearest current
   descriptor is the same one).
2. Geometric check: the fundamental matrix between the two views by ``cv2.findFundamentalMat``
   (``ransac_px`` [px] threshold); its inliers are the matched pairs. ``method="ransac"``
   (``FM_RANSAC``, the default) or ``"magsac"`` (``USAC_MAGSAC``). Measured on 90 pairs of
   textured-world teach frames 0.67 m apart (OpenCV 5.1): RANSAC 1.0 ms a pair, never failed;
   MAGSAC 4.1 ms, 10 % more inliers, but raised an internal assertion
   (``!model.empty()``) on 3 pairs — then RANSAC is used for that pair. With fewer than
   ``MIN_GEOMETRIC`` ratio-test matches no fundamental matrix can be estimated, and no pair is
   kept (a handful of unchecked matches is more often wrong than right).

3. Sub-pixel refinement (``refine_px`` > 0, the default): each inlier's point in the current
   image is refined by pyramidal Lucas-Kanade tracking of the key image's ``refine_px`` x
   ``refine_px`` patch around its keypoint, starting from the matched keypoint; a pair whose
   tracking fails or moves more than ``refine_max_px`` is dropped. ORB keypoints sit on the
   integer grid of their pyramid level (up to 1.2^7 = 3.6 px apart at the top level): against
   the ground truth (:mod:`vortexnav.studies.precision`, 20 textured-world views up to 1.9 m and
   1.5 m off a key image) 85 % of the raw inliers were within 2 px of the true point, median
   0.89 px; refined (9 x 9 patch, at most 2 px), 96.3 %, median 0.44 px, keeping 84 % of
   the pairs (at most 3 px: 95.7 %, 94 % kept), for 1-2 ms a frame.
4. Forward-backward check (``fb_max_px`` > 0, the default 1 px): each refined point is
   tracked back into the key image; a pair that does not come back within ``fb_max_px`` of its
   key keypoint is dropped (the patch did not lock onto one place: a silhouette, a repeated
   texture). Then a second geometric check (``recheck_px`` > 0, the default 0.7 px): the
   fundamental matrix is fitted again by RANSAC to the refined pairs, now sub-pixel, with a
   tighter threshold, and its outliers are dropped (only with at least ``MIN_RECHECK`` pairs).
   Measured on the logged poses of the ORB
   replays of C and D (every 6th step, ground truth as in :mod:`vortexnav.studies.precision`):
   within 2 px 95.5 / 94.4 % without, 96.9 / 96.3 % with both (median 0.45 -> 0.39 / 0.46 ->
   0.42 px), keeping 86 % of the pairs; with a 0.5 px forward-backward check 97.6 / 97.0 %
   (79 % kept), but on the paper's untextured spheres (smooth patches, where Lucas-Kanade is
   ill-conditioned) that left frames with no pair at all. The forward-backward check alone
   (0.5 px) gives 96.4 % (D), the second check alone (1 px) 95.6 % (D); a tighter first check
   (0.5 px) 94.0 % and a lower ratio (0.7) 94.2 % (D) do not help: the wrong pairs are
   refined ones, not descriptor ones.
5. Brightness (``refine_photometric``, opt-in): Lucas-Kanade assumes the patch keeps its
   brightness. On 28 textured-world teach frames against the frame 20 earlier, with the
   current frame's brightness scaled by 0.75 / 0.5 (``vortexnav.nav.noise``): 42 / 1 checked pairs
   (89 unscaled), 102 / 85 without the refinement, 81 / 68 with the current image first scaled
   to the key image's mean and standard deviation (86 unscaled). Off by default, so the
   committed databases and reports keep their matches; closed-loop effect not yet measured.

With a distorted camera (:class:`~vortexnav.core.camera.CameraModel`) the keypoints' positions
are undistorted image points (``Keypoints.uv_px``): the geometric checks use them (the epipolar
geometry holds for a pinhole image), the refinement tracks the patches in the recorded images
at the raw positions (``Keypoints.raw_uv_px``) and undistorts the refined points. With no
distortion the raw positions are the image points and every step is as above.

The result is a pair list in pixels (image points), from which
:func:`vortexnav.core.matching.pairs_error` computes X, X^ and e exactly as the paper defines them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vortexnav.errors import ParameterError
from vortexnav.vision.features import Keypoints, check_int

MIN_GEOMETRIC = 8
MIN_RECHECK = 2 * MIN_GEOMETRIC
"""The second geometric check needs this many refined pairs: on fewer, a 7-point RANSAC sample
fits most of the set exactly, and the check only drops good pairs."""
_OFF_AT_ZERO = ("fb_max_px", "recheck_px")  # thresholds of a check that 0 turns off


@dataclass(frozen=True)
class MatchSpec:
    """ratio: Lowe's ratio; ransac_px: inlier threshold of the geometric check [px];
    confidence: of the fundamental-matrix estimate; refine_px, refine_max_px: the
    Lucas-Kanade window [px] (0: no refinement) and the largest move it may make [px];
    fb_max_px: forward-backward check of the refinement [px] (0: off); recheck_px: threshold
    of the second geometric check on the refined pairs [px] (0: off); refine_photometric
    (opt-in): scale the current image to the key image's mean and standard deviation before
    the refinement (Lucas-Kanade assumes equal brightness). See the module docstring for the
    measurements behind the defaults."""

    ratio: float = 0.8
    ransac_px: float = 1.0
    confidence: float = 0.999
    method: str = "ransac"
    refine_px: int = 9
    refine_max_px: float = 2.0
    fb_max_px: float = 1.0
    recheck_px: float = 0.7
    refine_photometric: bool = False

    def __post_init__(self) -> None:
        if self.method not in ("ransac", "magsac"):
            raise ParameterError(f"match method must be ransac or magsac, got {self.method!r}")
        for name in ("ratio", "ransac_px", "confidence", *_OFF_AT_ZERO, "refine_max_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ParameterError(f"matcher {name} must be a number, got {value!r}")
            if not np.isfinite(value):
                raise ParameterError(f"matcher {name} must be finite, got {value!r}")
        if not 0 < self.ratio <= 1:
            raise ParameterError(f"ratio must be in (0, 1], got {self.ratio}")
        if not self.ransac_px > 0:
            raise ParameterError(f"ransac_px must be > 0, got {self.ransac_px}")
        if not 0 < self.confidence < 1:
            raise ParameterError(f"confidence must be in (0, 1), got {self.confidence}")
        check_int("matcher", "refine_px", self.refine_px, 0, 101)
        if self.refine_px != 0 and self.refine_px < 3:
            raise ParameterError(f"refine_px must be 0 (off) or >= 3, got {self.refine_px}")
        for name in (*_OFF_AT_ZERO, "refine_max_px"):
            if not getattr(self, name) >= 0:
                raise ParameterError(f"{name} must be >= 0 (0: off), got {getattr(self, name)}")
        if not isinstance(self.refine_photometric, bool):
            raise ParameterError(
                f"matcher refine_photometric must be true or false, got {self.refine_photometric!r}"
            )

    def to_dict(self) -> dict:
        return {
            "ratio": self.ratio,
            "ransac_px": self.ransac_px,
            "confidence": self.confidence,
            "method": self.method,
            "refine_px": self.refine_px,
            "refine_max_px": self.refine_max_px,
            "fb_max_px": self.fb_max_px,
            "recheck_px": self.recheck_px,
            **({"refine_photometric": True} if self.refine_photometric else {}),
        }


@dataclass(frozen=True, eq=False)
class PairMatches:
    """Checked pairs: uv_px (k, 2) in the current image, key_uv_px (k, 2) in the key image,
    key_index (k,) index of each pair's keypoint in the key image's keypoints; n_matched:
    descriptor matches before the geometric check; n_inliers = k; cur_index (k,) index of each
    pair's keypoint in the current image's keypoints (its refined position is ``uv_px``)."""

    uv_px: np.ndarray
    key_uv_px: np.ndarray
    key_index: np.ndarray
    n_matched: int
    cur_index: np.ndarray | None = None
    raw_uv_px: np.ndarray | None = None
    """(k, 2) the points in the recorded image of a distorted camera (None: ``uv_px``)"""

    @property
    def n_inliers(self) -> int:
        return len(self.uv_px)

    @property
    def image_uv_px(self) -> np.ndarray:
        """(k, 2) the current points in the recorded image [px] (where patches are read)."""
        return self.uv_px if self.raw_uv_px is None else self.raw_uv_px


@dataclass(frozen=True, eq=False)
class Candidates:
    """The pairs of a geometric check, refined or not: raw_px (m, 2) positions in the current
    recorded image [px], key_index (m,), cur_index (m,) keypoint indices."""

    raw_px: np.ndarray
    key_index: np.ndarray
    cur_index: np.ndarray

    @classmethod
    def empty(cls) -> Candidates:
        none = np.zeros(0, dtype=np.int64)
        return cls(np.zeros((0, 2), dtype=np.float64), none, none.copy())


def _norm(descriptors: np.ndarray) -> int:
    import cv2

    return cv2.NORM_HAMMING if descriptors.dtype == np.uint8 else cv2.NORM_L2


def _empty(n_matched: int = 0) -> PairMatches:
    z = np.zeros((0, 2), dtype=np.float64)
    none = np.zeros(0, dtype=np.int64)
    return PairMatches(z, z.copy(), none, n_matched, none.copy())


class Matcher:
    """Descriptor matching + geometric check (see the module docstring)."""

    def __init__(self, spec: MatchSpec | None = None, camera=None) -> None:
        self.spec = spec or MatchSpec()
        self.camera = camera
        """the camera whose raw points the refinement undistorts (None: no distortion)"""

    def descriptor_matches(self, cur: Keypoints, key: Keypoints) -> tuple[np.ndarray, np.ndarray]:
        """(i_cur (m,), i_key (m,)) of the mutual ratio-test matches.

        ``cv2.batchDistance`` is what ``cv2.BFMatcher`` runs (its nearest neighbours, of equal
        distances the first listed), without building a ``DMatch`` per descriptor: the two
        nearest key descriptors of every current one, then the nearest current descriptor of
        only the key descriptors that passed the ratio test (the same pairs as a
        ``knnMatch`` one way and a ``match`` the other, tested on every pair of key images of
        a database and on random sets full of ties)."""
        import cv2

        if len(cur) < 2 or len(key) < 2:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        norm = _norm(cur.descriptors)
        dtype = cv2.CV_32S if norm == cv2.NORM_HAMMING else cv2.CV_32F
        dist, nearest = cv2.batchDistance(
            cur.descriptors, key.descriptors, dtype, normType=norm, K=2
        )
        dist = dist.astype(np.float64)
        q = np.flatnonzero(dist[:, 0] < self.spec.ratio * dist[:, 1])
        t = nearest[q, 0].astype(np.int64)
        if len(q):
            back = cv2.batchDistance(key.descriptors[t], cur.descriptors, dtype, normType=norm, K=1)
            mutual = back[1][:, 0] == q
            q, t = q[mutual], t[mutual]
        return q.astype(np.int64), t

    def match(
        self,
        cur: Keypoints,
        key: Keypoints,
        cur_gray: np.ndarray | None = None,
        key_gray: np.ndarray | None = None,
    ) -> PairMatches:
        """Checked pairs between the current image's and the key image's keypoints; refined
        when both (H, W) uint8 grayscale images are given and ``refine_px`` > 0."""
        return self.match_candidates(cur, key, cur_gray, key_gray)[0]

    def match_candidates(
        self,
        cur: Keypoints,
        key: Keypoints,
        cur_gray: np.ndarray | None = None,
        key_gray: np.ndarray | None = None,
    ) -> tuple[PairMatches, Candidates]:
        """:meth:`match`, and the candidates behind its pairs: every pair of the first
        geometric check, at its refined position where the refinement kept it (what
        :class:`vortexnav.vision.tracking.PairTracker` carries to the next frame)."""
        i_cur, i_key = self.descriptor_matches(cur, key)
        n = len(i_cur)
        keep = self._geometric(cur, key, i_cur, i_key) if n >= MIN_GEOMETRIC else None
        if keep is None:
            return _empty(n), Candidates.empty()
        ik, ic = i_key[keep], i_cur[keep]
        ra = np.asarray(cur.image_uv_px, dtype=np.float64)[ic]
        if self.spec.refine_px and cur_gray is not None and key_gray is not None and len(ik):
            a, raw, ok = self.refine_mask(ra, key, ik, cur_gray, key_gray)
            b = np.asarray(key.uv_px, dtype=np.float64)[ik[ok]]
            pairs = PairMatches(a[ok], b, ik[ok], n, ic[ok], None if raw is a else raw[ok])
            return pairs, Candidates(np.where(ok[:, None], raw, ra), ik, ic)
        a = np.asarray(cur.uv_px, dtype=np.float64)[ic]
        b = np.asarray(key.uv_px, dtype=np.float64)[ik]
        pairs = PairMatches(a, b, ik, n, ic, None if cur.raw_uv_px is None else ra)
        return pairs, Candidates(ra, ik, ic)

    def _geometric(self, cur: Keypoints, key: Keypoints, i_cur, i_key) -> np.ndarray | None:
        """kept (m,) bool of the descriptor matches: the inliers of the fundamental matrix
        (None: no model)."""
        import cv2

        a = np.asarray(cur.uv_px, dtype=np.float64)[i_cur]
        b = np.asarray(key.uv_px, dtype=np.float64)[i_key]
        mask = None
        if self.spec.method == "magsac":
            try:
                _, mask = cv2.findFundamentalMat(
                    a, b, cv2.USAC_MAGSAC, self.spec.ransac_px, self.spec.confidence
                )
            except cv2.error:  # OpenCV 5.1's internal assertion on some sets: RANSAC instead
                mask = None
        if mask is None:
            try:
                _, mask = cv2.findFundamentalMat(
                    a, b, cv2.FM_RANSAC, self.spec.ransac_px, self.spec.confidence
                )
            except cv2.error:  # degenerate sets have no model
                mask = None
        return None if mask is None else mask.ravel().astype(bool)

    def refine_mask(self, raw_px, key: Keypoints, i_key, cur_gray, key_gray):
        """Refine current points against the key image's patches and check them: ``raw_px``
        (n, 2) first guesses [px] in the current recorded image of the key keypoints
        ``i_key`` (n,). Returns (image points (n, 2), refined raw positions (n, 2: the same
        array without distortion), kept (n,) bool by :meth:`_refine` and the second geometric
        check)."""
        rb = np.asarray(key.image_uv_px, dtype=np.float64)[i_key]
        raw, ok = self._refine(np.asarray(raw_px, np.float64), rb, cur_gray, key_gray)
        distorted = self.camera is not None and self.camera.distorted
        a = self.camera.undistort_px(raw) if distorted else raw
        if distorted:
            ok &= np.isfinite(a).all(1)
        if self.spec.recheck_px and ok.sum() >= MIN_RECHECK:
            b = np.asarray(key.uv_px, dtype=np.float64)[i_key]
            ok[ok] = self._recheck(a[ok], b[ok])
        return a, raw, ok

    def _recheck(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """kept (n,) bool: the refined pairs within ``recheck_px`` of the epipolar lines of a
        fundamental matrix fitted to them again (RANSAC)."""
        import cv2

        try:
            _, mask = cv2.findFundamentalMat(
                a, b, cv2.FM_RANSAC, self.spec.recheck_px, self.spec.confidence
            )
        except cv2.error:
            mask = None
        if mask is None:
            return np.ones(len(a), dtype=bool)
        return mask.ravel().astype(bool)

    def _refine(self, a: np.ndarray, b: np.ndarray, cur_gray: np.ndarray, key_gray: np.ndarray):
        """Lucas-Kanade refinement of the current points ``a`` (n, 2) of the key points ``b``:
        (refined points (n, 2), kept (n,) bool)."""
        import cv2

        if not len(a):  # OpenCV refuses an empty initial flow (a tracker whose points all died)
            return np.zeros((0, 2)), np.zeros(0, dtype=bool)
        w = int(self.spec.refine_px)
        if self.spec.refine_photometric:
            c = cur_gray.astype(np.float32)
            k_mean, k_std = float(key_gray.mean()), float(key_gray.std())
            c = (c - c.mean()) * (k_std / max(float(c.std()), 1e-6)) + k_mean
            cur_gray = np.clip(np.rint(c), 0, 255).astype(np.uint8)
        p0 = np.ascontiguousarray(b, dtype=np.float32).reshape(-1, 1, 2)
        p1 = np.ascontiguousarray(a, dtype=np.float32).reshape(-1, 1, 2).copy()
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
        p1, status, _ = cv2.calcOpticalFlowPyrLK(
            key_gray, cur_gray, p0, p1, winSize=(w, w), maxLevel=1, criteria=crit,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )  # fmt: skip
        refined = p1.reshape(-1, 2).astype(np.float64)
        ok = status.ravel().astype(bool) & (np.hypot(*(refined - a).T) <= self.spec.refine_max_px)
        k = np.flatnonzero(ok)
        if self.spec.fb_max_px and len(k):
            # back from the points kept so far only: Lucas-Kanade tracks each point on its own
            # (the same result for a point whatever the others), the rest are dropped anyway
            back, st2, _ = cv2.calcOpticalFlowPyrLK(
                cur_gray, key_gray, p1[k], p0[k], winSize=(w, w), maxLevel=1, criteria=crit,
                flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
            )  # fmt: skip
            fb = np.hypot(*(back.reshape(-1, 2).astype(np.float64) - b[k]).T)
            ok[k] = st2.ravel().astype(bool) & (fb <= self.spec.fb_max_px)
        return refined, ok
