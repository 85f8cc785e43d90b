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

The result is a pair list in pixels, from which :func:`vortexnav.core.matching.pairs_error`
computes X, X^ and e exactly as the paper defines them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vortexnav.errors import ParameterError
from vortexnav.vision.features import Keypoints

MIN_GEOMETRIC = 8


@dataclass(frozen=True)
class MatchSpec:
    """ratio: Lowe's ratio; ransac_px: inlier threshold of the geometric check [px];
    confidence: of the fundamental-matrix estimate."""

    ratio: float = 0.8
    ransac_px: float = 1.0
    confidence: float = 0.999
    method: str = "ransac"

    def __post_init__(self) -> None:
        if self.method not in ("ransac", "magsac"):
            raise ParameterError(f"match method must be ransac or magsac, got {self.method!r}")
        if not 0 < self.ratio <= 1:
            raise ParameterError(f"ratio must be in (0, 1], got {self.ratio}")
        if not self.ransac_px > 0:
            raise ParameterError(f"ransac_px must be > 0, got {self.ransac_px}")

    def to_dict(self) -> dict:
        return {
            "ratio": self.ratio,
            "ransac_px": self.ransac_px,
            "confidence": self.confidence,
            "method": self.method,
        }


@dataclass(frozen=True, eq=False)
class PairMatches:
    """Checked pairs: uv_px (k, 2) in the current image, key_uv_px (k, 2) in the key image,
    key_index (k,) index of each pair's keypoint in the key image's keypoints; n_matched:
    descriptor matches before the geometric check; n_inliers = k."""

    uv_px: np.ndarray
    key_uv_px: np.ndarray
    key_index: np.ndarray
    n_matched: int

    @property
    def n_inliers(self) -> int:
        return len(self.uv_px)


def _norm(descriptors: np.ndarray) -> int:
    import cv2

    return cv2.NORM_HAMMING if descriptors.dtype == np.uint8 else cv2.NORM_L2


def _empty(n_matched: int = 0) -> PairMatches:
    z = np.zeros((0, 2), dtype=np.float64)
    return PairMatches(z, z.copy(), np.zeros(0, dtype=np.int64), n_matched)


class Matcher:
    """Descriptor matching + geometric check (see the module docstring)."""

    def __init__(self, spec: MatchSpec | None = None) -> None:
        self.spec = spec or MatchSpec()

    def descriptor_matches(self, cur: Keypoints, key: Keypoints) -> tuple[np.ndarray, np.ndarray]:
        """(i_cur (m,), i_key (m,)) of the mutual ratio-test matches."""
        import cv2

        if len(cur) < 2 or len(key) < 2:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        bf = cv2.BFMatcher(_norm(cur.descriptors))
        fwd = bf.knnMatch(cur.descriptors, key.descriptors, k=2)
        back = bf.match(key.descriptors, cur.descriptors)
        best_back = np.full(len(key), -1, dtype=np.int64)
        best_back[[m.queryIdx for m in back]] = [m.trainIdx for m in back]
        rows = np.array(
            [(a.queryIdx, a.trainIdx, a.distance, b.distance) for a, b in fwd], dtype=np.float64
        ).reshape(-1, 4)
        q, t = rows[:, 0].astype(np.int64), rows[:, 1].astype(np.int64)
        keep = (rows[:, 2] < self.spec.ratio * rows[:, 3]) & (best_back[t] == q)
        return q[keep], t[keep]

    def match(self, cur: Keypoints, key: Keypoints) -> PairMatches:
        """Checked pairs between the current image's and the key image's keypoints."""
        import cv2

        i_cur, i_key = self.descriptor_matches(cur, key)
        n = len(i_cur)
        if n < MIN_GEOMETRIC:
            return _empty(n)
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
        if mask is None:
            return _empty(n)
        keep = mask.ravel().astype(bool)
        return PairMatches(a[keep], b[keep], i_key[keep], n)
