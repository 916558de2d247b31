"""FastSLAM: agreement with EKF-SLAM, angles, log-weights, resampling, copies, determinism, bad input."""
import numpy as np
import pytest
from filterpy.monte_carlo import multinomial_resample, stratified_resample, systematic_resample

import slamedu as se
from slamedu.linalg import batched2x2 as m2
from slamedu.estimators.filters import particle_tools as pt
from slamedu.estimators.filters.fastslam import ParticleSet, pose_proposal


@pytest.fixture(scope="module")
def low_noise():
    """60 steps, 20 landmarks, motion noise 1 cm / 1 mrad: the EKF's linearisation is near exact."""
    world = se.scenarios.circuit(60, 20, seed=2, motion_std=(0.01, 0.01, 0.001), obs_std=(0.1, 0.01))
    return world, se.simulate(world, seed=2)


@pytest.fixture(scope="module")
def short_circuit():
    world = se.scenarios.circuit(40, 15, seed=4)
    return world, se.simulate(world, seed=4)


# --- agreement with EKF-SLAM -----------------------------------------------------------------
@pytest.mark.parametrize("version", [1, 2])
def test_many_particles_agree_with_ekf_slam(low_noise, version):
    """With N = 2000 on a low-noise world both approximate the same posterior: the means agree
    to 5 cm and 5 mrad (the EKF's own position sd is 1 to 17 cm), the standard deviations
    within 25%."""
    world, data = low_noise
    ekf = se.EKFSLAM(world.model()).run(data)
    est = se.FastSLAM(world.model(), n_particles=2000, version=version, seed=0, progress=False).run(data)
    seen = data.landmark_observed
    assert np.abs(est.poses[:, :2] - ekf.poses[:, :2]).max() < 0.05
    assert np.abs(se.wrap_angle(est.poses[:, 2] - ekf.poses[:, 2])).max() < 0.005
    assert np.abs(est.landmarks[seen] - ekf.landmarks[seen]).max() < 0.05
    trace = lambda c: np.trace(c[..., :2, :2], axis1=-2, axis2=-1)  # noqa: E731
    pose_ratio = np.sqrt(trace(est.pose_covs) / trace(ekf.pose_covs))
    map_ratio = np.sqrt(trace(est.landmark_covs[seen]) / trace(ekf.landmark_covs[seen]))
    assert 0.8 < pose_ratio.min() and pose_ratio.max() < 1.25
    assert 0.8 < map_ratio.min() and map_ratio.max() < 1.25


def test_beats_dead_reckoning(small_circuit):
    world, data = small_circuit
    est = se.FastSLAM(world.model(), n_particles=100, seed=0, progress=False).run(data)
    assert se.metrics.summary(est, data)["pose_rmse"] < 0.5 * se.metrics.dead_reckoning_summary(data)["pose_rmse"]


# --- angles ------------------------------------------------------------------------------
def test_weighted_heading_mean_across_pi():
    """Particles at +-(pi - 0.01): the mean heading is pi (not 0) and the spread 0.01 (not ~pi)."""
    poses = np.array([[0.0, 0.0, np.pi - 0.01], [0.0, 0.0, -np.pi + 0.01]] * 5)
    mean, cov = pt.weighted_pose_stats(poses, np.full(10, 0.1))
    assert abs(se.wrap_angle(mean[2] - np.pi)) < 1e-9
    assert cov[2, 2] == pytest.approx(1e-4, rel=1e-6)
    mean, _ = pt.weighted_pose_stats(poses, np.array([0.7, 0.3] + [0.0] * 8))
    assert abs(se.wrap_angle(mean[2] - (np.pi - 0.01 * 0.4))) < 1e-4


def test_run_heading_near_pi_stays_near_pi():
    """A car driving west (heading pi) with heading noise: particles straddle +-pi every step."""
    landmarks = np.column_stack([-np.arange(5.0, 60.0, 5.0), np.tile([6.0, -6.0], 6)[:11]])
    world = se.Scenario(
        name="west", landmarks=landmarks, start_pose=np.array([0.0, 0.0, np.pi]),
        controls=np.tile([1.0, 0.0], (40, 1)), motion=se.CarMotion(), sensor=se.RangeBearingSensor(0.5, 20.0),
        motion_noise=np.diag([0.02, 0.02, 0.02]) ** 2, obs_noise=np.diag([0.1, 0.01]) ** 2,
        assumed_motion_noise=np.diag([0.02, 0.02, 0.02]) ** 2, assumed_obs_noise=np.diag([0.1, 0.01]) ** 2)
    data = se.simulate(world, seed=0)
    est = se.FastSLAM(world.model(), n_particles=300, seed=0, progress=False).run(data)
    heading_error = se.wrap_angle(est.poses[:, 2] - data.true_poses[:, 2])
    assert np.abs(heading_error).max() < 0.05
    assert est.pose_covs[:, 2, 2].max() < 0.01


# --- log-weights and ESS -----------------------------------------------------------------
def test_log_weights_never_underflow_to_nan():
    log_w, w = pt.normalise_log_weights(np.array([-1e4, -1e4 - 1.0, -1e4 - 2.0]))
    assert np.all(np.isfinite(w)) and w.sum() == pytest.approx(1.0)
    assert w[0] / w[1] == pytest.approx(np.e)
    _, w = pt.normalise_log_weights(np.array([-np.inf, 0.0, -np.inf]))
    np.testing.assert_array_equal(w, [0.0, 1.0, 0.0])
    _, w = pt.normalise_log_weights(np.full(4, -np.inf))
    np.testing.assert_allclose(w, 0.25)


def test_effective_sample_size():
    assert pt.effective_sample_size(np.full(50, 0.02)) == pytest.approx(50)
    assert pt.effective_sample_size(np.eye(10)[3]) == pytest.approx(1)
    assert pt.effective_sample_size([0.5, 0.5, 0, 0]) == pytest.approx(2)


@pytest.mark.parametrize("version", [1, 2])
def test_no_nan_under_extreme_noise(short_circuit, version):
    """The data's noise is 10^4 times what the model assumes: every likelihood is e^(-huge)."""
    world, data = short_circuit
    model = world.model().replace(obs_noise=np.diag([1e-5, 1e-6]) ** 2)
    est = se.FastSLAM(model, n_particles=50, version=version, seed=0, progress=False).run(data)
    for array in (est.poses, est.pose_covs, est.landmarks, est.landmark_covs, est.info["ess"]):
        assert np.all(np.isfinite(array))
    assert np.all(est.info["ess"] >= 1.0 - 1e-9)
    assert np.linalg.eigvalsh(est.pose_covs).min() > 0
    huge = world.model().replace(motion_noise=np.diag([50.0, 50.0, 3.0]) ** 2)
    est = se.FastSLAM(huge, n_particles=50, version=version, seed=0, progress=False).run(data)
    assert np.all(np.isfinite(est.poses)) and np.all(np.isfinite(est.landmark_covs))


# --- resampling --------------------------------------------------------------------------
def test_resampling_happens_exactly_when_ess_is_low(short_circuit):
    world, data = short_circuit
    n = 80
    for threshold in (0.0, 0.3, 0.5, 1.0):
        est = se.FastSLAM(world.model(), n_particles=n, resample_threshold=threshold, seed=1,
                          progress=False).run(data)
        ess, resampled = est.info["ess"], est.info["resampled"]
        np.testing.assert_array_equal(resampled, ess < threshold * n)
        np.testing.assert_array_equal(est.info["resampling_steps"], np.flatnonzero(resampled))
        ancestors = est.info["distinct_ancestors"]
        assert np.all(np.diff(ancestors) >= 0) and ancestors.max() <= n and ancestors.min() >= 1
        if threshold == 0.0:
            assert not resampled.any() and np.all(ancestors == n)
    assert resampled.sum() > 0.5 * data.n_steps


def test_distinct_ancestors_walks_lineage_back():
    parents = np.array([[0, 1, 2, 3], [0, 0, 1, 1], [0, 1, 2, 3], [3, 3, 2, 2]])
    # last step: particles come from 3 and 2 -> 2 ancestors; step 1: those were copies of 1 -> 1
    np.testing.assert_array_equal(pt.distinct_ancestors(parents), [1, 1, 2, 2])


@pytest.mark.parametrize("method", pt.RESAMPLING_METHODS)
def test_resamplers_are_unbiased_and_deterministic(method):
    weights = np.array([0.05, 0.4, 0.01, 0.34, 0.2])
    n = len(weights)
    rng = np.random.default_rng(0)
    state = np.random.get_state()[1].copy()
    counts = np.zeros(n)
    for _ in range(4000):
        indices = pt.resample(weights, method, rng)
        assert indices.shape == (n,) and indices.min() >= 0 and indices.max() < n
        counts += np.bincount(indices, minlength=n)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # global state untouched
    np.testing.assert_allclose(counts / 4000, n * weights, atol=0.05)
    first = pt.resample(weights, method, np.random.default_rng(7))
    np.testing.assert_array_equal(first, pt.resample(weights, method, np.random.default_rng(7)))
    if method in ("systematic", "stratified", "residual"):
        # low-variance schemes: every particle gets floor(N w) or ceil(N w) copies (residual: at least floor)
        counts = np.bincount(pt.resample(weights, method, np.random.default_rng(3)), minlength=n)
        assert np.all(counts >= np.floor(n * weights))
        if method == "systematic":
            assert np.all(counts <= np.ceil(n * weights))


@pytest.mark.parametrize("method, function", [("systematic", systematic_resample),
                                              ("stratified", stratified_resample),
                                              ("multinomial", multinomial_resample)])
def test_resamplers_are_filterpys(method, function):
    """The same uniforms give filterpy's indices: only the seeding is ours."""
    weights = np.random.default_rng(1).random(200)
    weights /= weights.sum()
    ours = pt.resample(weights, method, np.random.default_rng(5))
    np.random.seed(int(np.random.default_rng(5).integers(2**32)))
    np.testing.assert_array_equal(ours, function(weights))


def test_residual_resampling_fixes_filterpy_bias():
    """filterpy 2.0's residual resampler misses the factor N (rlabbe/filterpy#290); ours does not."""
    weights = np.array([0.55, 0.3, 0.1, 0.05])
    counts = sum(np.bincount(pt.residual_resample(weights, np.random.default_rng(i)), minlength=4)
                 for i in range(3000)) / 3000
    np.testing.assert_allclose(counts, 4 * weights, atol=0.05)


def test_resampled_particles_own_their_maps(short_circuit):
    world, data = short_circuit
    particles = ParticleSet(world.model(), 4, data.n_landmarks, data.start_pose)
    particles.landmark_means[:] = np.arange(4)[:, None, None]
    particles.resample(np.array([2, 2, 2, 0]))
    assert not np.shares_memory(particles.landmark_means[0], particles.landmark_means[1])
    particles.landmark_means[0, 3] = 99.0
    particles.landmark_covs[0, 3] = 5 * np.eye(2)
    particles.poses[0] = 7.0
    assert np.all(particles.landmark_means[1:3] == 2.0)
    assert np.all(particles.landmark_covs[1, 3] == world.model().landmark_prior_std ** 2 * np.eye(2))
    assert np.all(particles.poses[1] == data.start_pose)
    np.testing.assert_allclose(np.exp(particles.log_weights), 0.25)


# --- estimate, info, determinism ---------------------------------------------------------
def test_estimate_contents(short_circuit, tmp_path):
    world, data = short_circuit
    est = se.FastSLAM(world.model(), n_particles=60, record_particles_at=[0, 10, 39], seed=0,
                      progress=False).run(data)
    assert est.kind == "filter" and est.poses.shape == (40, 3) and est.landmarks.shape == (15, 2)
    assert np.linalg.eigvalsh(est.pose_covs).min() > 0 and np.linalg.eigvalsh(est.landmark_covs).min() > 0
    assert set(est.info["particle_poses"]) == {0, 10, 39}
    assert est.info["particle_poses"][10].shape == (60, 3)
    assert est.info["particle_weights"][10].sum() == pytest.approx(1.0)
    assert est.info["particle_landmarks"][39].shape == (60, 15, 2)
    # the step's estimate is the weighted mean of the recorded particles
    mean, _ = pt.weighted_pose_stats(est.info["particle_poses"][10], est.info["particle_weights"][10])
    np.testing.assert_allclose(est.poses[10], mean)
    unseen = ~data.landmark_observed
    model = world.model()
    np.testing.assert_array_equal(est.landmarks[unseen], np.broadcast_to(model.landmark_prior_mean, (unseen.sum(), 2)))
    np.testing.assert_array_equal(est.landmark_covs[unseen], np.broadcast_to(
        model.landmark_prior_std ** 2 * np.eye(2), (unseen.sum(), 2, 2)))
    back = se.Estimate.load(est.save(tmp_path / "fastslam"))
    np.testing.assert_array_equal(back.info["particle_poses"][39], est.info["particle_poses"][39])


def test_mixture_moments_by_total_covariance():
    means = np.array([[[0.0, 0.0]], [[2.0, 0.0]]])
    covs = np.array([[np.eye(2)], [3 * np.eye(2)]])
    mean, cov = pt.mixture_stats(means, covs, np.array([0.5, 0.5]))
    np.testing.assert_allclose(mean, [[1.0, 0.0]])
    np.testing.assert_allclose(cov[0], np.diag([2.0 + 1.0, 2.0]), atol=1e-9)
    _, cov = pt.weighted_pose_stats(np.zeros((5, 3)), np.full(5, 0.2))
    assert np.linalg.eigvalsh(cov).min() > 0  # collapsed cloud: the floor keeps it positive definite


def test_deterministic_given_seed(short_circuit):
    world, data = short_circuit
    np.random.seed(1)
    a = se.FastSLAM(world.model(), n_particles=40, seed=3, progress=False).run(data)
    np.random.seed(2)
    b = se.FastSLAM(world.model(), n_particles=40, seed=3, progress=False).run(data)
    c = se.FastSLAM(world.model(), n_particles=40, seed=4, progress=False).run(data)
    for key in ("poses", "pose_covs", "landmarks", "landmark_covs"):
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.info["ess"], b.info["ess"], rtol=1e-12)
    assert not np.array_equal(a.poses, c.poses)


# --- building blocks ---------------------------------------------------------------------
def test_landmark_update_is_filterpys_ekf(seed_world):
    """Each particle's landmark update is a 2-D EKF with the pose held fixed: the same mean,
    covariance and log-likelihood as filterpy's ExtendedKalmanFilter on that landmark."""
    from filterpy.kalman import ExtendedKalmanFilter

    model = seed_world.model(matched=True)
    sensor = model.sensor
    particles = ParticleSet(model, 3, 4, np.zeros(3))
    particles.poses = np.array([[0.0, -5.0, 0.1], [1.0, -4.0, 0.3], [-0.5, -5.5, -0.2]])
    particles.landmark_means[:, 1] = [[19.0, 0.5], [20.5, -0.3], [21.0, 1.0]]
    particles.landmark_covs[:, 1] = [np.diag([0.5, 0.2]), np.array([[1.0, 0.3], [0.3, 0.4]]), np.eye(2)]
    particles.seen[1] = True
    expected = []
    z = np.array([[20.3, 0.05]])
    for pose, mean, cov in zip(particles.poses, particles.landmark_means[:, 1], particles.landmark_covs[:, 1]):
        ekf = ExtendedKalmanFilter(dim_x=2, dim_z=2)
        ekf.x, ekf.P, ekf.R = mean.copy(), cov.copy(), model.obs_noise
        ekf.update(z[0], lambda m: sensor.jacobians(pose, m)[1], lambda m: sensor.h(pose, m),
                   residual=lambda a, b: np.array([a[0] - b[0], se.wrap_angle(a[1] - b[1])]))
        expected.append((ekf.x.copy(), ekf.P.copy(), ekf.log_likelihood))
    log_likelihood = se.FastSLAM(model)._update_landmarks(particles, np.array([1]), z)
    for i, (mean, cov, log_lik) in enumerate(expected):
        np.testing.assert_allclose(particles.landmark_means[i, 1], mean, rtol=1e-10)
        np.testing.assert_allclose(particles.landmark_covs[i, 1], cov, rtol=1e-8, atol=1e-14)
        assert log_likelihood[i] == pytest.approx(log_lik, rel=1e-9)
    assert np.all(particles.landmark_means[:, 0] == 0.0)  # other landmarks untouched



def test_batched_2x2_algebra_matches_numpy(rng):
    a, b = rng.normal(size=(2, 7, 3, 2, 2))
    v = rng.normal(size=(7, 3, 2))
    np.testing.assert_allclose(m2.matmul(a, b), a @ b, atol=1e-12)
    np.testing.assert_allclose(m2.sandwich(a, b), a @ b @ np.swapaxes(a, -1, -2), atol=1e-12)
    inverse, det = m2.inv(a)
    np.testing.assert_allclose(inverse, np.linalg.inv(a), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(det, np.linalg.det(a), atol=1e-12)
    np.testing.assert_allclose(m2.matvec(a, v), (a @ v[..., None])[..., 0], atol=1e-12)
    np.testing.assert_allclose(m2.quadratic_form(v, a), np.einsum("...i,...ij,...j", v, a, v), atol=1e-12)


def test_fastslam2_proposal_is_the_dense_gaussian_update(rng):
    """Woodbury and the determinant lemma give the same numbers as the dense 2K x 2K algebra."""
    n, k = 3, 4
    predicted = rng.normal(size=(n, 3))
    h_pose = rng.normal(size=(n, k, 2, 3))
    innovation = rng.normal(size=(n, k, 2))
    roots = rng.normal(size=(n, k, 2, 2))
    innovation_cov = roots @ np.swapaxes(roots, -1, -2) + 0.5 * np.eye(2)
    q = np.diag([0.3, 0.2, 0.1])
    mean, cov, log_lik = pose_proposal(predicted, h_pose, innovation, innovation_cov, q)
    for i in range(n):
        h = h_pose[i].reshape(2 * k, 3)
        d = np.zeros((2 * k, 2 * k))
        for j in range(k):
            d[2 * j:2 * j + 2, 2 * j:2 * j + 2] = innovation_cov[i, j]
        total = h @ q @ h.T + d
        nu = innovation[i].reshape(-1)
        gain = q @ h.T @ np.linalg.inv(total)
        np.testing.assert_allclose(mean[i], predicted[i] + gain @ nu, atol=1e-10)
        np.testing.assert_allclose(cov[i], q - gain @ h @ q, atol=1e-10)
        dense = -0.5 * (nu @ np.linalg.solve(total, nu) + np.linalg.slogdet(2 * np.pi * total)[1])
        assert log_lik[i] == pytest.approx(dense, rel=1e-10)


# --- bad input ---------------------------------------------------------------------------
def test_bad_configuration_is_rejected(seed_world):
    model = seed_world.model()
    with pytest.raises(TypeError, match="model"):
        se.FastSLAM("not a model")
    for value in (0, -5):
        with pytest.raises(ValueError, match="n_particles"):
            se.FastSLAM(model, n_particles=value)
    for value in (2.5, True, "100"):
        with pytest.raises(TypeError, match="n_particles"):
            se.FastSLAM(model, n_particles=value)
    with pytest.raises(ValueError, match="resampling.*systematic"):
        se.FastSLAM(model, resampling="bogus")
    with pytest.raises(ValueError, match="resample_threshold"):
        se.FastSLAM(model, resample_threshold=1.5)
    with pytest.raises(TypeError, match="resample_threshold"):
        se.FastSLAM(model, resample_threshold="half")
    with pytest.raises(ValueError, match="version"):
        se.FastSLAM(model, version=3)
    with pytest.raises(TypeError, match="version"):
        se.FastSLAM(model, version=True)
    with pytest.raises(TypeError, match="record_particles_at"):
        se.FastSLAM(model, record_particles_at=["last"])
    with pytest.raises(ValueError, match="seed"):
        se.FastSLAM(model, seed=-1)


def test_bad_data_is_rejected(seed_world, seed_data, small_circuit):
    model = seed_world.model()
    with pytest.raises(TypeError, match="data"):
        se.FastSLAM(model, progress=False).run({"controls": seed_data.controls})
    with pytest.raises(ValueError, match="n_landmarks"):
        se.FastSLAM(model, progress=False).run(small_circuit[1])  # model for 4 landmarks, data has 30
    with pytest.raises(ValueError, match="record_particles_at"):
        se.FastSLAM(model, record_particles_at=[40], progress=False).run(seed_data)
    # a dataset corrupted after construction is caught at the boundary
    broken = se.Dataset(start_pose=seed_data.start_pose, controls=seed_data.controls.copy(),
                        obs_step=seed_data.obs_step, obs_landmark=seed_data.obs_landmark, obs_z=seed_data.obs_z.copy())
    broken.obs_z[3, 0] = np.nan
    with pytest.raises(ValueError, match="obs_z"):
        se.FastSLAM(model, progress=False).run(broken)


def test_bad_data_and_model_fail_before_the_filter(seed_data):
    """Shapes, NaN, unknown landmark index and negative noise are refused where they are built."""
    fields = dict(start_pose=seed_data.start_pose, controls=seed_data.controls, obs_step=seed_data.obs_step,
                  obs_landmark=seed_data.obs_landmark, obs_z=seed_data.obs_z, n_landmarks=4)
    with pytest.raises(ValueError, match="controls"):
        se.Dataset(**{**fields, "controls": seed_data.controls[:, :1]})
    z = seed_data.obs_z.copy()
    z[0, 1] = np.nan
    with pytest.raises(ValueError, match="obs_z"):
        se.Dataset(**{**fields, "obs_z": z})
    landmark = seed_data.obs_landmark.copy()
    landmark[0] = 9
    with pytest.raises(ValueError, match="obs_landmark"):
        se.Dataset(**{**fields, "obs_landmark": landmark})
    world = se.scenarios.seed()
    with pytest.raises(ValueError, match="motion_noise"):
        world.model().replace(motion_noise=-np.eye(3))


# --- several measurements of a landmark in a step, gating --------------------------------------
def _doubled(data, model, seed=3):
    """Every measurement twice in its step, the second a fresh draw of the sensor noise."""
    import dataclasses

    rng = np.random.default_rng(seed)
    order = np.repeat(np.arange(data.n_obs), 2)
    truth = model.sensor.h(data.true_poses[data.obs_step[order]], data.true_landmarks[data.obs_landmark[order]])
    z = truth + rng.multivariate_normal(np.zeros(2), model.obs_noise, len(order))
    z[:, 1] = se.wrap_angle(z[:, 1])
    return dataclasses.replace(data, obs_step=data.obs_step[order], obs_landmark=data.obs_landmark[order], obs_z=z)


@pytest.mark.parametrize("version", [1, 2])
def test_repeated_measurements_in_a_step_are_each_used_in_rounds(low_noise, version):
    """A step with two measurements of one landmark equals the same two measurements in two steps
    without motion between them: nothing dropped, nothing mixed (one particle, no motion noise)."""
    import dataclasses

    world, data = low_noise
    model = world.model(matched=True).replace(motion_noise=np.eye(3) * 1e-24)
    doubled = _doubled(data, model)
    # the same measurements with each second one moved to an extra step of zero control
    steps, obs_step = [], []
    for t in range(data.n_steps):
        steps.append(data.controls[t])
        steps.append(np.zeros(2))
    first = doubled.obs_repeat == 0
    obs_step = np.where(first, 2 * doubled.obs_step, 2 * doubled.obs_step + 1)
    order = np.argsort(obs_step, kind="stable")
    split = se.Dataset(start_pose=data.start_pose, controls=np.array(steps), obs_step=obs_step[order],
                       obs_landmark=doubled.obs_landmark[order], obs_z=doubled.obs_z[order],
                       n_landmarks=data.n_landmarks)
    fast = dict(n_particles=1, version=version, seed=0, progress=False)
    together = se.FastSLAM(model, **fast).run(doubled)
    apart = se.FastSLAM(model, **fast).run(split)
    assert together.info["n_rounds"] == 2 and apart.info["n_rounds"] == 1
    np.testing.assert_allclose(together.landmarks, apart.landmarks, atol=1e-8)
    np.testing.assert_allclose(together.landmark_covs, apart.landmark_covs, atol=1e-10)
    np.testing.assert_allclose(together.poses, apart.poses[1::2], atol=1e-8)
    once = se.FastSLAM(model, **fast).run(data)
    seen = data.landmark_observed
    assert np.all(np.trace(together.landmark_covs[seen], axis1=1, axis2=2)
                  < np.trace(once.landmark_covs[seen], axis1=1, axis2=2))


def test_gating_rejects_an_outlier_for_every_particle(low_noise, seed_world):
    """A 5 m range error on a consistent world: gated (and only a handful of others), the map better for it."""
    import dataclasses

    world, data = low_noise
    obs_z = data.obs_z.copy()
    resighting = [k for k in range(data.n_obs) if data.obs_step[k] >= 35
                  and data.obs_landmark[k] in data.obs_landmark[data.obs_step < data.obs_step[k]]]
    bad = resighting[0]
    obs_z[bad, 0] += 5.0
    corrupted = dataclasses.replace(data, obs_z=obs_z)
    model = world.model(matched=True)
    for version in (1, 2):
        gated = se.FastSLAM(model, n_particles=200, version=version, gating=0.9999, progress=False).run(corrupted)
        plain = se.FastSLAM(model, n_particles=200, version=version, progress=False).run(corrupted)
        assert gated.info["gated"][bad] and 1 <= gated.info["n_gated"] <= 5
        assert plain.info["n_gated"] == 0 and np.isnan(plain.info["gate_threshold"])
        j = data.obs_landmark[bad]
        assert (np.linalg.norm(gated.landmarks[j] - data.true_landmarks[j])
                < np.linalg.norm(plain.landmarks[j] - data.true_landmarks[j]))
    model = seed_world.model()
    from_model = se.FastSLAM(model.replace(gate=0.999), progress=False)
    assert from_model.gate_threshold == pytest.approx(13.8155, abs=1e-3)
    assert se.FastSLAM(model, progress=False).gate_threshold is None


def test_the_final_particle_set_travels_with_the_estimate(short_circuit):
    world, data = short_circuit
    est = se.FastSLAM(world.model(), n_particles=40, seed=3, progress=False).run(data)
    cloud = est.posterior
    assert cloud.n_particles == 40 and cloud.weights.sum() == pytest.approx(1.0)
    assert cloud.landmarks.shape == (40, data.n_landmarks, 2)
    # the map is the mixture's mean over this set; the last pose its weighted mean (the last step did not
    # resample here: the set is the one the estimate's last pose was computed from)
    assert not est.info["resampled"][-1]
    np.testing.assert_allclose(cloud.weights @ cloud.poses[:, :2], est.poses[-1, :2], atol=1e-9)
    np.testing.assert_allclose(np.einsum("n,nmk->mk", cloud.weights, cloud.landmarks), est.landmarks, atol=1e-9)
    assert 1.0 <= cloud.effective_sample_size <= 40


# --- FastSLAM 2.0: the gate before the proposal, the iterated proposal --------------------------
def test_fastslam2_gates_against_the_predictive_spread():
    """2.0 gates at the predicted poses, before the motion noise is drawn: the gate must add
    H_s Q H_sᵀ, or it sees a cloud narrower than 1.0's sampled one and rejects good measurements.
    On a sensor more precise than the motion (sd 0.2 m, 0.05 rad against 0.05 m, 0.005 rad) and a
    0.99 gate, 2.0 without that term rejected 31 of 64 true measurements; with it, as 1.0, about 1 %."""
    world = se.scenarios.circuit(60, 20, seed=0, motion_std=(0.2, 0.2, 0.05), obs_std=(0.05, 0.005))
    data = se.simulate(world, seed=0)
    for version in (1, 2):
        est = se.FastSLAM(world.model(), n_particles=100, version=version, gating=0.99, seed=0,
                          progress=False).run(data)
        assert est.info["n_gated"] <= 3, (version, est.info["n_gated"], data.n_obs)


class _NoNoise:
    """Stands in for the generator: draws the proposal's mean."""

    @staticmethod
    def standard_normal(shape):
        return np.zeros(shape)


def _proposal_cost_gradient(fast, particles, pose, predicted, known, z):
    """Gradient of ½‖s − s̄‖²_{Q⁻¹} + ½Σ_j‖z_j − h(s, μ_j)‖²_{S_j⁻¹} at s = ``pose`` (S_j held at s)."""
    _, _, z_hat, h_pose, _, cov = fast._predict_measurements(pose, particles, known)
    residual = fast.model.sensor.residual(z, z_hat)
    step = fast.model.motion.residual(pose, predicted)
    gradient = np.linalg.solve(fast.model.motion_noise, step[0])
    for j in range(len(known)):
        gradient -= h_pose[0, j].T @ np.linalg.solve(cov[0, j], residual[0, j])
    return gradient


def test_iterated_proposal_converges_to_the_pose_map():
    """proposal_iterations > 1 relinearises h at the last proposal mean (Gauss-Newton): after enough
    iterations the mean is the MAP of the pose given the particle's map (the cost's gradient is 0),
    where the single linearisation at the predicted pose (Montemerlo's proposal) leaves a gradient."""
    model = se.scenarios.seed().model(matched=True).replace(motion_noise=np.diag([0.5, 0.5, 0.3]) ** 2)
    truth = np.array([[0.0, 0.0, 0.0]])
    known = np.array([0, 1])
    particles = ParticleSet(model, 1, 2, truth[0])
    particles.landmark_means[0] = [[6.0, 2.0], [3.0, -4.0]]
    particles.landmark_covs[0] = 0.01 * np.eye(2)
    particles.seen[:] = True
    z = model.sensor.h(truth[:, None, :], particles.landmark_means[:, known])[0]
    predicted = np.array([[0.4, -0.3, 0.35]])
    gradients = {}
    for iterations in (1, 20):
        fast = se.FastSLAM(model, n_particles=1, version=2, proposal_iterations=iterations, progress=False)
        mean, log_likelihood = fast._propose_v2(particles, predicted.copy(), known, z, _NoNoise())
        assert np.isfinite(log_likelihood).all()
        gradients[iterations] = np.linalg.norm(_proposal_cost_gradient(fast, particles, mean, predicted, known, z))
    assert gradients[20] < 1e-6 * gradients[1], gradients
    with pytest.raises(ValueError, match="proposal_iterations"):
        se.FastSLAM(model, proposal_iterations=0)


def test_fastslam_imports_its_resampler_when_built_not_in_its_first_run():
    """filterpy's resamplers import scipy.stats (some 0.5 s): FastSLAM loads them when it is built, so that
    its first run's time (and its progress bar, shown for runs over half a second) is the filter's own.
    In a fresh interpreter, where nothing else has imported them."""
    import subprocess
    import sys

    code = ("import sys, slamedu as se; world = se.scenarios.seed(); "
            "before = 'filterpy.monte_carlo' in sys.modules; "
            "se.FastSLAM(world.model(), progress=False); "
            "print(before, 'filterpy.monte_carlo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "True"]
