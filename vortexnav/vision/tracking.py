"""Frame-to-frame tracking of a key image's candidate pairs (pyramidal Lucas-Kanade), so that
keypoints are detected and descriptors matched only when they must be.

Full matching (:class:`vortexnav.vision.match.Matcher`: detection, descriptor matching, the
geometric check, the refinement against the key image) costs most of an image step. Its
candidates (every pair of the first geometric check) are carried over to the next frames:

1. each candidate's point in the previous frame is tracked into the current frame by
   pyramidal Lucas-Kanade (``win_px`` window, ``levels`` pyramid levels): a prediction; a
   candidate whose tracking fails is dropped;
2. every prediction is refined against the key image's patch exactly as a matched keypoint
   is (:meth:`Matcher.refine_mask`: at most ``refine_max_px`` from the prediction, the
   forward-backward check against the key image, the second geometric check). The pairs that
   pass are the frame's pairs, as in a full match; their refined points (measured against the
   key image, so without drift over frames) are carried on, the others' predictions.

The prediction of several trackers of one frame (the key images a step matches) is one
Lucas-Kanade call over all their points (:func:`predict`): each point is tracked on its own, so
the same predictions as a call per tracker, with the two frames' pyramids built once.

:meth:`PairTracker.track` gives up (None: match in full again) after ``max_frames`` frames,
when fewer pairs pass than ``min_fraction`` of those of the last full match, or fewer than
``min_pairs``; a new key image always starts with a full match. The
work of a tracked frame is bounded by the candidates of the last full match.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vortexnav.errors import ParameterError
from vortexnav.vision.features import check_int
from vortexnav.vision.match import Candidates, Matcher, PairMatches


@dataclass(frozen=True)
class TrackSpec:
    """max_frames: frames tracked after a full match before the next one (0: never track);
    min_fraction: a full match again when a frame keeps fewer than this fraction of the
    pairs of the last full match;
    min_pairs: a full match again below this many pairs; win_px, levels: the Lucas-Kanade
    window [px] and pyramid levels of the frame-to-frame prediction."""

    max_frames: int = 30
    min_fraction: float = 0.5
    min_pairs: int = 10
    win_px: int = 15
    levels: int = 2

    def __post_init__(self) -> None:
        check_int("tracker", "max_frames", self.max_frames, 0, 10_000)
        check_int("tracker", "min_pairs", self.min_pairs, 1, 100_000)
        check_int("tracker", "win_px", self.win_px, 3, 101)
        check_int("tracker", "levels", self.levels, 0, 8)
        f = self.min_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0 <= f <= 1:
            raise ParameterError(f"tracker min_fraction must be in [0, 1], got {f!r}")

    @property
    def enabled(self) -> bool:
        return self.max_frames > 0

    def to_dict(self) -> dict:
        return {
            "max_frames": self.max_frames,
            "min_fraction": self.min_fraction,
            "min_pairs": self.min_pairs,
            "win_px": self.win_px,
            "levels": self.levels,
        }


def predict(
    prev_gray: np.ndarray, gray: np.ndarray, points: list[np.ndarray], spec: TrackSpec
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each array of ``points`` (k_i, 2) [px] of the frame ``prev_gray`` tracked into ``gray``
    (both (H, W) uint8) by pyramidal Lucas-Kanade (``spec.win_px``, ``spec.levels``), in one
    call: per array, (predicted (k_i, 2) float64 [px], alive (k_i,) bool: tracked, finite)."""
    import cv2

    sizes = [len(pts) for pts in points]
    if not sum(sizes):
        return [(np.zeros((0, 2)), np.zeros(0, dtype=bool)) for _ in points]
    w = int(spec.win_px)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03)
    start = np.concatenate([np.asarray(p, np.float32).reshape(-1, 2) for p in points])
    pred, status, _ = cv2.calcOpticalFlowPyrLK(
        prev_gray, gray, np.ascontiguousarray(start).reshape(-1, 1, 2),
        None, winSize=(w, w), maxLevel=int(spec.levels), criteria=crit,
    )  # fmt: skip
    pred = pred.reshape(-1, 2).astype(np.float64)
    alive = status.ravel().astype(bool) & np.isfinite(pred).all(1)
    cuts = np.cumsum(sizes)[:-1]
    return list(zip(np.split(pred, cuts), np.split(alive, cuts), strict=True))


class PairTracker:
    """Carries one key image's candidate pairs from frame to frame (see the module docstring).

    Args:
        matcher: the matcher whose refinement and checks a tracked pair passes again.
        spec: when to give up tracking and match in full.
    """

    def __init__(self, matcher: Matcher, spec: TrackSpec | None = None) -> None:
        self.matcher = matcher
        self.spec = spec or TrackSpec()
        self._cand: Candidates | None = None
        self._n_full = 0
        self._age = 0

    def reset(self) -> None:
        self._cand = None

    def start(self, candidates: Candidates, n_pairs: int) -> None:
        """Track ``candidates`` (those of a full match that kept ``n_pairs`` pairs)."""
        self._cand = candidates
        self._n_full = int(n_pairs)
        self._age = 0

    @property
    def points(self) -> np.ndarray | None:
        """(k, 2) [px] the candidates' points in the last frame, which :meth:`track` predicts
        into the next one; None when a full match is due instead."""
        c = self._cand
        if c is None or self._age >= self.spec.max_frames or not len(c.raw_px):
            return None
        return c.raw_px

    def track(self, prev_gray, gray, key, key_gray, predicted=None) -> PairMatches | None:
        """The candidates of the last frame (``prev_gray``) in ``gray`` (both (H, W) uint8),
        refined and checked against the key image (``key`` its Keypoints, ``key_gray`` its
        image); None when a full match is due (the tracker is then reset). ``predicted``: the
        :func:`predict` of :attr:`points` for these frames, when made with other trackers'
        (None: predicted here)."""
        c, spec = self._cand, self.spec
        if self.points is None:
            self._cand = None
            return None
        if predicted is None:
            (predicted,) = predict(prev_gray, gray, [c.raw_px], spec)
        pred, alive = predicted
        pred, ik, ic = pred[alive], c.key_index[alive], c.cur_index[alive]
        a, raw, ok = self.matcher.refine_mask(pred, key, ik, gray, key_gray)
        if ok.sum() < max(spec.min_pairs, spec.min_fraction * self._n_full):
            self._cand = None
            return None
        b = np.asarray(key.uv_px, dtype=np.float64)[ik[ok]]
        self._cand = Candidates(np.where(ok[:, None], raw, pred), ik, ic)
        self._age += 1
        return PairMatches(a[ok], b, ik[ok], len(ik), ic[ok], None if raw is a else raw[ok])
