r"""Mean-field Gaussian variational inference of the whole SLAM posterior, as it is written on the board.

The unknowns :math:`x = (s_0, \dots, s_{T-1}, m_0, \dots, m_{M-1})` get a Gaussian with every
coordinate independent, :math:`q(x) = \prod_i N(x_i;\, \mu_i,\, 1/\lambda_i)`, chosen to maximise

.. math::

    \mathrm{ELBO}(\mu, \lambda) = \mathbb E_q[\log p(x, Z)] + H[q], \qquad
    H[q] = \tfrac12 \textstyle\sum_i \log(2\pi e / \lambda_i),

with :math:`-\log p(x, Z) = \varphi(x) = \tfrac12\lVert r(x)\rVert^2` + const, the whitened residuals of
:mod:`.gauss_newton`. Setting its derivatives to zero gives the two conditions of the optimum,

.. math::

    \mathbb E_q[\nabla\varphi(x)] = 0, \qquad \lambda_i = \mathbb E_q\big[\partial^2\varphi / \partial x_i^2\big],

and one **natural-gradient step** (:func:`natural_step`) moves towards both:

1. the precision, by Stein's lemma :math:`\mathbb E_q[\partial_i^2\varphi] = \lambda_i\,\mathbb E_q[\delta_i\,
   \partial_i\varphi(\mu + \delta)]`, averaged over samples :math:`\delta_s = \varepsilon_s/\sqrt\lambda`, with
   the linearisation :math:`\nabla\varphi(\mu + \delta) \approx \nabla\varphi(\mu) + J^\top J\,\delta` as a
   control variate (its own expectation is known exactly, :math:`(J^\top J)_{ii}`), which removes most of
   the Monte Carlo noise:

   .. math:: \lambda_i \leftarrow (J^\top J)_{ii} - \tfrac1S \textstyle\sum_s c_{s,i}\,\lambda_i\,\delta_{s,i},
             \qquad c_s = -\nabla\varphi(\mu + \delta_s) + J^\top J\,\delta_s

   (:math:`J` at the mean; a coordinate whose estimate is not positive keeps :math:`(J^\top J)_{ii}`);
2. the mean, a Newton step on the ELBO, whose Hessian in :math:`\mu` is :math:`-\mathbb E_q[\nabla^2\varphi]
   \approx -J^\top J` (the whole matrix: its diagonal alone would crawl along the pose chain):

   .. math:: \mu \leftarrow \mu - \alpha\,(J^\top J)^{-1}\, \tfrac1S \textstyle\sum_s \nabla\varphi(\mu + \delta_s),
             \qquad \delta_s = \varepsilon_s / \sqrt{\lambda_{\text{new}}}.

The samples :math:`\varepsilon_s` are drawn once and kept (antithetic pairs :math:`\pm\varepsilon`), so the
objective is one deterministic function and the iteration has an exact fixed point. Everything is dense:
for lesson-sized worlds. :class:`slamedu.VariationalSmoother` with ``family="mean-field"`` is the fast
version: with the same seed and number of samples it draws the same :math:`\varepsilon_s` and takes this
step, with its gradients by torch autograd over a batch of samples, :math:`J^\top J` sparse and solved on
the SLAM structure, a first phase at the mean only (Gauss-Newton steps to the MAP, the start used here),
and :math:`\alpha` halved from 1 until its sampled ELBO rises. ``tests/textbook/test_textbook_mean_field.py`` proves
one step from the same (mean, precision) equal to 1e-9 and the two optima within 1% of the mean field's
own standard deviation in every coordinate (its ELBO carries a zero-mean control variate whose slope in
the mean the step ignores, so its line search stops a little short of this fixed point).
"""
from __future__ import annotations

import numpy as np

from ..models import SlamModel
from .gauss_newton import gauss_newton, residuals_and_jacobian


def grad_log_joint(x, data, model: SlamModel):
    r""":math:`\nabla \log p(x, Z) = -\nabla\varphi(x) = -J(x)^\top r(x)`."""
    r, J = residuals_and_jacobian(x, data, model)
    return -J.T @ r


def antithetic_samples(n_samples: int, n_vars: int, seed: int = 0):
    r"""``(S, n)`` standard normals :math:`(\varepsilon_1, \dots, \varepsilon_{S/2}, -\varepsilon_1, \dots)`: the odd
    terms of a Taylor expansion of the average cancel exactly. The fast smoother's draws for the same seed."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 2 or n_samples % 2:
        raise ValueError(f"n_samples: expected an even number >= 2 (antithetic pairs), got {n_samples!r}")
    half = np.random.default_rng(seed).standard_normal((n_samples // 2, n_vars))
    return np.vstack([half, -half])


def natural_step(mu, lam, eps, data, model: SlamModel, alpha: float = 1.0):
    """One natural-gradient step (the module docstring's 1. and 2.): returns the new ``(mu, lam)``."""
    r, J = residuals_and_jacobian(mu, data, model)
    JtJ = J.T @ J
    delta = eps / np.sqrt(lam)                           # 1. the precision, by Stein's lemma
    grads = np.array([grad_log_joint(mu + d, data, model) for d in delta])
    c = grads + delta @ JtJ
    lam_new = np.diag(JtJ) - np.mean(c * lam * delta, axis=0)
    lam_new = np.where(lam_new > 0, lam_new, np.diag(JtJ))
    delta = eps / np.sqrt(lam_new)                       # 2. the mean, at the new precision
    grad = np.mean([grad_log_joint(mu + d, data, model) for d in delta], axis=0)
    return mu + alpha * np.linalg.solve(JtJ, grad), lam_new


def elbo(mu, lam, eps, data, model: SlamModel) -> float:
    r"""The sampled ELBO, :math:`\tfrac1S\sum_s \log p(\mu + \delta_s, Z) + H[q]`, in nats (with the
    Gaussian constants of every factor: :math:`\log p = -\tfrac12\lVert r\rVert^2 - \tfrac12\log|2\pi\Sigma|` summed)."""
    delta = eps / np.sqrt(lam)
    phi = np.mean([0.5 * np.sum(residuals_and_jacobian(mu + d, data, model)[0] ** 2) for d in delta])
    T, K, M = data.n_steps, data.n_obs, data.n_landmarks
    log_normaliser = -0.5 * (T * np.linalg.slogdet(2 * np.pi * model.motion_noise)[1]
                             + K * np.linalg.slogdet(2 * np.pi * model.obs_noise)[1]
                             + 2 * M * np.log(2 * np.pi * model.landmark_prior_std**2))
    return float(log_normaliser - phi + 0.5 * np.sum(np.log(2 * np.pi * np.e / lam)))


def mean_field(data, model: SlamModel, n_samples: int = 32, seed: int = 0, tolerance: float = 1e-10,
               max_iterations: int = 100):
    r"""Iterate :func:`natural_step` (full steps) from the MAP with :math:`\lambda = \operatorname{diag}(J^\top J)`
    there (the Laplace approximation's diagonal) until the mean moves by less than ``tolerance`` and every
    :math:`\lambda_i` by less than ``tolerance`` relative.

    Returns ``(mu (3T + 2M,), variances (3T + 2M,), iterations)``, packed as :mod:`.gauss_newton`'s ``x``
    (poses first, then landmarks). The MAP is a good start: there full steps converge; far from it
    the fast smoother's step-length halving is what keeps the iteration safe.
    """
    if not isinstance(model, SlamModel):
        raise TypeError(f"model: expected a SlamModel, got {type(model).__name__}")
    poses, landmarks, _ = gauss_newton(data, model)
    mu = np.concatenate([poses.ravel(), landmarks.ravel()])
    _, J = residuals_and_jacobian(mu, data, model)
    lam = np.sum(J**2, axis=0)                           # diag(J^T J)
    eps = antithetic_samples(n_samples, len(mu), seed)
    for iteration in range(1, max_iterations + 1):
        new_mu, new_lam = natural_step(mu, lam, eps, data, model)
        moved, rescaled = np.max(np.abs(new_mu - mu)), np.max(np.abs(new_lam / lam - 1.0))
        mu, lam = new_mu, new_lam
        if moved < tolerance and rescaled < tolerance:
            return mu, 1.0 / lam, iteration
    raise RuntimeError(f"max_iterations: the mean field did not converge in {max_iterations} steps "
                       f"(last move {moved:.3g}, precision change {rescaled:.3g}); allow more")
