"""Exercises of lesson 8, "Real data": a robust spread, the rigid alignment behind ATE, the one-step
calibration on robot 3, and whether a calibration transfers from one robot to the other."""
from __future__ import annotations

import functools

import numpy as np

from . import as_number, call_student, checker, compare_array, describe, failed, passed

MAD_TO_STD = 1.482602218505602


def reference_mad_std(values):
    values = np.asarray(values, dtype=float)
    return float(MAD_TO_STD * np.median(np.abs(values - np.median(values))))


@checker
def check_mad_std(student_mad_std):
    """``student_mad_std(values (N,)) -> float``: 1.4826 x the median absolute deviation from the median."""
    name = "robust standard deviation (MAD)"
    rng = np.random.default_rng(7)
    clean = rng.normal(3.0, 0.5, 2001)
    dirty = clean.copy()
    dirty[::25] += 40.0  # 4 % gross outliers
    for values, where in ((clean, "on Gaussian data (mean 3, sd 0.5)"), (dirty, "with 4 % outliers of +40")):
        got, error = call_student(name, student_mad_std, values.copy())
        if error is not None:
            return error
        got, error = as_number(name, got, where)
        if error is not None:
            return error
        expected = reference_mad_std(values)
        raw_mad = expected / MAD_TO_STD
        if np.isclose(got, raw_mad, rtol=1e-6):
            return failed(name, f"{where} you returned the MAD itself ({got:.4f}); multiply by 1.4826 so that it "
                                "equals the standard deviation for Gaussian noise")
        if np.isclose(got, np.std(values), rtol=1e-3):
            return failed(name, f"{where} you returned the plain standard deviation ({got:.3f}): the outliers "
                                "move it; use the median of the absolute deviations from the median")
        if np.isclose(got, MAD_TO_STD * np.median(np.abs(values)), rtol=1e-6) and not np.isclose(got, expected):
            return failed(name, f"{where}: take the deviations from the median, not from zero")
        wrong = compare_array(name, got, expected, where, labels=lambda i: "robust sd", rtol=1e-4)
        if wrong is not None:
            return wrong
    return passed(name, f"your spread is {expected:.3f} with the outliers, where the plain sd is {np.std(dirty):.2f}")


def reference_align(estimated, reference):
    p, q = np.asarray(estimated, float), np.asarray(reference, float)
    pm, qm = p.mean(0), q.mean(0)
    u, _, vt = np.linalg.svd((q - qm).T @ (p - pm))
    rotation = u @ np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0]) @ vt
    return rotation, qm - rotation @ pm


@checker
def check_align_rigid(student_align):
    """``student_align(estimated (N, 2), reference (N, 2)) -> (R (2, 2), t (2,))`` minimising
    ``sum ||R p_i + t - q_i||^2`` over rotations (no reflection) and translations."""
    name = "rigid alignment (Horn / Umeyama)"
    rng = np.random.default_rng(11)
    for case in range(3):
        q = rng.normal(size=(50, 2)) * [5, 2]
        angle = rng.uniform(-np.pi, np.pi)
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        p = (q - [1.0, -2.0]) @ rot + rng.normal(size=q.shape) * 0.05
        if case == 2:
            p[:, 0] *= -1  # a mirrored trajectory: the best *rotation* is not the reflection
        result, error = call_student(name, student_align, p.copy(), q.copy())
        if error is not None:
            return error
        try:
            rotation, translation = (np.asarray(a, float) for a in result)
        except (TypeError, ValueError):
            return failed(name, "return a pair (R, t): a 2x2 rotation and a translation of length 2")
        if rotation.shape != (2, 2) or translation.shape != (2,):
            return failed(name, f"expected R (2, 2) and t (2,), got shapes {rotation.shape} and {translation.shape}")
        if np.linalg.det(rotation) < 0:
            return failed(name, "your R is a reflection (determinant -1): flip the sign of the last singular "
                                "direction, diag(1, det(U V^T))")
        expected_r, expected_t = reference_align(p, q)
        wrong = compare_array(name, rotation, expected_r, f"case {case + 1}", rtol=1e-6, atol=1e-8)
        if wrong is None:
            wrong = compare_array(name, translation, expected_t, f"case {case + 1} (translation)", rtol=1e-6, atol=1e-8)
        if wrong is not None:
            if np.allclose(rotation, expected_r.T, atol=1e-8):
                return failed(name, f"case {case + 1}: your R is the transpose of the best one: the cross-covariance "
                                    "is sum (q - q_mean)(p - p_mean)^T, reference times estimated")
            return wrong
    return passed(name, "rotation and translation match on three trajectories, one of them mirrored")


@functools.lru_cache(maxsize=None)
def _run(robot: int):
    """The bundled recorded run MR.CLAM 6, robot 2 or 3 (loaded once)."""
    from ..datasets import mrclam

    return mrclam(6, robot=robot)


def _noise(model):
    """``(motion sd (3,), observation sd (2,))`` of a SlamModel."""
    return np.sqrt(np.diag(model.motion_noise)), np.sqrt(np.diag(model.obs_noise))


def _as_model(name: str, got, where: str):
    """``(model, None)`` if the student returned a SlamModel, else ``(None, Feedback)``."""
    from ..models import SlamModel

    if not isinstance(got, SlamModel):
        return None, failed(name, f"{where}: expected a SlamModel (what run.model(...) returns), got {describe(got)}")
    return got, None


def _same(a, b) -> bool:
    return np.allclose(a, b, rtol=1e-6, atol=0)


def _ekf_outcome(model, run) -> dict:
    """What the EKF does on ``run`` with ``model``: gated count, ATE, and when the error first passes 1 m."""
    from .. import metrics
    from ..estimators.filters.ekf import EKFSLAM

    est = EKFSLAM(model, progress=False).run(run.data)
    errors = metrics.position_errors(est, run.data)
    lost = np.flatnonzero(errors > 1.0)
    return {"gated": int(est.info["n_gated"]), "n_obs": run.data.n_obs, "ate": metrics.ate(est, run.data),
            "nees": metrics.summary(est, run.data)["nees"], "lost_s": float(lost[0] * run.dt) if len(lost) else None}


def _one_step(run):
    """The robust one-step calibration of ``run`` (``calibrate_noise(..., horizon=1, obs_horizon=1)``)."""
    from ..datasets import calibrate_noise
    from ..models import VelocityMotion

    return calibrate_noise(run.data, VelocityMotion(run.dt), run.sensor, horizon=1, obs_horizon=1)


def reference_one_step_model(run):
    step = _one_step(run)
    return run.model(motion_std=step.step_motion_std, obs_std=step.step_obs_std)


@checker
def check_one_step_model(student_one_step_model):
    """``student_one_step_model(run) -> SlamModel``: the run's model with the robust one-step noise
    (``calibrate_noise(..., horizon=1, obs_horizon=1)``), the gate and loss of ``run.model()``;
    then the EKF on robot 3 with it, and what it did."""
    name = "one-step calibration"
    run = _run(3)
    got, error = call_student(name, student_one_step_model, run)
    if error is not None:
        return error
    model, error = _as_model(name, got, "for robot 3")
    if error is not None:
        return error
    motion, obs = _noise(model)
    expected = reference_one_step_model(run)
    want_motion, want_obs = _noise(expected)
    cal, step = run.calibration, _one_step(run)
    if _same(motion, cal.motion_std) and _same(obs, cal.obs_std):
        return failed(name, "that is run.model()'s noise, calibrated on 100-step sums and means of 5 sightings; "
                            "the exercise asks for the one-step spreads (horizon=1, obs_horizon=1)")
    if _same(motion, want_motion ** 2) or _same(obs, want_obs ** 2):
        return failed(name, "motion_std and obs_std take standard deviations, not variances: do not square them")
    if _same(motion, step.plain_motion_std) or _same(obs, step.plain_obs_std):
        return failed(name, "those are the plain standard deviations, pulled out by the tails; use the robust "
                            "one-step spreads, step_motion_std and step_obs_std")
    if _same(motion, want_motion) and _same(obs, cal.obs_std):
        return failed(name, "the motion noise is the one-step spread, but the observation noise is still the "
                            "5-sighting one: set obs_horizon=1 as well")
    if _same(obs, want_obs) and _same(motion, cal.motion_std):
        return failed(name, "the observation noise is the one-step spread, but the motion noise is still the "
                            "100-step one: set horizon=1 as well")
    wrong = compare_array(name, motion, want_motion, "for robot 3 (motion sd)", labels=lambda i: ("x", "y", "heading")[i[0]],
                          rtol=1e-6)
    if wrong is None:
        wrong = compare_array(name, obs, want_obs, "for robot 3 (observation sd)", labels=lambda i: ("range", "bearing")[i[0]],
                              rtol=1e-6)
    if wrong is not None:
        return wrong
    if model.gate != expected.gate:
        return failed(name, f"the noise is right, but the gate is {model.gate!r}: keep the robust settings of "
                            f"run.model() (gate {expected.gate})")
    one_step, own = _ekf_outcome(model, run), _ekf_outcome(run.model(), run)
    lost = "never" if one_step["lost_s"] is None else f"first at {one_step['lost_s']:.0f} s"
    return passed(name, f"with the one-step noise the EKF on robot 3 gates {one_step['gated']:,} of "
                        f"{one_step['n_obs']:,} measurements and ends at ATE {one_step['ate']:.2f} m (the lesson's "
                        f"calibration: {own['gated']} gated, {own['ate']:.2f} m); its error passes 1 m {lost}. "
                        "Compare with the misread bearings at 255 s")


def reference_transferred_model(source, target):
    return target.model(motion_std=source.calibration.motion_std, obs_std=source.calibration.obs_std)


@checker
def check_transferred_model(student_transferred_model):
    """``student_transferred_model(source, target) -> SlamModel``: ``target``'s model with the noise
    calibrated on ``source`` (its ``calibration.motion_std`` and ``obs_std``); then the EKF on each robot
    with the other's calibration."""
    name = "a calibration that transfers"
    runs = {2: _run(2), 3: _run(3)}
    models = {}
    for source, target in ((2, 3), (3, 2)):
        where = f"for source robot {source}, target robot {target}"
        got, error = call_student(name, student_transferred_model, runs[source], runs[target])
        if error is not None:
            return error
        model, error = _as_model(name, got, where)
        if error is not None:
            return error
        motion, obs = _noise(model)
        src, tgt = runs[source].calibration, runs[target].calibration
        if _same(motion, tgt.motion_std) and _same(obs, tgt.obs_std):
            return failed(name, f"{where}: that is the target's own calibration; take the noise from "
                                "source.calibration")
        if _same(motion, src.step_motion_std) or _same(obs, src.step_obs_std):
            return failed(name, f"{where}: those are the source's one-step spreads; transfer the calibrated ones, "
                                "source.calibration.motion_std and obs_std")
        wrong = compare_array(name, motion, src.motion_std, f"{where} (motion sd)",
                              labels=lambda i: ("x", "y", "heading")[i[0]])
        if wrong is None:
            wrong = compare_array(name, obs, src.obs_std, f"{where} (observation sd)",
                                  labels=lambda i: ("range", "bearing")[i[0]])
        if wrong is not None:
            return wrong
        expected = reference_transferred_model(runs[source], runs[target])
        if model.n_landmarks != expected.n_landmarks or model.gate != expected.gate or model.obs_loss != expected.obs_loss:
            return failed(name, f"{where}: the noise is right, but the rest must be the target's model "
                                "(target.model(motion_std=..., obs_std=...)): its gate and loss")
        models[source, target] = model
    lines = []
    for (source, target), model in models.items():
        moved, own = _ekf_outcome(model, runs[target]), _ekf_outcome(runs[target].model(), runs[target])
        lines.append(f"robot {target} with robot {source}'s calibration: ATE {moved['ate']:.3f} m, mean NEES "
                     f"{moved['nees']:.1f} (its own: {own['ate']:.3f} m, {own['nees']:.1f})")
    return passed(name, "; ".join(lines))


__all__ = ["check_align_rigid", "check_mad_std", "check_one_step_model", "check_transferred_model"]
