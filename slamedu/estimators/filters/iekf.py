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
  and stops on the predicted decrease of its next step too (the iterated EKF only on the step's
  size);
- the smoother relinearises the measurements of step t when it marginalises pose t, at its last
  iterate of that step, which is where the iterated EKF's covariance is linearised as well.

So with a wide landmark prior and iterations that converge the two agree to rounding
(tests/estimators/filters/test_iekf.py).
"""
from __future__ import annotations

import numpy as np
from scipy import linalg

from ...geometry import wrap_angle
from ...models import SlamModel
from ...validation import positive_int, positive_scalar
from ..base import FROM_MODEL
from .ekf import EKFSLAM
from .ekf_updates import POSE, batch_innovation, batch_update
from ..registry import EstimatorSpec, register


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

    def __init__(self, model: SlamModel, iterations: int = 5, tolerance: float = 1e-10, gating=FROM_MODEL,
                 record_map_at=None, progress: bool = True):
        # update="batch": the step's measurements are one stacked update (iterated here)
        super().__init__(model, gating=gating, record_map_at=record_map_at, update="batch", progress=progress)
        self.iterations = positive_int("iterations", iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)

    def _new_record(self) -> dict:
        return {"update_iterations": []}

    def _update(self, mean, cov, rows, data, nis, gated, record) -> None:
        """The iterated update of ``mean, cov`` (in place) with the measurements ``rows`` of active landmarks."""
        if len(rows) == 0:
            return
        landmarks, zs = data.obs_landmark[rows], data.obs_z[rows]
        prior = mean.copy()
        y, s, cov_ht, blocks = self._linearise(prior, cov, landmarks, zs)
        nis[rows] = np.einsum("ki,ki->k", y, np.linalg.solve(blocks, y[..., None])[..., 0])
        if self.gate_threshold is not None:
            reject = nis[rows] > self.gate_threshold
            gated[rows] = reject
            landmarks, zs = landmarks[~reject], zs[~reject]
            if not len(landmarks):
                return
            y, s, cov_ht, _ = self._linearise(prior, cov, landmarks, zs)
        iterate, h_offset, taken = prior, np.zeros_like(y), 0
        for taken in range(1, self.iterations + 1):
            following = prior + cov_ht @ linalg.solve(s, (y - h_offset).ravel(), assume_a="pos")
            following[2] = wrap_angle(following[2])
            moved = np.linalg.norm(_difference(following, iterate))
            iterate = following
            y, s, cov_ht, h_offset = self._linearise(iterate, cov, landmarks, zs, prior)
            if moved <= self.tolerance * (np.linalg.norm(iterate) + self.tolerance):
                break
        record["update_iterations"].append(taken)
        # the mean is the last iterate; the covariance P - (PH^T) S^{-1} (PH^T)^T linearised there:
        # EKF-SLAM's batch update with a zero innovation (it moves nothing but P)
        mean[:] = iterate
        batch_update(mean, cov, np.zeros(s.shape[0]), s, cov_ht)

    def _linearise(self, x, cov, landmarks, zs, prior=None):
        r"""At ``x``: EKF-SLAM's stacked ``(y (k, 2), S, P H^T, ...)``, and then :math:`H (\mu - x)` (k, 2) if ``prior``."""
        y, s, cov_ht, blocks = batch_innovation(x, cov, landmarks, zs, self.model.sensor, self.model.obs_noise)
        if prior is None:
            return y, s, cov_ht, blocks
        cols = 3 + 2 * np.asarray(landmarks)[:, None] + np.arange(2)  # (k, 2) state rows of each landmark
        h_pose, h_landmark = self.model.sensor.jacobians(x[POSE], x[cols])
        offset = _difference(prior, x)
        return y, s, cov_ht, h_pose @ offset[POSE] + np.einsum("kbc,kc->kb", h_landmark, offset[cols])

    def __repr__(self) -> str:
        return f"IteratedEKF(iterations={self.iterations}, tolerance={self.tolerance}, gating={self.gating!r})"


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
