"""The fixed-lag smoother is exact where it should be: Kalman filter, fixed-lag and RTS on a
linear-Gaussian world, the batch MAP for a lag longer than the run, and its marginalisation is
the Schur complement of the full information matrix."""
import numpy as np
import pytest
from linear_world import exact_posterior, linear_world

import slamedu as se
from slamedu.estimators.smoothers.window import schur_complement


@pytest.fixture(scope="module")
def linear():
    return linear_world(n_steps=9, n_landmarks=3, seed=2, unobserved=1)


@pytest.fixture(scope="module")
def linear_truth(linear):
    """``posteriors[n]``: the exact (mean, cov) given the first n steps' data."""
    model, data = linear
    return {n: exact_posterior(model, data.truncate(n)) for n in range(1, data.n_steps + 1)}


def pose_block(mean, cov, t):
    rows = slice(3 * t, 3 * t + 3)
    return mean[rows], cov[rows, rows]


@pytest.mark.parametrize("lag", [0, 1, 3, 20])
def test_linear_world_online_is_the_kalman_filter_and_lagged_the_fixed_lag_smoother(lag, linear, linear_truth):
    model, data = linear
    T = data.n_steps
    est = se.FixedLagSmoother(model, lag=lag, progress=False).run(data)
    assert est.kind == "filter" and est.info["step_converged"].all() and est.info["converged"]
    for t in range(T):
        mean, cov = pose_block(*linear_truth[t + 1], t)  # p(s_t | data up to t): the Kalman filter
        np.testing.assert_allclose(est.poses[t], mean, atol=1e-9)
        np.testing.assert_allclose(est.pose_covs[t], cov, atol=1e-9)
        mean, cov = pose_block(*linear_truth[min(t + lag, T - 1) + 1], t)  # p(s_t | data up to t + L)
        np.testing.assert_allclose(est.posterior.lagged_poses[t], mean, atol=1e-9)
        np.testing.assert_allclose(est.posterior.lagged_pose_covs[t], cov, atol=1e-9)
    # the map given all the data, whatever the lag (landmarks never leave the window)
    mean, cov = linear_truth[T]
    M = data.n_landmarks
    np.testing.assert_allclose(est.landmarks, mean[3 * T:].reshape(M, 2), atol=1e-9)
    for j in range(M):
        rows = slice(3 * T + 2 * j, 3 * T + 2 * j + 2)
        np.testing.assert_allclose(est.landmark_covs[j], cov[rows, rows], atol=1e-9)


def test_linear_world_lag_past_the_run_is_the_rts_smoother(linear, linear_truth):
    model, data = linear
    T = data.n_steps
    est = se.FixedLagSmoother(model, lag=T, progress=False).run(data)
    final = est.posterior.final
    np.testing.assert_array_equal(final.steps, np.arange(T))
    mean, cov = linear_truth[T]
    order = np.concatenate([np.arange(3 * T), (3 * T + 2 * final.landmark_ids[:, None] + np.arange(2)).ravel()])
    np.testing.assert_allclose(final.mean, mean[order], atol=1e-9)
    np.testing.assert_allclose(final.covariance(), cov[np.ix_(order, order)], atol=1e-9)
    np.testing.assert_allclose(est.posterior.lagged_poses, mean[:3 * T].reshape(T, 3), atol=1e-9)


def test_linear_world_first_estimate_jacobians_change_nothing(linear):
    """A linear model's Jacobians are the same everywhere: FEJ cannot matter."""
    model, data = linear
    plain = se.FixedLagSmoother(model, lag=2, progress=False).run(data)
    fej = se.FixedLagSmoother(model, lag=2, fej=True, progress=False).run(data)
    np.testing.assert_allclose(fej.poses, plain.poses, atol=1e-10)
    np.testing.assert_allclose(fej.pose_covs, plain.pose_covs, atol=1e-10)


@pytest.mark.parametrize("t", [4, 8])
def test_the_window_is_the_schur_complement_of_the_full_information(t, linear):
    """The window's information at step t (the marginalisation prior plus the window's factors)
    equals the full information of the data up to t with the older poses eliminated densely."""
    model, data = linear
    lag = 2
    est = se.FixedLagSmoother(model, lag=lag, record_window_at=[t], progress=False).run(data)
    window = est.info["window_at"][t]
    np.testing.assert_array_equal(window.steps, np.arange(t - lag, t + 1))
    truncated = data.truncate(t + 1)
    graph = se.FactorGraph(model, truncated)
    full = graph.information(graph.initial_guess()).toarray()  # linear: the same at every x
    seen = window.landmark_ids
    unseen = np.setdiff1d(np.arange(data.n_landmarks), seen)
    keep = np.concatenate([graph.pose_index(window.steps).ravel(), graph.landmark_index(seen).ravel()])
    eliminate = np.concatenate([graph.pose_index(np.arange(t - lag)).ravel(), graph.landmark_index(unseen).ravel()])
    reduced, _, kept = schur_complement(full, np.zeros(len(full)), eliminate)
    position = {index: i for i, index in enumerate(kept)}
    where = [position[index] for index in keep]
    np.testing.assert_allclose(window.information, reduced[np.ix_(where, where)], atol=1e-8)
    # fill-in: the prior couples every landmark the eliminated poses saw; the full matrix does not
    landmark_rows = 3 * (lag + 1) + np.arange(2 * len(seen))
    assert np.count_nonzero(np.abs(window.information[np.ix_(landmark_rows, landmark_rows)]) > 1e-12) > \
        np.count_nonzero(np.abs(full[np.ix_(graph.landmark_index(seen).ravel(), graph.landmark_index(seen).ravel())]) > 1e-12)


def test_schur_complement_is_the_inverse_of_the_marginal_covariance():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(7, 7))
    information = a @ a.T + 7 * np.eye(7)
    gradient = rng.normal(size=7)
    reduced, reduced_gradient, keep = schur_complement(information, gradient, [1, 4])
    np.testing.assert_array_equal(keep, [0, 2, 3, 5, 6])
    cov = np.linalg.inv(information)
    np.testing.assert_allclose(reduced, np.linalg.inv(cov[np.ix_(keep, keep)]), atol=1e-10)
    # the marginal's mean: -H^{-1} g restricted to keep equals -H'^{-1} g'
    np.testing.assert_allclose(-np.linalg.solve(reduced, reduced_gradient), (-cov @ gradient)[keep], atol=1e-10)


@pytest.fixture(scope="module")
def circuit():
    world = se.scenarios.circuit(60, 8, seed=3)
    return world.model(), se.simulate(world, seed=3)


def test_a_lag_past_the_run_is_the_gauss_newton_smoother(circuit):
    model, data = circuit
    T = data.n_steps
    est = se.FixedLagSmoother(model, lag=T, iterations=30, tolerance=1e-12, progress=False).run(data)
    gn = se.GaussNewtonSmoother(model, tolerance=1e-14, progress=False).run(data)
    assert gn.info["converged"] and est.info["step_converged"][-1]
    lagged = est.posterior.lagged_poses
    np.testing.assert_allclose(lagged[:, :2], gn.poses[:, :2], atol=1e-6)
    np.testing.assert_allclose(se.wrap_angle(lagged[:, 2] - gn.poses[:, 2]), 0, atol=1e-6)
    np.testing.assert_allclose(est.landmarks, gn.landmarks, atol=1e-6)
    np.testing.assert_allclose(est.posterior.lagged_pose_covs, gn.pose_covs, atol=1e-6)
    np.testing.assert_allclose(est.landmark_covs, gn.landmark_covs, atol=1e-6)
    # the online estimate of the last pose is the smoothed one; earlier ones are filtered
    np.testing.assert_allclose(est.poses[-1], lagged[-1], atol=1e-9)
    assert np.abs(est.poses[: T // 2, :2] - gn.poses[: T // 2, :2]).max() > 1e-3


def test_first_estimate_jacobians_change_a_nonlinear_run(circuit):
    model, data = circuit
    plain = se.FixedLagSmoother(model, lag=3, progress=False).run(data)
    fej = se.FixedLagSmoother(model, lag=3, fej=True, progress=False).run(data)
    assert np.abs(fej.pose_covs - plain.pose_covs).max() > 1e-6
    # the same data, only the Jacobians differ: both land near each other
    assert np.abs(fej.poses[:, :2] - plain.poses[:, :2]).max() < 0.5


def test_window_lookups_and_info(circuit):
    model, data = circuit
    est = se.FixedLagSmoother(model, lag=4, record_window_at=[-1], progress=False).run(data)
    final = est.posterior.final
    assert list(est.info["window_at"]) == [data.n_steps - 1]
    np.testing.assert_array_equal(final.steps, np.arange(data.n_steps - 5, data.n_steps))
    np.testing.assert_allclose(final.mean[final.pose_index(data.n_steps - 1)], est.poses[-1], atol=1e-9)
    j = int(final.landmark_ids[0])
    np.testing.assert_allclose(final.mean[final.landmark_index(j)], est.landmarks[j])
    with pytest.raises(ValueError, match="step"):
        final.pose_index(0)
    assert est.info["step_iterations"].shape == (data.n_steps,) and est.info["max_window"] == 3 * 5 + 2 * len(final.landmark_ids)
    assert est.method == "fixed-lag smoother (L=4)"


@pytest.mark.parametrize("options, error, match", [
    (dict(lag=-1), ValueError, "lag"),
    (dict(lag=1.5), TypeError, "lag"),
    (dict(iterations=0), ValueError, "iterations"),
    (dict(tolerance=0), ValueError, "tolerance"),
    (dict(fej="yes"), TypeError, "fej"),
    (dict(record_window_at="end"), TypeError, "record_window_at"),
])
def test_bad_options_name_the_field(options, error, match, linear):
    model, _ = linear
    with pytest.raises(error, match=match):
        se.FixedLagSmoother(model, **options)


def test_record_window_outside_the_run(linear):
    model, data = linear
    with pytest.raises(ValueError, match="record_window_at"):
        se.FixedLagSmoother(model, record_window_at=[data.n_steps], progress=False).run(data)


def dense_fixed_lag(model, data, lag, fej=False, sweeps=40):
    """A reference fixed-lag smoother written the direct way, as the package first did it: Gauss-Newton on the
    whole window (its poses and *every* landmark seen so far, each landmark prior a factor), and the
    marginalisation prior kept dense in information form, the Schur complement of the linearised factors
    that touch the pose leaving the window. ``(online poses, online covs, lagged poses, final landmarks)``."""
    motion, sensor = model.motion, model.sensor
    w_motion, w_obs, w_prior = (np.linalg.inv(np.linalg.cholesky(c))
                                for c in (model.motion_noise, model.obs_noise, model.landmark_prior_cov))
    n_steps, offsets = data.n_steps, data.obs_offsets
    poses, landmarks, slots = np.empty((0, 3)), np.empty((0, 2)), {}
    first, prior = 0, None  # prior: (H, g, point) on [oldest pose, landmarks by slot]
    fej_pose, fej_landmarks, in_prior = None, {}, set()
    online, online_covs, lagged = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3)), np.empty((n_steps, 3))

    def linearised(motion_steps, obs_rows, landmark_priors=True):
        """Whitened residuals and their dense Jacobian over [window poses, landmarks], with the prior's (H, g)."""
        n_poses, n = len(poses), 3 * len(poses) + 2 * len(landmarks)
        jac_poses, jac_landmarks = poses.copy(), landmarks.copy()
        if fej and prior is not None:  # the prior's variables at their first estimates
            jac_poses[0] = fej_pose
            for s in in_prior:
                jac_landmarks[s] = fej_landmarks[s]
        rows, residuals = [], []
        for step in motion_steps:
            i = step - first
            row = np.zeros((3, n))
            row[:, 3 * i:3 * i + 3] = w_motion
            before = data.start_pose if step == 0 else poses[i - 1]
            if step > 0:
                row[:, 3 * i - 3:3 * i] = -w_motion @ motion.jacobian_state(jac_poses[i - 1], data.controls[step])
            residuals.append(w_motion @ motion.residual(poses[i], motion.f(before, data.controls[step])))
            rows.append(row)
        for k in obs_rows:
            i, s = data.obs_step[k] - first, slots[data.obs_landmark[k]]
            row = np.zeros((2, n))
            h_pose, h_landmark = sensor.jacobians(jac_poses[i], jac_landmarks[s])
            row[:, 3 * i:3 * i + 3] = -w_obs @ h_pose
            row[:, 3 * n_poses + 2 * s:3 * n_poses + 2 * s + 2] = -w_obs @ h_landmark
            residuals.append(w_obs @ sensor.residual(data.obs_z[k], sensor.h(poses[i], landmarks[s])))
            rows.append(row)
        if landmark_priors:
            for s in range(len(landmarks)):
                row = np.zeros((2, n))
                row[:, 3 * n_poses + 2 * s:3 * n_poses + 2 * s + 2] = w_prior
                residuals.append(w_prior @ (landmarks[s] - model.landmark_prior_mean))
                rows.append(row)
        jacobian, residual = np.vstack(rows), np.concatenate(residuals)
        information, gradient, cost = jacobian.T @ jacobian, jacobian.T @ residual, 0.5 * residual @ residual
        if prior is not None:
            prior_h, prior_g, point = prior
            k = len(point)  # landmarks first seen after the prior was formed have no rows in it
            where = np.concatenate([np.arange(3), 3 * n_poses + np.arange(k - 3)])
            offset = np.concatenate([poses[0], landmarks.ravel()])[:k] - point
            offset[2] = se.wrap_angle(offset[2])
            information[np.ix_(where, where)] += prior_h
            gradient[where] += prior_g + prior_h @ offset
            cost += 0.5 * offset @ prior_h @ offset + prior_g @ offset
        return information, gradient, cost

    def window_factors():
        motion_steps = range(first if prior is None else first + 1, first + len(poses))
        return linearised(motion_steps, range(offsets[first], offsets[first + len(poses)]))

    for t in range(n_steps):
        previous = poses[-1] if len(poses) else data.start_pose
        poses = np.vstack([poses, motion.f(previous, data.controls[t])])
        if len(poses) > lag + 1:  # marginalise the oldest pose: the Schur complement of its factors
            lagged[first] = poses[0]
            rows = range(offsets[first], offsets[first + 1])
            information, gradient, _ = linearised([first, first + 1] if prior is None else [first + 1], rows,
                                                  landmark_priors=False)
            reduced, reduced_gradient, _ = schur_complement(information, gradient, np.arange(3))
            keep = np.concatenate([np.arange(3), 3 * (len(poses) - 1) + np.arange(2 * len(landmarks))])
            prior = (reduced[np.ix_(keep, keep)], reduced_gradient[keep],
                     np.concatenate([poses[1], landmarks.ravel()]))
            for k in rows:
                s = slots[data.obs_landmark[k]]
                if s not in in_prior:
                    in_prior.add(s)
                    fej_landmarks[s] = landmarks[s].copy()
            fej_pose, poses, first = poses[1].copy(), poses[1:], first + 1
        for j, z in zip(*data.observations_at(t)):
            if j not in slots:
                slots[j] = len(landmarks)
                landmarks = np.vstack([landmarks, sensor.inverse(poses[-1], z)])
        information, gradient, cost = window_factors()
        for _ in range(sweeps):  # Gauss-Newton, a step that raises the cost halved (as the smoother does)
            step, start = -np.linalg.solve(information, gradient), (poses, landmarks)
            for _ in range(11):
                poses = start[0] + step[:3 * len(poses)].reshape(-1, 3)
                poses[:, 2] = se.wrap_angle(poses[:, 2])
                landmarks = start[1] + step[3 * len(poses):].reshape(-1, 2)
                trial = window_factors()
                if trial[2] <= cost:
                    break
                step = 0.5 * step
            else:  # no decrease along the step: at the minimum to rounding
                poses, landmarks = start
                break
            information, gradient, cost = trial
            if np.abs(step).max() < 1e-12:
                break
        information, _, _ = window_factors()
        last = slice(3 * len(poses) - 3, 3 * len(poses))
        online[t], online_covs[t] = poses[-1], np.linalg.inv(information)[last, last]
    lagged[first:] = poses
    final = np.tile(model.landmark_prior_mean, (data.n_landmarks, 1))
    for j, s in slots.items():
        final[j] = landmarks[s]
    return online, online_covs, lagged, final


@pytest.mark.parametrize("lag, fej", [(0, False), (3, False), (3, True)])
def test_the_active_set_solve_is_the_dense_window_solve(lag, fej, circuit):
    """Gauss-Newton over the active variables with the prior in moment form (the passive landmarks at their
    conditional mean) gives what Gauss-Newton over the whole window with a dense information prior does, on a
    nonlinear world, with and without FEJ: the same estimates up to where each stops iterating (the two
    linearise the factors they marginalise a converged step apart)."""
    model, data = circuit
    est = se.FixedLagSmoother(model, lag=lag, fej=fej, iterations=40, tolerance=1e-14, progress=False).run(data)
    online, online_covs, lagged, final = dense_fixed_lag(model, data, lag, fej=fej)
    assert est.info["max_active"] < est.info["max_window"]  # some landmarks were passive
    np.testing.assert_allclose(est.poses[:, :2], online[:, :2], atol=1e-6)
    np.testing.assert_allclose(se.wrap_angle(est.poses[:, 2] - online[:, 2]), 0, atol=1e-6)
    np.testing.assert_allclose(est.pose_covs, online_covs, atol=1e-7)
    np.testing.assert_allclose(est.posterior.lagged_poses[:, :2], lagged[:, :2], atol=1e-6)
    np.testing.assert_allclose(est.landmarks, final, atol=1e-6)


def test_a_run_keeps_only_the_last_windows_alive(circuit, monkeypatch):
    """Each window starts from its predecessor's factors; the chain is cut behind it, so a long run
    does not hold every window it built (4,430 of them held 130 MB on mrclam6:2)."""
    import weakref

    from slamedu.estimators.smoothers import fixed_lag

    model, data = circuit
    live, most = [], [0]

    class CountedWindow(fixed_lag.Window):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            live.append(weakref.ref(self))
            most[0] = max(most[0], sum(ref() is not None for ref in live))

    monkeypatch.setattr(fixed_lag, "Window", CountedWindow)
    se.FixedLagSmoother(model, lag=5, progress=False).run(data)
    assert len(live) == data.n_steps
    assert most[0] <= 3  # without the cut, every window built so far (60 here)
