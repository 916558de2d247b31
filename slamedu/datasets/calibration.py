r"""Noise calibration from a run with ground truth: what Q and R should an estimator assume?

With the true poses :math:`s_t` and landmarks :math:`m_j` in hand, each factor of the
SLAM posterior leaves a residual that is pure noise under the model:

.. math::

    w_t = s_t - f(s_{t-1}, u_t) \quad(\text{motion, heading wrapped}), \qquad
    v_k = z_k - h(s_{t_k}, m_{j_k}) \quad(\text{observation, bearing wrapped}).

Their spread is the noise to assume. On a real robot the motion residuals are not
independent from step to step (a wheel slightly larger than its nominal size, a turn-rate
bias, timing): the spread of a sum of ``horizon`` consecutive residuals grows faster than
:math:`\sqrt{\text{horizon}}`, and a filter that assumes white noise of the one-step spread
is overconfident between landmark sightings. ``horizon`` (steps) measures the spread of
non-overlapping ``horizon``-step sums and divides by :math:`\sqrt{\text{horizon}}`: the
white per-step noise that gives the drift the robot really shows over that horizon
(``horizon=1`` is the one-step spread). The observation errors are correlated the same way
(a landmark's range is biased by how the camera sees that tube from that distance):
``obs_horizon`` groups each landmark's sightings, in time order, into runs of that many and
measures the spread of their means times :math:`\sqrt{\text{obs\_horizon}}`. Recorded runs have outliers (a misread barcode, a
Vicon glitch, an odometry gap), and a plain standard deviation lets one 3-radian bearing
error inflate :math:`R` for every measurement; so the spread is measured robustly, by the
median absolute deviation (:math:`1.4826\,\mathrm{MAD}`, equal to the standard deviation
for Gaussian noise) or by the central 68.3 % quantile range. Residuals beyond
``outlier_sigmas`` robust standard deviations are reported as outliers.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data import Dataset
from ..geometry import wrap_angle
from ..models import MotionModel, RangeBearingSensor
from ..validation import choice, positive_int, positive_scalar

#: 1 / Phi^{-1}(3/4): the MAD of a standard normal is 1 / 1.4826.
MAD_TO_STD = 1.482602218505602
METHODS = ("mad", "quantile", "std")


def robust_std(values, method: str = "mad", axis=0) -> np.ndarray:
    """Spread of ``values`` along ``axis`` that a few gross outliers do not move.

    ``"mad"``: 1.4826 x median absolute deviation from the median; ``"quantile"``: half the
    range between the 15.87 % and 84.13 % quantiles; ``"std"``: the plain standard deviation
    (for comparison). All three equal the standard deviation on Gaussian data.
    """
    choice("method", method, METHODS)
    values = np.asarray(values, dtype=float)
    if method == "std":
        return np.std(values, axis=axis)
    if method == "quantile":
        lo, hi = np.quantile(values, [0.158655, 0.841345], axis=axis)
        return 0.5 * (hi - lo)
    centre = np.median(values, axis=axis, keepdims=True)
    return MAD_TO_STD * np.median(np.abs(values - centre), axis=axis)


@dataclass(frozen=True, eq=False)
class Calibration:
    """What :func:`calibrate_noise` measured.

    ``motion_std`` (3,): x, y (metres, one value for both: the model's Q is isotropic in
    position, so it does not depend on the direction of travel) and heading (rad) per step;
    ``obs_std`` (2,): range (m) and bearing (rad); ``motion_residuals`` (T, 3) and
    ``obs_residuals`` (K, 2) the residuals they come from; ``obs_bias`` (2,) their median;
    ``motion_outliers`` (T,) and ``obs_outliers`` (K,) bool: beyond ``outlier_sigmas`` robust
    (one-step) standard deviations in any component; ``method``; ``horizon``, ``obs_horizon``,
    and ``step_motion_std``, ``step_obs_std``: the one-step spreads that ``motion_std`` and
    ``obs_std`` correct for correlation; ``plain_motion_std`` and
    ``plain_obs_std``: the non-robust standard deviations, for comparison.
    """

    motion_std: np.ndarray
    obs_std: np.ndarray
    motion_residuals: np.ndarray
    obs_residuals: np.ndarray
    obs_bias: np.ndarray
    motion_outliers: np.ndarray
    obs_outliers: np.ndarray
    method: str
    horizon: int
    obs_horizon: int
    outlier_sigmas: float
    step_motion_std: np.ndarray
    step_obs_std: np.ndarray
    plain_motion_std: np.ndarray
    plain_obs_std: np.ndarray

    @property
    def motion_noise(self) -> np.ndarray:
        """Q = diag(motion_std^2)."""
        return np.diag(self.motion_std**2)

    @property
    def obs_noise(self) -> np.ndarray:
        """R = diag(obs_std^2)."""
        return np.diag(self.obs_std**2)

    @property
    def obs_outlier_fraction(self) -> float:
        return float(np.mean(self.obs_outliers)) if len(self.obs_outliers) else 0.0

    def __repr__(self) -> str:
        return (f"Calibration({self.method}: motion_std={np.round(self.motion_std, 5).tolist()}, "
                f"obs_std={np.round(self.obs_std, 4).tolist()}, obs outliers "
                f"{int(self.obs_outliers.sum())}/{len(self.obs_outliers)})")


def motion_residuals(data: Dataset, motion: MotionModel) -> np.ndarray:
    """(T, 3) ``true_poses[t] - f(true_poses[t-1], controls[t])`` (``start_pose`` before step 0), heading wrapped."""
    if data.true_poses is None:
        raise ValueError("data: calibration needs true_poses; this dataset has no ground truth")
    previous = np.vstack([data.start_pose, data.true_poses[:-1]])
    residuals = data.true_poses - motion.f(previous, data.controls)
    residuals[:, 2] = wrap_angle(residuals[:, 2])
    return residuals


def obs_residuals(data: Dataset, sensor: RangeBearingSensor | None = None) -> np.ndarray:
    """(K, 2) ``obs_z - h(true pose, true landmark)``, bearing wrapped (the true landmark from
    ``data.true_association``, so a run whose identities are withheld calibrates the same)."""
    if not data.has_truth:
        raise ValueError("data: calibration needs true_poses and true_landmarks; this dataset has no ground truth")
    truth = _true_landmarks_of_measurements(data)
    sensor = RangeBearingSensor() if sensor is None else sensor
    predicted = sensor.h(data.true_poses[data.obs_step], data.true_landmarks[truth])
    residuals = data.obs_z - predicted
    residuals[:, 1] = wrap_angle(residuals[:, 1])
    return residuals


def _true_landmarks_of_measurements(data: Dataset) -> np.ndarray:
    truth = data.true_association
    if truth is None or np.any(truth < 0):
        raise ValueError("obs_landmark: calibration needs the true landmark of every measurement (no clutter, "
                         "identities known or kept in true_obs_landmark)")
    return truth


def windowed_std(residuals, horizon: int, method: str = "mad") -> np.ndarray:
    """Per-step std (x and y pooled, heading) implied by the spread of ``horizon``-step sums of ``residuals`` (T, 3)."""
    residuals = np.asarray(residuals, dtype=float)
    n = len(residuals) // horizon
    if n < 2:
        raise ValueError(f"horizon: {horizon} steps leaves fewer than two windows in {len(residuals)} steps")
    sums = residuals[: n * horizon].reshape(n, horizon, 3).sum(axis=1)
    position = np.concatenate([sums[:, 0] - np.median(sums[:, 0]), sums[:, 1] - np.median(sums[:, 1])])
    return np.array([robust_std(position, method)] * 2 + [robust_std(sums[:, 2], method)]) / np.sqrt(horizon)


def grouped_obs_std(residuals, landmarks, group: int, method: str = "mad") -> np.ndarray:
    """Per-measurement std implied by the spread of means of ``group`` consecutive sightings of one landmark."""
    residuals = np.asarray(residuals, dtype=float)
    means = []
    for j in np.unique(landmarks):
        mine = residuals[landmarks == j]
        n = len(mine) // group
        if n:
            means.append(mine[: n * group].reshape(n, group, 2).mean(axis=1))
    means = np.concatenate(means) if means else np.zeros((0, 2))
    if len(means) < 2:
        raise ValueError(f"obs_horizon: {group} sightings per group leaves fewer than two groups")
    return robust_std(means, method) * np.sqrt(group)


def calibrate_noise(data: Dataset, motion: MotionModel, sensor: RangeBearingSensor | None = None,
                    method: str = "mad", horizon: int = 100, obs_horizon: int = 5,
                    outlier_sigmas: float = 5.0) -> Calibration:
    """Estimate the per-step motion noise and the observation noise of ``data`` from its ground truth.

    ``method``: ``"mad"`` (default) or ``"quantile"`` (robust), or ``"std"`` (plain, to see what
    the outliers do). ``horizon``: the motion noise is measured on sums of that many steps
    (default 100 steps, 20 s at 0.2 s: the longest stretches without a sighting on MR.CLAM 6
    last that long, and a filter must not become overconfident over them); ``obs_horizon``:
    the observation noise on means of that many consecutive sightings of a landmark (default 5,
    about one pass). ``horizon=1, obs_horizon=1`` give the plain one-step spreads. Returns a :class:`Calibration` with the standard deviations and the
    residuals they were computed from (plot their histograms to judge the Gaussian model).
    """
    choice("method", method, METHODS)
    outlier_sigmas = positive_scalar("outlier_sigmas", outlier_sigmas)
    horizon = positive_int("horizon", horizon)
    obs_horizon = positive_int("obs_horizon", obs_horizon)
    w = motion_residuals(data, motion)
    v = obs_residuals(data, sensor)
    motion_std = windowed_std(w, horizon, method)
    step_std = windowed_std(w, 1, method)
    obs_std = grouped_obs_std(v, _true_landmarks_of_measurements(data), obs_horizon, method) if len(v) else np.full(2, np.nan)
    step_obs_std = robust_std(v, method) if len(v) else np.full(2, np.nan)

    def outliers(residuals, std):
        centre = np.median(residuals, axis=0) if len(residuals) else 0.0
        return np.any(np.abs(residuals - centre) > outlier_sigmas * std, axis=1)

    return Calibration(
        motion_std=motion_std, obs_std=obs_std, motion_residuals=w, obs_residuals=v,
        obs_bias=np.median(v, axis=0) if len(v) else np.full(2, np.nan),
        motion_outliers=outliers(w, step_std), obs_outliers=outliers(v, step_obs_std), method=method,
        horizon=horizon, obs_horizon=obs_horizon, outlier_sigmas=outlier_sigmas,
        step_motion_std=step_std, step_obs_std=step_obs_std,
        plain_motion_std=np.array([np.std(w[:, :2]), np.std(w[:, :2]), np.std(w[:, 2])]),
        plain_obs_std=np.std(v, axis=0) if len(v) else np.full(2, np.nan),
    )


def _loss_rho(loss: str, e, scale: float):
    if loss == "gaussian":
        return 0.5 * e**2
    if loss == "huber":
        return np.where(e <= scale, 0.5 * e**2, scale * e - 0.5 * scale**2)
    return 0.5 * scale**2 * np.log1p((e / scale) ** 2)


def loss_log_likelihoods(whitened_norms, losses=("gaussian", "huber", "cauchy")) -> dict:
    r"""Mean log-likelihood of 2-D whitened residuals under the density each loss implies.

    A loss :math:`\rho` on the whitened residual norm :math:`e` is the negative log of the
    density :math:`p(v) = \exp(-\rho(\lVert v\rVert)) / Z` on the plane,
    :math:`Z = \int_0^\infty 2\pi e\, \exp(-\rho(e))\, de`; the loss whose density explains the
    residuals best (highest mean log-likelihood) is the one the data supports. Scales are the
    defaults of :data:`slamedu.models.DEFAULT_LOSS_SCALE`.
    """
    from scipy import integrate

    from ..models import DEFAULT_LOSS_SCALE

    e = np.asarray(whitened_norms, dtype=float)
    scores = {}
    for loss in losses:
        scale = DEFAULT_LOSS_SCALE.get(loss, 1.0)
        z, _ = integrate.quad(lambda r: 2 * np.pi * r * np.exp(-_loss_rho(loss, r, scale)), 0, np.inf, limit=200)
        scores[loss] = float(np.mean(-_loss_rho(loss, e, scale)) - np.log(z))
    return scores


def choose_obs_loss(calibration: Calibration) -> tuple[str, dict]:
    """``(loss, scores)``: the robust loss (``"huber"`` or ``"cauchy"``) whose density fits the
    calibration's whitened observation residuals best, and every loss's mean log-likelihood."""
    whitened = np.linalg.norm(calibration.obs_residuals / calibration.step_obs_std, axis=1)
    scores = loss_log_likelihoods(whitened)
    return max(("huber", "cauchy"), key=scores.get), scores
