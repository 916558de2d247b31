"""The experiments layer, above the estimators: every estimator on the same data, and how they scale.

- :mod:`~slamedu.experiments.comparison`: ``compare`` (``slamedu compare``, ``make demo``).
- :mod:`~slamedu.experiments.bench`: the scaling sweep (``slamedu bench``).

Both iterate over the estimator registry (:mod:`slamedu.estimators.registry`).
"""
from . import bench
from .comparison import compare

__all__ = ["bench", "compare"]
