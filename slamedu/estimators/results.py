"""What a run reports beyond its estimate: ``Estimate.info``, one typed record per family.

Every record has the same four fields, with the same types in every estimator:

- ``iterations`` (int): the filters, the steps filtered; the iterative smoothers, their iterations
  (the fixed-lag smoother, its Gauss-Newton steps summed over the run);
- ``converged`` (bool): True only when the estimator's optimality test passed (a filter, which
  iterates nothing, reports True once every step is filtered; the fixed-lag smoother, when every
  step's window converged);
- ``stop_reason`` (str): what passed, or what is left;
- ``timings`` (dict of str to seconds): where the time went (``"total_s"`` always).

and then the family's own fields, documented on each record below. A record reads like the dict it
replaces (``info["elbo"]``, ``info.get("map_at")``, ``"x" in info``, ``dict(info)``): a field that
was not recorded (None) is not a key, and ``info["optimise_s"]`` reads ``timings["optimise_s"]``
(the keys are the fields; the timings are one of them).
:meth:`Estimate.save <slamedu.Estimate.save>` writes the keys; a loaded estimate's ``info`` is a
plain dict with the same keys.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np


@dataclass(eq=False)
class RunInfo(Mapping):
    """The fields every estimator reports (module docstring)."""

    iterations: int
    converged: bool
    stop_reason: str
    timings: dict = field(default_factory=dict)

    def __post_init__(self):
        self.iterations = int(self.iterations)
        self.converged = bool(self.converged)
        self.stop_reason = str(self.stop_reason)
        self.timings = {str(k): float(v) for k, v in self.timings.items()}

    # --- read like a dict -----------------------------------------------------------------
    def _names(self):
        return [f.name for f in fields(self) if getattr(self, f.name) is not None]

    def __getitem__(self, key):
        if isinstance(key, str):
            if key in self._names():
                return getattr(self, key)
            if key in self.timings:
                return self.timings[key]
        raise KeyError(key)

    def __iter__(self):
        return iter(self._names())

    def __len__(self):
        return len(self._names())

    def __repr__(self) -> str:
        shown = ", ".join(f"{name}={_short(getattr(self, name))}" for name in self._names())
        return f"{type(self).__name__}({shown})"


def _short(value) -> str:
    if isinstance(value, np.ndarray):
        return f"array{value.shape}"
    if isinstance(value, dict):
        return f"dict({len(value)})"
    return repr(value)


@dataclass(eq=False, repr=False)
class FilterInfo(RunInfo):
    """EKF-SLAM and the iterated EKF.

    ``nis`` (K,): NIS of each measurement in dataset order (NaN for first sightings, which place a
    landmark rather than update it); ``gated`` (K,) bool: rejected by the gate; ``n_updates``,
    ``n_initialised``, ``n_gated``: counts; ``gate_threshold`` (NaN without gating);
    ``step_times_s`` (T,): wall time of each step; ``map_at``, ``map_covs_at``, ``state_cov_at``
    (only with ``record_map_at``): dicts step -> (M, 2) means, (M, 2, 2) covariances and the joint
    covariance after that step; ``update_iterations``, ``update_halvings`` (iterated EKF): the
    Gauss-Newton iterations of every update, in order, and how often each halved a step.
    With unknown association (``association="nn"`` or ``"jcbb"``,
    :mod:`slamedu.estimators.filters.ekf_association`): ``association`` (K,) each measurement's
    landmark in the estimate's map (-1: none), ``association_strategy``, ``n_started``,
    ``n_deleted``, ``n_tentative`` (landmarks started, deleted, tentative at the end),
    ``n_merged`` (twins merged, with ``merge_gate``) and ``jcbb_nodes`` (T,) the branch-and-bound
    nodes of each step (JCBB).
    """

    nis: np.ndarray = None
    gated: np.ndarray = None
    n_updates: int = 0
    n_initialised: int = 0
    n_gated: int = 0
    gate_threshold: float = float("nan")
    step_times_s: np.ndarray = None
    map_at: dict = None
    map_covs_at: dict = None
    state_cov_at: dict = None
    update_iterations: np.ndarray = None
    update_halvings: np.ndarray = None
    association: np.ndarray = None
    association_strategy: str = None
    n_started: int = None
    n_deleted: int = None
    n_tentative: int = None
    n_merged: int = None
    jcbb_nodes: np.ndarray = None


@dataclass(eq=False, repr=False)
class ParticleInfo(RunInfo):
    """FastSLAM.

    ``ess`` (T,): effective sample size after each step's weighting, before resampling;
    ``resampled`` (T,) bool and ``resampling_steps`` (R,); ``distinct_ancestors`` (T,): how many
    particles of step t are ancestors of the final particles (path degeneracy); ``parents`` (T, N): the
    particle before step t's resampling that each particle after it copies (``arange(N)`` where the
    step did not resample), so particle i of step t + 1 descends from particle ``parents[t, i]`` of step t;
    ``particle_poses``, ``particle_weights``, ``particle_landmarks``: dicts step -> (N, 3), (N,),
    (N, M, 2) at ``record_particles_at``; ``n_particles``, ``resampling``, ``version``, ``seed``;
    ``gated`` (K,) bool, ``n_gated``, ``gate_threshold`` (NaN without gating); ``n_rounds``: the
    most rounds one step needed. With unknown association (``association="nn"``,
    :mod:`slamedu.estimators.filters.fastslam_association`): ``association`` (K,) each measurement's
    landmark in the estimate's map (the best particle's; -1: none), ``association_strategy``,
    ``n_started``, ``n_deleted``, ``n_tentative`` (the best particle's landmarks started, deleted,
    tentative at the end), ``n_hypotheses`` (K,) in how many distinct ways the particles decided
    each measurement, ``n_landmarks_particles`` (N,) each final particle's confirmed landmarks, and at
    ``record_particles_at`` the dicts step -> ``particle_tracks`` (N, C) each slot's track id (-1: free),
    ``particle_decisions`` (N, k) the track id each particle gave each of the step's measurements (-1:
    none) and ``particle_started`` (N, k) bool, the measurement started that track.
    """

    ess: np.ndarray = None
    resampled: np.ndarray = None
    resampling_steps: np.ndarray = None
    distinct_ancestors: np.ndarray = None
    parents: np.ndarray = None
    particle_poses: dict = None
    particle_weights: dict = None
    particle_landmarks: dict = None
    n_particles: int = 0
    resampling: str = ""
    version: int = 0
    seed: int = 0
    gated: np.ndarray = None
    n_gated: int = 0
    gate_threshold: float = float("nan")
    n_rounds: int = 0
    association: np.ndarray = None
    association_strategy: str = None
    n_started: int = None
    n_deleted: int = None
    n_tentative: int = None
    n_hypotheses: np.ndarray = None
    n_landmarks_particles: np.ndarray = None
    particle_tracks: dict = None
    particle_decisions: dict = None
    particle_started: dict = None


@dataclass(eq=False, repr=False)
class SmootherInfo(RunInfo):
    """What every smoother adds with unknown association (``association="nn"`` or ``"jcbb"``,
    :mod:`slamedu.estimators.smoothers.reassociation`); None (not keys) with known association.

    ``association`` (K,): each measurement's landmark in the estimate's map (-1: none);
    ``association_strategy``; ``association_rounds``: the re-associations made;
    ``association_changes`` (rounds,): the measurements each changed; ``association_converged``: the
    last changed none; ``start_association`` (K,): the filter's, where the loop started;
    ``n_new_landmarks``, ``n_dropped_landmarks``, ``n_merged_landmarks``: landmarks started, dropped
    and merged into their twins over all rounds; ``alignments``: where the estimate is the grown start
    (:mod:`slamedu.estimators.smoothers.grown_association`), each re-acquisition's alignment, a tuple
    ``(step, turn in degrees, shift (2,), cost, cost before)``.
    """

    association: np.ndarray = None
    association_strategy: str = None
    association_rounds: int = None
    association_changes: np.ndarray = None
    association_converged: bool = None
    start_association: np.ndarray = None
    n_new_landmarks: int = None
    n_dropped_landmarks: int = None
    n_merged_landmarks: int = None
    alignments: list = None


@dataclass(eq=False, repr=False)
class GaussNewtonInfo(SmootherInfo):
    """The Gauss-Newton smoother (timings ``optimise_s``, ``laplace_s``).

    ``strategy``; ``objective_history``: f at the start and after every iteration;
    ``lambda_history``: the damping of each iteration's step (0 for dogleg and plain steps);
    ``radius_history`` (dogleg): the trust radius after each iteration; ``n_rejected``: rejected
    trials; ``n_factorisations``; ``n_cg_steps``, ``cg_iterations``: steps found by preconditioned
    conjugate gradients and all their iterations; ``gradient_norm``, ``scaled_gradient``,
    ``predicted_decrease`` at the MAP; ``x``: the MAP vector; ``objective``: f there;
    ``log_posterior``: the unnormalised log posterior there; ``regularised``, ``regularisation``:
    whether the information at the MAP had to be regularised to be factorised, and how;
    ``incremental_stages``: stretches solved before the whole run (0: one batch solve);
    ``n_aligned``: points replaced by their rigid alignment (the long-run path, ``long_run``; 0 off it).
    """

    strategy: str = ""
    objective_history: np.ndarray = None
    lambda_history: np.ndarray = None
    radius_history: np.ndarray = None
    n_rejected: int = 0
    n_factorisations: int = 0
    n_cg_steps: int = 0
    cg_iterations: int = 0
    gradient_norm: float = 0.0
    scaled_gradient: float = 0.0
    predicted_decrease: float = 0.0
    x: np.ndarray = None
    objective: float = float("nan")
    log_posterior: float = float("nan")
    regularised: bool = False
    regularisation: str = ""
    incremental_stages: int = 0
    n_aligned: int = 0


@dataclass(eq=False, repr=False)
class VariationalInfo(SmootherInfo):
    """The variational smoother.

    ``elbo_history``: one ELBO per iteration (nats); ``elbo``: the final one; ``family``,
    ``optimizer``, ``n_samples``, ``entropy``; ``sampled_from`` (natural optimizer):
    ``elbo_history[:sampled_from]`` are the first phase's values of the quadratic model, the rest
    the ELBO itself; ``evaluations`` (natural optimizer): per phase, how many times the objective
    and its gradient were evaluated (line search included; the second phase of the mean field is
    the sampled one, each evaluation costing O(S(T + K))); structured and full-rank fits add ``predicted_gains``, ``gain_history``,
    ``step_lengths`` and ``gauss_newton_fallbacks`` (:func:`~slamedu.estimators.variational.gaussian_vi.fit_gaussian_vi`);
    the mean field's natural fit adds the same three for its sampled phase and ``extrapolated``, the iterations of
    that phase (1-based) whose jump ahead was kept (:func:`~slamedu.estimators.variational.natural.extrapolation`),
    ``factorisations`` and ``cg_steps`` (the mean steps by each way); ``long_run``: the run took the long-run path
    (the smoother's ``long_run``);
    Adam adds ``learning_rate``, ``gradient_test`` and ``gradient_test_threshold``
    (:func:`~slamedu.estimators.variational.adam.fit_adam`).
    """

    elbo_history: np.ndarray = None
    elbo: float = float("nan")
    family: str = ""
    optimizer: str = ""
    n_samples: int = 0
    entropy: float = float("nan")
    sampled_from: int = 0
    evaluations: tuple = ()
    predicted_gains: tuple = None
    gain_history: np.ndarray = None
    step_lengths: np.ndarray = None
    extrapolated: tuple = None
    long_run: bool = False
    factorisations: int = None
    cg_steps: int = None
    gauss_newton_fallbacks: int = None
    learning_rate: float = None
    gradient_test: np.ndarray = None
    gradient_test_threshold: float = None


@dataclass(eq=False, repr=False)
class FixedLagInfo(SmootherInfo):
    """The fixed-lag smoother.

    ``step_iterations`` (T,): Gauss-Newton steps taken at each step (the converged last one
    included); ``step_converged`` (T,) bool: that step's test passed; ``step_times_s`` (T,);
    ``max_window``: the most unknowns a window held (its poses and every landmark seen);
    ``max_active``: the most unknowns Gauss-Newton solved for; ``lag``, ``fej``; ``window_at``
    (with ``record_window_at``): dict step -> the window's Gaussian. With unknown association
    (:mod:`slamedu.estimators.smoothers.fixed_lag_association`) the association fields of
    :class:`SmootherInfo`, re-associated inside the window: ``association_changes`` (T,) the
    measurements the re-association changed at each step, ``association_rounds`` the re-solves it made,
    ``start_association`` the first pass's (at each step's predicted pose).
    """

    step_iterations: np.ndarray = None
    step_converged: np.ndarray = None
    step_times_s: np.ndarray = None
    max_window: int = 0
    max_active: int = 0
    lag: int = 0
    fej: bool = False
    window_at: dict = None
