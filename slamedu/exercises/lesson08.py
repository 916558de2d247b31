"""Exercises of lesson 8, "Real data": a robust spread, and the rigid alignment behind ATE."""
from __future__ import annotations

import numpy as np

from . import as_number, call_student, checker, compare_array, failed, passed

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


__all__ = ["check_align_rigid", "check_mad_std"]
