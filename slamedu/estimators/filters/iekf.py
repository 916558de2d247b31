r"""The iterated EKF (Bell and Cathey 1993): EKF-SLAM whose measurement update is Gauss-Newton.

The EKF linearises :math:`h` once, at the predicted mean :math:`\mu`. The update's posterior is
the minimiser of

.. math:: \tfrac12 (x - \mu)^\top P^{-1} (x - \mu) + \tfrac12 (z - h(x))^\top R^{-1} (z - h(x)),

and Gauss-Newton on it, relinearising at each iterate :math:`x_i`, is

.. math::

    H_i = \partial h/\partial x\,(x_i), \quad S_i = H_i P H_i^\top + R, \quad K_i = P H_i^\top S_i^{-1}, \qquad
    x_{i+1} = \mu + K_i\big(z - h(x_i) - H_i(\mu - x_i)\big),

from :math:`x_0 = \mu` (:math:`x_1` is the EKF's mean).

The full step can overshoot: far from the answer (a long prediction, a bearing that the
linearisation gets wrong) :math:`x_{i+1}` can have a *higher* cost than :math:`x_i`, and
iterating then walks away from the posterior instead of towards it. So, as in the smoothers, the
step is controlled: with :math:`C(x)` the cost above (the heading difference and the bearing
residual wrapped) and :math:`\delta_i = x_{i+1} - x_i` the Gauss-Newton step, the next iterate is
:math:`x_i + \alpha\delta_i` with :math:`\alpha = 1, \tfrac12, \tfrac14, \dots` the first that does
not raise :math:`C` (at most ``_HALVINGS`` halvings; if none does, :math:`x_i` is a minimum to
rounding and the iteration stops there). It stops too when the step's predicted decrease
:math:`-\tfrac12 g_i^\top\delta_i` (:math:`g_i` the gradient of :math:`C`) is at most ``tolerance``
times :math:`C(x_i)`, or the step itself is that small; that last step is taken whole. So every
iterate has a cost no higher than the one before: the update ends no worse, by its own
criterion, than the prediction or the EKF's mean. Where the full step lowers the cost (as a rule
near the answer, and always for a linear :math:`h`, whose :math:`x_1` is the minimiser) nothing changes.

After the last iterate :math:`x_k` the covariance is :math:`P - K H P` with :math:`H, K` at
:math:`x_k` (the Laplace covariance of the update at its answer, the covariance the Gauss-Newton
view gives). The measurements of a step are one stacked update, iterated together; everything
else (prediction, placing a new landmark from the inverse sensor model, gating on the NIS at the
predicted mean) is EKF-SLAM's code.

Equal to ``FixedLagSmoother(model, lag=0, iterations=k)`` except for what differs by construction:

- the EKF places a landmark from its first sighting alone, the smoother multiplies in the
  landmark prior :math:`N(\mu_0, \Sigma_0)` (an :math:`O(\sigma_R^2/\sigma_0^2)` difference,
  nil as the prior widens);
- the smoother relinearises the measurements of step t when it marginalises pose t, at its last
  iterate of that step, which is where the iterated EKF's covariance is linearised as well.

Both halve a step that raises their cost and stop on the same tests.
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

#: The most times a Gauss-Newton step that raises the update's cost is halved (as the fixed-lag smoother's).
_HALVINGS = 10


class IteratedEKF(EKFSLAM):
    r"""EKF-SLAM with iterated (Gauss-Newton) measurement updates (module docstring: the maths).

    Parameters
    ----------
    model : SlamModel
        As for :class:`~slamedu.EKFSLAM`.
    iterations : int
        The most Gauss-Newton steps per update (1: the EKF's mean, halved if it raises the update's
        cost, with the covariance linearised there).
    tolerance : float
        Stop iterating when the step's predicted decrease is at most ``tol`` times the cost, or
        :math:`\lVert x_{i+1} - x_i\rVert \le \text{tol}\,(\lVert x_i\rVert + \text{tol})`.
    gating, record_map_at, progress :
        As for :class:`~slamedu.EKFSLAM` (the gate tests the NIS at the predicted mean).

    ``run(data)`` returns what :class:`~slamedu.EKFSLAM` returns, with ``info["update_iterations"]``
    (the Gauss-Newton steps of every update, in order) and ``info["update_halvings"]`` (how many
    times each update halved a step).
    """

    method = "iterated EKF"

    def __init__(self, model: SlamModel, iterations: int = 5, tolerance: float = 1e-10, gating=FROM_MODEL,
                 record_map_at=None, progress: bool = True):
        # update="batch": the step's measurements are one stacked update (iterated here)
        super().__init__(model, gating=gating, record_map_at=record_map_at, update="batch", progress=progress)
        self.iterations = positive_int("iterations", iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)

    def _new_record(self) -> dict:
        return {"update_iterations": [], "update_halvings": []}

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
        cost_of = _UpdateCost(prior, cov, landmarks, zs, self.model)
        x, h_offset, step = prior, np.zeros_like(y), None
        cost, parts = cost_of(x[cost_of.local])
        taken = halved = 0
        while taken < self.iterations:
            # the Gauss-Newton step from x, in Kalman form: the next iterate minus x
            step = _difference(prior + cov_ht @ linalg.solve(s, (y - h_offset).ravel(), assume_a="pos"), x)
            predicted = -0.5 * float(cost_of.gradient(x[cost_of.local], parts) @ step[cost_of.local])
            if predicted <= self.tolerance * cost or \
                    np.linalg.norm(step) <= self.tolerance * (np.linalg.norm(x) + self.tolerance):
                taken += 1  # converged: this step, too small to matter, is taken as it is, the last
                break
            for _ in range(_HALVINGS + 1):
                trial_cost, trial_parts = cost_of(x[cost_of.local] + step[cost_of.local])
                if trial_cost <= cost:
                    break
                step, halved = 0.5 * step, halved + 1
            else:  # no step along the Gauss-Newton direction lowers the cost: at a minimum to rounding
                step = None
                break
            x = x + step
            x[2] = wrap_angle(x[2])
            cost, parts, taken, step = trial_cost, trial_parts, taken + 1, None
            y, s, cov_ht, h_offset = self._linearise(x, cov, landmarks, zs, prior)
        record["update_iterations"].append(taken)
        record["update_halvings"].append(halved)
        # one Kalman update of the prior linearised at x, the last linearisation point: its covariance is
        # P - (PH^T) S^{-1} (PH^T)^T there, its mean x itself (a zero innovation) or x plus the converged step
        if step is None:
            mean[:] = x
            batch_update(mean, cov, np.zeros(s.shape[0]), s, cov_ht)
        else:
            mean[:] = prior
            batch_update(mean, cov, (y - h_offset).ravel(), s, cov_ht)
            mean[2] = wrap_angle(mean[2])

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


class _UpdateCost:
    r"""The update's MAP cost in the coordinates it moves: the pose and the landmarks measured, ``a``.

    Every Gauss-Newton iterate is :math:`\mu + P H^\top v` for some :math:`v`, and :math:`H` has
    columns only on ``a``, so the other landmarks ``b`` sit at their conditional mean given ``a``,
    :math:`x_b - \mu_b = P_{ba} P_{aa}^{-1} (x_a - \mu_a)` (and so does any point between two
    iterates). There the prior term of the cost is :math:`\tfrac12 (x_a - \mu_a)^\top P_{aa}^{-1}
    (x_a - \mu_a)`: the cost over the whole state is a cost over ``a``, of size :math:`3 + 2k`.
    """

    def __init__(self, prior, cov, landmarks, zs, model):
        ids, self.position = np.unique(landmarks, return_inverse=True)
        self.local = np.concatenate([np.arange(3), (3 + 2 * ids[:, None] + np.arange(2)).ravel()])
        self.prior = prior[self.local]
        self.factor = linalg.cho_factor(cov[np.ix_(self.local, self.local)])
        self.zs, self.sensor = zs, model.sensor
        self.obs_information = np.linalg.inv(model.obs_noise)

    def __call__(self, xa):
        """``(cost, parts)`` at the local coordinates ``xa``; ``parts`` is what :meth:`gradient` reuses."""
        offset = _difference(xa, self.prior)
        weighted = linalg.cho_solve(self.factor, offset)  # P_aa^{-1} (x_a - mu_a)
        pose, points = xa[POSE], xa[3:].reshape(-1, 2)[self.position]
        residual = self.sensor.residual(self.zs, self.sensor.h(pose, points))  # (k, 2)
        whitened = residual @ self.obs_information  # R^{-1} r, row by row (R symmetric)
        cost = 0.5 * float(offset @ weighted) + 0.5 * float(np.sum(residual * whitened))
        return cost, (weighted, whitened)

    def gradient(self, xa, parts):
        r""":math:`g = P_{aa}^{-1}(x_a - \mu_a) - H^\top R^{-1} (z - h(x))` at ``xa``."""
        weighted, whitened = parts
        pose, points = xa[POSE], xa[3:].reshape(-1, 2)[self.position]
        h_pose, h_landmark = self.sensor.jacobians(pose, points)
        gradient = weighted.copy()
        gradient[POSE] -= np.einsum("kbc,kb->c", h_pose, whitened)
        landmark_part = np.zeros((len(self.local) // 2 - 1, 2))
        np.add.at(landmark_part, self.position, np.einsum("kbc,kb->kc", h_landmark, whitened))
        gradient[3:] -= landmark_part.ravel()
        return gradient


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
