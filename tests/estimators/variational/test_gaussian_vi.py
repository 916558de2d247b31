"""Exactly sparse Gaussian VI (the structured and full-rank families), each checked against a
reference computed without it: moments of N(0, I), a dense inverse, a brute-force full-rank VI by
Adam, random-walk Metropolis, the exact Hessian by autograd, and calibration against the truth."""
import numpy as np
import pytest
import torch

import slamedu as se
from nongaussian_world import banana_world, brute_force_full_rank_vi, random_walk_metropolis, sampled_elbo
from slamedu.estimators.variational.expectations import cubature_rule, marginal_blocks
from slamedu.estimators.variational.smoother import VariationalSmoother
from slamedu.estimators.variational.families import FullRank, Structured
from slamedu.factors import FactorGraph


def fit(model, data, **options):
    """``(q, estimate)``: the fitted posterior object (``estimate.posterior``) and the estimate."""
    est = VariationalSmoother(model, progress=False, **options).run(data)
    return est.posterior, est


def laplace(model, data):
    """MAP and Gauss-Newton covariance (the Laplace Gaussian), dense."""
    gn = se.GaussNewtonSmoother(model, progress=False).run(data)
    graph = FactorGraph(model, data)
    x = graph.pack(gn.poses, gn.landmarks)
    jacobian = graph.jacobian(x)
    return graph, x, np.linalg.inv((jacobian.T @ jacobian).toarray())


@pytest.mark.parametrize("dim", [2, 3, 5, 6])
def test_cubature_rule_integrates_degree_five(dim):
    """Every monomial of degree <= 5 of N(0, I) (odd ones vanish; E x^2 = 1, E x^4 = 3, E x^2 y^2 = 1)."""
    points, weights = cubature_rule(dim)
    assert len(points) == 2 * dim**2 + 1
    assert weights.sum() == pytest.approx(1.0, abs=1e-14)
    moment = lambda f: float(weights @ f(points))  # noqa: E731
    for i in range(dim):
        assert moment(lambda p: p[:, i]) == pytest.approx(0.0, abs=1e-13)
        assert moment(lambda p: p[:, i] ** 2) == pytest.approx(1.0, abs=1e-13)
        assert moment(lambda p: p[:, i] ** 3) == pytest.approx(0.0, abs=1e-12)
        assert moment(lambda p: p[:, i] ** 4) == pytest.approx(3.0, abs=1e-12)
        assert moment(lambda p: p[:, i] ** 5) == pytest.approx(0.0, abs=1e-11)
        for j in range(i + 1, dim):
            assert moment(lambda p: p[:, i] * p[:, j]) == pytest.approx(0.0, abs=1e-13)
            assert moment(lambda p: p[:, i] ** 2 * p[:, j] ** 2) == pytest.approx(1.0, abs=1e-12)
            assert moment(lambda p: p[:, i] ** 3 * p[:, j]) == pytest.approx(0.0, abs=1e-12)


def test_selected_inverse_matches_the_dense_inverse(seed_world, seed_data):
    """Pose, pose-pair, landmark and pose-landmark blocks of Lambda^{-1} by the sparse recursion
    equal those of numpy's dense inverse."""
    graph = FactorGraph(seed_world.model(matched=True), seed_data)
    jacobian = graph.jacobian(graph.initial_guess())
    precision = (jacobian.T @ jacobian).tocsr()
    T, M = graph.n_steps, graph.n_landmarks
    structured = Structured(T, M)
    structured.set_precision(precision)
    blocks = marginal_blocks(structured, seed_data.obs_step, seed_data.obs_landmark)
    cov = np.linalg.inv(precision.toarray())
    p = lambda t: slice(3 * t, 3 * t + 3)  # noqa: E731
    m = lambda j: slice(3 * T + 2 * j, 3 * T + 2 * j + 2)  # noqa: E731
    scale = np.abs(cov).max()
    for t in range(T):
        np.testing.assert_allclose(blocks.pose[t], cov[p(t), p(t)], atol=1e-9 * scale)
        if t + 1 < T:
            np.testing.assert_allclose(blocks.pair[t], cov[p(t), p(t + 1)], atol=1e-9 * scale)
    for j in range(M):
        np.testing.assert_allclose(blocks.landmark[j], cov[m(j), m(j)], atol=1e-9 * scale)
    for k, (t, j) in enumerate(zip(seed_data.obs_step, seed_data.obs_landmark)):
        np.testing.assert_allclose(blocks.cross[k], cov[p(t), m(j)], atol=1e-9 * scale)
    dense = FullRank(T, M)
    dense.set_precision(precision)
    again = marginal_blocks(dense, seed_data.obs_step, seed_data.obs_landmark)
    np.testing.assert_allclose(again.cross, blocks.cross, atol=1e-9 * scale)


@pytest.fixture(scope="module")
def banana():
    model, data = banana_world()
    fits = {family: fit(model, data, family=family) for family in ("structured", "full-rank")}
    graph, x_map, cov_laplace = laplace(model, data)
    return model, data, fits, graph, x_map, cov_laplace


def test_structured_equals_brute_force_full_rank_vi(banana):
    """On a banana-shaped posterior both families reach the ELBO optimum over all Gaussians that
    plain stochastic optimisation finds (Adam, 5,000 steps of 256 samples): ELBO within 0.5 nats, means within
    5 % of a standard deviation, standard deviations within 5 %. Laplace's ELBO is lower by > 1 nat."""
    model, data, fits, graph, x_map, cov_laplace = banana
    mean_bf, cov_bf = brute_force_full_rank_vi(graph, x_map, cov_laplace, steps=5000, batch=256)
    elbo_bf, _ = sampled_elbo(graph, mean_bf, cov_bf, n=100_000)
    elbo_laplace, _ = sampled_elbo(graph, x_map, cov_laplace, n=100_000)
    sd_bf = np.sqrt(np.diag(cov_bf))
    for family, (smoother, est) in fits.items():
        assert est.info["converged"], family
        q = smoother.family
        cov = q.covariance() if family == "full-rank" else q.factor.dense_covariance()
        elbo, _ = sampled_elbo(graph, q.mean, cov, n=100_000)
        print(f"{family}: sampled ELBO {elbo:.3f}, brute force {elbo_bf:.3f}, Laplace {elbo_laplace:.3f}")
        assert abs(elbo - elbo_bf) < 0.5
        assert np.max(np.abs(q.mean - mean_bf) / sd_bf) < 0.05
        np.testing.assert_allclose(np.sqrt(np.diag(cov)), sd_bf, rtol=0.05)
        assert elbo > elbo_laplace + 1.0
        assert est.info["elbo"] == pytest.approx(elbo, abs=0.1)  # the cubature ELBO against Monte Carlo
    np.testing.assert_allclose(fits["structured"][0].mean, fits["full-rank"][0].mean, atol=1e-8)


def test_the_mean_moves_from_the_map_the_way_the_chain_says(banana):
    """The landmark's posterior mean lies inside the MAP's arc. A long random-walk Metropolis
    chain (128 chains x 10,000 steps, proposals shaped by the fitted covariance, standard error
    from the chains' spread) gives the direction; the VI mean moves from the MAP the same way,
    and Laplace (centred at the MAP) cannot."""
    model, data, fits, graph, x_map, cov_laplace = banana
    proposal = fits["full-rank"][0].family.covariance()
    mean_mc, stderr, acceptance = random_walk_metropolis(graph, x_map, proposal, n_chains=128, n_steps=10_000,
                                                         burn_in=1000)
    assert 0.1 < acceptance < 0.5
    shift_mc = mean_mc[-2:] - x_map[-2:]
    print(f"landmark: MAP {x_map[-2:]}, chain mean {mean_mc[-2:]} +- {stderr[-2:]}, "
          f"VI {fits['structured'][0].mean[-2:]}")
    assert np.linalg.norm(shift_mc) > 4 * np.linalg.norm(stderr[-2:])  # the chain's shift is resolved
    shift_vi = fits["structured"][0].mean[-2:] - x_map[-2:]
    cosine = shift_vi @ shift_mc / (np.linalg.norm(shift_vi) * np.linalg.norm(shift_mc))
    assert cosine > 0.8
    assert np.linalg.norm(shift_vi) > 0.25 * np.linalg.norm(shift_mc)


@pytest.mark.parametrize("matched", [False, True])
def test_seed_world_structured_beats_laplace_and_is_stationary(seed_world, seed_data, matched):
    """Seed world, both models: the structured fit's sampled ELBO is at least 1 nat above the Laplace
    Gaussian's, and the two stationarity conditions hold against fresh samples and the exact
    Hessian (autograd): E_q[grad log p] = 0 (z-scores) and Sigma^{1/2} E_q[-hess log p] Sigma^{1/2} = I."""
    model = seed_world.model(matched=matched)
    smoother, est = fit(model, seed_data, family="structured")
    graph, x_map, cov_laplace = laplace(model, seed_data)
    q = smoother.family
    cov = q.factor.dense_covariance()
    elbo, stderr = sampled_elbo(graph, q.mean, cov, n=20_000)
    elbo_laplace, _ = sampled_elbo(graph, x_map, cov_laplace, n=20_000)
    print(f"matched={matched}: structured {elbo:.2f} +- {stderr:.2f}, Laplace {elbo_laplace:.2f}; mean moves "
          f"{np.linalg.norm(est.poses[:, :2] - graph.unpack(x_map)[0][:, :2], axis=1).max():.3f} m from the MAP")
    assert est.info["converged"] and elbo > elbo_laplace + 1.0
    x = torch.as_tensor(q.sample(2000, seed=11)).requires_grad_(True)
    (grad,) = torch.autograd.grad(graph.log_posterior_torch(x).sum(), x)
    z = grad.mean(0).numpy() / (grad.std(0).numpy() / np.sqrt(2000))
    assert np.abs(z).max() < 5.0
    hessian = torch.func.vmap(torch.func.hessian(graph.log_posterior_torch))(x.detach()[:300]).mean(0).numpy()
    root = np.linalg.cholesky(cov)
    whitened = -root.T @ hessian @ root
    eigenvalues = np.linalg.eigvalsh(0.5 * (whitened + whitened.T))
    assert np.all(np.abs(eigenvalues - 1) < 0.2), eigenvalues.min()


def test_calibration_over_a_hundred_small_worlds():
    """Coverage of the 1-sigma and 2-sigma intervals against the truth, 100 small simulated worlds
    (matched model): the structured family near 68 % / 95 %, the mean field far below. The
    tolerance is three binomial standard deviations with one independent unit per world."""
    coverage = {"structured": [], "mean-field": []}
    for s in range(100):
        world = se.scenarios.circuit(12, 5, seed=s, motion_std=(0.1, 0.1, 0.03), obs_std=(0.2, 0.05),
                                     landmarks_in_view=4)
        data = se.simulate(world, seed=s)
        for family in coverage:
            _, est = fit(world.model(), data, family=family, tolerance=1e-6)
            z = np.abs(se.metrics.standardised_errors(est, data))
            coverage[family].append([np.mean(z < 1), np.mean(z < 2)])
    for family, values in coverage.items():
        coverage[family] = np.mean(values, axis=0)
        print(f"{family}: 1-sigma {coverage[family][0]:.3f}, 2-sigma {coverage[family][1]:.3f}")
    for nominal, got in zip((0.6827, 0.9545), coverage["structured"]):
        assert abs(got - nominal) < 3 * np.sqrt(nominal * (1 - nominal) / 100)
    assert coverage["mean-field"][0] < 0.45 and coverage["mean-field"][1] < 0.7


def test_structured_runs_in_torch_on_the_device_argument(seed_world, seed_data):
    """The cubature expectations run in torch: float32 gives the float64 answer to float32 accuracy."""
    _, est64 = fit(seed_world.model(), seed_data, family="structured")
    _, est32 = fit(seed_world.model(), seed_data, family="structured", dtype=torch.float32,
                   device=torch.device("cpu"))
    assert est32.info["converged"]
    assert np.linalg.norm(est32.poses[:, :2] - est64.poses[:, :2], axis=1).max() < 1e-3
    np.testing.assert_allclose(np.sqrt(est32.pose_covs[:, 2, 2]), np.sqrt(est64.pose_covs[:, 2, 2]), rtol=1e-3)


def test_method_names_say_what_each_result_is(seed_world, seed_data):
    names = {family: fit(seed_world.model(), seed_data, family=family, max_iterations=3)[1].method
             for family in ("mean-field", "structured", "full-rank")}
    assert names == {"mean-field": "mean-field VI", "structured": "structured VI", "full-rank": "full-rank VI"}


def test_robust_observation_losses(small_circuit):
    """Exactly sparse GVI under a robust loss: a Huber loss of huge scale is the Gaussian fit; with gross
    outliers injected, the robust fit stays near the clean one while the Gaussian fit is dragged away."""
    world, data = small_circuit
    model = world.model()
    gaussian = fit(model, data, family="structured")[1]
    wide = fit(model.replace(obs_loss="huber", obs_loss_scale=1e6), data, family="structured")[1]
    np.testing.assert_allclose(wide.poses, gaussian.poses, atol=1e-6)
    np.testing.assert_allclose(wide.pose_covs, gaussian.pose_covs, rtol=1e-5, atol=1e-12)
    z = data.obs_z.copy()
    z[::25, 0] += 10.0  # every 25th range 10 m (hundreds of sd) too long
    corrupted = se.Dataset(start_pose=data.start_pose, controls=data.controls, obs_step=data.obs_step,
                           obs_landmark=data.obs_landmark, obs_z=z, true_poses=data.true_poses,
                           true_landmarks=data.true_landmarks, dead_reckoning=data.dead_reckoning)
    moved = {}
    for loss in ("gaussian", "huber"):  # Huber is convex: the exact VI fixed point is well defined
        est = fit(model.replace(obs_loss=loss), corrupted, family="structured")[1]
        assert est.info["converged"], loss
        moved[loss] = np.sqrt(np.mean(np.sum((est.poses[:, :2] - gaussian.poses[:, :2]) ** 2, axis=1)))
    assert moved["gaussian"] > 1.0
    assert moved["huber"] < 0.1 * moved["gaussian"]


def test_sampled_elbo_in_chunks_uses_the_same_draws(small_circuit, monkeypatch):
    """The ELBO is evaluated a chunk of draws at a time (long runs would hold gigabytes at once):
    the draws are family.sample's, and the answer is the one-batch answer."""
    from types import SimpleNamespace

    from slamedu.estimators import posteriors
    from slamedu.estimators.variational import gaussian_vi as vs

    world, data = small_circuit
    estimate = se.GaussNewtonSmoother(world.model(), progress=False).run(data)
    graph = FactorGraph(world.model(), data)
    poses, landmarks = graph.unpack(estimate.info["x"])
    family = vs.laplace_family(graph, SimpleNamespace(poses=poses, landmarks=landmarks))
    x = torch.as_tensor(family.sample(300, 7), dtype=torch.float64)
    with torch.no_grad():
        log_p = graph.log_posterior_torch(x).numpy()
    one_batch = (float(log_p.mean() + family.entropy()), float(log_p.std() / np.sqrt(len(log_p))))
    chunked = graph.sampled_elbo(family.sample_chunks(300, 7, 64), family.entropy())  # 64 draws a chunk: 5 chunks
    assert chunked == pytest.approx(one_batch, rel=1e-12, abs=1e-12)
    monkeypatch.setattr(posteriors, "ELBO_CHUNK_ELEMENTS", 64 * family.n_vars)
    laplace = estimate.posterior.sampled_elbo(n_samples=300, seed=7)
    assert laplace == pytest.approx(one_batch, rel=1e-9)  # the same draws through the Laplace factor


@pytest.mark.parametrize("loss", ["gaussian", "huber"])
def test_cubature_in_chunks_of_factors_is_the_one_batch_answer(small_circuit, monkeypatch, loss):
    """The cubature goes through the factors a few at a time (a long run held hundreds of megabytes at
    once): the expectations are the sums of the whole batch's, to rounding."""
    from types import SimpleNamespace

    from slamedu.estimators.variational import expectations as ex
    from slamedu.estimators.variational import gaussian_vi as vs

    world, data = small_circuit
    model = world.model().replace(obs_loss=loss)
    estimate = se.GaussNewtonSmoother(model, progress=False).run(data)
    graph = FactorGraph(model, data)
    poses, landmarks = graph.unpack(estimate.info["x"])
    family = vs.laplace_family(graph, SimpleNamespace(poses=poses, landmarks=landmarks))
    blocks = marginal_blocks(family, data.obs_step, data.obs_landmark)
    whole = ex.FactorExpectations(graph).evaluate(family.mean, blocks)
    points = len(ex.FactorExpectations(graph).rules[6][1])  # cubature points of a motion factor (6 unknowns)
    assert ex.CPU_CHUNK_ENTRIES // (points * 6) >= data.n_steps  # the default takes this world in one batch
    monkeypatch.setattr(ex, "CPU_CHUNK_ENTRIES", 7 * points * 6)  # 7 motion factors a chunk: dozens of chunks
    chunked = ex.FactorExpectations(graph).evaluate(family.mean, blocks)
    assert chunked.expected_phi == pytest.approx(whole.expected_phi, rel=1e-12)
    assert chunked.trace == pytest.approx(whole.trace, rel=1e-12)
    np.testing.assert_allclose(chunked.grad, whole.grad, rtol=1e-10, atol=1e-9 * np.abs(whole.grad).max())
    for name in ("hessian", "gauss_newton"):
        a, b = getattr(chunked, name), getattr(whole, name)
        np.testing.assert_allclose(a.toarray(), b.toarray(), rtol=1e-10, atol=1e-10 * abs(b).max())
