"""Figures for Gaussian filters: NEES against its chi-square band, the joint covariance as an image.

``plot_nees`` is generic (any estimator's NEES); the covariance image is EKF-SLAM's.
"""
from __future__ import annotations

import numpy as np

from ..metrics import chi2_band
from .style import axes


def _axes(ax):
    return axes(ax, figsize=(7, 4))


def plot_nees(ax, nees, dof: int = 3, n_runs: int = 1, label: str = "NEES", color=None,
              band: bool = True, log: bool = True, confidence: float = 0.95):
    """NEES per step (the average of ``n_runs`` runs) with the chi-square band it should stay in.

    ``nees`` is ``(T,)`` (already averaged) or ``(n_runs, T)`` (averaged here). The band is
    :func:`slamedu.metrics.chi2_band` for ``dof`` and ``n_runs``, shaded once per axes
    (``band=False`` skips it, e.g. for a second curve with the same ``n_runs``).
    """
    ax = _axes(ax)
    nees = np.asarray(nees, dtype=float)
    if nees.ndim == 2:
        n_runs, nees = nees.shape[0], nees.mean(0)
    steps = np.arange(len(nees))
    ax.plot(steps, nees, "-", color=color, lw=1.5, label=label)
    if band:
        lo, hi = chi2_band(dof, n_runs, confidence)
        ax.axhspan(lo, hi, color="0.6", alpha=0.3,
                   label=f"{confidence:.0%} χ²({dof}) band, {n_runs} run{'s' if n_runs > 1 else ''}")
        ax.axhline(dof, color="0.3", lw=0.8, ls=":")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel(f"NEES (mean of {n_runs})" if n_runs > 1 else "NEES")
    ax.legend(loc="best", fontsize="small")
    return ax


def correlation_matrix(cov) -> np.ndarray:
    """The correlation matrix of ``cov``; rows and columns with zero variance (landmarks not seen) are NaN."""
    cov = np.asarray(cov, dtype=float)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    corr[std == 0, :] = np.nan
    corr[:, std == 0] = np.nan
    return corr


def state_labels(n_landmarks: int) -> list[str]:
    """Names of the entries of the EKF-SLAM state: x, y, θ, then m0x, m0y, m1x, ..."""
    return ["x", "y", "θ"] + [f"m{j}{c}" for j in range(n_landmarks) for c in "xy"]


def plot_covariance_image(ax, cov, correlation: bool = True, title: str | None = None, colorbar: bool = True):
    """The joint covariance (or, by default, correlation) matrix as an image, state entries labelled.

    Grey cells are landmarks not seen yet (not part of the Gaussian).
    """
    ax = _axes(ax)
    cov = np.asarray(cov, dtype=float)
    n_landmarks = (len(cov) - 3) // 2
    if correlation:
        image, cmap, limits, what = correlation_matrix(cov), "RdBu_r", (-1.0, 1.0), "correlation"
    else:
        image = np.where(cov == 0, np.nan, cov)
        bound = np.nanmax(np.abs(image)) if np.isfinite(image).any() else 1.0
        cmap, limits, what = "RdBu_r", (-bound, bound), "covariance [m², rad², m·rad]"
    import matplotlib.pyplot as plt

    colormap = plt.get_cmap(cmap).copy()
    colormap.set_bad("0.85")
    shown = ax.imshow(np.ma.masked_invalid(image), cmap=colormap, vmin=limits[0], vmax=limits[1],
                      interpolation="nearest")
    if n_landmarks <= 12:
        labels = state_labels(n_landmarks)
        ax.set_xticks(range(len(labels)), labels, rotation=90, fontsize="small")
        ax.set_yticks(range(len(labels)), labels, fontsize="small")
    else:
        ax.set_xlabel("state index (pose, then landmarks)")
        ax.set_ylabel("state index")
    ax.axhline(2.5, color="k", lw=0.8)  # the pose block's edge
    ax.axvline(2.5, color="k", lw=0.8)
    if colorbar:
        ax.figure.colorbar(shown, ax=ax, fraction=0.046, pad=0.04, label=what)
    if title:
        ax.set_title(title)
    return ax


def plot_position_std(ax, est, label: str | None = None, color=None):
    """The pose's position standard deviation, sqrt(var x + var y) in metres, per step."""
    ax = _axes(ax)
    std = np.sqrt(est.pose_covs[:, 0, 0] + est.pose_covs[:, 1, 1])
    ax.plot(np.arange(len(std)), std, "-", color=color, label=label or est.method)
    ax.set_xlabel("step")
    ax.set_ylabel("position std [m]")
    ax.legend(loc="best", fontsize="small")
    return ax
