"""The capstone's checker passes the worked EKF-SLAM loop and names the first step and quantity a wrong
loop gets wrong. The wrong loops are the worked solution with one line changed."""
import inspect

import numpy as np
import pytest

import slamedu as se
from slamedu.exercises import Feedback, capstone, solution
from slamedu.exercises.solutions import capstone as worked

SOURCE = inspect.getsource(worked.ekf_slam)


def changed(old, new):
    """The worked solution with ``old`` replaced by ``new``."""
    assert SOURCE.count(old) == 1, old
    namespace = {"np": np}
    exec(SOURCE.replace(old, new), namespace)  # noqa: S102 - the package's own source, one line changed
    return namespace["ekf_slam"]


def test_the_reference_is_the_fast_filter():
    data, model = capstone.capstone_world()
    assert model.gate is None
    states = capstone.reference_states(data, model)
    fast = se.EKFSLAM(model, progress=False).run(data)
    np.testing.assert_allclose([mu[:3] for mu, _ in states], fast.poses, rtol=0, atol=1e-9)
    np.testing.assert_allclose([P[:3, :3] for _, P in states], fast.pose_covs, rtol=0, atol=1e-9)
    mu, P = states[-1]
    for j in np.unique(data.obs_landmark):
        np.testing.assert_allclose(mu[3 + 2 * j:5 + 2 * j], fast.landmarks[j], rtol=0, atol=1e-9)


def test_the_worked_solution_passes_and_is_shown():
    feedback = capstone.check_ekf_slam(worked.ekf_slam)
    assert feedback, feedback.message
    shown = solution("capstone", "ekf_slam")
    assert "def ekf_slam(data, model)" in shown.code and "The capstone" in shown._repr_markdown_()
    assert solution(3, "nis").lesson == 3  # the lessons' solutions as before
    with pytest.raises(ValueError, match="name: the capstone has no exercise 'ekf'"):
        solution("capstone", "ekf")
    with pytest.raises(ValueError, match='lesson: no exercises for lesson \'final\'.*"capstone"'):
        solution("final", "ekf_slam")


def test_the_standard_form_of_the_update_is_right_too():
    """(I - KH)P equals the Joseph form for the exact gain, to rounding: well inside 1e-6."""
    assert capstone.check_ekf_slam(changed("return mu, I_KH @ P @ I_KH.T + K @ R @ K.T", "return mu, I_KH @ P"))


def test_a_heading_left_unwrapped_is_the_same_heading():
    assert capstone.check_ekf_slam(changed("mu[2] = (mu[2] + np.pi) % (2 * np.pi) - np.pi", "pass"))


def test_an_unwrapped_bearing_innovation_is_named_where_it_crosses_pi():
    feedback = capstone.check_ekf_slam(changed("y = model.sensor.residual(z, model.sensor.h(mu[:3], mu[rows]))",
                                               "y = z - model.sensor.h(mu[:3], mu[rows])"))
    assert not feedback
    assert feedback.message.startswith("step 8 ") and "the update with the re-sighting of landmark 7" in feedback.message
    assert "wrap it to [-pi, pi)" in feedback.message


def test_a_landmark_placed_without_the_pose_uncertainty():
    feedback = capstone.check_ekf_slam(changed("P[rows, rows] = G_s @ P[:3, :3] @ G_s.T + G_z @ R @ G_z.T",
                                               "P[rows, rows] = G_z @ R @ G_z.T"))
    assert not feedback and feedback.message.startswith("step 0 ") and "placing landmark 3" in feedback.message
    assert "P[9, 9] (landmark 3's own block" in feedback.message and "misses the pose's uncertainty" in feedback.message


def test_a_landmark_placed_without_cross_covariances():
    feedback = capstone.check_ekf_slam(changed("P[rows, :] = G_s @ P[:3, :]\n            P[:, rows] = P[rows, :].T",
                                               "P[rows, :] = 0\n            P[:, rows] = 0"))
    assert not feedback and "step 0 " in feedback.message and "pose/landmark 3 cross-covariance" in feedback.message
    assert "P_j,x = G_s P_s,x" in feedback.message


@pytest.mark.parametrize("old, new", [("P = F @ P @ F.T\n        P[:3, :3] += model.motion_noise", "pass"),
                                      ("P[:3, :3] += model.motion_noise", "pass")], ids=["no prediction", "no Q"])
def test_a_covariance_not_predicted(old, new):
    feedback = capstone.check_ekf_slam(changed(old, new))
    assert not feedback and feedback.message.startswith("step 0 ") and "the prediction" in feedback.message
    assert "pose's own block, pose x/pose x" in feedback.message and "P <- F P F^T + Q" in feedback.message


def test_cross_covariances_not_predicted_are_named_at_the_first_step_they_matter():
    feedback = capstone.check_ekf_slam(changed("P = F @ P @ F.T\n", "P = P.copy()\n        P[:3, :3] = F[:3, :3] @ P[:3, :3] @ F[:3, :3].T\n"))
    assert not feedback and feedback.message.startswith("step 1 ") and "the prediction" in feedback.message
    assert "must become F P_sm" in feedback.message


def test_skipped_re_sightings_are_named():
    skip = changed("            if seen[j]:\n                mu, P = update(mu, P, z, j)\n", "            pass\n")
    feedback = capstone.check_ekf_slam(skip)
    assert not feedback and "step 1 " in feedback.message and "the re-sighting of landmark" in feedback.message


def test_what_comes_back_is_checked():
    data, model = capstone.capstone_world()
    feedback = capstone.check_ekf_slam(lambda data, model: worked.ekf_slam(data, model)[:-1])
    assert not feedback and "return one belief per step, a list of 25 pairs" in feedback.message
    feedback = capstone.check_ekf_slam(lambda data, model: [(mu[:3], P[:3, :3]) for mu, P in worked.ekf_slam(data, model)])
    assert not feedback and "mu of shape (19,)" in feedback.message
    for bad in (None, "ekf_slam", 3.0):
        feedback = capstone.check_ekf_slam(lambda data, model, bad=bad: bad)
        assert isinstance(feedback, Feedback) and not feedback and "could not check" not in feedback.message
    assert "function itself" in capstone.check_ekf_slam("ekf_slam").message
    nan = capstone.check_ekf_slam(lambda data, model: [(mu * np.nan, P) for mu, P in worked.ekf_slam(data, model)])
    assert not nan and "after step 0 contains NaN" in nan.message
