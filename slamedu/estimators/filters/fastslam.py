r"""FastSLAM: a Rao-Blackwellised particle filter over the path, a small EKF per landmark.

Given the whole path :math:`s_{1:t}`, the landmarks are independent of each
other (each is seen from known poses), so the posterior factorises
(Montemerlo et al., 2002):

.. math::

    p(s_{1:t}, m \mid z_{1:t}, u_{1:t})
    = p(s_{1:t} \mid z_{1:t}, u_{1:t}) \prod_{j=1}^{M} p(m_j \mid s_{1:t}, z_{1:t})

The path is carried by N weighted samples ("particles"); each particle holds,
for each landmark, a 2-D Gaussian :math:`N(\mu_{ij}, P_{ij})` updated by a 2x2
EKF. One step of FastSLAM 1.0, for every particle i at once:

1. **Sample the pose** from the motion model,
   :math:`s_i \sim N(f(s_i, u_t), Q)`.
2. **Update each observed landmark** j with measurement z:
   :math:`\hat z = h(s_i, \mu_{ij})`, :math:`H = \partial h/\partial m`,
   :math:`S = H P_{ij} H^\top + R`, :math:`K = P_{ij} H^\top S^{-1}`,
   :math:`\mu_{ij} \leftarrow \mu_{ij} + K(z - \hat z)`,
   :math:`P_{ij} \leftarrow (I - KH) P_{ij} (I - KH)^\top + K R K^\top`
   (Joseph form: symmetric and positive definite by construction).
3. **Weight** by how well the particle predicted the measurements,
   :math:`\log w_i \mathrel{+}= \sum_j \log N(z_j;\, \hat z_{ij}, S_{ij})`.
4. A landmark seen for the first time is **initialised** from the inverse
   sensor model, :math:`\mu_{ij} = h^{-1}(s_i, z)`,
   :math:`P_{ij} = G_z R G_z^\top`; it does not change the weight.
5. **Resample** when the effective sample size :math:`1/\sum_i w_i^2` falls
   below ``resample_threshold * N``.

FastSLAM 2.0 (``version=2``) replaces step 1 by a proposal that already uses
the step's measurements of known landmarks, linearised at the predicted pose
:math:`\bar s_i = f(s_i, u_t)`:

.. math::

    \Sigma_i^{-1} = Q^{-1} + \sum_j H_{s,j}^\top S_j^{-1} H_{s,j}, \quad
    s_i \sim N\Big(\bar s_i + \Sigma_i \sum_j H_{s,j}^\top S_j^{-1} (z_j - \hat z_j),\ \Sigma_i\Big)

and weights each particle by the predictive likelihood
:math:`N(z;\ \hat z,\ H_s Q H_s^\top + \operatorname{diag}(S_j))`, evaluated
with the matrix determinant lemma and Woodbury's identity so that only 3x3
and 2x2 matrices are inverted.

With ``version=1``, no gate and the defaults' resampling this filter is the textbook's
(:func:`slamedu.textbook.fastslam.fastslam`, particle by particle, measurement by measurement):
from the same seed the two draw the same numbers and agree to 1e-9 (``tests/textbook/test_textbook_fastslam.py``).
Everything is vectorised over particles and over the measurements of a step:
given the pose, measurements of distinct landmarks update independent EKFs.
When one landmark is measured more than once in a step (real sensors do, and
binning a log to fixed steps makes it common) the step is processed in rounds
(``Dataset.obs_repeat``): round r holds the r-th measurement of each landmark,
so within a round the landmarks are distinct; round 0 samples the pose (and
FastSLAM 2.0's proposal uses round 0's measurements), later rounds update the
landmark EKFs and the weights from the same sampled pose, exactly as
processing the measurements one after another would. A landmark first seen
twice in a step is initialised by the first and updated by the second. The
Python loops are over time steps and rounds only.

Optional gating (``gating=``, by default the model's ``gate``: off on the
simulated worlds, 0.999 for recorded runs): a re-sighting is rejected for every
particle when its NIS against the particle mixture's predictive distribution
exceeds the chi-square(2) threshold: with each particle's prediction
:math:`\hat z_i` and :math:`S_i`, the innovation is :math:`z - \sum_i w_i \hat z_i`
and its covariance :math:`\sum_i w_i (S_i + (\hat z_i - \bar z)(\hat z_i - \bar z)^\top)`,
the spread of the particles standing in for the EKF's pose uncertainty. One
decision for all particles keeps their weights comparable. FastSLAM 2.0 gates before its
proposal, at the predicted poses, whose spread still lacks the step's motion noise: there each
:math:`S_i` gets :math:`H_s Q H_s^\top` added (without it the gate rejected half the true
measurements of a sensor much more precise than the motion). Rejections are counted in
``info["n_gated"]``.
"""
from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ...data import Dataset, Estimate
from ...models import SlamModel
from ... import validation
from .. import base
from ..base import FROM_MODEL
from ...validation import choice, positive_int
from ..registry import EstimatorSpec, register
from ..results import ParticleInfo
from ...linalg import batched2x2 as m2
from . import particle_tools
from .particle_tools import RESAMPLING_METHODS
from ..posteriors import ParticlePosterior
from ...association import LifeCycle
from ...association.compatibility import gate_probability
from .fastslam_association import NEW_LANDMARK_GATE, run_associating
from .fastslam_parts import ParticleSet, pose_proposal, wrap_heading as _wrap_heading  # noqa: F401 (public here too)

#: The ``association=`` strategies FastSLAM takes: the dataset's identities, or each particle's own
#: maximum-likelihood association (called ``"nn"``, as nearest neighbour in each particle's map, by the
#: likelihood: :mod:`slamedu.estimators.filters.fastslam_association`).
ASSOCIATIONS = ("known", "nn")


class FastSLAM:
    """FastSLAM 1.0 (or 2.0) with known data association.

    Parameters
    ----------
    model : SlamModel — motion and sensor models and their noise.
    n_particles : N, the number of particles (>= 1).
    resampling : ``"systematic"`` (default), ``"stratified"``, ``"residual"`` or ``"multinomial"``.
    resample_threshold : resample when ESS < ``resample_threshold * N``; in [0, 1]
        (0: never resample, 1: whenever the weights are not all equal).
    version : 1 (sample poses from the motion model) or 2 (proposal that uses
        the step's measurements).
    gating : ``"model"`` (default: ``model.gate``), None (off), a probability in (0, 1) or an
        NIS threshold > 1, as for :class:`~slamedu.EKFSLAM` (see the module docstring).
    proposal_iterations : FastSLAM 2.0 only: how many times the proposal is linearised, first at
        the predicted pose, then at the previous proposal's mean (Gauss-Newton on each particle's
        pose). 1 (default) is Montemerlo et al.'s proposal.
    record_particles_at : step indices whose particle set is kept in ``info`` for figures.
    association : ``"known"`` (default: ``data.obs_landmark``; a dataset without identities is refused)
        or ``"nn"``: each particle associates by maximum likelihood against its own map and keeps its
        own landmarks (:mod:`slamedu.estimators.filters.fastslam_association`; ``gating`` is replaced
        by the association's gate).
    association_gate, landmark_life : with ``association="nn"``: the gate probability (0.99) and the
        life cycle (:class:`slamedu.association.LifeCycle`; when None its defaults with a wider
        new-landmark gate, ``NEW_LANDMARK_GATE`` = 1 - 1e-9, for the loop closures: see
        :mod:`slamedu.estimators.filters.fastslam_association`).
    new_landmark_pose : with ``association="nn"``: ``"cloud"`` (default) asks the new-landmark rule with
        the cloud's spread in the innovation covariance, as the association gate does; ``"particle"`` at
        each particle's own pose (one step's motion noise only): see "Not robust yet" in
        :mod:`slamedu.estimators.filters.fastslam_association` for what each wins and loses.
    cloud_spread : with ``association="nn"``: the spread the gates add, ``"full"`` (default: the predicted
        poses' weighted covariance) or ``"trimmed"`` (of the particles inside its 99 % ellipsoid).
    seed : the only source of randomness; the same seed gives the same numbers.
    progress : show a tqdm progress bar for long runs.

    ``run(data)`` returns an :class:`~slamedu.Estimate` with ``kind="filter"``:
    ``poses[t]`` and ``pose_covs[t]`` are the weighted mean and covariance of
    the particles after step t's measurements (heading averaged on the circle),
    the map is the particle mixture at the last step, its covariance by the law
    of total covariance. Both get :data:`particle_tools.COVARIANCE_FLOOR` on the
    diagonal, so a collapsed particle cloud still reports a positive-definite
    covariance.

    ``info`` keys
    -------------
    ``ess`` (T,) effective sample size after each step's weighting, before resampling;
    ``resampled`` (T,) bool and ``resampling_steps`` (R,) the steps that resampled;
    ``distinct_ancestors`` (T,) how many particles of step t are ancestors of the
    final particles (path degeneracy); ``particle_poses``, ``particle_weights`` and
    ``particle_landmarks``: dicts step -> (N, 3), (N,), (N, M, 2) at
    ``record_particles_at`` (before that step's resampling); ``n_particles``,
    ``resampling``, ``version``, ``seed``; ``gated`` (K,) bool, ``n_gated`` and
    ``gate_threshold`` (NaN without gating); ``n_rounds`` the most rounds one step needed.

    ``Estimate.posterior`` is the particle set after the last step, a
    :class:`~slamedu.estimators.posteriors.ParticlePosterior` (poses, weights, per-particle maps).
    """

    def __init__(self, model: SlamModel, n_particles: int = 100, resampling: str = "systematic",
                 resample_threshold: float = 0.5, version: int = 1, record_particles_at=None,
                 seed: int = 0, gating=FROM_MODEL, proposal_iterations: int = 1, progress: bool = True,
                 association: str = "known", association_gate: float = 0.99, landmark_life: LifeCycle | None = None,
                 new_landmark_pose: str = "cloud", cloud_spread: str = "full"):
        self.model = base.model(model)
        self.association = choice("association", association, ASSOCIATIONS)
        self.association_gate = gate_probability("association_gate", association_gate)
        self.landmark_life = LifeCycle(new_landmark_gate=NEW_LANDMARK_GATE) if landmark_life is None else landmark_life
        if not isinstance(self.landmark_life, LifeCycle):
            raise TypeError(f"landmark_life: expected a slamedu.association.LifeCycle, got {landmark_life!r}")
        self.new_landmark_pose = choice("new_landmark_pose", new_landmark_pose, ("particle", "cloud"))
        self.cloud_spread = choice("cloud_spread", cloud_spread, ("full", "trimmed"))
        self.gating = base.gating_option(gating, self.model)
        self.gate_threshold = base.gate_threshold(self.gating)
        self.n_particles = positive_int("n_particles", n_particles)
        self.resampling = choice("resampling", resampling, RESAMPLING_METHODS)
        particle_tools.load_resampler(self.resampling)  # here, not at the first resampling: a run's time is its own
        try:
            threshold = float(resample_threshold)
        except (TypeError, ValueError):
            raise TypeError(f"resample_threshold: expected a number in [0, 1], got {resample_threshold!r}") from None
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"resample_threshold: must lie in [0, 1] (a fraction of N), got {resample_threshold}")
        self.resample_threshold = threshold
        if isinstance(version, bool) or not isinstance(version, (int, np.integer)):
            raise TypeError(f"version: expected 1 or 2, got {version!r}")
        self.version = int(choice("version", version, (1, 2)))
        self.proposal_iterations = positive_int("proposal_iterations", proposal_iterations)
        self.record_particles_at = validation.steps("record_particles_at", record_particles_at)
        self.seed = validation.seed("seed", seed)
        self.progress = bool(progress)

    def __repr__(self) -> str:
        return (f"FastSLAM(n_particles={self.n_particles}, resampling={self.resampling!r}, "
                f"resample_threshold={self.resample_threshold}, version={self.version}, seed={self.seed}, "
                f"gating={self.gating!r}, proposal_iterations={self.proposal_iterations}"
                + (f", association={self.association!r})" if self.association != "known" else ")"))

    # --- the filter ------------------------------------------------------------------
    def run(self, data: Dataset, initial=None) -> Estimate:
        """Filter ``data`` step by step (see the class docstring); ``initial`` must be None."""
        base.filter_initial(initial, "FastSLAM")
        base.dataset(data, self.model, identities=self.association == "known",
                     who=f"{type(self).__name__}(association='known')")
        for name in ("controls", "obs_z", "start_pose"):
            if not np.all(np.isfinite(getattr(data, name))):
                raise ValueError(f"{name}: the dataset holds NaN or inf (was it modified after construction?)")
        if self.association != "known":
            return run_associating(self, data)
        record = set(validation.resolve_steps("record_particles_at", self.record_particles_at, data.n_steps))

        start = time.perf_counter()
        rng = np.random.default_rng(self.seed)
        n, n_steps = self.n_particles, data.n_steps
        particles = ParticleSet(self.model, n, data.n_landmarks, data.start_pose)
        motion_chol = np.linalg.cholesky(self.model.motion_noise)
        poses, pose_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
        ess = np.empty(n_steps)
        parents = np.tile(np.arange(n, dtype=np.int32), (n_steps, 1))  # identity where no resampling
        resampled = np.zeros(n_steps, dtype=bool)
        recorded = {"particle_poses": {}, "particle_weights": {}, "particle_landmarks": {}}

        gated = np.zeros(data.n_obs, dtype=bool)
        offsets, repeats = data.obs_offsets, data.obs_repeat
        n_rounds = 1
        for t in tqdm(range(n_steps), desc="FastSLAM", delay=0.5, disable=not self.progress):
            lo, hi = offsets[t], offsets[t + 1]
            landmarks, z, rounds = data.obs_landmark[lo:hi], data.obs_z[lo:hi], repeats[lo:hi]
            n_rounds = max(n_rounds, int(rounds.max(initial=0)) + 1)
            log_likelihood = np.zeros(n)
            prior_weights = np.exp(particles.log_weights - particles.log_weights.max())
            prior_weights /= prior_weights.sum()
            for r in range(int(rounds.max(initial=0)) + 1):
                rows = np.flatnonzero(rounds == r)  # one measurement per landmark in a round
                is_new = ~particles.seen[landmarks[rows]]
                known_rows = rows[~is_new]
                if r == 0:
                    predicted = self.model.motion.f(particles.poses, data.controls[t])
                    if self.version == 2 and len(known_rows):
                        # FastSLAM 2.0's proposal needs landmarks already in the map; gate before it, against
                        # the predictive distribution of the predicted poses (the motion noise not yet drawn)
                        known_rows = self._gate(particles, predicted, landmarks, z, known_rows, prior_weights,
                                                gated, lo, motion_noise=self.model.motion_noise)
                    if self.version == 2 and len(known_rows):
                        known, z_known = landmarks[known_rows], z[known_rows]
                        particles.poses, log_likelihood = self._propose_v2(particles, predicted, known, z_known, rng)
                        self._update_landmarks(particles, known, z_known)
                    else:
                        noise = rng.standard_normal((n, 3)) @ motion_chol.T
                        particles.poses = _wrap_heading(predicted + noise)
                        if self.version == 1:
                            known_rows = self._gate(particles, particles.poses, landmarks, z, known_rows,
                                                    prior_weights, gated, lo)
                            log_likelihood = self._update_landmarks(particles, landmarks[known_rows], z[known_rows])
                else:
                    known_rows = self._gate(particles, particles.poses, landmarks, z, known_rows, prior_weights,
                                            gated, lo)
                    log_likelihood = log_likelihood + self._update_landmarks(
                        particles, landmarks[known_rows], z[known_rows])
                self._initialise_landmarks(particles, landmarks[rows[is_new]], z[rows[is_new]])
            particles.log_weights, weights = particle_tools.normalise_log_weights(
                particles.log_weights + log_likelihood)

            poses[t], pose_covs[t] = particle_tools.weighted_pose_stats(particles.poses, weights)
            ess[t] = particle_tools.effective_sample_size(weights)
            if t in record:
                recorded["particle_poses"][t] = particles.poses.copy()
                recorded["particle_weights"][t] = weights.copy()
                recorded["particle_landmarks"][t] = particles.landmark_means.copy()
            if ess[t] < self.resample_threshold * n:
                parents[t] = particle_tools.resample(weights, self.resampling, rng)
                particles.resample(parents[t])
                resampled[t] = True

        landmarks_mean, landmark_covs = self._map_estimate(particles)
        runtime = time.perf_counter() - start
        info = ParticleInfo(
            iterations=data.n_steps, converged=True, stop_reason=f"filtered all {data.n_steps} steps",
            timings={"total_s": runtime}, ess=ess, resampled=resampled, resampling_steps=np.flatnonzero(resampled),
            distinct_ancestors=particle_tools.distinct_ancestors(parents), parents=parents,
            **recorded, n_particles=n, resampling=self.resampling, version=self.version,
            seed=self.seed, gated=gated, n_gated=int(gated.sum()),
            gate_threshold=float("nan") if self.gate_threshold is None else self.gate_threshold,
            n_rounds=n_rounds,
        )
        final_weights = np.exp(particles.log_weights - particles.log_weights.max())
        posterior = ParticlePosterior(poses=particles.poses.copy(), weights=final_weights / final_weights.sum(),
                                      landmarks=particles.landmark_means.copy(),
                                      landmark_covs=particles.landmark_covs.copy())
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks_mean, landmark_covs=landmark_covs,
                        method=f"FastSLAM {self.version}.0 (N={n})", kind="filter",
                        runtime_s=runtime, info=info, posterior=posterior)

    # --- the pieces of one step --------------------------------------------------------
    def _predict_measurements(self, poses, particles, known):
        """Predicted measurements, Jacobians and innovation covariances of landmarks ``known``.

        Shapes: ``z_hat`` (N, K, 2), ``h_pose`` (N, K, 2, 3), ``h_landmark`` (N, K, 2, 2),
        ``innovation_cov`` (N, K, 2, 2), for the N particles and K landmarks.
        """
        sensor = self.model.sensor
        pose = poses[:, None, :]
        means = particles.landmark_means[:, known]
        covs = particles.landmark_covs[:, known]
        z_hat = sensor.h(pose, means)
        h_pose, h_landmark = sensor.jacobians(pose, means)
        innovation_cov = m2.sandwich(h_landmark, covs) + self.model.obs_noise
        return means, covs, z_hat, h_pose, h_landmark, innovation_cov

    def _update_landmarks(self, particles, known, z):
        """The per-landmark EKF updates (steps 2 and 3); returns the log-likelihood (N,)."""
        if len(known) == 0:
            return np.zeros(particles.n_particles)
        means, covs, z_hat, _, h_landmark, innovation_cov = self._predict_measurements(
            particles.poses, particles, known)
        innovation = self.model.sensor.residual(z, z_hat)
        cov_inv, cov_det = m2.inv(innovation_cov)
        gain = m2.matmul(m2.matmul(covs, m2.transpose(h_landmark)), cov_inv)
        i_minus_kh = np.eye(2) - m2.matmul(gain, h_landmark)
        particles.landmark_means[:, known] = means + m2.matvec(gain, innovation)
        particles.landmark_covs[:, known] = (
            m2.sandwich(i_minus_kh, covs) + m2.sandwich(gain, self.model.obs_noise))
        log_likelihood = m2.quadratic_form(innovation, cov_inv) + np.log((2 * np.pi) ** 2 * cov_det)
        return -0.5 * np.sum(log_likelihood, axis=1)

    def _gate(self, particles, poses, landmarks, z, rows, weights, gated, offset, motion_noise=None):
        """The rows (of the step's measurements) that pass the gate; marks the others in ``gated``.

        ``motion_noise`` Q, for poses not yet perturbed (FastSLAM 2.0 gates at the predicted poses,
        before its proposal): each particle's predictive covariance is then
        :math:`H_s Q H_s^\top + S`, as FastSLAM 1.0's sampled poses carry that spread among them.
        """
        if self.gate_threshold is None or len(rows) == 0:
            return rows
        _, _, z_hat, h_pose, _, innovation_cov = self._predict_measurements(poses, particles, landmarks[rows])
        if motion_noise is not None:
            innovation_cov = innovation_cov + h_pose @ motion_noise @ np.swapaxes(h_pose, -1, -2)
        innovation = self.model.sensor.residual(z[rows], z_hat)  # (N, K, 2)
        mean = np.einsum("n,nki->ki", weights, innovation)
        spread = innovation - mean
        total = (np.einsum("n,nkij->kij", weights, innovation_cov)
                 + np.einsum("n,nki,nkj->kij", weights, spread, spread))
        total_inv, _ = m2.inv(total)
        nis = m2.quadratic_form(mean, total_inv)  # (K,): against the mixture's predictive moments
        reject = nis > self.gate_threshold
        gated[offset + rows[reject]] = True
        return rows[~reject]

    def _initialise_landmarks(self, particles, new, z):
        """Step 4: landmarks seen for the first time, from the inverse sensor model."""
        if len(new) == 0:
            return
        sensor = self.model.sensor
        pose = particles.poses[:, None, :]
        particles.landmark_means[:, new] = sensor.inverse(pose, z[None])
        _, g_z = sensor.inverse_jacobians(pose, z[None])
        particles.landmark_covs[:, new] = m2.sandwich(g_z, self.model.obs_noise)
        particles.seen[new] = True

    def _propose_v2(self, particles, predicted, known, z, rng):
        """FastSLAM 2.0's step 1: ``(sampled poses (N, 3), log-likelihood (N,))``.

        With ``proposal_iterations`` > 1 the measurement model is relinearised at the proposal's
        mean and the proposal formed again (Gauss-Newton on each particle's pose, as the iterated
        EKF does): at a linearisation point :math:`s^k` the linearised model is
        :math:`z \approx h(s^k) + H_s (s - s^k)`, so the innovation measured from the predicted
        pose is :math:`\nu = z - h(s^k) + H_s (s^k - \bar s)`. One iteration is the textbook's.
        """
        point = predicted
        for _ in range(self.proposal_iterations):
            _, _, z_hat, h_pose, _, innovation_cov = self._predict_measurements(point, particles, known)
            innovation = self.model.sensor.residual(z, z_hat)
            if point is not predicted:
                innovation = innovation + np.einsum("nkij,nj->nki", h_pose,
                                                    self.model.motion.residual(point, predicted))
            mean, cov, log_likelihood = pose_proposal(predicted, h_pose, innovation, innovation_cov,
                                                      self.model.motion_noise)
            point = _wrap_heading(mean.copy())
        noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.standard_normal(predicted.shape))
        return _wrap_heading(mean + noise), log_likelihood

    def _map_estimate(self, particles):
        """The weighted mixture of every particle's map; unseen landmarks keep the prior exactly."""
        _, weights = particle_tools.normalise_log_weights(particles.log_weights)
        means, covs = particle_tools.mixture_stats(particles.landmark_means, particles.landmark_covs, weights)
        unseen = ~particles.seen
        means[unseen] = self.model.landmark_prior_mean
        covs[unseen] = self.model.landmark_prior_std**2 * np.eye(2)
        return means, covs


register(EstimatorSpec(
    name="fastslam", kind="filter", label="FastSLAM", color="tab:orange", order=20, public_name="FastSLAM",
    theory="theory/fastslam.md", associations=ASSOCIATIONS,
    summary="FastSLAM (2.0 by default): particles over the path, a small EKF per landmark per particle",
    build=lambda model, options: FastSLAM(model, n_particles=options.n_particles, version=options.fastslam_version,
                                          seed=options.seed, progress=options.progress,
                                          association=options.association),
))
