"""The image front-end: ORB or SIFT keypoints of the current camera frame matched to the key
image's stored keypoints (:mod:`vortexnav.vision`), so the controller runs on real image
matches instead of the paper's ideal ones.

Replay picks it when the database was built with ``--features orb|sift``; the detector and
matcher settings are the database's own, so replay matches exactly as key-image selection did.
The checked pairs (inliers of the geometric check) are the matched points: X, X^ and e come
from them (:meth:`vortexnav.nav.types.Matches.error`), and ``n_matched`` counts them. Each step
adds to ``/control``: ``frontend``, ``n_putative`` (descriptor matches before the geometric
check), ``n_inliers`` (= ``n_matched``) and ``match_ms`` (wall-clock time of detection and
matching; the only field of a replay that is not bit-identical across runs). With a version-3
database the matches also carry each pair's feature track (``Matches.track_ids``), which the
lateral primary task resects against.
"""

from __future__ import annotations

import numpy as np

from vortexnav.nav.types import Matches, Observation


class ImageFrontEnd:
    """Match the observation's image with a key image by their keypoints.

    Args:
        db: a database with an image front-end (``db.frontend`` orb/sift, ``db.vision`` its
            detector and matcher settings, ``db.camera`` the intrinsics of the key images).
        tracking: between full matches, carry the pairs over from frame to frame
            (:mod:`vortexnav.vision.tracking`; ``None``: match every frame in full, as
            key-image selection does). Only with the matcher's refinement on (``refine_px``
            > 0), which measures every tracked point against its key image again.
    """

    def __init__(self, db, tracking=None) -> None:
        from vortexnav.vision.features import DetectorSpec, Keypoints
        from vortexnav.vision.frontend import ImageMatcher, Intrinsics
        from vortexnav.vision.match import MatchSpec
        from vortexnav.vision.tracking import PairTracker

        if db.frontend not in ("orb", "sift"):
            raise ValueError(f"database front-end {db.frontend!r} is not an image front-end")
        vision = db.vision or {}
        self.name = db.frontend
        self._matcher = ImageMatcher(
            Intrinsics.from_dict(db.camera),
            DetectorSpec(**vision.get("detector", {})),
            MatchSpec(**vision.get("matcher", {})),
        )
        self._keys = {k.index: Keypoints(k.uv_px, k.descriptors, k.raw_uv_px) for k in db.keys}
        self._db = db
        self._key_gray: dict[int, np.ndarray] = {}
        self._current: tuple | None = None  # (observation, gray, keypoints or None)
        self._previous_gray: np.ndarray | None = None  # the frame before the current one
        use = tracking is not None and tracking.enabled and self._matcher.matcher.spec.refine_px
        self.tracking = tracking if use else None
        self._trackers: dict[int, tuple[PairTracker, int]] = {}  # key -> (tracker, frame)
        self._predicted: tuple[int, dict] = (-1, {})  # (frame, key -> tracker's prediction)
        self._frame = -1
        self._done: dict[int, tuple] = {}  # key -> (frame, pairs, tracked) of this frame
        tracks = getattr(db, "tracks", None)  # version 3: the track of each key keypoint
        self._tracks = None if tracks is None else {
            k.index: tracks.keypoint_tracks(k.index, len(k.uv_px)) for k in db.keys
        }  # fmt: skip

    @property
    def intrinsics(self):
        """The camera of the matched points (:class:`vortexnav.core.camera.Intrinsics`)."""
        return self._matcher.intrinsics

    def _key_image(self, index: int) -> np.ndarray:
        """The key image (grayscale, decoded from the database's JPEG, as build-db saw it)."""
        if index not in self._key_gray:
            from vortexnav.io.images import decode_jpeg
            from vortexnav.vision.features import to_gray

            name = self._db.path / self._db.keys[index].image_file
            rgb = decode_jpeg(self._db.key_image_bytes(index), source=f"{name} (key image {index})")
            self._key_gray[index] = to_gray(rgb)
        return self._key_gray[index]

    def _gray(self, obs: Observation) -> tuple[np.ndarray, float]:
        """The observation's grayscale image, made once per observation (the fallback
        switching rule matches one observation with two key images), and its cost [ms]."""
        import time

        from vortexnav.vision.features import to_gray

        if self._current is not None and self._current[0] is obs:
            return self._current[1], 0.0
        if obs.image is None:
            raise ValueError("the image front-end needs an observation with an image")
        t0 = time.perf_counter()
        gray = to_gray(obs.image)
        self._previous_gray = None if self._current is None else self._current[1]
        self._current = (obs, gray, None)
        self._frame += 1
        return gray, (time.perf_counter() - t0) * 1e3

    def _keypoints(self, obs: Observation):
        """The observation's grayscale and keypoints, detected once per observation, and
        the cost of what was done now [ms]."""
        import time

        gray, ms = self._gray(obs)
        if self._current[2] is not None:
            return gray, self._current[2], ms
        t0 = time.perf_counter()
        kp = self._matcher.keypoints(gray)
        self._current = (obs, gray, kp)
        return gray, kp, ms + (time.perf_counter() - t0) * 1e3

    def _tracked(self, obs: Observation, key_index: int, gray, key_gray):
        """The key image's pairs tracked from the previous frame, or None (a full match)."""
        entry = self._trackers.get(key_index)
        if entry is None or entry[1] != self._frame - 1 or self._previous_gray is None:
            return None
        predicted = self._predictions(gray).get(key_index)
        pairs = entry[0].track(
            self._previous_gray, gray, self._keys[key_index], key_gray, predicted
        )
        if pairs is not None:
            self._trackers[key_index] = (entry[0], self._frame)
        return pairs

    def _predictions(self, gray) -> dict:
        """key -> the prediction into this frame of the points of its tracker, for every
        tracker of the previous frame, made at the frame's first call in one Lucas-Kanade call
        (:func:`vortexnav.vision.tracking.predict`: the same as one call per tracker)."""
        if self._predicted[0] == self._frame:
            return self._predicted[1]
        from vortexnav.vision.tracking import predict

        live = {
            k: e[0].points
            for k, e in self._trackers.items()
            if e[1] == self._frame - 1 and e[0].points is not None
        }
        got = predict(self._previous_gray, gray, list(live.values()), self.tracking)
        self._predicted = (self._frame, dict(zip(live, got, strict=True)))
        return self._predicted[1]

    def _pairs(self, obs: Observation, key_index: int):
        """(checked pairs, cost [ms], tracked?) of the observation with a key image; the same
        observation and key image again give the same pairs (at no cost)."""
        gray, ms = self._gray(obs)
        done = self._done.get(key_index)
        if done is not None and done[0] == self._frame:
            return done[1], 0.0, done[2]
        pairs, cost, tracked = self._new_pairs(obs, key_index, gray)
        self._done = {k: d for k, d in self._done.items() if d[0] == self._frame}
        self._done[key_index] = (self._frame, pairs, tracked)
        return pairs, ms + cost, tracked

    def _new_pairs(self, obs: Observation, key_index: int, gray):
        """(checked pairs, cost [ms], tracked?): tracked from the last frame, or a full match."""
        import time

        from vortexnav.vision.tracking import PairTracker

        ms = 0.0
        key_gray = self._key_image(key_index)
        if self.tracking is not None:
            t0 = time.perf_counter()
            pairs = self._tracked(obs, key_index, gray, key_gray)
            ms += (time.perf_counter() - t0) * 1e3
            if pairs is not None:
                return pairs, ms, True
        gray, cur, detect_ms = self._keypoints(obs)
        t0 = time.perf_counter()
        matcher = self._matcher.matcher
        pairs, candidates = matcher.match_candidates(cur, self._keys[key_index], gray, key_gray)
        if self.tracking is not None:
            tracker = PairTracker(matcher, self.tracking)
            tracker.start(candidates, pairs.n_inliers)
            self._trackers = {k: e for k, e in self._trackers.items() if e[1] >= self._frame - 1}
            self._trackers[key_index] = (tracker, self._frame)
        return pairs, ms + detect_ms + (time.perf_counter() - t0) * 1e3, False

    def match(self, observation: Observation, key) -> Matches:
        pairs, ms, tracked = self._pairs(observation, key.index)
        order = np.argsort(pairs.key_index, kind="stable")  # ids increasing
        intr = self._matcher.intrinsics
        uv = pairs.uv_px[order]
        kuv = pairs.key_uv_px[order]
        ids = pairs.key_index[order]
        return Matches(
            ids=ids,
            uv_px=uv,
            key_uv_px=kuv,
            XY=intr.normalized(uv),
            key_XY=intr.normalized(kuv),
            info={
                "frontend": self.name,
                "n_putative": int(pairs.n_matched),
                "n_inliers": int(pairs.n_inliers),
                "match_ms": float(ms),
                **({} if self.tracking is None else {"tracked": bool(tracked)}),
            },
            track_ids=None if self._tracks is None else self._tracks[key.index][ids],
        )
