"""The estimators, one module each; every one registers itself in :mod:`~slamedu.estimators.registry`.

``names()`` lists the registered names (``ekf``, ``fastslam``, ...), ``get(name)`` returns
an :class:`~slamedu.estimators.registry.EstimatorSpec` (kind, label, colour, how it is built).
"""
from .registry import EstimatorSpec, Options, get, names, parse_methods, register, specs

__all__ = ["EstimatorSpec", "Options", "get", "names", "parse_methods", "register", "specs"]
