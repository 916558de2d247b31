"""slamedu: filtering versus smoothing, taught through 2-D landmark SLAM.

>>> import slamedu as se
>>> world = se.scenarios.seed()
>>> data = se.simulate(world, seed=0)
>>> est = se.EKFSLAM(world.model(matched=True)).run(data)   # doctest: +SKIP

The estimators are imported on first use, so ``import slamedu`` stays quick
and torch is loaded only when the variational smoother is.
"""
from importlib import import_module

from . import bench, datasets, metrics, plotting, scenarios
from .comparison import compare
from .data import Dataset, Estimate
from .geometry import circular_mean, wrap_angle
from .models import CarMotion, RangeBearingSensor, SlamModel, VelocityMotion
from .scenarios import Scenario
from .simulate import simulate

__version__ = "0.1.0"

_ESTIMATORS = {
    "EKFSLAM": "slamedu.estimators.ekf",
    "FastSLAM": "slamedu.estimators.fastslam",
    "VariationalSmoother": "slamedu.estimators.variational",
    "GaussNewtonSmoother": "slamedu.estimators.gauss_newton",
}

__all__ = [
    "CarMotion", "Dataset", "Estimate", "RangeBearingSensor", "Scenario", "SlamModel",
    "VelocityMotion", "bench", "circular_mean", "compare", "datasets", "metrics", "plotting", "scenarios", "simulate",
    "wrap_angle",
    *_ESTIMATORS,
]


def __getattr__(name):
    if name in _ESTIMATORS:
        value = getattr(import_module(_ESTIMATORS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'slamedu' has no attribute {name!r}")
