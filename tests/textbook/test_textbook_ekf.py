"""The textbook EKF-SLAM (slamedu.textbook.ekf) gives the numbers of the fast EKFSLAM.

Like for like: the fast filter's defaults (``update="sequential"``, each measurement linearised
at the mean the previous one left; the gate the model's) are the textbook's order and gate. The
fast filter's covariance drops the Joseph form's gain-rounding terms, which is why the two agree
to 1e-9 rather than bit for bit.
"""
import dataclasses

import numpy as np
import pytest

import slamedu as se
from slamedu.textbook import ekf

ATOL = 1e-9


def assert_same(textbook, fast):
    poses, pose_covs, landmarks, landmark_covs = textbook
    np.testing.assert_allclose(poses, fast.poses, rtol=0, atol=ATOL)
    np.testing.assert_allclose(pose_covs, fast.pose_covs, rtol=0, atol=ATOL)
    np.testing.assert_allclose(landmarks, fast.landmarks, rtol=0, atol=ATOL)
    np.testing.assert_allclose(landmark_covs, fast.landmark_covs, rtol=0, atol=ATOL)


@pytest.mark.parametrize("motion", ["car", "velocity"])
def test_the_textbook_ekf_is_the_fast_one_on_a_small_circuit(motion):
    world = se.scenarios.circuit(60, 12, landmarks_in_view=4, seed=2, motion=motion)
    data = se.simulate(world, seed=0)
    model = world.model()
    assert model.gate is None
    fast = se.EKFSLAM(model, progress=False).run(data)
    assert_same(ekf.ekf_slam(data, model), fast)
    assert fast.info.n_updates > 40 and fast.info.n_initialised == 10  # re-sightings used, not only placements


def test_the_textbook_ekf_is_the_fast_one_on_the_seed_world(seed_world, seed_data):
    model = seed_world.model(matched=True)
    assert_same(ekf.ekf_slam(seed_data, model), se.EKFSLAM(model, progress=False).run(seed_data))


def test_the_same_gate_rejects_the_same_measurements():
    """A tight gate (0.9: one good re-sighting in ten rejected) exercises the rejection path."""
    world = se.scenarios.circuit(60, 12, landmarks_in_view=4, seed=2)
    data = se.simulate(world, seed=0)
    model = world.model().replace(gate=0.9)
    fast = se.EKFSLAM(model, progress=False).run(data)
    assert fast.info.n_gated > 0
    assert_same(ekf.ekf_slam(data, model), fast)
    ungated = ekf.ekf_slam(data, model.replace(gate=None))
    assert np.abs(ungated[0] - fast.poses).max() > 1e-6  # the gate changed the answer


def test_several_sightings_of_one_landmark_in_a_step():
    """Every measurement twice: a new landmark is placed from its first sighting and updated with
    its second, a known one updated twice, in the fast filter's order."""
    world = se.scenarios.circuit(40, 10, landmarks_in_view=4, seed=5, motion="velocity")
    data = se.simulate(world, seed=2)
    model = world.model(matched=True)
    rng = np.random.default_rng(3)
    order = np.repeat(np.arange(data.n_obs), 2)
    z = data.obs_z[order] + rng.multivariate_normal(np.zeros(2), model.obs_noise, len(order))
    z[:, 1] = se.wrap_angle(z[:, 1])
    doubled = dataclasses.replace(data, obs_step=data.obs_step[order], obs_landmark=data.obs_landmark[order], obs_z=z)
    assert_same(ekf.ekf_slam(doubled, model), se.EKFSLAM(model, progress=False).run(doubled))


def test_one_step_by_hand():
    """Predict, place, update: the covariance stays symmetric and a measurement never adds uncertainty."""
    world = se.scenarios.circuit(10, 5, landmarks_in_view=3, seed=1)
    model = world.model()
    mu, P = np.zeros(3 + 2 * 5), np.zeros((13, 13))
    mu, P = ekf.predict(mu, P, np.array([2.0, 0.1]), model)
    np.testing.assert_allclose(P[:3, :3], model.motion_noise, rtol=0, atol=1e-15)  # from a known start: Q
    z = model.sensor.h(mu[:3], np.array([8.0, 3.0]))
    mu, P = ekf.add_landmark(mu, P, z, 2, model)
    np.testing.assert_allclose(mu[ekf.rows(2)], [8.0, 3.0], rtol=0, atol=1e-12)
    mu2, P2, nis = ekf.update(mu, P, z + np.array([0.1, 0.0]), 2, model)
    assert nis > 0 and np.allclose(P2, P2.T, rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(P - P2) > -1e-12)  # P - P+ is positive semi-definite
    _, P3, _ = ekf.update(mu, P, z + np.array([100.0, 0.0]), 2, model, gate=13.8)
    assert P3 is P  # gated: the belief unchanged


def test_bad_input_names_the_field():
    world = se.scenarios.circuit(10, 5, landmarks_in_view=3, seed=1)
    model = world.model()
    mu, P = np.zeros(13), np.zeros((13, 13))
    mu, P = ekf.predict(mu, P, np.array([2.0, 0.1]), model)
    z = np.array([5.0, 0.2])
    with pytest.raises(ValueError, match="j: landmark 1 is not in the state yet"):
        ekf.update(mu, P, z, 1, model)
    with pytest.raises(ValueError, match="j: landmark 7 is not a slot"):
        ekf.add_landmark(mu, P, z, 7, model)
    mu, P = ekf.add_landmark(mu, P, z, 1, model)
    with pytest.raises(ValueError, match="j: landmark 1 is already in the state"):
        ekf.add_landmark(mu, P, z, 1, model)
    with pytest.raises(TypeError, match="model: expected a SlamModel"):
        ekf.ekf_slam(se.simulate(world, seed=0), world)
