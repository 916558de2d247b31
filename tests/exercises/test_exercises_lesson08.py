"""Lesson 8's checkers: the references pass, typical mistakes fail with a useful message (each hint only
on the mistake it names)."""
import numpy as np
import pytest

import slamedu as se
from slamedu.exercises import lesson08

from slamedu.exercises.solutions import lesson08 as solution


def test_reference_solutions_pass():
    assert lesson08.check_mad_std(solution.mad_std)
    assert lesson08.check_align_rigid(solution.align_rigid)


def test_mad_mistakes():
    assert "1.4826" in lesson08.check_mad_std(lambda v: np.median(np.abs(v - np.median(v)))).message
    assert "plain standard deviation" in lesson08.check_mad_std(np.std).message
    assert "from the median" in lesson08.check_mad_std(lambda v: 1.482602218505602 * np.median(np.abs(v))).message
    assert "not implemented" in lesson08.check_mad_std(_todo).message


def test_alignment_mistakes():
    def reflection(p, q):
        p_mean, q_mean = p.mean(0), q.mean(0)
        u, _, vt = np.linalg.svd((q - q_mean).T @ (p - p_mean))
        return u @ vt, q_mean - u @ vt @ p_mean

    assert "reflection" in lesson08.check_align_rigid(reflection).message

    def transposed(p, q):
        r, _ = solution.align_rigid(p, q)
        return r.T, q.mean(0) - r.T @ p.mean(0)

    assert not lesson08.check_align_rigid(transposed)
    assert "(R, t)" in lesson08.check_align_rigid(lambda p, q: 3).message


def _step(run):
    return se.datasets.calibrate_noise(run.data, se.VelocityMotion(run.dt), run.sensor, horizon=1, obs_horizon=1)


HINTS_ONE_STEP = ("100-step sums", "not variances", "plain standard deviations", "obs_horizon=1 as well",
                  "horizon=1 as well", "the gate is", "expected a SlamModel")


def _only(feedback, hint, hints):
    """The feedback failed, names ``hint``, and no other hint of ``hints``."""
    assert not feedback, feedback.message
    assert hint in feedback.message, feedback.message
    others = [h for h in hints if h != hint and h in feedback.message and h not in hint]
    assert not others, (hint, others, feedback.message)


def test_one_step_model_passes_and_reports_what_the_ekf_did():
    feedback = lesson08.check_one_step_model(solution.one_step_model)
    assert feedback, feedback.message
    gated = int(feedback.message.split("gates ")[1].split(" of")[0].replace(",", ""))
    ate = float(feedback.message.split("ATE ")[1].split(" m")[0])
    assert gated > 1000 and ate > 1.0  # the one-step noise makes the gate reject most measurements, and the robot is lost
    assert "passes 1 m first at" in feedback.message


@pytest.mark.parametrize("mistake, hint", [
    (lambda run: run.model(), "100-step sums"),
    (lambda run: run.model(motion_std=_step(run).step_motion_std ** 2, obs_std=_step(run).step_obs_std ** 2), "not variances"),
    (lambda run: run.model(motion_std=_step(run).plain_motion_std, obs_std=_step(run).plain_obs_std), "plain standard deviations"),
    (lambda run: run.model(motion_std=_step(run).step_motion_std), "obs_horizon=1 as well"),
    (lambda run: run.model(obs_std=_step(run).step_obs_std), "horizon=1 as well"),
    (lambda run: run.model(motion_std=_step(run).step_motion_std, obs_std=_step(run).step_obs_std, robust=False), "the gate is"),
    (lambda run: (_step(run).step_motion_std, _step(run).step_obs_std), "expected a SlamModel"),
])
def test_one_step_model_mistakes(mistake, hint):
    _only(lesson08.check_one_step_model(mistake), hint, HINTS_ONE_STEP)


def test_one_step_model_wrong_numbers_get_the_entry():
    feedback = lesson08.check_one_step_model(lambda run: run.model(motion_std=2 * _step(run).step_motion_std,
                                                                   obs_std=_step(run).step_obs_std))
    assert not feedback and "the x entry is wrong" in feedback.message, feedback.message
    assert not any(h in feedback.message for h in HINTS_ONE_STEP), feedback.message


HINTS_TRANSFER = ("own calibration", "one-step spreads", "gate and loss", "expected a SlamModel")


def test_transferred_model_passes_and_reports_both_directions():
    feedback = lesson08.check_transferred_model(solution.transferred_model)
    assert feedback, feedback.message
    assert "robot 3 with robot 2's calibration" in feedback.message
    assert "robot 2 with robot 3's calibration" in feedback.message


@pytest.mark.parametrize("mistake, hint", [
    (lambda source, target: target.model(), "own calibration"),
    (lambda source, target: target.model(motion_std=source.calibration.step_motion_std,
                                         obs_std=source.calibration.step_obs_std), "one-step spreads"),
    (lambda source, target: source.model(), "gate and loss"),
    (lambda source, target: source.calibration, "expected a SlamModel"),
])
def test_transferred_model_mistakes(mistake, hint):
    _only(lesson08.check_transferred_model(mistake), hint, HINTS_TRANSFER)


def test_transferred_model_wrong_numbers_get_the_entry():
    feedback = lesson08.check_transferred_model(
        lambda source, target: target.model(motion_std=source.calibration.motion_std, obs_std=2 * source.calibration.obs_std))
    assert not feedback and "the range entry is wrong" in feedback.message, feedback.message
    assert not any(h in feedback.message for h in HINTS_TRANSFER), feedback.message


def _todo(*args):
    raise NotImplementedError
