r"""Compiled kernels (numba) of :class:`~slamedu.estimators.smoothers.small_problem.FusedGraph`: one pass
over the factors for the residuals, one for :math:`g = J^\top r` and the dense :math:`H = J^\top J`.

Imported only when numba is (``pip install 'slamedu[fast]'``); without it the fused numpy code runs,
with the same values (tests/estimators/smoothers/test_small_problem.py compares both with the generic
:class:`~slamedu.factors.FactorGraph`). The formulas are those of the motion models that move a
distance :math:`d_t` in the direction :math:`\alpha_t = \theta_{t-1} + o_t` and turn by
:math:`\tau_t` (:class:`~slamedu.models.CarMotion`, :class:`~slamedu.models.VelocityMotion`) and of
the :class:`~slamedu.models.RangeBearingSensor`. Compiled once and cached on disk (``cache=True``;
the first run in a fresh install compiles for a few seconds); numpy's error model, so that 0/0 gives
NaN (and the smoother's "diverged" hint), as in the numpy path.
"""
from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
    AVAILABLE = True
except ImportError:  # without numba these stay plain Python, unused (small_problem imports this module only to use it)
    AVAILABLE = False

    def njit(**_options):
        return lambda function: function

TWO_PI = 2.0 * math.pi


@njit(cache=True, error_model="numpy")
def _wrap(angle):
    wrapped = (angle + math.pi) % TWO_PI - math.pi
    return wrapped - TWO_PI if wrapped >= math.pi else wrapped


@njit(cache=True, error_model="numpy")
def residuals(x, start, distance, offset, turn, obs_step, obs_landmark, z, motion_w, obs_w, prior_scale,
              prior_mean, wrap_motion, out, trig):
    """Whitened residuals of ``x`` into ``out`` (motion, observations, prior) and ``(cos, sin)`` of each
    motion factor's direction into ``trig``; returns the objective :math:`\\tfrac12\\lVert r\\rVert^2`."""
    T, K = distance.shape[0], obs_step.shape[0]
    split = 3 * T
    error = np.empty(3)
    for t in range(T):
        if t == 0:
            px, py, pt = start[0], start[1], start[2]
        else:
            px, py, pt = x[3 * t - 3], x[3 * t - 2], x[3 * t - 1]
        c, s = math.cos(pt + offset[t]), math.sin(pt + offset[t])
        trig[t, 0], trig[t, 1] = c, s
        error[0] = x[3 * t] - px - distance[t] * c
        error[1] = x[3 * t + 1] - py - distance[t] * s
        if wrap_motion:
            error[2] = _wrap(x[3 * t + 2] - pt - turn[t])
        else:  # the seed notebook's residual
            error[2] = x[3 * t + 2] - _wrap(pt + turn[t])
        for i in range(3):
            out[3 * t + i] = motion_w[i, 0] * error[0] + motion_w[i, 1] * error[1] + motion_w[i, 2] * error[2]
    for k in range(K):
        p, m = 3 * obs_step[k], split + 2 * obs_landmark[k]
        dx, dy = x[m] - x[p], x[m + 1] - x[p + 1]
        e0 = math.sqrt(dx * dx + dy * dy) - z[k, 0]
        e1 = _wrap(math.atan2(dy, dx) - x[p + 2] - z[k, 1])
        out[split + 2 * k] = obs_w[0, 0] * e0 + obs_w[0, 1] * e1
        out[split + 2 * k + 1] = obs_w[1, 0] * e0 + obs_w[1, 1] * e1
    rows = split + 2 * K
    for i in range(x.shape[0] - split):
        out[rows + i] = (x[split + i] - prior_mean[i % 2]) * prior_scale
    total = 0.0
    for i in range(out.shape[0]):
        total += out[i] * out[i]
    return 0.5 * total


@njit(cache=True, error_model="numpy")
def normal_equations(x, r, distance, trig, obs_step, obs_landmark, motion_w, obs_w, prior_scale, hessian, gradient):
    """:math:`g = J^\\top r` into ``gradient`` and :math:`H = J^\\top J` into ``hessian`` (dense), factor by
    factor; ``trig``: what :func:`residuals` kept at this ``x``."""
    T, K = distance.shape[0], obs_step.shape[0]
    split = 3 * T
    hessian[:] = 0.0
    gradient[:] = 0.0
    jac = np.zeros((3, 6))  # whitened, on (s_{t-1}, s_t)
    index = np.empty(6, np.int64)
    for t in range(T):
        # d r / d theta_{t-1} = -W (-d sin alpha, d cos alpha, 1); d r / d s_{t-1} = -W F; d r / d s_t = W
        f02, f12 = -distance[t] * trig[t, 1], distance[t] * trig[t, 0]
        for i in range(3):
            for j in range(3):
                jac[i, 3 + j] = motion_w[i, j]
                jac[i, j] = -motion_w[i, j]
            jac[i, 2] -= motion_w[i, 0] * f02 + motion_w[i, 1] * f12
        for j in range(3):
            index[j], index[3 + j] = 3 * t - 3 + j, 3 * t + j
        first = 0 if t > 0 else 3  # no start-pose unknowns
        for a in range(first, 6):
            total = 0.0
            for i in range(3):
                total += jac[i, a] * r[3 * t + i]
            gradient[index[a]] += total
            for b in range(first, 6):
                total = 0.0
                for i in range(3):
                    total += jac[i, a] * jac[i, b]
                hessian[index[a], index[b]] += total
    unwhitened = np.empty((2, 5))
    jac_obs = np.empty((2, 5))
    for k in range(K):
        p, m = 3 * obs_step[k], split + 2 * obs_landmark[k]
        dx, dy = x[m] - x[p], x[m + 1] - x[p + 1]
        q = dx * dx + dy * dy
        rng = math.sqrt(q)
        a_, b_, c_, d_ = dx / rng, dy / rng, dy / q, dx / q
        unwhitened[0, 0], unwhitened[0, 1], unwhitened[0, 2], unwhitened[0, 3], unwhitened[0, 4] = -a_, -b_, 0.0, a_, b_
        unwhitened[1, 0], unwhitened[1, 1], unwhitened[1, 2], unwhitened[1, 3], unwhitened[1, 4] = c_, -d_, -1.0, -c_, d_
        for i in range(2):
            for j in range(5):
                jac_obs[i, j] = obs_w[i, 0] * unwhitened[0, j] + obs_w[i, 1] * unwhitened[1, j]
        index[0], index[1], index[2], index[3], index[4] = p, p + 1, p + 2, m, m + 1
        r0, r1 = r[split + 2 * k], r[split + 2 * k + 1]
        for a in range(5):
            gradient[index[a]] += jac_obs[0, a] * r0 + jac_obs[1, a] * r1
            for b in range(5):
                hessian[index[a], index[b]] += jac_obs[0, a] * jac_obs[0, b] + jac_obs[1, a] * jac_obs[1, b]
    rows = split + 2 * K
    for i in range(x.shape[0] - split):
        hessian[split + i, split + i] += prior_scale * prior_scale
        gradient[split + i] += prior_scale * r[rows + i]


@njit(cache=True, error_model="numpy")
def envelope_cholesky(matrix, first, factor):
    """Cholesky :math:`H = L L^\\top` of a symmetric ``matrix`` whose row i has no entries left of column
    ``first[i]`` (the envelope: poses tied to their neighbours in time, landmarks to the poses from
    their first sighting on). The envelope keeps all of L's fill, so only its entries are computed:
    a pose row costs a few products, not a row of the dense matrix. ``factor`` (zeros on entry) gets
    :math:`L^\\top`, so that ``factor.T`` is L in Fortran order (LAPACK's). False when a pivot is not
    positive (the caller then takes LAPACK's dense Cholesky and its regularisation)."""
    n = matrix.shape[0]
    for i in range(n):
        start = first[i]
        for j in range(start, i + 1):
            total = matrix[i, j]
            for k in range(max(start, first[j]), j):
                total -= factor[k, i] * factor[k, j]
            if j == i:
                if not total > 0.0:
                    return False
                factor[i, i] = math.sqrt(total)
            else:
                factor[j, i] = total / factor[j, j]
    return True
