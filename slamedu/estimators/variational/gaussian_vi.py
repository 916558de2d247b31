r"""Exactly sparse Gaussian variational inference (Barfoot, Forbes and Yoon, IJRR 2020).

The ELBO of a Gaussian :math:`q = N(\mu, \Sigma)`, :math:`\Sigma = \Lambda^{-1}`, over the SLAM
unknowns is, with :math:`\varphi = -\log p(x, Z \mid U) = \sum_k \varphi_k(x_k)` a sum of
factors each touching a few unknowns :math:`x_k` (a pose pair, or a pose and a landmark),

.. math::

    \mathrm{ELBO}(\mu, \Sigma) = -\sum_k \mathbb E_{q_k}[\varphi_k(x_k)] + \tfrac12\log\det\Sigma + \text{const},

where :math:`q_k = N(\mu_k, \Sigma_k)` is the marginal of :math:`q` over the factor's
unknowns. Its stationarity conditions are

.. math::

    \mathbb E_q[\nabla\varphi] = 0, \qquad \Lambda = \mathbb E_q[\nabla^2\varphi]
      = \sum_k P_k^\top\, \mathbb E_{q_k}[\nabla^2\varphi_k]\, P_k ,

so the optimal precision has exactly the factor graph's sparsity (the structured family
loses nothing against a dense Gaussian), and the Newton-like iteration

.. math::

    \Lambda \leftarrow \mathbb E_q[\nabla^2\varphi], \qquad
    \mu \leftarrow \mu - \alpha\,\Lambda^{-1}\, \mathbb E_q[\nabla\varphi]

needs only the marginal blocks :math:`\Sigma_k` and per-factor expectations, both in
:mod:`~slamedu.estimators.variational.expectations` (selected inversion of the sparse
precision, :func:`~slamedu.estimators.variational.expectations.marginal_blocks`; Gaussian
cubature over each factor's marginal,
:class:`~slamedu.estimators.variational.expectations.FactorExpectations`). This module holds
the iteration, :func:`fit_gaussian_vi`, and the analysis of a fitted family (its Laplace
counterpart; its ELBO by Monte Carlo is :meth:`~slamedu.FactorGraph.sampled_elbo`).

The step :math:`\alpha` is halved from 1 until the (deterministic, cubature) ELBO rises;
the precision moves along the same path, :math:`\Lambda_\alpha = (1-\alpha)\Lambda + \alpha
\mathbb E[\nabla^2\varphi]`, which stays positive definite. If the expected Hessian is not
positive definite (far from the optimum, where a factor's residual curvature can dominate),
the iteration uses the expected Gauss-Newton matrix :math:`\mathbb E_q[J_k^\top J_k]` instead
for that step. It stops when both predicted gains in nats, that of the mean step
:math:`\tfrac12 g^\top \Lambda^{-1} g` and that of the precision update
:math:`\tfrac12[\operatorname{tr}(H\Sigma) - n - \log\det(H\Sigma)]`, are below the tolerance:
an optimality test of both conditions, not a count of iterations.
"""
from __future__ import annotations

import numpy as np

from ...linalg import NotPositiveDefinite
from .expectations import FactorExpectations, marginal_blocks
from .families import GaussianFamily, Structured

# --- the iteration -----------------------------------------------------------------------------
def _evaluate_at(graph, family, expectations):
    """``(stats, ELBO)`` at the family's current (mean, precision), or ``None`` when q is not valid."""
    try:
        blocks = marginal_blocks(family, graph.data.obs_step, graph.data.obs_landmark, expectations.structure)
        stats = expectations.evaluate(family.mean, blocks)
    except (NotPositiveDefinite, np.linalg.LinAlgError):
        return None
    elbo = graph.log_normaliser - stats.expected_phi + family.entropy()
    return (stats, float(elbo)) if np.isfinite(elbo) and np.all(np.isfinite(stats.grad)) else None


#: Converged when both predicted gains are below ``tolerance * (1 + |ELBO|)`` or this many nats per
#: unknown, whichever is larger: on long recorded runs under a robust loss (whose kink cubature
#: integrates only approximately) the relative test asks for less than a thousandth of a nat over
#: ten thousand unknowns, which the line search cannot resolve.
GAIN_FLOOR_NATS = 1e-6


#: The fraction of the way each precision update goes to :math:`\mathbb E_q[\nabla^2\varphi]` after the first:
#: :math:`\Lambda \leftarrow (1-\beta)\Lambda + \beta\,\mathbb E_q[\nabla^2\varphi]` (a natural-gradient step of
#: length :math:`\beta`). The full step (1) oscillates on range-bearing SLAM: a wider q sees more curvature
#: (the bearing's :math:`1/r^2`), so the next precision overshoots, and the predicted gains fall only by
#: about 0.6 per iteration. Measured on 2000x100 and 5000x200 circuits (``benchmarks/bench_variational.py``):
#: 0.6 converges in about half the iterations, to a slightly higher ELBO.
PRECISION_STEP = 0.6


def fit_gaussian_vi(graph, family: GaussianFamily, expectations: FactorExpectations, history: list,
                    max_iterations: int, tolerance: float, bar=None, precision_step: float = PRECISION_STEP):
    r"""Exactly sparse (structured) or dense (full-rank) Gaussian VI from the family's current (mean, precision).

    Appends the cubature ELBO of every iterate to ``history``; returns ``(iterations, converged, info)``
    where ``info`` holds the last predicted gains and how often the Gauss-Newton fallback was used.
    Each accepted trial point's expectations serve the next iteration (one evaluation per step).
    """
    converged, iteration, fallbacks, lengths, gain_history = False, 0, 0, [], []
    gains = (np.inf, np.inf)
    current = _evaluate_at(graph, family, expectations)
    if current is None:
        raise FloatingPointError("the ELBO is not finite at the start of exactly sparse GVI")
    stats, elbo = current
    history.append(elbo)
    for iteration in range(1, max_iterations + 1):
        before, old_logdet = family.snapshot(), family.logdet_precision()
        target = stats.hessian
        try:
            family.set_precision(family.restrict(target))
        except NotPositiveDefinite:
            fallbacks += 1
            target = stats.gauss_newton
            family.set_precision(family.restrict(target))
        # predicted gains (nats) of the two stationarity conditions, at the current q
        direction = family.mean_step(-stats.grad, None)  # Lambda_new^{-1} E[grad log p]
        mean_gain = 0.5 * float(-stats.grad @ direction)
        precision_gain = 0.5 * (stats.trace - graph.n_vars - (family.logdet_precision() - old_logdet))
        gains = (mean_gain, precision_gain)
        gain_history.append(gains)
        scale = max(tolerance * (1.0 + abs(elbo)), GAIN_FLOOR_NATS * graph.n_vars)
        if target is stats.hessian and mean_gain <= scale and abs(precision_gain) <= scale:
            family.restore(before)
            converged = True
            break
        if iteration > 1 and precision_step < 1.0:  # damped natural-gradient step (see PRECISION_STEP)
            target = (1.0 - precision_step) * before[1][0] + precision_step * family.restrict(target)
            family.set_precision(family.restrict(target))
            direction = family.mean_step(-stats.grad, None)
        accepted, alpha = None, 1.0
        old_precision = before[1][0]  # dense (full-rank) or sparse (structured), as restrict() gives
        for _ in range(12):
            try:
                if alpha < 1.0:
                    family.set_precision((1 - alpha) * old_precision + alpha * family.restrict(target))
                family.mean = before[0] + alpha * direction
                candidate = _evaluate_at(graph, family, expectations)
            except NotPositiveDefinite:
                candidate = None
            if candidate is not None and candidate[1] >= elbo - 1e-12 * abs(elbo):
                accepted = candidate
                break
            alpha *= 0.5
        if accepted is None:
            family.restore(before)
            history.append(elbo)
            break
        stats, elbo = accepted
        history.append(elbo)
        lengths.append(alpha)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(elbo=f"{elbo:.2f}")
    return iteration, converged, {"predicted_gains": gains, "gauss_newton_fallbacks": fallbacks,
                                  "step_lengths": np.asarray(lengths), "gain_history": np.asarray(gain_history)}


# --- analysis: pure functions of a Gaussian family and the graph -------------------------------
def laplace_family(graph, estimate) -> Structured:
    r"""The Laplace Gaussian as a structured family: mean at ``estimate`` (the MAP), precision
    :math:`J^\top J` there (for comparing its ELBO with a variational fit's)."""
    family = Structured(graph.n_steps, graph.n_landmarks)
    family.mean = graph.pack(estimate.poses, estimate.landmarks)
    family.set_precision(graph.information(family.mean))
    return family
