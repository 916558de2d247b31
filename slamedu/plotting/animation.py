"""Animations: the estimators at work, step by step, as matplotlib ``FuncAnimation``s.

- :func:`ekf_animation`: EKF-SLAM's pose and landmark ellipses through a run (needs
  ``EKFSLAM(model, record_map_at=range(T))``);
- :func:`particle_animation`: FastSLAM's particle cloud through a run (needs
  ``FastSLAM(..., record_particles_at=range(T))``);
- :func:`variational_animation`: the variational fit's iterations, from the snapshots that
  :func:`variational_snapshots` takes (the fit re-run for 0, 1, 2, ... iterations);
- :func:`to_html` / :func:`show`: an animation as matplotlib's JavaScript HTML (play, pause,
  step, a frame slider), made to work offline: matplotlib's template loads its button icons
  from a CDN, these buttons are plain characters instead.

Frames are PNGs embedded in the page, so the size grows with ``max_frames``, the figure
size and ``dpi``: the defaults keep one animation under about a megabyte.
"""
from __future__ import annotations

import re
import warnings

import numpy as np

from ..data import Dataset, Estimate
from .maps import covariance_ellipse, finish_map, plot_landmarks
from .style import DEAD_RECKONING_COLOR, ESTIMATE_COLOR, PARTICLE_COLOR, TRUTH_COLOR, VARIATIONAL_COLOR

EKF_COLOR = ESTIMATE_COLOR


def _frames(n_steps: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` steps, evenly spread, always ending at the last one."""
    if max_frames < 2:
        raise ValueError(f"max_frames: at least 2, got {max_frames}")
    return np.unique(np.linspace(0, n_steps - 1, min(n_steps, max_frames)).round().astype(int))


def _figure(figsize):
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=figsize, layout="constrained")


def _map_limits(ax, data: Dataset, margin: float = 5.0, *extra):
    points = [data.start_pose[None, :2]]
    for array in (data.true_poses, data.true_landmarks, data.dead_reckoning, *extra):
        if array is not None and len(array):
            points.append(np.asarray(array)[:, :2])
    points = np.vstack(points)
    low, high = points.min(0) - margin, points.max(0) + margin
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal", adjustable="box")


def _first_seen(data: Dataset) -> np.ndarray:
    """(M,) the step at which each landmark is first seen (``n_steps`` for never)."""
    first = np.full(data.n_landmarks, data.n_steps)
    np.minimum.at(first, data.obs_landmark, data.obs_step)
    return first


def ekf_animation(estimate: Estimate, data: Dataset, max_frames: int = 40, n_std: float = 2.0,
                  figsize=(6.4, 4.8), interval: int = 250, title: str = "EKF-SLAM, step by step"):
    """The EKF's path, pose ellipse and landmark ellipses after each step (``n_std`` sigma).

    ``estimate`` must come from ``EKFSLAM(model, record_map_at=...)`` with every frame's step
    recorded, e.g. ``record_map_at=range(data.n_steps)``. Landmarks appear when first seen.
    """
    from matplotlib.animation import FuncAnimation

    recorded = estimate.info.get("map_at")
    steps = _frames(estimate.n_steps, max_frames)
    if not recorded or any(int(t) not in recorded for t in steps):
        raise ValueError("estimate: run EKFSLAM(model, record_map_at=range(data.n_steps)) so every frame's map "
                         "is recorded")
    first = _first_seen(data)
    fig, ax = _figure(figsize)

    def draw(frame):
        t = int(steps[frame])
        ax.clear()
        path = np.vstack([data.start_pose, data.true_poses[:t + 1]]) if data.true_poses is not None else None
        if path is not None:
            ax.plot(path[:, 0], path[:, 1], "-", color=TRUTH_COLOR, lw=1.0, label="true path")
        if data.true_landmarks is not None:
            plot_landmarks(data.true_landmarks, ax, size=90)
        estimated = np.vstack([data.start_pose, estimate.poses[:t + 1]])
        ax.plot(estimated[:, 0], estimated[:, 1], "-", color=EKF_COLOR, lw=1.5, label="EKF-SLAM path")
        covariance_ellipse(ax, estimate.poses[t], estimate.pose_covs[t], n_std, color=EKF_COLOR, lw=1.5)
        seen = first <= t
        means, covs = recorded[t], estimate.info["map_covs_at"][t]
        ax.scatter(means[seen, 0], means[seen, 1], marker="D", s=18, color=EKF_COLOR, zorder=6,
                   label="EKF-SLAM landmarks")
        for j in np.flatnonzero(seen):
            covariance_ellipse(ax, means[j], covs[j], n_std, color=EKF_COLOR, lw=0.8, alpha=0.8)
        looked = data.obs_landmark[data.obs_step == t]
        if len(looked) and data.true_poses is not None:
            for j in looked:
                ax.plot(*np.column_stack([data.true_poses[t, :2], means[j]]), "--", color="tab:red", lw=0.7)
        finish_map(ax, f"{title}: step {t} ({n_std:g}-sigma ellipses)", legend=True)
        _map_limits(ax, data)
        ax.legend(loc="upper right", fontsize="x-small")

    animation = FuncAnimation(fig, draw, frames=len(steps), interval=interval, repeat=False)
    animation.title = title  # the alt text of the frames
    return animation


def particle_animation(estimate: Estimate, data: Dataset, max_frames: int = 40, figsize=(9.6, 4.4),
                       interval: int = 250, title: str = "FastSLAM's particles, step by step"):
    """FastSLAM's particle cloud (dot size: weight) after each step: the map, and a close-up of the cloud.

    ``estimate`` must come from ``FastSLAM(..., record_particles_at=range(data.n_steps))``
    (every frame's step recorded). The sets are the ones before that step's resampling.
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    poses_at = estimate.info.get("particle_poses") or {}
    weights_at = estimate.info.get("particle_weights") or {}
    steps = _frames(estimate.n_steps, max_frames)
    if any(int(t) not in poses_at for t in steps):
        raise ValueError("estimate: run FastSLAM(..., record_particles_at=range(data.n_steps)) so every frame's "
                         "particles are recorded")
    ess = estimate.info.get("ess")
    fig, (ax, ax_zoom) = plt.subplots(1, 2, figsize=figsize, layout="constrained")
    def close_up(t):
        """Half the width of frame t's close-up: the cloud and the true pose, with a margin."""
        cloud = poses_at[t][:, :2]
        centre = cloud.mean(0)
        half = 0.75 * float(np.ptp(cloud, axis=0).max())
        if data.true_poses is not None:
            half = max(half, 1.3 * float(np.abs(data.true_poses[t, :2] - centre).max()))
        return centre, max(half, 0.25)

    def draw_cloud(axis, t, label):
        poses, weights = poses_at[t], weights_at[t]
        sizes = 4 + 60 * weights / max(float(weights.max()), 1e-300)
        axis.scatter(poses[:, 0], poses[:, 1], s=sizes, color=PARTICLE_COLOR, alpha=0.6, edgecolors="none", zorder=6,
                     label=label)
        if data.true_poses is not None:
            path = np.vstack([data.start_pose, data.true_poses[:t + 1]])
            axis.plot(path[:, 0], path[:, 1], "-", color=TRUTH_COLOR, lw=1.0, label="true path")
            axis.plot(*data.true_poses[t, :2], "x", color="k", ms=9, mew=2, zorder=7, label="true pose")
        estimated = np.vstack([data.start_pose, estimate.poses[:t + 1]])
        axis.plot(estimated[:, 0], estimated[:, 1], "-", color=PARTICLE_COLOR, lw=1.3, label="FastSLAM path")

    def draw(frame):
        t = int(steps[frame])
        ax.clear()
        ax_zoom.clear()
        if data.dead_reckoning is not None:
            path = np.vstack([data.start_pose, data.dead_reckoning[:t + 1]])
            ax.plot(path[:, 0], path[:, 1], "-", color=DEAD_RECKONING_COLOR, lw=0.8, alpha=0.7, label="dead reckoning")
        if data.true_landmarks is not None:
            plot_landmarks(data.true_landmarks, ax, size=90)
        n = len(poses_at[t])
        draw_cloud(ax, t, f"{n} particles (size: weight)")
        finish_map(ax, f"step {t}" + (f", effective sample size {ess[t]:.0f} of {n}" if ess is not None else ""))
        ax.legend(loc="upper right", fontsize="x-small")
        _map_limits(ax, data)
        draw_cloud(ax_zoom, t, "particles")
        centre, half = close_up(t)
        finish_map(ax_zoom, f"close-up, {2 * half:.2g} m across (the scale changes)", legend=False)
        ax_zoom.set_xlim(centre[0] - half, centre[0] + half)
        ax_zoom.set_ylim(centre[1] - half, centre[1] + half)
        ax_zoom.set_aspect("equal", adjustable="box")
        fig.suptitle(title)

    animation = FuncAnimation(fig, draw, frames=len(steps), interval=interval, repeat=False)
    animation.title = title
    return animation


def variational_snapshots(smoother_factory, data: Dataset, iterations) -> list[tuple[int, Estimate]]:
    """The fit after each number of ``iterations``: ``[(k, estimate), ...]``.

    ``smoother_factory(k)`` builds the smoother limited to ``k`` iterations, e.g.
    ``lambda k: se.VariationalSmoother(model, family="structured", max_iterations=k, seed=0,
    progress=False)``; each snapshot is a fresh run with the same seed, so snapshot ``k`` is the
    fit's state after its ``k``-th iteration. (The runs that stop before convergence warn; the
    warnings are expected here and silenced.)
    """
    snapshots = []
    for k in iterations:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            snapshots.append((int(k), smoother_factory(int(k)).run(data)))
    return snapshots


def variational_animation(snapshots, data: Dataset, n_std: float = 2.0, figsize=(9.6, 4.2), interval: int = 600,
                          title: str = "The variational fit, iteration by iteration"):
    """Left: q's mean path and landmark ellipses after each snapshot; right: the ELBO so far.

    ``snapshots`` from :func:`variational_snapshots`. The ELBO panel plots each snapshot's
    ``info["elbo"]`` (nats) against its iteration count.
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    if len(snapshots) < 2:
        raise ValueError("snapshots: need at least two (iteration, estimate) pairs")
    counts = np.array([k for k, _ in snapshots])
    elbos = np.array([est.info.get("elbo", np.nan) for _, est in snapshots], float)
    seen = np.zeros(data.n_landmarks, bool)
    seen[np.unique(data.obs_landmark)] = True
    fig, (ax, ax_elbo) = plt.subplots(1, 2, figsize=figsize, layout="constrained", width_ratios=(1.3, 1))

    def draw(frame):
        k, est = snapshots[frame]
        ax.clear()
        ax_elbo.clear()
        if data.true_poses is not None:
            path = np.vstack([data.start_pose, data.true_poses])
            ax.plot(path[:, 0], path[:, 1], "-", color=TRUTH_COLOR, lw=1.0, label="true path")
        if data.true_landmarks is not None:
            plot_landmarks(data.true_landmarks, ax, size=90)
        path = np.vstack([data.start_pose, est.poses])
        ax.plot(path[:, 0], path[:, 1], "-", color=VARIATIONAL_COLOR, lw=1.5, label="mean of q: path")
        for t in range(0, est.n_steps, max(1, est.n_steps // 12)):
            covariance_ellipse(ax, est.poses[t], est.pose_covs[t], n_std, color=VARIATIONAL_COLOR, lw=0.7, alpha=0.7)
        ax.scatter(est.landmarks[seen, 0], est.landmarks[seen, 1], marker="D", s=18, color=VARIATIONAL_COLOR,
                   zorder=6, label="mean of q: landmarks")
        for j in np.flatnonzero(seen):
            covariance_ellipse(ax, est.landmarks[j], est.landmark_covs[j], n_std, color=VARIATIONAL_COLOR, lw=0.7)
        finish_map(ax, f"after {k} iteration{'s' if k != 1 else ''}", legend=True)
        _map_limits(ax, data, 5.0, *[e.poses for _, e in snapshots])
        ax.legend(loc="upper right", fontsize="x-small")
        finite = np.isfinite(elbos)
        ax_elbo.plot(counts[finite], elbos[finite], "-", color="0.75", lw=1.0)
        ax_elbo.plot(counts[:frame + 1], elbos[:frame + 1], "o-", color=VARIATIONAL_COLOR, ms=4, label="ELBO")
        ax_elbo.set_yscale("symlog", linthresh=max(1.0, float(np.nanmin(np.abs(elbos[finite]))) if finite.any() else 1.0))
        ax_elbo.set_xlabel("iterations")
        ax_elbo.set_ylabel("ELBO [nats]")
        ax_elbo.set_title("the objective climbs")
        ax_elbo.legend(loc="lower right", fontsize="small")
        fig.suptitle(title)

    animation = FuncAnimation(fig, draw, frames=len(snapshots), interval=interval, repeat=False)
    animation.title = title
    return animation


# matplotlib's player draws its buttons with Font Awesome from a CDN; these characters need nothing
_ICONS = {  # characters every system font has (DejaVu, Liberation, the web-safe fonts)
    "fa fa-minus": "−", "fa fa-fast-backward": "|◀◀", "fa fa-step-backward": "◀|",
    "fa fa-play fa-flip-horizontal": "◀", "fa fa-pause": "❚❚", "fa fa-play": "▶",
    "fa fa-step-forward": "|▶", "fa fa-fast-forward": "▶▶|", "fa fa-plus": "+",
}
_CDN_LINK = re.compile(r"<link[^>]*font-awesome[^>]*>\s*", re.IGNORECASE)
_ICON = re.compile(r'<i class="(fa [^"]+)"></i>')


def to_html(animation, alt: str | None = None, dpi: int = 72, frame_format: str = "jpeg", max_mb: float = 4.0) -> str:
    """The animation as self-contained JavaScript HTML: play, pause, step, a slider; nothing from the network.

    ``alt`` labels the frames for screen readers (default: the animation's title). Frames are
    JPEG by default (about two thirds the size of PNG for these figures). The figure is closed
    afterwards, so a notebook shows the player and not a stray still.
    """
    import matplotlib as mpl
    import matplotlib.pyplot as plt

    fig = animation._fig
    with mpl.rc_context({"savefig.dpi": dpi, "animation.embed_limit": max_mb, "animation.frame_format": frame_format}):
        html = animation.to_jshtml()
    plt.close(fig)
    if alt is None:
        alt = getattr(animation, "title", None) or next((ax.get_title() for ax in fig.axes if ax.get_title()),
                                                        "animation")
    html = _CDN_LINK.sub("", html)
    html = _ICON.sub(lambda m: f'<span aria-hidden="true">{_ICONS.get(m[1], "·")}</span>', html)
    escaped = alt.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
    # off-glb: the site's click-to-zoom leaves the player's frame alone
    html = re.sub(r'<img id="(_anim_img[0-9a-f]+)"', lambda m: f'<img class="off-glb" alt="{escaped}" id="{m[1]}"',
                  html, count=1)
    return f'<div class="slamedu-animation">{html}</div>'


def show(animation, alt: str | None = None, **kwargs):
    """Display the animation in a notebook (``IPython.display.HTML`` of :func:`to_html`)."""
    from IPython.display import HTML

    return HTML(to_html(animation, alt=alt, **kwargs))


__all__ = ["ekf_animation", "particle_animation", "show", "to_html", "variational_animation",
           "variational_snapshots"]
