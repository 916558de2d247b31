"""slamedu: filtering versus smoothing, taught through 2-D landmark SLAM.

>>> import slamedu as se
>>> world = se.scenarios.seed()
>>> data = se.simulate(world, seed=0)
>>> est = se.EKFSLAM(world.model(matched=True)).run(data)   # doctest: +SKIP

The estimator classes (``se.EKFSLAM``, ``se.FastSLAM``, ...) are the ones registered in
:mod:`slamedu.estimators.registry`; they are imported on first use, so ``import slamedu``
stays quick and torch is loaded only when an estimator is asked for.
"""
from . import datasets, estimators, exercises, experiments, interactive, metrics, plotting, scenarios, textbook
from .data import Dataset, Estimate
from .factors import FactorGraph
from .experiments import bench, compare
from .geometry import circular_mean, wrap_angle
from .models import CarMotion, RangeBearingSensor, SlamModel, VelocityMotion, check_jacobian
from .scenarios import Scenario
from .simulate import simulate

__version__ = "0.1.0"

_BASE_NAMES = [
    "CarMotion", "Dataset", "Estimate", "FactorGraph", "RangeBearingSensor", "Scenario", "SlamModel", "VelocityMotion",
    "bench", "check_jacobian", "circular_mean", "compare", "datasets", "estimators", "exercises", "experiments",
    "interactive", "metrics", "plotting", "scenarios", "textbook",
    "simulate", "wrap_angle",
]


def _estimator_classes() -> dict:
    return estimators.registry.public_classes()


def __getattr__(name):
    if name == "__all__":
        return _BASE_NAMES + sorted(_estimator_classes())
    if name[:1].isupper():
        classes = _estimator_classes()
        if name in classes:
            globals()[name] = classes[name]
            return classes[name]
    raise AttributeError(f"module 'slamedu' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__getattr__("__all__")))
