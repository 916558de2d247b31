"""The experiments layer, above the estimators: every estimator on the same data, and how they scale.

- :mod:`~slamedu.experiments.comparison`: ``compare`` (``slamedu compare``, ``make demo``).
- :mod:`~slamedu.experiments.bench`: the scaling sweep (``slamedu bench``).
- :mod:`~slamedu.experiments.montecarlo`: ``study``, every estimator over many simulated worlds, on
  every core (joblib) or on a dask cluster, the same numbers whatever the engine (``slamedu study``).

Both iterate over the estimator registry (:mod:`slamedu.estimators.registry`).
"""
from . import bench, montecarlo
from .comparison import compare
from .montecarlo import run_worlds, study

__all__ = ["bench", "compare", "montecarlo", "run_worlds", "study"]
