"""Figures for the variational smoother: ELBO curves, posterior samples, uncertainty compared.

Like :mod:`slamedu.plotting`, every function draws on a given ``ax`` (or makes one) and returns it.
"""
from __future__ import annotations

import numpy as np

from .data import Dataset
from .plotting import TRUTH_COLOR, _axes, covariance_ellipse, finish_map, landmark_colors, plot_landmarks

FAMILY_COLORS = {"mean-field": "tab:orange", "structured": "tab:blue", "full-rank": "tab:purple",
                 "laplace": "tab:green"}


def plot_elbo(histories: dict, ax=None, reference: dict | None = None, best: float | None = None,
              smooth: int = 1, title: str | None = None):
    """ELBO (nats) against iteration for each ``name -> history``, on a log iteration axis.

    ``reference`` maps labels to constant ELBO values drawn as dashed lines (e.g. the seed's
    final loss); ``best`` draws the optimum and sets the y range to show the last few
    hundred nats below it, where the runs differ; ``smooth`` averages noisy (Adam) curves
    over that many iterations.
    """
    ax = _axes(ax)
    lowest = np.inf
    for name, history in histories.items():
        history = np.asarray(history, dtype=float)
        if smooth > 1 and len(history) > smooth:
            history = np.convolve(history, np.ones(smooth) / smooth, mode="valid")
        steps = np.arange(1, len(history) + 1)
        ax.plot(steps, history, "-o" if len(history) < 60 else "-", ms=3, lw=1.2, label=name)
        lowest = min(lowest, np.nanmin(history[len(history) // 2:]))
    for label, value in (reference or {}).items():
        ax.axhline(value, ls="--", color="0.4", lw=1.0, label=label)
        lowest = min(lowest, value)
    if best is not None:
        ax.axhline(best, ls=":", color="k", lw=1.0, label=f"optimum {best:.1f} nats")
        ax.set_ylim(max(lowest, best - 1000.0) - 0.1 * (best - lowest + 1.0), best + 0.05 * (best - lowest + 10.0))
    ax.set_xscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("ELBO [nats]")
    if title:
        ax.set_title(title)
    ax.legend(loc="lower right", fontsize="small")
    return ax


def plot_posterior_samples(data: Dataset, poses, landmarks, ax=None, n_paths: int = 30,
                           label: str = "posterior samples", color: str = "tab:blue", title: str | None = None):
    """Sampled paths (thin lines) and sampled landmarks (dots, one colour per landmark) over the truth.

    ``poses`` (S, T, 3) and ``landmarks`` (S, M, 2) are draws from the posterior, e.g.
    ``VariationalSmoother.sample``.
    """
    ax = _axes(ax)
    start = data.start_pose[:2]
    for s in range(min(n_paths, len(poses))):
        path = np.vstack([start, poses[s, :, :2]])
        ax.plot(path[:, 0], path[:, 1], "-", color=color, lw=0.6, alpha=0.25,
                label=f"{label}: paths" if s == 0 else None)
    colors = landmark_colors(landmarks.shape[1])
    for j in range(landmarks.shape[1]):
        ax.scatter(landmarks[:, j, 0], landmarks[:, j, 1], s=4, color=colors[j] if len(colors) <= 10 else color,
                   alpha=0.3, marker="d", label=f"{label}: landmarks" if j == 0 else None)
    if data.true_poses is not None:
        path = np.vstack([data.start_pose, data.true_poses])
        ax.plot(path[:, 0], path[:, 1], "-", color=TRUTH_COLOR, lw=1.2, label="true path")
    if data.true_landmarks is not None:
        plot_landmarks(data.true_landmarks, ax)
    return finish_map(ax, title)


def plot_uncertainty_comparison(estimates: dict, ax=None, poses_every: int = 5, n_std: float = 2.0,
                                landmarks=True, title: str | None = None):
    """``n_std``-sigma position ellipses of several estimates of one run (``label -> Estimate``),
    on every ``poses_every``-th pose and on the landmarks, each estimate in its own colour."""
    ax = _axes(ax)
    for i, (label, est) in enumerate(estimates.items()):
        color = FAMILY_COLORS.get(label.split()[0].lower(), f"C{i}")
        ax.plot(est.poses[:, 0], est.poses[:, 1], "-", color=color, lw=1.0, alpha=0.8, label=f"{label}: path")
        for t in range(poses_every - 1, est.n_steps, poses_every):
            covariance_ellipse(ax, est.poses[t], est.pose_covs[t], n_std, color=color, lw=1.0)
        if landmarks:
            ax.scatter(est.landmarks[:, 0], est.landmarks[:, 1], marker="D", s=16, color=color, zorder=6)
            for mean, cov in zip(est.landmarks, est.landmark_covs):
                covariance_ellipse(ax, mean, cov, n_std, color=color, lw=1.2)
        ax.plot([], [], color=color, lw=1.0, label=f"{label}: {n_std:g}σ ellipses")
    return finish_map(ax, title)


def plot_std_ratio(ratios: dict, ax=None, title: str | None = None):
    """Histogram (log scale) of per-coordinate standard-deviation ratios, ``label -> ratios``,
    e.g. mean-field / Laplace and structured / Laplace."""
    ax = _axes(ax)
    finite = np.concatenate([np.asarray(r, float).ravel() for r in ratios.values()])
    bins = np.logspace(np.log10(finite.min()) - 0.05, np.log10(max(finite.max(), 1.0)) + 0.05, 40)
    for label, ratio in ratios.items():
        ax.hist(np.asarray(ratio).ravel(), bins=bins, alpha=0.6, label=label)
    ax.axvline(1.0, color="k", lw=1.0, ls=":", label="equal to Laplace")
    ax.set_xscale("log")
    ax.set_xlabel("std / Laplace std (per coordinate)")
    ax.set_ylabel("number of coordinates")
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return ax


__all__ = ["plot_elbo", "plot_posterior_samples", "plot_std_ratio", "plot_uncertainty_comparison"]
