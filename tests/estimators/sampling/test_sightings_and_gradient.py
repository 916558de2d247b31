"""The sampler's sightings frame (each pose by the range and bearing of a landmark it sees) and its
gradient by hand: both against torch's autograd, on the seed world, a circuit and the linear world."""
import dataclasses
import warnings

import numpy as np
import pytest
import torch

import slamedu as se
from slamedu.estimators.sampling import HMC
from slamedu.estimators.sampling.frames import FRAMES, SightingFrame, make_frame
from slamedu.estimators.sampling.gradient import BatchLogPosterior
from slamedu.factors import FactorGraph


@pytest.fixture(scope="module")
def seed_world():
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    return world.model(matched=True), data


def test_the_sightings_frame_round_trips_and_its_volume_is_the_product_of_the_ranges(seed_world):
    model, data = seed_world
    graph = FactorGraph(model, data)
    frame = SightingFrame(graph)
    # every step from 1 that sees a landmark is written by the farthest one it sees (step 6 sees none)
    seen = np.unique(data.obs_step[data.obs_step >= 1])
    assert np.array_equal(frame.steps, seen) and 6 not in frame.steps
    rows = np.flatnonzero(data.obs_step == 17)  # step 17 sees landmarks 1 (17.4 m) and 3 (33.7 m)
    assert frame.landmarks[list(frame.steps).index(17)] == data.obs_landmark[rows[np.argmax(data.obs_z[rows, 0])]]
    x = graph.pack(data.true_poses, data.true_landmarks)
    y = torch.as_tensor(frame.from_world(x))
    poses, landmarks = graph.unpack(frame.to_world(y).numpy())
    assert np.allclose(se.wrap_angle(poses[:, 2] - data.true_poses[:, 2]), 0, atol=1e-9)
    assert np.allclose(poses[:, :2], data.true_poses[:, :2], atol=1e-9)
    assert np.allclose(landmarks, data.true_landmarks, atol=1e-9)
    # the coordinates of a sighted pose are the range and bearing it sees its landmark at
    t, j = frame.steps[0], frame.landmarks[0]
    offset = data.true_landmarks[j] - data.true_poses[t, :2]
    assert y[3 * t].item() == pytest.approx(np.linalg.norm(offset))
    assert y[3 * t + 1].item() == pytest.approx(se.wrap_angle(np.arctan2(offset[1], offset[0]) - data.true_poses[t, 2]))
    sign, log_det = np.linalg.slogdet(torch.func.jacrev(frame.to_world)(y).numpy())
    assert sign != 0 and log_det == pytest.approx(frame.log_det(y).item(), abs=1e-9)
    assert frame.log_det(y).item() == pytest.approx(np.log(y.numpy()[3 * frame.steps]).sum())


def test_the_sightings_frame_leaves_a_linear_sensor_alone():
    world = se.scenarios.linear(n_steps=10, n_landmarks=3, seed=0)
    frame = SightingFrame(FactorGraph(world.model(), se.simulate(world, seed=0)))
    assert len(frame.steps) == 0  # an offset sensor is linear already: the first-pose frame


@pytest.mark.parametrize("name", FRAMES)
def test_each_frames_pull_back_is_autograds(seed_world, name):
    model, data = seed_world
    graph = FactorGraph(model, data)
    frame = make_frame(name, graph)
    rng = np.random.default_rng(0)
    y = frame.from_world(graph.pack(data.true_poses, data.true_landmarks))[None] + 0.05 * rng.standard_normal((3, graph.n_vars))
    y_t = torch.as_tensor(y).requires_grad_(True)
    x = frame.to_world(y_t)
    g_x = rng.standard_normal(x.shape)
    (expected,) = torch.autograd.grad((x * torch.as_tensor(g_x)).sum() + frame.log_det(y_t).sum(), y_t)
    mine = frame.pull_back(y, x.detach().numpy(), g_x) + frame.log_det_gradient(y)
    assert np.allclose(mine, expected.numpy(), rtol=1e-10, atol=1e-10)


def _worlds():
    seed = se.scenarios.seed()
    circuit = se.scenarios.circuit(12, 5, seed=0)
    linear = se.scenarios.linear(n_steps=10, n_landmarks=3, seed=0)
    huber = dataclasses.replace(circuit.model(), obs_loss="huber")
    return [(seed.model(matched=True), se.simulate(seed, seed=0)), (circuit.model(), se.simulate(circuit, seed=0)),
            (huber, se.simulate(circuit, seed=0)), (linear.model(), se.simulate(linear, seed=0))]


@pytest.mark.parametrize("case", range(4), ids=["seed", "circuit", "circuit-huber", "linear"])
def test_the_log_joint_and_its_gradient_by_hand_are_autograds(case):
    model, data = _worlds()[case]
    graph = FactorGraph(model, data)
    x = graph.pack(data.true_poses, data.true_landmarks)[None] + 0.3 * np.random.default_rng(1).standard_normal((4, graph.n_vars))
    log_p, gradient = BatchLogPosterior(graph)(x)
    x_t = torch.as_tensor(x).requires_grad_(True)
    expected = graph.log_posterior_torch(x_t)
    (expected_gradient,) = torch.autograd.grad(expected.sum(), x_t)
    assert np.allclose(log_p, expected.detach().numpy(), rtol=1e-12, atol=1e-8)
    assert np.allclose(gradient, expected_gradient.numpy(), rtol=1e-10, atol=1e-8 * np.abs(expected_gradient.numpy()).max())


def test_hmc_by_hand_takes_autograds_steps(seed_world):
    """Same seed, same trajectories: the two gradients agree to rounding (a short run, before chaos
    lets rounding flip an acceptance)."""
    model, data = seed_world
    laplace = se.GaussNewtonSmoother(model, progress=False).run(data)
    runs = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # far too short to converge
        for gradient in ("by hand", "autograd"):
            runs[gradient] = HMC(model, n_chains=4, n_draws=8, n_warmup=2, progress=False, seed=0,
                                 gradient=gradient).run(data, initial=laplace)
    assert np.allclose(runs["by hand"].posterior.draws, runs["autograd"].posterior.draws, atol=1e-8)
    with pytest.raises(ValueError, match="gradient"):
        HMC(model, gradient="numeric")
