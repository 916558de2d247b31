r"""Building blocks of a particle filter: log-weights, effective sample size, resampling,
weighted statistics of poses on the circle, Gaussian mixtures, and path degeneracy.

They are written for the FastSLAM estimator but know nothing about SLAM; the
lesson's exercises ask students to write some of them.

Weights are held as logarithms throughout. A likelihood of :math:`e^{-800}`
is 0 in floating point, and when every particle's is, the normalised weights
:math:`w_i / \sum_j w_j` are 0/0. In the log domain the largest log-weight is
subtracted first (log-sum-exp), so the best particle has weight
:math:`e^0 = 1` before normalisation and nothing underflows to NaN.
"""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np
from scipy.special import logsumexp

from ...geometry import circular_mean, wrap_angle

RESAMPLING_METHODS = ("systematic", "stratified", "residual", "multinomial")

#: Added to the diagonal of every mixture covariance. A particle set that has
#: collapsed onto one particle has zero spread; the floor keeps the reported
#: covariance positive definite (NEES needs its inverse) while changing any
#: real covariance by far less than its own rounding error of ~1e-16 relative.
COVARIANCE_FLOOR = 1e-12


def normalise_log_weights(log_weights) -> tuple[np.ndarray, np.ndarray]:
    r"""``(log_w, w)``: log-weights normalised so that :math:`\sum_i w_i = 1`, and the weights.

    .. math:: \log w_i \leftarrow \log w_i - \log\sum_j e^{\log w_j}

    computed by ``scipy.special.logsumexp``, which subtracts the maximum first.
    ``-inf`` entries (impossible particles) get weight 0; if every entry is
    ``-inf`` or NaN no particle can be preferred and the weights become uniform.
    """
    log_weights = np.asarray(log_weights, dtype=float)
    log_weights = np.where(np.isnan(log_weights), -np.inf, log_weights)
    if not np.any(np.isfinite(log_weights)):
        log_weights = np.zeros_like(log_weights)
    normalised = log_weights - logsumexp(log_weights)
    return normalised, np.exp(normalised)


def effective_sample_size(weights) -> float:
    r"""Kish's effective sample size :math:`1 / \sum_i w_i^2` of normalised weights.

    It is N for equal weights and 1 when one particle carries all the weight.
    """
    weights = np.asarray(weights, dtype=float)
    return float(1.0 / np.sum(weights * weights))


@contextmanager
def _global_numpy_rng_seeded_from(rng: np.random.Generator):
    """filterpy 2.0's resamplers draw from numpy's global ``RandomState``
    (``from numpy.random import random``). To make them deterministic under the
    estimator's own ``seed`` without disturbing anyone else's use of the global
    state, it is seeded from ``rng`` for the call and restored afterwards."""
    saved = np.random.get_state()
    np.random.seed(int(rng.integers(2**32)))
    try:
        yield
    finally:
        np.random.set_state(saved)


def residual_resample(weights, rng: np.random.Generator) -> np.ndarray:
    r"""Residual resampling: :math:`\lfloor N w_i \rfloor` copies of particle i, the
    rest drawn multinomially from the residuals :math:`N w_i - \lfloor N w_i \rfloor`.

    filterpy 2.0's ``residual_resample`` computes the residuals as
    ``weights - num_copies`` (missing the factor N: rlabbe/filterpy#290), which
    gives negative "probabilities" and biased draws, so it is written out here.
    """
    weights = np.asarray(weights, dtype=float)
    n = len(weights)
    scaled = n * weights
    copies = np.floor(scaled).astype(np.int64)
    indices = np.repeat(np.arange(n), copies)
    n_left = n - len(indices)
    if n_left == 0:
        return indices
    residual = scaled - copies
    cumulative = np.cumsum(residual / residual.sum())
    cumulative[-1] = 1.0  # rounding must not leave a gap at the top of [0, 1)
    drawn = np.searchsorted(cumulative, rng.random(n_left), side="right")
    return np.concatenate([indices, np.minimum(drawn, n - 1)])


def resample(weights, method: str, rng: np.random.Generator) -> np.ndarray:
    """Indices (N,) of the particles that survive, drawn by ``method``.

    ``systematic``, ``stratified`` and ``multinomial`` are filterpy's
    resamplers, made deterministic by :func:`_global_numpy_rng_seeded_from`;
    ``residual`` is :func:`residual_resample` (filterpy's is biased).
    Systematic and stratified walk the cumulative sum until it exceeds each
    position in [0, 1); when rounding leaves the sum a hair below 1 and a
    position lands in the gap they index past the end (the second point of
    rlabbe/Kalman-and-Bayesian-Filters-in-Python#481), so the last weight is
    topped up to close the gap.
    """
    weights = np.array(weights, dtype=float)
    if method == "residual":
        return residual_resample(weights, rng)
    function = load_resampler(method)
    weights /= weights.sum()
    weights[-1] += max(0.0, 1.0 - np.cumsum(weights)[-1]) + 8 * np.finfo(float).eps
    with _global_numpy_rng_seeded_from(rng):
        indices = function(weights)
    return np.asarray(indices, dtype=np.int64)


def load_resampler(method: str):
    """filterpy's resampler of ``method`` (None for ``"residual"``, which is ours). Imported here, not at the
    top: filterpy's package imports scipy.stats (0.5 s and some 40 MB resident), which nothing else a compare
    run needs; :class:`~slamedu.estimators.filters.fastslam.FastSLAM` calls this when it is built, so that
    the import is not in a run's time."""
    if method == "residual":
        return None
    from filterpy.monte_carlo import multinomial_resample, stratified_resample, systematic_resample

    return {"systematic": systematic_resample, "stratified": stratified_resample,
            "multinomial": multinomial_resample}[method]


#: The 99 % quantile of chi-square(3): the ellipsoid :func:`trimmed_pose_cov` keeps.
TRIM_CHI2_3 = 11.34


def trimmed_pose_cov(poses, weights) -> np.ndarray:
    r"""(3, 3) the weighted covariance of the particles inside the 99 % :math:`\chi^2_3` ellipsoid of the
    full one (:func:`weighted_pose_stats`), recomputed once: a far minority of the cloud, which
    resampling has not yet removed, does not widen it by its distance. The full covariance when fewer
    than three particles, or all of them, are inside."""
    poses, weights = np.asarray(poses, dtype=float), np.asarray(weights, dtype=float)
    mean, cov = weighted_pose_stats(poses, weights)
    deviation = poses - mean
    deviation[:, 2] = wrap_angle(deviation[:, 2])
    inside = np.einsum("ni,ij,nj->n", deviation, np.linalg.inv(cov), deviation) < TRIM_CHI2_3
    if inside.sum() < 3 or inside.all():
        return cov
    kept = np.where(inside, weights, 0.0)
    return weighted_pose_stats(poses, kept / kept.sum())[1]


def weighted_pose_stats(poses, weights) -> tuple[np.ndarray, np.ndarray]:
    r"""Weighted mean (3,) and covariance (3, 3) of particle poses (N, 3).

    The heading is an angle: its mean is the circular mean (the direction of
    the mean unit vector), and the deviations entering the covariance are
    wrapped, so particles at :math:`\pm(\pi - \epsilon)` average to
    :math:`\pi`, with a small spread, not to 0 with a huge one.

    .. math:: \bar s = \big(\textstyle\sum w_i x_i,\ \sum w_i y_i,\
              \operatorname{atan2}(\sum w_i \sin\theta_i, \sum w_i \cos\theta_i)\big), \quad
              P = \textstyle\sum_i w_i\, d_i d_i^\top + \epsilon I, \quad
              d_i = (x_i - \bar x,\ y_i - \bar y,\ \operatorname{wrap}(\theta_i - \bar\theta))
    """
    poses = np.asarray(poses, dtype=float)
    weights = np.asarray(weights, dtype=float)
    mean = np.empty(3)
    mean[:2] = weights @ poses[:, :2]
    mean[2] = circular_mean(poses[:, 2], weights)
    deviation = poses - mean
    deviation[:, 2] = wrap_angle(deviation[:, 2])
    cov = (deviation * weights[:, None]).T @ deviation
    return mean, _symmetric_with_floor(cov)


def mixture_stats(means, covs, weights) -> tuple[np.ndarray, np.ndarray]:
    r"""Moments of the Gaussian mixture :math:`\sum_i w_i N(\mu_i, P_i)`, per landmark.

    ``means`` (N, M, 2) and ``covs`` (N, M, 2, 2) give ``(mean (M, 2), cov (M, 2, 2))``
    by the law of total covariance:

    .. math:: \bar\mu = \sum_i w_i \mu_i, \qquad
              \bar P = \sum_i w_i \big(P_i + (\mu_i - \bar\mu)(\mu_i - \bar\mu)^\top\big)

    (the mean of the covariances plus the covariance of the means).
    """
    weights = np.asarray(weights, dtype=float)
    mean = np.einsum("i,imk->mk", weights, means)
    deviation = means - mean
    cov = np.einsum("i,imkl->mkl", weights, covs) + np.einsum("i,imk,iml->mkl", weights, deviation, deviation)
    return mean, _symmetric_with_floor(cov)


def _symmetric_with_floor(cov):
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    return cov + COVARIANCE_FLOOR * np.eye(cov.shape[-1])


def distinct_ancestors(parents) -> np.ndarray:
    """(T,) how many distinct particles at each step are ancestors of the final particles.

    ``parents[t]`` (N,) holds, for each particle after step t, the index of the
    particle it was copied from at step t's resampling (``arange(N)`` when step
    t did not resample). Walking back from the end, the final set's lineage
    only ever merges: the count is N or less at the last step and falls towards
    1 going back in time. That is path degeneracy: every particle's early path
    (and the map it built from it) descends from very few, often one, ancestor.
    """
    parents = np.asarray(parents)
    n_steps, n_particles = parents.shape
    counts = np.empty(n_steps, dtype=np.int64)
    lineage = np.arange(n_particles)
    for t in range(n_steps - 1, -1, -1):
        # particles alive after step t's resampling, then their parents before it
        lineage = np.unique(parents[t][lineage])
        counts[t] = len(lineage)
    return counts
