"""The site's figures, drawn from the package at build time (never hand-made images).

The docs hook (docs/hooks/site.py) calls :func:`figures` on every build, so the
home page always shows what the current code does. Run it by hand to look at them:

    .venv/bin/python docs/make_figures.py /tmp/figures
"""
from __future__ import annotations

import io
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import slamedu as se  # noqa: E402
from slamedu import plotting  # noqa: E402


def _draw(ax, est, data, color: str, every: int = 8):
    """An estimate over the truth: path with 2-sigma pose ellipses, observed landmarks with theirs."""
    plotting.plot_world(data, ax=ax, rays=False, legend=False)
    path = np.vstack([data.start_pose, est.poses])
    ax.plot(path[:, 0], path[:, 1], "-", color=color, lw=1.6, label="estimated path")
    for t in range(every - 1, est.n_steps, every):
        plotting.covariance_ellipse(ax, est.poses[t], est.pose_covs[t], 2.0, color=color, lw=0.8, alpha=0.8)
    seen = data.landmark_observed  # never-seen landmarks keep the 100 m prior: nothing to draw
    ax.scatter(*est.landmarks[seen].T, marker="D", s=22, color=color, zorder=6,
               label="estimated landmarks (2σ ellipses)")
    for mean, cov in zip(est.landmarks[seen], est.landmark_covs[seen]):
        plotting.covariance_ellipse(ax, mean, cov, 2.0, color=color, lw=1.0)


def hero() -> Figure:
    """The home page's figure: one run, filtered (EKF-SLAM) and smoothed (Gauss-Newton), side by side."""
    world = se.scenarios.circuit(160, 40, seed=3, motion_std=(0.1, 0.1, 0.02))
    data = se.simulate(world, seed=3)
    model = world.model()
    runs = [("Filter: EKF-SLAM", "tab:blue", se.EKFSLAM(model, progress=False).run(data)),
            ("Smoother: Gauss-Newton + Laplace", "tab:purple",
             se.GaussNewtonSmoother(model, progress=False).run(data))]
    fig = Figure(figsize=(12, 5.6), dpi=110, layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (name, color, est) in zip(axes, runs):
        _draw(ax, est, data, color)
        summary = se.metrics.summary(est, data)
        plotting.finish_map(ax, title=f"{name}\npose RMSE {summary['pose_rmse']:.2f} m, "
                                      f"landmark RMSE {summary['landmark_rmse']:.2f} m", legend=False)
    # the same window on both panels, so the two can be compared by eye
    xlim = (min(a.get_xlim()[0] for a in axes), max(a.get_xlim()[1] for a in axes))
    ylim = (min(a.get_ylim()[0] for a in axes), max(a.get_ylim()[1] for a in axes))
    for ax in axes:
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(xlim)
        ax.set_ylim(ylim)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize="small", frameon=False)
    return fig


def layout() -> Figure:
    """The package's rooms and their imports (the page "The house"), read from the code now."""
    return _local_module(Path(__file__).resolve().parent.parent / "tools" / "layout.py").draw()


def _local_module(path: Path):
    import importlib.util

    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def figures() -> dict[str, bytes]:
    """``{site path: PNG bytes}`` for every generated figure."""
    out = {}
    for name, make in (("assets/figures/hero.png", hero), ("assets/figures/layout.png", layout)):
        buffer = io.BytesIO()
        make().savefig(buffer, format="png")
        out[name] = buffer.getvalue()
    return out


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "figures")
    for name, png in figures().items():
        path = target / Path(name).name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(png)
        print(path)
