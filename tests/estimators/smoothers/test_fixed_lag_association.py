"""The fixed-lag smoother with unknown association: a first pass at the predicted pose against the window's
Gaussian (as EKF-SLAM), then re-association inside the window, each step without its own measurements,
re-solving while anything changes; on a circuit with clutter and missed detections."""
from dataclasses import replace

import numpy as np
import pytest

import slamedu as se
from slamedu import metrics
from slamedu.association import STRATEGIES
from slamedu.estimators import registry
from slamedu.estimators.smoothers.fixed_lag_association import downdated, leave_step_out, window_covariance, \
    window_inverse


@pytest.fixture(scope="module")
def world(clutter_circuit):
    # conftest's clutter circuit: the in-window re-association repairs two of EKF-SLAM's wrong pairings (step 229)
    return clutter_circuit


@pytest.fixture(scope="module")
def runs(world):
    model, data = world
    known = data.with_true_identities()
    return {"ekf": se.EKFSLAM(model, progress=False, association="jcbb").run(data),
            "known": se.FixedLagSmoother(model, progress=False).run(known),
            "jcbb": se.FixedLagSmoother(model, progress=False, association="jcbb").run(data),
            "nn": se.FixedLagSmoother(model, progress=False, association="nn").run(data)}


def first_pass(est):
    """The estimate with its first pass's associations (the same map)."""
    return replace(est, info=replace(est.info, association=est.info.start_association))


@pytest.mark.parametrize("strategy", ["jcbb", "nn"])
def test_it_associates_as_well_as_the_filter_and_tracks_the_known_run(world, runs, strategy):
    model, data = world
    ekf = metrics.association_scores(runs["ekf"], data)
    mine = metrics.association_scores(runs[strategy], data)
    assert mine["precision"] >= ekf["precision"] - 0.005 and mine["recall"] >= ekf["recall"] - 0.01
    assert mine["n_spurious"] <= ekf["n_spurious"]  # clutter does not grow the map
    # the online path within 10 % of the same smoother told the true association (measured 1.06x)
    assert metrics.ate(runs[strategy], data) <= 1.10 * metrics.ate(runs["known"], data.with_true_identities())


def test_the_window_repairs_wrong_pairings_of_the_first_pass(world, runs):
    model, data = world
    est = runs["jcbb"]
    assert est.info.association_changes.sum() > 0 and est.info.association_rounds > 0
    final, first = metrics.association_scores(est, data), metrics.association_scores(first_pass(est), data)
    assert final["precision"] > first["precision"]
    # measurement by measurement: first paired with the wrong landmark, then with the right one
    label = np.r_[metrics.matched_landmarks(est, data), -1]
    truth, before, after = data.true_association, est.info.start_association, est.info.association
    repaired = (before >= 0) & (label[before] != truth) & (after >= 0) & (label[after] == truth)
    broken = (before >= 0) & (label[before] == truth) & (after >= 0) & (label[after] != truth)
    assert repaired.sum() >= 2 and broken.sum() == 0


def test_the_record(world, runs):
    model, data = world
    est, info = runs["jcbb"], runs["jcbb"].info
    assert info.association.shape == info.start_association.shape == (data.n_obs,)
    assert info.association.max() == est.n_landmarks - 1 and info.association.min() == -1
    assert set(np.unique(info.association[info.association >= 0])) == set(range(est.n_landmarks))
    assert info.association_strategy == "jcbb" and info.association_changes.shape == (data.n_steps,)
    assert info.n_new_landmarks > est.n_landmarks and info.n_dropped_landmarks > 0  # clutter started and deleted
    assert info.association_converged and est.kind == "filter" and est.method == "fixed-lag smoother (L=10)"
    assert est.landmark_covs.shape == (est.n_landmarks, 2, 2)
    assert np.all(np.linalg.eigvalsh(est.landmark_covs) > 0)
    row = metrics.summary(est, data)  # the map is matched to the truth before its error is measured
    assert row["association_precision"] > 0.95 and np.isfinite(row["landmark_rmse"])
    assert runs["known"].info.get("association") is None  # known association: no association record
    assert "association='jcbb'" in repr(se.FixedLagSmoother(model, association="jcbb"))


def _last_state(smoother, data):
    """The run state of ``smoother`` on ``data`` after its last step (the run's internals: it is caught when
    the run forms its final window's Gaussian)."""
    from slamedu.estimators.smoothers import fixed_lag
    captured, original = {}, fixed_lag._RunState.window_gaussian

    def keep(self):
        captured["state"] = self
        return original(self)

    fixed_lag._RunState.window_gaussian = keep
    try:
        smoother.run(data)
    finally:
        fixed_lag._RunState.window_gaussian = original
    return captured["state"]


@pytest.mark.parametrize("strategy", ["known", "jcbb"])
def test_the_association_covariance_is_the_windows_gaussian(world, strategy):
    """window_covariance (active landmarks from the window's factor, passive ones through the prior) is the
    dense Gaussian of the whole window, pose and every landmark, at its last linearisation."""
    model, data = world
    run = data.with_true_identities() if strategy == "known" else data
    state = _last_state(se.FixedLagSmoother(model, lag=5, progress=False, association=strategy), run.truncate(65))
    window, full = state.window, state.window_gaussian().covariance()
    slots = np.flatnonzero(np.asarray(state.ids) >= 0)
    assert 0 < len(window.active) < len(slots)  # both kinds of landmark
    for i in (0, window.n_poses - 1):
        cov = window_covariance(window, state, window_inverse(window), i, slots)
        index = np.r_[3 * i + np.arange(3), (3 * window.n_poses + 2 * slots[:, None] + np.arange(2)).ravel()]
        np.testing.assert_allclose(cov, full[np.ix_(index, index)], rtol=1e-6, atol=1e-10)


def test_leaving_a_step_out(world):
    """The window's Gaussian without a step's measurements: no less uncertain anywhere, the pose near the
    window's; for a step without measurements, the window's answer itself."""
    model, data = world
    state = _last_state(se.FixedLagSmoother(model, lag=8, progress=False), data.with_true_identities().truncate(46))
    window = state.window
    step = window.last_step if np.ndim(window.last_step) else np.zeros(window.n)
    columns = window.factor_columns(window.n_landmark, 2 * window.obs_local[:, None] + np.arange(2), local=False)
    counts = np.bincount(window.obs_pose, minlength=window.n_poses)
    sigma_all, information = window_inverse(window), window.factor @ window.factor.T
    i = int(np.argmax(counts))
    x, downdate = leave_step_out(window, sigma_all, columns, i)
    sigma = downdated(sigma_all, downdate)
    # Woodbury's downdate against the factorisation of H - J^T J, built here from the window's factors
    rows = window.n_motion + np.flatnonzero(window.obs_pose == i)
    jacobian = np.zeros((2 * len(rows), window.n))
    for q, row in enumerate(rows):
        jacobian[2 * q:2 * q + 2, columns[row, :5]] = window.jacobian[row, :2, :5]
    reduced = information - jacobian.T @ jacobian
    np.testing.assert_allclose(sigma, np.linalg.inv(reduced), rtol=1e-6, atol=1e-9)
    expected = window.x + np.linalg.solve(reduced, information @ step + jacobian.T @ window.residual[rows, :2].ravel())
    np.testing.assert_allclose(x, expected, rtol=1e-7, atol=1e-8)
    assert np.all(np.diag(sigma) >= np.diag(sigma_all) * (1 - 1e-9))  # less data: no less uncertain
    np.testing.assert_allclose(window.pose_at(x, i)[:2], window.pose_at(window.x + step, i)[:2], atol=1.0)
    # without any measurement left out: the window's own answer and covariance
    assert counts.min() == 0  # the window of step 45 holds poses without measurements
    x, downdate = leave_step_out(window, sigma_all, columns, int(np.argmin(counts)))
    np.testing.assert_allclose(x, window.x + step, atol=1e-8)
    assert downdate is None
    # the covariance of a pose and its landmarks without the pose's measurements, from the downdate
    x, downdate = leave_step_out(window, sigma_all, columns, i)
    slots = window.active
    cov = window_covariance(window, state, sigma_all, i, slots, downdate)
    index = np.r_[window.n_landmark + 3 * i + np.arange(3), (2 * np.arange(len(slots))[:, None] + np.arange(2)).ravel()]
    np.testing.assert_allclose(cov, np.linalg.inv(reduced)[np.ix_(index, index)], rtol=1e-6, atol=1e-9)


def test_the_registry_and_compare_take_it(world):
    model, data = world
    assert registry.get("fixed-lag").associations == STRATEGIES
    assert "fixed-lag" in registry.names_for("jcbb") and "fixed-lag" in registry.names_for("nn")
    short = data.truncate(120)
    estimates, rows = se.compare(short, model, "ekf,fixed-lag", association="jcbb", progress=False)
    assert "fixed-lag" in estimates and estimates["fixed-lag"].info.association_strategy == "jcbb"
    row = next(r for r in rows if r.get("method") == "fixed-lag")
    assert row["association_precision"] > 0.9


def test_bad_options_name_the_field(world):
    model, data = world
    # the options it shares with EKF-SLAM: tests/association/test_options.py
    with pytest.raises(ValueError, match="max_association_rounds"):
        se.FixedLagSmoother(model, association="jcbb", max_association_rounds=-1)
    with pytest.raises(ValueError, match="obs_landmark.*association='jcbb'"):
        se.FixedLagSmoother(model, progress=False).run(data)  # known association needs identities


def test_no_rounds_is_the_first_pass(world):
    model, data = world
    smoother = se.FixedLagSmoother(model, progress=False, association="jcbb", max_association_rounds=0)
    est = smoother.run(data.truncate(150))
    assert est.info.association_rounds == 0 and est.info.association_changes.sum() == 0
    np.testing.assert_array_equal(est.info.association, est.info.start_association)


@pytest.mark.parametrize("settings", [dict(lag=0), dict(lag=3, fej=True), dict(lag=30, fej=True)])
def test_every_lag_and_first_estimate_jacobians(world, runs, settings):
    """Lag 0 (the iterated EKF's window) and longer lags with first-estimate Jacobians associate as well
    as the filter. (Lag 30 without them loses its way on this draw at the second lap, precision 0.63:
    the window relinearised where the prior was not is overconfident, and its gates miss the loop.)"""
    model, data = world
    short = data.truncate(150)
    est = se.FixedLagSmoother(model, progress=False, association="jcbb", **settings).run(short)
    scores = metrics.association_scores(est, short)
    ekf = metrics.association_scores(se.EKFSLAM(model, progress=False, association="jcbb").run(short), short)
    assert scores["precision"] >= ekf["precision"] - 0.01 and scores["recall"] >= ekf["recall"] - 0.02
    assert np.all(np.isfinite(est.poses)) and est.info.association.shape == (short.n_obs,)


@pytest.fixture(scope="module")
def twins():
    """Lesson 10's twin circuit (every landmark with a twin 1.0 m away; benchmarks/association_fixed_lag.py
    --twins), its first 150 steps, draws 0 and 16: each run with the re-association (the default) and
    without it (the first pass only)."""
    base = se.scenarios.circuit(300, 20, seed=0, motion_std=(0.1, 0.1, 0.015))
    direction = np.random.default_rng(1).uniform(0, 2 * np.pi, base.n_landmarks)
    world = replace(base, landmarks=np.r_[base.landmarks,
                                          base.landmarks + np.c_[np.cos(direction), np.sin(direction)]])
    model, runs = world.model(), {}
    for seed in (0, 16):
        data = se.simulate(world, seed=seed, identities=False, detection_probability=0.9,
                           clutter_rate=0.5).truncate(150)
        runs[seed] = data, {rounds: se.FixedLagSmoother(model, progress=False, association="jcbb",
                                                        max_association_rounds=rounds).run(data)
                            for rounds in (0, 3)}
    return runs


def test_on_twins_the_reassociation_keeps_its_first_pass_precision(twins):
    """Within a run, what the re-association changes costs at most 2 points of the first pass's precision
    (measured: 55.2 -> 53.2 % on draw 0, 95.2 -> 95.4 % on draw 16) and adds recall (46.9 -> 47.9 %,
    78.5 -> 82.5 %)."""
    for seed, (data, runs) in twins.items():
        est = runs[3]
        final, first = metrics.association_scores(est, data), metrics.association_scores(first_pass(est), data)
        assert final["precision"] >= first["precision"] - 0.025, seed
        assert final["recall"] >= first["recall"], seed


def test_on_twins_no_stale_tentative_landmark_takes_the_left_out_returns(twins):
    """Draw 16: a clutter return at step 3 starts a tentative landmark, never expected in view again (so
    never deleted); at steps 56-62 the returns of a landmark not mapped fall in its band (left out by the
    first pass). Re-associating them with it (as the rule did before it paired the left-out returns only
    with confirmed landmarks or those started in the window) moved all seven onto it at step 63 and
    precision fell to 57.5 % against the first pass alone's 95.2 %; now 95.4 %, recall 82.5 % against
    78.9 %."""
    data, runs = twins[16]
    default, first_only = (metrics.association_scores(runs[rounds], data) for rounds in (3, 0))
    assert default["precision"] >= first_only["precision"] - 0.005
    assert default["recall"] >= first_only["recall"] + 0.02
    assert metrics.ate(runs[3], data) <= 1.05 * metrics.ate(runs[0], data)  # measured 0.73 m each


def test_on_twins_a_draw_is_decided_at_the_first_loop_closure(twins):
    """Between runs, the re-association can turn a draw either way: it changes the path before the first
    loop closure (step 62, the pose some 9 m off), which a gate admits or not. On draw 0 the first pass
    alone closes it (the returns of two landmarks seen at the start come inside the gate, D^2 7.6 and 8.7
    against chi^2_2(0.99) = 9.2 at step 62, and are paired at step 63) and the default run does not: its
    re-association paired returns the first pass had left out (rightly: with the right landmarks), its pose
    is 0.7 m farther off at step 62 (the run told the true association: 9.6 m at step 61), the old landmarks fall
    outside the 22.5 m of the candidates, and their D^2 would be 10.5 and more; the returns start landmarks
    of their own. Measured: precision 97.7 against 53.2 %. Over 40 draws of the 300-step circuit the
    default run's precision is 81.4 % against the first pass alone's 79.5 %, better by more than a point
    on 14 draws and worse on 11 (benchmarks/association_fixed_lag.py --twins 40)."""
    data, runs = twins[0]
    precision = {rounds: metrics.association_scores(est, data)["precision"] for rounds, est in runs.items()}
    assert precision[0] > precision[3] + 0.3
