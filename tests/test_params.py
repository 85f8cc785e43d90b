import math

import pytest

from vortexnav import ParameterError, Params, VortexnavError
from vortexnav.params import parse_overrides


def test_paper_defaults():
    p = Params()
    assert (p.K, p.beta, p.lambda1, p.lambda2, p.z, p.delta, p.v_hat, p.tau_px) == (
        5,
        0.45,
        3.0,
        1.0,
        5.0,
        0.7,
        2.0,
        10.0,
    )


@pytest.mark.parametrize(
    "change",
    [
        dict(beta=0.0),
        dict(beta=-1),
        dict(lambda1=-3),
        dict(lambda2=0),
        dict(z=0.35),
        dict(z=0.2),
        dict(K=0),
        dict(K=2.5),
        dict(tau_px=math.nan),
        dict(v_hat=math.inf),
        dict(delta=-0.1),
        dict(cell_size=0),
    ],
)
def test_invalid_rejected(change):
    with pytest.raises(ParameterError):
        Params().replace(**change)


def test_theorem1_guard_message():
    with pytest.raises(VortexnavError, match="Theorem 1"):
        Params(z=0.3, delta=0.7)
    assert Params(z=0.36, delta=0.7).z == 0.36


def test_overrides_parse_and_reject_unknown():
    p = Params().with_overrides(parse_overrides(["beta=0.3", "K=4"]))
    assert p.beta == 0.3 and p.K == 4 and isinstance(p.K, int)
    with pytest.raises(ParameterError, match="unknown parameter 'bta'"):
        Params().with_overrides({"bta": "1"})
    with pytest.raises(ParameterError, match="not a number"):
        Params().with_overrides({"beta": "abc"})
    with pytest.raises(ParameterError):
        Params().with_overrides({"beta": "nan"})
    with pytest.raises(ParameterError):
        parse_overrides(["beta"])
    assert isinstance(ParameterError("x"), ValueError)
