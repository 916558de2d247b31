r"""The rigid-motion (gauge) step of :class:`~slamedu.estimators.smoothers.gauss_newton.GaussNewtonSmoother`.

Move every pose and every observed landmark by one rigid motion :math:`T` of the plane (a rotation
about the start pose's position and a translation): each relative factor, the odometry between
consecutive poses and each range-bearing measurement, is unchanged (the motion and sensor models
are rigid-motion equivariant). Only two kinds of factor see :math:`T`: the first motion factor,
which ties :math:`s_0` to the known start pose, and the landmark priors. So the objective along the
three directions of :math:`T` is set by one motion factor and by priors of some hundred metres: it
is almost flat, and on a long run those directions are the slowest the iteration has.

Why Gauss-Newton alone is slow along them: its linear model moves the poses along the rotation's
*tangent*, :math:`\delta p_t = \delta\theta\,(p_t - c)^\perp`, which stretches the path by
:math:`\tfrac12\delta\theta^2 \lVert p_t - c\rVert` at a pose :math:`\lVert p_t - c\rVert` from the
centre; on a circuit of 150 m radius every relative factor then pays for that stretch, and the steps
along the rotation come out a fixed fraction of what is left (measured at T = 30,000, M = 1000: ten
successive steps parallel to within 1e-4, each 0.7-0.9 of the last, the objective creeping by a few
hundredths an iteration; at T = 10^5, 30 of the 34 iterations).

:func:`rigid_alignment` instead solves for :math:`T` exactly: three unknowns, the residuals of the
first motion factor and of the observed landmarks' priors (:math:`O(M)`, a few Gauss-Newton
iterations on a 3 x 3 system). The smoother applies it to each accepted point and keeps it only if
the whole objective, evaluated afresh, is lower (so it is a descent step whatever the model); the
optimum is the same one, reached without the creep: at T = 30,000 from the same start 6 iterations
instead of 9, to an objective 0.0096 lower (the old iteration, run on to 1e-13, reaches the same one).
It changes where a run that stops on its tolerances stands along the rotation, and with it the pose
RMSE against the truth: at T = 30,000 0.961 m, against 1.238 m for the old default stop and 0.960 m
for the old iteration run to 1e-13.
"""
from __future__ import annotations

import numpy as np

from ...geometry import wrap_angle

#: Gauss-Newton iterations of the three-unknown problem (it converges in two or three).
MAX_ITERATIONS = 6


def _moved(points, centre, angle, shift):
    """``points`` (n, 2) rotated by ``angle`` about ``centre`` and then shifted by ``shift`` (2,)."""
    c, s = np.cos(angle), np.sin(angle)
    d = points - centre
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], -1) + centre + shift


def rigid_alignment(graph, x):
    """``x`` with its poses and observed landmarks moved by the rigid motion that minimises the objective
    of ``graph`` (a :class:`~slamedu.factors.FactorGraph`) among rigid motions of ``x``, found from the
    first motion factor and the landmark priors only (module docstring); ``x`` itself when nothing moves."""
    data, model = graph.data, graph.model
    poses, landmarks = graph.unpack(np.asarray(x, dtype=float))
    observed = data.landmark_observed
    first_goal = np.asarray(model.motion.f(data.start_pose, data.controls[0]), dtype=float)
    centre = np.asarray(data.start_pose[:2], dtype=float)
    seen = landmarks[observed]
    prior_mean = np.asarray(model.landmark_prior_mean, dtype=float)
    whitener, scale = graph.motion_whitener, graph.prior_scale
    wrap = graph.wrap_residuals

    def residuals(params):
        angle, shift = params[0], params[1:]
        s0 = np.concatenate([_moved(poses[:1, :2], centre, angle, shift)[0], [poses[0, 2] + angle]])
        motion = s0 - first_goal
        if wrap:
            motion[2] = wrap_angle(motion[2])
        return np.concatenate([whitener @ motion, scale * (_moved(seen, centre, angle, shift) - prior_mean).ravel()])

    def jacobian(params):
        angle = params[0]
        c, s = np.cos(angle), np.sin(angle)
        points = np.vstack([poses[:1, :2], seen]) - centre
        turned = np.stack([-s * points[:, 0] - c * points[:, 1], c * points[:, 0] - s * points[:, 1]], -1)
        jac = np.zeros((3 + 2 * len(seen), 3))
        first = np.zeros((3, 3))
        first[:2, 0], first[2, 0], first[:2, 1:] = turned[0], 1.0, np.eye(2)
        jac[:3] = whitener @ first
        jac[3::2, 0], jac[4::2, 0] = scale * turned[1:, 0], scale * turned[1:, 1]
        jac[3::2, 1], jac[4::2, 2] = scale, scale
        return jac

    params = np.zeros(3)
    r = residuals(params)
    for _ in range(MAX_ITERATIONS):
        jac = jacobian(params)
        step = -np.linalg.solve(jac.T @ jac, jac.T @ r)
        trial = residuals(params + step)
        if not trial @ trial < r @ r:
            break
        params, r = params + step, trial
        if np.abs(step).max() < 1e-15:
            break
    if not np.any(params):
        return x
    angle, shift = params[0], params[1:]
    moved_poses = poses.copy()
    moved_poses[:, :2] = _moved(poses[:, :2], centre, angle, shift)
    moved_poses[:, 2] += angle
    moved_landmarks = landmarks.copy()
    moved_landmarks[observed] = _moved(seen, centre, angle, shift)
    return graph.pack(moved_poses, moved_landmarks)

