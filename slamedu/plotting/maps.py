"""Figures: the world, estimates with their uncertainty, and error curves.

Every function draws on a given ``ax`` (or makes one) and returns it, so lessons
can compose panels. Maps always use equal aspect and labelled axes in metres.
"""
from __future__ import annotations

import numpy as np

from ..data import Dataset, Estimate
from .style import DEAD_RECKONING_COLOR, DEAD_RECKONING_LINESTYLE, RAY_COLOR, TRUTH_COLOR
from .style import axes as _axes


def landmark_colors(n_landmarks: int):
    """One colour per landmark, the same in every figure."""
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab10" if n_landmarks <= 10 else "viridis")
    return [cmap(j if n_landmarks <= 10 else j / max(n_landmarks - 1, 1)) for j in range(n_landmarks)]


def finish_map(ax, title: str | None = None, legend: bool = True):
    """Equal aspect, axis labels in metres, a legend, an optional title."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(loc="best", fontsize="small")
    return ax


def plot_world(data: Dataset, ax=None, rays: bool = True, dead_reckoning: bool = True,
               max_rays: int = 400, title: str | None = None, legend: bool = True):
    """The seed's first figure, done right: landmarks, true path, dead reckoning, measurement rays.

    Rays are drawn from the true pose at which each measurement was taken, to
    the point the measured range and bearing give (at most ``max_rays``, evenly
    thinned, so long runs stay readable).
    """
    ax = _axes(ax)
    if rays and data.n_obs and data.true_poses is not None:
        keep = np.linspace(0, data.n_obs - 1, min(data.n_obs, max_rays)).round().astype(int)
        poses = data.true_poses[data.obs_step[keep]]
        z = data.obs_z[keep]
        ends = poses[:, :2] + z[:, :1] * np.column_stack([np.cos(poses[:, 2] + z[:, 1]), np.sin(poses[:, 2] + z[:, 1])])
        segments = np.stack([poses[:, :2], ends], 1)
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(segments, colors=RAY_COLOR, linestyles="--", linewidths=0.7, alpha=0.35,
                                         label="range-bearing measurements"))
    if data.true_poses is not None:
        path = np.vstack([data.start_pose, data.true_poses])
        ax.plot(path[:, 0], path[:, 1], "-o", color=TRUTH_COLOR, ms=2.5, lw=1.2, label="true path")
    if dead_reckoning and data.dead_reckoning is not None:
        path = np.vstack([data.start_pose, data.dead_reckoning])
        ax.plot(path[:, 0], path[:, 1], DEAD_RECKONING_LINESTYLE, marker="o", color=DEAD_RECKONING_COLOR, ms=2.5,
                lw=1.0, alpha=0.8, label="dead reckoning (controls only)")
    ax.plot(*data.start_pose[:2], "s", color="k", ms=7, label="start")
    if data.true_landmarks is not None:
        plot_landmarks(data.true_landmarks, ax)
    return finish_map(ax, title, legend)


#: Maps with at most this many landmarks write each landmark's number beside it.
MAX_NUMBERED_LANDMARKS = 30


def plot_landmarks(landmarks, ax=None, label: str = "landmarks (true)", size: float = 180, numbers=None):
    """True landmarks as stars, one colour each (up to ten), the seed's convention.

    ``numbers``: write each landmark's index j (as in ``obs_landmark``) beside it; by default
    when there are at most ``MAX_NUMBERED_LANDMARKS``.
    """
    ax = _axes(ax)
    landmarks = np.asarray(landmarks)
    colors = landmark_colors(len(landmarks)) if len(landmarks) <= 10 else "goldenrod"
    ax.scatter(landmarks[:, 0], landmarks[:, 1], marker="*", s=size if len(landmarks) <= 10 else 60,
               c=colors, edgecolors="k", linewidths=0.5, zorder=5, label=label)
    if numbers is None:
        numbers = len(landmarks) <= MAX_NUMBERED_LANDMARKS
    if numbers:
        for j, (x, y) in enumerate(landmarks):
            ax.annotate(str(j), (x, y), xytext=(5, 5), textcoords="offset points", fontsize=8, color="0.1",
                        zorder=7)
    return ax


def covariance_ellipse(ax, mean, cov, n_std: float = 2.0, **kwargs):
    """Draw the ``n_std``-sigma ellipse of a 2-D Gaussian; returns the patch."""
    from matplotlib.patches import Ellipse

    cov = np.asarray(cov)[:2, :2]
    eigenvalues, eigenvectors = np.linalg.eigh(cov)
    eigenvalues = np.clip(eigenvalues, 0.0, None)
    angle = np.degrees(np.arctan2(eigenvectors[1, 1], eigenvectors[0, 1]))
    width, height = 2 * n_std * np.sqrt(eigenvalues[::-1])
    kwargs.setdefault("fill", False)
    patch = Ellipse(tuple(np.asarray(mean)[:2]), width, height, angle=angle, **kwargs)
    ax.add_patch(patch)
    return patch


def plot_estimate(est: Estimate, ax=None, color: str = "tab:blue", ellipses_every: int | None = None,
                  n_std: float = 2.0, label: str | None = None, landmark_ellipses: bool = True,
                  start_pose=None, landmark_observed=None):
    """An estimated path and map with ``n_std``-sigma ellipses (positions only).

    ``ellipses_every`` draws a pose ellipse every so many steps (default: about
    twenty along the path). ``landmark_observed`` (M,) bool, e.g.
    ``data.landmark_observed``, leaves out landmarks never seen: their estimate
    is the prior, whose ellipse would dwarf the map; it is ignored for an estimate with a map of its
    own (unknown association: every landmark it kept was seen, and it need not have M of them).
    """
    ax = _axes(ax)
    label = label or est.method
    poses = est.poses if start_pose is None else np.vstack([start_pose, est.poses])
    ax.plot(poses[:, 0], poses[:, 1], "-", color=color, lw=1.5, label=f"{label}: path")
    every = ellipses_every or max(1, est.n_steps // 20)
    for t in range(every - 1, est.n_steps, every):
        covariance_ellipse(ax, est.poses[t], est.pose_covs[t], n_std, color=color, lw=0.8, alpha=0.7)
    own_map = "association" in est.info
    shown = (np.ones(est.n_landmarks, bool) if landmark_observed is None or own_map
             else np.asarray(landmark_observed, bool))
    ax.scatter(est.landmarks[shown, 0], est.landmarks[shown, 1], marker="D", s=25, color=color, zorder=6,
               label=f"{label}: landmarks ({n_std:g}σ ellipses)")
    if landmark_ellipses:
        for mean, cov in zip(est.landmarks[shown], est.landmark_covs[shown]):
            covariance_ellipse(ax, mean, cov, n_std, color=color, lw=1.0)
    return ax
