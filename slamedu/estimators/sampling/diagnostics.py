r"""Has a set of Markov chains converged? Split-:math:`\hat R` and the effective sample size.

The diagnostics of Vehtari, Gelman, Simpson, Carpenter and Bürkner (Bayesian Analysis, 2021),
the ones Stan and ArviZ report, for ``draws`` of shape ``(chains, draws per chain, ...)``, one
number per coordinate (the trailing axes):

- :func:`split_rhat`: each chain is cut in half (so a chain that drifts disagrees with itself),
  the draws of all halves are replaced by their normal scores (ranks, so heavy tails do no harm),
  and the spread between the halves' means is compared with the spread within them,
  :math:`\hat R = \sqrt{\widehat{\mathrm{var}}^+ / W}` with
  :math:`\widehat{\mathrm{var}}^+ = \tfrac{N-1}N W + \tfrac1N B`; the same for the draws'
  distances from the median (a difference in spread), and the larger of the two is returned. It is
  1 when every half samples the same distribution; chains that disagree give more.
- :func:`ess_bulk`, :func:`ess_tail`: how many independent draws the correlated ones are worth,
  :math:`S / \hat\tau` with :math:`\hat\tau = -1 + 2\sum_k P_k`, the autocorrelations
  :math:`\hat\rho_t = 1 - (W - \overline{\gamma}_t) / \widehat{\mathrm{var}}^+` summed in pairs
  :math:`P_k = \hat\rho_{2k} + \hat\rho_{2k+1}` up to the first negative pair and made monotone
  (Geyer's initial monotone sequence); bulk: of the normal scores, tail: the smaller of the ESS
  of the indicators :math:`x \le q_{5\%}` and :math:`x \le q_{95\%}`.

:func:`summary` returns all three and the verdict: converged when every coordinate has
:math:`\hat R \le` ``rhat_threshold`` (1.01, the paper's recommendation) and both ESS at least
``min_ess`` (400).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special, stats

from ...validation import positive_int, positive_scalar

#: The paper's recommendation: R-hat at most 1.01, and at least 400 effective draws (100 per chain for four).
RHAT_THRESHOLD = 1.01
MIN_ESS = 400


def _chains(name: str, draws) -> np.ndarray:
    """``draws`` as a float array (chains, draws per chain, p), at least 2 chains of 4 draws, finite."""
    draws = np.asarray(draws, dtype=float)
    if draws.ndim < 2:
        raise ValueError(f"{name}: expected an array (chains, draws per chain, ...), got shape {draws.shape}")
    if draws.shape[0] < 2 or draws.shape[1] < 4:
        raise ValueError(f"{name}: split R-hat compares chains: give at least 2 chains of 4 draws, got shape "
                         f"{draws.shape}")
    if not np.all(np.isfinite(draws)):
        raise ValueError(f"{name}: the draws are not all finite")
    return draws.reshape(draws.shape[0], draws.shape[1], -1)


def _split(draws: np.ndarray) -> np.ndarray:
    """Each chain's first and last halves as two chains (the middle draw of an odd count left out)."""
    half = draws.shape[1] // 2
    return np.concatenate([draws[:, :half], draws[:, -half:]], axis=0)


def _normal_scores(draws: np.ndarray) -> np.ndarray:
    """Ranks over all chains (ties averaged) mapped to normal quantiles, :math:`\\Phi^{-1}((r - 3/8)/(S + 1/4))`."""
    chains, n, p = draws.shape
    ranks = stats.rankdata(draws.reshape(chains * n, p), axis=0)
    return special.ndtri((ranks - 0.375) / (chains * n + 0.25)).reshape(chains, n, p)


def _variances(draws: np.ndarray):
    """``(W, var_plus)``: the mean within-chain variance and the pooled estimate of the variance."""
    n = draws.shape[1]
    within = draws.var(axis=1, ddof=1).mean(axis=0)
    between = n * draws.mean(axis=1).var(axis=0, ddof=1)
    return within, (n - 1) / n * within + between / n


def _rhat(draws: np.ndarray) -> np.ndarray:
    within, var_plus = _variances(draws)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(within > 0, np.sqrt(var_plus / within), np.inf)


def split_rhat(draws) -> np.ndarray:
    """Rank-normalised split-:math:`\\hat R` of each coordinate (the larger of bulk and folded): (p,)."""
    split = _split(_chains("draws", draws))
    folded = np.abs(split - np.median(split.reshape(-1, split.shape[-1]), axis=0))
    return np.maximum(_rhat(_normal_scores(split)), _rhat(_normal_scores(folded)))


def _autocovariance(draws: np.ndarray) -> np.ndarray:
    """Each chain's autocovariance at lags 0..n-1 (biased, divided by n), by FFT: (chains, n, p)."""
    n = draws.shape[1]
    centred = draws - draws.mean(axis=1, keepdims=True)
    size = 2 ** int(np.ceil(np.log2(2 * n)))
    spectrum = np.fft.rfft(centred, n=size, axis=1)
    return np.fft.irfft(spectrum * np.conj(spectrum), n=size, axis=1)[:, :n] / n


def _ess(draws: np.ndarray) -> np.ndarray:
    """Effective sample size of each coordinate of (split) chains (chains, n, p): (p,)."""
    chains, n, p = draws.shape
    gamma = _autocovariance(draws).mean(axis=0)  # (n, p), averaged over chains
    within, var_plus = _variances(draws)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = 1.0 - (within - gamma) / var_plus  # gamma: the chains' biased autocovariance, as Stan's
        rho[0] = 1.0
        pairs = rho[: 2 * (n // 2)].reshape(n // 2, 2, p).sum(axis=1)  # P_k = rho_2k + rho_2k+1
    positive = np.cumprod(pairs > 0, axis=0).astype(bool)  # up to the first negative pair
    monotone = np.minimum.accumulate(np.where(positive, pairs, np.inf), axis=0)
    tau = -1.0 + 2.0 * np.where(positive, monotone, 0.0).sum(axis=0)
    total = chains * n
    tau = np.maximum(tau, 1.0 / np.log10(total))  # antithetic chains: at most S log10 S
    ess = total / tau
    return np.where(np.isfinite(ess) & (within > 0), ess, 0.0)


def ess_bulk(draws) -> np.ndarray:
    """Bulk effective sample size of each coordinate (of the split chains' normal scores): (p,)."""
    return _ess(_normal_scores(_split(_chains("draws", draws))))


def ess_tail(draws) -> np.ndarray:
    """Tail effective sample size: the smaller ESS of the indicators of the 5 % and 95 % quantiles: (p,)."""
    split = _split(_chains("draws", draws))
    flat = split.reshape(-1, split.shape[-1])
    low, high = np.quantile(flat, 0.05, axis=0), np.quantile(flat, 0.95, axis=0)
    return np.minimum(_ess((split <= low).astype(float)), _ess((split <= high).astype(float)))


@dataclass(frozen=True)
class Diagnostics:
    """:func:`summary`'s result: per coordinate ``rhat``, ``ess_bulk``, ``ess_tail`` (p,), the worst of
    each, the thresholds and the verdict ``converged`` (every coordinate passed both)."""

    rhat: np.ndarray
    ess_bulk: np.ndarray
    ess_tail: np.ndarray
    rhat_threshold: float
    min_ess: float

    @property
    def max_rhat(self) -> float:
        return float(self.rhat.max())

    @property
    def min_ess_bulk(self) -> float:
        return float(self.ess_bulk.min())

    @property
    def min_ess_tail(self) -> float:
        return float(self.ess_tail.min())

    @property
    def converged(self) -> bool:
        return bool(self.max_rhat <= self.rhat_threshold and min(self.min_ess_bulk, self.min_ess_tail) >= self.min_ess)

    def verdict(self, names=None) -> str:
        """One sentence: what passed, or which coordinate failed which test (``names[i]`` names coordinate i)."""
        name = (lambda i: names[i]) if names is not None else (lambda i: f"coordinate {i}")
        worst_rhat, worst_bulk, worst_tail = (int(np.argmax(self.rhat)), int(np.argmin(self.ess_bulk)),
                                              int(np.argmin(self.ess_tail)))
        numbers = (f"split R-hat at most {self.max_rhat:.3f}, ESS at least {self.min_ess_bulk:.0f} (bulk) and "
                   f"{self.min_ess_tail:.0f} (tail)")
        if self.converged:
            return f"converged: {numbers}"
        failures = []
        if self.max_rhat > self.rhat_threshold:
            failures.append(f"R-hat {self.max_rhat:.3f} > {self.rhat_threshold:g} ({name(worst_rhat)})")
        if self.min_ess_bulk < self.min_ess:
            failures.append(f"bulk ESS {self.min_ess_bulk:.0f} < {self.min_ess:g} ({name(worst_bulk)})")
        if self.min_ess_tail < self.min_ess:
            failures.append(f"tail ESS {self.min_ess_tail:.0f} < {self.min_ess:g} ({name(worst_tail)})")
        return "not converged: " + "; ".join(failures) + " — run more draws or chains, or a longer warm-up"


def summary(draws, rhat_threshold: float = RHAT_THRESHOLD, min_ess: float = MIN_ESS) -> Diagnostics:
    """:func:`split_rhat`, :func:`ess_bulk` and :func:`ess_tail` of ``draws`` (chains, draws, ...) and the verdict."""
    draws = _chains("draws", draws)
    rhat_threshold = positive_scalar("rhat_threshold", rhat_threshold)
    if rhat_threshold < 1:
        raise ValueError(f"rhat_threshold: R-hat is at least 1 (up to noise); give a threshold >= 1, got {rhat_threshold}")
    min_ess = positive_int("min_ess", min_ess)
    return Diagnostics(rhat=split_rhat(draws), ess_bulk=ess_bulk(draws), ess_tail=ess_tail(draws),
                       rhat_threshold=float(rhat_threshold), min_ess=float(min_ess))
