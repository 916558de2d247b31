"""The figures of the experiments layer: every estimate side by side, and the scaling sweep."""
from __future__ import annotations

import numpy as np

from .. import metrics
from ..data import Dataset
from .maps import finish_map, plot_estimate, plot_landmarks
from .style import DEAD_RECKONING_COLOR, DEAD_RECKONING_LINESTYLE, TRUTH_COLOR, method_color, method_label


def plot_comparison(data: Dataset, estimates: dict, n_std: float = 2.0, title: str | None = None):
    """One map per estimate (truth, dead reckoning, the estimate with its ellipses), and the errors.

    ``estimates`` maps registry names (e.g. ``ekf``) to estimates, as ``se.compare`` returns them.
    With ground truth, one more panel draws every estimate's position error against the step,
    so a grid of three columns has no empty panel for five estimators; other empty cells are
    removed.
    """
    import matplotlib.pyplot as plt

    n_maps = len(estimates)
    if n_maps == 0:
        raise ValueError("estimates: nothing to plot (an empty dict)")
    n_panels = n_maps + (1 if data.has_truth else 0)
    cols = min(n_panels, 3)
    rows = int(np.ceil(n_panels / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.4 * cols, 5.0 * rows), squeeze=False)
    flat = axes.ravel()
    for ax, (method, est) in zip(flat, estimates.items()):
        if data.true_poses is not None:
            path = np.vstack([data.start_pose, data.true_poses])
            ax.plot(path[:, 0], path[:, 1], "-", color=TRUTH_COLOR, lw=1.0, label="true path")
        if data.dead_reckoning is not None:
            path = np.vstack([data.start_pose, data.dead_reckoning])
            ax.plot(path[:, 0], path[:, 1], DEAD_RECKONING_LINESTYLE, color=DEAD_RECKONING_COLOR, lw=0.9,
                    label="dead reckoning")
        plot_estimate(est, ax, color=method_color(method), n_std=n_std, label="estimate",
                      start_pose=data.start_pose, landmark_observed=data.landmark_observed)
        if data.true_landmarks is not None:
            plot_landmarks(data.true_landmarks, ax)
        summary = ""
        if data.has_truth:
            row = metrics.summary(est, data)
            summary = f"\npose RMSE {row['pose_rmse']:.2f} m, map RMSE {row['landmark_rmse']:.2f} m"
        finish_map(ax, f"{est.method} ({est.kind}){summary}", legend=False)
    if data.has_truth:
        ax = flat[n_maps]
        steps = np.arange(data.n_steps)
        dead = np.linalg.norm(data.dead_reckoning[:, :2] - data.true_poses[:, :2], axis=1)
        ax.plot(steps, dead, DEAD_RECKONING_LINESTYLE, color=DEAD_RECKONING_COLOR, lw=1.0, label="dead reckoning")
        curves = [dead]
        for method, est in estimates.items():
            curves.append(metrics.position_errors(est, data))
            ax.plot(steps, curves[-1], "-", color=method_color(method), lw=1.2, label=f"{est.method} ({est.kind})")
        ax.set(xlabel="step t", ylabel="position error [m]", title="position error against the step")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        values = np.concatenate(curves)
        low, high = values[values > 0].min(), values.max()
        ax.set_ylim(low / 1.5, high * (high / low) ** 0.7)  # the top of the log axis left free for the legend
        ax.legend(fontsize="x-small", loc="upper center", ncol=2, framealpha=0.8)
    for ax in flat[n_panels:]:
        fig.delaxes(ax)
    handles, labels = flat[0].get_legend_handles_labels()
    fig.legend(handles, [label.replace("estimate: ", "estimated ") for label in labels], loc="lower center", ncol=len(labels),
               fontsize="small", frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97 if title else 1))  # room for the title above the panels' own
    return fig


def plot_scaling(rows, memory: bool = True):
    """Log-log panels: time (and peak memory) against T and against M, fitted slopes in the legend."""
    import matplotlib.pyplot as plt

    from ..experiments.bench import fit_slopes

    quantities = (("time_s", "run time [s]"), ("peak_mb", "peak memory [MB]"))[: 2 if memory else 1]
    fig, axes = plt.subplots(len(quantities), 2, figsize=(11, 5.5 * len(quantities)), squeeze=False)
    for col, (axis, size, label) in enumerate((("T", "n_steps", "steps T"), ("M", "n_landmarks", "landmarks M"))):
        for row, (quantity, ylabel) in enumerate(quantities):
            ax = axes[row, col]
            slopes = fit_slopes(rows, quantity)
            for method in dict.fromkeys(r["method"] for r in rows):
                chosen = [r for r in rows if r["method"] == method and r["sweep"] == axis]
                x = [r[size] for r in chosen]
                y = [max(r[quantity], 1e-3) for r in chosen]
                slope = slopes[(method, axis)]
                shown = f"slope {slope:.2f}" if np.isfinite(slope) else "too small to fit"
                ax.loglog(x, y, "o-", color=method_color(method), label=f"{method_label(method)} ({shown})")
            other = [r for r in rows if r["sweep"] == axis]
            fixed = other[0]["n_landmarks"] if axis == "T" else other[0]["n_steps"]
            ax.set(xlabel=label, ylabel=ylabel,
                   title=f"{ylabel.split(' [')[0]} against {label.split()[1]} ({'M' if axis == 'T' else 'T'} = {fixed})")
            sizes = sorted({r[size] for r in other})
            ax.set_xticks(sizes, [str(v) for v in sizes])
            ax.xaxis.set_minor_formatter(plt.NullFormatter())
            ax.grid(True, which="both", alpha=0.3)
            # below the panel, off the curves (the slopes are the legend's point)
            ax.legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.tight_layout()
    return fig
