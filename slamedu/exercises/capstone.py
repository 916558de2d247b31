r"""The capstone: EKF-SLAM written end to end, checked step by step against :class:`slamedu.EKFSLAM`.

The student writes the whole filter, ``ekf_slam(data, model)``: a loop over the steps that
predicts, updates with each re-sighting and places each landmark seen for the first time, and
returns the belief after every step. :func:`check_ekf_slam` runs it on a small world
(:func:`capstone_world`: 25 steps, 8 landmarks, a sensor that sees all round, so that some
bearing lies near :math:`\pm\pi`) and compares every step with the fast filter's numbers. At the
first step that differs it finds which part of that step is wrong by running the student's
function again on the same data with some of that step's measurements left out: only the
prediction, then the re-sightings one by one, then the placements. It names the step, the
quantity (``the pose covariance P[2, 2] (heading/heading)``) and, where it recognises the
mistake, what to change.

What counts as right: every entry of the mean and covariance of the pose and the landmarks seen
so far within ``1e-6`` (relative, and ``1e-9`` absolute) of the fast filter's. The standard form
of the covariance update, :math:`(I - KH)P`, is right too: it equals the Joseph form for the exact
gain (to rounding); the Joseph form is what stays symmetric and positive definite.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..geometry import wrap_angle
from ..scenarios import circuit
from ..simulate import simulate
from ..textbook import ekf
from . import call_student, checker, describe, failed, passed

NAME = "EKF-SLAM end to end"
RTOL, ATOL = 1e-6, 1e-9


def capstone_world():
    """``(data, model)``: the capstone's world, 25 steps among 8 landmarks, seen all round (no gate)."""
    world = circuit(25, 8, landmarks_in_view=4, seed=2, field_of_view=2 * math.pi)
    return simulate(world, seed=8), world.model()


def reference_states(data, model):
    """The belief ``(mu, P)`` after every step, landmark j at rows ``3 + 2j`` (zeros until it is seen),
    in the order the fast filter takes: predict, the re-sightings, then each new landmark placed from
    its first sighting and updated with its others. These are :class:`slamedu.EKFSLAM`'s numbers
    (``tests/textbook/test_textbook_ekf.py``); the model's gate is not applied (the capstone's has none)."""
    M = data.n_landmarks
    mu, P = np.zeros(3 + 2 * M), np.zeros((3 + 2 * M, 3 + 2 * M))
    mu[:3] = data.start_pose
    seen, states = np.zeros(M, dtype=bool), []
    for t in range(data.n_steps):
        mu, P = ekf.predict(mu, P, data.controls[t], model)
        landmarks, zs = data.observations_at(t)
        for j, z in zip(landmarks, zs):
            if seen[j]:
                mu, P, _ = ekf.update(mu, P, z, j, model)
        for j, z in zip(landmarks, zs):
            if not seen[j] and not P[ekf.rows(j), ekf.rows(j)].any():
                mu, P = ekf.add_landmark(mu, P, z, j, model)
            elif not seen[j]:
                mu, P, _ = ekf.update(mu, P, z, j, model)
        seen[landmarks] = True
        states.append((mu.copy(), P.copy()))
    return states


def _name(i: int) -> str:
    return ("pose x", "pose y", "pose heading")[i] if i < 3 else f"landmark {(i - 3) // 2} {'xy'[(i - 3) % 2]}"


def _block(i: int, k: int) -> str:
    a, b = ("pose" if i < 3 else f"landmark {(i - 3) // 2}"), ("pose" if k < 3 else f"landmark {(k - 3) // 2}")
    if a == b:
        return f"{a}'s own block"
    return f"{a}/{b} cross-covariance"


def _states(result, T: int, n: int):
    """The student's beliefs as ``(mus (T, n), Ps (T, n, n))``, or a hint about what came back."""
    shape = f"{T} pairs (mu, P), mu of shape ({n},) and P of shape ({n}, {n}) (3 + 2M rows, landmark j at 3 + 2j)"
    try:
        if len(result) == 2 and np.asarray(result[0], dtype=float).shape == (T, n):
            mus, Ps = (np.asarray(a, dtype=float) for a in result)
        else:
            mus = np.array([np.asarray(mu, dtype=float) for mu, _ in result])
            Ps = np.array([np.asarray(P, dtype=float) for _, P in result])
    except (TypeError, ValueError):
        return None, f"return one belief per step, a list of {shape}; got {describe(result)}"
    if mus.shape != (T, n) or Ps.shape != (T, n, n):
        return None, f"return one belief per step, a list of {shape}; got means {mus.shape} and covariances {Ps.shape}"
    if not (np.all(np.isfinite(mus)) and np.all(np.isfinite(Ps))):
        bad = int(np.argmax(~np.all(np.isfinite(mus), axis=1) | ~np.all(np.isfinite(Ps), axis=(1, 2))))
        return None, f"your belief after step {bad} contains NaN or inf"
    return (mus, Ps), None


def _first_difference(mu, P, expected_mu, expected_P, seen):
    """The first wrong quantity (mean first, then covariance) among the pose and the seen landmarks, or None."""
    keep = np.concatenate([[0, 1, 2], 3 + 2 * np.repeat(np.flatnonzero(seen), 2) + np.tile([0, 1], int(seen.sum()))])
    error = mu[keep] - expected_mu[keep]
    error[2] = wrap_angle(error[2])  # a heading off by 2 pi is the same heading
    wrong = ~np.isclose(error, 0.0, rtol=0, atol=ATOL + RTOL * np.abs(expected_mu[keep]))
    if wrong.any():
        i = int(keep[np.argmax(wrong)])
        return f"the mean of {_name(i)} is wrong: expected {expected_mu[i]:.6g}, got {mu[i]:.6g}", ("mean", i, i)
    block = np.ix_(keep, keep)
    wrong = ~np.isclose(P[block], expected_P[block], rtol=RTOL, atol=ATOL)
    if wrong.any():
        a, b = (int(keep[v]) for v in np.argwhere(wrong)[0])
        return (f"the covariance P[{a}, {b}] ({_block(a, b)}, {_name(a)}/{_name(b)}) is wrong: "
                f"expected {expected_P[a, b]:.6g}, got {P[a, b]:.6g}"), ("cov", a, b)
    return None


def _without(data, drop):
    keep = np.setdiff1d(np.arange(data.n_obs), drop)
    return dataclasses.replace(data, obs_step=data.obs_step[keep], obs_landmark=data.obs_landmark[keep],
                               obs_z=data.obs_z[keep])


def _prediction_hint(P, before, model, u):
    mu_prev, P_prev = before
    _, predicted_P = ekf.predict(mu_prev, P_prev, u, model)
    if np.allclose(P[:3, :3], predicted_P[:3, :3] - model.motion_noise, rtol=RTOL, atol=ATOL):
        return "the pose block misses the motion noise: P <- F P F^T + Q, with F = df/ds at the old pose"
    if np.allclose(P[:3, :3], P_prev[:3, :3], rtol=RTOL, atol=ATOL):
        return "the pose covariance was not predicted: P <- F P F^T + Q, with F = df/ds at the old pose"
    if np.allclose(P[:3, 3:], P_prev[:3, 3:], rtol=RTOL, atol=ATOL) and P_prev[:3, 3:].any():
        return "the pose/landmark cross-covariances must become F P_sm (the whole rows and columns of the pose)"
    return "check mu_s <- f(mu_s, u) and P <- F P F^T + Q (F at the old pose, model.motion.jacobian_state)"


def _update_hint(before, z, j, model):
    mu, _ = before
    raw = z[1] - model.sensor.h(mu[:3], mu[ekf.rows(j)])[1]
    if abs(raw) > math.pi:
        return (f"the bearing innovation z - h is {raw:.4f} rad here; wrap it to [-pi, pi) "
                f"({wrap_angle(raw):.4f} rad), e.g. with model.sensor.residual(z, h)")
    return ("check y = z - h(mu) (bearing wrapped), S = H P H^T + R, K = P H^T S^-1, mu <- mu + K y and "
            "P <- (I - KH) P (I - KH)^T + K R K^T, with H over the whole state (zero but for the pose and landmark j)")


@checker
def check_ekf_slam(student_ekf_slam):
    """``student_ekf_slam(data, model) -> [(mu, P) after each step]``: EKF-SLAM end to end.

    ``mu`` (3 + 2M,) is the pose then the landmarks (landmark j at rows 3 + 2j, 3 + 2j + 1), ``P`` its
    covariance; a landmark not seen yet is not checked. Each step: predict with ``data.controls[t]``;
    update with every measurement of a landmark seen before this step, in the data's order; then
    place each landmark new in this step from its first measurement (the inverse sensor model, its
    covariance and cross-covariances from G_s and G_z) and update with its other measurements.
    """
    data, model = capstone_world()
    T, n = data.n_steps, 3 + 2 * data.n_landmarks
    expected = reference_states(data, model)

    def run(dataset):
        result, error = call_student(NAME, student_ekf_slam, dataset, model)
        if error is not None:
            return None, error
        states, problem = _states(result, T, n)
        return states, (failed(NAME, problem) if problem else None)

    states, error = run(data)
    if error is not None:
        return error
    seen = np.zeros(data.n_landmarks, dtype=bool)
    for t in range(T):
        before_seen = seen.copy()
        landmarks, zs = data.observations_at(t)
        seen[landmarks] = True
        difference = _first_difference(states[0][t], states[1][t], *expected[t], seen)
        if difference is None:
            continue
        return _diagnose(t, difference, run, data, model, expected, before_seen, states[1][t])
    return passed(NAME, f"all {T} steps equal the fast filter's belief (mean and covariance, to 1e-6), "
                        "re-sightings, new landmarks and the bearing across ±pi included")


def _diagnose(t, difference, run, data, model, expected, before_seen, P_student):
    """Which part of step t is wrong: rerun the student's filter with some of step t's measurements left out."""
    lo = data.obs_offsets[t]
    landmarks, zs = data.observations_at(t)
    resighted = [k for k in range(len(landmarks)) if before_seen[landmarks[k]]]
    new = [k for k in range(len(landmarks)) if not before_seen[landmarks[k]]]
    before = expected[t - 1] if t > 0 else (np.r_[data.start_pose, np.zeros(len(expected[0][0]) - 3)],
                                            np.zeros_like(expected[0][1]))
    mu, P = ekf.predict(*before, data.controls[t], model)
    what = f"step {t} ({len(resighted)} re-sightings, {len(new)} new landmarks)"
    for kept in range(len(resighted) + 1):               # the prediction alone, then one re-sighting more each time
        states, error = run(_without(data, lo + np.array(resighted[kept:] + new, dtype=int)))
        if error is not None:
            return failed(NAME, f"run with only part of step {t}'s measurements: {error.message}")
        found = _first_difference(states[0][t], states[1][t], mu, P, before_seen)
        if found is not None and kept == 0:
            return failed(NAME, f"{what}, the prediction: {found[0]} — {_prediction_hint(states[1][t], before, model, data.controls[t])}")
        if found is not None:
            k = resighted[kept - 1]
            return failed(NAME, f"{what}, the update with the re-sighting of landmark {landmarks[k]}: {found[0]} — "
                                f"{_update_hint(previous, zs[k], landmarks[k], model)}")
        if kept < len(resighted):
            previous = (mu, P)
            k = resighted[kept]
            mu, P, _ = ekf.update(mu, P, zs[k], landmarks[k], model)
    j = landmarks[new[0]] if new else None
    hint = ("place it with m_j = g(s, z), P_jj = G_s P_ss G_s^T + G_z R G_z^T and P_j,x = G_s P_s,x "
            "(model.sensor.inverse and inverse_jacobians), then update with its other sightings in this step")
    if j is not None:
        _, G_z = model.sensor.inverse_jacobians(mu[:3], zs[new[0]])
        r = ekf.rows(j)
        if np.allclose(P_student[r, r], G_z @ model.obs_noise @ G_z.T, rtol=RTOL, atol=ATOL):
            hint = "the new landmark's own block misses the pose's uncertainty: P_jj = G_s P_ss G_s^T + G_z R G_z^T"
        elif np.allclose(P_student[r, :3], 0.0, atol=ATOL):
            hint = ("the new landmark has no cross-covariance with the pose it was seen from: "
                    "P_j,x = G_s P_s,x for the pose and every landmark")
    return failed(NAME, f"{what}, placing landmark {j}: {difference[0]} — {hint}")


__all__ = ["capstone_world", "check_ekf_slam", "reference_states"]
