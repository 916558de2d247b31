r"""The shared models: how the car moves, what the sensor sees, and what an estimator assumes.

Every function takes numpy arrays or torch tensors with any leading batch shape
(``state`` is ``(..., 3)``, ``control`` ``(..., 2)``, ``landmark`` ``(..., 2)``,
``z`` ``(..., 2)``; batch shapes broadcast) and returns the same kind: the
formulas are written once and evaluated by both libraries (:mod:`.arrays`). Each model has
analytic Jacobians, tested against ``torch.autograd``.

A pose (state) is :math:`s = (x, y, \theta)` in metres and radians, the heading
wrapped to :math:`[-\pi, \pi)`; a measurement is :math:`z = (r, \beta)`, range
and bearing.

- :mod:`.motion`: :class:`CarMotion` (velocity and steering, the seed's car),
  :class:`VelocityMotion`, :class:`LinearMotion` (the linear world's);
- :mod:`.sensors`: :class:`RangeBearingSensor` and the linear :class:`OffsetSensor`;
- :mod:`.slam_model`: :class:`SlamModel`, what an estimator assumes;
- :mod:`.jacobian_check`: :func:`check_jacobian`, any Jacobian against finite differences.
"""
from .jacobian_check import JacobianCheck, check_jacobian, numeric_jacobian
from .motion import CarMotion, LinearMotion, MotionModel, VelocityMotion
from .sensors import OffsetSensor, RangeBearingSensor
from .slam_model import DEFAULT_LOSS_SCALE, OBS_LOSSES, SlamModel

__all__ = ["CarMotion", "DEFAULT_LOSS_SCALE", "JacobianCheck", "LinearMotion", "MotionModel", "OBS_LOSSES", "OffsetSensor",
           "RangeBearingSensor", "SlamModel", "VelocityMotion", "check_jacobian", "numeric_jacobian"]
