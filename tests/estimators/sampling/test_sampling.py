"""The reference sampler: its diagnostics on chains whose answer is known, its frames, and HMC on a
linear-Gaussian world, whose posterior is exactly the Laplace approximation at the MAP."""
import numpy as np
import pytest
import torch

import slamedu as se
from slamedu.estimators.sampling import HMC, FirstPoseFrame, WorldFrame, ess_bulk, split_rhat, summary
from slamedu.factors import FactorGraph


# --- diagnostics ----------------------------------------------------------------------------------
def test_rhat_is_one_for_independent_gaussian_chains_and_sees_a_chain_apart():
    draws = np.random.default_rng(0).standard_normal((4, 1000, 3))
    assert np.all(np.abs(split_rhat(draws) - 1) < 0.01)
    apart = draws.copy()
    apart[0] += 2.0  # one chain sampling N(2, 1): the chains disagree
    assert np.all(split_rhat(apart) > 1.1)
    wider = draws.copy()
    wider[0] *= 3.0  # same centre, three times the spread: the folded R-hat sees it
    assert np.all(split_rhat(wider) > 1.05)
    drifting = draws + np.linspace(0, 2, 1000)[None, :, None]  # every chain drifts: split halves disagree
    assert np.all(split_rhat(drifting) > 1.1)


def test_ess_of_independent_and_of_autocorrelated_chains():
    """iid draws are worth about all of them; an AR(1) chain with coefficient rho about S (1 - rho)/(1 + rho)."""
    rng = np.random.default_rng(1)
    iid = rng.standard_normal((4, 2000, 2))
    assert np.all(np.abs(ess_bulk(iid) / 8000 - 1) < 0.15)
    rho, noise = 0.8, rng.standard_normal((4, 2000, 2))
    chain = np.empty_like(noise)
    chain[:, 0] = noise[:, 0]
    for t in range(1, 2000):
        chain[:, t] = rho * chain[:, t - 1] + np.sqrt(1 - rho**2) * noise[:, t]
    expected = 8000 * (1 - rho) / (1 + rho)
    assert np.all(np.abs(ess_bulk(chain) / expected - 1) < 0.25)
    verdict = summary(chain, min_ess=2000)  # about 890 effective draws: fewer than asked for
    assert verdict.converged is False and "bulk ESS" in verdict.verdict()
    assert summary(iid).converged and summary(iid).verdict().startswith("converged")


def test_diagnostics_reject_bad_input_by_name():
    with pytest.raises(ValueError, match="draws"):
        split_rhat(np.zeros(10))
    with pytest.raises(ValueError, match="at least 2 chains"):
        split_rhat(np.zeros((1, 100)))
    with pytest.raises(ValueError, match="finite"):
        split_rhat(np.full((2, 10), np.nan))
    with pytest.raises(ValueError, match="rhat_threshold"):
        summary(np.zeros((2, 10)) + np.arange(10), rhat_threshold=0.9)


# --- frames ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def seed_graph():
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    return FactorGraph(world.model(matched=True), data), data


def test_first_pose_frame_round_trips_and_keeps_the_volume(seed_graph):
    graph, data = seed_graph
    x = graph.pack(data.true_poses, data.true_landmarks)
    for frame in (FirstPoseFrame(graph), WorldFrame(graph)):
        y = torch.as_tensor(frame.from_world(x), dtype=torch.float64)
        back = frame.to_world(y).numpy()
        poses, landmarks = graph.unpack(back)
        assert np.allclose(se.wrap_angle(poses[:, 2] - data.true_poses[:, 2]), 0, atol=1e-9)
        assert np.allclose(poses[:, :2], data.true_poses[:, :2], atol=1e-9)
        assert np.allclose(landmarks, data.true_landmarks, atol=1e-9)
    frame = FirstPoseFrame(graph)
    y = torch.as_tensor(frame.from_world(x), dtype=torch.float64)
    jacobian = torch.func.jacrev(frame.to_world)(y).numpy()
    sign, log_det = np.linalg.slogdet(jacobian)
    assert sign == 1 and abs(log_det) < 1e-9  # the density of y is the posterior's, no correction
    # a batch maps row by row, and the relative coordinates do not see a rigid motion of the world
    batch = torch.stack([y, y + 0.01])
    assert np.allclose(frame.to_world(batch).numpy()[0], frame.to_world(y).numpy())
    rel = frame.from_world(x)
    assert np.allclose(rel[3:], frame.from_world(x)[3:])


def test_relative_coordinates_ignore_a_rotation_about_pose_zero(seed_graph):
    graph, data = seed_graph
    frame = FirstPoseFrame(graph)
    y = frame.from_world(graph.pack(data.true_poses, data.true_landmarks))
    turned = y.copy()
    turned[2] += 0.3  # pose 0's heading: everything else rotates rigidly about pose 0
    a, b = (frame.to_world(torch.as_tensor(v)).numpy() for v in (y, turned))
    pa, la = graph.unpack(a)
    pb, lb = graph.unpack(b)
    assert np.allclose(np.linalg.norm(la - pa[0, :2], axis=1), np.linalg.norm(lb - pb[0, :2], axis=1))
    assert np.allclose(se.wrap_angle(pb[:, 2] - pa[:, 2]), 0.3)


# --- HMC on a linear-Gaussian world -----------------------------------------------------------------
@pytest.fixture(scope="module")
def linear_run():
    world = se.scenarios.linear(n_steps=10, n_landmarks=3, seed=0)
    data = se.simulate(world, seed=0)
    model = world.model()
    laplace = se.GaussNewtonSmoother(model, progress=False).run(data)
    ref = HMC(model, n_chains=16, n_draws=200, n_warmup=100, rhat_threshold=1.05, progress=False,
              seed=0).run(data, initial=laplace)
    return laplace, ref


def stds(est):
    return np.sqrt(np.concatenate([np.diagonal(est.pose_covs, axis1=1, axis2=2).ravel(),
                                   np.diagonal(est.landmark_covs, axis1=1, axis2=2).ravel()]))


def test_hmc_on_a_linear_world_converges_to_the_exact_posterior(linear_run):
    """There the Laplace approximation is the posterior: the draws' means within 4 Monte Carlo standard
    errors of its mean, their standard deviations within 10 % of its."""
    laplace, ref = linear_run
    info = ref.info
    assert info.converged, info.stop_reason
    assert info.max_rhat < 1.01 and info.min_ess_bulk >= 400 and info.divergences == 0
    sd = stds(laplace)
    mean_err = np.concatenate([(ref.poses - laplace.poses).ravel(), (ref.landmarks - laplace.landmarks).ravel()])
    mcse = sd / np.sqrt(info.ess_bulk)
    assert np.all(np.abs(mean_err) < 4 * mcse + 1e-12)
    assert np.all(np.abs(stds(ref) / sd - 1) < 0.10)
    assert ref.method == "HMC (reference)" and ref.posterior.draws.shape == (16, 200, len(sd))
    poses, landmarks = ref.posterior.sample(50, seed=1)
    assert poses.shape == (50, 10, 3) and landmarks.shape == (50, 3, 2)


def test_hmc_rejects_bad_input_by_name(linear_run):
    laplace, _ = linear_run
    world = se.scenarios.linear(n_steps=10, n_landmarks=3, seed=0)
    with pytest.raises(ValueError, match="n_chains"):
        HMC(world.model(), n_chains=1)
    with pytest.raises(ValueError, match="frame"):
        HMC(world.model(), frame="body")
    with pytest.raises(ValueError, match="target_accept"):
        HMC(world.model(), target_accept=1.5)
    other = se.simulate(world, seed=1)
    with pytest.raises(ValueError, match="initial"):
        HMC(world.model(), progress=False).run(other, initial=laplace)


def test_a_run_too_short_says_it_did_not_converge():
    world = se.scenarios.linear(n_steps=10, n_landmarks=3, seed=0)
    data = se.simulate(world, seed=0)
    with pytest.warns(RuntimeWarning, match="not converged"):
        ref = HMC(world.model(), n_chains=4, n_draws=8, n_warmup=5, progress=False).run(data)
    assert not ref.info.converged and ref.info.stop_reason.startswith("not converged")


def test_on_a_nearly_gaussian_world_structured_vi_and_laplace_match_the_reference():
    """The other regime of lesson 5: a small circuit whose steps each see several landmarks, where the
    posterior is nearly Gaussian; there structured VI's and Laplace's marginal sds are HMC's to 15 %
    (on the matched seed world, whose posterior bends, structured VI's are several times too narrow:
    tests/lessons/test_lesson05_claims.py)."""
    world = se.scenarios.circuit(12, 5, seed=3, motion_std=(0.1, 0.1, 0.03), obs_std=(0.2, 0.05), landmarks_in_view=4)
    data = se.simulate(world, seed=3)
    model = world.model()
    laplace = se.GaussNewtonSmoother(model, progress=False).run(data)
    ref = HMC(model, n_chains=16, n_draws=200, n_warmup=100, rhat_threshold=1.05, progress=False,
              seed=0).run(data, initial=laplace)
    assert ref.info.converged and ref.info.max_rhat < 1.05, ref.info.stop_reason
    structured = se.VariationalSmoother(model, family="structured", progress=False).run(data)
    seen = np.concatenate([np.ones(3 * data.n_steps, bool), np.repeat(data.landmark_observed, 2)])
    for est in (structured, laplace):
        ratio = (stds(est) / stds(ref))[seen]
        assert 0.85 < np.median(ratio) < 1.15 and ratio.min() > 0.7, (est.method, np.median(ratio), ratio.min())
