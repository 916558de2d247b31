r"""The seed's ADVI: mean-field Gaussian VI by Adam on a documented schedule (``optimizer="adam"``).

Stochastic gradient ascent on :math:`(\mu, \log\sigma)` with fresh samples at every step:

* initial :math:`\sigma_i` from the family (the mean-field optimum of the local Gaussian);
* learning rate ``lr``, halved whenever ``ADAM_PATIENCE`` consecutive windows of ``window``
  steps show no drift, down to ``smallest_lr``;
* the drift test: over a window, each coordinate's mean gradient (scaled by :math:`\sigma_i`)
  against its Monte Carlo standard error, :math:`\chi = \tfrac1p\sum_i \bar g_i^2/(s_i^2/W)`,
  about 1 for pure noise; "no drift" is :math:`\chi < 1 + 4\sqrt{2/p}`;
* it stops (converged) when the test passes at the smallest learning rate and reports the
  average of the iterates over the last window.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import torch
from tqdm import tqdm

from .diverged import DIVERGED_HINT, VariationalDiverged

#: consecutive windows without detectable drift before Adam's learning rate is halved
ADAM_PATIENCE = 3


def fit_adam(graph, family, *, n_samples, max_iterations, lr, smallest_lr, window, seed, device, dtype, progress):
    """Fit the mean-field ``family`` (its mean and precision are the start) to ``graph``'s posterior.

    Sets the family's mean and precision to the result; returns ``(elbo_history, iterations,
    converged, info)`` with ``info``: the final ``learning_rate``, the ``gradient_test`` value of every
    window and its ``gradient_test_threshold``.
    """
    n = graph.n_vars
    options = dict(dtype=dtype, device=device)
    mean = torch.tensor(family.mean, **options).requires_grad_(True)
    log_std = torch.tensor(0.5 * -np.log(family.precision), **options).requires_grad_(True)
    optimizer = torch.optim.Adam([mean, log_std], lr=lr)
    generator = torch.Generator(device=device).manual_seed(seed)
    entropy_constant = 0.5 * n * (1.0 + math.log(2 * math.pi))
    threshold = 1.0 + 4.0 * math.sqrt(2.0 / (2 * n))
    smallest = smallest_lr
    history, converged, drift, calm = [], False, [], 0
    running = _window_state(n, options)
    bar = tqdm(total=max_iterations, desc="VI mean-field (adam)", delay=0.5, disable=not progress)
    iteration = 0
    for iteration in range(1, max_iterations + 1):
        eps = torch.randn(n_samples, n, generator=generator, **options)
        std = torch.exp(log_std)
        elbo = graph.log_posterior_torch(mean + std * eps).mean() + log_std.sum() + entropy_constant
        if not torch.isfinite(elbo):
            bar.close()
            raise VariationalDiverged(f"the ELBO became non-finite at iteration {iteration}; {DIVERGED_HINT}")
        optimizer.zero_grad()
        (-elbo).backward()
        with torch.no_grad():  # the ascent direction, scaled by sigma: dimensionless, comparable
            scaled = torch.cat([-mean.grad * std, -log_std.grad])
            running.add(scaled, mean, log_std)
        optimizer.step()
        history.append(float(elbo.detach()))
        bar.update(1)
        if iteration % window == 0:
            chi = running.chi()
            drift.append(chi)
            bar.set_postfix(elbo=f"{np.mean(history[-window:]):.2f}", lr=f"{lr:.2g}")
            calm = calm + 1 if chi < threshold else 0
            if calm >= ADAM_PATIENCE:  # no drift detectable at this learning rate
                calm = 0
                if lr <= smallest * (1 + 1e-12):
                    converged = True
                    break
                lr *= 0.5
                for group in optimizer.param_groups:
                    group["lr"] = lr
            if iteration < max_iterations:
                running.reset()
    bar.close()
    final_mean, final_log_std = running.averages()  # Polyak average over the last (or unfinished) window
    family.mean = final_mean.cpu().double().numpy()
    family.set_precision(np.exp(-2.0 * final_log_std.cpu().double().numpy()))
    info = {"learning_rate": lr, "gradient_test": np.asarray(drift), "gradient_test_threshold": threshold}
    return history, iteration, converged, info

def _window_state(n, options):
    """Running sums over one window: the scaled gradient's mean and variance, the iterates' mean."""
    state = SimpleNamespace()

    def reset():
        state.count = 0
        state.total = torch.zeros(2 * n, **options)
        state.squares = torch.zeros(2 * n, **options)
        state.mean = torch.zeros(n, **options)
        state.log_std = torch.zeros(n, **options)

    def add(gradient, mean, log_std):
        state.count += 1
        state.total += gradient
        state.squares += gradient**2
        state.mean += mean.detach()
        state.log_std += log_std.detach()

    def chi():
        k = state.count
        average = state.total / k
        variance = (state.squares / k - average**2) * k / max(k - 1, 1)
        return float((average**2 / (variance.clamp_min(1e-300) / k)).mean())

    def averages():
        return state.mean / state.count, state.log_std / state.count

    reset()
    return SimpleNamespace(reset=reset, add=add, chi=chi, averages=averages)
