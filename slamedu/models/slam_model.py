r"""What an estimator assumes: :class:`SlamModel`, the motion and sensor models and their noise.

Every function takes numpy arrays or torch tensors with any leading batch shape
(``state`` is ``(..., 3)``, ``control`` ``(..., 2)``, ``landmark`` ``(..., 2)``,
``z`` ``(..., 2)``; batch shapes broadcast) and returns the same kind: the
formulas are written once and evaluated by both libraries. Each model has
analytic Jacobians, tested against ``torch.autograd``.

A pose (state) is :math:`s = (x, y, \theta)` in metres and radians, the heading
wrapped to :math:`[-\pi, \pi)`; a measurement is :math:`z = (r, \beta)`, range
and bearing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..validation import choice, covariance, finite_array, positive_int, positive_scalar
from .motion import CarMotion, LinearMotion, MotionModel, VelocityMotion
from .sensors import OffsetSensor, RangeBearingSensor

#: The models :meth:`SlamModel.from_dict` can rebuild, by class name.
MOTIONS = {cls.__name__: cls for cls in (CarMotion, VelocityMotion, LinearMotion)}
SENSORS = {cls.__name__: cls for cls in (RangeBearingSensor, OffsetSensor)}

#: Observation losses a model can assume: ``"gaussian"`` (squared whitened residual) or a
#: robust one that grows more slowly for outliers (see :class:`SlamModel`).
OBS_LOSSES = ("gaussian", "huber", "cauchy")
#: Default ``obs_loss_scale`` (in whitened units, i.e. standard deviations) of each robust loss:
#: 95 % efficiency on Gaussian data.
DEFAULT_LOSS_SCALE = {"huber": 1.345, "cauchy": 2.3849}



@dataclass(frozen=True, eq=False)
class SlamModel:
    r"""What an estimator assumes: the motion and sensor models and their noise.

    Parameters
    ----------
    motion : CarMotion or VelocityMotion
    sensor : RangeBearingSensor
    motion_noise : (3, 3) covariance Q of the additive pose noise,
        :math:`s_t = f(s_{t-1}, u_t) + w_t,\\ w_t \\sim N(0, Q)`.
    obs_noise : (2, 2) covariance R of range and bearing,
        :math:`z = h(s, m) + v,\\ v \\sim N(0, R)`.
    landmark_prior_std : prior standard deviation of each landmark coordinate (metres),
        :math:`m_j \\sim N(\\mu_0, \\sigma_0^2 I)`.
    landmark_prior_mean : (2,) prior mean of every landmark; the origin by default.
    n_landmarks : the size of the map this model is meant for, or None to take it from the data.
    obs_loss : ``"gaussian"`` (default), ``"huber"`` or ``"cauchy"``: the loss the smoothers put on
        each observation's whitened residual norm :math:`e = \\lVert R^{-1/2}(z - h)\\rVert`
        (robust losses down-weight outliers; the filters ignore it).
    obs_loss_scale : where a robust loss leaves the quadratic, in whitened units (standard
        deviations); None for the loss's default (``DEFAULT_LOSS_SCALE``).
    gate : None (default: every measurement is used) or a probability in (0, 1), e.g. 0.999:
        the filters reject a re-sighting whose innovation NIS exceeds that chi-square(2) quantile.
    """

    motion: MotionModel
    sensor: RangeBearingSensor
    motion_noise: np.ndarray
    obs_noise: np.ndarray
    landmark_prior_std: float = 100.0
    landmark_prior_mean: np.ndarray = (0.0, 0.0)
    n_landmarks: int | None = None
    obs_loss: str = "gaussian"
    obs_loss_scale: float | None = None
    gate: float | None = None

    def __post_init__(self):
        if not isinstance(self.motion, MotionModel):
            raise TypeError(f"motion: expected CarMotion or VelocityMotion, got {type(self.motion).__name__}")
        if not isinstance(self.sensor, RangeBearingSensor):
            raise TypeError(f"sensor: expected RangeBearingSensor, got {type(self.sensor).__name__}")
        object.__setattr__(self, "motion_noise", covariance("motion_noise", self.motion_noise, 3))
        object.__setattr__(self, "obs_noise", covariance("obs_noise", self.obs_noise, 2))
        object.__setattr__(
            self, "landmark_prior_std", positive_scalar("landmark_prior_std", self.landmark_prior_std)
        )
        object.__setattr__(
            self, "landmark_prior_mean", finite_array("landmark_prior_mean", self.landmark_prior_mean, (2,))
        )
        if self.n_landmarks is not None:
            object.__setattr__(self, "n_landmarks", positive_int("n_landmarks", self.n_landmarks))
        choice("obs_loss", self.obs_loss, OBS_LOSSES)
        if self.obs_loss_scale is not None:
            if self.obs_loss == "gaussian":
                raise ValueError("obs_loss_scale: only a robust obs_loss ('huber' or 'cauchy') has a scale")
            object.__setattr__(self, "obs_loss_scale", positive_scalar("obs_loss_scale", self.obs_loss_scale))
        if self.gate is not None:
            gate = positive_scalar("gate", self.gate)
            if not gate < 1:
                raise ValueError(f"gate: expected None or a probability in (0, 1), e.g. 0.999, got {self.gate!r}")
            object.__setattr__(self, "gate", gate)

    @property
    def loss_scale(self) -> float | None:
        """The robust loss's scale in standard deviations (None for the Gaussian loss)."""
        if self.obs_loss == "gaussian":
            return None
        return self.obs_loss_scale if self.obs_loss_scale is not None else DEFAULT_LOSS_SCALE[self.obs_loss]

    def check_dataset(self, data) -> None:
        """Raise if ``data`` cannot be explained by this model (map size)."""
        if self.n_landmarks is not None and data.n_landmarks != self.n_landmarks:
            raise ValueError(
                f"n_landmarks: the model is for {self.n_landmarks} landmarks but the dataset has "
                f"{data.n_landmarks}; build the model for this dataset (scenario.model())"
            )

    def replace(self, **changes) -> "SlamModel":
        """A copy with some fields changed, e.g. ``model.replace(motion_noise=np.eye(3) * 0.01)``."""
        fields = {name: getattr(self, name) for name in self.__dataclass_fields__}
        fields.update(changes)
        return SlamModel(**fields)

    @classmethod
    def from_std(cls, motion: MotionModel, sensor: RangeBearingSensor, motion_std, obs_std, **fields) -> "SlamModel":
        """A model with diagonal noise from standard deviations: ``motion_std`` (x, y, heading) and
        ``obs_std`` (range, bearing); ``fields`` are the other arguments (``landmark_prior_std=...``)."""
        motion_std = finite_array("motion_std", motion_std, (3,))
        obs_std = finite_array("obs_std", obs_std, (2,))
        return cls(motion=motion, sensor=sensor, motion_noise=np.diag(motion_std**2), obs_noise=np.diag(obs_std**2),
                   **fields)

    @property
    def motion_std(self) -> np.ndarray:
        """(3,) standard deviations of the motion noise (the square roots of Q's diagonal)."""
        return np.sqrt(np.diag(self.motion_noise))

    @property
    def obs_std(self) -> np.ndarray:
        """(2,) standard deviations of range and bearing (the square roots of R's diagonal)."""
        return np.sqrt(np.diag(self.obs_noise))

    @property
    def landmark_prior_cov(self) -> np.ndarray:
        """(2, 2) prior covariance of every landmark, :math:`\\sigma_0^2 I`."""
        return self.landmark_prior_std**2 * np.eye(2)

    def to_dict(self) -> dict:
        """Plain numbers and strings (JSON-ready); :meth:`from_dict` gives the model back."""
        motion = {"type": type(self.motion).__name__, **{k: float(getattr(self.motion, k))
                                                         for k in self.motion.__dataclass_fields__}}
        sensor = {"type": type(self.sensor).__name__, **{k: float(getattr(self.sensor, k))
                                                         for k in self.sensor.__dataclass_fields__}}
        fields = {name: getattr(self, name) for name in self.__dataclass_fields__ if name not in ("motion", "sensor")}
        for name in ("motion_noise", "obs_noise", "landmark_prior_mean"):
            fields[name] = np.asarray(fields[name]).tolist()
        return {"motion": motion, "sensor": sensor, **fields}

    @classmethod
    def from_dict(cls, fields: dict) -> "SlamModel":
        """The model :meth:`to_dict` wrote."""
        try:
            fields = dict(fields)
            motion = dict(fields.pop("motion"))
            sensor = dict(fields.pop("sensor"))
            kind = MOTIONS[motion.pop("type")]
            sensor_kind = SENSORS[sensor.pop("type", "RangeBearingSensor")]  # files written before sensors had a type
            return cls(motion=kind(**motion), sensor=sensor_kind(**sensor), **fields)
        except (KeyError, TypeError) as error:
            raise ValueError(f"model: not a SlamModel description ({error!r})") from None

    def __repr__(self) -> str:
        """Pastes back as Python (with ``import numpy as np`` and the model classes in scope)."""
        def matrix(value):
            value = np.asarray(value)
            if np.array_equal(value, np.diag(np.diag(value))):
                return f"np.diag({np.diag(value).tolist()})"
            return f"np.array({value.tolist()})"

        text = (f"SlamModel(motion={self.motion!r}, sensor={self.sensor!r}, motion_noise={matrix(self.motion_noise)}, "
                f"obs_noise={matrix(self.obs_noise)}, landmark_prior_std={self.landmark_prior_std!r}")
        if np.any(self.landmark_prior_mean != 0):
            text += f", landmark_prior_mean={np.asarray(self.landmark_prior_mean).tolist()}"
        for name in ("n_landmarks", "obs_loss", "obs_loss_scale", "gate"):
            value = getattr(self, name)
            if value != self.__dataclass_fields__[name].default:
                text += f", {name}={value!r}"
        return text + ")"
