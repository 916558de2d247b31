r"""The log joint and its gradient, written out by hand for a batch of chains (numpy, no autograd).

HMC spends nearly all its time in the gradient of the log posterior, one evaluation per leapfrog
step for the whole batch of chains. Autograd on
:meth:`FactorGraph.log_posterior_torch <slamedu.FactorGraph.log_posterior_torch>` records and replays
every operation each time; the gradient has a short closed form instead,

.. math::

    \nabla_x \log p(x, Z) = -J(x)^\top w \odot r(x),

with :math:`r` the whitened residuals, :math:`J` their Jacobian (the motion model's and the sensor's
Jacobians, the same blocks Gauss-Newton uses) and :math:`w` the robust loss's weights on the
observation rows (1 for the Gaussian loss). :func:`log_posterior_and_gradient` evaluates both for
``(chains, n)`` at once; the frames push the gradient back to their own coordinates
(``FirstPoseFrame.pull_back``). Both are checked against torch's autograd in the tests.
"""
from __future__ import annotations

import numpy as np

from ...factors import FactorGraph


class BatchLogPosterior:
    """``log p(x, Z)`` and its gradient for a batch ``x`` (C, n) of ``graph``'s unknowns (module docstring)."""

    def __init__(self, graph: FactorGraph):
        self.graph = graph
        data = graph.data
        self.controls = np.asarray(data.controls, dtype=float)
        self.obs_step, self.obs_landmark = np.asarray(data.obs_step), np.asarray(data.obs_landmark)
        # scatter the observations' gradients onto their poses and landmarks: (T, K) and (M, K) incidence
        self.to_pose = np.zeros((graph.n_steps, graph.n_obs))
        self.to_pose[self.obs_step, np.arange(graph.n_obs)] = 1.0
        self.to_landmark = np.zeros((graph.n_landmarks, graph.n_obs))
        self.to_landmark[self.obs_landmark, np.arange(graph.n_obs)] = 1.0
        wm, wo = graph.motion_whitener, graph.obs_whitener
        self.motion_info, self.obs_info = wm.T @ wm, wo.T @ wo  # W^T W: gradient = -J_raw^T W^T W e

    def __call__(self, x: np.ndarray):
        """``(log_p (C,), gradient (C, n))`` at ``x`` (C, n)."""
        graph = self.graph
        poses, landmarks = graph.unpack(np.asarray(x, dtype=float))
        motion, observed, prior = graph.errors(poses, landmarks)  # unwhitened, wrapped as the objective wraps them
        model = graph.model
        # motion: e_t = s_t - f(s_{t-1}, u_t); d e_t/d s_t = I, d e_t/d s_{t-1} = -F_t
        m_grad = motion @ self.motion_info  # (C, T, 3) = (W^T W e_t)^T
        previous = np.concatenate([np.broadcast_to(graph.data.start_pose, poses[..., :1, :].shape), poses[..., :-1, :]], -2)
        f_state = model.motion.jacobian_state(previous[..., 1:, :], self.controls[1:])  # (C, T-1, 3, 3)
        g_poses = -m_grad
        g_poses[..., :-1, :] += _transpose_times(f_state, m_grad[..., 1:, :])  # F^T (W^T W e)
        # observations: e_k = h(s_k, m_k) - z_k; the robust weight on each
        weighted = observed @ self.obs_info
        squared = weighted[..., 0] * observed[..., 0] + weighted[..., 1] * observed[..., 1]
        rho, weight = graph.obs_loss_terms(squared)
        o_grad = weight[..., None] * weighted  # (C, K, 2)
        h_pose, h_landmark = model.sensor.jacobians(poses[..., self.obs_step, :], landmarks[..., self.obs_landmark, :])
        g_poses -= self.to_pose @ _transpose_times(h_pose, o_grad)  # H_s^T (W^T W e), summed per pose
        g_landmarks = -(self.to_landmark @ _transpose_times(h_landmark, o_grad))
        g_landmarks -= graph.prior_scale ** 2 * prior
        motion_sq = (m_grad * motion).sum((-2, -1))
        log_p = graph.log_normaliser - 0.5 * (motion_sq + rho.sum(-1) + graph.prior_scale ** 2 * (prior ** 2).sum((-2, -1)))
        lead = g_poses.shape[:-2]
        return log_p, np.concatenate([g_poses.reshape(*lead, -1), g_landmarks.reshape(*lead, -1)], -1)


def _transpose_times(matrices, vectors):
    """:math:`A^\top v` for stacks of small matrices (..., i, j) and vectors (..., i), one row at a time
    (a sum over a short axis is slower in numpy than a few products)."""
    out = matrices[..., 0, :] * vectors[..., :1]
    for i in range(1, matrices.shape[-2]):
        out = out + matrices[..., i, :] * vectors[..., i:i + 1]
    return out
