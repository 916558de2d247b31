"""GaussNewtonSmoother: exact on a linear-Gaussian world, optimal on the seed world, Laplace marginals
equal to the dense inverse, wrapped heading residuals, bad input and divergence."""
import warnings

import numpy as np
import pytest
import torch

import slamedu as se
from slamedu.estimators.smoothers.gauss_newton import GaussNewtonSmoother
from slamedu.estimators.smoothers.laplace import laplace_marginals
from slamedu.factors import FactorGraph

from linear_world import exact_posterior, linear_world


def _blocks(cov, n_steps, n_landmarks):
    """Diagonal 3x3 pose and 2x2 landmark blocks of a dense joint covariance."""
    t, j = np.arange(n_steps), np.arange(n_landmarks)
    pose = cov[:3 * n_steps, :3 * n_steps].reshape(n_steps, 3, n_steps, 3)[t, :, t, :]
    lm = cov[3 * n_steps:, 3 * n_steps:].reshape(n_landmarks, 2, n_landmarks, 2)[j, :, j, :]
    return pose, lm


@pytest.fixture(scope="module")
def linear():
    model, data = linear_world(n_steps=8, n_landmarks=3, seed=0, unobserved=1)
    return model, data, *exact_posterior(model, data)


@pytest.fixture(scope="module")
def seed_map(seed_world, seed_data):
    """The MAP under the seed notebook's model (motion sd 0.01 assumed, 0.1 simulated)."""
    return GaussNewtonSmoother(seed_world.model(), tolerance=1e-12, progress=False).run(seed_data)


# --- exactness on a linear-Gaussian problem -------------------------------------------------
@pytest.mark.filterwarnings("ignore:GaussNewtonSmoother. not converged")  # max_iterations=1 on purpose
def test_linear_gaussian_exact_in_one_step(linear):
    model, data, mean, cov = linear
    est = GaussNewtonSmoother(model, strategy="none", max_iterations=1, progress=False).run(data)
    assert est.info["iterations"] == 1
    np.testing.assert_allclose(est.info["x"], mean, atol=1e-9)
    poses, landmarks = FactorGraph(model, data).unpack(mean)
    np.testing.assert_allclose(est.poses, poses, atol=1e-9)
    np.testing.assert_allclose(est.landmarks, landmarks, atol=1e-9)
    pose_cov, lm_cov = _blocks(cov, data.n_steps, data.n_landmarks)
    np.testing.assert_allclose(est.pose_covs, pose_cov, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(est.landmark_covs, lm_cov, rtol=1e-9, atol=1e-12)


def test_linear_gaussian_laplace_covariance_is_the_exact_covariance(linear):
    model, data, mean, cov = linear
    smoother = GaussNewtonSmoother(model, progress=False)
    est = smoother.run(data)
    # damped: a few steps; converged means the remaining gain f(x) - f(x*) = (x - x*)^T H (x - x*) / 2
    # (exact for a linear problem, and what info["predicted_decrease"] reports) is below tolerance.
    gap = est.info["x"] - mean
    remaining = 0.5 * gap @ np.linalg.solve(cov, gap)
    assert est.info["converged"]
    assert remaining <= smoother.tolerance * max(est.info["objective"], 1.0)
    assert remaining == pytest.approx(est.info["predicted_decrease"], rel=1e-4, abs=1e-15)
    np.testing.assert_allclose(smoother.laplace_covariance(data, est), cov, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(smoother.information_matrix(data, mean).toarray(), np.linalg.inv(cov),
                               rtol=1e-8, atol=1e-8)


def test_unobserved_landmark_keeps_the_prior(linear):
    model, data, _, _ = linear
    est = GaussNewtonSmoother(model, progress=False).run(data)
    hidden = ~data.landmark_observed
    assert hidden.sum() == 1
    np.testing.assert_allclose(est.landmarks[hidden], [model.landmark_prior_mean], atol=1e-9)
    np.testing.assert_allclose(est.landmark_covs[hidden][0], model.landmark_prior_std ** 2 * np.eye(2), rtol=1e-9)


# --- the seed world --------------------------------------------------------------------------
def test_seed_map_satisfies_the_optimality_conditions(seed_world, seed_data, seed_map):
    """Independently of the numpy Jacobian: torch autograd of 0.5 ||r||^2 at the MAP is ~0, and the
    Newton decrement g^T H^{-1} g with the exact (torch) Hessian is far below a nat."""
    graph = FactorGraph(seed_world.model(), seed_data)

    def objective(x):
        return 0.5 * (graph.residuals_torch(x) ** 2).sum()

    def grad_at(x):
        x = torch.tensor(x, requires_grad=True)
        return torch.autograd.grad(objective(x), x)[0].numpy()

    g_map, g_start = grad_at(seed_map.info["x"]), grad_at(graph.initial_guess())
    assert np.abs(g_map).max() < 1e-8 * np.abs(g_start).max()
    hessian = torch.autograd.functional.hessian(objective, torch.tensor(seed_map.info["x"])).numpy()
    assert np.linalg.eigvalsh(hessian).min() > 0  # a strict local minimum
    assert g_map @ np.linalg.solve(hessian, g_map) < 1e-8
    assert seed_map.info["converged"]
    assert seed_map.info["gradient_norm"] == pytest.approx(np.abs(g_map).max(), rel=1e-3, abs=1e-9)


def test_seed_map_rmse_as_quoted_and_beats_dead_reckoning(seed_world, seed_data, seed_map):
    """Issue 5 and lesson 04: under the seed's model the MAP trajectory RMSE is 2.30 m; dead reckoning
    is about four times worse; the matched model's MAP is better still (below 1 m)."""
    summary = se.metrics.summary(seed_map, seed_data)
    dead = se.metrics.dead_reckoning_summary(seed_data)["pose_rmse"]
    assert summary["pose_rmse"] == pytest.approx(2.30, abs=0.01)
    assert dead > 3 * summary["pose_rmse"]
    matched = GaussNewtonSmoother(seed_world.model(matched=True), progress=False).run(seed_data)
    assert se.metrics.summary(matched, seed_data)["pose_rmse"] < 1.0
    assert matched.info["converged"]


def test_seed_laplace_marginals_equal_the_dense_inverse(seed_world, seed_data, seed_map):
    smoother = GaussNewtonSmoother(seed_world.model(), progress=False)
    cov = smoother.laplace_covariance(seed_data, seed_map)
    pose_cov, lm_cov = _blocks(cov, seed_data.n_steps, seed_data.n_landmarks)
    np.testing.assert_allclose(seed_map.pose_covs, pose_cov, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(seed_map.landmark_covs, lm_cov, rtol=1e-7, atol=1e-12)


def test_laplace_posterior_information_is_j_transpose_j_at_the_map(seed_world, seed_data, seed_map):
    """Formed only when read (the dense path never needs it): the information at the MAP, and the
    dense factor's pose-pair and pose-landmark blocks are those of its inverse."""
    posterior = seed_map.posterior
    assert callable(posterior.information_source)
    expected = FactorGraph(seed_world.model(), seed_data).information(seed_map.info["x"])
    np.testing.assert_allclose(posterior.information.toarray(), expected.toarray(), rtol=1e-12, atol=1e-12)
    assert posterior.information is posterior.information  # formed once
    cov = np.linalg.inv(expected.toarray())
    T, s = seed_data.n_steps, posterior.factor.structure
    blocks = posterior.factor.marginal_blocks()
    poses = cov[: 3 * T, : 3 * T].reshape(T, 3, T, 3)
    np.testing.assert_allclose(blocks.pose_pair, poses[np.arange(T - 1), :, np.arange(1, T), :], rtol=1e-7, atol=1e-12)
    cross = cov[: 3 * T, 3 * T:].reshape(T, 3, -1, 2)[s.obs_step, :, s.obs_landmark, :]
    np.testing.assert_allclose(blocks.pose_landmark, cross, rtol=1e-7, atol=1e-12)


def test_marginals_on_a_circuit_equal_the_dense_inverse(small_circuit):
    world, data = small_circuit
    graph = FactorGraph(world.model(), data)
    information = graph.information(graph.initial_guess())
    pose_covs, lm_covs = laplace_marginals(information, data.n_steps, data.n_landmarks)
    pose_cov, lm_cov = _blocks(np.linalg.inv(information.toarray()), data.n_steps, data.n_landmarks)
    np.testing.assert_allclose(pose_covs, pose_cov, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(lm_covs, lm_cov, rtol=1e-6, atol=1e-10)


def test_a_one_step_run(seed_world, seed_data):
    """The chain recursions' edge case: T = 1 (no motion factor between poses)."""
    data = seed_data.truncate(1)
    smoother = GaussNewtonSmoother(seed_world.model(), progress=False)
    est = smoother.run(data)
    pose_cov, lm_cov = _blocks(smoother.laplace_covariance(data, est), 1, data.n_landmarks)
    np.testing.assert_allclose(est.pose_covs, pose_cov, rtol=1e-7, atol=1e-14)
    np.testing.assert_allclose(est.landmark_covs, lm_cov, rtol=1e-7, atol=1e-14)


def test_estimate_fields_and_info(seed_world, seed_data, seed_map):
    assert seed_map.kind == "smoother" and seed_map.runtime_s > 0
    info = seed_map.info
    history = info["objective_history"]
    assert len(history) == info["iterations"] + 1 == len(info["lambda_history"]) + 1
    assert np.all(np.diff(history) <= 0)  # Levenberg-Marquardt only takes steps that decrease f
    assert info["objective"] == pytest.approx(FactorGraph(seed_world.model(), seed_data).objective(info["x"]))
    assert np.all(np.linalg.eigvalsh(seed_map.pose_covs) > 0)


def test_start_from_an_ekf_estimate_reaches_the_same_map(seed_world, seed_data, seed_map):
    model = seed_world.model()
    ekf = se.EKFSLAM(model, progress=False).run(seed_data)
    est = GaussNewtonSmoother(model, tolerance=1e-12, progress=False).run(seed_data, initial=ekf)
    np.testing.assert_allclose(est.poses, seed_map.poses, atol=1e-5)
    np.testing.assert_allclose(est.landmarks, seed_map.landmarks, atol=1e-5)


def test_sparse_and_dense_solves_agree(small_circuit, monkeypatch):
    """The sparse core (large problems) and the dense Cholesky path (small ones) give one MAP."""
    from slamedu.linalg import structure as sparse_core

    world, data = small_circuit
    # exact steps on both sides (the dense path never reuses a factorisation)
    sparse_est = GaussNewtonSmoother(world.model(), reuse_factorisation=False, progress=False).run(data)
    monkeypatch.setattr(sparse_core, "DENSE_LIMIT", 10 ** 6)
    dense_est = GaussNewtonSmoother(world.model(), progress=False).run(data)
    assert dense_est.posterior.factor.__class__.__name__ == "DenseCholesky"
    assert sparse_est.posterior.factor.__class__.__name__ == "SlamCholesky"
    assert sparse_est.info["iterations"] == dense_est.info["iterations"]
    np.testing.assert_allclose(sparse_est.info["x"], dense_est.info["x"], atol=1e-7)


# --- wrapped heading residuals ------------------------------------------------------------
def test_unwrapped_heading_residual_needs_more_iterations_and_ends_worse():
    """Lesson 04: leaving the heading residual unwrapped (as the seed does) on a run that crosses
    +-pi several times needs about twice the iterations and stops at a far worse point."""
    world = se.scenarios.circuit(200, 30, seed=1)
    data = se.simulate(world, seed=1)
    crossings = np.sum(np.abs(np.diff(data.true_poses[:, 2])) > np.pi)
    assert crossings >= 3
    wrapped = GaussNewtonSmoother(world.model(), progress=False).run(data)
    unwrapped = GaussNewtonSmoother(world.model(), wrap_residuals=False, progress=False).run(data)
    assert unwrapped.info["iterations"] >= 1.5 * wrapped.info["iterations"]
    assert unwrapped.info["objective"] > 10 * wrapped.info["objective"]
    assert se.metrics.summary(unwrapped, data)["pose_rmse"] > 5 * se.metrics.summary(wrapped, data)["pose_rmse"]


# --- bad input, non-convergence, divergence ------------------------------------------------
@pytest.mark.parametrize("kwargs, error, match", [
    (dict(max_iterations=0), ValueError, "max_iterations"),
    (dict(max_iterations=2.5), TypeError, "max_iterations"),
    (dict(tolerance=-1.0), ValueError, "tolerance"),
    (dict(strategy="newton"), ValueError, "strategy"),
    (dict(initial_lambda=0.0), ValueError, "initial_lambda"),
    (dict(max_lambda_decrease=0.5), ValueError, "max_lambda_decrease"),
])
def test_bad_configuration(seed_world, kwargs, error, match):
    with pytest.raises(error, match=match):
        GaussNewtonSmoother(seed_world.model(), **kwargs)


def test_bad_model_and_data(seed_world, seed_data, small_circuit):
    with pytest.raises(TypeError, match="model"):
        GaussNewtonSmoother("seed")
    smoother = GaussNewtonSmoother(seed_world.model(), progress=False)
    with pytest.raises(TypeError, match="data"):
        smoother.run(seed_data.controls)
    with pytest.raises(ValueError, match="n_landmarks"):
        smoother.run(small_circuit[1])  # a 30-landmark dataset for a 4-landmark model
    with pytest.raises(ValueError, match="initial"):
        smoother.run(seed_data, initial=np.zeros(5))
    for bad in ("zeros", [0.0, np.nan], np.zeros((2, 3))):
        with pytest.raises(ValueError, match="initial"):
            smoother.run(seed_data, initial=bad)
    wrong_size = GaussNewtonSmoother(small_circuit[0].model(), progress=False).run(small_circuit[1])
    with pytest.raises(ValueError, match="initial"):
        smoother.run(seed_data, initial=wrong_size)
    with pytest.raises(ValueError, match="x"):
        smoother.laplace_covariance(seed_data, np.zeros(3))


def test_dense_covariance_refused_for_large_problems(monkeypatch, seed_world, seed_data, seed_map):
    from slamedu.estimators import posteriors

    monkeypatch.setattr(posteriors, "DENSE_COVARIANCE_LIMIT", 10)
    with pytest.raises(ValueError, match="too many"):
        GaussNewtonSmoother(seed_world.model()).laplace_covariance(seed_data, seed_map)


def test_not_converging_warns(seed_world, seed_data):
    with pytest.warns(RuntimeWarning, match="not converged"):
        est = GaussNewtonSmoother(seed_world.model(), max_iterations=2, progress=False).run(seed_data)
    assert not est.info["converged"] and est.info["iterations"] == 2


def test_divergence_raises_with_a_hint(seed_world, seed_data):
    """A landmark placed exactly on a pose that sees it: the range Jacobian is 0/0."""
    graph = FactorGraph(seed_world.model(), seed_data)
    x0 = graph.initial_guess()
    t, j = seed_data.obs_step[0], seed_data.obs_landmark[0]
    x0[graph.landmark_index(j)] = x0[graph.pose_index(t)[:2]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy's 0/0 warning
        with pytest.raises(FloatingPointError, match="Hint"):
            GaussNewtonSmoother(seed_world.model(), progress=False).run(seed_data, initial=x0)


# --- the stopping rule and the strategies (issues 11 and 13) ----------------------------------
@pytest.mark.filterwarnings("ignore:GaussNewtonSmoother. not converged")
def test_a_tiny_decrease_is_not_convergence(seed_world, seed_data, seed_map):
    """The old rule stopped as converged when one heavily damped step barely decreased the objective;
    the new one says how far from optimal the answer still is."""
    stuck = GaussNewtonSmoother(seed_world.model(), strategy="levenberg-marquardt", initial_lambda=1e6, max_lambda_decrease=1.0,
                                max_iterations=5, progress=False).run(seed_data)
    history = stuck.info["objective_history"]
    assert abs(history[-1] - history[-2]) <= 1e-3 * history[-1]  # the old rule would have said converged
    assert not stuck.info["converged"]
    assert stuck.info["stop_reason"].startswith("max_iterations reached")
    assert stuck.info["objective"] > 1.5 * seed_map.info["objective"]
    assert stuck.info["scaled_gradient"] > 1e3 * 1e-3  # far above the default gradient_tolerance


def test_converged_means_the_optimality_test_passed(seed_world, seed_data, seed_map):
    info = seed_map.info
    assert info["converged"] and info["stop_reason"].startswith("converged")
    assert info["scaled_gradient"] <= 1e-3
    assert info["predicted_decrease"] <= 1e-12 * max(info["objective"], 1.0)


@pytest.mark.parametrize("strategy", ["dogleg", "levenberg-marquardt", "none"])
def test_every_strategy_reaches_the_same_map(small_circuit, strategy):
    world, data = small_circuit
    reference = GaussNewtonSmoother(world.model(), tolerance=1e-12, progress=False).run(data)
    est = GaussNewtonSmoother(world.model(), strategy=strategy, progress=False).run(data)
    assert est.info["converged"] and est.info["strategy"] == strategy
    assert abs(est.info["objective"] - reference.info["objective"]) <= 1e-7 * reference.info["objective"]
    np.testing.assert_allclose(est.poses, reference.poses, atol=1e-3)


def test_dogleg_factorises_once_per_iteration(small_circuit):
    """Rejected dogleg steps only shrink the trust region: no refactorisation (LM refactorises each)."""
    world, data = small_circuit
    dogleg = GaussNewtonSmoother(world.model(), strategy="dogleg", progress=False,
                                 reuse_factorisation=False).run(data)
    assert dogleg.info["n_factorisations"] == dogleg.info["iterations"] + 1  # + the one at the MAP
    assert dogleg.info["n_cg_steps"] == 0
    assert len(dogleg.info["radius_history"]) == dogleg.info["iterations"]
    lm = GaussNewtonSmoother(world.model(), strategy="levenberg-marquardt", progress=False).run(data)
    assert lm.info["n_factorisations"] >= lm.info["iterations"] + lm.info["n_rejected"]


@pytest.mark.parametrize("strategy", ["dogleg", "none"])
def test_reusing_the_factorisation_reaches_the_same_map_with_fewer_factorisations(small_circuit, strategy):
    """Steps by conjugate gradients preconditioned with the last factorisation: the same optimum,
    confirmed on a fresh factorisation at the MAP."""
    world, data = small_circuit
    model = world.model()
    fresh = GaussNewtonSmoother(model, strategy=strategy, reuse_factorisation=False, progress=False).run(data)
    reused = GaussNewtonSmoother(model, strategy=strategy, progress=False).run(data)
    assert reused.info["converged"] and fresh.info["converged"]
    assert reused.info["n_cg_steps"] >= 1 and reused.info["cg_iterations"] >= reused.info["n_cg_steps"]
    assert reused.info["n_factorisations"] + reused.info["n_cg_steps"] == reused.info["iterations"] + 1
    assert reused.info["n_factorisations"] < fresh.info["n_factorisations"]
    assert abs(reused.info["objective"] - fresh.info["objective"]) <= 1e-8 * fresh.info["objective"]
    # both within the stopping rule's slack of the optimum (a flat direction moves ~0.5 mm at 1e-8)
    np.testing.assert_allclose(reused.poses, fresh.poses, atol=1e-3)
    np.testing.assert_allclose(reused.pose_covs, fresh.pose_covs, rtol=1e-2, atol=1e-3 * np.abs(fresh.pose_covs).max())
    assert reused.info["predicted_decrease"] <= 1e-8 * reused.info["objective"]  # judged on the fresh factor


def test_preconditioned_conjugate_gradients():
    from slamedu.linalg.cg import preconditioned_cg

    rng = np.random.default_rng(0)
    root = rng.standard_normal((40, 40))
    matrix = root @ root.T + 40 * np.eye(40)
    near = matrix + 0.5 * np.diag(rng.random(40))  # a nearby matrix's inverse as the preconditioner
    rhs = rng.standard_normal(40)
    x, iterations, ok = preconditioned_cg(lambda v: matrix @ v, rhs, lambda v: np.linalg.solve(near, v), 1e-10, 40)
    assert ok and 0 < iterations < 40
    np.testing.assert_allclose(x, np.linalg.solve(matrix, rhs), rtol=1e-8)
    _, iterations, ok = preconditioned_cg(lambda v: matrix @ v, rhs, lambda v: v / 40.0, 1e-12, 2)
    assert not ok and iterations == 2  # a poor preconditioner and too few iterations: says so


def test_strategy_is_checked(seed_world):
    assert GaussNewtonSmoother(seed_world.model(), strategy="none").strategy == "none"
    with pytest.raises(ValueError, match="strategy"):
        GaussNewtonSmoother(seed_world.model(), strategy="newton")


def test_same_optimum_from_dead_reckoning_and_from_the_ekf():
    """Issue 11: both starts reach one optimum (relative objective difference below 1e-6)."""
    world = se.scenarios.circuit(600, 40, seed=2)
    data = se.simulate(world, seed=2)
    model = world.model()
    ekf = se.EKFSLAM(model, progress=False).run(data)
    for strategy in ("dogleg", "levenberg-marquardt"):
        a = GaussNewtonSmoother(model, strategy=strategy, progress=False).run(data)
        b = GaussNewtonSmoother(model, strategy=strategy, progress=False).run(data, initial=ekf)
        assert a.info["converged"] and b.info["converged"]
        assert abs(a.info["objective"] - b.info["objective"]) < 1e-6 * b.info["objective"]


# --- robust observation losses (issue 11) ------------------------------------------------------
def _robust(model, loss, scale=None):
    import dataclasses

    return dataclasses.replace(model, obs_loss=loss, obs_loss_scale=scale)


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_robust_objective_torch_numpy_and_gradient_agree(small_circuit, loss):
    world, data = small_circuit
    graph = FactorGraph(_robust(world.model(), loss), data)
    x = graph.initial_guess() + np.random.default_rng(0).normal(0, 0.05, graph.n_vars)
    xt = torch.tensor(x, requires_grad=True)
    log_p = graph.log_posterior_torch(xt)
    assert float(log_p) == pytest.approx(graph.log_normaliser - graph.objective(x), rel=1e-12)
    (grad,) = torch.autograd.grad(-log_p, xt)
    np.testing.assert_allclose(graph.gradient(x), grad.numpy(), rtol=1e-8, atol=1e-8)
    objective, _, _ = graph.linearise(x)
    assert objective == pytest.approx(graph.objective(x))
    plain = FactorGraph(world.model(), data)
    assert graph.objective(x) < plain.objective(x)  # a robust loss is below the quadratic


@pytest.mark.parametrize("loss", ["gaussian", "huber", "cauchy"])
def test_normal_equations_summed_by_factor_are_the_sparse_ones(seed_world, seed_data, loss):
    """The small-problem path (H summed factor by factor, dense) equals J^T J and J^T r."""
    graph = FactorGraph(_robust(seed_world.model(), loss) if loss != "gaussian" else seed_world.model(), seed_data)
    x = graph.initial_guess() + np.random.default_rng(1).normal(0, 0.05, graph.n_vars)
    objective, residuals, jacobian = graph.linearise(x)
    dense_objective, dense_residuals, gradient, hessian = graph.normal_equations(x)
    assert dense_objective == objective == pytest.approx(graph.objective(x), rel=1e-14)
    np.testing.assert_allclose(dense_residuals, residuals, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(gradient, jacobian.T @ residuals, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(hessian, (jacobian.T @ jacobian).toarray(), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(hessian, hessian.T, rtol=1e-14, atol=1e-14)  # symmetric to rounding
    assert graph.objective_of(graph.residuals(x)) == objective


def test_huber_with_a_huge_scale_is_the_gaussian_map(small_circuit):
    world, data = small_circuit
    gaussian = GaussNewtonSmoother(world.model(), progress=False).run(data)
    huber = GaussNewtonSmoother(_robust(world.model(), "huber", 1e6), progress=False).run(data)
    np.testing.assert_allclose(huber.info["x"], gaussian.info["x"], atol=1e-9)
    assert huber.info["objective"] == pytest.approx(gaussian.info["objective"], rel=1e-12)


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_a_gross_outlier_moves_the_robust_map_far_less(small_circuit, loss):
    world, data = small_circuit
    model = world.model()
    z = data.obs_z.copy()
    z[::25, 0] += 10.0  # every 25th range 10 m (hundreds of sd) too long
    corrupted = se.Dataset(start_pose=data.start_pose, controls=data.controls, obs_step=data.obs_step,
                           obs_landmark=data.obs_landmark, obs_z=z, true_poses=data.true_poses,
                           true_landmarks=data.true_landmarks, dead_reckoning=data.dead_reckoning)
    clean = GaussNewtonSmoother(model, progress=False).run(data)
    moved = {}
    for name, m in (("gaussian", model), (loss, _robust(model, loss))):
        est = GaussNewtonSmoother(m, strategy="dogleg", max_iterations=200, progress=False).run(corrupted)
        moved[name] = np.sqrt(np.mean(np.sum((est.poses[:, :2] - clean.poses[:, :2]) ** 2, axis=1)))
    assert moved["gaussian"] > 0.3
    assert moved[loss] < 0.1 * moved["gaussian"]


# --- stretch by stretch from dead reckoning (issue 11: the same optimum from either start) ----------------
@pytest.mark.parametrize("robot", [2, 3])
def test_dead_reckoning_reaches_the_ekf_start_optimum_on_recorded_runs(robot):
    """MR.CLAM robot 3's dead reckoning keeps its heading over 1 rad off for hundreds of steps: one batch
    solve from it ends in another local optimum; solving it 400 steps at a time, each stretch localised
    against the map so far, then the whole run, reaches the EKF start's."""
    run = se.datasets.mrclam(6, robot=robot)
    model, data = run.model(), run.data
    from_ekf = GaussNewtonSmoother(model, progress=False).run(data, initial=se.EKFSLAM(model, progress=False).run(data))
    grown = GaussNewtonSmoother(model, progress=False).run(data)
    assert grown.info["incremental_stages"] == -(-data.n_steps // 400)  # every stretch, the last partial one too
    assert grown.info["converged"] and from_ekf.info["converged"]
    assert abs(grown.info["objective"] - from_ekf.info["objective"]) < 1e-6 * from_ekf.info["objective"]
    if robot == 3:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            batch = GaussNewtonSmoother(model, incremental=None, progress=False).run(data)
        assert batch.info["objective"] > 1.2 * from_ekf.info["objective"]  # the wrong local optimum
    assert se.metrics.ate(grown, data) < 0.18  # the target, against the Vicon truth


def test_growing_prefixes_are_bad_configuration_checked(seed_world):
    with pytest.raises(ValueError, match="incremental"):
        GaussNewtonSmoother(seed_world.model(), incremental=0)
    with pytest.raises(TypeError, match="incremental_iterations"):
        GaussNewtonSmoother(seed_world.model(), incremental_iterations=1.5)
