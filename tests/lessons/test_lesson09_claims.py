"""The claims lesson 9 (from filter to smoother) makes, computed on the lesson's own worlds."""
import dataclasses

import numpy as np
import pytest

import slamedu as se
from slamedu.exercises import lesson09

from slamedu.exercises.solutions import lesson09 as solution

LAGS = [0, 1, 2, 5, 10, 20, 50]  # and T


@pytest.fixture(scope="module")
def lesson_world():
    world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
    data = se.simulate(world, seed=2)
    model = world.model()
    ekf = se.EKFSLAM(model, progress=False).run(data)
    gauss_newton = se.GaussNewtonSmoother(model, tolerance=1e-12, progress=False).run(data, initial=ekf)
    return world, data, model, ekf, gauss_newton


@pytest.fixture(scope="module")
def dial(lesson_world):
    _, data, model, _, _ = lesson_world
    rows = {}
    for lag in LAGS + [data.n_steps]:
        est = se.FixedLagSmoother(model, lag=lag, progress=False).run(data)
        lagged = dataclasses.replace(est, poses=est.posterior.lagged_poses, pose_covs=est.posterior.lagged_pose_covs)
        nees = se.metrics.pose_nees(est, data)
        lo, hi = se.metrics.chi2_band(3)
        rows[lag] = {"estimate": est, "online": se.metrics.summary(est, data)["pose_rmse"],
                     "lagged": se.metrics.summary(lagged, data)["pose_rmse"],
                     "in_band": np.mean((nees >= lo) & (nees <= hi)), "window": est.info["max_window"]}
    return rows


def test_lag_ten_lies_between_the_ekf_and_gauss_newton(lesson_world, dial):
    """Lesson 9: 'at L = 10 the online error lies between the EKF's and Gauss-Newton's'."""
    _, data, _, ekf, gauss_newton = lesson_world
    ekf_rmse = se.metrics.summary(ekf, data)["pose_rmse"]
    gn_rmse = se.metrics.summary(gauss_newton, data)["pose_rmse"]
    assert gn_rmse < dial[10]["online"] < ekf_rmse


def test_the_far_end_is_the_batch_smoother(lesson_world, dial):
    """Lesson 9: with L = T the smoothed path agrees with Gauss-Newton to the solver's tolerance
    (a fraction of a millimetre); its online estimate is still an online one."""
    _, data, _, _, gauss_newton = lesson_world
    far = dial[data.n_steps]["estimate"]
    assert np.abs(far.posterior.lagged_poses[:, :2] - gauss_newton.poses[:, :2]).max() < 1e-3
    assert abs(dial[data.n_steps]["lagged"] - se.metrics.summary(gauss_newton, data)["pose_rmse"]) < 1e-3
    assert dial[data.n_steps]["online"] > 1.2 * dial[data.n_steps]["lagged"]


def test_the_lagged_error_flattens_early_and_falls_again_past_a_lap(lesson_world, dial):
    """Lesson 9: the lagged error drops within the first few lags, then a plateau, then falls again
    only when the window is longer than a lap. Exercise 2: the curve flattens at L = 2; the
    reference prediction (how long a landmark stays in view) is on its neighbour."""
    world, data, _, _, gauss_newton = lesson_world
    lap = world.route.length / world.route.speed
    short = [lag for lag in LAGS if lag < lap]
    assert short == LAGS
    errors = [dial[lag]["lagged"] for lag in short]
    assert lesson09.flattening_lag(short, errors) == 2
    assert max(errors[2:]) < 1.15 * min(errors) < errors[0]  # the plateau, below lag 0
    assert dial[data.n_steps]["lagged"] < 0.8 * min(errors)  # a window that spans the loops
    assert lesson09.check_flattening_prediction(solution.predicted_flattening_lag(data, short), short, errors)


def test_the_online_estimate_is_consistent_at_every_lag(dial):
    """Lesson 9's table: the online NEES stays in the one-step band at most steps, for every lag."""
    for row in dial.values():
        assert row["in_band"] > 0.9


def test_the_window_grows_with_the_lag_and_holds_every_landmark(lesson_world, dial):
    _, data, _, _, _ = lesson_world
    seen = int(data.landmark_observed.sum())
    for lag, row in dial.items():
        assert row["window"] == 3 * (min(lag, data.n_steps - 1) + 1) + 2 * seen


def test_marginalisation_fills_the_landmark_block(lesson_world):
    """Lesson 9: the batch matrix's landmark block is nearly empty (diagonal), the window's dense."""
    _, data, model, _, _ = lesson_world
    step = 120
    est = se.FixedLagSmoother(model, lag=5, record_window_at=[step], progress=False).run(data)
    window = est.info["window_at"][step]
    upto = data.truncate(step + 1)
    graph = se.FactorGraph(model, upto)
    full = graph.information(graph.initial_guess()).toarray()
    rows = graph.landmark_index(window.landmark_ids).ravel()
    batch_block = full[np.ix_(rows, rows)]
    tail = 3 * len(window.steps)
    window_block = window.information[tail:, tail:]
    assert np.mean(np.abs(batch_block) > 1e-12) < 0.1
    assert np.mean(np.abs(window_block) > 1e-12) > 0.9
    # and the batch block is block-diagonal: no factor links two landmarks
    off = batch_block.copy()
    for k in range(len(window.landmark_ids)):
        off[2 * k:2 * k + 2, 2 * k:2 * k + 2] = 0
    assert not off.any()


@pytest.mark.slow
def test_first_estimate_jacobians_do_not_help_on_this_world():
    """Lesson 9 (fast-mode size, 4 runs): FEJ's average NEES is higher than without it at both lags,
    and it leaves the band at more steps (with the full mode's 12 runs too: 3.92 against 3.37 at
    L = 0, 3.82 against 3.45 at L = 5; in band 75% against 97%, 83% against 88%)."""
    world = se.scenarios.circuit(150, 20, seed=2, motion_std=(0.1, 0.1, 0.02))
    model, n_runs = world.model(), 4
    nees = {(lag, fej): [] for lag in (0, 5) for fej in (False, True)}
    for run in range(n_runs):
        data = se.simulate(world, seed=100 + run)
        for lag, fej in nees:
            nees[lag, fej].append(se.metrics.pose_nees(se.FixedLagSmoother(model, lag=lag, fej=fej, progress=False).run(data), data))
    lo, hi = se.metrics.chi2_band(3, n_runs)
    mean = {key: np.mean(values, axis=0) for key, values in nees.items()}
    inside = {key: np.mean((m >= lo) & (m <= hi)) for key, m in mean.items()}
    for lag in (0, 5):
        assert mean[lag, True].mean() > mean[lag, False].mean()
        assert inside[lag, True] < inside[lag, False]


def test_the_dial_on_the_recorded_run():
    """Lesson 9, MR.CLAM 6 robot 2, first 1000 steps: the lagged ATE falls with the lag, the online
    one changes little, and every estimate is in the NEES band at half of the steps or fewer."""
    recorded = se.datasets.mrclam(6, robot=2)
    data, model = recorded.data.truncate(1000), recorded.model()
    ekf = se.EKFSLAM(model, gating=None, progress=False).run(data)
    online, lagged, in_band = {}, {}, [se.metrics.summary(ekf, data)["nees_in_band"]]
    for lag in (0, 10, 50):
        est = se.FixedLagSmoother(model, lag=lag, progress=False).run(data)
        online[lag] = se.metrics.ate(est, data)
        smoothed = dataclasses.replace(est, poses=est.posterior.lagged_poses, pose_covs=est.posterior.lagged_pose_covs)
        lagged[lag] = se.metrics.ate(smoothed, data)
        in_band.append(se.metrics.summary(est, data)["nees_in_band"])
    assert lagged[0] > lagged[10] > lagged[50]
    assert max(online.values()) < 1.15 * min(online.values())
    assert max(online.values()) - min(online.values()) < lagged[0] - lagged[50]
    assert max(in_band) <= 0.6
