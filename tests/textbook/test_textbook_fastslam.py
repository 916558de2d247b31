"""The textbook FastSLAM 1.0 (slamedu.textbook.fastslam) gives the numbers of the fast FastSLAM.

Like for like: the fast filter with ``version=1`` (explicit: the default may change), no gate, the
textbook's resampling (systematic, below half N), and the same seed. Both draw the same random
numbers in the same order, so the runs agree to rounding (1e-9), resamplings included.
"""
import dataclasses

import numpy as np
import pytest

import slamedu as se
from slamedu.estimators.filters import particle_tools
from slamedu.textbook import fastslam

ATOL = 1e-9


def fast_fastslam(model, data, n_particles, seed):
    return se.FastSLAM(model, n_particles=n_particles, version=1, resampling="systematic", resample_threshold=0.5,
                       gating=None, seed=seed, progress=False).run(data)


@pytest.mark.parametrize("motion", ["car", "velocity"])
def test_the_textbook_fastslam_is_the_fast_one_on_a_small_circuit(motion):
    world = se.scenarios.circuit(40, 10, landmarks_in_view=4, seed=2, motion=motion)
    data = se.simulate(world, seed=0)
    model = world.model()
    poses, landmarks, particles = fastslam.fastslam(data, model, n_particles=30, seed=3)
    fast = fast_fastslam(model, data, 30, 3)
    assert fast.info.resampled.sum() >= 3  # the resampler's path is exercised, and matched
    np.testing.assert_allclose(poses, fast.poses, rtol=0, atol=ATOL)
    np.testing.assert_allclose(landmarks, fast.landmarks, rtol=0, atol=ATOL)
    final = np.array([p.pose for p in particles])
    np.testing.assert_allclose(final, fast.posterior.poses, rtol=0, atol=ATOL)
    seen = set(data.obs_landmark.tolist())
    assert len(particles) == 30 and all(set(p.landmarks) == seen for p in particles)


def test_several_sightings_of_one_landmark_in_a_step():
    """Every measurement twice: the first places a new landmark and the second updates it, a known
    one is updated twice, and each sighting weighs the particle, as the fast filter's rounds do."""
    world = se.scenarios.circuit(30, 8, landmarks_in_view=3, seed=5, motion="velocity")
    data = se.simulate(world, seed=2)
    model = world.model(matched=True)
    rng = np.random.default_rng(3)
    order = np.repeat(np.arange(data.n_obs), 2)
    z = data.obs_z[order] + rng.multivariate_normal(np.zeros(2), model.obs_noise, len(order))
    z[:, 1] = se.wrap_angle(z[:, 1])
    doubled = dataclasses.replace(data, obs_step=data.obs_step[order], obs_landmark=data.obs_landmark[order], obs_z=z)
    poses, landmarks, _ = fastslam.fastslam(doubled, model, n_particles=20, seed=1)
    fast = fast_fastslam(model, doubled, 20, 1)
    assert fast.info.n_rounds == 2
    np.testing.assert_allclose(poses, fast.poses, rtol=0, atol=ATOL)
    np.testing.assert_allclose(landmarks, fast.landmarks, rtol=0, atol=ATOL)


def test_the_low_variance_sampler_is_the_fast_filters():
    """From the same generator state, the same indices as the fast filter's systematic resampler, and
    each particle kept floor(N w) or ceil(N w) times."""
    for seed in range(5):
        weights = np.random.default_rng(seed).dirichlet(np.full(50, 0.3))
        ours = fastslam.low_variance_resample(weights, np.random.default_rng(seed + 10))
        theirs = particle_tools.resample(weights, "systematic", np.random.default_rng(seed + 10))
        np.testing.assert_array_equal(ours, theirs)
        copies = np.bincount(ours, minlength=50)
        assert np.all(copies >= np.floor(50 * weights) - 1e-12) and np.all(copies <= np.ceil(50 * weights) + 1e-12)


def test_one_step_by_hand():
    """A step with one known and one new landmark: the known one's covariance shrinks, the new one
    gets G_z R G_z^T, the weights are normalised and, unequal after the update, some particle is best."""
    world = se.scenarios.circuit(10, 5, landmarks_in_view=3, seed=1)
    model = world.model()
    rng = np.random.default_rng(0)
    particles = [fastslam.Particle(np.zeros(3), -np.log(8)) for _ in range(8)]
    particles, _, _ = fastslam.fastslam_step(particles, np.array([2.0, 0.0]), [0], [np.array([5.0, 0.3])], model, rng)
    P_before = particles[0].landmarks[0][1].copy()
    particles, pose, _ = fastslam.fastslam_step(particles, np.array([2.0, 0.0]), [0, 1],
                                                [np.array([3.0, 0.5]), np.array([4.0, -0.2])], model, rng)
    assert np.all(np.linalg.eigvalsh(P_before - particles[0].landmarks[0][1]) > -1e-12)
    G_s, G_z = model.sensor.inverse_jacobians(particles[0].pose, np.array([4.0, -0.2]))
    np.testing.assert_allclose(particles[0].landmarks[1][1], G_z @ model.obs_noise @ G_z.T, rtol=1e-12)
    weights = np.exp([p.log_weight for p in particles])
    assert weights.sum() == pytest.approx(1.0, abs=1e-12) and weights.std() > 0
    assert np.all(np.isfinite(pose))


def test_bad_input_names_the_field():
    world = se.scenarios.circuit(10, 5, landmarks_in_view=3, seed=1)
    data = se.simulate(world, seed=0)
    with pytest.raises(TypeError, match="model: expected a SlamModel"):
        fastslam.fastslam(data, world)
    with pytest.raises(ValueError, match="n_particles: expected a whole number >= 1"):
        fastslam.fastslam(data, world.model(), n_particles=0)
