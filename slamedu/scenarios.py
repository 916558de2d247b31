"""Named worlds: the linear world of lesson 1, the seed notebook's, and generated closed circuits of any size.

A ``Scenario`` is everything the simulator needs (map, start, controls or a
route to follow, the simulation's noise) plus what an estimator is told to
assume, which may differ: ``scenario.model()`` is the assumed model and
``scenario.model(matched=True)`` the simulation's own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import wrap_angle
from .models import CarMotion, LinearMotion, MotionModel, OffsetSensor, RangeBearingSensor, SlamModel, VelocityMotion
from .validation import choice, covariance, finite_array, positive_int, positive_scalar

NOISE_ORDERS = ("interleaved", "batched")


@dataclass(frozen=True)
class EllipseRoute:
    """A closed elliptical route and a look-ahead controller that follows it.

    The controller steers toward the point ``lookahead`` metres ahead on the
    route (counter-clockwise), from the car's *true* pose, as a driver would:
    the commanded controls are what the car records; the noise is what happens.
    """

    center: tuple = (0.0, 0.0)
    semi_axes: tuple = (30.0, 20.0)
    speed: float = 2.0
    lookahead: float = 4.0
    max_steer: float = 0.6
    gain: float = 0.5

    def point(self, param):
        """Points on the route at parameter angles ``param``: ``(..., 2)``."""
        (cx, cy), (a, b) = self.center, self.semi_axes
        return np.stack([cx + a * np.cos(param), cy + b * np.sin(param)], -1)

    @property
    def length(self) -> float:
        """Perimeter (Ramanujan's approximation)."""
        a, b = self.semi_axes
        return math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))

    def start_pose(self) -> np.ndarray:
        """On the route at parameter 0, heading along it."""
        (cx, cy), (a, _) = self.center, self.semi_axes
        return np.array([cx + a, cy, math.pi / 2])

    def control(self, pose, motion: MotionModel):
        """The commanded control at ``pose`` (plain floats: this runs once per step)."""
        (cx, cy), (a, b) = self.center, self.semi_axes
        x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
        here = math.atan2((y - cy) / b, (x - cx) / a)
        ahead = here + self.lookahead / math.sqrt(0.5 * (a * a + b * b))
        tx, ty = cx + a * math.cos(ahead), cy + b * math.sin(ahead)
        error = wrap_angle(math.atan2(ty - y, tx - x) - theta)
        if isinstance(motion, CarMotion):
            # turn per step is v dt / b sin(steer): scale the gain so one step corrects `gain` of the error
            k = self.gain * motion.wheelbase / (self.speed * motion.dt)
            return self.speed, max(-self.max_steer, min(self.max_steer, k * error))
        turn_rate = self.gain * error / motion.dt
        limit = self.max_steer * self.speed / 2.0
        return self.speed, max(-limit, min(limit, turn_rate))


@dataclass(frozen=True, eq=False)
class Scenario:
    """A world to simulate, and the model an estimator is told to assume.

    Either ``controls`` (T, 2) fixes the commands (open loop, as in the seed), or
    ``route`` produces them from the true pose at each of ``n_steps`` steps.
    ``noise_order="interleaved"`` draws noise exactly as the seed notebook does
    (legacy ``RandomState``: three motion normals per step, then two per visible
    landmark); ``"batched"`` draws all motion noise first and generates the
    observations vectorised, for large worlds.
    """

    name: str
    landmarks: np.ndarray
    start_pose: np.ndarray
    motion: MotionModel
    sensor: RangeBearingSensor
    motion_noise: np.ndarray
    obs_noise: np.ndarray
    assumed_motion_noise: np.ndarray
    assumed_obs_noise: np.ndarray
    landmark_prior_std: float = 100.0
    controls: np.ndarray | None = None
    route: EllipseRoute | None = None
    n_steps: int | None = None
    noise_order: str = "batched"

    def __post_init__(self):
        setf = lambda key, value: object.__setattr__(self, key, value)  # noqa: E731
        setf("landmarks", finite_array("landmarks", self.landmarks, (None, 2)))
        if len(self.landmarks) == 0:
            raise ValueError("landmarks: a scenario needs at least one landmark")
        setf("start_pose", finite_array("start_pose", self.start_pose, (3,)))
        for key, dim in (("motion_noise", 3), ("obs_noise", 2), ("assumed_motion_noise", 3), ("assumed_obs_noise", 2)):
            setf(key, covariance(key, getattr(self, key), dim))
        choice("noise_order", self.noise_order, NOISE_ORDERS)
        if (self.controls is None) == (self.route is None):
            raise ValueError("controls: give either controls (open loop) or a route to follow, not both or neither")
        if self.controls is not None:
            setf("controls", finite_array("controls", self.controls, (None, 2)))
            if len(self.controls) == 0:
                raise ValueError("controls: need at least one step")
            setf("n_steps", len(self.controls))
        else:
            setf("n_steps", positive_int("n_steps", self.n_steps))
            if self.noise_order == "interleaved":
                raise ValueError("noise_order: 'interleaved' needs fixed controls; a route uses 'batched'")

    @property
    def n_landmarks(self) -> int:
        return len(self.landmarks)

    def model(self, matched: bool = False) -> SlamModel:
        """The model an estimator assumes; ``matched=True`` assumes the simulation's own noise."""
        return SlamModel(
            motion=self.motion,
            sensor=self.sensor,
            motion_noise=self.motion_noise if matched else self.assumed_motion_noise,
            obs_noise=self.obs_noise if matched else self.assumed_obs_noise,
            landmark_prior_std=self.landmark_prior_std,
            n_landmarks=self.n_landmarks,
        )

    def __repr__(self) -> str:
        return f"Scenario({self.name}: T={self.n_steps}, M={self.n_landmarks}, motion={self.motion})"


def seed() -> Scenario:
    """The 2017 seed notebook's world, exactly.

    Four landmarks, start (0, -5, 0), 40 steps of speed 5 m/s and steering
    0.05 pi, dt 1 s, wheelbase 2 m; sensor 1..50 m within +-0.3 pi. The
    simulation perturbs each pose by N(0, 0.1^2) per coordinate and each range
    and bearing by N(0, 0.01^2). The notebook's model then *assumes* motion sd
    0.01 (ten times too small) and observation sd 0.01, with landmark prior
    N(0, 100^2): ``model()`` is that assumption, ``model(matched=True)`` the truth.
    """
    n_steps = 40
    return Scenario(
        name="seed",
        landmarks=np.array([[-20.0, 0.0], [20.0, 0.0], [0.0, -10.0], [0.0, 30.0]]),
        start_pose=np.array([0.0, -5.0, 0.0]),
        controls=np.column_stack([np.full(n_steps, 5.0), np.full(n_steps, 0.05 * np.pi)]),
        motion=CarMotion(dt=1.0, wheelbase=2.0),
        sensor=RangeBearingSensor(1.0, 50.0, -0.3 * np.pi, 0.3 * np.pi),
        motion_noise=np.diag([0.1, 0.1, 0.1]) ** 2,
        obs_noise=np.diag([0.01, 0.01]) ** 2,
        assumed_motion_noise=np.diag([0.01, 0.01, 0.01]) ** 2,
        assumed_obs_noise=np.diag([0.01, 0.01]) ** 2,
        landmark_prior_std=100.0,
        noise_order="interleaved",
    )


def circuit(
    n_steps: int,
    n_landmarks: int,
    seed: int = 0,
    motion: str = "car",
    landmarks_in_view: float = 10.0,
    speed: float = 2.0,
    sensor_range: float = 15.0,
    field_of_view: float = 2 * math.pi / 3,
    motion_std=(0.05, 0.05, 0.01),
    obs_std=(0.1, 0.01),
    assumed_motion_std=None,
    assumed_obs_std=None,
    min_radius: float = 20.0,
) -> Scenario:
    """A closed elliptical circuit driven lap after lap, landmarks scattered along it.

    The route is sized so that about ``landmarks_in_view`` landmarks are in the
    sensor's view at each step (the route never shrinks below ``min_radius``),
    so the cost per step of a filter depends on M, not on how crowded the view
    is. Landmarks lie uniformly in a band of half-width ``sensor_range`` around
    the route; ``seed`` fixes their layout (``simulate`` takes its own seed for
    the noise). ``motion`` is ``"car"`` (speed, steering) or ``"velocity"``
    (speed, turn rate). ``assumed_*_std`` default to the simulation's own noise.
    """
    n_steps = positive_int("n_steps", n_steps)
    n_landmarks = positive_int("n_landmarks", n_landmarks)
    choice("motion", motion, ("car", "velocity"))
    landmarks_in_view = positive_scalar("landmarks_in_view", landmarks_in_view)
    speed = positive_scalar("speed", speed)
    sensor_range = positive_scalar("sensor_range", sensor_range)
    field_of_view = positive_scalar("field_of_view", field_of_view)
    if field_of_view > 2 * math.pi:
        raise ValueError(f"field_of_view: must be at most 2 pi, got {field_of_view}")
    stds = {}
    for key, value, n in (("motion_std", motion_std, 3), ("obs_std", obs_std, 2),
                          ("assumed_motion_std", assumed_motion_std, 3), ("assumed_obs_std", assumed_obs_std, 2)):
        if value is not None:
            value = finite_array(key, value, (n,))
            if np.any(value <= 0):
                raise ValueError(f"{key}: standard deviations must be > 0, got {value.tolist()}")
        stds[key] = value

    # In-view area ~ (fov / 2) r^2 out of a band of area 2 r L: solve for the route length L.
    length = n_landmarks * field_of_view * sensor_range / (4.0 * landmarks_in_view)
    mean_radius = max(min_radius, length / (2 * math.pi))
    semi_axes = (1.25 * mean_radius, 0.8 * mean_radius)
    route = EllipseRoute(semi_axes=semi_axes, speed=speed, lookahead=max(2.0 * speed, 3.0))

    rng = np.random.default_rng(seed)
    param = rng.uniform(0.0, 2 * math.pi, n_landmarks)
    on_route = route.point(param)
    a, b = semi_axes
    normal = np.stack([b * np.cos(param), a * np.sin(param)], -1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    landmarks = on_route + normal * rng.uniform(-sensor_range, sensor_range, (n_landmarks, 1))

    motion_model = CarMotion(dt=1.0, wheelbase=2.0) if motion == "car" else VelocityMotion(dt=1.0)
    half = field_of_view / 2
    sensor = RangeBearingSensor(0.5, sensor_range, -min(half, math.pi), min(half, math.pi))
    motion_cov = np.diag(stds["motion_std"] ** 2)
    obs_cov = np.diag(stds["obs_std"] ** 2)
    return Scenario(
        name=f"circuit-T{n_steps}-M{n_landmarks}-{motion}",
        landmarks=landmarks,
        start_pose=route.start_pose(),
        route=route,
        n_steps=n_steps,
        motion=motion_model,
        sensor=sensor,
        motion_noise=motion_cov,
        obs_noise=obs_cov,
        assumed_motion_noise=motion_cov if stds["assumed_motion_std"] is None else np.diag(stds["assumed_motion_std"] ** 2),
        assumed_obs_noise=obs_cov if stds["assumed_obs_std"] is None else np.diag(stds["assumed_obs_std"] ** 2),
        landmark_prior_std=100.0 + mean_radius,
        noise_order="batched",
    )


def linear(n_steps: int = 40, n_landmarks: int = 6, seed: int = 0, speed: float = 1.0,
           motion_std=(0.2, 0.1, 0.01), obs_std=(0.3, 0.3), sensor_range: float = 8.0) -> Scenario:
    r"""The linear-Gaussian world of lesson 1: a car on a straight road, every factor linear.

    The car translates by its control, :math:`s_t = s_{t-1} + (u_x, u_y, 0) + w_t`
    (:class:`~slamedu.models.LinearMotion`: ``speed`` metres a step along the road, a gentle weave
    across it), and measures each landmark's offset :math:`z = m - (x, y) + v`
    (:class:`~slamedu.models.OffsetSensor`) while it is between 0 and ``sensor_range`` metres ahead
    and within 3 m to either side. The ``n_landmarks`` landmarks stand evenly along the road, 1 to
    2.5 m off it (``seed`` fixes where). The posterior is exactly Gaussian: EKF-SLAM is the Kalman
    filter here, Gauss-Newton's first step the exact smoother, and both equal filterpy's
    ``KalmanFilter`` and ``rts_smoother`` (``tests/test_scenarios.py``).
    """
    n_steps = positive_int("n_steps", n_steps)
    n_landmarks = positive_int("n_landmarks", n_landmarks)
    speed = positive_scalar("speed", speed)
    sensor_range = positive_scalar("sensor_range", sensor_range)
    motion_std, obs_std = finite_array("motion_std", motion_std, (3,)), finite_array("obs_std", obs_std, (2,))
    for key, value in (("motion_std", motion_std), ("obs_std", obs_std)):
        if np.any(value <= 0):
            raise ValueError(f"{key}: standard deviations must be > 0, got {value.tolist()}")
    rng = np.random.default_rng(seed)
    road = speed * n_steps
    along = (np.arange(n_landmarks) + 0.5) * road / n_landmarks + sensor_range / 2
    side = rng.choice([-1.0, 1.0], n_landmarks) * rng.uniform(1.0, 2.5, n_landmarks)
    controls = np.column_stack([np.full(n_steps, speed), 0.2 * speed * np.cos(np.arange(n_steps) / 4.0)])
    motion_cov, obs_cov = np.diag(motion_std ** 2), np.diag(obs_std ** 2)
    return Scenario(
        name=f"linear-T{n_steps}-M{n_landmarks}",
        landmarks=np.column_stack([along, side]),
        start_pose=np.zeros(3),
        controls=controls,
        motion=LinearMotion(),
        sensor=OffsetSensor(0.0, sensor_range, -3.0, 3.0),
        motion_noise=motion_cov,
        obs_noise=obs_cov,
        assumed_motion_noise=motion_cov,
        assumed_obs_noise=obs_cov,
        landmark_prior_std=100.0,
        noise_order="batched",
    )


SCENARIOS = {"linear": linear, "seed": seed, "circuit": circuit}


def get(name: str, **kwargs) -> Scenario:
    """A scenario by name (``"linear"``, ``"seed"`` or ``"circuit"``), with keyword arguments for generated ones."""
    choice("scenario", name, SCENARIOS)
    return SCENARIOS[name](**kwargs)
