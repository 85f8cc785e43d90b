"""Front-ends: which points of the current image match which points of a key image.

A front-end implements :class:`FrontEnd`: ``match(observation, key) -> Matches``, the matched
point pairs from which :func:`vortexnav.core.matching.pairs_error` computes X, X^ and e. The key is
a :class:`vortexnav.database.KeyImage`: a front-end that needs more than the key's ideal features
(keypoints, descriptors) reads them from the key image it is given, or is built with the
database. A front-end may keep state (e.g. a detector), but the same observation and key must
give the same matches.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from vortexnav.nav.types import Matches, Observation


@runtime_checkable
class FrontEnd(Protocol):
    """Matches the current image with a key image."""

    name: str

    def match(self, observation: Observation, key) -> Matches:
        """The matched pairs between ``observation`` and ``key`` (a ``KeyImage``)."""
        ...


class IdentityFrontEnd:
    """The paper's ideal matching: features carry identities, and the matched set is the
    intersection of the identities seen in both images (pixel noise, if any, is the
    platform's)."""

    name = "ideal"

    def match(self, observation: Observation, key) -> Matches:
        feats = observation.features
        if feats is None:
            raise ValueError("the ideal front-end needs an observation with features")
        common, i_cur, i_key = np.intersect1d(
            np.asarray(feats.ids), np.asarray(key.ids), assume_unique=True, return_indices=True
        )
        return Matches(
            ids=common,
            uv_px=np.asarray(feats.uv, dtype=float)[i_cur],
            key_uv_px=np.asarray(key.uv_px, dtype=float)[i_key],
            XY=np.asarray(feats.XY, dtype=float)[i_cur],
            key_XY=np.asarray(key.XY, dtype=float)[i_key],
        )
