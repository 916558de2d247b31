r"""A tiny, strongly non-Gaussian SLAM posterior and two references computed without the package's VI.

``banana_world()``: three poses of the seed's car and one landmark seen from about 15 m with a
precise range (sd 5 cm) and a wide bearing (sd 0.3 rad). The landmark's posterior is an arc
(a banana) whose mean lies well inside the MAP's radius: Laplace is poor there.

``brute_force_full_rank_vi``: the best full-rank Gaussian by plain stochastic optimisation of the
ELBO in torch (Adam on the mean and a Cholesky factor, fresh samples each step, a decaying
learning rate and iterate averaging); it uses only the model's log density.

``random_walk_metropolis``: the posterior mean by random-walk Metropolis in numpy, many
independent chains; the standard error comes from the spread of the chains' means.

Import with ``from nongaussian_world import ...`` (pytest puts ``tests/`` on the path).
"""
from __future__ import annotations

import math

import numpy as np
import torch

import slamedu as se
from slamedu.models import CarMotion, RangeBearingSensor


def banana_world(seed: int = 0):
    """``(model, data)``: T=3 poses, M=1 landmark, K=3 long-range sightings with a wide bearing noise."""
    rng = np.random.default_rng(seed)
    motion = CarMotion(dt=1.0, wheelbase=2.0)
    sensor = RangeBearingSensor(1.0, 50.0, -np.pi, np.pi)
    model = se.SlamModel(motion=motion, sensor=sensor, motion_noise=np.diag([0.1, 0.1, 0.05]) ** 2,
                         obs_noise=np.diag([0.05, 0.3]) ** 2, landmark_prior_std=30.0,
                         landmark_prior_mean=(10.0, 5.0))
    start = np.array([0.0, 0.0, 0.0])
    controls = np.column_stack([np.full(3, 2.0), np.zeros(3)])
    true_poses = motion.rollout(start, controls, rng.normal(0.0, [0.1, 0.1, 0.05], (3, 3)))
    landmark = np.array([[14.0, 8.0]])
    steps = np.arange(3)
    z = sensor.h(true_poses, landmark[np.zeros(3, int)]) + rng.normal(0.0, [0.05, 0.3], (3, 2))
    data = se.Dataset(start_pose=start, controls=controls, obs_step=steps, obs_landmark=np.zeros(3, int), obs_z=z,
                      true_poses=true_poses, true_landmarks=landmark,
                      dead_reckoning=motion.rollout(start, controls), name="banana")
    return model, data


def _log_density(graph):
    def log_p(x):
        with torch.no_grad():
            return graph.log_posterior_torch(torch.as_tensor(x, dtype=torch.float64)).numpy()
    return log_p


def brute_force_full_rank_vi(graph, mean, cov, steps: int = 6000, batch: int = 256, seed: int = 0):
    """``(mean, cov)`` of the full-rank Gaussian maximising the ELBO, by Adam from ``(mean, cov)``."""
    torch.manual_seed(seed)
    n = graph.n_vars
    chol = np.linalg.cholesky(cov)
    mu = torch.tensor(mean, dtype=torch.float64, requires_grad=True)
    log_diag = torch.tensor(np.log(np.diag(chol)), dtype=torch.float64, requires_grad=True)
    lower = torch.tensor(np.tril(chol, -1), dtype=torch.float64, requires_grad=True)
    mask = torch.tril(torch.ones(n, n, dtype=torch.float64), -1)
    optimizer = torch.optim.Adam([mu, log_diag, lower], lr=0.01)
    schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda k: 0.02 ** (k / steps))
    averaged, count = None, 0
    for k in range(steps):
        factor = lower * mask + torch.diag(torch.exp(log_diag))
        eps = torch.randn(batch, n, dtype=torch.float64)
        elbo = graph.log_posterior_torch(mu + eps @ factor.T).mean() + log_diag.sum()
        optimizer.zero_grad()
        (-elbo).backward()
        optimizer.step()
        schedule.step()
        if k >= steps // 2:  # Polyak averaging over the second half
            current = [p.detach().clone() for p in (mu, log_diag, lower)]
            averaged = current if averaged is None else [a + (c - a) / (count + 1) for a, c in zip(averaged, current)]
            count += 1
    mu, log_diag, lower = averaged
    factor = (lower * mask + torch.diag(torch.exp(log_diag))).numpy()
    return mu.numpy(), factor @ factor.T


def sampled_elbo(graph, mean, cov, n: int = 200_000, seed: int = 1):
    """``(ELBO, standard error)`` of N(mean, cov) by plain Monte Carlo (nats)."""
    chol = np.linalg.cholesky(cov)
    x = mean + np.random.default_rng(seed).standard_normal((n, len(mean))) @ chol.T
    log_p = _log_density(graph)(x)
    entropy = 0.5 * len(mean) * (1 + math.log(2 * math.pi)) + np.log(np.diag(chol)).sum()
    return float(log_p.mean() + entropy), float(log_p.std() / math.sqrt(n))


def random_walk_metropolis(graph, start, proposal_cov, n_chains: int = 64, n_steps: int = 20_000,
                           burn_in: int = 2_000, seed: int = 0):
    """``(mean (n,), standard error (n,), acceptance rate)`` over ``n_chains`` independent chains."""
    rng = np.random.default_rng(seed)
    log_p = _log_density(graph)
    n = len(start)
    step = np.linalg.cholesky(proposal_cov * 2.38**2 / n)
    x = start + rng.standard_normal((n_chains, n)) @ step.T
    current = log_p(x)
    sums, accepted = np.zeros((n_chains, n)), 0
    for k in range(n_steps):
        proposal = x + rng.standard_normal((n_chains, n)) @ step.T
        candidate = log_p(proposal)
        accept = np.log(rng.uniform(size=n_chains)) < candidate - current
        x[accept], current[accept] = proposal[accept], candidate[accept]
        if k >= burn_in:
            sums += x
            accepted += accept.sum()
    chain_means = sums / (n_steps - burn_in)
    return (chain_means.mean(0), chain_means.std(0, ddof=1) / math.sqrt(n_chains),
            accepted / (n_chains * (n_steps - burn_in)))
