"""Exercises of lesson 3, "EKF-SLAM": the O(M) prediction, adding a landmark, the NIS of an innovation.

Each checker calls the student's function on small joint states (pose plus a
few landmarks) and compares with the dense textbook formula, naming the block
that is wrong: the pose block, the pose-landmark cross-covariances, the map.
"""
from __future__ import annotations

import numpy as np

from ..geometry import wrap_angle
from ..models import CarMotion, RangeBearingSensor
from . import as_number, call_student, checker, compare_array, describe, failed, passed, plain

_SENSOR = RangeBearingSensor()
_OBS_NOISE = np.diag([0.1, 0.02]) ** 2
_MOTION_NOISE = np.diag([0.05, 0.05, 0.01]) ** 2


def _block_name(dim):
    """A labeller for entries of a (3+2M)x(3+2M) matrix: which block of the joint covariance."""
    def part(i):
        return "pose" if i < 3 else f"landmark {(i - 3) // 2}"

    def label(index):
        i, j = index[-2], index[-1]
        a, b = part(i), part(j)
        if a == "pose" and b == "pose":
            block = "pose block P_ss"
        elif "pose" in (a, b):
            block = f"pose/{b if a == 'pose' else a} cross-covariance"
        elif a == b:
            block = f"{a}'s own block"
        else:
            block = f"{a}/{b} cross-covariance"
        return f"({i}, {j}) [{block}]"

    return label


def _cases(n_landmarks=3, n_cases=3, seed=2):
    rng = np.random.default_rng(seed)
    dim = 3 + 2 * n_landmarks
    for _ in range(n_cases):
        a = rng.standard_normal((dim, dim)) * 0.3
        cov = a @ a.T + 0.01 * np.eye(dim)
        mean = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-3.1, 3.1, 1), rng.uniform(-20, 20, 2 * n_landmarks)])
        yield mean, cov


@checker
def check_predict_covariance(student_predict):
    """``student_predict(cov, F, Q) -> predicted cov``: the O(M) prediction of the joint covariance.

    Expected: :math:`\\bar F P \\bar F^\\top + \\bar Q` with :math:`\\bar F = diag(F, I)`, :math:`\\bar Q = diag(Q, 0)`.
    """
    name, motion = "O(M) covariance prediction", CarMotion()
    for mean, cov in _cases():
        jacobian = motion.jacobian_state(mean[:3], np.array([2.0, 0.3]))
        dense_f = np.eye(len(cov))
        dense_f[:3, :3] = jacobian
        expected = dense_f @ cov @ dense_f.T
        expected[:3, :3] += _MOTION_NOISE
        got, error = call_student(name, student_predict, cov.copy(), jacobian.copy(), _MOTION_NOISE.copy())
        if error is not None:
            return error
        try:
            got_array = np.asarray(got, dtype=float)
        except (TypeError, ValueError):
            got_array = None
        if got_array is None or got_array.shape != cov.shape:
            return failed(name, f"return the predicted covariance, an array of shape {cov.shape}, got {describe(got)}")
        if not np.allclose(got_array[3:, 3:], cov[3:, 3:]):
            return failed(name, "the landmark-landmark block P_mm changed: landmarks do not move, leave it as it is")
        if np.allclose(got_array[:3, :3], expected[:3, :3] - _MOTION_NOISE):
            return failed(name, "the pose block is F P_ss F^T: add the motion noise Q")
        if np.allclose(got_array[:3, 3:], expected[:3, 3:]) and not np.allclose(got_array[3:, :3], expected[3:, :3]):
            return failed(name, "the rows P_sm are right but the columns P_ms are not: set them to the transpose")
        wrong = compare_array(name, got_array, expected, "on a pose with 3 landmarks", labels=_block_name(len(cov)))
        if wrong is not None:
            if np.allclose(got_array[:3, 3:], cov[:3, 3:]):
                return failed(name, wrong.message + " — the pose-landmark cross-covariance must become F P_sm")
            return wrong
    return passed(name, "your prediction equals diag(F, I) P diag(F, I)^T + diag(Q, 0), touching only 3 rows and columns")


@checker
def check_add_landmark(student_add):
    """``student_add(mean, cov, z, R) -> (new_mean, new_cov)``: append a landmark first seen as ``z``.

    The state grows by two entries: :math:`m = g(s, z)`, :math:`P_{mm} = G_s P_{ss} G_s^\\top + G_z R G_z^\\top`,
    :math:`P_{m,x} = G_s P_{s,x}` for the pose and every landmark already in the state.
    """
    name = "adding a landmark"
    for (mean, cov), z in zip(_cases(n_landmarks=2), ([8.0, 0.3], [15.0, -0.9], [3.0, 3.0])):
        z = np.array(z)
        g_pose, g_z = _SENSOR.inverse_jacobians(mean[:3], z)
        dim = len(mean)
        expected_mean = np.concatenate([mean, _SENSOR.inverse(mean[:3], z)])
        expected = np.zeros((dim + 2, dim + 2))
        expected[:dim, :dim] = cov
        expected[dim:, :dim] = g_pose @ cov[:3, :]
        expected[:dim, dim:] = expected[dim:, :dim].T
        expected[dim:, dim:] = g_pose @ cov[:3, :3] @ g_pose.T + g_z @ _OBS_NOISE @ g_z.T
        result, error = call_student(name, student_add, mean.copy(), cov.copy(), z.copy(), _OBS_NOISE.copy())
        if error is not None:
            return error
        try:
            new_mean, new_cov = (np.asarray(a, dtype=float) for a in result)
        except (TypeError, ValueError):
            return failed(name, f"return a pair (new_mean, new_cov), got {describe(result)}")
        where = f"with z = ({z[0]:g}, {z[1]:g}) from pose ({mean[0]:.2f}, {mean[1]:.2f}, {mean[2]:.2f})"
        wrong = compare_array(name, new_mean, expected_mean, where, labels=lambda i: f"mean[{i[0]}]")
        if wrong is not None:
            return wrong
        if new_cov.shape == expected.shape:
            if np.allclose(new_cov[dim:, :dim], 0.0):
                return failed(name, "the new landmark has zero cross-covariance: it was placed from an uncertain pose, "
                                    "so P_m,x = G_s P_s,x for the pose and every landmark")
            if np.allclose(new_cov[dim:, dim:], g_z @ _OBS_NOISE @ g_z.T):
                return failed(name, "the new landmark's own block misses the pose uncertainty: add G_s P_ss G_s^T")
            if np.allclose(new_cov[dim:, dim:], g_pose @ cov[:3, :3] @ g_pose.T):
                return failed(name, "the new landmark's own block misses the measurement noise: add G_z R G_z^T")
        wrong = compare_array(name, new_cov, expected, where, labels=_block_name(dim + 2))
        if wrong is not None:
            return wrong
    return passed(name, "mean, own block and cross-covariances all match the inverse-model Jacobians")


@checker
def check_nis(student_nis):
    """``student_nis(z, z_predicted, S) -> float``: the NIS :math:`y^\\top S^{-1} y`, bearing of ``y`` wrapped."""
    name = "NIS of an innovation"
    cases = [
        ([10.0, 0.5], [9.8, 0.45], np.diag([0.1, 0.05]) ** 2),
        ([12.0, 0.1], [12.3, 0.0], np.array([[0.04, 0.001], [0.001, 0.0009]])),
        ([10.0, 3.1], [10.05, -3.1], np.diag([0.1, 0.05]) ** 2),
    ]
    for z, predicted, s in cases:
        z, predicted = np.array(z), np.array(predicted)
        y = np.array([z[0] - predicted[0], wrap_angle(z[1] - predicted[1])])
        expected = float(y @ np.linalg.solve(s, y))
        got, error = call_student(name, student_nis, z.copy(), predicted.copy(), s.copy())
        if error is not None:
            return error
        where = f"for z = {plain(z)}, predicted {plain(predicted)}"
        got, wrong = as_number(name, got, where)
        if wrong is not None:
            return wrong
        if np.isclose(got, expected, rtol=1e-6):
            continue
        raw = z - predicted
        if np.isclose(got, raw @ np.linalg.solve(s, raw), rtol=1e-6):
            return failed(name, f"{where}: the bearing innovation is {raw[1]:.4f} rad; wrap it to [-pi, pi) "
                                f"({y[1]:.4f} rad): expected {expected:.6g}, got {got:.6g}")
        if np.isclose(got, y @ s @ y, rtol=1e-6):
            return failed(name, f"{where}: you used S, not its inverse: NIS = y^T S^-1 y; expected {expected:.6g}, got {got:.6g}")
        if np.isclose(got, np.sqrt(expected), rtol=1e-6):
            return failed(name, f"{where}: that is the Mahalanobis distance; the NIS is its square, expected {expected:.6g}")
        return failed(name, f"{where}: expected {expected:.6g}, got {got:.6g}")
    return passed(name, "right on three innovations, one across the ±pi seam")


__all__ = ["check_add_landmark", "check_nis", "check_predict_covariance"]
