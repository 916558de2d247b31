"""The iterated EKF: the EKF's code with a Gauss-Newton measurement update, and the fixed-lag
smoother at lag 0 up to what differs by construction (see slamedu/estimators/iekf.py)."""
import numpy as np
import pytest
from linear_world import linear_world

import slamedu as se


@pytest.fixture(scope="module")
def circuit():
    world = se.scenarios.circuit(80, 10, seed=1)
    return world, se.simulate(world, seed=1)


def test_on_a_linear_model_iterating_changes_nothing():
    """h is linear: every iterate is the first, and the update is the Kalman filter's (the EKF's)."""
    model, data = linear_world(n_steps=9, n_landmarks=3, seed=2)
    ekf = se.EKFSLAM(model, progress=False).run(data)
    iekf = se.IteratedEKF(model, iterations=4, progress=False).run(data)
    np.testing.assert_allclose(iekf.poses, ekf.poses, atol=1e-9)
    np.testing.assert_allclose(iekf.pose_covs, ekf.pose_covs, atol=1e-9)
    np.testing.assert_allclose(iekf.landmark_covs, ekf.landmark_covs, atol=1e-9)
    assert iekf.info["update_iterations"].max() <= 2  # the second iterate does not move: stop


@pytest.mark.parametrize("prior_std, atol", [(1e2, None), (1e4, 1e-5)])
def test_converged_iterated_ekf_is_the_fixed_lag_smoother_at_lag_zero(prior_std, atol, circuit):
    """With the iterations converged, the only difference left is the landmark prior, which the EKF
    leaves out when it places a landmark: it vanishes as the prior widens."""
    world, data = circuit
    model = world.model().replace(landmark_prior_std=prior_std)
    iekf = se.IteratedEKF(model, iterations=30, tolerance=1e-13, progress=False).run(data)
    lag0 = se.FixedLagSmoother(model, lag=0, iterations=30, tolerance=1e-15, progress=False).run(data)
    assert lag0.info["step_converged"].all()
    gap = max(np.abs(iekf.poses - lag0.poses).max(), np.abs(iekf.pose_covs - lag0.pose_covs).max(),
              np.abs(iekf.landmarks - lag0.landmarks).max())
    if atol is None:  # the default-width prior: a visible gap, a hundred times the wide prior's
        assert gap > 1e-4
    else:
        assert gap < atol


def test_iterations_move_the_update_away_from_the_ekf(circuit):
    world, data = circuit
    model = world.model()
    ekf = se.EKFSLAM(model, progress=False).run(data)
    iekf = se.IteratedEKF(model, iterations=5, progress=False).run(data)
    assert iekf.info["update_iterations"].max() > 1
    assert np.abs(iekf.poses[:, :2] - ekf.poses[:, :2]).max() > 1e-3
    assert se.metrics.summary(iekf, data)["pose_rmse"] < se.metrics.dead_reckoning_summary(data)["pose_rmse"]
    assert iekf.method == "iterated EKF" and iekf.kind == "filter"


def test_gating_rejects_on_the_predicted_nis(circuit):
    world, data = circuit
    est = se.IteratedEKF(world.model(), gating=0.5, progress=False).run(data)
    assert est.info["n_gated"] > 0 and est.info["n_updates"] > 0
    assert np.all(est.info["nis"][est.info["gated"]] > est.info["gate_threshold"])


@pytest.mark.parametrize("options, error, match", [
    (dict(iterations=0), ValueError, "iterations"),
    (dict(iterations=2.0), TypeError, "iterations"),
    (dict(tolerance=-1.0), ValueError, "tolerance"),
])
def test_bad_options_name_the_field(options, error, match, circuit):
    world, _ = circuit
    with pytest.raises(error, match=match):
        se.IteratedEKF(world.model(), **options)
