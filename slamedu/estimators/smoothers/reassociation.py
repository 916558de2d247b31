r"""A smoother with unknown data association: start from a filter's associations, re-associate, re-solve.

A filter commits to each association when it is made; a smoother sees every measurement at once and
can revisit them. :func:`run_reassociating` wraps a smoother that solves a dataset with known
association (Gauss-Newton and the variational families; :func:`run_unknown` is their
``run`` with ``association="nn"`` or ``"jcbb"``). Not the fixed-lag smoother: its map and its
lagged poses are not one estimate of the run (a pose left the window before the loop closed), and
re-associating the whole run at them, tried on the circuit of the tests, loses most associations:
an online smoother needs its re-association inside the window, and has it:
:mod:`~slamedu.estimators.smoothers.fixed_lag_association` associates each step as it comes and
re-associates the window's steps after each solve, a step's associations final once its pose is
marginalised.

1. **start**: EKF-SLAM with the same association strategy gives each measurement a landmark of its
   own map (or none: clutter, ambiguous), and the map; the filter's landmarks become the smoother's
   unknowns (or the associations of an ``initial`` estimate that carries them, e.g. the EKF-SLAM
   estimate ``compare`` hands every smoother);
2. **solve** the dataset those associations label (the unassociated measurements left out), from the
   filter's path and map, with the smoother's own ``run``;
3. **merge twins**: two landmarks hardly a step saw together, which one sighting could not tell apart,
   become one (:func:`twins`; a filter that missed a re-sighting started the second);
4. **re-associate** every step's measurements at the current estimate: the distances
   :math:`D^2_{ij}` of every measurement against every landmark near the pose, with the joint
   covariance of the pose and those landmarks (:func:`joint_covariance`: the Laplace covariance's
   blocks, cross terms included), then JCBB or nearest neighbour against the :math:`\chi^2_2(\alpha)`
   gate and the rule that drops ambiguous pairings (:mod:`slamedu.association.search`), the map's
   landmarks first; a measurement far from every landmark (the new-landmark rule) starts a tentative
   landmark placed from the smoothed pose, which later steps may take and the life cycle confirms
   or deletes (:mod:`slamedu.association.lifecycle`; the steps are visited in time order); a landmark
   of the map left with fewer than ``confirm_after`` measurements is dropped (its measurements
   unassociated, and barred from starting another);
5. **re-solve** from the current estimate, and repeat 3-5 until a re-association changes no
   measurement's landmark (or returns to an earlier round's), at most ``max_association_rounds`` times.

At a loop closure the filter decides with the widest gates and the poorest pose, and a wrong pairing
there bends everything it does after; the smoothed path and map, fitted to all the other
measurements, put the wrong pairing far outside its gate, and the next round pairs it right. A
robust observation loss limits what one wrong association does to a solve before it is repaired: its
pull is bounded, where the Gaussian loss's grows with the residual. The solves inside the loop use
the smoother's ``association_loss`` (``"cauchy"`` by default; None: the model's own) where the
model's loss is Gaussian (:func:`solve_model`). On the 1000-step circuit of
``benchmarks/association.py`` (seed 3, where EKF-SLAM with JCBB doubles 12 landmarks) the Cauchy
loss repairs every association in 4 rounds; the Gaussian loss, pulled further by the wrong ones
first, needs more.

The returned estimate is the last solve's, its map the landmarks of the last associations; its
``info`` (the smoother's own record) adds ``association`` (K,) each measurement's landmark in that
map (-1: none), ``association_strategy``, ``association_rounds`` (re-associations made),
``association_changes`` (the measurements each re-association changed), ``association_converged``
(the last changed none), ``start_association`` (the filter's) and ``n_new_landmarks`` /
``n_dropped_landmarks`` (over all rounds).
"""
from __future__ import annotations

import copy
import time
from dataclasses import replace

import numpy as np

from ...association import LifeCycle, StepProblem, Tracks, chi2_threshold, expected_in_view, jcbb, \
    nearest_neighbour, new_landmarks, unambiguous
from ...association.lifecycle import CONFIRMED
from ...association import checked_options
from ...association.compatibility import gate_probability
from ...data import Dataset, Estimate
from ...factors import FactorGraph
from ...linalg import SlamStructure
from .. import base
from ...models import OBS_LOSSES
from ...validation import choice, positive_int
from .. import registry

#: Twins: the most steps that may see both, as a fraction of the fewer's (a clutter return beside a
#: landmark can put both in one step; two real landmarks in view together are seen together most steps).
TOGETHER = 0.05

#: Landmarks farther than this many sensor ranges from the pose are not candidates (as in EKF-SLAM).
NEAR = 1.5

#: The most re-associations a smoother makes by default.
MAX_ROUNDS = 10


def configure(smoother, association: str, association_gate: float, landmark_life, max_association_rounds: int,
              association_loss: str | None = "cauchy"):
    """Check the association options and set them on ``smoother`` (``association``,
    ``association_gate``, ``landmark_life``, ``max_association_rounds``, ``association_loss``): what
    every smoother takes."""
    smoother.association, smoother.association_gate, smoother.landmark_life, _ = checked_options(
        association, association_gate, landmark_life)
    smoother.association_loss = None if association_loss is None else choice(
        "association_loss", association_loss, tuple(loss for loss in OBS_LOSSES if loss != "gaussian"))
    smoother.max_association_rounds = positive_int("max_association_rounds", max_association_rounds)


def solve_model(smoother):
    """The model of ``smoother``'s known-association solves inside the loop: its map its own (as many
    landmarks as the associations found, not the model's M), and its observation loss
    ``association_loss`` where the model's is Gaussian (a robust model loss is kept)."""
    model = smoother.model.replace(n_landmarks=None)
    if smoother.association_loss is not None and model.obs_loss == "gaussian":
        model = model.replace(obs_loss=smoother.association_loss)
    return model


def start_association(model, data: Dataset, initial, strategy: str):
    """``(association (K,), poses (T, 3), landmarks (N, 2))``: where the re-association starts: the
    associations and map of ``initial`` when it is an Estimate that carries them, else of the filter the
    smoothers start from (``registry.Options().initial``: EKF-SLAM, its own gate and life cycle) run
    with ``strategy``."""
    if isinstance(initial, Estimate) and initial.info.get("association") is not None:
        association = np.asarray(initial.info["association"], dtype=int)
        if association.shape != (data.n_obs,) or initial.n_steps != data.n_steps:
            raise ValueError(f"initial: its info['association'] has shape {association.shape} and T="
                             f"{initial.n_steps}; the dataset has {data.n_obs} measurements and T={data.n_steps}")
        return association, initial.poses, initial.landmarks
    options = registry.Options(progress=False, association=strategy)
    ekf = registry.get(options.initial).build(model, options).run(data)
    return np.asarray(ekf.info["association"], dtype=int), ekf.poses, ekf.landmarks


def labelled(data: Dataset, association, n_landmarks: int) -> Dataset:
    """The dataset ``association`` labels: its associated measurements, each of its landmark, in a map of
    ``n_landmarks`` (the truth kept only where the map is the truth's)."""
    keep = association >= 0
    return Dataset(start_pose=data.start_pose, controls=data.controls, obs_step=data.obs_step[keep],
                   obs_landmark=association[keep], obs_z=data.obs_z[keep], true_poses=data.true_poses,
                   dead_reckoning=data.dead_reckoning, n_landmarks=n_landmarks,
                   name=f"{data.name} (re-associated)")


def reassociate(model, data: Dataset, estimate: Estimate, previous, strategy: str, gate: float,
                rules: LifeCycle, banned=None):
    """One re-association of every measurement at ``estimate`` (module docstring, step 3).

    Returns ``(association (K,), landmarks (N', 2), changes, n_new, n_dropped, n_merged, orphans)``: the
    new association in the new map (the old landmarks kept, renumbered in order, then the confirmed
    new ones), how many measurements changed landmark against ``previous`` (in the old map's
    numbering), the landmarks started, dropped and merged, and ``orphans`` (K,) bool: the measurements
    of the landmarks dropped. ``banned`` (K,) bool: measurements that may not start a landmark (the
    orphans of earlier rounds: a landmark of clutter, started from a few returns that a tentative
    landmark's wide gate accepts and dropped once solved, would otherwise be started and dropped
    in turn for ever)."""
    banned = np.zeros(data.n_obs, dtype=bool) if banned is None else np.asarray(banned, dtype=bool)
    sensor, r = model.sensor, model.obs_noise
    threshold = chi2_threshold(gate, 2)
    new_threshold = chi2_threshold(rules.new_landmark_gate, 2)
    old = np.asarray(estimate.landmarks, dtype=float).reshape(-1, 2)
    n_old = len(old)
    means, covs = list(old), list(np.asarray(estimate.landmark_covs, dtype=float).reshape(-1, 2, 2))
    joint = joint_covariance(estimate, model, labelled(data, np.asarray(previous), n_old))
    survivor = twins(old, np.array(covs), joint, previous, data.obs_step, gate,
                     sighting_noise(sensor, r, estimate.poses, data, previous, n_old))
    tracks = Tracks(rules)  # the landmarks started in this round (ids n_old + track id)
    association = np.full(data.n_obs, -1)
    offsets = data.obs_offsets
    for t in range(data.n_steps):
        lo, hi = offsets[t], offsets[t + 1]
        pose, pose_cov = estimate.poses[t], estimate.pose_covs[t]
        alive = np.r_[np.flatnonzero(survivor == np.arange(n_old)), n_old + np.flatnonzero(tracks.status != 2)]
        alive = alive.astype(int)
        points = np.array(means)[alive] if len(alive) else np.zeros((0, 2))
        near = alive[np.linalg.norm(points - pose[:2], axis=1) <= NEAR * sensor.max_range]
        assigned = np.zeros(0, int)
        if hi > lo:
            zs = data.obs_z[lo:hi]
            cov = _step_covariance(joint, t, pose_cov, near, n_old, covs)
            landmarks = np.array(means)[near] if len(near) else np.zeros((0, 2))
            problem = StepProblem.linearise(sensor, pose, landmarks, cov, zs, r)
            d2 = problem.individual()
            # the map first; what it leaves, this round's tentative landmarks (a tentative landmark, its
            # covariance wide, would otherwise take the sightings of the mapped one it was started beside)
            chosen_all = np.full(hi - lo, -1)
            for stage in (near < n_old, near >= n_old):
                free = chosen_all < 0
                columns = np.flatnonzero(stage & np.any(d2[free] < threshold, axis=0)) if free.any() else []
                if len(columns) == 0:
                    continue
                rows = np.flatnonzero(free)
                sub = problem.subset(columns)
                sub = StepProblem(y=sub.y[rows], h_pose=sub.h_pose[rows], h_landmark=sub.h_landmark[rows],
                                  cov=sub.cov, obs_noise=sub.obs_noise)
                local = d2[np.ix_(rows, columns)]
                chosen = jcbb(sub, gate, local)[0] if strategy == "jcbb" else nearest_neighbour(sub, gate, local)
                chosen = unambiguous(chosen, local, new_threshold)
                paired = chosen >= 0
                chosen_all[rows[paired]] = near[columns[chosen[paired]]]
            association[lo:hi] = chosen_all
            assigned = chosen_all[chosen_all >= 0]
            fresh_tracks = assigned[assigned >= n_old] - n_old
            tracks.seen(fresh_tracks)
            for k in np.flatnonzero(new_landmarks(d2, chosen_all, rules.new_landmark_gate) & ~banned[lo:hi]):
                g_pose, g_z = sensor.inverse_jacobians(pose, zs[k])
                block = g_pose @ pose_cov @ g_pose.T + g_z @ r @ g_z.T
                means.append(sensor.inverse(pose, zs[k]))
                covs.append(0.5 * (block + block.T))
                association[lo + k] = n_old + tracks.start(1)[0]
        # the life cycle of this round's new landmarks: a miss for each expected in view and not seen
        young = near[near >= n_old]
        if len(young):
            in_view = young[expected_in_view(sensor, pose, np.array(means)[young], rules.view_margin)]
            tracks.missed(np.setdiff1d(in_view, assigned) - n_old)
    n_merged = int(np.sum(survivor != np.arange(n_old)))
    # which landmarks the next solve keeps: the old with confirm_after measurements, the confirmed new
    counts = np.bincount(association[association >= 0], minlength=len(means))
    keep = counts >= rules.confirm_after
    keep[n_old:] &= tracks.status == CONFIRMED
    association = np.where(keep[np.maximum(association, 0)], association, -1)
    changes = int(np.sum(association != np.asarray(previous)))
    dropped = ~keep[:n_old] & (survivor == np.arange(n_old))
    previous = np.asarray(previous)
    orphans = (previous >= 0) & dropped[np.maximum(previous, 0)]
    index = np.full(len(means) + 1, -1)  # the last entry answers association == -1
    index[np.flatnonzero(keep)] = np.arange(int(keep.sum()))
    return (index[association], np.array(means)[keep].reshape(-1, 2), changes, int(keep[n_old:].sum()),
            int(dropped.sum()), n_merged, orphans)


def twins(landmarks, landmark_covs, joint, association, obs_step, gate: float, sighting_noise) -> np.ndarray:
    r"""(N,) the landmark each landmark is merged into (itself: none): the **twins**, two landmarks of
    one (a filter that missed a re-sighting starts a second landmark where the first is, and shares
    the later sightings between them). Landmarks :math:`a, b` are twins when hardly a step saw both (at
    most ``TOGETHER`` of the steps that saw the fewer-seen one) and one sighting could not tell them
    apart,

    .. math:: \Delta = m_a - m_b, \quad
        S_\Delta = \Sigma_{aa} + \Sigma_{bb} - \Sigma_{ab} - \Sigma_{ba} + \tfrac12 (R_a + R_b), \quad
        \Delta^\top S_\Delta^{-1} \Delta < \chi^2_2(\alpha),

    with :math:`R_a = \overline{G_z R G_z^\top}` the noise of one sighting of :math:`a` in the plane
    (``sighting_noise`` (N, 2, 2), averaged over its sightings; :math:`\Sigma_{ab} = 0` without the
    joint covariance). Without the :math:`R` terms this is the correspondence test of GraphSLAM (Thrun,
    Burgard and Fox 2005, 11.5), which keeps twins apart once each is fitted to tens of sightings: the
    wrong associations around them hold them a few centimetres apart, many of their tiny
    :math:`\Sigma_\Delta` away. Pairs are merged closest first, each landmark once a round, into the
    one with more measurements."""
    n = len(landmarks)
    survivor = np.arange(n)
    if n < 2:
        return survivor
    covs = np.asarray(landmark_covs, dtype=float)[:n]
    if joint is not None:
        full = joint[2].reshape(n, 2, n, 2).transpose(0, 2, 1, 3)  # (n, n, 2, 2): Sigma_ab
    else:
        full = np.zeros((n, n, 2, 2))
        full[np.arange(n), np.arange(n)] = covs
    diag = full[np.arange(n), np.arange(n)]
    noise = np.asarray(sighting_noise, dtype=float)
    s = diag[:, None] + diag[None, :] - full - np.swapaxes(full, -1, -2) + 0.5 * (noise[:, None] + noise[None, :])
    delta = landmarks[:, None, :] - landmarks[None, :, :]
    det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        d2 = (s[..., 1, 1] * delta[..., 0] ** 2 - 2 * s[..., 0, 1] * delta[..., 0] * delta[..., 1]
              + s[..., 0, 0] * delta[..., 1] ** 2) / det
    association = np.asarray(association)
    seen = association >= 0
    steps = np.zeros((n, int(obs_step.max()) + 1 if len(obs_step) else 1), dtype=bool)
    steps[association[seen], obs_step[seen]] = True
    shared = steps.astype(np.int32) @ steps.T.astype(np.int32)  # steps that saw both
    sightings = np.diag(shared)
    together = shared > TOGETHER * np.minimum(sightings[:, None], sightings[None, :])
    counts = np.bincount(association[seen], minlength=n)
    a, b = np.nonzero(np.triu(np.isfinite(d2) & (det > 0) & (d2 < chi2_threshold(gate, 2)) & ~together, 1))
    merged = np.zeros(n, dtype=bool)
    for k in np.argsort(d2[a, b], kind="stable"):
        i, j = a[k], b[k]
        if merged[i] or merged[j]:
            continue
        keep, drop = (i, j) if counts[i] >= counts[j] else (j, i)
        survivor[drop] = keep
        merged[[i, j]] = True
    return survivor


def sighting_noise(sensor, obs_noise, poses, data: Dataset, association, n: int) -> np.ndarray:
    r"""(n, 2, 2): :math:`G_z R G_z^\top`, the noise of one sighting in the plane, averaged over each
    landmark's sightings (``association``) from ``poses``."""
    association = np.asarray(association)
    seen = np.flatnonzero(association >= 0)
    _, g_z = sensor.inverse_jacobians(poses[data.obs_step[seen]], data.obs_z[seen])
    blocks = g_z @ obs_noise @ np.swapaxes(g_z, -1, -2)
    total = np.zeros((n, 2, 2))
    np.add.at(total, association[seen], blocks)
    counts = np.maximum(np.bincount(association[seen], minlength=n), 1)
    return total / counts[:, None, None]


def joint_covariance(estimate: Estimate, model=None, data: Dataset | None = None):
    r"""``(pose (T, 3, 3), pose_landmark (T, 3, 2N), landmark (2N, 2N))``: the pose marginals and the columns :math:`\Sigma_{x, m}` of the
    estimate's posterior covariance, every pose against every landmark and the map's joint
    covariance, by 2N solves with a factorisation of its information: a Laplace posterior's own, else
    (a variational fit) the Laplace information :math:`J^\top J` of ``model`` and the labelled ``data``
    at the estimate's mean. None when neither is at hand (the step's covariance is then block
    diagonal: the marginals alone).

    The marginals alone overstate what the association needs: the smoothed pose and map share the
    uncertainty of where the whole run lies (the gauge of the start), which cancels in the
    innovation :math:`z - h(s_t, m_j)` only through the cross terms :math:`\Sigma_{s_t m_j}`."""
    factor = getattr(estimate.posterior, "factor", None)
    T, n = estimate.n_steps, estimate.n_landmarks
    if n == 0:
        return None
    if factor is None or not hasattr(factor, "solve"):
        if model is None or data is None:
            return None
        graph = FactorGraph(model.replace(n_landmarks=None), data)
        information = graph.information(graph.pack(estimate.poses, estimate.landmarks))
        factor = SlamStructure(T, n, data.obs_step, data.obs_landmark).factorize(information, method="schur")
    unit = np.zeros((3 * T + 2 * n, 2 * n))
    unit[3 * T + np.arange(2 * n), np.arange(2 * n)] = 1.0
    columns = factor.solve(unit)
    return factor.marginals()[0], columns[: 3 * T].reshape(T, 3, 2 * n), columns[3 * T:]


def _step_covariance(joint, t, pose_cov, near, n_old, covs) -> np.ndarray:
    """The covariance of (pose t, the ``near`` landmarks): the joint blocks of the old landmarks where
    known, the marginals of the rest (this round's new landmarks: their first sighting's)."""
    n = len(near)
    cov = np.zeros((3 + 2 * n, 3 + 2 * n))
    cov[:3, :3] = pose_cov
    for j, landmark in enumerate(near):
        cov[3 + 2 * j: 5 + 2 * j, 3 + 2 * j: 5 + 2 * j] = covs[landmark]
    if joint is not None:
        old = np.flatnonzero(near < n_old)
        rows = (2 * near[old][:, None] + np.arange(2)).ravel()
        at = 3 + (2 * old[:, None] + np.arange(2)).ravel()
        cov[:3, :3], pose_landmark, landmark = joint[0][t], joint[1], joint[2]
        cov[:3, at] = pose_landmark[t][:, rows]
        cov[at, :3] = pose_landmark[t][:, rows].T
        cov[np.ix_(at, at)] = landmark[np.ix_(rows, rows)]
    return 0.5 * (cov + cov.T)


def run_unknown(smoother, data: Dataset, initial=None) -> Estimate:
    """``smoother.run(data, initial)`` with unknown association: :func:`run_reassociating` around a copy
    of ``smoother`` with known association, quiet, with :func:`solve_model`'s model."""
    base.dataset(data, smoother.model, identities=False)
    known = copy.copy(smoother)
    known.association, known.progress, known.model = "known", False, solve_model(smoother)
    return run_reassociating(smoother, lambda part, warm: known.run(part, initial=warm), data, initial)


def run_reassociating(smoother, solve, data: Dataset, initial=None) -> Estimate:
    """The loop of the module docstring for ``smoother`` (its ``model``, ``association``,
    ``association_gate``, ``landmark_life``, ``max_association_rounds``); ``solve(dataset, initial)``
    is its known-association run from an Estimate ``initial`` of that dataset's T and M."""
    model, strategy = smoother.model, smoother.association
    gate, rules = smoother.association_gate, smoother.landmark_life
    start = time.perf_counter()
    association, poses, landmarks = start_association(model, data, initial, strategy)
    first = association.copy()
    # the filter's landmarks that no measurement kept are not unknowns
    used = np.unique(association[association >= 0])
    index = np.full(len(landmarks) + 1, -1)
    index[used] = np.arange(len(used))
    association, landmarks = index[association], np.asarray(landmarks)[used].reshape(-1, 2)
    estimate = solve(labelled(data, association, len(landmarks)), _warm(poses, landmarks))
    changes, n_new, n_dropped, n_merged, converged, cycle = [], 0, 0, 0, False, 0
    banned, seen = np.zeros(data.n_obs, dtype=bool), [association]
    for _ in range(smoother.max_association_rounds):
        association_next, landmarks, changed, new, dropped, merged, orphans = reassociate(
            model, data, estimate, association, strategy, gate, rules, banned)
        changes.append(changed)
        n_new, n_dropped, n_merged = n_new + new, n_dropped + dropped, n_merged + merged
        banned |= orphans
        if changed == 0:
            converged = True
            break
        cycle = next((len(seen) - k for k, old in enumerate(seen) if np.array_equal(old, association_next)), 0)
        if cycle:  # back to the associations of an earlier round: they would repeat
            break
        association = association_next
        seen.append(association)
        estimate = solve(labelled(data, association, len(landmarks)), _warm(estimate.poses, landmarks))
    runtime = time.perf_counter() - start
    reason = (f"associations unchanged after {len(changes)} re-association(s)" if converged else
              f"associations in a cycle of {cycle} rounds after {len(changes)} re-associations" if cycle else
              f"associations still changing after {len(changes)} re-associations (max_association_rounds)")
    info = replace(estimate.info, association=association, association_strategy=strategy,
                   association_rounds=len(changes), association_changes=np.array(changes, dtype=int),
                   association_converged=converged, start_association=first, n_new_landmarks=n_new,
                   n_dropped_landmarks=n_dropped, n_merged_landmarks=n_merged, stop_reason=f"{estimate.info.stop_reason}; {reason}",
                   timings={**estimate.info.timings, "total_s": runtime})
    return replace(estimate, info=info, runtime_s=runtime)


def _warm(poses, landmarks) -> Estimate:
    """A start for ``solve``: the path and map (their covariances are not used)."""
    poses, landmarks = np.asarray(poses, float), np.asarray(landmarks, float).reshape(-1, 2)
    return Estimate(poses=poses, pose_covs=np.broadcast_to(np.eye(3), (len(poses), 3, 3)).copy(),
                    landmarks=landmarks, landmark_covs=np.broadcast_to(np.eye(2), (len(landmarks), 2, 2)).copy(),
                    method="start", kind="filter")
