"""One style table: the colours and markers every figure uses.

The truth is dark, dead reckoning a dashed grey (never a colour an estimator uses), and each
estimator has the colour its module registered (:mod:`slamedu.estimators.registry`), so an
estimator looks the same in every lesson, in ``slamedu compare`` and in ``slamedu bench``.
"""
from __future__ import annotations

TRUTH_COLOR = "0.15"
DEAD_RECKONING_COLOR = "0.55"
DEAD_RECKONING_LINESTYLE = "--"
RAY_COLOR = "tab:red"
PARTICLE_COLOR = "tab:orange"
#: One estimate drawn alone (its path, ellipses and map), and a variational fit in its animation.
ESTIMATE_COLOR = "tab:blue"
VARIATIONAL_COLOR = "tab:purple"
START_MARKER = "s"
LANDMARK_MARKER = "*"
ESTIMATED_LANDMARK_MARKER = "D"
#: Variational families in the ELBO and variance figures.
FAMILY_COLORS = {"mean-field": "tab:purple", "structured": "tab:red", "full-rank": "tab:brown",
                 "laplace": "tab:green", "seed": "0.4"}


def method_color(name: str, fallback: str = "tab:blue") -> str:
    """The registered colour of estimator ``name`` (a registry key such as ``ekf``)."""
    from ..estimators import registry

    try:
        return registry.get(name).color
    except ValueError:
        return fallback


def method_label(name: str) -> str:
    """What estimator ``name`` (a registry key such as ``ekf``) is called in tables and figures: its
    registered label (``"EKF-SLAM"``); a name the registry does not know is shown as it is."""
    from ..estimators import registry

    try:
        return registry.get(name).label
    except ValueError:
        return name


def axes(ax, figsize=(7, 6)):
    """``ax``, or a new one when it is None."""
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=figsize)
    return ax
