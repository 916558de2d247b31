r"""EKF-SLAM with unknown data association: each step decides who is who, then updates as usual.

:class:`~slamedu.EKFSLAM` with ``association="nn"`` or ``"jcbb"`` runs :func:`run_associating`.
The state holds the landmarks the filter has started (not the dataset's M, which it does not
know), in slots of a state that grows by doubling; a deleted landmark frees its slot (its rows and
columns set to zero: marginalised out). Each step:

1. **predict** as the known-association filter does;
2. **linearise** every measurement against every landmark near the pose (within 1.5 times the
   sensor's range): the innovations :math:`y_{ij}`, their covariances :math:`S_{ij}` and the
   :math:`D^2_{ij} = y_{ij}^\top S_{ij}^{-1} y_{ij}` (:class:`~slamedu.association.StepProblem`);
3. **associate** (:func:`slamedu.association.associate`, which the fixed-lag smoother shares):
   nearest neighbour or JCBB on the landmarks with a measurement inside the gate
   :math:`\chi^2_2(\alpha)` (:mod:`slamedu.association.search`); with ``drop_ambiguous`` (the
   default) the ambiguous pairings are then dropped (:func:`slamedu.association.unambiguous`: a
   landmark with a second, unexplained return inside its new-landmark gate), since a wrong
   pairing, above all at a loop closure, is what a filter cannot take back (the rule's other half,
   a measurement inside the gate of a landmark left unpaired, is not used: two mapped landmarks close
   together would never be updated while one of them is missed);
4. **update** with the associated pairs (the filter's own ``update=``, sequential or batch), then
   start a landmark from each measurement far from every landmark (the new-landmark rule), placed
   from the updated pose as in the known-association filter; the rest (ambiguous) are not used;
5. **life cycle**: the associated landmarks gain a sighting; the landmarks expected in view that
   took no measurement a miss; a tentative landmark out of chances is deleted
   (:mod:`slamedu.association.lifecycle`);
6. with ``merge_gate``, **merge twins**: each landmark this step touched is compared with the other
   mapped ones, and a pair whose difference is inside the gate of its covariance becomes one
   (:func:`_merge_twins`: an exact update :math:`m_i = m_j`, the younger dropped, its measurements
   handed to the older).

The estimate's map is the confirmed landmarks, in the order they were started; ``info`` adds
``association`` (K,): each measurement's landmark in that map (-1: clutter, ambiguous, or of a
landmark deleted or still tentative at the end); ``n_started``, ``n_deleted``, ``n_tentative``
(tentative at the end); ``jcbb_nodes`` (T,) the branch-and-bound nodes of each step (JCBB only).
"""
from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ...association import StepProblem, Tracks, associate, chi2_threshold, expected_in_view, new_landmarks
from ...data import Estimate
from ..results import FilterInfo
from .ekf_updates import POSE, add_landmark, batch_innovation, batch_update, joseph_update, predict_covariance, \
    sequential_updates

#: Landmarks farther than this many sensor ranges from the pose are not candidates.
NEAR = 1.5


class _State:
    """The filter's mean and covariance over the pose and ``capacity`` landmark slots."""

    def __init__(self, start_pose, capacity=16):
        self.mean = np.zeros(3 + 2 * capacity)
        self.mean[POSE] = start_pose
        self.cov = np.zeros((3 + 2 * capacity,) * 2, order="F")
        self.track = np.full(capacity, -1)  # the track id in each slot; -1: free

    def free_slot(self) -> int:
        free = np.flatnonzero(self.track < 0)
        if len(free):
            return int(free[0])
        capacity = len(self.track)
        mean, cov = np.zeros(3 + 4 * capacity), np.zeros((3 + 4 * capacity,) * 2, order="F")
        mean[: len(self.mean)], cov[: len(self.mean), : len(self.mean)] = self.mean, self.cov
        self.mean, self.cov, self.track = mean, cov, np.r_[self.track, np.full(capacity, -1)]
        return capacity

    def remove(self, slots) -> None:
        for slot in slots:
            rows = slice(3 + 2 * slot, 5 + 2 * slot)
            self.mean[rows] = 0.0
            self.cov[rows, :] = 0.0
            self.cov[:, rows] = 0.0
            self.track[slot] = -1

    def landmarks(self, slots) -> np.ndarray:
        return self.mean[(3 + 2 * np.asarray(slots, int)[:, None] + np.arange(2))].reshape(-1, 2)

    def sub_cov(self, slots) -> np.ndarray:
        keep = np.concatenate([np.arange(3), (3 + 2 * np.asarray(slots, int)[:, None] + np.arange(2)).ravel()])
        return self.cov[np.ix_(keep, keep)]


def run_associating(ekf, data) -> Estimate:
    """Filter ``data`` with ``ekf.association`` (module docstring); ``ekf`` an EKFSLAM."""
    model, rules = ekf.model, ekf.landmark_life
    motion, sensor, q, r = model.motion, model.sensor, model.motion_noise, model.obs_noise
    gate = ekf.association_gate
    threshold = chi2_threshold(gate, 2)
    n_steps, n_obs = data.n_steps, data.n_obs
    start = time.perf_counter()
    state = _State(data.start_pose)
    tracks = Tracks(rules)
    obs_track = np.full(n_obs, -1)
    nis, gated = np.full(n_obs, np.nan), np.zeros(n_obs, dtype=bool)
    poses, pose_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
    step_times, nodes = np.empty(n_steps), np.zeros(n_steps, dtype=int)
    n_deleted = n_merged = 0
    merge_threshold = None if ekf.merge_gate is None else chi2_threshold(ekf.merge_gate, 2)
    offsets = data.obs_offsets

    for t in tqdm(range(n_steps), desc=f"{ekf.method} ({ekf.association})", delay=0.5, disable=not ekf.progress):
        tick = time.perf_counter()
        control = data.controls[t]
        jacobian = motion.jacobian_state(state.mean[POSE], control)
        state.mean[POSE] = motion.f(state.mean[POSE], control)
        predict_covariance(state.cov, jacobian, q)

        lo, hi = offsets[t], offsets[t + 1]
        active = np.flatnonzero(state.track >= 0)
        pose = state.mean[POSE].copy()
        if len(active):
            distance = np.linalg.norm(state.landmarks(active) - pose[:2], axis=1)
            near = active[distance <= NEAR * sensor.max_range]
        else:
            near = active
        assigned = np.zeros(0, int)
        if hi > lo:
            zs = data.obs_z[lo:hi]
            problem = StepProblem.linearise(sensor, pose, state.landmarks(near), state.sub_cov(near), zs, r)
            chosen, d2, nodes[t] = associate(problem, ekf.association, gate, rules.new_landmark_gate,
                                             ekf.drop_ambiguous)
            assignment = np.full(hi - lo, -1)
            assignment[chosen >= 0] = near[chosen[chosen >= 0]]
            rows = np.flatnonzero(assignment >= 0)
            nis[lo + rows] = d2[rows, np.searchsorted(near, assignment[rows])]
            _update(ekf, state, assignment[rows], zs[rows], sensor, r)
            assigned = assignment[rows]
            obs_track[lo + rows] = state.track[assigned]
            tracks.seen(state.track[assigned])
            fresh = np.flatnonzero(new_landmarks(d2, assignment, rules.new_landmark_gate))
            gated[lo + np.setdiff1d(np.flatnonzero(assignment < 0), fresh)] = True
            for k in fresh:
                slot = state.free_slot()
                add_landmark(state.mean, state.cov, slot, zs[k], sensor, r)
                state.track[slot] = tracks.start(1)[0]
                obs_track[lo + k] = state.track[slot]
            if merge_threshold is not None:
                touched = np.r_[assigned, np.flatnonzero(np.isin(state.track, obs_track[lo + fresh]))]
                n_merged += _merge_twins(state, tracks, touched, merge_threshold)
        # the life cycle: a miss for each landmark expected in view that took no measurement
        if len(near):
            in_view = near[expected_in_view(sensor, state.mean[POSE], state.landmarks(near), rules.view_margin)]
            missed = np.setdiff1d(in_view, assigned)
            gone = set(tracks.missed(state.track[missed]).tolist())
            if gone:
                slots = [s for s in missed if state.track[s] in gone]
                state.remove(slots)
                n_deleted += len(slots)
        if not np.all(np.isfinite(state.mean[POSE])):
            raise FloatingPointError(f"EKF-SLAM ({ekf.association}) diverged at step {t} (non-finite pose); "
                                     "check the model's noise (motion_noise, obs_noise) against the data")
        poses[t], pose_covs[t] = state.mean[POSE], state.cov[POSE, POSE]
        step_times[t] = time.perf_counter() - tick

    obs_track = tracks.resolve(obs_track)
    confirmed = tracks.confirmed
    final_index = np.full(len(tracks) + 1, -1)  # the last entry answers obs_track == -1
    final_index[confirmed] = np.arange(len(confirmed))
    slot_of = {int(track): slot for slot, track in enumerate(state.track) if track >= 0}
    slots = np.array([slot_of[int(track)] for track in confirmed], dtype=int)
    rows = 3 + 2 * slots[:, None] + np.arange(2)
    landmarks = state.mean[rows].reshape(-1, 2)
    landmark_covs = state.cov[rows[:, :, None], rows[:, None, :]].reshape(-1, 2, 2)
    runtime = time.perf_counter() - start
    info = FilterInfo(
        iterations=n_steps, converged=True, stop_reason=f"filtered all {n_steps} steps",
        timings={"total_s": runtime}, nis=nis, gated=gated,
        n_updates=int(np.isfinite(nis).sum()), n_initialised=len(tracks), n_gated=int(gated.sum()),
        gate_threshold=threshold, step_times_s=step_times,
        association=final_index[obs_track], association_strategy=ekf.association,
        n_started=len(tracks), n_deleted=n_deleted, n_tentative=int(np.sum(tracks.status == 0)),
        n_merged=n_merged,
        jcbb_nodes=nodes if ekf.association == "jcbb" else None,
    )
    return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                    method=ekf.method, kind="filter", runtime_s=runtime, info=info)


def _update(ekf, state, slots, zs, sensor, r) -> None:
    """The update of the associated pairs (no gate: the association was the gate)."""
    if len(slots) == 0:
        return
    if ekf.update == "sequential":
        sequential_updates(state.mean, state.cov, slots, zs, sensor, r, None)
        return
    y, s, cov_ht, _ = batch_innovation(state.mean, state.cov, slots, zs, sensor, r)
    if len(y) == 1:
        joseph_update(state.mean, state.cov, y[0], s, cov_ht)
    else:
        batch_update(state.mean, state.cov, y.ravel(), s, cov_ht)


def _merge_twins(state, tracks, slots, threshold) -> int:
    r"""Merge each landmark in ``slots`` (those this step touched) with a mapped landmark it cannot be
    told apart from: the difference :math:`\Delta = m_i - m_j` has covariance
    :math:`C = P_{ii} + P_{jj} - P_{ij} - P_{ji}`; when :math:`\Delta^\top C^{-1} \Delta` is under
    ``threshold`` the pair is taken to be one landmark: the filter conditions on :math:`m_i = m_j` (an
    exact measurement :math:`0 = m_i - m_j`, :math:`K = P H^\top C^{-1}`,
    :math:`H = [\,\dots I \dots -I \dots]`) and drops the younger of the two. Closest pair first,
    until none is left under the threshold; the number merged."""
    merged = 0
    pending = [int(s) for s in np.unique(slots) if state.track[s] >= 0]
    while pending:
        i = pending.pop()
        if state.track[i] < 0:
            continue
        others = np.flatnonzero(state.track >= 0)
        others = others[others != i]
        if not len(others):
            continue
        ri = slice(3 + 2 * i, 5 + 2 * i)
        delta = state.mean[ri] - state.landmarks(others)
        rows = 3 + 2 * others[:, None] + np.arange(2)
        c = (state.cov[ri, ri][None] + state.cov[rows[:, :, None], rows[:, None, :]]
             - state.cov[ri][:, rows].transpose(1, 0, 2) - state.cov[ri][:, rows].transpose(1, 2, 0))
        d2 = np.einsum("ki,kij,kj->k", delta, np.linalg.inv(c + 1e-12 * np.eye(2)), delta)
        best = int(np.argmin(d2))
        if d2[best] >= threshold:
            continue
        j = int(others[best])
        keep, gone = (i, j) if state.track[i] < state.track[j] else (j, i)
        rk, rg = slice(3 + 2 * keep, 5 + 2 * keep), slice(3 + 2 * gone, 5 + 2 * gone)
        cov_ht = state.cov[:, rk] - state.cov[:, rg]  # P H^T
        s = cov_ht[rk] - cov_ht[rg]
        gain = np.linalg.solve(s + 1e-12 * np.eye(2), cov_ht.T).T
        state.mean -= gain @ (state.mean[rk] - state.mean[rg])
        state.cov -= gain @ cov_ht.T
        state.cov[:] = 0.5 * (state.cov + state.cov.T)
        tracks.merge(int(state.track[keep]), int(state.track[gone]))
        state.remove([gone])
        merged += 1
        pending.append(keep)
    return merged
