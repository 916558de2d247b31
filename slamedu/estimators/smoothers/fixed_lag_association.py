r"""The fixed-lag smoother with unknown data association: who is who, decided and revised inside the window.

:class:`~slamedu.estimators.smoothers.fixed_lag.FixedLagSmoother` with ``association="nn"`` or
``"jcbb"`` runs its steps with an :class:`Associator`. The smoothers of
:mod:`~slamedu.estimators.smoothers.reassociation` re-associate the whole run at one estimate; an
online smoother has no such estimate (a pose leaves the window long before the loop closes), so it
decides at each step, as a filter does, and then revises its decisions while the poses they concern
are still in the window:

1. **first pass** (before the step's Gauss-Newton solve): the step's measurements are associated at
   the predicted pose :math:`\hat s_t = f(s_{t-1}, u_t)` against the last window's Gaussian, the pose
   and the landmarks near it with their joint covariance (:func:`window_covariance`: the window's
   Laplace covariance over its active variables, the passive landmarks through the prior, then the
   motion prediction :math:`F \Sigma F^\top + Q`), by the same rules as EKF-SLAM
   (:func:`slamedu.association.associate`: nearest neighbour or JCBB on the
   :math:`\chi^2_2(\alpha)` gate, the ambiguous pairings dropped); a measurement far from every
   landmark starts a tentative one at the inverse sensor model of the predicted pose (the
   new-landmark rule), and the life cycle counts the step's sightings and misses in view, deleting
   the tentative landmarks out of chances (:mod:`slamedu.association.lifecycle`) so that clutter
   does not grow the map;
2. the window is **solved** with the measurements that have a landmark (the others are not factors);
3. **re-association inside the window**: every step of the window (not yet marginalised) is
   associated again at the solved estimate with its covariance. A measurement left without a landmark
   (ambiguous, between the gates, or its landmark deleted) is paired only with a confirmed landmark or
   one started inside the window: the re-association counts no sightings, so a tentative landmark left
   from long ago (clutter, never expected in view again) could otherwise take a run of returns, never
   to be confirmed or deleted. If any measurement changed landmark the window is re-solved, at most
   ``max_association_rounds`` times a step. A landmark left with no measurement is dropped. A wrong pairing made at the predicted pose (a loop closure seen
   from a drifted pose, two landmarks close together) is repaired here when the window's other
   measurements move the pose;
4. a step's associations become **final** when its pose is marginalised: its measurements' factors
   enter the prior, as the fixed-lag smoother folds every factor of that pose.

Deleting a landmark is marginalising it out of the prior (its rows and columns dropped: exact, but
what its marginalised sightings did to the poses stays done); its slot is reused. The re-association
moves measurements between the landmarks already started, or to none; it starts none itself (the life
cycle counts the first pass only).

The gates are only as good as the window's covariance. On the 300-step circuit of the tests (seed 0,
150 steps) lags 10 and 20 associate as well as EKF-SLAM (precision 0.97 and 0.99), but lag 30 loses
its way at the second lap (precision 0.63): it relinearises, where the prior was linearised elsewhere, and the overconfident
window misses the loop closure that its gates should have let in; with first-estimate Jacobians
(``fej=True``) lag 30 reaches precision 1.00. A lag past the run (nothing marginalised) also ends
at 0.63 there (not traced). ``fej`` stays off by default, as for known association.

The estimate's map is the confirmed landmarks at the end, in the order they were started; ``info``
(a :class:`~slamedu.estimators.results.FixedLagInfo`) adds ``association`` (K,) each measurement's
landmark in that map (-1: clutter, ambiguous, or of a landmark deleted or still tentative),
``association_strategy``, ``start_association`` (K,) the first pass's (in the same map),
``association_changes`` (T,) the measurements the re-association changed at each step,
``association_rounds`` the re-solves it made, ``association_converged`` (no step stopped at
``max_association_rounds`` still changing), ``n_new_landmarks`` (started) and ``n_dropped_landmarks``
(deleted by the life cycle or left without a measurement).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from ...association import StepProblem, Tracks, associate, expected_in_view, new_landmarks
from ...association.lifecycle import CONFIRMED, DELETED
from .fixed_lag_window import XY, Window
from .window import cholesky, cholesky_solve

#: Landmarks farther than this many sensor ranges from the pose are not candidates (as in EKF-SLAM).
NEAR = 1.5


class _Labelled:
    """The measurements that have a landmark, labelled by its slot: what a :class:`Window` reads of a dataset."""

    def __init__(self, data, association, track_slot):
        keep = association >= 0
        self.controls = data.controls
        self.obs_step = data.obs_step[keep]
        self.obs_z = data.obs_z[keep]
        self.obs_landmark = track_slot[association[keep]]
        self.obs_offsets = np.searchsorted(self.obs_step, np.arange(data.n_steps + 1))


def window_inverse(window) -> np.ndarray:
    """The window's covariance over its active variables: the inverse of its information at the last
    linearisation, from the Cholesky factor its Gauss-Newton solve left."""
    inverse, status = lapack.dpotri(window.factor, lower=True)
    if status != 0:
        raise FloatingPointError("FixedLagSmoother: the window's information is singular")
    full = inverse + inverse.T  # dpotri fills the lower triangle; the factor's upper one is zero
    full.flat[::len(full) + 1] *= 0.5
    return full


def window_covariance(window, state, sigma, i, slots, downdate=None) -> np.ndarray:
    r"""The joint covariance of (pose ``i`` of ``window``, the landmarks in ``slots``) under its Gaussian.

    The active variables :math:`x` (the landmarks measured in the window, then its poses) have the
    covariance ``sigma`` (:func:`window_inverse`), less a step's measurements with the ``downdate`` of
    :func:`leave_step_out`; a passive landmark is its conditional mean given the prior's active part
    :math:`x_A` plus an independent error, :math:`y_P = \mu_P + K (x_A - \mu_A) + e`,
    :math:`K = P_{PA} P_{AA}^{-1}`, :math:`\operatorname{cov} e = P_{PP} - K P_{AP}` (the window's own
    construction), so that :math:`\operatorname{cov}(y_P, x) = K \Sigma_{A,:}`. Only the rows and
    columns of :math:`\Sigma` these touch are read."""
    slots = np.asarray(slots, dtype=int)
    active, n_landmark, n_prior = window.active, window.n_landmark, window.n_prior
    where = np.minimum(np.searchsorted(active, slots), max(len(active) - 1, 0))
    is_active = active[where] == slots if len(active) else np.zeros(len(slots), dtype=bool)
    on, passive = np.flatnonzero(is_active), np.flatnonzero(~is_active)
    pose_cols = n_landmark + 3 * i + np.arange(3)
    landmark_cols = (2 * where[on][:, None] + XY).ravel()
    used = np.unique(np.r_[pose_cols, landmark_cols, np.arange(n_prior) if len(passive) else []].astype(int))
    mix = np.zeros((3 + 2 * len(slots), len(used)))  # the outputs as combinations of x[used]
    mix[np.arange(3), np.searchsorted(used, pose_cols)] = 1.0
    mix[(3 + 2 * on[:, None] + XY).ravel(), np.searchsorted(used, landmark_cols)] = 1.0
    if len(passive):
        rows = (3 + 2 * slots[passive][:, None] + XY).ravel()
        cross = state.cov[np.ix_(rows, window.prior_rows)]
        gain = cross @ window.prior_information
        at = (3 + 2 * passive[:, None] + XY).ravel()
        mix[np.ix_(at, np.searchsorted(used, np.arange(n_prior)))] = gain
    cov = mix @ sigma[np.ix_(used, used)] @ mix.T
    if downdate is not None:  # + Sigma J^T C^{-1} J Sigma, on the rows used
        columns, jacobian, factor = downdate
        w = mix @ (sigma[np.ix_(used, columns)] @ jacobian.T)
        cov += w @ cholesky_solve(factor, w.T)
    if len(passive):
        cov[np.ix_(at, at)] += state.cov[np.ix_(rows, rows)] - gain @ cross.T
    return 0.5 * (cov + cov.T)


def leave_step_out(window, sigma, columns, i):
    r"""``(x, downdate)``: the window's Gaussian without the measurements of its pose ``i``, one Gauss-Newton
    step from its last linearisation :math:`\bar x`: information :math:`H_{-i} = H - J_i^\top J_i` and
    :math:`x_{-i} = \bar x + H_{-i}^{-1} (H \delta + J_i^\top r_i)`, with :math:`J_i, r_i` those
    measurements' whitened Jacobian and residual and :math:`\delta` the window's last step (its gradient
    there is :math:`-H\delta`). ``sigma`` is :math:`\Sigma = H^{-1}` (:func:`window_inverse`); the
    covariance is Woodbury's downdate :math:`H_{-i}^{-1} = \Sigma + \Sigma J_i^\top C^{-1} J_i \Sigma`,
    :math:`C = I - J_i \Sigma J_i^\top`, kept as ``downdate`` ``(columns c, J_i's columns c, the Cholesky
    factor of C)`` for :func:`window_covariance` (None when the pose has no measurement): :math:`O(n^2)`
    a step, not a factorisation of the window. ``columns``: each factor's window columns."""
    step = window.last_step if np.ndim(window.last_step) else np.zeros(window.n)
    rows = window.n_motion + np.flatnonzero(window.obs_pose == i)
    if not len(rows):
        return window.x + step, None
    used = np.unique(columns[rows, :5])
    jacobian = np.zeros((2 * len(rows), len(used)))
    at = np.repeat(2 * np.arange(len(rows)), 2)[:, None] + np.tile(XY, len(rows))[:, None]  # (2p, 1)
    jacobian[at, np.repeat(np.searchsorted(used, columns[rows, :5]), 2, axis=0)] = \
        window.jacobian[rows, :2, :5].reshape(-1, 5)
    gradient = window.factor @ (window.factor.T @ step)  # H delta
    gradient[used] += jacobian.T @ window.residual[rows, :2].ravel()
    factor = cholesky(np.eye(len(jacobian)) - jacobian @ sigma[np.ix_(used, used)] @ jacobian.T)
    moved = sigma @ gradient
    moved += sigma[:, used] @ (jacobian.T @ cholesky_solve(factor, jacobian @ moved[used]))
    return window.x + moved, (used, jacobian, factor)


def downdated(sigma, downdate) -> np.ndarray:
    """The whole covariance :func:`leave_step_out`'s ``downdate`` stands for (n x n: for tests and figures)."""
    if downdate is None:
        return sigma
    used, jacobian, factor = downdate
    w = sigma[:, used] @ jacobian.T
    return sigma + w @ cholesky_solve(factor, w.T)


class Associator:
    """The unknown association of one :class:`~slamedu.estimators.smoothers.fixed_lag.FixedLagSmoother` run
    (module docstring): it owns the measurements' landmarks and the life cycle, and keeps the run state's
    slots (grown by doubling, freed on deletion) and the labelled measurements its windows read."""

    def __init__(self, smoother, data, state):
        self.smoother, self.data, self.state = smoother, data, state
        self.model, self.rules = smoother.model, smoother.landmark_life
        self.strategy, self.gate = smoother.association, smoother.association_gate
        self.tracks = Tracks(self.rules)
        self.association = np.full(data.n_obs, -1)  # each measurement's track; -1: none (yet)
        self.first_pass = np.full(data.n_obs, -1)
        self.track_slot = np.zeros(0, dtype=int)
        self.started = np.zeros(0, dtype=int)  # each track's first step
        self.changes = np.zeros(data.n_steps, dtype=int)
        self.rounds, self.converged, self.n_dropped = 0, True, 0
        state.slot = np.arange(len(state.slot))  # the windows' "landmarks" are slots
        state.data = _Labelled(data, self.association, self.track_slot)

    # --- the slots -------------------------------------------------------------------
    def _slot_tracks(self):
        return np.asarray(self.state.ids, dtype=int)

    def _near(self, pose, points, excluded=None):
        """The slots of the live landmarks near ``pose`` (``points`` (slots, 2) where they are; ``excluded``
        (tracks,) bool: not candidates), and their tracks."""
        ids = self._slot_tracks()
        slots = np.flatnonzero(ids >= 0)
        if excluded is not None:
            slots = slots[~excluded[ids[slots]]]
        if len(slots):
            distance = np.linalg.norm(points[slots] - pose[:2], axis=1)
            slots = slots[distance <= NEAR * self.model.sensor.max_range]
        return slots, ids[slots]

    def _grow(self):
        state = self.state
        old = len(state.slot)
        capacity = 2 * old
        mean, cov = np.zeros(3 + 2 * capacity), np.zeros((3 + 2 * capacity,) * 2, order="F")
        mean[:len(state.mean)], cov[:len(state.mean), :len(state.mean)] = state.mean, state.cov
        state.mean, state.cov = mean, cov
        state.landmarks = np.concatenate([state.landmarks, np.zeros((old, 2))])
        state.fej_landmarks = np.concatenate([state.fej_landmarks, np.zeros((old, 2))])
        state.in_prior = np.r_[state.in_prior, np.zeros(old, dtype=bool)]
        state.slot = np.arange(capacity)

    def _start(self, track, position, t):
        """A new landmark ``track`` at ``position``, first seen at step ``t``: a free slot (or a new one), its
        prior N(mu_0, Sigma_0)."""
        state = self.state
        ids = self._slot_tracks()
        free = np.flatnonzero(ids < 0)
        if len(free):
            slot = int(free[0])
            state.ids[slot] = int(track)
        else:
            if len(state.ids) == len(state.slot):
                self._grow()
            slot = len(state.ids)
            state.ids.append(int(track))
        rows = 3 + 2 * slot + XY
        state.mean[rows] = self.model.landmark_prior_mean
        state.cov[rows[0]:rows[-1] + 1, rows[0]:rows[-1] + 1] = self.model.landmark_prior_cov
        state.landmarks[slot] = position
        self.track_slot = np.r_[self.track_slot, slot]  # tracks start in order: this one is the next
        self.started = np.r_[self.started, t]

    def _delete(self, tracks) -> None:
        """Marginalise the landmarks ``tracks`` out of the prior, free their slots, unlabel their measurements."""
        state = self.state
        for track in np.asarray(tracks, dtype=int):
            slot = self.track_slot[track]
            rows = 3 + 2 * slot + XY
            state.cov[rows, :] = 0.0
            state.cov[:, rows] = 0.0
            state.cov[rows[0]:rows[-1] + 1, rows[0]:rows[-1] + 1] = self.model.landmark_prior_cov
            state.mean[rows] = self.model.landmark_prior_mean
            state.landmarks[slot] = self.model.landmark_prior_mean
            state.in_prior[slot] = False
            state.ids[slot] = -1
            self.tracks.status[track] = DELETED
            self.association[self.association == track] = -1
            self.n_dropped += 1

    def _relabel(self):
        self.state.data = _Labelled(self.data, self.association, self.track_slot)

    # --- one step's association ------------------------------------------------------
    def _associate(self, pose, points, cov_of, zs, excluded=None):
        """``(tracks (k,), fresh (k,) bool, near slots)``: ``zs`` associated at ``pose`` against the landmarks at
        ``points`` (by slot; ``excluded`` tracks left out); ``cov_of(slots)`` the joint covariance of the
        pose and those landmarks."""
        model, rules = self.model, self.rules
        slots, tracks = self._near(pose, points, excluded)
        if len(slots) == 0:
            return np.full(len(zs), -1), np.ones(len(zs), dtype=bool), slots
        problem = StepProblem.linearise(model.sensor, pose, points[slots], cov_of(slots), zs, model.obs_noise)
        chosen, d2, _ = associate(problem, self.strategy, self.gate, rules.new_landmark_gate,
                                  self.smoother.drop_ambiguous)
        assigned = np.full(len(zs), -1)
        assigned[chosen >= 0] = tracks[chosen[chosen >= 0]]
        return assigned, new_landmarks(d2, chosen, rules.new_landmark_gate), slots

    def first(self, t):
        """The first pass of step ``t`` at its predicted pose, against the last window (before the oldest
        pose is marginalised): what :meth:`start` applies."""
        state, data = self.state, self.data
        lo, hi = data.obs_offsets[t], data.obs_offsets[t + 1]
        pose = state.poses[t]
        window = state.window
        if window is None:
            slots = np.zeros(0, dtype=int)
            assigned, fresh = np.full(hi - lo, -1), np.ones(hi - lo, dtype=bool)
        else:
            sigma = window_inverse(window)
            transition = window.ahead()[1]

            def cov_of(slots):
                cov = window_covariance(window, state, sigma, window.n_poses - 1, slots)
                cov[:3, :] = transition @ cov[:3, :]
                cov[:, :3] = cov[:, :3] @ transition.T
                cov[:3, :3] += self.model.motion_noise
                return cov

            if hi > lo:
                assigned, fresh, slots = self._associate(pose, state.landmarks, cov_of, data.obs_z[lo:hi])
            else:
                slots, assigned, fresh = self._near(pose, state.landmarks)[0], np.zeros(0, int), np.zeros(0, bool)
        in_view = slots[expected_in_view(self.model.sensor, pose, state.landmarks[slots], self.rules.view_margin)] \
            if len(slots) else slots
        missed = np.setdiff1d(self._slot_tracks()[in_view], assigned)
        return lo, assigned, fresh & (assigned < 0), missed

    def start(self, t, pending):
        """Apply step ``t``'s first pass (after the marginalisation): its pairings, new landmarks, life cycle."""
        lo, assigned, fresh, missed = pending
        state, sensor = self.state, self.model.sensor
        paired = np.flatnonzero(assigned >= 0)
        self.association[lo + paired] = assigned[paired]
        self.tracks.seen(assigned[paired])
        for k in np.flatnonzero(fresh):
            track = int(self.tracks.start(1)[0])
            self._start(track, sensor.inverse(state.poses[t], self.data.obs_z[lo + k]), t)
            self.association[lo + k] = track
        self._delete(self.tracks.missed(missed))
        self.first_pass[lo:lo + len(assigned)] = self.association[lo:lo + len(assigned)]
        self._relabel()

    def reassociate(self, t):
        """Re-associate the window's steps at its solved estimate and re-solve while anything changed;
        ``(Gauss-Newton steps of the re-solves, the last solve converged or None)``."""
        state, offsets = self.state, self.data.obs_offsets
        taken, converged = 0, None
        if self.smoother.max_association_rounds == 0:
            return taken, converged
        for round_ in range(self.smoother.max_association_rounds + 1):
            window = state.window
            lo_all, hi_all = offsets[window.first], offsets[t + 1]
            proposed = self._reassociated(window, t)
            changed = np.flatnonzero(proposed != self.association[lo_all:hi_all])
            if len(changed) == 0:
                return taken, converged
            if round_ == self.smoother.max_association_rounds:
                self.converged = False
                return taken, converged
            self.changes[t] += len(changed)
            before = np.unique(self.association[lo_all:hi_all][changed])
            self.association[lo_all:hi_all] = proposed
            counts = np.bincount(self.association[self.association >= 0], minlength=len(self.tracks))
            before = before[before >= 0]
            self._delete(before[counts[before] == 0])
            self._relabel()
            window = Window(state, t)
            steps, converged = window.solve()
            state.window = window
            taken, self.rounds = taken + steps, self.rounds + 1
        return taken, converged

    def _reassociated(self, window, t):
        r"""The associations of the window's steps (its measurements, in order), each step's made at the
        window's Gaussian **without that step's measurements** (:func:`leave_step_out`): at the solved
        estimate a measurement's own factor has pulled the pose and its landmark towards it, so that a
        wrong pairing would pass its own test. The landmarks only that step has seen are no candidates
        (left out, their position is their prior's); a measurement of one keeps it unless it pairs with
        another. A measurement without a landmark is paired only with a confirmed landmark or one started
        inside the window (module docstring)."""
        state, data = self.state, self.data
        offsets = data.obs_offsets
        lo_all, hi_all = offsets[window.first], offsets[t + 1]
        proposed = self.association[lo_all:hi_all].copy()
        counts = np.bincount(self.association[self.association >= 0], minlength=len(self.tracks))
        sigma_all = window_inverse(window)
        columns = window.factor_columns(window.n_landmark, 2 * window.obs_local[:, None] + XY, local=False)
        for s in range(window.first, t + 1):
            lo, hi = offsets[s], offsets[s + 1]
            if hi == lo:
                continue
            i = s - window.first
            current = self.association[lo:hi]
            here = np.bincount(current[current >= 0], minlength=len(self.tracks))
            excluded = counts == here  # tracks only this step has seen (and those of no measurement)
            x, downdate = leave_step_out(window, sigma_all, columns, i)
            points = np.zeros((len(state.ids), 2))
            points[:] = window.conditional_landmarks(x)
            points[window.active] = x[:window.n_landmark].reshape(-1, 2)
            pose = window.pose_at(x, i)
            assigned = self._associate(pose, points,
                                       lambda slots: window_covariance(window, state, sigma_all, i, slots, downdate),
                                       data.obs_z[lo:hi], excluded)[0]
            keep_own = (assigned < 0) & (current >= 0) & excluded[np.maximum(current, 0)]
            assigned[keep_own] = current[keep_own]
            landmark = np.maximum(assigned, 0)
            stale = (self.tracks.status[landmark] != CONFIRMED) & (self.started[landmark] < window.first)
            assigned[(current < 0) & (assigned >= 0) & stale] = -1
            proposed[lo - lo_all:hi - lo_all] = assigned
        return proposed

    # --- the answer ------------------------------------------------------------------
    def finish(self, final, covariance):
        """``(landmarks (N, 2), landmark_covs (N, 2, 2), info fields)``: the confirmed landmarks at the end."""
        confirmed = self.tracks.confirmed
        slots = self.track_slot[confirmed]
        rows = 3 * len(final.steps) + 2 * slots[:, None] + XY
        landmarks = final.landmarks[slots].reshape(-1, 2)
        covs = covariance[rows[:, :, None], rows[:, None, :]].reshape(-1, 2, 2)
        covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
        index = np.full(len(self.tracks) + 1, -1)  # the last entry answers -1
        index[confirmed] = np.arange(len(confirmed))
        fields = dict(association=index[self.association], association_strategy=self.strategy,
                      start_association=index[self.first_pass], association_changes=self.changes,
                      association_rounds=self.rounds, association_converged=self.converged,
                      n_new_landmarks=len(self.tracks), n_dropped_landmarks=self.n_dropped)
        return landmarks, covs, fields
