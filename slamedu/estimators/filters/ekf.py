r"""EKF-SLAM: one joint Gaussian over the pose and the map, updated step by step.

The belief after step t is :math:`N(\mu_t, P_t)` over the state
:math:`x = (s, m_0, \dots, m_{M-1})`, the pose :math:`s = (x, y, \theta)` and
every landmark seen so far (known data association: the dataset says which
landmark each measurement is of). Landmark ``j`` lives at rows
``3 + 2j, 3 + 2j + 1`` of a state preallocated for all M landmarks; a landmark
not seen yet has zero rows and columns in ``P`` (it is not part of the
Gaussian), so inserting it is writing two rows, never reallocating. With ``association="nn"`` or
``"jcbb"`` the filter is not told who is who and keeps a map of its own
(:mod:`slamedu.estimators.filters.ekf_association`).

The textbook version is :mod:`slamedu.textbook.ekf` (dense matrices, one screen a function): with
its defaults (``update="sequential"``, the model's gate) this filter gives its numbers to 1e-9
(tests/textbook/test_textbook_ekf.py), and is fast by touching only the blocks of ``P`` the algebra
changes (``O(M)`` prediction, ``O(M^2)`` update, one BLAS covariance product per step) where the
textbook pays ``O(M^3)`` for every dense product.

Prediction (``O(M)``): only the pose moves, so with
:math:`F = \partial f/\partial s` the dense motion Jacobian is
:math:`\mathrm{diag}(F, I)` and

.. math::

    \mu_s \leftarrow f(\mu_s, u), \qquad
    P_{ss} \leftarrow F P_{ss} F^\top + Q, \qquad
    P_{sm} \leftarrow F P_{sm}, \quad P_{ms} = P_{sm}^\top

(the landmark-landmark block :math:`P_{mm}` is untouched).

Update with a measurement :math:`z = (r, \beta)` of landmark ``j`` (``O(M^2)``):
:math:`H = [H_s\ 0 \cdots H_{m_j} \cdots 0]` has only the pose and landmark-j
columns, so :math:`P H^\top = P_{:,s} H_s^\top + P_{:,j} H_{m_j}^\top` costs
``O(M)`` and

.. math::

    y &= z - h(\mu_s, \mu_j) \quad (\text{bearing wrapped}), \qquad
    S = H P H^\top + R, \qquad K = P H^\top S^{-1} \\
    \mu &\leftarrow \mu + K y, \qquad \mathrm{NIS} = y^\top S^{-1} y \sim \chi^2_2 \\
    P &\leftarrow (I - K H) P (I - K H)^\top + K R K^\top
       = P - K (PH^\top)^\top - (PH^\top) K^\top + K S K^\top .

The last line is the Joseph form expanded; :func:`joseph_update` writes it as
one symmetric low-rank product added to ``P`` in place by BLAS (``dsyr2k``
on one triangle, copied onto the other): the same numbers as the textbook product, without ever forming
the dense :math:`(3+2M)^2` matrix :math:`I - KH`, and symmetric by construction.
It holds for any gain, so rounding in :math:`K` does not break positive
semi-definiteness.

With ``update="batch"`` the k re-sightings of one step are one joint
update: :math:`y`, :math:`H` and :math:`R` stack the k measurements
(:math:`2k` rows, :math:`R` block-diagonal), :math:`S` is :math:`2k \times 2k`,
and the covariance update is one rank-2k product (:func:`batch_innovation`,
:func:`batch_update`), and the models are evaluated once, vectorised, instead of k
times in Python. For a
linear sensor this is exactly the k sequential updates; for range and bearing
the only difference is the linearisation point: the batch linearises every
measurement at the predicted mean, the sequential filter (``update="sequential"``,
the default: the textbook form that filterpy's ``ExtendedKalmanFilter``
reproduces) each one at the mean the previous one left.

The sequential filter defers its covariance (:func:`sequential_updates`): after i
updates :math:`P_i = P_0 - W_i W_i^\top` with :math:`W_i` the i columns pairs
:math:`K_l L_l`, so each next cross term :math:`P_i H^\top` costs :math:`O(n)`, and
the covariance is written once per step, one ``O(k M^2)`` rank-2k BLAS product instead
of k rank-6 Joseph products (a third of the flops). The means, gains and gates are
exactly the one-after-another filter's; the covariance drops the Joseph form's
gain-rounding terms, as :func:`batch_update` does (tests/estimators/filters/test_ekf.py: the same numbers
to 1e-9). Where the filter is
consistent the two agree far inside the reported uncertainty (tests/estimators/filters/test_ekf.py);
where the pose is uncertain against distant landmarks the relinearisation
matters and they differ. Several measurements of one landmark in
one step are stacked like any others (one row pair each).

A landmark seen for the first time enters through the inverse sensor model
:math:`m = g(s, z)` with Jacobians :math:`G_s, G_z`:

.. math::

    \mu_j = g(\mu_s, z), \qquad
    P_{jj} = G_s P_{ss} G_s^\top + G_z R G_z^\top, \qquad
    P_{j,x} = G_s P_{s,x}

for every other block ``x`` (pose and landmarks): the new landmark is
correlated with the pose, and so with the whole map, from the start. In one
step, the re-sighted landmarks update the state first; the new ones are then
placed from the improved pose. A landmark first seen twice (or more) in one
step is placed from its first measurement and updated with the others.

Optional gating: a re-sighting whose NIS exceeds a chi-square threshold is
rejected (counted in ``info["n_gated"]``); in a batch each measurement is
judged on its own innovation at the predicted mean, before the joint update.
The default comes from the model (``SlamModel.gate``: None on the simulated
worlds, 0.999 in the recommended settings for recorded runs).

filterpy
--------
What of filterpy is used, and why not more:

- ``filterpy.kalman.ExtendedKalmanFilter`` is the reference implementation and the
  baseline. The same filter written densely with it
  (:func:`slamedu.estimators.filters.ekf_reference.dense_filterpy_ekf`) gives the same numbers to
  1e-9 (tests/estimators/filters/test_ekf.py), and costs ``O(M^3)`` per measurement because its ``update``
  forms :math:`I - KH` and multiplies it into ``P`` twice (``benchmarks/bench_ekf.py``
  times both: at M = 400 this module is two orders of magnitude faster).
- Its update equations (the innovation, :math:`S`, :math:`K`, the Joseph form that
  filterpy's ``update`` uses) are the ones written here, for the block structure that
  filterpy's classes, built around a dense ``H`` and ``F``, cannot express.
- ``filterpy.stats.mahalanobis`` / ``NEES`` were not used in the loop: the NIS is one 2x2
  solve on the innovation already in hand, and NEES lives in :mod:`slamedu.metrics`, shared
  by every estimator. ``filterpy.common.Q_discrete_white_noise`` does not apply: the
  model states its pose noise ``Q`` directly.

The maths of motion and sensor come from :mod:`slamedu.models` only; the functions for the
prediction, a new landmark and the updates are in :mod:`slamedu.estimators.filters.ekf_updates`.
"""
from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ...data import Dataset, Estimate
from ...models import SlamModel
from ... import validation
from ...validation import choice
from .. import base
from ..base import FROM_MODEL
from ..registry import EstimatorSpec, register
from ..results import FilterInfo
from ...association import STRATEGIES, LifeCycle, checked_options
from ...association.compatibility import gate_probability
from .ekf_association import run_associating
from .ekf_updates import POSE, add_landmark, batch_innovation, batch_update, joseph_update, predict_covariance, \
    sequential_updates

UPDATES = ("batch", "sequential")


class EKFSLAM:
    r"""Extended Kalman filter SLAM, with known data association or its own (see the module docstring for the equations).

    Parameters
    ----------
    model : SlamModel
        What the filter assumes: motion and sensor models, Q and R, the landmark prior
        (reported for landmarks never seen).
    gating : "model" (default), None, float
        ``"model"``: the model's ``gate`` (None, i.e. off, on the simulated worlds; 0.999 in
        a recorded run's recommended model). None: use every measurement. A probability in
        (0, 1), e.g. 0.999: reject a re-sighting whose NIS exceeds that chi-square(2)
        quantile. A number > 1: the NIS threshold itself.
    update : ``"sequential"`` (default) or ``"batch"``
        One measurement after another, each relinearised at the mean the previous one left (the
        textbook form, equal to filterpy's dense EKF), with the covariance written once per step
        (:func:`sequential_updates`); or one joint update of a step's re-sightings, all linearised
        at the predicted mean, with the models evaluated once, vectorised. Both cost one rank-2k
        covariance product per step; the batch saves the per-measurement Python
        (``benchmarks/bench_ekf.py`` times both). On strongly nonlinear circuits (pose sd 0.3 m
        or more, landmarks 20 m away) the two linearisations differ by more than sampling noise,
        either way (lesson 6's world: batch 0.90 m RMSE, sequential 1.11 m).
    record_map_at : iterable of int, optional
        Steps (negative counts from the end) at which to keep the map and the joint covariance.
    progress : bool
        Show a tqdm bar on long runs.
    association : ``"known"`` (default), ``"nn"`` or ``"jcbb"``
        ``"known"``: ``data.obs_landmark`` says who is who (a dataset with unidentified measurements is
        refused). ``"nn"`` (nearest neighbour) or ``"jcbb"`` (joint compatibility): the filter decides,
        starts and deletes its own landmarks, and its map is its own
        (:mod:`slamedu.estimators.filters.ekf_association`; ``gating`` is replaced by the association's
        gate, ``record_map_at`` is not kept).
    association_gate : float
        The association's gate probability :math:`\alpha` (individual :math:`\chi^2_2(\alpha)`, joint
        :math:`\chi^2_{2p}(\alpha)`), 0.99 by default.
    landmark_life : LifeCycle, optional
        The new-landmark rule and the life cycle (:class:`slamedu.association.LifeCycle`; its
        defaults when None).
    drop_ambiguous : bool
        With unknown association, drop a pairing whose landmark has a second, unexplained return
        inside its new-landmark gate (:func:`slamedu.association.unambiguous`; True by default).
    merge_gate : float, optional
        With unknown association, merge two mapped landmarks whose difference is inside this
        :math:`\chi^2_2` gate of its covariance (twins: the filter conditions on their being one and
        drops the younger; ``info["n_merged"]``). None (default): never. It repairs the twins a too
        narrow new-landmark gate grows (tests); on MR.CLAM 6 it does not help (robot 2, 0.99: ATE
        0.494 m against 0.507 without; ``benchmarks/association_mrclam.py``'s docstring).

    ``run(data)`` returns an :class:`~slamedu.Estimate` with ``kind="filter"``: ``poses[t]``,
    ``pose_covs[t]`` after the measurements of step t; the map at the last step. ``info`` keys:

    - ``nis`` (K,): NIS of each measurement in dataset order (NaN for first sightings, which
      place a landmark rather than update it); ``gated`` (K,) bool: rejected by the gate.
    - ``n_updates``, ``n_initialised``, ``n_gated``: counts; ``gate_threshold`` (NaN without gating).
    - ``map_at``, ``map_covs_at``, ``state_cov_at`` (only with ``record_map_at``): dicts step ->
      (M, 2) means, (M, 2, 2) covariances (prior for landmarks not seen yet) and the
      (3+2M, 3+2M) joint covariance (zero rows for landmarks not seen yet), after that step.
    - ``step_times_s`` (T,): wall time of each step (for the benchmark).
    """

    method = "EKF-SLAM"

    def __init__(self, model: SlamModel, gating=FROM_MODEL, record_map_at=None, update: str = "sequential",
                 progress: bool = True, association: str = "known", association_gate: float = 0.99,
                 landmark_life: LifeCycle | None = None, drop_ambiguous: bool = True,
                 merge_gate: float | None = None):
        self.model = base.model(model)
        self.association, self.association_gate, self.landmark_life, self.drop_ambiguous = checked_options(
            association, association_gate, landmark_life, drop_ambiguous)
        self.merge_gate = None if merge_gate is None else gate_probability("merge_gate", merge_gate)
        self.gating = base.gating_option(gating, self.model)
        self.update = choice("update", update, UPDATES)
        self.gate_threshold = base.gate_threshold(self.gating)
        self.record_map_at = validation.steps("record_map_at", record_map_at)
        self.progress = bool(progress)

    def run(self, data: Dataset, initial=None) -> Estimate:
        """Filter ``data`` step by step (see the class docstring); ``initial`` must be None."""
        base.filter_initial(initial, "EKFSLAM")
        model = self.model
        base.dataset(data, model, identities=self.association == "known", who="EKFSLAM(association='known')")
        if self.association != "known":
            return run_associating(self, data)
        n_steps, n_landmarks = data.n_steps, data.n_landmarks
        snapshot_steps = set(validation.resolve_steps("record_map_at", self.record_map_at, n_steps))

        start = time.perf_counter()
        dim = 3 + 2 * n_landmarks
        mean = np.zeros(dim)
        mean[POSE] = data.start_pose
        cov = np.empty((dim, dim), order="F")  # Fortran order: BLAS updates it in place
        cov.fill(0.0)  # touched here, in the set-up: the first update would pay the page faults of O(M^2) memory
        seen = np.zeros(n_landmarks, dtype=bool)
        motion, sensor, q, r = model.motion, model.sensor, model.motion_noise, model.obs_noise

        poses = np.empty((n_steps, 3))
        pose_covs = np.empty((n_steps, 3, 3))
        nis = np.full(data.n_obs, np.nan)
        gated = np.zeros(data.n_obs, dtype=bool)
        step_times = np.empty(n_steps)
        snapshots = {"map_at": {}, "map_covs_at": {}, "state_cov_at": {}}
        record = self._new_record()  # what this run's updates note down (nothing, for EKF-SLAM)
        offsets = data.obs_offsets

        for t in tqdm(range(n_steps), desc=self.method, delay=0.5, disable=not self.progress):
            tick = time.perf_counter()
            control = data.controls[t]
            jacobian = motion.jacobian_state(mean[POSE], control)
            mean[POSE] = motion.f(mean[POSE], control)
            predict_covariance(cov, jacobian, q)

            lo, hi = offsets[t], offsets[t + 1]
            if hi > lo:
                indices = data.obs_landmark[lo:hi]
                known = seen[indices]
                self._update(mean, cov, lo + np.flatnonzero(known), data, nis, gated, record)
                fresh = np.flatnonzero(~known)
                if len(fresh):
                    # a landmark first seen in this step: placed from its first measurement ...
                    _, first = np.unique(indices[fresh], return_index=True)
                    placing = np.sort(fresh[first])
                    for k in placing:
                        add_landmark(mean, cov, indices[k], data.obs_z[lo + k], sensor, r)
                    # ... and updated with its other measurements of the step
                    self._update(mean, cov, lo + np.setdiff1d(fresh, placing), data, nis, gated, record)
                seen[indices] = True
            if not np.all(np.isfinite(mean[POSE])):
                raise FloatingPointError(
                    f"EKF-SLAM diverged at step {t} (non-finite pose); check the model's noise "
                    "(motion_noise, obs_noise) against the data"
                )
            poses[t] = mean[POSE]
            pose_covs[t] = cov[POSE, POSE]
            if t in snapshot_steps:
                landmarks, landmark_covs = self._map(mean, cov, seen)
                snapshots["map_at"][t] = landmarks
                snapshots["map_covs_at"][t] = landmark_covs
                snapshots["state_cov_at"][t] = np.array(cov, order="C")
            step_times[t] = time.perf_counter() - tick

        landmarks, landmark_covs = self._map(mean, cov, seen)
        if not np.all(np.isfinite(cov)):
            raise FloatingPointError("EKF-SLAM: the covariance became non-finite; check the model's noise")
        runtime = time.perf_counter() - start
        info = FilterInfo(
            iterations=n_steps, converged=True, stop_reason=f"filtered all {n_steps} steps",
            timings={"total_s": runtime}, nis=nis, gated=gated,
            n_updates=int(np.sum(np.isfinite(nis) & ~gated)), n_initialised=int(seen.sum()),
            n_gated=int(gated.sum()),
            gate_threshold=float("nan") if self.gate_threshold is None else self.gate_threshold,
            step_times_s=step_times,
            **{key: value for key, value in snapshots.items() if value},
            **{key: np.array(counts, dtype=int) for key, counts in record.items()},
        )
        return Estimate(
            poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
            method=self.method, kind="filter", runtime_s=runtime, info=info,
        )

    def _new_record(self) -> dict:
        """``{name: []}``: the counts one run's updates note down (one per update), added to ``info`` as
        int arrays at the end; a fresh dict per run, so the filter keeps no state between runs."""
        return {}

    def _update(self, mean, cov, rows, data, nis, gated, record) -> None:
        """Update ``mean, cov`` with the measurements ``rows`` (dataset indices) of active landmarks."""
        if len(rows) == 0:
            return
        sensor, r, threshold = self.model.sensor, self.model.obs_noise, self.gate_threshold
        if self.update == "sequential":
            nis[rows], gated[rows] = sequential_updates(mean, cov, data.obs_landmark[rows], data.obs_z[rows],
                                                        sensor, r, threshold)
            return
        y, s, cov_ht, blocks = batch_innovation(mean, cov, data.obs_landmark[rows], data.obs_z[rows], sensor, r)
        nis[rows] = np.einsum("ki,ki->k", y, np.linalg.solve(blocks, y[..., None])[..., 0])
        if threshold is not None:
            reject = nis[rows] > threshold
            gated[rows] = reject
            if reject.all():
                return
            if reject.any():
                keep = np.flatnonzero(~reject)
                cols = (2 * keep[:, None] + np.arange(2)).ravel()
                y, s, cov_ht = y[keep], s[np.ix_(cols, cols)], cov_ht[:, cols]
        if len(y) == 1:
            joseph_update(mean, cov, y[0], s, cov_ht)  # one measurement: the same numbers as sequential
        else:
            batch_update(mean, cov, y.ravel(), s, cov_ht)

    def _map(self, mean, cov, seen):
        """``(M, 2)`` means and ``(M, 2, 2)`` covariances; landmarks not seen keep the prior."""
        n_landmarks = len(seen)
        landmarks = np.tile(self.model.landmark_prior_mean, (n_landmarks, 1))
        landmark_covs = np.tile(np.eye(2) * self.model.landmark_prior_std**2, (n_landmarks, 1, 1))
        idx = np.flatnonzero(seen)
        rows = 3 + 2 * idx[:, None] + np.arange(2)
        landmarks[idx] = mean[rows]
        landmark_covs[idx] = cov[rows[:, :, None], rows[:, None, :]]
        return landmarks, landmark_covs

    def __repr__(self) -> str:
        shown = f", association={self.association!r}" if self.association != "known" else ""
        return (f"EKFSLAM(gating={self.gating!r}, update={self.update!r}, record_map_at={self.record_map_at!r}"
                f"{shown})")


register(EstimatorSpec(
    name="ekf", kind="filter", label="EKF-SLAM", color="tab:blue", order=10, public_name="EKFSLAM",
    theory="theory/ekf.md", associations=STRATEGIES,
    summary="EKF-SLAM: one joint Gaussian over the pose and the map, updated step by step",
    build=lambda model, options: EKFSLAM(model, progress=options.progress, association=options.association),
))
