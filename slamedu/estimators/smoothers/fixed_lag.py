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
   (:func:`~slamedu.estimators.smoothers.window.condition`, :math:`O(M^2)` like the EKF's update), and the
   motion factor a prediction that replaces :math:`s_a` by :math:`s_{a+1}` (:math:`O(M)`). It is
   the exact marginal of the linearised problem, the Schur complement
   :math:`H' = H_{bb} - H_{ba}H_{aa}^{-1}H_{ab}` of the information form
   (:func:`~slamedu.estimators.smoothers.window.schur_complement`), kept as its inverse;
3. add the measurements of step t (a landmark seen for the first time starts at the inverse
   sensor model of the predicted pose, and enters the prior as :math:`N(\mu_0, \Sigma_0)`) and
   minimise the window's cost by Gauss-Newton.

**Only the active variables are solved for**, the window's poses and the :math:`k` landmarks
measured in it (:math:`k` is 10 to 30 here, however large the map): the others follow from the
prior, once, at the answer, and nothing is approximated (:mod:`~slamedu.estimators.smoothers.fixed_lag_window`,
which holds the window's Gauss-Newton problem, says why). On a linear-Gaussian world the fixed-lag
smoother *is* the Kalman filter (online) and the RTS smoother (for L >= T).

**Gauss-Newton** (``iterations`` steps at most, from the previous window's estimate and the
predicted new pose) stops at the iterate :math:`x` whose step :math:`\delta` would lower the cost
by at most ``tolerance`` times the cost (its predicted decrease :math:`-\tfrac12 g^\top\delta`, the
rule of :class:`~slamedu.estimators.smoothers.gauss_newton.GaussNewtonSmoother`). That last step is added to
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
(:class:`~slamedu.estimators.filters.iekf.IteratedEKF` says what differs by construction: among others,
the smoother linearises each step's measurements once more, at its answer, when it marginalises
the pose, so even one iteration is not the plain EKF).
"""
from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ...association import STRATEGIES, LifeCycle, checked_options
from ...data import Dataset, Estimate
from ...geometry import wrap_angle
from ...models import SlamModel
from ... import validation
from .. import base
from ...validation import positive_int, positive_scalar
from .fixed_lag_association import Associator
from .fixed_lag_window import POSE, XY, Window
from ..registry import EstimatorSpec, register
from ..results import FixedLagInfo
from .window import FixedLagPosterior, WindowGaussian, block_indices, condition, spd_inverse, sum_blocks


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
        (``info["window_at"][t]``, a :class:`~slamedu.estimators.smoothers.window.WindowGaussian`).
    progress : bool
        Show a tqdm bar on long runs.
    association : ``"known"`` (default), ``"nn"`` or ``"jcbb"``
        With ``"nn"`` or ``"jcbb"`` the smoother decides who is who: at each step at the predicted pose
        against the window's Gaussian, then again inside the window after its solve, re-solving while
        anything changed (:mod:`slamedu.estimators.smoothers.fixed_lag_association`); the dataset may
        then lack identities, and the map is the landmarks the smoother started and confirmed.
    association_gate, landmark_life, drop_ambiguous
        The association's gate probability, the new-landmark rule and life cycle
        (:class:`slamedu.association.LifeCycle`), and whether ambiguous pairings are dropped: as in
        :class:`~slamedu.EKFSLAM`.
    max_association_rounds : int
        The most re-solves the re-association inside the window makes at one step.

    ``run(data)`` returns an :class:`~slamedu.Estimate` with ``kind="filter"``: ``poses[t]`` and
    ``pose_covs[t]`` are the *online* estimate, pose t given the data up to step t (the last pose
    of the window at step t); the map is the final window's (given all the data). The smoothed
    estimates are in ``Estimate.posterior``, a :class:`~slamedu.estimators.smoothers.window.FixedLagPosterior`:
    ``lagged_poses[t]`` given the data up to t + L, and ``final``, the last window's Gaussian (its
    dense information, over the map too, is formed once, at the end; so are those of
    ``record_window_at``). ``info`` is a :class:`~slamedu.estimators.results.FixedLagInfo`:
    ``step_iterations`` (T,) Gauss-Newton steps taken at each step (the converged last one included),
    ``step_converged`` (T,) bool (the convergence test above passed), their sum ``iterations`` and
    ``converged`` (every step passed), ``step_times_s`` (T,), ``max_window`` (the most unknowns a
    window held: its poses and every landmark seen), ``max_active`` (the most unknowns Gauss-Newton
    solved for: the poses and the landmarks measured in the window), ``lag``, ``fej``, and
    ``window_at`` with ``record_window_at``.
    """

    method = "fixed-lag smoother"

    def __init__(self, model: SlamModel, lag: int = 10, iterations: int = 5, tolerance: float = 1e-8,
                 fej: bool = False, record_window_at=None, progress: bool = True, association: str = "known",
                 association_gate: float = 0.99, landmark_life: LifeCycle | None = None, drop_ambiguous: bool = True,
                 max_association_rounds: int = 3):
        self.model = base.model(model)
        self.lag = positive_int("lag", lag, minimum=0)
        self.iterations = positive_int("iterations", iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)
        if not isinstance(fej, (bool, np.bool_)):
            raise TypeError(f"fej: expected True or False, got {fej!r}")
        self.fej = bool(fej)
        self.record_window_at = validation.steps("record_window_at", record_window_at)
        self.progress = bool(progress)
        self.association, self.association_gate, self.landmark_life, self.drop_ambiguous = checked_options(
            association, association_gate, landmark_life, drop_ambiguous)
        self.max_association_rounds = positive_int("max_association_rounds", max_association_rounds, minimum=0)
        self._motion_w = _whitener(self.model.motion_noise)
        self._obs_w = _whitener(self.model.obs_noise)
        self._minus_motion_w, self._minus_obs_w = -self._motion_w, -self._obs_w

    def run(self, data: Dataset, initial=None) -> Estimate:
        """Smooth ``data`` step by step (see the class docstring); ``initial`` must be None."""
        base.filter_initial(initial, "FixedLagSmoother")
        known = self.association == "known"
        base.dataset(data, self.model, identities=known, who=f"{type(self).__name__}(association='known')")
        n_steps, n_landmarks = data.n_steps, data.n_landmarks
        snapshot_steps = set(validation.resolve_steps("record_window_at", self.record_window_at, n_steps))
        start = time.perf_counter()
        state, offsets = _RunState(self, data, None if known else 16), data.obs_offsets
        associator = None if known else Associator(self, data, state)

        poses, pose_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
        lagged, lagged_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
        iterations, converged = np.zeros(n_steps, dtype=int), np.zeros(n_steps, dtype=bool)
        step_times, windows, max_window, max_active = np.empty(n_steps), {}, 0, 0
        pose_oldest = cov_oldest = None
        motion = self.model.motion
        _, first_rows = np.unique(data.obs_landmark if known else [], return_index=True)  # each one's first sighting
        first_sightings = np.split(np.sort(first_rows), np.searchsorted(np.sort(first_rows), offsets[1:-1]))
        for t in tqdm(range(n_steps), desc=self.method, delay=0.5, disable=not self.progress):
            tick = time.perf_counter()
            state.poses[t] = state.window.ahead()[0] if t else motion.f(data.start_pose, data.controls[0])
            if t == 0:
                state.mean[:3], state.cov[:3, :3] = state.poses[0], self.model.motion_noise
            pending = None if known else associator.first(t)  # against the last window, before it loses a pose
            if t - state.first > self.lag:
                lagged[state.first], lagged_covs[state.first] = pose_oldest, cov_oldest
                state.marginalise_oldest()
            if known:
                for row in first_sightings[t]:
                    position = self.model.sensor.inverse(state.poses[t], data.obs_z[row])
                    state.add_landmark(data.obs_landmark[row], position)
            else:
                associator.start(t, pending)
            window = Window(state, t, previous=state.window)
            iterations[t], converged[t] = window.solve()
            state.window = window
            if not known:
                more, last = associator.reassociate(t)
                iterations[t] += more
                converged[t] = converged[t] if last is None else last
                window = state.window
            max_window = max(max_window, 3 * window.n_poses + 2 * len(state.ids))
            max_active = max(max_active, window.n)
            poses[t], pose_covs[t], pose_oldest, cov_oldest = window.end_poses()
            if t in snapshot_steps:
                windows[t] = state.window_gaussian()
            step_times[t] = time.perf_counter() - tick

        final = state.window_gaussian()
        covariance = final.covariance()
        n_window = len(final.steps)
        for i, step in enumerate(final.steps):
            lagged[step] = final.poses[i]
            lagged_covs[step] = _symmetric(covariance[3 * i:3 * i + 3, 3 * i:3 * i + 3])
        association = {}
        if known:
            landmarks = np.tile(self.model.landmark_prior_mean, (n_landmarks, 1))
            landmark_covs = np.tile(self.model.landmark_prior_cov, (n_landmarks, 1, 1))
            for slot, j in enumerate(state.ids):
                rows = 3 * n_window + 2 * slot + XY
                landmarks[j] = final.landmarks[slot]
                landmark_covs[j] = _symmetric(covariance[np.ix_(rows, rows)])
        else:
            landmarks, landmark_covs, association = associator.finish(final, covariance)
        unconverged = int(np.sum(~converged))
        runtime = time.perf_counter() - start
        info = FixedLagInfo(
            iterations=int(iterations.sum()), converged=unconverged == 0,
            stop_reason=("converged: every step's window passed its test" if unconverged == 0 else
                         f"{unconverged} of {n_steps} steps stopped at iterations={self.iterations} unconverged"),
            timings={"total_s": runtime}, step_iterations=iterations, step_converged=converged,
            step_times_s=step_times, max_window=max_window, max_active=max_active, lag=self.lag, fej=self.fej,
            window_at=windows or None, **association,
        )
        posterior = FixedLagPosterior(lag=self.lag, lagged_poses=lagged, lagged_pose_covs=lagged_covs, final=final)
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method=f"{self.method} (L={self.lag})", kind="filter",
                        runtime_s=runtime, info=info, posterior=posterior)

    def __repr__(self) -> str:
        shown = f", association={self.association!r}" if self.association != "known" else ""
        return (f"FixedLagSmoother(lag={self.lag}, iterations={self.iterations}, tolerance={self.tolerance}, "
                f"fej={self.fej}{shown})")



class _RunState:
    """What one run of :class:`FixedLagSmoother` changes as it goes (the smoother itself keeps none of it):
    the window's extent, the estimate of every pose and landmark, and the marginalisation prior."""

    def __init__(self, smoother: FixedLagSmoother, data: Dataset, n_landmarks: int | None = None):
        self.model, self.fej = smoother.model, smoother.fej
        self.iterations, self.tolerance = smoother.iterations, smoother.tolerance
        self.motion_w, self.obs_w = smoother._motion_w, smoother._obs_w
        self.minus_motion_w, self.minus_obs_w = smoother._minus_motion_w, smoother._minus_obs_w
        n_steps, n_landmarks = data.n_steps, data.n_landmarks if n_landmarks is None else n_landmarks
        self.data = data
        self.first = 0  # the oldest pose in the window
        self.poses = np.empty((n_steps, 3))  # the current estimate of every pose; the window's are [first, t]
        self.landmarks = np.empty((n_landmarks, 2))  # by slot, in the order first seen
        self.slot = np.full(n_landmarks, -1)
        self.ids = []
        # the prior N(mean, cov) on [oldest pose, landmarks by slot] (zero rows for slots not yet used)
        self.mean = np.zeros(3 + 2 * n_landmarks)
        self.cov = np.zeros((3 + 2 * n_landmarks, 3 + 2 * n_landmarks), order="F")  # BLAS updates it in place
        self.fej_pose, self.fej_landmarks = None, np.empty((n_landmarks, 2))
        self.in_prior = np.zeros(n_landmarks, dtype=bool)  # measured by a marginalised pose
        self.window = None  # the last window solved, linearised at its last iterate

    # --- the prior -------------------------------------------------------------------
    def add_landmark(self, j, position):
        """A landmark seen for the first time: its prior N(mu_0, Sigma_0) joins the prior, independent of the rest."""
        slot = len(self.ids)
        rows = 3 + 2 * slot + XY
        self.mean[rows] = self.model.landmark_prior_mean
        self.cov[rows[0]:rows[-1] + 1, rows[0]:rows[-1] + 1] = self.model.landmark_prior_cov
        self.slot[j] = slot
        self.ids.append(int(j))
        self.landmarks[slot] = position

    def marginalise_oldest(self):
        r"""Fold the oldest pose :math:`s_a` and its factors into the prior, integrating :math:`s_a` out.

        The factors are the last window's, linearised where its Jacobians were last evaluated:
        step a's measurements, a Kalman update of :math:`(\mu, P)` on :math:`(s_a, \text{their
        landmarks})`; then the motion factor into :math:`s_{a+1}`,
        :math:`s_{a+1} \approx \bar s_{a+1} - e + F (s_a \ominus \bar s_a) + w`, :math:`w \sim N(0, Q)`,
        a prediction: :math:`\mu_s \leftarrow \bar s_{a+1} - e + F(\mu_s \ominus \bar s_a)`,
        :math:`P_{ss} \leftarrow F P_{ss} F^\top + Q`, :math:`P_{sm} \leftarrow F P_{sm}`.
        """
        window, first, mean, cov = self.window, self.first, self.mean, self.cov
        count, pose_a = window.first_count, window.pose_at(window.x_lin, 0)
        if count:  # the window's measurements are in time order: step a's come first
            local = window.obs_local[:count]
            # measurement i's Jacobian on [s_a, its own landmark]: block-diagonal in the landmarks
            # (a landmark measured twice appears twice in index: its columns add up)
            index = np.concatenate([POSE, (3 + 2 * window.active[local][:, None] + XY).ravel()])
            rows, residual = window.obs_rows(count)
            on_landmarks = np.zeros((count, 2, count, 2))
            on_landmarks[np.arange(count), :, np.arange(count), :] = rows[:, :, 3:]
            jacobian = np.concatenate([rows[:, :, :3].reshape(2 * count, 3),
                                       on_landmarks.reshape(2 * count, 2 * count)], 1)
            # the factor r + J (x - xbar) at the linearisation point xbar: innovation J (xbar - mu) - r
            offset = np.concatenate([pose_a, window.x_lin[2 * local[:, None] + XY].ravel()]) - mean[index]
            offset[2] = wrap_angle(offset[2])
            condition(mean, cov, index, jacobian, jacobian @ offset - residual.ravel())
            if self.fej:
                touched = window.active[local]
                entering = touched[~self.in_prior[touched]]
                self.fej_landmarks[entering] = self.landmarks[entering]  # their first estimates
                self.in_prior[entering] = True
        if window.n_poses > 1:
            error, transition = window.motion_error[0], window.motion_transition[0]
            next_pose = window.pose_at(window.x_lin, 1)
        else:  # lag 0: the motion factor into the new pose is not in the window; at the estimate, its error is nil
            pose_a, next_pose, error = self.poses[first], self.poses[first + 1], 0.0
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
        self.fej_pose = self.poses[first + 1].copy()
        self.first += 1

    def window_gaussian(self):
        """The last window's Gaussian over its poses and every landmark seen, in information form.

        The prior's information :math:`P^{-1}` (dense over the map: :math:`O(M^3)`, so only on
        request) plus the window's factors, with the Jacobians of its last linearisation.
        """
        window, n_seen = self.window, len(self.ids)
        n_pose, n = 3 * window.n_poses, 3 * window.n_poses + 2 * n_seen
        prior_cov = self.cov[:3 + 2 * n_seen, :3 + 2 * n_seen]
        prior_information = spd_inverse(prior_cov)
        prior_cols = np.concatenate([POSE, n_pose + np.arange(2 * n_seen)])  # [s_a, landmarks by slot]
        columns = window.factor_columns(0, n_pose + 2 * window.active[:, None] + XY)
        index = np.concatenate([block_indices(prior_cols[None], n), block_indices(columns, n)])
        information = sum_blocks(n, index, [prior_information.ravel(), window.factor_blocks()])
        steps = np.arange(self.first, self.first + window.n_poses)
        poses, landmarks = window.answer()
        mean = np.concatenate([poses.ravel(), landmarks.ravel()])
        return WindowGaussian(steps=steps, landmark_ids=np.array(self.ids, dtype=int), mean=mean,
                              information=_symmetric(information))


def _symmetric(matrix):
    return 0.5 * (matrix + matrix.T)


register(EstimatorSpec(
    name="fixed-lag", kind="filter", label="fixed-lag smoother (L=10)", color="tab:brown", order=30,
    public_name="FixedLagSmoother", theory="theory/fixed_lag.md", associations=STRATEGIES,
    summary="fixed-lag smoother: Gauss-Newton over the last L+1 poses, older ones marginalised into a prior",
    build=lambda model, options: FixedLagSmoother(model, lag=10, progress=options.progress,
                                                  association=options.association),
))
