"""Image error between the current image I and the desired key image I^ (Section IV-A).

With the paper's "ideal matching", features carry identities; the matched set is the
intersection of the identities seen in both images. The primary visual feature is the abscissa
X of the centroid of the matched points, and the image error e is the average distance, in
pixels, between the matched points of I and I^.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

_sum = np.add.reduce  # np.mean(a) is _sum(a, None) / len(a), bit for bit


class ImageError(NamedTuple):
    """X, X_hat: centroid abscissae of the matched points in I and I^ (normalized, x/z);
    e_px: mean distance between matched points [px]; n_matched: number of matched points.
    When nothing matches, X = X_hat = e_px = 0.0 and n_matched = 0."""

    X: float
    X_hat: float
    e_px: float
    n_matched: int


def image_error(
    ids: np.ndarray,
    uv_px: np.ndarray,
    XY: np.ndarray,
    key_ids: np.ndarray,
    key_uv_px: np.ndarray,
    key_XY: np.ndarray,
) -> ImageError:
    """Match two feature sets by identity and measure X, X^ and e.

    Args:
        ids: (n,) integer identities in the current image; uv_px: (n, 2) pixel coordinates;
            XY: (n, 2) normalized coordinates.
        key_ids, key_uv_px, key_XY: the same for the key image, shapes (m,), (m, 2), (m, 2).
    """
    ids = np.asarray(ids)
    key_ids = np.asarray(key_ids)
    common, i_cur, i_key = np.intersect1d(ids, key_ids, assume_unique=True, return_indices=True)
    if common.size == 0:
        return ImageError(0.0, 0.0, 0.0, 0)
    return pairs_error(
        np.asarray(uv_px, dtype=float)[i_cur],
        np.asarray(key_uv_px, dtype=float)[i_key],
        np.asarray(XY, dtype=float)[i_cur],
        np.asarray(key_XY, dtype=float)[i_key],
    )


def pairs_error(
    uv_px: np.ndarray, key_uv_px: np.ndarray, XY: np.ndarray, key_XY: np.ndarray
) -> ImageError:
    """X, X^ and e of n matched point pairs (row i of the current image matches row i of the
    key image), whatever matched them.

    Args:
        uv_px, key_uv_px: (n, 2) pixel coordinates in I and I^ [px].
        XY, key_XY: (n, 2) normalized coordinates in I and I^.
    """
    n = len(uv_px)
    if n == 0:
        return ImageError(0.0, 0.0, 0.0, 0)
    uv = np.asarray(uv_px, dtype=float)
    kuv = np.asarray(key_uv_px, dtype=float)
    # np.mean(a) is np.add.reduce(a) / n (the same bits, without the wrapper's bookkeeping)
    X = float(_sum(np.asarray(XY, dtype=float)[:, 0], None)) / n
    X_hat = float(_sum(np.asarray(key_XY, dtype=float)[:, 0], None)) / n
    e = float(_sum(np.hypot(uv[:, 0] - kuv[:, 0], uv[:, 1] - kuv[:, 1]), None)) / n
    return ImageError(X, X_hat, e, int(n))


def matched_distances(
    ids: np.ndarray, uv_px: np.ndarray, key_ids: np.ndarray, key_uv_px: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(common ids (n,), pixel distance of each between I and I^ (n,) [px]), ids sorted."""
    common, i_cur, i_key = np.intersect1d(
        np.asarray(ids), np.asarray(key_ids), assume_unique=True, return_indices=True
    )
    d = np.asarray(uv_px, dtype=float)[i_cur] - np.asarray(key_uv_px, dtype=float)[i_key]
    return common, np.hypot(d[:, 0], d[:, 1])


def rises(
    prev: tuple[np.ndarray, np.ndarray] | None, now: tuple[np.ndarray, np.ndarray]
) -> bool | None:
    """Whether the image error rises from ``prev`` to ``now`` (each from
    :func:`matched_distances` against the same key image), judged on the features present at
    both steps; None when they share no feature."""
    if prev is None:
        return None
    common, i_prev, i_now = np.intersect1d(prev[0], now[0], assume_unique=True, return_indices=True)
    if common.size == 0:
        return None
    return bool(np.mean(now[1][i_now]) > np.mean(prev[1][i_prev]))


def median_distance(uv_px: np.ndarray, key_uv_px: np.ndarray) -> float:
    """The median pixel distance of n matched pairs (row i of I with row i of I^) [px]; 0.0
    when nothing is matched. Robust to gross outliers up to half the pairs, unlike the mean e
    of :func:`pairs_error`."""
    d = np.asarray(uv_px, dtype=float).reshape(-1, 2) - np.asarray(key_uv_px, dtype=float).reshape(
        -1, 2
    )
    return float(np.median(np.hypot(d[:, 0], d[:, 1]))) if len(d) else 0.0


@functools.lru_cache(maxsize=256)
def _pairs_of(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(i (k,), j (k,)): every pair i < j of n points (``np.triu_indices``), made once per n."""
    i, j = np.triu_indices(n, 1)
    i.flags.writeable = j.flags.writeable = False
    return i, j


def image_expansion(uv_px: np.ndarray, key_uv_px: np.ndarray, min_px: float = 20.0) -> float | None:
    """How much larger the scene looks in the key image I^ than in I: the median over the pairs
    of matched points (i, j) of log(|u^_i - u^_j| / |u_i - u_j|) (dimensionless, a log scale).

    Positive while the robot is behind the key pose (it still has to approach the scene),
    about 0 at it, negative past it, whatever the robot's heading (a rotation about the vertical
    axis moves the points but hardly changes their spacing) and barely affected by a lateral
    offset. Pairs closer than ``min_px`` [px] in either image are left out (their ratio is
    mostly keypoint noise). None with fewer than 2 usable pairs.

    Args:
        uv_px, key_uv_px: (n, 2) matched pixel coordinates in I and I^ [px].
    """
    a = np.asarray(uv_px, dtype=float).reshape(-1, 2).T.copy()  # (2, n): rows u, v
    b = np.asarray(key_uv_px, dtype=float).reshape(-1, 2).T.copy()
    i, j = _pairs_of(a.shape[1])
    da = np.hypot(a[0, i] - a[0, j], a[1, i] - a[1, j])  # 1-D gathers: cheaper than rows
    db = np.hypot(b[0, i] - b[0, j], b[1, i] - b[1, j])
    ok = (da >= min_px) & (db >= min_px)
    if np.count_nonzero(ok) < 2:
        return None
    return float(np.median(np.log(db[ok] / da[ok])))


def median_change(
    prev: tuple[np.ndarray, np.ndarray] | None, now: tuple[np.ndarray, np.ndarray]
) -> float | None:
    """The median change of the pixel distance between I and I^ from ``prev`` to ``now`` [px]
    (each from :func:`matched_distances` against the same key image), over the features matched
    at both steps; None when they share no feature.

    Unlike the change of the mean e, it is not moved by a feature entering or leaving the
    matched set, nor by a gross outlier among fewer than half of the common features."""
    if prev is None:
        return None
    common, i_prev, i_now = np.intersect1d(prev[0], now[0], assume_unique=True, return_indices=True)
    if common.size == 0:
        return None
    return float(np.median(now[1][i_now] - prev[1][i_prev]))
