"""The association options EKF-SLAM, the fixed-lag smoother and the re-associating smoothers share
(slamedu.association.checked_options): each bad value raises naming its field, from every estimator."""
import pytest

import slamedu as se
from slamedu.association import LifeCycle, checked_options

BAD = [
    (dict(association="hungarian"), ValueError, "association"),
    (dict(association="jcbb", association_gate=1.0), ValueError, "association_gate"),
    (dict(association="jcbb", landmark_life={"confirm_after": 2}), TypeError, "landmark_life"),
    (dict(association="jcbb", drop_ambiguous="yes"), TypeError, "drop_ambiguous"),
]


@pytest.mark.parametrize("estimator", [se.EKFSLAM, se.FixedLagSmoother])
@pytest.mark.parametrize("options, error, field", BAD)
def test_every_estimator_names_the_bad_field(small_circuit, estimator, options, error, field):
    world, _ = small_circuit
    with pytest.raises(error, match=field):
        estimator(world.model(), **options)


@pytest.mark.parametrize("options, error, field", BAD[:3])
def test_the_smoothers_name_the_bad_field(small_circuit, options, error, field):
    world, _ = small_circuit
    with pytest.raises(error, match=field):
        se.GaussNewtonSmoother(world.model(), **options)


def test_good_options_come_back_checked():
    association, gate, life, drop = checked_options("jcbb", 0.95, None, False)
    assert (association, gate, drop) == ("jcbb", 0.95, False) and isinstance(life, LifeCycle)
