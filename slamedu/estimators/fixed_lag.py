r"""The fixed-lag smoother: a dial between the filter (lag 0) and the batch smoother (lag >= T).

At step t the smoother holds a *window*: the last :math:`L + 1` poses
:math:`s_a, \dots, s_t` (:math:`a = t - L`) and every landmark seen so far, under a Gaussian
*prior* :math:`N(\mu, P)` on :math:`y = (s_a, \text{every landmark seen})` that stands for
everything already folded away (the older poses, their factors, and each landmark's prior
:math:`N(\mu_0, \Sigma_0)`, multiplied in when the landmark is first seen). Its cost is

.. math::

    \tfrac12 (y \ominus \mu)^\top P^{-1} (y \ominus \mu)
    + \sum_{\text{motion in window}} \tfrac12\lVert Q^{-1/2} (s_i \ominus f(s_{i-1}, u_i))\rVert^2
    + \sum_{\text{measurements in window}} \tfrac12\lVert R^{-1/2} (z_k \ominus h(s_{t_k}, m_{j_k}))\rVert^2 .

Each step:

1. add the pose :math:`s_t = f(s_{t-1}, u_t)` and its motion factor (at t = 0 the motion
   factor from the start pose is the prior :math:`N(f(s_\text{start}, u_0), Q)` on :math:`s_0`);
2. if the window now holds :math:`L + 2` poses, *marginalise* the oldest, :math:`s_a`: the factors
   that touch it (its measurements, the motion factor into :math:`s_{a+1}`), linearised at the
   estimate (where the last window's Gauss-Newton linearised them last), are multiplied into the
   prior and :math:`s_a` is integrated out. In moment
   form this is an EKF step: the measurements of step a are a Kalman update of :math:`(\mu, P)`
   (:func:`~slamedu.estimators.window.condition`, :math:`O(M^2)` like the EKF's update), and the
   motion factor a prediction that replaces :math:`s_a` by :math:`s_{a+1}` (:math:`O(M)`). It is
   the exact marginal of the linearised problem, the Schur complement
   :math:`H' = H_{bb} - H_{ba}H_{aa}^{-1}H_{ab}` of the information form
   (:func:`~slamedu.estimators.window.schur_complement`), kept as its inverse;
3. add the measurements of step t (a landmark seen for the first time starts at the inverse
   sensor model of the predicted pose, and enters the prior as :math:`N(\mu_0, \Sigma_0)`) and
   minimise the window's cost by Gauss-Newton.

**Only the active variables are solved for.** A landmark not measured inside the window
(*passive*) enters the cost only through the Gaussian prior, so for any value of the *active*
variables (the window's poses and the :math:`k` landmarks measured in it) the best passive
landmarks are the conditional mean :math:`\mu_P + P_{PA} P_{AA}^{-1} (y_A \ominus \mu_A)`, and
what is left is the same cost over the active variables with the marginal prior
:math:`N(\mu_A, P_{AA})`. Gauss-Newton therefore works on :math:`3(L+1) + 2k` unknowns
(:math:`k` is 10 to 30 here, however large the map) and the passive landmarks follow once, at
the answer. Nothing is approximated: the result is the minimiser of the whole window's cost, its
Laplace covariance is the whole window's, and on a linear-Gaussian world the fixed-lag smoother
*is* the Kalman filter (online) and the RTS smoother (for L >= T).

**Gauss-Newton** (``iterations`` steps at most, from the previous window's estimate and the
predicted new pose) stops at the iterate :math:`x` whose step :math:`\delta` would lower the cost
by at most ``tolerance`` times the cost (its predicted decrease :math:`-\tfrac12 g^\top\delta`, the
rule of :class:`~slamedu.estimators.gauss_newton.GaussNewtonSmoother`). That last step is added to
the estimates the smoother reports; the window itself stays at :math:`x`, its last linearisation,
where the covariances are evaluated and the next marginalisation linearises, and where the next
window starts: its motion factors are linearised there already, so the next window's first
iteration evaluates the motion model only through the calls that predicted its new pose (made
with this window's own, one control further).

The cost of a step is :math:`O(M^2)` for the prior's update (as the EKF's) and
:math:`O((3L + 2k)^3)` per Gauss-Newton iteration; a line-search trial evaluates the residuals
only. At small lags the time is that of the motion and sensor models' calls, about as many as
the EKF's (``benchmarks/bench_fixed_lag.py``).

**First-estimate Jacobians** (``fej=True``, Huang, Mourikis and Roumeliotis 2008-2010): the
prior was linearised at the estimate its variables had when it was formed. Evaluating new
Jacobians of those variables elsewhere lets the linearised problem see information that the
nonlinear one does not have (e.g. about the global heading), and the estimate becomes
overconfident. With FEJ every Jacobian of a variable that a marginalised factor touched (the
oldest pose; a landmark once a marginalised pose has measured it) is evaluated at that first
estimate (residuals still at the current one).

Lag 0 is the iterated EKF: marginalising the previous pose through its motion factor is the
EKF's prediction, and Gauss-Newton on the window its update, relinearised at each iterate
(:class:`~slamedu.estimators.iekf.IteratedEKF` says what differs by construction: among others,
the smoother linearises each step's measurements once more, at its answer, when it marginalises
the pose, so even one iteration is not the plain EKF).
"""
from __future__ import annotations

import math
import time

import numpy as np
from scipy import linalg
from scipy.linalg import lapack
from tqdm import tqdm

from ..data import Dataset, Estimate
from ..geometry import wrap_angle
from ..models import SlamModel
from .. import validation
from ..validation import positive_int, positive_scalar
from .registry import EstimatorSpec, register
from .window import (FixedLagPosterior, WindowGaussian, block_indices, cholesky, cholesky_solve, condition,
                     spd_inverse, sum_blocks)


#: The most times a Gauss-Newton step that raises the window's cost is halved.
_HALVINGS = 10
_POSE, _XY = np.arange(3), np.arange(2)
_MOTION_COLUMNS = 3 * np.arange(64)[:, None] + np.arange(6)  # motion factor i's columns, [s_{i-1}, s_i]
_NO_MOTION = np.zeros((0, 3))  # the motion errors of a window without motion factors
_NO_MOTION_ERROR = np.zeros((1, 3))  # the error of a motion factor at s_t = f(s_{t-1}, u_t)


def _whitener(cov):
    return np.linalg.inv(np.linalg.cholesky(cov))


class FixedLagSmoother:
    r"""Fixed-lag smoothing over the last ``lag + 1`` poses and all landmarks seen (module docstring: the maths).

    Parameters
    ----------
    model : SlamModel
        The assumed motion, sensor, noise and landmark prior (Gaussian measurement loss: like the
        filters, it ignores ``obs_loss`` and ``gate``).
    lag : int
        L >= 0, the number of past poses re-solved with each new step. ``lag >= T - 1`` never
        marginalises: the final window is the batch MAP of the whole run.
    iterations : int
        The most Gauss-Newton steps per time step (it stops earlier when converged).
    tolerance : float
        A step's iteration has converged at :math:`x` when the Gauss-Newton step :math:`\delta`
        from :math:`x` would lower the window's cost :math:`c` by at most :math:`\text{tol}\, c`
        (its predicted decrease :math:`-\tfrac12 g^\top\delta`, the Newton decrement) or is itself
        small, :math:`\lVert\delta\rVert \le \text{tol}\,(\lVert x\rVert + \text{tol})`; that step is
        then added to the reported estimate (module docstring). Also converged: no step along
        :math:`\delta` lowers the cost (a minimum to rounding).
    fej : bool
        First-estimate Jacobians for the variables in the marginalisation prior.
    record_window_at : iterable of int, optional
        Steps (negative counts from the end) at which to keep the window's Gaussian
        (``info["window_at"][t]``, a :class:`~slamedu.estimators.window.WindowGaussian`).
    progress : bool
        Show a tqdm bar on long runs.

    ``run(data)`` returns an :class:`~slamedu.Estimate` with ``kind="filter"``: ``poses[t]`` and
    ``pose_covs[t]`` are the *online* estimate, pose t given the data up to step t (the last pose
    of the window at step t); the map is the final window's (given all the data). The smoothed
    estimates are in ``Estimate.posterior``, a :class:`~slamedu.estimators.window.FixedLagPosterior`:
    ``lagged_poses[t]`` given the data up to t + L, and ``final``, the last window's Gaussian (its
    dense information, over the map too, is formed once, at the end; so are those of
    ``record_window_at``). ``info``: ``iterations`` (T,) Gauss-Newton steps taken at each step (the
    converged last one included), ``converged`` (T,) bool
    (the convergence test above passed), ``step_times_s`` (T,), ``max_window`` (the most unknowns
    a window held: its poses and every landmark seen), ``max_active`` (the most unknowns
    Gauss-Newton solved for: the poses and the landmarks measured in the window), ``lag``,
    ``fej``, and ``window_at`` with ``record_window_at``.
    """

    method = "fixed-lag smoother"

    def __init__(self, model: SlamModel, lag: int = 10, iterations: int = 5, tolerance: float = 1e-8,
                 fej: bool = False, record_window_at=None, progress: bool = True):
        self.model = validation.model(model)
        self.lag = positive_int("lag", lag, minimum=0)
        self.iterations = positive_int("iterations", iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)
        if not isinstance(fej, (bool, np.bool_)):
            raise TypeError(f"fej: expected True or False, got {fej!r}")
        self.fej = bool(fej)
        self.record_window_at = validation.steps("record_window_at", record_window_at)
        self.progress = bool(progress)
        self._motion_w = _whitener(self.model.motion_noise)
        self._obs_w = _whitener(self.model.obs_noise)
        self._minus_motion_w, self._minus_obs_w = -self._motion_w, -self._obs_w

    def run(self, data: Dataset, initial=None) -> Estimate:
        """Smooth ``data`` step by step (see the class docstring); ``initial`` must be None."""
        validation.filter_initial(initial, "FixedLagSmoother")
        validation.dataset(data, self.model)
        n_steps, n_landmarks = data.n_steps, data.n_landmarks
        snapshot_steps = set(validation.resolve_steps("record_window_at", self.record_window_at, n_steps))
        start = time.perf_counter()
        self._data, offsets = data, data.obs_offsets
        self._first = 0  # the oldest pose in the window
        self._poses = np.empty((n_steps, 3))  # the current estimate of every pose; the window's are [first, t]
        self._landmarks = np.empty((n_landmarks, 2))  # by slot, in the order first seen
        self._slot = np.full(n_landmarks, -1)
        self._ids = []
        # the prior N(mean, cov) on [oldest pose, landmarks by slot] (zero rows for slots not yet used)
        self._mean = np.zeros(3 + 2 * n_landmarks)
        self._cov = np.zeros((3 + 2 * n_landmarks, 3 + 2 * n_landmarks), order="F")  # BLAS updates it in place
        self._fej_pose, self._fej_landmarks = None, np.empty((n_landmarks, 2))
        self._in_prior = np.zeros(n_landmarks, dtype=bool)  # measured by a marginalised pose
        self._window = None  # the last window solved, linearised at its last iterate

        poses, pose_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
        lagged, lagged_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
        iterations, converged = np.zeros(n_steps, dtype=int), np.zeros(n_steps, dtype=bool)
        step_times, windows, max_window, max_active = np.empty(n_steps), {}, 0, 0
        pose_oldest = cov_oldest = None
        motion = self.model.motion
        _, first_rows = np.unique(data.obs_landmark, return_index=True)  # each landmark's first sighting
        first_sightings = np.split(np.sort(first_rows), np.searchsorted(np.sort(first_rows), offsets[1:-1]))
        for t in tqdm(range(n_steps), desc=self.method, delay=0.5, disable=not self.progress):
            tick = time.perf_counter()
            self._poses[t] = self._window.ahead()[0] if t else motion.f(data.start_pose, data.controls[0])
            if t == 0:
                self._mean[:3], self._cov[:3, :3] = self._poses[0], self.model.motion_noise
            if t - self._first > self.lag:
                lagged[self._first], lagged_covs[self._first] = pose_oldest, cov_oldest
                self._marginalise_oldest()
            for row in first_sightings[t]:
                self._add_landmark(data.obs_landmark[row], self.model.sensor.inverse(self._poses[t], data.obs_z[row]))
            window = _Window(self, t, previous=self._window)
            iterations[t], converged[t] = window.solve()
            self._window = window
            max_window = max(max_window, 3 * window.n_poses + 2 * len(self._ids))
            max_active = max(max_active, window.n)
            poses[t], pose_covs[t], pose_oldest, cov_oldest = window.end_poses()
            if t in snapshot_steps:
                windows[t] = self._window_gaussian()
            step_times[t] = time.perf_counter() - tick

        final = self._window_gaussian()
        covariance = final.covariance()
        n_window = len(final.steps)
        for i, step in enumerate(final.steps):
            lagged[step] = final.poses[i]
            lagged_covs[step] = _symmetric(covariance[3 * i:3 * i + 3, 3 * i:3 * i + 3])
        landmarks = np.tile(self.model.landmark_prior_mean, (n_landmarks, 1))
        landmark_covs = np.tile(self.model.landmark_prior_cov, (n_landmarks, 1, 1))
        for slot, j in enumerate(self._ids):
            rows = 3 * n_window + 2 * slot + _XY
            landmarks[j] = final.landmarks[slot]
            landmark_covs[j] = _symmetric(covariance[np.ix_(rows, rows)])
        info = {
            "iterations": iterations, "converged": converged, "step_times_s": step_times,
            "max_window": max_window, "max_active": max_active, "lag": self.lag, "fej": self.fej,
            **({"window_at": windows} if windows else {}),
        }
        posterior = FixedLagPosterior(lag=self.lag, lagged_poses=lagged, lagged_pose_covs=lagged_covs, final=final)
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method=f"{self.method} (L={self.lag})", kind="filter",
                        runtime_s=time.perf_counter() - start, info=info, posterior=posterior)

    # --- the prior -------------------------------------------------------------------
    def _add_landmark(self, j, position):
        """A landmark seen for the first time: its prior N(mu_0, Sigma_0) joins the prior, independent of the rest."""
        slot = len(self._ids)
        rows = 3 + 2 * slot + _XY
        self._mean[rows] = self.model.landmark_prior_mean
        self._cov[rows[0]:rows[-1] + 1, rows[0]:rows[-1] + 1] = self.model.landmark_prior_cov
        self._slot[j] = slot
        self._ids.append(int(j))
        self._landmarks[slot] = position

    def _marginalise_oldest(self):
        r"""Fold the oldest pose :math:`s_a` and its factors into the prior, integrating :math:`s_a` out.

        The factors are the last window's, linearised where its Jacobians were last evaluated:
        step a's measurements, a Kalman update of :math:`(\mu, P)` on :math:`(s_a, \text{their
        landmarks})`; then the motion factor into :math:`s_{a+1}`,
        :math:`s_{a+1} \approx \bar s_{a+1} - e + F (s_a \ominus \bar s_a) + w`, :math:`w \sim N(0, Q)`,
        a prediction: :math:`\mu_s \leftarrow \bar s_{a+1} - e + F(\mu_s \ominus \bar s_a)`,
        :math:`P_{ss} \leftarrow F P_{ss} F^\top + Q`, :math:`P_{sm} \leftarrow F P_{sm}`.
        """
        window, first, mean, cov = self._window, self._first, self._mean, self._cov
        count, pose_a = window.first_count, window.pose_at(window.x_lin, 0)
        if count:  # the window's measurements are in time order: step a's come first
            local = window.obs_local[:count]
            # measurement i's Jacobian on [s_a, its own landmark]: block-diagonal in the landmarks
            # (a landmark measured twice appears twice in index: its columns add up)
            index = np.concatenate([_POSE, (3 + 2 * window.active[local][:, None] + _XY).ravel()])
            rows, residual = window.obs_rows(count)
            on_landmarks = np.zeros((count, 2, count, 2))
            on_landmarks[np.arange(count), :, np.arange(count), :] = rows[:, :, 3:]
            jacobian = np.concatenate([rows[:, :, :3].reshape(2 * count, 3),
                                       on_landmarks.reshape(2 * count, 2 * count)], 1)
            # the factor r + J (x - xbar) at the linearisation point xbar: innovation J (xbar - mu) - r
            offset = np.concatenate([pose_a, window.x_lin[2 * local[:, None] + _XY].ravel()]) - mean[index]
            offset[2] = wrap_angle(offset[2])
            condition(mean, cov, index, jacobian, jacobian @ offset - residual.ravel())
            if self.fej:
                touched = window.active[local]
                entering = touched[~self._in_prior[touched]]
                self._fej_landmarks[entering] = self._landmarks[entering]  # their first estimates
                self._in_prior[entering] = True
        if window.n_poses > 1:
            error, transition = window.motion_error[0], window.motion_transition[0]
            next_pose = window.pose_at(window.x_lin, 1)
        else:  # lag 0: the motion factor into the new pose is not in the window; at the estimate, its error is nil
            pose_a, next_pose, error = self._poses[first], self._poses[first + 1], 0.0
            transition = window.ahead()[1]
        offset = mean[:3] - pose_a
        offset[2] = wrap_angle(offset[2])
        predicted = next_pose - error + transition @ offset
        predicted[2] = wrap_angle(predicted[2])
        rows = transition @ cov[:3, :]
        mean[:3] = predicted
        cov[:3, :] = rows
        cov[:, :3] = rows.T
        cov[:3, :3] = _symmetric(rows[:, :3] @ transition.T + self.model.motion_noise)
        self._fej_pose = self._poses[first + 1].copy()
        self._first += 1

    def _window_gaussian(self):
        """The last window's Gaussian over its poses and every landmark seen, in information form.

        The prior's information :math:`P^{-1}` (dense over the map: :math:`O(M^3)`, so only on
        request) plus the window's factors, with the Jacobians of its last linearisation.
        """
        window, n_seen = self._window, len(self._ids)
        n_pose, n = 3 * window.n_poses, 3 * window.n_poses + 2 * n_seen
        prior_cov = self._cov[:3 + 2 * n_seen, :3 + 2 * n_seen]
        prior_information = spd_inverse(prior_cov)
        prior_cols = np.concatenate([_POSE, n_pose + np.arange(2 * n_seen)])  # [s_a, landmarks by slot]
        columns = window.factor_columns(0, n_pose + 2 * window.active[:, None] + _XY)
        index = np.concatenate([block_indices(prior_cols[None], n), block_indices(columns, n)])
        information = sum_blocks(n, index, [prior_information.ravel(), window.factor_blocks()])
        steps = np.arange(self._first, self._first + window.n_poses)
        poses, landmarks = window.answer()
        mean = np.concatenate([poses.ravel(), landmarks.ravel()])
        return WindowGaussian(steps=steps, landmark_ids=np.array(self._ids, dtype=int), mean=mean,
                              information=_symmetric(information))

    def __repr__(self) -> str:
        return (f"FixedLagSmoother(lag={self.lag}, iterations={self.iterations}, tolerance={self.tolerance}, "
                f"fej={self.fej})")


class _Window:
    r"""One step's Gauss-Newton problem over the active variables: the landmarks measured in the window, then its poses.

    The unknowns are :math:`x = (m_{j_1}, \dots, m_{j_k}, s_a, \dots, s_t)` (2 and 3 each), so
    that the prior's variables, the active landmarks and :math:`s_a`, are the first
    :math:`2k + 3`; their prior is the marginal :math:`N(\mu_A, P_{AA})`, its information
    :math:`P_{AA}^{-1}` formed once per step. The factors, the motion factors (3 rows, on
    :math:`[s_{i-1}, s_i]`) then the measurements (2 rows, on [pose, landmark]), are held alike
    as 3 x 6 blocks, a measurement's padded with zeros, so that each operation on them is one.
    """

    def __init__(self, smoother: FixedLagSmoother, t: int, previous=None):
        self.smoother = smoother
        data, first = smoother._data, smoother._first
        offsets = data.obs_offsets
        lo, hi = offsets[first], offsets[t + 1]
        self.first, self.n_poses = first, t - first + 1
        self.n_motion = n_motion = t - first
        self.first_count = offsets[first + 1] - lo
        self.obs_pose = data.obs_step[lo:hi] - first
        self.z = data.obs_z[lo:hi]
        # the motion factors' controls, and u_{t+1}: the next step's prediction rides along in the same calls
        self.controls_ahead = data.controls[first + 1:t + 2]
        slots = smoother._slot[data.obs_landmark[lo:hi]]
        measured = np.zeros(len(smoother._slot), dtype=bool)
        measured[slots] = True
        self.active = np.flatnonzero(measured)  # the slots measured in the window, in order
        local = np.empty(len(smoother._slot), dtype=int)
        local[self.active] = np.arange(len(self.active))
        self.obs_local = local[slots]
        self.n_landmark = n_landmark = 2 * len(self.active)
        self.n_prior = m = n_landmark + 3
        self.n = n = n_landmark + 3 * self.n_poses
        self.prior_rows = np.concatenate([(3 + 2 * self.active[:, None] + _XY).ravel(), _POSE])  # in (mean, cov)
        self.prior_information = spd_inverse(smoother._cov[:, self.prior_rows][self.prior_rows])
        self.x = np.concatenate([smoother._landmarks[self.active].ravel(), smoother._poses[first:t + 1].ravel()])
        # the prior's heading within pi of the estimate's: x - mu needs no wrapping while Gauss-Newton runs
        self.prior_mean = smoother._mean[self.prior_rows]
        self.prior_mean[-1] = self.x[n_landmark + 2] - wrap_angle(self.x[n_landmark + 2] - self.prior_mean[-1])
        columns = self.factor_columns(n_landmark, 2 * self.obs_local[:, None] + _XY, local=False)
        # one scatter builds both: the factors' part of the information's n x n entries, then the gradient's n
        self.system_index = np.concatenate([n * n + np.arange(m), block_indices(columns, n), n * n + columns.ravel()])
        self.template = np.zeros((n_motion + len(self.z), 3, 6))  # J = W [-F, I] for a motion factor
        self.template[:n_motion, :, 3:] = smoother._motion_w
        self.motion_transition = np.zeros((0, 3, 3))
        # where the Jacobians of the variables in the prior are evaluated, with FEJ
        self.fej_pose = smoother._fej_pose if smoother.fej and first > 0 else None
        self.fej_mask = None
        if smoother.fej and smoother._in_prior[self.active].any():
            self.fej_mask = smoother._in_prior[self.active][:, None]
            self.fej_landmarks = smoother._fej_landmarks[self.active]
        # the passive landmarks stay put while Gauss-Newton runs: their part of the norm of the window
        landmarks = smoother._landmarks[:len(smoother._ids)].ravel()
        self.passive_norm2 = float(landmarks @ landmarks) - float(self.x[:n_landmark] @ self.x[:n_landmark])
        # the previous window's motion factors are linearised where this one starts (the new one's error is nil)
        self.previous = previous if previous is not None and n_motion > 0 else None

    def factor_columns(self, pose_base, landmark_cols, local=True):
        """The window columns (K, 6) of each factor's six Jacobian columns, poses from ``pose_base``.

        ``landmark_cols``: each active landmark's two columns (``local``), or each measurement's.
        A measurement's sixth column is zero: it points at column 0.
        """
        columns = np.zeros((self.n_motion + len(self.z), 6), dtype=int)
        columns[:self.n_motion] = pose_base + _MOTION_COLUMNS[:self.n_motion] if self.n_motion <= len(_MOTION_COLUMNS) \
            else pose_base + 3 * np.arange(self.n_motion)[:, None] + np.arange(6)  # s_{i-1}, s_i
        columns[self.n_motion:, :3] = pose_base + 3 * self.obs_pose[:, None] + _POSE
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
            motion = self.smoother.model.motion
            self.ahead_pose = motion.f(pose, control)
            self.ahead_transition = motion.jacobian_state(
                self.fej_pose if self.fej_pose is not None and self.n_poses == 1 else pose, control)
        return self.ahead_pose, self.ahead_transition

    # --- cost and linearisation ------------------------------------------------------
    def residuals(self, x):
        """``(cost, parts)`` at ``x``: the whitened residuals only (a line-search trial needs no more)."""
        model, smoother, n_motion = self.smoother.model, self.smoother, self.n_motion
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
            np.matmul(motion_error, smoother._motion_w.T, out=residual[:n_motion])
            ahead = predicted[n_motion] if len(predicted) > n_motion else None
        obs_poses = obs_landmarks = None
        if len(self.z):
            obs_poses, obs_landmarks = poses[self.obs_pose], x[:self.n_landmark].reshape(-1, 2)[self.obs_local]
            np.matmul(model.sensor.residual(self.z, model.sensor.h(obs_poses, obs_landmarks)), smoother._obs_w.T,
                      out=residual[n_motion:, :2])
        squares = offset @ prior_gradient + np.vdot(residual, residual)
        return 0.5 * float(squares), (prior_gradient, motion_error, residual, obs_poses, obs_landmarks, ahead)

    def linearise(self, x, parts):
        r"""The Gauss-Newton system at ``x`` (``parts`` from :meth:`residuals` there): :math:`(H, g)`.

        Keeps the point and each factor's residual and Jacobian there (for :meth:`factor_blocks`
        and the next marginalisation).
        """
        model, smoother, n, n_motion = self.smoother.model, self.smoother, self.n, self.n_motion
        prior_gradient, self.motion_error, self.residual, obs_poses, obs_landmarks, self.ahead_pose = parts
        self.x_lin = x
        self.jacobian = jacobian = self.template.copy()
        self.ahead_transition = None
        if n_motion and self.previous is not None and x is self.x_start:  # the previous window's, and its look-ahead
            kept = self.first - self.previous.first
            self.motion_transition = np.concatenate([self.previous.motion_transition[kept:],
                                                     self.previous.ahead()[1][None]])
            np.matmul(smoother._minus_motion_w, self.motion_transition[-1], out=jacobian[n_motion - 1, :, :3])
            jacobian[:n_motion - 1] = self.previous.jacobian[kept:self.previous.n_motion]
        elif n_motion:
            previous = x[self.n_landmark:self.n_landmark + 3 * len(self.controls_ahead)].reshape(-1, 3)
            if self.fej_pose is not None:
                previous = np.concatenate([self.fej_pose[None], previous[1:]])
            transition = model.motion.jacobian_state(previous, self.controls_ahead)
            self.motion_transition = transition[:n_motion]
            if len(transition) > n_motion:
                self.ahead_transition = transition[n_motion]
            np.matmul(smoother._minus_motion_w, self.motion_transition, out=jacobian[:n_motion, :, :3])
        if len(self.z):  # the residual is z - h: its Jacobian is minus H, whitened; columns [pose, landmark]
            if self.fej_pose is not None:
                obs_poses = np.where((self.obs_pose == 0)[:, None], self.fej_pose, obs_poses)
            if self.fej_mask is not None:
                estimates = x[:self.n_landmark].reshape(-1, 2)
                obs_landmarks = np.where(self.fej_mask, self.fej_landmarks, estimates)[self.obs_local]
            h_pose, h_landmark = model.sensor.jacobians(obs_poses, obs_landmarks)
            np.matmul(smoother._minus_obs_w, h_pose, out=jacobian[n_motion:, :2, :3])
            np.matmul(smoother._minus_obs_w, h_landmark, out=jacobian[n_motion:, :2, 3:5])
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
        """Gauss-Newton from the current estimate, written back to the smoother; ``(steps taken, converged)``.

        A step that raises the cost is halved until it does not (at most ``_HALVINGS`` times);
        the step that passes the convergence test is taken as it is, the last.
        """
        smoother, t = self.smoother, self.first + self.n_poses - 1
        tolerance = smoother.tolerance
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
            if taken == smoother.iterations:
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
        """The last linearisation point into the smoother's estimates; the passive landmarks to their conditional mean.

        The next window starts there (its motion factors are linearised there already); the
        reported estimates add the last step (:meth:`end_poses`, :meth:`answer`).
        """
        smoother, x, n_landmark = self.smoother, self.x, self.n_landmark
        n_seen = len(smoother._ids)
        if 2 * n_seen > n_landmark:
            smoother._landmarks[:n_seen] = self.conditional_landmarks(x)
        smoother._landmarks[self.active] = x[:n_landmark].reshape(-1, 2)
        smoother._poses[self.first:self.first + self.n_poses] = x[n_landmark:].reshape(-1, 3)

    def conditional_landmarks(self, x):
        r"""Every seen landmark at its conditional mean given the active variables ``x``: (n_seen, 2).

        :math:`\mu_P + P_{PA} P_{AA}^{-1} (y_A - \mu_A)`, which for the active landmarks is ``x``'s own.
        """
        smoother = self.smoother
        rows = slice(3, 3 + 2 * len(smoother._ids))
        offset = x[:self.n_prior] - self.prior_mean
        conditional = smoother._mean[rows] + smoother._cov[rows, self.prior_rows] @ (self.prior_information @ offset)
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
        columns[n - 3 + _POSE, _POSE] = 1.0
        columns[first + _POSE, 3 + _POSE] = 1.0
        solved, _ = lapack.dtrtrs(self.factor, columns, lower=True)  # L^{-1} E
        newest, oldest = answer[n - 3:], answer[first:first + 3]
        newest[2], oldest[2] = wrap_angle(newest[2]), wrap_angle(oldest[2])
        return newest, solved[:, :3].T @ solved[:, :3], oldest, solved[:, 3:].T @ solved[:, 3:]


def _symmetric(matrix):
    return 0.5 * (matrix + matrix.T)


register(EstimatorSpec(
    name="fixed-lag", kind="filter", label="fixed-lag smoother (L=10)", color="tab:olive", order=30,
    public_name="FixedLagSmoother", theory="theory/fixed_lag.md",
    summary="fixed-lag smoother: Gauss-Newton over the last L+1 poses, older ones marginalised into a prior",
    build=lambda model, options: FixedLagSmoother(model, lag=10, progress=options.progress),
))
