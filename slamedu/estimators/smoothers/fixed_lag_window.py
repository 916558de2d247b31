r"""The window of the fixed-lag smoother: one step's Gauss-Newton problem over the active variables.

:class:`~slamedu.estimators.smoothers.fixed_lag.FixedLagSmoother` (:mod:`~slamedu.estimators.smoothers.fixed_lag`: the
estimator, its steps, the marginalisation of the oldest pose into the prior, and the whole algorithm
in its module docstring) builds a ``Window`` at each step and solves it here; the window reads the
run's state (its prior and estimates) and writes its answer back. The Gaussian pieces both use (factor
blocks, the Kalman update, the Schur complement, the window's Gaussian) are in
:mod:`~slamedu.estimators.smoothers.window`. The imports go one way: the estimator imports this module, never
the reverse.

**Only the active variables are solved for.** A landmark not measured inside the window
(*passive*) enters the cost only through the Gaussian prior, so for any value of the *active*
variables (the window's poses and the :math:`k` landmarks measured in it) the best passive
landmarks are the conditional mean :math:`\mu_P + P_{PA} P_{AA}^{-1} (y_A \ominus \mu_A)`, and
what is left is the same cost over the active variables with the marginal prior
:math:`N(\mu_A, P_{AA})`. Gauss-Newton therefore works on :math:`3(L+1) + 2k` unknowns
(:math:`k` is 10 to 30 here, however large the map) and the passive landmarks follow once, at
the answer. Nothing is approximated: the result is the minimiser of the whole window's cost, and
its Laplace covariance is the whole window's.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import linalg
from scipy.linalg import lapack

from ...geometry import wrap_angle
from .window import block_indices, cholesky, cholesky_solve, spd_inverse


#: The most times a Gauss-Newton step that raises the window's cost is halved.
_HALVINGS = 10
POSE, XY = np.arange(3), np.arange(2)
_MOTION_COLUMNS = 3 * np.arange(64)[:, None] + np.arange(6)  # motion factor i's columns, [s_{i-1}, s_i]
_NO_MOTION = np.zeros((0, 3))  # the motion errors of a window without motion factors
_NO_MOTION_ERROR = np.zeros((1, 3))  # the error of a motion factor at s_t = f(s_{t-1}, u_t)


class Window:
    r"""One step's Gauss-Newton problem over the active variables: the landmarks measured in the window, then its poses.

    The unknowns are :math:`x = (m_{j_1}, \dots, m_{j_k}, s_a, \dots, s_t)` (2 and 3 each), so
    that the prior's variables, the active landmarks and :math:`s_a`, are the first
    :math:`2k + 3`; their prior is the marginal :math:`N(\mu_A, P_{AA})`, its information
    :math:`P_{AA}^{-1}` formed once per step. The factors, the motion factors (3 rows, on
    :math:`[s_{i-1}, s_i]`) then the measurements (2 rows, on [pose, landmark]), are held alike
    as 3 x 6 blocks, a measurement's padded with zeros, so that each operation on them is one.

    ``state`` is the state of a :class:`~slamedu.estimators.smoothers.fixed_lag.FixedLagSmoother` run at
    step ``t``: the window reads its data, prior and estimates, and :meth:`solve` writes the answer back to it.
    ``previous``: the last step's window, whose motion factors this one starts from.
    """

    def __init__(self, state, t: int, previous=None):
        self.state = state
        data, first = state.data, state.first
        offsets = data.obs_offsets
        lo, hi = offsets[first], offsets[t + 1]
        self.first, self.n_poses = first, t - first + 1
        self.n_motion = n_motion = t - first
        self.first_count = offsets[first + 1] - lo
        self.obs_pose = data.obs_step[lo:hi] - first
        self.z = data.obs_z[lo:hi]
        # the motion factors' controls, and u_{t+1}: the next step's prediction rides along in the same calls
        self.controls_ahead = data.controls[first + 1:t + 2]
        slots = state.slot[data.obs_landmark[lo:hi]]
        measured = np.zeros(len(state.slot), dtype=bool)
        measured[slots] = True
        self.active = np.flatnonzero(measured)  # the slots measured in the window, in order
        local = np.empty(len(state.slot), dtype=int)
        local[self.active] = np.arange(len(self.active))
        self.obs_local = local[slots]
        self.n_landmark = n_landmark = 2 * len(self.active)
        self.n_prior = m = n_landmark + 3
        self.n = n = n_landmark + 3 * self.n_poses
        self.prior_rows = np.concatenate([(3 + 2 * self.active[:, None] + XY).ravel(), POSE])  # in (mean, cov)
        self.prior_information = spd_inverse(state.cov[:, self.prior_rows][self.prior_rows])
        self.x = np.concatenate([state.landmarks[self.active].ravel(), state.poses[first:t + 1].ravel()])
        # the prior's heading within pi of the estimate's: x - mu needs no wrapping while Gauss-Newton runs
        self.prior_mean = state.mean[self.prior_rows]
        self.prior_mean[-1] = self.x[n_landmark + 2] - wrap_angle(self.x[n_landmark + 2] - self.prior_mean[-1])
        columns = self.factor_columns(n_landmark, 2 * self.obs_local[:, None] + XY, local=False)
        # one scatter builds both: the factors' part of the information's n x n entries, then the gradient's n
        self.system_index = np.concatenate([n * n + np.arange(m), block_indices(columns, n), n * n + columns.ravel()])
        self.template = np.zeros((n_motion + len(self.z), 3, 6))  # J = W [-F, I] for a motion factor
        self.template[:n_motion, :, 3:] = state.motion_w
        self.motion_transition = np.zeros((0, 3, 3))
        # where the Jacobians of the variables in the prior are evaluated, with FEJ
        self.fej_pose = state.fej_pose if state.fej and first > 0 else None
        self.fej_mask = None
        if state.fej and state.in_prior[self.active].any():
            self.fej_mask = state.in_prior[self.active][:, None]
            self.fej_landmarks = state.fej_landmarks[self.active]
        # the passive landmarks stay put while Gauss-Newton runs: their part of the norm of the window
        landmarks = state.landmarks[:len(state.ids)].ravel()
        self.passive_norm2 = float(landmarks @ landmarks) - float(self.x[:n_landmark] @ self.x[:n_landmark])
        # the previous window's motion factors are linearised where this one starts (the new one's error is nil)
        self.previous = previous if previous is not None and n_motion > 0 else None
        if previous is not None:  # its own predecessor is spent: a chain of them would keep every window alive
            previous.previous = None

    def factor_columns(self, pose_base, landmark_cols, local=True):
        """The window columns (K, 6) of each factor's six Jacobian columns, poses from ``pose_base``.

        ``landmark_cols``: each active landmark's two columns (``local``), or each measurement's.
        A measurement's sixth column is zero: it points at column 0.
        """
        columns = np.zeros((self.n_motion + len(self.z), 6), dtype=int)
        columns[:self.n_motion] = pose_base + _MOTION_COLUMNS[:self.n_motion] if self.n_motion <= len(_MOTION_COLUMNS) \
            else pose_base + 3 * np.arange(self.n_motion)[:, None] + np.arange(6)  # s_{i-1}, s_i
        columns[self.n_motion:, :3] = pose_base + 3 * self.obs_pose[:, None] + POSE
        columns[self.n_motion:, 3:5] = landmark_cols[self.obs_local] if local else landmark_cols
        return columns

    def pose_at(self, x, i):
        return x[self.n_landmark + 3 * i:self.n_landmark + 3 * i + 3]

    def ahead(self):
        r"""``(f(s_t, u_{t+1}), F there)`` at the last linearisation point: the next step's predicted pose and the
        Jacobian of its motion factor (at :math:`s_t`'s first estimate if FEJ holds it), from the window's own
        motion-model calls where it has motion factors."""
        if self.ahead_pose is None or self.ahead_transition is None:
            pose, control = self.pose_at(self.x_lin, self.n_poses - 1), self.controls_ahead[-1]
            motion = self.state.model.motion
            self.ahead_pose = motion.f(pose, control)
            self.ahead_transition = motion.jacobian_state(
                self.fej_pose if self.fej_pose is not None and self.n_poses == 1 else pose, control)
        return self.ahead_pose, self.ahead_transition

    # --- cost and linearisation ------------------------------------------------------
    def residuals(self, x):
        """``(cost, parts)`` at ``x``: the whitened residuals only (a line-search trial needs no more)."""
        model, state, n_motion = self.state.model, self.state, self.n_motion
        poses = x[self.n_landmark:].reshape(-1, 3)
        offset = x[:self.n_prior] - self.prior_mean
        prior_gradient = self.prior_information @ offset
        residual = np.zeros((n_motion + len(self.z), 3))  # whitened; a measurement's third row is zero
        motion_error, ahead = _NO_MOTION, None
        if self.previous is not None and x is self.x_start:  # the previous window's motion factors, and a nil one
            kept = self.first - self.previous.first
            motion_error = np.concatenate([self.previous.motion_error[kept:], _NO_MOTION_ERROR])
            residual[:n_motion - 1] = self.previous.residual[kept:self.previous.n_motion]
        elif n_motion:
            predicted = model.motion.f(poses[:len(self.controls_ahead)], self.controls_ahead)
            motion_error = model.motion.residual(poses[1:], predicted[:n_motion])
            np.matmul(motion_error, state.motion_w.T, out=residual[:n_motion])
            ahead = predicted[n_motion] if len(predicted) > n_motion else None
        obs_poses = obs_landmarks = None
        if len(self.z):
            obs_poses, obs_landmarks = poses[self.obs_pose], x[:self.n_landmark].reshape(-1, 2)[self.obs_local]
            np.matmul(model.sensor.residual(self.z, model.sensor.h(obs_poses, obs_landmarks)), state.obs_w.T,
                      out=residual[n_motion:, :2])
        squares = offset @ prior_gradient + np.vdot(residual, residual)
        return 0.5 * float(squares), (prior_gradient, motion_error, residual, obs_poses, obs_landmarks, ahead)

    def linearise(self, x, parts):
        r"""The Gauss-Newton system at ``x`` (``parts`` from :meth:`residuals` there): :math:`(H, g)`.

        Keeps the point and each factor's residual and Jacobian there (for :meth:`factor_blocks`
        and the next marginalisation).
        """
        model, state, n, n_motion = self.state.model, self.state, self.n, self.n_motion
        prior_gradient, self.motion_error, self.residual, obs_poses, obs_landmarks, self.ahead_pose = parts
        self.x_lin = x
        self.jacobian = jacobian = self.template.copy()
        self.ahead_transition = None
        if n_motion and self.previous is not None and x is self.x_start:  # the previous window's, and its look-ahead
            kept = self.first - self.previous.first
            self.motion_transition = np.concatenate([self.previous.motion_transition[kept:],
                                                     self.previous.ahead()[1][None]])
            np.matmul(state.minus_motion_w, self.motion_transition[-1], out=jacobian[n_motion - 1, :, :3])
            jacobian[:n_motion - 1] = self.previous.jacobian[kept:self.previous.n_motion]
        elif n_motion:
            previous = x[self.n_landmark:self.n_landmark + 3 * len(self.controls_ahead)].reshape(-1, 3)
            if self.fej_pose is not None:
                previous = np.concatenate([self.fej_pose[None], previous[1:]])
            transition = model.motion.jacobian_state(previous, self.controls_ahead)
            self.motion_transition = transition[:n_motion]
            if len(transition) > n_motion:
                self.ahead_transition = transition[n_motion]
            np.matmul(state.minus_motion_w, self.motion_transition, out=jacobian[:n_motion, :, :3])
        if len(self.z):  # the residual is z - h: its Jacobian is minus H, whitened; columns [pose, landmark]
            if self.fej_pose is not None:
                obs_poses = np.where((self.obs_pose == 0)[:, None], self.fej_pose, obs_poses)
            if self.fej_mask is not None:
                estimates = x[:self.n_landmark].reshape(-1, 2)
                obs_landmarks = np.where(self.fej_mask, self.fej_landmarks, estimates)[self.obs_local]
            h_pose, h_landmark = model.sensor.jacobians(obs_poses, obs_landmarks)
            np.matmul(state.minus_obs_w, h_pose, out=jacobian[n_motion:, :2, :3])
            np.matmul(state.minus_obs_w, h_landmark, out=jacobian[n_motion:, :2, 3:5])
        system = np.bincount(self.system_index, np.concatenate([
            prior_gradient, self.factor_blocks(), (self.residual[:, None, :] @ jacobian).ravel()]), minlength=n * (n + 1))
        information = system[:n * n].reshape(n, n)
        information[:self.n_prior, :self.n_prior] += self.prior_information
        return information, system[n * n:]

    def factor_blocks(self):
        r"""Each factor's :math:`J^\top J` (6 x 6), flattened, in the order of :meth:`factor_columns`."""
        return (self.jacobian.transpose(0, 2, 1) @ self.jacobian).ravel()

    def obs_rows(self, count):
        """The Jacobians (count, 2, 5) and residuals (count, 2) of the window's first ``count`` measurements."""
        return (self.jacobian[self.n_motion:self.n_motion + count, :2, :5],
                self.residual[self.n_motion:self.n_motion + count, :2])

    # --- Gauss-Newton --------------------------------------------------------------------
    def solve(self):
        """Gauss-Newton from the current estimate, written back to the state; ``(steps taken, converged)``.

        A step that raises the cost is halved until it does not (at most ``_HALVINGS`` times);
        the step that passes the convergence test is taken as it is, the last.
        """
        state, t = self.state, self.first + self.n_poses - 1
        tolerance = state.tolerance
        self.last_step = 0.0
        self.x_start = self.x
        cost, parts = self.residuals(self.x)
        taken, converged = 0, False
        while True:
            information, gradient = self.linearise(self.x, parts)
            try:
                self.factor = cholesky(information.T, overwrite=True)  # symmetric: its transpose is Fortran-ordered
            except linalg.LinAlgError:
                raise FloatingPointError(f"FixedLagSmoother: the window's information is not positive definite "
                                         f"at step {t}; check the model's noise against the data") from None
            step = -cholesky_solve(self.factor, gradient)
            predicted, length2 = -0.5 * float(gradient @ step), float(step @ step)
            if not (math.isfinite(predicted) and math.isfinite(length2)):
                raise FloatingPointError(f"FixedLagSmoother diverged at step {t} (non-finite Gauss-Newton step); "
                                         "check the model's noise (motion_noise, obs_noise) against the data")
            size = math.sqrt(float(self.x @ self.x) + self.passive_norm2)
            if predicted <= tolerance * cost or math.sqrt(length2) <= tolerance * (size + tolerance):
                self.last_step, converged, taken = step, True, taken + 1
                break
            if taken == state.iterations:
                break
            for _ in range(_HALVINGS + 1):
                trial = self.x + step  # headings are wrapped once, at the answer: every residual wraps its own
                trial_cost, trial_parts = self.residuals(trial)
                if trial_cost <= cost:
                    break
                step = 0.5 * step
            else:  # no step along the Gauss-Newton direction lowers the cost: at a minimum to rounding
                converged = True
                break
            self.x, cost, parts, taken = trial, trial_cost, trial_parts, taken + 1
        self._write_back()
        return taken, converged

    def _write_back(self):
        """The last linearisation point into the state's estimates; the passive landmarks to their conditional mean.

        The next window starts there (its motion factors are linearised there already); the
        reported estimates add the last step (:meth:`end_poses`, :meth:`answer`).
        """
        state, x, n_landmark = self.state, self.x, self.n_landmark
        n_seen = len(state.ids)
        if 2 * n_seen > n_landmark:
            state.landmarks[:n_seen] = self.conditional_landmarks(x)
        state.landmarks[self.active] = x[:n_landmark].reshape(-1, 2)
        state.poses[self.first:self.first + self.n_poses] = x[n_landmark:].reshape(-1, 3)

    def conditional_landmarks(self, x):
        r"""Every seen landmark at its conditional mean given the active variables ``x``: (n_seen, 2).

        :math:`\mu_P + P_{PA} P_{AA}^{-1} (y_A - \mu_A)`, which for the active landmarks is ``x``'s own.
        """
        state = self.state
        rows = slice(3, 3 + 2 * len(state.ids))
        offset = x[:self.n_prior] - self.prior_mean
        conditional = state.mean[rows] + state.cov[rows, self.prior_rows] @ (self.prior_information @ offset)
        return conditional.reshape(-1, 2)

    def answer(self):
        """``(poses (n_p, 3), every seen landmark (n_seen, 2))``: the answer, the last step added, headings wrapped."""
        x = self.x + self.last_step
        landmarks = self.conditional_landmarks(x)
        landmarks[self.active] = x[:self.n_landmark].reshape(-1, 2)
        poses = x[self.n_landmark:].reshape(-1, 3)
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses, landmarks

    def end_poses(self):
        """``(newest pose, its covariance, oldest pose, its covariance)``: the answer (the last step added, headings
        wrapped) and the covariances of the last linearisation, :math:`E^\\top H^{-1} E = (L^{-1}E)^\\top (L^{-1}E)`."""
        n, first = self.n, self.n_landmark
        answer = self.x + self.last_step
        columns = np.zeros((n, 6))
        columns[n - 3 + POSE, POSE] = 1.0
        columns[first + POSE, 3 + POSE] = 1.0
        solved, _ = lapack.dtrtrs(self.factor, columns, lower=True)  # L^{-1} E
        newest, oldest = answer[n - 3:], answer[first:first + 3]
        newest[2], oldest[2] = wrap_angle(newest[2]), wrap_angle(oldest[2])
        return newest, solved[:, :3].T @ solved[:, :3], oldest, solved[:, 3:].T @ solved[:, 3:]
