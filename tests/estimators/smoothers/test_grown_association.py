"""The grown start (``initial="grown"``): the smoother builds its own start stretch by stretch and aligns
each re-acquisition to the map before associating it. On a circuit whose odometry misreports the steering
while no landmark is in view (the filter's heading 18 degrees off when it sees one again), EKF-SLAM with
JCBB loses the map, the smoother re-associating from it cannot repair it, and the grown start reaches the
known-association answer."""
from dataclasses import replace

import numpy as np
import pytest

import slamedu as se
from slamedu import metrics
from slamedu.association import chi2_threshold
from slamedu.estimators.smoothers import grown_association as grown

GAP = (150, 230)


@pytest.fixture(scope="module")
def world():
    """A 400-step circuit of 20 landmarks, p_D = 0.9, 0.5 clutter returns a step, no return in steps
    150-229 and the steering reported 0.0045 rad off there (dead reckoning 18 degrees off at step 230)."""
    scenario = se.scenarios.circuit(400, 20, seed=0)
    data = se.simulate(scenario, seed=0, identities=False, detection_probability=0.9, clutter_rate=0.5)
    keep = (data.obs_step < GAP[0]) | (data.obs_step >= GAP[1])
    controls = data.controls.copy()
    controls[GAP[0]:GAP[1], 1] += 0.0045
    data = replace(data, obs_step=data.obs_step[keep], obs_landmark=data.obs_landmark[keep], obs_z=data.obs_z[keep],
                   true_obs_landmark=data.true_obs_landmark[keep], controls=controls,
                   dead_reckoning=scenario.motion.rollout(scenario.start_pose, controls))
    return scenario.model(), data


@pytest.fixture(scope="module")
def runs(world):
    model, data = world
    known = data.with_true_identities()
    ekf = se.EKFSLAM(model, progress=False, association="jcbb").run(data)
    return {"known": se.GaussNewtonSmoother(model, progress=False).run(known),
            "from ekf": se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=ekf),
            "grown": grown.grown_association(model, data)}


def test_the_grown_start_recovers_where_the_filters_start_is_lost(world, runs):
    model, data = world
    known = metrics.ate(runs["known"], data.with_true_identities())
    assert metrics.ate(runs["from ekf"], data) > 2 * known  # the filter's start: lost, and not repaired
    assert metrics.ate(runs["grown"], data) <= 1.10 * known
    scores = metrics.association_scores(runs["grown"], data)
    assert scores["precision"] >= 0.99 and scores["n_spurious"] == 0
    assert runs["grown"].method.endswith("grown start") and runs["grown"].kind == "smoother"


def test_the_reacquisition_is_aligned(world, runs):
    model, data = world
    assert grown.reacquisitions(data, 40).tolist() == [GAP[1]]
    (step, turn, shift, cost, before), = runs["grown"].info.alignments
    assert step == GAP[1] and turn < -5 and cost < before  # the drift turned back


def test_compare_starts_the_smoothers_from_it(world, runs):
    model, data = world
    estimates, rows = se.compare(data, model, "gauss-newton", association="jcbb", initial="grown", progress=False)
    np.testing.assert_allclose(estimates["gauss-newton"].poses, runs["grown"].poses, atol=1e-6)
    with pytest.raises(ValueError, match="initial: 'grown' is a start for unknown association"):
        se.estimators.registry.Options(initial="grown")


def test_align_finds_a_known_turn_and_shift(rng):
    """Returns taken from poses the search must turn by -20 degrees and shift by (0.4, -0.3) m to explain."""
    model = se.scenarios.circuit(50, 10, seed=0).model()
    sensor, r = model.sensor, model.obs_noise
    landmarks = rng.uniform(-8, 8, (12, 2))
    true = np.column_stack([np.linspace(0, 3, 20), np.linspace(0, 1, 20), np.full(20, 0.3)])
    steps = np.repeat(np.arange(20), 12)
    z = sensor.h(true[steps], landmarks[np.tile(np.arange(12), 20)])
    z = z + rng.multivariate_normal(np.zeros(2), r, len(z))
    near = z[:, 0] < 6
    drifted = grown.rigid(true, true[0], np.radians(20), np.zeros(2))
    drifted = grown.rigid(drifted, drifted[0], 0.0, np.array([-0.4, 0.3]))
    charge, test = 0.5 * chi2_threshold(0.99, 2), 0.5 * chi2_threshold(0.99, 3)
    turn, shift, cost, before = grown.align(sensor, r, drifted[steps[near]], z[near], landmarks, charge, test)
    assert abs(np.degrees(turn) + 20) <= 1.0 and np.linalg.norm(shift - [0.4, -0.3]) < 0.15
    assert cost < 1.5 * near.sum() < 0.5 * before  # a return's expected cost at the truth: half a chi-square of 2 dof, 1
    # nothing to explain: no correction
    assert grown.align(sensor, r, true[:1], z[:1], np.zeros((0, 2)), charge, test)[:2] == (0.0, pytest.approx([0, 0]))


def test_one_return_is_not_aligned():
    """A turn and a shift explain any single return: the likelihood-ratio test keeps the poses."""
    model = se.scenarios.circuit(50, 10, seed=0).model()
    sensor, r = model.sensor, model.obs_noise
    pose = np.array([[0.0, 0.0, 0.0]])
    z = sensor.h(pose, np.array([[3.0, 1.0]]))
    charge, test = 0.5 * chi2_threshold(0.99, 2), 0.5 * chi2_threshold(0.99, 3)
    turn, shift, cost, before = grown.align(sensor, r, pose, z, np.array([[2.0, -1.0]]), charge, test)
    assert turn == 0.0 and np.all(shift == 0) and cost == before


def test_nearest_keeps_only_clear_pairings():
    model = se.scenarios.circuit(50, 10, seed=0).model()
    sensor, r = model.sensor, model.obs_noise
    poses = np.zeros((3, 3))
    landmarks = np.array([[3.0, 0.0], [3.0, 0.01], [0.0, 4.0]])
    z = sensor.h(poses, landmarks[[0, 2, 2]] + [[0, 0], [0, 0], [0, 3]])
    # the first is as close to landmark 1 as to 0: ambiguous; the second is landmark 2; the third none
    np.testing.assert_array_equal(grown.nearest(sensor, r, poses, z, landmarks, 0.99), [-1, 2, -1])


def test_boundaries_and_bad_options(world):
    model, data = world
    ends = grown.boundaries(data, 200, 40, 60)
    assert ends == [200, 290, 400]  # every 200 steps, and 60 steps after the re-acquisition at 230
    with pytest.raises(ValueError, match="strategy"):
        grown.grown_association(model, data, strategy="known")
    with pytest.raises(ValueError, match="max_turn"):
        grown.grown_association(model, data, max_turn=-1.0)
    with pytest.raises(ValueError, match="gap"):
        grown.reacquisitions(data, 0)
