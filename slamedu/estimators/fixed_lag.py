r"""The fixed-lag smoother: a dial between the filter (lag 0) and the batch smoother (lag >= T).

At step t the smoother holds a *window*: the last :math:`L + 1` poses
:math:`s_{t-L}, \dots, s_t` and every landmark seen so far. Its cost is

.. math::

    \tfrac12 \lVert r_\text{prior}\rVert^2
    + \sum_{\text{motion in window}} \tfrac12\lVert Q^{-1/2} (s_i \ominus f(s_{i-1}, u_i))\rVert^2
    + \sum_{\text{measurements in window}} \tfrac12\lVert R^{-1/2} (z_k \ominus h(s_{t_k}, m_{j_k}))\rVert^2
    + \sum_{\text{seen } j} \tfrac12\lVert \Sigma_0^{-1/2}(m_j - \mu_0)\rVert^2 ,

minimised by Gauss-Newton (``iterations`` steps at most, from the previous window's answer
and the predicted new pose). Each step:

1. add the pose :math:`s_t = f(s_{t-1}, u_t)` and its motion factor;
2. if the window now holds :math:`L + 2` poses, *marginalise* the oldest, :math:`s_a`: linearise
   the factors that touch it (the prior, its motion factors, its measurements) at the current
   estimate, :math:`\tfrac12\delta^\top H\delta + g^\top\delta`, and replace them by the Schur
   complement (:func:`~slamedu.estimators.window.schur_complement`)

   .. math:: H' = H_{bb} - H_{ba}H_{aa}^{-1}H_{ab}, \qquad g' = g_b - H_{ba}H_{aa}^{-1}g_a ,

   a dense Gaussian prior on :math:`s_{a+1}` and every landmark :math:`s_a` saw or the old prior
   held. This is the exact marginal of the linearised problem: on a linear-Gaussian world the
   fixed-lag smoother *is* the Kalman filter (online) and the RTS smoother (for L >= T);
3. add the measurements of step t (a landmark seen for the first time starts at the inverse
   sensor model of the predicted pose) and run Gauss-Newton on the window.

Unseen landmarks keep the prior :math:`N(\mu_0, \Sigma_0)` and are not in the window.

**First-estimate Jacobians** (``fej=True``, Huang, Mourikis and Roumeliotis 2008-2010): the
prior was linearised at the estimate its variables had when it was formed. Evaluating new
Jacobians of those variables elsewhere lets the linearised problem see information that the
nonlinear one does not have (e.g. about the global heading), and the estimate becomes
overconfident. With FEJ every Jacobian of a variable in the prior is evaluated at that first
estimate (residuals still at the current one).

Lag 0 is the iterated EKF: marginalising the previous pose through its motion factor is the
EKF's prediction, and Gauss-Newton on the window its update, relinearised at each iterate
(:class:`~slamedu.estimators.iekf.IteratedEKF` says what differs by construction: among others,
the smoother linearises each step's measurements once more, at its answer, when it marginalises
the pose, so even one iteration is not the plain EKF). The window is dense: :math:`3(L+1) + 2M_\text{seen}`
unknowns, one Cholesky factorisation per iteration.
"""
from __future__ import annotations

import time

import numpy as np
from scipy import linalg
from tqdm import tqdm

from ..data import Dataset, Estimate
from ..geometry import wrap_angle
from ..models import SlamModel
from .. import validation
from ..validation import positive_int, positive_scalar
from .registry import EstimatorSpec, register
from .window import FixedLagPosterior, WindowGaussian, accumulate, schur_complement


#: The most times a Gauss-Newton step that raises the window's cost is halved.
_HALVINGS = 10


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
        The most Gauss-Newton steps per time step (it stops earlier when the step is below
        ``tolerance``).
    tolerance : float
        Stop a step's iteration when the relative decrease of the window's cost
        :math:`(c_{k-1} - c_k) \le \text{tol}\, c_k` or the step
        :math:`\lVert\delta\rVert \le \text{tol}\,(\lVert x\rVert + \text{tol})` (as the Gauss-Newton smoother does).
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
    ``lagged_poses[t]`` given the data up to t + L, and ``final``, the last window's Gaussian.
    ``info``: ``iterations`` (T,) Gauss-Newton steps taken at each step, ``converged`` (T,) bool
    (the step fell below ``tolerance``), ``step_times_s`` (T,), ``max_window`` (the most unknowns
    a window held), ``lag``, ``fej``, and ``window_at`` with ``record_window_at``.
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
        self._prior_w = _whitener(self.model.landmark_prior_cov)

    def run(self, data: Dataset, initial=None) -> Estimate:
        """Smooth ``data`` step by step (see the class docstring); ``initial`` must be None."""
        validation.filter_initial(initial, "FixedLagSmoother")
        validation.dataset(data, self.model)
        n_steps, n_landmarks = data.n_steps, data.n_landmarks
        snapshot_steps = set(validation.resolve_steps("record_window_at", self.record_window_at, n_steps))
        start = time.perf_counter()
        self._data, offsets = data, data.obs_offsets
        self._first, self._measured = 0, 0  # oldest pose in the window; obs rows in it end at offsets[_measured]
        self._poses = np.empty((0, 3))
        self._landmarks = np.empty((0, 2))
        self._slot = np.full(n_landmarks, -1)
        self._ids = []
        self._prior = None  # (H, g, linearisation point) on [pose first, every landmark seen]
        self._fej_pose, self._fej_landmarks = None, np.empty((0, 2))
        self._in_prior = np.zeros(0, dtype=bool)

        poses, pose_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
        lagged, lagged_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
        iterations, converged = np.zeros(n_steps, dtype=int), np.zeros(n_steps, dtype=bool)
        step_times, windows, max_window = np.empty(n_steps), {}, 0
        cov_oldest = None
        for t in tqdm(range(n_steps), desc=self.method, delay=0.5, disable=not self.progress):
            tick = time.perf_counter()
            previous = self._poses[-1] if len(self._poses) else data.start_pose
            self._poses = np.vstack([self._poses, self.model.motion.f(previous, data.controls[t])])
            if len(self._poses) > self.lag + 1:
                lagged[self._first], lagged_covs[self._first] = self._poses[0], cov_oldest
                self._marginalise_oldest()
            lo, hi = offsets[t], offsets[t + 1]
            for j, z in zip(data.obs_landmark[lo:hi], data.obs_z[lo:hi]):
                if self._slot[j] < 0:
                    self._add_landmark(j, self.model.sensor.inverse(self._poses[-1], z))
            self._measured = t + 1
            information, iterations[t], converged[t] = self._solve(t)
            max_window = max(max_window, len(information))
            factor = linalg.cho_factor(information)
            n_poses = len(self._poses)
            columns = np.zeros((len(information), 6))
            columns[3 * (n_poses - 1) + np.arange(3), np.arange(3)] = 1.0
            columns[np.arange(3), 3 + np.arange(3)] = 1.0
            solved = linalg.cho_solve(factor, columns)
            poses[t] = self._poses[-1]
            pose_covs[t] = _symmetric(solved[3 * (n_poses - 1) + np.arange(3), :3])
            cov_oldest = _symmetric(solved[:3, 3:])
            if t in snapshot_steps:
                windows[t] = self._window(information)
            step_times[t] = time.perf_counter() - tick

        final = self._window(self._assemble(self._values())[0])
        covariance = final.covariance()
        n_window = len(final.steps)
        for i, step in enumerate(final.steps):
            lagged[step] = final.poses[i]
            lagged_covs[step] = _symmetric(covariance[3 * i:3 * i + 3, 3 * i:3 * i + 3])
        landmarks = np.tile(self.model.landmark_prior_mean, (n_landmarks, 1))
        landmark_covs = np.tile(self.model.landmark_prior_cov, (n_landmarks, 1, 1))
        for slot, j in enumerate(self._ids):
            rows = 3 * n_window + 2 * slot + np.arange(2)
            landmarks[j] = final.landmarks[slot]
            landmark_covs[j] = _symmetric(covariance[np.ix_(rows, rows)])
        info = {
            "iterations": iterations, "converged": converged, "step_times_s": step_times,
            "max_window": max_window, "lag": self.lag, "fej": self.fej,
            **({"window_at": windows} if windows else {}),
        }
        posterior = FixedLagPosterior(lag=self.lag, lagged_poses=lagged, lagged_pose_covs=lagged_covs, final=final)
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method=f"{self.method} (L={self.lag})", kind="filter",
                        runtime_s=time.perf_counter() - start, info=info, posterior=posterior)

    # --- the window ------------------------------------------------------------------
    def _add_landmark(self, j, position):
        if self._prior is not None:  # the prior says nothing about it yet: zero rows
            prior_h, prior_g, point = self._prior
            self._prior = (np.pad(prior_h, ((0, 2), (0, 2))), np.pad(prior_g, (0, 2)), np.concatenate([point, position]))
        self._slot[j] = len(self._ids)
        self._ids.append(int(j))
        self._landmarks = np.vstack([self._landmarks, position])
        self._fej_landmarks = np.vstack([self._fej_landmarks, position])
        self._in_prior = np.append(self._in_prior, False)

    def _values(self):
        return self._poses, self._landmarks

    def _window(self, information):
        return WindowGaussian(
            steps=self._first + np.arange(len(self._poses)), landmark_ids=np.array(self._ids, dtype=int),
            mean=np.concatenate([self._poses.ravel(), self._landmarks.ravel()]), information=information)

    def _solve(self, t):
        """Gauss-Newton on the window, in place; ``(information at the answer, steps taken, converged)``.

        A step that raises the cost is halved until it does not (at most ``_HALVINGS`` times).
        """
        information, gradient, cost = self._assemble(self._values())
        for iteration in range(self.iterations):
            try:
                step = -linalg.cho_solve(linalg.cho_factor(information), gradient)
            except linalg.LinAlgError:
                raise FloatingPointError(f"FixedLagSmoother: the window's information is not positive definite "
                                         f"at step {t}; check the model's noise against the data") from None
            if not np.all(np.isfinite(step)):
                raise FloatingPointError(f"FixedLagSmoother diverged at step {t} (non-finite Gauss-Newton step); "
                                         "check the model's noise (motion_noise, obs_noise) against the data")
            for _ in range(_HALVINGS + 1):
                trial = self._moved(step)
                trial_information, trial_gradient, trial_cost = self._assemble(trial)
                if trial_cost <= cost:
                    break
                step = 0.5 * step
            else:  # no step along the Gauss-Newton direction lowers the cost: at a minimum to rounding
                return information, iteration, True
            decrease = cost - trial_cost
            (self._poses, self._landmarks), information, gradient, cost = trial, trial_information, trial_gradient, trial_cost
            size = np.linalg.norm(np.concatenate([self._poses.ravel(), self._landmarks.ravel()]))
            if decrease <= self.tolerance * cost or np.linalg.norm(step) <= self.tolerance * (size + self.tolerance):
                return information, iteration + 1, True
        return information, self.iterations, False

    def _moved(self, step):
        n_pose = 3 * len(self._poses)
        poses = self._poses + step[:n_pose].reshape(-1, 3)
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses, self._landmarks + step[n_pose:].reshape(-1, 2)

    def _jacobian_points(self, poses, landmarks):
        """Where Jacobians are evaluated: the current values, or with FEJ the first estimates of the prior's variables."""
        if not self.fej or self._prior is None:
            return poses, landmarks
        poses, landmarks = poses.copy(), landmarks.copy()
        poses[0] = self._fej_pose
        landmarks[self._in_prior] = self._fej_landmarks[self._in_prior]
        return poses, landmarks

    def _assemble(self, values, motion_steps=None, obs_rows=None, landmark_priors=True):
        r"""``(H, g, cost)`` of the window linearised at ``values``: :math:`\sum J^\top J`, :math:`\sum J^\top r`, the cost.

        By default every factor in the window; ``motion_steps``, ``obs_rows`` and
        ``landmark_priors`` choose a subset (the marginal prior is always included).
        """
        poses, landmarks = values
        jac_poses, jac_landmarks = self._jacobian_points(poses, landmarks)
        data, model, first = self._data, self.model, self._first
        n_poses = len(poses)
        n = 3 * n_poses + 2 * len(landmarks)
        information, gradient = np.zeros((n, n)), np.zeros(n)
        squares = 0.0  # twice the cost
        pose_cols = lambda steps: 3 * (np.asarray(steps) - first)[:, None] + np.arange(3)  # noqa: E731
        landmark_cols = lambda slots: 3 * n_poses + 2 * np.asarray(slots)[:, None] + np.arange(2)  # noqa: E731

        if motion_steps is None:  # the motion factor into the oldest pose is in the prior, unless it is s_0's
            motion_steps = np.arange(first if first == 0 else first + 1, first + n_poses)
        motion_steps = np.asarray(motion_steps, dtype=int)
        for has_previous in (False, True):
            steps = motion_steps[(motion_steps > first) == has_previous]
            if not len(steps):
                continue
            current, controls = poses[steps - first], data.controls[steps]
            previous = poses[steps - first - 1] if has_previous else np.broadcast_to(data.start_pose, (len(steps), 3))
            residual = model.motion.residual(current, model.motion.f(previous, controls)) @ self._motion_w.T
            squares += float(np.sum(residual**2))
            w = np.broadcast_to(self._motion_w, (len(steps), 3, 3))
            if has_previous:
                jacobian_prev = -self._motion_w @ model.motion.jacobian_state(jac_poses[steps - first - 1], controls)
                accumulate(information, gradient, residual, np.concatenate([jacobian_prev, w], 2),
                           np.hstack([pose_cols(steps - 1), pose_cols(steps)]))
            else:
                accumulate(information, gradient, residual, w, pose_cols(steps))

        if obs_rows is None:
            obs_rows = np.arange(data.obs_offsets[first], data.obs_offsets[self._measured])
        if len(obs_rows):
            steps, slots = data.obs_step[obs_rows], self._slot[data.obs_landmark[obs_rows]]
            predicted = model.sensor.h(poses[steps - first], landmarks[slots])
            residual = model.sensor.residual(data.obs_z[obs_rows], predicted) @ self._obs_w.T
            squares += float(np.sum(residual**2))
            h_pose, h_landmark = model.sensor.jacobians(jac_poses[steps - first], jac_landmarks[slots])
            jacobian = -self._obs_w @ np.concatenate([h_pose, h_landmark], 2)  # residual z - h: minus H
            accumulate(information, gradient, residual, jacobian, np.hstack([pose_cols(steps), landmark_cols(slots)]))

        if landmark_priors and len(landmarks):
            residual = (landmarks - model.landmark_prior_mean) @ self._prior_w.T
            squares += float(np.sum(residual**2))
            accumulate(information, gradient, residual, np.broadcast_to(self._prior_w, (len(landmarks), 2, 2)),
                       landmark_cols(np.arange(len(landmarks))))

        if self._prior is not None:  # on [oldest pose, every landmark]: the window's first 3 and last 2 n_l entries
            prior_h, prior_g, point = self._prior
            offset = np.concatenate([poses[0], landmarks.ravel()]) - point
            offset[2] = wrap_angle(offset[2])
            tail = slice(3 * n_poses, n)
            information[:3, :3] += prior_h[:3, :3]
            information[:3, tail] += prior_h[:3, 3:]
            information[tail, :3] += prior_h[3:, :3]
            information[tail, tail] += prior_h[3:, 3:]
            prior_gradient = prior_g + prior_h @ offset
            gradient[:3] += prior_gradient[:3]
            gradient[tail] += prior_gradient[3:]
            squares += float(offset @ prior_h @ offset + 2.0 * prior_g @ offset)
        return information, gradient, 0.5 * squares

    def _marginalise_oldest(self):
        """Fold the oldest pose and every factor that touches it into the dense prior (Schur complement)."""
        data, first = self._data, self._first
        rows = np.arange(data.obs_offsets[first], data.obs_offsets[first + 1])
        motion_steps = [first, first + 1] if first == 0 else [first + 1]
        information, gradient, _ = self._assemble(self._values(), motion_steps, rows, landmark_priors=False)
        n_poses = len(self._poses)
        support = np.concatenate([np.arange(3, 6), np.arange(3 * n_poses, len(information))])
        reduced, reduced_gradient, keep = schur_complement(information, gradient, np.arange(3))
        where = support - 3  # keep is every index but the oldest pose's 0, 1, 2
        self._prior = (reduced[np.ix_(where, where)], reduced_gradient[where],
                       np.concatenate([self._poses[1], self._landmarks.ravel()]))
        entering = np.setdiff1d(self._slot[data.obs_landmark[rows]], np.flatnonzero(self._in_prior))
        self._fej_landmarks[entering] = self._landmarks[entering]  # their first estimates
        self._in_prior[entering] = True
        self._fej_pose = self._poses[1].copy()
        self._poses = self._poses[1:]
        self._first += 1

    def __repr__(self) -> str:
        return (f"FixedLagSmoother(lag={self.lag}, iterations={self.iterations}, tolerance={self.tolerance}, "
                f"fej={self.fej})")


def _symmetric(matrix):
    return 0.5 * (matrix + matrix.T)


register(EstimatorSpec(
    name="fixed-lag", kind="filter", label="fixed-lag smoother (L=10)", color="tab:olive", order=30,
    public_name="FixedLagSmoother", theory="theory/fixed_lag.md",
    summary="fixed-lag smoother: Gauss-Newton over the last L+1 poses, older ones marginalised into a prior",
    build=lambda model, options: FixedLagSmoother(model, lag=10, progress=options.progress),
))
