r"""The iterated EKF (Bell and Cathey 1993): EKF-SLAM whose measurement update is Gauss-Newton.

The EKF linearises :math:`h` once, at the predicted mean :math:`\mu`. The update's posterior is
the minimiser of

.. math:: \tfrac12 (x - \mu)^\top P^{-1} (x - \mu) + \tfrac12 (z - h(x))^\top R^{-1} (z - h(x)),

and Gauss-Newton on it, relinearising at each iterate :math:`x_i`, is

.. math::

    H_i = \partial h/\partial x\,(x_i), \quad S_i = H_i P H_i^\top + R, \quad K_i = P H_i^\top S_i^{-1}, \qquad
    x_{i+1} = \mu + K_i\big(z - h(x_i) - H_i(\mu - x_i)\big),

from :math:`x_0 = \mu` (:math:`x_1` is the EKF's mean). After the last iterate :math:`x_k` the
covariance is :math:`P - K H P` with :math:`H, K` at :math:`x_k` (the Laplace covariance of the
update at its answer, the covariance the Gauss-Newton view gives). The measurements of a step
are one stacked update, iterated together; everything else (prediction, placing a new landmark
from the inverse sensor model, gating on the NIS at the predicted mean) is EKF-SLAM's code.

Equal to ``FixedLagSmoother(model, lag=0, iterations=k)`` except for what differs by construction:

- the EKF places a landmark from its first sighting alone, the smoother multiplies in the
  landmark prior :math:`N(\mu_0, \Sigma_0)` (an :math:`O(\sigma_R^2/\sigma_0^2)` difference,
  nil as the prior widens);
- the smoother halves a step that raises its cost (the iterated EKF always takes the full step),
  and stops on the cost's relative decrease too (the iterated EKF only on the step's size);
- the smoother relinearises the measurements of step t when it marginalises pose t, at its answer
  of that step, which is where the iterated EKF's covariance is linearised as well.

So with a wide landmark prior and iterations that converge the two agree to rounding
(tests/test_iekf.py).
"""
from __future__ import annotations

import numpy as np
from scipy import linalg
from scipy.linalg import blas

from ..geometry import wrap_angle
from ..models import SlamModel
from ..validation import positive_int, positive_scalar
from .ekf import POSE, EKFSLAM
from .registry import EstimatorSpec, register


class IteratedEKF(EKFSLAM):
    r"""EKF-SLAM with iterated (Gauss-Newton) measurement updates (module docstring: the maths).

    Parameters
    ----------
    model : SlamModel
        As for :class:`~slamedu.EKFSLAM`.
    iterations : int
        Gauss-Newton iterations per update (1: the EKF's mean, with the covariance linearised at it).
    tolerance : float
        Stop iterating when :math:`\lVert x_{i+1} - x_i\rVert \le \text{tol}\,(\lVert x_i\rVert + \text{tol})`.
    gating, record_map_at, progress :
        As for :class:`~slamedu.EKFSLAM` (the gate tests the NIS at the predicted mean).

    ``run(data)`` returns what :class:`~slamedu.EKFSLAM` returns, with ``info["update_iterations"]``
    (the Gauss-Newton iterations of every update, in order).
    """

    method = "iterated EKF"

    def __init__(self, model: SlamModel, iterations: int = 5, tolerance: float = 1e-10, gating=None,
                 record_map_at=None, progress: bool = True):
        super().__init__(model, gating=gating, record_map_at=record_map_at, progress=progress)
        self.iterations = positive_int("iterations", iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)

    def run(self, data, initial=None):
        self._update_iterations = []
        if hasattr(EKFSLAM, "_update"):
            estimate = super().run(data, initial)
        else:
            estimate = _run_until_the_update_hook_lands(self, data, initial)
        estimate.info["update_iterations"] = np.array(self._update_iterations, dtype=int)
        return estimate

    def _update(self, mean, cov, rows, data, nis, gated) -> None:
        """The iterated update of ``mean, cov`` (in place) with the measurements ``rows`` of active landmarks."""
        if len(rows) == 0:
            return
        sensor = self.model.sensor
        landmarks, zs = data.obs_landmark[rows], data.obs_z[rows]
        prior = mean.copy()
        y, s, cov_ht, _ = self._linearise(prior, cov, landmarks, zs)
        k = len(rows)
        blocks = s.reshape(k, 2, k, 2)[np.arange(k), :, np.arange(k), :]
        nis[rows] = np.einsum("ki,ki->k", y, np.linalg.solve(blocks, y[..., None])[..., 0])
        if self.gate_threshold is not None:
            reject = nis[rows] > self.gate_threshold
            gated[rows] = reject
            landmarks, zs, rows = landmarks[~reject], zs[~reject], rows[~reject]
            if not len(rows):
                return
            y, s, cov_ht, _ = self._linearise(prior, cov, landmarks, zs)
        iterate, h_offset, taken = prior, np.zeros_like(y), 0
        for taken in range(1, self.iterations + 1):
            step = cov_ht @ linalg.solve(s, (y - h_offset).ravel(), assume_a="pos")
            following = prior + step
            following[2] = wrap_angle(following[2])
            moved = np.linalg.norm(_difference(following, iterate))
            iterate = following
            y, s, cov_ht, h_offset = self._linearise(iterate, cov, landmarks, zs, prior)
            if moved <= self.tolerance * (np.linalg.norm(iterate) + self.tolerance):
                break
        self._update_iterations.append(taken)
        mean[:] = iterate
        # P <- P - (P H^T) S^{-1} (P H^T)^T at the last iterate, as one rank-2k BLAS product in place
        w = linalg.solve_triangular(np.linalg.cholesky(s), cov_ht.T, lower=True).T
        blas.dgemm(-1.0, w, w, beta=1.0, c=cov, trans_b=True, overwrite_c=True)

    def _linearise(self, x, cov, landmarks, zs, prior=None):
        r"""At ``x``: ``(y (k, 2), S (2k, 2k), P H^T (n, 2k), H (prior - x) (k, 2))``, H stacked over the measurements."""
        sensor, k = self.model.sensor, len(landmarks)
        cols = 3 + 2 * np.asarray(landmarks)[:, None] + np.arange(2)  # (k, 2) state rows of each landmark
        pose, points = x[POSE], x[cols]
        y = sensor.residual(zs, sensor.h(pose, points))
        h_pose, h_landmark = sensor.jacobians(pose, points)  # (k, 2, 3), (k, 2, 2)
        cov_ht = cov[:, POSE] @ h_pose.reshape(2 * k, 3).T
        cov_ht += np.einsum("nkc,kbc->nkb", cov[:, cols], h_landmark).reshape(-1, 2 * k)
        s = h_pose.reshape(2 * k, 3) @ cov_ht[POSE] + np.einsum("ibc,icm->ibm", h_landmark, cov_ht[cols]).reshape(2 * k, 2 * k)
        s = 0.5 * (s + s.T) + np.kron(np.eye(k), self.model.obs_noise)
        if prior is None:
            return y, s, cov_ht, None
        offset = _difference(prior, x)
        h_offset = h_pose @ offset[POSE] + np.einsum("kbc,kc->kb", h_landmark, offset[cols])
        return y, s, cov_ht, h_offset

    def __repr__(self) -> str:
        return f"IteratedEKF(iterations={self.iterations}, tolerance={self.tolerance}, gating={self.gating!r})"


def _run_until_the_update_hook_lands(ekf, data, initial):
    """EKF-SLAM's loop with its update as ``ekf._update`` (the hook the wip-data branch adds to EKFSLAM).

    A bridge: once ``EKFSLAM._update`` exists, ``IteratedEKF.run`` uses ``EKFSLAM.run`` and this
    function goes. The loop is that branch's: re-sightings update first, then landmarks seen for
    the first time are placed from their first sighting and updated with the step's others.
    """
    import time

    from .. import validation
    from ..data import Estimate
    from .ekf import add_landmark, predict_covariance

    validation.filter_initial(initial, type(ekf).__name__)
    model = ekf.model
    validation.dataset(data, model)
    start = time.perf_counter()
    n_steps, n_landmarks = data.n_steps, data.n_landmarks
    mean = np.zeros(3 + 2 * n_landmarks)
    mean[POSE] = data.start_pose
    cov = np.zeros((len(mean), len(mean)), order="F")
    seen = np.zeros(n_landmarks, dtype=bool)
    poses, pose_covs = np.empty((n_steps, 3)), np.empty((n_steps, 3, 3))
    nis, gated = np.full(data.n_obs, np.nan), np.zeros(data.n_obs, dtype=bool)
    offsets = data.obs_offsets
    for t in range(n_steps):
        jacobian = model.motion.jacobian_state(mean[POSE], data.controls[t])
        mean[POSE] = model.motion.f(mean[POSE], data.controls[t])
        predict_covariance(cov, jacobian, model.motion_noise)
        lo, hi = offsets[t], offsets[t + 1]
        if hi > lo:
            indices = data.obs_landmark[lo:hi]
            known = seen[indices]
            ekf._update(mean, cov, lo + np.flatnonzero(known), data, nis, gated)
            fresh = np.flatnonzero(~known)
            if len(fresh):
                _, first = np.unique(indices[fresh], return_index=True)
                placing = np.sort(fresh[first])
                for k in placing:
                    add_landmark(mean, cov, indices[k], data.obs_z[lo + k], model.sensor, model.obs_noise)
                ekf._update(mean, cov, lo + np.setdiff1d(fresh, placing), data, nis, gated)
            seen[indices] = True
        if not np.all(np.isfinite(mean[POSE])):
            raise FloatingPointError(f"{ekf.method} diverged at step {t} (non-finite pose); check the model's noise")
        poses[t], pose_covs[t] = mean[POSE], cov[POSE, POSE]
    landmarks, landmark_covs = ekf._map(mean, cov, seen)
    info = {"nis": nis, "gated": gated, "n_updates": int(np.sum(np.isfinite(nis) & ~gated)),
            "n_initialised": int(seen.sum()), "n_gated": int(gated.sum()),
            "gate_threshold": float("nan") if ekf.gate_threshold is None else ekf.gate_threshold}
    return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                    method=ekf.method, kind="filter", runtime_s=time.perf_counter() - start, info=info)


def _difference(a, b):
    """``a - b`` for two state vectors, the heading difference wrapped."""
    difference = a - b
    difference[2] = wrap_angle(difference[2])
    return difference


register(EstimatorSpec(
    name="iekf", kind="filter", label="iterated EKF", color="tab:cyan", order=15, public_name="IteratedEKF",
    theory="theory/fixed_lag.md",
    summary="iterated EKF: EKF-SLAM whose measurement update is Gauss-Newton (Bell and Cathey)",
    build=lambda model, options: IteratedEKF(model, progress=options.progress),
))
