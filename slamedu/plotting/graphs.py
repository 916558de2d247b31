"""Factor graphs drawn: the unknowns as circles, each factor as a small square joined to the unknowns it ties.

A factor is one term of the negative log posterior (a motion step, a measurement, a prior); the
least-squares problem is the sum of its factors, and the graph shows which unknowns each term
touches, so it shows the sparsity of the information matrix too.
"""
from __future__ import annotations

import numpy as np

from .style import axes

#: Factor kinds and their colours.
FACTOR_COLORS = {"prior": "0.35", "motion": "tab:blue", "measurement": "tab:red"}
#: Where a factor of one unknown sits, from its unknown: a prior to the left, a measurement below.
_BESIDE = {"prior": np.array([-0.9, 0.0]), "measurement": np.array([0.0, -0.7])}


def plot_factor_graph(variables: dict, factors: list, ax=None, title: str | None = None):
    """Draw a factor graph.

    ``variables``: ``{name: (x, y)}``, where each unknown is drawn; ``factors``: a list of
    ``(kind, [names])`` with ``kind`` one of :data:`FACTOR_COLORS` (a factor of one unknown is drawn
    beside it, below; of two or more, at their centroid). Returns the axes.
    """
    ax = axes(ax, figsize=(9, 3))
    drawn = [np.asarray(p, dtype=float) for p in variables.values()]
    for kind, names in factors:
        if kind not in FACTOR_COLORS:
            raise ValueError(f"factors: unknown kind {kind!r}, expected one of {sorted(FACTOR_COLORS)}")
        missing = [n for n in names if n not in variables]
        if missing:
            raise ValueError(f"factors: {kind} factor names unknowns not in variables: {missing}")
        points = np.array([variables[n] for n in names], dtype=float)
        where = points.mean(0) + (_BESIDE.get(kind, _BESIDE["measurement"]) if len(points) == 1 else 0.0)
        drawn.append(where)
        for point in points:
            ax.plot([where[0], point[0]], [where[1], point[1]], "-", color="0.6", lw=0.8, zorder=1)
        ax.plot(*where, "s", ms=7, color=FACTOR_COLORS[kind], zorder=3)
    for name, (x, y) in variables.items():
        ax.plot(x, y, "o", ms=22, mfc="white", mec="0.2", zorder=2)
        ax.text(x, y, name, ha="center", va="center", fontsize=9, zorder=4)
    for kind, color in FACTOR_COLORS.items():
        if any(k == kind for k, _ in factors):
            ax.plot([], [], "s", color=color, label=f"{kind} factor")
    ax.plot([], [], "o", mfc="white", mec="0.2", label="unknown")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small", frameon=False)
    ax.set_aspect("equal")
    drawn = np.array(drawn)
    ax.set_xlim(drawn[:, 0].min() - 0.8, drawn[:, 0].max() + 0.8)  # room for the circles' radius
    ax.set_ylim(drawn[:, 1].min() - 0.6, drawn[:, 1].max() + 0.6)
    ax.axis("off")
    if title:
        ax.set_title(title)
    return ax


def chain_graph(n_steps: int, measured) -> tuple[dict, list]:
    """``(variables, factors)`` of a chain x_1..x_T: the prior on x_1, a motion factor between neighbours,
    a measurement factor on each step in ``measured`` (booleans, one a step)."""
    variables = {f"$x_{{{t + 1}}}$": (1.6 * t, 0.0) for t in range(n_steps)}
    names = list(variables)
    factors = [("prior", [names[0]])]
    factors += [("motion", [names[t - 1], names[t]]) for t in range(1, n_steps)]
    factors += [("measurement", [names[t]]) for t in range(n_steps) if measured[t]]
    return variables, factors


def slam_graph(data, n_steps: int | None = None) -> tuple[dict, list]:
    """``(variables, factors)`` of a SLAM run's first ``n_steps`` steps: the poses in a row, the landmarks
    they see above them, the motion factors between poses and one factor per range-bearing measurement."""
    n_steps = data.n_steps if n_steps is None else int(n_steps)
    variables = {f"$s_{{{t}}}$": (1.6 * t, 0.0) for t in range(n_steps)}
    rows = np.flatnonzero(data.obs_step < n_steps)
    seen = list(dict.fromkeys(int(j) for j in data.obs_landmark[rows]))
    span = 1.6 * (n_steps - 1)
    for i, j in enumerate(seen):
        variables[f"$m_{{{j}}}$"] = (span * (i + 0.5) / max(len(seen), 1), 2.6)
    factors = [("prior", ["$s_{0}$"])]
    factors += [("motion", [f"$s_{{{t - 1}}}$", f"$s_{{{t}}}$"]) for t in range(1, n_steps)]
    factors += [("measurement", [f"$s_{{{int(data.obs_step[k])}}}$", f"$m_{{{int(data.obs_landmark[k])}}}$"])
                for k in rows]
    return variables, factors
