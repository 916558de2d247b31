r"""The SLAM posterior as a factor graph: the one objective both smoothers work on.

The unknowns are all poses and all landmarks, stacked into one vector
:math:`x = (s_0, \dots, s_{T-1}, m_0, \dots, m_{M-1})` of length :math:`3T + 2M`.
The posterior is a product of Gaussian factors,

.. math::

    p(S, M \mid Z, U) \propto
    \prod_t N\big(s_t;\, f(s_{t-1}, u_t),\, Q\big)\;
    \prod_k N\big(z_k;\, h(s_{t_k}, m_{j_k}),\, R\big)\;
    \prod_j N\big(m_j;\, \mu_0,\, \sigma_0^2 I\big),

with :math:`s_{-1}` the known start pose. Each factor contributes a *whitened*
residual :math:`r = L^{-1} e` (:math:`L L^\top` its covariance), so

.. math::

    -\log p(x \mid Z, U) = \tfrac12 \lVert r(x) \rVert^2 + \text{const}.

Angle residuals (the heading of each motion factor, the bearing of each
observation) are wrapped to :math:`[-\pi, \pi)`: a heading of
:math:`\pi - 0.01` against a prediction of :math:`-\pi + 0.01` is 0.02 rad off,
not 6.26. The residuals are evaluated in numpy with a sparse Jacobian (for
Gauss-Newton) and in torch over a batch of samples (for the ELBO), from the
same model functions.

**Robust observation losses** (``model.obs_loss``, ``model.loss_scale`` = :math:`c` in standard
deviations). The observation factors' Gaussian term :math:`\tfrac12 e_k^2`, with
:math:`e_k = \lVert r_k\rVert` the whitened residual norm of observation k, becomes
:math:`\tfrac12\rho(e_k^2)`:

.. math::

    \rho_\text{huber}(s) = \begin{cases} s & \sqrt s \le c \\ 2c\sqrt s - c^2 & \text{else}\end{cases},
    \qquad
    \rho_\text{cauchy}(s) = c^2 \log(1 + s / c^2).

Gauss-Newton works on it by iteratively reweighted least squares: with
:math:`w_k = \rho'(e_k^2)` (1 inside Huber's quadratic, :math:`c / e_k` outside,
:math:`1 / (1 + e_k^2/c^2)` for Cauchy), the residual and Jacobian rows of observation k are
scaled by :math:`\sqrt{w_k}` (:meth:`FactorGraph.linearise`), which gives the exact gradient of the
robust objective and a positive semi-definite Gauss-Newton matrix. The objective itself
(:meth:`FactorGraph.objective`, and the torch log joint the variational smoother uses) is the true
robust one, so step acceptance tests the cost that is minimised. ``"gaussian"`` changes nothing.
"""
from __future__ import annotations

import math
from functools import cached_property

import numpy as np
from scipy import sparse

from .data import Dataset, Estimate
from .geometry import array_namespace, wrap_angle
from .factors_torch import TorchFactors
from .models import SlamModel
from .validation import finite_array


class FactorGraph(TorchFactors):
    """Motion, range-bearing and landmark-prior factors of ``data`` under ``model``.

    ``wrap_residuals=False`` reproduces the seed notebook, which leaves the
    heading residual of the motion factors unwrapped (only for teaching).
    """

    def __init__(self, model: SlamModel, data: Dataset, wrap_residuals: bool = True):
        model.check_dataset(data)
        if not data.has_identities:
            raise ValueError(f"obs_landmark: {data.n_unidentified} measurements have no identity (-1); the factor "
                             "graph needs each measurement's landmark (data.with_true_identities(), or an "
                             "association's)")
        self.model, self.data = model, data
        self.wrap_residuals = bool(wrap_residuals)
        self.n_steps, self.n_landmarks, self.n_obs = data.n_steps, data.n_landmarks, data.n_obs
        self.n_vars = 3 * self.n_steps + 2 * self.n_landmarks
        self.n_residuals = 3 * self.n_steps + 2 * self.n_obs + 2 * self.n_landmarks
        # Whitening: r = L^{-1} e, with L the lower Cholesky factor of each covariance.
        self.motion_whitener = np.linalg.inv(np.linalg.cholesky(model.motion_noise))
        self.obs_whitener = np.linalg.inv(np.linalg.cholesky(model.obs_noise))
        self.prior_scale = 1.0 / model.landmark_prior_std
        self.obs_angle = np.asarray(model.sensor.angle_mask, dtype=bool)
        #: log of the Gaussian normalising constants: log p = log_normaliser - ||r||^2 / 2
        self.log_normaliser = (
            -0.5 * self.n_residuals * math.log(2 * math.pi)
            + self.n_steps * np.log(np.abs(np.linalg.det(self.motion_whitener)))
            + self.n_obs * np.log(np.abs(np.linalg.det(self.obs_whitener)))
            + 2 * self.n_landmarks * math.log(self.prior_scale)
        )
        self.obs_loss, self.loss_scale = model.obs_loss, model.loss_scale
        self._obs_rows = slice(3 * self.n_steps, 3 * self.n_steps + 2 * self.n_obs)

    # --- robust observation loss -------------------------------------------------------
    def obs_loss_terms(self, squared):
        r"""``(rho, weight)`` of the observation loss at squared whitened norms ``squared`` (numpy or torch):
        the objective term is ``0.5 * rho`` and ``weight`` = :math:`\rho'` (1 for the Gaussian loss)."""
        xp = array_namespace(squared)
        if self.obs_loss == "gaussian":
            return squared, xp.ones_like(squared)
        c = self.loss_scale
        if self.obs_loss == "huber":
            inside = squared <= c * c
            # the square root only where it is used: finite torch gradients at a zero residual
            norm = xp.sqrt(xp.where(inside, xp.ones_like(squared), squared))
            return xp.where(inside, squared, 2 * c * norm - c * c), xp.where(inside, xp.ones_like(norm), c / norm)
        return c * c * xp.log1p(squared / (c * c)), 1.0 / (1.0 + squared / (c * c))

    def _robust(self, residuals):
        """Objective and per-row square-root weights of a whitened residual vector."""
        obs = residuals[self._obs_rows].reshape(-1, 2)
        rho, weight = self.obs_loss_terms((obs ** 2).sum(-1))
        rest = np.concatenate([residuals[: self._obs_rows.start], residuals[self._obs_rows.stop:]])
        objective = 0.5 * float(rest @ rest) + 0.5 * float(rho.sum())
        root = np.ones(self.n_residuals)
        root[self._obs_rows] = np.repeat(np.sqrt(weight), 2)
        return objective, root

    def linearise(self, x, residuals=None):
        r"""``(objective, r, J)`` at ``x``: the true (robust) objective and the IRLS-weighted residual
        and sparse Jacobian, :math:`J^\top r` its gradient and :math:`J^\top J` its Gauss-Newton matrix
        (plain whitened residual and Jacobian for the Gaussian loss). ``residuals``: :meth:`residuals`
        at ``x`` if already known."""
        residuals = self.residuals(x) if residuals is None else residuals
        jacobian = self.jacobian(x)
        if self.obs_loss == "gaussian":
            return 0.5 * float(residuals @ residuals), residuals, jacobian
        objective, root = self._robust(residuals)
        return objective, residuals * root, sparse.diags(root) @ jacobian

    def _weighted_blocks(self, x, residuals):
        """``(objective, r, motion (T, 3, 6), obs (K, 2, 5))``: the (IRLS-weighted) residual and each
        factor's Jacobian block, motion factor t on (s_{t-1}, s_t) (zero on s_{-1} for t = 0),
        observation k on (s_{t_k}, m_{j_k})."""
        residuals = self.residuals(x) if residuals is None else residuals
        if self.obs_loss == "gaussian":
            objective, root = 0.5 * float(residuals @ residuals), None
        else:
            objective, root = self._robust(residuals)
            residuals = residuals * root
        own, prev, h_pose, h_landmark = self._jacobian_blocks(x)
        T, K = self.n_steps, self.n_obs
        motion = np.zeros((T, 3, 6))  # [d r_t / d s_{t-1} | d r_t / d s_t]; no s_{-1} for t = 0
        motion[1:, :, :3], motion[:, :, 3:] = prev, own
        obs = np.concatenate([h_pose, h_landmark], -1)  # (K, 2, 5)
        if root is not None:
            obs = obs * root[self._obs_rows].reshape(K, 2, 1)
        return objective, residuals, motion, obs

    def information_blocks(self, x, residuals=None):
        """``(motion (T, 6, 6), obs (K, 5, 5))``: each factor's :math:`J_f^\\top J_f` on its variables
        (the order of :meth:`_weighted_blocks`; the landmark prior adds ``prior_scale**2`` to each
        landmark coordinate). ``residuals``: :meth:`residuals` at ``x`` if already known (a robust
        loss weights the observations by them)."""
        _, _, motion, obs = self._weighted_blocks(x, residuals)
        return _transposed(motion) @ motion, _transposed(obs) @ obs

    def normal_equations(self, x, residuals=None):
        r"""``(objective, r, g, H)`` at ``x`` with :math:`H = J^\top J` a dense array, summed factor by
        factor (each adds :math:`J_f^\top J_f` on its few variables; IRLS-weighted under a robust
        loss): for small problems, where forming the sparse J costs more than the arithmetic."""
        objective, residuals, motion, obs = self._weighted_blocks(x, residuals)
        T, K, n = self.n_steps, self.n_obs, self.n_vars
        r_motion = residuals[: 3 * T].reshape(T, 3)
        r_obs = residuals[self._obs_rows].reshape(K, 2)
        r_prior = residuals[self._obs_rows.stop:]
        columns, blocks = self._normal_pattern
        motion_t, obs_t = _transposed(motion), _transposed(obs)
        hessian = np.bincount(blocks, np.concatenate([
            (motion_t @ motion).ravel(), (obs_t @ obs).ravel(),
            np.full(2 * self.n_landmarks, self.prior_scale ** 2)]), minlength=n * n).reshape(n, n)
        gradient = np.bincount(columns, np.concatenate([
            (motion_t @ r_motion[:, :, None]).ravel(), (obs_t @ r_obs[:, :, None]).ravel(),
            self.prior_scale * r_prior]), minlength=n)
        return objective, residuals, gradient, hessian

    @cached_property
    def _normal_pattern(self):
        """Where :meth:`normal_equations` adds each factor's gradient and information entries."""
        T, data = self.n_steps, self.data
        t = np.arange(T)
        motion = np.concatenate([self.pose_index(np.maximum(t - 1, 0)), self.pose_index(t)], -1)  # (T, 6)
        obs = np.concatenate([self.pose_index(data.obs_step), self.landmark_index(data.obs_landmark)], -1)
        prior = self.landmark_index(np.arange(self.n_landmarks)).reshape(-1)
        n = self.n_vars
        blocks = np.concatenate([(motion[:, :, None] * n + motion[:, None, :]).ravel(),
                                 (obs[:, :, None] * n + obs[:, None, :]).ravel(), prior * n + prior])
        return np.concatenate([motion.ravel(), obs.ravel(), prior]), blocks

    def objective_of(self, residuals) -> float:
        """:meth:`objective` from the residual vector :meth:`residuals` gives."""
        if self.obs_loss == "gaussian":
            return 0.5 * float(residuals @ residuals)
        return self._robust(residuals)[0]

    # --- packing ---------------------------------------------------------------
    def pack(self, poses, landmarks) -> np.ndarray:
        """``(T, 3)`` poses and ``(M, 2)`` landmarks into one vector ``x``."""
        return np.concatenate([np.asarray(poses, float).reshape(-1), np.asarray(landmarks, float).reshape(-1)])

    def unpack(self, x):
        """``x`` (..., n) back into poses (..., T, 3) and landmarks (..., M, 2) (numpy or torch)."""
        split = 3 * self.n_steps
        lead = x.shape[:-1]
        return x[..., :split].reshape(*lead, self.n_steps, 3), x[..., split:].reshape(*lead, self.n_landmarks, 2)

    def pose_index(self, t):
        """Indices of pose ``t`` in ``x``."""
        return 3 * np.asarray(t)[..., None] + np.arange(3)

    def landmark_index(self, j):
        """Indices of landmark ``j`` in ``x``."""
        return 3 * self.n_steps + 2 * np.asarray(j)[..., None] + np.arange(2)

    # --- residuals ---------------------------------------------------------------
    def errors(self, poses, landmarks):
        """Unwhitened errors of every factor, angles wrapped as the objective wraps them, for a batch (numpy or
        torch): motion (..., T, 3), observation (..., K, 2), landmark prior (..., M, 2)."""
        return self._errors(poses, landmarks)

    def _errors(self, poses, landmarks):
        """Unwhitened errors of every factor: motion (..., T, 3), observation (..., K, 2), prior (..., M, 2)."""
        model, data = self.model, self.data
        if array_namespace(poses) is np:
            return self._errors_numpy(poses, landmarks)
        return self._errors_torch(poses, landmarks)

    def _errors_numpy(self, poses, landmarks):
        """:meth:`_errors` for numpy arrays, the same formulas with the wraps done in place (the
        smoothers of small problems call it every iteration, where numpy's per-call cost is the time)."""
        model, data = self.model, self.data
        previous = np.empty(poses.shape)
        previous[..., 0, :] = data.start_pose
        previous[..., 1:, :] = poses[..., :-1, :]
        motion = poses - model.motion.f(previous, data.controls)
        if self.wrap_residuals:
            motion[..., 2] = wrap_angle(motion[..., 2])
        observed = model.sensor.h(poses[..., data.obs_step, :], landmarks[..., data.obs_landmark, :])
        observed -= data.obs_z
        for i, angle in enumerate(self.obs_angle):
            if angle:
                observed[..., i] = wrap_angle(observed[..., i])
        return motion, observed, landmarks - model.landmark_prior_mean

    def residuals(self, x) -> np.ndarray:
        """Whitened residual vector ``r(x)`` (numpy), motion then observations then prior."""
        poses, landmarks = self.unpack(np.asarray(x, dtype=float))
        motion, observed, prior = self._errors(poses, landmarks)
        return np.concatenate([
            (motion @ self.motion_whitener.T).reshape(-1),
            (observed @ self.obs_whitener.T).reshape(-1),
            (prior * self.prior_scale).reshape(-1),
        ])

    def objective(self, x) -> float:
        r"""The negative log posterior up to a constant: :math:`\tfrac12 \lVert r(x) \rVert^2` for the
        Gaussian loss, with the observation terms :math:`\tfrac12\rho(e_k^2)` under a robust one."""
        return self.objective_of(self.residuals(x))

    # --- Jacobian ----------------------------------------------------------------
    @cached_property
    def _jacobian_pattern(self):
        """The CSR layout of the Jacobian, ``(indices, indptr)``, in the order :meth:`jacobian` lays out
        its values, row by row with the columns increasing: the motion rows of step 0 (its own pose), of
        steps t >= 1 (pose t-1, then pose t), the observation rows (the pose, then the landmark), the
        prior rows. No sort: the factor graph's order is already CSR's."""
        T, K, data = self.n_steps, self.n_obs, self.data
        own = self.pose_index(np.arange(T))  # (T, 3)
        motion = np.concatenate([own[:-1], own[1:]], -1)  # (T-1, 6): step t >= 1 on (s_{t-1}, s_t)
        obs = np.concatenate([self.pose_index(data.obs_step), self.landmark_index(data.obs_landmark)], -1)  # (K, 5)
        indices = np.concatenate([np.tile(own[0], 3), np.repeat(motion, 3, axis=0).ravel(),
                                  np.repeat(obs, 2, axis=0).ravel(), 3 * T + np.arange(2 * self.n_landmarks)])
        counts = np.concatenate([np.full(3, 3), np.full(3 * (T - 1), 6), np.full(2 * K, 5),
                                 np.ones(2 * self.n_landmarks, dtype=int)])
        return indices, np.concatenate([[0], np.cumsum(counts)])

    def _jacobian_blocks(self, x):
        """The whitened Jacobian blocks at ``x``: of motion factor t on s_t (T, 3, 3) and on s_{t-1}
        (T-1, 3, 3, for t >= 1), of each observation on its pose (K, 2, 3) and landmark (K, 2, 2)."""
        poses, landmarks = self.unpack(np.asarray(x, dtype=float))
        model, data = self.model, self.data
        motion_jac = model.motion.jacobian_state(poses[:-1], data.controls[1:])  # (T-1, 3, 3)
        own = np.broadcast_to(self.motion_whitener, (self.n_steps, 3, 3))
        prev = -self.motion_whitener @ motion_jac
        h_pose, h_landmark = model.sensor.jacobians(poses[data.obs_step], landmarks[data.obs_landmark])
        return own, prev, self.obs_whitener @ h_pose, self.obs_whitener @ h_landmark

    def jacobian(self, x) -> sparse.csr_matrix:
        """The sparse Jacobian ``dr/dx`` (n_residuals x n_vars) at ``x``."""
        own, prev, h_pose, h_landmark = self._jacobian_blocks(x)
        values = np.concatenate([
            own[0].ravel(), np.concatenate([prev, own[1:]], -1).ravel(),
            np.concatenate([h_pose, h_landmark], -1).ravel(), np.full(2 * self.n_landmarks, self.prior_scale),
        ])
        indices, indptr = self._jacobian_pattern
        return sparse.csr_matrix((values, indices, indptr), shape=(self.n_residuals, self.n_vars))

    def gradient(self, x) -> np.ndarray:
        r"""Gradient of the objective, :math:`J^\top r` at ``x`` (IRLS-weighted under a robust loss)."""
        _, residuals, jacobian = self.linearise(x)
        return jacobian.T @ residuals

    def information(self, x) -> sparse.csr_matrix:
        r"""The Gauss-Newton information matrix :math:`\Lambda = J^\top J` at ``x`` (sparse, n_vars square;
        IRLS-weighted under a robust loss).

        At the MAP, :math:`N(\hat x, \Lambda^{-1})` is the Laplace approximation of the posterior.
        """
        jacobian = self.linearise(x)[2]
        return (jacobian.T @ jacobian).tocsr()

    def initial_guess(self) -> np.ndarray:
        """Dead reckoning for the poses; each landmark from its first sighting (else the prior mean)."""
        data, model = self.data, self.model
        poses = data.dead_reckoning if data.dead_reckoning is not None else model.motion.rollout(data.start_pose, data.controls)
        landmarks = np.tile(model.landmark_prior_mean, (self.n_landmarks, 1))
        first = np.unique(data.obs_landmark, return_index=True)[1]
        js = data.obs_landmark[first]
        landmarks[js] = model.sensor.inverse(poses[data.obs_step[first]], data.obs_z[first])
        return self.pack(poses, landmarks)


def _transposed(blocks):
    """Each block of a stack (n, p, q) transposed, contiguous: (n, q, p) (numpy's batched matmul
    is fastest on contiguous operands)."""
    return np.ascontiguousarray(np.swapaxes(blocks, 1, 2))


def initial_vector(graph: FactorGraph, initial) -> np.ndarray:
    """The smoothers' starting point ``x0`` (3T + 2M) from ``run``'s ``initial`` argument.

    None or ``"dead-reckoning"``: dead-reckoned poses and each landmark at its first sighting;
    an :class:`~slamedu.Estimate` of the same T and M (e.g. a filter's); or a vector ``x0``.
    """
    if initial is None or (isinstance(initial, str) and initial == "dead-reckoning"):
        return graph.initial_guess()
    if isinstance(initial, str):
        raise ValueError(f"initial: unknown value {initial!r}, expected None, 'dead-reckoning', an Estimate "
                         "or an array x0")
    if isinstance(initial, Estimate):
        if initial.n_steps != graph.n_steps or initial.n_landmarks != graph.n_landmarks:
            raise ValueError(f"initial: the Estimate has T={initial.n_steps}, M={initial.n_landmarks} but the "
                             f"dataset has T={graph.n_steps}, M={graph.n_landmarks}")
        return graph.pack(initial.poses, initial.landmarks)
    x0 = finite_array("initial", initial, (None,))
    if len(x0) != graph.n_vars:
        raise ValueError(f"initial: expected a vector of 3T + 2M = {graph.n_vars} numbers "
                         f"(T={graph.n_steps}, M={graph.n_landmarks}), got {len(x0)}")
    return x0
