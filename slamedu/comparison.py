"""Every estimator on the same data: ``compare`` and the figure of all estimates.

This is what ``slamedu compare`` and ``make demo`` run. Methods are named:

========================  ==============================================================
``ekf``                   EKF-SLAM (filter)
``fastslam``              FastSLAM 1.0 particle filter (filter)
``vi-mean-field``         variational smoother, mean-field Gaussian (smoother)
``vi-structured``         variational smoother, sparse structured Gaussian (smoother)
``gauss-newton``          Gauss-Newton MAP with Laplace covariances (smoother)
========================  ==============================================================
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import metrics
from .data import Dataset
from .models import SlamModel
from .validation import positive_int

METHODS = ("ekf", "fastslam", "vi-mean-field", "vi-structured", "gauss-newton")
COLORS = {"ekf": "tab:blue", "fastslam": "tab:orange", "vi-mean-field": "tab:purple",
          "vi-structured": "tab:red", "gauss-newton": "tab:green"}


@dataclass(frozen=True)
class CompareOptions:
    """Settings shared by the estimators of a comparison."""

    n_particles: int = 200
    seed: int = 0
    progress: bool = True
    #: Where the smoothers start: "ekf" (from an EKF-SLAM estimate of the same data) or "dead-reckoning".
    initial: str = "ekf"


def parse_methods(methods) -> list[str]:
    """``"ekf,fastslam"`` or a list, checked against ``METHODS``; ``"all"`` or None for every method."""
    if methods is None or methods == "all":
        return list(METHODS)
    names = [m.strip() for m in methods.split(",")] if isinstance(methods, str) else list(methods)
    unknown = [m for m in names if m not in METHODS]
    if unknown or not names:
        raise ValueError(f"methods: unknown method(s) {unknown or names}, expected a comma-separated "
                         f"subset of {', '.join(METHODS)}")
    return names


SMOOTHERS = ("vi-mean-field", "vi-structured", "gauss-newton")
INITIALS = ("ekf", "dead-reckoning")


def make_estimator(method: str, model: SlamModel, options: CompareOptions = CompareOptions(), start=None):
    """The estimator object for ``method`` (imported on demand: torch loads only for the VI ones).

    ``start`` is an Estimate the smoothers start from (None: dead reckoning and first sightings).
    """
    import slamedu as se

    start = "dead-reckoning" if start is None else start
    if method == "ekf":
        return se.EKFSLAM(model, progress=options.progress)
    if method == "fastslam":
        return se.FastSLAM(model, n_particles=positive_int("n_particles", options.n_particles),
                           seed=options.seed, progress=options.progress)
    if method == "vi-mean-field":
        return se.VariationalSmoother(model, family="mean-field", initial=start, seed=options.seed,
                                      progress=options.progress)
    if method == "vi-structured":
        return se.VariationalSmoother(model, family="structured", initial=start, seed=options.seed,
                                      progress=options.progress)
    if method == "gauss-newton":
        return se.GaussNewtonSmoother(model, initial=start, progress=options.progress)
    raise ValueError(f"methods: unknown method {method!r}, expected one of {', '.join(METHODS)}")


def compare(data: Dataset, model: SlamModel, methods=None, *, n_particles: int = 200, seed: int = 0,
            progress: bool = True, initial: str = "ekf"):
    """Run each method on ``data``; returns ``(estimates: dict, rows: list of summary dicts)``.

    ``methods`` is a list or a comma-separated string of names from ``METHODS``
    (default: all). The smoothers start from an EKF-SLAM estimate of the same
    data (``initial="ekf"``, the EKF's run time not counted in theirs) or from
    dead reckoning and first sightings (``initial="dead-reckoning"``): on long
    runs with heading noise, a Gauss-Newton solve from dead reckoning can stall
    in a wrong local optimum. The rows start with dead reckoning, the baseline
    every method must beat, when the data has ground truth.
    """
    if initial not in INITIALS:
        raise ValueError(f"initial: unknown value {initial!r}, expected one of {', '.join(INITIALS)}")
    options = CompareOptions(n_particles=n_particles, seed=seed, progress=progress, initial=initial)
    if not isinstance(data, Dataset):
        raise TypeError(f"data: expected a Dataset, got {type(data).__name__}")
    model.check_dataset(data)
    estimates, rows = {}, []
    if data.has_truth:
        rows.append({**metrics.dead_reckoning_summary(data), "kind": "-"})
    methods = parse_methods(methods)
    start = None
    if initial == "ekf" and any(m in SMOOTHERS for m in methods):
        start = make_estimator("ekf", model, replace(options, progress=False)).run(data)
    for method in methods:
        estimate = start if method == "ekf" and start is not None else \
            make_estimator(method, model, options, start if method in SMOOTHERS else None).run(data)
        estimates[method] = estimate
        if data.has_truth:
            rows.append({**metrics.summary(estimate, data), "method": method})
    return estimates, rows


def plot_comparison(data: Dataset, estimates: dict, n_std: float = 2.0, title: str | None = None):
    """One panel per estimate: the truth, dead reckoning, and the estimate with its ellipses."""
    import matplotlib.pyplot as plt

    from .plotting import finish_map, plot_estimate, plot_landmarks

    n = len(estimates)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.8 * rows), squeeze=False)
    for ax, (method, est) in zip(axes.ravel(), estimates.items()):
        if data.true_poses is not None:
            path = np.vstack([data.start_pose, data.true_poses])
            ax.plot(path[:, 0], path[:, 1], "-", color="0.2", lw=1.0, label="true path")
        if data.dead_reckoning is not None:
            path = np.vstack([data.start_pose, data.dead_reckoning])
            ax.plot(path[:, 0], path[:, 1], "-", color="tab:green", lw=0.8, alpha=0.5, label="dead reckoning")
        plot_estimate(est, ax, color=COLORS.get(method, "tab:blue"), n_std=n_std, label=method,
                      start_pose=data.start_pose, landmark_observed=data.landmark_observed)
        if data.true_landmarks is not None:
            plot_landmarks(data.true_landmarks, ax)
        summary = ""
        if data.has_truth:
            row = metrics.summary(est, data)
            summary = f"\npose RMSE {row['pose_rmse']:.2f} m, map RMSE {row['landmark_rmse']:.2f} m"
        finish_map(ax, f"{method} ({est.kind}){summary}", legend=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, [label.split(": ")[-1] for label in labels], loc="lower center", ncol=len(labels),
               fontsize="small", frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig
