"""Figures for particle filters: the cloud along the path, weights, ESS, path degeneracy.

They read what ``FastSLAM.run`` leaves in ``Estimate.info`` (``particle_poses``,
``particle_weights``, ``ess``, ``resampled``, ``distinct_ancestors``) and, like
``slamedu.plotting``, draw on a given ``ax`` (or make one) and return it.
"""
from __future__ import annotations

import numpy as np

from ..data import Dataset, Estimate
from .maps import finish_map, plot_landmarks
from .style import PARTICLE_COLOR, TRUTH_COLOR
from .style import axes as _axes


def plot_particle_cloud(est: Estimate, data: Dataset, ax=None, steps=None, max_size: float = 60.0,
                        title: str | None = None, legend: bool = True, zoom: bool = False):
    """The true path, the filter's path, and the particles at the recorded ``steps``.

    Each particle is a dot whose area is proportional to its weight (the
    heaviest of each step at ``max_size``), so a step where a few particles
    carry the weight shows a few big dots among many specks. ``zoom=True``
    draws one step close up: its particles, the true pose and the estimate,
    without the paths and the map.
    """
    ax = _axes(ax)
    clouds = est.info.get("particle_poses", {})
    steps = sorted(clouds) if steps is None else list(steps)
    missing = [t for t in steps if t not in clouds]
    if missing:
        raise ValueError(f"steps: no particles recorded at step {missing[0]}; run FastSLAM with "
                         f"record_particles_at={steps}")
    if zoom:
        return _zoomed_cloud(est, data, ax, steps, max_size, title, legend)
    if data.true_poses is not None:
        path = np.vstack([data.start_pose, data.true_poses])
        ax.plot(path[:, 0], path[:, 1], "-", color=TRUTH_COLOR, lw=1.0, label="true path")
    ax.plot(est.poses[:, 0], est.poses[:, 1], "-", color="tab:blue", lw=1.2, label=f"{est.method}: path")
    for i, t in enumerate(steps):
        poses, weights = clouds[t], est.info["particle_weights"][t]
        sizes = max_size * weights / weights.max() + 0.5
        ax.scatter(poses[:, 0], poses[:, 1], s=sizes, color=PARTICLE_COLOR, alpha=0.6, linewidths=0,
                   label="particles (area ∝ weight)" if i == 0 else None, zorder=4)
        if data.true_poses is not None:
            ax.plot(*data.true_poses[t, :2], "x", color="k", ms=6, zorder=6,
                    label="true pose at those steps" if i == 0 else None)
    if data.true_landmarks is not None:
        plot_landmarks(data.true_landmarks, ax, size=60)
    return finish_map(ax, title, legend)


def _zoomed_cloud(est, data, ax, steps, max_size, title, legend):
    if len(steps) != 1:
        raise ValueError(f"steps: a zoomed view shows one step, got {steps}")
    t = steps[0]
    poses, weights = est.info["particle_poses"][t], est.info["particle_weights"][t]
    ax.scatter(poses[:, 0], poses[:, 1], s=max_size * weights / weights.max() + 0.5, color=PARTICLE_COLOR,
               alpha=0.6, linewidths=0, label="particles (area ∝ weight)")
    points = [np.percentile(poses[:, :2], [1, 99], axis=0), est.poses[t : t + 1, :2].repeat(2, 0)]
    ax.plot(*est.poses[t, :2], "P", color="tab:blue", ms=9, label="estimate (weighted mean)")
    if data.true_poses is not None:
        ax.plot(*data.true_poses[t, :2], "x", color="k", ms=9, mew=2, label="true pose")
        points.append(data.true_poses[t : t + 1, :2].repeat(2, 0))
    lo, hi = np.min([p[0] for p in points], axis=0), np.max([p[1] for p in points], axis=0)
    center, half = (lo + hi) / 2, 0.6 * np.max(hi - lo) + 0.01
    finish_map(ax, title, legend)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    return ax


def plot_weights(weights, ax=None, title: str | None = None):
    """One step's normalised weights, largest first, against the uniform 1/N."""
    ax = _axes(ax)
    weights = np.sort(np.asarray(weights, dtype=float))[::-1]
    n = len(weights)
    ax.bar(np.arange(1, n + 1), weights, width=1.0, color=PARTICLE_COLOR, label="weights, sorted")
    ax.axhline(1.0 / n, color="k", ls="--", lw=1, label="1/N (all equal)")
    ax.set_yscale("log")
    ax.set_xlabel("particle rank")
    ax.set_ylabel("normalised weight")
    ax.set_title(title or f"ESS = {1.0 / np.sum(weights ** 2):.1f} of N = {n}")
    ax.legend(fontsize="small")
    return ax


def plot_ess(est: Estimate, ax=None, threshold: float = 0.5, title: str | None = None):
    """The effective sample size at each step, the resampling threshold and the steps that resampled."""
    ax = _axes(ax)
    ess, resampled = est.info["ess"], est.info["resampled"]
    n = est.info["n_particles"]
    steps = np.arange(len(ess))
    ax.plot(steps, ess, "-", color="tab:blue", lw=1.2, label="ESS after weighting")
    ax.axhline(threshold * n, color="k", ls="--", lw=1, label=f"threshold {threshold:g} N")
    ax.plot(steps[resampled], np.full(resampled.sum(), n), "|", color="tab:red", ms=8,
            label=f"resampled ({resampled.sum()} of {len(ess)} steps)")
    ax.set_yscale("log")
    ax.set_ylim(0.8, 1.6 * n)
    ax.set_xlabel("step")
    ax.set_ylabel("effective sample size [particles]")
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small", loc="lower right")
    return ax


def plot_ancestors(estimates, ax=None, title: str | None = None):
    """Distinct ancestors of the final particles at each step, for one or more estimates."""
    ax = _axes(ax)
    estimates = [estimates] if isinstance(estimates, Estimate) else list(estimates)
    for est in estimates:
        ancestors = est.info["distinct_ancestors"]
        ax.plot(np.arange(len(ancestors)), ancestors, "-", lw=1.5, label=est.method)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("distinct ancestors of the final particles")
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return ax


def plot_accuracy_vs_particles(counts, rmse_runs, reference=None, reference_label: str = "EKF-SLAM",
                               ax=None, title: str | None = None):
    """Pose RMSE against N: every run as a dot, the median as a line, a reference as a band.

    ``rmse_runs`` is (runs, len(counts)); ``reference`` (runs,) the same runs
    by another estimator, drawn as its median and range.
    """
    ax = _axes(ax)
    counts = np.asarray(counts)
    rmse_runs = np.asarray(rmse_runs, dtype=float)
    for row in rmse_runs:
        ax.plot(counts, row, "o", color=PARTICLE_COLOR, alpha=0.4, ms=4)
    ax.plot(counts, np.median(rmse_runs, axis=0), "-o", color=PARTICLE_COLOR, lw=2, label="FastSLAM: median (dots: runs)")
    if reference is not None:
        reference = np.asarray(reference, dtype=float)
        ax.axhline(np.median(reference), color="tab:blue", lw=2, label=f"{reference_label}: median")
        ax.axhspan(reference.min(), reference.max(), color="tab:blue", alpha=0.12, label=f"{reference_label}: range")
    ax.set_xscale("log")
    ax.set_xlabel("number of particles N")
    ax.set_ylabel("pose RMSE [m]")
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return ax
