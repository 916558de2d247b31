"""VariationalSmoother: exactness on a linear-Gaussian world, the mean-field optimum and the
structured family on the seed world, and the claims of lesson 04 ("The seed, reproduced and improved")."""
import numpy as np
import pytest
import torch
from scipy import sparse

import slamedu as se
from linear_world import exact_posterior, linear_world
from slamedu.estimators.variational.precision import NotPositiveDefinite, SlamPrecision
from slamedu.estimators.variational.smoother import VariationalDiverged, VariationalSmoother
from slamedu.factors import FactorGraph

FAMILIES = ("mean-field", "full-rank", "structured")


def fit(model, data, initial=None, **options):
    """``(q, estimate)``: the fitted posterior object (``estimate.posterior``) and the estimate."""
    est = VariationalSmoother(model, progress=False, **options).run(data, initial=initial)
    return est.posterior, est


def blocks(cov, T, M):
    poses = np.stack([cov[3 * t:3 * t + 3, 3 * t:3 * t + 3] for t in range(T)])
    lms = np.stack([cov[3 * T + 2 * j:3 * T + 2 * j + 2, 3 * T + 2 * j:3 * T + 2 * j + 2] for j in range(M)])
    return poses, lms


def flat_var(est):
    return np.concatenate([np.diagonal(est.pose_covs, axis1=1, axis2=2).ravel(),
                           np.diagonal(est.landmark_covs, axis1=1, axis2=2).ravel()])


@pytest.fixture(scope="module")
def linear():
    model, data = linear_world(n_steps=8, n_landmarks=3, unobserved=1)
    mean, cov = exact_posterior(model, data)
    return model, data, mean, cov


@pytest.fixture(scope="module")
def seed_fits(seed_world, seed_data):
    """Gauss-Newton MAP + Laplace, and the three families, with the seed's (mismatched) model."""
    model = seed_world.model()
    gn = se.GaussNewtonSmoother(model, progress=False).run(seed_data)
    fits = {family: fit(model, seed_data, family=family) for family in FAMILIES}
    return model, gn, fits


# --- exactness on the linear-Gaussian world ------------------------------------------------------
def test_mean_field_linear_is_exact(linear):
    """The mean-field optimum of a Gaussian posterior: the exact mean, variances 1 / diag(precision)."""
    model, data, mean, cov = linear
    smoother, est = fit(model, data, family="mean-field")
    precision = np.linalg.inv(cov)
    x = FactorGraph(model, data).pack(est.poses, est.landmarks)
    np.testing.assert_allclose(x, mean, atol=1e-8)
    np.testing.assert_allclose(flat_var(est), 1.0 / np.diag(precision), rtol=1e-8)
    assert est.info["converged"]


@pytest.mark.parametrize("family", ["full-rank", "structured"])
def test_full_rank_and_structured_linear_are_exact(linear, family):
    """Both keep the correlations: their covariance is the exact posterior covariance."""
    model, data, mean, cov = linear
    smoother, est = fit(model, data, family=family)
    np.testing.assert_allclose(smoother.mean, mean, atol=1e-8)
    pose_covs, landmark_covs = blocks(cov, data.n_steps, data.n_landmarks)
    np.testing.assert_allclose(est.pose_covs, pose_covs, atol=1e-10)
    np.testing.assert_allclose(est.landmark_covs, landmark_covs, atol=1e-10)
    if family == "structured":  # the whole joint, not only the blocks
        np.testing.assert_allclose(smoother.family.factor.dense_covariance(), cov, atol=1e-10)
    else:
        np.testing.assert_allclose(smoother.family.covariance(), cov, atol=1e-10)


def test_unobserved_landmark_keeps_its_prior(linear):
    model, data, _, _ = linear
    hidden = np.flatnonzero(~data.landmark_observed)
    assert len(hidden) == 1
    for family in FAMILIES:
        _, est = fit(model, data, family=family)
        np.testing.assert_allclose(est.landmarks[hidden], model.landmark_prior_mean[None], atol=1e-9)
        np.testing.assert_allclose(est.landmark_covs[hidden], model.landmark_prior_std ** 2 * np.eye(2)[None],
                                   rtol=1e-9)


def test_adam_reaches_the_linear_optimum(linear):
    """The seed's optimiser (Adam on mu, log sigma) gets there too on a well-conditioned problem."""
    model, data, mean, cov = linear
    _, est = fit(model, data, optimizer="adam", lr=0.05, max_iterations=3000, n_samples=32)
    assert est.info["converged"]  # the gradient test passed at the smallest learning rate
    x = FactorGraph(model, data).pack(est.poses, est.landmarks)
    mf_std = 1.0 / np.sqrt(np.diag(np.linalg.inv(cov)))
    assert np.max(np.abs(x - mean) / mf_std) < 0.5
    np.testing.assert_allclose(np.sqrt(flat_var(est)), mf_std, rtol=0.1)


# --- the sparse Gaussian algebra -----------------------------------------------------------------
def test_slam_precision_matches_dense_algebra(seed_world, seed_data):
    graph = FactorGraph(seed_world.model(), seed_data)
    jacobian = graph.jacobian(graph.initial_guess())
    information = (jacobian.T @ jacobian).tocsr()
    factor = SlamPrecision(information, graph.n_steps, graph.n_landmarks)
    dense = information.toarray()
    cov = np.linalg.inv(dense)
    assert factor.logdet() == pytest.approx(np.linalg.slogdet(dense)[1], rel=1e-10)
    rhs = np.random.default_rng(0).standard_normal((graph.n_vars, 3))
    np.testing.assert_allclose(factor.solve(rhs), cov @ rhs, rtol=1e-7, atol=1e-12)
    # sample_offsets is a square root of the covariance: D D^T for D = offsets(I) is exactly Sigma
    root = factor.sample_offsets(np.eye(graph.n_vars)).T
    np.testing.assert_allclose(root @ root.T, cov, rtol=1e-6, atol=1e-12)
    pose_covs, landmark_covs = factor.marginals()
    want_poses, want_lms = blocks(cov, graph.n_steps, graph.n_landmarks)
    np.testing.assert_allclose(pose_covs, want_poses, rtol=1e-6, atol=1e-14)
    np.testing.assert_allclose(landmark_covs, want_lms, rtol=1e-6, atol=1e-12)


def test_slam_precision_rejects_bad_matrices(seed_world, seed_data):
    graph = FactorGraph(seed_world.model(), seed_data)
    T, M, n = graph.n_steps, graph.n_landmarks, graph.n_vars
    with pytest.raises(NotPositiveDefinite):
        SlamPrecision(-sparse.eye(n), T, M)
    tied = sparse.lil_matrix(sparse.eye(n))
    tied[0, 3 * (T - 1)] = tied[3 * (T - 1), 0] = 0.1  # the first pose tied to the last: not a chain
    with pytest.raises(ValueError, match="block-tridiagonal"):
        SlamPrecision(tied, T, M)
    with pytest.raises(ValueError, match="shape"):
        SlamPrecision(sparse.eye(n + 1), T, M)


# --- the seed world ----------------------------------------------------------------------------------
def test_mean_field_converges_on_the_seed_world(seed_fits):
    """Converged by the ELBO criterion, within 1 nat of its best, means within 5 cm of the MAP."""
    model, gn, fits = seed_fits
    _, est = fits["mean-field"]
    history = est.info["elbo_history"][est.info["sampled_from"]:]  # the sampled ELBO (phase 2)
    assert est.info["converged"] and est.info["iterations"] < 50
    assert history[-1] >= history.max() - 1.0
    assert np.all(np.isfinite(history))
    distance = np.linalg.norm(est.poses[:, :2] - gn.poses[:, :2], axis=1).max()
    assert distance < 0.05, distance
    assert np.linalg.norm(est.landmarks - gn.landmarks, axis=1).max() < 0.05


def test_mean_field_is_the_true_mean_field_optimum(seed_world, seed_data, seed_fits):
    """Both stationarity conditions of the exact ELBO hold, checked independently of the fit:
    E_q[grad log p] = 0 (large fresh sample) and 1 / sigma_i^2 = E_q[-d^2 log p / dx_i^2]
    with the exact Hessian (torch.func, no Gauss-Newton approximation). The fit's own estimate
    uses n_samples draws, so its error shrinks like 1/sqrt(n_samples): < 1 % with the default 32,
    < 0.5 % with 128, where the Gauss-Newton diagonal alone is more than 1 % off."""
    model, _, fits = seed_fits
    for smoother, tolerance in ((fits["mean-field"][0], 1e-2), (fit(model, seed_data, n_samples=128)[0], 5e-3)):
        graph, q = smoother.graph, smoother.family
        x = torch.as_tensor(q.sample(4096, seed=123)).requires_grad_(True)
        (grad,) = torch.autograd.grad(graph.log_posterior_torch(x).sum(), x)
        # a z-score of the Monte Carlo mean gradient, per coordinate
        z = grad.mean(0).numpy() / (grad.std(0).numpy() / np.sqrt(4096))
        assert np.abs(z).max() < 6.0
        hessian = torch.func.vmap(torch.func.hessian(lambda v: graph.log_posterior_torch(v)))
        diag = torch.diagonal(hessian(torch.as_tensor(q.sample(64, seed=7))), dim1=1, dim2=2).mean(0).numpy()
        error = np.abs(q.precision / -diag - 1)
        assert error.max() < tolerance and np.median(error) < 1e-3
    jacobian = graph.jacobian(q.mean)
    gn_diag = np.asarray((jacobian.T @ jacobian).diagonal())
    assert np.abs(gn_diag / -diag - 1).max() > 1e-2


def test_mean_field_shrinks_the_variance(seed_fits):
    """Lesson 04: every mean-field variance is below the Laplace one; median std ratio about 0.09."""
    model, gn, fits = seed_fits
    _, est = fits["mean-field"]
    ratio = np.sqrt(flat_var(est) / flat_var(gn))
    print(f"mean-field / Laplace std: median {np.median(ratio):.3f}, min {ratio.min():.4f}, max {ratio.max():.3f}")
    assert np.all(ratio < 1.0)
    assert 0.05 < np.median(ratio) < 0.2


def test_structured_equals_full_rank(seed_fits):
    """The structured family's selected-inversion algebra gives the dense family's optimum (same
    updates, dense blocks): the marginals within 1e-6, the means within a micrometre. That both
    are the ELBO optimum, and not Laplace, is tested against independent references in
    tests/estimators/variational/test_gaussian_vi.py."""
    model, gn, fits = seed_fits
    _, structured = fits["structured"]
    _, full = fits["full-rank"]
    np.testing.assert_allclose(structured.pose_covs, full.pose_covs, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(structured.poses, full.poses, atol=1e-6)
    assert structured.info["converged"] and structured.info["iterations"] < 50


def test_seed_needed_its_iterations_conditioning(seed_fits):
    """Lesson 04: the seed's posterior is badly conditioned. Its Laplace stds span a factor > 30,
    and even after scaling each coordinate (what Adam's step sizes do) the curvature's condition
    number exceeds 1e4."""
    model, gn, fits = seed_fits
    std = np.sqrt(flat_var(gn))
    assert std.max() / std.min() > 30
    smoother, est = fits["mean-field"]
    jacobian = smoother.graph.jacobian(smoother.mean)
    information = (jacobian.T @ jacobian).toarray()
    scale = 1.0 / np.sqrt(np.diag(information))
    eigenvalues = np.linalg.eigvalsh(information * scale[:, None] * scale[None])
    assert eigenvalues.max() / eigenvalues.min() > 1e4


def adam_gap(smoother, natural_smoother):
    """The natural mean-field optimum's ELBO minus the Adam fit's, both from 8,192 fresh samples."""
    return natural_smoother.elbo_terms(8192, seed=4)["elbo"] - smoother.elbo_terms(8192, seed=4)["elbo"]


def test_adam_from_the_map_reaches_the_mean_field_optimum(seed_world, seed_data, seed_fits):
    """Lesson 04: the seed's method (Adam, fresh samples each step) on its documented schedule,
    started from the Gauss-Newton MAP, stops by its gradient test at the natural optimizer's
    mean-field optimum: pose means within 5 cm, ELBO within half a nat (the issue asks 1)."""
    model, gn, fits = seed_fits
    natural_smoother, natural = fits["mean-field"]
    smoother, adam = fit(model, seed_data, optimizer="adam", initial=gn)
    assert adam.info["converged"]
    assert np.linalg.norm(adam.poses[:, :2] - natural.poses[:, :2], axis=1).max() < 0.05
    assert abs(adam_gap(smoother, natural_smoother)) < 0.5  # the lesson: "a small fraction of a nat"


def test_adam_from_dead_reckoning_stops_far_below(seed_world, seed_data, seed_fits):
    """Lesson 04: from dead reckoning the same schedule's gradient test passes more than 200 nats
    below the optimum, metres away (its remaining drift, along the chain's soft directions, is
    below the Monte Carlo noise); the natural optimizer started there reaches the optimum."""
    model, gn, fits = seed_fits
    natural_smoother, natural = fits["mean-field"]
    smoother, adam = fit(model, seed_data, optimizer="adam")
    assert adam_gap(smoother, natural_smoother) > 200.0  # the lesson: "hundreds of nats below"
    assert np.linalg.norm(adam.poses[:, :2] - natural.poses[:, :2], axis=1).max() > 1.0
    _, rescued = fit(model, seed_data, initial=adam)
    assert rescued.info["elbo"] == pytest.approx(natural.info["elbo"], abs=0.5)


def test_the_mismatched_model_is_overconfident(seed_world, seed_data, seed_fits):
    """Lesson 04: with the seed's motion sd (0.01 assumed, 0.1 simulated) the errors are many
    reported standard deviations (median > 5, MAP and structured VI) and the path error more than
    halves with the matched model. Matched, Laplace's errors are about one of its standard
    deviations or less (median < 1.2), while structured VI, the ELBO's best Gaussian on this
    curved posterior, is far narrower than Laplace (median spread ratio < 0.5) and its errors are
    more than 1.5 of its standard deviations."""
    _, _, fits = seed_fits
    _, seed_est = fits["structured"]
    _, matched = fit(seed_world.model(matched=True), seed_data, family="structured")
    error = lambda est: np.linalg.norm(est.poses[:, :2] - seed_data.true_poses[:, :2], axis=1)  # noqa: E731
    spread = lambda est: np.sqrt(np.trace(est.pose_covs[:, :2, :2], axis1=1, axis2=2))  # noqa: E731
    rmse = lambda est: np.sqrt(np.mean(error(est) ** 2))  # noqa: E731
    gn_seed = se.GaussNewtonSmoother(seed_world.model(), progress=False).run(seed_data)
    gn_matched = se.GaussNewtonSmoother(seed_world.model(matched=True), progress=False).run(seed_data)
    assert np.median(error(seed_est) / spread(seed_est)) > 5 and np.median(error(gn_seed) / spread(gn_seed)) > 5
    assert rmse(matched) < 0.5 * rmse(seed_est) and rmse(gn_matched) < 0.5 * rmse(gn_seed)
    assert np.median(error(gn_matched) / spread(gn_matched)) < 1.2
    assert np.median(spread(matched) / spread(gn_matched)) < 0.5
    assert np.median(error(matched) / spread(matched)) > 1.5


def test_on_the_wide_matched_posterior_the_mean_field_centre_moves(seed_world, seed_data):
    """Lesson 04: with the matched model the mean-field path lies metres from the structured VI
    one, while with the seed's narrow model it is within centimetres (tested above)."""
    _, structured = fit(seed_world.model(matched=True), seed_data, family="structured")
    _, mean_field = fit(seed_world.model(matched=True), seed_data, family="mean-field")
    shift = np.linalg.norm(mean_field.poses[:, :2] - structured.poses[:, :2], axis=1)
    assert shift.max() > 2.0
    assert mean_field.info["converged"]


def test_wrapping_the_heading_residual_matters(seed_world, seed_data, seed_fits):
    """Lesson 04: the seed's car turns through +-pi; without wrapping the heading residual the
    dead-reckoned start sits 2 pi away at those steps and the fit ends far worse."""
    _, _, fits = seed_fits
    _, wrapped = fits["mean-field"]
    _, unwrapped = fit(seed_world.model(), seed_data, wrap_residuals=False)
    assert unwrapped.info["elbo"] < wrapped.info["elbo"] - 100.0


def test_elbo_terms_add_up(seed_fits):
    """Lesson 04: the motion term is the most negative part of the ELBO; the entropy is negative."""
    _, _, fits = seed_fits
    smoother, est = fits["mean-field"]
    terms = smoother.elbo_terms(n_samples=2048, seed=1)
    assert terms["motion"] < min(terms["observations"], terms["prior"], terms["entropy"])
    assert terms["entropy"] < 0
    assert set(terms) == {"motion", "observations", "prior", "entropy", "elbo"}
    assert terms["elbo"] == pytest.approx(sum(v for k, v in terms.items() if k != "elbo"))
    assert terms["entropy"] == pytest.approx(est.info["entropy"])
    assert terms["elbo"] == pytest.approx(est.info["elbo"], abs=2.0)


def test_posterior_samples(seed_fits, seed_data):
    _, _, fits = seed_fits
    smoother, est = fits["structured"]
    poses, landmarks = smoother.sample(4000, seed=3)
    assert poses.shape == (4000, seed_data.n_steps, 3) and landmarks.shape == (4000, seed_data.n_landmarks, 2)
    assert np.all(np.abs(poses[..., 2]) <= np.pi)
    np.testing.assert_allclose(landmarks.mean(0), est.landmarks, atol=0.05)
    np.testing.assert_allclose(landmarks.std(0), np.sqrt(np.diagonal(est.landmark_covs, axis1=1, axis2=2)),
                               rtol=0.1)
    again, _ = smoother.sample(10, seed=3)
    # the same draws: another batch size may take another BLAS kernel, which changes only the rounding
    np.testing.assert_allclose(again, poses[:10], rtol=0, atol=1e-12)


def test_deterministic_under_seed(seed_world, seed_data):
    runs = [fit(seed_world.model(), seed_data, seed=s)[1] for s in (5, 5, 6)]
    # the same numbers, to rounding (BLAS may take another kernel for another memory alignment)
    np.testing.assert_allclose(runs[0].poses, runs[1].poses, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(runs[0].info["elbo_history"], runs[1].info["elbo_history"], rtol=1e-12)
    assert not np.array_equal(runs[0].poses, runs[2].poses)


@pytest.mark.parametrize("per_call", [3.0, 1 / 7])
def test_sample_batch_in_chunks_changes_only_rounding(seed_world, seed_data, seed_fits, monkeypatch, per_call):
    """On the CPU a long run's samples go through torch a few at a time (here 3 at a time, the last
    chunk short), or, where one sample has more residuals than a call takes, a stretch of the factors at a
    time (here a seventh of one sample's residuals per call): the fit is the whole batch's up to rounding."""
    from slamedu.estimators.variational import log_joint

    _, _, fits = seed_fits
    _, whole = fits["mean-field"]
    graph = FactorGraph(seed_world.model(), seed_data)
    assert 32 * graph.n_residuals <= log_joint.CPU_CHUNK_RESIDUALS  # the seed world's batch is whole
    monkeypatch.setattr(log_joint, "CPU_CHUNK_RESIDUALS", int(per_call * graph.n_residuals))
    _, chunked = fit(seed_world.model(), seed_data)
    np.testing.assert_allclose(chunked.info["elbo_history"], whole.info["elbo_history"], rtol=1e-12)
    for name in ("poses", "pose_covs", "landmarks", "landmark_covs"):
        np.testing.assert_allclose(getattr(chunked, name), getattr(whole, name), rtol=1e-9, atol=1e-14)


def test_init_from_an_estimate(seed_world, seed_data, seed_fits):
    """Starting from a good estimate (here the MAP) converges to the same optimum, faster."""
    _, gn, fits = seed_fits
    _, cold = fits["mean-field"]
    _, warm = fit(seed_world.model(), seed_data, initial=gn)
    assert warm.info["iterations"] < cold.info["iterations"]
    np.testing.assert_allclose(warm.poses[:, :2], cold.poses[:, :2], atol=1e-3)


# --- failures ---------------------------------------------------------------------------------------
def test_divergence_raises_with_a_hint(seed_world, seed_data):
    with pytest.raises(VariationalDiverged, match="lower lr"):
        fit(seed_world.model(), seed_data, optimizer="adam", lr=1e4, max_iterations=200)
    far = se.GaussNewtonSmoother(seed_world.model(), progress=False).run(seed_data)
    broken = se.Estimate(poses=far.poses, pose_covs=far.pose_covs, landmarks=far.landmarks * 1e160,
                         landmark_covs=far.landmark_covs, method="broken", kind="smoother")
    with pytest.raises(VariationalDiverged, match="initial"):
        fit(seed_world.model(), seed_data, initial=broken)


@pytest.mark.parametrize("options, match", [
    (dict(family="gaussian-mixture"), "family"),
    (dict(optimizer="sgd"), "optimizer"),
    (dict(family="structured", optimizer="adam"), "optimizer"),
    (dict(n_samples=0), "n_samples"),
    (dict(n_samples=7), "n_samples"),
    (dict(lr=-0.1), "lr"),
    (dict(lr=float("nan")), "lr"),
    (dict(tolerance=0.0), "tolerance"),
    (dict(max_iterations=0), "max_iterations"),
    (dict(dtype=torch.int64), "dtype"),
])
def test_bad_configuration(seed_world, options, match):
    with pytest.raises(ValueError, match=match):
        VariationalSmoother(seed_world.model(), **options)


def test_bad_input(seed_world, seed_data, small_circuit):
    with pytest.raises(TypeError, match="model"):
        VariationalSmoother("seed")
    smoother = VariationalSmoother(seed_world.model(), progress=False)
    with pytest.raises(ValueError, match="initial"):
        smoother.run(seed_data, initial=np.zeros(3))
    with pytest.raises(TypeError, match="data"):
        smoother.run({"controls": seed_data.controls})
    circuit_world, circuit_data = small_circuit
    with pytest.raises(ValueError, match="n_landmarks"):  # model for 4 landmarks, data with 30
        smoother.run(circuit_data)
    gn = se.GaussNewtonSmoother(seed_world.model(), progress=False).run(seed_data)
    short = seed_data.truncate(10)
    with pytest.raises(ValueError, match="initial"):
        smoother.run(short, initial=gn)
    with pytest.raises(ValueError, match="structured"):
        VariationalSmoother(circuit_world.model(), family="full-rank", progress=False).run(
            se.simulate(se.scenarios.circuit(1000, 30, seed=1), seed=1))


def test_progress_off_is_quiet_and_on_shows_a_bar(seed_world, seed_data, capsys):
    fit(seed_world.model(), seed_data)
    assert capsys.readouterr().err == ""
    VariationalSmoother(seed_world.model(), optimizer="adam", max_iterations=400, progress=True).run(seed_data)
    err = capsys.readouterr().err
    assert "VI mean-field" in err or err == ""  # tqdm prints only for runs longer than half a second


def test_float32_and_device_argument(seed_world, seed_data):
    _, est64 = fit(seed_world.model(), seed_data, device="cpu")
    _, est32 = fit(seed_world.model(), seed_data, device=torch.device("cpu"), dtype=torch.float32)
    assert np.linalg.norm(est32.poses[:, :2] - est64.poses[:, :2], axis=1).max() < 0.05


def test_bad_device_is_a_clear_error(seed_world):
    """The suite runs on the CPU; asking for a device torch cannot use fails at construction."""
    with pytest.raises(ValueError, match="device: 'gpu0' is not a torch device"):
        VariationalSmoother(seed_world.model(), device="gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="device: 'cuda' was asked for"):
            VariationalSmoother(seed_world.model(), device="cuda")
    else:  # on a machine with a GPU, the GPU fit equals the CPU fit
        data = se.simulate(seed_world, seed=0)
        _, cpu = fit(seed_world.model(), data)
        _, gpu = fit(seed_world.model(), data, device="cuda")
        np.testing.assert_allclose(gpu.poses, cpu.poses, atol=1e-6)


def test_the_natural_optimizer_counts_its_evaluations(small_circuit):
    """info["evaluations"]: per phase, at least one evaluation to start and two per iteration (the new
    precision, then the trial mean), more when the line search halves the step."""
    world, data = small_circuit
    model = world.model()
    est = se.VariationalSmoother(model, family="mean-field", progress=False).run(
        data, initial=se.EKFSLAM(model, progress=False).run(data))
    at_mean = est.info["sampled_from"] - 1
    phases = (at_mean, est.info["iterations"] - at_mean)
    assert len(est.info["evaluations"]) == 2
    for evaluated, iterations in zip(est.info["evaluations"], phases):
        assert evaluated >= 1 + 2 * iterations
