"""Figures for the variational smoother: ELBO curves, posterior samples, uncertainty compared.

Like :mod:`slamedu.plotting`, every function draws on a given ``ax`` (or makes one) and returns it.
"""
from __future__ import annotations

import numpy as np

from ..data import Dataset
from .maps import covariance_ellipse, finish_map, landmark_colors, plot_landmarks
from .style import TRUTH_COLOR
from .style import axes as _axes


def plot_elbo(histories: dict, best: float, ax=None, reference: dict | None = None, smooth: int = 1,
              floor: float = 1e-2, title: str | None = None):
    """How far each run's ELBO is below the optimum ``best`` (nats, log scale) against iteration (log scale).

    ``histories`` maps a label to an ELBO history; ``reference`` maps labels to constant ELBO
    values drawn as dashed lines (e.g. the seed's final ELBO); ``smooth`` averages noisy
    (Adam) curves over that many iterations; gaps below ``floor`` are drawn at ``floor``.
    """
    ax = _axes(ax)
    for name, history in histories.items():
        history = np.asarray(history, dtype=float)
        if smooth > 1 and len(history) > 10 * smooth:
            history = np.convolve(history, np.ones(smooth) / smooth, mode="valid")
        steps = np.arange(1, len(history) + 1)
        ax.plot(steps, np.maximum(best - history, floor), "-o" if len(history) < 100 else "-", ms=3, lw=1.3,
                label=name)
    for label, value in (reference or {}).items():
        ax.axhline(max(best - value, floor), ls="--", color="0.4", lw=1.0, label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("ELBO below the optimum [nats]")
    if title:
        ax.set_title(title)
    ax.legend(loc="upper right", fontsize="small")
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


STYLES = ({"lw": 2.4, "ls": "-"}, {"lw": 1.6, "ls": "--"}, {"lw": 2.0, "ls": "-"}, {"lw": 1.0, "ls": "-."})


def plot_uncertainty_comparison(estimates: dict, ax=None, step: int | None = None, landmark: int | None = None,
                                n_std: float = 2.0, title: str | None = None, colors: dict | None = None):
    """Zoom on one pose (``step``) or one landmark and draw each estimate's ``n_std``-sigma
    position ellipse there (``label -> Estimate``), each in its own colour and line style,
    so ellipses that differ by a factor of ten, or not at all, are both visible.
    ``colors``: ``label -> colour`` (e.g. from ``FAMILY_COLORS``); matplotlib's cycle otherwise."""
    if (step is None) == (landmark is None):
        raise ValueError("step: give exactly one of step= or landmark=")
    ax = _axes(ax)
    extent = 0.0
    for i, (label, est) in enumerate(estimates.items()):
        color = (colors or {}).get(label, f"C{i}")
        mean = est.poses[step, :2] if landmark is None else est.landmarks[landmark]
        cov = est.pose_covs[step, :2, :2] if landmark is None else est.landmark_covs[landmark]
        covariance_ellipse(ax, mean, cov, n_std, color=color, **STYLES[i % len(STYLES)])
        ax.plot(*mean, "+", color=color, ms=9, mew=1.5)
        ax.plot([], [], color=color, **STYLES[i % len(STYLES)],
                label=f"{label}: {n_std:g}σ ({np.sqrt(np.linalg.eigvalsh(cov).max()) * 100:.1f} cm)")
        extent = max(extent, n_std * np.sqrt(np.linalg.eigvalsh(cov).max()))
        center = mean
    ax.set_xlim(center[0] - 1.3 * extent, center[0] + 1.3 * extent)
    ax.set_ylim(center[1] - 1.3 * extent, center[1] + 1.3 * extent)
    what = f"pose {step}" if landmark is None else f"landmark {landmark}"
    return finish_map(ax, title or f"{what}: position uncertainty")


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
