from vortexnav.core import KeySwitch


def test_switch_when_below_tau_and_rising():
    s = KeySwitch(0, 3, 10.0)
    for e in (30, 20, 12, 8, 6):
        s = s.update(e)
        assert s.index == 0
    s = s.update(7)  # rises after a minimum of 6 < 10
    assert s.index == 1 and s.last_e_px is None


def test_no_switch_while_above_tau():
    s = KeySwitch(0, 3, 10.0)
    for e in (30, 20, 12, 15, 25, 11, 40):
        s = s.update(e)
    assert s.index == 0


def test_last_key_sets_done_and_stays():
    s = KeySwitch(1, 2, 10.0).update(5).update(6)
    assert s.done and s.index == 1
    assert s.update(1).done


def test_lost_features_reset_history():
    s = KeySwitch(0, 3, 10.0).update(5).update(None).update(6)
    assert s.index == 0


def test_rise_judged_on_the_common_feature_set():
    """A feature entering the view raises the raw mean e; on the features seen at both steps
    the error still falls, so the key image is not reached yet."""
    import numpy as np

    from vortexnav.core.matching import matched_distances, rises

    key_ids, key_uv = np.array([1, 2, 3]), np.array([[10.0, 0], [20, 0], [30, 0]])
    prev = matched_distances(np.array([1, 2]), np.array([[12.0, 0], [22, 0]]), key_ids, key_uv)
    now = matched_distances(
        np.array([1, 2, 3]), np.array([[11.0, 0], [21, 0], [50, 0]]), key_ids, key_uv
    )
    assert np.mean(now[1]) > np.mean(prev[1])  # the raw mean rises (2 -> 7.33 px) ...
    assert rises(prev, now) is False  # ... but not on features 1 and 2
    s = KeySwitch(0, 3, 10.0).update(float(np.mean(prev[1])))
    assert s.update(float(np.mean(now[1])), rises(prev, now)).index == 0
    assert s.update(float(np.mean(now[1]))).index == 1  # the raw rule would switch
    assert rises(None, now) is None
    assert (
        rises(prev, matched_distances(np.array([3]), np.array([[30.0, 0]]), key_ids, key_uv))
        is None
    )


def test_advance_skips_to_next_and_finishes_on_last():
    s = KeySwitch(0, 2, 10.0).update(30.0).advance()
    assert s.index == 1 and s.last_e_px is None and not s.done
    assert s.advance().done and s.advance().index == 1
