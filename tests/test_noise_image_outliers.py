"""Gross outliers among an image front-end's checked pairs (``NoiseSpec.outlier_fraction`` with
an image database): a seeded fraction of the current points replaced, the rest untouched, drawn
once per observation and key image, the ideal features left alone, and a short rendered ORB
replay seeded and recorded (level 0: the front-end is not wrapped at all)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vortexnav.nav.noise import NoiseSpec, NoisyPlatform, OutlierFrontEnd, noisy_matches
from vortexnav.nav.types import Intrinsics, Matches
from vortexnav.pipeline.replay import ReplayOptions, wrap_frontend, wrap_platform

CAM = Intrinsics(320, 240, 200.0, 200.0, 159.5, 119.5)


def _matches(rng, n: int) -> Matches:
    uv = rng.uniform((0, 0), (319, 239), (n, 2))
    kuv = uv + rng.normal(0.0, 5.0, (n, 2))
    return Matches(
        ids=np.arange(n),
        uv_px=uv,
        key_uv_px=kuv,
        XY=CAM.normalized(uv),
        key_XY=CAM.normalized(kuv),
        info={"n_inliers": n},
        track_ids=np.arange(n) % 7,
    )


@pytest.mark.parametrize("seed", range(5))
def test_a_seeded_fraction_of_current_points_is_replaced(seed):
    m = _matches(np.random.default_rng(100 + seed), 4000)
    out = noisy_matches(m, 0.2, np.random.default_rng(seed), CAM)
    moved = np.any(out.uv_px != m.uv_px, axis=1)
    assert abs(moved.mean() - 0.2) < 0.03
    assert np.array_equal(out.uv_px[~moved], m.uv_px[~moved])  # the rest bit-identical
    assert np.array_equal(out.XY[~moved], m.XY[~moved])
    assert np.all((out.uv_px >= 0) & (out.uv_px <= [319, 239]))  # uniform in the image
    assert np.allclose(out.XY, CAM.normalized(out.uv_px))
    for name in ("ids", "key_uv_px", "key_XY", "track_ids"):  # the key side and ids kept
        assert np.array_equal(getattr(out, name), getattr(m, name))
    assert out.info == m.info
    again = noisy_matches(m, 0.2, np.random.default_rng(seed), CAM)
    assert np.array_equal(again.uv_px, out.uv_px) and np.array_equal(again.XY, out.XY)
    assert noisy_matches(m, 0.0, np.random.default_rng(seed), CAM) is m


class _Counting:
    """A stand-in image front-end: the same matches for every call, counted."""

    name = "orb"
    intrinsics = CAM

    def __init__(self, n: int) -> None:
        self.calls = 0
        self.m = _matches(np.random.default_rng(0), n)

    def match(self, observation, key):
        self.calls += 1
        return self.m


class _Key:
    def __init__(self, index: int) -> None:
        self.index = index


def test_outliers_drawn_once_per_observation_and_key():
    inner = _Counting(500)
    fe = OutlierFrontEnd(inner, 0.3, np.random.default_rng(1), CAM)
    assert fe.name == "orb" and fe.intrinsics is CAM
    obs_a, obs_b = object(), object()
    first = fe.match(obs_a, _Key(3))
    assert fe.match(obs_a, _Key(3)) is first and inner.calls == 1  # same observation and key
    other_key = fe.match(obs_a, _Key(4))
    assert inner.calls == 2 and not np.array_equal(other_key.uv_px, first.uv_px)
    later = fe.match(obs_b, _Key(3))  # a new observation: a new draw
    assert inner.calls == 3 and not np.array_equal(later.uv_px, first.uv_px)


def test_outliers_go_to_the_image_pairs_not_the_ideal_features():
    bare, rng = _Counting(1), np.random.default_rng(0)
    opts = ReplayOptions(noise=NoiseSpec(outlier_fraction=0.1))
    assert wrap_platform(bare, opts, rng, 3.0, image_matches=True) is bare  # nothing else on
    assert isinstance(wrap_platform(bare, opts, rng, 3.0), NoisyPlatform)  # ideal matching
    both = ReplayOptions(noise=NoiseSpec(outlier_fraction=0.1, scan_drop=0.5))
    noisy = wrap_platform(bare, both, rng, 3.0, image_matches=True)
    assert noisy.spec == NoiseSpec(scan_drop=0.5)
    assert isinstance(wrap_frontend(bare, opts, rng), OutlierFrontEnd)
    for o in (ReplayOptions(), ReplayOptions(noise=NoiseSpec(scan_drop=0.5))):
        assert wrap_frontend(bare, o, rng) is bare  # level 0: not wrapped


@pytest.mark.slow
def test_rendered_orb_replay_with_outliers_is_seeded(orb_db, small_teach, tmp_path):
    """Three 1.5 s replays of the small textured world: two with 20 % outliers and the same
    seed give the same /control (but the wall-clock ``match_ms``), which differs from the
    clean run's; the metadata records the level."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import replay

    scn = tmp_path / "small.toml"
    world = (small_teach.parent / "small.toml").as_posix()
    scn.write_text(f'name = "small"\ndescription = "no obstacle"\nworld = "{world}"\n')
    noise = NoiseSpec(outlier_fraction=0.2)
    frames = []
    for name, spec in (("a", noise), ("b", noise), ("clean", None)):
        opts = ReplayOptions(max_time_s=1.5, noise=spec, seed=4)
        replay(orb_db.path, scn, tmp_path / f"{name}.mcap", options=opts, progress=False)
        rec = Recording.open(tmp_path / f"{name}.mcap")
        frames.append((rec.metadata["vortexnav"], rec.control_frame().drop(columns="match_ms")))
    (ma, a), (_, b), (mc, clean) = frames
    assert json.loads(ma["noise"]) == {"outlier_fraction": 0.2} and "noise" not in mc
    assert a.equals(b)
    assert (a["n_inliers"] == clean["n_inliers"]).iloc[0]  # the same checked pairs at first
    assert not np.allclose(a["e_px"], clean["e_px"])  # but not the same points
