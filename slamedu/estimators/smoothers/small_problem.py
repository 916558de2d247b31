r"""Gauss-Newton's small-problem path: residuals and dense normal equations in one fused pass.

On a problem of a few hundred unknowns (the seed world has 128) every numpy call costs more than
its arithmetic, so the time of a Gauss-Newton run is the number of calls. :class:`FusedGraph` does
the work of :meth:`FactorGraph.residuals <slamedu.factors.FactorGraph.residuals>` and
:meth:`FactorGraph.normal_equations <slamedu.factors.FactorGraph.normal_equations>` for the
models whose formulas it knows (the motion models that move a distance :math:`d` in a direction
:math:`\alpha = \theta + \text{offset}`, :class:`~slamedu.models.CarMotion` and
:class:`~slamedu.models.VelocityMotion`, with the :class:`~slamedu.models.RangeBearingSensor` and
the Gaussian loss) with few calls:

* the residual pass keeps what the Jacobian needs (:math:`\cos\alpha, \sin\alpha` of every motion
  factor, :math:`\Delta_x, \Delta_y, q = r^2` of every observation), so linearising at a point
  whose residuals were just evaluated (every accepted step) computes no trigonometry again;
* the Jacobian blocks are filled entry by entry into preallocated arrays, with no per-call model
  dispatch, and summed into :math:`H = J^\top J` and :math:`g = J^\top r` by one ``bincount`` each.

The formulas are the models' own (:mod:`slamedu.models.motion`, :mod:`slamedu.models.sensors`);
tests/estimators/smoothers/test_small_problem.py checks residuals, gradient and H against the
generic :class:`~slamedu.factors.FactorGraph` to rounding. :func:`fused` returns None for any other
model (and for robust losses): Gauss-Newton then uses the generic graph.
"""
from __future__ import annotations

import math

import numpy as np

from ...factors import FactorGraph
from ...models import CarMotion, RangeBearingSensor, VelocityMotion

TWO_PI = 2.0 * math.pi


def compiled_kernels():
    """The numba kernels (:mod:`~slamedu.estimators.smoothers.small_kernels`), or None without numba."""
    from . import small_kernels

    return small_kernels if small_kernels.AVAILABLE else None


def fused(graph: FactorGraph, compiled: bool | None = None):
    """A :class:`FusedGraph` of ``graph``, or None where its models or loss are not the fused ones.
    ``compiled``: use the numba kernels (None: when numba imports)."""
    model = graph.model
    if (type(model.motion) not in (CarMotion, VelocityMotion) or type(model.sensor) is not RangeBearingSensor
            or graph.obs_loss != "gaussian" or tuple(graph.obs_angle) != (False, True) or graph.n_steps < 1):
        return None
    return FusedGraph(graph, compiled)


def _wrap(angle):
    """:func:`slamedu.geometry.wrap_angle` of an array, in place where it can be."""
    wrapped = np.remainder(angle + math.pi, TWO_PI)
    wrapped -= math.pi
    wrapped[wrapped >= math.pi] -= TWO_PI
    return wrapped


class FusedGraph:
    """``residuals``, ``objective_of`` and ``normal_equations`` of ``graph`` (the methods Gauss-Newton's
    dense path calls), fused; every other use goes to ``graph`` itself."""

    def __init__(self, graph: FactorGraph, compiled: bool | None = None):
        self.graph = graph
        self._kernels = compiled_kernels() if compiled is None or compiled else None
        if compiled and self._kernels is None:
            raise ImportError("compiled: the compiled kernels need numba (pip install 'slamedu[fast]')")
        data, model = graph.data, graph.model
        T, K, M = graph.n_steps, graph.n_obs, graph.n_landmarks
        self.n_steps, self.n_obs, self.n_landmarks, self.n_vars = T, K, M, graph.n_vars
        self._split = 3 * T
        self._start = np.asarray(data.start_pose, dtype=float)
        self._controls = np.asarray(data.controls, dtype=float)
        self._turn = model.motion.turn(self._controls)
        self._motion = model.motion
        self._obs_step, self._obs_landmark = data.obs_step, data.obs_landmark
        self._z_range, self._z_bearing = data.obs_z[:, 0].copy(), data.obs_z[:, 1].copy()
        self._prior_mean = np.asarray(model.landmark_prior_mean, dtype=float)
        self._motion_w, self._obs_w = graph.motion_whitener, graph.obs_whitener
        self._motion_wt, self._obs_wt = graph.motion_whitener.T.copy(), graph.obs_whitener.T.copy()
        self.prior_scale = graph.prior_scale
        self._wrap_motion = graph.wrap_residuals
        # Where each factor's entries of g and H go (poses first, then landmarks): motion factor t on
        # (s_{t-1}, s_t) (its first three columns, on the known start pose for t = 0, carry zeros),
        # observation k on (s_{t_k}, m_{j_k}), the prior on each landmark coordinate.
        split, n = self._split, self.n_vars
        motion = 3 * np.arange(T)[:, None] + np.arange(-3, 3)  # (T, 6)
        motion[0, :3] = 0
        obs = np.empty((K, 5), dtype=np.int64)
        obs[:, :3] = 3 * data.obs_step[:, None] + np.arange(3)
        obs[:, 3:] = split + 2 * data.obs_landmark[:, None] + np.arange(2)
        prior = np.arange(split, n)
        self._columns = np.concatenate([motion.ravel(), obs.ravel(), prior])
        self._blocks = np.concatenate([(motion[:, :, None] * n + motion[:, None, :]).ravel(),
                                       (obs[:, :, None] * n + obs[:, None, :]).ravel(), prior * (n + 1)])
        # The unwhitened Jacobian blocks in that order; only the entries that depend on x are
        # rewritten at each linearisation.
        jac_motion = np.zeros((T, 3, 6))
        jac_motion[:, [0, 1, 2], [3, 4, 5]] = 1.0
        jac_motion[1:, [0, 1, 2], [0, 1, 2]] = -1.0
        self._jac_motion = jac_motion
        jac_obs = np.zeros((K, 2, 5))
        jac_obs[:, 1, 2] = -1.0
        self._jac_obs = jac_obs
        # The factors' J_f^T J_f and J_f^T r_f, written straight into the vectors bincount sums.
        n_motion, n_obs = 36 * T, 25 * K
        self._information = np.empty(n_motion + n_obs + 2 * M)
        self._information[n_motion + n_obs:] = self.prior_scale ** 2
        self._information_motion = self._information[:n_motion].reshape(T, 6, 6)
        self._information_obs = self._information[n_motion: n_motion + n_obs].reshape(K, 5, 5)
        self._gradient_terms = np.empty(6 * T + 5 * K + 2 * M)
        self._gradient_motion = self._gradient_terms[: 6 * T].reshape(T, 6, 1)
        self._gradient_obs = self._gradient_terms[6 * T: 6 * T + 5 * K].reshape(K, 5, 1)
        self._gradient_prior = self._gradient_terms[6 * T + 5 * K:]
        self._cache = None  # (residuals, cos, sin, distance, dx, dy, q, r) of the last residual pass
        if self._kernels is not None:  # the direction is theta + offset (both fused motion models)
            self._distance, self._offset = (np.ascontiguousarray(v, dtype=float) * np.ones(T) for v in
                                            model.motion.move(np.zeros(T), self._controls))
            self._turn = np.ascontiguousarray(self._turn * np.ones(T), dtype=float)
            self._z = np.ascontiguousarray(data.obs_z, dtype=float)
            self._trig = np.empty((T, 2))
            self._prior_pair = self._prior_mean * np.ones(2)
            # H's envelope: pose t's rows start at pose t-1, a landmark's at the first pose that sees it.
            first = np.maximum(3 * (np.arange(split) // 3) - 3, 0)
            landmark_first = np.arange(split, n, 2)
            np.minimum.at(landmark_first, data.obs_landmark, 3 * data.obs_step)
            self._envelope = np.concatenate([first, np.repeat(landmark_first, 2)]).astype(np.int64)

    # --- the calls Gauss-Newton makes --------------------------------------------------
    def residuals(self, x) -> np.ndarray:
        """:meth:`FactorGraph.residuals` at ``x`` (and what the Jacobian there needs, kept)."""
        if self._kernels is not None:
            residuals = np.empty(self.graph.n_residuals)
            self._kernels.residuals(x, self._start, self._distance, self._offset, self._turn, self._obs_step,
                                    self._obs_landmark, self._z, self._motion_w, self._obs_w, self.prior_scale,
                                    self._prior_pair, self._wrap_motion, residuals, self._trig)
            self._cache = (residuals,)
            return residuals
        split = self._split
        poses = x[:split].reshape(-1, 3)
        previous = np.concatenate([self._start, x[: split - 3]]).reshape(-1, 3)
        distance, direction = self._motion.move(previous[:, 2], self._controls)
        cos, sin = np.cos(direction), np.sin(direction)
        motion = poses - previous
        motion[:, 0] -= distance * cos
        motion[:, 1] -= distance * sin
        if self._wrap_motion:
            motion[:, 2] = _wrap(motion[:, 2] - self._turn)
        else:  # the seed notebook's residual: the heading minus the (wrapped) predicted heading
            motion[:, 2] = poses[:, 2] - _wrap(previous[:, 2] + self._turn)
        seen = poses[self._obs_step]
        landmarks = x[split:].reshape(-1, 2)
        where = landmarks[self._obs_landmark]
        dx = where[:, 0] - seen[:, 0]
        dy = where[:, 1] - seen[:, 1]
        q = dx * dx + dy * dy
        r = np.sqrt(q)
        obs = np.empty((self.n_obs, 2))
        obs[:, 0] = r - self._z_range
        obs[:, 1] = _wrap(np.arctan2(dy, dx) - seen[:, 2] - self._z_bearing)
        residuals = np.concatenate([(motion @ self._motion_wt).ravel(), (obs @ self._obs_wt).ravel(),
                                    ((landmarks - self._prior_mean) * self.prior_scale).ravel()])
        self._cache = (residuals, cos, sin, distance, dx, dy, q, r)
        return residuals

    @staticmethod
    def objective_of(residuals) -> float:
        return 0.5 * float(residuals @ residuals)

    def normal_equations(self, x, residuals=None):
        r"""``(objective, r, g, H)`` at ``x``, as :meth:`FactorGraph.normal_equations` (dense H)."""
        cache = self._cache
        if residuals is None or cache is None or cache[0] is not residuals:
            residuals = self.residuals(x)
            cache = self._cache
        if self._kernels is not None:
            hessian, gradient = np.empty((self.n_vars, self.n_vars)), np.empty(self.n_vars)
            self._kernels.normal_equations(x, residuals, self._distance, self._trig, self._obs_step,
                                           self._obs_landmark, self._motion_w, self._obs_w, self.prior_scale,
                                           hessian, gradient)
            return 0.5 * float(residuals @ residuals), residuals, gradient, hessian
        _, cos, sin, distance, dx, dy, q, r = cache
        T, K, n = self.n_steps, self.n_obs, self.n_vars
        jm = self._jac_motion  # d r_t / d theta_{t-1} = -(-d sin alpha, d cos alpha, 1)
        step_sin, step_cos = distance * sin, distance * cos
        jm[1:, 0, 2], jm[1:, 1, 2] = step_sin[1:], -step_cos[1:]
        jo = self._jac_obs
        a, b = dx / r, dy / r
        c, d = dy / q, dx / q
        jo[:, 0, 0], jo[:, 0, 1], jo[:, 0, 3], jo[:, 0, 4] = -a, -b, a, b
        jo[:, 1, 0], jo[:, 1, 1], jo[:, 1, 3], jo[:, 1, 4] = c, -d, -c, d
        motion = self._motion_w @ jm  # (T, 3, 6), whitened
        obs = self._obs_w @ jo  # (K, 2, 5)
        motion_t = np.ascontiguousarray(motion.transpose(0, 2, 1))
        obs_t = np.ascontiguousarray(obs.transpose(0, 2, 1))
        split = self._split
        r_motion = residuals[:split].reshape(T, 3, 1)
        r_obs = residuals[split: split + 2 * K].reshape(K, 2, 1)
        np.matmul(motion_t, motion, out=self._information_motion)
        np.matmul(obs_t, obs, out=self._information_obs)
        np.matmul(motion_t, r_motion, out=self._gradient_motion)
        np.matmul(obs_t, r_obs, out=self._gradient_obs)
        np.multiply(residuals[split + 2 * K:], self.prior_scale, out=self._gradient_prior)
        hessian = np.bincount(self._blocks, self._information, minlength=n * n).reshape(n, n)
        gradient = np.bincount(self._columns, self._gradient_terms, minlength=n)
        return 0.5 * float(residuals @ residuals), residuals, gradient, hessian

    def lower_factor(self, matrix):
        """The Cholesky factor L of ``matrix`` (H, or H plus a diagonal) in Fortran order, computed on H's
        envelope by the compiled kernel; None without the kernels or when a pivot is not positive."""
        if self._kernels is None:
            return None
        factor = np.zeros((self.n_vars, self.n_vars))
        return factor.T if self._kernels.envelope_cholesky(matrix, self._envelope, factor) else None
