r"""The shared models: how the car moves, what the sensor sees, and what an estimator assumes.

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

from .geometry import array_namespace, wrap_angle
from .validation import choice, covariance, finite_array, positive_int, positive_scalar

#: Observation losses a model can assume: ``"gaussian"`` (squared whitened residual) or a
#: robust one that grows more slowly for outliers (see :class:`SlamModel`).
OBS_LOSSES = ("gaussian", "huber", "cauchy")
#: Default ``obs_loss_scale`` (in whitened units, i.e. standard deviations) of each robust loss:
#: 95 % efficiency on Gaussian data.
DEFAULT_LOSS_SCALE = {"huber": 1.345, "cauchy": 2.3849}


def _prepare(*arrays):
    """``(xp, arrays)``: the namespace, and every argument converted into it.

    numpy arguments next to a tensor become tensors of that tensor's dtype and
    device, so a torch caller may pass constant numpy controls.
    """
    xp = array_namespace(*arrays)
    if xp is np:
        return np, [np.asarray(a, dtype=float) for a in arrays]
    like = next(a for a in arrays if type(a).__module__.startswith("torch"))
    return xp, [xp.as_tensor(a, dtype=like.dtype, device=like.device) for a in arrays]


def _matrix(rows, xp):
    """Stack a nested list of arrays into ``(..., n_rows, n_cols)``, broadcasting entries."""
    if xp is np:  # one allocation, filled in place: the filters call this once per measurement
        entries = [entry if type(entry) is np.ndarray else np.asarray(entry) for row in rows for entry in row]
        shapes, dtypes = {e.shape for e in entries}, {e.dtype for e in entries}
        shape = shapes.pop() if len(shapes) == 1 else np.broadcast_shapes(*(e.shape for e in entries))
        dtype = dtypes.pop() if len(dtypes) == 1 else np.result_type(*entries)
        out = np.empty(shape + (len(rows), len(rows[0])), dtype=dtype)
        for i, row in enumerate(rows):
            for j, entry in enumerate(row):
                out[..., i, j] = entry
        return out
    flat = [entry for row in rows for entry in row]
    flat = list(np.broadcast_arrays(*flat)) if xp is np else list(xp.broadcast_tensors(*flat))
    n_cols = len(rows[0])
    stacked = [xp.stack(flat[i : i + n_cols], -1) for i in range(0, len(flat), n_cols)]
    return xp.stack(stacked, -2)


class MotionModel:
    r"""Interface of the motion models, :math:`s_t = f(s_{t-1}, u_t)`.

    Subclasses provide ``f``, ``jacobian_state`` (:math:`F = \partial f/\partial s`,
    ``(..., 3, 3)``) and ``jacobian_control`` (:math:`\partial f/\partial u`, ``(..., 3, 2)``).
    """

    def residual(self, pose, predicted):
        """``pose - predicted`` with the heading difference wrapped to [-pi, pi) (numpy or torch).

        The one place a motion residual is formed: every estimator and factor uses it.
        """
        xp, (pose, predicted) = _prepare(pose, predicted)
        difference = pose - predicted
        return xp.stack([difference[..., 0], difference[..., 1], wrap_angle(difference[..., 2])], -1)

    def jacobians(self, state, control):
        """``(F, G)``: the Jacobians with respect to the state and to the control."""
        return self.jacobian_state(state, control), self.jacobian_control(state, control)

    def rollout(self, start_pose, controls, noise=None):
        """Integrate ``controls`` (T, 2) from ``start_pose`` open loop: poses 1..T, ``(T, 3)``.

        Without ``noise`` this is dead reckoning, what the car believes if it
        trusts its controls. With ``noise`` (T, 3) added after each step it is
        the true path of an open-loop run. The turn of each step depends on the
        control only, so the headings are a cumulative sum and the whole path
        is computed without a Python loop.
        """
        controls = np.asarray(controls, dtype=float)
        noise = np.zeros((len(controls), 3)) if noise is None else np.asarray(noise, dtype=float)
        x0, y0, theta0 = np.asarray(start_pose, dtype=float)
        headings = theta0 + np.cumsum(self._turn(controls) + noise[:, 2])
        previous = np.concatenate([[theta0], headings[:-1]])
        distance, direction = self._step(previous, controls)
        x = x0 + np.cumsum(distance * np.cos(direction) + noise[:, 0])
        y = y0 + np.cumsum(distance * np.sin(direction) + noise[:, 1])
        return np.column_stack([x, y, wrap_angle(headings)])

    def jacobian_state(self, state, control):
        """The 3x3 Jacobian of ``f`` with respect to the state: the same form for both models.

        Both models move the car a distance :math:`d` in a direction :math:`\\alpha`
        that is the heading plus a control-dependent offset, so
        :math:`\\partial x_t/\\partial\\theta = -d\\sin\\alpha` and
        :math:`\\partial y_t/\\partial\\theta = d\\cos\\alpha`.
        """
        xp, (state, control) = _prepare(state, control)
        distance, direction = self._step(state[..., 2], control)
        zero, one = xp.zeros_like(direction), xp.ones_like(direction)
        return _matrix(
            [
                [one, zero, -distance * xp.sin(direction)],
                [zero, one, distance * xp.cos(direction)],
                [zero, zero, one],
            ],
            xp,
        )

    def f(self, state, control):
        """The next pose: move ``distance`` along ``direction``, then turn."""
        xp, (state, control) = _prepare(state, control)
        x, y, theta = state[..., 0], state[..., 1], state[..., 2]
        distance, direction = self._step(theta, control)
        return xp.stack(
            [
                x + distance * xp.cos(direction),
                y + distance * xp.sin(direction),
                wrap_angle(theta + self._turn(control)),
            ],
            -1,
        )


@dataclass(frozen=True)
class CarMotion(MotionModel):
    r"""The seed notebook's car: control :math:`u = (v, \varphi)`, speed and steering angle.

    .. math::

        x_t &= x_{t-1} + v\,\Delta t\,\cos(\theta_{t-1} + \varphi) \\
        y_t &= y_{t-1} + v\,\Delta t\,\sin(\theta_{t-1} + \varphi) \\
        \theta_t &= \theta_{t-1} + \frac{v\,\Delta t}{b}\,\sin\varphi

    with wheelbase :math:`b`: the car moves along its heading turned by the
    steering angle and turns at the rate :math:`v\sin\varphi/b`.
    """

    dt: float = 1.0
    wheelbase: float = 2.0

    def __post_init__(self):
        object.__setattr__(self, "dt", positive_scalar("dt", self.dt))
        object.__setattr__(self, "wheelbase", positive_scalar("wheelbase", self.wheelbase))

    def _step(self, theta, control):
        return control[..., 0] * self.dt, theta + control[..., 1]

    def _turn(self, control):
        array_ns = array_namespace(control)
        return control[..., 0] * self.dt / self.wheelbase * array_ns.sin(control[..., 1])

    def jacobian_control(self, state, control):
        r""":math:`\partial f/\partial(v, \varphi)`, ``(..., 3, 2)``."""
        xp, (state, control) = _prepare(state, control)
        v, steer = control[..., 0], control[..., 1]
        dt, b = self.dt, self.wheelbase
        direction = state[..., 2] + steer
        return _matrix(
            [
                [dt * xp.cos(direction), -v * dt * xp.sin(direction)],
                [dt * xp.sin(direction), v * dt * xp.cos(direction)],
                [dt / b * xp.sin(steer), v * dt / b * xp.cos(steer)],
            ],
            xp,
        )


@dataclass(frozen=True)
class VelocityMotion(MotionModel):
    r"""The velocity (unicycle) model: control :math:`u = (v, \omega)`, forward speed and turn rate.

    This is what wheel odometry reports. The step is integrated at the midpoint
    heading (second-order Runge-Kutta), which is smooth at :math:`\omega = 0`:

    .. math::

        \alpha &= \theta_{t-1} + \tfrac12\,\omega\,\Delta t \\
        x_t &= x_{t-1} + v\,\Delta t\,\cos\alpha, \quad
        y_t = y_{t-1} + v\,\Delta t\,\sin\alpha \\
        \theta_t &= \theta_{t-1} + \omega\,\Delta t
    """

    dt: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "dt", positive_scalar("dt", self.dt))

    def _step(self, theta, control):
        return control[..., 0] * self.dt, theta + 0.5 * control[..., 1] * self.dt

    def _turn(self, control):
        return control[..., 1] * self.dt

    def jacobian_control(self, state, control):
        r""":math:`\partial f/\partial(v, \omega)`, ``(..., 3, 2)``."""
        xp, (state, control) = _prepare(state, control)
        v, omega = control[..., 0], control[..., 1]
        dt = self.dt
        direction = state[..., 2] + 0.5 * omega * dt
        zero = xp.zeros_like(direction)
        return _matrix(
            [
                [dt * xp.cos(direction), -0.5 * v * dt * dt * xp.sin(direction)],
                [dt * xp.sin(direction), 0.5 * v * dt * dt * xp.cos(direction)],
                [zero, zero + dt],
            ],
            xp,
        )


@dataclass(frozen=True)
class RangeBearingSensor:
    r"""Range and bearing to landmarks, within a range band and a field of view.

    .. math::

        r = \sqrt{\Delta_x^2 + \Delta_y^2}, \qquad
        \beta = \operatorname{wrap}\!\big(\operatorname{atan2}(\Delta_y, \Delta_x) - \theta\big),
        \qquad \Delta = m - (x, y)

    A landmark is visible when ``min_range <= r <= max_range`` and
    ``min_bearing <= beta <= max_bearing``.
    """

    min_range: float = 1.0
    max_range: float = 50.0
    min_bearing: float = -0.3 * np.pi
    max_bearing: float = 0.3 * np.pi
    #: Which measurement components are angles (their residuals are wrapped).
    angle_mask = (False, True)
    #: ``h`` depends on the pose and the landmark only through the landmark's offset
    #: :math:`m - (x, y)` and the heading: :math:`h(s, m) = h((0, 0, \theta), m - (x, y))`. An
    #: estimator that integrates an observation factor over a Gaussian (the structured VI's
    #: cubature) then works in these 3 coordinates instead of 5. A subclass whose ``h`` is not of
    #: this form must set it to False.
    translation_invariant = True

    def __post_init__(self):
        lo = positive_scalar("min_range", self.min_range, allow_zero=True)
        hi = positive_scalar("max_range", self.max_range)
        if lo >= hi:
            raise ValueError(f"min_range: must be below max_range, got min_range={lo} >= max_range={hi}")
        for name in ("min_bearing", "max_bearing"):
            value = float(finite_array(name, getattr(self, name), shape=()))
            if not -np.pi <= value <= np.pi:
                raise ValueError(f"{name}: must lie in [-pi, pi], got {value}")
            object.__setattr__(self, name, value)
        if self.min_bearing >= self.max_bearing:
            raise ValueError(
                f"min_bearing: must be below max_bearing, got {self.min_bearing} >= {self.max_bearing}"
            )
        object.__setattr__(self, "min_range", lo)
        object.__setattr__(self, "max_range", hi)

    def h(self, pose, landmark):
        """Predicted measurement ``(..., 2)``: range and wrapped bearing of ``landmark`` from ``pose``."""
        xp, (pose, landmark) = _prepare(pose, landmark)
        dx = landmark[..., 0] - pose[..., 0]
        dy = landmark[..., 1] - pose[..., 1]
        return xp.stack([xp.sqrt(dx * dx + dy * dy), wrap_angle(xp.arctan2(dy, dx) - pose[..., 2])], -1)

    def residual(self, z, predicted):
        """``z - predicted`` with the bearing difference wrapped to [-pi, pi) (numpy or torch).

        The one place a measurement residual (innovation) is formed: every estimator uses it.
        """
        xp, (z, predicted) = _prepare(z, predicted)
        difference = z - predicted
        return xp.stack([difference[..., 0], wrap_angle(difference[..., 1])], -1)

    def visible(self, pose, landmark):
        """Boolean mask ``(...)``: is ``landmark`` inside the range band and field of view?"""
        z = self.h(pose, landmark)
        r, bearing = z[..., 0], z[..., 1]
        return (
            (self.min_range <= r) & (r <= self.max_range)
            & (self.min_bearing <= bearing) & (bearing <= self.max_bearing)
        )

    def jacobians(self, pose, landmark):
        r"""``(H_pose (..., 2, 3), H_landmark (..., 2, 2))`` of :math:`h` at ``pose, landmark``.

        .. math::

            H_s = \begin{pmatrix} -\Delta_x/r & -\Delta_y/r & 0 \\
                                  \Delta_y/q & -\Delta_x/q & -1 \end{pmatrix}, \quad
            H_m = \begin{pmatrix} \Delta_x/r & \Delta_y/r \\ -\Delta_y/q & \Delta_x/q \end{pmatrix},
            \quad q = r^2
        """
        xp, (pose, landmark) = _prepare(pose, landmark)
        dx = landmark[..., 0] - pose[..., 0]
        dy = landmark[..., 1] - pose[..., 1]
        q = dx * dx + dy * dy
        r = xp.sqrt(q)
        zero = xp.zeros_like(r)
        h_landmark = _matrix([[dx / r, dy / r], [-dy / q, dx / q]], xp)
        h_pose = _matrix([[-dx / r, -dy / r, zero], [dy / q, -dx / q, zero - 1.0]], xp)
        return h_pose, h_landmark

    def inverse(self, pose, z):
        r"""The landmark that would produce measurement ``z`` from ``pose``: ``(..., 2)``.

        :math:`m = (x + r\cos(\theta + \beta),\; y + r\sin(\theta + \beta))`; used to
        initialise a landmark at its first sighting.
        """
        xp, (pose, z) = _prepare(pose, z)
        direction = pose[..., 2] + z[..., 1]
        return xp.stack(
            [pose[..., 0] + z[..., 0] * xp.cos(direction), pose[..., 1] + z[..., 0] * xp.sin(direction)], -1
        )

    def inverse_jacobians(self, pose, z):
        """``(G_pose (..., 2, 3), G_z (..., 2, 2))``: Jacobians of :meth:`inverse`."""
        xp, (pose, z) = _prepare(pose, z)
        r = z[..., 0]
        direction = pose[..., 2] + z[..., 1]
        c, s = xp.cos(direction), xp.sin(direction)
        zero, one = xp.zeros_like(c), xp.ones_like(c)
        g_pose = _matrix([[one, zero, -r * s], [zero, one, r * c]], xp)
        g_z = _matrix([[c, -r * s], [s, r * c]], xp)
        return g_pose, g_z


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
        sensor = {k: float(getattr(self.sensor, k)) for k in self.sensor.__dataclass_fields__}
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
            kind = {"CarMotion": CarMotion, "VelocityMotion": VelocityMotion}[motion.pop("type")]
            sensor = RangeBearingSensor(**fields.pop("sensor"))
            return cls(motion=kind(**motion), sensor=sensor, **fields)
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
