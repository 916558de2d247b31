"""The iterated EKF: the EKF's code with a Gauss-Newton measurement update, and the fixed-lag
smoother at lag 0 up to what differs by construction (see slamedu/estimators/filters/iekf.py)."""
import numpy as np
import pytest
from linear_world import linear_world

import slamedu as se
from slamedu.estimators.filters import iekf
from slamedu.estimators.filters.ekf_updates import batch_innovation, batch_update


@pytest.fixture(scope="module")
def seed_world():
    """The seed world with the matched model, the draw ``make demo`` shows (simulation seed 0)."""
    world = se.scenarios.seed()
    return world.model(matched=True), se.simulate(world, seed=0)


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


def test_on_a_linear_model_one_iteration_is_the_ekf():
    """One Gauss-Newton step from the prediction is the Kalman update: no halving, the EKF's answer."""
    model, data = linear_world(n_steps=9, n_landmarks=3, seed=3)
    ekf = se.EKFSLAM(model, progress=False).run(data)
    iekf_run = se.IteratedEKF(model, iterations=1, progress=False).run(data)
    np.testing.assert_allclose(iekf_run.poses, ekf.poses, atol=1e-9)
    np.testing.assert_allclose(iekf_run.pose_covs, ekf.pose_covs, atol=1e-9)
    np.testing.assert_allclose(iekf_run.landmarks, ekf.landmarks, atol=1e-9)
    assert iekf_run.info["update_iterations"].max() == 1
    assert iekf_run.info["update_halvings"].sum() == 0


class _CostChecked(se.IteratedEKF):
    """The iterated EKF noting, for every update, the MAP cost at the prediction, at the EKF's
    mean and at its own answer, and the costs of the iterates it accepts, in order (every cost
    the update evaluates that does not rise above the last accepted; the others it rejects)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.costs, self.iterates, self.rejected = [], [], 0

    def _update(self, mean, cov, rows, data, nis, gated, record):
        prior, prior_cov = mean.copy(), cov.copy()
        accepted, watched = [], self

        class Watched(iekf._UpdateCost):
            def __call__(self, xa):
                cost, parts = super().__call__(xa)
                if not accepted or cost <= accepted[-1]:  # what the halving loop accepts: no rise
                    accepted.append(cost)
                else:
                    watched.rejected += 1
                return cost, parts

        original, iekf._UpdateCost = iekf._UpdateCost, Watched
        try:
            super()._update(mean, cov, rows, data, nis, gated, record)
        finally:
            iekf._UpdateCost = original
        if len(rows) == 0:
            return
        landmarks, zs = data.obs_landmark[rows], data.obs_z[rows]
        cost_of = iekf._UpdateCost(prior, prior_cov, landmarks, zs, self.model)
        ekf_mean, ekf_cov = prior.copy(), prior_cov.copy()
        y, s, cov_ht, _ = batch_innovation(ekf_mean, ekf_cov, landmarks, zs, self.model.sensor, self.model.obs_noise)
        batch_update(ekf_mean, ekf_cov, y.ravel(), s, cov_ht)
        self.costs.append([cost_of(x[cost_of.local])[0] for x in (prior, ekf_mean, mean)])
        self.iterates.append(accepted)


def test_every_accepted_step_lowers_the_update_cost(seed_world):
    """On the draw where the full Gauss-Newton step overshoots: the halvings happen, every accepted
    iterate's MAP cost is no higher than the one before, and each update ends at a cost no higher than
    the prediction's or the EKF's mean's (the last, converged step may move it by rounding only)."""
    model, data = seed_world
    checked = _CostChecked(model, gating=None, progress=False)
    est = checked.run(data)
    assert est.info["update_halvings"].sum() > 0 and checked.rejected > 0
    assert len(checked.costs) == len(est.info["update_iterations"])
    for accepted, taken in zip(checked.iterates, est.info["update_iterations"]):
        # the steps the update took are the evaluations that did not raise its cost (the last,
        # converged step is taken without one); a step taken uphill would break the count
        assert taken - 1 <= len(accepted) - 1 <= taken
    costs = np.array(checked.costs)  # (updates, 3): the prediction, the EKF's mean, the answer
    slack = 1e-8 * costs[:, 0] + 1e-12
    assert np.all(costs[:, 2] <= costs[:, 0] + slack)
    assert np.all(costs[:, 2] <= costs[:, 1] + slack)
    assert np.any(costs[:, 2] < 0.9 * costs[:, 1])  # and the iterations do lower it below the EKF's


def test_on_the_seed_world_the_iterated_ekf_is_no_worse_than_the_ekf(seed_world):
    """The table ``make demo`` prints: with the full step the 5-iteration update overshot (pose error
    3.95 m, NEES 60 against the EKF's 1.74 m and 4.0); with step control it is no worse."""
    model, data = seed_world
    ekf = se.metrics.summary(se.EKFSLAM(model, progress=False).run(data), data)
    iterated = se.metrics.summary(se.IteratedEKF(model, progress=False).run(data), data)
    assert iterated["pose_rmse"] <= 1.1 * ekf["pose_rmse"]
    assert iterated["nees"] <= 1.5 * ekf["nees"]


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
