"""Key-image selection with image features: a function of (images, intrinsics, poses), so any
recording source (a vortexnav teach MCAP, a ROS 2 bag) plugs in.

The measure between a frame and the current key image is replay's own: the same detector,
matcher and geometric check, e over the checked pairs (:class:`ImageMatcher`)."""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence

import numpy as np

from vortexnav.vision.features import Keypoints
from vortexnav.vision.frontend import ImageMatcher

log = logging.getLogger(__name__)


def describe(images: Iterable[np.ndarray], matcher: ImageMatcher) -> list[Keypoints]:
    """Keypoints of every (H, W, 3) RGB image, in order."""
    return [matcher.keypoints(img) for img in images]


def image_measure(keypoints: Sequence[Keypoints], matcher: ImageMatcher):
    """``measure(i, ref) -> (ImageError, shared)`` for :func:`vortexnav.database.select_keys`:
    shared = checked pairs of frame i with key frame ref, over those of frame ref + 1 with ref
    (the most a neighbour of the key image shares with it)."""
    baseline: dict[int, int] = {}

    def measure(i: int, ref: int):
        if ref not in baseline:
            nxt = min(ref + 1, len(keypoints) - 1)
            base = matcher.match_keypoints(keypoints[nxt], keypoints[ref])[0].n_matched
            baseline[ref] = max(1, base if nxt != ref else len(keypoints[ref]))
        err, _ = matcher.match_keypoints(keypoints[i], keypoints[ref])
        return err, err.n_matched / baseline[ref]

    return measure
