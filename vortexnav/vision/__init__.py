"""Real vision: OpenCV keypoints (ORB, SIFT), matching with a geometric check, and the binary
keypoint store of version-2 databases. No pybullet here (the ground-truth precision of matches
lives in :mod:`vortexnav.studies.precision`)."""

from vortexnav.vision.features import (
    FRONTENDS,
    IMAGE_FRONTENDS,
    Detector,
    DetectorSpec,
    Keypoints,
)
from vortexnav.vision.frontend import ImageMatch, ImageMatcher, Intrinsics
from vortexnav.vision.match import Candidates, Matcher, MatchSpec, PairMatches
from vortexnav.vision.threads import loop_threads, opencv_threads
from vortexnav.vision.tracking import PairTracker, TrackSpec

__all__ = [
    "FRONTENDS",
    "IMAGE_FRONTENDS",
    "Candidates",
    "Detector",
    "DetectorSpec",
    "ImageMatch",
    "ImageMatcher",
    "Intrinsics",
    "Keypoints",
    "MatchSpec",
    "Matcher",
    "PairMatches",
    "PairTracker",
    "TrackSpec",
    "loop_threads",
    "opencv_threads",
]
