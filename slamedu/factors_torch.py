r"""The torch half of :class:`~slamedu.factors.FactorGraph`: its residuals and log posterior for a batch of
samples (the variational smoother's ELBO), from the same model functions as the numpy half.

:class:`TorchFactors` is a mixin of :class:`~slamedu.factors.FactorGraph` (which sets the attributes it reads:
``model``, ``data``, the whiteners, ``prior_scale``, ``obs_angle``, ``wrap_residuals``, ``log_normaliser``).
Besides the whole batch (:meth:`TorchFactors.residuals_torch`, :meth:`TorchFactors.log_posterior_torch`) it
evaluates any stretch of the factors (:meth:`TorchFactors.motion_errors_torch`,
:meth:`TorchFactors.observation_errors_torch`, :meth:`TorchFactors.log_density_torch`), so that a long run's
log joint can be taken a slice at a time (:mod:`slamedu.estimators.variational.log_joint`).
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import is_torch, wrap_angle


def _like(value, like):
    """A constant as an array of the same library (and torch dtype and device) as ``like``."""
    if is_torch(like):
        import torch

        return torch.as_tensor(value, dtype=like.dtype, device=like.device)
    return np.asarray(value, dtype=float)


class TorchFactors:
    """The torch evaluations of the factor graph (a mixin of :class:`~slamedu.factors.FactorGraph`)."""

    def _errors_torch(self, poses, landmarks):
        """:meth:`~slamedu.factors.FactorGraph.errors` for torch tensors."""
        import torch

        model, data = self.model, self.data
        start = _like(data.start_pose, poses)
        previous = torch.cat([start.expand(*poses.shape[:-2], 1, 3), poses[..., :-1, :]], -2)
        motion = self.motion_errors_torch(previous, poses, _like(data.controls, poses))
        observed = self.observation_errors_torch(poses[..., data.obs_step, :], landmarks[..., data.obs_landmark, :],
                                                 _like(data.obs_z, poses))
        return motion, observed, landmarks - _like(model.landmark_prior_mean, poses)

    def motion_errors_torch(self, previous, poses, controls):
        """Unwhitened motion errors (..., n, 3) of torch ``poses`` (..., n, 3) after ``previous`` under
        ``controls`` (n, 2), the heading wrapped as the objective wraps it (any stretch of the run)."""
        import torch

        motion = poses - self.model.motion.f(previous, controls)
        if self.wrap_residuals:
            motion = torch.cat([motion[..., :2], wrap_angle(motion[..., 2:3])], -1)
        return motion

    def observation_errors_torch(self, poses, landmarks, z):
        """Unwhitened observation errors (..., k, 2) of measurements ``z`` (k, 2) taken from torch ``poses``
        (..., k, 3) of ``landmarks`` (..., k, 2), the bearing wrapped (any subset of the measurements)."""
        import torch

        observed = self.model.sensor.h(poses, landmarks) - z
        return torch.stack([wrap_angle(observed[..., i]) if angle else observed[..., i]
                            for i, angle in enumerate(self.obs_angle)], -1)

    def log_density_torch(self, motion=None, observed=None, prior=None):
        """The log density, without :attr:`log_normaliser`, of some factors' unwhitened torch errors (any of
        motion (..., n, 3), observation (..., k, 2), landmark prior (..., m, 2); the observations under
        ``obs_loss``), summed per sample: (...,). Summed over all factors, plus :attr:`log_normaliser`, it is
        :meth:`log_posterior_torch`, so that a long run's log joint can be evaluated a stretch at a time."""
        total = 0.0
        if motion is not None:
            whitened = motion @ _like(self.motion_whitener, motion).T
            total = total - 0.5 * (whitened ** 2).sum((-2, -1))
        if observed is not None:
            whitened = observed @ _like(self.obs_whitener, observed).T
            rho, _ = self.obs_loss_terms((whitened ** 2).sum(-1))
            total = total - 0.5 * rho.sum(-1)
        if prior is not None:
            total = total - 0.5 * ((prior * self.prior_scale) ** 2).sum((-2, -1))
        return total

    def residuals_torch(self, x):
        """Whitened residuals of a batch ``x`` (..., n) of torch tensors: (..., n_residuals)."""
        import torch

        poses, landmarks = self.unpack(x)
        motion, observed, prior = self._errors(poses, landmarks)
        motion_w = torch.as_tensor(self.motion_whitener, dtype=x.dtype, device=x.device)
        obs_w = torch.as_tensor(self.obs_whitener, dtype=x.dtype, device=x.device)
        lead = x.shape[:-1]
        return torch.cat([
            (motion @ motion_w.T).reshape(*lead, -1),
            (observed @ obs_w.T).reshape(*lead, -1),
            (prior * self.prior_scale).reshape(*lead, -1),
        ], -1)

    def log_posterior_torch(self, x):
        """Unnormalised log posterior, including the Gaussian constants: (...,) for x (..., n).

        Under a robust ``obs_loss`` the observation terms are ``-0.5 * rho`` (same as
        :meth:`objective`) and the constants stay the Gaussian ones: the log posterior up to a constant."""
        residuals = self.residuals_torch(x)
        if self.obs_loss == "gaussian":
            return self.log_normaliser - 0.5 * (residuals ** 2).sum(-1)
        start, stop = self._obs_rows.start, self._obs_rows.stop
        obs = residuals[..., start:stop].reshape(*residuals.shape[:-1], -1, 2)
        rho, _ = self.obs_loss_terms((obs ** 2).sum(-1))
        rest = (residuals[..., :start] ** 2).sum(-1) + (residuals[..., stop:] ** 2).sum(-1)
        return self.log_normaliser - 0.5 * (rest + rho.sum(-1))

    def sampled_elbo(self, draws, entropy: float):
        r"""``(ELBO, standard error)`` in nats of a Gaussian q by plain Monte Carlo:
        :math:`\mathbb E_q[\log p(x, Z)] + H[q]`, the mean over ``draws`` (an iterable of (S, n)
        sample arrays, e.g. a few at a time so that a long run's samples need not all fit in memory)
        plus q's ``entropy``. Any Gaussian: a variational fit's, or the Laplace approximation's."""
        import torch

        with torch.no_grad():
            log_p = np.concatenate([self.log_posterior_torch(torch.as_tensor(x, dtype=torch.float64)).numpy()
                                    for x in draws])
        return float(log_p.mean() + entropy), float(log_p.std() / math.sqrt(len(log_p)))
