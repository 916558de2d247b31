"""Every analytic Jacobian against torch.autograd and against finite differences (se.check_jacobian, angle
outputs wrapped), numpy against torch, and bad parameters."""
import math

import numpy as np
import pytest
import torch

import slamedu as se
from slamedu.models import CarMotion, RangeBearingSensor, SlamModel, VelocityMotion

N_POINTS = 200


def random_states(rng, n=N_POINTS):
    """Random poses; a third of the headings within 1e-3 of +-pi."""
    states = np.column_stack([rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-np.pi, np.pi, n)])
    near_seam = rng.random(n) < 1 / 3
    states[near_seam, 2] = np.where(rng.random(near_seam.sum()) < 0.5, np.pi - 1e-3, -np.pi + 1e-3) \
        + rng.uniform(-1e-3, 1e-3, near_seam.sum())
    states[:, 2] = se.wrap_angle(states[:, 2])
    return states


def autograd_jacobian(function, at, *others):
    """Batched Jacobian of ``function(at, *others)`` with respect to ``at``: (N, out, in)."""
    rows = []
    for i in range(len(at)):
        args = [torch.tensor(o[i]) for o in others]
        rows.append(torch.autograd.functional.jacobian(lambda v: function(v, *args), torch.tensor(at[i])).numpy())
    return np.stack(rows)


@pytest.mark.parametrize("motion", [CarMotion(dt=1.0, wheelbase=2.0), CarMotion(dt=0.1, wheelbase=2.7),
                                    VelocityMotion(dt=1.0), VelocityMotion(dt=0.2)], ids=repr)
def test_motion_jacobians_match_autograd(motion, rng):
    states = random_states(rng)
    controls = np.column_stack([rng.uniform(-2, 8, N_POINTS), rng.uniform(-0.6, 0.6, N_POINTS)])
    jac_state, jac_control = motion.jacobians(states, controls)
    assert jac_state.shape == (N_POINTS, 3, 3) and jac_control.shape == (N_POINTS, 3, 2)
    assert np.allclose(jac_state, autograd_jacobian(lambda s, u: motion.f(s, u), states, controls), atol=1e-10)
    assert np.allclose(jac_control, autograd_jacobian(lambda u, s: motion.f(s, u), controls, states), atol=1e-10)
    assert se.check_jacobian(lambda s: motion.f(s, controls), states, jac_state, angle_outputs=(2,))
    assert se.check_jacobian(lambda u: motion.f(states, u), controls, jac_control, angle_outputs=(2,))


def test_sensor_jacobians_match_autograd(rng):
    sensor = RangeBearingSensor()
    poses = random_states(rng)
    landmarks = poses[:, :2] + rng.uniform(2, 40, (N_POINTS, 1)) * np.column_stack(
        [np.cos(a := rng.uniform(-np.pi, np.pi, N_POINTS)), np.sin(a)])
    h_pose, h_landmark = sensor.jacobians(poses, landmarks)
    assert np.allclose(h_pose, autograd_jacobian(lambda p, m: sensor.h(p, m), poses, landmarks), atol=1e-10)
    assert np.allclose(h_landmark, autograd_jacobian(lambda m, p: sensor.h(p, m), landmarks, poses), atol=1e-10)
    assert se.check_jacobian(lambda p: sensor.h(p, landmarks), poses, h_pose, angle_outputs=(1,))
    assert se.check_jacobian(lambda m: sensor.h(poses, m), landmarks, h_landmark, angle_outputs=(1,))


def test_inverse_model_and_its_jacobians(rng):
    sensor = RangeBearingSensor()
    poses = random_states(rng)
    z = np.column_stack([rng.uniform(1, 50, N_POINTS), rng.uniform(-0.9, 0.9, N_POINTS)])
    landmarks = sensor.inverse(poses, z)
    assert np.allclose(sensor.h(poses, landmarks), z, atol=1e-9)  # inverse really inverts h
    g_pose, g_z = sensor.inverse_jacobians(poses, z)
    assert np.allclose(g_pose, autograd_jacobian(lambda p, zz: sensor.inverse(p, zz), poses, z), atol=1e-10)
    assert np.allclose(g_z, autograd_jacobian(lambda zz, p: sensor.inverse(p, zz), z, poses), atol=1e-10)
    assert se.check_jacobian(lambda p: sensor.inverse(p, z), poses, g_pose)
    assert se.check_jacobian(lambda zz: sensor.inverse(poses, zz), z, g_z)


def test_numpy_and_torch_evaluate_the_same_formulas(rng):
    motion, sensor = CarMotion(), RangeBearingSensor()
    states = random_states(rng)
    controls = np.column_stack([rng.uniform(0, 5, N_POINTS), rng.uniform(-0.5, 0.5, N_POINTS)])
    landmarks = rng.uniform(-60, 60, (N_POINTS, 2))
    assert np.allclose(motion.f(states, controls), motion.f(torch.tensor(states), controls).numpy())
    assert np.allclose(sensor.h(states, landmarks), sensor.h(torch.tensor(states), torch.tensor(landmarks)).numpy())
    for a, b in zip(sensor.jacobians(states, landmarks), sensor.jacobians(torch.tensor(states), torch.tensor(landmarks))):
        assert np.allclose(a, b.numpy())


def test_broadcasting_one_pose_many_landmarks():
    sensor = RangeBearingSensor()
    z = sensor.h(np.array([0.0, 0.0, 0.0]), np.array([[10.0, 0.0], [0.0, 10.0], [-10.0, 0.0]]))
    assert np.allclose(z, [[10, 0], [10, np.pi / 2], [10, -np.pi]])


def test_visibility_limits():
    sensor = RangeBearingSensor(1.0, 50.0, -0.3 * np.pi, 0.3 * np.pi)
    pose = np.zeros(3)
    landmarks = np.array([[10, 0], [0.5, 0], [60, 0], [0, 10], [10, 10 * np.tan(0.29 * np.pi)]])
    assert sensor.visible(pose, landmarks).tolist() == [True, False, False, False, True]


def test_seed_car_step_matches_the_notebook():
    """The seed's simulate_movement for one step: x + v dt cos(theta + phi), heading + v dt / b sin(phi)."""
    s, u = np.array([0.0, -5.0, 0.0]), np.array([5.0, 0.05 * np.pi])
    expected = [5 * np.cos(0.05 * np.pi), -5 + 5 * np.sin(0.05 * np.pi), 2.5 * np.sin(0.05 * np.pi)]
    assert np.allclose(CarMotion(1.0, 2.0).f(s, u), expected)


def test_velocity_model_straight_and_turning():
    motion = VelocityMotion(dt=1.0)
    assert np.allclose(motion.f(np.zeros(3), np.array([2.0, 0.0])), [2, 0, 0])
    turned = motion.f(np.zeros(3), np.array([1.0, math.pi / 2]))
    assert np.allclose(turned, [math.cos(math.pi / 4), math.sin(math.pi / 4), math.pi / 2])


@pytest.mark.parametrize("kwargs, field", [
    (dict(min_range=5.0, max_range=5.0), "min_range"),
    (dict(min_range=-1.0), "min_range"),
    (dict(max_range=float("nan")), "max_range"),
    (dict(min_bearing=-4.0), "min_bearing"),
    (dict(max_bearing=3.5), "max_bearing"),
    (dict(min_bearing=0.5, max_bearing=0.1), "min_bearing"),
])
def test_sensor_rejects_bad_limits(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RangeBearingSensor(**kwargs)


@pytest.mark.parametrize("make, field", [
    (lambda: CarMotion(dt=0.0), "dt"), (lambda: CarMotion(wheelbase=-2), "wheelbase"),
    (lambda: VelocityMotion(dt=float("inf")), "dt"),
])
def test_motion_rejects_bad_parameters(make, field):
    with pytest.raises(ValueError, match=field):
        make()


@pytest.mark.parametrize("changes, field, message", [
    (dict(motion_noise=np.eye(2)), "motion_noise", "shape"),
    (dict(motion_noise=-np.eye(3)), "motion_noise", "positive definite"),
    (dict(motion_noise=np.array([[1, 0.5, 0], [0, 1, 0], [0, 0, 1.0]])), "motion_noise", "symmetric"),
    (dict(obs_noise=np.diag([0.1, np.nan])), "obs_noise", "finite"),
    (dict(obs_noise=np.diag([0.1, 0.0])), "obs_noise", "positive definite"),
    (dict(landmark_prior_std=0.0), "landmark_prior_std", "> 0"),
    (dict(landmark_prior_mean=[0, 0, 0]), "landmark_prior_mean", "shape"),
    (dict(n_landmarks=0), "n_landmarks", ">= 1"),
])
def test_slam_model_rejects_bad_noise(changes, field, message):
    fields = dict(motion=CarMotion(), sensor=RangeBearingSensor(), motion_noise=np.eye(3) * 0.01,
                  obs_noise=np.eye(2) * 1e-4)
    fields.update(changes)
    with pytest.raises(ValueError, match=f"{field}.*{message}"):
        SlamModel(**fields)


def test_slam_model_type_checks_and_replace():
    with pytest.raises(TypeError, match="motion"):
        SlamModel(motion="car", sensor=RangeBearingSensor(), motion_noise=np.eye(3), obs_noise=np.eye(2))
    model = se.scenarios.seed().model()
    wider = model.replace(motion_noise=np.eye(3) * 0.01)
    assert np.allclose(wider.motion_noise, np.eye(3) * 0.01) and np.allclose(model.motion_noise, np.eye(3) * 1e-4)
