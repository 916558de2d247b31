r"""FastSLAM with unknown data association: every particle decides who is who in its own map.

:class:`~slamedu.FastSLAM` with ``association="nn"`` runs :func:`run_associating`. Each particle is
a path *and* an association hypothesis (Montemerlo et al. 2002, 2003): it associates each
measurement against its own landmarks, starts its own new ones and deletes its own tentative ones,
and the weights and resampling keep the hypotheses that explain the data. A wrong association
that one EKF cannot take back is, here, one particle's, and dies with it. The strategy is called
``"nn"`` (a :data:`slamedu.association.STRATEGIES` name, so that ``compare(association="nn")``
runs it beside EKF-SLAM's nearest neighbour): it is nearest neighbour in each particle's map with
the predictive likelihood as the distance, i.e. per-particle **maximum likelihood**.

Each particle i holds landmark slots (means, 2x2 covariances, a status, sightings, misses and a
track id; the slots grow by doubling, a deleted landmark frees its slot). One step, for every
particle at once (Python loops over the steps and over the k measurements of a step only):

1. **Pose**: both versions associate at the predicted pose :math:`\bar s_i = f(s_i, u)`, with the
   step's motion noise and the particle cloud's spread in the innovation covariance,
   :math:`S_{ij} = H_m P_{ij} H_m^\top + H_s (Q + \Sigma) H_s^\top + R`, :math:`\Sigma` the weighted
   covariance of the predicted poses (as the known-association gate uses the particles' spread for
   the pose uncertainty: without it a particle's gate holds only one step of motion noise).
   FastSLAM 1.0 then samples :math:`s_i \sim N(\bar s_i, Q)`, FastSLAM 2.0 from its proposal.
2. **Likelihoods** of every measurement a against every landmark j of the particle:
   :math:`D^2_{aj} = y_{aj}^\top S_{ij}^{-1} y_{aj}` and
   :math:`\ell_{aj} = \log N(y_{aj}; 0, S_{ij}) = -\tfrac12 (D^2_{aj} + \log|2\pi S_{ij}|)`.
3. **Maximum likelihood**, greedy: among the individually compatible pairings
   (:math:`D^2 < \chi^2_2(\alpha)`, the gate of :mod:`slamedu.association.compatibility`) the most
   likely is taken, its measurement and landmark removed, and so on (a landmark takes at most one
   measurement of a step). A measurement left over starts a new landmark by the shared rule
   (:func:`slamedu.association.new_landmarks`: far from every landmark of the particle that took
   no measurement this step, :math:`\min_j D^2_{aj} \ge \chi^2_2(\alpha_{\text{new}})`: a landmark
   paired with another measurement cannot be this one, and without that a landmark closer than a
   gate to a mapped one would never be started); between the two gates it is ambiguous and unused.
4. **Weight**: :math:`\log w_i \mathrel{+}= \sum_{\text{associated}} \ell_{aj} + n_i \log p_0`, where
   :math:`\ell_{aj}` is now the likelihood at the sampled pose (without :math:`Q + \Sigma`),
   :math:`n_i` counts the particle's unassociated measurements (new or ambiguous) and
   :math:`p_0 = N(y; 0, R)` at :math:`y^\top R^{-1} y = \chi^2_2(\alpha_{\text{new}})` is the
   **new-landmark likelihood**: the likelihood of a measurement on the new-landmark gate of a landmark
   known exactly. A particle that calls a measurement new is weighted as if it had explained it that
   well, so associating wins when its likelihood is above :math:`p_0` (Montemerlo's threshold,
   written as the gate).
   FastSLAM 2.0 weights the associated measurements by its proposal's predictive likelihood
   (:func:`~slamedu.estimators.filters.fastslam_parts.pose_proposal`, the pairings a particle
   did not make masked out) and samples its pose from that proposal.
5. **Update** each associated landmark's EKF at the sampled pose (as with known association);
   start the new ones from the inverse sensor model, tentative.
6. **Life cycle** (:class:`slamedu.association.LifeCycle`, per particle): a sighting for each
   associated landmark (confirmed after ``confirm_after``); a miss for each landmark expected in
   view (:func:`slamedu.association.expected_in_view`, at the updated pose) that took no
   measurement; a tentative landmark out of chances is deleted.
7. **Resample** as with known association: the maps, life cycles and decisions go with the copies.

**The estimate**: ``poses[t]`` is the particles' weighted mean after step t, as with known
association; the map is the **best particle's** (the highest weight after the last step): its
confirmed landmarks in the order it started them, with its own covariances (conditional on its
path: tighter than the particle mixture's). Particles' maps are not averaged: their landmarks need
not correspond. ``info["association"]`` (K,) is what the best particle's ancestors decided for each
measurement (its lineage, traced back through the resampling), as an index into that map.
``info["n_hypotheses"]`` (K,) counts the distinct decisions the particles made for each measurement
(a landmark named by its track id, which copies inherit, or none): 1 where they agree, more where
the particles hold different hypotheses about it (a lower bound: two particles' fresh track ids
can coincide). ``record_particles_at`` keeps ``particle_landmarks`` (N, C, 2) with NaN in free slots,
``particle_tracks`` (N, C) the track id in each slot (-1: free), and what each particle did with each of
the step's k measurements: ``particle_decisions`` (N, k) the track id it gave the measurement (-1: none,
left unused) and ``particle_started`` (N, k) whether that track is a landmark the measurement started.
With ``parents`` (T, N), the particle of step t-1 each particle of step t copies, they tell each
hypothesis's history (lesson 10 follows one disagreement to its end).
``Estimate.posterior`` is None (the particles' maps differ in size).

**Loop closures, and the wide new-landmark gate.** Each particle's gate is as wide as *its*
uncertainty: its landmark covariances are conditioned on its own path, and :math:`\Sigma` is the
spread of a cloud that resampling keeps narrow. At a loop closure the drift of a particle's path can
be metres, and the returning measurements fall far outside the gates of the landmarks it mapped a
lap before. With EKF-SLAM's new-landmark gate (:math:`\alpha_{\text{new}}` = 0.999,
:math:`\chi^2_2` = 13.8) such a particle starts twins of them, and since :math:`p_0` is then not much
below a poor association's likelihood, the particles that start twins are not weighted down enough:
on ``benchmarks/association.py``'s 1000-step circuit (0.05 m and 0.01 rad of motion noise a step,
a loop every 64 steps, pD = 0.9, 0.5 clutter a step) FastSLAM 2.0 with N = 100 kept 54 to 61
spurious landmarks for two of four filter seeds (ATE 1.9 and 5.2 times the known-association
run's). FastSLAM's default is therefore :data:`NEW_LANDMARK_GATE` = 1 - 1e-9 (:math:`\chi^2_2` = 41.4):
a measurement that far from one of the particle's landmarks but not inside its gate is left unused,
and :math:`p_0` (at that gate) is small, so the particles that cannot explain the returning
measurements lose their weight to those whose path closes the loop. On the same circuit and the
same four seeds: precision 99.5 % and recall 99.0 % or more, at most one spurious landmark, and
the ATE 0.46 to 1.19 times the known-association run's. FastSLAM 1.0 with N = 100 does not close
these loops, with either gate (seed 0: precision 20 % with the default, 88 % with 0.999; ATE 25 and
3.2 times the known run's). EKF-SLAM's joint covariance carries the drift into its gate instead.

**Not robust yet.** On the 300-step circuit (``benchmarks/association.py --quick``: another world
draw) FastSLAM 2.0 with N = 100 fails for the same four filter seeds (precision 31 to 69 %, ATE 1.9
to 3.3 times the known run's; ``benchmarks/association.py --only-fastslam --fastslam-steps 300``). The cause, traced particle by particle (seed 0, steps 29-33): the
cloud is bimodal there (a tenth of the particles 4-5 m off, with known association too), so
:math:`\Sigma` is metres wide, and with it in :math:`S` a real landmark first seen 1-2 m from one
the particle has mapped falls inside the wide ambiguous band (:math:`9.2 \le D^2 < 41.4`): the
particles near the true pose leave it unused, never map it, and pay :math:`\log p_0` (about -16
nats) at each of its sightings, while the particles 5 m off, to whom it is far from everything,
start it and explain it from then on; by step 33 they hold all the weight and the run never
recovers. Asking the new-landmark rule at the particle's own pose (``new_landmark_pose="particle"``:
:math:`S` with one step's :math:`Q` instead of :math:`Q + \Sigma`; the association gate keeps
:math:`\Sigma`) repairs that draw for filter seed 0 (ATE 0.91 times the known run's, precision
96 %) and seed 3 in part (1.44x), not seeds 1 and 2 (1.27x, 3.0x); but on the 1000-step circuit
it starts twins at loop closures for seeds 2 and 3. The spread itself can be made robust to the far
minority (``cloud_spread="trimmed"``: the covariance of the particles inside the full one's 99 %
ellipsoid). ATE over the known-association run's, filter seeds 0 / 1 / 2 / 3, N = 100:

=================================  ===========================  ===========================
rule                               300-step draw (``--quick``)  1000-step circuit
=================================  ===========================  ===========================
``"cloud"``, ``"full"`` (default)  2.88 / 1.92 / 3.00 / 3.26    0.65 / 0.46 / 0.91 / 1.19
``"particle"``, ``"full"``         0.91 / 1.27 / 3.00 / 1.44    0.83 / 0.86 / 11.4 / 8.5
``"cloud"``, ``"trimmed"``         2.25 / 0.71 / 2.23 / 4.93    0.63 / 0.75 / 7.53 / 1.22
``"particle"``, ``"trimmed"``      0.74 / 1.25 / 1.51 / 1.67    0.83 / 1.94 / 4.02 / 1.34
=================================  ===========================  ===========================

No rule wins both (also tried: the own-pose rule unless most of the cloud's weight re-sights the
measurement: 0.91 / 1.27 / 3.00 / 1.90 on the short draw, 13.1x and 8.5x on the long one's seeds 2
and 3; a new-landmark likelihood :math:`p_0` of the uniform density over the field of view instead
of the gate's: 2.83 / 2.25 / 5.48 / 3.86 on the short draw), so the default stays: the particles need the spread to re-find a mapped landmark
after drift, and must not have it when deciding that a measurement is new; a rule that tells the two
apart is not found yet. With 100 particles both circuits sit near the edge (the known-association
run's own cloud is 4 m wide at step 26 of the short draw), and which mode survives decides the run.
"""
from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ...association import chi2_threshold, expected_in_view, new_landmarks
from ...association.lifecycle import CONFIRMED, TENTATIVE
from ... import validation
from ...data import Estimate
from ...linalg import batched2x2 as m2
from ..results import ParticleInfo
from . import particle_tools
from .fastslam_parts import FREE, ParticleMaps, pose_proposal, wrap_heading

#: FastSLAM's default new-landmark gate probability (``chi2_2`` = 41.4, against EKF-SLAM's 0.999, 13.8):
#: see "Where it fails" in the module docstring.
NEW_LANDMARK_GATE = 1 - 1e-9
def _ml_assignment(d2, loglik, threshold) -> np.ndarray:
    """(N, k): each particle's greedy maximum-likelihood assignment (slot or -1) among the pairings
    with ``d2`` (N, k, C) below ``threshold``, most likely first, each slot at most once."""
    n, k, c = d2.shape
    assignment = np.full((n, k), -1)
    if c == 0:
        return assignment
    score = np.where(d2 < threshold, loglik, -np.inf)
    for _ in range(k):
        best = score.reshape(n, -1).argmax(axis=1)
        rows = np.flatnonzero(np.isfinite(score.reshape(n, -1)[np.arange(n), best]))
        if len(rows) == 0:
            break
        i, j = np.divmod(best[rows], c)
        assignment[rows, i] = j
        score[rows, i, :] = -np.inf
        score[rows, :, j] = -np.inf
    return assignment


def run_associating(fs, data) -> Estimate:
    """Filter ``data`` with each particle's own association (module docstring); ``fs`` a FastSLAM."""
    if fs.proposal_iterations != 1:
        raise ValueError("proposal_iterations: > 1 is for known association only; with association='nn' "
                         "FastSLAM 2.0 linearises its proposal once")
    model, rules = fs.model, fs.landmark_life
    motion, sensor, q, r = model.motion, model.sensor, model.motion_noise, model.obs_noise
    threshold = chi2_threshold(fs.association_gate, 2)
    log_p0 = -0.5 * (chi2_threshold(rules.new_landmark_gate, 2) + np.log((2 * np.pi) ** 2 * np.linalg.det(r)))
    start = time.perf_counter()
    rng = np.random.default_rng(fs.seed)
    n, n_steps, n_obs = fs.n_particles, data.n_steps, data.n_obs
    everyone = np.arange(n)
    poses_p = np.tile(np.asarray(data.start_pose, float), (n, 1))
    log_weights = np.full(n, -np.log(n))
    maps = ParticleMaps(n)
    motion_chol = np.linalg.cholesky(q)
    record = set(validation.resolve_steps("record_particles_at", fs.record_particles_at, n_steps))
    recorded = {"particle_poses": {}, "particle_weights": {}, "particle_landmarks": {}, "particle_tracks": {},
                "particle_decisions": {}, "particle_started": {}}
    poses, pose_covs, ess = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3)), np.empty(n_steps)
    parents = np.tile(np.arange(n, dtype=np.int32), (n_steps, 1))
    resampled = np.zeros(n_steps, dtype=bool)
    decisions = np.full((n, n_obs), -1)  # the track id each particle (before resampling) gave each measurement
    n_hypotheses = np.ones(n_obs, dtype=int)
    deleted = np.zeros(n, dtype=int)
    offsets = data.obs_offsets

    for t in tqdm(range(n_steps), desc="FastSLAM (nn)", delay=0.5, disable=not fs.progress):
        lo, hi = offsets[t], offsets[t + 1]
        z = data.obs_z[lo:hi]
        k = hi - lo
        predicted = motion.f(poses_p, data.controls[t])
        point = predicted
        log_likelihood = np.zeros(n)
        existing = maps.status != FREE
        if k:
            # 2. every measurement against every landmark of every particle: (N, k, C)
            z_hat = sensor.h(point[:, None, :], maps.means)
            h_pose, h_landmark = sensor.jacobians(point[:, None, :], maps.means)
            s_landmark = m2.sandwich(h_landmark, maps.covs) + r
            _, weights_now = particle_tools.normalise_log_weights(log_weights)
            spread = q + (particle_tools.weighted_pose_stats(predicted, weights_now)[1] if fs.cloud_spread == "full"
                          else particle_tools.trimmed_pose_cov(predicted, weights_now))
            s = s_landmark + h_pose @ spread @ np.swapaxes(h_pose, -1, -2)
            s_inv, s_det = m2.inv(s)
            y = sensor.residual(z[None, :, None, :], z_hat[:, None])
            d2 = np.where(existing[:, None, :], m2.quadratic_form(y, s_inv[:, None]), np.inf)
            loglik = -0.5 * (d2 + np.log((2 * np.pi) ** 2 * s_det)[:, None, :])
            # 3. maximum likelihood per particle, then the new-landmark rule
            assignment = _ml_assignment(d2, loglik, threshold)
            paired = assignment >= 0
            slot = np.where(paired, assignment, 0)
            # a landmark paired this step cannot be another of its measurements: the new-landmark rule asks
            # only about the landmarks left free (two landmarks closer than a gate would otherwise never
            # both be mapped: the second is always "ambiguous" beside the first)
            taken = np.zeros(existing.shape, dtype=bool)
            taken[np.broadcast_to(everyone[:, None], (n, k))[paired], slot[paired]] = True
            if fs.new_landmark_pose == "particle":  # the new-landmark rule at the particle's own pose
                s_own_inv, _ = m2.inv(s_landmark + h_pose @ q @ np.swapaxes(h_pose, -1, -2))
                d2_own = np.where(existing[:, None, :], m2.quadratic_form(y, s_own_inv[:, None]), np.inf)
            else:
                d2_own = d2
            free_d2 = np.where(taken[:, None, :], np.inf, d2_own)
            fresh = new_landmarks(free_d2.reshape(n * k, -1), assignment.reshape(-1),
                                  rules.new_landmark_gate).reshape(n, k)
            rows = everyone[:, None]
            measured = np.broadcast_to(np.arange(k), (n, k))
            # 4. weights (and FastSLAM 2.0's proposal)
            log_likelihood = np.sum(~paired, axis=1) * log_p0
            if fs.version == 2:
                mask = paired[..., None]
                innovation = np.where(mask, y[rows, measured, slot], 0.0)
                hs = np.where(mask[..., None], h_pose[rows, slot], 0.0)
                cov = np.where(mask[..., None], s_landmark[rows, slot], np.eye(2) / (2 * np.pi))  # masked: 0 terms
                mean, pose_cov, proposal_ll = pose_proposal(predicted, hs, innovation, cov, q)
                noise = np.einsum("nij,nj->ni", np.linalg.cholesky(pose_cov), rng.standard_normal((n, 3)))
                poses_p = wrap_heading(mean + noise)
                log_likelihood = log_likelihood + proposal_ll
            # 5. the associated landmarks' EKFs at the sampled pose, then the new landmarks
            if fs.version == 1:
                poses_p = wrap_heading(predicted + rng.standard_normal((n, 3)) @ motion_chol.T)
            measured_ll = _update(maps, poses_p, paired, slot, z, sensor, r)
            if fs.version == 1:
                log_likelihood = log_likelihood + measured_ll
            decision = np.where(paired, maps.track[rows, slot], -1)
            np.add.at(maps.hits, (np.broadcast_to(rows, (n, k))[paired], slot[paired]), 1)
            promote = (maps.status == TENTATIVE) & (maps.hits >= rules.confirm_after)
            maps.status[promote] = CONFIRMED
            if fresh.any():
                decision = np.where(fresh, _start(maps, poses_p, fresh, z, sensor, r, rules), decision)
            decisions[:, lo:hi] = decision
            ordered = np.sort(decision, axis=0)
            n_hypotheses[lo:hi] = 1 + np.sum(np.diff(ordered, axis=0) != 0, axis=0)
        else:
            poses_p = wrap_heading(predicted + rng.standard_normal((n, 3)) @ motion_chol.T)
            paired = fresh = np.zeros((n, 0), bool)
            slot = decision = np.zeros((n, 0), int)
        # 6. a miss for each (pre-existing) landmark expected in view that took no measurement
        c = maps.status.shape[1]
        existing = np.pad(existing, ((0, 0), (0, c - existing.shape[1])))
        in_view = existing & expected_in_view(sensor, np.repeat(poses_p, c, axis=0), maps.means.reshape(-1, 2),
                                              rules.view_margin).reshape(n, c)
        took = np.zeros((n, c), dtype=bool)
        took[np.broadcast_to(everyone[:, None], paired.shape)[paired], slot[paired]] = True
        missed = in_view & ~took
        maps.misses[missed] += 1
        gone = missed & (maps.status == TENTATIVE) & (maps.misses >= rules.delete_after_misses)
        if gone.any():
            deleted += gone.sum(axis=1)
            maps.free(*np.nonzero(gone))
        if not np.all(np.isfinite(poses_p)):
            raise FloatingPointError(f"FastSLAM (association='nn') diverged at step {t} (non-finite pose); "
                                     "check the model's noise (motion_noise, obs_noise) against the data")

        log_weights, weights = particle_tools.normalise_log_weights(log_weights + log_likelihood)
        poses[t], pose_covs[t] = particle_tools.weighted_pose_stats(poses_p, weights)
        ess[t] = particle_tools.effective_sample_size(weights)
        if t in record:
            recorded["particle_poses"][t] = poses_p.copy()
            recorded["particle_weights"][t] = weights.copy()
            recorded["particle_landmarks"][t] = np.where((maps.status != FREE)[..., None], maps.means, np.nan)
            recorded["particle_tracks"][t] = maps.track.copy()
            recorded["particle_decisions"][t], recorded["particle_started"][t] = decision.copy(), fresh.copy()
        if ess[t] < fs.resample_threshold * n:
            parents[t] = particle_tools.resample(weights, fs.resampling, rng)
            poses_p = poses_p[parents[t]]
            maps.resample(parents[t])
            deleted = deleted[parents[t]]
            log_weights = np.full(n, -np.log(n))
            resampled[t] = True

    best = int(np.argmax(log_weights))
    association, lineage = np.full(n_obs, -1), best
    for t in range(n_steps - 1, -1, -1):  # the best particle's ancestors' decisions, step by step
        lineage = parents[t][lineage]
        association[offsets[t]: offsets[t + 1]] = decisions[lineage, offsets[t]: offsets[t + 1]]
    confirmed = np.flatnonzero(maps.status[best] == CONFIRMED)
    confirmed = confirmed[np.argsort(maps.track[best, confirmed])]
    index_of = np.full(int(maps.next_track[best]) + 1, -1)  # the last entry answers -1
    index_of[maps.track[best, confirmed]] = np.arange(len(confirmed))
    runtime = time.perf_counter() - start
    info = ParticleInfo(
        iterations=n_steps, converged=True, stop_reason=f"filtered all {n_steps} steps",
        timings={"total_s": runtime}, ess=ess, resampled=resampled, resampling_steps=np.flatnonzero(resampled),
        distinct_ancestors=particle_tools.distinct_ancestors(parents), parents=parents,
        **{key: value for key, value in recorded.items() if value}, n_particles=n, resampling=fs.resampling,
        version=fs.version, seed=fs.seed, gated=np.zeros(n_obs, dtype=bool), n_gated=0, gate_threshold=threshold,
        n_rounds=1, association=index_of[association], association_strategy=fs.association,
        n_started=int(maps.next_track[best]), n_deleted=int(deleted[best]),
        n_tentative=int(np.sum(maps.status[best] == TENTATIVE)), n_hypotheses=n_hypotheses,
        n_landmarks_particles=np.sum(maps.status == CONFIRMED, axis=1),
    )
    return Estimate(poses=poses, pose_covs=pose_covs, landmarks=maps.means[best, confirmed].copy(),
                    landmark_covs=maps.covs[best, confirmed].copy(), method=f"FastSLAM {fs.version}.0 (N={n})",
                    kind="filter", runtime_s=runtime, info=info)


def _update(maps, poses, paired, slot, z, sensor, r) -> np.ndarray:
    """Step 5: each particle's associated landmarks (``slot`` where ``paired``, both (N, k)), by their 2x2
    EKFs at ``poses`` (N, 3), Joseph form; (N,) the log-likelihood of its associated measurements there."""
    log_likelihood = np.zeros(len(poses))
    if not paired.any():
        return log_likelihood
    who, which = np.nonzero(paired)
    slots = slot[who, which]
    means, covs = maps.means[who, slots], maps.covs[who, slots]
    z_hat = sensor.h(poses[who], means)
    _, h_landmark = sensor.jacobians(poses[who], means)
    cov_inv, cov_det = m2.inv(m2.sandwich(h_landmark, covs) + r)
    innovation = sensor.residual(z[which], z_hat)
    gain = m2.matmul(m2.matmul(covs, m2.transpose(h_landmark)), cov_inv)
    i_minus_kh = np.eye(2) - m2.matmul(gain, h_landmark)
    maps.means[who, slots] = means + m2.matvec(gain, innovation)
    maps.covs[who, slots] = m2.sandwich(i_minus_kh, covs) + m2.sandwich(gain, r)
    np.add.at(log_likelihood, who, -0.5 * (m2.quadratic_form(innovation, cov_inv) + np.log((2 * np.pi) ** 2 * cov_det)))
    return log_likelihood


def _start(maps, poses, fresh, z, sensor, r, rules) -> np.ndarray:
    """Step 5's new landmarks (``fresh`` (N, k)) in each particle's free slots; (N, k) their track ids."""
    maps.ensure_free(fresh.sum(axis=1))
    who, which = np.nonzero(fresh)
    rank = (np.cumsum(fresh, axis=1) - 1)[who, which]
    free_first = np.argsort(maps.status != FREE, axis=1, kind="stable")
    slots = free_first[who, rank]
    maps.means[who, slots] = sensor.inverse(poses[who], z[which])
    _, g_z = sensor.inverse_jacobians(poses[who], z[which])
    maps.covs[who, slots] = m2.sandwich(g_z, r)
    maps.status[who, slots] = CONFIRMED if rules.confirm_after <= 1 else TENTATIVE
    maps.hits[who, slots], maps.misses[who, slots] = 1, 0
    ids = np.full(fresh.shape, -1)
    ids[who, which] = maps.next_track[who] + rank
    maps.track[who, slots] = ids[who, which]
    maps.next_track += fresh.sum(axis=1)
    return ids
