import numpy as np

from vortexnav.core.matching import image_error


def test_identical_images_have_zero_error():
    rng = np.random.default_rng(0)
    ids = rng.permutation(50)[:20]
    uv = rng.uniform(0, 320, (20, 2))
    XY = (uv - 160) / 134
    r = image_error(ids, uv, XY, ids[::-1], uv[::-1], XY[::-1])
    assert r.n_matched == 20 and r.e_px == 0.0 and r.X == r.X_hat


def test_matches_by_identity_only():
    ids = np.array([1, 2, 3])
    uv = np.array([[10.0, 0], [20, 0], [30, 0]])
    key_ids = np.array([3, 4, 1])
    key_uv = np.array([[33.0, 4], [0, 0], [10, 0]])
    r = image_error(ids, uv, uv / 100, key_ids, key_uv, key_uv / 100)
    assert r.n_matched == 2
    assert np.isclose(r.e_px, (0 + 5) / 2)  # |(30,0)-(33,4)| = 5
    assert np.isclose(r.X, (0.1 + 0.3) / 2) and np.isclose(r.X_hat, (0.1 + 0.33) / 2)


def test_no_match():
    r = image_error(
        np.array([1]),
        np.zeros((1, 2)),
        np.zeros((1, 2)),
        np.array([2]),
        np.zeros((1, 2)),
        np.zeros((1, 2)),
    )
    assert r == (0.0, 0.0, 0.0, 0)
