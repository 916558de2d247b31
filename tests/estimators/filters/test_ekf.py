"""EKF-SLAM: equal to filterpy's dense EKF, consistent where it should be, O(M) prediction, bad input.

Tests named ``test_lesson03_*`` back a claim of lessons/03_ekf.py (named in the docstring).
"""
import dataclasses

import numpy as np
import pytest

import slamedu as se
from slamedu.estimators.filters.ekf import EKFSLAM
from slamedu.estimators.filters.ekf_updates import add_landmark, landmark_slice, predict_covariance
from slamedu.estimators.filters.ekf_reference import dense_filterpy_ekf
from slamedu.plotting import correlation_matrix

N_RUNS = 50


def monte_carlo_nees(world, model, n_runs=N_RUNS):
    """(n_runs, T) pose NEES of the EKF on ``n_runs`` simulations of ``world`` (seeds 0..n_runs-1)."""
    runs = []
    for seed in range(n_runs):
        data = se.simulate(world, seed=seed)
        runs.append(se.metrics.pose_nees(EKFSLAM(model, progress=False).run(data), data))
    return np.array(runs)


def low_noise_seed(scale=0.1):
    """The seed world with every noise standard deviation multiplied by ``scale``."""
    world = se.scenarios.seed()
    return dataclasses.replace(world, motion_noise=world.motion_noise * scale**2, obs_noise=world.obs_noise * scale**2)


@pytest.fixture(scope="module")
def seed_run(seed_world, seed_data):
    est = EKFSLAM(seed_world.model(matched=True), record_map_at=[0, 13, 39], progress=False).run(seed_data)
    return est


@pytest.fixture(scope="module")
def loop_world():
    """A circuit driven 1.3 laps with about 3 landmarks in view: the loop closes near step 65."""
    world = se.scenarios.circuit(85, 30, landmarks_in_view=3, seed=2)
    return world, se.simulate(world, seed=0)


# --- the reference implementation -----------------------------------------------------------

@pytest.mark.parametrize("case", ["seed", "velocity-circuit"])
def test_equals_filterpy_dense_ekf(case, seed_world, seed_data):
    """The block algorithm (sequential updates) gives the numbers of filterpy's dense ExtendedKalmanFilter."""
    if case == "seed":
        model, data = seed_world.model(matched=True), seed_data
    else:
        world = se.scenarios.circuit(120, 15, seed=3, motion="velocity")
        model, data = world.model(), se.simulate(world, seed=3)
    est = EKFSLAM(model, record_map_at=[-1], progress=False).run(data)
    assert EKFSLAM(model).update == "sequential"  # the default
    ref = dense_filterpy_ekf(model, data)
    np.testing.assert_allclose(est.poses, ref["poses"], atol=1e-9)
    np.testing.assert_allclose(est.pose_covs, ref["pose_covs"], atol=1e-9)
    np.testing.assert_allclose(est.info["state_cov_at"][data.n_steps - 1], ref["cov"], atol=1e-9)
    seen = ref["seen"]
    np.testing.assert_allclose(est.landmarks[seen], ref["mean"][3:].reshape(-1, 2)[seen], atol=1e-9)


class LinearSensor:
    """z = A m - (x, y) + theta * (1, -1): linear in pose and landmark (no angles to wrap in this test)."""

    A = np.array([[1.0, 0.5], [-0.3, 2.0]])

    def h(self, pose, landmark):
        pose, landmark = np.asarray(pose), np.asarray(landmark)
        return landmark @ self.A.T - pose[..., :2] + pose[..., 2:3] * np.array([1.0, -1.0])

    def residual(self, z, predicted):
        return np.asarray(z) - np.asarray(predicted)

    def jacobians(self, pose, landmark):
        shape = np.broadcast_shapes(np.shape(pose)[:-1], np.shape(landmark)[:-1])
        h_pose = np.broadcast_to(np.array([[-1.0, 0.0, 1.0], [0.0, -1.0, -1.0]]), shape + (2, 3))
        return h_pose.copy(), np.broadcast_to(self.A, shape + (2, 2)).copy()


def test_batch_update_is_exactly_the_sequential_updates_of_a_linear_sensor(rng):
    """For a linear sensor the joint update of k measurements (two of one landmark) equals k sequential ones."""
    from slamedu.estimators.filters.ekf_updates import batch_innovation, batch_update, innovation, joseph_update

    dim = 3 + 2 * 4
    a = rng.normal(size=(dim, dim))
    cov = np.asfortranarray(a @ a.T * 0.05 + np.eye(dim) * 0.01)
    mean = rng.normal(size=dim) * 0.1  # bearings small: the wrap in the innovation never acts
    landmarks = np.array([0, 2, 2, 3])
    zs = rng.normal(size=(4, 2)) * 0.1
    r = np.diag([0.2, 0.05]) ** 2
    sensor = LinearSensor()
    m1, c1 = mean.copy(), cov.copy(order="F")
    y, s, g, blocks = batch_innovation(m1, c1, landmarks, zs, sensor, r)
    assert s.shape == (8, 8) and g.shape == (dim, 8)
    batch_update(m1, c1, y.ravel(), s, g)
    m2, c2 = mean.copy(), cov.copy(order="F")
    for j, z in zip(landmarks, zs):
        joseph_update(m2, c2, *innovation(m2, c2, j, z, sensor, r))
    np.testing.assert_allclose(m1, m2, atol=1e-12)
    np.testing.assert_allclose(c1, c2, atol=1e-12)
    np.testing.assert_allclose(blocks[1], s[2:4, 2:4])
    assert np.array_equal(c1, c1.T)  # symmetric by construction


@pytest.mark.parametrize("threshold", [None, 3.0])
def test_deferred_sequential_updates_are_the_joseph_updates_one_after_another(rng, threshold):
    """The sequential filter's covariance written once per step: the same means, gates and covariance as
    k range-bearing Joseph updates one after another (each relinearised), to rounding."""
    from slamedu.estimators.filters.ekf_updates import innovation, joseph_update, sequential_updates

    dim = 3 + 2 * 4
    a = rng.normal(size=(dim, dim))
    cov = np.asfortranarray(a @ a.T * 0.02 + np.eye(dim) * 0.01)
    mean = np.concatenate([[0.0, 0.0, 0.3], rng.uniform(3.0, 8.0, size=8)])
    landmarks = np.array([0, 2, 2, 3, 1])
    sensor = se.RangeBearingSensor()
    r = np.diag([0.2, 0.05]) ** 2
    zs = sensor.h(mean[:3], mean[3:].reshape(4, 2)[landmarks]) + rng.normal(size=(5, 2)) * [0.5, 0.2]
    m1, c1 = mean.copy(), cov.copy(order="F")
    nis, gated = sequential_updates(m1, c1, landmarks, zs, sensor, r, threshold)
    m2, c2 = mean.copy(), cov.copy(order="F")
    for i, (j, z) in enumerate(zip(landmarks, zs)):
        y, s, cov_ht = innovation(m2, c2, j, z, sensor, r)
        assert nis[i] == pytest.approx(y @ np.linalg.solve(s, y), rel=1e-9)
        assert gated[i] == (threshold is not None and nis[i] > threshold)
        if not gated[i]:
            joseph_update(m2, c2, y, s, cov_ht)
    if threshold is not None:
        assert 0 < gated.sum() < len(landmarks)  # the gate acted on some, not all
    np.testing.assert_allclose(m1, m2, atol=1e-12)
    np.testing.assert_allclose(c1, c2, atol=1e-12)
    assert np.array_equal(c1, c1.T)


def test_batch_and_sequential_differ_only_by_the_linearisation_point():
    """On a range-bearing world where the filter is consistent the two forms agree far inside the reported
    uncertainty. (With this circuit's full noise the pose sd reaches 0.25 m against landmarks 20 m away, the
    bearing is far from linear over it, the sequential filter's relinearisation matters and the two drift apart.)"""
    world = se.scenarios.circuit(150, 20, landmarks_in_view=6, seed=4, motion="velocity")
    world = dataclasses.replace(world, motion_noise=world.motion_noise * 0.09, obs_noise=world.obs_noise * 0.09)
    data = se.simulate(world, seed=1)
    model = world.model(matched=True)
    batch = EKFSLAM(model, update="batch", progress=False).run(data)
    seq = EKFSLAM(model, update="sequential", progress=False).run(data)
    error = batch.poses - seq.poses
    error[:, 2] = se.wrap_angle(error[:, 2])
    sd = np.sqrt(np.diagonal(seq.pose_covs, axis1=1, axis2=2))
    assert np.max(np.abs(error) / sd) < 0.2
    scale = np.max(np.diagonal(seq.pose_covs, axis1=1, axis2=2), axis=1)[:, None, None]
    assert np.max(np.abs(batch.pose_covs - seq.pose_covs) / scale) < 0.05
    assert batch.info["n_updates"] == seq.info["n_updates"]
    np.testing.assert_allclose(batch.landmarks, seq.landmarks, atol=0.1 * np.sqrt(seq.landmark_covs.max()))


def test_several_measurements_of_one_landmark_in_a_step():
    """Re-sighted twice in a step: both update (NIS each); first seen twice: placed from the first, updated with the second."""
    world = se.scenarios.circuit(60, 10, landmarks_in_view=4, seed=5, motion="velocity")
    data = se.simulate(world, seed=2)
    model = world.model(matched=True)
    # every measurement twice: the second a fresh draw of the same sensor noise
    rng = np.random.default_rng(3)
    order = np.repeat(np.arange(data.n_obs), 2)
    truth = model.sensor.h(data.true_poses[data.obs_step[order]], data.true_landmarks[data.obs_landmark[order]])
    z = truth + rng.multivariate_normal(np.zeros(2), model.obs_noise, len(order))
    z[:, 1] = se.wrap_angle(z[:, 1])
    doubled = dataclasses.replace(data, obs_step=data.obs_step[order], obs_landmark=data.obs_landmark[order], obs_z=z)
    assert doubled.obs_repeat.max() == 1
    for update in ("batch", "sequential"):
        est = EKFSLAM(model, update=update, progress=False).run(doubled)
        single = EKFSLAM(model, update=update, progress=False).run(data)
        first = np.isnan(est.info["nis"])
        assert first.sum() == doubled.landmark_observed.sum()  # one placement per landmark
        assert not np.any(first & (doubled.obs_repeat == 1))  # the second of a pair always updates
        assert est.info["n_updates"] == doubled.n_obs - first.sum()
        # twice the measurements: a tighter pose than with each measurement once
        assert np.mean(est.pose_covs[:, 0, 0]) < np.mean(single.pose_covs[:, 0, 0])
        assert se.metrics.summary(est, doubled)["nees"] < 3 * 3


def test_gating_default_comes_from_the_model(seed_world):
    model = seed_world.model()
    assert EKFSLAM(model).gate_threshold is None
    assert EKFSLAM(model.replace(gate=0.999)).gate_threshold == pytest.approx(13.8155, abs=1e-3)
    assert EKFSLAM(model.replace(gate=0.999), gating=None).gate_threshold is None


def test_prediction_is_dense_fpft_plus_q(rng):
    """O(M) block prediction = diag(F, I) P diag(F, I)^T + diag(Q, 0)."""
    dim = 3 + 2 * 5
    a = rng.standard_normal((dim, dim))
    cov = a @ a.T
    jacobian = se.CarMotion().jacobian_state(np.array([1.0, 2.0, 0.5]), np.array([3.0, 0.2]))
    q = np.diag([0.1, 0.2, 0.05]) ** 2
    dense_f = np.eye(dim)
    dense_f[:3, :3] = jacobian
    dense_q = np.zeros((dim, dim))
    dense_q[:3, :3] = q
    expected = dense_f @ cov @ dense_f.T + dense_q
    got = predict_covariance(np.array(cov, order="F"), jacobian, q)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got[5:, 5:], cov[5:, 5:])  # the map block is not touched


def test_new_landmark_gets_jacobian_covariances(rng):
    """A first sighting: P_jj = Gs Pss Gs^T + Gz R Gz^T and P_j,x = Gs P_s,x (not a large diagonal guess)."""
    sensor = se.RangeBearingSensor()
    r = np.diag([0.1, 0.01]) ** 2
    mean = np.zeros(3 + 2 * 3)
    mean[:5] = [1.0, 2.0, 0.3, 10.0, 5.0]
    cov = np.zeros((9, 9), order="F")
    a = rng.standard_normal((5, 5))
    cov[:5, :5] = a @ a.T * 0.01
    z = np.array([7.0, 0.4])
    add_landmark(mean, cov, 2, z, sensor, r)
    g_pose, g_z = sensor.inverse_jacobians(mean[:3], z)
    rows = landmark_slice(2)
    np.testing.assert_allclose(mean[rows], sensor.inverse(mean[:3], z))
    np.testing.assert_allclose(cov[rows, rows], g_pose @ cov[:3, :3] @ g_pose.T + g_z @ r @ g_z.T)
    np.testing.assert_allclose(cov[rows, :5], g_pose @ cov[:3, :5])
    np.testing.assert_array_equal(cov, cov.T)
    assert np.linalg.eigvalsh(cov).min() > -1e-12


# --- consistency ----------------------------------------------------------------------------

def test_lesson03_low_noise_world_consistent_all_40_steps():
    """Lesson 03: on the seed world with every noise sd ten times smaller, the matched EKF's average
    NEES over 50 runs lies inside the 95% chi-square band at all 40 steps."""
    world = low_noise_seed(0.1)
    nees = monte_carlo_nees(world, world.model(matched=True)).mean(0)
    lo, hi = se.metrics.chi2_band(3, N_RUNS)
    assert np.all((nees >= lo) & (nees <= hi)), np.round(nees, 2)


def test_lesson03_matched_seed_consistent_first_five_steps_then_lost(seed_world):
    """Lesson 03: with the seed's own noise (matched), the NEES is in band for the first 5 steps, then the
    linearisation error makes the EKF overconfident: mean NEES over steps 10..39 above 10 (band top ~3.7)."""
    nees = monte_carlo_nees(seed_world, seed_world.model(matched=True)).mean(0)
    lo, hi = se.metrics.chi2_band(3, N_RUNS)
    assert np.all((nees[:5] >= lo) & (nees[:5] <= hi)), np.round(nees[:5], 2)
    assert nees[10:].mean() > 10


def test_lesson03_overconfident_seed_model_far_outside_band(seed_world):
    """Lesson 03: the seed notebook's assumed motion sd 0.01 (truth 0.1) gives NEES over 50 times the band's
    top at every step."""
    nees = monte_carlo_nees(seed_world, seed_world.model()).mean(0)
    _, hi = se.metrics.chi2_band(3, N_RUNS)
    assert nees.min() > 50 * hi


def test_lesson03_heading_noise_is_the_culprit():
    """Lesson 03: the seed world with only the motion noise ten times smaller (sensor unchanged) stays
    in band at least 90% of the 40 steps: the large heading noise breaks the linearisation."""
    world = se.scenarios.seed()
    world = dataclasses.replace(world, motion_noise=world.motion_noise * 0.01)
    nees = monte_carlo_nees(world, world.model(matched=True)).mean(0)
    lo, hi = se.metrics.chi2_band(3, N_RUNS)
    assert np.mean((nees >= lo) & (nees <= hi)) >= 0.9


def test_nis_is_chi2_2_on_low_noise_world():
    """Consistent filter: the NIS of the updates averages about 2 (two degrees of freedom)."""
    world = low_noise_seed(0.1)
    nis = np.concatenate([EKFSLAM(world.model(matched=True), progress=False).run(se.simulate(world, seed=s))
                          .info["nis"] for s in range(10)])
    nis = nis[np.isfinite(nis)]
    assert len(nis) > 300
    assert 1.7 < nis.mean() < 2.3


# --- accuracy and the lesson's numbers ------------------------------------------------------

def test_lesson03_beats_dead_reckoning_about_five_times(seed_run, seed_data):
    """Lesson 03: on the seed world with the matched model, the EKF's position RMSE is about five times
    (between 4 and 7 times) smaller than dead reckoning's."""
    ekf = se.metrics.summary(seed_run, seed_data)["pose_rmse"]
    dead = se.metrics.dead_reckoning_summary(seed_data)["pose_rmse"]
    assert 4 < dead / ekf < 7


def test_lesson03_seed_uncertainty_grows_then_shrinks(seed_run):
    """Lesson 03: on the seed world the position sd grows above 3 m by step 13; re-sighting landmark 1 at
    step 14 roughly halves it, and landmark 3 at step 17 brings it below 0.5 m."""
    std = np.sqrt(seed_run.pose_covs[:, 0, 0] + seed_run.pose_covs[:, 1, 1])
    assert std[0] < 0.2
    assert std[:14].max() > 3.0
    assert std[14:19].min() < 0.5
    assert 0.35 < std[14] / std[13] < 0.6  # re-sighting landmark 1 "roughly halves" it
    assert std[17] < 0.5


def test_lesson03_first_landmark_correlated_with_heading(seed_run):
    """Lesson 03: at step 0 landmark 1 is correlated with the heading above 0.9 in absolute value."""
    corr = correlation_matrix(seed_run.info["state_cov_at"][0])
    assert np.abs(corr[5:7, 2]).max() > 0.9


def test_lesson03_loop_closure_shrinks_pose_and_map(loop_world):
    """Lesson 03: on a 1.3-lap circuit the position sd grows through the lap and drops more than five-fold
    within 5 steps of re-sighting the first landmarks; the map's mean sd shrinks more than two-fold."""
    world, data = loop_world
    before = 60
    est = EKFSLAM(world.model(), record_map_at=[before, -1], progress=False).run(data)
    std = np.sqrt(est.pose_covs[:, 0, 0] + est.pose_covs[:, 1, 1])
    peak = int(np.argmax(std))
    assert 55 <= peak <= 70
    assert std[peak] / std[peak:peak + 5].min() > 5
    covs_before = est.info["map_covs_at"][before]
    seen = data.obs_landmark[data.obs_step <= before]
    seen = np.unique(seen)
    map_std = lambda covs: np.sqrt(covs[seen, 0, 0] + covs[seen, 1, 1]).mean()  # noqa: E731
    assert map_std(covs_before) / map_std(est.landmark_covs) > 2


def test_lesson03_landmarks_become_correlated(loop_world):
    """Lesson 03: after the loop closure the landmark x coordinates are correlated with one another,
    "about one half" in absolute value on average (between 0.4 and 0.6)."""
    world, data = loop_world
    est = EKFSLAM(world.model(), record_map_at=[-1], progress=False).run(data)
    corr = correlation_matrix(est.info["state_cov_at"][data.n_steps - 1])
    x_rows = 3 + 2 * np.flatnonzero(data.landmark_observed)
    block = corr[np.ix_(x_rows, x_rows)]
    off = np.abs(block[~np.eye(len(x_rows), dtype=bool)])
    assert 0.4 < off.mean() < 0.6


def test_velocity_motion_filters_odometry():
    """Works with the velocity model (speed, turn rate): beats dead reckoning, NEES of sane size."""
    world = se.scenarios.circuit(300, 25, seed=4, motion="velocity")
    data = se.simulate(world, seed=4)
    est = EKFSLAM(world.model(), progress=False).run(data)
    summary = se.metrics.summary(est, data)
    assert summary["pose_rmse"] < 0.5 * se.metrics.dead_reckoning_summary(data)["pose_rmse"]
    assert summary["nees"] < 10


# --- numerics, determinism, bookkeeping ------------------------------------------------------

def test_covariance_symmetric_psd_after_10000_steps():
    world = se.scenarios.circuit(10000, 20, seed=0)
    data = se.simulate(world, seed=0)
    est = EKFSLAM(world.model(), record_map_at=[-1], progress=False).run(data)
    cov = est.info["state_cov_at"][data.n_steps - 1]
    assert np.abs(cov - cov.T).max() <= 1e-12 * np.abs(cov).max()
    eigenvalues = np.linalg.eigvalsh(cov)
    assert eigenvalues.min() > -1e-12 * eigenvalues.max()
    assert np.all(np.linalg.eigvalsh(est.pose_covs) > 0)


def test_estimate_and_info(seed_run, seed_data):
    est = seed_run
    assert est.kind == "filter" and est.method == "EKF-SLAM"
    assert est.poses.shape == (40, 3) and est.landmark_covs.shape == (4, 2, 2)
    info = est.info
    first = np.zeros(seed_data.n_obs, bool)
    first[[int(np.flatnonzero(seed_data.obs_landmark == j)[0]) for j in range(4)]] = True
    assert np.all(np.isnan(info["nis"][first])) and np.all(np.isfinite(info["nis"][~first]))
    assert info["n_initialised"] == 4
    assert info["n_updates"] + info["n_initialised"] + info["n_gated"] == seed_data.n_obs
    assert set(info["map_at"]) == {0, 13, 39} and info["state_cov_at"][13].shape == (11, 11)
    assert info["step_times_s"].shape == (40,)
    # landmarks not seen yet at step 0 keep the prior
    unseen = np.flatnonzero(~np.isin(np.arange(4), seed_data.observations_at(0)[0]))
    np.testing.assert_array_equal(info["map_at"][0][unseen], 0.0)
    np.testing.assert_allclose(info["map_covs_at"][0][unseen], np.broadcast_to(np.eye(2) * 100.0**2, (len(unseen), 2, 2)))
    assert np.all(info["state_cov_at"][0][:, 3 + 2 * unseen] == 0)


def test_estimate_saves_and_loads(seed_run, tmp_path):
    loaded = se.Estimate.load(seed_run.save(tmp_path / "ekf.npz"))
    np.testing.assert_array_equal(loaded.pose_covs, seed_run.pose_covs)
    np.testing.assert_array_equal(loaded.info["nis"], seed_run.info["nis"])
    np.testing.assert_array_equal(loaded.info["state_cov_at"][13], seed_run.info["state_cov_at"][13])
    assert loaded.info["n_updates"] == seed_run.info["n_updates"]


def test_steps_without_observations_are_dead_reckoning(seed_world, seed_data):
    """No measurement at all: the filter predicts only, its mean is the dead-reckoning path."""
    empty = se.Dataset(start_pose=seed_data.start_pose, controls=seed_data.controls, obs_step=[], obs_landmark=[],
                       obs_z=np.zeros((0, 2)), n_landmarks=4)
    est = EKFSLAM(seed_world.model(), progress=False).run(empty)
    np.testing.assert_allclose(est.poses, seed_data.dead_reckoning, atol=1e-9)
    q = seed_world.model().motion_noise
    np.testing.assert_allclose(np.diff(est.pose_covs[:, 2, 2]), q[2, 2])  # the heading variance adds Q each step
    np.testing.assert_allclose(est.landmark_covs, np.tile(np.eye(2) * 100.0**2, (4, 1, 1)))


def test_gating_rejects_an_outlier(seed_world, seed_data):
    obs_z = seed_data.obs_z.copy()
    bad = 30
    obs_z[bad, 0] += 5.0  # a 5 m range error against a 1 cm sensor
    corrupted = dataclasses.replace(seed_data, obs_z=obs_z)
    model = seed_world.model(matched=True)
    gated = EKFSLAM(model, gating=0.9999, progress=False).run(corrupted)
    plain = EKFSLAM(model, progress=False).run(corrupted)
    assert gated.info["gated"][bad] and gated.info["n_gated"] >= 1
    assert plain.info["n_gated"] == 0 and np.isnan(plain.info["gate_threshold"])
    assert gated.info["gate_threshold"] == pytest.approx(18.42, abs=0.01)
    assert se.metrics.summary(gated, seed_data)["pose_rmse"] < se.metrics.summary(plain, seed_data)["pose_rmse"]


# --- bad input ------------------------------------------------------------------------------

def test_nan_observation_rejected_at_the_boundary(seed_data):
    obs_z = seed_data.obs_z.copy()
    obs_z[3, 1] = np.nan
    with pytest.raises(ValueError, match="obs_z"):
        dataclasses.replace(seed_data, obs_z=obs_z)


def test_unknown_landmark_rejected(seed_data):
    obs_landmark = seed_data.obs_landmark.copy()
    obs_landmark[0] = 7
    with pytest.raises(ValueError, match="obs_landmark"):
        dataclasses.replace(seed_data, obs_landmark=obs_landmark)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"gating": -0.5}, ValueError, "gating"),
    ({"gating": 1.0}, ValueError, "gating"),
    ({"gating": float("nan")}, ValueError, "gating"),
    ({"record_map_at": [1.5]}, TypeError, "record_map_at"),
    ({"record_map_at": "end"}, TypeError, "record_map_at"),
])
def test_bad_configuration(seed_world, kwargs, error, match):
    with pytest.raises(error, match=match):
        EKFSLAM(seed_world.model(), **kwargs)


def test_bad_run_arguments(seed_world, seed_data):
    with pytest.raises(TypeError, match="model"):
        EKFSLAM("not a model")
    with pytest.raises(TypeError, match="data"):
        EKFSLAM(seed_world.model()).run({"controls": []})
    with pytest.raises(ValueError, match="record_map_at"):
        EKFSLAM(seed_world.model(), record_map_at=[40]).run(seed_data)


def test_negative_noise_rejected(seed_world):
    with pytest.raises(ValueError, match="motion_noise"):
        seed_world.model().replace(motion_noise=-np.eye(3))


def test_public_name():
    assert se.EKFSLAM is EKFSLAM
