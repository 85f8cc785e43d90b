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
